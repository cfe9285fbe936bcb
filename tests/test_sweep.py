"""Sweeps on a real dask.distributed LocalCluster (two single-threaded worker processes).

Each point is a tiny Couette cell (40 disks, 10 + 10 collisions per particle, a few tenths of
a second); the runs are far too short to converge, which is logged, not fatal.
"""

from __future__ import annotations

import importlib
import io
import os
import signal
import sys
import threading
import time
import tomllib
import traceback
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import psutil
import pytest
import tomli_w
import xarray as xr
from rich.console import Console
from typer.testing import CliRunner

from granflow.cli import app
from granflow.config import load_config
from granflow.errors import ConfigError
from granflow.io import read_netcdf
from granflow.runner import run_config
from granflow.sweep import (
    ALLOWED_FAILURES,
    LOG_NAME,
    config_hash,
    finished_results,
    load_sweep,
    local_cluster,
    point_lock,
    run_point,
    run_sweep,
)

distributed = pytest.importorskip("distributed")

BASE = {
    "cell": {"kind": "couette", "particles": 40, "length": 20.0, "wall": "B",
             "normal_stress": 0.001},
    "run": {"settle": 10, "average": 10, "strips": 5},
    "output": {"snapshot": False},
}  # fmt: skip
TIME_LIMIT = 300  # seconds for one sweep, compiling included (a stalled sweep fails)
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def cluster():
    from granflow._jit import KERNEL_CACHE

    # the workers must find the kernels where this process keeps them
    before = os.environ.get("GRANFLOW_CACHE_DIR")
    os.environ["GRANFLOW_CACHE_DIR"] = str(KERNEL_CACHE.parent)
    try:
        with local_cluster(2) as c:
            yield c
    finally:
        if before is None:
            del os.environ["GRANFLOW_CACHE_DIR"]
        else:
            os.environ["GRANFLOW_CACHE_DIR"] = before


@pytest.fixture(scope="module")
def client(cluster):
    with distributed.Client(cluster) as c:
        yield c


def sweep_of(**kw):
    return {"base": BASE, **kw}


def point_dirs(outdir):
    return sorted(p for p in Path(outdir).iterdir() if p.is_dir())


def scalars(ds):
    return [n for n, v in ds.data_vars.items() if v.ndim == 0 and v.dtype.kind in "biuf"]


def started_runs(point_dir):
    """How many times the point's run started (fresh or resumed), by its sweep.log."""
    text = (Path(point_dir) / LOG_NAME).read_text()
    return sum(" started on " in line or " resumed on " in line for line in text.splitlines())


# --------------------------------------------------------------------------------------------
# Validation and naming (no cluster)


def test_every_point_is_validated_before_any_runs(tmp_path):
    bad = sweep_of(seeds=[1, 2], vary={"cell.normal_stress": [1e-3, -1.0]})
    with pytest.raises(ConfigError) as err:
        run_sweep(bad, tmp_path / "out")
    text = str(err.value)
    assert "point 2 (cell.normal_stress = -1.0, run.seed = 1)" in text, text
    assert "cell.normal_stress = -1.0 is out of range" in text, text
    assert err.value.key == "cell.normal_stress"
    assert len(text.splitlines()) == 1
    assert not (tmp_path / "out").exists()  # nothing started


@pytest.mark.parametrize(
    ("sweep", "needles"),
    [
        ({"vary": {"cell.normal_stress": [1e-3, 2e-3], "material.restitution": [0.5]},
          "mode": "zip"},
         ["same length", "cell.normal_stress has 2", "material.restitution has 1"]),
        ({"vary": {"cell.normal_stress": []}}, ["cell.normal_stress", "empty list"]),
        ({"vary": {"cell.normal_strss": [1e-3]}}, ["unknown setting cell.normal_strss",
                                                   "normal_stress"]),
        ({"vary": {"colour.red": [1]}}, ["unknown setting colour.red", "cell, material"]),
        ({"vary": {"normal_stress": [1e-3]}}, ['"normal_stress"', "section.key"]),
        ({"vary": {"cell.normal_stress": 1e-3}}, ["cell.normal_stress", "must be a list"]),
        ({"vary": {"cell.normal_stress": [1e-3, 0.001]}},
         ["points 0 (cell.normal_stress = 0.001) and 1", "same run"]),
        ({"vary": {"cell.particles": [40, 40.0]}}, ["point 1 (cell.particles = 40.0)",
                                                    "cell.particles = 40.0 is not valid"]),
        ({"seeds": [3, 3]}, ["points 0 (run.seed = 3) and 1 (run.seed = 3)", "same run"]),
        ({"seeds": [1, -2]}, ["point 1 (run.seed = -2)", "run.seed = -2 is out of range"]),
        ({"seeds": [1], "vary": {"run.seed": [2]}}, ["run.seed in [vary] or seeds"]),
        ({"vary": {"run.progress": [True, False]}}, ["run.progress does not change"]),
        ({}, ["nothing to vary"]),
        ({"mode": "cartesian", "seeds": [1]}, ['mode = "cartesian"', '"grid" or "zip"']),
        ({"moed": "zip", "seeds": [1]}, ["unknown sweep setting 'moed'", "base, mode"]),
    ],
)  # fmt: skip
def test_bad_sweeps_give_one_line_naming_the_setting(sweep, needles):
    with pytest.raises(ConfigError) as err:
        load_sweep(sweep_of(**sweep))
    text = str(err.value)
    assert len(text.splitlines()) == 1, text
    for needle in needles:
        assert needle in text, text


