r"""Pair correlations (Campbell & Brennen 1985, section 6, figures 16 and 17).

:class:`PairCorrelation` measures the paper's normal and parallel pair correlations in the
Couette cell (periodic in x with length L, walls at y = 0 and y = H). The test particles
are every disk whose centre lies within a diameter of the mid-plane,
:math:`H/2 - 2R < y_0 < H/2 + 2R`.

* :math:`P(|y - y_0|)` counts every other disk centre by its vertical separation from a
  test particle, per test particle, per unit :math:`|y - y_0|` and per unit of the area
  available at that separation (2L for a separation the walls do not cut). Far from the
  test particle it tends to the number density :math:`n = \nu/\pi R^2`.
* :math:`P(|x - x_0|)` counts the disks with :math:`|y - y_0| < 2R` by their horizontal
  separation (minimum image in x), per test particle, per unit :math:`|x - x_0|`, divided
  by the band's area per unit separation, :math:`2 \times 2 (2R)` (both signs of
  :math:`x - x_0`, a band 4R high), so it also tends to n.

:class:`RadialDistribution` is the isotropic g(r) of a box periodic in both directions,
normalised as ``freud.density.RDF``.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from granflow._jit import njit
from granflow.measure._cells import build_cells
from granflow.measure.strips import _as_float_array, _positive

__all__ = ["PairCorrelation", "RadialDistribution", "plot_pair_correlation"]


def _check_bins(bins):
    if isinstance(bins, bool) or int(bins) != bins or int(bins) < 1:
        raise ValueError(f"bins must be an integer >= 1, got {bins!r}")
    return int(bins)


@njit
def _overlap(a0, a1, b0, b1):
    """Length of the intersection of the intervals [a0, a1] and [b0, b1]."""
    return max(0.0, min(a1, b1) - max(a0, b0))


@njit
def _normal_parallel_counts(
    x, y, length, y_mid, test_halfwidth, layer_halfwidth, y_lo, y_hi, r_max, nbins
):
    """Counts and available measure for P(|y - y0|) and P(|x - x0|).

    Returns (counts_y, counts_x, avail_y, band, n_test): ``avail_y[k]`` is the summed
    length of separations in bin k that stay inside [y_lo, y_hi] (both sides), ``band``
    the summed height of the layer |y - y0| < layer_halfwidth inside [y_lo, y_hi].
    """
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
    r"""Normal and parallel pair correlations P(|y - y0|), P(|x - x0|) (section 6).

    Parameters
    ----------
    bins : int
        Number of equal separation bins over [0, r_max).
    r_max : float
        Largest separation (units of R), > 0; at most L/2 (minimum image in x).
    radius : float
        Disk radius R.
    test_halfwidth : float, optional
        Test particles have |y0 - H/2| < test_halfwidth; default 2R (the paper's).
    layer_halfwidth : float, optional
        P(|x - x0|) counts disks with |y - y0| < layer_halfwidth; default 2R (the paper's).

    Notes
    -----
    The disk centres can reach the band :math:`R \le y \le H - R` between the walls. For a
    test particle at :math:`y_0` a separation :math:`s` is available upwards if
    :math:`s \le H - R - y_0` and downwards if :math:`s \le y_0 - R`; with :math:`a_k` the
    available length of bin k summed over the test particles and both sides,

    .. math::

        P_k(|y - y_0|) = \frac{N^y_k}{L\,a_k}, \qquad
        P_k(|x - x_0|) = \frac{N^x_k}{2\,\Delta r\,b},

    with :math:`N_k` the pair counts, :math:`\Delta r` the bin width and b the summed height
    of the layers :math:`|y - y_0| < 2R` inside the wall band. Where the walls do not cut,
    :math:`a_k = 2\Delta r\,N_{test}` and :math:`b = 4R\,N_{test}`, the normalisations
    2L and 2 (2 (2R)) of the module notes; where they do, the correction divides by the
    area that exists, so an uncorrelated gas gives n at every separation. Bins that no test
    particle can reach (s >= H/2 + test_halfwidth - R) hold NaN. Counts and available areas
    are summed over samples before dividing. The reference density ``n`` is that of the test band
    itself: test particles per unit area of the band :math:`|y - H/2| < 2R`.
    """

    def __init__(self, bins, r_max, radius=1.0, test_halfwidth=None, layer_halfwidth=None):
        self.bins = _check_bins(bins)
        self.r_max = _positive("r_max", r_max)
        self.radius = _positive("radius", radius)
        self.test_halfwidth = _positive(
            "test_halfwidth", 2.0 * self.radius if test_halfwidth is None else test_halfwidth
        )
        self.layer_halfwidth = _positive(
            "layer_halfwidth", 2.0 * self.radius if layer_halfwidth is None else layer_halfwidth
        )
        self.bin_edges = np.linspace(0.0, self.r_max, self.bins + 1)
        self.reset()

    def reset(self):
        """Forget every sample."""
        self._counts_y = np.zeros(self.bins, dtype=np.int64)
        self._counts_x = np.zeros(self.bins, dtype=np.int64)
        self._area_y = np.zeros(self.bins)
        self._area_x = 0.0
        self._n_test = 0
        self._band_area = 0.0
        self._n_samples = 0
        return self

    @property
    def n_samples(self):
        """Number of snapshots accumulated."""
        return self._n_samples

    @property
    def bin_centers(self):
        """Separation bin centres (units of R)."""
        return 0.5 * (self.bin_edges[1:] + self.bin_edges[:-1])

    def accumulate(self, x, y, length, height, periodic_y=False):
        """Add one snapshot of the Couette cell (walls at y = 0 and y = H); returns self.

        ``periodic_y=True`` (a box periodic in both directions) raises ValueError: these
        correlations are taken about the mid-plane between the walls, which such a box
        lacks; use :class:`RadialDistribution` there.
        """
        if periodic_y:
            raise ValueError(
                "P(|y - y0|) and P(|x - x0|) are measured about test disks at the mid-plane "
                "between the walls (section 6); a cell periodic in y has no walls and no "
                "mid-plane. Use RadialDistribution for a fully periodic box."
            )
        x = _as_float_array("x", x)
        y = _as_float_array("y", y, x.shape[0])
        length = _positive("length", length)
        height = _positive("height", height)
        if self.r_max > 0.5 * length:
            raise ValueError(
                f"r_max = {self.r_max} exceeds half the periodic length L/2 = {0.5 * length}: "
                "horizontal separations are minimum-image, at most L/2"
            )
        if height <= 2.0 * self.radius:
            raise ValueError(f"height must exceed 2R = {2.0 * self.radius}, got {height}")
        y_lo, y_hi = self.radius, height - self.radius
        y_mid = 0.5 * height
        counts_y, counts_x, avail_y, band, n_test = _normal_parallel_counts(
            x,
            y,
            length,
            y_mid,
            self.test_halfwidth,
            self.layer_halfwidth,
            y_lo,
            y_hi,
            self.r_max,
            self.bins,
        )
        self._counts_y += counts_y
        self._counts_x += counts_x
        self._area_y += length * avail_y
        self._area_x += 2.0 * band * (self.r_max / self.bins)
        self._n_test += n_test
        test_band = max(
            0.0, min(y_mid + self.test_halfwidth, y_hi) - max(y_mid - self.test_halfwidth, y_lo)
        )
        self._band_area += length * test_band
        self._n_samples += 1
        return self

    def _require(self):
        if self._n_samples == 0:
            raise RuntimeError("PairCorrelation has no samples yet: call accumulate() first")
        if self._n_test == 0:
            raise RuntimeError("no test particles were found within test_halfwidth of H/2")

    @property
    def P_y(self):
        """Normal pair correlation P(|y - y0|) per separation bin (units 1/R^2)."""
        self._require()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self._area_y > 0.0, self._counts_y / self._area_y, np.nan)

    @property
    def P_x(self):
        """Parallel pair correlation P(|x - x0|) per separation bin (units 1/R^2)."""
        self._require()
        return self._counts_x / self._area_x

    @property
    def number_density(self):
        """n: test particles per unit area of the band |y - H/2| < test_halfwidth."""
        self._require()
        return self._n_test / self._band_area

    def to_dataset(self):
        """P_y, P_x, the counts and the reference density n as an :class:`xarray.Dataset`."""
        self._require()
        data_vars = {
            "P_y": (
                "separation",
                self.P_y,
                {"units": "1/R^2", "long_name": "normal pair correlation P(|y - y0|)"},
            ),
            "P_x": (
                "separation",
                self.P_x,
                {
                    "units": "1/R^2",
                    "long_name": "parallel pair correlation P(|x - x0|), |y - y0| < 2R",
                },
            ),
            "counts_y": (
                "separation",
                self._counts_y,
                {"units": "1", "long_name": "pairs counted by |y - y0|"},
            ),
            "counts_x": (
                "separation",
                self._counts_x,
                {"units": "1", "long_name": "pairs counted by |x - x0|"},
            ),
            "n": (
                (),
                self.number_density,
                {"units": "1/R^2", "long_name": "number density n = nu / (pi R^2) at mid-plane"},
            ),
            "n_test": (
                (),
                self._n_test,
                {"units": "1", "long_name": "test particles summed over samples"},
            ),
        }
        coords = {
            "separation": (
                "separation",
                self.bin_centers,
                {"units": "R", "long_name": "separation |y - y0| or |x - x0|"},
            )
        }
        attrs = {
            "title": "pair correlations (Campbell & Brennen 1985, section 6, figs. 16, 17)",
            "normalisation": "counts per test particle per unit separation per unit available "
            "area; tends to n far from the test particle",
            "n_samples": self._n_samples,
            "test_halfwidth": self.test_halfwidth,
            "layer_halfwidth": self.layer_halfwidth,
        }
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def plot(self, quantity="y", ax=None):
        """Plot P(|y - y0|) (``quantity="y"``) or P(|x - x0|) ("x") with the level n; drawn by
        :func:`plot_pair_correlation` from :meth:`to_dataset`."""
        return plot_pair_correlation(self.to_dataset(), quantity, ax=ax)


def plot_pair_correlation(ds, quantity="y", ax=None, *, n=None, label=None, **style):
    """Plot P(|y - y0|) (``quantity="y"``, variable ``P_y``) or P(|x - x0|) ("x", ``P_x``) of
    ``ds`` (:meth:`PairCorrelation.to_dataset` or a ``results.nc``) against the separation,
    with error bars from ``P_y_err`` / ``P_x_err`` where present, and the uncorrelated level
    n = nu / (pi R^2) as a dotted line in the same colour (``n`` defaults to the Dataset's
    ``n``, or ``pair_n`` as ``results.nc`` names it; ``n=False`` leaves it out). ``style``
    goes to :meth:`matplotlib.axes.Axes.errorbar`. Returns the axes."""
    if quantity not in ("y", "x"):
        raise ValueError(f"quantity must be 'y' or 'x', got {quantity!r}")
    name = f"P_{quantity}"
    if name not in ds.variables:
        raise ValueError(f"the dataset has no {name}")
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots()
    sep = np.asarray(ds["separation"].values, dtype=np.float64)
    values = np.asarray(ds[name].values, dtype=np.float64)
    err = ds.get(name + "_err")
    yerr = None if err is None else np.asarray(err.values, dtype=np.float64)
    style = {"fmt": "-", **style}
    bars = ax.errorbar(sep, values, yerr=yerr, label=label, **style)
    if n is None:
        n = next((float(ds[k]) for k in ("n", "pair_n") if k in ds.variables), None)
    if n is not None and n is not False:
        ax.axhline(n, color=bars.lines[0].get_color(), linestyle=":",
                   label=r"$n = \nu/\pi R^2$" if label is None else None)  # fmt: skip
    ax.set_xlabel(rf"$|{quantity} - {quantity}_0|/R$")
    ax.set_ylabel(rf"$P(|{quantity} - {quantity}_0|)\,R^2$")
    half = 0.5 * (sep[1] - sep[0]) if sep.size > 1 else 0.0
    ax.set_xlim(0.0, float(sep[-1] + half))
    if label is None:
        ax.legend()
    return ax


# --------------------------------------------------------------------------------------
# isotropic g(r) in a periodic box
# --------------------------------------------------------------------------------------


@njit
def _radial_counts(x, y, lx, ly, r_min, r_max, nbins):
    """Ordered pairs (i != j) by minimum-image distance in [r_min, r_max)."""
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


class RadialDistribution:
    r"""Isotropic pair distribution g(r) in a box periodic in x and y.

    Parameters
    ----------
    bins : int
        Number of equal bins over [r_min, r_max).
    r_max, r_min : float
        Range of distances (units of R), 0 <= r_min < r_max <= min(Lx, Ly)/2.
    normalization_mode : {"exact", "finite_size"}
        As ``freud.density.RDF``: with :math:`N_k` the ordered pairs (i != j) in bin k,

        .. math::

            g_k = \frac{N_k}{N\,\rho\,\pi(r_{k+1}^2 - r_k^2)},

        :math:`\rho = N/A` ("exact", tends to (N-1)/N at large r) or :math:`(N-1)/A`
        ("finite_size", tends to 1 for an uncorrelated gas). Over several samples the
        counts and the denominators are summed separately.
    """

    def __init__(self, bins, r_max, r_min=0.0, normalization_mode="exact"):
        self.bins = _check_bins(bins)
        self.r_max = _positive("r_max", r_max)
        r_min = float(r_min)
        if not (0.0 <= r_min < self.r_max):
            raise ValueError(
                f"r_min must satisfy 0 <= r_min < r_max = {self.r_max}, got {r_min!r} "
                "(the range [r_min, r_max) would exclude every distance)"
            )
        self.r_min = r_min
        if normalization_mode not in ("exact", "finite_size"):
            raise ValueError(
                f"normalization_mode must be 'exact' or 'finite_size', got {normalization_mode!r}"
            )
        self.normalization_mode = normalization_mode
        self.bin_edges = np.linspace(self.r_min, self.r_max, self.bins + 1)
        self.reset()

    def reset(self):
        """Forget every sample."""
        self._counts = np.zeros(self.bins, dtype=np.int64)
        self._pairs_norm = 0.0
        self._n_samples = 0
        return self

    @property
    def bin_centers(self):
        """Distance bin centres (units of R)."""
        return 0.5 * (self.bin_edges[1:] + self.bin_edges[:-1])

    @property
    def bin_counts(self):
        """Ordered pair counts per bin, summed over samples."""
        return self._counts.copy()

    def compute(self, x, y, lx, ly):
        """g(r) of this snapshot alone (forgets earlier samples); returns self."""
        return self.reset().accumulate(x, y, lx, ly)

    def accumulate(self, x, y, lx, ly):
        """Add one snapshot of a box periodic in x (length lx) and y (ly); returns self."""
        x = _as_float_array("x", x)
        y = _as_float_array("y", y, x.shape[0])
        lx = _positive("lx", lx)
        ly = _positive("ly", ly)
        if self.r_max > 0.5 * min(lx, ly):
            raise ValueError(
                f"r_max = {self.r_max} exceeds half the smaller box side, "
                f"{0.5 * min(lx, ly)} (minimum image)"
            )
        n = x.shape[0]
        self._counts += _radial_counts(x, y, lx, ly, self.r_min, self.r_max, self.bins)
        partners = n if self.normalization_mode == "exact" else n - 1
        self._pairs_norm += n * partners / (lx * ly)
        self._n_samples += 1
        return self

    @property
    def rdf(self):
        """g(r) per bin."""
        if self._n_samples == 0:
            raise RuntimeError("RadialDistribution has no samples yet: call accumulate() first")
        shell = np.pi * (self.bin_edges[1:] ** 2 - self.bin_edges[:-1] ** 2)
        return self._counts / (self._pairs_norm * shell)

    def to_dataset(self):
        """g(r) and the pair counts as an :class:`xarray.Dataset`."""
        data_vars = {
            "g": ("r", self.rdf, {"units": "1", "long_name": "radial distribution g(r)"}),
            "counts": ("r", self._counts, {"units": "1", "long_name": "ordered pairs per bin"}),
        }
        coords = {"r": ("r", self.bin_centers, {"units": "R", "long_name": "pair distance"})}
        attrs = {
            "title": "radial distribution function of a periodic box",
            "normalization_mode": self.normalization_mode,
            "n_samples": self._n_samples,
        }
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def plot(self, ax=None):
        """Plot g(r) against r/R with the uncorrelated level 1."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        ax.plot(self.bin_centers, self.rdf, "-")
        ax.axhline(1.0, color="k", linestyle=":")
        ax.set_xlabel(r"$r/R$")
        ax.set_ylabel(r"$g(r)$")
        ax.set_xlim(self.r_min, self.r_max)
        return ax
