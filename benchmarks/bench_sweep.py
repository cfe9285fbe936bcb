"""Sweep benchmark: eight points on two workers against the same eight runs one after another.

    python benchmarks/bench_sweep.py                     # 8 points of a few seconds each
    python benchmarks/bench_sweep.py --points 4 --average 500 --repeat 2

Each side runs in a fresh Python process, as a user would run it, start-up included:

* serial: one process calling ``granflow.runner.run_config`` on each point in turn;
* sweep: one process calling ``granflow.sweep.run_sweep(sweep, dir, workers=...)``: it starts
  an embedded cluster of ``--workers`` processes, runs the points on it (the workers' imports
  included), merges them, writes sweep.nc and closes the cluster;
* the machine's floor: ``--workers`` copies of the serial process at once, each with its
  share of the points, no dask at all. No sweep can beat it; on a machine whose cores slow
  each other down (shared caches, memory bandwidth, a hypervisor) its ratio is above
  1 / workers, and the sweep's ratio is best read beside it.

    python benchmarks/bench_sweep.py --timeline          # where a sweep's seconds go

It prints both wall times, their ratio (ideal: 1 / workers) and the sweep's own overhead per
point, ``(T_sweep - T_serial / workers) / points``: everything the sweep costs beyond a
perfect split of the serial work; and the same against the points' own wall times in the
workers, ``(T_sweep - sum(task seconds) / workers) / points``, which load from other processes
on the machine (slowing the points of both sides alike) does not inflate. The kernels are
compiled (and cached) before either is timed. Points are the paper's type-B Couette cell
(600 disks) with different seeds.

``--timeline`` runs one sweep with its steps stamped instead: the cluster's start, each
point's start and end in its worker (and whether the worker's warm-up had finished), the
merge, the cluster's close; and the processor time spent beside the points: in each worker
outside its point's own thread (dask's threads: heartbeats, monitors, the profiler if on)
and in the sweep's process (scheduler, nannies, client), which wall times on a shared
machine cannot show.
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


TIMELINE = """
import json, sys, time
T0, C0 = time.time(), time.process_time()
events = []

def mark(what):
    events.append((time.time() - T0, time.process_time() - C0, what))

def stamped(config, point_dir, index, topic):
    # the point's task, with its start, end and processor times (of its thread and of the
    # whole worker process meanwhile)
    import os, time
    t, c, th = time.time(), time.process_time(), time.thread_time()
    try:
        from granflow.sweep_worker import WARM
        warm = WARM.is_set()
    except ImportError:
        warm = None
    from granflow.sweep import run_point
    r = run_point(config, point_dir, index, topic)
    r["stamps"] = {"pid": os.getpid(), "start": t - T0, "end": time.time() - T0, "warm": warm,
                   "process_cpu": time.process_time() - c, "thread_cpu": time.thread_time() - th}
    return r

def worker_cpu():
    import os, time
    return os.getpid(), time.process_time()

