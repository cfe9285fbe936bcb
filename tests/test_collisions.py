"""Property tests of the collision rules against conservation laws and their own definitions.

Disks have unit mass (the rules work per unit mass) and moment of inertia ``I = beta R^2``.
Geometry follows DESIGN.md section 2: ``n`` points from disk i to disk j (from the disk centre to
its contact point for walls), ``t = (-n_y, n_x)``, ``g = v_i - v_j + R (w_i + w_j) t`` for pairs
and ``g = v + R w t - V_w`` for walls.

Tolerances come from round-off: every checked quantity is a sum of a few products of float64
numbers, so its error is a small multiple of the machine epsilon (2.2e-16) times the magnitude of
the terms that enter it. ``TOL = 1e-12`` times that magnitude leaves a wide margin above round-off
while staying many orders of magnitude below any modelling error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from granflow.collisions import (
    collide_pair,
    collide_wall_noslip,
    collide_wall_rough,
    pair_energy_change,
    pair_impulse,
    wall_impulse_rough,
)
from granflow.prediction import pair_contact_time

TOL = 1e-12
INF = math.inf
# Relative band around the sticking/sliding threshold in which the regime is not asserted (a
# classification margin, not a tolerance: outside it the regime is unambiguous).
REGIME_BAND = 1e-9

PROPS = settings(max_examples=300, deadline=None)


def _no_underflow(lo, hi):
    """Floats in [lo, hi] that are zero or at least 1e-100 in size: squares and products of
    smaller ones underflow, and gradual underflow is not relative round-off."""
    return st.floats(lo, hi).filter(lambda z: z == 0.0 or abs(z) >= 1e-100)


speeds = _no_underflow(-10.0, 10.0)
spins = _no_underflow(-10.0, 10.0)
coords = st.floats(-100.0, 100.0)
angles = st.floats(0.0, 2.0 * math.pi)
radii = st.floats(0.1, 10.0)
restitutions = st.floats(0.0, 1.0, exclude_min=True)
tangentials = st.floats(-1.0, 1.0)
frictions = st.one_of(st.floats(0.0, 10.0), st.just(INF))
inertias = st.floats(0.05, 1.0, exclude_min=True)

LOWER_WALL = (0.0, -1.0)  # n from the disk centre to its contact point on the lower wall
UPPER_WALL = (0.0, 1.0)


def reduced(beta):
    """Effective tangential mass of a contact point, ``beta / (1 + beta)``."""
    return beta / (1.0 + beta)


def friction_limit(mu, p_n):
    """Largest tangential impulse the Coulomb cone allows (``mu = inf``: no limit)."""
    return INF if mu == INF else mu * abs(p_n)


def regime(p_stick, limit):
    """'stick' or 'slide' when unambiguous, else 'edge' (within REGIME_BAND of the threshold)."""
    if abs(p_stick) <= limit * (1.0 - REGIME_BAND):
        return "stick"
    if abs(p_stick) >= limit * (1.0 + REGIME_BAND):
        return "slide"
    return "edge"


def check_walton(g_t, g_t_after, p_t, p_stick, limit, b, tol):
    """Tangential part of Walton's rule: sticking gives ``g_t' = -b g_t``; sliding puts ``P_t``
    on the friction cone against the slip; either way ``g_t'`` lies between ``-b g_t`` and
    ``g_t`` and ``P_t`` stays inside the cone."""
    lo, hi = sorted((g_t, -b * g_t))
    assert lo - tol <= g_t_after <= hi + tol
    assert abs(p_t) <= limit + tol
    assert p_t * g_t <= 0.0
    kind = regime(p_stick, limit)
    if kind == "stick":
        assert abs(g_t_after + b * g_t) <= tol
        assert abs(p_t - p_stick) <= tol
    elif kind == "slide":
        assert abs(abs(p_t) - limit) <= TOL * limit
        assert abs(p_t) < abs(p_stick)
        if b <= 0.0:
            # the slip is reduced but keeps its direction
            assert g_t_after * math.copysign(1.0, g_t) >= -tol
    return kind


# ----------------------------------------------------------------------------------------------
# disk-disk collisions


@dataclass(frozen=True)
class Pair:
    xi: float
    yi: float
    ui: float
    vi: float
    wi: float
    xj: float
    yj: float
    uj: float
    vj: float
    wj: float
    nx: float
    ny: float
    radius: float
    e: float
    b: float
    mu: float
    beta: float

    def collide(self):
        return collide_pair(
            self.ui,
            self.vi,
            self.wi,
            self.uj,
            self.vj,
            self.wj,
            self.nx,
            self.ny,
            self.radius,
            self.e,
            self.b,
            self.mu,
            self.beta,
        )

    def relative(self, ui, vi, wi, uj, vj, wj):
        """``(g_n, g_t)`` of the contact points for the given velocities."""
        gx = ui - uj
        gy = vi - vj
        g_n = gx * self.nx + gy * self.ny
        g_t = -gx * self.ny + gy * self.nx + self.radius * (wi + wj)
        return g_n, g_t

    def before(self):
        return self.ui, self.vi, self.wi, self.uj, self.vj, self.wj

    def energy(self, ui, vi, wi, uj, vj, wj):
        inertia = self.beta * self.radius**2
        return 0.5 * (ui * ui + vi * vi + uj * uj + vj * vj) + 0.5 * inertia * (wi * wi + wj * wj)

    def vscale(self, *states):
        """Velocity scale of the given states (centre speeds and rim speeds ``R w``)."""
        return max(
            max(abs(ui), abs(vi), abs(uj), abs(vj), self.radius * abs(wi), self.radius * abs(wj))
            for ui, vi, wi, uj, vj, wj in states
        )


@st.composite
def pairs(draw, e=restitutions, b=tangentials, mu=frictions, beta=inertias):
    """Two disks in contact with random velocities, spins and material constants."""
    theta = draw(angles)
    nx, ny = math.cos(theta), math.sin(theta)
    radius = draw(radii)
    xi, yi = draw(coords), draw(coords)
    return Pair(
        xi=xi,
        yi=yi,
        ui=draw(speeds),
        vi=draw(speeds),
        wi=draw(spins),
        xj=xi + 2.0 * radius * nx,
        yj=yi + 2.0 * radius * ny,
        uj=draw(speeds),
        vj=draw(speeds),
        wj=draw(spins),
        nx=nx,
        ny=ny,
        radius=radius,
        e=draw(e),
        b=draw(b),
        mu=draw(mu),
        beta=draw(beta),
    )


def _approaching(p):
    """The same pair, its velocities exchanged if it was separating: ``g_n`` changes sign
    (``v_i - v_j`` does, the spin sum does not), so the pair approaches unless ``g_n = 0``."""
    g_n, _ = p.relative(*p.before())
    if g_n < 0.0:
        p = replace(p, ui=p.uj, vi=p.vj, wi=p.wj, uj=p.ui, vj=p.vi, wj=p.wi)
    return p


def approaching_pairs(**kw):
    """Pairs in contact that approach (``g_n > 0``): the ones an impulse acts on."""
    return pairs(**kw).map(_approaching).filter(lambda p: p.relative(*p.before())[0] > 0.0)


def separating_pairs(**kw):
    """Pairs in contact that do not approach (``g_n < 0``), plus exactly tangent ones."""

    def flip(p):
        p = _approaching(p)
        return replace(p, ui=p.uj, vi=p.vj, wi=p.wj, uj=p.ui, vj=p.vi, wj=p.wi)

    return pairs(**kw).map(flip).filter(lambda p: p.relative(*p.before())[0] <= 0.0)


@st.composite
def tangent_pairs(draw):
    """Pairs touching along an axis with equal normal velocities: ``g_n = 0`` exactly."""
    p = draw(pairs())
    nx, ny = draw(st.sampled_from([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]))
    p = replace(p, nx=nx, ny=ny, xj=p.xi + 2.0 * p.radius * nx, yj=p.yi + 2.0 * p.radius * ny)
    # the normal components of v_i and v_j made equal (t components left as drawn)
    if nx != 0.0:
        p = replace(p, uj=p.ui)
    else:
        p = replace(p, vj=p.vi)
    assert p.relative(*p.before())[0] == 0.0
    return p


def head_on():
    """A deterministic approaching pair (i moving onto a resting j along +x)."""
    return Pair(0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, INF, 0.5)


@PROPS
@given(pairs())
@example(head_on())
@example(replace(head_on(), ui=0.0))  # g = 0: nothing happens
def test_pair_returns_its_relative_velocity_and_impulse(p):
    ui, vi, wi, uj, vj, wj, p_n, p_t, g_n, g_t = out = p.collide()
    after = out[:6]
    vs = p.vscale(p.before(), after)
    tol = TOL * vs
    g_n0, g_t0 = p.relative(*p.before())
    assert abs(g_n - g_n0) <= tol
    assert abs(g_t - g_t0) <= tol
    assert (p_n, p_t) == pair_impulse(g_n, g_t, p.e, p.b, p.mu, p.beta)
    # impulse P_n n + P_t t on i, minus it on j
    jx = p_n * p.nx - p_t * p.ny
    jy = p_n * p.ny + p_t * p.nx
    assert abs((ui - p.ui) - jx) <= tol
    assert abs((vi - p.vi) - jy) <= tol
    assert abs((uj - p.uj) + jx) <= tol
    assert abs((vj - p.vj) + jy) <= tol
    # torque R P_t on both disks: dw = R P_t / I with I = beta R^2
    dw = p.radius * p_t / (p.beta * p.radius**2)
    assert abs((wi - p.wi) - dw) * p.radius <= tol
    assert abs((wj - p.wj) - dw) * p.radius <= tol


@PROPS
@given(pairs())
def test_pair_conserves_linear_momentum(p):
    after = p.collide()[:6]
    ui, vi, _, uj, vj, _ = after
    tol = TOL * p.vscale(p.before(), after)
    assert abs((ui + uj) - (p.ui + p.uj)) <= tol
    assert abs((vi + vj) - (p.vi + p.vj)) <= tol


@PROPS
@given(pairs(), coords, coords)
def test_pair_conserves_angular_momentum_about_any_point(p, px, py):
    """Sum over both disks of (r - p) x v + I w, about a fixed point p."""
    inertia = p.beta * p.radius**2
    ax, ay = p.xi - px, p.yi - py
    bx, by = p.xj - px, p.yj - py

    def moment(ui, vi, wi, uj, vj, wj):
        return ax * vi - ay * ui + bx * vj - by * uj + inertia * (wi + wj)

    after = p.collide()[:6]
    # r_j = r_i + 2 R n is itself rounded, to about eps |r_j|
    arm = math.hypot(ax, ay) + math.hypot(bx, by) + math.hypot(p.xj, p.yj) + p.radius
    scale = arm * p.vscale(p.before(), after)
    assert abs(moment(*after) - moment(*p.before())) <= TOL * scale


@PROPS
@given(approaching_pairs())
def test_pair_normal_restitution(p):
    """g_n' = -e g_n for an approaching pair."""
    after = p.collide()[:6]
    g_n, _ = p.relative(*p.before())
    g_n_after, _ = p.relative(*after)
    assert abs(g_n_after + p.e * g_n) <= TOL * p.vscale(p.before(), after)


