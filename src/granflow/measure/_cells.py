"""Cell lists for the pair measurements (private).

A cell is at least ``cell_min`` wide, so every pair closer than ``cell_min`` lies in the
3 x 3 block of cells around either disk. The cell is periodic in x with length ``lx``;
in y it is either periodic with length ``ly`` (a box) or bounded (walls), in which case
the cells span the range of the centres. An axis with fewer than three cells is given a
single cell, so that the 3 x 3 block never visits the same cell twice.

:func:`fill_cells` sorts the first ``n`` centres into arrays the caller keeps between samples
(:class:`CellScratch`), so that a sample allocates nothing; :func:`build_cells` allocates them.
"""

from __future__ import annotations

import numpy as np

from granflow._jit import njit


@njit
def cell_count(lx, span, periodic_y, cell_min):
    """``(ncx, ncy)``: the cells for a period ``lx`` in x and, in y, a period or a range of
    centres ``span``."""
    ncx = int(lx // cell_min)
    if ncx < 3:
        ncx = 1
    if periodic_y:
        ncy = int(span // cell_min)
        if ncy < 3:
            ncy = 1
    else:
        ncy = max(1, int(span // cell_min))
    return ncx, ncy


@njit
def fill_cells(x, y, n, lx, ly, periodic_y, cell_min, start, order, cell_of):
    """Sort the first ``n`` disks into cells, in place; returns ``(ncx, ncy)``, or ``(-k, 0)``
    when ``start`` is too short for the ``k`` cells needed (nothing written but ``cell_of``).

    ``order[start[c]:start[c + 1]]`` are the disks of cell ``c = cy * ncx + cx``, in
    increasing order; ``cell_of[i]`` is the cell of disk ``i``.
    """
    if periodic_y:
        y_origin = 0.0
        ncx, ncy = cell_count(lx, ly, True, cell_min)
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
        ncx, ncy = cell_count(lx, span, False, cell_min)
        cell_height = span / ncy if span > 0.0 else 1.0
    cell_width = lx / ncx
    ncell = ncx * ncy
    if start.shape[0] < ncell + 1:
        return -ncell, 0
    start[: ncell + 1] = 0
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
    # fill from the back: start[c + 1] comes down to the start of cell c
    for i in range(n - 1, -1, -1):
        c = cell_of[i] + 1
        start[c] -= 1
        order[start[c]] = i
    for c in range(ncell):
        start[c] = start[c + 1]
    start[ncell] = n
    return ncx, ncy


@njit
def build_cells(x, y, lx, ly, periodic_y, cell_min):
    """:func:`fill_cells` of every disk into new arrays; returns
    ``(ncx, ncy, start, order, cell_of)``."""
    n = x.shape[0]
    if periodic_y:
        ncx, ncy = cell_count(lx, ly, True, cell_min)
    else:
        span = (np.max(y) - np.min(y)) if n > 0 else 0.0
        ncx, ncy = cell_count(lx, span, False, cell_min)
    start = np.empty(ncx * ncy + 1, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    ncx, ncy = fill_cells(x, y, n, lx, ly, periodic_y, cell_min, start, order, cell_of)
    return ncx, ncy, start, order, cell_of


class CellScratch:
    """Centres, an index and a cell list kept between samples, grown as needed: with it a
    sample allocates nothing (but when more disks or cells than ever before call for room)."""

    def __init__(self):
        self.size = -1
        self.x = self.y = self.index = self.order = self.cell_of = None
        self.start = np.zeros(1, dtype=np.int64)

    def ready(self, n):
        """Room for ``n`` disks; returns self."""
        if n > self.size:
            m = max(n, 16)
            self.x, self.y = np.empty(m), np.empty(m)
            self.index = np.empty(m, dtype=np.int64)
            self.order = np.empty(m, dtype=np.int64)
            self.cell_of = np.empty(m, dtype=np.int64)
            self.size = m
        return self

    def run(self, kernel, *args):
        """``kernel(*args, x, y, index, start, order, cell_of)``, which returns ``-k`` when
        ``start`` cannot hold ``k`` cells (before counting anything): then again with room."""
        while True:
            code = kernel(*args, self.x, self.y, self.index, self.start, self.order,
                          self.cell_of)  # fmt: skip
            if code >= 0:
                return code
            self.start = np.empty(-code + -code // 4 + 2, dtype=np.int64)


@njit
def _visit_pairs(x, y, lx, ly, periodic_y, cutoff, out_i, out_j, out_dx, out_dy, fill):
    """Walk every pair closer than ``cutoff`` once (minimum image); count them, and when
    ``fill`` store them. Returns the number of pairs."""
    ncx, ncy, start, order, cell_of = build_cells(x, y, lx, ly, periodic_y, cutoff)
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
