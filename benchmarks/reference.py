"""Benchmark of the event-driven engine, and the measurement behind the default TC time.

``python -m benchmarks.reference`` (also ``granlmp bench reference`` and
``benchmarks/bench_reference.py``):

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
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.paths import DEFAULT_SCENE
from granlmp.placement import initial_state
from granlmp.rundir import RunDir
from granlmp.scene import Scene, load_scene, scene_from_dict
from reference_sim import RunError, core, run_scene, sampling
from reference_sim.engine import stop_schedule
from reference_sim.simulation import Simulation

DEFAULT_OUT = Path("benchmarks/results/reference.json")


def bench_scene(n: int, area_fraction: float = 0.3, restitution: float = 0.99, kind: str = "thermal",
                **reference) -> Scene:
    """A square box of n disks at the area fraction, thermal wall, flights recorded."""
    side = math.sqrt(n * math.pi / 4 / area_fraction)
    return scene_from_dict({
        "name": f"bench-n{n}",
        "system": {"n_particles": n, "length": side, "width": side, "restitution": restitution},
        "heated_wall": {"kind": kind},
        "run": {"equilibration_time": 0.0, "sampling_time": 2.0, "sample_interval": 1.0, "blocks": 2},
        "measure": {"mean_free_path": True},
        "reference": reference,
    })


def _run_collisions(sim, target: int) -> dict:
    """Advance until ``target`` more collisions; return rates measured on the kernel calls."""

    start = sim.counters()
    t = sim.time
    # advance in slices of simulated time sized from the current collision rate
    wall = cpu = 0.0
    while sim.counters()["collisions"] - start["collisions"] < target:
        t += 1.0
        t0, c0 = time.perf_counter(), time.process_time()
        while sim.advance(t, 10 ** 12) == core.FLUSH_FLIGHTS:
            sim.take_flights()
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
    end = sim.counters()
    coll = end["collisions"] - start["collisions"]
    events = end["events"] - start["events"]
    # per CPU second as well: on a shared machine the wall-clock rate also measures the load
    return {"collisions": coll, "events": events, "wall_s": wall, "collisions_per_s": coll / wall,
            "events_per_s": events / wall, "cpu_s": cpu, "collisions_per_cpu_s": coll / cpu,
            "events_per_cpu_s": events / cpu, "simulated_time": sim.time,
            "cell_crossings_per_collision": (end["cell_crossings"] - start["cell_crossings"]) / coll,
            "stale_per_collision": (end["stale_events"] - start["stale_events"]) / coll}


def measure_steady(n: int, equilibration: float, collisions: int) -> tuple[dict, dict]:
    """Compiled rates at N = n in steady state; returns (result, state for the interpreter)."""

    scene = bench_scene(n)
    sim = Simulation(scene, *initial_state(scene))
    _run_collisions(sim, 1000)  # compile (or load the cache) and warm up
    while sim.time < equilibration:
        _run_collisions(sim, 100_000)
    result = _run_collisions(sim, collisions)
    state = {"positions": sim.positions_at(sim.time), "velocities": sim.velocities(), "time": sim.time}
    return result, state


def measure_interpreted(n: int, state: dict, seconds: float) -> dict:
    """The same kernels under NUMBA_DISABLE_JIT=1, from the compiled run's steady state."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "state.npz"
        np.savez(path, **state)
        code = (
            "import json, sys, time, numpy as np\n"
            "from benchmarks.reference import bench_scene, _run_collisions\n"
            "from reference_sim.simulation import Simulation, JIT_ENABLED\n"
            "assert not JIT_ENABLED\n"
            f"s = np.load({str(path)!r})\n"
            f"sim = Simulation(bench_scene({n}), s['positions'], s['velocities'], float(s['time']))\n"
            "_run_collisions(sim, 2000)\n"
            "t0 = time.perf_counter(); total = None\n"
            "res = {'collisions': 0, 'events': 0, 'wall_s': 0.0, 'cpu_s': 0.0}\n"
            f"while time.perf_counter() - t0 < {seconds}:\n"
            "    r = _run_collisions(sim, 5000)\n"
            "    for k in res: res[k] += r[k]\n"
            "res['collisions_per_s'] = res['collisions'] / res['wall_s']\n"
            "res['events_per_s'] = res['events'] / res['wall_s']\n"
            "res['collisions_per_cpu_s'] = res['collisions'] / res['cpu_s']\n"
            "res['events_per_cpu_s'] = res['events'] / res['cpu_s']\n"
            "print(json.dumps(res))\n")
        env = dict(os.environ, NUMBA_DISABLE_JIT="1")
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                             check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure_fresh(n: int, collisions_per_disk: float = 30.0, warmup_per_disk: float = 20.0,
                  min_collisions: int = 3_000_000, elastic: bool = False) -> dict:
    """Compiled rates at N = n after ``warmup_per_disk`` collisions per disk.

    ``elastic``: r = 1 and all walls specular, an equilibrium gas whose state is the
    same at every N and every time, so that only the algorithm's cost differs.
    """

    scene = bench_scene(n, restitution=1.0, kind="specular") if elastic else bench_scene(n)
    t0 = time.perf_counter()
    sim = Simulation(scene, *initial_state(scene))
    setup = time.perf_counter() - t0
    _run_collisions(sim, int(warmup_per_disk * n))
    result = _run_collisions(sim, max(int(collisions_per_disk * n), min_collisions))
    result["setup_s"] = setup
    return result


