"""Sweep benchmark: eight points on two workers against the same eight runs one after another.

    python benchmarks/bench_sweep.py                     # 8 points of a few seconds each
    python benchmarks/bench_sweep.py --points 4 --average 500 --repeat 2

Each side runs in a fresh Python process, as a user would run it, start-up included:

* serial: one process calling ``granflow.runner.run_config`` on each point in turn;
* sweep: one process calling ``granflow.sweep.run_sweep(sweep, dir, workers=...)``: it starts
  an embedded cluster of ``--workers`` processes, runs the points on it (the workers' imports
  included), merges them, writes sweep.nc and closes the cluster.

It prints both wall times, their ratio (ideal: 1 / workers) and the sweep's own overhead per
point, ``(T_sweep - T_serial / workers) / points``: everything the sweep costs beyond a
perfect split of the serial work; and the same against the points' own wall times in the
workers, ``(T_sweep - sum(task seconds) / workers) / points``, which load from other processes
on the machine (slowing the points of both sides alike) does not inflate. The kernels are
compiled (and cached) before either is timed. Points are the paper's type-B Couette cell
(600 disks) with different seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

SERIAL = """
import json, sys, time
t0 = time.perf_counter()
from granflow.runner import run_config
from granflow.sweep import load_sweep
sweep, out = json.loads(sys.argv[1]), sys.argv[2]
runs, tasks = [], []
for p in load_sweep(sweep).points:
    t = time.perf_counter()
    r = run_config(p.config, f"{out}/{p.name}", log=lambda m: None)
    tasks.append(time.perf_counter() - t)
    runs.append(r.attrs["run_seconds"])
print(json.dumps({"wall": time.perf_counter() - t0, "runs": runs, "tasks": tasks}))
"""

SWEEP = """
import json, sys, time
t0 = time.perf_counter()
from granflow.sweep import run_sweep
sweep, out, workers = json.loads(sys.argv[1]), sys.argv[2], int(sys.argv[3])
t1 = time.perf_counter()
ds = run_sweep(sweep, out, workers=workers)
t2 = time.perf_counter()
assert ds.attrs["failed"] == 0 and ds.attrs["points_ran"] == ds.attrs["points"]
print(json.dumps({"wall": t2 - t0, "runs": ds.run_seconds.values.tolist(), "imports": t1 - t0,
                  "run_sweep": t2 - t1, "tasks": ds.task_seconds.values.tolist()}))
"""


def sweep_of(points: int, settle: float, average: float) -> dict:
    base = {
        "cell": {"kind": "couette", "particles": 600, "length": 60.0, "wall": "B",
                 "normal_stress": 0.001},
        "run": {"settle": settle, "average": average},
        "output": {"snapshot": False},
    }  # fmt: skip
    return {"base": base, "seeds": list(range(1, points + 1))}


def timed(script: str, *args: str) -> dict:
    """Run ``script`` in a fresh interpreter; its JSON record, with the process's wall time."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", script, *args], check=True,
                         capture_output=True, text=True, env=os.environ.copy())  # fmt: skip
    record = json.loads(out.stdout.strip().splitlines()[-1])
    record["process"] = time.perf_counter() - t0
    return record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="sweep against serial wall time")
    parser.add_argument("--points", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--settle", type=float, default=1500.0, help="collisions per particle")
    parser.add_argument("--average", type=float, default=1500.0, help="collisions per particle")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print the records as JSON")
    args = parser.parse_args(argv)

    sweep = json.dumps(sweep_of(args.points, args.settle, args.average))
    with tempfile.TemporaryDirectory(prefix="granflow-bench-sweep-") as tmp:
        # compile the kernels (once per version of the sources) outside the timings
        warm = json.dumps(sweep_of(1, 1.0, 1.0))
        timed(SERIAL, warm, f"{tmp}/warm")
        records = []
        for k in range(args.repeat):
            serial = timed(SERIAL, sweep, f"{tmp}/serial{k}")
            swept = timed(SWEEP, sweep, f"{tmp}/sweep{k}", str(args.workers))
            t_serial, t_sweep = serial["process"], swept["process"]
            records.append({
                "points": args.points,
                "workers": args.workers,
                "serial_seconds": t_serial,
                "sweep_seconds": t_sweep,
                "ratio": t_sweep / t_serial,
                "overhead_per_point": (t_sweep - t_serial / args.workers) / args.points,
                # the same, against the points' own wall times where they ran (which load
                # from other processes on the machine stretches alike on both sides)
                "overhead_per_point_own": (t_sweep - sum(swept["tasks"]) / args.workers)
                / args.points,
                "serial_start_seconds": t_serial - sum(serial["tasks"]),
                "serial_run_seconds": sum(serial["runs"]),
                "sweep_run_seconds": sum(swept["runs"]),
                "sweep_steps": {k: swept[k] for k in ("imports", "run_sweep")},
                "load_average": os.getloadavg()[0],
            })  # fmt: skip
    if args.json:
        sys.stdout.write(json.dumps(records, indent=1) + "\n")
        return 0
    for r in records:
        print(f"{r['points']} points: serial {r['serial_seconds']:.2f} s, sweep on "
              f"{r['workers']} workers {r['sweep_seconds']:.2f} s: ratio {r['ratio']:.3f} "
              f"(target <= 0.55), overhead {r['overhead_per_point']:.3f} s per point "
              f"(target < 0.3); simulation alone {r['serial_run_seconds']:.2f} s serial, "
              f"{r['sweep_run_seconds']:.2f} s summed over the workers; "
              f"load average {r['load_average']:.1f}")  # fmt: skip
        print(f"  sweep process: imports {r['sweep_steps']['imports']:.2f} s, run_sweep "
              f"{r['sweep_steps']['run_sweep']:.2f} s; overhead beyond the points' own wall "
              f"times {r['overhead_per_point_own']:.3f} s per point; serial start-up "
              f"{r['serial_start_seconds']:.2f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
