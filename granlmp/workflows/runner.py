"""Run scenes as independent tasks, reusing finished runs and resuming interrupted ones.

Each run is one call of :func:`granlmp.runs.run` (a LAMMPS run may itself use MPI ranks),
made by :func:`run_one` in a process of this machine or on a worker of a Dask cluster
(:mod:`granlmp.workflows.executors`); no parallel layer of our own.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from granlmp import runs
from granlmp.checkpoint import scene_digest
from granlmp.errors import GranlmpError
from granlmp.rundir import HEARTBEAT_SECONDS, HEARTBEAT_STALE_AFTER, PathError, RunDir
from granlmp.scene import Scene, SceneError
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
    #: run it again even when its directory holds it complete (with ``overwrite``)
    fresh: bool = False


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


def resumable(task: RunTask, state: str) -> bool:
    """Is the task's directory an interrupted run to continue (a checkpoint and a manifest)?
    Else it is started again with ``overwrite`` (:func:`run_state` checked that what the
    directory holds is this scene's)."""
    return state == "interrupted" and _has_checkpoint(task) and RunDir(task.out).manifest_file.exists()


def _has_checkpoint(task: RunTask) -> bool:
    rd = RunDir(task.out)
    return rd.checkpoint_file.exists() or any(task.out.glob("*.restart*"))


@dataclass
class Outcome:
    """How one run ended: its exit status (as ``granlmp run``'s), its one-line message, its
    wall time [s]; ``resumed`` when it continued an interrupted run, ``reused`` when the
    directory was complete when the task started (nothing was run)."""

    returncode: int
    message: str = ""
    wall: float = 0.0
    resumed: bool = False
    reused: bool = False


def run_one(task: RunTask, on_cluster: bool = False) -> Outcome:
    """Run ``task`` with :func:`granlmp.runs.run` where this is called (a process here, or a
    worker of a cluster), deciding from its directory as it is now: complete, nothing to do;
    interrupted, resumed; another scene's, refused (exit 3, nothing touched).  A failure is
    returned as the Outcome's exit status and line, never raised: the other runs go on.

    On a cluster the task may be a retry of one whose worker died: it first waits (up to
    :data:`LOCK_WAIT_S`) while the directory's lock is live, until the dead run's lock goes stale.
    """
    t0 = time.monotonic()
    if on_cluster:
        rd = RunDir(task.out)
        while rd.live_lock() is not None and time.monotonic() - t0 < LOCK_WAIT_S:
            time.sleep(1.0)
    state = run_state(task)
    if state == "complete" and not task.fresh:
        return Outcome(0, reused=True)
    if state == "stale":
        return Outcome(3, f"{task.out}: holds a run of another scene; not touched")
    resume = resumable(task, state) and not task.fresh
    try:
        result = runs.run(None if resume else task.scene, engine=task.engine, out=task.out, resume=resume,
                          overwrite=not resume, ranks=task.n_procs, quiet=True)
    except GranlmpError as err:
        return Outcome(err.exit_status, str(err), time.monotonic() - t0, resumed=resume)
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        return Outcome(3, f"{where}{err.strerror or err}", time.monotonic() - t0, resumed=resume)
    if result.outcome == "interrupted":
        return Outcome(130, f"interrupted; continue with granlmp run --resume --out {task.out}",
                       time.monotonic() - t0, resumed=resume)
    return Outcome(0, "", time.monotonic() - t0, resumed=resume, reused=result.outcome == "reused")


def run_tasks(tasks: list[RunTask], jobs: int = 2, log=print, executor=None,
              failures: dict | None = None) -> dict[str, dict]:
    """Run what is not complete; returns summaries by key.

    The runs go to ``executor`` (:mod:`granlmp.workflows.executors`), else to ``jobs``
    processes of this machine at a time.  A failed run is logged, its line kept in
    ``failures`` by key, and left out of the result; the others go on.
    """
    failures = {} if failures is None else failures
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
    executor = executor or executors.LocalExecutor(jobs)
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
            failures[task.key] = outcome.message
            log(f"{head} FAILED (exit {outcome.returncode}): {outcome.message}")
        else:
            failures[task.key] = error
            log(f"{head} FAILED (exit -): {error}")
    return summaries


def _complete_summary(rd: RunDir, shared: bool) -> dict:
    """The summary of a run that exited 0; on a shared file system written by another host,
    it may take a moment to show (attribute caches): read again for up to 30 s."""
    deadline = time.monotonic() + (30.0 if shared else 0.0)
    while rd.summary_status() != "complete" and time.monotonic() < deadline:
        time.sleep(0.5)
    return rd.read_summary()
