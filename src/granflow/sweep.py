"""Parameter sweeps: one base config, many points, run on Dask and merged into one Dataset.

A sweep file (TOML) names a base config and what to vary::

    base = "couette_typeB.toml"     # relative to the sweep file; or an inline [base] table
    mode = "grid"                   # "grid": every combination; "zip": the lists in step
    seeds = [1, 2]                  # optional repeats (run.seed), their own dimension
    [vary]
    "cell.normal_stress" = [1e-4, 3e-4, 1e-3]
    "material.restitution" = [0.6, 0.8]

Every point is validated before any starts. Each point runs in a directory of its own under
the output directory, named by its swept values and a short hash of its resolved config
(signac's job-id idea: equal configs, one name; different configs, different names), with the
usual outputs of :func:`granflow.runner.run_config`. ``DIR/sweep.toml`` keeps the resolved
sweep, ``DIR/sweep.nc`` the merged results: the swept settings are dimensions (grid) or
coordinates along ``point`` (zip), and ``seed`` is a dimension of its own.

The points run on dask.distributed: by default on an embedded LocalCluster of single-threaded
worker processes listening on the loopback address only, or on a running scheduler. Running a
sweep again skips its finished points (their results.nc is read and its recorded config
compared, not merely found), resumes unfinished ones from their checkpoints and retries failed
ones. A worker that dies is restarted by its nanny and its point resumed or redone; a lock per
point directory keeps two runs of one point from writing into it at once.
"""

from __future__ import annotations

import contextlib
import copy
import fcntl
import hashlib
import itertools
import json
import logging
import math
import os
import re
import socket
import threading
import time
import tomllib
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from granflow.config import CELL_MODELS, SECTIONS, Config, load_config
from granflow.errors import ConfigError, GranflowError

__all__ = [
    "NON_RESULT_SETTINGS",
    "Point",
    "Sweep",
    "config_hash",
    "finished_results",
    "load_sweep",
    "local_cluster",
    "merge_results",
    "point_lock",
    "run_point",
    "run_sweep",
]

#: Settings that do not change a run's results: left out of the point hash and of the check
#: that a finished point was run with its config (the same set ``run_config`` ignores on resume)
NON_RESULT_SETTINGS = ("run.progress",)
#: The files ``run_config(..., resume=True)`` continues a run from
RESUME_FILES = ("checkpoint.gfc",)  # granflow.runner.CHECKPOINT (not imported: no numba here)
#: Worker deaths a task may see before the embedded scheduler gives up on it (dask counts
#: every task on a dying worker as suspect; its default, 3, is soon reached by innocent ones)
ALLOWED_FAILURES = 10
#: Times a point whose futures died with KilledWorker is submitted again by the sweep itself
RESUBMITS = 2
#: Seconds a point's results.nc may stand finished while dask has not handed its task's
#: result back before the sweep reads the point from the file (dask can lose the message of a
#: task rerun after a worker died: the future then never completes); checked every
#: :data:`LOST_POLL` seconds, as is every pending future's state (a finished one that
#: ``as_completed`` has not yielded is taken then)
LOST_GRACE = 20.0
LOST_POLL = 1.0
#: Seconds between a waiting worker's looks at the kernel cache while another compiles, and
#: how long the cache must have gone unwritten (the compiling run is then past the kernels it
#: compiles in a burst) before the waiting ones go on without the lock: longer than the
#: compilation of the largest kernel, a flow's compiled loop (about 20 s here), during which
#: nothing is written
COMPILE_POLL = 2.0
COMPILE_QUIET = 45.0
#: dask settings of the embedded cluster, beyond its defaults. A point is one long,
#: single-threaded, CPU-bound task queued at the scheduler: there is nothing to steal, and
#: dask's statistical profiler (which samples every thread's stack a hundred times a second),
#: its event-loop watch (fifty times a second) and its memory and system monitors (ten and
#: two times a second) each wake a thread that takes the worker's core from its point, and
#: the scheduler's and nannies' from the points of all. Measured on an idle two-worker
#: cluster: 30 ms of processor time per second in each worker and 44 in the sweep's process
#: at dask's defaults, 4.5 and 12 with these (any one of the fast timers alone keeps the
#: event loops waking). The memory monitor still enforces the workers' memory limits, once
#: a second. See benchmarks/bench_sweep.py --timeline.
QUIET_CLUSTER: dict[str, Any] = {
    "distributed.scheduler.work-stealing": False,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}
#: Sweeps larger than this are refused (a typo in a grid multiplies quickly)
MAX_POINTS = 100_000
SWEEP_KEYS = ("base", "mode", "seeds", "vary")
_WRITTEN_KEYS = ("points",)  # written into DIR/sweep.toml for the reader, ignored on loading
_SECTION_NAMES = ("cell", *SECTIONS)
_HASH_CHARS = 12
_PREFIX_CHARS = 80
LOCK_NAME = ".lock"
LOG_NAME = "sweep.log"


# --------------------------------------------------------------------------------------------
# The sweep and its points


@dataclass(frozen=True)
class Point:
    """One run of a sweep.

    ``values`` maps each swept setting (``"run.seed"`` for ``seeds``) to its resolved value;
    ``position`` is the point's index along the sweep's dimensions; ``key`` the hash of its
    resolved config and ``name`` its directory name.
    """

    index: int
    position: tuple[int, ...]
    values: dict[str, Any]
    config: Config
    key: str
    name: str

    @property
    def label(self) -> str:
        """``cell.normal_stress = 0.001, run.seed = 2``: the point's swept values."""
        return ", ".join(f"{k} = {_fmt(v)}" for k, v in self.values.items())


