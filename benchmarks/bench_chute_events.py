"""Where the chute's time goes: its events per collision against the box's, and the share of a
whole run spent outside the compiled loop.

    PYTHONPATH=src python benchmarks/bench_chute_events.py                 # N = 200, 1000
    PYTHONPATH=src python benchmarks/bench_chute_events.py --sizes 200     # N = 200 only
    PYTHONPATH=src python benchmarks/bench_chute_events.py --whole         # and a whole run

The chute and the box are bench_chute's (examples/chute.toml widened to N disks, run in for
``--settle`` sqrt(R/g); the box at the chute's bulk nu, inelastic windows from a warm elastic
state). For each the engine alone is timed (:meth:`Simulation.run`) in CPU seconds of this
process, which a busy machine disturbs less than the wall clock, and its events are counted per
collision: cell crossings, stale predictions, collisions with fixed floor disks and with the
flat floor, and those the TC guard made elastic; with the calendar's bucket width and its
rebuilds over the timed run. ``--whole`` runs examples/chute.toml as ``granflow run`` does
(after a first run, so that imports and compilation do not count) and prints its wall time and
the share of it spent in the compiled loop.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from bench_chute import EXAMPLE
from granflow import engine as eg
from granflow.calendar import QF_WIDTH, QI_REBUILDS
from granflow.config import load_config
from granflow.flows.chute import chute_simulation
from granflow.measure.strips import StripProfiles
from granflow.measure.surface import mass_height
from granflow.sections import Material
from granflow.simulation import Simulation

BOX_WINDOW = 5.0  # collisions per particle per box window, restarted from a warm state


def _collisions(counts):
    return int(counts[eg.C_PAIR] + counts[eg.C_WALL_LO] + counts[eg.C_WALL_HI]
               + counts[eg.C_FIXED])  # fmt: skip


def _mix(counts):
    """Events per collision: crossings, stale, fixed disks, flat floor, TC-guarded."""
    c = max(_collisions(counts), 1)
    return tuple(int(counts[k]) / c for k in (eg.C_CROSS, eg.C_STALE, eg.C_FIXED, eg.C_WALL_LO,
                                              eg.C_TC))  # fmt: skip


def _timed(sim, per_particle, windows=1, snap=None):
    """(collisions, CPU seconds, counts, rebuilds) of ``windows`` runs of ``per_particle``
    collisions per disk (each from ``snap`` if given)."""
    q = sim.state[eg.S_QUEUE :]
    total = 0.0
    c0 = sim.counts.copy()
    r0 = int(q[-2][QI_REBUILDS])
    for k in range(windows):
        if snap is not None and k:
            sim.restore(snap)
        t0 = time.process_time()
        sim.run(collisions=per_particle, chunk=per_particle)
        total += time.process_time() - t0
    counts = sim.counts - c0
    return _collisions(counts), total, counts, int(sim.state[eg.S_QUEUE :][-2][QI_REBUILDS]) - r0


def _line(name, collisions, seconds, counts, sim, rebuilds):
    cross, stale, fixed, floor, tc = _mix(counts)
    width = sim.state[eg.S_QUEUE :][-1][QF_WIDTH]
    print(f"  {name:5s} {collisions / seconds:9.3g} collisions/s (CPU)  per collision: crossings "
          f"{cross:.3f} stale {stale:.3f} fixed disks {fixed:.3f} floor {floor:.3f} TC {tc:.3f}"
          f"  (bucket width {width:.2g}, {rebuilds} calendar rebuilds)", flush=True)  # fmt: skip


def events(n, settle, collisions):
    # bench_chute's chute: run in, then the bulk nu over the middle half of the depth
    cfg = load_config(EXAMPLE, [f"cell.particles={n}", f"cell.length={n / 5.0}"])
    sim = chute_simulation(cfg)
    sim.run(time_span=settle, chunk=100.0)
    prof = StripProfiles(mass_height(sim.positions()[:, 1]), 20, beta=cfg.material.inertia)
    for _ in range(20):
        sim.run(collisions=2.0, chunk=2.0)
        pos = sim.positions()
        prof.accumulate(pos[:, 0], pos[:, 1], sim.u, sim.v, sim.w, sim.lx, prof.height)
    nu = float(np.mean(prof.results()["nu"][5:15]))
    print(f"N = {n}, nu = {nu:.3f}:")
    per = collisions / n
    coll, secs, counts, rebuilds = _timed(sim, per)
    _line("chute", coll, secs, counts, sim, rebuilds)
    m = cfg.material
    elastic = Material(**{**m.model_dump(), "restitution": 1.0, "tangential_restitution": -1.0})
    box = Simulation.box(n, nu, material=elastic, seed=1)
    box.run(collisions=20.0)
    snap = box.snapshot()
    box.prm[eg.P_E] = m.restitution
    box.prm[eg.P_B] = m.tangential_restitution
    windows = max(1, round(per / BOX_WINDOW))
    coll, secs, counts, rebuilds = _timed(box, BOX_WINDOW, windows, snap)
    _line("box", coll, secs, counts, box, rebuilds)


def whole():
    from granflow.flows import make_run

    warnings.simplefilter("ignore")
    make_run(load_config(EXAMPLE)).run()  # imports and kernels loaded
    run = make_run(load_config(EXAMPLE))
    t0 = time.perf_counter()
    run.run()
    wall = time.perf_counter() - t0
    engine = run.sim.wall_seconds
    print(
        f"whole run of {EXAMPLE.name}: {wall:.2f} s, {engine:.2f} s in the compiled loop, "
        f"{1.0 - engine / wall:.0%} outside it ({run.cpp:.0f} collisions per disk)"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[200, 1000], help="disk counts")
    parser.add_argument("--settle", type=float, default=30.0, help="chute run-in, sqrt(R/g)")
    parser.add_argument("--collisions", type=float, default=2e6, help="timed collisions a case")
    parser.add_argument("--whole", action="store_true", help="also a whole run of chute.toml")
    args = parser.parse_args(argv)
    Simulation.box(64, 0.3, seed=1).run(collisions=1.0)  # load the kernels before timing
    for n in args.sizes:
        events(n, args.settle, args.collisions)
    if args.whole:
        whole()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
