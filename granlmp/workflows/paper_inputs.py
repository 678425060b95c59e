"""The reproduction report's "which input is off": the prediction run by run with one measured input swapped.

For every run at r >= PREDICTED_TARGET_R, the chi2 per fluid bin of ``--closure predicted`` (Enskog's
transport with the contact value and the conductivity measured on the exact engine, fluid + solid), then
with Enskog's conductivity and with Henderson's contact value in their place, beside each input's measured
departure from the theory over the run's fluid densities (the conductivity's from Enskog's, the contact
value's from Henderson's, the cooling rate's from Enskog's Maxwellian one), each from its own table of
separate runs.  Every sentence is computed from those numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granlmp.analysis.theory import cooling_measured, enskog, transport_measured
from granlmp.analysis.theory.eos import AREA_FRACTION_CLOSE
from granlmp.rundir import RunDir
from granlmp.workflows.paper_closures import (ALTERNATIVE_SPEC, PREDICTED_CONDUCTIVITY, PREDICTED_SPEC,
                                              PREDICTED_TARGET, PREDICTED_TARGET_R, _groups, model_result,
                                              precompute_models)
from granlmp.workflows.report_base import HEATED_WALL_LAYER, ReproductionReport, fluid_mask, read_profiles

#: the prediction with Henderson's contact value in place of the measured one (the rest as the prediction)
HENDERSON_SPEC = PREDICTED_SPEC | {"contact": "henderson"}


def swaps() -> dict:
    """name -> solver spec: the prediction and the prediction with one input swapped back to the theory's."""
    kappa = "Enskog's conductivity" if PREDICTED_CONDUCTIVITY == "measured" else "the measured conductivity"
    return {"prediction": PREDICTED_SPEC, kappa: ALTERNATIVE_SPEC, "Henderson's chi": HENDERSON_SPEC}


def _span(values) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return (float(v.min()), float(v.max())) if v.size else (math.nan, math.nan)


def input_departures(density_ratio) -> dict:
    """Each measured input over the theory's at the given rho/rho_c (clipped to its table; (min, max)):
    conductivity / Enskog's (measured chi), chi / Henderson's, cooling rate / Enskog's (Henderson x a2)."""
    phi = np.asarray(density_ratio, dtype=float) * AREA_FRACTION_CLOSE
    lo, hi = transport_measured.range_of_table()
    kappa = transport_measured.ratio_to_enskog(np.clip(phi, lo, hi))
    chi = enskog.contact_value(phi, "measured") / enskog.contact_value(phi, "henderson")
    knots = cooling_measured.read_table().area_fraction
    cooling = cooling_measured.ratio_to_enskog(np.clip(phi, knots[0], knots[-1]))
    return {"conductivity": _span(kappa), "contact": _span(chi), "cooling": _span(cooling)}


def _chi2(res: dict, ok, rho, err) -> float:
    if "error" in res:
        return math.nan
    pull = (np.asarray(res["density"], dtype=float)[ok] - rho) / err
    pull = pull[np.isfinite(pull)]
    return float(np.sum(pull ** 2) / pull.size) if pull.size else math.nan


def _pct(lo_hi) -> str:
    lo, hi = lo_hi
    return f"{100 * (lo - 1):+.1f}% .. {100 * (hi - 1):+.1f}%" if np.isfinite(lo) else ""


