r"""Velocity and collision-angle distributions (Campbell & Brennen 1985, sections 4 and 6).

Velocity distribution (eq. 6). The abscissa is the deviation of a disk's velocity from the
local mean, scaled by the translational part of the local temperature,

.. math::

    X = \left[\frac{(u - \langle u\rangle)^2 + (v - \langle v\rangle)^2}
                   {\langle u'^2\rangle + \langle v'^2\rangle}\right]^{1/2}.

The paper prints :math:`v^2` in the numerator: in Couette flow :math:`\langle v\rangle = 0`
and the two agree; :math:`v - \langle v\rangle` is used here so that the definition holds
for any flow. If :math:`u'` and :math:`v'` are independent Gaussians of equal variance, X
has the two-dimensional Maxwellian density :math:`f(X) = 2X\exp(-X^2)`.

Collision angle. :math:`\theta` is the inclination of the line of centres to the flow
direction +x, folded into :math:`(-\pi/2, \pi/2]` (the line is undirected); P(theta) is
normalised so that :math:`\int_{-\pi/2}^{\pi/2} P\,d\theta = 1`, so an isotropic gas has
:math:`P = 1/\pi` (section 6).
"""

from __future__ import annotations

import math

import numpy as np

from granflow._jit import njit
from granflow.engine import K_T, K_U, K_V, K_W, K_X, K_Y
from granflow.measure._bins import EDGE_SLACK, UNDECIDED, product_bin
from granflow.measure._cells import CellScratch, fill_cells
from granflow.measure._records import centre, records
from granflow.measure.strips import (
    StripSnapshot,
    _as_float_array,
    _positive,
    _scaled_edges,
    segment_fraction,
    strip_below,
    strip_scale,
    strip_y,
)

__all__ = [
    "CollisionAngleHistogram",
    "VelocityDistribution",
    "angle_bin",
    "collision_angle",
    "collision_angles",
    "contact_pair_distribution",
    "plot_angle_distribution",
    "plot_velocity_distribution",
]


# --------------------------------------------------------------------------------------
# reference densities (those of granflow.theory, stated here so that neither plots nor the
# import of this module need it, nor scipy behind it)
# --------------------------------------------------------------------------------------


def maxwellian_x(x):
    """2-D Maxwellian density of X (eq. 6): f(X) = 2 X exp(-X^2), X >= 0."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x >= 0.0, 2.0 * x * np.exp(-(x**2)), 0.0)


def maxwellian_component(c):
    """Unit normal density exp(-c^2/2)/sqrt(2 pi) of a component scaled by its rms."""
    c = np.asarray(c, dtype=np.float64)
    return np.exp(-0.5 * c**2) / math.sqrt(2.0 * math.pi)


def maxwellian_total(x):
    """X_tot density with equipartition: 3 sqrt(6/pi) X^2 exp(-3 X^2/2), X >= 0."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x >= 0.0, 3.0 * math.sqrt(6.0 / math.pi) * x**2 * np.exp(-1.5 * x**2), 0.0)


# --------------------------------------------------------------------------------------
# velocity distribution
# --------------------------------------------------------------------------------------

_VELOCITY_VARIABLES = {
    "f_X": ("X", "density of X = |c'| / sqrt(<u'^2> + <v'^2>) (eq. 6)"),
    "f_total": ("X", "density of X_tot = sqrt((u'^2 + v'^2 + beta R^2 w'^2) / T)"),
    "f_u": ("z", "density of (u - <u>) / sqrt(<u'^2>)"),
    "f_v": ("z", "density of (v - <v>) / sqrt(<v'^2>)"),
    "f_w": ("z", "density of (w - <w>) / sqrt(<w'^2>)"),
}


_NAMES = tuple(_VELOCITY_VARIABLES)  # the rows of the count tables, in this order
_F_X, _F_TOTAL, _F_U, _F_V, _F_W = range(5)


@njit(inline="always")
def _bin(value, variance, weight, lo, hi, width, nbins, counts, counts_sq, row):
    """Add one weighted value to row ``row`` of ``counts`` (and its square to ``counts_sq``):
    ``nbins`` equal bins of [lo, hi] of width ``width``, the right edge closed (as numpy's last
    bin). A value whose variance is not positive and finite is skipped. Returns the weight
    counted (0 if skipped), including a value outside the range."""
    if not (variance > 0.0 and np.isfinite(variance) and np.isfinite(value)):
        return 0.0
    if value < lo or value > hi:
        return weight
    b = int((value - lo) / width)
    if b >= nbins:
        b = nbins - 1
    counts[row, b] += weight
    counts_sq[row, b] += weight * weight
    return weight


@njit
def _add_uniform_histogram(values, variance, weight, lo, hi, nbins, counts, counts_sq, row):
    """:func:`_bin` of each entry; returns the total weight counted."""
    width = (hi - lo) / nbins
    total = 0.0
    for k in range(values.shape[0]):
        total += _bin(values[k], variance[k], weight[k], lo, hi, width, nbins, counts,
                      counts_sq, row)  # fmt: skip
    return total


# Columns of the strip-local values: <u>, <v>, <w>, <u'^2>, <v'^2>, <w'^2>.
_MU, _MV, _MW, _VU, _VV, _VW = range(6)


