"""The Couette settling phase's control steps, taken inside one compiled loop.

While settling, the experiment stops at every control step (:mod:`granflow.flows.base`): the
collision rate, Enskog's collision time and the TC duration, a row of the settling history,
and the stress control of the upper wall (:mod:`granflow.flows.couette`). Each is a few lines
of arithmetic, but a stop of the Python loop costs more than a collision per particle of the
engine at a few hundred disks. :func:`settle_between` takes those steps itself: it repeats the
Python loop's iterations (the same stops, computed by the same formulas in the same order,
so the trajectory and the history are the same to the last bit) and returns to the experiment
only where it must act: a checkpoint's or a trajectory frame's mark, the poll's, the end of
settling, a drift test of the convergence judge, or a step it cannot take (no collision rate
yet, a gap outgrowing its cell grid, a full history).

The two sums that are not plain arithmetic are written to match numpy's: the mean of v^2 of
the stress control (numpy's pairwise summation, :func:`mean_square`) and Henderson's contact
value of Enskog's rate (``(1 - nu)**2`` as numpy's power computes it, :func:`enskog_rate`).
"""

from __future__ import annotations

import math

import numpy as np

from granflow import engine as eg
from granflow._jit import njit
from granflow.engine import DONE_TIME, run_events
from granflow.flows.schedule import strain_increment, time_reached
from granflow.measure.strips import _strip_summary

__all__ = [
    "enskog_rate",
    "mean_square",
    "move_wall",
    "settle_between",
    "stop_wall",
    "stress_control",
]

#: The control's state and settings, a float array shared with the experiment
#: (:meth:`granflow.flows.couette.CouetteRun._control_state`).
(K_T_LAST, K_INC_LAST, K_RATE_C, K_RATE_T, K_KIN0, K_KIN1, K_KIN2, K_ENSKOG, K_TC_REL,
 K_NEXT_CONTROL, K_LAST_IMPULSE, K_EMA_IMPULSE, K_EMA_TIME, K_TARGET, K_WALL_STOP, K_T_A,
 K_STRAIN_A, K_H_A, K_STRAIN, K_MEMORY, K_MEMORY_STRAIN, K_EVERY, K_GAIN, K_U, K_LENGTH,
 K_BETA, K_CPP0, K_STRAIN0, K_CPP_LEN, K_STRAIN_LEN, K_LIMIT, K_CONVERGED, K_MARK,
 K_POLL, K_NEXT_JUDGE, K_WALL_SPEED_MAX, K_STRESS_UNIT, K_TC, K_RATE_AVG, K_MARGIN,
 K_CODE) = range(41)  # fmt: skip
K_SIZE = 41

#: Why :func:`settle_between` returned (besides an error code of the event loop).
AT_MARK = 0  # a checkpoint's or the poll's mark, or the end of settling: nothing to do there
NEEDS_STEP = 1  # the control step due now is the experiment's (its after-step work)
NEEDS_JUDGE = 2  # a control step was taken and the convergence judge is due

#: numpy's pairwise summation: blocks of this many values are summed with eight accumulators
_PW_BLOCK = 128


