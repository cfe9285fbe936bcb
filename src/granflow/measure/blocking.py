r"""Error bars of time averages from correlated samples: blocking, autocorrelation, jackknife.

Successive samples of a flow are correlated (over times up to many collisions per disk in a
dense flow), so the naive standard error ``std / sqrt(n)`` of their mean is too small. This
module estimates the standard error of the mean of such a series and propagates it through
the ratios and products that make up the reported scalars (f_xy = sigma_xy / gamma^2, the
friction sigma_xy / sigma_yy, S = 2 |gamma| / sqrt(T), ...).

Averages here are ratios of sums: a series is a sequence of samples ``(a_s, w_s)``, an
*amount* and a *weight*, and its average is ``sum a / sum w``. A wall stress is the impulse
per interval over the interval's duration; a strip's mean velocity is its momentum over its
mass; a plain time series sampled at equal intervals has ``w_s = 1`` and ``a_s = x_s``.

- :func:`block_error`: the Flyvbjerg & Petersen (1989) blocking estimate of the standard
  error of the mean, the block length chosen from the data (rule in its docstring);
  :func:`strip_errors` does the same for every column of a profile at once.
- :func:`integrated_autocorrelation_time`: Sokal's windowed estimate, as a cross-check.
- :func:`jackknife`: error and bias of a nonlinear function of several averages, from
  leave-one-block-out replicates over blocks as long as blocking found necessary.
- :class:`TimeSeries`: the container a run appends to at each sampling interval, cheap to
  append, stored as plain arrays (``to_arrays`` / ``from_arrays``) and extended after a resume.

References: H. Flyvbjerg & H. G. Petersen, J. Chem. Phys. 91, 461 (1989); A. D. Sokal,
"Monte Carlo methods in statistical mechanics" (Cargese lectures, 1996), section 3;
W. G. Cochran, "Sampling techniques" (3rd ed., 1977), ch. 6 (the ratio estimator);
H. R. Kuensch, Ann. Statist. 17, 1217 (1989) (the jackknife over blocks of a stationary series).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MIN_BLOCKS",
    "PLATEAU_BLOCK_FACTOR",
    "AutocorrelationTime",
    "BlockingResult",
    "JackknifeResult",
    "TimeSeries",
    "block_error",
    "integrated_autocorrelation_time",
    "jackknife",
    "least_squares_slope",
    "strip_errors",
]

#: Fewest blocks a level must have for its estimate to be trusted as the plateau: with ``n_b``
#: blocks the estimate itself is uncertain by about ``1 / sqrt(2 (n_b - 1))`` (18 % at 16).
MIN_BLOCKS = 16
#: A plateau level's block length ``m`` must be at least this many times ``g - 1``, where
#: ``g = (s_m / s_1)^2`` is the statistical inefficiency that level implies (see block_error).
PLATEAU_BLOCK_FACTOR = 4.0


# ----------------------------------------------------------------------------------------------
# blocking


@dataclass(frozen=True)
class BlockingResult:
    """Standard error of a mean by blocking (:func:`block_error`, :func:`strip_errors`).

    For one series every field is a scalar; for the columns of a profile
    (:func:`strip_errors`) ``mean``, ``error``, ``block``, ``n_blocks``, ``level`` and
    ``reliable`` have one value per column.

    Attributes
    ----------
    mean : the average ``sum a / sum w`` over all samples.
    error : its standard error, the estimate at the chosen level.
    block : samples per block at the chosen level (``2**level``).
    n_blocks : number of blocks at that level.
    level : the chosen level (0: the samples themselves).
    reliable : False when no plateau was found (too few samples for the correlation time):
        ``error`` is then the largest estimate of the levels with at least
        :data:`MIN_BLOCKS` blocks and is likely too small.
    block_sizes, level_blocks : ``(L,)`` block length and number of blocks of every level.
    level_errors, level_errors_err : ``(L,)`` (or ``(L, columns)``) estimate of the
        standard error at every level and the standard error of that estimate.
    """

    mean: float | np.ndarray
    error: float | np.ndarray
    block: int | np.ndarray
    n_blocks: int | np.ndarray
    level: int | np.ndarray
    reliable: bool | np.ndarray
    block_sizes: np.ndarray
    level_blocks: np.ndarray
    level_errors: np.ndarray
    level_errors_err: np.ndarray


def _as_sums(name, x, weights, ndim):
    """``(amount, weight)`` as float64 arrays of shape (n, k) from values and weights."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != ndim:
        what = "a 1-D array (samples,)" if ndim == 1 else "a 2-D array (samples, columns)"
        raise ValueError(f"{name} must be {what}, got shape {x.shape}")
    x2 = x.reshape(x.shape[0], -1)
    if weights is None:
        return x2, np.ones((x2.shape[0], 1))
    w = np.asarray(weights, dtype=np.float64)
    if w.shape not in (x.shape[:1], x.shape):
        raise ValueError(
            f"weights must have shape {x.shape[:1]} (one per sample) or {x.shape}, got {w.shape}"
        )
    if not np.all(np.isfinite(w)) or np.any(w < 0.0):
        raise ValueError("weights must be finite and >= 0 (durations or masses of the samples)")
    w2 = w.reshape(w.shape[0], -1)
    # a sample of zero weight adds nothing, whatever its value (it may be nan)
    return np.where(w2 > 0.0, x2 * w2, 0.0), w2


