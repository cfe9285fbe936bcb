"""Uniform simple shear: rough inelastic disks between Lees-Edwards images, with no walls.

The box (Lx x Ly, periodic in x) is sheared at the rate gamma by its images: the image of the
box above is shifted by ``gamma Ly t`` in x and moves at ``gamma Ly`` (the engine's
Lees-Edwards images, :mod:`granflow.engine`). The mean flow is ``u = gamma (y - Ly/2)``
throughout, the flow the paper's type-B walls were meant to approximate (section 2), so every
measurement is a bulk one: no wall layers, no slip.

Phases and schedule (:mod:`granflow.flows.base`)
------------------------------------------------
Settling and averaging each have two lengths, in collisions per particle (``run.settle``,
``run.average``) and in shear strain (``run.settle_strain``, ``run.average_strain``), and end
when both are reached; the strain is exactly ``gamma t`` (the gap never moves). Control steps
(every ``run.control_every`` collisions per particle, in time) record the settling history and
set the TC duration from Enskog's collision time of the measured state (``run.tc_relative``);
the samples are at fixed intervals of *time* (``run.sample_every`` collisions per particle at
the collision rate of the settling's judging window, or ``run.sample_strain``, the longer),
not at the collision that ends a budget: a state seen just after a collision holds a pair with
its fresh velocities and weights every flight alike whatever its length, which biases the
kinetic stress by O(1/N) (measured: the energy balance off by 6 of its standard errors,
0.07 %, over strains of 4500 with 300 disks).

Steady state: over the later half of the settling so far (at least
:data:`~granflow.flows.convergence.JUDGE_MIN_CPP` collisions per particle,
:data:`~granflow.flows.convergence.JUDGE_MIN_STRAIN` strain and
:data:`~granflow.flows.convergence.JUDGE_MIN_STEPS` control steps) the drift tests of
:mod:`granflow.flows.convergence` on the granular temperature T and the stresses sigma_xy,
sigma_yy over each control interval; ``converged_at`` is where they first all pass. The same
tests over the averaging window give ``steady_while_averaging``.

Measurements
------------
* Strip profiles over y, as for the Couette cell (section 2, eq. 1 and 2; the strips of
  :class:`granflow.measure.strips.StripProfiles`, periodic in y), of the *peculiar* velocities
  ``C = (u - gamma (y - Ly/2), v)``: the temperature is never the lab frame's spread, which
  would count the mean shear across a strip. ``u`` is the lab-frame mean, the imposed flow at
  the strip centre plus the measured mean of C_x (``u_peculiar``). (The engine keeps x and u
  of a sheared state in the frame of each disk's cell row, so the compiled measurements that
  read its records, which take x + u (now - t) and u as they stand, would see row-frame
  velocities; the samples are taken from :meth:`~granflow.simulation.Simulation.positions`
  and the peculiar velocities instead.)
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
  distribution P(theta) (section 6), the velocity distributions (section 4, every
  ``measure.every`` collisions per particle) and the TC guard's share ``tc_fraction``.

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
from granflow.errors import RunError
from granflow.flows.assembly import add_scalars, merge_measurements
from granflow.flows.base import Experiment, JudgedSettling
from granflow.flows.convergence import drift_test, lengthening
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
# the per-strip sums of the profiles (granflow.measure.strips): w, w u, w v, w omega, w u^2,
# w v^2, w omega^2, w u v, with w the area fraction and u the peculiar velocity
_W, _U, _V, _O, _UU, _VV, _OO, _UV = range(8)
# the whole box's sums at a sample: C_x, v, omega, C_x^2, v^2, omega^2, C_x v
_BULK = ("cu", "v", "w", "cuu", "vv", "ww", "cuv")
# what accumulates over an interval: the virial, dissipation, boundary work, pair collisions,
# collisions the TC guard made elastic
_FLUX = ("vir_xx", "vir_xy", "vir_yx", "vir_yy", "diss", "work", "pairs", "tc")
#: The shear cell's columns of the history (beside the shared ones), at every control step
HISTORY = (
    ("T", "U^2", "granular temperature of the whole box (peculiar, eq. 2)"),
    ("vir_yx", "m U R", "collisional virial sum (r_i - r_j)_y J_x so far"),
    ("vir_yy", "m U R", "collisional virial sum (r_i - r_j)_y J_y so far"),
    ("pk_xy", "m U^2 / R^2", "kinetic P_xy now (peculiar)"),
    ("pk_yy", "m U^2 / R^2", "kinetic P_yy now"),
)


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
    """The sheared box a validated config describes (a relative TC duration is set by the
    run, :class:`ShearRun`)."""
    cell = config.cell
    tc = 0.0 if config.run.tc is None else config.run.tc
    return shear_simulation(
        cell.particles, cell.solid_fraction, cell.shear_rate, aspect=cell.aspect,
        material=config.material, seed=config.run.seed, tc=tc,
    )  # fmt: skip


class ShearRun(JudgedSettling, Experiment):
    """A shear experiment from a config: settle, then average (each phase in collisions per
    particle and in shear strain, whichever ends later), on the shared time schedule of
    :class:`granflow.flows.base.Experiment`.

    ``run()`` advances through both phases (and continues exactly after a checkpoint is
    loaded; :meth:`extend` lengthens the averaging); ``results()`` returns the ``results.nc``
    Dataset. ``sim`` may be a state run beforehand: the phases then count from its collisions
    per particle and time.
    """

    sheared = True

    def __init__(self, config, sim: Simulation | None = None):
        self.config = config
        self.sim = sim if sim is not None else shear_simulation_from_config(config)
        run, meas = config.run, config.measure
        self.gamma = self.sim.shear_rate
        self.lx = self.sim.lx
        self.ly = float(self.sim.prm[eg.P_LY])
        self.wall_speed = self.gamma * self.ly  # the images' speed, U of the strain U t / H
        beta = config.material.inertia
        self.nstrips = run.strips
        self.profiles = StripProfiles(self.ly, run.strips, beta=beta, periodic=True)
        self.velocity = VelocityDistribution(meas.velocity_bins, meas.velocity_x_max, beta=beta)
        self.angles = CollisionAngleHistogram(meas.angle_bins)
        self.series = {}
        self._init_judging()
        self.window = None  # where averaging began: time, cpp, accumulators, counts
        self.last = None  # the accumulators at the last sample
        self.distribution_every = 1
        self.stats_at_end = None
        self._init_schedule()

    # ------------------------------------------------------------------ state
    @property
    def strain_rate(self) -> float:
        return self.gamma

    def _gap(self) -> float:
        return self.ly

    def _strain_now(self) -> float:
        """The strain gamma t since the anchor (the gap never moves): a function of the time
        alone, whatever the stops in between."""
        t_a, strain_a, _ = self.strain_anchor
        return strain_a + self.gamma * (self.sim.now - t_a)

    def _peculiar(self):
        """Positions, peculiar velocities ``(C_x, v)`` and spins now."""
        sim = self.sim
        pos = sim.positions()
        cu = sim.u - sim.streaming_velocity(pos[:, 1])
        return pos, cu, sim.v.copy(), sim.w.copy()

    def _kinetic_state(self):
        """The box's solid fraction and T_1 = (<C_x^2> + <C_y^2>) / 2 of the peculiar
        velocities (never the lab frame's spread, which holds the mean shear)."""
        sim = self.sim
        _, cu, v, _ = self._peculiar()
        t1 = 0.5 * (float(np.var(cu)) + float(np.var(v)))
        return sim.n * math.pi / sim.area(), t1

    def _judging_rate(self):
        """The collision rate that fixes the averaging intervals: over the settling's later
        half, or, with no settling history (a state run elsewhere), over the state's past."""
        if len(self.history) >= 2:
            return super()._judging_rate()
        sim = self.sim
        if sim.now > 0.0 and sim.increments > 0:
            return sim.increments / (sim.n * sim.now)
        return self.initial_rate()

    # ------------------------------------------------------------------ control steps
    def _history_columns(self):
        return tuple(name for name, _, _ in HISTORY)

    def _history_row(self):
        sim = self.sim
        _, cu, v, w = self._peculiar()
        cu0, v0 = cu - cu.mean(), v - v.mean()
        t1 = 0.5 * (float(np.var(cu)) + float(np.var(v)))
        area = sim.area()
        a = sim.acc
        return {
            "T": 2.0 * t1 + self.config.material.inertia * float(np.var(w)),
            "vir_yx": a[eg.A_VIR_YX], "vir_yy": a[eg.A_VIR_YY],
            "pk_xy": float(cu0 @ v0) / area, "pk_yy": float(v0 @ v0) / area,
            "nu_kin": sim.n * math.pi / area, "t1_kin": t1,
        }  # fmt: skip

    def _control(self, duration):
        """Nothing to control (the images set the shear); while averaging the history row is
        recorded here (while settling the base records it), for the steady-state test of the
        averaging window."""
        if self.phase == "average":
            sim = self.sim
            self.history.append(time=sim.now, cpp=self.cpp, strain=self.strain,
                                increments=sim.increments, **self._history_row())  # fmt: skip

    def _tests(self, sel, temperature="energy"):
        """The drift tests (:func:`granflow.flows.convergence.drift_test`) over the history
        entries ``sel`` (a boolean mask of consecutive entries): T at the control steps (held
        to the tolerance of ``temperature``: the kinetic energy's while settling, the bulk
        temperature's, as the Couette cell's, while averaging) and the stresses over each
        control interval (the collisional virial's increment over it and the kinetic stress
        at its ends)."""
        h = self.history
        t = h["time"]
        tests = [drift_test("T", t[sel], h["T"][sel], temperature)]
        k0 = int(np.argmax(sel))
        rows = slice(max(k0 - 1, 0), k0 + int(sel.sum()))
        area = self.sim.area()
        dt = np.diff(t[rows])
        with np.errstate(invalid="ignore", divide="ignore"):
            pc_yx = np.diff(h["vir_yx"][rows]) / (area * dt)
            pc_yy = np.diff(h["vir_yy"][rows]) / (area * dt)
        pk_xy = 0.5 * (h["pk_xy"][rows][1:] + h["pk_xy"][rows][:-1])
        pk_yy = 0.5 * (h["pk_yy"][rows][1:] + h["pk_yy"][rows][:-1])
        ends = t[rows][1:]
        tests.append(drift_test("sigma_xy", ends, -STRESS_TO_PAPER * (pk_xy + pc_yx)))
        tests.append(drift_test("sigma_yy", ends, STRESS_TO_PAPER * (pk_yy + pc_yy)))
        return tests

    def judge_settling(self):
        """The drift tests over the judging window, the later half of the settling so far
        (None while it is shorter than its least length): a list of
        ``(name, drift, error, mean, tolerance, passed)``."""
        sel = self._judging_window()
        return None if sel is None else [test.as_tuple() for test in self._tests(sel)]

    def averaging_tests(self):
        """The drift tests over the averaging window's control steps (empty before it has
        the steps the tests need)."""
        if self.window is None:
            return []
        sel = self.history["time"] > self.window["time"]
        if sel.sum() < 8:
            return []
        return self._tests(sel, "T_bulk")

    def _averaging_factor(self):
        """The window's drift tests as results.nc gives them (steady_while_averaging)."""
        return lengthening(self.averaging_tests())

    # ------------------------------------------------------------------ running
    def run(self, callback=None, checkpoint=None, checkpoint_every=None, frame_every=None):
        super().run(callback, checkpoint, checkpoint_every, frame_every)
        self.stats_at_end = self.sim.stats()
        return self

    def _open_window(self):
        sim = self.sim
        if math.isnan(self.converged_at):
            warnings.warn(
                f"the shear cell had not converged after {self.cpp:.0f} collisions per "
                f"particle and a strain of {self.strain:.3g} ({self.not_converged_reason()}); "
                "the averages may not be steady: raise run.settle or run.settle_strain",
                ConvergenceWarning,
                stacklevel=4,
            )
        run, meas = self.config.run, self.config.measure
        sim.iprm[eg.IP_NSTRIP] = self.nstrips
        sim.strip_vir = np.zeros((self.nstrips, 4))
        sim.iprm[eg.IP_NANGLE] = meas.angle_bins
        sim.angle_hist = np.zeros(meas.angle_bins, dtype=np.int64)
        self.series = {
            "strips": TimeSeries(columns=8 * run.strips),
            "strip_vir": TimeSeries(columns=4 * run.strips),
            "bulk": TimeSeries(columns=len(_BULK)),
            "flux": TimeSeries(columns=len(_FLUX)),
            "angles": TimeSeries(columns=meas.angle_bins),
        }
        self.window = {"time": sim.now, "cpp": self.cpp, "acc": sim.acc.copy(),
                       "counts": sim.counts.copy()}  # fmt: skip
        self.last = self._totals()
        # the velocity distributions every measure.every collisions per particle, rounded to
        # a whole number of sample intervals
        every = meas.every / self.rate_at_average
        self.distribution_every = max(1, round(every / self.sample_dt))

    def _totals(self):
        """What the event loop has accumulated so far, for the increments of an interval."""
        sim = self.sim
        a, c = sim.acc, sim.counts
        flux = np.array([a[eg.A_VIR_XX], a[eg.A_VIR_XY], a[eg.A_VIR_YX], a[eg.A_VIR_YY],
                         a[eg.A_DISS], a[eg.A_LE_WORK], float(c[eg.C_PAIR]),
                         float(c[eg.C_TC])])  # fmt: skip
        return sim.now, flux, sim.strip_vir.copy(), sim.angle_hist.copy()

    def _sample(self):
        pos, cu, v, w = self._peculiar()
        x, y = pos[:, 0], pos[:, 1]
        self.profiles.accumulate(x, y, cu, v, w, self.lx, self.ly)
        sums, area, _, _ = self.profiles._snapshot_sums(y, cu, v, w, self.lx, self.ly)
        now, flux, strip_vir, angle_hist = self._totals()
        then, flux0, strip_vir0, angle_hist0 = self.last
        self.last = (now, flux, strip_vir, angle_hist)
        dt = now - then
        ser = self.series
        ser["strips"].append(sums.reshape(-1))
        ser["strip_vir"].append(((strip_vir - strip_vir0) / area[:, None]).reshape(-1), dt)
        ser["bulk"].append(np.array([cu.sum(), v.sum(), w.sum(), cu @ cu, v @ v, w @ w, cu @ v]))
        ser["flux"].append(flux - flux0, dt)
        ser["angles"].append((angle_hist - angle_hist0).astype(np.float64))
        if (self.samples - 1) % self.distribution_every == 0:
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
            2.0 * f["pairs"] / n, f["tc"] / f["pairs"],
        ], axis=-1)  # fmt: skip

    def results(self) -> xr.Dataset:
        """The ``results.nc`` Dataset: profiles over ``y``, the bulk scalars, P(theta), the
        velocity distributions, each averaged value with its error ``<name>_err``; the phases'
        lengths, the schedule, the steady-state verdicts and the settling history."""
        if self.window is None or self.profiles.n_samples < 2:
            raise RuntimeError("too few averaging samples: run() the averaging phase first")
        sim = self.sim
        tau = self.last[0] - self.window["time"]  # the window ends at its last sample
        if tau <= 0.0:
            raise RunError(
                "the averaging phase spans no time (the disks stopped moving: inelastic "
                "collapse?); set run.tc_relative > 0"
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
        scalars.update(self._phase_scalars())
        counts = sim.counts - self.window["counts"]
        tests = self.averaging_tests()
        steady = bool(tests) and all(t.passed for t in tests)
        converged = math.isfinite(self.converged_at)
        scalars.update({
            "errors_reliable": (int(prof.reliable and bulk.reliable), "1",
                                "1 if blocking found a plateau for every input of the errors"),
            "error_block": (bulk.block, "1", "samples a block in the jackknife of the scalars"),
            "converged": (int(converged and steady), "1",
                          "1 if the settling converged and the averaging window does not drift"),
            "steady_while_averaging": (int(steady), "1",
                                       "1 if the averaging window passes the drift tests"),
            "samples": (self.profiles.n_samples, "1", "profile samples"),
            "pair_collisions": (int(counts[eg.C_PAIR]), "1", "disk-disk collisions averaged"),
            "tc_elastic_collisions": (int(sim.counts[eg.C_TC]), "1",
                                      "collisions made elastic by the TC model (whole run)"),
        })  # fmt: skip
        for t in tests:
            scalars[f"drift_{t.name}"] = (t.drift, _TEST_UNITS[t.name],
                                          f"drift of {t.name} across the averaging window "
                                          "(fitted line)")  # fmt: skip
        ds = add_scalars(ds, scalars)
        self.angles.reset().accumulate(sim.angle_hist)
        ds = merge_measurements(ds, self.velocity, self.angles)
        if "P" in ds:
            dtheta = math.pi / self.angles.bins
            p_theta = jackknife(lambda c: c / (c.sum(axis=-1, keepdims=True) * dtheta),
                                ser["angles"])  # fmt: skip
            err = _attrs("standard error of P (blocking)", "1/rad")
            ds["P_err"] = ("theta", p_theta.error, err)
        self._add_history(ds)
        warnings_ = []
        if not converged:
            warnings_.append(
                f"averaged before the settling had converged ({self.not_converged_reason()})"
            )
        if tests and not steady:
            failed = ", ".join(f"{t.name} by {t.drift:.3g} +- {t.error:.2g}" for t in tests
                               if not t.passed)  # fmt: skip
            warnings_.append(f"the averaging window drifts ({failed})")
        ds.attrs = {
            "title": "granflow uniform simple shear results (Lees-Edwards images)",
            "units": "R = m = 1, U the velocity unit of the shear rate; stresses sigma / "
            "(rho_p U^2), rho_p = m / (pi R^2)",
            "warnings": "; ".join(warnings_),
            **{f"config.{k}": v for k, v in self.config.flat().items()},
        }
        return ds

    def _phase_scalars(self) -> dict:
        """Each phase's collisions per particle, strain and time, and the schedule."""
        a, s = self.starts["average"], self.starts["settle"]
        settle = (a["cpp"] - s["cpp"], a["strain"] - s["strain"], a["time"] - s["time"])
        avg_cpp, avg_strain, avg_time = self.done_in("average")
        return {
            "collisions_per_particle": (self.cpp, "1", "collisions per disk, both phases"),
            "strain": (self.strain, "1", "shear strain gamma t, both phases"),
            "settling_collisions_per_particle": (settle[0], "1", "collisions per disk settling"),
            "settling_strain": (settle[1], "1", "shear strain of the settling phase"),
            "settling_time": (settle[2], "R / U", "duration of the settling phase"),
            "averaged_collisions_per_particle": (avg_cpp, "1",
                                                 "collisions per disk in the averaging phase"),
            "averaging_strain": (avg_strain, "1", "shear strain of the averaging phase"),
            "averaging_lengthened": (self.average_scale, "1", "the averaging's lengths over "
                                     "run.average's (run.average_limit)"),
            "averaging_time": (avg_time, "R / U", "duration of the averaging phase"),
            "converged_at": (self.converged_at, "1",
                             "collisions per disk when the settling was judged steady (nan: "
                             "never)"),
            "converged_at_strain": (self.converged_at_strain, "1",
                                    "strain when the settling was judged steady (nan: never)"),
            "sample_interval": (self.sample_dt, "R / U", "time between samples"),
            "control_interval": (self.control_dt, "R / U",
                                 "time between control steps (averaging)"),
            "settling_collision_rate": (self.rate_at_average, "U / R",
                                        "collision rate per disk that fixed the intervals"),
            "tc": (self.tc, "R / U", "TC duration while averaging"),
            "enskog_time": (self.enskog_time, "R / U",
                            "Enskog's mean time between a disk's collisions (fixed tc_relative)"),
            "tc_per_collision_time": (self.tc * self.rate_at_average, "1",
                                      "TC duration over the measured mean time between "
                                      "collisions"),
        }  # fmt: skip

    def _add_history(self, ds):
        """The settling history, one entry a control step."""
        h = self.history
        sel = h["time"] <= self.starts["average"]["time"]
        for name, units, long_name in (
            ("time", "R / U", "time at control step"),
            ("cpp", "1", "collisions per disk at control step"),
            ("strain", "1", "strain at control step"),
            *HISTORY,
        ):
            ds[f"settle_{name}"] = ("control_step", h[name][sel], _attrs(long_name, units))


_TEST_UNITS = {"T": "U^2", "sigma_xy": "rho_p U^2", "sigma_yy": "rho_p U^2"}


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
    ("tc_fraction", "1", "share of disk-disk collisions made elastic and smooth by the TC guard"),
)  # fmt: skip


def _attrs(long_name, units):
    return {"long_name": long_name, "units": units}
