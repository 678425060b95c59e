"""The reference benchmark's scans of the TC time: the measurement behind the default tc.

``python benchmarks/reference.py --tc-scan``: a dense (area fraction 0.73,
rho/rho_c = 0.8, the paper's dense limit) r = 0.9 gas at each ``--tc-values``: profiles of
T and density against the smallest tc, the fraction of TC collisions and the speed
(docs/reference_engine.md explains the choice of the default).
``python benchmarks/reference.py --collapse-scan``: dense r = 0.5 and r = 0 gases at each
tc, finished or stopped, and their cost.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.reference_rates import machine
from granlmp.errors import RunError
from granlmp.reference import run_scene
from granlmp.rundir import RunDir
from granlmp.scene import Scene, scene_from_dict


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



def markdown_tc_scan(report: dict) -> list[str]:
    """The table of :func:`tc_scan`: each run's speed and TC fraction, its profiles against the base."""
    lines = [f"Profiles compared with {report.get('base')} (RMS relative difference over bins).", "",
             "| run | collisions/s | collisions | TC fraction | T (heated half) rms log dev. | density rms rel. dev. |",
             "| --- | --- | --- | --- | --- | --- |"]
    for label, row in report["runs"].items():
        if "error" in row:
            lines.append(f"| {label} | stopped: {row['error'][:70]} | | | | |")
            continue
        lines.append(f"| {label} | {row['collisions_per_second']:,.0f} | {row['collisions']:,} | "
                     f"{row['tc_fraction']:.2e} | {row.get('temperature_hot_half_rms_log_dev', 0):.4f} | "
                     f"{row.get('density_ratio_rms_rel_dev', 0):.4f} |")
    return lines


def markdown_collapse_scan(report: dict) -> list[str]:
    """The table of :func:`collapse_scan`: finished or stopped, and the cost."""
    lines = ["| run | finished | collisions | TC fraction | kernel s |", "| --- | --- | --- | --- | --- |"]
    for label, row in report["collapse"].items():
        if row["finished"]:
            lines.append(f"| {label} | yes | {row['collisions']:,} | {row['tc_fraction']:.3f} | "
                         f"{row['kernel_seconds']:.2f} |")
        else:
            lines.append(f"| {label} | no: {row['error'][:60]} | | | |")
    return lines
