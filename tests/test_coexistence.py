"""The coexistence solve (fluid branch, jump, solid branch): granlmp.analysis.theory.coexistence."""

import math
import warnings

import numpy as np
import pytest

from granlmp.analysis.theory import coexistence as co
from granlmp.analysis.theory import hydro
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.constants import FREEZING_AREA_FRACTION
from granlmp.scene import load_scene

FIG2 = "inputs/scenes/fig2/r{}.toml"


def fig2_box(r):
    s = load_scene(FIG2.format(r)).system
    return s.n_particles, s.width, s.length, s.restitution


@pytest.fixture(autouse=True)
def _no_numpy_warnings():
    """No RuntimeWarning escapes a solve: the integrator's rejected trial steps overflow in the closures
    (hydro.QUIET_TRIAL_STEPS) and a bin wholly on one side of the front has 0 / 0 pieces; before they
    were silenced where they arise, `granlmp solve --closure predicted` printed 2-20 of them a solve."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


def test_coexistence_point_equal_beta_p_and_solid_denser():
    """beta P (= rho_c / f) is the same on both sides of the jump; the solid is denser than phi_f."""
    fl, so = co.make_branches(0.99, "enskog", "henderson")
    eps_f, eps_s, f_coex = co.coexistence_point(fl, so)
    assert co._phi_of_eps(eps_f) == pytest.approx(FREEZING_AREA_FRACTION, abs=1e-15)
    assert so.temperature_factor(np.array([eps_s]))[0] == pytest.approx(f_coex, rel=1e-12)
    assert co._phi_of_eps(eps_s) > FREEZING_AREA_FRACTION + 0.01  # Henderson's beta P at 0.70 is above the measured


def test_tabulated_closure_matches_the_closure():
    """The table reproduces the measured-contact Enskog closure's R, h', f away from the measured table's knots
    (within 1e-2 of a knot in ln(z - 1) the closure's own finite differences, +-4e-3, straddle the kink of A, the table
    does not: there they differ by design).  Median error of R measured 2e-12."""
    _, so = co.make_branches(0.99, "enskog", "measured")
    rng = np.random.default_rng(7)
    eps = np.exp(rng.uniform(math.log(1e-6), math.log(0.29), 400))
    away = np.min(np.abs(np.log(eps)[:, None] - np.array(so.cuts)[None, :]), axis=1) > 1e-2
    eps = eps[away]
    r_tab, h_tab = so.log_coefficients(eps)
    direct = getattr(so.base, "direct_log_coefficients", so.base.log_coefficients)
    r_dir, h_dir = direct(eps)
    assert np.max(np.abs(r_tab / r_dir - 1)) < 1e-4  # measured max 1.0e-5
    # h' relative to its size: where the solid's h' is steep (|h'| ~ 40 at area fraction 0.717, between knots
    # 0.7123 and 0.7191) the closure's own 5-point difference (step 2e-3 in ln(z - 1)) is the less exact of the
    # two: its step -> 0 converges to the table's value (-39.18729 at z - 1 = 0.2654) within 4e-5, 2e-4 of h'
    assert np.max(np.abs(h_tab - h_dir) / np.maximum(1.0, np.abs(h_dir))) < 1e-3
    assert np.max(np.abs(so.temperature_factor(eps) / so.base.temperature_factor(eps) - 1)) < 1e-8
    scalar = np.array([so.scalar_log_coefficients(math.log(e)) for e in eps])
    np.testing.assert_allclose(scalar[:, 0], r_tab, rtol=1e-9)
    np.testing.assert_allclose(scalar[:, 1], h_tab, rtol=1e-9, atol=1e-9)


def test_same_closure_both_sides_no_jump_equals_hydro_solve():
    """(b) Invariant: the fluid closure continued as the solid (phi_s = phi_f, no jump) is hydro.solve
    (the Fig. 2 box at r = 0.9, which crosses phi_f at x = 1.97)."""
    n, w, length, r = fig2_box("0.900")
    sol = co.solve_coexistence(n, w, length, r, closure="enskog", contact="henderson", solid="fluid")
    ref = hydro.solve(n, w, length, r, closure="enskog", contact="henderson")
    assert sol.phases == "coexistence" and sol.phi_solid == sol.phi_fluid
    assert sol.x[0] < sol.front < sol.x[-1]
    assert np.max(np.abs(sol.z / ref.z - 1)) < 1e-7  # both rtol 1e-9 (measured 7e-10)
    assert abs(ref.density_ratio_of(sol.front) * co.AREA_FRACTION_CLOSE - FREEZING_AREA_FRACTION) < 1e-7


def test_all_fluid_box_is_hydro_solve_exactly():
    """(c) A box whose far wall stays below phi_f gives hydro.solve's arrays, bit for bit."""
    args = (120, 20.0, 12.0, 0.99)
    sol = co.solve_coexistence(*args, closure="enskog", contact="henderson")
    ref = hydro.solve(*args, closure="enskog", contact="henderson")
    assert sol.phases == "fluid" and math.isnan(sol.front)
    assert ref.density_ratio[-1] * co.AREA_FRACTION_CLOSE < FREEZING_AREA_FRACTION
    for name in ("x", "z", "density_ratio", "z_minus_one"):
        np.testing.assert_array_equal(getattr(sol, name), getattr(ref, name))
    np.testing.assert_array_equal(sol.temperature(reference=(sol.x[0], 1.0)), ref.temperature(reference=(ref.x[0], 1.0)))


