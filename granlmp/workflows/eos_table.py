"""The exact engine's own equation of state: Z(phi) and chi(phi) of elastic hard disks, N = 1000.

Runs the scenes of inputs/scenes/eos_dense through :func:`granlmp.workflows.runner.run_tasks` and
writes the table as package data, analysis/theory/data/eos_measured.csv (values, errors, scene,
seed, commit), read by :mod:`granlmp.analysis.theory.eos_measured`.  The bulk density is that of the
centres :data:`BULK_MARGIN` from every wall, from the run's trajectory frames.  ``python -m
granlmp.workflows.eos_table --out runs/eos_dense [--jobs 1] [--only phi0.300,phi0.700]``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from granlmp.analysis.measure.frames import frames_from_lammps_dump
from granlmp.analysis.measure.sampler import BULK_MARGIN as SUMMARY_MARGIN
from granlmp.analysis.theory import eos_measured
from granlmp.errors import GranlmpError, InputError
from granlmp.paths import SCENES_DIR
from granlmp.provenance import source_revision
from granlmp.rundir import RunDir, write_text
from granlmp.scene import load_scene
from granlmp.workflows.runner import RunTask, run_state, run_tasks

SCENES = SCENES_DIR / "eos_dense"
#: the order the runs are made in: the check point first, then the hexatic range, then the rest,
#: so that a campaign cut short still has what matters most
ORDER = ("0.300", "0.700", "0.710", "0.720", "0.690", "0.705", "0.715", "0.680", "0.695", "0.725", "0.730",
         "0.740", "0.500", "0.600", "0.640", "0.660", "0.550", "0.760", "0.780", "0.800", "0.820", "0.850")
#: Bernard & Krauth (PRL 107, 155704 (2011)): the liquid-hexatic coexistence of hard disks in the
#: thermodynamic limit, beta P d^2 = 9.185 from area fraction 0.700 to 0.716
COEXISTENCE_PRESSURE, COEXISTENCE_RANGE = 9.185, (0.700, 0.716)
#: [length] the bulk of the table: centres at least this far from every wall.  The walls' structure
#: reaches further than the summary's SUMMARY_MARGIN = 3 d (analysis/measure/sampler.py): at area
#: fraction 0.60 and 0.64 (N = 1000, 1500 time units) the density of centres >= m from every wall rises
#: by 0.6% from m = 3 to m = 7 and is flat beyond (0.03% from 7 to 10), so that a 3 d bulk put Z 2-3%
#: high at a given phi.
BULK_MARGIN = 8.0
#: blocks of the trajectory frames for the errors of the density and of the margin's correction
FRAME_BLOCKS = 10


def bulk_sums(frame, length: float, width: float, margin: float) -> tuple[float, float]:
    """(number of centres at least ``margin`` from every wall, their sum of v^2) in one frame."""
    x, y = frame.positions[:, 0], frame.positions[:, 1]
    inside = (x >= margin) & (x <= length - margin) & (y >= margin) & (y <= width - margin)
    v = frame.velocities[inside]
    return float(inside.sum()), float((v * v).sum())


def window_rows(run_dir: Path, scene, summary: dict, row_of, hint: str = "measure.trajectory_interval") -> np.ndarray:
    """``row_of(frame)`` for each trajectory frame of the run's sampling window, as an array (InputError
    naming ``hint`` without a trajectory or with fewer than 2 x :data:`FRAME_BLOCKS` frames)."""
    s = scene.system
    path = RunDir(run_dir).trajectory_file
    if not path.is_file():
        raise InputError(f"{path}: no trajectory ({hint})")
    rows = np.array([row_of(f) for f in frames_from_lammps_dump(path, s.length, s.width, float(summary["trajectory_time_unit"]))
                     if f.time >= scene.run.equilibration_time - 1e-9], float)
    if len(rows) < 2 * FRAME_BLOCKS:
        raise InputError(f"{path}: {len(rows)} frames in the sampling window; allowed >= {2 * FRAME_BLOCKS} "
                         "(measure.trajectory_interval)")
    return rows


def block_estimates(rows: np.ndarray, estimates) -> tuple[np.ndarray, np.ndarray]:
    """``estimates(rows)`` and its error from :data:`FRAME_BLOCKS` consecutive blocks of the rows."""
    blocks = np.array([estimates(b) for b in np.array_split(rows, FRAME_BLOCKS)])
    return np.array(estimates(rows)), blocks.std(axis=0, ddof=1) / math.sqrt(FRAME_BLOCKS)


def bulk_correction(run_dir: Path, scene, summary: dict, margin: float = BULK_MARGIN) -> dict:
    """The bulk at ``margin`` from the run's trajectory frames of the sampling window: its density (and
    error, from :data:`FRAME_BLOCKS` blocks of frames) and ``factor`` = rho T of the summary's bulk
    (``bulk_margin``) over rho T of this one, in the same frames, with its error: Z = P / (rho T) of the
    summary times ``factor`` is Z of this bulk, the ratio's covariance of P and T kept (T is one in both)."""
    s = scene.system
    inner_area = (s.length - 2 * margin) * (s.width - 2 * margin)
    m0 = float(summary["bulk_margin"])
    outer_area = (s.length - 2 * m0) * (s.width - 2 * m0)
    rows = window_rows(run_dir, scene, summary, lambda f: bulk_sums(f, s.length, s.width, m0)
                       + bulk_sums(f, s.length, s.width, margin), "the eos_dense scenes set measure.trajectory_interval")

    def estimates(r):
        return r[:, 2].sum() / (len(r) * inner_area), (r[:, 1].sum() / outer_area) / (r[:, 3].sum() / inner_area)

    value, err = block_estimates(rows, estimates)
    return {"bulk_density": float(value[0]), "bulk_density_err": float(err[0]), "factor": float(value[1]),
            "factor_err": float(err[1]), "frames": len(rows),
            "outer_density": float(rows[:, 0].sum() / (len(rows) * outer_area))}


