"""The exact engine's adapter: a scene and a run directory to :mod:`reference_sim`.

:func:`run_scene` (a scene in, a run directory out; :mod:`granlmp.reference.engine`) and
:func:`params_from_scene` (a scene's plain parameters for
:class:`reference_sim.simulation.Simulation`; :mod:`granlmp.reference.params`).  The
manifest of a run directory is not written here (``granlmp.runs`` writes it).
"""

from granlmp.errors import RunError
from granlmp.reference.engine import ENGINE_NAME, ENGINE_VERSION, run_scene
from granlmp.reference.params import params_from_scene

__all__ = ["ENGINE_NAME", "ENGINE_VERSION", "RunError", "params_from_scene", "run_scene"]
