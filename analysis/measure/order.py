"""Bond-orientational order of the disks: is a dense region a fluid or a crystal?

The local hexatic order |psi_6(j)| over neighbours closer than ``cutoff`` (1.4 d), and a slab's
coherent order |<psi_6>_slab|, which tells one crystal from locally ordered fluid.  Definition
and the choice of cutoff: docs/reference_engine.md ("Bond-orientational order psi_6").
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

#: neighbours closer than this [d] enter psi_6 (docs/reference_engine.md, "Bond-orientational order psi_6")
PSI6_CUTOFF = 1.4


def local_psi6(positions, cutoff: float = PSI6_CUTOFF) -> np.ndarray:
    """psi_6(j) of every disk, complex, shape (N,); 0 for a disk with no neighbour.

    Our own float64 sum over cKDTree's pairs rather than freud's ``freud.order.Hexatic``, the field's
    standard: they agree to 2.1e-6 on recorded frames (freud is float32; tests/test_files_27.py checks
    it), but freud's import costs 1-3 s and its bindings print hundreds of lines of leak warnings at exit.

    Parameters
    ----------
    positions : array (N, 2) [length]
    cutoff : float [length]
    """
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions: must have shape (N, 2), got {pos.shape}")
    if not cutoff > 0:
        raise ValueError(f"cutoff: must be > 0, got {cutoff!r}")
    pairs = cKDTree(pos).query_pairs(cutoff, output_type="ndarray")
    total = np.zeros(len(pos), dtype=complex)
    count = np.zeros(len(pos))
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = pos[j] - pos[i]
        bond = np.exp(6j * np.arctan2(d[:, 1], d[:, 0]))  # the bond j -> i has the same 6-fold phase
        np.add.at(total, i, bond)
        np.add.at(total, j, bond)
        np.add.at(count, i, 1.0)
        np.add.at(count, j, 1.0)
    return np.where(count > 0, total / np.maximum(count, 1.0), 0.0)


@dataclass
class OrderProfile:
    """|psi_6| against x (:func:`psi6_profile`); arrays have one entry per bin (M).

    Attributes
    ----------
    x : bin centres [length]
    local, local_err : mean |psi_6(j)| of the bin's disks, averaged over frames, and the
        standard error over frames
    coherent, coherent_err : |mean psi_6(j)| over the bin's disks (the slab's shared
        orientation), averaged over frames
    frames : number of frames used
    """

    x: np.ndarray
    local: np.ndarray
    local_err: np.ndarray
    coherent: np.ndarray
    coherent_err: np.ndarray
    frames: int


def psi6_profile(frames, edges, cutoff: float = PSI6_CUTOFF) -> OrderProfile:
    """Mean local and coherent |psi_6| in bins of x over frames.

    Parameters
    ----------
    frames : iterable of arrays (N, 2) of positions [length] (one per frame)
    edges : array (M + 1,), increasing bin edges in x [length]
    cutoff : float [length]
    """
    edges = np.asarray(edges, dtype=float)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError("edges: must be an increasing 1-d array of at least 2 positions")
    m = len(edges) - 1
    loc, coh = [], []
    for pos in frames:
        pos = np.asarray(pos, dtype=float)
        psi = local_psi6(pos, cutoff)
        which = np.digitize(pos[:, 0], edges) - 1
        inside = (which >= 0) & (which < m)
        n = np.bincount(which[inside], minlength=m).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            loc.append(np.bincount(which[inside], np.abs(psi[inside]), minlength=m) / n)
            total = (np.bincount(which[inside], psi[inside].real, minlength=m)
                     + 1j * np.bincount(which[inside], psi[inside].imag, minlength=m))
            coh.append(np.abs(total) / n)
    if not loc:
        raise ValueError("frames: needs at least one frame, got none")
    loc, coh = np.array(loc), np.array(coh)
    k = len(loc)

    def mean_err(a):  # bins that no disk reaches (within d/2 of a wall) stay nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(a, axis=0)
            err = np.nanstd(a, axis=0, ddof=1) / math.sqrt(k) if k > 1 else np.full(m, math.nan)
        return mean, err

    (lm, le), (cm, ce) = mean_err(loc), mean_err(coh)
    return OrderProfile(0.5 * (edges[1:] + edges[:-1]), lm, le, cm, ce, k)
