"""granflow reproduce: the figure registry, the paper's studies, the stress unit, the
measures the scorecard reads, and the command end to end (figure 1 without runs; figure 14
in quick mode on a one-worker cluster, twice: the second call runs nothing)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from granflow.cli import app
from granflow.config import load_config
from granflow.errors import GranflowError
from granflow.flows.couette_cell import PAPER_STRESS_FACTOR, square_lattice
from granflow.reproduce import CLAIMS, FIGURES, STUDIES, parse_figures, reproduce
from granflow.reproduce.analysis import (
    central_share,
    maxwellian_distance,
    peaks,
    seed_mean,
    spearman,
    wall_slip,
)
from granflow.reproduce.studies import QUICK, _largest_start, study_sweep
from granflow.sweep import load_sweep

# --------------------------------------------------------------------------------------------
# the registry


def test_the_registry_covers_figures_1_to_17():
    assert sorted(FIGURES) == list(range(1, 18))
    stems = [spec.stem for spec in FIGURES.values()]
    assert len(set(stems)) == 17
    for number, spec in FIGURES.items():
        assert spec.number == number
        assert re.fullmatch(rf"fig{number:02d}_[a-zA-Z0-9_]+", spec.stem)
        assert spec.caption and spec.finding and spec.title
        assert set(spec.studies) <= set(STUDIES), spec.studies


def test_every_claim_names_known_figures_and_studies():
    keys = [c.key for c in CLAIMS]
    assert len(set(keys)) == len(keys)
    for claim in CLAIMS:
        assert set(claim.figures) <= set(FIGURES)
        assert set(claim.studies) <= set(STUDIES)
        assert claim.text and claim.criterion


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_every_study_is_a_valid_sweep_full_and_quick(name):
    full = load_sweep(study_sweep(name))
    quick = load_sweep(study_sweep(name, quick=True))
    # quick keeps the first seed of each point, and every other point of a long series
    first = [p for p in full.points if "run.seed" not in p.values
             or p.values["run.seed"] == full.seeds[0]]  # fmt: skip
    if full.mode == "zip" and len(first) > QUICK["thin_above"]:
        picks = sorted({*range(0, len(first), 2), len(first) - 1})
        first = [first[i] for i in picks]
    if full.mode == "grid":
        assert len(quick.points) <= len(first)
        first = [min(first, key=lambda a, b=b: abs(a.config.cell.particles / 2
                                                    - b.config.cell.particles))
                 for b in quick.points]  # fmt: skip
    assert len(quick.points) == len(first)
    for a, b in zip(first, quick.points, strict=True):
        assert a.config.run.seed == b.config.run.seed
        ca, cb = a.config, b.config
        # quick: half L and half N (H and nu kept), a tenth of the settling and averaging
        assert cb.cell.length == pytest.approx(QUICK["size"] * ca.cell.length)
        assert abs(cb.cell.particles - QUICK["size"] * ca.cell.particles) <= 0.5
        assert cb.run.settle == pytest.approx(QUICK["run"] * ca.run.settle)
        assert cb.run.average == pytest.approx(QUICK["run"] * ca.run.average)
        assert cb.run.sample_every == pytest.approx(QUICK["sampling"] * ca.run.sample_every)
        assert cb.measure.every == pytest.approx(QUICK["sampling"] * ca.measure.every)
        # quick: no lengthening past the (shortened) lengths
        assert cb.run.settle_limit is None and cb.run.average_limit is None
        if cb.cell.gap is None:
            assert cb.cell.start_solid_fraction <= ca.cell.start_solid_fraction


def test_the_largest_start_lattice_fits_and_one_step_more_does_not():
    for n, length, wanted in ((285, 40.0, 0.745), (142, 20.0, 0.745), (209, 30.0, 0.73)):
        nu = _largest_start(n, length, wanted)
        assert nu <= wanted
        assert square_lattice(n, length, n * math.pi / (length * nu)).spacing >= 2.0
        if nu < wanted:
            denser = nu + 0.001
            lattice = square_lattice(n, length, n * math.pi / (length * denser))
            assert lattice.spacing < 2.0 * (1.0 + 1e-9)


# --------------------------------------------------------------------------------------------
# the paper's stress unit


def _cell(**stress):
    return {"cell": {"kind": "couette", "particles": 60, "length": 20.0, "wall": "B",
                     "start_solid_fraction": 0.4, **stress},
            "run": {"seed": 4, "settle": 20.0, "average": 20.0, "strips": 5, "progress": False},
            "output": {"snapshot": False}}  # fmt: skip


def test_normal_stress_paper_is_two_pi_times_granflow_unit():
    assert PAPER_STRESS_FACTOR == 2.0 * math.pi
    cfg = load_config(_cell(normal_stress_paper=1e-3))
    assert cfg.cell.target_normal_stress == 2.0 * math.pi * 1e-3
    assert cfg.cell.stress_control
    again = load_config(cfg.to_dict())  # the resolved config reads back
    assert again == cfg and again.cell.normal_stress is None
    plain = load_config(_cell(normal_stress=0.02))
    assert plain.cell.target_normal_stress == 0.02


def test_a_run_in_the_paper_unit_is_the_run_in_granflow_unit():
    from granflow.flows.couette import CouetteRun

    paper = CouetteRun(load_config(_cell(normal_stress_paper=1.5e-3))).run().results()
    ours = CouetteRun(load_config(_cell(normal_stress=PAPER_STRESS_FACTOR * 1.5e-3)))
    ours = ours.run().results()
    for name in ("sigma_yy", "H", "nu_bulk", "f_yy"):
        assert float(paper[name]) == float(ours[name])  # the same trajectory, bit for bit
    assert paper.attrs["config.cell.normal_stress_paper"] == 1.5e-3


# --------------------------------------------------------------------------------------------
# the measures the scorecard reads, on cases with known answers


def test_seed_mean_is_the_mean_with_the_standard_error():
    ds = xr.Dataset({"a": (("point", "seed"), [[1.0, 3.0], [2.0, 2.0]]),
                     "a_err": (("point", "seed"), [[0.1, 0.1], [5.0, 5.0]]),
                     "samples": (("point", "seed"), [[10, 20], [1, 2]]),
                     "point_dir": (("point", "seed"), [["p0s1", "p0s2"], ["p1s1", "p1s2"]])},
                    coords={"seed": [1, 2]})  # fmt: skip
    red = seed_mean(ds)
    assert "seed" not in red.dims
    np.testing.assert_allclose(red["a"], [2.0, 2.0])
    # point 0: the spread over seeds, s / sqrt(2) = 1; point 1: the runs' own errors,
    # sqrt(5^2 + 5^2) / 2, are larger than a spread of zero
    np.testing.assert_allclose(red["a_err"], [1.0, math.sqrt(50.0) / 2.0])
    np.testing.assert_array_equal(red["samples"], [30, 3])
    assert red["point_dirs"].values.tolist() == [["p0s1", "p0s2"], ["p1s1", "p1s2"]]


def test_seed_mean_counts_only_the_seeds_with_a_value():
    # a seed that failed or was not averaged holds NaN: the mean and its error are those of
    # the others (one seed: its own error; two: the larger of spread and own errors)
    ds = xr.Dataset({"a": (("point", "seed"), [[1.0, np.nan, 3.0], [4.0, np.nan, np.nan]]),
                     "a_err": (("point", "seed"), [[0.1, np.nan, 0.1], [0.3, np.nan, np.nan]])},
                    coords={"seed": [1, 2, 3]})  # fmt: skip
    red = seed_mean(ds)
    np.testing.assert_allclose(red["a"], [2.0, 4.0])
    np.testing.assert_allclose(red["a_err"], [math.sqrt(2.0) / math.sqrt(2.0), 0.3])


def test_with_error_gives_the_error_one_digit_and_the_value_one_decimal_more():
    from granflow.reproduce.analysis import with_error

    assert with_error(19.4939, 0.134) == "19.49 ± 0.1"
    assert with_error(0.48772, 0.0021) == "0.4877 ± 0.002"
    assert with_error(36.221, 0.9) == "36.22 ± 0.9"
    assert with_error(2.5e-4, 3e-5) == "0.00025 ± 3e-05"
    assert with_error(1.5, math.nan) == "1.5" and with_error(math.nan, 0.1) == "-"


def _maxwellian_point(f):
    x = np.arange(0.05, 4.0, 0.1)
    return xr.Dataset({"f_X": ("X", f(x))}, coords={"X": x})


def test_maxwellian_distance_is_zero_for_the_maxwellian_and_large_far_from_it():
    x = np.arange(0.05, 4.0, 0.1)
    exact = (np.exp(-((x - 0.05) ** 2)) - np.exp(-((x + 0.05) ** 2))) / 0.1
    # zero but for half the Maxwellian's mass beyond the last bin, exp(-16) / 2
    assert maxwellian_distance(_maxwellian_point(lambda _: exact)) == pytest.approx(
        0.5 * math.exp(-16.0), rel=1e-6
    )
    spike = np.where(np.isclose(x, 0.95), 10.0, 0.0)  # all at X = 1: two disks per strip
    assert maxwellian_distance(_maxwellian_point(lambda _: spike)) > 0.7


def test_spearman_and_peaks():
    x = np.linspace(0.0, 1.0, 7)
    assert spearman(x, x**3) == pytest.approx(1.0)
    assert spearman(x, -np.exp(x)) == pytest.approx(-1.0)
    assert math.isnan(spearman([1.0, 2.0], [1.0, 2.0]))
    s = np.linspace(0.0, 10.0, 401)
    layered = 1.0 + sum(np.exp(-((s - 2.0 * k) ** 2) / 0.02) for k in (1, 2, 3))
    found = peaks(s, layered, above=1.0, prominence=0.2)
    np.testing.assert_allclose(found, [2.0, 4.0, 6.0], atol=0.05)


def test_slip_and_central_share_of_known_profiles():
    yh = (np.arange(20) + 0.5) / 20.0
    linear = xr.Dataset({"u": ("y_over_H", yh)}, coords={"y_over_H": yh})
    assert central_share(linear) == pytest.approx(0.5)
    assert float(wall_slip(linear)) == pytest.approx(0.025)
    plug = xr.Dataset({"u": ("y_over_H", np.where(yh < 0.1, yh, np.where(yh > 0.9, yh, 0.5)))},
                      coords={"y_over_H": yh})  # fmt: skip
    assert central_share(plug) == pytest.approx(0.0)


# --------------------------------------------------------------------------------------------
# the command


def test_unknown_figures_are_one_line_errors():
    assert parse_figures("all") == list(range(1, 18))
    assert parse_figures("fig3, 4,04") == [3, 4]
    for bad in ("18", "0", "x", "fig", "3,99", ""):
        with pytest.raises(GranflowError, match="must be 1-17 or all"):
            parse_figures(bad)
    result = CliRunner().invoke(app, ["reproduce", "18"])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert lines == ["error: figure '18' is not valid: must be 1-17 or all"]


def test_workers_with_a_scheduler_is_one_line_error(tmp_path):
    result = CliRunner().invoke(app, ["reproduce", "3", "-o", str(tmp_path), "--workers", "2",
                                      "--scheduler", "tcp://127.0.0.1:1"])  # fmt: skip
    assert result.exit_code == 2
    assert "--workers is for the embedded cluster" in result.output
    assert len([x for x in result.output.splitlines() if x.strip()]) == 1
    assert not (tmp_path / "runs").exists()


def _outputs(outdir, stem):
    return [outdir / f"{stem}.{ext}" for ext in ("png", "pdf", "nc")]


def test_figure_1_end_to_end(tmp_path):
    report = reproduce("1", tmp_path)
    files = _outputs(tmp_path, FIGURES[1].stem)
    assert all(p.is_file() and p.stat().st_size > 0 for p in files)
    assert files[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert files[1].read_bytes()[:5] == b"%PDF-"
    data = xr.load_dataset(files[2])
    assert data.attrs["figure"] == 1 and data.attrs["config.cell.wall"] == "B"
    assert not (tmp_path / "runs").exists()  # a drawing needs no runs
    text = report.scorecard.read_text()
    assert "Figure 1" in text and FIGURES[1].stem in text


def test_a_quick_figure_end_to_end_then_reused(tmp_path, time_limit):
    with time_limit(900):
        first = reproduce("14", tmp_path, quick=True, workers=1)
    stem = FIGURES[14].stem
    files = _outputs(tmp_path, stem)
    assert all(p.is_file() and p.stat().st_size > 0 for p in files)
    data = xr.load_dataset(files[2])
    assert {"P", "g", "nu_bulk", "S_prime"} <= set(data.data_vars)
    assert np.all(np.isfinite(data["nu_bulk"])) and np.all(data["nu_bulk"] > 0)
    # P(theta) is a density over (-pi/2, pi/2]
    width = float(np.diff(data["theta"]).mean())
    np.testing.assert_allclose(data["P"].sum("theta") * width, 1.0, rtol=1e-9)
    assert first.timing["runs_done"] == 2 and first.timing["runs_reused"] == 0
    assert first.verdicts["eq10"].holds in ("yes", "partly", "no")
    results = sorted((tmp_path / "runs" / "fig14").glob("*/results.nc"))
    assert len(results) == 2
    stamps = [p.stat().st_mtime_ns for p in results]
    png_stamp = files[0].stat().st_mtime_ns

    with time_limit(300):
        second = reproduce("14", tmp_path, quick=True, workers=1)
    assert second.timing["runs_done"] == 0 and second.timing["runs_reused"] == 2
    assert [p.stat().st_mtime_ns for p in results] == stamps  # no run touched
    assert files[0].stat().st_mtime_ns > png_stamp  # but the figure is drawn again
    assert second.verdicts["eq10"] == first.verdicts["eq10"]
