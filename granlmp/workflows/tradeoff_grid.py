"""What ``granlmp tradeoff`` measures: the quantities compared, the LAMMPS settings and their
grids, the accuracy thresholds and the sizes of the extra runs; for the answer to
``--tolerance``/``--budget``, the tolerances, the budget and each run's value of a quantity.

Shared by the command (:mod:`granlmp.workflows.tradeoff`) and its tables
(:mod:`granlmp.workflows.tradeoff_report`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from granlmp.paths import parse_float
from granlmp.scene import Scene, SceneError, check_tolerance
from granlmp.workflows.validate import PROFILES, TILTS, scene_tolerances

#: profiles compared; pressure_xx is P_xx(x), kinetic plus collisional (granlmp.analysis.measure.stress), which
#: momentum balance makes the far-wall pressure at every x: where soft contacts shorten the
#: effective diameter it shows first
QUANTITIES = ("density_ratio", "temperature", "mean_free_path", "pressure_xx")
#: quantities that are one number across the bins (P_xx is the far-wall pressure at every x):
#: a single run's offset is not averaged down over the bins, so only means of several LAMMPS
#: seeds resolve their errors (measured: in the dense scene the single runs of every setting,
#: which all start from the same state, read 4-12% low; the 8-seed means of the default do not)
ONE_NUMBER = ("pressure_xx",)
NAMES = {"density_ratio": "density", "temperature": "temperature", "mean_free_path": "mean free path",
         "pressure_xx": "pressure P_xx"}
THRESHOLDS = (0.01, 0.03, 0.10)
TARGET_DENSITY_ERROR = 0.01

#: The full grid: (normal model, stiffness, steps per contact).  Not the full product
#: (4 x 5 x 2 = 40 runs): each axis is covered through the default (hooke, 1e5, 15) —
#: stiffness 1e3 ... 1e6 at 15 steps, steps 5 ... 50 at 1e5, for both models — plus the
#: cheapest corner (hooke 1e4, 5 steps).  Soft settings the engine refuses (predicted
#: overlap above 0.1 d) are rows with the engine's message.
GRID_FULL = (
    ("hooke", 1e3, 15), ("hooke", 1e4, 15), ("hooke", 1e5, 15), ("hooke", 1e6, 15),
    ("hooke", 1e5, 5), ("hooke", 1e5, 10), ("hooke", 1e5, 30), ("hooke", 1e5, 50),
    ("hooke", 1e4, 5),
    ("hertz", 1e4, 15), ("hertz", 1e5, 15), ("hertz", 1e6, 15),
    ("hertz", 1e5, 5), ("hertz", 1e5, 50),
)
#: --quick: two runnable settings and one refusal (the machinery, not the answer).
GRID_QUICK = (("hooke", 1e5, 15), ("hertz", 1e5, 5), ("hooke", 1e3, 15))
TC_FULL = (0.0, 1e-8, 1e-5, 1e-4)
TC_QUICK = (1e-4,)
#: extra reference seeds: the noise floor and the check of the block errors
SEEDS_FULL = 7
SEEDS_QUICK = 2
#: the compiled-against-interpreted runs: samples, and events aimed at (at most this time)
SPEED_RUN_SAMPLES = 40
#: LAMMPS seeds beyond the first (``--lammps-seeds``) are scene seed + this + j, apart from
#: the reference seeds
LAMMPS_SEED_OFFSET = 1000
SPEED_RUN_EVENTS = 200_000
SPEED_RUN_MAX_TIME = 20_000.0


@dataclass(frozen=True)
class Setting:
    """One LAMMPS setting: normal model, stiffness [energy/length^2], steps per contact."""

    model: str
    stiffness: float
    steps: float

    @classmethod
    def of_row(cls, row: dict) -> "Setting":
        """The setting of a table row (``normal_model``, ``stiffness``, ``steps_per_contact``,
        numbers or their CSV text)."""
        return cls(row["normal_model"], float(row["stiffness"]), float(row["steps_per_contact"]))

    @property
    def key(self) -> str:
        return f"lammps_{self.model}_k{self.stiffness:.0e}_s{self.steps:g}".replace("+", "")

    @property
    def label(self) -> str:
        return f"{self.model} k={self.stiffness:.0e} s={self.steps:g}".replace("+0", "").replace("+", "")

    @property
    def spec(self) -> str:
        """The setting in ``--settings`` syntax, e.g. ``hertz:1e5:5``."""
        return f"{self.model}:{_number(self.stiffness)}:{_number(self.steps)}"

    @property
    def words(self) -> str:
        """e.g. "hertz k=1e5, 5 steps per contact"."""
        return f"{self.model} k={_number(self.stiffness)}, {_number(self.steps)} steps per contact"

    def overrides(self) -> dict:
        return {"lammps.normal_model": self.model, "lammps.stiffness": float(self.stiffness),
                "lammps.steps_per_contact": float(self.steps)}


#: the LAMMPS engine's default setting (inputs/scenes and granlmp.scene)
DEFAULT_SETTING = Setting("hooke", 1e5, 15)


def _number(v: float) -> str:
    """1e5 for 100000.0, 15 for 15.0, 2.5e4 for 25000.0: the shortest text that reads back."""
    g = f"{v:g}"
    e = f"{v:.6e}".split("e")
    sci = f"{e[0].rstrip('0').rstrip('.')}e{int(e[1])}"
    return sci if len(sci) < len(g) else g


def parse_settings(text: str) -> list[Setting]:
    """``"hooke:1e5:15,hertz:1e5:5"`` -> settings (model:stiffness:steps per contact)."""
    out = []
    if not text.strip(",; \t"):
        raise SceneError("--settings", "empty: give at least one model:stiffness:steps, e.g. hooke:1e5:15")
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            model, k, steps = parts[0], parse_float(parts[1]), parse_float(parts[2])
        except (IndexError, ValueError):
            raise SceneError("--settings", f"{item!r} is not model:stiffness:steps, e.g. hooke:1e5:15") from None
        if model not in ("hooke", "hertz") or len(parts) != 3:
            raise SceneError("--settings", f"{item!r}: model must be hooke or hertz (model:stiffness:steps)")
        out.append(Setting(model, k, steps))
    return out


# ----------------------------------------------------------------------------- the answer's inputs
#: quantities compared when --tolerance names none and the scene's [validate] table is empty
ANSWER_QUANTITIES = ("density_ratio", "pressure_far_wall")
#: the default candidates of the answer: GRID_FULL (each axis through the default, both models)
GRID_ANSWER = GRID_FULL
_UNITS = {"s": 1.0, "m": 60.0, "min": 60.0, "h": 3600.0}


def parse_budget(text) -> float:
    """``"45s"``, ``"30m"``, ``"2h"`` (or a number of seconds) -> seconds, > 0."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*(s|m|min|h)?\s*", str(text))
    if not m or not float(m.group(1)) > 0:
        raise SceneError("--budget", f"{text!r} is not a duration; allowed a number > 0 with s, m or h, e.g. 30m")
    return float(m.group(1)) * _UNITS[m.group(2) or "s"]


