"""The Couette cell of Campbell & Brennen (1985), sections 2 and 3.

Profiles of the type-B (no-slip) and type-A (rough) walls, the normal-stress control, the
hard-disk invariant in fixed-gap mode, the strip weights, convergence, exact restarts and the
checks of bad input. The paper's facts tested here:

* type B: "the velocity profiles show no slip at either wall, and vary linearly", "the solid
  fraction is virtually uniform across the depth", <w> "scattered about a mean value of roughly
  -U/2H" (section 3, figure 8);
* type A: "slip at both solid walls" and "low-density high-shear-rate zones near the walls",
  with a "rise in the local temperature" there (sections 3 and 7);
* the walls "move in or out" until the time-averaged normal stress equals sigma_N (section 2).

Tolerances are set from the statistical errors measured on these very runs (block averages
and the scatter between seeds); each one says where its number comes from.
"""

from __future__ import annotations

import math
import pickle
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from granflow import engine as eg
from granflow.cli import app
from granflow.config import load_config
from granflow.errors import CheckpointError, ConfigError, RunError
from granflow.flows.base import load_checkpoint
from granflow.flows.couette import ConvergenceWarning, CouetteRun
from granflow.runner import run_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TYPE_B = EXAMPLES / "couette_typeB.toml"
TYPE_A = EXAMPLES / "couette_typeA.toml"
TARGET = 0.001  # sigma_N of the example configs
GAP_TOL = 1e-9  # hard disks: a gap below -1e-9 R is an overlap, not round-off

# A small, quick cell for the tests of machinery (restarts); its physics is not examined.
SMALL = {
    "cell": {"kind": "couette", "particles": 150, "length": 30.0, "wall": "B",
             "normal_stress": 0.005, "start_solid_fraction": 0.5},
    "run": {"seed": 3, "settle": 40, "average": 40, "strips": 10, "settle_strain": 0,
            "average_strain": 0},
    "output": {"checkpoint_every": 15, "snapshot": False},
}  # fmt: skip


def example(path=TYPE_B, **sections):
    """The example config with some settings replaced: ``example(run={"settle": 5})``."""
    data = load_config(path).to_dict()
    for name, table in sections.items():
        data.setdefault(name, {}).update(table)
        data[name] = {k: v for k, v in data[name].items() if v is not None}
    return load_config(data)


