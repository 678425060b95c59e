"""Every figure the package draws, opened as the PNG it writes: its size, and ink on it.

Synthetic arrays only (no engine runs): each figure function of granlmp.analysis.plots, the
figure of one run (granlmp run's profiles.png) and the figures of granlmp report.
"""

import json
import math

import numpy as np
import pytest
from matplotlib.image import imread
from scipy.special import erf

from granlmp.analysis import plots
from granlmp.analysis.stats.agreement import compare_profile_runs, compare_scalar_runs
from granlmp.rundir import RunDir, write_text
from granlmp.scene import scene_from_dict
from granlmp.runs import write_run_figure
from granlmp.workflows.report import histogram_a2, write_runs_report

#: Least share of non-white pixels on a figure with its panels drawn (measured 5-14% on these)
MIN_INK = 0.03
#: A channel value below this is ink (1 is white)
WHITE = 0.98


def png_checked(path, shape=None, min_ink=MIN_INK):
    """The image at ``path``: a PNG of ``shape`` (height, width) pixels when given, with more than
    ``min_ink`` of its pixels not white; returns (height, width, ink)."""
    data = open(path, "rb").read(8)
    assert data == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    img = imread(path)
    h, w = img.shape[:2]
    if shape is not None:
        assert (h, w) == shape, f"{path}: {w} x {h} pixels, expected {shape[1]} x {shape[0]}"
    ink = float(np.mean(np.any(img[:, :, :3] < WHITE, axis=2)))
    assert ink > min_ink, f"{path}: {ink:.1%} of the pixels carry ink, expected > {min_ink:.0%} (blank?)"
    return h, w, ink


def pixels(figsize) -> tuple[int, int]:
    """(height, width) in pixels of a figure of ``figsize`` inches at the project's DPI."""
    return round(figsize[1] * plots.DPI), round(figsize[0] * plots.DPI)


def profiles(bins=12, decades=2.0, seed=1, mfp=True):
    """Profile columns of a strip: density rising, T falling over ``decades``, with errors."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.5, 23.5, bins)
    temp = 10.0 ** (-decades * x / x[-1])
    cols = {"x": x, "density_ratio": 0.1 + 0.6 * x / x[-1], "temperature": temp,
            "temperature_plus": 1.1 * temp, "temperature_minus": 0.9 * temp,
            "mean_speed": np.sqrt(temp), "mean_free_path": 1.0 / (0.1 + x / x[-1]) if mfp else np.full(bins, np.nan)}
    for name in list(cols):
        if name != "x":
            cols[f"{name}_err"] = 0.05 * np.abs(cols[name]) * (1 + rng.random(bins))
    return cols


def timeseries(n=101, end=50.0):
    t = np.linspace(0.0, end, n)
    temp = 0.3 + 0.7 * np.exp(-t / 5.0)
    dissipated = 2.0 * t
    kinetic = 100.0 * temp
    return {"time": t, "temperature": temp, "kinetic_energy": kinetic, "collisions": 10 * t,
            "energy_injected": kinetic - kinetic[0] + dissipated, "energy_dissipated": dissipated}


def histogram_of(density, edges):
    """Bin densities of a distribution given by its CDF ``density`` over ``edges``."""
    return np.diff(density(edges)) / np.diff(edges)


def gaussian_cdf(var):
    return lambda v: 0.5 * (1 + erf(np.asarray(v) / math.sqrt(2 * var)))


def histograms(temps=(0.8, 0.5, 0.3), bins=120, v_max=6.0):
    """velocity_hist.npz's arrays for Maxwellian slabs of the given temperatures."""
    edges = np.linspace(-v_max, v_max, bins + 1)
    p = np.array([histogram_of(gaussian_cdf(t), edges) for t in temps])
    return {"v_edges": edges, "centres": np.linspace(5.0, 19.0, len(temps)), "slab_width": np.array(1.2),
            "p_vx": p, "p_vx_err": 0.02 * p + 1e-4, "p_vy": p, "p_vy_err": 0.02 * p + 1e-4,
            "mean_vx2": np.array(temps), "mean_vy2": np.array(temps)}


