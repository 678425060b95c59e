"""Sweeps on a Dask cluster (:mod:`granlmp.workflows.executors`, docs/cluster.md).

The clusters are ``LocalCluster`` s of two single-thread worker processes on this machine,
what ``--scheduler dask`` starts; the scenes are tiny reference runs (100 disks, tens of
time units).  Checked: the cluster's runs equal the local runner's; a worker killed
mid-run (SIGKILL) loses no run and runs none twice, whether Dask retries the task or a
rerun does, and the resumed run equals an uninterrupted one (the exact engine's resume is
bit-identical); a cluster whose worker does not see the client's files is refused by the
command; the lock's heartbeat decides whether a lock of another host is live.
"""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import dask
import pytest
from distributed import Client, LocalCluster

from granlmp.cli import build_parser, main
from granlmp.rundir import HEARTBEAT_SECONDS, HEARTBEAT_STALE_AFTER, RunDir
from granlmp.scene import scene_from_dict
from granlmp.workflows.executors import ClusterRefused, DaskExecutor, on_worker
from granlmp.workflows.runner import RunTask, run_tasks

TIMEOUT_S = 300
TINY = {"name": "tiny",
        "system": {"n_particles": 100, "length": 20.0, "width": 10.0, "restitution": 0.9},
        "run": {"equilibration_time": 10.0, "sampling_time": 30.0, "sample_interval": 0.5, "blocks": 4},
        "measure": {"bins": 5}}
#: The run a worker is killed in: long enough that the kill (after its first 100 time-series
#: rows) lands mid-run and the run is still going when its watcher, which looks every second,
#: sees the worker gone, however fast the machine: 100000 time units, about 6 s of the
#: compiled run loop on a free core (10000 took 0.58 s, and the run sometimes finished first).
LONG = {"run.seed": 7, "run.sampling_time": 100000.0, "run.sample_interval": 1.0}
#: Summary keys that time the run (differ between two runs of one seed).
TIMING = re.compile(r"(_time_s|_seconds|_per_second|_per_cpu_second)$")


def tiny_scene(**overrides):
    return scene_from_dict(TINY).with_overrides(overrides)


def two_workers(**config) -> LocalCluster:
    """What ``--scheduler dask --jobs 2`` starts (the scheduler reads ``config`` when it starts)."""
    with dask.config.set(config):
        return LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)


def untimed(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if not TIMING.search(k)}