class Recorder:
    """A ``CouetteRun.run`` callback that watches a run without changing it.

    At every step it checks that the run advances (a run that stops advancing fails instead
    of hanging) and, optionally, the smallest disk-disk and disk-wall gaps. At every sample of
    the averaging phase it records the time, the accumulated normal impulses on both walls, H
    and the instantaneous bulk solid fraction (for block averages), and optionally the total
    area the strips count.
    """

    def __init__(self, gaps=False, weights=False, stall_limit=10_000):
        self.gaps = gaps
        self.weights = weights
        self.stall_limit = stall_limit
        self.last = (-1, -1.0)
        self.stalled = 0
        self.steps = 0
        self.min_gap = math.inf
        self.min_wall_gap = math.inf
        self.worst_gap_at = None
        self.n_samples = 0
        self.rows = []  # (time, |J_y| lower, |J_y| upper, H, bulk nu)
        self.area_error = 0.0  # largest |sum_k nu_k A_k - N pi R^2| / (N pi R^2)

    def __call__(self, run):
        sim = run.sim
        self.steps += 1
        now = (run.cpp, sim.now)
        self.stalled = self.stalled + 1 if now == self.last else 0
        self.last = now
        if self.stalled > self.stall_limit:
            raise AssertionError(
                f"CouetteRun.run stopped advancing at {run.cpp!r} collisions per particle "
                f"(phase {run.phase}, time {sim.now!r})"
            )
        if self.gaps:
            gap, wall_gap = sim.min_gap()
            if min(gap, wall_gap) < min(self.min_gap, self.min_wall_gap):
                self.worst_gap_at = run.cpp
            self.min_gap = min(self.min_gap, gap)
            self.min_wall_gap = min(self.min_wall_gap, wall_gap)
        if run.phase != "average" or run.profiles.n_samples == self.n_samples:
            return
        self.n_samples = run.profiles.n_samples
        pos = sim.positions()
        vel = sim.velocities()
        u, v, w = vel[:, 0], vel[:, 1], sim.spins()
        h = run.height
        snap = run.profiles.instantaneous(pos[:, 1], u, v, w, run.length, h)
        yh = run.profiles.y_over_H
        margin = run.config.measure.bulk_margin
        bulk = (yh >= margin) & (yh <= 1.0 - margin)
        acc = sim.acc
        self.rows.append(
            (sim.now, abs(acc[eg.A_LO_Y]), abs(acc[eg.A_HI_Y]), h, float(np.mean(snap.nu[bulk])))
        )
        if self.weights:
            total = float(np.sum(snap.nu * run.length * np.diff(snap.edges)))
            exact = sim.n * math.pi
            self.area_error = max(self.area_error, abs(total - exact) / exact)

    # ------------------------------------------------------------- block averages
    @property
    def table(self):
        return np.asarray(self.rows)

    def stress(self, length, blocks=10):
        """Mean normal wall stress (both walls, in rho_p U^2: pi J / (L t)) over the recorded
        window and its standard error from ``blocks`` equal-time blocks."""
        t, lo, hi = self.table[:, 0], self.table[:, 1], self.table[:, 2]
        impulse = 0.5 * (lo + hi)
        edges = np.linspace(t[0], t[-1], blocks + 1)
        rates = np.diff(np.interp(edges, t, impulse)) / np.diff(edges)
        mean = (impulse[-1] - impulse[0]) / (t[-1] - t[0])
        scale = math.pi / length
        return scale * mean, scale * float(rates.std(ddof=1) / math.sqrt(blocks))

    def sample_mean(self, column, blocks=10):
        """Mean of a per-sample column (3: H, 4: bulk nu) and its block standard error."""
        x = self.table[:, column]
        parts = np.array_split(x, blocks)
        means = np.array([p.mean() for p in parts])
        return float(x.mean()), float(means.std(ddof=1) / math.sqrt(blocks))


def stress_of(rec, run, blocks=10):
    """sigma_yy (rho_p U^2, both walls) over the recorded window and its block error."""
    return rec.stress(run.length, blocks)


def run_recorded(config, **recorder):
    rec = Recorder(**recorder)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = CouetteRun(config)
        # the recorder reads the state at every sample and control step, so each is a stop
        # (the compiled loops' samples and steps give the same trajectory and results:
        # tests/test_averaging_speed.py)
        run.compiled_sampling = False
        run.compiled_control = False
        run.run(callback=rec)
    convergence = [w for w in caught if issubclass(w.category, ConvergenceWarning)]
    return run, run.results(), rec, convergence


def bulk_mask(ds, margin=0.2):
    yh = ds["y_over_H"].values
    return (yh >= margin) & (yh <= 1.0 - margin)


# ============================================================== type B: figure 4, section 3


@pytest.fixture(scope="module")
def type_b():
    """The example (L = 60, N = 600, sigma_N = 0.001, e_p = 0.6, e_w = 0.8, 2000 + 500
    collisions per particle, 20 strips); H comes out near 58 R, nu near 0.56."""
    return run_recorded(load_config(TYPE_B), weights=True)


@pytest.fixture(scope="module")
def type_a():
    """The type-A example, the same cell with rough walls."""
    return run_recorded(load_config(TYPE_A))


