"""``granlmp validate``: the main job.

Runs one scene (the bundled demo by default) on both engines, several seeds each (seeds
``run.seed + k``; the runs go in parallel processes, finished ones are reused, interrupted
ones resumed), and says quantity by quantity how far LAMMPS is from the exact engine:
the relative difference D = (LAMMPS - exact) / exact with its 90% interval, against a
relative tolerance, and one of three verdicts (:mod:`granlmp.analysis.stats.agreement`, the project's one
definition of agreement): ``within`` (the interval inside the tolerance), ``outside`` (the
interval beyond it, with the sign of D) or ``unresolved`` (the interval straddles it; the
report says how many more runs, or how much longer ones, would decide).

Errors come from the scatter between the seeds of each engine, never from the blocks of
one run: a run's block and blocking errors do not cover the seed scatter of the wall
pressures and of the mean P_xx (measured in docs/validation.md, tested in
tests/test_validation_coverage.py); the report shows each per-run claim beside the scatter.

Quantities (:data:`PROFILES`, :data:`SCALARS`), with default tolerances from
:data:`granlmp.scene.VALIDATE_TOLERANCES` (docs/validation.md), set per scene in its
``[validate]`` table and on the command line (``--tolerance pressure_far_wall=1%``).  Also
checked and reported: each engine's energy balance and momentum balance, and the paper's
density equation for the scene (gamma = 2.26, alpha = 1.15).  Writes ``report.md``,
``validate.json`` (every verdict's numbers) and figures to the output directory.

Exit status: 0 every quantity within its tolerance; 1 any outside; 4 none outside but some
unresolved at this effort; 2 bad input; 3 a run failed (the report covers the rest).
"""

from __future__ import annotations

import dataclasses
import math
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granlmp.analysis.theory import hydro
from granlmp.analysis.stats.agreement import (CONFIDENCE, Agreement, compare_profile_runs, compare_scalar_runs, error_coverage,
                                exit_status, mean_and_error, resolution_sentence)
from granlmp.analysis.stats.balance import energy_balance
from granlmp.analysis.stats.steady import timeseries_mean
from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER
from granlmp.analysis.plots import agreement_figure, profile_figure, save_figure
from granlmp.analysis.measure.stress import momentum_balance
from granlmp.errors import RunStopped
from granlmp.rundir import RunDir, write_json, write_text
from granlmp.scene import NEEDS_MEAN_FREE_PATH, VALIDATE_TOLERANCES, Scene, SceneError, check_tolerance, load_scene
from granlmp.workflows.markdown import fmt_cell, fmt_pct, table_head
from granlmp.workflows.runner import RunTask, run_tasks

ENGINE_LABELS = {"reference": "event-driven (exact)", "lammps": "LAMMPS (soft spheres)"}
#: Names of the engines in the verdict sentences (A, B of :mod:`granlmp.analysis.stats.agreement`).
SHORT_LABELS = ("reference", "LAMMPS")
#: Seeds per engine by default: the exact engine is cheap, LAMMPS is not; with these and the
#: demo's run length every default tolerance is resolved (docs/validation.md).
DEFAULT_SEEDS_REFERENCE = 16
DEFAULT_SEEDS_LAMMPS = 4
#: Profiles compared (profiles.csv columns), as a per-run weighted mean over the bins.
PROFILES = ("density_ratio", "temperature", "temperature_plus", "temperature_minus", "mean_free_path",
            "pressure_xx")
#: Profiles compared by their tilt (:func:`granlmp.analysis.stats.agreement.compare_profile_runs` with
#: ``tilt``): the density is normalised to N, so its level hardly moves and its shape is the test.
TILTS = {"density_tilt": "density_ratio"}
#: Scalars compared, one number per run (:func:`run_values`).
SCALARS = ("pressure_far_wall", "pressure_side_walls", "mean_pressure_xx", "compressibility_far_wall_mid",
           "heated_wall_power", "mean_temperature", "collision_rate")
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


