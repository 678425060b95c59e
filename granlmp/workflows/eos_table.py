"""The exact engine's own equation of state: Z(phi) and chi(phi) of elastic hard disks, N = 1000.

Runs the scenes of inputs/scenes/eos_dense through :func:`granlmp.workflows.runner.run_tasks` and
writes the table as package data, analysis/theory/data/eos_measured.csv (values, errors, scene,
seed, commit), read by :mod:`granlmp.analysis.theory.eos_measured`.  ``python -m
granlmp.workflows.eos_table --out runs/eos_dense [--jobs 1] [--only phi0.300,phi0.700]``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from granlmp.analysis.theory import eos_measured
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
    """One table row from a run's summary (None when the run measured no Z)."""
    z, z_err = summary.get("compressibility_far_wall_mid"), summary.get("compressibility_far_wall_mid_err")
    rho, rho_err = summary.get("bulk_density"), summary.get("bulk_density_err")
    if z is None or rho is None or not all(math.isfinite(v) for v in (z, z_err, rho, rho_err)):
        return None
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
            "cpu_time_s": summary.get("cpu_time_s", math.nan)}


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
    rows = [r for t in todo if t.key in summaries and (r := row(t, summaries[t.key])) is not None]
    missing = [t.key for t in todo if t.key not in summaries]
    provenance = "\n".join([
        "The exact engine's (reference_sim) equation of state of elastic hard disks, N = 1000, square box with",
        "hard walls (a thermal wall at T = 1 at x = 0): Z = P/(rho T) from the far wall's middle half and the bulk",
        "(3 d from every wall); chi = (Z - 1)/(2 phi) by the virial theorem of hard disks; errors: blocking of the",
        "per-interval series (converged = 0: a lower bound).  Finite size: N = 1000 in a square box is far from",
        "the thermodynamic limit in the hexatic range 0.700-0.716 (Bernard & Krauth, PRL 107, 155704 (2011):",
        "the Mayer-Wood loop there shrinks with N; runs of 150 + 500 time units may not equilibrate it).",
        finite_size_note(rows) + ".",
        f"made by: python -m granlmp.workflows.eos_table --out {args.out}" + (f" --only {args.only}" if only else ""),
        f"commit: {commit()}",
        f"scenes not in this table (not run or failed): {', '.join(missing) if missing else 'none'}"])
    write_table(rows, Path(args.table), provenance)
    print(f"{len(rows)} points written to {args.table}; {len(missing)} scenes missing", file=sys.stderr)
    return 0 if not failures else 3


if __name__ == "__main__":
    sys.exit(main())
