"""Reports: of any run directories (``granlmp report``) and of the reproduction
(``granlmp reproduce``): figures (PNG, matplotlib), ``report.md`` and ``results.json``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granlmp.rundir import RunDir, write_json
from granlmp.workflows.rundata import run_profile


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def fmt_cell(value, spec: str = ".3g") -> str:
    """A number for a report table cell; an empty cell for None, NaN and inf."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return format(value, spec)


def _or_dash(value) -> str:
    """A summary value for a table cell; "not tracked" for null."""
    return "not tracked" if value is None else str(value)


def write_runs_report(rundirs: list[Path], out: Path) -> None:
    """Profiles of each run (one series per run) and a table of their summaries."""
    from analysis.plots import profile_figure
    out.mkdir(parents=True, exist_ok=True)
    runs, rows = {}, []
    for path in rundirs:
        rd = RunDir(path)
        summary = rd.read_summary()
        label = f"{path.name} ({summary['engine']})"
        runs[label] = rd.read_profiles()
        rows.append(f"| {path} | {summary['engine']} | {summary['status']} | "
                    f"{summary['n_particles']} | {summary['simulated_time']:.4g} | "
                    f"{summary['wall_time_s']:.1f} | {_or_dash(summary['collisions_sampled'])} |")
    quantities = ["density_ratio", "temperature", "temperature_plus", "temperature_minus",
                  "mean_speed"]
    if any(np.isfinite(p["mean_free_path"]).any() for p in runs.values()):
        quantities.append("mean_free_path")
    fig = profile_figure(runs, quantities)
    fig.savefig(out / "profiles.png", dpi=110)
    _plt().close(fig)
    text = ["# granlmp report", "",
            "| run | engine | status | N | simulated time | wall time [s] | collisions sampled |",
            "| --- | --- | --- | --- | --- | --- | --- |", *rows, "", "![profiles](profiles.png)", ""]
    (out / "report.md").write_text("\n".join(text))


# ----------------------------------------------------------------------------- reproduction
PAPER = {"dense_prefactor": 1.06, "gamma": 2.26, "dilute_prefactor": 0.542, "alpha_dilute": 1.67,
         "gamma_joint": 2.26, "alpha_joint": 1.15, "temperature_drop": 0.15}


def _sigma(value, err, ref):
    """'n.n sigma' distance of value +- err from ref."""
    if not (err and np.isfinite(err) and err > 0):
        return "no error"
    return f"{abs(value - ref) / err:.1f} σ"


class _Report:
    """Collects markdown lines, figures and results."""

    def __init__(self, out: Path):
        self.out = out
        self.lines: list[str] = []
        self.results: dict = {}
        self.plt = _plt()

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


