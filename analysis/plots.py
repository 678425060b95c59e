"""Plots: each plot takes ``ax=None``, returns the Axes and never calls ``show()``; the
``*_figure`` functions lay several out in one Figure and return it."""

from __future__ import annotations

import math

import numpy as np

from analysis.ensemble import pareto_front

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


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt
        _, ax = plt.subplots()
    return ax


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


def plot_deviation(x, deviation, ax=None, label=None, **style):
    """Deviations in units of the combined standard error, with the +-2 band."""
    ax = _axes(ax)
    ax.axhspan(-2, 2, color="0.9", zorder=0)
    ax.axhline(0, color="0.5", lw=0.8)
    ax.plot(x, deviation, "o-", ms=3, label=label, **style)
    ax.set_xlabel(r"$x$ [$d$]")
    ax.set_ylabel(r"deviation [$\sigma$]")
    return ax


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
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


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

    The Pareto front (no cheaper run is more accurate, :func:`analysis.ensemble.pareto_front`)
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
    fig.tight_layout()
    return fig
