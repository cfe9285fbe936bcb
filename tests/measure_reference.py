"""The snapshot measurements as they were computed before they read the engine's records:
kept only as the reference of tests/test_measure_compiled.py, which checks that the compiled
accumulation gives the same sums, counts and results.

Every function here is the former code of ``granflow.measure`` (strips, distributions,
paircorr and the cell lists), acting on arrays of synchronised centres (``Simulation.positions``)
and allocating its results afresh at each sample; the classes keep only the accumulation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# ---------------------------------------------------------------------------- cell lists


@njit
def build_cells(x, y, lx, ly, periodic_y, cell_min):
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
    empty_i = np.empty(0, dtype=np.int64)
    empty_f = np.empty(0)
    m = _visit_pairs(x, y, lx, ly, periodic_y, cutoff, empty_i, empty_i, empty_f, empty_f, False)
    out_i = np.empty(m, dtype=np.int64)
    out_j = np.empty(m, dtype=np.int64)
    out_dx = np.empty(m)
    out_dy = np.empty(m)
    _visit_pairs(x, y, lx, ly, periodic_y, cutoff, out_i, out_j, out_dx, out_dy, True)
    return out_i, out_j, out_dx, out_dy


# ---------------------------------------------------------------------------- strips


@njit
def segment_fraction(h, radius):
    t = h / radius
    if t <= -1.0:
        return 0.0
    if t >= 1.0:
        return 1.0
    f = (np.arccos(-t) + t * np.sqrt(1.0 - t * t)) / np.pi
    return min(max(f, 0.0), 1.0)


@njit
def _first_strip(edges, y_low):
    k = np.searchsorted(edges, y_low, side="right") - 1
    if k < 0:
        k = 0
    return k


@njit
def strip_weights_coo(y, edges, radius):
    n = y.shape[0]
    nstrips = edges.shape[0] - 1
    count = 0
    for i in range(n):
        k = _first_strip(edges, y[i] - radius)
        f_low = segment_fraction(edges[k] - y[i], radius)
        while k < nstrips and edges[k] < y[i] + radius:
            f_up = segment_fraction(edges[k + 1] - y[i], radius)
            if f_up - f_low > 0.0:
                count += 1
            f_low = f_up
            k += 1
    disk = np.empty(count, dtype=np.int64)
    strip = np.empty(count, dtype=np.int64)
    weight = np.empty(count, dtype=np.float64)
    m = 0
    for i in range(n):
        k = _first_strip(edges, y[i] - radius)
        f_low = segment_fraction(edges[k] - y[i], radius)
        while k < nstrips and edges[k] < y[i] + radius:
            f_up = segment_fraction(edges[k + 1] - y[i], radius)
            if f_up - f_low > 0.0:
                disk[m] = i
                strip[m] = k
                weight[m] = f_up - f_low
                m += 1
            f_low = f_up
            k += 1
    return disk, strip, weight


_W, _U, _V, _OMEGA, _UU, _VV, _OO, _UV = range(8)


@njit
def strip_sums(y, u, v, w, edges, radius):
    n = y.shape[0]
    nstrips = edges.shape[0] - 1
    sums = np.zeros((nstrips, 8))
    for i in range(n):
        k = _first_strip(edges, y[i] - radius)
        f_low = segment_fraction(edges[k] - y[i], radius)
        while k < nstrips and edges[k] < y[i] + radius:
            f_up = segment_fraction(edges[k + 1] - y[i], radius)
            wt = f_up - f_low
            if wt > 0.0:
                sums[k, 0] += wt
                sums[k, 1] += wt * u[i]
                sums[k, 2] += wt * v[i]
                sums[k, 3] += wt * w[i]
                sums[k, 4] += wt * u[i] * u[i]
                sums[k, 5] += wt * v[i] * v[i]
                sums[k, 6] += wt * w[i] * w[i]
                sums[k, 7] += wt * u[i] * v[i]
            f_low = f_up
            k += 1
    return sums


def with_periodic_images(y, u, v, w, period, radius):
    y = y - period * np.floor(y / period)
    index = np.arange(y.shape[0])
    low = index[y < radius]
    high = index[y > period - radius]
    source = np.concatenate([index, low, high])
    y_all = np.concatenate([y, y[low] + period, y[high] - period])
    return y_all, u[source], v[source], w[source], source


def moments(sums):
    weight = sums[:, _W]
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(weight > 0.0, 1.0 / weight, np.nan)
    mean_u = sums[:, _U] * inv
    mean_v = sums[:, _V] * inv
    mean_w = sums[:, _OMEGA] * inv
    uu = sums[:, _UU] * inv - mean_u**2
    vv = sums[:, _VV] * inv - mean_v**2
    oo = sums[:, _OO] * inv - mean_w**2
    uv = sums[:, _UV] * inv - mean_u * mean_v
    uu, vv, oo = (np.maximum(q, 0.0) for q in (uu, vv, oo))
    return mean_u, mean_v, mean_w, uu, vv, oo, uv


class StripProfiles:
    """The former accumulation of :class:`granflow.measure.StripProfiles`."""

    def __init__(self, edges_over_H, radius=1.0, periodic=False):
        self.edges_over_H = np.asarray(edges_over_H, dtype=float)
        self.radius = radius
        self.periodic = periodic
        nstrips = self.edges_over_H.shape[0] - 1
        self._sums = np.zeros((nstrips, 8))
        self._densities = np.zeros((nstrips, 6))
        self._height_sum = 0.0
        self._n_samples = 0

    def _sample(self, y, u, v, w, length, height):
        edges = self.edges_over_H * height
        if self.periodic:
            y, u, v, w, _ = with_periodic_images(y, u, v, w, height, self.radius)
        sums = strip_sums(y, u, v, w, edges, self.radius)
        area = length * np.diff(edges)
        return sums, area, height, edges

    def accumulate(self, y, u, v, w, length, height):
        sums, area, height, _ = self._sample(y, u, v, w, length, height)
        self._sums += sums
        self._densities += sums[:, [_W, _U, _V, _UU, _UV, _VV]] / area[:, None]
        self._height_sum += height
        self._n_samples += 1
        return self

    def instantaneous(self, y, u, v, w, length, height):
        """(edges, sums, moments) of one snapshot."""
        sums, _, _, edges = self._sample(y, u, v, w, length, height)
        return edges, sums, moments(sums)


# ---------------------------------------------------------------------------- velocity


@njit
def add_uniform_histogram(values, variance, weight, lo, hi, counts, counts_sq):
    nbins = counts.shape[0]
    width = (hi - lo) / nbins
    total = 0.0
    for k in range(values.shape[0]):
        var = variance[k]
        val = values[k]
        if not (var > 0.0 and np.isfinite(var) and np.isfinite(val)):
            continue
        wk = weight[k]
        total += wk
        if val < lo or val > hi:
            continue
        b = int((val - lo) / width)
        if b >= nbins:
            b = nbins - 1
        counts[b] += wk
        counts_sq[b] += wk * wk
    return total


NAMES = ("f_X", "f_total", "f_u", "f_v", "f_w")


class VelocityDistribution:
    """The former accumulation of :class:`granflow.measure.VelocityDistribution` (given
    local values, and scaled with the instantaneous strip values)."""

    def __init__(self, bins=40, x_max=4.0, beta=0.5, radius=1.0):
        self.bins, self.x_max, self.beta, self.radius = bins, x_max, beta, radius
        self.x_edges = np.linspace(0.0, x_max, bins + 1)
        self.z_edges = np.linspace(-x_max, x_max, 2 * bins + 1)
        self.counts = {n: np.zeros(bins if n in NAMES[:2] else 2 * bins) for n in NAMES}
        self.counts_sq = {n: np.zeros_like(c) for n, c in self.counts.items()}
        self.totals = dict.fromkeys(NAMES, 0.0)

    def _add(self, name, values, variance, weight):
        edges = self.x_edges if name in NAMES[:2] else self.z_edges
        self.totals[name] += add_uniform_histogram(
            np.ascontiguousarray(values, dtype=np.float64),
            np.ascontiguousarray(variance, dtype=np.float64),
            np.ascontiguousarray(weight, dtype=np.float64),
            edges[0], edges[-1], self.counts[name], self.counts_sq[name],
        )  # fmt: skip

    def accumulate(self, u, v, w, mean_u, mean_v, mean_w, var_u, var_v, var_w, weight):
        stats = []
        n = u.shape[0]
        for p, mean, var in ((u, mean_u, var_u), (v, mean_v, var_v), (w, mean_w, var_w)):
            mean = np.broadcast_to(np.asarray(mean, dtype=np.float64), (n,))
            var = np.broadcast_to(np.asarray(var, dtype=np.float64), (n,))
            stats.append((p - mean, var))
        (du, uu), (dv, vv), (dw, oo) = stats
        br2 = self.beta * self.radius**2
        translational = uu + vv
        temperature = uu + vv + br2 * oo
        with np.errstate(invalid="ignore", divide="ignore"):
            X = np.sqrt((du * du + dv * dv) / translational)
            X_tot = np.sqrt((du * du + dv * dv + br2 * dw * dw) / temperature)
            self._add("f_X", X, translational, weight)
            self._add("f_total", X_tot, temperature, weight)
            self._add("f_u", du / np.sqrt(uu), uu, weight)
            self._add("f_v", dv / np.sqrt(vv), vv, weight)
            self._add("f_w", dw / np.sqrt(oo), oo, weight)
        return self

    def accumulate_strips(self, y, u, v, w, edges, strip_moments, period=None):
        mean_u, mean_v, mean_w, uu, vv, oo, _ = strip_moments
        if period is not None:
            y, u, v, w, _ = with_periodic_images(y, u, v, w, period, self.radius)
        disk, strip, weight = strip_weights_coo(y, edges, self.radius)
        return self.accumulate(u[disk], v[disk], w[disk], mean_u[strip], mean_v[strip],
                               mean_w[strip], uu[strip], vv[strip], oo[strip], weight)  # fmt: skip


# ---------------------------------------------------------------------------- angles


@njit
def collision_angle(dx, dy):
    theta = math.atan2(dy, dx)
    half_pi = 0.5 * math.pi
    if theta > half_pi:
        theta -= math.pi
    elif theta <= -half_pi:
        theta += math.pi
    return theta


@njit
def angle_bin(theta, nbins):
    k = int(np.ceil((theta + 0.5 * math.pi) * nbins / math.pi)) - 1
    if k < 0:
        k = 0
    elif k >= nbins:
        k = nbins - 1
    return k


@njit
def contact_angle_counts(x, y, lx, ly, periodic_y, contact, tol, nbins):
    _, _, dx, dy = pairs_within(x, y, lx, ly, periodic_y, contact + tol)
    counts = np.zeros(nbins, dtype=np.int64)
    for k in range(dx.shape[0]):
        r = math.sqrt(dx[k] * dx[k] + dy[k] * dy[k])
        if abs(r - contact) <= tol:
            counts[angle_bin(collision_angle(dx[k], dy[k]), nbins)] += 1
    return counts


# ---------------------------------------------------------------------------- pairs


@njit
def _overlap(a0, a1, b0, b1):
    return max(0.0, min(a1, b1) - max(a0, b0))


@njit
def normal_parallel_counts(
    x, y, length, y_mid, test_halfwidth, layer_halfwidth, y_lo, y_hi, r_max, nbins
):
    n = y.shape[0]
    order = np.argsort(y)
    ys = y[order]
    dr = r_max / nbins
    window = max(r_max, layer_halfwidth)
    counts_y = np.zeros(nbins, dtype=np.int64)
    counts_x = np.zeros(nbins, dtype=np.int64)
    avail_y = np.zeros(nbins)
    band = 0.0
    n_test = 0
    for i in range(n):
        y0 = y[i]
        if not abs(y0 - y_mid) < test_halfwidth:
            continue
        n_test += 1
        up = y_hi - y0
        down = y0 - y_lo
        for k in range(nbins):
            s0 = k * dr
            s1 = (k + 1) * dr
            avail_y[k] += _overlap(s0, s1, 0.0, up) + _overlap(s0, s1, 0.0, down)
        band += _overlap(y0 - layer_halfwidth, y0 + layer_halfwidth, y_lo, y_hi)
        lo = np.searchsorted(ys, y0 - window, side="left")
        hi = np.searchsorted(ys, y0 + window, side="right")
        x0 = x[i]
        for s in range(lo, hi):
            j = order[s]
            if j == i:
                continue
            dy = abs(ys[s] - y0)
            if dy < r_max:
                counts_y[min(int(dy / dr), nbins - 1)] += 1
            if dy < layer_halfwidth:
                dx = x[j] - x0
                dx = abs(dx - length * np.round(dx / length))
                if dx < r_max:
                    counts_x[min(int(dx / dr), nbins - 1)] += 1
    return counts_y, counts_x, avail_y, band, n_test


class PairCorrelation:
    """The former accumulation of :class:`granflow.measure.PairCorrelation`."""

    def __init__(self, bins, r_max, radius=1.0):
        self.bins, self.r_max, self.radius = bins, r_max, radius
        self.test_halfwidth = self.layer_halfwidth = 2.0 * radius
        self.counts_y = np.zeros(bins, dtype=np.int64)
        self.counts_x = np.zeros(bins, dtype=np.int64)
        self.area_y = np.zeros(bins)
        self.area_x = 0.0
        self.n_test = 0
        self.band_area = 0.0

    def accumulate(self, x, y, length, height):
        y_lo, y_hi = self.radius, height - self.radius
        y_mid = 0.5 * height
        counts_y, counts_x, avail_y, band, n_test = normal_parallel_counts(
            x, y, length, y_mid, self.test_halfwidth, self.layer_halfwidth, y_lo, y_hi,
            self.r_max, self.bins,
        )  # fmt: skip
        self.counts_y += counts_y
        self.counts_x += counts_x
        self.area_y += length * avail_y
        self.area_x += 2.0 * band * (self.r_max / self.bins)
        self.n_test += n_test
        test_band = max(
            0.0, min(y_mid + self.test_halfwidth, y_hi) - max(y_mid - self.test_halfwidth, y_lo)
        )
        self.band_area += length * test_band
        return self


@njit
def radial_counts(x, y, lx, ly, r_min, r_max, nbins):
    ncx, ncy, _, _, start, order, cell_of = build_cells(x, y, lx, ly, True, r_max)
    counts = np.zeros(nbins, dtype=np.int64)
    dr = (r_max - r_min) / nbins
    reach_x = 1 if ncx >= 3 else 0
    reach_y = 1 if ncy >= 3 else 0
    r_min2 = r_min * r_min
    r_max2 = r_max * r_max
    for i in range(x.shape[0]):
        cx = cell_of[i] % ncx
        cy = cell_of[i] // ncx
        for oy in range(-reach_y, reach_y + 1):
            ky = (cy + oy) % ncy
            for ox in range(-reach_x, reach_x + 1):
                c = ky * ncx + (cx + ox) % ncx
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    if j == i:
                        continue
                    dx = x[j] - x[i]
                    dx -= lx * np.round(dx / lx)
                    dy = y[j] - y[i]
                    dy -= ly * np.round(dy / ly)
                    r2 = dx * dx + dy * dy
                    if r2 < r_min2 or r2 >= r_max2:
                        continue
                    k = int((math.sqrt(r2) - r_min) / dr)
                    counts[min(max(k, 0), nbins - 1)] += 1
    return counts
