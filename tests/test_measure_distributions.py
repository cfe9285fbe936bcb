"""Velocity distributions (section 4, eq. 6) and collision-angle distributions (section 6)."""

import math

import matplotlib
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from granflow.measure import (
    CollisionAngleHistogram,
    StripProfiles,
    VelocityDistribution,
    angle_bin,
    collision_angle,
    collision_angles,
    contact_pair_distribution,
)

matplotlib.use("Agg")


def maxwellian_bin_probabilities(edges):
    """Exact probability of each bin of X under f(X) = 2 X exp(-X^2): CDF 1 - exp(-X^2)."""
    return np.exp(-(edges[:-1] ** 2)) - np.exp(-(edges[1:] ** 2))


def within_poisson(density, edges, probabilities, n_counted, n_sigma=5.0):
    """|counts - expected| < n_sigma sqrt(expected) in every bin expecting >= 5 counts."""
    counts = density * n_counted * np.diff(edges)
    expected = n_counted * probabilities
    keep = expected >= 5.0
    assert keep.sum() >= 10
    return np.abs(counts - expected)[keep] / np.sqrt(expected[keep])


def gaussian_sample(n, sigma, beta, seed):
    rng = np.random.default_rng(seed)
    u = 0.5 + sigma * rng.standard_normal(n)
    v = 0.7 + sigma * rng.standard_normal(n)  # <v> != 0: eq. (6) must use v - <v>
    w = -0.2 + sigma / math.sqrt(beta) * rng.standard_normal(n)  # beta R^2 <w'^2> = sigma^2
    return u, v, w


# ------------------------------------------------------------------ velocity distribution


@pytest.mark.parametrize("known_moments", [True, False])
def test_gaussian_velocities_give_the_2d_maxwellian(known_moments):
    n, sigma, beta = 200_000, 0.05, 0.5
    u, v, w = gaussian_sample(n, sigma, beta, seed=2024)
    dist = VelocityDistribution(bins=30, x_max=3.0, beta=beta)
    if known_moments:
        dist.accumulate(
            u, v, w, 0.5, 0.7, -0.2, var_u=sigma**2, var_v=sigma**2, var_w=sigma**2 / beta
        )
    else:  # the snapshot's own means and eq. (1) fluctuations (a uniform system)
        dist.accumulate(u, v, w)
    ds = dist.to_dataset()
    assert float(ds["f_X_counted"]) == n

    x_edges, z_edges = dist.x_edges, dist.z_edges
    deviations = within_poisson(dist.f_X, x_edges, maxwellian_bin_probabilities(x_edges), n)
    assert deviations.max() < 5.0
    # a chi-square over the same bins is consistent with the Maxwellian
    counts = dist.f_X * n * np.diff(x_edges)
    expected = n * maxwellian_bin_probabilities(x_edges)
    chi2 = (((counts - expected) ** 2) / expected).sum()
    assert chi2 < stats.chi2.ppf(1.0 - 1e-6, df=len(counts))

    component = np.diff(stats.norm.cdf(z_edges))
    for f in (dist.f_u, dist.f_v, dist.f_w):
        assert within_poisson(f, z_edges, component, n).max() < 5.0
    total = np.diff(stats.chi2.cdf(3.0 * x_edges**2, df=3))  # 3 X_tot^2 is chi-square(3)
    assert within_poisson(dist.f_total, x_edges, total, n).max() < 5.0


def test_normalisation_counts_over_total_and_bin_width():
    # X = 0.5 for two disks and X = 10 (beyond x_max) for the other two
    u = np.array([0.5, -0.5, 10.0, -10.0])
    zeros = np.zeros(4)
    dist = VelocityDistribution(bins=4, x_max=2.0).accumulate(
        u, zeros, zeros, 0.0, 0.0, 0.0, var_u=0.5, var_v=0.5, var_w=1.0
    )
    # 2 of the 4 counted fall in the bin [0.5, 1.0) of width 0.5
    np.testing.assert_allclose(dist.f_X, [0.0, 2.0 / (4 * 0.5), 0.0, 0.0])


def test_strip_local_means_recover_the_maxwellian_in_shear():
    rng = np.random.default_rng(99)
    n, length, height, sigma, beta = 100_000, 1000.0, 100.0, 0.05, 0.5
    y = rng.uniform(1.0, height - 1.0, n)
    u = y / height + sigma * rng.standard_normal(n)  # u = U y / H plus Gaussian fluctuations
    v = sigma * rng.standard_normal(n)
    w = sigma / math.sqrt(beta) * rng.standard_normal(n)
    profiles = StripProfiles(height, strips=50, beta=beta)
    snapshot = profiles.instantaneous(y, u, v, w, length)
    local = VelocityDistribution(bins=30, x_max=3.0, beta=beta).accumulate_strips(
        y, u, v, w, snapshot
    )
    total_weight = float(local.to_dataset()["f_X_counted"])
    assert total_weight == pytest.approx(n, rel=1e-12)
    probabilities = maxwellian_bin_probabilities(local.x_edges)
    assert within_poisson(local.f_X, local.x_edges, probabilities, n).max() < 5.0
    # with the global mean the shear spreads u (variance 1/12 against sigma^2 = 1/400):
    # X is then far from a Maxwellian, by tens of standard errors
    overall = VelocityDistribution(bins=30, x_max=3.0, beta=beta).accumulate(u, v, w)
    assert within_poisson(overall.f_X, overall.x_edges, probabilities, n).max() > 20.0


