"""Theoretical curves that Campbell & Brennen (1985) compare their simulations with.

Everything here is a plain, vectorised numpy/scipy function of float64 arrays; nothing is
compiled. The functions fall into five groups.

1. Velocity distributions (paper section 4): :func:`maxwellian_x` (eq. 6, the 2-D
   translational Maxwellian of the scaled speed X), :func:`maxwellian_component` (one
   velocity component scaled by its own rms), :func:`maxwellian_total` (translational plus
   rotational, three quadratic degrees of freedom) and the general :func:`maxwellian_chi`.
2. The collision-angle curves of Savage & Jeffrey (1981) as the paper prints them (section 6):
   :func:`savage_jeffrey_g` (eq. 9) and :func:`savage_jeffrey_p` (eq. 10), plus
   :func:`shear_collision_angle_pdf`, the collision-frequency distribution derived here from
   the same assumptions (it differs from the printed eq. 10 by a factor sqrt(pi/2), see there).
3. Jenkins & Savage (1983), smooth nearly elastic spheres in simple shear, collisional
   transport only (section 5, figures 6, 10-12): :func:`jenkins_savage_g0`,
   :func:`jenkins_savage_temperature`, :func:`jenkins_savage_fyy`, :func:`jenkins_savage_fxy`,
   :func:`jenkins_savage_friction`, :func:`jenkins_savage_s_prime`, with :func:`nu_3d` (eq. 8)
   to map the 2-D solid fraction onto the 3-D one (note there: the printed eq. 8 is off by a
   factor pi from the paper's own definition; the definition is used).
4. A 2-D kinetic theory of smooth inelastic disks in steady simple shear, kinetic plus
   collisional stresses, the comparison the paper could not make:
   :func:`kinetic_theory_2d_simple_shear` (Garzo & Dufty 1999 at d = 2; reduces to the 2-D
   Enskog dense gas of Gass 1971 as e -> 1).
5. The equation of state of elastic hard disks, used to validate the engine:
   :func:`henderson_g0`, :func:`luding_g0`, :func:`hard_disk_compressibility` (Henderson 1975,
   Luding 2001, and a virial series with the exact B2-B10) and :func:`hard_disk_pressure`.

Conventions
-----------
Dimensionless stresses follow eq. (7) of the paper: ``f_ij = sigma_ij* / (rho_p R^2 gamma^2)``
with ``gamma = du/dy`` the shear rate, ``R`` the particle radius and ``rho_p`` the particle's
own density (mass per area, ``m / (pi R^2)``, for the disks; mass per volume for the spheres
of Jenkins & Savage). ``sigma = 2R`` is the particle diameter.

Temperatures. The paper's ``T`` (eq. 2) is the sum ``<u'^2> + <v'^2> + beta R^2 <w'^2>`` and
``S' = 2R|du/dy| / (<u'^2> + <v'^2>)^(1/2)`` (eq. 5) uses the translational part. Kinetic
theories instead use a temperature per degree of freedom, ``T_1 = <C^2>/d`` (``d`` = 2 for disks,
3 for spheres; a mass per particle is divided out). For an isotropic distribution
``<u'^2> = <v'^2> = T_1`` in both cases, so ``S' = sigma gamma / (2 T_1)^(1/2)``: the ratio of
the mean velocity difference across one diameter to the rms relative velocity of two particles
along their line of centres. That is how every ``S'`` below is computed.

Collision angle. ``theta`` is the angle of the line of centres to +x, counted
counterclockwise and folded into (-pi/2, pi/2]; all angular curves here are pi-periodic, so
any real ``theta`` is accepted. With ``du/dy > 0`` a disk runs into the slower disks ahead of and
below it and is hit by the faster ones behind and above it: the line of centres then runs from
upper left to lower right, i.e. ``-pi/2 < theta < 0`` counterclockwise. The printed eqs. (9)
and (10) peak there (at ``theta = -pi/4``). The paper's text (section 6, figure 13b) calls the
same collisions "0 < theta < pi/2", which is what a clockwise angle gives (with the printed
formulas the text and eqs. 9-10 cannot both hold for one sense of theta); pass
``clockwise=True`` to evaluate the curves in that convention.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "SimpleShearState",
    "hard_disk_compressibility",
    "hard_disk_pressure",
    "henderson_g0",
    "jenkins_savage_friction",
    "jenkins_savage_fxy",
    "jenkins_savage_fyy",
    "jenkins_savage_g0",
    "jenkins_savage_s_prime",
    "jenkins_savage_temperature",
    "kinetic_theory_2d_simple_shear",
    "luding_g0",
    "maxwellian_chi",
    "maxwellian_component",
    "maxwellian_total",
    "maxwellian_x",
    "nu_3d",
    "savage_jeffrey_g",
    "savage_jeffrey_p",
    "shear_collision_angle_pdf",
]

SQRT2 = math.sqrt(2.0)
SQRT_PI = math.sqrt(math.pi)

#: Close packing of disks (hexagonal), pi / (2 sqrt 3).
NU_CLOSE_PACKED_2D = math.pi / (2.0 * math.sqrt(3.0))


def _f64(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _out(x: np.ndarray):
    """Return a 0-d result as a numpy float64 scalar, anything else as an array."""
    x = np.asarray(x, dtype=np.float64)
    return x[()] if x.ndim == 0 else x


# ---------------------------------------------------------------------------------------------
# 1. Maxwellian distributions (paper section 4)
# ---------------------------------------------------------------------------------------------


def maxwellian_chi(x, dof: int):
    r"""Distribution of a scaled speed with ``dof`` Maxwellian quadratic degrees of freedom.

    If ``q_1..q_k`` (``k = dof``) are independent Gaussian fluctuations, each of variance
    ``T/k``, and ``X^2 = (q_1^2 + ... + q_k^2) / T`` (so ``<X^2> = 1``), then ``k X^2`` is
    chi-squared with ``k`` degrees of freedom and

        f_k(X) = 2 (k/2)^(k/2) / Gamma(k/2) * X^(k-1) * exp(-k X^2 / 2),    X >= 0,

    normalised on [0, inf), with mean ``<X> = sqrt(2/k) Gamma((k+1)/2) / Gamma(k/2)``.
    ``k = 2`` is eq. (6) of the paper (:func:`maxwellian_x`), ``k = 3`` the 'total'
    distribution (:func:`maxwellian_total`), ``k = 1`` the half-normal distribution of ``|c|``.
    (Standard result: a chi distribution with ``k`` degrees of freedom, rescaled by
    ``1/sqrt(k)``.) Zero for ``X < 0``.
    """
    from scipy.special import gammaln

    k = int(dof)
    if k < 1:
        raise ValueError(f"dof must be a positive integer, got {dof!r}")
    x = _f64(x)
    xp = np.where(x > 0.0, x, 0.0)
    log_norm = math.log(2.0) + 0.5 * k * math.log(0.5 * k) - float(gammaln(0.5 * k))
    with np.errstate(divide="ignore"):
        f = np.exp(log_norm - 0.5 * k * xp**2) * xp ** (k - 1)
    return _out(np.where(x >= 0.0, f, 0.0))


def maxwellian_x(x):
    r"""2-D Maxwellian of the scaled translational speed, eq. (6) of the paper.

    With ``X^2 = ((u - <u>)^2 + v^2) / (<u'^2> + <v'^2>)`` (eq. 6) and a Maxwellian of equal
    component variances,

        f(X) = 2 X exp(-X^2),    X >= 0,

    normalised on [0, inf); ``<X> = sqrt(pi)/2``, ``<X^2> = 1``. (This is the
    "two-dimensional Maxwellian" of section 4, which "has a slightly different shape from its
    familiar three-dimensional counterpart".) Zero for ``X < 0``.
    """
    x = _f64(x)
    return _out(np.where(x >= 0.0, 2.0 * x * np.exp(-(x**2)), 0.0))


def maxwellian_component(c):
    r"""Maxwellian distribution of one velocity component scaled by its own rms.

    For ``c = u' / <u'^2>^(1/2)`` (or ``v'``, or ``w'``), the Maxwell-Boltzmann distribution is
    the unit normal density

        f(c) = exp(-c^2 / 2) / sqrt(2 pi),    -inf < c < inf,

    the "individual velocity components" distribution mentioned in section 4 (measured in
    Campbell 1982). Mean 0, variance 1.
    """
    c = _f64(c)
    return _out(np.exp(-0.5 * c**2) / math.sqrt(2.0 * math.pi))


def maxwellian_total(x):
    r"""'Total' Maxwellian: translational plus rotational fluctuations of a disk.

    With ``X^2 = (u'^2 + v'^2 + beta R^2 w'^2) / T`` and ``T`` the paper's total temperature
    (eq. 2), a Maxwellian with equipartition (each of the three quadratic degrees of freedom
    carrying ``T/3``) gives ``3 X^2`` chi-squared with 3 degrees of freedom, i.e.

        f(X) = 3 sqrt(6/pi) X^2 exp(-3 X^2 / 2),    X >= 0,

    normalised on [0, inf), ``<X^2> = 1``, ``<X> = sqrt(8/(3 pi))`` (derived here from
    :func:`maxwellian_chi` with ``k = 3``). The paper finds the temperature *not* equally
    partitioned (figure 7), so measured 'total' distributions are expected to deviate from
    this curve even when each component is Gaussian.
    """
    return maxwellian_chi(x, 3)


# ---------------------------------------------------------------------------------------------
# 2. Collision-angle distributions (paper section 6, Savage & Jeffrey 1981)
# ---------------------------------------------------------------------------------------------


def _shear_argument(theta, s_prime, clockwise: bool) -> np.ndarray:
    """``a = S' sin(theta) cos(theta)`` in the counterclockwise convention."""
    theta = _f64(theta)
    if clockwise:
        theta = -theta
    return _f64(s_prime) * np.sin(theta) * np.cos(theta)


def savage_jeffrey_g(theta, s_prime, *, clockwise: bool = False):
    r"""Collision pair-distribution function of Savage & Jeffrey (1981), eq. (9) of the paper.

        g(theta) = (1/pi) erfc(2^(-1/2) S' cos(theta) sin(theta)),

    "after conversion to two dimensions and normalizing" (paper section 6): since erf is odd
    and ``sin(theta)cos(theta)`` is odd in theta, the integral over (-pi/2, pi/2] is exactly 1
    for every ``S'``. At ``S' = 0`` it is the uniform ``1/pi``. With the counterclockwise
    ``theta`` of this module and ``du/dy > 0`` it is largest at ``theta = -pi/4`` (the
    compressional quadrant, where particles pile up); ``clockwise=True`` measures theta the
    other way, as the paper's text does (peak at ``+pi/4``). ``S'`` as eq. (5).
    """
    from scipy.special import erfc

    a = _shear_argument(theta, s_prime, clockwise)
    return _out(erfc(a / SQRT2) / math.pi)


def _sj_p_unnormalised(theta, s, s_prime, clockwise: bool):
    from scipy.special import erfc

    a_s = _shear_argument(theta, s, clockwise)
    a = _shear_argument(theta, s_prime, clockwise)
    return erfc(a_s / SQRT2) * (np.exp(-0.5 * a**2) - a * erfc(a / SQRT2))


def _inverse_integral(density, *args) -> float:
    """1 / integral of ``density(theta, *args)`` over (-pi/2, pi/2]: the normalising
    constant of an angular distribution."""
    from scipy.integrate import quad

    integral, _ = quad(
        lambda t: float(density(t, *args)),
        -0.5 * math.pi,
        0.5 * math.pi,
        epsabs=1e-13,
        epsrel=1e-12,
        limit=200,
    )
    return 1.0 / integral


@lru_cache(maxsize=1024)
def _sj_p_norm(s: float, s_prime: float) -> float:
    return _inverse_integral(_sj_p_unnormalised, s, s_prime, False)


def savage_jeffrey_p(theta, s, s_prime, *, clockwise: bool = False):
    r"""Collision-angle distribution ``P(theta)``, eq. (10) of the paper, exactly as printed.

        P(theta) = A erfc(2^(-1/2) S sin(theta)cos(theta))
                   * [exp(-S'^2 sin^2(theta)cos^2(theta) / 2)
                      - S' sin(theta)cos(theta) erfc(2^(-1/2) S' sin(theta)cos(theta))],

    with ``A = A(S, S')`` the constant that makes the integral over (-pi/2, pi/2] equal to 1,
    computed here with ``scipy.integrate.quad`` (and cached). The paper prints ``S`` (eq. 4,
    with the rotational temperature) in the first erfc and ``S'`` (eq. 5) elsewhere; both are
    arguments here. Since the first factor is the pair function ``g(theta)`` of eq. (9), which
    uses ``S'``, the ``S`` is probably a misprint: pass ``s=None`` to use ``s = s_prime``.

    At ``S' = S = 0``, ``P = 1/pi``. For ``S, S' > 0`` both factors decrease with
    ``sin(theta)cos(theta)``, so in the counterclockwise convention the peak is at
    ``theta = -pi/4``; ``clockwise=True`` gives the paper's text convention (peak at
    ``+pi/4``, "preferred collision angles in the range 0 < theta < pi/2").

    Note: for a Maxwellian with the pair function (9), the collision frequency at angle
    theta is proportional to ``g(theta) <(g_12 . k)^+>``, which gives the bracket with a
    factor ``sqrt(pi/2)`` on its second term (see :func:`shear_collision_angle_pdf`). The
    printed form is kept here because it is the curve the paper draws.

    ``s`` and ``s_prime`` may be arrays broadcastable against ``theta``.
    """
    if s is None:
        s = s_prime
    theta, s_arr, sp_arr = np.broadcast_arrays(_f64(theta), _f64(s), _f64(s_prime))
    norm = np.vectorize(_sj_p_norm, otypes=[np.float64])(s_arr, sp_arr)
    return _out(norm * _sj_p_unnormalised(theta, s_arr, sp_arr, clockwise))


def _flux_unnormalised(theta, s_prime, clockwise: bool):
    from scipy.special import erfc

    a = _shear_argument(theta, s_prime, clockwise)
    e = erfc(a / SQRT2)
    return e * (np.exp(-0.5 * a**2) - math.sqrt(0.5 * math.pi) * a * e)


@lru_cache(maxsize=1024)
def _flux_norm(s_prime: float) -> float:
    return _inverse_integral(_flux_unnormalised, s_prime, False)


def shear_collision_angle_pdf(theta, s_prime, *, clockwise: bool = False):
    r"""Collision-angle distribution in uniform shear, derived from Savage & Jeffrey's model.

    Derivation (done here; same assumptions as eqs. 9-10). Take disk 1 at the origin and
    disk 2 in contact at ``sigma k``, ``k = (cos theta, sin theta)``, in the mean flow
    ``u = gamma y``. The velocity of 1 relative to 2 is
    ``g_12 = -gamma sigma sin(theta) e_x + (C_1 - C_2)``; the disks approach when
    ``g_12 . k > 0``. For a 2-D Maxwellian with ``<u'^2> = <v'^2> = T'/2``
    (``T' = <u'^2> + <v'^2>``), ``(C_1 - C_2) . k`` is Gaussian with variance ``T'``, so
    ``g_12 . k = T'^(1/2) (Z - a)`` with ``Z`` a unit normal and
    ``a = S' sin(theta) cos(theta)``, ``S'`` as eq. (5). The collision rate at angle theta is
    the contact pair density (eq. 9) times the mean approach speed,
    ``<(Z - a)^+> = phi(a) - a Q(a)`` (``phi``, ``Q`` the normal density and tail), hence

        P(theta) = A erfc(a / sqrt 2) [exp(-a^2/2) - sqrt(pi/2) a erfc(a / sqrt 2)],

    normalised on (-pi/2, pi/2]. This is the printed eq. (10) with ``S = S'`` except for the
    factor ``sqrt(pi/2)`` on the second term of the bracket (the printed form lacks it; at
    ``S' = 1`` the two peaks differ by about 6 %). Peak at ``theta = -pi/4``
    counterclockwise (``+pi/4`` with ``clockwise=True``).
    """
    theta, sp_arr = np.broadcast_arrays(_f64(theta), _f64(s_prime))
    norm = np.vectorize(_flux_norm, otypes=[np.float64])(sp_arr)
    return _out(norm * _flux_unnormalised(theta, sp_arr, clockwise))


# ---------------------------------------------------------------------------------------------
# 3. Jenkins & Savage (1983): smooth, nearly elastic spheres, collisional transport only
# ---------------------------------------------------------------------------------------------


def nu_3d(nu, *, as_printed: bool = False):
    r"""Equivalent 3-D solid fraction of the paper's comparisons with spheres (eq. 8).

    The paper (section 5) chooses ``nu_3D`` so that the mean 3-D interparticle spacing
    ``C = (4 pi / (3 nu_3D))^(1/3) R`` equals the mean 2-D spacing ``C = (pi / nu)^(1/2) R``.
    Solving that equality (derived here):

        nu_3D = (4 pi / 3) (nu / pi)^(3/2) = 4 / (3 pi^(1/2)) nu^(3/2)        (default)

    Eq. (8) as printed reads ``nu_3D = 4 / (3 pi^(3/2)) nu^(3/2)``, smaller by a factor pi,
    which does not satisfy the stated equality. The equal-spacing form is the default because
    it is the paper's definition and the only one that gives sensible comparisons: it maps
    hexagonal close packing of disks, ``pi / (2 sqrt 3) = 0.9069``, onto ``nu_3D = 0.650``,
    the random close packing of spheres where the Jenkins & Savage stresses diverge, and the
    densest simulation (nu = 0.76) onto 0.50, the range of the Savage & Sayed experiments
    (the printed form would give 0.16, a dilute gas of spheres). ``as_printed=True`` returns
    the printed form.
    """
    nu = _f64(nu)
    coefficient = 4.0 / (3.0 * math.pi**1.5) if as_printed else 4.0 / (3.0 * SQRT_PI)
    return _out(coefficient * nu**1.5)


def jenkins_savage_g0(nu3d, nu_max: float = 0.65):
    r"""Radial distribution at contact used with the Jenkins & Savage theory.

        g0(nu) = 1 / (1 - (nu / nu_max)^(1/3)).

    This is the form of Ogawa, Umemura & Oshima (1980) adopted by Jenkins & Savage (1983);
    it equals ``1 + lambda`` with Bagnold's (1954) linear concentration
    ``lambda = 1 / ((nu_max/nu)^(1/3) - 1)``, so it diverges at the packing ``nu_max`` where
    Bagnold's stresses diverge (0.65, about random close packing of spheres, by default).
    Chosen over Carnahan-Starling because it is the form of the theory the paper plots; it
    tends to 1 as ``nu -> 0`` but only as ``1 + (nu/nu_max)^(1/3)``, unlike the exact
    ``1 + 5 nu/2`` of hard spheres.
    """
    nu3d = _f64(nu3d)
    return _out(1.0 / (1.0 - np.cbrt(nu3d / nu_max)))


def jenkins_savage_temperature(e):
    r"""Temperature of Jenkins & Savage (1983) in simple shear, scaled: ``T_3 / (R du/dy)^2``.

    ``T_3 = <C^2>/3`` is their one-component temperature, so for their isotropic Maxwellian
    ``<u'^2> = <v'^2> = T_3`` (the paper's ``<u'^2> + <v'^2>`` is ``2 T_3``).

    Derivation (collisional transport with a Maxwellian single-particle distribution; the
    dense-gas results of Jenkins & Savage 1983, equal to the Maxwellian collisional terms of
    Lun, Savage, Jeffrey & Chepurniy 1984 as e -> 1; ``sigma = 2R``):

        shear viscosity     mu    = (4 / (5 sqrt(pi))) (1 + e) rho_p sigma nu^2 g0 T_3^(1/2)
        dissipation rate    Gamma = (12 / sqrt(pi)) (1 - e^2) rho_p nu^2 g0 T_3^(3/2) / sigma

    In uniform simple shear there is no conduction, so the shear work balances the
    dissipation, ``mu gamma^2 = Gamma``; the factor ``(1 + e) nu^2 g0`` cancels and

        T_3 = sigma^2 gamma^2 / (15 (1 - e)),    i.e.   T_3 / (R gamma)^2 = 4 / (15 (1 - e)).

    (To lowest order in ``1 - e``, the order of the Jenkins & Savage theory, ``1 + e -> 2`` in
    ``mu`` and ``1 - e^2 -> 2 (1 - e)``; the result is the same.)
    Infinite at ``e = 1``: an elastic gas has no steady shear state.
    """
    e = _f64(e)
    with np.errstate(divide="ignore"):
        return _out(4.0 / (15.0 * (1.0 - e)))


def jenkins_savage_s_prime(e):
    r"""``S'`` predicted by Jenkins & Savage (1983): independent of the solid fraction.

    With ``<u'^2> = <v'^2> = T_3`` (isotropic), eq. (5) reads ``S' = sigma gamma / (2 T_3)^(1/2)``
    and :func:`jenkins_savage_temperature` gives

        S' = (15 (1 - e) / 2)^(1/2),

    (derived here) e.g. 1.732 at e = 0.6 and 1.225 at e = 0.8; ``S' -> 0`` as ``e -> 1``.
    """
    e = _f64(e)
    return _out(np.sqrt(7.5 * (1.0 - e)))


def _js_pressure_factor(e, nearly_elastic: bool) -> np.ndarray:
    """``2 (1 + e)`` of the collisional pressure, or its e -> 1 value 4."""
    e = _f64(e)
    return np.full_like(e, 4.0) if nearly_elastic else 2.0 * (1.0 + e)


def jenkins_savage_fyy(nu3d, e, *, nu_max: float = 0.65, nearly_elastic: bool = True):
    r"""Normal-stress function ``f_yy`` of Jenkins & Savage (1983), in the units of eq. (7).

    Collisional pressure of smooth spheres with a Maxwellian (Jenkins & Savage 1983; Lun et
    al. 1984 collisional term): ``p = 2 (1 + e) rho_p nu^2 g0 T_3``; to lowest order in
    ``1 - e``, the order of the Jenkins & Savage theory, ``p = 4 rho_p nu^2 g0 T_3`` (the
    default, ``nearly_elastic=True``; ``False`` keeps ``2 (1 + e)``). With ``T_3`` from
    :func:`jenkins_savage_temperature` and ``f_yy = p / (rho_p R^2 gamma^2)``:

        f_yy = 4 nu^2 g0 * 4 / (15 (1 - e)) = 16 nu^2 g0 / (15 (1 - e))       (nearly elastic)
        f_yy = 8 (1 + e) nu^2 g0 / (15 (1 - e))                                (otherwise)

    ``nu3d`` is the 3-D solid fraction (use :func:`nu_3d` for the paper's comparison), ``g0``
    from :func:`jenkins_savage_g0`. The kinetic (streaming) stress is absent, so
    ``f_yy -> 0`` as ``nu -> 0``: this is the low-density shortfall the paper discusses.
    """
    nu3d = _f64(nu3d)
    g0 = jenkins_savage_g0(nu3d, nu_max)
    t3 = _f64(jenkins_savage_temperature(e))
    return _out(_js_pressure_factor(e, nearly_elastic) * nu3d**2 * g0 * t3)


def jenkins_savage_fxy(nu3d, e, *, nu_max: float = 0.65, nearly_elastic: bool = True):
    r"""Shear-stress function ``f_xy`` of Jenkins & Savage (1983), in the units of eq. (7).

    Collisional shear stress ``sigma_xy* = mu gamma`` with
    ``mu = (4 / (5 sqrt(pi))) (1 + e) rho_p sigma nu^2 g0 T_3^(1/2)``
    (``(8 / (5 sqrt(pi))) rho_p sigma nu^2 g0 T_3^(1/2)`` to lowest order in ``1 - e``, the
    default). With ``sigma = 2R`` and ``T_3^(1/2) = 2 R gamma / (15 (1 - e))^(1/2)``:

        f_xy = (32 / (5 sqrt(pi))) nu^2 g0 / (15 (1 - e))^(1/2)                 (nearly elastic)
        f_xy = (16 (1 + e) / (5 sqrt(pi))) nu^2 g0 / (15 (1 - e))^(1/2)         (otherwise)
    """
    nu3d = _f64(nu3d)
    e = _f64(e)
    g0 = jenkins_savage_g0(nu3d, nu_max)
    factor = _js_pressure_factor(e, nearly_elastic) / 2.0  # (1 + e), or 2
    with np.errstate(divide="ignore"):
        f = 16.0 * factor / (5.0 * SQRT_PI) * nu3d**2 * g0 / np.sqrt(15.0 * (1.0 - e))
    return _out(f)


def jenkins_savage_friction(e):
    r"""Friction coefficient ``sigma_xy / sigma_yy`` of Jenkins & Savage (1983).

    ``f_xy / f_yy = mu gamma / p = (2 / (5 sqrt(pi))) sigma gamma / T_3^(1/2)``, the same
    whether ``1 + e`` or 2 is used, and with :func:`jenkins_savage_temperature`

        f_xy / f_yy = (2 / (5 sqrt(pi))) (15 (1 - e))^(1/2) = 0.8740 (1 - e)^(1/2),

    independent of the solid fraction (paper section 5, figure 12): 0.553 at e = 0.6,
    0.391 at e = 0.8, and 0 for elastic spheres.
    """
    e = _f64(e)
    return _out(2.0 / (5.0 * SQRT_PI) * np.sqrt(15.0 * (1.0 - e)))


# ---------------------------------------------------------------------------------------------
# 5 (used by 4). Hard-disk equation of state
# ---------------------------------------------------------------------------------------------


def henderson_g0(nu):
    r"""Contact value of the pair distribution of hard disks, Henderson (1975).

        g0(nu) = (1 - 7 nu / 16) / (1 - nu)^2,

    the value consistent with Henderson's equation of state through the 2-D virial theorem
    ``Z = 1 + 2 nu g0`` (D. Henderson, "A simple equation of state for hard discs",
    Mol. Phys. 30, 971 (1975), eq. 5: ``Z = (1 + nu^2/8) / (1 - nu)^2``).
    """
    nu = _f64(nu)
    return _out((1.0 - 7.0 * nu / 16.0) / (1.0 - nu) ** 2)


def luding_g0(nu):
    r"""Fluid-branch contact value of Luding (2001), a correction of Henderson's.

        g4(nu) = (1 - 7 nu/16) / (1 - nu)^2 - (nu^3 / 16) / (8 (1 - nu)^4),

    S. Luding, "Global equation of state of two-dimensional hard sphere systems",
    Phys. Rev. E 63, 042201 (2001) (the fluid branch ``P4 = 2 nu g4`` of his global equation
    of state). ``1 + 2 nu g4`` keeps Henderson's B2-B4 and lowers B5 from 5.375 to 5.359
    (exact: 5.337), which brings Z within 0.1 % of the virial series up to nu = 0.6.
    """
    nu = _f64(nu)
    return _out(henderson_g0(nu) - nu**3 / (128.0 * (1.0 - nu) ** 4))


# Virial coefficients of hard disks in powers of the area fraction, Z = sum_n B_n nu^(n-1):
# B_n = 2^(n-1) (B_n / B_2^(n-1)). B_2..B_4 exact; B_5..B_10 from Clisby & McCoy,
# J. Stat. Phys. 122, 15 (2006), table 1 (standard errors in the last digits 1-80e-7).
_B_REDUCED_5_TO_10 = (0.33355604, 0.1988425, 0.1148728, 0.0649930, 0.0362193, 0.0199537)
_HARD_DISK_VIRIAL = (
    1.0,
    2.0,
    4.0 * (4.0 / 3.0 - math.sqrt(3.0) / math.pi),
    8.0 * (2.0 - 9.0 * math.sqrt(3.0) / (2.0 * math.pi) + 10.0 / math.pi**2),
    *(2.0 ** (n - 1) * b for n, b in zip(range(5, 11), _B_REDUCED_5_TO_10, strict=True)),
)


def _virial_compressibility(nu: np.ndarray) -> np.ndarray:
    """Virial series to B10 plus a resummed tail with B_n linear in n beyond n = 10."""
    z = np.zeros_like(nu)
    for n, b in enumerate(_HARD_DISK_VIRIAL, start=1):
        z = z + b * nu ** (n - 1)
    b10 = _HARD_DISK_VIRIAL[9]
    slope = b10 - _HARD_DISK_VIRIAL[8]
    # sum_{n>=11} (B10 + slope (n - 10)) nu^(n-1) = nu^10 [B10/(1-nu) + slope/(1-nu)^2]
    tail = nu**10 * (b10 / (1.0 - nu) + slope / (1.0 - nu) ** 2)
    return z + tail


def _luding_global_compressibility(nu: np.ndarray) -> np.ndarray:
    """Luding (2001) global EOS: fluid P4 merged into the free-volume dense branch."""
    nu_max = NU_CLOSE_PACKED_2D
    p4 = 2.0 * nu * _f64(luding_g0(nu))
    x = np.maximum(nu_max - nu, 1e-300)
    h = 1.0 - 0.04 * x + 3.25 * x**3
    p_dense = 2.0 * nu_max / x * h - 1.0
    m = 1.0 / (1.0 + np.exp(-(nu - 0.699) / 0.0111))
    return 1.0 + p4 + m * (p_dense - p4)


def hard_disk_compressibility(nu, model: str = "luding"):
    r"""Compressibility factor ``Z = p / (n T_1)`` of elastic hard disks in equilibrium.

    ``n`` is the number of disks per area, ``T_1 = m <u'^2>`` the kinetic energy per
    translational degree of freedom times 2 (``<u'^2>`` with the engine's ``m = 1``), and
    ``nu = n pi R^2``. Models:

    ``"henderson"``
        ``Z = (1 + nu^2/8) / (1 - nu)^2``, Henderson, Mol. Phys. 30, 971 (1975), eq. 5.
        Compared with the virial series: +0.025 % at nu = 0.3, +0.14 % at 0.4, +0.46 % at
        0.5, +1.2 % at 0.6.
    ``"luding"``
        Fluid branch of Luding, Phys. Rev. E 63, 042201 (2001): ``Z = 1 + 2 nu g4(nu)``
        with :func:`luding_g0`. Within 0.1 % of the virial series for nu <= 0.6
        (-0.0006 % at nu = 0.3, +0.07 % at 0.5, -0.07 % at 0.6). Fluid only: it knows
        nothing of the fluid-solid transition near nu = 0.70.
    ``"luding_global"``
        Luding's global equation of state (same paper): ``Z = 1 + P`` with the fluid branch
        ``P4 = 2 nu g4`` merged into the dense (ordered) branch
        ``P_dense = 2 nu_max / (nu_max - nu) h(nu_max - nu) - 1``,
        ``h(x) = 1 - 0.04 x + 3.25 x^3``, ``nu_max = pi / (2 sqrt 3)``, by
        ``m(nu) = 1 / (1 + exp(-(nu - 0.699) / 0.0111))``. Identical to ``"luding"`` to
        1e-6 below nu = 0.6. The dense-branch constants are quoted from Luding (2001) and are
        not checked against independent data in this package: use it for the shape of the
        dense branch, not for validation.
    ``"virial"``
        ``Z = sum_{n=1}^{10} B_n nu^(n-1)`` with exact B2-B4 and B5-B10 of Clisby & McCoy,
        J. Stat. Phys. 122, 15 (2006), plus a tail that continues ``B_n`` linearly in ``n``
        beyond ``B_10`` (slope ``B_10 - B_9 = 0.944``) and is summed in closed form (derived
        here). Z(0.3) = 2.06326, Z(0.5) = 4.1063. The tail is 5e-5 of Z at 0.3 and 0.6 % at
        0.5; a 10 % error in the slope changes Z(0.5) by 1e-4, so this is the reference
        used for the accuracies quoted above (fluid branch, nu <= 0.6). Not for nu > 0.65.

    The engine's 1 % validation at nu = 0.3 and 0.5 is therefore limited by the simulation,
    not by these curves ("henderson", "luding" and "virial" agree to 0.5 % there).
    """
    nu = _f64(nu)
    if model == "henderson":
        z = (1.0 + nu**2 / 8.0) / (1.0 - nu) ** 2
    elif model == "luding":
        z = 1.0 + 2.0 * nu * _f64(luding_g0(nu))
    elif model == "luding_global":
        z = _luding_global_compressibility(nu)
    elif model == "virial":
        z = _virial_compressibility(nu)
    else:
        raise ValueError(
            f"unknown model {model!r}: use 'luding', 'henderson', 'virial' or 'luding_global'"
        )
    return _out(z)


def hard_disk_pressure(nu, u_var=1.0, *, mass: float = 1.0, radius: float = 1.0, model="luding"):
    r"""Pressure of elastic hard disks, ``p = n m <u'^2> Z(nu)`` (force per length).

    ``n = nu / (pi R^2)`` disks per area, ``<u'^2>`` the mean square of one velocity component
    (``u_var``) and ``Z`` from :func:`hard_disk_compressibility` with the given ``model``. In
    the engine's units (``m = R = 1``) this is ``nu <u'^2> Z / pi``; divided by
    ``rho_p <u'^2>`` (``rho_p = m / (pi R^2)``) it is ``nu Z``.
    """
    nu = _f64(nu)
    n = nu / (math.pi * radius**2)
    return _out(n * mass * _f64(u_var) * _f64(hard_disk_compressibility(nu, model)))


# ---------------------------------------------------------------------------------------------
# 4. 2-D kinetic theory of smooth inelastic disks in steady simple shear
# ---------------------------------------------------------------------------------------------


def _sonine_c(alpha: np.ndarray, d: int) -> np.ndarray:
    """Sonine coefficient ``c = 2 a_2`` of the homogeneous cooling state (van Noije & Ernst)."""
    num = 32.0 * (1.0 - alpha) * (1.0 - 2.0 * alpha**2)
    den = 9.0 + 24.0 * d + (8.0 * d - 41.0) * alpha + 30.0 * alpha**2 * (1.0 - alpha)
    return num / den


def _garzo_dufty_coefficients(phi, alpha, chi, d: int = 2, sonine: bool = True):
    """Reduced pressure, shear viscosities and cooling rate of Garzo & Dufty (1999).

    Returns ``(p*, eta_k*, eta_c*, zeta*)`` with ``p = n T p*``, ``eta = eta_0 (eta_k* +
    eta_c*)``, ``zeta = zeta* n T / eta_0`` and ``eta_0`` the dilute elastic viscosity of
    ``d``-dimensional hard spheres in the first Sonine approximation.
    """
    c = _sonine_c(alpha, d) if sonine else np.zeros_like(alpha)
    p_star = 1.0 + 2.0 ** (d - 2) * (1.0 + alpha) * phi * chi
    zeta_star = (d + 2.0) / (4.0 * d) * chi * (1.0 - alpha**2) * (1.0 + 3.0 * c / 32.0)
    nu_eta = (
        3.0 / (4.0 * d) * chi * (1.0 - alpha + 2.0 * d / 3.0) * (1.0 + alpha) * (1.0 - c / 64.0)
    )
    eta_k = (1.0 - 2.0 ** (d - 2) / (d + 2.0) * (1.0 + alpha) * (1.0 - 3.0 * alpha) * phi * chi) / (
        nu_eta - 0.5 * zeta_star
    )
    bulk = (
        2.0 ** (2 * d + 1) / (math.pi * (d + 2.0)) * phi**2 * chi * (1.0 + alpha) * (1.0 - c / 32.0)
    )
    eta_c = eta_k * 2.0 ** (d - 1) / (d + 2.0) * phi * chi * (1.0 + alpha) + d / (d + 2.0) * bulk
    return p_star, eta_k, eta_c, zeta_star


@dataclass(frozen=True)
class SimpleShearState:
    """Steady uniform simple shear of smooth inelastic disks (see
    :func:`kinetic_theory_2d_simple_shear`). Stresses in the units of eq. (7), temperatures
    divided by ``(R du/dy)^2``. Arrays broadcast over ``nu`` and ``e``.
    """

    nu: np.ndarray
    e: np.ndarray
    g0: np.ndarray
    #: ``<u'^2> / (R du/dy)^2`` (= ``<v'^2> / (R du/dy)^2``: no normal-stress difference here).
    u_var: np.ndarray
    #: Paper's translational temperature ``(<u'^2> + <v'^2>) / (R du/dy)^2``.
    temperature: np.ndarray
    s_prime: np.ndarray
    f_yy: np.ndarray
    f_xy: np.ndarray
    f_yy_kinetic: np.ndarray
    f_yy_collisional: np.ndarray
    f_xy_kinetic: np.ndarray
    f_xy_collisional: np.ndarray
    friction: np.ndarray
    #: ``p / (n m <u'^2>)``, the inelastic analogue of the compressibility factor.
    p_star: np.ndarray
    #: Shear viscosity over the dilute elastic one, ``eta / eta_0``.
    eta_star: np.ndarray
    #: Cooling rate ``zeta`` over ``n m <u'^2> / eta_0``.
    zeta_star: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        return asdict(self)


def kinetic_theory_2d_simple_shear(
    nu,
    e,
    *,
    model: str = "garzo_dufty",
    g0: str | Callable = "henderson",
    sonine: bool = True,
) -> SimpleShearState:
    r"""Steady uniform simple shear of smooth inelastic disks from dense-gas kinetic theory.

    Source. The Navier-Stokes transport coefficients of the Enskog equation for inelastic
    hard spheres in ``d`` dimensions, V. Garzo & J. W. Dufty, "Dense fluid transport for
    inelastic hard spheres", Phys. Rev. E 59, 5895 (1999), evaluated at ``d = 2`` (the
    ``d = 3`` case is the one implemented in MFIX as ``GD_99``). In reduced form, with
    ``phi = nu``, ``chi = g0(nu)``, ``alpha = e`` and ``c`` the Sonine coefficient of the
    homogeneous cooling state, ``c = 32 (1-a)(1-2a^2) / (9 + 24d + (8d-41) a + 30 a^2 (1-a))``:

        p*     = 1 + 2^(d-2) (1+a) phi chi
        zeta*  = (d+2)/(4d) chi (1-a^2) (1 + 3c/32)
        nu_eta = 3/(4d) chi (1 - a + 2d/3) (1+a) (1 - c/64)
        eta_k* = [1 - 2^(d-2)/(d+2) (1+a)(1-3a) phi chi] / (nu_eta - zeta*/2)
        gamma* = 2^(2d+1) / (pi (d+2)) phi^2 chi (1+a) (1 - c/32)          (bulk viscosity)
        eta*   = eta_k* [1 + 2^(d-1)/(d+2) phi chi (1+a)] + d/(d+2) gamma*

    where ``p = n T p*``, ``eta = eta_0 eta*``, ``zeta = zeta* n T / eta_0``, ``T = m T_1``
    (``T_1 = <u'^2>``) and ``eta_0 = (1 / (2 sigma)) (m T / pi)^(1/2)`` is the dilute
    viscosity of elastic disks. At ``d = 2``, ``a = 1`` this is the 2-D Enskog viscosity of
    Gass (1971), ``eta/eta_0 = 1/chi + 2 phi + (1 + 8/pi) phi^2 chi``, and the pressure
    ``1 + 2 phi chi`` of elastic disks; the smooth-disk, nearly-elastic dense-gas theory of
    Jenkins & Richman (1985) for disks has the same e -> 1 limit. ``model="enskog"`` uses
    those elastic coefficients (``a = 1``, ``c = 0``) for ``eta*`` and keeps ``(1 + e)`` in
    ``p*`` and ``(1 - e^2)`` in ``zeta*`` (the nearly-elastic approach of Jenkins & Savage 1983).

    Steady simple shear (derived here). With uniform ``T`` there is no heat flux and the
    energy balance is viscous heating = collisional cooling, ``eta gamma^2 = (d/2) n T zeta``.
    At ``d = 2`` with ``n sigma^2 = 4 phi / pi`` this gives

        theta = T_1 / (sigma gamma)^2 = pi eta* / (64 phi^2 zeta*),

    and, with ``sigma = 2R``, ``rho_p = m/(pi R^2)`` and ``n m = rho_p phi``,

        <u'^2> / (R gamma)^2 = 4 theta
        f_yy = p / (rho_p R^2 gamma^2)       = 4 phi theta p*
        f_xy = eta gamma / (rho_p R^2 gamma^2) = (sqrt(pi)/2) theta^(1/2) eta*
        f_xy / f_yy = (eta* zeta*)^(1/2) / p*
        S' = sigma gamma / (2 T_1)^(1/2)      = 4 phi (2 zeta* / (pi eta*))^(1/2)

    Split: the kinetic (streaming) parts carry ``p* -> 1`` and ``eta* -> eta_k*``; the
    collisional parts are the rest. ``f_yy_kinetic = nu <u'^2>/(R gamma)^2`` is the ideal-gas
    stress ``n m <u'^2>``; it dominates at low ``nu``, where ``f_yy, f_xy ~ 1/nu`` (the
    temperature grows as the mean free path squared) and ``S' -> 0``.

    Limits of validity: Navier-Stokes order (no normal-stress differences, so
    ``<u'^2> = <v'^2>`` here while the paper measures ``<u'^2> > <v'^2>``), molecular chaos,
    smooth disks (no rotation, so the paper's ``S`` is not predicted), first Sonine
    approximation. The ``c`` corrections change the results by less than 1 % for e >= 0.6.
    The paper's disks are fully rough: their collisions also dissipate tangential energy, so
    at the same ``e`` this smooth-disk theory should overestimate the temperature and the
    stresses (and underestimate ``S'``). As ``e -> 1`` the temperature diverges
    (``S' -> 0``, friction -> 0); at ``e = 1`` the stresses are returned as inf, and at
    ``nu = 0`` (no collisions, no steady state) they are not defined.

    Parameters
    ----------
    nu, e : array_like
        2-D solid fraction and normal coefficient of restitution (broadcast together).
    model : {"garzo_dufty", "enskog"}
    g0 : {"henderson", "luding"} or callable
        Contact value of the pair distribution: :func:`henderson_g0` (default) or
        :func:`luding_g0`, or any ``g0(nu)``.
    sonine : bool
        Include the Sonine coefficient ``c`` (``model="garzo_dufty"`` only).
    """
    nu, e = np.broadcast_arrays(_f64(nu), _f64(e))
    nu = nu.astype(np.float64, copy=True)
    e = e.astype(np.float64, copy=True)
    if callable(g0):
        chi = _f64(g0(nu))
    elif g0 == "henderson":
        chi = _f64(henderson_g0(nu))
    elif g0 == "luding":
        chi = _f64(luding_g0(nu))
    else:
        raise ValueError(f"unknown g0 {g0!r}: use 'henderson', 'luding' or a callable")

    if model == "garzo_dufty":
        p_star, eta_k, eta_c, zeta_star = _garzo_dufty_coefficients(nu, e, chi, 2, sonine)
    elif model == "enskog":
        one = np.ones_like(e)
        _, eta_k, eta_c, _ = _garzo_dufty_coefficients(nu, one, chi, 2, sonine=False)
        p_star = 1.0 + (1.0 + e) * nu * chi
        zeta_star = 0.5 * chi * (1.0 - e**2)
    else:
        raise ValueError(f"unknown model {model!r}: use 'garzo_dufty' or 'enskog'")

    eta_star = eta_k + eta_c
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = math.pi * eta_star / (64.0 * nu**2 * zeta_star)
        sqrt_theta = np.sqrt(theta)
        f_yy_kin = 4.0 * nu * theta
        f_yy_col = f_yy_kin * (p_star - 1.0)
        f_xy_kin = 0.5 * SQRT_PI * sqrt_theta * eta_k
        f_xy_col = 0.5 * SQRT_PI * sqrt_theta * eta_c
    friction = np.sqrt(eta_star * zeta_star) / p_star
    s_prime = 4.0 * nu * np.sqrt(2.0 * zeta_star / (math.pi * eta_star))
    return SimpleShearState(
        nu=_out(nu),
        e=_out(e),
        g0=_out(chi),
        u_var=_out(4.0 * theta),
        temperature=_out(8.0 * theta),
        s_prime=_out(s_prime),
        f_yy=_out(f_yy_kin + f_yy_col),
        f_xy=_out(f_xy_kin + f_xy_col),
        f_yy_kinetic=_out(f_yy_kin),
        f_yy_collisional=_out(f_yy_col),
        f_xy_kinetic=_out(f_xy_kin),
        f_xy_collisional=_out(f_xy_col),
        friction=_out(friction),
        p_star=_out(p_star),
        eta_star=_out(eta_star),
        zeta_star=_out(zeta_star),
    )
