"""The paper's claims, one check each: what we measured, with its error, and whether it holds.

Each :class:`Claim` quotes a finding of Campbell & Brennen (1985), names the figures it belongs
to and the studies it reads, and states its test in ``criterion`` before any number is seen;
``check(ctx)`` returns a :class:`Verdict`: the measured value (with its standard error where
one exists), ``"yes"``, ``"partly"`` or ``"no"``, and by how much we disagree where we do.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr

from granflow.reproduce.analysis import (
    Estimate,
    bulk_uniformity,
    by_point,
    central_share,
    estimate,
    maxwellian_distance,
    peaks,
    spearman,
    wall_ratios,
    wall_slip,
)
from granflow.reproduce.figures import Context, eq3_rh

__all__ = ["CLAIMS", "Claim", "Verdict", "caption_gaps"]


@dataclass(frozen=True)
class Verdict:
    """The outcome of one claim's check."""

    value: str
    holds: str  # "yes", "partly" or "no"
    note: str = ""


@dataclass(frozen=True)
class Claim:
    key: str
    figures: tuple[int, ...]
    text: str
    criterion: str
    studies: tuple[str, ...]
    check: Callable[[Context], Verdict]


def _f(x: float, digits: int = 3) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}g}"


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


def _series(ds: xr.Dataset, name: str) -> np.ndarray:
    return np.asarray(ds[name].values, dtype=float)


# --------------------------------------------------------------------------------------------
# units and geometry


#: The captions' H/R, by study and point (figure 5's from each point's sigma_N, eq. 3).
CAPTION_H = {
    "fig03": (1 / 0.025, 1 / 0.042, 1 / 0.051),
    "fig04": (1 / 0.025, 1 / 0.034, 1 / 0.048),
}


def caption_gaps(ctx: Context) -> list[tuple[str, int, float, Estimate, Estimate]]:
    """(study, point, caption H/R, measured H/R, bulk nu) for figures 3-5."""
    rows = []
    for name in ("fig03", "fig04", "fig05"):
        ds = ctx.study(name)
        targets = CAPTION_H.get(name) or [1.0 / r for r in eq3_rh(ds)]
        for i, (target, p) in enumerate(zip(targets, by_point(ds), strict=True)):
            rows.append((name, i, target, estimate(p, "H"), estimate(p, "nu_bulk")))
    return rows


def _check_gaps(ctx: Context) -> Verdict:
    rows = caption_gaps(ctx)
    devs = [float(h) / t - 1.0 for _, _, t, h, _ in rows]
    worst = max(devs, key=abs)
    text = "; ".join(
        f"{int(name[3:])}.{i + 1}: {float(h):.1f}/{t:.1f}" for name, i, t, h, _ in rows
    )
    ok = all(abs(d) <= 0.05 for d in devs)
    return Verdict(f"H/R reached / caption: {text}", _yes(ok),
                   f"largest deviation {100 * worst:+.1f} %")  # fmt: skip


def _check_units(ctx: Context) -> Verdict:
    ds = ctx.study("fig05")
    rh = eq3_rh(ds)
    p = by_point(ds)[int(np.argmin(np.abs(np.asarray(rh) - 0.042)))]
    nu = estimate(p, "nu_bulk")
    units = ctx.study("units")
    heights = _series(units, "H")  # (normal_stress, particles)
    stresses = np.asarray(units["normal_stress"].values, dtype=float)
    ranges = []
    for k, s in enumerate(stresses):
        factor = s / 1e-4
        ranges.append(f"{factor / math.pi:.0f} pi: H/R {np.nanmin(heights[k]):.1f}-"
                      f"{np.nanmax(heights[k]):.1f}")  # fmt: skip
    two_pi = heights[int(np.argmax(stresses))]
    one_pi = heights[int(np.argmin(stresses))]
    reach_2pi = bool(np.any(np.abs(two_pi / 40.0 - 1.0) <= 0.05))
    reach_pi = bool(np.any(np.abs(one_pi / 40.0 - 1.0) <= 0.05))
    close = abs(float(nu) - 0.56) <= 0.05
    holds = "yes" if (close and reach_2pi and not reach_pi) else "partly" if reach_2pi else "no"
    ns = ", ".join(str(int(n)) for n in units["particles"].values)
    return Verdict(
        f"eq. (3)'s case: nu = {nu.text()} (figure 2(a): 0.56); sigma_N = 0.0001 converted "
        f"with {'; '.join(ranges)} for N = {ns}",
        holds,
        f"nu is {100 * (float(nu) / 0.56 - 1):+.0f} % off 0.56; H/R = 40 (caption) is "
        f"{'reached' if reach_2pi else 'not reached'} with 2 pi and "
        f"{'reached' if reach_pi else 'never reached'} with pi",
    )