@PROPS
@given(approaching_pairs())
def test_pair_tangential_rule(p):
    """Walton's rule in whichever regime the inputs fall: sticking or Coulomb sliding."""
    out = p.collide()
    after = out[:6]
    _, p_t, g_n, g_t = out[6:]
    _, g_t_after = p.relative(*after)
    p_stick = -0.5 * reduced(p.beta) * (1.0 + p.b) * g_t
    limit = friction_limit(p.mu, -0.5 * (1.0 + p.e) * g_n)
    tol = TOL * p.vscale(p.before(), after)
    check_walton(g_t, g_t_after, p_t, p_stick, limit, p.b, tol)


@PROPS
@given(approaching_pairs(mu=st.just(INF)))
def test_pair_sticking(p):
    """Infinite friction always sticks: g_t' = -b g_t and the energy change has its closed form."""
    out = p.collide()
    after = out[:6]
    p_n, p_t, g_n, g_t = out[6:]
    g_n_after, g_t_after = p.relative(*after)
    vs = p.vscale(p.before(), after)
    assert abs(g_t_after + p.b * g_t) <= TOL * vs
    assert abs(g_n_after + p.e * g_n) <= TOL * vs
    closed = -(1.0 - p.e**2) * g_n**2 / 4.0 - reduced(p.beta) * (1.0 - p.b**2) * g_t**2 / 4.0
    formula = pair_energy_change(g_n, g_t, p_n, p_t, p.beta)
    assert abs(formula - closed) <= TOL * (g_n**2 + g_t**2)
    d_energy = p.energy(*after) - p.energy(*p.before())
    assert abs(d_energy - closed) <= TOL * (p.energy(*after) + p.energy(*p.before()))


