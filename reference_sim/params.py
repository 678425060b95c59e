"""The engine's parameters: plain numbers, no scene.

:class:`EngineParams` is everything :class:`~reference_sim.simulation.Simulation` and
:class:`~reference_sim.sampling.StopLoop` read about the system, the heated wall, the
engine's knobs and what is measured.  The adapter from a scene is
``granlmp.reference.params_from_scene``; this package knows nothing of scenes.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from reference_sim import core

#: heated-wall kinds, by the index the kernels use (core.WALL_THERMAL, WALL_SPECULAR, WALL_MAXWELL);
#: the same names, in the same order, as the scene's (a test checks it)
HEATED_WALL_KINDS = ("thermal", "specular", "maxwell")
assert (HEATED_WALL_KINDS.index("thermal"), HEATED_WALL_KINDS.index("specular"),
        HEATED_WALL_KINDS.index("maxwell")) == (core.WALL_THERMAL, core.WALL_SPECULAR, core.WALL_MAXWELL)
#: far-wall kinds (x = length), by the kernels' index (core.FAR_ELASTIC, FAR_THERMAL)
FAR_WALL_KINDS = ("elastic", "thermal")
assert (FAR_WALL_KINDS.index("elastic"), FAR_WALL_KINDS.index("thermal")) == (core.FAR_ELASTIC, core.FAR_THERMAL)


@dataclass(frozen=True)
class EngineParams:
    """One run's parameters, in the engine's units (disk diameter, mass and wall temperature scale).

    Attributes
    ----------
    n_particles : int
    length, width : float
        The box [0, length] x [0, width] [length]; the heated wall is at x = 0.
    restitution : float
        Normal coefficient of restitution r.
    wall_kind : str
        One of :data:`HEATED_WALL_KINDS`.
    wall_temperature : float
        T_w [energy].
    accommodation : float
        The Maxwell wall's accommodation (diffuse fraction).
    tc : float
        Collisions within tc [time] of a disk's previous one are elastic (the TC model).
    watchdog_window : float
        [time]; with ``watchdog_events``: the kernel stops when that many consecutive
        events advance time by less than this.
    watchdog_events : int
    bins : int
        Profile bins along x (the collisional stress is binned on them).
    blocks : int
        Blocks of the sampling window (the stop loop's block sums).
    flights : bool
        Record free flights (mean free path).
    flights_from : float
        [time] Flights are recorded from this time on (the start of the sampling window).
    rng : numpy.random.Generator or None
        The engine's random stream (wall re-emission), at its start.  Each
        :class:`Simulation` made from these parameters draws from its own copy, so one
        ``EngineParams`` makes the same run every time.  Not compared, not shown.
    far_wall_kind : str
        One of :data:`FAR_WALL_KINDS`: ``elastic`` (specular, the default) or ``thermal``
        (re-emission towards -x by the heated wall's law at ``far_wall_temperature``).
    far_wall_temperature : float
        [energy], > 0; read only by a thermal far wall.
    """

    n_particles: int
    length: float
    width: float
    restitution: float
    wall_kind: str
    wall_temperature: float
    accommodation: float
    tc: float
    watchdog_window: float
    watchdog_events: int
    bins: int
    blocks: int
    flights: bool
    flights_from: float
    rng: np.random.Generator | None = field(default=None, compare=False, repr=False)
    far_wall_kind: str = "elastic"
    far_wall_temperature: float = 1.0

    def __post_init__(self):
        if self.wall_kind not in HEATED_WALL_KINDS:
            raise ValueError(f"wall_kind must be one of {HEATED_WALL_KINDS}, got {self.wall_kind!r}")
        if self.far_wall_kind not in FAR_WALL_KINDS:
            raise ValueError(f"far_wall_kind must be one of {FAR_WALL_KINDS}, got {self.far_wall_kind!r}")
        if not self.far_wall_temperature > 0:
            raise ValueError(f"far_wall_temperature must be > 0, got {self.far_wall_temperature!r}")

    @property
    def wall_kind_index(self) -> int:
        """The kernels' code of the heated wall's kind (core.WALL_THERMAL, ...)."""
        return HEATED_WALL_KINDS.index(self.wall_kind)

    @property
    def far_wall_kind_index(self) -> int:
        """The kernels' code of the far wall's kind (core.FAR_ELASTIC, FAR_THERMAL)."""
        return FAR_WALL_KINDS.index(self.far_wall_kind)

    def new_rng(self) -> np.random.Generator:
        """A copy of :attr:`rng` at its start (ValueError if there is none)."""
        if self.rng is None:
            raise ValueError("EngineParams.rng is None: pass rng= to the Simulation or set it here")
        return copy.deepcopy(self.rng)
