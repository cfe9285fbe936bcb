"""The scorecard: ``reproduction.md``, each figure beside the paper's finding, one row per claim.

:func:`scorecard` writes the Markdown from the figures drawn and the claims checked; the
stress-unit section is built from the runs themselves (:func:`unit_rows`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from granflow.reproduce.analysis import by_point
from granflow.reproduce.claims import CLAIMS, Verdict, caption_gaps
from granflow.reproduce.figures import EQ3_COEFFICIENT, Context
from granflow.reproduce.studies import STUDIES

__all__ = ["scorecard", "unit_rows"]

_MARK = {"yes": "yes", "partly": "partly", "no": "**no**", "not tested": "not tested"}


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def unit_rows(ctx: Context) -> list[str]:
    """Markdown lines of the stress-unit section (needs the fig03-fig05 and units studies)."""
    from granflow.flows.couette_cell import PAPER_STRESS_FACTOR

    lines = []
    units = ctx.study("units")
    heights = np.asarray(units["H"].values, dtype=float)
    nus = np.asarray(units["nu_bulk"].values, dtype=float)
    stresses = np.asarray(units["normal_stress"].values, dtype=float)
    ns = [int(n) for n in units["particles"].values]
    lines += ["| granflow normal_stress | reading | " + " | ".join(f"N = {n}" for n in ns) + " |",
              "|---|---|" + "---|" * len(ns)]  # fmt: skip
    for k, s in enumerate(stresses):
        reading = f"{s / 1e-4 / math.pi:.0f} pi x 0.0001"
        cells = [f"H/R = {h:.1f}, nu = {v:.2f}" for h, v in zip(heights[k], nus[k], strict=True)]
        lines.append(f"| {s:.4g} | {reading} | " + " | ".join(cells) + " |")
    lines.append("")
    fwall = []
    for name in ("nu_ep06", "units", "fig04", "fig05"):
        ds = ctx.study(name)
        f = np.asarray((ds["sigma_yy"] * ds["H"] ** 2).values, dtype=float).ravel()
        nu = np.asarray(ds["nu_bulk"].values, dtype=float).ravel()
        fwall += [(a, b) for a, b in zip(f, nu, strict=True) if math.isfinite(a)]
    least = min(fwall)
    lines.append(
        f"The least wall value f_yy = sigma_yy (H/R)^2 of any steady type-B flow here (e_p = "
        f"0.6) is {least[0]:.2f} (at nu = {least[1]:.2f}), in granflow's unit; the captions' "
        f"0.16 is {0.16 * PAPER_STRESS_FACTOR:.3f} with the factor 2 pi and "
        f"{0.16 * math.pi:.3f} with pi."
    )
    lines.append("")
    lines += [
        "| figure, case | caption sigma_N | caption H/R | H/R reached | nu reached | "
        "N / (L/R) here | implied N for L = 20 R, 40 R |",
        "|---|---|---|---|---|---|---|",
    ]
    stress = {"fig03": (1e-4, 1e-3, 1e-2), "fig04": (1e-4, 1e-3, 7e-3)}
    for name, i, target, h, nu in caption_gaps(ctx):
        ds = ctx.study(name)
        p = by_point(ds)[i]
        n = int(p["particles"]) if "particles" in p.coords else int(ctx.raw(name).attrs.get(
            "config.cell.particles", 0))  # fmt: skip
        length = float(ds.attrs.get("config.cell.length", 40.0))
        per_length = n / length
        sig = stress[name][i] if name in stress else EQ3_COEFFICIENT / target**2
        implied = float(nu) * target / math.pi
        lines.append(f"| {int(name[3:])}.{i + 1} | {sig:.4g} | {target:.1f} | "
                     f"{h.text(3)} | {nu.text(3)} | {per_length:.2f} | "
                     f"{20 * implied:.0f}, {40 * implied:.0f} |")  # fmt: skip
    return lines


def _runs_line(ctx: Context, timing: Mapping[str, float]) -> str:
    """How many runs, how many made now, and their own run time summed."""
    seconds = sum(float(np.nansum(ds["run_seconds"].values)) for ds in ctx.data.values()
                  if "run_seconds" in ds)  # fmt: skip
    done, reused = int(timing.get("runs_done", 0)), int(timing.get("runs_reused", 0))
    return (f"{done + reused} runs ({done} made now, {reused} reused), {seconds:.0f} s of run "
            f"time in all (the sum over runs, each on one core)")  # fmt: skip


def _implied(ctx: Context) -> str:
    """The paper's disk count implied by figure 4's second case."""
    for name, i, target, _, nu in caption_gaps(ctx):
        if name == "fig04" and i == 1:
            per = float(nu) * target / math.pi
            return (f"for figure 4's second case (nu = {float(nu):.2f} here) that is "
                    f"{per:.1f} disks per R of length, {20 * per:.0f}-{40 * per:.0f} disks for "
                    "L = 20-40 R.")  # fmt: skip
    return ""


def _figure_section(spec, paths: Mapping[int, Sequence[Path]], verdicts, image_dir: str):
    lines = [f"### Figure {spec.number}: {spec.title}", ""]
    png = next((p for p in paths.get(spec.number, ()) if p.suffix == ".png"), None)
    if png is not None:
        lines += [f"![figure {spec.number}]({image_dir}{png.name})", ""]
    lines += [f"*Paper's caption:* {spec.caption}", "", f"*Paper's finding:* {spec.finding}", ""]
    numbered = [c for c in CLAIMS if c.key in verdicts]
    rows = [(k, c) for k, c in enumerate(numbered, start=1) if spec.number in c.figures]
    if rows:
        lines.append(
            "*Checked here (the claims table above):* "
            + "; ".join(f"{k}. {c.text}: {_MARK[verdicts[c.key].holds]}" for k, c in rows)
            + "."
        )
        lines.append("")
    if png is not None:
        stem = png.with_suffix("")
        lines += [f"Files: `{stem.name}.png`, `{stem.name}.pdf`, data `{stem.name}.nc`.", ""]
    return lines


def scorecard(
    ctx: Context,
    specs: Sequence,
    paths: Mapping[int, Sequence[Path]],
    verdicts: Mapping[str, Verdict],
    *,
    timing: Mapping[str, float],
    film: Path | None = None,
    image_dir: str = "",
    command: str = "granflow reproduce all",
) -> str:
    """The Markdown scorecard."""
    counts = {k: sum(v.holds == k for v in verdicts.values())
              for k in ("yes", "partly", "no", "not tested")}  # fmt: skip
    mode = "quick (`--quick`: half the disks and a tenth of the collisions)" if ctx.quick \
        else "full quality"  # fmt: skip
    out = [
        "# Reproducing Campbell & Brennen (1985) with granflow",
        "",
        f"Generated by `{command}` ({mode}) on {time.strftime('%Y-%m-%d')} from "
        f"{_runs_line(ctx, timing)}. Every figure is written as PNG and PDF with its data "
        "as netCDF beside it; the runs are under `runs/`, one directory per point. The "
        "paper's configs are in `src/granflow/configs/campbell_brennen_1985/`.",
        "",
        f"**{counts['yes']} of {len(verdicts)} claims hold, {counts['partly']} partly, "
        f"{counts['no']} do not**"
        + (f", {counts['not tested']} not tested." if counts["not tested"] else "."),
        "",
        "Error bars are standard errors: the larger of each run's own (a jackknife over the "
        "records of its averaging window, granflow.flows.window) and the spread over "
        "independent seeds, s / sqrt(n); the paper gives none. The experimental points the "
        "paper plots "
        "(Bagnold 1954; Savage & Sayed 1980, 1981) are not at hand and are not drawn; the "
        "theory curves are granflow.theory's: Jenkins & Savage (1983) for spheres, taken at "
        "the equivalent nu_3D of eq. (8) read as equal mean spacing, 4/(3 sqrt(pi)) nu^1.5 "
        "(eq. 8 as printed is a factor pi smaller and does not meet its own definition), "
        "and the kinetic theory of smooth inelastic disks (Garzó & Dufty 1999 at d = 2).",
        "",
    ]
    if ctx.quick:
        out += [
            "> Quick mode: small cells, short runs, one seed and every other point of a series, "
            "for a look at the pipeline (runs this short seldom pass the drift test of "
            "settling). The numbers below are not the reproduction; `granflow reproduce all` "
            "is.",
            "",
        ]
    if all(n in ctx.data for n in ("units", "fig03", "fig04", "fig05", "nu_ep06")):
        out += [
            "## The paper's stress unit",
            "",
            "Section 2 divides stresses by m U^2 / R^3, a three-dimensional stress, and eq. "
            "(3) writes sigma_N* / (rho_p R^2 U^2). granflow's unit is sigma / (rho_p U^2) "
            "with rho_p = m / (pi R^2), in which f_yy = sigma_N (H/R)^2 for a linear profile. "
            "Read literally, the captions ask for f_yy = 0.16 (figures 3, 4: sigma_N = 0.0001 "
            "at R/H = 0.025), 0.567 (eq. 3) and 0.865 (figure 4, R/H = 0.034): no steady flow "
            "of ours goes that low. If the paper's disks are cylinders of thickness d and its "
            "stresses are per area of their sides, sigma_paper = sigma*_2D R^3 / (d m U^2), "
            "so granflow's sigma = pi (d/R) sigma_paper: 2 pi sigma_paper for d = 2R, "
            "pi sigma_paper for d = R.",
            "",
            "**Chosen: the factor 2 pi** (`cell.normal_stress_paper`, "
            "`granflow.flows.couette_cell.PAPER_STRESS_FACTOR`). Why, from the runs "
            "(`units_check.toml`, figure 4's first case at sigma_N = 0.0001 read both ways, "
            "type B, L = 40 R): under stress control H/R = (f_yy / sigma_N)^(1/2), and f_yy "
            "has a floor, so the factor decides which H/R a flow can reach at all:",
            "",
            *unit_rows(ctx),
            "",
            "With pi no number of disks gives the caption's H/R = 40 (the gap never closes "
            "below the floor's H); with 2 pi a range of N does, and eq. (3)'s case "
            "(figure 5, R/H = 0.042) settles at the solid fraction of the table above, near "
            "figure 2(a)'s 0.56. What it implies for the paper's disks: its cells held N = "
            "nu (H/R)(L/R) / pi disks, the last column above for two lengths L (the paper "
            f"gives no L); {_implied(ctx)} The H/R of the low-stress cases is insensitive to "
            "N (the floor of f_yy is flat), so N there is a free choice and the solid "
            "fraction follows it.",
            "",
        ]
    out += ["## Claims", "",
            "| # | the paper's claim | test | measured here | holds | note |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    for k, c in enumerate([c for c in CLAIMS if c.key in verdicts], start=1):
        v = verdicts[c.key]
        figs = f" (fig. {', '.join(str(f) for f in c.figures)})" if c.figures else ""
        out.append(
            f"| {k} | {_cell(c.text)}{figs} | {_cell(c.criterion)} | "
            f"{_cell(v.value)} | {_MARK.get(v.holds, v.holds)} | {_cell(v.note)} |"
        )
    out.append("")
    differ = [(k, c) for k, c in enumerate([c for c in CLAIMS if c.key in verdicts], start=1)
              if verdicts[c.key].holds != "yes"]  # fmt: skip
    if differ:
        out += ["### Where granflow differs from the paper", ""]
        out += [f"- {k}. {c.text} ({_MARK[verdicts[c.key].holds]}): {verdicts[c.key].value}; "
                f"{verdicts[c.key].note}." for k, c in differ]  # fmt: skip
        out.append("")
    out += [
        "### Notes on the measurements",
        "",
        "- f_xy, f_yy, S and S' use the bulk shear rate, a least-squares fit of u across the "
        "central 60 % of the gap, not U/H; in dense type-B flow the bulk rate falls below "
        "U/H (figure 4's data gives the slope).",
        "- Stresses are granflow's sigma / (rho_p U^2) with rho_p = m / (pi R^2), the unit the "
        "theories use. If the paper's f_ij were in the unit of its sigma_N (eq. 3 ties the "
        "two), its values are ours / 2 pi: figures 10 and 11 draw both, and the Jenkins & "
        "Savage row above gives the ratios in both.",
        "- The strip temperature <u'^2> (eq. 1, the paper's strip averaging) includes the "
        "mean shear across a strip of width h, (du/dy h)^2 / 12, a share S'^2 (h/R)^2 / 48 of "
        "<u'^2> + <v'^2> (up to 6 % for these strips).",
        "- X (eq. 6) is scaled by each strip's instantaneous mean and fluctuation; with a disk "
        "or two in a strip at an instant that biases X towards 1, so figure 9 comes from runs "
        "of 300 disks (`fig09_velocity.toml`).",
        "",
    ]
    out += ["## Figures", ""]
    for spec in specs:
        out += _figure_section(spec, paths, verdicts, image_dir)
    if film is not None:
        out += ["## The film", "",
                f"`{film.name}` in the output directory, beside the figures: figure 4's second "
                "type-B case from its square-lattice start, disks to scale coloured by spin, "
                "the walls where the stress control holds them, the upper wall's motion, a "
                "counter in collisions per particle (`granflow animate`; MP4 where ffmpeg is "
                "installed, GIF otherwise).", ""]  # fmt: skip
    out += ["## The runs", "",
            "| study | sweep file | points | what |", "|---|---|---|---|"]  # fmt: skip
    for name in ctx.data:
        study = STUDIES[name]
        n = len(np.atleast_1d(ctx.raw(name)["point_dir"].values).ravel())
        out.append(f"| {name} | `{study.file}` | {n} | {study.description} |")
    out.append("")
    out += ["Dense points start from a square lattice near their solid fraction and run for "
            "longer: each point's strains U t / H (`settling_strain`, `averaging_strain`, "
            "`converged_at_strain`) and its `converged` flag are in the figures' netCDF data.",
            ""]  # fmt: skip
    return "\n".join(out) + "\n"
