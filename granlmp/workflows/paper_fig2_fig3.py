"""Figs. 2 and 3 of the reproduction: the dense and the dilute decay lengths over r, their
prefactors c and c', gamma = 2 c^2 and alpha = c' (64/3 gamma)^(1/2), each as
value ± stat ± syst over a declared set of defensible extractions (granlmp.analysis.stats.systematics), and
the order of the disks in the Fig. 2 boxes (granlmp.analysis.measure.order).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granlmp.analysis.fitting import fits
from granlmp.analysis.measure import order
from granlmp.analysis.theory import hydro
from granlmp.analysis.stats import systematics
from granlmp.analysis.theory.constants import (ALPHA_DILUTE_PAPER, ALPHA_PAPER, DENSE_PREFACTOR_PAPER, DILUTE_PREFACTOR_PAPER,
                                FREEZING_AREA_FRACTION, FREEZING_DENSITY_RATIO, GAMMA_PAPER)
from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.measure.frames import frames_from_lammps_dump
from granlmp.analysis.plots import plot_profile
from granlmp.rundir import RunDir
from granlmp.workflows.report_base import (HEATED_WALL_LAYER, ReproductionReport, fluid_mask, freezing_front, read_profiles,
                                           read_scene)

#: the Fig. 2 extractions of c: label -> (form, bins, which runs); the first is the headline.
#: bins: "fluid" (report_base.fluid_mask), "fluid-layer" (fluid, and x >= HEATED_WALL_LAYER),
#: "all" (every bin but the wall bins, crystal included)
DENSE_VARIANTS = {
    "cosh^2, fluid bins": ("cosh2", "fluid", "fig2"),
    "cosh^2, fluid bins beyond the heated-wall layer": ("cosh2", "fluid-layer", "fig2"),
    "cosh^2 with a free minimum (no far-wall condition), fluid bins": ("cosh2-free", "fluid", "fig2"),
    "exponential (eq. hdtemp), fluid bins": ("exp", "fluid", "fig2"),
    "cosh^2, every bin (crystal included)": ("cosh2", "all", "fig2"),
    "cosh^2, fluid bins, r >= 0.97 only": ("cosh2", "fluid", "fig2-r0.97"),
    "cosh^2, fluid bins, boxes 8 xi long (decay study)": ("cosh2", "fluid", "decay-L8xi"),
}
#: the Fig. 3 extractions of c': label -> (form, x range as fractions of L or None, walls, runs)
DILUTE_VARIANTS = {
    "implicit solution, whole box": ("implicit", None, "exclude", "all"),
    "implicit solution, x >= 3 d": ("implicit", (HEATED_WALL_LAYER, None), "exclude", "all"),
    "implicit solution, x <= L/2": ("implicit", (0.0, 0.5), "exclude", "all"),
    "implicit solution, wall bins corrected": ("implicit", None, "correct", "all"),
    "implicit solution, r >= 0.95 only": ("implicit", None, "exclude", "r0.95"),
}


def _mask(prof: dict, bins: str) -> np.ndarray:
    if bins == "all":
        return fully_reachable(prof["reachable_fraction"])
    return fluid_mask(prof, layer=HEATED_WALL_LAYER if bins == "fluid-layer" else 0.0)


def dense_xi(prof: dict, length: float, form: str, bins: str) -> fits.FitResult:
    """xi of one dense run by ``form`` over ``bins`` (see :data:`DENSE_VARIANTS`)."""
    return fits.fit_dense_decay_length(prof, length, form=form, mask=_mask(prof, bins))


def _prefactor(points) -> tuple[float, float, float, int]:
    """c, its error (Birge-scaled), chi2 and dof of xi (1 - r^2)^(1/2) over (r, xi, err) points."""
    r, lam, err = (np.array(v) for v in zip(*points))
    pre = fits.fit_prefactor(r, lam, err)
    return pre.values["prefactor"], pre.errors["prefactor"], pre.chi2, pre.dof


def _extractions(out: Path, variants: dict, keys_of, fit_of) -> tuple[dict, dict]:
    """Every variant of a sweep: label -> (c, stat) of the prefactor fit, and label -> its points.

    ``keys_of(spec)`` gives the runs of a variant, ``fit_of(profile, system, spec)`` its decay-length
    fit of one run (None: the run is not part of the variant); failed fits are left out.
    """
    values, points = {}, {}
    for label, spec in variants.items():
        pts = []
        for key in keys_of(spec):
            s = read_scene(out, key).system
            try:
                fit = fit_of(read_profiles(out, key), s, spec)
            except fits.FitError:
                continue
            if fit is not None:
                pts.append((s.restitution, fit.values["decay_length"], fit.errors["decay_length"]))
        if len(pts) >= 2:
            c, c_err, chi2, dof = _prefactor(pts)
            values[label], points[label] = (c, c_err), {"points": pts, "chi2": chi2, "dof": dof}
    return values, points


def dense_extractions(out: Path, fig2: list[str], decay: list[str]) -> tuple[dict, dict]:
    """Every variant of :data:`DENSE_VARIANTS`: label -> (c, stat), and label -> its fit points."""
    def keys_of(spec):
        runs = spec[2]
        return [k for k in decay if "L8xi" in k] if runs == "decay-L8xi" else fig2

    def fit_of(prof, s, spec):
        form, bins, runs = spec
        if runs == "fig2-r0.97" and s.restitution < 0.97 - 1e-9:
            return None
        return dense_xi(prof, s.length, form, bins)

    return _extractions(out, DENSE_VARIANTS, keys_of, fit_of)


def paper_equation_prefactor(out: Path, fig2: list[str], bins: str) -> float:
    """c that the headline extraction returns on the paper's own eq. zgen (2.26, 1.15) in the same boxes,
    over the bins that ``bins`` selects in the measured profile (bin averages of T = f(z); 1% errors)."""
    pts = []
    for key in fig2:
        s = read_scene(out, key).system
        prof = read_profiles(out, key)
        edges = np.linspace(0.0, s.length, len(prof["x"]) + 1)
        sol = hydro.solve(s.n_particles, s.width, s.length, s.restitution, GAMMA_PAPER, ALPHA_PAPER, grid=2,
                          domain="centres")
        nodes, weights = np.polynomial.legendre.leggauss(8)
        xs = 0.5 * (edges[1:, None] - edges[:-1, None]) * nodes[None, :] + 0.5 * (edges[1:, None] + edges[:-1, None])
        t = (sol.temperature(xs.ravel(), pressure=1.0).reshape(xs.shape) * weights).sum(axis=1) / 2.0
        model = dict(prof, temperature=t, temperature_err=0.01 * t)
        try:
            fit = fits.fit_dense_decay_length(model, s.length, form="cosh2", mask=_mask(prof, bins))
        except fits.FitError:  # the measured profile has too few such bins
            continue
        pts.append((s.restitution, fit.values["decay_length"], fit.errors["decay_length"]))
    return _prefactor(pts)[0] if len(pts) >= 2 else math.nan


def order_of_run(out: Path, key: str) -> order.OrderProfile | None:
    """|psi_6| against x from run ``key``'s trajectory frames of the sampling window (None without one)."""
    rd = RunDir(out / "runs" / key)
    if not rd.trajectory_file.exists():
        return None
    scene = rd.read_scene()
    summary = rd.read_summary()
    unit = summary.get("trajectory_time_unit") or 1e-3
    frames = [f.positions for f in frames_from_lammps_dump(rd.trajectory_file, scene.system.length,
                                                           scene.system.width, unit)
              if f.time >= scene.run.equilibration_time - 1e-9]
    if not frames:
        return None
    edges = np.linspace(0.0, scene.system.length, scene.measure.bins + 1)
    return order.psi6_profile(frames, edges)


