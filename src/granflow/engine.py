"""The event-driven engine: every disk followed exactly from event to event.

State is a tuple ``(kin, link, head, *queue)``: two records per disk (``kin``: position,
velocity, spin, time and the two event slots, one cache line, columns ``K_*``; ``link``: cell
list, cell, partner and collision counters, half a line, columns ``L_*``), the cell heads and
the calendar's arrays. Each disk ``i`` is stored *lazily* at its own time ``t`` (the
time of its last collision): its position at any later time ``T`` before its next event is
``x + u (T - t)``, or under uniform gravity ``(g_x, g_y)`` (``prm[P_GX]``, ``prm[P_GY]``)
``x + (u + g_x (T - t) / 2) (T - t)`` with velocity ``u + g_x (T - t)`` (the same in y). With
``g = 0`` the gravity terms are not evaluated at all: the trajectories are bit for bit those of
the engine without gravity. Only the disks of an event are touched; a snapshot reads
positions at a common time without changing the state, so measuring never perturbs the
trajectory and a saved state continues bit for bit.

Events (DESIGN.md section 3; DynamO's split of interactions, locals and globals):

* pair collisions, predicted against the disks of the 3 x 3 block of cells around a disk;
* wall collisions (Couette cell: the stationary lower wall at ``y_lo`` and the upper wall at
  ``y_hi`` moving at ``U`` in x), predicted for disks in cells that touch a wall;
* cell crossings, which keep the neighbour lists exact; a crossing through a periodic edge wraps
  the stored position by the period.

Gravity and the floor of a chute (the new event sources; a flow builds its cell from them):

* under gravity a pair's relative motion stays linear (both disks fall alike): pair prediction
  is unchanged once both are brought to the common time with gravity;
* wall (floor) collisions and cell crossings along an axis with gravity are the exact first
  roots of a quadratic, taken from the disk's state at the time of prediction
  (:func:`~granflow.prediction.wall_contact_time_accel`,
  :func:`~granflow.prediction.cell_exit_time`): a disk moving up that turns back crosses the
  lower edge of its cell, a disk just across an edge and moving on is never sent back at once.
  No apex event is needed: on a parabola the first root over the cell's edges is the next exit
  whatever the order of edges and turn, and a crossing does not change the path, so each
  prediction stays exact until the disk's next collision. A disk's cell changes only by
  crossing events;
* fixed disks (infinite mass, at rest: a bumpy floor, ``prm[P_EF]`` their normal restitution,
  the wall's tangential rule: type A rough, type B no-slip) are filed per cell in a list of
  their own, ``fixed = (centres, start, index)``: the fixed disks of cell ``c`` are
  ``index[start[c]:start[c + 1]]``. A disk scans those of its 3 x 3 block (the rows near the
  floor only) with the quartic root of :func:`~granflow.prediction.fixed_contact_time`, bounded
  by the earliest event found so far (a disk is scanned afresh at every collision of its own),
  and records fixed disk ``k`` as partner ``FIXED_BASE - k``. A fixed disk's impulse is floor
  impulse (``A_LO_X``, ``A_LO_Y``), its collisions counted in ``C_FIXED``;
* an open top (``iprm[IP_OPEN_TOP] = 1``, a free surface): no upper wall, and the top row of
  cells extends to infinity in y, so a disk that flies above the rows the cells cover stays
  filed (in the top row) and comes back under gravity (``P_YHI`` then only bounds the strips of
  the stress profile);
* the floor's contacts enter the strip virial (``strip_vir``) under an open top, and a fixed
  disk's always: the stress a floor contact carries runs along the line from the disk's centre
  to the contact point (a flat floor) or to the fixed disk's centre, so the strips next to the
  floor hold the whole momentum flux into it;
* the TC guard (``P_TC``) covers every collision alike: a disk whose previous collision was
  less than ``tc`` ago collides elastically (smoothly) with a disk, a wall or a fixed disk, and
  the guard's use is counted in ``C_TC``;
* a lasting contact with a fixed disk (in contact, not approaching to round-off, pressed in
  by gravity: a disk sliding over a floor disk) would be met again at once, without time
  advancing; under the TC guard the disk leaves at the normal speed gravity gives it over
  ``tc`` instead (the floor's impulse and work, counted in ``C_TC``), so it goes on over the
  bump in micro-bounces at the guard's time scale.

Lees-Edwards images (uniform simple shear, ``prm[P_SHEAR] = gamma > 0`` in a box periodic in
y, the kernels compiled for ``SHEAR``; the other kernels hold none of this code, and a
sheared kernel with gamma = 0 skips it): the
image of the box above is shifted by ``gamma Ly t`` in x and moves at ``gamma Ly``
(:func:`image_offset`).

* The cell rows slide with the flow: each row's frame moves at the streaming velocity of the
  row's centre, ``gamma (y_row - Ly / 2)`` (:func:`row_offset`), and a disk's stored x and u
  are relative to its own row's frame. It crosses cells in x at its speed relative to the
  flow (fixed cells multiplied the crossings by the streaming motion, measured: 9 a collision
  instead of 1.3 at nu = 0.3, N = 10^3), x in the frame stays within a period as in the box
  (no per-pair search for the nearest image), and x crossings are the box's own code.
* Neighbouring rows, and the top row and the image of the bottom one, all slide past each
  other alike: by ``delta(t)`` (:func:`shear_delta`) at ``gamma ch``. So the Lees-Edwards
  edge is a row boundary like any other, but for the image's +-Ly in y: a crossing into the
  next row (through the top edge: into the image below) moves x by ``-+delta`` and u by
  ``-+gamma ch`` (its path is the same: every prediction involving it stays valid; its time
  and collision count are kept, the time being its last collision's, which the TC guard
  reads); a pair in neighbouring rows collides in one frame; passing the edge changes the
  lab-frame u by ``-+gamma Ly``, the boundary's momentum and work (``A_LE_MOM``,
  ``A_LE_WORK``, also for the lab-frame energy a pair across the edge gains beyond the
  image's).
* A disk sees its own row's cells ``cx - 1 .. cx + 1`` and, in each neighbouring row, the
  window of the 4 cells whose extent overlaps those (one more, the rows not being aligned: 11
  cells against the box's 9; ``LE_REACH``). Each time ``delta``
  passes a multiple of the cell width an *image shift* (:func:`_image_shift`, a global event
  the loop checks like the stop time) has every disk scan the cell that entered each of its
  windows, so the cell lists stay exact without scanning whole rows (DynamO's sliding cells
  scan the whole opposite row at each crossing of the edge). The shear's code is written into
  the loop like the rest: calls passing arrays cost reference counts (measured: 13 % of the
  time).

The moving grid (a walled cell without gravity, fixed disks or shear; ``prm[P_VGRID]``): the
whole cell grid moves in x at ``v_grid``, its columns beginning at ``v_grid (t - t_grid) + k cw``
(``P_TGRID``). Positions and velocities stay those of the lab; a disk crosses columns at
``u - v_grid``. The Couette cell moves it at U/2, the mean of its flow's velocities 0..U: fixed
cells crossed 3.2 a collision in the paper's type-B flow, nearly all of it the streaming in x,
against 1.6 on this grid (settling +25 % collisions per second, measured). The stored x stay
within a period of the grid's origin: each time the grid has moved a period, a global event
(like an image shift, at its own time whatever the loop's stops) moves every stored x back by
one, so they keep their precision. Where the disks collide is untouched: the collisions are
those of the grid at rest but for round-off.

Sliding rows between walls (a walled cell without gravity or fixed disks, compiled for
``SHEAR`` with ``prm[P_SHEAR] = gamma > 0``; the Couette cell): the cell rows slide as under
shear, row ``r``'s frame at the streaming velocity ``gamma y_row`` of a uniform shear from the
grid's bottom at rest (:func:`row_velocity`), and a disk's stored x and u are relative to its
row's frame. Everything else is the shear's machinery but the Lees-Edwards edge: the bottom
and top rows have no row beyond them, so nothing crosses, scans or shifts through y = 0 or
y = Ly. A wall collision is worked in the lab frame (the walls' velocities, impulses and work
are the lab's) and the disk's u put back into its row's frame. The Couette cell slides its
rows at U / H: a disk crosses cells at its speed relative to the mean flow of its row, not to
a grid moving at one speed (measured in the paper's type-B flow: 0.33 crossings a collision,
against 1.6 on a grid moving at U/2, the shear itself, and 3.2 on a grid at rest; settling's
compiled loop +17 % collisions per second).

Each disk keeps its next collision (time, partner, partner's collision count at prediction) and
its next cell crossing in separate slots; its calendar key is the smaller. A collision whose
partner has collided since it was predicted is stale and is re-predicted when it comes up.
After a crossing only the three newly adjacent cells are scanned: the collision slot stays
valid because the trajectory has not changed.

Geometry is set by ``iprm`` / ``prm`` (see the ``IP_*`` and ``P_*`` indices): the cell is
periodic in x with length ``Lx``; in y it is periodic with length ``Ly`` (box) or bounded by
walls. New event sources (gravity, Lees-Edwards images) enter as new prediction terms and a new
event kind, not as a new loop.
"""

from __future__ import annotations

import math

import numpy as np

from granflow._jit import njit, prefetch
from granflow.calendar import (
    QF_WIDTH,
    QI_CUR,
    QI_DEFER,
    QI_INBOX,
    QI_LAP,
    QI_NEAR,
    queue_advance,
    queue_push,
    queue_rebuild,
    queue_top,
)
from granflow.collisions import collide_pair, collide_wall_noslip, collide_wall_rough
from granflow.prediction import (
    cell_exit_time,
    fixed_contact_time,
    pair_contact_time,
    wall_contact_time_accel,
)