@PROPS
@given(approaching_pairs(b=st.floats(-1.0, 1.0, exclude_min=True)), st.floats(0.0, 0.999))
def test_pair_sliding(p, fraction):
    """With mu below the sticking ratio |P_t^stick| / |P_n| the contact slides on the cone."""
    g_n, g_t = p.relative(*p.before())
    assume(abs(g_n) > 1e-6 and abs(g_t) > 1e-6)
    p_n = -0.5 * (1.0 + p.e) * g_n
    p_stick = -0.5 * reduced(p.beta) * (1.0 + p.b) * g_t
    p = replace(p, mu=fraction * abs(p_stick) / abs(p_n))
    out = p.collide()
    after = out[:6]
    p_t = out[7]
    _, g_t_after = p.relative(*after)
    limit = p.mu * abs(out[6])
    tol = TOL * p.vscale(p.before(), after)
    assert check_walton(g_t, g_t_after, p_t, p_stick, limit, p.b, tol) == "slide"
    assert p_t == -math.copysign(limit, g_t)
    d_energy = p.energy(*after) - p.energy(*p.before())
    formula = pair_energy_change(out[8], out[9], out[6], p_t, p.beta)
    assert abs(d_energy - formula) <= TOL * (p.energy(*after) + p.energy(*p.before()))
    assert formula <= 0.0


