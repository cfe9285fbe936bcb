"""Pair correlations P(|y - y0|), P(|x - x0|) (section 6, figures 16 and 17) and g(r)."""

import math
import time

import freud
import matplotlib
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow.measure import PairCorrelation, RadialDistribution

matplotlib.use("Agg")


def batch_mean_and_error(samples):
    samples = np.asarray(samples)
    return samples.mean(axis=0), samples.std(axis=0, ddof=1) / math.sqrt(len(samples))


def _brute_force_pair_counts(x, y, length, height, bins, r_max, test_hw, layer_hw):
    """The counts of P(|y - y0|) and P(|x - x0|) by their definition, pair by pair."""
    dr = r_max / bins
    counts_y = np.zeros(bins, dtype=np.int64)
    counts_x = np.zeros(bins, dtype=np.int64)
    for i in range(x.size):
        if not abs(y[i] - 0.5 * height) < test_hw:
            continue
        for j in range(x.size):
            if j == i:
                continue
            dy = abs(y[j] - y[i])
            if dy < r_max:
                counts_y[min(int(dy / dr), bins - 1)] += 1
            if dy < layer_hw:
                dx = x[j] - x[i]
                if abs(dx) > 0.5 * length:
                    dx -= length * np.round(dx / length)
                if abs(dx) < r_max:
                    counts_x[min(int(abs(dx) / dr), bins - 1)] += 1
    return counts_y, counts_x


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 120), seed=st.integers(0, 2**32 - 1), bins=st.integers(1, 60),
       grid=st.booleans())  # fmt: skip
def test_pair_counts_are_those_of_their_definition(n, seed, bins, grid):
    # heights on a grid of quarter bins put many separations on bin edges and many disks at
    # equal heights, where a count by runs of the height order could go wrong
    rng = np.random.default_rng(seed)
    length, height, r_max = 24.0, 30.0, 10.0
    x = rng.uniform(0.0, length, n)
    y = rng.uniform(1.0, height - 1.0, n)
    if grid:
        step = 0.25 * r_max / bins
        y = np.clip(np.round(y / step) * step, 1.0, height - 1.0)
    pc = PairCorrelation(bins, r_max, test_halfwidth=6.0, layer_halfwidth=2.0)
    pc.accumulate(x, y, length, height)
    counts_y, counts_x = _brute_force_pair_counts(x, y, length, height, bins, r_max, 6.0, 2.0)
    np.testing.assert_array_equal(pc._counts_y, counts_y)
    np.testing.assert_array_equal(pc._counts_x, counts_x)


def test_poisson_gas_gives_the_number_density_even_where_the_walls_cut():
    # A Poisson process of centres (intensity n, overlaps allowed) over the band
    # R <= y <= H - R the centres can reach: seen from any one disk the others have density
    # n exactly, at every separation. (A fixed number N of disks would give (N - 1)/N n.)
    # H = 8: separations beyond 1R reach a wall for some test particles, the layer
    # |y - y0| < 2R is cut for y0 < 3 or y0 > 5, and nothing lies beyond H/2 + 2R - R = 5.
    rng = np.random.default_rng(1985)
    length, height, radius, n_density = 40.0, 8.0, 1.0, 0.3
    mean_count = n_density * length * (height - 2.0 * radius)
    bins, r_max = 32, 8.0
    batches = []
    for _ in range(20):
        pc = PairCorrelation(bins, r_max, radius=radius)
        for _ in range(30):
            n = rng.poisson(mean_count)
            x = rng.uniform(0.0, length, n)
            y = rng.uniform(radius, height - radius, n)
            pc.accumulate(x, y, length, height)
        batches.append((pc.P_y, pc.P_x))
    reachable = pc.bin_edges[1:] <= 5.0
    assert np.all(np.isnan(pc.P_y[~reachable]))
    mean_y, err_y = batch_mean_and_error([b[0][reachable] for b in batches])
    mean_x, err_x = batch_mean_and_error([b[1] for b in batches])
    assert np.all(np.abs(mean_y - n_density) < 5.0 * err_y)
    assert np.all(np.abs(mean_x - n_density) < 5.0 * err_x)
    # the errors are small enough for this to mean something: 1-2% of n in a typical bin
    # (the pair counts are correlated, so a little above the Poisson 0.8%); the outermost
    # reachable bin is seen only by test particles within R/4 of the test band's edge
    assert np.median(err_y) < 0.02 * n_density
    assert np.median(err_x) < 0.02 * n_density
    assert err_y.max() < 0.05 * n_density


