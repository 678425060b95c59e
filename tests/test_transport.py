"""The Garzo-Dufty closure (granlmp.analysis.theory.garzo_dufty): limits, the published d = 3 forms, the
collisional-transfer projections recomputed, the constant-pressure heat flux, and solves."""

import math

import numpy as np
import pytest
from numpy.polynomial.hermite_e import hermegauss
from scipy.optimize import brentq

from granlmp.analysis.theory import hydro

from granlmp.analysis.theory import enskog
from granlmp.analysis.theory.constants import close_packing_density
from granlmp.analysis.theory.garzo_dufty import (GarzoDuftyClosure, fourth_cumulant, garzo_dufty_coefficients,
                                transport_coefficients)

ALPHAS = (0.99, 0.95, 0.9, 0.8, 0.6, 0.3)


def test_reduces_to_enskog_at_r_equal_one():
    eps = np.geomspace(1e-6, 50.0, 40)
    gd = GarzoDuftyClosure(1.0).flux_coefficients(eps)
    en = enskog.EnskogClosure(1.0).flux_coefficients(eps)
    np.testing.assert_allclose(gd[0], en[0], rtol=1e-13, atol=0)
    np.testing.assert_allclose(gd[1], en[1], rtol=0, atol=0)  # both (1 - r^2) = 0
    phi = np.linspace(1e-6, 0.85, 30)
    tc = garzo_dufty_coefficients(phi, 1.0)
    np.testing.assert_allclose(tc.conductivity, enskog.conductivity_factor(phi), rtol=1e-13)
    np.testing.assert_array_equal(tc.dufour, 0.0)
    np.testing.assert_allclose(tc.pressure, enskog.enskog_compressibility(phi, 1.0), rtol=1e-15)


def _dilute_d2(alpha):
    """Boltzmann first Sonine for disks (Brey, Dufty, Kim & Santos 1998 in d dimensions, at d = 2)."""
    a2 = 16 * (1 - alpha) * (1 - 2 * alpha ** 2) / (57 - 25 * alpha + 30 * alpha ** 2 * (1 - alpha))
    zeta = 0.5 * (1 - alpha ** 2) * (1 + 3 * a2 / 16)
    nu = (1 + alpha) / 2 * (0.5 + 15 / 8 * (1 - alpha) + (7 - 3 * alpha) * a2 / 256)
    kappa = 0.5 * (1 + 2 * a2) / (nu - 2 * zeta)
    mu = (2 * zeta * kappa + a2) / (2 * nu - 3 * zeta)
    return kappa, mu


@pytest.mark.parametrize("alpha", ALPHAS)
def test_dilute_limit_is_the_boltzmann_result(alpha):
    tc = garzo_dufty_coefficients(np.array([1e-12]), alpha)
    kappa, mu = _dilute_d2(alpha)
    assert tc.conductivity[0] == pytest.approx(kappa, rel=1e-10)
    assert tc.dufour[0] == pytest.approx(mu, rel=1e-9, abs=1e-14)


def test_dilute_values():
    # kappa*, mu* of dilute disks at alpha = 0.9 and 0.7 (first Sonine, this closed form):
    # heat conduction rises and mu* grows from 0 as the gas becomes inelastic
    assert _dilute_d2(0.9) == pytest.approx((1.02046, 0.16250), abs=2e-5)
    assert _dilute_d2(0.7) == pytest.approx((1.27799, 0.62845), abs=2e-5)
    assert fourth_cumulant(0.9) == pytest.approx(-0.026862, abs=1e-6)
    assert fourth_cumulant(1 / math.sqrt(2)) == pytest.approx(0.0, abs=1e-15)


def _carnahan_starling(phi):
    chi = (1 - phi / 2) / (1 - phi) ** 3
    dlnchi = phi * (-0.5 / (1 - phi / 2) + 3 / (1 - phi))
    return chi, dlnchi


