"""The heated wall's kinetic layer (analysis/theory/wall_layer.py): closed forms, the dilute coefficient, bad
input, and the jump against the exact engine (a short seeded run by default, longer ones with --runslow)."""

import math

import numpy as np
import pytest

import granlmp
from granlmp import cli
from granlmp.analysis.theory import hydro
from granlmp.analysis.theory.wall_layer import (JUMP_COEFFICIENT, gradient_factor, mean_free_path,
                                                wall_layer)
from granlmp.errors import InputError


def test_jump_coefficient_of_disks():
    # (2 gamma / (gamma + 1)) / Pr with gamma = c_p/c_v = 2, Pr = 1/2 (kappa_0 = 4 eta_0 for disks)
    assert JUMP_COEFFICIENT == pytest.approx(8.0 / 3.0, rel=1e-15)
    # 2D mean free path: mean speed sqrt(pi T/2) over the collision rate n d chi sqrt(pi T)
    assert mean_free_path(0.1, 1.0) == pytest.approx(1.0 / (math.sqrt(2.0) * 0.1), rel=1e-15)


@pytest.mark.parametrize("condition", ["maxwell", "energy-flux", "smoluchowski"])
def test_jump_vanishes_with_the_gradient(condition):
    """r -> 1: no dissipation, no heat flux, no gradient, no jump; the jump falls as 1 - r^2."""
    uniform = hydro.solve(110, 10.0, 20.0, 1.0, closure="enskog")
    assert wall_layer(uniform, 1.0, condition=condition).jump == 0.0
    jumps = [wall_layer(hydro.solve(110, 10.0, 20.0, r, closure="enskog"), 1.0, condition=condition).jump
             for r in (0.9999, 0.99999)]
    assert jumps[0] > 0 and jumps[1] > 0
    # the ratio tends to (1 - r2^2)/(1 - r1^2) up to O(L^2 (1 - r^2)): 8% at r = 0.999, 1 - r = 1e-4 here
    assert jumps[1] / jumps[0] == pytest.approx((1 - 0.99999 ** 2) / (1 - 0.9999 ** 2), rel=0.02)


@pytest.mark.parametrize("condition, zeta", [("energy-flux", 8.0 / 3.0), ("maxwell", 4.0 / 3.0)])
def test_dilute_small_jump_limit_is_smoluchowski(condition, zeta):
    """Dilute, nearly elastic: T_w - T = zeta lambda |dT/dx|, lambda = 1/(sqrt(2) n d), zeta = 8/3 for the
    full-Maxwellian incoming half, 4/3 with its Chapman-Enskog distortion (linearised closed forms)."""
    sol = hydro.solve(20, 100.0, 100.0, 0.9999, closure="enskog")  # rho/rho_c ~ 1.7e-3
    w = wall_layer(sol, 1.0, condition=condition)
    x_lo = sol.parameters["x_lo"]
    n = float(sol.density_ratio_of(np.array([x_lo]))[0]) * sol.parameters["rho_close"]
    slope = w.pressure * gradient_factor(sol)
    expected = zeta * slope / (math.sqrt(2.0) * n)
    # corrections: O(phi) ~ 2e-3 (chi, kappa), O(jump) ~ 1e-4 (linearisation); measured 0.1% and 0.2%
    assert 0 < w.jump < 0.01
    assert w.jump == pytest.approx(expected, rel=0.005)
    # the heat the wall puts in is the closure's own conduction at the wall (Enskog kappa ~ kappa_0)
    kappa0 = 2.0 * math.sqrt(w.temperature_gas / math.pi)
    assert w.heat_flux == pytest.approx(kappa0 * slope, rel=0.01)


def test_bad_input_one_line():
    sol = hydro.solve(110, 10.0, 20.0, 0.99)
    for kwargs, field in (({"condition": "slip"}, "condition"), ({"wall_temperature": -1.0}, "wall_temperature")):
        with pytest.raises(InputError) as err:
            wall_layer(sol, **{"wall_temperature": 1.0, **kwargs})
        assert str(err.value).startswith(field + ":") and "\n" not in str(err.value)


DENSE = dict(n=388, length=21.0, width=20.0, r=0.98)  # inputs/scenes/fig2/r0.980.toml


def _fluid_bins(run, count):
    p = run.profiles
    return p[p.reachable_fraction >= 1.0].head(count)


def _predicted(n, length, width, r, x, condition):
    sol = hydro.solve(n, width, length, r, closure="enskog")
    w = wall_layer(sol, 1.0, condition=condition)
    return w, sol.temperature(x, pressure=w.pressure)


