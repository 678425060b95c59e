"""Benchmark of the LAMMPS engine: bare ``lmp`` against ``granlmp run``, side by side, atom-steps per second.

``python benchmarks/lammps.py [--repeat K]`` from the checkout's root (the benchmarks are
not installed with granlmp).  For N = 1000 and 10^4 disks (area fraction 0.3,
r = 0.99, thermal wall, default lammps settings) on 1 and 2 ranks, each repeat runs,
back to back: bare ``lmp`` on inputs/lammps/heated_box.in with the same physics and no
measurement (``-var events 0``), the real ``granlmp run --engine lammps`` of the scene
without the mean free path (wall tallies by the plugin's fix wall/tally), and the same
scene asking for the mean free path (collisions and free flights by the plugin's fix
flight/tally; no event dump either).  Rates: bare, atom-steps over the
LAMMPS loop time of its log; engine, atom-steps over the run loop's wall time
(``wall_time_s`` of summary.json: LAMMPS, the per-interval sampling in Python, files).
Ratios engine / bare are taken within each repeat (the machine may be shared; runs
side by side see the same load) and their median is reported.  ``--baseline SRC`` adds,
in the same repeats, the ``granlmp run`` of another source tree (a checkout of an
earlier version, put first on PYTHONPATH), for before/after ratios measured side by
side.  Results are printed and written as JSON and markdown (``--out``, default
benchmarks/results/lammps.json and .md).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __name__ == "__main__":  # as a script this directory is first on sys.path, and this file
    HERE = Path(__file__).resolve().parent  # would be found as the LAMMPS Python module ``lammps``
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

from granlmp.lammps.inputs import (DATA_NAME, INPUT_FILE, LOG_NAME, PREFIX,  # noqa: E402  (after the path is fixed)
                                   command_line, input_variables, write_data_file)
from granlmp.lammps.loader import mpiexec_path  # noqa: E402
from granlmp.rundir import write_json  # noqa: E402
from granlmp.scene import Scene, dict_to_toml, scene_from_dict  # noqa: E402

#: Simulated time per run, by N (a run of about 1-3 s of LAMMPS at the bare rate).
SIM_TIME = {1000: 20.0, 10000: 4.0}
#: The runs of a repeat, in their order (the baseline's with ``--baseline``).
KINDS = ("bare", "engine", "engine_mfp")
BASELINE_KINDS = ("baseline", "baseline_mfp")
#: Engine runs that failed (and were run again, up to ATTEMPTS times), recorded in the results.
FAILURES: list = []
ATTEMPTS = 4


def _bench_dict(n: int, sim_time: float, mean_free_path: bool) -> dict:
    """N disks at area fraction 0.3 in a square, r = 0.99, sampled from t = 0 for ``sim_time``."""
    side = math.sqrt(n * math.pi / 4.0 / 0.3)
    return {"name": f"bench{n}", "system": {"n_particles": n, "length": side, "width": side, "restitution": 0.99},
            "run": {"equilibration_time": 0.0, "sampling_time": sim_time, "blocks": 2},
            "measure": {"mean_free_path": mean_free_path}}


def _bare_rate(scene: Scene, workdir: Path, n_procs: int) -> float:
    """Atom-steps/s of heated_box.in under the bundled lmp without measurements (from its log).

    ``run ... every`` splits the run into one run per interval: total atom-steps over
    total loop time.
    """
    workdir.mkdir(parents=True, exist_ok=True)
    write_data_file(workdir / DATA_NAME, scene)
    variables = input_variables(scene, str(workdir / PREFIX), start="data", data=str(workdir / DATA_NAME),
                                drive="lmp", events=0)
    lmp = str(Path(sys.executable).parent / "lmp")
    cmd = ([mpiexec_path(), "-n", str(n_procs)] if n_procs > 1 else []) + \
        [lmp, "-in", str(INPUT_FILE), "-log", str(workdir / LOG_NAME), "-screen", "none"] + command_line(variables)
    subprocess.run(cmd, check=True)
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms",
                       (workdir / LOG_NAME).read_text())
    seconds = sum(float(t) for t, steps, _ in loops if int(steps) > 0)
    atom_steps = sum(float(steps) * int(atoms) for _, steps, atoms in loops)
    return atom_steps / seconds


def _engine_rate(scene_file: Path, out: Path, n_procs: int, source: Path | None = None) -> tuple[float, dict]:
    """Atom-steps/s of ``granlmp run`` (a separate process, as a user runs it) over its loop's wall time.

    ``source``: run the granlmp of that source tree instead (first on PYTHONPATH).
    """
    env = dict(os.environ)
    if source is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(source)] + [p for p in [env.get("PYTHONPATH")] if p])
    for attempt in range(1, ATTEMPTS + 1):
        run_dir = out if attempt == 1 else out.with_name(f"{out.name}.{attempt}")
        cmd = [sys.executable, "-m", "granlmp.cli", "run", str(scene_file), "--engine", "lammps", "--out",
               str(run_dir), "--np", str(n_procs), "--quiet"]
        # started outside any source tree: python -m puts the working directory first on sys.path
        done = subprocess.run(cmd, env=env, stderr=subprocess.PIPE, text=True, cwd=scene_file.parent)
        if done.returncode == 0:
            out = run_dir
            break
        # a failed run is reported and recorded (with how far it got), and run again
        message = (done.stderr.strip().splitlines() or ["(no message)"])[-1]
        series = run_dir / "timeseries.csv"
        rows = len(series.read_text().splitlines()) if series.exists() else 0
        print(f"benchmark: {' '.join(cmd[3:])} failed ({message}; {rows} timeseries lines); "
              f"attempt {attempt} of {ATTEMPTS}", file=sys.stderr)
        FAILURES.append({"command": cmd[3:], "message": message, "timeseries_lines": rows})
        if attempt == ATTEMPTS:
            raise RuntimeError(f"the benchmark run failed {ATTEMPTS} times: {message}")
    summary = json.loads((out / "summary.json").read_text())
    return summary["steps"] * summary["n_particles"] / summary["wall_time_s"], summary


def main(argv=None) -> int:
    """Bare lmp against granlmp run, side by side, N = 1000 and 10^4, 1 and 2 ranks, with and without the mean free path.

    Prints a table and writes benchmarks/results/lammps.json and lammps.md.
    """
    ap = argparse.ArgumentParser(prog="python benchmarks/lammps.py", description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="repeats of each case (the median is reported)")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the simulated time of every run")
    ap.add_argument("--n", type=int, nargs="+", default=sorted(SIM_TIME), choices=sorted(SIM_TIME),
                    help="numbers of disks")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2], choices=[1, 2], help="MPI rank counts")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="source tree of another granlmp version, run side by side (before/after)")
    ap.add_argument("--out", default="benchmarks/results/lammps.json")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat: {args.repeat}; allowed >= 1")
    if not args.scale > 0:
        ap.error(f"--scale: {args.scale}; allowed > 0")
    kinds = KINDS + (BASELINE_KINDS if args.baseline else ())
    source = {"baseline": args.baseline, "baseline_mfp": args.baseline}
    results = {"lammps_version": None, "repeat": args.repeat, "load_average_at_start": os.getloadavg(),
               "started": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               "baseline": str(args.baseline) if args.baseline else None, "cases": []}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.n:
            sim_time = SIM_TIME[n] * args.scale
            bare_scene = scene_from_dict(_bench_dict(n, sim_time, False))
            files = {}
            for mfp in (False, True):
                files[mfp] = Path(tmp) / f"bench{n}{'_mfp' if mfp else ''}.toml"
                files[mfp].write_text(dict_to_toml(_bench_dict(n, sim_time, mfp)))
            for ranks in args.ranks:
                rates = {kind: [] for kind in kinds}
                for rep in range(args.repeat):
                    base = Path(tmp) / f"{n}_{ranks}_{rep}"
                    rates["bare"].append(_bare_rate(bare_scene, base / "bare", ranks))
                    for kind in kinds[1:]:
                        rate, summary = _engine_rate(files[kind.endswith("_mfp")], base / kind, ranks,
                                                     source.get(kind))
                        rates[kind].append(rate)
                        results["lammps_version"] = summary["engine_version"]
                case = _case(n, ranks, sim_time, rates)
                results["cases"].append(case)
                print(f"N={n:6d} ranks={ranks}  bare lmp {case['bare_median'] / 1e6:6.2f} M, engine "
                      f"{case['engine_median'] / 1e6:6.2f} M ({100 * case['engine_over_bare']:.0f}%), with mean free "
                      f"path {case['engine_mfp_median'] / 1e6:6.2f} M ({100 * case['engine_mfp_over_bare']:.0f}%) "
                      "atom-steps/s" + "".join(f", {k} {100 * case[f'{k}_over_bare']:.0f}%" for k in kinds[3:]),
                      flush=True)
    results["load_average_at_end"] = os.getloadavg()
    results["failed_runs"] = FAILURES
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, results)
    _write_markdown(out.with_suffix(".md"), results)
    return 0


def _case(n: int, ranks: int, sim_time: float, rates: dict) -> dict:
    """One case's rates (every repeat, in order) and medians; ratios per repeat, then their median."""
    case = {"n_particles": n, "ranks": ranks, "simulated_time": sim_time}
    for kind in rates:
        case[f"{kind}_atom_steps_per_s"] = rates[kind]
        case[f"{kind}_median"] = statistics.median(rates[kind])
    for kind in list(rates)[1:]:
        ratios = [e / b for e, b in zip(rates[kind], rates["bare"])]
        case[f"{kind}_over_bare_each"] = ratios
        case[f"{kind}_over_bare"] = statistics.median(ratios)
    return case