def _level_table(amount, weight):
    """Blocking levels of the sums ``(amount, weight)``, shapes (n, k) and (n, k or 1).

    At level ``j`` consecutive pairs of level ``j - 1`` are merged (their amounts and weights
    added; an odd last one is dropped, as by Flyvbjerg & Petersen), giving ``n_j`` blocks
    ``(A_b, W_b)``. With ``R = sum A / sum W`` the level's mean and
    ``z_b = (A_b - R W_b) / mean(W)`` the linearised deviations of the ratio estimator
    (Cochran 1977, ch. 6), the squared standard error of ``R`` is
    ``sum z_b^2 / (n_j (n_j - 1))``; for unit weights ``z_b`` is a block mean minus the mean
    and this is Flyvbjerg & Petersen's ``c_0 / (n - 1)``. Its own standard error is the
    estimate times ``1 / sqrt(2 (n_j - 1))`` (theirs too, for Gaussian block means).
    """
    sizes, counts, errs = [], [], []
    size = 1
    shared = weight.shape[1] == 1 and bool(np.all(weight == weight[0]))
    with np.errstate(invalid="ignore", divide="ignore"):
        while amount.shape[0] >= 2:
            n = amount.shape[0]
            if shared:
                # equal weights (every block the same): z_b is a block mean minus the mean
                dev = amount - amount.mean(axis=0)
                sq = np.einsum("ij,ij->j", dev, dev) / (weight[0, 0] * weight[0, 0])
            else:
                ratio = amount.sum(axis=0) / weight.sum(axis=0)
                z = (amount - ratio * weight) / weight.mean(axis=0)
                sq = np.einsum("ij,ij->j", z, z)
            errs.append(np.sqrt(sq / (n * (n - 1.0))))
            sizes.append(size)
            counts.append(n)
            half = n // 2
            amount = amount[0 : 2 * half : 2] + amount[1 : 2 * half : 2]
            weight = weight[0 : 2 * half : 2] + weight[1 : 2 * half : 2]
            size *= 2
    err = np.array(errs).reshape(len(errs), -1)
    counts = np.array(counts, dtype=np.int64)
    err_err = err / np.sqrt(2.0 * (counts[:, None] - 1.0))
    return np.array(sizes, dtype=np.int64), counts, err, err_err


