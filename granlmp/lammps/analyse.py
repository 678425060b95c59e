"""``granlmp analyse DUMP --scene SCENE --out DIR`` (or ``granlmp analyse RUNDIR --out DIR``): a run
directory (scene.toml, summary.json, profiles.csv, velocity_hist.npz) from a trajectory dump alone,
either engine's, streamed through the engines' SceneSampler at the scene's sample times.  The dump
is checked first against the scene: its atom count, its time step (from the run's own records and
the dump's step numbers, not the scene alone) and its coverage of the sampling window.  How a direct
``lmp`` run is analysed: docs/lammps_engine.md ("granlmp analyse: profiles from a dump").
"""

from __future__ import annotations

import json
import math
import re
import shlex
import sys
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granlmp import __version__
from granlmp.analysis.measure.frames import TRAJECTORY_NAMES, DumpIndex, frames_from_lammps_dump, scan_lammps_dump
from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.errors import RunDirRefused, RunError
from granlmp.lammps.contact import contact_time, time_step
from granlmp.lammps.inputs import LOG_NAME
from granlmp.rundir import MANIFEST_NAME, PathError, RunDir, check_output_path
from granlmp.scene import Scene, SceneError, load_scene

#: The exact engine's dump convention: a frame at time t is step round(t / EXACT_TIME_UNIT)
#: (granlmp.reference.engine.DUMP_TIME_UNIT; that adapter is not imported here: the two engines'
#: adapters never import each other)
EXACT_TIME_UNIT = 1.0e-3
#: Two time steps agree within this relative difference (the log prints 15 digits)
DT_RTOL = 1e-6
#: The summary's engine of an analysed dump: the source engine's name and this
ANALYSED = "-analysed"
#: What an earlier ``granlmp analyse`` leaves in its --out (replaced by the next one)
ANALYSE_FILES = ("scene.toml", "summary.json", "profiles.csv", "velocity_hist.npz", "profiles.png",
                 MANIFEST_NAME)
COMMAND_NAME = "lammps_command.txt"


@dataclass(frozen=True)
class Source:
    """What ``granlmp analyse`` reads: the dump, the scene file, and the run directory (or None)."""

    dump: Path
    scene_file: Path
    run_dir: Path | None


def find_trajectory(run_dir) -> Path | None:
    """The trajectory dump of a run directory: ``trajectory.lammpstrj`` (both engines' name) or the
    LAMMPS engine's older ``lammps.lammpstrj``; None when it holds neither."""
    return next((Path(run_dir) / n for n in TRAJECTORY_NAMES if (Path(run_dir) / n).is_file()), None)


def dump_and_scene(source, scene_path=None) -> Source:
    """The :class:`Source` of ``granlmp analyse SOURCE [--scene SCENE]``.

    A directory ``source`` is a run directory: its trajectory (:func:`find_trajectory`) and,
    without ``scene_path``, its ``scene.toml``.  A file ``source`` is the dump itself and needs
    ``scene_path``; its directory is its run's when it holds a scene.toml, summary.json,
    lammps.log or lammps_command.txt (their time step is checked against the dump's).

    Raises
    ------
    SceneError
        key ``DUMP`` or ``--scene``: a path that is missing, or a run directory without its dump.
    """
    source = Path(source)
    if source.is_dir():
        dump = find_trajectory(source)
        scene_file = Path(scene_path) if scene_path is not None else RunDir(source).scene_file
        if not scene_file.is_file():
            raise SceneError("--scene", f"{source} holds no {scene_file.name}: name the run's scene with --scene")
        if dump is None:
            raise SceneError("DUMP", f"{source} holds no {' or '.join(reversed(TRAJECTORY_NAMES))}: the run wrote "
                             "no trajectory (its scene's measure.trajectory_interval is 0; set it > 0 to dump frames)")
        return Source(dump, scene_file, source)
    if not source.is_file():
        raise SceneError("DUMP", f"{source}: no such dump file or run directory")
    if scene_path is None:
        raise SceneError("--scene", f"{source} is a dump file: name its scene with --scene "
                         "(only a run directory holds its own)")
    home = source.parent
    records = any((home / n).is_file() for n in ("summary.json", LOG_NAME, COMMAND_NAME))
    return Source(source, Path(scene_path), home if records and source.name in TRAJECTORY_NAMES else None)


