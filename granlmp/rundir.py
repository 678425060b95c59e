"""The run directory contract (see README, "Run directory"), shared by both engines.

Files are written atomically (a temporary file renamed into place), and
``summary.json`` is written last, so a directory whose summary says
``"status": "complete"`` is complete; an interrupted run says
``"interrupted"`` and keeps what it measured.  Undefined values (an empty bin)
are written as empty CSV cells and JSON ``null``, never as NaN.

The directory is also a store that one run owns at a time (README, "Run
directory"): ``granlmp run`` takes :meth:`RunDir.lock` (``run.lock``, created
with O_CREAT | O_EXCL, holding pid, host and start time) before it writes
anything, writes ``manifest.json`` (engine, sha256 of the resolved scene, granlmp
version, creation time) when the run starts, and lets :meth:`RunDir.claim` decide
whether the directory may take the run.  The engines themselves know nothing of
either: the command line takes them around the engine call.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import socket
import sys
import time
from fnmatch import fnmatch
from pathlib import Path

import numpy as np

from granlmp.errors import RunDirRefused
from granlmp.checkpoint import scene_digest
from granlmp.paths import (MAX_NESTING, _TEMPORARY, PathError, _atomic_write, check_output_path,  # noqa: F401
                           file_sha256, nesting_depth, parse_float, read_regular_text, write_text)
from granlmp.scene import Scene, load_scene

PROFILE_COLUMNS = ("x", "area_fraction", "density_ratio", "temperature", "temperature_x",
                   "temperature_y", "temperature_plus", "temperature_minus", "mean_speed",
                   "mean_free_path")
TIMESERIES_COLUMNS = ("time", "temperature", "kinetic_energy", "collisions",
                      "energy_injected", "energy_dissipated")
SUMMARY_KEYS = ("engine", "engine_version", "seed", "status", "wall_time_s", "simulated_time",
                "sampling_time", "n_particles", "collisions_sampled", "wall_hits_sampled",
                "energy_injected", "energy_dissipated", "pressure_far_wall", "pressure_side_walls")
MANIFEST_NAME = "manifest.json"
LOCK_NAME = "run.lock"
#: The lock's heartbeat: its holder refreshes the lock's mtime every HEARTBEAT_SECONDS [s]
#: (:meth:`RunLock.beat`); a lock of another host not refreshed for HEARTBEAT_STALE_AFTER of
#: its holder's intervals is stale (the hosts' clocks must agree to well within that).
HEARTBEAT_SECONDS, HEARTBEAT_STALE_AFTER = 5.0, 10
#: Environment variable of a run started on a cluster worker: the worker's pid; the run stops
#: (interrupted, resumable) when that process is gone.
STOP_WITH_PARENT = "GRANLMP_STOP_WITH_PARENT"
#: Names of the files granlmp writes into a run directory (fnmatch patterns): the
#: contract's files, the engines' checkpoints, the LAMMPS engine's own files
#: (``lammps.*``: log, restart, event dumps, stress and virial, trajectory;
#: ``initial.data``, ``lammps_command.txt``, ``.stop``) and temporaries.  Anything
#: else in a directory is not ours, and ``granlmp run`` never writes beside it.
OWN_FILES = ("scene.toml", "summary.json", "profiles.csv", "timeseries.csv", "velocity_hist.npz",
             "trajectory.lammpstrj", MANIFEST_NAME, LOCK_NAME, "checkpoint.*", "lammps.*",
             "lammps_command.txt", "initial.data", ".stop", ".*.tmp", "profiles.png")
#: A CSV, or a JSON file, of the run directory larger than this is refused before it is read [bytes].
MAX_CSV_BYTES, MAX_JSON_BYTES = 1 << 30, 64 << 20


def _clean(value):
    """JSON-safe: NaN and inf become null, numpy scalars become Python numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def write_json(path, data) -> None:
    """JSON file written atomically, NaN and inf as null (every JSON output of the project)."""
    write_text(path, json.dumps(_clean(data), indent=2) + "\n")


def _cell(value) -> str:
    value = float(value)
    return repr(value) if math.isfinite(value) else ""


def _count_cell(value) -> str:
    """A count as an integer cell; empty when it was not tracked (NaN)."""
    value = float(value)
    return str(int(round(value))) if math.isfinite(value) else ""


