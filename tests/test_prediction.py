"""Property tests of event prediction: pair contact times and wall contact times.

``pair_contact_time(rx, ry, vx, vy, sigma2)`` takes the separation ``r`` and relative velocity
``v`` (both j minus i) and the squared contact distance ``sigma2 = (2R)^2``.

Round-off: ``f(t) = |r + v t|^2 - sigma^2`` evaluated in float64 carries an absolute error of a
few eps times ``S = |r|^2 + sigma^2 + |v t|^2``, and the stable root keeps the residual of the
predicted time within that (its error in the squared distance is bounded by about eps |r|^2
even at grazing incidence, where the root itself is ill-conditioned). Tolerances are therefore
``TOL * S`` on ``f`` with ``TOL = 1e-12``; on the time itself the residual converts through
``|f'(t)| = 2 sigma |v_n|`` (``v_n`` the normal closing speed at contact) and, near grazing, the
curvature ``|v|^2`` of ``f``.
"""

from __future__ import annotations

import math
import sys
from decimal import Decimal, localcontext
from fractions import Fraction

from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from granflow.prediction import NEVER, pair_contact_time, wall_contact_time

TOL = 1e-12
INF = math.inf
EPS = sys.float_info.epsilon

PROPS = settings(max_examples=300, deadline=None)

radii = st.floats(0.1, 10.0)
angles = st.floats(0.0, 2.0 * math.pi)
speeds = st.floats(-10.0, 10.0)
signs = st.sampled_from([-1.0, 1.0])


def _normal_range(lo, hi):
    """Floats in [lo, hi] that are zero or at least 1e-100 in size, so that no product or square
    underflows (gradual underflow is not relative round-off)."""
    return st.floats(lo, hi).filter(lambda z: z == 0.0 or abs(z) >= 1e-100)


# components for the exact-arithmetic and exact-scaling tests
components = _normal_range(-5.0, 5.0)
velocities = _normal_range(-10.0, 10.0)
lengths = _normal_range(-50.0, 50.0)
# positive distances to a wall; subnormal ones are excluded, as distance / speed underflows there
distances = st.floats(0.0, 100.0, exclude_min=True, allow_subnormal=False)


def residual(rx, ry, vx, vy, sigma2, t):
    """``|r + v t|^2 - sigma^2`` and its round-off scale ``S``."""
    x, y = rx + vx * t, ry + vy * t
    scale = rx * rx + ry * ry + sigma2 + (vx * vx + vy * vy) * t * t
    return x * x + y * y - sigma2, scale


def time_tolerance(scale, sigma, v_n, v2):
    """Error in a root of f implied by a residual TOL * scale: the solution d of
    ``2 sigma v_n d + v2 d^2 = TOL * scale`` (linear away from grazing, square-root near it)."""
    a = 2.0 * sigma * v_n
    c = TOL * scale
    return 2.0 * c / (a + math.sqrt(a * a + 4.0 * v2 * c))


def check_contact(rx, ry, vx, vy, sigma2, dt):
    """dt is a first contact: distance sigma at dt, approaching there, apart at dt / 2."""
    assert 0.0 < dt < INF
    f, scale = residual(rx, ry, vx, vy, sigma2, dt)
    assert abs(f) <= TOL * scale
    # approaching at contact (entry, not exit): (r + v dt).v < 0 up to round-off
    v2 = vx * vx + vy * vy
    closing = (rx + vx * dt) * vx + (ry + vy * dt) * vy
    assert closing <= TOL * math.sqrt(scale * v2)
    # first contact: f(dt/2) = v^2 (dt/2) (t_2 - dt/2) >= v^2 dt^2 / 4 for the smaller root
    f_half, scale_half = residual(rx, ry, vx, vy, sigma2, 0.5 * dt)
    margin = 0.25 * v2 * dt * dt
    assert f_half >= margin - TOL * (scale + scale_half)
    if margin > TOL * (scale + scale_half):
        assert f_half > 0.0


