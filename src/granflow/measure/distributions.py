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
import xarray as xr

from granflow._jit import njit
from granflow.measure._cells import pairs_within
from granflow.measure.strips import (
    StripSnapshot,
    _as_float_array,
    _positive,
    _with_periodic_images,
    disk_strip_weights,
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
# reference densities (from granflow.theory; stated here too so that plots never depend on it)
# --------------------------------------------------------------------------------------

try:
    from granflow.theory import maxwellian_component, maxwellian_total, maxwellian_x
except ImportError:  # pragma: no cover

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


@njit
def _add_uniform_histogram(values, variance, weight, lo, hi, counts, counts_sq):
    """Add weighted values to equal bins of [lo, hi] (right edge closed, as numpy's last
    bin); values whose variance is not positive and finite are skipped. Returns the total
    weight counted, including values outside the range."""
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
        self._counts = {
            name: np.zeros(self.bins if axis == "X" else 2 * self.bins)
            for name, (axis, _) in _VELOCITY_VARIABLES.items()
        }
        self._counts_sq = {name: np.zeros_like(c) for name, c in self._counts.items()}
        self._totals = dict.fromkeys(_VELOCITY_VARIABLES, 0.0)
        self._n_samples = 0
        return self

    @property
    def n_samples(self):
        """Number of snapshots accumulated."""
        return self._n_samples

    def _add(self, name, values, variance, weight):
        edges = self.x_edges if _VELOCITY_VARIABLES[name][0] == "X" else self.z_edges
        self._totals[name] += _add_uniform_histogram(
            np.ascontiguousarray(values, dtype=np.float64),
            np.ascontiguousarray(variance, dtype=np.float64),
            np.ascontiguousarray(weight, dtype=np.float64),
            edges[0], edges[-1], self._counts[name], self._counts_sq[name],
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
        u = _as_float_array("u", u, y.shape[0])
        v = _as_float_array("v", v, y.shape[0])
        w = _as_float_array("w", w, y.shape[0])
        if snapshot.period is not None:
            y, u, v, w, _ = _with_periodic_images(y, u, v, w, snapshot.period, self.radius)
        disk, strip, weight = disk_strip_weights(y, snapshot.edges, self.radius)
        return self.accumulate(
            u[disk],
            v[disk],
            w[disk],
            mean_u=snapshot.u[strip],
            mean_v=snapshot.v[strip],
            mean_w=snapshot.omega[strip],
            var_u=snapshot.uu[strip],
            var_v=snapshot.vv[strip],
            var_w=snapshot.omega_var[strip],
            weight=weight,
        )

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
def _contact_angle_counts(x, y, lx, ly, periodic_y, contact, tol, nbins):
    _, _, dx, dy = pairs_within(x, y, lx, ly, periodic_y, contact + tol)
    counts = np.zeros(nbins, dtype=np.int64)
    for k in range(dx.shape[0]):
        r = math.sqrt(dx[k] * dx[k] + dy[k] * dy[k])
        if abs(r - contact) <= tol:
            counts[angle_bin(collision_angle(dx[k], dy[k]), nbins)] += 1
    return counts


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
    if 2.0 * (2.0 * radius + contact_tol) > min(length, ly if periodic_y else np.inf):
        raise ValueError(
            "contact_tol is too large: 2 (2R + contact_tol) must not exceed the period "
            f"(length = {length}, period_y = {period_y})"
        )
    counts = _contact_angle_counts(
        x, y, length, ly, periodic_y, 2.0 * radius, contact_tol, hist.bins
    )
    return hist.accumulate(counts)
