"""``granlmp tradeoff``: LAMMPS speed against accuracy, measured against the exact engine.

With ``--tolerance`` or ``--budget``: the cheapest LAMMPS setting within the tolerances, decided
within the budget (:mod:`granlmp.workflows.tradeoff_answer`).

Without them, the fixed grid: the reference run and K - 1 other seeds (their mean is the
reference profile, their scatter sigma_i the noise of one run at this effort; block errors are
not used, and their check against the seed scatter is reported), the TC scan, and each
LAMMPS setting of the grid (with ``--lammps-seeds`` seeds).  Per LAMMPS run and quantity:
``max_abs_z`` (Welch z per bin against Bonferroni's ``z_bound`` at family-wise level 1e-3),
``chi2_dof``, ``rel`` (mean |relative difference|; the same statistic of one reference seed
against the others is the ``noise floor``), ``sys`` (the noise-corrected rms relative
difference, :func:`granlmp.analysis.stats.ensemble.profile_errors`), and validate's D with its
90% interval (columns ``D``, ``D_lo``, ``D_hi``; a single LAMMPS run takes the reference
seeds' scatter as its error; the density by its tilt), whose settings table gives the
cheapest setting *within* 1% / 3% / 10% or says "unresolved at this effort".  Also: the
compiled against interpreted speed of the reference engine, and the wall time each engine
needs for a 1% density profile.  Outputs in ``--out``: ``tradeoff.csv``, ``tradeoff.png``,
``tradeoff.md``, ``tradeoff.json`` (tables: :mod:`granlmp.workflows.tradeoff_report`; grid and
quantities: :mod:`granlmp.workflows.tradeoff_grid`).  Runs go to ``--runs`` (default OUT/runs).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granlmp.analysis.stats.agreement import compare_profile_runs
from granlmp.analysis.stats.ensemble import Ensemble, wall_time_for_error
from granlmp.analysis.measure.bins import fully_reachable
from granlmp.lammps import effective_restitution
from granlmp.errors import RunStopped
from granlmp.rundir import RunDir, write_json, write_text
from granlmp.scene import Scene, SceneError, load_scene
from granlmp.workflows.executors import in_fresh_process
from granlmp.workflows.runner import RunTask, run_one, run_state, run_tasks
from granlmp.workflows.tradeoff_grid import (GRID_FULL, GRID_QUICK, LAMMPS_SEED_OFFSET, QUANTITIES,
                                             SEEDS_FULL, SEEDS_QUICK, SPEED_RUN_EVENTS, SPEED_RUN_MAX_TIME,
                                             SPEED_RUN_SAMPLES, TARGET_DENSITY_ERROR, TC_FULL, TC_QUICK,
                                             Setting, parse_settings)
from granlmp.workflows.tradeoff_answer import _refusal, answer
from granlmp.workflows.tradeoff_figure import grid_figure
from granlmp.workflows.tradeoff_report import Measurement, tables, write_csv

#: the error columns of every row, per quantity
ERROR_COLUMNS = ("max_abs_z", "chi2_dof", "rel", "sys")
#: the agreement columns, per quantity: D = (run - reference) / reference, the per-run weighted
#: mean over bins (the density: its tilt; granlmp.analysis.stats.agreement.compare_profile_runs), and its 90% interval
AGREEMENT_COLUMNS = ("D", "D_lo", "D_hi")


# ----------------------------------------------------------------------------- the plan
@dataclass
class TradeoffOptions:
    """What a user asks ``granlmp tradeoff`` for (each a command-line option of the same name)."""

    scene: str
    out: Path
    quick: bool = False
    runs: Path | None = None
    jobs: int = 2
    seeds: int | None = None
    lammps_seeds: int | None = None
    settings: str | None = None
    quiet: bool = True
    #: the answer (:func:`answer`): --tolerance specs and --budget; either
    #: one given asks for it instead of the fixed grid
    tolerance: list | str | None = None
    budget: str | float | None = None
    #: the answer's reference seeds at the least and looks per candidate (tests make them small)
    reference_seeds: int | None = None
    max_looks: int | None = None


@dataclass
class Options:
    """The measurement's choices: LAMMPS settings, TC times, extra reference seeds, LAMMPS seeds."""

    quick: bool
    grid: list[Setting]
    tcs: tuple[float, ...]
    n_seeds: int
    lammps_seeds: int

    @classmethod
    def from_options(cls, opts: TradeoffOptions) -> "Options":
        quick = bool(opts.quick)
        grid = [Setting(*g) for g in (GRID_QUICK if quick else GRID_FULL)]
        if opts.settings is not None:
            grid = parse_settings(opts.settings)
        n_seeds = SEEDS_QUICK if quick else SEEDS_FULL
        if opts.seeds:
            if opts.seeds < 3:
                raise SceneError("--seeds", f"{opts.seeds} is too few for the seed scatter; allowed >= 3")
            n_seeds = opts.seeds - 1
        return cls(quick, grid, TC_QUICK if quick else TC_FULL, n_seeds, int(opts.lammps_seeds or 1))