def test_base_file_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "base.toml").write_text(tomli_w.dumps(BASE))
    sweep = tmp_path / "cfg" / "s.toml"
    sweep.write_text('base = "base.toml"\nseeds = [1, 2]\n[vary]\ncell.normal_stress = [1e-3]\n')
    sw = load_sweep(sweep)  # nested table cell.normal_stress read as "cell.normal_stress"
    assert [p.values for p in sw.points] == [
        {"cell.normal_stress": 0.001, "run.seed": 1},
        {"cell.normal_stress": 0.001, "run.seed": 2},
    ]
    assert sw.points[1].config.run.seed == 2 and not sw.points[1].config.run.progress
    (tmp_path / "cfg" / "s2.toml").write_text('base = "nope.toml"\nseeds = [1]\n')
    with pytest.raises(ConfigError, match=r"base config .*nope\.toml does not exist"):
        load_sweep(tmp_path / "cfg" / "s2.toml")


def test_the_example_sweep_is_valid():
    sw = load_sweep(EXAMPLES / "sweep_typeB.toml")
    assert len(sw.points) == len(sw.vary["cell.normal_stress"]) * len(sw.seeds) >= 4
    assert all(p.config.cell.wall == "B" for p in sw.points)


def test_config_hash_is_canonical():
    a = load_config(BASE)
    reordered = {"output": BASE["output"], "run": dict(reversed(BASE["run"].items())),
                 "cell": {**BASE["cell"], "length": 20}}  # fmt: skip
    assert config_hash(a) == config_hash(reordered)  # key order, 20 vs 20.0
    assert config_hash(a) == config_hash(a.with_overrides(["run.progress=false"]))
    assert config_hash(a) != config_hash(a.with_overrides(["run.seed=2"]))
    assert config_hash(a) != config_hash(a.with_overrides(["material.restitution=0.6000001"]))
    names = [p.name for p in load_sweep(sweep_of(vary={"cell.normal_stress": [1e-3, 1]})).points]
    assert names[0].startswith("normal_stress=0.001-") and names[1].startswith("normal_stress=1.0-")
    assert names[0].endswith(config_hash(a.with_overrides(["run.progress=false"])))


