"""Input rendering: the ``-var`` values of ``inputs/lammps/heated_box.in``, the data file, the command line.

The physics lives in that one plain input; this module renders its variables
from the scene and writes the shared initial state
(:func:`granlmp.placement.initial_state`) as a LAMMPS data file.

The engine runs LAMMPS in the run directory and gives it only the fixed relative file
names below (:data:`PREFIX`, :data:`DATA_NAME`, ...): LAMMPS expands ``$`` and splits
at spaces in its input text, also inside a path, so the user's path must never reach it.
"""

from __future__ import annotations

import math
import shlex
from pathlib import Path

from granlmp.lammps.contact import CONTACT_SPEED, TimeStep, time_step
from granlmp.errors import InputError
from granlmp.paths import LAMMPS_INPUTS
from granlmp.placement import STREAM_ENGINE, initial_state, rng_streams
from granlmp.scene import Scene

INPUT_FILE = LAMMPS_INPUTS / "heated_box.in"
LOG_NAME = "lammps.log"
RESTART_NAME = "lammps.restart"
DATA_NAME = "initial.data"
PREFIX = "lammps"
#: The trajectory dump of heated_box.in (``-var traj``): the exact engine's name too, so that one
#: name holds either engine's frames; its TIMESTEP times summary.json's ``trajectory_time_unit``
#: (LAMMPS: its dt; the exact engine: 1e-3) is the time of a frame in both.
TRAJECTORY_NAME = "trajectory.lammpstrj"
#: The name the LAMMPS engine's dump had before (``${out}.lammpstrj``): read in older runs, and
#: renamed to TRAJECTORY_NAME when such a run is resumed (:func:`granlmp.lammps.runstate.prepare_resume`).
OLD_TRAJECTORY_NAME = f"{PREFIX}.lammpstrj"
#: Target spacing of the collisional-stress samples, in contact times.
STRESS_SAMPLE_CONTACTS = 6.0


def check_supported(scene: Scene) -> None:
    """Refuse (InputError, one line) what heated_box.in does not model: a thermal far wall."""
    if scene.far_wall.kind != "elastic":
        raise InputError(f"far_wall.kind = {scene.far_wall.kind}: the LAMMPS engine supports only the elastic "
                         "far wall; use engine reference")


def engine_seed(scene: Scene) -> int:
    """The positive LAMMPS integer seed (heated wall) derived from the scene seed."""
    rng = rng_streams(scene.run.seed)[STREAM_ENGINE]
    return int(rng.integers(1, 900_000_000))


def input_variables(scene: Scene, prefix: str, *, start: str = "data", data: str = "initial.data",
                    restart_in: str = "heated_box.restart",
                    drive: str = "engine", dump_every: int = 0, events: int = 1,
                    resume: bool = False, walls: str = "dump", pxx: str = "cartesian") -> dict[str, str]:
    """The ``-var`` values of heated_box.in for a scene (all as strings).

    ``prefix``, ``data`` and ``restart_in`` are given to LAMMPS as input text: plain
    relative names (the engine's are :data:`PREFIX`, :data:`DATA_NAME`, :data:`RESTART_NAME`).
    ``resume``: the run continues from ``restart_in`` and appends to its trajectory dump.
    ``walls``: ``dump`` (the event dumps: walls, and contacts with the mean free path) or
    ``plugin`` (fix wall/tally and, with the mean free path, fix flight/tally: sums inside
    LAMMPS, no event dump; the engine registers them, :mod:`granlmp.lammps.plugin`).
    ``pxx``: the collisional P_xx(x) by ``cartesian`` (compute stress/cartesian) or
    ``plugin`` (compute stress/xline of the same plugin: the same values, cheaper).
    """
    check_supported(scene)
    ts = time_step(scene)
    s, hw, run, lc = scene.system, scene.heated_wall, scene.run, scene.lammps
    return {
        "N": str(s.n_particles), "L": repr(s.length), "W": repr(s.width), "r": repr(s.restitution),
        "model": lc.normal_model, "kn": repr(lc.stiffness), "spc": repr(lc.steps_per_contact),
        "dt": repr(ts.dt), "vcontact": repr(CONTACT_SPEED), "Tw": repr(hw.temperature),
        "wall": hw.kind, "accom": repr(hw.accommodation), "T0": repr(s.initial_temperature),
        "seed": str(engine_seed(scene)), "skin": repr(lc.skin), "start": start, "data": data,
        "restart_in": restart_in, "teq": repr(run.equilibration_time), "tsamp": repr(run.sampling_time),
        "tint": repr(run.sample_interval), "bins": str(scene.measure.bins), "events": str(events),
        "dump_every": str(dump_every), "traj": TRAJECTORY_NAME, "out": prefix, "drive": drive,
        "flights": str(int(scene.measure.mean_free_path)),
        "severy": str(stress_every(ts, lc.steps_per_contact)), "resume": str(int(resume)), "walls": walls,
        "pxx": pxx,
    }