# ----------------------------------------------------------------------------- one run's numbers
@dataclass
class RunValues:
    """What one run directory gives the comparison: profiles by column, shape (bins,), and
    scalars by name (NaN where not measured), with the errors the run itself claims."""

    x: np.ndarray
    reachable: np.ndarray
    profiles: dict
    scalars: dict
    claimed: dict = field(default_factory=dict)


def run_values(path) -> RunValues:
    """The compared quantities of one complete run directory.

    Scalars: ``pressure_far_wall``, ``pressure_side_walls`` and ``compressibility_far_wall_mid``
    (the bulk Z) from summary.json; ``mean_pressure_xx``, the plain mean of P_xx over the bins
    at least d/2 from a wall [energy/length^2]; ``heated_wall_power``, energy injected per
    unit time over the sampling window [energy/time]; ``mean_temperature``, the mean of the
    time series after equilibration [energy]; ``collision_rate``, collisions_sampled /
    sampling_time [1/time] (NaN where the engine did not count them).
    """
    rd = RunDir(path)
    s, scene, prof, ts = rd.read_summary(), rd.read_scene(), rd.read_profiles(), rd.read_timeseries()
    t_eq, blocks = scene.run.equilibration_time, scene.run.blocks
    reach = fully_reachable(prof["reachable_fraction"])
    pxx = np.asarray(prof.get("pressure_xx", np.full(reach.shape, np.nan)), float)
    temp, temp_err = timeseries_mean(ts, "temperature", t_eq, blocks)
    eb = energy_balance(ts, t_eq, blocks)
    mb = momentum_balance(prof, s.get("pressure_far_wall"))
    def number(key: str) -> float:
        return math.nan if s.get(key) is None else float(s[key])

    scalars = {"pressure_far_wall": number("pressure_far_wall"), "pressure_side_walls": number("pressure_side_walls"),
               "mean_pressure_xx": float(np.mean(pxx[reach])) if reach.any() else math.nan,
               "compressibility_far_wall_mid": number("compressibility_far_wall_mid"),
               "heated_wall_power": number("energy_injected") / s["sampling_time"], "mean_temperature": temp,
               "collision_rate": number("collisions_sampled") / s["sampling_time"]}
    claimed = {"pressure_far_wall": number("pressure_far_wall_err"), "pressure_side_walls": number("pressure_side_walls_err"),
               "compressibility_far_wall_mid": number("compressibility_far_wall_mid_err"),
               "mean_pressure_xx": mb.get("mean_err", math.nan), "mean_temperature": temp_err,
               "heated_wall_power": eb.injected_rate_err}
    profiles = {q: np.asarray(prof[q], float) for q in PROFILES if q in prof}
    return RunValues(np.asarray(prof["x"], float), reach, profiles, scalars, claimed)


# ----------------------------------------------------------------------------- the comparison
def compare_runs(a: list[RunValues], b: list[RunValues], tolerances: dict, sampling_time: float | None = None,
                 confidence: float = CONFIDENCE) -> list[Agreement]:
    """The :class:`~granlmp.analysis.stats.agreement.Agreement` of each quantity in ``tolerances`` (in the
    order of :data:`PROFILES`, :data:`TILTS`, :data:`SCALARS`) between the runs of engine A
    (exact) and of engine B (LAMMPS), each a :class:`RunValues`; ``sampling_time`` [time] of
    one run, for the effort sentences."""
    out = []
    for q in PROFILES + tuple(TILTS) + SCALARS:
        if q not in tolerances:
            continue
        if q in PROFILES or q in TILTS:
            col = TILTS.get(q, q)
            if not all(col in r.profiles for r in a + b):
                raise SceneError(f"validate.{q}", "not in the profiles of every run; leave it out")
            mask = a[0].reachable if q == "pressure_xx" else None  # P_xx's kinetic part needs d/2 from a wall
            ag = compare_profile_runs(q, a[0].x, [r.profiles[col] for r in a], [r.profiles[col] for r in b],
                                      tolerances[q], mask=mask, confidence=confidence, sampling_time=sampling_time,
                                      tilt=q in TILTS)
        else:
            ag = compare_scalar_runs(q, [r.scalars[q] for r in a], [r.scalars[q] for r in b], tolerances[q],
                                     confidence, sampling_time=sampling_time)
        ag.labels = SHORT_LABELS
        out.append(ag)
    return out