@njit
def _block(a, lo, n):
    """numpy's sum of at most :data:`_PW_BLOCK` values (eight accumulators from 8 on)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit
def _pairwise(a, lo, n):
    """numpy's pairwise sum of ``a[lo:lo + n]`` (``pairwise_sum`` of its add reduction): the
    same partial sums in the same order, so the same result to the last bit. numpy recurses,
    halving (to a multiple of 8) until a block is at most 128 long; here the recursion runs
    on a stack of its own (a cached kernel cannot call itself)."""
    if n <= _PW_BLOCK:
        return _block(a, lo, n)
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_stage = np.empty(64, dtype=np.int64)
    s_left = np.empty(64)
    s_lo[0], s_n[0], s_stage[0] = lo, n, 0
    top = 0
    ret = 0.0
    while top >= 0:
        start, m = s_lo[top], s_n[top]
        if m <= _PW_BLOCK:
            ret = _block(a, start, m)
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        stage = s_stage[top]
        if stage == 0:  # the left half first
            s_stage[top] = 1
            top += 1
            s_lo[top], s_n[top], s_stage[top] = start, half, 0
        elif stage == 1:  # then the right half
            s_left[top] = ret
            s_stage[top] = 2
            top += 1
            s_lo[top], s_n[top], s_stage[top] = start + half, m - half, 0
        else:  # their sum
            ret = s_left[top] + ret
            top -= 1
    return ret


@njit
def mean_square(kin, column, scratch):
    """``np.mean(kin[:, column]**2)`` to the last bit (``scratch``: room for the squares)."""
    n = kin.shape[0]
    for i in range(n):
        x = kin[i, column]
        scratch[i] = x * x
    return _pairwise(scratch, 0, n) / n


@njit
def enskog_rate(nu, temperature, two):
    """:func:`granflow.flows.base.enskog_rate` to the last bit; ``two`` = 2.0, passed in so
    that ``(1 - nu)^2`` stays a call of pow, as numpy computes it (a constant exponent would
    be turned into a product, which rounds differently)."""
    x = min(nu, 0.8)
    chi = (1.0 - 7.0 * x / 16.0) / math.pow(1.0 - x, two)
    n = nu / math.pi
    return 2.0 * math.sqrt(math.pi) * n * 2.0 * chi * math.sqrt(max(temperature, 0.0))


@njit
def increments(counts):
    """The disks' collision count (2 a pair, 1 a wall or a fixed disk), as
    ``Simulation.increments`` counts it."""
    return (2 * counts[eg.C_PAIR] + counts[eg.C_WALL_LO] + counts[eg.C_WALL_HI]
            + counts[eg.C_FIXED])  # fmt: skip


@njit
def _next_multiple(cpp, every, n):
    """:func:`granflow.simulation.next_multiple`."""
    return (math.floor((cpp + 0.5 / n) / every) + 1) * every


@njit
def _whole(x):
    """:func:`granflow.simulation.whole_collisions`."""
    k = round(x)
    if abs(x - k) <= 1e-9 * max(1.0, abs(x)):
        return int(k)
    return int(math.ceil(x))


@njit
def _met(ctl, cpp, strain, n, scale):
    """``Experiment.met("settle", scale)``."""
    return (cpp - ctl[K_CPP0] >= scale * ctl[K_CPP_LEN] - 0.5 / n
            and strain - ctl[K_STRAIN0] >= scale * ctl[K_STRAIN_LEN] * (1.0 - 1e-9))  # fmt: skip


@njit
def _settling_over(ctl, cpp, strain, n):
    """``Experiment.settling_over()``."""
    if not _met(ctl, cpp, strain, n, 1.0):
        return False
    limit = ctl[K_LIMIT]
    if limit != limit or _met(ctl, cpp, strain, n, limit):
        return True
    return ctl[K_CONVERGED] > 0.0


@njit
def settle_between(state, now, t_stop, max_collisions, prm, iprm, counts, acc, strip_vir,
                   angle_hist, todo, fixed, sources, ctl, hist, rows, edges_over_H, edges, sums,
                   bulk, cuts, out, radius, scratch, two, lab):  # fmt: skip
    """Settle as the experiment's loop does, iteration by iteration, until it must act (the
    next mark, ``ctl[K_MARK]``: a checkpoint's or a trajectory frame's; the poll's; settling
    over; a control step it cannot take; the judge due); returns ``(code, now)`` with
    ``code`` the event loop's error or ``-1 - reason`` (:data:`AT_MARK`, :data:`NEEDS_STEP`,
    :data:`NEEDS_JUDGE`). ``hist`` holds the history, ``rows[0]`` its rows (appended to,
    never past its room). ``t_stop`` and ``max_collisions`` are ignored: every stop comes
    from ``ctl``. ``lab``: room for the lab frame's records (:func:`granflow.engine.lab_records`),
    which the history reads on sliding rows."""
    kin = state[eg.S_KIN]
    n = kin.shape[0]
    ylo = prm[eg.P_YLO]
    inc = increments(counts)
    while True:
        cpp = inc / n
        strain = ctl[K_STRAIN]
        height = eg.upper_wall_position(prm, now) - ylo
        # ---- the next stop (Experiment._next_stop, settling)
        t_next = min(ctl[K_WALL_STOP], ctl[K_NEXT_CONTROL])
        budget = math.inf
        mark = ctl[K_CPP0] + ctl[K_CPP_LEN]
        if not cpp >= mark - 0.5 / n:
            budget = mark
        limit = ctl[K_LIMIT]
        if limit == limit:
            mark = ctl[K_CPP0] + limit * ctl[K_CPP_LEN]
            if not cpp >= mark - 0.5 / n:
                budget = min(budget, mark)
        if budget < math.inf:
            budget = max(budget - cpp, 0.5 / n)
        strain_done = strain - ctl[K_STRAIN0]
        strain_rate = ctl[K_U] / height
        for length in (ctl[K_STRAIN_LEN], (limit if limit == limit else 1.0) * ctl[K_STRAIN_LEN]):
            if length - strain_done > 0:
                t_next = min(t_next, now + (length - strain_done) / strain_rate)
        # the checkpoints' and the poll's marks (Experiment.run)
        poll = _next_multiple(cpp, ctl[K_POLL], n)
        extra = max(min(ctl[K_MARK], poll) - cpp, 0.5 / n)
        budget = min(budget, extra)
        # ---- the step (Experiment._advance, Simulation.run)
        if t_next < math.inf:
            t_target = now + max(t_next - now, 0.0)
        else:
            t_target = math.inf
        goal = inc + _whole(budget * n)
        while now < t_target and goal - inc > 0:  # (Simulation.run)
            code, now = run_events(state, now, t_target, goal - inc, prm, iprm, counts, acc,
                                   strip_vir, angle_hist, todo, fixed, sources)  # fmt: skip
            if failed(code):
                return code, now
            inc = increments(counts)
            if code == DONE_TIME:
                break
        cpp = inc / n
        height = eg.upper_wall_position(prm, now) - ylo
        strain = ctl[K_STRAIN_A] + strain_increment(ctl[K_U], now - ctl[K_T_A], ctl[K_H_A],
                                                    height)  # fmt: skip
        ctl[K_STRAIN] = strain
        # ---- after the step (CouetteRun._after_step, Experiment._after_step)
        if now >= ctl[K_WALL_STOP]:  # the wall stops at the end of its move
            code = stop_wall(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed,
                             sources, ctl, strain, height)  # fmt: skip
            if failed(code):
                return code, now
        reason = AT_MARK
        if time_reached(now, ctl[K_NEXT_CONTROL]):
            reason = _control_step(state, now, prm, iprm, counts, acc, strip_vir, angle_hist,
                                   fixed, sources, ctl, hist, rows, edges_over_H, edges, sums,
                                   bulk, cuts, out, radius, scratch, two, inc, strain,
                                   height, lab)  # fmt: skip
            if reason < 0:  # an error of the event loop
                return -reason - 1, now
        if reason != AT_MARK:
            return -1 - reason, now
        cpp = inc / n
        if (cpp >= ctl[K_MARK] - 0.5 / n or cpp >= poll - 0.5 / n
                or _settling_over(ctl, cpp, strain, n)):  # fmt: skip
            return -1 - AT_MARK, now


@njit
def lab_or_engine(state, now, prm, iprm, lab):
    """The records the measurements read (``Simulation.lab_records``): the engine's own, or
    on sliding rows the lab frame's at ``now``, written into ``lab``."""
    if prm[eg.P_SHEAR] > 0.0:
        return eg.lab_records(state, now, prm, iprm, lab)
    return state[eg.S_KIN]


