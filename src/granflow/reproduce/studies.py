"""The runs behind the paper's figures: one sweep file per study, run through granflow.sweep.

Each :class:`Study` names a sweep file of ``configs/campbell_brennen_1985/`` (the paper's
cases, commented there with their captions and units). :func:`study_sweep` reads it and, for
``quick``, shrinks it (:data:`QUICK`): half the period L and half the disks, so H and nu stay
where they are, a tenth of the settling and averaging, samples five times further apart, only
the first seed and every other point of a long series, with start lattices re-fitted to the
fewer disks.
:func:`run_studies` runs the studies on one Dask client (an embedded cluster of ``workers``
processes, or the scheduler at ``scheduler``),
most expensive first, each with :func:`granflow.sweep.run_sweep`, which skips every point
already finished: a second call only reads the results.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
import tomllib
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from granflow.errors import GranflowError

__all__ = [
    "CONFIG_DIR",
    "QUICK",
    "STUDIES",
    "Study",
    "pending_points",
    "run_studies",
    "study_sweep",
]

#: The paper's configs and sweeps.
CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "campbell_brennen_1985"

#: How ``--quick`` shrinks a study: factors on L and N (together, so H and nu stay) and on the
#: run lengths (settling and averaging, in collisions per particle and in strain), how many
#: of its seeds it keeps, the factor on its sampling intervals (fewer samples), and above how
#: many points a series is thinned to every other point.
QUICK = {"size": 0.5, "run": 0.1, "seeds": 1, "sampling": 5.0, "thin_above": 3}

# the run lengths --quick shrinks (in collisions per particle and in strain), and the sampling
# intervals it widens, with their defaults (granflow.sections.Run, Measure); the control and
# checkpoint intervals stay
_CPP_SETTINGS = {"run.settle": 500.0, "run.average": 500.0, "run.settle_strain": 50.0,
                 "run.average_strain": 100.0}  # fmt: skip
_SAMPLING_SETTINGS = {"run.sample_every": 0.2, "run.sample_strain": 0.01, "measure.every": 1.0}
_START_MARGIN = 1e-9  # the start generator's margin on the lattice spacing


@dataclass(frozen=True)
class Study:
    """A set of runs: the sweep file ``file`` in :data:`CONFIG_DIR`, run into ``runs/<name>``."""

    name: str
    file: str
    description: str

    @property
    def path(self) -> Path:
        return CONFIG_DIR / self.file


STUDIES: dict[str, Study] = {
    s.name: s
    for s in (
        Study("fig03", "fig03_typeA.toml", "type-A profiles, the three cases of figure 3"),
        Study("fig04", "fig04_typeB.toml", "type-B profiles, the three cases of figure 4"),
        Study("fig05", "fig05_eq3.toml", "type-B profiles under eq. (3), four R/H"),
        Study("fig09", "fig09_velocity.toml", "velocity distributions, 300 disks a run"),
        Study("nu_ep06", "nu_sweep_ep06.toml", "type B against nu, e_p = 0.6"),
        Study("nu_ep08", "nu_sweep_ep08.toml", "type B against nu, e_w = e_p = 0.8"),
        Study("fig14", "fig14_elastic_walls.toml", "two low densities with elastic walls"),
        Study("length", "length_check.toml", "eq. (3)'s case at L and 2L"),
        Study("fixed_gap", "fixed_gap.toml", "walls at a fixed gap, types A and B"),
        Study("units", "units_check.toml", "figure 4's first case under two stress units"),
        Study("film", "film_typeB.toml", "the type-B film's trajectory"),
    )
}


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GranflowError(f"study file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise GranflowError(f"{path}: invalid TOML: {exc}") from None


def _table(data: dict[str, Any], dotted: str) -> tuple[dict[str, Any], str]:
    section, _, key = dotted.partition(".")
    return data.setdefault(section, {}), key


def _largest_start(n: int, length: float, wanted: float) -> float:
    """The largest start solid fraction <= ``wanted`` (in steps of 0.001) at which a square
    lattice of ``n`` disks fits in a cell of length ``length`` (spacing >= 2R)."""
    from granflow.flows.couette_cell import square_lattice

    k = int(round(wanted * 1000.0))
    while k > 1:
        nu = k / 1000.0
        height = n * math.pi / (length * nu)
        if height >= 2.0 and square_lattice(n, length, height).spacing >= 2.0 * (
            1.0 + _START_MARGIN
        ):
            return nu
        k -= 1
    return 0.001


def study_sweep(name: str, quick: bool = False) -> dict[str, Any]:
    """The sweep dict of study ``name`` (its base inline), shrunk by :data:`QUICK` if asked."""
    study = STUDIES.get(name)
    if study is None:
        raise GranflowError(f"unknown study {name!r} (known: {', '.join(STUDIES)})")
    data = _read(study.path)
    base = data.get("base")
    if isinstance(base, str):
        base = _read(study.path.parent / base)
    data["base"] = copy.deepcopy(base)
    if quick:
        _shrink(data)
    return data


def _thin(data: dict[str, Any], vary: dict[str, list[Any]]) -> None:
    """Every other point of a long series (the first and the last kept): a zip sweep of more
    than :data:`QUICK` ``"thin_above"`` points, or each such list of a grid."""
    above = QUICK["thin_above"]

    def keep(n: int) -> list[int]:
        idx = list(range(0, n, 2))
        return idx if idx[-1] == n - 1 else [*idx, n - 1]

    if data.get("mode", "grid") == "zip":
        n = max((len(v) for v in vary.values()), default=0)
        if n > above:
            picks = keep(n)
            for key, values in vary.items():
                vary[key] = [values[i] for i in picks]
    else:
        for key, values in vary.items():
            if len(values) > above:
                vary[key] = [values[i] for i in keep(len(values))]


def _shrink(data: dict[str, Any]) -> None:
    """Apply :data:`QUICK` in place to a sweep dict with an inline base."""
    base = data["base"]
    vary = data.setdefault("vary", {})
    size, runs = QUICK["size"], QUICK["run"]
    if data.get("seeds"):
        data["seeds"] = list(data["seeds"])[: QUICK["seeds"]]
    _thin(data, vary)

    def scale(dotted: str, factor: float, default: float | None, as_int: bool = False):
        table, key = _table(base, dotted)
        if key in table or default is not None:
            value = table.get(key, default) * factor
            table[key] = max(2, round(value)) if as_int else float(value)
        if dotted in vary:
            vals = [v * factor for v in vary[dotted]]
            vary[dotted] = [max(2, round(v)) for v in vals] if as_int else [float(v) for v in vals]

    # no lengthening: a quick study is a short look, its lengths fixed
    for key in ("settle_limit", "average_limit"):
        base.get("run", {}).pop(key, None)
        vary.pop(f"run.{key}", None)
    scale("cell.length", size, 60.0)
    scale("cell.particles", size, None, as_int=True)
    for dotted, default in _CPP_SETTINGS.items():
        scale(dotted, runs, default)
    for dotted, default in _SAMPLING_SETTINGS.items():
        scale(dotted, QUICK["sampling"], default)
    # the start lattices of fewer disks in a shorter cell: as dense as each can be, at most
    # the full study's start
    cell = base.setdefault("cell", {})
    if cell.get("gap") is not None:
        return
    count = max((len(v) for v in vary.values()), default=1)
    if data.get("mode", "grid") != "zip" or count == 1:
        n, length = cell["particles"], cell["length"]
        cell["start_solid_fraction"] = _largest_start(
            n, length, cell.get("start_solid_fraction", 0.5)
        )
        return  # fmt: skip

    def column(dotted: str, default: Any) -> list[Any]:
        if dotted in vary:
            return list(vary[dotted])
        table, key = _table(base, dotted)
        return [table.get(key, default)] * count

    ns = column("cell.particles", None)
    lengths = column("cell.length", 60.0)
    starts = column("cell.start_solid_fraction", 0.5)
    fitted = [_largest_start(n, ln, s) for n, ln, s in zip(ns, lengths, starts, strict=True)]
    if "cell.start_solid_fraction" in vary or len(set(fitted)) > 1:
        vary["cell.start_solid_fraction"] = fitted
    else:
        cell["start_solid_fraction"] = fitted[0]


def _sweep_of(name: str, quick: bool):
    from granflow.sweep import load_sweep

    return load_sweep(study_sweep(name, quick), root=CONFIG_DIR)


def _cost(sweep) -> float:
    """Disks times collisions per particle: the work of a sweep, roughly."""
    total = 0.0
    for p in sweep.points:
        run = p.config.run
        total += p.config.cell.particles * (run.settle + run.average)
    return total


def pending_points(name: str, outdir: Path, quick: bool = False) -> int:
    """How many points of study ``name`` have no finished results under ``outdir``."""
    from granflow.sweep import finished_results

    sw = _sweep_of(name, quick)
    root = Path(outdir) / "runs" / name
    return sum(finished_results(root / p.name, p.config) is None for p in sw.points)


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None, log):
    from granflow.sweep import local_cluster

    try:
        import distributed
    except ImportError:
        raise GranflowError("reproduce needs dask.distributed, which is not installed: "
                            "pip install 'granflow[sweep]'") from None  # fmt: skip
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as err:
            raise GranflowError(f"--scheduler {scheduler}: cannot connect: "
                                f"{' '.join(str(err).split())}") from None  # fmt: skip
        try:
            yield client
        finally:
            client.close()
        return
    cluster = local_cluster(workers)
    try:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def run_studies(
    names: Iterable[str],
    outdir: str | Path,
    *,
    quick: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    log: Callable[[str], None] | None = None,
) -> tuple[dict[str, Any], dict[str, int]]:
    """Run the studies ``names`` into ``outdir/runs/<name>`` and return each one's merged
    Dataset (``sweep.nc``) and the counts of points run and reused. Finished points are
    reused; a cluster is started only if some point is left to run. Every point that failed is
    named in one line of the error."""
    from granflow._jit import JIT_DISABLED, kernels_cached
    from granflow.io import read_netcdf
    from granflow.sweep import finished_results, run_sweep

    log = log or (lambda message: None)
    if workers is not None and scheduler is not None:
        raise GranflowError("--workers is for the embedded cluster; it cannot be combined with "
                            "--scheduler (start the workers there)")  # fmt: skip
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise GranflowError(f"--workers = {workers} is out of range: must be an integer >= 1")
    outdir = Path(outdir)
    names = list(dict.fromkeys(names))
    sweeps = {name: _sweep_of(name, quick) for name in names}
    todo = {}
    results: dict[str, Any] = {}
    for name, sw in sweeps.items():
        root = outdir / "runs" / name
        merged = _reusable(sw, root, read_netcdf)
        if merged is not None:
            results[name] = merged
            continue
        todo[name] = sum(finished_results(root / p.name, p.config) is None for p in sw.points)
    counts = {"ran": sum(todo.values()), "reused": sum(len(s.points) for s in sweeps.values())}
    counts["reused"] -= counts["ran"]
    if not todo:
        return results, counts
    points = sum(todo.values())
    log(f"{points} runs to do in {len(todo)} studies ({', '.join(todo)}); "
        f"{sum(len(sweeps[n].points) for n in names) - points} reused")  # fmt: skip
    order = sorted(todo, key=lambda n: -_cost(sweeps[n]))
    t0 = time.perf_counter()

    def one(name):
        t = time.perf_counter()
        ds = run_sweep(sweeps[name], outdir / "runs" / name, client=client,
                       log=lambda m: log(f"{name}: {m}"))  # fmt: skip
        log(f"{name}: {len(sweeps[name].points)} points in {time.perf_counter() - t:.1f} s")
        return ds

    needs_cluster = any(todo.values())
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(_client(workers, scheduler, log)) if needs_cluster else None
        first = []
        if needs_cluster and not JIT_DISABLED and not kernels_cached():
            # one study alone first: its first point compiles the kernels into the shared
            # cache, which every later worker then loads
            first = [order.pop(0)]
            results[first[0]] = one(first[0])
        with ThreadPoolExecutor(max_workers=max(1, len(order))) as pool:
            for name, ds in zip(order, pool.map(one, order), strict=True):
                results[name] = ds
    log(f"runs done in {time.perf_counter() - t0:.1f} s")
    failed = [
        f"{name}: {line}"
        for name in todo
        for line in str(results[name].attrs.get("errors", "")).splitlines()
        if line.strip()
    ]
    if failed:
        raise GranflowError(f"{len(failed)} runs failed: " + "; ".join(failed))
    return {name: results[name] for name in names}, counts


def _reusable(sweep, root: Path, read):
    """The study's merged ``sweep.nc`` if it is complete and newer than every point's
    ``results.nc``, else None. A point directory's name carries the hash of its resolved
    config, so the names agreeing means the configs do: nothing needs reading but sweep.nc."""
    path = root / "sweep.nc"
    if not path.is_file():
        return None
    try:
        merged = read(path)
    except Exception:  # a damaged file: the sweep rebuilds it
        return None
    names = {str(n) for n in np.atleast_1d(merged["point_dir"].values).ravel()}
    if names != {p.name for p in sweep.points} or int(merged.attrs.get("failed", 1)) != 0:
        return None
    stamp = path.stat().st_mtime
    for p in sweep.points:
        result = root / p.name / "results.nc"
        if not result.is_file() or result.stat().st_mtime > stamp:
            return None
    return merged