def _check_length(ctx: Context) -> Verdict:
    ds = ctx.study("length")
    a, b = by_point(ds)
    parts, ok = [], True
    for name in ("nu_bulk", "f_yy", "f_xy", "S_prime", "friction"):
        x, y = estimate(a, name), estimate(b, name)
        diff = float(y) - float(x)
        err = math.hypot(x.err, y.err) if math.isfinite(x.err) and math.isfinite(y.err) else 0.0
        rel = diff / float(x)
        within = abs(diff) <= max(2.0 * err, 0.03 * abs(float(x)))
        ok &= within
        parts.append(f"{name} {100 * rel:+.1f} %" + ("" if within else " (beyond 2 sigma)"))
    lengths = [int(v) for v in np.atleast_1d(ctx.raw("length")["length"].values)]
    return Verdict(
        f"L = {lengths[1]} R against L = {lengths[0]} R: {', '.join(parts)}",
        _yes(ok),
        "change over the shorter cell's value, against the combined standard errors",
    )


# --------------------------------------------------------------------------------------------
# profiles (figures 3-5, 8, fixed gap)


def _check_slip(ctx: Context) -> Verdict:
    slips = [wall_slip(p) for p in by_point(ctx.study("fig03"))]
    text = ", ".join(f"{100 * s:.0f} +- {100 * s.err:.0f} %" for s in slips)
    inside = [0.2 <= s <= 0.25 for s in slips]
    near = [0.15 <= s <= 0.30 for s in slips]
    holds = "yes" if all(inside) else "partly" if all(near) else "no"
    off = [100 * (s - 0.25) if s > 0.25 else 100 * (s - 0.2) if s < 0.2 else 0.0 for s in slips]
    return Verdict(f"slip of U at type-A walls (three cases): {text}", holds,
                   "distance from the 20-25 % band: "
                   + ", ".join(f"{o:+.0f} points" for o in off))  # fmt: skip


def _check_layers(ctx: Context) -> Verdict:
    def layered(p):
        r = wall_ratios(p)
        return r, r["nu"] < 0.8 and r["T"] > 1.5

    a = [layered(p) for p in by_point(ctx.study("fig03"))]
    b = [layered(p) for p in by_point(ctx.study("fig04"))]
    fmt = lambda rs: ", ".join(f"{r['nu']:.2f}/{r['T']:.2f}" for r, _ in rs)  # noqa: E731
    ok_a = all(flag for _, flag in a)
    ok_b = not any(flag for _, flag in b)
    holds = "yes" if ok_a and ok_b else "partly" if ok_a or ok_b else "no"
    return Verdict(f"nu_wall/nu_centre and T_wall/T_centre, type A: {fmt(a)}; type B: {fmt(b)}",
                   holds, "a wall layer: nu ratio < 0.8 with T ratio > 1.5")  # fmt: skip


def _check_uniform(ctx: Context) -> Verdict:
    rows = [bulk_uniformity(p) for p in by_point(ctx.study("fig04"))]
    ok = [r["u_dev"] < 0.03 and r["nu_spread"] < 0.1 and r["T_spread"] < 0.2 for r in rows]
    text = "; ".join(f"u off its line by {r['u_dev']:.3f} U, nu spread {100 * r['nu_spread']:.1f} %"
                     f", T spread {100 * r['T_spread']:.0f} %" for r in rows)  # fmt: skip
    slopes = ", ".join(f"{r['slope']:.2f}" for r in rows)
    return Verdict(
        f"type B, central 60 % of the gap: {text}",
        "yes" if all(ok) else "partly" if any(ok) else "no",
        f"bulk slope du/d(y/H) = {slopes} U (1 for a linear profile wall to wall)",
    )


