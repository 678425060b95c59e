"""The closures side by side against the exact engine's density profiles: the paper's closure (the
paper's and the fitted constants), Enskog and Garzó-Dufty (no fitted constant), each on the disk
centres' domain and on the paper's box, with Henderson's and with the measured contact value or EOS,
and the project's prediction (``--closure predicted``) where the solver has it.  Every closure is
compared on the same runs and bins (:func:`granlmp.workflows.report_base.fluid_mask` beyond the
heated-wall layer) with chi2 = sum ((rho_model - rho) / sigma_rho)^2, split by group of runs, by
restitution and by density class.
"""

from __future__ import annotations

import hashlib
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed
from functools import lru_cache
from pathlib import Path

import numpy as np

from granlmp.analysis.theory import coexistence, eos_measured, hydro, transport_measured
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.constants import ALPHA_PAPER, FREEZING_DENSITY_RATIO, GAMMA_PAPER
from granlmp.analysis.theory.wall_layer import wall_layer
from granlmp.rundir import RunDir, scene_digest
from granlmp.workflows.report_base import (HEATED_WALL_LAYER, ReproductionReport, cached, fluid_mask, freezing_front,
                                           is_cached, read_profiles)

#: density classes of the closures' chi2 (rho/rho_c)
DENSITY_CLASSES = (0.0, 0.1, 0.2, 0.35, 0.5, 0.65, FREEZING_DENSITY_RATIO)
#: a closure "describes" a set of bins when its chi2 per bin there is below this
DESCRIBES_CHI2_PER_BIN = 2.0
#: the issue's target for the prediction with no fitted constant: chi2 per bin on the fluid bins of each
#: run at r >= PREDICTED_TARGET_R
PREDICTED_TARGET = 1.5
PREDICTED_TARGET_R = 0.97
#: the project's prediction with no fitted constant (``granlmp solve --closure predicted``,
#: granlmp.analysis.theory.coexistence.PREDICTED): Enskog, the measured contact value, fluid + solid
def _coexistence_spec(conductivity: str) -> dict:
    spec = {"closure": coexistence.PREDICTED["closure"], "gamma": GAMMA_PAPER, "alpha": ALPHA_PAPER,
            "eos": "pressgen", "contact": coexistence.PREDICTED["contact"],
            "domain": coexistence.PREDICTED["domain"], "phases": "coexistence"}
    return spec | ({"conductivity": conductivity} if conductivity != "enskog" else {})


def _coexistence_label(conductivity: str, predicted: bool) -> str:
    k = "measured conductivity" if conductivity == "measured" else "Enskog's conductivity"
    return f"{'predicted: ' if predicted else ''}Enskog, measured chi, {k}, fluid + solid, centres"


PREDICTED_CONDUCTIVITY = coexistence.PREDICTED.get("conductivity", "enskog")
PREDICTED_SPEC = _coexistence_spec(PREDICTED_CONDUCTIVITY)
PREDICTED_LABEL = _coexistence_label(PREDICTED_CONDUCTIVITY, True)
#: the prediction with the other conductivity (Enskog's or the measured), beside it in the table
ALTERNATIVE_CONDUCTIVITY = "enskog" if PREDICTED_CONDUCTIVITY == "measured" else "measured"
ALTERNATIVE_SPEC = _coexistence_spec(ALTERNATIVE_CONDUCTIVITY)
ALTERNATIVE_LABEL = _coexistence_label(ALTERNATIVE_CONDUCTIVITY, False)
#: the closure whose temperature and pressure the wall-layer section predicts
WALL_LAYER_SPEC = PREDICTED_SPEC
#: the bins whose temperature it compares: the first fluid bins beyond the first (which lies inside the
#: kinetic layer, a mean free path or less from the wall)
WALL_LAYER_BINS = (1, 5)
#: the groups of runs, in the order of the tables (the reproduction plan's groups)
GROUPS = (("Fig. 4", "fig4"), ("mixed", "mixed"), ("fluid boxes", "fluid"), ("Fig. 2 sweep", "fig2"),
          ("Fig. 3 sweep", "fig3"))