@njit
def _local_values(sums, moments, br2, local):
    """Per strip: the values and reciprocals every disk in it is scaled with (columns
    <u>, <v>, <w>, <u'^2>, <v'^2>, <w'^2>, then <u'^2> + <v'^2>, T, their reciprocals, the
    three r.m.s. and their reciprocals). With ``sums`` of the strips' shape the moments
    are found from them first (as ``strips._moments``)."""
    for k in range(local.shape[0]):
        if sums.shape[0] > 0:
            weight = sums[k, 0]
            inv = 1.0 / weight if weight > 0.0 else np.nan
            for c in range(3):
                mean = sums[k, 1 + c] * inv
                var = sums[k, 4 + c] * inv - mean * mean
                if var < 0.0:  # round-off can leave a vanishing variance a few ulp below 0
                    var = 0.0
                moments[k, c] = mean
                moments[k, 3 + c] = var
        for c in range(6):
            local[k, c] = moments[k, c]
        uu, vv, oo = moments[k, _VU], moments[k, _VV], moments[k, _VW]
        local[k, 6] = uu + vv
        local[k, 7] = uu + vv + br2 * oo
        local[k, 8] = 1.0 / local[k, 6]
        local[k, 9] = 1.0 / local[k, 7]
        for c in range(3):
            rms = np.sqrt(moments[k, 3 + c])
            local[k, 10 + c] = rms
            local[k, 13 + c] = 1.0 / rms


_NLOCAL = 16


@njit
def _strip_velocity_sample(kin, now, wrap_x, wrap_y, edges, radius, period, sums, moments,
                           local, br2, x_max, nbins, counts, counts_sq, totals, added,
                           entry_disk, entry_strip, entry_weight):  # fmt: skip
    """One sampling time of the strip-scaled distributions (see
    :meth:`VelocityDistribution.accumulate_strips`): each disk in every strip it overlaps,
    with its area fraction as weight and the strip's means and fluctuations as the local
    values; X and X_tot over ``nbins`` bins of [0, x_max], the components over ``2 nbins`` of
    [-x_max, x_max]. Returns 0, or the number of (disk, strip) entries when ``entry_*`` cannot
    hold them (nothing counted).

    With ``sums`` of the strips' shape, this instant's strip sums are computed into it (as
    :func:`granflow.measure.strips._strip_sums`, in the same order) and the ``moments``
    (columns ``_MU`` ... ``_VW``) from them; with an empty ``sums`` the ``moments`` are
    given. The weight each distribution counted is added to ``totals`` at the end.
    ``local``, ``added`` and ``entry_*`` are scratch.
    """
    m = _strip_entries(kin, now, wrap_x, wrap_y, edges, radius, period, sums, entry_disk,
                       entry_strip, entry_weight)  # fmt: skip
    if m > entry_weight.shape[0]:
        return m
    _local_values(sums, moments, br2, local)
    _bin_all_entries(m, entry_disk, entry_strip, entry_weight, kin, local, br2, x_max, nbins,
                     counts, counts_sq, totals)  # fmt: skip
    return 0


@njit
def _strip_entries(kin, now, wrap_x, wrap_y, edges, radius, period, sums, entry_disk,
                   entry_strip, entry_weight):  # fmt: skip
    """The (disk, strip, area fraction) entries of the instant ``now``, in the order of
    :func:`granflow.measure.strips._strip_sums`, into ``entry_*``; with ``sums`` of the
    strips' shape, that instant's strip sums too, the same to the last bit as ``_strip_sums``
    gives them (the same additions in the same order), so that a profile sample and a
    distribution sample of one instant need one pass. Returns the number of entries; where
    that is more than ``entry_*`` hold, only as many as they hold are written."""
    nstrips = edges.shape[0] - 1
    capacity = entry_weight.shape[0]
    with_sums = sums.shape[0] > 0
    if with_sums:
        sums[:, :] = 0.0
    scale = strip_scale(edges)
    m = 0
    for image in range(3 if period > 0.0 else 1):
        for i in range(kin.shape[0]):
            _, y = centre(kin[i, K_X], kin[i, K_Y], kin[i, K_U], kin[i, K_V], kin[i, K_T], now,
                          wrap_x, wrap_y)  # fmt: skip
            y = strip_y(y, period, image, radius)
            if y != y:  # no image of this disk on that side
                continue
            u, v, w = kin[i, K_U], kin[i, K_V], kin[i, K_W]
            # (written out: a call passing the arrays costs more than this work, measured)
            k = strip_below(edges, y - radius, scale)
            f_low = segment_fraction(edges[k] - y, radius)
            while k < nstrips and edges[k] < y + radius:
                f_up = segment_fraction(edges[k + 1] - y, radius)
                wt = f_up - f_low
                f_low = f_up
                if wt > 0.0:
                    if m < capacity:
                        entry_disk[m] = i
                        entry_strip[m] = k
                        entry_weight[m] = wt
                    m += 1
                    if with_sums:
                        sums[k, 0] += wt
                        sums[k, 1] += wt * u
                        sums[k, 2] += wt * v
                        sums[k, 3] += wt * w
                        sums[k, 4] += wt * u * u
                        sums[k, 5] += wt * v * v
                        sums[k, 6] += wt * w * w
                        sums[k, 7] += wt * u * v
                k += 1
    return m