# --- integer settings (iprm) -------------------------------------------------------------
IP_NX = 0  # cells in x
IP_NY = 1  # cells in y
IP_PERIODIC_Y = 2  # 1: periodic in y (box); 0: walls at y_lo, y_hi
IP_WALL = 3  # 0: none, 1: type A (rough), 2: type B (no-slip centre)
IP_NSTRIP = 4  # strips for the collisional stress profile (0: off)
IP_NANGLE = 5  # bins of the collision-angle histogram (0: off)
IP_OPEN_TOP = 6  # 1: no upper wall, the top cell row open-ended (free surface)
IP_SIZE = 7
IP_SIZE_V2 = 6  # the settings of state files written before gravity (widened with zeros)

# --- float settings (prm) ----------------------------------------------------------------
P_LX = 0  # period in x
P_LY = 1  # period in y (box) or height covered by the cells (walls)
P_CW = 2  # cell width
P_CH = 3  # cell height
P_R = 4  # disk radius
P_E = 5  # normal restitution e_p
P_B = 6  # tangential restitution b
P_MU = 7  # Coulomb friction mu
P_BETA = 8  # inertia factor beta
P_EW = 9  # wall restitution e_w
P_BW = 10  # wall tangential restitution (type A)
P_MUW = 11  # wall friction (type A)
P_UWALL = 12  # x velocity of the upper wall
P_TC = 13  # TC-model duration (0: off)
P_YLO = 14  # lower wall position
P_YHI = 15  # upper wall position at time P_TWALL
P_BULK_LO = 16  # collision-angle histogram counts collisions with midpoint in [lo, hi]
P_BULK_HI = 17
P_VWALL = 18  # y velocity of the upper wall (normal-stress control)
P_TWALL = 19  # reference time of P_YHI
P_YREACH = 20  # lowest position the upper wall takes before the loop returns
P_GX = 21  # uniform gravity, x
P_GY = 22  # uniform gravity, y
P_EF = 23  # normal restitution of the fixed (floor) disks
P_SHEAR = 24  # shear rate gamma > 0 of the Lees-Edwards images (0: plain periodic)
P_LE_T = 25  # reference time of the sliding rows (the last image shift)
P_LE_CELL = 26  # m: whole cell widths neighbouring rows had slid past each other at P_LE_T
P_LE_ROW0 = 27  # where the bottom row's frame begins in x at P_LE_T, in [0, Lx)
P_VGRID = 28  # x velocity of the cell grid (a walled cell without gravity; 0: at rest)
P_TGRID = 29  # reference time of the grid: its columns begin at P_VGRID (t - P_TGRID) + k cw
P_SIZE = 30
P_SIZE_V2 = 21  # the settings of state files written before gravity (widened with zeros)

# --- counters (cnt_stats) ------------------------------------------------------------------
C_PAIR = 0  # disk-disk collisions
C_WALL_LO = 1  # collisions with the lower wall
C_WALL_HI = 2  # collisions with the upper wall
C_TC = 3  # collisions made elastic by the TC model
C_CROSS = 4  # cell crossings
C_STALE = 5  # stale events re-predicted
C_ANGLE = 6  # collisions counted in the angle histogram
C_FIXED = 7  # collisions with fixed (floor) disks
C_SHIFT = 8  # Lees-Edwards image shifts
C_SIZE = 9

# --- float accumulators (acc) ------------------------------------------------------------
A_LO_X = 0  # impulse received by the floor (lower wall and fixed disks), x (per unit mass)
A_LO_Y = 1
A_HI_X = 2  # impulse received by the upper wall
A_HI_Y = 3
A_VIR_XX = 4  # sum over collisions of (r_i - r_j)_a J_b (J: impulse on i)
A_VIR_XY = 5
A_VIR_YX = 6
A_VIR_YY = 7
A_DISS = 8  # kinetic energy lost in disk-disk collisions (per unit mass)
A_WALL_WORK = 9  # kinetic energy change in wall and fixed-disk collisions
A_CONTACT_ERR = 10  # largest | |r_ij| - 2R | (or wall gap) found at a collision
A_LE_MOM = 11  # x momentum given to the disks at Lees-Edwards edge crossings (per unit mass)
A_LE_WORK = 12  # the shearing boundary's work: lab-frame kinetic energy gained at those
# crossings and in collisions with images across the edge, beyond the images' own
A_SIZE = 13

# event sources beyond pairs, walls and crossings: the ``sources`` argument of the kernels, a
# compile-time switch carried by its type (numba compiles a kernel for each tuple length, and
# len(sources) is a constant in it): the plain cell's kernel holds none of the code of the
# others (measured 4-5 % faster than one kernel testing them at run time)
PLAIN = ()  # no gravity, no fixed disks, no open top
CHUTE = (1,)  # any of them
SHEAR = (1, 1)  # Lees-Edwards images and sliding cell rows

# kernel return codes
DONE_TIME = 0  # reached the stop time
DONE_EVENTS = 1  # reached the collision budget
ERR_OVERLAP = 2  # an event found the disks overlapping beyond round-off
ERR_ESCAPE = 3  # a disk left the walled cell

WALL_LO = -1
WALL_HI = -2
NO_PARTNER = -3
FIXED_BASE = -4  # fixed disk k is the partner FIXED_BASE - k

# memory look-ahead (see run_events): how many events ahead each stage fetches, and from how
# many disks on (below, the data sits in cache and the look-ahead only costs; measured:
# the stages up to AHEAD_NEAR +4 % at 10^5 disks and +33 % at 3 10^5, the last stage -8 % at
# 10^5 but +5 % at 3 10^5 and +9 % at 10^6; fetching a crossing's new cells rather than its
# old block +8 % at 10^6 and nu = 0.5, +18 % at nu = 0.3, and its cell-list neighbours and
# next cell head a further +4 % at nu = 0.5)
PREFETCH_MIN_N = 100_000
PARTNER_PREFETCH_MIN_N = 200_000
AHEAD_FAR = 6
AHEAD_MID = 4
AHEAD_NEAR = 2
AHEAD_LAST = 1

# the disk records: one cache line of kinematics and event times, half a line of bookkeeping
# (an event reads a handful of lines instead of one per field: at 10^6 disks the engine waits
# on the number of distinct lines it misses, measured)
# kin: float64 (N, 8); the event slots come first, where the calendar reads them
K_TCOLL, K_TCROSS, K_X, K_Y, K_U, K_V, K_W, K_T = range(8)
K_SIZE = 8
# link: int32 (N, 8): next and previous disk in the cell list, the cell (x, y), the partner of
# the predicted collision, the direction of the predicted crossing, the disk's own collision
# count modulo 2^32 and its partner's at prediction (equal while the prediction is valid; the
# full counts are kept by the caller, see Simulation.ncol)
L_NXT, L_PRV, L_CX, L_CY, L_PARTNER, L_DIR, L_NCOL, L_PNCOL = range(8)
L_SIZE = 8
# positions in the state tuple (kin, link, head, *queue)
S_KIN, S_LINK, S_HEAD, S_QUEUE = range(4)

# under shear a disk sees the cells cx - LE_REACH .. cx + LE_REACH of its own row, of width
# 2 R / LE_REACH in x (see run_events); 2 (cells R wide: 17 cells of R x 2R scanned, against
# 11 of 2R x 2R with 1) scans fewer pairs, but was slower (measured at N = 10^3, nu = 0.3,
# 0.5, 0.7: 0.73, 0.76, 0.79 of the box's collision rate against 0.80, 0.83, 0.81)
LE_REACH = 1

# crossing directions
X_MINUS = 0
X_PLUS = 1
Y_MINUS = 2
Y_PLUS = 3


@njit
def cell_of(xp, yp, prm, iprm):
    """Cell index of a point (x in [0, Lx), y in the cell's range)."""
    nx = iprm[IP_NX]
    ny = iprm[IP_NY]
    cx = int(math.floor(xp / prm[P_CW]))
    cy = int(math.floor(yp / prm[P_CH]))
    cx = min(max(cx, 0), nx - 1)
    cy = min(max(cy, 0), ny - 1)
    return cy * nx + cx


@njit
def drift(x, u, half_g, dt):
    """A coordinate ``dt`` after its stored time under uniform gravity ``2 half_g``:
    ``x + u dt + half_g dt^2`` (exactly ``x + u dt`` for ``half_g = 0``). The one form of the
    lazy position everywhere, the event loop, snapshots and checks alike."""
    return x + (u + half_g * dt) * dt


def no_fixed_disks(ncell):
    """The fixed-disk lists of a cell without fixed disks (see the module's notes)."""
    return (np.zeros((0, 2)), np.zeros(ncell + 1, dtype=np.int64), np.zeros(0, dtype=np.int64))


def fixed_disk_lists(centres, prm, iprm):
    """The fixed-disk lists ``(centres, start, index)`` of fixed disks at ``centres`` (M, 2)
    on the cell grid of ``prm`` / ``iprm``: cell ``c`` holds ``index[start[c]:start[c+1]]``."""
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
    ncell = int(iprm[IP_NX] * iprm[IP_NY])
    cells = np.array([cell_of(cx, cy, prm, iprm) for cx, cy in centres], dtype=np.int64)
    index = np.argsort(cells, kind="stable").astype(np.int64)
    start = np.zeros(ncell + 1, dtype=np.int64)
    np.add.at(start, cells + 1, 1)
    return centres, np.cumsum(start), index


@njit
def _later(now, s):
    """The time ``s`` after ``now``, a root of a crossing; a positive root is strictly later
    than ``now`` even when ``now + s`` rounds back to ``now``. Only a root of 0 (at an edge and
    heading out) crosses at ``now``, and one and the same state cannot head out of both cells
    of an edge, so a disk grazing an edge at the top of its flight cannot be passed back and
    forth between the two at one instant: each pass moves time on."""
    if s == 0.0:
        return now
    return max(now + s, np.nextafter(now, math.inf))


