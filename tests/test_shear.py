"""Uniform simple shear: the engine's Lees-Edwards images and sliding cell rows, and the shear
cell's measurements.

The engine is checked against an independent reference (every pair and every image, all disks
at one time), against its conservation laws (momentum and energy, exact but for what the
shearing boundary gives), against the exact Bagnold scaling of hard disks (a run at 2 gamma from
the same start scaled is the same run in half the time, bit for bit) and the invariants (cell
lists, no overlaps) after long dense runs; the flow's measurements on a near-equilibrium case with
a known answer (the hard-disk equation of state) and on steady shear (uniform profiles, the
energy balance, Bagnold scaling within the errors).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from granflow import engine as eg
from granflow import invariants
from granflow.collisions import collide_pair
from granflow.config import Material, load_config
from granflow.errors import ConfigError
from granflow.flows.shear import ShearRun, shear_simulation
from granflow.initial import maxwellian_velocities, random_box_positions
from granflow.runner import run_config
from granflow.simulation import Simulation
from granflow.theory import hard_disk_compressibility

EPS = np.finfo(float).eps
GENERIC = Material(restitution=0.9, tangential_restitution=0.3, friction=0.2, inertia=0.4)
ROUGH = Material(restitution=0.8, tangential_restitution=0.0)
SMOOTH = Material(restitution=1.0, tangential_restitution=-1.0)
OVERLAP_TOL = 1e-9 * 2.0


def sheared(n, nu, gamma, material, seed, temperature=1.0, aspect=1.0, tc=0.0):
    """A random start at solid fraction nu with u = gamma (y - Ly/2) + Maxwellian noise."""
    rng = np.random.default_rng(seed)
    lx = math.sqrt(n * math.pi / (nu * aspect))
    ly = aspect * lx
    x, y = random_box_positions(n, lx, ly, 1.0, rng)
    u, v, w = maxwellian_velocities(n, temperature, material.inertia, 1.0, rng)
    u = u + gamma * (y - 0.5 * ly)
    sim = Simulation(x, y, u, v, w, lx=lx, ly=ly, periodic_y=True, material=material,
                     shear_rate=gamma, tc=tc, bulk=(-math.inf, math.inf))  # fmt: skip
    return sim, (x, y, u, v, w, lx, ly)


def total_energy(sim):
    return sim.n * sum(sim.kinetic_energy())


# ---------------------------------------------------------------------------------------------
# The reference: every pair, every image


def _contact_times(rx, ry, vx, vy, sigma2):
    b = rx * vx + ry * vy
    gap = rx * rx + ry * ry - sigma2
    disc = b * b - (vx * vx + vy * vy) * gap
    with np.errstate(invalid="ignore", divide="ignore"):
        root = gap / (np.sqrt(np.maximum(disc, 0.0)) - b)
    t = np.where(gap > 0.0, root, 0.0)
    return np.where((b >= 0.0) | ((gap > 0.0) & (disc <= 0.0)), np.inf, t)


def brute_lees_edwards(x, y, u, v, w, lx, ly, gamma, material, collisions):
    """``collisions`` pair collisions of disks in a Lees-Edwards box, all disks moved to each
    collision and every pair tried against its 9 nearest images (3 in y, each shifted by the
    offset gamma Ly t and moving gamma Ly faster, and 3 in x around the nearest): no cells,
    no calendar, no lazy positions."""
    x, y, u, v, w = (np.array(a, dtype=float) for a in (x, y, u, v, w))
    gl = gamma * ly
    ii, jj = np.triu_indices(len(x), 1)
    t = 0.0
    for _ in range(collisions):
        off = (gl * t) % lx
        best = np.full(ii.shape, np.inf)
        for b in (-1.0, 0.0, 1.0):
            dx0 = x[jj] + b * off - x[ii]
            base = np.round(dx0 / lx)
            for a in (-1.0, 0.0, 1.0):
                tk = _contact_times(dx0 - (base + a) * lx, y[jj] + b * ly - y[ii],
                                    u[jj] + b * gl - u[ii], v[jj] - v[ii], 4.0)  # fmt: skip
                best = np.minimum(best, tk)
        k = int(np.argmin(best))
        x += u * best[k]
        y += v * best[k]
        t += best[k]
        off = (gl * t) % lx
        ky = np.floor(y / ly)  # through a y edge: the image takes over
        y -= ky * ly
        x -= ky * off
        u -= ky * gl
        x -= lx * np.floor(x / lx)
        i, j = ii[k], jj[k]
        cands = []
        for b in (-1.0, 0.0, 1.0):
            rx = x[j] + b * off - x[i]
            rx -= lx * np.round(rx / lx)
            ry = y[j] + b * ly - y[i]
            cands.append((abs(math.hypot(rx, ry) - 2.0), b, rx, ry))
        _, b, rx, ry = min(cands)
        dist = math.hypot(rx, ry)
        out = collide_pair(u[i], v[i], w[i], u[j] + b * gl, v[j], w[j], rx / dist, ry / dist,
                           1.0, material.restitution, material.tangential_restitution,
                           material.friction, material.inertia)  # fmt: skip
        u[i], v[i], w[i] = out[0], out[1], out[2]
        u[j], v[j], w[j] = out[3] - b * gl, out[4], out[5]
    return x, y, u, v, w, t


@pytest.mark.parametrize(
    ("gamma", "collisions", "nu", "n", "seed", "shifts"),
    [
        (0.5, 150, 0.35, 30, 3, 2),  # offsets slower than the disks
        (3.0, 120, 0.2, 30, 6, 6),  # the offset wraps several times: many image shifts
        (8.0, 150, 0.45, 36, 11, 2),  # shear far above the thermal speed
        (1.0, 200, 0.6, 40, 5, 0),  # dense: several disks a cell
    ],
)
def test_collisions_are_those_of_the_reference(gamma, collisions, nu, n, seed, shifts):
    sim, (x, y, u, v, w, lx, ly) = sheared(n, nu, gamma, GENERIC, seed)
    sim.run(collisions=2.0 * collisions / n)
    assert sim.counts[eg.C_PAIR] == collisions
    bx, by, bu, bv, bw, bt = brute_lees_edwards(x, y, u, v, w, lx, ly, gamma, GENERIC,
                                                collisions)  # fmt: skip
    # the same collisions: the same times, positions and velocities but for round-off,
    # which chaos amplifies (by about 10^4 over these runs); a missed or wrong collision is O(1)
    assert sim.now == pytest.approx(bt, rel=1e-9)
    p = sim.positions()
    dy = p[:, 1] - by
    k = np.round(dy / ly)  # a disk at an edge may be in either image
    dx = p[:, 0] - bx - k * sim.image_offset
    dx -= lx * np.round(dx / lx)
    assert np.abs(dx).max() < 1e-6 and np.abs(dy - k * ly).max() < 1e-6
    pec = sim.peculiar_velocities()
    assert np.abs(pec[:, 0] - (bu - gamma * (by - 0.5 * ly))).max() < 1e-5
    assert np.abs(pec[:, 1] - bv).max() < 1e-5
    assert np.abs(sim.spins() - bw).max() < 1e-5
    assert sim.counts[eg.C_SHIFT] >= shifts
    assert sim.acc[eg.A_LE_WORK] != 0.0  # disks crossed the sliding edge and collided across


# ---------------------------------------------------------------------------------------------
# Conservation laws


@pytest.mark.parametrize("material", [SMOOTH, ROUGH, GENERIC], ids=["smooth", "rough", "generic"])
def test_momentum_and_energy_change_only_by_the_boundary(material):
    sim, _ = sheared(300, 0.4, 1.0, material, seed=2, temperature=1.0, tc=1e-6)
    p0 = sim.u.sum()
    e0 = total_energy(sim)
    c0 = sim.peculiar_velocities()[:, 0].sum()
    sim.run(collisions=100, chunk=10)
    k = int(sim.counts[eg.C_PAIR])
    assert k >= 15_000
    # x momentum: the lab frame's total moves only by what edge crossings gave (+-gamma Ly a
    # crossing, O(10) a crossing here): K collisions of O(few) ulp each
    assert abs(sim.acc[eg.A_LE_MOM]) > 1.0  # not a trivial 0 = 0: net crossings happened
    assert sim.u.sum() - sim.acc[eg.A_LE_MOM] == pytest.approx(p0, abs=1e-9 * k)
    assert abs(sim.v.sum()) < 1e-10 * k
    # the peculiar momentum sum (u - gamma (y - Ly/2)) is conserved exactly: collisions keep
    # sum u and the positions, free flight changes sum u and sum y not at all (sum v = 0), a
    # crossing changes u by -gamma Ly and y by -Ly together
    assert sim.peculiar_velocities()[:, 0].sum() == pytest.approx(c0, abs=1e-9 * k)
    # energy: gained from the boundary (at crossings and in collisions across the edge), lost in
    # collisions; relative round-off ~ K eps
    e1 = total_energy(sim)
    balance = e0 + sim.acc[eg.A_LE_WORK] - sim.acc[eg.A_DISS] - e1
    assert abs(balance) < 1e-10 * max(e0, e1)
    if material is SMOOTH:
        assert sim.acc[eg.A_DISS] == pytest.approx(0.0, abs=1e-10)
        assert e1 > 1.5 * e0  # the elastic gas heats up


def test_an_elastic_gas_heats_up_at_the_shear_work_rate():
    """d/dt sum m |C|^2 / 2 = -P_xy gamma A for an elastic gas (C the peculiar velocity; exact
    for hard disks), with P_xy = P^k_xy + P^c_yx: the heating over a window, against the time
    integral of the sampled kinetic stress plus the collisional virial the loop accumulated."""
    gamma = 1.0
    sim, _ = sheared(400, 0.35, gamma, SMOOTH, seed=4, temperature=2.0)

    def peculiar_energy():
        c = sim.peculiar_velocities()
        return 0.5 * float((c * c).sum())

    sim.run(collisions=10)
    e0 = peculiar_energy()
    vir0 = sim.virial_sum()[1, 0]
    t0 = sim.now
    times, kinetic = [sim.now], []
    c = sim.peculiar_velocities()
    kinetic.append(float(c[:, 0] @ c[:, 1]))
    for _ in range(2000):
        sim.run(collisions=0.02)
        c = sim.peculiar_velocities()
        times.append(sim.now)
        kinetic.append(float(c[:, 0] @ c[:, 1]))
    heating = peculiar_energy() - e0
    kinetic_integral = float(np.trapezoid(kinetic, times))
    work = -gamma * (kinetic_integral + sim.virial_sum()[1, 0] - vir0)
    assert heating > 0.3 * e0
    # the kinetic integral from samples 0.02 collisions a disk apart (the sum of C_x C_y is
    # piecewise linear between collisions): measured agreement 0.3 %
    assert heating == pytest.approx(work, rel=0.02)
    assert sim.now > t0 + 1.0  # about 40 collisions a disk


# ---------------------------------------------------------------------------------------------
# Exact Bagnold scaling, restarts, chunking


def test_twice_the_shear_rate_is_the_same_run_in_half_the_time():
    """Hard disks have no time scale: from the same positions with every velocity, spin and the
    shear rate doubled, the run is the same in half the time. Doubling is exact in binary
    floating point, so bit for bit: every event at half the time, velocities twice."""
    a, (x, y, u, v, w, lx, ly) = sheared(200, 0.5, 1.0, GENERIC, seed=8)
    b = Simulation(x, y, 2.0 * u, 2.0 * v, 2.0 * w, lx=lx, ly=ly, periodic_y=True,
                   material=GENERIC, shear_rate=2.0, bulk=(-math.inf, math.inf))  # fmt: skip
    for s in (a, b):
        s.run(collisions=60, chunk=7)
    assert a.counts[eg.C_SHIFT] > 3
    assert b.now == 0.5 * a.now
    assert np.array_equal(b.positions(), a.positions())
    assert np.array_equal(b.velocities(), 2.0 * a.velocities())
    assert np.array_equal(b.spins(), 2.0 * a.spins())
    assert np.array_equal(b.counts, a.counts)
    assert b.acc[eg.A_DISS] == 4.0 * a.acc[eg.A_DISS]
    assert b.image_offset == a.image_offset


def test_a_saved_state_restarts_exactly_with_its_offset(tmp_path):
    a, _ = sheared(200, 0.45, 1.5, GENERIC, seed=9, tc=1e-4)
    a.run(collisions=25)
    assert a.counts[eg.C_SHIFT] > 0 and a.prm[eg.P_LE_CELL] != 0.0
    a.save(tmp_path / "state.npz")
    b = Simulation.load(tmp_path / "state.npz")
    assert b.shear_rate == 1.5 and b.image_offset == a.image_offset
    snap = a.snapshot()
    a.run(collisions=25)
    b.run(collisions=25)
    c, _ = sheared(200, 0.45, 1.5, GENERIC, seed=9, tc=1e-4)
    c.run(collisions=50, chunk=3)  # one run, in other chunks
    for other in (b, c):
        assert other.now == a.now
        assert np.array_equal(other.state[eg.S_KIN], a.state[eg.S_KIN])
        assert np.array_equal(other.prm, a.prm)
        assert np.array_equal(other.acc, a.acc)
    # a snapshot takes the sliding rows' references with it
    a.restore(snap)
    a.run(collisions=25)
    assert np.array_equal(a.state[eg.S_KIN], b.state[eg.S_KIN])


def _dense_run(collisions, every):
    sim = shear_simulation(400, 0.72, 1.0, material=ROUGH, seed=3, tc=1e-6)
    worst = math.inf
    consistent = True

    def check(s):
        nonlocal worst, consistent
        worst = min(worst, s.min_gap()[0])
        consistent = consistent and invariants.cells_consistent(s)

    sim.run(collisions=collisions, chunk=every, callback=check)
    return sim, worst, consistent


def test_cell_lists_stay_exact_and_disks_apart_in_a_dense_sheared_run():
    sim, worst, consistent = _dense_run(300, 10)
    assert sim.counts[eg.C_SHIFT] >= 4
    assert consistent
    assert worst > -OVERLAP_TOL
    assert sim.acc[eg.A_CONTACT_ERR] < 1e-9


@pytest.mark.slow
def test_cell_lists_stay_exact_over_a_long_dense_sheared_run():
    sim, worst, consistent = _dense_run(5000, 50)
    assert sim.counts[eg.C_SHIFT] > 60
    assert consistent and worst > -OVERLAP_TOL
    assert sim.acc[eg.A_CONTACT_ERR] < 1e-9


# ---------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize(
    ("cell", "match"),
    [
        ({"particles": 4, "solid_fraction": 0.5}, r"cell\.aspect = 1\.0 .* Ly must be at least 6"),
        ({"particles": 200, "solid_fraction": 0.5, "aspect": 0.02}, r"Ly must be at least 6 R"),
        ({"particles": 200, "solid_fraction": 0.5, "aspect": 40.0}, r"Lx must be at least 6 R"),
        ({"particles": 100, "solid_fraction": 0.5, "shear_rate": math.inf},
         r"cell\.shear_rate = inf is out of range: must be finite"),
        ({"particles": 100, "solid_fraction": 0.5, "shear_rate": math.nan},
         r"cell\.shear_rate = nan"),
        ({"particles": 100, "solid_fraction": 0.5, "shear_rate": 0.0},
         r"cell\.shear_rate = 0\.0 is out of range: must be > 0"),
        ({"particles": 100, "solid_fraction": 0.5, "shear_rate": -1.0},
         r"cell\.shear_rate = -1\.0 is out of range"),
        ({"particles": 100, "solid_fraction": 0.9}, r"cell\.solid_fraction = 0\.9"),
    ],
)  # fmt: skip
def test_bad_shear_settings_give_one_line_errors(cell, match):
    with pytest.raises(ConfigError, match=match) as err:
        load_config({"cell": {"kind": "shear", **cell}})
    assert "\n" not in str(err.value)


def test_lees_edwards_needs_a_periodic_box_of_three_cells():
    x = np.array([3.0, 9.0])
    y = np.array([2.0, 2.0])
    zero = np.zeros(2)
    common = {"material": ROUGH, "shear_rate": 1.0}
    with pytest.raises(ConfigError, match="periodic in y"):
        Simulation(x, y, zero, zero, zero, lx=20.0, ly=20.0, periodic_y=False, **common)
    with pytest.raises(ConfigError, match=r"3 cells .* in y: Ly = 5"):
        Simulation(x, y, zero, zero, zero, lx=20.0, ly=5.0, periodic_y=True, **common)
    with pytest.raises(ConfigError, match="shear_rate = inf"):
        Simulation(x, y, zero, zero, zero, lx=20.0, ly=20.0, periodic_y=True, material=ROUGH,
                   shear_rate=math.inf)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The shear cell's measurements


def shear_config(**cell):
    return load_config({
        "cell": {"kind": "shear", "particles": 300, "solid_fraction": 0.5, "shear_rate": 1.0,
                 **cell},
        "material": {"restitution": 0.8},
        "run": {"settle": 100, "average": 600, "strips": 6, "seed": 2, "progress": False},
    })  # fmt: skip


@pytest.fixture(scope="module")
def steady():
    run = ShearRun(shear_config())
    run.run()
    return run.results()


# 100 disks: the settling judge (a straight-line fit over the last 20 collisions a disk) takes
# the temperature's correlated noise for a drift now and then; 100 collisions a disk are
# strains of 16, long past the start
@pytest.mark.filterwarnings("ignore::granflow.flows.couette.ConvergenceWarning")
def test_profiles_are_uniform_within_their_errors():
    """Linear u (the measured mean velocity relative to gamma (y - Ly/2) vanishes), flat nu and
    T, strip by strip. A single run's profile carries slow hydrodynamic modes (long-wave
    fluctuations of u, nu and T of random phase that live for hundreds of collisions a disk,
    measured: their amplitude falls off only as the square root of the averaging time, and the
    blocking errors flag themselves unreliable), so the errors here are those of the mean over
    independent runs: what a systematic defect at the sliding edge would show against."""
    runs = []
    for seed in range(100, 108):
        cfg = load_config(shear_config(particles=100), [f"run.seed={seed}", "run.average=400",
                                                         "run.strips=5"])  # fmt: skip
        runs.append(ShearRun(cfg).run().results())
    k = len(runs)
    for name, flat in (("u_peculiar", 0.0), ("nu", None), ("T", None)):
        vals = np.array([ds[name].values for ds in runs])
        mean, err = vals.mean(axis=0), vals.std(axis=0, ddof=1) / math.sqrt(k)
        ref = np.average(mean, weights=err**-2) if flat is None else flat
        chi2 = float(np.sum(((mean - ref) / err) ** 2))
        dof = mean.size - (1 if flat is None else 0)
        # each term is a Student t^2 of 7 degrees of freedom (mean 1.4, a heavy tail)
        assert chi2 < 2.5 * dof + 12.0, (name, chi2)
    slopes = np.array([ds.shear_rate_measured.item() for ds in runs])
    assert abs(slopes.mean() - 1.0) < 3.0 * slopes.std(ddof=1) / math.sqrt(k)
    assert abs(slopes.mean() - 1.0) < 0.01
    for ds in runs:
        # the lab-frame mean velocity is the imposed flow plus the measured mean of C_x
        y = ds["y"].values
        assert np.allclose(ds["u"].values, y - 0.5 * ds.Ly.item() + ds.u_peculiar.values)
        # the profile of nu averages to the box's N pi / A
        assert np.mean(ds["nu"].values) == pytest.approx(ds.nu_bulk.item(), rel=2e-3)


def test_steady_shear_work_balances_the_dissipation(steady):
    ds = steady
    work, diss = ds.shear_work_rate.item(), ds.dissipation_rate.item()
    assert work > 0 and diss > 0
    assert abs(ds.energy_balance.item()) < 3.0 * ds.energy_balance_err.item()
    # the relative error of the balance is small: the test has teeth
    assert ds.energy_balance_err.item() < 0.05 * diss
    # the work counted at the sliding edge itself: the same, within its (larger) error
    assert abs(ds.boundary_work_rate.item() - diss) < 3.0 * ds.boundary_work_rate_err.item()


def test_per_strip_stresses_agree_with_the_bulk(steady):
    ds = steady
    for strip, bulk in (("sxy", "sigma_xy"), ("syy", "sigma_yy")):
        vals, errs = ds[strip].values, ds[strip + "_err"].values
        chi2 = float(np.sum(((vals - ds[bulk].item()) / errs) ** 2))
        assert chi2 < vals.size + 4.0 * math.sqrt(2.0 * vals.size), strip
    assert ds.f_xy.item() == pytest.approx(ds.sigma_xy.item() / ds.shear_rate.item() ** 2)
    assert ds.S.item() == pytest.approx(2.0 / math.sqrt(ds.T_bulk.item()))
    # the temperature partition adds up to T
    parts = ds.uu_scaled.item() + ds.vv_scaled.item() + ds.ww_scaled.item()
    assert parts == pytest.approx(ds.T_bulk.item(), rel=1e-12)
    # P(theta) is a density over (-pi/2, pi/2], with an error per bin
    dtheta = math.pi / ds.sizes["theta"]
    assert float(ds["P"].sum()) * dtheta == pytest.approx(1.0)
    assert np.all(ds["P_err"].values > 0)


def test_results_scale_as_bagnold_says_within_the_errors():
    """At fixed nu and e, T and the stresses scale as gamma^2: runs at gamma = 1 and 2 from
    independent starts give the same T / gamma^2, f_xy, f_yy within their errors."""
    a = ShearRun(shear_config(shear_rate=1.0))
    b = ShearRun(load_config(shear_config(shear_rate=2.0), ["run.seed=7"]))
    res = [r.run().results() for r in (a, b)]
    for name in ("uu_scaled", "vv_scaled", "ww_scaled", "f_xy", "f_yy", "S"):
        (va, ea), (vb, eb) = ((r[name].item(), r[name + "_err"].item()) for r in res)
        assert abs(va - vb) < 3.0 * math.hypot(ea, eb), name
    assert res[1].T_bulk.item() > 3.0 * res[0].T_bulk.item()


def test_near_equilibrium_stresses_follow_the_hard_disk_equation_of_state():
    """A known answer: elastic smooth disks sheared at a rate far below their thermal speed are
    an equilibrium fluid, whose normal stress is n T_1 Z(nu) (granflow.theory) and whose
    collision angles are isotropic (P = 1/pi); this checks the stress assembly, kinetic plus
    collisional with the images across the edge, and the units."""
    gamma = 0.002
    sim, _ = sheared(400, 0.4, gamma, SMOOTH, seed=5, temperature=1.0)
    sim.iprm[eg.IP_NANGLE] = 36
    cfg = shear_config(shear_rate=gamma, solid_fraction=0.4, particles=400)
    # 200 collisions a disk with no settling, sampled every 0.2 collisions a disk: the strain
    # lengths and the least strain between samples off (at this shear rate 200 collisions a
    # disk are a strain of 0.25)
    cfg = load_config(cfg, ["material.restitution=1.0", "material.tangential_restitution=-1.0",
                            "run.settle=0", "run.average=200", "run.settle_strain=0",
                            "run.average_strain=0", "run.sample_strain=1e-5"])  # fmt: skip
    run = ShearRun(cfg, sim=sim)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no settling phase: not judged steady
        run.run()
    ds = run.results()
    n_t1 = sim.n / sim.area() * ds.vv_bulk.item()
    z = hard_disk_compressibility(0.4)
    expected = math.pi * n_t1 * z  # sigma in rho_p U^2 = pi m U^2 / R^2
    assert ds.sigma_yy.item() == pytest.approx(expected, rel=0.02)
    assert abs(ds.sigma_yy.item() - expected) < 4.0 * ds.sigma_yy_err.item() + 0.005 * expected
    assert np.allclose(ds["P"].values, 1.0 / math.pi, atol=5.0 * ds["P_err"].values.max())


def test_a_shear_config_runs_into_results_and_resumes(tmp_path):
    from pathlib import Path

    example = Path(__file__).parents[1] / "examples" / "shear.toml"
    cfg = load_config(example, ["cell.particles=120", "run.settle=20", "run.average=40",
                                "output.snapshot=false", "output.checkpoint_every=10"])  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_config(cfg, tmp_path / "a", log=lambda *_: None)
        again = run_config(cfg, tmp_path / "a", resume=True, log=lambda *_: None)
    import xarray as xr

    saved = xr.load_dataset(tmp_path / "a" / "results.nc")
    for name in ("sxy", "syy", "u", "nu", "T", "shear_work_rate", "dissipation_rate", "f_xy",
                 "f_yy", "T_bulk", "S", "S_prime", "P", "uu_scaled"):  # fmt: skip
        assert name in saved and name + "_err" in saved, name
        assert np.array_equal(saved[name].values, res[name].values)
    assert float(again.f_xy) == float(res.f_xy)
    assert Simulation.load(tmp_path / "a" / "state.npz").shear_rate == cfg.cell.shear_rate


def test_a_resumed_run_is_bit_for_bit_the_uninterrupted_one(tmp_path):
    """Checkpoints (granflow.checkpoint) written while settling and while averaging, loaded and
    run on, end exactly where the run that never stopped ends: the Lees-Edwards offset's
    reference, the schedule, the TC duration and every accumulated series are saved."""
    import xarray as xr

    from granflow.flows.base import load_checkpoint

    cfg = load_config(shear_config(particles=120), ["run.settle=30", "run.average=40",
                                                     "run.settle_strain=2",
                                                     "run.average_strain=2"])  # fmt: skip
    whole = ShearRun(cfg)
    saved = []

    def save(run):
        path = tmp_path / f"c{len(saved)}.gfc"
        run.save_checkpoint(path)
        saved.append((path, run.phase, int(run.sim.counts[eg.C_SHIFT]), run.sim.image_offset))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        whole.run(checkpoint=save, checkpoint_every=12)
    assert {phase for _, phase, _, _ in saved} == {"settle", "average"}
    ref = whole.results()
    for path, _, shifts, offset in saved:
        assert shifts > 0 and offset != 0.0  # the images had slid past cells
        back = load_checkpoint(path)
        assert back.sim.image_offset == offset
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            back.run()
        xr.testing.assert_identical(back.results(), ref)
        assert back.sim.now == whole.sim.now
        assert np.array_equal(back.sim.state[eg.S_KIN], whole.sim.state[eg.S_KIN])
        assert np.array_equal(back.sim.prm, whole.sim.prm)
        assert np.array_equal(back.sim.acc, whole.sim.acc)


def test_samples_are_of_the_peculiar_velocities_not_of_the_row_frames():
    """The engine keeps a sheared disk's x and u in the frame of its cell row: read as they
    stand (the compiled measurements' x + u (now - t) and u), the records give u relative to
    the row's streaming velocity, whose spread across a row, gamma^2 ch^2 / 12, would count as
    temperature. A sample of the shear cell is the strip profile of the lab-frame positions
    and the peculiar velocities u - gamma (y - Ly/2), and the records' profile is not."""
    from granflow.measure.strips import StripProfiles

    cfg = load_config(shear_config(), ["run.settle=0", "run.settle_strain=0"])
    sim = shear_simulation(300, 0.5, 1.0, material=cfg.material, seed=3)
    sim.run(collisions=20)
    run = ShearRun(cfg, sim=sim)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no settling: not judged steady
        run._start_averaging()
    run._sample()
    got = run.profiles.results()
    lx, ly, beta = sim.lx, float(sim.prm[eg.P_LY]), cfg.material.inertia
    pos = sim.positions()
    c = sim.peculiar_velocities()
    ref = StripProfiles(ly, cfg.run.strips, beta=beta, periodic=True)
    ref = ref.accumulate(pos[:, 0], pos[:, 1], c[:, 0], c[:, 1], sim.spins(), lx, ly).results()
    for name in ("nu", "u", "v", "uu", "vv", "ww", "uv"):
        assert np.allclose(got[name], ref[name], rtol=1e-12, atol=1e-12), name
    rec = StripProfiles(ly, cfg.run.strips, beta=beta, periodic=True)
    rec = rec.accumulate_records(sim.state[eg.S_KIN], sim.now, lx, ly).results()
    assert np.allclose(rec["nu"], ref["nu"], rtol=1e-12)  # the heights are the lab frame's
    spread = float(sim.prm[eg.P_CH]) ** 2 / 12.0  # gamma = 1
    excess = float(np.mean(rec["uu"] - ref["uu"]))
    assert 0.5 * spread < excess < 1.5 * spread
