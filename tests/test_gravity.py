"""Gravity, the floor and the open top: parabolic flights, bounces, fixed floor disks, energy and
momentum bookkeeping, the overlap and cell invariants, restarts, and the engine without gravity
unchanged bit for bit.

Units are the engine's: R = m = 1. Tolerances are round-off bounds stated where they are used;
a modelling error (a wrong root, a missed crossing, a wrong impulse) is O(1).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from granflow import engine as eg
from granflow import invariants
from granflow.errors import ConfigError, StateError
from granflow.initial import maxwellian_velocities, perturbed_square_lattice
from granflow.io import save_npz
from granflow.prediction import (
    cell_exit_time,
    fixed_contact_time,
    pair_contact_time,
    wall_contact_time,
    wall_contact_time_accel,
)
from granflow.sections import Material
from granflow.simulation import Simulation

REFERENCE = Path(__file__).parent / "data" / "engine_g0_reference.npz"
EPS = np.finfo(float).eps
PROPS = settings(max_examples=300, deadline=None)
OVERLAP_TOL = 1e-9 * 2.0  # the engine's own (simulation.OVERLAP_TOL, relative to 2R)

SMOOTH_ELASTIC = Material(restitution=1.0, tangential_restitution=-1.0, wall_restitution=1.0,
                          wall_tangential_restitution=-1.0)  # fmt: skip
# rough and elastic everywhere (b = +1 reverses the contact's tangential velocity: no loss)
ROUGH_ELASTIC = Material(restitution=1.0, tangential_restitution=1.0, wall_restitution=1.0,
                         wall_tangential_restitution=1.0, inertia=0.5)  # fmt: skip
INELASTIC = Material(restitution=0.7, tangential_restitution=0.0, wall_restitution=0.8,
                     wall_tangential_restitution=0.0, inertia=0.5)  # fmt: skip


def lone_disk(x, y, u, v, *, gravity=(0.0, -1.0), material=SMOOTH_ELASTIC, capacity=8.0,
              lx=20.0, **kw):  # fmt: skip
    """One disk above a floor at y = 0 under an open top; the cells cover ``capacity``."""
    return Simulation([x], [y], [u], [v], [0.0], lx=lx, ly=capacity, periodic_y=False,
                      material=material, wall_type=1, y_lo=0.0, y_hi=capacity, gravity=gravity,
                      open_top=True, height_capacity=capacity, **kw)  # fmt: skip


def bed(n, *, material=INELASTIC, angle=25.0, spacing=None, tc=1e-4, seed=3, lx=30.0,
        temperature=1.0, gravity=None):  # fmt: skip
    """``n`` disks on a lattice above the floor of a chute inclined at ``angle`` degrees (g =
    1), the floor bumpy (fixed disks ``spacing`` apart on the floor line) or flat."""
    rng = np.random.default_rng(seed)
    height = 2.0 + 2.6 * n / (lx / 2.0) + 2.0
    x, y = perturbed_square_lattice(n, lx, height, 1.0, rng, y_margin=1.1)
    u, v, w = maxwellian_velocities(n, temperature, material.inertia, 1.0, rng)
    a = math.radians(angle)
    floor = None if spacing is None else np.arange(0.0, lx - 1e-9, spacing)
    g = (math.sin(a), -math.cos(a)) if gravity is None else gravity
    return Simulation(x, y, u, v, w, lx=lx, ly=height, periodic_y=False, material=material,
                      wall_type=1, y_lo=0.0, y_hi=height, gravity=g, open_top=True,
                      floor_disks=floor, tc=tc, height_capacity=height)  # fmt: skip


def total_energy(sim):
    """Kinetic plus potential energy, all disks."""
    return sim.n * (sum(sim.kinetic_energy()) + sim.potential_energy())


def snapshot(sim):
    return {
        "positions": sim.positions(), "velocities": sim.velocities(), "spins": sim.spins(),
        "ncol": sim.ncol, "now": np.array(sim.now), "counts": sim.counts.copy(),
        "acc": sim.acc.copy(),
    }  # fmt: skip


def assert_identical(a, b):
    for key in a:
        assert np.array_equal(a[key], b[key]), f"{key} differs"


# ---------------------------------------------------------------------------------------------
# Without gravity: the engine of before, bit for bit


@pytest.mark.parametrize("name", ["box", "couette1_tc0", "couette2_tc0"])
def test_zero_gravity_runs_as_before_bit_for_bit(tmp_path, name):
    """``data/engine_g0_reference.npz``: start states and final records of a periodic box (TC
    guard on) and of type-A and type-B Couette cells (TC off), written and run by the engine as
    it stood before gravity, fixed disks and the open top. The start files are of that version
    (fewer settings and counters): loading widens them with zeros, and the runs must not differ
    by a single bit."""
    ref = np.load(REFERENCE)
    start = {k.split("/", 2)[2]: ref[k] for k in ref.files if k.startswith(f"{name}/start/")}
    assert start["prm"].shape == (eg.P_SIZE_V2,)
    save_npz(tmp_path / "start.npz", **start)
    sim = Simulation.load(tmp_path / "start.npz")
    assert sim.gravity == (0.0, 0.0) and not sim.open_top and len(sim.fixed) == 0
    sim.run(collisions=float(ref[f"{name}/cpp"]), chunk=7)
    assert sim.now == float(ref[f"{name}/now"])
    np.testing.assert_array_equal(sim.state[eg.S_KIN], ref[f"{name}/kin"])
    old = ref[f"{name}/counts"]
    np.testing.assert_array_equal(sim.counts[: old.shape[0]], old)
    assert sim.counts[eg.C_FIXED] == 0
    old = ref[f"{name}/acc"]  # accumulators added since (the shearing boundary's) stay zero
    np.testing.assert_array_equal(sim.acc[: old.shape[0]], old)
    assert not sim.acc[old.shape[0] :].any()
    np.testing.assert_array_equal(sim.strip_vir, ref[f"{name}/strip_vir"])
    np.testing.assert_array_equal(sim.angle_hist, ref[f"{name}/angle_hist"])


# ---------------------------------------------------------------------------------------------
# A lone disk


def test_lone_disk_follows_its_parabola_exactly():
    # inclined gravity; it rises from row 0 through every row into the open-ended top row
    # (apex y = 19.5 above the cells' 8) and falls back, wrapping through x's period
    x0, y0, u0, v0 = 3.1, 1.5, 0.7, 6.0
    gx, gy = 0.3, -1.0
    sim = lone_disk(x0, y0, u0, v0, gravity=(gx, gy))
    lx, cw, ch = sim.lx, float(sim.prm[eg.P_CW]), float(sim.prm[eg.P_CH])
    assert (cw, ch, int(sim.iprm[eg.IP_NY])) == (2.0, 2.0, 4)
    for target in np.linspace(0.0, 12.0, 61)[1:]:
        sim.run(time_span=target - sim.now)
        t = sim.now
        assert t == pytest.approx(target, rel=4 * EPS)
        x = x0 + u0 * t + 0.5 * gx * t * t
        y = y0 + v0 * t + 0.5 * gy * t * t
        (xs, ys), (us, vs) = sim.positions()[0], sim.velocities()[0]
        # the stored x is shifted by whole periods at each wrap: a few ulp of x ~ 40
        assert abs(xs - x % lx) < 1e-13 * abs(x) + 1e-13
        assert abs(ys - y) < 4 * EPS * max(abs(y), v0 * t)
        assert abs(us - (u0 + gx * t)) <= 4 * EPS * abs(u0 + gx * t)
        assert abs(vs - (v0 + gy * t)) <= 4 * EPS * v0
        assert invariants.cells_consistent(sim)
        expected_cell_y = min(int(y // ch), 3)  # the top row is open-ended
        assert sim.column("celly")[0] == expected_cell_y
    assert sim.counts[eg.C_WALL_LO] == 0
    # every edge passed is one crossing, no more: x increases monotonically (u, gx > 0); in y
    # up through 2, 4, 6 and down again (the open top row has no upper edge)
    x_end = x0 + u0 * 12.0 + 0.5 * gx * 144.0
    assert sim.counts[eg.C_CROSS] == int(x_end // cw) - int(x0 // cw) + 6
    # then the floor, at the exact root of y0 + v0 t - t^2 / 2 = 1
    sim.run(collisions=1)
    assert sim.counts[eg.C_WALL_LO] == 1
    t_floor = (v0 + math.sqrt(v0 * v0 + 2.0 * (y0 - 1.0))) / -gy
    assert sim.now == pytest.approx(t_floor, rel=4 * EPS)
    assert sim.positions()[0, 1] == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("target", ["floor", "fixed disk"])
def test_bounces_form_a_geometric_series(target):
    """Dropped from rest, a disk bounces off the floor (or off a fixed disk right under it)
    with its normal speed scaled by the restitution each time: speeds e^n v_0, apex heights
    above contact e^(2n) h_0, flights 2 e^n v_0 / g."""
    e = 0.8 if target == "floor" else 0.7
    mat = Material(restitution=1.0, wall_restitution=0.8, wall_tangential_restitution=-1.0)
    kw = {} if target == "floor" else {"floor_disks": [5.0], "floor_restitution": 0.7}
    sim = lone_disk(5.0, 10.0, 0.0, 0.0, material=mat, **kw)
    contact = 1.0 if target == "floor" else 2.0  # the centre's height at contact
    h0 = 10.0 - contact
    v0 = math.sqrt(2.0 * h0)
    t_prev = math.sqrt(2.0 * h0)
    speeds = []
    for k in range(1, 21):
        sim.run(collisions=1)
        (x, y), (u, v) = sim.positions()[0], sim.velocities()[0]
        assert y == pytest.approx(contact, abs=1e-13)
        assert x == 5.0 and u == 0.0  # a straight drop stays straight
        # the k-th bounce leaves at e^k v_0: each bounce adds the round-off of the time it is
        # reached, an ulp of the time ~ 20 (g = 1), to the speed
        slack = 8 * k * EPS * sim.now
        assert v == pytest.approx(e**k * v0, rel=0.0, abs=slack)
        if k > 1:
            assert sim.now - t_prev == pytest.approx(2.0 * speeds[-1], rel=0.0, abs=2 * slack)
        speeds.append(v)
        t_prev = sim.now
        # the top of the flight: half-way, at e^(2k) h_0 above contact, at rest
        sim.run(time_span=v)
        assert sim.positions()[0, 1] - contact == pytest.approx(e ** (2 * k) * h0, rel=1e-12)
        # (the time reached is the bounce's plus v to an ulp of the time, g = 1)
        assert abs(sim.velocities()[0, 1]) <= 2 * EPS * sim.now
    counter = eg.C_WALL_LO if target == "floor" else eg.C_FIXED
    assert sim.counts[counter] == 20 and sim.increments == 20
    speeds = np.array(speeds)
    np.testing.assert_allclose(speeds[1:], e * speeds[:-1], rtol=0.0, atol=8 * EPS * sim.now)
    # the floor took every impulse: v(T) - v(0) = g T - J_floor (per unit mass)
    assert sim.velocities()[0, 1] == pytest.approx(-sim.now - sim.acc[eg.A_LO_Y], abs=1e-12)


@pytest.mark.parametrize("target", ["floor", "fixed disk"])
def test_tc_guard_stops_a_bouncing_disk_from_collapsing(target):
    """Bouncing with e = 0.5, a disk makes infinitely many bounces before t_inf = t_0 +
    2 v_0 e / (g (1 - e)): without the guard the event loop spends its budget and time stalls
    short of t_inf; with it, bounces within tc of the last are elastic and time goes on."""
    e = 0.5
    mat = Material(restitution=1.0, wall_restitution=e, wall_tangential_restitution=-1.0)
    kw = {} if target == "floor" else {"floor_disks": [5.0], "floor_restitution": e}
    h0 = 9.0 if target == "floor" else 8.0
    t_inf = math.sqrt(2.0 * h0) * (1.0 + 2.0 * e / (1.0 - e))
    stalled = lone_disk(5.0, 10.0, 0.0, 0.0, material=mat, **kw)
    stalled.run(collisions=2000)
    assert stalled.counts[eg.C_TC] == 0
    assert t_inf - 1e-6 < stalled.now <= t_inf * (1.0 + 1e-12)
    guarded = lone_disk(5.0, 10.0, 0.0, 0.0, material=mat, tc=1e-3, **kw)
    guarded.run(collisions=2000)
    assert 1900 < guarded.counts[eg.C_TC] < 2000
    # elastic bounces at speed ~ tc / 2 take ~ tc each: 2000 of them ~ 1 time unit beyond
    assert guarded.now > t_inf + 0.5
    assert guarded.positions()[0, 1] >= (1.0 if target == "floor" else 2.0) - 1e-12


# ---------------------------------------------------------------------------------------------
# Many disks: bookkeeping and invariants


def test_elastic_disks_on_a_floor_conserve_kinetic_plus_potential_energy():
    sim = bed(300, material=ROUGH_ELASTIC, gravity=(0.0, -1.0), tc=0.0, temperature=3.0)
    assert sim.potential_energy() > 0.0
    e0 = total_energy(sim)
    sim.run(collisions=200, chunk=20)
    assert sim.counts[eg.C_PAIR] > 20_000 and sim.counts[eg.C_WALL_LO] > 500
    # K = 3e4 collisions, each a few ulp of the energy: the random walk sqrt(K) eps ~ 4e-14;
    # the potential energy is a sum of heights ~ 30 known to a few ulp each
    assert total_energy(sim) / e0 == pytest.approx(1.0, abs=1e-11)
    assert sim.acc[eg.A_DISS] == pytest.approx(0.0, abs=1e-9)
    assert sim.acc[eg.A_WALL_WORK] == pytest.approx(0.0, abs=1e-9)
    # and the gas is not a trivial one: energy moved between translation, spin and height
    assert sim.kinetic_energy()[1] > 0.1


def test_inelastic_chute_energy_and_momentum_bookkeeping():
    """On an inclined bumpy floor with a flat floor between the bumps (spacing 4 R), with the
    TC guard: between collisions gravity changes kinetic plus potential energy of the normal
    component by nothing, so E(T) - E(0) - W_x = -dissipation + wall work, W_x = g_x sum(x(T)
    - x(0)) the work along the flow; and sum v(T) - sum v(0) = N g T - J_floor."""
    sim = bed(200, spacing=4.0, tc=1e-3, temperature=2.0)
    gx, gy = sim.gravity
    e0 = total_energy(sim)
    p0 = sim.velocities().sum(axis=0)
    t0 = sim.now
    x_unwrapped = sim.positions()[:, 0].copy()
    x_last = x_unwrapped.copy()

    def follow(s):
        # unwrap x between stops (no disk moves half a period in a chunk)
        nonlocal x_last
        x = s.positions()[:, 0]
        step = x - x_last
        step -= s.lx * np.round(step / s.lx)
        x_unwrapped[:] += step
        x_last = x.copy()

    x_start = x_unwrapped.copy()
    sim.run(collisions=100, chunk=0.5, callback=follow)
    assert sim.counts[eg.C_FIXED] > 100 and sim.counts[eg.C_WALL_LO] > 10
    assert sim.counts[eg.C_TC] > 0
    work_x = gx * float((x_unwrapped - x_start).sum())
    change = total_energy(sim) - e0 - work_x
    budget = -sim.acc[eg.A_DISS] + sim.acc[eg.A_WALL_WORK]
    assert budget < 0.0
    assert change == pytest.approx(budget, rel=1e-9, abs=1e-9 * abs(e0))
    p = sim.velocities().sum(axis=0)
    impulse = sim.n * np.array([gx, gy]) * (sim.now - t0) - sim.acc[[eg.A_LO_X, eg.A_LO_Y]]
    np.testing.assert_allclose(p - p0, impulse, rtol=1e-10, atol=1e-9 * sim.n)


def test_a_disk_sliding_over_a_fixed_disk_goes_on_over_it():
    """A disk in contact with a floor disk, moving along its surface (not approaching to
    round-off) while gravity presses it in: the contact would come again at once, without
    time advancing (a chute of 2000 disks froze so at t = 11.79). It leaves at the normal speed
    gravity gives it over tc instead, and goes on over the bump; every such push is the floor's
    work and momentum, so energy and momentum still balance."""
    a = math.radians(26.0)
    gx, gy = math.sin(a), -math.cos(a)
    n = np.array([0.7518796992455091, 0.6593003244823128])  # from the fixed disk to the disk
    pos = np.array([5.0, 0.0]) + 2.0 * n
    vel = 3.6e-5 * np.array([-n[1], n[0]])  # along the surface, uphill
    sim = lone_disk(pos[0], pos[1], vel[0], vel[1], gravity=(gx, gy), material=INELASTIC,
                    floor_disks=[5.0], tc=1e-4)  # fmt: skip
    e0 = total_energy(sim)
    sim.run(time_span=5.0, chunk=1e6)
    assert sim.now == pytest.approx(5.0)
    assert sim.counts[eg.C_FIXED] > 1000  # micro-bounces at the TC scale, each advancing time
    x, y = sim.positions()[0]
    assert x > 7.0 and y == pytest.approx(1.0, abs=0.5)  # down the bump's far side and on
    assert min(sim.min_gap()) >= -1e-12
    work_x = gx * (x - pos[0])
    change = total_energy(sim) - e0 - work_x
    budget = -sim.acc[eg.A_DISS] + sim.acc[eg.A_WALL_WORK]
    assert change == pytest.approx(budget, rel=1e-9, abs=1e-12)
    p = sim.velocities()[0] - vel
    impulse = np.array([gx, gy]) * sim.now - sim.acc[[eg.A_LO_X, eg.A_LO_Y]]
    np.testing.assert_allclose(p, impulse, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("spacing", "angle"), [(2.2, 25.0), (None, 0.0), (3.0, 15.0)])
def test_dense_inelastic_bed_never_overlaps(spacing, angle):
    sim = bed(300, spacing=spacing, angle=angle, tc=1e-4)
    gaps = []
    cells = []

    def watch(s):
        gaps.append(min(s.min_gap()))
        cells.append(invariants.cells_consistent(s))

    sim.run(collisions=150, chunk=5, callback=watch)
    assert all(cells)
    assert min(gaps) > -OVERLAP_TOL
    assert sim.acc[eg.A_CONTACT_ERR] < 1e-9
    floor = sim.counts[eg.C_FIXED] if spacing else sim.counts[eg.C_WALL_LO]
    assert floor > 100
    if spacing is not None and spacing < 2.0 * math.sqrt(3.0):
        # bumps closer than 2 sqrt(3) R hide the flat floor
        assert sim.counts[eg.C_WALL_LO] == 0


def test_disks_bouncing_on_a_bumpy_floor_never_pass_through_it():
    """A dilute elastic gas over fixed disks 4 R apart (and the flat floor between them),
    sampled every 0.02 time units: a contact missed by the quartic search, by its horizon or
    by a one-sided scan after a crossing would let a disk sink into a fixed disk for a while."""
    rng = np.random.default_rng(8)
    n = 30
    x = np.arange(n) * 2.0 + 0.5
    y = rng.uniform(4.0, 12.0, n)
    sim = Simulation(x, y, rng.normal(0.0, 2.0, n), rng.normal(0.0, 2.0, n),
                     rng.normal(0.0, 1.0, n), lx=60.0, ly=8.0, periodic_y=False,
                     material=ROUGH_ELASTIC, wall_type=1, gravity=(0.2, -1.0), open_top=True,
                     floor_disks=np.arange(0.0, 60.0, 4.0), height_capacity=8.0)  # fmt: skip
    p0 = sim.velocities().sum(axis=0)
    gaps = []
    for _ in range(5000):
        sim.run(time_span=0.02)
        gaps.append(sim.min_gap()[1])
    assert sim.counts[eg.C_FIXED] > 300 and sim.counts[eg.C_WALL_LO] > 20
    assert sim.counts[eg.C_CROSS] > 3000
    assert min(gaps) > -OVERLAP_TOL
    assert invariants.cells_consistent(sim)
    # momentum: gravity's impulse less the floor's, to round-off
    p = sim.velocities().sum(axis=0)
    impulse = n * np.array(sim.gravity) * sim.now - sim.acc[[eg.A_LO_X, eg.A_LO_Y]]
    np.testing.assert_allclose(p - p0, impulse, rtol=0.0, atol=1e-9 * n * sim.now)


def test_save_and_load_continue_bit_for_bit_with_gravity(tmp_path):
    a = bed(150, spacing=2.5, tc=1e-4)
    a.run(collisions=10)
    a.save(tmp_path / "state.npz")
    b = Simulation.load(tmp_path / "state.npz")
    assert b.gravity == a.gravity and b.open_top and np.array_equal(b.fixed, a.fixed)
    assert_identical(snapshot(a), snapshot(b))
    a.run(collisions=10)
    b.run(collisions=10)
    c = bed(150, spacing=2.5, tc=1e-4)
    c.run(collisions=20)
    assert_identical(snapshot(a), snapshot(b))
    assert_identical(snapshot(b), snapshot(c))
    assert c.counts[eg.C_FIXED] > 0


def test_a_disk_above_the_cells_is_never_lost():
    # cells cover 6 R; disks thrown far above come back down through the open top row
    rng = np.random.default_rng(4)
    n = 40
    x = np.arange(n) * 2.5 + 1.0
    y = np.full(n, 3.0)
    sim = Simulation(x, y, rng.normal(0, 1, n), rng.uniform(5, 15, n), np.zeros(n), lx=100.0,
                     ly=6.0, periodic_y=False, material=SMOOTH_ELASTIC, wall_type=1, y_lo=0.0,
                     gravity=(0.0, -1.0), open_top=True, height_capacity=6.0)  # fmt: skip
    e0 = total_energy(sim)
    top = []
    consistent = []

    def watch(s):
        top.append(s.positions()[:, 1].max())
        consistent.append(invariants.cells_consistent(s))

    sim.run(time_span=40.0, chunk=0.05, callback=watch)
    assert sim.now == pytest.approx(40.0)
    assert max(top) > 50.0 and all(consistent)
    # every disk has come back down to the floor at least once (flights under 30)
    assert sim.counts[eg.C_WALL_LO] >= n
    assert total_energy(sim) == pytest.approx(e0, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"gravity": (0.0, math.nan)}, r"gravity = .* must be finite"),
        ({"gravity": "down"}, r"gravity = 'down' must be a pair"),
        ({"open_top": True, "gravity": (0.0, 1.0)}, r"open_top = True needs gravity into"),
        ({"open_top": True, "periodic_y": True}, r"open_top = True needs a floor"),
        ({"floor_disks": [5.0, 25.0]}, r"floor_disks: every x must be in \[0, 20\)"),
        ({"floor_disks": [[1.0, 2.0, 3.0]]}, r"floor_disks has shape"),
        ({"floor_disks": [1.0], "floor_restitution": 0.0}, r"floor_restitution = 0.0 is out"),
    ],
)
def test_bad_gravity_and_floor_settings_name_the_setting(kw, match):
    base = dict(lx=20.0, ly=10.0, periodic_y=False, material=INELASTIC, wall_type=1,
                gravity=(0.0, -1.0))  # fmt: skip
    base.update(kw)
    with pytest.raises(ConfigError, match=match):
        Simulation([5.0], [5.0], [0.0], [0.0], [0.0], **base)


def test_a_disk_overlapping_a_floor_disk_is_refused():
    with pytest.raises(StateError, match="overlaps a wall or a floor disk"):
        lone_disk(5.5, 1.5, 0.0, 0.0, floor_disks=[5.0])


# ---------------------------------------------------------------------------------------------
# The quadratic roots: walls and cell edges


accels = st.floats(-3.0, 3.0).filter(lambda a: abs(a) >= 1e-3)


@PROPS
@given(st.floats(-10.0, 100.0), st.floats(-10.0, 10.0))
def test_wall_time_without_acceleration_is_the_straight_line_time(distance, speed):
    assert wall_contact_time_accel(distance, speed, 0.0) == wall_contact_time(distance, speed)
    assert wall_contact_time_accel(distance, speed, -0.0) == wall_contact_time(distance, speed)


def first_exit_brute_force(pos, vel, accel, lo, hi, lo_open, hi_open):
    """The first time a point on ``pos + vel s + accel s^2 / 2`` is outside ``[lo, hi]`` on an
    open side, from a dense sampling up to where it must have left for good, refined by
    bisection; ``(inf, None)`` if it never is."""
    span = hi - lo + 1.0
    a = abs(accel)
    s_end = 2.0 * (abs(vel) + math.sqrt(vel * vel + 2.0 * a * span)) / a + 2.0 * abs(vel) / a
    s = np.linspace(0.0, s_end, 400_001)
    # an excursion through a side holds the top (or bottom) of the flight: sample it too
    s_apex = -vel / accel
    if 0.0 < s_apex < s_end:
        s = np.sort(np.append(s, s_apex))
    p = pos + vel * s + 0.5 * accel * s * s
    out = np.zeros(s.shape, dtype=bool)
    if lo_open:
        out |= p < lo
    if hi_open:
        out |= p > hi
    if not out.any():
        return math.inf, None
    k = int(np.argmax(out))
    if k == 0:
        return 0.0, bool(hi_open and p[0] > hi)
    a_s, b_s = s[k - 1], s[k]
    side = bool(hi_open and p[k] > hi)
    edge = hi if side else lo
    sign = 1.0 if side else -1.0
    for _ in range(200):
        m = 0.5 * (a_s + b_s)
        if sign * (pos + vel * m + 0.5 * accel * m * m - edge) > 0.0:
            b_s = m
        else:
            a_s = m
    return b_s, side


@PROPS
@given(st.floats(2.0, 5.0), st.floats(0.0, 1.0), st.floats(-10.0, 10.0), accels, st.booleans(),
       st.booleans())  # fmt: skip
@example(2.0, 0.0, 1.0, -1.0, True, True)  # at the lower edge moving up: comes back at 2
@example(2.0, 1.0, -1.0, 1.0, True, True)  # at the upper edge moving down, pulled up
@example(2.0, 0.0, 0.0, -1.0, True, True)  # at rest on the lower edge, falling: now
@example(4.0, 0.2, 2.0, -1.0, True, True)  # rises 2 from 0.8: turns back under the top
@example(2.0, 0.5, 3.0, -1.0, True, False)  # top row: no upper edge
@example(2.0, 0.5, -3.0, -1.0, False, True)  # bottom row: no lower edge, back up through hi
def test_cell_exit_time_is_the_first_exit(height, frac, vel, accel, lo_open, hi_open):
    lo, hi = 0.0, height
    pos = lo + frac * height
    t, side = cell_exit_time(pos, vel, accel, lo, hi, lo_open, hi_open)
    tb, side_b = first_exit_brute_force(pos, vel, accel, lo, hi, lo_open, hi_open)
    # a sampling 4e5 points fine (and the top of the flight) refined by bisection: the same
    # exit to the root's conditioning, |dt| <= residual / |p'(root)| ...
    tol = 1e-12 * (1.0 + tb + abs(accel) * tb * tb) if tb < math.inf else 0.0
    speed = abs(vel + accel * tb) if tb < math.inf else 0.0
    if tb == math.inf or t < tb - tol / max(speed, 1e-6):
        # ... or an earlier one it cannot see, a graze: in by round-off, out by less than
        # round-off, at the edge and at the top of its flight
        if t < math.inf:
            assert abs(vel + accel * t) <= 1e-6
            edge = hi if side else lo
            assert abs(pos + vel * t + 0.5 * accel * t * t - edge) <= 1e-12
        return
    assert t <= tb + tol / max(speed, 1e-6)
    if speed > 1e-6:
        assert side == side_b
        assert t == pytest.approx(tb, abs=tol / speed + 1e-12)
    if 0.0 < t < math.inf:
        edge = hi if side else lo
        p = pos + vel * t + 0.5 * accel * t * t
        assert abs(p - edge) <= 1e-12 * (abs(pos) + abs(vel) * t + abs(accel) * t * t + 1.0)
        # it leaves: moving outwards (or at the top of its flight) at the root
        assert (vel + accel * t) * (1.0 if side else -1.0) >= -1e-12 * (abs(vel) + 1.0)


@PROPS
@given(st.floats(0.01, 10.0), st.floats(0.1, 3.0), st.floats(-1e-13, 1e-13))
def test_a_point_just_across_an_edge_and_moving_on_is_not_sent_back_at_once(v, g, off):
    """A crossing just made upwards leaves the point at its new cell's lower edge (within
    round-off) moving up: the next exit is where gravity brings it back to that edge (or the
    top of the cell), never now."""
    t, side = cell_exit_time(off, v, -g, 0.0, 1e6, True, True)
    assert not side
    assert t == pytest.approx((v + math.sqrt(v * v + 2.0 * g * off)) / g, rel=1e-12)
    assert t > 1.9 * v / g
    # and the mirror: a point just across the floor line of the old cell is not sent back up
    t, side = cell_exit_time(1.0 + off, -v, -g, 0.0, 1.0, True, True)
    assert not side and t == pytest.approx((-v + math.sqrt(v * v + 2.0 * g * (1.0 + off))) / g)


# ---------------------------------------------------------------------------------------------
# The quartic root: a falling disk against a fixed disk


def quartic(d, v, h, s):
    px = d[0] + (v[0] + h[0] * s) * s
    py = d[1] + (v[1] + h[1] * s) * s
    return px * px + py * py - 4.0


@PROPS
@given(st.floats(0.0, 2.0 * math.pi), st.floats(2.0 + 1e-6, 8.0), st.floats(-5.0, 5.0),
       st.floats(-5.0, 5.0), st.floats(0.0, 2.0 * math.pi), st.floats(0.05, 2.0),
       st.sampled_from([math.inf, 20.0, 3.0, 0.5]))  # fmt: skip
@example(1.5 * math.pi, 6.0, 0.0, 0.0, 1.5 * math.pi, 0.5, math.inf)  # falls straight onto it
@example(0.5 * math.pi, 4.0, 0.0, 3.0, 1.5 * math.pi, 0.5, math.inf)  # up, back, onto it
@example(0.0, 2.5, 0.0, 1.0, 1.5 * math.pi, 0.5, math.inf)  # beside it, passing by
def test_fixed_contact_time_against_a_dense_search(theta, dist, vx, vy, phi, half_g, horizon):
    d = (dist * math.cos(theta), dist * math.sin(theta))
    v = (vx, vy)
    h = (half_g * math.cos(phi), half_g * math.sin(phi))
    t = fixed_contact_time(d[0], d[1], vx, vy, h[0], h[1], 4.0, horizon)
    # where a contact can be at all: |d(s)| >= |h| s^2 - |v| s - |d| exceeds 2 beyond s_max
    av = math.hypot(vx, vy)
    s_max = (av + math.sqrt(av * av + 4.0 * half_g * (dist + 2.0))) / (2.0 * half_g)
    end = min(horizon, s_max)
    s = np.linspace(0.0, end, 200_001)
    f = quartic(d, v, h, s)
    inside = f < -1e-6  # a clear contact, not a graze within round-off
    if inside.any():
        # never missed, never late: the root is at or before the first clear contact
        assert t <= s[int(np.argmax(inside))]
    if t == math.inf:
        return
    # never invented: a root where the disks touch and approach (a contact the sampling
    # stepped over, or a graze, is one too)
    assert t <= end * (1.0 + 1e-9)
    scale = dist * dist + (av * t) ** 2 + (half_g * t * t) ** 2 + 4.0
    assert abs(quartic(d, v, h, t)) <= 1e-12 * scale
    # it approaches there
    px = d[0] + (vx + h[0] * t) * t
    py = d[1] + (vy + h[1] * t) * t
    assert px * (vx + 2.0 * h[0] * t) + py * (vy + 2.0 * h[1] * t) <= 1e-9 * math.sqrt(scale)


@PROPS
@given(st.floats(0.0, 2.0 * math.pi), st.floats(-5.0, 5.0), st.floats(-5.0, 5.0),
       st.floats(0.0, 2.0 * math.pi), st.floats(0.05, 2.0), st.floats(-1e-12, 1e-12))  # fmt: skip
def test_fixed_contact_from_contact(theta, vx, vy, phi, half_g, off):
    """At contact (to round-off): approaching collides now; moving away is given only the
    contact where gravity brings it back, never now."""
    n = (math.cos(theta), math.sin(theta))
    d = (n[0] * (2.0 + off), n[1] * (2.0 + off))
    h = (half_g * math.cos(phi), half_g * math.sin(phi))
    closing = d[0] * vx + d[1] * vy
    assume(abs(closing) > 1e-3)
    t = fixed_contact_time(d[0], d[1], vx, vy, h[0], h[1], 4.0, math.inf)
    if closing < 0.0:
        # in contact (or within round-off of it) and approaching: now, or within the time to
        # close a gap of 1e-12 at the closing speed |closing| / 2
        assert 0.0 <= t <= 4.0 * (max(off, 0.0) + 1e-15) / abs(closing)
        if (d[0] * d[0] + d[1] * d[1]) <= 4.0:
            assert t == 0.0
        return
    assert t > 0.0
    if t < math.inf:
        assert abs(quartic(d, (vx, vy), h, t)) <= 1e-10 * (1.0 + (vx * vx + vy * vy) * t * t
                                                         + half_g**2 * t**4)  # fmt: skip
        # apart in between
        s = np.linspace(0.0, t, 2001)[1:-1]
        assert (quartic(d, (vx, vy), h, s) > -1e-9).all()


@PROPS
@given(st.floats(0.15 * math.pi, 0.85 * math.pi), st.floats(1e-17, 1e-9), st.floats(0.0, 1e-6),
       st.floats(0.0, 2.0 * math.pi), st.floats(0.05, 2.0), st.floats(-0.5, 0.5))  # fmt: skip
@example(2.218594873483431, 4.440892098500626e-16, 9.83e-11, 1.466, 0.5, 0.44)  # seen in a bed
def test_a_disk_a_hair_above_a_fixed_disk_lands_on_it(theta, gap, speed, psi, half_g, tilt):
    """The top of a chattering bounce: a disk a hair above a fixed disk (closer than f's own
    round-off), nearly at rest, falls onto it. The contact is where it touches, to round-off,
    and it is not inside the fixed disk on the way there."""
    d = ((2.0 + gap) * math.cos(theta), (2.0 + gap) * math.sin(theta))
    v = (speed * math.cos(psi), speed * math.sin(psi))
    h = (half_g * math.sin(tilt), -half_g * math.cos(tilt))  # down a slope of |tilt| < 30 deg
    # gravity presses it onto the fixed disk (not past it, rolling off)
    assume(math.cos(theta) * h[0] + math.sin(theta) * h[1] < -0.2 * half_g)
    t = fixed_contact_time(d[0], d[1], v[0], v[1], h[0], h[1], 4.0, math.inf)
    assert 0.0 <= t < math.inf
    scale = 8.0 + (speed * t) ** 2 + (half_g * t * t) ** 2
    assert abs(quartic(d, v, h, t)) <= 1e-12 * scale
    # no later than the fall brings it in, after turning back from a speed of at most 1e-6
    assert t <= 10.0 * math.sqrt(gap / half_g) + 1e-5 / half_g
    s = np.linspace(0.0, t, 2001)[1:-1]
    assert (quartic(d, v, h, s) > -1e-12 * scale).all()


@PROPS
@given(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_fixed_contact_without_gravity_is_the_pair_rule(dx, dy, vx, vy):
    assume(dx * dx + dy * dy > 0.01)
    t = fixed_contact_time(dx, dy, vx, vy, 0.0, 0.0, 4.0, math.inf)
    assert t == pair_contact_time(-dx, -dy, -vx, -vy, 4.0)
