"""The density equation (eq. zgen + bcnorm): coefficients, limits, cross-checks, extremes."""

import math

import numpy as np
import pytest

from granlmp.analysis.theory import closures

from granlmp.analysis.theory import hydro
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.constants import close_packing_density
from granlmp.analysis.theory.hydro import solve

RHO_C = close_packing_density()


# ----------------------------------------------------------------------------- coefficients
def test_zgen_coefficients_follow_from_energy_balance():
    """A, B of eq. zgen equal eq. m3 written with eq. pressgen and eq. lgen, up to one constant.

    Eq. m3 divided by rho_c (P/rho_c)^(3/2) gives A_m3 = (alpha l + d)^2/l f^(1/2) f'/z and
    B_m3 = (1 - r^2)/gamma f^(3/2)/(z l), f = z(z-1)/(z+1); the paper's A and B are both
    sqrt(32/3)/d times these.  Rounding only: 1e-12.
    """
    cl = closures.PaperClosure(0.9, 2.26, 1.15)
    eps = np.logspace(-6, 4, 41)
    z = 1 + eps
    a_paper, b_paper = cl._zgen_coefficients(eps)
    l = z * eps / (closures.SQRT_32_3 * (z - closures.A_LGEN))
    f = z * eps / (z + 1)
    f_prime = (z * z + 2 * z - 1) / (z + 1) ** 2
    a_m3 = (1.15 * l + 1) ** 2 / l * np.sqrt(f) * f_prime / z
    b_m3 = (1 - 0.81) / 2.26 * f ** 1.5 / (z * l)
    np.testing.assert_allclose(a_paper / a_m3, closures.SQRT_32_3, rtol=1e-12)
    np.testing.assert_allclose(b_paper / b_m3, closures.SQRT_32_3, rtol=1e-12)


def test_lgen_limits():
    """l = 1/(sqrt 8 rho d) at low density, (rho_c - rho) d/(2 rho_c) near close packing."""
    cl = closures.PaperClosure(0.9)
    big = np.array([1e6])
    assert cl._mean_free_path(big)[0] == pytest.approx(big[0] / (math.sqrt(8) * RHO_C), rel=1e-5)
    small = np.array([1e-8])  # rho_c - rho = rho_c eps / z
    assert cl._mean_free_path(small)[0] == pytest.approx(small[0] / 2, rel=1e-7)


def test_closed_form_log_coefficients_match_finite_differences():
    """R and h' of the log-variable form (closed form) against the generic 5-point route (1e-7)."""
    cl = closures.PaperClosure(0.95, 2.26, 1.15)
    eps = np.logspace(-30, 5, 36)
    rate, hprime = cl.log_coefficients(eps)
    rate_fd, hprime_fd = closures.Closure.log_coefficients(cl, eps)
    np.testing.assert_allclose(rate, rate_fd, rtol=1e-12)
    np.testing.assert_allclose(hprime, hprime_fd, rtol=1e-7)
    # the limits quoted in the module docstring
    assert rate[0] == pytest.approx((1 - 0.95 ** 2) / 2.26, rel=1e-12)
    assert hprime[0] == pytest.approx(0.5, abs=1e-12)
    assert hprime[-1] == pytest.approx(1.5, abs=1e-3)


# ----------------------------------------------------------------------------- solver
def test_normalisation_residual_and_boundary_condition():
    sol = solve(1000, 20.0, 60.0, 0.99)
    assert sol.success and sol.status == 0
    assert abs(sol.normalisation_error) < 1e-9  # the brief asks for 1e-6
    # the returned grid integrates to N too (trapezoid on 2001 points: error ~1e-7)
    fine = solve(1000, 20.0, 60.0, 0.99, grid=2001)
    assert RHO_C * 20.0 * np.trapezoid(fine.density_ratio, fine.x) == pytest.approx(1000, rel=1e-6)
    assert sol.max_residual < 1e-6
    state = sol.sol(np.array([60.0]))
    assert state[1][0] == 0.0  # A dz/dx = 0 at x = L
    assert np.all(np.diff(sol.z) < 0)  # denser away from the heated wall
    assert sol.z_of(np.array([0.0]))[0] == pytest.approx(sol.z_heated_wall)


@pytest.mark.parametrize("case", [(1000, 20.0, 60.0, 0.99), (300, 20.0, 120.0, 0.9), (200, 10.0, 40.0, 0.5)])
def test_against_independent_quadrature(case):
    """Shooting with solve_ivp against quadrature of the first integral (no ODE solver).

    Simpson on 4001 points limits the quadrature to ~1e-7; tolerance 1e-6.
    """
    sol = solve(*case)
    quad = hydro.solve_quadrature(*case)
    assert abs(quad.normalisation_error) < 1e-8
    np.testing.assert_allclose(sol.z_of(quad.x), quad.z, rtol=1e-6)


