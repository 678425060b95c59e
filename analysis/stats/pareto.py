"""The Pareto front of cost against error, in a module of its own: the run's figure (analysis.plots)
draws it, and importing it from :mod:`granlmp.analysis.stats.ensemble` loaded scipy.stats (through the
agreement module, about 0.45 s) into every ``granlmp run``."""

from __future__ import annotations

import math

import numpy as np


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both cost and error, by cost.

    Parameters
    ----------
    cost, error : array_like, shape (M,)
        Non-finite points are left out.

    Returns
    -------
    ndarray of int, shape (F,)
    """
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.flatnonzero(np.isfinite(cost) & np.isfinite(error))
    front, best = [], math.inf
    for i in ok[np.lexsort((error[ok], cost[ok]))]:
        if error[i] < best:
            front.append(int(i))
            best = error[i]
    return np.array(front, dtype=int)