def _section_decay(rep: _Report, out: Path, tasks, summaries, group: str):
    from analysis import fits
    dense = group == "fig2"
    keys = [t.key for t in tasks if t.extra.get("group") == group and t.key in summaries]
    rows, r_vals, lam, lam_err, alt, alt_err = [], [], [], [], [], []
    for key in keys:
        scene = _scene(out, key)
        prof = _profiles(out, key)
        L, r = scene.system.length, scene.system.restitution
        forms = ("cosh2", "exp") if dense else ("implicit", "linear")
        try:
            fitted = [(fits.fit_dense_decay_length(prof, L, form=f) if dense
                       else fits.fit_dilute_decay_length(prof, L, form=f)) for f in forms]
        except Exception as err:  # a failed single fit is reported, not fatal
            rows.append(f"| {r:g} | fit failed: {err} | | | |")
            continue
        fit, other = fitted
        value, err = fit.values["decay_length"], fit.errors["decay_length"]
        r_vals.append(r)
        lam.append(value)
        lam_err.append(err)
        alt.append(other.values["decay_length"])
        alt_err.append(other.errors["decay_length"])
        rows.append(f"| {r:g} | {value:.3f} ± {err:.3f} | {value * np.sqrt(1 - r * r):.3f} | "
                    f"{fit.reduced_chi2:.2f} | {other.values['decay_length']:.3f} ± "
                    f"{other.errors['decay_length']:.3f} ({other.reduced_chi2:.1f}) |")
    name = "xi" if dense else "eta"
    paper_c = PAPER["dense_prefactor"] if dense else PAPER["dilute_prefactor"]
    title = ("Fig. 2: the dense decay length xi (rho/rho_c ~ 0.8)" if dense else
             "Fig. 3: the dilute decay length eta (rho/rho_c ~ 0.1)")
    rep.add(f"## {title}", "")
    if dense:
        rep.add("Each run's temperature profile is fitted with the dense-limit solution "
                "T(L) cosh^2((L - x)/2 xi), the exact solution of the dense limit of eq. zgen "
                "with dT/dx = 0 at x = L (bins within d/2 of a wall excluded), then "
                "xi (1 - r^2)^(1/2) = c over the sweep, gamma = 2 c^2. Beside it, the paper's "
                "pure exponential T(0) exp(-x/xi) (eq. hdtemp) over the whole box, which "
                "ignores the far wall and the dilute layer at the heated wall.", "")
        alt_name = "exp fit (chi2/dof)"
    else:
        rep.add("Each run's z = rho_c/rho is fitted with the paper's implicit dilute solution "
                "(parameters eta and z_L, the whole box but the wall bins), as the paper did, "
                "then eta (1 - r^2)^(1/2) = c' over the sweep, and "
                "alpha = c' (64 / 3 gamma)^(1/2). Beside it, the near-wall line z0 - x/eta "
                "over x <= L/4.", "")
        alt_name = "linear fit (chi2/dof)"
    rep.add(f"| r | {name} [d] | {name} (1-r^2)^(1/2) | chi2/dof | {alt_name} |",
            "| --- | --- | --- | --- | --- |", *rows, "")
    result = {"restitution": r_vals, name: lam, f"{name}_err": lam_err, f"{name}_other_form": alt}
    if len(r_vals) >= 2:
        pre = fits.fit_prefactor(r_vals, lam, lam_err)
        c, c_err = pre.values["prefactor"], pre.errors["prefactor"]
        result.update(prefactor=c, prefactor_err=c_err, prefactor_chi2=pre.chi2, prefactor_dof=pre.dof)
        other_pre = fits.fit_prefactor(r_vals, alt, alt_err)
        result.update(prefactor_other_form=other_pre.values["prefactor"],
                      prefactor_other_form_err=other_pre.errors["prefactor"])
        if dense:
            gamma, gamma_err = fits.gamma_from_dense_prefactor(c, c_err)
            result.update(gamma=gamma, gamma_err=gamma_err)
            rep.add(f"**c = {c:.3f} ± {c_err:.3f}** (paper 1.06, {_sigma(c, c_err, 1.06)}); "
                    f"**gamma = {gamma:.2f} ± {gamma_err:.2f}** (paper 2.26, {_sigma(gamma, gamma_err, 2.26)}); "
                    f"chi2/dof of the prefactor fit {pre.chi2:.1f}/{pre.dof}.", "")
        else:
            g = rep.results.get("fig2", {}).get("gamma", PAPER["gamma"])
            g_err = rep.results.get("fig2", {}).get("gamma_err", 0.0)
            alpha, alpha_err = fits.alpha_from_dilute_prefactor(c, g, c_err, g_err)
            alpha_p, alpha_p_err = fits.alpha_from_dilute_prefactor(c, PAPER["gamma"], c_err, 0.0)
            result.update(alpha=alpha, alpha_err=alpha_err, gamma_used=g,
                          alpha_with_paper_gamma=alpha_p, alpha_with_paper_gamma_err=alpha_p_err)
            rep.add(f"**c' = {c:.3f} ± {c_err:.3f}** (paper 0.542, {_sigma(c, c_err, 0.542)}); "
                    f"**alpha = {alpha:.2f} ± {alpha_err:.2f}** with our gamma = {g:.2f} "
                    f"(paper 1.67, {_sigma(alpha, alpha_err, 1.67)}); alpha = {alpha_p:.2f} ± "
                    f"{alpha_p_err:.2f} with the paper's gamma = 2.26; chi2/dof {pre.chi2:.1f}/{pre.dof}.", "")
        fig, ax = rep.plt.subplots(figsize=(5, 3.6))
        u = 1 - np.asarray(r_vals) ** 2
        ax.errorbar(u, lam, yerr=lam_err, fmt="D", label="event-driven simulations")
        grid = np.geomspace(u.min() * 0.8, u.max() * 1.2, 50)
        ax.plot(grid, c / np.sqrt(grid), "k-", label=f"fit {c:.3f} (1-r²)^-1/2")
        ax.plot(grid, paper_c / np.sqrt(grid), "k--", label=f"paper {paper_c} (1-r²)^-1/2")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$1 - r^2$")
        ax.set_ylabel(rf"$\{name}$ [$d$]")
        ax.legend(fontsize=8)
        rep.figure(fig, f"{group}_decay_length.png", f"{title}: decay length against 1 - r^2")
    else:
        rep.add("Too few successful runs for the prefactor fit.", "")
    rep.results[group] = result


