"""Event prediction: when two disks touch, when a disk reaches a wall, a cell edge or a fixed
disk.

Between events every disk moves on a straight line, or on a parabola under uniform gravity
``g``. Two disks fall alike, so the relative motion of a pair stays a straight line and the
contact time of a pair is the smaller root of ``|r + v dt|^2 = sigma^2`` with ``r`` and ``v``
the separation and relative velocity (j minus i) and ``sigma = 2R``. A wall or a cell edge
against a falling disk is a quadratic (:func:`wall_contact_time_accel`,
:func:`cell_exit_time`); a fixed disk against a falling one a quartic
(:func:`fixed_contact_time`).

Finite precision (Bannerman, Strobl, Formella & Poeschel 2014, "Stable algorithm for event
detection in event-driven particle dynamics", Comput. Part. Mech. 1, 191):

* a pair that is separating or moving tangentially (``b = r.v >= 0``) is never predicted, even
  when round-off has left it overlapping, so a just-collided pair cannot collide again;
* an approaching pair already at or inside contact (``|r|^2 <= sigma^2``) collides now
  (``dt = 0``), so an overlap left by round-off is never allowed to grow;
* otherwise ``dt = (|r|^2 - sigma^2) / (sqrt(disc) - b)``, the cancellation-free form of the
  smaller root, with ``disc = b^2 - |v|^2 (|r|^2 - sigma^2)``.
"""

from __future__ import annotations

import math

from granflow._jit import njit

__all__ = [
    "NEVER",
    "cell_exit_time",
    "fixed_contact_time",
    "pair_contact_time",
    "wall_contact_time",
    "wall_contact_time_accel",
]

NEVER = math.inf
EPS = 2.220446049250313e-16  # float64 machine epsilon


@njit
def pair_contact_time(rx, ry, vx, vy, sigma2):
    """Time until a pair at separation ``r`` with relative velocity ``v`` (both j minus i) first
    reaches centre distance ``sqrt(sigma2)``; ``inf`` if it never does."""
    # written without branches: whether a neighbour approaches (b < 0) is a coin flip, and
    # the mispredicted branches cost more than computing every case (measured: +9 % events/s
    # at N = 10^4); the selected value is exactly that of the case's own formula
    b = rx * vx + ry * vy
    gap = rx * rx + ry * ry - sigma2
    disc = b * b - (vx * vx + vy * vy) * gap
    root = gap / (math.sqrt(max(disc, 0.0)) - b)
    t = root if gap > 0.0 else 0.0
    return math.inf if (b >= 0.0 or (gap > 0.0 and disc <= 0.0)) else t


@njit
def wall_contact_time(distance, speed):
    """Time until a disk whose surface is ``distance`` from a wall, closing at ``speed``
    (positive towards the wall), touches it; 0 if it already does, ``inf`` if it moves away."""
    if speed <= 0.0:
        return math.inf
    if distance <= 0.0:
        return 0.0
    return distance / speed


@njit
def wall_contact_time_accel(distance, speed, accel):
    """Time until a disk whose surface is ``distance`` from a wall, closing at ``speed`` and
    accelerating towards it at ``accel`` (both positive towards the wall; uniform gravity),
    touches it: the first zero crossing, going down, of
    ``f(s) = distance - speed s - accel s^2 / 2``.

    The same rules as :func:`wall_contact_time`, to which it reduces exactly at ``accel = 0``:
    0 if touching and approaching (or at rest and pulled in), ``inf`` if it never reaches the
    wall. A disk touching the wall and moving away is given the time it comes back (the larger
    root), never 0, so a disk that has just bounced cannot bounce again at once. Every root is
    taken in its cancellation-free form, ``2 distance / (speed + sqrt(disc))`` or
    ``(sqrt(disc) - speed) / accel`` with ``disc = speed^2 + 2 accel distance``.
    """
    if accel == 0.0:
        return wall_contact_time(distance, speed)
    disc = speed * speed + 2.0 * accel * distance
    if accel < 0.0:
        # pulled away: it reaches the wall only closing fast enough, before it turns back
        if speed <= 0.0 or disc < 0.0:
            return math.inf
        if distance <= 0.0:
            return 0.0
        return 2.0 * distance / (speed + math.sqrt(disc))
    if speed >= 0.0:
        if distance <= 0.0:
            return 0.0
        return 2.0 * distance / (speed + math.sqrt(disc))
    # moving away and pulled back: the time it returns (if round-off has left it inside the
    # wall by more than it rises, disc < 0: the top of its flight, where it starts to close)
    return (math.sqrt(max(disc, 0.0)) - speed) / accel