@dataclass(frozen=True)
class Sweep:
    """A validated sweep (see :func:`load_sweep`)."""

    mode: str
    vary: dict[str, list[Any]]  # the resolved values of each swept setting, as listed
    seeds: list[int] | None
    points: tuple[Point, ...]
    source: Path | None = None

    @property
    def settings(self) -> list[str]:
        """The swept settings, ``run.seed`` last when ``seeds`` is given."""
        return [*self.vary, *(["run.seed"] if self.seeds is not None else [])]

    @property
    def shape(self) -> tuple[int, ...]:
        """Lengths of the sweep's dimensions (see :meth:`dims`)."""
        if self.mode == "grid":
            lengths = [len(v) for v in self.vary.values()]
        else:
            lengths = [len(next(iter(self.vary.values())))] if self.vary else []
        return (*lengths, *([len(self.seeds)] if self.seeds is not None else []))

    def dims(self, taken: Sequence[str] = ()) -> list[str]:
        """Dimension names: each swept setting's own name (``normal_stress``), or
        ``section_key`` where that is ambiguous or in ``taken``; ``point`` for zip; ``seed``."""
        names = _setting_names(list(self.vary), taken)
        seed = ["seed"] if self.seeds is not None else []
        if self.mode == "grid":
            return [*names.values(), *seed]
        return [*(["point"] if self.vary else []), *seed]

    def to_toml(self) -> str:
        """The resolved sweep: every point's config follows from it again (the [base] is the
        first point's resolved config, every default filled in), and the points are listed."""
        import tomli_w

        data: dict[str, Any] = {"mode": self.mode}
        if self.seeds is not None:
            data["seeds"] = list(self.seeds)
        data["vary"] = {k: list(v) for k, v in self.vary.items()}
        data["base"] = self.points[0].config.to_dict()
        data["points"] = [{"index": p.index, "dir": p.name, **p.values} for p in self.points]
        head = "# The resolved sweep (granflow sweep reads it back); points are for reference.\n"
        return head + tomli_w.dumps(data)


def load_sweep(source: str | os.PathLike | Mapping[str, Any] | Sweep, *, root=None) -> Sweep:
    """Read and validate a sweep from a TOML file or a dict with the same keys.

    ``base`` is a config file (relative to the sweep file, or to ``root`` / the working
    directory for a dict) or an inline table. Every point is built and validated here; a bad
    one raises :class:`ConfigError` with one line naming the point and the setting.
    """
    if isinstance(source, Sweep):
        return source
    path = None
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        if not path.is_file():
            what = "is a directory" if path.is_dir() else "does not exist"
            raise ConfigError(f"sweep file {path} {what}")
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: invalid TOML: {exc}") from None
        root = path.parent
    elif isinstance(source, Mapping):
        data = dict(source)
        root = Path.cwd() if root is None else Path(root)
    else:
        raise ConfigError(f"a sweep is a TOML path or a dict, not {type(source).__name__}")
    return _parse(data, root, path)


def _parse(data: dict[str, Any], root: Path, path: Path | None) -> Sweep:
    where = f"{path}" if path is not None else "sweep"
    unknown = [k for k in data if k not in SWEEP_KEYS and k not in _WRITTEN_KEYS]
    if unknown:
        raise ConfigError(
            f"{where}: unknown sweep setting {unknown[0]!r} (allowed: {', '.join(SWEEP_KEYS)})",
            key=unknown[0],
        )
    base = _base(data.get("base"), root, where)

    mode = data.get("mode", "grid")
    if mode not in ("grid", "zip"):
        raise ConfigError(f'{where}: mode = {_fmt(mode)} is not valid: must be "grid" or "zip"',
                          key="mode")  # fmt: skip

    seeds = data.get("seeds")
    if seeds is not None:
        if not isinstance(seeds, list) or not seeds:
            raise ConfigError(f"{where}: seeds = {_fmt(seeds)} must be a non-empty list of "
                              "integers (run.seed >= 0)", key="seeds")  # fmt: skip

    vary = _vary(data.get("vary", {}), base, where)
    if "run.seed" in vary and seeds is not None:
        raise ConfigError(f"{where}: give run.seed in [vary] or seeds, not both", key="run.seed")
    if not vary and seeds is None:
        raise ConfigError(f"{where}: nothing to vary: give [vary] settings or seeds", key="vary")
    if mode == "zip" and len({len(v) for v in vary.values()}) > 1:
        lengths = ", ".join(f"{k} has {len(v)}" for k, v in vary.items())
        raise ConfigError(f'{where}: mode = "zip" steps through the lists together, so they '
                          f"need the same length: {lengths}", key="vary")  # fmt: skip

    if mode == "grid":
        axes = [range(len(v)) for v in vary.values()]
        count = math.prod(len(v) for v in vary.values())
    else:
        n = len(next(iter(vary.values()))) if vary else 1
        axes = [range(n)] if vary else []
        count = n
    if seeds is not None:
        axes.append(range(len(seeds)))
        count *= len(seeds)
    if count > MAX_POINTS:
        raise ConfigError(f"{where}: {count} points is more than {MAX_POINTS}; split the sweep",
                          key="vary")  # fmt: skip

    keys = list(vary)
    points: list[Point] = []
    seen: dict[str, Point] = {}
    # the resolved values of each list, in its own order (1 and 1.0 both read as 1.0)
    resolved: dict[str, list[Any]] = {k: list(v) for k, v in vary.items()}
    for index, position in enumerate(itertools.product(*axes)):
        if mode == "grid":
            raw = {k: vary[k][j] for k, j in zip(keys, position, strict=False)}
        else:
            raw = {k: vary[k][position[0]] for k in keys}
        if seeds is not None:
            raw["run.seed"] = seeds[position[-1]]
        point = _point(index, tuple(position), raw, base, where)
        if point.key in seen:
            other = seen[point.key]
            raise ConfigError(
                f"{where}: points {other.index} ({other.label}) and {index} ({point.label}) "
                "are the same run (their resolved configs are equal); remove the duplicate",
                key=keys[0] if keys else "seeds",
            )
        seen[point.key] = point
        points.append(point)
        for axis, k in enumerate(keys):
            resolved[k][position[axis] if mode == "grid" else position[0]] = point.values[k]
    return Sweep(mode=mode, vary=resolved, seeds=list(seeds) if seeds is not None else None,
                 points=tuple(points), source=path)  # fmt: skip


