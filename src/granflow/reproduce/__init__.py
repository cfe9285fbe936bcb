"""``granflow reproduce``: the paper's figures, their theory, error bars, a scorecard, the film.

:func:`reproduce` runs the studies behind the figures asked for
(:mod:`granflow.reproduce.studies`, through :func:`granflow.sweep.run_sweep`, reusing every
finished run), draws each figure of the registry (:data:`FIGURES`,
:mod:`granflow.reproduce.figures`) into ``fig<NN>_<name>.png``, ``.pdf`` and ``.nc``, checks
the paper's claims (:data:`CLAIMS`, :mod:`granflow.reproduce.claims`), writes the scorecard
``reproduction.md`` (:mod:`granflow.reproduce.scorecard`) and the type-B film.
"""

from __future__ import annotations

import time
from collections.abc import Callable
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
    for spec in specs:
        report.figures[spec.number] = _draw(spec, ctx, outdir)
        log(f"figure {spec.number}: {report.figures[spec.number][0].name}")
    for claim in claims:
        try:
            report.verdicts[claim.key] = claim.check(ctx)
        except (KeyError, ValueError, IndexError, GranflowError) as err:
            report.verdicts[claim.key] = Verdict("n/a", "not tested",
                                                 f"not measurable here: {err}")  # fmt: skip
    if with_film:
        report.film = _film(ctx, outdir, quick, log)
    report.timing["draw"] = time.perf_counter() - t1
    report.scorecard = _write_scorecard(report, ctx, specs, outdir, quick, nums, everything)
    if docs is not None:
        _write_docs(report, ctx, specs, Path(docs), quick, nums, everything)
    report.timing["total"] = time.perf_counter() - t0
    return report


def _draw(spec: FigureSpec, ctx: Context, outdir: Path) -> list[Path]:
    from granflow.reproduce.figures import write_figure

    return write_figure(spec, ctx, outdir)


def _film(ctx: Context, outdir: Path, quick: bool, log) -> Path | None:
    from granflow.animate import choose_output, write_film

    run = ctx.run_dir("film", 0, 0)
    target, _, _ = choose_output(outdir / FILM_NAME)
    gsd = run / "trajectory.gsd"
    if target.is_file() and gsd.is_file() and target.stat().st_mtime >= gsd.stat().st_mtime:
        return target  # drawn from this very trajectory before
    path, frames, note = write_film(run, outdir / FILM_NAME, max_frames=FILM_FRAMES[quick],
                                    fps=12)  # fmt: skip
    if note:
        log(note)
    log(f"film: {path.name}, {frames} frames")
    return path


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
