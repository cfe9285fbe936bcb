r"""Strip-averaged profiles across the flow (Campbell & Brennen 1985, sections 2 and 3).

The span between the walls is divided into strips parallel to them. At each sampling time
the properties of the disks in each strip are averaged; a disk that straddles strips counts
in each by the fraction of its *area* lying in it (section 2 of the paper). For a disk of
radius :math:`R` whose centre lies at height :math:`y_i`, the fraction of its area below a
horizontal line at height :math:`y` is, with :math:`t = (y - y_i)/R` clipped to [-1, 1],

.. math::

    F(t) = \frac{1}{\pi}\left[\arccos(-t) + t\sqrt{1 - t^2}\right],

the circular-segment area :math:`R^2\arccos(d/R) - d\sqrt{R^2 - d^2}` (for a line a distance
:math:`d` below the centre) divided by :math:`\pi R^2`. The weight of disk *i* in the strip
:math:`[y_k, y_{k+1})` is :math:`w_{ik} = F((y_{k+1} - y_i)/R) - F((y_k - y_i)/R)`.

Engine units throughout: R = 1, m = 1, U = 1 unless given otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granflow._jit import njit
from granflow.engine import K_T, K_U, K_V, K_W, K_X, K_Y
from granflow.measure._records import centre, records

__all__ = [
    "StripProfiles",
    "StripSnapshot",
    "disk_strip_weights",
    "plot_profile",
    "profile_height_fraction",
    "segment_fraction",
]


# --------------------------------------------------------------------------------------
# compiled kernels
# --------------------------------------------------------------------------------------


@njit
def segment_fraction(h, radius):
    """Fraction of a disk's area lying below a line at height ``h`` above its centre.

    ``F = (acos(-t) + t sqrt(1 - t^2)) / pi`` with ``t = h / radius``: 0 for ``h <= -R``,
    1/2 for ``h = 0``, 1 for ``h >= R`` (exactly, so a disk well inside a strip has weight
    exactly 1).
    """
    t = h / radius
    if t <= -1.0:
        return 0.0
    if t >= 1.0:
        return 1.0
    f = (np.arccos(-t) + t * np.sqrt(1.0 - t * t)) / np.pi
    # near t = -1 the two terms cancel and round-off can leave f a few ulp outside [0, 1]
    return min(max(f, 0.0), 1.0)


@njit(inline="always")
def strip_below(edges, y_low, scale):
    """``max(searchsorted(edges, y_low, "right") - 1, 0)``: the last strip whose lower edge
    is at most ``y_low`` (0 below every strip, ``nstrips`` above them all), found from a
    guess for equal strips, ``(y_low - edges[0]) * scale`` with ``scale = nstrips / (edges[-1]
    - edges[0])``, put right edge by edge (so exact for any sorted edges). A disk's height is
    random from one sample to the next, and a binary search's branches with it: the guess,
    right but for round-off, takes none it cannot predict."""
    nstrips = edges.shape[0] - 1
    q = (y_low - edges[0]) * scale
    if q <= 0.0:
        k = 0
    elif q >= nstrips:
        k = nstrips
    else:
        k = int(q)
    while k > 0 and edges[k] > y_low:
        k -= 1
    while k < nstrips and edges[k + 1] <= y_low:
        k += 1
    return k


@njit
def strip_scale(edges):
    """``scale`` of :func:`strip_below`: strips per unit height, were they equal."""
    span = edges[-1] - edges[0]
    return (edges.shape[0] - 1) / span if span > 0.0 else 0.0


@njit
def _first_strip(edges, y_low):
    """Index of the strip holding height ``y_low`` (0 if it lies below every strip)."""
    return strip_below(edges, y_low, strip_scale(edges))


@njit
def _strip_weights_coo(y, edges, radius):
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


# Columns of the per-strip sums: sum w, sum w u, sum w v, sum w omega,
# sum w u^2, sum w v^2, sum w omega^2, sum w u v.
_W, _U, _V, _OMEGA, _UU, _VV, _OO, _UV = range(8)
_NSUMS = 8


@njit
def strip_y(y, period, image, radius):
    """Height of a disk centre as the strips see it. ``period > 0``: the cell is periodic in y
    with that period; the centre is wrapped into [0, period), and a disk crossing y = 0
    (y = period) has an image at y + period (``image`` 1) (y - period, ``image`` 2).
    NaN for an image the disk does not have."""
    if period > 0.0:
        y -= period * np.floor(y / period)
        if image == 1:
            return y + period if y < radius else np.nan
        if image == 2:
            return y - period if y > period - radius else np.nan
    return y


@njit
def _strip_sums(kin, now, wrap_x, wrap_y, edges, radius, period, sums):
    """Area-weighted sums over the disks of each strip at time ``now``, written into ``sums``
    (columns as ``_W`` ... ``_UV``; the weights as :func:`disk_strip_weights`).

    ``period > 0``: periodic in y with that period, so that a disk crossing y = 0 or y = H
    counts, by the same area fractions, at both sides (:func:`strip_y`): every disk first,
    then the images below and then those above.
    """
    sums[:, :] = 0.0
    nstrips = edges.shape[0] - 1
    scale = strip_scale(edges)
    for image in range(3 if period > 0.0 else 1):
        for i in range(kin.shape[0]):
            _, y = centre(kin[i, K_X], kin[i, K_Y], kin[i, K_U], kin[i, K_V], kin[i, K_T], now,
                          wrap_x, wrap_y)  # fmt: skip
            y = strip_y(y, period, image, radius)
            if y != y:  # no image of this disk on that side
                continue
            u, v, w = kin[i, K_U], kin[i, K_V], kin[i, K_W]
            # the strips the disk overlaps (written out: a call passing the arrays costs
            # more than this work, measured)
            k = strip_below(edges, y - radius, scale)
            f_low = segment_fraction(edges[k] - y, radius)
            while k < nstrips and edges[k] < y + radius:
                f_up = segment_fraction(edges[k + 1] - y, radius)
                wt = f_up - f_low
                f_low = f_up
                if wt > 0.0:
                    sums[k, 0] += wt
                    sums[k, 1] += wt * u
                    sums[k, 2] += wt * v
                    sums[k, 3] += wt * w
                    sums[k, 4] += wt * u * u
                    sums[k, 5] += wt * v * v
                    sums[k, 6] += wt * w * w
                    sums[k, 7] += wt * u * v
                k += 1


@njit
def _scaled_edges(edges_over_H, height, edges):
    for k in range(edges.shape[0]):
        edges[k] = edges_over_H[k] * height


@njit
def _accumulate(kin, now, wrap_x, wrap_y, edges_over_H, height, length, radius, period,
                edges, sample, totals, densities):  # fmt: skip
    """One sample into the running sums: the strip edges at this ``height`` into ``edges``,
    the snapshot's sums into ``sample``, then ``totals += sample`` and the per-area sums
    (w, w u, w v, w u^2, w u v, w v^2 over the strip area) into ``densities``."""
    _scaled_edges(edges_over_H, height, edges)
    _strip_sums(kin, now, wrap_x, wrap_y, edges, radius, period, sample)
    _add_sample(sample, edges, length, totals, densities)


@njit
def _add_sample(sample, edges, length, totals, densities):
    """``totals += sample`` and the per-area sums of ``sample`` into ``densities`` (the second
    half of :func:`_accumulate`, for a sample whose strip sums are already in ``sample``)."""
    for k in range(sample.shape[0]):
        for c in range(_NSUMS):
            totals[k, c] += sample[k, c]
        area = length * (edges[k + 1] - edges[k])
        densities[k, 0] += sample[k, _W] / area
        densities[k, 1] += sample[k, _U] / area
        densities[k, 2] += sample[k, _V] / area
        densities[k, 3] += sample[k, _UU] / area
        densities[k, 4] += sample[k, _UV] / area
        densities[k, 5] += sample[k, _VV] / area


@njit
def _strip_summary(kin, now, wrap_y, edges_over_H, height, length, radius, period, beta, bulk,
                   cuts, edges, sums, out):  # fmt: skip
    """The settling history's values of one instant in one pass (no allocation): this
    instant's strip sums into ``sums`` (edges at this ``height`` into ``edges``), then into
    ``out``: the kinetic energy per disk (translational plus rotational, m = R = 1), the mean
    solid fraction of the ``bulk`` strips, T_1 = (<u'^2> + <v'^2>)/2 over the bulk strips
    weighted by their disks, and per band (``cuts``: the first strip of each band, then the
    end) the disk-weighted mean u, then per band the mean solid fraction."""
    _scaled_edges(edges_over_H, height, edges)
    _strip_sums(kin, now, 0.0, wrap_y, edges, radius, period, sums)
    n = kin.shape[0]
    e = 0.0
    r = 0.0
    for i in range(n):
        e += kin[i, K_U] * kin[i, K_U] + kin[i, K_V] * kin[i, K_V]
        r += kin[i, K_W] * kin[i, K_W]
    out[0] = 0.5 * e / n + 0.5 * beta * r / n
    area_disk = np.pi * radius * radius
    nu_sum = 0.0
    n_bulk = 0
    m_bulk = 0.0
    t_sum = 0.0
    for k in range(sums.shape[0]):
        if not bulk[k]:
            continue
        w = sums[k, _W]
        nu_sum += area_disk * w / (length * (edges[k + 1] - edges[k]))
        n_bulk += 1
        m_bulk += w
        if w > 0.0:
            mu = sums[k, _U] / w
            mv = sums[k, _V] / w
            uu = max(sums[k, _UU] / w - mu * mu, 0.0)
            vv = max(sums[k, _VV] / w - mv * mv, 0.0)
            t_sum += (uu + vv) * w
    out[1] = nu_sum / n_bulk
    out[2] = t_sum / (2.0 * m_bulk) if m_bulk > 0.0 else 0.0
    nbands = cuts.shape[0] - 1
    for b in range(nbands):
        m = 0.0
        mom = 0.0
        nus = 0.0
        for k in range(cuts[b], cuts[b + 1]):
            w = sums[k, _W]
            m += w
            if w > 0.0:
                mom += sums[k, _U]
            nus += area_disk * w / (length * (edges[k + 1] - edges[k]))
        out[3 + b] = mom / m if m > 0.0 else 0.0
        count = cuts[b + 1] - cuts[b]
        out[3 + nbands + b] = nus / count if count > 0 else np.nan


# --------------------------------------------------------------------------------------
# input checks shared by the measurements
# --------------------------------------------------------------------------------------


def _positive(name, value):
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _as_float_array(name, a, n=None):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has length {a.shape[0]}, expected {n} (one value per disk)")
    return a


def _check_edges(name, edges):
    edges = np.ascontiguousarray(edges, dtype=np.float64)
    if edges.ndim != 1 or edges.shape[0] < 2:
        raise ValueError(f"{name} must be a 1-D array of at least 2 strip edges (>= 1 strip)")
    if not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0.0):
        raise ValueError(f"{name} must be finite and strictly increasing, got {edges!r}")
    return edges


def disk_strip_weights(y, edges, radius=1.0):
    """Fraction of each disk's area lying in each strip ``[edges[k], edges[k+1])``.

    Returns the sparse (coordinate) form ``(disk, strip, weight)``: three arrays with one
    entry per (disk, strip) pair of positive weight, ordered by disk and then by strip.
    A disk of radius R touches at most ``ceil(2R / h_min) + 1`` strips, so the arrays are a
    few times N long; the dense (N, nstrips) matrix is
    ``np.add.at(dense, (disk, strip), weight)``.

    The weight is the exact circular-segment area fraction
    ``F((edges[k+1] - y)/R) - F((edges[k] - y)/R)`` (see :func:`segment_fraction`); the
    weights of a disk lying inside ``[edges[0], edges[-1]]`` sum to 1 (to round-off), and
    the parts of a disk outside the strips are not counted.
    """
    y = _as_float_array("y", y)
    edges = _check_edges("edges", edges)
    radius = _positive("radius", radius)
    return _strip_weights_coo(y, edges, radius)


# --------------------------------------------------------------------------------------
# one snapshot's strip table
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StripSnapshot:
    """Instantaneous strip averages of one snapshot (each array has one value per strip).

    ``edges`` are the strip edges in units of R at this snapshot; ``n_disks`` is the sum of
    the area weights (the number of disks in the strip); ``u, v, omega`` are the
    area-weighted means; ``uu, vv, omega_var`` the fluctuations of eq. (1) about them
    (``omega_var`` = <w'^2>, not multiplied by beta R^2); ``ww = beta R^2 omega_var`` and
    ``T = uu + vv + ww`` (eq. 2). Strips without disks hold NaN. ``period`` is H for a
    cell periodic in y, None between walls.
    """

    edges: np.ndarray
    n_disks: np.ndarray
    nu: np.ndarray
    u: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    uu: np.ndarray
    vv: np.ndarray
    omega_var: np.ndarray
    ww: np.ndarray
    T: np.ndarray
    uv: np.ndarray
    period: float | None = None


def _moments(sums):
    """Means and eq. (1) fluctuations from the columns of a sum table (NaN where empty).
    ``sums`` is ``(..., nstrips, 8)``: leading axes (replicas of a jackknife) broadcast."""
    weight = sums[..., _W]
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(weight > 0.0, 1.0 / weight, np.nan)
    mean_u = sums[..., _U] * inv
    mean_v = sums[..., _V] * inv
    mean_w = sums[..., _OMEGA] * inv
    uu = sums[..., _UU] * inv - mean_u**2
    vv = sums[..., _VV] * inv - mean_v**2
    oo = sums[..., _OO] * inv - mean_w**2
    uv = sums[..., _UV] * inv - mean_u * mean_v
    # round-off can leave a vanishing variance a few ulp below zero
    uu, vv, oo = (np.maximum(q, 0.0) for q in (uu, vv, oo))
    return mean_u, mean_v, mean_w, uu, vv, oo, uv


def profiles_from_sums(sums, densities, n_samples, beta=0.5, radius=1.0, mass=1.0):
    """The profiles of :meth:`StripProfiles.results` from sums as :meth:`StripProfiles.to_arrays`
    gives them: ``sums (..., nstrips, 8)``, ``densities (..., nstrips, 6)`` and ``n_samples``
    (a number or ``(...)``); leading axes broadcast, so the replicas of a jackknife are one
    call."""
    s = np.asarray(n_samples, dtype=np.float64)[..., None]
    mean_u, mean_v, mean_w, uu, vv, oo, uv = _moments(sums)
    d1, du, dv, duu, duv, dvv = (densities[..., j] / s for j in range(6))
    mu, mv = np.nan_to_num(mean_u), np.nan_to_num(mean_v)
    ww = beta * radius**2 * oo
    return {
        "nu": np.pi * radius**2 * d1,
        "u": mean_u,
        "v": mean_v,
        "omega": mean_w,
        "uu": uu,
        "vv": vv,
        "ww": ww,
        "T": uu + vv + ww,
        "uv": uv,
        "pk_xx": mass * np.maximum(duu - 2.0 * mu * du + mu * mu * d1, 0.0),
        "pk_xy": mass * (duv - mu * dv - mv * du + mu * mv * d1),
        "pk_yy": mass * np.maximum(dvv - 2.0 * mv * dv + mv * mv * d1, 0.0),
        "n_disks": sums[..., _W] / s,
    }


# --------------------------------------------------------------------------------------
# the measurement
# --------------------------------------------------------------------------------------

_VARIABLES = {
    "nu": ("1", "solid fraction: area of disks in the strip over the strip area"),
    "u": ("U", "mean velocity <u> in the flow direction"),
    "v": ("U", "mean velocity <v> normal to the walls"),
    "omega": ("U/R", "mean spin <w> (positive counter-clockwise)"),
    "uu": ("U^2", "<u'^2> = <u^2> - <u>^2 (eq. 1)"),
    "vv": ("U^2", "<v'^2> = <v^2> - <v>^2 (eq. 1)"),
    "ww": ("U^2", "rotational part of the temperature, beta R^2 <w'^2> (eq. 1, 2)"),
    "T": ("U^2", "granular temperature T = <u'^2> + <v'^2> + beta R^2 <w'^2> (eq. 2)"),
    "uv": ("U^2", "velocity covariance <u'v'> = <uv> - <u><v>"),
    "pk_xx": ("m U^2/R^2", "kinetic stress P^k_xx = sum m C_x C_x / strip area"),
    "pk_xy": ("m U^2/R^2", "kinetic stress P^k_xy = sum m C_x C_y / strip area"),
    "pk_yy": ("m U^2/R^2", "kinetic stress P^k_yy = sum m C_y C_y / strip area"),
    "n_disks": ("1", "mean number of disks in the strip (sum of area fractions per sample)"),
}

_LABELS = {
    "nu": r"$\nu$",
    "u": r"$\langle u\rangle/U$",
    "v": r"$\langle v\rangle/U$",
    "omega": r"$\langle\omega\rangle R/U$",
    "uu": r"$\langle u'^2\rangle/U^2$",
    "vv": r"$\langle v'^2\rangle/U^2$",
    "ww": r"$\beta R^2\langle\omega'^2\rangle/U^2$",
    "T": r"$T/U^2$",
    "uv": r"$\langle u'v'\rangle/U^2$",
    "pk_xx": r"$P^k_{xx}\,R^2/(mU^2)$",
    "pk_xy": r"$P^k_{xy}\,R^2/(mU^2)$",
    "pk_yy": r"$P^k_{yy}\,R^2/(mU^2)$",
    "n_disks": "disks per strip",
}


class StripProfiles:
    r"""Time-averaged strip profiles across the cell (section 2; eq. 1 and 2).

    Parameters
    ----------
    height : float
        Wall spacing H (or the box height), in units of R. It is the default for samples
        that do not give their own: in the Couette cell the walls move, so
        :meth:`accumulate` takes a per-sample ``height``.
    strips : int or array_like
        Number of equal strips spanning [0, H], or the strip edges as fractions of H
        (strictly increasing, within [0, 1]). The strips are fixed in y/H: at each sample
        their edges are ``edges_over_H * H``.
    beta : float
        Inertia factor, I = beta m R^2 (0.5 for a uniform disk), in [0, 1].
    radius, mass : float
        Disk radius R and mass m (1 in engine units).
    periodic : bool
        False for the Couette cell (walls at y = 0 and y = H). True for a box periodic in
        y with period H: a disk crossing y = 0 or y = H counts, by the same area
        fractions, in the strips at the other side, so every disk's whole area is counted.

    Notes
    -----
    Let :math:`w_{is}` be the area fraction of disk *i* in a strip at sample *s*
    (:func:`disk_strip_weights`), :math:`A_s = L_s h_s` the strip's area then, and
    :math:`S` the number of samples. The estimators are

    * solid fraction, the time average of the instantaneous one:
      :math:`\nu = \frac{1}{S}\sum_s \pi R^2 \sum_i w_{is} / A_s`;
    * means, mass-weighted over all samples together:
      :math:`\langle p\rangle = \sum_s\sum_i w_{is} p_i / \sum_s\sum_i w_{is}`,
      for p = u, v, w. This is the ratio of time-averaged sums (momentum density over
      mass density), which converges to the mass-weighted time average
      :math:`\overline{\rho p}/\overline{\rho}`. The paper's wording, the average over
      samples of the instantaneous strip averages, gives a sample with few disks in the
      strip the weight of one with many; it agrees with the estimator here when the
      strip's content is steady but is biased towards sparsely filled instants otherwise
      (and is undefined whenever a strip is empty);
    * fluctuations, eq. (1) with the same weights over all samples:
      :math:`\langle p'^2\rangle = \langle p^2\rangle - \langle p\rangle^2`, i.e. about
      the time-averaged strip mean; ``uu`` = <u'^2>, ``vv`` = <v'^2>,
      ``ww`` = beta R^2 <w'^2>, ``T`` = uu + vv + ww (eq. 2), ``uv`` = <u'v'>.
      As in the paper, they include the spread of the mean velocity across the strip's
      own height (about gamma^2 (h^2/12 + R^2/4) for a shear rate gamma and strip height
      h), so strips should be thin where the shear is strong;
    * kinetic stress, the time average of the instantaneous one with C the velocity minus
      the time-averaged strip mean:
      :math:`P^k_{ab} = \frac{1}{S}\sum_s \frac{1}{A_s}\sum_i w_{is}\, m C_a C_b`;
      it equals :math:`m n \langle C_a C_b\rangle` when the strip area does not change.

    The coordinate ``y`` is the strip centre times the mean of H over the samples (units
    of R), ``y_over_H`` the strip centre as a fraction of H.
    """

    def __init__(self, height, strips, beta=0.5, radius=1.0, mass=1.0, periodic=False):
        self.height = _positive("height", height)
        self.periodic = bool(periodic)
        self.radius = _positive("radius", radius)
        self.mass = _positive("mass", mass)
        beta = float(beta)
        if not (0.0 <= beta <= 1.0):
            raise ValueError(f"beta (I / m R^2) must lie in [0, 1], got {beta!r}")
        self.beta = beta
        if np.ndim(strips) == 0:
            if isinstance(strips, bool) or int(strips) != strips or int(strips) < 1:
                raise ValueError(
                    f"strips must be an integer >= 1 or an array of edges, got {strips!r}"
                )
            self.edges_over_H = np.linspace(0.0, 1.0, int(strips) + 1)
        else:
            edges = _check_edges("strips (edges as fractions of H)", strips)
            if edges[0] < 0.0 or edges[-1] > 1.0:
                raise ValueError(
                    "strips (edges as fractions of H) must lie within [0, 1] (the cell "
                    f"spans 0 <= y/H <= 1), got [{edges[0]!r}, {edges[-1]!r}]"
                )
            self.edges_over_H = edges
        self.reset()

    # ---------------------------------------------------------------- bookkeeping
    @property
    def nstrips(self):
        """Number of strips."""
        return self.edges_over_H.shape[0] - 1

    @property
    def y_over_H(self):
        """Strip centres as fractions of H."""
        return 0.5 * (self.edges_over_H[1:] + self.edges_over_H[:-1])

    @property
    def n_samples(self):
        """Number of snapshots accumulated."""
        return self._n_samples

    def reset(self):
        """Forget every sample."""
        self._sums = np.zeros((self.nstrips, _NSUMS))
        # per-area sums: w, w u, w v, w u^2, w u v, w v^2 over A_s, summed over samples
        self._densities = np.zeros((self.nstrips, 6))
        self._height_sum = 0.0
        self._n_samples = 0
        # scratch of one sample: its strip edges and sums (kept, so a sample allocates nothing)
        self._edges = np.empty(self.nstrips + 1)
        self._sample_sums = np.empty((self.nstrips, _NSUMS))
        return self

    def __setstate__(self, state):
        self.__dict__.update(state)
        if "_sample_sums" not in state:  # (pickled before the scratch was kept)
            self._edges = np.empty(self.nstrips + 1)
            self._sample_sums = np.empty((self.nstrips, _NSUMS))

    def _height(self, height):
        return self.height if height is None else _positive("height", height)

    def _arrays(self, y, u, v, w):
        y = _as_float_array("y", y)
        n = y.shape[0]
        return records(None, y, _as_float_array("u", u, n), _as_float_array("v", v, n),
                       _as_float_array("w", w, n))  # fmt: skip

    def _add(self, kin, now, wrap_x, wrap_y, length, height):
        period = height if self.periodic else 0.0
        _accumulate(kin, now, wrap_x, wrap_y, self.edges_over_H, height, length, self.radius,
                    period, self._edges, self._sample_sums, self._sums,
                    self._densities)  # fmt: skip
        self._height_sum += height
        self._n_samples += 1
        return self

    # ---------------------------------------------------------------- sampling
    def accumulate(self, x, y, u, v, w, length, height=None):
        """Add one snapshot (positions synchronised to one time); returns self.

        ``length`` is the periodic length L in x, ``height`` this sample's wall spacing H
        (default: the ``height`` given at construction). ``x`` is checked for shape only:
        the strips are parallel to the walls.
        """
        _as_float_array("x", x, np.size(y))
        kin = self._arrays(y, u, v, w)
        return self._add(kin, 0.0, 0.0, 0.0, _positive("length", length), self._height(height))

    def accumulate_records(self, kin, now, length, height=None):
        """Add the snapshot of the engine's disk records ``kin`` (``Simulation.state[S_KIN]``)
        at time ``now``; returns self. The same sample as :meth:`accumulate` of
        ``Simulation.positions()`` and the velocities at ``now``, read in one compiled pass
        (nothing is copied). In a cell periodic in y, ``height`` must be its period."""
        if not (length > 0.0 and math.isfinite(length)):
            _positive("length", length)
        height = self.height if height is None else height
        if not (height > 0.0 and math.isfinite(height)):
            _positive("height", height)
        # as Simulation.positions: y wrapped into the period (x is not needed)
        wrap_y = height if self.periodic else 0.0
        return self._add(kin, now, 0.0, wrap_y, length, height)

    def _snapshot_sums(self, y, u, v, w, length, height):
        length = _positive("length", length)
        height = self._height(height)
        edges = self.edges_over_H * height
        sums = np.empty((self.nstrips, _NSUMS))
        period = height if self.periodic else 0.0
        _strip_sums(self._arrays(y, u, v, w), 0.0, 0.0, 0.0, edges, self.radius, period, sums)
        return sums, length * np.diff(edges), height, edges

    def instantaneous(self, y, u, v, w, length, height=None):
        """Strip averages of one snapshot alone, as a :class:`StripSnapshot`.

        The means and eq. (1) fluctuations are those of this instant (the local values
        that the velocity distribution of eq. 6 is scaled with); nothing is accumulated.
        """
        sums, area, height, edges = self._snapshot_sums(y, u, v, w, length, height)
        return self._snapshot(sums, area, height, edges)

    def instantaneous_records(self, kin, now, length, height):
        """:meth:`instantaneous` of the engine's disk records ``kin`` at time ``now``, read in
        one compiled pass (as :meth:`accumulate_records`)."""
        length = _positive("length", length)
        height = self._height(height)
        edges = self.edges_over_H * height
        period = height if self.periodic else 0.0
        sums = np.empty((self.nstrips, _NSUMS))
        _strip_sums(kin, now, 0.0, period, edges, self.radius, period, sums)
        return self._snapshot(sums, length * np.diff(edges), height, edges)

    def summary_records(self, kin, now, length, height, beta, bulk, cuts, out):
        """The settling history's values of the engine's records ``kin`` at ``now`` into
        ``out`` (``3 + 2 bands``: energy per disk, bulk solid fraction, bulk T_1, the bands'
        mean u, the bands' solid fraction; see :func:`_strip_summary`), in one compiled pass
        that allocates nothing. ``bulk``: a mask of the strips; ``cuts``: the bands' first
        strips and the end."""
        period = height if self.periodic else 0.0
        _strip_summary(kin, now, period, self.edges_over_H, height, length, self.radius, period,
                       beta, bulk, cuts, self._edges, self._sample_sums, out)  # fmt: skip
        return out

    def _snapshot(self, sums, area, height, edges):
        mean_u, mean_v, mean_w, uu, vv, oo, uv = _moments(sums)
        ww = self.beta * self.radius**2 * oo
        return StripSnapshot(
            edges=edges,
            n_disks=sums[:, _W].copy(),
            nu=np.pi * self.radius**2 * sums[:, _W] / area,
            u=mean_u,
            v=mean_v,
            omega=mean_w,
            uu=uu,
            vv=vv,
            omega_var=oo,
            ww=ww,
            T=uu + vv + ww,
            uv=uv,
            period=height if self.periodic else None,
        )

    # ---------------------------------------------------------------- stored sums
    def to_arrays(self):
        """The accumulated sums as plain arrays: ``{"sums", "densities", "height_sum",
        "n_samples"}`` (copies). They add up: the difference of two taken from one
        accumulation holds the samples between them, and :meth:`load_arrays` turns any such
        sum back into profiles (block averages and their errors, portable checkpoints)."""
        return {
            "sums": self._sums.copy(),
            "densities": self._densities.copy(),
            "height_sum": np.array(float(self._height_sum)),
            "n_samples": np.array(float(self._n_samples)),
        }

    def load_arrays(self, arrays):
        """Replace the accumulated sums by ``arrays`` (as :meth:`to_arrays` gives them, or a
        sum or difference of such); returns self. ``n_samples`` may be fractional (a sum
        scaled by a constant gives the same profiles)."""
        sums = np.array(arrays["sums"], dtype=np.float64)
        densities = np.array(arrays["densities"], dtype=np.float64)
        if sums.shape != self._sums.shape or densities.shape != self._densities.shape:
            raise ValueError(
                f"arrays for {self.nstrips} strips expected, got sums {sums.shape} and "
                f"densities {densities.shape}"
            )
        self._sums = sums
        self._densities = densities
        self._height_sum = float(arrays["height_sum"])
        n = float(arrays["n_samples"])
        self._n_samples = int(n) if n.is_integer() else n
        return self

    # ---------------------------------------------------------------- results
    def _require_samples(self):
        if self._n_samples == 0:
            raise RuntimeError("StripProfiles has no samples yet: call accumulate() first")

    @property
    def mean_height(self):
        """Mean of H over the samples (units of R)."""
        self._require_samples()
        return self._height_sum / self._n_samples

    def results(self):
        """Dictionary of the profiles (arrays over the strips); see the class notes."""
        self._require_samples()
        return profiles_from_sums(self._sums, self._densities, self._n_samples, self.beta,
                                  self.radius, self.mass)  # fmt: skip

    @property
    def y(self):
        """Strip centres in units of R (fraction of H times the mean H)."""
        return self.y_over_H * self.mean_height

    def to_dataset(self):
        """The profiles as an :class:`xarray.Dataset` over the strip index."""
        import xarray as xr

        res = self.results()
        h = self.mean_height
        data_vars = {
            name: (
                "strip",
                res[name],
                {"units": units, "long_name": long_name},
            )
            for name, (units, long_name) in _VARIABLES.items()
        }
        coords = {
            "y": ("strip", self.y_over_H * h, {"units": "R", "long_name": "strip centre"}),
            "y_over_H": (
                "strip",
                self.y_over_H,
                {"units": "1", "long_name": "strip centre as a fraction of H"},
            ),
            "y_lower_over_H": (
                "strip",
                self.edges_over_H[:-1],
                {"units": "1", "long_name": "strip lower edge as a fraction of H"},
            ),
            "y_upper_over_H": (
                "strip",
                self.edges_over_H[1:],
                {"units": "1", "long_name": "strip upper edge as a fraction of H"},
            ),
        }
        attrs = {
            "title": "strip-averaged profiles (Campbell & Brennen 1985, section 2)",
            "n_samples": self._n_samples,
            "mean_height": h,
            "height_units": "R",
            "beta": self.beta,
            "radius": self.radius,
            "mass": self.mass,
            "periodic": int(self.periodic),
            "averaging": (
                "area-fraction weights; means and eq. (1) fluctuations mass-weighted over "
                "all samples together; nu and kinetic stress averaged over samples"
            ),
        }
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    # ---------------------------------------------------------------- plots
    def plot(self, quantity="u", ax=None):
        """Plot one profile against y/H (y/H on the vertical axis, as in figure 3); drawn by
        :func:`plot_profile` from :meth:`to_dataset`."""
        if quantity not in _VARIABLES:
            raise ValueError(f"quantity must be one of {sorted(_VARIABLES)}, got {quantity!r}")
        return plot_profile(self.to_dataset(), quantity, ax=ax)

    def plot_profiles(self, fig=None):
        """Figure-3-like panels: velocity, solid fraction and temperature against y/H (T on a
        log scale when it is positive everywhere); drawn by :func:`granflow.plot.profiles`."""
        import matplotlib.pyplot as plt

        from granflow.plot import profiles

        if fig is None:
            fig = plt.figure(figsize=(9.0, 3.6))
        axes = fig.subplots(1, 3, sharey=True)
        ds = self.to_dataset()
        log_t = bool(np.all(np.nan_to_num(ds["T"].values) > 0.0))
        profiles(ds, axes=axes, log_T=log_t, quantities=("u", "nu", "T"))
        fig.tight_layout()
        return fig


def profile_height_fraction(ds):
    """The strip centres as fractions of H of a profiles Dataset (:meth:`StripProfiles.
    to_dataset`, or a ``results.nc`` whose profiles run over ``y``)."""
    if "y_over_H" in ds.variables:
        return np.asarray(ds["y_over_H"].values, dtype=np.float64)
    height = ds["H"].values if "H" in ds.variables else ds.attrs.get("mean_height")
    if height is None or "y" not in ds.variables:
        raise ValueError("the profiles carry neither y_over_H nor y with H")
    return np.asarray(ds["y"].values, dtype=np.float64) / float(height)


def plot_profile(ds, quantity="u", ax=None, *, scale=1.0, label=None, xlabel=None, **style):
    """Plot the profile ``quantity`` of a profiles Dataset against y/H (vertical axis).

    ``ds`` is :meth:`StripProfiles.to_dataset` or a ``results.nc``; the values are multiplied
    by ``scale`` (e.g. (H/R)^2 for the temperature of figure 4). Where the Dataset holds
    ``<quantity>_err`` (the error of each strip's value) it is drawn as a horizontal error
    bar, scaled alike. ``style`` goes to :meth:`matplotlib.axes.Axes.errorbar`. Returns the
    axes.
    """
    import matplotlib.pyplot as plt

    if quantity not in ds.variables:
        raise ValueError(f"the profiles have no variable {quantity!r}")
    if ax is None:
        _, ax = plt.subplots()
    values = np.asarray(ds[quantity].values, dtype=np.float64) * scale
    err = ds.get(quantity + "_err")
    xerr = None if err is None else np.abs(np.asarray(err.values, dtype=np.float64) * scale)
    style = {"marker": "o", "markersize": 3, **style}
    ax.errorbar(values, profile_height_fraction(ds), xerr=xerr, label=label, **style)
    if xlabel is None:
        xlabel = _LABELS.get(quantity, ds[quantity].attrs.get("long_name", quantity))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$y/H$")
    ax.set_ylim(0.0, 1.0)
    return ax


def _result_property(name, units, long_name):
    def get(self):
        return self.results()[name]

    get.__doc__ = f"{long_name} [{units}], one value per strip."
    return property(get)


for _name, (_units, _long_name) in _VARIABLES.items():
    setattr(StripProfiles, _name, _result_property(_name, _units, _long_name))
del _name, _units, _long_name
