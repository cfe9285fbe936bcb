"""Strip averaging (section 2), eq. (1) fluctuations and eq. (2) temperature."""

import math

import matplotlib
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from granflow.measure import StripProfiles, disk_strip_weights, segment_fraction

matplotlib.use("Agg")


def dense_weights(y, edges, radius=1.0):
    disk, strip, weight = disk_strip_weights(y, edges, radius)
    dense = np.zeros((len(y), len(edges) - 1))
    np.add.at(dense, (disk, strip), weight)
    return dense


def lower_segment(d, radius=1.0):
    """Area fraction of a disk below a chord a distance d under its centre (hand formula)."""
    return (radius**2 * math.acos(d / radius) - d * math.sqrt(radius**2 - d**2)) / (
        math.pi * radius**2
    )


# ------------------------------------------------------------------ disk_strip_weights


def test_disk_inside_a_strip_has_weight_exactly_one():
    disk, strip, weight = disk_strip_weights(np.array([2.5]), np.array([0.0, 1.0, 4.0, 6.0]))
    assert disk.tolist() == [0]
    assert strip.tolist() == [1]
    assert weight.tolist() == [1.0]


def test_disk_inside_a_strip_adds_exactly_its_area():
    length, strip_height = 7.0, 4.0
    profiles = StripProfiles(height=8.0, strips=2)
    profiles.accumulate([3.0], [2.0], [0.1], [0.2], [0.3], length)
    nu = profiles.nu
    assert nu[0] == math.pi / (length * strip_height)
    assert nu[1] == 0.0
    assert profiles.n_disks.tolist() == [1.0, 0.0]


def test_centre_on_an_edge_splits_in_halves():
    w = dense_weights(np.array([3.0]), np.array([0.0, 3.0, 6.0]))
    assert w[0, 0] == pytest.approx(0.5, rel=1e-15)
    assert w[0, 1] == pytest.approx(0.5, rel=1e-15)
    assert segment_fraction(0.0, 1.0) == pytest.approx(0.5, rel=1e-15)


@pytest.mark.parametrize("radius", [1.0, 2.0])
def test_offset_half_radius_gives_circular_segments(radius):
    # centre a distance d = R/2 above the edge at y = 3: the part below is the segment
    d = 0.5 * radius
    lower = (math.acos(0.5) - 0.5 * math.sqrt(0.75)) / math.pi  # hand-worked, 0.19550...
    assert lower == pytest.approx(0.1955011094778853, rel=1e-12)
    w = dense_weights(np.array([3.0 + d]), np.array([0.0, 3.0, 10.0]), radius)
    assert w[0, 0] == pytest.approx(lower, rel=1e-13)
    assert w[0, 1] == pytest.approx(1.0 - lower, rel=1e-13)


def test_thin_strips_match_the_chord_integral():
    # weight of [a, b) = integral of the chord length 2 sqrt(R^2 - (t - y)^2) / (pi R^2)
    y, radius = 0.3, 1.0
    edges = np.array([-1.5, -0.7, -0.2, 0.1, 0.65, 1.05, 2.0])
    w = dense_weights(np.array([y]), edges, radius)[0]
    for k in range(len(edges) - 1):
        a, b = max(edges[k], y - radius), min(edges[k + 1], y + radius)
        exact = (
            quad(lambda t: 2.0 * math.sqrt(radius**2 - (t - y) ** 2), a, b, epsabs=1e-14)[0]
            / (math.pi * radius**2)
            if b > a
            else 0.0
        )
        assert w[k] == pytest.approx(exact, rel=1e-10, abs=1e-14)
    # everything below y = -0.2, a distance d = 0.5 under the centre, is one segment
    assert w[0] + w[1] == pytest.approx(lower_segment(0.5), rel=1e-13)


@settings(max_examples=200, deadline=None)
@given(
    y_frac=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20),
    cuts=st.lists(st.floats(0.0, 1.0), min_size=0, max_size=30),
    radius=st.floats(0.1, 3.0),
)
def test_weights_sum_to_one_inside_the_strips(y_frac, cuts, radius):
    bottom, top = -2.0, 9.0
    inner = [bottom + c * (top - bottom) for c in cuts]
    edges = np.unique(np.concatenate([[bottom, top], inner]))
    if np.any(np.diff(edges) <= 0.0):
        return
    # centres placed so that every disk lies inside [edges[0], edges[-1]]
    span = top - bottom - 2.0 * radius
    if span <= 0.0:
        return
    y = bottom + radius + np.array(y_frac) * span
    disk, strip, weight = disk_strip_weights(y, edges, radius)
    assert np.all(weight > 0.0)
    assert np.all(weight <= 1.0)
    totals = np.bincount(disk, weights=weight, minlength=len(y))
    np.testing.assert_allclose(totals, 1.0, rtol=0.0, atol=1e-13)
    # a disk only touches the strips that overlap [y - R, y + R]
    assert np.all(edges[strip] < y[disk] + radius)
    assert np.all(edges[strip + 1] > y[disk] - radius)