@njit
def _bin_all_entries(m, entry_disk, entry_strip, entry_weight, kin, local, br2, x_max, nbins,
                     counts, counts_sq, totals):  # fmt: skip
    """Bin the first ``m`` (disk, strip, weight) entries in all five distributions (X, X_tot,
    then the u, v, w components) with the strips' ``local`` values, in one pass over the
    entries; add the weight each counted to ``totals``. Each bin is found from products where
    that is sure to be the quotients' bin (:mod:`granflow.measure._bins`), else as
    :func:`_bin` finds it; a strip whose variance is zero skips its disks (as :func:`_bin`).
    Each distribution's bins and total receive the entries' weights in the entries' order,
    as five passes, one per distribution, would add them."""
    width_x = x_max / nbins  # [0, x_max] over nbins: X and X_tot
    inv_x = 1.0 / width_x
    slack_x = EDGE_SLACK * (2.0 * x_max + 0.0 + x_max) * inv_x
    width_c = (x_max - -x_max) / (2 * nbins)  # [-x_max, x_max] over 2 nbins: the components
    inv_c = 1.0 / width_c
    slack_c = EDGE_SLACK * (2.0 * x_max + x_max + x_max) * inv_c
    t0 = t1 = t2 = t3 = t4 = 0.0
    for e in range(m):
        i = entry_disk[e]
        k = entry_strip[e]
        wt = entry_weight[e]
        du = kin[i, K_U] - local[k, _MU]
        dv = kin[i, K_V] - local[k, _MV]
        dw = kin[i, K_W] - local[k, _MW]
        uv2 = du * du + dv * dv
        for h in range(5):
            if h == _F_X:
                var = local[k, 6]
            elif h == _F_TOTAL:
                var = local[k, 7]
            else:
                var = local[k, 3 + h - _F_U]
            if not (var > 0.0 and np.isfinite(var)):
                continue
            if h == _F_X:
                c2 = uv2
                approx = np.sqrt(c2 * local[k, 8])
                lo, hi, nb, width, inv_width, slack = 0.0, x_max, nbins, width_x, inv_x, slack_x
            elif h == _F_TOTAL:
                c2 = uv2 + br2 * dw * dw
                approx = np.sqrt(c2 * local[k, 9])
                lo, hi, nb, width, inv_width, slack = 0.0, x_max, nbins, width_x, inv_x, slack_x
            else:
                c = h - _F_U
                c2 = du if c == 0 else (dv if c == 1 else dw)
                approx = c2 * local[k, 13 + c]
                lo, hi, nb = -x_max, x_max, 2 * nbins
                width, inv_width, slack = width_c, inv_c, slack_c
            b = product_bin((approx - lo) * inv_width, nb, slack)
            if b >= 0:
                counts[h, b] += wt
                counts_sq[h, b] += wt * wt
                added = wt
            elif b != UNDECIDED:
                added = wt  # outside the range: counted in the total only
            else:  # the exact quotient decides
                if h <= _F_TOTAL:
                    value = np.sqrt(c2 / var)
                else:
                    value = c2 / local[k, 10 + h - _F_U]
                added = _bin(value, var, wt, lo, hi, width, nb, counts, counts_sq, h)
            if h == 0:
                t0 += added
            elif h == 1:
                t1 += added
            elif h == 2:
                t2 += added
            elif h == 3:
                t3 += added
            else:
                t4 += added
    totals[0] += t0
    totals[1] += t1
    totals[2] += t2
    totals[3] += t3
    totals[4] += t4


def _weighted_mean_var(p, weight):
    total = weight.sum()
    if total <= 0.0:
        return np.nan, np.nan
    mean = (weight * p).sum() / total
    return mean, max((weight * p * p).sum() / total - mean * mean, 0.0)


