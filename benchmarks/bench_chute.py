"""Chute benchmark: the chute's collision rate against the periodic box's at the same N and nu.

    PYTHONPATH=src python benchmarks/bench_chute.py            # N = 200, 2000, 20000
    PYTHONPATH=src python benchmarks/bench_chute.py --quick    # N = 200, 2000
    PYTHONPATH=src python benchmarks/bench_chute.py --sizes 200 500

The chute is examples/chute.toml (bumpy floor, 26 degrees, e_p = 0.6) widened to N disks at
the same depth (L = N / 5), run for ``--settle`` sqrt(R/g) from its start so that the flow has
formed, then timed over about ``--seconds`` of wall time. Its solid fraction is the mean of nu
over the middle half of the flow's depth (the bulk, from a strip profile of 20 samples). The box
is :meth:`Simulation.box` at that N and nu with the same material: an elastic warm-up, then the
inelastic material timed in short windows (5 collisions per particle) restarted from the warm
state, as :mod:`granflow.bench` does (a freely cooling dense gas clusters within a few hundred
collisions per particle). Collisions are pair collisions plus, in the chute, collisions with
the floor (flat or fixed disks); only :meth:`Simulation.run` is timed; both cases run in this
one process, one after the other, so a busy machine slows both alike.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from granflow import engine as eg
from granflow.config import load_config
from granflow.errors import RunError
from granflow.flows.chute import chute_simulation
from granflow.measure.strips import StripProfiles
from granflow.measure.surface import mass_height
from granflow.sections import Material
from granflow.simulation import Simulation

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "chute.toml"
BOX_WINDOW = 5.0  # collisions per particle per timed box window


def _collisions(sim):
    c = sim.counts
    return int(c[eg.C_PAIR] + c[eg.C_WALL_LO] + c[eg.C_WALL_HI] + c[eg.C_FIXED])


def _timed(sim, per_particle):
    """(collisions, seconds, events) of one run of ``per_particle`` collisions per particle."""
    c0, e0 = _collisions(sim), int(sim.counts[eg.C_CROSS] + sim.counts[eg.C_STALE])
    t0 = time.perf_counter()
    sim.run(collisions=per_particle, chunk=per_particle)
    seconds = time.perf_counter() - t0
    events = _collisions(sim) - c0 + int(sim.counts[eg.C_CROSS] + sim.counts[eg.C_STALE]) - e0
    return _collisions(sim) - c0, seconds, events


def chute_case(n, settle, seconds):
    cfg = load_config(EXAMPLE, [f"cell.particles={n}", f"cell.length={n / 5.0}"])
    sim = chute_simulation(cfg)
    sim.run(time_span=settle, chunk=100.0)
    # the bulk solid fraction: the middle half of the depth
    h = mass_height(sim.positions()[:, 1])
    prof = StripProfiles(h, 20, beta=cfg.material.inertia)
    for _ in range(20):
        sim.run(collisions=2.0, chunk=2.0)
        pos = sim.positions()
        prof.accumulate(pos[:, 0], pos[:, 1], sim.u, sim.v, sim.w, sim.lx, h)
    nu = float(np.mean(prof.results()["nu"][5:15]))
    probe = _timed(sim, 5.0)
    per_second = probe[0] / max(probe[1], 1e-9) / n
    collisions, secs, events = _timed(sim, max(seconds * per_second, 5.0))
    tc = int(sim.counts[eg.C_TC])
    return cfg, nu, collisions, secs, events, tc / max(_collisions(sim), 1)


def box_case(n, nu, material, seconds):
    elastic = Material(**{**material.model_dump(), "restitution": 1.0,
                          "tangential_restitution": -1.0})  # fmt: skip
    sim = Simulation.box(n, nu, material=elastic, seed=1)
    probe = _timed(sim, 3.0)
    per_second = probe[0] / max(probe[1], 1e-9) / n
    sim.run(collisions=min(max(0.5 * seconds * per_second, 3.0), 50.0))
    snap = sim.snapshot()
    sim.prm[eg.P_E] = material.restitution
    sim.prm[eg.P_B] = material.tangential_restitution
    total = [0, 0.0, 0]
    repeats = max(1, round(seconds * per_second / BOX_WINDOW))
    for k in range(repeats):
        if k:
            sim.restore(snap)
        collisions, secs, events = _timed(sim, BOX_WINDOW)
        total[0] += collisions
        total[1] += secs
        total[2] += events
    return total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 200 and 2000 only")
    parser.add_argument("--seconds", type=float, default=3.0, help="timed wall time a case")
    parser.add_argument("--settle", type=float, default=30.0, help="chute run-in, sqrt(R/g)")
    parser.add_argument("--json", action="store_true", help="records as JSON")
    parser.add_argument("--sizes", type=int, nargs="+", help="disk counts (replaces the default)")
    args = parser.parse_args(argv)
    sizes = (200, 2000) if args.quick else (200, 2000, 20000)
    if args.sizes:
        sizes = tuple(args.sizes)
    Simulation.box(64, 0.3, seed=1).run(collisions=1.0)  # load the kernels before timing
    records = []
    for n in sizes:
        try:
            cfg, nu, c_coll, c_sec, c_events, tc_share = chute_case(n, args.settle, args.seconds)
        except RunError as err:  # a start whose flow froze (a disk held against the floor)
            records.append({"n": n, "error": str(err)})
            if not args.json:
                print(f"N = {n:6d}  not timed: {err}", flush=True)
            continue
        b_coll, b_sec, b_events = box_case(n, nu, cfg.material, args.seconds)
        chute_rate, box_rate = c_coll / c_sec, b_coll / b_sec
        records.append({
            "n": n, "nu": round(nu, 4), "chute_collisions_per_second": chute_rate,
            "box_collisions_per_second": box_rate, "ratio": chute_rate / box_rate,
            "chute_events_per_second": c_events / c_sec,
            "box_events_per_second": b_events / b_sec, "chute_tc_share": tc_share,
            "chute_collisions": c_coll, "box_collisions": b_coll,
        })  # fmt: skip
        if not args.json:
            r = records[-1]
            print(f"N = {n:6d}  nu = {nu:.3f}  chute {chute_rate:.3g}/s  box {box_rate:.3g}/s  "
                  f"ratio {r['ratio']:.2f}  (events/s {r['chute_events_per_second']:.3g} / "
                  f"{r['box_events_per_second']:.3g}; chute TC share {tc_share:.2f})",
                  flush=True)  # fmt: skip
    if args.json:
        print(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
