"""The results of a Couette run: every profile and scalar of sections 3 and 5 with its error.

All of them are one function of the averaging window's sums (:class:`CouetteAverages`), which
:meth:`granflow.flows.window.AveragingWindow.estimate` evaluates over the whole window and with
each record left out, so each result carries a standard error (``<name>_err``) that includes
every correlation between its parts. The same function over eight consecutive parts of the
window gives the drift test of the averaging phase; the flags (``converged``,
``stress_target_met``, ``momentum_balance_ok``, ``errors_reliable``) and the warnings of the
summary follow from those.

Units: R = m = U = 1; stresses sigma / (rho_p U^2) with rho_p = m / (pi R^2), the form of
``cell.normal_stress`` (``sigma_paper = pi sigma_engine``); f_ij = sigma_ij / (R du/dy)^2
(eq. 7) with du/dy the least-squares slope of u over the bulk strips.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from granflow import engine as eg
from granflow.errors import RunError
from granflow.flows.assembly import merge_measurements
from granflow.flows.convergence import drift_test
from granflow.measure.strips import StripProfiles, profiles_from_sums

__all__ = ["CouetteAverages", "couette_results", "window_shapes"]

STRESS_TO_PAPER = math.pi
#: A flag fails only when the mismatch is beyond three standard errors and beyond this share.
MOMENTUM_SLACK = 0.01
STRESS_SLACK = 0.01
#: Errors counted as reliable need a blocking plateau on these results.
KEY_RESULTS = ("f_xy", "f_yy", "friction", "S", "S_prime", "nu_bulk", "H", "sigma_yy",
               "sigma_xy", "T_bulk")  # fmt: skip

# name: (units, long_name); profiles over y, then scalars
PROFILES = {
    "nu": ("1", "solid fraction: area of disks in the strip over the strip area"),
    "u": ("U", "mean velocity <u> in the flow direction"),
    "v": ("U", "mean velocity <v> normal to the walls"),
    "omega": ("U/R", "mean spin <w> (positive counter-clockwise)"),
    "uu": ("U^2", "<u'^2> = <u^2> - <u>^2 (eq. 1)"),
    "vv": ("U^2", "<v'^2> = <v^2> - <v>^2 (eq. 1)"),
    "ww": ("U^2", "rotational part of the temperature, beta R^2 <w'^2> (eq. 1, 2)"),
    "T": ("U^2", "granular temperature T = <u'^2> + <v'^2> + beta R^2 <w'^2> (eq. 2)"),
    "uv": ("U^2", "velocity covariance <u'v'> = <uv> - <u><v>"),
    "n_disks": ("1", "mean number of disks in the strip (sum of area fractions per sample)"),
    "pk_xx": ("rho_p U^2", "kinetic P_xx"),
    "pk_xy": ("rho_p U^2", "kinetic P_xy"),
    "pk_yy": ("rho_p U^2", "kinetic P_yy"),
    "pc_xx": ("rho_p U^2", "collisional P_xx"),
    "pc_xy": ("rho_p U^2", "collisional P_xy"),
    "pc_yx": ("rho_p U^2", "collisional P_yx"),
    "pc_yy": ("rho_p U^2", "collisional P_yy"),
    "pconv_xy": ("rho_p U^2", "convective momentum flux rho <u><v>"),
    "pconv_yy": ("rho_p U^2", "convective momentum flux rho <v><v>"),
    "spin_scaled": ("1", "scaled spin -omega H / U (figure 8)"),
}
SCALARS = {
    "H": ("R", "mean wall spacing H"),
    "H_std": ("R", "standard deviation of H"),
    "sigma_yy": ("rho_p U^2", "normal wall stress, mean of both walls"),
    "sigma_xy": ("rho_p U^2", "shear wall stress, mean of both walls"),
    "sigma_yy_lower": ("rho_p U^2", "normal stress on the lower wall"),
    "sigma_yy_upper": ("rho_p U^2", "normal stress on the upper wall"),
    "sigma_xy_lower": ("rho_p U^2", "shear stress on the lower wall"),
    "sigma_xy_upper": ("rho_p U^2", "shear stress on the upper wall"),
    "f_yy": ("1", "normal stress function f_yy (eq. 7)"),
    "f_xy": ("1", "shear stress function f_xy (eq. 7)"),
    "friction": ("1", "wall friction coefficient sigma_xy/sigma_yy"),
    "shear_rate": ("U / R", "bulk shear rate du/dy (least squares)"),
    "S": ("1", "S = 2R|du/dy|/T^1/2 (eq. 4)"),
    "S_prime": ("1", "S' = 2R|du/dy|/(<u'^2>+<v'^2>)^1/2 (eq. 5)"),
    "nu_bulk": ("1", "solid fraction in the bulk"),
    "T_bulk": ("U^2", "granular temperature in the bulk"),
    "pk_xy_bulk": ("rho_p U^2", "bulk kinetic P_xy"),
    "pk_yy_bulk": ("rho_p U^2", "bulk kinetic P_yy"),
    "pc_xy_bulk": ("rho_p U^2", "bulk collisional P_xy"),
    "pc_yx_bulk": ("rho_p U^2", "bulk collisional P_yx"),
    "pc_yy_bulk": ("rho_p U^2", "bulk collisional P_yy"),
    "sigma_xy_bulk": (
        "rho_p U^2",
        "bulk momentum flux -(P^k_xy + P^c_yx + rho <u><v>), balances the walls' sigma_xy",
    ),
    "sigma_yy_bulk": (
        "rho_p U^2",
        "bulk momentum flux P^k_yy + P^c_yy + rho <v>^2, balances the walls' sigma_yy",
    ),
    "kinetic_fraction_xy": ("1", "kinetic (streaming) share of the bulk shear stress"),
    "kinetic_fraction_yy": ("1", "kinetic (streaming) share of the bulk normal stress"),
    "momentum_mismatch_xy": ("1", "sigma_xy_bulk / sigma_xy - 1 (0 in a steady flow)"),
    "momentum_mismatch_yy": ("1", "sigma_yy_bulk / sigma_yy - 1 (0 in a steady flow)"),
    "uu_scaled": ("1", "<u'^2>/(UR/H)^2"),
    "vv_scaled": ("1", "<v'^2>/(UR/H)^2"),
    "ww_scaled": ("1", "beta R^2 <w'^2>/(U/H)^2"),
    "spin_scaled_bulk": ("1", "bulk -omega H / U"),
    "collision_rate": ("U / R", "collisions per disk per unit time (2 a pair, 1 a wall)"),
    "tc_fraction": ("1", "share of disk-disk collisions made elastic and smooth by the TC guard"),
    "strain_rate": ("U / R", "mean nominal shear rate U/H over the window (strain / time)"),
    "stress_ratio": ("1", "sigma_yy / sigma_N - 1 (stress control)"),
}


def window_shapes(profiles: StripProfiles) -> dict[str, tuple[int, ...]]:
    """The running totals of a Couette averaging window (see CouetteRun._totals)."""
    prof = profiles.to_arrays()
    nstrip = profiles.nstrips
    return {
        "sums": prof["sums"].shape, "densities": prof["densities"].shape,
        "height_sum": (), "n_samples": (), "dh": (), "dh2": (), "time": (), "strain": (),
        "wall": (4,), "strip_virial": (nstrip, 4), "counts": (4,),
    }  # fmt: skip


class CouetteAverages:
    """The results as a function of the sums over (a part of) the averaging window.

    Every result is a ratio of sums (a mean over samples, an impulse or a virial over the
    elapsed time, a count over a count), so it does not depend on the sums' scale, as
    :meth:`granflow.flows.window.AveragingWindow.estimate` needs. The sums carry one leading
    axis (``batched``): the whole window and each of its jackknife replicas in one call.
    """

    batched = True

    def __init__(self, run):
        cfg = run.config
        self.length = run.length
        self.wall_speed = run.wall_speed
        self.target = run.target
        self.n = run.sim.n
        self.margin = cfg.measure.bulk_margin
        self.beta = cfg.material.inertia
        self.yh = run.profiles.y_over_H
        self.bulk = run._bulk_strips()

    def __call__(self, s):
        n = s["n_samples"]
        tau = s["time"]
        if not (np.all(n > 0) and np.all(tau > 0)):
            raise RuntimeError("no averaging samples yet: run() the averaging phase first")
        res = profiles_from_sums(s["sums"], s["densities"], n, beta=self.beta)
        mean_h = s["height_sum"] / n
        dh = s["dh"] / n
        h_var = np.maximum(s["dh2"] / n - dh * dh, 0.0)
        length = self.length
        wall = s["wall"]
        scale = STRESS_TO_PAPER / (length * tau)
        lower_yy = np.abs(wall[:, 1]) * scale
        upper_yy = np.abs(wall[:, 3]) * scale
        # the fluid drags the upper wall back (-x) and the lower wall forward (+x)
        lower_xy = wall[:, 0] * scale
        upper_xy = -wall[:, 2] * scale
        sigma_yy = 0.5 * (lower_yy + upper_yy)
        sigma_xy = 0.5 * (lower_xy + upper_xy)

        bulk = self.bulk
        shear_rate = _bulk_slope(self.yh[bulk], res["u"][:, bulk]) / mean_h
        weights = np.nan_to_num(res["nu"][:, bulk])
        wsum = weights.sum(axis=1)

        def bulk_mean(values):
            vals = np.nan_to_num(values[:, bulk])
            return np.where(wsum > 0, (vals * weights).sum(axis=1) / wsum, np.nan)

        def bulk_avg(values):
            return _nanmean(values[:, bulk])

        t_bulk = bulk_mean(res["T"])
        uv_bulk = bulk_mean(res["uu"]) + bulk_mean(res["vv"])
        g2 = shear_rate**2
        out = {}
        # profiles: kinetic stress in paper units, the collisional stress per strip from the
        # event loop (virial shared along the line of centres) as a pressure tensor,
        # P^c_ab = sum (r_i - r_j)_a J_b / (A t); for rough disks it is not symmetric (the
        # spins take up the couple, section 3); P_yx, the flux of x momentum across planes of
        # constant y, is what the walls feel
        for name in ("nu", "u", "v", "omega", "uu", "vv", "ww", "T", "uv", "n_disks"):
            out[name] = res[name]
        for comp in ("xx", "xy", "yy"):
            out[f"pk_{comp}"] = res[f"pk_{comp}"] * STRESS_TO_PAPER
        nstrip = self.yh.size
        area = length * mean_h / nstrip
        sv = s["strip_virial"] * (STRESS_TO_PAPER / (area * tau))[:, None, None]
        for k, comp in enumerate(("xx", "xy", "yx", "yy")):
            out[f"pc_{comp}"] = sv[:, :, k]
        # the momentum a mean drift <v> carries (rho <u><v>): zero in a steady state, but over
        # a finite window the slow drift of the disks' centre of mass is not, and the walls
        # feel the whole momentum flux
        out["pconv_xy"] = res["nu"] * res["u"] * res["v"]
        out["pconv_yy"] = res["nu"] * res["v"] ** 2
        out["spin_scaled"] = -res["omega"] * (mean_h / self.wall_speed)[:, None]
        # scalars
        out["H"] = mean_h
        out["H_std"] = np.sqrt(h_var)
        out["sigma_yy"] = sigma_yy
        out["sigma_xy"] = sigma_xy
        out["sigma_yy_lower"] = lower_yy
        out["sigma_yy_upper"] = upper_yy
        out["sigma_xy_lower"] = lower_xy
        out["sigma_xy_upper"] = upper_xy
        out["f_yy"] = sigma_yy / g2
        out["f_xy"] = sigma_xy / g2
        out["friction"] = sigma_xy / sigma_yy
        out["shear_rate"] = shear_rate
        out["S"] = 2.0 * np.abs(shear_rate) / np.sqrt(t_bulk)
        out["S_prime"] = 2.0 * np.abs(shear_rate) / np.sqrt(uv_bulk)
        out["nu_bulk"] = np.mean(res["nu"][:, bulk], axis=1)
        out["T_bulk"] = t_bulk
        for name in ("pk_xy", "pk_yy", "pc_xy", "pc_yx", "pc_yy"):
            out[f"{name}_bulk"] = bulk_avg(out[name])
        # the bulk stress tensor, kinetic plus collisional (section 5: the paper explains the
        # gap to Jenkins & Savage at low nu by the kinetic part); sigma_xy = -P_yx
        kin_xy = -out["pk_xy_bulk"]
        kin_yy = out["pk_yy_bulk"]
        sxy_bulk = kin_xy - out["pc_yx_bulk"] - bulk_avg(out["pconv_xy"])
        syy_bulk = kin_yy + out["pc_yy_bulk"] + bulk_avg(out["pconv_yy"])
        out["sigma_xy_bulk"] = sxy_bulk
        out["sigma_yy_bulk"] = syy_bulk
        out["kinetic_fraction_xy"] = kin_xy / sxy_bulk
        out["kinetic_fraction_yy"] = kin_yy / syy_bulk
        out["momentum_mismatch_xy"] = sxy_bulk / sigma_xy - 1.0
        out["momentum_mismatch_yy"] = syy_bulk / sigma_yy - 1.0
        # figure 7 and 8: temperature partition scaled by the shear rate, scaled spin
        scale2 = (self.wall_speed / mean_h) ** 2  # (U R / H)^2 with R = 1
        out["uu_scaled"] = bulk_mean(res["uu"]) / scale2
        out["vv_scaled"] = bulk_mean(res["vv"]) / scale2
        out["ww_scaled"] = bulk_mean(res["ww"]) / scale2
        out["spin_scaled_bulk"] = -bulk_mean(res["omega"]) * mean_h / self.wall_speed
        counts = s["counts"]  # pair, lower wall, upper wall, TC
        out["collision_rate"] = (2.0 * counts[:, 0] + counts[:, 1] + counts[:, 2]) / (self.n * tau)
        pairs = counts[:, 0]
        out["tc_fraction"] = np.where(pairs > 0, counts[:, 3] / np.where(pairs > 0, pairs, 1.0),
                                      0.0)  # fmt: skip
        out["strain_rate"] = s["strain"] / tau
        target = self.target
        out["stress_ratio"] = sigma_yy / target - 1.0 if target else np.full_like(tau, np.nan)
        return out


def _nanmean(values):
    """Mean over the last axis of the finite entries (NaN where there is none)."""
    ok = np.isfinite(values)
    count = ok.sum(axis=-1)
    total = np.where(ok, values, 0.0).sum(axis=-1)
    return np.where(count > 0, total / np.where(count > 0, count, 1), np.nan)


def _bulk_slope(x, y):
    """Least-squares slope of each row of ``y`` against ``x`` over its finite entries (NaN
    with fewer than two): the bulk shear rate in units of H (``np.polyfit`` degree 1, for
    every jackknife replica at once)."""
    ok = np.isfinite(y)
    w = ok.astype(np.float64)
    yv = np.where(ok, y, 0.0)
    sw = w.sum(axis=-1)
    sx = (w * x).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mx = sx / sw
        dx = np.where(ok, x - mx[..., None], 0.0)
        slope = (dx * yv).sum(axis=-1) / (dx * dx).sum(axis=-1)
    return np.where(sw >= 2, slope, np.nan)


def _flag(ok: bool) -> int:
    return 1 if ok else 0


def _mismatch_ok(value, error, slack):
    return bool(abs(value) <= max(3.0 * error, slack)) if math.isfinite(value) else False


STEADY = ("H", "nu_bulk", "T_bulk", "shear_rate", "sigma_yy", "sigma_xy")


def steady_tests(est):
    """The drift tests of the averaging window, on the results' pseudovalues per record."""
    if est.record_ends is None or not est.pseudo:
        return []
    return [drift_test(name, est.record_ends, est.pseudo[name]) for name in STEADY]


