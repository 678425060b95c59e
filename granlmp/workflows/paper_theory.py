"""The joint fit of (gamma, alpha) with its systematic errors, and the closures against the exact
engine's density profiles: the paper's closure with the paper's and with the fitted constants,
and the Enskog and Garzó-Dufty closures, which have no fitted constant (granlmp.analysis.theory.enskog,
granlmp.analysis.theory.garzo_dufty).  Every closure is compared on the same runs, the same bins (the fluid bins of
:func:`granlmp.workflows.report_base.fluid_mask`) and with the same chi2,
sum ((rho_model - rho) / sigma_rho)^2 over bin averages.  Every solve is on :data:`DOMAIN`, the disk
centres' [d/2, L - d/2], the domain whose density the measured profiles bin.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granlmp.analysis.fitting import fits

from granlmp.analysis.theory import hydro

from granlmp.analysis.stats import systematics
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.constants import ALPHA_PAPER, FREEZING_AREA_FRACTION, FREEZING_DENSITY_RATIO, GAMMA_PAPER
from granlmp.rundir import RunDir, scene_digest
from granlmp.workflows.report_base import HEATED_WALL_LAYER, ReproductionReport, cached, fluid_mask, read_profiles
from granlmp.workflows.rundata import run_profile

#: the joint fit's extractions: label -> (bins: cut, contiguous, layer, walls; EOS; runs "all" or "fig4")
JOINT_VARIANTS = {
    "fluid bins, walls excluded, eq. pressgen, 4 runs": ((FREEZING_DENSITY_RATIO, True, 0.0, "exclude"), "pressgen", "all"),
    "wall bins corrected for their reachable fraction": ((FREEZING_DENSITY_RATIO, True, 0.0, "correct"), "pressgen", "all"),
    f"heated-wall layer ({HEATED_WALL_LAYER:g} d) left out": ((FREEZING_DENSITY_RATIO, True, HEATED_WALL_LAYER, "exclude"),
                                                             "pressgen", "all"),
    "freezing cut bin by bin (no freezing front)": ((FREEZING_DENSITY_RATIO, False, 0.0, "exclude"), "pressgen", "all"),
    "density cut 0.70 rho_c": ((0.70, True, 0.0, "exclude"), "pressgen", "all"),
    "the Fig. 4 run alone": ((FREEZING_DENSITY_RATIO, True, 0.0, "exclude"), "pressgen", "fig4"),
    # Luding's EOS has no closed-form coefficients: a fit to one run takes minutes, to four ~half an hour
    "Luding's hard-disk EOS, the Fig. 4 run alone": ((FREEZING_DENSITY_RATIO, True, 0.0, "exclude"), "luding", "fig4"),
}
#: the solver's domain in this section (granlmp.analysis.theory.hydro.DOMAINS)
DOMAIN = "centres"
#: the sentence every part of the section that solves the density equation carries
DOMAIN_SENTENCE = ("The density equation is solved on the disk centres' domain [d/2, L - d/2] (`--domain centres`: "
                   "the N disks spread where centres can be, the density the measured profiles bin), not on the "
                   "paper's [0, L] (`--domain box`).")
#: density classes of the closures' chi2 (rho/rho_c)
DENSITY_CLASSES = (0.0, 0.1, 0.2, 0.35, 0.5, 0.65, FREEZING_DENSITY_RATIO)
#: a closure "describes" a density class when its chi2 per bin there is below this
DESCRIBES_CHI2_PER_BIN = 2.0


def _fit_runs(out: Path, keys, bins) -> list[fits.RunProfile]:
    """The runs as RunProfiles with the bins outside the chosen fluid bins given no error (unused)."""
    cut, contiguous, layer, walls = bins
    runs = []
    for k in keys:
        run = run_profile(out / "runs" / k)
        prof = read_profiles(out, k)
        prof_reach = dict(prof, reachable_fraction=np.ones_like(prof["x"])) if walls == "correct" else prof
        ok = fluid_mask(prof_reach, cut=cut, contiguous=contiguous, layer=layer)
        ok &= np.asarray(prof["reachable_fraction"]) > 0
        err = np.array(run.density_ratio_err, dtype=float)
        err[~ok] = np.nan
        run.density_ratio_err = err
        runs.append(run)
    return runs


def _digests(out: Path, keys) -> list[str]:
    return [scene_digest(RunDir(out / "runs" / k).read_scene()) for k in keys]


def joint_fit(out: Path, keys, bins, eos: str) -> dict:
    """(gamma, alpha) of eq. zgen + bcnorm fitted to the runs ``keys`` (cached: Luding's EOS takes minutes)."""
    def compute():
        fit = fits.fit_constants(_fit_runs(out, keys, bins), eos=eos, walls=bins[3], domain=DOMAIN)
        cov = fit.covariance
        corr = float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])) if np.all(np.isfinite(cov)) else math.nan
        return {"gamma": fit.values["gamma"], "gamma_err": fit.errors["gamma"], "alpha": fit.values["alpha"],
                "alpha_err": fit.errors["alpha"], "chi2": fit.chi2, "dof": fit.dof, "correlation": corr,
                "runs": list(keys)}
    return cached(out, "joint_fit", {"runs": _digests(out, keys), "bins": list(bins), "eos": eos,
                                     "domain": DOMAIN}, compute)


