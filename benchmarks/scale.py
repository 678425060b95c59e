"""The cost of the Figs. 5-9 scene at N = 10^4, 10^5, 10^6 on both engines.

``python benchmarks/scale.py`` (from the checkout's root; the benchmarks are not installed
with granlmp): the scene of inputs/scenes/fig5to9.toml (area fraction 0.01, r = 0.95,
thermal wall, L/W = 15.0) grown to N disks at the same area fraction and aspect ratio (L
and W times sqrt(N/1500)), run for a short time from its initial state (uniform, T = 1) as
``granlmp run`` in a fresh process, on the exact engine (serial) and on LAMMPS (1 and 2
ranks).  Measured per run:

* peak resident memory of the run's process tree (the ranks and mpiexec included),
  sampled every 0.1 s, and per disk: over N, and the growth between two sizes over
  the growth in N (what one more disk costs, without the interpreter's fixed part);
* the exact engine's wall time per collision (of the run loop; per CPU second too);
* LAMMPS's wall time per atom-step (of the run loop, and of the whole run with rank 0's
  sampling between intervals), and the run's time outside the loop per sample interval.

Every size runs the same simulated time, so the gas is in the same state at every N
(before the heated wall's influence crosses the box).  The scene as it is (N = 1500,
60000 time units) also runs in full on the exact engine: its steady-state collision rate
per disk and its wall time.  From these, the wall time of the paper's measurement (the
scene's equilibration plus sampling time) at each N on each engine: collisions = the
steady rate per disk x N x the run's time (exact engine); atom-steps = N x the run's time
/ dt (LAMMPS).  Writes benchmarks/results/scale.json and scale.md (``--out``), and
docs/scale.md (``--doc``), the page made from them by benchmarks/scale_doc.py; ``--rederive``
rewrites all three from the cases already in --out without running anything.  Wall-clock
numbers depend on the machine's load, which is recorded with them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

if __name__ == "__main__":  # as a script this directory is first on sys.path, and its lammps.py
    HERE = Path(__file__).resolve().parent  # would be found as the LAMMPS Python module
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
    sys.path.insert(0, str(HERE.parent))

from granlmp.lammps.contact import time_step  # noqa: E402  (after the path is fixed)
from granlmp.paths import SCENES_DIR  # noqa: E402
from granlmp.rundir import RunDir, write_json  # noqa: E402
from granlmp.scene import Scene, load_scene  # noqa: E402

from benchmarks import scale_doc  # noqa: E402

BASE_SCENE = SCENES_DIR / "fig5to9.toml"
DEFAULT_OUT = Path("benchmarks/results/scale.json")
SIZES = (10_000, 100_000, 1_000_000)
#: Simulated time of each short run [time] and its sample interval, by engine.
EXACT_TIME, EXACT_INTERVAL = 100.0, 5.0
LAMMPS_TIME, LAMMPS_INTERVAL = 0.2, 0.05
#: Runs per case below N = 10^6 (the best is kept: a loaded machine only slows a run down).
REPEAT_SMALL = 2
#: Period of the memory probe [s].
RSS_SAMPLE_S = 0.1
_PAGE = os.sysconf("SC_PAGE_SIZE")


def scaled_scene(base: Scene, n: int, sim_time: float, interval: float) -> Scene:
    """``base`` with n disks at its area fraction and aspect ratio, run for ``sim_time`` from t = 0."""
    f = math.sqrt(n / base.system.n_particles)
    return base.with_overrides({"name": f"{base.name}_n{n}", "system.n_particles": n,
                                "system.length": base.system.length * f, "system.width": base.system.width * f,
                                "run.equilibration_time": 0.0, "run.sampling_time": sim_time,
                                "run.sample_interval": interval, "run.blocks": 2})


def _tree(root: int) -> list[int]:
    """``root`` and its descendants (from /proc)."""
    parent = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", "rb") as fh:
                    stat = fh.read().decode(errors="replace")
            except OSError:
                continue
            parent[int(entry)] = int(stat[stat.rfind(")") + 2:].split()[1])
    found, frontier = [root], [root]
    while frontier:
        frontier = [p for p, pp in parent.items() if pp in frontier]
        found += frontier
    return found


def tree_rss(root: int) -> int:
    """Resident memory of ``root`` and its descendants [bytes]."""
    total = 0
    for pid in _tree(root):
        try:
            with open(f"/proc/{pid}/statm") as fh:
                total += int(fh.read().split()[1]) * _PAGE
        except (OSError, IndexError, ValueError):
            continue
    return total


def run_measured(scene: Scene, engine: str, out: Path, ranks: int = 1) -> dict:
    """``granlmp run`` of ``scene`` in a fresh process: its summary, peak tree RSS and process wall time."""
    out.mkdir(parents=True, exist_ok=True)
    scene_file = out.parent / f"{out.name}.toml"
    scene_file.write_text(scene.to_toml())
    cmd = [sys.executable, "-m", "granlmp.cli", "run", str(scene_file), "--engine", engine, "--quiet",
           "--overwrite", "--out", str(out)] + (["--np", str(ranks)] if ranks > 1 else [])
    log = out.parent / f"{out.name}.stderr"
    peak, load = [0], os.getloadavg()[0]
    with open(log, "w") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stderr=err, stdout=subprocess.DEVNULL)
        done = threading.Event()

        def watch():
            while not done.wait(RSS_SAMPLE_S):
                peak[0] = max(peak[0], tree_rss(proc.pid))
        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        code = proc.wait()
        wall = time.perf_counter() - t0
        done.set()
        watcher.join()
    if code != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {code}: {log.read_text()[-500:]}")
    return {"summary": RunDir(out).read_summary(), "peak_rss_bytes": peak[0], "process_wall_s": wall,
            "load_average_before": load}


def exact_case(base: Scene, n: int, work: Path, repeat: int) -> dict:
    """The exact engine at N = n: the best of ``repeat`` short runs."""
    best = None
    for rep in range(repeat):
        scene = scaled_scene(base, n, EXACT_TIME, EXACT_INTERVAL)
        r = run_measured(scene, "reference", work / f"exact_{n}_{rep}")
        s = r["summary"]
        coll = s["collisions"]
        case = {"engine": "reference", "n_particles": n, "ranks": 1, "simulated_time": s["simulated_time"],
                "sample_interval": scene.run.sample_interval,
                "length": scene.system.length, "width": scene.system.width, "collisions": coll,
                "collisions_per_disk_per_time": coll / (n * s["simulated_time"]),
                "wall_s_per_collision": s["wall_time_s"] / coll, "cpu_s_per_collision": s["cpu_time_s"] / coll,
                "kernel_s_per_collision": s["kernel_seconds"] / coll, "run_wall_s": s["wall_time_s"],
                "process_wall_s": r["process_wall_s"], "peak_rss_bytes": r["peak_rss_bytes"],
                "rss_bytes_per_disk": r["peak_rss_bytes"] / n, "load_average": r["load_average_before"]}
        if best is None or case["wall_s_per_collision"] < best["wall_s_per_collision"]:
            best = case
    print(f"exact   N={n:8d}  {best['wall_s_per_collision'] * 1e9:8.1f} ns/collision "
          f"({best['collisions']} collisions), peak RSS {best['peak_rss_bytes'] / 2**20:8.1f} MiB "
          f"({best['rss_bytes_per_disk']:.0f} B/disk), load {best['load_average']:.1f}", flush=True)
    return best


def lammps_case(base: Scene, n: int, ranks: int, work: Path, repeat: int) -> dict:
    """LAMMPS at N = n on ``ranks`` ranks: the best of ``repeat`` short runs."""
    best = None
    for rep in range(repeat):
        scene = scaled_scene(base, n, LAMMPS_TIME, LAMMPS_INTERVAL)
        r = run_measured(scene, "lammps", work / f"lammps_{n}_{ranks}_{rep}", ranks)
        s = r["summary"]
        atom_steps = s["steps"] * n
        loop = atom_steps / s["atom_steps_per_second"]
        intervals = s["simulated_time"] / scene.run.sample_interval
        case = {"engine": "lammps", "n_particles": n, "ranks": ranks, "simulated_time": s["simulated_time"],
                "sample_interval": scene.run.sample_interval,
                "length": scene.system.length, "width": scene.system.width, "timestep": s["timestep"],
                "steps": s["steps"], "atom_steps": atom_steps,
                "loop_s_per_atom_step": loop / atom_steps, "wall_s_per_atom_step": s["wall_time_s"] / atom_steps,
                "outside_loop_s_per_interval": (s["wall_time_s"] - loop) / intervals,
                "run_wall_s": s["wall_time_s"], "process_wall_s": r["process_wall_s"],
                "peak_rss_bytes": r["peak_rss_bytes"], "rss_bytes_per_disk": r["peak_rss_bytes"] / n,
                "load_average": r["load_average_before"]}
        if best is None or case["loop_s_per_atom_step"] < best["loop_s_per_atom_step"]:
            best = case
    print(f"lammps  N={n:8d}  ranks={ranks}  {best['loop_s_per_atom_step'] * 1e9:6.1f} ns/atom-step in the loop, "
          f"{best['wall_s_per_atom_step'] * 1e9:6.1f} ns with sampling; peak RSS "
          f"{best['peak_rss_bytes'] / 2**20:8.1f} MiB ({best['rss_bytes_per_disk']:.0f} B/disk), "
          f"load {best['load_average']:.1f}", flush=True)
    return best


def anchor(base: Scene, work: Path) -> dict:
    """The scene as it is on the exact engine: its steady collision rate per disk and wall time."""
    r = run_measured(base, "reference", work / "anchor")
    s = r["summary"]
    rate = s["collisions_sampled"] / (base.system.n_particles * s["sampling_time"])
    print(f"exact   N={base.system.n_particles:8d}  the scene in full ({s['simulated_time']:g} time units): "
          f"{s['collisions']} collisions in {s['wall_time_s']:.1f} s, steady {rate:.4f} collisions "
          "per disk per time unit", flush=True)
    return {"n_particles": base.system.n_particles, "run_time": s["simulated_time"], "collisions": s["collisions"],
            "collisions_sampled": s["collisions_sampled"], "sampling_time": s["sampling_time"],
            "steady_collisions_per_disk_per_time": rate, "run_wall_s": s["wall_time_s"],
            "process_wall_s": r["process_wall_s"], "peak_rss_bytes": r["peak_rss_bytes"]}


def derived(base: Scene, results: dict) -> dict:
    """Growth from the smallest to the largest N, the marginal memory per disk, the strong
    scaling of LAMMPS from 1 to 2 ranks, and the paper's measurement extrapolated to every N."""
    exact = {c["n_particles"]: c for c in results["cases"] if c["engine"] == "reference"}
    lmp = {(c["n_particles"], c["ranks"]): c for c in results["cases"] if c["engine"] == "lammps"}
    sizes = sorted(exact)
    lo, hi = sizes[0], sizes[-1]
    run_time = base.run.equilibration_time + base.run.sampling_time
    rate = results["anchor"]["steady_collisions_per_disk_per_time"]
    dt = time_step(base).dt
    intervals = run_time / base.run.sample_interval
    out = {"smallest": lo, "largest": hi, "run_time": run_time, "timestep": dt,
           "steady_collisions_per_disk_per_time": rate,
           "growth_exact_per_collision": exact[hi]["wall_s_per_collision"] / exact[lo]["wall_s_per_collision"],
           "growth_exact_per_collision_cpu": exact[hi]["cpu_s_per_collision"] / exact[lo]["cpu_s_per_collision"],
           "growth_lammps_per_atom_step": {
               r: lmp[(hi, r)]["loop_s_per_atom_step"] / lmp[(lo, r)]["loop_s_per_atom_step"] for r in (1, 2)},
           "marginal_bytes_per_disk": {
               "reference": (exact[hi]["peak_rss_bytes"] - exact[lo]["peak_rss_bytes"]) / (hi - lo),
               "lammps_2_ranks": (lmp[(hi, 2)]["peak_rss_bytes"] - lmp[(lo, 2)]["peak_rss_bytes"]) / (hi - lo)},
           "speedup_2_ranks": {}, "serial_fraction_2_ranks": {}, "extrapolated": []}
    for n in sizes:
        s2 = lmp[(n, 1)]["loop_s_per_atom_step"] / lmp[(n, 2)]["loop_s_per_atom_step"]
        w2 = lmp[(n, 1)]["wall_s_per_atom_step"] / lmp[(n, 2)]["wall_s_per_atom_step"]
        out["speedup_2_ranks"][n] = {"loop": s2, "wall": w2}
        # Amdahl: S(2) = 1 / (s + (1 - s) / 2)  ->  s = 2 / S(2) - 1 (0 when the speed-up is ideal)
        out["serial_fraction_2_ranks"][n] = {"loop": max(0.0, 2.0 / s2 - 1.0), "wall": max(0.0, 2.0 / w2 - 1.0)}
        collisions = rate * n * run_time
        atom_steps = n * run_time / dt

        def lammps_wall(ranks):
            # the loop at its measured cost, and rank 0's work between intervals at the scene's
            # sample interval (an upper bound: the short run's set-up is counted in it)
            c = lmp[(n, ranks)]
            return atom_steps * c["loop_s_per_atom_step"] + intervals * c["outside_loop_s_per_interval"]
        out["extrapolated"].append({
            "n_particles": n, "collisions": collisions,
            "reference_wall_s": collisions * exact[n]["wall_s_per_collision"],
            "reference_cpu_s": collisions * exact[n]["cpu_s_per_collision"],
            "atom_steps": atom_steps, "intervals": intervals,
            "lammps_1_rank_wall_s": lammps_wall(1), "lammps_2_ranks_wall_s": lammps_wall(2),
            "lammps_2_ranks_loop_s": atom_steps * lmp[(n, 2)]["loop_s_per_atom_step"]})
    return out


