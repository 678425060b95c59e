"""Plots: each plot takes ``ax=None``, returns the Axes and never calls ``show()``; the
``*_figure`` functions lay several out in one Figure and return it.  The one figure style of
the project (:data:`STYLE`, :func:`style`, every figure function here draws in it) and the one
way to write a figure (:func:`save_figure`)."""

from __future__ import annotations

import contextlib
import functools
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from cycler import cycler  # matplotlib's own dependency

from granlmp.analysis.stats.pareto import pareto_front

LABELS = {
    "density_ratio": r"$\rho/\rho_c$",
    "area_fraction": "area fraction",
    "temperature": r"$T = \langle v^2\rangle/2$",
    "temperature_plus": r"$T_+$",
    "temperature_minus": r"$T_-$",
    "mean_free_path": r"mean free path $l$ [$d$]",
    "mean_speed": r"$\langle |v| \rangle$",
    "pressure_xx": r"$P_{xx}$ (kinetic + collisional)",
}
#: Profiles drawn on a log axis when their finite positive values span more than a decade
LOG_WHEN_DECADE = ("temperature", "temperature_x", "temperature_y", "temperature_plus", "temperature_minus")

#: [dots per inch] of every figure the project writes
DPI = 110
#: Okabe & Ito's colour-blind-safe palette (also distinct in grey print: light and dark alternate)
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#000000", "#E69F00", "#56B4E9", "#F0E442")
#: matplotlib settings of every figure the project writes (:func:`style`): fonts of 8-10 pt,
#: read at 100% at the saved size (a 5 x 3.4 in panel at DPI), a light grid, constrained layout
STYLE = {
    "savefig.dpi": DPI, "figure.dpi": DPI, "figure.constrained_layout.use": True,
    "font.size": 9.0, "axes.titlesize": 10.0, "axes.labelsize": 9.5, "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5, "legend.fontsize": 8.0, "figure.titlesize": 10.5,
    "axes.grid": True, "grid.color": "0.85", "grid.linewidth": 0.6, "axes.axisbelow": True,
    "axes.prop_cycle": cycler(color=list(COLORS)),
    "lines.linewidth": 1.4, "lines.markersize": 4.0, "errorbar.capsize": 2.0,
    "legend.framealpha": 0.85, "legend.edgecolor": "0.8", "savefig.facecolor": "white",
}


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


@contextlib.contextmanager
def style():
    """A context in which matplotlib draws with :data:`STYLE`: create, draw and save a figure in it
    (the fonts and the layout are fixed when the artists are made)."""
    import matplotlib
    with matplotlib.rc_context(STYLE):
        yield


def styled(func):
    """Decorator: ``func`` runs in :func:`style` on the Agg backend (every plot and figure here)."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        pyplot()
        with style():
            return func(*args, **kwargs)
    return wrapper


def save_figure(fig, path) -> Path:
    """Write ``fig`` to ``path`` in :data:`STYLE` (the format from its suffix), atomically: to a
    temporary file in the same directory, then renamed over ``path``; the figure is closed."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    import matplotlib.pyplot as plt
    try:
        with style():
            fig.savefig(tmp, format=path.suffix.lstrip(".") or None)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return path


