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
from granflow.flows.schedule import TimeGrid
from granflow.flows.window import AveragingWindow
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
        material=config.material, seed=config.run.seed, tc=config.run.tc or 0.0,
        angle_bins=config.measure.angle_bins,
    )  # fmt: skip


class BoxRun(Experiment):
    """A box experiment from a config: settle (equilibrate) for ``run.settle`` collisions per
    particle, then average for ``run.average``, with samples at fixed intervals of time (the
    interval of ``run.sample_every`` collisions per particle at the rate measured while
    settling, or ``run.sample_time``). The box is not sheared: the strain lengths do not
    apply. Same interface as :class:`granflow.flows.couette.CouetteRun` (``run``, ``extend``,
    ``results``, checkpoints); every result carries a standard error."""

    def __init__(self, config, sim=None):
        self.config = config
        self.sim = sim if sim is not None else box_simulation_from_config(config)
        self.window = None
        self.pk = np.zeros((2, 2))
        self.temps = np.zeros(3)
        self.energy0 = math.nan
        self._init_schedule()

    def _open_window(self):
        self.energy0 = sum(self.sim.kinetic_energy())
        self.window = AveragingWindow(BOX_SHAPES)
        self.window.open(self._totals())

    def _totals(self):
        sim = self.sim
        c = sim.counts
        return self.window.layout.pack({
            "pk": self.pk, "temps": self.temps, "n_samples": self.samples, "time": sim.now,
            "virial": sim.virial_sum(), "counts": c[[eg.C_PAIR, eg.C_TC]].astype(np.float64),
        })  # fmt: skip

    def _sample(self):
        self.pk += self.sim.kinetic_pressure()
        self.temps += np.array(self.sim.temperatures())
        self.window.sampled(self._totals())

    def results(self) -> xr.Dataset:
        if self.window is None or self.samples == 0:
            raise RuntimeError("no averaging samples yet: run() the averaging phase first")
        ds = _box_dataset(
            self.sim, self.window, self.energy0, self.cpp - self.starts["average"]["cpp"]
        )
        ds["sample_interval"] = ((), self.sample_dt, _a("time between samples", "R / U"))
        ds["tc"] = ((), self.tc, _a("TC duration while averaging", "R / U"))
        what = "Enskog's mean time between a disk's collisions"
        ds["enskog_time"] = ((), self.enskog_time, _a(what, "R / U"))
        ds.attrs.update({f"config.{k}": v for k, v in self.config.flat().items()})
        return ds


BOX_SHAPES = {"pk": (2, 2), "temps": (3,), "n_samples": (), "time": (), "virial": (2, 2),
              "counts": (2,)}  # fmt: skip


class BoxAverages:
    """The box results as a function of the window's sums (ratios of them only)."""

    def __init__(self, sim):
        self.area = sim.area()
        self.n = sim.n

    def __call__(self, s):
        n_s = float(s["n_samples"])
        tau = float(s["time"])
        if not (n_s > 0 and tau > 0):
            raise RuntimeError("no averaging samples yet")
        pk = s["pk"] / n_s
        temps = s["temps"] / n_s
        pc = s["virial"] / (self.area * tau)
        p_tensor = pk + pc
        pressure = 0.5 * (p_tensor[0, 0] + p_tensor[1, 1])
        t1 = 0.5 * (temps[0] + temps[1])
        pair, tc = s["counts"]
        return {
            "pressure_kinetic": pk,
            "pressure_collisional": pc,
            "pressure": pressure,
            "compressibility": pressure / (self.n / self.area * t1),
            "uu": temps[0],
            "vv": temps[1],
            "ww": temps[2],
            "T": float(temps.sum()),
            "collision_rate": 2.0 * pair / (self.n * tau),
            "tc_fraction": tc / pair if pair > 0 else 0.0,
        }


BOX_VARIABLES = {
    "pressure_kinetic": ("kinetic pressure tensor sum m C C / A", "m U^2 / R^2"),
    "pressure_collisional": (
        "collisional pressure tensor sum (r_i - r_j) J_i / (A tau)", "m U^2 / R^2"),
    "pressure": ("pressure (P_xx + P_yy) / 2", "m U^2 / R^2"),
    "compressibility": ("compressibility factor Z = p / (n T_1)", "1"),
    "uu": ("<u'^2>", "U^2"),
    "vv": ("<v'^2>", "U^2"),
    "ww": ("beta R^2 <w'^2>", "U^2"),
    "T": ("granular temperature T (eq. 2)", "U^2"),
    "collision_rate": ("disk-disk collisions per disk per unit time", "U / R"),
    "tc_fraction": ("share of disk-disk collisions made elastic and smooth by the TC guard", "1"),
}  # fmt: skip


