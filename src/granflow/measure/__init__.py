"""Snapshot measurements (Campbell & Brennen 1985, sections 2, 3, 4 and 6).

Each measurement holds its settings (checked when it is made), accumulates snapshots with
``accumulate(...)`` (which returns the measurement), and exposes its results as arrays, as
an :class:`xarray.Dataset` (``to_dataset()``, with ``units`` and ``long_name`` on every
variable, in engine units R = m = U = 1) and as a plot (``plot(ax=None)`` returns the axes).

- :class:`StripProfiles`: strip-averaged nu, <u>, <v>, <w>, eq. (1) fluctuations, T of
  eq. (2) and the kinetic stress, with exact area-fraction weights
  (:func:`disk_strip_weights`).
- :class:`VelocityDistribution`: distributions of X of eq. (6), of the scaled components
  and of the 'total' X_tot.
- :class:`CollisionAngleHistogram`, :func:`collision_angle`, :func:`angle_bin`,
  :func:`contact_pair_distribution`: P(theta) and g(theta) of section 6.
- :class:`PairCorrelation`: P(|y - y0|) and P(|x - x0|) of figures 16 and 17;
  :class:`RadialDistribution`: g(r) of a periodic box.

Error bars of the time averages (:mod:`granflow.measure.blocking`): :class:`TimeSeries`
(what a run appends to at each sampling interval), :func:`block_error` and
:func:`strip_errors` (blocking, Flyvbjerg & Petersen 1989), :func:`jackknife` (errors of
ratios and products of averages), :func:`integrated_autocorrelation_time`.
"""

from granflow.measure.blocking import (
    BlockingResult,
    JackknifeResult,
    TimeSeries,
    block_error,
    integrated_autocorrelation_time,
    jackknife,
    least_squares_slope,
    strip_errors,
)
from granflow.measure.distributions import (
    CollisionAngleHistogram,
    VelocityDistribution,
    angle_bin,
    collision_angle,
    collision_angles,
    contact_pair_distribution,
)
from granflow.measure.paircorr import PairCorrelation, RadialDistribution
from granflow.measure.strips import (
    StripProfiles,
    StripSnapshot,
    disk_strip_weights,
    segment_fraction,
)

__all__ = [
    "BlockingResult",
    "CollisionAngleHistogram",
    "JackknifeResult",
    "PairCorrelation",
    "RadialDistribution",
    "StripProfiles",
    "StripSnapshot",
    "TimeSeries",
    "VelocityDistribution",
    "angle_bin",
    "block_error",
    "collision_angle",
    "collision_angles",
    "contact_pair_distribution",
    "disk_strip_weights",
    "integrated_autocorrelation_time",
    "jackknife",
    "least_squares_slope",
    "segment_fraction",
    "strip_errors",
]
