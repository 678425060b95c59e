"""Reports: of any run directories (``granlmp report``) and of the reproduction
(``granlmp reproduce``): figures (PNG, matplotlib), ``report.md`` and ``results.json``.

The reproduction's sections, one per figure of the paper, are :mod:`granlmp.workflows.paper_figures`.
"""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np

from analysis.constants import (ALPHA_PAPER, DENSE_PREFACTOR_PAPER, DILUTE_PREFACTOR_PAPER, GAMMA_PAPER,
                                TEMPERATURE_DROP_PAPER)
from analysis.plots import profile_figure
from granlmp.rundir import RunDir, write_json
from granlmp.workflows.markdown import or_not_tracked
from granlmp.workflows.paper_figures import (Report, decay_section, eos_section, far_section, fig4_section,
                                             joint_fit_section, pyplot)


def write_runs_report(rundirs: list[Path], out: Path) -> None:
    """Profiles of each run (one series per run) and a table of their summaries."""
    plt = pyplot()
    out.mkdir(parents=True, exist_ok=True)
    runs, rows = {}, []
    for path in rundirs:
        rd = RunDir(path)
        summary = rd.read_summary()
        label = f"{path.name} ({summary['engine']})"
        runs[label] = rd.read_profiles()
        rows.append(f"| {path} | {summary['engine']} | {summary['status']} | "
                    f"{summary['n_particles']} | {summary['simulated_time']:.4g} | "
                    f"{summary['wall_time_s']:.1f} | {or_not_tracked(summary['collisions_sampled'])} |")
    quantities = ["density_ratio", "temperature", "temperature_plus", "temperature_minus",
                  "mean_speed"]
    if any(np.isfinite(p["mean_free_path"]).any() for p in runs.values()):
        quantities.append("mean_free_path")
    fig = profile_figure(runs, quantities)
    fig.savefig(out / "profiles.png", dpi=110)
    plt.close(fig)
    text = ["# granlmp report", "",
            "| run | engine | status | N | simulated time | wall time [s] | collisions sampled |",
            "| --- | --- | --- | --- | --- | --- | --- |", *rows, "", "![profiles](profiles.png)", ""]
    (out / "report.md").write_text("\n".join(text))


# ----------------------------------------------------------------------------- reproduction
def _difference_dense(f2: dict) -> str | None:
    c, ce = f2["prefactor"], f2["prefactor_err"]
    co, coe = f2["prefactor_other_form"], f2["prefactor_other_form_err"]
    paper = DENSE_PREFACTOR_PAPER
    if not abs(c - paper) > 3 * ce:
        return None
    return (f"- **Dense decay length.** c = {c:.3f} ± {ce:.3f} from the cosh^2 form, "
            f"{co:.3f} ± {coe:.3f} from the paper's pure exponential; the paper's {paper:g} lies "
            f"{'between them' if min(c, co) < paper < max(c, co) else 'outside both'}. The number depends "
            "on the fitted form because a box at mean rho/rho_c = 0.8 is not in the dense limit "
            "everywhere: next to the heated wall rho/rho_c is ~0.3 (see the profiles), where "
            "T is not proportional to z - 1, and the exponential also ignores the far wall. "
            f"The spread of xi (1-r^2)^(1/2) over r (chi2/dof = {f2['prefactor_chi2']:.0f}/"
            f"{f2['prefactor_dof']}) shows the same finite-size bias.")


def _difference_dilute(f3: dict) -> str:
    c, ce = f3["prefactor"], f3["prefactor_err"]
    verdict = "agrees with" if abs(c - DILUTE_PREFACTOR_PAPER) <= 3 * ce else "differs from"
    return (f"- **Dilute decay length.** c' = {c:.3f} ± {ce:.3f} {verdict} the paper's {DILUTE_PREFACTOR_PAPER:g}. "
            f"alpha follows from c' and gamma, so our smaller dense gamma moves alpha to "
            f"{f3.get('alpha', float('nan')):.2f} (with the paper's gamma: "
            f"{f3.get('alpha_with_paper_gamma', float('nan')):.2f}).")


def _difference_joint(joint: dict) -> str:
    return (f"- **Joint fit.** gamma = {joint['gamma']:.2f} ± {joint['gamma_err']:.2f}, alpha = "
            f"{joint['alpha']:.2f} ± {joint['alpha_err']:.2f} (paper {GAMMA_PAPER:g}, {ALPHA_PAPER:g}), correlation "
            f"{joint['correlation']:+.2f}, chi2/dof = {joint['chi2']:.0f}/{joint['dof']}. "
            "The two constants trade against each other along a valley of the chi-square, and no "
            "pair describes all runs within their errors: the heuristic closure (eqs. pressgen, "
            "lgen and its kappa) is not exact, and the fit weights the dense far-wall bins, whose "
            "errors are smallest, most. The paper chose its values by eye from several runs; the "
            "Fig. 4 table above gives the chi-square of both pairs on the same data.")