@pytest.mark.parametrize("alpha", (0.95, 0.8, 0.5))
def test_d3_gives_the_published_hard_sphere_forms(alpha):
    """GD99 at d = 3 (with c* = 2 a2), written out as published for hard spheres."""
    phi = np.array([0.01, 0.2, 0.4])
    chi, dlnchi = _carnahan_starling(phi)
    tc = transport_coefficients(phi, alpha, chi, dlnchi, dimension=3)
    c = 32 * (1 - alpha) * (1 - 2 * alpha ** 2) / (81 - 17 * alpha + 30 * alpha ** 2 * (1 - alpha))
    p = 1 + 2 * (1 + alpha) * phi * chi
    zeta = 5 / 12 * chi * (1 - alpha ** 2) * (1 + 3 / 32 * c)
    nu = chi / 3 * (1 + alpha) * (1 + 33 / 16 * (1 - alpha) + (19 - 3 * alpha) / 1024 * c)
    kappa_k = 2 / 3 * (1 + 0.5 * (1 + p) * c + 3 / 5 * phi * chi * (1 + alpha) ** 2
                       * (2 * alpha - 1 + (0.5 * (1 + alpha) - 5 / (3 * (1 + alpha))) * c)) / (nu - 2 * zeta)
    kappa = kappa_k * (1 + 6 / 5 * phi * chi * (1 + alpha)) \
        + 256 / (25 * math.pi) * phi ** 2 * chi * (1 + alpha) * (1 + 7 / 32 * c)
    dp = 2 * (1 + alpha) * phi * chi * (1 + dlnchi)
    mu_k = 2 * ((1 + dlnchi) * zeta * kappa_k + (p + dp) / 3 * c
                - 4 / 5 * phi * chi * (1 + 0.5 * dlnchi) * (1 + alpha)
                * (alpha * (1 - alpha) + 0.25 * (4 / 3 + alpha * (1 - alpha)) * c)) / (2 * nu - 3 * zeta)
    mu = mu_k * (1 + 6 / 5 * phi * chi * (1 + alpha))
    np.testing.assert_allclose(tc.conductivity, kappa, rtol=1e-13)
    np.testing.assert_allclose(tc.dufour, mu, rtol=1e-12)
    np.testing.assert_allclose(tc.cooling_rate, zeta, rtol=1e-14)


def _transfer_projection(d, alpha, a2, source):
    """Int dV1 (m/2) V1^2 V1.K[X](V1) / (v_d d (d+2)/2) per phi chi, n = T = m = sigma = 1.

    K_i[X] is the Enskog collisional-transfer operator; its projection is
    chi sigma^d int f0(V1) X(V2) int dsigma Theta(s) s [h(V1) - h(V1')], with h = V^2 (sigma.V)/2,
    s = sigma.(V1 - V2), V1' = V1 - ((1 + alpha)/2) s sigma.  The angular integrals over the
    half sphere are done in closed form; what is left is a polynomial Gaussian moment, exact
    with 8 Gauss-Hermite nodes per coordinate.  X = T df0/dT ("A") or f0 ("B"),
    f0 = f_M (1 + a2 S2(V^2/2)).
    """
    x, w = hermegauss(8)
    w = w / math.sqrt(2 * math.pi)
    nodes = np.meshgrid(*([x] * (2 * d)), indexing="ij")
    weight = np.prod(np.meshgrid(*([w] * (2 * d)), indexing="ij"), axis=0)
    v1, v2 = np.stack(nodes[:d]), np.stack(nodes[d:])
    g = v1 - v2
    g2, gv1, v1sq, v2sq = (g * g).sum(0), (g * v1).sum(0), (v1 * v1).sum(0), (v2 * v2).sum(0)
    m2, m4 = (math.pi / 2, 3 * math.pi / 8) if d == 2 else (2 * math.pi / 3, 2 * math.pi / 5)
    iso = (m2 - m4) / (d - 1)
    beta = (1 + alpha) / 2
    phi_sigma = 0.5 * (beta * v1sq * g2 * m2 + 2 * beta * (iso * v1sq * g2 + (m4 - iso) * gv1 ** 2)
                       - 3 * beta ** 2 * g2 * gv1 * m4 + beta ** 3 * g2 * g2 * m4)

    def s2(u):
        return u * u / 2 - (d + 2) * u / 2 + d * (d + 2) / 8

    x1, x2 = v1sq / 2, v2sq / 2
    if source == "A":
        wx = (x2 - d / 2) * (1 + a2 * s2(x2)) - a2 * x2 * (x2 - (d + 2) / 2)
    else:
        wx = 1 + a2 * s2(x2)
    v_d = math.pi ** (d / 2) / (2 ** d * math.gamma(d / 2 + 1))
    return float((weight * (1 + a2 * s2(x1)) * wx * phi_sigma).sum()) / (v_d * d * (d + 2) / 2)


