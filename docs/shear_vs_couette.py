"""Type-B Couette flow against uniform simple shear (Lees-Edwards) at the same nu and e_p.

    PYTHONPATH=src python docs/shear_vs_couette.py [--fractions 0.3 0.5 0.6] [--average 2000]
    python docs/shear_vs_couette.py --markdown [--out JSON]

For each solid fraction: a type-B Couette cell at a fixed gap (e_p = 0.6, e_w = 0.8, fully
rough disks, the paper's figures 4-15) is run first; the shear cell is then run at the bulk
solid fraction that Couette run measured. Both are measured alike, in the bulk (the Couette
cell's middle, ``measure.bulk_margin`` from each wall; all of the shear cell):

* the shear rate gamma: the Couette cell's bulk velocity profile (least squares), the shear
  cell's imposed one;
* the temperature partition from peculiar velocities, ``u - (a + gamma y)`` with the bulk fit
  in the Couette cell (not the strip averages of eq. 1, which also count the mean shear
  across a strip's height, ``gamma^2 (h^2/12 + R^2/4)``; the Couette cell's own ``uu`` of
  ``results.nc`` is printed beside them);
* the stresses: the Couette cell's wall stresses (impulse per time), the shear cell's bulk
  kinetic plus collisional stress; f_ij = sigma_ij / gamma^2 (eq. 7), S and S' (eq. 4, 5);
* the collision-angle distribution P(theta) of the bulk, with its moments <cos 2 theta>,
  <sin 2 theta> (0 for an isotropic gas).

Errors: the averaging phase is cut into ``--batches`` consecutive batches; each quantity is
computed per batch and its error is the standard error of the batch values (the batches are
hundreds of collisions a disk long, far longer than the correlations); the shear cell's
stresses and energy balance are its ``results.nc`` values with their blocking errors. The results
are written to ``docs/shear_vs_couette.json`` (``--out``); ``--markdown`` reads that file instead
and prints the Results section of ``docs/shear_vs_couette.md`` from it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np

from granflow import engine as eg
from granflow.config import load_config
from granflow.flows.couette import STRESS_TO_PAPER, CouetteRun
from granflow.flows.shear import ShearRun

MATERIAL = {"restitution": 0.6, "wall_restitution": 0.8, "tangential_restitution": 0.0,
            "inertia": 0.5}  # fmt: skip
PARTICLES = 300
LENGTH = 60.0


class Batches:
    """Per-batch accumulators of a run's averaging phase, filled from the experiment's
    callback (called after every step): the bulk disks' sums for a linear fit of u(y) and the
    variances, wall impulses, collision angles."""

    def __init__(self, run, batches, bulk):
        self.run = run
        self.batches = batches
        self.bulk = bulk  # (y_lo, y_hi) of the bulk, or None: all
        self.sums = np.zeros((batches, 11))  # 1 y yy u uy uu v vv w ww (samples)
        self.walls = np.zeros((batches, 5))  # time, lo_x, hi_x, lo_y, hi_y
        self.angles = np.zeros((batches, run.config.measure.angle_bins))
        self.last = None

    def _totals(self, sim):
        a = sim.acc
        return (sim.now, np.array([a[eg.A_LO_X], a[eg.A_HI_X], a[eg.A_LO_Y], a[eg.A_HI_Y]]),
                sim.angle_hist.astype(float).copy())  # fmt: skip

    def __call__(self, run):
        sim = run.sim
        if run.phase != "average":
            return
        now = self._totals(sim)
        if self.last is None:
            self.last = now
            return
        # batches equal in the averaging phase's lagging length (collisions per disk or
        # strain: the phase ends when both are reached)
        cpp_len, strain_len = run.lengths("average")
        cpp, strain, _ = run.done_in("average")
        done = cpp / cpp_len if cpp_len > 0 else 1.0
        if strain_len > 0:
            done = min(done, strain / strain_len)
        k = min(int(done * self.batches), self.batches - 1)
        then = self.last
        self.last = now
        self.walls[k, 0] += now[0] - then[0]
        self.walls[k, 1:] += now[1] - then[1]
        self.angles[k] += now[2] - then[2]
        pos = sim.positions()
        y = pos[:, 1]
        u = sim.u - sim.streaming_velocity(y) if sim.shear_rate > 0.0 else sim.u.copy()
        v, w = sim.v, sim.w
        sel = np.ones(sim.n, dtype=bool) if self.bulk is None else (
            (y >= self.bulk[0](run)) & (y <= self.bulk[1](run)))  # fmt: skip
        y, u, v, w = y[sel], u[sel], v[sel], w[sel]
        self.sums[k] += [y.size, y.sum(), y @ y, u.sum(), u @ y, u @ u, v.sum(), v @ v,
                         w.sum(), w @ w, 1.0]  # fmt: skip

    def values(self, beta, gamma_of=None):
        """Per batch: gamma, uu, vv, ww (peculiar, about the batch's own linear fit)."""
        out = []
        for s in self.sums:
            n, sy, syy, su, suy, suu, sv, svv, sw, sww, _ = s
            vy = syy / n - (sy / n) ** 2
            cov = suy / n - (sy / n) * (su / n)
            gamma = cov / vy if gamma_of is None else gamma_of
            a = su / n - gamma * sy / n
            # <(u - a - gamma y)^2> from the sums
            uu = (suu - 2 * a * su - 2 * gamma * suy + a * a * n + 2 * a * gamma * sy
                  + gamma * gamma * syy) / n  # fmt: skip
            vv = svv / n - (sv / n) ** 2
            ww = beta * (sww / n - (sw / n) ** 2)
            out.append((gamma, uu, vv, ww))
        return np.array(out)

    def angle_moments(self):
        theta = (
            -0.5 * math.pi
            + (np.arange(self.angles.shape[1]) + 0.5) * math.pi / self.angles.shape[1]
        )
        p = self.angles / self.angles.sum(axis=1, keepdims=True)
        return np.column_stack((p @ np.cos(2 * theta), p @ np.sin(2 * theta)))


def mean_err(x):
    x = np.asarray(x, dtype=float)
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


def couette(nu, settle, average, batches, seed):
    gap = PARTICLES * math.pi / (LENGTH * nu)
    cfg = load_config({
        "cell": {"kind": "couette", "particles": PARTICLES, "length": LENGTH, "wall": "B",
                 "gap": gap},
        "material": MATERIAL,
        "run": {"settle": settle, "average": average, "strips": 20, "seed": seed,
                "progress": False},
    })  # fmt: skip
    run = CouetteRun(cfg)
    # the batches sample at every stop of the run's loop: every sample and control step a stop
    # (the compiled loops take the same trajectory, without stopping)
    run.compiled_sampling = run.compiled_control = False
    margin = cfg.measure.bulk_margin
    rec = Batches(run, batches, (lambda r: margin * r.height, lambda r: (1 - margin) * r.height))
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run.run(callback=rec)
    seconds = time.perf_counter() - t0
    ds = run.results()
    vals = rec.values(cfg.material.inertia)
    gamma = vals[:, 0]
    w = rec.walls
    scale = STRESS_TO_PAPER / (LENGTH * w[:, 0])
    sxy = 0.5 * (w[:, 1] - w[:, 2]) * scale  # the fluid drags the lower wall on, the upper back
    syy = 0.5 * (np.abs(w[:, 3]) + np.abs(w[:, 4])) * scale
    res = _derived(gamma, vals, sxy, syy, rec.angle_moments())
    res.update({
        "nu_mean": PARTICLES * math.pi / (LENGTH * gap),
        "nu_bulk": float(ds.nu_bulk), "H": gap, "seconds": seconds,
        "strain": float(np.mean(gamma)) * (run.sim.now - run.starts["average"]["time"]),
        "uu_strips_paper": float(ds.uu_scaled) * (run.wall_speed / gap) ** 2 / np.mean(gamma) ** 2,
        "f_xy_paper": float(ds.f_xy), "f_yy_paper": float(ds.f_yy), "S_paper": float(ds.S),
        "S_prime_paper": float(ds.S_prime),
        "P": (rec.angles.sum(axis=0) / rec.angles.sum() / (math.pi / rec.angles.shape[1])).tolist(),
    })  # fmt: skip
    return res


def shear(nu, settle, average, batches, seed):
    cfg = load_config({
        "cell": {"kind": "shear", "particles": PARTICLES, "solid_fraction": nu, "shear_rate": 1.0},
        "material": MATERIAL,
        "run": {"settle": settle, "average": average, "strips": 10, "seed": seed,
                "progress": False},
    })  # fmt: skip
    run = ShearRun(cfg)
    rec = Batches(run, batches, None)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run.run(callback=rec)
    seconds = time.perf_counter() - t0
    ds = run.results()
    vals = rec.values(cfg.material.inertia, gamma_of=0.0)  # velocities already peculiar
    gamma = np.full(batches, 1.0)
    vals[:, 0] = gamma
    res = _derived(gamma, vals, None, None, rec.angle_moments())
    for name in ("f_xy", "f_yy", "friction", "sigma_xy", "sigma_yy"):
        res[name] = (float(ds[name]), float(ds[name + "_err"]))
    res.update({
        "nu_bulk": float(ds.nu_bulk), "seconds": seconds, "strain": float(ds.averaging_strain),
        "uu_scaled_results": (float(ds.uu_scaled), float(ds.uu_scaled_err)),
        "S_results": (float(ds.S), float(ds.S_err)),
        "energy_balance": (float(ds.energy_balance), float(ds.energy_balance_err)),
        "dissipation_rate": (float(ds.dissipation_rate), float(ds.dissipation_rate_err)),
        "P": (rec.angles.sum(axis=0) / rec.angles.sum() / (math.pi / rec.angles.shape[1])).tolist(),
        "errors_reliable": int(ds.errors_reliable),
    })  # fmt: skip
    return res


def _derived(gamma, vals, sxy, syy, moments):
    g2 = vals[:, 0] ** 2
    uu, vv, ww = vals[:, 1], vals[:, 2], vals[:, 3]
    t = uu + vv + ww
    res = {
        "gamma": mean_err(vals[:, 0]),
        "uu_scaled": mean_err(uu / g2), "vv_scaled": mean_err(vv / g2),
        "ww_scaled": mean_err(ww / g2), "T_scaled": mean_err(t / g2),
        "S": mean_err(2 * np.abs(vals[:, 0]) / np.sqrt(t)),
        "S_prime": mean_err(2 * np.abs(vals[:, 0]) / np.sqrt(uu + vv)),
        "cos2": mean_err(moments[:, 0]), "sin2": mean_err(moments[:, 1]),
    }  # fmt: skip
    if sxy is not None:
        res.update({
            "sigma_xy": mean_err(sxy), "sigma_yy": mean_err(syy),
            "f_xy": mean_err(sxy / g2), "f_yy": mean_err(syy / g2),
            "friction": mean_err(sxy / syy),
        })  # fmt: skip
    return res


#: The quantity table's rows: JSON key, label, and whether the last column is the relative
#: difference (else the difference: the moments are near 0 for an isotropic gas).
ROWS = (
    ("f_xy", "f_xy", True), ("f_yy", "f_yy", True), ("friction", "sigma_xy / sigma_yy", True),
    ("T_scaled", "T / (gamma R)^2", True), ("uu_scaled", "<u'^2> / (gamma R)^2", True),
    ("vv_scaled", "<v'^2> / (gamma R)^2", True),
    ("ww_scaled", "beta R^2 <w'^2> / (gamma R)^2", True), ("S", "S", True),
    ("S_prime", "S'", True), ("cos2", "<cos 2 theta>", False), ("sin2", "<sin 2 theta>", False),
)  # fmt: skip
P_BINS = 6  # P(theta) averaged over 30-degree bins
_COUNT = {2: "two", 3: "three", 4: "four", 5: "five"}


def _pm(value):
    return f"{value[0]:.3f} ± {value[1]:.3f}"


def _compare(couette, shear, relative):
    """Lees-Edwards against Couette, with the error propagated from both."""
    (a, ea), (b, eb) = couette, shear
    if relative:
        r = b / a
        return f"{100 * (r - 1):+.1f} % ± {100 * r * math.hypot(ea / a, eb / b):.1f} %"
    return f"{b - a:+.3f} ± {math.hypot(ea, eb):.3f} (difference)"


def _and(items):
    return ", ".join(items[:-1]) + " and " + items[-1] if len(items) > 1 else items[0]


def _paragraph(text):
    """``text`` wrapped at 100, with no line break inside "eq. 1", "22 %", "a ± b" or
    "h = H/20" (textwrap breaks at ASCII whitespace only, not at NBSP)."""
    for a, b in (("eq. 1", "eq.\xa01"), (" %", "\xa0%"), (" ± ", "\xa0±\xa0"),
                 ("h = H/20", "h\xa0=\xa0H/20")):  # fmt: skip
        text = text.replace(a, b)
    return textwrap.fill(text, 100, break_on_hyphens=False).replace("\xa0", " ")


def _fixed4(x):
    return f"{round(x, 4) + 0.0:.4f}"  # + 0.0: no "-0.0000"


def markdown(results) -> str:
    """The Results section of ``docs/shear_vs_couette.md`` from the JSON's entries."""
    out = ["## Results", ""]
    for entry in results:
        c, s = entry["couette"], entry["shear"]
        out += [
            f"### nu = {entry['nu']:g} (Couette mean), bulk nu = {c['nu_bulk']:.4f}",
            "",
            f"Couette: H = {c['H']:.1f} R, bulk shear rate {c['gamma'][0]:.5f} ± "
            f"{c['gamma'][1]:.5f} U/R (U/H = {1 / c['H']:.5f}), strain averaged "
            f"{c['strain']:.0f}; shear cell: strain {s['strain']:.0f}.",
            "",
            "| quantity | type-B Couette | Lees-Edwards | LE / Couette - 1 |",
            "|---|---|---|---|",
        ]
        out += [f"| {label} | {_pm(c[key])} | {_pm(s[key])} | {_compare(c[key], s[key], rel)} |"
                for key, label, rel in ROWS]  # fmt: skip
        out.append("")
    bins = len(results[0]["couette"]["P"]) // P_BINS
    edges = [-90 + 180 * k // P_BINS for k in range(P_BINS + 1)]
    out += [
        _paragraph("Collision-angle distribution P(theta), bin averages over 30 degrees from "
                   "-90 degrees (1/pi = 0.318 for an isotropic gas):"),
        "",
        "| bulk nu | flow | " + " | ".join(f"{a}..{b}" for a, b in itertools.pairwise(edges))
        + " |",
        "|---|---|" + "---|" * P_BINS,
    ]  # fmt: skip
    for entry in results:
        for flow, name in (("couette", "Couette"), ("shear", "Lees-Edwards")):
            p = np.reshape(entry[flow]["P"], (P_BINS, bins)).mean(axis=1)
            cells = " | ".join(f"{x:.3f}" for x in p)
            out.append(f"| {entry['couette']['nu_bulk']:.2f} | {name} | {cells} |")
    c = [e["couette"] for e in results]
    s = [e["shear"] for e in results]
    # the paper's f_xy, f_yy against the batch values, in their errors
    worst = max(abs(x[f"{k}_paper"] - x[k][0]) / x[k][1] for x in c for k in ("f_xy", "f_yy"))
    agree = (
        "agree with the batch values above within their errors" if worst <= 1.0
        else f"differ from the batch values above by up to {worst:.1f} of their errors"
    )  # fmt: skip
    text = (
        "The Couette cell's own `results.nc` (the paper's definitions: T from the strip "
        "fluctuations of eq. 1, which also count the mean shear across a strip's height, "
        "gamma^2 (h^2/12 + R^2/4) with h = H/20) gives <u'^2>/(gamma R)^2 = "
        + ", ".join(f"{x['uu_strips_paper']:#.3g}" for x in c)
        + " and S = " + ", ".join(f"{x['S_paper']:.3f}" for x in c)
        + f" at the {_COUNT.get(len(c), len(c))} densities: "
        + _and([f"{100 * (x['uu_strips_paper'] / x['uu_scaled'][0] - 1):.0f} %" for x in c])
        + " above the peculiar <u'^2> of the table, and S "
        + _and([f"{100 * (1 - x['S_paper'] / x['S'][0]):.0f} %" for x in c])
        + " below it. Its f_xy, f_yy ("
        + ", ".join(f"{x['f_xy_paper']:#.3g}" for x in c) + "; "
        + ", ".join(f"{x['f_yy_paper']:#.3g}" for x in c) + f") {agree}. "
        "The shear cell's energy balance, shear work minus collisional dissipation, is "
        + _and([f"{_fixed4(x['energy_balance'][0])} ± {_fixed4(x['energy_balance'][1])}"
                for x in s])
        + " of dissipation rates " + _and([f"{x['dissipation_rate'][0]:.2f}" for x in s])
        + " (rho_p U^3 / R)."
    )  # fmt: skip
    out += ["", _paragraph(text)]
    return "\n".join(out) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fractions", type=float, nargs="+", default=[0.3, 0.5, 0.6])
    parser.add_argument("--settle", type=float, default=500.0)
    parser.add_argument("--average", type=float, default=2000.0)
    parser.add_argument("--batches", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".json"))
    parser.add_argument(
        "--markdown",
        action="store_true",
        help="print the Results section from --out's JSON (no runs)",
    )
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(args.out.read_text())), end="")
        return 0
    results = []
    for nu in args.fractions:
        c = couette(nu, args.settle, args.average, args.batches, args.seed)
        s = shear(c["nu_bulk"], args.settle, args.average, args.batches, args.seed)
        results.append({"nu": nu, "couette": c, "shear": s})
        print(json.dumps(results[-1]), flush=True)
    args.out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    raise SystemExit(main())
