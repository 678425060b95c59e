"""The hexagonal start lattice, shared by the scene's validation and the placement.

A leaf of the contract: it imports nothing of the project.
"""

from __future__ import annotations

import math

import numpy as np

#: Lattice start: hexagonal lattice of spacing (1 + LATTICE_GAP) d, so that no
#: two disks touch at t = 0 (a contact at t = 0 is an ill-posed event).
LATTICE_GAP = 0.01


def _rows(length: float, width: float, gap: float):
    """(spacing, row pitch, long extent, number of rows), or None when no centre fits."""
    a = 1.0 + gap
    row = a * math.sqrt(3.0) / 2.0
    lx, ly = length - 1.0, width - 1.0  # reachable extent of centres
    if lx < 0 or ly < 0:
        return None
    long_, short = (lx, ly) if lx >= ly else (ly, lx)
    return a, row, long_, int(math.floor(short / row + 1e-12)) + 1


def _in_row(j: int, a: float, long_: float) -> int:
    offset = 0.5 * a if j % 2 else 0.0
    return int(math.floor((long_ - offset) / a + 1e-12)) + 1 if long_ >= offset else 0


def lattice_capacity(length: float, width: float, gap: float = LATTICE_GAP) -> int:
    """Sites of the hexagonal start lattice that fit with centres in [d/2, L-d/2] x [d/2, W-d/2].

    Counted row by row in closed form (two kinds of row), so it costs nothing
    however large the box: the sites themselves are only built by
    :func:`lattice_sites`.  Rows run along the longer side so that thin boxes
    are filled well.
    """
    rows = _rows(length, width, gap)
    if rows is None:
        return 0
    a, _, long_, n_rows = rows
    even, odd = (n_rows + 1) // 2, n_rows // 2
    return even * _in_row(0, a, long_) + odd * _in_row(1, a, long_)


def lattice_sites(length: float, width: float, gap: float = LATTICE_GAP) -> np.ndarray:
    """Sites of a hexagonal lattice with centres inside [1/2, L-1/2] x [1/2, W-1/2].

    Returns
    -------
    ndarray, shape (M, 2) [length]
    """
    rows = _rows(length, width, gap)
    if rows is None:
        return np.zeros((0, 2))
    a, row, long_, n_rows = rows
    lx, ly = length - 1.0, width - 1.0
    sites = []
    for j in range(n_rows):
        offset = 0.5 * a if j % 2 else 0.0
        n_in_row = _in_row(j, a, long_)
        u = offset + a * np.arange(n_in_row)
        sites.append(np.column_stack([u, np.full(n_in_row, j * row)]))
    pts = np.concatenate(sites) if sites else np.zeros((0, 2))
    if lx < ly:
        pts = pts[:, ::-1]
    # centre the lattice in the reachable area
    pts = pts + 0.5 + 0.5 * (np.array([lx, ly]) - (pts.max(axis=0) - pts.min(axis=0))) - pts.min(axis=0)
    return pts