def _base(base: Any, root: Path, where: str) -> dict[str, Any]:
    if base is None:
        raise ConfigError(f'{where}: missing setting base (a config file, base = "file.toml", '
                          "or an inline [base] table)", key="base")  # fmt: skip
    if isinstance(base, str):
        file = (root / base) if not Path(base).is_absolute() else Path(base)
        if not file.is_file():
            raise ConfigError(f"{where}: base config {file} does not exist", key="base")
        try:
            return tomllib.loads(file.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{where}: base config {file}: invalid TOML: {exc}") from None
    if isinstance(base, Mapping):
        return copy.deepcopy(dict(base))
    if isinstance(base, Config):
        return base.to_dict()
    raise ConfigError(f"{where}: base = {_fmt(base)} must be a config file name or a table",
                      key="base")  # fmt: skip


def _vary(vary: Any, base: Mapping[str, Any], where: str) -> dict[str, list[Any]]:
    """``[vary]`` as ``{"section.key": [values]}``; nested tables (TOML's bare dotted keys,
    ``cell.normal_stress = [...]``) are flattened."""
    if not isinstance(vary, Mapping):
        raise ConfigError(f"{where}: vary must be a table of settings, \"section.key\" = [values]",
                          key="vary")  # fmt: skip
    flat: dict[str, Any] = {}
    for name, value in vary.items():
        if isinstance(value, Mapping):
            for sub, v in value.items():
                flat[f"{name}.{sub}"] = v
        else:
            flat[name] = value
    out: dict[str, list[Any]] = {}
    for key, values in flat.items():
        _check_setting(key, base, where)
        if key in NON_RESULT_SETTINGS:
            raise ConfigError(f"{where}: [vary] {key} does not change the results: every point "
                              "would be the same run", key=key)  # fmt: skip
        if isinstance(values, Mapping):
            raise ConfigError(f"{where}: [vary] {key} must be a list of values", key=key)
        if not isinstance(values, list | tuple):
            raise ConfigError(f"{where}: [vary] {key} = {_fmt(values)} must be a list of values "
                              f"(for one value, set it in the base config)", key=key)  # fmt: skip
        if not values:
            raise ConfigError(f"{where}: [vary] {key} is an empty list: give at least one value",
                              key=key)  # fmt: skip
        for v in values:
            if v is None or isinstance(v, Mapping | list | tuple):
                raise ConfigError(f"{where}: [vary] {key}: {_fmt(v)} is not a single value",
                                  key=key)  # fmt: skip
        out[key] = [_scalar(v) for v in values]
    return out


def _check_setting(key: str, base: Mapping[str, Any], where: str) -> None:
    section, dot, name = key.partition(".")
    if not dot or not name or "." in name:
        raise ConfigError(f'{where}: [vary] "{key}" must name a setting as "section.key"',
                          key=key)  # fmt: skip
    if section not in _SECTION_NAMES:
        raise ConfigError(f"{where}: [vary] unknown setting {key} (allowed sections: "
                          f"{', '.join(_SECTION_NAMES)})", key=key)  # fmt: skip
    if section == "cell":
        cell = base.get("cell")
        kind = cell.get("kind") if isinstance(cell, Mapping) else None
        model = CELL_MODELS.get(kind.strip().lower()) if isinstance(kind, str) else None
        models = [model] if model is not None else list(CELL_MODELS.values())
        allowed = list(dict.fromkeys(f for m in models for f in m.model_fields))
    else:
        allowed = list(SECTIONS[section].model_fields)
    if name not in allowed:
        raise ConfigError(f"{where}: [vary] unknown setting {key} (allowed in [{section}]: "
                          f"{', '.join(allowed)})", key=key)  # fmt: skip


def _point(index, position, raw, base, where) -> Point:
    data = copy.deepcopy(base)
    for key, value in raw.items():
        section, _, name = key.partition(".")
        table = data.setdefault(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: base [{section}] is not a table", key=section)
        table[name] = value
    run = data.setdefault("run", {})
    if isinstance(run, dict):
        run["progress"] = False  # points run in workers: no bar
    label = ", ".join(f"{k} = {_fmt(v)}" for k, v in raw.items())
    try:
        config = load_config(data)
    except ConfigError as err:
        raise ConfigError(f"{where}: point {index} ({label}): {err}", key=err.key) from None
    flat = config.flat()
    values = {k: flat.get(k, raw[k]) for k in raw}
    key = config_hash(config)
    return Point(index=index, position=position, values=values, config=config, key=key,
                 name=_dir_name(values, key))  # fmt: skip


def config_hash(config: Config | Mapping[str, Any]) -> str:
    """Short hash of a resolved config: sha256 of its canonical JSON (sorted keys, each value
    in its field's own type, so ``1`` and ``1.0`` of a float setting, or the order of keys,
    cannot give one run two names), :data:`NON_RESULT_SETTINGS` left out."""
    config = load_config(config) if not isinstance(config, Config) else config
    data = config.to_dict()
    for dotted in NON_RESULT_SETTINGS:
        section, _, name = dotted.partition(".")
        data.get(section, {}).pop(name, None)
    text = json.dumps(_canonical(data), sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:_HASH_CHARS]


def _canonical(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, float):
        return 0.0 if value == 0.0 else value  # -0.0 and 0.0 are one setting
    return value


def _dir_name(values: Mapping[str, Any], key: str) -> str:
    parts = []
    for dotted, value in values.items():
        text = _fmt(value).strip('"')
        parts.append(f"{dotted.partition('.')[2]}={re.sub(r'[^A-Za-z0-9.+-]', '-', text)}")
    prefix = "_".join(parts)[:_PREFIX_CHARS].rstrip("_")
    return f"{prefix}-{key}" if prefix else key


def _setting_names(keys: Sequence[str], taken: Sequence[str] = ()) -> dict[str, str]:
    """Each setting's short name (``normal_stress``), or ``cell_normal_stress`` where two
    settings share one or it is already taken; ``run.seed`` is ``seed``."""
    short = [k.partition(".")[2] for k in keys]
    out = {}
    for k, s in zip(keys, short, strict=True):
        name = s if short.count(s) == 1 and s not in taken and s != "point" else k.replace(".", "_")
        if name in taken:
            name = "sweep_" + k.replace(".", "_")
        out[k] = name
    return out


def _scalar(value: Any) -> Any:
    item = getattr(value, "item", None)
    return item() if item is not None and getattr(value, "shape", None) == () else value


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "inf" if value == math.inf else "-inf" if value == -math.inf else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    if isinstance(err, GranflowError):
        return text or type(err).__name__
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


# --------------------------------------------------------------------------------------------
# One point: its lock, its finished check, its run (in a worker)


@contextlib.contextmanager
def point_lock(point_dir: str | os.PathLike, poll: float = 0.5) -> Iterator[None]:
    """Hold the point directory's lock (``.lock``) for the block; waits while another process
    holds it. The lock is the kernel's ``flock`` on the file, released when its holder exits or
    dies (even by SIGKILL), so a killed run never leaves a stale lock behind; the file stays and
    records who last held it."""
    path = Path(point_dir) / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                time.sleep(poll)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {socket.gethostname()} {time.time():.3f}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def _recorded(value: Any) -> Any:
    value = _scalar(value)
    return int(value) if isinstance(value, bool) else value


def finished_results(point_dir: str | os.PathLike, config: Config):
    """The point's results (an xarray Dataset) if it finished with ``config``, else None.

    Finished means: ``results.nc`` reads completely and the config recorded in it (its
    ``config.*`` attributes) equals ``config``, :data:`NON_RESULT_SETTINGS` aside. A missing,
    truncated, corrupted or foreign file gives None.
    """
    from granflow.io import read_netcdf

    path = Path(point_dir) / "results.nc"
    if not path.is_file():
        return None
    try:
        ds = read_netcdf(path)
    except Exception:  # whatever a damaged file makes h5py raise
        return None
    skip = {f"config.{k}" for k in NON_RESULT_SETTINGS}
    want = {f"config.{k}": _recorded(v) for k, v in config.flat().items()}
    got = {k: _recorded(v) for k, v in ds.attrs.items() if k.startswith("config.")}
    for k in skip:
        want.pop(k, None)
        got.pop(k, None)
    return ds if got == want else None


def _checkpoint_exists(point_dir: Path) -> bool:
    return any((point_dir / name).is_file() for name in RESUME_FILES)


def _announce(topic: str | None, index: int, state: str) -> None:
    """Tell the client a point started (for the progress bar); nothing outside a worker."""
    if topic is None:
        return
    try:
        from distributed import get_worker

        get_worker().log_event(topic, {"point": index, "state": state})
    except Exception:  # not in a worker, or the scheduler is away: the bar is only a bar
        pass


@contextlib.contextmanager
def _compiling_alone(topic: str | None, index: int) -> Iterator[None]:
    """While the kernels are not compiled yet, one worker of the cluster at a time runs (and
    so compiles them into the shared cache); the others wait until the cache holds them, then
    load them."""
    from granflow._jit import JIT_DISABLED, kernels_cached

    if JIT_DISABLED or kernels_cached():
        yield
        return
    try:
        from distributed import Lock, get_worker

        get_worker()
        lock = Lock("granflow-compile-kernels")
    except (ImportError, ValueError):  # not in a worker
        yield
        return
    _announce(topic, index, "compiling")
    # the holder keeps the lock for its whole run, but its kernels are cached within a
    # minute or two: the others look at the cache while they wait, so none waits for a long
    # run to end (a kernel it compiles later, they compile too), nor on a dead holder's lock
    held = False
    while not held and not (kernels_cached() and _cache_quiet(COMPILE_QUIET)):
        held = lock.acquire(timeout=COMPILE_POLL)
    if held and kernels_cached():  # compiled by the worker that held the lock before
        _release(lock)
        held = False
    try:
        yield
    finally:
        if held:
            _release(lock)


def _cache_quiet(seconds: float) -> bool:
    """Has no file of the kernel cache been written for ``seconds``?"""
    from granflow._jit import KERNEL_CACHE

    newest = 0.0
    for path in KERNEL_CACHE.rglob("*"):
        with contextlib.suppress(OSError):
            newest = max(newest, path.stat().st_mtime)
    return time.time() - newest >= seconds


def _release(lock) -> None:
    with contextlib.suppress(Exception):  # its lease lapsed, or the scheduler is away
        lock.release()


def _log_line(point_dir: Path, text: str) -> None:
    """Append a line to the point's sweep.log (a log, so appended, not replaced)."""
    with open(point_dir / LOG_NAME, "a", encoding="utf-8") as fh:
        fh.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {text}\n")


def run_point(config: Mapping[str, Any], point_dir: str, index: int = 0,
              topic: str | None = None) -> dict[str, Any]:  # fmt: skip
    """Run one point into ``point_dir`` (the task a worker runs; a plain function, so it
    pickles). Under the point's lock: skip it if finished, resume it if it has a checkpoint,
    run it otherwise. Its own failure is returned, not raised: ``{"status": "failed",
    "error": ...}``; else ``"done"`` or ``"skipped"``, with ``resumed``, ``seconds`` and its
    ``results`` (the Dataset in results.nc)."""
    from granflow import sweep_worker

    sweep_worker.POINT_STARTED.set()  # the worker's warm-up leaves the kernels to the point
    from granflow.io import netcdf_attrs
    from granflow.runner import run_config

    t0 = time.perf_counter()
    out = Path(point_dir)
    out.mkdir(parents=True, exist_ok=True)
    with point_lock(out):
        _announce(topic, index, "start")
        cfg = load_config(config)
        ds = finished_results(out, cfg)
        if ds is not None:
            return {"status": "skipped", "resumed": False, "seconds": 0.0, "error": None,
                    "results": ds}  # fmt: skip
        # temporary files of atomic writes cut short by a run that died (none can be in
        # progress: the lock is held)
        for stale in out.glob(".*.tmp"):
            with contextlib.suppress(OSError):
                stale.unlink()
        resume = _checkpoint_exists(out)
        host = f"{socket.gethostname()} pid {os.getpid()}"
        _log_line(out, f"{'resumed' if resume else 'started'} on {host}")
        status, error, ds = "done", None, None
        try:
            with _compiling_alone(topic, index):
                ds = run_config(cfg, out, resume=resume, progress=None,
                                log=lambda message: _log_line(out, f"    {message}"))  # fmt: skip
        except Exception as err:  # the point's own failure: recorded, the sweep goes on
            status, error = "failed", _one_line(err)
        seconds = time.perf_counter() - t0
        _log_line(out, f"{status} after {seconds:.2f} s" + (f": {error}" if error else ""))
    if ds is not None:
        # the attributes as results.nc holds them (the sweep merges the two kinds alike)
        ds.attrs = netcdf_attrs(ds.attrs)
        for var in ds.variables.values():
            var.attrs = netcdf_attrs(var.attrs)
    return {"status": status, "resumed": resume, "seconds": seconds, "error": error,
            "results": ds}  # fmt: skip


# --------------------------------------------------------------------------------------------
# Execution on dask.distributed


def _distributed():
    try:
        import distributed
    except ImportError:
        raise GranflowError(
            "sweeps need dask.distributed, which is not installed: pip install 'granflow[sweep]'"
        ) from None
    return distributed


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def local_cluster(workers: int | None = None, dashboard: bool = False):
    """The embedded cluster: ``workers`` (default: one per core) single-threaded worker
    processes, each with a nanny that restarts it if it dies; the scheduler, workers and
    nannies listen on 127.0.0.1 only; the dashboard is off unless asked for (then on
    127.0.0.1 too). The workers share the compiled-kernel cache (``GRANFLOW_CACHE_DIR``), warm
    up while the cluster starts (:mod:`granflow.sweep_worker`), and run with dask's
    :data:`QUIET_CLUSTER` settings."""
    distributed = _distributed()
    import dask

    n = _cores() if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"--workers = {n!r} is out of range: must be an integer >= 1",
                          key="workers")  # fmt: skip
    if dashboard:
        import importlib.util

        if importlib.util.find_spec("bokeh") is None:
            raise GranflowError("--dashboard needs the bokeh package, which is not installed "
                                "(pip install 'bokeh>=3.1')")  # fmt: skip
    # the workers inherit this process's environment; these are passed on explicitly, so
    # that every worker uses the same kernel cache (granflow._jit reads it) and JIT mode
    env = {}
    for name in ("GRANFLOW_CACHE_DIR", "XDG_CACHE_HOME", "GRANFLOW_DISABLE_JIT",
                 "NUMBA_DISABLE_JIT"):  # fmt: skip
        if name in os.environ:
            env[name] = os.environ[name]
    # one thread per worker, and one worker per core: no thread pool of numba's beside it
    # (dask's nanny sets the BLAS and OpenMP ones to one thread)
    env.setdefault("NUMBA_NUM_THREADS", "1")
    settings: dict[str, Any] = {
        "distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
        # one task per single-threaded worker: the others wait at the scheduler, so a dying
        # worker takes only the point it was running with it
        "distributed.scheduler.worker-saturation": 1.0,
        **QUIET_CLUSTER,
    }
    if not dashboard:
        # dask's scheduler always runs an HTTP server; without the dashboard it serves only
        # its health check, on a free port of 127.0.0.1 (not 8787, which others may use)
        settings["distributed.scheduler.http.routes"] = ["distributed.http.health"]
        settings["distributed.worker.http.routes"] = ["distributed.http.health"]
    with dask.config.set(settings):
        return distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:8787" if dashboard else "127.0.0.1:0",
            scheduler_kwargs={"dashboard": dashboard},
            worker_dashboard_address=None,
            silence_logs=logging.ERROR,
            env=env,
            # each worker imports the runner and loads the kernels while the cluster starts
            preload=["granflow.sweep_worker"],
        )


