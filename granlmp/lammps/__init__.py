"""The LAMMPS engine: soft-sphere DEM of the scene (pair granular, coeff_restitution).

What users import is named here: :func:`run_scene`, :class:`RunError`,
:func:`time_step` and :func:`effective_restitution`.  The modules, by concern:

* ``contact``: the contact model and the time step it sets;
* ``inputs``: the ``-var`` values of ``inputs/lammps/heated_box.in``, the data file, the command line;
* ``events``: readers of the event dumps and stress files, the wall and flight tallies;
* ``driver``: one run, interval by interval, and its outputs;
* ``runstate``: what a resume needs: checkpoint.npz as data and the restart file it vouches for;
* ``launch``: :func:`run_scene`, serial or under mpiexec (``python -m granlmp.lammps`` is one rank);
* ``lifeline``: MPI ranks that die with the process that launched them;
* ``loader``: loads the LAMMPS Python module;
* ``analyse``: profiles from a LAMMPS dump alone.

Importing this package does not import LAMMPS; :func:`run_scene` loads it on first use
(:func:`granlmp.lammps.loader.load_lammps`).
"""

from granlmp.lammps.contact import RunError, effective_restitution, time_step
from granlmp.lammps.launch import run_scene

__all__ = ["RunError", "effective_restitution", "run_scene", "time_step"]
