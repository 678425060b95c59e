"""Scenes: one frozen, validated description of one experiment.

A scene file is TOML.  Every engine and the analysis read only the :class:`Scene`.
Reduced units: d = m = k_B = 1, wall temperature 1 by default; T = <v^2>/2.

Example
-------
>>> from granlmp.scene import scene_from_dict
>>> s = scene_from_dict({"name": "tiny", "system": {"n_particles": 10,
...     "length": 10.0, "width": 10.0, "restitution": 0.9}})
>>> round(s.area_fraction, 4)
0.0785
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from granlmp.errors import InputError
from granlmp.lattice import lattice_capacity
from granlmp.paths import MAX_NESTING, nesting_depth, parse_float, read_regular_text, scene_path

#: Close-packing density of disks of diameter 1, rho_c = 2 / (sqrt(3) d^2).
RHO_CLOSE = 2.0 / math.sqrt(3.0)
#: Area fraction of the hexagonal close packing, pi / (2 sqrt(3)).
AREA_FRACTION_CLOSE = math.pi / (2.0 * math.sqrt(3.0))
#: Random sequential insertion jams at area fraction 0.547 (Hinrichsen, Feder
#: & Jossang, J. Stat. Phys. 44, 793 (1986)); insertion slows long before, so
#: a random start is offered only up to this area fraction.
RANDOM_START_MAX_AREA_FRACTION = 0.45

#: A scene's name: ASCII letters, digits and ``._-+``, 1-64 characters, starting with a
#: letter or a digit.  The name enters file headers (the LAMMPS data file) and run
#: directory names, so nothing that could end a line or a path, or read as an option.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,63}")
#: A scene file larger than this is refused before it is read [bytes].
MAX_SCENE_BYTES = 1 << 20

#: Share of :func:`machine_memory` that one run may plan for (validation refuses more).
MEMORY_SHARE = 0.5
#: What a run allocates [bytes] per disk (measured: LAMMPS 2.9 kB at N = 1e5 and 2e5, atoms,
#: ghosts, neighbour lists, event-dump buffers; the reference engine 0.43 kB); per d^2 of box
#: (the lattice start builds every site, measured 65; LAMMPS's neighbour bins 18; the
#: reference cell list 8 per cell of >= 1 d, held twice); per time-series row (the reference
#: stop schedule ~300, timeseries.csv read back as text); per profile bin and block (~20 sums
#: and their stacked copy), per bin (profiles.csv, ~40 columns as text, written and read
#: back), and per velocity-histogram bin, slab and block.
BYTES_PER_DISK, BYTES_PER_AREA, BYTES_PER_ROW = 4096, 80, 1024
BYTES_PER_BIN_BLOCK, BYTES_PER_BIN, BYTES_PER_HISTOGRAM_BIN = 512, 4096, 32

HEATED_WALL_KINDS = ("thermal", "specular", "maxwell")
FAR_WALL_KINDS = ("elastic", "thermal")
NORMAL_MODELS = ("hooke", "hertz")
PLACEMENTS = ("auto", "random", "lattice")


class SceneError(InputError):
    """A scene that cannot be run, with the file, the key and the allowed range; ``str(err)`` is the one line the CLI prints."""

    def __init__(self, key: str, message: str, source: str | None = None):
        self.key, self.message, self.source = key, message, source
        super().__init__(self._line())

    def _line(self) -> str:
        where = f"{self.source}: " if self.source else ""
        return f"{where}{self.key}: {self.message}"

    def with_source(self, source: str) -> "SceneError":
        return SceneError(self.key, self.message, source)


def _spec(default: Any = dataclasses.MISSING, *, lo=None, hi=None, lo_open=False,
          hi_open=False, choices=None, doc: str = "") -> Any:
    """A dataclass field carrying its validation range in its metadata."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
            "choices": choices, "doc": doc}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class SystemConfig:
    """Geometry and material: N disks in [0, length] x [0, width]."""

    n_particles: int = _spec(lo=1, doc="N, number of disks")
    length: float = _spec(lo=0.0, lo_open=True, doc="L, extent in x [d]; heated wall at x = 0")
    width: float = _spec(lo=0.0, lo_open=True, doc="W, extent in y [d]")
    restitution: float = _spec(lo=0.0, hi=1.0, doc="r, normal coefficient of restitution")
    initial_temperature: float = _spec(1.0, lo=0.0, lo_open=True, doc="variance of each Gaussian velocity component at t = 0 [energy]; > 0: disks at rest never reach the heated wall, whatever the wall")
    placement: str = _spec("auto", choices=PLACEMENTS,
                           doc="initial positions: random insertion, hexagonal lattice with random vacancies, or auto (random below area fraction 0.3)")


