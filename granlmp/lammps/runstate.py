"""What a LAMMPS run keeps to be resumed: checkpoint.npz as data, and the restart file it vouches for.

:class:`RunState` is the driver's state besides LAMMPS's own (the sampler, the flight
tracker, the tallies); it goes to ``checkpoint.npz`` as plain data through
:mod:`granlmp.checkpoint` (a checksummed npz, never a pickle) together with the SHA-256
of the LAMMPS restart file written with it.  :func:`load_checkpoint` reads it back or
refuses it with one line; :func:`verified_restart` finds the restart file of that
SHA-256, so that LAMMPS, which reads a restart file unchecked, is never given a damaged
one; :func:`prepare_resume` does both before the ranks start.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.analysis.measure.state import StateError, read_fields, read_state
from granlmp.checkpoint import CheckpointError, checkpoint_bound, read_checkpoint, scene_digest
from granlmp.lammps.contact import RunError
from granlmp.lammps.events import FlightTracker
from granlmp.lammps.inputs import OLD_TRAJECTORY_NAME, RESTART_NAME, TRAJECTORY_NAME
from granlmp.rundir import RunDir
from granlmp.scene import Scene

#: The engine's name in its checkpoints.
ENGINE_NAME = "lammps"
#: Version of the checkpoint's state (:meth:`RunState.plain`); 1 was a pickle (checkpoint.pkl).
CHECKPOINT_VERSION = 2
#: The new restart file, renamed to RESTART_NAME once checkpoint.npz records its SHA-256.
RESTART_TMP = RESTART_NAME + ".tmp"
#: The tallies of the sampling window.
WINDOW_KEYS = ("collisions", "injected", "hits")
#: The float fields of :class:`RunState`.
_FLOATS = ("time", "ke0", "collisions", "injected", "hits", "max_overlap", "ke_window_start", "wall_time",
           "atom_steps", "loop_time")
#: The floats that may be NaN: the collisions when they are not tracked, the window's start before it.
_MAY_BE_NAN = ("collisions", "ke_window_start")
#: The floats that are never negative (the energy injected may be: a wall that takes more than it gives).
_NON_NEGATIVE = ("time", "ke0", "collisions", "hits", "max_overlap", "ke_window_start", "wall_time", "atom_steps",
                 "loop_time")


def _check_floats(values: dict, keys, where: str) -> None:
    """Refuse (StateError, one line naming the key) a value that is infinite, NaN where the run never
    keeps one, or negative where it cannot be: a forged checkpoint is data to check, not to trust."""
    for key in keys:
        value = float(values[key])
        nan_ok = key in _MAY_BE_NAN
        if math.isinf(value) or (math.isnan(value) and not nan_ok) or (key in _NON_NEGATIVE and value < 0):
            allowed = ("finite" if not nan_ok else "finite or NaN (untracked)") + \
                (" and >= 0" if key in _NON_NEGATIVE else "")
            raise StateError(f"{where}: key {key!r} is {value!r}; allowed {allowed}")


@dataclass
class RunState:
    """What a resumed run needs besides the LAMMPS restart file (checkpoint.npz, :meth:`plain`).

    ``time`` [time] the run has reached; ``ke0`` [energy] the kinetic energy at t = 0;
    ``collisions``, ``injected`` [energy], ``hits``: totals since t = 0, and ``window`` the
    same over the sampling window; ``trajectory_bytes`` the length of the trajectory dump
    at ``time``.
    """

    sampler: SceneSampler | None
    flights: FlightTracker
    time: float
    ke0: float
    collisions: float = 0.0
    injected: float = 0.0
    hits: float = 0.0
    window: dict = field(default_factory=lambda: dict.fromkeys(WINDOW_KEYS, 0.0))
    max_overlap: float = 0.0
    atoms_lost: int = 0
    ke_window_start: float = float("nan")
    wall_time: float = 0.0
    atom_steps: float = 0.0
    loop_time: float = 0.0
    trajectory_bytes: int = 0

    def plain(self, restart_sha256: str) -> dict:
        """The state as plain data (:mod:`granlmp.checkpoint`) with the restart file's SHA-256."""
        return {"version": CHECKPOINT_VERSION, **{k: float(getattr(self, k)) for k in _FLOATS},
                "atoms_lost": int(self.atoms_lost), "trajectory_bytes": int(self.trajectory_bytes),
                "window": {k: float(self.window[k]) for k in WINDOW_KEYS},
                "sampler": self.sampler.state(), "flights": self.flights.state(),
                "restart_sha256": restart_sha256}

    @classmethod
    def from_plain(cls, ck: dict, scene: Scene) -> "RunState":
        """The state of :meth:`plain`, checked against the scene; StateError (one line naming the key)."""
        read_state(ck, "checkpoint", CHECKPOINT_VERSION, {
            **dict.fromkeys(_FLOATS, float), "atoms_lost": int, "trajectory_bytes": int, "window": dict,
            "sampler": dict, "flights": dict, "restart_sha256": str})
        read_fields(ck["window"], "checkpoint window", dict.fromkeys(WINDOW_KEYS, float))
        _check_floats(ck, _FLOATS, "checkpoint state")
        _check_floats(ck["window"], WINDOW_KEYS, "checkpoint state: window")
        interval, t = scene.run.sample_interval, float(ck["time"])
        k = round(t / interval)
        if not (0 < k <= round(scene.total_time / interval) and abs(k * interval - t) <= 1e-9 * max(1.0, t)):
            raise StateError(f"checkpoint state: key 'time' is {t!r}, not a sample time of the scene")
        if ck["trajectory_bytes"] < 0:
            raise StateError("checkpoint state: key 'trajectory_bytes' is negative")
        flights = FlightTracker.from_state(ck["flights"])
        if flights.n != scene.system.n_particles:
            raise StateError(f"checkpoint state: key 'flights' tracks {flights.n} disks, the scene has "
                             f"{scene.system.n_particles}")
        return cls(sampler=SceneSampler.from_state(ck["sampler"]), flights=flights,
                   **{k: float(ck[k]) for k in _FLOATS}, atoms_lost=ck["atoms_lost"],
                   window={k: float(ck["window"][k]) for k in WINDOW_KEYS},
                   trajectory_bytes=ck["trajectory_bytes"])


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_checkpoint(out: Path, scene: Scene) -> tuple[RunState, str]:
    """The state of ``out/checkpoint.npz`` and the SHA-256 it records of the restart file.

    Raises
    ------
    RunError
        One line: no checkpoint, or one that is not data of this engine, version and scene
        (:func:`granlmp.checkpoint.read_checkpoint`), or a state this version cannot read.
    """
    ck_file = RunDir(out).checkpoint_file
    if not ck_file.exists():
        older = " (checkpoint.pkl of an older version is not read)" if (out / "checkpoint.pkl").exists() else ""
        raise RunError(f"cannot resume from {out}: no {ck_file.name}{older}; run without --resume")
    try:
        ck = read_checkpoint(ck_file, engine=ENGINE_NAME, version=CHECKPOINT_VERSION,
                             scene_sha256=scene_digest(scene), max_bytes=checkpoint_bound(scene))
        return RunState.from_plain(ck, scene), ck["restart_sha256"]
    except (CheckpointError, StateError) as err:
        raise RunError(f"cannot resume from {out}: {err}") from None


