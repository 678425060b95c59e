"""``granlmp validate``: the main job (docs/validation.md says what each step rests on).

Runs one scene (the demo by default) on both engines, several seeds each (``run.seed + k``;
finished runs reused, interrupted ones resumed), tests that each engine's seeds are one
population (:mod:`granlmp.analysis.stats.outliers`), and says quantity by quantity how far
LAMMPS is from the exact engine: D = (LAMMPS - exact) / exact with its 90% interval from the
seed scatter against a tolerance, ``within``, ``outside`` or ``unresolved``
(:mod:`granlmp.analysis.stats.agreement`).  Writes ``report.md``, ``validate.json`` and figures.

With ``budget`` (``--budget 30m``): the seeds come in looks on a fixed schedule
(:func:`granlmp.analysis.stats.sequential.schedule`) from the fixed design's seeds, each look's
intervals corrected for the repeated looks (Bonferroni, as ``granlmp tradeoff``; two thirds of
the 10% error rate at the first look, :data:`FIRST_SHARE`); it stops once every quantity is resolved, when the
looks are spent or when the next look would overrun the budget (finished runs are kept, and a
second call with the same OUT goes on from them).

Exit status: 0 every quantity within its tolerance; 1 any outside; 4 none outside but some
unresolved at this effort; 5 not one state (an engine's seeds hold an outlier, e.g. a seed that
clustered; the report gives the verdicts with and without it); 2 bad input; 3 a run failed.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granlmp.analysis.theory import hydro
from granlmp.analysis.stats.agreement import (CONFIDENCE, Agreement, compare_profile_runs, compare_scalar_runs, error_coverage,
                                exit_status, mean_and_error, resolution_sentence)
from granlmp.analysis.stats.balance import energy_balance
from granlmp.analysis.stats import sequential
from granlmp.analysis.stats.outliers import one_state, seed_diagnostics
from granlmp.analysis.stats.steady import timeseries_mean
from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER
from granlmp.analysis.plots import agreement_figure, profile_figure, save_figure
from granlmp.analysis.measure.stress import momentum_balance
from granlmp.errors import RunStopped
from granlmp.lammps import RunError, time_step
from granlmp.rundir import RunDir, write_json, write_text
from granlmp.runs import verify_run
from granlmp.scene import NEEDS_MEAN_FREE_PATH, VALIDATE_TOLERANCES, Scene, SceneError, check_tolerance, load_scene
from granlmp.workflows.runner import RunTask, progress_log, run_state, run_tasks
from granlmp.workflows.validate_report import (CLAIMED, DESCRIPTIONS, NOT_ONE_STATE, TILTS,  # noqa: F401 (re-exported)
                                              ValidationReport)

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
#: Scalars compared, one number per run (:func:`run_values`).
SCALARS = ("pressure_far_wall", "pressure_side_walls", "mean_pressure_xx", "compressibility_far_wall_mid",
           "heated_wall_power", "mean_temperature", "collision_rate")
#: The profiles' axis labels in profiles.png, in words with units (reduced: d, T_w, m = 1).
FIGURE_LABELS = {"density_ratio": r"density $\rho/\rho_c$", "temperature": r"temperature $T$ [$T_w$]",
                 "temperature_plus": r"$T_+$, from $v_x > 0$ [$T_w$]", "temperature_minus": r"$T_-$, from $v_x < 0$ [$T_w$]",
                 "mean_free_path": r"mean free path $l$ [$d$]", "pressure_xx": r"$P_{xx}$, kinetic + collisional [$T_w/d^2$]"}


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
    """The compared quantities of one complete run directory.  Scalars: the wall pressures and
    the bulk Z from summary.json; ``mean_pressure_xx``, the mean of P_xx over the bins d/2 from
    a wall [energy/length^2]; ``heated_wall_power`` [energy/time]; ``mean_temperature`` of the
    time series after equilibration [energy]; ``collision_rate`` [1/time] (NaN if not counted)."""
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
    ``exit_status`` (0 within, 1 outside, 4 unresolved, 5 not one state, 3 a run failed), ``out``
    (where the runs, report.md and figures are), ``failed`` (keys of runs left out),
    ``outliers`` (the seeds left out of ``results_without``, by engine) and ``results_without``
    (the verdicts without them; None when every engine's seeds are one population)."""

    results: list
    exit_status: int
    out: Path
    failed: list
    _report: "ValidationReport"
    outliers: dict = field(default_factory=dict)
    results_without: list | None = None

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
             out="runs/validate", jobs: int = 2, ranks: int = 1, quiet: bool = True, label: str | None = None,
             trust_edited: bool = False, budget=None, max_looks: int | None = None) -> Validation:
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
    trust_edited : bool
        Use complete runs without checking their outputs against their manifests (the report says so).
    budget : str or float, optional
        Wall time for all the runs (``"45s"``, ``"30m"``, ``"2h"`` or seconds): the sequential
        stopping of :func:`sequential_runs`; the seeds (default 12 exact, 3 LAMMPS) are then the
        first look's.  None: the fixed seeds.
    max_looks : int, optional
        Looks of the sequential stopping (default :data:`MAX_LOOKS`).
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
    budget_s, seq = None, None
    if budget is not None:
        budget_s = check_budget(scene, budget)
        if seeds is None and seeds_reference is None and seeds_lammps is None:
            n_ref, n_lmp = SEQUENTIAL_FIRST
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log, answer = ((lambda *a: None),) * 2 if quiet else (progress_log, print)  # progress on stderr, the answer on stdout
    t0 = time.monotonic()
    if budget_s is None:
        tasks = plan(scene, out, n_ref, n_lmp, ranks)
        log(f"granlmp validate: scene {scene.name!r} ({label}): {n_ref} reference and {n_lmp} LAMMPS seeds")
        summaries = run_tasks(tasks["lammps"] + tasks["reference"], jobs=jobs, log=log, executor=executor,
                              progress=not quiet)
    else:
        looks = int(max_looks or MAX_LOOKS)
        log(f"granlmp validate: scene {scene.name!r} ({label}): seeds in up to {looks} looks from {n_ref} "
            f"reference and {n_lmp} LAMMPS, within a budget of {budget_s:g} s")
        tasks, summaries, seq = sequential_runs(scene, out, tolerances, (n_ref, n_lmp), looks, budget_s, t0,
                                                jobs=jobs, ranks=ranks, executor=executor, log=log,
                                                progress=not quiet)
    compare = _comparer(seq, scene.run.sampling_time)
    failed = [t.key for ts in tasks.values() for t in ts if t.key not in summaries]
    done = {e: [t for t in tasks[e] if t.key in summaries] for e in ("reference", "lammps")}
    for t in (t for ts in done.values() for t in ts if not trust_edited):
        verify_run(RunDir(t.out))  # its outputs are the ones its manifest lists, unedited (one line if not)
    if failed:
        print(f"granlmp validate: runs failed: {', '.join(failed)} (see their run directories)", file=sys.stderr)
    if any(len(ts) < 2 for ts in done.values()):
        raise RunStopped("fewer than 2 complete runs of an engine: no comparison")
    values = {e: [run_values(t.out) for t in ts] for e, ts in done.items()}
    results = compare(values["reference"], values["lammps"], tolerances)
    diagnostics = {e: [seed_diagnostics(summaries[t.key]) for t in ts] for e, ts in done.items()}
    states = {e: one_state(d) for e, d in diagnostics.items()}
    outliers = {e: [diagnostics[e][i]["seed"] for i in st.outliers] for e, st in states.items()}
    kept = {e: [v for v, d in zip(vs, diagnostics[e]) if d["seed"] not in outliers[e]] for e, vs in values.items()}
    without = None
    if any(outliers.values()) and all(len(v) >= 2 for v in kept.values()):
        without = compare(kept["reference"], kept["lammps"], tolerances)
    balances = {e: _balances(ts, summaries) for e, ts in done.items()}
    coverage = {e: {q: error_coverage([v.scalars[q] for v in vs], [v.claimed.get(q, math.nan) for v in vs])
                    for q in CLAIMED} for e, vs in values.items()}
    pressure = mean_and_error([v.scalars["pressure_far_wall"] for v in values["reference"]])[0]
    theory = theory_curves(scene, pressure, GAMMA_PAPER, ALPHA_PAPER)
    _write_figures(out, values, results, theory)
    status = NOT_ONE_STATE if any(outliers.values()) else exit_status(results)
    if failed:
        status = 3
    report = ValidationReport(scene, label, results, balances, coverage,
                              {e: [summaries[t.key] for t in ts] for e, ts in done.items()}, failed,
                              theory is not None, status, sources, diagnostics, states, without,
                              verified=not trust_edited, sequential=seq)
    write_json(out / "validate.json", report.to_json() | {"wall_time_s": time.monotonic() - t0})
    write_text(out / "report.md", report.markdown())
    answer(report.verdict_table())
    for line in report.outlier_sentences():
        answer(f"granlmp validate: not one state: {line}")
    answer(f"granlmp validate: {resolution_sentence(results)} (exit status {status}); report in {out / 'report.md'}")
    return Validation(results, status, out, failed, report, outliers, without)