def test_a_finished_point_is_read_not_trusted(tmp_path):
    cfg = load_config(BASE)
    out = tmp_path / "p"
    run_config(cfg, out, log=lambda m: None)
    assert finished_results(out, cfg) is not None
    assert finished_results(out, cfg.with_overrides(["run.progress=false"])) is not None
    assert finished_results(out, cfg.with_overrides(["run.seed=2"])) is None  # another config
    data = (out / "results.nc").read_bytes()
    (out / "results.nc").write_bytes(data[: len(data) // 2])  # cut short
    assert finished_results(out, cfg) is None
    (out / "results.nc").write_bytes(b"\x00" * len(data))
    assert finished_results(out, cfg) is None


def test_the_point_lock_makes_a_second_run_wait(tmp_path):
    cfg = load_config(BASE).to_dict()
    out = tmp_path / "p"
    out.mkdir()
    results = []
    with point_lock(out):
        worker = threading.Thread(target=lambda: results.append(run_point(cfg, str(out))))
        worker.start()
        time.sleep(1.5)
        assert worker.is_alive() and not (out / "config.toml").exists()  # waiting, not writing
    worker.join(TIME_LIMIT)
    assert results[0]["status"] == "done"
    assert run_point(cfg, str(out))["status"] == "skipped"  # the lock is free again
    assert started_runs(out) == 1


# --------------------------------------------------------------------------------------------
# The embedded cluster


def test_the_embedded_cluster_listens_on_loopback_only(cluster, client):
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    info = client.scheduler_info()["workers"]
    assert len(info) == 2
    assert all(addr.startswith("tcp://127.0.0.1:") for addr in info)
    assert all(w["nanny"].startswith("tcp://127.0.0.1:") for w in info.values())
    assert all(w["nthreads"] == 1 for w in info.values())
    # no dashboard unless asked for: dask's HTTP server serves only its health check
    http = f"http://127.0.0.1:{cluster.scheduler.http_server.port}"
    assert cluster.scheduler.http_server.port != 8787
    with urllib.request.urlopen(f"{http}/health", timeout=10) as reply:
        assert reply.read() == b"ok"
    for page in ("/status", "/info/main/workers.html", "/json/identity.json", "/metrics"):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(http + page, timeout=10)
        assert err.value.code == 404, page
    pids = {os.getpid(), *client.run(os.getpid).values()}
    pids |= {p.pid for p in psutil.Process().children(recursive=True)}  # nannies, workers
    listening = [
        conn.laddr
        for pid in pids
        for conn in psutil.Process(pid).net_connections(kind="inet")
        if conn.status == psutil.CONN_LISTEN
    ]
    assert listening  # the scheduler, two nannies, two workers at least
    assert len(listening) >= 5
    assert all(addr.ip == "127.0.0.1" for addr in listening), listening
    assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures) == (
        ALLOWED_FAILURES
    )
    from granflow._jit import KERNEL_CACHE

    caches = client.run(lambda: str(importlib.import_module("granflow._jit").KERNEL_CACHE))
    assert set(caches.values()) == {str(KERNEL_CACHE)}
    env = client.run(lambda: os.environ.get("GRANFLOW_CACHE_DIR"))
    assert set(env.values()) == {str(KERNEL_CACHE.parent)}


def test_the_embedded_cluster_warms_its_workers_and_keeps_dask_quiet(tmp_path, time_limit):
    from granflow import _jit

    # the kernels compiled (or loaded) and cached here first: the workers find them cached
    run_config(load_config(BASE), tmp_path / "first", log=lambda m: None)
    assert _jit.kernels_cached()

    def state(dask_worker):
        import sys

        import dask

        from granflow import sweep_worker

        warm = sweep_worker.WARM.wait(TIME_LIMIT)
        engine = sys.modules.get("granflow.engine")
        return {
            "warm": warm,
            "point_started": sweep_worker.POINT_STARTED.is_set(),
            "modules": [m for m in ("granflow.runner", "xarray", "h5netcdf", "h5py")
                        if m in sys.modules],
            "run_events_loaded": len(engine.run_events.overloads) if engine else 0,
            "callbacks": sorted(dask_worker.periodic_callbacks),
            "memory_monitor": dask_worker.memory_manager.memory_monitor_interval,
            "tick": dask.config.get("distributed.admin.tick.interval"),
            "numba_threads": os.environ.get("NUMBA_NUM_THREADS"),
        }  # fmt: skip

    before = os.environ.get("GRANFLOW_CACHE_DIR")
    os.environ["GRANFLOW_CACHE_DIR"] = str(_jit.KERNEL_CACHE.parent)
    try:
        with time_limit(TIME_LIMIT), local_cluster(1) as cluster:
            with distributed.Client(cluster) as c:
                states = list(c.run(state).values())
                pids = list(c.run(os.getpid).values())
                stealing = c.run_on_scheduler(lambda dask_scheduler: (
                    "stealing" in dask_scheduler.extensions))  # fmt: skip
    finally:
        if before is None:
            del os.environ["GRANFLOW_CACHE_DIR"]
        else:
            os.environ["GRANFLOW_CACHE_DIR"] = before
    (s,) = states
    # warm before any point ran: the runner, xarray and h5netcdf imported, the engine's
    # kernel loaded from the cache
    assert s["warm"] and not s["point_started"]
    assert s["modules"] == ["granflow.runner", "xarray", "h5netcdf", "h5py"]
    assert s["run_events_loaded"] >= 1
    # no statistical profiler, the monitors slowed, no numba thread pool beside the point
    assert "profile" not in s["callbacks"] and "heartbeat" in s["callbacks"]
    assert s["memory_monitor"] == 1.0 and s["tick"] == "1s"
    assert s["numba_threads"] == "1"
    assert not stealing  # one point per single-threaded worker: nothing to steal
    # closed: the worker process has ended
    assert not any(psutil.pid_exists(pid) for pid in pids)


def test_the_merge_warm_up_writes_beside_a_dask_client_without_errors(client, caplog):
    # where a dask client is about, xarray would lock a file it writes with a dask lock,
    # which cannot lock a file in memory (the scheduler logs errors): the warm-up does not
    # go through xarray's writer
    import logging

    from granflow.sweep_worker import warm_xarray

    assert distributed.default_client() is client
    with caplog.at_level(logging.ERROR):
        warm_xarray()
        client.run_on_scheduler(lambda: None)  # the scheduler has handled what came in
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR], caplog.text