def answer_tolerances(scene: Scene, specs) -> dict:
    """The quantities of the answer and their tolerances: each ``--tolerance`` item
    ``quantity=value`` (validate's syntax, :func:`granlmp.workflows.validate.parse_tolerances`),
    or a bare ``quantity`` for validate's default for it (the scene's [validate] table over
    :data:`granlmp.scene.VALIDATE_TOLERANCES`); none given: the scene's [validate] table, else
    :data:`ANSWER_QUANTITIES` at their defaults."""
    defaults = scene_tolerances(scene)
    items = [i.strip() for spec in ([specs] if isinstance(specs, str) else specs or [])
             for i in spec.split(",") if i.strip()]
    if not items:
        items = list(dict(scene.validate)) or list(ANSWER_QUANTITIES)
    out = {}
    for item in items:
        name, _, value = (t.strip() for t in item.partition("="))
        if not value:
            value = defaults.get(name, 0.05)
        q, t = check_tolerance(scene, f"--tolerance {name}", name, value)
        out[q] = t
    return out


class Statistic:
    """One number per run for each compared quantity, as validate compares it: a scalar as it
    is; a profile as sum_i c_i q_i / qbar_i, qbar the reference seeds' mean, c_i the weights
    1/(relative seed scatter)^2, normalised (the density tilt: their weighted slope against x
    times the span, as :func:`granlmp.analysis.stats.agreement.compare_profile_runs`).  The
    weights are fixed by the reference seeds given here, before any LAMMPS run is seen."""

    def __init__(self, quantities, reference_values: list):
        self.quantities = tuple(quantities)
        self.coef: dict = {}
        for q in self.quantities:
            if q not in PROFILES and q not in TILTS:
                continue
            col = TILTS.get(q, q)
            a = np.array([v.profiles[col] for v in reference_values], float)
            x = np.asarray(reference_values[0].x, float)
            with np.errstate(invalid="ignore", divide="ignore"):
                qbar = a.mean(axis=0)
                rel = a.std(axis=0, ddof=1) / np.abs(qbar)
            ok = np.isfinite(qbar) & (qbar != 0) & np.isfinite(rel) & (rel > 0)
            if q == "pressure_xx":
                ok &= np.asarray(reference_values[0].reachable, bool)
            w = np.where(ok, 1.0 / np.where(ok, rel, 1.0) ** 2, 0.0)
            w /= w.sum()
            c = w
            if q in TILTS:
                dx = np.where(ok, x - w @ np.where(ok, x, 0.0), 0.0)
                c = w * dx / (w @ dx ** 2) * (x[ok].max() - x[ok].min())
            self.coef[q] = (col, c, np.where(ok, qbar, 1.0), ok)

    def of(self, values) -> dict:
        """quantity -> this run's number (NaN where it did not measure a used bin)."""
        out = {}
        for q in self.quantities:
            if q in self.coef:
                col, c, qbar, ok = self.coef[q]
                prof = np.asarray(values.profiles[col], float)
                out[q] = float((np.where(ok, prof, 0.0) / qbar) @ c) if np.isfinite(prof[ok]).all() else math.nan
            else:
                out[q] = float(values.scalars.get(q, math.nan))
        return out


