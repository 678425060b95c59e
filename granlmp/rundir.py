"""The run directory contract (see README, "Run directory"), shared by both engines.

Files are written atomically (a temporary file renamed into place), and
``summary.json`` is written last, so a directory whose summary says
``"status": "complete"`` is complete; an interrupted run says
``"interrupted"`` and keeps what it measured.  Undefined values (an empty bin)
are written as empty CSV cells and JSON ``null``, never as NaN.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from granlmp.scene import Scene, load_scene

PROFILE_COLUMNS = ("x", "area_fraction", "density_ratio", "temperature", "temperature_x",
                   "temperature_y", "temperature_plus", "temperature_minus", "mean_speed",
                   "mean_free_path")
TIMESERIES_COLUMNS = ("time", "temperature", "kinetic_energy", "collisions",
                      "energy_injected", "energy_dissipated")
SUMMARY_KEYS = ("engine", "engine_version", "seed", "status", "wall_time_s", "simulated_time",
                "sampling_time", "n_particles", "collisions_sampled", "wall_hits_sampled",
                "energy_injected", "energy_dissipated", "pressure_far_wall", "pressure_side_walls")


class RunStopped(RuntimeError):
    """A run that cannot go on (an engine's stop: watchdog, LAMMPS error, lost atoms,
    unreadable checkpoint); ``str(err)`` is one line naming the cause.  Each engine
    raises its own subclass; the command line exits 3 on any of them."""


def _atomic_write(path: Path, data: bytes | str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(tmp, mode) as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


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
    _atomic_write(Path(path), json.dumps(_clean(data), indent=2) + "\n")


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

    def create(self) -> "RunDir":
        self.path.mkdir(parents=True, exist_ok=True)
        return self

    def write_scene(self, scene: Scene) -> None:
        _atomic_write(self.scene_file, scene.to_toml())

    def read_scene(self) -> Scene:
        return load_scene(self.scene_file)

    def write_summary(self, summary: dict, steady_state: dict | None = None) -> None:
        """summary.json, with the engine's steady-state verdict of the sampling window
        (the keys of :func:`analysis.steady.steady_state_fields`) merged in."""
        missing = [k for k in SUMMARY_KEYS if k not in summary]
        if missing:
            raise ValueError(f"summary lacks keys {missing}")
        write_json(self.summary_file, dict(summary, **(steady_state or {})))

    def read_summary(self) -> dict:
        return json.loads(self.summary_file.read_text())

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
    """A numeric CSV as columns; empty cells are NaN."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    out = {}
    for j, name in enumerate(header):
        out[name] = np.array([float(r[j]) if r[j] != "" else np.nan for r in body])
    return out


class TimeseriesWriter:
    """Appends rows to ``timeseries.csv`` as the run goes, flushed per row.

    On resume, rows later than the checkpoint's time are dropped first, so a
    resumed run writes each time once.
    """

    def __init__(self, path, resume_after: float | None = None):
        self.path = Path(path)
        if resume_after is not None and self.path.exists():
            kept = []
            with open(self.path, newline="") as fh:
                for i, row in enumerate(csv.reader(fh)):
                    if i == 0 or float(row[0]) <= resume_after + 1e-12:
                        kept.append(row)
            with open(self.path, "w", newline="") as fh:
                csv.writer(fh, lineterminator="\n").writerows(kept)
            self._fh = open(self.path, "a", newline="")
        else:
            self._fh = open(self.path, "w", newline="")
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