@njit
def _cell_link(i, c, head, link):
    h = head[c]
    link[i, L_NXT] = h
    link[i, L_PRV] = -1
    if h >= 0:
        link[h, L_PRV] = i
    head[c] = i


@njit
def _scan_block(cx, cy, crossing, direction, nx):
    """The cells a disk in cell ``(cx, cy)`` will scan at its next event, as ``(first cell,
    rows, cells a row)`` (rows ``nx`` apart): the 3 x 3 block around it for a collision, the
    three cells that a crossing in ``direction`` brings next to it (two cells over)."""
    c = cy * nx + cx
    if crossing:
        if direction == X_PLUS:
            return c + 2 - nx, 3, 1
        if direction == X_MINUS:
            return c - 2 - nx, 3, 1
        if direction == Y_PLUS:
            return c + 2 * nx - 1, 1, 3
        return c - 2 * nx - 1, 1, 3
    return c - nx - 1, 3, 3


def build_events(state, now, prm, iprm, counts, acc, strip_vir, angle_hist, fixed, sources):
    """Locate every disk in its cell and predict all its events afresh at time ``now``.

    Stored positions are shifted by whole periods so that each disk lies inside the cell at
    ``now``; the predictions run through the event loop's own code (``todo`` list). Called
    from Python, so that a process loads the event loop's compiled code once (for
    :func:`run_events`), not a second copy inlined here."""
    _file_in_cells(state, now, prm, iprm, acc, sources)
    # predict every disk, then file them all in the calendar at once
    q = state[S_QUEUE:]
    q[-2][QI_DEFER] = 1
    n = state[S_KIN].shape[0]
    run_events(state, now, now, 0, prm, iprm, counts, acc, strip_vir, angle_hist, np.arange(n),
               fixed, sources)  # fmt: skip
    queue_rebuild(q, state[S_KIN], now, 0.0)


@njit
def _file_in_cells(state, now, prm, iprm, acc, sources):
    """Every disk into the cell it lies in at ``now`` (whole periods taken off its stored
    position), the cell lists built afresh; on sliding rows each disk into the frame of the row
    it now lies in, and under shear a disk handed through the sliding edge on the way counts in
    ``acc`` as the boundary's momentum and work."""
    kin, link, head = state[S_KIN], state[S_LINK], state[S_HEAD]
    n = kin.shape[0]
    lx = prm[P_LX]
    ly = prm[P_LY]
    chute = len(sources) == 1
    hgx = 0.5 * prm[P_GX] if chute else 0.0
    hgy = 0.5 * prm[P_GY] if chute else 0.0
    head[:] = -1
    sliding = len(sources) == 2 and prm[P_SHEAR] > 0.0
    for i in range(n):
        dti = now - kin[i, K_T]
        if sliding:
            # on sliding rows x and u are in the frame of the disk's row (link's cell row):
            # into the frame of the row its y lies in now (between walls, the rows there are)
            row = int(math.floor((kin[i, K_Y] + kin[i, K_V] * dti) / prm[P_CH]))
            if iprm[IP_PERIODIC_Y] == 0:
                row = min(max(row, 0), iprm[IP_NY] - 1)
            _change_rows(kin, i, now, row - link[i, L_CY], link[i, L_CY], prm, iprm, acc)
        # x on the grid: less how far the grid has moved (0 for a grid at rest)
        shift = prm[P_VGRID] * (now - prm[P_TGRID])
        kin[i, K_X] -= lx * math.floor((drift(kin[i, K_X], kin[i, K_U], hgx, dti) - shift) / lx)
        if iprm[IP_PERIODIC_Y] == 1:
            kin[i, K_Y] -= ly * math.floor(drift(kin[i, K_Y], kin[i, K_V], hgy, dti) / ly)
        c = cell_of(drift(kin[i, K_X], kin[i, K_U], hgx, dti) - shift,
                    drift(kin[i, K_Y], kin[i, K_V], hgy, dti), prm, iprm)  # fmt: skip
        link[i, L_CX] = c % iprm[IP_NX]
        link[i, L_CY] = c // iprm[IP_NX]
        _cell_link(i, c, head, link)