def scene_files(only=None) -> list[Path]:
    """The scene files in :data:`ORDER` (``only``: names like "phi0.700")."""
    files = {p.stem: p for p in SCENES.glob("phi*.toml")}
    order = [f"phi{t}" for t in ORDER if f"phi{t}" in files]
    order += sorted(set(files) - set(order))
    if only:
        unknown = sorted(set(only) - set(files))
        if unknown:
            raise SystemExit(f"--only: no scene {', '.join(unknown)} in {SCENES} (there: {', '.join(order)})")
        order = [k for k in order if k in only]
    return [files[k] for k in order]


def tasks(out: Path, only=None) -> list[RunTask]:
    return [RunTask(p.stem, load_scene(p), "reference", out / p.stem, extra={"scene": p.name})
            for p in scene_files(only)]


def commit() -> str:
    """The checkout's commit (with "+dirty" when it has changes), or "unknown" (granlmp.provenance)."""
    rev = source_revision()
    if not rev["git_commit"]:
        return "unknown"
    return rev["git_commit"] + ("+dirty" if rev["git_dirty"] else "")


def row(task: RunTask, summary: dict) -> dict | None:
    """One table row from a run's summary and trajectory (None when the run measured no Z).

    Z = P / (rho T): P of the far wall's middle half, rho T of the bulk :data:`BULK_MARGIN` from every wall
    (the summary's Z, of its 3 d bulk, times :func:`bulk_correction`'s factor); phi = pi rho / 4 of that bulk."""
    z3, z3_err = summary.get("compressibility_far_wall_mid"), summary.get("compressibility_far_wall_mid_err")
    if z3 is None or summary.get("bulk_density") is None or not all(math.isfinite(v) for v in (z3, z3_err)):
        return None
    bulk = bulk_correction(task.out, task.scene, summary)
    margin = BULK_MARGIN
    z = z3 * bulk["factor"]
    z_err = math.hypot(z3_err * bulk["factor"], z3 * bulk["factor_err"])
    rho, rho_err = bulk["bulk_density"], bulk["bulk_density_err"]
    if bulk["outer_density"] > rho + 3.0 * rho_err:
        # the centre less dense than the 3 d bulk: the box's crystal, strained by the square box's walls
        # (their rows denser than the centre), holds no uniform bulk; the summary's 3 d one, as before
        margin, z, z_err = SUMMARY_MARGIN, z3, z3_err
        rho, rho_err = summary["bulk_density"], summary["bulk_density_err"]
    phi, phi_err = rho * math.pi / 4.0, rho_err * math.pi / 4.0
    chi = (z - 1.0) / (2.0 * phi)
    # chi's error from Z's and phi's (independent to first order: Z's error dominates by 10-100x)
    chi_err = math.hypot(z_err / (2.0 * phi), chi * phi_err / phi)
    s = task.scene
    return {"area_fraction": phi, "area_fraction_err": phi_err, "compressibility": z, "compressibility_err": z_err,
            "contact_value": chi, "contact_value_err": chi_err,
            "converged": int(bool(summary.get("compressibility_error_converged"))),
            "n_particles": s.system.n_particles, "length": s.system.length, "width": s.system.width,
            "equilibration_time": s.run.equilibration_time, "sampling_time": s.run.sampling_time,
            "seed": s.run.seed, "scene": f"inputs/scenes/eos_dense/{task.extra['scene']}",
            "cpu_time_s": summary.get("cpu_time_s", math.nan), "bulk_margin": margin,
            "margin3_area_fraction": bulk["outer_density"] * math.pi / 4.0, "margin_factor": bulk["factor"],
            "margin_factor_err": bulk["factor_err"], "frames": bulk["frames"]}