def _choose_level(sizes, counts, err, err_err):
    """The plateau level of every column (rule in :func:`block_error`) and whether found."""
    with np.errstate(invalid="ignore", divide="ignore"):
        base = err[:1]
        inefficiency = np.where(base > 0.0, (err / base) ** 2, 1.0)
    rise_ok = np.zeros_like(err, dtype=bool)
    rise_ok[1:] = err[1:] - err[:-1] <= err_err[1:]
    long_enough = sizes[:, None] >= PLATEAU_BLOCK_FACTOR * (inefficiency - 1.0)
    enough_blocks = (counts >= MIN_BLOCKS)[:, None]
    plateau = rise_ok & long_enough & enough_blocks
    found = plateau.any(axis=0)
    first = np.argmax(plateau, axis=0)
    # no plateau: the largest estimate of the levels with enough blocks (the first level
    # if none has), flagged
    usable = counts >= min(MIN_BLOCKS, int(counts[0]))
    masked = np.where(usable[:, None] & np.isfinite(err), err, -np.inf)
    largest = np.argmax(masked, axis=0)
    level = np.where(found, first, largest)
    return level, found


def _blocking(amount, weight, mean):
    n, ncol = amount.shape
    if n < 2:
        # no spread to measure: nan, flagged
        zero = np.zeros(ncol, dtype=np.int64)
        none = np.zeros(0, dtype=np.int64)
        empty = np.zeros((0, ncol))
        table = (none, none, empty, empty)
        return mean, np.full(ncol, np.nan), zero + 1, zero + n, zero, zero > 0, table
    sizes, counts, err, err_err = _level_table(amount, weight)
    level, found = _choose_level(sizes, counts, err, err_err)
    cols = np.arange(ncol)
    error = err[level, cols]
    reliable = found & np.isfinite(error)
    return mean, error, sizes[level], counts[level], level, reliable, (sizes, counts, err, err_err)


def _result(parts, scalar):
    mean, error, block, nblocks, level, reliable, (sizes, counts, err, err_err) = parts
    if scalar:
        return BlockingResult(
            mean=float(mean[0]),
            error=float(error[0]),
            block=int(block[0]),
            n_blocks=int(nblocks[0]),
            level=int(level[0]),
            reliable=bool(reliable[0]),
            block_sizes=sizes,
            level_blocks=counts,
            level_errors=err[:, 0],
            level_errors_err=err_err[:, 0],
        )
    return BlockingResult(mean, error, block, nblocks, level, reliable, sizes, counts, err, err_err)


def _mean_of_sums(amount, weight):
    with np.errstate(invalid="ignore", divide="ignore"):
        return amount.sum(axis=0) / weight.sum(axis=0)


def _block_sums(amount, weight, scalar):
    mean = _mean_of_sums(amount, weight)
    return _result(_blocking(amount, weight, mean), scalar)


