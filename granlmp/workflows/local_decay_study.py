"""The decay-length study of the reproduction: the local decay constant c_loc against the local
density, measured in boxes of two lengths at two restitutions and two seeds, beside the
closures' curves (granlmp.analysis.fitting.local_decay).

c_loc = (T (T - T_L))^(1/2) / |T'| (1 - r^2)^(1/2) is the paper's dense prefactor measured in a
window of the profile; if the paper's dense limit held, it would be 1.06 everywhere.  The
windows are about xi_paper wide, laid from the far wall; the bins within
:data:`~granlmp.workflows.report_base.HEATED_WALL_LAYER` of the heated wall (its layering) are
left out of every window.  The windows of all exact-engine runs are merged into rows of
density (:data:`DENSITY_EDGES`) by generalised least squares, and the density where
c_loc = 1.06 is read off the table, with its statistical error and a systematic error over
the declared analysis variants (:data:`STUDY_VARIANTS`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granlmp.analysis.fitting import local_decay
from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.stats import systematics
from granlmp.analysis.theory.constants import (ALPHA_PAPER, DENSE_PREFACTOR_PAPER, FREEZING_DENSITY_RATIO,
                                GAMMA_PAPER)
from granlmp.workflows.paper_closures import measured_inputs
from granlmp.workflows.report_base import (HEATED_WALL_LAYER, ReproductionReport, cached, read_profiles, read_scene,
                                           xi_paper)

#: rows of the table c_loc(rho/rho_c)
DENSITY_EDGES = np.round(np.arange(0.30, 1.001, 0.10), 2)
#: the analysis variants of the study: window width in xi_paper, far-wall estimate of T_L, the
#: heated-wall layer left out [d], and which runs (None: all exact-engine runs)
STUDY_NOMINAL = {"window": 1.0, "far_wall": "cosh2", "layer": HEATED_WALL_LAYER, "runs": None}
STUDY_VARIANTS = {
    "nominal (window xi, T_L from a cosh^2 fit, layer 3 d, all runs)": {},
    "window xi/2": {"window": 0.5},
    "window 1.5 xi": {"window": 1.5},
    "T_L quadratic": {"far_wall": "quadratic"},
    "T_L mean of the last window": {"far_wall": "last-bins"},
    "layer 1.5 d": {"layer": 1.5},
    "layer 6 d": {"layer": 6.0},
    "4 xi boxes only": {"runs": "L4xi"},
    "8 xi boxes only": {"runs": "L8xi"},
    "r = 0.99 only": {"runs": "r0.990"},
    "r = 0.995 only": {"runs": "r0.995"},
}
#: the kinetic closures' contact value in the theory curves: the exact engine's measured one, as in the
#: closures' side-by-side table (granlmp.workflows.paper_closures)
CURVE_CONTACT = "measured"
#: densities of the theory curves
THEORY_DENSITIES = np.round(np.arange(0.30, 0.951, 0.025), 3)


def run_local_constant(out: Path, key: str, window: float = 1.0, far_wall: str = "cosh2",
                       layer: float = HEATED_WALL_LAYER) -> local_decay.LocalDecayConstant:
    """c_loc in windows of ``window`` xi_paper of run ``key``'s temperature profile."""
    prof = read_profiles(out, key)
    s = read_scene(out, key).system
    x = np.asarray(prof["x"], dtype=float)
    mask = fully_reachable(prof["reachable_fraction"]) & (x >= layer)
    return local_decay.local_decay_constant(x, prof["temperature"], prof["temperature_err"], s.restitution,
                                            window * xi_paper(s.restitution), length=s.length,
                                            density_ratio=prof["density_ratio"],
                                            density_ratio_err=prof["density_ratio_err"], mask=mask,
                                            options=local_decay.LocalDecayOptions(far_wall=far_wall))


def local_constants(out: Path, keys: list[str], settings: dict) -> tuple[dict, dict]:
    """c_loc of every run of ``keys`` that ``settings`` selects: key -> LocalDecayConstant, and
    key -> the reason for the runs that give none (too noisy a profile)."""
    local, skipped = {}, {}
    for k in keys:
        if settings["runs"] is None or settings["runs"] in k:
            try:
                local[k] = run_local_constant(out, k, settings["window"], settings["far_wall"], settings["layer"])
            except local_decay.DecayError as err:
                skipped[k] = str(err)
    return local, skipped


