"""The event-driven engine on small periodic boxes: conservation laws, overlap invariant,
exact reproducibility and restart, invalid input, the random start and the TC model.

Units are the engine's: R = m = 1, I = beta. Totals are sums over disks; ``kinetic_energy()``
returns means per disk, so the total is ``N * (E_trans + E_rot)``.

Tolerances are round-off bounds. One collision changes velocities by sums of a few float64
products of O(1) numbers (T = 1), so it adds an error of a few ulp (eps = 2.2e-16) to any
conserved total; over K collisions the error grows at worst like K eps and typically like
sqrt(K) eps. Each bound below states K and the margin it leaves; any modelling error (a wrong
factor in an impulse, a missed or doubled collision) is O(1) of a collision's energy, many
orders of magnitude above them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from granflow import engine as eg
from granflow.config import Material, load_config
from granflow.errors import ConfigError, GranflowError, StateError
from granflow.io import load_npz, save_npz
from granflow.simulation import COLUMNS, Simulation

EPS = np.finfo(float).eps
SMOOTH = Material(restitution=1.0, tangential_restitution=-1.0)
PERFECTLY_ROUGH = Material(restitution=1.0, tangential_restitution=1.0)
FULLY_ROUGH = Material(restitution=0.8, tangential_restitution=0.0)
# every parameter of Walton's model away from its special values (sliding and sticking)
GENERIC = Material(restitution=0.9, tangential_restitution=0.3, friction=0.2, inertia=0.4)
# the engine's own overlap tolerance (simulation.OVERLAP_TOL, relative to the diameter)
OVERLAP_TOL = 1e-9 * 2.0


def total_energy(sim):
    return sim.n * sum(sim.kinetic_energy())


def box_size(sim):
    return sim.lx, sim.area() / sim.lx


def brute_min_gap(sim):
    """Smallest surface gap over all pairs (minimum image), independent of the engine's cells:
    a k-d tree on the periodic box finds every pair closer than 2.5 R."""
    lx, ly = box_size(sim)
    p = sim.positions()
    p = np.where(p >= (lx, ly), p - (lx, ly), p)  # wrapping can round up to exactly L
    tree = cKDTree(p, boxsize=(lx, ly))
    pairs = tree.query_pairs(2.5, output_type="ndarray")
    if len(pairs) == 0:
        return math.inf
    d = p[pairs[:, 0]] - p[pairs[:, 1]]
    d -= np.round(d / (lx, ly)) * (lx, ly)
    return float(np.sqrt((d * d).sum(axis=1)).min() - 2.0)


def spin_free_copy(sim, material):
    """The same start as ``sim`` with all spins zero (translation only)."""
    p = sim.positions()
    lx, ly = box_size(sim)
    return Simulation(p[:, 0], p[:, 1], sim.u, sim.v, np.zeros(sim.n), lx=lx,
                      ly=ly, periodic_y=True, material=material,
                      bulk=(-math.inf, math.inf))  # fmt: skip


def snapshot(sim):
    """Everything a run determines, for bit-for-bit comparisons."""
    return {
        "positions": sim.positions(),
        "velocities": sim.velocities(),
        "spins": sim.spins(),
        "ncol": sim.ncol.copy(),
        "now": np.array(sim.now),
        "counts": sim.counts.copy(),
        "acc": sim.acc.copy(),
    }


def assert_identical(a, b):
    for key in a:
        assert np.array_equal(a[key], b[key]), f"{key} differs"


def spin_balance(sim):
    """``sum_i I w_i + (V_xy - V_yx)``, with V the accumulated virial ``sum (r_i - r_j) J_i``.

    In a collision each disk's spin changes by ``R P_t / I``, so the spins gain ``2 R P_t`` of
    angular momentum; the impulse's orbital moment ``(r_i - r_j) x J_i = -2 R P_t`` is what the
    orbital part loses. Angular momentum about the contact point is conserved exactly when this
    sum never changes (a clean global form of it in a periodic box, where the orbital angular
    momentum itself is not defined)."""
    vir = sim.virial_sum()
    return sim.material.inertia * float(sim.spins().sum()) + (vir[0, 1] - vir[1, 0])


# ---------------------------------------------------------------------------------------------
# Conservation laws


def test_elastic_smooth_disks_conserve_energy_and_momentum():
    sim = Simulation.box(400, 0.4, material=SMOOTH, seed=3)
    e0 = total_energy(sim)
    w0 = sim.spins()
    gaps = []
    sim.run(collisions=500, chunk=10, callback=lambda s: gaps.append(s.min_gap()[0]))
    k = int(sim.counts[eg.C_PAIR])
    assert k >= 100_000
    # round-to-nearest errors are unbiased, so K = 1e5 collisions add up like a random walk,
    # sqrt(K) eps = 7e-14 relative (measured 5e-14); 1e-12 is 15 times that, and a bias of
    # 1e-17 of the energy per collision would already exceed it
    assert abs(total_energy(sim) / e0 - 1.0) < 1e-12
    # each collision adds a few ulp of |v| <~ 5 to the momentum sum: worst case 1e5 * 5 * 2
    # ulp = 2e-10 (measured 1e-14)
    assert np.all(np.abs(sim.velocities().sum(axis=0)) < 2e-10)
    # smooth disks exchange no tangential impulse: the spins are untouched, bit for bit
    assert np.array_equal(sim.spins(), w0)
    assert min(gaps) > -OVERLAP_TOL
    assert brute_min_gap(sim) > -OVERLAP_TOL
    # every collision was found within round-off of contact (|r_ij| ~ 2, positions ~ 30)
    assert sim.acc[eg.A_CONTACT_ERR] < 1e-9
    assert sim.acc[eg.A_DISS] == pytest.approx(0.0, abs=1e-10)


def test_elastic_perfectly_rough_disks_exchange_energy_between_translation_and_rotation():
    sim = spin_free_copy(Simulation.box(400, 0.4, seed=5), PERFECTLY_ROUGH)
    e_trans0, e_rot0 = sim.kinetic_energy()
    assert e_rot0 == 0.0
    e0 = total_energy(sim)
    sim.run(collisions=100, chunk=10)
    assert sim.counts[eg.C_PAIR] >= 20_000
    e_trans, e_rot = sim.kinetic_energy()
    # the sum is conserved to round-off (K = 2e4 collisions: K eps = 4.4e-12)
    assert abs(total_energy(sim) / e0 - 1.0) < 1e-11
    # ... but translation alone is not: with b = +1 the tangential relative velocity reverses,
    # feeding the spins; equipartition over 3 degrees of freedom leaves 2/3 of the energy in
    # translation, so the exchange is O(1), not round-off
    assert e_rot > 0.2 * e_trans0
    assert e_trans < 0.9 * e_trans0
    assert np.all(np.abs(sim.velocities().sum(axis=0)) < 1e-10)
    assert brute_min_gap(sim) > -OVERLAP_TOL


def test_inelastic_fully_rough_disks_lose_energy_every_chunk():
    sim = Simulation.box(400, 0.3, material=FULLY_ROUGH, seed=7)
    e0 = total_energy(sim)
    energies = [e0]
    momenta = []

    def watch(s):
        energies.append(total_energy(s))
        momenta.append(np.abs(s.velocities().sum(axis=0)).max())

    sim.run(collisions=30, chunk=1, callback=watch)
    assert len(energies) == 31
    # every collision with e < 1 dissipates (1 - e^2) g_n^2 / 4 > 0: strictly monotone
    assert np.all(np.diff(energies) < 0.0)
    assert energies[-1] < 0.8 * e0
    # K = 6e3 collisions, worst case a few ulp each: 1e-11
    assert max(momenta) < 1e-11
    # the dissipation the loop accumulates is exactly the energy lost (relative round-off)
    assert sim.acc[eg.A_DISS] == pytest.approx(e0 - energies[-1], rel=1e-10)


@pytest.mark.parametrize("material", [SMOOTH, PERFECTLY_ROUGH, FULLY_ROUGH, GENERIC],
                         ids=["smooth", "perfectly_rough", "fully_rough", "generic"])  # fmt: skip
def test_angular_momentum_about_contact_points(material):
    sim = Simulation.box(300, 0.4, material=material, seed=2)
    before = spin_balance(sim)
    spin0 = material.inertia * float(sim.spins().sum())
    sim.run(collisions=50, chunk=10)
    k = int(sim.counts[eg.C_PAIR])
    # each collision moves O(1) of angular momentum (2 R P_t with g_t ~ 1) between the two
    # terms, with an error of a few ulp: 10 K eps bounds the accumulated round-off
    assert spin_balance(sim) == pytest.approx(before, abs=10 * k * EPS)
    if material.tangential_restitution > -1.0:
        # not a trivial 0 = 0: the spins did take up angular momentum
        assert abs(material.inertia * float(sim.spins().sum()) - spin0) > 1.0


# ---------------------------------------------------------------------------------------------
# Reproducibility, chunking, restart


def test_same_seed_same_trajectory_bit_for_bit():
    runs = []
    for seed in (11, 11, 12):
        sim = Simulation.box(200, 0.5, material=GENERIC, seed=seed)
        sim.run(collisions=20)
        runs.append(snapshot(sim))
    assert_identical(runs[0], runs[1])
    for key in ("positions", "velocities", "spins"):
        assert not np.array_equal(runs[0][key], runs[2][key])


@pytest.mark.parametrize(
    "n",
    [
        100,
        # odd N: (20 - 2470/129) * 129 = 110.0000000000002 once rounded up to 111
        129,
    ],
)  # fmt: skip
def test_chunking_does_not_change_the_run(n):
    a = Simulation.box(n, 0.4, material=GENERIC, seed=4)
    a.run(collisions=20, chunk=1)
    b = Simulation.box(n, 0.4, material=GENERIC, seed=4)
    b.run(collisions=20, chunk=20)
    # 20 collisions per disk, 2 disks per collision
    assert a.counts[eg.C_PAIR] == b.counts[eg.C_PAIR] == 10 * n
    assert_identical(snapshot(a), snapshot(b))


def test_split_run_equals_one_run():
    # With N even every stop is exact (a pair collision adds 2 to an even budget), so two
    # run(10) calls stop where one run(20) passes through. With N odd the first call ends one
    # disk-collision past 10 N, and the second call's budget counts from there: the trajectory
    # is the same, the end point one collision later.
    a = Simulation.box(150, 0.4, material=GENERIC, seed=8)
    a.run(collisions=10)
    assert a.collisions_per_particle == 10.0
    a.run(collisions=10)
    b = Simulation.box(150, 0.4, material=GENERIC, seed=8)
    b.run(collisions=20)
    assert_identical(snapshot(a), snapshot(b))


def test_save_load_continues_bit_for_bit(tmp_path):
    path = tmp_path / "state.npz"
    a = Simulation.box(200, 0.45, material=GENERIC, seed=9, tc=1e-4)
    a.run(collisions=10)
    a.save(path)
    b = Simulation.load(path)
    assert b.material == GENERIC
    assert_identical(snapshot(a), snapshot(b))
    a.run(collisions=10)
    b.run(collisions=10)
    c = Simulation.box(200, 0.45, material=GENERIC, seed=9, tc=1e-4)
    c.run(collisions=20)
    assert_identical(snapshot(a), snapshot(b))
    assert_identical(snapshot(b), snapshot(c))
    sa, sb = a.stats(), b.stats()
    for key in sa:
        if key != "engine_seconds":
            assert sa[key] == sb[key], key


def test_a_version_1_state_file_is_read_and_continues_alike(tmp_path):
    # version 1 kept one array a field; load converts it into the disk records
    a = Simulation.box(200, 0.45, material=GENERIC, seed=9)
    a.run(collisions=10)
    a.save(tmp_path / "v2.npz")
    d = load_npz(tmp_path / "v2.npz")
    kin, link = d.pop("kin"), d.pop("link")
    for name, (record, col) in COLUMNS.items():
        if name != "ncol32":
            d[name] = {eg.S_KIN: kin, eg.S_LINK: link}[record][:, col].copy()
    d["p_ncol"] = d["p_ncol"].astype(np.int64)  # version 1 kept 64-bit counts
    d["cross_dir"] = d["cross_dir"].astype(np.int8)
    d["format_version"] = np.array(1)
    save_npz(tmp_path / "v1.npz", **d)
    b = Simulation.load(tmp_path / "v1.npz")
    assert_identical(snapshot(a), snapshot(b))
    a.run(collisions=10)
    b.run(collisions=10)
    assert_identical(snapshot(a), snapshot(b))


def test_counter_arrays_of_another_length_in_a_state_file(tmp_path):
    # fewer counters (a file from before a counter was added): the new ones start at zero;
    # more than the engine keeps: refused by name, before the compiled loop could index them
    a = Simulation.box(100, 0.4, material=GENERIC, seed=3)
    a.run(collisions=5)
    a.save(tmp_path / "state.npz")
    d = load_npz(tmp_path / "state.npz")
    short = dict(d, counts=d["counts"][: eg.C_SIZE - 1], acc=d["acc"][: eg.A_SIZE - 2])
    save_npz(tmp_path / "short.npz", **short)
    b = Simulation.load(tmp_path / "short.npz")
    assert b.counts.shape == (eg.C_SIZE,) and b.acc.shape == (eg.A_SIZE,)
    assert np.array_equal(b.counts[:-1], a.counts[:-1]) and b.counts[-1] == 0
    assert np.array_equal(b.acc[:-2], a.acc[:-2]) and np.all(b.acc[-2:] == 0.0)
    b.run(collisions=1)
    save_npz(tmp_path / "long.npz", **dict(d, counts=np.zeros(eg.C_SIZE + 1, dtype=np.int64)))
    with pytest.raises(StateError, match="counts"):
        Simulation.load(tmp_path / "long.npz")


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        # shorter than any version wrote (a file from before gravity is widened with zeros)
        (lambda d: d.update(prm=d["prm"][: eg.P_SIZE_V2 - 1]), "prm"),
        (lambda d: d.update(prm=np.zeros(eg.P_SIZE + 1)), "prm"),
        (lambda d: d.update(head=d["head"][:-1]), "head"),
        (lambda d: d.update(kin=d["kin"][:, :-1]), "kin"),
        (lambda d: d["link"].__setitem__((5, eg.L_PARTNER), 10**6), "partner"),
        (lambda d: d["link"].__setitem__((7, eg.L_NXT), -2), "nxt"),
        (lambda d: d["link"].__setitem__((3, eg.L_CX), -1), "cellx"),
        (lambda d: d.update(strip_vir=np.zeros((1, 3))), "strip_vir"),
    ],
)
def test_a_state_file_the_loop_would_index_out_of_bounds_is_refused(tmp_path, edit, named):
    a = Simulation.box(100, 0.4, material=GENERIC, seed=3)
    a.run(collisions=2)
    a.save(tmp_path / "state.npz")
    d = load_npz(tmp_path / "state.npz")
    edit(d)
    save_npz(tmp_path / "bad.npz", **d)
    with pytest.raises(StateError, match=named):
        Simulation.load(tmp_path / "bad.npz")


def test_collision_counts_are_widened_past_the_engines_32_bits():
    # the records count modulo 2^32; start every disk just below a wrap and run through it
    sim = Simulation.box(60, 0.4, material=GENERIC, seed=4)
    start = 2**32 - 3 + np.arange(60) % 5
    sim._ncol[:] = start
    sim.state[eg.S_LINK][:, eg.L_NCOL] = (start % 2**32).astype(np.uint32).view(np.int32)
    sim.run(collisions=20)
    ncol = sim.ncol
    assert ncol.sum() - start.sum() == sim.increments  # every collision counted once
    assert (ncol >= 2**32).sum() > 50  # through the wrap, not back to small numbers
    assert ncol.min() >= start.min()


def test_collision_counts_add_up_to_the_collisions():
    sim = Simulation.box(120, 0.5, material=GENERIC, seed=6)
    sim.run(collisions=7)
    assert sim.ncol.sum() == 2 * sim.counts[eg.C_PAIR] == sim.increments


def test_restore_runs_again_from_the_snapshot():
    sim = Simulation.box(150, 0.45, material=GENERIC, seed=2)
    sim.run(collisions=3)
    snap = sim.snapshot()
    sim.run(collisions=5)
    first, first_ncol = snapshot(sim), sim.ncol
    sim.restore(snap)
    sim.run(collisions=5)
    again = snapshot(sim)
    for key in ("positions", "velocities", "spins", "now", "ncol"):  # counters keep running
        assert np.array_equal(again[key], first[key]), key
    assert np.array_equal(sim.ncol, first_ncol)


def test_load_refuses_counts_that_disagree_with_the_records(tmp_path):
    sim = Simulation.box(100, 0.4, seed=3)
    sim.run(collisions=2)
    sim.save(tmp_path / "good.npz")
    d = load_npz(tmp_path / "good.npz")
    d["ncol"][7] += 1
    save_npz(tmp_path / "bad.npz", **d)
    with pytest.raises(StateError, match="collision counts disagree"):
        Simulation.load(tmp_path / "bad.npz")


def test_from_config_builds_the_same_box():
    config = load_config({
        "cell": {"kind": "box", "particles": 150, "solid_fraction": 0.35, "temperature": 2.0},
        "material": {"restitution": 0.9, "tangential_restitution": 0.3, "friction": 0.2,
                     "inertia": 0.4},
        "run": {"seed": 21},
    })  # fmt: skip
    a = Simulation.from_config(config)
    bins = config.measure.angle_bins
    b = Simulation.box(150, 0.35, temperature=2.0, material=GENERIC, seed=21, angle_bins=bins)
    a.run(collisions=5)
    b.run(collisions=5)
    assert_identical(snapshot(a), snapshot(b))
    assert np.array_equal(a.angle_hist, b.angle_hist)
    assert a.angle_hist.sum() == a.counts[eg.C_PAIR]  # the whole box is bulk


# ---------------------------------------------------------------------------------------------
# Invalid input


def _corrupt(tmp_path, k):
    """A saved state with disk ``k`` moved onto disk 0 (position, velocity, time), the rest
    untouched."""
    sim = Simulation.box(300, 0.4, seed=3)
    sim.run(collisions=5)
    sim.save(tmp_path / "good.npz")
    d = load_npz(tmp_path / "good.npz")
    for field in ("x", "y", "u", "v", "t"):
        _, col = COLUMNS[field]
        d["kin"][k, col] = d["kin"][0, col]
    bad = tmp_path / "bad.npz"
    save_npz(bad, **d)
    return bad


def test_load_refuses_overlapping_disks(tmp_path):
    bad = _corrupt(tmp_path, 1)
    with pytest.raises(StateError, match=r"bad\.npz: disks overlap \(smallest gap -2 R\)"):
        Simulation.load(bad)


def test_load_refuses_overlapping_disks_from_distant_cells(tmp_path):
    bad = _corrupt(tmp_path, 299)
    with pytest.raises(StateError, match="overlap"):
        Simulation.load(bad)


def test_box_denser_than_the_start_can_reach_is_refused():
    with pytest.raises(ValueError, match=r"cell\.solid_fraction = 0\.88 is out of range"):
        Simulation.box(400, 0.88)
    with pytest.raises(ValueError, match=r"cell\.solid_fraction = 0\.85 cannot be reached"):
        Simulation.box(100, 0.85)


def test_box_denser_than_the_start_can_reach_raises_a_granflow_error():
    with pytest.raises(GranflowError):
        Simulation.box(400, 0.88)


@pytest.mark.parametrize("n", [20, 100, 129, 400])
@pytest.mark.parametrize("aspect", [0.5, 1.0, 2.0])
def test_every_valid_box_config_can_be_built(n, aspect):
    # the config admits exactly what the start can build: max_start_fraction builds without
    # overlap, and just above it the config refuses with the setting named
    from granflow.initial import max_start_fraction

    top = max_start_fraction(n, aspect)
    sim = Simulation.box(n, top * (1.0 - 1e-6), aspect=aspect, seed=2)
    assert sim.n == n and sim.min_gap()[0] > -1e-12
    if top < 0.85:
        with pytest.raises(ConfigError) as err:
            load_config({"cell": {"kind": "box", "particles": n, "solid_fraction": top * 1.001,
                                  "aspect": aspect}})  # fmt: skip
        assert err.value.key == "cell.solid_fraction"


def test_bad_material_names_the_setting():
    with pytest.raises(ConfigError, match=r"material\.restitution = 1\.5 is out of range") as err:
        Material(restitution=1.5)
    assert err.value.key == "material.restitution"
    with pytest.raises(ConfigError) as err:
        load_config({"cell": {"kind": "box", "particles": 100, "solid_fraction": 0.88}})
    assert err.value.key == "cell.solid_fraction"


# ---------------------------------------------------------------------------------------------
# The random start


@pytest.mark.parametrize(("n", "nu"), [(400, 0.3), (400, 0.6), (1000, 0.85)])
def test_random_start(n, nu):
    temperature = 2.5
    material = Material(inertia=0.4)
    sim = Simulation.box(n, nu, aspect=1.3, temperature=temperature, material=material, seed=6)
    lx, ly = box_size(sim)
    assert ly / lx == pytest.approx(1.3, rel=1e-14)
    assert n * math.pi / sim.area() == pytest.approx(nu, rel=1e-14)
    p = sim.positions()
    assert np.all((p >= 0.0) & (p <= (lx, ly)))
    # the start generators leave a margin of 1e-9 (relative) between disks
    assert brute_min_gap(sim) > 0.0
    assert sim.min_gap()[0] > 0.0
    u, v, w = sim.u, sim.v, sim.w
    # zero momentum: the means were subtracted, leaving round-off of the sum of N terms ~ 1
    assert abs(u.sum()) < 1e3 * EPS and abs(v.sum()) < 1e3 * EPS
    # the temperatures are set exactly by rescaling (relative round-off of a mean of N terms)
    assert np.mean(u * u) == pytest.approx(temperature, rel=1e-13)
    assert np.mean(v * v) == pytest.approx(temperature, rel=1e-13)
    assert material.inertia * np.mean(w * w) == pytest.approx(temperature, rel=1e-13)
    t_u, t_v, _ = sim.temperatures()
    assert (t_u, t_v) == pytest.approx((temperature, temperature), rel=1e-13)
    # spins are random, not a copy of the velocities
    assert abs(np.corrcoef(u, w)[0, 1]) < 5.0 / math.sqrt(n)


# ---------------------------------------------------------------------------------------------
# Inelastic collapse guard


def test_tc_model_prevents_collapse_of_a_dense_dissipative_gas():
    material = Material(restitution=0.1)
    sim = Simulation.box(400, 0.7, material=material, seed=2, tc=1e-3)
    e0 = total_energy(sim)
    sim.run(collisions=50, chunk=5)
    ncol = sim.ncol
    assert sim.counts[eg.C_TC] > 0
    assert 0 < sim.stats()["tc_elastic_collisions"] < sim.counts[eg.C_PAIR]
    # collisions stay spread over the disks (here the busiest had 1.25 % of them) ...
    assert ncol.min() > 0
    assert ncol.max() < 0.05 * ncol.sum()
    # ... while without the guard the same start collapses: collisions pile up on a few disks
    # (the busiest takes about half of them) and time nearly stops
    collapsed = Simulation.box(400, 0.7, material=material, seed=2, tc=0.0)
    collapsed.run(collisions=50, chunk=5)
    assert collapsed.counts[eg.C_TC] == 0
    assert collapsed.ncol.max() > 0.2 * collapsed.ncol.sum()
    assert collapsed.now < 0.1 * sim.now
    # TC collisions are elastic and the dissipation accumulator knows it
    assert sim.acc[eg.A_DISS] == pytest.approx(e0 - total_energy(sim), rel=1e-10)
    assert brute_min_gap(sim) > -OVERLAP_TOL


def test_tc_model_is_off_by_default():
    sim = Simulation.box(400, 0.7, material=SMOOTH, seed=2)
    sim.run(collisions=20)
    assert sim.counts[eg.C_TC] == 0
    assert sim.stats()["tc_elastic_collisions"] == 0