def _check_plug(ctx: Context) -> Verdict:
    ds = ctx.study("fixed_gap")
    walls = [str(w) for w in ds["wall"].values]
    rows = []
    plugs = []
    for w, p in zip(walls, by_point(ds), strict=True):
        share = central_share(p)
        r = wall_ratios(p)
        rows.append(f"type {w}: central half takes {share:.2f} U, nu_wall/nu_centre {r['nu']:.2f}")
        plugs.append(share < 0.1 and r["nu"] < 0.5)
    holds = "yes" if all(plugs) else "partly" if any(plugs) else "no"
    return Verdict("; ".join(rows), holds,
                   "a plug: the central half takes < 0.1 U (0.5 in uniform shear) and the wall "
                   "strips hold < half the centre's solid fraction")  # fmt: skip


def _check_t_scaling(ctx: Context) -> Verdict:
    ds = ctx.study("fig05")
    vals = []
    for p in by_point(ds):
        t = estimate(p, "T_bulk")
        h2 = float(p["H"]) ** 2
        vals.append(Estimate(float(t) * h2, t.err * h2))
    arr = np.array([float(v) for v in vals])
    spread = float(np.std(arr) / np.mean(arr))
    return Verdict("T (H/R)^2 / U^2 at R/H = " + ", ".join(f"{r}" for r in eq3_rh(ds)) + ": "
                   + ", ".join(v.text() for v in vals), _yes(spread < 0.1),
                   f"relative spread {100 * spread:.1f} % (holds below 10 %)")  # fmt: skip


def _check_nu_rh(ctx: Context) -> Verdict:
    ds = ctx.study("fig05")
    vals = [estimate(p, "nu_bulk") for p in by_point(ds)]
    arr = np.array([float(v) for v in vals])
    spread = float(np.std(arr) / np.mean(arr))
    return Verdict("nu_bulk: " + ", ".join(v.text() for v in vals), _yes(spread < 0.05),
                   f"relative spread {100 * spread:.1f} % (holds below 5 %)")  # fmt: skip


def _check_spin(ctx: Context) -> Verdict:
    vals = [estimate(p, "spin_scaled_bulk") for p in by_point(ctx.study("fig04"))]
    ok = [0.4 <= v <= 0.6 for v in vals]
    mean = float(np.mean([float(v) for v in vals]))
    return Verdict("-<w> H/U in the bulk: " + ", ".join(v.text() for v in vals),
                   "yes" if all(ok) else "partly" if any(ok) else "no",
                   f"mean {mean:.2f}, {100 * (mean / 0.5 - 1):+.0f} % off 1/2")  # fmt: skip


# --------------------------------------------------------------------------------------------
# against nu (figures 6, 7, 10-12)


def _trend(ctx: Context, name: str, sign: int, studies=("nu_ep06", "nu_ep08")) -> Verdict:
    parts, verdicts = [], []
    for st in studies:
        ds = ctx.study(st)
        nu, y = _series(ds, "nu_bulk"), _series(ds, name)
        rho = spearman(nu, y)
        top = float(nu[int(np.nanargmax(y) if sign > 0 else np.nanargmin(y))])
        parts.append(f"e_p = {st[-2]}.{st[-1]}: rank correlation {rho:+.2f}, "
                     f"{'max' if sign > 0 else 'min'} at nu = {top:.2f}")  # fmt: skip
        verdicts.append("yes" if sign * rho >= 0.8 else "partly" if sign * rho > 0 else "no")
    holds = "yes" if all(v == "yes" for v in verdicts) else (
        "no" if all(v == "no" for v in verdicts) else "partly")  # fmt: skip
    return Verdict(
        "; ".join(parts),
        holds,
        f"holds for a rank correlation with nu {'>= +0.8' if sign > 0 else '<= -0.8'}",
    )


def _check_s(ctx: Context) -> Verdict:
    a, b = _trend(ctx, "S", +1), _trend(ctx, "S_prime", +1)
    holds = a.holds if a.holds == b.holds else "partly"
    return Verdict(f"S: {a.value}. S': {b.value}", holds, a.note)


def _check_friction(ctx: Context) -> Verdict:
    return _trend(ctx, "friction", -1)


def _check_partition(ctx: Context) -> Verdict:
    ds = ctx.study("nu_ep08")
    uu, vv, ww = (_series(ds, n) for n in ("uu_scaled", "vv_scaled", "ww_scaled"))
    order = (uu > vv) & (uu > ww) & (ww < vv)
    share = float(order.mean())
    falls = [spearman(_series(ds, "nu_bulk"), x) for x in (uu, vv, ww)]
    ok = share >= 0.8 and all(f <= -0.8 for f in falls)
    return Verdict(f"uu > vv > ww at {order.sum()} of {len(order)} points; rank correlations "
                   f"with nu {', '.join(f'{f:+.2f}' for f in falls)}", _yes(ok),
                   "holds when the order is kept at >= 80 % of the points and all three fall "
                   "with nu (rank correlation <= -0.8)")  # fmt: skip


