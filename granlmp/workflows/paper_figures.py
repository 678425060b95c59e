"""The sections of the reproduction report (``granlmp reproduce``), one per figure of the paper.

Each section reads its runs from ``OUT/runs/KEY``, fits or measures, draws its figure, and adds
its markdown and its numbers to a :class:`Report`; :mod:`granlmp.workflows.report` puts them
together.  The sections run in order: the dilute sweep (Fig. 3) takes gamma from the dense one
(Fig. 2), Fig. 4 draws the joint fit's constants.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis import eos, fits, hydro, scaling
from analysis.constants import (ALPHA_DILUTE_PAPER, ALPHA_PAPER, DENSE_PREFACTOR_PAPER,
                                DILUTE_PREFACTOR_PAPER, FREEZING_AREA_FRACTION, FREEZING_DENSITY_RATIO,
                                GAMMA_PAPER, RHO_CLOSE, TEMPERATURE_DROP_PAPER)
from analysis.plots import plot_profile
from granlmp.rundir import RunDir
from granlmp.workflows.markdown import sigma_distance
from granlmp.workflows.rundata import run_profile


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


class Report:
    """Collects markdown lines, figures and results."""

    def __init__(self, out: Path):
        self.out = out
        self.lines: list[str] = []
        self.results: dict = {}
        self.plt = pyplot()

    def add(self, *lines):
        self.lines.extend(lines)

    def figure(self, fig, name: str, caption: str):
        fig.tight_layout()
        fig.savefig(self.out / name, dpi=110)
        self.plt.close(fig)
        self.add(f"![{caption}]({name})", "", f"*{caption}*", "")


def _profiles(out: Path, key: str) -> dict:
    return RunDir(out / "runs" / key).read_profiles()


def _scene(out: Path, key: str):
    return RunDir(out / "runs" / key).read_scene()


#: per sweep: the title, the two fitted forms, the symbol, the paper's prefactor, the method
DECAY = {
    "fig2": {"title": "Fig. 2: the dense decay length xi (rho/rho_c ~ 0.8)", "forms": ("cosh2", "exp"),
             "name": "xi", "paper": DENSE_PREFACTOR_PAPER, "other_form": "exp fit (chi2/dof)",
             "method": "Each run's temperature profile is fitted with the dense-limit solution "
                       "T(L) cosh^2((L - x)/2 xi), the exact solution of the dense limit of eq. zgen "
                       "with dT/dx = 0 at x = L (bins within d/2 of a wall excluded), then "
                       "xi (1 - r^2)^(1/2) = c over the sweep, gamma = 2 c^2. Beside it, the paper's "
                       "pure exponential T(0) exp(-x/xi) (eq. hdtemp) over the whole box, which "
                       "ignores the far wall and the dilute layer at the heated wall."},
    "fig3": {"title": "Fig. 3: the dilute decay length eta (rho/rho_c ~ 0.1)", "forms": ("implicit", "linear"),
             "name": "eta", "paper": DILUTE_PREFACTOR_PAPER, "other_form": "linear fit (chi2/dof)",
             "method": "Each run's z = rho_c/rho is fitted with the paper's implicit dilute solution "
                       "(parameters eta and z_L, the whole box but the wall bins), as the paper did, "
                       "then eta (1 - r^2)^(1/2) = c' over the sweep, and "
                       "alpha = c' (64 / 3 gamma)^(1/2). Beside it, the near-wall line z0 - x/eta "
                       "over x <= L/4."},
}


def _decay_fits(out: Path, keys: list[str], group: str) -> tuple[list[str], dict]:
    """Both forms fitted to each run of a sweep: the table rows, and the successful fits' series
    (restitution, decay length and error, the other form's decay length and error)."""
    dense = group == "fig2"
    rows, series = [], {"r": [], "lam": [], "lam_err": [], "alt": [], "alt_err": []}
    for key in keys:
        scene = _scene(out, key)
        prof = _profiles(out, key)
        L, r = scene.system.length, scene.system.restitution
        try:
            fit, other = [(fits.fit_dense_decay_length(prof, L, form=f) if dense
                           else fits.fit_dilute_decay_length(prof, L, form=f)) for f in DECAY[group]["forms"]]
        except Exception as err:  # a failed single fit is reported, not fatal
            rows.append(f"| {r:g} | fit failed: {err} | | | |")
            continue
        value, err = fit.values["decay_length"], fit.errors["decay_length"]
        for k, v in zip(series, (r, value, err, other.values["decay_length"], other.errors["decay_length"])):
            series[k].append(v)
        rows.append(f"| {r:g} | {value:.3f} ± {err:.3f} | {value * np.sqrt(1 - r * r):.3f} | "
                    f"{fit.reduced_chi2:.2f} | {other.values['decay_length']:.3f} ± "
                    f"{other.errors['decay_length']:.3f} ({other.reduced_chi2:.1f}) |")
    return rows, series


def _decay_prefactor(rep: Report, group: str, series: dict, result: dict) -> None:
    """The prefactor fit over the sweep, and gamma (dense) or alpha (dilute) from it, into ``result``."""
    pre = fits.fit_prefactor(series["r"], series["lam"], series["lam_err"])
    c, c_err = pre.values["prefactor"], pre.errors["prefactor"]
    result.update(prefactor=c, prefactor_err=c_err, prefactor_chi2=pre.chi2, prefactor_dof=pre.dof)
    other_pre = fits.fit_prefactor(series["r"], series["alt"], series["alt_err"])
    result.update(prefactor_other_form=other_pre.values["prefactor"],
                  prefactor_other_form_err=other_pre.errors["prefactor"])
    if group == "fig2":
        gamma, gamma_err = fits.gamma_from_dense_prefactor(c, c_err)
        result.update(gamma=gamma, gamma_err=gamma_err)
        rep.add(f"**c = {c:.3f} ± {c_err:.3f}** (paper {DENSE_PREFACTOR_PAPER:g}, "
                f"{sigma_distance(c, c_err, DENSE_PREFACTOR_PAPER)}); "
                f"**gamma = {gamma:.2f} ± {gamma_err:.2f}** (paper {GAMMA_PAPER:g}, "
                f"{sigma_distance(gamma, gamma_err, GAMMA_PAPER)}); "
                f"chi2/dof of the prefactor fit {pre.chi2:.1f}/{pre.dof}.", "")
        return
    g = rep.results.get("fig2", {}).get("gamma", GAMMA_PAPER)
    g_err = rep.results.get("fig2", {}).get("gamma_err", 0.0)
    alpha, alpha_err = fits.alpha_from_dilute_prefactor(c, g, c_err, g_err)
    alpha_p, alpha_p_err = fits.alpha_from_dilute_prefactor(c, GAMMA_PAPER, c_err, 0.0)
    result.update(alpha=alpha, alpha_err=alpha_err, gamma_used=g,
                  alpha_with_paper_gamma=alpha_p, alpha_with_paper_gamma_err=alpha_p_err)
    rep.add(f"**c' = {c:.3f} ± {c_err:.3f}** (paper {DILUTE_PREFACTOR_PAPER:g}, "
            f"{sigma_distance(c, c_err, DILUTE_PREFACTOR_PAPER)}); "
            f"**alpha = {alpha:.2f} ± {alpha_err:.2f}** with our gamma = {g:.2f} "
            f"(paper {ALPHA_DILUTE_PAPER:g}, {sigma_distance(alpha, alpha_err, ALPHA_DILUTE_PAPER)}); "
            f"alpha = {alpha_p:.2f} ± {alpha_p_err:.2f} with the paper's gamma = {GAMMA_PAPER:g}; "
            f"chi2/dof {pre.chi2:.1f}/{pre.dof}.", "")


def _decay_figure(rep: Report, group: str, series: dict, c: float) -> None:
    """The decay lengths against 1 - r^2, with the fitted and the paper's (1 - r^2)^(-1/2) lines."""
    d = DECAY[group]
    fig, ax = rep.plt.subplots(figsize=(5, 3.6))
    u = 1 - np.asarray(series["r"]) ** 2
    ax.errorbar(u, series["lam"], yerr=series["lam_err"], fmt="D", label="event-driven simulations")
    grid = np.geomspace(u.min() * 0.8, u.max() * 1.2, 50)
    ax.plot(grid, c / np.sqrt(grid), "k-", label=f"fit {c:.3f} (1-r²)^-1/2")
    ax.plot(grid, d["paper"] / np.sqrt(grid), "k--", label=f"paper {d['paper']} (1-r²)^-1/2")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$1 - r^2$")
    ax.set_ylabel(rf"$\{d['name']}$ [$d$]")
    ax.legend(fontsize=8)
    rep.figure(fig, f"{group}_decay_length.png", f"{d['title']}: decay length against 1 - r^2")


def decay_section(rep: Report, out: Path, tasks, summaries, group: str):
    """Fig. 2 (``group`` "fig2", dense) or Fig. 3 ("fig3", dilute): decay lengths over r and their prefactor."""
    d = DECAY[group]
    name = d["name"]
    keys = [t.key for t in tasks if t.extra.get("group") == group and t.key in summaries]
    rows, series = _decay_fits(out, keys, group)
    rep.add(f"## {d['title']}", "", d["method"], "",
            f"| r | {name} [d] | {name} (1-r^2)^(1/2) | chi2/dof | {d['other_form']} |",
            "| --- | --- | --- | --- | --- |", *rows, "")
    result = {"restitution": series["r"], name: series["lam"], f"{name}_err": series["lam_err"],
              f"{name}_other_form": series["alt"]}
    if len(series["r"]) >= 2:
        _decay_prefactor(rep, group, series, result)
        _decay_figure(rep, group, series, result["prefactor"])
    else:
        rep.add("Too few successful runs for the prefactor fit.", "")
    rep.results[group] = result


def _fluid_bins(run):
    """The run with its ordered bins (rho/rho_c >= FREEZING_DENSITY_RATIO) left out of fits.

    Bins denser than the hard-disk freezing density are ordered, their block errors understate
    the scatter of a frozen structure, and the fluid closure does not apply.
    """
    err = np.array(run.density_ratio_err, dtype=float)
    err[~(np.asarray(run.density_ratio) < FREEZING_DENSITY_RATIO)] = np.nan
    run.density_ratio_err = err
    return run


def _joint_fit(runs: dict, subset: list[str], eos_name: str, label: str) -> tuple[str, dict | None]:
    """(gamma, alpha) fitted to the runs ``subset`` with one equation of state: table row, result."""
    try:
        fit = fits.fit_constants([runs[k] for k in subset], eos=eos_name)
    except Exception as err:
        return f"| {label} | {', '.join(subset)} | fit failed: {err} | | |", None
    g, ge = fit.values["gamma"], fit.errors["gamma"]
    a, ae = fit.values["alpha"], fit.errors["alpha"]
    cov = fit.covariance
    corr = float(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])) if np.all(np.isfinite(cov)) else float("nan")
    row = (f"| {label} | {len(subset)} run(s) | {g:.2f} ± {ge:.2f} ({sigma_distance(g, ge, GAMMA_PAPER)} "
           f"from {GAMMA_PAPER:g}) | {a:.2f} ± {ae:.2f} ({sigma_distance(a, ae, ALPHA_PAPER)} from "
           f"{ALPHA_PAPER:g}) | {fit.chi2:.0f} / {fit.dof} |")
    return row, {"gamma": g, "gamma_err": ge, "alpha": a, "alpha_err": ae, "chi2": fit.chi2,
                 "dof": fit.dof, "runs": subset, "correlation": corr}


