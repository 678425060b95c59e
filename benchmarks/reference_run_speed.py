"""The reference benchmark's run-speed section: a real ``granlmp run`` against its kernel.

``python benchmarks/reference.py --run-speed`` (and a section of the default benchmark):
``granlmp run`` in a fresh process on N = 1000 in a 51.17 x 51.17 box and on the demo
scene, beside the kernel alone on the same events, and where the rest of the process's
time goes: start-up (interpreter, imports, exit), setup (placement, the compiled code
loaded), the stops' compiled work, the interpreter's work between calls, outputs.
"""

from __future__ import annotations

import functools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from benchmarks.reference_rates import machine, new_simulation
from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.paths import DEFAULT_SCENE
from granlmp.reference.engine import stop_schedule
from granlmp.rundir import RunDir
from granlmp.scene import Scene, load_scene, scene_from_dict
from reference_sim import core, sampling
from reference_sim.simulation import Simulation

#: modules a run should not need (numba itself imports scipy.linalg for its BLAS check)
HEAVY_MODULES = ("scipy", "matplotlib", "MDAnalysis", "lammps")


def run_speed_scene(time_scale: float = 1.0) -> Scene:
    """N = 1000 in 51.17 x 51.17 (area fraction 0.3), r = 0.99, thermal wall, 500 + 1500 time
    units (times ``time_scale``), a sample every time unit, 20 bins, no flights or histograms."""
    return scene_from_dict({
        "name": "run-speed-n1000",
        "system": {"n_particles": 1000, "length": 51.17, "width": 51.17, "restitution": 0.99},
        "heated_wall": {"kind": "thermal"},
        "run": {"equilibration_time": 500.0 * time_scale, "sampling_time": 1500.0 * time_scale,
                "sample_interval": 1.0, "blocks": 20},
        "measure": {"bins": 20, "mean_free_path": False, "velocity_histograms": False},
    })


def scaled(scene: Scene, time_scale: float) -> Scene:
    """The scene with its equilibration and sampling times times ``time_scale`` (blocks kept)."""
    if time_scale == 1.0:
        return scene
    run = scene.run
    return scene.with_overrides({"run.equilibration_time": run.equilibration_time * time_scale,
                                 "run.sampling_time": run.sampling_time * time_scale})


def kernel_alone(scene: Scene) -> tuple[dict, Simulation]:
    """The kernel alone over the scene's whole run from its initial state (the events of
    ``granlmp run``, no stops); returns the rates and the simulation at the end."""
    sim = new_simulation(scene)
    sim.advance(0.0, 0)  # loaded from the cache before the clock starts
    t0, c0 = time.perf_counter(), time.process_time()
    while sim.advance(scene.total_time, 10 ** 12) != core.DONE:
        sim.take_flights()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    c = sim.counters()
    return {"collisions": c["collisions"], "events": c["events"], "wall_s": wall, "cpu_s": cpu,
            "collisions_per_s": c["collisions"] / wall, "collisions_per_cpu_s": c["collisions"] / cpu}, sim


@functools.lru_cache(maxsize=None)
def _stop_probe():
    """A compiled loop over the stops' compiled actions (one sample, one time-series row)."""

    @numba.njit(cache=True, _nrt=False)
    def repeat(reps, flags, t, vx, vy, rx, ry, tloc, stress, acc, cnt, sp, si, inv, centres, v_edges,
               s_prof, s_hist, s_mom, b_prof, b_hist, b_mom, b_bulk, b_stress, ts_rows, rows, w_mom):
        for _ in range(reps):
            si[sampling.J_TS] = 0
            si[sampling.J_ROWS] = 0
            sampling.stop_actions(flags, t, vx, vy, rx, ry, tloc, stress, acc, cnt, sp, si, inv, centres,
                                  v_edges, s_prof, s_hist, s_mom, b_prof, b_hist, b_mom, b_bulk, b_stress,
                                  ts_rows, rows, w_mom)
        return reps
    return repeat


