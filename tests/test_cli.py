"""The ``granflow`` command line: run, check, settings, and what a run writes."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import gsd.hoomd
import matplotlib.image
import numpy as np
import pytest
import tomli_w
import xarray as xr
from typer.testing import CliRunner

from granflow.cli import app
from granflow.config import CELL_MODELS, SECTIONS, load_config
from granflow.flows.base import load_checkpoint
from granflow.runner import run_config
from granflow.sections import DEFAULT_TC_RELATIVE
from granflow.simulation import Simulation

# A small Couette cell (150 disks, H near 28 R): a run of 60 + 60 collisions per particle
# takes well under a second. The runs are too short to converge; that is logged, not fatal.
CONFIG = {
    "cell": {"kind": "couette", "particles": 150, "length": 30.0, "wall": "B",
             "normal_stress": 0.005, "start_solid_fraction": 0.5},
    "run": {"seed": 2, "settle": 60, "average": 60, "strips": 10, "settle_strain": 0,
            "average_strain": 0},
    "output": {"checkpoint_every": 25},
}  # fmt: skip
TIME_LIMIT = 300  # seconds for one small run, compiling included (a stalled run fails)

PROFILES = ["nu", "u", "v", "omega", "uu", "vv", "ww", "T"]
SCALARS = ["H", "sigma_yy", "sigma_xy", "f_xy", "f_yy", "friction", "S", "S_prime",
           "shear_rate", "nu_bulk", "collisions_per_particle", "converged_at"]  # fmt: skip
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_one_line_error(result, *needles):
    """Non-zero exit, one line of output naming each needle, no traceback."""
    assert result.exit_code != 0, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    text = result.output.strip()
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    for needle in needles:
        assert needle in text, text


def without_run_seconds(ds):
    ds = ds.copy()
    ds.attrs.pop("run_seconds", None)
    return ds


@pytest.fixture(scope="module")
def config_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("config") / "small.toml"
    path.write_text(tomli_w.dumps(CONFIG))
    return path


@pytest.fixture(scope="module")
def finished(tmp_path_factory, config_file, time_limit):
    """``granflow run small.toml -o DIR``: the result and DIR."""
    out = tmp_path_factory.mktemp("run") / "out"
    with time_limit(TIME_LIMIT):
        result = invoke("run", config_file, "-o", out, "--no-progress")
    return result, out


# ============================================================== granflow run


def test_run_succeeds_and_prints_the_results(finished):
    result, out = finished
    assert result.exit_code == 0, result.output
    # the summary table lists the scalars
    for name in ("sigma_yy", "nu_bulk", "converged_at"):
        assert name in result.stdout
    # 60 collisions per particle of settling cannot converge: said in one line, not fatal
    assert "warning: the run had not converged" in result.output
    for name in ("results.nc", "config.toml", "state.npz", "snapshot.png", "checkpoint.gfc"):
        assert (out / name).is_file(), name


def test_results_nc_has_the_profiles_and_scalars_with_units(finished, config_file):
    _, out = finished
    ds = xr.load_dataset(out / "results.nc")
    assert "y" in ds.coords
    assert ds["y"].attrs["units"] == "R"
    y = ds["y"].values
    assert y.shape == (10,) and np.all(np.diff(y) > 0)
    assert 0.0 < y[0] and y[-1] < float(ds["H"])
    for name in PROFILES:
        assert ds[name].dims == ("y",), name
        assert np.all(np.isfinite(ds[name].values)), name
    for name in PROFILES + SCALARS:
        attrs = ds[name].attrs
        assert isinstance(attrs.get("units"), str) and attrs["units"], name
        assert isinstance(attrs.get("long_name"), str) and attrs["long_name"], name
    for name in SCALARS:
        assert ds[name].ndim == 0, name
    # the run's own bookkeeping is consistent with the config: 60 collisions per particle of
    # settling, then averaging to the first sample (at equal intervals of time) past 60 more
    assert float(ds["settling_collisions_per_particle"]) == pytest.approx(60.0, abs=0.01)
    beyond = float(ds["averaged_collisions_per_particle"]) - 60.0
    per_sample = float(ds["sample_interval"]) * float(ds["collision_rate"])
    assert -0.01 <= beyond <= 2.0 * per_sample
    assert float(ds["collisions_per_particle"]) == pytest.approx(120.0 + beyond, abs=0.01)
    assert float(ds["sigma_yy"]) > 0.0 and float(ds["H"]) > 2.0
    assert float(ds["friction"]) == pytest.approx(
        float(ds["sigma_xy"]) / float(ds["sigma_yy"]), rel=1e-12
    )
    # the resolved config, every default filled in, as global attributes
    cfg = load_config(config_file)
    for key, value in cfg.flat().items():
        stored = ds.attrs[f"config.{key}"]
        expected = int(value) if isinstance(value, bool) else value
        if isinstance(expected, float) and math.isinf(expected):
            assert math.isinf(stored) and stored > 0, key
        else:
            assert stored == expected, key
    # neither TC setting is in the file: the relative default is in force, converted to time
    assert "config.run.tc" not in ds.attrs and "config.run.tc_relative" not in ds.attrs
    assert float(ds["tc"]) == pytest.approx(DEFAULT_TC_RELATIVE * float(ds["enskog_time"]))


def test_config_toml_loads_back_to_an_equal_config(finished, config_file):
    _, out = finished
    assert load_config(out / "config.toml") == load_config(config_file)


def test_state_npz_is_a_valid_final_state(finished):
    _, out = finished
    sim = Simulation.load(out / "state.npz")
    assert sim.n == CONFIG["cell"]["particles"]
    gap, wall_gap = sim.min_gap()
    assert gap > -1e-9 and wall_gap > -1e-9
    ckpt = load_checkpoint(out / "checkpoint.gfc")
    # the same state as the final checkpoint, bit for bit
    assert sim.now == ckpt.sim.now
    np.testing.assert_array_equal(sim.positions(), ckpt.sim.positions())
    np.testing.assert_array_equal(sim.velocities(), ckpt.sim.velocities())


def test_snapshot_png_is_an_image(finished):
    _, out = finished
    data = (out / "snapshot.png").read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    image = matplotlib.image.imread(out / "snapshot.png")
    assert image.ndim == 3 and image.shape[0] > 50 and image.shape[1] > 50
    assert image.std() > 0.0  # not a blank canvas


def test_checkpoint_holds_the_finished_experiment(finished):
    _, out = finished
    exp = load_checkpoint(out / "checkpoint.gfc")
    ds = xr.load_dataset(out / "results.nc")
    assert exp.cpp == float(ds["collisions_per_particle"])
    assert exp.phase == "average"
    xr.testing.assert_identical(without_run_seconds(exp.results()), without_run_seconds(ds))


def test_set_overrides_a_setting(tmp_path, config_file, time_limit):
    out = tmp_path / "out"
    with time_limit(TIME_LIMIT):
        result = invoke("run", config_file, "-o", out, "--no-progress", "--set", "run.average=50")
    assert result.exit_code == 0, result.output
    assert load_config(out / "config.toml").run.average == 50.0
    ds = xr.load_dataset(out / "results.nc")
    assert ds.attrs["config.run.average"] == 50.0
    # the averaging phase lasted 50 collisions per particle, to the next sample
    beyond = float(ds["averaged_collisions_per_particle"]) - 50.0
    assert -0.01 <= beyond <= 2.0 * float(ds["sample_interval"]) * float(ds["collision_rate"])


def test_resume_continues_an_interrupted_run(tmp_path, finished, config_file, time_limit):
    _, whole = finished
    out = tmp_path / "out"

    class Interrupt(Exception):
        pass

    def stop(run):
        if run.cpp >= 80.0:  # in the averaging phase, after the checkpoint at 75
            raise Interrupt

    with pytest.raises(Interrupt), time_limit(TIME_LIMIT):
        run_config(config_file, out, progress=stop, log=lambda message: None)
    assert not (out / "results.nc").exists()
    with time_limit(TIME_LIMIT):
        result = invoke("run", config_file, "-o", out, "--no-progress", "--resume")
    assert result.exit_code == 0, result.output
    # (a log line, which the console may wrap: compare with the whitespace collapsed)
    log = " ".join(result.output.split())
    assert re.search(r"resuming from .*checkpoint\.gfc at 75\.\d+ collisions per particle", log)
    # the resumed run ends exactly where the uninterrupted one did
    a = without_run_seconds(xr.load_dataset(whole / "results.nc"))
    b = without_run_seconds(xr.load_dataset(out / "results.nc"))
    xr.testing.assert_identical(a, b)


def test_resume_without_a_checkpoint_fails(tmp_path, config_file):
    result = invoke("run", config_file, "-o", tmp_path / "empty", "--no-progress", "--resume")
    assert_one_line_error(result, "--resume", "no checkpoint")


def test_resume_with_another_config_fails(finished, config_file):
    _, out = finished
    result = invoke(
        "run", config_file, "-o", out, "--no-progress", "--resume", "--set", "run.seed=9"
    )
    assert_one_line_error(result, "run.seed", "only run.average and run.average_strain")


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("run.bogus=1", "run.bogus"),
        ("cell.bogus=1", "cell.bogus"),
        ("bogus.key=1", "bogus.key"),
        ("material.restitution=1.5", "material.restitution"),
        ("run.strips=0", "run.strips"),
        ("cell.particles=-5", "cell.particles"),
    ],
)
@pytest.mark.parametrize("command", ["run", "check"])
def test_bad_override_exits_with_one_line_naming_the_setting(
    tmp_path, config_file, command, override, key
):
    args = [command, config_file, "--set", override]
    if command == "run":
        args += ["-o", tmp_path / "out", "--no-progress"]
    assert_one_line_error(invoke(*args), key)
    assert not (tmp_path / "out" / "results.nc").exists()


@pytest.mark.parametrize("command", ["run", "check"])
def test_missing_config_file(tmp_path, command):
    missing = tmp_path / "nowhere.toml"
    args = [command, missing] + (["-o", tmp_path / "out"] if command == "run" else [])
    result = invoke(*args)
    assert_one_line_error(result, "nowhere.toml")
    assert "does not exist" in result.output or "not found" in result.output


def test_bad_section_name_is_named(tmp_path):
    # an unknown section in the file: the message must say which
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps({**CONFIG, "bogus": {"x": 1}}))
    assert_one_line_error(invoke("check", path), "[bogus]")


# ============================================================== granflow check, settings


def test_check_prints_a_config_that_loads(config_file):
    result = invoke("check", config_file, "--set", "run.average=70")
    assert result.exit_code == 0, result.output
    printed = load_config(tomllib.loads(result.stdout))
    assert printed == load_config(config_file, ["run.average=70"])
    # every default is filled in
    assert tomllib.loads(result.stdout)["run"]["control_gain"] == 1.0


def _columns(row):
    return [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]


def test_settings_prints_a_markdown_table():
    result = invoke("settings")
    assert result.exit_code == 0, result.output
    lines = result.stdout.strip().splitlines()
    assert _columns(lines[0]) == ["key", "default", "allowed", "description"]
    assert all(set(c) <= set("-:") and c for c in _columns(lines[1]))
    rows = [_columns(line) for line in lines[2:]]
    assert all(len(r) == 4 for r in rows), [r for r in rows if len(r) != 4]
    keys = {r[0].strip("`") for r in rows}
    expected = {"cell.kind"}
    for model in CELL_MODELS.values():
        expected |= {f"cell.{name}" for name in model.model_fields}
    for section, model in SECTIONS.items():
        expected |= {f"{section}.{name}" for name in model.model_fields}
    assert expected <= keys, expected - keys
    for key in ("cell.normal_stress", "run.control_gain", "output.gsd_every"):
        assert key in keys


# ============================================================== trajectories


def test_gsd_trajectory_is_written_and_readable(tmp_path, config_file, time_limit):
    out = tmp_path / "out"
    with time_limit(TIME_LIMIT):
        result = invoke(
            "run", config_file, "-o", out, "--no-progress", "--set", "output.gsd_every=10"
        )
    assert result.exit_code == 0, result.output
    path = out / "trajectory.gsd"
    assert path.is_file()
    n = CONFIG["cell"]["particles"]
    length = CONFIG["cell"]["length"]
    with gsd.hoomd.open(str(path), mode="r") as traj:
        # a frame every 10 collisions per particle of the 120
        assert len(traj) == 12
        steps = []
        for frame in traj:
            assert frame.particles.N == n
            assert frame.configuration.dimensions == 2
            box = np.asarray(frame.configuration.box)
            height = float(frame.log["granflow/upper_wall"][0])  # lower wall at y = 0
            assert box[0] == pytest.approx(length, rel=1e-6)
            assert box[1] == pytest.approx(height, rel=1e-6)
            assert np.all(box[2:] == 0.0)
            pos = frame.particles.position
            assert pos.shape == (n, 3)
            # centres inside the box (centred on the origin), a radius from the walls
            # (float32 positions: 1e-4 R of slack)
            assert np.all(np.abs(pos[:, 0]) <= 0.5 * box[0] + 1e-4)
            assert np.all(np.abs(pos[:, 1]) <= 0.5 * box[1] - 1.0 + 1e-4)
            assert np.all(frame.particles.diameter == 2.0)
            steps.append(frame.configuration.step)
        assert steps == sorted(steps) and len(set(steps)) == len(steps)
        # each at its mark (the marks are stops; a pair collision may pass one by a count)
        marks = 10 * n * np.arange(1, 13)
        assert np.all((np.array(steps) >= marks) & (np.array(steps) <= marks + 1)), steps


def test_every_results_variable_has_units_and_a_long_name(tmp_path):
    # results.nc is self-describing: units and long_name on every variable and coordinate
    import xarray as xr

    from granflow.config import load_config
    from granflow.runner import run_config

    example = Path(__file__).resolve().parents[1] / "examples" / "couette_typeB.toml"
    cfg = load_config(
        example,
        [
            "run.settle=20",
            "run.average=20",
            "run.settle_strain=0",
            "run.average_strain=0",
            "output.snapshot=false",
        ],
    )
    run_config(cfg, tmp_path / "out", log=lambda message: None)
    with xr.open_dataset(tmp_path / "out" / "results.nc", engine="h5netcdf") as ds:
        missing = [
            name
            for name in [*ds.data_vars, *ds.coords]
            if not {"units", "long_name"} <= set(ds[name].attrs)
        ]
        assert not missing
        assert ds.attrs["config.cell.wall"] == "B"


def test_a_chute_run_prints_its_summary_with_the_regime(tmp_path):
    # the chute's results hold a word (the regime) among the numbers of the summary
    cfg = {
        "cell": {"kind": "chute", "particles": 40, "length": 12.0, "angle": 26.0,
                 "floor": "bumpy", "floor_spacing": 3.0, "start_solid_fraction": 0.5},
        "run": {"seed": 1, "settle": 200, "average": 200, "tc": 1e-4, "progress": False},
        "output": {"snapshot": False},
    }  # fmt: skip
    path = tmp_path / "chute.toml"
    path.write_text(tomli_w.dumps(cfg))
    result = invoke("run", str(path), "-o", str(tmp_path / "out"))
    regime = str(xr.open_dataset(tmp_path / "out" / "results.nc")["regime"].values)
    assert result.exit_code == 0, result.output
    assert re.search(rf"regime\s*\S*\s*{regime}", result.output), result.output


def test_the_summary_says_when_the_averaging_was_lengthened(tmp_path):
    cfg = {
        "cell": {"kind": "couette", "particles": 120, "length": 24.0, "wall": "B",
                 "normal_stress": 0.002},
        "run": {"seed": 3, "settle": 40, "average": 60, "settle_strain": 0, "average_strain": 0,
                "average_limit": 6.0, "progress": False},
        "output": {"snapshot": False},
    }  # fmt: skip
    path = tmp_path / "lengthened.toml"
    path.write_text(tomli_w.dumps(cfg))
    result = invoke("run", str(path), "-o", str(tmp_path / "out"))
    assert result.exit_code == 0, result.output
    scale = float(xr.open_dataset(tmp_path / "out" / "results.nc")["averaging_lengthened"])
    assert scale > 1.0  # this window drifts at 60 collisions per particle (test_lengthening)
    text = " ".join(result.output.split())
    assert f"averaging lengthened {scale:.3g} times" in text, result.output


# ============================================================== the command's own exit


def _command(*args, cwd=None):
    """``granflow ARGS`` as a user runs it (the console script's ``main``), output piped."""
    import subprocess
    import sys

    code = "import sys; from granflow.cli import main; sys.argv[0] = 'granflow'; main()"
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                          text=True, timeout=TIME_LIMIT, cwd=cwd)  # fmt: skip


