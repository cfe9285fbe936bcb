"""Trajectories in GSD (HOOMD schema), which OVITO, freud and HOOMD read directly.

Each frame stores the disk centres (in a box centred on the origin, as the schema asks: the
Couette cell's walls are at y = -H/2 and y = +H/2), velocities, diameters (2R) and moments of
inertia; the spins, which 2-D HOOMD has no field for, go in the frame log as
``particles/spin``, and the wall positions and time as ``granflow/*`` log entries. Positions in
GSD are single precision: use :meth:`granflow.simulation.Simulation.save` for exact states.

A run that resumes from a checkpoint first drops the frames written after it
(:func:`keep_frames_through`), so the trajectory goes on as if the run had never stopped.
"""

from __future__ import annotations

import gsd.fl
import gsd.hoomd
import numpy as np

from granflow.engine import P_YLO
from granflow.errors import GranflowError
from granflow.io import atomic_path

__all__ = ["GsdWriter", "keep_frames_through"]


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

    def flush(self):
        """Write the frames appended so far to the file (before a checkpoint: a run resumed
        from it finds every frame up to it)."""
        self._file.flush()

    def close(self):
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def keep_frames_through(path, step) -> int:
    """Drop the frames of the GSD file at ``path`` whose step is beyond ``step`` (frames written
    after a checkpoint at ``step``); the file is rewritten atomically, chunk by chunk, only if
    there are any. Returns the number of frames kept."""
    try:
        with gsd.fl.open(str(path), mode="r") as src:
            nframes = src.nframes
            steps = [_step(src, k) for k in range(nframes)]
            keep = 0
            while keep < nframes and steps[keep] <= step:
                keep += 1
            if keep == nframes:
                return keep
            names = src.find_matching_chunk_names("")
            with atomic_path(path) as tmp:
                with gsd.fl.open(str(tmp), mode="w", application=src.application,
                                 schema=src.schema,
                                 schema_version=src.schema_version) as dst:  # fmt: skip
                    for k in range(keep):
                        for name in names:
                            if src.chunk_exists(k, name):
                                dst.write_chunk(name, src.read_chunk(k, name))
                        dst.end_frame()
    except (RuntimeError, OSError, ValueError, KeyError) as err:
        raise GranflowError(f"{path}: the trajectory cannot be read ({err}); move it away to "
                            "resume without its earlier frames") from None  # fmt: skip
    return keep


def _step(f, frame):
    """A frame's ``configuration/step`` (a frame without it has frame 0's, as in HOOMD)."""
    for k in (frame, 0):
        if f.chunk_exists(k, "configuration/step"):
            return int(f.read_chunk(k, "configuration/step")[0])
    return 0