#: Hard disks freeze (liquid-hexatic coexistence) from area fraction 0.700 (Bernard & Krauth,
#: Phys. Rev. Lett. 107, 155704 (2011)), rho/rho_c = 0.772.  Bins denser than this are ordered,
#: their block errors understate the scatter of a frozen structure, and the fluid closure does
#: not apply: the fits leave them out.
FREEZING_DENSITY_RATIO = 0.700 / (3.141592653589793 / (2 * 3 ** 0.5))


def _fluid_bins(run):
    """The run with its ordered bins (rho/rho_c >= FREEZING_DENSITY_RATIO) left out of fits."""
    err = np.array(run.density_ratio_err, dtype=float)
    err[~(np.asarray(run.density_ratio) < FREEZING_DENSITY_RATIO)] = np.nan
    run.density_ratio_err = err
    return run


def _section_joint(rep: _Report, out: Path, tasks, summaries):
    from analysis import fits
    keys = [t.key for t in tasks if t.extra.get("group") in ("mixed",) and t.key in summaries]
    if "fig4_reference" in summaries:
        keys.insert(0, "fig4_reference")
    rep.add("## The joint fit of (gamma, alpha) to the mixed-density runs", "",
            "Weighted least squares of the full density equation (eq. zgen with bcnorm, bin "
            "averages of the solution) to the density profiles of the mixed-density runs of the "
            f"exact engine ({', '.join(keys)}), bins within d/2 of a wall excluded, and bins above "
            f"the hard-disk freezing density (rho/rho_c >= {FREEZING_DENSITY_RATIO:.3f}, area fraction "
            "0.700, Bernard & Krauth 2011) excluded: there the disks order, the block errors of a "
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
    for eos, label, subset in cases:
        tag = eos if subset is keys else f"{eos}_fig4_only"
        try:
            fit = fits.fit_constants([runs[k] for k in subset], eos=eos)
        except Exception as err:
            rows.append(f"| {label} | {', '.join(subset)} | fit failed: {err} | | |")
            continue
        g, ge = fit.values["gamma"], fit.errors["gamma"]
        a, ae = fit.values["alpha"], fit.errors["alpha"]
        cov = fit.covariance
        corr = float(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])) if np.all(np.isfinite(cov)) else float("nan")
        result[tag] = {"gamma": g, "gamma_err": ge, "alpha": a, "alpha_err": ae, "chi2": fit.chi2,
                       "dof": fit.dof, "runs": subset, "correlation": corr}
        rows.append(f"| {label} | {len(subset)} run(s) | {g:.2f} ± {ge:.2f} ({_sigma(g, ge, 2.26)} from 2.26) | "
                    f"{a:.2f} ± {ae:.2f} ({_sigma(a, ae, 1.15)} from 1.15) | {fit.chi2:.0f} / {fit.dof} |")
    rep.add("| equation of state | runs | gamma | alpha | chi2 / dof |", "| --- | --- | --- | --- | --- |",
            *rows, "",
            "The paper's values: gamma = 2.26, alpha = 1.15. The last two rows fit the Fig. 4 run "
            "alone with the paper's and with an accurate equation of state: the difference is "
            "how much of the equation of state the fitted constants absorb.", "")
    rep.results["joint_fit"] = result


