"""The event calendar: a complete binary tree over the disks' next-event times.

Every disk holds exactly one pending event (its earliest predicted collision or cell crossing).
The calendar is a bottom-up tournament tree over those N times (DynamO's CBT; Rapaport 1980;
Paul 2007 compares calendars): node ``k`` has children ``2k`` and ``2k + 1``, the leaves are
nodes ``N .. 2N - 1`` and node 1 holds the earliest event of all. It works for any N (no padding
to a power of two), so it costs 32 bytes a disk (time and winner per node, side by side).

Changing one disk's time walks its path to the root, ``O(log N)``, and stops early where a node
is unchanged. The tree is a pure function of the leaf times (ties go to the left child), so a
tree rebuilt from saved times equals the one maintained incrementally: restarts stay exact.
"""

from __future__ import annotations

import numpy as np

from granflow._jit import njit

__all__ = ["calendar_build", "calendar_next", "calendar_update", "new_calendar"]


def new_calendar(n):
    """Empty calendar for ``n`` disks: rows ``(time, winner)``, the winner stored as a float
    (exact below 2^53) so that a node is 16 contiguous bytes and one level costs one cache
    line."""
    cal = np.empty((2 * n, 2))
    cal[:, 0] = np.inf
    cal[:, 1] = 0.0
    return cal


@njit
def calendar_build(cal, keys):
    """Fill the tree from the disks' event times ``keys`` (length N)."""
    n = keys.shape[0]
    for i in range(n):
        cal[n + i, 0] = keys[i]
        cal[n + i, 1] = i
    for k in range(n - 1, 0, -1):
        a = 2 * k
        b = a if cal[a, 0] <= cal[a + 1, 0] else a + 1
        cal[k, 0] = cal[b, 0]
        cal[k, 1] = cal[b, 1]


@njit
def calendar_update(cal, n, i, key):
    """Set disk ``i``'s next-event time to ``key`` and restore the tree above it (the event
    loop carries an inline copy of this walk)."""
    k = n + i
    cal[k, 0] = key
    k >>= 1
    while k >= 1:
        a = 2 * k
        if cal[a, 0] <= cal[a + 1, 0]:
            t = cal[a, 0]
            w = cal[a, 1]
        else:
            t = cal[a + 1, 0]
            w = cal[a + 1, 1]
        if cal[k, 0] == t and cal[k, 1] == w:
            break
        cal[k, 0] = t
        cal[k, 1] = w
        k >>= 1


@njit
def calendar_next(cal):
    """``(time, disk)`` of the earliest pending event."""
    return cal[1, 0], int(cal[1, 1])