# --------------------------------------------------------------------------------------------
# Sweeps


def test_a_variable_some_points_lack_is_merged_with_nan_at_those():
    # a chute that was not averaged (still accelerating) has no averages: the others keep
    # theirs, along with their profiles, and that point holds NaN
    from granflow.sweep import merge_results

    sw = load_sweep(sweep_of(seeds=[1, 2, 3]))
    y = np.linspace(0.5, 4.5, 5)
    results = {}
    for p in sw.points:
        seed = p.values["run.seed"]
        data = {"collisions_per_particle": ((), 10.0 * seed)}
        if seed != 2:
            data |= {"flow_rate": ((), 1.5 * seed), "u": (("y",), seed * y)}
        results[p.index] = xr.Dataset(data, coords={"y": ("y", y)} if seed != 2 else {})
    ds = merge_results(sw, results, {})
    assert ds.seed.values.tolist() == [1, 2, 3]
    assert ds.collisions_per_particle.values.tolist() == [10.0, 20.0, 30.0]
    np.testing.assert_array_equal(ds.flow_rate.values, [1.5, np.nan, 4.5])
    assert ds.u.dims == ("seed", "y")
    np.testing.assert_array_equal(ds.u.values[0], y)
    assert np.isnan(ds.u.values[1]).all()
    np.testing.assert_array_equal(ds.u.values[2], 3 * y)
    np.testing.assert_array_equal(ds.y.values, y)
    assert ds.failed.values.tolist() == [0, 0, 0]


def test_grid_with_seeds_merges_every_point(client, tmp_path, time_limit):
    sweep = sweep_of(seeds=[1, 2], vary={"cell.normal_stress": [1e-3, 3e-3],
                                         "material.restitution": [0.7]})  # fmt: skip
    with time_limit(TIME_LIMIT):
        ds = run_sweep(sweep, tmp_path, client=client)
    assert ds.f_xy.dims == ("normal_stress", "restitution", "seed")
    assert ds.normal_stress.values.tolist() == [1e-3, 3e-3]
    assert ds.restitution.values.tolist() == [0.7] and ds.seed.values.tolist() == [1, 2]
    assert ds.attrs["failed"] == 0 and ds.attrs["points_ran"] == 4
    assert len(point_dirs(tmp_path)) == 4
    # the kernels were cached and each point wrote its own files: no worker took a
    # cluster-wide lock (xarray's per-file write lock would have opened a client on it)
    assert not any(client.run(_has_client).values())
    on_disk = xr.open_dataset(tmp_path / "sweep.nc", engine="h5netcdf")
    for stress in (1e-3, 3e-3):
        for seed in (1, 2):
            here = dict(normal_stress=stress, restitution=0.7, seed=seed)
            res = read_netcdf(tmp_path / str(ds.point_dir.sel(**here).item()) / "results.nc")
            assert res.attrs["config.cell.normal_stress"] == stress
            assert res.attrs["config.run.seed"] == seed
            assert res.attrs["config.material.restitution"] == 0.7
            assert len(scalars(res)) > 20
            for name in [*scalars(res), "nu", "u", "T", "pc_xy", "P", "f_X"]:
                np.testing.assert_array_equal(ds[name].sel(**here).values, res[name].values,
                                              err_msg=name)  # fmt: skip
                np.testing.assert_array_equal(on_disk[name].sel(**here).values,
                                              res[name].values, err_msg=name)  # fmt: skip
            # y scales with each point's gap: kept per point, indexed by y / H
            np.testing.assert_array_equal(ds.y.sel(**here).values, res.y.values)
            np.testing.assert_array_equal(ds.y_over_H.values, res.y_over_H.values)
    assert ds.f_xy.sel(seed=1).values.tolist() != ds.f_xy.sel(seed=2).values.tolist()
    # the resolved sweep reads back to the same points
    again = load_sweep(tmp_path / "sweep.toml")
    assert [p.name for p in again.points] == [p.name for p in load_sweep(sweep).points]
    assert tomllib.loads((tmp_path / "sweep.toml").read_text())["points"][3]["run.seed"] == 2