def _table(out: Path, keys: list[str], settings: dict) -> tuple[local_decay.DensityTable, dict]:
    local, _ = local_constants(out, keys, settings)
    if not local:
        raise local_decay.DecayError("runs: no run of the variant gives a window")
    return local_decay.c_loc_against_density(list(local.values()), DENSITY_EDGES), local


def _crossing(table: local_decay.DensityTable) -> tuple[float, float]:
    return local_decay.density_where(table, DENSE_PREFACTOR_PAPER)


def study_variants(out: Path, keys: list[str]) -> tuple[systematics.Extraction | None, dict]:
    """The density where c_loc = 1.06 under every variant of :data:`STUDY_VARIANTS`:
    (the extraction, or None if the nominal table does not cross 1.06; every variant's value or
    the reason it has none)."""
    found, notes = {}, {}
    for label, change in STUDY_VARIANTS.items():
        try:
            table, _ = _table(out, keys, dict(STUDY_NOMINAL, **change))
            found[label] = _crossing(table)
        except local_decay.DecayError as err:
            notes[label] = str(err)
    nominal = next(iter(STUDY_VARIANTS))
    if nominal not in found:
        return None, notes
    return systematics.extract(found, nominal=nominal), notes


def theory_curves(out: Path, restitutions, joint: dict | None, quick: bool = False) -> dict:
    """c_loc(rho/rho_c) of the closures on a long solved box (granlmp.analysis.fitting.local_decay.theory_c_loc):
    label -> (densities, c_loc); the paper's closure is the same at every r, the kinetic ones are
    solved at the study's lowest r (docs/hydro.md: Enskog's curve moves by < 1% from r = 0.99 to 0.9);
    cached in the output directory (a solve with Luding's contact value takes minutes; ``quick``
    leaves the kinetic closures out)."""
    cases = [("paper", "paper closure, γ = 2.26, α = 1.15 (paper)", GAMMA_PAPER, ALPHA_PAPER, 0.99)]
    if joint:
        cases.append(("paper", f"paper closure, γ = {joint['gamma']:.2f}, α = {joint['alpha']:.2f} (fitted)",
                      round(joint["gamma"], 4), round(joint["alpha"], 4), 0.99))
    if not quick:
        r = min(restitutions)
        cases.append(("enskog", f"Enskog, r = {r:g}", GAMMA_PAPER, ALPHA_PAPER, r))
        cases.append(("garzo-dufty", f"Garzó-Dufty, r = {r:g}", GAMMA_PAPER, ALPHA_PAPER, r))
    tables = measured_inputs({"contact": CURVE_CONTACT})  # a remade EOS table solves the curves again
    return {label: cached(out, "theory_c_loc", {"closure": closure, "r": r, "gamma": gamma, "alpha": alpha,
                                                 "contact": CURVE_CONTACT, "densities": THEORY_DENSITIES.tolist()}
                          | ({"tables": tables} if tables and closure != "paper" else {}),
                          lambda closure=closure, r=r, gamma=gamma, alpha=alpha: _curve(closure, r, gamma, alpha))
            for closure, label, gamma, alpha, r in cases}


def _curve(closure: str, r: float, gamma: float, alpha: float) -> dict:
    """theory_c_loc at :data:`THEORY_DENSITIES`, or at those inside the solved box's range."""
    try:
        tc = local_decay.theory_c_loc(closure, r, THEORY_DENSITIES, gamma=gamma, alpha=alpha, contact=CURVE_CONTACT)
    except local_decay.DecayError:  # the solved box does not span every density asked for
        try:
            tc = local_decay.theory_c_loc(closure, r, [0.6], gamma=gamma, alpha=alpha, contact=CURVE_CONTACT)
        except local_decay.DecayError:  # a nearly uniform profile (constants far from any run's): no curve
            return {"density_ratio": [], "c_loc": []}
        rho = np.asarray(tc.solution.density_ratio)
        inside = THEORY_DENSITIES[(THEORY_DENSITIES > rho.min()) & (THEORY_DENSITIES < rho.max())]
        if not inside.size:
            return {"density_ratio": [], "c_loc": []}
        tc = local_decay.theory_c_loc(closure, r, inside, gamma=gamma, alpha=alpha, contact=CURVE_CONTACT)
    return {"density_ratio": np.asarray(tc.density_ratio).tolist(), "c_loc": np.asarray(tc.c_loc).tolist()}


