"""Cell lists for the pair measurements (private).

A cell is at least ``cell_min`` wide, so every pair closer than ``cell_min`` lies in the
3 x 3 block of cells around either disk. The cell is periodic in x with length ``lx``;
in y it is either periodic with length ``ly`` (a box) or bounded (walls), in which case
the cells span the range of the centres. An axis with fewer than three cells is given a
single cell, so that the 3 x 3 block never visits the same cell twice.
"""

from __future__ import annotations

import numpy as np

from granflow._jit import njit


@njit
def build_cells(x, y, lx, ly, periodic_y, cell_min):
    """Sort the disks into cells; returns (ncx, ncy, y_origin, cell_height, start, order).

    ``order[start[c]:start[c + 1]]`` are the disks of cell ``c = cy * ncx + cx``.
    """
    n = x.shape[0]
    ncx = int(lx // cell_min)
    if ncx < 3:
        ncx = 1
    cell_width = lx / ncx
    if periodic_y:
        y_origin = 0.0
        ncy = int(ly // cell_min)
        if ncy < 3:
            ncy = 1
        cell_height = ly / ncy
    else:
        y_origin = np.inf
        y_top = -np.inf
        for i in range(n):
            y_origin = min(y_origin, y[i])
            y_top = max(y_top, y[i])
        if n == 0:
            y_origin = 0.0
            y_top = 0.0
        span = y_top - y_origin
        ncy = max(1, int(span // cell_min))
        cell_height = span / ncy if span > 0.0 else 1.0
    ncell = ncx * ncy
    cell_of = np.empty(n, dtype=np.int64)
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        xi = x[i] - lx * np.floor(x[i] / lx)
        cx = min(int(xi / cell_width), ncx - 1)
        if periodic_y:
            yi = y[i] - ly * np.floor(y[i] / ly)
        else:
            yi = y[i] - y_origin
        cy = min(max(int(yi / cell_height), 0), ncy - 1)
        cell_of[i] = cy * ncx + cx
        start[cell_of[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return ncx, ncy, y_origin, cell_height, start, order, cell_of


@njit
def _visit_pairs(x, y, lx, ly, periodic_y, cutoff, out_i, out_j, out_dx, out_dy, fill):
    """Walk every pair closer than ``cutoff`` once (minimum image); count them, and when
    ``fill`` store them. Returns the number of pairs."""
    ncx, ncy, _, _, start, order, cell_of = build_cells(x, y, lx, ly, periodic_y, cutoff)
    reach_x = 1 if ncx >= 3 else 0
    reach_y = 1 if (ncy >= 3 or not periodic_y) else 0
    cut2 = cutoff * cutoff
    m = 0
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
                    if dx * dx + dy * dy < cut2:
                        if fill:
                            out_i[m] = i
                            out_j[m] = j
                            out_dx[m] = dx
                            out_dy[m] = dy
                        m += 1
    return m


@njit
def pairs_within(x, y, lx, ly, periodic_y, cutoff):
    """Every pair of centres closer than ``cutoff`` (minimum image in x, and in y if periodic):
    ``(i, j, dx, dy)`` with i < j and (dx, dy) from i to j."""
    empty_i = np.empty(0, dtype=np.int64)
    empty_f = np.empty(0)
    m = _visit_pairs(x, y, lx, ly, periodic_y, cutoff, empty_i, empty_i, empty_f, empty_f, False)
    out_i = np.empty(m, dtype=np.int64)
    out_j = np.empty(m, dtype=np.int64)
    out_dx = np.empty(m)
    out_dy = np.empty(m)
    _visit_pairs(x, y, lx, ly, periodic_y, cutoff, out_i, out_j, out_dx, out_dy, True)
    return out_i, out_j, out_dx, out_dy


def lees_edwards_images(x, y, lx, ly, offset, reach):
    """Centres in a Lees-Edwards box (periodic in y with the image above shifted by ``offset``
    in x) with the images, above the top edge, of the disks within ``reach`` of the bottom
    edge: ``(x, y, source)``, the originals first, ``source`` the disk of each entry. Pairs
    across the sliding edge are then found once each by a search that is periodic in x only;
    a pair of two images is a pair of originals found again."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    low = np.flatnonzero(y < reach)
    xi = x[low] + offset
    xi -= lx * np.floor(xi / lx)
    source = np.concatenate([np.arange(x.shape[0]), low])
    return np.concatenate([x, xi]), np.concatenate([y, y[low] + ly]), source