class VelocityDistribution:
    r"""Distributions of the scaled velocity fluctuations (section 4, eq. 6).

    Parameters
    ----------
    bins : int
        Number of bins of X and X_tot over [0, x_max]; the components use 2 * bins bins
        over [-x_max, x_max] (the same width).
    x_max : float
        Upper end of the range of X (> 0).
    beta, radius : float
        Inertia factor and disk radius, for X_tot.

    Notes
    -----
    At each sampling time every disk contributes, with weight :math:`w_i` (1, or its area
    fraction in a strip), the values

    * :math:`X` of eq. (6) with :math:`v - \langle v\rangle` for :math:`v`;
    * :math:`z_u = u'/\langle u'^2\rangle^{1/2}`, and likewise :math:`z_v, z_w`;
    * :math:`X_{tot} = [(u'^2 + v'^2 + \beta R^2 w'^2)/T]^{1/2}`, T of eq. (2);

    with the local means and fluctuations of that instant. As the paper prescribes, after
    the sampling period the sum in each bin is divided by the total counted (including
    values beyond the range) and by the bin width: :math:`f_k = N_k / (N\,\Delta)`, so f
    is a probability density and :math:`\int f = 1` when the range covers every value.
    The error columns are the Poisson estimates :math:`\sqrt{\sum w_i^2}/(N\Delta)`.
    A disk whose local variance is zero (or NaN, an empty strip) is left out of the
    distribution that would divide by it.
    """

    def __init__(self, bins=40, x_max=4.0, beta=0.5, radius=1.0):
        if isinstance(bins, bool) or int(bins) != bins or int(bins) < 1:
            raise ValueError(f"bins must be an integer >= 1, got {bins!r}")
        self.bins = int(bins)
        x_max = float(x_max)
        if not np.isfinite(x_max) or x_max <= 0.0:
            raise ValueError(
                f"x_max must be > 0: the range [0, x_max] of X = |c'|/sqrt(<c'^2>) >= 0 "
                f"would exclude every value, got {x_max!r}"
            )
        self.x_max = x_max
        beta = float(beta)
        if not (0.0 <= beta <= 1.0):
            raise ValueError(f"beta (I / m R^2) must lie in [0, 1], got {beta!r}")
        self.beta = beta
        self.radius = _positive("radius", radius)
        self.x_edges = np.linspace(0.0, x_max, self.bins + 1)
        self.z_edges = np.linspace(-x_max, x_max, 2 * self.bins + 1)
        self.reset()

    def reset(self):
        """Forget every sample."""
        # one row per distribution (in the order of _VELOCITY_VARIABLES; X and X_tot use the
        # first ``bins`` columns), filled in place by the compiled kernels
        self._count_table = np.zeros((len(_NAMES), 2 * self.bins))
        self._count_sq_table = np.zeros((len(_NAMES), 2 * self.bins))
        self._total_table = np.zeros(len(_NAMES))
        self._n_samples = 0
        self._scratch = None  # a sample's strip sums and moments, kept between samples
        self._added = np.zeros(len(_NAMES))
        return self

    def __setstate__(self, state):
        # a state pickled with one array per distribution (dicts by name)
        if "_counts" in state:
            counts, counts_sq, totals = (state.pop(k) for k in ("_counts", "_counts_sq", "_totals"))
            shape = (len(_NAMES), 2 * state["bins"])
            state["_count_table"] = np.zeros(shape)
            state["_count_sq_table"] = np.zeros(shape)
            state["_total_table"] = np.array([totals[name] for name in _NAMES], dtype=float)
            for row, name in enumerate(_NAMES):
                state["_count_table"][row, : counts[name].size] = counts[name]
                state["_count_sq_table"][row, : counts_sq[name].size] = counts_sq[name]
            state["_scratch"] = None
            state["_added"] = np.zeros(len(_NAMES))
        self.__dict__.update(state)

    def _nbins(self, name):
        return self.bins if _VELOCITY_VARIABLES[name][0] == "X" else 2 * self.bins

    @property
    def _counts(self):
        """Summed weights per bin, by distribution (views of the count table)."""
        return {n: self._count_table[r, : self._nbins(n)] for r, n in enumerate(_NAMES)}

    @property
    def _counts_sq(self):
        """Summed squared weights per bin, by distribution."""
        return {n: self._count_sq_table[r, : self._nbins(n)] for r, n in enumerate(_NAMES)}

    @property
    def _totals(self):
        """Total weight counted (including values beyond the range), by distribution."""
        return {n: float(self._total_table[r]) for r, n in enumerate(_NAMES)}

    @property
    def n_samples(self):
        """Number of snapshots accumulated."""
        return self._n_samples

    def _add(self, name, values, variance, weight):
        row = _NAMES.index(name)
        edges = self.x_edges if _VELOCITY_VARIABLES[name][0] == "X" else self.z_edges
        self._total_table[row] += _add_uniform_histogram(
            np.ascontiguousarray(values, dtype=np.float64),
            np.ascontiguousarray(variance, dtype=np.float64),
            np.ascontiguousarray(weight, dtype=np.float64),
            edges[0], edges[-1], self._nbins(name), self._count_table, self._count_sq_table, row,
        )  # fmt: skip

    def accumulate(
        self,
        u,
        v,
        w,
        mean_u=None,
        mean_v=None,
        mean_w=None,
        var_u=None,
        var_v=None,
        var_w=None,
        weight=None,
    ):
        """Add one sampling time; returns self.

        ``u, v, w`` are the disks' velocities and spins. The local means ``mean_*`` and
        fluctuations ``var_*`` (<u'^2>, <v'^2>, <w'^2>; not multiplied by beta R^2) are
        per-disk arrays or scalars. Left as None, they are the (weighted) mean and the
        eq. (1) fluctuation of this snapshot as a whole: the right choice for a uniform
        system. ``weight`` (default 1 per disk) is the disk's count, e.g. its area
        fraction in a strip. See :meth:`accumulate_strips` for strip-local values.
        """
        u = _as_float_array("u", u)
        n = u.shape[0]
        v = _as_float_array("v", v, n)
        w = _as_float_array("w", w, n)
        weight = np.ones(n) if weight is None else _as_float_array("weight", weight, n)
        if np.any(weight < 0.0):
            raise ValueError("weight must be >= 0 for every disk")
        stats = []
        for p, mean, var in ((u, mean_u, var_u), (v, mean_v, var_v), (w, mean_w, var_w)):
            if mean is None:
                mean, own_var = _weighted_mean_var(p, weight)
                var = own_var if var is None else var
            elif var is None:
                # fluctuation about the given mean, with the same weights (eq. 1)
                var = (weight * (p - mean) ** 2).sum() / weight.sum()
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
        self._n_samples += 1
        return self

    def accumulate_strips(self, y, u, v, w, snapshot):
        """Add one sampling time scaled with the instantaneous strip values; returns self.

        ``snapshot`` is :meth:`StripProfiles.instantaneous` of the same disks. Each disk
        counts in every strip it overlaps, with its area fraction as weight and that strip's
        means and fluctuations as the local values (the strip averaging of section 2).
        In a cell periodic in y a disk crossing y = 0 or H counts at both sides.
        """
        if not isinstance(snapshot, StripSnapshot):
            raise ValueError("snapshot must be a StripSnapshot (StripProfiles.instantaneous)")
        y = _as_float_array("y", y)
        n = y.shape[0]
        kin = records(None, y, _as_float_array("u", u, n), _as_float_array("v", v, n),
                      _as_float_array("w", w, n))  # fmt: skip
        moments = np.column_stack(
            [snapshot.u, snapshot.v, snapshot.omega, snapshot.uu, snapshot.vv, snapshot.omega_var]
        )
        edges = np.ascontiguousarray(snapshot.edges, dtype=np.float64)
        period = 0.0 if snapshot.period is None else float(snapshot.period)
        self._sample(kin, 0.0, 0.0, 0.0, edges, period, np.empty((0, 8)), moments)
        return self

    def accumulate_records(self, kin, now, profiles, height=None):
        """Add the sampling time ``now`` of the engine's disk records ``kin``
        (``Simulation.state[S_KIN]``), scaled with the strip values of that instant in the
        strips of ``profiles`` (a :class:`StripProfiles`; ``height``: this sample's H, its
        period if periodic in y); returns self. The same sample as :meth:`accumulate_strips`
        of ``Simulation.positions()`` with ``profiles.instantaneous(...)``, in one compiled
        pass that allocates nothing."""
        height = profiles.height if height is None else height
        if not (height > 0.0 and math.isfinite(height)):
            _positive("height", height)
        if profiles.radius != self.radius:
            raise ValueError(
                f"profiles.radius = {profiles.radius} differs from this distribution's radius "
                f"= {self.radius}: the strips and the disks' weights must use the same R"
            )
        edges, sums, moments = self._strip_scratch(profiles.nstrips)
        _scaled_edges(profiles.edges_over_H, height, edges)
        period = height if profiles.periodic else 0.0
        self._sample(kin, now, 0.0, period, edges, period, sums, moments)
        return self

    def _strip_scratch(self, nstrips):
        """Edges, sums and moments of this many strips, kept between samples."""
        scratch = self._scratch
        if scratch is None or scratch["edges"].shape[0] != nstrips + 1:
            scratch = self._scratch = {
                "edges": np.empty(nstrips + 1),
                "sums": np.empty((nstrips, 8)),
                "moments": np.empty((nstrips, 6)),
                "local": np.empty((nstrips, _NLOCAL)),
                "entries": (
                    np.empty(0, dtype=np.int64),
                    np.empty(0, dtype=np.int64),
                    np.empty(0),
                ),
            }
        return scratch["edges"], scratch["sums"], scratch["moments"]

    def _sample(self, kin, now, wrap_x, wrap_y, edges, period, sums, moments):
        nstrips = edges.shape[0] - 1
        self._strip_scratch(nstrips)
        local = self._scratch["local"]
        while True:
            disk, strip, weight = self._scratch["entries"]
            needed = _strip_velocity_sample(
                kin, now, wrap_x, wrap_y, edges, self.radius, period, sums, moments, local,
                self.beta * self.radius**2, self.x_max, self.bins, self._count_table,
                self._count_sq_table, self._total_table, self._added, disk, strip, weight,
            )  # fmt: skip
            if needed == 0:
                break
            size = needed + needed // 4 + 16
            self._scratch["entries"] = (np.empty(size, dtype=np.int64),
                                        np.empty(size, dtype=np.int64), np.empty(size))  # fmt: skip
        self._n_samples += 1

    # ---------------------------------------------------------------- results
    @property
    def x_centers(self):
        """Bin centres of X and X_tot."""
        return 0.5 * (self.x_edges[1:] + self.x_edges[:-1])

    @property
    def z_centers(self):
        """Bin centres of the scaled components."""
        return 0.5 * (self.z_edges[1:] + self.z_edges[:-1])

    def density(self, name="f_X"):
        """Normalised density and its Poisson error: (counts, sqrt(sum w^2)) / (N width)."""
        if self._n_samples == 0:
            raise RuntimeError("VelocityDistribution has no samples yet: call accumulate() first")
        if name not in _VELOCITY_VARIABLES:
            raise ValueError(f"name must be one of {sorted(_VELOCITY_VARIABLES)}, got {name!r}")
        edges = self.x_edges if _VELOCITY_VARIABLES[name][0] == "X" else self.z_edges
        total = self._totals[name]
        norm = total * np.diff(edges) if total > 0.0 else np.full(edges.size - 1, np.nan)
        return self._counts[name] / norm, np.sqrt(self._counts_sq[name]) / norm

    @property
    def f_X(self):
        """Density of X (eq. 6) per bin of ``x_centers``."""
        return self.density("f_X")[0]

    @property
    def f_total(self):
        """Density of X_tot per bin of ``x_centers``."""
        return self.density("f_total")[0]

    @property
    def f_u(self):
        """Density of (u - <u>)/sqrt(<u'^2>) per bin of ``z_centers``."""
        return self.density("f_u")[0]

    @property
    def f_v(self):
        """Density of (v - <v>)/sqrt(<v'^2>) per bin of ``z_centers``."""
        return self.density("f_v")[0]

    @property
    def f_w(self):
        """Density of (w - <w>)/sqrt(<w'^2>) per bin of ``z_centers``."""
        return self.density("f_w")[0]

    def to_dataset(self):
        """The distributions (and their Poisson errors) as an :class:`xarray.Dataset`."""
        import xarray as xr

        data_vars = {}
        for name, (axis, long_name) in _VELOCITY_VARIABLES.items():
            f, err = self.density(name)
            data_vars[name] = (axis, f, {"units": "1", "long_name": long_name})
            data_vars[name + "_err"] = (
                axis,
                err,
                {"units": "1", "long_name": "Poisson error of " + long_name},
            )
            data_vars[name + "_counted"] = (
                (),
                self._totals[name],
                {"units": "1", "long_name": "total weight counted for " + name},
            )
        coords = {
            "X": ("X", self.x_centers, {"units": "1", "long_name": "bin centre of X, X_tot"}),
            "z": (
                "z",
                self.z_centers,
                {"units": "1", "long_name": "bin centre of c'/sqrt(<c'^2>)"},
            ),
        }
        attrs = {
            "title": "velocity distributions (Campbell & Brennen 1985, section 4, eq. 6)",
            "normalisation": "counts / (total counted * bin width)",
            "n_samples": self._n_samples,
            "beta": self.beta,
            "radius": self.radius,
        }
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def plot(self, quantity="X", ax=None):
        """Plot the distribution of X (default), 'total', 'u', 'v' or 'w' with its reference
        (see :func:`plot_velocity_distribution`, which draws it from :meth:`to_dataset`)."""
        return plot_velocity_distribution(self.to_dataset(), quantity, ax=ax)


