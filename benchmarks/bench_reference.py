"""Benchmark of the event-driven reference engine (see benchmarks/reference.py).

    python benchmarks/bench_reference.py [--sizes 1000 10000 100000] [--out FILE.json]
    python benchmarks/bench_reference.py --tc-scan      # the measurement behind the default tc
    python benchmarks/bench_reference.py --memory-scan  # cost per collision against the state size
    python benchmarks/bench_reference.py --run-speed    # granlmp run against its kernel, and its fixed cost
"""

import sys

from benchmarks.reference import main

if __name__ == "__main__":
    sys.exit(main())