def base_interval(results: dict) -> float:
    """The sample interval of the scene as it is [time]."""
    return results["derived"]["run_time"] / results["derived"]["extrapolated"][0]["intervals"]


def markdown(results: dict) -> str:
    """benchmarks/results/scale.md."""
    d, a = results["derived"], results["anchor"]
    m = results["machine"]
    rows = ["| engine | N | ranks | L x W | simulated time | wall per collision or atom-step (loop) | "
            "with sampling | peak RSS | RSS / N | load |", "|" + " --- |" * 10]
    for c in results["cases"]:
        if c["engine"] == "reference":
            cost = (f"{c['wall_s_per_collision'] * 1e9:.0f} ns / collision (CPU {c['cpu_s_per_collision'] * 1e9:.0f} "
                    f"ns, compiled loop {c['kernel_s_per_collision'] * 1e9:.0f} ns)")
            whole = f"{c['collisions']:,} collisions"
        else:
            cost = f"{c['loop_s_per_atom_step'] * 1e9:.1f} ns / atom-step"
            whole = f"{c['wall_s_per_atom_step'] * 1e9:.1f} ns ({c['steps']} steps)"
        rows.append(f"| {c['engine']} | {c['n_particles']:,} | {c['ranks']} | {c['length']:.0f} x {c['width']:.0f} "
                    f"| {c['simulated_time']:g} | {cost} | {whole} | {c['peak_rss_bytes'] / 2**20:.0f} MiB "
                    f"| {c['rss_bytes_per_disk']:.0f} B | {c['load_average']:.1f} |")
    ext = ["| N | collisions | exact engine (CPU) | atom-steps | LAMMPS, 1 rank | LAMMPS, 2 ranks |",
           "| --- | --- | --- | --- | --- | --- |"]
    for e in d["extrapolated"]:
        ext.append(f"| {e['n_particles']:,} | {e['collisions']:.3g} | {scale_doc.duration(e['reference_wall_s'])} "
                   f"({scale_doc.duration(e['reference_cpu_s'])}) "
                   f"| {e['atom_steps']:.3g} | {scale_doc.duration(e['lammps_1_rank_wall_s'])} "
                   f"| {scale_doc.duration(e['lammps_2_ranks_wall_s'])} |")
    scal = ["| N | speed-up, loop | speed-up, whole run | serial fraction (Amdahl), loop | whole run |",
            "| --- | --- | --- | --- | --- |"]
    for n, s in d["speedup_2_ranks"].items():
        f = d["serial_fraction_2_ranks"][n]
        scal.append(f"| {int(n):,} | {s['loop']:.2f}x | {s['wall']:.2f}x | {f['loop']:.2f} | {f['wall']:.2f} |")
    growth = d["growth_lammps_per_atom_step"]
    return (
        "# Cost of the Figs. 5-9 scene at large N (`python benchmarks/scale.py`)\n\n"
        f"inputs/scenes/fig5to9.toml grown to N disks at area fraction 0.01 and L/W = 15.0; short runs from the "
        f"initial state, {EXACT_TIME:g} time units (exact engine) and {LAMMPS_TIME:g} time units (LAMMPS), each "
        f"`granlmp run` in a fresh process; the best of {REPEAT_SMALL} runs below N = 10^6. Machine: "
        f"{m['platform']}, {m['cpus']} CPUs; load average before {m['load_before'][0]:.2f}, "
        f"after {m['load_after'][0]:.2f} (the load column: at the start of each case's best run; with "
        "more runnable processes than cores, 2 busy-polling MPI ranks slow down far more than 1).\n\n"
        + "\n".join(rows) + "\n\n"
        f"Growth of the cost from N = {d['smallest']:,} to {d['largest']:,}: exact engine "
        f"{d['growth_exact_per_collision']:.2f}x per collision (per CPU second "
        f"{d['growth_exact_per_collision_cpu']:.2f}x); LAMMPS {growth[1]:.2f}x (1 rank), "
        f"{growth[2]:.2f}x (2 ranks) per atom-step. Memory per added disk: exact engine "
        f"{d['marginal_bytes_per_disk']['reference']:.0f} B, LAMMPS on 2 ranks "
        f"{d['marginal_bytes_per_disk']['lammps_2_ranks']:.0f} B.\n\n"
        "## LAMMPS from 1 to 2 ranks\n\n" + "\n".join(scal) + "\n\n"
        "Serial fraction s from Amdahl's law, S(2) = 1 / (s + (1 - s) / 2); a speed-up below 1 (s > 1) "
        "is the machine's load, not LAMMPS: two busy-polling ranks on two shared cores wait for each other "
        "whenever a third process runs.\n\n"
        "## The paper's measurement at N\n\n"
        f"The scene as it is (N = {a['n_particles']}) on the exact engine: {a['run_time']:g} time units, "
        f"{a['collisions']:,} collisions in {a['run_wall_s']:.1f} s; steady state "
        f"{a['steady_collisions_per_disk_per_time']:.4f} collisions per disk per time unit. At N, the same "
        f"{d['run_time']:g} time units: {d['steady_collisions_per_disk_per_time']:.4f} x N x {d['run_time']:g} "
        f"collisions (exact engine) and N x {d['run_time']:g} / dt atom-steps (LAMMPS, dt = {d['timestep']:.3g}), "
        "at the costs measured above (LAMMPS: the loop's cost per atom-step, plus the measured time outside "
        f"the loop per interval for each of the scene's {d['run_time'] / base_interval(results):g} sample "
        "intervals, an upper bound that holds the short run's set-up):\n\n" + "\n".join(ext) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/scale.py", description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(str(n) for n in SIZES),
                    help=f"disk counts, comma-separated (default {','.join(str(n) for n in SIZES)})")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help=f"JSON result (default {DEFAULT_OUT}; .md beside it)")
    ap.add_argument("--rederive", action="store_true",
                    help="run nothing: recompute the derived numbers, scale.md and the --doc page from the cases "
                         "in --out")
    ap.add_argument("--doc", default=str(scale_doc.DEFAULT_DOC),
                    help="the page written from the results (default docs/scale.md of this repository; "
                         "reference.json and lammps.json beside --out are quoted when present)")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    base = load_scene(BASE_SCENE)
    out = Path(args.out)
    if args.rederive:
        results = json.loads(out.read_text())
        return _write(base, results, out, Path(args.doc))
    results = {"machine": {"python": platform.python_version(), "platform": platform.platform(),
                           "cpus": os.cpu_count(), "memory_bytes": os.sysconf("SC_PHYS_PAGES") * _PAGE,
                           "load_before": list(os.getloadavg())},
               "base_scene": str(BASE_SCENE.relative_to(SCENES_DIR.parent.parent)), "cases": []}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="granlmp-scale-") as tmp:
        work = Path(tmp)
        results["anchor"] = anchor(base, work)
        for n in sizes:
            repeat = 1 if n >= 1_000_000 else REPEAT_SMALL
            results["cases"].append(exact_case(base, n, work, repeat))
            for ranks in (1, 2):
                results["cases"].append(lammps_case(base, n, ranks, work, repeat))
    results["machine"]["load_after"] = list(os.getloadavg())
    results["script_wall_s"] = time.perf_counter() - t0
    return _write(base, results, out, Path(args.doc))


def doc_page(base: Scene, results: dict, json_path: Path) -> str:
    """docs/scale.md from ``results`` (with its derived numbers) and the benchmarks beside ``json_path``."""
    return scale_doc.page(base, results, exact_interval=EXACT_INTERVAL, lammps_interval=LAMMPS_INTERVAL,
                          rss_sample_s=RSS_SAMPLE_S, **scale_doc.neighbours(json_path))


def _write(base: Scene, results: dict, out: Path, doc: Path) -> int:
    """The derived numbers into ``results``; ``out`` (JSON), scale.md beside it and the page ``doc``."""
    results["derived"] = derived(base, results)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, results)
    out.with_suffix(".md").write_text(markdown(results))
    doc.parent.mkdir(parents=True, exist_ok=True)
    # the page from the JSON as written, so that a run and --rederive of it make the same page
    doc.write_text(doc_page(base, json.loads(out.read_text()), out))
    print(f"wrote {out}, {out.with_suffix('.md')} and {doc} (the measurement took {results['script_wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