@contextlib.contextmanager
def _connect(client, scheduler, workers, dashboard, log, closing: list) -> Iterator[Any]:
    """A client: the one given, one of the scheduler at ``scheduler``, or one of a new
    embedded cluster. The embedded cluster and its client are closed in a thread appended to
    ``closing`` (that takes a few tenths of a second; the results are merged meanwhile)."""
    if client is not None:
        yield client
        return
    distributed = _distributed()
    if scheduler is not None:
        try:
            c = distributed.Client(scheduler, timeout="20s")
        except Exception as err:  # refused, timed out, a TLS scheduler without credentials...
            raise GranflowError(f"--scheduler {scheduler}: cannot connect: {_one_line(err)}"
                                ) from None  # fmt: skip
        try:
            yield c
        finally:
            c.close()
        return
    cluster = local_cluster(workers, dashboard)
    c = None
    try:
        c = distributed.Client(cluster)
        if dashboard and log is not None:
            log(f"dashboard: {cluster.dashboard_link}")
        yield c
    finally:
        closer = threading.Thread(target=_close, args=(c, cluster), name="granflow-cluster-close")
        closer.start()
        closing.append(closer)


def _close(client, cluster) -> None:
    """Close the embedded cluster's client, then the cluster (in a thread: the results are
    merged meanwhile)."""
    try:
        if client is not None:
            client.close()
    finally:
        cluster.close()