@njit
def run_events(state, now, t_stop, max_collisions, prm, iprm, counts, acc, strip_vir, angle_hist,
               todo, fixed, sources):  # fmt: skip
    """Process events in time order until ``t_stop`` or ``max_collisions`` collisions.

    First re-predicts every disk listed in ``todo`` from scratch (used to build the calendar
    and after the upper wall moves). Returns ``(code, now)``: why it stopped (``DONE_TIME``,
    ``DONE_EVENTS`` or an error code) and the time reached. Per-collision statistics are added
    to ``counts`` (``C_*``), ``acc`` (wall impulses, collisional virial, dissipation; ``A_*``),
    ``strip_vir`` (collisional virial per strip) and ``angle_hist`` (collision angles in the
    bulk). The budget counts collisions per disk involved: 2 for a pair, 1 for a wall or a
    fixed disk. ``fixed`` holds the fixed disks' lists (:func:`fixed_disk_lists`); ``sources``
    is ``PLAIN`` (gravity, fixed disks, an open top and shear ignored, their code compiled
    out), ``CHUTE`` or ``SHEAR`` (Lees-Edwards images and sliding cell rows).

    The re-prediction block, the cell-list update and the common cases of the calendar
    (``calendar.queue_top`` / ``queue_push``) are written into the loop on purpose: numba
    reference-counts every array passed to a call, which costs more than this work (measured);
    the pair predictor and the collision rules take scalars and are called at no cost.

    From ``PREFETCH_MIN_N`` disks on, the loop asks the memory for the data of the events a
    few places down the calendar's sorted near list while it works on the current one.
    """
    chute = len(sources) == 1
    kin, link, head = state[S_KIN], state[S_LINK], state[S_HEAD]
    q = state[S_QUEUE:]
    near_t, near_i, in_t, in_i, qi, qf = q[5:]
    ncell = head.shape[0]
    inbox = in_t.shape[0]
    near_cap = near_t.shape[0]
    prefetching = kin.shape[0] >= PREFETCH_MIN_N
    prefetching_partner = kin.shape[0] >= PARTNER_PREFETCH_MIN_N
    nx = iprm[IP_NX]
    ny = iprm[IP_NY]
    periodic_y = iprm[IP_PERIODIC_Y] == 1
    wall_type = iprm[IP_WALL]
    nstrip = iprm[IP_NSTRIP]
    nangle = iprm[IP_NANGLE]
    lx = prm[P_LX]
    ly = prm[P_LY]
    cw = prm[P_CW]
    ch = prm[P_CH]
    r = prm[P_R]
    sigma2 = 4.0 * r * r
    e = prm[P_E]
    b = prm[P_B]
    mu = prm[P_MU]
    beta = prm[P_BETA]
    e_w = prm[P_EW]
    b_w = prm[P_BW]
    mu_w = prm[P_MUW]
    u_wall = prm[P_UWALL]
    # the moving grid (walled cells without gravity): its reference time, and the time it
    # will have moved a period on from it (a global event, as the image shifts are)
    v_grid = prm[P_VGRID]
    t_grid = prm[P_TGRID]
    t_period = t_grid + lx / abs(v_grid) if v_grid != 0.0 else math.inf
    tc_model = prm[P_TC]
    ylo = prm[P_YLO]
    yhi0 = prm[P_YHI]
    v_wall = prm[P_VWALL]
    t_wall = prm[P_TWALL]
    y_reach = prm[P_YREACH]
    bulk_lo = prm[P_BULK_LO]
    bulk_hi = prm[P_BULK_HI]
    gx = prm[P_GX] if chute else 0.0
    gy = prm[P_GY] if chute else 0.0
    hgx = 0.5 * gx
    hgy = 0.5 * gy
    # without gravity none of its terms is evaluated (the same trajectories bit for bit)
    gravity = gx != 0.0 or gy != 0.0
    e_f = prm[P_EF]
    open_top = chute and iprm[IP_OPEN_TOP] == 1
    fixed_xy, fixed_start, fixed_index = fixed
    n_fixed = fixed_xy.shape[0] if chute else 0
    # the rows holding fixed disks: only disks next to them scan for them
    frow_lo = ny
    frow_hi = -1
    for k in range(n_fixed):
        fr = cell_of(fixed_xy[k, 0], fixed_xy[k, 1], prm, iprm) // nx
        frow_lo = min(frow_lo, fr)
        frow_hi = max(frow_hi, fr)
    # shear: Lees-Edwards images and sliding cell rows (none of their terms is evaluated
    # without shear); the offsets' references as locals, re-read after each image shift
    gl = prm[P_SHEAR] * ly
    # sliding rows (shear, or a walled cell's rows moving with its flow); the Lees-Edwards
    # edge only where the cell is periodic in y (walls have no row beyond them)
    sliding = len(sources) == 2 and gl > 0.0
    lees = sliding and periodic_y
    t_shift = _next_shift(prm) if sliding else math.inf
    inv_lx = 1.0 / lx
    le_t, le_m = prm[P_LE_T], int(prm[P_LE_CELL])
    dv_row = prm[P_SHEAR] * ch  # how much faster each row's frame moves than the row below's
    v_row0 = row_velocity(prm, iprm, 0)  # the bottom row's frame velocity
    v_top = prm[P_SHEAR] * (0.5 * ly - 0.5 * ch)  # the top row's streaming velocity (shear)
    reach = LE_REACH
    overlap_tol = 1e-9 * 2.0 * r
    done = 0
    n_todo = todo.shape[0]
    next_todo = 0
    while True:
        # what to re-predict after this step: p0 (and p1), a full or a one-sided scan,
        # replacing or merging the collision slot, with or without a new crossing
        p1 = -1
        dcx = 0
        dcy = 0
        merge = False
        new_cross = True
        if next_todo < n_todo:
            p0 = todo[next_todo]
            next_todo += 1
        else:
            # the calendar's earliest live entry (calendar.queue_top's fast path, written out:
            # a call passing the queue's arrays costs more than this, measured)
            m = qi[QI_NEAR]
            i = -1
            t_ev = math.inf
            while m > 0:
                i = near_i[m - 1]
                t_ev = near_t[m - 1]
                if t_ev == min(kin[i, K_TCOLL], kin[i, K_TCROSS]):
                    break
                m -= 1
            qi[QI_NEAR] = m
            if m == 0:
                t_ev, i = queue_top(q, kin, now)
            if t_ev > t_shift and t_shift <= t_stop and (done < max_collisions or t_ev > t_stop):
                # --- shear: the cell rows have slid a cell width past each other --------------
                # (before time passes it; a run that has used its budget stops at its last
                # collision instead, unless it would stop beyond the shift)
                now = t_shift
                t_shift = _image_shift(state, now, prm, iprm, counts)
                le_t, le_m = prm[P_LE_T], int(prm[P_LE_CELL])
                continue
            if t_ev > t_period and t_period <= t_stop and (done < max_collisions or t_ev > t_stop):
                # --- the moving grid has moved a whole period: every stored x back by one
                # (at a time of its own, whatever the loop's stops, like an image shift)
                now = t_period
                t_period = _grid_period(kin, now, prm)
                t_grid = prm[P_TGRID]
                continue
            if t_ev > t_stop:
                return DONE_TIME, t_stop
            if t_ev == math.inf:
                return DONE_TIME, now  # nothing will ever happen again
            if done >= max_collisions:
                return DONE_EVENTS, now
            qi[QI_NEAR] -= 1  # pop it
            now = t_ev
            if prefetching:
                if 0 < qi[QI_NEAR] <= AHEAD_FAR:
                    # move the calendar on while a few events are left: the next bucket's
                    # first events then get every stage below, like any others
                    queue_advance(q, kin, now)
                # fetch the data of the coming events while this one is worked on, in stages
                # down the sorted near list, each from data the stage before fetched: the
                # disk's own records; its partner's and the heads of the cells its event will
                # scan (_scan_block: the 3 x 3 block, or the 3 cells a crossing brings next to
                # it); the first disk of each of those cells and the heads around the partner;
                # the first disk of each cell around the partner
                m = qi[QI_NEAR]
                if m > AHEAD_FAR:
                    a = near_i[m - 1 - AHEAD_FAR]
                    prefetch(a, kin, link)
                if m > AHEAD_MID:
                    a = near_i[m - 1 - AHEAD_MID]
                    jj = link[a, L_PARTNER]
                    if jj >= 0:
                        prefetch(jj, kin, link)
                    crossing = kin[a, K_TCROSS] < kin[a, K_TCOLL]
                    start, rows, _ = _scan_block(
                        link[a, L_CX], link[a, L_CY], crossing, link[a, L_DIR], nx
                    )
                    for r9 in range(rows):
                        prefetch(min(max(start + r9 * nx, 0), ncell - 1), head)
                    if crossing:
                        # a crossing also unlinks it from its cell's list and links it into
                        # the next cell's
                        prefetch(max(link[a, L_PRV], 0), link)
                        prefetch(max(link[a, L_NXT], 0), link)
                        da = link[a, L_DIR]
                        step = (nx if da == Y_PLUS else -nx) if da >= Y_MINUS else 2 * da - 1
                        ca = link[a, L_CY] * nx + link[a, L_CX] + step
                        prefetch(min(max(ca, 0), ncell - 1), head)
                if m > AHEAD_NEAR:
                    a = near_i[m - 1 - AHEAD_NEAR]
                    crossing = kin[a, K_TCROSS] < kin[a, K_TCOLL]
                    start, rows, width = _scan_block(
                        link[a, L_CX], link[a, L_CY], crossing, link[a, L_DIR], nx
                    )
                    for r9 in range(rows):
                        c9 = start + r9 * nx
                        for ck in range(max(c9, 0), min(c9 + width, ncell)):
                            k = head[ck]
                            if k >= 0:
                                prefetch(k, kin, link)
                    jj = link[a, L_PARTNER]
                    if jj >= 0:
                        cc = link[jj, L_CY] * nx + link[jj, L_CX]
                        prefetch(max(cc - nx - 1, 0), head)
                        prefetch(cc - 1 if cc > 0 else 0, head)
                        prefetch(min(cc + nx + 1, ncell - 1), head)
                if m > AHEAD_LAST and prefetching_partner:
                    # the first disk of each cell around its partner
                    a = near_i[m - 1 - AHEAD_LAST]
                    jj = link[a, L_PARTNER]
                    if jj >= 0:
                        cc = link[jj, L_CY] * nx + link[jj, L_CX]
                        for c9 in range(cc - nx - 1, cc + nx + 2, nx):
                            for ck in range(max(c9, 0), min(c9 + 3, ncell)):
                                k = head[ck]
                                if k >= 0:
                                    prefetch(k, kin, link)
            p0 = i
            if kin[i, K_TCROSS] < kin[i, K_TCOLL]:
                # --- cell crossing ----------------------------------------------------------
                counts[C_CROSS] += 1
                cx = link[i, L_CX]
                cy = link[i, L_CY]
                c = cy * nx + cx
                d = link[i, L_DIR]
                if d == X_PLUS:
                    dcx = 1
                    cx += 1
                    if cx == nx:
                        cx = 0
                        kin[i, K_X] -= lx
                elif d == X_MINUS:
                    dcx = -1
                    cx -= 1
                    if cx < 0:
                        cx = nx - 1
                        kin[i, K_X] += lx
                elif d == Y_PLUS:
                    dcy = 1
                    cy += 1
                    if cy == ny:
                        cy = 0
                        kin[i, K_Y] -= ly
                else:
                    dcy = -1
                    cy -= 1
                    if cy < 0:
                        cy = ny - 1
                        kin[i, K_Y] += ly
                if sliding and dcy != 0:
                    # --- sliding rows: into the next row's frame, x less (up) the rows'
                    # offset delta, u less gamma ch (through a y edge the Lees-Edwards image's
                    # frame: the same); its new column, and which end of its window below (up)
                    # or above (down) the move brought a cell into: the first (dcy = +-1) or the
                    # last (+-2), as the new column tells (up cx - m - 1 or cx - m, down cx + m
                    # or cx + m + 1; dcy = 0 for round-off at an edge: a full scan)
                    dti = now - kin[i, K_T]
                    delta = le_m * cw + dv_row * (now - le_t)
                    u0 = kin[i, K_U]
                    u1 = u0 - dcy * dv_row
                    xn = kin[i, K_X] + u0 * dti - dcy * delta
                    xn -= lx * math.floor(xn * inv_lx)
                    kin[i, K_U] = u1
                    kin[i, K_X] = xn - u1 * dti
                    if lees and cy == (0 if dcy > 0 else ny - 1):
                        # through the sliding edge: the lab frame's u changes by -+gamma Ly, the
                        # shearing boundary's momentum and work
                        ul0 = u0 + (v_top if dcy > 0 else -v_top)
                        ul1 = ul0 - dcy * gl
                        acc[A_LE_MOM] += ul1 - ul0
                        acc[A_LE_WORK] += 0.5 * (ul1 * ul1 - ul0 * ul0)
                    new = min(int(xn / cw), nx - 1)
                    k = new - cx + (le_m if dcy > 0 else -le_m)
                    if k < -1:
                        k += nx
                    elif k > 1:
                        k -= nx
                    if dcy > 0:
                        dcy = 1 if k == -1 else (2 if k == 0 else 0)
                    else:
                        dcy = -1 if k == 0 else (-2 if k == 1 else 0)
                    cx = new
                # move i from cell c to its new cell (unlink, then _cell_link written out: a
                # call passing the three arrays costs more than the pointer updates, measured)
                pa = link[i, L_PRV]
                pb = link[i, L_NXT]
                if pa >= 0:
                    link[pa, L_NXT] = pb
                else:
                    head[c] = pb
                if pb >= 0:
                    link[pb, L_PRV] = pa
                c = cy * nx + cx
                h = head[c]
                link[i, L_NXT] = h
                link[i, L_PRV] = -1
                if h >= 0:
                    link[h, L_PRV] = i
                head[c] = i
                link[i, L_CX] = cx
                link[i, L_CY] = cy
                merge = True
            else:
                j = link[i, L_PARTNER]
                if j >= 0 and link[j, L_NCOL] != link[i, L_PNCOL]:
                    # --- stale: the partner has collided since this was predicted -----------
                    counts[C_STALE] += 1
                    new_cross = False
                elif j >= 0:
                    # --- disk-disk collision ------------------------------------------------
                    ti_last = kin[i, K_T]
                    tj_last = kin[j, K_T]
                    ui, vi, wi = kin[i, K_U], kin[i, K_V], kin[i, K_W]
                    uj, vj, wj = kin[j, K_U], kin[j, K_V], kin[j, K_W]
                    if gravity:
                        dti = now - ti_last
                        dtj = now - tj_last
                        xi = drift(kin[i, K_X], ui, hgx, dti)
                        yi = drift(kin[i, K_Y], vi, hgy, dti)
                        kin[j, K_X] = drift(kin[j, K_X], uj, hgx, dtj)
                        kin[j, K_Y] = drift(kin[j, K_Y], vj, hgy, dtj)
                        ui += gx * dti
                        vi += gy * dti
                        uj += gx * dtj
                        vj += gy * dtj
                    else:
                        xi = kin[i, K_X] + ui * (now - ti_last)
                        yi = kin[i, K_Y] + vi * (now - ti_last)
                        kin[j, K_X] += uj * (now - tj_last)
                        kin[j, K_Y] += vj * (now - tj_last)
                    kin[i, K_X] = xi
                    kin[i, K_Y] = yi
                    kin[i, K_T] = now
                    kin[j, K_T] = now
                    rx = kin[j, K_X] - xi
                    ry = kin[j, K_Y] - yi
                    # the image of j next to i across periodic edges
                    if rx > 0.5 * lx:
                        rx -= lx
                    elif rx < -0.5 * lx:
                        rx += lx
                    if periodic_y:
                        if ry > 0.5 * ly:
                            ry -= ly
                        elif ry < -0.5 * ly:
                            ry += ly
                    rows = 0
                    if sliding:
                        # j in the row above (+1) or below (-1; across a y edge the image's):
                        # into i's frame, shifted by the rows' offset and faster by gamma ch
                        rows = link[j, L_CY] - link[i, L_CY]
                        if rows > 1:
                            rows -= ny
                        elif rows < -1:
                            rows += ny
                        if rows != 0:
                            rx = kin[j, K_X] - xi + rows * (le_m * cw + dv_row * (now - le_t))
                            rx -= lx * math.floor(rx * inv_lx + 0.5)
                            uj += rows * dv_row
                    dist = math.sqrt(rx * rx + ry * ry)
                    if dist < 2.0 * r - overlap_tol:
                        return ERR_OVERLAP, now
                    contact_err = abs(dist - 2.0 * r)
                    if contact_err > acc[A_CONTACT_ERR]:
                        acc[A_CONTACT_ERR] = contact_err
                    nxu = rx / dist
                    nyu = ry / dist
                    e_eff = e
                    b_eff = b
                    if tc_model > 0.0 and (now - ti_last < tc_model or now - tj_last < tc_model):
                        # TC model (Luding & McNamara 1998): a disk that collided less than tc
                        # ago is in a collapsing cluster; this collision dissipates nothing
                        e_eff = 1.0
                        b_eff = -1.0
                        counts[C_TC] += 1
                    ui, vi, wi, uj, vj, wj, p_n, p_t, g_n, g_t = collide_pair(
                        ui, vi, wi, uj, vj, wj, nxu, nyu, r, e_eff, b_eff, mu, beta
                    )
                    acc[A_DISS] -= (
                        p_n * g_n + p_n * p_n + p_t * g_t + p_t * p_t * (1.0 + beta) / beta
                    )
                    kin[i, K_U] = ui
                    kin[i, K_V] = vi
                    kin[i, K_W] = wi
                    if rows != 0:
                        if lees and link[j, L_CY] - link[i, L_CY] == -rows * (ny - 1):
                            # across the sliding edge: the energy the pair gains in the lab
                            # frame beyond the image's is work of the shearing boundary
                            acc[A_LE_WORK] -= rows * gl * (uj - rows * dv_row - kin[j, K_U])
                        uj -= rows * dv_row  # back to j's own frame
                    kin[j, K_U] = uj
                    kin[j, K_V] = vj
                    kin[j, K_W] = wj
                    link[i, L_NCOL] += 1
                    link[j, L_NCOL] += 1
                    counts[C_PAIR] += 1
                    done += 2
                    # impulse on i and the collisional virial (r_i - r_j) J_i
                    jx = p_n * nxu - p_t * nyu
                    jy = p_n * nyu + p_t * nxu
                    acc[A_VIR_XX] -= rx * jx
                    acc[A_VIR_XY] -= rx * jy
                    acc[A_VIR_YX] -= ry * jx
                    acc[A_VIR_YY] -= ry * jy
                    if nstrip > 0:
                        yhi = yhi0 + v_wall * (now - t_wall)
                        _strip_virial(strip_vir, nstrip, ylo, yhi, yi, ry, rx, jx, jy)
                        if periodic_y:
                            # the part of the line of centres beyond an edge falls in the
                            # strips at the other side
                            if min(yi, yi + ry) < ylo:
                                _strip_virial(strip_vir, nstrip, ylo, yhi, yi + (yhi - ylo), ry,
                                              rx, jx, jy)  # fmt: skip
                            if max(yi, yi + ry) > yhi:
                                _strip_virial(strip_vir, nstrip, ylo, yhi, yi - (yhi - ylo), ry,
                                              rx, jx, jy)  # fmt: skip
                    if nangle > 0:
                        ymid = yi + 0.5 * ry
                        if bulk_lo <= ymid <= bulk_hi:
                            th = math.atan2(ry, rx)
                            if th > 0.5 * math.pi:
                                th -= math.pi
                            elif th <= -0.5 * math.pi:
                                th += math.pi
                            kb = int((th + 0.5 * math.pi) / math.pi * nangle)
                            kb = min(max(kb, 0), nangle - 1)
                            angle_hist[kb] += 1
                            counts[C_ANGLE] += 1
                    p1 = j
                elif chute and j <= FIXED_BASE:
                    # --- collision with a fixed disk (infinite mass, at rest) ---------------
                    k = FIXED_BASE - j
                    ui, vi, wi = kin[i, K_U], kin[i, K_V], kin[i, K_W]
                    ti_last = kin[i, K_T]
                    dti = now - ti_last
                    xi = drift(kin[i, K_X], ui, hgx, dti)
                    yi = drift(kin[i, K_Y], vi, hgy, dti)
                    ui += gx * dti
                    vi += gy * dti
                    kin[i, K_X] = xi
                    kin[i, K_Y] = yi
                    kin[i, K_T] = now
                    # from the disk's centre to the fixed disk's nearest image: n points to
                    # the contact point, as for a wall
                    rx = fixed_xy[k, 0] - xi
                    ry = fixed_xy[k, 1] - yi
                    if rx > 0.5 * lx:
                        rx -= lx
                    elif rx < -0.5 * lx:
                        rx += lx
                    if periodic_y:
                        if ry > 0.5 * ly:
                            ry -= ly
                        elif ry < -0.5 * ly:
                            ry += ly
                    dist = math.sqrt(rx * rx + ry * ry)
                    if dist < 2.0 * r - overlap_tol:
                        return ERR_OVERLAP, now
                    contact_err = abs(dist - 2.0 * r)
                    if contact_err > acc[A_CONTACT_ERR]:
                        acc[A_CONTACT_ERR] = contact_err
                    nxu = rx / dist
                    nyu = ry / dist
                    e0 = ui * ui + vi * vi + beta * r * r * wi * wi
                    guarded = tc_model > 0.0 and now - ti_last < tc_model
                    if guarded:
                        # the TC guard, as for pairs: elastic and smooth
                        counts[C_TC] += 1
                        un, vn, wn, p_n, p_t = collide_wall_rough(
                            ui, vi, wi, nxu, nyu, 0.0, 0.0, r, 1.0, -1.0, mu_w, beta
                        )
                    elif wall_type == 2:
                        un, vn, wn, p_n, p_t = collide_wall_noslip(
                            ui, vi, wi, nxu, nyu, 0.0, 0.0, e_f
                        )
                    else:
                        un, vn, wn, p_n, p_t = collide_wall_rough(
                            ui, vi, wi, nxu, nyu, 0.0, 0.0, r, e_f, b_w, mu_w, beta
                        )
                    g_in = gx * nxu + gy * nyu
                    if p_n == 0.0 and g_in > 0.0 and tc_model > 0.0:
                        # a lasting contact: in contact, not approaching (to round-off), and
                        # pressed in by gravity, the disk would meet the fixed disk again at
                        # once, and again, without time advancing; it leaves instead at the
                        # normal speed gravity gives it over tc (the TC guard's time scale),
                        # its tangential motion kept
                        g_n = un * nxu + vn * nyu
                        p_n = -g_n - g_in * tc_model
                        un += p_n * nxu
                        vn += p_n * nyu
                        if not guarded:
                            counts[C_TC] += 1  # the guard's use, counted once a collision
                    # impulse on the disk P_n n + P_t t, t = (-n_y, n_x); the floor takes -J
                    jx = p_n * nxu - p_t * nyu
                    jy = p_n * nyu + p_t * nxu
                    acc[A_LO_X] -= jx
                    acc[A_LO_Y] -= jy
                    if nstrip > 0:
                        # the floor's contacts carry stress too: along the line of centres
                        yhi = yhi0 + v_wall * (now - t_wall)
                        _strip_virial(strip_vir, nstrip, ylo, yhi, yi, ry, rx, jx, jy)
                    counts[C_FIXED] += 1
                    kin[i, K_U] = un
                    kin[i, K_V] = vn
                    kin[i, K_W] = wn
                    acc[A_WALL_WORK] += 0.5 * (un * un + vn * vn + beta * r * r * wn * wn - e0)
                    link[i, L_NCOL] += 1
                    done += 1
                else:
                    # --- wall collision -----------------------------------------------------
                    ui, vi, wi = kin[i, K_U], kin[i, K_V], kin[i, K_W]
                    ti_last = kin[i, K_T]
                    dti = now - ti_last
                    if gravity:
                        kin[i, K_X] = drift(kin[i, K_X], ui, hgx, dti)
                        yi = drift(kin[i, K_Y], vi, hgy, dti)
                        ui += gx * dti
                        vi += gy * dti
                    else:
                        kin[i, K_X] += ui * dti
                        yi = kin[i, K_Y] + vi * dti
                    kin[i, K_Y] = yi
                    kin[i, K_T] = now
                    # sliding rows: the collision in the lab frame (the walls' velocities are
                    # the lab's, and so are the wall's work and impulse), the disk's u then
                    # back into its row's frame
                    v_frame = 0.0
                    if sliding:
                        v_frame = v_row0 + link[i, L_CY] * dv_row
                        ui += v_frame
                    if j == WALL_LO:
                        nyw = -1.0
                        uw = 0.0
                        gap_w = yi - r - ylo
                    else:
                        nyw = 1.0
                        uw = u_wall
                        gap_w = yhi0 + v_wall * (now - t_wall) - r - yi
                    if gap_w < -overlap_tol:
                        return ERR_ESCAPE, now
                    if abs(gap_w) > acc[A_CONTACT_ERR]:
                        acc[A_CONTACT_ERR] = abs(gap_w)
                    e0 = ui * ui + vi * vi + beta * r * r * wi * wi
                    vw = 0.0 if j == WALL_LO else v_wall
                    if tc_model > 0.0 and now - ti_last < tc_model:
                        # the TC guard, as for pairs: elastic and smooth in the wall's frame
                        counts[C_TC] += 1
                        un, vn, wn, p_n, p_t = collide_wall_rough(
                            ui, vi, wi, 0.0, nyw, uw, vw, r, 1.0, -1.0, mu_w, beta
                        )
                    elif wall_type == 1:
                        un, vn, wn, p_n, p_t = collide_wall_rough(
                            ui, vi, wi, 0.0, nyw, uw, vw, r, e_w, b_w, mu_w, beta
                        )
                    else:
                        un, vn, wn, p_n, p_t = collide_wall_noslip(
                            ui, vi, wi, 0.0, nyw, uw, vw, e_w
                        )
                    # impulse on the disk: P_n n + P_t t, n = (0, nyw), t = (-nyw, 0)
                    jx = -p_t * nyw
                    jy = p_n * nyw
                    if j == WALL_LO:
                        acc[A_LO_X] -= jx
                        acc[A_LO_Y] -= jy
                        counts[C_WALL_LO] += 1
                        if nstrip > 0 and open_top:
                            # under a free surface the floor's contacts are part of the stress
                            # profile: the line from the centre to the contact point
                            _strip_virial(strip_vir, nstrip, ylo, yhi0, yi, -r, 0.0, jx, jy)
                    else:
                        acc[A_HI_X] -= jx
                        acc[A_HI_Y] -= jy
                        counts[C_WALL_HI] += 1
                    kin[i, K_U] = un - v_frame if sliding else un
                    kin[i, K_V] = vn
                    kin[i, K_W] = wn
                    acc[A_WALL_WORK] += 0.5 * (un * un + vn * vn + beta * r * r * wn * wn - e0)
                    link[i, L_NCOL] += 1
                    done += 1

        # --- re-prediction of p0 (and p1) ---------------------------------------------------
        for m in range(2):
            p = p0 if m == 0 else p1
            if p < 0:
                break
            tp = kin[p, K_T]
            up = kin[p, K_U]
            vp = kin[p, K_V]
            if gravity:
                # p's position and velocity now
                xp = drift(kin[p, K_X], up, hgx, now - tp)
                yp = drift(kin[p, K_Y], vp, hgy, now - tp)
                upn = up + gx * (now - tp)
                vpn = vp + gy * (now - tp)
            else:
                xp = kin[p, K_X] + up * (now - tp)
                yp = kin[p, K_Y] + vp * (now - tp)
                upn = up
                vpn = vp
            cx = link[p, L_CX]
            cy = link[p, L_CY]
            best = math.inf
            who = NO_PARTNER
            if dcx == 0 and dcy == 0:
                jlo, jhi, ilo, ihi = -1, 1, -1, 1
            elif dcx != 0:
                jlo, jhi, ilo, ihi = -1, 1, dcx, dcx
            else:
                jlo, jhi, ilo, ihi = dcy, dcy, -1, 1
            if sliding:
                # --- sliding rows: its own row's columns cx - h .. cx + h (h = LE_REACH)
                # and, in the rows above and below, the window of the 2 h + 2 cells whose extent
                # overlaps those: cx - h - 1 - m .. cx + h - m above, cx - h + m .. cx + h + 1 + m
                # below (the rows are not aligned); each neighbour row in p's frame, shifted by
                # +-delta and faster by +-gamma ch (across a y edge the Lees-Edwards images: the
                # same, and +-Ly in y). Scanned: all of it (dcx = dcy = 0); after an x crossing
                # the column that came next to it and the cell at that end of each window;
                # after a crossing up into this row (dcy = 1, 2) the whole window above and the
                # first (1) or last (2) cell of the one below, the one the move brought in (down:
                # dcy = -1, -2). (The fixed grid's loop below is then skipped.)
                delta = le_m * cw + dv_row * (now - le_t)
                last = 2 * reach + 1
                s0, s1, a0, a1, b0, b1 = -reach, reach, 0, last, 0, last  # own, above, below
                if dcx != 0:
                    s0 = s1 = reach * dcx
                    a0 = a1 = b0 = b1 = 0 if dcx < 0 else last
                elif dcy > 0:
                    s0, s1 = 0, -1
                    b0 = b1 = 0 if dcy == 1 else last
                elif dcy < 0:
                    s0, s1 = 0, -1
                    a0 = a1 = 0 if dcy == -1 else last
                for side in range(-1, 2):
                    ccy = cy + side
                    sx0 = 0.0
                    su = 0.0
                    sy = 0.0
                    if side == 0:
                        kx, cells = cx + s0, s1 - s0 + 1
                    elif side > 0:
                        kx, cells = cx - reach - 1 - le_m + a0, a1 - a0 + 1
                        sx0, su = delta, dv_row
                        if ccy == ny:
                            if not periodic_y:
                                continue  # a wall: no row above
                            ccy, sy = 0, ly
                    else:
                        kx, cells = cx - reach + le_m + b0, b1 - b0 + 1
                        sx0, su = -delta, -dv_row
                        if ccy < 0:
                            if not periodic_y:
                                continue  # a wall: no row below
                            ccy, sy = ny - 1, -ly
                    # the first cell's column and period (no division)
                    period = 0
                    while kx < 0:
                        kx += nx
                        period -= 1
                    while kx >= nx:
                        kx -= nx
                        period += 1
                    sx_first = period * lx + sx0
                    for a in range(cells):
                        ccx = kx + a
                        sx = sx_first
                        if ccx >= nx:
                            ccx -= nx
                            sx += lx
                        k = head[ccy * nx + ccx]
                        while k >= 0:
                            # p itself moves with p: never predicted
                            dtk = now - kin[k, K_T]
                            tk = now + pair_contact_time(
                                kin[k, K_X] + kin[k, K_U] * dtk + sx - xp,
                                kin[k, K_Y] + kin[k, K_V] * dtk + sy - yp,
                                kin[k, K_U] + su - up,
                                kin[k, K_V] - vp,
                                sigma2,
                            )
                            if tk < best:
                                best = tk
                                who = k
                            k = link[k, L_NXT]
                jhi = jlo - 1
            for jy in range(jlo, jhi + 1):
                ccy = cy + jy
                sy = 0.0
                if ccy < 0:
                    if not periodic_y:
                        continue
                    ccy += ny
                    sy = -ly
                elif ccy >= ny:
                    if not periodic_y:
                        continue
                    ccy -= ny
                    sy = ly
                for jx in range(ilo, ihi + 1):
                    ccx = cx + jx
                    sx = 0.0
                    if ccx < 0:
                        ccx += nx
                        sx = -lx
                    elif ccx >= nx:
                        ccx -= nx
                        sx = lx
                    k = head[ccy * nx + ccx]
                    if gravity:
                        # both disks brought to now with gravity; their relative motion is
                        # then a straight line (they fall alike)
                        while k >= 0:
                            dtk = now - kin[k, K_T]
                            tk = now + pair_contact_time(
                                drift(kin[k, K_X], kin[k, K_U], hgx, dtk) + sx - xp,
                                drift(kin[k, K_Y], kin[k, K_V], hgy, dtk) + sy - yp,
                                kin[k, K_U] + gx * dtk - upn,
                                kin[k, K_V] + gy * dtk - vpn,
                                sigma2,
                            )
                            if tk < best:
                                best = tk
                                who = k
                            k = link[k, L_NXT]
                    while k >= 0:
                        # p itself (or its periodic image) moves with p: never predicted
                        dtk = now - kin[k, K_T]
                        tk = now + pair_contact_time(
                            kin[k, K_X] + kin[k, K_U] * dtk + sx - xp,
                            kin[k, K_Y] + kin[k, K_V] * dtk + sy - yp,
                            kin[k, K_U] - up,
                            kin[k, K_V] - vp,
                            sigma2,
                        )
                        if tk < best:
                            best = tk
                            who = k
                        k = link[k, L_NXT]
            if not periodic_y:
                # (wall_contact_time_accel is wall_contact_time itself when gy = 0)
                if cy * ch <= ylo + r:
                    tk = now + wall_contact_time_accel(yp - r - ylo, -vpn, -gy)
                    if tk < best:
                        best = tk
                        who = WALL_LO
                if (cy + 1) * ch >= y_reach - r and not open_top:
                    yhi = yhi0 + v_wall * (now - t_wall)
                    tk = now + wall_contact_time_accel(yhi - r - yp, vpn - v_wall, gy)
                    if tk < best:
                        best = tk
                        who = WALL_HI
            if n_fixed > 0 and cy + 1 >= frow_lo and cy - 1 <= frow_hi:
                # fixed disks of the same block; no contact later than the earliest event
                # found is needed (p is scanned afresh at its next collision)
                horizon = min(best, kin[p, K_TCOLL]) if merge else best
                for jy in range(jlo, jhi + 1):
                    ccy = cy + jy
                    sy = 0.0
                    if ccy < 0:
                        if not periodic_y:
                            continue
                        ccy += ny
                        sy = -ly
                    elif ccy >= ny:
                        if not periodic_y:
                            continue
                        ccy -= ny
                        sy = ly
                    for jx in range(ilo, ihi + 1):
                        ccx = cx + jx
                        sx = 0.0
                        if ccx < 0:
                            ccx += nx
                            sx = -lx
                        elif ccx >= nx:
                            ccx -= nx
                            sx = lx
                        cf = ccy * nx + ccx
                        for q9 in range(fixed_start[cf], fixed_start[cf + 1]):
                            k = fixed_index[q9]
                            tk = now + fixed_contact_time(
                                xp - fixed_xy[k, 0] - sx, yp - fixed_xy[k, 1] - sy, upn, vpn,
                                hgx, hgy, sigma2, horizon - now,
                            )  # fmt: skip
                            if tk < best:
                                best = tk
                                who = FIXED_BASE - k
                                horizon = min(horizon, best)
            if not merge or best < kin[p, K_TCOLL]:
                kin[p, K_TCOLL] = best
                link[p, L_PARTNER] = who
                link[p, L_PNCOL] = link[who, L_NCOL] if who >= 0 else 0
            if new_cross and gravity:
                # next cell crossing: along an axis with gravity the exact first root of the
                # parabola over the cell's edges, from p's state now (cell_exit_time);
                # along one without, the straight line from the stored state, as below
                if gx != 0.0:
                    tx, hi_side = cell_exit_time(xp, upn, gx, cx * cw, (cx + 1) * cw, True, True)
                    tx = _later(now, tx)
                    dx = X_PLUS if hi_side else X_MINUS
                else:
                    # (the grid is at rest under gravity: Simulation refuses a moving one)
                    edge_x = (cx + 1) * cw if up > 0.0 else cx * cw
                    tx = tp + (edge_x - kin[p, K_X]) / up if up != 0.0 else math.inf
                    dx = X_PLUS if up > 0.0 else X_MINUS
                lo_open = periodic_y or cy > 0
                hi_open = periodic_y or cy + 1 < ny  # the top row is open-ended
                if gy != 0.0:
                    ty, hi_side = cell_exit_time(
                        yp, vpn, gy, cy * ch, (cy + 1) * ch, lo_open, hi_open
                    )
                    ty = _later(now, ty)
                    dy = Y_PLUS if hi_side else Y_MINUS
                else:
                    up_y = vp > 0.0
                    edge_y = (cy + 1) * ch if up_y else cy * ch
                    open_y = hi_open if up_y else lo_open
                    ty = tp + (edge_y - kin[p, K_Y]) / vp if vp != 0.0 and open_y else math.inf
                    dy = Y_PLUS if up_y else Y_MINUS
                if ty < tx:
                    tx = ty
                    dx = dy
                if tx == math.inf:
                    dx = -1
                kin[p, K_TCROSS] = max(tx, now)
                link[p, L_DIR] = dx
            elif new_cross:
                # next cell crossing, from the stored (lazy) position: a disk's cell changes
                # only by crossing events, so round-off can never lose it
                # (selects rather than branches: the signs of u and v are coin flips)
                # in x against the grid, which moves at v_grid: its column's edge, at
                # edge_x + v_grid (t - t_grid), is met at t = tp + (edge_x + v_grid (tp -
                # t_grid) - x) / (u - v_grid) (for v_grid = 0 the grid at rest, bit for bit)
                ug = up - v_grid
                edge_x = (cx + 1) * cw if ug > 0.0 else cx * cw
                tx = (tp + (edge_x + v_grid * (tp - t_grid) - kin[p, K_X]) / ug if ug != 0.0
                      else math.inf)  # fmt: skip
                dx = X_PLUS if ug > 0.0 else X_MINUS
                up_y = vp > 0.0
                edge_y = (cy + 1) * ch if up_y else cy * ch
                open_y = periodic_y or (cy + 1 < ny if up_y else cy > 0)  # no crossing a wall
                ty = tp + (edge_y - kin[p, K_Y]) / vp if vp != 0.0 and open_y else math.inf
                if ty < tx:
                    tx = ty
                    dx = Y_PLUS if up_y else Y_MINUS
                if tx == math.inf:
                    dx = -1
                kin[p, K_TCROSS] = max(tx, now)
                link[p, L_DIR] = dx
            # file the earlier of the two slots in the calendar (calendar.queue_push's
            # common case written out: into the inbox, when not in the current bucket)
            key = min(kin[p, K_TCOLL], kin[p, K_TCROSS])
            mb = qi[QI_INBOX]
            z = key / qf[QF_WIDTH]
            if qi[QI_CUR] + 1 <= z < math.inf and mb < inbox and qi[QI_DEFER] == 0:
                in_t[mb] = key
                in_i[mb] = p
                qi[QI_INBOX] = mb + 1
            elif chute and z < qi[QI_CUR] + 1 and qi[QI_NEAR] < near_cap and qi[QI_DEFER] == 0:
                # into the current bucket: one insertion step of the near list's sort by
                # decreasing (time, disk), as calendar._near_insert does (the same order).
                # Common where disks chatter on a floor or in a bed at rest: two thirds of the
                # events of a dense inelastic bed, against 1 % in the box; written out, +40 %
                # events/s in such a bed and +24 % in a chute on a bumpy floor (measured)
                mn = qi[QI_NEAR]
                while mn > 0 and (near_t[mn - 1] < key or (near_t[mn - 1] == key
                                                           and near_i[mn - 1] < p)):  # fmt: skip
                    near_t[mn] = near_t[mn - 1]
                    near_i[mn] = near_i[mn - 1]
                    mn -= 1
                near_t[mn] = key
                near_i[mn] = p
                qi[QI_NEAR] += 1
                # counted with the bucket's own entries when the width is judged: where most
                # events are born in the bucket they are processed in (a chattering bed), the
                # drained entries alone judged the buckets nearly empty and widened them until
                # 300 entries stood in the near list and an insertion moved 70 of them (N = 10^3)
                qi[QI_LAP] += 1
            else:
                queue_push(q, p, key, now, kin)


