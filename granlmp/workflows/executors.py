"""Where the runs of a sweep go: processes of this machine (the default) or a Dask cluster.

An executor takes a picklable function and the tasks of a sweep and yields ``(task, result,
error)`` as each task ends; :func:`granlmp.workflows.runner.run_tasks` hands it
:func:`granlmp.workflows.runner.run_one`, which calls :func:`granlmp.runs.run`, so locking,
manifest, reuse and resume are the same wherever the task runs.  :class:`LocalExecutor`
is ``jobs`` processes here; :class:`DaskExecutor` a ``distributed`` cluster (docs/cluster.md).
The sweeping commands pass the executor explicitly.
"""

from __future__ import annotations

import abc
import argparse
import contextlib
import json
import multiprocessing
import os
import re
import resource
import secrets
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from granlmp.paths import MAX_NESTING, nesting_depth, read_regular_text
from granlmp.rundir import STOP_WITH_PARENT, RunDirRefused
from granlmp.scene import SceneError

#: The shared file system check's token file, in the sweep's output directory.
TOKEN_PREFIX = ".granlmp-shared-"
#: Where a LocalCluster's dashboard listens (":0": any free port of this machine).
DASHBOARD_ADDRESS = ":0"
#: Seconds to wait for a scheduler to answer.
CONNECT_TIMEOUT_S = 10
_ADDRESS = re.compile(r"^(tcp|tls)://([^\s:/\[\]]+|\[[0-9a-fA-F:]+\]):\d{1,5}$")
#: How local worker processes start: a fresh interpreter (no state inherited from a parent
#: that may hold threads or an initialised LLVM; each worker imports what its runs need once).
START_METHOD = "spawn"
#: The most processes ``--jobs`` starts per core of this machine (local workers, or a LocalCluster's).
JOBS_PER_CORE = 4
#: File descriptors of this process that one LocalCluster worker holds, at most (its nanny's
#: pipes and sockets): ``--scheduler dask --jobs`` is also bounded by the open-file limit over this.
FILES_PER_DASK_WORKER = 16
#: The largest scheduler file read [bytes] (dask writes a few hundred).
MAX_SCHEDULER_FILE_BYTES = 1 << 20


class ClusterRefused(RunDirRefused):
    """A cluster the sweep cannot use (its workers do not see the client's files); exit 3."""


class Executor(abc.ABC):
    """The seam: where the tasks of a sweep run.

    ``on_cluster`` says whether tasks run on other processes than this one's children;
    :meth:`map_unordered` yields ``(task, result, error)`` as each task ends (``error``
    None, or one line for a task that failed where it ran); :meth:`check_shared` refuses
    a place that does not see ``directory``; :meth:`describe` is the log's words for it.
    """

    on_cluster = False

    @abc.abstractmethod
    def describe(self) -> str:
        """The log's words for where the tasks run."""

    def check_shared(self, directory, log=print) -> None:
        """Nothing to check: the runs are processes of this machine."""

    @abc.abstractmethod
    def map_unordered(self, fn, tasks):
        """Yield ``(task, result, error)`` as each task ends."""

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalExecutor(Executor):
    """``jobs`` worker processes of this machine, each running one task at a time (``--jobs K``).

    A task's exception is raised here, as it was raised in the worker.  Each worker's run
    stops as SIGTERM stops it (interrupted, resumable) when this process is gone
    (:data:`granlmp.rundir.STOP_WITH_PARENT`).
    """

    def __init__(self, jobs: int = 2):
        self.jobs = check_jobs(jobs, "--scheduler local")

    def describe(self) -> str:
        return f"{self.jobs} at a time"

    def map_unordered(self, fn, tasks):
        """``(task, fn(task, False), None)`` for each task, as each ends."""
        tasks = list(tasks)
        context = multiprocessing.get_context(START_METHOD)
        with ProcessPoolExecutor(max_workers=min(self.jobs, len(tasks)) or 1, mp_context=context,
                                 initializer=_watch_parent, initargs=(os.getpid(),)) as pool:
            futures = {pool.submit(fn, task, False): task for task in tasks}
            for fut in as_completed(futures):
                yield futures[fut], fut.result(), None


def _watch_parent(pid: int) -> None:
    """A local worker's start: its runs stop when the process that started the pool is gone."""
    os.environ[STOP_WITH_PARENT] = str(pid)


def in_fresh_process(fn, *args, env: dict | None = None):
    """``fn(*args)`` in a fresh interpreter whose environment is this one's with ``env`` over it
    (a value None removes the variable); returns its result, raises its exception."""
    saved = {k: os.environ.get(k) for k in (env or {})}
    try:
        for k, v in (env or {}).items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        pool = multiprocessing.get_context(START_METHOD).Pool(1)  # the child copies the environment now
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    with pool:
        return pool.apply(fn, args)


