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

import numpy as np
import xarray as xr

from granflow import engine as eg
from granflow.simulation import next_multiple

__all__ = ["BoxRun", "measure_box"]


class BoxRun:
    """A box experiment from a config: settle (equilibrate) for ``run.settle`` collisions per
    particle, then average for ``run.average`` with a sample every ``run.sample_every``. Same
    interface as :class:`granflow.couette.CouetteRun` (``run``, ``results``, checkpoints)."""

    def __init__(self, config, sim=None):
        from granflow.simulation import Simulation

        self.config = config
        self.sim = sim if sim is not None else Simulation.from_config(config)
        self.settle_end = float(config.run.settle)
        self.average_end = float(config.run.settle + config.run.average)
        self.phase = "settle"
        self.window = None
        self.next_sample = math.inf
        self.pk = np.zeros((2, 2))
        self.temps = np.zeros(3)
        self.samples = 0

    @property
    def cpp(self):
        return self.sim.collisions_per_particle

    def run(self, callback=None, checkpoint=None, checkpoint_every=None):
        every = self.config.run.sample_every
        next_checkpoint = (
            math.inf if checkpoint is None else
            next_multiple(self.cpp, checkpoint_every, self.sim.n)
        )  # fmt: skip
        while self.cpp < self.average_end - 0.5 / self.sim.n:
            if self.phase == "settle" and self.cpp >= self.settle_end - 0.5 / self.sim.n:
                self._start_averaging()
            stop = self.settle_end if self.phase == "settle" else self.next_sample
            stop = min(stop, self.average_end)
            step = max(stop - self.cpp, 0.5 / self.sim.n)
            self.sim.run(collisions=step, chunk=step)
            if self.phase == "average" and self.cpp >= self.next_sample - 0.5 / self.sim.n:
                self.pk += self.sim.kinetic_pressure()
                self.temps += np.array(self.sim.temperatures())
                self.samples += 1
                self.next_sample = next_multiple(self.cpp, every, self.sim.n)
            if callback is not None:
                callback(self)
            if self.cpp >= next_checkpoint - 0.5 / self.sim.n:
                checkpoint(self)
                next_checkpoint = next_multiple(self.cpp, checkpoint_every, self.sim.n)
        if self.phase == "settle":
            self._start_averaging()
        return self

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
        every = self.config.run.sample_every
        self.next_sample = next_multiple(self.cpp, every, self.sim.n)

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

    def save_checkpoint(self, path):
        from granflow.couette import save_pickle

        save_pickle(self, path)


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