def block_error(x, weights=None) -> BlockingResult:
    r"""Standard error of the mean of a correlated series by blocking (Flyvbjerg & Petersen).

    Parameters
    ----------
    x : array_like, shape (n,)
        One value per sample, in time order.
    weights : array_like, shape (n,), optional
        Duration (or any non-negative weight) of each sample; the mean is then the weighted
        mean ``sum w x / sum w``, i.e. a ratio of sums, and the error is that of the ratio
        estimator (the weights may fluctuate and be correlated with ``x``). None: equal
        weights.

    Returns
    -------
    BlockingResult
        ``mean``, ``error``, the chosen ``block`` length and ``n_blocks``, ``reliable``, and
        the table of every level.

    Notes
    -----
    Consecutive samples are averaged in pairs, level after level (block length
    ``m = 2^j``), and at each level the squared standard error of the mean is estimated as if
    the blocks were independent, ``s_j^2 = sum_b z_b^2 / (n_j (n_j - 1))`` (see
    :func:`_level_table`), with its own standard error ``d_j = s_j / sqrt(2 (n_j - 1))``.
    For blocks shorter than the correlation time ``s_j`` rises with ``j``; once blocks are
    nearly independent it stays constant within ``d_j``, which grows as blocks get fewer.

    The level is chosen by this rule: the first level ``j >= 1`` such that

    1. the estimate has stopped rising: ``s_j - s_{j-1} <= d_j`` (the rise from the previous
       level is within this level's own error);
    2. its blocks are long compared with the correlation they imply:
       ``m_j >= 4 (g_j - 1)``, where ``g_j = (s_j / s_0)^2`` is the statistical inefficiency
       (``1 + 2 sum_k rho_k`` at the plateau). For exponentially decaying correlations the
       variance of block means of length ``m`` falls short of its limit by about
       ``(g - 1) / (2 m)``, so this bounds the bias to about 6 % in the error, and it rejects
       a flat stretch that noise makes out of a still rising curve;
    3. it has at least :data:`MIN_BLOCKS` (16) blocks.

    Its estimate ``s_j`` is returned. If no level qualifies the series is too short for its
    correlation time: the largest estimate among the levels with at least 16 blocks is
    returned and ``reliable`` is False.

    On synthetic AR(1) series with correlation times ``g`` of 1 to 199 samples this rule gave
    0.98-1.0 times the exact standard error on average, with a spread of 0.4-3.4 % over
    seeds, for series of 2^16-2^20 samples (tests/test_blocking.py); for 2^13-2^17 samples
    0.96-0.98 and up to 11 %. Short series are flagged: at ``g = 199`` all of 500 series of
    20 ``g`` and 88 % of those of 80 ``g``; at ``g = 19``, 40 % of those of 105 ``g`` and
    1 % of those of 420 ``g``.
    """
    amount, weight = _as_sums("x", x, weights, 1)
    return _block_sums(amount, weight, scalar=True)


def strip_errors(values, weights=None) -> BlockingResult:
    """Standard error of each column's mean (each strip of a profile), blocked column by column.

    ``values`` has shape (samples, columns), one row per sample; ``weights`` shape (samples,)
    (a duration per sample) or (samples, columns) (e.g. the mass in each strip at each sample,
    for a mass-weighted mean). A column without weight gives nan. Each column is blocked and
    its level chosen as by :func:`block_error`; the fields of the result are arrays over the
    columns. All columns are blocked together in one pass over the data.
    """
    amount, weight = _as_sums("values", values, weights, 2)
    return _block_sums(amount, weight, scalar=False)


# ----------------------------------------------------------------------------------------------
# autocorrelation time


@dataclass(frozen=True)
class AutocorrelationTime:
    """Integrated autocorrelation time of a series (:func:`integrated_autocorrelation_time`).

    ``tau`` in samples, with the convention ``tau = 1 + 2 sum_{t>=1} rho(t)`` (so that the
    squared standard error of the mean is ``var(x) tau / n``; 1 for independent samples;
    Sokal's ``tau_int`` is half of it); ``window`` the summation window M; ``error`` the
    standard error of the mean it implies; ``reliable`` False when the series is shorter than
    50 tau, or no window was self-consistent.
    """

    tau: float
    window: int
    error: float
    n: int
    reliable: bool


