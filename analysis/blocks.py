"""Block sums of streaming observables and their ratio estimator.

Every observable keeps, for each block of the sampling window, the sums it
needs (counts, sums of v^2, ...), so memory is bounded by blocks x bins
however long the run, and error bars come from the scatter between blocks
(correlated samples inside a block do not shrink them).

Blocks are keyed by ``(tag, index)``: ``index = ceil((t - t_start) / block_time) - 1``
and ``tag`` names the run (its seed).  :meth:`BlockAccumulator.merge` adds sums of
equal keys and keeps the others, so one rule serves all three cases: two
segments of a resumed run (same tag: a block split by the interruption is
joined), two MPI ranks (same tag and index: sums add), two seeds (different
tags: blocks stack).

Ratio estimator.  A profile value is R = sum_b A_b / sum_b B_b (for example
A = sum of v_x^2, B = number of disk samples in the bin).  Its standard error
over n blocks is the delta-method one,

    se(R) = sqrt( sum_b (A_b - R B_b)^2 / (n (n - 1)) ) / mean_b(B_b),

which handles blocks of unequal weight.  Reading a result before any sample
was added raises :class:`NotComputedError`.
"""

from __future__ import annotations

import numpy as np


class NotComputedError(RuntimeError):
    """A result was read before any data was accumulated."""


def ratio_and_error(a_blocks: np.ndarray, b_blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R = sum(A)/sum(B) and its block standard error (see module docstring).

    Parameters
    ----------
    a_blocks, b_blocks : ndarray, shape (n_blocks, ...)

    Returns
    -------
    value, error : ndarray, shape (...); NaN where sum(B) = 0, error NaN with fewer than 2 blocks.
    """
    a = np.asarray(a_blocks, dtype=float)
    b = np.asarray(b_blocks, dtype=float)
    n = a.shape[0]
    sa, sb = a.sum(axis=0), b.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.where(sb > 0, sa / np.where(sb > 0, sb, 1.0), np.nan)
        if n < 2:
            return value, np.full_like(value, np.nan)
        resid = a - np.nan_to_num(value)[None, ...] * b
        var = (resid ** 2).sum(axis=0) / (n * (n - 1))
        mean_b = sb / n
        error = np.where(sb > 0, np.sqrt(var) / np.where(mean_b > 0, mean_b, 1.0), np.nan)
    return value, error


class BlockAccumulator:
    """Sums of several named quantities, per block.

    Parameters
    ----------
    names : sequence of str
        The quantities.
    shape : tuple
        Shape of each quantity's array (for example ``(bins,)``).
    block_time : float [time]
        Duration of one block.
    t_start : float [time]
        Start of the sampling window.
    tag : hashable
        Names the run (see module docstring); default 0.
    """

    def __init__(self, names, shape, block_time: float, t_start: float = 0.0, tag=0):
        if not block_time > 0:
            raise ValueError(f"block_time must be > 0, got {block_time!r}")
        self.names = tuple(names)
        self.shape = tuple(shape)
        self.block_time = float(block_time)
        self.t_start = float(t_start)
        self.tag = tag
        self.blocks: dict[tuple, np.ndarray] = {}

    def block_key(self, time: float) -> tuple:
        """Block b holds times in (t_start + b block_time, t_start + (b+1) block_time].

        Samples are taken at t_start + k dt, k = 1..n, and flights are counted at their end
        time, so the closed upper end puts the last sample in the last block.
        """
        return (self.tag, int(self.block_indices(np.array([time]))[0]))

    def block_indices(self, times: np.ndarray) -> np.ndarray:
        """Block index of each time (see :meth:`block_key`)."""
        index = np.ceil((np.asarray(times, float) - self.t_start) / self.block_time - 1e-9) - 1
        return np.maximum(index, 0).astype(np.int64)

    def add(self, time: float, sums: np.ndarray) -> None:
        """Add ``sums`` (shape ``(len(names),) + shape``) to the block of ``time``."""
        key = self.block_key(time)
        if key in self.blocks:
            self.blocks[key] += sums
        else:
            self.blocks[key] = np.array(sums, dtype=float, copy=True)

    def merge(self, other: "BlockAccumulator") -> "BlockAccumulator":
        if other.names != self.names or other.shape != self.shape:
            raise ValueError("cannot merge accumulators of different quantities or shapes")
        for key, val in other.blocks.items():
            if key in self.blocks:
                self.blocks[key] = self.blocks[key] + val
            else:
                self.blocks[key] = val.copy()
        return self

    @property
    def n_blocks(self) -> int:
        return len(self.blocks)

    def stacked(self) -> dict[str, np.ndarray]:
        """Each quantity as an array of shape (n_blocks,) + shape."""
        if not self.blocks:
            raise NotComputedError("no samples were accumulated")
        arr = np.stack([self.blocks[k] for k in sorted(self.blocks, key=repr)])
        return {name: arr[:, i] for i, name in enumerate(self.names)}

    def totals(self) -> dict[str, np.ndarray]:
        return {k: v.sum(axis=0) for k, v in self.stacked().items()}


def bin_edges(length: float, bins: int) -> np.ndarray:
    """Edges of ``bins`` equal bins in x over [0, L], shape (bins + 1,) [length]."""
    return np.linspace(0.0, length, bins + 1)


def reachable_fraction(edges: np.ndarray, length: float) -> np.ndarray:
    """Fraction of each bin in [d/2, L - d/2], where disk centres can be."""
    lo = np.clip(edges[:-1], 0.5, length - 0.5)
    hi = np.clip(edges[1:], 0.5, length - 0.5)
    return (hi - lo) / np.diff(edges)


def bin_index(x: np.ndarray, length: float, bins: int) -> np.ndarray:
    """Bin of each x (shape (N,)), clipped to [0, bins - 1]."""
    idx = np.floor(x * (bins / length)).astype(np.int64)
    return np.clip(idx, 0, bins - 1)
