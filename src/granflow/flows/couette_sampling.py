"""The Couette averaging phase in one compiled loop: samples, distributions, control steps.

Everything the averaging phase does between two points where the experiment must look (a
checkpoint's or the poll's mark) is done here, by :func:`average_between`, in the order and
at the instants the experiment's own loop does it (:mod:`granflow.flows.base`): at each instant
of its time grids, first the end of the upper wall's move, then the stress control's step
(``CouetteRun._control``, the same arithmetic as :mod:`granflow.flows.couette_control`), then
the sample: the strip sums (:func:`granflow.measure.strips._accumulate`, the same kernel and
the same order of additions as :meth:`StripProfiles.accumulate_records`), H and H - H_ref, and
at every ``distribution_every``-th sample the velocity distributions, the pair correlations and
the contact angles (their own kernels, on the scratch their classes keep), and the running
totals at every sample that ends a record of the averaging window (the layout of
:func:`granflow.flows.couette_results.window_shapes`), so the window receives exactly what the
sample-by-sample path gives it. It returns before a step it leaves to the experiment (a sample
at which the window merges its records or may end, a distribution sample its scratch cannot
hold, a wall move past the cells' room); the experiment takes that one as before. Where the
loop returns never changes the trajectory, and the results are the same to the last bit.
"""

from __future__ import annotations

import math

from granflow import engine as eg
from granflow._jit import njit
from granflow.engine import DONE_TIME, run_events
from granflow.flows import couette_control as cc
from granflow.flows.schedule import strain_increment, time_reached
from granflow.measure.distributions import (
    _bin_all_entries,
    _contact_counts,
    _local_values,
    _strip_entries,
)
from granflow.measure.paircorr import _normal_parallel_sample
from granflow.measure.strips import _add_sample, _scaled_edges, _strip_sums

__all__ = ["average_between", "free_samples"]

#: The time grids: the samples' ``start, step``, the index of the last instant passed (as a
#: float), then the same for the control steps.
G_START, G_STEP, G_INDEX, G_C_START, G_C_STEP, G_C_INDEX = range(6)
#: The averaging goal: the phase's start (collisions per particle and strain), its lengths.
GO_CPP0, GO_STRAIN0, GO_CPP_LEN, GO_STRAIN_LEN = range(4)
#: The sample sums: H, samples, H - H_ref, (H - H_ref)^2; then H_ref.
S_HSUM, S_N, S_DH, S_DH2, S_HREF = range(5)
#: Integers: samples allowed, the window's pending samples and record length, then out:
#: samples taken, marks written; the samples before the call, the distributions' interval
#: (in samples), whether their scratch is ready (1) and whether the stress control acts (1);
#: out: distribution samples taken, test disks of the pair correlations.
(I_FREE, I_PENDING, I_RECORD, I_TAKEN, I_MARKS, I_SAMPLES, I_DIST_EVERY, I_DIST_READY,
 I_CONTROLS, I_DIST_TAKEN, I_N_TEST) = range(11)  # fmt: skip
#: The distributions' settings: the velocity distribution's beta R^2, x_max, bins; the pair
#: correlations' test and layer half-widths, r_max, r_max / bins; the contacts' 2R and
#: tolerance; the least H the velocity scratch holds; the bulk margin. Then two running sums
#: of the pair correlations, the x area and the test band's area.
(D_RADIUS, D_BR2, D_X_MAX, D_BINS, D_TEST_HW, D_LAYER_HW, D_R_MAX, D_R_BIN, D_CONTACT, D_TOL,
 D_H_MIN, D_MARGIN, D_AREA_X, D_BAND_AREA) = range(14)  # fmt: skip