class _Tally:
    """Points done / running / failed, updated from the result loop and from worker events."""

    def __init__(self, total: int, bar=None):
        self.total = total
        self.done = 0
        self.failed = 0
        self.running: set[int] = set()
        self.closed: set[int] = set()  # a late "started" event must not count these again
        self.lock = threading.Lock()
        self.bar = bar
        self.task = None
        if bar is not None:
            self.task = bar.add_task("sweep", total=total, running=0, failed=0)

    def started(self, index: int) -> None:
        with self.lock:
            if index not in self.closed:
                self.running.add(index)
                self._show()

    def finished(self, index: int, ok: bool) -> None:
        with self.lock:
            self.running.discard(index)
            self.closed.add(index)
            self.done += 1
            self.failed += not ok
            self._show()

    def _show(self) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=self.done, running=len(self.running),
                            failed=self.failed)  # fmt: skip


def _progress_bar(console):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("points, {task.fields[running]} running, {task.fields[failed]} failed"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
        # points take seconds to hours: twice a second is plenty, and every refresh takes
        # the parent's thread a millisecond from a core the workers share
        refresh_per_second=2,
    )


class _Warm:
    """The imports and first uses of xarray, h5netcdf and h5py that merging and writing
    sweep.nc would otherwise pay for after the last point (about a second of the
    parent's time), done in a thread once a core is idle; :meth:`join` before the merge."""

    def __init__(self):
        self.thread: threading.Thread | None = None

    def start(self) -> None:
        if self.thread is None:
            self.thread = threading.Thread(target=self._run, name="granflow-merge-warm",
                                           daemon=True)  # fmt: skip
            self.thread.start()

    @staticmethod
    def _run() -> None:
        with contextlib.suppress(Exception):  # a warm-up only: the merge imports them anyway
            from granflow.sweep_worker import warm_xarray

            warm_xarray()

    def join(self) -> None:
        if self.thread is not None:
            self.thread.join()


