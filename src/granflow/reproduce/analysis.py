"""Measures the scorecard reads off the runs: means over seeds with their errors, profile
shapes (slip, wall layers, linearity, plugs), trends against nu, distances from theory.

Every function takes plain Datasets (a study's merged ``sweep.nc`` or one of its points) and
returns numbers; nothing here runs or draws.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import xarray as xr

__all__ = [
    "Estimate",
    "by_point",
    "central_share",
    "estimate",
    "maxwellian_distance",
    "peaks",
    "seed_mean",
    "slope_sign",
    "spearman",
    "wall_ratios",
    "wall_slip",
    "with_error",
]

#: Variables that are counts or flags: summed over seeds, never averaged with an error.
_SUMMED = ("samples", "wall_collisions", "pair_collisions", "tc_elastic_collisions",
           "failed")  # fmt: skip


class Estimate(float):
    """A float with its standard error ``err`` (NaN when unknown)."""

    err: float

    def __new__(cls, value, err=math.nan):
        obj = super().__new__(cls, float(value))
        obj.err = float(err)
        return obj

    def text(self, digits: int = 3) -> str:
        """``0.512 +- 0.013`` (``+- ?`` when the error is unknown)."""
        if not math.isfinite(self):
            return "n/a"
        err = "?" if not math.isfinite(self.err) else f"{self.err:.2g}"
        return f"{float(self):.{digits}g} +- {err}"


def with_error(value: float, err: float) -> str:
    """``value ± err``: the error to one significant digit, the value to one decimal more
    than that digit (values below 1e-3 to three significant digits); ``-`` for a value that
    is not finite, the value alone without a usable error."""
    if not math.isfinite(value):
        return "-"
    if not math.isfinite(err) or err <= 0:
        return f"{value:.4g}"
    digits = max(0, 1 - math.floor(math.log10(err)))
    return f"{value:.{digits}f} ± {err:.1g}" if abs(value) >= 1e-3 else f"{value:.3g} ± {err:.1g}"


def seed_mean(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with its ``seed`` dimension averaged out: every numeric variable is the mean over
    the seeds, and ``<name>_err`` the standard error of that mean, the larger of the spread
    over seeds, s / sqrt(n), and the runs' own errors (a ``<name>_err`` of each run, combined
    as sqrt(sum err^2) / n), n the number of seeds with a value (NaN marks a run that failed
    or was not averaged). Counts are summed; the point directories of every seed are kept
    as ``point_dirs`` along ``seed_run``. A Dataset without seeds is returned with its own
    errors."""
    if "seed" not in ds.dims:
        return ds
    n = ds.sizes["seed"]
    out = {}
    for name, var in ds.data_vars.items():
        if "seed" not in var.dims:
            out[name] = var
            continue
        if var.dtype.kind not in "biuf":
            continue
        if name.endswith("_err"):
            continue
        if name in _SUMMED:
            out[name] = var.sum("seed")
            continue
        mean = var.mean("seed", skipna=True)
        mean.attrs = dict(var.attrs)
        out[name] = mean
        # over the seeds that have a value (a failed or unaveraged run holds NaN)
        have = var.count("seed") if var.dtype.kind == "f" else xr.full_like(mean, n, dtype=int)
        if n > 1 and var.dtype.kind == "f":
            spread = var.std("seed", ddof=1, skipna=True) / np.sqrt(have.where(have > 1))
        else:
            spread = xr.full_like(mean, np.nan, dtype=float)
        own = ds.get(f"{name}_err")
        if own is not None and "seed" in own.dims:
            inner = np.sqrt((own.where(np.isfinite(var)) ** 2).sum("seed", skipna=True))
            inner = (inner / have.where(have > 0)).where(have > 0)
            err = xr.where(np.isfinite(spread), np.fmax(spread, inner), inner)
        else:
            err = spread
        err.attrs = {"long_name": f"standard error of {name}", "units": var.attrs.get("units", "")}
        out[f"{name}_err"] = err
    red = xr.Dataset(out, attrs=dict(ds.attrs))
    for c, coord in ds.coords.items():
        if c == "seed":
            continue
        if "seed" in coord.dims:
            if coord.dtype.kind in "biuf":
                red = red.assign_coords({c: coord.mean("seed")})
        elif c not in red.coords:
            red = red.assign_coords({c: coord})
    if "point_dir" in ds:
        dirs = ds["point_dir"].transpose(..., "seed").drop_vars("seed", errors="ignore")
        red["point_dirs"] = dirs.rename(seed="seed_run")
    red.attrs["seeds"] = [int(s) for s in np.atleast_1d(ds["seed"].values)]
    return red


def by_point(ds: xr.Dataset) -> list[xr.Dataset]:
    """The points of a (seed-averaged) study, one Dataset each."""
    if "point" not in ds.dims:
        return [ds]
    return [ds.isel(point=i) for i in range(ds.sizes["point"])]


def estimate(ds: xr.Dataset, name: str) -> Estimate:
    """The scalar ``name`` of one point with its ``<name>_err``."""
    value = float(ds[name]) if name in ds else math.nan
    err = float(ds[f"{name}_err"]) if f"{name}_err" in ds else math.nan
    return Estimate(value, err)


# ---------------------------------------------------------------------------- profiles


