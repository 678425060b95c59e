"""One plain frame type that every source converts into.

Sources: the reference engine in-process, the LAMMPS engine in-process, and a
LAMMPS text dump (either engine's, ``id type x y z vx vy vz`` with or without ``radius``)
read through MDAnalysis (:func:`frames_from_lammps_dump`), after :func:`scan_lammps_dump` has
checked its headers against its size.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from granlmp.errors import InputError

#: The trajectory file names: both engines' ``trajectory.lammpstrj`` first, then the LAMMPS
#: engine's older ``lammps.lammpstrj`` (runs made before issue 27), which is still read
TRAJECTORY_NAMES = ("trajectory.lammpstrj", "lammps.lammpstrj")
#: Columns a dump needs for :func:`frames_from_lammps_dump` (``radius`` may follow, or any other)
DUMP_COLUMNS = ("id", "type", "x", "y", "z", "vx", "vy", "vz")
#: Fewest bytes of one atom line of a dump: one character and a separator per column
MIN_BYTES_PER_COLUMN = 2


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
                            origin: tuple[float, float] = (0.0, 0.0), n_frames: int | None = None) -> Iterator[Frame]:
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
      step (``ts.data["step"]``) times ``timestep`` instead (the LAMMPS engine's dt, or
      the exact engine's ``trajectory_time_unit`` of 1e-3: summary.json names it).

    Extra columns (the ``radius`` of either engine's dump) are ignored.  Call
    :func:`scan_lammps_dump` first on a file of unknown origin: MDAnalysis allocates the atoms
    a header claims before it reads them.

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
    n_frames : int, optional
        Read only the first ``n_frames`` (the complete ones of :func:`scan_lammps_dump`).
    """
    import MDAnalysis as mda  # imported here: MDAnalysis is slow to import
    import warnings

    lower, dims = _dump_box(path)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Guessed all Masses")
        universe = mda.Universe(str(path), format="LAMMPSDUMP", dt=timestep)
    order = np.argsort(universe.atoms.ids)
    shift = np.asarray(lower, dtype=float) - np.asarray(origin, dtype=float)
    for ts in itertools.islice(universe.trajectory, n_frames):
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


class DumpError(InputError):
    """A file that is not a LAMMPS text dump :func:`frames_from_lammps_dump` can read; one line
    naming the file and what is wrong (exit 2 on the command line)."""


@dataclass(frozen=True)
class DumpIndex:
    """What the headers of a LAMMPS text dump say, checked against the file (:func:`scan_lammps_dump`).

    Attributes
    ----------
    path : str
    steps : ndarray of int, shape (F,)
        The step of each complete frame.
    n_atoms : ndarray of int, shape (F,)
    columns : tuple of str
        The ``ITEM: ATOMS`` columns of the first frame (every frame has the same).
    truncated : bool
        The file ends inside a frame after the F complete ones (a run still writing, or killed).
    radius : float or None
        The ``radius`` column of the first atom line, when there is one.
    """

    path: str
    steps: np.ndarray
    n_atoms: np.ndarray
    columns: tuple
    truncated: bool
    radius: float | None

    @property
    def has_velocities(self) -> bool:
        return all(c in self.columns for c in ("vx", "vy"))


def scan_lammps_dump(path) -> DumpIndex:
    """Read the headers of a LAMMPS text dump and check each against the file, allocating nothing
    per atom: a header's atom count must fit the bytes left (at least
    :data:`MIN_BYTES_PER_COLUMN` per column and atom), every frame must have the first one's
    columns, and its atom lines must end where the next ``ITEM: TIMESTEP`` (or the file) begins.

    Raises :class:`DumpError` (one line) for an empty, binary or foreign file, a header that
    claims more atoms than the file holds, a frame of another atom count than its lines or other
    columns; a last frame cut short is not an error (``truncated``).
    """
    size = _file_size(path)
    steps, counts, columns, radius, truncated = [], [], None, None, False
    with open(path, "rb") as fh:
        frame = 0
        while True:
            head = fh.readline()
            if not head:
                break
            if head.strip() == b"":
                if fh.read(1) == b"":
                    break  # a blank last line
                raise DumpError(f"{path}: frame {frame + 1}: a blank line where ITEM: TIMESTEP belongs")
            try:
                step, n, cols, first = _frame_header(fh, head, size, path, frame)
            except _Truncated:
                truncated = True
                break
            if columns is None:
                columns = cols
                if "radius" in cols:
                    radius = _number(first.split()[cols.index("radius")], path, "radius")
            elif cols != columns:
                raise DumpError(f"{path}: frame {frame + 1} (step {step}) has columns {' '.join(cols)}, the first "
                                f"frame {' '.join(columns)}")
            last, read = first, 1 if n else 0
            for last in itertools.islice(fh, max(n - 1, 0)):
                read += 1
            if read < n or (n and not last.endswith(b"\n")):
                if fh.peek(1)[:1] == b"" and not last.startswith(b"ITEM:"):
                    truncated = True
                    break
            if n and (last.startswith(b"ITEM:") or len(last.split()) != len(cols)):
                raise DumpError(f"{path}: frame {frame + 1} (step {step}) claims {n} atoms, but its atom lines "
                                f"end before that (a line of {len(last.split())} fields, not {len(cols)})")
            after = fh.peek(8)[:8]
            if after.strip() and not after.startswith(b"ITEM:"):
                raise DumpError(f"{path}: frame {frame + 1} (step {step}) claims {n} atoms, but more atom lines "
                                "follow them (an atom count off by some?)")
            steps.append(step)
            counts.append(n)
            frame += 1
    if columns is None:
        if truncated:
            raise DumpError(f"{path}: its first frame is cut short; not a complete LAMMPS dump")
        raise DumpError(f"{path}: empty; expected a LAMMPS text dump (ITEM: TIMESTEP ...)")
    return DumpIndex(str(path), np.array(steps, dtype=np.int64), np.array(counts, dtype=np.int64), columns,
                     truncated, radius)


