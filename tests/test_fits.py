"""Fits: decay lengths, prefactors, the joint (gamma, alpha) fit, and the solve/fit commands."""

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from granlmp.analysis.fitting import fits
from granlmp.analysis.measure.bins import fully_reachable, reachable_fraction

from granlmp.analysis.theory import hydro
from granlmp.analysis.theory.constants import close_packing_density
from granlmp.errors import RunDirRefused
from granlmp.rundir import RunDir
from granlmp.runs import finish_manifest, write_manifest
from granlmp.workflows import commands

RHO_C = close_packing_density()


def test_paper_prefactors_give_paper_constants():
    """xi sqrt(1-r^2) = 1.06 -> gamma = 2.247 (the paper rounds to 2.26); eta: 0.542 -> alpha = 1.665 (1.67)."""
    gamma, _ = fits.gamma_from_dense_prefactor(1.06)
    assert gamma == pytest.approx(2.2472)
    alpha, _ = fits.alpha_from_dilute_prefactor(0.542, 2.26)
    assert alpha == pytest.approx(1.67, abs=5e-3)
    # and the inverse relations of granlmp.analysis.theory.hydro
    assert float(hydro.dense_decay_length(0.9, gamma)) * math.sqrt(1 - 0.81) == pytest.approx(1.06)
    assert float(hydro.dilute_decay_length(0.9, 2.26, alpha)) * math.sqrt(0.19) == pytest.approx(0.542)


def test_prefactor_from_sweep():
    """Synthetic sweep xi = 1.06 (1 - r^2)^(-1/2) with 2% noise: c recovered within 3 sigma, chi2 ~ dof."""
    rng = np.random.default_rng(11)
    r = np.array([0.8, 0.9, 0.95, 0.97, 0.99, 0.995])
    true = 1.06 / np.sqrt(1 - r * r)
    err = 0.02 * true
    fit = fits.fit_prefactor(r, true + err * rng.standard_normal(len(r)), err)
    c, c_err = fit.values["prefactor"], fit.errors_unscaled["prefactor"]
    assert abs(c - 1.06) < 3 * c_err
    assert fit.dof == 5 and fit.chi2 < 20  # P(chi2_5 > 20) ~ 1e-3
    with pytest.raises(fits.FitError):
        fits.fit_prefactor([1.0, 0.9], [1.0, 2.0], [0.1, 0.1])


def _dense_profile(seed=5, xi=7.0, length=40.0, bins=40, rel_err=0.01):
    rng = np.random.default_rng(seed)
    edges = np.linspace(0, length, bins + 1)
    x = 0.5 * (edges[1:] + edges[:-1])
    t = hydro.dense_profile(x, length, xi, 0.05)
    err = rel_err * t
    return {"x": x, "temperature": t + err * rng.standard_normal(bins), "temperature_err": err,
            "reachable_fraction": reachable_fraction(edges, length)}


@pytest.mark.parametrize("form", ["cosh2", "exp"])
def test_dense_decay_length(form):
    """cosh^2 over the box; exp only where L - x >> xi (x < L - 3 xi): xi within 3 sigma / 3%."""
    prof = _dense_profile()
    if form == "cosh2":
        fit = fits.fit_dense_decay_length(prof, 40.0)
        assert abs(fit.values["decay_length"] - 7.0) < 3 * fit.errors_unscaled["decay_length"]
        assert fit.dof == 38 - 2  # the two wall bins excluded
    else:
        prof = _dense_profile(xi=3.0, length=60.0, bins=60)
        fit = fits.fit_dense_decay_length(prof, 60.0, form="exp", x_range=(0, 60.0 - 12.0))
        # exp vs cosh^2: T ~ e^{-x/xi}(1 + e^{-2(L-x)/xi}); a few % bias at most
        assert fit.values["decay_length"] == pytest.approx(3.0, rel=3e-2)


def test_dilute_decay_length_linear_and_implicit():
    """z from the implicit formula with 0.5% noise: linear fit near x = 0 and implicit fit recover eta."""
    rng = np.random.default_rng(7)
    length, eta, z_far = 300.0, 1.2, 5.0
    edges = np.linspace(0, length, 61)
    x = 0.5 * (edges[1:] + edges[:-1])
    z = hydro.dilute_profile(x, length, eta, z_far)
    y = 1 / z
    err = 0.005 * y
    prof = {"x": x, "density_ratio": y + err * rng.standard_normal(len(x)), "density_ratio_err": err,
            "reachable_fraction": reachable_fraction(edges, length)}
    imp = fits.fit_dilute_decay_length(prof, length, form="implicit")
    assert abs(imp.values["decay_length"] - eta) < 3 * imp.errors_unscaled["decay_length"]
    lin = fits.fit_dilute_decay_length(prof, length, x_range=(0, 0.2 * length))
    # near x = 0, z >> z_L: slope -1/eta up to sqrt(1 - z_L/z) ~ 1-2% (z ~ 200 over the range), plus noise
    assert abs(lin.values["decay_length"] - eta) < 3 * lin.errors_unscaled["decay_length"] + 0.02 * eta