@dataclass
class Plan:
    """Every run of one measurement: the tasks, every scene by key, the settings LAMMPS refuses."""

    tasks: list[RunTask]
    scenes: dict[str, Scene]
    refused: dict[str, str]


def plan(scene: Scene, runs_dir: Path, opt: Options) -> Plan:
    """The reference run and its other seeds, the TC scan, and each LAMMPS setting (with its seeds)."""
    p = Plan([RunTask("reference", scene, "reference", runs_dir / "reference")], {"reference": scene}, {})

    def add(key: str, sc: Scene, engine: str) -> None:
        p.scenes[key] = sc
        p.tasks.append(RunTask(key, sc, engine, runs_dir / key))

    for k in range(1, opt.n_seeds + 1):
        add(f"reference_seed{k + 1}", scene.with_overrides({"run.seed": scene.run.seed + k}, source="tradeoff"),
            "reference")
    for tc in opt.tcs:
        add(f"reference_tc{tc:g}", scene.with_overrides({"reference.tc": float(tc)}, source="tradeoff"), "reference")
    for s in opt.grid:
        sc = scene.with_overrides(s.overrides(), source="tradeoff")
        msg = _refusal(sc)
        if msg:
            p.scenes[s.key] = sc
            p.refused[s.key] = msg
            continue
        add(s.key, sc, "lammps")
        for j in range(1, opt.lammps_seeds):
            add(f"{s.key}_seed{j + 1}",
                sc.with_overrides({"run.seed": scene.run.seed + LAMMPS_SEED_OFFSET + j}, source="tradeoff"),
                "lammps")
    return p


# ----------------------------------------------------------------------------- the speed runs
def _speed_scene(scene: Scene, events_per_time: float | None = None) -> Scene:
    """The short run of the speed comparison: from t = 0, about SPEED_RUN_EVENTS events.

    ``events_per_time`` (from the reference run) sets its length; 40 samples only, so that
    the sampling in Python does not dominate the interpreted run's wall time.
    """
    t = SPEED_RUN_SAMPLES * scene.run.sample_interval
    if events_per_time:
        t = min(max(t, SPEED_RUN_EVENTS / events_per_time), SPEED_RUN_MAX_TIME)
    return scene.with_overrides({"run.equilibration_time": 0.0, "run.sampling_time": t,
                                 "run.sample_interval": t / SPEED_RUN_SAMPLES, "run.blocks": 2},
                                source="tradeoff")


def _speed_run(scene: Scene, out: Path, interpreted: bool) -> dict:
    """A short reference run in a fresh process of its own, compiled or with NUMBA_DISABLE_JIT=1."""
    task = RunTask("speed", scene, "reference", out)
    if run_state(task) == "complete":
        summary = RunDir(out).read_summary()
        if summary.get("compiled") == (not interpreted):
            return summary
    out.parent.mkdir(parents=True, exist_ok=True)
    env = {"NUMBA_DISABLE_JIT": "1" if interpreted else None}  # numba reads it when the process imports it
    outcome = in_fresh_process(run_one, dataclasses.replace(task, fresh=True), env=env)
    if outcome.returncode != 0:
        raise RunStopped(f"speed run failed: {outcome.message}")
    return RunDir(out).read_summary()