def test_type_b_velocity_is_linear_with_no_slip(type_b):
    _, ds, _, _ = type_b
    yh = ds["y_over_H"].values
    u = ds["u"].values  # in U
    bulk = bulk_mask(ds)
    slope, intercept = np.polyfit(yh[bulk], u[bulk], 1)
    residual = u[bulk] - (intercept + slope * yh[bulk])
    # Linear in y: the strip means scatter about the straight line by their sampling error,
    # about 0.005 U here (measured: largest residual 0.003-0.006 U over seeds 1-4); "within a
    # few per cent of U" is 0.02 U, four times that.
    assert np.max(np.abs(residual)) < 0.02, residual
    # No slip: the line extrapolated to the walls meets the walls' velocities but for the thin
    # layers next to them, which take up a few per cent of U. Over seeds 1-10 u(0) = 0.021-
    # 0.052 U (mean 0.037, standard deviation 0.010) and u(H) = 0.955-0.977 U on the engine's
    # sliding cell rows, 0.027-0.046 and 0.952-0.973 U on a grid moving as a whole (the same
    # statistics: the cells change round-off, which chaos amplifies); type-A walls, which slip,
    # give u(0) = 0.27-0.31 U. Their mean plus three standard deviations, 0.07 U, is the bound.
    assert abs(intercept) < 0.07
    assert abs(intercept + slope - 1.0) < 0.07
    # ...and the strips touching the walls move with them: their mean velocity is that of the
    # linear profile at their centres, y/H = 0.025 and 0.975, within the same 0.02 U.
    assert u[0] == pytest.approx(yh[0], abs=0.02)
    assert u[-1] == pytest.approx(yh[-1], abs=0.02)
    # the fit is the results' shear rate (least squares over the same bulk strips)
    assert float(ds["shear_rate"]) * float(ds["H"]) == pytest.approx(slope, rel=1e-9)


def test_type_b_spin_is_half_the_shear_rate(type_b):
    _, ds, _, _ = type_b
    scaled = ds["omega"].values * float(ds["H"])  # <w> / (U/H)
    # Figure 8: "scattered about a mean value of roughly -U/2H". Over seeds 1-4 the mean over
    # the strips is -0.47 to -0.48 (strip-to-strip scatter 0.03); the paper's "roughly" is
    # taken as 0.1.
    assert np.mean(scaled) == pytest.approx(-0.5, abs=0.1)
    assert np.all(scaled < 0.0)  # every strip spins with the shear (clockwise)


def test_type_b_solid_fraction_and_temperature_are_uniform(type_b):
    _, ds, _, _ = type_b
    bulk = bulk_mask(ds)
    nu = ds["nu"].values[bulk]
    temp = ds["T"].values[bulk]
    # Sampling errors of one strip over 500 collisions per particle, measured as the scatter
    # of each bulk strip between seeds 1-6 (relative to the bulk mean): 1.9 % for nu (range
    # 1.2-2.6 %), 6 % for T (range 4-9 %). Uniform means every bulk strip within about three
    # of those of the bulk mean: 6 % for nu, 20 % for T. (Type A fails both: its bulk nu
    # spreads by 8-10 %, its T by 22-36 %.)
    assert np.max(np.abs(nu / nu.mean() - 1.0)) < 0.06, nu
    assert np.max(np.abs(temp / temp.mean() - 1.0)) < 0.20, temp
    assert float(ds["nu_bulk"]) == pytest.approx(nu.mean(), rel=1e-12)


def test_type_b_example_converges(type_b):
    _, ds, _, convergence = type_b
    converged = float(ds["converged_at"])
    # the paper's runs converge in about 500 collisions per particle. From the example's start
    # (nu = 0.5, H0 = 62.8 R) the gap closes to about 58.5 R; the drift test of
    # granflow.flows.convergence judges the settling steady at 1040-1250 collisions per
    # particle (strain 114-137) over seeds 1-2, within the example's 2000
    assert math.isfinite(converged)
    assert 0.0 < converged <= load_config(TYPE_B).run.settle
    assert convergence == []
    # and the averaging window that follows shows no drift either
    assert int(ds["steady_while_averaging"]) == 1
    assert int(ds["converged"]) == 1


def test_strips_count_every_disk_area_exactly(type_b):
    run, ds, rec, _ = type_b
    n = run.sim.n
    # At every sample, sum_k nu_k A_k is the disks' total area N pi R^2: a disk straddling
    # strips adds exactly its area, split between them. Round-off only (a few ulp per disk).
    assert rec.n_samples == int(ds["samples"]) > 2000
    assert rec.area_error < 1e-12
    # the accumulated profile holds every disk: the mean number per strip sums to N
    assert float(ds["n_disks"].sum()) == pytest.approx(n, rel=1e-12)


