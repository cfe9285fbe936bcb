"""The ``granflow`` command line: runs and sweeps, the demo, benchmarks, figures, films and the
paper's reproduction."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer
from typer.core import TyperGroup

from granflow.errors import GranflowError, Interrupted

try:  # typer's own copy of click (recent typer), else click itself
    from typer._click import exceptions as cx
except ImportError:  # pragma: no cover
    from click import exceptions as cx


class _OneLineErrors(TyperGroup):
    """Command-line mistakes (an unknown option, a missing argument, a value of the wrong
    type) in one line and exit code 2, as every other bad input, not click's usage panel."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except cx.NoArgsIsHelpError as err:
            sys.stderr.write(err.ctx.get_help() + "\n")
            sys.exit(2)
        except cx.UsageError as err:
            where = err.ctx.command_path if err.ctx is not None else "granflow"
            _one_line(f"{err.format_message()} (see {where} --help)")
            sys.exit(2)
        except cx.ClickException as err:
            _one_line(err.format_message())
            sys.exit(err.exit_code)
        except typer.Abort:
            sys.exit(130)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(
    cls=_OneLineErrors,
    add_completion=False,
    no_args_is_help=True,
    help="granflow: event-driven simulation of rapid granular flows (Campbell & Brennen 1985).",
)
_CONSOLE = []


def console():
    """rich's console on stderr, made when first needed (a run without a progress bar starts
    without importing rich)."""
    if not _CONSOLE:
        from rich.console import Console

        _CONSOLE.append(Console(stderr=True))
    return _CONSOLE[0]


EXAMPLES = Path(__file__).resolve().parent / "configs" / "campbell_brennen_1985"


def _announce_compile():
    from granflow._jit import kernels_cached

    if not kernels_cached():
        console().print("[yellow]compiling kernels, once (about a minute; later starts are fast)")


def _one_line(text: str):
    from rich.markup import escape

    text = " ".join(str(text).split())
    console().print(f"[red]error:[/red] {escape(text)}", soft_wrap=True, highlight=False)


def _fail(err: Exception):
    """One line, never wrapped, never a traceback; exit code 2."""
    if isinstance(err, MemoryError):
        err = f"out of memory ({err or 'MemoryError'}): use fewer disks or a smaller cell"
    _one_line(err)
    raise typer.Exit(2)


def _log(message: str):
    from rich.markup import escape

    console().print(escape(message), soft_wrap=True, highlight=False)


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
        console=console(),
        transient=False,
    )


def _run(config, outdir, resume, show_progress):
    from granflow.runner import run_config

    _announce_compile()
    if not show_progress or not console().is_terminal:
        return run_config(config, outdir, resume=resume, log=_log)
    bar = _progress_bar()
    state = {"t": time.perf_counter(), "pairs": None, "task": None}

    def update(run):
        # called at every step of the run: the counters are read only to redraw (10 a second)
        now = time.perf_counter()
        if state["task"] is None:
            state["task"] = bar.add_task(run.phase, total=100.0, rate="", where="")
            state["pairs"] = run.sim.stats()["pair_collisions"]
        if now - state["t"] < 0.1 and not run.complete:
            return
        pairs = run.sim.stats()["pair_collisions"]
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
    resume: bool = typer.Option(False, "--resume", help="Continue from DIR/checkpoint.gfc."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
):
    """Run a config: writes results.nc, config.toml, state.npz, checkpoint.gfc, snapshot.png.

    SIGINT (Ctrl-C) or SIGTERM writes a checkpoint at the next safe point and stops (exit code
    130 or 143); --resume continues from it."""
    from granflow.config import load_config

    try:
        if not config.is_file():
            what = "is a directory" if config.is_dir() else "does not exist"
            raise GranflowError(f"config file {config} {what}")
        cfg = load_config(config, set_)
        results = _run(cfg, output, resume, progress and cfg.run.progress)
    except Interrupted as err:
        _interrupted(err, config, output, set_)
    except (GranflowError, ValueError, OSError, MemoryError) as err:
        _fail(err)
    _summary(results, output)