@st.composite
def approaches(draw):
    """A pair that touches at a known time dt0 with normal closing speed v_n > 0.

    The contact direction m, the angle of v to -m (cos_a >= 1e-4, so that round-off in r cannot
    turn a grazing hit into a miss), the speed and the distance travelled before contact (in
    units of sigma) are drawn; r is set back from contact along v.
    """
    radius = draw(radii)
    sigma = 2.0 * radius
    theta = draw(angles)
    mx, my = math.cos(theta), math.sin(theta)
    cos_a = draw(st.floats(1e-4, 1.0))
    sin_a = draw(signs) * math.sqrt(1.0 - cos_a * cos_a)
    speed = draw(st.floats(1e-3, 10.0))
    travel = draw(st.floats(1e-9, 10.0)) * sigma
    vx = speed * (-cos_a * mx - sin_a * my)
    vy = speed * (-cos_a * my + sin_a * mx)
    dt0 = travel / speed
    rx = sigma * mx - vx * dt0
    ry = sigma * my - vy * dt0
    return rx, ry, vx, vy, sigma, dt0, speed * cos_a


@PROPS
@given(approaches())
def test_pair_contact_time_reaches_first_contact(case):
    rx, ry, vx, vy, sigma, dt0, v_n = case
    sigma2 = sigma * sigma
    dt = pair_contact_time(rx, ry, vx, vy, sigma2)
    check_contact(rx, ry, vx, vy, sigma2, dt)
    _, scale = residual(rx, ry, vx, vy, sigma2, dt0)
    v2 = vx * vx + vy * vy
    assert abs(dt - dt0) <= TOL * dt0 + time_tolerance(scale, sigma, v_n, v2)


@PROPS
@given(angles, st.floats(1.0, 1.01), st.integers(-256, 256), st.integers(-256, 256))
def test_pair_contact_time_is_accurate_close_to_contact(theta, rho, p, q):
    """A hair's breadth from contact the time keeps full relative accuracy (no cancellation).

    r = (X, Y) / 2^10 and v = (P, Q) / 2^4 with small integers, sigma = 1: then |r|^2, b, |v|^2,
    the gap and disc are all computed exactly in float64, so the only rounding left is in the
    square root, one addition and one division, and the result must agree with the exact root
    to a few ulps (16 eps allowed), however small the gap. The textbook root
    (-b - sqrt(disc)) / |v|^2 loses about eps b^2 / (|v|^2 gap) to cancellation here.
    """
    big_x = round(1024.0 * rho * math.cos(theta))
    big_y = round(1024.0 * rho * math.sin(theta))
    assume(big_x * big_x + big_y * big_y > 2**20)  # apart
    rx, ry = big_x / 1024.0, big_y / 1024.0
    vx, vy = p / 16.0, q / 16.0
    if rx * vx + ry * vy > 0.0:
        vx, vy = -vx, -vy
    b = Fraction(rx) * Fraction(vx) + Fraction(ry) * Fraction(vy)
    gap = Fraction(rx) ** 2 + Fraction(ry) ** 2 - 1
    disc = b * b - (Fraction(vx) ** 2 + Fraction(vy) ** 2) * gap
    assume(b < 0 and disc > 0)
    dt = pair_contact_time(rx, ry, vx, vy, 1.0)
    with localcontext() as ctx:
        ctx.prec = 60
        exact = (Decimal(gap.numerator) / Decimal(gap.denominator)) / (
            (Decimal(disc.numerator) / Decimal(disc.denominator)).sqrt()
            - Decimal(b.numerator) / Decimal(b.denominator)
        )
        error = abs(Decimal(dt) - exact) / exact
    assert error <= Decimal(16 * EPS)


@PROPS
@given(approaches(), st.floats(0.0, 0.9))
def test_pair_contact_time_is_consistent_along_the_path(case, s):
    """Re-predicting after moving both disks part of the way gives the same contact instant."""
    rx, ry, vx, vy, sigma, _, v_n = case
    sigma2 = sigma * sigma
    dt = pair_contact_time(rx, ry, vx, vy, sigma2)
    step = s * dt
    qx, qy = rx + vx * step, ry + vy * step
    rest = pair_contact_time(qx, qy, vx, vy, sigma2)
    _, scale = residual(rx, ry, vx, vy, sigma2, dt)
    v2 = vx * vx + vy * vy
    tol = TOL * dt + 2.0 * time_tolerance(scale, sigma, v_n, v2)
    assert rest < INF
    assert abs((step + rest) - dt) <= tol


