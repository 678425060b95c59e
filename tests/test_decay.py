"""The local decay constant (granlmp.analysis.fitting.local_decay): exact on cosh^2, the solver's local value from the
first integral, honest errors on noisy profiles, the density table, and the theory curve."""

import math

import numpy as np
import pytest

from granlmp.analysis.fitting import local_decay

from granlmp.analysis.theory import hydro

LENGTH = 60.0


def _bins(length=LENGTH, n=120):
    edges = np.linspace(0.0, length, n + 1)
    return 0.5 * (edges[1:] + edges[:-1])


@pytest.mark.parametrize("xi", (5.0, 9.0))
@pytest.mark.parametrize("given", (True, False))
def test_exact_constant_on_cosh2(xi, given):
    r = 0.99
    x = np.linspace(0.05, LENGTH - 0.05, 600)
    t = hydro.dense_profile(x, LENGTH, xi, 0.02)
    res = local_decay.local_decay_constant(x, t, 1e-6 * t, r, xi, temperature_far_wall=0.02 if given else None,
                                            length=LENGTH)
    assert len(res.c_loc) >= 6
    np.testing.assert_allclose(res.c_loc, xi * math.sqrt(1 - r * r), rtol=1e-6)
    if not given:
        assert res.temperature_far_wall.value == pytest.approx(0.02, rel=1e-9)


def test_far_wall_choices_differ_as_documented():
    """On a noiseless cosh^2 the cosh2 fit is exact; the quadratic fit is off by O((L-x)^4/xi^4)
    (here -0.16%), far less than the plain mean of the bins, which lies above T_L."""
    xi, x = 7.0, _bins()
    t = hydro.dense_profile(x, LENGTH, xi, 1.0)
    err = {m: local_decay.far_wall_temperature(x, t, 1e-3 * t, LENGTH, xi, m).value - 1.0 for m in local_decay.FAR_WALL_METHODS}
    assert abs(err["cosh2"]) < 1e-9
    assert 1e-6 < abs(err["quadratic"]) < 0.1 * err["last-bins"]
    assert err["last-bins"] < (xi / (2 * xi)) ** 2  # below the window edge's cosh^2 - 1


def test_zgen_solution_local_value_from_the_first_integral():
    """On eq. zgen's solution the windowed estimate equals the closure's pointwise c_loc, computed
    from z and the first integral (A z')^2 = 2 int A B dz by quadrature, not from the ODE."""
    r = 0.99
    sol = hydro.solve(1000.0, 20.0, LENGTH, r, grid=6001, domain="box")  # an artificial box: the paper's domain
    xi = float(hydro.dense_decay_length(r))
    x = _bins(n=240)
    eps_far = sol.z_far_wall - 1.0
    t = sol.closure.temperature_factor(sol.z_minus_one_of(x))
    t_far = sol.closure.temperature_factor(np.array([eps_far]))[0]
    res = local_decay.local_decay_constant(x, t, 1e-9 * t, r, 0.5 * xi, temperature_far_wall=t_far, length=LENGTH)
    eps = sol.z_minus_one_of(res.x)
    slope = local_decay.first_integral_slope(sol.closure, eps, eps_far)
    pointwise = local_decay.closure_decay_constant(sol.closure, r, eps, slope, eps_far)
    assert len(res.c_loc) >= 12 and res.c_loc.max() > 1.5 * res.c_loc.min()  # c_loc really varies
    # a window of xi/2 averages the slope of w over its width: measured 2e-4
    np.testing.assert_allclose(res.c_loc, pointwise, rtol=1e-3)
    # and the quadrature's slope is the ODE solution's
    state = sol.sol(res.x)
    ode_slope = np.abs(state[1] / sol.closure.flux_coefficients(state[0])[0])
    np.testing.assert_allclose(slope, ode_slope, rtol=1e-8)


def test_error_bars_cover_the_scatter():
    """200 noisy cosh^2 profiles (2% bin errors, T_L fitted each time): pulls have unit width."""
    rng = np.random.default_rng(20240611)
    r, xi, x = 0.99, 7.0, _bins()
    truth = xi * math.sqrt(1 - r * r)
    t0 = hydro.dense_profile(x, LENGTH, xi, 0.05)
    err = 0.02 * t0
    by_window = {}
    for _ in range(200):
        t = t0 + err * rng.standard_normal(len(x))
        res = local_decay.local_decay_constant(x, t, err, r, xi, length=LENGTH,
                                                options=local_decay.LocalDecayOptions(min_excess=4.0))
        for lo, pull in zip(res.x_lo, (res.c_loc - truth) / res.c_loc_err):
            by_window.setdefault(round(lo, 6), []).append(pull)
    pulls = np.concatenate([np.array(v) for v in by_window.values()])
    steady = [np.array(v) for v in by_window.values() if len(v) == 200]
    assert len(steady) >= 7
    assert 0.8 < pulls.std() < 1.25
    assert abs(pulls.mean()) < 0.15  # no bias beyond ~0.15 sigma
    # window by window too (200 draws: the std of a pull std is ~0.05)
    assert all(0.75 < v.std() < 1.3 and abs(v.mean()) < 0.3 for v in steady)