def joint_fit_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    keys = [t.key for t in tasks if t.extra.get("group") == "mixed" and t.key in summaries]
    if "fig4_reference" in summaries:
        keys.insert(0, "fig4_reference")
    rep.add("## The joint fit of (gamma, alpha) to the mixed-density runs", "",
            "Weighted least squares of the full density equation (eq. zgen with bcnorm, bin averages of the "
            f"solution) to the density profiles of the exact engine's mixed-density runs ({', '.join(keys)}), "
            "over their fluid bins: not within d/2 of a wall, below the hard-disk freezing density "
            f"(rho/rho_c < {FREEZING_DENSITY_RATIO:.3f}, area fraction {FREEZING_AREA_FRACTION:.3f}, Bernard & "
            "Krauth 2011) and nearer the heated wall than the freezing front (the first bin 3 d or more from "
            "the heated wall that reaches that density). Statistical errors from the Jacobian, scaled by "
            "sqrt(chi2/dof) when that exceeds 1; the systematic error is half the range of the extractions "
            "below: the wall-bin treatment, the density cut, the equation of state, the runs. " + DOMAIN_SENTENCE, "")
    if not keys:
        rep.add("The mixed-density runs failed.", "")
        return
    found, rows = {}, []
    for label, (bins, eos, runs) in JOINT_VARIANTS.items():
        if rep.quick and eos != "pressgen":
            rows.append(f"| {label} | left out by --quick (minutes per fit) | | | |")
            continue
        subset = keys if runs == "all" else [k for k in keys if k == "fig4_reference"]
        if not subset:
            continue
        try:
            f = joint_fit(out, subset, bins, eos)
        except (fits.FitError, HydroError) as err:
            rows.append(f"| {label} | fit failed: {err} | | | |")
            continue
        found[label] = f
        rows.append(f"| {label} | {f['gamma']:.3f} ± {f['gamma_err']:.3f} | {f['alpha']:.3f} ± {f['alpha_err']:.3f} | "
                    f"{f['correlation']:+.2f} | {f['chi2']:.0f} / {f['dof']} |")
    nominal = next(iter(JOINT_VARIANTS))
    result = {"runs": keys, "variants": found, "domain": DOMAIN}
    if nominal in found:
        g = systematics.extract({k: (v["gamma"], v["gamma_err"]) for k, v in found.items()}, nominal=nominal)
        a = systematics.extract({k: (v["alpha"], v["alpha_err"]) for k, v in found.items()}, nominal=nominal)
        head = found[nominal]
        result["pressgen"] = dict(head, gamma_stat=g.stat, gamma_syst=g.syst, alpha_stat=a.stat, alpha_syst=a.syst,
                                  gamma_distance_from_paper=g.distance(GAMMA_PAPER),
                                  alpha_distance_from_paper=a.distance(ALPHA_PAPER))
        rep.add(f"**gamma = {g.value:.2f} ± {g.stat:.2f} (stat) ± {g.syst:.2f} (syst)** (paper {GAMMA_PAPER:g}: "
                f"{abs(g.distance(GAMMA_PAPER)):.1f} total errors away), **alpha = {a.value:.2f} ± {a.stat:.2f} "
                f"(stat) ± {a.syst:.2f} (syst)** (paper {ALPHA_PAPER:g}: {abs(a.distance(ALPHA_PAPER)):.1f} total "
                f"errors away); the two are correlated ({head['correlation']:+.2f}), chi2/dof = "
                f"{head['chi2']:.0f}/{head['dof']}.", "")
    rep.add("| extraction | gamma ± stat | alpha ± stat | correlation | chi2 / dof |",
            "| --- | --- | --- | --- | --- |", *rows, "")
    rep.results["joint_fit"] = result


