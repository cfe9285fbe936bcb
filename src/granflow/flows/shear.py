"""Uniform simple shear: rough inelastic disks between Lees-Edwards images, with no walls.

The box (Lx x Ly, periodic in x) is sheared at the rate gamma by its images: the image of the
box above is shifted by ``gamma Ly t`` in x and moves at ``gamma Ly`` (the engine's
Lees-Edwards images, :mod:`granflow.engine`). The mean flow is ``u = gamma (y - Ly/2)``
throughout, the flow the paper's type-B walls were meant to approximate (section 2), so every
measurement is a bulk one: no wall layers, no slip.

Measurements (while averaging, about every ``run.sample_every`` collisions per disk)
-------------------------------------------------------------------------------------
* Strip profiles over y, as for the Couette cell (section 2, eq. 1 and 2; the strips of
  :class:`granflow.measure.strips.StripProfiles`, periodic in y), of the *peculiar* velocities
  ``C = (u - gamma (y - Ly/2), v)``: the temperature is never the lab frame's spread, which
  would count the mean shear across a strip. ``u`` is the lab-frame mean, the imposed flow at
  the strip centre plus the measured mean of C_x (``u_peculiar``).
* Stresses, in the Couette cell's units and signs (``rho_p U^2``, ``rho_p = m / (pi R^2)``;
  ``sigma_xy = -P_yx > 0`` for gamma > 0): the kinetic part ``P^k = sum m C C / A`` from the
  samples and the collisional part ``P^c = sum (r_i - r_j) J_i / (A t)`` from the event loop
  (with the image's separation for a pair across the sliding edge), per strip (``sxy``,
  ``syy``, the line of centres shared among the strips it crosses) and for the whole box
  (``sigma_xy``, ``sigma_yy``, ``f_xy = sigma_xy / gamma^2``, ``f_yy``: eq. 7 with R = 1).
* Energy: the shear work ``shear_work_rate = sigma_xy gamma`` (per unit area) and the
  collisional dissipation ``dissipation_rate``; in a steady state they balance
  (``d/dt sum m C^2 / 2 = -P_xy gamma A - dissipation``, exact for hard disks). The work done
  at the sliding edge itself, ``boundary_work_rate``, is measured too: it is the same work,
  counted where it enters.
* The bulk temperature ``T_bulk``, the partition ``uu_scaled = <u'^2> / (gamma R)^2`` ... (the
  Couette cell's ``<u'^2> / (U R / H)^2``, figure 7), S and S' (eq. 4, 5), the collision-angle
  distribution P(theta) (section 6) and the velocity distributions (section 4).

The samples are taken at equal intervals of *time* (``run.sample_every`` collisions per disk at
the collision rate of the settling phase), not at the collision that ends a budget: a state
seen just after a collision holds a pair with its fresh velocities and weights every flight
alike whatever its length, which biases the kinetic stress by O(1/N) (measured: the energy
balance off by 6 of its standard errors, 0.07 %, over strains of 4500 with 300 disks).

Every averaged value ``<name>`` has an error bar ``<name>_err``: the samples are correlated,
so the errors are blocking estimates (:mod:`granflow.measure.blocking`) propagated by a
jackknife over blocks into every derived quantity.

Units: R = m = 1; U is the velocity unit the shear rate is given in (``cell.shear_rate`` in
U/R). Hard disks have no velocity scale of their own: the results scale exactly as gamma
(velocities) and gamma^2 (temperatures, stresses, f_ij unchanged).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr

from granflow import engine as eg
from granflow.flows.base import Experiment, add_scalars, merge_measurements
from granflow.flows.couette import ConvergenceWarning
from granflow.flows.shear_cell import ShearCell
from granflow.initial import maxwellian_velocities, random_box_positions, spatial_order
from granflow.measure.blocking import TimeSeries, jackknife, least_squares_slope
from granflow.measure.distributions import CollisionAngleHistogram, VelocityDistribution
from granflow.measure.strips import StripProfiles
from granflow.sections import Material
from granflow.simulation import Simulation

__all__ = ["ShearRun", "shear_simulation", "shear_simulation_from_config"]

STRESS_TO_PAPER = math.pi  # sigma / (rho_p U^2) per (m U^2 / R^2) with m = R = 1
START_TEMPERATURE = 1.0  # <u'^2> = <v'^2> of the random start about the mean flow, in (gamma R)^2
HISTORY_EVERY = 1.0  # collisions per disk between the settling phase's records
# the per-strip sums of the profiles (granflow.measure.strips): w, w u, w v, w omega, w u^2,
# w v^2, w omega^2, w u v, with w the area fraction and u the peculiar velocity
_W, _U, _V, _O, _UU, _VV, _OO, _UV = range(8)
# the whole box's sums at a sample: C_x, v, omega, C_x^2, v^2, omega^2, C_x v
_BULK = ("cu", "v", "w", "cuu", "vv", "ww", "cuv")
# what accumulates over an interval: the virial, dissipation, boundary work, pair collisions
_FLUX = ("vir_xx", "vir_xy", "vir_yx", "vir_yy", "diss", "work", "pairs")


def shear_simulation(particles, solid_fraction, shear_rate, *, aspect=1.0, material=None,
                     seed=1, tc=0.0, angle_bins=0) -> Simulation:  # fmt: skip
    """N disks at solid fraction ``nu`` in a box of aspect ``Ly / Lx`` sheared at
    ``shear_rate`` by Lees-Edwards images: a random non-overlapping start (that of the box),
    velocities ``u = gamma (y - Ly/2)`` plus Maxwellian fluctuations of
    ``<u'^2> = <v'^2> = (gamma R)^2`` with no mean, and spins at equipartition (the settings
    are validated as ``[cell]`` of ``kind = "shear"``)."""
    material = material or Material()
    cell = ShearCell(kind="shear", particles=particles, solid_fraction=solid_fraction,
                     aspect=aspect, shear_rate=shear_rate)  # fmt: skip
    rng = np.random.default_rng(seed)
    lx, ly, gamma = cell.lx, cell.ly, cell.shear_rate
    radius = Simulation.radius
    x, y = random_box_positions(particles, lx, ly, radius, rng)
    order = spatial_order(x, y, 2.0 * radius)
    x, y = x[order], y[order]
    temperature = START_TEMPERATURE * (gamma * radius) ** 2
    u, v, w = maxwellian_velocities(particles, temperature, material.inertia, radius, rng)
    u = u + gamma * (y - 0.5 * ly)
    sim = Simulation(x, y, u, v, w, lx=lx, ly=ly, periodic_y=True, material=material, tc=tc,
                     angle_bins=angle_bins, bulk=(-math.inf, math.inf),
                     shear_rate=gamma)  # fmt: skip
    sim.prm[eg.P_YHI] = ly  # the strips of the collisional stress span [0, Ly)
    return sim


def shear_simulation_from_config(config) -> Simulation:
    """The sheared box a validated config describes."""
    cell = config.cell
    return shear_simulation(
        cell.particles, cell.solid_fraction, cell.shear_rate, aspect=cell.aspect,
        material=config.material, seed=config.run.seed, tc=config.run.tc,
    )  # fmt: skip


class ShearRun(Experiment):
    """A shear experiment from a config: settle for ``run.settle`` collisions per disk, then
    average for ``run.average`` with a sample every ``run.sample_every`` (the distributions
    every ``measure.every``). Same interface as :class:`granflow.flows.couette.CouetteRun`
    (``run``, ``results``, checkpoints)."""

    def __init__(self, config, sim: Simulation | None = None):
        self.config = config
        self.sim = sim if sim is not None else shear_simulation_from_config(config)
        run, meas = config.run, config.measure
        self.gamma = self.sim.shear_rate
        self.lx = self.sim.lx
        self.ly = float(self.sim.prm[eg.P_LY])
        self.settle_end = float(run.settle)
        self.average_end = float(run.settle + run.average)
        self.phase = "settle"
        beta = config.material.inertia
        self.nstrips = run.strips
        self.profiles = StripProfiles(self.ly, run.strips, beta=beta, periodic=True)
        self.velocity = VelocityDistribution(meas.velocity_bins, meas.velocity_x_max, beta=beta)
        self.angles = CollisionAngleHistogram(meas.angle_bins)
        self.series = {
            "strips": TimeSeries(columns=8 * run.strips),
            "strip_vir": TimeSeries(columns=4 * run.strips),
            "bulk": TimeSeries(columns=len(_BULK)),
            "flux": TimeSeries(columns=len(_FLUX)),
            "angles": TimeSeries(columns=meas.angle_bins),
        }
        self.history = {"cpp": [], "T": []}
        self.next_record = HISTORY_EVERY
        self.converged_at = math.nan
        self.window = None
        self.last = None  # the accumulators at the last sample
        self.next_sample = math.inf  # the time of the next sample
        self.sample_dt = math.nan  # the time between samples
        self.samples_taken = 0
        self.next_distribution = math.inf
        self.stats_at_end = None

    # ------------------------------------------------------------------ running
    def _stops(self):
        if self.phase == "settle":
            return [self.next_record]
        return []  # the samples are timed: _advance stops at them

    def _advance(self, step):
        if self.phase == "average":
            self.sim.run(collisions=step, time_span=self.next_sample - self.sim.now, chunk=step)
        else:
            self.sim.run(collisions=step, chunk=step)

    def _after_step(self):
        if self.phase == "settle" and self.reached(self.next_record):
            self.history["cpp"].append(self.cpp)
            self.history["T"].append(sum(self.sim.temperatures()))
            self.next_record = self.next_mark(HISTORY_EVERY)
        if self.phase == "average" and self.sim.now >= self.next_sample:
            self._sample()
            self.samples_taken += 1
            self.next_sample = self.window["time"] + (self.samples_taken + 1) * self.sample_dt

    def run(self, callback=None, checkpoint=None, checkpoint_every=None):
        super().run(callback, checkpoint, checkpoint_every)
        self.stats_at_end = self.sim.stats()
        return self

    def _converged(self):
        """The temperature steady over the last fifth of the settling phase (at least 20
        collisions per disk): the drift of a straight-line fit across it is below three of its
        standard errors or below 2 % (the Couette cell's rule for the kinetic energy)."""
        cpp = np.asarray(self.history["cpp"])
        temps = np.asarray(self.history["T"])
        span = max(0.2 * self.settle_end, 20.0)
        if cpp.size < 8 or cpp[-1] - cpp[0] < span:
            return False
        sel = cpp >= cpp[-1] - span
        x, t = cpp[sel], temps[sel]
        if t.size < 4 or x.var() == 0.0:
            return False
        slope, intercept = np.polyfit(x, t, 1)
        resid = t - (slope * x + intercept)
        se = math.sqrt(resid.var(ddof=2) / (t.size * x.var()))
        drift = abs(slope) * np.ptp(x)
        return drift <= max(3.0 * se * np.ptp(x), 0.02 * abs(t.mean()))

    def _start_averaging(self):
        self.phase = "average"
        sim = self.sim
        if self._converged():
            self.converged_at = self.cpp
        else:
            warnings.warn(
                f"the temperature was still drifting after {self.cpp:.0f} collisions per "
                "particle; the averages may not be steady: raise run.settle",
                ConvergenceWarning,
                stacklevel=3,
            )
        sim.iprm[eg.IP_NSTRIP] = self.nstrips
        sim.strip_vir = np.zeros((self.nstrips, 4))
        sim.iprm[eg.IP_NANGLE] = self.angles.bins
        sim.angle_hist = np.zeros(self.angles.bins, dtype=np.int64)
        self.window = {"time": sim.now, "cpp": self.cpp, "acc": sim.acc.copy(),
                       "counts": sim.counts.copy()}  # fmt: skip
        self.last = self._totals()
        # samples every run.sample_every collisions a disk at the settling phase's rate (without
        # settling, at the equilibrium collision rate of the start)
        if self.cpp > 0.0 and sim.now > 0.0:
            per_collision = sim.now / self.cpp
        else:
            freq = _collision_frequency(sim)
            per_collision = 1.0 / freq if freq > 0.0 else 1.0
        self.sample_dt = self.config.run.sample_every * per_collision
        self.next_sample = sim.now + self.sample_dt
        self.next_distribution = self.cpp

    def _totals(self):
        """What the event loop has accumulated so far, for the increments of an interval."""
        sim = self.sim
        a = sim.acc
        flux = np.array([a[eg.A_VIR_XX], a[eg.A_VIR_XY], a[eg.A_VIR_YX], a[eg.A_VIR_YY],
                         a[eg.A_DISS], a[eg.A_LE_WORK], float(sim.counts[eg.C_PAIR])])  # fmt: skip
        return sim.now, flux, sim.strip_vir.copy(), sim.angle_hist.copy()

    def _sample(self):
        sim = self.sim
        pos = sim.positions()
        x, y = pos[:, 0], pos[:, 1]
        cu = sim.u - sim.streaming_velocity(y)
        v, w = sim.v.copy(), sim.w.copy()
        self.profiles.accumulate(x, y, cu, v, w, self.lx, self.ly)
        sums, area, _, _ = self.profiles._sample(y, cu, v, w, self.lx, self.ly)
        now, flux, strip_vir, angle_hist = self._totals()
        then, flux0, strip_vir0, angle_hist0 = self.last
        self.last = (now, flux, strip_vir, angle_hist)
        dt = now - then
        self.series["strips"].append(sums.reshape(-1))
        self.series["strip_vir"].append(((strip_vir - strip_vir0) / area[:, None]).reshape(-1), dt)
        self.series["bulk"].append(
            np.array([cu.sum(), v.sum(), w.sum(), cu @ cu, v @ v, w @ w, cu @ v])
        )
        self.series["flux"].append(flux - flux0, dt)
        self.series["angles"].append((angle_hist - angle_hist0).astype(np.float64))
        if self.reached(self.next_distribution):
            self.next_distribution = self.cpp + self.config.measure.every
            snap = self.profiles.instantaneous(y, cu, v, w, self.lx, self.ly)
            self.velocity.accumulate_strips(y, cu, v, w, snap)

    # ------------------------------------------------------------------ results
    def _profile_values(self, strips, vir):
        """The profiles (paper units) from the means of the per-sample sums, in the rows of
        ``_PROFILE_NAMES``; works on the jackknife's replicates too (a leading axis of
        blocks)."""
        ns = self.nstrips
        s = strips.reshape((*strips.shape[:-1], ns, 8))
        area = self.lx * self.ly * np.diff(self.profiles.edges_over_H)
        w = s[..., _W]
        cu, cv, co = (s[..., k] / w for k in (_U, _V, _O))
        uu = s[..., _UU] / w - cu * cu
        vv = s[..., _VV] / w - cv * cv
        ww = self.config.material.inertia * (s[..., _OO] / w - co * co)
        pk_xy = (s[..., _UV] - cu * s[..., _V] - cv * s[..., _U] + cu * cv * w) / area
        pk_yy = (s[..., _VV] - 2.0 * cv * s[..., _V] + cv * cv * w) / area
        pc = vir.reshape((*vir.shape[:-1], ns, 4))
        pc_yx, pc_yy = pc[..., 2], pc[..., 3]
        y = self.profiles.y_over_H * self.ly
        u = self.gamma * (y - 0.5 * self.ly) + cu
        sxy = -STRESS_TO_PAPER * (pk_xy + pc_yx)
        syy = STRESS_TO_PAPER * (pk_yy + pc_yy)
        rows = (math.pi * w / area, u, uu + vv + ww, uu, vv, ww, sxy, syy,
                STRESS_TO_PAPER * pk_xy, STRESS_TO_PAPER * pk_yy,
                STRESS_TO_PAPER * pc_yx, STRESS_TO_PAPER * pc_yy, co)  # fmt: skip
        return np.stack(rows, axis=-2)

    def _bulk_values(self, bulk, flux):
        """The scalars (paper units) from the means of the whole box's sums and of the
        interval increments (per unit time), in the order of ``_BULK_NAMES``."""
        n = self.sim.n
        area = self.lx * self.ly
        g = self.gamma
        b = dict(zip(_BULK, np.moveaxis(bulk, -1, 0), strict=True))
        f = dict(zip(_FLUX, np.moveaxis(flux, -1, 0), strict=True))
        cu, cv, co = b["cu"] / n, b["v"] / n, b["w"] / n
        uu = b["cuu"] / n - cu * cu
        vv = b["vv"] / n - cv * cv
        ww = self.config.material.inertia * (b["ww"] / n - co * co)
        temp = uu + vv + ww
        pk_xy = (b["cuv"] - n * cu * cv) / area
        pk_yy = (b["vv"] - n * cv * cv) / area
        pc_yx = f["vir_yx"] / area
        pc_yy = f["vir_yy"] / area
        sxy = -STRESS_TO_PAPER * (pk_xy + pc_yx)
        syy = STRESS_TO_PAPER * (pk_yy + pc_yy)
        diss = STRESS_TO_PAPER * f["diss"] / area
        return np.stack([
            temp, uu, vv, ww, uu / g**2, vv / g**2, ww / g**2, -co / g,
            sxy, syy, sxy / g**2, syy / g**2, sxy / syy,
            -STRESS_TO_PAPER * pk_xy / sxy, STRESS_TO_PAPER * pk_yy / syy,
            2.0 * g / np.sqrt(temp), 2.0 * g / np.sqrt(uu + vv),
            sxy * g, diss, STRESS_TO_PAPER * f["work"] / area, sxy * g - diss,
            2.0 * f["pairs"] / n,
        ], axis=-1)  # fmt: skip

    def results(self) -> xr.Dataset:
        """The ``results.nc`` Dataset: profiles over ``y``, the bulk scalars, P(theta), the
        velocity distributions, each averaged value with its error ``<name>_err``."""
        if self.window is None or self.profiles.n_samples < 2:
            raise RuntimeError("too few averaging samples: run() the averaging phase first")
        sim = self.sim
        tau = sim.now - self.window["time"]
        if tau <= 0.0:
            raise RuntimeError(
                "the averaging phase spans no time (the disks stopped moving: inelastic "
                "collapse?); set run.tc > 0"
            )
        ser = self.series
        prof = jackknife(self._profile_values, ser["strips"], ser["strip_vir"])
        bulk = jackknife(self._bulk_values, ser["bulk"], ser["flux"])
        y = self.profiles.y_over_H * self.ly
        slope = jackknife(
            lambda s, v: least_squares_slope(y, self._profile_values(s, v)[..., 1, :]),
            ser["strips"], ser["strip_vir"],
        )  # fmt: skip

        ds = self.profiles.to_dataset()
        for name in ("pk_xx", "pk_xy", "pk_yy"):
            ds[name] = ds[name] * STRESS_TO_PAPER
            ds[name].attrs.update(units="rho_p U^2", long_name=f"kinetic P_{name[3:]} (peculiar)")
        ds = ds.rename(u="u_peculiar")
        ds["u_peculiar"].attrs["long_name"] = "mean peculiar velocity <u - gamma (y - Ly/2)>"
        # the collisional stress of the sampled intervals (per unit area and time)
        sv = ser["strip_vir"].mean().reshape(self.nstrips, 4) * STRESS_TO_PAPER
        for k, comp in enumerate(("xx", "xy", "yx", "yy")):
            ds[f"pc_{comp}"] = ("strip", sv[:, k], _attrs(f"collisional P_{comp}", "rho_p U^2"))
        for k, (name, units, long_name) in enumerate(_PROFILE_NAMES):
            if name not in ("pk_xy", "pk_yy", "pc_yx", "pc_yy"):
                ds[name] = ("strip", prof.value[k], _attrs(long_name, units))
            ds[name + "_err"] = ("strip", prof.error[k], _attrs(f"standard error of {name}", units))
        ds["u_peculiar_err"] = ("strip", prof.error[1], _attrs("standard error of u_peculiar", "U"))
        # figure 8's scaled spin, -omega H / U = -omega / gamma (as the Couette cell's)
        ds["spin_scaled"] = ("strip", -ds["omega"].values / self.gamma,
                             _attrs("scaled spin -omega / gamma (figure 8)", "1"))  # fmt: skip
        ds["spin_scaled_err"] = ("strip", ds["omega_err"].values / self.gamma,
                                 _attrs("standard error of spin_scaled", "1"))  # fmt: skip
        ds = ds.swap_dims({"strip": "y"})
        scalars = {
            "shear_rate": (self.gamma, "U / R", "imposed shear rate gamma"),
            "shear_rate_measured": (slope.value, "U / R", "least-squares slope of the u profile"),
            "shear_rate_measured_err": (slope.error, "U / R", "its standard error"),
            "nu_bulk": (sim.n * math.pi / (self.lx * self.ly), "1", "solid fraction N pi R^2 / A"),
            "Lx": (self.lx, "R", "box length"),
            "Ly": (self.ly, "R", "box height"),
            "H": (self.ly, "R", "height the strips span (the box's, Ly)"),
        }
        for k, (name, units, long_name) in enumerate(_BULK_NAMES):
            scalars[name] = (float(bulk.value[k]), units, long_name)
            scalars[name + "_err"] = (float(bulk.error[k]), units, f"standard error of {name}")
        counts = sim.counts - self.window["counts"]
        scalars.update({
            "errors_reliable": (int(prof.reliable and bulk.reliable), "1",
                                "1 if blocking found a plateau for every input of the errors"),
            "error_block": (bulk.block, "1", "samples a block in the jackknife of the scalars"),
            "collisions_per_particle": (self.cpp, "1", "collisions per disk, both phases"),
            "averaged_collisions_per_particle": (self.cpp - self.window["cpp"], "1",
                                                 "collisions per disk in the averaging phase"),
            "strain": (self.gamma * tau, "1", "shear strain gamma t of the averaging phase"),
            "converged_at": (self.converged_at, "1",
                             "collisions per disk when T was judged steady (nan: never)"),
            "averaging_time": (tau, "R / U", "duration of the averaging phase"),
            "samples": (self.profiles.n_samples, "1", "profile samples"),
            "pair_collisions": (int(counts[eg.C_PAIR]), "1", "disk-disk collisions averaged"),
            "tc_elastic_collisions": (int(sim.counts[eg.C_TC]), "1",
                                      "collisions made elastic by the TC model (whole run)"),
        })  # fmt: skip
        ds = add_scalars(ds, scalars)
        self.angles.reset().accumulate(sim.angle_hist)
        ds = merge_measurements(ds, self.velocity, self.angles)
        if "P" in ds:
            dtheta = math.pi / self.angles.bins
            p_theta = jackknife(lambda c: c / (c.sum(axis=-1, keepdims=True) * dtheta),
                                ser["angles"])  # fmt: skip
            err = _attrs("standard error of P (blocking)", "1/rad")
            ds["P_err"] = ("theta", p_theta.error, err)
        ds["settle_cpp"] = ("record", np.asarray(self.history["cpp"]),
                            _attrs("collisions per disk at the settling record", "1"))  # fmt: skip
        ds["settle_T"] = ("record", np.asarray(self.history["T"]),
                          _attrs("granular temperature while settling", "U^2"))  # fmt: skip
        ds.attrs = {
            "title": "granflow uniform simple shear results (Lees-Edwards images)",
            "units": "R = m = 1, U the velocity unit of the shear rate; stresses sigma / "
            "(rho_p U^2), rho_p = m / (pi R^2)",
            **{f"config.{k}": v for k, v in self.config.flat().items()},
        }
        return ds


_PROFILE_NAMES = (
    ("nu", "1", "solid fraction"),
    ("u", "U", "mean velocity <u>: gamma (y - Ly/2) + <u_peculiar>"),
    ("T", "U^2", "granular temperature of the peculiar velocities (eq. 2)"),
    ("uu", "U^2", "<u'^2> (peculiar, eq. 1)"),
    ("vv", "U^2", "<v'^2> (eq. 1)"),
    ("ww", "U^2", "beta R^2 <w'^2> (eq. 1)"),
    ("sxy", "rho_p U^2", "shear stress -(P^k_xy + P^c_yx), kinetic plus collisional"),
    ("syy", "rho_p U^2", "normal stress P^k_yy + P^c_yy, kinetic plus collisional"),
    ("pk_xy", "rho_p U^2", "kinetic P_xy (peculiar)"),
    ("pk_yy", "rho_p U^2", "kinetic P_yy (peculiar)"),
    ("pc_yx", "rho_p U^2", "collisional P_yx"),
    ("pc_yy", "rho_p U^2", "collisional P_yy"),
    ("omega", "U/R", "mean spin <w> (positive counter-clockwise)"),
)
_BULK_NAMES = (
    ("T_bulk", "U^2", "granular temperature of the whole box (peculiar)"),
    ("uu_bulk", "U^2", "<u'^2> of the whole box"),
    ("vv_bulk", "U^2", "<v'^2> of the whole box"),
    ("ww_bulk", "U^2", "beta R^2 <w'^2> of the whole box"),
    ("uu_scaled", "1", "<u'^2>/(gamma R)^2 (figure 7)"),
    ("vv_scaled", "1", "<v'^2>/(gamma R)^2 (figure 7)"),
    ("ww_scaled", "1", "beta R^2 <w'^2>/(gamma R)^2 (figure 7)"),
    ("spin_scaled_bulk", "1", "-<omega>/gamma (figure 8; 1/2 is the fluid's own rotation)"),
    ("sigma_xy", "rho_p U^2", "shear stress -(P^k_xy + P^c_yx) of the whole box"),
    ("sigma_yy", "rho_p U^2", "normal stress P^k_yy + P^c_yy of the whole box"),
    ("f_xy", "1", "shear stress function f_xy = sigma_xy / (R gamma)^2 (eq. 7)"),
    ("f_yy", "1", "normal stress function f_yy = sigma_yy / (R gamma)^2 (eq. 7)"),
    ("friction", "1", "sigma_xy / sigma_yy"),
    ("kinetic_fraction_xy", "1", "kinetic (streaming) share of the shear stress"),
    ("kinetic_fraction_yy", "1", "kinetic (streaming) share of the normal stress"),
    ("S", "1", "S = 2R gamma / T^1/2 (eq. 4)"),
    ("S_prime", "1", "S' = 2R gamma / (<u'^2> + <v'^2>)^1/2 (eq. 5)"),
    ("shear_work_rate", "rho_p U^3 / R", "shear work per unit area, sigma_xy gamma"),
    ("dissipation_rate", "rho_p U^3 / R", "energy lost in collisions per unit area and time"),
    ("boundary_work_rate", "rho_p U^3 / R",
     "work done at the sliding edge per unit area and time (crossings and collisions with images)"),
    ("energy_balance", "rho_p U^3 / R", "shear_work_rate - dissipation_rate (0 when steady)"),
    ("collision_rate", "U / R", "disk-disk collisions per disk per unit time"),
)  # fmt: skip


def _collision_frequency(sim):
    """Collisions per disk per unit time of an equilibrium hard-disk gas at the state's solid
    fraction and translational temperature (Enskog: 2 sigma n g(sigma) sqrt(pi T_1), T_1 per
    component), a first estimate of the time between samples when there was no settling."""
    from granflow.theory import hard_disk_compressibility

    nu = sim.n * math.pi / sim.area()
    z = hard_disk_compressibility(nu)
    g_contact = (z - 1.0) / (2.0 * nu)  # Z = 1 + 2 nu g(sigma) in 2-D
    t1 = float(np.mean(sim.peculiar_velocities() ** 2))
    return 2.0 * 2.0 * (sim.n / sim.area()) * g_contact * math.sqrt(math.pi * t1)


def _attrs(long_name, units):
    return {"long_name": long_name, "units": units}
