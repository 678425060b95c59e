"""The solver's domain: the disk centres' [d/2, L - d/2] (default) against the paper's box [0, L].

Closed forms (r = 1), the shift identity of the autonomous equation, the box domain's numbers as the
solver gave them before domains existed, the bin averages against the measured profiles' rule, and
``--domain`` on the command line.
"""

import argparse

import numpy as np
import pytest

from granlmp.analysis.fitting import fits
from granlmp.analysis.measure.bins import fully_reachable, reachable_fraction
from granlmp.analysis.theory import hydro
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.constants import close_packing_density
from granlmp.workflows import commands

RHO_C = close_packing_density()

#: the solver before domains existed (commit e42a477, its only domain [0, L]) on these inputs, printed
#: with repr: (closure, N, W, L, r) -> z(L), z(0), bin averages of rho/rho_c in bins 0, 1, 15, 29 of 30
BOX_BEFORE = {
    ("paper", 1000, 20.0, 60.0, 0.99): (1.0260192983628191, 3.5477965595119247,
                                        [0.29343972171539967, 0.3179766440865829, 0.8065340961004906,
                                         0.9745009672633205]),
    ("paper", 300, 20.0, 30.0, 0.95): (1.249616216706655, 8.31614157027456,
                                       [0.12424485785367789, 0.1328007445298617, 0.4100985716688298,
                                        0.7994152258836743]),
    ("enskog", 600, 20.0, 60.0, 0.99): (1.1918546795878355, 8.306011642908597,
                                        [0.1237570806110186, 0.1309383527469617, 0.38959476134806326,
                                         0.8380529536108104]),
    ("garzo-dufty", 300, 20.0, 30.0, 0.95): (1.1035311472274671, 9.877865274466284,
                                             [0.10410292795209385, 0.11024371337111319, 0.3620798402638983,
                                              0.9050527144443965]),
}
#: the joint fit before domains existed on the synthetic runs of :func:`_box_runs`: gamma, alpha, chi2,
#: and the Enskog closure's chi2 on the same runs
FIT_BEFORE = (2.503588874285315, 1.2984345611179435, 53.04275065470947, 11569.477216132036)
#: the recorded floats are met to this, not to the last bit: numpy picks its SIMD exp, log and power by
#: the CPU (AVX-512 or AVX2 loops, which differ in the last ulp), and the Enskog and Garzo-Dufty
#: closures call them; on an AMD EPYC with AVX-512 the values above came out 5e-12 to 2e-11 apart
#: (the paper closure's to the bit).  A domain shift moves them by 1e-3 or more (the centres' test below).
REPEAT_RTOL = 1e-10


@pytest.mark.parametrize("case", list(BOX_BEFORE))
def test_box_domain_reproduces_the_solver_before_domains(case):
    """domain="box" is the old solver: the same arithmetic (x_lo = 0), so the same floats to REPEAT_RTOL."""
    closure, n, w, length, r = case
    sol = hydro.solve(n, w, length, r, closure=closure, grid=2, domain="box")
    z_far, z_heated, bins = BOX_BEFORE[case]
    assert sol.z_far_wall == pytest.approx(z_far, rel=REPEAT_RTOL, abs=0)
    assert sol.z_heated_wall == pytest.approx(z_heated, rel=REPEAT_RTOL, abs=0)
    got = sol.bin_density_ratio(np.linspace(0, length, 31))[[0, 1, 15, 29]]
    np.testing.assert_allclose(got, bins, rtol=REPEAT_RTOL, atol=0)
    assert sol.parameters["domain"] == "box" and (sol.x[0], sol.x[-1]) == (0.0, length)


def _box_runs():
    rng = np.random.default_rng(4)
    runs = []
    for n, w, length, r in ((600, 20.0, 60.0, 0.99), (300, 20.0, 120.0, 0.95)):
        sol = hydro.solve(n, w, length, r, 2.5, 1.3, domain="box")
        edges = np.linspace(0, length, 31)
        y = sol.bin_density_ratio(edges) * (1 + 0.01 * rng.standard_normal(30))
        cols = {"x": 0.5 * (edges[1:] + edges[:-1]), "density_ratio": y, "density_ratio_err": 0.01 * y,
                "reachable_fraction": reachable_fraction(edges, length)}
        runs.append(fits.RunProfile.from_columns(cols, n, w, length, r))
    return runs


