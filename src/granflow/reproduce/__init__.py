"""``granflow reproduce``: the paper's figures, their theory, error bars, a scorecard, the film.

:func:`reproduce` runs the studies behind the figures asked for
(:mod:`granflow.reproduce.studies`, through :func:`granflow.sweep.run_sweep`, reusing every
finished run), draws each figure of the registry (:data:`FIGURES`,
:mod:`granflow.reproduce.figures`) into ``fig<NN>_<name>.png``, ``.pdf`` and ``.nc``, checks
the paper's claims (:data:`CLAIMS`, :mod:`granflow.reproduce.claims`), writes the scorecard
``reproduction.md`` (:mod:`granflow.reproduce.scorecard`) and the type-B film.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from granflow.errors import GranflowError
from granflow.reproduce.claims import CLAIMS, Claim, Verdict
from granflow.reproduce.figures import FIGURES, Context, FigureSpec
from granflow.reproduce.studies import STUDIES, run_studies

__all__ = ["CLAIMS", "FIGURES", "STUDIES", "Claim", "FigureSpec", "Report", "Verdict",
           "parse_figures", "reproduce"]  # fmt: skip

FILM_NAME = "film_typeB.mp4"  # a GIF beside it where ffmpeg is missing (granflow.animate)
FILM_FRAMES = {False: 60, True: 24}
DOCS_WIDTH = 900  # pixels of the PNGs written under docs/figures/


@dataclass
class Report:
    """What :func:`reproduce` did: files written, claims checked, seconds spent."""

    outdir: Path
    figures: dict[int, list[Path]] = field(default_factory=dict)
    verdicts: dict[str, Verdict] = field(default_factory=dict)
    scorecard: Path | None = None
    film: Path | None = None
    timing: dict[str, float] = field(default_factory=dict)


def parse_figures(text: str) -> list[int]:
    """``"all"``, a number (``"3"``, ``"fig3"``, ``"03"``) or a comma list of them; raises a
    one-line :class:`GranflowError` for anything else."""
    text = str(text).strip().lower()
    if text == "all":
        return sorted(FIGURES)
    out = []
    for part in text.split(","):
        word = part.strip().removeprefix("figure").removeprefix("fig").strip()
        if not word.isdigit() or int(word) not in FIGURES:
            raise GranflowError(f"figure {part.strip() or text!r} is not valid: must be "
                                f"{min(FIGURES)}-{max(FIGURES)} or all")  # fmt: skip
        out.append(int(word))
    return sorted(set(out))


def reproduce(
    figures: str | list[int] = "all",
    outdir: str | Path = "runs/reproduce",
    *,
    quick: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    docs: str | Path | None = None,
    log: Callable[[str], None] | None = None,
) -> Report:
    """Reproduce ``figures`` (``"all"``, ``"3"``, ``"3,4"`` or a list of numbers) into
    ``outdir``: runs under ``outdir/runs/``, figures and their data, ``reproduction.md``, and
    for all figures (or figure 4) the type-B film. ``docs``: also write the scorecard there
    with small PNGs under ``docs/figures/`` (the committed copy). Returns a :class:`Report`."""
    log = log or (lambda message: None)
    nums = parse_figures(figures) if isinstance(figures, str) else sorted(set(figures))
    unknown = [n for n in nums if n not in FIGURES]
    if unknown:
        raise GranflowError(f"figure {unknown[0]} is not valid: must be {min(FIGURES)}-"
                            f"{max(FIGURES)} or all")  # fmt: skip
    everything = nums == sorted(FIGURES)
    specs = [FIGURES[n] for n in nums]
    claims = [c for c in CLAIMS if set(c.figures) & set(nums) or (everything and not c.figures)]
    names = list(dict.fromkeys(s for spec in specs for s in spec.studies))
    names += [s for c in claims for s in c.studies if s not in names]
    with_film = everything or 4 in nums
    if with_film:
        names.append("film")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    report = Report(outdir)

    t0 = time.perf_counter()
    cpu0 = _cpu_seconds()
    data, counts = (
        ({}, {"ran": 0, "reused": 0})
        if not names
        else run_studies(names, outdir, quick=quick, workers=workers, scheduler=scheduler, log=log)
    )
    report.timing["runs"] = time.perf_counter() - t0
    report.timing["runs_done"] = counts["ran"]
    report.timing["runs_reused"] = counts["reused"]

    t1 = time.perf_counter()
    ctx = Context(outdir, data, quick=quick)
    jobs = _drawing_jobs(workers, len(specs) + with_film)
    with _pool(ctx, jobs) as pool:
        futures = {spec.number: pool.submit(_draw_number, spec.number, outdir) for spec in specs}
        film = pool.submit(_film_task, outdir, quick) if with_film else None
        for number, future in futures.items():
            report.figures[number] = future.result()
            log(f"figure {number}: {report.figures[number][0].name}")
        if film is not None:
            report.film, note = film.result()
            if note:
                log(note)
            log(f"film: {report.film.name}")
    for claim in claims:
        try:
            report.verdicts[claim.key] = claim.check(ctx)
        except (KeyError, ValueError, IndexError, GranflowError) as err:
            report.verdicts[claim.key] = Verdict("n/a", "not tested",
                                                 f"not measurable here: {err}")  # fmt: skip
    report.timing["draw"] = time.perf_counter() - t1
    report.scorecard = _write_scorecard(report, ctx, specs, outdir, quick, nums, everything)
    if docs is not None:
        _write_docs(report, ctx, specs, Path(docs), quick, nums, everything)
    report.timing["total"] = time.perf_counter() - t0
    report.timing["cpu"] = _cpu_seconds() - cpu0
    return report


def _cpu_seconds() -> float:
    """User and system time of this process and of its finished children (the workers)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


