r"""Gravity-driven flow down an inclined chute: the paper's second flow (sections 1 and 2).

The chute is periodic in x with length L; only the bottom is closed, by a floor at y = 0 (flat,
type A or type B, or bumpy: a row of fixed disks centred on the floor line), and the top is a
free surface. In the chute's frame (x down the slope, y normal to the floor) gravity is
``g (sin(angle), -cos(angle))``. The disks start on a randomly perturbed square lattice just
above the floor, nearly at rest, and gravity does the rest.

Units
-----
g = R = m = 1: velocities in sqrt(g R) (replacing the Couette cell's wall speed U), times in
sqrt(R / g) (``run.tc`` too), energies per disk in m g R, and stresses in rho_p g R with
rho_p = m / (pi R^2) the disk's own areal density (the Couette cell's sigma / (rho_p U^2) with
U -> sqrt(g R)). In this unit the weight of the disks above a height y presses on it with
``sigma_yy = cos(angle) * int_y^inf nu dy'`` (the solid area above y per unit length, in R).

What is measured (results.nc)
-----------------------------
* Strips. The profiles use ``run.strips`` strips of equal height between the floor line y = 0
  and a fixed top ``y_top`` (``strip_height``), measured as in the Couette cell (exact area
  fractions, :class:`~granflow.measure.strips.StripProfiles`). The surface moves, so the strips
  do not follow it: ``y_top`` is fixed when averaging starts, ``cell.strip_height`` or by
  default 1.25 times the highest disk top seen over the last window of the settling phase plus
  2R, a range that covers the flow with nu -> 0 above the surface. The fraction of disks whose
  centre lies above ``y_top`` is reported (``mass_above_strips``).
* Flow rate ``flow_rate``: the mass flux per unit width, in disks per unit time,
  ``Q = int nu u dy / (pi R^2) = sum_i u_i / L`` (exact: the x-average of the number density
  times u is the disks' total velocity over L), time-averaged.
* Surface height ``surface_height``: the height below which 99 % of the disks' area lies
  (:func:`~granflow.measure.surface.mass_height`), time-averaged.
* Depth-averaged velocity ``mean_velocity``: the mass-weighted one,
  ``int nu u dy / int nu dy = sum_i u_i / N = Q L / N``.
* Stresses. ``sxy`` and ``syy`` are the total momentum fluxes through the planes of each strip
  (strip-averaged), with the Couette cell's signs (``sigma_xy = -P_yx``, ``sigma_yy = P_yy``,
  positive when the floor is dragged down the slope and pressed): a kinetic part, the disks
  whose centres lie in the strip, ``sum m u v / (L h)`` with lab-frame velocities (so the
  convective flux rho <u><v> is included), and a collisional part from the event loop, each
  collision's virial shared along its line of centres, the floor's contacts included (the line
  from the disk's centre to the contact point or the fixed disk's centre). This Irving-Kirkwood
  pair with point masses at the centres obeys the momentum balance exactly in the steady mean:
  with ``solid_above(y) = pi / L * #{centres above y}`` (strip-averaged),

      sxy(y) = sin(angle) solid_above(y),   syy(y) = cos(angle) solid_above(y),

  so ``sxy / syy = tan(angle)`` at every height. (With the Cauchy sign, tension positive, the
  ratio is ``-sigma_xy / sigma_yy = tan(angle)``.) ``balance_xy = sxy - sin(angle)
  solid_above`` and ``balance_yy`` are the residuals, with their errors. The area-weighted
  kinetic stresses ``pk_*`` of the paper's profiles and the collisional ``pc_*`` are reported
  as in the Couette cell; they differ from ``sxy``, ``syy`` by a smoothing over a disk's height.
* The floor's stresses ``sigma_xy_floor``, ``sigma_yy_floor`` from its impulses; in a steady
  state they carry the whole weight: ``sin(angle) pi N / L`` and ``cos(angle) pi N / L``.
* Sampling: the averages are time averages. The state is sampled at fixed intervals of time
  (collisions cluster in time, and a schedule in collisions would weight the busy moments),
  ``run.sample_every`` collisions per particle apart on average: the interval is that over the
  collision rate of the later half of the settling phase (:mod:`granflow.flows.base`), fixed
  when averaging starts. The
  collisional virial and the floor's impulses are summed over each interval.
* Errors ``<name>_err``: standard errors by blocking (:mod:`granflow.measure.blocking`) of the
  sampled series; nu, u and T profiles by a jackknife over blocks of the per-strip sums.

Steady state and regimes
------------------------
Every ``run.control_every`` collisions per particle the run records the kinetic energy per disk
K, the flow rate Q and the surface height h. The flow is judged steady when none of them drifts
over the last window (a fifth of the settling phase, at least 20 collisions per particle): the
drift across the window of a straight-line fit against time is below three of its standard
errors (the residuals' autocorrelation time taken into account: a small flow's kinetic energy
swings slowly) or below 2 % (K, Q) and 1 % (h) of the mean. At the end of settling the regime is
decided (``regime`` in results.nc):

* ``"arrested"``: the flow came to rest. Over the window K is not rising and either its mean
  is below ``ARREST_ENERGY`` (1e-2 m g R per disk, an r.m.s. speed of 0.14 sqrt(g R): a
  creeping bed, kept from rest only by the TC guard's elastic collisions), or it fell below a
  thousandth of its largest value, or the TC guard made more than 90 % of the collisions
  elastic (a bed collapsing onto the floor: the collisions pile up in time, and a schedule in
  collisions per particle no longer advances the flow), or time stopped advancing. Judged as
  soon as it holds (after the first window), which ends the run.
* ``"accelerating"``: not steady, with K rising over the window: no plateau; or, at once,
  K passed ``RUNAWAY_ENERGY`` (1e5 m g R per disk, speeds of hundreds of sqrt(g R): the flow
  runs away, and its disks fly so high that round-off would soon matter).
* ``"arrested"`` too, at the end of settling, when K is not steady and fell by more than half
  over the window (a flow coming to rest slowly).
* ``"steady"``: steady by the drift test, or not steady but neither rising nor falling fast (a
  ``ConvergenceWarning`` then says which quantity drifts). The drift test is applied to the
  averaging window as well; ``steady_while_averaging`` says whether it passed (a warning if
  not).

Only a steady flow is averaged; otherwise the run stops after settling, with a one-line
``RegimeWarning``, and results.nc holds the regime and the settling history.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr

from granflow import engine as eg
from granflow.flows.base import Experiment
from granflow.flows.chute_cell import FLOOR_START_GAP
from granflow.flows.convergence import DRIFT_LENGTHENING
from granflow.flows.couette import ConvergenceWarning
from granflow.measure.blocking import TimeSeries, integrated_autocorrelation_time, jackknife
from granflow.measure.strips import StripProfiles
from granflow.measure.surface import mass_height
from granflow.sections import Material
from granflow.simulation import Simulation

__all__ = ["ChuteRun", "RegimeWarning", "bagnold_fit", "chute_simulation"]

STRESS_UNIT = math.pi  # sigma / (rho_p g R) per (m g / R), m = R = g = 1: rho_p = 1 / pi
START_PERTURBATION = 0.1  # r.m.s. of the random start velocities and spins, in sqrt(g R)
SURFACE_FRACTION = 0.99  # the surface height holds this fraction of the disks' area below it
STRIP_TOP_FACTOR = 1.25  # default strip top: this times the highest disk top seen, ...
STRIP_TOP_MARGIN = 2.0  # ... plus this (in R)
ARREST_ENERGY = 1e-2  # kinetic energy per disk (m g R) below which the flow is at rest, ...
ARREST_DECAY = 1e-3  # ... or below this fraction of its largest value, ...
ARREST_TC_SHARE = 0.9  # ... or the TC guard on more than this share of the collisions
ARREST_FALL = 0.5  # at the end of settling: K fell by more than this share over the window
MIN_WINDOW = 20.0  # collisions per particle: the least window of the drift test
DRIFT_TOLERANCE = {"energy": 0.02, "flow_rate": 0.02, "surface": 0.01}
REGRID_FILL = 0.75  # the cells are regridded when the surface passes this share of them, ...
REGRID_MAX_CELLS = 16  # ... up to this many cells a disk (above, the open top row holds them)
BAGNOLD_MARGIN = 2.0  # R: the velocity fit leaves out the layers this close to floor and surface
RUNAWAY_ENERGY = 1e5  # m g R per disk (speeds of ~450 sqrt(g R)): accelerating, stop at once

# columns of the per-strip sums sampled for the profiles' errors
_SUMS = ("w", "wu", "wv", "wo", "wuu", "wvv", "woo")


class RegimeWarning(UserWarning):
    """The chute flow was not steady (it accelerated or came to rest): it was not averaged."""


def _floor_material(cell, material: Material) -> Material:
    """The material with the floor's restitution for the flat wall (``cell.floor_restitution``;
    the fixed disks of a bumpy floor get it through the engine's ``floor_restitution``)."""
    if cell.floor_restitution is None:
        return material
    return Material(**{**material.model_dump(), "wall_restitution": cell.floor_restitution})


