r"""Is the flow steady? A drift test on what is measured, over a window long enough to see.

The paper judged convergence on the kinetic energy and the wall spacing ("nearly constant
values", section 2). Here every watched quantity goes through one test, :func:`drift_test`:
while settling the kinetic energy per disk, H, the bulk solid fraction and coarse profiles of
u and nu (snapshots at every control step) and the wall stresses (impulse over each control
interval); while averaging, the results themselves (their jackknife pseudovalues per record
of the averaging window, :mod:`granflow.flows.window`).

The test, on the values ``x_k`` at times ``t_k`` of a judging window:

1. a least-squares line is fitted to ``x`` against ``t``; its change across the window,
   ``d = slope * (t_last - t_first)``, is the *drift*;
2. its standard error ``s_d`` is the ordinary least-squares one times ``sqrt(g)``, where
   ``g`` is the statistical inefficiency of the residuals (how many consecutive values make
   one independent one), ``g = (s_block / s_naive)^2`` from the Flyvbjerg-Petersen blocking of
   the residuals (:func:`granflow.measure.blocking.block_error`): correlated values carry less
   information than their number suggests, and a slowly fluctuating quantity must not be
   mistaken for a drifting one;
3. the quantity passes when its drift is small, ``|d| <= tol`` (:data:`TOLERANCES`, relative
   to the window's mean or absolute), and either not significant, ``|d| <= 4 s_d``, or below
   half the tolerance (a small system's quantities fluctuate on times
   as long as the window, which no window can tell from a drift; such a fluctuation is
   tolerated while it is small), and the window resolves the tolerance, ``2 s_d <= tol``: a
   window too noisy to see a drift of the tolerance's size does not pass by its noise. The
   wall stresses, whose intervals hold a few wall impacts each, are held only to the first
   two conditions.

Four standard errors, not three: blocking 400 values that are about 9 to an independent one
(AR(1), phi = 0.8) gives ``s_d`` 22 % below the true spread of ``d`` (the estimate is itself
noisy and short series make it low), so that the rate of false alarms on such steady series,
with a tolerance twice their noise, is 2.8 % at 3 ``s_d`` and 0.5 % at 4 ``s_d`` (400 series,
tests/test_averages.py).

The judging window while settling is the later half of the settling so far, and at least
:data:`JUDGE_MIN_CPP` collisions per particle, :data:`JUDGE_MIN_STRAIN` strain and
:data:`JUDGE_MIN_STEPS` control steps long (a dense flow changes over strains, not collisions;
the paper's criterion over a few hundred collisions per particle judged such flows steady
while they were still compacting). Under stress control the stress over the window must also
be sigma_N within :data:`STRESS_TOL` or three of its standard errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granflow.measure.blocking import block_error, strip_errors

__all__ = [
    "DRIFT_LENGTHENING",
    "JUDGE_MIN_CPP",
    "JUDGE_MIN_STEPS",
    "JUDGE_MIN_STRAIN",
    "SIGNIFICANT",
    "STRESS_TOL",
    "TOLERANCES",
    "DriftTest",
    "History",
    "drift",
    "drift_test",
    "lengthening",
]

#: Drift significant beyond this many standard errors (module notes).
SIGNIFICANT = 4.0
#: Largest drift across the window that counts as steady: (tolerance, relative to the mean?,
#: the window must resolve it?).
TOLERANCES: dict[str, tuple[float, bool, bool]] = {
    "energy": (0.05, True, True),
    "H": (0.02, True, True),
    "nu_bulk": (0.02, True, True),
    "u_band": (0.03, False, True),
    "nu_band": (0.05, True, True),
    "T_bulk": (0.10, True, True),
    "shear_rate": (0.10, True, True),
    "sigma_yy": (0.20, True, False),
    "sigma_xy": (0.20, True, False),
}
#: Under stress control, the wall stress over the settling window is sigma_N within this
#: fraction or three of its standard errors.
STRESS_TOL = 0.05
#: Least judging window: collisions per particle, strain, control steps.
JUDGE_MIN_CPP = 50.0
JUDGE_MIN_STRAIN = 5.0
JUDGE_MIN_STEPS = 32


def drift(times, values) -> tuple[float, float, float]:
    """``(drift, its standard error, mean)`` of ``values`` at ``times`` (module notes, steps 1
    and 2); nan where there are fewer than 8 finite values or they span no time."""
    t = np.asarray(times, dtype=np.float64)
    x = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(t)
    t, x = t[ok], x[ok]
    if t.size < 8 or np.ptp(t) <= 0.0:
        return math.nan, math.nan, float(np.mean(x)) if x.size else math.nan
    dt = t - t.mean()
    sxx = float(np.sum(dt * dt))
    slope = float(np.sum(dt * (x - x.mean())) / sxx)
    resid = x - x.mean() - slope * dt
    var = float(np.sum(resid * resid)) / (t.size - 2)
    naive = math.sqrt(var / t.size) if var > 0 else 0.0
    inefficiency = 1.0
    if naive > 0:
        blocked = block_error(resid).error
        if math.isfinite(blocked):
            inefficiency = max((blocked / naive) ** 2, 1.0)
    se = math.sqrt(inefficiency * var / sxx)
    span = float(t[-1] - t[0])
    return slope * span, se * span, float(x.mean())


def drifts(times, values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`drift` of every column of ``values`` (``(n, k)``) at the same ``times``, in one
    pass (the blocking of all residuals together); a column with a non-finite value is
    done alone, as :func:`drift` does it."""
    t = np.asarray(times, dtype=np.float64)
    x = np.asarray(values, dtype=np.float64)
    k = x.shape[1]
    out = np.full((3, k), np.nan)
    whole = np.all(np.isfinite(x), axis=0) & bool(np.all(np.isfinite(t)))
    for j in np.flatnonzero(~whole):
        out[:, j] = drift(t, x[:, j])
    cols = np.flatnonzero(whole)
    if cols.size == 0:
        return out[0], out[1], out[2]
    xw = x[:, cols]
    mean = xw.mean(axis=0)
    if t.size < 8 or np.ptp(t) <= 0.0:
        out[2, cols] = mean
        return out[0], out[1], out[2]
    dt = t - t.mean()
    sxx = float(np.sum(dt * dt))
    dev = xw - mean
    slope = (dt @ dev) / sxx
    resid = dev - slope[None, :] * dt[:, None]
    var = np.sum(resid * resid, axis=0) / (t.size - 2)
    naive = np.sqrt(np.where(var > 0, var, 0.0) / t.size)
    inefficiency = np.ones(cols.size)
    live = naive > 0
    if live.any():
        blocked = strip_errors(resid[:, live]).error
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(np.isfinite(blocked), (blocked / naive[live]) ** 2, 1.0)
        inefficiency[live] = np.maximum(ratio, 1.0)
    se = np.sqrt(inefficiency * var / sxx)
    span = float(t[-1] - t[0])
    out[0, cols] = slope * span
    out[1, cols] = se * span
    out[2, cols] = mean
    return out[0], out[1], out[2]