def parse_tolerances(scene: Scene, specs) -> tuple[dict, dict]:
    """The tolerances of one validation, and where each came from ("default", "scene", "command
    line"): the defaults of what the scene measures, its [validate] table over them, and
    ``--tolerance`` specs over both ("pressure_far_wall=1%,density_ratio=0.02"; repeatable)."""
    tol = scene_tolerances(scene)
    sources = {q: "scene" if q in dict(scene.validate) else "default" for q in tol}
    for spec in specs or []:
        for item in filter(None, (i.strip() for i in spec.split(","))):
            if "=" not in item:
                raise SceneError("--tolerance", f"{item!r} is not quantity=tolerance, e.g. pressure_far_wall=1%")
            name, value = (t.strip() for t in item.split("=", 1))
            q, t = check_tolerance(scene, f"--tolerance {name}", name, value)
            tol[q], sources[q] = t, "command line"
    return tol, sources


def scene_tolerances(scene: Scene) -> dict:
    """The defaults of every quantity the scene measures, with its [validate] table over them."""
    skip = () if scene.measure.mean_free_path else NEEDS_MEAN_FREE_PATH
    return {q: t for q, t in VALIDATE_TOLERANCES.items() if q not in skip} | dict(scene.validate)


def seed_counts(seeds=None, seeds_reference=None, seeds_lammps=None) -> tuple[int, int]:
    """Seeds of the reference and of the LAMMPS engine: ``seeds`` for both (an int, or a pair),
    or each by ``seeds_reference`` and ``seeds_lammps`` (numbers or their text); at least 2,
    since the error is their scatter."""
    if isinstance(seeds, (tuple, list)):
        seeds_reference, seeds_lammps, seeds = (seeds_reference if seeds_reference is not None else seeds[0],
                                                seeds_lammps if seeds_lammps is not None else seeds[1], None)
    counts = []
    for option, own, default in (("seeds_reference", seeds_reference, DEFAULT_SEEDS_REFERENCE),
                                 ("seeds_lammps", seeds_lammps, DEFAULT_SEEDS_LAMMPS)):
        given, name = (own, f"--{option.replace('_', '-')}") if own is not None else (seeds, "--seeds")
        if given is None:
            counts.append(default)
            continue
        try:
            n = int(given)
        except (TypeError, ValueError):
            raise SceneError(name, f"{given!r} is not an integer; allowed >= 2") from None
        if n < 2:
            raise SceneError(name, f"{n}: one run has no scatter to give an error; allowed >= 2")
        counts.append(n)
    return counts[0], counts[1]


def plan(scene: Scene, out: Path, n_ref: int, n_lmp: int, n_procs: int = 1) -> dict[str, list[RunTask]]:
    """The runs by engine: seeds run.seed + k, k = 0 .. n - 1, in OUT/ENGINE_seedSEED; the
    scene's [validate] table is left out of the runs (it is no part of a run), so changing a
    tolerance reuses them."""
    base = scene.replace(validate=())
    tasks = {}
    for engine, n in (("lammps", n_lmp), ("reference", n_ref)):  # the long runs first
        tasks[engine] = []
        for k in range(n):
            seed = scene.run.seed + k
            sc = base if k == 0 else base.with_overrides({"run.seed": seed}, source="validate")
            tasks[engine].append(RunTask(f"{engine}_seed{seed}", sc, engine, out / f"{engine}_seed{seed}",
                                         n_procs=n_procs if engine == "lammps" else 1))
    return tasks