# The figures are drawn in worker processes forked from this one, which hold the studies'
# data already (a fork copies it; nothing is pickled but the paths drawn).
_CONTEXT: Context | None = None


def _drawing_jobs(workers: int | None, tasks: int) -> int:
    import os

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return max(1, min(tasks, workers or cores))


@contextlib.contextmanager
def _pool(ctx: Context, jobs: int):
    """An executor drawing with ``_CONTEXT = ctx``: forked processes where the platform forks,
    else this process."""
    import multiprocessing

    global _CONTEXT
    _CONTEXT = ctx
    try:
        if jobs > 1 and "fork" in multiprocessing.get_all_start_methods():
            with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("fork")) as ex:
                yield ex
        else:
            with ThreadPoolExecutor(1) as ex:  # one thread: matplotlib is not thread-safe
                yield ex
    finally:
        _CONTEXT = None


def _draw_number(number: int, outdir: Path) -> list[Path]:
    from granflow.reproduce.figures import write_figure

    return write_figure(FIGURES[number], _CONTEXT, outdir)


def _film_task(outdir: Path, quick: bool) -> tuple[Path, str | None]:
    """The type-B film (redrawn only when its trajectory is newer); ``(path, note)``."""
    from granflow.animate import choose_output, write_film

    run = _CONTEXT.run_dir("film", 0, 0)
    target, _, _ = choose_output(outdir / FILM_NAME)
    gsd = run / "trajectory.gsd"
    if target.is_file() and gsd.is_file() and target.stat().st_mtime >= gsd.stat().st_mtime:
        return target, None  # drawn from this very trajectory before
    path, _, note = write_film(run, outdir / FILM_NAME, max_frames=FILM_FRAMES[quick], fps=12)
    return path, note


def _command(nums, everything, quick) -> str:
    what = "all" if everything else ",".join(str(n) for n in nums)
    return f"granflow reproduce {what}" + (" --quick" if quick else "")


def _write_scorecard(report, ctx, specs, outdir, quick, nums, everything) -> Path:
    from granflow.io import write_text
    from granflow.reproduce.scorecard import scorecard

    text = scorecard(ctx, specs, report.figures, report.verdicts, timing=report.timing,
                     film=report.film, command=_command(nums, everything, quick))  # fmt: skip
    path = outdir / "reproduction.md"
    write_text(path, text)
    return path


def _write_docs(report, ctx, specs, docs: Path, quick, nums, everything) -> None:
    """The scorecard under ``docs/`` with small PNGs in ``docs/figures/``."""
    from PIL import Image

    from granflow.io import atomic_path, write_text
    from granflow.reproduce.scorecard import scorecard

    figdir = docs / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    small: dict[int, list[Path]] = {}
    for number, paths in report.figures.items():
        png = next(p for p in paths if p.suffix == ".png")
        target = figdir / png.name
        with Image.open(png) as img:
            scale = DOCS_WIDTH / img.width
            size = (DOCS_WIDTH, max(1, round(img.height * scale)))
            out = img.convert("RGB").resize(size, Image.Resampling.LANCZOS)
            out = out.quantize(colors=256, method=Image.Quantize.FASTOCTREE)
            with atomic_path(target) as tmp:
                out.save(tmp, format="PNG", optimize=True)
        small[number] = [target]
    # the film stays with the runs (a GIF of megabytes is no file for a repository): the
    # committed scorecard names it
    text = scorecard(
        ctx,
        specs,
        small,
        report.verdicts,
        timing=report.timing,
        film=report.film,
        image_dir="figures/",
        command=_command(nums, everything, quick),
    )
    write_text(docs / "reproduction.md", text)