def test_style_is_the_one_of_every_figure():
    """A figure function draws in STYLE: constrained layout, the palette, fonts >= 8 pt."""
    fig = plots.profile_figure({"run": profiles()}, ["density_ratio"])
    assert type(fig.get_layout_engine()).__name__ == "ConstrainedLayoutEngine"
    ax = fig.axes[0]
    assert ax.xaxis.label.get_fontsize() >= 8 and ax.get_xticklabels()[0].get_fontsize() >= 8
    assert ax.lines[0].get_color().lower() == plots.COLORS[0].lower() if ax.lines else True
    assert ax.xaxis._major_tick_kw.get("gridOn", True)  # the grid is on
    plots.pyplot().close(fig)


@pytest.mark.parametrize("decades, log", [(2.0, True), (0.5, False)])
def test_run_figure(tmp_path, decades, log):
    """Five panels (three with the mean free path), T log exactly when it spans more than a decade."""
    fig = plots.run_figure(profiles(decades=decades), timeseries(), equilibration_time=10.0, end_time=50.0,
                           title="test")
    temperature_axes = [ax for ax in fig.axes if "temperature" in ax.get_ylabel()]
    assert len(fig.axes) == 5 and len(temperature_axes) == 1
    assert (temperature_axes[0].get_yscale() == "log") == log
    size = fig.get_size_inches()
    path = plots.save_figure(fig, tmp_path / "run.png")
    png_checked(path, pixels(size))


def test_run_figure_without_mean_free_path(tmp_path):
    fig = plots.run_figure(profiles(mfp=False), timeseries(), equilibration_time=10.0, end_time=50.0)
    assert len(fig.axes) == 4
    png_checked(plots.save_figure(fig, tmp_path / "run.png"), pixels(fig.get_size_inches()))


def test_histogram_a2_against_closed_forms():
    """a2 of a Maxwellian histogram is 0; of an equal mixture of Gaussians with variances s1, s2 it
    is (s1^2 + s2^2) / 2 / ((s1 + s2) / 2)^2 - 1 (0.36 for 0.5, 1.5): to the binning's 2e-3."""
    edges = np.linspace(-8.0, 8.0, 161)
    p = histogram_of(gaussian_cdf(0.7), edges)
    a2, err = histogram_a2(edges, p, 0.01 * p)
    assert abs(a2) < 2e-3 and 0 < err < 0.1
    s1, s2 = 0.5, 1.5
    mix = histogram_of(lambda v: 0.5 * (gaussian_cdf(s1)(v) + gaussian_cdf(s2)(v)), edges)
    a2, _ = histogram_a2(edges, mix, 0.01 * mix)
    assert a2 == pytest.approx((s1 ** 2 + s2 ** 2) / 2 / ((s1 + s2) / 2) ** 2 - 1, abs=2e-3)
    coarse = np.linspace(-6.0, 6.0, 5)
    assert math.isnan(histogram_a2(coarse, histogram_of(gaussian_cdf(0.3), coarse), np.zeros(4))[0])


def test_velocity_histogram_figure(tmp_path):
    hist = histograms()
    a2 = [{"vx": (0.01, 0.02), "vy": (-0.01, 0.02)}] * 3
    fig = plots.velocity_histogram_figure(hist, a2, title="test")
    assert len(fig.axes) == 3 and all(ax.get_yscale() == "log" for ax in fig.axes)
    assert "a_2" in fig.axes[0].get_legend().get_texts()[0].get_text() + \
        "".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    png_checked(plots.save_figure(fig, tmp_path / "v.png"), pixels(fig.get_size_inches()))