def _difference_drop(far: dict) -> str:
    return (f"- **Temperature drop over a mean free path at the heated wall.** "
            f"{far['drop']:.1%} ± {far['drop_err']:.1%} against the paper's ~{TEMPERATURE_DROP_PAPER:.0%}. "
            f"The number depends on resolution: our first full bin is centred {far['x0']:.0f} d from the wall "
            f"and the mean free path there is {far['mean_free_path']:.0f} d, so the Knudsen layer within a few d of "
            "the wall, where the re-emitted and the returning disks have not mixed, is averaged over; "
            f"the paper does not say how it measured its {TEMPERATURE_DROP_PAPER:.0%}.")


def _section_differences(rep: Report) -> None:
    """Where the project's numbers and the paper's differ, with what the data say about why."""
    res = rep.results
    f2, f3 = res.get("fig2", {}), res.get("fig3", {})
    joint = res.get("joint_fit", {}).get("pressgen")
    far = res.get("fig5to9", {}).get("temperature_drop")
    lines = [_difference_dense(f2) if "prefactor" in f2 else None,
             _difference_dilute(f3) if "prefactor" in f3 else None,
             _difference_joint(joint) if joint else None,
             _difference_drop(far) if far else None]
    lines = [line for line in lines if line is not None]
    if lines:
        rep.add("## Where the results differ from the paper, and why", "", *lines, "")


def _lammps_version(summaries) -> str:
    versions = {s.get("engine_version") for s in summaries.values() if s.get("engine") == "lammps"}
    return ", ".join(str(v) for v in sorted(versions, key=str)) or "not used"


def _runs_table(tasks, summaries) -> list[str]:
    """One row per run: engine, status, wall time, and the engine's settings."""
    lines = ["| run | engine | status | wall time [s] | settings |", "| --- | --- | --- | --- | --- |"]
    for t in tasks:
        s = summaries.get(t.key)
        if s is None:
            lines.append(f"| {t.key} | {t.engine} | FAILED | | |")
            continue
        if t.engine == "lammps":
            lm = t.scene.lammps
            settings = (f"{lm.normal_model}, k = {lm.stiffness:g}, {lm.steps_per_contact:g} steps/contact, "
                        f"dt = {s.get('timestep', float('nan')):.3g}, LAMMPS {s.get('engine_version')}")
        else:
            settings = f"tc = {t.scene.reference.tc:g}, {s.get('engine_version')}"
        lines.append(f"| {t.key} | {t.engine} | {s['status']} | {s['wall_time_s']:.1f} | {settings} |")
    return lines


def write_reproduction_report(out: Path, tasks, summaries, *, quick: bool, jobs: int,
                              command_wall_time: float) -> None:
    """report.md, results.json and the figures of ``granlmp reproduce``."""
    rep = Report(out)
    run_wall = sum(s.get("wall_time_s") or 0.0 for s in summaries.values())
    rep.add("# The paper reproduced: Grossman, Zhou & Ben-Naim, PRE 55, 4200 (1997)", "",
            f"Made by `granlmp reproduce --out {out}{' --quick' if quick else ''} --jobs {jobs}` on "
            f"{platform.machine()} with 2 cores (Python {platform.python_version()}, numba, LAMMPS "
            f"{_lammps_version(summaries)}); the runs' wall times add up to "
            f"{run_wall / 60:.1f} min, run {jobs} at a time "
            "(see Runs). Which engine produced each curve is said in each figure and table; the "
            "LAMMPS settings are in the Runs table.", "")
    decay_section(rep, out, tasks, summaries, "fig2")
    decay_section(rep, out, tasks, summaries, "fig3")
    joint_fit_section(rep, out, tasks, summaries)
    fig4_section(rep, out, summaries)
    far_section(rep, out, summaries)
    eos_section(rep, out, tasks, summaries)
    _section_differences(rep)
    rep.add("## Runs", "",
            f"The runs' own wall times add up to {run_wall / 60:.1f} min (run {jobs} at a time); "
            f"this invocation of the command took {command_wall_time / 60:.1f} min (finished runs are "
            "reused, so a resumed reproduction takes only what was left).", "",
            *_runs_table(tasks, summaries), "")
    (out / "report.md").write_text("\n".join(rep.lines))
    write_json(out / "results.json", rep.results)
