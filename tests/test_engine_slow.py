"""Long validations of the engine against equilibrium statistical mechanics of elastic disks:
exact conservation over 10^6 collisions, the Maxwell velocity distribution, the hard-disk
equation of state and equipartition between translation and rotation.

Run with ``pytest -m slow``. Units are the engine's: R = m = 1, I = beta. Statistical
tolerances are stated with the standard error they are based on; round-off tolerances with the
number of collisions K (error per collision a few ulp, eps = 2.2e-16).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree

from granflow import engine as eg
from granflow.config import Material
from granflow.flows.box import measure_box
from granflow.simulation import Simulation
from granflow.theory import hard_disk_compressibility

pytestmark = pytest.mark.slow

SMOOTH = Material(restitution=1.0, tangential_restitution=-1.0)
PERFECTLY_ROUGH = Material(restitution=1.0, tangential_restitution=1.0)
OVERLAP_TOL = 1e-9 * 2.0  # the engine's own tolerance (simulation.OVERLAP_TOL x diameter)


def total_energy(sim):
    return sim.n * sum(sim.kinetic_energy())


def box_size(sim):
    return sim.lx, sim.area() / sim.lx


def brute_min_gap(sim):
    """Smallest surface gap over all pairs (minimum image), independent of the engine's cells."""
    lx, ly = box_size(sim)
    p = sim.positions()
    p = np.where(p >= (lx, ly), p - (lx, ly), p)  # wrapping can round up to exactly L
    pairs = cKDTree(p, boxsize=(lx, ly)).query_pairs(2.5, output_type="ndarray")
    d = p[pairs[:, 0]] - p[pairs[:, 1]]
    d -= np.round(d / (lx, ly)) * (lx, ly)
    return float(np.sqrt((d * d).sum(axis=1)).min() - 2.0)


def restart_with(sim, material, u, v, w):
    """The positions of ``sim`` with new velocities and spins."""
    p = sim.positions()
    lx, ly = box_size(sim)
    return Simulation(p[:, 0], p[:, 1], u, v, w, lx=lx, ly=ly, periodic_y=True,
                      material=material, bulk=(-math.inf, math.inf))  # fmt: skip


def test_elastic_smooth_disks_conserve_energy_over_a_million_collisions():
    sim = Simulation.box(4096, 0.5, material=SMOOTH, seed=31)
    e0 = total_energy(sim)
    gaps = []
    drift = []

    def watch(s):
        gaps.append(s.min_gap()[0])
        drift.append(total_energy(s) / e0 - 1.0)

    sim.run(collisions=500, chunk=1, callback=watch)
    assert sim.counts[eg.C_PAIR] >= 1_000_000
    assert len(gaps) == 500
    # K = 1e6: worst case K eps = 2.2e-10 relative, random walk sqrt(K) eps = 2.2e-13
    # (measured 4e-13); 1e-10 would still catch a systematic error of 1e-16 per collision
    assert max(abs(d) for d in drift) < 1e-10
    assert min(gaps) > -OVERLAP_TOL
    assert brute_min_gap(sim) > -OVERLAP_TOL
    assert sim.acc[eg.A_CONTACT_ERR] < 1e-9
    assert np.all(np.abs(sim.velocities().sum(axis=0)) < 1e-9)  # K * 4 ulp of |v| ~ 5


