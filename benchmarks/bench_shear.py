"""Speed of the shear cell (Lees-Edwards images, sliding cell rows) against the periodic box.

    python benchmarks/bench_shear.py                  # N = 10^3, 10^4; nu = 0.3, 0.5, 0.7
    python benchmarks/bench_shear.py --sizes 1000 --fractions 0.5 --rounds 5

For each (N, nu) three systems of N disks at solid fraction nu in a square box:

* ``shear``: fully rough inelastic disks (e = 0.8, b = 0, mu = inf, the engine benchmark's
  "rough" material) under Lees-Edwards shear, started from the shear cell's own random start
  and run to its steady state (``--settle`` collisions per disk) before timing;
* ``box elastic``: the engine benchmark's standard case, elastic smooth disks in the box;
* ``box rough``: the same rough material in the box, from the elastic state (a cooling gas,
  timed in windows restarted from one snapshot, as the engine benchmark does).

Each is timed in ``--rounds`` rounds, the three interleaved round by round (the machine's
load then hits them alike); a round runs windows of ``--window`` collisions per disk until
``--seconds`` of CPU time have passed. The rate is disk-disk collisions per second of the
process's own CPU time (``time.process_time``, so the other work on a shared machine counts
less), the median over the rounds, and the wall-clock rate beside it. The shear cell's rate
does not depend on the shear rate (for hard disks a run at 2 gamma is the same run in half
the time), so gamma = 1.
"""

from __future__ import annotations

import argparse
import statistics
import time

from granflow import engine as eg
from granflow.config import Material
from granflow.flows.shear import shear_simulation
from granflow.simulation import Simulation

ROUGH = Material(restitution=0.8, tangential_restitution=0.0)
ELASTIC = Material(restitution=1.0, tangential_restitution=-1.0)


def _timed(sim, window, seconds, snap=None):
    """Collisions, CPU seconds and wall seconds of runs of ``window`` per disk (each from
    ``snap`` if given) until ``seconds`` of CPU time have passed."""
    pairs = 0
    cpu = wall = 0.0
    while cpu < seconds:
        if snap is not None:
            sim.restore(snap)
        pair0 = int(sim.counts[eg.C_PAIR])
        c0, w0 = time.process_time(), time.perf_counter()
        sim.run(collisions=window, chunk=window)
        cpu += time.process_time() - c0
        wall += time.perf_counter() - w0
        pairs += int(sim.counts[eg.C_PAIR]) - pair0
    return pairs, cpu, wall


def bench(n, nu, rounds, window, settle, seconds, seed=1):
    shear = shear_simulation(n, nu, 1.0, material=ROUGH, seed=seed)
    shear.run(collisions=settle, chunk=settle)
    box = Simulation.box(n, nu, material=ELASTIC, seed=seed)
    box.run(collisions=3.0)
    rough = Simulation.box(n, nu, material=ELASTIC, seed=seed)
    rough.run(collisions=3.0)
    snap = rough.snapshot()
    rough.prm[eg.P_E] = ROUGH.restitution
    rough.prm[eg.P_B] = ROUGH.tangential_restitution
    runs = {"shear": [], "box elastic": [], "box rough": []}
    counts = {name: [0, 0] for name in runs}  # crossings, collisions
    for _ in range(rounds):
        for name, sim in (("shear", shear), ("box elastic", box), ("box rough", rough)):
            cross0 = int(sim.counts[eg.C_CROSS])
            pairs, cpu, wall = _timed(sim, window, seconds, snap if name == "box rough" else None)
            runs[name].append((pairs / cpu, pairs / wall))
            counts[name][0] += int(sim.counts[eg.C_CROSS]) - cross0
            counts[name][1] += pairs
    out = {}
    for name, rates in runs.items():
        out[name] = (
            statistics.median(r[0] for r in rates),
            statistics.median(r[1] for r in rates),
            counts[name][0] / counts[name][1],
        )
    return out, sum(shear.temperatures())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--fractions", type=float, nargs="+", default=[0.3, 0.5, 0.7])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--window", type=float, default=5.0, help="collisions per disk")
    parser.add_argument("--settle", type=float, default=100.0, help="collisions per disk")
    parser.add_argument("--seconds", type=float, default=1.0, help="CPU seconds a round")
    args = parser.parse_args(argv)
    Simulation.box(64, 0.3, material=ELASTIC).run(collisions=2.0)  # load the kernels
    shear_simulation(64, 0.3, 1.0, material=ROUGH).run(collisions=2.0)
    print(f"{'N':>7} {'nu':>4} {'T/gamma^2':>9} | {'collisions per CPU second (wall)':^58} |"
          f" {'shear / box':^13} | crossings a collision")  # fmt: skip
    print(f"{'':>7} {'':>4} {'':>9} | {'shear':^18} {'box elastic':^18} {'box rough':^18} |"
          f" {'elastic':>6} {'rough':>6} | shear / box elastic")  # fmt: skip
    for n in args.sizes:
        for nu in args.fractions:
            res, temp = bench(n, nu, args.rounds, args.window, args.settle, args.seconds)
            cells = " ".join(f"{c:9.3g} ({w:6.3g})" for c, w, _ in res.values())
            s, e, r = (res[k][0] for k in ("shear", "box elastic", "box rough"))
            cross = f"{res['shear'][2]:.2f} / {res['box elastic'][2]:.2f}"
            print(f"{n:>7} {nu:>4} {temp:>9.3g} | {cells} | {s / e:>6.2f} {s / r:>6.2f} | {cross}",
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    raise SystemExit(main())
