"""Benchmark of the LAMMPS engine: ``python benchmarks/bench_lammps.py [--repeat K]`` (see benchmarks/lammps.py).

Bare ``lmp`` on inputs/lammps/heated_box.in against ``granlmp run``, side by side, with
and without the mean free path, 1 and 2 ranks, N = 1000 (area fraction 0.3, r = 0.99)
and N = 10^4; writes benchmarks/results/lammps.json and lammps.md.
"""

import sys
from pathlib import Path

# run as a script, this directory is first on sys.path, and its lammps.py would be found
# as the LAMMPS Python module ``lammps``
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

from benchmarks.lammps import bench_main  # noqa: E402  (after the path is fixed)

if __name__ == "__main__":
    sys.exit(bench_main(sys.argv[1:]))