# ----------------------------------------------------------------------------- the checks
def check_atoms(index: DumpIndex, scene: Scene) -> None:
    """Every frame holds the scene's N disks, with positions and velocities; else :class:`SceneError`."""
    n = scene.system.n_particles
    wrong = np.flatnonzero(index.n_atoms != n)
    if wrong.size:
        k = int(wrong[0])
        raise SceneError("DUMP", f"{index.path}: frame {k + 1} (step {int(index.steps[k])}) holds "
                         f"{int(index.n_atoms[k])} atoms, but the scene has system.n_particles = {n} (a run that "
                         "lost or never inserted disks, or the dump of another scene)")
    missing = [c for c in ("id", "x", "y", "vx", "vy") if c not in index.columns]
    if missing:
        raise SceneError("DUMP", f"{index.path}: no column {', '.join(missing)} (it has {' '.join(index.columns)}); "
                         "granlmp analyse needs dump custom ... id type x y z vx vy vz")
    if index.radius is not None and not math.isclose(index.radius, 0.5, rel_tol=1e-6):
        raise SceneError("DUMP", f"{index.path}: radius {index.radius:g}, but the scene's disks have diameter 1 "
                         "(radius 0.5)")


def run_records(run_dir) -> dict[str, tuple[float, str]]:
    """The time steps a run directory records: {engine: (dt, where)} from summary.json
    (``timestep`` of LAMMPS, ``trajectory_time_unit`` of the exact engine), lammps.log
    (``timestep`` as LAMMPS echoes it) and lammps_command.txt (its ``-var`` values, as
    heated_box.in computes dt); a record that disagrees with another is refused."""
    if run_dir is None:
        return {}
    run_dir = Path(run_dir)
    found: list[tuple[str, float, str]] = []
    summary = run_dir / "summary.json"
    if summary.is_file():
        try:
            data = json.loads(summary.read_text())
        except (OSError, ValueError, UnicodeDecodeError):
            data = {}
        if isinstance(data, dict):
            lammps = data.get("engine") == "lammps"  # whose trajectory_time_unit is its timestep, dt
            if not lammps and isinstance(data.get("trajectory_time_unit"), (int, float)):
                found.append(("reference", float(data["trajectory_time_unit"]), f"{summary}: trajectory_time_unit"))
            if lammps and isinstance(data.get("timestep"), (int, float)):
                found.append(("lammps", float(data["timestep"]), f"{summary}: timestep"))
    log = run_dir / LOG_NAME
    if log.is_file():
        steps = re.findall(r"^timestep\s+([-+0-9.eE]+)\s*$", log.read_text(errors="replace"), re.M)
        if steps:
            found.append(("lammps", float(steps[-1]), f"{log}: timestep"))
    command = run_dir / COMMAND_NAME
    if command.is_file():
        dt = _command_time_step(command.read_text(errors="replace"))
        if dt is not None:
            found.append(("lammps", dt, f"{command}: -var dt, tint"))
    for engine, dt, where in found[1:]:
        if engine != found[0][0] or not math.isclose(dt, found[0][1], rel_tol=DT_RTOL):
            raise SceneError("DUMP", f"{where} gives a {engine} time step {dt:.9g}, but {found[0][2]} gives "
                             f"{found[0][1]:.9g} ({found[0][0]}): the run's records disagree")
    return {engine: (dt, where) for engine, dt, where in found[:1]}


def _command_time_step(text: str) -> float | None:
    """dt of heated_box.in for the ``-var`` values of a command line: t_c/spc (or ``dt``),
    lowered so that ``tint`` is a whole number of steps."""
    try:
        words = shlex.split(text)
    except ValueError:
        return None
    var = {words[i + 1]: words[i + 2] for i in range(len(words) - 2) if words[i] == "-var"}
    try:
        tint, dt0 = float(var["tint"]), float(var.get("dt", "0"))
        if dt0 <= 0:
            speed = float(var.get("vcontact", 6.0)) * math.sqrt(float(var.get("Tw", 1.0)))
            dt0 = contact_time(var.get("model", "hooke"), float(var["kn"]), speed) / float(var["spc"])
    except (KeyError, ValueError):
        return None
    return tint / math.ceil(tint / dt0 - 1e-9)


def _scene_steps(scene: Scene) -> dict[str, float]:
    """The time step each engine would use for ``scene``: LAMMPS's dt, the exact engine's unit."""
    out = {"reference": EXACT_TIME_UNIT}
    try:
        out["lammps"] = time_step(scene).dt
    except (RunError, SceneError):
        pass  # a scene LAMMPS would not run (r = 0): only the exact engine's dump can be its
    return out