def test_poisson_gas_number_density_reference():
    rng = np.random.default_rng(4)
    length, height, n = 50.0, 30.0, 20000
    x = rng.uniform(0.0, length, n)
    y = rng.uniform(1.0, height - 1.0, n)
    pc = PairCorrelation(20, 10.0).accumulate(x, y, length, height)
    n_true = n / (length * (height - 2.0))
    n_test = ((y > height / 2 - 2.0) & (y < height / 2 + 2.0)).sum()
    assert pc.number_density == n_test / (length * 4.0)
    assert abs(pc.number_density - n_true) < 5.0 * math.sqrt(n_test) / (length * 4.0)
    # no wall within reach: P_y is the plain normalisation, counts / (N_test 2 L dr)
    dr = 10.0 / 20
    np.testing.assert_allclose(pc.P_y, pc.to_dataset()["counts_y"] / (n_test * 2 * length * dr))
    np.testing.assert_allclose(pc.P_x, pc.to_dataset()["counts_x"] / (n_test * 2 * 4.0 * dr))


def square_lattice(a, n_columns, n_rows_each_side, y_mid):
    ix, iy = np.meshgrid(np.arange(n_columns), np.arange(-n_rows_each_side, n_rows_each_side + 1))
    return (a * ix + 0.5 * a).ravel(), (y_mid + a * iy).ravel()


def test_square_lattice_peaks_at_multiples_of_the_spacing():
    # spacing a = 2.45 > 2R: only the mid-plane row holds test particles, and only that row
    # lies within |y - y0| < 2R. Bins of width 0.3 keep every k a well inside a bin.
    a, n_columns, height = 2.45, 16, 30.0
    length = n_columns * a
    x, y = square_lattice(a, n_columns, 5, height / 2)
    bins, r_max = 33, 9.9
    dr = r_max / bins
    pc = PairCorrelation(bins, r_max).accumulate(x, y, length, height)
    peaks = [int(k * a / dr) for k in range(1, 5)]
    assert peaks == [8, 16, 24, 32]

    expected_y = np.zeros(bins)
    expected_y[0] = (n_columns - 1) / (2 * length)  # the rest of the test particle's own row
    expected_y[peaks] = 1.0 / a  # two full rows, 2 L / a disks, over 2 L
    np.testing.assert_allclose(pc.P_y * dr, expected_y, rtol=1e-12, atol=1e-15)

    expected_x = np.zeros(bins)
    expected_x[peaks] = 1.0 / 4.0  # two neighbours at |dx| = k a over 2 (2 (2R))
    np.testing.assert_allclose(pc.P_x * dr, expected_x, rtol=1e-12, atol=1e-15)
    assert pc.number_density == pytest.approx(1.0 / (a * 4.0), rel=1e-12)


def test_pair_dataset_and_plot():
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 40, 2000), rng.uniform(1, 29, 2000)
    pc = PairCorrelation(20, 8.0).accumulate(x, y, 40.0, 30.0)
    ds = pc.to_dataset()
    for name in list(ds.data_vars) + list(ds.coords):
        assert ds[name].attrs["units"] and ds[name].attrs["long_name"]
    assert ds["P_y"].attrs["units"] == "1/R^2"
    assert pc.plot("y").get_lines()
    assert pc.plot("x").get_lines()
    plt.close("all")


def test_pair_correlation_needs_walls():
    pc = PairCorrelation(10, 5.0)
    with pytest.raises(ValueError, match="mid-plane"):
        pc.accumulate([1.0, 2.0], [5.0, 6.0], 20.0, 10.0, periodic_y=True)


# ------------------------------------------------------------------ g(r) against freud


def random_sequential_disks(n, lx, ly, radius, rng):
    """Non-overlapping disks placed one by one at random (periodic box)."""
    x = np.empty(n)
    y = np.empty(n)
    placed = 0
    while placed < n:
        cx, cy = rng.uniform(0.0, lx), rng.uniform(0.0, ly)
        dx = x[:placed] - cx
        dy = y[:placed] - cy
        dx -= lx * np.round(dx / lx)
        dy -= ly * np.round(dy / ly)
        if np.all(dx * dx + dy * dy >= 4.0 * radius**2):
            x[placed], y[placed] = cx, cy
            placed += 1
    return x, y


