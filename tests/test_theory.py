"""Tests of granflow.theory: limits, normalisations and hand-worked values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.stats import norm

from granflow import theory as th

HALF_PI = 0.5 * math.pi


def integrate(f, a, b):
    value, _ = quad(f, a, b, epsabs=1e-12, epsrel=1e-11, limit=200)
    return value


# ---------------------------------------------------------------------------------------------
# Maxwellians
# ---------------------------------------------------------------------------------------------


def test_maxwellian_x_normalised_mean_and_second_moment():
    assert integrate(th.maxwellian_x, 0.0, np.inf) == pytest.approx(1.0, abs=1e-10)
    mean = integrate(lambda x: x * th.maxwellian_x(x), 0.0, np.inf)
    assert mean == pytest.approx(math.sqrt(math.pi) / 2.0, rel=1e-10)
    second = integrate(lambda x: x * x * th.maxwellian_x(x), 0.0, np.inf)
    assert second == pytest.approx(1.0, rel=1e-10)


def test_maxwellian_x_hand_values():
    # 2 X exp(-X^2): 2/e at X = 1, zero at X = 0 and for X < 0, peak at X = 1/sqrt(2)
    assert th.maxwellian_x(1.0) == pytest.approx(2.0 / math.e, rel=1e-15)
    assert th.maxwellian_x(0.0) == 0.0
    assert th.maxwellian_x(-0.5) == 0.0
    x = np.linspace(0.0, 3.0, 30001)
    assert x[np.argmax(th.maxwellian_x(x))] == pytest.approx(1.0 / math.sqrt(2.0), abs=1e-4)


def test_maxwellian_component_is_unit_normal():
    assert integrate(th.maxwellian_component, -np.inf, np.inf) == pytest.approx(1.0, abs=1e-10)
    assert integrate(lambda c: c * th.maxwellian_component(c), -np.inf, np.inf) == pytest.approx(
        0.0, abs=1e-12
    )
    var = integrate(lambda c: c * c * th.maxwellian_component(c), -np.inf, np.inf)
    assert var == pytest.approx(1.0, rel=1e-10)
    assert th.maxwellian_component(0.0) == pytest.approx(1.0 / math.sqrt(2.0 * math.pi))


def test_maxwellian_total_normalised_mean_and_second_moment():
    assert integrate(th.maxwellian_total, 0.0, np.inf) == pytest.approx(1.0, abs=1e-10)
    mean = integrate(lambda x: x * th.maxwellian_total(x), 0.0, np.inf)
    assert mean == pytest.approx(math.sqrt(8.0 / (3.0 * math.pi)), rel=1e-10)
    second = integrate(lambda x: x * x * th.maxwellian_total(x), 0.0, np.inf)
    assert second == pytest.approx(1.0, rel=1e-10)
    # hand value: 3 sqrt(6/pi) X^2 exp(-3X^2/2) at X = 1
    assert th.maxwellian_total(1.0) == pytest.approx(
        3.0 * math.sqrt(6.0 / math.pi) * math.exp(-1.5), rel=1e-14
    )


def test_maxwellian_total_matches_sampled_three_component_gaussian():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(200_000, 3))  # u', v', sqrt(beta) R w' with equal variances
    x = np.sqrt((q**2).sum(axis=1) / (q**2).sum(axis=1).mean())
    hist, edges = np.histogram(x, bins=40, range=(0.0, 2.5), density=False)
    centres = 0.5 * (edges[1:] + edges[:-1])
    density = hist / (x.size * np.diff(edges))
    model = th.maxwellian_total(centres)
    big = model > 0.2
    assert np.max(np.abs(density[big] / model[big] - 1.0)) < 0.03


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 6])
def test_maxwellian_chi_normalised_with_unit_second_moment(dof):
    f = lambda x: th.maxwellian_chi(x, dof)  # noqa: E731
    assert integrate(f, 0.0, np.inf) == pytest.approx(1.0, abs=1e-10)
    assert integrate(lambda x: x * x * f(x), 0.0, np.inf) == pytest.approx(1.0, rel=1e-10)


def test_maxwellian_chi_special_cases():
    x = np.linspace(0.0, 4.0, 17)
    np.testing.assert_allclose(th.maxwellian_chi(x, 2), th.maxwellian_x(x), rtol=1e-14)
    np.testing.assert_allclose(th.maxwellian_chi(x, 3), th.maxwellian_total(x), rtol=1e-14)
    np.testing.assert_allclose(
        th.maxwellian_chi(x, 1), 2.0 * th.maxwellian_component(x), rtol=1e-14
    )
    with pytest.raises(ValueError):
        th.maxwellian_chi(x, 0)


# ---------------------------------------------------------------------------------------------
# Collision-angle distributions
# ---------------------------------------------------------------------------------------------


def test_savage_jeffrey_g_uniform_at_zero_shear():
    theta = np.linspace(-HALF_PI, HALF_PI, 13)
    np.testing.assert_allclose(th.savage_jeffrey_g(theta, 0.0), 1.0 / math.pi, rtol=1e-15)


@pytest.mark.parametrize("s_prime", [0.3, 1.0, 2.0, 4.0])
def test_savage_jeffrey_g_normalised(s_prime):
    total = integrate(lambda t: th.savage_jeffrey_g(t, s_prime), -HALF_PI, HALF_PI)
    assert total == pytest.approx(1.0, abs=1e-10)


def test_savage_jeffrey_g_hand_value_and_period():
    # theta = -pi/4, S' = 2: argument 2^-1/2 * 2 * (-1/2) = -1/sqrt(2)
    expected = math.erfc(-1.0 / math.sqrt(2.0)) / math.pi
    assert th.savage_jeffrey_g(-math.pi / 4, 2.0) == pytest.approx(expected, rel=1e-14)
    assert expected == pytest.approx(0.5356167, rel=1e-6)  # (1 + erf(2^-1/2)) / pi
    theta = np.linspace(-HALF_PI, HALF_PI, 9)
    np.testing.assert_allclose(
        th.savage_jeffrey_g(theta + math.pi, 1.5), th.savage_jeffrey_g(theta, 1.5), rtol=1e-12
    )


def test_savage_jeffrey_p_uniform_at_zero_shear():
    theta = np.linspace(-HALF_PI, HALF_PI, 13)
    np.testing.assert_allclose(th.savage_jeffrey_p(theta, 0.0, 0.0), 1.0 / math.pi, rtol=1e-10)


@pytest.mark.parametrize(("s", "s_prime"), [(None, 0.5), (None, 1.0), (None, 3.0), (1.4, 1.0)])
def test_savage_jeffrey_p_normalised(s, s_prime):
    total = integrate(lambda t: th.savage_jeffrey_p(t, s, s_prime), -HALF_PI, HALF_PI)
    assert total == pytest.approx(1.0, abs=1e-9)


def test_savage_jeffrey_p_s_none_means_s_prime_and_arrays_broadcast():
    theta = np.linspace(-HALF_PI, HALF_PI, 7)
    np.testing.assert_array_equal(
        th.savage_jeffrey_p(theta, None, 1.3), th.savage_jeffrey_p(theta, 1.3, 1.3)
    )
    sp = np.array([0.5, 2.0])[:, None]
    out = th.savage_jeffrey_p(theta[None, :], None, sp)
    assert out.shape == (2, 7)
    np.testing.assert_allclose(out[1], th.savage_jeffrey_p(theta, None, 2.0), rtol=1e-14)


def test_savage_jeffrey_p_hand_value():
    # at theta = 0 the shear argument vanishes: P(0) = A(S') with A = 1 / int(unnormalised)
    s_prime = 1.0

    def unnormalised(t):
        a = s_prime * math.sin(t) * math.cos(t)
        return math.erfc(a / math.sqrt(2.0)) * (
            math.exp(-0.5 * a * a) - a * math.erfc(a / math.sqrt(2.0))
        )

    a_const = 1.0 / integrate(unnormalised, -HALF_PI, HALF_PI)
    assert th.savage_jeffrey_p(0.0, None, s_prime) == pytest.approx(a_const, rel=1e-10)
    assert a_const == pytest.approx(0.2807564, rel=1e-6)


def test_collision_angle_sign_convention_follows_the_shear():
    """With du/dy > 0 and theta counterclockwise, approaching pairs have -pi/2 < theta < 0."""
    gamma, radius = 1.0, 1.0
    theta = np.linspace(-HALF_PI + 0.05, HALF_PI - 0.05, 41)
    k = np.stack([np.cos(theta), np.sin(theta)])  # from disk 1 to its contact partner 2
    mean_v2_minus_v1 = np.stack([gamma * 2.0 * radius * k[1], np.zeros_like(theta)])
    approaching = (k * mean_v2_minus_v1).sum(axis=0) < 0.0
    np.testing.assert_array_equal(approaching, theta < 0.0)
    # the curves favour exactly those angles
    g = th.savage_jeffrey_g(theta, 1.5)
    np.testing.assert_array_equal(g > 1.0 / math.pi, theta < 0.0)
    for p in (th.savage_jeffrey_p, th.shear_collision_angle_pdf):
        values = p(theta, None, 1.5) if p is th.savage_jeffrey_p else p(theta, 1.5)
        mirrored = values[::-1]  # the same |theta| on the other side
        np.testing.assert_array_equal(values > mirrored, theta < 0.0)


@pytest.mark.parametrize("s_prime", [0.5, 1.0, 2.5])
def test_savage_jeffrey_p_peak(s_prime):
    theta = np.linspace(-HALF_PI, HALF_PI, 3601)
    peak_ccw = theta[np.argmax(th.savage_jeffrey_p(theta, None, s_prime))]
    peak_cw = theta[np.argmax(th.savage_jeffrey_p(theta, None, s_prime, clockwise=True))]
    assert peak_ccw == pytest.approx(-math.pi / 4, abs=1e-3)
    # the paper's convention (figure 13b): preferred angles in 0 < theta < pi/2
    assert 0.0 < peak_cw < HALF_PI
    assert peak_cw == pytest.approx(math.pi / 4, abs=1e-3)
    np.testing.assert_allclose(
        th.savage_jeffrey_p(theta, None, s_prime, clockwise=True),
        th.savage_jeffrey_p(-theta, None, s_prime),
        rtol=1e-13,
    )


@pytest.mark.parametrize("s_prime", [0.0, 0.8, 2.0])
def test_shear_collision_angle_pdf_is_g_times_mean_approach_speed(s_prime):
    total = integrate(lambda t: th.shear_collision_angle_pdf(t, s_prime), -HALF_PI, HALF_PI)
    assert total == pytest.approx(1.0, abs=1e-9)
    # P(theta) / g(theta) must be proportional to <(Z - a)^+> with a = S' sin cos, Z ~ N(0, 1)
    theta = np.array([-1.2, -0.785, -0.3, 0.0, 0.4, 0.785, 1.3])
    a = s_prime * np.sin(theta) * np.cos(theta)
    mean_approach = np.array(
        [integrate(lambda z, ai=ai: (z - ai) * norm.pdf(z), ai, np.inf) for ai in a]
    )
    ratio = th.shear_collision_angle_pdf(theta, s_prime) / th.savage_jeffrey_g(theta, s_prime)
    np.testing.assert_allclose(ratio / mean_approach, ratio[0] / mean_approach[0], rtol=1e-9)


def test_printed_eq10_differs_from_derived_distribution_only_in_the_bracket():
    theta = np.linspace(-1.4, 1.4, 15)
    assert np.all(th.shear_collision_angle_pdf(theta, 0.0) == pytest.approx(1.0 / math.pi))
    printed = th.savage_jeffrey_p(theta, None, 1.0)
    derived = th.shear_collision_angle_pdf(theta, 1.0)
    assert not np.allclose(printed, derived, rtol=1e-2)
    assert th.savage_jeffrey_p(-math.pi / 4, None, 1.0) == pytest.approx(0.611113, rel=1e-5)
    assert th.shear_collision_angle_pdf(-math.pi / 4, 1.0) == pytest.approx(0.650987, rel=1e-5)


# ---------------------------------------------------------------------------------------------
# Jenkins & Savage (1983)
# ---------------------------------------------------------------------------------------------


def test_nu_3d_equal_spacing():
    nu = np.array([0.1, 0.5, 0.8])
    n3 = th.nu_3d(nu)
    # the paper's definition: equal mean spacings in 3-D and 2-D
    np.testing.assert_allclose((4.0 * math.pi / (3.0 * n3)) ** (1 / 3), np.sqrt(math.pi / nu))
    assert th.nu_3d(1.0) == pytest.approx(4.0 / (3.0 * math.sqrt(math.pi)), rel=1e-15)
    # hexagonal packing of disks maps onto random close packing of spheres
    assert th.nu_3d(math.pi / (2.0 * math.sqrt(3.0))) == pytest.approx(0.650, abs=1e-3)
    # eq. (8) as printed is a factor pi smaller
    assert th.nu_3d(1.0, as_printed=True) == pytest.approx(0.2394495, rel=1e-6)
    np.testing.assert_allclose(th.nu_3d(nu, as_printed=True) * math.pi, n3, rtol=1e-14)


def test_jenkins_savage_g0():
    assert th.jenkins_savage_g0(0.0) == 1.0
    assert th.jenkins_savage_g0(0.65 / 8.0) == pytest.approx(2.0, rel=1e-14)  # cube root 1/2
    assert th.jenkins_savage_g0(0.65 * 0.001) == pytest.approx(1.0 / 0.9, rel=1e-12)


def test_jenkins_savage_hand_values():
    e = 0.6
    assert th.jenkins_savage_temperature(e) == pytest.approx(4.0 / 6.0, rel=1e-14)
    assert th.jenkins_savage_s_prime(e) == pytest.approx(math.sqrt(3.0), rel=1e-14)
    assert th.jenkins_savage_s_prime(0.8) == pytest.approx(math.sqrt(1.5), rel=1e-14)
    # (2 / (5 sqrt(pi))) sqrt(6)
    assert th.jenkins_savage_friction(e) == pytest.approx(0.5527906, rel=1e-6)
    # nu3d = 0.65/8 (g0 = 2): f_yy = 16 nu^2 g0 / 6, f_xy = 32 nu^2 g0 / (5 sqrt(pi) sqrt(6))
    nu = 0.65 / 8.0
    assert th.jenkins_savage_fyy(nu, e) == pytest.approx(16 * nu**2 * 2 / 6, rel=1e-13)
    assert th.jenkins_savage_fyy(nu, e) == pytest.approx(0.0352083, rel=1e-5)
    assert th.jenkins_savage_fxy(nu, e) == pytest.approx(0.0194629, rel=1e-5)
    assert th.jenkins_savage_fyy(nu, e, nearly_elastic=False) == pytest.approx(
        0.8 * 0.0352083, rel=1e-5
    )


def test_jenkins_savage_friction_and_s_prime_independent_of_nu():
    nu3d = np.array([0.01, 0.1, 0.3, 0.5])
    for e in (0.4, 0.6, 0.8, 0.95):
        for nearly_elastic in (True, False):
            ratio = th.jenkins_savage_fxy(nu3d, e, nearly_elastic=nearly_elastic) / (
                th.jenkins_savage_fyy(nu3d, e, nearly_elastic=nearly_elastic)
            )
            np.testing.assert_allclose(ratio, th.jenkins_savage_friction(e), rtol=1e-13)
        # S' from its definition with <u'^2> = <v'^2> = T_3
        s_prime = 2.0 / math.sqrt(2.0 * th.jenkins_savage_temperature(e))
        assert th.jenkins_savage_s_prime(e) == pytest.approx(s_prime, rel=1e-13)


def test_jenkins_savage_elastic_limit():
    assert th.jenkins_savage_s_prime(1.0) == 0.0
    assert th.jenkins_savage_friction(1.0) == 0.0
    assert np.isinf(th.jenkins_savage_temperature(1.0))
    assert th.jenkins_savage_s_prime(1.0 - 1e-10) < 1e-4
    assert th.jenkins_savage_friction(1.0 - 1e-10) < 1e-5
    # the stresses diverge like 1/(1 - e) and 1/(1 - e)^(1/2)
    ratio_yy = th.jenkins_savage_fyy(0.2, 1.0 - 1e-8) / th.jenkins_savage_fyy(0.2, 0.6)
    ratio_xy = th.jenkins_savage_fxy(0.2, 1.0 - 1e-8) / th.jenkins_savage_fxy(0.2, 0.6)
    assert ratio_yy == pytest.approx(0.4 / 1e-8, rel=1e-6)
    assert ratio_xy == pytest.approx(math.sqrt(0.4 / 1e-8), rel=1e-6)


def test_jenkins_savage_low_density_collisional_stresses_vanish():
    # collisional transport only: f ~ nu^2 g0 -> 0 as nu -> 0
    nu = np.array([1e-6, 1e-5])
    fyy = th.jenkins_savage_fyy(nu, 0.8)
    assert fyy[0] < 1e-9
    g0 = th.jenkins_savage_g0(nu)
    np.testing.assert_allclose(fyy / (nu**2 * g0), 16.0 / (15.0 * 0.2), rtol=1e-12)
    assert th.jenkins_savage_fxy(1e-6, 0.8) < 1e-9


# ---------------------------------------------------------------------------------------------
# Hard-disk equation of state
# ---------------------------------------------------------------------------------------------

MODELS = ("henderson", "luding", "virial", "luding_global")


@pytest.mark.parametrize("model", MODELS)
def test_compressibility_dilute_limit(model):
    nu = 1e-5
    z = th.hard_disk_compressibility(nu, model)
    assert (z - 1.0) / (2.0 * nu) == pytest.approx(1.0, rel=1e-4)
    # third virial coefficient: exact 4 (4/3 - sqrt(3)/pi) = 3.1280; Henderson's 25/8
    b3 = (th.hard_disk_compressibility(1e-3, model) - 1.0 - 2e-3) / 1e-6
    assert b3 == pytest.approx(3.128, abs=0.02)


def test_virial_coefficients():
    b = th._HARD_DISK_VIRIAL
    assert b[2] == pytest.approx(3.1280177, rel=1e-7)
    assert b[3] == pytest.approx(4.2578545, rel=1e-7)
    assert b[9] == pytest.approx(10.21629, rel=1e-6)


def test_compressibility_reference_values():
    # reference: virial series B2..B10 (Clisby & McCoy 2006) with a linear-B_n tail
    assert th.hard_disk_compressibility(0.3, "virial") == pytest.approx(2.06326, abs=2e-5)
    assert th.hard_disk_compressibility(0.5, "virial") == pytest.approx(4.1063, abs=5e-4)
    # Henderson by hand: (1 + nu^2/8)/(1 - nu)^2
    assert th.hard_disk_compressibility(0.3, "henderson") == pytest.approx(1.01125 / 0.49)
    assert th.hard_disk_compressibility(0.5, "henderson") == pytest.approx(4.125)


@pytest.mark.parametrize("nu", [0.3, 0.5])
def test_henderson_and_luding_agree_within_one_percent(nu):
    zh = th.hard_disk_compressibility(nu, "henderson")
    zl = th.hard_disk_compressibility(nu, "luding")
    assert abs(zh / zl - 1.0) < 0.01
    zv = th.hard_disk_compressibility(nu, "virial")
    assert abs(zl / zv - 1.0) < 1e-3  # Luding's fluid branch: 0.1 %
    assert abs(zh / zv - 1.0) < 5e-3  # Henderson: 0.5 %


def test_luding_global_equals_fluid_branch_below_0_6():
    nu = np.linspace(0.05, 0.6, 12)
    np.testing.assert_allclose(
        th.hard_disk_compressibility(nu, "luding_global"),
        th.hard_disk_compressibility(nu, "luding"),
        rtol=2e-6,
    )
    # close to hexagonal packing the free-volume form 2 nu_max / (nu_max - nu) takes over
    nu_max = math.pi / (2.0 * math.sqrt(3.0))
    nu = nu_max - 1e-3
    assert th.hard_disk_compressibility(nu, "luding_global") == pytest.approx(
        2.0 * nu_max / 1e-3, rel=1e-3
    )


def test_contact_values_consistent_with_virial_theorem():
    nu = np.linspace(0.0, 0.6, 13)
    np.testing.assert_allclose(
        1.0 + 2.0 * nu * th.henderson_g0(nu), th.hard_disk_compressibility(nu, "henderson")
    )
    np.testing.assert_allclose(
        1.0 + 2.0 * nu * th.luding_g0(nu), th.hard_disk_compressibility(nu, "luding")
    )
    assert th.henderson_g0(0.5) == pytest.approx((1.0 - 7.0 / 32.0) / 0.25)


def test_hard_disk_pressure_units():
    nu, u_var = 0.3, 0.7
    z = th.hard_disk_compressibility(nu)
    assert th.hard_disk_pressure(nu, u_var) == pytest.approx(nu * u_var * z / math.pi)
    p = th.hard_disk_pressure(nu, u_var, mass=2.0, radius=0.5, model="henderson")
    # n = nu / (pi R^2), Z_Henderson(0.3) = 1.01125 / 0.49
    assert p == pytest.approx(0.3 / (math.pi * 0.25) * 2.0 * 0.7 * (1.01125 / 0.49), rel=1e-14)
    with pytest.raises(ValueError):
        th.hard_disk_compressibility(0.3, "carnahan")


# ---------------------------------------------------------------------------------------------
# 2-D kinetic theory of smooth inelastic disks in simple shear
# ---------------------------------------------------------------------------------------------


def dilute_boltzmann_reference(e):
    """Dilute (chi = 1) 2-D Boltzmann NS coefficients, written out for d = 2."""
    c = 32 * (1 - e) * (1 - 2 * e * e) / (57 - 25 * e + 30 * e * e * (1 - e))
    zeta = 0.5 * (1 - e * e) * (1 + 3 * c / 32)
    nu_eta = (7 - 3 * e) * (1 + e) / 8 * (1 - c / 64)
    eta_k = 1 / (nu_eta - zeta / 2)
    return zeta, eta_k


def test_kinetic_theory_low_density_limit_is_the_dilute_gas():
    e = 0.8
    zeta, eta_k = dilute_boltzmann_reference(e)
    assert zeta == pytest.approx(0.179260, rel=1e-5)
    assert eta_k == pytest.approx(1.056993, rel=1e-5)
    nu = np.array([1e-5, 1e-4])
    s = th.kinetic_theory_2d_simple_shear(nu, e)
    # ideal-gas kinetic stress p = n m <u'^2>, exactly, at every density
    np.testing.assert_allclose(s.f_yy_kinetic, nu * s.u_var, rtol=1e-14)
    # collisional parts vanish relative to the kinetic ones
    np.testing.assert_allclose(s.f_yy_collisional / s.f_yy_kinetic, (1 + e) * nu * s.g0)
    assert np.all(s.f_yy_collisional / s.f_yy_kinetic < 2e-4)
    assert np.all(s.f_xy_collisional / s.f_xy_kinetic < 2e-4)
    # nu f_yy -> pi eta_k / (16 zeta) and friction -> sqrt(eta_k zeta) of the dilute gas
    np.testing.assert_allclose(nu * s.f_yy, math.pi * eta_k / (16 * zeta), rtol=3e-4)
    np.testing.assert_allclose(s.friction, math.sqrt(eta_k * zeta), rtol=3e-4)
    assert np.all(s.s_prime < 2e-3)


def test_kinetic_theory_consistency_relations():
    nu = np.array([0.1, 0.3, 0.5, 0.7])
    for e in (0.6, 0.8, 0.95):
        s = th.kinetic_theory_2d_simple_shear(nu, e)
        np.testing.assert_allclose(s.f_yy, s.f_yy_kinetic + s.f_yy_collisional, rtol=1e-14)
        np.testing.assert_allclose(s.f_xy, s.f_xy_kinetic + s.f_xy_collisional, rtol=1e-14)
        np.testing.assert_allclose(s.friction, s.f_xy / s.f_yy, rtol=1e-12)
        # S' = 2R|du/dy| / (<u'^2> + <v'^2>)^(1/2), both scaled by R du/dy
        np.testing.assert_allclose(s.s_prime, 2.0 / np.sqrt(s.temperature), rtol=1e-12)
        np.testing.assert_allclose(s.temperature, 2.0 * s.u_var, rtol=1e-14)
        np.testing.assert_allclose(s.f_yy, nu * s.u_var * s.p_star, rtol=1e-12)
        # collisional share grows with density
        assert np.all(np.diff(s.f_yy_collisional / s.f_yy) > 0)


def test_kinetic_theory_elastic_limit_is_2d_enskog():
    nu = np.array([0.2, 0.4, 0.6])
    s = th.kinetic_theory_2d_simple_shear(nu, 1.0)
    chi = th.henderson_g0(nu)
    # Gass (1971): eta/eta_0 = 1/chi + 2 nu + (1 + 8/pi) nu^2 chi; pressure 1 + 2 nu chi
    np.testing.assert_allclose(s.eta_star, 1 / chi + 2 * nu + (1 + 8 / math.pi) * nu**2 * chi)
    np.testing.assert_allclose(s.p_star, th.hard_disk_compressibility(nu, "henderson"))
    np.testing.assert_array_equal(s.zeta_star, 0.0)
    np.testing.assert_array_equal(s.s_prime, 0.0)
    np.testing.assert_array_equal(s.friction, 0.0)
    assert np.all(np.isinf(s.f_yy))
    near = th.kinetic_theory_2d_simple_shear(nu, 1.0 - 1e-9)
    assert np.all(near.s_prime < 1e-3) and np.all(near.friction < 1e-3)


def test_garzo_dufty_three_dimensional_elastic_limit_is_enskog():
    # the same d-dimensional formulas at d = 3, e = 1: Lun et al. (1984) / Enskog, first Sonine
    phi = np.array([0.1, 0.3])
    chi = np.array([1.3, 2.5])
    p, eta_k, eta_c, zeta = th._garzo_dufty_coefficients(phi, np.ones(2), chi, d=3)
    np.testing.assert_allclose(p, 1 + 4 * phi * chi)
    expected = 1 / chi + 3.2 * phi + (2.56 + 768 / (25 * math.pi)) * phi**2 * chi
    np.testing.assert_allclose(eta_k + eta_c, expected)
    np.testing.assert_array_equal(zeta, 0.0)


def test_kinetic_theory_hand_value():
    # nu = 0.5, e = 0.8, Henderson g0 = (1 - 7/32)/0.25 = 3.125
    s = th.kinetic_theory_2d_simple_shear(0.5, 0.8)
    assert s.g0 == pytest.approx(3.125)
    assert s.p_star == pytest.approx(1 + 1.8 * 0.5 * 3.125)
    c = 32 * 0.2 * (1 - 1.28) / (57 - 20 + 30 * 0.64 * 0.2)
    zeta = 0.5 * 3.125 * 0.36 * (1 + 3 * c / 32)
    nu_eta = 3.125 * 4.6 * 1.8 / 8 * (1 - c / 64)
    eta_k = (1 - 0.25 * 1.8 * (1 - 2.4) * 0.5 * 3.125) / (nu_eta - zeta / 2)
    eta = eta_k * (1 + 0.5 * 0.5 * 3.125 * 1.8) + 0.5 * 8 / math.pi * 0.25 * 3.125 * 1.8 * (
        1 - c / 32
    )
    theta = math.pi * eta / (64 * 0.25 * zeta)
    assert s.zeta_star == pytest.approx(zeta, rel=1e-14)
    assert s.eta_star == pytest.approx(eta, rel=1e-14)
    assert s.f_yy == pytest.approx(4 * 0.5 * theta * s.p_star, rel=1e-13)
    assert s.f_xy == pytest.approx(0.5 * math.sqrt(math.pi * theta) * eta, rel=1e-13)
    assert s.f_yy == pytest.approx(9.10830, rel=1e-5)
    assert s.f_xy == pytest.approx(3.30098, rel=1e-5)
    assert s.s_prime == pytest.approx(0.646973, rel=1e-5)


def test_kinetic_theory_models_and_options():
    nu = np.array([0.2, 0.5])
    gd = th.kinetic_theory_2d_simple_shear(nu, 0.999)
    en = th.kinetic_theory_2d_simple_shear(nu, 0.999, model="enskog")
    np.testing.assert_allclose(gd.friction, en.friction, rtol=2e-3)
    np.testing.assert_allclose(gd.f_yy, en.f_yy, rtol=2e-3)
    lu = th.kinetic_theory_2d_simple_shear(nu, 0.8, g0="luding")
    np.testing.assert_allclose(lu.g0, th.luding_g0(nu))
    own = th.kinetic_theory_2d_simple_shear(nu, 0.8, g0=lambda x: np.ones_like(x))
    np.testing.assert_array_equal(own.g0, 1.0)
    # Sonine corrections stay below 1 % for e >= 0.6
    for e in (0.6, 0.8):
        a = th.kinetic_theory_2d_simple_shear(nu, e)
        b = th.kinetic_theory_2d_simple_shear(nu, e, sonine=False)
        assert np.all(np.abs(a.f_xy / b.f_xy - 1) < 0.01)
        assert np.all(np.abs(a.f_yy / b.f_yy - 1) < 0.01)
    grid = th.kinetic_theory_2d_simple_shear(nu[:, None], np.array([0.6, 0.8, 0.9]))
    assert grid.f_xy.shape == (2, 3)
    assert set(grid.as_dict()) >= {"f_yy", "f_xy", "friction", "s_prime", "f_xy_kinetic"}
    with pytest.raises(ValueError):
        th.kinetic_theory_2d_simple_shear(0.3, 0.8, model="lun")
    with pytest.raises(ValueError):
        th.kinetic_theory_2d_simple_shear(0.3, 0.8, g0="carnahan")
