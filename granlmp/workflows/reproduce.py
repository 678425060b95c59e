"""``granlmp reproduce``: the paper's scenes, run in parallel processes, and the report.

Runs are independent ``granlmp run`` processes (:mod:`granlmp.workflows.runner`), reused when
complete and resumed when interrupted, so the command can be stopped and started again.
``--quick`` runs fewer restitution values and shorter runs with the same report structure.
The analysis is :mod:`granlmp.workflows.report`.
"""

from __future__ import annotations

import time
from pathlib import Path

from granlmp.paths import SCENES_DIR
from granlmp.rundir import write_json
from granlmp.workflows.report import write_reproduction_report, write_runs_report
from granlmp.scene import load_scene
from granlmp.workflows.runner import RunTask, run_tasks

#: restitution values of the decay-length sweeps (scene files inputs/scenes/fig2, fig3)
SWEEP_FULL = ("0.900", "0.950", "0.970", "0.980", "0.990", "0.995")
SWEEP_QUICK = ("0.900", "0.950", "0.970", "0.990", "0.995")
EOS_FULL = ("0.05", "0.10", "0.20", "0.30", "0.50", "0.70")
EOS_QUICK = ("0.05", "0.20", "0.30", "0.50", "0.70")
#: mixed-density runs of the joint (gamma, alpha) fit: fig4 at several r, and the demo
MIXED_R = (0.98, 0.99, 0.995)
#: moderately dense fluid boxes for the closures' chi2 (fluid throughout, rho/rho_c up to ~0.65): key,
#: scene file, overrides
FLUID_BOXES = (("fluid_moderate_r0.99", "tradeoff_moderate", {}),
               ("fluid_dense_r0.99", "tradeoff_dense_fluid", {}),
               ("fluid_dense_r0.97", "tradeoff_dense_fluid", {"system.restitution": 0.97,
                                                              "name": "fluid_dense_r0.97"}))
#: the decay-length study (scene files inputs/scenes/decay): restitutions, box lengths in units of
#: xi_paper, the seeds (the scene's own and a second one), and the scene of the one LAMMPS run
DECAY_R = ("0.990", "0.995")
DECAY_BOXES = ("4xi", "8xi")
DECAY_SECOND_SEED = 101
DECAY_LAMMPS = "r0.990_L4xi"
#: a trajectory frame every this many time units in the Fig. 2 boxes, for the bond order |psi_6|
FIG2_TRAJECTORY_INTERVAL = 200.0


def _short(eq: float, samp: float, interval: float | None = None, blocks: int = 10) -> dict:
    out = {"run.equilibration_time": eq, "run.sampling_time": samp, "run.blocks": blocks}
    if interval is not None:
        out["run.sample_interval"] = interval
    return out


def plan(out: Path, quick: bool) -> list[RunTask]:
    """Every run of the reproduction: key, scene (with quick-mode overrides), engine, directory."""
    runs = out / "runs"
    tasks: list[RunTask] = []

    def add(key, path, engine, overrides=None, group=""):
        scene = load_scene(path, overrides)
        tasks.append(RunTask(key, scene, engine, runs / key, extra={"group": group}))

    for r in (SWEEP_QUICK if quick else SWEEP_FULL):
        add(f"fig2_r{r}", SCENES_DIR / "fig2" / f"r{r}.toml", "reference",
            dict(_short(200.0, 500.0) if quick else {},
                 **{"measure.trajectory_interval": FIG2_TRAJECTORY_INTERVAL / (4 if quick else 1)}), "fig2")
        add(f"fig3_r{r}", SCENES_DIR / "fig3" / f"r{r}.toml", "reference",
            _short(500.0, 2000.0) if quick else None, "fig3")
    fig4_quick = _short(150.0, 400.0)
    for engine in ("reference", "lammps"):
        add(f"fig4_{engine}", SCENES_DIR / "fig4.toml", engine, fig4_quick if quick else None, "fig4")
    for r in MIXED_R:
        if r == 0.99:
            continue  # fig4_reference itself
        over = dict(fig4_quick if quick else {}, **{"system.restitution": r,
                                                    "name": f"fig4_r{r}"})
        add(f"mixed_r{r}", SCENES_DIR / "fig4.toml", "reference", over, "mixed")
    add("mixed_demo", SCENES_DIR / "demo.toml", "reference", None, "mixed")
    for key, name, over in FLUID_BOXES:
        add(key, SCENES_DIR / f"{name}.toml", "reference", dict(over, **(_short(100.0, 400.0) if quick else {})),
            "fluid")
    far = _short(4000.0, 8000.0) if quick else None
    add("fig5to9", SCENES_DIR / "fig5to9.toml", "reference", far, "fig5to9")
    add("fig5to9_maxwell", SCENES_DIR / "fig5to9_maxwell.toml", "reference", far, "fig5to9")
    _plan_decay(add, quick)
    for phi in (EOS_QUICK if quick else EOS_FULL):
        for engine in ("reference", "lammps"):
            add(f"eos_phi{phi}_{engine}", SCENES_DIR / "eos" / f"phi{phi}.toml", engine,
                _short(50.0, 200.0) if quick else None, "eos")
    return tasks


def _plan_decay(add, quick: bool) -> None:
    """The decay-length study: each box at two seeds on the exact engine, one box on LAMMPS
    (--quick: one seed, shorter runs)."""
    short = _short(200.0, 800.0) if quick else {}
    for r in DECAY_R:
        for box in DECAY_BOXES:
            name = f"r{r}_L{box}"
            path = SCENES_DIR / "decay" / f"{name}.toml"
            add(f"decay_{name}_s1", path, "reference", dict(short, **{"measure.trajectory_interval": 100.0})
                if quick else None, "decay")
            if not quick:
                add(f"decay_{name}_s2", path, "reference", {"run.seed": DECAY_SECOND_SEED}, "decay")
    add(f"decay_{DECAY_LAMMPS}_lammps", SCENES_DIR / "decay" / f"{DECAY_LAMMPS}.toml", "lammps",
        _short(100.0, 300.0) if quick else None, "decay")


def reproduce(out, *, quick: bool = False, jobs: int = 2, executor=None) -> int:
    """The paper's scenes run into ``out``/runs (``executor``, default ``jobs`` processes here)
    and the reproduction report written to ``out``; 0 when every run completed, else 1."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    tasks = plan(out, quick)
    summaries = run_tasks(tasks, jobs=jobs, executor=executor)
    wall = time.monotonic() - t0
    manifest = {"tasks": [{"key": t.key, "engine": t.engine, "dir": str(t.out.relative_to(out)),
                           "group": t.extra.get("group")} for t in tasks],
                "quick": quick, "jobs": jobs, "command_wall_time_s": wall}
    write_json(out / "manifest.json", manifest)
    write_reproduction_report(out, tasks, summaries, quick=quick, jobs=jobs, command_wall_time=wall)
    missing = [t.key for t in tasks if t.key not in summaries]
    if missing:
        print(f"granlmp reproduce: {len(missing)} runs failed: {', '.join(missing)}")
        return 1
    print(f"granlmp reproduce: report in {out / 'report.md'}")
    return 0


def report(rundirs, out, trust_edited: bool = False) -> Path:
    """``granlmp report RUNDIR ... --out DIR``: figures and a summary of any run directories."""
    write_runs_report([Path(p) for p in rundirs], Path(out), trust_edited=trust_edited)
    return Path(out) / "report.md"
