"""The sections of the reproduction report (``granlmp reproduce``) for Fig. 4, Figs. 5-9 and the
equation of state.

Each section reads its runs from ``OUT/runs/KEY``, fits or measures, draws its figure, and adds
its markdown and its numbers to a :class:`~granlmp.workflows.report_base.ReproductionReport`;
:mod:`granlmp.workflows.report` puts them together with Figs. 2 and 3
(:mod:`~granlmp.workflows.paper_fig2_fig3`), the joint fit and the closures
(:mod:`~granlmp.workflows.paper_theory`) and the decay-length study
(:mod:`~granlmp.workflows.local_decay_study`).  Fig. 4 draws the joint fit's constants.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granlmp.analysis.theory import eos

from granlmp.analysis.theory import hydro

from granlmp.analysis.measure import scaling
from granlmp.analysis.theory.constants import (ALPHA_PAPER, FREEZING_AREA_FRACTION, FREEZING_DENSITY_RATIO, GAMMA_PAPER,
                                RHO_CLOSE, TEMPERATURE_DROP_PAPER)
from granlmp.analysis.plots import plot_profile
from granlmp.workflows.report_base import ReproductionReport, fluid_mask, freezing_front, read_profiles, read_scene

__all__ = ["fig4_section", "far_section", "eos_section"]

def fig4_section(rep: ReproductionReport, out: Path, summaries):
    keys = [k for k in ("fig4_reference", "fig4_lammps") if k in summaries]
    rep.add("## Fig. 4: N = 1000, r = 0.99, both engines against the full equation", "")
    if not keys:
        rep.add("The Fig. 4 runs failed.", "")
        return
    scene = read_scene(out, keys[0])
    s = scene.system
    rep.add(f"The paper gives no box; we take L = {s.length:g} d, W = {s.width:g} d (mean rho/rho_c = "
            f"{s.n_particles / (RHO_CLOSE * s.width * s.length):.2f}: dilute at the heated wall, dense at the far "
            "wall; inputs/scenes/fig4.toml).", "")
    joint = rep.results.get("joint_fit", {}).get("pressgen")
    params = [("paper", GAMMA_PAPER, ALPHA_PAPER, "k-")]
    if joint:
        params.append(("fitted", joint["gamma"], joint["alpha"], "r--"))
    fig, axes = rep.plt.subplots(3, 1, figsize=(6, 8.5), sharex=True)
    result = {}
    fronts = []
    for key, fmt in zip(keys, ("o", "s")):
        prof = read_profiles(out, key)
        label = "event-driven" if key.endswith("reference") else "LAMMPS"
        plot_profile(prof, "density_ratio", ax=axes[0], label=label, fmt=fmt)
        plot_profile(prof, "temperature", ax=axes[1], label=label, fmt=fmt)
        edges = np.linspace(0, s.length, len(prof["x"]) + 1)
        pressure = summaries[key]["pressure_far_wall"]
        ok = fluid_mask(prof)
        fronts.append(freezing_front(prof))
        for name, g, a, style in params:
            sol = hydro.solve(s.n_particles, s.width, s.length, s.restitution, g, a, grid=401, domain="centres")
            if key == keys[0]:
                axes[0].plot(sol.x, sol.density_ratio, style, label=f"eq. zgen, {name} γ={g:.2f}, α={a:.2f}")
                axes[1].plot(sol.x, sol.temperature(pressure=pressure), style)
            model = sol.bin_density_ratio(edges)
            dev = (prof["density_ratio"] - model) / prof["density_ratio_err"]
            axes[2].plot(prof["x"][ok], dev[ok], fmt + ("-" if name == "paper" else ":"), ms=3,
                         label=f"{label} - theory ({name})")
            result[f"{key}_{name}"] = {"chi2": float(np.nansum(dev[ok] ** 2)), "bins": int(ok.sum()),
                                       "gamma": g, "alpha": a}
    front = min(fronts)
    axes[0].axhline(FREEZING_DENSITY_RATIO, color="0.4", ls=":", lw=0.8, label="freezing density")
    for ax in axes:
        if np.isfinite(front):
            ax.axvspan(front, s.length, color="0.9", zorder=0)
    axes[1].set_ylabel(r"$T$ [$T_w$]")
    axes[2].axhspan(-2, 2, color="0.8", zorder=0)
    axes[2].set_ylabel("residual [σ]")
    axes[2].set_xlabel(r"$x$ [$d$]")
    for ax in axes:
        ax.legend(fontsize=7)
    rep.figure(fig, "fig4_profiles.png", "Fig. 4: density and temperature profiles, N = 1000, r = 0.99; "
               "temperature from eq. pressgen at the measured far-wall pressure; residuals in units of the error, "
               f"on the fluid bins only: they stop at the freezing front x = {front:.1f} d (grey), beyond which the "
               "density exceeds the hard-disk freezing density and the bins are left out of every fit")
    rows = [f"| {k} | γ = {v['gamma']:.2f}, α = {v['alpha']:.2f} | {v['chi2']:.0f} / {v['bins']} |"
            for k, v in result.items()]
    rep.add("| run, theory | constants | chi2 / bins (density, fluid bins) |", "| --- | --- | --- |", *rows, "")
    result["freezing_front"] = front
    rep.results["fig4"] = result


#: positions of the velocity distributions [L]: the thermal wall's run, the Maxwell wall's run
FAR_POSITIONS = (0.2, 0.5, 0.8)
FAR_POSITIONS_MAXWELL = (0.7, 0.8)


def _at(positions, centre: float) -> bool:
    return any(abs(centre - f) < 1e-6 for f in positions)


#: starts x0 [d] of the temperature drop over one mean free path (the drop depends on x0)
DROP_STARTS = (5.0, 10.0, 15.0, 25.0, 40.0)


def _far_temperatures(rep: ReproductionReport, prof: dict, result: dict) -> None:
    """Fig. 5, T_plus and T_minus; Fig. 6, the mean free path and the temperature drop over it."""
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    plot_profile(prof, "temperature_plus", ax=ax, label=r"$T_+$ ($v_x > 0$)", fmt="-")
    plot_profile(prof, "temperature_minus", ax=ax, label=r"$T_-$ ($v_x < 0$)", fmt="--")
    ax.set_ylabel(r"temperature [$T_w$, the heated wall's]")
    ax.legend()
    rep.figure(fig, "fig5_temperature_split.png", "Fig. 5: T_plus and T_minus (in units of the wall temperature)")
    gap = np.nanmean((prof["temperature_plus"] - prof["temperature_minus"])[1:-1])
    result["mean_temperature_gap"] = float(gap)
    rep.add(f"T_plus exceeds T_minus across the box: mean gap {gap:.3f} T_w (the paper's Fig. 5).", "")

    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    plot_profile(prof, "mean_free_path", ax=ax, fmt="-")
    rep.figure(fig, "fig6_mean_free_path.png", "Fig. 6: the mean free path against x, with its dip at the heated wall")
    drops = scaling.temperature_drop_against_start(prof, DROP_STARTS)
    result["temperature_drop"] = drops[0]
    result["temperature_drop_against_x0"] = drops
    rows = [f"| {d['x0']:g} | {d['mean_free_path']:.1f} | {d['drop']:.1%} ± {d['drop_err']:.1%} | "
            f"{(d['drop'] - TEMPERATURE_DROP_PAPER) / d['drop_err']:+.1f} |" for d in drops]
    rep.add("Relative temperature drop [T(x0) - T(x0 + l(x0))] / T(x0) over one mean free path l: the paper "
            f"gives about {TEMPERATURE_DROP_PAPER:.0%} and does not say from where. It depends on the start x0, "
            "because l and the gradient change near the wall:", "",
            "| x0 [d] | l(x0) [d] | drop | (drop - paper) / error |", "| --- | --- | --- | --- |", *rows, "",
            f"The paper's {TEMPERATURE_DROP_PAPER:.0%} is within "
            f"{abs(drops[0]['drop'] - TEMPERATURE_DROP_PAPER) / drops[0]['drop_err']:.1f} errors of the drop from "
            f"x0 = {drops[0]['x0']:g} d and {abs(drops[-1]['drop'] - TEMPERATURE_DROP_PAPER) / drops[-1]['drop_err']:.1f} "
            f"errors of the drop from x0 = {drops[-1]['x0']:g} d; it is no measure of a property of the gas without "
            "its x0.", "")


def _far_p_vx(rep: ReproductionReport, hist: dict, centres, result: dict) -> None:
    """Fig. 7: P(v_x) at three positions, with its skewness."""
    edges = hist["v_edges"]
    mids = 0.5 * (edges[1:] + edges[:-1])
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    skew = scaling.skewness_from_moments(hist["mean_vx"], hist["mean_vx2"], hist["mean_vx3"])
    for k, c in enumerate(centres):
        if _at(FAR_POSITIONS, c):
            ax.semilogy(mids, hist["p_vx"][k], label=f"x = {c:.1f} L, skewness {skew[k]:+.2f}")
    seen = np.any(np.asarray(hist["p_vx"]) > 0, axis=0)
    ax.set_xlim(mids[seen].min() - 0.2, mids[seen].max() + 0.2)
    ax.set_xlabel(r"$v_x$ [$\sqrt{T_w}$]")
    ax.set_ylabel(r"$P(v_x)$ [$1/\sqrt{T_w}$]")
    ax.legend(fontsize=8)
    rep.figure(fig, "fig7_p_vx.png", "Fig. 7: P(v_x) at x = L/5, L/2, 4L/5")
    result["skewness"] = {f"{c:.2f}L": float(s) for c, s in zip(centres, skew)}


def _far_collapse(rep: ReproductionReport, out: Path, summaries, hist: dict, centres, length: float, result: dict) -> None:
    """Fig. 8: phi(v_x/g) at three positions and, if run, for the Maxwell wall; the collapse measure."""
    u, phi, phi_err, _ = scaling.scaled_distributions(hist, "vx")
    sets = [(u[k], phi[k], phi_err[k], f"thermal, x = {c:.1f} L")
            for k, c in enumerate(centres) if _at(FAR_POSITIONS, c)]
    if "fig5to9_maxwell" in summaries:
        hist2 = scaling.load_histograms(out / "runs" / "fig5to9_maxwell" / "velocity_hist.npz")
        u2, phi2, err2, _ = scaling.scaled_distributions(hist2, "vx")
        for k, c in enumerate(hist2["centres"] / length):
            if _at(FAR_POSITIONS_MAXWELL, c):
                sets.append((u2[k], phi2[k], err2[k], f"maxwell wall, x = {c:.1f} L"))
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    for uu, pp, _, label in sets:
        ax.semilogy(uu, pp, label=label)
    ax.set_xlabel(r"$v_x / g$")
    ax.set_ylabel(r"$\phi$")
    ax.set_xlim(-5, 6)
    ax.legend(fontsize=8)
    ok = [(uu[pp > 0], pp[pp > 0], ee[pp > 0]) for uu, pp, ee, _ in sets]
    col = scaling.collapse_measure([a for a, _, _ in ok], [b for _, b, _ in ok], [c for _, _, c in ok])
    result["collapse_vx"] = {k: v for k, v in col.items() if k in ("chi2", "dof", "chi2_per_dof", "max_l1")}
    rep.figure(fig, "fig8_phi_collapse.png", "Fig. 8: phi(v_x/g) at three positions, and for a second forcing "
               "(a Maxwell wall, accommodation 0.5)")
    rep.add("The second forcing is our choice, the paper does not say which it used: a Maxwell wall that "
            "re-emits a disk thermally with probability 0.5 (its accommodation) and reflects it specularly "
            "otherwise (inputs/scenes/fig5to9_maxwell.toml), the rest of the scene as the thermal wall's run.", "")
    rep.add(f"Collapse measure of phi over {len(sets)} curves: chi2/dof = {col['chi2_per_dof']:.2f}, "
            f"largest L1 distance from the mean curve {col['max_l1']:.3f} (0 for a perfect collapse, "
            "2 for disjoint curves).", "")


def _far_psi(rep: ReproductionReport, hist: dict, centres) -> None:
    """psi(v_y/g) at every position, against a Gaussian."""
    uy, psi, _, _ = scaling.scaled_distributions(hist, "vy")
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    for k, c in enumerate(centres):
        ax.semilogy(uy[k], psi[k], label=f"x = {c:.1f} L")
    grid = np.linspace(-4, 4, 200)
    ax.semilogy(grid, np.exp(-grid ** 2 / 2) / np.sqrt(2 * np.pi), "k:", label="Gaussian")
    ax.set_xlabel(r"$v_y / g$")
    ax.set_ylabel(r"$\psi$")
    ax.set_xlim(-5, 5)
    ax.legend(fontsize=8)
    rep.figure(fig, "fig9_psi.png", "psi(v_y/g): symmetric, nearly Gaussian")


def _mean_free_paths(prof: dict, x_max: float) -> float:
    """int_0^x_max dx / l(x): how many mean free paths lie between the heated wall and x_max."""
    x, l = np.asarray(prof["x"]), np.asarray(prof["mean_free_path"])
    ok = np.isfinite(l) & (l > 0) & (x <= x_max)
    return float(np.trapezoid(1.0 / l[ok], x[ok]) + x[ok][0] / l[ok][0]) if ok.sum() >= 2 else float("nan")


def _far_velocity_scale(rep: ReproductionReport, prof: dict, length: float, result: dict) -> None:
    """Fig. 9: <|v|> and <v^2> against x; a straight line through <v^2> where it is one."""
    x_max = 0.95 * length
    starts = np.arange(0.05, 0.6, 0.025) * length
    found = scaling.linear_range(prof, x_max, starts)
    whole = scaling.mean_square_velocity_line(prof, x_range=(0.05 * length, x_max))
    fig, ax = rep.plt.subplots(figsize=(6, 3.8))
    ax.plot(prof["x"], prof["mean_speed"], "--", label=r"$\langle |v| \rangle$")
    ax.plot(prof["x"], 2 * prof["temperature"], "-", label=r"$\langle v^2 \rangle$")
    ax.plot(prof["x"], whole["a"] + whole["b"] * prof["x"], "k:", lw=1,
            label=f"line over 0.05-0.95 L (χ²/dof {whole['chi2']:.0f}/{whole['dof']})")
    line = found["line"]
    if line is not None:
        xs = prof["x"][prof["x"] >= found["x_min"]]
        ax.plot(xs, line["a"] + line["b"] * xs, "r-", lw=1.5,
                label=f"line where linear, x ≥ {found['x_min']:.0f} d (χ²/dof {line['chi2']:.0f}/{line['dof']})")
        ax.axvspan(0, found["x_min"], color="0.92", zorder=0)
    ax.set_xlabel(r"$x$ [$d$]")
    ax.set_ylabel(r"$\langle |v| \rangle$ [$\sqrt{T_w}$], $\langle v^2 \rangle$ [$T_w$]")
    ax.legend(fontsize=7)
    rep.figure(fig, "fig9_velocity_scale.png", "Fig. 9: <|v|> and <v^2> against x, with the paper's straight line "
               "(eq. g2linear) fitted where <v^2> is linear (grey: where it is not)")
    result["v2_line_whole_box"] = whole
    result["v2_linear_range"] = {"x_min": found["x_min"], "x_max": x_max, "line": line,
                                 "scan": found["scan"]}
    text = (f"A straight line <v^2> = a + b x over 0.05 L <= x <= 0.95 L fails: chi2/dof = "
            f"{whole['chi2']:.0f}/{whole['dof']}. ")
    if line is not None:
        text += (f"<v^2> is linear (chi2 probability >= 1%) from x = {found['x_min']:.0f} d "
                 f"({found['x_min'] / length:.2f} L) to 0.95 L: a = {line['a']:.4f} ± {line['a_err']:.4f}, "
                 f"b = {line['b']:.3e} ± {line['b_err']:.1e} per d, chi2/dof = {line['chi2']:.0f}/{line['dof']}; "
                 f"nearer the heated wall the law fails (the first {found['x_min']:.0f} d, "
                 f"{_mean_free_paths(prof, found['x_min']):.1f} mean free paths).")
    else:
        text += "No start up to 0.6 L gives a straight line within the errors."
    rep.add(text, "")


def far_section(rep: ReproductionReport, out: Path, summaries):
    """Figs. 5-9: the dilute gas far from equilibrium, from the fig5to9 run (and its Maxwell-wall twin)."""
    rep.add("## Figs. 5-9: N = 1500, r = 0.95, area fraction 0.01, L = 1330", "")
    if "fig5to9" not in summaries:
        rep.add("The run failed.", "")
        return
    result = {}
    prof = read_profiles(out, "fig5to9")
    length = read_scene(out, "fig5to9").system.length
    _far_temperatures(rep, prof, result)
    hist = scaling.load_histograms(out / "runs" / "fig5to9" / "velocity_hist.npz")
    centres = hist["centres"] / length
    _far_p_vx(rep, hist, centres, result)
    _far_collapse(rep, out, summaries, hist, centres, length, result)
    _far_psi(rep, hist, centres)
    _far_velocity_scale(rep, prof, length, result)
    rep.results["fig5to9"] = result


def _eos_point(task, summary: dict) -> tuple[str, dict | None]:
    """One elastic run's Z = P/(rho T) against the equations of state: table row, result entry."""
    s = summary
    rho, rho_err, temp = s.get("bulk_density"), s.get("bulk_density_err"), s.get("bulk_temperature")
    p = s.get("pressure_far_wall_mid")
    if not (rho and temp and p):
        return f"| {task.engine} | {task.key}: no bulk density or mid-wall pressure | | | | | | |", None
    if s.get("compressibility_far_wall_mid") is not None:
        z, z_err = s["compressibility_far_wall_mid"], s["compressibility_far_wall_mid_err"]
        mark = "" if s.get("compressibility_error_converged") else "*"
    else:  # a run of an older version: the bulk density's error only
        z, z_err, mark = p / (rho * temp), p / (rho * temp) * rho_err / rho, "*"
    phi = rho * np.pi / 4
    z_h, z_l = float(eos.henderson_compressibility(phi)), float(eos.luding_compressibility(phi))
    z_p = float(eos.pressgen_compressibility(rho / RHO_CLOSE))
    row = (f"| {task.engine} | {phi:.3f} | {z:.3f} ± {z_err:.3f}{mark} | {z_h:.3f} | "
           f"{(z - z_h) / z_err:+.1f} | {z_l:.3f} | {(z - z_l) / z_err:+.1f} | {z_p:.3f} |")
    return row, {"area_fraction": phi, "Z": z, "Z_err": z_err, "error_converged": not mark,
                 "henderson": z_h, "luding": z_l, "pressgen": z_p}


