"""The paper's Couette cell: disks sheared between two walls under a prescribed normal stress.

Sections 2 and 3 of Campbell & Brennen (1985). The cell is periodic in x with length L; the
lower wall (y = 0) is at rest, the upper wall (y = H) moves at U in x. Walls are type A (fully
rough) or type B (the disk centre takes the wall's velocity), with restitution e_w.

Normal-stress control
---------------------
The paper's scheme: "short-time averages of the normal impulses applied by the particles to the
wall are compared with sigma_N, and the walls are moved in or out accordingly". At every
control step (``run.control_every`` collisions per particle, in time: see
:mod:`granflow.flows.base`) the normal stress on the upper wall, averaged with a memory of
``run.control_memory`` collisions per particle (an exponentially weighted ratio of impulse to
time: few disks strike a wall in one interval, so the last interval alone is too noisy), sets
the upper wall's speed until the next step,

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

Lengths, sampling, convergence and errors: both phases end when their collisions per particle
and their shear strain are reached; samples are at fixed intervals of time; the settling is
judged by :mod:`granflow.flows.convergence` on the kinetic energy, H, the wall stresses, the
bulk solid fraction and coarse profiles of u and nu; every result carries a standard error
from the averaging window's records (:mod:`granflow.flows.window`), assembled in
:mod:`granflow.flows.couette_results`.

Units: R = m = U = 1; stresses are reported as sigma / (rho_p U^2) with rho_p = m / (pi R^2),
the form of ``cell.normal_stress`` (DESIGN.md section 1); the paper's captions print
sigma_N in another unit, ``cell.normal_stress_paper`` (see
:data:`granflow.flows.couette_cell.PAPER_STRESS_FACTOR`); f_ij = sigma_ij / (R du/dy / U)^2
(eq. 7). (``STRESS_TO_PAPER`` below turns the engine's impulses per time, in m U / R, into
granflow's unit.)
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING

import numpy as np

from granflow import engine as eg
from granflow.errors import RunError
from granflow.flows import couette_control as cc
from granflow.flows import couette_sampling as cs
from granflow.flows.base import STRAIN_TOL, Experiment, JudgedSettling
from granflow.flows.convergence import STRESS_TOL, drift_tests, lengthening
from granflow.flows.couette_sampling import average_between, free_samples
from granflow.flows.window import AveragingWindow
from granflow.measure._cells import CellScratch
from granflow.measure.blocking import block_error
from granflow.measure.distributions import (
    CollisionAngleHistogram,
    VelocityDistribution,
)
from granflow.measure.paircorr import PairCorrelation
from granflow.measure.strips import StripProfiles
from granflow.memory import physical_memory
from granflow.sections import MAX_CELLS, cells_along
from granflow.simulation import Simulation

if TYPE_CHECKING:
    pass

__all__ = ["ConvergenceWarning", "CouetteRun", "couette_simulation"]

STRESS_TO_PAPER = math.pi  # sigma / (rho_p U^2) per (m U^2 / R^2) with m = R = 1
CONTACT_TOL = 0.1  # pairs within this gap (in R) count as "in contact" for g(theta)
WALL_SPEED = 1.0  # fastest wall speed, in units of the disks' r.m.s. y velocity
START_PERTURBATION = 0.1  # r.m.s. of the random start velocities about u = U y / H, in U
BANDS = 4  # coarse bands across the gap for the convergence test of the profiles
#: Cell crossings a collision that sliding cell rows must spare, against a grid moving as a
#: whole at U/2, to pay for their stencil: a disk's neighbour rows are scanned over 4 cells
#: each, not 3 (11 cells an event against 9). Measured: a crossing costs about 0.2 of a
#: collision, the wider stencil 0.08-0.11 of one (solid fraction 0.5-0.7); the type-B example
#: spares 1.3 crossings a collision and runs 17 % faster on sliding rows, its 10^4-disk version
#: (nu = 0.71) spares 0.03 and runs 10 % slower.
CROSSINGS_PAY = 0.5
BAND_COLUMNS = (*(f"u_band{k}" for k in range(BANDS)), *(f"nu_band{k}" for k in range(BANDS)))


def _band_cuts(nstrips: int) -> np.ndarray:
    """The strips where the :data:`BANDS` bands begin, and the end (as ``numpy.array_split``
    cuts them: sizes differing by at most one, the larger first)."""
    size, extra = divmod(nstrips, BANDS)
    return np.concatenate(([0], np.cumsum([size + (k < extra) for k in range(BANDS)])))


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
    tc = 0.0 if config.run.tc is None else config.run.tc  # a relative tc is set by the run
    return Simulation(
        x, y, u, v, w, lx=length, ly=height, periodic_y=False, material=mat, wall_type=wall,
        y_lo=0.0, y_hi=height, wall_speed=speed, tc=tc,
        height_capacity=cell.height_capacity,
        # the cell rows slide with the start's flow, u = U y / H: the disks cross cells at
        # their speed relative to their row's mean flow (a cell too short for the rows'
        # stencil has its grid moving with the mean of the velocities 0..U instead)
        **({"grid_shear": row_shear(cell)} if row_shear(cell) > 0
           else {"grid_speed": 0.5 * speed}),
    )  # fmt: skip


def row_shear(cell) -> float:
    """How fast the Couette cell's cell rows slide (:class:`Simulation`'s ``grid_shear``): at
    the start's shear rate U / H; 0 where they cannot (a wall at rest, or a cell under 3 cells
    long, too short for the rows' stencil)."""
    if cell.wall_speed > 0 and cells_along(cell.length) >= 3:
        return cell.wall_speed / cell.start_height
    return 0.0