@pytest.mark.parametrize("mode", ["exact", "finite_size"])
def test_box_rdf_agrees_with_freud(mode):
    rng = np.random.default_rng(17)
    n, lx, ly = 2000, 350.0, 360.0  # nu = 0.05
    x, y = random_sequential_disks(n, lx, ly, 1.0, rng)
    # positions exactly representable in float32, the precision freud works in
    x = x.astype(np.float32).astype(np.float64)
    y = y.astype(np.float32).astype(np.float64)
    bins, r_max = 50, 25.0
    ours = RadialDistribution(bins, r_max, normalization_mode=mode).compute(x, y, lx, ly)

    box = freud.box.Box(lx, ly)
    points = np.zeros((n, 3), dtype=np.float32)
    points[:, 0] = x - 0.5 * lx
    points[:, 1] = y - 0.5 * ly
    theirs = freud.density.RDF(bins, r_max, normalization_mode=mode).compute((box, points))

    np.testing.assert_allclose(ours.bin_edges, theirs.bin_edges, rtol=1e-6)
    np.testing.assert_array_equal(ours.bin_counts, theirs.bin_counts)
    np.testing.assert_allclose(ours.rdf, theirs.rdf, rtol=1e-5, atol=1e-7)
    # the exclusion: no centre within 2R of another
    assert np.all(ours.rdf[ours.bin_edges[1:] <= 2.0] == 0.0)


def test_box_rdf_of_a_poisson_gas_tends_to_one():
    rng = np.random.default_rng(21)
    n, lx, ly = 5000, 100.0, 100.0
    rdf = RadialDistribution(20, 20.0, r_min=2.0, normalization_mode="finite_size")
    for _ in range(5):
        rdf.accumulate(rng.uniform(0, lx, n), rng.uniform(0, ly, n), lx, ly)
    # ordered pairs per bin ~ 5 N (N-1) pi (r1^2 - r0^2) / A; relative error 1/sqrt(count/2)
    shell = np.pi * np.diff(rdf.bin_edges**2)
    expected_counts = 5 * n * (n - 1) * shell / (lx * ly)
    assert np.all(np.abs(rdf.rdf - 1.0) < 5.0 * np.sqrt(2.0 / expected_counts))
    assert rdf.to_dataset()["g"].attrs["units"] == "1"


def test_measurements_are_fast_at_ten_thousand_disks():
    rng = np.random.default_rng(6)
    n, length, height = 10_000, 200.0, 160.0  # nu ~ 0.98 with overlaps; many pairs
    x, y = rng.uniform(0, length, n), rng.uniform(1, height - 1, n)
    pc = PairCorrelation(100, 20.0)
    rdf = RadialDistribution(100, 20.0)
    pc.accumulate(x, y, length, height)  # compiled kernels are cached on disk
    rdf.accumulate(x, y, length, height)
    start = time.perf_counter()
    pc.accumulate(x, y, length, height)
    rdf.accumulate(x, y, length, height)
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize(
    ("factory", "setting"),
    [
        (lambda: PairCorrelation(0, 5.0), "bins"),
        (lambda: PairCorrelation(10, 0.0), "r_max"),
        (lambda: PairCorrelation(10, -1.0), "r_max"),
        (lambda: PairCorrelation(10, 5.0, radius=-1.0), "radius"),
        (lambda: PairCorrelation(10, 5.0, test_halfwidth=0.0), "test_halfwidth"),
        (lambda: RadialDistribution(0, 5.0), "bins"),
        (lambda: RadialDistribution(10, 0.0), "r_max"),
        (lambda: RadialDistribution(10, 5.0, r_min=5.0), "r_min"),
        (lambda: RadialDistribution(10, 5.0, r_min=-1.0), "r_min"),
        (lambda: RadialDistribution(10, 5.0, normalization_mode="none"), "normalization_mode"),
        (lambda: PairCorrelation(10, 15.0).accumulate([0.0], [5.0], 20.0, 10.0), "r_max"),
        (lambda: RadialDistribution(10, 15.0).accumulate([0.0], [5.0], 20.0, 40.0), "r_max"),
    ],
)
def test_bad_pair_settings(factory, setting):
    with pytest.raises(ValueError, match=setting):
        factory()
