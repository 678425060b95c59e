"""Readers of the files heated_box.in writes during a run, and the tallies made from them.

* the event dumps (``PREFIX.walls.events``, ``PREFIX.contacts.events``), written only where
  the plugin cannot be built: :func:`read_events`; the wall transfers from the walls dump
  (:func:`wall_tally`) and the free flights from both (:class:`FlightTracker`);
* the plugin's flight sums (``fix flight/tally``'s global vector): :func:`flight_tally`;
* the collisional stress (``PREFIX.stress``, :func:`read_stress`) and the exact
  pair virial (``PREFIX.virial``, :func:`read_virial`), read block by block from a
  byte offset, and :func:`scale_to_total`, which makes the one add up to the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granlmp.analysis.measure.state import read_state, state_array
from granlmp.lammps.contact import RunError

#: |B - A| above this is a wall reflection (A = B to rounding, ~1e-16 |v|, otherwise).
HIT_TOLERANCE = 1.0e-9


def read_stress(path: Path, bins: int, offset: int = 0) -> tuple[np.ndarray, int]:
    """The newest block of ``PREFIX.stress`` after byte ``offset``, and the offset after it.

    Values: the configurational P_xx per bin (compute stress/cartesian, the line contour
    between the centres of each contact) averaged over one interval, shape (bins,),
    [pressure]; times the bin area (bin width x W) it is the bin's collisional virial.
    The file is ``fix ave/time ... mode vector``: a line ``step rows`` per block, then one
    ``row value`` line per bin.
    """
    rows, end = _new_rows(path, offset)
    if len(rows) < 1 + bins:
        raise RunError(f"{path}: no complete stress block after byte {offset}")
    block = rows[-(1 + bins):]
    if len(block[0]) != 2 or int(block[0][1]) != bins:
        raise RunError(f"{path}: the last stress block does not have the scene's {bins} bins")
    return np.array([float(r[1]) for r in block[1:]]), end


def read_virial(path: Path, offset: int = 0) -> tuple[float, int]:
    """The newest value of ``PREFIX.virial`` after byte ``offset`` (``step value`` lines): the
    exact total pair virial sum dx f_x [energy] averaged over one interval; and the offset after it."""
    rows, end = _new_rows(path, offset)
    if not rows or len(rows[-1]) != 2:
        raise RunError(f"{path}: no virial value after byte {offset}")
    return float(rows[-1][1]), end


def scale_to_total(pxx: np.ndarray, bin_area: float, total: float) -> np.ndarray:
    """The line-contour profile scaled so that sum(pxx) x bin area equals the exact ``total``.

    Unchanged when the profile sums to nearly zero by cancellation (no contact in the
    interval, or tensile damping forces as large as the repulsive ones), where a ratio
    of two small sums would only amplify noise.
    """
    s = float(pxx.sum()) * bin_area
    if abs(s) <= 1e-3 * float(np.abs(pxx).sum()) * bin_area:
        return pxx
    return pxx * (total / s)


def _new_rows(path: Path, offset: int) -> tuple[list[list[str]], int]:
    with open(path, "rb") as fh:
        fh.seek(offset)
        data = fh.read()
    rows = [ln.split() for ln in data.decode().splitlines() if ln.strip() and not ln.startswith("#")]
    return rows, offset + len(data)


def read_events(path: Path, ncols: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of a LAMMPS event dump (most steps empty): (steps (M,), values (M, ncols)).

    The first snapshot of a file is the one the dump writes at the setup of its
    run, at the step that ended the previous file (or at the start); it is
    skipped, so that an event at an interval boundary is counted once.
    """
    text = path.read_text() if path.exists() else ""
    steps, counts, bodies = [], [], []
    for chunk in text.split("ITEM: TIMESTEP\n")[2:]:
        # step, ITEM: NUMBER OF ATOMS, count, ITEM: BOX BOUNDS, 3 bounds, ITEM: ATOMS, rows
        head = chunk.split("\n", 4)
        if head[2] == "0":
            continue
        steps.append(head[0])
        counts.append(head[2])
        bodies.append(head[4].split("\n", 4)[4])
    if not steps:
        return np.zeros(0, dtype=np.int64), np.zeros((0, ncols))
    rows = np.fromstring(" ".join(bodies), sep=" ").reshape(-1, ncols)
    return np.repeat(np.array(steps, dtype=np.int64), np.array(counts, dtype=np.int64)), rows



@dataclass
class WallTally:
    """Exact wall transfers of one stretch of steps, from the walls event dump.

    Attributes: energy_injected [energy], heated_hits, impulse_far and
    impulse_side [momentum] (summed over the events).
    """

    energy_injected: float
    heated_hits: int
    impulse_far: float
    impulse_side: float
    impulse_far_mid: float = 0.0  # far-wall hits on the middle half of the wall, W/4 <= y <= 3W/4