class RunDir:
    """One run's directory.

    Parameters
    ----------
    path : str or Path
    """

    def __init__(self, path):
        self.path = Path(path)

    scene_file = property(lambda self: self.path / "scene.toml")
    summary_file = property(lambda self: self.path / "summary.json")
    profiles_file = property(lambda self: self.path / "profiles.csv")
    timeseries_file = property(lambda self: self.path / "timeseries.csv")
    histograms_file = property(lambda self: self.path / "velocity_hist.npz")
    #: the engine's checkpoint, data only (:mod:`granlmp.checkpoint`)
    checkpoint_file = property(lambda self: self.path / "checkpoint.npz")
    trajectory_file = property(lambda self: self.path / "trajectory.lammpstrj")
    manifest_file = property(lambda self: self.path / MANIFEST_NAME)
    lock_file = property(lambda self: self.path / LOCK_NAME)

    def create(self) -> "RunDir":
        self.path.mkdir(parents=True, exist_ok=True)
        return self

    def write_scene(self, scene: Scene) -> None:
        _atomic_write(self.scene_file, scene.to_toml())

    def read_scene(self) -> Scene:
        return load_scene(self.scene_file)

    def write_summary(self, summary: dict, steady_state: dict | None = None) -> None:
        """summary.json, with the engine's steady-state verdict of the sampling window
        (the keys of :func:`granlmp.analysis.stats.steady.steady_state_fields`) merged in."""
        missing = [k for k in SUMMARY_KEYS if k not in summary]
        if missing:
            raise ValueError(f"summary lacks keys {missing}")
        write_json(self.summary_file, dict(summary, **(steady_state or {})))

    def read_summary(self) -> dict:
        """summary.json; :class:`PathError` when it is not a JSON object."""
        return _read_json_object(self.summary_file)

    def summary_status(self) -> str | None:
        """The summary's ``status`` ('complete', 'interrupted'), or None when there is no
        readable summary."""
        try:
            return self.read_summary().get("status")
        except (OSError, PathError):
            return None

    # ----- the store: manifest, lock, claim ---------------------------------------
    def read_manifest(self) -> dict | None:
        """manifest.json, or None when there is none; :class:`PathError` when unreadable."""
        if not self.manifest_file.exists():
            return None
        manifest = _read_json_object(self.manifest_file)
        for key, kind in (("engine", str), ("scene_sha256", str)):
            if not isinstance(manifest.get(key), kind):
                raise PathError(f"{self.manifest_file}: no {key}; not a granlmp manifest")
        return manifest

    def lock(self, heartbeat: float | None = None) -> "RunLock":
        """``run.lock``, as a context manager: ``with rd.lock(): ...`` (see :class:`RunLock`)."""
        return RunLock(self.lock_file, heartbeat)

    def live_lock(self) -> dict | None:
        """The holder of ``run.lock`` when a live process on this host (or any process on
        another host, which cannot be checked) holds it, else None."""
        if not self.lock_file.exists():
            return None
        holder = _read_lock(self.lock_file)
        return None if holder is not None and _stale_reason(holder, self.lock_file) else (holder or {})

    def entries(self) -> list[os.DirEntry]:
        """What the directory holds, but for its lock and the lock's temporaries."""
        with os.scandir(self.path) as it:
            return sorted((e for e in it if e.name != LOCK_NAME and not e.name.startswith(f".{LOCK_NAME}.")),
                          key=lambda e: e.name)

    def foreign(self) -> list[str]:
        """Entries granlmp did not write: any name outside :data:`OWN_FILES`, any directory
        or symbolic link (granlmp writes regular files only)."""
        return [e.name + ("/" if e.is_dir(follow_symlinks=False) else "") for e in self.entries()
                if not e.is_file(follow_symlinks=False) or not any(fnmatch(e.name, p) for p in OWN_FILES)]

    def clear(self) -> list[str]:
        """Remove what the run here wrote: the files its manifest lists (``files``) with the same
        SHA-256 (for a run killed before its end, which listed none: the files of granlmp's names
        written since it started), the temporaries of its processes (``.NAME.PID.tmp``, ``pids``)
        and the manifest; returns their names.  Anything else (a file the manifest does not list, or one edited since)
        is kept and refused in one line (:class:`RunDirRefused`) before anything is removed."""
        manifest = self.read_manifest() or {}
        listed, pids = manifest.get("files") or {}, {str(p) for p in manifest.get("pids") or []}
        # a run killed before its end listed no files: what it wrote carries granlmp's names and
        # was written after it started (a file of the user's from before is kept)
        since = manifest.get("started_epoch") if "files" not in manifest else None
        since = since if isinstance(since, (int, float)) and not isinstance(since, bool) else None
        remove, kept = [], []
        for e in self.entries():
            temporary = _TEMPORARY.fullmatch(e.name)
            if not e.is_file(follow_symlinks=False):
                kept.append(e.name + "/" * e.is_dir(follow_symlinks=False))
            elif e.name in listed and file_sha256(e.path) != listed[e.name]:
                raise RunDirRefused(f"{e.path}: edited since the run wrote it (its sha256 is not the one of "
                                    "manifest.json); nothing removed: move it away, or empty the directory yourself")
            elif e.name in listed or (temporary and temporary.group(1) in pids) or (manifest and e.name == MANIFEST_NAME):
                remove.append(e.name)
            elif since is not None and any(fnmatch(e.name, p) for p in OWN_FILES) and \
                    e.stat(follow_symlinks=False).st_mtime >= since:
                remove.append(e.name)  # an unfinished run's own output: granlmp's name, written since it started
            else:
                kept.append(e.name)
        if kept:
            shown = ", ".join(kept[:3]) + (f" and {len(kept) - 3} more" if len(kept) > 3 else "")
            raise RunDirRefused(f"{self.path}: holds {shown}, which its manifest.json does not list as written by "
                                "the run (a run killed before its end lists none); nothing removed: resume it, or "
                                "empty the directory yourself")
        for name in sorted(remove, key=lambda n: n == MANIFEST_NAME):  # the manifest last
            (self.path / name).unlink(missing_ok=True)
        return remove

    def remove_temporaries(self, pid: int | None = None) -> None:
        """Remove the ``.NAME.PID.tmp`` files that a failed write of process ``pid`` (default this
        one) left (a full disk, an error); never another's."""
        for e in self.entries():
            temporary = _TEMPORARY.fullmatch(e.name)
            if temporary and temporary.group(1) == str(os.getpid() if pid is None else pid):
                Path(e.path).unlink(missing_ok=True)

    def claim(self, scene: Scene, engine: str, overwrite: bool = False) -> str:
        """May this directory take a fresh run of ``scene`` on ``engine``?  Call it holding the lock.

        Returns 'new' (empty, or granlmp's files removed with ``overwrite``) or 'complete'
        (it holds this very run, complete: nothing to do).  Raises :class:`RunDirRefused`
        (one line) when it holds files granlmp did not write (``overwrite`` or not: those
        are never removed), or without ``overwrite`` when it holds another run (another
        engine or scene hash, or files without a manifest) or an unfinished run of this
        scene (continue it with ``--resume``).
        """
        if not self.entries():
            return "new"
        foreign = self.foreign()
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise RunDirRefused(f"{self.path}: holds files granlmp did not write ({shown}); choose another "
                                "--out, or empty it yourself (--overwrite removes only granlmp's own files)")
        try:
            manifest, held = self.read_manifest(), "run files without a manifest.json (an engine's run_scene called directly, not granlmp.run)"
        except PathError:
            manifest, held = None, "an unreadable manifest.json"
        digest = scene_digest(scene)
        if manifest is not None and (manifest["engine"], manifest["scene_sha256"]) == (engine, digest):
            if not overwrite and self.summary_status() == "complete":
                return "complete"
            if not overwrite:
                raise RunDirRefused(f"{self.path}: holds an unfinished run of this scene on {engine}; continue "
                                    f"it with granlmp run --resume --out {self.path}, or start it again with "
                                    "--overwrite")
        elif not overwrite:
            if manifest is not None and manifest["engine"] != engine:
                held = f"a run on engine {manifest['engine']!r}, not {engine!r}"
            elif manifest is not None:
                held = f"a run of another scene (sha256 {manifest['scene_sha256'][:12]}, this one {digest[:12]})"
            raise RunDirRefused(f"{self.path}: holds {held}; choose another --out, or give --overwrite to "
                                "replace it")
        self.clear()
        return "new"

    def write_profiles(self, columns: dict[str, np.ndarray]) -> None:
        """profiles.csv: the contract columns, each followed by ``_err``, then any extra columns."""
        order = []
        for name in PROFILE_COLUMNS:
            order.append(name)
            if name != "x":
                order.append(f"{name}_err")
        order += [k for k in columns if k not in order]
        for name in order:
            if name not in columns:
                raise ValueError(f"profile column {name!r} missing")
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(order)
        n = len(columns["x"])
        for i in range(n):
            writer.writerow([_cell(columns[k][i]) for k in order])
        _atomic_write(self.profiles_file, buf.getvalue())

    def read_profiles(self) -> dict[str, np.ndarray]:
        return read_csv_columns(self.profiles_file)

    def write_histograms(self, arrays: dict[str, np.ndarray]) -> None:
        buf = io.BytesIO()
        np.savez(buf, **{k: np.nan_to_num(np.asarray(v, dtype=float)) for k, v in arrays.items()})
        _atomic_write(self.histograms_file, buf.getvalue())

    def read_timeseries(self) -> dict[str, np.ndarray]:
        return read_csv_columns(self.timeseries_file)


