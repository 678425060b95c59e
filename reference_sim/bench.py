"""Benchmark of the event-driven engine, and the measurement behind the default TC time.

``python -m reference_sim.bench`` (also ``granlmp bench reference`` and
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
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from granlmp.placement import initial_state
from granlmp.scene import Scene, scene_from_dict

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
    from reference_sim import core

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
    from reference_sim.simulation import Simulation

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
            "from reference_sim.bench import bench_scene, _run_collisions\n"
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
    from reference_sim.simulation import Simulation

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
    import numba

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
    report["machine_after"] = machine()
    return report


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
    from granlmp.rundir import RunDir
    from reference_sim import RunError, run_scene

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
    from reference_sim import RunError, run_scene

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


# ----- output ------------------------------------------------------------------------
def _print(title: str, r: dict) -> None:
    print(f"{title}: {r['collisions_per_s']:,.0f} collisions/s, {r['events_per_s']:,.0f} events/s "
          f"(per CPU second: {r['collisions_per_cpu_s']:,.0f} and {r['events_per_cpu_s']:,.0f}; "
          f"{r['collisions']:,} collisions in {r['wall_s']:.2f} s)", flush=True)


def markdown(report: dict) -> str:
    lines = ["# reference_sim benchmark", ""]
    mb = report.get("machine_before", {})
    lines.append(f"Machine: {mb.get('platform')}, {mb.get('cpus')} CPUs, load average before "
                 f"{mb.get('load_average')}, after {report.get('machine_after', {}).get('load_average')}.")
    lines.append("")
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
    args = parser.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if args.collapse_scan:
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