def wall_tally(values: np.ndarray, half_dt: float, length: float, width: float = math.inf) -> WallTally:
    """Energy and momentum the walls gave to the disks, from the walls event rows.

    Rows are ``id x y vx vy fx fy vx_prev vy_prev fx_prev fy_prev``; the
    half-step velocities are A = v_prev + f_prev dt/2 (before the step's drift
    and wall) and B = v - f dt/2 (after), and B - A is the wall's kick, exactly.
    Heated wall (x < L/2, B_x != A_x): energy 1/2 (B^2 - A^2) and hits.  Far
    wall (x > L/2): momentum A_x - B_x.  Side walls: |B_y - A_y|, except for
    disks the heated wall re-emitted in the same step (the stochastic wall also
    draws v_y).
    """
    if len(values) == 0:
        return WallTally(0.0, 0, 0.0, 0.0, 0.0)
    x = values[:, 1]
    ax = values[:, 7] + values[:, 9] * half_dt
    ay = values[:, 8] + values[:, 10] * half_dt
    bx = values[:, 3] - values[:, 5] * half_dt
    by = values[:, 4] - values[:, 6] * half_dt
    xhit = np.abs(bx - ax) > HIT_TOLERANCE
    heated = xhit & (x < 0.5 * length)
    far = xhit & (x >= 0.5 * length)
    side = (np.abs(by - ay) > HIT_TOLERANCE) & ~heated
    energy = 0.5 * ((bx ** 2 + by ** 2 - ax ** 2 - ay ** 2)[heated]).sum()
    far_mid = far & (np.abs(values[:, 2] - 0.5 * width) <= 0.25 * width)
    return WallTally(float(energy), int(heated.sum()), float((ax - bx)[far].sum()),
                     float(np.abs(by - ay)[side].sum()), float((ax - bx)[far_mid].sum()))


def flight_tally(values: np.ndarray, bins: int) -> tuple[float, np.ndarray]:
    """(collisions, per-bin sums) from fix flight/tally's global vector of one interval.

    ``values``: shape (1 + 3 bins,): the disk-disk collisions (half the contact onsets),
    then for each bin b of the flights' start x: the flights completed, the sum of their
    lengths [length] and of their squares [length^2].  Returns the collisions and the sums
    as shape (3, bins): counts, length sums, square sums (the first two are what
    :meth:`granlmp.analysis.measure.observables.FlightObservable.update_binned` takes).
    """
    values = np.asarray(values, dtype=float)
    if values.shape != (1 + 3 * bins,):
        raise RunError(f"fix flight/tally gave {values.size} values, not 1 + 3 x {bins} bins")
    return float(values[0]), values[1:].reshape(bins, 3).T.copy()


class FlightTracker:
    """Free flights from event positions, the reference engine's definition at step resolution.

    A flight of a disk runs from one event (contact onset or wall reflection)
    to its next; its length is the displacement between the two event
    positions, its start the x of the first.  State (last event position per
    disk) carries over between calls, so flights spanning sample intervals are
    complete.

    Parameters
    ----------
    n : int
        Number of disks (ids 1..n).
    """

    STATE_VERSION = 1

    def __init__(self, n: int):
        self.n = int(n)
        self.last = np.zeros((n + 1, 2))
        self.started = np.zeros(n + 1, dtype=bool)

    def state(self) -> dict:
        """Plain-data state: ``n``, ``last`` (shape (n + 1, 2), [length]) and ``started`` (shape (n + 1,))."""
        return {"version": self.STATE_VERSION, "n": self.n, "last": self.last.copy(),
                "started": self.started.copy()}

    @classmethod
    def from_state(cls, state: dict) -> "FlightTracker":
        """The tracker of :meth:`state`; StateError (one line naming the key) if it is not one."""
        kind = cls.__name__
        read_state(state, kind, cls.STATE_VERSION, {"n": int, "last": np.ndarray, "started": np.ndarray})
        self = cls(max(0, state["n"]))
        self.last = state_array(state, kind, "last", float, (self.n + 1, 2))
        self.started = state_array(state, kind, "started", bool, (self.n + 1,))
        return self

    def starts(self) -> np.ndarray:
        """Per disk, by id (1..n): (x, y) of its last event and 1.0 once it has one, shape (n, 3):
        fix flight/tally's per-atom array, the start of each disk's current flight."""
        return np.column_stack([self.last[1:], self.started[1:].astype(float)])

    def load_starts(self, starts: np.ndarray) -> None:
        """Take the state of :meth:`starts` (fix flight/tally's per-atom array, gathered by id)."""
        starts = np.asarray(starts, dtype=float).reshape(self.n, 3)
        self.last[1:] = starts[:, :2]
        self.started[1:] = starts[:, 2] != 0.0

    def update(self, steps: np.ndarray, ids: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add events; return (start_x, length) of the flights they complete."""
        if len(ids) == 0:
            return np.zeros(0), np.zeros(0)
        ids = ids.astype(np.int64)
        order = np.lexsort((steps, ids))
        ids, steps, xy = ids[order], steps[order], xy[order]
        keep = np.ones(len(ids), dtype=bool)  # a wall hit and an onset in one step: one event
        keep[1:] = (ids[1:] != ids[:-1]) | (steps[1:] != steps[:-1])
        ids, xy = ids[keep], xy[keep]
        first = np.ones(len(ids), dtype=bool)
        first[1:] = ids[1:] != ids[:-1]
        prev = np.empty_like(xy)
        prev[1:] = xy[:-1]
        prev[first] = self.last[ids[first]]
        valid = ~first | self.started[ids]
        lengths = np.hypot(*(xy - prev).T)
        last_of = np.ones(len(ids), dtype=bool)
        last_of[:-1] = ids[1:] != ids[:-1]
        self.last[ids[last_of]] = xy[last_of]
        self.started[ids] = True
        return prev[valid, 0], lengths[valid]