# ----------------------------------------------------------------------------- closures
def closure_cases(joint: dict | None) -> dict:
    """label -> (closure, gamma, alpha): the paper's closure with the paper's and the fitted constants,
    and the two closures with no fitted constant (Henderson's contact value: the fluid's)."""
    cases = {f"paper closure, γ = {GAMMA_PAPER:g}, α = {ALPHA_PAPER:g} (paper)": ("paper", GAMMA_PAPER, ALPHA_PAPER)}
    if joint:
        cases[f"paper closure, γ = {joint['gamma']:.2f}, α = {joint['alpha']:.2f} (fitted)"] = (
            "paper", round(joint["gamma"], 4), round(joint["alpha"], 4))
    cases["Enskog (no fitted constant)"] = ("enskog", GAMMA_PAPER, ALPHA_PAPER)
    cases["Garzó-Dufty (no fitted constant)"] = ("garzo-dufty", GAMMA_PAPER, ALPHA_PAPER)
    return cases


def model_density(out: Path, key: str, closure: str, gamma: float, alpha: float) -> list[float] | dict:
    """Bin averages of rho/rho_c of the closure's solution in run ``key``'s box (cached), or
    {"error": the solver's field} if no solution exists."""
    scene = RunDir(out / "runs" / key).read_scene()
    s = scene.system

    def compute():
        edges = np.linspace(0.0, s.length, scene.measure.bins + 1)
        try:
            sol = hydro.solve(s.n_particles, s.width, s.length, s.restitution, gamma, alpha, closure=closure,
                              contact="henderson", grid=2, domain=DOMAIN)
        except HydroError as err:
            return {"error": str(err).split(":", 1)[0]}
        return sol.bin_density_ratio(edges).tolist()

    # "format": 2 -- the result is a list or {"error": ...}; entries cached in an older form are solved again
    return cached(out, "model_density", {"run": scene_digest(scene), "closure": closure, "gamma": gamma,
                                         "alpha": alpha, "contact": "henderson", "format": 2, "domain": DOMAIN},
                  compute)


def _layer_shift(rep: ReproductionReport) -> str:
    """How much leaving the heated-wall layer out moves the joint fit's gamma, as a clause ("" if not fitted)."""
    found = rep.results.get("joint_fit", {}).get("variants", {})
    labels = list(JOINT_VARIANTS)
    nominal, layer = labels[0], labels[2]
    if nominal in found and layer in found:
        return f", and leaving it out of the joint fit moves gamma by {found[layer]['gamma'] - found[nominal]['gamma']:+.3f}"
    return ""