def _speed(scene: Scene, reference_summary: dict, runs_dir: Path) -> dict:
    """The compiled and the interpreted speed run, each a dict of its wall time and kernel rates."""
    short = _speed_scene(scene, reference_summary["events"] / reference_summary["simulated_time"])
    speed = {}
    for name, interp in (("compiled", False), ("interpreted", True)):
        sm = _speed_run(short, runs_dir / f"speed_{name}", interp)
        speed[name] = {"wall_time_s": sm["wall_time_s"], "simulated_time": sm["simulated_time"],
                       "kernel_seconds": sm.get("kernel_seconds"), "collisions": sm.get("collisions"),
                       "events": sm.get("events"),
                       "kernel_collisions_per_second": sm.get("kernel_collisions_per_second"),
                       "kernel_events_per_second": (sm["events"] / sm["kernel_seconds"]
                                                    if sm.get("kernel_seconds") else math.nan),
                       "compiled": sm.get("compiled")}
    return speed


# ----------------------------------------------------------------------------- the rows
def _row(key: str, engine: str, scene: Scene, **extra) -> dict:
    row = {"key": key, "engine": engine, "normal_model": "", "stiffness": math.nan,
           "steps_per_contact": math.nan, "tc": math.nan, "seed": scene.run.seed, "status": "",
           "message": "", "wall_time_s": math.nan, "atom_steps_per_second": math.nan,
           "collisions_per_second": math.nan, "timestep": math.nan, "max_overlap": math.nan,
           "restitution_effective": math.nan, "restitution_relative_error": math.nan,
           "tc_collision_fraction": math.nan, "wall_for_1pct_density_s": math.nan, "lammps_seeds": 0}
    for q in QUANTITIES:
        for m in ERROR_COLUMNS + AGREEMENT_COLUMNS:
            row[f"{q}_{m}"] = math.nan
    row.update(extra)
    return row


def _fill_agreement(row: dict, reference: list[dict], members: list[dict], sampling_time: float) -> None:
    """D of each quantity of ``members`` (one run, or a setting's seeds) against the reference
    seeds, with its 90% interval: the verdicts of ``granlmp validate`` (granlmp.analysis.stats.agreement).
    A single run takes the reference seeds' scatter between runs as its own (same scene, same
    effort).  P_xx is compared d/2 or more from the walls; the density, whose level the
    normalisation to N fixes, by its tilt across the box (validate's ``density_tilt``)."""
    reach = fully_reachable(reference[0]["reachable_fraction"])
    for q in QUANTITIES:
        ag = compare_profile_runs(q, reference[0]["x"], [p[q] for p in reference], [m[q] for m in members],
                                  tolerance=1.0, mask=reach if q == "pressure_xx" else None,
                                  borrow_scatter=len(members) < 2, sampling_time=sampling_time,
                                  tilt=q == "density_ratio")
        row[f"{q}_D"], (row[f"{q}_D_lo"], row[f"{q}_D_hi"]) = ag.relative_difference, ag.interval


def _fill_errors(row: dict, profiles: dict, ens: Ensemble, leave_out: int | None = None,
                 n_runs: int = 1) -> None:
    for q in QUANTITIES:
        e = ens.errors(profiles, q, leave_out, n_runs)
        for m in ERROR_COLUMNS:
            row[f"{q}_{m}"] = e[m]
        row[f"{q}_z_bound"] = e["z_bound"]


def _wall_for_1pct_density(summary: dict, scene: Scene, sigma_density: float) -> float:
    return wall_time_for_error(summary["wall_time_s"], scene.run.equilibration_time, scene.run.sampling_time,
                               sigma_density, TARGET_DENSITY_ERROR)


@dataclass
class _Done:
    """What the runs left: their directory, scenes and summaries by key, and failure messages."""

    runs_dir: Path
    scenes: dict[str, Scene]
    summaries: dict[str, dict]
    failures: dict[str, str]

    def profiles(self, key: str) -> dict:
        return RunDir(self.runs_dir / key).read_profiles()

    def failure(self, key: str) -> str:
        return self.failures.get(key, "failed")