@njit
def _totals_row(row, sums, densities, scal, now, strain, acc, strip_vir, counts):
    """The running totals in the window's layout (``CouetteRun._totals``)."""
    k = 0
    for i in range(sums.shape[0]):
        for j in range(sums.shape[1]):
            row[k] = sums[i, j]
            k += 1
    for i in range(densities.shape[0]):
        for j in range(densities.shape[1]):
            row[k] = densities[i, j]
            k += 1
    row[k] = scal[S_HSUM]
    row[k + 1] = scal[S_N]
    row[k + 2] = scal[S_DH]
    row[k + 3] = scal[S_DH2]
    row[k + 4] = now
    row[k + 5] = strain
    row[k + 6] = acc[eg.A_LO_X]
    row[k + 7] = acc[eg.A_LO_Y]
    row[k + 8] = acc[eg.A_HI_X]
    row[k + 9] = acc[eg.A_HI_Y]
    k += 10
    for i in range(sums.shape[0]):
        for j in range(4):
            row[k] = strip_vir[i, j]
            k += 1
    row[k] = float(counts[eg.C_PAIR])
    row[k + 1] = float(counts[eg.C_WALL_LO])
    row[k + 2] = float(counts[eg.C_WALL_HI])
    row[k + 3] = float(counts[eg.C_TC])


@njit
def average_between(state, now, t_stop, max_collisions, prm, iprm, counts, acc, strip_vir,
                    angle_hist, todo, fixed, sources, grid, goal, ctl, length, radius,
                    edges_over_H, edges, sample_sums, sums, densities, scal, ints, marks, dist,
                    velocity, pairs, contacts, scratch, lab):  # fmt: skip
    """Average as the experiment's loop does until the next mark (``ctl[K_MARK]``: a
    checkpoint's or a trajectory frame's) or the poll's, taking up to ``ints[I_FREE]``
    samples on the way (see the module notes); returns the event loop's ``(code, now)``
    (``t_stop`` and ``max_collisions`` are ignored: every stop comes from the grids and
    ``ctl``). ``ints[I_TAKEN]`` counts the samples taken and ``ints[I_MARKS]`` the rows of
    ``marks`` written (the running totals at each sample that ends a record:
    ``(pending + taken) % record_len == 0``). ``velocity``, ``pairs`` and ``contacts`` are
    the distributions' arrays (:meth:`CouetteRun._distribution_scratch`); ``lab`` room for
    the lab frame's records, which the samples read on sliding rows."""
    kin = state[eg.S_KIN]
    n = kin.shape[0]
    ylo = prm[eg.P_YLO]
    inc = cc.increments(counts)
    taken = 0
    written = 0
    code = DONE_TIME
    controls = ints[I_CONTROLS] == 1
    while True:
        cpp = inc / n
        # ---- the next stop: the wall's, the control's, the sample's instant, or a mark
        s_next = grid[G_START] + (grid[G_INDEX] + 1) * grid[G_STEP]
        c_next = grid[G_C_START] + (grid[G_C_INDEX] + 1) * grid[G_C_STEP]
        t_next = min(ctl[cc.K_WALL_STOP], s_next)
        if controls:
            t_next = min(t_next, c_next)
        poll = cc._next_multiple(cpp, ctl[cc.K_POLL], n)
        budget = max(min(ctl[cc.K_MARK], poll) - cpp, 0.5 / n)
        t_target = now + max(t_next - now, 0.0)
        target_inc = inc + cc._whole(budget * n)
        while now < t_target and target_inc - inc > 0:
            code, now = run_events(state, now, t_target, target_inc - inc, prm, iprm, counts,
                                   acc, strip_vir, angle_hist, todo, fixed, sources)  # fmt: skip
            if cc.failed(code):
                break
            inc = cc.increments(counts)
            if code == DONE_TIME:
                break
        if cc.failed(code):
            break
        cpp = inc / n
        height = eg.upper_wall_position(prm, now) - ylo  # as CouetteRun.height
        strain = ctl[cc.K_STRAIN_A] + strain_increment(ctl[cc.K_U], now - ctl[cc.K_T_A],
                                                       ctl[cc.K_H_A], height)  # fmt: skip
        ctl[cc.K_STRAIN] = strain
        # ---- the wall's stop, the control step, the sample, in the experiment's order
        if now >= ctl[cc.K_WALL_STOP]:
            code = cc.stop_wall(state, now, prm, iprm, counts, acc, strip_vir, angle_hist,
                                fixed, sources, ctl, strain, height)  # fmt: skip
            if cc.failed(code):
                break
        if controls and time_reached(now, c_next):
            if not _control(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed,
                            sources, ctl, inc, strain, height, scratch):  # fmt: skip
                break  # a step the experiment takes
            grid[G_C_INDEX] += 1.0
            if cc.failed(ctl[cc.K_CODE]):
                code = int(ctl[cc.K_CODE])
                break
        if time_reached(now, s_next):
            if taken >= ints[I_FREE]:
                break
            # could the averaging's lengths be met here? (then the experiment takes this
            # sample and ends the window; the margins only make this conservative)
            cpp_done = inc / n - goal[GO_CPP0]
            if (cpp_done >= goal[GO_CPP_LEN] - 0.5 / n - 1e-9
                    and strain - goal[GO_STRAIN0] >= goal[GO_STRAIN_LEN] - 1e-9):  # fmt: skip
                break
            number = ints[I_SAMPLES] + taken + 1  # the sample's number in the experiment's count
            due = (number - 1) % ints[I_DIST_EVERY] == 0
            fits = (ints[I_DIST_READY] == 1 and height >= dist[D_H_MIN]
                    and height > 2.0 * dist[D_RADIUS] and dist[D_RADIUS] == radius)  # fmt: skip
            if due and not fits:
                break  # the experiment takes it, growing the scratch (or raising)
            _scaled_edges(edges_over_H, height, edges)
            rec = cc.lab_or_engine(state, now, prm, iprm, lab)
            if due:  # this instant's strip sums come with the velocity sample's entries
                if not _distributions(rec, now, length, height, dist, ints, velocity, pairs,
                                      contacts, edges, sample_sums):  # fmt: skip
                    break
            else:
                _strip_sums(rec, now, 0.0, 0.0, edges, radius, 0.0, sample_sums)
            _add_sample(sample_sums, edges, length, sums, densities)  # as _accumulate
            dh = height - scal[S_HREF]
            scal[S_HSUM] += height
            scal[S_N] += 1.0
            scal[S_DH] += dh
            scal[S_DH2] += dh * dh
            taken += 1
            grid[G_INDEX] += 1.0
            if (ints[I_PENDING] + taken) % ints[I_RECORD] == 0:
                _totals_row(marks[written], sums, densities, scal, now, strain, acc, strip_vir,
                            counts)  # fmt: skip
                written += 1
        if cpp >= ctl[cc.K_MARK] - 0.5 / n or cpp >= poll - 0.5 / n:
            break
    ints[I_TAKEN] = taken
    ints[I_MARKS] = written
    return code, now