def chute_simulation(config) -> Simulation:
    """The chute's start: a randomly perturbed square lattice of solid fraction
    ``cell.start_solid_fraction`` just above the floor's top, velocities and spins randomly
    perturbed about rest, gravity ``(sin(angle), -cos(angle))``, an open top."""
    from granflow.initial import perturbed_square_lattice

    cell = config.cell
    rng = np.random.default_rng(config.run.seed)
    n = cell.particles
    length = cell.length
    h0 = cell.start_height
    x, y = perturbed_square_lattice(n, length, h0, 1.0, rng)
    y = y + cell.floor_top + FLOOR_START_GAP
    u = START_PERTURBATION * rng.standard_normal(n)
    v = START_PERTURBATION * rng.standard_normal(n)
    w = START_PERTURBATION * rng.standard_normal(n)
    material = _floor_material(cell, config.material)
    floor = None
    if cell.floor == "bumpy":
        floor = np.arange(cell.floor_count) * cell.floor_pitch
    capacity = cell.height_capacity
    return Simulation(
        x, y, u, v, w, lx=length, ly=capacity, periodic_y=False, material=material,
        wall_type={"A": 1, "B": 2, "bumpy": 1}[cell.floor], y_lo=0.0, y_hi=capacity,
        tc=config.run.tc, height_capacity=capacity, gravity=cell.gravity, floor_disks=floor,
        floor_restitution=material.wall_restitution if floor is not None else None,
        open_top=True,
    )  # fmt: skip


