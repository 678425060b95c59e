"""Steady-state detection from ``timeseries.csv``, and the mean of a column over its sampling window.

:func:`steady_state` compares the halves of the window, fits a drift through block means and
looks at the tail of the equilibration: "steady", "transient" (with a warning) or
"undetermined"; :func:`timeseries_mean` is a column's mean with its block error.  The checks
are described in docs/validation.md ("Steady-state detection").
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
    verdict : "steady", "transient" or "undetermined" (too few samples)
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
    half = len(means) // 2
    first, second = means[:half], means[half:]
    m1, m2 = first.mean(), second.mean()
    e1 = first.std(ddof=1) / math.sqrt(len(first))
    e2 = second.std(ddof=1) / math.sqrt(len(second))
    sigma = math.hypot(e1, e2)
    mean = float(means.mean())
    halves_sigma = abs(m2 - m1) / sigma if sigma > 0 else (0.0 if m1 == m2 else math.inf)
    # drift: straight line through block means, the scatter about it as the error
    coeff, cov = np.polyfit(centres, means, 1, cov=True)
    slope, slope_err = float(coeff[0]), float(math.sqrt(cov[0, 0]))
    window = float(ts[-1] - ts[0])
    drift_rel = slope * window / mean if mean else math.nan
    drift_sigma = abs(slope) / slope_err if slope_err > 0 else (0.0 if slope == 0 else math.inf)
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
    except (ValueError, IndexError, np.linalg.LinAlgError) as err:
        return {"steady_state": "undetermined", "steady_state_warning": f"steady state undetermined: {err}"}
    return {"steady_state": report.verdict, "steady_state_numbers": report.numbers,
            "steady_state_warning": report.warning}