def _span(rows, key: str, spec: str = ".2f") -> str:
    """'lo-hi' of ``key`` over the rows that have it."""
    vals = [r[key] for r in rows if key in r and np.isfinite(r[key])]
    return f"{min(vals):{spec}}-{max(vals):{spec}}" if vals else "(not measured)"


def _crystal_row(out: Path, key: str) -> tuple[str, dict]:
    """One Fig. 2 box: its freezing front, and the area fraction and bond order beyond it."""
    prof = read_profiles(out, key)
    s = read_scene(out, key).system
    x = np.asarray(prof["x"])
    front = freezing_front(prof)
    beyond = (x >= front) & fully_reachable(prof["reachable_fraction"])
    phi = float(np.mean(np.asarray(prof["area_fraction"])[beyond])) if beyond.any() else math.nan
    op = order_of_run(out, key)
    info = {"restitution": s.restitution, "length": s.length, "freezing_front": front,
            "area_fraction_beyond": phi}
    loc = coh = loc_f = coh_f = math.nan
    if op is not None:
        sel, fl = beyond & np.isfinite(op.local), fluid_mask(prof) & np.isfinite(op.local)
        loc, coh = float(np.mean(op.local[sel])), float(np.mean(op.coherent[sel]))
        loc_f, coh_f = float(np.mean(op.local[fl])), float(np.mean(op.coherent[fl]))
        info.update(psi6_local_beyond=loc, psi6_coherent_beyond=coh, psi6_local_fluid=loc_f,
                    psi6_coherent_fluid=coh_f, frames=op.frames)
    row = (f"| {s.restitution:g} | {s.length:g} | {front:.2f} | {front / s.length:.0%} | {phi:.3f} | "
           f"{loc:.2f} / {coh:.2f} | {loc_f:.2f} / {coh_f:.2f} |")
    return row, info