@njit
def _control(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed, sources, ctl,
             inc, strain, height, scratch):  # fmt: skip
    """An averaging control step (``Experiment._control_step``, ``CouetteRun._control``): the
    bulk window of the collision angles follows the wall, and the stress control sets the
    wall's motion at the rate fixed at the end of settling. False, with nothing changed, where
    the wall would outgrow the cells' room (the experiment's step); the event loop's code of
    the wall's move in ``ctl[K_CODE]``."""
    kin = state[eg.S_KIN]
    duration = now - ctl[cc.K_T_LAST]
    rate = ctl[cc.K_RATE_AVG]
    act = ctl[cc.K_TARGET] == ctl[cc.K_TARGET] and duration > 0
    if act and not (math.isfinite(rate) and rate > 0):
        return False
    velocity, ema_impulse, ema_time = 0.0, 0.0, 0.0
    if act:
        keep = math.exp(-duration / cc.memory_time(ctl, rate, height))
        velocity, ema_impulse, ema_time = cc.stress_control(kin, acc, ctl, duration, keep,
                                                            scratch)  # fmt: skip
        if cc.outgrows(prm, now, velocity, duration):
            return False
    ctl[cc.K_T_LAST] = now
    ctl[cc.K_INC_LAST] = float(inc)
    margin = ctl[cc.K_MARGIN]
    prm[eg.P_BULK_LO] = margin * height
    prm[eg.P_BULK_HI] = (1.0 - margin) * height
    ctl[cc.K_LAST_IMPULSE] = acc[eg.A_HI_Y]
    ctl[cc.K_CODE] = DONE_TIME
    if act:
        ctl[cc.K_EMA_IMPULSE] = ema_impulse
        ctl[cc.K_EMA_TIME] = ema_time
        ctl[cc.K_CODE] = cc.move_wall(state, now, prm, iprm, counts, acc, strip_vir,
                                      angle_hist, fixed, sources, ctl, velocity, duration,
                                      strain, height)  # fmt: skip
    return True