@PROPS
@given(pairs(mu=st.just(0.0)))
def test_pair_smooth_when_frictionless(p):
    """mu = 0: no tangential impulse, spins and tangential centre velocities unchanged."""
    ui, vi, wi, uj, vj, wj, _, p_t, _, _ = p.collide()
    assert p_t == 0.0
    assert (wi, wj) == (p.wi, p.wj)
    tol = TOL * p.vscale(p.before(), (ui, vi, wi, uj, vj, wj))
    assert abs((-ui * p.ny + vi * p.nx) - (-p.ui * p.ny + p.vi * p.nx)) <= tol
    assert abs((-uj * p.ny + vj * p.nx) - (-p.uj * p.ny + p.vj * p.nx)) <= tol


@PROPS
@given(pairs())
def test_pair_energy_change_matches_formula_and_never_increases(p):
    """The kinetic energy change equals pair_energy_change and is never positive (the loss is a
    non-negative quadratic form in (g_n, g_t) in both regimes, whatever the sign of g_n)."""
    before = p.before()
    out = p.collide()
    after = out[:6]
    p_n, p_t, g_n, g_t = out[6:]
    e0, e1 = p.energy(*before), p.energy(*after)
    formula = pair_energy_change(g_n, g_t, p_n, p_t, p.beta)
    assert abs((e1 - e0) - formula) <= TOL * (e0 + e1)
    assert formula <= TOL * (g_n**2 + g_t**2)
    assert e1 - e0 <= TOL * (e0 + e1)


@PROPS
@given(pairs(e=st.just(1.0), b=st.sampled_from([-1.0, 1.0]), mu=st.just(INF)))
def test_pair_elastic_limits_conserve_energy(p):
    """e = 1 with b = -1 (smooth) or b = +1 (perfectly rough) conserves kinetic energy."""
    e0 = p.energy(*p.before())
    e1 = p.energy(*p.collide()[:6])
    assert abs(e1 - e0) <= TOL * (e0 + e1)


@PROPS
@given(pairs(e=st.just(1.0), b=st.just(-1.0)))
def test_pair_smooth_whatever_the_friction(p):
    """b = -1 needs no tangential impulse, so mu does not matter."""
    _, _, wi, _, _, wj, _, p_t, _, _ = p.collide()
    assert p_t == 0.0
    assert (wi, wj) == (p.wi, p.wj)


