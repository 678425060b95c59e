"""The bins of a profile in x: their edges, the index of a position, and which bins disk centres reach.

A disk centre lies in [d/2, L - d/2] (d = 1); a bin reaching into the layer d/2 next to a wall
has ``reachable_fraction`` < 1, and :func:`fully_reachable` is the one rule that says which bins
every fit, comparison and table uses (the others' densities are per unit of an area no centre fills).
"""

from __future__ import annotations

import numpy as np

#: round-off allowed below 1 in a reachable fraction that is 1 by construction
FULLY_REACHABLE_TOLERANCE = 1e-12


def bin_edges(length: float, bins: int) -> np.ndarray:
    """Edges of ``bins`` equal bins in x over [0, L], shape (bins + 1,) [length]."""
    return np.linspace(0.0, length, bins + 1)


def reachable_fraction(edges: np.ndarray, length: float) -> np.ndarray:
    """Fraction of each bin in [d/2, L - d/2], where disk centres can be."""
    lo = np.clip(edges[:-1], 0.5, length - 0.5)
    hi = np.clip(edges[1:], 0.5, length - 0.5)
    return (hi - lo) / np.diff(edges)


def fully_reachable(fraction) -> np.ndarray:
    """Bool array: the bins whose every point disk centres can reach (``reachable_fraction`` 1)."""
    return np.asarray(fraction, dtype=float) >= 1.0 - FULLY_REACHABLE_TOLERANCE


def bin_index(x: np.ndarray, length: float, bins: int) -> np.ndarray:
    """Bin of each x (shape (N,)), clipped to [0, bins - 1]."""
    idx = np.floor(x * (bins / length)).astype(np.int64)
    return np.clip(idx, 0, bins - 1)