def test_dense_limit_decay_length():
    """Near close packing the solver's T = (z - 1) x const follows cosh^2((L - x)/2 xi).

    Mean density 0.999 rho_c, so z - 1 <~ 1e-2 and the corrections to the dense limit
    are O(z - 1): the fitted xi is within 1% (it is within 0.3%).  On the paper's box [0, L], where
    the limit's formulas are written.
    """
    r, length = 0.99, 40.0
    xi = float(hydro.dense_decay_length(r))
    n = 0.999 * RHO_C * 10.0 * length
    sol = solve(n, 10.0, length, r, grid=401, domain="box")
    assert sol.z_minus_one.max() < 2e-2
    temp = sol.temperature(pressure=1.0)
    from scipy.optimize import curve_fit

    (t_far, xi_fit), _ = curve_fit(lambda x, t, k: hydro.dense_profile(x, length, k, t), sol.x, temp,
                                   p0=(temp[-1], 5.0))
    assert xi_fit == pytest.approx(xi, rel=1e-2)
    # and the normalised dense-limit profile itself
    z_far, _ = hydro.dense_limit_solution(n, 10.0, length, r, domain="box")
    assert z_far - 1 == pytest.approx(sol.z_far_wall - 1, rel=2e-2)
    # the same on the centres' domain [d/2, L - d/2]: the dense limit is that of a box L - d long
    n_c = 0.999 * RHO_C * 10.0 * (length - 1.0)
    centres = solve(n_c, 10.0, length, r, grid=401)
    z_far_c, _ = hydro.dense_limit_solution(n_c, 10.0, length, r)
    assert z_far_c - 1 == pytest.approx(centres.z_far_wall - 1, rel=2e-2)
    assert centres.x[0] == 0.5 and centres.x[-1] == length - 0.5


def test_dilute_limit_implicit_formula():
    """z >> 1: the solver follows the paper's implicit solution with its own z(L).

    z ~ 300..1000; corrections to the dilute limit are O(1/z) x O(1) coefficients
    (A = alpha^2 z^(1/2) (1 + O(3/z))): within 1% in L - x(z) over the box.
    """
    r, length, width = 0.7, 800.0, 200.0
    sol = solve(200, width, length, r, grid=401)
    assert sol.z.min() > 100
    eta = float(hydro.dilute_decay_length(r))
    z_model = hydro.dilute_profile(sol.x, length, eta, sol.z_far_wall)
    # compare z - z_L (the part that varies)
    span = sol.z_heated_wall - sol.z_far_wall
    assert span > 50
    np.testing.assert_allclose(z_model - sol.z_far_wall, sol.z - sol.z_far_wall, rtol=0.0, atol=0.01 * span)
    # the implicit formula at the solver's z0 and z_L gives x = L at z_L (consistency, 1%)
    x_far = hydro.dilute_implicit_x(sol.z_far_wall, sol.z_heated_wall, sol.z_far_wall, eta)
    assert x_far == pytest.approx(length, rel=1e-2)


def test_dilute_linear_near_heated_wall():
    """z(0) >> z(L) >> 1: slope near x = 0 is -1/eta (eq. lddzdx with z >> z_L), within 2%.

    z(L) ~ 30 and z(0) ~ 900: sqrt(1 - z_L/z) and O(3/z) corrections are ~1-2%.
    """
    r, length, width = 0.5, 400.0, 4.0
    sol = solve(20, width, length, r, grid=4001)
    eta = float(hydro.dilute_decay_length(r))
    assert sol.z_heated_wall > 20 * sol.z_far_wall
    slope = (sol.z[5] - sol.z[0]) / (sol.x[5] - sol.x[0])
    assert slope == pytest.approx(-1 / eta, rel=2e-2)


# ----------------------------------------------------------------------------- extremes
def test_elastic_limit_is_uniform_without_division_by_zero():
    """r = 1: uniform at N / ((L - d) W rho_c) on the centres' domain (closed form), N / (L W rho_c) on the box."""
    exact = solve(1000, 20.0, 60.0, 1.0)
    assert exact.success and exact.sol is None
    np.testing.assert_allclose(exact.density_ratio, 1000 / (RHO_C * 20 * 59), rtol=1e-15)
    box = solve(1000, 20.0, 60.0, 1.0, domain="box")
    np.testing.assert_allclose(box.density_ratio, 1000 / (RHO_C * 20 * 60), rtol=1e-15)
    assert exact.max_residual == 0.0
    near = solve(1000, 20.0, 60.0, 1 - 1e-12)
    # z varies by O((1 - r^2) L^2/xi^2 ...) ~ 1e-9: continuous with r = 1
    np.testing.assert_allclose(near.z, exact.z, rtol=1e-9)
    assert abs(near.normalisation_error) < 1e-9