@dataclass(frozen=True)
class HeatedWallConfig:
    """The forcing at x = 0.

    ``thermal``: the paper's wall, re-emission with P(v_x) = (v_x/T_w) exp(-v_x^2/2T_w),
    v_y Gaussian of variance T_w.  ``specular``: no heating.  ``maxwell``: Maxwell's
    wall, re-emitted thermally with probability ``accommodation``, else reflected
    specularly (the paper's Fig. 8 compares two forcings).
    """

    kind: str = _spec("thermal", choices=HEATED_WALL_KINDS, doc="forcing at x = 0")
    temperature: float = _spec(1.0, lo=0.0, lo_open=True, doc="T_w [energy]")
    accommodation: float = _spec(0.5, lo=0.0, hi=1.0, lo_open=True,
                                 doc="maxwell only: probability of thermal re-emission")


@dataclass(frozen=True)
class FarWallConfig:
    """The wall at x = L: ``elastic`` (specular, the paper's box) or ``thermal`` (re-emission towards -x by the
    heated wall's law at ``temperature``: Fourier's law; the exact engine only).  Omitted from to_dict when default."""

    kind: str = _spec("elastic", choices=FAR_WALL_KINDS, doc="the wall at x = L")
    temperature: float = _spec(1.0, lo=0.0, lo_open=True, doc="thermal only: its temperature [energy]")


@dataclass(frozen=True)
class RunConfig:
    """Run length and sampling, in simulated time [time]."""

    seed: int = _spec(1, lo=0, hi=2**31 - 1, doc="seed of every random source of the run")
    equilibration_time: float = _spec(500.0, lo=0.0, doc="discarded time before sampling [time]")
    sampling_time: float = _spec(2000.0, lo=0.0, lo_open=True, doc="averaged time [time]")
    sample_interval: float = _spec(1.0, lo=0.0, lo_open=True, doc="time between samples [time]")
    blocks: int = _spec(20, lo=2, doc="blocks of the sampling window for error bars")


@dataclass(frozen=True)
class MeasureConfig:
    """What to record.  Only what is asked for is recorded."""

    bins: int = _spec(60, lo=1, doc="bins in x of the profiles")
    mean_free_path: bool = _spec(True, doc="record free flights")
    velocity_histograms: bool = _spec(True, doc="record P(v_x|x) and P(v_y|x)")
    histogram_positions: tuple = _spec((0.2, 0.5, 0.8), lo=0.0, hi=1.0,
                                       doc="centres of the histogram slabs, as fractions of L")
    histogram_width: float = _spec(0.05, lo=0.0, hi=1.0, lo_open=True,
                                   doc="width of each histogram slab, as a fraction of L")
    velocity_bins: int = _spec(120, lo=2, doc="bins of each velocity histogram")
    velocity_max: float = _spec(6.0, lo=0.0, lo_open=True,
                                doc="histogram range is [-velocity_max, velocity_max] sqrt(T_w)")
    trajectory_interval: float = _spec(0.0, lo=0.0, doc="time between trajectory frames; 0: no trajectory file")


@dataclass(frozen=True)
class ReferenceConfig:
    """Knobs of the event-driven engine (reference_sim)."""

    tc: float = _spec(1.0e-6, lo=0.0, doc="TC-model time: a collision within tc of a participant's previous one is elastic [time]; default 1e-6 from docs/reference_engine.md and docs/tradeoff (1e-4 shifts dense T by ~20%)")
    watchdog_events: int = _spec(2_000_000, lo=1000,
                                 doc="stop when this many consecutive events advance time by less than watchdog_window")
    watchdog_window: float = _spec(1.0e-9, lo=0.0, lo_open=True, doc="see watchdog_events [time]")