def test_box_domain_reproduces_the_enskog_chi2_before_domains():
    """fit_constants(closure="enskog", domain="box") gives the old chi2 on the same data (REPEAT_RTOL); the
    centres' domain is another model of the same data."""
    runs = _box_runs()
    enskog = FIT_BEFORE[3]
    found = fits.fit_constants(runs, closure="enskog", domain="box")
    assert found.chi2 == pytest.approx(enskog, rel=REPEAT_RTOL) and found.extra["domain"] == "box"
    assert fits.fit_constants(runs, closure="enskog").chi2 != pytest.approx(enskog, rel=1e-3)


@pytest.mark.slow
def test_box_domain_reproduces_the_fit_before_domains():
    """fit_constants(domain="box") gives the old (gamma, alpha) and chi2 (least squares, ~25 s: 1e-12)."""
    fit = fits.fit_constants(_box_runs(), domain="box")
    gamma, alpha, chi2, _ = FIT_BEFORE
    assert fit.values["gamma"] == pytest.approx(gamma, rel=1e-12)
    assert fit.values["alpha"] == pytest.approx(alpha, rel=1e-12)
    assert fit.chi2 == pytest.approx(chi2, rel=1e-12) and fit.extra["domain"] == "box"


@pytest.mark.parametrize("closure", ["paper", "enskog"])
def test_centres_domain_is_the_box_of_length_l_minus_d_shifted(closure):
    """The equation is autonomous: on [d/2, L - d/2] the solution is the box solution of length L - d at
    x - d/2 (the same arithmetic: to rounding, 1e-12)."""
    n, w, length, r = 300, 20.0, 30.0, 0.95
    centres = hydro.solve(n, w, length, r, closure=closure, grid=101)
    shifted = hydro.solve(n, w, length - 1.0, r, closure=closure, grid=101, domain="box")
    assert centres.x[0] == 0.5 and centres.x[-1] == length - 0.5
    np.testing.assert_allclose(centres.x - 0.5, shifted.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(centres.z, shifted.z, rtol=1e-12)
    assert abs(centres.normalisation_error) < 1e-9
    # N over the centres' domain, W int_{d/2}^{L - d/2} rho dx (trapezoid on 2001 points: 1e-6)
    fine = hydro.solve(n, w, length, r, closure=closure, grid=2001)
    assert RHO_C * w * np.trapezoid(fine.density_ratio, fine.x) == pytest.approx(n, rel=1e-6)
    # the far-wall condition sits at the last centre position, x = L - d/2
    assert centres.sol(np.array([length - 0.5]))[1][0] == 0.0


def test_uniform_state_at_r1_and_its_bin_averages():
    """r = 1: rho/rho_c = N / ((L - d) W rho_c) on the centres' domain.  Bin averages follow the measured
    profiles' rule: per unit of the bin's full area, so a bin reaching into the d/2 layer has
    reachable_fraction times the uniform value; per unit of reachable area, the uniform value."""
    n, w, length = 200, 20.0, 30.0
    sol = hydro.solve(n, w, length, 1.0)
    uniform = n / ((length - 1.0) * w * RHO_C)
    np.testing.assert_allclose(sol.density_ratio, uniform, rtol=1e-15)
    edges = np.linspace(0.0, length, 31)
    reach = reachable_fraction(edges, length)
    assert not fully_reachable(reach)[0] and not fully_reachable(reach)[-1]
    np.testing.assert_allclose(sol.bin_density_ratio(edges), uniform * reach, rtol=1e-13)
    np.testing.assert_allclose(sol.bin_density_ratio(edges, per="reachable"), uniform, rtol=1e-13)
    # the number of centres in the bins is N
    assert np.sum(sol.bin_density_ratio(edges) * np.diff(edges)) * w * RHO_C == pytest.approx(n, rel=1e-13)
    box = hydro.solve(n, w, length, 1.0, domain="box")
    np.testing.assert_allclose(box.bin_density_ratio(edges), n / (length * w * RHO_C), rtol=1e-13)
    with pytest.raises(HydroError, match="^per"):
        sol.bin_density_ratio(edges, per="area")


def test_centres_domain_refuses_what_has_no_centre_room():
    """L <= d has no centres' domain; N at close packing of [d/2, L - d/2] (below rho_c W L) has no solution."""
    with pytest.raises(HydroError, match="^length"):
        hydro.solve(1, 10.0, 1.0, 0.9)
    n = RHO_C * 20.0 * 59.5  # below the box's close packing, above the centres'
    with pytest.raises(HydroError, match="^n_particles"):
        hydro.solve(n, 20.0, 60.0, 0.9)
    assert hydro.solve(n, 20.0, 60.0, 0.9, domain="box").success
    with pytest.raises(HydroError, match="^domain") as info:
        hydro.solve(100, 20.0, 60.0, 0.9, domain="walls")
    assert "centres, box" in str(info.value)


def _centres_runs(closure, gamma=2.5, alpha=1.3):
    """Noise-free profiles of the closure on the centres' domain, binned like a measurement (per unit
    of the bin's full area), 1% errors."""
    runs = []
    for n, w, length, r in ((600, 20.0, 60.0, 0.99), (300, 20.0, 30.0, 0.95)):
        sol = hydro.solve(n, w, length, r, gamma, alpha, closure=closure)
        edges = np.linspace(0, length, 31)
        y = sol.bin_density_ratio(edges)
        cols = {"x": 0.5 * (edges[1:] + edges[:-1]), "density_ratio": y, "density_ratio_err": 0.01 * y,
                "reachable_fraction": reachable_fraction(edges, length)}
        runs.append(fits.RunProfile.from_columns(cols, n, w, length, r))
    return runs


def test_wall_bins_corrected_on_the_centres_domain():
    """walls="correct": the wall bins divided by reachable_fraction meet the model per unit of reachable
    area, so a closure's own binned profile has chi2 0 with the wall bins in (rounding: 1e-16 per bin);
    on the box the same data miss (the model is spread over [0, L])."""
    runs = _centres_runs("enskog")
    found = fits.fit_constants(runs, closure="enskog", walls="correct")
    assert found.dof == 2 * 30 and found.chi2 < 1e-12  # the wall bins are in
    assert fits.fit_constants(runs, closure="enskog", walls="exclude").dof == 2 * 28
    assert fits.fit_constants(runs, closure="enskog", walls="correct", domain="box").chi2 > 100


@pytest.mark.slow
def test_fit_on_the_centres_domain_recovers_constants():
    """The paper closure's profiles at (2.5, 1.3) on the centres' domain, no noise: the fit from (2.4, 1.2)
    recovers them (1e-5; ~20 s)."""
    exact = fits.fit_constants(_centres_runs("paper"), 2.4, 1.2)
    assert exact.values["gamma"] == pytest.approx(2.5, rel=1e-5)
    assert exact.values["alpha"] == pytest.approx(1.3, rel=1e-5)
    assert exact.chi2 < 1e-8 and exact.extra["domain"] == "centres"


def test_solve_command_domain_columns(tmp_path):
    """granlmp solve --domain centres: x from d/2 to L - d/2, T = 1 at x = d/2; --domain box: 0 to L."""
    from granlmp.rundir import read_csv_columns

    parser = argparse.ArgumentParser()
    commands.add_solve_arguments(parser)
    for domain, ends in (("centres", (0.5, 59.5)), ("box", (0.0, 60.0))):
        out = tmp_path / f"{domain}.csv"
        args = parser.parse_args(["--n-particles", "1000", "--width", "20", "--length", "60", "--restitution",
                                  "0.99", "--grid", "11", "--domain", domain, "--out", str(out)])
        assert commands.solve_main(args) == 0
        cols = read_csv_columns(out)
        assert (cols["x"][0], cols["x"][-1]) == ends and cols["temperature"][0] == pytest.approx(1.0)
    default = parser.parse_args(["--n-particles", "1", "--width", "2", "--length", "3", "--restitution", "1",
                                 "--out", "x.csv"])
    assert default.domain == "centres"


@pytest.mark.parametrize("command", ["solve", "fit"])
def test_bad_domain_is_one_line_and_exit_2(tmp_path, capsys, command):
    from granlmp.cli import main

    if command == "solve":
        argv = ["solve", "--n-particles", "100", "--width", "20", "--length", "60", "--restitution", "0.9",
                "--domain", "walls", "--out", str(tmp_path / "x.csv")]
    else:
        argv = ["fit", str(tmp_path), "--domain", "walls", "--out", str(tmp_path / "fit.json")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--domain" in err and "centres, box" in err and "'walls'" in err
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "fit.json").exists()


def test_exact_engine_at_r1_matches_the_centres_uniform_state(tmp_path):
    """An elastic run (200 disks, 40 x 20, area fraction 0.196, 3000 time units, seed 3) against the
    solver's uniform state N / ((L - d) W rho_c), over the bins 3 d or more from both walls.

    Away from the walls' layering the fluid's density is still below the uniform value by what the
    walls adsorb: to first order in density a hard wall holds Gamma = rho^2 int_0^d A(h) dh =
    (2/3) rho^2 d^3 extra centres per unit wall length (A(h): the part of a centre's exclusion circle
    cut off by the wall; its contact value rho (1 + B2 rho) is the contact theorem's), so the bulk is
    lower by 2 Gamma / (rho (L - d)) = 0.88%.  Tolerance: 3 sigma of the bulk mean (the bins' block
    errors, scaled by sqrt(chi2/dof) of the bins about their mean: 1.7 here, the slow density modes)
    plus 40% of the adsorption for the next virial order (B2 rho = 0.40).  Measured: -0.85% +- 0.15%
    (unscaled) from the uniform value.  The paper's box value N / (L W rho_c) is 1.7% below the bulk:
    outside the same tolerance.
    """
    from granlmp import runs
    from granlmp.scene import scene_from_dict

    n, length, width = 200, 40.0, 20.0
    scene = scene_from_dict({"name": "elastic_uniform",
                             "system": {"n_particles": n, "length": length, "width": width, "restitution": 1.0},
                             "run": {"seed": 3, "equilibration_time": 50.0, "sampling_time": 3000.0,
                                     "sample_interval": 0.5, "blocks": 10},
                             "measure": {"bins": 40, "mean_free_path": False, "velocity_histograms": False}})
    prof = runs.run(scene, engine="reference", out=tmp_path / "run").profiles
    x, y, e = (prof[c].to_numpy() for c in ("x", "density_ratio", "density_ratio_err"))
    bulk = (x > 3.0) & (x < length - 3.0)
    mean = float(np.mean(y[bulk]))
    chi2_own = float(np.sum(((y[bulk] - mean) / e[bulk]) ** 2)) / (bulk.sum() - 1)
    sigma = float(np.sqrt(np.sum(e[bulk] ** 2)) / bulk.sum()) * max(1.0, chi2_own) ** 0.5
    uniform = float(hydro.solve(n, width, length, 1.0, grid=2).density_ratio[0])
    assert uniform == pytest.approx(n / ((length - 1.0) * width * RHO_C), rel=1e-15)
    rho = mean * RHO_C
    adsorbed = 2.0 * (2.0 / 3.0) * rho / (length - 1.0)  # relative deficit of the bulk, first order
    expected = uniform * (1.0 - adsorbed)
    tolerance = 3.0 * sigma + 0.4 * adsorbed * uniform
    assert abs(mean - expected) < tolerance, (mean, expected, sigma)
    box = float(hydro.solve(n, width, length, 1.0, grid=2, domain="box").density_ratio[0])
    assert abs(mean - box) > tolerance


def test_bad_contact_is_one_line_and_exit_2(tmp_path, capsys):
    from granlmp.cli import main

    argv = ["solve", "--n-particles", "100", "--width", "20", "--length", "60", "--restitution", "0.9",
            "--closure", "enskog", "--contact", "magic", "--out", str(tmp_path / "x.csv")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--contact" in err and "henderson, luding, measured" in err