def _frame_interval(scene: Scene, engine: str) -> float:
    """[time] between trajectory frames of ``engine`` for ``scene`` (0: no trajectory)."""
    ti = scene.measure.trajectory_interval
    if ti <= 0 or engine == "reference":
        return ti
    return max(1, round(ti / scene.run.sample_interval)) * scene.run.sample_interval


def dump_time_step(index: DumpIndex, scene: Scene, run_dir=None) -> tuple[float, str, str]:
    """(dt, engine, where it comes from) that turns the dump's steps into times.

    The run's records (:func:`run_records`) when there are any, else the engine whose
    convention fits the dump (LAMMPS: the scene's dt; the exact engine: steps of 1e-3); either
    way checked against the dump's own step numbers (their spacing against the scene's
    trajectory interval) and, for a LAMMPS record, against the scene's dt: a scene.toml edited
    after the run is refused, not read with another mapping.  Raises :class:`SceneError`.
    """
    spacing = np.diff(index.steps)
    spacing = int(np.median(spacing)) if spacing.size else None
    scene_dt = _scene_steps(scene)

    def fits(engine: str, dt: float) -> bool:
        interval = _frame_interval(scene, engine)
        if spacing is not None and interval > 0:
            return math.isclose(spacing * dt, interval, rel_tol=1e-6)
        times = index.steps * dt / scene.run.sample_interval
        return bool(np.all(np.abs(times - np.round(times)) < 1e-6))

    records = run_records(run_dir)
    if records:
        (engine, (dt, where)), = records.items()
        if engine == "lammps" and "lammps" in scene_dt and not math.isclose(scene_dt["lammps"], dt, rel_tol=DT_RTOL):
            raise SceneError("--scene", f"the scene's LAMMPS time step is {scene_dt['lammps']:.9g} (lammps.stiffness, "
                             f"steps_per_contact), but {where} says the run used {dt:.9g}: the scene is not the "
                             "run's (edited after it?)")
        if not fits(engine, dt):
            raise SceneError("DUMP", f"{index.path}: frames {spacing} steps apart are {spacing * dt:.6g} apart at "
                             f"the dt {dt:.9g} of {where}, but the scene's frames are "
                             f"{_frame_interval(scene, engine):g} apart (measure.trajectory_interval)")
        return dt, engine, where
    matching = [(e, dt) for e, dt in scene_dt.items() if fits(e, dt)]
    if not matching:
        seen = ", ".join(f"{spacing * dt:.6g} at the {e} engine's dt {dt:.6g}" for e, dt in scene_dt.items()) \
            if spacing is not None else "none on a sample time"
        raise SceneError("DUMP", f"{index.path}: its steps fit neither engine's time step for this scene (frame "
                         f"spacing {spacing} steps: {seen}; the scene's trajectory interval is "
                         f"{scene.measure.trajectory_interval:g}): the dump of another scene?")
    engine, dt = matching[-1]  # both fit only a dump whose steps cannot tell: LAMMPS's, the file's own tool
    return dt, engine, f"the {engine} engine's convention for the scene (the dump's steps fit it)"