def stop_costs(scene: Scene, sim: Simulation, reps: int = 20_000) -> dict:
    """Time [us] of one sample (bit 2: binning into the block sums) and one time-series row
    (bit 1) of the compiled stop loop, on the state of ``sim``, in a throwaway loop."""
    times, flags = stop_schedule(scene)
    loop = sampling.StopLoop(sim, SceneSampler.for_scene(scene), times, flags)
    st, a = sim.kernel_arrays(), loop.arrays
    args = [st[k] for k in ("vx", "vy", "rx", "ry", "tloc", "stress", "acc", "cnt")]
    args += [a[k] for k in ("sp", "si", "inv", "centres", "v_edges", "s_prof", "s_hist", "s_mom", "b_prof",
                            "b_hist", "b_mom", "b_bulk", "b_stress", "ts_rows", "rows", "w_mom")]
    repeat, t = _stop_probe(), sim.time
    out = {}
    for name, bit in (("sample_us", 2), ("timeseries_row_us", 1)):
        repeat(10, bit, t, *args)
        t0 = time.perf_counter()
        repeat(reps, bit, t, *args)
        out[name] = (time.perf_counter() - t0) / reps * 1e6
    return out


def _child(args: list, cwd: Path) -> tuple[float, float, str]:
    """Run ``python args`` in a fresh process: (wall s, CPU s of the child, stdout)."""
    before = os.times()
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True,
                         env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    wall = time.perf_counter() - t0
    if out.returncode:
        raise RuntimeError(f"{' '.join(args[:4])}: exit {out.returncode}: {out.stderr.strip()[-500:]}")
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system - before.children_system), out.stdout


def real_run(scene_file: Path, out_dir: Path) -> dict:
    """``granlmp run SCENE --out DIR --quiet`` in a fresh process: its wall and CPU time and summary."""
    repo = Path(__file__).resolve().parents[1]
    wall, cpu, _ = _child(["-m", "granlmp.cli", "run", str(scene_file), "--out", str(out_dir), "--quiet"], repo)
    s = RunDir(out_dir).read_summary()
    keys = ("collisions", "wall_time_s", "cpu_time_s", "collisions_per_second", "collisions_per_cpu_second",
            "kernel_seconds", "setup_seconds", "output_seconds", "checkpoint_seconds")
    return {"process_wall_s": wall, "process_cpu_s": cpu, **{k: s[k] for k in keys}}


#: the floor of any process that runs numba-compiled code: numpy and numba imported, one
#: function loaded from numba's cache and called, the interpreter's normal exit
NUMBA_FLOOR_PROGRAM = """import numpy as np
import numba


@numba.njit(cache=True)
def one(x):
    return x + 1.0


one(np.float64(1.0))
"""


def numba_floor(directory: Path) -> float:
    """Wall seconds of :data:`NUMBA_FLOOR_PROGRAM` in a fresh process, its cache already written."""
    program = Path(directory) / "numba_floor.py"
    if not program.exists():
        program.write_text(NUMBA_FLOOR_PROGRAM)
        _child([str(program)], Path(directory))  # writes the cache
    return _child([str(program)], Path(directory))[0]


def start_up(repeat: int = 3) -> dict:
    """Interpreter start alone, and with the imports of ``granlmp run`` (granlmp.cli, granlmp.reference,
    the observables) [s], each the fastest of ``repeat``; the heavy modules a run loads, after a
    real run of a tiny scene."""
    repo = Path(__file__).resolve().parents[1]
    bare = min(_child(["-c", "pass"], repo)[0] for _ in range(repeat))
    imports = min(_child(["-c", "import granlmp.cli, granlmp.reference"], repo)[0] for _ in range(repeat))
    with tempfile.TemporaryDirectory() as tmp:
        code = ("import sys, json\nfrom granlmp import cli\n"
                f"cli.main(['run', {str(DEFAULT_SCENE)!r}, '--quiet', '--out', {tmp + '/run'!r}, "
                "'--set', 'run.equilibration_time=1', '--set', 'run.sampling_time=2', '--set', 'run.blocks=2'])\n"
                f"print(json.dumps(sorted({{m for m in sys.modules if m.split('.')[0] in {HEAVY_MODULES!r} "
                "and m.count('.') <= 1})))\n")
        heavy = [m for m in json.loads(_child(["-c", code], repo)[2].strip().splitlines()[-1])
                 if not any(part.startswith("_") for part in m.split("."))]
    return {"interpreter_s": bare, "imports_s": imports - bare, "heavy_modules_of_a_run": heavy}