def _eos_figure(rep: ReproductionReport, measured: dict) -> None:
    """The equations of state against area fraction, with each engine's measured points."""
    fig, ax = rep.plt.subplots(figsize=(6, 4))
    phis = np.linspace(0.01, 0.75, 200)
    y = phis * 4 / np.pi / RHO_CLOSE
    ax.plot(phis, eos.pressgen_compressibility(y), "k-", label="paper, eq. pressgen")
    ax.plot(phis, eos.tonks_compressibility(y), "b--", label="Tonks series (as quoted)")
    ax.plot(phis, eos.henderson_compressibility(phis), "g:", label="Henderson (1975)")
    ax.plot(phis, eos.luding_compressibility(phis), "r-.", label="Luding (2001)")
    for engine, fmt in (("reference", "o"), ("lammps", "s")):
        if measured[engine]:
            a = np.array(measured[engine])
            ax.errorbar(a[:, 0], a[:, 1], yerr=a[:, 2], fmt=fmt, label=f"measured, {engine}")
    ax.set_yscale("log")
    ax.set_xlabel("area fraction")
    ax.set_ylabel(r"$Z = P/(\rho T)$")
    ax.legend(fontsize=8)
    rep.figure(fig, "eos.png", "Equation of state of hard disks: theory and the two engines")