def test_the_command_ends_with_its_files_complete_and_its_output_delivered(tmp_path, config_file,
                                                                            finished):  # fmt: skip
    # the process skips the interpreter's teardown: everything must be written and flushed
    # before, the exit code kept
    out = tmp_path / "out"
    done = _command("run", config_file, "-o", out, "--no-progress")
    assert done.returncode == 0, done.stderr
    assert "f_xy" in done.stdout  # the summary, the last thing printed, reached the pipe
    ran = xr.open_dataset(out / "results.nc").load()
    ref = xr.open_dataset(finished[1] / "results.nc").load()
    xr.testing.assert_identical(without_run_seconds(ran), without_run_seconds(ref))
    assert Simulation.load(out / "state.npz").n == CONFIG["cell"]["particles"]
    assert not list(out.glob(".*.tmp"))
    bad = _command("run", config_file, "-o", tmp_path / "bad", "--set", "run.settle=-1")
    assert bad.returncode == 2 and "run.settle" in bad.stderr and "Traceback" not in bad.stderr
    assert _command().returncode == 2  # no command: the help, exit code 2


def test_the_command_exits_as_usual_while_a_thread_it_started_is_at_work():
    import threading

    from granflow import cli

    release = threading.Event()
    worker = threading.Thread(target=release.wait)  # not a daemon: the exit must wait for it
    worker.start()
    try:
        with pytest.raises(SystemExit) as end:
            cli._exit(3)
        assert end.value.code == 3
    finally:
        release.set()
        worker.join()
