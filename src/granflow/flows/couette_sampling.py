"""The Couette averaging phase's plain samples, taken inside one compiled loop.

Between two stops the experiment must act at (a control step, a distribution sample, the end
of the window, a checkpoint), the averaging phase takes its strip-profile samples on the fixed
time grid (:class:`granflow.flows.schedule.TimeGrid`) and nothing else happens. Those *plain*
samples are taken here: :func:`sample_between` calls the event loop up to each grid instant,
adds the snapshot to the strip sums (:func:`granflow.measure.strips._accumulate`, the same
kernel and the same order of additions as :meth:`StripProfiles.accumulate_records`), adds H and
H - H_ref to their sums, and writes the running totals at every sample that ends a record of
the averaging window (the layout of :func:`granflow.flows.couette_results.window_shapes`), so
the window receives exactly what the sample-by-sample path gives it. It returns before a
sample that needs more (a distribution sample, the window's last sample, a record whose mark
merges records), and the experiment takes that one as before. Where the loop returns never
changes the trajectory, and the results are the same to the last bit.
"""

from __future__ import annotations

from granflow import engine as eg
from granflow._jit import njit
from granflow.engine import DONE_TIME, run_events
from granflow.flows.schedule import strain_increment, time_reached
from granflow.measure.strips import _accumulate

__all__ = ["sample_between"]

#: The grid: ``start, step``, then the index of the last instant passed (as a float).
G_START, G_STEP, G_INDEX = range(3)
#: The averaging goal and the strain's anchor: the phase's start (collisions per particle and
#: strain), its lengths, the anchor (time, strain, gap), the upper wall's speed U.
(GO_CPP0, GO_STRAIN0, GO_CPP_LEN, GO_STRAIN_LEN, GO_T_A, GO_STRAIN_A, GO_H_A,
 GO_U) = range(8)  # fmt: skip
#: The sample sums: H, samples, H - H_ref, (H - H_ref)^2; then H_ref.
S_HSUM, S_N, S_DH, S_DH2, S_HREF = range(5)
#: Integers: plain samples allowed, the window's pending samples and record length, then out:
#: samples taken, marks written.
I_FREE, I_PENDING, I_RECORD, I_TAKEN, I_MARKS = range(5)


@njit
def _increments(counts):
    return (2 * counts[eg.C_PAIR] + counts[eg.C_WALL_LO] + counts[eg.C_WALL_HI]
            + counts[eg.C_FIXED])  # fmt: skip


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
def sample_between(state, now, t_stop, max_collisions, prm, iprm, counts, acc, strip_vir,
                   angle_hist, todo, fixed, sources, grid, goal, length, radius, edges_over_H,
                   edges, sample_sums, sums, densities, scal, ints, marks):  # fmt: skip
    """Run to ``t_stop`` (or ``max_collisions`` disk-collisions), taking up to
    ``ints[I_FREE]`` plain samples at the instants of ``grid`` on the way; returns
    :func:`run_events`' ``(code, now)``, having stopped early at an instant whose sample the
    experiment must take itself (the ``I_FREE`` limit reached, or the averaging phase's
    lengths possibly met there). ``ints[I_TAKEN]`` counts the samples taken and
    ``ints[I_MARKS]`` the rows of ``marks`` written (the running totals at each sample that
    ends a record: ``(pending + taken) % record_len == 0``)."""
    kin = state[eg.S_KIN]
    n = kin.shape[0]
    inc0 = _increments(counts)
    taken = 0
    written = 0
    code = DONE_TIME
    while True:
        t_next = grid[G_START] + (grid[G_INDEX] + taken + 1) * grid[G_STEP]
        target = min(t_next, t_stop)
        left = max_collisions - (_increments(counts) - inc0)
        code, now = run_events(state, now, target, left, prm, iprm, counts, acc, strip_vir,
                               angle_hist, todo, fixed, sources)  # fmt: skip
        if code != DONE_TIME or not time_reached(now, t_next) or taken >= ints[I_FREE]:
            break
        # at a grid instant: could the averaging's lengths be met here? (then the experiment
        # takes this sample and ends the window; the margins only make this conservative)
        height = eg.upper_wall_position(prm, now) - prm[eg.P_YLO]  # as CouetteRun.height
        strain = goal[GO_STRAIN_A] + strain_increment(goal[GO_U], now - goal[GO_T_A],
                                                      goal[GO_H_A], height)  # fmt: skip
        cpp_done = _increments(counts) / n - goal[GO_CPP0]
        if (cpp_done >= goal[GO_CPP_LEN] - 0.5 / n - 1e-9
                and strain - goal[GO_STRAIN0] >= goal[GO_STRAIN_LEN] - 1e-9):  # fmt: skip
            break
        _accumulate(kin, now, 0.0, 0.0, edges_over_H, height, length, radius, 0.0, edges,
                    sample_sums, sums, densities)  # fmt: skip
        dh = height - scal[S_HREF]
        scal[S_HSUM] += height
        scal[S_N] += 1.0
        scal[S_DH] += dh
        scal[S_DH2] += dh * dh
        taken += 1
        if (ints[I_PENDING] + taken) % ints[I_RECORD] == 0:
            _totals_row(marks[written], sums, densities, scal, now, strain, acc, strip_vir,
                        counts)  # fmt: skip
            written += 1
        if time_reached(now, t_stop):
            break
    ints[I_TAKEN] = taken
    ints[I_MARKS] = written
    return code, now


def free_samples(samples: int, distribution_every: int, window, cap: int) -> int:
    """How many of the next samples are plain: before the next distribution sample and before
    the mark at which the window merges its records (at most ``cap``)."""
    until_distribution = (-samples) % distribution_every  # plain ones before it
    record = window.record_len
    first_mark = record - window.pending
    merging = 2 * window.max_records - window.n_marks + 1  # that mark's number from now
    until_merge = first_mark + (merging - 1) * record - 1
    return max(0, min(until_distribution, until_merge, cap))