def inputs_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    """The prediction with each measured input swapped back, run by run, and the inputs' departures."""
    groups = _groups(tasks, summaries)
    keys = [k for ks in groups.values() for k in ks
            if RunDir(out / "runs" / k).read_scene().system.restitution >= PREDICTED_TARGET_R]
    cases = swaps()
    precompute_models(out, [(k, spec) for k in keys for spec in cases.values()], getattr(rep, "jobs", 1))
    rows, result = [], {}
    for k in keys:
        prof = read_profiles(out, k)
        ok = fluid_mask(prof, layer=HEATED_WALL_LAYER) & (np.asarray(prof["density_ratio_err"]) > 0)
        rho, err = np.asarray(prof["density_ratio"])[ok], np.asarray(prof["density_ratio_err"])[ok]
        if not rho.size:
            continue
        chi2 = {name: _chi2(model_result(out, k, spec), ok, rho, err) for name, spec in cases.items()}
        dep = input_departures(rho)
        r = RunDir(out / "runs" / k).read_scene().system.restitution
        result[k] = {"restitution": r, "density_ratio": _span(rho), "chi2_per_bin": chi2, "departures": dep,
                     "bins": int(rho.size)}
        rows.append(f"| {k} | {r:g} | {rho.min():.2f}-{rho.max():.2f} | "
                    + " | ".join(f"{v:.2f}" if np.isfinite(v) else "no solution" for v in chi2.values())
                    + f" | {_pct(dep['conductivity'])} | {_pct(dep['contact'])} | {_pct(dep['cooling'])} |")
    rep.results["inputs"] = result
    if not result:
        return
    names = list(cases)
    rep.add("## Which input is off", "",
            f"The prediction (`--closure predicted`) on every run at r >= {PREDICTED_TARGET_R:g}, chi2 per fluid bin, "
            f"then with one measured input swapped back to the theory's ({', '.join(names[1:])}); beside them, each "
            "input's measured departure from the theory over the run's fluid densities, each measured in separate "
            "runs: the conductivity by Fourier's law against Enskog's (analysis/theory/data/conductivity_measured.csv), "
            "the contact value from the equation of state against Henderson's (eos_measured.csv), the cooling rate in "
            "homogeneous cooling against Enskog's Maxwellian one (cooling_measured.csv, r = 0.95). Each table is "
            "clipped to its measured range.", "",
            "| run | r | rho/rho_c | " + " | ".join(f"chi2/bin, {n}" for n in names)
            + " | conductivity / Enskog | chi / Henderson | cooling / Enskog |",
            "|" + " --- |" * (6 + len(names)), *rows, "")
    rep.add(*_sentences(result, names), "")


def _sentences(result: dict, names: list[str]) -> list[str]:
    """Computed statements: how often and by how much each swap moves chi2, what stays off the target."""
    lines = []
    pred = {k: v["chi2_per_bin"]["prediction"] for k, v in result.items()}
    for name in names[1:]:
        pairs = [(pred[k], v["chi2_per_bin"][name]) for k, v in result.items()
                 if np.isfinite(pred[k]) and np.isfinite(v["chi2_per_bin"][name])]
        if not pairs:
            continue
        better = sum(p < s for p, s in pairs)
        ratio = float(np.median([s / p for p, s in pairs if p > 0]))
        lines.append(f"- With {name} in place of the measured one, chi2 per bin is higher on {better} of {len(pairs)} "
                     f"runs (median ratio {ratio:.2f}).")
    cool = [x for v in result.values() for x in v["departures"]["cooling"] if np.isfinite(x)]
    if cool:
        lines.append(f"- The cooling rate measured in homogeneous cooling departs from Enskog's by "
                     f"{100 * (min(cool) - 1):+.1f}% to {100 * (max(cool) - 1):+.1f}% over these runs' fluid densities: "
                     "it is not the input off.")
    kap = [x for v in result.values() for x in v["departures"]["conductivity"] if np.isfinite(x)]
    if kap:
        lines.append(f"- The conductivity measured by Fourier's law is {100 * (min(kap) - 1):+.1f}% to "
                     f"{100 * (max(kap) - 1):+.1f}% off Enskog's over the same densities.")
    off = sorted((k for k, v in pred.items() if not (np.isfinite(v) and v <= PREDICTED_TARGET)), key=lambda k: -pred[k])
    if off:
        lines.append(f"- Still off the target (chi2 per bin <= {PREDICTED_TARGET:g}) with every measured input: "
                     + ", ".join(f"{k} ({pred[k]:.1f}, rho/rho_c {result[k]['density_ratio'][0]:.2f}-"
                                 f"{result[k]['density_ratio'][1]:.2f})" for k in off) + ".")
    met = [k for k in pred if k not in off]
    lines.append(f"- The target holds on {len(met)} of {len(pred)} runs" + (f": {', '.join(met)}." if met else "."))
    return lines
