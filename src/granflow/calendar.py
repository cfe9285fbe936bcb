"""The event calendar: a complete binary tree over the disks' next-event times.

Every disk holds exactly one pending event (its earliest predicted collision or cell crossing).
The calendar is a bottom-up tournament tree over those N times (DynamO's CBT; Rapaport 1980;
Paul 2007 compares calendars): node ``k`` has children ``2k`` and ``2k + 1``, the leaves are
nodes ``N .. 2N - 1`` and node 1 holds the earliest event of all. It works for any N (no padding
to a power of two), so it costs 24 bytes a disk (time and winner per node).

Changing one disk's time walks its path to the root, ``O(log N)``, and stops early where a node
is unchanged. The tree is a pure function of the leaf times (ties go to the left child), so a
tree rebuilt from saved times equals the one maintained incrementally: restarts stay exact.
"""

from __future__ import annotations

import numpy as np

from granflow._jit import njit

__all__ = ["calendar_build", "calendar_next", "calendar_update", "new_calendar"]


def new_calendar(n):
    """Empty calendar arrays ``(times, winners)`` for ``n`` disks."""
    return np.full(2 * n, np.inf), np.zeros(2 * n, dtype=np.int32)


@njit
def calendar_build(times, winners, keys):
    """Fill the tree from the disks' event times ``keys`` (length N)."""
    n = keys.shape[0]
    for i in range(n):
        times[n + i] = keys[i]
        winners[n + i] = i
    for k in range(n - 1, 0, -1):
        a = 2 * k
        if times[a] <= times[a + 1]:
            times[k] = times[a]
            winners[k] = winners[a]
        else:
            times[k] = times[a + 1]
            winners[k] = winners[a + 1]


@njit
def calendar_update(times, winners, n, i, key):
    """Set disk ``i``'s next-event time to ``key`` and restore the tree above it."""
    k = n + i
    times[k] = key
    k >>= 1
    while k >= 1:
        a = 2 * k
        ta = times[a]
        tb = times[a + 1]
        if ta <= tb:
            t = ta
            w = winners[a]
        else:
            t = tb
            w = winners[a + 1]
        if times[k] == t and winners[k] == w:
            break
        times[k] = t
        winners[k] = w
        k >>= 1


@njit
def calendar_next(times, winners):
    """``(time, disk)`` of the earliest pending event."""
    return times[1], winners[1]