@dataclass
class Validation:
    """What :func:`validate` found: ``results`` (one :class:`Agreement` per quantity),
    ``exit_status`` (0 within, 1 outside, 4 unresolved, 3 a run failed), ``out`` (where the
    runs, report.md and figures are) and ``failed`` (keys of runs left out)."""

    results: list
    exit_status: int
    out: Path
    failed: list
    _report: "ValidationReport"

    @property
    def verdicts(self):
        """One row per quantity: quantity, difference, low, high, tolerance, verdict (relative numbers)."""
        import pandas  # only a reader of tables pays for pandas

        return pandas.DataFrame([{"quantity": r.quantity, "difference": r.relative_difference,
                                  "low": r.interval[0], "high": r.interval[1], "tolerance": r.tolerance,
                                  "verdict": r.verdict} for r in self.results])

    def report(self, path) -> Path:
        """Write the report's markdown to ``path`` (figures stay in :attr:`out`); returns the path."""
        path = Path(path)
        write_text(path, self._report.markdown())
        return path


def validate(scene, *, tolerances=None, seeds=None, seeds_reference=None, seeds_lammps=None, executor=None,
             out="runs/validate", jobs: int = 2, ranks: int = 1, quiet: bool = True, label: str | None = None
             ) -> Validation:
    """The main job: ``scene`` on both engines, several seeds each, and the verdict per quantity.

    Parameters
    ----------
    scene : Scene, str or Path
        A scene, a scene file, or a bundled scene's name (``"demo"``).
    tolerances : dict or str, optional
        Relative tolerances by quantity, ``{"pressure_far_wall": "1%"}`` or
        ``"pressure_far_wall=1%,density_ratio=0.02"``, over the scene's [validate] table and the defaults.
    seeds, seeds_reference, seeds_lammps : int, optional
        Seeds per engine (``seeds`` for both; default 16 exact, 4 LAMMPS); at least 2.
    executor : granlmp.workflows.executors.Executor, optional
        Where the runs go (default: ``jobs`` processes of this machine).
    out : str or Path
        The runs, report.md, validate.json and the figures.
    ranks : int
        MPI ranks of each LAMMPS run.
    """
    if not isinstance(scene, Scene):
        label = label or str(scene)
        scene = load_scene(scene)
    label = label or scene.name
    if isinstance(tolerances, dict):
        tolerances = [",".join(f"{q}={v}" for q, v in tolerances.items())]
    elif isinstance(tolerances, str):
        tolerances = [tolerances]
    tolerances, sources = parse_tolerances(scene, tolerances)
    n_ref, n_lmp = seed_counts(seeds, seeds_reference, seeds_lammps)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log = (lambda *a: None) if quiet else print
    t0 = time.monotonic()
    tasks = plan(scene, out, n_ref, n_lmp, ranks)
    log(f"granlmp validate: scene {scene.name!r} ({label}): {n_ref} reference and {n_lmp} LAMMPS seeds")
    summaries = run_tasks(tasks["lammps"] + tasks["reference"], jobs=jobs, log=log, executor=executor)
    failed = [t.key for ts in tasks.values() for t in ts if t.key not in summaries]
    done = {e: [t for t in tasks[e] if t.key in summaries] for e in ("reference", "lammps")}
    if failed:
        print(f"granlmp validate: runs failed: {', '.join(failed)} (see their run directories)", file=sys.stderr)
    if any(len(ts) < 2 for ts in done.values()):
        raise RunStopped("fewer than 2 complete runs of an engine: no comparison")
    values = {e: [run_values(t.out) for t in ts] for e, ts in done.items()}
    results = compare_runs(values["reference"], values["lammps"], tolerances, scene.run.sampling_time)
    balances = {e: _balances(ts, summaries) for e, ts in done.items()}
    coverage = {e: {q: error_coverage([v.scalars[q] for v in vs], [v.claimed.get(q, math.nan) for v in vs])
                    for q in CLAIMED} for e, vs in values.items()}
    pressure = mean_and_error([v.scalars["pressure_far_wall"] for v in values["reference"]])[0]
    theory = theory_curves(scene, pressure, GAMMA_PAPER, ALPHA_PAPER)
    _write_figures(out, values, results, theory)
    status = exit_status(results)
    if failed:
        status = 3
    report = ValidationReport(scene, label, results, balances, coverage,
                              {e: [summaries[t.key] for t in ts] for e, ts in done.items()}, failed,
                              theory is not None, status, sources)
    write_json(out / "validate.json", report.to_json() | {"wall_time_s": time.monotonic() - t0})
    write_text(out / "report.md", report.markdown())
    log(report.verdict_table())
    log(f"granlmp validate: {resolution_sentence(results)} (exit status {status}); report in {out / 'report.md'}")
    return Validation(results, status, out, failed, report)


