"""The exact event-driven engine for inelastic hard disks (numba-compiled Python).

Entry points: :func:`run_scene` (a scene in, a run directory out) and
``benchmarks.reference.main`` (the benchmark).  The kernels are in
:mod:`reference_sim.core`, the stops in :mod:`reference_sim.sampling`, the state in
:mod:`reference_sim.simulation`.
"""

from reference_sim.engine import ENGINE_VERSION as __version__
from reference_sim.engine import RunError, run_scene

__all__ = ["RunError", "run_scene", "__version__"]
