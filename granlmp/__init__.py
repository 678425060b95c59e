"""granlmp: a LAMMPS-backed validation toolkit for granular hydrodynamics in two dimensions.

Importing granlmp does not import LAMMPS; the LAMMPS engine loads it on first use
(:func:`granlmp.lammps.loader.load_lammps`).
"""

from granlmp.scene import Scene, SceneError, load_scene, scene_from_dict

__version__ = "0.1.0"
__all__ = ["Scene", "SceneError", "load_scene", "scene_from_dict", "__version__"]