def test_type_b_walls_agree_on_the_normal_stress(type_b):
    _, ds, rec, _ = type_b
    lower = float(ds["sigma_yy_lower"])
    upper = float(ds["sigma_yy_upper"])
    # Momentum balance across the gap: the two walls carry the same mean normal stress; their
    # difference is the change in the disks' y momentum over the window, divided by L tau,
    # plus the sampling noise of the impulses (the example's difference is about 1.5 %, the
    # block error of one wall's stress about 3 %).
    assert lower == pytest.approx(upper, rel=0.06)
    # the recorded impulses reproduce the results' wall stress
    sigma, _ = stress_of(rec, type_b[0])
    # (the recorder starts at the first sample, 0.2 collisions per particle into the window)
    assert sigma == pytest.approx(float(ds["sigma_yy"]), rel=0.01)


# ============================================================== type A: figure 3, section 3


def test_type_a_slips_at_both_walls(type_a, type_b):
    _, ds, _, _ = type_a
    yh = ds["y_over_H"].values
    u = ds["u"].values
    # A no-slip profile would give u = U y/H at the strip centres (0.025 and 0.975). Type-A
    # walls leave a slip there of 0.19-0.22 U (seeds 1-5, measured on sliding cell rows and on
    # a grid moving as a whole), against -0.004 to -0.001 U with
    # type-B walls; the strip means have sampling errors below 0.005 U. "Well above 0" and
    # "well below U": more than 0.05 U of slip.
    slip_lower = u[0] - yh[0]
    slip_upper = yh[-1] - u[-1]
    assert slip_lower > 0.05
    assert slip_upper > 0.05
    _, ds_b, _, _ = type_b
    assert slip_lower > ds_b["u"].values[0] - yh[0] + 0.05
    assert slip_upper > yh[-1] - ds_b["u"].values[-1] + 0.05


def test_type_a_has_dilute_hot_layers_at_the_walls(type_a, type_b):
    ratios = {}
    for name, (_, ds, _, _) in (("A", type_a), ("B", type_b)):
        yh = ds["y_over_H"].values
        centre = (yh > 0.4) & (yh < 0.6)
        nu, temp = ds["nu"].values, ds["T"].values
        ratios[name] = (
            np.array([nu[0], nu[-1]]) / nu[centre].mean(),
            np.array([temp[0], temp[-1]]) / temp[centre].mean(),
        )
    nu_a, t_a = ratios["A"]
    nu_b, t_b = ratios["B"]
    # Measured over seeds 1-4: type-A wall strips hold 0.62-0.72 of the centre's solid
    # fraction and are 2.15-3.3 times as hot; type B, 0.81-0.86 (the wall itself excludes part
    # of a strip one diameter thick) and 0.94-1.3 times. The sampling errors are about 2 %
    # (nu) and 6 % (T) of a strip.
    assert np.all(nu_a < 0.75), nu_a
    assert np.all(t_a > 2.0), t_a
    # the layers are the walls' doing: type B at the same stress has neither
    assert np.all(nu_a < nu_b - 0.05), (nu_a, nu_b)
    assert np.all(t_a > 1.5 * t_b), (t_a, t_b)


# ============================================================== normal-stress control


def _stress_check(config, tolerance_sigmas=None, tolerance=None, max_error=None):
    run, ds, rec, _ = run_recorded(config)
    sigma, err = stress_of(rec, run)
    ratio = sigma / config.cell.normal_stress
    report = (
        f"start nu {config.cell.start_solid_fraction}: sigma_yy / sigma_N = "
        f"{float(ds['sigma_yy']) / config.cell.normal_stress:.4f} (recorded {ratio:.4f} "
        f"+- {err / config.cell.normal_stress:.4f}), H = {float(ds['H']):.2f}, nu_bulk = "
        f"{float(ds['nu_bulk']):.4f}, converged_at = {float(ds['converged_at'])}"
    )
    rel_err = err / config.cell.normal_stress
    rel = abs(float(ds["sigma_yy"]) / config.cell.normal_stress - 1.0)
    if tolerance_sigmas is not None:
        assert rel < tolerance_sigmas * rel_err, report
    if tolerance is not None:
        assert rel < tolerance, report
    if max_error is not None:
        assert rel_err < max_error, "statistical error too large for the test: " + report
    return ds


