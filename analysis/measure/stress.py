"""The normal stress P_xx(x) across planes x = const: momentum balance of the steady state.

Kinetic and collisional (method of planes) parts per bin and block, with block ratio errors;
:func:`momentum_balance` checks a measured P_xx(x) against the constant it must be.  The
derivation: docs/reference_engine.md ("The normal stress P_xx(x)").
"""

from __future__ import annotations

import math

import numpy as np

from granlmp.analysis.measure.bins import bin_edges, fully_reachable
from granlmp.analysis.stats.block_sums import BinnedState, BlockAccumulator, ratio_and_error


def segment_bin_overlap(x_lo: np.ndarray, x_hi: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Length of [x_lo, x_hi] inside each bin, shape (M, bins)."""
    lo = np.maximum(x_lo[:, None], edges[None, :-1])
    hi = np.minimum(x_hi[:, None], edges[None, 1:])
    return np.clip(hi - lo, 0.0, None)


class CollisionalStressObservable(BinnedState):
    """Collisional momentum transfer across planes, binned in x.

    Parameters
    ----------
    length, width : float [length]
    bins : int
    block_time, t_start, tag : as :class:`granlmp.analysis.stats.block_sums.BlockAccumulator`.

    Its state (:class:`~granlmp.analysis.stats.block_sums.BinnedState`): ``length``, ``width``, ``bins``, ``acc``.
    """

    SETTINGS = {"length": float, "width": float, "bins": int}
    QUANTITIES = ("transfer",)

    def __init__(self, length: float, width: float, bins: int, block_time: float,
                 t_start: float = 0.0, tag=0):
        self.length, self.width, self.bins = float(length), float(width), int(bins)
        self.edges = bin_edges(self.length, self.bins)
        self.acc = BlockAccumulator(self.QUANTITIES, (self.bins,), block_time, t_start, tag)

    def update(self, x_a: np.ndarray, x_b: np.ndarray, transfer: np.ndarray, time: float) -> None:
        """Add collisions that happened in the block of ``time``.

        Parameters
        ----------
        x_a, x_b : ndarray, shape (M,) [length]
            x of the two centres at each collision.
        transfer : ndarray, shape (M,) [momentum]
            J |n_x| of each collision.
        """
        x_a, x_b = np.asarray(x_a, float), np.asarray(x_b, float)
        if x_a.size == 0:
            return
        overlap = segment_bin_overlap(np.minimum(x_a, x_b), np.maximum(x_a, x_b), self.edges)
        sums = (np.asarray(transfer, float)[:, None] * overlap).sum(axis=0)
        self.acc.update(time, sums[None, :])

    def update_binned(self, sums: np.ndarray, time: float) -> None:
        """Add transfer already binned by the engine: sum of J |n_x| overlap per bin, shape (bins,)."""
        sums = np.asarray(sums, float)
        if sums.shape != (self.bins,):
            raise ValueError(f"binned transfer has shape {sums.shape}, expected ({self.bins},)")
        self.acc.update(time, sums[None, :])

    def merge(self, other: "CollisionalStressObservable") -> "CollisionalStressObservable":
        self.acc.merge(other.acc)
        return self

    def results(self) -> dict[str, np.ndarray]:
        """``collisional_transfer``: sum of J |n_x| overlap per bin over all blocks [momentum
        length], shape (bins,); the pressures need the profiles' frames
        (:meth:`pressure_columns`)."""
        return {"collisional_transfer": self.acc.totals()["transfer"]}

    def pressure_columns(self, profile_acc: BlockAccumulator, sample_interval: float) -> dict:
        """P_xx (kinetic + collisional) and the collisional part, per bin, with errors.

        ``profile_acc`` is the :class:`~granlmp.analysis.measure.observables.ProfileObservable`'s accumulator
        of the same run (same blocks), which holds the frame counts and sums of v_x^2.
        """
        prof = profile_acc.stacked()
        keys = sorted(profile_acc.blocks, key=repr)
        transfer = np.stack([self.acc.blocks[k][0] if k in self.acc.blocks else np.zeros(self.bins)
                             for k in keys])
        dx = np.diff(self.edges)[None, :]
        tau_w = prof["frames"] * sample_interval * self.width
        kinetic_a = prof["vx2"] * sample_interval / dx
        coll_a = transfer / dx
        p, p_err = ratio_and_error(kinetic_a + coll_a, tau_w)
        pc, pc_err = ratio_and_error(coll_a, tau_w)
        return {"pressure_xx": p, "pressure_xx_err": p_err,
                "pressure_collisional": pc, "pressure_collisional_err": pc_err}


def momentum_balance(profiles: dict, pressure_far_wall: float | None = None) -> dict:
    """P_xx(x) against its mean and against the far-wall pressure.

    P_xx is constant across the box in a steady state.  Bins within d/2 of a wall
    (reachable_fraction < 1) are left out: their kinetic part is not resolved there.

    Parameters
    ----------
    profiles : dict of ndarray, shape (bins,)
        ``pressure_xx``, ``pressure_xx_err`` [energy/length^2] and ``reachable_fraction``.
    pressure_far_wall : float [energy/length^2], optional
        The pressure measured on the far wall.

    Returns
    -------
    dict
        ``available`` (False when the profiles hold no P_xx, and nothing else then);
        ``mean``, ``mean_err``: the error-weighted mean of the bins; ``chi2``, ``dof``,
        ``p_value``: the bins about that mean; ``pressure_far_wall`` and
        ``relative_difference_far_wall``, (mean - far) / far.
    """
    if "pressure_xx" not in profiles:
        return {"available": False}
    p, e = np.asarray(profiles["pressure_xx"]), np.asarray(profiles["pressure_xx_err"])
    ok = np.isfinite(p) & np.isfinite(e) & (e > 0) & fully_reachable(profiles["reachable_fraction"])
    w = 1 / e[ok] ** 2
    mean = float((w * p[ok]).sum() / w.sum())
    mean_err = float(1 / math.sqrt(w.sum()))
    chi2 = float((((p[ok] - mean) / e[ok]) ** 2).sum())
    dof = int(ok.sum()) - 1
    far = pressure_far_wall
    return {"available": True, "mean": mean, "mean_err": mean_err, "chi2": chi2, "dof": dof,
            "p_value": _chi2_survival(chi2, dof),
            "pressure_far_wall": far,
            "relative_difference_far_wall": (mean - far) / far if far else float("nan")}


def _chi2_survival(chi2: float, dof: int) -> float:
    """P(chi2 > value) for ``dof`` degrees of freedom; scipy.stats is imported here, not at
    the top, because the engines' run path imports this module and scipy.stats costs
    0.3 s of every run's start-up."""
    if dof <= 0:
        return float("nan")
    from scipy import stats
    return float(stats.chi2.sf(chi2, dof))