@njit
def memory_time(ctl, rate, height):
    """``Experiment.memory_time``: the control's memory in time at collision rate ``rate``,
    ``run.control_memory`` collisions per particle or ``run.control_memory_strain``, the
    longer (the shear rate U/H at gap ``height``)."""
    return max(ctl[K_MEMORY] / rate, ctl[K_MEMORY_STRAIN] / (ctl[K_U] / height))


@njit
def stress_control(kin, acc, ctl, duration, keep, scratch):
    """The stress control's next wall velocity (``CouetteRun._control``): the wall stress
    averaged with the control's memory (``keep``, the weight of the past over ``duration``),
    and the wall's speed from its error. Returns ``(velocity, ema_impulse, ema_time)``;
    nothing is changed."""
    ema_impulse = keep * ctl[K_EMA_IMPULSE] + abs(acc[eg.A_HI_Y] - ctl[K_LAST_IMPULSE])
    ema_time = keep * ctl[K_EMA_TIME] + duration
    sigma_avg = ctl[K_STRESS_UNIT] * ema_impulse / (ctl[K_LENGTH] * ema_time)
    error = sigma_avg / ctl[K_TARGET] - 1.0
    v_rms = math.sqrt(mean_square(kin, eg.K_V, scratch))
    top = ctl[K_WALL_SPEED_MAX]
    return min(max(ctl[K_GAIN] * error, -top), top) * v_rms, ema_impulse, ema_time


