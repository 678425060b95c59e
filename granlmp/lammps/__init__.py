"""The LAMMPS engine: soft-sphere DEM of the scene (pair granular, coeff_restitution).

Importing this package does not import LAMMPS; :func:`run_scene` loads it on first use.
"""
