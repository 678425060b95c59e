"""The joint fit of (gamma, alpha) of the paper's closure to the exact engine's mixed-density runs, with
its systematic errors (the extractions of :data:`JOINT_VARIANTS`), on :data:`DOMAIN`, the disk centres'
[d/2, L - d/2] whose density the measured profiles bin, and the same fit on the paper's box for the
closures' side-by-side table (:mod:`granlmp.workflows.paper_closures`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granlmp.analysis.fitting import fits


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


def joint_fit(out: Path, keys, bins, eos: str, domain: str = DOMAIN) -> dict:
    """(gamma, alpha) of eq. zgen + bcnorm fitted to the runs ``keys`` on ``domain`` (cached: Luding's EOS
    takes minutes)."""
    def compute():
        fit = fits.fit_constants(_fit_runs(out, keys, bins), eos=eos, walls=bins[3], domain=domain)
        cov = fit.covariance
        corr = float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])) if np.all(np.isfinite(cov)) else math.nan
        return {"gamma": fit.values["gamma"], "gamma_err": fit.errors["gamma"], "alpha": fit.values["alpha"],
                "alpha_err": fit.errors["alpha"], "chi2": fit.chi2, "dof": fit.dof, "correlation": corr,
                "runs": list(keys)}
    return cached(out, "joint_fit", {"runs": _digests(out, keys), "bins": list(bins), "eos": eos,
                                     "domain": domain}, compute)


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
    if nominal in found:  # the same fit on the paper's [0, L], for the closures' side-by-side table
        bins, eos, _ = JOINT_VARIANTS[nominal]
        try:
            box = joint_fit(out, keys, bins, eos, domain="box")
        except (fits.FitError, HydroError) as err:
            rep.add(f"The same fit on the paper's box [0, L] failed: {err}.", "")
        else:
            result["box"] = box
            rep.add(f"The same fit on the paper's box [0, L] (`--domain box`) gives gamma = {box['gamma']:.3f} ± "
                    f"{box['gamma_err']:.3f}, alpha = {box['alpha']:.3f} ± {box['alpha_err']:.3f}, chi2/dof = "
                    f"{box['chi2']:.0f}/{box['dof']} (on the centres' domain: {found[nominal]['chi2']:.0f}/"
                    f"{found[nominal]['dof']}).", "")
    rep.results["joint_fit"] = result