@njit
def outgrows(prm, now, velocity, duration):
    """True if the wall's move would take it past the cells' room (``_set_wall_motion``)."""
    return eg.upper_wall_position(prm, now) + velocity * (2.0 * duration) > prm[eg.P_LY]


@njit
def move_wall(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed, sources, ctl,
              velocity, duration, strain, height):  # fmt: skip
    """``CouetteRun._set_wall_motion`` (the cells have room): the strain's anchor, the wall's
    motion for at most two durations, its disks' events; returns the event loop's code."""
    ctl[K_T_A] = now
    ctl[K_STRAIN_A] = strain
    ctl[K_H_A] = height
    y_now = eg.upper_wall_position(prm, now)
    horizon = 2.0 * duration
    y_end = y_now + velocity * horizon
    reach = min(y_now, y_end) - 1e-9 * y_now
    moved = eg.set_upper_wall_motion(state, now, velocity, reach, prm, iprm)
    ctl[K_WALL_STOP] = now + horizon
    code, _ = run_events(state, now, now, 0, prm, iprm, counts, acc, strip_vir, angle_hist,
                         moved, fixed, sources)  # fmt: skip
    return code


@njit
def stop_wall(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed, sources, ctl,
              strain, height):  # fmt: skip
    """``CouetteRun._stop_wall``: the wall at rest from ``now``; returns the loop's code."""
    ctl[K_T_A] = now
    ctl[K_STRAIN_A] = strain
    ctl[K_H_A] = height
    y_now = eg.upper_wall_position(prm, now)
    moved = eg.set_upper_wall_motion(state, now, 0.0, y_now, prm, iprm)
    ctl[K_WALL_STOP] = math.inf
    code, _ = run_events(state, now, now, 0, prm, iprm, counts, acc, strip_vir, angle_hist,
                         moved, fixed, sources)  # fmt: skip
    return code


@njit
def failed(code):
    """An error code of the event loop (neither of its two ways to finish)."""
    return code != DONE_TIME and code != eg.DONE_EVENTS