def test_jump_moves_prediction_toward_exact_engine(tmp_path):
    """388 disks, 21 x 20, r = 0.98, 300 time units (~2 s): the T of fluid bins 2-4 (x = 1.25 - 2.25 d; bin 1
    is inside the Knudsen layer) lies nearer the jump prediction than the T(x_lo) = 1 one, by more than
    3 of its block errors, and so does the heated wall's pressure.  Measured over seeds 1-8: the smallest margin
    is 4.8 block errors in T, 34 in P (the seeds' P scatter, 0.09, is 3 times P's block error: still 10)."""
    scene = granlmp.load_scene("inputs/scenes/fig2/r0.980.toml", run__equilibration_time=100.0,
                               run__sampling_time=200.0)
    run = granlmp.run(scene, engine="reference", seed=3, out=tmp_path / "run")
    bins = _fluid_bins(run, 4).iloc[1:]
    x, t, err = bins.x.values, bins.temperature.values, bins.temperature_err.values
    w_jump, t_jump = _predicted(DENSE["n"], DENSE["length"], DENSE["width"], DENSE["r"], x, "maxwell")
    w_none, t_none = _predicted(DENSE["n"], DENSE["length"], DENSE["width"], DENSE["r"], x, "none")
    assert np.all(np.abs(t_none - t) - np.abs(t_jump - t) > 3.0 * err)
    p, p_err = run.summary["pressure_heated_wall"], run.summary["pressure_far_wall_err"]
    assert abs(w_none.pressure - p) - abs(w_jump.pressure - p) > 3.0 * p_err


# Model error allowed, relative, of the Maxwell condition with the Enskog closure in P, q and T of fluid bins
# 2-5, set from these long runs (docs/hydro.md, "The heated wall's kinetic layer"), worst measured: dilute
# 5.5% (T), moderate (the demo box) 8.6% (T), the jump itself (the closure's T/P is within 0.5% there); dense
# 11.9% (T) and 14.6% (q at the measured P), the closure's profile, not the wall's (measured T/P in bin 2 is
# 0.33, the closure's 0.26): the far half of that box is near freezing.
MODEL_TOLERANCE = {"dilute": 0.08, "moderate": 0.11, "dense": 0.18}
# N, L, W, r, seed, sampling time of the dilute and moderate boxes (the dense one is fig2/r0.980.toml)
BOXES = {"dilute": (100, 40.0, 20.0, 0.95, 8, 8000.0), "moderate": (110, 20.0, 10.0, 0.99, 1, 3000.0)}


@pytest.mark.slow
@pytest.mark.parametrize("case", ["dense", "moderate", "dilute"])
def test_jump_prediction_against_exact_engine_long(tmp_path, case):
    """Long seeded runs: P and T in fluid bins 2-5 from the Maxwell condition within MODEL_TOLERANCE + 3
    block errors of the exact engine (dense: 388 disks 21 x 20 r = 0.98; moderate: the demo's 110 disks
    20 x 10 r = 0.99, rho/rho_c ~ 0.35 at the heated wall; dilute: 100 disks 40 x 20 r = 0.95, rho/rho_c ~ 0.06
    at the heated wall, mean free path ~ 10 d); 0.5 d bins."""
    if case == "dense":
        scene = granlmp.load_scene("inputs/scenes/fig2/r0.980.toml", run__equilibration_time=300.0,
                                   run__sampling_time=2000.0)
        n, length, width, r = DENSE["n"], DENSE["length"], DENSE["width"], DENSE["r"]
    else:
        n, length, width, r, seed, sampling = BOXES[case]
        scene = granlmp.load_scene("demo", system__n_particles=n, system__length=length, system__width=width,
                                   system__restitution=r, run__equilibration_time=300.0,
                                   run__sampling_time=sampling, measure__bins=int(2 * length),
                                   measure__mean_free_path=False, measure__velocity_histograms=False)
    run = granlmp.run(scene, engine="reference", seed=7 if case == "dense" else seed, out=tmp_path / "run")
    bins = _fluid_bins(run, 5).iloc[1:]
    x, t, err = bins.x.values, bins.temperature.values, bins.temperature_err.values
    w, t_pred = _predicted(n, length, width, r, x, "maxwell")
    tol = MODEL_TOLERANCE[case]
    assert np.all(np.abs(t_pred - t) <= tol * t + 3.0 * err)
    p, p_err = run.summary["pressure_heated_wall"], run.summary["pressure_far_wall_err"]
    assert abs(w.pressure - p) <= tol * p + 3.0 * p_err
    q = run.summary["energy_injected"] / run.summary["sampling_time"] / width
    # the solution's dissipation at the measured P (q = q1 P^(3/2)) is the heat the wall put in
    assert w.heat_flux * (p / w.pressure) ** 1.5 == pytest.approx(q, rel=tol)
    # and the jump is needed: without it every bin is further off, by more than 3 block errors (measured, bin 2:
    # 43% against 12% dense, 20% against 7% moderate, 45% against 6% dilute)
    _, t_none = _predicted(n, length, width, r, x, "none")
    assert np.all(np.abs(t_none - t) > np.abs(t_pred - t) + 3.0 * err)