HISTORY = (
    ("energy", "m U^2", "kinetic energy per disk"),
    ("H", "R", "wall spacing H"),
    ("impulse_lo_x", "m U", "x impulse received by the lower wall so far, per unit mass"),
    ("impulse_lo_y", "m U", "y impulse received by the lower wall so far, per unit mass"),
    ("impulse_hi_x", "m U", "x impulse received by the upper wall so far, per unit mass"),
    ("impulse_hi_y", "m U", "y impulse received by the upper wall so far, per unit mass"),
    ("nu_bulk", "1", "bulk solid fraction (snapshot)"),
    *((f"u_band{k}", "U", f"mean u in band {k} of {BANDS} across the gap") for k in range(BANDS)),
    *((f"nu_band{k}", "1", f"solid fraction in band {k} of {BANDS}") for k in range(BANDS)),
)


#: Samples the compiled loop takes at most between two returns (the window's merges come
#: first: at most 2 MAX_RECORDS records).
MERGE_CAP = 1 << 20


class CouetteRun(JudgedSettling, Experiment):
    """A Couette experiment: settle, then average (each phase in collisions per particle and
    in shear strain, whichever ends later).

    ``run()`` advances through both phases (it can be called again after loading a
    checkpoint and continues exactly where it stopped; :meth:`extend` lengthens the
    averaging); ``results()`` returns the ``results.nc`` Dataset.
    """

    sheared = True
    #: the averaging's samples, distributions and control steps in the compiled loop (False:
    #: every sample and step a stop; the same trajectory and results)
    compiled_sampling = True
    #: the settling's control steps in the compiled loop (False: every step a stop; the same
    #: trajectory, history and results)
    compiled_control = True

    def __init__(self, config, sim: Simulation | None = None):
        self.config = config
        self.sim = sim if sim is not None else couette_simulation(config)
        cell = config.cell
        run = config.run
        self.length = cell.length
        self.wall_speed = cell.wall_speed
        self.target = cell.target_normal_stress  # None in fixed-gap mode
        beta = config.material.inertia
        meas = config.measure
        self.profiles = StripProfiles(self.height, run.strips, beta=beta)
        self.velocity = VelocityDistribution(meas.velocity_bins, meas.velocity_x_max, beta=beta)
        self.angles = CollisionAngleHistogram(meas.angle_bins)
        self.contacts = CollisionAngleHistogram(meas.angle_bins, kind="contact")
        self.pairs = PairCorrelation(meas.pair_bins, min(meas.pair_r_max, 0.5 * self.length))
        self._init_judging()
        self.window = None  # AveragingWindow, from the start of averaging
        self._row = None  # the history row's scratch, mask and band cuts (built at first use)
        self.distribution_every = 1
        self.dh = (0.0, 0.0)  # sums of H - H0 and (H - H0)^2 over the samples
        self.h_ref = math.nan
        self._ema_impulse = 0.0
        self._ema_time = 0.0
        self._last_impulse = self.sim.acc[eg.A_HI_Y]
        self.wall_stop = math.inf  # when the moving upper wall reaches its goal
        self.stats_at_end = None
        self._init_schedule()

    # ------------------------------------------------------------------ state
    @property
    def height(self) -> float:
        """The gap H now."""
        return self.sim.upper_wall - float(self.sim.prm[eg.P_YLO])

    def _gap(self) -> float:
        return self.height

    @property
    def strain_rate(self) -> float:
        return self.wall_speed / self.height

    def _kinetic_state(self):
        """Mean solid fraction and T_1 about the linear profile u = U y / H (the start)."""
        sim = self.sim
        y = sim.positions()[:, 1]
        h = self.height
        t1 = 0.5 * (float(np.var(sim.u - self.wall_speed * y / h)) + float(np.var(sim.v)))
        return sim.n * math.pi / sim.area(), t1

    def _bulk_strips(self):
        margin = self.config.measure.bulk_margin
        yh = self.profiles.y_over_H
        bulk = (yh >= margin) & (yh <= 1.0 - margin)
        return bulk if bulk.sum() >= 2 else np.ones_like(yh, dtype=bool)

    # ------------------------------------------------------------------ control steps
    def _history_columns(self):
        return tuple(name for name, _, _ in HISTORY)

    def _history_row(self):
        sim = self.sim
        a = sim.acc
        h = self.height
        if self._row is None:
            cuts = _band_cuts(self.profiles.nstrips).astype(np.int64)
            self._row = (np.empty(3 + 2 * BANDS), self._bulk_strips(), cuts)
        out, bulk, cuts = self._row
        # energy, bulk nu and T_1, the coarse bands' mass-weighted u and mean nu, in one pass
        self.profiles.summary_records(sim.lab_records(), sim.now, self.length, h,
                                      self.config.material.inertia, bulk, cuts, out)  # fmt: skip
        nu_bulk = float(out[1])
        row = {
            "energy": float(out[0]),
            "H": h,
            "impulse_lo_x": a[eg.A_LO_X], "impulse_lo_y": a[eg.A_LO_Y],
            "impulse_hi_x": a[eg.A_HI_X], "impulse_hi_y": a[eg.A_HI_Y],
            "nu_bulk": nu_bulk, "nu_kin": nu_bulk, "t1_kin": float(out[2]),
        }  # fmt: skip
        for k, name in enumerate(BAND_COLUMNS):
            row[name] = float(out[3 + k])
        return row

    def _control(self, duration):
        """The stress control (module notes): the averaged stress on the upper wall sets the
        wall moving towards the gap that stress calls for. In averaging the bulk window of the
        collision angles follows the wall."""
        if self.phase == "average":
            self._set_bulk_window()
        impulse_now = self.sim.acc[eg.A_HI_Y]
        impulse = abs(impulse_now - self._last_impulse)
        self._last_impulse = impulse_now
        if self.target is None or duration <= 0:
            return
        # the stress the control sees: impulse over time, both exponentially weighted with a
        # memory of run.control_memory collisions per particle or run.control_memory_strain,
        # the longer (a ratio of sums, so a window with few wall impacts is neither ignored
        # nor over-weighted)
        run = self.config.run
        rate = self.rate.rate if self.phase == "settle" else self.rate_at_average
        if not (math.isfinite(rate) and rate > 0):
            rate = self.initial_rate()
        keep = math.exp(-duration / self.memory_time(rate))
        self._ema_impulse = keep * self._ema_impulse + impulse
        self._ema_time = keep * self._ema_time + duration
        sigma_avg = STRESS_TO_PAPER * self._ema_impulse / (self.length * self._ema_time)
        error = sigma_avg / self.target - 1.0
        # the wall's speed is proportional to the stress error, in units of the disks' r.m.s.
        # normal velocity, and saturates at that velocity, alike in and out (the piston never
        # outruns the disks; a clip that differed in and out would bias a noisy stress)
        v_rms = math.sqrt(float(np.mean(self.sim.v**2)))
        speed = min(max(run.control_gain * error, -WALL_SPEED), WALL_SPEED)
        self._set_wall_motion(speed * v_rms, duration)

    def _set_wall_motion(self, velocity, duration):
        """Move the upper wall at ``velocity`` for at most twice ``duration`` (about two control
        intervals: the next step normally comes first)."""
        sim = self.sim
        self._anchor_strain()
        y_now = sim.upper_wall
        horizon = 2.0 * duration
        y_end = y_now + velocity * horizon
        if y_end > sim.prm[eg.P_LY]:
            # the cells cover the gap with room to spare; grow them when H outgrows that
            self._check_grid_growth(2.0 * y_end)
            sim.prm[eg.P_YHI] = y_now
            sim.prm[eg.P_TWALL] = sim.now
            sim.prm[eg.P_VWALL] = 0.0
            sim.prm[eg.P_YREACH] = y_now
            sim.grow_wall_grid(2.0 * y_end)
        reach = min(y_now, y_end) - 1e-9 * y_now
        todo = eg.set_upper_wall_motion(sim.state, sim.now, velocity, reach, sim.prm, sim.iprm)
        self.wall_stop = sim.now + horizon
        sim.process(todo)

    def _check_grid_growth(self, capacity):
        """Refuse to grow the cell grid past what can be indexed or held in memory (a stress
        too low for the disks to hold: the gap grows without end)."""
        nx, ny = cells_along(self.length), cells_along(capacity)
        memory = physical_memory()
        if not nx * ny <= MAX_CELLS or (memory is not None and 4 * nx * ny > memory / 2):
            raise RunError(
                f"the gap grew to H = {self.height:.4g} R at {self.cpp:.1f} collisions per "
                f"particle, and its cell grid would need {nx:.0f} x {ny:.0f} cells: "
                f"cell.normal_stress = {self.target:.4g} is too low for "
                f"{self.sim.n} disks to hold; raise it"
            )

    def _stop_wall(self):
        sim = self.sim
        self._anchor_strain()
        y_now = sim.upper_wall
        todo = eg.set_upper_wall_motion(sim.state, sim.now, 0.0, y_now, sim.prm, sim.iprm)
        self.wall_stop = math.inf
        sim.process(todo)

    # ------------------------------------------------------------------ convergence
    def _after_control(self):
        # the cell grid is chosen again at each of the convergence judge's steps (at history
        # lengths that grow by a fixed rule: where the run stops never changes them)
        if math.isnan(self.converged_at) and len(self.history) >= self.next_judge:
            self._choose_cell_grid()
        super()._after_control()

    def judge_settling(self):
        """The drift tests over the judging window, the later half of the settling so far
        (None while it is shorter than its least length): a list of
        ``(name, drift, error, mean, tolerance, passed)``."""
        sel = self._judging_window()
        if sel is None:
            return None
        h = self.history
        t = h["time"]
        tw = t[sel]
        names, kinds = ["energy", "H", "nu_bulk"], [None, None, None]
        for k in range(BANDS):
            for kind in ("u_band", "nu_band"):
                names.append(f"{kind}{k}")
                kinds.append(kind)
        columns = np.column_stack([h[name][sel] for name in names])
        tests = drift_tests(names, tw, columns, kinds)
        # the wall stresses over each control interval of the window
        k0 = int(np.argmax(sel))
        rows = slice(max(k0 - 1, 0), None)
        dt = np.diff(t[rows])
        scale = 0.5 * STRESS_TO_PAPER / self.length
        with np.errstate(invalid="ignore", divide="ignore"):
            sigma_yy = scale * np.diff(h["impulse_hi_y"][rows] - h["impulse_lo_y"][rows]) / dt
            sigma_xy = scale * np.diff(h["impulse_lo_x"][rows] - h["impulse_hi_x"][rows]) / dt
        ends = t[rows][1:]
        tests += drift_tests(["sigma_yy", "sigma_xy"], ends, np.column_stack([sigma_yy, sigma_xy]))
        verdict = [test.as_tuple() for test in tests]
        if self.target is not None:
            # the stress over the window against sigma_N, with its blocking error
            ok = dt > 0
            ratio = sigma_yy[ok] / self.target
            mean = float(np.sum(ratio * dt[ok]) / np.sum(dt[ok]))
            err = block_error(ratio, dt[ok]).error
            off = abs(mean - 1.0)
            verdict.append(("sigma_yy/sigma_N", mean - 1.0, err, mean, STRESS_TOL,
                            bool(off <= max(STRESS_TOL, 3.0 * err))))  # fmt: skip
        return verdict

    # ------------------------------------------------------------------ running
    def _time_stops(self):
        return [self.wall_stop]

    def _compiled_steps(self, next_mark, poll_every):
        """Settling (once its control steps are scheduled in time: the first comes by
        collisions) in :func:`granflow.flows.couette_control.settle_between`; averaging in
        :func:`granflow.flows.couette_sampling.average_between`."""
        if self.phase == "settle":
            if not self.compiled_control or self.next_control_time == math.inf:
                return False
            self._settle_compiled(next_mark, poll_every)
            return True
        if not self.compiled_sampling or self.window is None:
            return False
        self._average_compiled(next_mark, poll_every)
        return True

    def _control_state(self, next_mark, poll_every):
        """The control's state and settings as the compiled loops read them
        (:mod:`granflow.flows.couette_control`)."""
        run = self.config.run
        ctl = np.full(cc.K_SIZE, math.nan)
        start = self.starts["settle"]
        cpp_len, strain_len = self.lengths("settle")
        limit = run.settle_limit
        ctl[[cc.K_T_LAST, cc.K_INC_LAST]] = self.last_control
        ctl[[cc.K_RATE_C, cc.K_RATE_T]] = self.rate.collisions, self.rate.time
        ctl[[cc.K_KIN0, cc.K_KIN1, cc.K_KIN2]] = self.kinetic
        ctl[cc.K_ENSKOG] = self.enskog_time
        ctl[cc.K_TC_REL] = math.nan if self.tc_relative is None else self.tc_relative
        ctl[cc.K_TC] = self.tc
        ctl[cc.K_NEXT_CONTROL] = self.next_control_time
        ctl[cc.K_LAST_IMPULSE] = self._last_impulse
        ctl[cc.K_EMA_IMPULSE] = self._ema_impulse
        ctl[cc.K_EMA_TIME] = self._ema_time
        ctl[cc.K_TARGET] = math.nan if self.target is None else self.target
        ctl[cc.K_WALL_STOP] = self.wall_stop
        ctl[[cc.K_T_A, cc.K_STRAIN_A, cc.K_H_A]] = self.strain_anchor
        ctl[cc.K_STRAIN] = self.strain
        ctl[cc.K_MEMORY] = run.control_memory
        ctl[cc.K_MEMORY_STRAIN] = run.control_memory_strain
        ctl[cc.K_EVERY] = run.control_every
        ctl[cc.K_GAIN] = run.control_gain
        ctl[cc.K_U] = self.wall_speed
        ctl[cc.K_LENGTH] = self.length
        ctl[cc.K_BETA] = self.config.material.inertia
        ctl[[cc.K_CPP0, cc.K_STRAIN0]] = start["cpp"], start["strain"]
        ctl[[cc.K_CPP_LEN, cc.K_STRAIN_LEN]] = cpp_len, strain_len
        ctl[cc.K_LIMIT] = math.nan if limit is None else limit
        ctl[cc.K_CONVERGED] = 0.0 if math.isnan(self.converged_at) else 1.0
        ctl[cc.K_MARK] = next_mark
        ctl[cc.K_POLL] = poll_every
        ctl[cc.K_NEXT_JUDGE] = self.next_judge
        ctl[cc.K_WALL_SPEED_MAX] = WALL_SPEED
        ctl[cc.K_STRESS_UNIT] = STRESS_TO_PAPER
        ctl[cc.K_RATE_AVG] = self.rate_at_average
        ctl[cc.K_MARGIN] = self.config.measure.bulk_margin
        return ctl

    def _take_control_state(self, ctl):
        """Back from a compiled loop: the control's state it moved on."""
        self.last_control = (float(ctl[cc.K_T_LAST]), int(ctl[cc.K_INC_LAST]))
        self.rate.collisions, self.rate.time = float(ctl[cc.K_RATE_C]), float(ctl[cc.K_RATE_T])
        self.kinetic = [float(ctl[cc.K_KIN0]), float(ctl[cc.K_KIN1]), float(ctl[cc.K_KIN2])]
        self.enskog_time = float(ctl[cc.K_ENSKOG])
        self.tc = float(ctl[cc.K_TC])
        self.next_control_time = float(ctl[cc.K_NEXT_CONTROL])
        self._last_impulse = float(ctl[cc.K_LAST_IMPULSE])
        self._ema_impulse = float(ctl[cc.K_EMA_IMPULSE])
        self._ema_time = float(ctl[cc.K_EMA_TIME])
        self.wall_stop = float(ctl[cc.K_WALL_STOP])
        self.strain_anchor = (float(ctl[cc.K_T_A]), float(ctl[cc.K_STRAIN_A]),
                              float(ctl[cc.K_H_A]))  # fmt: skip
        self.strain = float(ctl[cc.K_STRAIN])

    def _squares(self):
        """Room for the disks' v^2 (the stress control's r.m.s. velocity; not checkpointed)."""
        scratch = getattr(self, "_scratch", None)
        if scratch is None or scratch.shape[0] != self.sim.n:
            scratch = self._scratch = np.empty(self.sim.n)
        return scratch

    def _settle_compiled(self, next_mark, poll_every):
        """The settling's iterations in :func:`granflow.flows.couette_control.settle_between`,
        then the step it left to the experiment, if any."""
        prof = self.profiles
        if self._row is None:
            self._history_row()  # builds the row's scratch
        out, bulk, cuts = self._row
        h = self.history
        h.reserve(64)  # the loop returns when the room is full
        rows = np.array([h.count], dtype=np.int64)
        ctl = self._control_state(next_mark, poll_every)
        code = self.sim.run_with(cc.settle_between, math.inf, None, ctl, h.rows, rows,
                                 prof.edges_over_H, prof._edges, prof._sample_sums, bulk, cuts,
                                 out, prof.radius, self._squares(), 2.0,
                                 self.sim.lab_scratch())  # fmt: skip
        h.count = int(rows[0])
        self._take_control_state(ctl)
        if code == -1 - cc.NEEDS_STEP:
            self._after_step()
        elif code == -1 - cc.NEEDS_JUDGE:
            self._after_control()

    def _after_step(self):
        if self.sim.now >= self.wall_stop:
            self._stop_wall()
        super()._after_step()

    def run(self, callback=None, checkpoint=None, checkpoint_every=None, frame_every=None):
        super().run(callback, checkpoint, checkpoint_every, frame_every)
        self.stats_at_end = self.sim.stats()
        return self

    def _choose_cell_grid(self):
        """Slide the cell rows where they pay, else move the grid as a whole at U/2: at each
        step of the settling's convergence judge, at the end of settling and at each sample
        where the averaging window merges its records (at sample numbers that double: where
        the run stops never changes them), the rows are kept or restored where they spare at
        least :data:`CROSSINGS_PAY` cell crossings a collision against the moving grid,
        estimated from the disks now (a disk crosses columns at its speed relative to its
        cells, ``|u - v_cells| / cw`` a unit time) and the collision rate since the last
        choice (at the first, the settling's rate meter's). A dense flow, whose disks collide
        far more often than they stream across a cell, or a type-A flow, whose slip the rows'
        U y / H does not follow, has its grid moved as a whole. A choice of bookkeeping: the
        collisions are the same but for round-off."""
        sim = self.sim
        last = getattr(self, "_grid_chosen_at", None)
        self._grid_chosen_at = (sim.now, sim.increments)
        if last is not None and sim.now > last[0]:
            rate = (sim.increments - last[1]) / (sim.n * (sim.now - last[0]))
        else:
            rate = self.rate.rate
        gamma = row_shear(self.config.cell)
        if gamma == 0.0 or not (math.isfinite(rate) and rate > 0):
            return
        u = sim.u
        ch = float(sim.prm[eg.P_CH])
        rows = np.clip(np.floor(sim.positions()[:, 1] / ch), 0, sim.iprm[eg.IP_NY] - 1)
        half = 0.5 * self.wall_speed
        spared = np.abs(u - half).sum() - np.abs(u - gamma * (rows + 0.5) * ch).sum()
        crossings = spared / float(sim.prm[eg.P_CW])  # a unit time
        collisions = 0.5 * sim.n * rate  # (two disk-collisions a pair)
        self.crossings_spared = crossings / collisions
        slide = self.crossings_spared >= CROSSINGS_PAY
        if slide != sim.sliding_rows:
            sim.set_cell_grid(**({"grid_shear": gamma} if slide else {"grid_speed": half}))

    def _open_window(self):
        sim = self.sim
        self._choose_cell_grid()
        if math.isnan(self.converged_at):
            warnings.warn(
                f"the run had not converged after {self.cpp:.0f} collisions per particle and "
                f"a strain of {self.strain:.3g} ({self.not_converged_reason()}); the averages "
                "may not be steady: raise run.settle or run.settle_strain",
                ConvergenceWarning,
                stacklevel=4,
            )
        run = self.config.run
        sim.iprm[eg.IP_NSTRIP] = run.strips
        sim.strip_vir = np.zeros((run.strips, 4))
        sim.iprm[eg.IP_NANGLE] = self.config.measure.angle_bins
        sim.angle_hist = np.zeros(self.config.measure.angle_bins, dtype=np.int64)
        self._set_bulk_window()
        # distributions and pair correlations every measure.every collisions per particle,
        # rounded to a whole number of sample intervals
        every = self.config.measure.every / self.rate_at_average
        self.distribution_every = max(1, round(every / self.sample_dt))
        self.h_ref = self.height
        from granflow.flows.couette_results import window_shapes

        self.window = AveragingWindow(window_shapes(self.profiles))
        self.window.open(self._totals())

    def _totals(self):
        """The running totals the averaging window keeps (see couette_results)."""
        sim = self.sim
        a, c = sim.acc, sim.counts
        prof = self.profiles.to_arrays()
        nstrip = self.profiles.nstrips
        return self.window.layout.pack({
            "sums": prof["sums"], "densities": prof["densities"],
            "height_sum": prof["height_sum"], "n_samples": prof["n_samples"],
            "dh": self.dh[0], "dh2": self.dh[1], "time": sim.now, "strain": self.strain,
            "wall": a[[eg.A_LO_X, eg.A_LO_Y, eg.A_HI_X, eg.A_HI_Y]],
            "strip_virial": sim.strip_vir[:nstrip],
            "counts": c[[eg.C_PAIR, eg.C_WALL_LO, eg.C_WALL_HI, eg.C_TC]].astype(np.float64),
        })  # fmt: skip

    def _set_bulk_window(self):
        """Collision angles are counted in the bulk: midpoints at least bulk_margin H from
        either wall (the window follows the wall)."""
        margin = self.config.measure.bulk_margin
        h = self.height
        self.sim.prm[eg.P_BULK_LO] = margin * h
        self.sim.prm[eg.P_BULK_HI] = (1.0 - margin) * h

    def _controls_while_averaging(self):
        # at a fixed gap the control has nothing to do: the wall and the bulk window stay put
        return self.target is not None

    def _average_compiled(self, next_mark, poll_every):
        """The averaging's iterations in :func:`granflow.flows.couette_sampling.average_between`
        up to the next mark or the next step it leaves to the experiment, then that step; the
        window is given what the loop's samples added."""
        sim = self.sim
        prof = self.profiles
        window = self.window
        start = self.starts["average"]
        cpp_len, strain_len = self.lengths("average")
        free = free_samples(window, MERGE_CAP)
        goal = np.array([start["cpp"], start["strain"], cpp_len, strain_len * (1.0 - STRAIN_TOL)])
        scal = np.array([prof._height_sum, prof._n_samples, self.dh[0], self.dh[1], self.h_ref])
        vel, pairs, contacts, dist, ready = self._distribution_scratch()
        ints = np.zeros(11, dtype=np.int64)
        ints[:3] = free, window.pending, window.record_len
        ints[5:9] = self.samples, self.distribution_every, ready, self.target is not None
        marks = np.empty((free // window.record_len + 1, window.layout.size))
        sg, cg = self.sample_grid, self.control_grid
        grid = np.array([sg.start, sg.step, float(sg.index), cg.start, cg.step, float(cg.index)])
        ctl = self._control_state(next_mark, poll_every)
        sim.run_with(average_between, math.inf, None, grid, goal, ctl, self.length, prof.radius,
                     prof.edges_over_H, prof._edges, prof._sample_sums, prof._sums,
                     prof._densities, scal, ints, marks, dist, vel, pairs, contacts,
                     self._squares(), sim.lab_scratch())  # fmt: skip
        self._take_control_state(ctl)
        taken = int(ints[3])
        prof._height_sum = float(scal[0])
        prof._n_samples = int(scal[1])
        self.dh = (float(scal[2]), float(scal[3]))
        sg.index = int(grid[2])
        cg.index = int(grid[5])
        self.samples += taken
        if ints[9] < 0:  # cannot happen: the velocity entries were sized for every H
            raise RuntimeError("the velocity distribution's entries were too few")
        self.velocity._n_samples = int(vel[-1][0])
        self.pairs._n_samples = int(pairs[-1][0])
        self.pairs._n_test += int(ints[10])
        self.pairs._area_x = float(dist[cs.D_AREA_X])
        self.pairs._band_area = float(dist[cs.D_BAND_AREA])
        written = 0
        for _ in range(taken):
            if window.needs_totals():
                window.sampled(marks[written])
                written += 1
            else:
                window.skipped()
        if written != ints[4]:  # cannot happen: the loop and the window disagree on records
            raise RuntimeError(f"{ints[4]} marks written, {written} expected")
        self._after_step()  # whatever it left due now (nothing if it stopped at a mark)

    def _distribution_scratch(self):
        """The distributions' arrays for the compiled loop, with room for every sample at a
        gap above half today's: ``(velocity, pairs, contacts, settings, ready)``; ``ready`` 0
        while the pair correlations have no scratch (their first sample finds the disks'
        order by height afresh: the experiment takes it)."""
        n = self.sim.n
        h = self.height
        prof = self.profiles
        v = self.velocity
        _, _, moments = v._strip_scratch(prof.nstrips)  # (the loop uses the profiles' strips)
        h_min = 0.5 * h
        # a disk meets at most 2R / (the narrowest strip) + 2 strips
        narrowest = float(np.min(np.diff(prof.edges_over_H))) * h_min
        per_disk = min(prof.nstrips, int(2.0 * v.radius / narrowest) + 2)
        entries = v._scratch["entries"]
        if entries[2].shape[0] < n * per_disk:
            size = n * per_disk
            entries = (np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64),
                       np.empty(size))  # fmt: skip
            v._scratch["entries"] = entries
        vel = (moments, v._scratch["local"], v._count_table, v._count_sq_table, v._total_table,
               *entries, np.array([v._n_samples]))  # fmt: skip
        p = self.pairs
        scratch = getattr(p, "_scratch", None)
        ready = int(scratch is not None and scratch[0].shape[0] == n)
        if not ready:
            scratch = (np.empty(0), np.empty(0), np.empty(0, dtype=np.int64), np.empty(0),
                       np.empty(0))  # fmt: skip
        xs, ys, order, ysorted, avail = scratch
        pairs = (p._counts_y, p._counts_x, p._area_y, avail, xs, ys, order, ysorted,
                 np.array([p._n_samples]))  # fmt: skip
        c = self.contacts
        if getattr(c, "_scratch", None) is None:
            c._scratch = CellScratch()
        cs_ = c._scratch.ready(n)
        contacts = (c._counts, cs_.x, cs_.y, cs_.index, cs_.start, cs_.order, cs_.cell_of)
        dist = np.empty(14)
        dist[cs.D_RADIUS] = v.radius
        dist[cs.D_BR2] = v.beta * v.radius**2
        dist[cs.D_X_MAX] = v.x_max
        dist[cs.D_BINS] = v.bins
        dist[cs.D_TEST_HW] = p.test_halfwidth
        dist[cs.D_LAYER_HW] = p.layer_halfwidth
        dist[cs.D_R_MAX] = p.r_max
        dist[cs.D_R_BIN] = p.r_max / p.bins
        dist[cs.D_CONTACT] = 2.0 * 1.0  # 2R of accumulate_contact_records' default R = 1
        dist[cs.D_TOL] = CONTACT_TOL
        dist[cs.D_H_MIN] = h_min
        dist[cs.D_MARGIN] = self.config.measure.bulk_margin
        dist[cs.D_AREA_X] = p._area_x
        dist[cs.D_BAND_AREA] = p._band_area
        return vel, pairs, contacts, dist, ready

    def _sample(self):
        # the compiled measurements read the engine's records (positions at sim.now)
        kin, now, h = self.sim.lab_records(), self.sim.now, self.height
        self.profiles.accumulate_records(kin, now, self.length, h)
        dh = h - self.h_ref
        self.dh = (self.dh[0] + dh, self.dh[1] + dh * dh)
        if (self.samples - 1) % self.distribution_every == 0:
            # the distributions and pair correlations
            self.velocity.accumulate_records(kin, now, self.profiles, h)
            self.pairs.accumulate_records(kin, now, self.length, h)
            margin = self.config.measure.bulk_margin
            self.contacts.accumulate_contact_records(
                kin, now, self.length, margin * h, (1.0 - margin) * h, CONTACT_TOL
            )
        # the running totals are kept at the records' ends and at the window's last sample
        if self.window.needs_totals() or self.met("average"):
            record_len = self.window.record_len
            self.window.sampled(self._totals())
            if self.window.record_len != record_len:  # the window merged its records
                self._choose_cell_grid()
        else:
            self.window.skipped()

    def _averaging_factor(self):
        """The window's drift tests as results.nc gives them (steady_while_averaging)."""
        from granflow.flows.couette_results import CouetteAverages, steady_tests

        est = self.window.estimate(CouetteAverages(self), clock="time")
        return lengthening(steady_tests(est))

    # ------------------------------------------------------------------ results
    def results(self):
        """The ``results.nc`` Dataset: profiles over ``y`` and the scalars of section 3 and 5,
        each with its standard error (:mod:`granflow.flows.couette_results`)."""
        from granflow.flows.couette_results import couette_results

        return couette_results(self)