def _write_markdown(path: Path, results: dict) -> None:
    """The results as the table of ``path`` (benchmarks/results/lammps.md)."""
    labels = {"engine": "engine", "engine_mfp": "engine, mean free path", "baseline": "baseline",
              "baseline_mfp": "baseline, mean free path"}
    kinds = [k for k in labels if f"{k}_median" in results["cases"][0]]
    rows = ["| N | ranks | bare lmp | " + " | ".join(f"{labels[k]} | / bare" for k in kinds) + " |",
            "| --- | --- | --- |" + " --- | --- |" * len(kinds)]
    for c in results["cases"]:
        cells = [f"{c[f'{k}_median'] / 1e6:.1f} M | {100 * c[f'{k}_over_bare']:.0f}% "
                 f"({100 * min(c[f'{k}_over_bare_each']):.0f}-{100 * max(c[f'{k}_over_bare_each']):.0f}%)"
                 for k in kinds]
        rows.append(f"| {c['n_particles']} | {c['ranks']} | {c['bare_median'] / 1e6:.1f} M | " + " | ".join(cells) + " |")
    baseline = f" Baseline: `granlmp run` of {results['baseline']}." if results.get("baseline") else ""
    failed = results.get("failed_runs") or []
    if failed:
        baseline += f" {len(failed)} run(s) failed and were run again: " + "; ".join(
            f"`{' '.join(f['command'][:1] + f['command'][-5:])}`: {f['message']}" for f in failed) + "."
    start, end = results["load_average_at_start"], results["load_average_at_end"]
    path.write_text(
        f"# LAMMPS engine benchmark (`python benchmarks/lammps.py`)\n\n"
        f"LAMMPS {results['lammps_version']}, {results['started']}; million atom-steps per second, median of "
        f"{results['repeat']} repeats, each running bare lmp (same physics, no measurement), `granlmp run` and "
        f"`granlmp run` asking for the mean free path back to back; ratios are medians of the ratios within a "
        f"repeat (range in brackets). Area fraction 0.3, r = 0.99, thermal wall, default lammps settings; "
        f"simulated time per run {', '.join(f'{t:g} (N = {n})' for n, t in SIM_TIME.items())}. "
        f"Load average at the start {start[0]:.2f}, at the end {end[0]:.2f}.{baseline}\n\n" + "\n".join(rows) + "\n")


if __name__ == "__main__":
    sys.exit(main())