@dataclass(frozen=True)
class LammpsConfig:
    """Knobs of the soft-sphere LAMMPS engine."""

    normal_model: str = _spec("hooke", choices=NORMAL_MODELS,
                              doc="pair granular normal model; default hooke from docs/tradeoff (README: what the defaults rest on)")
    stiffness: float = _spec(1.0e5, lo=0.0, lo_open=True,
                             doc="normal stiffness k_n [energy/length^2]; default 1e5 from docs/tradeoff (1e4-1e6 agree with the reference within its noise floor; overlap ~0.005 d at 1e5)")
    steps_per_contact: float = _spec(15.0, lo=1.0,
                                     doc="time steps per binary contact at the wall temperature; sets dt; default 15 from docs/tradeoff (effective restitution within 0.4% of 1 - r; 5 steps: up to 2%)")
    skin: float = _spec(0.3, lo=0.0, lo_open=True, doc="neighbor skin [d]")


_TABLES = {
    "system": SystemConfig,
    "heated_wall": HeatedWallConfig,
    "far_wall": FarWallConfig,
    "run": RunConfig,
    "measure": MeasureConfig,
    "reference": ReferenceConfig,
    "lammps": LammpsConfig,
}
_TOP_KEYS = ("name", "description")
_OMITTED_WHEN_DEFAULT = ("far_wall",)  # tables added after scenes were hashed: left out of to_dict when default
#: What ``granlmp validate`` compares, each with its default relative tolerance (docs/validation.md).
VALIDATE_TOLERANCES = {"density_ratio": 0.01, "density_tilt": 0.03, "temperature": 0.05, "temperature_plus": 0.05,
                       "temperature_minus": 0.05, "mean_free_path": 0.03, "pressure_xx": 0.05, "pressure_far_wall": 0.05,
                       "pressure_side_walls": 0.05, "mean_pressure_xx": 0.05, "compressibility_far_wall_mid": 0.03,
                       "heated_wall_power": 0.08, "mean_temperature": 0.05, "collision_rate": 0.04}
NEEDS_MEAN_FREE_PATH = ("mean_free_path", "collision_rate")  # LAMMPS counts contacts only with measure.mean_free_path


