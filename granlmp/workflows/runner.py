"""Run scenes as independent tasks, reusing finished runs and resuming interrupted ones.

Each run is one call of :func:`granlmp.runs.run` (a LAMMPS run may itself use MPI ranks),
made by :func:`run_one` in a process of this machine or on a worker of a Dask cluster
(:mod:`granlmp.workflows.executors`); no parallel layer of our own.  Progress: a tqdm bar on
stderr, and the time left from each engine's measured cost per run (:func:`time_left`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from granlmp import runs
from granlmp.checkpoint import scene_digest
from granlmp.errors import GranlmpError
from granlmp.rundir import HEARTBEAT_SECONDS, HEARTBEAT_STALE_AFTER, PathError, RunDir
from granlmp.scene import Scene, SceneError
from granlmp.workflows import executors

#: Seconds a task on a cluster waits for a live lock of its directory before it starts: long
#: enough for the lock of a dead worker's run to go stale (its heartbeat stops).
LOCK_WAIT_S = 2 * HEARTBEAT_STALE_AFTER * HEARTBEAT_SECONDS
#: About how long [s] numba takes to compile the exact engine's kernels when its cache is cold,
#: on a free core (issue 27 measured 14 s; on a machine loaded 3x over, 55 s).
KERNEL_COMPILE_S = 15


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
              failures: dict | None = None, progress: bool = False) -> dict[str, dict]:
    """Run what is not complete; returns summaries by key.

    The runs go to ``executor`` (:mod:`granlmp.workflows.executors`), else to ``jobs``
    processes of this machine at a time.  A failed run is logged, its line kept in
    ``failures`` by key, and left out of the result; the others go on.  Each finished run's
    line gives the time left (:func:`time_left`); ``progress`` also draws a tqdm bar on stderr
    (where stderr is a terminal; give ``log`` as :func:`progress_log` so the lines do not break it).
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
    if any(t.engine == "reference" for t in todo) and kernel_cache_cold():
        log(compile_note("its first run"))
    walls = {t.engine: [] for t in todo}
    slots = _slots(executor)
    clock = _Queue(todo, slots)
    with tqdm(total=len(todo), unit="run", file=sys.stderr, disable=True if not progress else None,
              dynamic_ncols=True, leave=False,  # tqdm's own time left is the mean pace: ours instead
              bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} runs [{elapsed}{postfix}]") as bar:
        for i, (task, outcome, error) in enumerate(executor.map_unordered(run_one, todo), 1):
            clock.finished(task)
            head = f"[{i}/{len(todo)}] {task.key} ({task.engine})"
            if error is None and outcome.returncode == 0:
                summaries[task.key] = _complete_summary(RunDir(task.out), executor.on_cluster)
                if not (outcome.reused or outcome.resumed):
                    walls[task.engine].append(outcome.wall)
                done = ("complete already (an earlier attempt finished it)" if outcome.reused else
                        f"{'resumed and ' if outcome.resumed else ''}done in {outcome.wall:.0f} s")
                log(f"{head} {done}; {len(todo) - i} left, {_left_words(walls, *clock.now(), slots)}")
            elif error is None:
                failures[task.key] = outcome.message
                log(f"{head} FAILED (exit {outcome.returncode}): {outcome.message}")
            else:
                failures[task.key] = error
                log(f"{head} FAILED (exit -): {error}")
            bar.set_postfix_str(_left_words(walls, *clock.now(), slots, short=True), refresh=False)
            bar.update(1)
    return summaries


def progress_log(line: str) -> None:
    """A progress line on stderr, above a tqdm bar when one is drawn (stdout stays the answer)."""
    tqdm.write(line, file=sys.stderr)


class _Queue:
    """Which runs of a sweep are in flight, and since when: the first ``slots`` start at once,
    and each run that ends starts the next in order (as a pool of ``slots`` workers does)."""

    def __init__(self, tasks: list[RunTask], slots: int):
        self.waiting = list(tasks)
        self.running: dict[int, tuple[str, float]] = {}
        self._start(slots, time.monotonic())

    def _start(self, n: int, now: float) -> None:
        for task in self.waiting[:n]:
            self.running[id(task)] = (task.engine, now)
        self.waiting = self.waiting[n:]

    def finished(self, task: RunTask) -> None:
        if self.running.pop(id(task), None) is None:  # ended before its modelled start
            self.waiting = [t for t in self.waiting if t is not task]
        else:
            self._start(1, time.monotonic())

    def now(self) -> tuple[list, list]:
        """(engine, seconds run so far) of the runs in flight; engines of the runs waiting."""
        now = time.monotonic()
        return [(e, now - t0) for e, t0 in self.running.values()], [t.engine for t in self.waiting]