class DaskExecutor(Executor):
    """The tasks of a sweep as tasks of a Dask cluster (``distributed.Client``).

    Parameters
    ----------
    client : distributed.Client
    cluster : distributed.LocalCluster, optional
        A cluster started for this sweep, closed with the executor.

    Each task runs ``fn(task, True)`` on a worker (one task per worker thread).  A task
    whose worker died is run again by Dask (``distributed.scheduler.allowed-failures``);
    ``fn`` reads the run directory when it starts, so the retry resumes the run.  A task
    that failed (its worker died too often, or the worker does not see the client's files)
    is yielded with ``error``, one line.
    """

    on_cluster = True

    def __init__(self, client, cluster=None):
        self.client, self.cluster = client, cluster
        self.tokens: dict[Path, str] = {}

    @classmethod
    def connect(cls, scheduler: str, scheduler_file: str | None, jobs: int) -> "DaskExecutor":
        """The executor of ``--scheduler dask|tcp://HOST:PORT`` or ``--scheduler-file PATH``;
        :class:`SceneError` (exit 2) when it cannot be had."""
        option, where = ("--scheduler", scheduler) if scheduler_file is None else ("--scheduler-file", scheduler_file)
        if scheduler == "dask":
            jobs = check_jobs(jobs, "--scheduler dask")
        if scheduler_file is not None and not Path(scheduler_file).is_file():
            raise SceneError(option, f"{where}: no such file (a scheduler file, as `dask scheduler "
                             "--scheduler-file PATH` and dask-jobqueue write it)")
        if scheduler_file is not None:
            read_scheduler_file(scheduler_file)
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise SceneError(option, f"{where}: needs the distributed package (pip install distributed)") from None
        if scheduler == "dask":
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                   dashboard_address=DASHBOARD_ADDRESS if _has_bokeh() else None)
            executor = cls(Client(cluster), cluster)
            print(executor.dashboard_line(), file=sys.stderr)
            return executor
        try:
            if scheduler_file is None:
                return cls(Client(scheduler, timeout=CONNECT_TIMEOUT_S))
            return cls(Client(scheduler_file=scheduler_file, timeout=CONNECT_TIMEOUT_S))
        except (OSError, TimeoutError, ValueError, KeyError) as err:
            raise SceneError(option, f"{where}: cannot reach the scheduler ({one_line(err)})") from None

    def dashboard_line(self) -> str:
        """Where to watch the sweep: the Dask dashboard's URL, or why there is none."""
        link = getattr(self.client, "dashboard_link", None) if _has_bokeh() else None
        if link:
            return f"granlmp: the Dask dashboard of this sweep: {link}"
        return "granlmp: no Dask dashboard (it needs bokeh: pip install 'granlmp[cluster]')"

    def describe(self) -> str:
        info = self.client.scheduler_info()
        workers = info.get("workers", {})
        threads = sum(w.get("nthreads", 0) for w in workers.values())
        return f"on the Dask cluster at {info.get('address', '?')} ({len(workers)} workers, {threads} threads)"

    def check_shared(self, directory, log=print) -> None:
        """Write a random token into ``directory`` and read it back on every worker; raise
        :class:`ClusterRefused` when a worker cannot (the token stays until :meth:`close`,
        and each task checks it again before it runs, on workers that joined later)."""
        directory = Path(directory).resolve()
        if directory in self.tokens:
            return
        if not self.client.scheduler_info().get("workers"):
            log(f"waiting for the first worker of the Dask cluster at {self.client.scheduler.address}")
            self.client.wait_for_workers(1)
        token = secrets.token_hex(16)
        path = directory / f"{TOKEN_PREFIX}{token[:8]}"
        directory.mkdir(parents=True, exist_ok=True)
        path.write_text(token)
        seen = self.client.run(read_token, str(path), on_error="return")
        blind = [(addr, text) for addr, text in sorted(seen.items()) if text != token]
        if blind:
            path.unlink(missing_ok=True)
            more = f" (and {len(blind) - 1} more of {len(seen)} workers)" if len(blind) > 1 else ""
            raise ClusterRefused(shared_refusal(directory, blind[0][0], path, blind[0][1]) + more)
        self.tokens[directory] = token

    def map_unordered(self, fn, tasks):
        from distributed import as_completed as dask_completed

        futures = {}
        for task in tasks:
            check = next(((d / f"{TOKEN_PREFIX}{t[:8]}", t) for d, t in self.tokens.items()
                          if Path(task.out).resolve().is_relative_to(d)), None)
            futures[self.client.submit(on_worker, fn, task, check,
                                       key=f"granlmp-run-{task.key}-{secrets.token_hex(4)}")] = task
        try:
            for fut in dask_completed(list(futures)):
                try:
                    yield futures[fut], fut.result(), None
                except Exception as err:  # the task's failure is its run's: one line, the others go on
                    text = one_line(err)
                    yield futures[fut], None, text if isinstance(err, ClusterRefused) else f"{type(err).__name__}: {text}"
        finally:
            self.client.cancel(list(futures))

    def close(self) -> None:
        """Remove the tokens; close the client, and the cluster started for the sweep."""
        for directory, token in self.tokens.items():
            (directory / f"{TOKEN_PREFIX}{token[:8]}").unlink(missing_ok=True)
        self.tokens = {}
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def jobs_bound(scheduler: str = "--scheduler local") -> tuple[int, str]:
    """The most ``--jobs`` of ``scheduler`` on this machine, and the words of that bound."""
    cores = os.cpu_count() or 1
    bound, why = JOBS_PER_CORE * cores, f"{JOBS_PER_CORE} x the {cores} cores of this machine"
    if scheduler == "--scheduler dask":
        files = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
        if files != resource.RLIM_INFINITY and files // FILES_PER_DASK_WORKER < bound:
            bound, why = max(1, files // FILES_PER_DASK_WORKER), (f"the open-file limit {files} over "
                                                                 f"{FILES_PER_DASK_WORKER} per LocalCluster worker")
    return bound, why