def run_speed(args) -> dict:
    """Each scene's kernel rate and ``granlmp run`` rate, measured alternately ``--run-repeat``
    times; medians, and where the process's time goes."""
    report = {"machine_before": machine(), "run_repeat": args.run_repeat, "time_scale": args.run_time_scale,
              "start_up": start_up(args.run_repeat), "scenes": {}}
    scenes = {"n1000": run_speed_scene(args.run_time_scale), "demo": scaled(load_scene(DEFAULT_SCENE),
                                                                             args.run_time_scale)}
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene in scenes.items():
            scene_file = Path(tmp) / f"{label}.toml"
            scene_file.write_text(scene.to_toml())
            kernels, runs, floors = [], [], []
            for k in range(args.run_repeat):  # alternately, so that the machine's load falls on all three
                row, sim = kernel_alone(scene)
                kernels.append(row)
                runs.append(real_run(scene_file, Path(tmp) / f"{label}-{k}"))
                floors.append(numba_floor(Path(tmp)))
            costs = stop_costs(scene, sim)
            report["scenes"][label] = _run_speed_row(scene, kernels, runs, costs)
            report["scenes"][label]["numba_floor_s"] = float(np.median(floors))
            report["scenes"][label]["numba_floor_repeats_s"] = floors
            _print_run_speed(label, report["scenes"][label])
    report["machine_after"] = machine()
    return report


def _run_speed_row(scene: Scene, kernels: list, runs: list, costs: dict) -> dict:
    """Medians over the repeats, and the breakdown of the median process time."""
    med = lambda rows, key: float(np.median([r[key] for r in rows]))  # noqa: E731
    kernel_rate = med(kernels, "collisions_per_s")
    collisions = runs[0]["collisions"]
    events = collisions / kernel_rate
    process = med(runs, "process_wall_s")
    loop, wall = med(runs, "kernel_seconds"), med(runs, "wall_time_s")
    setup, output = med(runs, "setup_seconds"), med(runs, "output_seconds")
    samples, rows = scene.n_samples, int(math.floor(scene.total_time / scene.run.sample_interval + 1e-9)) + 1
    return {
        "n_particles": scene.system.n_particles, "simulated_time": scene.total_time, "samples": samples,
        "mean_free_path": scene.measure.mean_free_path, "velocity_histograms": scene.measure.velocity_histograms,
        "collisions": collisions, "same_events": all(r["collisions"] == k["collisions"] for r, k in zip(runs, kernels)),
        "kernel_collisions_per_s": kernel_rate, "kernel_collisions_per_cpu_s": med(kernels, "collisions_per_cpu_s"),
        "run_collisions_per_s": med(runs, "collisions_per_second"),
        "run_collisions_per_cpu_s": med(runs, "collisions_per_cpu_second"),
        "run_over_kernel": med(runs, "collisions_per_second") / kernel_rate,
        # per CPU second: on a loaded machine the wall clock also measures the load
        "run_over_kernel_cpu": med(runs, "collisions_per_cpu_second") / med(kernels, "collisions_per_cpu_s"),
        "process_wall_s": process, "process_cpu_s": med(runs, "process_cpu_s"), "events_s": events,
        "fixed_s": process - events,
        "events_cpu_s": collisions / med(kernels, "collisions_per_cpu_s"),
        "fixed_cpu_s": med(runs, "process_cpu_s") - collisions / med(kernels, "collisions_per_cpu_s"),
        "breakdown_s": {"events (kernel alone)": events,
                        "stops in compiled code (loop less events)": loop - events,
                        "  of which samples (binning, measured apart)": costs["sample_us"] * 1e-6 * samples,
                        "  of which time-series rows (measured apart)": costs["timeseries_row_us"] * 1e-6 * rows,
                        "interpreter between calls (series, timeseries.csv, checkpoints)": wall - loop,
                        "setup (placement, compiled code loaded)": setup,
                        "outputs (profiles, histograms, checkpoint, summary)": output,
                        "start and exit (interpreter, imports, teardown)": process - wall - setup - output},
        "stop_costs_us": costs, "kernel_repeats": kernels, "run_repeats": runs}


