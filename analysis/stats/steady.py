"""Steady-state detection from ``timeseries.csv``, and the mean of a column over its sampling window.

:func:`steady_state` compares the halves of the window, fits a drift through block means and
looks at the tail of the equilibration: "steady", "transient" (with a warning) or
"undetermined"; :func:`clustering` finds a collision rate that grows through the window (a gas
collapsing into a cluster, whose temperature can look steady); :func:`timeseries_mean` is a
column's mean with its block error.  The checks: docs/validation.md ("Steady-state detection").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class SteadyStateReport:
    """Outcome of :func:`steady_state`.

    Attributes
    ----------
    steady : bool
    verdict : "steady", "transient", "undetermined" (too few samples) or, from
        :func:`steady_state_fields` only, "clustering"
    numbers : dict (half means, their difference in sigma, relative drift over the window, ...)
    warning : str or None, one line for the summary when the run averaged over a transient
    """

    steady: bool
    verdict: str
    numbers: dict = field(default_factory=dict)
    warning: str | None = None


def _block_means(t, q, n_blocks):
    edges = np.linspace(t[0], t[-1] + 1e-12 * max(1.0, abs(t[-1])), n_blocks + 1)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_blocks - 1)
    counts = np.bincount(idx, minlength=n_blocks)
    sums = np.bincount(idx, q, minlength=n_blocks)
    keep = counts > 0
    centres = 0.5 * (edges[1:] + edges[:-1])
    return centres[keep], sums[keep] / counts[keep]


def _halves_and_drift(centres, means):
    """Means of the two halves of the block means, their difference in standard errors (the
    blocks' scatter in each half), the slope of a straight line through them and the slope in
    its standard error (the scatter about the line)."""
    half = len(means) // 2
    first, second = means[:half], means[half:]
    m1, m2 = first.mean(), second.mean()
    sigma = math.hypot(first.std(ddof=1) / math.sqrt(len(first)), second.std(ddof=1) / math.sqrt(len(second)))
    halves_sigma = abs(m2 - m1) / sigma if sigma > 0 else (0.0 if m1 == m2 else math.inf)
    coeff, cov = np.polyfit(centres, means, 1, cov=True)
    slope, slope_err = float(coeff[0]), float(math.sqrt(cov[0, 0]))
    drift_sigma = abs(slope) / slope_err if slope_err > 0 else (0.0 if slope == 0 else math.inf)
    return float(m1), float(m2), float(halves_sigma), slope, float(drift_sigma)


def timeseries_mean(timeseries: dict, column: str, t_start: float, n_blocks: int) -> tuple[float, float]:
    """Mean of a ``timeseries.csv`` column over t > t_start and its block standard error."""
    t = np.asarray(timeseries["time"], float)
    v = np.asarray(timeseries[column], float)[t > t_start + 1e-9]
    blocks = np.array_split(v, n_blocks)
    means = np.array([b.mean() for b in blocks])
    return float(v.mean()), float(means.std(ddof=1) / math.sqrt(n_blocks))


def steady_state(timeseries: dict, t_start: float, column: str = "temperature", n_blocks: int = 10,
                 threshold: float = 3.0) -> SteadyStateReport:
    """Is the sampling window t >= t_start of ``timeseries`` (columns as in timeseries.csv) steady?

    Parameters
    ----------
    timeseries : dict of arrays with ``time`` and ``column``
    t_start : float [time], start of the sampling window (the scene's equilibration_time)
    column : str
    n_blocks : int, even, >= 4
    threshold : float, in standard errors
    """
    if n_blocks < 4 or n_blocks % 2:
        raise ValueError(f"n_blocks: must be an even integer >= 4, got {n_blocks!r}")
    t = np.asarray(timeseries["time"], float)
    q = np.asarray(timeseries[column], float)
    ok = np.isfinite(t) & np.isfinite(q)
    t, q = t[ok], q[ok]
    sample = t >= t_start
    if sample.sum() < 2 * n_blocks:
        return SteadyStateReport(False, "undetermined", {"samples": int(sample.sum())},
                                 f"steady state undetermined: {int(sample.sum())} samples in the window "
                                 f"(need >= {2 * n_blocks})")
    ts, qs = t[sample], q[sample]
    centres, means = _block_means(ts, qs, n_blocks)
    mean = float(means.mean())
    m1, m2, halves_sigma, slope, drift_sigma = _halves_and_drift(centres, means)
    window = float(ts[-1] - ts[0])
    drift_rel = slope * window / mean if mean else math.nan
    numbers = {"column": column, "mean": mean, "first_half_mean": float(m1), "second_half_mean": float(m2),
               "halves_difference_sigma": float(halves_sigma), "relative_drift_over_window": float(drift_rel),
               "drift_sigma": float(drift_sigma), "blocks": int(len(means)), "samples": int(len(ts))}
    equil = t < t_start
    if equil.sum() >= 4:
        te = t[equil]
        tail = q[equil][te >= te[0] + 0.75 * (t_start - te[0])]
        if len(tail):
            numbers["equilibration_tail_relative"] = float(tail.mean() / mean - 1.0) if mean else math.nan
    steady = halves_sigma < threshold and drift_sigma < threshold
    warning = None
    if not steady:
        warning = (f"{column} not steady in the sampling window: halves differ by {halves_sigma:.1f} sigma, "
                   f"drift {100 * drift_rel:+.1f}% over the window ({drift_sigma:.1f} sigma); "
                   "the run averaged over a transient: lengthen equilibration_time")
    return SteadyStateReport(steady, "steady" if steady else "transient", numbers, warning)


def steady_state_fields(timeseries: dict, equilibration_time: float, blocks: int) -> dict:
    """The summary's steady-state keys: ``steady_state`` (steady / transient /
    undetermined), ``steady_state_numbers`` and ``steady_state_warning``.

    Parameters
    ----------
    timeseries : dict of ndarray
        The run's ``timeseries.csv`` columns (``time`` [time] and the quantity).
    equilibration_time : float [time]
        Start of the sampling window.
    blocks : int
        The scene's ``run.blocks``; an even number of at least 4 is used, so the
        two halves hold whole blocks.
    """
    n_blocks = max(4, blocks - blocks % 2)
    try:
        report = steady_state(timeseries, equilibration_time, n_blocks=n_blocks)
        growth = clustering(timeseries, equilibration_time, n_blocks=n_blocks)
    except (ValueError, IndexError, np.linalg.LinAlgError) as err:
        return {"steady_state": "undetermined", "steady_state_warning": f"steady state undetermined: {err}"}
    numbers, verdict, warning = dict(report.numbers), report.verdict, report.warning
    if growth is not None:
        numbers["collision_rate"] = growth
        if growth["clustering"]:
            verdict, warning = "clustering", growth["warning"]
    return {"steady_state": verdict, "steady_state_numbers": numbers, "steady_state_warning": warning}


#: A collision rate that grows by more than this factor over the sampling window, significantly,
#: is a clustering gas (the rate in a cluster is orders of magnitude above the gas's).
CLUSTERING_GROWTH = 2.0


def clustering(timeseries: dict, t_start: float, n_blocks: int = 10, threshold: float = 3.0,
               growth: float = CLUSTERING_GROWTH) -> dict | None:
    """Does the collision rate grow through the sampling window t >= t_start?

    The rate of each of ``n_blocks`` blocks is its collisions (from the cumulative ``collisions``
    column) over its time; on the log of those rates, as :func:`steady_state` does on a column,
    the halves and a straight line.  Clustering: the halves or the slope beyond ``threshold``
    standard errors, and the fitted rate at the window's end over that at its start above
    ``growth``.  None when the series has no collisions column or a block without collisions.

    Returns
    -------
    dict or None
        ``clustering`` (bool), ``growth_over_window`` (the fitted end/start ratio),
        ``halves_difference_sigma``, ``drift_sigma``, ``block_rates`` [1/time], ``warning``.
    """
    if "collisions" not in timeseries:
        return None
    t = np.asarray(timeseries["time"], float)
    c = np.asarray(timeseries["collisions"], float)
    ok = np.isfinite(t) & np.isfinite(c) & (t >= t_start)
    t, c = t[ok], c[ok]
    if len(t) < 2 * n_blocks + 1:
        return None
    idx = np.linspace(0, len(t) - 1, n_blocks + 1).round().astype(int)
    rates = np.diff(c[idx]) / np.diff(t[idx])
    if not (rates > 0).all():
        return None
    centres = 0.5 * (t[idx][1:] + t[idx][:-1])
    _, _, halves_sigma, slope, drift_sigma = _halves_and_drift(centres, np.log(rates))
    ratio = math.exp(slope * float(t[-1] - t[0]))
    found = max(halves_sigma, drift_sigma) >= threshold and ratio > growth
    warning = None if not found else (
        f"the fitted collision rate grew {ratio:.3g}x over the sampling window (slope {drift_sigma:.1f} sigma, halves "
        f"{halves_sigma:.1f} sigma): the gas is clustering (inelastic collapse), and its averages are of no "
        "steady state")
    return {"clustering": bool(found), "growth_over_window": ratio, "halves_difference_sigma": halves_sigma,
            "drift_sigma": drift_sigma, "block_rates": [float(r) for r in rates], "warning": warning}