def _dense_table(out: Path, fig2: list[str]) -> list[str]:
    rows = []
    for key in fig2:
        s = read_scene(out, key).system
        prof = read_profiles(out, key)
        cells = [f"{s.restitution:g}"]
        for form, bins in (("cosh2", "fluid"), ("cosh2", "all"), ("exp", "fluid")):
            try:
                fit = dense_xi(prof, s.length, form, bins)
                xi, err = fit.values["decay_length"], fit.errors["decay_length"]
                cells.append(f"{xi:.3f} ± {err:.3f} ({xi * math.sqrt(1 - s.restitution ** 2):.3f}; "
                             f"{fit.reduced_chi2:.1f}, {fit.extra['points']} bins)")
            except fits.FitError as err:
                cells.append(f"no fit ({err})")
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def _extraction_rows(ext: systematics.Extraction, stats: dict, transform=None, names=("c",)) -> list[str]:
    rows = []
    for label, value in ext.variants.items():
        stat = stats[label][1]
        cell = f"{value:.3f} ± {stat:.3f}"
        if transform is not None:
            g, ge = transform(value, stat)
            cell += f" | {g:.2f} ± {ge:.2f}"
        rows.append(f"| {label}{' (headline)' if label == ext.nominal else ''} | {cell} |")
    return rows


def gamma_extraction(c_ext: systematics.Extraction, stats: dict) -> systematics.Extraction:
    """gamma = 2 c^2 over the same variants."""
    vals = {k: fits.gamma_from_dense_prefactor(v, stats[k][1]) for k, v in c_ext.variants.items()}
    return systematics.extract(vals, nominal=c_ext.nominal)


def _headline(name: str, ext: systematics.Extraction, paper: float, digits: int = 3) -> str:
    f = f".{digits}f"
    return (f"**{name} = {ext.value:{f}} ± {ext.stat:{f}} (stat) ± {ext.syst:{f}} (syst)** (paper {paper:g}: "
            f"{abs(ext.distance(paper)):.1f} total errors away)")


