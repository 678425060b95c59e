"""Run scenes as independent processes, reusing finished runs and resuming interrupted ones.

This is how sweeps scale: each run is its own ``granlmp run`` process (a LAMMPS run may
itself use MPI ranks), started by :func:`run_one` in a thread of this machine or on a
worker of a Dask cluster (:mod:`granlmp.workflows.executors`); no parallel layer of our own.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from granlmp.checkpoint import scene_digest
from granlmp.rundir import HEARTBEAT_SECONDS, HEARTBEAT_STALE_AFTER, STOP_WITH_PARENT, PathError, RunDir
from granlmp.scene import Scene, SceneError, load_scene
from granlmp.workflows import executors

#: Seconds a task on a cluster waits for a live lock of its directory before it starts: long
#: enough for the lock of a dead worker's run to go stale (its heartbeat stops).
LOCK_WAIT_S = 2 * HEARTBEAT_STALE_AFTER * HEARTBEAT_SECONDS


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


@dataclass
class Outcome:
    """How one ``granlmp run`` process ended: its exit status, its stderr's last line, its wall
    time [s]; ``resumed`` when it continued an interrupted run, ``reused`` when the directory
    was complete when the task started (nothing was run)."""

    returncode: int
    message: str = ""
    wall: float = 0.0
    resumed: bool = False
    reused: bool = False


def run_one(task: RunTask, on_cluster: bool = False) -> Outcome:
    """Run ``task`` as a ``granlmp run`` process where this is called (a thread here, or a
    worker of a cluster), deciding from its directory as it is now: complete, nothing to do;
    interrupted, resumed; another scene's, refused (exit 3, nothing touched).

    On a cluster the task may be a retry of one whose worker died: it first waits (up to
    :data:`LOCK_WAIT_S`) while the directory's lock is live, until the dead run's lock goes
    stale, and the process it starts stops when the worker is gone (:data:`STOP_WITH_PARENT`).
    """
    t0 = time.monotonic()
    env = None
    if on_cluster:
        rd = RunDir(task.out)
        while rd.live_lock() is not None and time.monotonic() - t0 < LOCK_WAIT_S:
            time.sleep(1.0)
        env = dict(os.environ, **{STOP_WITH_PARENT: str(os.getpid())})
    state = run_state(task)
    if state == "complete":
        return Outcome(0, reused=True)
    if state == "stale":
        return Outcome(3, f"{task.out}: holds a run of another scene; not touched")
    command = command_for(task, state)
    proc = subprocess.run(command, capture_output=True, text=True, env=env)
    return Outcome(proc.returncode, (proc.stderr.strip().splitlines() or ["(no message)"])[-1],
                   time.monotonic() - t0, resumed="--resume" in command)


def run_tasks(tasks: list[RunTask], jobs: int = 2, log=print, executor=None) -> dict[str, dict]:
    """Run what is not complete; returns summaries by key.

    The runs go to ``executor`` (:mod:`granlmp.workflows.executors`), else to the executor
    of the command (``--scheduler``), else to ``jobs`` processes of this machine at a time.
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
            todo.append(task)
    if not todo:
        return summaries
    executor = executor or executors.current() or executors.LocalExecutor(jobs)
    executor.check_shared(Path(os.path.commonpath([t.out.resolve().parent for t in todo])), log)
    log(f"{len(summaries)} runs already complete, {len(todo)} to run, {executor.describe()}")
    started = time.monotonic()
    for i, (task, outcome, error) in enumerate(executor.map_unordered(run_one, todo), 1):
        left = len(todo) - i
        eta = (time.monotonic() - started) / i * left
        head = f"[{i}/{len(todo)}] {task.key} ({task.engine})"
        if error is None and outcome.returncode == 0:
            summaries[task.key] = _complete_summary(RunDir(task.out), executor.on_cluster)
            done = ("complete already (an earlier attempt finished it)" if outcome.reused else
                    f"{'resumed and ' if outcome.resumed else ''}done in {outcome.wall:.0f} s")
            log(f"{head} {done}; {left} left, about {eta / 60:.1f} min at the mean pace so far")
        elif error is None:
            log(f"{head} FAILED (exit {outcome.returncode}): {outcome.message}")
        else:
            log(f"{head} FAILED (exit -): {error}")
    return summaries


def _complete_summary(rd: RunDir, shared: bool) -> dict:
    """The summary of a run that exited 0; on a shared file system written by another host,
    it may take a moment to show (attribute caches): read again for up to 30 s."""
    deadline = time.monotonic() + (30.0 if shared else 0.0)
    while rd.summary_status() != "complete" and time.monotonic() < deadline:
        time.sleep(0.5)
    return rd.read_summary()


def load_task_scene(path, overrides: dict | None = None) -> Scene:
    """A scene file with its overrides, validated once (see :func:`granlmp.scene.load_scene`)."""
    return load_scene(path, overrides)