def test_parts_outside_the_strips_are_not_counted():
    # centre on the lowest edge: only the upper half lies in the strips
    w = dense_weights(np.array([0.0]), np.array([0.0, 5.0]))
    assert w[0, 0] == pytest.approx(0.5, rel=1e-15)


# ------------------------------------------------------------------ StripProfiles


def test_uniform_random_snapshot_gives_the_mean_solid_fraction():
    rng = np.random.default_rng(7)
    n, length, height, nstrips = 20000, 200.0, 100.0, 20
    profiles = StripProfiles(height, nstrips, periodic=True)
    x = rng.uniform(0.0, length, n)
    y = rng.uniform(0.0, height, n)
    zeros = np.zeros(n)
    profiles.accumulate(x, y, zeros, zeros, zeros, length)
    nu_mean = n * math.pi / (length * height)
    strip_area = length * height / nstrips
    # periodic in y: every disk's whole area is counted, exactly
    assert (profiles.nu * strip_area).sum() == pytest.approx(n * math.pi, rel=1e-12)
    # per strip: binomial count of centres (the area fractions only reduce the spread)
    p = 1.0 / nstrips
    sigma_nu = math.sqrt(n * p * (1.0 - p)) * math.pi / strip_area
    assert np.all(np.abs(profiles.nu - nu_mean) < 5.0 * sigma_nu)
    assert np.abs(profiles.nu - nu_mean).max() > 0.0


def uniform_column(height, radius, spacing):
    """Disk centres on a regular grid y = spacing (j + 1/2), reaching R past both walls.

    The grid is symmetric about the centre of every strip whose height is a whole number of
    spacings, so it samples a uniform density of centres without bias.
    """
    j = np.arange(-int((radius + 1.0) / spacing), int((height + radius + 1.0) / spacing))
    return spacing * (j + 0.5)


def test_linear_velocity_profile_gives_linear_mean_and_the_strip_spread():
    height, radius, nstrips, spacing = 20.0, 1.0, 8, 1.0 / 128.0
    y = uniform_column(height, radius, spacing)
    u = y / height  # u = U y / H with U = 1
    zeros = np.zeros_like(y)
    profiles = StripProfiles(height, nstrips, radius=radius).accumulate(
        zeros, y, u, zeros, zeros, length=10.0
    )
    np.testing.assert_allclose(profiles.u, profiles.y_over_H, rtol=1e-12)
    np.testing.assert_allclose(profiles.y, profiles.y_over_H * height, rtol=1e-15)
    # eq. (1) with the area weights: the spread of y over a strip of height h plus the disk's
    # own extent, Var = h^2/12 + R^2/4, times the shear rate (1/H)^2
    h = height / nstrips
    expected_uu = (h**2 / 12.0 + radius**2 / 4.0) / height**2
    # the grid sum differs from the integral by the midpoint-rule error, O(spacing^2.5)
    # (about 3e-7 here; it falls by 5.7 each time the spacing is halved)
    np.testing.assert_allclose(profiles.uu, expected_uu, rtol=2e-6)
    np.testing.assert_allclose(profiles.v, 0.0, atol=0.0)
    np.testing.assert_allclose(profiles.vv, 0.0, atol=0.0)