def test_zip_steps_through_the_lists(client, tmp_path, time_limit):
    sweep = sweep_of(mode="zip", vary={"cell.normal_stress": [1e-3, 2e-3, 4e-3],
                                       "material.restitution": [0.7, 0.8, 0.9]})  # fmt: skip
    screen = Console(file=io.StringIO(), force_terminal=True, color_system=None, width=120)
    with time_limit(TIME_LIMIT):
        ds = run_sweep(sweep, tmp_path, client=client, progress=True, console=screen)
    bar = screen.file.getvalue()
    assert "3/3 points, 0 running, 0 failed" in bar, bar
    assert ds.f_xy.dims == ("point",) and ds.sizes["point"] == 3
    assert ds.normal_stress.dims == ("point",) and ds.restitution.dims == ("point",)
    assert len(point_dirs(tmp_path)) == 3
    for i, (stress, e) in enumerate([(1e-3, 0.7), (2e-3, 0.8), (4e-3, 0.9)]):
        res = read_netcdf(tmp_path / str(ds.point_dir[i].item()) / "results.nc")
        assert (float(ds.normal_stress[i]), float(ds.restitution[i])) == (stress, e)
        assert res.attrs["config.cell.normal_stress"] == stress
        assert res.attrs["config.material.restitution"] == e
        for name in scalars(res):
            np.testing.assert_array_equal(ds[name][i].values, res[name].values, err_msg=name)


def test_rerun_skips_finished_points_and_redoes_damaged_ones(client, tmp_path, time_limit):
    sweep = sweep_of(seeds=[1, 2, 3])
    with time_limit(TIME_LIMIT):
        first = run_sweep(sweep, tmp_path, client=client)
    dirs = {s: tmp_path / str(first.point_dir.sel(seed=s).item()) for s in (1, 2, 3)}
    mtimes = {s: (d / "results.nc").stat().st_mtime_ns for s, d in dirs.items()}
    with time_limit(TIME_LIMIT):
        second = run_sweep(sweep, tmp_path, client=client)
    assert (second.attrs["points_skipped"], second.attrs["points_ran"]) == (3, 0)
    assert {s: (d / "results.nc").stat().st_mtime_ns for s, d in dirs.items()} == mtimes
    # seed 2: results cut short; seed 3: another point's results (a foreign config)
    data = (dirs[2] / "results.nc").read_bytes()
    (dirs[2] / "results.nc").write_bytes(data[:4000])
    (dirs[3] / "results.nc").write_bytes((dirs[1] / "results.nc").read_bytes())
    with time_limit(TIME_LIMIT):
        third = run_sweep(sweep, tmp_path, client=client)
    assert (third.attrs["points_skipped"], third.attrs["points_ran"]) == (1, 2)
    assert third.attrs["points_resumed"] == 2  # from their final checkpoints
    assert (dirs[1] / "results.nc").stat().st_mtime_ns == mtimes[1]
    for name in scalars(read_netcdf(dirs[1] / "results.nc")):
        np.testing.assert_array_equal(third[name].values, first[name].values, err_msg=name)
    assert [started_runs(dirs[s]) for s in (1, 2, 3)] == [1, 2, 2]


def test_a_failing_point_is_reported_and_the_others_finish(cluster, tmp_path, time_limit):
    (tmp_path / "base.toml").write_text(tomli_w.dumps(BASE))
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text('base = "base.toml"\nseeds = [1, 2, 3]\n')
    out = tmp_path / "out"
    bad = load_sweep(sweep_file).points[1]
    (out / bad.name / "results.nc").mkdir(parents=True)  # its results cannot be written
    args = ["sweep", str(sweep_file), "-o", str(out), "--scheduler", cluster.scheduler_address,
            "--no-progress"]  # fmt: skip
    with time_limit(TIME_LIMIT):
        result = CliRunner().invoke(app, args)
    assert result.exit_code == 1, result.output
    assert "1 of 3 points failed" in result.output
    assert "point 1 (run.seed = 2)" in result.output and "results.nc" in result.output
    ds = xr.open_dataset(out / "sweep.nc", engine="h5netcdf")
    assert ds.failed.values.tolist() == [0, 1, 0]
    assert np.isnan(ds.f_xy.values[1]) and np.isfinite(ds.f_xy.values[[0, 2]]).all()
    assert "results.nc" in str(ds.error.values[1]) and ds.error.values[0] == ""
    assert "point 1 (run.seed = 2)" in ds.attrs["errors"]
    ds.close()
    (out / bad.name / "results.nc").rmdir()
    with time_limit(TIME_LIMIT):
        result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "3 points (1 run, 2 finished before" in result.output
    ds = xr.open_dataset(out / "sweep.nc", engine="h5netcdf")
    assert ds.failed.values.tolist() == [0, 0, 0] and np.isfinite(ds.f_xy.values).all()