@njit
def _strip_virial(strip_vir, nstrip, ylo, yhi, yi, ry, rx, jx, jy):
    """Share a collision's virial ``(r_i - r_j) J`` among the strips crossed by the segment
    joining the two centres, in proportion to the length of segment in each strip (the
    Irving-Kirkwood line of centres, projected on y)."""
    h = (yhi - ylo) / nstrip
    ya = yi - ylo
    yb = yi + ry - ylo
    lo = min(ya, yb)
    hi = max(ya, yb)
    span = hi - lo
    vxx = -rx * jx
    vxy = -rx * jy
    vyx = -ry * jx
    vyy = -ry * jy
    if span <= 1e-12 * h:
        k = int(lo / h)
        if 0 <= k < nstrip:
            strip_vir[k, 0] += vxx
            strip_vir[k, 1] += vxy
            strip_vir[k, 2] += vyx
            strip_vir[k, 3] += vyy
        return
    k0 = max(int(math.floor(lo / h)), 0)
    k1 = min(int(math.floor(hi / h)), nstrip - 1)
    for k in range(k0, k1 + 1):
        a = max(lo, k * h)
        bb = min(hi, (k + 1) * h)
        if bb > a:
            f = (bb - a) / span
            strip_vir[k, 0] += f * vxx
            strip_vir[k, 1] += f * vxy
            strip_vir[k, 2] += f * vyx
            strip_vir[k, 3] += f * vyy


