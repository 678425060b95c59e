"""The Enskog closure (granlmp.analysis.theory.enskog): limits and a finite profile."""

import math

import numpy as np
import pytest

from granlmp.analysis.theory import hydro

from granlmp.analysis.theory import enskog
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.eos import henderson_compressibility


def test_dilute_elastic_limits():
    """kappa_0 = (2/sigma) sqrt(T/pi) for disks; kappa/kappa_0 -> 1; zeta = 0 at r = 1; Z -> Henderson."""
    assert enskog.dilute_conductivity(4.0) == pytest.approx(2 * math.sqrt(4 / math.pi))
    assert enskog.conductivity_factor(1e-9) == pytest.approx(1.0, abs=1e-8)
    assert enskog.thermal_conductivity(1e-9, 1.0) == pytest.approx(2 / math.sqrt(math.pi), rel=1e-8)
    assert enskog.cooling_rate(0.3, 1.0, 1.0) == 0.0
    phi = np.linspace(0.01, 0.7, 8)
    np.testing.assert_allclose(enskog.enskog_compressibility(phi, 1.0), henderson_compressibility(phi), rtol=1e-12)


def test_cooling_rate_matches_energy_loss_of_maxwellian_pairs():
    """zeta n T = (n^2 chi sigma/2) (4/3) <g^3> (1 - r^2)/4, <g^3> = 6 sqrt(pi) T^(3/2) (Monte Carlo, 1%)."""
    rng = np.random.default_rng(3)
    g = rng.normal(0.0, math.sqrt(2.0), size=(400_000, 2))  # relative velocity, T = 1
    mean_g3 = np.mean(np.linalg.norm(g, axis=1) ** 3)
    assert mean_g3 == pytest.approx(6 * math.sqrt(math.pi), rel=1e-2)
    n, r = 0.2, 0.8
    chi = float(enskog.contact_value(math.pi * n / 4))
    loss = n * n * chi / 2 * (4 / 3) * 6 * math.sqrt(math.pi) * (1 - r * r) / 4
    assert enskog.cooling_rate(n, 1.0, r) * n == pytest.approx(loss, rel=1e-12)


def test_enskog_profile_is_finite_and_normalised():
    sol = hydro.solve(600, 20.0, 60.0, 0.99, closure="enskog")
    assert sol.success and np.all(np.isfinite(sol.z)) and np.all(sol.z > 1)
    assert abs(sol.normalisation_error) < 1e-8 and sol.max_residual < 1e-5
    quad = hydro.solve_quadrature(600, 20.0, 60.0, 0.99, closure="enskog")
    np.testing.assert_allclose(sol.z_of(quad.x), quad.z, rtol=1e-6)
    temp = sol.temperature(reference=(0.0, 1.0))
    assert np.all(np.diff(temp) < 0)


def test_enskog_dilute_limit_is_paper_with_gamma_alpha2_16_over_pi():
    """Dilute Enskog = the paper's dilute equation with gamma alpha^2 = 16/pi (module docstring).

    z ~ 1000: both closures' O(1/z) corrections differ, so 1% on z - z_L.
    """
    r = 0.7
    gamma = 2.26
    alpha = math.sqrt(16 / math.pi / gamma)
    a = hydro.solve(200, 200.0, 800.0, r, closure="enskog")
    b = hydro.solve(200, 200.0, 800.0, r, gamma, alpha)
    span = b.z_heated_wall - b.z_far_wall
    np.testing.assert_allclose(a.z - a.z_far_wall, b.z - b.z_far_wall, atol=0.01 * span)
    assert float(enskog.enskog_dilute_decay_length(r)) == pytest.approx(
        float(hydro.dilute_decay_length(r, gamma, alpha)), rel=1e-12)


def test_enskog_too_dense_is_a_clear_error():
    """Henderson's chi keeps T finite at close packing; the closure cannot hold 0.72 rho_c here."""
    with pytest.raises(HydroError, match="^n_particles"):
        hydro.solve(1000, 20.0, 60.0, 0.99, closure="enskog")
