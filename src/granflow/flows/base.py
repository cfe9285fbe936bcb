"""What every experiment shares: a settling phase, an averaging phase, the schedule, checkpoints.

Phases. Each phase has two lengths, in collisions per particle (``run.settle``,
``run.average``) and, for a sheared flow, in shear strain, the integral of U/H dt
(``run.settle_strain``, ``run.average_strain``); a phase ends when both are reached. The
averaging phase ends at a sample (the first one at which both are reached), so that the
window of the time averages (wall impulses, virial) is exactly the span the samples cover.

Schedule. While settling, a *control step* comes every ``run.control_every`` collisions per
particle, in time: its interval is re-estimated at every step from the recent collision rate
(the first step comes after ``run.control_every`` collisions per particle, when there is no
rate yet). A control step records the history the convergence test judges, updates the TC
duration when it is relative (``run.tc_relative``) and lets the flow act (the stress
control).

TC duration. ``run.tc_relative`` is relative to Enskog's mean time between a disk's
collisions, ``1 / omega_E``, ``omega_E = 2 sqrt(pi) n sigma chi(nu) sqrt(T_1)``
(:func:`enskog_rate`), at the (bulk) solid fraction and translational temperature the run
measures, averaged with the control's memory while settling and over the judging window at
the end of settling, then fixed. Not the measured collision rate: in a dense inelastic flow
that rate is dominated by the rapid recollisions of nearly collapsing clusters, it grows as tc
shrinks, and a tc tied to it would feed that growth (seen: the rate of a sheared nu = 0.76
flow rose eightfold within a few collisions per particle). Enskog's time depends on the
flow's temperature and density only.

At the end of settling the collision rate over the judging window fixes, once, the
intervals of time of the averaging phase: samples every ``run.sample_time``, or the longer of
``run.sample_every`` collisions per particle and ``run.sample_strain``; control steps every
``run.control_every``; the TC duration. From then on nothing is scheduled by collision count
(:mod:`granflow.flows.schedule`). Every interval is stored with the experiment, so a resumed
run continues exactly, and a run whose averaging is extended (:meth:`Experiment.extend`)
continues as if it had asked for the longer average from the start.

Subclasses (:class:`granflow.flows.couette.CouetteRun`, :class:`granflow.flows.box.BoxRun`)
call :meth:`Experiment._init_schedule` and provide the hooks ``_history_row``, ``_control``,
``_open_window``, ``_sample``, and ``_time_stops`` for stops of their own.
"""

from __future__ import annotations

import math

import numpy as np

from granflow import engine as eg
from granflow.flows.convergence import History
from granflow.flows.schedule import RateMeter, TimeGrid, strain_increment, time_reached
from granflow.simulation import next_multiple

__all__ = ["POLL_COLLISIONS", "Experiment", "JudgedSettling", "enskog_rate", "load_checkpoint"]

#: The longest step, in disk-collisions (about a second of engine time): how soon a run can
#: answer a signal (SIGINT, SIGTERM) at a point where it can be checkpointed.
POLL_COLLISIONS = 2**20

#: The settling is judged again once its history has grown by this fraction (and 16 steps).
JUDGE_GROWTH = 0.02
#: Extending a run may change exactly these settings, and only upwards.
EXTENDABLE = ("average", "average_strain")
#: A drifting averaging window is lengthened by the factor its tests call for times this
#: margin (the factor comes from error estimates that are themselves uncertain), and by at
#: least :data:`LENGTHEN_LEAST` (``run.average_limit``).
LENGTHEN_MARGIN = 1.25
LENGTHEN_LEAST = 1.5
#: A strain within this fraction of its target counts as reached.
STRAIN_TOL = 1e-9
#: Chunk of the compiled loop between returns, in collisions per particle (it returns at every
#: stop anyway; where it returns never changes the trajectory).
CHUNK = 1e6
BASE_COLUMNS = ("time", "cpp", "strain", "increments", "nu_kin", "t1_kin")