def finite_size_note(rows: list[dict]) -> str:
    """How far this table's beta P d^2 = Z 4 phi / pi lies from Bernard & Krauth's coexistence pressure
    at the points inside their coexistence range (a computed sentence)."""
    lo, hi = COEXISTENCE_RANGE
    inside = [r for r in rows if lo <= r["area_fraction"] <= hi]
    if not inside:
        return f"no point of this table lies in {lo:.3f}-{hi:.3f}"
    parts = []
    for r in sorted(inside, key=lambda r: r["area_fraction"]):
        bp = r["compressibility"] * 4.0 * r["area_fraction"] / math.pi
        bp_err = r["compressibility_err"] * 4.0 * r["area_fraction"] / math.pi
        parts.append(f"{r['area_fraction']:.4f}: {bp:.3f} +- {bp_err:.3f} ({bp / COEXISTENCE_PRESSURE - 1:+.1%})")
    return (f"beta P d^2 in {lo:.3f}-{hi:.3f} (Bernard & Krauth's flat {COEXISTENCE_PRESSURE:g} for N -> oo): "
            + "; ".join(parts))


def margin_note(rows: list[dict]) -> str:
    """The 3 d bulk's area fraction against this table's, in the fluid (below the coexistence range) and
    which rows keep the 3 d bulk (a computed phrase)."""
    fluid = [r["margin3_area_fraction"] / r["area_fraction"] - 1.0 for r in rows
             if r["area_fraction"] < COEXISTENCE_RANGE[0] and r["bulk_margin"] == BULK_MARGIN]
    kept = [f"{r['area_fraction']:.3f}" for r in sorted(rows, key=lambda r: r["area_fraction"])
            if r["bulk_margin"] != BULK_MARGIN]
    text = (f"below {COEXISTENCE_RANGE[0]:.3f} by {min(fluid):+.2%} to {max(fluid):+.2%}" if fluid
            else f"(no fluid row below {COEXISTENCE_RANGE[0]:.3f})")
    return text + ("; rows whose centre is less dense than the 3 d bulk by 3 errors (the box's strained crystal, "
                   f"no uniform bulk) keep the 3 d bulk: {', '.join(kept)}" if kept else "")