def _synthetic_runs(gamma, alpha, seed=1):
    rng = np.random.default_rng(seed)
    runs = []
    for n, w, length, r in ((600, 20.0, 60.0, 0.99), (300, 20.0, 120.0, 0.95)):
        sol = hydro.solve(n, w, length, r, gamma, alpha)
        edges = np.linspace(0, length, 31)
        y = sol.bin_density_ratio(edges)
        err = 0.01 * y
        cols = {"x": 0.5 * (edges[1:] + edges[:-1]), "density_ratio": y + err * rng.standard_normal(30),
                "density_ratio_err": err, "reachable_fraction": reachable_fraction(edges, length)}
        runs.append((fits.RunProfile.from_columns(cols, n, w, length, r), cols))
    return runs


@pytest.mark.slow  # a long physics check (the default run stays under 10 minutes)
def test_joint_fit_recovers_constants():
    """Profiles made by the solver at (2.5, 1.3) with 1% noise: fit within 3 sigma, chi2/dof ~ 1."""
    runs = _synthetic_runs(2.5, 1.3)
    fit = fits.fit_constants([r for r, _ in runs])
    assert abs(fit.values["gamma"] - 2.5) < 3 * fit.errors_unscaled["gamma"]
    assert abs(fit.values["alpha"] - 1.3) < 3 * fit.errors_unscaled["alpha"]
    assert fit.dof == 2 * 28 - 2
    assert fit.reduced_chi2 < 1.6  # chi2_54 / 54 > 1.6 has p ~ 3e-3


@pytest.mark.slow
def test_joint_fit_with_other_eos_runs():
    """The same data fitted with Tonks' EOS (~35 s): gamma moves by ~2%, the EOS difference (<1.3% in Z)."""
    runs = _synthetic_runs(2.5, 1.3)
    fit = fits.fit_constants([r for r, _ in runs], eos="tonks")
    assert fit.values["gamma"] == pytest.approx(2.5, rel=0.1)


def _write_rundir(path, n, w, length, r, cols):
    """A complete run directory of synthetic profiles: scene.toml (one bin per row),
    summary.json (status complete, the scene's N and seed) and profiles.csv."""
    from granlmp.scene import scene_from_dict

    path.mkdir()
    scene = scene_from_dict({"name": "synthetic", "system": {"n_particles": n, "length": length, "width": w,
                                                             "restitution": r, "placement": "lattice"},
                             "measure": {"bins": len(cols["x"])}})
    (path / "scene.toml").write_text(scene.to_toml())
    (path / "summary.json").write_text(json.dumps({"engine": "reference", "status": "complete", "n_particles": n,
                                                   "seed": scene.run.seed}))
    names = ["x", "density_ratio", "density_ratio_err", "reachable_fraction", "temperature", "temperature_err"]
    t = np.ones_like(cols["x"])
    data = dict(cols, temperature=t, temperature_err=0.01 * t)
    lines = [",".join(names)] + [",".join(repr(float(data[k][i])) for k in names) for i in range(len(t))]
    (path / "profiles.csv").write_text("\n".join(lines) + "\n")


def test_fit_command_writes_json(tmp_path):
    runs = _synthetic_runs(2.26, 1.15, seed=3)
    dirs = []
    for k, (run, cols) in enumerate(runs):
        d = tmp_path / f"run{k}"
        _write_rundir(d, int(run.n_particles), run.width, run.length, run.restitution, cols)
        rd = RunDir(d)  # the manifest a run writes: which files it wrote, with their SHA-256
        write_manifest(rd, rd.read_scene(), rd.read_summary()["engine"])
        finish_manifest(rd, "complete")
        dirs.append(str(d))
    parser = argparse.ArgumentParser()
    commands.add_fit_arguments(parser)
    out = tmp_path / "fit.json"
    args = parser.parse_args(dirs + ["--out", str(out)])
    assert commands.fit_main(args) == 0
    data = json.loads(out.read_text())
    assert data["runs_verified"] is True
    # an edited run is refused, in one line naming the file; --trust-edited fits it and says so
    edited = Path(dirs[0]) / "profiles.csv"
    text = edited.read_text()
    edited.write_text(text[:-1] + "7\n")  # one more digit in the last cell: still a numeric CSV
    with pytest.raises(RunDirRefused, match="profiles.csv: edited since the run wrote it"):
        commands.fit_main(args)
    trusted = parser.parse_args(dirs + ["--out", str(tmp_path / "trusted.json"), "--trust-edited"])
    assert commands.fit_main(trusted) == 0
    assert json.loads((tmp_path / "trusted.json").read_text())["runs_verified"] is False
    for key in ("gamma", "gamma_err", "alpha", "alpha_err", "chi2", "dof"):
        assert data[key] is not None
    assert abs(data["gamma"] - 2.26) < 3 * data["gamma_err_unscaled"]
    assert data["runs"][0]["mean_density_ratio"] == pytest.approx(600 / (RHO_C * 1200))


