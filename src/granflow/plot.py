"""Figures from files: the paper's plots drawn from any ``results.nc`` or ``sweep.nc``.

Every function takes a Dataset or the path of a netCDF file (or of a run or sweep directory)
and draws on matplotlib axes, which it returns; nothing here runs a simulation. A *sweep*
Dataset is a results Dataset with extra dimensions (the swept settings, such as
``cell.normal_stress``, ``seed``, or a ``point`` dimension with the settings as coordinates):
one line is drawn per point, labelled by its settings and solid fraction. Error bars come from
the ``<name>_err`` variables beside each value where the Dataset has them.

- :func:`profiles`: u, nu, T and the scaled spin across the gap (figures 3, 4 and 8);
- :func:`velocity_distribution`: X of eq. (6) against the 2-D Maxwellian (figure 9);
- :func:`collision_angles`: P(theta), g(theta) with eq. (9), (10) (figures 14, 15);
- :func:`pair_correlations`: P(|y - y0|), P(|x - x0|) with n = nu / (pi R^2) (figures 16, 17);
- :func:`scalars_vs`: any scalar against another over a sweep (figures 6, 7, 10-12);
- :func:`cell_schematic` (figure 1) and :func:`collision_angle_definition` (figure 13).

:func:`write_figures` draws a set of them into PNG (and PDF) files, atomically; it is what
``granflow plot`` runs. The drawing of each measurement is the one its class uses
(:func:`granflow.measure.strips.plot_profile` and its siblings), so a live run and a file
give the same picture.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import xarray as xr

from granflow.errors import GranflowError
from granflow.measure.distributions import plot_angle_distribution, plot_velocity_distribution
from granflow.measure.paircorr import plot_pair_correlation
from granflow.measure.strips import plot_profile

__all__ = [
    "FIGURES",
    "MissingDataError",
    "cell_schematic",
    "collision_angle_definition",
    "collision_angles",
    "load",
    "pair_correlations",
    "points",
    "profiles",
    "scalars_vs",
    "velocity_distribution",
    "write_figures",
]

#: Dimensions a single run's variables run over; any other dimension is a sweep's.
DATA_DIMS = frozenset({"y", "strip", "y_over_H", "X", "z", "theta", "separation",
                       "control_step", "r"})  # fmt: skip

#: Axis labels of the scalars of results.nc (others use their long_name).
SCALAR_LABELS = {
    "nu_bulk": r"$\nu$",
    "f_xy": r"$f_{xy}$",
    "f_yy": r"$f_{yy}$",
    "friction": r"$\sigma_{xy}/\sigma_{yy}$",
    "S": r"$S$",
    "S_prime": r"$S'$",
    "T_bulk": r"$T/U^2$",
    "H": r"$H/R$",
    "sigma_xy": r"$\sigma_{xy}/\rho_p U^2$",
    "sigma_yy": r"$\sigma_{yy}/\rho_p U^2$",
    "uu_scaled": r"$\langle u'^2\rangle/(UR/H)^2$",
    "vv_scaled": r"$\langle v'^2\rangle/(UR/H)^2$",
    "ww_scaled": r"$\beta R^2\langle\omega'^2\rangle/(U/H)^2$",
    "spin_scaled_bulk": r"$-\langle\omega\rangle H/U$",
    "shear_rate": r"$R\,du/dy\,/U$",
}

#: Short names of swept settings in legends.
SETTING_LABELS = {
    "cell.normal_stress": r"$\sigma_N$",
    "cell.gap": "H",
    "cell.particles": "N",
    "cell.length": "L",
    "cell.wall": "wall",
    "material.restitution": r"$\epsilon_p$",
    "material.wall_restitution": r"$\epsilon_w$",
    "material.inertia": r"$\beta$",
    "run.seed": "seed",
}


class MissingDataError(GranflowError):
    """The data cannot make the figure asked for (a variable it needs is absent)."""


# --------------------------------------------------------------------------------------------
# reading and iterating over the points of a sweep


def load(source) -> xr.Dataset:
    """The Dataset of ``source``: a Dataset (returned as is), a netCDF file, or a directory
    holding ``results.nc`` (a run) or ``sweep.nc`` (a sweep). Raises :class:`GranflowError`
    with one line for a missing or unreadable file."""
    if isinstance(source, xr.Dataset):
        return source
    path = Path(source)
    if path.is_dir():
        found = [path / name for name in ("results.nc", "sweep.nc") if (path / name).is_file()]
        if not found:
            raise GranflowError(f"{path} holds neither results.nc nor sweep.nc")
        path = found[0]
    elif not path.exists():
        raise GranflowError(f"{path} does not exist")
    try:
        return xr.load_dataset(path)
    except Exception as err:  # netCDF readers raise many kinds (OSError, ValueError, ...)
        reason = " ".join(str(err).split()).split(". ")[0][:120] or type(err).__name__
        raise GranflowError(f"{path} is not a readable netCDF file ({reason})") from None


def _format(value) -> str:
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str):
        return value
    value = np.asarray(value).item()
    if isinstance(value, float | np.floating):
        return f"{value:.3g}"
    return str(value)


def _require(ds, names, figure):
    missing = [name for name in names if name not in ds.variables]
    if missing:
        what = ", ".join(missing)
        raise MissingDataError(f"{figure}: the data has no {what}")


def points(ds, names, scalars=("nu_bulk",)) -> list[tuple[str, xr.Dataset]]:
    """One ``(label, Dataset)`` per point of a sweep Dataset, for the variables ``names``.

    The points are every combination of the dimensions of those variables that a single run
    does not have (:data:`DATA_DIMS`); a single run is one point. The label names each swept
    setting (its coordinate value, or the coordinates along a ``point`` dimension) and the
    point's ``scalars`` where it has them (by default its bulk solid fraction ``nu_bulk``),
    and ends in "not converged" where the point's ``converged`` flag is below 1 (its settling
    or its averaging window failed the drift test). Points whose first variable is NaN
    throughout (a point that failed) are left out.
    """
    ds = load(ds)
    present = [name for name in names if name in ds.variables]
    dims = []
    for name in present:
        dims += [d for d in ds[name].dims if d not in DATA_DIMS and d not in dims]
    out = []
    for index in itertools.product(*(range(ds.sizes[d]) for d in dims)):
        sel = dict(zip(dims, index, strict=True))
        sub = ds.isel(sel)
        parts = []
        for dim, i in sel.items():
            coords = [c for c in ds.coords if ds[c].dims == (dim,)]
            if not coords:
                parts.append(f"{dim} = {i}")
            for c in coords:
                parts.append(f"{SETTING_LABELS.get(c, c)} = {_format(ds[c].values[i])}")
        for name in scalars:
            value = _scalar(sub, name)
            if value is not None:
                parts.append(f"{SCALAR_LABELS.get(name, name)} = {value:.3g}")
        if present and not np.any(np.isfinite(np.asarray(sub[present[0]].values, dtype=float))):
            continue
        flag = _scalar(sub, "converged")
        if flag is not None and flag < 1.0:  # (a mean over seeds: below 1 if one failed)
            parts.append("not converged")
        out.append((", ".join(parts) or "measured", sub))
    return out


def _axes(axes, n, figsize):
    """``n`` axes: the given ones (checked) or a new row of them."""
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(1, n, figsize=figsize, squeeze=False)
        return list(axes[0])
    axes = list(np.ravel(np.asarray(axes, dtype=object)))
    if len(axes) != n:
        raise ValueError(f"axes must hold {n} axes, got {len(axes)}")
    return axes


def _colour(i):
    return f"C{i % 10}"


def _legend(ax, handles=None, labels=None):
    """A small legend, inside the axes for a few entries, beside them for more."""
    if handles is None:
        handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    where = {} if len(handles) <= 4 else {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0),
                                          "borderaxespad": 0.0}  # fmt: skip
    ax.legend(handles, labels, fontsize="small", **where)


def _scalar(sub, name, default=None):
    if name in sub.variables and sub[name].ndim == 0:
        value = float(sub[name])
        return value if math.isfinite(value) else default
    return default


def _config_value(ds, key, default=None):
    value = ds.attrs.get(f"config.{key}", default)
    return value.item() if isinstance(value, np.generic) else value


# --------------------------------------------------------------------------------------------
# profiles (figures 3, 4, 8)

_PROFILE_TITLES = {"u": "velocity", "nu": "solid fraction", "T": "temperature", "spin": "spin"}


def readable_log_axis(axis):
    """Log-scale tick labels in plain numbers (0.001, 0.002, 0.005, ...): at 1, 2 and 5 times
    the powers of ten where those labels fit side by side on the axis as drawn, else at 1 and
    3 times, else at the powers alone (the labels' widths estimated), and at three or four
    round values when the axis spans less than one decade."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    decades = math.log10(hi / lo) if lo > 0.0 and hi > 0.0 else 10.0
    if decades < 1.0:
        # fewer than two powers of ten in view: matplotlib would fall back to crowded linear
        # ticks, so ask for a few round ones
        axis.set_major_locator(MaxNLocator(nbins=3, steps=[1, 2, 2.5, 5, 10]))
    else:
        axis.set_major_locator(_fitting_log_locator_class()())
    axis.set_major_formatter(FuncFormatter(_plain_number))
    axis.set_minor_locator(LogLocator(base=10.0, subs=np.arange(1.0, 10.0)))
    axis.set_minor_formatter(NullFormatter())


def _plain_number(value, _position=None):
    return f"{value:.3g}"


@functools.cache
def _fitting_log_locator_class():
    """The locator's class, made on first use (matplotlib is imported only to draw)."""
    from matplotlib.ticker import LogLocator

    class FittingLogLocator(LogLocator):
        """Base-10 log ticks at the densest of 1-2-5, 1-3 and 1 times the powers of ten whose
        labels fit the axis's length as it is drawn (chosen at every draw, so a panel made
        narrower by a layout gets fewer labels; the width of a label is estimated from its
        characters and the tick labels' font size, at the ticks' places)."""

        SUBS = ((1.0, 2.0, 5.0), (1.0, 3.0), (1.0,))

        def __init__(self):
            super().__init__(base=10.0, subs=self.SUBS[0])

        def __call__(self):
            vmin, vmax = sorted(self.axis.get_view_interval())
            if vmin > 0.0:
                for subs in self.SUBS:
                    ticks = LogLocator(base=10.0, subs=subs).tick_values(vmin, vmax)
                    if self._fits([t for t in ticks if vmin <= t <= vmax]):
                        break
                self.set_params(subs=subs)
            return super().__call__()

        def _fits(self, ticks):
            """Do the labels of ``ticks`` (in view, increasing) clear each other?"""
            axis = self.axis
            if axis.axes is None or len(ticks) < 2:
                return True
            box = axis.axes.get_window_extent()
            # (the first tick's label as made, not get_ticklabels(): that would call this)
            points = axis.majorTicks[0].label1.get_fontsize()
            pixels = points * axis.figure.dpi / 72.0
            lo, hi = (math.log10(v) for v in sorted(axis.get_view_interval()))
            if not hi > lo:
                return True
            length = box.width if axis.axis_name == "x" else box.height
            at = [length * (math.log10(t) - lo) / (hi - lo) for t in ticks]
            if axis.axis_name == "x":  # side by side: half of each label's width, and a gap
                # (a digit is about 0.64 em wide in the usual sans-serif faces, a point less)
                half = [0.5 * pixels * sum(0.64 if c.isdigit() else 0.35
                                           for c in _plain_number(t)) for t in ticks]  # fmt: skip
                gap = 0.5 * pixels
            else:  # stacked: half a line each
                half = [0.6 * pixels] * len(ticks)
                gap = 0.3 * pixels
            pairs = zip(at, at[1:], half, half[1:], strict=False)
            return all(b - a >= ha + hb + gap for a, b, ha, hb in pairs)

    return FittingLogLocator


def _spin_dataset(sub):
    """The scaled spin -omega H / U of one point as ``spin`` (with ``spin_err`` if known)."""
    if "spin_scaled" in sub.variables:
        out = sub.assign(spin=sub["spin_scaled"])
        if "spin_scaled_err" in sub.variables:
            out["spin_err"] = sub["spin_scaled_err"]
        return out
    height = _scalar(sub, "H", sub.attrs.get("mean_height"))
    if "omega" not in sub.variables or height is None:
        raise MissingDataError("profiles: the data has neither spin_scaled nor omega with H")
    speed = float(_config_value(sub, "cell.wall_speed", 1.0))
    out = sub.assign(spin=-sub["omega"] * height / speed)
    if "omega_err" in sub.variables:
        out["spin_err"] = sub["omega_err"] * height / speed
    return out


def profiles(ds, axes=None, scale_T_by_RH2=False, log_T=False,
             quantities=("u", "nu", "T", "spin")):  # fmt: skip
    """Profiles across the gap against y/H, one panel each: the mean velocity <u>/U, the solid
    fraction nu, the temperature T/U^2 (eq. 2) and the scaled spin -<w> H / U (figure 8), as
    in figures 3 and 4 of the paper; one line per point of a sweep, with horizontal error bars
    from ``<name>_err``.

    ``scale_T_by_RH2`` divides T by (R/H)^2 as figure 4 does (H of each point); ``log_T``
    draws T on a log scale, as figure 3 does, with plain-number tick labels. ``quantities``
    picks the panels (any of "u", "nu", "T", "spin"). Returns the list of axes.
    """
    ds = load(ds)
    unknown = [q for q in quantities if q not in _PROFILE_TITLES]
    if unknown:
        raise ValueError(f"quantities must be among {list(_PROFILE_TITLES)}, got {unknown}")
    needed = [q for q in quantities if q != "spin"]
    if "spin" in quantities:
        needed.append("spin_scaled" if "spin_scaled" in ds.variables else "omega")
    _require(ds, needed, "profiles")
    axes = _axes(axes, len(quantities), (3.0 * len(quantities), 3.8))
    pts = points(ds, needed)
    for i, (label, sub) in enumerate(pts):
        style = {"color": _colour(i), "label": label if len(pts) > 1 else None}
        for ax, q in zip(axes, quantities, strict=True):
            if q == "spin":
                plot_profile(_spin_dataset(sub), "spin", ax=ax,
                             xlabel=r"$-\langle\omega\rangle H/U$", **style)  # fmt: skip
            elif q == "T" and scale_T_by_RH2:
                height = _scalar(sub, "H", sub.attrs.get("mean_height"))
                if height is None:
                    raise MissingDataError("profiles: T scaled by (R/H)^2 needs H")
                plot_profile(sub, "T", ax=ax, scale=height**2,
                             xlabel=r"$T\,(H/R)^2/U^2$", **style)  # fmt: skip
            else:
                plot_profile(sub, q, ax=ax, **style)
    for ax, q in zip(axes, quantities, strict=True):
        ax.set_title(_PROFILE_TITLES[q])
        lo, hi = ax.dataLim.intervalx
        if q == "u" and lo >= -0.05 and hi <= 1.05:  # between walls at rest and at U
            ax.set_xlim(0.0, 1.0)
        if q == "T" and log_T:
            ax.set_xscale("log")
            readable_log_axis(ax.xaxis)
    for ax in axes[1:]:
        ax.set_ylabel("")
    if len(pts) > 1:
        _legend(axes[-1])
    return axes


# --------------------------------------------------------------------------------------------
# distributions (figures 9, 14, 15)


def velocity_distribution(ds, ax=None, quantity="X"):
    """The distribution of X of eq. (6) (or ``quantity`` "total", "u", "v", "w"), one line per
    point with its Poisson error bars (``f_X_err``), and the 2-D Maxwellian 2 X exp(-X^2)
    (:func:`granflow.theory.maxwellian_x`) as in figure 9. Returns the axes."""
    import matplotlib.pyplot as plt

    ds = load(ds)
    name = {"X": "f_X", "total": "f_total", "u": "f_u", "v": "f_v", "w": "f_w"}.get(quantity)
    if name is None:
        raise ValueError(f"quantity must be 'X', 'total', 'u', 'v' or 'w', got {quantity!r}")
    _require(ds, [name], "velocity")
    pts = points(ds, [name], scalars=("nu_bulk", "S_prime"))
    if ax is None:  # wider for a sweep, whose legend goes beside the axes
        _, ax = plt.subplots(figsize=(5.0 if len(pts) <= 3 else 8.0, 3.8))
    for i, (label, sub) in enumerate(pts):
        plot_velocity_distribution(sub, quantity, ax=ax, label=label, reference=i == len(pts) - 1,
                                   color=_colour(i), fmt="o-", linewidth=0.8)  # fmt: skip
    ax.set_xlim(left=0.0 if quantity in ("X", "total") else None)
    _legend(ax)
    return ax


def collision_angles(ds, ax=None, paper_convention=False, which=("P", "g"), theory=True):
    """P(theta) (filled markers) and g(theta) (open markers, dashed) of section 6 in degrees,
    one colour per point, with the isotropic 1/pi and, with ``theory`` and where the point
    has S and S', Savage & Jeffrey's eq. (10) for P and eq. (9) for g (thin lines in the
    point's colour), as in figure 14; ``which=("P",)`` draws P alone (figure 15).

    theta is the angle of the line of centres to the flow direction, counter-clockwise; with
    ``paper_convention=True`` it is measured clockwise, as the paper does (each value drawn at
    -theta, the theory likewise), so the shear's preferred angles come out positive.
    Returns the axes.
    """
    import matplotlib.pyplot as plt

    ds = load(ds)
    which = [w for w in which if w in ("P", "g")]
    if not which:
        raise ValueError("which must name 'P', 'g' or both")
    _require(ds, which[:1], "angles")
    which = [w for w in which if w in ds.variables]
    pts = points(ds, which)
    if ax is None:  # wider for a sweep, whose legend goes beside the axes
        _, ax = plt.subplots(figsize=(5.5 if len(pts) <= 2 else 8.5, 3.8))
    first = True
    for i, (label, sub) in enumerate(pts):
        colour = _colour(i)
        s = _scalar(sub, "S")
        s_prime = _scalar(sub, "S_prime") if theory else None
        for w in which:
            kind = "collision" if w == "P" else "contact"
            if len(pts) == 1:
                text = f"{w}, {label}" if label != "measured" else w
            elif w == "P":
                text = label  # one entry per point, in its colour
            else:
                text = "g (open, dashed)" if i == 0 else "_nolegend_"
            style = {"fmt": "o-", "markersize": 3} if w == "P" else {
                "fmt": "s--", "markersize": 3, "markerfacecolor": "none"}  # fmt: skip
            plot_angle_distribution(
                sub, kind, ax=ax, s=s, s_prime=s_prime, clockwise=paper_convention,
                label=text, isotropic=first, color=colour,
                theory_style={"color": colour, "linewidth": 0.8,
                              "linestyle": "-" if w == "P" else "--", "label": None},
                **style,
            )  # fmt: skip
            first = False
    ax.set_ylabel(r"$P(\theta)$, $g(\theta)$" if len(which) == 2 else rf"${which[0]}(\theta)$")
    if theory and any(_scalar(sub, "S_prime") is not None for _, sub in pts):
        from matplotlib.lines import Line2D

        handles, labels = ax.get_legend_handles_labels()
        handles.append(Line2D([], [], color="k", linewidth=0.8))
        labels.append("Savage & Jeffrey, eq. (10) (P), (9) (g)")
        _legend(ax, handles, labels)
    else:
        _legend(ax)
    return ax


def pair_correlations(ds, axes=None):
    """P(|y - y0|) and P(|x - x0|) of section 6 against the separation (figures 16 and 17),
    one line per point, each with its number density n = nu / (pi R^2) as a dotted line in
    the same colour and marked on the right-hand side, as the paper does. Returns the two
    axes."""
    ds = load(ds)
    _require(ds, ["P_y", "P_x"], "pairs")
    axes = _axes(axes, 2, (10.0, 3.8))
    pts = points(ds, ["P_y", "P_x"])
    for i, (label, sub) in enumerate(pts):
        n = _scalar(sub, "pair_n", _scalar(sub, "n"))
        if n is None and _scalar(sub, "nu_bulk") is not None:
            n = _scalar(sub, "nu_bulk") / math.pi
        for ax, q in zip(axes, ("y", "x"), strict=True):
            plot_pair_correlation(sub, q, ax=ax, n=n if n is not None else False, label=label,
                                  color=_colour(i), linewidth=1.0)  # fmt: skip
            if n is not None:
                # the paper's mark on the right-hand side: n for an undisturbed flow
                ax.annotate(r"$n$", xy=(1.0, n), xycoords=("axes fraction", "data"),
                            xytext=(4, 0), textcoords="offset points", va="center",
                            color=_colour(i), fontsize="small", annotation_clip=False)  # fmt: skip
    axes[0].set_title("normal pair correlation")
    axes[1].set_title(r"parallel pair correlation, $|y - y_0| < 2R$")
    _legend(axes[-1])
    return axes


# --------------------------------------------------------------------------------------------
# scalars over a sweep (figures 6, 7, 10-12)


def _label(ds, name):
    if name in SCALAR_LABELS:
        return SCALAR_LABELS[name]
    attrs = ds[name].attrs
    units = attrs.get("units", "")
    text = attrs.get("long_name", name)
    return f"{text} ({units})" if units and units != "1" else text


#: The label of the cross drawn over a point whose run failed its drift tests (``converged``
#: is 0: it had not settled, or its averaging window drifts; averaged over seeds, below 1).
UNCONVERGED_LABEL = "not converged (drift test)"


def mark_unconverged(ax, xs, ys, converged) -> int:
    """Draw a cross over each point whose ``converged`` flag is below 1 (0 for a run that
    failed its drift tests; a mean over seeds below 1 when one of them did), one legend
    entry for all of them on ``ax``; returns how many were marked."""
    bad = np.asarray(converged, dtype=np.float64) < 1.0
    if not bad.any():
        return 0
    labelled = UNCONVERGED_LABEL in ax.get_legend_handles_labels()[1]
    ax.plot(np.asarray(xs)[bad], np.asarray(ys)[bad], "x", color="k", markersize=7,
            zorder=5, label=None if labelled else UNCONVERGED_LABEL)  # fmt: skip
    return int(bad.sum())


def scalars_vs(ds, x="nu_bulk", y="f_xy", ax=None, by=None):
    """The scalar ``y`` against the scalar ``x`` over the points of a sweep (or the single
    point of a run), with error bars both ways from ``<x>_err`` and ``<y>_err`` where present,
    and a cross over each point whose run did not converge (``converged`` = 0:
    :func:`mark_unconverged`).

    ``by`` names a sweep dimension (e.g. ``material.restitution``) to draw one series per
    value of it, as figure 6 draws one per e_p; otherwise all points form one series.
    Returns the axes."""
    import matplotlib.pyplot as plt

    ds = load(ds)
    _require(ds, [x, y], "scalars")
    for name in (x, y):
        extra = [d for d in ds[name].dims if d not in DATA_DIMS]
        if len(extra) != ds[name].ndim:
            raise MissingDataError(f"scalars: {name} is not a scalar of each point")
    if by is not None and by not in ds.dims:
        raise ValueError(f"by = {by!r} is not a dimension of the sweep (it has {list(ds.dims)})")
    if ax is None:
        _, ax = plt.subplots(figsize=(5.0, 3.8))
    groups = [(None, ds)] if by is None else [
        (f"{SETTING_LABELS.get(by, by)} = {_format(ds[by].values[k]) if by in ds.coords else k}",
         ds.isel({by: k})) for k in range(ds.sizes[by])]  # fmt: skip
    marked = 0
    for i, (group_label, sub) in enumerate(groups):
        xs, ys, xe, ye, conv = [], [], [], [], []
        for _, p in points(sub, [x, y]):
            xs.append(_scalar(p, x, math.nan))
            ys.append(_scalar(p, y, math.nan))
            xe.append(_scalar(p, f"{x}_err", math.nan))
            ye.append(_scalar(p, f"{y}_err", math.nan))
            conv.append(_scalar(p, "converged", 1.0))
        xs, ys, xe, ye = (np.asarray(a, dtype=np.float64) for a in (xs, ys, xe, ye))
        order = np.argsort(xs)
        ax.errorbar(xs[order], ys[order],
                    xerr=None if np.all(np.isnan(xe)) else np.nan_to_num(xe[order]),
                    yerr=None if np.all(np.isnan(ye)) else np.nan_to_num(ye[order]),
                    fmt="o", markersize=4, capsize=2, color=_colour(i),
                    label=group_label)  # fmt: skip
        marked += mark_unconverged(ax, xs, ys, conv)
    ax.set_xlabel(_label(ds, x))
    ax.set_ylabel(_label(ds, y))
    if by is not None or marked:
        _legend(ax)
    return ax


# --------------------------------------------------------------------------------------------
# drawings (figures 1 and 13)


def _flat_config(source) -> dict:
    """Dotted settings of a Config, a dict, a config file or a results Dataset's attrs."""
    from granflow.config import Config, load_config

    if isinstance(source, xr.Dataset):
        flat = {k[len("config.") :]: v for k, v in source.attrs.items() if k.startswith("config.")}
        if not flat:
            raise MissingDataError("schematic: the data carries no config.* attributes")
        flat = {k: v.item() if isinstance(v, np.generic) else v for k, v in flat.items()}
        if "H" in source.variables and source["H"].ndim == 0:
            flat["H"] = float(source["H"])
        return flat
    if isinstance(source, Config):
        return source.flat()
    if isinstance(source, Mapping):
        return load_config(source).flat()
    path = Path(source)
    if path.suffix == ".toml":
        return load_config(path).flat()
    if path.is_dir() and not (path / "results.nc").is_file() and (path / "config.toml").is_file():
        return load_config(path / "config.toml").flat()
    return _flat_config(load(path))


def cell_schematic(config_or_ds, ax=None, disks=14, seed=0):
    """Figure 1: the Couette cell, drawn from a config (a Config, dict or TOML path) or from a
    results.nc's config attributes. The walls at y = 0 and y = H (H measured when the data has
    it, else the fixed gap, else the start's N pi R^2 / (L nu_0)), the upper wall's velocity U,
    the normal stress sigma_N it holds, the periodic boundaries L apart, the averaging strips
    and ``disks`` disks to scale (placed at random without overlap). Returns the axes."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    flat = _flat_config(config_or_ds)
    if flat.get("cell.kind", "couette") != "couette":
        raise MissingDataError(f"schematic: cell.kind = {flat.get('cell.kind')!r} has no walls")
    length = float(flat["cell.length"])
    n = int(flat["cell.particles"])
    height = flat.get("H") or flat.get("cell.gap")
    if height is None:
        height = n * math.pi / (length * float(flat.get("cell.start_solid_fraction", 0.5)))
    height = float(height)
    strips = int(flat.get("run.strips", 20))
    wall = flat.get("cell.wall", "B")
    stress = flat.get("cell.normal_stress")
    stress_text = None if stress is None else rf"$\sigma_N = {stress:g}$"
    if flat.get("cell.normal_stress_paper") is not None:
        stress_text = rf"$\sigma_N = {flat['cell.normal_stress_paper']:g}$ (paper's unit)"
    if ax is None:
        _, ax = plt.subplots(figsize=(7.0, 7.0 * min(1.6, max(0.45, height / length))))
    t = 0.04 * max(length, height)  # wall thickness in the drawing
    for y0 in (-t, height):
        ax.add_patch(Rectangle((0.0, y0), length, t, facecolor="0.75", edgecolor="k",
                               hatch="///", linewidth=1.0))  # fmt: skip
    ax.text(0.5 * length, -2.1 * t, f"stationary wall (type {wall})", ha="center", va="top")
    ax.annotate("", xy=(0.75 * length, height + 2.2 * t), xytext=(0.45 * length, height + 2.2 * t),
                arrowprops={"arrowstyle": "-|>", "linewidth": 1.5})  # fmt: skip
    ax.text(0.77 * length, height + 2.2 * t, r"$U$", va="center", fontsize="large")
    ax.text(0.2 * length, height + 2.2 * t, f"moving wall (type {wall})", ha="center",
            va="center")  # fmt: skip
    if stress_text is not None:
        ax.annotate("", xy=(0.92 * length, height + t), xytext=(0.92 * length, height + 3.2 * t),
                    arrowprops={"arrowstyle": "-|>", "linewidth": 1.5})  # fmt: skip
        ax.text(0.94 * length, height + 2.6 * t, stress_text, va="center")
    for xb in (0.0, length):
        ax.plot([xb, xb], [0.0, height], "k--", linewidth=0.8)
        ax.text(xb, 0.5 * height, " periodic ", rotation=90, va="center",
                ha="left" if xb else "right")  # fmt: skip
    for k in range(1, strips):
        ax.plot([0.0, length], [k * height / strips] * 2, color="0.6", linewidth=0.4,
                linestyle=":")  # fmt: skip
    ax.text(1.01 * length, 0.5 * height / strips, f"{strips} strips", va="center",
            fontsize="small", color="0.4")  # fmt: skip
    # H and L as dimension arrows
    ax.annotate("", xy=(-0.08 * length, height), xytext=(-0.08 * length, 0.0),
                arrowprops={"arrowstyle": "<|-|>"})  # fmt: skip
    ax.text(-0.1 * length, 0.5 * height, r"$H$", ha="right", va="center", fontsize="large")
    ax.annotate("", xy=(length, -4.5 * t), xytext=(0.0, -4.5 * t),
                arrowprops={"arrowstyle": "<|-|>"})  # fmt: skip
    ax.text(0.5 * length, -4.8 * t, r"$L$", ha="center", va="top", fontsize="large")
    # a few disks to scale (R = 1), no two overlapping, none in a wall
    rng = np.random.default_rng(seed)
    placed = []
    for _ in range(200 * disks):
        if len(placed) >= disks or height <= 2.0:
            break
        c = rng.uniform((1.0, 1.0), (length - 1.0, height - 1.0))
        clear_of_axes = c[0] > 0.16 * length + 1.0 or c[1] > 0.2 * height + 1.0
        if clear_of_axes and all(np.hypot(*(c - p)) >= 2.0 for p in placed):
            placed.append(c)
    for c in placed:
        ax.add_patch(Circle(tuple(c), 1.0, facecolor="C0", edgecolor="k", linewidth=0.5))
    # the coordinates
    ax.annotate("", xy=(0.12 * length, 0.06 * height), xytext=(0.02 * length, 0.06 * height),
                arrowprops={"arrowstyle": "->"})  # fmt: skip
    ax.annotate("", xy=(0.02 * length, 0.16 * height), xytext=(0.02 * length, 0.06 * height),
                arrowprops={"arrowstyle": "->"})  # fmt: skip
    ax.text(0.13 * length, 0.06 * height, r"$x$", va="center")
    ax.text(0.02 * length, 0.17 * height, r"$y$", ha="center", va="bottom")
    ax.set_xlim(-0.16 * length, 1.2 * length)
    ax.set_ylim(-7.0 * t, height + 4.0 * t)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(f"Couette cell: {n} disks, L = {length:g} R, H = {height:.3g} R")
    return ax


def collision_angle_definition(ax=None, paper_convention=False, angle=35.0):
    """Figure 13. (a) the collision angle theta between the line of centres of two colliding
    disks and the flow direction x, measured counter-clockwise (``paper_convention=True``:
    clockwise, as the paper does); (b) the anisotropy a shear flow du/dy > 0 induces: a disk
    meets the slower disks in front of and below it and is hit by the faster ones from above
    and behind, so the lines of centres of collisions prefer the shaded quadrants (theta in
    (-90, 0) degrees counter-clockwise, (0, 90) in the paper's convention). Returns the axes."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Arc, Circle, Wedge

    if ax is None:
        _, ax = plt.subplots(figsize=(9.0, 4.2))
    sign = -1.0 if paper_convention else 1.0
    # (a): disk 1 at the origin, disk 2 touching it at the angle theta
    theta = math.radians(sign * angle)
    c2 = (2.0 * math.cos(theta), 2.0 * math.sin(theta))
    ax.add_patch(Circle((0.0, 0.0), 1.0, facecolor="C0", edgecolor="k", alpha=0.8))
    ax.add_patch(Circle(c2, 1.0, facecolor="C1", edgecolor="k", alpha=0.8))
    ends = np.array([-0.6, 3.4])  # the line of centres, beyond both disks
    ax.plot(ends * math.cos(theta), ends * math.sin(theta), "k-", linewidth=1.0)
    ax.annotate("", xy=(3.8, 0.0), xytext=(-0.3, 0.0), arrowprops={"arrowstyle": "-|>"})
    ax.text(3.85, 0.0, r"$x$ (flow)", va="center")
    lo, hi = (0.0, angle) if not paper_convention else (-angle, 0.0)
    ax.add_patch(Arc((0.0, 0.0), 2.8, 2.8, theta1=lo, theta2=hi, linewidth=1.2))
    mid = math.radians(0.5 * sign * angle)
    ax.text(1.65 * math.cos(mid), 1.65 * math.sin(mid), r"$\theta$", ha="center", va="center",
            fontsize="large")  # fmt: skip
    direction = "clockwise (paper)" if paper_convention else "counter-clockwise"
    ax.text(1.2, -3.9, f"(a) collision angle, {direction}", ha="center")
    # (b): the shear-induced anisotropy about a disk at (cx, 0), in its own frame
    cx = 11.0
    preferred = [(-90.0, 0.0), (90.0, 180.0)]  # front-below and behind-above
    for t1, t2 in preferred:
        ax.add_patch(Wedge((cx, 0.0), 3.2, t1, t2, facecolor="0.8", edgecolor="0.5"))
    ax.add_patch(Circle((cx, 0.0), 1.0, facecolor="C0", edgecolor="k"))
    d = math.sqrt(2.0)  # partners touching at -45 and 135 degrees
    for sx, colour in ((1.0, "C2"), (-1.0, "C3")):
        centre = (cx + sx * d, -sx * d)
        ax.add_patch(Circle(centre, 1.0, facecolor=colour, edgecolor="k", alpha=0.8))
        # relative to the middle disk the slower one below moves back, the faster one above on
        ax.annotate("", xy=(centre[0] - 1.3 * sx, centre[1]), xytext=centre,
                    arrowprops={"arrowstyle": "-|>", "linewidth": 1.2})  # fmt: skip
    # the mean velocity profile u = y du/dy relative to the middle disk
    x0 = 6.5
    for y in (-2.4, -1.2, 0.0, 1.2, 2.4):
        ax.annotate("", xy=(x0 + 0.45 * y, y), xytext=(x0, y),
                    arrowprops={"arrowstyle": "-|>", "linewidth": 0.8} if y else None)  # fmt: skip
    ax.plot([x0, x0], [-2.6, 2.6], "k-", linewidth=0.8)
    ax.text(x0, 3.0, r"$u - u_0 = y\,du/dy$", ha="center")
    span = "0 < θ < 90°" if paper_convention else "-90° < θ < 0"
    ax.text(9.5, -3.9, f"(b) preferred collisions (shaded): {span}", ha="center")
    ax.set_xlim(-1.5, 14.5)
    ax.set_ylim(-4.4, 3.6)
    ax.set_aspect("equal")
    ax.set_axis_off()
    return ax


# --------------------------------------------------------------------------------------------
# writing figures (granflow plot)

#: The figures ``write_figures`` can draw, in the order ``all`` draws them.
FIGURES = ("profiles", "velocity", "angles", "pairs", "scalars", "schematic")


def _is_sweep(ds):
    return any(d not in DATA_DIMS for d in ds.dims)


def _draw(name, ds, source, paper_angles, scale_t, log_t):
    """Draw one named figure; returns the figure."""
    import matplotlib.pyplot as plt

    if name == "profiles":
        axes = profiles(ds, scale_T_by_RH2=scale_t, log_T=log_t)
        return axes[0].figure
    if name == "velocity":
        return velocity_distribution(ds).figure
    if name == "angles":
        return collision_angles(ds, paper_convention=paper_angles).figure
    if name == "pairs":
        return pair_correlations(ds)[0].figure
    if name == "scalars":
        if not _is_sweep(ds):
            raise MissingDataError("scalars: the data is a single run, not a sweep")
        names = [n for n in ("f_xy", "f_yy", "friction", "S_prime") if n in ds.variables]
        _require(ds, ["nu_bulk", *names[:1]], "scalars")
        fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.4), squeeze=False)
        for ax, n in zip(axes[0], names, strict=True):
            scalars_vs(ds, "nu_bulk", n, ax=ax)
        return fig
    if name == "schematic":
        try:
            return cell_schematic(ds).figure
        except MissingDataError:
            # a sweep.nc may carry no config: the directory's config.toml, if any
            config = None if isinstance(source, xr.Dataset) else Path(source) / "config.toml"
            if config is None or not config.is_file():
                raise
            return cell_schematic(config).figure
    raise ValueError(f"figure must be one of {', '.join(FIGURES)} or all, got {name!r}")


