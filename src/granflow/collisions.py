"""Collision rules for rough inelastic disks in two dimensions.

Each rule maps the velocities just before an instantaneous collision to those just after, by an
impulse at the contact point (the hard-disk approximation of section 2 of Campbell & Brennen
1985). The particle-particle rule is Walton's three-parameter model:

* normal restitution ``e`` in (0, 1]: the normal relative velocity at contact reverses and is
  scaled by ``e`` (the paper's epsilon_p);
* tangential restitution ``b`` in [-1, 1]: a sticking contact leaves the tangential relative
  velocity of the contact points at ``-b`` times its value; ``b = 0`` is the paper's "fully
  rough" disk (no relative slip after contact), ``b = -1`` a smooth disk, ``b = +1`` a perfectly
  rough elastic disk;
* Coulomb friction ``mu`` in [0, inf]: where the sticking impulse would leave the friction cone
  ``|P_t| <= mu |P_n|``, the contact slides and ``P_t = -mu |P_n| sign(g_t)``.

Geometry (DESIGN.md section 2): ``n`` is the unit vector from disk i to disk j,
``t = z x n = (-n_y, n_x)``, and the relative velocity of the contact points is
``g = v_i - v_j + R (w_i + w_j) t`` with ``g_n = g.n > 0`` when approaching. The impulse on i is
``J = P_n n + P_t t`` (minus it on j); both disks' spins change by ``R P_t / I``.

A contact force only pushes: every rule gives a pair (or a disk and a wall) that is not
approaching, ``g_n <= 0``, no impulse at all, so a grazing contact whose normal velocity has
changed sign in round-off is never pulled together (see :func:`pair_impulse`).

Wall rules (infinite mass, wall velocity ``V_w``; ``n`` from the disk centre to its contact
point): the normal part uses the wall restitution ``e_w``; type A is the fully rough wall (the
same tangential rule with the disk's own reduced mass), type B gives the disk centre the wall's
tangential velocity and leaves its spin unchanged (section 2 of the paper).

All functions are compiled scalar kernels: they are called from the event loop and, unchanged,
from the property tests.
"""

from __future__ import annotations

from granflow._jit import njit

__all__ = [
    "collide_pair",
    "collide_wall_noslip",
    "collide_wall_rough",
    "pair_energy_change",
    "pair_impulse",
    "wall_impulse_rough",
]


@njit
def pair_impulse(g_n, g_t, e, b, mu, beta):
    """Normal and tangential impulse (per unit mass) on disk i of a disk-disk collision.

    ``P_n = -(1 + e) g_n / 2`` makes ``g_n' = -e g_n``; the sticking impulse
    ``P_t = -(beta / (1 + beta)) (1 + b) g_t / 2`` makes ``g_t' = -b g_t`` (the factor
    ``beta / (1 + beta)`` is the effective mass of the contact point for the tangential
    direction, ``I = beta m R^2``). If ``|P_t| > mu |P_n|`` the contact slides and
    ``P_t = -mu |P_n| sign(g_t)``. Returns ``(P_n, P_t)`` in units of the disk mass ``m``.

    A contact force only pushes, so the normal impulse is repulsive, ``P_n <= 0``. A pair that
    is not approaching (``g_n <= 0``: separating, or exactly tangent; in the event loop a
    grazing pair whose ``g_n`` has changed sign in round-off) gets no impulse at all,
    ``P_n = P_t = 0``, instead of the attractive ``P_n > 0`` the formula would give. With
    finite ``mu`` this is what the Coulomb bound ``|P_t| <= mu |P_n| = 0`` demands. With
    ``mu = inf`` (the paper's fully rough disk, which always sticks) the bound says nothing,
    and the sticking rule would still impose ``g_t' = -b g_t`` on a contact that carries no
    normal force; that tangential impulse would be a force without a contact, so it is zero
    too. Either way the velocities are unchanged, the energy cannot grow and ``g_n' = g_n``.
    """
    # branch-free selects: the event loop calls this at every collision
    approaching = g_n > 0.0
    p_n = -0.5 * (1.0 + e) * g_n if approaching else 0.0
    p_t = -0.5 * (beta / (1.0 + beta)) * (1.0 + b) * g_t if approaching else 0.0
    # p_t = 0 here when not approaching, and 0 > mu * 0 is false even for mu = inf (nan)
    limit = mu * abs(p_n)
    if abs(p_t) > limit:
        p_t = -limit if g_t > 0.0 else limit
    return p_n, p_t