def _figure(rep: ReproductionReport, local: dict, lammps: dict, table: local_decay.DensityTable | None, curves: dict,
            crossing) -> None:
    fig, ax = rep.plt.subplots(figsize=(7, 4.6))
    markers = {"r0.990_L4xi": ("o", "C0"), "r0.990_L8xi": ("s", "C0"), "r0.995_L4xi": ("o", "C1"),
               "r0.995_L8xi": ("s", "C1")}
    for key, res in list(local.items()) + list(lammps.items()):
        name = key.split("decay_", 1)[1]
        tag = name.rsplit("_", 1)[0]
        marker, colour = markers.get(tag, ("^", "C2"))
        engine = "LAMMPS" if name.endswith("lammps") else "exact"
        fill = colour if name.endswith(("s1", "lammps")) else "none"
        ax.errorbar(res.density_ratio, res.c_loc, yerr=res.c_loc_err, fmt=marker, color=colour, mfc=fill,
                    ms=5, capsize=2, alpha=0.8,
                    label=f"{engine}: {tag.replace('_L', ', L = ').replace('r0', 'r = 0')}, {name.rsplit('_', 1)[1]}")
    if table is not None:
        ax.errorbar(table.density_ratio, table.c_loc, yerr=table.c_loc_err_scaled, fmt="kD", ms=7, mfc="w",
                    capsize=3, zorder=5, label="exact engine, merged rows")
    styles = ["k-", "k--", "r-", "m-", "r:", "m:"]
    for (label, curve), style in zip(curves.items(), styles):
        ax.plot(curve["density_ratio"], curve["c_loc"], style, lw=1.3, label=label)
    ax.axhline(DENSE_PREFACTOR_PAPER, color="0.5", lw=0.8, ls="-.", label="the paper's 1.06")
    ax.axvspan(FREEZING_DENSITY_RATIO, 1.0, color="0.85", zorder=0, label="above the freezing density")
    if crossing is not None:
        ax.axvline(crossing.value, color="0.4", lw=0.8)
    ax.set_xlim(0.3, 1.0)
    ax.set_ylim(0.6, 2.0)
    ax.set_xlabel(r"local density $\rho/\rho_c$ (window mean)")
    ax.set_ylabel(r"$c_{loc} = (T(T-T_L))^{1/2}(1-r^2)^{1/2}/|T'|$")
    ax.legend(fontsize=6.5, ncol=2, loc="upper right")
    rep.figure(fig, "decay_c_loc.png", "The local decay constant against the local density: every window of every "
               "run of the decay-length study (filled: seed 1 and LAMMPS, open: seed 2; circles 4 xi, squares 8 xi "
               "boxes), the exact engine's merged rows, and the closures' curves on a long solved box (kinetic "
               "closures with the measured contact value); grey: above the hard-disk freezing density")