@PROPS
@given(approaching_pairs(b=st.just(0.0), mu=st.just(INF)))
def test_pair_fully_rough_leaves_no_slip(p):
    """b = 0, mu = inf (the paper's fully rough disk): no relative tangential velocity after."""
    after = p.collide()[:6]
    _, g_t_after = p.relative(*after)
    assert abs(g_t_after) <= TOL * p.vscale(p.before(), after)


@PROPS
@given(st.one_of(separating_pairs(), tangent_pairs()))
@example(replace(head_on(), ui=-1.0))  # head-on, separating
@example(replace(head_on(), ui=0.0, wi=1.0, mu=INF, b=0.0))  # tangent with slip, fully rough
@example(replace(head_on(), ui=-1e-17, vi=1.0, mu=INF, b=0.0))  # grazing, g_n < 0 in round-off
def test_pair_that_does_not_approach_gets_no_impulse(p):
    """g_n <= 0 (separating or exactly tangent): no impulse, velocities exactly unchanged,
    whatever the friction (mu = inf included) and the restitutions."""
    ui, vi, wi, uj, vj, wj, p_n, p_t, g_n, g_t = p.collide()
    assert g_n <= 0.0
    assert (p_n, p_t) == (0.0, 0.0)
    assert (ui, vi, wi, uj, vj, wj) == p.before()
    assert pair_energy_change(g_n, g_t, p_n, p_t, p.beta) == 0.0


@PROPS
@given(st.one_of(pairs(), tangent_pairs()))
@example(replace(head_on(), ui=1e-300))  # approaching at the smallest scale
@example(replace(head_on(), ui=-1e-300))
def test_pair_impulse_is_never_attractive(p):
    """P_n <= 0 always (along n, from i to j: it pushes i away from j), P_n g_n <= 0, the
    tangential impulse stays inside the Coulomb cone of that P_n (nothing without a normal
    impulse), and the pair does not approach afterwards."""
    out = p.collide()
    p_n, p_t, g_n, _ = out[6:]
    assert p_n <= 0.0
    assert p_n * g_n <= 0.0
    if p_n == 0.0:
        assert p_t == 0.0
    assert abs(p_t) <= friction_limit(p.mu, p_n)
    g_n_after, _ = p.relative(*out[:6])
    assert g_n_after <= TOL * p.vscale(p.before(), out[:6])


@PROPS
@given(pairs())
def test_pair_exchange_symmetry(p):
    """Relabelling i <-> j (n -> -n) gives the same collision with the roles exchanged."""
    ui, vi, wi, uj, vj, wj, p_n, p_t, g_n, g_t = p.collide()
    swapped = replace(
        p, ui=p.uj, vi=p.vj, wi=p.wj, uj=p.ui, vj=p.vi, wj=p.wi, nx=-p.nx, ny=-p.ny
    ).collide()
    assert swapped == (uj, vj, wj, ui, vi, wi, p_n, p_t, g_n, g_t)


@PROPS
@given(pairs())
def test_collided_pair_is_never_predicted_again(p):
    """After an approaching pair collides it separates, so no new contact is predicted."""
    g_n, _ = p.relative(*p.before())
    after = p.collide()[:6]
    ui, vi, _, uj, vj, _ = after
    rx, ry = p.xj - p.xi, p.yj - p.yi
    vs = p.vscale(p.before(), after)
    # r.v = 2 R e g_n exactly; round-off in r = r_j - r_i and in v is below this margin
    assume(g_n > 0.0)
    assume(2.0 * p.radius * p.e * g_n > TOL * (abs(p.xi) + abs(p.yi) + p.radius) * vs)
    sigma2 = (2.0 * p.radius) ** 2
    assert pair_contact_time(rx, ry, uj - ui, vj - vi, sigma2) == INF


# ----------------------------------------------------------------------------------------------
# wall collisions


