"""Invariant checks of a state, independent of the engine's own bookkeeping.

* :func:`min_gap`: the smallest surface gap between two disks and between a disk and a wall
  or a fixed (floor) disk, found with a fresh cell grid built from the positions alone (so a
  corrupted or hand-edited state cannot hide an overlap behind stale cell lists). Hard disks
  never overlap: a gap below ``-1e-9`` diameters is an error anywhere in granflow.
* :func:`cells_consistent`: every disk lies in the cell the engine files it under, and every
  cell list holds exactly its disks.

Positions are the disks' lazy states brought to the present with gravity
(:func:`granflow.engine.drift`).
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


@njit
def _min_fixed_gap(x, y, fixed, lx, ly, periodic_y, radius):
    """Smallest surface gap between a disk and a fixed disk (nearest images), from the disks
    sorted by x: each fixed disk looks only at the disks within a diameter in x."""
    order = np.argsort(x)
    xs = x[order]
    ys = y[order]
    n = xs.shape[0]
    gap = math.inf
    reach = 2.0 * radius
    for k in range(fixed.shape[0]):
        fx = fixed[k, 0]
        fy = fixed[k, 1]
        for shift in (-lx, 0.0, lx):
            lo = np.searchsorted(xs, fx + shift - reach)
            for m in range(lo, n):
                dx = xs[m] - fx - shift
                if dx > reach:
                    break
                dy = ys[m] - fy
                if periodic_y:
                    dy -= ly * math.floor(dy / ly + 0.5)
                gap = min(gap, math.sqrt(dx * dx + dy * dy) - 2.0 * radius)
    return gap


def min_gap(sim):
    """``(disk_gap, wall_gap)``: the smallest surface gap between two disks, and between a disk
    and a wall or a fixed disk (``inf`` without either), at the current time. Negative means
    overlap."""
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
        wall_gap = min(wall_gap, float(pos[:, 1].min()) - sim.radius - ylo)
        if not sim.open_top:
            wall_gap = min(wall_gap, sim.upper_wall - sim.radius - float(pos[:, 1].max()))
    if len(sim.fixed):
        fixed_gap = _min_fixed_gap(pos[:, 0].copy(), pos[:, 1].copy(), sim.fixed, sim.lx, ly,
                                   sim.periodic_y, sim.radius)  # fmt: skip
        wall_gap = min(wall_gap, fixed_gap)
    return float(gap), float(wall_gap)


@njit
def _cells_consistent(x, y, u, v, t, cellx, celly, head, nxt, now, cw, ch, nx, tol, hgx, hgy,
                      open_ended, grid_shift):  # fmt: skip
    n = x.shape[0]
    ny = head.shape[0] // nx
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
        xi = eg.drift(x[i], u[i], hgx, now - t[i]) - grid_shift  # (on the moving grid)
        yi = eg.drift(y[i], v[i], hgy, now - t[i])
        if xi < cellx[i] * cw - tol or xi > (cellx[i] + 1) * cw + tol:
            return False
        top = math.inf if open_ended and celly[i] == ny - 1 else (celly[i] + 1) * ch + tol
        if yi < celly[i] * ch - tol or yi > top:
            return False
    return True


def cells_consistent(sim, tol=1e-9):
    """True if the engine's cell lists match the disks' positions (the top row of a walled
    cell is open-ended)."""
    c = sim.column
    return bool(_cells_consistent(
        c("x"), c("y"), c("u"), c("v"), c("t"), c("cellx"), c("celly"), sim.state[eg.S_HEAD],
        c("nxt"), sim.now,
        float(sim.prm[eg.P_CW]), float(sim.prm[eg.P_CH]), int(sim.iprm[eg.IP_NX]), tol,
        0.5 * float(sim.prm[eg.P_GX]), 0.5 * float(sim.prm[eg.P_GY]), not sim.periodic_y,
        float(sim.prm[eg.P_VGRID] * (sim.now - sim.prm[eg.P_TGRID])),
    ))  # fmt: skip
