"""The ``granflow`` command line: run configs, the demo and the benchmarks."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from granflow.errors import GranflowError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="granflow: event-driven simulation of rapid granular flows (Campbell & Brennen 1985).",
)
console = Console(stderr=True)
EXAMPLES = Path(__file__).resolve().parent / "configs" / "campbell_brennen_1985"


def _announce_compile():
    from granflow._jit import kernels_cached

    if not kernels_cached():
        console.print("[yellow]compiling kernels, once (about a minute; later starts are fast)")


def _fail(err: Exception):
    """One line, never wrapped, never a traceback; exit code 2."""
    from rich.markup import escape

    text = " ".join(str(err).split())
    console.print(f"[red]error:[/red] {escape(text)}", soft_wrap=True, highlight=False)
    raise typer.Exit(2)


def _log(message: str):
    from rich.markup import escape

    console.print(escape(message), soft_wrap=True, highlight=False)


def _progress_bar():
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TaskProgressColumn(),
        TextColumn("{task.fields[where]}"),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    )


def _run(config, outdir, resume, show_progress):
    from granflow.runner import run_config

    _announce_compile()
    if not show_progress or not console.is_terminal:
        return run_config(config, outdir, resume=resume, log=_log)
    bar = _progress_bar()
    state = {"t": time.perf_counter(), "pairs": None, "task": None}

    def update(run):
        now = time.perf_counter()
        pairs = run.sim.stats()["pair_collisions"]
        if state["task"] is None:
            state["task"] = bar.add_task(run.phase, total=100.0, rate="", where="")
            state["pairs"] = pairs
        if now - state["t"] < 0.1 and not run.complete:
            return
        rate = (pairs - state["pairs"]) / max(now - state["t"], 1e-9)
        state.update(t=now, pairs=pairs)
        where = f"{run.cpp:.0f} collisions per particle, strain {run.strain:.3g}"
        bar.update(state["task"], completed=100.0 * run.progress(), description=run.phase,
                   rate=f"{rate:.2e} coll/s", where=where)  # fmt: skip

    with bar:
        return run_config(config, outdir, resume=resume, progress=update, log=_log)


@app.command()
def run(
    config: Path = typer.Argument(..., help="TOML config file.", exists=False),
    output: Path = typer.Option(..., "-o", "--output", help="Output directory."),
    set_: list[str] = typer.Option([], "--set", help="Override a setting: section.key=value."),
    resume: bool = typer.Option(False, "--resume", help="Continue from DIR/checkpoint.pkl."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
):
    """Run a config: writes results.nc, config.toml, state.npz, checkpoint.pkl, snapshot.png."""
    from granflow.config import load_config

    try:
        if not config.is_file():
            what = "is a directory" if config.is_dir() else "does not exist"
            raise GranflowError(f"config file {config} {what}")
        cfg = load_config(config, set_)
        results = _run(cfg, output, resume, progress and cfg.run.progress)
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    _summary(results, output)


SUMMARY = (
    "H", "nu_bulk", "sigma_yy", "sigma_xy", "friction", "f_yy", "f_xy", "shear_rate", "S",
    "S_prime", "T_bulk", "uu_scaled", "vv_scaled", "ww_scaled", "spin_scaled_bulk",
    "kinetic_fraction_xy", "sigma_xy_bulk", "sigma_yy_bulk", "momentum_mismatch_xy",
    "tc_fraction", "collision_rate", "converged_at", "converged_at_strain",
    "collisions_per_particle", "averaged_collisions_per_particle", "averaging_strain",
    "averaging_time", "compressibility", "T", "pressure",
)  # fmt: skip


def _value_text(results, name):
    """``value +- error`` (two significant digits of the error, the value to match)."""
    value = float(results[name])
    err_name = f"{name}_err"
    if err_name not in results.data_vars:
        return f"{value:.6g}"
    err = float(results[err_name])
    if not (err > 0 and err == err and value == value):
        return f"{value:.6g} +- {err:.2g}"
    digits = max(0, 1 - int(_floor_log10(err)))
    if abs(value) >= 1e5 or (value != 0 and abs(value) < 1e-3):
        return f"{value:.{max(2, digits + int(_floor_log10(abs(value))))}e} +- {err:.2g}"
    return f"{value:.{digits}f} +- {err:.{digits}f}"


def _floor_log10(x):
    import math

    return math.floor(math.log10(abs(x)))


def _summary(results, output):
    """The main scalars with their standard errors (all of them are in results.nc), the
    flags and the warnings of the run."""
    table = Table(title=f"results in {output} (all variables: results.nc)", show_header=True)
    table.add_column("quantity")
    table.add_column("value +- error", justify="right")
    table.add_column("units")
    table.add_column("meaning")
    for name in SUMMARY:
        if name in results.data_vars and results[name].ndim == 0:
            var = results[name]
            table.add_row(name, _value_text(results, name), var.attrs.get("units", ""),
                          var.attrs.get("long_name", ""))  # fmt: skip
    caption = []
    if "averaging_strain" in results.data_vars:
        caption.append(f"averaged over a strain of {float(results['averaging_strain']):.3g} "
                       f"({float(results['averaged_collisions_per_particle']):.0f} collisions "
                       "per particle)")  # fmt: skip
    if "run_seconds" in results.attrs:
        caption.append(f"run time {results.attrs['run_seconds']:.1f} s")
    table.caption = "; ".join(caption)
    Console().print(table)
    for line in filter(None, str(results.attrs.get("warnings", "")).split("; ")):
        from rich.markup import escape

        console.print(f"[yellow]warning:[/yellow] {escape(line)}", soft_wrap=True,
                      highlight=False)  # fmt: skip


@app.command()
def demo(
    output: Path = typer.Option(Path("runs/demo"), "-o", "--output", help="Output directory."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
):
    """The flagship demo: the paper's type-B Couette flow (figure 4, sigma_N = 0.001)."""
    from granflow.config import load_config

    path = EXAMPLES / "couette_typeB.toml"
    try:
        cfg = load_config(path)
        console.print(f"running {path.name}: {cfg.cell.particles} disks, type-{cfg.cell.wall} "
                      f"walls, sigma_N = {cfg.cell.normal_stress}")  # fmt: skip
        results = _run(cfg, output, False, progress)
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    _summary(results, output)
    console.print(f"profiles, stresses and snapshot written to {output}/")


