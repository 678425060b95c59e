"""The exact event-driven engine for inelastic hard disks (numba-compiled Python).

It depends on numpy, numba and the standard library only.  The kernels are in
:mod:`reference_sim.core`, the state in :mod:`reference_sim.simulation` (a
:class:`Simulation` made from plain :class:`EngineParams`), the stops in
:mod:`reference_sim.sampling`, the checks of its own snapshots in
:mod:`reference_sim.snapshot`.  Running a scene into a run directory is the adapter's
job: ``granlmp.reference.run_scene``.
"""

__version__ = "0.1.0"

from reference_sim.params import HEATED_WALL_KINDS, EngineParams  # noqa: E402
from reference_sim.simulation import JIT_ENABLED, SNAPSHOT_VERSION, Simulation  # noqa: E402
from reference_sim.snapshot import SnapshotError  # noqa: E402

__all__ = ["EngineParams", "HEATED_WALL_KINDS", "JIT_ENABLED", "SNAPSHOT_VERSION", "Simulation",
           "SnapshotError", "__version__"]
