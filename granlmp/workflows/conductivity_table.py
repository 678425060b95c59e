"""The exact engine's thermal conductivity of elastic hard disks by Fourier's law, kappa / kappa_0 against phi.

Runs the scenes of inputs/scenes/conductivity (a box between the heated wall at T = 1 and a thermal far
wall, each scene with ``--seeds`` seeds) through :func:`granlmp.workflows.runner.run_tasks`, and writes
analysis/theory/data/conductivity_measured.csv, read by :mod:`granlmp.analysis.theory.transport_measured`.
With ``--trajectory-interval`` the runs write frames and the bulk is eos_table's 8 d one.  ``python -m
granlmp.workflows.conductivity_table --out runs/conductivity --seeds 4 --trajectory-interval 10 [--jobs 1] [--only phi0.05]``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.stats.balance import energy_balance
from granlmp.analysis.theory import enskog, transport_measured
from granlmp.paths import SCENES_DIR
from granlmp.rundir import RunDir, write_text
from granlmp.scene import load_scene
from granlmp.workflows.eos_table import BULK_MARGIN, block_estimates, commit, window_rows
from granlmp.workflows.runner import RunTask, run_state, run_tasks

SCENES = SCENES_DIR / "conductivity"
#: seeds of a point: the scene's seed + SEED_STEP k, k = 0 .. seeds - 1
SEED_STEP = 1000
#: the central bins: at least this fraction of L and KNUDSEN_PATHS measured mean free paths from each wall
CENTRAL_FRACTION, KNUDSEN_PATHS = 0.25, 5.0


def scene_files(only=None) -> list[Path]:
    """The scene files by area fraction (``only``: names like "phi0.05")."""
    files = {p.stem: p for p in SCENES.glob("phi*.toml")}
    if only:
        unknown = sorted(set(only) - set(files))
        if unknown:
            raise SystemExit(f"--only: no scene {', '.join(unknown)} in {SCENES} (there: {', '.join(sorted(files))})")
    return [files[k] for k in sorted(files) if not only or k in only]


def tasks(out: Path, only=None, seeds: int = 2, trajectory_interval: float = 0.0) -> list[RunTask]:
    """One run per scene and seed, into out/<scene>_s<seed>; with ``trajectory_interval`` > 0 [time] the
    runs write trajectory frames that far apart (then c is the 8 d bulk's: :func:`frames_side_wall_ratio`)."""
    todo = []
    for p in scene_files(only):
        base = load_scene(p)
        for k in range(seeds):
            seed = base.run.seed + SEED_STEP * k
            over = {"run.seed": seed} | ({"measure.trajectory_interval": trajectory_interval} if trajectory_interval else {})
            todo.append(RunTask(f"{p.stem}_s{seed}", base.with_overrides(over), "reference",
                                out / f"{p.stem}_s{seed}", extra={"scene": p.name, "point": p.stem}))
    return todo


def central_bins(profile: dict, length: float) -> np.ndarray:
    """Bool mask of the bins at least max(CENTRAL_FRACTION L, KNUDSEN_PATHS lambda_max) from both walls,
    lambda_max the largest measured mean free path of the profile's fully reachable bins."""
    x = np.asarray(profile["x"], float)
    reach = fully_reachable(profile["reachable_fraction"])
    margin = max(CENTRAL_FRACTION * length, KNUDSEN_PATHS * longest_path(profile))
    return reach & (x >= margin) & (x <= length - margin)


def longest_path(profile: dict) -> float:
    """The largest measured mean free path of the fully reachable bins [length]."""
    return float(np.nanmax(np.asarray(profile["mean_free_path"], float)[fully_reachable(profile["reachable_fraction"])]))


def gradient(x, t, t_err) -> tuple[float, float, float, float, float]:
    """Weighted straight line through T(x): (slope, its error, T at the window's middle, its error,
    chi2/dof); the errors scaled up by sqrt(chi2/dof) when it exceeds 1."""
    x, t, w = np.asarray(x, float), np.asarray(t, float), 1.0 / np.asarray(t_err, float) ** 2
    xm = float(np.sum(w * x) / np.sum(w))
    sxx = float(np.sum(w * (x - xm) ** 2))
    slope = float(np.sum(w * (x - xm) * t) / sxx)
    t_mid = float(np.sum(w * t) / np.sum(w))
    chi2 = float(np.sum(w * (t - t_mid - slope * (x - xm)) ** 2)) / max(1, len(x) - 2)
    scale = math.sqrt(max(1.0, chi2))
    mid = 0.5 * (x[0] + x[-1])
    return slope, scale / math.sqrt(sxx), t_mid + slope * (mid - xm), scale * math.sqrt(1.0 / np.sum(w)), chi2


def side_wall_ratio(summary: dict, profile: dict, scene) -> float:
    """c = the bulk density (``bulk_density``: ``bulk_margin`` from every wall) over the full-width density
    of the profile's bins in the same x range: the bulk's density is c times the profile's (the side walls'
    strips and layers; W / (W - d) for an ideal gas, about 1 in a dense fluid, measured)."""
    margin, length = summary["bulk_margin"], scene.system.length
    x, half = np.asarray(profile["x"], float), 0.5 * length / scene.measure.bins
    inside = (x - half >= margin - 1e-9) & (x + half <= length - margin + 1e-9)
    full = float(np.mean(np.asarray(profile["area_fraction"], float)[inside])) * 4.0 / math.pi
    return summary["bulk_density"] / full


def central_range(profile: dict, scene) -> tuple[float, float]:
    """(from, to) [length] of the central bins' x range (:func:`central_bins`)."""
    x = np.asarray(profile["x"], float)[central_bins(profile, scene.system.length)]
    half = 0.5 * scene.system.length / scene.measure.bins
    return float(x[0] - half), float(x[-1] + half)


def frames_side_wall_ratio(run_dir, scene, summary: dict, x_range, margin: float = BULK_MARGIN) -> dict:
    """c from the run's trajectory frames of the sampling window: the density of centres at least
    ``margin`` from every wall (eos_table's bulk, which leaves out the walls' depleted band 3-7 d out) over
    the full-width density (per unit of W), both in the x range ``x_range`` cut to ``margin`` from the
    thermal walls, in the same frames; the error from eos_table's blocks of frames.  Also the same
    ratio at the summary's ``bulk_margin`` (3 d), to compare with :func:`side_wall_ratio`."""
    s = scene.system
    m3 = float(summary["bulk_margin"])
    lo, hi = max(x_range[0], margin), min(x_range[1], s.length - margin)

    def counts(f):
        x, y = f.positions[:, 0], f.positions[:, 1]
        slab = (x >= lo) & (x <= hi)
        return (np.sum(slab & (y >= margin) & (y <= s.width - margin)), np.sum(slab),
                np.sum(slab & (y >= m3) & (y <= s.width - m3)))

    rows = window_rows(run_dir, scene, summary, counts)

    def ratios(r):
        full = r[:, 1].sum() / s.width
        return r[:, 0].sum() / (s.width - 2 * margin) / full, r[:, 2].sum() / (s.width - 2 * m3) / full

    value, err = block_estimates(rows, ratios)
    return {"ratio": float(value[0]), "ratio_err": float(err[0]), "ratio_summary_margin": float(value[1]),
            "ratio_summary_margin_err": float(err[1]), "frames": len(rows), "x_range": (lo, hi)}


def measure(task: RunTask, summary: dict, profile: dict, timeseries: dict, frames: bool = True) -> dict:
    """One run's heat flux (both walls), gradient, central area fraction and temperature, kappa / kappa_0.

    The flux per unit width and the area fraction are the bulk's: the profile's area fraction times c,
    the walls' energy per unit time over the width W / c that holds the disks at the bulk's density; c is
    :func:`frames_side_wall_ratio` (8 d bulk) when the run wrote trajectory frames (and ``frames``), else
    :func:`side_wall_ratio` (the summary's 3 d bulk)."""
    s = task.scene
    c3 = side_wall_ratio(summary, profile, s)
    c, margin = c3, float(summary["bulk_margin"])
    if frames and task.out is not None and RunDir(task.out).trajectory_file.is_file():
        c, margin = frames_side_wall_ratio(task.out, s, summary, central_range(profile, s))["ratio"], BULK_MARGIN
    length, width = s.system.length, s.system.width / c
    teq, tsamp = s.run.equilibration_time, summary["sampling_time"]
    balance = energy_balance(timeseries, teq, s.run.blocks)
    q_hot, q_err = balance.injected_rate / width, balance.injected_rate_err / width
    q_far = -summary["energy_far_wall"] / (tsamp * width)
    q = 0.5 * (q_hot + q_far)  # they differ by d(KE)/dt only
    mask = central_bins(profile, length)
    x = np.asarray(profile["x"], float)[mask]
    slope, slope_err, t_c, t_c_err, chi2 = gradient(x, np.asarray(profile["temperature"], float)[mask],
                                                    np.asarray(profile["temperature_err"], float)[mask])
    phi = np.asarray(profile["area_fraction"], float)[mask] * c
    phi_err = np.asarray(profile["area_fraction_err"], float)[mask] * c
    kappa = -q / slope
    kappa0 = float(enskog.dilute_conductivity(t_c))
    rel = math.hypot(q_err / q, slope_err / slope)
    factor = kappa / kappa0
    return {"point": task.extra["point"], "scene": task.extra["scene"], "seed": s.run.seed,
            "area_fraction": float(phi.mean()), "area_fraction_err": float(np.sqrt(np.sum(phi_err ** 2))) / len(phi),
            "temperature": t_c, "temperature_err": t_c_err, "heat_flux": q, "heat_flux_err": q_err,
            "heat_flux_hot": q_hot, "heat_flux_far": q_far, "gradient": slope, "gradient_err": slope_err,
            "gradient_chi2": chi2, "factor": factor, "factor_err": factor * math.hypot(rel, 0.5 * t_c_err / t_c),
            "central_from": float(x[0] - 0.5 * length / s.measure.bins),
            "central_to": float(x[-1] + 0.5 * length / s.measure.bins),
            "cpu_time_s": float(summary.get("cpu_time_s", math.nan)), "length_over_mfp": length / longest_path(profile),
            "side_wall_ratio": c, "side_wall_ratio_3d": c3, "bulk_margin": margin}


def combine(runs: list[dict], scene) -> dict:
    """One table row from a point's seeds: weighted means; the factor's error is the larger of the
    combined block error scaled by the seeds' Birge ratio sqrt(chi2/dof) and the seeds' standard error."""
    f = np.array([r["factor"] for r in runs])
    fe = np.array([r["factor_err"] for r in runs])
    w = 1.0 / fe ** 2
    mean = float(np.sum(w * f) / np.sum(w))
    block_err = float(1.0 / math.sqrt(np.sum(w)))
    n = len(runs)
    chi2 = float(np.sum(w * (f - mean) ** 2)) / max(1, n - 1)
    seed_err = float(f.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan

    def avg(key):
        return float(np.mean([r[key] for r in runs]))

    def err(key):
        return float(math.sqrt(np.sum(np.square([r[key] for r in runs]))) / n)

    phi = avg("area_fraction")
    sy = scene.system
    return {"area_fraction": phi, "area_fraction_err": err("area_fraction_err"),
            "temperature": avg("temperature"), "temperature_err": err("temperature_err"),
            "conductivity_factor": mean,
            "conductivity_factor_err": max(block_err * math.sqrt(max(1.0, chi2)), seed_err if n > 1 else 0.0),
            "factor_block_err": block_err, "factor_seed_err": seed_err, "seed_chi2": chi2,
            "enskog_factor": float(enskog.conductivity_factor(phi, contact="measured")),
            "heat_flux": avg("heat_flux"), "heat_flux_err": err("heat_flux_err"),
            "heat_flux_hot": avg("heat_flux_hot"), "heat_flux_far": avg("heat_flux_far"),
            "gradient": avg("gradient"), "gradient_err": err("gradient_err"),
            "central_from": runs[0]["central_from"], "central_to": runs[0]["central_to"], "n_seeds": n,
            "n_particles": sy.n_particles, "length": sy.length, "width": sy.width,
            "far_wall_temperature": scene.far_wall.temperature, "equilibration_time": scene.run.equilibration_time,
            "sampling_time": scene.run.sampling_time, "seeds": "+".join(str(r["seed"]) for r in runs),
            "scene": f"inputs/scenes/conductivity/{runs[0]['scene']}", "cpu_time_s": float(np.sum([r["cpu_time_s"] for r in runs])),
            "length_over_mfp": min(r["length_over_mfp"] for r in runs), "side_wall_ratio": avg("side_wall_ratio"),
            "bulk_margin": runs[0]["bulk_margin"] if len({r["bulk_margin"] for r in runs}) == 1 else math.nan}


def write_table(rows: list[dict], path: Path, provenance: str) -> None:
    """The table as CSV, sorted by area fraction, '#' lines of provenance first (atomic write)."""
    names = list(transport_measured.COLUMNS)
    lines = [f"# {line}" for line in provenance.splitlines()] + [",".join(names)]
    for r in sorted(rows, key=lambda r: r["area_fraction"]):
        lines.append(",".join(repr(float(r[k])) if isinstance(r[k], float) else str(r[k]) for k in names))
    write_text(path, "\n".join(lines) + "\n")


def size_note(rows: list[dict]) -> str:
    """The boxes of the table, in numbers read off its rows."""
    def span(key, fmt="g"):
        lo, hi = min(r[key] for r in rows), max(r[key] for r in rows)
        return f"{lo:{fmt}}" if lo == hi else f"{lo:{fmt}}-{hi:{fmt}}"

    return (f"N = {span('n_particles')} disks in L x W = ({span('length')}) x ({span('width')}) d, L >= "
            f"{min(r['length_over_mfp'] for r in rows):.0f} measured mean free paths; far wall T = {span('far_wall_temperature')}")


def side_wall_note(rows: list[dict]) -> str:
    """The measured side-wall ratio c at its extremes against the ideal gas's W / (W - d)."""
    lo, hi = (f(rows, key=lambda r: r["side_wall_ratio"]) for f in (min, max))
    return (f"c from {lo['side_wall_ratio']:.4f} (phi = {lo['area_fraction']:.3f}) to {hi['side_wall_ratio']:.4f} "
            f"(phi = {hi['area_fraction']:.3f}); W / (W - d) = {hi['width'] / (hi['width'] - 1):.4f}.")


def margin_words(rows: list[dict]) -> str:
    """Which bulk gave c, read off the rows."""
    if not rows:
        return "no rows"
    margins = sorted({r["bulk_margin"] for r in rows})
    if margins == [BULK_MARGIN]:
        return f"{BULK_MARGIN:g} d from every wall, from the trajectory frames"
    return " or ".join(f"{m:g} d" for m in margins) + " from every wall" + (
        ", the summary's" if BULK_MARGIN not in margins else "; 8 d: from the trajectory frames")


def balance_note(rows: list[dict]) -> str:
    """The two walls' fluxes against each other, the block error against the seed scatter (computed)."""
    worst = max(rows, key=lambda r: abs(r["heat_flux_hot"] - r["heat_flux_far"]) / r["heat_flux_err"])
    dev = abs(worst["heat_flux_hot"] - worst["heat_flux_far"]) / worst["heat_flux_err"]
    ratios = [r["factor_seed_err"] / r["factor_block_err"] for r in rows if math.isfinite(r["factor_seed_err"])]
    return (f"heated against far wall flux: at most {dev:.2f} block errors apart (phi = {worst['area_fraction']:.3f}); "
            f"seed scatter / block error of the factor: median {float(np.median(ratios)):.2f}, "
            f"range {min(ratios):.2f}-{max(ratios):.2f} over {len(ratios)} points")


def correction_note(before: list[dict], after: list[dict]) -> list[str]:
    """The table's rows (c of the 8 d bulk) against the same runs' rows with the summary's 3 d c, per
    point: c's ratio, the area fraction, conductivity_factor and its ratio to Enskog's factor before and
    after, the shifts in units of the factor's relative error (computed lines)."""
    old = {r["scene"]: r for r in before}
    lines = []
    for r in sorted((r for r in after if r["scene"] in old), key=lambda r: r["area_fraction"]):
        o = old[r["scene"]]
        rel = r["conductivity_factor_err"] / r["conductivity_factor"]
        ratio_o, ratio_n = (x["conductivity_factor"] / x["enskog_factor"] for x in (o, r))
        lines.append(f"phi {o['area_fraction']:.4f} -> {r['area_fraction']:.4f} (c {r['side_wall_ratio'] / o['side_wall_ratio'] - 1:+.2%}): "
                     f"conductivity_factor {o['conductivity_factor']:.4f} -> {r['conductivity_factor']:.4f} "
                     f"({(r['conductivity_factor'] / o['conductivity_factor'] - 1) / rel:+.2f} of its error), ratio to "
                     f"Enskog {ratio_o:.4f} -> {ratio_n:.4f} ({(ratio_n / ratio_o - 1) / rel:+.2f});")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m granlmp.workflows.conductivity_table", description=__doc__)
    parser.add_argument("--out", default="runs/conductivity", help="directory of the runs (complete runs are reused)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel runs (default 1: one core)")
    parser.add_argument("--only", default="", help="comma-separated scene names, e.g. phi0.05,phi0.60")
    parser.add_argument("--seeds", type=int, default=2, help="seeds per point (>= 2)")
    parser.add_argument("--table", default=str(transport_measured.TABLE), help="where to write the table")
    parser.add_argument("--collect", action="store_true", help="run nothing: the table of the complete runs")
    parser.add_argument("--trajectory-interval", type=float, default=0.0,
                        help="write trajectory frames this far apart [time]: c of the 8 d bulk (default 0: none)")
    args = parser.parse_args(argv)
    if args.seeds < 2 or args.jobs < 1 or not (args.trajectory_interval == 0 or args.trajectory_interval >= 1):
        parser.error(f"--seeds {args.seeds} / --jobs {args.jobs} / --trajectory-interval {args.trajectory_interval:g}: "
                     "allowed --seeds >= 2, --jobs >= 1, --trajectory-interval 0 or >= 1")
    only = [s for s in args.only.split(",") if s] or None
    todo = tasks(Path(args.out), only, args.seeds, args.trajectory_interval)
    failures: dict = {}
    if args.collect:
        summaries = {t.key: RunDir(t.out).read_summary() for t in todo if run_state(t) == "complete"}
    else:
        summaries = run_tasks(todo, jobs=args.jobs, failures=failures)
    runs: dict[str, list] = {}
    for t in todo:
        if t.key in summaries:
            rd = RunDir(t.out)
            runs.setdefault(t.extra["point"], []).append(
                (t, measure(t, summaries[t.key], rd.read_profiles(), rd.read_timeseries())))
    rows = [combine([m for _, m in got], got[0][0].scene) for got in runs.values() if len(got) >= 2]
    # the same runs with the summary's 3 d c, to state what the frames' 8 d c changed
    rows_3d = [combine([measure(t, summaries[t.key], RunDir(t.out).read_profiles(), RunDir(t.out).read_timeseries(),
                                frames=False) for t, _ in got], got[0][0].scene)
               for got in runs.values() if len(got) >= 2 and any(m["bulk_margin"] == BULK_MARGIN for _, m in got)]
    missing = sorted({t.extra["point"] for t in todo} - {r["scene"].rsplit("/", 1)[1][:-5] for r in rows})
    provenance = "\n".join([
        "The exact engine's (reference_sim) thermal conductivity of elastic hard disks by Fourier's law: a box",
        "between the heated wall (T = 1, x = 0) and a thermal far wall (T = far_wall_temperature, x = L), specular",
        "side walls.  q = energy through the walls per unit time per unit width (mean of both walls' tallies)",
        "and the area fraction are the bulk's: the width is W / c and the profile's area fraction is times c, c the",
        f"bulk density ({margin_words(rows)}) over the full-width density of the same x range, measured per run;",
        "dT/dx a weighted line over the central bins",
        f"(central_from-central_to: >= {CENTRAL_FRACTION:g} L and >= {KNUDSEN_PATHS:g} measured mean free paths from",
        "each wall, away from the Knudsen layers); kappa = -q/(dT/dx);",
        "conductivity_factor = kappa / kappa_0(T), kappa_0 = (2/d) sqrt(T/pi) at the central temperature.",
        "Errors: blocks of the flux and the profiles, seeds combined (Birge-scaled), or the seeds' scatter if",
        "larger.  Finite size: 2D transport coefficients grow logarithmically with the system size (long-time",
        "tails, Alder & Wainwright 1970; Ernst, Hauge & van Leeuwen 1970): these hold for boxes of this size.",
        (size_note(rows) + "; " + side_wall_note(rows)) if rows else "no rows",
        balance_note(rows) + "." if rows else "no rows",
        *(([f"c of the {BULK_MARGIN:g} d bulk against the summary's 3 d bulk (which holds the side walls' depleted band",
            f"3-7 d out), the same runs, per point: 3 d -> {BULK_MARGIN:g} d:"] + correction_note(rows_3d, rows)) if rows_3d else []),
        f"made by: python -m granlmp.workflows.conductivity_table --out {args.out} --seeds {args.seeds}"
        + (f" --only {args.only}" if only else "") + (" --collect" if args.collect else "")
        + (f" --trajectory-interval {args.trajectory_interval:g}" if args.trajectory_interval else ""),
        f"commit: {commit()}",
        f"points not in this table (not run or failed): {', '.join(missing) if missing else 'none'}"])
    write_table(rows, Path(args.table), provenance)
    print(f"{len(rows)} points written to {args.table}; {len(missing)} points missing", file=sys.stderr)
    return 0 if not failures else 3


if __name__ == "__main__":
    sys.exit(main())