@pytest.mark.parametrize("start", [0.7, 0.25], ids=["dense", "loose"])
def test_stress_control_reaches_sigma_N(start):
    # From a start far too dense (nu = 0.7, H0 = 45 R) or far too loose (nu = 0.25, H0 = 126 R)
    # the walls must move to the steady gap (about 58 R) and hold sigma_N. 1500 collisions
    # per particle of settling are three times the paper's 500; the loose start needs about
    # 1100 to close its gap. Over 1000 collisions per particle the block standard error of
    # the wall stress is 1-1.6 % (10 blocks of 100), so here the mean must agree within three
    # standard errors; the 1 % requirement needs the longer run of the slow test below.
    config = example(cell={"start_solid_fraction": start}, run={"settle": 1500, "average": 1000})
    _stress_check(config, tolerance_sigmas=3.0, max_error=0.03)


@pytest.mark.slow
@pytest.mark.parametrize("start", [0.7, 0.5, 0.25], ids=["dense", "moderate", "loose"])
def test_stress_control_holds_sigma_N_within_one_percent(start):
    # 1 % needs a long window: block averages of the wall impulses (10 blocks of 1000
    # collisions per particle) give a standard error of 0.27-0.33 % over 10^4 collisions per
    # particle (2.8-3.6 % over 500; the control's pull-back makes the error fall faster than
    # 1/sqrt(window)). The test insists on an error below 0.35 %, so that 1 % is three
    # standard errors.
    config = example(cell={"start_solid_fraction": start}, run={"settle": 2000, "average": 10000})
    _stress_check(config, tolerance=0.01, max_error=0.0035)


def test_example_stress_within_its_statistical_error(type_b):
    run, ds, rec, _ = type_b
    _, err = stress_of(rec, run)
    # 500 collisions per particle of averaging: standard error about 2.8 % (block averages)
    assert err / TARGET < 0.04
    assert abs(float(ds["sigma_yy"]) / TARGET - 1.0) < 3.0 * err / TARGET


CONTROLS = {
    "default": {"control_gain": 1.0, "control_every": 1.0, "control_memory": 20.0},
    "other": {"control_gain": 3.0, "control_every": 2.0, "control_memory": 10.0},
}


def _compare_controls(average, blocks=10):
    out = {}
    for name, control in CONTROLS.items():
        config = example(run={"settle": 500, "average": average, **control})
        run, ds, rec, _ = run_recorded(config)
        out[name] = {
            "sigma_yy": (float(ds["sigma_yy"]), stress_of(rec, run, blocks)[1]),
            "H": (float(ds["H"]), rec.sample_mean(3, blocks)[1]),
            "nu_bulk": (float(ds["nu_bulk"]), rec.sample_mean(4, blocks)[1]),
        }
        # the recorder's bulk solid fraction is the one results() reports
        assert rec.sample_mean(4)[0] == pytest.approx(float(ds["nu_bulk"]), rel=1e-9)
    # equal within three combined standard errors (block averages of each run)
    differ = []
    for key in ("sigma_yy", "H", "nu_bulk"):
        (a, ea), (b, eb) = out["default"][key], out["other"][key]
        if not abs(a - b) < 3.0 * math.hypot(ea, eb):
            differ.append(f"{key}: {a:.6g} +- {ea:.2g} (default), {b:.6g} +- {eb:.2g}")
    assert not differ, f"with {CONTROLS['other']}: " + "; ".join(differ)
    return out


def test_results_do_not_depend_on_the_control_parameters():
    # gain 1 -> 3, interval 1 -> 2, memory 20 -> 10 collisions per particle; 1000
    # collisions per particle of averaging each: block errors 1.5-1.6 % (sigma), 0.12-0.19 %
    # (H), 0.25-0.32 % (nu_bulk)
    _compare_controls(1000)


