"""The report of ``granlmp validate``: report.md and validate.json from the verdicts, the balances,
the per-run errors against the seed scatter and the one-state check (:class:`ValidationReport`)."""

from __future__ import annotations

import math
import platform
from dataclasses import dataclass, field

import numpy as np

from granlmp.analysis.stats.agreement import CONFIDENCE, Agreement, exit_status, resolution_sentence
from granlmp.analysis.stats.outliers import FALSE_ALARM, ONE_STATE_FLOORS, describe_outlier
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER
from granlmp.scene import Scene
from granlmp.workflows.markdown import fmt_cell, fmt_pct, table_head

#: The exit status when an engine's seeds are not one population (1, 4 and 0 keep their meaning).
NOT_ONE_STATE = 5
#: Profiles compared by their tilt (:func:`granlmp.analysis.stats.agreement.compare_profile_runs` with
#: ``tilt``): the density is normalised to N, so its level hardly moves and its shape is the test.
TILTS = {"density_tilt": "density_ratio"}
DESCRIPTIONS = {
    "density_ratio": "density profile rho/rho_c", "density_tilt": "tilt of the density profile across the box",
    "temperature": "temperature profile T",
    "temperature_plus": "T+ profile (v_x > 0)", "temperature_minus": "T- profile (v_x < 0)",
    "mean_free_path": "mean free path profile", "pressure_xx": "P_xx(x) profile (kinetic + collisional)",
    "pressure_far_wall": "far-wall pressure", "pressure_side_walls": "side-wall pressure",
    "mean_pressure_xx": "mean P_xx over the bins", "compressibility_far_wall_mid": "bulk Z = P / (rho T)",
    "heated_wall_power": "heated-wall power", "mean_temperature": "mean temperature",
    "collision_rate": "collision rate"}
#: The per-run error each scalar's run claims (summary key, or how it is computed), for the
#: table of per-run errors against the seed scatter.
CLAIMED = {"pressure_far_wall": "blocking", "pressure_side_walls": "blocking", "compressibility_far_wall_mid": "blocking",
           "mean_pressure_xx": "bins as independent", "mean_temperature": "blocks", "heated_wall_power": "blocks"}


# ----------------------------------------------------------------------------- the report
def _value(v: float, err: float | None = None) -> str:
    """A mean and its error for a table cell ("0.8338 ± 0.0048"); empty when not measured."""
    return "" if not math.isfinite(v) else f"{v:.4g}" + ("" if err is None else f" ± {fmt_cell(err, '.2g')}")


def _signed_pct(v: float, err: float | None = None) -> str:
    """A fraction as a signed percentage ("+0.85%"), with its error ("± 0.44%"); empty for NaN."""
    if not math.isfinite(v):
        return ""
    cell = f"{100 * v:+.2f}%".replace("-0.00%", "+0.00%")  # a zero's round-off sign is not a result
    return cell + ("" if err is None or not math.isfinite(err) else f" ± {100 * err:.2f}%")


STATUS_WORDS = {0: "every quantity is within its tolerance", 1: "LAMMPS is outside the tolerance in at least one quantity",
                4: "nothing is outside, but this effort cannot tell for some quantities",
                3: "a run failed; the verdicts cover the runs that completed",
                NOT_ONE_STATE: "not one state: the seeds of an engine are not one population"}


