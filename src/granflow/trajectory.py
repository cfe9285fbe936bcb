"""Trajectories in GSD (HOOMD schema), which OVITO, freud and HOOMD read directly.

Each frame stores the disk centres (in a box centred on the origin, as the schema asks: the
Couette cell's walls are at y = -H/2 and y = +H/2), velocities, diameters (2R) and moments of
inertia; the spins, which 2-D HOOMD has no field for, go in the frame log as
``particles/spin``, and the wall positions and time as ``granflow/*`` log entries. Positions in
GSD are single precision: use :meth:`granflow.simulation.Simulation.save` for exact states.
"""

from __future__ import annotations

import gsd.hoomd
import numpy as np

from granflow.engine import P_YLO

__all__ = ["GsdWriter"]


class GsdWriter:
    """Append frames of a simulation to a GSD file (``mode="w"`` new, ``"a"`` continue)."""

    def __init__(self, path, mode="w"):
        self.path = str(path)
        self._file = gsd.hoomd.open(self.path, mode=mode)

    def append(self, sim, step):
        """Write the current state of ``sim`` as frame ``step`` (an integer counter)."""
        pos = sim.positions()
        length = sim.lx
        height = sim.area() / length
        n = len(pos)
        frame = gsd.hoomd.Frame()
        frame.configuration.step = int(step)
        frame.configuration.dimensions = 2
        frame.configuration.box = [length, height, 0.0, 0.0, 0.0, 0.0]
        p = np.zeros((n, 3), dtype=np.float32)
        p[:, 0] = pos[:, 0] - 0.5 * length
        p[:, 1] = pos[:, 1] - (0.0 if sim.periodic_y else float(sim.prm[P_YLO])) - 0.5 * height
        frame.particles.N = n
        frame.particles.position = p
        vel = np.zeros((n, 3), dtype=np.float32)
        vel[:, :2] = sim.velocities()
        frame.particles.velocity = vel
        frame.particles.types = ["disk"]
        frame.particles.typeid = np.zeros(n, dtype=np.uint32)
        frame.particles.diameter = np.full(n, 2.0 * sim.radius, dtype=np.float32)
        inertia = sim.material.inertia * sim.radius**2
        frame.particles.moment_inertia = np.tile(
            np.array([0.0, 0.0, inertia], dtype=np.float32), (n, 1)
        )
        frame.log["particles/spin"] = sim.spins().astype(np.float64)
        frame.log["granflow/time"] = np.array([sim.now])
        frame.log["granflow/collisions_per_particle"] = np.array([sim.collisions_per_particle])
        if not sim.periodic_y:
            frame.log["granflow/upper_wall"] = np.array([sim.upper_wall])
        self._file.append(frame)

    def close(self):
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