# ----------------------------------------------------------------------------- the noise against sampling time
#: reference seeds at SHORT_FACTOR of the sampling time: how the noise falls with the sampling time
SHORT_SEEDS, SHORT_FACTOR = 8, 0.25
#: the noise exponent beta (error ~ T^-beta) above which it falls as 1/sqrt(T), below which it is frozen
SQRT_T_BETA, FROZEN_BETA = 0.35, 0.15


def short_scene(scene: Scene, factor: float = SHORT_FACTOR) -> Scene | None:
    """The scene at ``factor`` of its sampling time, the same equilibration (None where that is
    not a valid scene); the scene itself at factor 1."""
    if factor == 1:
        return scene
    t = scene.run.sampling_time * factor
    blocks = max(2, min(scene.run.blocks, int(t / scene.run.sample_interval) // 2))
    try:
        return scene.with_overrides({"run.sampling_time": t, "run.blocks": blocks}, source="tradeoff")
    except SceneError:
        return None


def run_length_inputs(ref: dict, scaling: dict, tolerances: dict) -> dict:
    """Per quantity, what :func:`granlmp.analysis.stats.sequential.choose_run_length` weighs, from the
    reference seeds {seed: {quantity: value}} (their scatter stands in for one LAMMPS run's) and
    :func:`noise_scaling` (its exponent less its error, in [0, 0.5]; 0 where not measured)."""
    out = {}
    for q, tol in tolerances.items():
        sd = relative_sd(ref, q)
        if not math.isfinite(sd):
            continue
        s = scaling.get(q)
        beta = min(max(s["beta"] - s["error"], 0.0), 0.5) if s else 0.0
        out[q] = {"sd": sd, "se_ref": sd / math.sqrt(len(ref)), "beta": beta, "tolerance": tol}
    return out


def noise_scaling(full: dict, short: dict, factor: float = SHORT_FACTOR) -> dict:
    """Per quantity: beta of error ~ T^-beta from the seed scatter at two sampling times, its
    error (ln s has error 1/sqrt(2 (n - 1))), and the verdict: ``1/sqrt(T)``, ``frozen`` or
    ``between`` (:data:`SQRT_T_BETA`, :data:`FROZEN_BETA`)."""
    out = {}
    for q in full:
        a = np.array([v for v in full[q] if math.isfinite(v)])
        b = np.array([v for v in short.get(q, []) if math.isfinite(v)])
        if a.size < 3 or b.size < 3 or a.std(ddof=1) == 0:
            continue
        beta = math.log(b.std(ddof=1) / a.std(ddof=1)) / math.log(1 / factor)
        err = math.sqrt(1 / (2 * (a.size - 1)) + 1 / (2 * (b.size - 1))) / math.log(1 / factor)
        kind = "1/sqrt(T)" if beta >= SQRT_T_BETA else "frozen" if beta <= FROZEN_BETA else "between"
        out[q] = {"beta": beta, "error": err, "kind": kind, "seeds": [int(a.size), int(b.size)]}
    return out


def relative_sd(values: dict, q: str) -> float:
    """The seed scatter of quantity q over {seed: {quantity: value}}, relative to its mean."""
    v = np.array([x[q] for x in values.values() if math.isfinite(x[q])])
    return float(v.std(ddof=1) / abs(v.mean())) if v.size > 2 and v.mean() else math.nan