def test_fluctuations_of_a_known_gaussian_sample():
    rng = np.random.default_rng(11)
    n, length, height, beta = 40000, 100.0, 10.0, 0.5
    y = rng.uniform(2.0, 8.0, n)  # all inside the one strip [0, 10)
    x = rng.uniform(0.0, length, n)
    u = 0.3 + 0.2 * rng.standard_normal(n)
    v = 0.1 * rng.standard_normal(n)
    w = -0.5 + 0.4 * rng.standard_normal(n)
    profiles = StripProfiles(height, 1, beta=beta).accumulate(x, y, u, v, w, length)
    # eq. (1) with unit weights is the population variance of the sample, exactly
    assert profiles.uu[0] == pytest.approx(np.var(u), rel=1e-10)
    assert profiles.vv[0] == pytest.approx(np.var(v), rel=1e-10)
    assert profiles.ww[0] == pytest.approx(beta * np.var(w), rel=1e-10)
    assert profiles.uv[0] == pytest.approx(np.cov(u, v, bias=True)[0, 1], rel=1e-8)
    assert profiles.T[0] == pytest.approx(np.var(u) + np.var(v) + beta * np.var(w), rel=1e-10)
    # and they estimate the parent variances (standard error sqrt(2/n) sigma^2)
    for measured, sigma2 in ((profiles.uu[0], 0.04), (profiles.vv[0], 0.01)):
        assert abs(measured - sigma2) < 5.0 * math.sqrt(2.0 / n) * sigma2
    assert abs(profiles.omega[0] + 0.5) < 5.0 * 0.4 / math.sqrt(n)
    # kinetic stress: P^k = m n <C C> with n = N / (L H) for a fixed strip area
    number_density = n / (length * height)
    assert profiles.pk_xx[0] == pytest.approx(number_density * np.var(u), rel=1e-10)
    assert profiles.pk_yy[0] == pytest.approx(number_density * np.var(v), rel=1e-10)
    cov_uv = np.cov(u, v, bias=True)[0, 1]
    assert profiles.pk_xy[0] == pytest.approx(number_density * cov_uv, rel=1e-8)