def test_velocity_dataset_and_plot():
    import matplotlib.pyplot as plt

    u, v, w = gaussian_sample(5000, 0.1, 0.5, seed=5)
    dist = VelocityDistribution(bins=20, x_max=3.0).accumulate(u, v, w)
    ds = dist.to_dataset()
    for name in ("f_X", "f_total", "f_u", "f_v", "f_w"):
        assert ds[name].attrs["units"] == "1"
        assert ds[name].attrs["long_name"]
    for name in ds.coords:
        assert ds[name].attrs["units"] and ds[name].attrs["long_name"]
    for quantity in ("X", "total", "u"):
        ax = dist.plot(quantity)
        assert len(ax.get_lines()) >= 1
    plt.close("all")


@pytest.mark.parametrize(
    ("kwargs", "setting"),
    [
        ({"bins": 0}, "bins"),
        ({"bins": -3}, "bins"),
        ({"x_max": 0.0}, "x_max"),
        ({"x_max": -1.0}, "x_max"),
        ({"radius": -1.0}, "radius"),
        ({"beta": -0.1}, "beta"),
    ],
)
def test_bad_velocity_settings(kwargs, setting):
    with pytest.raises(ValueError, match=setting):
        VelocityDistribution(**kwargs)


# ------------------------------------------------------------------ collision angles


@pytest.mark.parametrize(
    ("dx", "dy", "theta"),
    [
        (1.0, 0.0, 0.0),
        (-1.0, 0.0, 0.0),
        (0.0, 1.0, math.pi / 2),
        (0.0, -1.0, math.pi / 2),  # -pi/2 folds to +pi/2
        (1.0, 1.0, math.pi / 4),
        (-1.0, -1.0, math.pi / 4),
        (-1.0, 1.0, -math.pi / 4),
        (1.0, -1.0, -math.pi / 4),
        (1.0, math.sqrt(3.0), math.pi / 3),
        (-1.0, -math.sqrt(3.0), math.pi / 3),
        (-math.sqrt(3.0), 1.0, -math.pi / 6),
    ],
)
def test_collision_angle_folding(dx, dy, theta):
    assert collision_angle(dx, dy) == pytest.approx(theta, abs=1e-15)
    assert -math.pi / 2 < collision_angle(dx, dy) <= math.pi / 2


@pytest.mark.parametrize(
    ("theta", "nbins", "k"),
    [
        (math.pi / 2, 7, 6),
        (-math.pi / 2 + 1e-12, 7, 0),
        (0.0, 2, 0),  # bins are closed on the right: 0 belongs to (-pi/2, 0]
        (1e-9, 2, 1),
        (math.pi / 8, 4, 2),
        (3 * math.pi / 8, 4, 3),
        (-3 * math.pi / 8, 4, 0),
        (-math.pi / 8, 4, 1),
    ],
)
def test_angle_bin(theta, nbins, k):
    assert angle_bin(theta, nbins) == k


def test_isotropic_angles_give_one_over_pi():
    rng = np.random.default_rng(8)
    n, bins = 400_000, 36
    d = rng.standard_normal((2, n))  # isotropic directions
    hist = CollisionAngleHistogram(bins).accumulate_angles(collision_angles(d[0], d[1]))
    assert hist.counts.sum() == n
    dtheta = math.pi / bins
    assert (hist.P * dtheta).sum() == pytest.approx(1.0, rel=1e-14)
    expected = n / bins
    assert np.abs(hist.counts - expected).max() < 5.0 * math.sqrt(expected)
    np.testing.assert_allclose(hist.P, 1.0 / math.pi, rtol=5.0 / math.sqrt(expected))


def test_raw_counts_normalisation_and_dataset():
    import matplotlib.pyplot as plt

    hist = CollisionAngleHistogram(4).accumulate([1, 2, 3, 4]).accumulate([0, 0, 0, 10])
    np.testing.assert_allclose(hist.P, np.array([1, 2, 3, 14]) / (20 * math.pi / 4))
    ds = hist.to_dataset()
    assert ds["P"].attrs["units"] == "1/rad"
    assert ds["theta"].attrs["units"] == "rad"
    np.testing.assert_allclose(ds["theta"], np.array([-3, -1, 1, 3]) * math.pi / 8)
    assert hist.plot().get_lines()
    plt.close("all")
    with pytest.raises(ValueError, match="shape"):
        hist.accumulate([1, 2, 3])
    with pytest.raises(ValueError, match="bins"):
        CollisionAngleHistogram(0)