# ----------------------------------------------------------------------------- --budget
#: the first look of the sequential stopping (reference, LAMMPS seeds): the fixed design's seeds.  An
#: earlier look cannot decide the demo: at 3 LAMMPS seeds Welch's dof is bounded by 2, and any valid
#: correction leaves the demo's tightest intervals (tilt, Z, side-wall pressure) wider than their
#: tolerances (docs/validation.md, "Sequential stopping")
SEQUENTIAL_FIRST = (DEFAULT_SEEDS_REFERENCE, DEFAULT_SEEDS_LAMMPS)
#: looks of ``validate --budget`` (read at the call): the first and up to three more, each 2 LAMMPS seeds
MAX_LOOKS = 4
#: share of the error rate spent at the first look (the fixed design's seeds): 2/3 gives it 93.3%, on
#: which the demo's 14 quantities resolve as they do at the fixed design's 90% (the tightest, the
#: density tilt, at 0.93 of its tolerance on the committed docs/demo runs; at an equal split, 97.5%,
#: 7 of them would not); the other third over the later looks (98.9% each at 4 looks)
FIRST_SHARE = 2.0 / 3.0


#: the least wall time of one LAMMPS run [s] (its instance's start, measured 0.35 s at N = 40),
#: and an upper bound of its speed [atom-steps/s] (benchmarks/results/lammps.md: at most 40 M)
LAMMPS_START_S, FAST_ATOM_STEPS = 0.2, 1e8