@dataclass(frozen=True)
class WallHit:
    x: float
    y: float
    u: float
    v: float
    w: float
    nx: float
    ny: float
    wall_u: float
    wall_v: float
    radius: float
    e: float
    b: float
    mu: float
    beta: float

    def rough(self):
        return collide_wall_rough(
            self.u,
            self.v,
            self.w,
            self.nx,
            self.ny,
            self.wall_u,
            self.wall_v,
            self.radius,
            self.e,
            self.b,
            self.mu,
            self.beta,
        )

    def noslip(self):
        return collide_wall_noslip(
            self.u, self.v, self.w, self.nx, self.ny, self.wall_u, self.wall_v, self.e
        )

    def before(self):
        return self.u, self.v, self.w

    def relative(self, u, v, w):
        """``(g_n, g_t)`` of the disk's contact point relative to the wall."""
        gx = u - self.wall_u
        gy = v - self.wall_v
        return gx * self.nx + gy * self.ny, -gx * self.ny + gy * self.nx + self.radius * w

    def frame_energy(self, u, v, w):
        """Kinetic energy in the wall's rest frame."""
        du, dv = u - self.wall_u, v - self.wall_v
        return 0.5 * (du * du + dv * dv) + 0.5 * self.beta * self.radius**2 * w * w

    def vscale(self, *states):
        return max(
            max(abs(u), abs(v), self.radius * abs(w), abs(self.wall_u), abs(self.wall_v))
            for u, v, w in states
        )

    def frame_energy_tol(self, after):
        """Round-off bound of a wall-frame energy change: the velocities are rounded in the lab
        frame, to about eps times the largest lab velocity, so the bound is TOL vscale^2 (not
        relative to the wall-frame energy, which may be far smaller)."""
        return TOL * self.vscale(self.before(), after) ** 2


@st.composite
def wall_hits(draw, wall_u=speeds, e=restitutions, b=tangentials, mu=frictions, beta=inertias):
    """A disk touching the lower or the upper wall, the wall moving at (U, 0)."""
    nx, ny = draw(st.sampled_from([LOWER_WALL, UPPER_WALL]))
    return WallHit(
        x=draw(coords),
        y=draw(coords),
        u=draw(speeds),
        v=draw(speeds),
        w=draw(spins),
        nx=nx,
        ny=ny,
        wall_u=draw(wall_u),
        wall_v=0.0,
        radius=draw(radii),
        e=draw(e),
        b=draw(b),
        mu=draw(mu),
        beta=draw(beta),
    )


def _toward_wall(h):
    """The same hit with the normal velocity mirrored if it was moving away from the wall."""
    g_n, _ = h.relative(*h.before())
    if g_n < 0.0:
        h = replace(h, v=2.0 * h.wall_v - h.v)  # walls are normal to y
    return h


def approaching_wall_hits(**kw):
    """Hits with the disk moving onto the wall (``g_n > 0``)."""
    return wall_hits(**kw).map(_toward_wall).filter(lambda h: h.relative(*h.before())[0] > 0.0)


def leaving_wall_hits(**kw):
    """Disks touching a wall and moving away from it or along it (``g_n <= 0``)."""

    def away(h):
        h = _toward_wall(h)
        return replace(h, v=2.0 * h.wall_v - h.v)

    tangent = wall_hits(**kw).map(lambda h: replace(h, v=h.wall_v))
    leaving = wall_hits(**kw).map(away)
    return st.one_of(leaving, tangent).filter(lambda h: h.relative(*h.before())[0] <= 0.0)


@PROPS
@given(leaving_wall_hits())
def test_wall_that_is_not_approached_gives_no_impulse(h):
    """Both wall types leave a disk with g_n <= 0 exactly as it was (type B does not impose
    the wall's tangential velocity without a contact force)."""
    for out in (h.rough(), h.noslip()):
        assert out[3:] == (0.0, 0.0)
        assert out[:3] == h.before()


@PROPS
@given(wall_hits())
def test_wall_impulse_is_never_attractive(h):
    """The wall only pushes: P_n <= 0 along n (centre to contact point), P_n g_n <= 0, and a
    rough wall's tangential impulse stays in the cone of that P_n."""
    for out in (h.rough(), h.noslip()):
        p_n, p_t = out[3:]
        g_n, _ = h.relative(*h.before())
        assert p_n <= 0.0
        assert p_n * g_n <= 0.0
        if p_n == 0.0:
            assert p_t == 0.0
    assert abs(h.rough()[4]) <= friction_limit(h.mu, h.rough()[3])