def test_solve_command_writes_csv(tmp_path):
    parser = argparse.ArgumentParser()
    commands.add_solve_arguments(parser)
    out = tmp_path / "sol.csv"
    args = parser.parse_args(["--n-particles", "1000", "--width", "20", "--length", "60", "--restitution", "0.99",
                              "--grid", "11", "--out", str(out)])
    assert commands.solve_main(args) == 0
    from granlmp.rundir import read_csv_columns

    cols = read_csv_columns(out)
    assert list(cols)[:4] == ["x", "z", "density_ratio", "temperature"]
    assert len(cols["x"]) == 11 and cols["temperature"][0] == pytest.approx(1.0)
    np.testing.assert_allclose(cols["density_ratio"], 1 / cols["z"])


def test_cli_bad_input_exits_2(tmp_path, capsys):
    from granlmp.cli import main

    code = main(["solve", "--n-particles", "1e9", "--width", "20", "--length", "60", "--restitution", "0.9",
                 "--out", str(tmp_path / "x.csv")])
    assert code == 2
    err = capsys.readouterr().err
    assert "n_particles" in err and len(err.strip().splitlines()) == 1


def test_dense_decay_length_with_a_free_minimum():
    """cosh^2 with its minimum at x_m = 30 inside a 40 d box, fitted over x < 25 (the far part left out by
    ``mask``): the free-minimum form recovers xi and x_m within 3 sigma; the far-wall form (minimum at L)
    is biased on the same bins."""
    rng = np.random.default_rng(21)
    edges = np.linspace(0, 40.0, 81)
    x = 0.5 * (edges[1:] + edges[:-1])
    t = 0.05 * np.cosh((30.0 - x) / (2 * 6.0)) ** 2
    err = 0.01 * t
    prof = {"x": x, "temperature": t + err * rng.standard_normal(len(x)), "temperature_err": err,
            "reachable_fraction": reachable_fraction(edges, 40.0)}
    near = x < 25.0
    free = fits.fit_dense_decay_length(prof, 40.0, form="cosh2-free", mask=near)
    assert free.extra["points"] == int((near & fully_reachable(prof["reachable_fraction"])).sum())
    assert abs(free.values["decay_length"] - 6.0) < 3 * free.errors_unscaled["decay_length"]
    assert abs(free.values["x_minimum"] - 30.0) < 3 * free.errors_unscaled["x_minimum"]
    wall = fits.fit_dense_decay_length(prof, 40.0, form="cosh2", mask=near)
    assert abs(wall.values["decay_length"] - 6.0) > 5 * wall.errors_unscaled["decay_length"]
    with pytest.raises(fits.FitError):
        fits.fit_dense_decay_length(prof, 40.0, form="tanh")


@pytest.mark.slow  # a long physics check (the default run stays under 10 minutes)
def test_constant_free_closures_give_chi2_only():
    """Garzo-Dufty, like Enskog, has no constant to fit: fit_constants returns the chi2 of the closure as it
    is, per run and in total, and the same chi2 whatever the starting constants."""
    runs = [r for r, _ in _synthetic_runs(2.5, 1.3)]
    a = fits.fit_constants(runs, closure="garzo-dufty")
    b = fits.fit_constants(runs, 1.0, 2.0, closure="garzo-dufty")
    assert a.values == {} and a.dof == 2 * 28
    assert a.chi2 == pytest.approx(b.chi2, rel=1e-12)
    assert sum(a.extra["chi2_per_run"]) == pytest.approx(a.chi2, rel=1e-12)
    assert a.chi2 > 0 and "garzo-dufty" in fits.CONSTANT_FREE_CLOSURES