def write_table(rows: list[dict], path: Path, provenance: str) -> None:
    """The table as CSV, sorted by area fraction, '#' lines of provenance first (atomic write)."""
    rows = sorted(rows, key=lambda r: r["area_fraction"])
    names = list(eos_measured.COLUMNS)
    lines = [f"# {line}" for line in provenance.splitlines()] + [",".join(names)]
    for r in rows:
        lines.append(",".join(repr(float(r[k])) if isinstance(r[k], float) else str(r[k]) for k in names))
    write_text(path, "\n".join(lines) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m granlmp.workflows.eos_table", description=__doc__)
    parser.add_argument("--out", default="runs/eos_dense", help="directory of the runs (complete runs are reused)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel runs (default 1: one core)")
    parser.add_argument("--only", default="", help="comma-separated scene names, e.g. phi0.300,phi0.700")
    parser.add_argument("--table", default=str(eos_measured.TABLE), help="where to write the table")
    parser.add_argument("--collect", action="store_true", help="run nothing: the table of the complete runs")
    args = parser.parse_args(argv)
    only = [s for s in args.only.split(",") if s] or None
    todo = tasks(Path(args.out), only)
    failures: dict = {}
    if args.collect:
        summaries = {t.key: RunDir(t.out).read_summary() for t in todo if run_state(t) == "complete"}
    else:
        summaries = run_tasks(todo, jobs=args.jobs, failures=failures)
    try:
        rows = [r for t in todo if t.key in summaries and (r := row(t, summaries[t.key])) is not None]
    except GranlmpError as err:
        print(f"eos_table: {err}", file=sys.stderr)
        return getattr(err, "exit_status", 3)
    missing = [t.key for t in todo if t.key not in summaries]
    provenance = "\n".join([
        "The exact engine's (reference_sim) equation of state of elastic hard disks, N = 1000, square box with",
        "hard walls (a thermal wall at T = 1 at x = 0): Z = P/(rho T) from the far wall's middle half and the bulk",
        f"(centres >= {BULK_MARGIN:g} d from every wall, from the trajectory frames: Z = the summary's Z of its "
        f"{SUMMARY_MARGIN:g} d bulk",
        f"x margin_factor = (rho T of the {SUMMARY_MARGIN:g} d bulk) / (rho T of this bulk) in the same frames; "
        "area_fraction = pi rho / 4",
        f"of this bulk, margin3_area_fraction that of the {SUMMARY_MARGIN:g} d bulk);",
        "chi = (Z - 1)/(2 phi) by the virial theorem of hard disks; errors: blocking of the",
        "per-interval series (converged = 0: a lower bound).  Finite size: N = 1000 in a square box is far from",
        "the thermodynamic limit in the hexatic range 0.700-0.716 (Bernard & Krauth, PRL 107, 155704 (2011):",
        "the Mayer-Wood loop there shrinks with N; runs of 150 + 500 time units may not equilibrate it).",
        finite_size_note(rows) + ".",
        f"made by: python -m granlmp.workflows.eos_table --out {args.out}" + (f" --only {args.only}" if only else ""),
        f"commit: {commit()}",
        f"scenes not in this table (not run or failed): {', '.join(missing) if missing else 'none'}",
        f"Changed (issue 22 audit): the bulk was centres >= {SUMMARY_MARGIN:g} d from every wall, which holds the",
        "walls' depleted band in: its area fraction is off this table's " + margin_note(rows) + ".  A low area",
        "fraction put Z and chi high at a given area fraction (margin3_area_fraction: the 3 d bulk's)."])
    write_table(rows, Path(args.table), provenance)
    print(f"{len(rows)} points written to {args.table}; {len(missing)} scenes missing", file=sys.stderr)
    return 0 if not failures else 3


if __name__ == "__main__":
    sys.exit(main())