def decay_study_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    """The decay-length study: the c_loc(rho) table, the figure, the density where c_loc = 1.06."""
    keys = [t.key for t in tasks if t.extra.get("group") == "decay" and t.key in summaries]
    exact = [k for k in keys if not k.endswith("lammps")]
    rep.add("## The decay length as a function of density",
            "",
            "The paper's dense decay length xi = 1.06 d (1 - r^2)^(-1/2) assumes one decay constant for the "
            "whole dense region. The local decay constant c_loc = (T (T - T_L))^(1/2) (1 - r^2)^(1/2) / |T'| "
            "measures it where it is: on the paper's dense-limit profile T_L cosh^2((L - x)/2 xi) it equals "
            "xi (1 - r^2)^(1/2) at every x. It is estimated in windows xi_paper wide laid from the far wall "
            "(a weighted straight line in w = arccosh (T/T_L)^(1/2), whose slope is (1 - r^2)^(1/2)/2c_loc; "
            "T_L from a cosh^2 fit of the last window; errors propagated through everything, T_L included), "
            f"the bins within {HEATED_WALL_LAYER:g} d of the heated wall left out (the wall's layering: a "
            "contact layer at rho/rho_c ~ 1 and a depleted bin behind it). The runs: r = 0.99 and 0.995, "
            "W = 20 d, mean rho/rho_c = 0.8 as in Fig. 2, boxes 4 xi_paper long (the Fig. 2 box) and 8 xi_paper "
            "long (the same local density at another distance from each wall and another T/T_L), two seeds "
            "each on the exact engine, and the r = 0.99, 4 xi box on LAMMPS (scene files "
            "inputs/scenes/decay, each saying why its box is what it is).", "")
    if not exact:
        rep.add("The runs of the study failed.", "")
        return
    local, skipped = local_constants(out, exact, STUDY_NOMINAL)
    lammps, skipped_lammps = local_constants(out, [k for k in keys if k.endswith("lammps")], STUDY_NOMINAL)
    skipped.update(skipped_lammps)
    if skipped:
        rep.add("No window in " + "; ".join(f"{k} ({v})" for k, v in skipped.items()) + ".", "")
    try:
        table = local_decay.c_loc_against_density(list(local.values()), DENSITY_EDGES) if local else None
        crossing, notes = study_variants(out, exact) if local else (None, {})
    except np.linalg.LinAlgError as err:  # windows with a singular covariance (runs far too short)
        rep.add(f"The windows cannot be merged: {err}.", "")
        table, crossing, notes = None, None, {}
    restitutions = sorted({read_scene(out, k).system.restitution for k in exact})
    curves = theory_curves(out, restitutions, rep.results.get("joint_fit", {}).get("pressgen"), rep.quick)
    if rep.quick:
        rep.add("(--quick: the kinetic closures' curves, long solves with the measured contact value, are left out.)", "")
    _figure(rep, local, lammps, table, curves, crossing)
    rep.results["decay_study"] = {"runs": exact, "skipped": skipped}
    if table is None:
        rep.add("No run of the study gives a window.", "")
        return
    theory_at = {label: np.interp(table.density_ratio, c["density_ratio"], c["c_loc"], left=np.nan,
                                  right=np.nan) for label, c in curves.items()}
    head = ["rho/rho_c", "c_loc (exact engine)", "chi2/dof of the windows", "windows",
            *[label.split(" (")[0].replace("paper closure, ", "paper, ") for label in curves]]
    rows = []
    for i in range(len(table.c_loc)):
        frozen = table.density_ratio[i] >= FREEZING_DENSITY_RATIO
        rows.append(f"| {table.density_ratio[i]:.3f}{' (frozen)' if frozen else ''} | {table.c_loc[i]:.3f} ± "
                    f"{table.c_loc_err_scaled[i]:.3f} | {table.chi2[i]:.1f}/{table.dof[i]} | {table.windows[i]} | "
                    + " | ".join(f"{v[i]:.3f}" if np.isfinite(v[i]) else "" for v in theory_at.values()) + " |")
    rep.add("| " + " | ".join(head) + " |", "|" + " --- |" * len(head), *rows, "",
            "Each row merges the windows whose mean density falls in it (generalised least squares; "
            "the error is scaled by the rows' Birge ratio where the windows scatter more than their "
            "errors); \"(frozen)\" marks rows above the hard-disk freezing density "
            f"{FREEZING_DENSITY_RATIO:.3f} rho_c, where the disks are ordered and no fluid closure "
            "applies. The theory columns are the closures' curves at the row's density.", "")
    result = {"edges": DENSITY_EDGES.tolist(), "density_ratio": table.density_ratio.tolist(),
              "density_ratio_err": table.density_ratio_err.tolist(), "c_loc": table.c_loc.tolist(),
              "c_loc_err": table.c_loc_err.tolist(), "c_loc_err_scaled": table.c_loc_err_scaled.tolist(),
              "chi2": table.chi2.tolist(), "dof": table.dof.tolist(), "windows": table.windows.tolist(),
              "above_freezing": (table.density_ratio >= FREEZING_DENSITY_RATIO).tolist(), "runs": exact,
              "theory": {label: {"density_ratio": table.density_ratio.tolist(), "c_loc": v.tolist()}
                         for label, v in theory_at.items()},
              "lammps": {k: {"density_ratio": v.density_ratio.tolist(), "c_loc": v.c_loc.tolist(),
                             "c_loc_err": v.c_loc_err.tolist()} for k, v in lammps.items()}}
    result["by_restitution"] = _by_restitution(rep, out, exact, local, curves, table, theory_at)
    if crossing is not None:
        result["density_at_paper_constant"] = {"value": crossing.value, "stat": crossing.stat,
                                               "syst": crossing.syst, "variants": crossing.variants,
                                               "variants_without_crossing": notes}
        spread = ", ".join(f"{label}: {v:.3f}" for label, v in crossing.variants.items())
        missing = "".join(f" {label}: none (the table does not reach c_loc = {DENSE_PREFACTOR_PAPER:g})."
                          for label in notes)
        rep.add(f"**c_loc = {DENSE_PREFACTOR_PAPER:g}, the paper's dense constant, holds at rho/rho_c = "
                f"{crossing.value:.3f} ± {crossing.stat:.3f} (stat) ± {crossing.syst:.3f} (syst)**; the "
                f"systematic error is half the range over the analysis variants ({spread}).{missing}", "")
    else:
        rep.add(f"The merged table does not cross c_loc = {DENSE_PREFACTOR_PAPER:g}.", "")
    rep.results["decay_study"] = result