def lammps_atom_steps(scene: Scene) -> float:
    """Atom-steps of one LAMMPS run of ``scene`` (equilibration and sampling at its time step)."""
    return scene.system.n_particles * (scene.run.equilibration_time + scene.run.sampling_time) / time_step(scene).dt


def check_budget(scene: Scene, budget) -> float:
    """The budget [s] of ``--budget`` (a duration, :func:`granlmp.analysis.stats.sequential.parse_duration`),
    at least the least one LAMMPS run of the scene can take (its start and its atom-steps at
    :data:`FAST_ATOM_STEPS`; the exact engine's run is far cheaper)."""
    budget_s = sequential.parse_duration(budget, "--budget")
    try:
        least = LAMMPS_START_S + lammps_atom_steps(scene) / FAST_ATOM_STEPS
    except RunError:  # LAMMPS refuses the scene: its run says so
        return budget_s
    if budget_s < least:
        raise SceneError("--budget", f"{budget_s:g} s is less than one run of each engine can take (a LAMMPS run of "
                         f"this scene at least {least:.3g} s); allowed more")
    return budget_s


def _makespan(costs: list[float], jobs: int) -> float:
    """Wall time [s] of runs of these costs on ``jobs`` slots, each to the first free slot in turn."""
    slots = [0.0] * max(int(jobs), 1)
    for c in costs:
        slots[slots.index(min(slots))] += c
    return max(slots)