def measure_box(sim, collisions: float, sample_every: float = 0.5, callback=None) -> xr.Dataset:
    """Run ``sim`` for at least ``collisions`` per particle, sampling at fixed intervals of
    time (``sample_every`` collisions per particle at Enskog's collision rate of the starting
    state, :func:`granflow.flows.base.enskog_rate`; the window ends at the first sample past
    ``collisions``), and return the time-averaged box measurements with their standard errors
    as an xarray Dataset (engine units, R = m = 1)."""
    from granflow.flows.base import enskog_rate

    if collisions <= 0:
        raise ValueError(f"collisions = {collisions} must be > 0")
    if not 0 < sample_every <= collisions:
        raise ValueError(f"sample_every = {sample_every} must be in (0, collisions]")
    cpp0 = sim.collisions_per_particle
    e0 = sum(sim.kinetic_energy())
    t1 = 0.5 * (float(np.var(sim.u)) + float(np.var(sim.v)))
    dt = sample_every / enskog_rate(sim.n * math.pi / sim.area(), t1)
    state = {"pk": np.zeros((2, 2)), "temps": np.zeros(3), "n": 0}
    window = AveragingWindow(BOX_SHAPES)

    def totals():
        return window.layout.pack({
            "pk": state["pk"], "temps": state["temps"], "n_samples": state["n"],
            "time": sim.now, "virial": sim.virial_sum(),
            "counts": sim.counts[[eg.C_PAIR, eg.C_TC]].astype(np.float64),
        })  # fmt: skip

    window.open(totals())
    grid = TimeGrid(sim.now, dt)
    while state["n"] == 0 or sim.collisions_per_particle < cpp0 + collisions - 0.5 / sim.n:
        sim.run(time_span=max(grid.next - sim.now, 0.0), chunk=1e6)
        if not grid.due(sim.now):
            continue
        grid.advance()
        state["pk"] += sim.kinetic_pressure()
        state["temps"] += np.array(sim.temperatures())
        state["n"] += 1
        window.sampled(totals())
        if callback is not None:
            callback(sim)
    return _box_dataset(sim, window, e0, sim.collisions_per_particle - cpp0)


def _box_dataset(sim, window, e0, collisions):
    import xarray as xr

    est = window.estimate(BoxAverages(sim))
    comp = ["x", "y"]
    data = {}
    for name, (long_name, units) in BOX_VARIABLES.items():
        dims = ("i", "j") if np.ndim(est.value[name]) == 2 else ()
        data[name] = (dims, est.value[name], _a(long_name, units))
        data[f"{name}_err"] = (dims, est.error[name], _a(f"standard error of {name}", units))
    total = window.total()
    n = sim.n
    change = sum(sim.kinetic_energy()) / e0 - 1.0 if e0 > 0 else math.nan
    data["energy_change"] = ((), change, _a("relative change of kinetic energy over the window",
                                            "1"))  # fmt: skip
    data["samples"] = ((), int(total["n_samples"]), _a("number of samples", "1"))
    data["duration"] = ((), float(total["time"]), _a("averaging time", "R / U"))
    tc_name = "collisions made elastic by the TC model"
    data["tc_elastic_collisions"] = ((), int(total["counts"][1]), _a(tc_name, "1"))
    data["error_records"] = ((), est.records, _a("records of the averaging window", "1"))
    area = sim.area()
    return xr.Dataset(
        data,
        coords={"i": comp, "j": comp},
        attrs={
            "particles": n,
            "solid_fraction": n * math.pi / area,
            "number_density": n / area,
            "collisions_per_particle": collisions,
            "errors_reliable": int(
                all(bool(np.all(est.reliable[k])) for k in ("pressure", "T", "compressibility"))
            ),
        },
    )


def _a(long_name: str, units: str) -> dict[str, str]:
    return {"long_name": long_name, "units": units}
