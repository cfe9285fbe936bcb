"""Walled cells for the tests of the engine's cell grids (a grid moving as a whole, sliding
rows): disks between walls, and the check that two runs made the same collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granflow import engine as eg
from granflow.config import Material
from granflow.initial import perturbed_square_lattice
from granflow.simulation import Simulation

GENERIC = Material(restitution=0.9, tangential_restitution=0.3, friction=0.2, inertia=0.4,
                   wall_restitution=0.85)  # fmt: skip
ROUGH_B = Material(restitution=0.6, tangential_restitution=0.0, wall_restitution=0.8)


def walled(n, nu, wall_speed, material, wall, seed, aspect=1.0, **grid):
    """n disks at solid fraction nu between walls (the upper one moving at ``wall_speed``),
    u about the linear profile; ``grid``: the cell grid's motion (``grid_speed``,
    ``grid_shear``), or ``height_capacity``."""
    rng = np.random.default_rng(seed)
    length = math.sqrt(n * math.pi / (nu * aspect))
    height = aspect * length
    x, y = perturbed_square_lattice(n, length, height, 1.0, rng)
    u = wall_speed * y / height + 0.3 * rng.standard_normal(n)
    v = 0.3 * rng.standard_normal(n)
    w = 0.3 * rng.standard_normal(n)
    return Simulation(x, y, u, v, w, lx=length, ly=height, periodic_y=False, material=material,
                      wall_type=wall, y_lo=0.0, y_hi=height, wall_speed=wall_speed,
                      **grid)  # fmt: skip


def assert_same_run(a, b, tol=1e-6):
    """``a`` and ``b`` made the same collisions: the same counts, time, positions (modulo L)
    and velocities, wall impulses, wall work and dissipation but for round-off; a missed or
    wrong collision is O(1)."""
    for c in (eg.C_PAIR, eg.C_WALL_LO, eg.C_WALL_HI):
        assert a.counts[c] == b.counts[c]
    assert a.now == pytest.approx(b.now, rel=1e-9)
    pa, pb = a.positions(), b.positions()
    dx = pa[:, 0] - pb[:, 0]
    dx -= a.lx * np.round(dx / a.lx)
    assert np.abs(dx).max() < tol and np.abs(pa[:, 1] - pb[:, 1]).max() < tol
    for name in ("u", "v", "w"):
        assert np.abs(getattr(a, name) - getattr(b, name)).max() < tol
    walls = [eg.A_LO_X, eg.A_LO_Y, eg.A_HI_X, eg.A_HI_Y, eg.A_WALL_WORK, eg.A_DISS]
    np.testing.assert_allclose(a.acc[walls], b.acc[walls], rtol=1e-6, atol=1e-9)