_VELOCITY_QUANTITIES = {"X": "f_X", "total": "f_total", "u": "f_u", "v": "f_v", "w": "f_w"}


def plot_velocity_distribution(ds, quantity="X", ax=None, *, label="measured", reference=True,
                               **style):  # fmt: skip
    """Plot a velocity distribution of ``ds`` (:meth:`VelocityDistribution.to_dataset` or a
    ``results.nc``): X (default), 'total', 'u', 'v' or 'w', with its Poisson error bars
    (``f_*_err``) and, with ``reference=True``, its reference density: the 2-D Maxwellian
    2 X exp(-X^2) for X (eq. 6), the standard normal density for the components and the
    equipartition form for X_tot. ``style`` goes to :meth:`matplotlib.axes.Axes.errorbar`.
    Returns the axes."""
    if quantity not in _VELOCITY_QUANTITIES:
        allowed = sorted(_VELOCITY_QUANTITIES)
        raise ValueError(f"quantity must be one of {allowed}, got {quantity!r}")
    name = _VELOCITY_QUANTITIES[quantity]
    if name not in ds.variables:
        raise ValueError(f"the dataset has no velocity distribution {name!r}")
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots()
    axis = _VELOCITY_VARIABLES[name][0]
    centers = np.asarray(ds[axis].values, dtype=np.float64)
    half = 0.5 * (centers[1] - centers[0]) if centers.size > 1 else 0.5 * abs(centers[0])
    x_max = float(centers[-1] + half)
    f = np.asarray(ds[name].values, dtype=np.float64)
    err = ds.get(name + "_err")
    yerr = None if err is None else np.asarray(err.values, dtype=np.float64)
    style = {"fmt": "o", "markersize": 3, **style}
    ax.errorbar(centers, f, yerr=yerr, label=label, **style)
    if axis == "X":
        xlabel = r"$X$" if quantity == "X" else r"$X_{tot}$"
    else:
        xlabel = rf"$({quantity} - \langle {quantity}\rangle)/\langle {quantity}'^2\rangle^{{1/2}}$"
    if reference:
        if axis == "X":
            fine = np.linspace(0.0, x_max, 400)
            ref = maxwellian_x(fine) if quantity == "X" else maxwellian_total(fine)
            ref_label = r"$2X\exp(-X^2)$" if quantity == "X" else "equipartition"
        else:
            fine = np.linspace(-x_max, x_max, 400)
            ref, ref_label = maxwellian_component(fine), "Gaussian"
        ax.plot(fine, ref, "k-", label=ref_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("probability density")
    ax.legend()
    return ax


# --------------------------------------------------------------------------------------
# collision angles
# --------------------------------------------------------------------------------------


@njit
def collision_angle(dx, dy):
    """Angle of the line of centres (dx, dy) to +x, folded into (-pi/2, pi/2].

    The line of centres has no direction, so theta and theta +- pi are the same collision:
    (1, 1) and (-1, -1) give pi/4, (-1, 1) gives -pi/4, (0, -1) gives pi/2.
    """
    theta = math.atan2(dy, dx)
    half_pi = 0.5 * math.pi
    if theta > half_pi:
        theta -= math.pi
    elif theta <= -half_pi:
        theta += math.pi
    return theta


@njit
def angle_bin(theta, nbins):
    """Bin of theta among ``nbins`` equal bins of (-pi/2, pi/2], each closed on the right.

    Bin k holds (-pi/2 + k pi/nbins, -pi/2 + (k + 1) pi/nbins]; values outside the range
    are clamped to the first or last bin.
    """
    k = int(np.ceil((theta + 0.5 * math.pi) * nbins / math.pi)) - 1
    if k < 0:
        k = 0
    elif k >= nbins:
        k = nbins - 1
    return k


@njit
def collision_angles(dx, dy):
    """:func:`collision_angle` of each pair of arrays ``dx, dy``."""
    out = np.empty(dx.shape[0])
    for i in range(dx.shape[0]):
        out[i] = collision_angle(dx[i], dy[i])
    return out


@njit
def _angle_counts(theta, nbins):
    counts = np.zeros(nbins, dtype=np.int64)
    for i in range(theta.shape[0]):
        counts[angle_bin(theta[i], nbins)] += 1
    return counts


class CollisionAngleHistogram:
    r"""P(theta) from per-bin collision counts (section 6, figures 14 and 15).

    Parameters
    ----------
    bins : int
        Number of equal bins of (-pi/2, pi/2] (as in :func:`angle_bin`).
    kind : {"collision", "contact"}
        "collision" for counts of collisions (P(theta), a collision-frequency distribution),
        "contact" for counts of pairs in contact (the pair distribution g(theta)).

    Notes
    -----
    With :math:`N_k` the counts in bin k, :math:`N = \sum_k N_k` and
    :math:`\Delta\theta = \pi/\text{bins}`, :math:`P_k = N_k / (N \Delta\theta)`, so that
    :math:`\sum_k P_k \Delta\theta = 1` over (-pi/2, pi/2] and an isotropic gas gives
    :math:`P = 1/\pi`. The counts themselves are accumulated inside the compiled event loop
    with :func:`collision_angle` and :func:`angle_bin`.
    """

    def __init__(self, bins, kind="collision"):
        if isinstance(bins, bool) or int(bins) != bins or int(bins) < 1:
            raise ValueError(f"bins must be an integer >= 1, got {bins!r}")
        if kind not in ("collision", "contact"):
            raise ValueError(f"kind must be 'collision' or 'contact', got {kind!r}")
        self.bins = int(bins)
        self.kind = kind
        self.bin_edges = np.linspace(-0.5 * np.pi, 0.5 * np.pi, self.bins + 1)
        self.reset()

    def reset(self):
        """Forget every count."""
        self._counts = np.zeros(self.bins, dtype=np.int64)
        self._scratch = None  # centres and cells of the contact pairs, kept between samples
        return self

    @property
    def bin_centers(self):
        """Bin centres (radians)."""
        return 0.5 * (self.bin_edges[1:] + self.bin_edges[:-1])

    @property
    def counts(self):
        """Raw counts per bin."""
        return self._counts.copy()

    def accumulate(self, counts):
        """Add raw per-bin counts (length ``bins``, non-negative integers); returns self."""
        counts = np.asarray(counts)
        if counts.shape != (self.bins,):
            raise ValueError(f"counts must have shape ({self.bins},), got {counts.shape}")
        if np.any(counts < 0) or np.any(counts != np.round(counts)):
            raise ValueError("counts must be non-negative integers")
        self._counts += counts.astype(np.int64)
        return self

    def accumulate_contact_records(self, kin, now, length, y_min, y_max, contact_tol,
                                   radius=1.0, period_y=None):  # fmt: skip
        """Add the contact pairs of the engine's disk records ``kin`` at time ``now``
        (:func:`contact_pair_distribution` of the disks with centres in [y_min, y_max], e.g. the
        bulk, at positions wrapped as ``Simulation.positions`` wraps them), counted in place;
        returns self."""
        if not (contact_tol > 0.0 and math.isfinite(contact_tol)):
            _positive("contact_tol", contact_tol)
        _check_contact(length, contact_tol, radius, period_y)
        periodic_y = period_y is not None
        ly = float(period_y) if periodic_y else 1.0
        if getattr(self, "_scratch", None) is None:  # (None in a state pickled without it)
            self._scratch = CellScratch()
        self._scratch.ready(kin.shape[0]).run(
            _contact_counts, kin, now, length, ly if periodic_y else 0.0, y_min, y_max, length,
            ly, periodic_y, 2.0 * radius, contact_tol, self._counts,
        )  # fmt: skip
        return self

    def accumulate_angles(self, theta):
        """Bin angles theta (already folded into (-pi/2, pi/2]); returns self."""
        theta = _as_float_array("theta", theta)
        self._counts += _angle_counts(theta, self.bins)
        return self

    @property
    def P(self):
        """Normalised distribution N_k / (N dtheta) (integrates to 1 over (-pi/2, pi/2])."""
        total = self._counts.sum()
        if total == 0:
            raise RuntimeError("CollisionAngleHistogram has no counts yet: call accumulate()")
        return self._counts / (total * (np.pi / self.bins))

    @property
    def P_err(self):
        """Poisson error of :attr:`P`, sqrt(N_k) / (N dtheta)."""
        return np.sqrt(self._counts) / (self._counts.sum() * (np.pi / self.bins))

    def to_dataset(self):
        """P(theta) (named g for contact pairs), its error and the counts as a Dataset."""
        import xarray as xr

        name = "P" if self.kind == "collision" else "g"
        long_name = (
            "collision-angle distribution P(theta)"
            if self.kind == "collision"
            else "contact pair distribution g(theta)"
        )
        data_vars = {
            name: ("theta", self.P, {"units": "1/rad", "long_name": long_name}),
            name + "_err": ("theta", self.P_err, {"units": "1/rad", "long_name": "Poisson error"}),
            "counts": ("theta", self._counts, {"units": "1", "long_name": "raw counts per bin"}),
        }
        coords = {
            "theta": (
                "theta",
                self.bin_centers,
                {"units": "rad", "long_name": "angle of the line of centres to +x"},
            )
        }
        attrs = {
            "title": "collision-angle distribution (Campbell & Brennen 1985, section 6)",
            "normalisation": "counts / (total * bin width); integrates to 1 over (-pi/2, pi/2]",
            "kind": self.kind,
        }
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def plot(self, ax=None, s=None, s_prime=None):
        """Plot P(theta) in degrees, with the isotropic value 1/pi and, given the shear
        parameters S and S' (eq. 4, 5), Savage & Jeffrey's curve: eq. (10) for collisions,
        eq. (9) for contacts (theta counter-clockwise, as measured here). Drawn by
        :func:`plot_angle_distribution` from :meth:`to_dataset`."""
        return plot_angle_distribution(self.to_dataset(), self.kind, ax=ax, s=s, s_prime=s_prime)


def plot_angle_distribution(ds, kind="collision", ax=None, *, s=None, s_prime=None,
                            clockwise=False, label="measured", isotropic=True,
                            theory_style=None, **style):  # fmt: skip
    """Plot P(theta) (``kind="collision"``, variable ``P``) or g(theta) (``"contact"``,
    variable ``g``) of ``ds`` (:meth:`CollisionAngleHistogram.to_dataset` or a ``results.nc``)
    in degrees, with its Poisson error bars (``P_err``, ``g_err``).

    ``isotropic`` draws the uniform value 1/pi; given ``s_prime`` (and ``s`` for P), Savage &
    Jeffrey's curve is drawn too, eq. (10) for P and eq. (9) for g (``theory_style`` is passed
    to its line). ``clockwise=True`` draws theta measured clockwise from +x, as the paper does:
    each value is drawn at -theta, and the theory in the same convention. ``style`` goes to
    :meth:`matplotlib.axes.Axes.errorbar`. Returns the axes.
    """
    if kind not in ("collision", "contact"):
        raise ValueError(f"kind must be 'collision' or 'contact', got {kind!r}")
    name = "P" if kind == "collision" else "g"
    if name not in ds.variables:
        raise ValueError(f"the dataset has no {name}(theta)")
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots()
    sign = -1.0 if clockwise else 1.0
    deg = sign * np.degrees(np.asarray(ds["theta"].values, dtype=np.float64))
    order = np.argsort(deg)
    values = np.asarray(ds[name].values, dtype=np.float64)[order]
    err = ds.get(name + "_err")
    yerr = None if err is None else np.asarray(err.values, dtype=np.float64)[order]
    style = {"fmt": "o-", "markersize": 3, **style}
    ax.errorbar(deg[order], values, yerr=yerr, label=label, **style)
    if isotropic:
        ax.axhline(1.0 / np.pi, color="k", linestyle=":", label=r"isotropic $1/\pi$")
    if s_prime is not None and np.isfinite(s_prime):
        from granflow import theory

        th = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 361)
        if kind == "collision":
            curve = theory.savage_jeffrey_p(th, s, s_prime, clockwise=clockwise)
            curve_label = "Savage & Jeffrey, eq. (10)"
        else:
            curve = theory.savage_jeffrey_g(th, s_prime, clockwise=clockwise)
            curve_label = "Savage & Jeffrey, eq. (9)"
        line = {"color": "k", "linestyle": "-", "label": curve_label, **(theory_style or {})}
        ax.plot(np.degrees(th), curve, **line)
    direction = "clockwise" if clockwise else "counter-clockwise"
    ax.set_xlabel(rf"$\theta$ (degrees, {direction} from the flow direction)")
    ax.set_ylabel(r"$P(\theta)$" if kind == "collision" else r"$g(\theta)$")
    ax.set_xlim(-90.0, 90.0)
    ax.legend()
    return ax