def sequential_runs(scene: Scene, out: Path, tolerances: dict, first: tuple[int, int], max_looks: int,
                    budget_s: float, t0: float, *, jobs: int = 2, ranks: int = 1, executor=None, log=print,
                    progress: bool = False) -> tuple[dict, dict, dict]:
    """The runs of ``validate --budget``: one run of each engine (their cost), then the looks of
    :func:`~granlmp.analysis.stats.sequential.schedule` from ``first``; at each, every quantity's
    verdict at the looks' corrected confidence, stopping once all are resolved, when the looks
    are spent, or when the next look's runs (at the measured cost per run) would overrun
    ``budget_s`` after the time since ``t0``: then the runs of it that fit are made and kept
    for a later call, and the verdicts are the last complete look's.  Returns the tasks of that
    look by engine, the summaries by key and what the search did."""
    points = sequential.schedule(first[0], first[1], max_looks)
    levels = sequential.look_confidences(max_looks, first_share=FIRST_SHARE)
    summaries = run_tasks(_flat(plan(scene, out, 1, 1, ranks)), jobs=jobs, log=log, executor=executor)
    looked, results, stop, made = None, None, "looks spent", 0
    for j, (n_ref, n_lmp) in enumerate(points):
        tasks = plan(scene, out, n_ref, n_lmp, ranks)
        todo = [t for t in _flat(tasks) if t.key not in summaries and run_state(t) != "complete"]
        cost = {e: float(np.median([s["wall_time_s"] for k, s in summaries.items() if k.startswith(e + "_")] or [0.0]))
                for e in ("lammps", "reference")}
        left = budget_s - (time.monotonic() - t0)
        if _makespan([cost[t.engine] for t in todo], jobs) > left:
            fit = [t for i, t in enumerate(todo) if _makespan([cost[u.engine] for u in todo[:i + 1]], jobs) <= left]
            if fit:
                summaries.update(run_tasks(fit, jobs=jobs, log=log, executor=executor))
            stop = "budget"
            break
        summaries.update(run_tasks(_flat(tasks), jobs=jobs, log=log, executor=executor, progress=progress))
        if any(t.key not in summaries for t in _flat(tasks)):
            looked, made, stop = tasks, j + 1, "a run failed"
            break
        looked, made = tasks, j + 1
        values = {e: [run_values(t.out) for t in ts] for e, ts in tasks.items()}
        results = [sequential.corrected_agreement(a, max_looks, sampling_time=scene.run.sampling_time, level=levels[j])
                   for a in compare_runs(values["reference"], values["lammps"], tolerances)]
        log(f"look {j + 1}: {n_ref} reference and {n_lmp} LAMMPS runs: {resolution_sentence(results)}")
        if sequential.all_resolved(results):
            stop = "resolved"
            break
    if looked is None:
        n_ref, n_lmp = points[0]
        raise RunStopped(f"--budget {budget_s:g} s was spent before the first look ({n_ref} reference and {n_lmp} "
                         f"LAMMPS runs); the {len(summaries)} finished runs are kept in {out}: a second call with "
                         "the same --out goes on from them")
    info = {"budget_s": budget_s, "max_looks": max_looks, "looks": made, "stopped_by": stop,
            "confidence_per_look": levels[made - 1], "confidences": levels, "first_share": FIRST_SHARE,
            "schedule": [list(p) for p in points],
            "runs_compared": {e: len(ts) for e, ts in looked.items()},
            "runs_kept_for_later": sorted(k for k in summaries if k not in {t.key for t in _flat(looked)})}
    return looked, summaries, info


def _flat(tasks: dict) -> list[RunTask]:
    return tasks["lammps"] + tasks["reference"]


def _comparer(seq: dict | None, sampling_time: float):
    """compare_runs at validate's 90%, or at the sequential looks' corrected confidence."""
    def compare(a, b, tolerances):
        results = compare_runs(a, b, tolerances, sampling_time)
        if seq is None:
            return results
        return [sequential.corrected_agreement(r, seq["max_looks"], sampling_time=sampling_time,
                                               level=seq["confidence_per_look"]) for r in results]
    return compare


def theory_curves(scene, pressure: float | None, gamma: float, alpha: float) -> dict | None:
    """The paper's density equation for this scene, and the temperature from the equation of
    state (eq. pressgen) at the measured far-wall pressure: {column: (x, y)}; None if unsolvable."""
    s = scene.system
    sol = hydro.solve(s.n_particles, s.width, s.length, s.restitution, gamma, alpha, grid=401, domain="centres")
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
    deviations.png (each relative difference with its interval against its tolerance band),
    their axes labelled in words with units (:data:`FIGURE_LABELS`, :data:`DESCRIPTIONS`)."""
    means = {ENGINE_LABELS[e]: _mean_profiles(v) for e, v in values.items()}
    quantities = [q for q in PROFILES if all(q in m and np.isfinite(m[q]).any() for m in means.values())]
    with np.errstate(invalid="ignore"):
        fig = profile_figure(means, quantities, theory, theory_label=f"eq. zgen, gamma={GAMMA_PAPER}, alpha={ALPHA_PAPER}")
    for ax, q in zip(fig.axes, quantities):
        ax.set_ylabel(FIGURE_LABELS.get(q, DESCRIPTIONS.get(q, q)))
    save_figure(fig, out / "profiles.png")
    drawn = [dataclasses.replace(r, bins=None) if r.quantity in TILTS else r for r in results]  # a tilt is one number
    fig = agreement_figure(drawn, labels=SHORT_LABELS)
    panels = [r.quantity for r in drawn if r.bins is not None and "largest_deviation" in r.bins]
    for ax, q in zip(fig.axes, panels):
        ax.set_ylabel(f"D of the {DESCRIPTIONS.get(q, q)} [%]")
    if len(fig.axes) > len(panels) and len(panels) < len(drawn):  # the scalars' panel
        fig.axes[len(panels)].set_yticklabels([DESCRIPTIONS.get(r.quantity, r.quantity) for r in drawn
                                               if r.bins is None])
    save_figure(fig, out / "deviations.png")