def test_means_are_mass_weighted_over_all_samples():
    # sample 1: one disk with u = 1; sample 2: three disks with u = 0 in the same strip.
    profiles = StripProfiles(height=10.0, strips=1)
    profiles.accumulate([0.0], [5.0], [1.0], [0.0], [0.0], 10.0)
    profiles.accumulate(
        [0.0, 2.0, 4.0], [5.0, 5.0, 5.0], [0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 10.0
    )
    assert profiles.u[0] == pytest.approx(0.25, rel=1e-15)  # not (1 + 0)/2
    assert profiles.uu[0] == pytest.approx(0.25 - 0.0625, rel=1e-14)
    # nu is the average of the instantaneous solid fractions
    assert profiles.nu[0] == pytest.approx(0.5 * (1.0 + 3.0) * math.pi / 100.0, rel=1e-15)
    assert profiles.n_disks[0] == pytest.approx(2.0, rel=1e-15)


def test_kinetic_stress_is_about_the_time_averaged_mean():
    # every disk moves with +a in one sample and -a in the next: <u> = 0, <u'^2> = a^2
    a, n, length, height = 0.2, 50, 30.0, 10.0
    y = np.full(n, 5.0)
    x = np.linspace(0.0, length, n, endpoint=False)
    zeros = np.zeros(n)
    profiles = StripProfiles(height, 1)
    profiles.accumulate(x, y, np.full(n, a), zeros, zeros, length)
    profiles.accumulate(x, y, np.full(n, -a), zeros, zeros, length)
    assert profiles.u[0] == pytest.approx(0.0, abs=1e-17)
    assert profiles.uu[0] == pytest.approx(a**2, rel=1e-14)
    assert profiles.pk_xx[0] == pytest.approx(n * a**2 / (length * height), rel=1e-14)
    assert profiles.pk_xy[0] == 0.0


def test_strips_follow_the_moving_walls():
    profiles = StripProfiles(height=10.0, strips=4)
    for height in (10.0, 20.0):
        # a disk at y = 0.6 H lies in the third strip [0.5 H, 0.75 H) at either height
        profiles.accumulate([0.0], [0.6 * height], [1.0], [0.0], [0.0], 50.0, height=height)
    np.testing.assert_allclose(profiles.n_disks, [0.0, 0.0, 1.0, 0.0], atol=1e-15)
    assert profiles.mean_height == 15.0
    np.testing.assert_allclose(profiles.y, profiles.y_over_H * 15.0)
    np.testing.assert_allclose(profiles.y_over_H, [0.125, 0.375, 0.625, 0.875])
    # nu averages pi / (L h) over h = 2.5 and h = 5
    expected = 0.5 * (math.pi / (50.0 * 2.5) + math.pi / (50.0 * 5.0))
    assert profiles.nu[2] == pytest.approx(expected, rel=1e-14)


def test_instantaneous_strip_table():
    y = np.array([1.5, 2.5, 7.5])
    u = np.array([1.0, 3.0, 5.0])
    zeros = np.zeros(3)
    snap = StripProfiles(10.0, 2).instantaneous(y, u, zeros, zeros, length=4.0)
    np.testing.assert_allclose(snap.edges, [0.0, 5.0, 10.0])
    np.testing.assert_allclose(snap.u, [2.0, 5.0])
    np.testing.assert_allclose(snap.uu, [1.0, 0.0])
    np.testing.assert_allclose(snap.nu, [2.0 * math.pi / 20.0, math.pi / 20.0])


def test_dataset_plot_and_units():
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(3)
    n, length, height = 500, 40.0, 20.0
    y = rng.uniform(1.0, height - 1.0, n)
    profiles = StripProfiles(height, 10).accumulate(
        rng.uniform(0.0, length, n),
        y,
        y / height,
        rng.normal(0, 0.1, n),
        rng.normal(0, 1, n),
        length,
    )
    ds = profiles.to_dataset()
    expected = {"nu", "u", "v", "omega", "uu", "vv", "ww", "T", "uv", "pk_xx", "pk_xy", "pk_yy"}
    assert expected <= set(ds.data_vars)
    for name in list(ds.data_vars) + list(ds.coords):
        assert ds[name].attrs["units"]
        assert ds[name].attrs["long_name"]
    assert ds["u"].attrs["units"] == "U"
    assert ds["pk_xy"].attrs["units"] == "m U^2/R^2"
    np.testing.assert_allclose(ds["T"], ds["uu"] + ds["vv"] + ds["ww"])
    ax = profiles.plot("nu")
    assert ax.get_lines()
    fig = profiles.plot_profiles()
    assert len(fig.axes) == 3
    plt.close("all")


def test_no_samples_raises():
    with pytest.raises(RuntimeError, match="accumulate"):
        StripProfiles(10.0, 2).to_dataset()


@pytest.mark.parametrize(
    ("kwargs", "setting"),
    [
        ({"height": 0.0, "strips": 4}, "height"),
        ({"height": -5.0, "strips": 4}, "height"),
        ({"height": 10.0, "strips": 0}, "strips"),
        ({"height": 10.0, "strips": 2.5}, "strips"),
        ({"height": 10.0, "strips": [0.5]}, "strips"),
        ({"height": 10.0, "strips": [0.5, 0.2]}, "strips"),
        ({"height": 10.0, "strips": [1.5, 2.0]}, "strips"),
        ({"height": 10.0, "strips": 4, "radius": -1.0}, "radius"),
        ({"height": 10.0, "strips": 4, "beta": 1.5}, "beta"),
    ],
)
def test_bad_settings_name_the_setting(kwargs, setting):
    with pytest.raises(ValueError, match=setting):
        StripProfiles(**kwargs)


def test_bad_kernel_input():
    with pytest.raises(ValueError, match="radius"):
        disk_strip_weights([1.0], [0.0, 2.0], radius=-1.0)
    with pytest.raises(ValueError, match="edges"):
        disk_strip_weights([1.0], [2.0, 0.0])
    with pytest.raises(ValueError, match="length"):
        StripProfiles(10.0, 2).accumulate([0.0], [1.0], [0.0], [0.0], [0.0], length=0.0)
    with pytest.raises(ValueError, match="u has length"):
        StripProfiles(10.0, 2).accumulate([0.0], [1.0], [0.0, 1.0], [0.0], [0.0], length=5.0)


@settings(max_examples=200, deadline=None)
@given(nstrips=st.integers(1, 60), seed=st.integers(0, 2**32 - 1),
       kind=st.sampled_from(["equal", "uneven", "repeated"]))  # fmt: skip
def test_strip_below_is_the_binary_search(nstrips, seed, kind):
    # the strip a disk's lower edge falls in, from a guess for equal strips put right edge
    # by edge: the same as numpy's search for any sorted edges, on the edges themselves too
    from granflow.measure.strips import strip_below, strip_scale

    rng = np.random.default_rng(seed)
    height = rng.uniform(1.0, 100.0)
    if kind == "equal":
        edges = np.linspace(0.0, 1.0, nstrips + 1) * height
    else:
        edges = np.sort(rng.uniform(0.0, height, nstrips + 1))
        if kind == "repeated":
            edges[rng.integers(0, nstrips + 1, size=nstrips // 2 + 1)] = edges[0]
            edges = np.sort(edges)
    ys = np.concatenate([rng.uniform(-2.0, height + 2.0, 200), edges, np.nextafter(edges, -1e9),
                         np.nextafter(edges, 1e9)])  # fmt: skip
    scale = strip_scale(edges)
    for y in ys:
        want = max(int(np.searchsorted(edges, y, side="right")) - 1, 0)
        assert strip_below(edges, y, scale) == want