@PROPS
@given(radii, angles, st.floats(0.0, 10.0), speeds, speeds)
@example(1.0, 0.0, 0.5, 0.0, 0.0)  # at rest
@example(1.0, 0.0, 0.0, 1.0, 0.0)  # coincident centres
def test_pair_separating_is_never_predicted(radius, theta, rho, vx, vy):
    """b = r.v >= 0 (separating or at rest), even when overlapping: never a contact."""
    sigma = 2.0 * radius
    rx, ry = rho * sigma * math.cos(theta), rho * sigma * math.sin(theta)
    if rx * vx + ry * vy < 0.0:
        vx, vy = -vx, -vy  # negates b exactly
    assert rx * vx + ry * vy >= 0.0
    assert pair_contact_time(rx, ry, vx, vy, sigma * sigma) == NEVER == INF


@PROPS
@given(radii, angles, st.floats(0.0, 10.0))
def test_pair_moving_tangentially_is_never_predicted(radius, theta, rho):
    """v perpendicular to r (b = 0 exactly), overlapping or not: never a contact."""
    sigma = 2.0 * radius
    rx, ry = rho * sigma * math.cos(theta), rho * sigma * math.sin(theta)
    vx, vy = -ry, rx  # b = -(rx ry) + (ry rx) = 0 in floating point too
    assert rx * vx + ry * vy == 0.0
    assert pair_contact_time(rx, ry, vx, vy, sigma * sigma) == INF


@PROPS
@given(radii, angles, st.floats(1e-3, 1.0 - 1e-9), speeds, speeds)
@example(1.0, 0.0, 1.0, -1.0, 0.0)  # exactly at contact: gap = sigma^2 - sigma2 = 0
def test_pair_approaching_overlap_collides_now(radius, theta, rho, vx, vy):
    sigma = 2.0 * radius
    rx, ry = rho * sigma * math.cos(theta), rho * sigma * math.sin(theta)
    b = rx * vx + ry * vy
    assume(b != 0.0)
    if b > 0.0:
        vx, vy = -vx, -vy
    assert rx * rx + ry * ry <= sigma * sigma
    assert pair_contact_time(rx, ry, vx, vy, sigma * sigma) == 0.0


@PROPS
@given(radii, angles, st.floats(1.001, 10.0), st.floats(1e-2, 100.0), st.floats(1e-3, 10.0))
def test_pair_that_misses_is_never_predicted(radius, theta, h, length, speed):
    """Approaching (b < 0) with impact parameter h sigma > sigma: disc < 0, no contact."""
    sigma = 2.0 * radius
    ux, uy = math.cos(theta), math.sin(theta)
    rx = sigma * (-length * ux - h * uy)
    ry = sigma * (-length * uy + h * ux)
    vx, vy = speed * ux, speed * uy
    assert rx * vx + ry * vy < 0.0
    assert pair_contact_time(rx, ry, vx, vy, sigma * sigma) == INF


@PROPS
@given(radii, components, components, velocities, velocities)
@example(1.0, 0.0, 0.0, 0.0, 0.0)
def test_pair_contact_time_generic(radius, ax, ay, vx, vy):
    """Arbitrary r and v: the answer agrees with the exact (rational) geometry wherever the
    geometry is decided beyond round-off, and a finite positive answer is always a first
    contact."""
    sigma = 2.0 * radius
    sigma2 = sigma * sigma
    rx, ry = ax * sigma, ay * sigma
    dt = pair_contact_time(rx, ry, vx, vy, sigma2)
    assert dt >= 0.0  # never negative, never nan

    fr = [Fraction(z) for z in (rx, ry, vx, vy, sigma2)]
    b = fr[0] * fr[2] + fr[1] * fr[3]
    r2 = fr[0] ** 2 + fr[1] ** 2
    v2 = fr[2] ** 2 + fr[3] ** 2
    gap = r2 - fr[4]
    cross2 = r2 * v2 - b * b  # |r x v|^2 = closest-approach distance^2 times v^2
    tol_b = TOL * math.sqrt(float(r2 * v2))
    tol_gap = TOL * float(r2 + fr[4])
    tol_cross = TOL * float((r2 + fr[4]) * v2)

    separating = b > tol_b
    approaching = b < -tol_b
    overlapping = gap < -tol_gap
    apart = gap > tol_gap
    misses = cross2 > fr[4] * v2 + tol_cross
    hits = cross2 < fr[4] * v2 - tol_cross

    if separating:
        assert dt == INF
    if approaching and overlapping:
        assert dt == 0.0
    if approaching and apart and misses:
        assert dt == INF
    if approaching and apart and hits:
        check_contact(rx, ry, vx, vy, sigma2, dt)
    # whatever was returned is consistent with the geometry up to round-off
    if dt == 0.0:
        assert not separating and not apart
    elif dt == INF:
        assert not (approaching and (overlapping or (apart and hits)))
    else:
        assert not separating and not overlapping and not misses
        f, scale = residual(rx, ry, vx, vy, sigma2, dt)
        assert abs(f) <= TOL * scale