def closure_cases(joint: dict | None, joint_box: dict | None = None) -> dict:
    """label -> solver options (closure, gamma, alpha, eos, contact, domain): the side-by-side table's rows."""
    def spec(closure, gamma=GAMMA_PAPER, alpha=ALPHA_PAPER, eos="pressgen", contact="henderson", domain="centres",
             conductivity="enskog"):
        out = {"closure": closure, "gamma": gamma, "alpha": alpha, "eos": eos, "contact": contact, "domain": domain}
        return out | ({"conductivity": conductivity} if conductivity != "enskog" else {})  # old cache keys kept

    paper = f"γ = {GAMMA_PAPER:g}, α = {ALPHA_PAPER:g}"
    cases = {f"paper closure, {paper} (paper), box": spec("paper", domain="box"),
             f"paper closure, {paper} (paper), centres": spec("paper")}
    if joint_box:
        g, a = round(joint_box["gamma"], 4), round(joint_box["alpha"], 4)
        cases[f"paper closure, γ = {g:.2f}, α = {a:.2f} (fitted on the box), box"] = spec("paper", g, a, domain="box")
    if joint:
        g, a = round(joint["gamma"], 4), round(joint["alpha"], 4)
        cases[f"paper closure, γ = {g:.2f}, α = {a:.2f} (fitted), centres"] = spec("paper", g, a)
    cases[f"paper closure, {paper} (paper), measured EOS, centres"] = spec("paper", eos="measured")
    for name, closure in (("Enskog", "enskog"), ("Garzó-Dufty", "garzo-dufty")):
        cases[f"{name}, Henderson's chi, box"] = spec(closure, domain="box")
        cases[f"{name}, Henderson's chi, centres"] = spec(closure)
        cases[f"{name}, measured chi, centres"] = spec(closure, contact="measured")
    cases["Enskog, measured chi, measured conductivity, centres"] = spec("enskog", contact="measured",
                                                                        conductivity="measured")
    cases[ALTERNATIVE_LABEL] = ALTERNATIVE_SPEC
    cases[PREDICTED_LABEL] = PREDICTED_SPEC
    return cases


def is_fitted(label: str) -> bool:
    return "fitted" in label


def solve_spec(system, spec: dict):
    """The solution of the density equation in ``system``'s box (N, W, L, r) with the options ``spec``:
    one closure through the box, or (``spec["phases"] == "coexistence"``) fluid + solid with a front."""
    conductivity = spec.get("conductivity", "enskog")
    if spec.get("phases") == "coexistence":
        return coexistence.solve_coexistence(system.n_particles, system.width, system.length, system.restitution,
                                             closure=spec["closure"], contact=spec["contact"], grid=2,
                                             domain=spec["domain"], conductivity=conductivity)
    return hydro.solve(system.n_particles, system.width, system.length, system.restitution, spec["gamma"],
                       spec["alpha"], closure=spec["closure"], eos=spec["eos"], contact=spec["contact"], grid=2,
                       domain=spec["domain"], conductivity=conductivity)