def _js_ratios(ctx: Context, name: str):
    from granflow.theory import jenkins_savage_fxy, jenkins_savage_fyy, nu_3d

    ds = ctx.study("nu_ep06")
    func = {"f_xy": jenkins_savage_fxy, "f_yy": jenkins_savage_fyy}[name]
    nu = _series(ds, "nu_bulk")
    ratio = _series(ds, name) / np.asarray(func(nu_3d(nu), 0.6))
    return nu, ratio


def _check_js(ctx: Context) -> Verdict:
    from granflow.flows.couette_cell import PAPER_STRESS_FACTOR

    parts, ok, ok_paper = [], True, True
    for name in ("f_xy", "f_yy"):
        nu, ratio = _js_ratios(ctx, name)
        d = ratio[nu >= 0.7]
        lo = ratio[nu <= 0.3]
        dp = d / PAPER_STRESS_FACTOR
        parts.append(
            f"{name}/JS = {', '.join(f'{r:.2g}' for r in d)} at nu >= 0.7 "
            f"({', '.join(f'{r:.2g}' for r in dp)} in the paper's unit) and "
            f"{_f(float(np.min(lo)), 2)}-{_f(float(np.max(lo)), 2)} at nu <= 0.3"
        )
        low_ok = bool(np.all(lo / PAPER_STRESS_FACTOR > 3.0))
        ok &= bool(len(d) and np.all((d > 0.5) & (d < 2.0)) and np.all(lo > 3.0))
        ok_paper &= bool(len(dp) and np.all((dp > 0.5) & (dp < 2.0)) and low_ok)
    holds = "yes" if ok else "partly" if ok_paper else "no"
    return Verdict(
        "; ".join(parts),
        holds,
        "holds when f/f_JS is within a factor 2 at nu >= 0.7 and above 3 at "
        "nu <= 0.3, in granflow's unit (partly: only with f / 2 pi, the unit of "
        "the paper's sigma_N); JS at nu_3D of eq. (8), read as equal mean spacing",
    )


def _check_kinetic(ctx: Context) -> Verdict:
    ds = ctx.study("nu_ep06")
    nu = _series(ds, "nu_bulk")
    share = _series(ds, "kinetic_fraction_xy")
    lo = int(np.nanargmin(nu))
    hi = int(np.nanargmax(nu))
    rho = spearman(nu, share)
    _, ratio = _js_ratios(ctx, "f_xy")
    collisional = ratio * (1.0 - share)
    ok = share[lo] > 0.5 and rho <= -0.8
    return Verdict(f"kinetic share of the bulk shear stress {share[lo]:.2f} at nu = {nu[lo]:.2f},"
                   f" {share[hi]:.2f} at nu = {nu[hi]:.2f} (rank correlation {rho:+.2f}); the "
                   f"collisional part alone over JS: {collisional[lo]:.2g} at the lowest nu",
                   _yes(ok), "holds when the kinetic share exceeds half at the lowest nu and "
                   "falls with nu")  # fmt: skip


# --------------------------------------------------------------------------------------------
# distributions (figures 9, 14, 15)


def _distances(ctx: Context):
    """(S', distance to the Maxwellian, nu, e_p) of the type-B runs of figure 9, and the
    type-A runs' (S', distance)."""
    ds = ctx.study("fig09")
    rows, rows_a = [], []
    for w, p in zip([str(w) for w in ds["wall"].values], by_point(ds), strict=True):
        sp, d = float(p["S_prime"]), maxwellian_distance(p)
        if w == "B":
            rows.append((sp, d, float(p["nu_bulk"]), float(p["restitution"])))
        else:
            rows_a.append((sp, d))
    return np.array(rows), np.array(rows_a).reshape(-1, 2)