@njit
def collide_pair(ui, vi, wi, uj, vj, wj, nx, ny, radius, e, b, mu, beta):
    """Velocities after a collision of disks i and j touching along ``n = (nx, ny)`` (i to j).

    Returns ``(ui', vi', wi', uj', vj', wj', P_n, P_t, g_n, g_t)``; impulses per unit mass
    (:func:`pair_impulse`: zero for a pair that is not approaching, which keeps its velocities).
    Momentum is conserved exactly by construction (equal and opposite impulses), and so is
    angular momentum about any fixed point: the spin change ``R P_t / I`` of each disk balances
    the moment of its impulse about its own centre.
    """
    tx = -ny
    ty = nx
    gx = ui - uj
    gy = vi - vj
    g_n = gx * nx + gy * ny
    g_t = gx * tx + gy * ty + radius * (wi + wj)
    p_n, p_t = pair_impulse(g_n, g_t, e, b, mu, beta)
    jx = p_n * nx + p_t * tx
    jy = p_n * ny + p_t * ty
    dw = p_t / (beta * radius)
    return ui + jx, vi + jy, wi + dw, uj - jx, vj - jy, wj + dw, p_n, p_t, g_n, g_t


@njit
def pair_energy_change(g_n, g_t, p_n, p_t, beta):
    """Closed-form change of kinetic energy (per unit mass) of a disk-disk collision.

    With impulse ``J = m (P_n n + P_t t)`` on i and ``-J`` on j,
    ``dE/m = P_n g_n + P_n^2 + P_t g_t + P_t^2 (1 + beta) / beta``. For the sticking rule this is
    ``-(1 - e^2) g_n^2 / 4 - (beta / (1 + beta)) (1 - b^2) g_t^2 / 4``: zero for ``e = 1`` and
    ``b = +-1``.
    """
    return p_n * g_n + p_n * p_n + p_t * g_t + p_t * p_t * (1.0 + beta) / beta


@njit
def wall_impulse_rough(g_n, g_t, e_w, b_w, mu_w, beta):
    """Impulse (per unit mass) on a disk striking a rough (type-A) wall of infinite mass.

    ``P_n = -(1 + e_w) g_n`` makes ``g_n' = -e_w g_n``; the sticking impulse
    ``P_t = -(beta / (1 + beta)) (1 + b_w) g_t`` makes ``g_t' = -b_w g_t``; ``b_w = 0`` is the
    paper's type-A wall (zero slip between disk surface and wall after contact). Coulomb
    sliding as for disk pairs. A disk that is not approaching the wall (``g_n <= 0``) gets no
    impulse, for the reasons given in :func:`pair_impulse`.
    """
    approaching = g_n > 0.0
    p_n = -(1.0 + e_w) * g_n if approaching else 0.0
    p_t = -(beta / (1.0 + beta)) * (1.0 + b_w) * g_t if approaching else 0.0
    limit = mu_w * abs(p_n)
    if abs(p_t) > limit:
        p_t = -limit if g_t > 0.0 else limit
    return p_n, p_t


@njit
def collide_wall_rough(u, v, w, nx, ny, wall_u, wall_v, radius, e_w, b_w, mu_w, beta):
    """Type-A wall: velocities after a disk strikes a rough wall moving at ``(wall_u, wall_v)``.

    ``n = (nx, ny)`` points from the disk centre to its contact point, ``t = z x n``, and
    ``g = v + R w t - V_w``. Returns ``(u', v', w', P_n, P_t)`` (impulse on the disk per unit
    mass, along n and t); the wall receives minus that impulse.
    """
    tx = -ny
    ty = nx
    gx = u - wall_u
    gy = v - wall_v
    g_n = gx * nx + gy * ny
    g_t = gx * tx + gy * ty + radius * w
    p_n, p_t = wall_impulse_rough(g_n, g_t, e_w, b_w, mu_w, beta)
    return (
        u + p_n * nx + p_t * tx,
        v + p_n * ny + p_t * ty,
        w + p_t / (beta * radius),
        p_n,
        p_t,
    )


@njit
def collide_wall_noslip(u, v, w, nx, ny, wall_u, wall_v, e_w):
    """Type-B wall: the normal velocity rebounds with ``e_w`` and the disk centre takes the wall's
    tangential velocity; the spin is unchanged (section 2 of the paper).

    Returns ``(u', v', w', P_n, P_t)`` like :func:`collide_wall_rough`. A disk that is not
    approaching the wall (``g_n <= 0``) is left unchanged: without a contact force the wall
    cannot impose its tangential velocity either (see :func:`pair_impulse`).
    """
    tx = -ny
    ty = nx
    gx = u - wall_u
    gy = v - wall_v
    g_n = gx * nx + gy * ny
    approaching = g_n > 0.0
    p_n = -(1.0 + e_w) * g_n if approaching else 0.0
    p_t = -(gx * tx + gy * ty) if approaching else 0.0
    return u + p_n * nx + p_t * tx, v + p_n * ny + p_t * ty, w, p_n, p_t