@dataclass
class DriftTest:
    """One quantity's verdict: drift across the window, its error, the window mean, the
    absolute tolerance it was held to, whether it passed, and whether the window had to
    resolve the tolerance (:data:`TOLERANCES`)."""

    name: str
    drift: float
    error: float
    mean: float
    tolerance: float
    passed: bool
    resolve: bool = True

    def as_tuple(self):
        return (self.name, self.drift, self.error, self.mean, self.tolerance, self.passed)


def drift_test(name: str, times, values, kind: str | None = None) -> DriftTest:
    """Test quantity ``name`` (its tolerance from :data:`TOLERANCES` under ``kind``, default
    ``name``) on ``values`` at ``times``."""
    return _verdict(name, *drift(times, values), kind)


def drift_tests(names, times, values, kinds=None) -> list[DriftTest]:
    """:func:`drift_test` of each column of ``values`` (``(n, k)``, at the same ``times``)
    under its name (and ``kinds``, default the names), in one pass (:func:`drifts`)."""
    d, se, mean = drifts(times, values)
    kinds = kinds or [None] * len(names)
    return [_verdict(name, float(d[j]), float(se[j]), float(mean[j]), kinds[j])
            for j, name in enumerate(names)]  # fmt: skip


def _verdict(name, d, se, mean, kind):
    tol, relative, resolve = TOLERANCES[kind or name]
    tol = tol * abs(mean) if relative else tol
    if not (math.isfinite(d) and math.isfinite(se)):
        return DriftTest(name, d, se, mean, tol, False, resolve)
    passed = _drift_within(abs(d), se, tol)
    if resolve:
        passed = passed and 2.0 * se <= tol
    return DriftTest(name, d, se, mean, tol, bool(passed), resolve)


def _drift_within(d, se, tol) -> bool:
    """A drift ``|d|`` within its tolerance and not significant, or below half of it (module
    notes, step 3, without the resolution)."""
    return d <= tol and (d <= SIGNIFICANT * se or d <= 0.5 * tol)


#: How much longer a window that drifts is made (a transient still in it weighs half as much
#: in a window twice as long), and one too short to be tested at all.
DRIFT_LENGTHENING = 2.0


def lengthening(tests) -> float:
    """How many times longer a window must be for its drift tests ``tests`` to pass: 1 when
    they all pass. A test that fails only because the window does not resolve its tolerance
    (``2 s_d > tol``) needs ``(2 s_d / tol)^2`` (``s_d`` falls as the window's length to the
    power -1/2, blocking having taken care of the correlations); a drift beyond its tolerance,
    or a significant one, :data:`DRIFT_LENGTHENING`, as does a window with no tests (too short
    to be tested)."""
    if not tests:
        return DRIFT_LENGTHENING
    factor = 1.0
    for t in tests:
        if t.passed:
            continue
        d, se, tol = abs(t.drift), t.error, t.tolerance
        if not (math.isfinite(d) and math.isfinite(se) and tol > 0.0):
            factor = max(factor, DRIFT_LENGTHENING)
            continue
        if not _drift_within(d, se, tol):
            factor = max(factor, DRIFT_LENGTHENING)
        if t.resolve and 2.0 * se > tol:
            factor = max(factor, (2.0 * se / tol) ** 2)
    return factor


class History:
    """Rows of named columns appended at every control step (a plain, growable array)."""

    def __init__(self, columns):
        self.columns = list(columns)
        self.rows = np.empty((0, len(self.columns)))
        self.count = 0

    def append(self, **values) -> None:
        self.reserve(1)
        self.rows[self.count] = [values[c] for c in self.columns]
        self.count += 1

    def reserve(self, free: int) -> None:
        """Room for at least ``free`` more rows (``rows`` grows by doubling; a compiled loop
        writes rows into it directly)."""
        if self.rows.shape[0] - self.count < free:
            grown = np.empty((max(64, 2 * self.rows.shape[0], self.count + free),
                              len(self.columns)))  # fmt: skip
            grown[: self.count] = self.rows[: self.count]
            self.rows = grown

    def __getitem__(self, name) -> np.ndarray:
        return self.rows[: self.count, self.columns.index(name)]

    def __len__(self) -> int:
        return self.count
