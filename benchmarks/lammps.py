"""Benchmark of the LAMMPS engine: bare ``lmp`` against the full engine, atom-steps per second.

``granlmp bench lammps`` (also ``python -m benchmarks.lammps`` and
``benchmarks/bench_lammps.py``): bare ``lmp`` on inputs/lammps/heated_box.in, with and
without the event dumps, against the full engine, 1 and 2 ranks, N = 1000 (area
fraction 0.3, r = 0.99) and N = 10^4.  Results are printed and written as JSON and
markdown (``--out``, default benchmarks/results/lammps.json and .md); wall-clock
numbers depend on the machine's load, which is recorded with them.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from granlmp.lammps.inputs import (DATA_NAME, INPUT_FILE, LOG_NAME, PREFIX, command_line, input_variables,
                                   write_data_file)
from granlmp.lammps.launch import run_scene
from granlmp.lammps.loader import mpiexec_path
from granlmp.rundir import write_json
from granlmp.scene import Scene, scene_from_dict


def _bench_scene(n: int, sim_time: float) -> Scene:
    """N disks at area fraction 0.3 in a square, r = 0.99, sampled from t = 0 for ``sim_time``."""
    side = math.sqrt(n * math.pi / 4.0 / 0.3)
    return scene_from_dict({"name": f"bench{n}", "system": {"n_particles": n, "length": side, "width": side,
                                                            "restitution": 0.99},
                            "run": {"equilibration_time": 0.0, "sampling_time": sim_time, "blocks": 2}})


def _bare_rate(scene: Scene, workdir: Path, n_procs: int, events: int) -> float:
    """Atom-steps/s of the sampling run of heated_box.in under the bundled lmp (from its log).

    events = 1: the same event dumps the engine reads (the same measurement);
    events = 0: the physics and the fix ave/chunk profiles only.
    """
    workdir.mkdir(parents=True, exist_ok=True)
    write_data_file(workdir / DATA_NAME, scene)
    variables = input_variables(scene, str(workdir / PREFIX), start="data", data=str(workdir / DATA_NAME),
                                drive="lmp", events=events)
    lmp = str(Path(sys.executable).parent / "lmp")
    cmd = ([mpiexec_path(), "-n", str(n_procs)] if n_procs > 1 else []) + \
        [lmp, "-in", str(INPUT_FILE), "-log", str(workdir / LOG_NAME), "-screen", "none"] + command_line(variables)
    subprocess.run(cmd, check=True)
    # every run of the sampling window (run ... every splits it into one run per
    # interval): total atom-steps over total loop time, as the engine counts them
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms",
                       (workdir / LOG_NAME).read_text())
    seconds = sum(float(t) for t, steps, _ in loops if int(steps) > 0)
    atom_steps = sum(float(steps) * int(atoms) for _, steps, atoms in loops)
    return atom_steps / seconds


def bench_main(argv=None) -> int:
    """Bare lmp against the engine, atom-steps per second, 1 and 2 ranks.

    N = 1000 at area fraction 0.3, r = 0.99, default lammps settings (full
    engine: profiles, histograms, wall and flight tallies), and N = 10^4.  Each
    rate is the best of ``--repeat`` runs (a loaded machine only slows runs down).
    Prints a table and writes benchmarks/results/lammps.json and lammps.md.
    """
    ap = argparse.ArgumentParser(prog="granlmp bench lammps")
    ap.add_argument("--time", type=float, default=6.0, help="simulated time per case")
    ap.add_argument("--repeat", type=int, default=3, help="runs per rate; the best is kept")
    ap.add_argument("--out", default="benchmarks/results/lammps.json")
    args = ap.parse_args(argv)
    results = {"lammps_version": None, "repeat": args.repeat, "cases": []}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1000, 10000):
            scene = _bench_scene(n, args.time)
            for ranks in (1, 2):
                physics = bare = wall = engine = 0.0
                for rep in range(args.repeat):
                    base = Path(tmp) / f"{n}_{ranks}_{rep}"
                    physics = max(physics, _bare_rate(scene, base / "phys", ranks, events=0))
                    bare = max(bare, _bare_rate(scene, base / "bare", ranks, events=1))
                    summary = run_scene(scene, base / "eng", quiet=True, n_procs=ranks)
                    engine = max(engine, summary["atom_steps_per_second"])
                    wall = max(wall, summary["steps"] * n / summary["wall_time_s"])
                    results["lammps_version"] = summary["engine_version"]
                case = {"n_particles": n, "ranks": ranks, "simulated_time": args.time,
                        "bare_lmp_physics_atom_steps_per_s": physics,
                        "bare_lmp_atom_steps_per_s": bare, "engine_loop_atom_steps_per_s": engine,
                        "engine_wall_atom_steps_per_s": wall,
                        "engine_overhead": bare / wall - 1.0,
                        "measurement_cost": physics / bare - 1.0}
                results["cases"].append(case)
                print(f"N={n:6d} ranks={ranks}  bare lmp physics only {physics / 1e6:7.3f} M, with event dumps "
                      f"{bare / 1e6:7.3f} M, engine {wall / 1e6:7.3f} M atom-steps/s; engine overhead "
                      f"{100 * case['engine_overhead']:+.1f}%", flush=True)
    by = {(c["n_particles"], c["ranks"]): c for c in results["cases"]}
    for key, label in (("engine_wall_atom_steps_per_s", "engine"), ("bare_lmp_atom_steps_per_s", "bare_events"),
                       ("bare_lmp_physics_atom_steps_per_s", "bare")):
        results[f"speedup_2_ranks_n10000_{label}"] = by[(10000, 2)][key] / by[(10000, 1)][key]
    load = os.getloadavg()
    results["load_average_at_end"] = load
    print(f"N=10000 speed-up 2 ranks / 1 rank: engine {results['speedup_2_ranks_n10000_engine']:.2f}x, "
          f"bare with event dumps {results['speedup_2_ranks_n10000_bare_events']:.2f}x, "
          f"bare physics {results['speedup_2_ranks_n10000_bare']:.2f}x (load average {load[0]:.2f})")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, results)
    _write_markdown(out.with_suffix(".md"), results, args.repeat, args.time)
    return 0


def _write_markdown(path: Path, results: dict, repeat: int, sim_time: float) -> None:
    """The results as the table of ``path`` (benchmarks/results/lammps.md)."""
    load = results["load_average_at_end"]
    rows = ["| N | ranks | bare lmp, physics | bare lmp, with event dumps | engine (wall clock) | engine overhead |",
            "| --- | --- | --- | --- | --- | --- |"]
    for c in results["cases"]:
        rows.append(f"| {c['n_particles']} | {c['ranks']} | {c['bare_lmp_physics_atom_steps_per_s'] / 1e6:.1f} M "
                    f"| {c['bare_lmp_atom_steps_per_s'] / 1e6:.1f} M | {c['engine_wall_atom_steps_per_s'] / 1e6:.1f} M "
                    f"| {100 * c['engine_overhead']:+.1f}% |")
    path.write_text(
        f"# LAMMPS engine benchmark (`granlmp bench lammps`)\n\n"
        f"LAMMPS {results['lammps_version']}; atom-steps per second, best of {repeat} runs of "
        f"{sim_time:g} time units each; area fraction 0.3, r = 0.99, default lammps settings. "
        f"Load average at the end: {load[0]:.2f}.\n\n" + "\n".join(rows) + "\n\n"
        f"Speed-up of 2 ranks over 1 at N = 10^4: engine {results['speedup_2_ranks_n10000_engine']:.2f}x, "
        f"bare lmp with event dumps {results['speedup_2_ranks_n10000_bare_events']:.2f}x, "
        f"bare lmp physics only {results['speedup_2_ranks_n10000_bare']:.2f}x.\n")


if __name__ == "__main__":
    sys.exit(bench_main())