@njit
def synchronized(state, now, lx, ly, periodic_y, gx=0.0, gy=0.0):
    """Positions of all disks at time ``now`` (wrapped into the cell), without touching the
    state; ``(gx, gy)`` is the gravity they fall in."""
    kin = state[S_KIN]
    n = kin.shape[0]
    xs = np.empty(n)
    ys = np.empty(n)
    for i in range(n):
        dti = now - kin[i, K_T]
        xx = drift(kin[i, K_X], kin[i, K_U], 0.5 * gx, dti)
        yy = drift(kin[i, K_Y], kin[i, K_V], 0.5 * gy, dti)
        xx -= lx * math.floor(xx / lx)
        if periodic_y:
            yy -= ly * math.floor(yy / ly)
        xs[i] = xx
        ys[i] = yy
    return xs, ys


@njit
def synchronized_velocities(state, now, gx, gy):
    """Velocities of all disks at time ``now`` under gravity ``(gx, gy)`` (their stored
    velocities are those at their own times), without touching the state."""
    kin = state[S_KIN]
    n = kin.shape[0]
    us = np.empty(n)
    vs = np.empty(n)
    for i in range(n):
        dti = now - kin[i, K_T]
        us[i] = kin[i, K_U] + gx * dti
        vs[i] = kin[i, K_V] + gy * dti
    return us, vs