def _reference_rows(done: _Done, scene: Scene, n_seeds: int) -> tuple[list[dict], Ensemble, dict]:
    """The reference row and one row per other seed; the seed ensemble; the noise floor.

    The K seeds' mean is the reference profile, their scatter the noise of one run at this
    effort (module docstring); each seed's row is its leave-one-out error against the others.
    """
    seed_keys = ["reference"] + [f"reference_seed{k + 1}" for k in range(1, n_seeds + 1)
                                 if f"reference_seed{k + 1}" in done.summaries]
    seed_profiles = [done.profiles(k) for k in seed_keys]
    ens = Ensemble(seed_profiles)
    ref_sum = done.summaries["reference"]
    sigma_density = ens.mean_relative_sigma("density_ratio")
    ref_row = _row("reference", "reference", scene, status=ref_sum["status"],
                   wall_time_s=ref_sum["wall_time_s"], tc=scene.reference.tc,
                   collisions_per_second=ref_sum.get("collisions_per_second", math.nan),
                   tc_collision_fraction=ref_sum.get("tc_collisions_sampled", 0) /
                   max(ref_sum.get("collisions_sampled", 0), 1),
                   wall_for_1pct_density_s=_wall_for_1pct_density(ref_sum, scene, sigma_density))
    rows = [ref_row]
    floor = {q: [] for q in QUANTITIES}
    for j, key in enumerate(seed_keys):
        s = done.summaries[key]
        row = _row(key, "reference", done.scenes[key], status=s["status"], wall_time_s=s["wall_time_s"],
                   tc=scene.reference.tc, collisions_per_second=s.get("collisions_per_second", math.nan))
        _fill_errors(row, seed_profiles[j], ens, leave_out=j)
        _fill_agreement(row, seed_profiles[:j] + seed_profiles[j + 1:], [seed_profiles[j]], scene.run.sampling_time)
        if j:
            rows.append(row)
        else:  # the reference row itself carries its leave-one-out errors too
            for k in row:
                if k.endswith(("_rel", "_sys", "_max_abs_z", "_chi2_dof", "_z_bound", "_D", "_D_lo", "_D_hi")):
                    ref_row[k] = row[k]
        for q in QUANTITIES:
            floor[q].append(row[f"{q}_rel"])
    noise_floor = {q: float(np.mean(v)) if v else math.nan for q, v in floor.items()}
    return rows, ens, noise_floor


def _tc_rows(done: _Done, tcs, ens: Ensemble) -> list[dict]:
    """One row per TC time, compared with the reference profile like any single run."""
    rows = []
    for tc in tcs:
        key = f"reference_tc{tc:g}"
        if key in done.summaries:
            s = done.summaries[key]
            row = _row(key, "reference", done.scenes[key], status=s["status"], wall_time_s=s["wall_time_s"], tc=tc,
                       collisions_per_second=s.get("collisions_per_second", math.nan),
                       tc_collision_fraction=s.get("tc_collisions_sampled", 0) / max(s.get("collisions_sampled") or 0, 1))
            _fill_errors(row, done.profiles(key), ens)
        else:
            row = _row(key, "reference", done.scenes[key], status="failed", tc=tc, message=done.failure(key))
        rows.append(row)
    return rows


def _lammps_row(done: _Done, s: Setting, lammps_seeds: int, ens: Ensemble, sigma_density: float) -> dict:
    """The row of one completed setting: its run (or the mean profile of its seeds) against the reference."""
    sc = done.scenes[s.key]
    sm = done.summaries[s.key]
    prof = done.profiles(s.key)
    extra = [f"{s.key}_seed{j + 1}" for j in range(1, lammps_seeds) if f"{s.key}_seed{j + 1}" in done.summaries]
    members = [prof] + [done.profiles(k) for k in extra]
    if extra:  # the mean profile of the setting's seeds, compared as a mean of len(extra) + 1 runs
        prof = {q: np.mean([m[q] for m in members], axis=0) for q in ("x",) + QUANTITIES}
    eff = effective_restitution(sc)
    row = _row(s.key, "lammps", sc, status=sm["status"], wall_time_s=sm["wall_time_s"],
               lammps_seeds=1 + len(extra),
               atom_steps_per_second=sm.get("atom_steps_per_second", math.nan),
               timestep=sm.get("timestep", math.nan), max_overlap=sm.get("max_overlap", math.nan),
               restitution_effective=eff["mean"], restitution_relative_error=eff["relative_error"],
               wall_for_1pct_density_s=_wall_for_1pct_density(sm, sc, sigma_density),
               normal_model=s.model, stiffness=float(s.stiffness), steps_per_contact=float(s.steps))
    _fill_errors(row, prof, ens, n_runs=1 + len(extra))
    _fill_agreement(row, ens.profiles, members, sc.run.sampling_time)
    return row