def _plain_log_ticks(axis, ticks) -> None:
    """Major ticks of a log axis at ``ticks`` (those in the axis's range) as plain numbers, no minor labels."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter
    lo, hi = sorted(axis.get_view_interval())
    axis.set_major_locator(FixedLocator([t for t in ticks if lo <= t <= hi]))
    axis.set_major_formatter(ScalarFormatter())
    axis.set_minor_formatter(NullFormatter())


def _decay_figure(rep: ReproductionReport, name: str, file: str, title: str, sets: dict, c: systematics.Extraction,
                  paper: float, symbol: str) -> None:
    """Decay lengths against 1 - r^2 for several extractions, the fitted band and the paper's line."""
    fig, ax = rep.plt.subplots(figsize=(5.6, 4))
    fmts = ["D", "o", "s", "^", "v", "x", "+"]
    for (label, pts), fmt in zip(sets.items(), fmts):
        r, lam, err = (np.array(v) for v in zip(*pts))
        u = 1 - r ** 2
        ax.errorbar(u * (1 + 0.02 * fmts.index(fmt)), lam, yerr=err, fmt=fmt, ms=5, capsize=2,
                    mfc="none" if fmt != "D" else None, label=label)
    all_u = np.concatenate([1 - np.array([p[0] for p in pts]) ** 2 for pts in sets.values()])
    grid = np.geomspace(all_u.min() * 0.8, all_u.max() * 1.25, 50)
    ax.fill_between(grid, (c.value - c.total) / np.sqrt(grid), (c.value + c.total) / np.sqrt(grid),
                    color="0.85", label=f"headline {c.value:.3f} ± {c.total:.3f} (total) (1-r²)^-1/2")
    ax.plot(grid, c.value / np.sqrt(grid), "k-", lw=1)
    ax.plot(grid, paper / np.sqrt(grid), "k--", label=f"paper {paper:g} (1-r²)^-1/2")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log_ticks(ax.xaxis, (0.01, 0.02, 0.05, 0.1, 0.2))
    _plain_log_ticks(ax.yaxis, (0.5, 1, 2, 3, 5, 10, 20, 30, 50))
    ax.set_xlabel(r"$1 - r^2$")
    ax.set_ylabel(rf"$\{symbol}$ [$d$]")
    ax.legend(fontsize=7)
    rep.figure(fig, file, title)


def _profile_figure(rep: ReproductionReport, out: Path, key: str) -> None:
    """One Fig. 2 box: density, temperature with the fits, and the bond order against x."""
    prof = read_profiles(out, key)
    s = read_scene(out, key).system
    front = freezing_front(prof)
    op = order_of_run(out, key)
    fig, axes = rep.plt.subplots(3, 1, figsize=(6, 8), sharex=True)
    plot_profile(prof, "density_ratio", ax=axes[0], label="exact engine", fmt="o")
    axes[0].axhline(FREEZING_DENSITY_RATIO, color="0.4", ls=":", label="freezing density")
    plot_profile(prof, "temperature", ax=axes[1], label="exact engine", fmt="o")
    x = np.linspace(0.5, s.length - 0.5, 300)
    for form, bins, style, label in (("cosh2", "fluid", "r-", "cosh² fit, fluid bins (headline)"),
                                     ("cosh2", "all", "b--", "cosh² fit, every bin"),
                                     ("exp", "fluid", "g:", "exponential fit, fluid bins")):
        try:
            fit = dense_xi(prof, s.length, form, bins)
        except fits.FitError:
            continue
        v = fit.values
        y = (hydro.dense_profile(x, s.length, v["decay_length"], v["temperature_far_wall"]) if form == "cosh2"
             else v["temperature_heated_wall"] * np.exp(-x / v["decay_length"]))
        axes[1].plot(x, y, style, label=f"{label}: ξ = {v['decay_length']:.2f}")
    axes[1].set_yscale("log")
    axes[1].set_ylabel(r"$T$ [$T_w$]")
    _plain_log_ticks(axes[1].yaxis, (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0))
    if op is not None:
        axes[2].plot(op.x, op.local, "o-", ms=3, label=r"mean local $|\psi_6|$")
        axes[2].plot(op.x, op.coherent, "s-", ms=3, label=r"coherent $|\langle\psi_6\rangle|$ of the bin")
    axes[2].set_ylabel(r"bond order $|\psi_6|$")
    axes[2].set_ylim(0, 1.05)
    axes[2].set_xlabel(r"$x$ [$d$]")
    for ax in axes:
        if math.isfinite(front):
            ax.axvspan(front, s.length, color="0.9", zorder=0)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    rep.figure(fig, "fig2_profile.png", f"A Fig. 2 box, r = {s.restitution:g}, L = {s.length:g} d: density, "
               "temperature with three fits, and the bond order; grey: beyond the freezing front (crystal, "
               "left out of the headline fit)")


