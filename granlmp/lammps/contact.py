"""The contact model of the LAMMPS engine and the time step it sets.

Time step (see docs/lammps_engine.md): the undamped binary contact time at
reduced mass 1/2, hooke ``t_c = pi / sqrt(2 k)``, hertz
``t_c = 2.9432 (1.25 / k)^(2/5) v^(-1/5)`` (pair granular hertz: F = k a delta,
a = sqrt(delta / 4)) at the relative speed
``v = 6 sqrt(T_w)``, divided by ``lammps.steps_per_contact`` and lowered so that
a sample interval is a whole number of steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from granlmp.lammps.loader import load_lammps
from granlmp.errors import RunError  # noqa: F401 (the engine's stop)
from granlmp.scene import Scene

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