def _check_maxwell(ctx: Context) -> Verdict:
    rows, _ = _distances(ctx)
    sp, d = rows[:, 0], rows[:, 1]
    low = int(np.argmin(sp))
    rho = spearman(sp, d)
    ok = d[low] < 0.05 and rho > 0.5
    return Verdict(f"total-variation distance to 2X exp(-X^2): {d[low]:.3f} at the smallest "
                   f"S' = {sp[low]:.2f}, {d[int(np.argmax(sp))]:.3f} at the largest "
                   f"S' = {sp.max():.2f}; rank correlation with S' {rho:+.2f}",
                   "yes" if ok else "partly" if d[low] < 0.05 or rho > 0.5 else "no",
                   "holds when the distance is below 0.05 at small S' and grows with S' "
                   "(rank correlation > 0.5)")  # fmt: skip


def _check_s_alone(ctx: Context) -> Verdict:
    rows, rows_a = _distances(ctx)
    sp, d, nu, ep = rows.T
    coef = np.polyfit(sp, d, 2)
    resid = d - np.polyval(coef, sp)
    r_nu = spearman(nu, resid)
    r_ep = spearman(ep, resid)
    spa, da = rows_a[:, 0], rows_a[:, 1]
    fit_a = np.polyval(coef, spa)
    stronger = [x > 1.5 * max(f, 1e-3) for x, f in zip(da, fit_a, strict=True)]
    ok_b = abs(r_nu) < 0.5 and abs(r_ep) < 0.5
    ok = ok_b and all(stronger)
    return Verdict(
        f"type B: after the trend in S', the residual's rank correlation with nu {r_nu:+.2f}, "
        f"with e_p {r_ep:+.2f}; type A: distances {', '.join(f'{x:.3f}' for x in da)} at "
        f"S' = {', '.join(f'{x:.2f}' for x in spa)}, where type B gives "
        f"{', '.join(f'{x:.3f}' for x in fit_a)}",
        "yes" if ok else "partly" if ok_b or all(stronger) else "no",
        "S' alone: residual correlations within +-0.5; type A stronger: 1.5 times type B's",
    )


def _angle_fit(p: xr.Dataset):
    """Best shift (deg, paper's convention) of eq. (10) onto the measured P(theta) and the
    rms misfit before and after, relative to the measured anisotropy."""
    from granflow.theory import savage_jeffrey_p

    theta = np.asarray(p["theta"].values, dtype=float)
    meas = np.asarray(p["P"].values, dtype=float)
    s, sp = float(p["S"]), float(p["S_prime"])
    aniso = float(np.sqrt(np.mean((meas - 1 / math.pi) ** 2)))
    best = (math.inf, 0.0)
    for shift in np.radians(np.arange(-45.0, 45.5, 1.0)):
        th = savage_jeffrey_p(theta - shift, s, sp)
        err = float(np.sqrt(np.mean((meas - th) ** 2)))
        best = min(best, (err, shift))
    plain = float(np.sqrt(np.mean((meas - savage_jeffrey_p(theta, s, sp)) ** 2)))
    # the paper measures theta clockwise: a shift of +d counter-clockwise is -d there
    return -math.degrees(best[1]), plain / aniso, best[0] / aniso


def _check_eq10(ctx: Context) -> Verdict:
    rows = [_angle_fit(p) for p in by_point(ctx.study("fig14"))]
    ok = all(after < 0.5 for _, _, after in rows)
    return Verdict("; ".join(f"best shift {d:+.0f} deg, misfit {b:.2f} -> {a:.2f} of the "
                             "anisotropy" for d, b, a in rows), _yes(ok),
                   "holds when eq. (10), shifted, leaves less than half the measured "
                   "anisotropy (rms) unexplained")  # fmt: skip


def _p_at(p: xr.Dataset, degrees: float) -> float:
    theta = np.degrees(np.asarray(p["theta"].values, dtype=float))
    return float(np.interp(degrees, theta, np.asarray(p["P"].values, dtype=float)))


def _check_peak0(ctx: Context) -> Verdict:
    ds = ctx.study("nu_ep06")
    nu = _series(ds, "nu_bulk")
    p0 = np.array([math.pi * _p_at(p, 0.0) for p in by_point(ds)])
    dense = nu >= 0.3
    rho = spearman(nu[dense], p0[dense])
    return Verdict(
        "pi P(0) = "
        + ", ".join(f"{v:.2f}" for v in p0)
        + " at nu = "
        + ", ".join(f"{v:.2f}" for v in nu),
        _yes(rho >= 0.8),
        f"rank correlation with nu above 0.3: {rho:+.2f} (holds >= 0.8)",
    )