def _section_fig4(rep: _Report, out: Path, summaries):
    from analysis import hydro
    from analysis.plots import plot_profile
    keys = [k for k in ("fig4_reference", "fig4_lammps") if k in summaries]
    rep.add("## Fig. 4: N = 1000, r = 0.99, both engines against the full equation", "")
    if not keys:
        rep.add("The Fig. 4 runs failed.", "")
        return
    scene = _scene(out, keys[0])
    s = scene.system
    joint = rep.results.get("joint_fit", {}).get("pressgen")
    params = [("paper", PAPER["gamma_joint"], PAPER["alpha_joint"], "k-")]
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


def _section_far(rep: _Report, out: Path, summaries):
    from analysis import scaling
    from analysis.plots import plot_profile
    rep.add("## Figs. 5-9: N = 1500, r = 0.95, area fraction 0.01, L = 1330", "")
    if "fig5to9" not in summaries:
        rep.add("The run failed.", "")
        return
    result = {}
    prof = _profiles(out, "fig5to9")
    scene = _scene(out, "fig5to9")
    L = scene.system.length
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
            f"{drop['mean_free_path']:.1f} d; the paper: about 15%).", "")

    hist = scaling.load_histograms(out / "runs" / "fig5to9" / "velocity_hist.npz")
    centres = hist["centres"] / L
    edges = hist["v_edges"]
    mids = 0.5 * (edges[1:] + edges[:-1])
    fig, ax = rep.plt.subplots(figsize=(6, 3.6))
    skew = scaling.skewness_from_moments(hist["mean_vx"], hist["mean_vx2"], hist["mean_vx3"])
    for k, c in enumerate(centres):
        if any(abs(c - f) < 1e-6 for f in (0.2, 0.5, 0.8)):
            ax.semilogy(mids, hist["p_vx"][k], label=f"x = {c:.1f} L, skewness {skew[k]:+.2f}")
    ax.set_xlabel(r"$v_x$")
    ax.set_ylabel(r"$P(v_x)$")
    ax.legend(fontsize=8)
    rep.figure(fig, "fig7_p_vx.png", "Fig. 7: P(v_x) at x = L/5, L/2, 4L/5")
    result["skewness"] = {f"{c:.2f}L": float(s) for c, s in zip(centres, skew)}

    u, phi, phi_err, g = scaling.scaled_distributions(hist, "vx")
    sets = [(u[k], phi[k], phi_err[k], f"thermal, x = {c:.1f} L")
            for k, c in enumerate(centres) if any(abs(c - f) < 1e-6 for f in (0.2, 0.5, 0.8))]
    if "fig5to9_maxwell" in summaries:
        hist2 = scaling.load_histograms(out / "runs" / "fig5to9_maxwell" / "velocity_hist.npz")
        u2, phi2, err2, _ = scaling.scaled_distributions(hist2, "vx")
        for k, c in enumerate(hist2["centres"] / L):
            if any(abs(c - f) < 1e-6 for f in (0.7, 0.8)):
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

    uy, psi, psi_err, _ = scaling.scaled_distributions(hist, "vy")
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

    line = scaling.mean_square_velocity_line(prof, x_range=(0.05 * L, 0.95 * L))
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
    rep.results["fig5to9"] = result


def _section_eos(rep: _Report, out: Path, tasks, summaries):
    from analysis import eos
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
        s = summaries[t.key]
        rho, rho_err, temp = s.get("bulk_density"), s.get("bulk_density_err"), s.get("bulk_temperature")
        p = s.get("pressure_far_wall_mid")
        if not (rho and temp and p):
            rows.append(f"| {t.engine} | {t.key}: no bulk density or mid-wall pressure | | | | | | |")
            continue
        if s.get("compressibility_far_wall_mid") is not None:
            z, z_err = s["compressibility_far_wall_mid"], s["compressibility_far_wall_mid_err"]
            mark = "" if s.get("compressibility_error_converged") else "*"
        else:  # a run of an older version: the bulk density's error only
            z, z_err, mark = p / (rho * temp), p / (rho * temp) * rho_err / rho, "*"
        phi = rho * np.pi / 4
        measured[t.engine].append((phi, z, z_err))
        z_h, z_l = float(eos.henderson_compressibility(phi)), float(eos.luding_compressibility(phi))
        z_p = float(eos.pressgen_compressibility(rho / (2 / np.sqrt(3))))
        rows.append(f"| {t.engine} | {phi:.3f} | {z:.3f} ± {z_err:.3f}{mark} | {z_h:.3f} | "
                    f"{(z - z_h) / z_err:+.1f} | {z_l:.3f} | {(z - z_l) / z_err:+.1f} | {z_p:.3f} |")
        result[t.key] = {"area_fraction": phi, "Z": z, "Z_err": z_err, "error_converged": not mark,
                         "henderson": z_h, "luding": z_l, "pressgen": z_p}
    fig, ax = rep.plt.subplots(figsize=(6, 4))
    phis = np.linspace(0.01, 0.75, 200)
    y = phis * 4 / np.pi / (2 / np.sqrt(3))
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
    rep.add("| engine | area fraction | Z measured | Henderson | (Z - Henderson) / error | Luding | "
            "(Z - Luding) / error | pressgen |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |", *rows, "")
    summary = _eos_summary(result)
    if summary:
        rep.add(summary, "")
    rep.results["eos"] = result