def joint_fit_section(rep: Report, out: Path, tasks, summaries):
    keys = [t.key for t in tasks if t.extra.get("group") in ("mixed",) and t.key in summaries]
    if "fig4_reference" in summaries:
        keys.insert(0, "fig4_reference")
    rep.add("## The joint fit of (gamma, alpha) to the mixed-density runs", "",
            "Weighted least squares of the full density equation (eq. zgen with bcnorm, bin "
            "averages of the solution) to the density profiles of the mixed-density runs of the "
            f"exact engine ({', '.join(keys)}), bins within d/2 of a wall excluded, and bins above "
            f"the hard-disk freezing density (rho/rho_c >= {FREEZING_DENSITY_RATIO:.3f}, area fraction "
            f"{FREEZING_AREA_FRACTION:.3f}, Bernard & Krauth 2011) excluded: there the disks order, the block errors of a "
            "frozen structure understate its scatter, and the fluid closure does not apply. Errors "
            "from the Jacobian, scaled by sqrt(chi2/dof) when that exceeds 1.", "")
    runs = {k: _fluid_bins(run_profile(out / "runs" / k)) for k in keys}
    result = {"runs": keys}
    rows = []
    # the accurate EOS makes every solve ~100x slower (finite-difference coefficients), so the
    # comparison of equations of state is made on the Fig. 4 run alone, beside pressgen on it
    cases = [("pressgen", "the paper's (eq. pressgen)", keys)]
    if "fig4_reference" in runs:
        cases += [("pressgen", "the paper's (eq. pressgen)", ["fig4_reference"]),
                  ("luding", "Luding's accurate hard-disk EOS", ["fig4_reference"])]
    for eos_name, label, subset in cases:
        row, fitted = _joint_fit(runs, subset, eos_name, label)
        rows.append(row)
        if fitted is not None:
            result[eos_name if subset is keys else f"{eos_name}_fig4_only"] = fitted
    rep.add("| equation of state | runs | gamma | alpha | chi2 / dof |", "| --- | --- | --- | --- | --- |",
            *rows, "",
            f"The paper's values: gamma = {GAMMA_PAPER:g}, alpha = {ALPHA_PAPER:g}. The last two rows fit the Fig. 4 run "
            "alone with the paper's and with an accurate equation of state: the difference is "
            "how much of the equation of state the fitted constants absorb.", "")
    rep.results["joint_fit"] = result