@njit
def _grid_period(kin, now, prm):
    """The moving grid has moved a period at ``now``: the disks' stored x move back by one
    (so that they stay within a period of the grid's origin and keep their precision), and the
    grid's reference time becomes ``now``. Returns when it will next have moved a period."""
    lx = prm[P_LX]
    step = lx if prm[P_VGRID] > 0.0 else -lx
    for k in range(kin.shape[0]):
        kin[k, K_X] -= step
    prm[P_TGRID] = now
    return now + lx / abs(prm[P_VGRID])


@njit
def upper_wall_position(prm, now):
    """Where the upper wall is at time ``now``."""
    return prm[P_YHI] + prm[P_VWALL] * (now - prm[P_TWALL])


@njit
def set_upper_wall_motion(state, now, velocity, y_reach, prm, iprm):
    """From time ``now`` the upper wall moves at ``velocity`` in y (the normal-stress
    control), never below ``y_reach`` before the event loop next returns (the caller stops the
    loop in time). Returns the disks whose events must be re-predicted (pass them to
    :func:`run_events` as ``todo``): those in rows the wall could reach, before or now."""
    link = state[S_LINK]
    n = link.shape[0]
    ch = prm[P_CH]
    r = prm[P_R]
    y_now = prm[P_YHI] + prm[P_VWALL] * (now - prm[P_TWALL])
    reach = min(prm[P_YREACH], y_reach, y_now) - r
    prm[P_YHI] = y_now
    prm[P_TWALL] = now
    prm[P_VWALL] = velocity
    prm[P_YREACH] = min(y_reach, y_now)
    count = 0
    for i in range(n):
        if (link[i, L_CY] + 1) * ch >= reach:
            count += 1
    todo = np.empty(count, dtype=np.int64)
    count = 0
    for i in range(n):
        if (link[i, L_CY] + 1) * ch >= reach:
            todo[count] = i
            count += 1
    return todo