def couette_results(run) -> xr.Dataset:
    """The ``results.nc`` Dataset of a finished (or at least sampled) Couette run."""
    if run.window is None or run.profiles.n_samples == 0:
        raise RuntimeError("no averaging samples yet: run() the averaging phase first")
    sim = run.sim
    averages = CouetteAverages(run)
    tau = run.window.total()["time"]
    if not tau > 0.0:
        raise RunError(
            "the averaging phase spans no time (the disks stopped moving: inelastic "
            "collapse?); set run.tc_relative > 0"
        )
    est = run.window.estimate(averages, clock="time")
    prof = run.profiles.to_dataset().swap_dims({"strip": "y"})
    data = {}
    for name, (units, long_name) in PROFILES.items():
        data[name] = ("y", np.asarray(est.value[name]), _attrs(long_name, units))
        data[f"{name}_err"] = ("y", np.asarray(est.error[name]),
                               _attrs(f"standard error of {name}", units))  # fmt: skip
    for name, (units, long_name) in SCALARS.items():
        if name == "stress_ratio" and run.target is None:
            continue
        data[name] = ((), float(est.value[name]), _attrs(long_name, units))
        data[f"{name}_err"] = ((), float(est.error[name]),
                               _attrs(f"standard error of {name}", units))  # fmt: skip

    # phases, schedule and the engine's counts
    counts = sim.counts - 0  # whole run
    window_counts = run.window.total()["counts"]
    settle = run.done_in("settle") if run.starts["average"] is None else _span(run)
    avg_cpp, avg_strain, avg_time = run.done_in("average")
    meta = {
        "collisions_per_particle": (run.cpp, "1", "collisions per disk, both phases"),
        "strain": (run.strain, "1", "shear strain (integral of U/H dt), both phases"),
        "settling_collisions_per_particle": (settle[0], "1", "collisions per disk settling"),
        "settling_strain": (settle[1], "1", "shear strain of the settling phase"),
        "settling_time": (settle[2], "R / U", "duration of the settling phase"),
        "averaged_collisions_per_particle": (avg_cpp, "1",
                                             "collisions per disk in the averaging phase"),
        "averaging_strain": (avg_strain, "1", "shear strain of the averaging phase"),
        "averaging_lengthened": (run.average_scale, "1",
                                 "the averaging's lengths over run.average's (run.average_limit)"),
        "averaging_time": (avg_time, "R / U", "duration of the averaging phase"),
        "converged_at": (run.converged_at, "1",
                         "collisions per disk when the settling was judged steady (nan: never)"),
        "converged_at_strain": (run.converged_at_strain, "1",
                                "strain when the settling was judged steady (nan: never)"),
        "samples": (run.profiles.n_samples, "1", "profile samples"),
        "sample_interval": (run.sample_dt, "R / U", "time between samples"),
        "control_interval": (run.control_dt, "R / U", "time between control steps (averaging)"),
        "settling_collision_rate": (run.rate_at_average, "U / R",
                                    "collision rate per disk that fixed the intervals"),
        "tc": (run.tc, "R / U", "TC duration while averaging"),
        "enskog_time": (run.enskog_time, "R / U",
                        "Enskog's mean time between a disk's collisions (fixed tc_relative)"),
        "tc_per_collision_time": (run.tc * run.rate_at_average, "1",
                                  "TC duration over the measured mean time between collisions"),
        "wall_collisions": (int(window_counts[1] + window_counts[2]), "1",
                            "wall collisions while averaging"),
        "pair_collisions": (int(window_counts[0]), "1", "disk-disk collisions while averaging"),
        "tc_elastic_collisions": (int(counts[eg.C_TC]), "1",
                                  "collisions made elastic by the TC model (whole run)"),
        "error_records": (est.records, "1", "records of the averaging window (error bars)"),
    }  # fmt: skip
    for name, (val, units, long_name) in meta.items():
        data[name] = ((), val, _attrs(long_name, units))

    # the verdicts
    warnings_ = []
    converged_settling = math.isfinite(run.converged_at)
    if not converged_settling:
        warnings_.append(
            f"averaged before the settling had converged ({run.not_converged_reason()})"
        )
    tests = steady_tests(est)
    steady = bool(tests) and all(t.passed for t in tests)
    if tests and not steady:
        failed = ", ".join(f"{t.name} by {t.drift:.3g} +- {t.error:.2g}" for t in tests
                           if not t.passed)  # fmt: skip
        warnings_.append(f"the averaging window drifts ({failed})")
    for t in tests:
        data[f"drift_{t.name}"] = ((), t.drift, _attrs(f"drift of {t.name} across the "
                                                        "averaging window (fitted line)",
                                                        prof_units(t.name)))  # fmt: skip
    met = True
    if run.target is not None:
        r, e = float(est.value["stress_ratio"]), float(est.error["stress_ratio"])
        met = _mismatch_ok(r, e, STRESS_SLACK)
        if not met:
            warnings_.append(
                f"missed the normal stress: sigma_yy/sigma_N - 1 = {r:+.3g} +- {e:.2g}"
            )
    balance = True
    for comp in ("xy", "yy"):
        name = f"momentum_mismatch_{comp}"
        m, e = float(est.value[name]), float(est.error[name])
        if not _mismatch_ok(m, e, MOMENTUM_SLACK):
            balance = False
            warnings_.append(f"bulk and wall momentum fluxes disagree: sigma_{comp}_bulk / "
                             f"sigma_{comp} - 1 = {m:+.3g} +- {e:.2g}")  # fmt: skip
    unreliable = [k for k in KEY_RESULTS if not est.reliable[k]]
    if unreliable:
        warnings_.append(
            "error bars of " + ", ".join(unreliable) + " may be too small: the averaging "
            "window is short for its correlation time (raise run.average_strain)"
        )
    flags = {
        "converged": (converged_settling and steady,
                      "1 if the settling converged and the averaging window does not drift"),
        "steady_while_averaging": (steady, "1 if the averaging window passes the drift test"),
        "stress_target_met": (met, "1 if sigma_yy is sigma_N within 3 errors or 1 %"),
        "momentum_balance_ok": (balance, "1 if bulk and wall stresses agree within 3 errors "
                                "or 1 %"),
        "errors_reliable": (not unreliable, "1 if blocking found a plateau for every key "
                            "error bar"),
    }  # fmt: skip
    for name, (val, long_name) in flags.items():
        data[name] = ((), _flag(val), _attrs(long_name, "1"))

    h = run.history
    if len(h):
        t = h["time"]
        dt = np.diff(t, prepend=run.starts["settle"]["time"])
        up = np.abs(np.diff(h["impulse_hi_y"], prepend=0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            stress = np.where(dt > 0, STRESS_TO_PAPER * up / (run.length * dt), np.nan)
    else:
        t = stress = np.zeros(0)
    for name, values, units, long_name in (
        ("settle_time", t, "R / U", "time at control step"),
        ("settle_cpp", h["cpp"], "1", "collisions per disk at control step"),
        ("settle_strain", h["strain"], "1", "strain at control step"),
        ("settle_energy", h["energy"], "m U^2", "kinetic energy per disk"),
        ("settle_H", h["H"], "R", "wall spacing at control step"),
        ("settle_nu_bulk", h["nu_bulk"], "1", "bulk solid fraction at control step"),
        ("settle_stress", stress, "rho_p U^2", "upper-wall normal stress over interval"),
    ):
        data[name] = ("control_step", np.asarray(values), _attrs(long_name, units))
    ds = xr.Dataset(data, coords=prof.coords, attrs=prof.attrs)
    ds = _merge_measurements(ds, run)
    ds.attrs = {
        "title": "granflow Couette-cell results (Campbell & Brennen 1985)",
        "units": "R = m = U = 1; stresses sigma / (rho_p U^2), rho_p = m / (pi R^2)",
        "bulk_margin": averages.margin,
        "warnings": "; ".join(warnings_),
        **{f"config.{k}": v for k, v in run.config.flat().items()},
    }
    return ds


def _merge_measurements(ds, run):
    """Section 4, 6: distributions, collision angles, pair correlations."""
    run.angles.reset().accumulate(run.sim.angle_hist)
    return merge_measurements(ds, run.velocity, run.angles, run.contacts, run.pairs)


def prof_units(name):
    """Units of a result by name."""
    return (PROFILES.get(name) or SCALARS.get(name) or ("",))[0]


def _span(run):
    """Collisions per particle, strain and time of the settling phase (finished)."""
    a, s = run.starts["average"], run.starts["settle"]
    return a["cpp"] - s["cpp"], a["strain"] - s["strain"], a["time"] - s["time"]


def _attrs(long_name, units):
    return {"long_name": long_name, "units": units}
