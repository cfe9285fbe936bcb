"""Speed of the engine: collisions per second, memory per disk and the event calendar.

The standard cases are elastic smooth disks (``e = 1``, ``b = -1``) and fully rough inelastic
disks (``e = 0.8``, ``b = 0``, ``mu = inf``) in the fully periodic box at solid fractions
``nu = 0.3, 0.5, 0.7`` and ``N = 10^3 .. 10^6``, on one core.

How each ``(N, nu)`` is timed:

1. one random start (:meth:`Simulation.box`, same seed for both cases); its wall time is the
   *setup* time (random positions, Morton sort, cell lists, first prediction of every event);
2. an elastic warm-up (at least 3 collisions per particle, longer for small N), whose first
   collision per particle also estimates the rate used to size the windows below;
3. the elastic smooth window: one run of about ``seconds`` of wall time;
4. the rough ``e = 0.8`` case from that elastic state: a freely cooling inelastic gas clusters
   within a few hundred collisions per particle, so it is timed in short windows of 5-10
   collisions per particle, each restarted from a snapshot of the same elastic state, until
   about ``seconds`` of wall time have been timed. The gas stays near-uniform throughout.

Only :meth:`Simulation.run` is inside ``time.perf_counter``; collisions are the change of the
disk-disk collision counter ``counts[C_PAIR]`` (wall-free box: there are no other collisions).
The first call of the compiled loop (loading or compiling it) happens on a tiny system before
any timing.

Memory per disk is the sum of ``nbytes`` over every array of the engine state plus the disk ids
and collision counts, divided by N (the cell heads, about ``pi / (4 nu)`` cells a disk, are
included).

:func:`calendar_benchmark` times the event calendars alone. The complete binary tree (the
reference) through :func:`granflow.calendar.calendar_update`, for two access patterns:
``random`` (a random disk gets a random new key: the walk up the tree usually stops after a
level or two) and ``hold`` (the earliest disk is re-filed later, as after every event of the
engine: the walk goes all the way to the root, ``log2(2N)`` levels). The engine's bucket queue
for ``hold`` (pop the earliest, re-file it later), along the engine's own path: the near list
and the inbox written out, ``queue_top`` at each bucket change (from
:data:`granflow.engine.PREFETCH_MIN_N` disks on, ``queue_advance`` while a few events are left,
as the engine does).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from granflow import engine as eg
from granflow._jit import njit
from granflow.calendar import (
    Q_NEAR_T,
    QF_WIDTH,
    QI_CUR,
    QI_INBOX,
    QI_NEAR,
    calendar_build,
    calendar_update,
    new_calendar,
    new_queue,
    queue_advance,
    queue_push,
    queue_rebuild,
    queue_top,
)
from granflow.config import Material
from granflow.simulation import Simulation

__all__ = [
    "CASES",
    "FRACTIONS",
    "FULL_SIZES",
    "QUICK_SIZES",
    "calendar_benchmark",
    "count_cases",
    "format_calendar_table",
    "format_table",
    "main",
    "memory_per_disk",
    "rich_calendar_table",
    "rich_table",
    "run_benchmarks",
]

FULL_SIZES = (1_000, 10_000, 100_000, 1_000_000)
QUICK_SIZES = (1_000, 10_000, 100_000)
FRACTIONS = (0.3, 0.5, 0.7)
CALENDAR_SIZES = (1_000, 10_000, 100_000, 1_000_000)

#: name, normal restitution e, tangential restitution b
CASES = (("elastic smooth", 1.0, -1.0), ("rough e=0.8", 0.8, 0.0))

FULL_SECONDS = 3.0  # timed wall time per case
QUICK_SECONDS = 0.5
WARMUP_MIN = 3.0  # collisions per particle, the first of which is the rate probe
WARMUP_MAX = 50.0
INELASTIC_WINDOW = (5.0, 10.0)  # collisions per particle per timed inelastic window
MEMORY_TARGET = 200.0  # bytes per disk
CALENDAR_UPDATES = 2_000_000
CALENDAR_PATTERNS = ("random", "hold")
CALENDAR_VARIANTS = ("calendar_update", "bucket_queue")

Progress = Callable[[dict], object]


# ---------------------------------------------------------------------------------- engine
def memory_per_disk(sim: Simulation) -> float:
    """Bytes a disk of ``sim`` costs: every engine state array plus the ids, over N."""
    total = sim.memory_bytes()
    return total / sim.n


def count_cases(quick: bool = False, sizes=None, fractions=None) -> int:
    """How many records :func:`run_benchmarks` returns for these arguments (for progress bars)."""
    sizes, fractions = _plan(quick, sizes, fractions)
    return len(sizes) * len(fractions) * len(CASES)


def _plan(quick, sizes, fractions):
    if sizes is None:
        sizes = QUICK_SIZES if quick else FULL_SIZES
    if fractions is None:
        fractions = FRACTIONS
    return [int(n) for n in sizes], [float(nu) for nu in fractions]


def _elastic_material() -> Material:
    return Material(restitution=CASES[0][1], tangential_restitution=CASES[0][2])


def _compile_engine() -> float:
    """Load (or compile) the engine on a tiny system; returns the wall time it took."""
    t0 = time.perf_counter()
    sim = Simulation.box(64, 0.3, material=_elastic_material(), seed=1)
    sim.run(collisions=2.0, chunk=1.0)
    return time.perf_counter() - t0


class _Window:
    """Accumulates timed runs of one case."""

    def __init__(self, sim: Simulation):
        self.sim = sim
        self.seconds = 0.0
        self.collisions = 0
        self.crossings = 0
        self.stale = 0
        self.per_particle = 0.0

    def run(self, collisions_per_particle: float) -> None:
        sim = self.sim
        c = sim.counts
        pair0, cross0, stale0 = int(c[eg.C_PAIR]), int(c[eg.C_CROSS]), int(c[eg.C_STALE])
        cpp0 = sim.collisions_per_particle
        t0 = time.perf_counter()
        sim.run(collisions=collisions_per_particle, chunk=collisions_per_particle)
        self.seconds += time.perf_counter() - t0
        self.collisions += int(c[eg.C_PAIR]) - pair0
        self.crossings += int(c[eg.C_CROSS]) - cross0
        self.stale += int(c[eg.C_STALE]) - stale0
        self.per_particle += sim.collisions_per_particle - cpp0

    @property
    def rate(self) -> float:
        return self.collisions / self.seconds if self.seconds > 0.0 else math.nan


def _record(name, e, b, n, nu, win: _Window, window, repeats, setup, warmup, nbytes, seed):
    seconds = win.seconds
    events = win.collisions + win.crossings + win.stale
    return {
        "case": name,
        "n": n,
        "nu": nu,
        "restitution": e,
        "tangential_restitution": b,
        "collisions_per_second": win.rate,
        "collisions": win.collisions,
        "seconds": seconds,
        "setup_seconds": setup,
        "bytes_per_disk": nbytes,
        "window": window,
        "repeats": repeats,
        "collisions_per_particle": win.per_particle,
        "warmup_collisions_per_particle": warmup,
        "cell_crossings": win.crossings,
        "stale_events": win.stale,
        "events_per_second": events / seconds if seconds > 0.0 else math.nan,
        "seed": seed,
    }


def _sig(x: float, digits: int = 2) -> float:
    """``x`` rounded to ``digits`` significant digits."""
    if x <= 0.0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - math.floor(math.log10(x)))


def _bench_one(n, nu, seconds, seed):
    """Both cases at one ``(N, nu)``: two records."""
    t0 = time.perf_counter()
    sim = Simulation.box(n, nu, material=_elastic_material(), seed=seed)
    setup = time.perf_counter() - t0
    nbytes = memory_per_disk(sim)

    # warm-up: the first collision per particle is the rate probe
    probe = _Window(sim)
    probe.run(1.0)
    per_sec = 2.0 * max(probe.rate, 1.0) / n  # collisions per particle per second
    extra = min(max(0.5 * seconds * per_sec, WARMUP_MIN), WARMUP_MAX) - 1.0
    warm = _Window(sim)
    warm.run(extra)
    if warm.seconds > 0.0 and warm.collisions > 0:
        per_sec = 2.0 * warm.rate / n
    warmup = probe.per_particle + warm.per_particle
    wanted = seconds * per_sec  # collisions per particle in ``seconds``

    records = []
    name, e, b = CASES[0]
    sim.prm[eg.P_E] = e
    sim.prm[eg.P_B] = b
    window = _sig(max(wanted, 0.5))
    elastic = _Window(sim)
    elastic.run(window)
    records.append(_record(name, e, b, n, nu, elastic, window, 1, setup, warmup, nbytes, seed))

    name, e, b = CASES[1]
    lo, hi = INELASTIC_WINDOW
    window = _sig(min(max(wanted, lo), hi))
    repeats = max(1, round(wanted / window))
    snap = sim.snapshot()
    sim.prm[eg.P_E] = e
    sim.prm[eg.P_B] = b
    rough = _Window(sim)
    for k in range(repeats):
        if k:
            sim.restore(snap)
        rough.run(window)
    records.append(_record(name, e, b, n, nu, rough, window, repeats, setup, warmup, nbytes, seed))
    return records


def run_benchmarks(
    quick: bool = False,
    sizes: Iterable[int] | None = None,
    fractions: Iterable[float] | None = None,
    progress: Progress | None = None,
    *,
    seconds: float | None = None,
    seed: int = 1,
) -> list[dict]:
    """Time the standard cases; one record (a dict) per case, in the order run.

    ``sizes`` and ``fractions`` default to :data:`FULL_SIZES` (``quick``: :data:`QUICK_SIZES`)
    and :data:`FRACTIONS`. ``seconds`` is the timed wall time aimed at per case (default 3 s,
    ``quick`` 0.5 s). ``progress``, if given, is called with each record as soon as it is
    done (:func:`count_cases` says how many there will be).

    Record fields: ``case`` ("elastic smooth" / "rough e=0.8"), ``n``, ``nu``, ``restitution``,
    ``tangential_restitution``, ``collisions_per_second``, ``collisions`` (disk-disk, timed),
    ``seconds`` (timed), ``setup_seconds`` (the random start, shared by both cases of an
    ``(N, nu)``), ``bytes_per_disk``, ``window`` (collisions per particle per timed run),
    ``repeats`` (timed runs), ``collisions_per_particle`` (in all timed runs),
    ``warmup_collisions_per_particle``, ``cell_crossings``, ``stale_events``,
    ``events_per_second`` (collisions, crossings and stale events) and ``seed``.
    """
    sizes, fractions = _plan(quick, sizes, fractions)
    if seconds is None:
        seconds = QUICK_SECONDS if quick else FULL_SECONDS
    _compile_engine()
    records: list[dict] = []
    for n in sizes:
        for nu in fractions:
            for rec in _bench_one(n, nu, float(seconds), seed):
                records.append(rec)
                if progress is not None:
                    progress(rec)
    return records


# ---------------------------------------------------------------------------------- tables
def _table_rows(records):
    header = ["case", "N", "nu", "collisions/s", "events/s", "timed coll./disk", "timed s",
              "setup s", "bytes/disk"]  # fmt: skip
    rows = []
    for r in records:
        if r["repeats"] > 1:
            window = f"{r['repeats']} x {r['window']:g}"
        else:
            window = f"{r['window']:g}"
        rows.append([
            r["case"], f"{r['n']:,}", f"{r['nu']:g}", f"{r['collisions_per_second']:.3g}",
            f"{r['events_per_second']:.3g}", window, f"{r['seconds']:.2f}",
            f"{r['setup_seconds']:.3f}", f"{r['bytes_per_disk']:.1f}",
        ])  # fmt: skip
    return header, rows


def table_notes(records=None) -> list[str]:
    """The footnotes printed under the engine table."""
    worst = max((r["bytes_per_disk"] for r in records or ()), default=math.nan)
    memo = "" if math.isnan(worst) else f" (largest here {worst:.1f}; target <= {MEMORY_TARGET:g})"
    return [
        "elastic smooth: e = 1, b = -1; rough e=0.8: e = 0.8, b = 0 (fully rough), mu = inf; "
        "periodic box, one core.",
        "each (N, nu): one random start (setup s: positions, Morton sort, cell lists, first "
        "prediction of all events), an elastic warm-up, then the elastic window.",
        "rough e=0.8 is timed from that elastic state in windows of 5-10 collisions per disk, "
        "each restarted from the same snapshot, so the cooling gas stays near-uniform.",
        "collisions/s: disk-disk collisions per wall-clock second inside Simulation.run; "
        "events/s adds cell crossings and stale events.",
        f"bytes/disk: all engine state arrays and ids over N{memo}.",
    ]


def format_table(records: Sequence[dict]) -> str:
    """The engine records as a plain-text table with its notes."""
    header, rows = _table_rows(records)
    return _text_table(header, rows, left=(0,)) + "\n" + "\n".join(table_notes(records))


def rich_table(records: Sequence[dict]):
    """The engine records as a :class:`rich.table.Table` (notes as its caption)."""
    from rich.table import Table

    header, rows = _table_rows(records)
    table = Table(title="granflow engine benchmark", caption="\n".join(table_notes(records)),
                  caption_justify="left")  # fmt: skip
    for k, name in enumerate(header):
        table.add_column(name, justify="left" if k == 0 else "right")
    for row in rows:
        table.add_row(*row)
    return table


def _text_table(header, rows, left=()):
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]

    def line(cells):
        out = []
        for k, (cell, width) in enumerate(zip(cells, widths, strict=True)):
            out.append(str(cell).ljust(width) if k in left else str(cell).rjust(width))
        return "  ".join(out).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), rule, *(line(r) for r in rows)])


# ---------------------------------------------------------------------------------- calendar
@njit
def _random_updates(times, winners, n, idx, keys):
    for q in range(idx.shape[0]):
        calendar_update(times, winners, n, idx[q], keys[q])
    return times[1]


@njit
def _hold_updates(times, winners, n, steps):
    for q in range(steps.shape[0]):
        calendar_update(times, winners, n, winners[1], times[1] + steps[q])
    return times[1]


@njit
def _queue_hold(q, slots, steps):
    # pop the earliest event, re-file its disk later: the engine's calendar traffic, with the
    # common paths written out as the engine's loop has them (a call passing the queue's
    # arrays costs numba reference counts, more than the work: about 150 ns a call)
    near_t, near_i, in_t, in_i, qi, qf = q[Q_NEAR_T:]
    early = slots.shape[0] >= eg.PREFETCH_MIN_N  # the engine moves on early from there on
    now = 0.0
    for step in steps:
        m = qi[QI_NEAR]
        i = -1
        while m > 0:  # the near list's top, stale entries dropped
            i = near_i[m - 1]
            now = near_t[m - 1]
            if now == min(slots[i, 0], slots[i, 1]):
                break
            m -= 1
        qi[QI_NEAR] = m
        if m == 0:
            now, i = queue_top(q, slots, now)
        qi[QI_NEAR] -= 1
        if early and 0 < qi[QI_NEAR] <= eg.AHEAD_FAR:
            queue_advance(q, slots, now)
        key = now + step
        slots[i, 0] = key
        mb = qi[QI_INBOX]
        if qi[QI_CUR] + 1 <= key / qf[QF_WIDTH] and mb < in_t.shape[0]:
            in_t[mb] = key
            in_i[mb] = i
            qi[QI_INBOX] = mb + 1
        else:
            queue_push(q, i, key, now, slots)
    return now


_KERNELS = {"random": _random_updates, "hold": _hold_updates}


def _time_queue_hold(keys0, steps, repeats):
    """Best wall time of ``repeats`` hold runs of the bucket queue, and its bytes per disk."""
    best = math.inf
    for _ in range(max(1, repeats)):
        slots = np.full((keys0.shape[0], 2), np.inf)
        slots[:, 0] = keys0
        q = new_queue(keys0.shape[0])
        queue_rebuild(q, slots, 0.0, 0.0)
        t0 = time.perf_counter()
        _queue_hold(q, slots, steps)
        best = min(best, time.perf_counter() - t0)
    return best, sum(a.nbytes for a in q) / keys0.shape[0]


def _calendar_inputs(n, updates, rng):
    keys0 = rng.random(n)
    idx = rng.integers(0, n, updates).astype(np.int64)
    keys = rng.random(updates)
    steps = rng.exponential(1.0, updates)  # hold: mean step = spread of the initial keys
    return keys0, {"random": (idx, keys), "hold": (steps,)}


def calendar_benchmark(
    sizes: Iterable[int] | None = None,
    updates: int | None = None,
    *,
    repeats: int = 3,
    seed: int = 1,
) -> list[dict]:
    """Nanoseconds per calendar key update at each size, pattern and variant.

    For each N the tree is built from N uniform random keys; ``random`` then gives a random
    disk a new uniform key, ``hold`` re-files the earliest disk at its time plus an exponential
    step (the engine's pattern after every event), through
    :func:`granflow.calendar.calendar_update` (the reference tree; the engine uses the bucket
    queue).
    Random inputs are drawn before timing; each record is the best of ``repeats`` timed runs
    of ``updates`` updates (default 2,000,000).
    """
    sizes = [int(n) for n in (CALENDAR_SIZES if sizes is None else sizes)]
    updates = int(CALENDAR_UPDATES if updates is None else updates)
    rng = np.random.default_rng(seed)
    # load or compile every kernel before timing
    keys0, inputs = _calendar_inputs(8, 16, rng)
    for pattern, kernel in _KERNELS.items():
        times, winners = new_calendar(8)
        calendar_build(times, winners, keys0)
        kernel(times, winners, 8, *inputs[pattern])
    _time_queue_hold(keys0, inputs["hold"][0], 1)
    records = []
    for n in sizes:
        keys0, inputs = _calendar_inputs(n, updates, rng)
        for pattern in CALENDAR_PATTERNS:
            for variant in CALENDAR_VARIANTS:
                if variant == "bucket_queue":
                    if pattern != "hold":  # keys in the past have no place in a bucket queue
                        continue
                    best, nbytes = _time_queue_hold(keys0, inputs["hold"][0], repeats)
                else:
                    kernel = _KERNELS[pattern]
                    times, winners = new_calendar(n)
                    calendar_build(times, winners, keys0)
                    nbytes = (times.nbytes + winners.nbytes) / n
                    best = math.inf
                    for _ in range(max(1, repeats)):
                        t0 = time.perf_counter()
                        kernel(times, winners, n, *inputs[pattern])
                        best = min(best, time.perf_counter() - t0)
                records.append({
                    "n": n,
                    "pattern": pattern,
                    "variant": variant,
                    "updates": updates,
                    "seconds": best,
                    "ns_per_update": 1e9 * best / updates,
                    "levels": (2 * n - 1).bit_length() - 1,
                    "bytes_per_disk": nbytes,
                })  # fmt: skip
    return records


def _calendar_rows(records):
    cols = [(p, v) for p in CALENDAR_PATTERNS for v in CALENDAR_VARIANTS]
    cols = [c for c in cols if any((r["pattern"], r["variant"]) == c for r in records)]
    header = ["N", "levels", *(f"{p}: {v}" for p, v in cols), "bytes/disk (tree)"]
    by_n: dict[int, dict] = {}
    for r in records:
        by_n.setdefault(r["n"], {})[r["pattern"], r["variant"]] = r
    rows = []
    for n, group in by_n.items():
        first = group.get((CALENDAR_PATTERNS[0], CALENDAR_VARIANTS[0]), next(iter(group.values())))
        cells = [f"{group[c]['ns_per_update']:.1f}" if c in group else "-" for c in cols]
        rows.append([f"{n:,}", str(first["levels"]), *cells, f"{first['bytes_per_disk']:g}"])
    return header, rows


CALENDAR_NOTES = [
    "ns per key update (best of 3 runs); random: a random disk gets a random key (short "
    "walks); hold: the earliest disk is re-filed later, as after every engine event (walks "
    "to the root).",
    "calendar_update: granflow.calendar's complete binary tree (the reference); bucket_queue:"
    " the engine's calendar (O(1) a filing; hold only: keys are never in the past), through"
    " the engine's own path (near list and inbox written out, queue_top at bucket changes;"
    " from 10^5 disks on, queue_advance while a few events are left).",
]


def format_calendar_table(records: Sequence[dict]) -> str:
    """The calendar records as a plain-text table (one row per N, ns per update)."""
    header, rows = _calendar_rows(records)
    return _text_table(header, rows) + "\n" + "\n".join(CALENDAR_NOTES)


def rich_calendar_table(records: Sequence[dict]):
    """The calendar records as a :class:`rich.table.Table`."""
    from rich.table import Table

    header, rows = _calendar_rows(records)
    table = Table(title="event calendar (ns per update)", caption="\n".join(CALENDAR_NOTES),
                  caption_justify="left")  # fmt: skip
    for name in header:
        table.add_column(name, justify="right")
    for row in rows:
        table.add_row(*row)
    return table


# ---------------------------------------------------------------------------------- script
def main(argv: Sequence[str] | None = None) -> int:
    """``python benchmarks/bench_engine.py [--quick] [--json] [--calendar] ...``"""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N up to 10^5, 0.5 s a case")
    ap.add_argument("--json", action="store_true", help="print the records as JSON")
    ap.add_argument("--calendar", action="store_true",
                    help="only the event-calendar microbenchmark")  # fmt: skip
    ap.add_argument("--no-calendar", action="store_true", help="skip the calendar table")
    ap.add_argument("--sizes", type=int, nargs="+", help="N values")
    ap.add_argument("--fractions", type=float, nargs="+", help="solid fractions")
    ap.add_argument("--seconds", type=float, help="timed wall time per case")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)

    def say(text):
        if not args.json:
            print(text, file=sys.stderr, flush=True)

    t_start = time.perf_counter()
    if args.calendar:
        cal = calendar_benchmark(args.sizes, seed=args.seed)
        print(json.dumps(cal, indent=1) if args.json else format_calendar_table(cal))
        return 0

    def progress(r):
        say(f"  {r['case']:<15} N = {r['n']:>9,}  nu = {r['nu']:g}: "
            f"{r['collisions_per_second']:.3g} collisions/s")  # fmt: skip

    records = run_benchmarks(args.quick, args.sizes, args.fractions, progress,
                             seconds=args.seconds, seed=args.seed)  # fmt: skip
    if args.json:
        print(json.dumps(records, indent=1))
        return 0
    print(format_table(records))
    if not args.no_calendar:
        print()
        cal_sizes = sorted({*(args.sizes or ()), *CALENDAR_SIZES})
        print(format_calendar_table(calendar_benchmark(cal_sizes, seed=args.seed)))
    print(f"\ntotal wall time {time.perf_counter() - t_start:.1f} s")
    return 0