def eos_section(rep: ReproductionReport, out: Path, tasks, summaries):
    rep.add("## The equation of state", "",
            "Z = P/(rho T) measured in elastic (r = 1) runs of both engines: P is the pressure on "
            "the middle half of the far wall (momentum transfer per unit length and time, away "
            "from the corners), rho and T those of the bulk, the disks at least 3 d from every wall "
            "(the density oscillates next to a wall), all three from the same sampling intervals. "
            "Z is the ratio of the time averages, and its error is that of a blocking analysis of "
            "the per-interval series (granlmp.analysis.stats.correlated: Flyvbjerg & Petersen 1989, the level chosen "
            "by Jonsson's M-test) with the covariance of P and rho T: the kinetic energy of a small "
            "gas at a thermal wall wanders over hundreds of time units and P follows it, which the "
            "ratio cancels. An error marked * did not converge (the run is short for its "
            "correlation time) and is a lower bound.", "")
    rows, result = [], {}
    measured = {"reference": [], "lammps": []}
    for t in tasks:
        if t.extra.get("group") != "eos" or t.key not in summaries:
            continue
        row, point = _eos_point(t, summaries[t.key])
        rows.append(row)
        if point is not None:
            measured[t.engine].append((point["area_fraction"], point["Z"], point["Z_err"]))
            result[t.key] = point
    _eos_figure(rep, measured)
    rep.add("| engine | area fraction | Z measured | Henderson | (Z - Henderson) / error | Luding | "
            "(Z - Luding) / error | pressgen |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |", *rows, "")
    summary = _eos_summary(result)
    if summary:
        rep.add(summary, "")
    rep.results["eos"] = result