@njit
def _control_step(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed, sources,
                  ctl, hist, rows, edges_over_H, edges, sums, bulk, cuts, out, radius, scratch,
                  two, inc, strain, height, lab):  # fmt: skip
    """A settling control step (``Experiment._control_step`` with ``CouetteRun``'s history row
    and stress control), all or nothing: :data:`NEEDS_STEP` with nothing changed where the
    experiment must take it, else :data:`AT_MARK` or :data:`NEEDS_JUDGE`; ``-1 - code`` on an
    error of the event loop."""
    kin = state[eg.S_KIN]
    n = kin.shape[0]
    if rows[0] >= hist.shape[0]:
        return NEEDS_STEP
    duration = now - ctl[K_T_LAST]
    collisions = float(inc) - ctl[K_INC_LAST]
    # the collision rate (RateMeter.add, RateMeter.rate)
    keep_rate = math.exp(-(collisions / n) / ctl[K_MEMORY])
    rate_c = keep_rate * ctl[K_RATE_C] + collisions
    rate_t = keep_rate * ctl[K_RATE_T] + duration
    if rate_t <= 0.0 or rate_c <= 0.0:
        return NEEDS_STEP
    rate = rate_c / (n * rate_t)
    if not (math.isfinite(rate) and rate > 0):
        return NEEDS_STEP
    memory = memory_time(ctl, rate, height)
    keep = math.exp(-duration / memory)
    # the stress control's wall motion, checked before anything is changed
    control = ctl[K_TARGET] == ctl[K_TARGET] and duration > 0
    velocity, ema_impulse, ema_time = 0.0, 0.0, 0.0
    if control:
        velocity, ema_impulse, ema_time = stress_control(kin, acc, ctl, duration, keep, scratch)
        if outgrows(prm, now, velocity, duration):
            return NEEDS_STEP  # the cell grid must grow: the experiment's work
    # ---- commit: the rate, the history row, Enskog's time and the TC duration
    ctl[K_T_LAST] = now
    ctl[K_INC_LAST] = float(inc)
    ctl[K_RATE_C] = rate_c
    ctl[K_RATE_T] = rate_t
    _strip_summary(lab_or_engine(state, now, prm, iprm, lab), now, 0.0, edges_over_H, height,
                   ctl[K_LENGTH], radius, 0.0, ctl[K_BETA], bulk, cuts, edges, sums,
                   out)  # fmt: skip
    nu_kin, t1_kin = out[1], out[2]
    k0 = keep * ctl[K_KIN0] + duration * nu_kin
    k1 = keep * ctl[K_KIN1] + duration * t1_kin
    k2 = keep * ctl[K_KIN2] + duration
    ctl[K_KIN0], ctl[K_KIN1], ctl[K_KIN2] = k0, k1, k2
    if k2 > 0:
        r = enskog_rate(k0 / k2, k1 / k2, two)
        if r > 0:
            ctl[K_ENSKOG] = 1.0 / r
    if ctl[K_TC_REL] == ctl[K_TC_REL]:
        ctl[K_TC] = ctl[K_TC_REL] * ctl[K_ENSKOG]
        prm[eg.P_TC] = ctl[K_TC]
    ctl[K_NEXT_CONTROL] = now + max(ctl[K_EVERY] / rate, memory * ctl[K_EVERY] / ctl[K_MEMORY])
    # the row: BASE_COLUMNS, then couette.HISTORY
    row = hist[rows[0]]
    row[0] = now
    row[1] = inc / n
    row[2] = strain
    row[3] = float(inc)
    row[4] = nu_kin
    row[5] = t1_kin
    row[6] = out[0]
    row[7] = height
    row[8] = acc[eg.A_LO_X]
    row[9] = acc[eg.A_LO_Y]
    row[10] = acc[eg.A_HI_X]
    row[11] = acc[eg.A_HI_Y]
    row[12] = nu_kin
    for k in range(out.shape[0] - 3):
        row[13 + k] = out[3 + k]
    rows[0] += 1
    # ---- the stress control (CouetteRun._control, _set_wall_motion)
    ctl[K_LAST_IMPULSE] = acc[eg.A_HI_Y]
    if control:
        ctl[K_EMA_IMPULSE] = ema_impulse
        ctl[K_EMA_TIME] = ema_time
        code = move_wall(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed,
                         sources, ctl, velocity, duration, strain, height)  # fmt: skip
        if failed(code):
            return -1 - code
    if ctl[K_CONVERGED] == 0.0 and rows[0] >= ctl[K_NEXT_JUDGE]:
        return NEEDS_JUDGE
    return AT_MARK
