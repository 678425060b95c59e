"""Plot helpers: each takes ``ax=None``, returns the Axes and never calls ``show()``."""

from __future__ import annotations

import numpy as np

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
