"""Bond-orientational order of the disks: is a dense region a fluid or a crystal?

The local hexatic order parameter of disk j (Nelson & Halperin 1979; Bernard & Krauth, PRL
107, 155704 (2011) use it to place the hard-disk transitions) is

    psi_6(j) = (1/n_j) sum_k exp(6 i theta_jk),

the sum over the n_j neighbours k of j closer than ``cutoff`` (theta_jk the angle of the bond
j -> k with the x axis).  |psi_6(j)| is 1 for a disk in a perfect hexagonal environment; in
the hard-disk fluid at area fraction 0.5 the local |psi_6| averages ~0.4-0.5 (six neighbours at
random angles), and it rises to ~0.9 and above in the crystal.  A slab's *coherent* order
|<psi_6>_slab| (the modulus of the mean over the slab's disks) tells one crystal, whose bonds
share an orientation across the slab, from locally ordered fluid, where it averages to
~n^(-1/2).

The cutoff 1.4 d lies between the first (1.0-1.1 d) and second (~1.8-2.0 d) neighbour shells
of the dense fluid and of the crystal at area fractions 0.6-0.9.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

#: neighbours closer than this [d] enter psi_6 (module docstring)
PSI6_CUTOFF = 1.4


def local_psi6(positions, cutoff: float = PSI6_CUTOFF) -> np.ndarray:
    """psi_6(j) of every disk, complex, shape (N,); 0 for a disk with no neighbour.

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