@njit
def _contact_counts(kin, now, wrap_x, wrap_y, y_lo, y_hi, lx, ly, periodic_y, contact, tol,
                    counts, xs, ys, index, start, order, cell_of):  # fmt: skip
    """Add to ``counts`` the angle of every pair of disks within ``tol`` of contact,
    ``|r - contact| <= tol``, among those with centres in [y_lo, y_hi] at time ``now``
    (minimum image in x, and in y if periodic). Each pair once, with its line of centres
    from the disk of lower index to the other. Returns 0, or ``-k`` when ``start`` cannot
    hold the ``k`` cells needed (nothing counted).

    Each pair is met once, by a half shell of cells: the pairs within a cell, then those of
    the cell with its four neighbours ahead (right, and the three of the row above), so no
    pair is met twice and none is skipped (``_check_contact``: a period holds at least two
    cutoffs)."""
    m = 0
    for i in range(kin.shape[0]):
        x, y = centre(kin[i, K_X], kin[i, K_Y], kin[i, K_U], kin[i, K_V], kin[i, K_T], now,
                      wrap_x, wrap_y)  # fmt: skip
        if y_lo <= y <= y_hi:
            xs[m] = x
            ys[m] = y
            index[m] = i
            m += 1
    cutoff = contact + tol
    ncx, ncy = fill_cells(xs, ys, m, lx, ly, periodic_y, cutoff, start, order, cell_of)
    if ncy == 0:
        return ncx
    nbins = counts.shape[0]
    cut2 = cutoff * cutoff
    # the neighbours ahead, (dx, dy) in cells: with one column the row above is one cell;
    # a periodic y has one row or at least three (fill_cells), and one row has none above
    ahead = ((1, 0), (-1, 1), (0, 1), (1, 1))
    for cy in range(ncy):
        for cx in range(ncx):
            c = cy * ncx + cx
            for s in range(start[c], start[c + 1]):
                a = order[s]
                for t in range(s + 1, start[c + 1]):  # the cell's own pairs
                    _count_contact(a, order[t], xs, ys, lx, ly, periodic_y, cut2, contact, tol,
                                   counts, nbins)  # fmt: skip
            for k in range(4):
                ox, oy = ahead[k]
                if ncx == 1 and ox != 0:
                    continue
                ky = cy + oy
                if ky >= ncy:  # past the top row: the bottom one if periodic (and not itself)
                    if not periodic_y or ncy == 1:
                        continue
                    ky -= ncy
                kx = cx + ox  # (the wraps written out: an integer division costs more)
                if kx < 0:
                    kx += ncx
                elif kx >= ncx:
                    kx -= ncx
                d = ky * ncx + kx
                for s in range(start[c], start[c + 1]):
                    a = order[s]
                    for t in range(start[d], start[d + 1]):
                        _count_contact(a, order[t], xs, ys, lx, ly, periodic_y, cut2, contact,
                                       tol, counts, nbins)  # fmt: skip
    return 0