def read_csv_columns(path) -> dict[str, np.ndarray]:
    """A numeric CSV as columns; empty cells are NaN.

    Raises :class:`PathError` (one line naming the file) for anything else: not a
    regular file, larger than :data:`MAX_CSV_BYTES`, empty, not text, a row with
    another number of cells than the header or a last line cut short (truncated), a
    cell that is not a number.  A header alone gives empty columns.  Kept over pandas.read_csv,
    which gives the same numbers but pads a short row with NaN and renames a repeated column,
    silently (tests/test_files_27.py).
    """
    path = Path(path)
    return _parse_csv(path, _read_text(path, MAX_CSV_BYTES))


def _parse_csv(path: Path, text: str) -> dict[str, np.ndarray]:
    if not text:
        raise PathError(f"{path}: empty; expected a CSV header and numeric rows")
    if "\x00" in text:
        raise PathError(f"{path}: not text (binary); expected a numeric CSV")
    if not text.endswith("\n"):
        raise PathError(f"{path}: truncated (the last line has no end)")
    rows = list(csv.reader(io.StringIO(text, newline="")))
    header, body = rows[0], rows[1:]
    if not header or any(not name for name in header) or len(set(header)) != len(header):
        raise PathError(f"{path}: line 1 is not a header of distinct column names")
    columns: list[list[float]] = [[] for _ in header]
    for i, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise PathError(f"{path}: line {i} has {len(row)} cells, the header {len(header)} (truncated?)")
        for j, cell in enumerate(row):
            try:
                columns[j].append(parse_float(cell) if cell != "" else math.nan)
            except ValueError:
                raise PathError(f"{path}: line {i}, column {header[j]!r}: {cell[:40]!r} is not a number") from None
    return {name: np.array(col, dtype=float) for name, col in zip(header, columns)}