#: hard disks: the fluid coexists with the hexatic phase from this area fraction on
#: (E. P. Bernard and W. Krauth, Phys. Rev. Lett. 107, 155704 (2011): 0.700 to 0.716)
FLUID_LIMIT = 0.700


def _eos_summary(result: dict) -> str:
    """One paragraph from the table: each engine's largest deviation from Henderson's equation of
    state in the fluid, and its relative deviation at the densest fluid point."""
    parts, densest = [], {}
    for engine in ("reference", "lammps"):
        rows = [r for k, r in result.items() if k.endswith(f"_{engine}") and r["area_fraction"] < FLUID_LIMIT
                and r["Z_err"] > 0]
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
    return ("Below area fraction 0.70, " + "; ".join(parts) + "." + soft + " From 0.70 on the hard-disk fluid coexists "
            "with the hexatic phase (Bernard & Krauth, PRL 107, 155704 (2011): 0.700 to 0.716), where no fluid "
            "equation of state applies; Luding's, built to follow the simulated pressure through that region, is "
            "the closer there.")


def _section_differences(rep: _Report) -> None:
    """Where the project's numbers and the paper's differ, with what the data say about why."""
    res = rep.results
    lines = []
    f2 = res.get("fig2", {})
    if "prefactor" in f2:
        c, ce = f2["prefactor"], f2["prefactor_err"]
        co, coe = f2["prefactor_other_form"], f2["prefactor_other_form_err"]
        if abs(c - 1.06) > 3 * ce:
            lines.append(
                f"- **Dense decay length.** c = {c:.3f} ± {ce:.3f} from the cosh^2 form, "
                f"{co:.3f} ± {coe:.3f} from the paper's pure exponential; the paper's 1.06 lies "
                f"{'between them' if min(c, co) < 1.06 < max(c, co) else 'outside both'}. The number depends "
                "on the fitted form because a box at mean rho/rho_c = 0.8 is not in the dense limit "
                "everywhere: next to the heated wall rho/rho_c is ~0.3 (see the profiles), where "
                "T is not proportional to z - 1, and the exponential also ignores the far wall. "
                f"The spread of xi (1-r^2)^(1/2) over r (chi2/dof = {f2['prefactor_chi2']:.0f}/"
                f"{f2['prefactor_dof']}) shows the same finite-size bias.")
    f3 = res.get("fig3", {})
    if "prefactor" in f3:
        c, ce = f3["prefactor"], f3["prefactor_err"]
        verdict = "agrees with" if abs(c - 0.542) <= 3 * ce else "differs from"
        lines.append(f"- **Dilute decay length.** c' = {c:.3f} ± {ce:.3f} {verdict} the paper's 0.542. "
                     f"alpha follows from c' and gamma, so our smaller dense gamma moves alpha to "
                     f"{f3.get('alpha', float('nan')):.2f} (with the paper's gamma: "
                     f"{f3.get('alpha_with_paper_gamma', float('nan')):.2f}).")
    joint = res.get("joint_fit", {}).get("pressgen")
    if joint:
        lines.append(
            f"- **Joint fit.** gamma = {joint['gamma']:.2f} ± {joint['gamma_err']:.2f}, alpha = "
            f"{joint['alpha']:.2f} ± {joint['alpha_err']:.2f} (paper 2.26, 1.15), correlation "
            f"{joint['correlation']:+.2f}, chi2/dof = {joint['chi2']:.0f}/{joint['dof']}. "
            "The two constants trade against each other along a valley of the chi-square, and no "
            "pair describes all runs within their errors: the heuristic closure (eqs. pressgen, "
            "lgen and its kappa) is not exact, and the fit weights the dense far-wall bins, whose "
            "errors are smallest, most. The paper chose its values by eye from several runs; the "
            "Fig. 4 table above gives the chi-square of both pairs on the same data.")
    far = res.get("fig5to9", {}).get("temperature_drop")
    if far:
        lines.append(
            f"- **Temperature drop over a mean free path at the heated wall.** "
            f"{far['drop']:.1%} ± {far['drop_err']:.1%} against the paper's ~15%. The number depends "
            f"on resolution: our first full bin is centred {far['x0']:.0f} d from the wall and the mean "
            f"free path there is {far['mean_free_path']:.0f} d, so the Knudsen layer within a few d of "
            "the wall, where the re-emitted and the returning disks have not mixed, is averaged over; "
            "the paper does not say how it measured its 15%.")
    if lines:
        rep.add("## Where the results differ from the paper, and why", "", *lines, "")


