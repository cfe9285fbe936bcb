"""The paper's Couette cell: disks sheared between two walls under a prescribed normal stress.

Sections 2 and 3 of Campbell & Brennen (1985). The cell is periodic in x with length L; the
lower wall (y = 0) is at rest, the upper wall (y = H) moves at U in x. Walls are type A (fully
rough) or type B (the disk centre takes the wall's velocity), with restitution e_w.

Normal-stress control
---------------------
The paper's scheme: "short-time averages of the normal impulses applied by the particles to the
wall are compared with sigma_N, and the walls are moved in or out accordingly". Every
``run.control_every`` collisions per particle the normal stress on the upper wall, averaged
with a memory of ``run.control_memory`` collisions per particle (an exponentially weighted
ratio of impulse to time: few disks strike a wall in one interval, so the last interval alone
is too noisy), sets the upper wall's speed until the next step,

    V = v_rms g (sigma / sigma_N - 1),   clipped to [-v_rms, +v_rms],

with the gain ``g = run.control_gain`` and ``v_rms`` the disks' r.m.s. normal velocity (the
lower wall defines y = 0). The gap integrates the error, so in steady state the time-averaged
stress equals sigma_N; the response is linear for the small errors of steady flow (a control
that saturated there would hold the *median* of a skewed stress at the target, not its mean).
A moving wall is a piston: its impacts push the disks (the collision rules take the wall's
velocity), so it compresses steadily where an instantaneous jump could not pass the topmost
disk. It never moves faster than the disks' own r.m.s. speed, so it neither slams into them
nor leaves them behind; the clip is the same both ways, since a lopsided one would bias a
noisy stress.

We chose this over a massive wall under a constant load because it is the paper's own method,
because a wall whose velocity changes at every impact would invalidate the wall predictions of
every disk near it at every wall collision, and because its parameters only set how fast H
relaxes: the time-averaged results do not depend on them (tests/test_couette.py checks that a
run with a different gain and interval gives the same stress and solid fraction). With
``cell.gap`` the walls stay fixed.

Units: R = m = U = 1; stresses are reported as sigma / (rho_p U^2) with rho_p = m / (pi R^2),
the form of ``cell.normal_stress`` (DESIGN.md section 1), so ``sigma_paper = pi sigma_engine``;
f_ij = sigma_ij / (R du/dy / U)^2 (eq. 7).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from granflow import engine as eg
from granflow.flows.base import Experiment, add_scalars, merge_measurements
from granflow.measure.distributions import (
    CollisionAngleHistogram,
    VelocityDistribution,
    contact_pair_distribution,
)
from granflow.measure.paircorr import PairCorrelation
from granflow.measure.strips import StripProfiles
from granflow.simulation import Simulation

__all__ = ["ConvergenceWarning", "CouetteRun", "couette_simulation"]

STRESS_TO_PAPER = math.pi  # sigma / (rho_p U^2) per (m U^2 / R^2) with m = R = 1
CONTACT_TOL = 0.1  # pairs within this gap (in R) count as "in contact" for g(theta)
WALL_SPEED = 1.0  # fastest wall speed, in units of the disks' r.m.s. y velocity
START_PERTURBATION = 0.1  # r.m.s. of the random start velocities about u = U y / H, in U


class ConvergenceWarning(UserWarning):
    """The averaging phase began before the run had converged."""


def couette_simulation(config) -> Simulation:
    """The starting state of section 2: a randomly perturbed square lattice at the start solid
    fraction, velocities randomly perturbed about ``u = U y / H``, ``v = w = 0``."""
    from granflow.initial import perturbed_square_lattice

    cell = config.cell
    mat = config.material
    rng = np.random.default_rng(config.run.seed)
    n = cell.particles
    length = cell.length
    height = cell.start_height
    x, y = perturbed_square_lattice(n, length, height, 1.0, rng)
    speed = cell.wall_speed
    u = speed * y / height + START_PERTURBATION * speed * rng.standard_normal(n)
    v = START_PERTURBATION * speed * rng.standard_normal(n)
    w = START_PERTURBATION * speed * rng.standard_normal(n)
    wall = {"A": 1, "B": 2}[cell.wall]
    return Simulation(
        x, y, u, v, w, lx=length, ly=height, periodic_y=False, material=mat, wall_type=wall,
        y_lo=0.0, y_hi=height, wall_speed=speed, tc=config.run.tc,
        height_capacity=max(2.0 * height, height + 20.0),
    )  # fmt: skip


@dataclass
class _History:
    """What the settling phase watches: kinetic energy per disk and the gap H."""

    cpp: list = field(default_factory=list)
    energy: list = field(default_factory=list)
    height: list = field(default_factory=list)
    stress: list = field(default_factory=list)
    impulse: list = field(default_factory=list)  # normal impulse on the upper wall
    duration: list = field(default_factory=list)  # time of the interval


class CouetteRun(Experiment):
    """A Couette experiment: settle, then average (each counted in collisions per particle).

    ``run()`` advances through both phases (it can be called again after loading a
    checkpoint and continues exactly where it stopped); ``results()`` returns the
    ``results.nc`` Dataset.
    """

    def __init__(self, config, sim: Simulation | None = None):
        self.config = config
        self.sim = sim if sim is not None else couette_simulation(config)
        cell = config.cell
        run = config.run
        self.length = cell.length
        self.wall_speed = cell.wall_speed
        self.target = cell.normal_stress  # None in fixed-gap mode
        self.settle_end = float(run.settle)
        self.average_end = float(run.settle + run.average)
        beta = config.material.inertia
        meas = config.measure
        self.profiles = StripProfiles(self.height, run.strips, beta=beta)
        self.velocity = VelocityDistribution(meas.velocity_bins, meas.velocity_x_max, beta=beta)
        self.angles = CollisionAngleHistogram(meas.angle_bins)
        self.contacts = CollisionAngleHistogram(meas.angle_bins, kind="contact")
        self.pairs = PairCorrelation(meas.pair_bins, min(meas.pair_r_max, 0.5 * self.length))
        self.history = _History()
        self.converged_at = math.nan
        self.phase = "settle"
        self.next_control = run.control_every
        self.next_sample = self.settle_end + run.sample_every
        self.next_distribution = self.next_sample
        self.window = None  # accumulators at the start of the averaging window
        self.heights = []
        self._last_control = self._wall_totals()
        self._ema_impulse = 0.0
        self._ema_time = 0.0
        self.wall_stop = math.inf  # when the moving upper wall reaches its goal
        self.stats_at_end = None

    # ------------------------------------------------------------------ state
    @property
    def height(self) -> float:
        """The gap H now."""
        return self.sim.upper_wall - float(self.sim.prm[eg.P_YLO])

    def _wall_totals(self):
        a = self.sim.acc
        return (self.sim.now, a[eg.A_LO_X], a[eg.A_LO_Y], a[eg.A_HI_X], a[eg.A_HI_Y])

    def _control(self):
        """One control step: record the settling history, update the averaged stress on the
        upper wall, and set the wall moving towards the gap that stress calls for."""
        now = self._wall_totals()
        then = self._last_control
        self._last_control = now
        dt = now[0] - then[0]
        impulse = abs(now[4] - then[4])
        sigma = STRESS_TO_PAPER * impulse / (self.length * dt) if dt > 0 else math.nan
        self.history.cpp.append(self.cpp)
        self.history.energy.append(sum(self.sim.kinetic_energy()))
        self.history.height.append(self.height)
        self.history.stress.append(sigma)
        self.history.impulse.append(impulse)
        self.history.duration.append(dt)
        if self.target is None or dt <= 0:
            return
        # the stress the control sees: impulse over time, both exponentially weighted with a
        # memory of run.control_memory collisions per particle (a ratio of sums, so a window
        # with few wall impacts is neither ignored nor over-weighted)
        run = self.config.run
        keep = math.exp(-run.control_every / run.control_memory)
        self._ema_impulse = keep * self._ema_impulse + impulse
        self._ema_time = keep * self._ema_time + dt
        sigma_avg = STRESS_TO_PAPER * self._ema_impulse / (self.length * self._ema_time)
        error = sigma_avg / self.target - 1.0
        # the wall's speed is proportional to the stress error, in units of the disks' r.m.s.
        # normal velocity, and saturates at that velocity, alike in and out (the piston never
        # outruns the disks; a clip that differed in and out would bias a noisy stress)
        v_rms = math.sqrt(float(np.mean(self.sim.v**2)))
        speed = min(max(run.control_gain * error, -WALL_SPEED), WALL_SPEED)
        self._set_wall_motion(speed * v_rms, dt)

    def _set_wall_motion(self, velocity, duration):
        """Move the upper wall at ``velocity`` for at most twice ``duration`` (about two control
        intervals: the next step normally comes first)."""
        sim = self.sim
        y_now = sim.upper_wall
        horizon = 2.0 * duration
        y_end = y_now + velocity * horizon
        if y_end > sim.prm[eg.P_LY]:
            # the cells cover the gap with room to spare; grow them when H outgrows that
            sim.prm[eg.P_YHI] = y_now
            sim.prm[eg.P_TWALL] = sim.now
            sim.prm[eg.P_VWALL] = 0.0
            sim.prm[eg.P_YREACH] = y_now
            sim._set_wall_grid(2.0 * y_end)
            ncell = int(sim.iprm[eg.IP_NX] * sim.iprm[eg.IP_NY])
            state = list(sim.state)
            state[eg.S_HEAD] = np.full(ncell, -1, dtype=np.int32)
            sim.state = tuple(state)
            sim.rebuild()
        reach = min(y_now, y_end) - 1e-9 * y_now
        todo = eg.set_upper_wall_motion(sim.state, sim.now, velocity, reach, sim.prm, sim.iprm)
        self.wall_stop = sim.now + horizon
        sim.process(todo)

    def _stop_wall(self):
        sim = self.sim
        y_now = sim.upper_wall
        todo = eg.set_upper_wall_motion(sim.state, sim.now, 0.0, y_now, sim.prm, sim.iprm)
        self.wall_stop = math.inf
        sim.process(todo)

    def _converged(self):
        """Kinetic energy and H steady over the last window (a fifth of the settling phase, at
        least 20 collisions per particle): the drift across the window of a straight-line fit
        is below three of its standard errors, or below 2 % (energy) and 0.5 % (H); under
        stress control the wall stress over the window must also be within 10 % of sigma_N (a
        slow creep of H from far away is not a steady state)."""
        cpp = np.asarray(self.history.cpp)
        if cpp.size < 8:
            return False
        span = max(0.2 * self.settle_end, 20.0)
        if cpp[-1] - cpp[0] < span:
            return False
        sel = cpp >= cpp[-1] - span
        x = cpp[sel]
        for series, rel in ((self.history.energy, 0.02), (self.history.height, 0.005)):
            values = np.asarray(series)[sel]
            if values.size < 4 or np.ptp(x) == 0:
                return False
            slope, intercept = np.polyfit(x, values, 1)
            resid = values - (slope * x + intercept)
            se = math.sqrt(resid.var(ddof=2) / (values.size * x.var())) if x.var() > 0 else 0
            drift = abs(slope) * np.ptp(x)
            if drift > max(3.0 * se * np.ptp(x), rel * abs(values.mean())):
                return False
        if self.target is not None:
            # impulse over time across the window (a ratio of sums: the stress of single
            # intervals is too skewed to average)
            impulse = np.asarray(self.history.impulse)[sel].sum()
            duration = np.asarray(self.history.duration)[sel].sum()
            if duration <= 0:
                return False
            sigma = STRESS_TO_PAPER * impulse / (self.length * duration)
            if abs(sigma / self.target - 1.0) > 0.1:
                return False
        return True

    # ------------------------------------------------------------------ running
    def _stops(self):
        stops = [self.next_control]
        if self.phase == "average":
            stops.append(self.next_sample)
        return stops

    def _advance(self, step):
        self.sim.run(collisions=step, time_span=self.wall_stop - self.sim.now, chunk=step)

    def _after_step(self):
        if self.sim.now >= self.wall_stop:
            self._stop_wall()
        if self.reached(self.next_control):
            self._control()
            if self.phase == "average":
                self._set_bulk_window()
            if self.phase == "settle" and math.isnan(self.converged_at) and self._converged():
                self.converged_at = self.cpp
            self.next_control = self.next_mark(self.config.run.control_every)
        if self.phase == "average" and self.reached(self.next_sample):
            self._sample()
            self.next_sample = self.next_mark(self.config.run.sample_every)

    def run(self, callback=None, checkpoint=None, checkpoint_every=None):
        super().run(callback, checkpoint, checkpoint_every)
        self.stats_at_end = self.sim.stats()
        return self

    def _start_averaging(self):
        self.phase = "average"
        sim = self.sim
        if math.isnan(self.converged_at):
            warnings.warn(
                f"the run had not converged after {self.cpp:.0f} collisions per particle "
                "(kinetic energy or H still drifting); the averages may not be steady: "
                "raise run.settle",
                ConvergenceWarning,
                stacklevel=3,
            )
        self.window = {
            "time": sim.now,
            "cpp": self.cpp,
            "acc": sim.acc.copy(),
            "counts": sim.counts.copy(),
        }
        sim.iprm[eg.IP_NSTRIP] = self.config.run.strips
        sim.strip_vir = np.zeros((self.config.run.strips, 4))
        sim.iprm[eg.IP_NANGLE] = self.config.measure.angle_bins
        sim.angle_hist = np.zeros(self.config.measure.angle_bins, dtype=np.int64)
        self._set_bulk_window()
        self.next_sample = self.next_mark(self.config.run.sample_every)
        self.next_distribution = self.next_sample

    def _set_bulk_window(self):
        """Collision angles are counted in the bulk: midpoints at least bulk_margin H from
        either wall (the window follows the wall)."""
        margin = self.config.measure.bulk_margin
        h = self.height
        self.sim.prm[eg.P_BULK_LO] = margin * h
        self.sim.prm[eg.P_BULK_HI] = (1.0 - margin) * h

    def _sample(self):
        pos = self.sim.positions()
        x, y = pos[:, 0], pos[:, 1]
        u, v, w = self.sim.u, self.sim.v, self.sim.w
        h = self.height
        self.profiles.accumulate(x, y, u, v, w, self.length, h)
        self.heights.append(h)
        if not self.reached(self.next_distribution):
            return
        # the distributions and pair correlations, sampled every measure.every
        self.next_distribution = self.next_mark(self.config.measure.every)
        snap = self.profiles.instantaneous(y, u, v, w, self.length, h)
        self.velocity.accumulate_strips(y, u, v, w, snap)
        self.pairs.accumulate(x, y, self.length, h)
        margin = self.config.measure.bulk_margin
        bulk = (y >= margin * h) & (y <= (1.0 - margin) * h)
        if bulk.sum() >= 2:
            self.contacts.accumulate(
                contact_pair_distribution(
                    x[bulk], y[bulk], self.length, self.contacts.bins, CONTACT_TOL
                ).counts
            )

    # ------------------------------------------------------------------ results
    def results(self) -> xr.Dataset:
        """The ``results.nc`` Dataset: profiles over ``y`` and the scalars of section 3 and 5."""
        if self.window is None or self.profiles.n_samples == 0:
            raise RuntimeError("no averaging samples yet: run() the averaging phase first")
        sim = self.sim
        prof = self.profiles.to_dataset()
        res = self.profiles.results()
        tau = sim.now - self.window["time"]
        if tau <= 0.0:
            raise RuntimeError(
                "the averaging phase spans no time (the disks stopped moving: inelastic "
                "collapse?); set run.tc > 0"
            )
        acc = sim.acc - self.window["acc"]
        counts = sim.counts - self.window["counts"]
        length = self.length
        mean_h = float(np.mean(self.heights))
        scale = STRESS_TO_PAPER / (length * tau)
        lower_yy = abs(acc[eg.A_LO_Y]) * scale
        upper_yy = abs(acc[eg.A_HI_Y]) * scale
        # the fluid drags the upper wall back (-x) and the lower wall forward (+x)
        lower_xy = acc[eg.A_LO_X] * scale
        upper_xy = -acc[eg.A_HI_X] * scale
        sigma_yy = 0.5 * (lower_yy + upper_yy)
        sigma_xy = 0.5 * (lower_xy + upper_xy)

        margin = self.config.measure.bulk_margin
        yh = self.profiles.y_over_H
        bulk = (yh >= margin) & (yh <= 1.0 - margin)
        if bulk.sum() < 2:
            bulk = np.ones_like(yh, dtype=bool)
        y = yh * mean_h
        weights = np.nan_to_num(res["nu"][bulk])
        u_bulk = res["u"][bulk]
        ok = np.isfinite(u_bulk)
        shear_rate = float(np.polyfit(y[bulk][ok], u_bulk[ok], 1)[0]) if ok.sum() >= 2 else math.nan
        wsum = weights.sum()

        def bulk_mean(name):
            vals = np.nan_to_num(res[name][bulk])
            return float((vals * weights).sum() / wsum) if wsum > 0 else math.nan

        t_bulk = bulk_mean("T")
        uv_bulk = bulk_mean("uu") + bulk_mean("vv")
        nu_bulk = float(np.mean(res["nu"][bulk]))
        g2 = shear_rate**2
        scalars = {
            "H": (mean_h, "R", "mean wall spacing H"),
            "H_std": (float(np.std(self.heights)), "R", "standard deviation of H"),
            "sigma_yy": (sigma_yy, "rho_p U^2", "normal wall stress, mean of both walls"),
            "sigma_xy": (sigma_xy, "rho_p U^2", "shear wall stress, mean of both walls"),
            "sigma_yy_lower": (lower_yy, "rho_p U^2", "normal stress on the lower wall"),
            "sigma_yy_upper": (upper_yy, "rho_p U^2", "normal stress on the upper wall"),
            "sigma_xy_lower": (lower_xy, "rho_p U^2", "shear stress on the lower wall"),
            "sigma_xy_upper": (upper_xy, "rho_p U^2", "shear stress on the upper wall"),
            "f_yy": (sigma_yy / g2, "1", "normal stress function f_yy (eq. 7)"),
            "f_xy": (sigma_xy / g2, "1", "shear stress function f_xy (eq. 7)"),
            "friction": (sigma_xy / sigma_yy, "1", "wall friction coefficient sigma_xy/sigma_yy"),
            "shear_rate": (shear_rate, "U / R", "bulk shear rate du/dy (least squares)"),
            "S": (2.0 * abs(shear_rate) / math.sqrt(t_bulk), "1", "S = 2R|du/dy|/T^1/2 (eq. 4)"),
            "S_prime": (
                2.0 * abs(shear_rate) / math.sqrt(uv_bulk),
                "1",
                "S' = 2R|du/dy|/(<u'^2>+<v'^2>)^1/2 (eq. 5)",
            ),
            "nu_bulk": (nu_bulk, "1", "solid fraction in the bulk"),
            "T_bulk": (t_bulk, "U^2", "granular temperature in the bulk"),
            "collisions_per_particle": (self.cpp, "1", "collisions per disk, both phases"),
            "averaged_collisions_per_particle": (
                self.cpp - self.window["cpp"],
                "1",
                "collisions per disk in the averaging phase",
            ),
            "converged_at": (
                self.converged_at,
                "1",
                "collisions per disk when K and H were judged steady (nan: never)",
            ),
            "averaging_time": (tau, "R / U", "duration of the averaging phase"),
            "samples": (self.profiles.n_samples, "1", "profile samples"),
            "wall_collisions": (
                int(counts[eg.C_WALL_LO] + counts[eg.C_WALL_HI]),
                "1",
                "wall collisions while averaging",
            ),
            "pair_collisions": (
                int(counts[eg.C_PAIR]),
                "1",
                "disk-disk collisions while averaging",
            ),
            "tc_elastic_collisions": (
                int(sim.counts[eg.C_TC]),
                "1",
                "collisions made elastic by the TC model (whole run)",
            ),
        }
        ds = add_scalars(prof.swap_dims({"strip": "y"}), scalars)
        # collisional stress per strip from the event loop (virial shared along the line of
        # centres), as a pressure tensor in paper units: P^c_ab = sum (r_i - r_j)_a J_b / (A t).
        # For rough disks it is not symmetric (the spins take up the couple, section 3);
        # P_yx, the flux of x momentum across planes of constant y, is what the walls feel.
        nstrip = self.profiles.nstrips
        area = length * mean_h / nstrip
        sv = sim.strip_vir[:nstrip] * STRESS_TO_PAPER / (area * tau)
        for k, comp in enumerate(("xx", "xy", "yx", "yy")):
            ds[f"pc_{comp}"] = ("y", sv[:, k], _attrs(f"collisional P_{comp}", "rho_p U^2"))
        for comp in ("xx", "xy", "yy"):
            ds[f"pk_{comp}"] = ds[f"pk_{comp}"] * STRESS_TO_PAPER
            ds[f"pk_{comp}"].attrs.update(units="rho_p U^2", long_name=f"kinetic P_{comp}")

        # the bulk stress tensor, kinetic plus collisional (section 5: the paper explains the
        # gap to Jenkins & Savage at low nu by the kinetic part); sigma_xy = -P_yx
        def bulk_avg(name):
            return float(np.nanmean(ds[name].values[bulk]))

        for part, kind, comps in (
            ("pk", "kinetic", ("xy", "yy")),
            ("pc", "collisional", ("xy", "yx", "yy")),
        ):
            for comp in comps:
                ds[f"{part}_{comp}_bulk"] = (
                    (),
                    bulk_avg(f"{part}_{comp}"),
                    _attrs(f"bulk {kind} P_{comp}", "rho_p U^2"),
                )
        # the momentum a mean drift <v> carries (rho <u><v>): zero in a steady state, but over
        # a finite window the slow drift of the disks' centre of mass is not, and the walls
        # feel the whole momentum flux
        ds["pconv_xy"] = (
            "y",
            ds["nu"].values * ds["u"].values * ds["v"].values,
            _attrs("convective momentum flux rho <u><v>", "rho_p U^2"),
        )
        ds["pconv_yy"] = (
            "y",
            ds["nu"].values * ds["v"].values ** 2,
            _attrs("convective momentum flux rho <v><v>", "rho_p U^2"),
        )
        conv_xy = bulk_avg("pconv_xy")
        conv_yy = bulk_avg("pconv_yy")
        kin_xy = -ds["pk_xy_bulk"].item()
        kin_yy = ds["pk_yy_bulk"].item()
        sxy_bulk = kin_xy - ds["pc_yx_bulk"].item() - conv_xy
        syy_bulk = kin_yy + ds["pc_yy_bulk"].item() + conv_yy
        ds["sigma_xy_bulk"] = (
            (),
            sxy_bulk,
            _attrs(
                "bulk momentum flux -(P^k_xy + P^c_yx + rho <u><v>), balances the walls' sigma_xy",
                "rho_p U^2",
            ),
        )
        ds["sigma_yy_bulk"] = (
            (),
            syy_bulk,
            _attrs(
                "bulk momentum flux P^k_yy + P^c_yy + rho <v>^2, balances the walls' sigma_yy",
                "rho_p U^2",
            ),
        )
        ds["kinetic_fraction_xy"] = (
            (),
            kin_xy / sxy_bulk,
            _attrs("kinetic (streaming) share of the bulk shear stress", "1"),
        )
        ds["kinetic_fraction_yy"] = (
            (),
            kin_yy / syy_bulk,
            _attrs("kinetic (streaming) share of the bulk normal stress", "1"),
        )
        # figure 7 and 8: temperature partition scaled by the shear rate, scaled spin
        scale2 = (self.wall_speed / mean_h) ** 2  # (U R / H)^2 with R = 1
        for name, label in (
            ("uu", "<u'^2>/(UR/H)^2"),
            ("vv", "<v'^2>/(UR/H)^2"),
            ("ww", "beta R^2 <w'^2>/(U/H)^2"),
        ):
            ds[f"{name}_scaled"] = (
                (),
                bulk_mean(name) / scale2,
                {"units": "1", "long_name": label},
            )
        ds["spin_scaled"] = (
            "y",
            -ds["omega"].values * mean_h / self.wall_speed,
            {"units": "1", "long_name": "scaled spin -omega H / U (figure 8)"},
        )
        ds["spin_scaled_bulk"] = (
            (),
            -bulk_mean("omega") * mean_h / self.wall_speed,
            {"units": "1", "long_name": "bulk -omega H / U"},
        )
        # section 4, 6: distributions, collision angles, pair correlations
        self.angles.reset().accumulate(sim.angle_hist)
        ds = merge_measurements(ds, self.velocity, self.angles, self.contacts, self.pairs)
        h = self.history
        for name, values, units, long_name in (
            ("settle_cpp", h.cpp, "1", "collisions per disk at control step"),
            ("settle_energy", h.energy, "m U^2", "kinetic energy per disk"),
            ("settle_H", h.height, "R", "wall spacing at control step"),
            ("settle_stress", h.stress, "rho_p U^2", "upper-wall normal stress over interval"),
        ):
            ds[name] = (
                "control_step",
                np.asarray(values),
                {"units": units, "long_name": long_name},
            )
        ds.attrs = {
            "title": "granflow Couette-cell results (Campbell & Brennen 1985)",
            "units": "R = m = U = 1; stresses sigma / (rho_p U^2), rho_p = m / (pi R^2)",
            "bulk_margin": margin,
            **{f"config.{k}": v for k, v in self.config.flat().items()},
        }
        return ds


def _attrs(long_name, units):
    return {"long_name": long_name, "units": units}