def log_if_decade(ax, values, axis: str = "y") -> bool:
    """A log ``axis`` when the finite positive ``values`` span more than a decade (and none is
    <= 0); returns whether it is log."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2 or np.any(v <= 0) or v.max() <= 10.0 * v.min():
        return False
    (ax.set_yscale if axis == "y" else ax.set_xscale)("log")
    return True


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt
        _, ax = plt.subplots()
    return ax


@styled
def plot_profile(profiles: dict, quantity: str, ax=None, label=None, **style):
    """One profile column with its error bars against x."""
    ax = _axes(ax)
    x = np.asarray(profiles["x"])
    y = np.asarray(profiles[quantity])
    err = np.asarray(profiles.get(f"{quantity}_err", np.zeros_like(y)))
    ok = np.isfinite(y)
    ax.errorbar(x[ok], y[ok], yerr=np.nan_to_num(err[ok]), fmt=style.pop("fmt", "o"), ms=3,
                capsize=2, label=label, **style)
    ax.set_xlabel(r"$x$ [$d$]")
    ax.set_ylabel(LABELS.get(quantity, quantity))
    return ax


VERDICT_COLORS = {"within": "tab:green", "outside": "tab:red", "unresolved": "tab:orange"}


@styled
def plot_relative_difference(agreement, ax=None, **style):
    """One profile's agreement: D_i = (B - A)/A per bin with one standard error, the weighted
    mean D with its interval (a band) and the tolerance +-tau (dashed), in percent.

    ``agreement`` is an :class:`granlmp.analysis.stats.agreement.Agreement` of a profile (``bins`` set).
    Returns the Axes.
    """
    ax = _axes(ax)
    b = agreement.bins
    x, d, e = (np.asarray(b[k], float) for k in ("x", "relative_difference", "error"))
    ok = np.isfinite(d)
    color = VERDICT_COLORS.get(agreement.verdict, "k")
    ax.axhline(0, color="0.5", lw=0.8)
    tau = 100 * agreement.tolerance
    for sign in (-1, 1):
        ax.axhline(sign * tau, color="k", ls="--", lw=1, label="tolerance" if sign > 0 else None)
    lo, hi = agreement.interval
    if math.isfinite(lo) and math.isfinite(hi):
        ax.axhspan(100 * lo, 100 * hi, color=color, alpha=0.25, zorder=0,
                   label=f"weighted mean, {100 * agreement.confidence:.0f}% interval: {agreement.verdict}")
    ax.errorbar(x[ok], 100 * d[ok], yerr=100 * np.nan_to_num(e[ok]), fmt="o", ms=3, capsize=2,
                color=style.pop("color", "tab:blue"), label="bins, one standard error", **style)
    ax.set_xlabel(r"$x$ [$d$]")
    ax.set_ylabel(f"D of {LABELS.get(agreement.quantity, agreement.quantity.replace('_', ' '))} [%]")
    return ax


@styled
def plot_scalar_agreements(agreements, ax=None):
    """Scalars' D with their intervals, one row each, the tolerance of each marked (|); in percent.

    ``agreements``: a sequence of :class:`granlmp.analysis.stats.agreement.Agreement`.  Returns the Axes.
    """
    ax = _axes(ax)
    ax.axvline(0, color="0.5", lw=0.8)
    for i, r in enumerate(agreements):
        lo, hi = r.interval
        color = VERDICT_COLORS.get(r.verdict, "k")
        if math.isfinite(lo) and math.isfinite(hi):
            ax.errorbar([100 * r.relative_difference], [i], xerr=[[100 * (r.relative_difference - lo)],
                                                                  [100 * (hi - r.relative_difference)]],
                        fmt="o", color=color, capsize=3)
        ax.plot([-100 * r.tolerance, 100 * r.tolerance], [i, i], "k|", ms=12)
    ax.set_yticks(range(len(agreements)))
    ax.set_yticklabels([r.quantity.replace("_", " ") for r in agreements])
    ax.invert_yaxis()
    ax.set_xlabel(f"D [%], {100 * agreements[0].confidence:.0f}% interval; | tolerance" if agreements else "D [%]")
    return ax


@styled
def agreement_figure(agreements, labels: tuple[str, str] = ("A", "B")):
    """Every agreement of one comparison: a panel per profile (:func:`plot_relative_difference`)
    and one for the scalars (:func:`plot_scalar_agreements`); returns the Figure.

    ``labels``: the names of engines A and B, for the title D = (B - A) / A.
    """
    import matplotlib.pyplot as plt

    profiles = [r for r in agreements if r.bins is not None and "largest_deviation" in r.bins]
    scalars = [r for r in agreements if r.bins is None]
    n = len(profiles) + bool(scalars)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.2 * rows), squeeze=False)
    flat = list(axes.flat)
    for ax, r in zip(flat, profiles):
        plot_relative_difference(r, ax=ax)
        ax.legend(fontsize="small")
    if scalars:
        plot_scalar_agreements(scalars, ax=flat[len(profiles)])
    for ax in flat[n:]:
        ax.set_visible(False)
    fig.suptitle(f"D = ({labels[1]} - {labels[0]}) / {labels[0]}, against the tolerance")
    return fig


@styled
def profile_figure(runs: dict[str, dict], quantities, theory: dict | None = None,
                   theory_label: str = "theory"):
    """A grid of profiles, one panel per quantity, one series per run; returns the Figure.

    Parameters
    ----------
    runs : {label: profile columns}
    quantities : sequence of column names
    theory : {column: (x, y)}, optional curves drawn as lines
    """
    import matplotlib.pyplot as plt

    n = len(quantities)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.4 * rows), squeeze=False)
    for ax, q in zip(axes.flat, quantities):
        for i, (label, prof) in enumerate(runs.items()):
            if q in prof:  # a quantity one engine does not measure is left out of its series
                plot_profile(prof, q, ax=ax, label=label, fmt="os^v"[i % 4])
        if theory and q in theory:
            tx, ty = theory[q]
            ax.plot(tx, ty, "k-", lw=1.2, label=theory_label)
        if q in LOG_WHEN_DECADE:
            log_if_decade(ax, np.concatenate([np.asarray(p[q], float) for p in runs.values() if q in p] or [[]]))
        ax.legend()
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return fig


@styled
def plot_tradeoff(wall_time, error, groups, labels, quantity: str = "density_ratio",
                  floor: float | None = None, reference_wall_time: float | None = None,
                  markers: dict | None = None, ax=None):
    """Relative error of ``quantity`` against wall time, one point per run, Pareto front marked.

    Parameters
    ----------
    wall_time, error : array_like, shape (M,)
        Wall time [s] and mean |relative error| of each run.
    groups : sequence of str, length M
        The series each run belongs to (one marker per series, in the legend).
    labels : sequence of str, length M
        Annotation beside each point.
    floor : float, optional
        The same error between two reference seeds, drawn as a dashed horizontal line.
    reference_wall_time : float [s], optional
        Drawn as a dotted vertical line.
    markers : {group: marker}, optional
        Series drawn, in this order; default every group, in order of appearance.

    The Pareto front (no cheaper run is more accurate, :func:`granlmp.analysis.stats.pareto.pareto_front`)
    is drawn as a line.  Returns the Axes.
    """
    ax = _axes(ax)
    cost, err = np.asarray(wall_time, float), np.asarray(error, float)
    if markers is None:
        markers = {g: "os^v"[i % 4] for i, g in enumerate(dict.fromkeys(groups))}
    for group, marker in markers.items():
        sel = [i for i, g in enumerate(groups) if g == group]
        if sel:
            ax.scatter(cost[sel], err[sel], marker=marker, label=group, zorder=3)
    for i, text in enumerate(labels):
        ax.annotate(text, (cost[i], err[i]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    front = pareto_front(cost, err)
    if front.size:
        ax.plot(cost[front], err[front], "k-", lw=1, label="Pareto front", zorder=2)
    if reference_wall_time is not None:
        ax.axvline(reference_wall_time, color="g", ls=":", label="reference engine wall time")
    if floor is not None and math.isfinite(floor):
        ax.axhline(floor, color="grey", ls="--", label="noise floor (one reference seed against the others)")
    ax.set_xscale("log")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel(f"mean |relative error| of {quantity}")
    ax.legend(fontsize=7)
    return ax


@styled
def tradeoff_figure(wall_time, errors: dict, groups, labels, floors: dict | None = None,
                    reference_wall_time: float | None = None, markers: dict | None = None):
    """:func:`plot_tradeoff` side by side, one panel per quantity; returns the Figure.

    Parameters
    ----------
    errors : {quantity: array_like, shape (M,)}
        Mean |relative error| of each run, per quantity.
    floors : {quantity: float}, optional
    wall_time, groups, labels, reference_wall_time, markers : as :func:`plot_tradeoff`.
    """
    import matplotlib.pyplot as plt

    floors = floors or {}
    fig, axes = plt.subplots(1, len(errors), figsize=(5 * len(errors), 4), squeeze=False)
    for ax, (q, err) in zip(axes.flat, errors.items()):
        plot_tradeoff(wall_time, err, groups, labels, q, floors.get(q), reference_wall_time, markers, ax=ax)
        ax.set_title(q)
    return fig


def _window(ax, start: float, end: float, label: str | None = "sampling window") -> None:
    ax.axvspan(start, end, color=COLORS[2], alpha=0.12, lw=0, label=label, zorder=0)


@styled
def run_figure(profiles: dict, timeseries: dict, *, equilibration_time: float, end_time: float,
               title: str | None = None):
    """One run at a glance; returns the Figure.

    Top: rho/rho_c, T with T+ and T- (log where they span a decade) and the mean free path
    where it was measured, each with its error bars.  Bottom: the time series of T and the
    energy balance (injected - dissipated since t = 0, beside K(t) - K(0), which it equals when
    energy is conserved), the sampling window [``equilibration_time``, ``end_time``] shaded.

    Parameters
    ----------
    profiles : profile columns (x, density_ratio, temperature, temperature_plus,
        temperature_minus, optionally mean_free_path, each with ``_err``)
    timeseries : time-series columns (time, temperature, kinetic_energy, energy_injected,
        energy_dissipated)
    equilibration_time, end_time : float [time]
    title : str, optional
    """
    import matplotlib.pyplot as plt

    mfp = np.asarray(profiles.get("mean_free_path", [np.nan]), float)
    top = ["rho", "T", "mfp"] if np.isfinite(mfp).any() else ["rho", "T"]
    bottom = ["tT", "tT", "tE"] if len(top) == 3 else ["tT", "tE"]
    fig, axd = plt.subplot_mosaic([top, bottom], figsize=(4.2 * len(top), 6.6))
    plot_profile(profiles, "density_ratio", ax=axd["rho"], color=COLORS[0])
    temps = [q for q in ("temperature", "temperature_plus", "temperature_minus") if q in profiles]
    for q, marker, color in zip(temps, "o^v", COLORS):
        plot_profile(profiles, q, ax=axd["T"], label=LABELS[q], fmt=marker, color=color)
    axd["T"].set_ylabel(r"temperature [$T_w$]")
    log_if_decade(axd["T"], np.concatenate([np.asarray(profiles[q], float) for q in temps]))
    axd["T"].legend()
    if "mfp" in axd:
        plot_profile(profiles, "mean_free_path", ax=axd["mfp"], color=COLORS[1])
    plot_timeseries(timeseries, equilibration_time, end_time, axd["tT"], axd["tE"])
    axd["tT"].legend()
    axd["tE"].legend()
    if title:
        fig.suptitle(title)
    return fig


TIME_LABEL = r"time [$d\,(m/T_w)^{1/2}$]"


@styled
def plot_timeseries(timeseries: dict, equilibration_time: float, end_time: float, ax_temperature, ax_energy,
                    label: str | None = None, color=None):
    """T(t) on ``ax_temperature`` (with its mean over the window) and the energy balance on
    ``ax_energy``: injected - dissipated since t = 0 (solid) beside K(t) - K(0) (dotted), which it
    equals when energy is conserved; the sampling window shaded on both.  ``label`` prefixes the
    legend entries (one run of several)."""
    pre = f"{label}: " if label else ""
    t = np.asarray(timeseries["time"], float)
    temp = np.asarray(timeseries["temperature"], float)
    for ax in (ax_temperature, ax_energy):
        _window(ax, equilibration_time, end_time, "sampling window" if ax is ax_temperature and not label else None)
        ax.set_xlabel(TIME_LABEL)
    lines = ax_temperature.plot(t, temp, color=color, label=f"{pre}T(t), all disks")
    color = lines[0].get_color()
    inside = (t >= equilibration_time) & (t <= end_time)
    if inside.any():
        mean = float(np.mean(temp[inside]))
        ax_temperature.hlines(mean, equilibration_time, end_time, colors=color, linestyles="--",
                              label=f"{pre}mean over the window: {mean:.3g}")
    ax_temperature.set_ylabel(r"$T = \langle v^2\rangle/2$ [$T_w$]")
    balance = np.asarray(timeseries["energy_injected"], float) - np.asarray(timeseries["energy_dissipated"], float)
    ax_energy.plot(t, balance, color=color, label=f"{pre}injected - dissipated")
    kinetic = np.asarray(timeseries["kinetic_energy"], float)
    ax_energy.plot(t, kinetic - kinetic[0], color="k" if not label else color, ls=":", lw=1.6,
                   label=f"{pre}K(t) - K(0)")
    ax_energy.set_ylabel(r"energy since $t = 0$ [$T_w$]")
    return ax_temperature, ax_energy


@styled
def timeseries_figure(runs: dict):
    """T(t) and the energy balance of several runs (:func:`plot_timeseries`), side by side;
    ``runs``: {label: (timeseries columns, equilibration_time, end_time)}.  Returns the Figure."""
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_e) = plt.subplots(1, 2, figsize=(10.4, 3.8))
    for i, (label, (ts, start, end)) in enumerate(runs.items()):
        plot_timeseries(ts, start, end, ax_t, ax_e, label=label if len(runs) > 1 else None,
                        color=COLORS[i % len(COLORS)])
    ax_t.legend()
    ax_e.legend()
    return fig


def maxwellian(v, temperature: float):
    """The 1D Maxwellian exp(-v^2 / 2T) / sqrt(2 pi T) (m = 1), the density of one component."""
    v = np.asarray(v, dtype=float)
    return np.exp(-v * v / (2.0 * temperature)) / math.sqrt(2.0 * math.pi * temperature)


@styled
def velocity_histogram_figure(hist: dict, a2: list[dict] | None = None, title: str | None = None):
    """P(v_x | x) and P(v_y | x) in each slab, with their error bars, on a log axis, against the
    Maxwellian of the slab's temperature T = (<v_x^2> + <v_y^2>) / 2; returns the Figure.

    Parameters
    ----------
    hist : velocity_hist.npz's arrays: ``v_edges`` (B+1,), ``centres`` (S,), ``slab_width``,
        ``p_vx``, ``p_vy`` and their ``_err`` (S, B), ``mean_vx2``, ``mean_vy2`` (S,)
    a2 : per slab {"vx": (a2, err), "vy": (a2, err)}, optional: written in each panel
    title : str, optional
    """
    import matplotlib.pyplot as plt

    edges = np.asarray(hist["v_edges"], float)
    v = 0.5 * (edges[1:] + edges[:-1])
    centres = np.asarray(hist["centres"], float)
    fig, axes = plt.subplots(1, len(centres), figsize=(4.0 * len(centres), 3.6), squeeze=False, sharey=True)
    fine = np.linspace(edges[0], edges[-1], 400)
    for k, (ax, c) in enumerate(zip(axes.flat, centres)):
        temp = 0.5 * (float(hist["mean_vx2"][k]) + float(hist["mean_vy2"][k]))
        for q, marker, color, name in (("vx", "o", COLORS[0], "v_x"), ("vy", "s", COLORS[1], "v_y")):
            p, err = np.asarray(hist[f"p_{q}"][k], float), np.asarray(hist[f"p_{q}_err"][k], float)
            ok = np.isfinite(p) & (p > 0)
            text = f"$P({name})$"
            if a2 is not None and k < len(a2) and q in a2[k] and math.isfinite(a2[k][q][0]):
                value, error = a2[k][q]
                text += f", $a_2$ = {value:+.3f} ± {error:.3f}"
            ax.errorbar(v[ok], p[ok], yerr=np.minimum(np.nan_to_num(err[ok]), 0.999 * p[ok]), fmt=marker,
                        ms=3, color=color, mfc="none", label=text)
        if math.isfinite(temp) and temp > 0:
            ax.plot(fine, maxwellian(fine, temp), "k-", lw=1.0, label=f"Maxwellian, T = {temp:.3g}")
        ax.set_yscale("log")
        shown = np.concatenate([np.asarray(hist[f"p_{q}"][k], float) for q in ("vx", "vy")])
        shown = shown[np.isfinite(shown) & (shown > 0)]
        if shown.size:  # the axes span the measured densities (not the Maxwellian's far tail) and,
            # above the peak, the legend
            ax.set_ylim(max(shown.min() / 3.0, 1e-6 * shown.max()), 60.0 * shown.max())
            seen = np.concatenate([v[np.asarray(hist[f"p_{q}"][k], float) > 0] for q in ("vx", "vy")])
            reach = float(np.max(np.abs(seen))) + float(np.diff(edges).max()) if seen.size else edges[-1]
            ax.set_xlim(-reach, reach)
        ax.set_xlabel(r"velocity component [$(T_w/m)^{1/2}$]")
        ax.set_title(f"slab at x = {c:.3g} d (width {float(hist['slab_width']):.3g} d)")
        ax.legend(loc="upper center")
    axes.flat[0].set_ylabel("probability density")
    if title:
        fig.suptitle(title)
    return fig
