"""The chute study of docs/chute_study.md: flow rate and velocity profile against angle.

    PYTHONPATH=src nice -n 10 python docs/chute_study.py runs/chute_study      # run (slow)
    PYTHONPATH=src python docs/chute_study.py runs/chute_study --report         # table, figure

Each angle is examples/chute.toml with ``cell.angle`` and the overrides below, run one after
the other into ``DIR/angle_<a>``; an angle already run (its results.nc present) is not run
again. ``--report`` prints the Markdown table of docs/chute_study.md and draws
docs/chute_study.png from the results.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "chute.toml"
ANGLES = (18.0, 20.0, 22.0, 24.0, 26.0, 30.0, 34.0, 42.0)
OVERRIDES = [
    "cell.particles=300",
    "cell.length=60.0",
    "run.settle=250000",
    "run.average=50000",
    "run.progress=false",
    "output.checkpoint_every=20000",
]


def run(outdir: Path) -> None:
    from granflow.config import load_config
    from granflow.runner import run_config

    for angle in ANGLES:
        where = outdir / f"angle_{angle:g}"
        if (where / "results.nc").exists():
            continue
        cfg = load_config(EXAMPLE, [*OVERRIDES, f"cell.angle={angle}"])
        resume = (where / "checkpoint.pkl").exists()
        tag = f"[{angle:g}]"
        ds = run_config(cfg, where, resume=resume, log=lambda line, tag=tag: print(tag, line))
        print(f"[{angle:g}] {ds['regime'].item()} in {ds.attrs['run_seconds']:.0f} s", flush=True)


def _value(ds, name, digits=3):
    if name not in ds:
        return "-"
    value = float(ds[name])
    err = ds.get(f"{name}_err")
    if err is None:
        return f"{value:.{digits}g}"
    return f"{value:.{digits}g} ± {float(err):.1g}"


def report(outdir: Path, figure: Path) -> None:
    rows = []
    steady = []
    for angle in ANGLES:
        path = outdir / f"angle_{angle:g}" / "results.nc"
        if not path.exists():
            continue
        ds = xr.load_dataset(path)
        regime = ds["regime"].item()
        if regime == "steady":
            steady.append((angle, ds))
            rows.append(
                f"| {angle:g} | steady | {_value(ds, 'flow_rate')} | "
                f"{_value(ds, 'mean_velocity')} | {_value(ds, 'surface_height')} | "
                f"{_value(ds, 'bagnold_exponent')} | {_value(ds, 'friction_floor')} "
                f"({math.tan(math.radians(angle)):.3f}) | {_value(ds, 'tc_share', 2)} | "
                f"{float(ds['converged_at']):.0f} | "
                f"{float(ds['averaged_collisions_per_particle']):.0f} / "
                f"{float(ds['averaging_time']):.0f} |"
            )
        else:
            rows.append(
                f"| {angle:g} | {regime} | - | - | - | - | - | - | - | "
                f"stopped at {float(ds['collisions_per_particle']):.0f} / "
                f"{float(ds['time']):.0f} |"
            )
            print(f"{angle:g}: {ds.attrs.get('regime_reason', '')}", file=sys.stderr)
    print(
        "| angle | regime | Q | mean u | h | alpha | sigma_xy/sigma_yy at the floor "
        "(tan) | TC share | converged at | averaged (coll./disk / time) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    for angle, ds in steady:
        y = ds["y"].values
        keep = np.isfinite(ds["u"].values) & (ds["nu"].values > 0.01)
        print(f"\nangle {angle:g}: y, nu, u, u_err")
        for yy, nu, u, e in zip(y[keep], ds["nu"].values[keep], ds["u"].values[keep],
                                ds["u_err"].values[keep], strict=True):  # fmt: skip
            print(f"  {yy:6.2f} {nu:6.3f} {u:8.3f} {e:7.3f}")
    if not steady:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_u, ax_b, ax_q) = plt.subplots(1, 3, figsize=(12.0, 4.0))
    for angle, ds in steady:
        y = ds["y"].values
        u = ds["u"].values
        keep = np.isfinite(u) & (ds["nu"].values > 0.01)
        ax_u.errorbar(u[keep], y[keep], xerr=ds["u_err"].values[keep], marker="o", ms=3,
                      label=f"{angle:g}°")  # fmt: skip
        h = float(ds["surface_height"])
        u_s = float(ds["bagnold_surface_velocity"])
        depth = h - y
        use = keep & (depth > 0)
        ax_b.loglog(depth[use], u_s - u[use], "o", ms=3, label=f"{angle:g}°")
    d = np.geomspace(1.0, 25.0, 20)
    ax_b.loglog(d, 0.1 * d**1.5, "k--", label=r"$\propto$ depth$^{3/2}$")
    ax_u.set_xlabel(r"$u / \sqrt{gR}$")
    ax_u.set_ylabel(r"$y / R$")
    ax_u.legend(fontsize=8)
    ax_b.set_xlabel(r"depth $(h - y)/R$")
    ax_b.set_ylabel(r"$(u_s - u)/\sqrt{gR}$")
    ax_b.legend(fontsize=8)
    angles = [a for a, _ in steady]
    ax_q.errorbar(angles, [float(ds["flow_rate"]) for _, ds in steady],
                  yerr=[float(ds["flow_rate_err"]) for _, ds in steady], marker="o")  # fmt: skip
    ax_q.set_xlabel("angle (degrees)")
    ax_q.set_ylabel(r"$Q$ (disks per $\sqrt{R/g}$)")
    fig.tight_layout()
    fig.savefig(figure, dpi=120)
    print(f"\nfigure: {figure}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--report", action="store_true", help="table and figure only")
    parser.add_argument("--figure", type=Path, default=ROOT / "docs" / "chute_study.png")
    args = parser.parse_args(argv)
    if not args.report:
        run(args.outdir)
    report(args.outdir, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