def test_too_many_disks_is_one_line_error():
    """(d) N beyond what fluid + solid hold: a one-line HydroError naming n_particles, not 'no solution'."""
    with pytest.raises(HydroError) as err:
        co.solve_coexistence(640, 20.0, 30.0, 0.99, closure="enskog", contact="henderson", solid="fluid")
    text = str(err.value)
    assert "\n" not in text and text.startswith("n_particles:") and "fluid + solid" in text
    with pytest.raises(HydroError, match=r"^closure: the coexistence solve takes"):
        co.solve_coexistence(554, 20.0, 30.0, 0.99, closure="paper")


@pytest.fixture(scope="module")
def fig2_r09():
    """The Fig. 2 box at r = 0.9 (N = 185, 20 x 10), Enskog + Henderson fluid, measured solid, both methods
    (shooting at rtol 1e-8 to keep the default tests short)."""
    n, w, length, r = fig2_box("0.900")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # as _no_numpy_warnings
        sol = co.solve_coexistence(n, w, length, r, closure="enskog", contact="henderson", rtol=1e-8)
        quad = co.solve_coexistence_quadrature(n, w, length, r, closure="enskog", contact="henderson")
    return (n, w, length, r), sol, quad


def test_shooting_and_quadrature_agree_through_the_front(fig2_r09):
    """(a) The ODE shooting and the first-integral quadrature (no ODE solver) agree: front within 2e-5 d,
    z within 2e-5 away from the front (measured at rtol 1e-8: 4.4e-6 d and 3.2e-6; at the default
    rtol 1e-10: 1.9e-7 d and 1.9e-7)."""
    _, sol, quad = fig2_r09
    assert sol.phases == "coexistence"
    assert abs(sol.front - quad.front) < 2e-5
    away = np.abs(quad.x - sol.front) > 1e-4
    assert np.max(np.abs(sol.z_of(quad.x[away]) / quad.z[away] - 1)) < 2e-5
    assert abs(sol.normalisation_error) < co.NORMALISATION_TOLERANCE and abs(quad.normalisation_error) < 1e-9
    # the jump: phi_f on the fluid side, the solid's density on the other
    below, above = sol.z_of(np.array([sol.front - 1e-9, sol.front + 1e-9]))
    assert co.AREA_FRACTION_CLOSE / below == pytest.approx(FREEZING_AREA_FRACTION, abs=1e-6)
    assert co.AREA_FRACTION_CLOSE / above == pytest.approx(sol.phi_solid, abs=1e-6)
    # T continuous at the front (beta P equal), heat flux A z' continuous
    t_below, t_above = sol.temperature(np.array([sol.front - 1e-9, sol.front + 1e-9]), pressure=1.0)
    assert t_below == pytest.approx(t_above, rel=1e-6)
    q_below, q_above = sol.sol(np.array([sol.front - 1e-9, sol.front + 1e-9]))[1]
    assert q_below == pytest.approx(q_above, rel=1e-6)


def test_fig2_front_is_inside_the_box(fig2_r09):
    """(e) The Fig. 2 box at r = 0.9 has a front inside the box, and the bin averages (split at the
    front) hold N."""
    (n, w, length, _), sol, _ = fig2_r09
    assert sol.success and sol.x[0] < sol.front < sol.x[-1]
    edges = np.arange(0.0, length + 1e-9, 0.5)
    bins = sol.bin_density_ratio(edges)
    assert np.sum(bins * 0.5) * w * co.close_packing_density() == pytest.approx(n, rel=2 * co.NORMALISATION_TOLERANCE)


@pytest.mark.slow
def test_fig2_r099_predicted_front_shooting_and_quadrature():
    """Slow (~1 min): the r = 0.99 box (L = 30), the predicted closure (measured contact value on both
    branches, so no jump), default rtol; shooting against quadrature (front to 1e-5 d)."""
    n, w, length, r = fig2_box("0.990")
    sol = co.solve_predicted(n, w, length, r)
    quad = co.solve_coexistence_quadrature(n, w, length, r, **{k: v for k, v in co.PREDICTED.items()})
    assert sol.success and sol.x[0] < sol.front < sol.x[-1]
    assert abs(sol.front - quad.front) < 1e-5


def _solve_args(tmp_path, **kw):
    import types
    base = dict(n_particles=120.0, width=20.0, length=12.0, restitution=0.99, closure="enskog", phases="coexistence",
                contact="henderson", grid=51, domain="centres", pressure=None, temperature_far_wall=None,
                temperature_heated_wall=None, out=str(tmp_path / "z.csv"))
    base.update(kw)
    return types.SimpleNamespace(**base)


def test_cli_phases_writes_the_same_columns_and_refuses_bad_input(tmp_path):
    """granlmp solve --phases coexistence: same CSV columns (an all-fluid box: hydro.solve's numbers);
    bad --phases / --closure combinations are one-line HydroErrors (exit 2 in the CLI)."""
    from granlmp.workflows import commands
    assert commands.solve_main(_solve_args(tmp_path)) == 0
    lines = (tmp_path / "z.csv").read_text().splitlines()
    assert lines[0] == "x,z,density_ratio,temperature,z_minus_one" and len(lines) == 52
    far = [float(v) for v in lines[-1].split(",")]
    assert far[1] == pytest.approx(1.0 + far[4], rel=1e-15) and far[2] * co.AREA_FRACTION_CLOSE < FREEZING_AREA_FRACTION
    for kw, start in ((dict(phases="solid"), "--phases:"), (dict(closure="paper"), "--closure:"),
                      (dict(closure="predicted", domain="box"), "--domain:")):
        with pytest.raises(HydroError) as err:
            commands.solve_main(_solve_args(tmp_path, **kw))
        assert str(err.value).startswith(start) and "\n" not in str(err.value)