def same_run(a: Path, b: Path) -> None:
    """Two run directories of one scene hold the same run: profiles and time series byte for
    byte, summaries equal but for wall times."""
    for name in ("profiles.csv", "timeseries.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert untimed(RunDir(a).read_summary()) == untimed(RunDir(b).read_summary())


def quiet(_line) -> None:
    pass


@pytest.fixture(scope="module")
def uninterrupted_long(tmp_path_factory) -> Path:
    """The long run, uninterrupted, by the local runner."""
    out = tmp_path_factory.mktemp("local") / "long"
    assert set(run_tasks([RunTask("long", tiny_scene(**LONG), "reference", out)], jobs=1, log=quiet)) == {"long"}
    return out


# ----------------------------------------------------------------------------- same runs
def test_a_cluster_runs_what_the_local_runner_runs(tmp_path):
    """Two seeds on a LocalCluster of 2 workers and on the local runner: the same runs."""
    def tasks(root):
        return [RunTask(f"seed{s}", tiny_scene(**{"run.seed": s}), "reference", root / f"seed{s}") for s in (1, 2)]

    local = run_tasks(tasks(tmp_path / "local"), jobs=2, log=quiet)
    lines = []
    with two_workers() as cluster, DaskExecutor(Client(cluster)) as executor:
        on_cluster = run_tasks(tasks(tmp_path / "dask"), log=lines.append, executor=executor)
    assert set(local) == set(on_cluster) == {"seed1", "seed2"}
    assert "2 to run, on the Dask cluster at tcp://" in lines[0] and "(2 workers, 2 threads)" in lines[0]
    assert sorted(line.split("] ")[1].split(" (")[0] for line in lines[1:]) == ["seed1", "seed2"]
    assert all(" done in " in line and "left, about" in line for line in lines[1:]), lines
    for key in local:
        same_run(tmp_path / "local" / key, tmp_path / "dask" / key)
        assert untimed(local[key]) == untimed(on_cluster[key])
    assert not list((tmp_path / "dask").glob(".granlmp-shared-*")), "the shared file system token was left"


# ----------------------------------------------------------------------------- a worker dies
@pytest.mark.parametrize("allowed_failures", [3, pytest.param(0, marks=pytest.mark.slow)],
                         ids=["dask-retries-the-task", "the-rerun-resumes-it"])  # the second: --runslow (9 s)
def test_a_worker_killed_mid_run_loses_no_run_and_runs_none_twice(uninterrupted_long, tmp_path, allowed_failures):
    """SIGKILL the worker of the long run mid-run (the run is a call in the worker: it dies
    with it, its lock left to go stale) and the run is resumed from its checkpoint: by Dask's
    retry of the task (allowed failures 3, Dask's default), or, when Dask gives the task up
    (0), by the rerun of the sweep.  Every run is complete once, and the resumed one is the
    uninterrupted one."""
    tasks = [RunTask("long", tiny_scene(**LONG), "reference", tmp_path / "long"),
             RunTask("short", tiny_scene(**{"run.seed": 3}), "reference", tmp_path / "short")]
    timeseries, lock = tmp_path / "long" / "timeseries.csv", tmp_path / "long" / "run.lock"
    lines, result = [], {}
    with two_workers(**{"distributed.scheduler.allowed-failures": allowed_failures}) as cluster, \
            DaskExecutor(Client(cluster)) as executor:
        sweep = threading.Thread(target=lambda: result.update(run_tasks(tasks, log=lines.append, executor=executor)))
        sweep.start()
        t0 = time.monotonic()
        checkpoint = tmp_path / "long" / "checkpoint.npz"  # the kill lands after the run's first checkpoint
        while not (lock.exists() and timeseries.exists() and timeseries.read_text().count("\n") > 100
                   and checkpoint.exists()):
            assert sweep.is_alive() and time.monotonic() - t0 < TIMEOUT_S, lines
            time.sleep(0.05)
        worker_pid = json.loads(lock.read_text())["pid"]
        assert worker_pid in executor.client.run(os.getpid).values(), "the run is not in a worker"
        os.kill(worker_pid, signal.SIGKILL)
        sweep.join(TIMEOUT_S)
        first = list(lines)
        again = run_tasks(tasks, log=lines.append, executor=executor)
    if allowed_failures:
        assert set(result) == {"long", "short"}, first
        assert lines[len(first):] == [], "the rerun ran something again"
    else:
        assert set(result) == {"short"}
        assert any(line.startswith("[") and "long (reference) FAILED (exit -): KilledWorker" in line
                   for line in first), first
    assert set(again) == {"long", "short"}
    done = [line.split("] ")[1].split(" (")[0] for line in lines if " done in " in line]
    assert sorted(done) == ["long", "short"], lines  # each run finished once, none twice
    assert any("long (reference) resumed and done" in line for line in lines), lines
    assert not lock.exists()
    same_run(tmp_path / "long", uninterrupted_long)


# ----------------------------------------------------------------------------- not shared
def test_a_cluster_without_a_shared_file_system_is_refused(tmp_path):
    """A worker in a private mount namespace, a tmpfs over the output directory: it cannot read
    the client's token, and ``granlmp validate --scheduler-file`` refuses (exit 3, one line)
    before it runs anything."""
    out = tmp_path / "out"
    out.mkdir()
    if shutil.which("unshare") is None or subprocess.run(
            ["unshare", "-r", "-m", "sh", "-c", f"mount -t tmpfs tmpfs '{out}'"], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs in a private mount namespace")
    scene = tmp_path / "tiny.toml"
    scene.write_text(tiny_scene().to_toml())
    scheduler_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--scheduler-file",
                               str(scheduler_file), "--port", "0", "--no-dashboard"], stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen(
            ["unshare", "-r", "-m", "sh", "-c", f"mount -t tmpfs tmpfs '{out}' && exec '{sys.executable}' -m "
             f"distributed.cli.dask_worker --scheduler-file '{scheduler_file}' --nthreads 1 --no-nanny "
             "--no-dashboard"], stderr=subprocess.DEVNULL))
        t0 = time.monotonic()
        while not scheduler_file.exists():
            assert time.monotonic() - t0 < TIMEOUT_S and procs[0].poll() is None, "no scheduler file"
            time.sleep(0.1)
        proc = subprocess.run([sys.executable, "-m", "granlmp.cli", "validate", str(scene), "--out",
                               str(out / "validate"), "--scheduler-file", str(scheduler_file)],
                              capture_output=True, text=True, timeout=TIMEOUT_S)
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=60)
    assert proc.returncode == 3, proc.stderr
    # progress goes to stderr too (the plan's line); the refusal is one line of its own
    lines = [line for line in proc.stderr.splitlines() if "granlmp" in line and "refused" in line]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert re.fullmatch(
        rf"granlmp validate: refused: {re.escape(str(out / 'validate'))}: the cluster needs a file system shared "
        r"by this machine and its workers at the same path; worker tcp://\S+ does not see "
        rf"{re.escape(str(out / 'validate'))}/\.granlmp-shared-[0-9a-f]{{8}} \(cannot read it: No such file or "
        r"directory\)", lines[0]), lines[0]
    assert sorted(p.name for p in (out / "validate").iterdir()) == [], "the refused sweep ran or left something"