def _by_restitution(rep: ReproductionReport, out: Path, exact: list[str], local: dict, curves: dict,
                    table: local_decay.DensityTable, theory_at: dict) -> dict:
    """c_loc merged per restitution (the merge's chi2 shown: c_loc is a function of density alone only if
    the rows of each r agree), the crossing of 1.06 per r, and each closure's pulls on the merged rows."""
    result, lines = {}, []
    by_r: dict = {}
    for k, res in local.items():
        by_r.setdefault(read_scene(out, k).system.restitution, []).append(res)
    for r, windows in sorted(by_r.items()):
        t = local_decay.c_loc_against_density(windows, DENSITY_EDGES)
        try:
            at, at_err = _crossing(t)
        except local_decay.DecayError:
            at, at_err = float("nan"), float("nan")
        result[f"{r:g}"] = {"density_ratio": t.density_ratio.tolist(), "c_loc": t.c_loc.tolist(),
                            "c_loc_err_scaled": t.c_loc_err_scaled.tolist(), "chi2": t.chi2.tolist(),
                            "dof": t.dof.tolist(), "crossing": at, "crossing_err": at_err}
        cells = "; ".join(f"{rho:.3f}: {c:.3f} ± {e:.3f} (chi2/dof {x2:.1f}/{dof})" for rho, c, e, x2, dof in
                          zip(t.density_ratio, t.c_loc, t.c_loc_err_scaled, t.chi2, t.dof))
        lines.append(f"- r = {r:g}: " + cells + (f"; c_loc = {DENSE_PREFACTOR_PAPER:g} at rho/rho_c = {at:.3f} ± "
                                                  f"{at_err:.3f}." if np.isfinite(at) else "; no crossing."))
    rep.add("The same merge for each restitution alone (row: rho/rho_c: c_loc ± error, and the chi2/dof of its "
            "windows):", "", *lines, "")
    fluid = table.density_ratio < FREEZING_DENSITY_RATIO
    for label, v in theory_at.items():
        pull = (v - table.c_loc) / table.c_loc_err_scaled
        ok = fluid & np.isfinite(pull)
        if ok.any():
            result.setdefault("pulls", {})[label] = pull.tolist()
            rep.add(f"- {label}: (theory - measured)/error on the {int(ok.sum())} fluid rows: "
                    + ", ".join(f"{p:+.1f}" for p in pull[ok]) + f" (largest |pull| {np.max(np.abs(pull[ok])):.1f}).")
    rep.add("")
    return result