def fig4_section(rep: Report, out: Path, summaries):
    keys = [k for k in ("fig4_reference", "fig4_lammps") if k in summaries]
    rep.add("## Fig. 4: N = 1000, r = 0.99, both engines against the full equation", "")
    if not keys:
        rep.add("The Fig. 4 runs failed.", "")
        return
    scene = _scene(out, keys[0])
    s = scene.system
    joint = rep.results.get("joint_fit", {}).get("pressgen")
    params = [("paper", GAMMA_PAPER, ALPHA_PAPER, "k-")]
    if joint:
        params.append(("fitted", joint["gamma"], joint["alpha"], "r--"))
    fig, axes = rep.plt.subplots(3, 1, figsize=(6, 8.5), sharex=True)
    result = {}
    for key, fmt in zip(keys, ("o", "s")):
        prof = _profiles(out, key)
        label = "event-driven" if key.endswith("reference") else "LAMMPS"
        plot_profile(prof, "density_ratio", ax=axes[0], label=label, fmt=fmt)
        plot_profile(prof, "temperature", ax=axes[1], label=label, fmt=fmt)
        edges = np.linspace(0, s.length, len(prof["x"]) + 1)
        pressure = summaries[key]["pressure_far_wall"]
        for name, g, a, style in params:
            sol = hydro.solve(s.n_particles, s.width, s.length, s.restitution, g, a, grid=401)
            if key == keys[0]:
                axes[0].plot(sol.x, sol.density_ratio, style, label=f"eq. zgen, {name} γ={g:.2f}, α={a:.2f}")
                axes[1].plot(sol.x, sol.temperature(pressure=pressure), style)
            model = sol.bin_density_ratio(edges)
            reach = prof["reachable_fraction"]
            ok = (reach >= 1) & (prof["density_ratio"] < FREEZING_DENSITY_RATIO)
            dev = (prof["density_ratio"] - model) / prof["density_ratio_err"]
            axes[2].plot(prof["x"][ok], dev[ok], fmt + ("-" if name == "paper" else ":"), ms=3,
                         label=f"{label} - theory ({name})")
            result[f"{key}_{name}"] = {"chi2": float(np.nansum(dev[ok] ** 2)), "bins": int(ok.sum()),
                                       "gamma": g, "alpha": a}
    axes[2].axhspan(-2, 2, color="0.9", zorder=0)
    axes[2].set_ylabel("residual [σ]")
    axes[2].set_xlabel(r"$x$ [$d$]")
    for ax in axes:
        ax.legend(fontsize=7)
    rep.figure(fig, "fig4_profiles.png", "Fig. 4: density and temperature profiles, N = 1000, r = 0.99; "
               "temperature from eq. pressgen at the measured far-wall pressure; residuals in units of the error")
    rows = [f"| {k} | γ = {v['gamma']:.2f}, α = {v['alpha']:.2f} | {v['chi2']:.0f} / {v['bins']} |"
            for k, v in result.items()]
    rep.add("| run, theory | constants | chi2 / bins (density, fluid bins) |", "| --- | --- | --- |", *rows, "")
    rep.results["fig4"] = result