def _execute(
    client,
    sweep: Sweep,
    todo: list[Point],
    outdir: Path,
    tally: _Tally,
    log: Callable[[str], None],
    merge_warm: _Warm,
) -> dict[int, dict[str, Any]]:
    """Run ``todo`` on ``client``; every point's outcome by index. ``merge_warm`` is started
    once fewer points remain unfinished than the cluster has threads."""
    distributed = _distributed()
    token = uuid.uuid4().hex[:8]
    topic = f"granflow-sweep-{token}"
    said: set[str] = set()

    def on_event(event) -> None:
        msg = event[1]
        if msg.get("state") == "start":
            tally.started(int(msg["point"]))
        elif msg.get("state") == "compiling" and "compiling" not in said:
            said.add("compiling")
            log("compiling kernels, once, on one worker (about a minute; the others wait, "
                "then load them)")  # fmt: skip

    try:
        client.subscribe_topic(topic, on_event)
    except Exception:  # older schedulers: the bar then counts no running points
        topic = None

    def submit(p: Point, attempt: int):
        return client.submit(run_point, p.config.to_dict(), str(outdir / p.name), p.index,
                             topic, key=f"granflow-point-{p.index}-{p.key}-{token}-{attempt}",
                             pure=False, retries=0)  # fmt: skip

    outcome: dict[int, dict[str, Any]] = {}
    started = time.time()  # results.nc written from now on come from this sweep's runs
    attempts = {p.index: 0 for p in todo}
    pending: dict[Any, Point] = {}
    try:
        slots = max(1, sum(client.nthreads().values()))
    except Exception:  # the scheduler is away: the merge is prepared when the points end
        slots = 0
    try:
        for p in todo:
            pending[submit(p, 0)] = p
        if len(pending) < slots:
            merge_warm.start()  # a core has no point to run
        done_iter = distributed.as_completed(list(pending))
        last_check = time.monotonic()
        # until every point has its outcome (not until as_completed is empty: after a worker
        # died, it was seen to hold a future that had finished and never yield it)
        while pending:
            ready = done_iter.next_batch(block=False)
            if not ready and time.monotonic() - last_check >= LOST_POLL:
                last_check = time.monotonic()
                ready = [future for future in pending if future.done()]
                for future, p, result in _lost(pending, outdir, started):
                    log(f"point {p.index}: dask did not hand back its result; read from "
                        f"{outdir / p.name / 'results.nc'}")  # fmt: skip
                    pending.pop(future)
                    future.cancel()
                    if len(pending) < slots:
                        merge_warm.start()
                    outcome[p.index] = result
                    tally.finished(p.index, True)
            if not ready:
                time.sleep(0.05)
                continue
            for future in ready:
                if future not in pending:  # a lost point's future, cancelled once read
                    continue
                p = pending.pop(future)
                if len(pending) < slots:
                    merge_warm.start()  # a core has no point left to run
                try:
                    result = future.result()
                except distributed.KilledWorker as err:
                    attempts[p.index] += 1
                    if attempts[p.index] <= RESUBMITS:
                        log(f"point {p.index}: its worker died; submitting it again")
                        again = submit(p, attempts[p.index])
                        pending[again] = p
                        done_iter.add(again)
                        continue
                    result = {"status": "failed", "error": "its worker died every time it ran "
                              f"(out of memory? crashed?): {_one_line(err)}"}  # fmt: skip
                except (KeyboardInterrupt, SystemExit):
                    raise
                except BaseException as err:  # lost by the scheduler (cancelled, ...)
                    result = {"status": "failed", "error": f"lost by dask: {_one_line(err)}"}
                future.release()
                outcome[p.index] = result
                ok = result["status"] != "failed"
                tally.finished(p.index, ok)
                if tally.bar is None and result["status"] != "skipped":
                    word = "failed" if not ok else result["status"]
                    extra_text = f": {result['error']}" if not ok else ""
                    log(f"point {p.index} ({p.label}) {word} "
                        f"[{tally.done}/{tally.total}]{extra_text}")  # fmt: skip
    finally:
        if pending:
            client.cancel(list(pending))
        if topic is not None:
            with contextlib.suppress(Exception):
                client.unsubscribe_topic(topic)
    return outcome


def _lost(pending: Mapping[Any, Point], outdir: Path, since: float):
    """The pending points whose results.nc, written since ``since`` (by this sweep's runs:
    a point finished before is left to its task, which skips it), has stood finished for
    :data:`LOST_GRACE` seconds (and is readable, for this point's config) while their future
    has not completed: each as ``(future, point, outcome)``, the outcome read from the file."""
    found = []
    now = time.time()
    for future, p in pending.items():
        path = outdir / p.name / "results.nc"
        try:
            written = path.stat().st_mtime
        except OSError:
            continue
        if written < since or now - written < LOST_GRACE or future.done():
            continue
        ds = finished_results(outdir / p.name, p.config)
        if ds is not None:
            found.append((future, p, {"status": "done", "resumed": False, "seconds": None,
                                      "error": None, "results": ds}))  # fmt: skip
    return found


