"""The exact event-driven engine for inelastic hard disks (numba-compiled Python).

Entry points: :func:`run_scene` (a scene in, a run directory out) and
``benchmarks.reference.main`` (the benchmark).  The kernels are in
:mod:`reference_sim.core`, the stops in :mod:`reference_sim.sampling`, the state in
:mod:`reference_sim.simulation`.
"""

import contextlib
import gc


@contextlib.contextmanager
def collection_paused():
    """No garbage collection inside.  Importing numba and loading the compiled code make some
    10^5 objects that live as long as the process; collecting while they are made cost a run
    0.08 s of CPU in the import and 0.05 s in the set-up (measured)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


with collection_paused():
    from reference_sim.engine import ENGINE_VERSION as __version__
    from reference_sim.engine import RunError, run_scene

__all__ = ["RunError", "collection_paused", "run_scene", "__version__"]