def closures_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    """chi2 of every closure on the same runs and bins: by group of runs and by density class."""
    groups = {"Fig. 4": ["fig4_reference"],
              "mixed": [t.key for t in tasks if t.extra.get("group") == "mixed"],
              "Fig. 2 sweep": [t.key for t in tasks if t.extra.get("group") == "fig2"],
              "Fig. 3 sweep": [t.key for t in tasks if t.extra.get("group") == "fig3"]}
    groups = {g: [k for k in ks if k in summaries] for g, ks in groups.items()}
    cases = closure_cases(rep.results.get("joint_fit", {}).get("pressgen"))
    rep.add("## Theory with no fitted constant against the exact engine", "",
            "The Enskog closure (Gass's elastic conductivity, the Maxwellian cooling rate) and the Garzó-Dufty "
            "closure (inelastic Enskog transport, first Sonine approximation, with the mu dn/dx heat flux) have "
            "no constant fitted to these data; both with Henderson's contact value, the fluid's (how it compares "
            "with the engine's own Z: the equation of state section). "
            "Beside them the paper's closure with the paper's constants and with the joint fit's. Every "
            "closure is solved in each run's box (N, W, L, r; eq. bcnorm) and its bin averages compared with "
            "the measured rho/rho_c on the same bins: the fluid bins of the joint fit beyond the heated wall's "
            f"layer (x >= {HEATED_WALL_LAYER:g} d: no hydrodynamic closure has the wall's layering{_layer_shift(rep)}); "
            "chi2 = sum of the squared pulls. " + DOMAIN_SENTENCE, "")
    pulls = {label: {g: [] for g in groups} for label in cases}
    dens = {g: [] for g in groups}
    failed = []
    for g, keys in groups.items():
        for k in keys:
            models = {label: model_density(out, k, *spec) for label, spec in cases.items()}
            missing = [label for label, m in models.items() if isinstance(m, dict)]
            if missing:  # the same bins for every closure: a run some closure cannot solve is left out
                failed.append(f"{k} ({', '.join(lb.split(' (')[0] for lb in missing)}: no solution, "
                              f"{models[missing[0]]['error']})")
                continue
            prof = read_profiles(out, k)
            ok = fluid_mask(prof, layer=HEATED_WALL_LAYER) & (np.asarray(prof["density_ratio_err"]) > 0)
            rho, err = np.asarray(prof["density_ratio"])[ok], np.asarray(prof["density_ratio_err"])[ok]
            dens[g].append(rho)
            for label, model in models.items():
                pulls[label][g].append((np.asarray(model)[ok] - rho) / err)
    head = ["closure", *[f"{g} ({sum(len(d) for d in dens[g])} bins)" for g in groups], "all runs"]
    rows, result = [], {}
    for label in cases:
        cells, res = [], {}
        for g in groups:
            p = np.concatenate(pulls[label][g]) if pulls[label][g] else np.array([])
            chi2 = float(np.nansum(p ** 2))
            res[g] = {"chi2": chi2, "bins": int(np.isfinite(p).sum())}
            cells.append(f"{chi2:.0f}")
        total = sum(v["chi2"] for v in res.values())
        bins = sum(v["bins"] for v in res.values())
        res["all"] = {"chi2": total, "bins": bins}
        rows.append(f"| {label} | " + " | ".join(cells) + f" | {total:.0f} / {bins} |")
        result[label] = res
    rep.add("| " + " | ".join(head) + " |", "|" + " --- |" * len(head), *rows, "")
    # by density class, all runs together
    all_rho = np.concatenate([np.concatenate(dens[g]) for g in groups if dens[g]])
    edges = np.array(DENSITY_CLASSES)
    which = np.digitize(all_rho, edges) - 1
    chead = ["closure", *[f"{edges[i]:.2f}-{edges[i + 1]:.2f} ({int(np.sum(which == i))})"
                          for i in range(len(edges) - 1)]]
    crows, by_class = [], {}
    for label in cases:
        p = np.concatenate([np.concatenate(pulls[label][g]) for g in groups if pulls[label][g]])
        per = []
        for i in range(len(edges) - 1):
            sel = (which == i) & np.isfinite(p)
            per.append(float(np.sum(p[sel] ** 2) / sel.sum()) if sel.any() else math.nan)
        by_class[label] = per
        crows.append(f"| {label} | " + " | ".join(
            f"{v:.1f}{'' if v < DESCRIBES_CHI2_PER_BIN else ' ✗'}" if np.isfinite(v) else "" for v in per) + " |")
    rep.add(f"chi2 per bin by local density (rho/rho_c, bins in brackets), all runs together; ✗: chi2 per bin "
            f"{DESCRIBES_CHI2_PER_BIN:g} or more, the closure does not describe the profile within its errors "
            "there:", "", "| " + " | ".join(chead) + " |", "|" + " --- |" * len(chead), *crows, "")
    labels = list(cases)
    fitted = next((lb for lb in labels if lb.endswith("(fitted)")), None)
    best_free = min((lb for lb in labels if "no fitted constant" in lb), key=lambda lb: result[lb]["all"]["chi2"])
    if fitted:
        better = result[best_free]["all"]["chi2"] < result[fitted]["all"]["chi2"]
        holds = [f"{edges[i]:.2f}-{edges[i + 1]:.2f}" for i, v in enumerate(by_class[best_free])
                 if np.isfinite(v) and v < DESCRIBES_CHI2_PER_BIN]
        rep.add(f"On the same runs and bins, the best closure with no fitted constant ({best_free.split(' (')[0]}, "
                f"chi2 = {result[best_free]['all']['chi2']:.0f}) describes the density profiles "
                f"{'better' if better else 'worse'} than the paper's closure with its constants fitted to these "
                f"runs (chi2 = {result[fitted]['all']['chi2']:.0f}) and "
                f"{'better' if result[best_free]['all']['chi2'] < result[labels[0]]['all']['chi2'] else 'worse'} "
                f"than with the paper's constants (chi2 = {result[labels[0]]['all']['chi2']:.0f}); it holds within "
                f"its errors (chi2 per bin < {DESCRIBES_CHI2_PER_BIN:g}) at "
                f"{', '.join(holds) if holds else 'no density class'} rho/rho_c.", "")
    if failed:
        rep.add("Left out of every closure's chi2, so that all are compared on the same bins: " + "; ".join(failed)
                + ".", "")
    rep.results["closures"] = {"by_group": result, "by_density_class": by_class,
                               "density_classes": list(DENSITY_CLASSES), "contact": "henderson", "domain": DOMAIN,
                               "no_solution": failed}