def _interrupted(err, config, output, overrides):
    """One line: what stopped the run and the command that continues it."""
    import shlex

    from rich.markup import escape

    args = ["granflow", "run", str(config), "-o", str(output)]
    for override in overrides:
        args += ["--set", override]
    again = " ".join(shlex.quote(a) for a in [*args, "--resume"])
    text = " ".join(str(err).split())
    what = "continue with" if err.checkpoint is not None else "continue from the last one with"
    console().print(f"[yellow]{escape(text)}[/yellow]; {what}: {escape(again)}", soft_wrap=True,
                  highlight=False)  # fmt: skip
    raise typer.Exit(err.exit_code)


SUMMARY = (
    "H", "nu_bulk", "sigma_yy", "sigma_xy", "friction", "f_yy", "f_xy", "shear_rate", "S",
    "S_prime", "T_bulk", "uu_scaled", "vv_scaled", "ww_scaled", "spin_scaled_bulk",
    "kinetic_fraction_xy", "sigma_xy_bulk", "sigma_yy_bulk", "momentum_mismatch_xy",
    "tc_fraction", "collision_rate", "converged_at", "converged_at_strain",
    "collisions_per_particle", "averaged_collisions_per_particle", "averaging_strain",
    "averaging_time", "compressibility", "T", "pressure", "regime", "angle", "flow_rate",
    "mean_velocity", "surface_height", "friction_floor", "sigma_yy_floor", "tc_share",
)  # fmt: skip


def _value_text(results, name):
    """``value +- error`` (two significant digits of the error, the value to match); a word
    (the chute's ``regime``) as it is."""
    if results[name].dtype.kind not in "biuf":
        return str(results[name].values)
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