def time_left(walls: dict, running: list, waiting: list, slots: int) -> tuple[float, dict]:
    """Seconds left of a sweep, from each engine's cost: the mean wall time of its finished runs.

    A run in flight takes its engine's cost less what it has run (at least 0); the runs waiting
    go, in order, to the slot that frees first; the time left is when the last slot frees.  At a
    full queue that is each engine's cost times its runs left, summed, over the slots.  Runs of
    an engine with no finished run have no cost yet: they are counted apart, by engine.

    Parameters
    ----------
    walls : {engine: [wall time [s] of each finished run]}
    running : [(engine, seconds run so far)], the runs in flight
    waiting : [engine], the runs not started, in order
    slots : int, runs at a time
    """
    cost = {e: sum(w) / len(w) for e, w in walls.items() if w}
    untimed: dict = {}
    # a slot per run in flight (an untimed one counts as free: it is named apart) and per idle slot
    free = sorted([max(0.0, cost[e] - ran) if e in cost else 0.0 for e, ran in running]
                  + [0.0] * max(0, slots - len(running))) or [0.0]
    for e in [e for e, _ in running] + waiting:
        if e not in cost:
            untimed[e] = untimed.get(e, 0) + 1
    for e in waiting:
        if e in cost:
            free[0] += cost[e]
            free.sort()
    return (max(free) if running or waiting else 0.0), untimed


def _left_words(walls: dict, running: list, waiting: list, slots: int, short: bool = False) -> str:
    """ "about 2.3 min at the measured cost of each engine's runs (reference 0.4 s, lammps 88 s
    a run, 2 at a time), plus 2 lammps runs not timed yet"; the bar's postfix with ``short``."""
    seconds, untimed = time_left(walls, running, waiting, slots)
    if short:
        return f"about {seconds / 60:.1f} min left" + (" + runs not timed yet" if untimed else "")
    extra = "".join(f", plus {n} {e} run{'s' * (n > 1)} not timed yet" for e, n in untimed.items())
    costs = ", ".join(f"{e} {sum(w) / len(w):.3g} s" for e, w in walls.items() if w)
    return (f"about {seconds / 60:.1f} min at the measured cost of each engine's runs"
            + (f" ({costs} a run, {slots} at a time)" if costs else "") + extra)


def _slots(executor) -> int:
    """Runs at a time: the local executor's jobs, or the Dask cluster's threads."""
    if hasattr(executor, "jobs"):
        return max(1, int(executor.jobs))
    client = getattr(executor, "client", None)
    if client is None:
        return 1
    return max(1, sum(w.get("nthreads", 0) for w in client.scheduler_info().get("workers", {}).values()))


def compile_note(which: str) -> str:
    """The line said before an exact run that will compile the kernel (``which``: the run meant)."""
    return (f"the exact engine's kernel is not in numba's cache: {which} compiles it, once per install "
            f"(about {KERNEL_COMPILE_S} s on a free core)")


def kernel_cache_cold() -> bool:
    """Will the exact engine's next run compile its kernels?  True when numba's cache (the
    directory NUMBA_CACHE_DIR names, else ``__pycache__`` beside reference_sim's sources or the
    user-wide cache) holds no index of reference_sim's ``core`` or ``sampling`` module as new as
    its source.  Read from the files, without importing numba (a heuristic: numba checks hashes)."""
    spec = importlib.util.find_spec("reference_sim")
    if spec is None or not spec.submodule_search_locations:
        return False
    src = Path(list(spec.submodule_search_locations)[0]).resolve()
    sub = f"{src.name}_{hashlib.sha1(str(src).encode()).hexdigest()}"
    if os.environ.get("NUMBA_CACHE_DIR"):
        places = [Path(os.environ["NUMBA_CACHE_DIR"]) / sub]
    else:
        places = [src / "__pycache__", Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "numba" / sub]
    for module in ("core", "sampling"):
        stamp = (src / f"{module}.py").stat().st_mtime
        if not any(index.stat().st_mtime >= stamp for place in places for index in place.glob(f"{module}.*.nbi")):
            return True
    return False


def _complete_summary(rd: RunDir, shared: bool) -> dict:
    """The summary of a run that exited 0; on a shared file system written by another host,
    it may take a moment to show (attribute caches): read again for up to 30 s."""
    deadline = time.monotonic() + (30.0 if shared else 0.0)
    while rd.summary_status() != "complete" and time.monotonic() < deadline:
        time.sleep(0.5)
    return rd.read_summary()
