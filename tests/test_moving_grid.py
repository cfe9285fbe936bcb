"""The engine's moving cell grid: in a walled cell without gravity the cell grid may move in x
at ``grid_speed`` (the Couette cell moves it at U/2, the mean of its flow's velocities), so
that the disks cross cells at their speed relative to the grid.

The cells are the engine's bookkeeping only: the collisions must be those of the grid at rest,
the same times, positions and velocities but for round-off (which chaos amplifies), for any
grid speed, including grids fast enough to move several periods (the stored positions are then
moved back by whole periods) and grids moving against the flow. The cell lists must stay exact
and the disks apart throughout.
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
from granflow.flows import make_run
from granflow.initial import perturbed_square_lattice
from granflow.io import load_npz, save_npz
from granflow.simulation import Simulation
from walled_cells import GENERIC, ROUGH_B, assert_same_run, walled


@pytest.mark.parametrize(
    ("n", "nu", "wall_speed", "grid_speed", "wall", "seed"),
    [
        (40, 0.4, 1.0, 0.5, 2, 1),  # the Couette cell's own choice, type B walls
        (40, 0.4, 1.0, 0.5, 1, 2),  # type A walls
        (36, 0.3, 1.0, -2.0, 2, 3),  # against the flow, faster than the disks
        (50, 0.55, 2.0, 9.0, 1, 4),  # several periods: the stored positions move back
        (30, 0.2, 1.0, 1e-3, 2, 5),  # barely moving
    ],
)
def test_collisions_are_those_of_the_grid_at_rest(n, nu, wall_speed, grid_speed, wall, seed):
    material = GENERIC if wall == 1 else ROUGH_B
    rest = walled(n, nu, wall_speed, material, wall, seed, grid_speed=0.0)
    moving = walled(n, nu, wall_speed, material, wall, seed, grid_speed=grid_speed)
    for _ in range(4):
        rest.run(collisions=2.0)
        moving.run(collisions=2.0)
        assert invariants.cells_consistent(moving)
        assert min(invariants.min_gap(moving)) > -1e-9 * 2.0
    assert_same_run(rest, moving)
    assert rest.counts[eg.C_PAIR] > 2 * n and rest.counts[eg.C_WALL_HI] > 0
    if abs(grid_speed) * moving.now >= 2 * moving.lx:
        # the grid moved periods: its reference time moved on, positions stay near a period
        assert moving.prm[eg.P_TGRID] != 0.0
    assert np.abs(moving.state[eg.S_KIN][:, eg.K_X]).max() < 3.0 * moving.lx


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(12, 48),
    nu=st.floats(0.05, 0.55),
    grid_speed=st.floats(-6.0, 6.0).filter(lambda g: abs(g) > 1e-6),
    wall=st.sampled_from([1, 2]),
    aspect=st.sampled_from([0.5, 1.0, 2.0]),
    seed=st.integers(0, 2**16),
)
def test_any_grid_speed_gives_the_same_collisions(n, nu, grid_speed, wall, aspect, seed):
    material = GENERIC if wall == 1 else ROUGH_B
    try:
        rest = walled(n, nu, 1.0, material, wall, seed, aspect, grid_speed=0.0)
    except ConfigError:  # too small a cell for its lattice start: not this test's subject
        return
    moving = walled(n, nu, 1.0, material, wall, seed, aspect, grid_speed=grid_speed)
    rest.run(collisions=3.0)
    moving.run(collisions=3.0)
    assert invariants.cells_consistent(moving)
    assert_same_run(rest, moving)


def test_a_couette_cell_too_short_for_sliding_rows_moves_its_grid_at_half_the_wall_speed():
    # (a longer one slides its cell rows: tests/test_sliding_rows.py)
    cfg = load_config({"cell": {"kind": "couette", "particles": 4, "length": 5.0,
                                "gap": 20.0, "wall": "B", "wall_speed": 2.0},
                       "run": {"settle": 1, "average": 1}})  # fmt: skip
    sim = make_run(cfg).sim
    assert sim.prm[eg.P_VGRID] == 1.0 and sim.grid_shear == 0.0


@pytest.mark.parametrize("kw", [{"periodic_y": True, "ly": 20.0}, {"gravity": (0.0, -1.0)}])
def test_a_moving_grid_needs_a_walled_cell_without_gravity(kw):
    rng = np.random.default_rng(0)
    x, y = perturbed_square_lattice(20, 20.0, 20.0, 1.0, rng)
    z = np.zeros(20)
    args = {"lx": 20.0, "ly": 20.0, "periodic_y": False, "material": ROUGH_B, "wall_type": 2,
            "y_hi": 20.0, **kw}  # fmt: skip
    with pytest.raises(ConfigError, match="grid_speed"):
        Simulation(x, y, z, z, z, grid_speed=0.5, **args)
    with pytest.raises(ConfigError, match="grid_speed"):
        Simulation(x, y, z, z, z, lx=20.0, ly=20.0, periodic_y=False, material=ROUGH_B,
                   grid_speed=math.inf)  # fmt: skip


def test_a_saved_moving_grid_continues_bit_for_bit(tmp_path):
    # saved past several of the grid's periods; the grid's reference time goes with the state
    a = walled(40, 0.4, 1.0, ROUGH_B, 2, 7, grid_speed=9.0)
    a.run(collisions=3.0)
    assert a.prm[eg.P_TGRID] > 0.0
    a.save(tmp_path / "s.npz")
    b = Simulation.load(tmp_path / "s.npz")
    assert b.prm[eg.P_VGRID] == 9.0 and b.prm[eg.P_TGRID] == a.prm[eg.P_TGRID]
    a.run(collisions=3.0)
    b.run(collisions=3.0)
    assert a.now == b.now
    np.testing.assert_array_equal(a.state[eg.S_KIN], b.state[eg.S_KIN])


def test_a_state_file_from_before_the_moving_grid_continues_with_its_grid_at_rest(tmp_path):
    a = walled(40, 0.4, 1.0, ROUGH_B, 2, 8, grid_speed=0.0)
    a.run(collisions=2.0)
    a.save(tmp_path / "s.npz")
    d = load_npz(tmp_path / "s.npz")
    save_npz(tmp_path / "old.npz", **dict(d, prm=d["prm"][: eg.P_VGRID]))
    b = Simulation.load(tmp_path / "old.npz")
    assert b.prm[eg.P_VGRID] == 0.0
    a.run(collisions=2.0)
    b.run(collisions=2.0)
    np.testing.assert_array_equal(a.state[eg.S_KIN], b.state[eg.S_KIN])


def test_a_state_file_whose_grid_cannot_move_is_refused(tmp_path):
    box = Simulation.box(50, 0.3, material=ROUGH_B, seed=1)
    box.save(tmp_path / "box.npz")
    d = load_npz(tmp_path / "box.npz")
    prm = d["prm"].copy()
    prm[eg.P_VGRID] = 0.5
    save_npz(tmp_path / "bad.npz", **dict(d, prm=prm))
    with pytest.raises(StateError, match="grid"):
        Simulation.load(tmp_path / "bad.npz")


@pytest.mark.parametrize("t_grid", [math.nan, math.inf])
def test_a_state_file_whose_grid_time_is_not_finite_is_refused(tmp_path, t_grid):
    a = walled(30, 0.3, 1.0, ROUGH_B, 2, 4, grid_speed=0.5)
    a.save(tmp_path / "s.npz")
    d = load_npz(tmp_path / "s.npz")
    prm = d["prm"].copy()
    prm[eg.P_TGRID] = t_grid
    save_npz(tmp_path / "bad.npz", **dict(d, prm=prm))
    with pytest.raises(StateError, match="reference time"):
        Simulation.load(tmp_path / "bad.npz")


def test_restore_runs_again_from_the_snapshot_past_the_grids_periods():
    sim = walled(40, 0.4, 1.0, ROUGH_B, 2, 9, grid_speed=9.0)
    sim.run(collisions=1.0)
    snap = sim.snapshot()
    t_grid = sim.prm[eg.P_TGRID]
    sim.run(collisions=3.0)
    assert sim.prm[eg.P_TGRID] != t_grid  # the grid moved periods on after the snapshot
    first = sim.state[eg.S_KIN].copy(), sim.now
    sim.restore(snap)
    assert sim.prm[eg.P_TGRID] == t_grid
    sim.run(collisions=3.0)
    assert sim.now == first[1]
    np.testing.assert_array_equal(sim.state[eg.S_KIN], first[0])
    assert invariants.cells_consistent(sim)