def _check_sharp(ctx: Context) -> Verdict:
    ds = ctx.study("nu_ep06")
    nu = _series(ds, "nu_bulk")
    p = by_point(ds)[int(np.nanargmax(nu))]
    theta = np.degrees(np.asarray(p["theta"].values, dtype=float))
    prob = np.asarray(p["P"].values, dtype=float)
    near = (np.abs(theta) <= 15.0) | (np.abs(theta) >= 75.0)
    share = float(np.sum(prob[near]) / np.sum(prob))
    peak = float(math.pi * np.max(prob))
    return Verdict(
        f"at nu = {float(np.nanmax(nu)):.3f}: {100 * share:.0f} % of collisions "
        f"within 15 deg of 0 or +-90 deg (33 % if isotropic); pi P_max = {peak:.2f}",
        _yes(share > 0.6 and peak > 3.0),
        "holds for more than 60 % near 0 and +-90 deg and a peak above 3/pi",
    )


def _check_layers_pairs(ctx: Context) -> Verdict:
    ds = ctx.study("nu_ep06")
    nu = _series(ds, "nu_bulk")
    p = by_point(ds)[int(np.nanargmax(nu))]
    x = np.asarray(p["separation"].values, dtype=float)
    found = peaks(x, np.asarray(p["P_y"].values, dtype=float), above=1.0, prominence=0.2)
    first = found[:3]
    at = [min(found, key=lambda v, k=k: abs(v - 2.0 * k)) if found else math.nan for k in (1, 2)]
    ok = all(abs(v - 2.0 * k) <= 0.3 for v, k in zip(at, (1, 2), strict=True))
    return Verdict(f"P(|y - y0|) peaks at {', '.join(f'{v:.2f}' for v in first)} R at "
                   f"nu = {float(np.nanmax(nu)):.3f}", "yes" if ok else
                   "partly" if len(first) >= 2 else "no",
                   "holds for peaks within 0.3 R of 2R and 4R")  # fmt: skip


def _check_convergence(ctx: Context) -> Verdict:
    def runs(names):
        cpp, strain, flags = [], [], []
        for name in names:
            ds = ctx.raw(name)
            cpp.append(_series(ds, "converged_at").ravel())
            strain.append(
                _series(ds, "converged_at_strain").ravel()
                if "converged_at_strain" in ds
                else np.full(cpp[-1].shape, np.nan)
            )
            flags.append(_series(ds, "converged").ravel() if "converged" in ds
                         else np.isfinite(cpp[-1]).astype(float))  # fmt: skip
        return np.concatenate(cpp), np.concatenate(strain), np.concatenate(flags)

    def median(x):
        x = x[np.isfinite(x)]
        return float(np.median(x)) if x.size else math.nan

    b, b_strain, b_ok = runs(("nu_ep06", "nu_ep08", "fig04", "fig05"))
    a, a_strain, _ = runs(("fig03",))
    settled = np.isfinite(b)
    med_b = median(b)
    ok = settled.mean() >= 0.8 and med_b <= 700.0
    return Verdict(f"type B: settled after a median {_f(med_b)} collisions per particle "
                   f"({_f(median(b_strain))} strains), {int(settled.sum())} of {b.size} runs "
                   f"settled, {int(np.nansum(b_ok))} also steady while averaging; type A: "
                   f"median {_f(median(a))} ({_f(median(a_strain))} strains), "
                   f"{int(np.isfinite(a).sum())} of {a.size} settled",
                   "yes" if ok else "partly" if settled.mean() >= 0.5 else "no",
                   "holds for a type-B median near 500 (<= 700) with >= 80 % of the runs "
                   "settled (the drift test of granflow.flows.convergence); type A takes longer "
                   "here")  # fmt: skip


# --------------------------------------------------------------------------------------------
# the list