@app.command()
def check(
    config: Path = typer.Argument(..., help="TOML config file."),
    set_: list[str] = typer.Option([], "--set", help="Override a setting: section.key=value."),
):
    """Validate a config and print it with every default filled in."""
    from granflow.config import load_config

    try:
        if not config.is_file():
            what = "is a directory" if config.is_dir() else "does not exist"
            raise GranflowError(f"config file {config} {what}")
        cfg = load_config(config, set_)
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    sys.stdout.write(cfg.to_toml())


@app.command()
def settings():
    """Print every config setting with its default, allowed range and meaning (Markdown)."""
    from granflow.config import docs_table

    sys.stdout.write(docs_table() + "\n")


@app.command()
def bench(
    quick: bool = typer.Option(False, "--quick", help="The short set (under a minute)."),
    as_json: bool = typer.Option(False, "--json", help="Print the records as JSON."),
):
    """Engine speed in the periodic box: collisions per second for the standard cases."""
    from granflow import bench as bm

    _announce_compile()

    def report(r):
        console.print(f"{r['case']:>15}  N = {r['n']:>9,}  nu = {r['nu']:.1f}  "
                      f"{r['collisions_per_second']:.3g} collisions/s")  # fmt: skip

    records = bm.run_benchmarks(quick=quick, progress=report)
    if as_json:
        sys.stdout.write(json.dumps(records, indent=1) + "\n")
    else:
        sys.stdout.write(bm.format_table(records) + "\n")


def main():  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
