"""One plain frame type that every source converts into.

Sources: the reference engine in-process, the LAMMPS engine in-process, and a
LAMMPS dump read through MDAnalysis (:func:`frames_from_lammps_dump`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np


@dataclass(frozen=True)
class Frame:
    """A snapshot of the disks.

    Attributes
    ----------
    time : float [time]
    length, width : float [length]
        The box [0, length] x [0, width]; the heated wall is at x = 0.
    positions : ndarray, shape (N, 2) [length]
    velocities : ndarray, shape (N, 2) [length/time]
    """

    time: float
    length: float
    width: float
    positions: np.ndarray
    velocities: np.ndarray

    def __post_init__(self):
        if self.positions.shape != self.velocities.shape or self.positions.ndim != 2 \
                or self.positions.shape[1] != 2:
            raise ValueError(f"positions {self.positions.shape} and velocities {self.velocities.shape} "
                             "must both have shape (N, 2)")

    @property
    def n_particles(self) -> int:
        return self.positions.shape[0]


def frames_from_lammps_dump(path, length: float, width: float, timestep: float,
                            origin: tuple[float, float] = (0.0, 0.0)) -> Iterator[Frame]:
    """Stream frames from a LAMMPS text dump (``dump custom ... id type x y z vx vy vz``).

    Read with ``MDAnalysis.Universe(path, format="LAMMPSDUMP")``, one frame at
    a time.  Two MDAnalysis behaviours are undone here (checked against
    MDAnalysis 2.11 in tests/test_lammps_dump.py):

    * it subtracts the box's lower corner from every coordinate (a box
      ``-2 10`` in x puts an atom at x = 4.25 at 6.25) and does not expose the
      corner, so the corner is read from the dump's own ``ITEM: BOX BOUNDS``
      header and added back; the box must not change between frames (fixed
      boundaries, as granlmp writes), which is checked;
    * ``ts.time`` is the step times its own ``dt``; the time is taken as the
      step (``ts.data["step"]``) times ``timestep`` instead.

    Coordinates and velocities come as float32 (relative precision 6e-8).
    Atoms are sorted by id, so frames of one dump line up atom by atom.

    Parameters
    ----------
    path : str or Path
        The dump file.
    length, width : float [length]
        The scene's box.
    timestep : float [time]
        dt of the run, to turn steps into time.
    origin : (float, float) [length]
        The scene's x = 0, y = 0 in the dump's coordinates (0, 0 for granlmp runs).
    """
    import MDAnalysis as mda  # imported here: MDAnalysis is slow to import
    import warnings

    lower, dims = _dump_box(path)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Guessed all Masses")
        universe = mda.Universe(str(path), format="LAMMPSDUMP", dt=timestep)
    order = np.argsort(universe.atoms.ids)
    shift = np.asarray(lower, dtype=float) - np.asarray(origin, dtype=float)
    for ts in universe.trajectory:
        if not np.allclose(ts.dimensions[:2], dims, rtol=1e-6):
            raise ValueError(f"{path}: the box changes at step {ts.data.get('step')}; "
                             "frames_from_lammps_dump needs a fixed box")
        if not ts.has_velocities:
            raise ValueError(f"{path}: the dump has no velocities; write it with vx vy vz")
        pos = universe.atoms.positions[order, :2].astype(float) + shift
        vel = universe.atoms.velocities[order, :2].astype(float)
        yield Frame(time=float(ts.data["step"]) * timestep, length=length, width=width,
                    positions=pos, velocities=vel)


def _dump_box(path) -> tuple[tuple[float, float], tuple[float, float]]:
    """Lower corner (x, y) and extent (x, y) of the first frame's ``ITEM: BOX BOUNDS``."""
    with open(path) as fh:
        for line in fh:
            if line.startswith("ITEM: BOX BOUNDS"):
                xlo, xhi = map(float, fh.readline().split()[:2])
                ylo, yhi = map(float, fh.readline().split()[:2])
                return (xlo, ylo), (xhi - xlo, yhi - ylo)
    raise ValueError(f"{path}: not a LAMMPS dump (no ITEM: BOX BOUNDS)")