def _read_text(path: Path, limit: int) -> str:
    """A regular file's text; :class:`PathError` naming the file for anything else."""
    try:
        return read_regular_text(path, limit)
    except OSError as err:
        raise PathError(f"{path}: {err.strerror}") from None
    except ValueError as err:
        raise PathError(f"{path}: {err}") from None


def _read_json_object(path: Path) -> dict:
    text = _read_text(path, MAX_JSON_BYTES)
    depth = nesting_depth(text, "json")
    if depth > MAX_NESTING:
        raise PathError(f"{path}: nested {depth} deep; allowed <= {MAX_NESTING} (not a file granlmp wrote)")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise PathError(f"{path}: not JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(data, dict):
        raise PathError(f"{path}: not a JSON object")
    return data


def now_text() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


# ----------------------------------------------------------------------------- the lock
def _read_lock(path: Path) -> dict | None:
    """The lock's holder (pid, host, started), or None when the file is unreadable."""
    try:
        holder = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return holder if isinstance(holder, dict) else None


def _process_start(pid: int) -> tuple[float, str] | None:
    """(start time [s since the epoch], state letter) of a process, from /proc (Linux); else None."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime "))
        return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK"), fields[0]
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def _heartbeat_age(holder: dict, path: Path) -> tuple[float, float] | None:
    """(seconds since the last heartbeat of ``holder``'s lock at ``path``, seconds after which
    it is stale), or None when the holder promised no heartbeat (``heartbeat_s``)."""
    interval = holder.get("heartbeat_s")
    if not isinstance(interval, (int, float)) or not interval > 0:
        return None
    try:
        return time.time() - path.stat().st_mtime, HEARTBEAT_STALE_AFTER * interval
    except OSError:
        return None


def _stale_reason(holder: dict, path: Path) -> str | None:
    """Why the lock of ``holder`` at ``path`` is stale (its process is gone), or None when it may be live.

    A holder on this host is checked by its pid: it does not exist, is a zombie, or belongs
    to a process started after the lock was taken (the pid was reused).  A holder on another
    host is stale when its heartbeat stopped (:data:`HEARTBEAT_STALE_AFTER` intervals)."""
    pid = holder.get("pid")
    if holder.get("host") != socket.gethostname():
        age = _heartbeat_age(holder, path)
        return (f"no heartbeat from {holder.get('host')!r} for {age[0]:.0f} s, stale after {age[1]:.0f} s"
                if age is not None and age[0] > age[1] else None)
    if not isinstance(pid, int) or pid <= 0:
        return None
    if pid == os.getpid():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return f"pid {pid} is not running"
    except PermissionError:
        pass
    info = _process_start(pid)
    if info is not None:
        started, state = info
        if state in ("Z", "X"):
            return f"pid {pid} has exited"
        if isinstance(holder.get("started_epoch"), (int, float)) and started > holder["started_epoch"] + 2.0:
            return f"pid {pid} is now another process"
    return None


class RunLock:
    """``run.lock`` of a run directory: one writer at a time.

    Created with O_CREAT | O_EXCL and holding JSON (pid, host, start time, command
    line and, with ``heartbeat`` [s], ``heartbeat_s``: the holder then calls :meth:`beat`
    that often).  A lock whose process is gone (:func:`_stale_reason`) is taken over, and
    :attr:`note` says so; any other held lock raises :class:`RunDirRefused`.  Released
    (removed, if it is still this process's) on exit of the ``with`` block, whatever
    ended it.  Kept over filelock, whose lock names no holder and knows no heartbeat: this one
    refuses naming the holder (pid, host, command) and tells a dead or another host's silent
    holder from a live one (:func:`_stale_reason`).
    """

    def __init__(self, path, heartbeat: float | None = None):
        self.path = Path(path)
        self.heartbeat = heartbeat
        self.note: str | None = None
        self.info: dict | None = None

    def acquire(self) -> "RunLock":
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": now_text(),
                "started_epoch": time.time(), "command": " ".join(sys.argv)[:500]}
        if self.heartbeat:
            info["heartbeat_s"] = self.heartbeat
        for _ in range(5):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
            except FileExistsError:
                holder = _read_lock(self.path)
                reason = _stale_reason(holder, self.path) if holder is not None else None
                if reason is None:
                    raise RunDirRefused(self._held_text(holder)) from None
                if self._take_over(holder):
                    self.note = (f"took over the stale lock {self.path} of pid {holder.get('pid')} "
                                 f"(started {holder.get('started', '?')}: {reason})")
                continue
            try:
                with open(fd, "w") as fh:
                    fh.write(json.dumps(info) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
            except BaseException:
                self.path.unlink(missing_ok=True)
                raise
            self.info = info
            return self
        raise RunDirRefused(f"{self.path}: could not take the lock (others kept taking it)")

    def _held_text(self, holder: dict | None) -> str:
        if holder is None:
            return (f"{self.path.parent}: locked ({self.path} is unreadable); if no run is writing this "
                    f"directory, remove {self.path}")
        here, age = holder.get("host") == socket.gethostname(), _heartbeat_age(holder, self.path)
        return (f"{self.path.parent}: in use by granlmp pid {holder.get('pid')} on "
                f"{'this host' if here else repr(holder.get('host'))} since {holder.get('started', '?')}; "
                f"wait for it, or choose another --out" + ("" if here else
                f" (if no run is going there, remove {self.path})" if age is None else
                f" (its heartbeat is {age[0]:.0f} s old; stale after {age[1]:.0f} s)"))

    def _take_over(self, holder: dict) -> bool:
        """Move the stale lock aside and check it was that one (not a lock a faster
        process has just taken over); put back what is not."""
        aside = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return False
        if _read_lock(aside) == holder:
            aside.unlink()
            return True
        try:
            os.link(aside, self.path)
        except OSError:
            pass
        aside.unlink()
        return False

    def beat(self) -> bool:
        """The heartbeat: refresh the lock file's mtime; False when the lock is no longer this
        process's (released, or taken over as stale); OSError when the file system fails."""
        if self.info is None or _read_lock(self.path) != self.info:
            return False
        os.utime(self.path)
        return True

    def release(self) -> None:
        if self.info is not None and _read_lock(self.path) == self.info:
            self.path.unlink(missing_ok=True)
        self.info = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


class TimeseriesWriter:
    """Appends rows to ``timeseries.csv`` as the run goes, flushed per row, never through a link.

    On resume (``resume_after``: the time of the checkpoint's last stop) the rows up to that
    time are kept (a last row cut short is dropped), written to a temporary file renamed into
    place, then appended to: a failed resume loses no row.  The kept rows must be the contract's
    (else :class:`PathError`) and, given ``expected_times``, have exactly those times (else
    :class:`RunDirRefused`): never a series with a gap.
    """

    def __init__(self, path, resume_after: float | None = None, expected_times=None):
        self.path = check_output_path(path)
        expected = None if expected_times is None else [float(t) for t in expected_times]
        if resume_after is not None and (os.path.lexists(self.path) or expected):
            _atomic_write(self.path, _kept_rows(self.path, resume_after, expected))
            self._fh = _open_new(self.path, append=True)
        else:
            self._fh = _open_new(self.path, append=False)
            self._fh.write(",".join(TIMESERIES_COLUMNS) + "\n")
        self._writer = csv.writer(self._fh, lineterminator="\n")

    def write(self, time, temperature, kinetic_energy, collisions, energy_injected, energy_dissipated):
        self._writer.writerow([repr(float(time)), repr(float(temperature)), repr(float(kinetic_energy)),
                               _count_cell(collisions), repr(float(energy_injected)),
                               repr(float(energy_dissipated))])
        self._fh.flush()

    def close(self):
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _open_new(path: Path, append: bool):
    """``path`` opened to write (appending, or emptied), never through a symbolic link (O_NOFOLLOW)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW | (os.O_APPEND if append else os.O_TRUNC)
    return open(os.open(check_output_path(path), flags, 0o666), "a", newline="")


def _kept_rows(path: Path, resume_after: float, expected: list | None) -> str:
    """timeseries.csv's header and rows up to ``resume_after`` (see :class:`TimeseriesWriter`)."""
    text = _read_text(path, MAX_CSV_BYTES) if os.path.lexists(path) else ""
    text = text[:text.rfind("\n") + 1]  # a last row cut short (an append that failed): dropped
    columns = _parse_csv(path, text)
    if tuple(columns) != TIMESERIES_COLUMNS:
        raise PathError(f"{path}: line 1 is not the header {','.join(TIMESERIES_COLUMNS)}")
    t = columns["time"]
    k = int(np.sum(t <= resume_after + 1e-12))
    if not (np.all(t[:k] <= resume_after + 1e-12) and np.all(np.diff(t[:k]) > 0)):
        raise PathError(f"{path}: times out of order before t = {resume_after!r}; allowed increasing")
    if expected is not None and t[:k].tolist() != expected:
        gap = next((i for i, (a, b) in enumerate(zip(t[:k].tolist(), expected)) if a != b), min(k, len(expected)))
        raise RunDirRefused(f"{path}: {k} rows up to t = {resume_after!r} (the checkpoint's last stop), expected "
                            f"{len(expected)}, the first missing or extra at row {gap + 1} (cut by a failed "
                            "write?); cannot resume (start again with --overwrite)")
    return "".join(text.splitlines(keepends=True)[:k + 1])