def _profile(point: xr.Dataset, name: str) -> np.ndarray:
    return np.asarray(point[name].values, dtype=float)


def wall_slip(point: xr.Dataset) -> Estimate:
    """The slip at the walls, in U: the mean of u in the strip at the lower wall and of
    U - u in the strip at the upper wall (strips H/20 wide: the disks that touch the wall).
    The error is half their difference."""
    u = _profile(point, "u")
    speed = 1.0
    lower, upper = u[0], speed - u[-1]
    return Estimate(0.5 * (lower + upper), 0.5 * abs(lower - upper))


def _mid(values: np.ndarray, width: float = 0.2) -> float:
    n = len(values)
    k = max(1, int(round(width * n / 2)))
    c = n // 2
    return float(np.nanmean(values[c - k : c + k]))


def wall_ratios(point: xr.Dataset) -> dict[str, float]:
    """nu and T in the two wall strips over their values in the central fifth of the gap."""
    nu = _profile(point, "nu")
    t = _profile(point, "T")
    wall_nu = 0.5 * (nu[0] + nu[-1])
    wall_t = 0.5 * (t[0] + t[-1])
    return {"nu": wall_nu / _mid(nu), "T": wall_t / _mid(t)}


def bulk_uniformity(point: xr.Dataset, margin: float = 0.2) -> dict[str, float]:
    """How far the profiles are from linear u and uniform nu, T inside ``margin`` H of the
    walls: the largest deviation of u from its least-squares line (in U), and the relative
    spread (std / mean) of nu and T across those strips."""
    yh = np.asarray(point["y_over_H"].values, dtype=float)
    inside = (yh >= margin) & (yh <= 1.0 - margin)
    u = _profile(point, "u")[inside]
    coef = np.polyfit(yh[inside], u, 1)
    dev = float(np.max(np.abs(u - np.polyval(coef, yh[inside]))))
    out = {"u_dev": dev, "slope": float(coef[0])}
    for name in ("nu", "T"):
        vals = _profile(point, name)[inside]
        out[f"{name}_spread"] = float(np.std(vals) / np.mean(vals))
    return out


def central_share(point: xr.Dataset) -> float:
    """The part of U taken up by the central half of the gap, u(3H/4) - u(H/4), in U: 0.5 for
    uniform shear, 0 for a plug (interpolated between strips)."""
    yh = np.asarray(point["y_over_H"].values, dtype=float)
    u = _profile(point, "u")
    return float(np.interp(0.75, yh, u) - np.interp(0.25, yh, u))


# ---------------------------------------------------------------------------- trends


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman's rank correlation of finite pairs (NaN for fewer than three)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return math.nan
    rx = np.argsort(np.argsort(x[ok])).astype(float)
    ry = np.argsort(np.argsort(y[ok])).astype(float)
    return float(np.corrcoef(rx, ry)[0, 1])


def slope_sign(x: Sequence[float], y: Sequence[float]) -> tuple[int, int]:
    """Of the successive steps in x order, how many go up and how many down in y."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    order = np.argsort(x[ok])
    d = np.diff(y[ok][order])
    return int((d > 0).sum()), int((d < 0).sum())


# ---------------------------------------------------------------------------- distributions


def maxwellian_distance(point: xr.Dataset, name: str = "f_X") -> float:
    """Total-variation distance 1/2 int |f - f_M| dX between the measured distribution of X
    (eq. 6) and the 2-D Maxwellian 2 X exp(-X^2): 0 for a Maxwellian, at most 1."""
    from granflow.theory import maxwellian_x

    x = np.asarray(point["X"].values, dtype=float)
    f = np.asarray(point[name].values, dtype=float)
    dx = float(np.mean(np.diff(x)))
    # the exact bin integrals of the Maxwellian: exp(-a^2) - exp(-b^2)
    lo, hi = x - 0.5 * dx, x + 0.5 * dx
    fm = (np.exp(-(np.maximum(lo, 0.0) ** 2)) - np.exp(-(hi**2))) / dx
    ok = np.isfinite(f)
    tail = max(0.0, 1.0 - float(np.sum(fm[ok]) * dx))  # Maxwellian mass beyond the bins
    _ = maxwellian_x  # the same curve, as the figures draw it
    return float(0.5 * (np.sum(np.abs(f[ok] - fm[ok])) * dx + tail))


def peaks(x: np.ndarray, y: np.ndarray, *, above: float, prominence: float = 0.1) -> list[float]:
    """Positions of the local maxima of ``y`` (smoothed over three bins) that rise more than
    ``prominence`` times their height above the lower of the neighbouring minima, at x >
    ``above``."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(y) < 5:
        return []
    ys = np.convolve(np.nan_to_num(y), np.ones(3) / 3.0, mode="same")
    out = []
    for i in range(1, len(ys) - 1):
        if x[i] <= above or not (ys[i] > ys[i - 1] and ys[i] >= ys[i + 1]):
            continue
        left = ys[: i + 1][::-1]
        right = ys[i:]
        lmin = np.min(left[: np.argmax(left > ys[i]) or None])
        rmin = np.min(right[: np.argmax(right > ys[i]) or None])
        if ys[i] - max(lmin, rmin) > prominence * ys[i]:
            out.append(float(x[i]))
    return out