def test_profile_timeseries_agreement_tradeoff_figures(tmp_path):
    """The other figure functions of plots, each written and opened."""
    fig = plots.profile_figure({"a": profiles(), "b": profiles(seed=2)}, ["density_ratio", "temperature"])
    assert fig.axes[1].get_yscale() == "log"
    png_checked(plots.save_figure(fig, tmp_path / "p.png"), pixels(fig.get_size_inches()))
    fig = plots.timeseries_figure({"a": (timeseries(), 10.0, 50.0), "b": (timeseries(51, 40.0), 5.0, 40.0)})
    png_checked(plots.save_figure(fig, tmp_path / "t.png"), pixels(fig.get_size_inches()))
    rng = np.random.default_rng(3)
    x = np.arange(8.0)
    a = [1.0 + 0.01 * rng.standard_normal(8) for _ in range(4)]
    b = [1.01 + 0.01 * rng.standard_normal(8) for _ in range(4)]
    results = [compare_profile_runs("density_ratio", x, a, b, 0.04),
               compare_scalar_runs("pressure_far_wall", rng.normal(1, 0.01, 4), rng.normal(1.01, 0.01, 4), 0.02)]
    fig = plots.agreement_figure(results, labels=("exact", "LAMMPS"))
    assert fig.axes[0].get_ylabel() == r"D of $\rho/\rho_c$ [%]"  # words and units, not the column name
    png_checked(plots.save_figure(fig, tmp_path / "d.png"), pixels(fig.get_size_inches()))
    fig = plots.tradeoff_figure([1.0, 2.0, 4.0], {"density_ratio": [0.1, 0.05, 0.02]}, ["hooke"] * 3,
                                ["a", "b", "c"], floors={"density_ratio": 0.01})
    png_checked(plots.save_figure(fig, tmp_path / "o.png"), pixels(fig.get_size_inches()))


def fake_run(path, seed=1):
    """A run directory of synthetic files: scene, summary, profiles, time series, histograms."""
    scene = scene_from_dict({"name": f"fake{seed}", "system": {"n_particles": 100, "length": 24.0, "width": 10.0,
                                                               "restitution": 0.9},
                             "run": {"seed": seed, "equilibration_time": 10.0, "sampling_time": 40.0},
                             "measure": {"bins": 12}})
    rd = RunDir(path).create()
    rd.write_scene(scene)
    cols = profiles(seed=seed)
    extra = {k: np.zeros(12) for k in ("area_fraction", "area_fraction_err", "temperature_x", "temperature_x_err",
                                       "temperature_y", "temperature_y_err")}
    rd.write_profiles({**cols, **extra})
    ts = timeseries()
    write_text(rd.timeseries_file, ",".join(ts) + "\n" + "".join(
        ",".join(repr(float(ts[k][i])) for k in ts) + "\n" for i in range(len(ts["time"]))))
    rd.write_histograms(histograms(temps=(0.8, 0.3), bins=60))
    write_text(rd.summary_file, json.dumps({"engine": "reference", "status": "complete", "n_particles": 100,
                                            "simulated_time": 50.0, "wall_time_s": 1.0, "collisions_sampled": 10}))
    return rd


def test_write_run_figure(tmp_path):
    """granlmp run's profiles.png, from the run directory's files alone."""
    rd = fake_run(tmp_path / "run")
    path = write_run_figure(rd.path)
    assert path == rd.path / "profiles.png"
    png_checked(path, pixels((4.2 * 3, 6.6)))
    assert not [p.name for p in rd.path.iterdir() if p.name.endswith(".tmp") or p.name.startswith(".")]
    rd.profiles_file.unlink()  # a run stopped before its first sample: no figure, no error
    assert write_run_figure(rd.path) is None


def test_report_figures(tmp_path):
    """granlmp report: profiles (log T), time series, one histogram figure per run, a2 in the text."""
    runs = [fake_run(tmp_path / "one", 1).path, fake_run(tmp_path / "two", 2).path]
    out = tmp_path / "report"
    write_runs_report(runs, out, trust_edited=True)  # synthetic run directories: no manifest to check
    for name in ("profiles.png", "timeseries.png", "velocity_one.png", "velocity_two.png"):
        png_checked(out / name)
    text = (out / "report.md").read_text()
    assert "![time series](timeseries.png)" in text and "velocity_two.png" in text
    rows = [line for line in text.splitlines() if line.startswith("| one (reference) |")]
    assert len(rows) == 2
    # a Maxwellian in every slab: a2 = 0 to the binning (|a2| < 2e-3)
    for row in rows:
        for cell in row.split("|")[4:6]:
            assert abs(float(cell.split("±")[0])) < 2e-3, row