def main():
    import distributed
    import granflow.sweep as S
    mark("granflow.sweep imported")
    sweep, out, workers = json.loads(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    submit = distributed.Client.submit
    distributed.Client.submit = lambda self, fn, *a, **k: submit(
        self, stamped if fn is S.run_point else fn, *a, **k)
    cluster_close = []
    def local_cluster(*a, **k):
        mark("cluster start")
        c = real_local_cluster(*a, **k)
        mark("cluster up")
        close = c.close
        def timed_close(*a, **k):
            t = time.time() - T0
            close(*a, **k)
            cluster_close.append((t, time.time() - T0))
        c.close = timed_close
        return c
    real_local_cluster = S.local_cluster
    S.local_cluster = local_cluster
    wcpu = {}
    real_execute = S._execute
    def execute(client, *a, **k):
        mark("points submitted")
        r = real_execute(client, *a, **k)
        mark("last point returned")
        wcpu.update(client.run(worker_cpu))
        return r
    S._execute = execute
    stamps = {}
    real_finish = S._finish
    def finish(sw, outcome, out):
        mark("merge start")
        for i, r in outcome.items():
            stamps[i] = r.pop("stamps")
        ds = real_finish(sw, outcome, out)
        mark("sweep.nc written")
        return ds
    S._finish = finish
    ds = S.run_sweep(sweep, out, workers=workers)
    mark("run_sweep returned")
    assert ds.attrs["failed"] == 0
    print(json.dumps({"events": events, "points": stamps, "close": cluster_close,
                      "workers": list(wcpu.values())}))

if __name__ == "__main__":
    main()
"""


def print_timeline(record: dict) -> None:
    print("sweep timeline (seconds from the process's start; processor seconds of the "
          "sweep's process so far):")  # fmt: skip
    for t, cpu, what in record["events"]:
        print(f"  {t:7.2f}  cpu {cpu:6.2f}  {what}")
    for start, end in record["close"]:
        print(f"  {start:7.2f} .. {end:.2f}  cluster closing (in a thread, beside the merge)")
    points = sorted(record["points"].items(), key=lambda kv: kv[1]["start"])
    beside = {}
    for index, s in points:
        other = s["process_cpu"] - s["thread_cpu"]
        beside.setdefault(s["pid"], []).append((other, s["end"] - s["start"]))
        print(f"  {s['start']:7.2f} .. {s['end']:6.2f}  point {index} in worker {s['pid']} "
              f"({s['end'] - s['start']:.2f} s; its thread {s['thread_cpu']:.2f} s cpu, the "
              f"worker's other threads {other:.2f} s; warm-up done: {s['warm']})")  # fmt: skip
    for pid, cpu in record["workers"]:
        rows = beside.get(pid, [])
        other, wall = sum(r[0] for r in rows), sum(r[1] for r in rows)
        print(f"  worker {pid}: {cpu:.2f} s cpu in all; beside its points' threads while they "
              f"ran {other:.2f} s ({1e3 * other / max(wall, 1e-9):.0f} ms per second)")  # fmt: skip
    events = {what: (t, cpu) for t, cpu, what in record["events"]}
    t0, c0 = events["points submitted"]
    t1, c1 = events["last point returned"]
    print(f"  the sweep's process while the points ran: {c1 - c0:.2f} s cpu in "
          f"{t1 - t0:.2f} s ({1e3 * (c1 - c0) / (t1 - t0):.0f} ms per second; receiving the "
          "results, importing xarray with the first, preparing the merge included)")  # fmt: skip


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


def split(points: int, settle: float, average: float, workers: int, tmp: str) -> dict:
    """The machine's own floor for any split of the work: the serial script in ``workers``
    plain processes at once, each with its share of the points (no dask): the wall time from
    the first launch to the last exit, and the simulation time summed over them."""
    seeds = list(range(1, points + 1))
    shares = [seeds[k::workers] for k in range(workers)]
    t0 = time.perf_counter()
    procs = []
    for k, share in enumerate(s for s in shares if s):
        args = [json.dumps({**sweep_of(1, settle, average), "seeds": share}), f"{tmp}/split{k}"]
        command = [sys.executable, "-c", SERIAL, *args]
        procs.append(subprocess.Popen(command, stdout=subprocess.PIPE, text=True))
    outs = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
    if any(p.returncode for p in procs):
        raise RuntimeError("a split process failed")
    return {"wall": time.perf_counter() - t0, "runs": sum(sum(o["runs"]) for o in outs)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="sweep against serial wall time")
    parser.add_argument("--points", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--settle", type=float, default=1500.0, help="collisions per particle")
    parser.add_argument("--average", type=float, default=1500.0, help="collisions per particle")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print the records as JSON")
    parser.add_argument("--timeline", action="store_true",
                        help="time the steps of one sweep instead")  # fmt: skip
    args = parser.parse_args(argv)

    sweep = json.dumps(sweep_of(args.points, args.settle, args.average))
    with tempfile.TemporaryDirectory(prefix="granflow-bench-sweep-") as tmp:
        # compile the kernels (once per version of the sources) outside the timings
        warm = json.dumps(sweep_of(1, 1.0, 1.0))
        timed(SERIAL, warm, f"{tmp}/warm")
        if args.timeline:
            record = timed(TIMELINE, sweep, f"{tmp}/timeline", str(args.workers))
            if args.json:
                sys.stdout.write(json.dumps(record, indent=1) + "\n")
            else:
                print_timeline(record)
                print(f"  process exited at {record['process']:.2f} s; load average "
                      f"{os.getloadavg()[0]:.1f}")  # fmt: skip
            return 0
        records = []
        for k in range(args.repeat):
            serial = timed(SERIAL, sweep, f"{tmp}/serial{k}")
            swept = timed(SWEEP, sweep, f"{tmp}/sweep{k}", str(args.workers))
            floor = split(args.points, args.settle, args.average, args.workers, f"{tmp}/{k}")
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
                "split_seconds": floor["wall"],
                "split_ratio": floor["wall"] / t_serial,
                "split_run_seconds": floor["runs"],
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
        print(f"  this machine's floor: {r['workers']} plain processes at once, each with its "
              f"share of the points (no dask), {r['split_seconds']:.2f} s: ratio "
              f"{r['split_ratio']:.3f}; simulation {r['split_run_seconds']:.2f} s "
              "summed")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