@dataclass
class ValidationReport:
    """What ``granlmp validate`` found, as report.md and validate.json."""

    scene: Scene
    scene_path: str
    results: list[Agreement]
    balances: dict
    coverage: dict
    summaries: dict
    failed: list[str]
    have_theory: bool
    status: int
    sources: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    states: dict = field(default_factory=dict)
    without: list | None = None
    #: the runs' outputs checked against their manifests' SHA-256 (False: ``--trust-edited``)
    verified: bool = True
    #: ``--budget``: what the sequential stopping did (granlmp.workflows.validate.sequential_runs); None: fixed seeds
    sequential: dict | None = None

    def to_json(self) -> dict:
        return {"scene": self.scene.name, "status": self.status, "verdicts": resolution_sentence(self.results),
                "runs_verified": self.verified,
                "agreements": [r.to_dict() for r in self.results],
                "tolerances": {r.quantity: r.tolerance for r in self.results}, "tolerance_sources": self.sources,
                "seeds": {e: [s.get("seed") for s in ss] for e, ss in self.summaries.items()},
                "failed_runs": self.failed, "balances": self.balances, "per_run_error_coverage": self.coverage,
                "one_state": {e: st.to_dict() | {"diagnostics": self.diagnostics[e]} for e, st in self.states.items()},
                "outliers": self.outlier_sentences(),
                "agreements_without_outliers": None if self.without is None else [r.to_dict() for r in self.without],
                "summaries": self.summaries} | ({"sequential": self.sequential} if self.sequential else {})

    def outlier_sentences(self) -> list[str]:
        """One sentence per outlier seed: "exact seed 11 clustered (62% TC collisions, ...)"."""
        words = {"reference": "exact", "lammps": "LAMMPS"}
        return [describe_outlier(words[e], self.diagnostics[e], i, st.flags[i])
                for e, st in self.states.items() for i in st.outliers]

    def verdict_table(self, results: list | None = None) -> str:
        """The lead table: quantity, both engines' means, D with its interval, tolerance, verdict."""
        lines = table_head("quantity", "exact engine", "LAMMPS", f"difference D ({self._confidence()} interval)",
                           "tolerance", "verdict")
        for r in self.results if results is None else results:
            lo, hi = r.interval
            value = _signed_pct if r.quantity in TILTS else _value
            what = f"{DESCRIPTIONS.get(r.quantity, r.quantity)} (`{r.quantity}`)"
            if r.quantity in TILTS:  # a slope: about 0 for the exact engine
                what += ", change of D from the first bin to the last"
            elif r.bins is not None:  # a profile: the per-run weighted mean over bins, about 1 for the exact engine
                what += ", weighted mean over bins"
            verdict = f"**{r.verdict}**" + ("" if r.verdict != "unresolved" else f": {r.effort.sentence(r.labels)}")
            lines.append(f"| {what} | {value(r.a, r.a_err)} | {value(r.b, r.b_err)} | "
                         f"{_signed_pct(r.relative_difference)} ({_signed_pct(lo)} .. {_signed_pct(hi)}) | "
                         f"±{100 * r.tolerance:g}% | {verdict} |")
        return "\n".join(lines)

    def _level(self) -> float:
        return self.sequential["confidence_per_look"] if self.sequential else CONFIDENCE

    def _confidence(self) -> str:
        return f"{100 * self._level():.4g}%"

    def _spending(self) -> str:
        """How the looks' confidences were set: equal, or the first look's share and the others'."""
        levels = self.sequential.get("confidences") or [self.sequential["confidence_per_look"]]
        if len(set(levels)) == 1:
            return f", each look's interval at {100 * levels[0]:.4g}%"
        return (f", {100 * self.sequential['first_share']:.3g}% of it at the first look (its interval at "
                f"{100 * levels[0]:.4g}%) and the rest equally over the others (at {100 * levels[1]:.4g}%)")

    def _sequential(self) -> list[str]:
        """The sequential stopping's paragraph (``--budget``), every number from what it did."""
        q = self.sequential
        if not q:
            return []
        why = {"resolved": "every quantity was resolved (or has no D that more runs could give)", "looks spent": f"its {q['max_looks']} looks were spent",
               "budget": "the next look would have overrun the budget",
               "a run failed": "a run failed"}[q["stopped_by"]]
        kept = (f" {len(q['runs_kept_for_later'])} more finished runs are kept for a later call with the same "
                "--out, which goes on from them." if q["runs_kept_for_later"] else "")
        return [f"Sequential stopping (`--budget {q['budget_s']:g}` s): seeds in looks of "
                + ", ".join(f"{a}+{b}" for a, b in q["schedule"]) + " (exact + LAMMPS runs); the 10% error "
                f"rate of the 90% intervals is spent over the {q['max_looks']} looks (Bonferroni, "
                "granlmp.analysis.stats.sequential, as `granlmp tradeoff`)" + self._spending() + ", on Welch's dof "
                f"bounded by the LAMMPS runs - 1. It made {q['looks']} look{'s' if q['looks'] != 1 else ''} and stopped because {why}; the verdicts are those of "
                f"look {q['looks']} ({q['runs_compared']['reference']} exact and {q['runs_compared']['lammps']} "
                f"LAMMPS runs).{kept}", ""]

    def markdown(self) -> str:
        sc = self.scene
        n_ref, n_lmp = (len(self.summaries[e]) for e in ("reference", "lammps"))
        lines = [f"# granlmp validate: {sc.name}", "",
                 f"Scene `{self.scene_path}`: N = {sc.system.n_particles}, L = {sc.system.length:g}, "
                 f"W = {sc.system.width:g}, r = {sc.system.restitution:g}, area fraction {sc.area_fraction:.3f}, "
                 f"heated wall `{sc.heated_wall.kind}`; every run samples {sc.run.sampling_time:g} after "
                 f"{sc.run.equilibration_time:g} of equilibration. LAMMPS: {sc.lammps.normal_model}, stiffness "
                 f"{sc.lammps.stiffness:.3g}, {sc.lammps.steps_per_contact:g} steps per contact. "
                 f"{n_ref} runs of the exact engine and {n_lmp} of LAMMPS, seeds {sc.run.seed} .. "
                 f"{sc.run.seed + max(n_ref, n_lmp) - 1}.", "",
                 f"**Verdict: {STATUS_WORDS[self.status]}**" + "".join(f"; {o}" for o in self.outlier_sentences())
                 + f" ({resolution_sentence(self.results)}; exit status {self.status}).", "",
                 *self._sequential(),
                 "D = (LAMMPS - exact) / exact. Each engine's value is the mean over its runs, its error the scatter "
                 f"between the runs (s / sqrt(n)); the {self._confidence()} interval of D uses Student's t with "
                 "Welch's degrees of freedom. *within*: the whole interval inside ± the tolerance (two one-sided "
                 f"tests at {100 * (1 - self._level()) / 2:.3g}%); *outside*: the whole interval beyond it; *unresolved*: "
                 "the interval straddles it, and the effort that would decide is given. A profile is compared by "
                 "the weighted mean over its bins formed in each run (bins of one run are correlated, so they "
                 "count once), so its engine columns hold that mean of q / (the exact engine's mean profile), 1 for "
                 "the exact engine, and the tilt's the slope of that ratio across the box, 0 for the exact engine; "
                 "bin by bin below. docs/validation.md says what each tolerance rests on.", "",
                 *self._verdict_tables(), "![deviations](deviations.png)", "",
                 "deviations.png: D per bin of each profile (error bars: one standard error of the bin), its "
                 "weighted mean with its interval (band), the tolerance (dashed); last panel the scalars.", ""]
        lines += self._tolerances() + self._bins() + ["![profiles](profiles.png)", ""]
        lines += self._coverage() + self._balances() + self._one_state() + self._runs()
        if self.have_theory:
            lines += ["The solid line in the density panel is the paper's density equation (eq. zgen with "
                      f"bcnorm) for this scene, on the disk centres' domain [d/2, L - d/2], with the paper's gamma = {GAMMA_PAPER:g} and alpha = {ALPHA_PAPER:g}; "
                      "in the temperature panel the equation of state (eq. pressgen) at the exact engine's "
                      "far-wall pressure.", ""]
        return "\n".join(lines)

    def _verdict_tables(self) -> list[str]:
        """The verdict table; with outliers, with every seed and without the outliers, each marked."""
        if not self.outlier_sentences():
            return [self.verdict_table(), ""]
        left_out = "; ".join(self.outlier_sentences())
        lines = ["### Verdicts with every seed, the outliers included", "", self.verdict_table(), ""]
        if self.without is None:
            return lines + [f"Without the outliers ({left_out}) an engine has fewer than 2 seeds: no verdict.", ""]
        return lines + ["### Verdicts without the outliers", "", f"Left out: {left_out}. "
                        f"{resolution_sentence(self.without)}; these verdicts alone would give exit status "
                        f"{exit_status(self.without)} (see \"One state\" below).", "", self.verdict_table(self.without), ""]

    def _one_state(self) -> list[str]:
        lines = ["## One state", "", "Per-seed diagnostics. The seeds of an engine are one population unless a seed's "
                 "log collision rate, log side-wall pressure or TC-collision fraction is further from the engine's "
                 "median than k(n) times the MAD (scaled to a standard deviation; least scale "
                 f"{ONE_STATE_FLOORS['log_collision_rate']:g} for the logs, {ONE_STATE_FLOORS['tc_fraction']:g} for "
                 f"the TC fraction), k(n) set so that n Gaussian seeds are flagged with probability {FALSE_ALARM:g} "
                 "per scalar (docs/validation.md, \"One state\"). Steady state: the run's own check, \"clustering\" "
                 "when its collision rate grows through the sampling window.", "",
                 *table_head("engine", "seed", "collisions per disk per unit time", "TC collisions", "steady state",
                             "far-wall pressure", "side-wall pressure", "wall time [s]", "outlier in")]
        for e, st in self.states.items():
            flags = {self.diagnostics[e][i]["seed"]: ", ".join(f) for i, f in st.flags.items()}
            for d in self.diagnostics[e]:
                lines.append(f"| {e} | {d['seed']} | {d['collision_rate_per_disk']:.4g} | "
                             f"{fmt_pct(d['tc_fraction'])} | "
                             f"{d['steady_state']} | {d['pressure_far_wall']:.4g} | {d['pressure_side_walls']:.4g} | "
                             f"{d['wall_time_s']:.1f} | {('**' + flags[d['seed']] + '**') if d['seed'] in flags else ''} |")
        lines += [""] + [f"{e}: {st.seeds} seeds, k({st.seeds}) = {st.threshold:.3g}." if st.tested else
                         f"{e}: {st.seeds} seeds, too few for the rule (it needs 4)." for e, st in self.states.items()]
        return lines + [""]

    def _tolerances(self) -> list[str]:
        where = {"default": "default (docs/validation.md)", "scene": "the scene's [validate] table",
                 "command line": "--tolerance"}
        lines = ["## Tolerances", "", *table_head("quantity", "tolerance", "from")]
        lines += [f"| `{r.quantity}` | ±{100 * r.tolerance:g}% | {where[self.sources.get(r.quantity, 'default')]} |"
                  for r in self.results]
        return lines + [""]

    def _bins(self) -> list[str]:
        lines = ["## Profiles bin by bin", "",
                 "The largest relative difference of a bin and the bin furthest from zero in its own errors "
                 "(from the seed scatter of that bin; with few LAMMPS seeds these errors are themselves "
                 "uncertain, so a few errors in one of 20 bins is no finding).", "",
                 *table_head("profile", "bins compared", "largest abs D of a bin", "furthest bin: x, D, in errors")]
        for r in self.results:
            if r.bins is None or "largest_deviation" not in r.bins or r.quantity in TILTS:
                continue
            ld = r.bins["largest_deviation"]
            lines.append(f"| `{r.quantity}` | {int(np.count_nonzero(r.bins['weight']))} | "
                         f"{fmt_pct(r.bins['largest_relative_difference'])} | x = {ld['x']:g}: "
                         f"{_signed_pct(ld['relative_difference'])}, {ld['in_errors']:.1f} |")
        return lines + [""]

    def _coverage(self) -> list[str]:
        lines = ["## Per-run errors against the scatter between runs", "",
                 "What one run claims for its own error, against the scatter of the values between independent "
                 "runs (ratio 1: the claims are honest; with n runs the ratio is uncertain by about "
                 "1/sqrt(2(n - 1))). The verdicts above use the scatter, not the claims.", "",
                 *table_head("quantity", "claimed error", *(f"{e}: scatter / claimed, chi2 / dof" for e in self.coverage))]
        for q, how in CLAIMED.items():
            cells = [f"{fmt_cell(c['ratio'], '.2f')}, {fmt_cell(c['chi2'], '.1f')} / {c['dof']}"
                     for c in (self.coverage[e][q] for e in self.coverage)]
            lines.append(f"| `{q}` | {how} | " + " | ".join(cells) + " |")
        return lines + [""]

    def _balances(self) -> list[str]:
        lines = ["## Energy and momentum balance", "",
                 "Energy: (injected - dissipated) / injected over the sampling window, zero in a steady state; the "
                 "largest deviation of one run in its own block errors; the bookkeeping injected - dissipated - "
                 "Delta KE, relative, zero for exact accounting. Momentum: (mean P_xx - far-wall pressure) / "
                 "far-wall pressure, zero by the momentum balance, and the mean over runs of chi2 / dof of P_xx(x) "
                 "about its mean (flatness, the run's block errors). Means over the runs, errors from their scatter.", "",
                 *table_head("engine", "energy imbalance", "largest run, in block errors", "bookkeeping",
                             "mean P_xx against the far wall", "P_xx(x) chi2 / dof")]
        for e, b in self.balances.items():
            lines.append(f"| {e} | {_signed_pct(b['energy_relative_imbalance'], b['energy_relative_imbalance_err'])} | "
                         f"{b['energy_largest_block_deviation']:.2f} | {b['bookkeeping_largest']:.1e} | "
                         f"{_signed_pct(b['momentum_relative_difference'], b['momentum_relative_difference_err'])} | "
                         f"{fmt_cell(b['momentum_chi2_dof_mean'], '.2f')} |")
        lines += ["", "Both engines spread each contact's momentum transfer along the segment between the two centres: "
                  "the exact engine bins each collision's impulse, LAMMPS samples compute stress/cartesian every few "
                  "contact times, scaled to the exact pair virial of the same samples (docs/lammps_engine.md).", ""]
        return lines

    def _runs(self) -> list[str]:
        lines = ["## Runs", "", *table_head("engine", "runs", "version", "wall time per run [s], mean", "speed")]
        for e, ss in self.summaries.items():
            wall = float(np.mean([s.get("wall_time_s", math.nan) for s in ss]))
            if e == "lammps":
                speed = (f"{np.mean([s.get('atom_steps_per_second') or math.nan for s in ss]):.3g} atom-steps/s, "
                         f"dt = {fmt_cell(ss[0].get('timestep'), '.4g')}, largest overlap "
                         f"{fmt_cell(max(s.get('max_overlap') or 0.0 for s in ss), '.3g')} d")
            else:
                speed = f"{np.mean([s.get('collisions_per_second') or math.nan for s in ss]):.3g} collisions/s"
            lines.append(f"| {e} | {len(ss)} | {ss[0].get('engine_version')} | {wall:.1f} | {speed} |")
        if self.failed:
            lines += ["", f"Failed runs, left out: {', '.join(self.failed)} (see their run directories)."]
        lines += ["", "Every run's outputs were checked against the SHA-256 its manifest.json lists (an edited "
                  "or partial run is refused)." if self.verified else "**The runs' outputs were not checked against "
                  "their manifests (`--trust-edited`): an edited run would pass unnoticed.**"]
        return lines + ["", f"Python {platform.python_version()} on {platform.machine()}.", ""]