@njit
def cell_exit_time(pos, vel, accel, lo, hi, lo_open, hi_open):
    """Time until a point at ``pos`` in ``[lo, hi]`` moving at ``vel`` with constant
    acceleration ``accel`` leaves the interval (through an open side), and whether through
    ``hi``: the earlier of the two first crossings (:func:`wall_contact_time_accel` with each
    edge as a wall), ``(inf, False)`` if it never leaves.

    Exact roots of the parabola from the point's present state need no apex event: on a
    parabola each edge is crossed outwards at most once before the point turns for good, and
    the earlier of the two roots is the first exit whatever the order of edges and turn. A point
    just across an edge and moving on (a crossing just made) is given the time it comes back to
    that edge, never 0; at one and the same state a point cannot head out through both sides of
    an edge, so two cells never pass it back and forth at one instant.
    """
    t_lo = wall_contact_time_accel(pos - lo, -vel, -accel) if lo_open else math.inf
    t_hi = wall_contact_time_accel(hi - pos, vel, accel) if hi_open else math.inf
    if t_hi < t_lo:
        return t_hi, True
    return t_lo, False


@njit
def _gap2(dx, dy, vx, vy, hx, hy, sigma2, s):
    """``f(s) = |d + v s + h s^2|^2 - sigma^2`` (``h = g / 2``), from the path itself."""
    px = dx + (vx + hx * s) * s
    py = dy + (vy + hy * s) * s
    return px * px + py * py - sigma2


@njit
def _gap2_slope(dx, dy, vx, vy, hx, hy, s):
    """``f'(s) = 2 d(s) . d'(s)``."""
    px = dx + (vx + hx * s) * s
    py = dy + (vy + hy * s) * s
    return 2.0 * (px * (vx + 2.0 * hx * s) + py * (vy + 2.0 * hy * s))


@njit
def _gap2_curvature(dx, dy, vx, vy, hx, hy, s):
    """``f''(s) = 2 (|d'(s)|^2 + 2 d(s) . h)``."""
    px = dx + (vx + hx * s) * s
    py = dy + (vy + hy * s) * s
    qx = vx + 2.0 * hx * s
    qy = vy + 2.0 * hy * s
    return 2.0 * (qx * qx + qy * qy + 2.0 * (px * hx + py * hy))


@njit
def _gap2_derivatives(dx, dy, vx, vy, hx, hy, sigma2, s, order):
    """``(f(s), f'(s), f''(s))`` (``order`` 0) or ``(f'(s), f''(s), 0)`` (``order`` 1)."""
    if order == 0:
        return (
            _gap2(dx, dy, vx, vy, hx, hy, sigma2, s),
            _gap2_slope(dx, dy, vx, vy, hx, hy, s),
            _gap2_curvature(dx, dy, vx, vy, hx, hy, s),
        )
    return _gap2_slope(dx, dy, vx, vy, hx, hy, s), _gap2_curvature(dx, dy, vx, vy, hx, hy, s), 0.0


@njit
def _monotone_root(dx, dy, vx, vy, hx, hy, sigma2, lo, hi, order):
    """The root in ``[lo, hi]`` of ``f`` (``order`` 0) or ``f'`` (``order`` 1), monotone there
    with a change of sign: steps kept inside a shrinking bracket (Numerical Recipes' rtsafe).
    Returns the end of the final bracket on the far side of the sign change (for ``f``: a time
    at or just inside contact, where ``|f|`` is within the round-off of ``|d|^2 - sigma^2``
    itself, ``4 eps sigma^2``, or the bracket is 4 ulps wide).

    Each step goes to the root of the local Taylor model: for ``f`` the quadratic one (a
    falling disk often meets the fixed disk just after the top of its flight, the end of the
    bracket where ``f' = 0`` and a Newton step is lost), for ``f'`` Newton's line. The iterates
    close in from one side, so two rules close the bracket: a step that has converged to
    round-off is replaced by one just across the root, and a step past an end of the bracket
    (the root lies near that end) is followed by a step from that end; a bisection when
    neither helps. Measured on the contacts of disks chattering on a bumpy floor: 2.9 and 4.8
    steps a root of ``f`` and ``f'``, against 11.7 and 6.0 with Newton and bisection."""
    s = lo
    fs, ds, cs = _gap2_derivatives(dx, dy, vx, vy, hx, hy, sigma2, s, order)
    positive_lo = fs > 0.0
    tol = 4.0 * EPS * sigma2 if order == 0 else 0.0
    at_end = False
    for _ in range(200):
        if fs == 0.0:
            return s
        near = (fs > 0.0) == positive_lo
        if near:
            lo = s
        else:
            hi = s
            if abs(fs) <= tol:
                return s
        if hi - lo <= 4.0 * EPS * hi:
            break
        # within round-off of contact on the near side, aim across that band (at f = -tol)
        band = near and abs(fs) <= tol
        target = fs + tol if band else fs
        step = s - target / ds if ds != 0.0 else math.nan
        if cs != 0.0:
            # the root of target + ds t + cs t^2 / 2 on the side of the root (f is monotone on
            # the bracket: falling when positive at lo), cancellation-free
            disc = ds * ds - 2.0 * target * cs
            if disc >= 0.0:
                den = ds - math.sqrt(disc) if positive_lo else ds + math.sqrt(disc)
                if den != 0.0:
                    step = s - 2.0 * target / den
        nudge = 2.0 * EPS * abs(s)
        if abs(step - s) <= nudge:
            # converged to round-off: just across the root, where the sign changes
            step = s + nudge if near else s - nudge
            if not lo < step < hi:
                step = 0.5 * (lo + hi)
            at_end = False
        elif lo < step < hi:
            at_end = False
        elif not at_end and step == step:
            # the step points past an end: the root lies near it, step from there
            step = hi if step >= hi else lo
            at_end = True
        else:
            step = 0.5 * (lo + hi)
            at_end = False
        s = step
        fs, ds, cs = _gap2_derivatives(dx, dy, vx, vy, hx, hy, sigma2, s, order)
    return hi