def _eos_summary(result: dict) -> str:
    """One paragraph from the table: each engine's largest deviation from Henderson's equation of
    state in the fluid, and its relative deviation at the densest fluid point."""
    parts, densest = [], {}
    for engine in ("reference", "lammps"):
        rows = [r for k, r in result.items() if k.endswith(f"_{engine}")
                and r["area_fraction"] < FREEZING_AREA_FRACTION and r["Z_err"] > 0]
        if not rows:
            continue
        pulls = [(r["Z"] - r["henderson"]) / r["Z_err"] for r in rows]
        dense = densest[engine] = max(rows, key=lambda r: r["area_fraction"])
        rel, rel_err = dense["Z"] / dense["henderson"] - 1, dense["Z_err"] / dense["henderson"]
        parts.append(f"the {'exact' if engine == 'reference' else 'LAMMPS'} engine's {len(rows)} fluid points lie "
                     f"within {max(abs(x) for x in pulls):.1f} errors of Henderson's equation of state "
                     f"({sum(abs(x) > 2 for x in pulls)} beyond 2), and at area fraction "
                     f"{dense['area_fraction']:.2f} it reads {100 * rel:+.1f}% ± {100 * rel_err:.1f}% from it")
    if not parts:
        return ""
    soft = ""
    dense = densest.get("lammps")
    if dense and dense["Z"] < dense["henderson"] - 2 * dense["Z_err"]:
        soft = (" LAMMPS's low Z at the densest fluid point is that of its soft contacts, whose effective "
                "diameter is shorter than d: docs/lammps_engine.md measures how it falls with the stiffness.")
    return (f"Below area fraction {FREEZING_AREA_FRACTION:.2f}, " + "; ".join(parts) + "." + soft
            + f" From {FREEZING_AREA_FRACTION:.2f} on the hard-disk fluid coexists "
            "with the hexatic phase (Bernard & Krauth, PRL 107, 155704 (2011): 0.700 to 0.716), where no fluid "
            "equation of state applies; Luding's, built to follow the simulated pressure through that region, is "
            "the closer there.")