@njit
def _distributions(kin, now, length, height, dist, ints, velocity, pairs, contacts, edges,
                   strip_sums):  # fmt: skip
    """One sample of the contact angles, the velocity distributions and the pair correlations
    (``CouetteRun._sample``'s, each as its class adds it), and this instant's strip sums into
    ``strip_sums`` (``edges``: the strips' edges at this H), found in the velocity sample's
    pass over the disks: the same to the last bit as the profile sample's own pass. False,
    with nothing counted, where the contacts' cells need more room (the velocity entries
    hold any H above ``D_H_MIN``)."""
    margin = dist[D_MARGIN]
    c_counts, c_x, c_y, c_index, c_start, c_order, c_cell = contacts
    code = _contact_counts(kin, now, length, 0.0, margin * height, (1.0 - margin) * height,
                           length, 1.0, False, dist[D_CONTACT], dist[D_TOL], c_counts, c_x, c_y,
                           c_index, c_start, c_order, c_cell)  # fmt: skip
    if code < 0:
        return False
    v_moments, v_local, v_count, v_count_sq, v_total, v_disk, v_strip, v_weight, v_n = velocity
    m = _strip_entries(kin, now, 0.0, 0.0, edges, dist[D_RADIUS], 0.0, strip_sums, v_disk,
                       v_strip, v_weight)  # fmt: skip
    if m > v_weight.shape[0]:  # cannot happen: the entries hold every H above D_H_MIN
        ints[I_DIST_TAKEN] = -1 - ints[I_DIST_TAKEN]
        return False
    _local_values(strip_sums, v_moments, dist[D_BR2], v_local)
    _bin_all_entries(m, v_disk, v_strip, v_weight, kin, v_local, dist[D_BR2], dist[D_X_MAX],
                     int(dist[D_BINS]), v_count, v_count_sq, v_total)  # fmt: skip
    v_n[0] += 1
    (p_counts_y, p_counts_x, p_area_y, p_avail, p_xs, p_ys, p_order, p_ysorted,
     p_n) = pairs  # fmt: skip
    radius = dist[D_RADIUS]
    y_lo, y_hi = radius, height - radius
    y_mid = 0.5 * height
    band, n_test = _normal_parallel_sample(
        kin, now, length, length, y_mid, dist[D_TEST_HW], dist[D_LAYER_HW], y_lo, y_hi,
        dist[D_R_MAX], p_counts_y, p_counts_x, p_area_y, p_avail, p_xs, p_ys, p_order,
        p_ysorted, False,
    )  # fmt: skip
    dist[D_AREA_X] += 2.0 * band * dist[D_R_BIN]
    ints[I_N_TEST] += n_test
    thw = dist[D_TEST_HW]
    test_band = max(0.0, min(y_mid + thw, y_hi) - max(y_mid - thw, y_lo))
    dist[D_BAND_AREA] += length * test_band
    p_n[0] += 1
    ints[I_DIST_TAKEN] += 1
    return True


def free_samples(window, cap: int) -> int:
    """How many of the next samples the compiled loop may take: those before the mark at
    which the window merges its records (at most ``cap``)."""
    record = window.record_len
    first_mark = record - window.pending
    merging = 2 * window.max_records - window.n_marks + 1  # that mark's number from now
    until_merge = first_mark + (merging - 1) * record - 1
    return max(0, min(until_merge, cap))
