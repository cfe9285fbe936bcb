"""Measuring at the engine's speed: the cost of the averaging phase, whole runs, start-up.

    python benchmarks/bench_measure.py            # every case (a few minutes)
    python benchmarks/bench_measure.py --quick    # 256 and 600 disks only
    python benchmarks/bench_measure.py --json     # the records as JSON

All in one process, on one core, with the kernels loaded before any timing:

* phases: a Couette run's settling and averaging phases at the default sampling, the time per
  collision (disk-disk and wall) in each, attributed at every step of the experiment's loop,
  by the wall clock and by this process's CPU time (on a machine shared with other work the
  CPU time is the steadier), the share of the wall time spent in the compiled event loop, and
  the averaging phase's cost per collision over the settling phase's. Then the CPU time of one
  sample of each measurement on the final state, and of one call of the event loop with nothing
  to do. Cases: 256 disks in a 40 x 40 cell at a fixed gap, the type-B example (600 disks,
  stress control) and the same flow with 10^4 disks (L = 240 R);
* whole run: ``granflow run`` of the 256-disk cell (1000 collisions per particle) and of
  ``examples/couette_typeB.toml`` (``granflow.runner.run_config``, no progress bar): the run
  time (both phases, ``run_seconds`` of results.nc), and for type B its collision rate beside
  the periodic box's at the same N and solid fraction (:func:`granflow.bench.run_benchmarks`,
  whose rough e = 0.8 case is the comparison);
* start-up: a fresh ``granflow run`` process from its launch to the first collision (imports,
  config, the starting state, kernel loading), the median of three.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from granflow import engine as eg
from granflow.config import load_config
from granflow.flows import make_run

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE_B = ROOT / "examples" / "couette_typeB.toml"
MATERIAL_B = {"restitution": 0.6, "wall_restitution": 0.8, "inertia": 0.5,
              "tangential_restitution": 0.0, "friction": math.inf}  # fmt: skip


def fixed_gap_256(settle=500.0, average=500.0):
    """256 disks, L = H = 40 R, fixed gap, type-B walls (the example's material); the phases'
    lengths in collisions per particle alone (no least strain)."""
    return load_config({
        "cell": {"kind": "couette", "particles": 256, "length": 40.0, "wall": "B", "gap": 40.0},
        "material": MATERIAL_B,
        "run": {"settle": settle, "average": average, "settle_strain": 0.0,
                "average_strain": 0.0, "progress": False},
        "output": {"snapshot": False},
    })  # fmt: skip


def type_b(particles=600, length=60.0, settle=500.0, average=500.0):
    """The type-B example (stress control), optionally with more disks in a longer cell."""
    return load_config(EXAMPLE_B, [
        f"cell.particles={particles}", f"cell.length={length}", f"run.settle={settle}",
        f"run.average={average}", "run.progress=false", "output.snapshot=false",
    ])  # fmt: skip


def _collisions(sim):
    c = sim.counts
    return int(c[eg.C_PAIR] + c[eg.C_WALL_LO] + c[eg.C_WALL_HI])


def _clocks():
    return time.perf_counter(), time.process_time()


def phases(config, name):
    """Time per collision in the settling and in the averaging phase of one run (wall clock
    and this process's CPU time), attributed at every step of the experiment's loop."""
    run = make_run(config)
    # wall, cpu, collisions, wall time inside the compiled event loop
    spent = {"settle": [0.0, 0.0, 0, 0.0], "average": [0.0, 0.0, 0, 0.0]}
    last = [*_clocks(), _collisions(run.sim), run.sim.wall_seconds]

    def step(r):
        now = [*_clocks(), _collisions(r.sim), r.sim.wall_seconds]
        m = spent[r.phase]
        for k in range(4):
            m[k] += now[k] - last[k]
        last[:] = now

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        last[:2] = _clocks()
        run.run(callback=step)
    t0 = time.perf_counter()
    res = run.results()
    results_seconds = time.perf_counter() - t0
    (sw, sc, sn, se), (aw, ac, an, ae) = spent["settle"], spent["average"]
    return {
        "case": name,
        "n": run.sim.n,
        "settle_seconds": sw,
        "average_seconds": aw,
        "settle_collisions_per_second": sn / sw,
        "average_collisions_per_second": an / aw,
        "average_over_settle": (aw / an) / (sw / sn),
        "settle_collisions_per_cpu_second": sn / sc,
        "average_collisions_per_cpu_second": an / ac,
        "average_over_settle_cpu": (ac / an) / (sc / sn),
        "settle_engine_share": se / sw,
        "average_engine_share": ae / aw,
        "results_seconds": results_seconds,
        "samples": run.profiles.n_samples,
        "solid_fraction": run.sim.n * math.pi / (run.length * float(res.H)),
        "sample_microseconds": sample_costs(run),
    }


def sample_costs(run, repeats=200):
    """CPU microseconds of one sample of each measurement on the run's final state (median
    of ``repeats``), and of one call of the engine's loop that processes no event."""
    sim = run.sim
    kin, now, h, length = sim.state[eg.S_KIN], sim.now, run.height, run.length
    margin = run.config.measure.bulk_margin
    calls = {
        "profiles": lambda: run.profiles.accumulate_records(kin, now, length, h),
        "velocity": lambda: run.velocity.accumulate_records(kin, now, run.profiles, h),
        "pairs": lambda: run.pairs.accumulate_records(kin, now, length, h),
        "contacts": lambda: run.contacts.accumulate_contact_records(
            kin, now, length, margin * h, (1.0 - margin) * h, 0.1
        ),
        "engine call": lambda: sim.process(np.empty(0, dtype=np.int64)),
    }
    out = {}
    for name, call in calls.items():
        call()
        times = []
        for _ in range(repeats):
            t0 = time.process_time()
            call()
            times.append(time.process_time() - t0)
        out[name] = 1e6 * statistics.median(times)
    return out


def whole_run(config, name):
    """``granflow run`` of ``config`` (no progress bar): its run time (both phases, as
    results.nc records it), the whole call (results, files, snapshot) and the collision rate
    over the run time, counted from the final state it writes."""
    from granflow.runner import run_config
    from granflow.simulation import Simulation

    with tempfile.TemporaryDirectory() as out, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        res = run_config(config, out, log=lambda m: None)
        total = time.perf_counter() - t0
        sim = Simulation.load(Path(out) / "state.npz")
    run_seconds = float(res.attrs["run_seconds"])
    pairs = int(sim.counts[eg.C_PAIR])
    walls = int(sim.counts[eg.C_WALL_LO] + sim.counts[eg.C_WALL_HI])
    n = config.cell.particles
    return {
        "case": name,
        "n": n,
        "run_seconds": run_seconds,
        "total_seconds": total,
        "collisions_per_particle": float(res.collisions_per_particle),
        "pair_collisions_per_second": pairs / run_seconds,
        "collisions_per_second": (pairs + walls) / run_seconds,
        "nu": n * math.pi / (config.cell.length * float(res.H)),
        # events beside the collisions: the cell crossings (the flow's streaming makes them)
        "crossings_per_collision": int(sim.counts[eg.C_CROSS]) / max(pairs + walls, 1),
    }


def box_rate(n, nu, seconds=2.0):
    """The periodic box's collision rate at (N, nu): granflow.bench, rough e = 0.8 case."""
    from granflow.bench import run_benchmarks

    recs = run_benchmarks(sizes=[n], fractions=[round(nu, 3)], seconds=seconds)
    return {r["case"]: r["collisions_per_second"] for r in recs}


_FIRST_COLLISION = r"""
import os, sys, time
import granflow.simulation as s
_advance = s.Simulation._advance
def first(self, t_stop, max_collisions, *args):
    if max_collisions > 0:
        print(time.time(), flush=True)
        os._exit(0)
    return _advance(self, t_stop, max_collisions, *args)
s.Simulation._advance = first
from granflow.cli import main
sys.argv = ["granflow", "run", sys.argv[1], "-o", sys.argv[2], "--no-progress"]
main()
"""


def startup(config_path=EXAMPLE_B, repeats=3):
    """Seconds from launching ``granflow run`` to its first collision (median of repeats)."""
    times = []
    with tempfile.TemporaryDirectory() as out:
        for _ in range(repeats):
            t0 = time.time()
            command = [sys.executable, "-c", _FIRST_COLLISION, str(config_path), out]
            proc = subprocess.run(command, capture_output=True, text=True, check=True)
            times.append(float(proc.stdout.split()[-1]) - t0)
    return {"case": "start-up", "seconds": statistics.median(times), "all": times}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="256 and 600 disks only")
    ap.add_argument("--json", action="store_true", help="print the records as JSON")
    args = ap.parse_args(argv)
    say = (lambda text: None) if args.json else (lambda text: print(text, flush=True))
    # load every kernel first (a short run of each kind)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        make_run(fixed_gap_256(settle=2, average=2)).run()
    records = []

    cases = [("256 fixed gap", fixed_gap_256()), ("type B, 600", type_b())]
    if not args.quick:
        cases.append(("type B, 10^4", type_b(10_000, 240.0, settle=30, average=30)))
    for name, cfg in cases:
        r = phases(cfg, name)
        records.append(r)
        say(f"{name:>14}: settle {r['settle_collisions_per_second']:.3g} coll/s "
            f"(cpu {r['settle_collisions_per_cpu_second']:.3g}), average "
            f"{r['average_collisions_per_second']:.3g} coll/s "
            f"(cpu {r['average_collisions_per_cpu_second']:.3g}); average/settle per collision "
            f"{r['average_over_settle']:.2f} (cpu {r['average_over_settle_cpu']:.2f}); in the "
            f"event loop {100 * r['settle_engine_share']:.0f} % / "
            f"{100 * r['average_engine_share']:.0f} % of the wall time; "
            f"{r['samples']} samples, results {r['results_seconds']:.3f} s")  # fmt: skip
        say("                one sample (cpu us): " + ", ".join(
            f"{k} {v:.1f}" for k, v in r["sample_microseconds"].items()))  # fmt: skip

    r = whole_run(fixed_gap_256(), "run 256 fixed gap")
    records.append(r)
    say(f"256 disks, 1000 collisions per particle: run time {r['run_seconds']:.3f} s "
        f"(the whole granflow run call {r['total_seconds']:.3f} s)")  # fmt: skip

    cfg = type_b()
    r = whole_run(cfg, "run type B")
    box = box_rate(cfg.cell.particles, r["nu"])
    r["box_collisions_per_second"] = box
    r["ratio_to_box"] = r["pair_collisions_per_second"] / box["rough e=0.8"]
    records.append(r)
    say(
        f"granflow run type B: {r['pair_collisions_per_second']:.3g} disk-disk collisions/s "
        f"({r['collisions_per_second']:.3g} with the walls') over {r['run_seconds']:.2f} s; "
        f"box at N = {cfg.cell.particles}, nu = {r['nu']:.3f}: "
        + ", ".join(f"{k} {v:.3g}" for k, v in box.items())
        + f"; ratio to the rough box {r['ratio_to_box']:.2f}; cell crossings a collision "
        f"{r['crossings_per_collision']:.2f}"
    )

    r = startup()
    records.append(r)
    say(
        f"start-up to the first collision: {r['seconds']:.3f} s (runs: "
        + ", ".join(f"{t:.3f}" for t in r["all"])
        + ")"
    )
    if args.json:
        print(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