def _lammps_version(summaries) -> str:
    versions = {s.get("engine_version") for s in summaries.values() if s.get("engine") == "lammps"}
    return ", ".join(str(v) for v in sorted(versions, key=str)) or "not used"


def write_reproduction_report(out: Path, tasks, summaries, *, quick: bool, jobs: int,
                              command_wall_time: float) -> None:
    """report.md, results.json and the figures of ``granlmp reproduce``."""
    import platform

    rep = _Report(out)
    rep.add("# The paper reproduced: Grossman, Zhou & Ben-Naim, PRE 55, 4200 (1997)", "",
            f"Made by `granlmp reproduce --out {out}{' --quick' if quick else ''} --jobs {jobs}` on "
            f"{platform.machine()} with 2 cores (Python {platform.python_version()}, numba, LAMMPS "
            f"{_lammps_version(summaries)}); the runs' wall times add up to "
            f"{sum(s.get('wall_time_s') or 0.0 for s in summaries.values()) / 60:.1f} min, run {jobs} at a time "
            "(see Runs). Which engine produced each curve is said in each figure and table; the "
            "LAMMPS settings are in the Runs table.", "")
    for section in (lambda: _section_decay(rep, out, tasks, summaries, "fig2"),
                    lambda: _section_decay(rep, out, tasks, summaries, "fig3"),
                    lambda: _section_joint(rep, out, tasks, summaries),
                    lambda: _section_fig4(rep, out, summaries),
                    lambda: _section_far(rep, out, summaries),
                    lambda: _section_eos(rep, out, tasks, summaries)):
        section()
    _section_differences(rep)
    run_wall = sum(s.get("wall_time_s") or 0.0 for s in summaries.values())
    rep.add("## Runs", "",
            f"The runs' own wall times add up to {run_wall / 60:.1f} min (run {jobs} at a time); "
            f"this invocation of the command took {command_wall_time / 60:.1f} min (finished runs are "
            "reused, so a resumed reproduction takes only what was left).", "",
            "| run | engine | status | wall time [s] | settings |", "| --- | --- | --- | --- | --- |")
    for t in tasks:
        s = summaries.get(t.key)
        if s is None:
            rep.add(f"| {t.key} | {t.engine} | FAILED | | |")
            continue
        if t.engine == "lammps":
            lm = t.scene.lammps
            settings = (f"{lm.normal_model}, k = {lm.stiffness:g}, {lm.steps_per_contact:g} steps/contact, "
                        f"dt = {s.get('timestep', float('nan')):.3g}, LAMMPS {s.get('engine_version')}")
        else:
            settings = f"tc = {t.scene.reference.tc:g}, {s.get('engine_version')}"
        rep.add(f"| {t.key} | {t.engine} | {s['status']} | {s['wall_time_s']:.1f} | {settings} |")
    rep.add("")
    (out / "report.md").write_text("\n".join(rep.lines))
    write_json(out / "results.json", rep.results)