#: positions of the velocity distributions [L]: the thermal wall's run, the Maxwell wall's run
FAR_POSITIONS = (0.2, 0.5, 0.8)
FAR_POSITIONS_MAXWELL = (0.7, 0.8)


def _at(positions, centre: float) -> bool:
    return any(abs(centre - f) < 1e-6 for f in positions)


def _far_temperatures(rep: Report, prof: dict, result: dict) -> None:
    """Fig. 5, T_plus and T_minus; Fig. 6, the mean free path and the temperature drop over it."""
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    plot_profile(prof, "temperature_plus", ax=ax, label=r"$T_+$ ($v_x > 0$)", fmt="-")
    plot_profile(prof, "temperature_minus", ax=ax, label=r"$T_-$ ($v_x < 0$)", fmt="--")
    ax.set_ylabel("temperature")
    ax.legend()
    rep.figure(fig, "fig5_temperature_split.png", "Fig. 5: T_plus and T_minus")
    gap = np.nanmean((prof["temperature_plus"] - prof["temperature_minus"])[1:-1])
    result["mean_temperature_gap"] = float(gap)
    rep.add(f"T_plus exceeds T_minus across the box: mean gap {gap:.3f} (the paper's Fig. 5).", "")

    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    plot_profile(prof, "mean_free_path", ax=ax, fmt="-")
    rep.figure(fig, "fig6_mean_free_path.png", "Fig. 6: the mean free path against x, with its dip at the heated wall")
    drop = scaling.temperature_drop_over_mean_free_path(prof)
    result["temperature_drop"] = drop
    rep.add(f"Relative temperature drop over one mean free path next to the heated wall: "
            f"**{drop['drop']:.1%} ± {drop['drop_err']:.1%}** (x0 = {drop['x0']:.1f}, l = "
            f"{drop['mean_free_path']:.1f} d; the paper: about {TEMPERATURE_DROP_PAPER:.0%}).", "")