#: The chute's columns of the history (beside the shared ones: time, collisions per particle,
#: ...), recorded at every control step of both phases.
HISTORY = (
    "energy",  # kinetic energy per disk, m g R
    "flow_rate",  # disks per unit time
    "surface",  # 99 % area height, R
    "top",  # highest disk top, R
    "tc_share",  # share of the interval's collisions the TC guard made elastic
    "collision_rate",  # per disk per unit time
)


def _drift(t, values, rel):
    """(steady, slope): the drift across the window of a straight-line fit of ``values``
    against ``t`` is below three of its standard errors (inflated by the residuals'
    autocorrelation time) or below ``rel`` of the mean."""
    t = np.asarray(t, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.size < 4 or np.ptp(t) <= 0.0 or not np.all(np.isfinite(values)):
        return False, math.nan
    slope, intercept = np.polyfit(t, values, 1)
    resid = values - (slope * t + intercept)
    # the residuals of a fluctuating flow are correlated over many entries: the slope's error
    # grows with the square root of their integrated autocorrelation time
    tau = integrated_autocorrelation_time(resid).tau
    inflation = tau if math.isfinite(tau) and tau > 1.0 else 1.0
    se = math.sqrt(inflation * resid.var(ddof=2) / (values.size * t.var()))
    drift = abs(slope) * np.ptp(t)
    return bool(drift <= max(3.0 * se * np.ptp(t), rel * abs(values.mean()))), float(slope)


class ChuteRun(Experiment):
    """A chute experiment: settle, decide the regime, then average a steady flow.

    ``run()`` advances through both phases (and continues exactly after a checkpoint is
    loaded); ``results()`` returns the ``results.nc`` Dataset; ``regime`` is ``"steady"``,
    ``"accelerating"`` or ``"arrested"`` once decided (None before). ``sim`` may be a state
    run beforehand: the phases then count from its collisions per particle.
    """

    def __init__(self, config, sim: Simulation | None = None):
        self.config = config
        self.sim = sim if sim is not None else chute_simulation(config)
        cell = config.cell
        self.length = cell.length
        self.angle = cell.angle
        self.gx, self.gy = cell.gravity
        self.regime = None
        self.regime_reason = ""
        self.averaging_drift = ""  # what drifted over the averaging window ("" if nothing)
        self.converged_at = math.nan
        self.window = None
        self.profiles = None
        self.strip_top = math.nan
        self.series = {}
        self._last_check = self._totals()
        self._last_sample = None
        self.stats_at_end = None
        # the phases count from the state given (a state settled elsewhere continues)
        self._init_schedule()

    # ------------------------------------------------------------------ state
    def _totals(self):
        """(time, disk-collisions, collisions, TC-guarded collisions) now; a pair collision is
        two disk-collisions (collisions per particle count those) but one collision."""
        c = self.sim.counts
        collisions = int(c[eg.C_PAIR] + c[eg.C_WALL_LO] + c[eg.C_WALL_HI] + c[eg.C_FIXED])
        return self.sim.now, self.sim.increments, collisions, int(c[eg.C_TC])

    @property
    def capacity(self) -> float:
        """Height the cell grid covers (disks above it stay filed in the top row)."""
        return float(self.sim.prm[eg.P_LY])

    def _regrid(self, capacity):
        """Cells up to ``capacity``: the flow rose out of most of the grid (a fast, dilute
        flow); every event is predicted afresh on the new grid."""
        self.sim.grow_wall_grid(capacity)

    def _kinetic_state(self):
        """The bed's solid fraction (the disks' area over L times the surface height) and
        T_1 = (<u'^2> + <v'^2>) / 2 about the mean velocity, for Enskog's collision time."""
        sim = self.sim
        y = sim.positions()[:, 1]
        depth = max(mass_height(y, SURFACE_FRACTION, sim.radius), 2.0 * sim.radius)
        nu = min(sim.n * math.pi * sim.radius**2 / (self.length * depth), 0.8)
        t1 = 0.5 * (float(np.var(sim.u)) + float(np.var(sim.v)))
        return nu, max(t1, 1e-300)

    def _history_columns(self):
        return HISTORY

    def _history_row(self):
        """The chute's values at a control step (and the bed's nu and T_1)."""
        sim = self.sim
        now = self._totals()
        then = self._last_check
        self._last_check = now
        dt = now[0] - then[0]
        y = sim.positions()[:, 1]
        nu, t1 = self._kinetic_state()
        return {
            "energy": sum(sim.kinetic_energy()),
            "flow_rate": float(np.sum(sim.u)) / self.length,
            "surface": mass_height(y, SURFACE_FRACTION, sim.radius),
            "top": float(y.max()) + sim.radius,
            "tc_share": (now[3] - then[3]) / max(now[2] - then[2], 1),
            "collision_rate": (now[1] - then[1]) / (sim.n * dt) if dt > 0 else math.inf,
            "nu_kin": nu,
            "t1_kin": t1,
        }

    def _columns(self, sel=slice(None)) -> dict:
        """The history's columns (entries ``sel``) as arrays."""
        h = self.history
        return {name: h[name][sel] for name in h.columns}

    def _control(self, duration):
        """A control step: while averaging the history row is recorded here (while settling
        the base records it); a runaway is stopped at once; the cells grow with the flow."""
        sim = self.sim
        if self.phase == "average":
            self.history.append(time=sim.now, cpp=self.cpp, strain=self.strain,
                                increments=sim.increments, **self._history_row())  # fmt: skip
        energy = self.history["energy"][-1]
        if energy > RUNAWAY_ENERGY:
            self._stop("accelerating",
                       f"kinetic energy {energy:.3g} m g R per disk passed {RUNAWAY_ENERGY:g}: "
                       "a runaway")  # fmt: skip
            return
        surface = self.history["surface"][-1]
        rows = REGRID_MAX_CELLS * sim.n / int(sim.iprm[eg.IP_NX])
        most = max(self.capacity, rows * sim.cell_size * sim.radius)
        if surface > REGRID_FILL * self.capacity and self.capacity < most:
            self._regrid(min(2.0 * surface + 20.0, most))

    def _after_control(self):
        """While settling: when the flow first passes the drift test, and whether it came to
        rest (judged as soon as it holds)."""
        if self.complete:
            return
        sel = self._window()
        if sel is None:
            return
        if math.isnan(self.converged_at) and self._steady(sel):
            self.converged_at = self.cpp
        why = self._arrested(sel)
        if why:
            self._stop("arrested", why)

    def _window(self):
        """Indices of the history entries in the last window."""
        cpp = self.history["cpp"]
        span = max(0.2 * float(self.config.run.settle), MIN_WINDOW)
        if cpp.size == 0 or cpp[-1] - cpp[0] < span:
            return None
        return np.nonzero(cpp >= cpp[-1] - span)[0]

    def _steady(self, sel):
        h = self._columns(sel)
        return all(_drift(h["time"], h[name], rel)[0] for name, rel in DRIFT_TOLERANCE.items())

    def _arrested(self, sel):
        """Why the flow is at rest over the window ``sel`` ("" if it is not)."""
        h = self._columns(sel)
        energy = h["energy"]
        if np.ptp(h["time"]) <= 0.0:
            return "time stopped advancing: collisions pile up at one instant"
        steady, slope = _drift(h["time"], energy, DRIFT_TOLERANCE["energy"])
        if slope > 0.0 and not steady:
            return ""  # still speeding up (from the start, or accelerating)
        if energy.mean() < ARREST_ENERGY:
            return f"kinetic energy {energy.mean():.3g} m g R per disk, below {ARREST_ENERGY:g}"
        peak = float(np.max(self.history["energy"]))
        if energy[-1] < ARREST_DECAY * peak:
            return f"kinetic energy fell to {energy[-1] / peak:.1e} of its peak and still falls"
        share = float(np.mean(h["tc_share"]))
        if share > ARREST_TC_SHARE:
            return f"the TC guard made {share:.0%} of the collisions elastic: a collapsing bed"
        return ""

    def _decide_regime(self):
        """The regime at the end of settling (see the module docstring)."""
        sel = self._window()
        if sel is None:
            self.regime = "steady"
            self.regime_reason = "too short a settling phase to judge"
            warnings.warn(
                f"the settling phase ({self.cpp:.0f} collisions per particle) is too short to "
                f"judge a steady state (at least {MIN_WINDOW:g}); averaging anyway: raise "
                "run.settle",
                ConvergenceWarning,
                stacklevel=3,
            )
            return
        why = self._arrested(sel)
        if why:
            self._stop("arrested", why)
            return
        if self._steady(sel):
            self.regime = "steady"
            return
        h = self._columns(sel)
        steady, slope = _drift(h["time"], h["energy"], DRIFT_TOLERANCE["energy"])
        change = slope * np.ptp(h["time"]) / h["energy"].mean()
        span = f"{h['cpp'][-1] - h['cpp'][0]:.0f} collisions per particle"
        if not steady and change > 0.0:
            self._stop(
                "accelerating",
                f"kinetic energy still rising ({change:+.0%} over the last {span}), no plateau",
            )
            return
        if not steady and change < -ARREST_FALL:
            self._stop(
                "arrested",
                f"kinetic energy falling towards rest ({change:+.0%} over the last {span})",
            )
            return
        self.regime = "steady"
        drifting = ", ".join(self._drifting(sel))
        self.regime_reason = f"not judged steady ({drifting} drifting), but neither "
        self.regime_reason += "accelerating nor coming to rest"
        warnings.warn(
            f"the chute flow had not converged after {self.cpp:.0f} collisions per particle "
            f"({drifting} still drifting, neither accelerating nor coming to rest); the "
            "averages may not be steady: raise run.settle",
            ConvergenceWarning,
            stacklevel=3,
        )

    def _drifting(self, sel):
        """The names of the watched quantities that drift over the entries ``sel``."""
        h = self._columns(sel)
        names = {"energy": "K", "flow_rate": "Q", "surface": "h"}
        return [
            names[k] for k, rel in DRIFT_TOLERANCE.items() if not _drift(h["time"], h[k], rel)[0]
        ]

    def _stop(self, regime, why):
        """End the run in a regime that is not averaged."""
        self.regime = regime
        self.regime_reason = why
        self.complete = True
        warnings.warn(
            f"chute at {self.angle:g} degrees is {regime} after {self.cpp:.0f} collisions per "
            f"particle ({why}): not averaged",
            RegimeWarning,
            stacklevel=3,
        )

    # ------------------------------------------------------------------ running
    def _advance(self, collisions, t_stop):
        before = self.sim.increments
        super()._advance(collisions, t_stop)
        if self.sim.increments == before and t_stop == math.inf and self.regime is None:
            self._stop("arrested", "no collision is left to happen")

    def _after_step(self):
        if not self.complete:  # (a regime that is not averaged ends the run at once)
            super()._after_step()

    def _judging_rate(self):
        """The collision rate that fixes the sampling interval: over the settling's later half,
        or, with no settling history (a state settled elsewhere), over the state's past."""
        if len(self.history) >= 2:
            return super()._judging_rate()
        sim = self.sim
        return sim.increments / (sim.n * sim.now) if sim.now > 0.0 else self.initial_rate()

    def run(self, callback=None, checkpoint=None, checkpoint_every=None, frame_every=None):
        super().run(callback, checkpoint, checkpoint_every, frame_every)
        self.stats_at_end = self.sim.stats()
        if self.regime == "steady" and self.window is not None and not self.averaging_drift:
            drifting = self._window_drifting()
            if drifting:
                self.averaging_drift = ", ".join(drifting)
                warnings.warn(
                    f"the chute flow drifted while it was averaged ({self.averaging_drift}: "
                    "the drift test failed over the averaging window); the averages may not "
                    "be those of a steady flow: raise run.settle",
                    ConvergenceWarning,
                    stacklevel=2,
                )
        return self

    def _window_drifting(self):
        """The watched quantities that drift over the averaging window's control steps (none
        listed when it holds too few of them to be tested: then None)."""
        sel = np.nonzero(self.history["cpp"] >= self.window["cpp"])[0]
        return self._drifting(sel) if sel.size >= 4 else None

    def _averaging_factor(self):
        """The drift test of the averaging window that ``run`` applies at the end: a window
        that drifts (or holds too few control steps to be tested) is made twice as long."""
        if self.regime != "steady" or self.window is None:
            return None
        drifting = self._window_drifting()
        return DRIFT_LENGTHENING if drifting is None or drifting else 1.0

    def _start_averaging(self):
        """Decide the regime; average only a steady flow (the base fixes the intervals)."""
        if self.regime is None:
            self._decide_regime()
        if self.regime != "steady":
            self.complete = True
            return
        super()._start_averaging()

    def _open_window(self):
        """Fix the strips' top and open the averages."""
        sim = self.sim
        run = self.config.run
        top = self.config.cell.strip_height
        if top is None:
            sel = self._window()
            tops = self.history["top"] if sel is None else self.history["top"][sel]
            seen = max(max(tops, default=0.0), float(sim.positions()[:, 1].max()) + 1.0)
            top = STRIP_TOP_FACTOR * seen + STRIP_TOP_MARGIN
        self.strip_top = float(top)
        nstrip = run.strips
        # the collisional stress per strip, [0, strip_top] (the open top's P_YHI bounds them)
        sim.prm[eg.P_YHI] = self.strip_top
        sim.prm[eg.P_VWALL] = 0.0
        sim.prm[eg.P_TWALL] = sim.now
        sim.iprm[eg.IP_NSTRIP] = nstrip
        sim.strip_vir = np.zeros((nstrip, 4))
        beta = self.config.material.inertia
        self.profiles = StripProfiles(self.strip_top, nstrip, beta=beta)
        self.series = {
            name: TimeSeries()
            for name in ("flow_rate", "mean_velocity", "surface_height", "energy",
                         "floor_x", "floor_y", "above_strips")
        }  # fmt: skip
        for name in ("sxy", "syy", "solid_above"):
            self.series[name] = TimeSeries(columns=nstrip)
        for name in _SUMS:
            self.series[name] = TimeSeries(columns=nstrip)
        self.window = {
            "time": sim.now,
            "cpp": self.cpp,
            "acc": sim.acc.copy(),
            "counts": sim.counts.copy(),
        }
        self._last_sample = (sim.now, sim.strip_vir.copy(), sim.acc.copy())

    def _sample(self):
        sim = self.sim
        pos = sim.positions()
        x, y = pos[:, 0], pos[:, 1]
        u, v, w = sim.u, sim.v, sim.w
        top = self.strip_top
        length = self.length
        nstrip = self.profiles.nstrips
        h = top / nstrip
        then_t, then_vir, then_acc = self._last_sample
        dt = sim.now - then_t
        dvir = sim.strip_vir[:nstrip] - then_vir
        dacc = sim.acc - then_acc
        self._last_sample = (sim.now, sim.strip_vir[:nstrip].copy(), sim.acc.copy())
        self.profiles.accumulate(x, y, u, v, w, length, top)
        snap = self.profiles.instantaneous(y, u, v, w, length, top)
        wgt = snap.n_disks
        for name, value in (
            ("w", wgt), ("wu", wgt * snap.u), ("wv", wgt * snap.v), ("wo", wgt * snap.omega),
            ("wuu", wgt * (snap.uu + snap.u**2)), ("wvv", wgt * (snap.vv + snap.v**2)),
            ("woo", wgt * (snap.omega_var + snap.omega**2)),
        ):  # fmt: skip
            self.series[name].append(np.nan_to_num(value))
        # the momentum flux through the strips' planes, disks as points at their centres
        k = np.floor(y / h).astype(np.int64)
        inside = (k >= 0) & (k < nstrip)
        kin_uv = np.bincount(k[inside], weights=(u * v)[inside], minlength=nstrip)
        kin_vv = np.bincount(k[inside], weights=(v * v)[inside], minlength=nstrip)
        area = length * h
        sxy = -STRESS_UNIT * (kin_uv * dt + dvir[:, 2]) / area
        syy = STRESS_UNIT * (kin_vv * dt + dvir[:, 3]) / area
        edges = np.arange(nstrip) * h
        above = np.clip(y[:, None] - edges[None, :], 0.0, h).sum(axis=0)
        solid_above = STRESS_UNIT / length * above / h
        s = self.series
        s["sxy"].append(sxy, dt)
        s["syy"].append(syy, dt)
        s["solid_above"].append(solid_above * dt, dt)
        s["flow_rate"].append(float(np.sum(u)) / length * dt, dt)
        s["mean_velocity"].append(float(np.mean(u)) * dt, dt)
        s["surface_height"].append(mass_height(y, SURFACE_FRACTION, sim.radius) * dt, dt)
        s["energy"].append(sum(sim.kinetic_energy()) * dt, dt)
        s["above_strips"].append(float(np.mean(y > top)) * dt, dt)
        # the floor receives -J: dragged down the slope (+x) and pressed (-y)
        s["floor_x"].append(STRESS_UNIT * dacc[eg.A_LO_X] / length, dt)
        s["floor_y"].append(-STRESS_UNIT * dacc[eg.A_LO_Y] / length, dt)

    # ------------------------------------------------------------------ results
    def results(self) -> xr.Dataset:
        """The ``results.nc`` Dataset (see the module docstring)."""
        if self.regime is None:
            raise RuntimeError("the regime is not decided yet: run() the settling phase first")
        if self.regime != "steady":
            return self._unsteady_results()
        if self.profiles is None or self.profiles.n_samples == 0:
            raise RuntimeError("no averaging samples yet: run() the averaging phase first")
        ds = self._profiles_dataset()
        self._add_stresses(ds)
        self._add_scalars(ds)
        self._add_history(ds)
        ds.attrs = self._attrs()
        return ds

    def _profiles_dataset(self):
        prof = self.profiles.to_dataset()
        ds = prof.swap_dims({"strip": "y"})
        for name in ("u", "v"):
            ds[name].attrs["units"] = "sqrt(g R)"
        ds["omega"].attrs["units"] = "sqrt(g / R)"
        for name in ("uu", "vv", "ww", "T", "uv"):
            ds[name].attrs["units"] = "g R"
        for comp in ("xx", "xy", "yy"):
            ds[f"pk_{comp}"] = ds[f"pk_{comp}"] * STRESS_UNIT
            ds[f"pk_{comp}"].attrs.update(
                units="rho_p g R", long_name=f"kinetic P_{comp} (area-weighted, peculiar)"
            )
        ds["y"].attrs.update(long_name="strip centre above the floor line", units="R")
        ds["y_over_H"].attrs["long_name"] = "strip centre as a fraction of strip_height"
        # errors of nu, u and T: jackknife over blocks of the per-strip sums of each sample
        s = self.series
        length, h = self.length, self.strip_top / self.profiles.nstrips
        beta = self.config.material.inertia
        nu_err = s["w"].error().error * math.pi / (length * h)
        u_err = jackknife(lambda w, wu: wu / w, s["w"], s["wu"]).error

        def temperature(w, wu, wv, wo, wuu, wvv, woo):
            return (
                (wuu / w - (wu / w) ** 2)
                + (wvv / w - (wv / w) ** 2)
                + beta * (woo / w - (wo / w) ** 2)
            )

        t_err = jackknife(temperature, *(s[name] for name in _SUMS)).error
        for name, err in (("nu", nu_err), ("u", u_err), ("T", t_err)):
            ds[f"{name}_err"] = (
                "y",
                np.asarray(err),
                _attrs(f"standard error of {name}", ds[name].attrs["units"]),
            )
        return ds

    def _add_stresses(self, ds):
        s = self.series
        sim = self.sim
        nstrip = self.profiles.nstrips
        tau = sim.now - self.window["time"]
        area = self.length * self.strip_top / nstrip
        sv = sim.strip_vir[:nstrip] * STRESS_UNIT / (area * tau)
        for k, comp in enumerate(("xx", "xy", "yx", "yy")):
            ds[f"pc_{comp}"] = ("y", sv[:, k], _attrs(f"collisional P_{comp}", "rho_p g R"))
        sin_a, cos_a = self.gx, -self.gy
        pairs = (
            ("sxy", s["sxy"], "total shear stress -P_yx (kinetic by centres + collisional)"),
            ("syy", s["syy"], "total normal stress P_yy (kinetic by centres + collisional)"),
            ("solid_above", s["solid_above"], "solid area above y per unit length, pi/L "
             "#{centres above y}, strip-averaged (R)"),
            ("balance_xy", _combine(s["sxy"], s["solid_above"], sin_a),
             "sxy - sin(angle) solid_above: 0 in a steady flow"),
            ("balance_yy", _combine(s["syy"], s["solid_above"], cos_a),
             "syy - cos(angle) solid_above: 0 in a steady flow"),
        )  # fmt: skip
        for name, series, long_name in pairs:
            units = "R" if name == "solid_above" else "rho_p g R"
            ds[name] = ("y", series.mean(), _attrs(long_name, units))
            ds[f"{name}_err"] = (
                "y",
                series.error().error,
                _attrs(f"standard error of {name}", units),
            )
        ds["weight_xy"] = ("y", sin_a * ds["solid_above"].values,
                           _attrs("sin(angle) solid_above: the sxy of the momentum balance",
                                  "rho_p g R"))  # fmt: skip
        ds["weight_yy"] = ("y", cos_a * ds["solid_above"].values,
                           _attrs("cos(angle) solid_above: the syy of the momentum balance",
                                  "rho_p g R"))  # fmt: skip

    def _add_scalars(self, ds):
        s = self.series
        sim = self.sim
        w = self.window
        tau = sim.now - w["time"]
        counts = sim.counts - w["counts"]
        n = sim.n
        solid_depth = STRESS_UNIT * n / self.length
        fx, fy = s["floor_x"], s["floor_y"]
        friction = jackknife(lambda a, b: a / b, fx, fy)
        floor_collisions = int(counts[eg.C_WALL_LO] + counts[eg.C_FIXED])
        collisions = int(counts[eg.C_PAIR] + floor_collisions)
        scalars = {
            "flow_rate": (s["flow_rate"], "1 / sqrt(R / g)",
                          "flow rate Q = int nu u dy / (pi R^2) = sum u / L, disks per unit time"),
            "mean_velocity": (s["mean_velocity"], "sqrt(g R)",
                              "depth-averaged (mass-weighted) velocity sum u / N = Q L / N"),
            "surface_height": (s["surface_height"], "R",
                               "free-surface height: 99 % of the disks' area lies below it"),
            "energy": (s["energy"], "m g R", "kinetic energy per disk (with rotation)"),
            "sigma_xy_floor": (fx, "rho_p g R", "shear stress on the floor (from its impulses)"),
            "sigma_yy_floor": (fy, "rho_p g R", "normal stress on the floor"),
            "mass_above_strips": (s["above_strips"], "1",
                                  "fraction of disks with centre above strip_height"),
        }  # fmt: skip
        for name, (series, units, long_name) in scalars.items():
            ds[name] = ((), series.mean(), _attrs(long_name, units))
            ds[f"{name}_err"] = ((), series.error().error,
                                 _attrs(f"standard error of {name}", units))  # fmt: skip
        plain = {
            "angle": (self.angle, "degree", "inclination of the chute"),
            "regime": (self.regime, "", 'flow regime: "steady", "accelerating" or "arrested"'),
            "friction_floor": (friction.value, "1",
                               "sigma_xy_floor / sigma_yy_floor (tan(angle) when steady)"),
            "friction_floor_err": (friction.error, "1", "standard error of friction_floor"),
            "solid_depth": (solid_depth, "R",
                            "solid area per unit length pi N / L; the floor carries "
                            "(sin, cos)(angle) times it"),
            "strip_height": (self.strip_top, "R", "top of the strips above the floor line"),
            "floor_pitch": (self.config.cell.floor_pitch, "R",
                            "centre spacing of the fixed floor disks (nan: flat floor)"),
            "converged_at": (self.converged_at, "1",
                             "collisions per disk when K, Q and h were judged steady (nan: never)"),
            "collisions_per_particle": (self.cpp, "1", "collisions per disk, both phases"),
            "averaged_collisions_per_particle": (self.cpp - w["cpp"], "1",
                                                 "collisions per disk in the averaging phase"),
            "averaging_time": (tau, "sqrt(R / g)", "duration of the averaging phase"),
            "averaging_lengthened": (self.average_scale, "1", "the averaging's length over "
                                     "run.average's (run.average_limit)"),
            "samples": (self.profiles.n_samples, "1", "profile samples"),
            "pair_collisions": (int(counts[eg.C_PAIR]), "1", "disk-disk collisions averaging"),
            "floor_collisions": (floor_collisions, "1",
                                 "collisions with the floor (flat or fixed disks) averaging"),
            "collision_rate": (2.0 * counts[eg.C_PAIR] / (n * tau) + floor_collisions / (n * tau),
                               "1 / sqrt(R / g)", "collisions per disk per unit time averaging"),
            "tc_elastic_collisions": (int(sim.counts[eg.C_TC]), "1",
                                      "collisions made elastic by the TC model (whole run)"),
            "steady_while_averaging": (int(not self.averaging_drift), "1",
                                       "1 if K, Q and h passed the drift test over the "
                                       "averaging window too (else a warning said which not)"),
            "tc_share": (int(counts[eg.C_TC]) / max(collisions, 1), "1",
                         "share of the averaging phase's collisions the TC model made elastic"),
        }  # fmt: skip
        for name, (value, units, long_name) in plain.items():
            ds[name] = ((), value, _attrs(long_name, units))
        self._add_bagnold(ds)

    def _add_bagnold(self, ds):
        """The exponent of the velocity profile below the surface (:func:`bagnold_fit`), its
        error by a jackknife over blocks of the strips' momentum and mass and of h."""
        y = ds["y"].values
        lowest = self.config.cell.floor_top
        s = self.series

        def fit(w, wu, height):
            if np.ndim(height) != 0:
                raise TypeError("one replicate at a time")  # the jackknife then loops
            return bagnold_fit(y, wu / w, height, lowest)[0]

        alpha = jackknife(fit, s["w"], s["wu"], s["surface_height"])
        _, coeff, u_s = bagnold_fit(y, ds["u"].values, ds["surface_height"].item(), lowest)
        used = (y >= lowest + BAGNOLD_MARGIN) & (y <= ds["surface_height"].item() - BAGNOLD_MARGIN)
        for name, value, units, long_name in (
            ("bagnold_exponent", alpha.value, "1",
             "alpha of u = u_s - A (h - y)^alpha below the surface (Bagnold: 3/2)"),
            ("bagnold_exponent_err", alpha.error, "1", "standard error of bagnold_exponent"),
            ("bagnold_coefficient", coeff, "sqrt(g R) / R^alpha", "A of the fit"),
            ("bagnold_surface_velocity", u_s, "sqrt(g R)", "u_s of the fit"),
            ("bagnold_strips", int(used.sum()), "1",
             "strips fitted: centres 2R clear of the floor's top and of h"),
        ):  # fmt: skip
            ds[name] = ((), value, _attrs(long_name, units))

    def _add_history(self, ds):
        h = self._columns()
        for name, units, long_name in (
            ("cpp", "1", "collisions per disk at the control step"),
            ("time", "sqrt(R / g)", "time at the control step"),
            ("energy", "m g R", "kinetic energy per disk"),
            ("flow_rate", "1 / sqrt(R / g)", "flow rate sum u / L"),
            ("surface", "R", "surface height (99 % of the disks' area below)"),
            ("tc_share", "1", "share of the interval's collisions made elastic by the TC model"),
        ):
            ds[f"history_{name}"] = ("control_step", h[name], _attrs(long_name, units))

    def _attrs(self):
        return {
            "title": "granflow chute-flow results (Campbell & Brennen 1985, sections 1-2)",
            "units": "g = R = m = 1: velocities sqrt(g R), times sqrt(R / g), stresses rho_p g "
                     "R with rho_p = m / (pi R^2)",
            "regime": self.regime,
            "regime_reason": self.regime_reason,
            **{f"config.{k}": v for k, v in self.config.flat().items()},
        }  # fmt: skip

    def _unsteady_results(self):
        ds = xr.Dataset()
        h = self._columns()
        end = {name: h[name][-1] if len(h[name]) else math.nan for name in h}
        last = {
            "energy": (end["energy"], "m g R", "kinetic energy per disk at the end"),
            "flow_rate": (end["flow_rate"], "1 / sqrt(R / g)",
                          "flow rate sum u / L at the end (not an average)"),
            "surface_height": (end["surface"], "R", "surface height at the end (not an average)"),
        }  # fmt: skip
        for name, (value, units, long_name) in last.items():
            ds[f"final_{name}"] = ((), value, _attrs(long_name, units))
        ds["angle"] = ((), self.angle, _attrs("inclination of the chute", "degree"))
        ds["regime"] = ((), self.regime, _attrs(
            'flow regime: "steady", "accelerating" or "arrested"', ""))  # fmt: skip
        ds["collisions_per_particle"] = ((), self.cpp, _attrs("collisions per disk", "1"))
        ds["time"] = ((), self.sim.now, _attrs("time reached", "sqrt(R / g)"))
        ds["tc_elastic_collisions"] = ((), int(self.sim.counts[eg.C_TC]), _attrs(
            "collisions made elastic by the TC model", "1"))  # fmt: skip
        self._add_history(ds)
        ds.attrs = self._attrs()
        return ds


def bagnold_fit(y, u, height, lowest=0.0, margin=BAGNOLD_MARGIN):
    """Fit ``u(y) = u_s - A (h - y)^alpha`` to a velocity profile: ``(alpha, A, u_s)``.

    ``h`` = ``height`` (the surface height); the strips used are those with centres in
    ``[lowest + margin, h - margin]`` (clear of the floor's and the surface's layers) and a
    finite velocity. Bagnold's scaling (stresses ~ (du/dy)^2 under a weight ~ depth) gives
    ``alpha = 3/2``: the velocity relative to the floor grows as ``h^1.5 - (h - y)^1.5``. For
    each ``alpha`` the best ``u_s`` and ``A`` are linear least squares; ``alpha`` minimises the
    residual over [0.1, 6]. Returns nans with fewer than 4 strips.
    """
    from scipy.optimize import minimize_scalar

    y = np.asarray(y, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    use = (y >= lowest + margin) & (y <= height - margin) & np.isfinite(u)
    if use.sum() < 4:
        return math.nan, math.nan, math.nan
    depth = height - y[use]
    target = u[use]

    def solve(alpha):
        basis = np.column_stack((np.ones_like(depth), -(depth**alpha)))
        coef, *_ = np.linalg.lstsq(basis, target, rcond=None)
        return coef, float(np.sum((basis @ coef - target) ** 2))

    best = minimize_scalar(lambda a: solve(a)[1], bounds=(0.1, 6.0), method="bounded",
                           options={"xatol": 1e-6})  # fmt: skip
    alpha = float(best.x)
    (u_s, coeff), _ = solve(alpha)
    return alpha, float(coeff), float(u_s)


def _combine(a: TimeSeries, b: TimeSeries, factor: float) -> TimeSeries:
    """The series ``a - factor b`` (same samples and weights)."""
    return TimeSeries.from_arrays({"amount": a.amount - factor * b.amount, "weight": a.weight})


def _attrs(long_name, units):
    return {"long_name": long_name, "units": units}