def _summary(results, output, screen=None):
    """The main scalars with their standard errors (all of them are in results.nc), the
    flags and the warnings of the run (the table on ``screen``, a new stdout console by
    default; the warnings on stderr)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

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
    if float(results.get("averaging_lengthened", 1.0)) > 1.0:
        caption.append(f"averaging lengthened {float(results['averaging_lengthened']):.3g} "
                       "times for its drift test (run.average_limit)")  # fmt: skip
    if "run_seconds" in results.attrs:
        caption.append(f"run time {results.attrs['run_seconds']:.1f} s")
    table.caption = "; ".join(caption)
    (Console() if screen is None else screen).print(table)
    for line in filter(None, str(results.attrs.get("warnings", "")).split("; ")):
        console().print(f"[yellow]warning:[/yellow] {escape(line)}", soft_wrap=True,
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
        console().print(f"running {path.name}: {cfg.cell.particles} disks, type-{cfg.cell.wall} "
                      f"walls, sigma_N = {cfg.cell.target_normal_stress:.4g}")  # fmt: skip
        results = _run(cfg, output, False, progress)
    except Interrupted as err:
        _interrupted(err, path, output, [])
    except (GranflowError, ValueError, OSError, MemoryError) as err:
        _fail(err)
    _summary(results, output)
    console().print(f"profiles, stresses and snapshot written to {output}/")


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
        from granflow.flows import preflight

        preflight(cfg)  # and it fits in this machine's memory
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    sys.stdout.write(cfg.to_toml())


@app.command()
def sweep(
    sweep_file: Path = typer.Argument(..., help="Sweep file (TOML): base, mode, seeds, \\[vary]."),
    output: Path = typer.Option(..., "-o", "--output", help="Output directory of the sweep."),
    workers: int | None = typer.Option(
        None, "--workers", help="Worker processes of the embedded cluster (default: one per core)."
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Address of a running Dask scheduler to submit the points to."
    ),
    dashboard: bool = typer.Option(
        False, "--dashboard", help="Start the embedded cluster's dashboard (on 127.0.0.1)."
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
):
    """Run a parameter sweep: one directory per point in DIR, merged into DIR/sweep.nc.

    Running it again skips finished points, resumes unfinished ones and retries failed ones.
    Exit code 0 when every point succeeded, 1 when some failed, 2 for bad input.
    """
    from granflow.sweep import load_sweep, run_sweep

    try:
        if workers is not None and workers < 1:
            raise GranflowError(f"--workers = {workers} is out of range: must be >= 1")
        if workers is not None and scheduler is not None:
            raise GranflowError("--workers is for the embedded cluster; with --scheduler, "
                                "start the workers where the scheduler runs")  # fmt: skip
        if dashboard and scheduler is not None:
            raise GranflowError("--dashboard is for the embedded cluster; a running scheduler "
                                "serves its own (dask scheduler --dashboard-address)")  # fmt: skip
        sw = load_sweep(sweep_file)
        console().print(f"sweep {sweep_file}: {len(sw.points)} points ({sw.mode} over "
                      f"{', '.join(sw.settings)}) into {output}/",
                      highlight=False, soft_wrap=True)  # fmt: skip
        ds = run_sweep(sw, output, workers=workers, scheduler=scheduler, dashboard=dashboard,
                       progress=progress and console().is_terminal, log=_log,
                       console=console())  # fmt: skip
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    failed = int(ds.attrs["failed"])
    counts = (f"{ds.attrs['points_ran']} run, {ds.attrs['points_skipped']} finished before, "
              f"{ds.attrs['points_resumed']} resumed")  # fmt: skip
    if failed:
        for line in str(ds.attrs["errors"]).splitlines():
            _log(f"failed: {line}")
        _log(f"{failed} of {ds.attrs['points']} points failed ({counts}); the others are in "
             f"{output / 'sweep.nc'}; run the same command again to retry")  # fmt: skip
        raise typer.Exit(1)
    _log(f"{ds.attrs['points']} points ({counts}) merged into {output / 'sweep.nc'}")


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
        console().print(f"{r['case']:>15}  N = {r['n']:>9,}  nu = {r['nu']:.1f}  "
                      f"{r['collisions_per_second']:.3g} collisions/s")  # fmt: skip

    records = bm.run_benchmarks(quick=quick, progress=report)
    if as_json:
        sys.stdout.write(json.dumps(records, indent=1) + "\n")
    else:
        sys.stdout.write(bm.format_table(records) + "\n")


FIGURE_CHOICES = ("profiles", "velocity", "angles", "pairs", "scalars", "schematic", "all")


@app.command()
def plot(
    source: Path = typer.Argument(..., help="Run or sweep directory, or a .nc file."),
    figure: str = typer.Option("all", "--figure", help="|".join(FIGURE_CHOICES)),
    output: Path = typer.Option(None, "-o", "--output", help="Directory (default: the data's)."),
    paper_angles: bool = typer.Option(False, "--paper-angles",
                                      help="theta measured clockwise, as the paper does."),
    scale_t: bool = typer.Option(False, "--scale-T", help="T divided by (R/H)^2 (figure 4)."),
    log_t: bool = typer.Option(False, "--log-T", help="T on a log scale (figure 3)."),
    pdf: bool = typer.Option(False, "--pdf", help="PDF beside each PNG."),
):  # fmt: skip
    """Draw figures from files: profiles, distributions, P(theta), pair correlations, sweeps."""
    from granflow.plot import write_figures

    try:
        if figure not in FIGURE_CHOICES:
            raise GranflowError(
                f"--figure {figure} is not valid: must be one of {', '.join(FIGURE_CHOICES)}"
            )
        written, skipped = write_figures(source, output, figure=figure,
                                         paper_angles=paper_angles, scale_T=scale_t,
                                         log_T=log_t, pdf=pdf)  # fmt: skip
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    if not written:
        _fail(GranflowError("no figure can be drawn from this data: "
                            + "; ".join(reason for _, reason in skipped)))  # fmt: skip
    for _, reason in skipped:
        _log(f"skipped {reason}")
    for path in written:
        sys.stdout.write(f"{path}\n")


@app.command()
def animate(
    run_dir: Path = typer.Argument(..., help="Run directory (trajectory.gsd) or a .gsd file."),
    output: Path = typer.Option(None, "-o", "--output",
                                help="FILE.mp4 or FILE.gif (default RUN_DIR/film.mp4)."),
    colour: str = typer.Option("spin", "--colour", help="Disk colour: spin or speed."),
    fps: float = typer.Option(15.0, "--fps", help="Frames per second."),
    max_frames: int = typer.Option(200, "--max-frames",
                                   help="Frames drawn at most, evenly spread over the run."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
):  # fmt: skip
    """The film of a run from its trajectory.gsd: MP4 with ffmpeg, else GIF."""
    from granflow.animate import COLOURS, find_trajectory, write_film

    try:
        if colour not in COLOURS:
            raise GranflowError(f"--colour {colour} is not valid: must be one of "
                                f"{', '.join(COLOURS)}")  # fmt: skip
        if max_frames < 1:
            raise GranflowError(f"--max-frames = {max_frames} is out of range: must be >= 1")
        if not (fps > 0.0 and fps < float("inf")):
            raise GranflowError(f"--fps = {fps} is out of range: must be > 0 and finite")
        find_trajectory(run_dir)
        if output is None:
            output = (run_dir if run_dir.is_dir() else run_dir.parent) / "film.mp4"
        if progress and console().is_terminal:
            bar = _progress_bar("frames")
            with bar:
                task = bar.add_task("film", total=float(max_frames), rate="")

                def update(done, total):
                    bar.update(task, completed=done, total=total)

                path, frames, note = write_film(run_dir, output, colour=colour, fps=fps,
                                                max_frames=max_frames, progress=update)  # fmt: skip
        else:
            path, frames, note = write_film(run_dir, output, colour=colour, fps=fps,
                                            max_frames=max_frames)  # fmt: skip
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    if note:
        _log(note)
    _log(f"{frames} frames")
    sys.stdout.write(f"{path}\n")


@app.command()
def reproduce(
    figure: str = typer.Argument(..., help="A figure of the paper, 1-17 (or 3,4,...), or all."),
    output: Path = typer.Option(None, "-o", "--output",
                                help="Directory (runs/reproduce, --quick: runs/reproduce-quick)."),
    quick: bool = typer.Option(False, "--quick",
                               help="Half the disks, a tenth of the collisions: a quick look."),
    workers: int = typer.Option(None, "--workers", help="Worker processes (default: one a core)."),
    scheduler: str = typer.Option(None, "--scheduler", help="Address of a running Dask scheduler."),
    docs: Path = typer.Option(None, "--docs", help="Also write the scorecard here, small PNGs."),
):  # fmt: skip
    """Reproduce the paper: the runs behind each figure (reused when done), the figures as PNG,
    PDF and netCDF, the scorecard reproduction.md, and the type-B film."""
    from granflow.reproduce import parse_figures
    from granflow.reproduce import reproduce as run_reproduction

    if output is None:
        output = Path("runs/reproduce-quick" if quick else "runs/reproduce")
    try:
        nums = parse_figures(figure)
        if workers is not None and workers < 1:
            raise GranflowError(f"--workers = {workers} is out of range: must be an integer >= 1")
        if workers is not None and scheduler is not None:
            raise GranflowError("--workers is for the embedded cluster; it cannot be combined "
                                "with --scheduler (start the workers there)")  # fmt: skip
        _announce_compile()
        report = run_reproduction(nums, output, quick=quick, workers=workers,
                                  scheduler=scheduler, docs=docs, log=_log)  # fmt: skip
    except (GranflowError, ValueError, OSError) as err:
        _fail(err)
    counts = {k: sum(v.holds == k for v in report.verdicts.values()) for k in ("yes", "partly")}
    t = report.timing
    _log(f"{len(report.figures)} figures in {output}/ (fig*.png, .pdf, .nc); scorecard "
         f"{report.scorecard}" + (f"; film {report.film}" if report.film else ""))  # fmt: skip
    if report.verdicts:
        _log(f"{counts['yes']} of {len(report.verdicts)} claims hold, {counts['partly']} partly")
    _log(f"runs {t.get('runs', 0):.1f} s ({t.get('runs_done', 0):.0f} made, "
         f"{t.get('runs_reused', 0):.0f} reused), figures {t.get('draw', 0):.1f} s, "
         f"total {t.get('total', 0):.1f} s ({t.get('cpu', 0):.0f} s of CPU)")  # fmt: skip


def main():
    """The ``granflow`` command: :data:`app`, then the process ends without the interpreter's
    teardown of numba, LLVM and h5py (a third of a second, measured: after a short run, the
    last thing its user waits for), once everything it wrote is closed and no process or
    thread it started is still at work; else it exits as usual."""
    try:
        app()
        code = 0
    except SystemExit as end:
        code = end.code
    _exit(code)


def _exit(code) -> None:
    """End the process with ``code`` (as ``sys.exit`` takes it): at once when nothing is left
    running, else by ``sys.exit``."""
    import logging
    import multiprocessing
    import os
    import threading

    if code is None:
        code = 0
    elif not isinstance(code, int):  # sys.exit("message"): as the interpreter does
        sys.stderr.write(f"{code}\n")
        code = 1
    busy = multiprocessing.active_children() or any(
        t.is_alive() and not t.daemon for t in threading.enumerate()
        if t is not threading.main_thread()
    )  # fmt: skip
    if busy:
        sys.exit(code)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed or broken pipe: nothing more can reach it
            pass
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    main()
