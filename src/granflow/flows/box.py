"""Measurements in the fully periodic box: temperatures, the pressure tensor, collision rates.

The pressure tensor has a kinetic (streaming) part, the time average of
``P^k = sum_i m C_i C_i / A`` over sampling times (``C`` the velocity relative to the mean), and
a collisional part from the impulse virial accumulated in the event loop,
``P^c = sum_collisions (r_i - r_j) J_i / (A tau)`` over the window ``tau`` (Allen & Tildesley,
"Computer simulation of liquids", section 2.4, for hard bodies). Both are positive in
compression. For elastic disks in equilibrium ``Z = p / (n T_1) = 1 + P^c / (n T_1)``, with
``p`` the mean of the diagonal, ``n = N / A`` and ``T_1 = m <u'^2>`` the kinetic energy per
translational degree of freedom times two; compare
:func:`granflow.theory.hard_disk_compressibility`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from granflow import engine as eg
from granflow.flows.base import Experiment
from granflow.flows.box_cell import BoxCell
from granflow.initial import maxwellian_velocities, random_box_positions, spatial_order
from granflow.sections import Material
from granflow.simulation import Simulation

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["BoxRun", "box_simulation", "box_simulation_from_config", "measure_box"]


def box_simulation(particles, solid_fraction, *, aspect=1.0, temperature=1.0, material=None,
                   seed=1, tc=0.0, angle_bins=0) -> Simulation:  # fmt: skip
    """N disks at solid fraction ``nu`` in a fully periodic box of aspect ``Ly / Lx``: a random
    non-overlapping start and Maxwellian velocities with zero total momentum (the settings are
    validated as ``[cell]`` of ``kind = "box"``)."""
    material = material or Material()
    cell = BoxCell(kind="box", particles=particles, solid_fraction=solid_fraction,
                   aspect=aspect, temperature=temperature)  # fmt: skip
    rng = np.random.default_rng(seed)
    lx, ly = cell.lx, cell.ly
    radius = Simulation.radius
    x, y = random_box_positions(particles, lx, ly, radius, rng)
    order = spatial_order(x, y, 2.0 * radius)
    x, y = x[order], y[order]
    u, v, w = maxwellian_velocities(particles, temperature, material.inertia, 1.0, rng)
    return Simulation(x, y, u, v, w, lx=lx, ly=ly, periodic_y=True, material=material, tc=tc,
                      angle_bins=angle_bins, bulk=(-math.inf, math.inf))  # fmt: skip


def box_simulation_from_config(config) -> Simulation:
    """The box a validated config describes."""
    cell = config.cell
    return box_simulation(
        cell.particles, cell.solid_fraction, aspect=cell.aspect, temperature=cell.temperature,
        material=config.material, seed=config.run.seed, tc=config.run.tc,
        angle_bins=config.measure.angle_bins,
    )  # fmt: skip


class BoxRun(Experiment):
    """A box experiment from a config: settle (equilibrate) for ``run.settle`` collisions per
    particle, then average for ``run.average`` with a sample every ``run.sample_every``. Same
    interface as :class:`granflow.flows.couette.CouetteRun` (``run``, ``results``, checkpoints)."""

    def __init__(self, config, sim=None):
        self.config = config
        self.sim = sim if sim is not None else box_simulation_from_config(config)
        self.settle_end = float(config.run.settle)
        self.average_end = float(config.run.settle + config.run.average)
        self.phase = "settle"
        self.window = None
        self.next_sample = math.inf
        self.pk = np.zeros((2, 2))
        self.temps = np.zeros(3)
        self.samples = 0

    def _stops(self):
        return [self.next_sample] if self.phase == "average" else []

    def _after_step(self):
        if self.phase == "average" and self.reached(self.next_sample):
            self.pk += self.sim.kinetic_pressure()
            self.temps += np.array(self.sim.temperatures())
            self.samples += 1
            self.next_sample = self.next_mark(self.config.run.sample_every)

    def _start_averaging(self):
        self.phase = "average"
        sim = self.sim
        self.window = {
            "time": sim.now,
            "cpp": self.cpp,
            "virial": sim.virial_sum(),
            "pair": int(sim.counts[eg.C_PAIR]),
            "energy": sum(sim.kinetic_energy()),
        }
        self.next_sample = self.next_mark(self.config.run.sample_every)

    def results(self) -> xr.Dataset:
        if self.window is None or self.samples == 0:
            raise RuntimeError("no averaging samples yet: run() the averaging phase first")
        w = self.window
        ds = _box_dataset(self.sim, self.pk / self.samples, self.temps / self.samples,
                          self.sim.now - w["time"], self.sim.virial_sum() - w["virial"],
                          int(self.sim.counts[eg.C_PAIR]) - w["pair"], w["energy"],
                          self.samples, self.cpp - w["cpp"])  # fmt: skip
        ds.attrs.update({f"config.{k}": v for k, v in self.config.flat().items()})
        return ds


def measure_box(sim, collisions: float, sample_every: float = 0.5, callback=None) -> xr.Dataset:
    """Run ``sim`` for ``collisions`` per particle, sampling every ``sample_every``, and return
    the time-averaged box measurements as an xarray Dataset (engine units, R = m = 1)."""
    if collisions <= 0:
        raise ValueError(f"collisions = {collisions} must be > 0")
    if not 0 < sample_every <= collisions:
        raise ValueError(f"sample_every = {sample_every} must be in (0, collisions]")
    vir0 = sim.virial_sum()
    t0 = sim.now
    c0 = int(sim.counts[eg.C_PAIR])
    cpp0 = sim.collisions_per_particle
    e0 = sum(sim.kinetic_energy())
    pk = np.zeros((2, 2))
    temps = np.zeros(3)
    samples = 0
    target = cpp0 + collisions
    while sim.collisions_per_particle < target - 1e-12:
        step = min(sample_every, target - sim.collisions_per_particle)
        sim.run(collisions=step, chunk=step)
        pk += sim.kinetic_pressure()
        temps += np.array(sim.temperatures())
        samples += 1
        if callback is not None:
            callback(sim)
    return _box_dataset(sim, pk / samples, temps / samples, sim.now - t0,
                        sim.virial_sum() - vir0, int(sim.counts[eg.C_PAIR]) - c0, e0, samples,
                        collisions)  # fmt: skip


def _box_dataset(sim, pk, temps, tau, virial, pair, e0, samples, collisions):
    import xarray as xr  # (not before the results: the run starts sooner)

    area = sim.area()
    n = sim.n
    pc = virial / (area * tau) if tau > 0 else np.full((2, 2), np.nan)
    p_tensor = pk + pc
    pressure = 0.5 * (p_tensor[0, 0] + p_tensor[1, 1])
    t1 = 0.5 * (temps[0] + temps[1])
    number_density = n / area
    comp = ["x", "y"]
    ds = xr.Dataset(
        {
            "pressure_kinetic": (
                ("i", "j"),
                pk,
                _a("kinetic pressure tensor sum m C C / A", "m U^2 / R^2"),
            ),
            "pressure_collisional": (
                ("i", "j"),
                pc,
                _a("collisional pressure tensor sum (r_i - r_j) J_i / (A tau)", "m U^2 / R^2"),
            ),
            "pressure": ((), pressure, _a("pressure (P_xx + P_yy) / 2", "m U^2 / R^2")),
            "compressibility": (
                (),
                pressure / (number_density * t1),
                _a("compressibility factor Z = p / (n T_1)", "1"),
            ),
            "uu": ((), temps[0], _a("<u'^2>", "U^2")),
            "vv": ((), temps[1], _a("<v'^2>", "U^2")),
            "ww": ((), temps[2], _a("beta R^2 <w'^2>", "U^2")),
            "T": ((), temps.sum(), _a("granular temperature T (eq. 2)", "U^2")),
            "collision_rate": (
                (),
                2.0 * pair / (n * tau) if tau > 0 else math.nan,
                _a("disk-disk collisions per disk per unit time", "U / R"),
            ),
            "energy_change": (
                (),
                sum(sim.kinetic_energy()) / e0 - 1.0 if e0 > 0 else math.nan,
                _a("relative change of kinetic energy over the window", "1"),
            ),
            "samples": ((), samples, _a("number of samples", "1")),
            "duration": ((), tau, _a("averaging time", "R / U")),
        },
        coords={"i": comp, "j": comp},
        attrs={
            "particles": n,
            "solid_fraction": n * math.pi / area,
            "number_density": number_density,
            "collisions_per_particle": collisions,
        },
    )
    return ds


def _a(long_name: str, units: str) -> dict[str, str]:
    return {"long_name": long_name, "units": units}
