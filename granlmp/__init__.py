"""granlmp: a LAMMPS-backed validation toolkit for granular hydrodynamics in two dimensions.

The Python API (README, "From Python"): :func:`load_scene`, :func:`run`, :func:`open_run`
and :func:`validate`.  Names are loaded on first use, so importing granlmp (or
``granlmp.analysis``) imports nothing else, LAMMPS least of all.
"""

import importlib

__version__ = "0.1.0"
#: public name -> the module that defines it
_EXPORTS = {
    "Scene": "granlmp.scene", "SceneError": "granlmp.scene", "scene_from_dict": "granlmp.scene",
    "load_scene": "granlmp.api",
    "run": "granlmp.runs", "open_run": "granlmp.runs", "Run": "granlmp.runs",
    "validate": "granlmp.workflows.validate", "Validation": "granlmp.workflows.validate",
    "GranlmpError": "granlmp.errors", "InputError": "granlmp.errors", "RunFailure": "granlmp.errors",
}
__all__ = [*_EXPORTS, "__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'granlmp' has no attribute {name!r}")
