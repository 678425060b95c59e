"""The LAMMPS engine: a Scene run as a soft-sphere LAMMPS simulation.

The physics lives in one plain input, ``inputs/lammps/heated_box.in``; this
module renders its ``-var`` values from the scene, writes the shared initial
state (:func:`granlmp.placement.initial_state`) as a data file, drives the run
in sample intervals through the LAMMPS Python module, extracts frames
in-process at every sample time into the engine-agnostic
:class:`analysis.sampler.SceneSampler`, and writes the run directory.

Serial runs happen in this process.  ``n_procs > 1`` starts
``mpiexec -n K python -m granlmp.lammps.engine --worker OUT`` (the mpich
wheel's mpiexec); every rank drives the same LAMMPS instance, rank 0 samples
and writes.

Time step (see docs/lammps_engine.md): the undamped binary contact time at
reduced mass 1/2, hooke ``t_c = pi / sqrt(2 k)``, hertz
``t_c = 2.9432 (1.25 / k)^(2/5) v^(-1/5)`` (pair granular hertz: F = k a delta,
a = sqrt(delta / 4)) at the relative speed
``v = 6 sqrt(T_w)``, divided by ``lammps.steps_per_contact`` and lowered so that
a sample interval is a whole number of steps.
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import re
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.steady import steady_state_fields
from granlmp.paths import LAMMPS_INPUTS
from granlmp.placement import STREAM_ENGINE, initial_state, rng_streams
from granlmp.rundir import RunDir, RunStopped, TimeseriesWriter, write_json
from granlmp.scene import Scene

INPUT_FILE = LAMMPS_INPUTS / "heated_box.in"
#: Relative speed, in units of sqrt(T_w), at which the hertz contact time and the
#: predicted overlap are evaluated: 6 standard deviations of one component of
#: the relative velocity (variance 2 T_w) is 8.5 sqrt(T_w); 6 covers all but
#: ~1e-4 of collisions at T = T_w (the gas is colder than T_w away from the wall).
CONTACT_SPEED = 6.0
#: Fewer time steps per contact than this is refused (velocity Verlet is
#: unstable above omega dt = 2, i.e. below pi/2 steps; the restitution error
#: grows as 1/steps, see docs/lammps_engine.md).
MIN_STEPS_PER_CONTACT = 5.0
#: Largest overlap allowed, as a fraction of d.
MAX_OVERLAP = 0.10
LOG_NAME = "lammps.log"
RESTART_NAME = "lammps.restart"
DATA_NAME = "initial.data"
PREFIX = "lammps"


class RunError(RunStopped):
    """A LAMMPS run that cannot go on; ``str(err)`` names the cause and the scene key to change."""


# ----------------------------------------------------------------------------- time step
def contact_time(model: str, stiffness: float, relative_speed: float) -> float:
    """Undamped binary contact time [time] of two unit-mass disks (reduced mass 1/2).

    hooke: ``pi / sqrt(2 k)`` (independent of speed).  hertz (pair granular:
    F = k a delta, a = sqrt(R delta), R = 1/4): F = k_eff delta^(3/2) with
    k_eff = k/2; Hertz's result is ``t_c = 2.9432 delta_max / v`` with
    ``delta_max = (5 mu v^2 / (4 k_eff))^(2/5)``, mu = 1/2, i.e.
    ``t_c = 2.9432 (1.25 / k)^(2/5) v^(-1/5)`` (checked against a numerical
    integration of mu delta'' = -k_eff delta^(3/2) to 1e-4).
    """
    if model == "hooke":
        return math.pi / math.sqrt(2.0 * stiffness)
    return 2.9432 * predicted_max_overlap(model, stiffness, relative_speed) / relative_speed


def predicted_max_overlap(model: str, stiffness: float, relative_speed: float) -> float:
    """Largest overlap [length] of an undamped head-on contact at ``relative_speed``.

    hooke: ``v / sqrt(2 k)``; hertz: ``(5 v^2 / (8 k_eff))^(2/5)`` with
    k_eff = k/2 (energy balance mu v^2/2 = (2/5) k_eff delta^(5/2), mu = 1/2).
    """
    if model == "hooke":
        return relative_speed / math.sqrt(2.0 * stiffness)
    k_eff = 0.5 * stiffness
    return (5.0 * 0.5 * relative_speed ** 2 / (4.0 * k_eff)) ** 0.4


@dataclass(frozen=True)
class TimeStep:
    """dt [time], the contact time t_c [time] it came from, and steps per sample interval."""

    dt: float
    contact_time: float
    steps_per_sample: int
    predicted_overlap: float


def time_step(scene: Scene) -> TimeStep:
    """dt = t_c / steps_per_contact, lowered to divide the sample interval; checked.

    Raises
    ------
    RunError
        when steps_per_contact is below MIN_STEPS_PER_CONTACT or the predicted
        overlap at the contact speed exceeds MAX_OVERLAP d.
    """
    lc = scene.lammps
    if scene.system.restitution <= 0.0:
        # coeff_restitution damping takes ln(r): at r = 0 the first contact makes the
        # positions NaN ("Non-numeric atom coords"); refuse before running (extremes matrix)
        raise RunError("system.restitution = 0 is outside what LAMMPS's damping coeff_restitution takes "
                       "(it uses ln r; the first contact goes NaN): use the reference engine (TC model) "
                       "for r = 0, or set system.restitution >= 1e-6 (measured effective restitution "
                       "~1e-5 at 15 steps per contact)")
    speed = CONTACT_SPEED * math.sqrt(scene.heated_wall.temperature)
    tc = contact_time(lc.normal_model, lc.stiffness, speed)
    if lc.steps_per_contact < MIN_STEPS_PER_CONTACT:
        raise RunError(f"time step t_c/{lc.steps_per_contact:g} = {tc / lc.steps_per_contact:.3g} is too large "
                       f"for the contact time t_c = {tc:.3g} of {lc.normal_model} at stiffness {lc.stiffness:g} "
                       f"(velocity Verlet needs dt < 0.64 t_c and restitution errors grow as 1/steps); "
                       f"set lammps.steps_per_contact >= {MIN_STEPS_PER_CONTACT:g}")
    overlap = predicted_max_overlap(lc.normal_model, lc.stiffness, speed)
    if overlap > MAX_OVERLAP:
        need = _stiffness_for_overlap(lc.normal_model, speed, MAX_OVERLAP)
        raise RunError(f"stiffness {lc.stiffness:g} is too soft: a contact at relative speed {speed:.3g} "
                       f"overlaps {overlap:.3g} d, above {MAX_OVERLAP:g} d; raise lammps.stiffness to >= {need:.3g}")
    ratio = scene.run.equilibration_time / scene.run.sample_interval
    if abs(ratio - round(ratio)) > 1e-6:
        raise RunError(f"run.equilibration_time = {scene.run.equilibration_time:g} is not a whole number of "
                       f"run.sample_interval = {scene.run.sample_interval:g}; the LAMMPS engine samples on "
                       "whole intervals: change run.equilibration_time")
    dt0 = tc / lc.steps_per_contact
    n = int(math.ceil(scene.run.sample_interval / dt0 - 1e-9))
    return TimeStep(scene.run.sample_interval / n, tc, n, overlap)


def head_on_restitution(restitution: float, dt: float, phase: float, model: str = "hooke",
                        stiffness: float = 1.0e5, speed: float = 1.0) -> float:
    """Outgoing/incoming relative speed of one head-on two-disk collision in LAMMPS.

    The same pair style as ``inputs/lammps/heated_box.in`` (granular, ``damping
    coeff_restitution``, frictionless), time step ``dt`` [time], disks approaching at
    ``+-speed`` [length/time]; ``phase`` in [0, 1) shifts the contact onset within a step.
    """
    from granlmp.lammps.loader import load_lammps
    lammps = load_lammps()
    gap = 1.0 + 2 * speed * dt * phase
    steps = int(math.ceil(4 * contact_time(model, stiffness, 2 * speed) / dt)) + 20
    lmp = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    try:
        lmp.commands_string(f"""