class _Truncated(Exception):
    """The file ends inside a frame's header or atoms."""


def _file_size(path) -> int:
    try:
        st = os.stat(path)
    except OSError as err:
        raise DumpError(f"{path}: {err.strerror}") from None
    if not os.path.isfile(path):
        raise DumpError(f"{path}: not a regular file")
    return st.st_size


def _line(fh, path, frame: int, expect: bytes | None = None) -> bytes:
    line = fh.readline()
    if not line.endswith(b"\n"):
        raise _Truncated
    if b"\x00" in line:
        raise DumpError(f"{path}: not text (binary); expected a LAMMPS text dump")
    if expect is not None and not line.startswith(expect):
        what = line[:40].decode("ascii", "replace").strip()
        raise DumpError(f"{path}: frame {frame + 1}: {what!r} where {expect.decode()} belongs; not a LAMMPS "
                        "text dump of dump custom (ITEM: TIME and ITEM: UNITS headers are not read)")
    return line


def _number(text, path, what: str, kind=float):
    try:
        return kind(text)
    except (TypeError, ValueError):
        shown = text.decode("ascii", "replace") if isinstance(text, bytes) else str(text)
        raise DumpError(f"{path}: {what} {shown.strip()[:40]!r} is not a number") from None


def _frame_header(fh, head: bytes, size: int, path, frame: int):
    """(step, atoms, columns, first atom line) of the frame whose first line is ``head``."""
    if b"\x00" in head or not head.isascii():
        raise DumpError(f"{path}: not text (binary); expected a LAMMPS text dump")
    if not head.startswith(b"ITEM: TIMESTEP"):
        what = head[:40].decode("ascii", "replace").strip()
        raise DumpError(f"{path}: {what!r} where ITEM: TIMESTEP belongs (frame {frame + 1}); not a LAMMPS "
                        "text dump of dump custom (ITEM: TIME and ITEM: UNITS headers are not read)")
    step = _number(_line(fh, path, frame), path, f"frame {frame + 1}: step", int)
    _line(fh, path, frame, b"ITEM: NUMBER OF ATOMS")
    n = _number(_line(fh, path, frame), path, f"frame {frame + 1}: atom count", int)
    _line(fh, path, frame, b"ITEM: BOX BOUNDS")
    for _ in range(3):
        _line(fh, path, frame)
    cols = tuple(c.decode("ascii", "replace") for c in _line(fh, path, frame, b"ITEM: ATOMS").split()[2:])
    left = size - fh.tell()
    if n < 0 or n * MIN_BYTES_PER_COLUMN * max(len(cols), 1) > left:
        raise DumpError(f"{path}: frame {frame + 1} (step {step}) claims {n} atoms of {len(cols)} columns, but the "
                        f"file holds only {left} bytes after its header (at least "
                        f"{max(n, 0) * MIN_BYTES_PER_COLUMN * max(len(cols), 1)} needed)"
                        if n >= 0 else f"{path}: frame {frame + 1}: atom count {n} is negative")
    if n == 0:
        return step, n, cols, b""
    first = _line(fh, path, frame)
    if first.startswith(b"ITEM:") or len(first.split()) != len(cols):
        raise DumpError(f"{path}: frame {frame + 1} (step {step}): the first atom line has "
                        f"{len(first.split())} fields, the header {len(cols)} columns")
    return step, n, cols, first
