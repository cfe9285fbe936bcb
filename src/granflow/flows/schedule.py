"""When an experiment acts: intervals of time, the collision rate, the shear strain.

Every average an experiment reports is a time average, so everything it schedules during
averaging (samples of the state, distributions, pair correlations, the stress control) is
placed on a fixed grid of *time*, never at equal collision counts: collisions cluster in time,
most of all in dense or nearly collapsing flows, and a collision-count schedule weights the
hot, fast moments (DESIGN.md section 4).

Settings may still be given in collisions per particle (``run.sample_every``,
``run.control_every``): they are converted to time with the collision rate the run measures,
``rate = (collisions of the disks) / (N * time)``, i.e. one over the mean time between a
disk's collisions (a pair collision counts once for each of its disks, a wall collision once).
While settling, nothing is averaged, and the control re-estimates its interval at every step
from the recent rate (:class:`RateMeter`, an exponentially weighted ratio of collisions to
time); at the end of settling the rate over the judging window of the convergence test fixes
the intervals of the averaging phase, once, and they are stored with the experiment, so a
resumed or extended run keeps exactly the same schedule (:class:`TimeGrid`). (The TC duration
follows Enskog's collision time instead: :mod:`granflow.flows.base`.)
"""

from __future__ import annotations

import math

from granflow._jit import njit

__all__ = ["RateMeter", "TimeGrid", "strain_increment", "time_reached"]

#: Relative tolerance within which a scheduled time counts as reached (the event loop stops at
#: ``now + (t - now)``, which round-off may leave a few ulp short of ``t``).
TIME_TOL = 1e-12


@njit
def time_reached(now: float, t: float) -> bool:
    """True once ``now`` is at or (within round-off) just before ``t``."""
    return now >= t - TIME_TOL * max(1.0, abs(t))


class TimeGrid:
    """Instants ``start + k * step`` for k = 1, 2, ...; ``index`` counts those passed.

    Each instant is computed afresh from ``start``, ``step`` and ``k`` (never by adding steps),
    so a resumed run lands on the same instants to the last bit.
    """

    def __init__(self, start: float, step: float):
        if not (step > 0.0 and math.isfinite(step)):
            raise ValueError(f"a time grid needs a finite step > 0, got {step!r}")
        self.start = float(start)
        self.step = float(step)
        self.index = 0

    @property
    def next(self) -> float:
        """The next instant of the grid."""
        return self.start + (self.index + 1) * self.step

    def due(self, now: float) -> bool:
        """True when the next instant has been reached."""
        return time_reached(now, self.next)

    def advance(self) -> None:
        """Count the next instant as passed."""
        self.index += 1


class RateMeter:
    """The collision rate per disk, ``sum keep^k dC_k / (N sum keep^k dt_k)`` over the
    intervals k before now (most recent first), with ``keep = exp(-interval / memory)``
    (both in collisions per particle): an exponentially weighted ratio of sums, so a short
    interval is neither ignored nor over-weighted."""

    def __init__(self, n: int, memory: float):
        self.n = int(n)
        self.memory = float(memory)
        self.collisions = 0.0
        self.time = 0.0

    def add(self, collisions: float, duration: float, interval: float) -> None:
        """One interval: ``collisions`` disk collisions (2 a pair, 1 a wall) in ``duration``;
        ``interval`` is its length in collisions per particle (sets the decay)."""
        keep = math.exp(-interval / self.memory)
        self.collisions = keep * self.collisions + collisions
        self.time = keep * self.time + duration

    @property
    def rate(self) -> float:
        """Collisions per disk per unit time (nan before any collision)."""
        if self.time <= 0.0 or self.collisions <= 0.0:
            return math.nan
        return self.collisions / (self.n * self.time)


@njit
def strain_increment(speed: float, duration: float, h0: float, h1: float) -> float:
    """Shear strain ``integral of U / H dt`` over a step in which the gap moves linearly from
    ``h0`` to ``h1`` (the piston of the stress control moves at constant speed between two
    stops): ``U dt ln(h1/h0) / (h1 - h0)``, or ``U dt / h0`` for a gap at rest."""
    if duration <= 0.0:
        return 0.0
    if abs(h1 - h0) <= 1e-12 * h0:
        return speed * duration / (0.5 * (h0 + h1))
    return speed * duration * math.log(h1 / h0) / (h1 - h0)
