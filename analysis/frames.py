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

    MDAnalysis shifts coordinates so that the box's lower corner is the origin
    and reports ``ts.time`` as the step number times its own default time step,
    so the caller gives the dump's true lower corner (``origin``, the box
    corner the dump was written with) and the LAMMPS ``timestep``.  Atoms are
    sorted by id, so frames of one dump line up atom by atom.

    Parameters
    ----------
    path : str or Path
        The dump file.
    length, width : float [length]
        The scene's box.
    timestep : float [time]
        dt of the run, to turn steps into time.
    origin : (float, float) [length]
        Lower corner of the box in the dump's coordinates.
    """
    import MDAnalysis as mda  # imported here: MDAnalysis is slow to import

    universe = mda.Universe(str(path), format="LAMMPSDUMP", dt=timestep)
    order = np.argsort(universe.atoms.ids)
    for ts in universe.trajectory:
        pos = universe.atoms.positions[order, :2].astype(float)
        # MDAnalysis subtracts the lower box corner; restore the scene's frame
        lower = np.asarray(_dump_lower_corner(universe, ts), dtype=float)
        pos = pos + lower - np.asarray(origin, dtype=float)
        vel = universe.atoms.velocities[order, :2].astype(float)
        yield Frame(time=float(ts.data.get("step", ts.frame) * timestep) if "step" in ts.data
                    else float(ts.time), length=length, width=width,
                    positions=pos, velocities=vel)


def _dump_lower_corner(universe, ts) -> tuple[float, float]:
    """The lower box corner MDAnalysis removed from this frame (zero if it kept it)."""
    reader = universe.trajectory
    lo = getattr(reader, "_lower_corner", None)
    if lo is None:
        lo = ts.data.get("lower_corner")
    if lo is None:
        return (0.0, 0.0)
    return (float(lo[0]), float(lo[1]))
