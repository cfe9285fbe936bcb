"""Invariant checks of a state, independent of the engine's own bookkeeping.

* :func:`min_gap`: the smallest surface gap between two disks and between a disk and a wall,
  found with a fresh cell grid built from the positions alone (so a corrupted or hand-edited
  state cannot hide an overlap behind stale cell lists). Hard disks never overlap: a gap below
  ``-1e-9`` diameters is an error anywhere in granflow.
* :func:`cells_consistent`: every disk lies in the cell the engine files it under, and every
  cell list holds exactly its disks.
"""

from __future__ import annotations

import math

import numpy as np

from granflow import engine as eg
from granflow._jit import njit
from granflow.measure._cells import lees_edwards_images, pairs_within

__all__ = ["cells_consistent", "min_gap"]


@njit
def _min_pair_gap(x, y, lx, ly, periodic_y, radius):
    # pairs up to a diameter and a half apart: enough to see every overlap and the gap of
    # pairs near contact
    _, _, dx, dy = pairs_within(x, y, lx, ly, periodic_y, 3.0 * radius)
    gap = math.inf
    for k in range(dx.shape[0]):
        gap = min(gap, math.sqrt(dx[k] * dx[k] + dy[k] * dy[k]) - 2.0 * radius)
    return gap


def min_gap(sim):
    """``(disk_gap, wall_gap)``: the smallest surface gap between two disks, and between a disk
    and a wall (``inf`` without walls), at the current time. Negative means overlap."""
    pos = sim.positions()
    ly = float(sim.prm[eg.P_LY])
    if sim.shear_rate > 0.0 and sim.n > 1:
        # Lees-Edwards: the neighbours across the y edge are shifted images
        x, y, _ = lees_edwards_images(pos[:, 0], pos[:, 1], sim.lx, ly, sim.image_offset,
                                      3.0 * sim.radius)  # fmt: skip
        gap = _min_pair_gap(x, y, sim.lx, ly, False, sim.radius)
    else:
        gap = _min_pair_gap(pos[:, 0].copy(), pos[:, 1].copy(), sim.lx, ly, sim.periodic_y,
                            sim.radius) if sim.n > 1 else math.inf  # fmt: skip
    wall_gap = math.inf
    if not sim.periodic_y:
        ylo = float(sim.prm[eg.P_YLO])
        wall_gap = min(float(pos[:, 1].min()) - sim.radius - ylo,
                       sim.upper_wall - sim.radius - float(pos[:, 1].max()))  # fmt: skip
    return float(gap), float(wall_gap)


@njit
def _cells_consistent(x, y, u, v, t, cellx, celly, head, nxt, now, cw, ch, nx, tol):
    n = x.shape[0]
    seen = np.zeros(n, dtype=np.int64)
    for c in range(head.shape[0]):
        k = head[c]
        steps = 0
        while k >= 0:
            if k >= n or celly[k] * nx + cellx[k] != c:
                return False
            seen[k] += 1
            steps += 1
            if steps > n:
                return False
            k = nxt[k]
    for i in range(n):
        if seen[i] != 1:
            return False
        xi = x[i] + u[i] * (now - t[i])
        yi = y[i] + v[i] * (now - t[i])
        if xi < cellx[i] * cw - tol or xi > (cellx[i] + 1) * cw + tol:
            return False
        if yi < celly[i] * ch - tol or yi > (celly[i] + 1) * ch + tol:
            return False
    return True


def cells_consistent(sim, tol=1e-9):
    """True if the engine's cell lists match the disks' positions."""
    c = sim.column
    return bool(_cells_consistent(
        c("x"), c("y"), c("u"), c("v"), c("t"), c("cellx"), c("celly"), sim.state[eg.S_HEAD],
        c("nxt"), sim.now,
        float(sim.prm[eg.P_CW]), float(sim.prm[eg.P_CH]), int(sim.iprm[eg.IP_NX]), tol,
    ))  # fmt: skip
