"""Plots: each plot takes ``ax=None``, returns the Axes and never calls ``show()``; the
``*_figure`` functions lay several out in one Figure and return it.  The one figure style of
the project (:data:`STYLE`, :func:`style`) and the one way to write a figure (:func:`save_figure`)."""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from granlmp.analysis.stats.ensemble import pareto_front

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


#: [dots per inch] of every figure the project writes
DPI = 110
#: matplotlib settings of every figure the project writes (:func:`style`)
STYLE = {"savefig.dpi": DPI}


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


@contextlib.contextmanager
def style():
    """A context in which matplotlib draws with :data:`STYLE`."""
    import matplotlib
    with matplotlib.rc_context(STYLE):
        yield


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


VERDICT_COLORS = {"within": "tab:green", "outside": "tab:red", "unresolved": "tab:orange"}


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
    ax.set_ylabel(f"D of {agreement.quantity} [%]")
    return ax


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
    ax.set_yticklabels([r.quantity for r in agreements], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(f"D [%], {100 * agreements[0].confidence:.0f}% interval; | tolerance" if agreements else "D [%]")
    return ax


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
        ax.legend(fontsize=6)
    if scalars:
        plot_scalar_agreements(scalars, ax=flat[len(profiles)])
    for ax in flat[n:]:
        ax.set_visible(False)
    fig.suptitle(f"D = ({labels[1]} - {labels[0]}) / {labels[0]}, against the tolerance", fontsize=9)
    fig.tight_layout()
    return fig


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

    The Pareto front (no cheaper run is more accurate, :func:`granlmp.analysis.stats.ensemble.pareto_front`)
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