@pytest.mark.parametrize("r", [0.0, 0.1])
def test_small_restitution(r):
    """xi ~ 1 d: a 60 d box spans ~50 xi, z - 1 from ~35 down to ~1e-16."""
    sol = solve(1000, 20.0, 60.0, r)
    assert sol.success and np.all(np.isfinite(sol.z)) and np.all(sol.z_minus_one > 0)
    assert sol.z_minus_one[-1] < 1e-10 and sol.z_minus_one[0] > 10
    assert abs(sol.normalisation_error) < 1e-9 and sol.max_residual < 1e-6


@pytest.mark.parametrize("domain, length", [("centres", 59.0), ("box", 60.0)])
@pytest.mark.parametrize("gap", [1e-6, 1e-12])
def test_close_packing(gap, domain, length):
    """Mean density (1 - gap) rho_c over the domain (L - d = 59 for centres, L = 60 for the box): z - 1 ~ gap,
    represented without cancellation."""
    n = (1 - gap) * RHO_C * 20 * length
    sol = solve(n, 20.0, 60.0, 0.99, domain=domain)
    assert sol.success and np.all(sol.z_minus_one > 0) and np.all(np.isfinite(sol.z_minus_one))
    assert sol.z_minus_one.max() < 1e4 * gap
    assert abs(sol.normalisation_error) < 1e-9


def test_very_dilute():
    sol = solve(10, 100.0, 1000.0, 0.9)
    assert sol.success and sol.z.min() > 1000
    assert abs(sol.normalisation_error) < 1e-9 and sol.max_residual < 1e-6


def test_long_box_many_decades():
    """L = 100 xi at mean density 0.7 rho_c: z - 1 spans ~30 decades; the dense part decays with xi."""
    r = 0.99
    xi = float(hydro.dense_decay_length(r))
    length = 100 * xi
    sol = solve(0.7 * RHO_C * 20 * length, 20.0, length, r, grid=1001)
    assert sol.success and np.all(sol.z_minus_one > 0)
    decades = math.log10(sol.z_minus_one[0] / sol.z_minus_one[-1])
    assert decades > 25
    assert abs(sol.normalisation_error) < 1e-9 and sol.max_residual < 1e-6
    # deep in the dense part (z - 1 < 1e-6, L - x >> xi): d ln(z - 1)/dx = -1/xi within 1%
    sel = (sol.z_minus_one < 1e-6) & (sol.x < length - 10 * xi)
    slope = np.polyfit(sol.x[sel], np.log(sol.z_minus_one[sel]), 1)[0]
    assert slope == pytest.approx(-1 / xi, rel=1e-2)


@pytest.mark.parametrize("kwargs, name", [
    (dict(n_particles=RHO_C * 20 * 60), "n_particles"),
    (dict(n_particles=2 * RHO_C * 20 * 60), "n_particles"),
    (dict(n_particles=-1), "n_particles"),
    (dict(width=0.0), "width"),
    (dict(restitution=1.5), "restitution"),
    (dict(gamma=float("nan")), "gamma"),
    (dict(alpha=-1.0), "alpha"),
    (dict(closure="magic"), "closure"),
    (dict(eos="ideal"), "eos"),
])
def test_bad_input_is_a_clear_error(kwargs, name):
    args = dict(n_particles=1000, width=20.0, length=60.0, restitution=0.9)
    args.update(kwargs)
    with pytest.raises(HydroError) as info:
        solve(**args)
    assert str(info.value).startswith(name) and "\n" not in str(info.value)


def test_temperature_from_eos():
    """T = P z (z - 1)/(rho_c (z + 1)) (eq. pressgen); reference temperature reproduced."""
    sol = solve(1000, 20.0, 60.0, 0.99)
    temp = sol.temperature(pressure=2.0)
    np.testing.assert_allclose(temp, 2.0 * sol.z * (sol.z - 1) / (RHO_C * (sol.z + 1)), rtol=1e-12)
    t_ref = sol.temperature(reference=(0.0, 1.0))
    assert t_ref[0] == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(HydroError):
        sol.temperature()


def test_other_eos_close_to_pressgen():
    """With Tonks' EOS (within 1.3% of pressgen) the profile moves by a few percent at most."""
    a = solve(600, 20.0, 60.0, 0.99)
    b = solve(600, 20.0, 60.0, 0.99, eos="tonks")
    assert b.success and abs(b.normalisation_error) < 1e-8
    np.testing.assert_allclose(b.density_ratio, a.density_ratio, rtol=0.05)


@pytest.mark.slow  # a long physics check (the default run stays under 10 minutes)
def test_luding_eos_profile():
    """The accurate global EOS (Luding 2001) in the paper's closure: a finite, normalised profile
    within 10% of eq. pressgen's at mean density 0.72 rho_c (the EOSs differ by up to ~15% in Z near phi ~ 0.7)."""
    a = solve(1000, 20.0, 60.0, 0.99)
    b = solve(1000, 20.0, 60.0, 0.99, eos="luding")
    assert b.success and abs(b.normalisation_error) < 1e-8 and b.max_residual < 1e-4
    np.testing.assert_allclose(b.density_ratio, a.density_ratio, rtol=0.1)
