"""The compiled measurements equal the former array code on recorded engine states.

States are recorded mid-run from a type-A and a type-B Couette cell and a periodic box (the
disks' records at their own times, as the engine keeps them). Each measurement reads them
through ``accumulate_records`` (and the array methods through the same kernels) and is
compared, sample after sample, with :mod:`measure_reference`, the former code fed with
``Simulation.positions()``: every accumulated sum and count, bit for bit.
"""

from __future__ import annotations

import math
import tracemalloc
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

import measure_reference as ref
from granflow import engine as eg
from granflow.config import load_config
from granflow.flows.couette import CouetteRun
from granflow.measure import (
    CollisionAngleHistogram,
    PairCorrelation,
    RadialDistribution,
    StripProfiles,
    VelocityDistribution,
    contact_pair_distribution,
    distributions,
    paircorr,
    strips,
)
from granflow.measure._bins import ABOVE, BELOW, EDGE_SLACK, product_bin
from granflow.simulation import Simulation

SAMPLES = 4
CONTACT_TOL = 0.1
BETA = 0.5


def _couette_states(wall, seed):
    cfg = load_config({
        "cell": {"kind": "couette", "particles": 120, "length": 24.0, "wall": wall, "gap": 30.0},
        "run": {"seed": seed, "settle": 1, "average": 1, "progress": False},
    })  # fmt: skip
    sim = CouetteRun(cfg).sim
    sim.run(collisions=20.0)
    return _states(sim)


def _box_states():
    sim = Simulation.box(300, 0.45, seed=3)
    sim.run(collisions=5.0)
    return _states(sim)


def _states(sim):
    states = []
    for _ in range(SAMPLES):
        sim.run(collisions=0.7)
        states.append(_record(sim))
    states.append(_shifted(states[-1]))
    return states