@njit(inline="always")
def _count_contact(a, b, xs, ys, lx, ly, periodic_y, cut2, contact, tol, counts, nbins):
    """Count the pair (a, b) if within ``tol`` of contact, its line of centres from the
    lower index to the other (minimum image)."""
    if b < a:
        a, b = b, a
    dx = xs[b] - xs[a]
    if abs(dx) > 0.5 * lx:  # (round(dx / lx) is 0 wherever |dx| <= lx / 2)
        dx -= lx * np.round(dx / lx)
    dy = ys[b] - ys[a]
    if periodic_y and abs(dy) > 0.5 * ly:
        dy -= ly * np.round(dy / ly)
    r2 = dx * dx + dy * dy
    if r2 < cut2 and abs(math.sqrt(r2) - contact) <= tol:
        counts[angle_bin(collision_angle(dx, dy), nbins)] += 1


def _check_contact(length, contact_tol, radius, period_y):
    if 2.0 * (2.0 * radius + contact_tol) > min(length, np.inf if period_y is None else period_y):
        raise ValueError(
            "contact_tol is too large: 2 (2R + contact_tol) must not exceed the period "
            f"(length = {length}, period_y = {period_y})"
        )


def contact_pair_distribution(x, y, length, bins, contact_tol, radius=1.0, period_y=None):
    """g(theta) of the pairs now within ``contact_tol`` of contact, |r - 2R| <= contact_tol.

    The angle is that of the line of centres (minimum image in x, period ``length``; in y
    too if ``period_y`` is given, else y is bounded by walls). Returns a
    :class:`CollisionAngleHistogram` of kind "contact", normalised like P(theta): it
    integrates to 1 over (-pi/2, pi/2] and is 1/pi for an isotropic structure.
    """
    hist = CollisionAngleHistogram(bins, kind="contact")
    contact_tol = _positive("contact_tol", contact_tol)
    radius = _positive("radius", radius)
    length = _positive("length", length)
    x = _as_float_array("x", x)
    y = _as_float_array("y", y, x.shape[0])
    periodic_y = period_y is not None
    ly = _positive("period_y", period_y) if periodic_y else 1.0
    _check_contact(length, contact_tol, radius, period_y)
    scratch = CellScratch().ready(x.shape[0])
    scratch.run(_contact_counts, records(x, y), 0.0, 0.0, 0.0, -np.inf, np.inf, length, ly,
                periodic_y, 2.0 * radius, contact_tol, hist._counts)  # fmt: skip
    return hist