units lj
dimension 2
atom_style sphere
atom_modify map array
boundary f f p
region box block 0 20 0 10 -0.5 0.5
create_box 1 box
create_atoms 1 single {10 - 0.5 * gap - 5 * speed * dt} 5 0 units box
create_atoms 1 single {10 + 0.5 * gap + 5 * speed * dt} 5 0 units box
set type 1 diameter 1.0
set type 1 mass 1.0
velocity all set 0 0 0
set atom 1 vx {speed}
set atom 2 vx {-speed}
pair_style granular
pair_coeff * * {model} {stiffness} {restitution} damping coeff_restitution tangential linear_nohistory 0 0
comm_modify vel yes
fix 1 all nve
fix 2 all enforce2d
timestep {dt}
run {steps}
""")
        lmp.command("variable v1 equal vx[1]")
        lmp.command("variable v2 equal vx[2]")
        return (lmp.extract_variable("v2") - lmp.extract_variable("v1")) / (2 * speed)
    finally:
        lmp.close()


def effective_restitution(scene: Scene, phases: int = 16, relative_speed: float | None = None) -> dict:
    """Restitution LAMMPS gives at the scene's settings, averaged over the contact phase.

    Head-on collisions (:func:`head_on_restitution`) at the engine's time step
    (:func:`time_step`) and relative speed ``relative_speed`` (default 2 sqrt(T_w)),
    one per contact phase (k + 1/2)/phases within a step: a gas samples the phase
    uniformly, so the mean is the gas's effective restitution.  Returns ``mean``,
    ``min``, ``max`` of e and ``relative_error`` = (mean e - r) / (1 - r) (NaN at r = 1).
    """
    ts = time_step(scene)
    lc, r = scene.lammps, scene.system.restitution
    v = relative_speed if relative_speed is not None else 2.0 * math.sqrt(scene.heated_wall.temperature)
    e = [head_on_restitution(r, ts.dt, (k + 0.5) / phases, lc.normal_model, lc.stiffness, v / 2)
         for k in range(phases)]
    mean = sum(e) / len(e)
    return {"mean": mean, "min": min(e), "max": max(e),
            "relative_error": (mean - r) / (1 - r) if r < 1 else float("nan")}


def _stiffness_for_overlap(model: str, speed: float, overlap: float) -> float:
    if model == "hooke":
        return (speed / overlap) ** 2 / 2.0
    return 2.0 * 5.0 * 0.5 * speed ** 2 / (4.0 * overlap ** 2.5)


# ----------------------------------------------------------------------------- inputs
def engine_seed(scene: Scene) -> int:
    """The positive LAMMPS integer seed (heated wall) derived from the scene seed."""
    rng = rng_streams(scene.run.seed)[STREAM_ENGINE]
    return int(rng.integers(1, 900_000_000))


def input_variables(scene: Scene, prefix: str, *, start: str = "data", data: str = "initial.data",
                    restart_in: str = "heated_box.restart",
                    drive: str = "engine", dump_every: int = 0, events: int = 1) -> dict[str, str]:
    """The ``-var`` values of heated_box.in for a scene (all as strings)."""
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
        "dump_every": str(dump_every), "out": prefix, "drive": drive,
        "flights": str(int(scene.measure.mean_free_path)),
        "severy": str(stress_every(ts, lc.steps_per_contact)),
    }


#: Target spacing of the collisional-stress samples, in contact times.
STRESS_SAMPLE_CONTACTS = 6.0


def stress_every(ts: "TimeStep", steps_per_contact: float) -> int:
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


def command_line(variables: dict[str, str]) -> list[str]:
    """``-var NAME VALUE`` arguments for lmp or the Python module."""
    args = []
    for k, v in variables.items():
        args += ["-var", k, v]
    return args


def write_data_file(path, scene: Scene) -> None:
    """The shared initial state (placement.initial_state) as a LAMMPS data file (atom_style sphere)."""
    pos, vel = initial_state(scene)
    s = scene.system
    lines = ["LAMMPS data file: granlmp initial state, scene " + scene.name, "",
             f"{s.n_particles} atoms", "1 atom types", "",
             f"0.0 {s.length!r} xlo xhi", f"0.0 {s.width!r} ylo yhi", "-0.5 0.5 zlo zhi", "",
             "Atoms # sphere", ""]
    density = 1.0 / (math.pi / 4.0)  # mass 1 for diameter 1 (2D: mass = density * area)
    lines += [f"{i + 1} 1 1.0 {density!r} {float(p[0])!r} {float(p[1])!r} 0.0" for i, p in enumerate(pos)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {float(v[0])!r} {float(v[1])!r} 0.0 0.0 0.0 0.0" for i, v in enumerate(vel)]
    Path(path).write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------- the run
class _Progress:
    def __init__(self, total_time: float, quiet: bool, start_time: float):
        self.total, self.quiet, self.t0 = total_time, quiet, start_time
        self.wall0 = time.monotonic()
        self.last = 0.0

    def update(self, t: float, force: bool = False) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if not force and now - self.last < 2.0:
            return
        self.last = now
        elapsed = now - self.wall0
        rate = (t - self.t0) / elapsed if elapsed > 0 else float("nan")
        left = (self.total - t) / rate if rate > 0 else float("nan")
        print(f"lammps: t = {t:.1f} / {self.total:.1f}  {rate:.2f} time units/s  ~{left:.0f} s left",
              file=sys.stderr, flush=True)


def _gather(lmp, name: str, n: int) -> np.ndarray:
    data = lmp.gather_atoms(name, 1, 3)
    return np.ctypeslib.as_array(data).reshape(n, 3).astype(float)


def run_interval(lmp, steps: int, reopen: bool, flights: bool = True) -> None:
    """One sample interval of the input's run with one set of event files.

    ``reopen``: open the event dumps anew (heated_box.in opens them for the
    first interval).  ``flights``: the contacts dump is on (``-var flights 1``).
    The dumps are closed at the end, so that the files are complete when read
    (they are not flushed every step).
    """
    dumps = ("walls", "contacts") if flights else ("walls",)
    if reopen:
        for name in dumps:
            lmp.command(f"${{open_{name}}}")
            lmp.command(f"${{modify_{name}}}")
    lmp.command(f"run {steps} post no")
    for name in dumps:
        lmp.command(f"undump {name}")


def _read_events(path: Path, ncols: int) -> tuple[np.ndarray, np.ndarray]:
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


#: |B - A| above this is a wall reflection (A = B to rounding, ~1e-16 |v|, otherwise).
HIT_TOLERANCE = 1.0e-9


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

    def __init__(self, n: int):
        self.last = np.zeros((n + 1, 2))
        self.started = np.zeros(n + 1, dtype=bool)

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


@dataclass
class _State:
    """What a resumed run needs besides the LAMMPS restart (pickled to checkpoint.pkl)."""

    sampler: object
    time: float
    ke0: float
    collisions: float = 0.0
    injected: float = 0.0
    hits: float = 0.0
    impulse_far: float = 0.0
    impulse_side: float = 0.0
    window: dict = None  # the same tallies over the sampling window
    max_overlap: float = 0.0
    atoms_lost: int = 0
    ke_window_start: float = float("nan")
    wall_time: float = 0.0
    atom_steps: float = 0.0
    loop_time: float = 0.0
    flights: FlightTracker = None


def _stop_requested(flag_path: Path, got_signal: list) -> int:
    return int(bool(got_signal) or flag_path.exists())


def _run(scene: Scene, out_dir: Path, resume: bool, quiet: bool) -> dict:
    """Drive LAMMPS (on every rank when under mpiexec); rank 0 samples and writes."""
    from analysis.frames import Frame
    from analysis.sampler import SceneSampler
    lammps_mod = _load()
    rd = RunDir(out_dir)
    ts = time_step(scene)
    nint = ts.steps_per_sample
    restart = out_dir / RESTART_NAME
    stop_file = out_dir / ".stop"
    lc_args = ["-screen", "none", "-nocite", "-log", str(out_dir / LOG_NAME)]
    state: _State | None = None
    if resume:
        if not restart.exists() or not rd.checkpoint_file.exists():
            raise RunError(f"{out_dir}: no {RESTART_NAME} and checkpoint.pkl to resume from; run without --resume")
        with open(rd.checkpoint_file, "rb") as fh:
            state = pickle.load(fh)
        lc_args[-1] = str(out_dir / f"lammps.resume{int(time.time())}.log")
    variables = input_variables(scene, str(out_dir / PREFIX),
                                start="restart" if resume else "data", data=str(out_dir / DATA_NAME),
                                restart_in=str(restart),
                                dump_every=_dump_every(scene), events=1)
    try:
        lmp = lammps_mod.lammps(cmdargs=lc_args + command_line(variables))
    except Exception as err:  # LAMMPS raises plain Exceptions
        raise RunError(f"LAMMPS could not start: {err}") from None
    rank = lmp.extract_setting("world_rank")
    if rank == 0:  # the same physics as a bare lmp command, for users who run LAMMPS themselves
        bare = command_line(dict(variables, drive="lmp"))
        (out_dir / "lammps_command.txt").write_text(
            "lmp -in " + shlex.quote(str(INPUT_FILE)) + " " + " ".join(shlex.quote(a) for a in bare) + "\n")
    writer = None
    got_signal: list = []
    handlers = {}
    for sig in (signal.SIGINT, signal.SIGTERM):  # every rank: mpiexec forwards signals to all
        handlers[sig] = signal.signal(sig, lambda s, f: got_signal.append(s))
    status = "interrupted"
    error: RunError | None = None
    n = scene.system.n_particles
    length, width = scene.system.length, scene.system.width
    t_eq, t_end = scene.run.equilibration_time, scene.total_time
    try:
        try:
            lmp.file(str(INPUT_FILE))
            lmp.command("variable stopflag equal 0")
            lmp.command("variable stopme atom v_stopflag")
            lmp.command("compute stopred all reduce max v_stopme")
            lmp.command("thermo_style custom step time atoms v_kinetic v_overlap c_stopred")
            lmp.command(f"thermo {nint}")
            lmp.command("thermo_modify norm no lost error")
        except Exception as err:
            raise RunError(f"LAMMPS rejected the input: {_lammps_message(err)}") from None
        if state is None:
            vel = _gather(lmp, "v", n)
            ke0 = 0.5 * float((vel[:, :2] ** 2).sum())
            state = _State(sampler=SceneSampler.for_scene(scene) if rank == 0 else None, time=0.0, ke0=ke0,
                           window={"collisions": 0.0, "injected": 0.0, "hits": 0.0, "far": 0.0, "side": 0.0},
                           ke_window_start=ke0 if t_eq == 0 else float("nan"))
        flights = scene.measure.mean_free_path  # contacts are tracked only for the mean free path
        if rank == 0:
            writer = TimeseriesWriter(rd.timeseries_file, resume_after=state.time if resume else None)
            if not resume:
                writer.write(0.0, state.ke0 / n, state.ke0, 0 if flights else float("nan"), 0.0, 0.0)
        progress = _Progress(t_end, quiet or rank != 0, state.time)
        checkpoint_every = max(1, int(round(scene.run.sampling_time / scene.run.blocks / scene.run.sample_interval)))
        k = int(round(state.time / scene.run.sample_interval))
        walls_file = Path(variables["out"] + ".walls.events")
        contacts_file = Path(variables["out"] + ".contacts.events")
        stress_file = Path(variables["out"] + ".stress")
        virial_file = Path(variables["out"] + ".virial")
        stress_offset = virial_offset = 0  # the input (re)creates the files, also on resume
        bin_area = (length / scene.measure.bins) * width
        half_dt = 0.5 * ts.dt
        if state.flights is None:
            state.flights = FlightTracker(n)
        k_end = int(round(t_end / scene.run.sample_interval))
        first = True
        wall_start = time.monotonic()
        while k < k_end:
            flag = _stop_requested(stop_file, got_signal)  # any rank's request stops all (reduce max)
            lmp.command(f"variable stopflag equal {flag}")
            loop0 = time.perf_counter()
            try:
                run_interval(lmp, nint, reopen=not first, flights=flights)
            except Exception as err:
                state.atoms_lost = max(state.atoms_lost, _atoms_lost(err))
                raise RunError(_classify(err)) from None
            state.loop_time += time.perf_counter() - loop0
            state.atom_steps += float(nint) * n
            first = False
            lmp.command("set group all z 0.0")
            k += 1
            t = k * scene.run.sample_interval
            state.time = t
            natoms = int(lmp.get_natoms())
            if natoms != n:
                state.atoms_lost = n - natoms
                raise RunError(f"{n - natoms} atoms lost at t = {t:g}; lower the time step "
                               "(raise lammps.steps_per_contact) or raise lammps.stiffness")
            overlap = max(0.0, float(lmp.extract_variable("overlap")))
            state.max_overlap = max(state.max_overlap, overlap)
            pos = _gather(lmp, "x", n)
            vel = _gather(lmp, "v", n)
            stop_all = float(lmp.extract_compute("stopred", lammps_mod.LMP_STYLE_GLOBAL,
                                                 lammps_mod.LMP_TYPE_SCALAR)) > 0.5
            if rank == 0:
                wsteps, wrows = _read_events(walls_file, 11)
                tally = wall_tally(wrows, half_dt, length, width)
                walls = (tally.energy_injected, tally.heated_hits, tally.impulse_far, tally.impulse_side)
                if flights:
                    csteps, crows = _read_events(contacts_file, 3)
                    collisions = 0.5 * len(crows)
                    start_x, flight_len = state.flights.update(
                        np.concatenate([wsteps, csteps]), np.concatenate([wrows[:, 0], crows[:, 0]]),
                        np.concatenate([wrows[:, 1:3], crows[:, 1:3]]))
                else:  # not tracked: the counts stay NaN (null in summary.json, empty in timeseries.csv)
                    collisions = float("nan")
                state.collisions += collisions
                state.injected += walls[0]
                state.hits += walls[1]
                state.impulse_far += walls[2]
                state.impulse_side += walls[3]
                ke = 0.5 * float((vel[:, :2] ** 2).sum())
                if abs(t - t_eq) < 1e-9 * max(1.0, t_eq):
                    state.ke_window_start = ke
                if t > t_eq + 1e-9:
                    w = state.window
                    w["collisions"] += collisions
                    w["injected"] += walls[0]
                    w["hits"] += walls[1]
                    w["far"] += walls[2]
                    w["side"] += walls[3]
                    w["far_mid"] = w.get("far_mid", 0.0) + tally.impulse_far_mid
                    frame = Frame(time=t, length=length, width=width, positions=pos[:, :2].copy(),
                                  velocities=vel[:, :2].copy())
                    state.sampler.sample(frame)
                    state.sampler.add_wall_momentum(t, scene.run.sample_interval,
                                                    [tally.impulse_far, tally.impulse_far_mid, tally.impulse_side])
                    # flights that ended in this interval, in the block of its middle
                    if flights:
                        state.sampler.add_flights(start_x, flight_len, t - 0.5 * scene.run.sample_interval)
                    # the interval's collisional transfer: P_xx,coll x bin area x interval
                    pxx, stress_offset = read_stress(stress_file, scene.measure.bins, stress_offset)
                    total, virial_offset = read_virial(virial_file, virial_offset)
                    state.sampler.add_collisional_stress_bins(
                        scale_to_total(pxx, bin_area, total) * bin_area * scene.run.sample_interval,
                        t - 0.5 * scene.run.sample_interval)
                writer.write(t, ke / n, ke, state.collisions, state.injected,
                             state.injected - (ke - state.ke0))
                progress.update(t)
            if overlap > MAX_OVERLAP:
                raise RunError(f"overlap {overlap:.3g} d at t = {t:g} exceeds {MAX_OVERLAP:g} d; "
                               "raise lammps.stiffness")
            if stop_all:
                break
            if k % checkpoint_every == 0 and k < k_end:  # the last one follows the loop
                _checkpoint(lmp, rank, rd, state, restart)
        else:
            status = "complete"
        state.wall_time += time.monotonic() - wall_start
        _checkpoint(lmp, rank, rd, state, restart)
    except RunError as err:
        error = err
    finally:
        for sig, h in handlers.items():
            signal.signal(sig, h)
        if writer is not None:
            writer.close()
    try:
        version = lmp.version()
    except Exception:
        version = None
    summary = None
    if rank == 0 and state is not None and state.sampler is not None:
        summary = _finish(scene, rd, state, status, version, ts)
    try:
        lmp.close()
    except Exception:
        pass
    if error is not None:
        raise error
    return summary


def _dump_every(scene: Scene) -> int:
    ti = scene.measure.trajectory_interval
    if ti <= 0:
        return 0
    return max(1, int(round(ti / scene.run.sample_interval)))


def _checkpoint(lmp, rank: int, rd: RunDir, state: _State, restart: Path) -> None:
    tmp = restart.with_name(restart.name + ".tmp")
    lmp.command(f"write_restart {tmp}")
    if rank == 0:
        os.replace(tmp, restart)
        blob = pickle.dumps(state)
        ck = rd.checkpoint_file
        ck_tmp = ck.with_name(ck.name + ".tmp")
        ck_tmp.write_bytes(blob)
        os.replace(ck_tmp, ck)


def _finish(scene: Scene, rd: RunDir, state: _State, status: str, version, ts: TimeStep) -> dict:
    """profiles.csv, velocity_hist.npz and summary.json (last) from what was measured."""
    w = state.window
    sampling_done = max(0.0, state.time - scene.run.equilibration_time)
    if state.sampler.profiles.acc.n_blocks:
        rd.write_profiles(state.sampler.profile_columns())
        hist = state.sampler.histogram_arrays()
        if hist is not None:
            rd.write_histograms(hist)
    ke_now = _last_ke(rd)
    dissipated = (w["injected"] - (ke_now - state.ke_window_start)) if sampling_done > 0 else 0.0
    summary = {
        "engine": "lammps", "engine_version": version, "seed": scene.run.seed, "status": status,
        "wall_time_s": state.wall_time, "simulated_time": state.time, "sampling_time": sampling_done,
        "n_particles": scene.system.n_particles, "collisions_sampled": _count_or_none(w["collisions"]),
        "wall_hits_sampled": int(round(w["hits"])), "energy_injected": w["injected"],
        "energy_dissipated": dissipated,
        "pressure_far_wall": w["far"] / (sampling_done * scene.system.width) if sampling_done > 0 else None,
        "pressure_side_walls": (w["side"] / (sampling_done * 2.0 * scene.system.length)
                                if sampling_done > 0 else None),
        "steps": int(round(state.time / ts.dt)), "timestep": ts.dt, "contact_time": ts.contact_time,
        "steps_per_sample": ts.steps_per_sample,
        "atom_steps_per_second": state.atom_steps / state.loop_time if state.loop_time > 0 else None,
        "max_overlap": state.max_overlap, "atoms_lost": state.atoms_lost,
    }
    summary.update(state.sampler.scalars())
    summary["pressure_far_wall_mid"] = (w.get("far_mid", float("nan")) / (sampling_done * 0.5 * scene.system.width)
                                        if sampling_done > 0 else None)
    rd.write_summary(summary, steady_state_fields(rd.read_timeseries(), scene.run.equilibration_time,
                                                  scene.run.blocks))
    return summary


def _count_or_none(value: float):
    """A tallied count as an int; None (JSON null) when it was not tracked (NaN)."""
    return int(round(value)) if math.isfinite(value) else None


def _last_ke(rd: RunDir) -> float:
    ts = rd.read_timeseries()
    return float(ts["kinetic_energy"][-1])


def _lammps_message(err: Exception) -> str:
    text = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    for ln in text:
        if "ERROR" in ln:
            return ln
    return text[0] if text else type(err).__name__


def _atoms_lost(err: Exception) -> int:
    """Atoms LAMMPS reports lost in its error ("Lost atoms: original N current M"), else 0."""
    lost = re.search(r"original (\d+) current (\d+)", str(err))
    return int(lost.group(1)) - int(lost.group(2)) if lost else 0


def _classify(err: Exception) -> str:
    msg = _lammps_message(err)
    if "Lost atoms" in msg:
        return (f"LAMMPS lost atoms ({msg}); lower the time step (raise lammps.steps_per_contact) "
                "or raise lammps.stiffness")
    return f"LAMMPS error: {msg}; check the lammps table of the scene"


def _load():
    from granlmp.lammps.loader import LammpsUnavailable, load_lammps
    try:
        return load_lammps()
    except LammpsUnavailable as err:
        raise RunError(str(err)) from None


# ----------------------------------------------------------------------------- entry points
def run_scene(scene: Scene, out_dir, *, resume: bool = False, quiet: bool = False, n_procs: int = 1) -> dict:
    """Run a scene with LAMMPS and write the run directory; return the summary.

    Parameters
    ----------
    scene : Scene
        Ignored with ``resume=True`` (scene.toml of out_dir is read instead).
    out_dir : path
    resume : bool
        Continue from ``lammps.restart`` and ``checkpoint.pkl`` of out_dir.
    quiet : bool
        No progress on stderr.
    n_procs : int
        MPI ranks; > 1 runs under the mpich wheel's ``mpiexec -n n_procs``.

    Raises
    ------
    RunError
        lost atoms, a LAMMPS error, a time step too large for the stiffness, an
        overlap above 10% of d; the partial output is marked interrupted.
    """
    out = Path(out_dir)
    rd = RunDir(out).create()
    if resume:
        scene = rd.read_scene()
    time_step(scene)  # refuse bad settings before writing anything else
    (out / ".stop").unlink(missing_ok=True)  # left by an interrupted MPI run
    if not resume:
        rd.write_scene(scene)
        write_data_file(out / DATA_NAME, scene)
        rd.summary_file.unlink(missing_ok=True)
    if n_procs <= 1:
        return _run(scene, out, resume, quiet)
    return _run_mpi(out, resume, quiet, n_procs)


def _run_mpi(out: Path, resume: bool, quiet: bool, n_procs: int) -> dict:
    from granlmp.lammps.loader import mpiexec_path
    cmd = [mpiexec_path(), "-n", str(n_procs), sys.executable, "-m", "granlmp.lammps.engine",
           "--worker", str(out)] + (["--resume"] if resume else []) + (["--quiet"] if quiet else [])
    stop = out / ".stop"
    stop.unlink(missing_ok=True)
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, bufsize=1)
    old = {s: signal.signal(s, lambda *_: stop.touch()) for s in (signal.SIGINT, signal.SIGTERM)}
    lines = []
    try:
        for ln in proc.stderr:  # progress lines pass through as they come
            ln = ln.rstrip("\n")
            if not ln.strip():
                continue
            lines.append(ln)
            if ln.startswith("lammps: t =") and not quiet:
                print(ln, file=sys.stderr, flush=True)
        proc.wait()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    for ln in lines:
        if ln.startswith("RunError: "):
            raise RunError(ln[len("RunError: "):])
    if proc.returncode != 0:
        raise RunError(f"mpiexec -n {n_procs} failed (exit {proc.returncode}): "
                       f"{lines[-1] if lines else 'no message'}")
    if not RunDir(out).summary_file.exists():
        tail = " | ".join(ln for ln in lines[-5:] if not ln.startswith("lammps: t ="))
        raise RunError(f"mpiexec -n {n_procs} ended without a summary in {out}: {tail or 'no message'}")
    return RunDir(out).read_summary()


def _worker(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m granlmp.lammps.engine")
    ap.add_argument("--worker", required=True)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.worker)
    scene = RunDir(out).read_scene()
    try:
        _run(scene, out, args.resume, args.quiet)
    except RunError as err:
        print(f"RunError: {err}", file=sys.stderr, flush=True)
        return 1
    return 0


def _bench_scene(n: int, sim_time: float) -> Scene:
    from granlmp.scene import scene_from_dict
    side = math.sqrt(n * math.pi / 4.0 / 0.3)
    return scene_from_dict({"name": f"bench{n}", "system": {"n_particles": n, "length": side, "width": side,
                                                            "restitution": 0.99},
                            "run": {"equilibration_time": 0.0, "sampling_time": sim_time, "blocks": 2}})


def _bare_rate(scene: Scene, workdir: Path, n_procs: int, events: int) -> float:
    """Atom-steps/s of the sampling run of heated_box.in under the bundled lmp (from its log).

    events = 1: the same event dumps the engine reads (the same measurement);
    events = 0: the physics and the fix ave/chunk profiles only.
    """
    import re
    from granlmp.lammps.loader import mpiexec_path
    workdir.mkdir(parents=True, exist_ok=True)
    write_data_file(workdir / DATA_NAME, scene)
    variables = input_variables(scene, str(workdir / PREFIX), start="data", data=str(workdir / DATA_NAME),
                                drive="lmp", events=events)
    lmp = str(Path(sys.executable).parent / "lmp")
    cmd = ([mpiexec_path(), "-n", str(n_procs)] if n_procs > 1 else []) + \
        [lmp, "-in", str(INPUT_FILE), "-log", str(workdir / LOG_NAME), "-screen", "none"] + command_line(variables)
    subprocess.run(cmd, check=True)
    # every run of the sampling window (run ... every splits it into one run per
    # interval): total atom-steps over total loop time, as the engine counts them
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms",
                       (workdir / LOG_NAME).read_text())
    seconds = sum(float(t) for t, steps, _ in loops if int(steps) > 0)
    atom_steps = sum(float(steps) * int(atoms) for _, steps, atoms in loops)
    return atom_steps / seconds


def bench_main(argv=None) -> int:
    """The benchmark of issue 4: bare lmp vs the engine, atom-steps per second, 1 and 2 ranks.

    N = 1000 at area fraction 0.3, r = 0.99, default lammps settings (full
    engine: profiles, histograms, wall and flight tallies), and N = 10^4.  Each
    rate is the best of ``--repeat`` runs (a loaded machine only slows runs down).
    Prints a table and writes benchmarks/results/lammps.json and lammps.md.
    """
    import tempfile
    ap = argparse.ArgumentParser(prog="granlmp bench lammps")
    ap.add_argument("--time", type=float, default=6.0, help="simulated time per case")
    ap.add_argument("--repeat", type=int, default=3, help="runs per rate; the best is kept")
    ap.add_argument("--out", default="benchmarks/results/lammps.json")
    args = ap.parse_args(argv)
    results = {"lammps_version": None, "repeat": args.repeat, "cases": []}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1000, 10000):
            scene = _bench_scene(n, args.time)
            for ranks in (1, 2):
                physics = bare = wall = engine = 0.0
                for rep in range(args.repeat):
                    base = Path(tmp) / f"{n}_{ranks}_{rep}"
                    physics = max(physics, _bare_rate(scene, base / "phys", ranks, events=0))
                    bare = max(bare, _bare_rate(scene, base / "bare", ranks, events=1))
                    summary = run_scene(scene, base / "eng", quiet=True, n_procs=ranks)
                    engine = max(engine, summary["atom_steps_per_second"])
                    wall = max(wall, summary["steps"] * n / summary["wall_time_s"])
                    results["lammps_version"] = summary["engine_version"]
                case = {"n_particles": n, "ranks": ranks, "simulated_time": args.time,
                        "bare_lmp_physics_atom_steps_per_s": physics,
                        "bare_lmp_atom_steps_per_s": bare, "engine_loop_atom_steps_per_s": engine,
                        "engine_wall_atom_steps_per_s": wall,
                        "engine_overhead": bare / wall - 1.0,
                        "measurement_cost": physics / bare - 1.0}
                results["cases"].append(case)
                print(f"N={n:6d} ranks={ranks}  bare lmp physics only {physics / 1e6:7.3f} M, with event dumps "
                      f"{bare / 1e6:7.3f} M, engine {wall / 1e6:7.3f} M atom-steps/s; engine overhead "
                      f"{100 * case['engine_overhead']:+.1f}%", flush=True)
    by = {(c["n_particles"], c["ranks"]): c for c in results["cases"]}
    for key, label in (("engine_wall_atom_steps_per_s", "engine"), ("bare_lmp_atom_steps_per_s", "bare_events"),
                       ("bare_lmp_physics_atom_steps_per_s", "bare")):
        results[f"speedup_2_ranks_n10000_{label}"] = by[(10000, 2)][key] / by[(10000, 1)][key]
    load = os.getloadavg()
    results["load_average_at_end"] = load
    print(f"N=10000 speed-up 2 ranks / 1 rank: engine {results['speedup_2_ranks_n10000_engine']:.2f}x, "
          f"bare with event dumps {results['speedup_2_ranks_n10000_bare_events']:.2f}x, "
          f"bare physics {results['speedup_2_ranks_n10000_bare']:.2f}x (load average {load[0]:.2f})")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, results)
    rows = ["| N | ranks | bare lmp, physics | bare lmp, with event dumps | engine (wall clock) | engine overhead |",
            "| --- | --- | --- | --- | --- | --- |"]
    for c in results["cases"]:
        rows.append(f"| {c['n_particles']} | {c['ranks']} | {c['bare_lmp_physics_atom_steps_per_s'] / 1e6:.1f} M "
                    f"| {c['bare_lmp_atom_steps_per_s'] / 1e6:.1f} M | {c['engine_wall_atom_steps_per_s'] / 1e6:.1f} M "
                    f"| {100 * c['engine_overhead']:+.1f}% |")
    out.with_suffix(".md").write_text(
        f"# LAMMPS engine benchmark (`granlmp bench lammps`)\n\n"
        f"LAMMPS {results['lammps_version']}; atom-steps per second, best of {args.repeat} runs of "
        f"{args.time:g} time units each; area fraction 0.3, r = 0.99, default lammps settings. "
        f"Load average at the end: {load[0]:.2f}.\n\n" + "\n".join(rows) + "\n\n"
        f"Speed-up of 2 ranks over 1 at N = 10^4: engine {results['speedup_2_ranks_n10000_engine']:.2f}x, "
        f"bare lmp with event dumps {results['speedup_2_ranks_n10000_bare_events']:.2f}x, "
        f"bare lmp physics only {results['speedup_2_ranks_n10000_bare']:.2f}x.\n")
    return 0

if __name__ == "__main__":
    sys.exit(_worker())
