"""Averages a researcher can trust: sampled in time, lengths in strain, convergence judged on
what is measured, an error bar on every result, runs that can be extended.

The cases with a known answer:

* a recorded trajectory (collision by collision) gives the exact time average of the disks'
  <v^2>: the run's samples on its time grid reproduce it within their sampling error;
* a freely cooling box: the mean over equal collision counts weights the hot early moments
  (collisions are frequent then), the time grid does not;
* synthetic AR(1) series: the exact standard error of their mean is known;
* a straight line's strain integral, exact for a piston moving at constant speed;
* extending a finished run must give, variable by variable, the run that asked for the longer
  average from the start.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import xarray as xr

from granflow.config import Material, load_config
from granflow.errors import GranflowError
from granflow.flows.box import box_simulation
from granflow.flows.convergence import drift, drift_test
from granflow.flows.couette import ConvergenceWarning, CouetteRun, couette_simulation
from granflow.flows.schedule import RateMeter, TimeGrid, strain_increment
from granflow.flows.window import AveragingWindow
from granflow.measure.blocking import block_error
from granflow.runner import run_config
from granflow.simulation import Simulation

SMALL = {
    "cell": {"kind": "couette", "particles": 150, "length": 30.0, "wall": "B",
             "normal_stress": 0.005, "start_solid_fraction": 0.5},
    "run": {"seed": 3, "settle": 40, "average": 40, "strips": 10, "settle_strain": 0,
            "average_strain": 0},
    "output": {"checkpoint_every": 15, "snapshot": False},
}  # fmt: skip
REQUIRED_ERRORS = (
    "f_xy", "f_yy", "friction", "S", "S_prime", "nu_bulk", "H", "sigma_yy", "sigma_xy",
    "T_bulk", "sigma_xy_bulk", "sigma_yy_bulk", "tc_fraction",
)  # fmt: skip


def quiet_run(config, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return CouetteRun(config).run(**kw)


def _without_run_seconds(ds):
    ds = ds.copy()
    ds.attrs.pop("run_seconds", None)
    return ds


# ============================================================== the schedule


def test_time_grid_lands_on_the_same_instants_however_it_is_reached():
    grid = TimeGrid(0.1, 0.3)
    instants = []
    for _ in range(1000):
        instants.append(grid.next)
        grid.advance()
    # computed afresh from start + k step, never by adding steps (no drift of round-off)
    assert instants == [0.1 + (k + 1) * 0.3 for k in range(1000)]
    assert grid.due(grid.next - 1e-14 * grid.next) and not grid.due(grid.next - 1e-6)
    with pytest.raises(ValueError):
        TimeGrid(0.0, 0.0)


def test_rate_meter_is_a_weighted_ratio_of_collisions_to_time():
    meter = RateMeter(n=10, memory=5.0)
    assert math.isnan(meter.rate)
    meter.add(100.0, 2.0, interval=10.0)  # 10 collisions per disk in 2 time units
    assert meter.rate == pytest.approx(5.0)
    meter.add(50.0, 10.0, interval=5.0)
    keep = math.exp(-1.0)
    assert meter.rate == pytest.approx((keep * 100 + 50) / (10 * (keep * 2 + 10)))


def test_strain_of_a_moving_piston_is_the_integral_of_U_over_H():
    # H(t) = h0 + V t: integral of U / H dt = (U / V) ln(h1 / h0), and U t / H at rest
    for h0, h1, dt in ((40.0, 30.0, 50.0), (20.0, 20.5, 3.0), (10.0, 10.0, 7.0)):
        t = np.linspace(0.0, dt, 200_001)
        numeric = np.trapezoid(1.0 / (h0 + (h1 - h0) * t / dt), t)
        assert strain_increment(1.0, dt, h0, h1) == pytest.approx(numeric, rel=1e-9)
    assert strain_increment(2.0, 0.0, 5.0, 5.0) == 0.0


# ============================================================== sampling in time


@pytest.fixture(scope="module")
def recorded():
    """A fixed-gap type-B flow of the issue's case, e_p = 0.5, nu = 0.6 (400 disks, L = 40),
    averaged over 200 collisions per particle, and the same trajectory replayed collision by
    collision over the averaging window (a fixed gap and a fixed tc: where the run stops
    does not change the trajectory)."""
    n, length, nu = 400, 40.0, 0.6
    config = load_config({
        "cell": {"kind": "couette", "particles": n, "length": length, "wall": "B",
                 "gap": n * math.pi / (length * nu)},
        "material": {"restitution": 0.5},
        "run": {"seed": 3, "settle": 100, "settle_strain": 0, "average": 200,
                "average_strain": 0, "tc": 1e-6, "strips": 10},
        "output": {"snapshot": False},
    })  # fmt: skip
    # the run's changes of cell grid (couette.CROSSINGS_PAY), which the replay makes too
    grids = []
    set_cell_grid = Simulation.set_cell_grid

    def recording(sim, **grid):
        grids.append((sim.now, grid))
        set_cell_grid(sim, **grid)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(Simulation, "set_cell_grid", recording)
        run = quiet_run(config)
    ds = run.results()
    ta, tb = run.starts["average"]["time"], run.sim.now
    sim = couette_simulation(config)
    for t, grid in grids:
        if t <= ta:
            sim.run(time_span=t - sim.now, chunk=1e9)
            assert sim.now == t
            sim.set_cell_grid(**grid)
    sim.run(time_span=ta - sim.now, chunk=1e9)
    assert sim.now == ta
    times, values = [sim.now], [float(np.mean(sim.v**2))]
    later = [(t, grid) for t, grid in grids if t > ta]
    while sim.now < tb:
        stop = min([tb] + [t for t, _ in later])
        sim.run(collisions=1.0 / n, time_span=stop - sim.now, chunk=1e9)
        if later and sim.now == later[0][0]:
            sim.set_cell_grid(**later.pop(0)[1])
        times.append(sim.now)
        values.append(float(np.mean(sim.v**2)))
    # the replay is the run's trajectory: it ends where the run ended
    np.testing.assert_array_equal(sim.velocities(), run.sim.velocities())
    return run, ds, np.array(times), np.array(values)


def test_samples_are_at_equal_intervals_of_time(recorded):
    run, ds, _, _ = recorded
    window = run.window.total()
    # the window spans exactly its samples: K intervals of the fixed sampling time
    assert int(ds["samples"]) == run.samples == int(window["n_samples"])
    assert float(window["time"]) == pytest.approx(run.samples * run.sample_dt, rel=1e-12)
    assert float(ds["averaging_time"]) == pytest.approx(float(window["time"]), rel=1e-12)


def test_sampled_mean_equals_the_time_average_of_the_recorded_trajectory(recorded):
    run, ds, times, values = recorded
    n = run.sim.n
    tau = times[-1] - times[0]
    exact = float(np.sum(values[:-1] * np.diff(times)) / tau)
    # the run's mean of v^2 over its samples, from its strip sums (the area weights of a disk
    # add up to 1, so sum_k n_k (<v'^2>_k + <v>_k^2) is the mean over disks)
    sampled = float(np.sum(ds["n_disks"] * (ds["vv"] + ds["v"] ** 2)) / n)
    # the error of sampling: each sample against the time average over its own interval
    grid = times[0] + run.sample_dt * np.arange(1, run.samples + 1)
    cumulative = np.concatenate([[0.0], np.cumsum(values[:-1] * np.diff(times))])

    def integral(t):
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 1)
        return cumulative[k] + values[k] * (t - times[k])

    at_grid = values[np.clip(np.searchsorted(times, grid, side="right") - 1, 0, None)]
    assert sampled == pytest.approx(float(at_grid.mean()), rel=1e-12)
    interval_means = np.diff(integral(np.concatenate([[times[0]], grid]))) / run.sample_dt
    err = block_error(at_grid - interval_means).error
    assert abs(sampled - exact) < 3.0 * err, (sampled, exact, err)
    # and that error is small: a few tenths of a per cent here
    assert err < 0.005 * exact


def test_collision_count_sampling_weights_the_hot_moments():
    # A freely cooling box (e_p = 0.9, smooth, 400 disks, nu = 0.3) recorded collision by
    # collision over 40 collisions per disk: T falls from 2 to about 0.05. Collisions come
    # fastest while it is hot, so a mean over equal collision counts is far above the time
    # average (measured: +63 %); a mean over a time grid is within the grid's own Riemann
    # error, one interval's fall of a decreasing T (measured: -1.6 %, bound 3.1 %).
    material = Material(restitution=0.9, tangential_restitution=-1.0)
    sim = box_simulation(400, 0.3, material=material, seed=4)
    n = sim.n
    times, temps, counts = [sim.now], [float(np.var(sim.u) + np.var(sim.v))], [0]
    while sim.collisions_per_particle < 40:
        sim.run(collisions=1.0 / n, chunk=1e9)
        times.append(sim.now)
        temps.append(float(np.var(sim.u) + np.var(sim.v)))
        counts.append(sim.increments)
    times, temps, counts = np.array(times), np.array(temps), np.array(counts)
    tau = times[-1] - times[0]
    exact = float(np.sum(temps[:-1] * np.diff(times)) / tau)
    k = 200
    grid = times[0] + tau / k * np.arange(1, k + 1)
    on_grid = temps[np.searchsorted(times, grid, side="right") - 1].mean()
    every = 80  # 0.2 collisions per disk, the old schedule
    marks = every * np.arange(1, counts[-1] // every + 1)
    by_count = temps[np.searchsorted(counts, marks)].mean()
    riemann = (temps[0] - temps[-1]) / k  # a decreasing function: the right sum's bound
    assert abs(on_grid - exact) <= riemann
    assert by_count > exact * 1.3


# ============================================================== the window and its errors


def test_window_records_merge_in_pairs_and_add_up():
    window = AveragingWindow({"x": (), "one": (2,)}, max_records=8)
    window.open(np.zeros(3))
    total = np.zeros(3)
    rng = np.random.default_rng(1)
    for k in range(1, 203):
        total = total + np.array([rng.normal(), 1.0, 2.0])
        window.sampled(total)
        # between max_records and twice as many records, of 2^p samples each
        assert window.n_records <= 16
        if k >= 16:
            assert window.n_records >= 8
    assert window.record_len == 16
    rec = window.records()
    # the records cover the window: their sums are the totals, every sample counted once
    np.testing.assert_allclose(rec.sum(axis=0), total, rtol=1e-12)
    assert np.all(rec[:-1, 1] == window.record_len)
    assert window.record_len <= rec[-1, 1] < 2 * window.record_len  # the unfinished one joined
    parts = window.parts(4)
    assert sum(p["one"][0] for p in parts) == 202


def _ar1(rng, n, phi):
    x = np.empty(n)
    x[0] = rng.normal() / math.sqrt(1 - phi * phi)
    noise = rng.normal(size=n)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + noise[k]
    return x


def test_window_error_of_an_ar1_mean_is_the_exact_one():
    # AR(1) with phi = 0.9: the standard error of the mean of n samples is, for n >> tau,
    # sqrt(var / n * (1 + phi) / (1 - phi)), var = 1 / (1 - phi^2). Each window keeps 256 to
    # 512 records, and blocks the pseudovalues of its records; over 8 series the mean error
    # is within 10 % of the exact one, and every single one within 30 %.
    rng = np.random.default_rng(7)
    n, phi = 2**15, 0.9
    exact = math.sqrt(1.0 / (1 - phi * phi) / n * (1 + phi) / (1 - phi))
    errors = []
    for _ in range(8):
        x = _ar1(rng, n, phi)
        window = AveragingWindow({"x": (), "n": ()})
        window.open(np.zeros(2))
        cumulative = np.column_stack([np.cumsum(x), np.arange(1, n + 1)])
        for row in cumulative:
            window.sampled(row)
        est = window.estimate(lambda s: {"mean": s["x"] / s["n"], "ratio": s["x"] / s["n"]})
        assert est.value["mean"] == pytest.approx(x.mean(), rel=1e-9, abs=1e-12)
        errors.append(est.error["mean"])
    errors = np.array(errors)
    assert np.mean(errors) == pytest.approx(exact, rel=0.10), errors / exact
    assert np.all(np.abs(errors / exact - 1.0) < 0.30), errors / exact


def test_window_error_of_a_ratio_matches_its_scatter():
    # F = sum a / sum b with a and b correlated AR(1) series: the spread of F over 40
    # independent windows against the mean of the errors each window reports (the error of
    # that spread itself is 1 / sqrt(2 * 39) = 11 %, so 30 % is nearly three of those)
    rng = np.random.default_rng(11)
    n = 4096
    values, errors = [], []
    for _ in range(40):
        common = _ar1(rng, n, 0.8)
        a = 10.0 + common + 0.5 * rng.normal(size=n)
        b = 5.0 + 0.3 * common + 0.2 * rng.normal(size=n)
        window = AveragingWindow({"a": (), "b": ()})
        window.open(np.zeros(2))
        for row in np.column_stack([np.cumsum(a), np.cumsum(b)]):
            window.sampled(row)
        est = window.estimate(lambda s: {"r": s["a"] / s["b"]})
        values.append(est.value["r"])
        errors.append(est.error["r"])
    assert np.std(values, ddof=1) == pytest.approx(np.mean(errors), rel=0.30)


# ============================================================== the drift test


def test_drift_test_passes_steady_series_and_fails_drifting_ones():
    # 400 values of a correlated series (AR(1), phi = 0.8: about 9 values make one
    # independent one; relative noise 1 %) about 1: its fluctuations must not read as a drift
    # (the blocking of the residuals widens the error by the statistical inefficiency); the
    # same series with a rise of 10 % across the window must fail. (A window only a few
    # correlation times long cannot tell a fluctuation from a drift: hence the judging
    # window's least lengths.)
    rng = np.random.default_rng(3)
    t = np.arange(400.0)
    passed_steady = passed_drifting = 0
    for _ in range(40):
        noise = 0.01 * math.sqrt(1 - 0.8**2) * _ar1(rng, t.size, 0.8)
        steady = drift_test("H", t, 1.0 + noise)
        rising = drift_test("H", t, 1.0 + noise + 0.10 * t / t[-1])
        passed_steady += steady.passed
        passed_drifting += rising.passed
        d, se, _ = drift(t, 1.0 + noise + 0.10 * t / t[-1])
        assert d == pytest.approx(0.10, abs=5 * se)
    assert passed_steady >= 38
    assert passed_drifting == 0


# ============================================================== every result with its error


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("small")
    return run_config(SMALL, out, log=lambda message: None), out


def test_every_reported_scalar_and_profile_has_an_error(small):
    ds, _ = small
    for name in REQUIRED_ERRORS:
        err = ds[f"{name}_err"]
        assert err.ndim == 0 and np.isfinite(float(err)) and float(err) >= 0.0, name
        assert err.attrs["units"] == ds[name].attrs["units"], name
    for name in ("u", "nu", "T", "uu", "vv", "ww", "omega", "pc_yx", "pk_xy"):
        err = ds[f"{name}_err"]
        assert err.dims == ("y",) and np.all(np.isfinite(err.values)), name
        assert np.all(err.values >= 0.0), name
    # the error of a ratio is propagated, not copied: f_xy = sigma_xy / shear_rate^2, so to
    # first order its relative error lies between |r_s - 2 r_g| (fully correlated) and
    # r_s + 2 r_g (anti-correlated), and it is neither the stress's nor the rate's alone
    rel = {k: float(ds[f"{k}_err"]) / abs(float(ds[k])) for k in ("f_xy", "sigma_xy", "shear_rate")}
    low = abs(rel["sigma_xy"] - 2.0 * rel["shear_rate"])
    high = rel["sigma_xy"] + 2.0 * rel["shear_rate"]
    assert 0.95 * low <= rel["f_xy"] <= 1.05 * high  # (5 %: the jackknife is not linearised)
    assert rel["f_xy"] != rel["sigma_xy"] and rel["f_xy"] != 2.0 * rel["shear_rate"]
    # each phase's length in strain, time and collisions per particle
    for phase in ("settling", "averaging"):
        assert float(ds[f"{phase}_strain"]) > 0.0
        assert float(ds[f"{phase}_time"]) > 0.0
    assert float(ds["settling_collisions_per_particle"]) == pytest.approx(40.0, abs=0.01)
    assert float(ds["strain"]) == pytest.approx(
        float(ds["settling_strain"]) + float(ds["averaging_strain"]), rel=1e-12
    )


def test_strain_is_the_time_integral_of_U_over_H(small):
    ds, _ = small
    # the settling history records H at every control step: the trapezoid rule over it
    # approximates the exact piecewise integral the run keeps
    t = ds["settle_time"].values
    h = ds["settle_H"].values
    strain = ds["settle_strain"].values
    approx = strain[0] + np.trapezoid(1.0 / h, t)
    assert strain[-1] == pytest.approx(approx, rel=0.01)
    assert strain[0] == pytest.approx(t[0] / h[0], rel=0.05)


def test_tc_duration_is_fixed_while_averaging_and_its_share_reported(small):
    ds, out = small
    from granflow.flows.base import load_checkpoint

    run = load_checkpoint(out / "checkpoint.gfc")
    assert (
        run.sim.prm[13]
        == float(ds["tc"])
        == pytest.approx(run.tc_relative * float(ds["enskog_time"]), rel=1e-12)
    )
    total = run.window.total()["counts"]
    assert float(ds["tc_fraction"]) == pytest.approx(total[3] / total[0], rel=1e-12)


def test_summary_prints_value_and_error(small):
    from rich.console import Console

    from granflow import cli

    ds, out = small
    console = Console(record=True, width=200)
    cli._summary(ds, out, screen=console)
    text = console.export_text()
    assert "f_xy" in text and "+-" in text
    assert "averaged over a strain of" in text


# ============================================================== dense states on the default budget


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [0.01, 0.05])
def test_stress_control_reaches_dense_states_on_the_default_budget(sigma):
    # On the budget of collisions per particle alone (500 + 500) a type-B flow at sigma_N =
    # 0.01, e_p = 0.5, N = 400 reached a quarter of its normal stress. With the phases' least
    # strains (50 + 100 by default) the control reaches it from the default start: measured
    # sigma_yy / sigma_N = 1.000 +- 0.02 at nu_bulk = 0.69 (0.01) and 0.99 +- 0.014 at 0.745
    # (0.05, 6.7e5 collisions per particle)
    config = load_config({
        "cell": {"kind": "couette", "particles": 400, "length": 40.0, "wall": "B",
                 "normal_stress": sigma},
        "material": {"restitution": 0.5, "wall_restitution": 0.8},
        "run": {"seed": 1, "progress": False},
    })  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        ds = CouetteRun(config).run().results()
    err = float(ds["sigma_yy_err"])
    assert abs(float(ds["sigma_yy"]) - sigma) <= max(3.0 * err, 0.01 * sigma)
    assert int(ds["stress_target_met"]) == 1
    assert float(ds["nu_bulk"]) > 0.65
    assert float(ds["settling_strain"]) >= 50.0 * (1.0 - 1e-9)


# ============================================================== flags and warnings


def test_a_run_that_averaged_too_early_says_so():
    config = load_config(SMALL, ["run.settle=5", "cell.start_solid_fraction=0.3"])
    with pytest.warns(ConvergenceWarning, match="raise run.settle"):
        run = CouetteRun(config).run()
    ds = run.results()
    assert int(ds["converged"]) == 0
    assert math.isnan(float(ds["converged_at"]))
    assert "averaged before the settling had converged" in ds.attrs["warnings"]
    # the gap was still closing from its loose start: the stress missed sigma_N, flagged
    assert int(ds["stress_target_met"]) == 0
    assert "missed the normal stress" in ds.attrs["warnings"]


# ============================================================== extending a run


@pytest.mark.parametrize("key", ["run.average", "run.average_strain"])
def test_extended_run_equals_the_longer_run(tmp_path, key):
    longer = "run.average=70" if key == "run.average" else "run.average_strain=12"
    logs = []
    whole = run_config(load_config(SMALL, [longer]), tmp_path / "whole", log=logs.append)
    short = tmp_path / "short"
    run_config(SMALL, short, log=logs.append)
    extended = run_config(load_config(SMALL, [longer]), short, resume=True, log=logs.append)
    assert any("extending the averaging" in line for line in logs)
    a, b = _without_run_seconds(whole), _without_run_seconds(extended)
    assert sorted(a.variables) == sorted(b.variables)
    for name in a.variables:
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name
    xr.testing.assert_identical(a, b)
    on_disk = [xr.load_dataset(p / "results.nc") for p in (tmp_path / "whole", short)]
    xr.testing.assert_identical(*(_without_run_seconds(d) for d in on_disk))


def test_resume_refuses_any_other_change_naming_the_setting(small):
    _, out = small
    with pytest.raises(GranflowError, match=r"cell\.normal_stress.*only run\.average"):
        run_config(load_config(SMALL, ["cell.normal_stress=0.006"]), out, resume=True)
    with pytest.raises(GranflowError, match=r"run\.average = 30 is shorter"):
        run_config(load_config(SMALL, ["run.average=30"]), out, resume=True)
    with pytest.raises(GranflowError, match=r"run\.sample_every"):
        run_config(load_config(SMALL, ["run.sample_every=0.3"]), out, resume=True)
