"""Sliding cell rows between walls: in a walled cell without gravity the engine's cell rows
may slide in x, the row at height y at ``grid_shear y`` (the Couette cell slides them at U/H,
its start's flow), the disks' x and u kept in their rows' frames, so that a disk crosses cells
at its speed relative to its row's mean flow.

The rows are the engine's bookkeeping only: the collisions must be those of the grid at rest,
the same times, positions, velocities, wall impulses and wall work but for round-off (which
chaos amplifies), for any rate of sliding, through the rows' image shifts and the grid's
growth. The cell lists must stay exact and the disks apart throughout; what the measurements
read (:meth:`Simulation.lab_records`) is the lab frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granflow import engine as eg
from granflow import invariants
from granflow.config import load_config
from granflow.errors import ConfigError, StateError
from granflow.flows import couette, make_run
from granflow.flows.window import MAX_RECORDS
from granflow.initial import perturbed_square_lattice
from granflow.io import load_npz, save_npz
from granflow.simulation import Simulation
from walled_cells import GENERIC, ROUGH_B, assert_same_run, walled


@pytest.mark.parametrize(
    ("n", "nu", "wall_speed", "gamma", "wall", "seed"),
    [
        (40, 0.4, 1.0, None, 2, 1),  # the Couette cell's own choice (U / H), type B walls
        (40, 0.4, 1.0, None, 1, 2),  # type A walls
        (36, 0.3, 1.0, 0.8, 2, 3),  # rows far faster than the flow: many image shifts
        (50, 0.55, 2.0, None, 1, 4),  # dense
        (30, 0.2, 1.0, 1e-4, 2, 5),  # barely sliding
    ],
)
def test_collisions_are_those_of_the_grid_at_rest(n, nu, wall_speed, gamma, wall, seed):
    material = GENERIC if wall == 1 else ROUGH_B
    rest = walled(n, nu, wall_speed, material, wall, seed, grid_shear=0.0)
    gamma = wall_speed / rest.upper_wall if gamma is None else gamma
    rows = walled(n, nu, wall_speed, material, wall, seed, grid_shear=gamma)
    assert rows.grid_shear == gamma and rows.shear_rate == 0.0 and rows._sources() is eg.SHEAR
    for _ in range(4):
        rest.run(collisions=2.0)
        rows.run(collisions=2.0)
        assert invariants.cells_consistent(rows)
        assert min(invariants.min_gap(rows)) > -1e-9 * 2.0
    assert_same_run(rest, rows)
    assert rest.counts[eg.C_PAIR] > 2 * n and rest.counts[eg.C_WALL_HI] > 0
    if gamma * rows.prm[eg.P_CH] * rows.now > 2 * rows.prm[eg.P_CW]:
        assert rows.counts[eg.C_SHIFT] > 0  # the rows slid cell widths past each other


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(12, 48),
    nu=st.floats(0.05, 0.55),
    gamma=st.floats(1e-4, 2.0),
    wall=st.sampled_from([1, 2]),
    aspect=st.sampled_from([0.5, 1.0, 2.0]),
    seed=st.integers(0, 2**16),
)
def test_any_rate_of_sliding_gives_the_same_collisions(n, nu, gamma, wall, aspect, seed):
    material = GENERIC if wall == 1 else ROUGH_B
    try:
        rest = walled(n, nu, 1.0, material, wall, seed, aspect, grid_shear=0.0)
        rows = walled(n, nu, 1.0, material, wall, seed, aspect, grid_shear=gamma)
    except ConfigError:  # too small a cell for its lattice start or the rows' stencil
        return
    rest.run(collisions=3.0)
    rows.run(collisions=3.0)
    assert invariants.cells_consistent(rows)
    assert_same_run(rest, rows)


def test_the_lab_records_are_the_lab_frame():
    sim = walled(40, 0.4, 1.0, ROUGH_B, 2, 6, grid_shear=0.05)
    sim.run(collisions=5.0)
    rec = sim.lab_records()
    pos = sim.positions()
    np.testing.assert_array_equal(rec[:, eg.K_X], pos[:, 0])
    np.testing.assert_array_equal(rec[:, eg.K_Y], pos[:, 1])
    np.testing.assert_array_equal(rec[:, eg.K_U], sim.u)
    np.testing.assert_array_equal(rec[:, eg.K_V], sim.v)
    np.testing.assert_array_equal(rec[:, eg.K_W], sim.w)
    assert (rec[:, eg.K_T] == sim.now).all()
    # and the lab's u is the frame's plus the row's velocity gamma y_row
    rows = sim.column("celly")
    ch = sim.prm[eg.P_CH]
    np.testing.assert_allclose(sim.u - sim.column("u"), 0.05 * (rows + 0.5) * ch, rtol=1e-12)
    # without sliding rows the engine's own records
    rest = walled(40, 0.4, 1.0, ROUGH_B, 2, 6, grid_shear=0.0)
    assert rest.lab_records() is rest.state[eg.S_KIN]


def test_the_grid_grows_with_the_collisions_unchanged():
    # both cells' grids grow at the same instant; the rows' frames change with their height
    rest = walled(40, 0.4, 1.0, ROUGH_B, 2, 7, grid_shear=0.0)
    rows = walled(40, 0.4, 1.0, ROUGH_B, 2, 7, grid_shear=0.1)
    for sim in (rest, rows):
        sim.run(collisions=2.0)
    ch = rows.prm[eg.P_CH]
    for sim in (rest, rows):
        sim.grow_wall_grid(1.7 * sim.prm[eg.P_LY])
        assert invariants.cells_consistent(sim)
    assert rows.prm[eg.P_CH] != ch and rows.prm[eg.P_LE_T] == rows.now
    assert_same_run(rest, rows)
    for sim in (rest, rows):
        sim.run(collisions=3.0)
    assert invariants.cells_consistent(rows)
    assert_same_run(rest, rows)


@pytest.mark.parametrize(
    ("before", "after"),
    [
        ({"grid_shear": 0.1}, {"grid_speed": 0.5}),  # the Couette cell's choice in a dense flow
        ({"grid_speed": 0.5}, {"grid_shear": 0.1}),
        ({}, {"grid_shear": 0.1}),
        ({"grid_shear": 0.1}, {}),
        ({"grid_shear": 0.1}, {"grid_shear": 0.3}),
    ],
)
def test_the_grid_changes_mid_run_with_the_collisions_unchanged(before, after):
    rest = walled(40, 0.4, 1.0, ROUGH_B, 2, 11)
    sim = walled(40, 0.4, 1.0, ROUGH_B, 2, 11, **before)
    for s in (rest, sim):
        s.run(collisions=2.0)
    sim.set_cell_grid(**after)
    assert sim.grid_shear == after.get("grid_shear", 0.0)
    assert sim.prm[eg.P_VGRID] == after.get("grid_speed", 0.0)
    assert sim._sources() is (eg.SHEAR if sim.grid_shear > 0 else eg.PLAIN)
    assert invariants.cells_consistent(sim)
    assert_same_run(rest, sim)
    for s in (rest, sim):
        s.run(collisions=3.0)
    assert invariants.cells_consistent(sim)
    assert_same_run(rest, sim)


def test_both_motions_of_the_grid_at_once_are_refused():
    sim = walled(40, 0.4, 1.0, ROUGH_B, 2, 11, grid_shear=0.1)
    with pytest.raises(ConfigError, match="exclude"):
        sim.set_cell_grid(grid_speed=0.5, grid_shear=0.1)
    assert sim.grid_shear == 0.1  # nothing changed


def _couette(particles, gap, **run):
    return make_run(load_config({
        "cell": {"kind": "couette", "particles": particles, "length": 24.0, "wall": "B",
                 "gap": gap},
        "run": {"seed": 3, "settle": 40, "average": 5, "settle_strain": 0,
                "average_strain": 0, "progress": False, **run},
        "output": {"snapshot": False},
    }))  # fmt: skip


@pytest.mark.parametrize(("particles", "gap", "slides"), [(110, 21.0, False), (120, 30.0, True)])
def test_the_couette_cell_keeps_its_rows_sliding_where_they_pay(particles, gap, slides):
    # nu = 0.69: the disks collide far more often than they stream across a cell (the rows
    # spare 0.16 crossings a collision), and the grid moves as a whole for the averaging;
    # nu = 0.52: the rows spare 0.74 and keep sliding
    run = _couette(particles, gap)
    assert run.sim.grid_shear > 0.0
    with pytest.warns(couette.ConvergenceWarning):
        run.run()
    assert (run.crossings_spared >= couette.CROSSINGS_PAY) == slides
    assert (run.sim.grid_shear > 0.0) == slides
    assert run.sim.prm[eg.P_VGRID] == (0.0 if slides else 0.5)
    assert invariants.cells_consistent(run.sim)


def test_the_choice_is_taken_again_where_the_averaging_window_merges_its_records(monkeypatch):
    # the choice at the end of settling (sample 0) and at each merge (2 MAX_RECORDS samples,
    # then twice as many): here forced to switch each time, to the moving grid and back
    run = _couette(120, 30.0, average=250)
    choices = []
    choose = couette.CouetteRun._choose_cell_grid

    def spy(self):
        if self.phase != "average":  # (the settling's choices, at the judge's steps)
            choose(self)
            return
        monkeypatch.setattr(couette, "CROSSINGS_PAY", math.inf if len(choices) % 2 == 0 else 0.0)
        choose(self)
        choices.append((self.samples, self.sim.sliding_rows))
        assert invariants.cells_consistent(self.sim)

    monkeypatch.setattr(couette.CouetteRun, "_choose_cell_grid", spy)
    with pytest.warns(couette.ConvergenceWarning):
        run.run()
    first = 2 * MAX_RECORDS
    assert choices[:3] == [(0, False), (first, True), (2 * first, False)]
    assert min(invariants.min_gap(run.sim)) > -1e-9 * 2.0


def test_the_choice_is_taken_at_the_settlings_judge_steps(monkeypatch):
    # a dense flow: its grid moves as a whole from the first of the judge's steps on, long
    # before the settling ends
    run = _couette(110, 21.0, settle=120)
    choices = []
    choose = couette.CouetteRun._choose_cell_grid

    def spy(self):
        choose(self)
        choices.append((self.phase, len(self.history), self.sim.sliding_rows))

    monkeypatch.setattr(couette.CouetteRun, "_choose_cell_grid", spy)
    with pytest.warns(couette.ConvergenceWarning):
        run.run()
    settling = [c for c in choices if c[0] == "settle"]
    assert len(settling) >= 2 and not settling[0][2]
    assert [c[1] for c in settling] == sorted({c[1] for c in settling})  # one a judge step


def test_the_couette_cell_slides_its_rows_at_the_starts_shear_rate():
    cfg = load_config({"cell": {"kind": "couette", "particles": 64, "length": 20.0,
                                "gap": 20.0, "wall": "B", "wall_speed": 2.0},
                       "run": {"settle": 1, "average": 1}})  # fmt: skip
    sim = make_run(cfg).sim
    assert sim.grid_shear == pytest.approx(2.0 / sim.upper_wall, rel=1e-12)
    assert sim.prm[eg.P_VGRID] == 0.0
    # (a cell too short for the rows' stencil moves its grid as a whole: test_moving_grid)


def test_a_couette_run_on_sliding_rows_measures_the_flow_of_the_moving_grid(monkeypatch):
    # the whole experiment, the compiled loops' samples reading the lab frame's records: the
    # same collisions as on the grid that moves as a whole (itself those of the grid at rest,
    # test_moving_grid) give the same results but for round-off
    cfg = load_config({"cell": {"kind": "couette", "particles": 60, "length": 20.0,
                                "gap": 20.0, "wall": "B"},
                       "run": {"settle": 20, "average": 20, "settle_strain": 0.0,
                               "average_strain": 0.0, "progress": False},
                       "output": {"snapshot": False}})  # fmt: skip
    with monkeypatch.context() as m:
        m.setattr(couette, "cells_along", lambda extent: 2.0)  # as if too short for the rows
        a = make_run(cfg)
    b = make_run(cfg)
    assert a.sim.grid_shear == 0.0 and a.sim.prm[eg.P_VGRID] > 0.0
    assert b.sim.grid_shear > 0.0
    a.run()
    b.run()
    assert_same_run(a.sim, b.sim, tol=1e-5)
    ra, rb = a.results(), b.results()
    assert rb.sizes == ra.sizes
    for name in ("u", "nu", "T", "f_xy", "f_yy", "H"):
        np.testing.assert_allclose(rb[name].values, ra[name].values, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"periodic_y": True, "ly": 20.0}, "grid_shear"),
        ({"gravity": (0.0, -1.0)}, "grid_shear"),
        ({"grid_speed": 0.5}, "exclude"),
    ],
)
def test_sliding_rows_need_a_walled_cell_without_gravity(kw, match):
    rng = np.random.default_rng(0)
    x, y = perturbed_square_lattice(20, 20.0, 20.0, 1.0, rng)
    z = np.zeros(20)
    args = {"lx": 20.0, "ly": 20.0, "periodic_y": False, "material": ROUGH_B, "wall_type": 2,
            "y_hi": 20.0, **kw}  # fmt: skip
    with pytest.raises(ConfigError, match=match):
        Simulation(x, y, z, z, z, grid_shear=0.05, **args)


@pytest.mark.parametrize("gamma", [-0.1, math.inf, math.nan])
def test_a_rate_of_sliding_out_of_range_is_refused(gamma):
    rng = np.random.default_rng(0)
    x, y = perturbed_square_lattice(20, 20.0, 20.0, 1.0, rng)
    z = np.zeros(20)
    with pytest.raises(ConfigError, match="grid_shear"):
        Simulation(x, y, z, z, z, lx=20.0, ly=20.0, periodic_y=False, material=ROUGH_B,
                   grid_shear=gamma)  # fmt: skip


def test_a_cell_too_short_for_the_rows_stencil_is_refused():
    z = np.zeros(2)
    with pytest.raises(ConfigError, match="3 cells"):
        Simulation(np.array([1.5, 3.5]), np.array([3.0, 6.0]), z, z, z, lx=5.0, ly=10.0,
                   periodic_y=False, material=ROUGH_B, grid_shear=0.1)  # fmt: skip


def test_saved_sliding_rows_continue_bit_for_bit(tmp_path):
    # saved past image shifts; the rows' references go with the state
    a = walled(40, 0.4, 1.0, ROUGH_B, 2, 8, grid_shear=0.8)
    a.run(collisions=3.0)
    assert a.counts[eg.C_SHIFT] > 0
    a.save(tmp_path / "s.npz")
    b = Simulation.load(tmp_path / "s.npz")
    assert b.grid_shear == 0.8
    a.run(collisions=3.0)
    b.run(collisions=3.0)
    assert a.now == b.now
    np.testing.assert_array_equal(a.state[eg.S_KIN], b.state[eg.S_KIN])


def test_restore_runs_again_from_the_snapshot_past_image_shifts():
    sim = walled(40, 0.4, 1.0, ROUGH_B, 2, 9, grid_shear=0.8)
    sim.run(collisions=1.0)
    snap = sim.snapshot()
    shifts = sim.counts[eg.C_SHIFT]
    sim.run(collisions=3.0)
    assert sim.counts[eg.C_SHIFT] > shifts
    first = sim.state[eg.S_KIN].copy(), sim.now
    sim.restore(snap)
    sim.run(collisions=3.0)
    assert sim.now == first[1]
    np.testing.assert_array_equal(sim.state[eg.S_KIN], first[0])
    assert invariants.cells_consistent(sim)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        ({eg.P_GY: -1.0}, "rows slide"),  # gravity: the rows must stay at rest
        ({eg.P_VGRID: 0.5}, "grid"),  # a moving grid beside sliding rows
        ({eg.P_SHEAR: math.inf}, "rows slide"),
        ({eg.P_LE_T: math.nan}, "references"),
    ],
)
def test_a_state_file_whose_rows_cannot_slide_is_refused(tmp_path, edit, match):
    a = walled(30, 0.3, 1.0, ROUGH_B, 2, 4, grid_shear=0.05)
    a.save(tmp_path / "s.npz")
    d = load_npz(tmp_path / "s.npz")
    prm = d["prm"].copy()
    for k, value in edit.items():
        prm[k] = value
    save_npz(tmp_path / "bad.npz", **dict(d, prm=prm))
    with pytest.raises(StateError, match=match):
        Simulation.load(tmp_path / "bad.npz")