@njit
def fixed_contact_time(dx, dy, vx, vy, hx, hy, sigma2, horizon):
    """Time until a disk at ``d`` from a fixed disk's centre, moving at ``v`` and falling with
    ``h = g / 2``, first reaches centre distance ``sqrt(sigma2)``, if before ``horizon``
    (``inf`` otherwise): the earliest root of the quartic
    ``f(s) = |d + v s + h s^2|^2 - sigma^2`` where ``f`` falls through zero.

    The same rules as :func:`pair_contact_time` (to which it reduces for ``h = 0``): a disk in
    contact and approaching collides now; one in contact and moving away is never given that
    contact again, only a later one where gravity brings it back. The roots are isolated, not
    guessed: the roots of ``f''`` (a quadratic) split ``[0, horizon]`` into pieces on which
    ``f'`` is monotone; the roots of ``f'`` found on them split it into pieces on which ``f``
    is monotone, each holding at most one root of ``f``, found by a safeguarded Newton search
    (so no contact is missed, and none is invented). The search stops at the horizon (the
    disk's next event: a later contact is predicted afresh then) and where ``|d(s)|`` must
    exceed ``sigma`` (``|h| s^2 - |v| s - |d| > sigma``); a fixed disk that cannot be reached
    before then (``|v| s + |h| s^2 < |d| - sigma``, the common case) costs no search at all.
    """
    hh = hx * hx + hy * hy
    if hh == 0.0:
        return pair_contact_time(-dx, -dy, -vx, -vy, sigma2)
    f0 = dx * dx + dy * dy - sigma2
    slope0 = 2.0 * (dx * vx + dy * vy)
    if f0 <= 0.0 and slope0 < 0.0:
        return 0.0
    ah = math.sqrt(hh)
    av = math.sqrt(vx * vx + vy * vy)
    dist = math.sqrt(f0 + sigma2)
    sigma = math.sqrt(sigma2)
    # too far to reach it before the end: |d(s)| >= |d| - |v| s - |h| s^2 (the common case,
    # a fixed disk of the block beyond the disk's next event); the reach grows with the time,
    # so a fixed disk out of reach by the horizon is out of reach by the end, which is then
    # not needed
    out_of_reach = (dist - sigma) * (1.0 - 1e-12) - 1e-300
    if (av + ah * horizon) * horizon < out_of_reach:
        return math.inf
    s_max = (av + math.sqrt(av * av + 4.0 * ah * (dist + sigma))) / (2.0 * ah)
    end = min(horizon, s_max * (1.0 + 1e-9))
    if not end > 0.0:
        return math.inf
    if (av + ah * end) * end < out_of_reach:
        return math.inf
    # f''(s) / 2 = a s^2 + b s + c: where f' turns
    a = 6.0 * hh
    b = 6.0 * (vx * hx + vy * hy)
    c = vx * vx + vy * vy + 2.0 * (dx * hx + dy * hy)
    disc = b * b - 4.0 * a * c
    k1 = math.inf
    k2 = math.inf
    if disc > 0.0:
        q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
        k1 = q / a
        k2 = c / q if q != 0.0 else math.inf
        if k2 < k1:
            k1, k2 = k2, k1
    # the turning points of f, t1 <= t2 <= t3 (end where there are fewer): the roots of f' on
    # each piece where f' is monotone
    t1 = end
    t2 = end
    t3 = end
    nt = 0
    left = 0.0
    for m in range(3):
        right = k1 if m == 0 else (k2 if m == 1 else end)
        if right >= end:
            right = end
        if right > left:
            sl = _gap2_slope(dx, dy, vx, vy, hx, hy, left)
            sr = _gap2_slope(dx, dy, vx, vy, hx, hy, right)
            if (sl < 0.0) != (sr < 0.0):
                tm = _monotone_root(dx, dy, vx, vy, hx, hy, sigma2, left, right, 1)
                if nt == 0:
                    t1 = tm
                elif nt == 1:
                    t2 = tm
                else:
                    t3 = tm
                nt += 1
            left = right
        if right >= end:
            break
    # the first piece on which f falls through zero (or falls while already in contact)
    points = (0.0, t1, t2, t3, end)
    f_left = f0
    for m in range(4):
        lo = points[m]
        hi = points[m + 1]
        if not hi > lo:
            continue
        f_right = _gap2(dx, dy, vx, vy, hx, hy, sigma2, hi)
        if f_right < f_left:
            if f_left <= 0.0:
                return lo
            if f_right <= 0.0:
                return _monotone_root(dx, dy, vx, vy, hx, hy, sigma2, lo, hi, 0)
        f_left = f_right
    return math.inf