def machine() -> dict:
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "load_average": list(os.getloadavg())}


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


# ----- a real run against its kernel ------------------------------------------------------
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
    sim = Simulation(scene, *initial_state(scene))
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
    """Interpreter start alone, and with the imports of ``granlmp run`` (granlmp.cli, reference_sim,
    the observables) [s], each the fastest of ``repeat``; the heavy modules a run loads, after a
    real run of a tiny scene."""
    repo = Path(__file__).resolve().parents[1]
    bare = min(_child(["-c", "pass"], repo)[0] for _ in range(repeat))
    imports = min(_child(["-c", "import granlmp.cli, reference_sim"], repo)[0] for _ in range(repeat))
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


# ----- the TC scan -----------------------------------------------------------------
def tc_scene(tc: float, seed: int = 1, sampling_time: float = 400.0) -> Scene:
    """Dense r = 0.9 gas: 739 disks in a 40 x 20 box, area fraction 0.73 (rho/rho_c = 0.8)."""
    length, width = 40.0, 20.0
    n = int(round(0.8 * 2 / math.sqrt(3) * length * width))
    return scene_from_dict({
        "name": f"tc-scan-{tc:g}",
        "system": {"n_particles": n, "length": length, "width": width, "restitution": 0.9},
        "run": {"seed": seed, "equilibration_time": 100.0, "sampling_time": sampling_time,
                "sample_interval": 1.0, "blocks": 10},
        "measure": {"bins": 20, "mean_free_path": False, "velocity_histograms": False},
        "reference": {"tc": tc, "watchdog_events": 100_000},
    })


def _profile_distance(a: dict, b: dict, col: str) -> float:
    """RMS relative difference of one profile column over the bins where both are defined."""
    ok = np.isfinite(a[col]) & np.isfinite(b[col]) & (np.abs(b[col]) > 0)
    return float(np.sqrt(np.mean(((a[col][ok] - b[col][ok]) / b[col][ok]) ** 2)))


