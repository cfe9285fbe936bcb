"""Error bars of correlated time series (granflow.measure.blocking) on cases with known answers.

The reference is the AR(1) process ``x_t = phi x_{t-1} + eps_t`` (eps i.i.d. normal, variance
1), started in its stationary distribution. The variance of the mean of n samples is exactly

    var(mean) = s^2 / n^2 * sum_{k=-(n-1)}^{n-1} (n - |k|) phi^|k|,   s^2 = 1 / (1 - phi^2),

and its integrated autocorrelation time (1 + 2 sum rho) is (1 + phi) / (1 - phi): 1, 3, 19 and
199 samples for phi = 0, 0.5, 0.9, 0.99. Every test draws from fixed seeds, so it is
deterministic; the tolerances are set from the spread over seeds, stated where used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from granflow.measure.blocking import (
    MIN_BLOCKS,
    TimeSeries,
    block_error,
    integrated_autocorrelation_time,
    jackknife,
    least_squares_slope,
    strip_errors,
)

PROPS = settings(max_examples=40, deadline=None)


def ar1(rng, phi, n, shape=(), eps=None):
    """Stationary AR(1) series along the last axis (unit innovation variance)."""
    if eps is None:
        eps = rng.standard_normal((*shape, n))
    x0 = rng.standard_normal((*eps.shape[:-1], 1)) / math.sqrt(1.0 - phi * phi)
    return lfilter([1.0], [1.0, -phi], eps, axis=-1, zi=phi * x0)[0]


def exact_sem(phi, n):
    """Exact standard error of the mean of n stationary AR(1) samples."""
    k = np.arange(1, n)
    total = n + 2.0 * np.sum((n - k) * phi**k)
    return math.sqrt(total / (1.0 - phi * phi)) / n


# ----------------------------------------------------------------------------------------------
# blocking against the exact AR(1) error


# (phi, samples, seeds). Measured over these seeds, the ratio block error / exact error had
# mean 0.998, 0.985, 0.985, 0.978 and standard deviation 0.004, 0.020, 0.033, 0.034 (median
# chosen block 2, 64, 256, 2048 samples); the smallest and largest ratios were 0.92 and 1.09.
# The mean ratio's own standard error over 40 seeds is below 0.006, so the 5 % band on the
# mean holds the small (1-2 %) low bias blocking has at a finite number of blocks, not noise.
AR1_CASES = [(0.0, 2**16, 40), (0.5, 2**16, 40), (0.9, 2**18, 40), (0.99, 2**20, 40)]


@pytest.mark.parametrize(("phi", "n", "seeds"), AR1_CASES)
def test_block_error_of_ar1_matches_the_exact_error(phi, n, seeds):
    rng = np.random.default_rng(int(phi * 1000) + 1)
    exact = exact_sem(phi, n)
    ratios = []
    for _ in range(seeds):
        res = block_error(ar1(rng, phi, n))
        assert res.reliable
        assert res.n_blocks >= MIN_BLOCKS
        assert res.block * res.n_blocks <= n < res.block * (res.n_blocks + 1)
        ratios.append(res.error / exact)
    ratios = np.array(ratios)
    # every seed within 20 % of the exact error; the mean within 5 %, the spread below 6 %
    assert np.all(np.abs(ratios - 1.0) < 0.2), ratios
    assert abs(ratios.mean() - 1.0) < 0.05
    assert ratios.std() < 0.06


def test_iid_block_error_is_sigma_over_sqrt_n():
    """Independent samples: the first level is the textbook std / sqrt(n) exactly, and the
    chosen level agrees with sigma / sqrt(n) (sigma = 1 known) within 3 % (the estimate's
    own standard error is 1 / sqrt(2 (n_b - 1)), 0.4 % at 2^15 blocks)."""
    rng = np.random.default_rng(5)
    n = 2**16
    x = rng.standard_normal(n)
    res = block_error(x)
    assert res.level_errors[0] == pytest.approx(np.std(x, ddof=1) / math.sqrt(n), rel=1e-12)
    assert res.mean == pytest.approx(x.mean(), rel=1e-12)
    assert res.reliable
    assert res.error == pytest.approx(1.0 / math.sqrt(n), rel=0.03)


def test_block_error_table_follows_flyvbjerg_petersen():
    """Each level pairs the previous one's samples (an odd last one dropped) and its error
    estimate is that of independent block means, with error s / sqrt(2 (n_b - 1))."""
    rng = np.random.default_rng(9)
    x = ar1(rng, 0.7, 1000)
    res = block_error(x)
    level = x.copy()
    for j in range(len(res.block_sizes)):
        nb = level.shape[0]
        assert res.block_sizes[j] == 2**j
        assert res.level_blocks[j] == nb
        sem = np.std(level, ddof=1) / math.sqrt(nb)
        assert res.level_errors[j] == pytest.approx(sem, rel=1e-10)
        assert res.level_errors_err[j] == pytest.approx(sem / math.sqrt(2 * (nb - 1)), rel=1e-10)
        half = nb // 2
        level = 0.5 * (level[0 : 2 * half : 2] + level[1 : 2 * half : 2])
    assert res.level_blocks[-1] in (2, 3)
    assert res.error == res.level_errors[res.level]


def test_plateau_rule():
    """The chosen level is the first with >= 16 blocks whose rise from the level before is
    within its own error and whose blocks are >= 4 (g - 1) samples long."""
    rng = np.random.default_rng(2)
    for phi in (0.0, 0.6, 0.95):
        res = block_error(ar1(rng, phi, 2**15))
        s, d, m, nb = res.level_errors, res.level_errors_err, res.block_sizes, res.level_blocks
        g = (s / s[0]) ** 2
        ok = [
            j >= 1 and s[j] - s[j - 1] <= d[j] and m[j] >= 4.0 * (g[j] - 1.0) and nb[j] >= 16
            for j in range(len(s))
        ]
        assert res.level == ok.index(True)


def test_too_short_series_are_flagged():
    """phi = 0.99 (correlation time 199 samples) with 2000 samples: never a plateau over 20
    seeds (over 500 seeds none was reached at 2000 or 4000 samples); the error is then the
    largest estimate of the levels with >= 16 blocks."""
    rng = np.random.default_rng(13)
    for _ in range(20):
        res = block_error(ar1(rng, 0.99, 2000))
        assert not res.reliable
        usable = res.level_blocks >= MIN_BLOCKS
        assert res.error == np.max(res.level_errors[usable])
        assert res.error < exact_sem(0.99, 2000)  # it is too small, hence the flag
    one = block_error([1.5])
    assert not one.reliable and math.isnan(one.error) and one.mean == 1.5


def test_constant_series_has_zero_error():
    res = block_error(np.full(100, 0.25))
    assert res.error == 0.0 and res.reliable and res.mean == 0.25


# ----------------------------------------------------------------------------------------------
# weights: samples of unequal duration


def test_weighted_block_error_matches_monte_carlo():
    """Intervals of random, correlated durations w (log-normal AR(1)) carrying impulses a
    whose rate is correlated with them: the time average sum a / sum w over 400 replicas of
    2^13 intervals spreads by sigma_MC (known to 3.5 %); the blocking error of the ratio agrees
    with it within 20 % on average and within 35 % for 95 % of the replicas (measured: mean
    ratio 0.986, spread 9 %)."""
    rng = np.random.default_rng(21)
    reps, n = 400, 2**13
    eps = rng.standard_normal((2, reps, n))
    eps[1] = 0.6 * eps[0] + 0.8 * eps[1]
    rate = 2.0 + 0.5 * ar1(rng, 0.8, n, eps=eps[0])
    duration = np.exp(0.3 * ar1(rng, 0.9, n, eps=eps[1]) * math.sqrt(1 - 0.81))
    impulse = rate * duration
    averages = impulse.sum(axis=1) / duration.sum(axis=1)
    sigma_mc = np.std(averages, ddof=1)
    errors = np.array([block_error(rate[r], weights=duration[r]).error for r in range(reps)])
    assert abs(errors.mean() / sigma_mc - 1.0) < 0.2
    assert np.mean(np.abs(errors / sigma_mc - 1.0) < 0.35) > 0.95
    # the weighted mean, not the plain one
    r0 = block_error(rate[0], weights=duration[0])
    assert r0.mean == pytest.approx(averages[0], rel=1e-12)


def test_equal_weights_change_nothing_and_zero_weights_drop_samples():
    rng = np.random.default_rng(4)
    x = ar1(rng, 0.5, 3000)
    plain = block_error(x)
    equal = block_error(x, weights=np.full(3000, 0.37))
    assert equal.level == plain.level
    np.testing.assert_allclose(equal.level_errors, plain.level_errors, rtol=1e-12)
    # a sample of zero weight counts for nothing, even if its value is nan
    y = x.copy()
    w = np.ones_like(y)
    y[::7] = np.nan
    w[::7] = 0.0
    res = block_error(y, weights=w)
    assert res.mean == pytest.approx(np.nanmean(y), rel=1e-12)
    assert np.isfinite(res.error)
    with pytest.raises(ValueError, match="weights must be finite and >= 0"):
        block_error(x, weights=-np.ones(3000))
    with pytest.raises(ValueError, match="weights must have shape"):
        block_error(x, weights=np.ones(10))


# ----------------------------------------------------------------------------------------------
# invariances


@PROPS
@given(
    seed=st.integers(0, 2**32 - 1),
    phi=st.floats(0.0, 0.95),
    n=st.integers(2, 5000),
    c=st.floats(1e-3, 1e3) | st.floats(-1e3, -1e-3),
)
def test_scaling_multiplies_the_error_by_abs_c(seed, phi, n, c):
    x = ar1(np.random.default_rng(seed), phi, n)
    a, b = block_error(x), block_error(c * x)
    np.testing.assert_allclose(b.level_errors, abs(c) * a.level_errors, rtol=1e-12, atol=0)
    assert b.mean == pytest.approx(c * a.mean, rel=1e-12, abs=1e-12 * abs(c))
    # by a power of two every operation is exact: the same decision, the same numbers
    k = round(math.log2(abs(c)))
    p = block_error(2.0**k * x)
    assert (p.level, p.reliable) == (a.level, a.reliable)
    assert p.error == 2.0**k * a.error


@PROPS
@given(
    seed=st.integers(0, 2**32 - 1),
    phi=st.floats(0.0, 0.95),
    n=st.integers(2, 5000),
    shift=st.floats(-1e3, 1e3),
)
def test_shift_leaves_the_error_unchanged(seed, phi, n, shift):
    """Every level's estimate is unchanged to round-off (so the chosen level can differ only
    where a decision ties to round-off)."""
    x = ar1(np.random.default_rng(seed), phi, n)
    a, b = block_error(x), block_error(x + shift)
    # the shift enters only through round-off of sums of size about |shift| n
    tol = 1e-12 * n * (abs(shift) + np.max(np.abs(x))) / math.sqrt(n)
    np.testing.assert_allclose(b.level_errors, a.level_errors, rtol=0, atol=tol + 1e-300)
    assert b.mean == pytest.approx(a.mean + shift, abs=1e-12 * (abs(shift) + 1.0) * 10)


# ----------------------------------------------------------------------------------------------
# integrated autocorrelation time


def test_autocorrelation_time_of_ar1():
    """tau within 10 % of (1 + phi) / (1 - phi) on average over 8 seeds (the estimate's own
    spread is about sqrt(2 (2M + 1) / n) = 2-4 % here), and the error of the mean it implies
    within 10 % of the exact one."""
    rng = np.random.default_rng(17)
    for phi, n in ((0.0, 2**14), (0.5, 2**15), (0.9, 2**16), (0.99, 2**19)):
        taus, errs = [], []
        for _ in range(8):
            res = integrated_autocorrelation_time(ar1(rng, phi, n))
            assert res.reliable
            assert res.window >= 5.0 * res.tau
            taus.append(res.tau)
            errs.append(res.error)
        assert np.mean(taus) == pytest.approx((1 + phi) / (1 - phi), rel=0.1)
        assert np.mean(errs) == pytest.approx(exact_sem(phi, n), rel=0.1)
    assert not integrated_autocorrelation_time(ar1(rng, 0.99, 2000)).reliable


# ----------------------------------------------------------------------------------------------
# jackknife of derived quantities


def test_jackknife_of_a_ratio_matches_monte_carlo():
    """Two AR(1) series (phi = 0.9, innovations correlated 0.7) with means 2 and 1: the ratio
    of their means, and x / y^2 (the shape of f_xy = sigma_xy / gamma^2), over 300 replicas of
    2^14 samples. The jackknife error agrees with the replicas' spread (itself known to 4 %)
    within 20 % on average and within 35 % for 95 % of the replicas (measured: mean ratio
    0.96 and 1.03, spread 8-9 %); the parts' errors combined as if independent would be off
    by far more (checked, to show the correlation matters)."""
    rng = np.random.default_rng(31)
    reps, n, phi = 300, 2**14, 0.9
    eps = rng.standard_normal((2, reps, n))
    eps[1] = 0.7 * eps[0] + math.sqrt(1 - 0.49) * eps[1]
    x = 2.0 + 0.5 * ar1(rng, phi, n, eps=eps[0])
    y = 1.0 + 0.2 * ar1(rng, phi, n, eps=eps[1])
    for func in (lambda a, b: a / b, lambda a, b: a / b**2):
        values = func(x.mean(axis=1), y.mean(axis=1))
        sigma_mc = np.std(values, ddof=1)
        results = [jackknife(func, x[r], y[r]) for r in range(reps)]
        errors = np.array([res.error for res in results])
        assert all(res.reliable for res in results)
        assert abs(errors.mean() / sigma_mc - 1.0) < 0.2
        assert np.mean(np.abs(errors / sigma_mc - 1.0) < 0.35) > 0.95
        res = results[0]
        assert res.value == func(x[0].mean(), y[0].mean())
        value, error, bias = res
        assert (value, error, bias) == (res.value, res.error, res.bias)
    # propagating the parts' errors as if independent ignores their positive correlation: with
    # the replicas' own spreads of the two means it overstates the ratio's error 1.7-fold
    ex, ey = np.std(x.mean(axis=1), ddof=1), np.std(y.mean(axis=1), ddof=1)
    naive = 2.0 * math.hypot(ex / 2.0, ey / 1.0)
    assert naive > 1.4 * np.std(x.mean(axis=1) / y.mean(axis=1), ddof=1)


def test_jackknife_of_linear_functions_is_the_blocking_error():
    """For a linear function the block jackknife is exactly the blocking estimate at the same
    block length, covariance included; for mean^2 its bias is exactly the squared error."""
    rng = np.random.default_rng(8)
    n = 2**12
    x = ar1(rng, 0.8, n)
    y = 0.5 * x + ar1(rng, 0.3, n)
    for level in (3, 5, 7):
        m = 2**level
        res = jackknife(lambda a, b: 2.0 * a - 3.0 * b, x, y, block=m)
        direct = block_error(2.0 * x - 3.0 * y).level_errors[level]
        assert res.error == pytest.approx(direct, rel=1e-10)
        assert res.bias == pytest.approx(0.0, abs=1e-12)
        sq = jackknife(lambda a: a * a, x, block=m)
        assert sq.bias == pytest.approx(block_error(x).level_errors[level] ** 2, rel=1e-10)
        assert sq.n_blocks == n // m and sq.block == m


def test_jackknife_block_is_the_largest_chosen_one():
    rng = np.random.default_rng(12)
    n = 2**15
    slow, fast = ar1(rng, 0.97, n), ar1(rng, 0.2, n)
    res = jackknife(lambda a, b: a + b, slow, fast)
    assert res.block == max(block_error(slow).block, block_error(fast).block)
    assert res.block == block_error(slow).block > block_error(fast).block
    with pytest.raises(ValueError, match="same number of samples"):
        jackknife(lambda a, b: a + b, slow, fast[:-1])
    with pytest.raises(ValueError, match="needs >= 2"):
        jackknife(lambda a: a, fast, block=n)


def test_jackknife_of_a_shear_rate_over_strips():
    """The least-squares slope of a noisy linear profile (40 strips, i.i.d. noise sd 0.3 in
    each strip and sample): its exact error is sd / sqrt(n sum (y - ybar)^2); the jackknife
    over the strips' series (a 2-D input, one column per strip) gives it within 10 %, and a
    function that does not broadcast over replicates gives the same numbers."""
    rng = np.random.default_rng(40)
    n, k, sd = 4000, 40, 0.3
    y = np.linspace(0.5, 39.5, k)
    u = 0.02 * y + sd * rng.standard_normal((n, k))
    res = jackknife(lambda m: least_squares_slope(y, m), u)
    exact = sd / math.sqrt(n * np.sum((y - y.mean()) ** 2))
    assert res.value == pytest.approx(np.polyfit(y, u.mean(axis=0), 1)[0], rel=1e-10)
    assert res.error == pytest.approx(exact, rel=0.1)
    loop = jackknife(lambda m: float(np.polyfit(y, m, 1)[0]), u, block=res.block)
    assert loop.value == pytest.approx(res.value, rel=1e-10)
    assert loop.error == pytest.approx(res.error, rel=1e-8)


def test_jackknife_of_time_series_uses_their_ratio_of_sums():
    """A TimeSeries input enters as sum amount / sum weight in every replicate: for the
    identity the jackknife equals the blocking error of the ratio at that block length."""
    rng = np.random.default_rng(3)
    n = 2**12
    duration = rng.uniform(0.5, 1.5, n)
    impulse = (1.0 + 0.3 * ar1(rng, 0.6, n)) * duration
    wall = TimeSeries()
    for a, w in zip(impulse, duration, strict=True):
        wall.append(a, w)
    res = jackknife(lambda m: m, wall, block=64)
    assert res.value == pytest.approx(impulse.sum() / duration.sum(), rel=1e-12)
    ratio = block_error(impulse / duration, weights=duration)
    # to first order in the fluctuations of the weights (the ratio estimator's linearisation)
    assert res.error == pytest.approx(ratio.level_errors[6], rel=0.02)


# ----------------------------------------------------------------------------------------------
# the container


def _filled(rng, n, columns=None, per_column=False):
    ts = TimeSeries(columns, per_column_weight=per_column, capacity=3)
    shape = () if columns is None else (columns,)
    for _ in range(n):
        w = rng.uniform(0.0, 2.0, shape if per_column else ())
        ts.append(rng.standard_normal(shape) * (1.0 + w), w if per_column else float(w))
    return ts


@pytest.mark.parametrize(("columns", "per_column"), [(None, False), (5, False), (5, True)])
def test_time_series_round_trip_and_merge(tmp_path, columns, per_column):
    rng = np.random.default_rng(6)
    whole = _filled(rng, 1000, columns, per_column)
    arrays = whole.to_arrays()
    np.savez(tmp_path / "series.npz", **arrays)
    with np.load(tmp_path / "series.npz", allow_pickle=False) as stored:
        back = TimeSeries.from_arrays(stored)
    assert (back.columns, back.per_column_weight) == (columns, per_column)
    np.testing.assert_array_equal(back.amount, whole.amount)
    np.testing.assert_array_equal(back.weight, whole.weight)
    # the two halves of a resumed run, joined, are the whole
    first = TimeSeries.from_arrays({k: v[:377] for k, v in arrays.items()})
    second = TimeSeries.from_arrays({k: v[377:] for k, v in arrays.items()})
    joined = first.extend(second)
    assert len(joined) == 1000
    np.testing.assert_array_equal(joined.amount, whole.amount)
    np.testing.assert_array_equal(joined.weight, whole.weight)
    np.testing.assert_array_equal(joined.mean(), whole.mean())
    ej, ew = joined.error(), whole.error()
    np.testing.assert_array_equal(ej.error, ew.error)
    np.testing.assert_array_equal(ej.level, ew.level)
    # appending after a restore goes on growing
    back.append(np.ones(columns) if columns else 1.0, np.ones(columns) if per_column else 1.0)
    assert len(back) == 1001
    assert whole.amount.flags.writeable is False


def test_time_series_mean_and_values():
    ts = TimeSeries()
    ts.append(3.0, 2.0).append(1.0, 0.0).append(5.0, 2.0)
    assert ts.mean() == pytest.approx(9.0 / 4.0)
    np.testing.assert_array_equal(ts.values, [1.5, np.nan, 2.5])
    strips = TimeSeries(3, per_column_weight=True)
    strips.append([1.0, 0.0, 4.0], [1.0, 0.0, 2.0]).append([3.0, 0.0, 0.0], [1.0, 0.0, 2.0])
    mean = strips.mean()
    assert mean[0] == 2.0 and math.isnan(mean[1]) and mean[2] == 1.0
    err = strips.error()
    assert math.isnan(err.error[1]) and not err.reliable[1]


def test_time_series_refuses_bad_input():
    with pytest.raises(ValueError, match="columns must be None or an integer >= 1"):
        TimeSeries(0)
    with pytest.raises(ValueError, match="per_column_weight needs columns"):
        TimeSeries(per_column_weight=True)
    ts = TimeSeries(2)
    with pytest.raises(ValueError, match=r"amount must have shape \(2,\)"):
        ts.append([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="weight must be finite and >= 0"):
        ts.append([1.0, 2.0], -1.0)
    with pytest.raises(ValueError, match="cannot join series of different shapes"):
        ts.extend(TimeSeries(3))
    with pytest.raises(ValueError, match="lacks the array 'weight'"):
        TimeSeries.from_arrays({"amount": np.zeros(3)})
    assert len(ts) == 0


@PROPS
@given(split=st.integers(0, 300), seed=st.integers(0, 2**32 - 1))
def test_merge_at_any_split_equals_the_whole(split, seed):
    rng = np.random.default_rng(seed)
    whole = _filled(rng, 300, 4, True)
    arrays = whole.to_arrays()
    head = TimeSeries.from_arrays({k: v[:split] for k, v in arrays.items()})
    tail = TimeSeries.from_arrays({k: v[split:] for k, v in arrays.items()})
    joined = head.extend(tail)
    np.testing.assert_array_equal(joined.amount, whole.amount)
    np.testing.assert_array_equal(joined.weight, whole.weight)


# ----------------------------------------------------------------------------------------------
# profiles


def test_strip_errors_block_each_column():
    """Columns of different correlation times and per-column weights: each column's result is
    block_error of that column alone; a column that never has weight gives nan, flagged."""
    rng = np.random.default_rng(19)
    n = 2**13
    values = np.stack([ar1(rng, phi, n) for phi in (0.0, 0.5, 0.9, 0.0)], axis=1)
    weights = rng.uniform(0.5, 1.5, values.shape)
    weights[:, 3] = 0.0
    res = strip_errors(values, weights)
    for k in range(3):
        one = block_error(values[:, k], weights[:, k])
        assert res.error[k] == pytest.approx(one.error, rel=1e-12)
        assert res.level[k] == one.level
        assert res.reliable[k] == one.reliable
        assert res.mean[k] == pytest.approx(one.mean, rel=1e-12)
    assert math.isnan(res.error[3]) and not res.reliable[3]
    assert res.level_errors.shape == (len(res.block_sizes), 4)
    # the slower column gets the longer block
    assert res.block[2] > res.block[1] > res.block[0]
    with pytest.raises(ValueError, match=r"2-D array \(samples, columns\)"):
        strip_errors(values[:, 0])


def test_least_squares_slope_is_polyfit():
    rng = np.random.default_rng(1)
    y = np.sort(rng.uniform(0, 10, 7))
    u = rng.standard_normal((5, 7))
    np.testing.assert_allclose(
        least_squares_slope(y, u), [np.polyfit(y, row, 1)[0] for row in u], rtol=1e-10
    )