@PROPS
@given(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0), speeds, speeds, radii)
def test_pair_contact_time_exchange_symmetry(rx, ry, vx, vy, radius):
    """Relabelling i <-> j negates r and v and must give the identical time."""
    sigma2 = (2.0 * radius) ** 2
    assert pair_contact_time(-rx, -ry, -vx, -vy, sigma2) == pair_contact_time(
        rx, ry, vx, vy, sigma2
    )


@PROPS
@given(
    lengths,
    lengths,
    velocities,
    velocities,
    radii,
    st.integers(-8, 8),
    st.integers(-8, 8),
)
def test_pair_contact_time_scales_exactly(rx, ry, vx, vy, radius, k, m):
    """Lengths times 2^k and velocities times 2^m multiply the time by 2^(k - m), exactly (all
    operations are exact under power-of-two scaling)."""
    sigma2 = (2.0 * radius) ** 2
    dt = pair_contact_time(rx, ry, vx, vy, sigma2)
    lk, vm = 2.0**k, 2.0**m
    scaled = pair_contact_time(rx * lk, ry * lk, vx * vm, vy * vm, sigma2 * lk * lk)
    assert scaled == dt * 2.0 ** (k - m)


# ----------------------------------------------------------------------------------------------
# walls


@PROPS
@given(distances, st.floats(1e-6, 10.0))
def test_wall_contact_time_reaches_the_wall(distance, speed):
    dt = wall_contact_time(distance, speed)
    assert 0.0 < dt < INF
    assert abs(distance - speed * dt) <= TOL * distance
    assert distance - speed * (0.5 * dt) > 0.0  # still apart half-way: first contact


@PROPS
@given(radii, st.floats(0.0, 1.0, exclude_min=True, exclude_max=True), speeds, st.booleans())
def test_wall_contact_time_in_the_cell(radius, frac, v, lower):
    """A disk between walls at y = 0 and y = H: moving by the predicted dt puts its surface on
    the wall it heads for (lower: y - R = 0, upper: y + R = H); heading away: never."""
    height = 10.0 * radius + 5.0
    y = radius + frac * (height - 2.0 * radius)
    distance, speed = (y - radius, -v) if lower else (height - radius - y, v)
    dt = wall_contact_time(distance, speed)
    if speed <= 0.0:
        assert dt == INF
        return
    assume(speed >= 1e-6)
    assert dt < INF
    assert (dt == 0.0) == (distance <= 0.0)
    y_end = y + v * dt
    if lower:
        assert abs(y_end - radius) <= TOL * (y + radius)
    else:
        assert abs(y_end + radius - height) <= TOL * height


@PROPS
@given(st.floats(-10.0, 100.0), st.floats(-10.0, 0.0))
def test_wall_moving_away_is_never_predicted(distance, speed):
    """speed <= 0 (receding or parallel), even if already touching or overlapping."""
    assert wall_contact_time(distance, speed) == INF


@PROPS
@given(st.floats(-10.0, 0.0), st.floats(0.0, 10.0, exclude_min=True))
def test_wall_touching_and_approaching_collides_now(distance, speed):
    assert wall_contact_time(distance, speed) == 0.0


@PROPS
@given(distances, st.floats(1e-6, 10.0), st.floats(0.0, 0.9))
def test_wall_contact_time_is_consistent_along_the_path(distance, speed, s):
    dt = wall_contact_time(distance, speed)
    step = s * dt
    rest = wall_contact_time(distance - speed * step, speed)
    assert abs((step + rest) - dt) <= TOL * dt