def tc_scan(args) -> dict:
    """Profiles and cost against tc; noise level from independent seeds at tc = tc_values[0].

    Block error bars of this dense gas underestimate its slow fluctuations (the cold
    cluster at the far wall rearranges on the scale of the run), so the effect of tc
    is judged against the difference between seeds instead: the RMS relative
    difference of the T and density profiles from the first tc's seed-1 run.
    """

    report = {"scene": tc_scene(0.0).to_dict(), "machine_before": machine(), "runs": {}}
    runs = [(tc, 1) for tc in args.tc_values] + [(args.tc_values[0], seed) for seed in (2, 3)]
    profiles = {}
    with tempfile.TemporaryDirectory() as tmp:
        for tc, seed in runs:
            out = Path(tmp) / f"tc{tc:g}-seed{seed}"
            label = f"tc={tc:g} seed={seed}"
            try:
                s = run_scene(tc_scene(tc, seed=seed, sampling_time=args.tc_sampling_time), out, quiet=True)
            except RunError as err:
                report["runs"][label] = {"tc": tc, "seed": seed, "error": str(err)}
                print(f"{label}: {err}", flush=True)
                continue
            profiles[label] = RunDir(out).read_profiles()
            report["runs"][label] = {
                "tc": tc, "seed": seed, "collisions_per_second": s["collisions_per_second"],
                "tc_fraction": s["tc_collisions"] / s["collisions"], "collisions": s["collisions"],
                "wall_time_s": s["wall_time_s"], "energy_dissipated": s["energy_dissipated"],
                "pressure_far_wall": s["pressure_far_wall"]}
    base = f"tc={args.tc_values[0]:g} seed=1"
    for label, row in report["runs"].items():
        if label in profiles and base in profiles:
            a, b = profiles[label], profiles[base]
            row["density_ratio_rms_rel_dev"] = _profile_distance(a, b, "density_ratio")
            # temperature: RMS of ln(T/T_base) over the heated half, where the hydrodynamic
            # profiles are fitted (in the cold cluster T fluctuates by factors between runs)
            hot = (a["x"] < 0.5 * tc_scene(0.0).system.length) & (a["temperature"] > 0) & (b["temperature"] > 0)
            row["temperature_hot_half_rms_log_dev"] = float(
                np.sqrt(np.mean(np.log(a["temperature"][hot] / b["temperature"][hot]) ** 2)))
        print(f"{label}: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                       for k, v in row.items() if k not in ("tc", "seed")), flush=True)
    report["base"] = base
    report["machine_after"] = machine()
    return report


def collapse_scene(restitution: float, tc: float) -> Scene:
    """The collapse test's gas: 200 disks in 20 x 10 (area fraction 0.79), heated, 20 time units."""
    return scene_from_dict({
        "name": f"collapse-r{restitution:g}-tc{tc:g}",
        "system": {"n_particles": 200, "length": 20.0, "width": 10.0, "restitution": restitution},
        "run": {"seed": 11, "equilibration_time": 10.0, "sampling_time": 10.0, "sample_interval": 1.0,
                "blocks": 5},
        "measure": {"bins": 10},
        "reference": {"tc": tc, "watchdog_events": 100_000},
    })


def collapse_scan(args) -> dict:
    """Which tc keeps strongly inelastic dense gases running, and at what cost."""

    report = {"machine_before": machine(), "collapse": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for r in (0.5, 0.0):
            for tc in args.tc_values:
                label = f"r={r:g} tc={tc:g}"
                try:
                    s = run_scene(collapse_scene(r, tc), Path(tmp) / label.replace(" ", "_"), quiet=True)
                    row = {"finished": True, "collisions": s["collisions"],
                           "tc_fraction": s["tc_collisions"] / s["collisions"],
                           "kernel_seconds": s["kernel_seconds"],
                           "kernel_collisions_per_second": s["kernel_collisions_per_second"]}
                except RunError as err:
                    row = {"finished": False, "error": str(err)}
                report["collapse"][label] = row
                print(f"{label}: {row}", flush=True)
    report["machine_after"] = machine()
    return report


# ----- the memory scan ------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _chase_kernel():
    """The compiled pointer chase, built once per process."""

    @numba.njit(cache=True)
    def chase(nxt, steps):
        """Follow the cycle nxt for ``steps`` loads, each address depending on the last."""
        j = 0
        for _ in range(steps):
            j = nxt[j]
        return j
    return chase


def chase_cycle(lines: int, seed: int = 1) -> np.ndarray:
    """One random cycle through ``lines`` cache lines: nxt[8 a] = 8 b, a -> b, one int64 per line."""
    stride = 8
    order = np.random.default_rng(seed).permutation(lines)
    nxt = np.zeros(lines * stride, dtype=np.int64)
    nxt[order * stride] = np.roll(order, -1) * stride
    return nxt


def load_latency(nbytes: int, steps: int = 4_000_000, seed: int = 1) -> float:
    """Time per dependent load [ns] over a random cyclic permutation of ``nbytes``.

    One int64 per 64-byte cache line, so every load touches a new line: the latency
    of the memory level that holds ``nbytes``, which is what a pair search pays when
    it follows cell head -> disk -> next disk through a state of that size.
    """
    nxt = chase_cycle(max(2, nbytes // 64), seed)
    chase = _chase_kernel()
    chase(nxt, 1000)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        chase(nxt, steps)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e9


@functools.lru_cache(maxsize=None)
def _kernel_probes():
    """Compiled loops over the engine's own tree update and pair search, built once per process."""


    @numba.njit(cache=True, _nrt=False)
    def reinsert(tree, key, m, delays):
        """Take the winner and put it back later by each delay, as every event does."""
        for q in range(len(delays)):
            i = tree[1]
            key[m + i] = key[1] + delays[q]
            core.tree_update(tree, key, m, i)
        return tree[1]

    @numba.njit(cache=True, _nrt=False)
    def search(disks, t, rx, ry, vx, vy, tloc, cx, cy, head, nxt, nx, ny, tol):
        """The 3 x 3 pair search of ``predict`` for each disk in turn (independent searches)."""
        found = 0
        for q in range(len(disks)):
            i = disks[q]
            gx = cx[i]
            gy = cy[i]
            best, who = core.scan_cells(i, t, max(gx - 1, 0), min(gx + 2, nx), max(gy - 1, 0),
                                        min(gy + 2, ny), math.inf, core.NO_PARTNER, rx, ry, vx, vy,
                                        tloc, head, nxt, ny, tol)
            found += who >= 0
        return found
    return reinsert, search


def kernel_costs(sim, probes: int = 1_000_000, seed: int = 1) -> dict:
    """Time [ns] of one tree update of the winner and one 3 x 3 pair search, on a copy of sim's state.

    The tree: the winner is taken and put back later by the delay of a pending event
    drawn from the tree's own keys, probes times over, each update starting from the
    tree the last one left (as consecutive events do).  The search: the pair search of
    a disk drawn at random, probes times over; the searches do not wait one for another,
    so this is the cheapest a search can be at that size.
    """

    reinsert, search = _kernel_probes()
    st = sim._state
    rng = np.random.default_rng(seed)
    n, m = sim.n, int(st["iprm"][core.I_TREE])
    tree, key = np.array(st["tree"]), np.array(st["key"])
    pending = key[m:m + n]
    delays = np.maximum(rng.choice(pending, probes) - key[1], 0.0)
    disks = rng.integers(0, n, probes)
    args = [np.asarray(st[k]) for k in ("rx", "ry", "vx", "vy", "tloc", "cx", "cy", "head", "nxt")]
    nx, ny = sim.grid
    tol = float(st["prm"][core.P_TOL])
    t = float(np.max(args[4]))
    reinsert(tree.copy(), key.copy(), m, delays[:1000])
    search(disks[:1000], t, *args, nx, ny, tol)
    t0 = time.perf_counter()
    reinsert(tree, key, m, delays)
    t1 = time.perf_counter()
    search(disks, t, *args, nx, ny, tol)
    t2 = time.perf_counter()
    return {"tree_update_ns": (t1 - t0) / probes * 1e9, "pair_search_ns": (t2 - t1) / probes * 1e9}


def cache_sizes() -> dict:
    """Data and unified cache sizes of CPU 0 [bytes] by level, from sysfs (empty if unknown)."""
    out = {}
    for index in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*")):
        try:
            kind = (index / "type").read_text().strip()
            level = int((index / "level").read_text())
            size = (index / "size").read_text().strip()
        except (OSError, ValueError):
            continue
        if kind == "Instruction":
            continue
        scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(size[-1], 1)
        out[f"L{level}"] = int(size.rstrip("KMG")) * scale
    return out


def memory_scan(args) -> dict:
    """Cost per collision against the size of the state, beside the latency of a load at that size.

    The elastic equilibrium gas (r = 1, specular walls) of the scaling benchmark, whose
    state is the same at every N, at each of ``--memory-sizes``; for each, the bytes the
    kernels read at random (disks, cells, tree) and the measured latency of a dependent
    load over that many bytes.  Each rate is the fastest of ``--repeat`` measurements.
    """

    report = {"machine_before": machine(), "caches": cache_sizes(), "memory": {}}
    for n in args.memory_sizes:
        scene = bench_scene(n, restitution=1.0, kind="specular")
        sim = Simulation(scene, *initial_state(scene))
        grow, fixed = sim.state_bytes()
        _run_collisions(sim, 20 * n)
        # the fastest of --repeat measurements: the machine's other load only ever slows a run
        r = max((_run_collisions(sim, max(20 * n, args.memory_collisions)) for _ in range(args.repeat)),
                key=lambda x: x["collisions_per_cpu_s"])
        row = {"state_bytes": grow, "bytes_per_disk": grow / n, "fixed_buffer_bytes": fixed,
               "collisions_per_cpu_s": r["collisions_per_cpu_s"],
               "ns_per_collision": 1e9 / r["collisions_per_cpu_s"],
               "events_per_collision": r["events"] / r["collisions"],
               "load_latency_ns": load_latency(grow)}
        row.update(kernel_costs(sim))
        report["memory"][str(n)] = row
        print(f"N={n}: state {grow / 2**20:.2f} MiB ({row['bytes_per_disk']:.0f} B per disk), "
              f"{row['collisions_per_cpu_s'] / 1e6:.3f} M collisions per CPU s "
              f"({row['ns_per_collision']:.0f} ns each), dependent load over the state "
              f"{row['load_latency_ns']:.1f} ns; tree update {row['tree_update_ns']:.0f} ns, "
              f"pair search {row['pair_search_ns']:.0f} ns", flush=True)
    lat = np.array([r["load_latency_ns"] for r in report["memory"].values()])
    cost = np.array([r["ns_per_collision"] for r in report["memory"].values()])
    if len(lat) >= 2:
        # cost = compute + (loads that wait one after the other) x latency
        slope, intercept = np.polyfit(lat, cost, 1)
        report["fit"] = {"ns_per_collision_at_zero_latency": float(intercept),
                         "serial_loads_per_collision": float(slope)}
        print(f"ns per collision = {intercept:.0f} + {slope:.1f} x latency: about {slope:.0f} loads per "
              "collision wait for one another", flush=True)
    report["machine_after"] = machine()
    return report


def _size(nbytes: float) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:g} {unit}"
    return f"{nbytes:g} B"


def plot_memory(report: dict, path: Path) -> None:
    """Collisions per CPU second and load latency against the state size, caches marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(report["memory"].items())
    size = np.array([r["state_bytes"] for _, r in rows]) / 2**20
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(size, [r["collisions_per_cpu_s"] / 1e6 for _, r in rows], "o-", color="C0")
    for (n, r), s_mb in zip(rows, size):
        ax.annotate(f"N={int(n):,}", (s_mb, r["collisions_per_cpu_s"] / 1e6), textcoords="offset points",
                    xytext=(4, 6), fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("state read at random by the kernels [MiB]")
    ax.set_ylabel("M collisions per CPU second", color="C0")
    ax2 = ax.twinx()
    ax2.plot(size, [r["load_latency_ns"] for _, r in rows], "s--", color="C3")
    ax2.set_ylabel("dependent load over that state [ns]", color="C3")
    for level, nbytes in report.get("caches", {}).items():
        if nbytes / 2**20 <= size.max() * 2:
            ax.axvline(nbytes / 2**20, color="0.6", lw=0.8)
            ax.text(nbytes / 2**20, ax.get_ylim()[1], f" {level}", va="top", fontsize=8, color="0.4")
    ax.set_title("elastic gas, area fraction 0.3: cost per collision follows the memory level", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----- output ------------------------------------------------------------------------
def _print(title: str, r: dict) -> None:
    print(f"{title}: {r['collisions_per_s']:,.0f} collisions/s, {r['events_per_s']:,.0f} events/s "
          f"(per CPU second: {r['collisions_per_cpu_s']:,.0f} and {r['events_per_cpu_s']:,.0f}; "
          f"{r['collisions']:,} collisions in {r['wall_s']:.2f} s)", flush=True)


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


def markdown(report: dict) -> str:
    lines = ["# reference_sim benchmark", ""]
    mb = report.get("machine_before", {})
    lines.append(f"Machine: {mb.get('platform')}, {mb.get('cpus')} CPUs, load average before "
                 f"{mb.get('load_average')}, after {report.get('machine_after', {}).get('load_average')}.")
    lines.append("")
    if "scenes" in report:
        return "\n".join(lines + markdown_run_speed(report)) + "\n"
    if "runs" in report:
        lines += [f"Profiles compared with {report.get('base')} (RMS relative difference over bins).", "",
                  "| run | collisions/s | collisions | TC fraction | T (heated half) rms log dev. | density rms rel. dev. |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for label, row in report["runs"].items():
            if "error" in row:
                lines.append(f"| {label} | stopped: {row['error'][:70]} | | | | |")
                continue
            lines.append(f"| {label} | {row['collisions_per_second']:,.0f} | {row['collisions']:,} | "
                         f"{row['tc_fraction']:.2e} | {row.get('temperature_hot_half_rms_log_dev', 0):.4f} | "
                         f"{row.get('density_ratio_rms_rel_dev', 0):.4f} |")
        return "\n".join(lines) + "\n"
    if "memory" in report:
        caches = ", ".join(f"{k} {_size(v)}" for k, v in report.get("caches", {}).items())
        lines += [f"Caches of one core (sysfs): {caches or 'unknown'}.", "",
                  "| N | state read at random | bytes per disk | collisions / CPU s | ns per collision | "
                  "events per collision | dependent load over the state | tree update of the winner | "
                  "3 x 3 pair search |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for n, r in report["memory"].items():
            lines.append(f"| {int(n):,} | {r['state_bytes'] / 2**20:.2f} MiB | {r['bytes_per_disk']:.0f} | "
                         f"{r['collisions_per_cpu_s']:,.0f} | {r['ns_per_collision']:.0f} | "
                         f"{r['events_per_collision']:.2f} | {r['load_latency_ns']:.1f} ns | "
                         f"{r.get('tree_update_ns', math.nan):.0f} ns | {r.get('pair_search_ns', math.nan):.0f} ns |")
        if "fit" in report:
            f = report["fit"]
            lines += ["", f"Least-squares line through the rows: ns per collision = "
                          f"{f['ns_per_collision_at_zero_latency']:.0f} + {f['serial_loads_per_collision']:.1f} "
                          "x (load latency): about that many loads per collision wait for one another."]
        lines += ["", "The last two columns time the engine's own kernels on the state of that run: the "
                      "winner of the tournament tree taken and put back later, each update starting from the "
                      "tree the last one left (every event does one to three), and the 3 x 3 pair search of a "
                      "disk drawn at random, the searches independent of one another (a collision does two, a "
                      "cell crossing one over a strip of three cells)."]
        return "\n".join(lines) + "\n"
    if "collapse" in report:
        lines += ["| run | finished | collisions | TC fraction | kernel s |", "| --- | --- | --- | --- | --- |"]
        for label, row in report["collapse"].items():
            if row["finished"]:
                lines.append(f"| {label} | yes | {row['collisions']:,} | {row['tc_fraction']:.3f} | "
                             f"{row['kernel_seconds']:.2f} |")
            else:
                lines.append(f"| {label} | no: {row['error'][:60]} | | | |")
        return "\n".join(lines) + "\n"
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
    parser = argparse.ArgumentParser(prog="granlmp bench reference", description=__doc__.split("\n\n")[0])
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