@pytest.mark.slow
def test_results_do_not_depend_on_the_control_parameters_long():
    # the same over 10^4 collisions per particle: block errors about 0.3 % (sigma), 0.09 %
    # (H), 0.12 % (nu_bulk)
    _compare_controls(10_000)


# ============================================================== fixed gap: hard disks


def _dense_fixed_gap(wall, nu):
    # 200 disks in L = 40.5: a 20-column start lattice (spacing 2.025 R) fits up to nu = 0.77
    n, length = 200, 40.5
    gap = n * math.pi / (length * nu)
    config = load_config({
        "cell": {"kind": "couette", "particles": n, "length": length, "wall": wall,
                 "gap": gap},
        "run": {"seed": 5, "settle": 150, "average": 100, "strips": 10, "settle_strain": 0,
                "average_strain": 0, "sample_strain": 1e-4, "control_memory_strain": 1e-3},
    })  # fmt: skip
    return config, gap


@pytest.fixture(scope="module", params=[("A", 0.76), ("B", 0.76), ("B", 0.6)],
                ids=lambda p: f"{p[0]}-nu{p[1]}")  # fmt: skip
def fixed_gap(request):
    wall, nu = request.param
    config, gap = _dense_fixed_gap(wall, nu)
    run, ds, rec, _ = run_recorded(config, gaps=True)
    return run, ds, rec, gap, nu


def test_no_overlap_at_any_time(fixed_gap):
    run, ds, rec, _, nu = fixed_gap
    # checked after every step: every control step (about 1 collision per particle) and every
    # sample (about 0.2 at the settling's collision rate; the strain bounds of both lowered for
    # this), over 250 collisions per particle. The sampling interval is fixed in time at the
    # end of settling, and the collision rate of a dense flow still rising then (type A at 0.76
    # under the default TC guard) packs the 100 collisions per particle of averaging into less
    # time: fewer samples and control steps (of a nominal 500 and 150: 43 and 83 there, 43-151
    # samples and 77-109 steps over seeds 5-7 and two cell grids, measured)
    assert rec.steps >= run.samples + len(run.history)
    assert run.samples > 30 and len(run.history) > 50
    assert run.cpp >= 250.0 - 1e-9
    assert rec.min_gap > -GAP_TOL, (rec.min_gap, rec.worst_gap_at)
    assert rec.min_wall_gap > -GAP_TOL, (rec.min_wall_gap, rec.worst_gap_at)
    # the run was as dense as asked (the bulk holds at least the mean solid fraction less a
    # few per cent for the walls' dilute layers) and it sheared
    assert float(ds["nu_bulk"]) > 0.95 * nu
    # 100 collisions per particle of averaging, nearly all of them between disks
    assert int(ds["pair_collisions"]) > 0.9 * 100 * run.sim.n / 2


def test_fixed_gap_keeps_H_constant(fixed_gap):
    run, ds, rec, gap, _ = fixed_gap
    # exactly, at every control step and every sample; the reported mean and spread only
    # carry the round-off of averaging 500 equal numbers
    assert run.height == gap
    assert float(ds["H"]) == pytest.approx(gap, rel=1e-14)
    assert float(ds["H_std"]) < 1e-12 * gap
    assert np.all(ds["settle_H"].values == gap)
    assert np.all(rec.table[:, 3] == gap)


# ============================================================== convergence


def test_short_settle_warns_that_the_run_has_not_converged():
    config = example(run={"settle": 5, "average": 5, "settle_strain": 0, "average_strain": 0})
    with pytest.warns(ConvergenceWarning, match="raise run.settle"):
        run = CouetteRun(config).run(callback=Recorder())
    assert math.isnan(float(run.results()["converged_at"]))


