"""Block sums of streaming observables and their ratio estimator.

Every observable keeps, per block ``(tag, index)`` of the sampling window, the sums it needs,
so memory is bounded by blocks x bins and errors come from the scatter between blocks; the
protocol is ``update``, ``merge``, ``results`` and ``state`` / ``from_state``.  The merge rule
and the delta-method error of R = sum A / sum B are in docs/validation.md ("Block sums and the
ratio estimator").
"""

from __future__ import annotations

import numpy as np

from granlmp.errors import NotComputedError  # noqa: F401 (re-exported)
from granlmp.analysis.measure.state import StateError, check_tag, read_state, read_tags, state_array


def ratio_and_error(a_blocks: np.ndarray, b_blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R = sum(A)/sum(B) and its block standard error (docs/validation.md, "Block sums and the ratio estimator").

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
    tag : int or str
        Names the run (docs/validation.md, "Block sums and the ratio estimator"); default 0.
    """

    STATE_VERSION = 1

    def __init__(self, names, shape, block_time: float, t_start: float = 0.0, tag=0):
        if not block_time > 0:
            raise ValueError(f"block_time must be > 0, got {block_time!r}")
        self.names = tuple(names)
        self.shape = tuple(int(n) for n in shape)
        self.block_time = float(block_time)
        self.t_start = float(t_start)
        self.tag = check_tag(tag)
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

    def update(self, time: float, sums: np.ndarray) -> None:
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

    def _keys(self) -> list:
        return sorted(self.blocks, key=repr)

    def stacked(self) -> dict[str, np.ndarray]:
        """Each quantity as an array of shape (n_blocks,) + shape."""
        if not self.blocks:
            raise NotComputedError("no samples were accumulated")
        arr = np.stack([self.blocks[k] for k in self._keys()])
        return {name: arr[:, i] for i, name in enumerate(self.names)}

    def results(self) -> dict[str, np.ndarray]:
        """The block sums of each quantity (as :meth:`stacked`)."""
        return self.stacked()

    def totals(self) -> dict[str, np.ndarray]:
        return {k: v.sum(axis=0) for k, v in self.stacked().items()}

    def state(self) -> dict:
        """Plain-data state: the settings, and the blocks as ``block_tags`` (one per block),
        ``block_indices`` (int array, shape (n_blocks,)) and ``sums`` (shape
        (n_blocks, len(names)) + shape), in the order of :meth:`stacked`."""
        keys = self._keys()
        sums = (np.stack([self.blocks[k] for k in keys]) if keys
                else np.zeros((0, len(self.names)) + self.shape))
        return {"version": self.STATE_VERSION, "names": list(self.names), "shape": list(self.shape),
                "block_time": self.block_time, "t_start": self.t_start, "tag": self.tag,
                "block_tags": [k[0] for k in keys],
                "block_indices": np.array([k[1] for k in keys], dtype=np.int64), "sums": sums.copy()}

    @classmethod
    def from_state(cls, state: dict, names=None, shape=None) -> "BlockAccumulator":
        """The accumulator of :meth:`state`; with ``names`` and ``shape``, also checks that it
        holds those quantities (an observable reading back its own accumulator)."""
        kind = cls.__name__
        read_state(state, kind, cls.STATE_VERSION, {
            "names": list, "shape": list, "block_time": float, "t_start": float, "tag": (int, str),
            "block_tags": list, "block_indices": np.ndarray, "sums": np.ndarray})
        if not all(isinstance(n, str) for n in state["names"]):
            raise StateError(f"{kind} state: key 'names' must be a list of strs")
        if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in state["shape"]):
            raise StateError(f"{kind} state: key 'shape' must be a list of ints >= 0")
        if names is not None and tuple(state["names"]) != tuple(names):
            raise StateError(f"{kind} state: key 'names' is {state['names']}, expected {list(names)}")
        if shape is not None and tuple(state["shape"]) != tuple(shape):
            raise StateError(f"{kind} state: key 'shape' is {state['shape']}, expected {list(shape)}")
        if not state["block_time"] > 0:
            raise StateError(f"{kind} state: key 'block_time' must be > 0")
        self = cls(state["names"], state["shape"], state["block_time"], state["t_start"], state["tag"])
        tags = read_tags(state, kind, "block_tags")
        indices = state_array(state, kind, "block_indices", np.int64, (len(tags),))
        sums = state_array(state, kind, "sums", float, (len(tags), len(self.names)) + self.shape)
        for tag, index, block in zip(tags, indices, sums):
            key = (tag, int(index))
            if key in self.blocks:
                raise StateError(f"{kind} state: block {key!r} appears twice in 'block_tags', 'block_indices'")
            self.blocks[key] = block.copy()
        return self


class BinnedState:
    """``state()`` / ``from_state()`` of an observable whose data is one BlockAccumulator
    ``acc`` of its ``QUANTITIES`` per bin (shape (bins,)), and whose constructor takes its
    ``SETTINGS`` (name -> type; ``bins`` among them) and then ``block_time, t_start, tag``.

    The state is ``version``, the settings, and ``acc``: :meth:`BlockAccumulator.state`.
    """

    STATE_VERSION = 1
    SETTINGS: dict = {}
    QUANTITIES: tuple = ()

    def state(self) -> dict:
        return {"version": self.STATE_VERSION, **{k: getattr(self, k) for k in self.SETTINGS},
                "acc": self.acc.state()}

    @classmethod
    def from_state(cls, state: dict):
        read_state(state, cls.__name__, cls.STATE_VERSION, {**cls.SETTINGS, "acc": dict})
        acc = BlockAccumulator.from_state(state["acc"], cls.QUANTITIES, (state["bins"],))
        self = cls(*(state[k] for k in cls.SETTINGS), acc.block_time, acc.t_start, acc.tag)
        self.acc = acc
        return self