CLAIMS: list[Claim] = [
    Claim("units", (3, 4, 5),
          "The paper's sigma_N is a stress per area of disks read as cylinders of thickness 2R "
          "(our reading): eq. (3)'s case has the solid fraction of figure 2(a), about 0.56, "
          "and figure 4's first case (sigma_N (H/R)^2 = 0.16) is a steady flow",
          "nu within 0.05 of 0.56, and H/R = 40 within 5 % with 2 pi, never with pi",
          ("fig05", "units"), _check_units),
    Claim("caption_gaps", (3, 4, 5), "R/H as in the captions of figures 3-5",
          "H/R within 5 % of each caption's value", ("fig03", "fig04", "fig05"), _check_gaps),
    Claim("length", (4,),
          "L long enough not to matter (section 2): doubling it changes nothing",
          "every scalar within 2 standard errors or 3 %", ("length",), _check_length),
    Claim("slip", (3,), "Slip of about 20-25 % of U at either type-A wall",
          "each case's slip in 20-25 % (partly: 15-30 %)", ("fig03",), _check_slip),
    Claim("wall_layers", (3, 4),
          "Low-density, hot layers at type-A walls; none with type B",
          "wall strip nu < 0.8 and T > 1.5 times the centre's in every type-A case, in no "
          "type-B case", ("fig03", "fig04"), _check_layers),
    Claim("uniform_B", (4,), "Type B: linear u, uniform nu and T across the depth",
          "u within 0.03 U of a line, nu within 10 %, T within 20 % (central 60 %)",
          ("fig04",), _check_uniform),
    Claim("plug", (), "With the walls at a fixed distance the bulk loses contact with the "
          "walls and travels as a plug (section 2)",
          "central half takes < 0.1 U and wall nu < half the centre's", ("fixed_gap",),
          _check_plug),
    Claim("T_scaling", (5,), "T proportional to (U/H)^2 at constant nu (figure 5)",
          "T (H/R)^2 within 10 % across R/H", ("fig05",), _check_t_scaling),
    Claim("nu_vs_RH", (5,), "nu independent of R/H under eq. (3)",
          "nu_bulk within 5 % across R/H", ("fig05",), _check_nu_rh),
    Claim("spin", (8,), "<w> about -U/(2H) across the depth (type B)",
          "-<w> H/U in the bulk within 0.4-0.6 in each case", ("fig04",), _check_spin),
    Claim("S_increasing", (6,), "S and S' are increasing functions of nu",
          "rank correlation with nu >= 0.8 for both e_p", ("nu_ep06", "nu_ep08"), _check_s),
    Claim("partition", (7,), "<u'^2> the largest, beta R^2 <w'^2> the smallest part of T; "
          "all three scaled parts decrease with nu",
          ">= 80 % of points ordered, all three falling with nu", ("nu_ep08",),
          _check_partition),
    Claim("maxwellian", (9,), "X near-Maxwellian for small S', deviating as S' grows",
          "distance < 0.05 at the smallest S', growing with S'", ("fig09",), _check_maxwell),
    Claim("S_alone", (9,), "The deviation depends on S' alone (not on nu or e_p) in type-B "
          "flow, and is much stronger in type-A flow",
          "no residual trend with nu or e_p; type A 1.5 times type B at its S'",
          ("fig09",), _check_s_alone),
    Claim("friction", (12,), "The friction coefficient decreases with nu",
          "rank correlation with nu <= -0.8 for both e_p", ("nu_ep06", "nu_ep08"),
          _check_friction),
    Claim("js", (10, 11), "Agreement with Jenkins & Savage only at large nu",
          "f/f_JS within a factor 2 at nu >= 0.7, above 3 at nu <= 0.3", ("nu_ep06",),
          _check_js),
    Claim("kinetic", (10, 11), "The kinetic (streaming) share of the stress explains the gap "
          "at low nu", "kinetic share > 1/2 at the lowest nu, falling with nu", ("nu_ep06",),
          _check_kinetic),
    Claim("eq10", (14,), "P(theta) as eq. (10) at low density, with an angular shift",
          "shifted eq. (10) leaves < half the anisotropy", ("fig14",), _check_eq10),
    Claim("peak0", (15,), "A peak at theta = 0 growing with nu",
          "pi P(0) rising with nu above 0.3 (rank correlation >= 0.8)", ("nu_ep06",),
          _check_peak0),
    Claim("sharp", (15,), "Only sharp peaks (at 0 and near +-pi/2) at nu = 0.76",
          "> 60 % of collisions within 15 deg of 0 or +-90 deg, peak > 3/pi", ("nu_ep06",),
          _check_sharp),
    Claim("layers", (16,), "Peaks at 2R, 4R, ... in P(|y - y0|): layers",
          "peaks within 0.3 R of 2R and 4R at the densest point", ("nu_ep06",),
          _check_layers_pairs),
    Claim("convergence", (), "Convergence in about 500 collisions per particle (type A "
          "longer here)", "type-B median <= 700 with >= 80 % settled",
          ("nu_ep06", "nu_ep08", "fig04", "fig05", "fig03"), _check_convergence),
]  # fmt: skip