def _run(r, seed, rng_density=(0.4, 0.9)):
    """A synthetic cosh^2 run with c = 1 and a density profile rising linearly to the far wall."""
    rng = np.random.default_rng(seed)
    xi = 1.0 / math.sqrt(1 - r * r)
    length = 8 * xi
    x = _bins(length, 80)
    t0 = hydro.dense_profile(x, length, xi, 0.05)
    t = t0 * (1 + 0.01 * rng.standard_normal(len(x)))
    rho = rng_density[0] + (rng_density[1] - rng_density[0]) * x / length
    return local_decay.local_decay_constant(x, t, 0.01 * t0, r, xi, length=length, density_ratio=rho,
                                      density_ratio_err=np.full(len(x), 0.002))


def test_density_table_merges_runs():
    runs = [_run(0.99, 1), _run(0.95, 2), _run(0.9, 3)]
    edges = np.linspace(0.4, 0.9, 6)
    table = local_decay.c_loc_against_density(runs, edges)
    assert table.windows.sum() == sum(len(r.c_loc) for r in runs)
    assert np.all(np.diff(table.density_ratio) > 0)
    # every run has c = 1 everywhere: the rows agree with 1 within their errors
    assert np.all(np.abs(table.c_loc - 1.0) < 4 * table.c_loc_err)
    assert np.all(table.c_loc_err < 0.05)
    # a row of one window is that window
    single = local_decay.c_loc_against_density([runs[0]], [0.0, runs[0].density_ratio[0] + 1e-9, 1.0])
    assert single.c_loc[0] == pytest.approx(runs[0].c_loc[0], rel=1e-12)
    assert single.c_loc_err[0] == pytest.approx(runs[0].c_loc_err[0], rel=1e-12)


def test_density_where_interpolates_with_propagated_error():
    cov = np.diag([0.01, 0.008, 0.006]) ** 2
    table = local_decay.DensityTable(np.array([0.4, 0.5, 0.6, 0.7]), np.array([0.45, 0.55, 0.65]),
                               np.array([0.003, 0.003, 0.003]), np.array([1.2, 1.07, 0.98]),
                               np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)), np.zeros(3), np.zeros(3, int),
                               np.ones(3, int), cov)
    value, error = local_decay.density_where(table, 1.13)
    assert value == pytest.approx(0.45 + 0.1 * (1.13 - 1.2) / (1.07 - 1.2), rel=1e-12)
    # Monte Carlo of the rows (seeded): the linearised error is within 10% of the sampled spread
    rng = np.random.default_rng(7)
    draws = []
    for _ in range(20000):
        c = table.c_loc + rng.multivariate_normal(np.zeros(3), cov)
        rho = table.density_ratio + 0.003 * rng.standard_normal(3)
        draws.append(rho[0] + (1.13 - c[0]) * (rho[1] - rho[0]) / (c[1] - c[0]))
    assert error == pytest.approx(np.std(draws), rel=0.1)
    with pytest.raises(local_decay.DecayError, match="c_value"):
        local_decay.density_where(table, 1.5)


def test_theory_paper_closure_is_independent_of_r():
    """Where T >> T_L the paper closure's c_loc(rho) is one curve for every r (A B ~ (1 - r^2)/gamma),
    falling towards the dense limit (gamma/2)^(1/2)."""
    dens = np.array([0.45, 0.55, 0.65, 0.75, 0.85])
    a = local_decay.theory_c_loc("paper", 0.9, dens)
    b = local_decay.theory_c_loc("paper", 0.99, dens)
    np.testing.assert_allclose(a.c_loc, b.c_loc, rtol=1e-5)
    assert np.all(np.diff(a.c_loc) < 0)
    assert a.c_loc[-1] > math.sqrt(2.26 / 2)
    # smaller gamma, smaller c_loc, at every density
    c = local_decay.theory_c_loc("paper", 0.99, dens, gamma=1.66, alpha=1.23)
    assert np.all(c.c_loc < b.c_loc)


def test_bad_input_is_one_line():
    x = _bins()
    t = hydro.dense_profile(x, LENGTH, 7.0, 1.0)
    with pytest.raises(local_decay.DecayError, match=r"^restitution: must be in \[0, 1\)"):
        local_decay.local_decay_constant(x, t, 0.01 * t, 1.0, 7.0)
    with pytest.raises(local_decay.DecayError, match="^window"):
        local_decay.local_decay_constant(x, t, 0.01 * t, 0.99, -1.0)
    with pytest.raises(local_decay.DecayError, match="^far_wall"):
        local_decay.local_decay_constant(x, t, 0.01 * t, 0.99, 7.0, options=local_decay.LocalDecayOptions(far_wall="median"))