def compute_model(run_dir: str, spec: dict) -> dict:
    """One solve of ``spec`` in the box of the run at ``run_dir``: its bin averages of rho/rho_c
    ("density"), the freezing front (raw, and by the measured profiles' bin rule), and the far-wall
    pressure and the temperature of bins :data:`WALL_LAYER_BINS` with the heated wall's kinetic layer
    (granlmp.analysis.theory.wall_layer, "maxwell") and with T(x_lo) = 1; {"error": the solver's first
    clause} if no solution exists.  A module-level function: the report runs it in worker processes."""
    scene = RunDir(Path(run_dir)).read_scene()
    s = scene.system
    edges = np.linspace(0.0, s.length, scene.measure.bins + 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    try:
        sol = solve_spec(s, spec)
    except HydroError as err:
        return {"error": str(err).split(":", 1)[0]}
    density = sol.bin_density_ratio(edges)
    found = {"density": density.tolist(), "front": float(getattr(sol, "front", math.nan)),
             "front_bins": freezing_front({"x": centres, "density_ratio": density})}
    wall = {}
    for condition in ("maxwell", "none"):
        try:
            layer = wall_layer(sol, 1.0, condition=condition)
        except HydroError as err:
            wall[condition] = {"error": str(err)}
            continue
        wall[condition] = {"pressure": layer.pressure, "temperature_gas": layer.temperature_gas,
                           "temperature": sol.temperature(centres[slice(*WALL_LAYER_BINS)],
                                                          pressure=layer.pressure).tolist()}
    found["wall"] = wall
    return found


@lru_cache(maxsize=None)
def _table_digest(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def measured_inputs(spec: dict) -> dict:
    """The SHA-256 (16 hex digits) of each measured table a solve of ``spec`` reads: a cached solve is
    redone when a table is remade.  The solid branch of a coexistence solve reads the EOS table too."""
    found = {}
    if "measured" in (spec.get("contact"), spec.get("eos")) or spec.get("phases") == "coexistence":
        found["eos_measured"] = _table_digest(str(eos_measured.TABLE))
    if spec.get("conductivity") == "measured":
        found["conductivity_measured"] = _table_digest(str(transport_measured.TABLE))
    return found


def _cache_params(out: Path, key: str, spec: dict) -> dict:
    # "format": 4 -- one solve gives the density, the front and the wall; older entries are solved again
    tables = measured_inputs(spec)
    return {"run": scene_digest(RunDir(out / "runs" / key).read_scene()), **spec, "format": 4,
            "wall_bins": list(WALL_LAYER_BINS)} | ({"tables": tables} if tables else {})


def model_result(out: Path, key: str, spec: dict) -> dict:
    """:func:`compute_model` of run ``key`` (cached in the output directory)."""
    res = cached(out, "model", _cache_params(out, key, spec), lambda: compute_model(str(out / "runs" / key), spec))
    if "error" not in res:  # the cache's JSON keeps no inf or nan (null): no front is inf again
        res = dict(res, front=math.nan if res["front"] is None else res["front"],
                   front_bins=math.inf if res["front_bins"] is None else res["front_bins"])
    return res


def precompute_models(out: Path, pairs, jobs: int) -> None:
    """Solve every (key, spec) of ``pairs`` not yet cached, ``jobs`` at a time in fresh worker processes
    (the measured contact value's solves take up to a minute each), and cache them from this process."""
    todo = [(k, spec) for k, spec in pairs if not is_cached(out, "model", _cache_params(out, k, spec))]
    if not todo:
        return
    if jobs <= 1 or len(todo) == 1:
        for k, spec in todo:
            model_result(out, k, spec)
        return
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(compute_model, str(out / "runs" / k), spec): (k, spec) for k, spec in todo}
        for fut in as_completed(futures):
            k, spec = futures[fut]
            value = fut.result()
            cached(out, "model", _cache_params(out, k, spec), lambda value=value: value)


def _groups(tasks, summaries) -> dict:
    return {label: [t.key for t in tasks if t.extra.get("group") == g and t.key in summaries
                    and not (g == "fig4" and t.engine != "reference")]
            for label, g in GROUPS}


def _chi2_cell(p: np.ndarray) -> str:
    p = p[np.isfinite(p)]
    return f"{np.sum(p ** 2) / p.size:.2f} ({p.size})" if p.size else ""


def closures_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    """chi2 of every closure on the same runs and bins: by group of runs, by r and by density class."""
    groups = _groups(tasks, summaries)
    joint = rep.results.get("joint_fit", {})
    cases = closure_cases(joint.get("pressgen"), joint.get("box"))
    rep.add("## The closures side by side", "",
            "Every closure solved in each run's box (N, W, L, r; eq. bcnorm) and its bin averages compared with the "
            "measured rho/rho_c on the same bins of the same runs: the fluid bins (below the freezing density, "
            "nearer the heated wall than the freezing front, not within d/2 of a wall) beyond the heated wall's "
            f"layer (x >= {HEATED_WALL_LAYER:g} d: no hydrodynamic closure has the wall's layering). chi2 = sum of "
            "the squared pulls; each cell is chi2 per bin (bins in brackets). Closures: the paper's eq. zgen "
            "(eq. pressgen) with the paper's constants and with the joint fit's, and with the engine's measured "
            "equation of state; the Enskog closure (Gass's elastic conductivity, the Maxwellian cooling rate) and "
            "the Garzó-Dufty closure (inelastic Enskog transport, first Sonine approximation, with the mu dn/dx "
            "heat flux), which have no constant fitted to these data, with Henderson's contact value or the one "
            "measured on the exact engine (the equation of state section), and Enskog's with the thermal conductivity "
            "measured on the exact engine by Fourier's law in separate runs (docs/hydro.md, \"Transport measured on "
            "the exact engine\"). Domain: centres = the N disks spread "
            "over the centres' [d/2, L - d/2], the density the profiles bin; box = the paper's [0, L].", "")
    precompute_models(out, [(k, spec) for keys in groups.values() for k in keys for spec in cases.values()],
                      getattr(rep, "jobs", 1))
    pulls = {label: [] for label in cases}
    meta = []  # per run: (group, key, r, rho of the bins)
    failed = []
    for g, keys in groups.items():
        for k in keys:
            found = {label: model_result(out, k, spec) for label, spec in cases.items()}
            models = {label: m.get("density", m) for label, m in found.items()}
            missing = [label for label, m in models.items() if isinstance(m, dict)]
            if missing:  # the same bins for every closure: a run some closure cannot solve is left out
                failed.append(f"{k} ({'; '.join(missing)}: no solution, {models[missing[0]]['error']})")
                continue
            prof = read_profiles(out, k)
            ok = fluid_mask(prof, layer=HEATED_WALL_LAYER) & (np.asarray(prof["density_ratio_err"]) > 0)
            rho, err = np.asarray(prof["density_ratio"])[ok], np.asarray(prof["density_ratio_err"])[ok]
            r = RunDir(out / "runs" / k).read_scene().system.restitution
            meta.append((g, k, r, rho))
            for label, model in models.items():
                pulls[label].append((np.asarray(model, dtype=float)[ok] - rho) / err)
    if not meta:
        rep.add("No run could be compared (every closure must solve a run for it to count).", "")
        return
    labels = list(cases)
    group_names = [g for g in groups if any(m[0] == g for m in meta)]
    rs = sorted({m[2] for m in meta})
    edges = np.array(DENSITY_CLASSES)

    def select(label, pick):
        parts = [p for p, m in zip(pulls[label], meta) if pick(m)]
        return np.concatenate(parts) if parts else np.array([])

    def chi2_per_bin(p):
        p = p[np.isfinite(p)]
        return float(np.sum(p ** 2) / p.size) if p.size else math.nan

    result = {"cases": cases, "runs": [m[1] for m in meta], "no_solution": failed,
              "by_group": {}, "by_restitution": {}, "by_density_class": {}, "all": {}}
    head = ["closure", *[f"{g} ({sum(m[3].size for m in meta if m[0] == g)} bins)" for g in group_names], "all runs"]
    rows = []
    for label in labels:
        cells = [_chi2_cell(select(label, lambda m, g=g: m[0] == g)) for g in group_names]
        allp = select(label, lambda m: True)
        result["by_group"][label] = {g: chi2_per_bin(select(label, lambda m, g=g: m[0] == g)) for g in group_names}
        result["all"][label] = {"chi2": float(np.nansum(allp ** 2)), "bins": int(np.isfinite(allp).sum())}
        rows.append(f"| {label} | " + " | ".join(cells) + f" | {_chi2_cell(allp)} |")
    rep.add("chi2 per bin by group of runs:", "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head), *rows, "")
    rhead = ["closure", *[f"r = {r:g} ({sum(m[3].size for m in meta if m[2] == r)})" for r in rs]]
    rrows = []
    for label in labels:
        per = {f"{r:g}": chi2_per_bin(select(label, lambda m, r=r: m[2] == r)) for r in rs}
        result["by_restitution"][label] = per
        rrows.append(f"| {label} | " + " | ".join(_mark(v) for v in per.values()) + " |")
    rep.add(f"chi2 per bin by restitution, all groups together (✗: {DESCRIBES_CHI2_PER_BIN:g} or more, the closure "
            "does not describe those bins within their errors):", "", "| " + " | ".join(rhead) + " |",
            "|" + " --- |" * len(rhead), *rrows, "")
    all_rho = np.concatenate([m[3] for m in meta])
    which = np.digitize(all_rho, edges) - 1
    chead = ["closure", *[f"{edges[i]:.2f}-{edges[i + 1]:.2f} ({int(np.sum(which == i))})"
                          for i in range(len(edges) - 1)]]
    crows = []
    for label in labels:
        p = select(label, lambda m: True)
        per = [chi2_per_bin(p[which == i]) for i in range(len(edges) - 1)]
        result["by_density_class"][label] = per
        crows.append(f"| {label} | " + " | ".join(_mark(v) for v in per) + " |")
    rep.add("chi2 per bin by local density (rho/rho_c, bins in brackets), all runs together:", "",
            "| " + " | ".join(chead) + " |", "|" + " --- |" * len(chead), *crows, "")
    rep.add(*_conclusions(result, labels, edges), "")
    if failed:
        rep.add("Left out of every closure's chi2, so that all are compared on the same bins: " + "; ".join(failed)
                + ".", "")
    result["density_classes"] = list(DENSITY_CLASSES)
    result["predicted"] = _predicted_runs(rep, out, groups)
    rep.results["closures"] = result


def _predicted_runs(rep: ReproductionReport, out: Path, groups: dict) -> dict:
    """The prediction run by run (every run it solves, whether or not the other closures do): chi2 per fluid
    bin against the target at r >= :data:`PREDICTED_TARGET_R`, and on the Fig. 2 boxes the freezing front."""
    rows, fronts, result = [], [], {}
    for g, keys in groups.items():
        for k in keys:
            res = model_result(out, k, PREDICTED_SPEC)
            r = RunDir(out / "runs" / k).read_scene().system.restitution
            if "error" in res:
                rows.append(f"| {k} | {r:g} | no solution: {res['error']} | | |")
                continue
            prof = read_profiles(out, k)
            ok = fluid_mask(prof, layer=HEATED_WALL_LAYER) & (np.asarray(prof["density_ratio_err"]) > 0)
            rho, err = np.asarray(prof["density_ratio"])[ok], np.asarray(prof["density_ratio_err"])[ok]
            pull = (np.asarray(res["density"], dtype=float)[ok] - rho) / err
            pull = pull[np.isfinite(pull)]
            if not pull.size:
                rows.append(f"| {k} | {r:g} | no fluid bin beyond the heated wall's layer | | |")
                continue
            per = float(np.sum(pull ** 2) / pull.size)
            meets = bool(per <= PREDICTED_TARGET) if r >= PREDICTED_TARGET_R else None
            worst = int(np.argmax(np.abs(pull)))
            where = (f"largest pull {pull[worst]:+.1f} at x = {np.asarray(prof['x'], dtype=float)[ok][worst]:.2f} d, "
                     f"rho/rho_c = {rho[worst]:.3f}")
            result[k] = {"group": g, "restitution": r, "chi2_per_bin": per, "bins": int(pull.size),
                         "meets_target": meets, "front": res["front"], "front_bins": res["front_bins"]}
            rows.append(f"| {k} | {r:g} | {per:.2f} ({pull.size}) | "
                        + ("" if meets is None else ("✓" if meets else "✗")) + f" | {where} |")
            if g == "Fig. 2 sweep":
                measured = freezing_front(prof)
                result[k]["front_measured"] = measured
                fronts.append((k, r, measured, res["front"], res["front_bins"]))
    rep.add(f"### The prediction run by run: {PREDICTED_LABEL}", "",
            "`granlmp solve --closure predicted` (granlmp.analysis.theory.coexistence): Enskog's transport with the "
            "contact value measured on the exact engine"
            + (" and the conductivity measured on it by Fourier's law" if PREDICTED_CONDUCTIVITY == "measured" else "")
            + ", a fluid branch up to the hard-disk freezing density and "
            "a solid branch (the measured solid EOS, Enskog's transport extrapolated) beyond it at one pressure, on "
            "the centres' domain; no constant fitted to any profile. Target: chi2 per fluid bin "
            f"<= {PREDICTED_TARGET:g} at r >= {PREDICTED_TARGET_R:g} (✓/✗).", "",
            "| run | r | chi2 per bin (bins) | target | where it is furthest off |", "| --- | --- | --- | --- | --- |",
            *rows, "")
    judged = [v for v in result.values() if v["meets_target"] is not None]
    if judged:
        rep.add(f"The target holds on {sum(v['meets_target'] for v in judged)} of the {len(judged)} runs at "
                f"r >= {PREDICTED_TARGET_R:g}.", "")
    if fronts:
        rep.add("The freezing front on the Fig. 2 boxes: measured (the first 0.5 d bin 3 d or more from the heated "
                "wall at rho/rho_c >= the freezing density), predicted by the same rule on the model's bin "
                "averages, and the model's own front (where its fluid branch reaches the freezing density):", "",
                "| run | r | measured [d] | predicted, bin rule [d] | predicted front [d] | predicted - measured [d] |",
                "| --- | --- | --- | --- | --- | --- |",
                *[f"| {k} | {r:g} | {m:.2f} | {b:.2f} | {f:.2f} | {b - m:+.2f} |" for k, r, m, f, b in fronts], "")
        off = [abs(b - m) for _, _, m, _, b in fronts if np.isfinite(b) and np.isfinite(m)]
        if off:
            rep.add(f"The predicted front is within {max(off):.2f} d of the measured on every Fig. 2 box "
                    f"(target 2 d: {'met' if max(off) <= 2.0 else 'not met'}).", "")
    return result


def _mark(v: float) -> str:
    return (f"{v:.2f}{'' if v < DESCRIBES_CHI2_PER_BIN else ' ✗'}") if np.isfinite(v) else ""


def _conclusions(result: dict, labels, edges) -> list[str]:
    """Sentences from the computed chi2: the best closure with no fitted constant, the domain's effect and
    the measured contact value's, each as numbers."""
    allc = result["all"]

    def per_bin(label):
        return allc[label]["chi2"] / max(allc[label]["bins"], 1)

    free = [lb for lb in labels if not is_fitted(lb) and not lb.startswith("paper")]
    best = min(free, key=per_bin)
    fitted = [lb for lb in labels if is_fitted(lb)]
    lines = [f"- The best closure with no fitted constant is **{best}**: chi2 per bin {per_bin(best):.2f} over "
             f"{allc[best]['bins']} bins"
             + (f", against {per_bin(fitted[-1]):.2f} for the paper's closure with its constants fitted to these "
                f"runs ({fitted[-1]})" if fitted else "") + "."]
    holds = [f"{edges[i]:.2f}-{edges[i + 1]:.2f}" for i, v in enumerate(result["by_density_class"][best])
             if np.isfinite(v) and v < DESCRIBES_CHI2_PER_BIN]
    lines.append(f"- It describes the profiles within their errors (chi2 per bin < {DESCRIBES_CHI2_PER_BIN:g}) at "
                 f"{', '.join(holds) if holds else 'no density class'} rho/rho_c, and at restitution "
                 + (", ".join(r for r, v in result["by_restitution"][best].items()
                              if np.isfinite(v) and v < DESCRIBES_CHI2_PER_BIN) or "none") + ".")
    for name in ("Enskog", "Garzó-Dufty"):
        box, cen, meas = (f"{name}, Henderson's chi, box", f"{name}, Henderson's chi, centres",
                          f"{name}, measured chi, centres")
        if all(lb in allc for lb in (box, cen, meas)):
            lines.append(f"- {name}: chi2 per bin {per_bin(box):.2f} on the box domain, {per_bin(cen):.2f} on the "
                         f"centres' domain, {per_bin(meas):.2f} with the measured contact value (centres).")
    pairs = (("Enskog, measured chi, centres", "Enskog, measured chi, measured conductivity, centres"),
             (_coexistence_label("enskog", PREDICTED_CONDUCTIVITY == "enskog"),
              _coexistence_label("measured", PREDICTED_CONDUCTIVITY == "measured")))
    for plain, kappa in pairs:
        if plain in allc and kappa in allc:
            lines.append(f"- The conductivity measured by Fourier's law on the exact engine (separate runs, "
                         f"analysis/theory/data/conductivity_measured.csv) in place of Enskog's: chi2 per bin "
                         f"{per_bin(plain):.2f} -> {per_bin(kappa):.2f} ({plain.removeprefix('predicted: ')}).")
    return lines


# ----------------------------------------------------------------------------- the heated wall's layer


def wall_layer_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    """The far-wall pressure and the first fluid bins' temperature, predicted with and without the heated
    wall's kinetic layer, against the exact engine."""
    keys = [k for _, ks in _groups(tasks, summaries).items() for k in ks
            if not k.startswith("fig2")]  # Fig. 2's boxes freeze: their pressure is the crystal's
    rep.add("## The heated wall's kinetic layer", "",
            "The density profile does not depend on the pressure; the pressure, and with it the temperature scale, "
            "is set at the heated wall. With T(x = d/2) = 1 the gas next to the wall is given the wall's "
            "temperature; the exact engine's gas there is colder. The kinetic layer's condition "
            "(granlmp.analysis.theory.wall_layer, \"maxwell\": the wall's exact momentum and energy balances with "
            "the incoming disks' half-range Chapman-Enskog distribution, no fitted constant) gives the pressure "
            f"instead. Closure: {WALL_LAYER_SPEC['closure']}, the {WALL_LAYER_SPEC['contact']} contact value, the "
            f"centres' domain. Temperatures: bins {WALL_LAYER_BINS[0] + 1}-{WALL_LAYER_BINS[1]} from the heated "
            "wall (the first lies inside the layer); deviations in % of the measured value.", "",
            "| run | P far wall, measured | P with the layer (dev.) | P with T(d/2) = 1 (dev.) | T bins, measured | "
            "T with the layer, largest dev. | T with T(d/2) = 1, largest dev. |", "| --- | --- | --- | --- | --- | --- | --- |")
    result = {}
    for k in keys:
        res = model_result(out, k, WALL_LAYER_SPEC)
        pred = res.get("wall", {})
        if "error" in res or any("error" in v for v in pred.values()):
            rep.add(f"| {k} | no solution ({res.get('error') or pred}) | | | | | |")
            continue
        summ = summaries[k]
        p, p_err = summ.get("pressure_far_wall"), summ.get("pressure_far_wall_err")
        prof = read_profiles(out, k)
        t = np.asarray(prof["temperature"], dtype=float)[slice(*WALL_LAYER_BINS)]
        if p is None or not np.all(np.isfinite(t)):
            continue
        dev = {c: {"pressure": pred[c]["pressure"] / p - 1.0,
                   "temperature": float(np.max(np.abs(np.asarray(pred[c]["temperature"]) / t - 1.0)))}
               for c in ("maxwell", "none")}
        result[k] = {"pressure": p, "pressure_err": p_err, "temperature": t.tolist(), "predicted": pred,
                     "deviation": dev}
        rep.add(f"| {k} | {p:.4g} ± {p_err:.2g} | {pred['maxwell']['pressure']:.4g} ({dev['maxwell']['pressure']:+.1%}) "
                f"| {pred['none']['pressure']:.4g} ({dev['none']['pressure']:+.1%}) | "
                + ", ".join(f"{v:.3f}" for v in t)
                + f" | {dev['maxwell']['temperature']:.1%} | {dev['none']['temperature']:.1%} |")
    rep.add("")
    if result:
        worst = {c: max(abs(v["deviation"][c]["pressure"]) for v in result.values()) for c in ("maxwell", "none")}
        rep.add(f"Over these {len(result)} runs the far-wall pressure predicted with the kinetic layer is within "
                f"{worst['maxwell']:.0%} of the measured, against {worst['none']:.0%} with the wall's temperature "
                "given to the gas.", "")
    rep.results["wall_layer"] = {"spec": WALL_LAYER_SPEC, "runs": result}