def save_figure(fig, path, pdf=False) -> list[Path]:
    """Write ``fig`` to ``path`` (PNG) and, with ``pdf``, beside it as PDF, each atomically;
    closes the figure and returns the paths written."""
    import matplotlib.pyplot as plt

    from granflow.io import atomic_path

    path = Path(path)
    written = []
    fig.tight_layout()
    for fmt in ("png", "pdf") if pdf else ("png",):
        target = path.with_suffix(f".{fmt}")
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=fmt, dpi=150, bbox_inches="tight")
        written.append(target)
    plt.close(fig)
    return written


def write_figures(source, outdir=None, figure="all", paper_angles=False, scale_T=False,
                  log_T=False, pdf=False):  # fmt: skip
    """Draw ``figure`` (one of :data:`FIGURES`, or "all") from ``source`` (a run directory, a
    sweep directory, a netCDF file or a Dataset) into ``outdir`` (default: the directory of
    the data) as ``<figure>.png`` (and ``.pdf`` with ``pdf``). Returns ``(written, skipped)``:
    the paths written and, for "all", the ``(figure, reason)`` of each the data cannot make.
    A single figure the data cannot make raises :class:`MissingDataError`."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if figure != "all" and figure not in FIGURES:
        raise GranflowError(f"--figure {figure} is not valid: must be one of "
                            f"{', '.join(FIGURES)}, all")  # fmt: skip
    ds = load(source)
    if outdir is None:
        if isinstance(source, xr.Dataset):
            raise ValueError("outdir is needed when the source is a Dataset")
        outdir = Path(source) if Path(source).is_dir() else Path(source).parent
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written, skipped = [], []
    for name in FIGURES if figure == "all" else (figure,):
        try:
            fig = _draw(name, ds, source, paper_angles, scale_T, log_T)
        except MissingDataError as err:
            plt.close("all")
            if figure != "all":
                raise
            skipped.append((name, str(err)))
            continue
        written += save_figure(fig, outdir / f"{name}.png", pdf=pdf)
    return written, skipped
