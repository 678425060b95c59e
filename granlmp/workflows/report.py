"""Reports: of any run directories (``granlmp report``) and of the reproduction
(``granlmp reproduce``): figures (PNG, matplotlib), ``report.md`` and ``results.json``; and the
figure of one run is :func:`granlmp.runs.write_run_figure`.

The reproduction's sections, one per figure of the paper, are :mod:`granlmp.workflows.paper_figures`.
"""

from __future__ import annotations

import math
import platform
from pathlib import Path

import numpy as np

from granlmp.analysis.theory.constants import (ALPHA_DILUTE_PAPER, ALPHA_PAPER, DENSE_PREFACTOR_PAPER, DILUTE_PREFACTOR_PAPER,
                                GAMMA_PAPER, TEMPERATURE_DROP_PAPER)
from granlmp.analysis.plots import (profile_figure, pyplot, save_figure, style, timeseries_figure,
                                   velocity_histogram_figure)
from granlmp.rundir import PathError, RunDir, write_json, write_text
from granlmp.runs import verify_run
from granlmp.workflows.markdown import or_not_tracked
from granlmp.workflows.local_decay_study import decay_study_section
from granlmp.workflows.paper_fig2_fig3 import fig2_section, fig3_section
from granlmp.workflows.paper_figures import eos_section, far_section, fig4_section
from granlmp.workflows.paper_closures import closures_section, wall_layer_section
from granlmp.workflows.paper_inputs import inputs_section
from granlmp.workflows.paper_theory import joint_fit_section
from granlmp.workflows.report_base import ReproductionReport


def histogram_a2(edges, p, p_err) -> tuple[float, float]:
    """The fourth cumulant of one velocity component from its histogram: a2 = <c^4> / (3 <c^2>^2) - 1,
    c = v - <v> (0 for a Maxwellian), and its error.

    The moments are of the bin centres, over the histogram's range (the overflow beyond it is
    left out), with Sheppard's corrections for the bin width h (mu2 - h^2/12, mu4 - h^2 mu2/2 +
    7 h^4/240); the error propagates each bin's error as independent of the others'.
    (NaN, NaN) for an empty histogram or one whose bins are wider than half its standard deviation.
    """
    edges = np.asarray(edges, float)
    h = float(np.mean(np.diff(edges)))
    v = 0.5 * (edges[1:] + edges[:-1])
    w = np.nan_to_num(np.asarray(p, float)) * np.diff(edges)

    def a2(weights):
        total = weights.sum()
        if total <= 0:
            return math.nan
        q = weights / total
        c = v - (q * v).sum()
        m2, m4 = (q * c ** 2).sum(), (q * c ** 4).sum()
        if h * h > 0.25 * m2:  # bins wider than half a standard deviation: no fourth moment to speak of
            return math.nan
        mu2, mu4 = m2 - h * h / 12.0, m4 - 0.5 * h * h * m2 + 7.0 * h ** 4 / 240.0
        return mu4 / (3.0 * mu2 * mu2) - 1.0

    value = a2(w)
    if not math.isfinite(value):
        return math.nan, math.nan
    err = np.nan_to_num(np.asarray(p_err, float)) * np.diff(edges)
    step = 1e-6 * max(w.sum(), 1e-300)
    grad = np.array([(a2(w + step * (np.arange(w.size) == i)) - value) / step for i in range(w.size)])
    return value, float(np.sqrt(np.sum((grad * err) ** 2)))


def _histogram_a2(hist: dict) -> list[dict]:
    """Per slab {"vx": (a2, err), "vy": (a2, err)} (:func:`histogram_a2`)."""
    return [{q: histogram_a2(hist["v_edges"], hist[f"p_{q}"][k], hist[f"p_{q}_err"][k]) for q in ("vx", "vy")}
            for k in range(len(hist["centres"]))]