def fig2_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    fig2 = [t.key for t in tasks if t.extra.get("group") == "fig2" and t.key in summaries]
    decay = [t.key for t in tasks if t.extra.get("group") == "decay" and t.key in summaries
             and not t.key.endswith("lammps")]
    rep.add("## Fig. 2: the dense decay length xi (mean rho/rho_c = 0.8)", "")
    if len(fig2) < 2:
        rep.add("Too few successful runs.", "")
        return
    crystal_rows, crystal = zip(*[_crystal_row(out, k) for k in fig2])
    fronts = [c["freezing_front"] / c["length"] for c in crystal]
    ordered = [c.get("psi6_local_beyond", math.nan) for c in crystal]
    measured = [v for v in ordered if math.isfinite(v)]  # no trajectory frames: no bond order
    verdict = ("mostly crystal" if max(fronts) < 0.5 and measured and min(measured) > 0.8 else
               "partly above the freezing density")
    rep.add(f"**The Fig. 2 boxes are {verdict}.** At mean rho/rho_c = 0.8 the dense end of every box "
            f"is above the hard-disk freezing density ({FREEZING_DENSITY_RATIO:.3f} rho_c, area fraction "
            f"{FREEZING_AREA_FRACTION:.3f}): the freezing front, the first bin {HEATED_WALL_LAYER:g} d or more "
            "from the heated wall that reaches it, lies at "
            f"{min(fronts):.0%}-{max(fronts):.0%} of the box, and beyond it the mean area fraction is "
            f"{_span(crystal, 'area_fraction_beyond', '.3f')}. The bond "
            "order psi_6(j) = (1/n_j) sum_k exp(6 i theta_jk) over the neighbours closer than "
            f"{order.PSI6_CUTOFF:g} d, measured on trajectory frames of the sampling window (granlmp.analysis.measure.order), has a "
            f"mean local |psi_6| of {_span(crystal, 'psi6_local_beyond')} beyond the front against "
            f"{_span(crystal, 'psi6_local_fluid')} in the fluid bins, and a coherent |<psi_6>| over each 0.5 d bin "
            f"(the modulus of the bin's mean: its shared bond orientation) of {_span(crystal, 'psi6_coherent_beyond')} "
            f"against {_span(crystal, 'psi6_coherent_fluid')}.", "",
            "| r | L [d] | freezing front x_f [d] | x_f / L | mean area fraction beyond x_f | |psi_6| local / "
            "coherent beyond x_f | |psi_6| local / coherent in the fluid bins |",
            "| --- | --- | --- | --- | --- | --- | --- |", *crystal_rows, "",
            "The headline fit therefore uses the fluid bins only, as the joint fit does: the bins nearer the "
            "heated wall than the freezing front, below the freezing density, and not within d/2 of a wall. "
            "Each run's temperature profile is fitted with the dense-limit solution T(L) cosh^2((L - x)/2 xi) "
            "(eq. zgen's dense limit with dT/dx = 0 at x = L), then xi (1 - r^2)^(1/2) = c over the sweep and "
            "gamma = 2 c^2.", "",
            "| r | xi, cosh^2, fluid bins (xi (1-r^2)^(1/2); chi2/dof, bins) | xi, cosh^2, every bin | "
            "xi, exponential, fluid bins |", "| --- | --- | --- | --- |", *_dense_table(out, fig2), "")
    stats, points = dense_extractions(out, fig2, decay)
    nominal = next(iter(DENSE_VARIANTS))
    if nominal not in stats:
        rep.add("The headline fit succeeded in fewer than two runs: no prefactor.", "")
        rep.results["fig2"] = {"crystal": list(crystal)}
        return
    c_ext = systematics.extract(stats, nominal=nominal)
    g_ext = gamma_extraction(c_ext, stats)
    zgen_c = paper_equation_prefactor(out, fig2, "fluid")
    zgen_all = paper_equation_prefactor(out, fig2, "all")
    rep.add(_headline("c", c_ext, DENSE_PREFACTOR_PAPER) + "; " + _headline("gamma", g_ext, GAMMA_PAPER, 2) + ".",
            "",
            "| extraction | c ± stat | gamma = 2 c^2 ± stat |", "| --- | --- | --- |",
            *_extraction_rows(c_ext, stats, fits.gamma_from_dense_prefactor), "",
            "The systematic error is half the range of the extractions (granlmp.analysis.stats.systematics); each is "
            "defensible: the fitted form (cosh^2 or the paper's exponential), the fit range (the heated-wall "
            "layer, the crystal, the range of r), the far-wall condition (zero slope at x = L or a free "
            "minimum) and the box length (4 xi or 8 xi). The distance from the paper is in units of the "
            "total error (stat and syst in quadrature). "
            f"The same headline fit applied to the paper's own eq. zgen (solved on the disk centres' domain "
            f"[d/2, L - d/2], `--domain centres`; gamma = {GAMMA_PAPER:g}, alpha = "
            f"{ALPHA_PAPER:g}) in the same boxes and bins returns c = {zgen_c:.3f} (every bin: {zgen_all:.3f}), "
            f"not (gamma/2)^(1/2) = {math.sqrt(GAMMA_PAPER / 2):.3f}: in these boxes the fit measures the decay "
            "constant at the boxes' fluid densities, not the dense limit (see the decay-length study).", "")
    sets = {label: points[label]["points"] for label in (nominal, "exponential (eq. hdtemp), fluid bins",
                                                         "cosh^2, every bin (crystal included)") if label in points}
    _decay_figure(rep, "xi", "fig2_decay_length.png", "Fig. 2: the dense decay length against 1 - r^2 for three "
                  "extractions, the headline fit with its total error, and the paper's line", sets, c_ext,
                  DENSE_PREFACTOR_PAPER, "xi")
    r99 = [k for k in fig2 if abs(read_scene(out, k).system.restitution - 0.99) < 1e-9] or fig2[-1:]
    _profile_figure(rep, out, r99[0])
    rep.results["fig2"] = {
        "prefactor": c_ext.value, "prefactor_stat": c_ext.stat, "prefactor_syst": c_ext.syst,
        "prefactor_variants": {k: list(v) for k, v in stats.items()},
        "prefactor_distance_from_paper": c_ext.distance(DENSE_PREFACTOR_PAPER),
        "gamma": g_ext.value, "gamma_stat": g_ext.stat, "gamma_syst": g_ext.syst,
        "gamma_distance_from_paper": g_ext.distance(GAMMA_PAPER),
        "prefactor_chi2": points[nominal]["chi2"], "prefactor_dof": points[nominal]["dof"],
        "paper_equation_prefactor": {"fluid": zgen_c, "all": zgen_all},
        "crystal": list(crystal), "points": {k: v["points"] for k, v in points.items()}}