def theory_curves(scene, pressure: float | None, gamma: float, alpha: float) -> dict | None:
    """The paper's density equation for this scene: {column: (x, y)}, or None if unsolvable.

    The temperature follows from the equation of state (eq. pressgen) at the measured
    far-wall pressure.
    """
    s = scene.system
    sol = hydro.solve(s.n_particles, s.width, s.length, s.restitution, gamma, alpha, grid=401)
    if not sol.success:
        return None
    curves = {"density_ratio": (sol.x, sol.density_ratio)}
    if pressure and pressure > 0:
        curves["temperature"] = (sol.x, sol.temperature(pressure=pressure))
    return curves


# ----------------------------------------------------------------------------- balances
def _balances(tasks: list[RunTask], summaries: dict) -> dict:
    """Energy and momentum balance of each run of one engine, and their means over the seeds.

    Energy: (injected - dissipated) / injected over the sampling window; a steady state has
    zero.  Momentum: (mean P_xx - far-wall pressure) / far-wall pressure, zero by the
    momentum balance; chi2 / dof of P_xx(x) about its mean with the run's block errors
    (flatness).  The error of each mean is the scatter over the seeds.
    """
    energy, bookkeeping, largest, momentum, chi2 = [], [], 0.0, [], []
    for t in tasks:
        rd = RunDir(t.out)
        sc, prof = rd.read_scene(), rd.read_profiles()
        eb = energy_balance(rd.read_timeseries(), sc.run.equilibration_time, sc.run.blocks)
        energy.append(eb.relative_imbalance)
        bookkeeping.append(abs(eb.bookkeeping_error))
        largest = max(largest, abs(eb.deviation))
        mb = momentum_balance(prof, summaries[t.key].get("pressure_far_wall"))
        if mb.get("available"):
            momentum.append(mb["relative_difference_far_wall"])
            chi2.append(mb["chi2"] / mb["dof"])
    e, e_err, n = mean_and_error(energy)
    m, m_err, nm = mean_and_error(momentum)
    return {"energy_relative_imbalance": e, "energy_relative_imbalance_err": e_err, "runs": n,
            "energy_largest_block_deviation": largest, "bookkeeping_largest": max(bookkeeping),
            "momentum_relative_difference": m, "momentum_relative_difference_err": m_err, "momentum_runs": nm,
            "momentum_chi2_dof_mean": float(np.mean(chi2)) if chi2 else math.nan}


# ----------------------------------------------------------------------------- figures
def _mean_profiles(values: list[RunValues]) -> dict:
    """Each profile's mean over the seeds and its standard error (their scatter / sqrt(n))."""
    out = {"x": values[0].x}
    for q in values[0].profiles:
        stack = np.array([v.profiles[q] for v in values])
        out[q] = np.nanmean(stack, axis=0)
        out[f"{q}_err"] = np.nanstd(stack, axis=0, ddof=1) / np.sqrt(np.isfinite(stack).sum(axis=0))
    return out