def check_out(out_dir, source: Source) -> Path:
    """``--out``: absent, empty, or an earlier analyse's output (replaced); never a directory holding
    another run's files or files granlmp did not write, never a path inside a run directory.  A
    ``run.lock`` is not looked at (granlmp.runs holds it around an analysis that records a manifest).
    Raises :class:`RunDirRefused` (one line) or :class:`PathError`."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise PathError(f"{out}: exists and is not a directory; --out names a directory for the run files")
    resolved = out.resolve()
    for parent in resolved.parents:
        if (parent / MANIFEST_NAME).is_file() or (parent / "summary.json").is_file():
            raise RunDirRefused(f"{out}: inside the run directory {parent}; choose an --out outside any run")
    if source.run_dir is not None and resolved == Path(source.run_dir).resolve():
        raise RunDirRefused(f"{out}: is the run directory the dump comes from; choose another --out")
    names = [e.name for e in RunDir(out).entries()] if out.is_dir() else []  # its run.lock aside
    if names:
        summary = RunDir(out).summary_file
        try:
            engine = json.loads(summary.read_text()).get("engine", "") if summary.is_file() else ""
        except (OSError, ValueError, AttributeError):
            engine = ""
        if not (isinstance(engine, str) and engine.endswith(ANALYSED)) or any(n not in ANALYSE_FILES for n in names):
            shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
            raise RunDirRefused(f"{out}: holds files of another run or not granlmp's ({shown}); choose an empty "
                                "or new --out")
    for name in ANALYSE_FILES:
        check_output_path(out / name)
    return out


# ----------------------------------------------------------------------------- the analysis
def analyse_dump(dump, scene_path, out_dir, run_dir=None) -> dict:
    """Check ``dump`` against the scene at ``scene_path`` (:func:`check_atoms`,
    :func:`dump_time_step`, the sampling window's coverage), analyse it and write a run directory
    into ``out_dir``: scene.toml, summary.json (engine ``<engine>-analysed``), profiles.csv,
    velocity_hist.npz.  Returns the profile columns.

    A partial coverage of the sampling window is analysed with a warning on stderr that says what
    was covered (also in summary.json, ``dump_coverage``); a dump that covers none of it, or does
    not fit the scene, is refused (:class:`SceneError`, one line) before anything is written.
    """
    start = _time.perf_counter()
    source = Source(Path(dump), Path(scene_path), None if run_dir is None else Path(run_dir))
    out = check_out(out_dir, source)
    scene = load_scene(scene_path)
    index = scan_lammps_dump(dump)
    check_atoms(index, scene)
    dt, engine, where = dump_time_step(index, scene, run_dir)
    times = index.steps * dt
    used = [k for k, t in enumerate(times) if scene.sample_index(float(t)) is not None]
    window = (scene.run.equilibration_time, scene.total_time)
    span = f"t = {times[0]:g} to {times[-1]:g}" if times.size else "no frame"
    if not used:
        raise SceneError("DUMP", f"{dump}: no frame at the sample times of the sampling window t = {window[0]:g} to "
                         f"{window[1]:g}: its {times.size} frames cover {span} (time step {dt:.6g} from {where})")
    sampler = SceneSampler.for_scene(scene)
    sampler.flights = sampler.walls = None  # a dump holds no collisions and no wall momenta
    wanted = set(used)
    for k, frame in enumerate(frames_from_lammps_dump(dump, scene.system.length, scene.system.width, dt,
                                                      n_frames=int(index.steps.size))):
        if k in wanted:
            sampler.sample(frame)
    coverage = _coverage(scene, engine, times[used], window, index.truncated)
    if coverage["partial"]:
        print(f"granlmp analyse: warning: {dump}: {coverage['text']}", file=sys.stderr)
    rd = RunDir(out).create()
    cols = sampler.profile_columns()
    rd.write_profiles(cols)
    hist = sampler.histogram_arrays()
    if hist is not None:
        rd.write_histograms(hist)
    else:
        rd.histograms_file.unlink(missing_ok=True)  # an earlier analysis's, not this one's
    rd.write_scene(scene)
    summary = {"engine": engine + ANALYSED, "engine_version": f"granlmp {__version__} analyse", "seed": scene.run.seed,
               "status": "complete", "wall_time_s": _time.perf_counter() - start, "simulated_time": float(times[-1]),
               "sampling_time": coverage["sampled_time"], "n_particles": scene.system.n_particles,
               "collisions_sampled": None, "wall_hits_sampled": None, "energy_injected": None,
               "energy_dissipated": None, "pressure_far_wall": None, "pressure_side_walls": None,
               **sampler.scalars(), "dump": str(Path(dump).resolve()), "dump_time_step": dt,
               "dump_time_step_from": where, "dump_frames_used": len(used), "dump_coverage": coverage}
    rd.write_summary(summary)
    return cols


def _coverage(scene: Scene, engine: str, used_times, window, truncated: bool) -> dict:
    """How much of the sampling window the frames at its sample times cover, and a sentence."""
    interval = _frame_interval(scene, engine) or scene.run.sample_interval
    step = max(interval, scene.run.sample_interval)
    expected = int(math.floor((window[1] - window[0]) / step + 1e-9))
    first, last = float(used_times[0]), float(used_times[-1])
    sampled = max(last - first + step, 0.0)
    partial = first > window[0] + step * (1 + 1e-6) or last < window[1] - 1e-6 * step or len(used_times) < expected
    text = (f"its frames at sample times cover t = {first:g} to {last:g} of the sampling window t = {window[0]:g} to "
            f"{window[1]:g} ({len(used_times)} of {expected} frames{', the file cut short' if truncated else ''}); "
            "the profiles are of what it covers")
    return {"window": list(window), "first": first, "last": last, "frames": len(used_times),
            "frames_expected": expected, "sampled_time": min(sampled, window[1] - window[0]),
            "partial": bool(partial), "text": text}