@dataclass(frozen=True)
class Scene:
    """One experiment, completely.  Build with :func:`load_scene` or :func:`scene_from_dict`."""

    name: str
    system: SystemConfig
    description: str = ""
    heated_wall: HeatedWallConfig = field(default_factory=HeatedWallConfig)
    far_wall: FarWallConfig = field(default_factory=FarWallConfig)
    run: RunConfig = field(default_factory=RunConfig)
    measure: MeasureConfig = field(default_factory=MeasureConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    lammps: LammpsConfig = field(default_factory=LammpsConfig)
    validate: tuple = ()  # [validate]: (quantity, relative tolerance) pairs as set; no part of a run

    # ----- derived quantities -------------------------------------------------
    @property
    def area(self) -> float:
        """L W [length^2]."""
        return self.system.length * self.system.width

    @property
    def area_fraction(self) -> float:
        """N pi d^2 / (4 L W)."""
        return self.system.n_particles * math.pi / 4.0 / self.area

    @property
    def density_ratio(self) -> float:
        """Mean rho / rho_c over the full box (eq. bcnorm normalisation)."""
        return self.system.n_particles / self.area / RHO_CLOSE

    @property
    def n_samples(self) -> int:
        """Samples in the sampling window (taken at uniform times)."""
        return int(math.floor(self.run.sampling_time / self.run.sample_interval + 1e-9))

    def sample_time(self, k: int) -> float:
        """Time [time] of sample k = 1 .. n_samples: ``equilibration_time + k * sample_interval``.

        The one definition of the sample grid, used by both engines and by the
        dump reader."""
        return self.run.equilibration_time + k * self.run.sample_interval

    def sample_index(self, time: float, tolerance: float = 1e-6) -> int | None:
        """k when ``time`` [time] is sample k of the sampling window (within
        ``tolerance`` of a sample interval), else None."""
        k = (time - self.run.equilibration_time) / self.run.sample_interval
        nearest = round(k)
        if nearest < 1 or nearest > self.n_samples or abs(k - nearest) > tolerance:
            return None
        return int(nearest)

    @property
    def total_time(self) -> float:
        return self.run.equilibration_time + self.run.sampling_time

    def to_dict(self) -> dict:
        """Every key, every default filled in; [far_wall] only when not the default (older scenes' digests kept)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for table in _TABLES:
            sub = getattr(self, table)
            if table in _OMITTED_WHEN_DEFAULT and sub == _TABLES[table]():
                continue
            out[table] = {f.name: (list(v) if isinstance(v := getattr(sub, f.name), tuple) else v)
                          for f in fields(sub)}
        return out | ({"validate": dict(self.validate)} if self.validate else {})

    def to_toml(self) -> str:
        """The fully resolved scene as TOML; :func:`scene_from_toml` reads it back equal."""
        return dict_to_toml(self.to_dict())

    def replace(self, **tables) -> "Scene":
        return dataclasses.replace(self, **tables)

    def with_overrides(self, overrides: dict[str, Any], source: str = "--set") -> "Scene":
        """A new scene with dotted keys replaced, e.g. ``{"system.restitution": 0.95}``."""
        data = self.to_dict()
        _apply_overrides(data, overrides, source)
        return scene_from_dict(data, source)


def _suggest(key: str, valid) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else f" (valid keys: {', '.join(valid)})"


def _range_text(meta: dict) -> str:
    lo, hi = meta["lo"], meta["hi"]
    if meta["choices"]:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    if lo is not None and hi is not None:
        return f"allowed {'(' if meta['lo_open'] else '['}{lo}, {hi}{')' if meta['hi_open'] else ']'}"
    if lo is not None:
        return f"allowed {'> ' if meta['lo_open'] else '>= '}{lo}"
    if hi is not None:
        return f"allowed {'< ' if meta['hi_open'] else '<= '}{hi}"
    return ""


def _check_number(key: str, value, meta: dict) -> None:
    lo, hi = meta["lo"], meta["hi"]
    if not math.isfinite(value):
        raise SceneError(key, f"{value!r} is not finite; {_range_text(meta)}")
    bad = ((lo is not None and (value < lo or (meta["lo_open"] and value == lo))) or
           (hi is not None and (value > hi or (meta["hi_open"] and value == hi))))
    if bad:
        raise SceneError(key, f"{value!r} is out of range; {_range_text(meta)}")


def _coerce(key: str, value, f: dataclasses.Field):
    """Check the TOML value against the field's type and range; return the stored value."""
    meta = f.metadata
    kind = f.type if isinstance(f.type, str) else f.type.__name__
    if kind == "bool":
        if not isinstance(value, bool):
            raise SceneError(key, f"expected true or false, got {value!r}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise SceneError(key, f"expected an integer, got {value!r}; {_range_text(meta)}")
        _check_number(key, value, meta)
        return value
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(key, f"expected a number, got {value!r}; {_range_text(meta)}")
        value = float(value)
        _check_number(key, value, meta)
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise SceneError(key, f"expected a string, got {value!r}")
        if meta.get("choices") and value not in meta["choices"]:
            raise SceneError(key, f"{value!r} is not allowed; {_range_text(meta)}")
        return value
    if kind == "tuple":
        if not isinstance(value, (list, tuple)) or not value:
            raise SceneError(key, f"expected a non-empty list of numbers, got {value!r}")
        out = []
        for item in value:
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise SceneError(key, f"expected numbers, got {item!r}; each {_range_text(meta)}")
            _check_number(key, float(item), meta)
            out.append(float(item))
        return tuple(out)
    raise TypeError(f"unsupported field type {kind}")  # programming error, not user input


def _build_table(table: str, raw: Any):
    cls = _TABLES[table]
    if not isinstance(raw, dict):
        raise SceneError(table, f"expected a table [{table}], got {raw!r}")
    known = {f.name: f for f in fields(cls)}
    for key in raw:
        if key not in known:
            raise SceneError(f"{table}.{key}", f"unknown key{_suggest(key, known)}")
    kwargs = {}
    for name, f in known.items():
        if name in raw:
            kwargs[name] = _coerce(f"{table}.{name}", raw[name], f)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise SceneError(f"{table}.{name}", f"missing; it has no default ({f.metadata['doc']})")
    return cls(**kwargs)


def machine_memory() -> int:
    """Memory of this machine [bytes]: ``SC_PHYS_PAGES * SC_PAGE_SIZE``, or a lower cgroup v2
    limit (a container's); 8 GiB when neither is known."""
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        total = 8 << 30
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
    except OSError:
        limit = ""
    return min(total, int(limit)) if limit.isdigit() else total


def bytes_text(n: float) -> str:
    """A size [bytes] in words: '12.6 GB'."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def memory_plan(scene: Scene) -> dict[str, tuple[float, float, str]]:
    """What a run of ``scene`` allocates that grows with the scene, by the key that sets it:
    ``{key: (units, bytes per unit, what the units are)}``, as floats (no size overflows)."""
    s, run, meas = scene.system, scene.run, scene.measure
    rows = (run.equilibration_time + run.sampling_time) / run.sample_interval
    plan = {"system.n_particles": (float(s.n_particles), float(BYTES_PER_DISK), "disks"),
            "system.length": (s.length * s.width, float(BYTES_PER_AREA),
                              f"d^2 of box (length * width = {s.length:g} x {s.width:g})"),
            "run.sampling_time" if run.sampling_time >= run.equilibration_time else "run.equilibration_time":
                (rows, float(BYTES_PER_ROW), "time-series rows ((equilibration_time + sampling_time) / "
                 f"sample_interval, sample_interval = {run.sample_interval:g})"),
            "measure.bins": (float(meas.bins), float(run.blocks * BYTES_PER_BIN_BLOCK + BYTES_PER_BIN),
                             f"bins (with {run.blocks} blocks)")}
    if meas.velocity_histograms:
        slabs = len(meas.histogram_positions)
        plan["measure.velocity_bins"] = (float(meas.velocity_bins + 2), float(slabs * run.blocks * BYTES_PER_HISTOGRAM_BIN),
                                         f"velocity bins + 2 (in {slabs} slabs, {run.blocks} blocks)")
    return plan


def _check_memory(scene: Scene) -> None:
    """Refuse, before anything is allocated, a scene whose run would take more than
    :data:`MEMORY_SHARE` of :func:`machine_memory`, naming the key that takes the most and
    its limit with the rest of the scene as it is (alone, when the rest exceeds it by itself)."""
    memory, plan = machine_memory(), memory_plan(scene)
    budget = MEMORY_SHARE * memory
    need = {key: units * per for key, (units, per, _) in plan.items()}
    total = sum(need.values())
    if total > budget:
        key = max(need, key=need.get)
        units, per, what = plan[key]
        rest = total - need[key]
        allowed, where = (budget - rest) / per, " with the rest of this scene"
        if allowed < 1:
            allowed, where = budget / per, f" alone (the rest of this scene needs ~{bytes_text(rest)} by itself)"
        text = (f"{units:.4g} {what} need ~{bytes_text(need[key])} at {per:g} bytes each; allowed <= {allowed:.4g}"
                f"{where} on this machine ({bytes_text(budget)}: half of its {bytes_text(memory)} memory)")
        if key.startswith("run.") and scene.total_time <= allowed:  # the interval, not the times, is at fault
            key = "run.sample_interval"
        raise SceneError(key, text)


def _check_consistency(scene: Scene) -> None:
    s, run, meas = scene.system, scene.run, scene.measure
    _check_memory(scene)
    if s.length <= 1.0:
        raise SceneError("system.length", f"{s.length!r} leaves no room for a disk of diameter 1; allowed > 1")
    if s.width <= 1.0:
        raise SceneError("system.width", f"{s.width!r} leaves no room for a disk of diameter 1; allowed > 1")
    if run.sample_interval > run.sampling_time:
        raise SceneError("run.sample_interval",
                         f"{run.sample_interval!r} is longer than run.sampling_time = {run.sampling_time!r}; "
                         f"allowed (0, {run.sampling_time!r}]")
    if run.blocks > scene.n_samples:
        raise SceneError("run.blocks", f"{run.blocks} blocks but only {scene.n_samples} samples "
                         f"(sampling_time / sample_interval); allowed [2, {scene.n_samples}]")
    if meas.trajectory_interval > 0 and meas.trajectory_interval < run.sample_interval:
        raise SceneError("measure.trajectory_interval",
                         f"{meas.trajectory_interval!r} is shorter than run.sample_interval; "
                         f"allowed 0 or >= {run.sample_interval!r}")
    if scene.heated_wall.kind == "maxwell" and scene.heated_wall.accommodation <= 0:
        raise SceneError("heated_wall.accommodation", "must be > 0 for a maxwell wall; allowed (0, 1]")
    phi = scene.area_fraction
    placement = s.placement
    if placement == "auto":
        placement = "random" if phi < 0.3 else "lattice"
    if placement == "random" and phi > RANDOM_START_MAX_AREA_FRACTION:
        raise SceneError("system.n_particles",
                         f"area fraction {phi:.3f} is above what a random start reaches "
                         f"({RANDOM_START_MAX_AREA_FRACTION}); use system.placement = \"lattice\" "
                         f"or allowed n_particles <= "
                         f"{int(RANDOM_START_MAX_AREA_FRACTION * scene.area * 4 / math.pi)}")
    capacity = lattice_capacity(s.length, s.width)
    if s.n_particles > capacity:
        raise SceneError("system.n_particles",
                         f"{s.n_particles} disks (area fraction {phi:.3f}) do not fit the lattice start of "
                         f"this {s.length:g} x {s.width:g} box; allowed [1, {capacity}] "
                         f"(area fraction <= {capacity * math.pi / 4 / scene.area:.3f})")


def check_tolerance(scene: Scene, key: str, quantity: str, value) -> tuple[str, float]:
    """(quantity, relative tolerance) of a [validate] or --tolerance entry: a quantity of
    :data:`VALIDATE_TOLERANCES` that the scene measures, a fraction (0.02) or percentage ("2%") in (0, 1]."""
    if quantity not in VALIDATE_TOLERANCES:
        raise SceneError(key, f"unknown quantity{_suggest(quantity, VALIDATE_TOLERANCES)}")
    if quantity in NEEDS_MEAN_FREE_PATH and not scene.measure.mean_free_path:
        raise SceneError(key, f"the scene does not measure {quantity} (measure.mean_free_path = false)")
    text = "" if isinstance(value, bool) else str(value).strip()
    try:
        t = parse_float(text[:-1]) / 100 if text.endswith("%") else parse_float(text)
    except ValueError:
        t = math.nan
    if not 0 < t <= 1:  # NaN too
        raise SceneError(key, f"{value!r} is not a tolerance; allowed a fraction in (0, 1] or a percentage, e.g. 0.02 or 2%")
    return quantity, t


def scene_from_dict(data: dict, source: str | None = None) -> Scene:
    """Validate a parsed scene; raise :class:`SceneError` naming the key and the allowed range."""
    try:
        if not isinstance(data, dict):
            raise SceneError("(scene)", "expected a TOML table")
        valid = list(_TOP_KEYS) + list(_TABLES) + ["validate"]
        for key in data:
            if key not in valid:
                raise SceneError(key, f"unknown key{_suggest(key, valid)}")
        name = data.get("name")
        if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
            raise SceneError("name", f"{name!r} is not allowed; allowed 1-64 characters of A-Z a-z 0-9 . _ - +, "
                             "starting with a letter or a digit")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise SceneError("description", f"expected a string, got {description!r}")
        if "system" not in data:
            raise SceneError("system", "missing table [system] (n_particles, length, width, restitution)")
        tables = {t: _build_table(t, data.get(t, {})) for t in _TABLES}
        scene = Scene(name=name, description=description, **tables)
        _check_consistency(scene)
        if not isinstance(raw := data.get("validate", {}), dict):
            raise SceneError("validate", f"expected a table [validate] of quantity = tolerance, got {raw!r}")
        return scene.replace(validate=tuple(check_tolerance(scene, f"validate.{q}", q, v) for q, v in raw.items()))
    except SceneError as err:
        raise (err.with_source(source) if source else err) from None


def scene_from_toml(text: str, source: str | None = None) -> Scene:
    return scene_from_dict(_parse_toml(text, source), source)


def _parse_toml(text: str, source: str | None) -> dict:
    if (depth := nesting_depth(text, "toml")) > MAX_NESTING:
        raise SceneError("(toml)", f"arrays or inline tables nested {depth} deep; allowed <= {MAX_NESTING}", source)
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as err:  # (a nesting the count above missed)
        raise SceneError("(toml)", f"not valid TOML: {err}", source) from None


def load_scene(path: str | Path, overrides: dict[str, Any] | None = None) -> Scene:
    """Read a scene file (or a bundled scene by name, ``"demo"``), apply ``overrides`` (dotted
    keys, as :meth:`Scene.with_overrides`) and validate the result once: a file invalid alone
    but valid with its overrides is accepted.  An error in an overridden key names ``--set``,
    any other the file.  A file that is not regular or over :data:`MAX_SCENE_BYTES` is refused."""
    path = scene_path(path)
    try:
        text = read_regular_text(path, MAX_SCENE_BYTES)
    except OSError as err:
        raise SceneError("(file)", f"cannot read: {err.strerror}", str(path)) from None
    except ValueError as err:
        raise SceneError("(file)", f"{err}; expected a scene file (TOML)", str(path)) from None
    data = _parse_toml(text, str(path))
    overridden = _apply_overrides(data, overrides or {})
    try:
        return scene_from_dict(data)
    except SceneError as err:
        raise err.with_source("--set" if err.key in overridden else str(path)) from None


def _apply_overrides(data: dict, overrides: dict[str, Any], source: str = "--set") -> set[str]:
    """Set dotted keys in a scene dictionary (checked to be scene keys); returns them."""
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if len(parts) == 1 and parts[0] in _TOP_KEYS:
            data[parts[0]] = value
            continue
        if len(parts) != 2 or parts[0] not in _TABLES:
            raise SceneError(dotted, "not a scene key; use table.key with table one of " + ", ".join(_TABLES),
                             source)
        names = [f.name for f in fields(_TABLES[parts[0]])]
        if parts[1] not in names:
            raise SceneError(dotted, f"unknown key{_suggest(parts[1], names)}", source)
        table = data.setdefault(parts[0], {})
        if isinstance(table, dict):  # else validation names the table
            table[parts[1]] = value
    return set(overrides)


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` from ``--set``; the value is read as a TOML value (a bare word as a string)."""
    if "=" not in text:
        raise SceneError(text, "expected key=value, e.g. system.restitution=0.95", "--set")
    key, raw = (part.strip() for part in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def dict_to_toml(data: dict) -> str:
    """Minimal TOML writer for scene dictionaries (scalars, lists, one level of tables); kept over tomli-w,
    which puts every array on several lines: every scene_digest would change (tests/test_files_27.py)."""
    lines = [f"{key} = {_toml_value(value)}" for key, value in data.items() if not isinstance(value, dict)]
    for key, value in data.items():
        if isinstance(value, dict):
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):  # an int as str(), a float as repr() (inf as TOML's inf)
        return ("inf" if value > 0 else "-inf") if isinstance(value, float) and math.isinf(value) else repr(value)
    if isinstance(value, str):  # a TOML basic string: any Unicode as itself, controls and DEL escaped
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")