def dilute_extractions(out: Path, fig3: list[str]) -> tuple[dict, dict]:
    """Every variant of :data:`DILUTE_VARIANTS`: label -> (c', stat), and label -> its fit points."""
    def fit_of(prof, s, spec):
        form, rng, walls, runs = spec
        if runs == "r0.95" and s.restitution < 0.95 - 1e-9:
            return None
        x_range = None if rng is None else (rng[0], s.length * rng[1] if rng[1] else s.length)
        return fits.fit_dilute_decay_length(prof, s.length, form=form, x_range=x_range, walls=walls)

    return _extractions(out, DILUTE_VARIANTS, lambda spec: fig3, fit_of)


def alpha_extraction(c_ext, c_stats, g_ext, g_stats) -> systematics.Extraction:
    """alpha = c' (64/3 gamma)^(1/2): its systematic error from the c' variants (at the headline gamma)
    and the gamma variants (at the headline c'), added in quadrature (two independent sets of choices)."""
    def alpha(c, g, ce=0.0, ge=0.0):
        return fits.alpha_from_dilute_prefactor(c, g, ce, ge)

    a0, a0_err = alpha(c_ext.value, g_ext.value, c_ext.stat, g_ext.stat)
    from_c = systematics.extract({k: alpha(v, g_ext.value)[0] for k, v in c_ext.variants.items()},
                                 nominal=c_ext.nominal, stat=a0_err)
    from_g = systematics.extract({k: alpha(c_ext.value, v)[0] for k, v in g_ext.variants.items()},
                                 nominal=g_ext.nominal, stat=a0_err)
    variants = {f"c': {k}": v for k, v in from_c.variants.items()}
    variants.update({f"gamma: {k}": v for k, v in from_g.variants.items()})
    return systematics.Extraction(a0, a0_err, math.hypot(from_c.syst, from_g.syst), "headline", variants)