@pytest.mark.parametrize("d", (2, 3))
def test_collisional_transfer_terms_recomputed(d):
    """The kinetic numerators of kappa_k* and mu_k* from the recomputed projections.

    N_A = 2 + 2 a2 - p* + phi chi P_A, N_B = 1 + a2 - p* - phi dp*/dphi + (1 + phi/2 dln chi) phi chi P_B
    (the ideal-gas and pressure parts of the Chapman-Enskog sources plus the transfer
    projection, first order in a2); kappa_k* = ((d-1)/d) N_A/(nu - 2 zeta),
    mu_k* = 2 [(1 + phi dln chi) zeta kappa_k* + ((d-1)/d) N_B]/(2 nu - 3 zeta).
    """
    phi, chi, dlnchi = 0.3, 1.7, 0.9
    for alpha in (1.0, 0.9, 0.6, 0.2):
        a2 = float(fourth_cumulant(alpha, d))

        def linear(source):
            h = 1e-3
            p0 = _transfer_projection(d, alpha, 0.0, source)
            return p0 + a2 * (_transfer_projection(d, alpha, h, source) - _transfer_projection(d, alpha, -h, source)) / (2 * h)

        tc = transport_coefficients(phi, alpha, chi, dlnchi, dimension=d)
        p = float(tc.pressure)
        dp = 2 ** (d - 2) * (1 + alpha) * phi * chi * (1 + dlnchi)
        n_a = 2 + 2 * a2 - p + phi * chi * linear("A")
        n_b = 1 + a2 - p - dp + (1 + 0.5 * dlnchi) * phi * chi * linear("B")
        zeta, nu = float(tc.cooling_rate), float(tc.collision_frequency)
        kappa_k = (d - 1) / d * n_a / (nu - 2 * zeta)
        mu_k = 2 * ((1 + dlnchi) * zeta * kappa_k + (d - 1) / d * n_b) / (2 * nu - 3 * zeta)
        assert float(tc.conductivity_kinetic) == pytest.approx(kappa_k, rel=1e-9)
        assert float(tc.dufour_kinetic) == pytest.approx(mu_k, rel=1e-8, abs=1e-12)


@pytest.mark.parametrize("alpha", (0.9, 0.6))
def test_effective_conductivity_at_constant_pressure(alpha):
    """K_eff = kappa* + mu* (T/n)(dn/dT)_P, with (dn/dT)_P found by root finding P = n T p*(n)."""
    rho_c = close_packing_density()
    for phi in (0.05, 0.4, 0.7):
        n0 = 4 * phi / math.pi
        pressure = n0 * enskog.enskog_compressibility(phi, alpha)

        def density_at(temperature):
            return brentq(lambda n: n * temperature * enskog.enskog_compressibility(math.pi * n / 4, alpha)
                          - pressure, 1e-9, rho_c * 0.9999, xtol=1e-15, rtol=1e-15)

        h = 1e-5
        dn_dt = (density_at(1 + h) - density_at(1 - h)) / (2 * h)
        tc = garzo_dufty_coefficients(np.array([phi]), alpha)
        expected = tc.conductivity[0] + tc.dufour[0] * dn_dt / n0
        assert tc.effective_conductivity[0] == pytest.approx(expected, rel=1e-7)
        assert tc.effective_conductivity[0] < tc.conductivity[0]


def test_solution_satisfies_the_dimensional_energy_balance():
    """d/dx(kappa_0 K_eff dT/dx) = zeta n T on the solved profile, T = (P/rho_c) f(z)."""
    sol = hydro.solve(300.0, 20.0, 30.0, 0.95, closure="garzo-dufty", grid=2001)
    cl = sol.closure
    pressure, rho_c = 3.0, close_packing_density()
    x = sol.x
    eps = sol.z_minus_one
    temperature = pressure / rho_c * cl.temperature_factor(eps)
    n = rho_c / (1 + eps)
    tc = cl.coefficients(eps)
    flux = 2 * np.sqrt(temperature / math.pi) * tc.effective_conductivity * np.gradient(temperature, x, edge_order=2)
    lhs = np.gradient(flux, x, edge_order=2)
    zeta = tc.cooling_rate * 2 * n * math.sqrt(math.pi) * np.sqrt(temperature)
    rhs = zeta * n * temperature
    inner = slice(20, -20)
    # second differences on a 2001-point grid (h = 0.015): truncation below 1e-5 relative
    np.testing.assert_allclose(lhs[inner], rhs[inner], rtol=2e-5)


@pytest.mark.slow  # a long physics check (the default run stays under 10 minutes)
@pytest.mark.parametrize("restitution", (0.9, 0.99))
def test_solves_across_densities(restitution):
    length = float(round(4 * 1.06 / math.sqrt(1 - restitution ** 2)))  # the Fig. 2 boxes, 4 xi_paper
    width = 20.0
    for fill in (0.1, 0.3, 0.5, 0.8):  # of close packing of the centres' domain [d/2, L - d/2]
        n_particles = fill * close_packing_density() * width * (length - 1.0)
        sol = hydro.solve(n_particles, width, length, restitution, closure="garzo-dufty")
        assert sol.success and abs(sol.normalisation_error) < 1e-9
        assert sol.max_residual < 1e-6
        enskog = hydro.solve(n_particles, width, length, restitution, closure="enskog")
        # the mu dn/dx flux lowers the effective conductivity: a steeper profile than Enskog's
        assert sol.density_ratio[0] < enskog.density_ratio[0] < enskog.density_ratio[-1] < sol.density_ratio[-1]
