"""Speed of the engine under gravity, beside the periodic box at the same N and solid fraction.

    python benchmarks/bench_gravity.py                 # N = 1000 and 10000, about a minute
    python benchmarks/bench_gravity.py --sizes 2000 --seconds 2

Two gravity systems, each beside a box of the same material, N and solid fraction:

* ``bed``: elastic smooth disks (e = 1, b = -1) resting on a flat elastic floor under
  g = (0, -1) with an open top: a dense bed at the bottom thinning upwards (the granular
  temperature sets its height). Energy is conserved, so the state is steady from the start.
* ``chute``: fully rough inelastic disks (e = 0.8, b = 0) flowing down a bumpy floor (fixed
  disks 2.5 R apart, e_w = 0.8, type A) inclined at 22 degrees, with the TC guard; timed after
  the flow has developed.

The solid fraction of a gravity system is taken over its bed: ``nu = N pi R^2 / (Lx h)`` with
``h = 2 <y - y_lo>`` (the height of a uniform layer with the same centre of mass). The box at
that ``nu`` runs the same material (the inelastic box in short windows from one elastic state,
as in :mod:`granflow.bench`, so that it stays near-uniform). Only :meth:`Simulation.run` is
timed; the rates are disk-disk collisions per second (``C_PAIR``), and for the gravity systems
also all collisions (with the floor and fixed disks).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from granflow import engine as eg
from granflow.flows.box import box_simulation
from granflow.initial import maxwellian_velocities, perturbed_square_lattice
from granflow.sections import Material
from granflow.simulation import Simulation

ELASTIC = Material(restitution=1.0, tangential_restitution=-1.0, wall_restitution=1.0,
                   wall_tangential_restitution=-1.0)  # fmt: skip
ROUGH = Material(restitution=0.8, tangential_restitution=0.0, wall_restitution=0.8,
                 wall_tangential_restitution=0.0)  # fmt: skip
ASPECT = 4.0  # Lx over the bed's start height
ANGLE = 22.0
SPACING = 2.5


def gravity_system(kind, n, seed):
    """A bed of ``n`` disks on a lattice at solid fraction ~0.5 above the floor."""
    rng = np.random.default_rng(seed)
    height = math.sqrt(n * math.pi / (0.5 * ASPECT))
    lx = ASPECT * height
    height += 4.0
    material = ELASTIC if kind == "bed" else ROUGH
    x, y = perturbed_square_lattice(n, lx, height, 1.0, rng, y_margin=1.1)
    u, v, w = maxwellian_velocities(n, 1.0, material.inertia, 1.0, rng)
    if kind == "bed":
        gravity, floor, tc = (0.0, -1.0), None, 0.0
    else:
        a = math.radians(ANGLE)
        gravity, floor, tc = (math.sin(a), -math.cos(a)), np.arange(0.0, lx - 1e-9, SPACING), 1e-4
    return Simulation(x, y, u, v, w, lx=lx, ly=height, periodic_y=False, material=material,
                      wall_type=1, y_lo=0.0, y_hi=height, gravity=gravity, open_top=True,
                      floor_disks=floor, tc=tc, height_capacity=2.0 * height)  # fmt: skip


def bed_fraction(sim):
    h = 2.0 * float(np.mean(sim.positions()[:, 1] - sim.prm[eg.P_YLO]))
    return sim.n * math.pi / (sim.lx * h)


def timed(sim, cpp, repeats=1):
    """``(pair collisions / s, all collisions / s, events / s, crossings per collision)`` over
    ``repeats`` runs of ``cpp`` collisions per particle (each from the same snapshot); events
    are collisions, cell crossings and stale events."""
    c = sim.counts
    snap = sim.snapshot()
    seconds = 0.0
    pairs = 0
    total = 0
    other = 0
    crossings = 0
    for k in range(repeats):
        if k:
            sim.restore(snap)
        p0, i0 = int(c[eg.C_PAIR]), sim.increments
        x0 = int(c[eg.C_CROSS]) + int(c[eg.C_STALE])
        c0 = int(c[eg.C_CROSS])
        t0 = time.perf_counter()
        sim.run(collisions=cpp, chunk=cpp)
        seconds += time.perf_counter() - t0
        pairs += int(c[eg.C_PAIR]) - p0
        # increments count a pair twice, a wall or fixed-disk collision once
        total += sim.increments - i0 - (int(c[eg.C_PAIR]) - p0)
        other += int(c[eg.C_CROSS]) + int(c[eg.C_STALE]) - x0
        crossings += int(c[eg.C_CROSS]) - c0
    return pairs / seconds, total / seconds, (total + other) / seconds, crossings / total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--seconds", type=float, default=1.0, help="timed wall time per case")
    ap.add_argument("--settle", type=float, default=30.0, help="collisions per particle first")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    box_simulation(64, 0.3, material=ELASTIC).run(collisions=1)  # load the kernels
    gravity_system("bed", 64, 1).run(collisions=1)
    print(f"{'case':>6} {'N':>7} {'nu':>6} {'pairs/s':>10} {'all/s':>10} {'box pairs/s':>12}"
          f" {'ratio':>6} {'floor %':>8} {'TC %':>6} {'events/s':>10} {'box ev/s':>10}"
          f" {'cross/coll':>10} {'box':>6}")  # fmt: skip
    for n in args.sizes:
        for kind in ("bed", "chute"):
            sim = gravity_system(kind, n, args.seed)
            sim.run(collisions=args.settle, chunk=args.settle)
            probe_pairs = timed(sim, 1.0)[0]
            cpp = max(1.0, round(args.seconds * 2.0 * probe_pairs / n))
            c0 = sim.counts.copy()
            rate, rate_all, events, cross = timed(sim, cpp)
            d = sim.counts - c0
            floor = (d[eg.C_WALL_LO] + d[eg.C_FIXED]) / max(d[eg.C_PAIR] + d[eg.C_WALL_LO]
                                                             + d[eg.C_FIXED], 1)  # fmt: skip
            tc = d[eg.C_TC] / max(d[eg.C_PAIR], 1)
            nu = min(bed_fraction(sim), 0.8)
            material = sim.material
            box = box_simulation(n, nu, material=ELASTIC, seed=args.seed)
            box.run(collisions=5.0, chunk=5.0)
            if material is ROUGH:
                box.prm[eg.P_E] = ROUGH.restitution
                box.prm[eg.P_B] = ROUGH.tangential_restitution
                box.prm[eg.P_TC] = 1e-4
                window = min(max(cpp, 5.0), 10.0)
                box_rate, _, box_events, box_cross = timed(
                    box, window, repeats=max(1, round(cpp / window))
                )
            else:
                box_rate, _, box_events, box_cross = timed(box, cpp)
            print(f"{kind:>6} {n:>7} {nu:>6.3f} {rate:>10.3g} {rate_all:>10.3g} "
                  f"{box_rate:>12.3g} {rate / box_rate:>6.2f} {100 * floor:>8.2f} "
                  f"{100 * tc:>6.2f} {events:>10.3g} {box_events:>10.3g} {cross:>10.2f} "
                  f"{box_cross:>6.2f}")  # fmt: skip


if __name__ == "__main__":
    raise SystemExit(main())