def stress_every(ts: TimeStep, steps_per_contact: float) -> int:
    """Steps between samples of the collisional stress: about STRESS_SAMPLE_CONTACTS contact times.

    The divisor of the steps per sample interval nearest (in ratio) to that target, so
    that the samples are uniform in time over every interval (fix ave/time needs the
    interval to be a whole number of them).  Uniform sampling is unbiased at any
    spacing.  Measured on the demo scene with the per-atom virial estimator used before
    compute stress/cartesian (mean P_xx error, loop speed): every 12 steps
    +-0.0036 at 5.4 M atom-steps/s, every 89 (6 contact times) +-0.0038 at 7.1 M,
    every 712 +-0.0088 at 7.0 M: beyond a few contact times apart the samples are
    nearly independent, and closer ones cost without helping.
    """
    target = STRESS_SAMPLE_CONTACTS * max(1.0, steps_per_contact)
    n = ts.steps_per_sample
    divisors = [d for d in range(1, n + 1) if n % d == 0]
    return min(divisors, key=lambda d: abs(math.log(d / target)))


def command_line(variables: dict[str, str]) -> list[str]:
    """``-var NAME VALUE`` arguments for lmp or the Python module."""
    args = []
    for k, v in variables.items():
        args += ["-var", k, v]
    return args


def write_data_file(path, scene: Scene) -> None:
    """The shared initial state (placement.initial_state) as a LAMMPS data file (atom_style sphere)."""
    check_supported(scene)
    pos, vel = initial_state(scene)
    s = scene.system
    # a fixed first line: the scene's name is free text (a newline in it would end the header line)
    lines = ["LAMMPS data file: granlmp initial state", "",
             f"{s.n_particles} atoms", "1 atom types", "",
             f"0.0 {s.length!r} xlo xhi", f"0.0 {s.width!r} ylo yhi", "-0.5 0.5 zlo zhi", "",
             "Atoms # sphere", ""]
    density = 1.0 / (math.pi / 4.0)  # mass 1 for diameter 1 (2D: mass = density * area)
    lines += [f"{i + 1} 1 1.0 {density!r} {float(p[0])!r} {float(p[1])!r} 0.0" for i, p in enumerate(pos)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {float(v[0])!r} {float(v[1])!r} 0.0 0.0 0.0 0.0" for i, v in enumerate(vel)]
    Path(path).write_text("\n".join(lines) + "\n")


def bare_command(variables: dict[str, str], run_dir=None) -> str:
    """The shell command that runs the same physics with ``lmp`` alone (``drive lmp``), in
    ``run_dir`` when given (the engine's variables name files relative to it).

    The wall tallies and flights of a bare run come from the event dumps and its P_xx from
    compute stress/cartesian (``-var walls dump -var pxx cartesian``: the same trajectory,
    tallies and profiles as the plugin's, without a library to load)."""
    bare = command_line(dict(variables, drive="lmp", resume="0", walls="dump", pxx="cartesian"))
    cd = f"cd {shlex.quote(str(run_dir))} && " if run_dir is not None else ""
    return cd + "lmp -in " + shlex.quote(str(INPUT_FILE)) + " " + " ".join(shlex.quote(a) for a in bare)


def trajectory_dump_every(scene: Scene) -> int:
    """Sample intervals between frames of the trajectory dump (``-var dump_every``); 0: no dump."""
    ti = scene.measure.trajectory_interval
    if ti <= 0:
        return 0
    return max(1, int(round(ti / scene.run.sample_interval)))
