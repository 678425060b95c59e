"""``python -m granlmp.lammps --worker OUT [--resume] [--quiet]``: one MPI rank of a run.

:func:`granlmp.lammps.launch.run_scene` starts it under mpiexec; it is not a user command.
"""

import sys

from granlmp.lammps.launch import worker_main

if __name__ == "__main__":
    sys.exit(worker_main())
