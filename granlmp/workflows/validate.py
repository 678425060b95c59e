"""``granlmp validate``: the main job.

Runs one scene (the bundled demo by default) on both engines side by side, cross-checks
them bin by bin in units of the combined standard error (:mod:`analysis.compare`), checks
each engine's energy balance and momentum balance, solves the paper's density equation for
the scene (gamma = 2.26, alpha = 1.15, and the values fitted to the exact engine), and writes
``report.md``, ``validate.json`` and figures to the output directory.  Finished runs are
reused, interrupted ones resumed.  Exit status 0 when the engines agree and both balances
hold, 1 otherwise.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np

from analysis import hydro
from analysis.compare import compare_scalar, cross_check, energy_balance, timeseries_mean
from analysis.constants import ALPHA_PAPER, GAMMA_PAPER
from analysis.plots import plot_deviation, profile_figure
from analysis.stress import momentum_balance
from granlmp.rundir import RunDir, write_json
from granlmp.scene import load_scene
from granlmp.workflows.markdown import fmt_cell
from granlmp.workflows.runner import RunTask, run_tasks

ENGINE_LABELS = {"reference": "event-driven (exact)", "lammps": "LAMMPS (soft spheres)"}


def cross_check_runs(dir_a, dir_b, alpha: float = 1e-3):
    """Cross-check two run directories of one scene: profiles bin by bin, plus the mean
    temperature and the heated-wall power as scalars with block errors."""
    ra, rb = RunDir(dir_a), RunDir(dir_b)
    sa, sb = ra.read_scene(), rb.read_scene()
    na, nb = sa.run.blocks, sb.run.blocks
    cc = cross_check(ra.read_profiles(), rb.read_profiles(), na, nb, alpha=alpha)
    ta, tb = ra.read_timeseries(), rb.read_timeseries()
    t0a, t0b = sa.run.equilibration_time, sb.run.equilibration_time
    cc.scalars["mean_temperature"] = compare_scalar(
        "mean_temperature", timeseries_mean(ta, "temperature", t0a, na),
        timeseries_mean(tb, "temperature", t0b, nb), na, nb, alpha)
    ea, eb = energy_balance(ta, t0a, na), energy_balance(tb, t0b, nb)
    cc.scalars["heated_wall_power"] = compare_scalar(
        "heated_wall_power", (ea.injected_rate, ea.injected_rate_err),
        (eb.injected_rate, eb.injected_rate_err), na, nb, alpha)
    return cc


def theory_curves(scene, pressure: float | None, gamma: float, alpha: float) -> dict | None:
    """The paper's density equation for this scene: {column: (x, y)}, or None if unsolvable.

    The temperature follows from the equation of state (eq. pressgen) at the measured
    far-wall pressure.
    """
    s = scene.system
    sol = hydro.solve(s.n_particles, s.width, s.length, s.restitution, gamma, alpha, grid=401)
    if not sol.success:
        return None
    curves = {"density_ratio": (sol.x, sol.density_ratio)}
    if pressure and pressure > 0:
        curves["temperature"] = (sol.x, sol.temperature(pressure=pressure))
    return curves


def main(args) -> int:
    scene = load_scene(args.scene)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = (lambda *a: None) if args.quiet else print
    t0 = time.monotonic()
    tasks = [RunTask("reference", scene, "reference", out / "reference"),
             RunTask("lammps", scene, "lammps", out / "lammps", n_procs=args.np)]
    log(f"granlmp validate: scene {scene.name!r} ({args.scene}) on both engines, in parallel")
    summaries = run_tasks(tasks, jobs=2, log=log)
    missing = [t.key for t in tasks if t.key not in summaries]
    if missing:
        log(f"granlmp validate: the {', '.join(missing)} run failed; see its run directory")
        return 1
    profiles = {k: RunDir(out / k).read_profiles() for k in summaries}
    cc = cross_check_runs(out / "reference", out / "lammps")
    balances = {k: energy_balance(RunDir(out / k).read_timeseries(), scene.run.equilibration_time,
                                  scene.run.blocks) for k in summaries}
    momentum = {k: momentum_balance(profiles[k], summaries[k].get("pressure_far_wall")) for k in summaries}
    energy_ok = all(abs(b.deviation) < 4 for b in balances.values())
    verdict = cc.passed and energy_ok

    theory = theory_curves(scene, summaries["reference"].get("pressure_far_wall"), GAMMA_PAPER, ALPHA_PAPER)
    _write_figures(out, profiles, cc, theory)
    results = {"scene": scene.name, "verdict": "pass" if verdict else "fail",
               "cross_check": cc.to_dict(),
               "energy_balance": {k: vars(b) | {"deviation": b.deviation,
                                                "relative_imbalance": b.relative_imbalance}
                                  for k, b in balances.items()},
               "momentum_balance": momentum,
               "summaries": summaries, "wall_time_s": time.monotonic() - t0}
    write_json(out / "validate.json", results)
    (out / "report.md").write_text(_report(scene, args.scene, cc, balances, momentum, summaries,
                                           verdict, theory is not None))
    log(cc.table())
    log(f"granlmp validate: {'PASS' if verdict else 'FAIL'}; report in {out / 'report.md'}")
    return 0 if verdict else 1


def _write_figures(out: Path, profiles: dict, cc, theory: dict | None) -> None:
    """profiles.png (both engines' profiles, the theory where solved) and deviations.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    quantities = ["density_ratio", "temperature", "temperature_plus", "temperature_minus"]
    if np.isfinite(profiles["reference"]["mean_free_path"]).any():
        quantities.append("mean_free_path")
    if "pressure_xx" in profiles["reference"]:
        quantities.append("pressure_xx")
    fig = profile_figure({ENGINE_LABELS[k]: profiles[k] for k in profiles}, quantities, theory,
                         theory_label=f"eq. zgen, gamma={GAMMA_PAPER}, alpha={ALPHA_PAPER}")
    fig.savefig(out / "profiles.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for q, c in cc.comparisons.items():
        plot_deviation(c.x, c.deviation, ax=ax, label=q)
    ax.set_title("reference - LAMMPS, in units of the combined error")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "deviations.png", dpi=110)
    plt.close(fig)


def _report(scene, scene_path, cc, balances, momentum, summaries, verdict, have_theory) -> str:
    lines = [f"# granlmp validate: {scene.name}", "",
             f"Scene `{scene_path}`: N = {scene.system.n_particles}, L = {scene.system.length:g}, "
             f"W = {scene.system.width:g}, r = {scene.system.restitution:g}, area fraction "
             f"{scene.area_fraction:.3f}, heated wall `{scene.heated_wall.kind}`; sampling "
             f"{scene.run.sampling_time:g} after {scene.run.equilibration_time:g} of equilibration, "
             f"{scene.run.blocks} blocks.", "",
             f"**Verdict: {'the engines agree' if verdict else 'the engines DISAGREE'}** "
             "(criterion: chi-square over bins of the deviations in units of the combined "
             "standard error, p > 0.001 per quantity; energy balance within 4 standard errors).", "",
             "## Cross-check, bin by bin", "", cc.table(), "",
             "![profiles](profiles.png)", "", "![deviations](deviations.png)", "",
             "## Energy balance (sampling window)", "",
             "| engine | injected rate | dissipated rate | imbalance | deviation | bookkeeping |",
             "| --- | --- | --- | --- | --- | --- |"]
    for k, b in balances.items():
        lines.append(f"| {k} | {b.injected_rate:.4g} | {b.dissipated_rate:.4g} | "
                     f"{b.imbalance:.3g} ± {b.imbalance_err:.2g} | {b.deviation:.2f} σ | "
                     f"{b.bookkeeping_error:.1e} |")
    lines += _momentum_table(momentum, summaries) + _runs_table(summaries)
    if have_theory:
        lines += ["The solid line in the density panel is the paper's density equation (eq. zgen "
                  f"with bcnorm) for this scene with the paper's gamma = {GAMMA_PAPER:g} and alpha = {ALPHA_PAPER:g}.", ""]
    return "\n".join(lines)


def _momentum_table(momentum: dict, summaries: dict) -> list[str]:
    lines = ["", "## Momentum balance: P_xx(x) constant, equal to the far-wall pressure", "",
             "| engine | mean P_xx | chi2 / dof about the mean | far-wall pressure | rel. difference |",
             "| --- | --- | --- | --- | --- |"]
    for k, m in momentum.items():
        if m.get("available"):
            lines.append(f"| {k} | {m['mean']:.4g} ± {m['mean_err']:.2g} | {m['chi2']:.1f} / {m['dof']} | "
                         f"{m['pressure_far_wall']:.4g} | {m['relative_difference_far_wall']:+.2%} |")
        else:
            lines.append(f"| {k} | not measured by this engine | | {fmt_cell(summaries[k].get('pressure_far_wall'), '.4g')} | |")
    if momentum.get("lammps", {}).get("available"):
        lines += ["", "Both engines spread each contact's momentum transfer along the segment between the "
                  "two centres: the reference engine bins each collision's impulse, LAMMPS samples "
                  "compute stress/cartesian every few contact times, scaled to the exact pair virial of "
                  "the same samples (docs/lammps_engine.md)."]
    return lines


def _runs_table(summaries: dict) -> list[str]:
    ref, lmp = summaries["reference"], summaries["lammps"]
    return ["", "## Runs", "",
            "| engine | version | wall time [s] | speed |", "| --- | --- | --- | --- |",
            f"| reference | {ref.get('engine_version')} | {ref.get('wall_time_s', 0):.1f} | "
            f"{ref.get('collisions_per_second', 0):.3g} collisions/s |",
            f"| lammps | {lmp.get('engine_version')} | {lmp.get('wall_time_s', 0):.1f} | "
            f"{lmp.get('atom_steps_per_second', 0):.3g} atom-steps/s, dt = {fmt_cell(lmp.get('timestep'), '.4g')}, "
            f"max overlap {fmt_cell(lmp.get('max_overlap'), '.3g')} d |", "",
            f"Python {platform.python_version()} on {platform.machine()}.", ""]