def enskog_rate(nu, temperature):
    """Enskog's collision rate per disk in 2-D, ``2 sqrt(pi) n sigma chi(nu) sqrt(T_1/m)``
    with ``n = nu / (pi R^2)``, ``sigma = 2R`` and Henderson's contact value ``chi`` (capped at
    nu = 0.8); ``temperature`` is T_1 = (<u'^2> + <v'^2>) / 2 (m = R = 1)."""
    from granflow.theory import henderson_g0

    chi = float(henderson_g0(min(nu, 0.8)))
    n = nu / math.pi
    return 2.0 * math.sqrt(math.pi) * n * 2.0 * chi * math.sqrt(max(temperature, 0.0))


class Experiment:
    """Base of the experiments (see the module notes). ``self.sim`` and ``self.config`` are
    set by the subclass, which then calls :meth:`_init_schedule`."""

    #: True for a flow sheared at the upper wall's speed across the gap (strain lengths apply)
    sheared = False
    #: the averaging's lengths over run.average's (> 1 once lengthened for a window that
    #: drifted, up to run.average_limit) and how many times they were: instance values once
    #: set (these defaults also serve a checkpoint written before them)
    average_scale = 1.0
    lengthened = 0
    phase: str

    # ------------------------------------------------------------------ set-up
    def _init_schedule(self):
        run = self.config.run
        sim = self.sim
        self.phase = "settle"
        self.complete = False
        self.strain = 0.0
        # the strain is integrated exactly from the last change of the gap's motion (the gap
        # moves linearly between changes), so where the engine stops never changes it
        self.strain_anchor = (sim.now, 0.0, self._gap())
        self.starts = {"settle": self._mark(), "average": None}
        self.settle_end = float(run.settle)  # collisions per particle (the first length)
        self.average_end = float(run.settle + run.average)  # at least this many
        self.rate = RateMeter(sim.n, run.control_memory)
        self.history = History(BASE_COLUMNS + tuple(self._history_columns()))
        self.last_control = (sim.now, sim.increments)
        self.next_control_cpp = self.cpp + run.control_every  # the first step, by collisions
        self.next_control_time = math.inf
        self.control_grid = None
        self.sample_grid = None
        self.sample_dt = math.nan
        self.control_dt = math.nan
        self.rate_at_average = math.nan
        self.samples = 0
        self.tc_relative = run.tc_relative_or_default
        self.kinetic = [0.0, 0.0, 0.0]  # weighted sums of nu and T_1, and of the weights
        self.enskog_time = 1.0 / enskog_rate(*self._kinetic_state())
        self._set_tc(self.tc_relative * self.enskog_time if self.tc_relative is not None
                     else float(run.tc))  # fmt: skip

    def _mark(self):
        """Where the run is: time, collisions per particle, strain."""
        return {"time": self.sim.now, "cpp": self.cpp, "strain": self.strain}

    def _kinetic_state(self) -> tuple[float, float]:
        """The solid fraction and T_1 = (<u'^2> + <v'^2>)/2 now that set Enskog's collision
        time (the whole system; a flow may look at its bulk)."""
        sim = self.sim
        t1 = 0.5 * (float(np.var(sim.u)) + float(np.var(sim.v)))
        return sim.n * math.pi / sim.area(), t1

    def initial_rate(self) -> float:
        """A first estimate of the collision rate per disk (Enskog, :func:`enskog_rate`)."""
        return enskog_rate(*self._kinetic_state())

    def _update_tc(self) -> None:
        """A relative TC duration follows Enskog's collision time of the averaged state."""
        k = self.kinetic
        if k[2] > 0:
            rate = enskog_rate(k[0] / k[2], k[1] / k[2])
            if rate > 0:
                self.enskog_time = 1.0 / rate
        if self.tc_relative is not None:
            self._set_tc(self.tc_relative * self.enskog_time)

    def _set_tc(self, tc: float) -> None:
        self.tc = float(tc)
        self.sim.prm[eg.P_TC] = self.tc

    # ------------------------------------------------------------------ state
    @property
    def cpp(self) -> float:
        """Collisions per particle so far."""
        return self.sim.collisions_per_particle

    def reached(self, mark: float) -> bool:
        """True once ``mark`` (collisions per particle) is reached, within half a collision."""
        return self.cpp >= mark - 0.5 / self.sim.n

    def next_mark(self, every: float) -> float:
        return next_multiple(self.cpp, every, self.sim.n)

    @property
    def strain_rate(self) -> float:
        """The nominal shear rate U/H now (0 for a flow that is not sheared)."""
        return 0.0

    def lengths(self, phase: str) -> tuple[float, float]:
        """The two lengths of ``phase``: collisions per particle and strain."""
        run = self.config.run
        if phase == "settle":
            return float(run.settle), float(run.settle_strain) if self.sheared else 0.0
        strain = float(run.average_strain) if self.sheared else 0.0
        return self.average_scale * float(run.average), self.average_scale * strain

    def met(self, phase: str, scale: float = 1.0) -> bool:
        """Both lengths of ``phase`` (times ``scale``) reached."""
        cpp_len, strain_len = self.lengths(phase)
        cpp, strain, _ = self.done_in(phase)
        return (cpp >= scale * cpp_len - 0.5 / self.sim.n
                and strain >= scale * strain_len * (1.0 - STRAIN_TOL))  # fmt: skip

    def settling_over(self) -> bool:
        """Settling ends: both lengths reached and, under ``run.settle_limit``, the drift test
        passed (``converged_at`` set) or that many times both lengths run."""
        limit = self.config.run.settle_limit
        if not self.met("settle"):
            return False
        if limit is None or self.met("settle", limit):
            return True
        return math.isfinite(getattr(self, "converged_at", math.nan))

    def _lengthen_averaging(self) -> bool:
        """At the end of the averaging's lengths, under ``run.average_limit``: if the window
        fails its drift test, multiply both lengths by the factor the flow's verdict asks for
        (:meth:`_averaging_factor`, with a margin, at least :data:`LENGTHEN_LEAST`), up to the
        limit; True if the averaging goes on."""
        limit = self.config.run.average_limit
        if limit is None or self.average_scale >= limit:
            return False
        factor = self._averaging_factor()
        if factor is None or not factor > 1.0:
            return False
        factor = max(LENGTHEN_MARGIN * factor, LENGTHEN_LEAST)
        self.average_scale = min(self.average_scale * factor, float(limit))
        self.lengthened += 1
        return True

    def done_in(self, phase: str) -> tuple[float, float, float]:
        """Collisions per particle, strain and time since ``phase`` began."""
        start = self.starts[phase]
        if start is None:
            return 0.0, 0.0, 0.0
        return self.cpp - start["cpp"], self.strain - start["strain"], self.sim.now - start["time"]

    def progress(self) -> float:
        """Fraction of the run done, 0 to 1 (half for each phase, each the lagging length)."""

        def part(phase):
            if self.starts[phase] is None:
                return 0.0
            cpp_len, strain_len = self.lengths(phase)
            cpp, strain, _ = self.done_in(phase)
            fractions = [min(cpp / cpp_len, 1.0) if cpp_len > 0 else 1.0]
            if strain_len > 0:
                fractions.append(min(strain / strain_len, 1.0))
            return min(fractions)

        return 1.0 if self.complete else 0.5 * (part("settle") + part("average"))

    def memory_time(self, rate: float) -> float:
        """The control's memory in time at collision rate ``rate``: ``run.control_memory``
        collisions per particle, or ``run.control_memory_strain`` for a sheared flow, the
        longer."""
        run = self.config.run
        memory = run.control_memory / rate
        if self.sheared:
            memory = max(memory, run.control_memory_strain / self.strain_rate)
        return memory

    def control_interval(self, rate: float) -> float:
        """Time between control steps: ``run.control_every`` collisions per particle, or the
        same fraction of the memory as ``control_every / control_memory``, the longer."""
        run = self.config.run
        return max(run.control_every / rate,
                   self.memory_time(rate) * run.control_every / run.control_memory)  # fmt: skip

    # ------------------------------------------------------------------ the hooks
    def _history_columns(self):
        """Names of the flow's own columns in the settling history."""
        return ()

    def _history_row(self) -> dict:
        """The flow's own values at a control step, with ``nu_kin`` and ``t1_kin``
        (:meth:`_kinetic_state`)."""
        nu, t1 = self._kinetic_state()
        return {"nu_kin": nu, "t1_kin": t1}

    def _control(self, duration: float) -> None:
        """The flow's action at a control step (``duration``: time since the last one)."""

    def _after_control(self) -> None:
        """Called after the history row of a settling control step is added."""

    def _open_window(self) -> None:
        """Start the flow's averages (called at the start of averaging)."""

    def _sample(self) -> None:
        """One sample of the averaging phase."""

    def _time_stops(self) -> list[float]:
        """The flow's own stops ahead (times)."""
        return []

    def _averaging_factor(self) -> float | None:
        """How many times longer the averaging window must be to pass its drift test: 1 if it
        passes (:func:`granflow.flows.convergence.lengthening`); None for a flow with no such
        test (``run.average_limit`` then never lengthens it)."""
        return None

    def _controls_while_averaging(self) -> bool:
        """Whether the flow acts at control steps while averaging (a flow with nothing to
        control then has no control steps: they would only stop the event loop)."""
        return True

    def _compiled_steps(self, next_mark: float, poll_every: float) -> bool:
        """Take the next iterations of :meth:`run` (each a step and its :meth:`_after_step`)
        in the flow's compiled loop, up to the next point where the loop must look (the next
        mark ``next_mark``, a checkpoint's or a trajectory frame's; the poll's; the end of
        settling; a step the loop leaves to the experiment); False where the flow has no such
        loop (or cannot use it now): then :meth:`run` takes one iteration itself. Either way
        the trajectory and the results are the same, bit for bit."""
        return False

    def _judging_rate(self) -> float:
        """The collision rate per disk that fixes the averaging intervals: over the later half
        (in time) of the settling phase."""
        h = self.history
        sim = self.sim
        if len(h) >= 2:
            t, inc = h["time"], h["increments"]
            half = 0.5 * (t[0] + t[-1])
            k = int(np.searchsorted(t, half))
            k = min(k, len(h) - 2)
            if t[-1] > t[k]:
                return (inc[-1] - inc[k]) / (sim.n * (t[-1] - t[k]))
        rate = self.rate.rate
        return rate if math.isfinite(rate) and rate > 0 else self.initial_rate()

    # ------------------------------------------------------------------ running
    def _advance(self, collisions, t_stop) -> None:
        sim = self.sim
        span = None if t_stop == math.inf else max(t_stop - sim.now, 0.0)
        if collisions is None and span is None:
            raise RuntimeError("nothing scheduled ahead")  # cannot happen: a bug
        sim.run(collisions=collisions, time_span=span, chunk=CHUNK)
        if self.sheared:
            self.strain = self._strain_now()

    def _strain_now(self) -> float:
        """The strain ``integral of U / H dt`` up to now, from the anchor (the last change of
        the gap's motion): a function of the time alone, whatever the stops in between."""
        t_a, strain_a, h_a = self.strain_anchor
        return strain_a + strain_increment(self.wall_speed, self.sim.now - t_a, h_a, self._gap())

    def _anchor_strain(self) -> None:
        """Called just before the gap's motion changes: the strain so far becomes the anchor."""
        self.strain = self._strain_now()
        self.strain_anchor = (self.sim.now, self.strain, self._gap())

    def _gap(self) -> float:
        return 1.0

    def _next_stop(self):
        """The collision budget (or None) and the time of the next stop."""
        sim = self.sim
        times = list(self._time_stops())
        budget = None
        if self.phase == "settle":
            limit = self.config.run.settle_limit
            cpp_len, strain_len = self.lengths("settle")
            marks = [self.starts["settle"]["cpp"] + cpp_len]
            if limit is not None:  # where settling ends if the drift test never passes
                marks.append(self.starts["settle"]["cpp"] + limit * cpp_len)
            if self.next_control_time == math.inf:
                marks.append(self.next_control_cpp)
            else:
                times.append(self.next_control_time)
            marks = [m for m in marks if not self.reached(m)]
            budget = max(min(marks) - self.cpp, 0.5 / sim.n) if marks else None
            strain_done = self.done_in("settle")[1]
            for length in (strain_len, (limit or 1.0) * strain_len):
                if self.sheared and length - strain_done > 0:
                    times.append(sim.now + (length - strain_done) / self.strain_rate)
        else:
            if self._controls_while_averaging():
                times.append(self.control_grid.next)
            times.append(self.sample_grid.next)
        return budget, min(times) if times else math.inf

    def _control_step(self):
        """A control step: the collision rate, the TC duration, the history, the flow's action."""
        sim = self.sim
        run = self.config.run
        t_last, inc_last = self.last_control
        duration = sim.now - t_last
        collisions = sim.increments - inc_last
        self.last_control = (sim.now, sim.increments)
        if self.phase == "settle":
            self.rate.add(collisions, duration, collisions / sim.n)
            rate = self.rate.rate
            row = self._history_row()
            if math.isfinite(rate) and rate > 0:
                # Enskog's collision time from nu and T_1 averaged with the control's memory
                keep = math.exp(-duration / self.memory_time(rate))
                k = self.kinetic
                self.kinetic = [
                    keep * k[0] + duration * row["nu_kin"],
                    keep * k[1] + duration * row["t1_kin"],
                    keep * k[2] + duration,
                ]
                self._update_tc()
                self.next_control_time = sim.now + self.control_interval(rate)
            else:  # no collision yet: the next step by collisions again
                self.next_control_cpp = self.next_mark(run.control_every)
            self.history.append(time=sim.now, cpp=self.cpp, strain=self.strain,
                                increments=sim.increments, **row)  # fmt: skip
        self._control(duration)
        if self.phase == "settle":
            self._after_control()

    def _after_step(self):
        sim = self.sim
        if self.phase == "settle":
            if self.next_control_time < math.inf:
                due = time_reached(sim.now, self.next_control_time)
            else:
                due = self.reached(self.next_control_cpp)
            if due:
                self._control_step()
            return
        if self._controls_while_averaging() and self.control_grid.due(sim.now):
            self._control_step()
            self.control_grid.advance()
        if self.sample_grid.due(sim.now):
            self.sample_grid.advance()
            self.samples += 1
            self._sample()
            if self.met("average"):
                self.complete = not self._lengthen_averaging()

    def _start_averaging(self):
        """Fix the averaging intervals (see the module notes) and open the window."""
        run = self.config.run
        sim = self.sim
        rate = self._judging_rate()
        self.rate_at_average = rate
        if run.sample_time is not None:
            self.sample_dt = float(run.sample_time)
        else:
            self.sample_dt = run.sample_every / rate
            if self.sheared:
                self.sample_dt = max(self.sample_dt, run.sample_strain / self.strain_rate)
        self.control_dt = self.control_interval(rate)
        h = self.history
        if len(h) >= 2:
            # nu and T_1 over the same judging window as the rate
            t = h["time"]
            sel = t >= 0.5 * (t[0] + t[-1])
            self.kinetic = [float(np.mean(h["nu_kin"][sel])), float(np.mean(h["t1_kin"][sel])), 1.0]
        self._update_tc()
        self.phase = "average"
        self.starts["average"] = self._mark()
        self.sample_grid = TimeGrid(sim.now, self.sample_dt)
        self.control_grid = TimeGrid(sim.now, self.control_dt)
        self.last_control = (sim.now, sim.increments)
        self._open_window()

    def run(self, callback=None, checkpoint=None, checkpoint_every=None, frame_every=None):
        """Run both phases to the end. ``callback(self)`` is called after every stop (progress
        bars, trajectory frames; it may raise to stop the run there, a point a checkpoint can
        be taken at); ``checkpoint(self)`` at every multiple of ``checkpoint_every``
        collisions per particle (None: never; the callback may take them instead); the
        multiples of ``frame_every`` (a trajectory's frames, which the callback writes) are
        stops too.

        The checkpoints' and the frames' marks are stops, and so are multiples of
        :data:`POLL_COLLISIONS` disk-collisions, so no step outlasts a few seconds of engine
        time; where the engine stops never changes the trajectory."""
        marks = checkpoint is not None and checkpoint_every is not None
        next_checkpoint = self.next_mark(checkpoint_every) if marks else math.inf
        next_frame = self.next_mark(frame_every) if frame_every else math.inf
        poll_every = POLL_COLLISIONS / self.sim.n
        while not self.complete:
            if self.phase == "settle" and self.settling_over():
                self._start_averaging()
                continue
            next_mark = min(next_checkpoint, next_frame)
            if not self._compiled_steps(next_mark, poll_every):
                budget, t_stop = self._next_stop()
                # the marks and the poll are stops too (never changing the trajectory)
                extra = max(min(next_mark, self.next_mark(poll_every)) - self.cpp,
                            0.5 / self.sim.n)  # fmt: skip
                budget = extra if budget is None else min(budget, extra)
                self._advance(budget, t_stop)
                self._after_step()
            if callback is not None:
                callback(self)
            if self.reached(next_frame):
                next_frame = self.next_mark(frame_every)
            if self.reached(next_checkpoint):
                checkpoint(self)
                next_checkpoint = self.next_mark(checkpoint_every)
        return self

    def extend(self, config) -> None:
        """Continue the averaging to the longer lengths of ``config``, which may differ from
        this run's config only in ``run.average`` and ``run.average_strain``, and only upwards
        (:func:`granflow.runner.run_config` checks that and names any other change)."""
        self.config = config
        self.average_end = float(config.run.settle + config.run.average)
        if self.complete and not self.met("average"):
            self.complete = False

    def save_checkpoint(self, path):
        """Everything needed to continue exactly, written atomically
        (:func:`granflow.checkpoint.save`: a portable file, no pickle)."""
        from granflow import checkpoint

        checkpoint.save(self, path)


