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
from granflow.measure._cells import build_cells

__all__ = ["cells_consistent", "min_gap"]


@njit
def _min_pair_gap(x, y, lx, ly, periodic_y, radius):
    sigma = 2.0 * radius
    ncx, ncy, _, _, start, order, cell_of = build_cells(x, y, lx, ly, periodic_y, sigma)
    gap = math.inf
    reach_x = 1 if ncx >= 3 else 0
    reach_y = 1 if (ncy >= 3 or not periodic_y) else 0
    for i in range(x.shape[0]):
        cx = cell_of[i] % ncx
        cy = cell_of[i] // ncx
        for oy in range(-reach_y, reach_y + 1):
            ky = cy + oy
            if periodic_y:
                ky = ky % ncy
            elif ky < 0 or ky >= ncy:
                continue
            for ox in range(-reach_x, reach_x + 1):
                c = ky * ncx + (cx + ox) % ncx
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    if j <= i:
                        continue
                    dx = x[j] - x[i]
                    dx -= lx * np.round(dx / lx)
                    dy = y[j] - y[i]
                    if periodic_y:
                        dy -= ly * np.round(dy / ly)
                    gap = min(gap, math.sqrt(dx * dx + dy * dy) - sigma)
    return gap


def min_gap(sim):
    """``(disk_gap, wall_gap)``: the smallest surface gap between two disks, and between a disk
    and a wall (``inf`` without walls), at the current time. Negative means overlap."""
    pos = sim.positions()
    ly = float(sim.prm[eg.P_LY])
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
    st = sim.state
    return bool(_cells_consistent(
        st[0], st[1], st[2], st[3], st[5], st[12], st[13], st[14], st[15], sim.now,
        float(sim.prm[eg.P_CW]), float(sim.prm[eg.P_CH]), int(sim.iprm[eg.IP_NX]), tol,
    ))  # fmt: skip