def check_jobs(jobs, scheduler: str = "--scheduler local") -> int:
    """``jobs`` when it is an integer in 1 .. :func:`jobs_bound`; else :class:`SceneError` (exit 2), one
    line naming --jobs and the range (10,000 workers once opened 20,000 files and hung)."""
    bound, why = jobs_bound(scheduler)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= bound:
        raise SceneError("--jobs", f"{jobs!r} is out of range for {scheduler}; allowed 1 .. {bound} ({why})")
    return jobs


def read_scheduler_file(path) -> str:
    """The scheduler's address in a scheduler file (a JSON object with an "address" string, as
    `dask scheduler --scheduler-file` writes it); :class:`SceneError` (exit 2) naming the file for
    anything else: not a small regular text file, not JSON, nested too deep, not such an object."""
    expected = ('expected a JSON object with an "address" string, as `dask scheduler --scheduler-file PATH` '
                "writes it")
    try:
        text = read_regular_text(path, MAX_SCHEDULER_FILE_BYTES)
    except OSError as err:
        raise SceneError("--scheduler-file", f"{path}: {err.strerror or one_line(err)}") from None
    except ValueError as err:
        raise SceneError("--scheduler-file", f"{path}: {err}; {expected}") from None
    if nesting_depth(text, "json") > MAX_NESTING:
        raise SceneError("--scheduler-file", f"{path}: nested deeper than {MAX_NESTING}; {expected}")
    try:
        data = json.loads(text)
    except ValueError as err:
        raise SceneError("--scheduler-file", f"{path}: not JSON ({one_line(err)}); {expected}") from None
    if not isinstance(data, dict) or not isinstance(data.get("address"), str) or not data["address"]:
        kinds = {dict: "a JSON object without an address", list: "a JSON array (a list)", str: "a JSON string"}
        what = kinds.get(type(data), "a JSON number or literal")
        raise SceneError("--scheduler-file", f"{path}: {what}; {expected}")
    return data["address"]


def _has_bokeh() -> bool:
    """Is bokeh, which the Dask dashboard needs, installed?"""
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def one_line(err: BaseException) -> str:
    """An exception's first line, or its type's name when it has no text."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def read_token(path: str) -> str:
    """The token file's text, read where this runs (on a worker); an OSError as its one line."""
    try:
        return Path(path).read_text()
    except OSError as err:
        return f"cannot read it: {err.strerror or err}"


def shared_refusal(directory: Path, worker: str, path: Path, seen) -> str:
    """The one line refusing a cluster whose ``worker`` did not read the token at ``path``
    (``seen``: what it read, :func:`read_token`'s message, or the exception it raised)."""
    what = seen if isinstance(seen, str) and seen.startswith("cannot read") else "reads another file there"
    if isinstance(seen, BaseException):
        what = f"cannot read it: {type(seen).__name__}: {one_line(seen)}"
    return (f"{directory}: the cluster needs a file system shared by this machine and its workers at the "
            f"same path; worker {worker} does not see {path} ({what})")


def on_worker(fn, task, check):
    """``fn(task, True)`` on a worker, once the worker has read the token ``check`` = (path, token)."""
    if check is not None:
        seen = read_token(str(check[0]))
        if seen != check[1]:
            raise ClusterRefused(shared_refusal(Path(check[0]).parent, os.uname().nodename, check[0], seen))
    return fn(task, True)


# ----------------------------------------------------------------------------- the option
def parse_scheduler(text: str) -> str:
    """argparse type of ``--scheduler``: local, dask, tcp://HOST:PORT (or tls://) or file:PATH."""
    if text in ("local", "dask") or _ADDRESS.match(text) or (text.startswith("file:") and len(text) > 5):
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: allowed local (this machine's processes, the default), dask "
                                     "(a Dask cluster on this machine), tcp://HOST:PORT or file:PATH")


def open_executor(scheduler: str, scheduler_file: str | None, jobs: int):
    """The executor ``--scheduler`` and ``--scheduler-file`` name, or None for ``local`` (the runner's
    :class:`LocalExecutor` of ``--jobs``)."""
    if scheduler.startswith("file:"):
        if scheduler_file is not None:
            raise SceneError("--scheduler-file", "not with --scheduler file:PATH; give one of them")
        scheduler, scheduler_file = "local", scheduler[5:]
    if scheduler_file is not None and scheduler != "local":
        raise SceneError("--scheduler-file", f"not with --scheduler {scheduler}; give one of them")
    if scheduler == "local" and scheduler_file is None:
        return None
    return DaskExecutor.connect(scheduler, scheduler_file, jobs)