# --- shear: Lees-Edwards images and cell rows that slide with the flow ----------------------


@njit
def shear_delta(prm, now):
    """How far each row of cells has slid past the row below at ``now`` (``delta``; the top
    row past the image of the bottom row alike): ``m cw + gamma ch (now - t_ref)``, in
    [m cw, (m + 1) cw) between image shifts."""
    return prm[P_LE_CELL] * prm[P_CW] + prm[P_SHEAR] * prm[P_CH] * (now - prm[P_LE_T])


@njit
def row_offset(prm, iprm, row, now):
    """Where the frame of cell row ``row`` begins in x at ``now``, in [0, Lx): on sliding
    rows a disk's stored x and u are relative to its row's frame, which moves at
    :func:`row_velocity`; lab x = x + row_offset, lab u = u + that velocity."""
    lx = prm[P_LX]
    d = prm[P_LE_ROW0] + row_velocity(prm, iprm, 0) * (now - prm[P_LE_T])
    d += row * shear_delta(prm, now)
    return d - lx * math.floor(d / lx)


@njit
def lab_records(state, now, prm, iprm, out):
    """The disks' records in the lab frame at ``now`` into ``out`` (N, ``K_SIZE``), what the
    compiled measurements read on sliding rows: each centre at ``now`` (x from the row's frame,
    wrapped into [0, Lx), as :meth:`Simulation.positions` gives it), u with the row's velocity,
    stored at ``t = now``; v, w and the event slots as the engine's. Returns ``out``."""
    kin, link = state[S_KIN], state[S_LINK]
    lx = prm[P_LX]
    # the rows' frames now (row_offset and row_velocity, row by row from the bottom one)
    base = prm[P_LE_ROW0] + row_velocity(prm, iprm, 0) * (now - prm[P_LE_T])
    delta = shear_delta(prm, now)
    for i in range(kin.shape[0]):
        row = link[i, L_CY]
        d = base + row * delta
        start = d - lx * math.floor(d / lx)
        dt = now - kin[i, K_T]
        x = kin[i, K_X] + kin[i, K_U] * dt + start
        y = kin[i, K_Y] + kin[i, K_V] * dt
        if iprm[IP_PERIODIC_Y] == 1:
            # a centre rounded across a y edge is its image's, shifted by the offset in x
            ky = math.floor(y / prm[P_LY])
            y -= ky * prm[P_LY]
            x -= ky * image_offset(prm, iprm, now)
        out[i, K_X] = x - lx * math.floor(x / lx)
        out[i, K_Y] = y
        out[i, K_U] = kin[i, K_U] + row_velocity(prm, iprm, row)
        out[i, K_V] = kin[i, K_V]
        out[i, K_W] = kin[i, K_W]
        out[i, K_T] = now
        out[i, K_TCOLL] = kin[i, K_TCOLL]
        out[i, K_TCROSS] = kin[i, K_TCROSS]
    return out


@njit
def row_velocity(prm, iprm, row):
    """The x velocity of cell row ``row``'s frame on sliding rows: the streaming velocity of
    the row's centre, under shear ``gamma (y_row - Ly / 2)`` (the box's middle at rest),
    between walls ``gamma y_row`` (the grid's bottom at rest, as the lower wall is)."""
    ch = prm[P_CH]
    y_row = (row + 0.5) * ch
    if iprm[IP_PERIODIC_Y] == 1:
        y_row -= 0.5 * prm[P_LY]
    return prm[P_SHEAR] * y_row


@njit
def image_offset(prm, iprm, now):
    """The Lees-Edwards offset in [0, Lx): how far the image of the box above is shifted in x
    now (``gamma Ly t`` modulo Lx; the top row then slides past the bottom row's image by
    ``delta``, as every row past the one below)."""
    lx = prm[P_LX]
    off = iprm[IP_NY] * shear_delta(prm, now)
    return off - lx * math.floor(off / lx)


@njit
def _next_shift(prm):
    """When the rows have next slid a cell width further (the next image shift); ``inf``
    without shear. One formula for the loop and the shift itself, so that a run cut into
    chunks or restarted from a saved state shifts at the same instants, bit for bit."""
    if prm[P_SHEAR] <= 0.0:
        return math.inf
    return prm[P_LE_T] + prm[P_CW] / (prm[P_SHEAR] * prm[P_CH])


@njit
def _image_shift(state, now, prm, iprm, counts):
    """The image shift at ``now``: the rows have slid a cell width further past each other
    (and the top row past the bottom row's image), so ``m`` moves on and the references are
    re-set at ``now`` (``delta`` then starts from a multiple of the cell width and never
    loses precision). Every disk then scans the cell that entered its window above (the first
    of it, see :func:`run_events`), merging what it finds into its collision slot like a
    crossing's one-sided scan: a disk of that cell has just had the disk's cell enter its
    window below, and one of the two predicting the pair is enough. One call a shift, the
    disks' scans written out in it. Returns the time of the next shift."""
    kin, link, head = state[S_KIN], state[S_LINK], state[S_HEAD]
    q = state[S_QUEUE:]
    in_t, in_i, qi, qf = q[7], q[8], q[9], q[10]
    nx = iprm[IP_NX]
    ny = iprm[IP_NY]
    lx = prm[P_LX]
    ly = prm[P_LY]
    cw = prm[P_CW]
    dv_row = prm[P_SHEAR] * prm[P_CH]
    sigma2 = 4.0 * prm[P_R] * prm[P_R]
    d0 = prm[P_LE_ROW0] + row_velocity(prm, iprm, 0) * (now - prm[P_LE_T])
    m = (int(prm[P_LE_CELL]) + 1) % nx
    prm[P_LE_ROW0] = d0 - lx * math.floor(d0 / lx)
    prm[P_LE_CELL] = m
    prm[P_LE_T] = now
    counts[C_SHIFT] += 1
    delta = m * cw
    # (between walls the top row has no row above it)
    for cy in range(ny if iprm[IP_PERIODIC_Y] == 1 else ny - 1):
        for cx in range(nx):
            p = head[cy * nx + cx]
            while p >= 0:
                tp = kin[p, K_T]
                up = kin[p, K_U]
                vp = kin[p, K_V]
                xp = kin[p, K_X] + up * (now - tp)
                yp = kin[p, K_Y] + vp * (now - tp)
                best = kin[p, K_TCOLL]
                who = NO_PARTNER
                kx = cx - LE_REACH - 1 - m
                ccy, sy = (cy + 1, 0.0) if cy + 1 < ny else (0, ly)
                sx = delta
                while kx < 0:
                    kx += nx
                    sx -= lx
                while kx >= nx:
                    kx -= nx
                    sx += lx
                k = head[ccy * nx + kx]
                while k >= 0:
                    dtk = now - kin[k, K_T]
                    tk = now + pair_contact_time(
                        kin[k, K_X] + kin[k, K_U] * dtk + sx - xp,
                        kin[k, K_Y] + kin[k, K_V] * dtk + sy - yp,
                        kin[k, K_U] + dv_row - up,
                        kin[k, K_V] - vp,
                        sigma2,
                    )
                    if tk < best:
                        best = tk
                        who = k
                    k = link[k, L_NXT]
                if who >= 0:
                    key = min(best, kin[p, K_TCROSS])
                    earlier = key < min(kin[p, K_TCOLL], kin[p, K_TCROSS])
                    kin[p, K_TCOLL] = best
                    link[p, L_PARTNER] = who
                    link[p, L_PNCOL] = link[who, L_NCOL]
                    if earlier:
                        # calendar.queue_push's common case written out, as in the loop
                        mb = qi[QI_INBOX]
                        z = key / qf[QF_WIDTH]
                        if (
                            qi[QI_CUR] + 1 <= z < math.inf
                            and mb < in_t.shape[0]
                            and not qi[QI_DEFER]
                        ):
                            in_t[mb] = key
                            in_i[mb] = p
                            qi[QI_INBOX] = mb + 1
                        else:
                            queue_push(q, p, key, now, kin)
                p = link[p, L_NXT]
    return _next_shift(prm)


@njit
def _change_rows(kin, i, now, rows, row, prm, iprm, acc):
    """Move disk ``i``'s x and u (lazily stored, in the frame of cell row ``row``) into the
    frame ``rows`` rows up (down for ``rows < 0``): x less ``rows delta``, u less
    ``rows gamma ch``; its y is moved into the box, and each pass through the sliding edge
    counts as the boundary's momentum and work in the lab frame (the event loop does the
    same for one row at a time)."""
    if rows == 0:
        return
    ny = iprm[IP_NY]
    lx = prm[P_LX]
    ly = prm[P_LY]
    gamma = prm[P_SHEAR]
    ch = prm[P_CH]
    dt = now - kin[i, K_T]
    u0 = kin[i, K_U]
    u1 = u0 - rows * gamma * ch
    xn = kin[i, K_X] + u0 * dt - rows * shear_delta(prm, now)
    xn -= lx * math.floor(xn / lx)
    kin[i, K_U] = u1
    kin[i, K_X] = xn - u1 * dt
    target = row + rows
    wraps = int(math.floor(target / ny))
    if wraps != 0:
        kin[i, K_Y] -= wraps * ly
        ul0 = u0 + gamma * ((row + 0.5) * ch - 0.5 * ly)
        ul1 = u1 + gamma * ((target - wraps * ny + 0.5) * ch - 0.5 * ly)
        acc[A_LE_MOM] += ul1 - ul0
        acc[A_LE_WORK] += 0.5 * (ul1 * ul1 - ul0 * ul0)