def test_a_task_checks_the_token_before_it_runs(tmp_path):
    """A worker that joined after the check and does not see the token fails the task before
    it runs anything."""
    token = tmp_path / ".granlmp-shared-0123abcd"

    def never(task, on_cluster):
        pytest.fail("the task ran")

    with pytest.raises(ClusterRefused, match=re.escape(f"does not see {token} (cannot read it: No such file")):
        on_worker(never, None, (token, "0123abcd" * 4))
    token.write_text("0123abcd" * 4)
    assert on_worker(lambda task, on_cluster: on_cluster, None, (token, "0123abcd" * 4)) is True


# ----------------------------------------------------------------------------- the option
def test_every_sweeping_command_takes_the_scheduler():
    parser = build_parser()
    for argv in (["validate"], ["reproduce", "--out", "o"], ["tradeoff", "s.toml", "--out", "o"]):
        args = parser.parse_args(argv + ["--scheduler", "tcp://node1:8786"])
        assert (args.scheduler, args.scheduler_file) == ("tcp://node1:8786", None)
        assert parser.parse_args(argv).scheduler == "local"


@pytest.mark.parametrize("extra, message", [
    (["--scheduler", "slurm"], "argument --scheduler: 'slurm': allowed local (this machine's processes, the "
                               "default), dask (a Dask cluster on this machine), tcp://HOST:PORT or file:PATH"),
    (["--scheduler", "tcp://node1"], "argument --scheduler: 'tcp://node1': allowed local"),
    (["--scheduler-file", "{tmp}/none.json"], "granlmp: error: --scheduler-file: {tmp}/none.json: no such file "
                                              "(a scheduler file"),
    (["--scheduler", "file:{tmp}/none.json"], "granlmp: error: --scheduler-file: {tmp}/none.json: no such file"),
    (["--scheduler", "dask", "--scheduler-file", "s.json"], "granlmp: error: --scheduler-file: not with "
                                                             "--scheduler dask; give one of them"),
])
def test_bad_scheduler_is_one_line_exit_2(tmp_path, capsys, extra, message):
    argv = ["reproduce", "--out", str(tmp_path / "out")] + [e.format(tmp=tmp_path) for e in extra]
    try:
        status = main(argv)
    except SystemExit as stop:  # argparse's own error: usage, then the one line
        status = stop.code
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and message.format(tmp=tmp_path) in err[-1], err
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- the heartbeat
@pytest.fixture
def tiny_file(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(tiny_scene().to_toml())
    return path


def cli(*args, timeout=TIMEOUT_S):
    return subprocess.run([sys.executable, "-m", "granlmp.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def matches(line: str, expected: str, age: float) -> bool:
    """``line`` is ``expected`` with AGE the heartbeat's age [s]: ``age`` plus the seconds the
    command took to start (at most a minute)."""
    head, tail = expected.split("AGE")
    seconds = line[len(head):len(line) - len(tail)]
    return line.startswith(head) and line.endswith(tail) and seconds.isdigit() and age <= int(seconds) < age + 60


@pytest.mark.parametrize("age", [0.0, 2.0 * HEARTBEAT_STALE_AFTER * HEARTBEAT_SECONDS], ids=["fresh", "stopped"])
def test_a_lock_of_another_host_is_live_while_its_heartbeat_is(tiny_file, tmp_path, age):
    """A lock of another host with a fresh heartbeat is refused; one whose heartbeat stopped
    (older than HEARTBEAT_STALE_AFTER intervals) is taken over with a note."""
    out = tmp_path / "run"
    out.mkdir()
    lock = out / "run.lock"
    lock.write_text(json.dumps({"pid": 4242, "host": "elsewhere.example", "started": "2020-01-01T00:00:00+0000",
                                "started_epoch": 1.0, "heartbeat_s": HEARTBEAT_SECONDS}))
    os.utime(lock, (time.time() - age, time.time() - age))
    assert (RunDir(out).live_lock() is None) == (age > 0)
    proc = cli("run", tiny_file, "--out", out, "--quiet")
    limit = HEARTBEAT_STALE_AFTER * HEARTBEAT_SECONDS
    line = proc.stderr.strip()
    if age == 0:
        assert proc.returncode == 3 and "\n" not in line, proc.stderr
        assert matches(line, f"granlmp run: refused: {out}: in use by granlmp pid 4242 on 'elsewhere.example' "
                       "since 2020-01-01T00:00:00+0000; wait for it, or choose another --out (its heartbeat is AGE s "
                       f"old; stale after {limit:.0f} s)", age)
        assert [p.name for p in out.iterdir()] == ["run.lock"]
    else:
        assert proc.returncode == 0, proc.stderr
        assert matches(line, f"granlmp run: note: took over the stale lock {lock} of pid 4242 (started "
                       "2020-01-01T00:00:00+0000: no heartbeat from 'elsewhere.example' for AGE s, stale after "
                       f"{limit:.0f} s)", age)
        assert RunDir(out).summary_status() == "complete" and not lock.exists()


@pytest.mark.slow  # about 20 s on 2 cores (it waits for the lock's heartbeat); the default run's budget is 10 min
def test_a_run_refreshes_its_lock_while_the_engine_runs(tiny_file, tmp_path):
    """``granlmp run`` states its heartbeat in the lock and refreshes the lock's mtime that often,
    while the engine's kernel runs."""
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "granlmp.cli", "run", str(tiny_file), "--out", str(out), "--quiet",
                            "--set", "run.sampling_time=1000000"], stderr=subprocess.PIPE, text=True)
    lock, beats = out / "run.lock", set()
    try:
        t0 = time.monotonic()
        while len(beats) < 3 and time.monotonic() - t0 < TIMEOUT_S and run.poll() is None:
            if (out / "timeseries.csv").exists():  # the engine runs
                beats.add(lock.stat().st_mtime)
            time.sleep(0.2)
        holder = json.loads(lock.read_text())
    finally:
        run.send_signal(signal.SIGINT)
        run.wait(timeout=TIMEOUT_S)
    assert holder["heartbeat_s"] == HEARTBEAT_SECONDS and holder["host"] == socket.gethostname()
    assert len(beats) == 3, "the lock's mtime did not advance while the run went on"
    gaps = [b - a for a, b in zip(sorted(beats), sorted(beats)[1:])]
    assert all(gap < 3 * HEARTBEAT_SECONDS for gap in gaps), gaps
    assert run.returncode == 130 and not lock.exists()


def test_the_local_cluster_s_dashboard_answers(capsys):
    """--scheduler dask starts its LocalCluster with the dashboard (bokeh, of granlmp[cluster]) and
    prints its URL; the dashboard's status page answers on this machine's loopback."""
    import urllib.parse
    import urllib.request


    with DaskExecutor.connect("dask", None, 1):
        line = capsys.readouterr().err.strip()
        assert line.startswith("granlmp: the Dask dashboard of this sweep: http"), line
        port = urllib.parse.urlparse(line.rsplit(" ", 1)[1]).port
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=30) as answer:
            assert answer.status == 200 and b"Dask" in answer.read()