def read_histograms(rd: RunDir) -> dict | None:
    """velocity_hist.npz's arrays (plain data, no pickle); None when the run wrote none."""
    if not rd.histograms_file.is_file():
        return None
    try:
        with np.load(rd.histograms_file, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as err:
        raise PathError(f"{rd.histograms_file}: not a velocity-histogram npz ({err})") from None


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def write_runs_report(rundirs: list[Path], out: Path, trust_edited: bool = False) -> None:
    """Profiles of each run (one series per run; T on a log axis where it spans a decade), their
    time series with the sampling windows, the velocity histograms against the Maxwellian with
    a2, and a table of their summaries.  Each run is first checked against its manifest
    (:func:`granlmp.runs.verify_run`) unless ``trust_edited``, which the report then says."""
    pyplot()  # the Agg backend: files only, no display
    out.mkdir(parents=True, exist_ok=True)
    runs, rows, series, histograms = {}, [], {}, {}
    for path in rundirs:
        rd = RunDir(path)
        if not trust_edited:
            verify_run(rd)
        summary = rd.read_summary()
        label = f"{path.name} ({summary['engine']})"
        runs[label] = rd.read_profiles()
        rows.append(f"| {path} | {summary['engine']} | {summary['status']} | "
                    f"{summary['n_particles']} | {summary['simulated_time']:.4g} | "
                    f"{summary['wall_time_s']:.1f} | {or_not_tracked(summary['collisions_sampled'])} |")
        scene = rd.read_scene() if rd.scene_file.is_file() else None
        if scene is not None and rd.timeseries_file.is_file():
            ts = rd.read_timeseries()
            end = min(scene.total_time, float(summary.get("simulated_time") or scene.total_time))
            series[label] = (ts, scene.run.equilibration_time, end)
        hist = read_histograms(rd)
        if hist is not None and len(hist.get("centres", ())):
            histograms[label] = hist
    quantities = ["density_ratio", "temperature", "temperature_plus", "temperature_minus",
                  "mean_speed"]
    if any(np.isfinite(p["mean_free_path"]).any() for p in runs.values()):
        quantities.append("mean_free_path")
    with style():
        save_figure(profile_figure(runs, quantities), out / "profiles.png")
        text = ["# granlmp report", "",
                "| run | engine | status | N | simulated time | wall time [s] | collisions sampled |",
                "| --- | --- | --- | --- | --- | --- | --- |", *rows, "",
                "Every run's outputs were checked against the SHA-256 its manifest.json lists." if not trust_edited
                else "**Not checked against their manifests (`--trust-edited`): an edited run would pass unnoticed.**",
                "", "![profiles](profiles.png)", ""]
        if series:
            save_figure(timeseries_figure(series), out / "timeseries.png")
            text += ["## Time series", "",
                     "The temperature of all disks and the energy balance (injected minus dissipated since t = 0, "
                     "beside the change of the kinetic energy, which it equals when energy is conserved); "
                     "the shaded span is each run's sampling window.", "", "![time series](timeseries.png)", ""]
        if histograms:
            text += _histogram_section(histograms, out)
    write_text(out / "report.md", "\n".join(text))


def _histogram_section(histograms: dict, out: Path) -> list[str]:
    """One figure per run of P(v_x|x), P(v_y|x) against the Maxwellian, and the table of a2."""
    text = ["## Velocity distributions", "",
            "P(v_x) and P(v_y) in each slab against the Maxwellian of the slab's temperature "
            "T = (<v_x^2> + <v_y^2>)/2. a2 is the fourth cumulant of one component, "
            "a2 = <c^4>/(3<c^2>^2) - 1 with c = v - <v> (0 for a Maxwellian), from the histogram "
            "(bin centres with Sheppard's corrections, the overflow beyond the range left out; the "
            "error propagates each bin's block error as independent).", "",
            "| run | slab centre x [d] | T | a2 of v_x | a2 of v_y |", "| --- | --- | --- | --- | --- |"]
    figures = []
    for label, hist in histograms.items():
        a2 = _histogram_a2(hist)
        name = f"velocity_{_slug(label.split(' (')[0])}.png"
        save_figure(velocity_histogram_figure(hist, a2, title=label), out / name)
        figures += [f"![velocity distributions of {label}]({name})", ""]
        for k, c in enumerate(hist["centres"]):
            temp = 0.5 * (float(hist["mean_vx2"][k]) + float(hist["mean_vy2"][k]))
            cells = [f"{v:+.4f} ± {e:.4f}" if math.isfinite(v) else "not measurable (too few or too coarse bins)"
                     for v, e in (a2[k]["vx"], a2[k]["vy"])]
            text.append(f"| {label} | {float(c):.4g} | {temp:.4g} | {cells[0]} | {cells[1]} |")
    return [*text, "", *figures]


# ----------------------------------------------------------------------------- reproduction
def _total(value: dict, name: str) -> float:
    return math.hypot(value[f"{name}_stat"], value[f"{name}_syst"])


def _difference_dense(res: dict) -> str | None:
    f2, study = res.get("fig2", {}), res.get("decay_study", {})
    if "prefactor" not in f2:
        return None
    c, tot = f2["prefactor"], _total(f2, "prefactor")
    text = (f"- **The dense constant is not a constant.** The local decay constant falls with the local density "
            "(the decay-length study): ")
    if study.get("c_loc"):
        rows = zip(study["density_ratio"], study["c_loc"], study["above_freezing"])
        text += ", ".join(f"{cl:.2f} at {rho:.2f}{' (frozen)' if frozen else ''}" for rho, cl, frozen in rows) \
            + " rho/rho_c. "
    at = study.get("density_at_paper_constant")
    if at:
        text += (f"The paper's {DENSE_PREFACTOR_PAPER:g} is its value at rho/rho_c = {at['value']:.2f} ± "
                 f"{at['stat']:.2f} (stat) ± {at['syst']:.2f} (syst). ")
    text += (f"A fit over a box returns the decay constant averaged over the box's fluid densities: c = {c:.3f} ± "
             f"{f2['prefactor_stat']:.3f} ± {f2['prefactor_syst']:.3f} from the Fig. 2 boxes, "
             f"{abs(f2['prefactor_distance_from_paper']):.1f} total errors from the paper's {DENSE_PREFACTOR_PAPER:g}; "
             f"the defensible extractions span {min(v[0] for v in f2['prefactor_variants'].values()):.3f} to "
             f"{max(v[0] for v in f2['prefactor_variants'].values()):.3f}, and gamma = 2 c^2 = {f2['gamma']:.2f} ± "
             f"{f2['gamma_stat']:.2f} ± {f2['gamma_syst']:.2f} ({abs(f2['gamma_distance_from_paper']):.1f} total "
             f"errors from {GAMMA_PAPER:g}). ")
    zgen = f2["paper_equation_prefactor"]["fluid"]
    text += (f"The paper's own eq. zgen with its gamma = {GAMMA_PAPER:g} gives c = {zgen:.3f} by the same fit in the "
             "same boxes")
    if abs(zgen - DENSE_PREFACTOR_PAPER) > _total(f2, "prefactor"):
        text += (f", more than a total error from {DENSE_PREFACTOR_PAPER:g}: the paper's 1.06 and its 2.26 "
                 "(= 2 x 1.06^2) are not the same statement in boxes of this size.")
    else:
        text += "."
    return text


def _difference_dilute(res: dict) -> str | None:
    f3 = res.get("fig3", {})
    if "prefactor" not in f3:
        return None
    c = f3["prefactor"]
    d = f3["prefactor_distance_from_paper"]
    text = (f"- **Dilute decay length.** c' = {c:.3f} ± {f3['prefactor_stat']:.3f} ± {f3['prefactor_syst']:.3f} "
            f"{'agrees with' if abs(d) < 2 else 'differs from'} the paper's {DILUTE_PREFACTOR_PAPER:g} "
            f"({abs(d):.1f} total errors).")
    if "alpha" in f3:
        text += (f" alpha follows from c' and gamma: {f3['alpha']:.2f} ± {f3['alpha_stat']:.2f} ± "
                 f"{f3['alpha_syst']:.2f} with our gamma, {f3['alpha_with_paper_gamma']:.2f} with the paper's "
                 f"(paper {ALPHA_DILUTE_PAPER:g}).")
    return text


def _difference_joint(res: dict) -> str | None:
    joint = res.get("joint_fit", {}).get("pressgen")
    if not joint:
        return None
    text = (f"- **Joint fit.** gamma = {joint['gamma']:.2f} ± {joint['gamma_stat']:.2f} ± {joint['gamma_syst']:.2f}, "
            f"alpha = {joint['alpha']:.2f} ± {joint['alpha_stat']:.2f} ± {joint['alpha_syst']:.2f} (paper "
            f"{GAMMA_PAPER:g}, {ALPHA_PAPER:g}: {abs(joint['gamma_distance_from_paper']):.1f} and "
            f"{abs(joint['alpha_distance_from_paper']):.1f} total errors away), correlation "
            f"{joint['correlation']:+.2f}, chi2/dof = {joint['chi2']:.0f}/{joint['dof']}"
            + (": no pair describes all runs within their errors." if joint["chi2"] > 2 * joint["dof"] else "."))
    study = res.get("decay_study", {})
    for label, curve in study.get("theory", {}).items():
        if label.endswith("(fitted)") and study.get("density_at_paper_constant"):
            at = study["density_at_paper_constant"]["value"]
            c_at = float(np.interp(at, curve["density_ratio"], curve["c_loc"]))
            text += (f" With the fitted constants the closure's c_loc at rho/rho_c = {at:.2f} is {c_at:.2f}, "
                     f"against the measured {DENSE_PREFACTOR_PAPER:g}.")
    return text


def _difference_closures(res: dict) -> str | None:
    cl = res.get("closures", {}).get("all")
    if not cl:
        return None
    parts = [f"{label}: {v['chi2'] / max(v['bins'], 1):.2f}" for label, v in cl.items()]
    bins = next(iter(cl.values()))["bins"]
    return (f"- **Closures.** chi2 per bin on the same {bins} fluid bins (the side-by-side table): "
            + "; ".join(parts) + ".")


def _difference_drop(res: dict) -> str | None:
    drops = res.get("fig5to9", {}).get("temperature_drop_against_x0")
    if not drops:
        return None
    cells = ", ".join(f"{d['drop']:.1%} ± {d['drop_err']:.1%} from x0 = {d['x0']:g} d" for d in drops)
    near = min(drops, key=lambda d: abs(d["drop"] - TEMPERATURE_DROP_PAPER))
    return (f"- **Temperature drop over a mean free path at the heated wall.** {cells}, against the paper's "
            f"~{TEMPERATURE_DROP_PAPER:.0%}, whose x0 the paper does not give; of these starts, x0 = {near['x0']:g} d "
            f"gives the drop nearest the paper's ({(near['drop'] - TEMPERATURE_DROP_PAPER) / near['drop_err']:+.1f} "
            "errors).")


def _difference_v2(res: dict) -> str | None:
    far = res.get("fig5to9", {})
    rng, whole = far.get("v2_linear_range"), far.get("v2_line_whole_box")
    if not rng or not whole:
        return None
    if rng["line"] is None:
        return (f"- **Fig. 9.** <v^2> is not linear anywhere we tried (chi2/dof over 0.05-0.95 L = "
                f"{whole['chi2']:.0f}/{whole['dof']}).")
    return (f"- **Fig. 9.** <v^2> is linear from x = {rng['x_min']:.0f} d on (chi2/dof = {rng['line']['chi2']:.0f}/"
            f"{rng['line']['dof']}); the paper's straight line fails within {rng['x_min']:.0f} d of the heated wall "
            f"(over 0.05-0.95 L: chi2/dof = {whole['chi2']:.0f}/{whole['dof']}).")


def _summary(res: dict) -> list[str]:
    """The headline numbers at the top of the report, each with its statistical and systematic error."""
    rows = []

    def row(name, d, key, paper, digits=3):
        if key in d:
            f = f".{digits}f"
            rows.append(f"| {name} | {d[key]:{f}} ± {d[key + '_stat']:{f}} ± {d[key + '_syst']:{f}} | {paper:g} | "
                        f"{d[key + '_distance_from_paper']:+.1f} |")

    f2, f3 = res.get("fig2", {}), res.get("fig3", {})
    joint = res.get("joint_fit", {}).get("pressgen", {})
    row("c (Fig. 2, dense decay constant)", f2, "prefactor", DENSE_PREFACTOR_PAPER)
    row("gamma = 2 c^2 (Fig. 2)", f2, "gamma", GAMMA_PAPER, 2)
    row("c' (Fig. 3, dilute decay constant)", f3, "prefactor", DILUTE_PREFACTOR_PAPER)
    row("alpha = c' (64/3 gamma)^(1/2) (Figs. 2, 3)", f3, "alpha", ALPHA_DILUTE_PAPER, 2)
    row("gamma (joint fit, mixed runs)", joint, "gamma", GAMMA_PAPER, 2)
    row("alpha (joint fit, mixed runs)", joint, "alpha", ALPHA_PAPER, 2)
    at = res.get("decay_study", {}).get("density_at_paper_constant")
    if at:
        rows.append(f"| rho/rho_c where c_loc = {DENSE_PREFACTOR_PAPER:g} (decay-length study) | {at['value']:.3f} ± "
                    f"{at['stat']:.3f} ± {at['syst']:.3f} | | |")
    if not rows:
        return []
    return ["## The headline numbers", "",
            "Each value ± statistical error ± systematic error, the systematic error half the range over a "
            "declared set of defensible extractions (each section lists them); the distance from the paper in "
            "units of the total error (the two in quadrature).", "",
            "| quantity | value ± stat ± syst | paper | (value - paper) / total error |",
            "| --- | --- | --- | --- |", *rows, ""]


def _section_differences(rep: ReproductionReport) -> None:
    """Where the project's numbers and the paper's differ, with what the data say about why."""
    res = rep.results
    lines = [f(res) for f in (_difference_dense, _difference_dilute, _difference_joint, _difference_closures,
                              _difference_drop, _difference_v2)]
    lines = [line for line in lines if line is not None]
    if lines:
        rep.add("## Where the results differ from the paper, and what the paper's constants mean", "", *lines, "")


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


def _guarded(rep: ReproductionReport, section, *args) -> None:
    """Run one section; an analysis that these runs cannot support (too short, too noisy) is said in
    the report, not fatal to the others."""
    try:
        section(rep, *args)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
        rep.add(f"This section could not be made from these runs: {type(err).__name__}: {err}", "")


def write_reproduction_report(out: Path, tasks, summaries, *, quick: bool, jobs: int,
                              command_wall_time: float) -> None:
    """report.md, results.json and the figures of ``granlmp reproduce`` (every figure drawn in the
    project's style, :func:`granlmp.analysis.plots.style`)."""
    with style():
        _write_reproduction_report(out, tasks, summaries, quick=quick, jobs=jobs, command_wall_time=command_wall_time)


def _write_reproduction_report(out: Path, tasks, summaries, *, quick: bool, jobs: int,
                               command_wall_time: float) -> None:
    rep = ReproductionReport(out, quick=quick)
    rep.jobs = jobs  # the theory's slow solves run this many at a time (granlmp.workflows.paper_closures)
    run_wall = sum(s.get("wall_time_s") or 0.0 for s in summaries.values())
    rep.add("# The paper reproduced: Grossman, Zhou & Ben-Naim, PRE 55, 4200 (1997)", "",
            f"Made by `granlmp reproduce --out {out}{' --quick' if quick else ''} --jobs {jobs}` on "
            f"{platform.machine()} with 2 cores (Python {platform.python_version()}, numba, LAMMPS "
            f"{_lammps_version(summaries)}); the runs' wall times add up to "
            f"{run_wall / 60:.1f} min, run {jobs} at a time "
            "(see Runs). Which engine produced each curve is said in each figure and table; the "
            "LAMMPS settings are in the Runs table.", "")
    header_end = len(rep.lines)
    for section in (fig2_section, fig3_section, joint_fit_section, decay_study_section, closures_section,
                    inputs_section, wall_layer_section):
        _guarded(rep, section, out, tasks, summaries)
    for section in (fig4_section, far_section):
        _guarded(rep, section, out, summaries)
    _guarded(rep, eos_section, out, tasks, summaries)
    _section_differences(rep)
    rep.lines[header_end:header_end] = _summary(rep.results)
    rep.add("## Runs", "",
            f"The runs' own wall times add up to {run_wall / 60:.1f} min (run {jobs} at a time); "
            f"this invocation of the command took {command_wall_time / 60:.1f} min (finished runs are "
            "reused, so a resumed reproduction takes only what was left).", "",
            *_runs_table(tasks, summaries), "")
    write_text(out / "report.md", "\n".join(rep.lines))
    write_json(out / "results.json", rep.results)