@pytest.mark.parametrize("period_y", [None, 20.0])
def test_contact_pairs_of_a_square_lattice(period_y):
    # disks of radius 1 on a square lattice of spacing 2R: contacts along x and along y only
    spacing, nx, ny = 2.0, 10, 10
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = (spacing * ix + 1.0).ravel()
    y = (spacing * iy + 1.0).ravel()
    hist = contact_pair_distribution(x, y, nx * spacing, 4, 1e-9, period_y=period_y)
    horizontal = nx * ny  # periodic in x
    vertical = nx * (ny if period_y else ny - 1)
    # bins (-pi/2, -pi/4], (-pi/4, 0], (0, pi/4], (pi/4, pi/2]
    assert hist.counts.tolist() == [0, horizontal, 0, vertical]
    total = horizontal + vertical
    np.testing.assert_allclose(
        hist.P, np.array([0, horizontal, 0, vertical]) / (total * math.pi / 4)
    )
    assert "g" in hist.to_dataset()


def test_contact_pairs_of_a_triangular_lattice_are_uniform_in_three_bins():
    # contacts at 0 and +-60 degrees: one per bin of (-90, -30], (-30, 30], (30, 90]
    nx, ny = 8, 8  # ny even so the lattice is periodic in y
    a = 2.0
    rows = np.arange(ny)
    x = (a * np.arange(nx)[None, :] + 0.5 * a * (rows[:, None] % 2)).ravel()
    y = np.repeat(rows * a * math.sqrt(3.0) / 2.0, nx)
    hist = contact_pair_distribution(x, y, nx * a, 3, 1e-9, period_y=ny * a * math.sqrt(3.0) / 2.0)
    assert hist.counts.tolist() == [nx * ny] * 3
    np.testing.assert_allclose(hist.P, 1.0 / math.pi, rtol=1e-14)


def test_bad_contact_settings():
    with pytest.raises(ValueError, match="contact_tol"):
        contact_pair_distribution([0.0], [0.0], 10.0, 4, 0.0)
    with pytest.raises(ValueError, match="bins"):
        contact_pair_distribution([0.0], [0.0], 10.0, 0, 0.1)
    with pytest.raises(ValueError, match="radius"):
        contact_pair_distribution([0.0], [0.0], 10.0, 4, 0.1, radius=-1.0)


def _brute_force_contacts(x, y, length, period_y, nbins, tol):
    """Every pair within ``tol`` of contact (2R = 2), by its definition: minimum image, the
    line of centres from the lower index to the other."""
    from granflow.measure.distributions import angle_bin, collision_angle

    counts = np.zeros(nbins, dtype=np.int64)
    for i in range(x.size):
        for j in range(i + 1, x.size):
            dx = x[j] - x[i]
            if abs(dx) > 0.5 * length:
                dx -= length * np.round(dx / length)
            dy = y[j] - y[i]
            if period_y is not None and abs(dy) > 0.5 * period_y:
                dy -= period_y * np.round(dy / period_y)
            r2 = dx * dx + dy * dy
            if r2 < (2.0 + tol) ** 2 and abs(math.sqrt(r2) - 2.0) <= tol:
                counts[angle_bin(collision_angle(dx, dy), nbins)] += 1
    return counts


@settings(max_examples=80, deadline=None)
@given(n=st.integers(2, 120), seed=st.integers(0, 2**32 - 1), nbins=st.integers(1, 40),
       length=st.sampled_from([4.4, 6.5, 9.0, 31.0]),
       height=st.sampled_from([3.0, 5.0, 7.0, 26.0]), periodic=st.booleans(),
       clumped=st.booleans())  # fmt: skip
def test_contacts_are_every_pair_at_contact_once(n, seed, nbins, length, height, periodic,
                                                 clumped):  # fmt: skip
    # cells of one, two, three and more columns and rows, bounded and periodic in y; clumped
    # disks sit at contact, and at the tolerance's edges, in chains crossing the periods
    rng = np.random.default_rng(seed)
    tol = 0.1
    if periodic and height < 2.0 * (2.0 + tol):
        height = 2.0 * (2.0 + tol)  # (a period holds at least two cutoffs)
    if clumped:
        x, y = np.empty(n), np.empty(n)
        x[0], y[0] = rng.uniform(0, length), rng.uniform(0, height)
        for k in range(1, n):
            angle = rng.choice([0.0, math.pi / 2, math.pi / 3, rng.uniform(0, 2 * math.pi)])
            step = 2.0 + rng.choice([-tol, 0.0, tol, rng.uniform(-2 * tol, 2 * tol)])
            x[k] = x[k - 1] + step * math.cos(angle)
            y[k] = y[k - 1] + step * math.sin(angle)
        x = np.mod(x, length)
        y = np.mod(y, height) if periodic else np.clip(y, 0.0, height)
    else:
        x = rng.uniform(0.0, length, n)
        y = rng.uniform(0.0, height, n)
    period_y = height if periodic else None
    hist = contact_pair_distribution(x, y, length, nbins, tol, period_y=period_y)
    np.testing.assert_array_equal(hist._counts, _brute_force_contacts(x, y, length, period_y,
                                                                      nbins, tol))  # fmt: skip
