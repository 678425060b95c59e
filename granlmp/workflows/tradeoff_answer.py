"""``granlmp tradeoff SCENE --tolerance ... --budget ...``: the cheapest LAMMPS setting within the
tolerances, decided within a budget.

Reference seeds first, until the reference's own error is small against the tolerances, and
short reference runs to measure how the noise falls with sampling time; from these, the run
length of every LAMMPS run (the scene's, or 2 or 4 times it: the least expected wall time,
:func:`granlmp.analysis.stats.sequential.choose_run_length`); then LAMMPS seeds in rounds by the
sequential rule of :mod:`granlmp.analysis.stats.sequential` (same seeds as the reference: same
initial state, so pairs where pairing measurably lowers the error); the answer line first, on
stdout and atop ``OUT/tradeoff.md``, with ``OUT/answer.json`` and the Pareto figure
(:mod:`granlmp.workflows.tradeoff_figure`).  A second call with the same OUT reuses every
finished run.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from granlmp.analysis.stats import sequential
from granlmp.errors import RunStopped
from granlmp.lammps import RunError, time_step
from granlmp.scene import Scene, SceneError, load_scene
from granlmp.workflows import tradeoff_checks
from granlmp.workflows.runner import RunTask, run_state, run_tasks
from granlmp.workflows.tradeoff_grid import (DEFAULT_SETTING, GRID_ANSWER, SHORT_SEEDS, Setting, Statistic,
                                             answer_tolerances, noise_scaling, parse_budget, parse_settings,
                                             relative_sd, run_length_inputs, short_scene)
from granlmp.workflows.validate import FAST_ATOM_STEPS, LAMMPS_START_S, lammps_atom_steps, run_values

#: reference seeds of the first batch (at least the LAMMPS seeds a candidate can get, so every
#: LAMMPS run has its pair), the most, and the reference's error aimed at: this share of the tolerance
REF_MAX, REF_SHARE = 64, 0.2
#: LAMMPS speed [atom-steps/s], a guess before any run is measured (the least a run can cost:
#: validate's LAMMPS_START_S and FAST_ATOM_STEPS)
GUESS_ATOM_STEPS = 5e6
_atom_steps = lammps_atom_steps


def _refusal(scene: Scene) -> str | None:
    """LAMMPS's one line where it refuses the scene's setting (else None)."""
    try:
        time_step(scene)
    except RunError as err:
        return str(err)
    return None


def _seeded(scene: Scene, seed: int) -> Scene:
    return scene if seed == scene.run.seed else scene.with_overrides({"run.seed": seed}, source="tradeoff")


def _run_values(tasks, summaries, stat=None):
    """{seed: RunValues} (or the Statistic's numbers) of the tasks that completed."""
    out = {}
    for t in tasks:
        if t.key in summaries:
            v = run_values(t.out)
            out[t.scene.run.seed] = stat.of(v) if stat else v
    return out


def answer(args, executor=None) -> int:
    """The cheapest LAMMPS setting within ``args.tolerance`` on ``args.scene`` (``args``: a
    :class:`granlmp.workflows.tradeoff.TradeoffOptions`), decided within
    ``args.budget`` by the sequential rule (:mod:`granlmp.analysis.stats.sequential`); the
    answer line on stdout and atop ``OUT/tradeoff.md``, ``OUT/answer.json``, ``OUT/tradeoff.png``
    (:mod:`granlmp.workflows.tradeoff_figure`)."""
    started = time.monotonic()
    scene = load_scene(args.scene)
    tolerances = answer_tolerances(scene, args.tolerance)
    budget = parse_budget(args.budget if args.budget is not None else "30m")
    grid = parse_settings(args.settings) if args.settings is not None else [Setting(*g) for g in GRID_ANSWER]
    scenes, refused = {}, {}
    for st in grid:
        sc = scene.with_overrides(st.overrides(), source="tradeoff")
        msg = _refusal(sc)
        (refused.__setitem__(st.key, msg) if msg else scenes.__setitem__(st.key, sc))
    if not scenes:
        raise SceneError("--settings", f"no setting LAMMPS runs: {next(iter(refused.values()))}")
    settings = {st.key: st for st in grid}
    steps = {k: _atom_steps(sc) for k, sc in scenes.items()}
    least = LAMMPS_START_S + min(steps.values()) / FAST_ATOM_STEPS
    if budget < least:
        raise SceneError("--budget", f"{budget:g} s is less than one LAMMPS run of this scene can take (at least "
                         f"{least:.3g} s: {LAMMPS_START_S:g} s to start, {FAST_ATOM_STEPS:.0e} atom-steps/s); allowed more")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs_dir = Path(args.runs or out / "runs")
    jobs = int(args.jobs or 2)
    log = (lambda *a, **k: None) if args.quiet else (lambda *a, **k: print(*a, file=sys.stderr, **k))
    max_looks = int(args.max_looks or sequential.MAX_LOOKS)
    k_min = int(args.reference_seeds or sequential.FIRST_SEEDS + sequential.STEP_SEEDS * (max_looks - 1))
    seed0 = scene.run.seed

    def ref_tasks(seeds, sc=scene, tag="reference"):
        return [RunTask(f"{tag}_seed{seed0 + k}", _seeded(sc, seed0 + k), "reference",
                        runs_dir / f"{tag}_seed{seed0 + k}") for k in seeds]

    # the reference: a first batch, and short runs for the noise's scaling with sampling time
    short = short_scene(scene)
    first, shorts = ref_tasks(range(k_min)), ref_tasks(range(SHORT_SEEDS), short, "reference_short") if short else []
    reused = [0]  # runs complete before this call (a second call with the same OUT goes on from them)

    def run(tasks, **kw):
        reused[0] += sum(run_state(t) == "complete" for t in tasks)
        return run_tasks(tasks, jobs=jobs, log=log, executor=executor, **kw)

    otask = tradeoff_checks.order_task(scene, runs_dir)  # one run with frames: is the scene a crystal?
    sums = run(first + shorts + [otask])
    crystal = tradeoff_checks.measure_crystal(otask, sums)
    values = _run_values(first, sums)
    if len(values) < 3:
        raise RunStopped(f"only {len(values)} of {len(first)} reference runs completed; the seed scatter needs 3")
    stat = Statistic(tolerances, list(values.values()))
    ref = {s: stat.of(v) for s, v in values.items()}
    ref_cost = float(np.median([sums[t.key]["wall_time_s"] for t in first if t.key in sums]))
    sd = {q: relative_sd(ref, q) for q in tolerances}
    k_need = max([len(ref)] + [math.ceil((sd[q] / (REF_SHARE * t)) ** 2) for q, t in tolerances.items()
                               if math.isfinite(sd[q])])
    k_afford = len(ref) + int(0.2 * budget * jobs / max(ref_cost, 1e-3))
    k_ref = min(k_need, REF_MAX, k_afford)
    if k_ref > len(first):
        more = ref_tasks(range(len(first), k_ref))
        sums.update(run(more))
        ref.update(_run_values(more, sums, stat))
        first += more
    short_values = _run_values(shorts, sums, stat)
    scaling = noise_scaling({q: [v[q] for v in ref.values()] for q in tolerances},
                            {q: [v[q] for v in short_values.values()] for q in tolerances})

    # run length or seeds, from the reference's scatter and its fall with sampling time; then LAMMPS in rounds
    cheap = min(scenes, key=steps.get)
    lengths = [f for f in sequential.RUN_LENGTHS  # the factors whose longer scene is valid for every setting
               if all(short_scene(sc, f) is not None for sc in scenes.values())]
    runlen = sequential.choose_run_length(run_length_inputs(ref, scaling, tolerances), lambda f: LAMMPS_START_S + _atom_steps(
        short_scene(scenes[cheap], f)) / GUESS_ATOM_STEPS, sequential.look_confidence(max_looks), lengths, max_looks=max_looks)
    factor, tag = runlen["factor"], "" if runlen["factor"] == 1 else f"_x{runlen['factor']:g}"
    scenes = {k: short_scene(sc, factor) for k, sc in scenes.items()}
    steps = {k: _atom_steps(sc) for k, sc in scenes.items()}
    rate = [1.0 / GUESS_ATOM_STEPS]  # s per atom-step, measured from the runs as they come
    search = sequential.Search({k: steps[k] * rate[0] for k in scenes}, tolerances,
                               {q: {s: v[q] for s, v in ref.items()} for q in tolerances}, max_looks=max_looks)
    walls: dict = {k: {} for k in scenes}

    def lammps_tasks(plan):
        tasks = []
        for key, n in plan:
            have = len(search.candidates[key].runs)
            tasks += [(key, RunTask(f"{key}{tag}_seed{seed0 + j}", _seeded(scenes[key], seed0 + j), "lammps",
                                    runs_dir / f"{key}{tag}_seed{seed0 + j}")) for j in range(have, have + n)]
        return tasks

    def predict(plan):
        todo = [(k, t) for k, t in lammps_tasks(plan) if run_state(t) != "complete"]
        return sum(search.candidates[k].cost for k, _ in todo) / jobs

    def run_round(plan):
        t0 = time.monotonic()
        tasks = lammps_tasks(plan)
        failures: dict = {}
        done = run([t for _, t in tasks], failures=failures)
        for key, t in tasks:
            if t.key not in done:
                search.fail(key, failures.get(t.key, "failed"))
                continue
            search.observe(key, t.scene.run.seed, _run_values([t], done, stat)[t.scene.run.seed])
            walls[key][t.scene.run.seed] = done[t.key]["wall_time_s"]
        per_step = [w / steps[k] for k in walls for w in walls[k].values()]
        if per_step:
            rate[0] = float(np.median(per_step))
        for k in scenes:
            search.set_cost(k, float(np.mean(list(walls[k].values()))) if walls[k] else steps[k] * rate[0])
        return time.monotonic() - t0

    spent = time.monotonic() - started
    if budget < spent + search.by_cost()[0].cost:
        log(f"the budget {budget:g} s leaves less than one LAMMPS run of the cheapest setting (about "
            f"{search.by_cost()[0].cost:.3g} s) after the reference runs ({spent:.0f} s)")
    if factor != 1:
        log(f"LAMMPS runs sample {factor:g}x the scene's time: {runlen['factors']}")

    def on_look(sr):
        log("look: " + "; ".join(f"{settings[c.name].spec} {c.status} ({len(c.runs)} runs, {c.cost:.3g} s a run)"
                                 for c in sr.by_cost() if c.runs))

    result = sequential.drive(search, run_round, budget, jobs, spent_s=spent, predict=predict, on_look=on_look)
    reval = None
    if result["decision"].answer == "certified":  # fresh seeds before it is called within
        key = result["decision"].chosen
        reval = tradeoff_checks.revalidate(search, key, scenes[key], runs_dir / tag.strip("_") if tag else runs_dir, run,
                                           lambda ts, ss: _run_values(ts, ss, stat),
                                           budget - (time.monotonic() - started), jobs)
    wall = time.monotonic() - started
    page = tradeoff_checks.CheckedAnswer(
        scene=scene, search=search, decision=result["decision"], settings=settings, refused=refused,
        tolerances=tolerances, reference_runs=len(ref), short_runs=len(short_values), reference_cost=ref_cost,
        scaling=scaling, run_length=runlen,
        budget_s=budget, wall_s=wall, budget_stopped=result["budget_stopped"], jobs=jobs, reused=reused[0],
        default_cost=_default_cost(short_scene(scene, factor), search, steps, rate[0]), sampling_time=scene.run.sampling_time,
        equilibration_time=scene.run.equilibration_time, command=_answer_command(args), crystal=crystal,
        revalidation=reval)
    line = page.write(out)
    print(line)
    if crystal.get("warning"):
        print(crystal["warning"])
    log(f"wrote {out}/tradeoff.md, answer.json, tradeoff.png")
    return 0


def _default_cost(scene: Scene, search, steps: dict, rate: float) -> tuple[float, bool]:
    """The default setting's cost per run [s] and whether it was measured (else from its
    atom-steps at the measured rate)."""
    key = DEFAULT_SETTING.key
    c = search.candidates.get(key)
    if c is not None and c.runs:
        return c.cost, True
    return _atom_steps(scene.with_overrides(DEFAULT_SETTING.overrides(), source="tradeoff")) * rate, False


def _answer_command(args) -> str:
    tol = args.tolerance if isinstance(args.tolerance, str) else ",".join(args.tolerance or [])
    return (f"granlmp tradeoff {args.scene}" + (f" --tolerance {tol}" if tol else "")
            + (f" --budget {args.budget}" if args.budget is not None else "") + f" --out {args.out}"
            + (f" --settings {args.settings}" if args.settings else ""))