def integrated_autocorrelation_time(x, c=5.0) -> AutocorrelationTime:
    r"""Sokal's estimate of the integrated autocorrelation time with an automatic window.

    The normalised autocorrelation ``rho(t)`` is estimated by FFT (about the sample mean,
    divided by n at every lag, which keeps its variance low at long lags), and
    ``tau(M) = 1 + 2 sum_{t=1}^{M} rho(t)``. The window is the smallest M with
    ``M >= c tau(M)`` (Sokal 1996, section 3; ``c = 5`` as in emcee's autocorrelation
    estimate, i.e. about 10 of Sokal's ``tau_int``): long enough that the neglected tail
    is small for an exponential decay (``exp(-2c)``), short enough that the noise of
    ``rho`` at long lags does not swamp the sum. The variance of the estimate is about
    ``2 (2M + 1) / n`` times ``tau^2`` (Sokal's eq. 3.19).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be a 1-D array (one value per sample), got shape {x.shape}")
    c = float(c)
    if not np.isfinite(c) or c <= 0.0:
        raise ValueError(f"c (window factor) must be a finite number > 0, got {c!r}")
    n = x.shape[0]
    if n < 2 or not np.all(np.isfinite(x)):
        return AutocorrelationTime(np.nan, 0, np.nan, n, False)
    dx = x - x.mean()
    nfft = 1 << int(2 * n - 1).bit_length()
    spec = np.fft.rfft(dx, nfft)
    acov = np.fft.irfft(spec * np.conj(spec), nfft)[:n] / n
    if acov[0] <= 0.0:
        return AutocorrelationTime(1.0, 0, 0.0, n, True)
    rho = acov / acov[0]
    taus = 2.0 * np.cumsum(rho) - 1.0  # tau(M) for M = 0, 1, ..., n - 1
    windows = np.arange(n)
    ok = windows >= c * taus
    found = bool(ok.any())
    m = int(np.argmax(ok)) if found else n - 1
    tau = float(taus[m])
    var = acov[0] * n / (n - 1.0)
    error = float(np.sqrt(var * max(tau, 0.0) / n))
    return AutocorrelationTime(tau, m, error, n, found and n >= 50.0 * tau)


# ----------------------------------------------------------------------------------------------
# the container a run appends to


class TimeSeries:
    """Samples ``(amount, weight)`` of one measured quantity, appended at each sampling interval.

    The quantity's average is ``sum amount / sum weight``:

    * a wall stress: ``append(impulse, duration)`` with the impulse the wall received in the
      interval and the interval's duration;
    * a value sampled at equal intervals of time: ``append(value)`` (weight 1);
    * a mass-weighted strip mean: ``append(momentum, mass)`` per strip, with
      ``columns=nstrips, per_column_weight=True``.

    Parameters
    ----------
    columns : int, optional
        None for a scalar quantity; else the number of columns (strips) appended together.
    per_column_weight : bool
        With columns: one weight per column (True) or one shared by the row (False).
    capacity : int
        Rows allocated at first; the arrays double when full, so appending costs O(1).

    ``to_arrays()`` gives the samples as plain float64 arrays (for a checkpoint, without
    pickle), ``TimeSeries.from_arrays(...)`` rebuilds the series, and ``extend(other)``
    appends another series' samples after a resume: the extended series is the one a single
    uninterrupted run would have built.
    """

    def __init__(self, columns=None, per_column_weight=False, capacity=1024):
        if columns is not None:
            if isinstance(columns, bool) or int(columns) != columns or int(columns) < 1:
                raise ValueError(f"columns must be None or an integer >= 1, got {columns!r}")
            columns = int(columns)
        elif per_column_weight:
            raise ValueError("per_column_weight needs columns (a scalar series has one weight)")
        if isinstance(capacity, bool) or int(capacity) != capacity or int(capacity) < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        self.columns = columns
        self.per_column_weight = bool(per_column_weight)
        self._n = 0
        self._amount = np.empty(self._row_shape(int(capacity), True))
        self._weight = np.empty(self._row_shape(int(capacity), False))

    def _row_shape(self, n, amount):
        if self.columns is None or not (amount or self.per_column_weight):
            return (n,)
        return (n, self.columns)

    # ---------------------------------------------------------------- appending
    def append(self, amount, weight=1.0):
        """Add one sample (returns self). ``weight`` must be finite and >= 0."""
        if self._n == self._amount.shape[0]:
            self._grow(2 * self._n)
        n = self._n
        if self.columns is None:
            self._amount[n] = amount
        else:
            a = np.asarray(amount, dtype=np.float64)
            if a.shape != (self.columns,):
                raise ValueError(f"amount must have shape ({self.columns},), got {a.shape}")
            self._amount[n] = a
        if self.per_column_weight:
            w = np.asarray(weight, dtype=np.float64)
            if w.shape != (self.columns,):
                raise ValueError(f"weight must have shape ({self.columns},), got {w.shape}")
            if not (np.all(np.isfinite(w)) and np.all(w >= 0.0)):
                raise ValueError(f"weight must be finite and >= 0, got {w!r}")
            self._weight[n] = w
        else:
            w = float(weight)
            if not (np.isfinite(w) and w >= 0.0):
                raise ValueError(f"weight must be finite and >= 0, got {weight!r}")
            self._weight[n] = w
        self._n = n + 1
        return self

    def _grow(self, capacity):
        capacity = max(capacity, 1)
        for attr, is_amount in (("_amount", True), ("_weight", False)):
            old = getattr(self, attr)
            new = np.empty(self._row_shape(capacity, is_amount))
            new[: self._n] = old[: self._n]
            setattr(self, attr, new)

    def extend(self, other):
        """Append every sample of ``other`` (a series of the same shape), returning self."""
        if not isinstance(other, TimeSeries):
            raise TypeError(f"can only extend with a TimeSeries, got {type(other).__name__}")
        if (other.columns, other.per_column_weight) != (self.columns, self.per_column_weight):
            raise ValueError(
                "cannot join series of different shapes: columns "
                f"{self.columns} / {other.columns}, per_column_weight "
                f"{self.per_column_weight} / {other.per_column_weight}"
            )
        n = self._n + other._n
        if n > self._amount.shape[0]:
            self._grow(max(n, 2 * self._amount.shape[0]))
        self._amount[self._n : n] = other.amount
        self._weight[self._n : n] = other.weight
        self._n = n
        return self

    # ---------------------------------------------------------------- storage
    def to_arrays(self):
        """``{"amount": ..., "weight": ...}``: copies of the samples as float64 arrays."""
        return {"amount": self.amount.copy(), "weight": self.weight.copy()}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]):
        """The series stored by :meth:`to_arrays` (shapes give columns and weight layout)."""
        try:
            amount = np.asarray(arrays["amount"], dtype=np.float64)
            weight = np.asarray(arrays["weight"], dtype=np.float64)
        except KeyError as exc:
            raise ValueError(f"stored series lacks the array {exc.args[0]!r}") from None
        if amount.ndim not in (1, 2) or weight.shape not in (amount.shape[:1], amount.shape):
            raise ValueError(
                f"stored series has amount shape {amount.shape} and weight shape "
                f"{weight.shape}; expected (n,) and (n,), or (n, k) and (n,) or (n, k)"
            )
        if not (np.all(np.isfinite(weight)) and np.all(weight >= 0.0)):
            raise ValueError("stored series has weights that are not finite and >= 0")
        columns = amount.shape[1] if amount.ndim == 2 else None
        per_column = weight.ndim == 2
        series = cls(columns, per_column_weight=per_column, capacity=max(amount.shape[0], 1))
        series._amount[: amount.shape[0]] = amount
        series._weight[: amount.shape[0]] = weight
        series._n = amount.shape[0]
        return series

    # ---------------------------------------------------------------- reading
    def __len__(self):
        return self._n

    @property
    def n_samples(self):
        """Number of samples."""
        return self._n

    @property
    def amount(self):
        """The amounts, shape (n,) or (n, columns) (a read-only view)."""
        view = self._amount[: self._n]
        view.flags.writeable = False
        return view

    @property
    def weight(self):
        """The weights, shape (n,) or (n, columns) (a read-only view)."""
        view = self._weight[: self._n]
        view.flags.writeable = False
        return view

    def _sums(self):
        """(amount, weight) as (n, k) and (n, k or 1) arrays for the blocking kernels."""
        a = self.amount.reshape(self._n, -1)
        w = self.weight.reshape(self._n, -1)
        return a, w

    @property
    def values(self):
        """Per-sample values ``amount / weight`` (nan where the weight is zero)."""
        w = self.weight if self.per_column_weight or self.columns is None else self.weight[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(w > 0.0, self.amount / w, np.nan)

    def mean(self):
        """The average ``sum amount / sum weight`` (per column)."""
        a, w = self._sums()
        m = _mean_of_sums(a, w)
        return float(m[0]) if self.columns is None else m

    def error(self) -> BlockingResult:
        """Blocking standard error of :meth:`mean` (see :func:`block_error`)."""
        a, w = self._sums()
        return _block_sums(a, w, scalar=self.columns is None)


# ----------------------------------------------------------------------------------------------
# derived quantities


@dataclass(frozen=True)
class JackknifeResult:
    """Value, error and bias of a derived quantity (:func:`jackknife`).

    Unpacks as ``value, error, bias = jackknife(...)``. ``block`` is the block length used,
    ``n_blocks`` the number of blocks, ``reliable`` False if the blocking of any input was
    (or the block length given leaves fewer than :data:`MIN_BLOCKS` blocks).
    """

    value: float | np.ndarray
    error: float | np.ndarray
    bias: float | np.ndarray
    block: int
    n_blocks: int
    reliable: bool

    def __iter__(self):
        return iter((self.value, self.error, self.bias))


def _as_series(k, s):
    """``(amount, weight)`` sums, blocking result and whether the series is scalar."""
    if isinstance(s, TimeSeries):
        return s._sums(), s.error(), s.columns is None
    x = np.asarray(s, dtype=np.float64)
    if x.ndim not in (1, 2):
        raise ValueError(
            f"series {k} must be a TimeSeries or a 1-D or 2-D array (samples first), "
            f"got shape {x.shape}"
        )
    a, w = _as_sums(f"series {k}", x, None, x.ndim)
    return (a, w), _block_sums(a, w, scalar=x.ndim == 1), x.ndim == 1


def jackknife(func: Callable, *series, block=None) -> JackknifeResult:
    r"""Standard error and bias of ``func(mean_1, mean_2, ...)`` by a jackknife over blocks.

    Parameters
    ----------
    func : callable
        ``func(m_1, ..., m_p)`` of the averages of the series. It is called once with the
        full averages (scalars, or arrays of shape (columns,) for a 2-D series) and once with
        the leave-one-block-out averages, which carry a leading axis of length ``n_blocks``
        (shape (n_blocks,) or (n_blocks, columns)); write it with numpy operations that
        broadcast over that axis (index columns as ``m[..., k]``). A function that does not
        (it raises TypeError or ValueError, or returns another shape) is called once per block
        instead.
    *series : TimeSeries or array_like
        The inputs, all with the same number of samples, taken over the same intervals of
        time (sample s of every series covers the same interval). An array is a series of
        equally weighted samples: shape (n,) or (n, columns).
    block : int, optional
        Samples per block. Default: the largest block length :func:`block_error` chooses
        for any input (any column), so that every input's blocks are nearly independent.

    Returns
    -------
    JackknifeResult
        ``value`` = ``func`` of the full averages (not bias-corrected), ``error`` the
        jackknife standard error, ``bias`` the jackknife estimate of the bias of ``value``.

    Notes
    -----
    The n samples are cut into ``n_b = n // block`` consecutive blocks (sizes differing by at
    most one sample, so every sample counts). With ``theta_b`` the function of the averages
    over all blocks but ``b`` (each average again a ratio of sums, ``(A - A_b)/(W - W_b)``),
    ``theta_dot`` their mean,

    .. math::

        \sigma^2 = \frac{n_b - 1}{n_b} \sum_b (\theta_b - \bar\theta)^2, \qquad
        \text{bias} = (n_b - 1)(\bar\theta - \theta).

    Why over blocks: the jackknife assumes the deleted groups independent; blocks longer
    than the correlation time are (Kuensch 1989), single samples of a correlated series are
    not, and deleting single samples would give the naive error. Why a jackknife: f_xy =
    sigma_xy / gamma^2 or S = 2 |gamma| / sqrt(T) are nonlinear in averages whose
    fluctuations are correlated with each other (a hot interval raises the stresses and T
    together; the wall stresses and the shear rate move together). Every replicate removes
    the *same* block from every input, so those correlations enter the spread of
    ``theta_b`` as they are, with no covariance matrix to estimate and no derivative of
    ``func``; to first order it equals the delta method with the full covariance, and it
    also estimates the O(1/n) bias a ratio of noisy averages carries. Propagating the
    inputs' errors as if they were independent would be wrong exactly where the
    correlations are strong.
    """
    if not series:
        raise ValueError("jackknife needs at least one series")
    prepared = [_as_series(k, s) for k, s in enumerate(series)]
    lengths = {a.shape[0] for (a, _), _, _ in prepared}
    if len(lengths) != 1:
        raise ValueError(f"all series must have the same number of samples, got {sorted(lengths)}")
    n = lengths.pop()
    reliable = all(bool(np.all(r.reliable)) for _, r, _ in prepared)
    if block is None:
        blocks = [np.max(np.where(np.isfinite(r.error), r.block, 1)) for _, r, _ in prepared]
        block = int(max(blocks))
    elif isinstance(block, bool) or int(block) != block or int(block) < 1:
        raise ValueError(f"block must be an integer >= 1, got {block!r}")
    block = int(block)
    n_b = n // block
    if n_b < 2:
        raise ValueError(
            f"block = {block} leaves {n_b} block(s) of {n} samples; the jackknife needs >= 2"
        )
    reliable = reliable and n_b >= MIN_BLOCKS
    starts = (np.arange(n_b) * n) // n_b

    full, loo = [], []
    with np.errstate(invalid="ignore", divide="ignore"):
        for (a, w), _, scalar in prepared:
            a_b = np.add.reduceat(a, starts, axis=0)
            w_b = np.add.reduceat(w, starts, axis=0)
            a_t, w_t = a.sum(axis=0), w.sum(axis=0)
            m_full = a_t / w_t
            m_loo = (a_t - a_b) / (w_t - w_b)
            full.append(float(m_full[0]) if scalar else m_full)
            loo.append(m_loo[:, 0] if scalar else m_loo)

        value = func(*full)
        try:
            theta = func(*loo)
        except (TypeError, ValueError):
            theta = None  # a function of one replicate only (e.g. np.polyfit on 1-D data)
        if np.shape(theta) != (n_b, *np.shape(value)):
            theta = np.array([func(*(m[b] for m in loo)) for b in range(n_b)])
        theta = np.asarray(theta, dtype=np.float64)
        mean = theta.mean(axis=0)
        error = np.sqrt((n_b - 1.0) / n_b * np.sum((theta - mean) ** 2, axis=0))
        bias = (n_b - 1.0) * (mean - value)
    if np.ndim(value) == 0:
        value, error, bias = float(value), float(error), float(bias)
    return JackknifeResult(value, error, bias, block, n_b, reliable)


def least_squares_slope(y, u, axis=-1):
    """Slope of the least-squares line ``u = a + gamma y`` along ``axis`` (vectorised).

    ``y`` has the length of that axis; ``u`` may carry leading axes (the leave-one-block-out
    replicates of :func:`jackknife`), so ``jackknife(lambda u: least_squares_slope(y, u),
    strip_velocity)`` gives the bulk shear rate with its error. Equals
    ``np.polyfit(y, u, 1)[0]`` for one profile.
    """
    y = np.asarray(y, dtype=np.float64)
    u = np.moveaxis(np.asarray(u, dtype=np.float64), axis, -1)
    if y.ndim != 1 or u.shape[-1] != y.shape[0] or y.shape[0] < 2:
        raise ValueError(
            f"y must be 1-D with >= 2 points matching u's axis, got {y.shape} and {u.shape}"
        )
    dy = y - y.mean()
    return np.sum(dy * (u - u.mean(axis=-1, keepdims=True)), axis=-1) / np.sum(dy * dy)