@pytest.mark.parametrize("condition", ["maxwell", "energy-flux", "smoluchowski", "none"])
def test_pressure_scales_with_the_wall_temperature(condition):
    """Every condition is homogeneous: T_w -> 2 T_w doubles P and T_gas (T/P is the profile's)."""
    sol = hydro.solve(110, 10.0, 20.0, 0.99, closure="enskog")
    one, two = wall_layer(sol, 1.0, condition=condition), wall_layer(sol, 2.0, condition=condition)
    assert two.pressure == pytest.approx(2.0 * one.pressure, rel=1e-12)
    assert two.temperature_gas == pytest.approx(2.0 * one.temperature_gas, rel=1e-12)
    assert sol.temperature(np.array([sol.parameters["x_lo"]]), pressure=one.pressure)[0] == pytest.approx(
        one.temperature_gas, rel=1e-12)


def test_half_range_moments_of_the_chapman_enskog_distribution():
    """The moments behind condition="maxwell", by quadrature on a grid: for f = f_M (1 + a u_x (u^2/2 - 2))
    (2D, unit temperature, first Sonine), the half moving to the wall (u_x < 0) has the Maxwellian's number
    flux 1/sqrt(2 pi) and energy flux (3/2)/sqrt(2 pi) - q/2, q = 2 a the whole heat flux."""
    u = np.linspace(-12.0, 12.0, 2401)
    ux, uy = np.meshgrid(u, u, indexing="ij")
    s = 0.5 * (ux ** 2 + uy ** 2)
    a = 0.05
    f = np.exp(-s) / (2 * math.pi) * (1.0 + a * ux * (s - 2.0))
    cell = (u[1] - u[0]) ** 2
    q = float((s * ux * f).sum() * cell)
    incoming = ux < 0
    number = float((-ux * f)[incoming].sum() * cell)
    energy = float((-ux * s * f)[incoming].sum() * cell)
    # the grid's error is O(h^2) ~ 1e-5 (the kink of |u_x| at 0); the distortion, q/2, is 8% of the energy flux
    assert q == pytest.approx(2.0 * a, rel=1e-4)
    assert number == pytest.approx(1.0 / math.sqrt(2 * math.pi), rel=1e-4)
    assert energy == pytest.approx(1.5 / math.sqrt(2 * math.pi) - 0.5 * q, rel=1e-4)


def test_solve_command_takes_the_wall_layer(tmp_path, capsys):
    """`granlmp solve --wall-layer maxwell`: the written T at x_lo is the layer's gas temperature (< 1), the
    density column is the one without the layer (P does not enter it); a bad condition is one line, exit 2."""
    box = ["--n-particles", "110", "--width", "10", "--length", "20", "--restitution", "0.99", "--closure", "enskog"]
    assert cli.main(["solve", *box, "--wall-layer", "maxwell", "--out", str(tmp_path / "a.csv")]) == 0
    assert cli.main(["solve", *box, "--out", str(tmp_path / "b.csv")]) == 0
    a = np.genfromtxt(tmp_path / "a.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "b.csv", delimiter=",", names=True)
    layer = wall_layer(hydro.solve(110, 10.0, 20.0, 0.99, closure="enskog"), 1.0)
    assert a["temperature"][0] == pytest.approx(layer.temperature_gas, rel=1e-9) and layer.temperature_gas < 0.9
    assert b["temperature"][0] == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_array_equal(a["density_ratio"], b["density_ratio"])
    capsys.readouterr()
    assert cli.main(["solve", *box, "--wall-layer", "hot", "--out", str(tmp_path / "c.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--wall-layer" in err[0] and not (tmp_path / "c.csv").exists()