def run_sweep(
    sweep: str | os.PathLike | Mapping[str, Any] | Sweep,
    outdir: str | os.PathLike,
    client=None,
    workers: int | None = None,
    progress: bool = False,
    *,
    scheduler: str | None = None,
    dashboard: bool = False,
    log: Callable[[str], None] | None = None,
    console=None,
):
    """Run a sweep into ``outdir`` and return the merged Dataset (also written to
    ``outdir/sweep.nc``).

    ``sweep`` is a sweep file, a dict with its keys or a :class:`Sweep`. The points run on
    ``client`` (an existing ``dask.distributed.Client``) if given, else on the scheduler at
    ``scheduler``, else on an embedded :func:`local_cluster` of ``workers`` processes. Finished
    points are skipped, unfinished ones resumed, failed ones retried. ``progress`` shows a bar
    (rich, on ``console`` or stderr); ``log`` receives one-line messages.

    The Dataset has a ``failed`` flag and an ``error`` message per point (NaN values where a
    point failed); ``attrs["failed"]`` counts them.
    """
    from granflow.io import write_text

    sw = load_sweep(sweep)
    log = log or (lambda message: None)
    if client is not None and (scheduler is not None or workers is not None):
        raise GranflowError("give a client, or a scheduler address, or a worker count, not more")
    if scheduler is not None and workers is not None:
        raise GranflowError("--workers is for the embedded cluster; it cannot be combined with "
                            "--scheduler (start the workers there)")  # fmt: skip
    if dashboard and (client is not None or scheduler is not None):
        raise GranflowError("--dashboard is for the embedded cluster; a running scheduler "
                            "serves its own (dask scheduler --dashboard-address)")  # fmt: skip
    out = Path(outdir).resolve()
    if out.exists() and not out.is_dir():
        raise GranflowError(f"output {out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "sweep.toml", sw.to_toml())

    # every point goes to the workers, which skip finished ones after reading their results
    # (in parallel, under each point's lock), resume or run the others
    with_results = sum((out / p.name / "results.nc").is_file() for p in sw.points)
    resumable = sum(_checkpoint_exists(out / p.name) for p in sw.points)
    if with_results or resumable:
        log(f"{len(sw.points)} points in {out}: {with_results} with results from before "
            f"(checked as they are read), {resumable} with checkpoints")  # fmt: skip
    bar = None
    if progress:
        from rich.console import Console

        bar = _progress_bar(console or Console(stderr=True))
    tally = _Tally(len(sw.points), bar)
    closing: list[threading.Thread] = []
    merge_warm = _Warm()
    try:
        with contextlib.ExitStack() as stack:
            if bar is not None:
                stack.enter_context(bar)
            cl = stack.enter_context(_connect(client, scheduler, workers, dashboard, log,
                                              closing))  # fmt: skip
            outcome = _execute(cl, sw, list(sw.points), out, tally, log, merge_warm)
        merge_warm.join()
        return _finish(sw, outcome, out)
    finally:
        for thread in closing:
            thread.join()


def _finish(sw: Sweep, outcome: Mapping[int, Mapping[str, Any]], out: Path):
    """Merge the outcomes into DIR/sweep.nc; the merged Dataset."""
    from granflow.io import write_netcdf

    results: dict[int, Any] = {}
    errors: dict[int, str] = {}
    seconds: dict[int, float] = {}
    counts = {"skipped": 0, "ran": 0, "resumed": 0}
    for p in sw.points:
        res = outcome.get(p.index, {"status": "failed", "error": "not run"})
        if res.get("seconds") is not None:
            seconds[p.index] = float(res["seconds"])
        if res["status"] == "failed":
            errors[p.index] = res["error"]
            continue
        counts["ran"] += res["status"] == "done"
        counts["resumed"] += bool(res.get("resumed"))
        counts["skipped"] += res["status"] == "skipped"
        results[p.index] = res["results"]
    merged = merge_results(sw, results, errors, seconds)
    merged.attrs.update({f"points_{k}": v for k, v in counts.items()})
    write_netcdf(merged, out / "sweep.nc")
    return merged


# --------------------------------------------------------------------------------------------
# Merging


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def merge_results(sweep: Sweep, results: Mapping[int, Any], errors: Mapping[int, str],
                  seconds: Mapping[int, float] | None = None):  # fmt: skip
    """One Dataset of every point: each finished point's scalar variables, and its profile
    (and other array) variables where their shapes agree across points, along the sweep's
    dimensions (grid: one per swept setting; zip: ``point``; ``seed`` for seeds). A result
    coordinate that differs between points (``y``, which scales with each point's gap) is
    kept per point, and its dimension indexed by a coordinate that agrees (``y_over_H``).
    Failed points hold NaN, ``failed = 1`` and their ``error``; ``seconds`` (by point index)
    are the wall times of the points' tasks."""
    import xarray as xr

    shape = sweep.shape
    done = [results[i] for i in sorted(results)]
    pos = {p.index: p.position for p in sweep.points}
    coords: dict[str, Any] = {}
    data: dict[str, Any] = {}
    names_taken: set[str] = set()
    dim_map: dict[str, str] = {}
    if done:
        # plain Variables (a Dataset builds a DataArray on every lookup). A variable that only
        # some points have (a chute that was not averaged has no averages) is taken from
        # those, NaN at the others: each name's reference is the first point that has it
        tables = [ds.variables for ds in done]
        rv: dict[str, Any] = {}
        for t in tables:
            for name, var in t.items():
                rv.setdefault(name, var)
        coord_names = list(dict.fromkeys(c for ds in done for c in ds.coords))
        lengths: dict[str, set[int]] = {}
        for ds in done:
            for d, n in ds.sizes.items():
                lengths.setdefault(d, set()).add(n)
        sizes = {d: next(iter(ns)) for d, ns in lengths.items() if len(ns) == 1}

        def agree(name: str, dims: tuple[str, ...]) -> bool:
            return all(t[name].dims == dims and _same(t[name].values, rv[name].values)
                       for t in tables if name in t)  # fmt: skip

        # result dimensions: keep an index coordinate that agrees across points; else index
        # the dimension by a 1-D coordinate that does; else leave it without one
        index_names: set[str] = set()
        renamed: dict[str, str] = {}
        for d in sizes:
            if d in rv and agree(d, (d,)):
                index_names.add(d)
                continue
            for c in coord_names:
                if c not in lengths and rv[c].dims == (d,) and agree(c, (d,)):
                    dim_map[d] = c
                    index_names.add(c)
                    break
            if d in rv and d not in dim_map:
                renamed[d] = f"{d}_value"  # a coordinate of that name cannot vary per point
        for d in sizes:
            new = dim_map.get(d, d)
            source = dim_map.get(d) or (d if d in index_names else None)
            if source is not None:
                coords[new] = ((new,), rv[source].values, dict(rv[source].attrs))
        for name, var in rv.items():
            if name in index_names or any(dim not in sizes for dim in var.dims):
                continue
            if var.dtype.kind not in "biuf":
                continue
            if not all(t[name].dims == var.dims and t[name].shape == var.shape
                       for t in tables if name in t):  # fmt: skip
                continue
            new_dims = tuple(dim_map.get(d, d) for d in var.dims)
            out_name = renamed.get(name, name)
            is_coord = name in coord_names
            if is_coord and agree(name, var.dims):
                coords[out_name] = (new_dims, var.values, dict(var.attrs))
                continue
            stacked = _stack(sweep, results, pos, shape, name, var)
            (coords if is_coord else data)[out_name] = (new_dims, stacked, dict(var.attrs))
        names_taken = set(coords) | set(data) | set(sizes) | set(dim_map.values())

    pdims = sweep.dims(taken=sorted(names_taken))
    setting_names = _setting_names(list(sweep.vary), sorted(names_taken))
    out_coords: dict[str, Any] = {}
    if sweep.mode == "grid":
        for k, name in setting_names.items():
            out_coords[name] = ((name,), np.asarray(sweep.vary[k]), _setting_attrs(k))
    else:
        out_coords["point"] = (("point",), np.arange(shape[0]), {"long_name": "sweep point"})
        for k, name in setting_names.items():
            out_coords[name] = (("point",), np.asarray(sweep.vary[k]), _setting_attrs(k))
    if sweep.seeds is not None:
        out_coords["seed"] = (("seed",), np.asarray(sweep.seeds), _setting_attrs("run.seed"))
    for name, (dims, values, attrs) in coords.items():
        if np.ndim(values) > len(dims):
            dims = (*pdims, *dims)
        out_coords[name] = (dims, values, attrs)
    variables = {name: ((*pdims, *dims), values, attrs)
                 for name, (dims, values, attrs) in data.items()}  # fmt: skip

    failed = np.zeros(shape, dtype=np.int8)
    error = np.full(shape, "", dtype=object)
    point_dir = np.full(shape, "", dtype=object)
    run_seconds = np.full(shape, np.nan)
    task_seconds = np.full(shape, np.nan)
    lines = []
    for p in sweep.points:
        point_dir[p.position] = p.name
        if seconds is not None and p.index in seconds:
            task_seconds[p.position] = seconds[p.index]
        if p.index in results:
            run_seconds[p.position] = float(results[p.index].attrs.get("run_seconds", np.nan))
        else:
            failed[p.position] = 1
            error[p.position] = errors.get(p.index, "not run")
            lines.append(f"point {p.index} ({p.label}): {error[p.position]}")
    variables["failed"] = (pdims, failed, {"long_name": "1 if the point failed (its values "
                                           "are NaN)", "units": "1"})  # fmt: skip
    variables["error"] = (pdims, error.astype(str), {"long_name": "why the point failed"})
    variables["point_dir"] = (pdims, point_dir.astype(str),
                              {"long_name": "the point's directory, beside sweep.nc"})  # fmt: skip
    variables["run_seconds"] = (
        pdims,
        run_seconds,
        {"long_name": "simulation time of the point (its run_seconds)", "units": "s"},
    )
    variables["task_seconds"] = (
        pdims,
        task_seconds,
        {"long_name": "wall time of the point's task in its worker", "units": "s"},
    )

    attrs: dict[str, Any] = {
        "title": "granflow sweep",
        "mode": sweep.mode,
        "settings": list(sweep.settings),
        "points": len(sweep.points),
        "failed": int(failed.sum()),
        "errors": "\n".join(lines),
    }
    flats = [p.config.flat() for p in sweep.points]
    for k, v in flats[0].items():
        if (
            k not in sweep.settings
            and k not in NON_RESULT_SETTINGS
            and all(f.get(k) == v for f in flats)
        ):
            attrs[f"config.{k}"] = v
    if done:
        for k, v in done[0].attrs.items():
            if k.startswith("config.") or k in ("run_seconds", "title") or k in attrs:
                continue
            if all(k in ds.attrs and _same(np.asarray(ds.attrs[k]), np.asarray(v)) for ds in done):
                attrs[k] = v
    # coordinates first: h5netcdf writes a dimension's coordinate before the variables along
    # it, rather than a placeholder it replaces afterwards (a tenth of writing sweep.nc)
    merged = xr.Dataset(coords=out_coords, attrs=attrs)
    return merged.assign(variables)


def _stack(sweep, results, pos, shape, name, var) -> np.ndarray:
    """``name`` of every point along the sweep's dimensions; NaN at a point that failed or
    has no such variable."""
    complete = len(results) == len(sweep.points) and all(
        name in ds.variables for ds in results.values()
    )
    dtype = var.dtype if complete else np.result_type(var.dtype, np.float64)
    if dtype.kind == "b" and not complete:
        dtype = np.dtype(np.float64)
    fill = 0 if complete else np.nan
    arr = np.full((*shape, *var.shape), fill, dtype=dtype)
    for index, ds in results.items():
        if name in ds.variables:
            arr[pos[index]] = ds.variables[name].values
    return arr


def _setting_attrs(key: str) -> dict[str, str]:
    return {"long_name": key, "setting": key}