def _print_run_speed(label: str, r: dict) -> None:
    print(f"{label}: kernel {r['kernel_collisions_per_s']:,.0f} collisions/s, granlmp run "
          f"{r['run_collisions_per_s']:,.0f} ({100 * r['run_over_kernel']:.0f}% of the kernel; per CPU second "
          f"{r['kernel_collisions_per_cpu_s']:,.0f} and {r['run_collisions_per_cpu_s']:,.0f}, "
          f"{100 * r['run_over_kernel_cpu']:.0f}%); process {r['process_wall_s']:.2f} s for {r['events_s']:.2f} s "
          f"of events: {r['fixed_s']:.2f} s more (CPU: {r['process_cpu_s']:.2f} s for {r['events_cpu_s']:.2f} s, "
          f"{r['fixed_cpu_s']:.2f} s more); a minimal numba program {r['numba_floor_s']:.2f} s", flush=True)
    for name, value in r["breakdown_s"].items():
        print(f"    {name}: {value:.3f} s", flush=True)


def markdown_run_speed(report: dict) -> list[str]:
    """The table of a real run against its kernel (:func:`run_speed`), and each scene's breakdown."""
    su = report["start_up"]
    lines = ["## A real run against its kernel", "",
             f"`granlmp run` in a fresh process against the kernel alone on the same events, the median of "
             f"{report['run_repeat']} alternate measurements each (time scale {report['time_scale']:g} of the "
             f"scenes' times); load average before {report['machine_before']['load_average']}, after "
             f"{report['machine_after']['load_average']}.  Interpreter start {su['interpreter_s']:.3f} s, the "
             f"imports of a run {su['imports_s']:.3f} s more; heavy modules a run loads: "
             f"{', '.join(su['heavy_modules_of_a_run']) or 'none'}.", "",
             "Wall clock, and in brackets per CPU second of the process (the wall clock of a loaded machine "
             "also measures the load).", "",
             "| scene | collisions | kernel collisions/s | granlmp run collisions/s | run / kernel | process s | "
             "events s | process less events s | a minimal numba program s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for label, r in report["scenes"].items():
        lines.append(f"| {label} (N = {r['n_particles']}, {r['simulated_time']:g} time units, {r['samples']} "
                     f"samples) | {r['collisions']:,} | {r['kernel_collisions_per_s']:,.0f} "
                     f"({r['kernel_collisions_per_cpu_s']:,.0f}) | {r['run_collisions_per_s']:,.0f} "
                     f"({r['run_collisions_per_cpu_s']:,.0f}) | {100 * r['run_over_kernel']:.0f}% "
                     f"({100 * r['run_over_kernel_cpu']:.0f}%) | {r['process_wall_s']:.2f} ({r['process_cpu_s']:.2f}) | "
                     f"{r['events_s']:.2f} ({r['events_cpu_s']:.2f}) | {r['fixed_s']:.2f} ({r['fixed_cpu_s']:.2f}) | "
                     f"{r['numba_floor_s']:.2f} (the run's fixed cost {r['fixed_s'] - r['numba_floor_s']:+.2f} s "
                     "beyond it) |")
    lines += ["", "A minimal numba program: numpy and numba imported, one function loaded from numba's cache and "
              "called, a normal exit (`NUMBA_FLOOR_PROGRAM`), in a fresh process alternately with the runs: "
              "the fixed cost any process running numba-compiled code pays here."]
    for label, r in report["scenes"].items():
        lines += ["", f"Where the process's time goes, {label} (median process {r['process_wall_s']:.3f} s; "
                      f"one sample {r['stop_costs_us']['sample_us']:.1f} us, one time-series row "
                      f"{r['stop_costs_us']['timeseries_row_us']:.2f} us):", "",
                  "| part | s | share |", "| --- | --- | --- |"]
        for name, value in r["breakdown_s"].items():
            lines.append(f"| {name} | {value:.3f} | {100 * value / r['process_wall_s']:.1f}% |")
    return lines