class JudgedSettling:
    """The settling judged by drift tests (:mod:`granflow.flows.convergence`), for a flow whose
    ``judge_settling()`` returns the tests' tuples ``(name, drift, error, mean, tolerance,
    passed)`` over :meth:`_judging_window` (or None while that window is too short): they are
    run again each time the history has grown by :data:`JUDGE_GROWTH` (and 16 control steps),
    until all pass, which sets ``converged_at`` and ``converged_at_strain``. Mixed in before
    :class:`Experiment`; :meth:`_init_judging` is called from the flow's ``__init__``."""

    def _init_judging(self) -> None:
        self.converged_at = math.nan
        self.converged_at_strain = math.nan
        self.verdict = []  # the last convergence test: (name, drift, error, mean, tol, passed)
        self.next_judge = 0

    def _judging_window(self):
        """The judging window, the later half (in time) of the settling so far, as a mask of
        the history's entries; None while it is shorter than its least length in control
        steps, collisions per particle and strain."""
        from granflow.flows.convergence import JUDGE_MIN_CPP, JUDGE_MIN_STEPS, JUDGE_MIN_STRAIN

        h = self.history
        t = h["time"]
        sel = t >= 0.5 * (self.starts["settle"]["time"] + t[-1])
        cpp, strain = h["cpp"][sel], h["strain"][sel]
        if (sel.sum() < JUDGE_MIN_STEPS or cpp[-1] - cpp[0] < JUDGE_MIN_CPP
                or strain[-1] - strain[0] < JUDGE_MIN_STRAIN):  # fmt: skip
            return None
        return sel

    def _after_control(self) -> None:
        """Judge the settling until it has converged."""
        h = self.history
        if not math.isnan(self.converged_at) or len(h) < self.next_judge:
            return
        self.next_judge = max(len(h) + 16, int((1.0 + JUDGE_GROWTH) * len(h)))
        verdict = self.judge_settling()
        if verdict is None:
            return
        self.verdict = verdict
        if all(test[-1] for test in verdict):
            self.converged_at = self.cpp
            self.converged_at_strain = self.strain

    def not_converged_reason(self) -> str:
        """What the last convergence test found (for the warning)."""
        if not self.verdict:
            return "the settling was shorter than the judging window needs"
        parts = []
        for name, d, err, mean, _, _ in [t for t in self.verdict if not t[-1]][:3]:
            if "/" in name:  # a ratio held to its target (sigma_yy/sigma_N)
                parts.append(f"{name} = {mean:.3g} +- {err:.2g} over the window")
            else:
                parts.append(f"{name} drifting by {d:.3g} +- {err:.2g} (mean {mean:.3g})")
        return "; ".join(parts)


def load_checkpoint(path):
    """Read an experiment written by :meth:`Experiment.save_checkpoint`, every part checked
    (:func:`granflow.checkpoint.load`; a bad file raises
    :class:`granflow.errors.CheckpointError`)."""
    from granflow import checkpoint

    return checkpoint.load(path)