def verified_restart(out: Path, sha256: str) -> Path:
    """The restart file whose SHA-256 is ``sha256``: ``lammps.restart``, or ``lammps.restart.tmp``
    when a run stopped between writing checkpoint.npz and renaming that file into place.

    LAMMPS reads a restart file unchecked (a flipped bit can crash it without a message), so
    a file that does not match is never given to it.

    Raises
    ------
    RunError
        One line: neither file matches.
    """
    for name in (RESTART_NAME, RESTART_TMP):
        path = out / name
        if path.is_file() and file_sha256(path) == sha256:
            return path
    if not (out / RESTART_NAME).exists():
        raise RunError(f"cannot resume from {out}: {RESTART_NAME} is missing; run without --resume")
    raise RunError(f"cannot resume from {out}: {RESTART_NAME} does not match the SHA-256 that checkpoint.npz "
                   "records (damaged, or written at another point of the run) and is not given to LAMMPS; "
                   "run without --resume")


def prepare_resume(out: Path, scene: Scene) -> None:
    """Before the ranks start: check the checkpoint and the restart file, finish an interrupted
    rename of the restart file, move a run's dump of the older name (``lammps.lammpstrj``) to
    :data:`TRAJECTORY_NAME`, which the resumed run appends to, and cut it back to its length at the
    checkpoint.

    Raises
    ------
    RunError
        As :func:`load_checkpoint` and :func:`verified_restart`.
    """
    state, sha256 = load_checkpoint(out, scene)
    restart = verified_restart(out, sha256)
    if restart.name != RESTART_NAME:
        os.replace(restart, out / RESTART_NAME)
    trajectory, old = out / TRAJECTORY_NAME, out / OLD_TRAJECTORY_NAME
    if old.is_file() and not trajectory.exists():  # a run begun before the rename: one file, appended to
        os.replace(old, trajectory)
    if trajectory.exists() and trajectory.stat().st_size > state.trajectory_bytes:
        with open(trajectory, "r+b") as fh:
            fh.truncate(state.trajectory_bytes)


