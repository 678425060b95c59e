"""Benchmark of the event-driven engine, and the measurement behind the default TC time.

``python benchmarks/reference.py [options]`` from the checkout's root (the benchmarks are
not installed with granlmp):

* N = 1000, area fraction 0.3, r = 0.99, thermal wall, in steady state (after
  ``--equilibration`` time units): collisions and events per second of the
  compiled kernels, and of the same kernels in the interpreter
  (``NUMBA_DISABLE_JIT=1``, a subprocess started from the same steady state).
* Scaling: N = 1e3, 1e4, 1e5 at the same area fraction, each measured after 20
  collisions per disk (the r = 0.99 heated gas: at N = 1e3 the measurement spans
  thousands of time units, at 1e5 tens, so the gas states differ), and the same
  for an elastic gas with specular walls, whose equilibrium state is the same at
  every N: there only the algorithm's cost per collision differs.

* A real run against its kernel (``--run-speed`` alone): ``granlmp run`` in a fresh
  process on N = 1000 in a 51.17 x 51.17 box (r = 0.99, thermal wall, 2000 time units,
  a sample every time unit, 20 bins, no flights or histograms) and on the demo scene (with
  both), beside the kernel alone on the same events, and where the rest of the process's
  time goes: start-up (interpreter, imports, exit), setup (placement, the compiled code
  loaded), the stops' compiled work, the interpreter's work between calls, outputs.

``--memory-scan`` measures the cost per collision of the elastic gas against the
size of the state the kernels read at random, beside the latency of a dependent
load over that many bytes and the times of the engine's own tree update and pair
search on that state (docs/reference_engine.md, "Speed").

``--tc-scan`` instead measures the effect of the TC time on a dense (area
fraction 0.73, rho/rho_c = 0.8, the paper's dense limit) r = 0.9 gas: profiles
of T and density against the smallest tc, the fraction of TC collisions and the
speed (docs/reference_engine.md explains the choice of the default).

Results are printed and written as JSON and markdown (``--out``, default
benchmarks/results/reference.json and .md).  Wall-clock numbers depend on the
machine's load; the load average is recorded with them.

This module is the command, the default benchmark and the markdown; the rates are in
benchmarks/reference_rates.py, the run-speed section in benchmarks/reference_run_speed.py,
the TC and collapse scans in benchmarks/reference_scans.py, the memory scan in
benchmarks/reference_memory.py.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

if __name__ == "__main__":  # as a script this directory is first on sys.path (its lammps.py would be
    HERE = Path(__file__).resolve().parent  # found as the LAMMPS Python module): the checkout's root instead
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
    sys.path.insert(0, str(HERE.parent))

import numba  # noqa: E402  (after the path is fixed)

from benchmarks.reference_memory import markdown_memory, memory_scan, plot_memory  # noqa: E402
from benchmarks.reference_rates import (_print, machine, measure_fresh,  # noqa: E402
                                        measure_interpreted, measure_steady)
from benchmarks.reference_run_speed import markdown_run_speed, run_speed  # noqa: E402
from benchmarks.reference_scans import (collapse_scan, markdown_collapse_scan,  # noqa: E402
                                        markdown_tc_scan, tc_scan)

DEFAULT_OUT = Path("benchmarks/results/reference.json")
#: the sections of a report, by the key that marks it, in the order they are looked for;
#: a report without any is the default benchmark's
SECTIONS = (("scenes", markdown_run_speed), ("runs", markdown_tc_scan), ("memory", markdown_memory),
            ("collapse", markdown_collapse_scan))


def benchmark(args) -> dict:

    report = {"engine": "reference", "numba": numba.__version__, "machine_before": machine()}
    steady, state = measure_steady(1000, args.equilibration, args.collisions)
    report["steady_n1000_compiled"] = steady
    _print("compiled, N=1000, steady state", steady)
    if not args.no_interpreted:
        interp = measure_interpreted(1000, state, args.interpreted_seconds)
        report["steady_n1000_interpreted"] = interp
        _print("interpreted, N=1000, steady state", interp)
    scaling = {}
    for n in args.sizes:
        scaling[str(n)] = measure_fresh(n)
        _print(f"compiled, N={n}, after 20 collisions per disk", scaling[str(n)])
    report["scaling"] = scaling
    elastic = {}
    for n in args.sizes:
        elastic[str(n)] = measure_fresh(n, elastic=True)
        _print(f"compiled, N={n}, elastic equilibrium (r = 1, specular walls)", elastic[str(n)])
    report["scaling_elastic"] = elastic
    sizes = [str(n) for n in args.sizes]
    if len(sizes) > 1:
        for key, table in (("scaling_drop", scaling), ("scaling_drop_elastic", elastic)):
            for unit in ("s", "cpu_s"):
                first = table[sizes[0]][f"collisions_per_{unit}"]
                last = table[sizes[-1]][f"collisions_per_{unit}"]
                report[key + ("" if unit == "s" else "_cpu")] = 1.0 - last / first
            print(f"{key}: drop in collisions/s from N={sizes[0]} to N={sizes[-1]}: "
                  f"{100 * report[key]:.1f}% (per CPU second: {100 * report[key + '_cpu']:.1f}%)")
    if not args.no_run_speed:
        report["run_speed"] = run_speed(args)
    report["machine_after"] = machine()
    return report


def markdown(report: dict) -> str:
    lines = ["# reference_sim benchmark", ""]
    mb = report.get("machine_before", {})
    lines.append(f"Machine: {mb.get('platform')}, {mb.get('cpus')} CPUs, load average before "
                 f"{mb.get('load_average')}, after {report.get('machine_after', {}).get('load_average')}.")
    lines.append("")
    for key, section in SECTIONS:
        if key in report:
            return "\n".join(lines + section(report)) + "\n"
    lines += ["| case | collisions/s | events/s | collisions / CPU s | events / CPU s | collisions measured |",
              "| --- | --- | --- | --- | --- | --- |"]
    cases = [(report[k], t) for k, t in (("steady_n1000_compiled", "N=1000 steady, compiled"),
                                         ("steady_n1000_interpreted", "N=1000 steady, interpreted"))
             if k in report]
    cases += [(r, f"N={n} after 20 collisions/disk, compiled") for n, r in report.get("scaling", {}).items()]
    cases += [(r, f"N={n} elastic equilibrium, compiled") for n, r in report.get("scaling_elastic", {}).items()]
    for r, title in cases:
        lines.append(f"| {title} | {r['collisions_per_s']:,.0f} | {r['events_per_s']:,.0f} | "
                     f"{r['collisions_per_cpu_s']:,.0f} | {r['events_per_cpu_s']:,.0f} | {r['collisions']:,} |")
    if "scaling_drop" in report:
        lines += ["", f"Drop in collisions/s over the sizes: {100 * report['scaling_drop']:.1f}% "
                      f"(per CPU second {100 * report['scaling_drop_cpu']:.1f}%); elastic equilibrium: "
                      f"{100 * report['scaling_drop_elastic']:.1f}% "
                      f"(per CPU second {100 * report['scaling_drop_elastic_cpu']:.1f}%)."]
    if "run_speed" in report:
        lines += [""] + markdown_run_speed(report["run_speed"])
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/reference.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="JSON file (markdown beside it); default benchmarks/results/reference.json, "
                             "or reference_tc_scan.json with --tc-scan")
    parser.add_argument("--equilibration", type=float, default=500.0, help="time units before the steady-state measurement")
    parser.add_argument("--collisions", type=int, default=5_000_000, help="collisions measured in steady state")
    parser.add_argument("--interpreted-seconds", type=float, default=15.0)
    parser.add_argument("--no-interpreted", action="store_true")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000])
    parser.add_argument("--tc-scan", action="store_true", help="measure the effect of tc instead")
    parser.add_argument("--tc-values", type=float, nargs="+", default=[0.0, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4],
                        help="the first is the reference, also run with seeds 2 and 3 for the noise level")
    parser.add_argument("--collapse-scan", action="store_true",
                        help="dense r = 0.5 and r = 0 gases at each --tc-values: finished or stopped, and cost")
    parser.add_argument("--tc-sampling-time", type=float, default=100.0)
    parser.add_argument("--memory-scan", action="store_true",
                        help="cost per collision against the state size, with the memory latency at that size")
    parser.add_argument("--memory-sizes", type=int, nargs="+",
                        default=[1000, 3000, 10_000, 30_000, 100_000, 300_000])
    parser.add_argument("--memory-collisions", type=int, default=2_000_000,
                        help="memory scan: at least this many collisions per measurement")
    parser.add_argument("--repeat", type=int, default=3, help="memory scan: measurements per size, the fastest kept")
    parser.add_argument("--run-speed", action="store_true",
                        help="only a real granlmp run against its kernel, on the N = 1000 scene and the demo")
    parser.add_argument("--no-run-speed", action="store_true", help="leave that section out of the default run")
    parser.add_argument("--run-repeat", type=int, default=3, help="run speed: alternate measurements per scene")
    parser.add_argument("--run-time-scale", type=float, default=1.0,
                        help="run speed: the scenes' equilibration and sampling times times this")
    args = parser.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if args.memory_scan:
        report, default = memory_scan(args), DEFAULT_OUT.with_name("reference_memory.json")
    elif args.run_speed:
        report, default = run_speed(args), DEFAULT_OUT.with_name("reference_run_speed.json")
    elif args.collapse_scan:
        report, default = collapse_scan(args), DEFAULT_OUT.with_name("reference_collapse_scan.json")
    elif args.tc_scan:
        report, default = tc_scan(args), DEFAULT_OUT.with_name("reference_tc_scan.json")
    else:
        report, default = benchmark(args), DEFAULT_OUT
    out = args.out or default
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    out.with_suffix(".md").write_text(markdown(report))
    print(f"wrote {out} and {out.with_suffix('.md')}")
    if "memory" in report:
        plot_memory(report, out.with_suffix(".png"))
        print(f"wrote {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