def _shifted(s):
    """The same disks with their records a period away (as a record may lie beyond the
    periodic edge until its crossing is processed): the positions are wrapped back."""
    kin = s["kin"].copy()
    n = kin.shape[0]
    kin[::2, eg.K_X] += s["length"]
    kin[1::2, eg.K_X] -= s["length"]
    if s["periodic"]:
        kin[: n // 2, eg.K_Y] += s["height"]
    xs, ys = eg.synchronized((kin,), s["now"], s["length"], s["height"], s["periodic"])
    return {**s, "kin": kin, "x": xs, "y": ys}


def _record(sim):
    pos = sim.positions()
    kin = sim.state[eg.S_KIN].copy()
    if sim.sliding_rows:
        # on sliding cell rows (the Couette cell) the measurements read the lab frame's records
        # (Simulation.lab_records, at t = now); stored here back at each disk's own time, as
        # the engine stores its records, so that the kernels' lazy reading is tried too
        kin = sim.lab_records().copy()
        t = sim.column("t")
        kin[:, eg.K_X] -= kin[:, eg.K_U] * (sim.now - t)
        kin[:, eg.K_Y] -= kin[:, eg.K_V] * (sim.now - t)
        kin[:, eg.K_T] = t
        height = sim.upper_wall if not sim.periodic_y else float(sim.prm[eg.P_LY])
        xs, ys = eg.synchronized((kin,), sim.now, sim.lx, height, sim.periodic_y)
        pos = np.column_stack((xs, ys))
    return {
        "kin": kin, "now": sim.now, "x": pos[:, 0], "y": pos[:, 1],
        "u": sim.u.copy(), "v": sim.v.copy(), "w": sim.w.copy(), "length": sim.lx,
        "height": sim.upper_wall if not sim.periodic_y else float(sim.prm[eg.P_LY]),
        "periodic": sim.periodic_y,
    }  # fmt: skip


@pytest.fixture(scope="module")
def recorded():
    return {
        "couette A": _couette_states("A", 5),
        "couette B": _couette_states("B", 6),
        "box": _box_states(),
    }


COUETTE = ["couette A", "couette B"]
ALL = [*COUETTE, "box"]
STRIPS = [12, np.array([0.0, 0.05, 0.07, 0.3, 0.31, 0.5, 0.8, 1.0])]


def test_the_states_hold_the_hard_cases(recorded):
    """Disks straddling strip edges and touching walls, records lying beyond the periodic
    edge in x (positions wrapped from the lazy records), pairs across it."""
    for name, states in recorded.items():
        kin = states[-1]["kin"]
        s = states[-2]
        raw_x = kin[:, eg.K_X] + kin[:, eg.K_U] * (s["now"] - kin[:, eg.K_T])
        assert np.any(raw_x < 0.0) and np.any(raw_x >= s["length"]), name
        assert np.any(s["kin"][:, eg.K_T] < s["now"]), name
        edges = np.linspace(0.0, 1.0, 13) * s["height"]
        assert np.any(np.abs(s["y"][:, None] - edges[1:-1]) < 1.0), name
        dx = s["x"][:, None] - s["x"][None, :]
        assert np.any(np.abs(dx) > s["length"] - 2.1), name  # pairs across x = 0
        if name in COUETTE:
            assert np.any(s["y"] < 1.05) and np.any(s["y"] > s["height"] - 1.05), name
        else:
            assert np.any(s["y"] < 1.0) and np.any(s["y"] > s["height"] - 1.0), name


@pytest.mark.parametrize("strips", STRIPS, ids=["uniform", "uneven"])
@pytest.mark.parametrize("flow", ALL)
def test_strip_sums_equal_the_array_code(recorded, flow, strips):
    states = recorded[flow]
    periodic = states[0]["periodic"]
    ours = StripProfiles(states[0]["height"], strips, beta=BETA, periodic=periodic)
    theirs = ref.StripProfiles(ours.edges_over_H, periodic=periodic)
    arrays = StripProfiles(states[0]["height"], strips, beta=BETA, periodic=periodic)
    for s in states:
        ours.accumulate_records(s["kin"], s["now"], s["length"], s["height"])
        theirs.accumulate(s["y"], s["u"], s["v"], s["w"], s["length"], s["height"])
        arrays.accumulate(s["x"], s["y"], s["u"], s["v"], s["w"], s["length"], s["height"])
        for mine in (ours, arrays):
            np.testing.assert_array_equal(mine._sums, theirs._sums)
            np.testing.assert_array_equal(mine._densities, theirs._densities)
            assert mine._height_sum == theirs._height_sum
            assert mine.n_samples == theirs._n_samples
        # one snapshot alone
        snap = ours.instantaneous(s["y"], s["u"], s["v"], s["w"], s["length"], s["height"])
        edges, sums, (mu, mv, mw, uu, vv, oo, uv) = theirs.instantaneous(
            s["y"], s["u"], s["v"], s["w"], s["length"], s["height"]
        )
        np.testing.assert_array_equal(snap.edges, edges)
        np.testing.assert_array_equal(snap.n_disks, sums[:, 0])
        for got, want in ((snap.u, mu), (snap.v, mv), (snap.omega, mw), (snap.uu, uu),
                          (snap.vv, vv), (snap.omega_var, oo), (snap.uv, uv)):  # fmt: skip
            np.testing.assert_array_equal(got, want)
    assert np.all(ours._sums[:, 0] > 0.0)  # every strip held disks


@pytest.mark.parametrize("strips", STRIPS, ids=["uniform", "uneven"])
@pytest.mark.parametrize("flow", ALL)
def test_velocity_distributions_equal_the_array_code(recorded, flow, strips):
    states = recorded[flow]
    periodic = states[0]["periodic"]
    profiles = StripProfiles(states[0]["height"], strips, beta=BETA, periodic=periodic)
    reference_profiles = ref.StripProfiles(profiles.edges_over_H, periodic=periodic)
    ours = VelocityDistribution(bins=20, x_max=3.0, beta=BETA)
    arrays = VelocityDistribution(bins=20, x_max=3.0, beta=BETA)
    theirs = ref.VelocityDistribution(bins=20, x_max=3.0, beta=BETA)
    for s in states:
        y, u, v, w = s["y"], s["u"], s["v"], s["w"]
        ours.accumulate_records(s["kin"], s["now"], profiles, s["height"])
        snap = profiles.instantaneous(y, u, v, w, s["length"], s["height"])
        arrays.accumulate_strips(y, u, v, w, snap)
        edges, _, strip_moments = reference_profiles.instantaneous(
            y, u, v, w, s["length"], s["height"]
        )
        theirs.accumulate_strips(y, u, v, w, edges, strip_moments,
                                 s["height"] if periodic else None)  # fmt: skip
        for mine in (ours, arrays):
            for name in ref.NAMES:
                np.testing.assert_array_equal(mine._counts[name], theirs.counts[name], name)
                np.testing.assert_array_equal(mine._counts_sq[name], theirs.counts_sq[name])
                assert mine._totals[name] == theirs.totals[name], name
    assert all(ours._counts[name].sum() > 0.0 for name in ref.NAMES)
    # values outside the range too: a total exceeds what the bins hold
    assert any(ours._totals[name] > ours._counts[name].sum() for name in ref.NAMES)


def test_velocity_distribution_with_given_values_equals_the_array_code(recorded):
    s = recorded["couette B"][-1]
    rng = np.random.default_rng(2)
    n = s["u"].shape[0]
    weight = rng.uniform(0.0, 1.0, n)
    # a constant mean and variance, and per-disk ones (one with no spread: skipped)
    means = tuple(rng.normal(0.0, 0.01, n) for _ in range(3))
    variances = (rng.uniform(0.0, 0.002, n), np.zeros(n), rng.uniform(0.0, 0.003, n))
    local = [(0.01, -0.02, 0.0, 0.002, 0.001, 0.003), (*means, *variances)]
    for mu, mv, mw, vu, vv, vw in local:
        ours = VelocityDistribution(bins=15, x_max=2.5, beta=BETA).accumulate(
            s["u"], s["v"], s["w"], mu, mv, mw, vu, vv, vw, weight
        )
        theirs = ref.VelocityDistribution(bins=15, x_max=2.5, beta=BETA).accumulate(
            s["u"], s["v"], s["w"], mu, mv, mw, vu, vv, vw, weight
        )
        for name in ref.NAMES:
            np.testing.assert_array_equal(ours._counts[name], theirs.counts[name])
            np.testing.assert_array_equal(ours._counts_sq[name], theirs.counts_sq[name])
            assert ours._totals[name] == theirs.totals[name]


@pytest.mark.parametrize("flow", COUETTE)
def test_pair_correlations_equal_the_array_code(recorded, flow):
    states = recorded[flow]
    length = states[0]["length"]
    ours = PairCorrelation(200, 0.5 * length)
    arrays = PairCorrelation(200, 0.5 * length)
    theirs = ref.PairCorrelation(200, 0.5 * length)
    for s in states:
        ours.accumulate_records(s["kin"], s["now"], length, s["height"])
        arrays.accumulate(s["x"], s["y"], length, s["height"])
        theirs.accumulate(s["x"], s["y"], length, s["height"])
        for mine in (ours, arrays):
            np.testing.assert_array_equal(mine._counts_y, theirs.counts_y)
            np.testing.assert_array_equal(mine._counts_x, theirs.counts_x)
            np.testing.assert_array_equal(mine._area_y, theirs.area_y)
            assert mine._area_x == theirs.area_x
            assert mine._n_test == theirs.n_test
            assert mine._band_area == theirs.band_area
    assert ours._counts_x.sum() > 0 and np.any(ours._area_y < ours._area_y.max())


@pytest.mark.parametrize("flow", ALL)
def test_contact_angles_equal_the_array_code(recorded, flow):
    states = recorded[flow]
    periodic = states[0]["periodic"]
    bins = 18
    ours = CollisionAngleHistogram(bins, kind="contact")
    theirs = np.zeros(bins, dtype=np.int64)
    everywhere = np.zeros(bins, dtype=np.int64)
    for s in states:
        x, y, h, length = s["x"], s["y"], s["height"], s["length"]
        period = h if periodic else None
        lo, hi = (0.2 * h, 0.8 * h) if not periodic else (-np.inf, np.inf)
        ours.accumulate_contact_records(s["kin"], s["now"], length, lo, hi, CONTACT_TOL,
                                        period_y=period)  # fmt: skip
        bulk = (y >= lo) & (y <= hi)
        theirs += ref.contact_angle_counts(x[bulk], y[bulk], length, period or 1.0, periodic,
                                           2.0, CONTACT_TOL, bins)  # fmt: skip
        np.testing.assert_array_equal(ours.counts, theirs)
        mine = contact_pair_distribution(x, y, length, bins, CONTACT_TOL, period_y=period)
        every_pair = ref.contact_angle_counts(x, y, length, period or 1.0, periodic, 2.0,
                                              CONTACT_TOL, bins)  # fmt: skip
        np.testing.assert_array_equal(mine.counts, every_pair)
        everywhere += mine.counts
    assert ours.counts.sum() > 0
    # the bulk of a Couette cell holds some of the contacts; the box all of them
    assert (everywhere.sum() > ours.counts.sum()) == (not periodic)


@pytest.mark.parametrize("r_min", [0.0, 1.5])
def test_radial_distribution_equals_the_array_code(recorded, r_min):
    states = recorded["box"]
    ours = RadialDistribution(60, 8.0, r_min=r_min)
    arrays = RadialDistribution(60, 8.0, r_min=r_min)
    theirs = np.zeros(60, dtype=np.int64)
    for s in states:
        ly = s["height"]
        ours.accumulate_records(s["kin"], s["now"], s["length"], ly)
        arrays.accumulate(s["x"], s["y"], s["length"], ly)
        theirs += ref.radial_counts(s["x"], s["y"], s["length"], ly, r_min, 8.0, 60)
        np.testing.assert_array_equal(ours.bin_counts, theirs)
        np.testing.assert_array_equal(arrays.bin_counts, theirs)
        assert ours._pairs_norm == arrays._pairs_norm
    assert theirs.sum() > 0


def test_a_couette_run_measures_as_the_array_code_would():
    """The run's own sampling (records) against the array code fed with its positions."""
    cfg = load_config({
        "cell": {"kind": "couette", "particles": 150, "length": 30.0, "wall": "B", "gap": 24.0},
        "run": {"seed": 9, "settle": 5, "average": 4, "progress": False},
    })  # fmt: skip
    run = CouetteRun(cfg)
    run.compiled_sampling = False  # every sample through run._sample, wrapped below
    profiles = ref.StripProfiles(run.profiles.edges_over_H)
    velocity = ref.VelocityDistribution(cfg.measure.velocity_bins, cfg.measure.velocity_x_max,
                                        beta=cfg.material.inertia)  # fmt: skip
    pairs = ref.PairCorrelation(run.pairs.bins, run.pairs.r_max)
    contacts = np.zeros(cfg.measure.angle_bins, dtype=np.int64)
    sample = run._sample
    margin = cfg.measure.bulk_margin

    def both():
        # (called after the sample is counted) distributions every distribution_every samples
        due = (run.samples - 1) % run.distribution_every == 0
        sim = run.sim
        pos = sim.positions()
        x, y, u, v, w = pos[:, 0], pos[:, 1], sim.u.copy(), sim.v.copy(), sim.w.copy()
        h, length = run.height, run.length
        sample()
        profiles.accumulate(y, u, v, w, length, h)
        if due:
            edges, _, strip_moments = profiles.instantaneous(y, u, v, w, length, h)
            velocity.accumulate_strips(y, u, v, w, edges, strip_moments)
            pairs.accumulate(x, y, length, h)
            bulk = (y >= margin * h) & (y <= (1.0 - margin) * h)
            contacts[:] += ref.contact_angle_counts(x[bulk], y[bulk], length, 1.0, False, 2.0,
                                                    0.1, contacts.shape[0])  # fmt: skip

    run._sample = both
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (a short run: not converged)
        run.run()
    assert run.profiles.n_samples == profiles._n_samples > 10
    np.testing.assert_array_equal(run.profiles._sums, profiles._sums)
    np.testing.assert_array_equal(run.profiles._densities, profiles._densities)
    for name in ref.NAMES:
        np.testing.assert_array_equal(run.velocity._counts[name], velocity.counts[name])
    np.testing.assert_array_equal(run.pairs._counts_y, pairs.counts_y)
    np.testing.assert_array_equal(run.pairs._area_y, pairs.area_y)
    np.testing.assert_array_equal(run.contacts.counts, contacts)


@njit
def _repeat_strips(times, kin, now, edges_over_H, h, length, edges, sample, totals, densities):
    for _ in range(times):
        strips._accumulate(kin, now, 0.0, 0.0, edges_over_H, h, length, 1.0, 0.0, edges, sample,
                           totals, densities)  # fmt: skip


@njit
def _repeat_velocity(times, kin, now, edges, sums, moments, local, counts, counts_sq, totals,
                     added, entry_disk, entry_strip, entry_weight):  # fmt: skip
    for _ in range(times):
        distributions._strip_velocity_sample(
            kin, now, 0.0, 0.0, edges, 1.0, 0.0, sums, moments, local, 0.5, 4.0, 40, counts,
            counts_sq, totals, added, entry_disk, entry_strip, entry_weight,
        )  # fmt: skip


@njit
def _repeat_pairs(times, kin, now, length, h, counts_y, counts_x, area_y, avail, xs, ys, order,
                  ysorted):  # fmt: skip
    for _ in range(times):
        paircorr._normal_parallel_sample(kin, now, length, length, 0.5 * h, 2.0, 2.0, 1.0,
                                         h - 1.0, 0.5 * length, counts_y, counts_x, area_y,
                                         avail, xs, ys, order, ysorted, False)  # fmt: skip


@njit
def _repeat_contacts(times, kin, now, length, h, counts, xs, ys, index, start, order, cell_of):
    for _ in range(times):
        distributions._contact_counts(kin, now, length, 0.0, 0.2 * h, 0.8 * h, length, 1.0,
                                      False, 2.0, 0.1, counts, xs, ys, index, start, order,
                                      cell_of)  # fmt: skip


def _allocations(repeat, times):
    """Arrays numba allocates (and unboxes) during ``repeat(times)``."""
    from numba.core.runtime import _nrt_python, rtsys

    was_enabled = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        repeat(times)
        return rtsys.get_allocation_stats().alloc - before
    finally:
        if not was_enabled:
            _nrt_python.memsys_disable_stats()


def test_a_sample_allocates_nothing(recorded):
    """After the first sample nothing is allocated: the kernels, called once or five times
    from compiled code, make the same allocations (those of passing the arrays in), and the
    Python methods around them leave numpy's traced memory as it was."""
    s = recorded["couette B"][-1]
    kin, now, length, h = s["kin"], s["now"], s["length"], s["height"]
    profiles = StripProfiles(h, 20, beta=BETA)
    velocity = VelocityDistribution(beta=BETA)
    pairs = PairCorrelation(200, 0.5 * length)
    contacts = CollisionAngleHistogram(36, kind="contact")

    def one_sample():
        profiles.accumulate_records(kin, now, length, h)
        velocity.accumulate_records(kin, now, profiles, h)
        pairs.accumulate_records(kin, now, length, h)
        contacts.accumulate_contact_records(kin, now, length, 0.2 * h, 0.8 * h, CONTACT_TOL)

    one_sample()
    p, v, c = profiles, velocity._scratch, contacts._scratch
    repeats = {
        "strips": lambda k: _repeat_strips(k, kin, now, p.edges_over_H, h, length, p._edges,
                                           p._sample_sums, p._sums, p._densities),
        "velocity": lambda k: _repeat_velocity(
            k, kin, now, v["edges"], v["sums"], v["moments"], v["local"],
            velocity._count_table, velocity._count_sq_table, velocity._total_table,
            velocity._added, *v["entries"]),
        "pairs": lambda k: _repeat_pairs(k, kin, now, length, h, pairs._counts_y,
                                         pairs._counts_x, pairs._area_y, pairs._scratch[4],
                                         *pairs._scratch[:4]),
        "contacts": lambda k: _repeat_contacts(k, kin, now, length, h, contacts._counts, c.x,
                                               c.y, c.index, c.start, c.order, c.cell_of),
    }  # fmt: skip
    for name, repeat in repeats.items():
        repeat(1)  # compiled
        assert _allocations(repeat, 5) == _allocations(repeat, 1), name
    tracemalloc.start()
    try:
        snap0 = tracemalloc.take_snapshot()
        for _ in range(5):
            one_sample()
        snap1 = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    numpy_memory = [tracemalloc.DomainFilter(True, np.lib.tracemalloc_domain)]
    grown = [
        d
        for d in snap1.filter_traces(numpy_memory).compare_to(
            snap0.filter_traces(numpy_memory), "filename"
        )
        if d.size_diff > 0
    ]
    assert grown == []


# ---------------------------------------------------------------------- bins from products


@settings(max_examples=300, deadline=None)
@given(
    nbins=st.integers(1, 400),
    x_max=st.floats(0.01, 50.0),
    edge=st.integers(-3, 403),
    ulps=st.integers(-40, 40),
    component=st.booleans(),
)
def test_a_bin_from_products_is_the_bin_of_the_quotient(nbins, x_max, edge, ulps, component):
    """Values at and a few ulp either side of every bin edge (and the range's ends), X-like
    (lo = 0) and component-like (lo = -x_max): wherever the product decides, it decides as
    the quotient does."""
    lo, hi = (-x_max, x_max) if component else (0.0, x_max)
    nb = 2 * nbins if component else nbins
    width = (hi - lo) / nb
    value = lo + edge * width
    value = value + ulps * math.ulp(value) if value != 0.0 else ulps * 5e-324
    q_exact = (value - lo) / width
    inv_width = 1.0 / width
    q = (value - lo) * inv_width
    b = product_bin(q, nb, EDGE_SLACK * (abs(value) + abs(lo) + hi) * inv_width)
    if b >= 0:
        assert lo <= value <= hi and b == min(int(q_exact), nb - 1)
    elif b == BELOW:
        assert value < lo
    elif b == ABOVE:
        assert value > hi