def test_velocity_distribution_of_elastic_disks_is_maxwellian():
    base = Simulation.box(4096, 0.5, material=SMOOTH, seed=13)
    # a far-from-Maxwellian start: every disk at the same speed, directions at random
    rng = np.random.default_rng(5)
    angle = rng.uniform(0.0, 2.0 * math.pi, base.n)
    u = math.sqrt(2.0) * np.cos(angle)
    v = math.sqrt(2.0) * np.sin(angle)
    u -= u.mean()
    v -= v.mean()
    sim = restart_with(base, SMOOTH, u, v, np.zeros(base.n))

    def ks_gauss(x):
        return stats.kstest(x, "norm", args=(0.0, x.std())).pvalue

    # the test has power: the start (an arcsine law per component, kurtosis 1.5) fails it
    assert ks_gauss(u) < 1e-20
    assert stats.kurtosis(u, fisher=False) == pytest.approx(1.5, abs=0.1)

    sim.run(collisions=50, chunk=10)  # relaxation takes a few collisions per disk
    us, vs = [], []
    for _ in range(10):
        # 10 collisions per disk apart: the velocity correlation between snapshots is ~0.02
        sim.run(collisions=10, chunk=10)
        us.append(sim.velocities()[:, 0].copy())
        vs.append(sim.velocities()[:, 1].copy())
    u_all = np.concatenate(us)
    v_all = np.concatenate(vs)
    # KS against the Gaussian of the measured variance (fixed seed; measured p = 0.90, 0.49).
    # Using the sample's own variance makes the test conservative, not lax.
    assert ks_gauss(u_all) > 1e-3
    assert ks_gauss(v_all) > 1e-3
    # kurtosis of 40960 Gaussian samples: standard error sqrt(24 / n) = 0.024; 4 of them
    for x in (u_all, v_all):
        assert stats.kurtosis(x, fisher=False) == pytest.approx(3.0, abs=4 * math.sqrt(24 / x.size))
    # the 2-D energy c^2 / (2 T_1) is exponential (chi-square with 2 degrees of freedom)
    c2 = (u_all**2 + v_all**2) / (u_all.var() + v_all.var())
    assert stats.kstest(c2, "expon").pvalue > 1e-3
    # isotropy: <u^2> / <v^2> for 10 snapshots of N = 4096: standard error of the ratio
    # sqrt(4 / (10 N)) = 1 %; 4 of them
    assert u_all.var() / v_all.var() == pytest.approx(1.0, abs=0.04)


@pytest.mark.parametrize(("nu", "n"), [(0.3, 4096), (0.5, 10000)])
def test_equation_of_state_of_elastic_hard_disks(nu, n):
    sim = Simulation.box(n, nu, material=SMOOTH, seed=41)
    sim.run(collisions=100, chunk=10)  # melts the lattice start (nu = 0.5), relaxes the RSA one
    blocks = np.array(
        [float(measure_box(sim, 100.0, 0.5).compressibility) for _ in range(8)]
    )  # fmt: skip
    z = blocks.mean()
    stderr = blocks.std(ddof=1) / math.sqrt(len(blocks))
    # reference: the virial series to B10 (Clisby & McCoy 2006) with a resummed tail,
    # Z(0.3) = 2.0633, Z(0.5) = 4.1063; Luding (2001) agrees to 0.07 % here, Henderson (1975)
    # is 0.5 % high at 0.5
    z_ref = float(hard_disk_compressibility(nu, model="virial"))
    # the 1 % criterion must be meaningful: it is at least 4 standard errors of the measurement
    assert stderr < 0.0025 * z_ref
    assert z == pytest.approx(z_ref, rel=0.01)
    assert z == pytest.approx(float(hard_disk_compressibility(nu, model="luding")), rel=0.01)
    assert abs(total_energy(sim) / (n * 1.5) - 1.0) < 1e-10


def test_perfectly_rough_elastic_disks_reach_equipartition():
    base = Simulation.box(4096, 0.3, material=PERFECTLY_ROUGH, seed=14)
    # all energy in translation at the start: equipartition has to be reached, not inherited
    sim = restart_with(base, PERFECTLY_ROUGH, base.u, base.v, np.zeros(base.n))
    e0 = total_energy(sim)
    assert sim.temperatures()[2] == 0.0
    sim.run(collisions=100, chunk=10)
    temps = []
    for _ in range(40):
        sim.run(collisions=2, chunk=2)
        temps.append(sim.temperatures())
    temps = np.array(temps)
    t_u, t_v, t_w = temps.mean(axis=0)
    # one snapshot of N = 4096 disks: relative standard deviation sqrt(2 / N) = 2.2 % per
    # temperature; 40 snapshots (2 collisions per disk apart, nearly independent): 0.35 %;
    # 2 % is about 5 standard errors of a difference
    assert t_w == pytest.approx(t_u, rel=0.02)
    assert t_w == pytest.approx(t_v, rel=0.02)
    assert t_u == pytest.approx(t_v, rel=0.02)
    # the energy 1 per disk (T_u = T_v = 1 at the start) shared by 3 degrees of freedom
    assert (t_u, t_v, t_w) == pytest.approx((2 / 3, 2 / 3, 2 / 3), rel=0.02)
    assert abs(total_energy(sim) / e0 - 1.0) < 1e-10
