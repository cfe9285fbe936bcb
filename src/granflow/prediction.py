"""Event prediction: when two disks touch, when a disk reaches a wall.

Between events every disk moves in a straight line (no gravity in the Couette cell), so the
contact time of a pair is the smaller root of ``|r + v dt|^2 = sigma^2`` with ``r`` and ``v``
the separation and relative velocity (j minus i) and ``sigma = 2R``.

Finite precision (Bannerman, Strobl, Formella & Poeschel 2014, "Stable algorithm for event
detection in event-driven particle dynamics", Comput. Part. Mech. 1, 191):

* a pair that is separating or moving tangentially (``b = r.v >= 0``) is never predicted, even
  when round-off has left it overlapping, so a just-collided pair cannot collide again;
* an approaching pair already at or inside contact (``|r|^2 <= sigma^2``) collides now
  (``dt = 0``), so an overlap left by round-off is never allowed to grow;
* otherwise ``dt = (|r|^2 - sigma^2) / (sqrt(disc) - b)``, the cancellation-free form of the
  smaller root, with ``disc = b^2 - |v|^2 (|r|^2 - sigma^2)``.
"""

from __future__ import annotations

import math

from granflow._jit import njit

__all__ = ["NEVER", "pair_contact_time", "wall_contact_time"]

NEVER = math.inf


@njit
def pair_contact_time(rx, ry, vx, vy, sigma2):
    """Time until a pair at separation ``r`` with relative velocity ``v`` (both j minus i) first
    reaches centre distance ``sqrt(sigma2)``; ``inf`` if it never does."""
    # written without branches: whether a neighbour approaches (b < 0) is a coin flip, and
    # the mispredicted branches cost more than computing every case (measured: +9 % events/s
    # at N = 10^4); the selected value is exactly that of the case's own formula
    b = rx * vx + ry * vy
    gap = rx * rx + ry * ry - sigma2
    disc = b * b - (vx * vx + vy * vy) * gap
    root = gap / (math.sqrt(max(disc, 0.0)) - b)
    t = root if gap > 0.0 else 0.0
    return math.inf if (b >= 0.0 or (gap > 0.0 and disc <= 0.0)) else t


@njit
def wall_contact_time(distance, speed):
    """Time until a disk whose surface is ``distance`` from a wall, closing at ``speed``
    (positive towards the wall), touches it; 0 if it already does, ``inf`` if it moves away."""
    if speed <= 0.0:
        return math.inf
    if distance <= 0.0:
        return 0.0
    return distance / speed
