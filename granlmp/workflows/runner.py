"""Run scenes as independent processes, reusing finished runs and resuming interrupted ones.

This is how sweeps scale: each run is its own ``granlmp run`` process (a LAMMPS run may
itself use MPI ranks); no parallel layer of our own.
"""

from __future__ import annotations

import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

from granlmp.checkpoint import scene_digest
from granlmp.rundir import PathError, RunDir
from granlmp.scene import Scene, SceneError, load_scene


@dataclass
class RunTask:
    """One run: a scene on an engine into a directory."""

    key: str
    scene: Scene
    engine: str
    out: Path
    n_procs: int = 1
    extra: dict = field(default_factory=dict)


def run_state(task: RunTask) -> str:
    """'complete', 'interrupted' (same scene, can resume), 'stale' (another scene, or a
    manifest of another engine or scene) or 'new'."""
    rd = RunDir(task.out)
    if not rd.scene_file.exists():
        return "new"
    try:
        same = rd.read_scene() == task.scene
        manifest = rd.read_manifest()
    except (SceneError, PathError):
        return "stale"
    if manifest is not None and (manifest["engine"], manifest["scene_sha256"]) != (task.engine, scene_digest(task.scene)):
        return "stale"
    if not same:
        return "stale"
    if rd.summary_status() == "complete":
        return "complete"
    return "interrupted"


def command_for(task: RunTask, state: str) -> list[str]:
    """The ``granlmp run`` command of a task: ``--resume`` for an interrupted run with a
    checkpoint and a manifest, else the scene with ``--overwrite`` (what the directory
    holds was checked by :func:`run_state` to be this scene's: it is started again)."""
    base = [sys.executable, "-m", "granlmp.cli", "run", "--engine", task.engine, "--out",
            str(task.out), "--quiet", "--np", str(task.n_procs)]
    if state == "interrupted" and _has_checkpoint(task) and RunDir(task.out).manifest_file.exists():
        return base + ["--resume"]
    scene_path = task.out.parent / f".{task.out.name}.scene.toml"
    scene_path.parent.mkdir(parents=True, exist_ok=True)
    scene_path.write_text(task.scene.to_toml())
    return base + [str(scene_path), "--overwrite"]


def _has_checkpoint(task: RunTask) -> bool:
    rd = RunDir(task.out)
    return rd.checkpoint_file.exists() or any(task.out.glob("*.restart*"))


def run_tasks(tasks: list[RunTask], jobs: int = 2, log=print) -> dict[str, dict]:
    """Run what is not complete, ``jobs`` processes at a time; returns summaries by key.

    A failed run is reported (its stderr's last line) and left out of the result; the
    others go on.
    """
    todo, summaries = [], {}
    for task in tasks:
        state = run_state(task)
        if state == "complete":
            summaries[task.key] = RunDir(task.out).read_summary()
        else:
            if state == "stale":
                raise SceneError(str(task.out), "holds a run of another scene; remove it or choose "
                                 "another output directory")
            todo.append((task, state))
    if todo:
        log(f"{len(summaries)} runs already complete, {len(todo)} to run, {jobs} at a time")
    started = time.monotonic()
    done_wall = []

    def one(task: RunTask, state: str):
        t0 = time.monotonic()
        proc = subprocess.run(command_for(task, state), capture_output=True, text=True)
        return task, proc, time.monotonic() - t0

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = [pool.submit(one, t, s) for t, s in todo]
        for i, fut in enumerate(as_completed(futures), 1):
            task, proc, wall = fut.result()
            done_wall.append(wall)
            left = len(todo) - i
            elapsed = time.monotonic() - started
            eta = elapsed / i * left
            if proc.returncode == 0:
                summaries[task.key] = RunDir(task.out).read_summary()
                log(f"[{i}/{len(todo)}] {task.key} ({task.engine}) done in {wall:.0f} s; "
                    f"{left} left, about {eta / 60:.1f} min at the mean pace so far")
            else:
                last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
                log(f"[{i}/{len(todo)}] {task.key} ({task.engine}) FAILED (exit {proc.returncode}): {last}")
    return summaries


def load_task_scene(path, overrides: dict | None = None) -> Scene:
    """A scene file with its overrides, validated once (see :func:`granlmp.scene.load_scene`)."""
    return load_scene(path, overrides)