def test_convergence_is_not_claimed_far_from_the_target_stress():
    # From the dense start the gap must open from 45 R to about 58 R. Whenever the run says
    # it has converged, the averages that follow must be near the steady state: here the
    # normal stress over the next 100 collisions per particle within a factor 1.5 of sigma_N
    # (its statistical error over 100 collisions per particle is about 6 %).
    config = example(
        cell={"start_solid_fraction": 0.7}, run={"settle": 500, "average": 100, "average_strain": 0}
    )
    _, ds, _, convergence = run_recorded(config)
    ratio = float(ds["sigma_yy"]) / TARGET
    if convergence:  # warned: the user was told that the averages may not be steady
        assert math.isnan(float(ds["converged_at"]))
        return
    assert 1.0 / 1.5 < ratio < 1.5, (
        f"judged converged at {float(ds['converged_at']):.0f} collisions per particle, but "
        f"sigma_yy / sigma_N = {ratio:.3f} and H = {float(ds['H']):.2f} afterwards"
    )


# ============================================================== exact restarts


def _without_run_seconds(ds):
    ds = ds.copy()
    ds.attrs.pop("run_seconds", None)
    return ds


class Interrupt(Exception):
    pass


@pytest.mark.parametrize("stop_at", [33.0, 62.0], ids=["settling", "averaging"])
def test_resumed_run_is_bit_identical(tmp_path, stop_at):
    config = load_config(SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        whole_run = CouetteRun(config).run(callback=Recorder())
        whole = whole_run.results()

        ckpt = tmp_path / "checkpoint.gfc"
        guard = Recorder()

        def stop(run):
            guard(run)
            if run.cpp >= stop_at:
                raise Interrupt

        with pytest.raises(Interrupt):
            CouetteRun(config).run(
                callback=stop, checkpoint=lambda r: r.save_checkpoint(ckpt), checkpoint_every=15
            )
        resumed_run = load_checkpoint(ckpt)
        # the checkpoint is the last one before the interruption
        assert math.floor(stop_at / 15) * 15 <= resumed_run.cpp < stop_at
        resumed = resumed_run.run(callback=Recorder()).results()
    xr.testing.assert_identical(resumed, whole)
    for name in whole.variables:
        assert np.array_equal(resumed[name].values, whole[name].values, equal_nan=True), name
    # and the disks end where they did in the uninterrupted run, to the last bit
    a, b = whole_run.sim, resumed_run.sim
    assert a.now == b.now and a.collisions_per_particle == b.collisions_per_particle
    assert np.array_equal(a.positions(), b.positions())
    assert np.array_equal(a.velocities(), b.velocities())
    assert np.array_equal(a.spins(), b.spins())


def test_run_config_resume_is_bit_identical(tmp_path):
    config = load_config(SMALL)
    logs = []
    whole = run_config(config, tmp_path / "whole", log=logs.append)

    def stop(run):
        if run.cpp >= 50.0:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_config(config, tmp_path / "cut", progress=stop, log=logs.append)
    assert not (tmp_path / "cut" / "results.nc").exists()
    assert (tmp_path / "cut" / "checkpoint.gfc").exists()
    resumed = run_config(config, tmp_path / "cut", resume=True, log=logs.append)
    assert any("resuming from" in line for line in logs)
    xr.testing.assert_identical(_without_run_seconds(resumed), _without_run_seconds(whole))
    a = xr.load_dataset(tmp_path / "whole" / "results.nc")
    b = xr.load_dataset(tmp_path / "cut" / "results.nc")
    xr.testing.assert_identical(_without_run_seconds(a), _without_run_seconds(b))
    sa = np.load(tmp_path / "whole" / "state.npz")
    sb = np.load(tmp_path / "cut" / "state.npz")
    assert sorted(sa.files) == sorted(sb.files)
    for key in sa.files:
        x, y = sa[key], sb[key]
        if x.ndim == 2 and x.shape == y.shape:
            differ = [
                k for k in range(x.shape[1]) if x[:, k].tobytes() != y[:, k].tobytes()
            ]  # bitwise, any dtype
        else:
            differ = "all"
        assert np.array_equal(x, y, equal_nan=True), f"state.npz[{key!r}] columns {differ}"


def test_checkpoint_round_trip_preserves_the_experiment(tmp_path):
    config = load_config(SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        run = CouetteRun(config).run(callback=Recorder())
    run.save_checkpoint(tmp_path / "c.gfc")
    back = load_checkpoint(tmp_path / "c.gfc")
    assert back.cpp == run.cpp
    xr.testing.assert_identical(back.results(), run.results())
    # a pickle is never unpickled (it could run code): refused by what it is
    (tmp_path / "bad.pkl").write_bytes(pickle.dumps({"not": "a run"}))
    with pytest.raises(CheckpointError, match="is a pickle"):
        load_checkpoint(tmp_path / "bad.pkl")


# ============================================================== bad input

BAD_INPUT = [
    # (overrides on the type-B example, the setting the message must name)
    (["cell.wall=C"], "cell.wall"),
    (["cell.wall=rough"], "cell.wall"),
    (["cell.normal_stress=0"], "cell.normal_stress"),
    (["cell.normal_stress=-0.001"], "cell.normal_stress"),
    (["cell.gap=80"], "cell"),  # both gap and normal_stress
    (["cell.normal_stress=none"], "cell"),  # neither
    (["cell.normal_stress=none", "cell.gap=1.5"], "cell.gap"),  # smaller than a diameter
    (["cell.normal_stress=none", "cell.gap=20"], "cell.gap"),  # 600 disks: nu = 1.57
    (["cell.normal_stress=none", "cell.gap=41"], "cell.gap"),  # nu = 0.77, no start lattice
    (["cell.start_solid_fraction=0.8"], "cell.start_solid_fraction"),  # above pi/4
]
BAD_IDS = ["wall-C", "wall-word", "stress-0", "stress-neg", "both", "neither", "gap-small",
           "gap-full", "gap-no-lattice", "start-too-dense"]  # fmt: skip


@pytest.mark.parametrize(("overrides", "key"), BAD_INPUT, ids=BAD_IDS)
def test_bad_input_raises_config_error_naming_the_setting(overrides, key):
    with pytest.raises(ConfigError) as info:
        load_config(TYPE_B, overrides)
    message = str(info.value)
    assert info.value.key == key
    assert "\n" not in message
    assert message.startswith(key)


def test_fixed_gap_capacity_message_is_consistent():
    # 600 disks in L = 60 need a 30-column start lattice at spacing exactly 2R, which the
    # start check refuses; the message must then not claim that the lattice holds 600
    with pytest.raises(ConfigError) as info:
        load_config(TYPE_B, ["cell.normal_stress=none", "cell.gap=41"])
    found = re.search(r"holds at most (\d+)", str(info.value))
    if found:
        assert int(found.group(1)) < 600, str(info.value)


def _one_line_error(result, key):
    assert result.exit_code != 0
    assert result.exception is None or isinstance(result.exception, SystemExit)
    text = result.output.strip()
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    assert key in text


@pytest.mark.parametrize(("overrides", "key"), BAD_INPUT, ids=BAD_IDS)
def test_bad_input_through_the_cli(tmp_path, overrides, key):
    sets = [arg for o in overrides for arg in ("--set", o)]
    cli = CliRunner()
    result = cli.invoke(app, ["check", str(TYPE_B), *sets])
    _one_line_error(result, key)
    out = tmp_path / "out"
    result = cli.invoke(app, ["run", str(TYPE_B), "-o", str(out), "--no-progress", *sets])
    _one_line_error(result, key)
    # nothing was run, so nothing was written
    assert not (out / "results.nc").exists()
    assert not (out / "checkpoint.gfc").exists()


def test_bad_config_file_through_the_cli(tmp_path):
    path = tmp_path / "bad.toml"
    shutil.copy(TYPE_B, path)
    path.write_text(path.read_text().replace('wall = "B"', 'wall = "Z"'))
    result = CliRunner().invoke(app, ["check", str(path)])
    _one_line_error(result, "cell.wall")


def test_a_gap_that_outgrows_any_cell_grid_stops_the_run_in_one_line():
    # a stress far too low for the disks to hold lets the gap grow without end: the run stops
    # with a RunError naming the setting before the grid is grown past what can be held
    run = CouetteRun(load_config(SMALL))
    with pytest.raises(RunError) as info:
        run._check_grid_growth(1e12)
    message = str(info.value)
    assert "cell.normal_stress" in message and "\n" not in message
    run._check_grid_growth(2.0 * run.height)  # an ordinary growth passes
