"""Measurements in the fully periodic box: temperatures, the pressure tensor, collision rates.

The pressure tensor has a kinetic (streaming) part, the time average of
``P^k = sum_i m C_i C_i / A`` over sampling times (``C`` the velocity relative to the mean), and
a collisional part from the impulse virial accumulated in the event loop,
``P^c = sum_collisions (r_i - r_j) J_i / (A tau)`` over the window ``tau`` (Allen & Tildesley,
"Computer simulation of liquids", section 2.4, for hard bodies). Both are positive in
compression. For elastic disks in equilibrium ``Z = p / (n T_1) = 1 + P^c / (n T_1)``, with
``p`` the mean of the diagonal, ``n = N / A`` and ``T_1 = m <u'^2>`` the kinetic energy per
translational degree of freedom times two; compare :func:`granflow.theory.hard_disk_compressibility`.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from granflow import engine as eg

__all__ = ["measure_box"]


def measure_box(sim, collisions: float, sample_every: float = 0.5, callback=None) -> xr.Dataset:
    """Run ``sim`` for ``collisions`` per particle, sampling every ``sample_every``, and return
    the time-averaged box measurements as an xarray Dataset (engine units, R = m = 1)."""
    if collisions <= 0:
        raise ValueError(f"collisions = {collisions} must be > 0")
    if not 0 < sample_every <= collisions:
        raise ValueError(f"sample_every = {sample_every} must be in (0, collisions]")
    area = sim.area()
    n = sim.n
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
    tau = sim.now - t0
    pk /= samples
    temps /= samples
    pc = (sim.virial_sum() - vir0) / (area * tau) if tau > 0 else np.full((2, 2), np.nan)
    p_tensor = pk + pc
    pressure = 0.5 * (p_tensor[0, 0] + p_tensor[1, 1])
    t1 = 0.5 * (temps[0] + temps[1])
    number_density = n / area
    pair = int(sim.counts[eg.C_PAIR]) - c0
    comp = ["x", "y"]
    ds = xr.Dataset(
        {
            "pressure_kinetic": (("i", "j"), pk, _a("kinetic pressure tensor sum m C C / A",
                                                     "m U^2 / R^2")),
            "pressure_collisional": (("i", "j"), pc, _a(
                "collisional pressure tensor sum (r_i - r_j) J_i / (A tau)", "m U^2 / R^2")),
            "pressure": ((), pressure, _a("pressure (P_xx + P_yy) / 2", "m U^2 / R^2")),
            "compressibility": ((), pressure / (number_density * t1),
                                _a("compressibility factor Z = p / (n T_1)", "1")),
            "uu": ((), temps[0], _a("<u'^2>", "U^2")),
            "vv": ((), temps[1], _a("<v'^2>", "U^2")),
            "ww": ((), temps[2], _a("beta R^2 <w'^2>", "U^2")),
            "T": ((), temps.sum(), _a("granular temperature T (eq. 2)", "U^2")),
            "collision_rate": ((), 2.0 * pair / (n * tau) if tau > 0 else math.nan,
                               _a("disk-disk collisions per disk per unit time", "U / R")),
            "energy_change": ((), sum(sim.kinetic_energy()) / e0 - 1.0 if e0 > 0 else math.nan,
                              _a("relative change of kinetic energy over the window", "1")),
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
