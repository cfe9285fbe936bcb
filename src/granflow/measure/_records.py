"""The disks as the measurements read them: the engine's own records (private).

The compiled measurements read the engine's disk records directly (``state[S_KIN]``, columns
``K_*`` of :mod:`granflow.engine`): each disk is stored at its own time t, and its centre at
a common time T is ``x + u (T - t)``, computed inside the kernels as
:func:`granflow.engine.synchronized` does, so a sample allocates nothing. Arrays of centres
and velocities given by a caller are first written into records of their own (:func:`records`,
with t = T = 0), so that one compiled path serves both.

``wrap_x`` and ``wrap_y`` are the periods the centres are wrapped into (``x - L floor(x / L)``,
as ``Simulation.positions`` does), 0 for none.
"""

from __future__ import annotations

import math

import numpy as np

from granflow._jit import njit
from granflow.engine import K_SIZE, K_U, K_V, K_W, K_X, K_Y

__all__ = ["centre", "records"]


def records(x, y, u=None, v=None, w=None):
    """Disk records holding the given centres and velocities (None: 0) at t = 0."""
    n = y.shape[0]
    kin = np.zeros((n, K_SIZE))
    for col, values in ((K_X, x), (K_Y, y), (K_U, u), (K_V, v), (K_W, w)):
        if values is not None:
            kin[:, col] = values
    return kin


@njit
def centre(x, y, u, v, t, now, wrap_x, wrap_y):
    """Centre at time ``now`` of a disk stored at ``(x, y)`` at time ``t`` moving at ``(u, v)``,
    each coordinate wrapped into its period (> 0). Scalars only: the kernels read the records
    themselves, since a call passing an array costs more than this work (measured)."""
    dt = now - t
    if dt != 0.0:  # (records of given centres: the centres exactly, whatever the velocities)
        x += u * dt
        y += v * dt
    if wrap_x > 0.0:
        x -= wrap_x * math.floor(x / wrap_x)
    if wrap_y > 0.0:
        y -= wrap_y * math.floor(y / wrap_y)
    return x, y
