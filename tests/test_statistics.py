"""Section 4-6 measurements on cases whose answer is known, and the momentum balance."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from granflow.config import Material, load_config
from granflow.flows.couette import CouetteRun
from granflow.measure.distributions import CollisionAngleHistogram, VelocityDistribution
from granflow.simulation import Simulation
from granflow.theory import maxwellian_x

ELASTIC_SMOOTH = Material(restitution=1.0, tangential_restitution=-1.0)


@pytest.fixture(scope="module")
def gas_at_rest():
    """An elastic gas at equilibrium: 2000 disks at nu = 0.2, relaxed for 30 collisions per
    disk, with the collision-angle histogram counted inside the event loop."""
    sim = Simulation.box(2000, 0.2, material=ELASTIC_SMOOTH, seed=11, angle_bins=18)
    sim.run(collisions=30)
    sim.angle_hist[:] = 0
    return sim


def test_gas_at_rest_has_the_2d_maxwellian(gas_at_rest):
    # 40 snapshots a collision per disk apart; the X of eq. (6) about the global mean
    sim = gas_at_rest
    dist = VelocityDistribution(bins=16, x_max=3.2)
    for _ in range(40):
        sim.run(collisions=1.0)
        dist.accumulate(sim.u, sim.v, sim.w)
    f, err = dist.density("f_X")
    x = dist.x_centers
    width = x[1] - x[0]
    # the exact bin average of 2 X exp(-X^2) is the difference of exp(-X^2) at the edges
    edges = dist.x_edges
    expected = (np.exp(-(edges[:-1] ** 2)) - np.exp(-(edges[1:] ** 2))) / width
    assert np.allclose(maxwellian_x(x), 2 * x * np.exp(-x * x))
    # snapshots a collision apart are nearly independent: 5 Poisson sigma per bin (the errors
    # are Poisson estimates per sample, so allow for some correlation between snapshots)
    ok = expected > 1e-3
    assert np.all(np.abs(f[ok] - expected[ok]) < 5 * err[ok] + 1e-3)
    # and the mean of X is sqrt(pi)/2 for the 2-D Maxwellian
    mean_x = np.sum(f * x) * width
    assert mean_x == pytest.approx(math.sqrt(math.pi) / 2, rel=0.02)


def test_gas_at_rest_collides_at_all_angles_alike(gas_at_rest):
    # no shear, no preferred direction: P(theta) = 1/pi within Poisson errors
    sim = gas_at_rest
    sim.angle_hist[:] = 0
    sim.run(collisions=20)
    hist = CollisionAngleHistogram(18).accumulate(sim.angle_hist)
    assert hist.counts.sum() == sim.angle_hist.sum() > 10_000
    assert np.all(np.abs(hist.P - 1 / math.pi) < 5 * hist.P_err)
    assert np.sum(hist.P) * math.pi / 18 == pytest.approx(1.0, abs=1e-12)


def _type_b(seed, average=1000):
    cfg = load_config(
        {
            "cell": {"kind": "couette", "length": 60.0, "particles": 600, "wall": "B",
                     "normal_stress": 0.001, "start_solid_fraction": 0.55},
            "run": {"seed": seed, "settle": 400, "average": average, "sample_every": 1.0},
        }
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = CouetteRun(cfg).run()
    return run.results()


def test_wall_stress_equals_bulk_stress_in_type_b_flow():
    # momentum balance: in steady flow the flux of x momentum across every plane between the
    # walls equals the walls' shear stress, and that of y momentum their normal stress. The
    # bulk estimate adds the kinetic, collisional and convective fluxes of the strips away
    # from the walls. Over a finite window the momentum above a plane changes a little (the
    # column breathes under the stress control), so the two differ by a fluctuation whose
    # size each run estimates itself (momentum_mismatch_xy_err, by blocking): the runs are
    # judged against their own errors, and combined by inverse variance.
    mismatch, error = [], []
    for seed in (1, 2, 3):
        ds = _type_b(seed)
        mismatch.append(float(ds.momentum_mismatch_xy))
        error.append(float(ds.momentum_mismatch_xy_err))
        assert mismatch[-1] == pytest.approx(float(ds.sigma_xy_bulk / ds.sigma_xy) - 1.0)
        assert int(ds.momentum_balance_ok) == 1
        # normal stress: the drift barely matters (it enters squared), agreement to 1 %
        assert abs(float(ds.sigma_yy_bulk / ds.sigma_yy) - 1.0) < 0.01
        # the two walls feel the same stresses (x momentum is conserved exactly)
        assert float(ds.sigma_xy_lower) == pytest.approx(float(ds.sigma_xy_upper), rel=0.05)
        # the collisional part carries most of the stress at this density
        assert 0.0 < float(ds.kinetic_fraction_xy) < 0.5
    w = 1.0 / np.square(error)
    mean = float(np.sum(w * np.asarray(mismatch)) / np.sum(w))
    assert abs(mean) < 3.0 / math.sqrt(float(np.sum(w)))
    # and no run is off by more than 10 %
    assert np.all(np.abs(mismatch) < 0.10)


def test_rough_disk_stress_is_symmetric_in_steady_type_b_flow():
    # type-B walls exert no torque, so in steady flow the spins gain nothing on average and
    # the antisymmetric part of the collisional stress, sum 2R P_t, vanishes
    ds = _type_b(4, average=500)
    bulk = (ds.y_over_H > 0.2) & (ds.y_over_H < 0.8)
    asym = float((ds.pc_xy - ds.pc_yx)[bulk].mean())
    assert abs(asym) < 0.02 * abs(float(ds.pc_yx[bulk].mean()))
