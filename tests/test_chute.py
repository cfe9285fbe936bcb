"""The inclined chute (Campbell & Brennen 1985, sections 1-2): a floor, a free surface, gravity.

What is tested, through the flow (its config, :func:`chute_simulation` and :class:`ChuteRun`):

* bad input: one-line errors naming the setting, before any work;
* the flow builds what its settings say: gravity (sin, -cos)(angle), the floor's kind, disks and
  restitution, a start above the floor;
* a lone disk follows its parabola exactly and bounces off the floor with the floor's
  restitution (the engine's own tests check the kernels; here the flow's wiring);
* in a steady flow the momentum balance holds at every height within the statistical error:
  ``sxy(y) = sin(angle) solid_above(y)`` and ``syy(y) = cos(angle) solid_above(y)`` (hence
  ``sxy / syy = tan(angle)``, the issue's ``-sigma_xy / sigma_yy`` with the Cauchy sign), the
  floor carries the whole weight, the profiles hold every disk and integrate to the flow rate;
* regimes: a steep chute accelerates, a shallow one comes to rest, each reported and not averaged;
* a resumed run is bit for bit the uninterrupted one; the surface height's known answers.

Tolerances: three standard errors (blocking, :mod:`granflow.measure.blocking`) where a quantity
is statistical; round-off bounds where it is exact.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from granflow import engine as eg
from granflow import invariants
from granflow.config import load_config
from granflow.errors import ConfigError, RunError
from granflow.flows.base import load_checkpoint
from granflow.flows.chute import (
    ARREST_ENERGY,
    ChuteRun,
    RegimeWarning,
    bagnold_fit,
    chute_simulation,
)
from granflow.flows.couette import ConvergenceWarning
from granflow.measure.strips import segment_fraction
from granflow.measure.surface import area_above, mass_height
from granflow.runner import run_config

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "chute.toml"
Z = 3.0  # standard errors allowed for a statistical quantity

# A small chute: 60 disks, about 18 R deep, on a bumpy floor at 26 degrees. Its flow develops in
# about 120 sqrt(R/g) (some 45000 collisions per particle); a small cell then still speeds up
# slowly for hundreds more, too slowly to matter for the momentum balance (the change of the
# momentum above a height is a fraction of a per cent of its weight's pull over the window),
# but enough for the drift test: it is settled by time before ChuteRun averages it, and the
# full path (settling judged steady) is the slow test on examples/chute.toml.
STEADY = {
    "cell": {"kind": "chute", "particles": 60, "length": 15.0, "angle": 26.0,
             "floor": "bumpy", "floor_spacing": 3.0, "start_solid_fraction": 0.5},
    "material": {"restitution": 0.6, "wall_restitution": 0.8},
    "run": {"seed": 1, "settle": 0, "average": 12000, "sample_every": 10,
            "control_every": 100, "strips": 8, "tc": 1e-4, "progress": False},
    "output": {"snapshot": False, "checkpoint_every": 100000},
}  # fmt: skip
SETTLE_TIME = 120.0  # sqrt(R / g)


def config(base=STEADY, **sections):
    """``base`` with some settings replaced: ``config(cell={"angle": 40.0})``."""
    data = {name: dict(table) for name, table in base.items()}
    for name, table in sections.items():
        data.setdefault(name, {}).update(table)
        data[name] = {k: v for k, v in data[name].items() if v is not None}
    return load_config(data)


# ---------------------------------------------------------------------------------- settings


def test_example_is_a_bumpy_chute():
    cfg = load_config(EXAMPLE)
    cell = cfg.cell
    assert cell.kind == "chute" and cell.floor == "bumpy"
    assert 0.0 < cell.angle < 90.0 and cell.floor_spacing >= 2.0


@pytest.mark.parametrize(
    ("cell", "needles"),
    [
        ({"angle": 0.0}, ["cell.angle", "(0, 90)"]),
        ({"angle": 90.0}, ["cell.angle", "(0, 90)"]),
        ({"angle": -10.0}, ["cell.angle", "(0, 90)"]),
        ({"angle": 135.0}, ["cell.angle", "(0, 90)"]),
        ({"floor": None, "floor_spacing": None}, ["missing setting cell.floor", '"bumpy"']),
        ({"floor": "none", "floor_spacing": None}, ["cell.floor", '"A", "B", "bumpy"']),
        ({"floor_spacing": None}, ["cell.floor_spacing", "bumpy", ">= 2"]),
        ({"floor_spacing": 1.9}, ["cell.floor_spacing", ">= 2"]),
        ({"floor_spacing": 16.0}, ["cell.floor_spacing", "cell.length"]),
        ({"floor": "A"}, ["cell.floor_spacing", "only to a bumpy floor"]),
        ({"particles": 0}, ["cell.particles", "[1,"]),
        ({"start_solid_fraction": 0.8}, ["cell.start_solid_fraction", "square"]),
        ({"particles": 2}, ["cell.start_solid_fraction", "less than a diameter"]),
        ({"floor_restitution": 0.0}, ["cell.floor_restitution", "(0, 1]"]),
        ({"floor_restitution": 1.5}, ["cell.floor_restitution", "(0, 1]"]),
        ({"length": 1.0}, ["cell.length", ">= 2"]),
        ({"strip_height": 1.0}, ["cell.strip_height", "> 2"]),
        ({"gap": 20.0}, ["unknown setting cell.gap"]),
    ],
)
def test_bad_chute_settings_are_one_line_errors(cell, needles):
    with pytest.raises(ConfigError) as err:
        config(cell=cell)
    text = str(err.value)
    assert "\n" not in text
    for needle in needles:
        assert needle in text, text


def test_the_flow_builds_what_its_settings_say():
    cfg = config(cell={"floor_spacing": 2.4, "floor_restitution": 0.55, "angle": 33.0})
    sim = chute_simulation(cfg)
    a = math.radians(33.0)
    assert sim.gravity == (math.sin(a), -math.cos(a))
    assert sim.open_top and not sim.periodic_y
    # bumpy: floor(15 / 2.4) = 6 disks spaced 15 / 6 on the floor line, their own restitution
    assert cfg.cell.floor_count == 6 and cfg.cell.floor_pitch == 2.5
    assert np.array_equal(sim.fixed, np.column_stack((np.arange(6) * 2.5, np.zeros(6))))
    assert sim.prm[eg.P_EF] == 0.55 and sim.iprm[eg.IP_WALL] == 1
    # the start lies above the floor's top, at the start solid fraction, without overlap
    y = sim.positions()[:, 1]
    assert y.min() >= 2.0 and y.max() <= 1.0 + 0.05 + cfg.cell.start_height
    disk_gap, floor_gap = invariants.min_gap(sim)
    assert disk_gap >= 0.0 and floor_gap >= 0.0
    # flat floors: the wall takes the floor's restitution and type
    for floor, wall_type in (("A", 1), ("B", 2)):
        flat = chute_simulation(config(cell={"floor": floor, "floor_spacing": None,
                                             "floor_restitution": 0.55}))  # fmt: skip
        assert len(flat.fixed) == 0 and flat.iprm[eg.IP_WALL] == wall_type
        assert flat.prm[eg.P_EW] == 0.55
        assert flat.positions()[:, 1].min() >= 1.0


# ------------------------------------------------------------------------------- a lone disk


def lone_disk(floor="B", **cell):
    cell = {"particles": 1, "start_solid_fraction": 0.05, "floor": floor,
            "floor_spacing": None, "floor_restitution": 0.5, **cell}  # fmt: skip
    return chute_simulation(config(cell=cell))


def test_a_lone_disk_flies_its_parabola_and_bounces_as_the_floor_says():
    sim = lone_disk(angle=30.0)
    gx, gy = sim.gravity
    (x0, y0), (u0, v0) = sim.positions()[0], sim.velocities()[0]
    lx = sim.lx
    # first landing: y0 + v0 t + gy t^2 / 2 = R, the later root
    land = (v0 + math.sqrt(v0 * v0 - 2.0 * gy * (y0 - 1.0))) / -gy
    for frac in (0.25, 0.5, 0.999):
        t = frac * land
        sim.run(time_span=t - sim.now)
        x, y = sim.positions()[0]
        assert sim.increments == 0
        assert abs(y - (y0 + v0 * t + 0.5 * gy * t * t)) <= 1e-12 * (1.0 + abs(y0))
        assert abs(x - (x0 + u0 * t + 0.5 * gx * t * t) % lx) <= 1e-12 * lx
    sim.run(collisions=1.0)
    assert abs(sim.now - land) <= 1e-12 * land
    v_in = v0 + gy * land
    u, v = sim.velocities()[0]
    # type B: the centre takes the floor's tangential velocity; e = cell.floor_restitution
    assert u == 0.0
    assert abs(v - (-0.5 * v_in)) <= 1e-12 * abs(v_in)
    # each later flight lasts 2 v / g_y and every bounce keeps half the normal speed
    for _ in range(3):
        t0, v_up = sim.now, sim.velocities()[0, 1]
        sim.run(collisions=1.0)
        assert abs(sim.now - t0 - 2.0 * v_up / -gy) <= 1e-11 * (sim.now - t0)
        assert abs(sim.velocities()[0, 1] - 0.5 * v_up) <= 1e-12 * v_up
        assert sim.velocities()[0, 0] == 0.0


# ------------------------------------------------------------------------------- steady flow


@pytest.fixture(scope="module")
def steady():
    """The small chute, settled by time, then averaged by ChuteRun: (results, config)."""
    cfg = config()
    sim = chute_simulation(cfg)
    sim.run(time_span=SETTLE_TIME, chunk=1000.0)
    with pytest.warns(ConvergenceWarning, match="too short to judge"):
        run = ChuteRun(cfg, sim).run()
    return run.results(), cfg


@pytest.fixture(scope="module")
def example_run(tmp_path_factory):
    """examples/chute.toml run through ``run_config``: (results.nc, config, log lines)."""
    out = tmp_path_factory.mktemp("chute")
    cfg = load_config(EXAMPLE, ["run.progress=false", "output.snapshot=false"])
    logs = []
    run_config(cfg, out, log=logs.append)
    return xr.load_dataset(out / "results.nc"), cfg, logs


@pytest.mark.slow
def test_the_example_settles_steady_and_obeys_the_balances(example_run):
    ds, cfg, logs = example_run
    assert ds["regime"].item() == "steady"
    assert ds["angle"].item() == cfg.cell.angle
    assert not any("warning" in line for line in logs), logs
    assert ds["converged_at"].item() < cfg.run.settle
    for name in ("flow_rate", "surface_height", "mean_velocity", "sxy", "syy"):
        assert name in ds and f"{name}_err" in ds
    assert ds["flow_rate"].attrs["units"] == "1 / sqrt(R / g)"
    check_momentum_balance(ds, cfg)
    check_floor_and_profiles(ds, cfg)


def test_steady_flow_obeys_the_momentum_balance_at_every_height(steady):
    check_momentum_balance(*steady)


def test_the_floor_carries_the_weight_and_the_profiles_every_disk(steady):
    check_floor_and_profiles(*steady)


def check_momentum_balance(ds, cfg):
    a = math.radians(cfg.cell.angle)
    held = ds["solid_above"].values > 0.0  # strips below the highest disk
    assert held.sum() >= 5
    for comp, factor in (("xy", math.sin(a)), ("yy", math.cos(a))):
        stress = ds[f"s{comp}"].values[held]
        weight = factor * ds["solid_above"].values[held]
        residual = ds[f"balance_{comp}"].values[held]
        error = ds[f"balance_{comp}_err"].values[held]
        assert np.allclose(residual, stress - weight, rtol=0.0, atol=1e-9 * stress.max())
        assert np.all(np.abs(residual) <= Z * error), (comp, residual / error)
        # the test has teeth: where the load is, the errors are under a tenth of the stress
        bulk = ds["syy"].values[held] > 0.2 * ds["syy"].values.max()
        assert bulk.sum() >= 3 and np.all(error[bulk] < 0.1 * stress[bulk])
    # hence the stress ratio is tan(angle) at every height with load on it
    loaded = held & (ds["syy"].values > 0.05 * ds["syy"].values.max())
    ratio = ds["sxy"].values[loaded] / ds["syy"].values[loaded]
    rel = np.hypot(ds["sxy_err"].values[loaded] / ds["sxy"].values[loaded],
                   ds["syy_err"].values[loaded] / ds["syy"].values[loaded])  # fmt: skip
    assert np.all(np.abs(ratio / math.tan(a) - 1.0) <= Z * rel), ratio


def check_floor_and_profiles(ds, cfg):
    a = math.radians(cfg.cell.angle)
    n, length = cfg.cell.particles, cfg.cell.length
    depth = math.pi * n / length
    assert ds["solid_depth"].item() == pytest.approx(depth, rel=1e-15)
    for name, expected in (("sigma_xy_floor", math.sin(a) * depth),
                           ("sigma_yy_floor", math.cos(a) * depth),
                           ("friction_floor", math.tan(a))):  # fmt: skip
        assert abs(ds[name].item() - expected) <= Z * ds[f"{name}_err"].item(), name
    # every disk lies inside the strips: the solid fraction integrates to N exactly
    h = ds["strip_height"].item() / ds.sizes["y"]
    assert ds["mass_above_strips"].item() == 0.0
    assert np.sum(ds["nu"].values) * h * length / math.pi == pytest.approx(n, rel=1e-12)
    # and nu u integrates to the flow rate (the profiles weigh samples alike, Q by duration)
    q_profile = np.nansum(ds["nu"].values * ds["u"].values) * h / math.pi
    assert abs(q_profile - ds["flow_rate"].item()) <= Z * ds["flow_rate_err"].item()
    assert ds["mean_velocity"].item() == pytest.approx(ds["flow_rate"].item() * length / n)
    # nu falls to 0 above the surface, which lies below the strips' top
    y = ds["y"].values
    assert ds["surface_height"].item() < ds["strip_height"].item()
    assert np.all(ds["nu"].values[y > ds["surface_height"].item() + 2.0] < 0.05)


# ----------------------------------------------------------------------------------- regimes


def test_a_steep_chute_accelerates_and_is_not_averaged(tmp_path):
    cfg = config(
        cell={"particles": 30, "length": 20.0, "angle": 45.0, "start_solid_fraction": 0.3},
        material={"restitution": 0.9},
        run={"settle": 300, "average": 100, "control_every": 2},
    )
    logs = []
    run_config(cfg, tmp_path, log=logs.append)
    ds = xr.load_dataset(tmp_path / "results.nc")
    assert ds["regime"].item() == "accelerating"
    assert "sxy" not in ds and "flow_rate" not in ds
    energy = ds["history_energy"].values
    assert energy[-1] > 10.0 * energy[len(energy) // 2]  # no plateau
    assert ds["collisions_per_particle"].item() == pytest.approx(300.0, abs=0.1)
    warned = [line for line in logs if "warning" in line]
    assert len(warned) == 1 and "accelerating" in warned[0] and "not averaged" in warned[0]


def test_a_shallow_chute_comes_to_rest_and_is_not_averaged(time_limit):
    cfg = config(cell={"angle": 8.0, "particles": 30, "length": 10.0},
                 run={"settle": 20000, "average": 100, "control_every": 5})  # fmt: skip
    run = ChuteRun(cfg)
    with time_limit(120), pytest.warns(RegimeWarning, match="arrested"):
        run.run()
    assert run.regime == "arrested"
    ds = run.results()
    assert ds["regime"].item() == "arrested" and "sxy" not in ds
    # judged as soon as it held: well before the end of settling
    assert run.cpp < cfg.run.settle
    energy = ds["history_energy"].values
    assert energy[-1] < 0.1 * energy.max() and energy[-1] < ARREST_ENERGY * 10


# -------------------------------------------------------------------------------- machinery


class Interrupt(Exception):
    pass


def test_resumed_chute_run_is_bit_identical(tmp_path):
    # too short a settling phase to judge: averaged anyway (with a ConvergenceWarning)
    cfg = config(run={"settle": 10, "average": 300, "sample_every": 2, "control_every": 1},
                 output={"checkpoint_every": 50})  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        whole_run = ChuteRun(cfg).run()
        whole = whole_run.results()
        ckpt = tmp_path / "checkpoint.pkl"

        def stop(run):
            if run.cpp >= 170.0:
                raise Interrupt

        with pytest.raises(Interrupt):
            ChuteRun(cfg).run(callback=stop, checkpoint=lambda r: r.save_checkpoint(ckpt),
                              checkpoint_every=50)  # fmt: skip
        resumed_run = load_checkpoint(ckpt)
        assert 150.0 <= resumed_run.cpp < 170.0
        resumed = resumed_run.run().results()
    xr.testing.assert_identical(resumed, whole)
    assert np.array_equal(resumed_run.sim.positions(), whole_run.sim.positions())


def test_regridding_keeps_the_state_valid():
    sim_run = ChuteRun(config(cell={"particles": 30, "length": 20.0, "angle": 45.0,
                                    "start_solid_fraction": 0.3}))  # fmt: skip
    before = sim_run.capacity
    sim_run._regrid(3.0 * before)
    assert sim_run.capacity == 3.0 * before
    sim_run.sim.run(collisions=50.0)
    assert invariants.cells_consistent(sim_run.sim)
    assert min(invariants.min_gap(sim_run.sim)) >= -1e-9


# ---------------------------------------------------------------------------- surface height


def test_surface_height_known_answers():
    # one disk: half its area lies below its centre
    assert mass_height([3.0], 0.5) == pytest.approx(3.0, abs=1e-12)
    # N disks at one height: the line where the segment fraction is f
    y0 = 7.0
    for f in (0.2, 0.9, 0.99):
        h = mass_height(np.full(50, y0), f)
        assert segment_fraction(h - y0, 1.0) == pytest.approx(f, abs=1e-12)
    # two far-apart layers of 90 and 10 disks: 99 % of the area lies below the upper layer's
    # line at segment fraction 0.9
    y = np.concatenate((np.full(90, 2.0), np.full(10, 20.0)))
    h = mass_height(y, 0.99)
    assert segment_fraction(h - 20.0, 1.0) == pytest.approx(0.9, abs=1e-12)
    assert area_above(y, h) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="fraction"):
        mass_height(y, 1.0)


def test_bagnold_fit_recovers_a_known_profile():
    y = np.linspace(0.5, 24.5, 25)
    h = 23.0
    for alpha in (1.0, 1.5, 2.2):
        u = 7.0 - 0.3 * (h - np.minimum(y, h)) ** alpha
        fit = bagnold_fit(y, u, h, lowest=1.0)
        assert fit == pytest.approx((alpha, 0.3, 7.0), rel=1e-5)
    # too few strips clear of floor and surface: no fit
    assert all(math.isnan(v) for v in bagnold_fit(y[:3], y[:3], 4.0))


def test_a_bounce_that_stops_advancing_time_is_an_error_not_a_hang():
    # one disk on a flat inelastic floor with no TC guard: its bounces shrink geometrically
    # and pile up at one instant (Zeno), where the run refuses to go on
    cfg = load_config({
        "cell": {"kind": "chute", "particles": 1, "length": 4.0, "angle": 26.0, "floor": "A",
                 "start_solid_fraction": 0.3},
        "run": {"tc": 0.0},
    })  # fmt: skip
    sim = chute_simulation(cfg)
    with pytest.raises(RunError, match="time stopped advancing"):
        sim.run(time_span=1000.0, chunk=1e6)
    assert sim.now < 1000.0
    # with the TC guard the bounces turn elastic before they vanish, and time goes on
    guarded = chute_simulation(load_config({**cfg.to_dict(), "run": {"tc": 1e-4}}))
    guarded.run(time_span=50.0, chunk=1e6)
    assert guarded.now == pytest.approx(50.0)