def _write_figures(out: Path, values: dict, results: list[Agreement], theory: dict | None) -> None:
    """profiles.png (both engines' seed-mean profiles, the theory where solved) and
    deviations.png (each relative difference with its interval against its tolerance band)."""
    means = {ENGINE_LABELS[e]: _mean_profiles(v) for e, v in values.items()}
    quantities = [q for q in PROFILES if all(q in m and np.isfinite(m[q]).any() for m in means.values())]
    with np.errstate(invalid="ignore"):
        fig = profile_figure(means, quantities, theory, theory_label=f"eq. zgen, gamma={GAMMA_PAPER}, alpha={ALPHA_PAPER}")
    save_figure(fig, out / "profiles.png")
    # a tilt is one number: drawn with the scalars
    fig = agreement_figure([dataclasses.replace(r, bins=None) if r.quantity in TILTS else r for r in results],
                           labels=SHORT_LABELS)
    save_figure(fig, out / "deviations.png")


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
                3: "a run failed; the verdicts cover the runs that completed"}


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

    def to_json(self) -> dict:
        return {"scene": self.scene.name, "status": self.status, "verdicts": resolution_sentence(self.results),
                "agreements": [r.to_dict() for r in self.results],
                "tolerances": {r.quantity: r.tolerance for r in self.results}, "tolerance_sources": self.sources,
                "seeds": {e: [s.get("seed") for s in ss] for e, ss in self.summaries.items()},
                "failed_runs": self.failed, "balances": self.balances, "per_run_error_coverage": self.coverage,
                "summaries": self.summaries}

    def verdict_table(self) -> str:
        """The lead table: quantity, both engines' means, D with its interval, tolerance, verdict."""
        lines = table_head("quantity", "exact engine", "LAMMPS", f"difference D ({100 * CONFIDENCE:.0f}% interval)",
                           "tolerance", "verdict")
        for r in self.results:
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
                 f"**Verdict: {STATUS_WORDS[self.status]}** ({resolution_sentence(self.results)}; exit status "
                 f"{self.status}).", "",
                 "D = (LAMMPS - exact) / exact. Each engine's value is the mean over its runs, its error the scatter "
                 f"between the runs (s / sqrt(n)); the {100 * CONFIDENCE:.0f}% interval of D uses Student's t with "
                 "Welch's degrees of freedom. *within*: the whole interval inside ± the tolerance (two one-sided "
                 f"tests at {100 * (1 - CONFIDENCE) / 2:.0f}%); *outside*: the whole interval beyond it; *unresolved*: "
                 "the interval straddles it, and the effort that would decide is given. A profile is compared by "
                 "the weighted mean over its bins formed in each run (bins of one run are correlated, so they "
                 "count once), so its engine columns hold that mean of q / (the exact engine's mean profile), 1 for "
                 "the exact engine, and the tilt's the slope of that ratio across the box, 0 for the exact engine; "
                 "bin by bin below. docs/validation.md says what each tolerance rests on.", "",
                 self.verdict_table(), "", "![deviations](deviations.png)", "",
                 "deviations.png: D per bin of each profile (error bars: one standard error of the bin), its "
                 "weighted mean with its interval (band), the tolerance (dashed); last panel the scalars.", ""]
        lines += self._tolerances() + self._bins() + ["![profiles](profiles.png)", ""]
        lines += self._coverage() + self._balances() + self._runs()
        if self.have_theory:
            lines += ["The solid line in the density panel is the paper's density equation (eq. zgen with "
                      f"bcnorm) for this scene with the paper's gamma = {GAMMA_PAPER:g} and alpha = {ALPHA_PAPER:g}; "
                      "in the temperature panel the equation of state (eq. pressgen) at the exact engine's "
                      "far-wall pressure.", ""]
        return "\n".join(lines)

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
        return lines + ["", f"Python {platform.python_version()} on {platform.machine()}.", ""]
