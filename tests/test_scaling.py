"""Velocity scale, scaled distributions, collapse, skewness, temperature drop."""

import math

import numpy as np
import pytest

from granlmp.analysis.measure import scaling


def _maxwell_hist(temps, counts=200_000, seed=0, v_max=8.0, bins=80):
    rng = np.random.default_rng(seed)
    edges = np.linspace(-v_max, v_max, bins + 1)
    out = {"v_edges": edges, "p_vx": [], "p_vx_err": [], "p_vy": [], "p_vy_err": [], "mean_speed": [],
           "mean_vx2": [], "mean_vy2": [], "mean_vx": [], "mean_vx3": []}
    for t in temps:
        v = rng.normal(0, math.sqrt(t), size=(counts, 2))
        for q, comp in (("vx", v[:, 0]), ("vy", v[:, 1])):
            c, _ = np.histogram(comp, edges)
            dv = np.diff(edges)
            out[f"p_{q}"].append(c / counts / dv)
            out[f"p_{q}_err"].append(np.sqrt(np.maximum(c, 1)) / counts / dv)
        out["mean_speed"].append(np.mean(np.linalg.norm(v, axis=1)))
        out["mean_vx2"].append(np.mean(v[:, 0] ** 2))
        out["mean_vy2"].append(np.mean(v[:, 1] ** 2))
        out["mean_vx"].append(np.mean(v[:, 0]))
        out["mean_vx3"].append(np.mean(v[:, 0] ** 3))
    return {k: np.asarray(v) for k, v in out.items()}


def test_velocity_scale_is_sqrt_t_for_maxwellian():
    """Both definitions give sqrt(T) for a Maxwellian (mean 2D speed sqrt(pi T/2)); 2e5 samples: 0.5%."""
    hist = _maxwell_hist([0.5, 2.0])
    for definition in ("speed", "v2"):
        g, _ = scaling.histogram_velocity_scale(hist, definition)
        np.testing.assert_allclose(g, np.sqrt([0.5, 2.0]), rtol=5e-3)


def test_collapse_of_maxwellians_and_failure_of_wrong_scale():
    """Maxwellians at T = 0.5, 1, 2 collapse (chi2/dof ~ 1); unscaled curves do not."""
    hist = _maxwell_hist([0.5, 1.0, 2.0], seed=1)
    u, phi, err, g = scaling.scaled_distributions(hist, "vx")
    good = scaling.collapse_measure(list(u), list(phi), list(err))
    # linear interpolation of binned densities adds a small bias; chi2/dof < 2 and L1 < 2%
    assert good["chi2_per_dof"] < 2.0 and good["max_l1"] < 0.02
    centres = 0.5 * (hist["v_edges"][1:] + hist["v_edges"][:-1])
    bad = scaling.collapse_measure([centres] * 3, list(hist["p_vx"]), list(hist["p_vx_err"]))
    assert bad["chi2_per_dof"] > 100 * good["chi2_per_dof"]


def test_skewness_known_distribution():
    """v_x = Gamma(k = 4) - 4: skewness 2/sqrt(k) = 1 (moments and histogram; 2e5 samples: 3%)."""
    rng = np.random.default_rng(2)
    v = rng.gamma(4.0, 1.0, 200_000) - 4.0
    s = scaling.skewness_from_moments(v.mean(), (v ** 2).mean(), (v ** 3).mean())
    assert s == pytest.approx(1.0, rel=3e-2)
    edges = np.linspace(-6, 20, 521)
    c, _ = np.histogram(v, edges)
    assert scaling.skewness_from_histogram(edges, c / np.diff(edges)) == pytest.approx(1.0, rel=3e-2)
    hist = _maxwell_hist([1.0], seed=4)
    assert abs(scaling.skewness_from_moments(hist["mean_vx"], hist["mean_vx2"], hist["mean_vx3"])[0]) < 0.03


def test_line_fit_and_temperature_drop():
    x = np.linspace(0.5, 99.5, 100)
    t = 1.0 - 0.004 * x
    prof = {"x": x, "temperature": t, "temperature_err": np.full_like(x, 1e-3),
            "mean_free_path": np.full_like(x, 10.0), "reachable_fraction": np.ones_like(x)}
    line = scaling.mean_square_velocity_line(prof)
    assert line["b"] == pytest.approx(-0.008) and line["a"] == pytest.approx(2.0) and line["chi2"] < 1e-12
    drop = scaling.temperature_drop_over_mean_free_path(prof)
    assert drop["x0"] == 0.5 and drop["drop"] == pytest.approx(0.04 / (1 - 0.002))
    assert drop["drop_err"] > 0


def test_linear_range_finds_where_the_line_starts():
    """<v^2> = 2T straight beyond x = 40 and curved before it (1% errors, seeded): the first start with an
    acceptable chi2 is at or just beyond 40, and the whole-range line is rejected."""
    rng = np.random.default_rng(5)
    x = np.arange(5.0, 200.0, 5.0)
    t = 0.5 - 1e-3 * x + np.where(x < 40, 0.1 * (40 - x) ** 2 / 40, 0.0)
    err = 0.002 * np.ones_like(x)
    prof = {"x": x, "temperature": t + err * rng.standard_normal(len(x)), "temperature_err": err}
    found = scaling.linear_range(prof, 195.0, np.arange(5.0, 100.0, 5.0))
    assert 40.0 <= found["x_min"] <= 50.0
    assert found["scan"][0][3] < 1e-6 and found["line"]["b"] == pytest.approx(-2e-3, rel=0.05)


def test_temperature_drop_against_start():
    """On T = exp(-x/100) with a constant mean free path 20, the drop from any x0 is 1 - exp(-0.2)."""
    x = np.arange(5.0, 400.0, 10.0)
    prof = {"x": x, "temperature": np.exp(-x / 100.0), "temperature_err": 1e-3 * np.ones_like(x),
            "mean_free_path": 20.0 * np.ones_like(x)}
    drops = scaling.temperature_drop_against_start(prof, (5.0, 15.0, 45.0))
    assert [d["x0"] for d in drops] == [5.0, 15.0, 45.0]
    for d in drops:  # linear interpolation of exp over 10 d bins: error ~ (10/100)^2/8 relative
        assert d["drop"] == pytest.approx(1 - math.exp(-0.2), abs=3e-3)