def test_the_command_runs_an_embedded_cluster_and_closes_it(tmp_path, time_limit):
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(tomli_w.dumps({"base": BASE, "seeds": [1, 2]}))
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    with time_limit(TIME_LIMIT):
        result = CliRunner().invoke(app, ["sweep", str(sweep_file), "-o", str(tmp_path / "out"),
                                          "--workers", "1", "--no-progress"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "2 points (2 run, 0 finished before, 0 resumed) merged into" in result.output
    ds = xr.open_dataset(tmp_path / "out" / "sweep.nc", engine="h5netcdf")
    assert ds.failed.values.tolist() == [0, 0] and np.isfinite(ds.f_xy.values).all()
    assert (ds.task_seconds.values >= ds.run_seconds.values).all()
    after = {p.pid for p in psutil.Process().children(recursive=True)}
    assert after <= before  # the cluster's worker process is gone


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(
        tomli_w.dumps({"base": BASE, "vary": {"material.restitution": [0.5, 1.5]}})
    )
    for args, needle in [
        ([str(sweep_file)], "point 1 (material.restitution = 1.5): material.restitution = 1.5"),
        ([str(tmp_path / "none.toml")], "does not exist"),
        ([str(sweep_file), "--workers", "0"], "--workers = 0 is out of range"),
        ([str(sweep_file), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers"),
        ([str(sweep_file), "--dashboard", "--scheduler", "tcp://127.0.0.1:1"], "--dashboard"),
    ]:
        result = CliRunner().invoke(app, ["sweep", *args, "-o", str(tmp_path / "out")])
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], lines
    assert not (tmp_path / "out").exists()
    good = tmp_path / "good.toml"
    good.write_text(tomli_w.dumps({"base": BASE, "seeds": [1]}))
    args = ["sweep", str(good), "-o", str(tmp_path / "out"), "--scheduler", "nowhere://x"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2, result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("error: --scheduler nowhere://x: cannot connect:"), last


def test_two_runs_of_one_point_at_once_run_it_once(client, tmp_path, time_limit):
    cfg = load_config(BASE).to_dict()
    out = str(tmp_path / "p")
    futures = [client.submit(run_point, cfg, out, key=f"same-point-{k}") for k in range(2)]
    with time_limit(TIME_LIMIT):
        statuses = sorted(f.result()["status"] for f in futures)
    assert statuses == ["done", "skipped"]
    assert started_runs(out) == 1
    assert finished_results(out, load_config(cfg)) is not None
    assert not list(Path(out).glob(".*.tmp"))


def _stacks() -> str:
    """Every thread's stack in this process (run on a worker by the stall report)."""
    return "\n".join(f"thread {ident}:\n" + "".join(traceback.format_stack(frame))
                     for ident, frame in sys._current_frames().items())  # fmt: skip


def _has_client(dask_worker) -> bool:
    return dask_worker._client is not None


def _kernels_cached() -> bool:
    return importlib.import_module("granflow._jit").kernels_cached()


def _cache_state() -> dict:
    jit = importlib.import_module("granflow._jit")
    env = {k: v for k, v in os.environ.items() if k.startswith(("NUMBA", "GRANFLOW", "XDG"))}
    files = sorted(str(f.relative_to(jit.KERNEL_CACHE)) for f in jit.KERNEL_CACHE.rglob("*.nbi"))
    return {"KERNEL_CACHE": str(jit.KERNEL_CACHE), "CACHING": jit.CACHING, "env": env,
            "index files": files[:40], "of": len(files)}  # fmt: skip


def cache_report(client) -> str:
    """Each worker's kernel cache: where, whether it is written, what it holds."""
    return "\n".join(f"{w}: {state}" for w, state in client.run(_cache_state).items())


def _task_states(dask_scheduler) -> dict[str, str]:
    return {str(key): ts.state for key, ts in dask_scheduler.tasks.items()}


def stall_report(client, outdir, messages) -> str:
    """What a stalled sweep was doing: its messages, each point's files and log, the
    scheduler's task states and every worker's stacks (so that a stall explains itself)."""
    lines = [f"messages: {messages}"]
    for d in point_dirs(outdir):
        files = sorted(f.name for f in d.iterdir())
        log = (d / LOG_NAME).read_text() if (d / LOG_NAME).exists() else ""
        lock = (d / ".lock").read_text() if (d / ".lock").exists() else ""
        lines += [f"{d.name}: {files}; lock {lock.strip()!r}", log]
    try:
        lines.append(f"tasks: {client.run_on_scheduler(_task_states)}")
        lines.append(cache_report(client))
        for worker, stacks in client.run(_stacks).items():
            lines.append(f"worker {worker}:\n{stacks}")
    except Exception as err:  # the report must not hide the stall
        lines.append(f"(no scheduler or worker state: {err!r})")
    return "\n".join(lines)


def kill_a_worker_mid_sweep(client, tmp_path, time_limit):
    """Run a sweep of four points on ``client``, SIGKILL the worker running one of them once
    it has written a checkpoint, and check that every point ends present exactly once."""
    # longer points (one or two seconds each) with checkpoints, so the kill lands mid-run
    base = {"cell": {"kind": "couette", "particles": 600, "length": 60.0, "wall": "B",
                     "normal_stress": 0.001},
            "run": {"settle": 500, "average": 500, "strips": 10},
            "output": {"snapshot": False, "checkpoint_every": 50}}  # fmt: skip
    sweep = {"base": base, "seeds": [1, 2, 3, 4]}
    points = load_sweep(sweep).points
    done, messages = [], []
    runner = threading.Thread(target=lambda: done.append(
        run_sweep(sweep, tmp_path, client=client, log=messages.append)), daemon=True)  # fmt: skip
    runner.start()
    # wait for a point that has written a checkpoint but no results
    victim = None
    deadline = time.monotonic() + TIME_LIMIT
    while victim is None and time.monotonic() < deadline:
        for p in points:
            d = tmp_path / p.name
            if (d / "checkpoint.gfc").exists() and not (d / "results.nc").exists():
                victim = p
                break
        time.sleep(0.05)
    assert victim is not None
    # the victim has run its events, so its kernels are in the shared cache: the worker that
    # replaces the killed one loads them, and waits for no compilation
    assert all(client.run(_kernels_cached).values()), cache_report(client)
    # the worker holding the victim's lock is the one running it
    holder = int((tmp_path / victim.name / ".lock").read_text().split()[0])
    assert holder in client.run(os.getpid).values()
    os.kill(holder, signal.SIGKILL)
    runner.join(TIME_LIMIT)
    assert done, f"the sweep did not finish:\n{stall_report(client, tmp_path, messages)}"
    with time_limit(TIME_LIMIT):
        client.wait_for_workers(2, timeout=TIME_LIMIT)  # the nanny starts a new one
    ds = done[0]
    assert holder not in client.run(os.getpid).values()
    assert ds.attrs["failed"] == 0 and ds.failed.values.tolist() == [0, 0, 0, 0]
    assert sorted(d.name for d in point_dirs(tmp_path)) == sorted(p.name for p in points)
    assert sorted(ds.point_dir.values.tolist()) == sorted(p.name for p in points)
    assert started_runs(tmp_path / victim.name) == 2  # killed once, resumed once
    assert "resumed on" in (tmp_path / victim.name / LOG_NAME).read_text()
    assert not list(tmp_path.glob("*/.*.tmp"))  # no half-written file left behind
    # the resumed point's results equal an uninterrupted run of its config
    fresh = run_config(victim.config, tmp_path / "fresh", log=lambda m: None)
    res = read_netcdf(tmp_path / victim.name / "results.nc")
    for name in fresh.data_vars:
        np.testing.assert_array_equal(res[name].values, fresh[name].values, err_msg=name)
    return victim, messages


def test_a_worker_killed_mid_sweep_leaves_every_point_once(client, tmp_path, time_limit):
    # dask itself runs the point again (the embedded scheduler allows 10 worker deaths)
    _, messages = kill_a_worker_mid_sweep(client, tmp_path, time_limit)
    assert not any("submitting it again" in m for m in messages), messages


@pytest.mark.slow
def test_when_dask_gives_up_on_a_point_the_sweep_submits_it_again(tmp_path, time_limit):
    # a scheduler that allows no worker death at all: the killed point's future ends with
    # KilledWorker, and the sweep submits the point again
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           host="127.0.0.1", dashboard_address=None)  # fmt: skip
    with cluster, distributed.Client(cluster) as client:
        assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures) == 0
        victim, messages = kill_a_worker_mid_sweep(client, tmp_path, time_limit)
    assert f"point {victim.index}: its worker died; submitting it again" in messages, messages


@pytest.mark.slow
def test_one_worker_compiles_the_kernels_while_the_others_wait(tmp_path, time_limit, monkeypatch):
    cache = tmp_path / "cache"  # empty: every kernel is compiled afresh
    monkeypatch.setenv("GRANFLOW_CACHE_DIR", str(cache))
    messages = []
    with time_limit(2 * TIME_LIMIT), local_cluster(2) as cluster:
        with distributed.Client(cluster) as client:
            ds = run_sweep(sweep_of(seeds=[1, 2]), tmp_path / "out", client=client,
                           log=messages.append)  # fmt: skip
    assert ds.attrs["failed"] == 0
    assert sum("compiling kernels, once" in m for m in messages) == 1, messages
    assert len(list(cache.glob("kernels-*/*/engine.run_events-*.nbi"))) >= 1
    # one run compiled, the other waited and loaded the kernels: a fraction of the time
    seconds = sorted(ds.run_seconds.values.tolist())
    assert seconds[1] > 5 * seconds[0], seconds


def test_the_sweep_resumes_from_the_runner_checkpoint():
    from granflow import runner, sweep

    assert sweep.RESUME_FILES == (runner.CHECKPOINT,)


_RELEASE = threading.Event()


def _run_then_lose(config, point_dir, index=0, topic=None):
    """run_point, whose result for point 0 does not come back until the test is over (a
    module-level function: dask pickles its tasks by reference, even on threads)."""
    result = run_point(config, point_dir, index, topic)
    if index == 0:
        _RELEASE.wait()
    return result


def test_a_point_whose_result_dask_never_hands_back_is_read_from_its_file(
    tmp_path, monkeypatch, time_limit
):
    # dask can lose a rerun task's result after a worker died (seen: every point finished on
    # disk, one future pending for good); the sweep then reads the point from its results.nc
    import granflow.sweep as sweep_module

    _RELEASE.clear()
    monkeypatch.setattr(sweep_module, "run_point", _run_then_lose)
    monkeypatch.setattr(sweep_module, "LOST_GRACE", 1.0)
    monkeypatch.setattr(sweep_module, "LOST_POLL", 0.2)
    messages = []
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2,
                            dashboard_address=None) as threads:  # fmt: skip
        try:
            with time_limit(TIME_LIMIT):
                ds = run_sweep(sweep_of(seeds=[1, 2]), tmp_path, client=threads,
                               log=messages.append)  # fmt: skip
        finally:
            _RELEASE.set()
    assert ds.attrs["failed"] == 0 and ds.attrs["points"] == 2
    lost = [m for m in messages if "did not hand back its result" in m]
    assert len(lost) == 1 and lost[0].startswith("point 0:"), messages
    first = sorted(load_sweep(sweep_of(seeds=[1, 2])).points, key=lambda p: p.index)[0]
    on_disk = read_netcdf(tmp_path / first.name / "results.nc")
    assert float(ds.f_xy.values.ravel()[0]) == float(on_disk.f_xy)


_AS_COMPLETED = distributed.as_completed


class _Deaf:
    """``distributed.as_completed`` that never yields the future of point 0 (as one was seen
    to do after a worker died: the future finished, the iterator kept it for good)."""

    def __init__(self, futures):
        self._inner = _AS_COMPLETED(futures)

    def next_batch(self, block=True):
        return [f for f in self._inner.next_batch(block) if "-point-0-" not in str(f.key)]

    def __getattr__(self, name):
        return getattr(self._inner, name)


def test_a_finished_point_that_as_completed_never_yields_is_taken(
    tmp_path, monkeypatch, time_limit
):
    import granflow.sweep as sweep_module

    monkeypatch.setattr(distributed, "as_completed", _Deaf)
    monkeypatch.setattr(sweep_module, "LOST_POLL", 0.2)
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2,
                            dashboard_address=None) as threads:  # fmt: skip
        with time_limit(TIME_LIMIT):
            ds = run_sweep(sweep_of(seeds=[1, 2]), tmp_path, client=threads)
    assert ds.attrs["failed"] == 0 and ds.attrs["points"] == 2 and ds.attrs["points_ran"] == 2
    assert int(ds.failed.values.sum()) == 0
    assert all(np.isfinite(ds.f_xy.values.ravel()))