def fig3_section(rep: ReproductionReport, out: Path, tasks, summaries) -> None:
    fig3 = [t.key for t in tasks if t.extra.get("group") == "fig3" and t.key in summaries]
    rep.add("## Fig. 3: the dilute decay length eta (mean rho/rho_c = 0.1)", "",
            "Each run's z = rho_c/rho is fitted with the paper's implicit dilute solution (parameters eta and "
            "z_L), as the paper did, then eta (1 - r^2)^(1/2) = c' over the sweep and alpha = c' (64 / 3 "
            "gamma)^(1/2), with the headline gamma of Fig. 2 and with the paper's.", "")
    if len(fig3) < 2:
        rep.add("Too few successful runs.", "")
        return
    stats, points = dilute_extractions(out, fig3)
    nominal = next(iter(DILUTE_VARIANTS))
    if nominal not in stats:
        rep.add("The headline fit succeeded in fewer than two runs: no prefactor.", "")
        return
    c_ext = systematics.extract(stats, nominal=nominal)
    rows = [f"| {r:g} | {lam:.3f} ± {err:.3f} | {lam * math.sqrt(1 - r * r):.3f} |"
            for r, lam, err in points[nominal]["points"]]
    rep.add("| r | eta [d] (headline) | eta (1-r^2)^(1/2) |", "| --- | --- | --- |", *rows, "",
            _headline("c'", c_ext, DILUTE_PREFACTOR_PAPER) + f"; chi2/dof of the prefactor fit "
            f"{points[nominal]['chi2']:.1f}/{points[nominal]['dof']}.", "",
            "| extraction | c' ± stat |", "| --- | --- |", *_extraction_rows(c_ext, stats), "")
    result = {"prefactor": c_ext.value, "prefactor_stat": c_ext.stat, "prefactor_syst": c_ext.syst,
              "prefactor_variants": {k: list(v) for k, v in stats.items()},
              "prefactor_distance_from_paper": c_ext.distance(DILUTE_PREFACTOR_PAPER),
              "prefactor_chi2": points[nominal]["chi2"], "prefactor_dof": points[nominal]["dof"],
              "points": {k: v["points"] for k, v in points.items()}}
    f2 = rep.results.get("fig2", {})
    if "gamma" in f2:
        g_stats = {k: fits.gamma_from_dense_prefactor(*v) for k, v in f2["prefactor_variants"].items()}
        g_ext = systematics.extract(g_stats, nominal=next(iter(g_stats)))
        a_ext = alpha_extraction(c_ext, stats, g_ext, g_stats)
        a_paper, a_paper_err = fits.alpha_from_dilute_prefactor(c_ext.value, GAMMA_PAPER, c_ext.stat)
        a_paper_syst = 0.5 * (max(c_ext.variants.values()) - min(c_ext.variants.values())) * a_paper / c_ext.value
        rep.add(_headline("alpha", a_ext, ALPHA_DILUTE_PAPER, 2) + f" with our gamma = {g_ext.value:.2f} (its "
                "systematic error from the c' and the gamma extractions in quadrature); with the paper's gamma = "
                f"{GAMMA_PAPER:g}: alpha = {a_paper:.2f} ± {a_paper_err:.2f} ± {a_paper_syst:.2f} (paper "
                f"{ALPHA_DILUTE_PAPER:g}).", "")
        result.update(alpha=a_ext.value, alpha_stat=a_ext.stat, alpha_syst=a_ext.syst,
                      alpha_distance_from_paper=a_ext.distance(ALPHA_DILUTE_PAPER), gamma_used=g_ext.value,
                      alpha_with_paper_gamma=a_paper, alpha_with_paper_gamma_stat=a_paper_err,
                      alpha_with_paper_gamma_syst=a_paper_syst)
    _decay_figure(rep, "eta", "fig3_decay_length.png", "Fig. 3: the dilute decay length against 1 - r^2, the "
                  "headline fit with its total error, and the paper's line",
                  {nominal: points[nominal]["points"]}, c_ext, DILUTE_PREFACTOR_PAPER, "eta")
    rep.results["fig3"] = result
