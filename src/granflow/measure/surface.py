r"""The height of a free surface from the disks' positions: the height below which a given
fraction of the disks' area lies.

With the area of disk *i* below a line at height *y* the circular-segment fraction
:math:`F((y - y_i)/R)` (:func:`granflow.measure.strips.segment_fraction`), the area above *y*
is :math:`A(y) = \sum_i [1 - F((y - y_i)/R)]` disks, a continuous function falling from N to
0; :func:`mass_height` returns the *y* with :math:`A(y) = (1 - f) N`. Disks whose centres lie
more than R from *y* count 0 or 1 whole, so with the centres sorted only the disks within R of
*y* are summed at each bisection step.
"""

from __future__ import annotations

import math

import numpy as np

from granflow._jit import njit

__all__ = ["area_above", "mass_height"]


@njit
def _area_above_sorted(ys, y, radius):
    n = ys.shape[0]
    k_hi = np.searchsorted(ys, y + radius, side="right")
    k_lo = np.searchsorted(ys, y - radius, side="left")
    above = float(n - k_hi)
    for i in range(k_lo, k_hi):
        t = (y - ys[i]) / radius  # the line's height above the centre, in R
        if t <= -1.0:
            above += 1.0
        elif t < 1.0:
            below = (math.acos(-t) + t * math.sqrt(1.0 - t * t)) / math.pi
            above += 1.0 - min(max(below, 0.0), 1.0)
    return above


@njit
def _mass_height(y, fraction, radius):
    ys = np.sort(y)
    n = ys.shape[0]
    target = (1.0 - fraction) * n
    lo = ys[0] - radius
    hi = ys[n - 1] + radius
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if _area_above_sorted(ys, mid, radius) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def area_above(y, height, radius=1.0):
    """Disk area above the line at ``height`` (in disks: each disk counts its area fraction)."""
    ys = np.sort(np.asarray(y, dtype=np.float64))
    return float(_area_above_sorted(ys, float(height), float(radius)))


def mass_height(y, fraction=0.99, radius=1.0):
    """The height below which ``fraction`` of the disks' area lies (to round-off).

    ``y`` holds the disks' centre heights, ``fraction`` is in (0, 1). For one disk and
    ``fraction = 1/2`` it is the centre; for a layer of uniform density it is the height below
    which that fraction of the layer lies.
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    if y.ndim != 1 or y.shape[0] == 0:
        raise ValueError(f"y must be a non-empty 1-D array of heights, got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("y must be finite")
    fraction = float(fraction)
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must lie in (0, 1), got {fraction!r}")
    radius = float(radius)
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(f"radius must be a finite number > 0, got {radius!r}")
    return float(_mass_height(y, fraction, radius))