@PROPS
@given(wall_hits())
def test_rough_wall_impulse_and_torque(h):
    """The velocity change is the returned impulse; the spin change is dw = R P_t / I."""
    u, v, w, p_n, p_t = h.rough()
    g_n, g_t = h.relative(*h.before())
    assert (p_n, p_t) == wall_impulse_rough(g_n, g_t, h.e, h.b, h.mu, h.beta)
    tol = TOL * h.vscale(h.before(), (u, v, w))
    assert abs((u - h.u) - (p_n * h.nx - p_t * h.ny)) <= tol
    assert abs((v - h.v) - (p_n * h.ny + p_t * h.nx)) <= tol
    assert abs((w - h.w) - h.radius * p_t / (h.beta * h.radius**2)) * h.radius <= tol


@PROPS
@given(approaching_wall_hits())
def test_rough_wall_restitution_and_friction(h):
    after = h.rough()
    p_t = after[4]
    g_n, g_t = h.relative(*h.before())
    g_n_after, g_t_after = h.relative(*after[:3])
    tol = TOL * h.vscale(h.before(), after[:3])
    assert abs(g_n_after + h.e * g_n) <= tol
    p_stick = -reduced(h.beta) * (1.0 + h.b) * g_t
    limit = friction_limit(h.mu, -(1.0 + h.e) * g_n)
    check_walton(g_t, g_t_after, p_t, p_stick, limit, h.b, tol)


@PROPS
@given(approaching_wall_hits(mu=st.just(INF)))
def test_rough_wall_sticking(h):
    """Sticking: g_t' = -b_w g_t; the energy loss in the wall frame has its closed form."""
    after = h.rough()[:3]
    g_n, g_t = h.relative(*h.before())
    _, g_t_after = h.relative(*after)
    assert abs(g_t_after + h.b * g_t) <= TOL * h.vscale(h.before(), after)
    e0, e1 = h.frame_energy(*h.before()), h.frame_energy(*after)
    closed = -(1.0 - h.e**2) * g_n**2 / 2.0 - reduced(h.beta) * (1.0 - h.b**2) * g_t**2 / 2.0
    assert abs((e1 - e0) - closed) <= h.frame_energy_tol(after)


@PROPS
@given(approaching_wall_hits(b=st.floats(-1.0, 1.0, exclude_min=True)), st.floats(0.0, 0.999))
def test_rough_wall_sliding(h, fraction):
    g_n, g_t = h.relative(*h.before())
    assume(abs(g_n) > 1e-6 and abs(g_t) > 1e-6)
    p_stick = -reduced(h.beta) * (1.0 + h.b) * g_t
    h = replace(h, mu=fraction * abs(p_stick) / abs((1.0 + h.e) * g_n))
    after = h.rough()
    _, g_t_after = h.relative(*after[:3])
    limit = h.mu * abs(after[3])
    tol = TOL * h.vscale(h.before(), after[:3])
    assert check_walton(g_t, g_t_after, after[4], p_stick, limit, h.b, tol) == "slide"
    e0, e1 = h.frame_energy(*h.before()), h.frame_energy(*after[:3])
    assert e1 - e0 <= h.frame_energy_tol(after[:3])


@PROPS
@given(approaching_wall_hits(b=st.just(0.0), mu=st.just(INF)))
def test_rough_wall_type_a_leaves_no_slip(h):
    """Type A (b_w = 0): the disk surface moves with the wall after contact."""
    after = h.rough()[:3]
    _, g_t_after = h.relative(*after)
    assert abs(g_t_after) <= TOL * h.vscale(h.before(), after)


@PROPS
@given(
    wall_hits(wall_u=st.just(0.0), e=st.just(1.0), b=st.sampled_from([-1.0, 1.0]), mu=st.just(INF))
)
def test_rough_wall_elastic_limits_conserve_energy(h):
    """A stationary wall with e_w = 1 and b_w = -1 or +1 conserves the disk's kinetic energy."""
    u, v, w = h.rough()[:3]
    e0 = 0.5 * (h.u**2 + h.v**2) + 0.5 * h.beta * h.radius**2 * h.w**2
    e1 = 0.5 * (u * u + v * v) + 0.5 * h.beta * h.radius**2 * w * w
    assert abs(e1 - e0) <= TOL * (e0 + e1)


