"""The event calendar: the bucket queue gives the events in the order of ``(key, disk)``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow import calendar as cal
from granflow import engine as eg
from granflow import invariants
from granflow.config import Material, load_config
from granflow.flows.couette import ConvergenceWarning, CouetteRun
from granflow.simulation import Simulation


def _expected(keys):
    """The reference: the smallest finite key, ties to the smaller disk."""
    finite = np.flatnonzero(np.isfinite(keys))
    if finite.size == 0:
        return np.inf, -1
    k = finite[np.lexsort((finite, keys[finite]))[0]]
    return keys[k], int(k)


def _slots(keys):
    """Event slots as the engine keeps them (collision, crossing: the key is the earlier), with
    ``keys`` in the collision slot; returns the slots and a view of that column."""
    slots = np.full((keys.shape[0], 2), np.inf)
    slots[:, 0] = keys
    return slots, slots[:, 0]


def _hold(n, steps, rng, *, tie_every=0, reset_every=0, scale_at=None, others=0, advance_at=0):
    """Pop the earliest event and re-file its disk later, as the engine does, checking every
    pop against the reference; with ``advance_at``, the queue moves on while that many entries
    or fewer are left in the near list (as the engine does for large systems). Returns the
    queue."""
    keys = rng.exponential(1.0, n)
    keys[rng.random(n) < 0.05] = np.inf
    slots, keys = _slots(keys)
    q = cal.new_queue(n)
    cal.queue_rebuild(q, slots, 0.0, 0.0)
    now = 0.0
    scale = 1.0
    for step in range(steps):
        t, i = cal.queue_top(q, slots, now)
        assert (t, i) == _expected(keys), step
        if i < 0:
            break
        cal.queue_pop(q)
        now = t
        if 0 < q[cal.Q_QI][cal.QI_NEAR] <= advance_at:
            cal.queue_advance(q, slots, now)
        if scale_at is not None and step == scale_at:
            scale = 1000.0  # the gas cooled: events a thousand times further apart
        if tie_every and step % tie_every == 0:
            new = now  # a collision at once (dt = 0)
        elif rng.random() < 0.02:
            new = np.inf
        else:
            new = now + scale * rng.exponential(1.0)
        keys[i] = new
        cal.queue_push(q, i, new, now, slots)
        for _ in range(others):
            # another disk re-predicted without an event of its own (its old entry goes stale)
            j = int(rng.integers(n))
            if np.isfinite(keys[j]) or rng.random() < 0.5:
                keys[j] = now + scale * rng.exponential(1.0)
                cal.queue_push(q, j, keys[j], now, slots)
        if reset_every and step % reset_every == reset_every - 1:
            # a restart: rebuilt from the keys alone, it must continue identically
            q = cal.new_queue(n)
            cal.queue_rebuild(q, slots, now, 0.0)
        assert cal.queue_consistent(q, slots)
    return q


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 120),
    seed=st.integers(0, 2**31),
    tie_every=st.sampled_from([0, 3, 17]),
    others=st.integers(0, 2),
    advance_at=st.sampled_from([0, 1, 6, cal.ADVANCE_KEEP]),
)
def test_pops_follow_key_then_disk_order(n, seed, tie_every, others, advance_at):
    _hold(n, 300, np.random.default_rng(seed), tie_every=tie_every, others=others,
          advance_at=advance_at)  # fmt: skip


def test_rebuilt_queue_continues_identically():
    _hold(200, 2000, np.random.default_rng(3), reset_every=150, others=1)


@pytest.mark.parametrize("advance_at", [0, 6])
def test_width_follows_a_change_of_time_scale(advance_at):
    q = _hold(300, 6000, np.random.default_rng(4), scale_at=2000, advance_at=advance_at)
    assert q[cal.Q_QI][cal.QI_REBUILDS] > 1  # the width was re-estimated, order kept


def test_moving_on_early_keeps_the_order_through_empty_buckets_and_rebuilds():
    # sparse events (many empty buckets), restarts and others re-filed: the near list then
    # spans several buckets and the entries kept must still come first
    _hold(400, 4000, np.random.default_rng(8), advance_at=cal.ADVANCE_KEEP, others=2,
          reset_every=700, tie_every=11)  # fmt: skip


def test_stale_entries_filling_the_pool_force_a_rebuild():
    # re-filing disks without ever popping leaves old entries behind until the pool is full
    n = 64
    rng = np.random.default_rng(5)
    keys = 1.0 + rng.random(n)
    slots, keys = _slots(keys)
    q = cal.new_queue(n)
    cal.queue_rebuild(q, slots, 0.0, 0.0)
    rebuilds = q[cal.Q_QI][cal.QI_REBUILDS]
    for _ in range(20 * n):
        j = int(rng.integers(n))
        keys[j] = 1.0 + rng.random()
        cal.queue_push(q, j, keys[j], 0.0, slots)
    cal.queue_top(q, slots, 0.0)  # files the inbox
    assert q[cal.Q_QI][cal.QI_REBUILDS] > rebuilds
    assert cal.queue_consistent(q, slots)
    got = []
    for _ in range(n):
        t, i = cal.queue_top(q, slots, 0.0)
        assert (t, i) == _expected(keys)
        cal.queue_pop(q)
        keys[i] = np.inf
        got.append(i)
    assert sorted(got) == list(range(n))
    assert cal.queue_top(q, slots, 0.0) == (np.inf, -1)


def test_a_full_pool_keeps_the_count_the_width_is_judged_by():
    """Rebuilt because stale entries fill its pool, the queue keeps its width and the count of
    entries a bucket since the width was last judged: a pool filling every few buckets (a bed
    whose events crowd into buckets far too wide) would otherwise leave the width unjudged."""
    n = 64
    rng = np.random.default_rng(5)
    slots, keys = _slots(1.0 + rng.random(n))
    q = cal.new_queue(n)
    cal.queue_rebuild(q, slots, 0.0, 0.0)
    qi = q[cal.Q_QI]
    rebuilds = qi[cal.QI_REBUILDS]
    width = q[cal.Q_QF][cal.QF_WIDTH]
    qi[cal.QI_LAP] = 1234  # entries since the width was last judged, and buckets
    qi[cal.QI_STEPS] = 7
    for _ in range(20 * n):
        j = int(rng.integers(n))
        keys[j] = 1.0 + rng.random()
        cal.queue_push(q, j, keys[j], 0.0, slots)  # the inbox, filed when full
    assert qi[cal.QI_REBUILDS] > rebuilds
    assert (qi[cal.QI_LAP], qi[cal.QI_STEPS]) == (1234, 7)
    assert q[cal.Q_QF][cal.QF_WIDTH] == width
    assert cal.queue_consistent(q, slots)


def test_bucket_queue_agrees_with_the_tree():
    n = 500
    rng = np.random.default_rng(6)
    keys = rng.exponential(1.0, n)
    slots, keys = _slots(keys)
    q = cal.new_queue(n)
    cal.queue_rebuild(q, slots, 0.0, 0.0)
    times, winners = cal.new_calendar(n)
    cal.calendar_build(times, winners, keys)
    for _ in range(3000):
        t, i = cal.queue_top(q, slots, 0.0)
        t2, i2 = cal.calendar_next(times, winners)
        assert (t, i) == (t2, i2)
        cal.queue_pop(q)
        keys[i] = t + rng.exponential(1.0)
        cal.queue_push(q, i, keys[i], t, slots)
        cal.calendar_update(times, winners, n, i, keys[i])


def _engine_queue_ok(sim):
    return cal.queue_consistent(sim.state[eg.S_QUEUE :], sim.state[eg.S_KIN])


@pytest.mark.parametrize("n", [50, 2000])
def test_engine_keeps_every_disk_filed(n):
    sim = Simulation.box(n, 0.5, seed=2)
    assert _engine_queue_ok(sim)
    for _ in range(3):
        sim.run(collisions=5)
        assert _engine_queue_ok(sim)
        assert sim.min_gap()[0] > -1e-9


@pytest.mark.parametrize("nu", [0.3, 0.6])
def test_a_large_box_runs_alike_with_its_data_fetched_ahead(nu):
    # from PARTNER_PREFETCH_MIN_N disks on every look-ahead stage runs (they read cell heads
    # and records of disks a few events ahead); the physics must not notice
    n = eg.PARTNER_PREFETCH_MIN_N + 1000
    elastic = Material(restitution=1.0, tangential_restitution=-1.0)
    sim = Simulation.box(n, nu, material=elastic, seed=5)
    e0 = sum(sim.kinetic_energy())
    sim.run(collisions=2)
    assert _engine_queue_ok(sim)
    assert invariants.cells_consistent(sim)
    assert sim.min_gap()[0] > -1e-9
    assert abs(sum(sim.kinetic_energy()) / e0 - 1.0) < 1e-12


def test_engine_keeps_every_disk_filed_in_the_couette_cell():
    # the moving upper wall re-predicts the disks near it at every control step
    config = load_config({
        "cell": {"kind": "couette", "particles": 150, "length": 30.0, "wall": "B",
                 "normal_stress": 0.005, "start_solid_fraction": 0.5},
        "run": {"seed": 3, "settle": 20, "average": 10, "strips": 10, "settle_strain": 0,
                "average_strain": 0},
        "output": {"snapshot": False},
    })  # fmt: skip
    checked = []

    def check(run):
        assert _engine_queue_ok(run.sim)
        checked.append(run.cpp)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        run = CouetteRun(config)
        # every control step and sample a stop of the Python loop, so the check sees each
        # (the compiled loops take the same steps: tests/test_averaging_speed.py)
        run.compiled_control = run.compiled_sampling = False
        run.run(callback=check)
    assert len(checked) > 5


def test_moving_on_with_more_left_than_the_inbox_holds_does_nothing():
    n = 40
    keys = np.linspace(1.0, 2.0, n)
    slots, keys = _slots(keys)
    q = cal.new_queue(n)
    cal.queue_rebuild(q, slots, 0.0, 10.0)  # one wide bucket: everything in the near list
    qi = q[cal.Q_QI]
    assert qi[cal.QI_NEAR] == n > q[cal.Q_IN_T].shape[0]
    before = [a.copy() for a in q]
    assert not cal.queue_advance(q, slots, 0.0)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(q, before, strict=True))  # untouched
    assert cal.queue_top(q, slots, 0.0) == (1.0, 0)
