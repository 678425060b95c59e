"""What ``granlmp tradeoff`` measures: the quantities compared, the LAMMPS settings and their
grids, the accuracy thresholds and the sizes of the extra runs.

Shared by the command (:mod:`granlmp.workflows.tradeoff`) and its tables
(:mod:`granlmp.workflows.tradeoff_report`).
"""

from __future__ import annotations

from dataclasses import dataclass

from granlmp.scene import SceneError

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

    def overrides(self) -> dict:
        return {"lammps.normal_model": self.model, "lammps.stiffness": float(self.stiffness),
                "lammps.steps_per_contact": float(self.steps)}


#: the LAMMPS engine's default setting (inputs/scenes and granlmp.scene)
DEFAULT_SETTING = Setting("hooke", 1e5, 15)


def parse_settings(text: str) -> list[Setting]:
    """``"hooke:1e5:15,hertz:1e5:5"`` -> settings (model:stiffness:steps per contact)."""
    out = []
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            model, k, steps = parts[0], float(parts[1]), float(parts[2])
        except (IndexError, ValueError):
            raise SceneError("--settings", f"{item!r} is not model:stiffness:steps, e.g. hooke:1e5:15") from None
        if model not in ("hooke", "hertz") or len(parts) != 3:
            raise SceneError("--settings", f"{item!r}: model must be hooke or hertz (model:stiffness:steps)")
        out.append(Setting(model, k, steps))
    return out
