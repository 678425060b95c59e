"""Benchmark of the LAMMPS engine (issue 4): ``python benchmarks/bench_lammps.py [--time T]``.

Bare ``lmp`` on inputs/lammps/heated_box.in against the full engine, 1 and 2
ranks, N = 1000 (area fraction 0.3, r = 0.99) and N = 10^4; writes
benchmarks/results/lammps.json.
"""

import sys

from granlmp.lammps.engine import bench_main

if __name__ == "__main__":
    sys.exit(bench_main(sys.argv[1:]))