def _far_p_vx(rep: Report, hist: dict, centres, result: dict) -> None:
    """Fig. 7: P(v_x) at three positions, with its skewness."""
    edges = hist["v_edges"]
    mids = 0.5 * (edges[1:] + edges[:-1])
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    skew = scaling.skewness_from_moments(hist["mean_vx"], hist["mean_vx2"], hist["mean_vx3"])
    for k, c in enumerate(centres):
        if _at(FAR_POSITIONS, c):
            ax.semilogy(mids, hist["p_vx"][k], label=f"x = {c:.1f} L, skewness {skew[k]:+.2f}")
    ax.set_xlabel(r"$v_x$")
    ax.set_ylabel(r"$P(v_x)$")
    ax.legend(fontsize=8)
    rep.figure(fig, "fig7_p_vx.png", "Fig. 7: P(v_x) at x = L/5, L/2, 4L/5")
    result["skewness"] = {f"{c:.2f}L": float(s) for c, s in zip(centres, skew)}


def _far_collapse(rep: Report, out: Path, summaries, hist: dict, centres, length: float, result: dict) -> None:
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
    rep.figure(fig, "fig8_phi_collapse.png", "Fig. 8: phi(v_x/g) at three positions, and for a second forcing")
    rep.add(f"Collapse measure of phi over {len(sets)} curves: chi2/dof = {col['chi2_per_dof']:.2f}, "
            f"largest L1 distance from the mean curve {col['max_l1']:.3f} (0 for a perfect collapse, "
            "2 for disjoint curves).", "")


def _far_psi(rep: Report, hist: dict, centres) -> None:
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


def _far_velocity_scale(rep: Report, prof: dict, length: float, result: dict) -> None:
    """Fig. 9: <|v|> and <v^2> against x, and a straight line through <v^2>."""
    line = scaling.mean_square_velocity_line(prof, x_range=(0.05 * length, 0.95 * length))
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    ax.plot(prof["x"], prof["mean_speed"], "--", label=r"$\langle |v| \rangle$")
    ax.plot(prof["x"], 2 * prof["temperature"], "-", label=r"$\langle v^2 \rangle$")
    ax.plot(prof["x"], line["a"] + line["b"] * prof["x"], "k:", label="straight line fit")
    ax.set_xlabel(r"$x$ [$d$]")
    ax.legend()
    rep.figure(fig, "fig9_velocity_scale.png", "Fig. 9: <|v|> and <v^2> against x")
    result["v2_line"] = line
    rep.add(f"Straight line <v^2> = a + b x over 0.05 L <= x <= 0.95 L: a = {line['a']:.3f} ± "
            f"{line['a_err']:.3f}, b = {line['b']:.2e} ± {line['b_err']:.1e}, chi2/dof = "
            f"{line['chi2']:.0f}/{line['dof']}.", "")


def far_section(rep: Report, out: Path, summaries):
    """Figs. 5-9: the dilute gas far from equilibrium, from the fig5to9 run (and its Maxwell-wall twin)."""
    rep.add("## Figs. 5-9: N = 1500, r = 0.95, area fraction 0.01, L = 1330", "")
    if "fig5to9" not in summaries:
        rep.add("The run failed.", "")
        return
    result = {}
    prof = _profiles(out, "fig5to9")
    length = _scene(out, "fig5to9").system.length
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


def _eos_figure(rep: Report, measured: dict) -> None:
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


def eos_section(rep: Report, out: Path, tasks, summaries):
    rep.add("## The equation of state", "",
            "Z = P/(rho T) measured in elastic (r = 1) runs of both engines: P is the pressure on "
            "the middle half of the far wall (momentum transfer per unit length and time, away "
            "from the corners), rho and T those of the bulk, the disks at least 3 d from every wall "
            "(the density oscillates next to a wall), all three from the same sampling intervals. "
            "Z is the ratio of the time averages, and its error is that of a blocking analysis of "
            "the per-interval series (analysis.blocking: Flyvbjerg & Petersen 1989, the level chosen "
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