def _lammps_rows(done: _Done, p: Plan, opt: Options, ens: Ensemble, sigma_density: float) -> list[dict]:
    """One row per LAMMPS setting: refused, failed or measured."""
    rows = []
    for s in opt.grid:
        base = dict(normal_model=s.model, stiffness=float(s.stiffness), steps_per_contact=float(s.steps))
        if s.key in p.refused:
            rows.append(_row(s.key, "lammps", done.scenes[s.key], status="refused", message=p.refused[s.key], **base))
        elif s.key not in done.summaries:
            rows.append(_row(s.key, "lammps", done.scenes[s.key], status="failed", message=done.failure(s.key),
                             **base))
        else:
            rows.append(_lammps_row(done, s, opt.lammps_seeds, ens, sigma_density))
    return rows


def _resolvable(noise_floor: dict, ens: Ensemble, lammps_seeds: int) -> dict:
    """What the LAMMPS rows can resolve: one run (the seed floor), or the mean of ``lammps_seeds``
    runs, expected mean |noise| sqrt(2/pi) sigma sqrt(1/K_lammps + 1/K_ref)."""
    if lammps_seeds == 1:
        return dict(noise_floor)
    return {q: math.sqrt(2 / math.pi) * ens.mean_relative_sigma(q) * math.sqrt(1 / lammps_seeds + 1 / ens.k)
            for q in QUANTITIES}


# ----------------------------------------------------------------------------- the command
def command_line(args: TradeoffOptions, quick: bool) -> str:
    """The ``granlmp tradeoff`` command that made an output, as written into it."""
    return (f"granlmp tradeoff {args.scene} --out {args.out}" + (" --quick" if quick else "")
            + (f" --runs {args.runs}" if args.runs else "")
            + (f" --seeds {args.seeds}" if args.seeds else "")
            + (f" --lammps-seeds {args.lammps_seeds}" if args.lammps_seeds else "")
            + (f" --settings {args.settings}" if args.settings else ""))


def tradeoff(args: TradeoffOptions, executor=None) -> int:
    """LAMMPS speed against accuracy on ``args.scene``, written to ``args.out``; the runs go
    to ``executor`` (default: ``args.jobs`` processes of this machine).  With a tolerance or a
    budget: the cheapest setting within them (:func:`granlmp.workflows.tradeoff_answer.answer`)."""
    if args.tolerance is not None or args.budget is not None:
        return answer(args, executor=executor)
    scene = load_scene(args.scene)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs_dir = Path(args.runs or out / "runs")
    jobs = int(args.jobs or 2)
    opt = Options.from_options(args)
    log = print if not args.quiet else (lambda *a, **k: None)
    load_start = os.getloadavg()
    failures: dict[str, str] = {}
    p = plan(scene, runs_dir, opt)
    started = time.monotonic()
    # a short compiled run first, so that no measured run pays for numba's compilation
    _speed_run(_speed_scene(scene), runs_dir / "speed_warmup", interpreted=False)
    n_new = sum(run_state(t) != "complete" for t in p.tasks)
    summaries = run_tasks(p.tasks, jobs=jobs, log=log, executor=executor, failures=failures)
    if "reference" not in summaries:
        raise SceneError("SCENE", f"the reference run failed: {failures.get('reference', '?')}", args.scene)
    done = _Done(runs_dir, p.scenes, summaries, failures)
    rows, ens, noise_floor = _reference_rows(done, scene, opt.n_seeds)
    sigma_density = ens.mean_relative_sigma("density_ratio")
    block_check = {q: ens.block_error_check(q, scene.run.blocks) for q in QUANTITIES}
    rows += _tc_rows(done, opt.tcs, ens) + _lammps_rows(done, p, opt, ens, sigma_density)
    speed = _speed(scene, summaries["reference"], runs_dir)
    load_end = os.getloadavg()
    result = tables(Measurement(
        scene=scene, command=command_line(args, opt.quick), quick=opt.quick, rows=rows, noise_floor=noise_floor,
        block_check=block_check, resolvable=_resolvable(noise_floor, ens, opt.lammps_seeds), speed=speed,
        sigma_density=sigma_density, n_seeds=ens.k, lammps_seeds=opt.lammps_seeds, ran=(n_new, len(p.tasks)),
        elapsed=time.monotonic() - started, load=(load_start[0], load_end[0])))
    write_csv(out / "tradeoff.csv", rows)
    write_json(out / "tradeoff.json", result["json"])
    write_text(out / "tradeoff.md", result["md"])
    grid_figure(out / "tradeoff.png", rows, noise_floor)
    log(f"wrote {out}/tradeoff.csv, tradeoff.md, tradeoff.png, tradeoff.json")
    return 0