@PROPS
@given(wall_hits(e=st.just(1.0), b=st.just(1.0), mu=st.just(INF)))
def test_rough_wall_elastic_in_wall_frame(h):
    """For a moving wall the elastic limit conserves the energy measured in the wall's frame."""
    after = h.rough()[:3]
    e0, e1 = h.frame_energy(*h.before()), h.frame_energy(*after)
    assert abs(e1 - e0) <= h.frame_energy_tol(after)


@PROPS
@given(wall_hits())
def test_rough_wall_energy_never_increases_in_wall_frame(h):
    after = h.rough()[:3]
    e0, e1 = h.frame_energy(*h.before()), h.frame_energy(*after)
    assert e1 - e0 <= h.frame_energy_tol(after)


@PROPS
@given(wall_hits())
def test_rough_wall_conserves_angular_momentum_about_contact_point(h):
    """The wall impulse acts at the contact point r_c = r + R n, so (r - r_c) x v + I w about
    that (fixed) point is unchanged, whatever the regime and the wall velocity."""
    cx, cy = h.x + h.radius * h.nx, h.y + h.radius * h.ny
    ax, ay = h.x - cx, h.y - cy
    inertia = h.beta * h.radius**2

    def moment(u, v, w):
        return ax * v - ay * u + inertia * w

    after = h.rough()[:3]
    scale = (abs(h.x) + abs(h.y) + h.radius) * h.vscale(h.before(), after)
    assert abs(moment(*after) - moment(*h.before())) <= TOL * scale


@PROPS
@given(approaching_wall_hits())
def test_noslip_wall(h):
    """Type B: the centre takes the wall's tangential velocity, the spin is unchanged, the
    normal part rebounds with e_w exactly as for type A, and the returned impulse is the
    velocity change."""
    u, v, w, p_n, p_t = h.noslip()
    tol = TOL * h.vscale(h.before(), (u, v, w))
    assert w == h.w
    tx, ty = -h.ny, h.nx
    assert abs((u * tx + v * ty) - (h.wall_u * tx + h.wall_v * ty)) <= tol
    g_n, _ = h.relative(*h.before())
    g_n_after, _ = h.relative(u, v, w)
    assert abs(g_n_after + h.e * g_n) <= tol
    ua, va, _, pa_n, _ = h.rough()
    assert p_n == pa_n
    assert abs((u * h.nx + v * h.ny) - (ua * h.nx + va * h.ny)) <= tol
    assert abs((u - h.u) - (p_n * h.nx + p_t * tx)) <= tol
    assert abs((v - h.v) - (p_n * h.ny + p_t * ty)) <= tol


@PROPS
@given(approaching_wall_hits())
def test_noslip_wall_energy_and_angular_momentum(h):
    """Type B removes the centre's whole tangential kinetic energy relative to the wall (plus the
    normal loss), and, since the spin is left alone, the angular momentum about the contact point
    changes by exactly the moment -R P_t of its tangential impulse."""
    u, v, w, _, p_t = h.noslip()
    g_n, _ = h.relative(*h.before())
    slip = -(h.u - h.wall_u) * h.ny + (h.v - h.wall_v) * h.nx
    e0, e1 = h.frame_energy(*h.before()), h.frame_energy(u, v, w)
    closed = -(1.0 - h.e**2) * g_n**2 / 2.0 - slip**2 / 2.0
    assert abs((e1 - e0) - closed) <= h.frame_energy_tol((u, v, w))
    ax, ay = -h.radius * h.nx, -h.radius * h.ny  # centre relative to the contact point
    inertia = h.beta * h.radius**2
    d_moment = (ax * v - ay * u + inertia * w) - (ax * h.v - ay * h.u + inertia * h.w)
    assert abs(d_moment + h.radius * p_t) <= TOL * h.radius * h.vscale(h.before(), (u, v, w))
