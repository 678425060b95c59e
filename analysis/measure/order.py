"""Bond-orientational order of the disks: is a dense region a fluid or a crystal?

The local hexatic order |psi_6(j)| over neighbours closer than ``cutoff`` (1.4 d; computed by
freud, the field's standard), and a slab's coherent order |<psi_6>_slab|, which tells one crystal
from locally ordered fluid.  Definition
and the choice of cutoff: docs/reference_engine.md ("Bond-orientational order psi_6").
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

#: neighbours closer than this [d] enter psi_6 (docs/reference_engine.md, "Bond-orientational order psi_6")
PSI6_CUTOFF = 1.4


def local_psi6(positions, cutoff: float = PSI6_CUTOFF) -> np.ndarray:
    """psi_6(j) of every disk, complex, shape (N,); 0 for a disk with no neighbour.

    freud's ``freud.order.Hexatic`` (k = 6, unweighted: the mean of exp(6 i theta) over the bonds
    shorter than ``cutoff``) in an open box around the disks.  freud works in float32: psi_6 to
    about 1e-6 of a float64 sum (tests/test_files_27.py measures it on recorded frames).

    Parameters
    ----------
    positions : array (N, 2) [length]
    cutoff : float [length]
    """
    import freud  # here, not at the top: its import loads matplotlib.pyplot (1-3 s), paid only for psi_6

    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions: must have shape (N, 2), got {pos.shape}")
    if not cutoff > 0:
        raise ValueError(f"cutoff: must be > 0, got {cutoff!r}")
    if len(pos) == 0:
        return np.zeros(0, dtype=complex)
    low, high = pos.min(axis=0), pos.max(axis=0)
    span = high - low + 4 * cutoff  # no bond reaches across: the box is open
    box = freud.box.Box(span[0], span[1], is2D=True)
    box.periodic = False
    points = np.zeros((len(pos), 3), dtype=np.float32)
    points[:, :2] = pos - 0.5 * (low + high)
    hexatic = freud.order.Hexatic(k=6)
    hexatic.compute((box, points), neighbors={"r_max": float(cutoff), "exclude_ii": True})
    psi = np.asarray(hexatic.particle_order, dtype=complex)
    return np.where(np.isfinite(psi), psi, 0.0)  # freud's NaN: no neighbour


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
