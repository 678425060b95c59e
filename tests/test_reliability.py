"""Reliability: what a hostile but fair user tries, and what each attempt gets.

Every case goes through the real command line (``python -m granlmp.cli`` as a subprocess,
or :func:`granlmp.cli.main` where a failure of the machine is simulated) and checks the
exit status, that stderr is exactly one line without a traceback, the message, and what
the run directory holds afterwards.  Groups:

1. two writers into one run directory (``run.lock``), stale and foreign locks, the lock
   released on an error and on Ctrl-C;
2. what a run directory holds (``manifest.json``), another run or foreign files in
   ``--out``, ``--overwrite``, a rerun of a complete run, the workflows' runner;
3. ``--resume`` taking the engine and scene from the manifest;
4. ``granlmp fit`` on directories that are not complete or not consistent, profiles.csv
   empty, header-only, binary, truncated or non-numeric; ``--out`` of fit and solve on
   what is not a regular file;
5. bounds before allocation (box, samples, bins, velocity bins, disks, the solver's
   grid), scene paths that are not regular files or too large, overrides validated with
   the file;
6. scene names;
7. file-system errors: --out an existing file, a read-only file system, permission
   denied, a full disk (no temporary file left);
8. the wheel installed into a clean venv, run from outside the checkout.

Outcomes go to the JSON file named by ``GRANLMP_RELIABILITY_REPORT`` (if set), from which
``python -m granlmp.workflows.reliability_doc FILE > docs/reliability.md`` writes the
documented matrix (``make reliability-doc``).
"""

from __future__ import annotations

import errno
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from granlmp.cli import main
from granlmp.paths import DEFAULT_SCENE, INPUTS
from granlmp.checkpoint import scene_digest
from granlmp.rundir import RunDir
from granlmp.scene import load_scene, scene_from_dict

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 180
#: Address-space cap of a subprocess that must refuse before allocating [bytes]: a
#: regression fails with a MemoryError instead of taking the machine's memory.
CAPPED_MEMORY = 3 << 30
#: the scene text of the tiny runs (its TOML keys are replaced in place by some tests)
TINY = (Path(__file__).parent / "scenes" / "reliability_tiny.toml").read_text()

_RECORDS: list[dict] = []


@pytest.fixture(scope="module", autouse=True)
def reliability_report():
    """Write every case's outcome to $GRANLMP_RELIABILITY_REPORT at the end of the module."""
    yield
    path = os.environ.get("GRANLMP_RELIABILITY_REPORT")
    if path:
        Path(path).write_text(json.dumps({"records": _RECORDS}, indent=1) + "\n")


# ----------------------------------------------------------------------------- helpers
def _cap_memory():
    resource.setrlimit(resource.RLIMIT_AS, (CAPPED_MEMORY, CAPPED_MEMORY))


def cli(*args, cwd=None, timeout=TIMEOUT_S, capped=False, env=None):
    """``python -m granlmp.cli ARGS`` (a hang is a failure); a run draws no figure (its 1-3 s of
    matplotlib are tested once, in tests/test_figures.py, not in every run here)."""
    args = (*args, "--no-figure") if args[:1] == ("run",) else args
    try:
        return subprocess.run([sys.executable, "-m", "granlmp.cli", *map(str, args)], capture_output=True,
                              text=True, timeout=timeout, cwd=cwd, env=env,
                              preexec_fn=_cap_memory if capped else None)
    except subprocess.TimeoutExpired:
        pytest.fail(f"granlmp {' '.join(map(str, args))}: no exit within {timeout} s")


def one_line(stderr: str) -> str:
    """The single line of ``stderr`` (asserting there is one and no traceback)."""
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


def record(group: int, case: str, command: str, status: int, message: str, where: dict | None = None) -> None:
    """One row of docs/reliability.md; ``where`` maps real paths to their names in the doc."""
    for real, shown in sorted((where or {}).items(), key=lambda kv: -len(str(kv[0]))):
        message = message.replace(str(real), shown)
        command = command.replace(str(real), shown)
    _RECORDS.append({"group": group, "case": case, "command": command, "exit": status, "message": message})


def refused(proc, status: int, *needles: str) -> str:
    """Assert exit ``status`` and one line holding every needle; return the line."""
    line = one_line(proc.stderr)
    assert proc.returncode == status, (proc.returncode, proc.stderr)
    for needle in needles:
        assert needle in line, line
    return line


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenes") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def complete_run(tiny, tmp_path_factory) -> Path:
    """A complete reference run of the tiny scene (copy it before changing it)."""
    out = tmp_path_factory.mktemp("runs") / "ref"
    proc = cli("run", tiny, "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    return out


def _copy_run(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def _wait_for(predicate, timeout=TIMEOUT_S, proc=None):
    t0 = time.monotonic()
    while not predicate():
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the run ended (exit {proc.returncode}) before the test could act: {proc.stderr.read()}")
        if time.monotonic() - t0 > timeout:
            pytest.fail("timed out waiting")
        time.sleep(0.05)


def _rows(path: Path) -> int:
    try:
        return path.read_text().count("\n")
    except OSError:
        return 0


def _start_run(scene: Path, out: Path, *extra) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "granlmp.cli", "run", str(scene), "--out", str(out), "--quiet",
                             *map(str, extra)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# ----------------------------------------------------------------------------- 1. the lock
def test_second_writer_is_refused_while_the_first_writes(tiny, tmp_path):
    out = tmp_path / "run"
    first = _start_run(tiny, out, "--set", "run.sampling_time=3000")
    try:
        _wait_for(lambda: (out / "run.lock").exists(), proc=first)
        second = cli("run", tiny, "--engine", "lammps", "--out", out, "--quiet")
        line = refused(second, 3, "refused", f"in use by granlmp pid {first.pid} on this host")
        record(1, "a second run (other engine) into a directory being written",
               f"granlmp run tiny.toml --engine lammps --out {out}", second.returncode, line, {out: "DIR"})
        assert first.wait(timeout=TIMEOUT_S) == 0, first.stderr.read()
    finally:
        if first.poll() is None:
            first.kill()
    rd = RunDir(out)
    assert rd.read_summary()["engine"] == "reference" and rd.read_summary()["status"] == "complete"
    assert rd.read_manifest()["engine"] == "reference"
    assert not rd.lock_file.exists(), "the lock outlived its run"
    assert not any(p.name.startswith("lammps") for p in out.iterdir()), "the refused run wrote into DIR"


def test_stale_lock_is_taken_over_with_a_note(tiny, tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.lock").write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(),
                                              "started": "2020-01-01T00:00:00+0000", "started_epoch": 1.0}))
    proc = cli("run", tiny, "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    line = one_line(proc.stderr)
    assert f"note: took over the stale lock {out / 'run.lock'} of pid {dead.pid}" in line
    assert "is not running" in line
    record(1, "a stale lock (its pid is dead on this host)", f"granlmp run tiny.toml --out {out}", 0, line,
           {out: "DIR", str(dead.pid): "PID"})
    assert RunDir(out).summary_status() == "complete" and not (out / "run.lock").exists()


def test_lock_of_another_host_is_refused(tiny, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    lock = out / "run.lock"
    lock.write_text(json.dumps({"pid": 4242, "host": "elsewhere.example", "started": "2020-01-01T00:00:00+0000",
                                "started_epoch": 1.0}))
    proc = cli("run", tiny, "--out", out, "--quiet")
    line = refused(proc, 3, "in use by granlmp pid 4242 on 'elsewhere.example'", f"remove {lock}")
    record(1, "a lock taken on another host (cannot be checked)", f"granlmp run tiny.toml --out {out}",
           proc.returncode, line, {out: "DIR"})
    assert [p.name for p in out.iterdir()] == ["run.lock"], "the refused run wrote into DIR"


def test_lock_released_on_a_stopped_run_and_nothing_left(tiny, tmp_path):
    """LAMMPS refuses r = 0 before it writes anything: exit 3, no lock, no manifest, no directory."""
    out = tmp_path / "run"
    proc = cli("run", tiny, "--engine", "lammps", "--set", "system.restitution=0", "--out", out, "--quiet")
    line = refused(proc, 3, "stopped", "restitution")
    record(1, "a run the engine refuses (LAMMPS at r = 0)",
           f"granlmp run tiny.toml --engine lammps --set system.restitution=0 --out {out}",
           proc.returncode, line, {out: "DIR"})
    assert not out.exists(), list(out.iterdir())


def test_ctrl_c_releases_the_lock_and_resume_takes_the_engine_from_the_manifest(tiny, tmp_path):
    out = tmp_path / "run"
    run = _start_run(tiny, out, "--engine", "lammps", "--set", "run.sampling_time=200")
    try:
        _wait_for(lambda: _rows(out / "timeseries.csv") > 20, proc=run)
        run.send_signal(signal.SIGINT)
        status = run.wait(timeout=TIMEOUT_S)
        stderr = run.stderr.read()
    finally:
        if run.poll() is None:
            run.kill()
    assert status == 130 and "Traceback" not in stderr, stderr
    rd = RunDir(out)
    assert rd.summary_status() == "interrupted"
    assert not rd.lock_file.exists(), "Ctrl-C left the lock behind"
    record(1, "Ctrl-C (SIGINT) during a run: summary.json says interrupted, run.lock is gone",
           f"granlmp run tiny.toml --engine lammps --out {out} --quiet", status, stderr.strip() or "(none)",
           {out: "DIR"})
    rerun = cli("run", tiny, "--engine", "lammps", "--set", "run.sampling_time=200", "--out", out, "--quiet")
    line = refused(rerun, 3, "holds an unfinished run of this scene", "--resume --out")
    record(2, "a fresh run of the same scene into its unfinished directory",
           f"granlmp run tiny.toml --engine lammps --out {out}", rerun.returncode, line, {out: "DIR"})
    resumed = cli("run", "--resume", "--out", out, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert rd.summary_status() == "complete" and rd.read_summary()["engine"] == "lammps"
    record(3, "--resume without --engine (the manifest says lammps): the LAMMPS run completes",
           f"granlmp run --resume --out {out} --quiet", resumed.returncode, resumed.stderr.strip() or "(none)",
           {out: "DIR"})


# ----------------------------------------------------------------------------- 2. the manifest
def test_manifest_names_engine_scene_and_version(complete_run):
    import granlmp
    manifest = RunDir(complete_run).read_manifest()
    assert manifest["engine"] == "reference"
    assert manifest["scene_sha256"] == scene_digest(load_scene(complete_run / "scene.toml"))
    assert manifest["granlmp_version"] == granlmp.__version__ and manifest["created"]


@pytest.mark.parametrize("case", ["other scene", "other engine", "foreign file", "foreign file --overwrite",
                                  "no manifest"])
def test_out_holding_something_else_is_refused(case, tiny, complete_run, tmp_path):
    out = _copy_run(complete_run, tmp_path / "run")
    args = ["run", tiny, "--out", out, "--quiet"]
    expect = {"other scene": "holds a run of another scene", "other engine": "holds a run on engine 'reference'",
              "foreign file": "holds files granlmp did not write (notes.txt)",
              "foreign file --overwrite": "holds files granlmp did not write (notes.txt)",
              "no manifest": "holds run files without a manifest.json"}[case]
    if case == "other scene":
        args += ["--set", "run.seed=2"]
    elif case == "other engine":
        args += ["--engine", "lammps"]
    elif case.startswith("foreign file"):
        (out / "notes.txt").write_text("mine\n")
        args += ["--overwrite"] if case.endswith("--overwrite") else []
    else:
        (out / "manifest.json").unlink()
    before = sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir())
    proc = cli(*args)
    line = refused(proc, 3, "refused", expect)
    record(2, f"--out holding {case}", "granlmp " + " ".join(map(str, args)), proc.returncode, line,
           {out: "DIR", tiny: "tiny.toml"})
    assert sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir()) == before, "a refused run changed DIR"


def test_overwrite_replaces_only_granlmp_files(tiny, complete_run, tmp_path):
    out = _copy_run(complete_run, tmp_path / "run")
    proc = cli("run", tiny, "--set", "run.seed=2", "--out", out, "--quiet", "--overwrite")
    assert proc.returncode == 0, proc.stderr
    rd = RunDir(out)
    assert rd.read_summary()["seed"] == 2
    assert rd.read_manifest()["scene_sha256"] == scene_digest(rd.read_scene())
    record(2, "--overwrite on a directory holding another run: granlmp's files replaced, the run completes",
           f"granlmp run tiny.toml --set run.seed=2 --out {out} --quiet --overwrite", 0,
           proc.stderr.strip() or "(none)", {out: "DIR"})


def test_rerun_of_a_complete_run_says_so_and_runs_nothing(tiny, complete_run, tmp_path):
    out = _copy_run(complete_run, tmp_path / "run")
    before = (out / "summary.json").stat().st_mtime_ns
    proc = cli("run", tiny, "--out", out)
    assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr
    assert f"complete: {out} (already complete" in proc.stdout
    assert (out / "summary.json").stat().st_mtime_ns == before
    record(2, "the same scene into its own complete directory", f"granlmp run tiny.toml --out {out}", 0,
           proc.stdout.strip(), {out: "DIR"})


def test_runner_reuses_complete_runs_and_refuses_another_engines(tiny, complete_run, tmp_path):
    from granlmp.scene import SceneError
    from granlmp.workflows.runner import RunTask, run_state, run_tasks
    out = _copy_run(complete_run, tmp_path / "run")
    scene = load_scene(tiny)
    task = RunTask("ref", scene, "reference", out)
    assert run_state(task) == "complete"
    assert run_tasks([task], jobs=1, log=lambda *_: None)["ref"]["status"] == "complete"
    wrong = RunTask("lmp", scene, "lammps", out)
    assert run_state(wrong) == "stale"
    with pytest.raises(SceneError, match="holds a run of another scene"):
        run_tasks([wrong], jobs=1, log=lambda *_: None)


# ----------------------------------------------------------------------------- 3. --resume
def test_resume_refusals(tiny, complete_run, tmp_path):
    out = _copy_run(complete_run, tmp_path / "run")
    proc = cli("run", "--resume", "--out", out, "--engine", "lammps")
    line = refused(proc, 2, "--engine: 'lammps', but", "holds a 'reference' run")
    record(3, "--resume with an --engine that disagrees with the manifest",
           f"granlmp run --resume --out {out} --engine lammps", proc.returncode, line, {out: "DIR"})
    proc = cli("run", "--resume", "--out", out)
    assert proc.returncode == 0 and "already complete; nothing to resume" in proc.stdout
    record(3, "--resume of a complete run", f"granlmp run --resume --out {out}", 0, proc.stdout.strip(), {out: "DIR"})
    (out / "manifest.json").unlink()
    proc = cli("run", "--resume", "--out", out)
    line = refused(proc, 3, "no manifest.json")
    record(3, "--resume of a directory without manifest.json", f"granlmp run --resume --out {out}",
           proc.returncode, line, {out: "DIR"})
    proc = cli("run", "--resume", "--out", tmp_path / "nothing")
    line = refused(proc, 2, "no such run directory")
    record(3, "--resume of a directory that does not exist", "granlmp run --resume --out DIR", proc.returncode, line,
           {tmp_path / "nothing": "DIR"})
    assert not (tmp_path / "nothing").exists()


# ----------------------------------------------------------------------------- 4. fit and solve
def _spoil(out: Path, case: str) -> str:
    """Damage a copy of a complete run as ``case`` says; return the file the refusal must name."""
    prof = out / "profiles.csv"
    text = prof.read_text()
    summary = json.loads((out / "summary.json").read_text())
    if case == "interrupted":
        summary["status"] = "interrupted"
    elif case == "n_particles":
        summary["n_particles"] += 1
    elif case == "seed":
        summary["seed"] += 1
    elif case == "engine":
        summary["engine"] = "lammps"
    (out / "summary.json").write_text(json.dumps(summary))
    if case in ("interrupted", "n_particles", "seed", "engine"):
        return "summary.json"
    prof.write_bytes({"empty": b"", "header only": text.splitlines(True)[0].encode(),
                      "binary": bytes(range(256)) * 4, "truncated": text[: len(text) // 2].encode(),
                      "truncated at a line": "".join(text.splitlines(True)[:3]).encode(),
                      "non-numeric": _first_cell(text, "abc").encode()}[case])
    return "profiles.csv"


FIT_CASES = {"interrupted": "status 'interrupted': the run is not complete",
             "n_particles": "n_particles = 31, but scene.toml says 30",
             "seed": "seed = 2, but scene.toml says 1",
             "engine": "engine 'lammps', but manifest.json says 'reference'",
             "empty": "empty", "header only": "0 rows, but the scene has 5 bins",
             "binary": "not text", "truncated": "truncated", "truncated at a line": "2 rows, but the scene has 5 bins",
             "non-numeric": "line 2, column 'x': 'abc' is not a number"}


def _first_cell(text: str, value: str) -> str:
    lines = text.splitlines(True)
    lines[1] = value + lines[1][lines[1].index(","):]
    return "".join(lines)


@pytest.mark.slow  # about 30 s on 2 cores; the default run's budget is 10 min (Ctrl-C then resume stays in it)
def test_a_sigkill_after_one_block_loses_at_most_that_block(tmp_path):
    """A checkpoint is written by work done as well as by time (granlmp.reference.engine:
    CHECKPOINT_MIN_SECONDS, one block of the sampling window): a ``granlmp run`` killed with
    SIGKILL as soon as its first checkpoint appears, long before the 300 s periodic one,
    resumes from it to the uninterrupted run's files, bit for bit.  80000 time units take about
    10 s of the compiled loop on a free core, five times the 2 s before the first checkpoint."""
    scene = scene_from_dict({"name": "killed", "system": {"n_particles": 400, "length": 40.0, "width": 40.0,
                                                          "restitution": 0.95},
                             "run": {"seed": 3, "equilibration_time": 20.0, "sampling_time": 80000.0,
                                     "sample_interval": 1.0, "blocks": 10},
                             "measure": {"bins": 10, "mean_free_path": True, "velocity_histograms": True}})
    scene_file = tmp_path / "killed.toml"
    scene_file.write_text(scene.to_toml())
    whole, part = tmp_path / "whole", tmp_path / "part"
    command = [sys.executable, "-m", "granlmp.cli", "run", str(scene_file), "--quiet", "--out"]
    subprocess.run(command + [str(whole)], check=True)
    proc = subprocess.Popen(command + [str(part)])
    try:
        deadline = time.monotonic() + 240
        while not RunDir(part).checkpoint_file.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL  # killed, not finished
    assert RunDir(part).checkpoint_file.exists() and not RunDir(part).summary_file.exists()
    done = subprocess.run([sys.executable, "-m", "granlmp.cli", "run", "--resume", "--quiet", "--out", str(part)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    line = one_line(done.stderr)
    assert "took over the stale lock" in line
    record(3, "SIGKILL at the first checkpoint by work done (one block of the sampling window), then --resume: "
              "timeseries, profiles and histograms equal the uninterrupted run's", "granlmp run --resume --out DIR",
           done.returncode, line, {part: "DIR", proc.pid: "PID"})
    for name in ("timeseries.csv", "profiles.csv", "velocity_hist.npz"):
        assert (part / name).read_bytes() == (whole / name).read_bytes(), name


@pytest.mark.parametrize("case", list(FIT_CASES))
def test_fit_refuses_a_run_it_cannot_trust(case, complete_run, tmp_path):
    out = _copy_run(complete_run, tmp_path / "run")
    name = _spoil(out, case)
    proc = cli("fit", out, "--out", tmp_path / "fit.json")
    line = refused(proc, 2, f"{out / name}: ", FIT_CASES[case])
    record(4, f"granlmp fit: {name} {case}", f"granlmp fit {out} --out fit.json", proc.returncode, line,
           {out: "DIR"})
    assert not (tmp_path / "fit.json").exists()


def test_fit_and_solve_never_replace_what_is_not_a_regular_file(complete_run, tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    solve = ["solve", "--n-particles", "100", "--width", "10", "--length", "20", "--restitution", "0.9", "--out"]
    for command, target, kind in ((["fit", complete_run, "--out"], "/dev/null", "a character device"),
                                  (["fit", complete_run, "--out"], tmp_path, "a directory"),
                                  (solve, "/dev/null", "a character device"), (solve, fifo, "a FIFO")):
        proc = cli(*command, target, timeout=60)
        line = refused(proc, 2, f"{target}: is {kind}")
        record(4, f"granlmp {command[0]} --out {kind}", f"granlmp {command[0]} ... --out {target}", proc.returncode,
               line, {tmp_path: "DIR", complete_run: "RUN"})
    assert Path("/dev/null").is_char_device() and fifo.is_fifo()


# ----------------------------------------------------------------------------- 5. bounds
BOUNDS = {
    "box 1e5 x 1e5": (["--set", "system.length=1e5", "--set", "system.width=1e5", "--set", "system.n_particles=10"],
                      "system.length: 1e+10 d^2 of box"),
    "box 1e7 x 1e7": (["--set", "system.length=1e7", "--set", "system.width=1e7", "--set", "system.n_particles=10"],
                      "system.length: 1e+14 d^2 of box"),
    "sampling_time 1e300": (["--set", "run.sampling_time=1e300"], "run.sampling_time: 2e+300 time-series rows"),
    "sample_interval 1e-300": (["--set", "run.sample_interval=1e-300"], "run.sample_interval: 2.5e+301 time-series rows"),
    "equilibration_time 1e300": (["--set", "run.equilibration_time=1e300"], "run.equilibration_time: 2e+300 time-series rows"),
    "bins 1e9": (["--set", "measure.bins=1000000000"], "measure.bins: 1e+09 bins (with 4 blocks)"),
    "velocity_bins 1e9": (["--set", "measure.velocity_bins=1000000000"], "measure.velocity_bins: 1e+09 velocity bins"),
    "n_particles 1e8 in 2e4 x 2e4": (["--set", "system.n_particles=100000000", "--set", "system.length=20000",
                                      "--set", "system.width=20000", "--set", "system.placement=\"lattice\""],
                                     "system.n_particles: 1e+08 disks"),
    "n_particles 2e6 in 1e4 x 1e4 (together too much)": (
        ["--set", "system.n_particles=2000000", "--set", "system.length=10000", "--set", "system.width=10000"],
        "with the rest of this scene"),
}


@pytest.mark.parametrize("case, command", [(case, "check") for case in BOUNDS] +
                         [("box 1e7 x 1e7", "run"), ("sampling_time 1e300", "run")])
def test_bounds_refuse_before_allocating(case, command, tiny, tmp_path):
    overrides, expected = BOUNDS[case]
    out = tmp_path / "run"
    args = [command, tiny, *overrides] + (["--out", out] if command == "run" else [])
    proc = cli(*args, capped=True, timeout=60)
    line = refused(proc, 2, expected, "allowed <=", "on this machine")
    if command == "check":
        record(5, case, f"granlmp check tiny.toml {' '.join(overrides)}", proc.returncode, line, {tiny: "tiny.toml"})
    assert not out.exists()


def test_solve_grid_is_bounded(tmp_path):
    proc = cli("solve", "--n-particles", "100", "--width", "10", "--length", "20", "--restitution", "0.9",
               "--grid", "100000000", "--out", tmp_path / "z.csv", capped=True, timeout=60)
    line = refused(proc, 2, "--grid: 100000000 is out of range; allowed [2, 1000000]")
    record(5, "solver grid 1e8", "granlmp solve ... --grid 100000000", proc.returncode, line)
    assert not (tmp_path / "z.csv").exists()


@pytest.mark.parametrize("case", ["/dev/zero", "a directory", "a FIFO", "2 MB file"])
def test_scene_path_that_is_not_a_small_regular_file(case, tmp_path):
    if case == "/dev/zero":
        path, expected = Path("/dev/zero"), "is a character device, not a regular file"
    elif case == "a directory":
        path, expected = tmp_path, "is a directory, not a regular file"
    elif case == "a FIFO":
        path, expected = tmp_path / "fifo", "is a FIFO, not a regular file"
        os.mkfifo(path)
    else:
        path, expected = tmp_path / "big.toml", "larger than 1048576 bytes"
        path.write_text('name = "big"\n' + "# padding\n" * 200_000)
    for command in ("check", "run"):
        proc = cli(command, path, *(["--out", tmp_path / "run"] if command == "run" else []), capped=True, timeout=30)
        line = refused(proc, 2, f"{path}: (file): {expected}")
        if command == "check":
            record(5, f"scene path: {case}", f"granlmp check {path}", proc.returncode, line, {tmp_path: "DIR"})
    assert not (tmp_path / "run").exists()


def test_file_invalid_alone_is_accepted_with_its_overrides(tiny, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("length = 10.0", "length = 1e7").replace("width = 10.0", "width = 1e7"))
    assert refused(cli("check", bad, capped=True), 2, "system.length: 1e+14 d^2 of box")
    fixed = ["--set", "system.length=10.0", "--set", "system.width=10.0"]
    proc = cli("check", bad, *fixed, capped=True)
    assert proc.returncode == 0, proc.stderr
    assert load_scene(bad, {"system.length": 10.0, "system.width": 10.0}) == load_scene(tiny)
    run = cli("run", bad, *fixed, "--out", tmp_path / "run", "--quiet")
    assert run.returncode == 0, run.stderr
    record(5, "a file invalid alone (box 1e7 x 1e7), valid with its overrides: accepted by check and run",
           "granlmp check bad.toml --set system.length=10.0 --set system.width=10.0", 0,
           proc.stderr.strip(), {bad: "bad.toml"})


# ----------------------------------------------------------------------------- 6. names
@pytest.mark.parametrize("name", ["a\\nb", "../up", "-x", "", "n" * 65, "spaced name"])
def test_scene_name_outside_the_safe_set(name, tiny, tmp_path):
    out = tmp_path / "run"
    for command in ("check", "run") if name == "a\\nb" else ("check",):
        proc = cli(command, tiny, "--set", f'name="{name}"', *(["--out", out] if command == "run" else []))
        line = refused(proc, 2, "name: ", "is not allowed; allowed 1-64 characters of A-Z a-z 0-9 . _ - +")
        if command == "check":
            record(6, f"name {name!r}", f"granlmp check tiny.toml --set 'name=\"{name}\"'", proc.returncode, line)
    assert not out.exists()


def test_safe_names_still_pass(tiny):
    for name in ("fig2_r0.995", "tc-scan-1e-06", "a+b", "x" * 64):
        assert cli("check", tiny, "--set", f'name="{name}"').returncode == 0


# ----------------------------------------------------------------------------- 7. file system
def test_out_is_an_existing_file(tiny, tmp_path):
    out = tmp_path / "afile"
    out.write_text("keep me\n")
    proc = cli("run", tiny, "--out", out, "--quiet")
    line = refused(proc, 2, f"{out}: exists and is not a directory")
    record(7, "--out is an existing file", f"granlmp run tiny.toml --out {out}", proc.returncode, line,
           {tmp_path: "DIR"})
    assert out.read_text() == "keep me\n"


def _in_private_mount(tmp_path: Path, options: str, command: list) -> tuple[int, str, list[str]]:
    """Run ``command`` with a tmpfs (``options``) mounted on tmp_path/mnt in a private mount
    namespace (gone with the process); returns (exit status, stderr, what the mount holds)."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    err, listing = tmp_path / "stderr.txt", tmp_path / "listing.txt"
    cmd = " ".join(f"'{c}'" for c in command)
    script = (f"mount -t tmpfs -o {options} tmpfs '{mnt}' || exit 99; {cmd} 2>'{err}'; rc=$?; "
              f"find '{mnt}' -mindepth 1 -printf '%P %s\\n' >'{listing}'; exit $rc")
    for prefix in (["unshare", "-m"], ["unshare", "-r", "-m"]):
        proc = subprocess.run(prefix + ["sh", "-c", script], capture_output=True, text=True, timeout=TIMEOUT_S)
        if proc.returncode != 99 and "unshare:" not in proc.stderr:
            return proc.returncode, err.read_text(), listing.read_text().splitlines()
    pytest.skip(f"cannot mount a tmpfs in a private namespace: {proc.stderr.strip()}")


def test_read_only_file_system(tiny, tmp_path):
    out = tmp_path / "mnt" / "run"
    status, stderr, held = _in_private_mount(tmp_path, "ro", [sys.executable, "-m", "granlmp.cli", "run", str(tiny),
                                                              "--out", str(out), "--quiet"])
    line = one_line(stderr)
    assert status == 3 and f"{out}: Read-only file system" in line, stderr
    record(7, "--out on a read-only file system", f"granlmp run tiny.toml --out {out}", status, line,
           {tmp_path / "mnt": "RO"})
    assert held == []


def test_disk_full_leaves_no_temporary_file(tiny, tmp_path):
    out = tmp_path / "mnt" / "run"
    status, stderr, held = _in_private_mount(tmp_path, "size=64k", [sys.executable, "-m", "granlmp.cli", "run",
                                                                     str(tiny), "--out", str(out), "--quiet"])
    line = one_line(stderr)
    assert status == 3 and "No space left on device" in line and str(out) in line, stderr
    record(7, "a full disk during a run (a 64 kB tmpfs)", f"granlmp run tiny.toml --out {out}", status, line,
           {tmp_path / "mnt": "FULL"})
    assert not [h for h in held if h.split("/")[-1].split()[0].startswith(".")], held
    assert not any(h.startswith("run/run.lock") for h in held), held
    assert not any(h.startswith("run/summary.json") for h in held), held


def test_trajectory_larger_than_the_free_space_is_refused_before_running(tiny, tmp_path):
    out = tmp_path / "mnt" / "run"
    status, stderr, held = _in_private_mount(tmp_path, "size=64k", [sys.executable, "-m", "granlmp.cli", "run",
                                                                     str(tiny), "--out", str(out), "--quiet", "--set",
                                                                     "measure.trajectory_interval=0.5"])
    line = one_line(stderr)
    assert status == 3 and "refused" in line and "kB free" in line and "trajectory_interval = 0.5" in line, stderr
    record(5, "trajectory frames beyond the free space (a 64 kB tmpfs)",
           f"granlmp run tiny.toml --out {out} --set measure.trajectory_interval=0.5", status, line,
           {tmp_path / "mnt": "SMALL"})
    assert held == [], held


def test_permission_denied_is_one_line(tiny, tmp_path, monkeypatch, capsys):
    """Simulated (root ignores permissions): the run directory cannot be created."""
    def denied(self):
        raise PermissionError(errno.EACCES, "Permission denied", str(self.path))
    monkeypatch.setattr(RunDir, "create", denied)
    out = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(out), "--quiet"]) == 3
    line = one_line(capsys.readouterr().err)
    assert line == f"granlmp run: error: {out}: Permission denied"
    record(7, "permission denied on --out (simulated: EACCES from mkdir)", f"granlmp run tiny.toml --out {out}", 3,
           line, {tmp_path: "DIR"})


def test_full_disk_on_fit_output_leaves_no_temporary(complete_run, tmp_path, monkeypatch, capsys):
    """Simulated ENOSPC at the fsync of fit.json: exit 3, one line naming fit.json, no .tmp left."""
    import granlmp.rundir as rundir

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(rundir.os, "fsync", full)
    target = tmp_path / "fit.json"
    # (--domain box: on the tiny 5-bin box the fit runs its constants to their bounds, 3 s on the
    # box against 39 s on the centres' domain; what is tested here is the failed write)
    assert main(["fit", str(complete_run), "--out", str(target), "--domain", "box"]) == 3
    line = one_line("\n".join(ln for ln in capsys.readouterr().err.splitlines() if "warning" not in ln))
    assert line == f"granlmp fit: error: {target}: No space left on device"
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a temporary or partial fit.json was left"
    record(7, "a full disk writing fit.json (simulated: ENOSPC from fsync)", f"granlmp fit RUN --out {target}", 3,
           line, {tmp_path: "DIR"})


# ----------------------------------------------------------------------------- 8. the wheel
def test_wheel_installs_into_a_clean_venv_and_runs_outside_the_checkout(tmp_path):
    """pip wheel, python -m venv (no system site packages), pip install, then granlmp check and a
    short LAMMPS run from a directory outside the checkout, with nothing of the checkout on the path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    t0 = time.monotonic()
    source = tmp_path / "source"  # a copy, so that the build leaves nothing in the checkout
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "granlmp", "reference_sim", "analysis", "benchmarks", "inputs"):
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(REPO / name, source / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"), str(source)],
                   check=True, capture_output=True, env=env, timeout=600, cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("granlmp-*.whl")
    shipped = {n.split("/", 1)[1] for n in zipfile.ZipFile(wheel).namelist() if n.startswith("granlmp_inputs/")}
    bundled = {str(p.relative_to(INPUTS)) for p in INPUTS.rglob("*") if p.is_file() and "__pycache__" not in p.parts}
    assert bundled <= shipped, f"inputs/ files missing from the wheel: {sorted(bundled - shipped)}"
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env, timeout=300)
    assert "include-system-site-packages = false" in (venv / "pyvenv.cfg").read_text()
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], check=True, capture_output=True, env=env,
                   timeout=1200)
    install_s = time.monotonic() - t0
    away = tmp_path / "elsewhere"
    away.mkdir()
    where = subprocess.run([str(py), "-c", "import granlmp, granlmp.paths as p; print(granlmp.__file__); "
                            "print(p.DEFAULT_SCENE); print(p.LAMMPS_INPUTS / 'heated_box.in')"],
                           capture_output=True, text=True, env=env, cwd=away, check=True).stdout.split()
    assert all(str(venv) in w and str(REPO) not in w for w in where), where
    (site,) = venv.glob("lib/python*/site-packages")  # names that cannot clash with another project's
    assert not (site / "analysis").exists() and not (site / "benchmarks").exists()
    assert (site / "granlmp" / "analysis" / "theory" / "hydro.py").is_file()
    api = subprocess.run([str(py), "-c", "import granlmp; r = granlmp.run('demo', out='api', overrides="
                          "{'run.sampling_time': 20.0, 'run.equilibration_time': 10.0}); "
                          "print(r.outcome, len(r.profiles), r.manifest['engine'], r.manifest['git_commit'])"],
                         capture_output=True, text=True, env=env, cwd=away, timeout=TIMEOUT_S)
    assert api.returncode == 0 and api.stdout.split() == ["complete", "20", "reference", "None"], api.stderr
    granlmp = str(venv / "bin" / "granlmp")
    check = subprocess.run([granlmp, "check", where[1]], capture_output=True, text=True, env=env, cwd=away,
                           timeout=TIMEOUT_S)
    assert check.returncode == 0 and 'name = "demo"' in check.stdout, check.stderr
    run = subprocess.run([granlmp, "run", where[1], "--engine", "lammps", "--set", "run.sampling_time=20",
                          "--set", "run.equilibration_time=10", "--out", "lmp", "--quiet"],
                         capture_output=True, text=True, env=env, cwd=away, timeout=TIMEOUT_S)
    assert run.returncode == 0, run.stderr
    assert RunDir(away / "lmp").summary_status() == "complete"
    assert where[2] in (away / "lmp" / "lammps_command.txt").read_text()
    record(8, f"the wheel in a clean venv (build and install {install_s:.0f} s), run from elsewhere",
           "granlmp check SITE/granlmp_inputs/scenes/demo.toml; granlmp run ... --engine lammps --out lmp", 0,
           "(none) both complete, reading the bundled scene and LAMMPS input from site-packages")


def test_checkout_reads_its_own_inputs():
    """From a checkout (editable or PYTHONPATH) the inputs are the tree's own inputs/."""
    assert INPUTS == REPO / "inputs" and DEFAULT_SCENE.is_file()


# ----------------------------------------------------------------------------- 9. hostile checkpoints
FORGE_SCENE = TINY.replace("sampling_time = 20.0", "sampling_time = 40.0")


@pytest.fixture(scope="module")
def interrupted_run(tmp_path_factory) -> Path:
    """A reference run of the tiny scene stopped at t > 21 with its checkpoint, as `granlmp run` leaves it."""
    import granlmp.reference
    import granlmp.runs
    from granlmp.scene import scene_from_toml

    scene = scene_from_toml(FORGE_SCENE)
    out = tmp_path_factory.mktemp("forge") / "run"
    RunDir(out).create()
    granlmp.runs.write_manifest(RunDir(out), scene, "reference")
    summary = granlmp.reference.run_scene(scene, out, quiet=True, _stop_requested=lambda sim: sim.time > 21.0)
    assert summary["status"] == "interrupted"
    granlmp.runs.finish_manifest(RunDir(out), "interrupted")
    return out


def _forge(out: Path, edit) -> None:
    """Edit the checkpoint's state and write it back with a recomputed checksum (a forger's file)."""
    import granlmp.runs
    from granlmp.checkpoint import read_checkpoint, write_checkpoint
    from granlmp.reference.engine import CHECKPOINT_VERSION

    path = RunDir(out).checkpoint_file
    state = read_checkpoint(path, engine="reference", version=CHECKPOINT_VERSION)
    edit(state, state["simulation"]["arrays"])
    write_checkpoint(path, state, engine="reference", version=CHECKPOINT_VERSION,
                     scene_sha256=scene_digest(RunDir(out).read_scene()))
    granlmp.runs.finish_manifest(RunDir(out), None)  # the forger lists its file's hash too


def _overlap(state, a):
    """Disk 1 moved 0.3 d from disk 0, into disk 0's cell list (the lists stay whole)."""
    t = float(a["acc"][7])  # core.A_TIME
    nx, ny = state["simulation"]["grid"]
    ny_cells, cell_x = ny, a["prm"][2]
    head, nxt, prv, cx, cy = a["head"], a["nxt"], a["prv"], a["cx"], a["cy"]
    k, i = 1, 0
    p, q = prv[k], nxt[k]
    if p >= 0:
        nxt[p] = q
    else:
        head[cx[k] * ny_cells + cy[k]] = q
    if q >= 0:
        prv[q] = p
    c = cx[i] * ny_cells + cy[i]
    nxt[k], prv[k] = head[c], -1
    if head[c] >= 0:
        prv[head[c]] = k
    head[c] = k
    cx[k], cy[k] = cx[i], cy[i]
    xi, yi = a["rx"][i] + a["vx"][i] * (t - a["tloc"][i]), a["ry"][i] + a["vy"][i] * (t - a["tloc"][i])
    up = xi + 0.3 <= (cx[i] + 1) * cell_x and xi + 0.3 <= 9.5
    a["rx"][k], a["ry"][k], a["tloc"][k] = xi + (0.3 if up else -0.3), yi, t
    a["cross_dir"][k], a["cross_t"][k] = -1, np.inf


FORGED = {  # case: (edit(state, arrays), what the one line names)
    "head out of range": (lambda st, a: a["head"].__setitem__(0, 10 ** 9), "key 'head' holds 1000000000"),
    "nxt out of range": (lambda st, a: a["nxt"].__setitem__(3, -7), "key 'nxt' holds -7"),
    "partner out of range": (lambda st, a: a["partner"].__setitem__(2, 30 + 5), "key 'partner' holds 35"),
    "cx out of range": (lambda st, a: a["cx"].__setitem__(4, 999), "key 'cx' holds 999"),
    "cy negative": (lambda st, a: a["cy"].__setitem__(4, -3), "key 'cy' holds -3"),
    "a tree stored (the calendar is rebuilt, never read)": (
        lambda st, a: a.update(tree=np.full(64, 10 ** 6)), "key 'arrays' must hold"),
    "a cycle in the cell lists": (lambda st, a: a["nxt"].__setitem__(int(a["head"][a["head"] >= 0][0]),
                                                                      int(a["head"][a["head"] >= 0][0])), "'nxt'"),
    "NaN position": (lambda st, a: a["rx"].__setitem__(0, np.nan), "key 'rx' holds nan"),
    "infinite velocity": (lambda st, a: a["vx"].__setitem__(0, np.inf), "key 'vx' holds inf"),
    "velocity 1e300": (lambda st, a: a["vy"].__setitem__(0, 1e300), "key 'vx, vy' holds 1e+300"),
    "a disk at x = 1e6": (lambda st, a: a["rx"].__setitem__(5, 1e6), "key 'rx' holds 1000000.0"),
    "two disks overlapping": (_overlap, "overlapping by 0.7"),
    "prm[restitution] = 0.5 (the scene's 0.9)": (lambda st, a: a["prm"].__setitem__(4, 0.5),
                                                "key 'prm' [restitution] is 0.5, the scene's is 0.9"),
    "time NaN": (lambda st, a: a["acc"].__setitem__(7, np.nan), "key 'acc' holds nan"),
    "the random-number cursor past its buffer": (lambda st, a: a["cnt"].__setitem__(7, 10 ** 8),
                                                "'cnt' [random-number cursor] is 100000000"),
    "stop index of another schedule": (lambda st, a: st.update(stop_index=3), "'last_stop_time'"),
    "block sums NaN": (lambda st, a: st["stop_loop"]["b_prof"].__setitem__((0, 1, 0), np.nan), "key 'b_prof' holds nan"),
}


@pytest.mark.parametrize("case", list(FORGED))
def test_a_forged_checkpoint_is_refused_before_any_kernel_sees_it(case, interrupted_run, tmp_path):
    """A checkpoint with a valid checksum whose arrays would index out of bounds (once a write fault,
    exit 139, run.lock left) or hold another physics: one line naming the key and the bound, exit 3,
    the lock released, the directory as it was."""
    out = _copy_run(interrupted_run, tmp_path / "run")
    edit, needle = FORGED[case]
    _forge(out, edit)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir())
    proc = cli("run", "--resume", "--out", out, "--quiet", capped=True, timeout=60)
    line = refused(proc, 3, f"cannot resume from {out}", needle)
    record(9, f"a forged checkpoint (checksum recomputed): {case}", "granlmp run --resume --out DIR",
           proc.returncode, line, {out: "DIR"})
    assert not (out / "run.lock").exists()
    assert sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir()) == before


def test_a_zip_bomb_checkpoint_is_refused_before_it_is_inflated(interrupted_run, tmp_path):
    """A checkpoint of ~70 kB whose one deflated member inflates to 64 MiB, past the bound the scene
    allows (4 x its run's memory plan + 16 MiB = ~17 MB for the tiny scene): refused from the zip's
    central directory, before anything is inflated (the process runs under a 3 GiB address-space cap)."""
    from granlmp.checkpoint import checkpoint_bound

    out = _copy_run(interrupted_run, tmp_path / "run")
    path = RunDir(out).checkpoint_file
    with zipfile.ZipFile(path) as zf:
        members = {info.filename: zf.read(info) for info in zf.infolist()}
    chunk = bytes(1 << 20)  # streamed: the test never holds more than 1 MiB of it
    with zipfile.ZipFile(path, "w") as zf:  # the archive's own members, stored; one more, deflated
        for name, data in members.items():
            zf.writestr(name, data)
        bomb = zipfile.ZipInfo("a999.npy")
        bomb.compress_type = zipfile.ZIP_DEFLATED
        with zf.open(bomb, "w", force_zip64=True) as fh:
            for _ in range(64):
                fh.write(chunk)
    size = path.stat().st_size
    assert size < 2 << 20
    bound = checkpoint_bound(load_scene(out / "scene.toml"))
    assert bound < 64 << 20
    proc = cli("run", "--resume", "--out", out, "--quiet", capped=True, timeout=60)
    line = refused(proc, 3, "inflates to", f"allowed <= {bound} bytes for this scene")
    record(9, f"a zip bomb checkpoint ({size / 1e3:.0f} kB on disk, a member inflating to 64 MiB)",
           "granlmp run --resume --out DIR", proc.returncode, line, {out: "DIR"})
    assert not (out / "run.lock").exists()


def test_an_array_header_claiming_more_than_its_member_is_refused(interrupted_run, tmp_path):
    """A stored member whose .npy header declares 10^12 floats in a few bytes: refused before numpy
    allocates the array it declares."""
    out = _copy_run(interrupted_run, tmp_path / "run")
    path = RunDir(out).checkpoint_file
    with zipfile.ZipFile(path) as zf:
        members = {info.filename: zf.read(info) for info in zf.infolist()}
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }"
    header += b" " * (118 - len(header)) + b"\n"
    members["a0.npy"] = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + bytes(64)
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    proc = cli("run", "--resume", "--out", out, "--quiet", capped=True, timeout=60)
    line = refused(proc, 3, "declares shape (1000000000000,)")
    record(9, "a checkpoint member whose array header declares 10^12 floats", "granlmp run --resume --out DIR",
           proc.returncode, line, {out: "DIR"})


# ----------------------------------------------------------------------------- 10. writes, links, deletes, stops
@pytest.fixture(scope="module")
def uninterrupted_run(tmp_path_factory) -> Path:
    """The run of :func:`interrupted_run`, not interrupted."""
    import granlmp.reference
    from granlmp.scene import scene_from_toml

    out = tmp_path_factory.mktemp("whole") / "run"
    granlmp.reference.run_scene(scene_from_toml(FORGE_SCENE), out, quiet=True)
    return out


def _file_size_limit(limit: int):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.parametrize("where", ["rewriting the kept rows", "appending the new rows"])
def test_a_resume_under_a_file_size_limit_loses_no_row(where, interrupted_run, uninterrupted_run, tmp_path):
    """``ulimit -f``: once, a resume rewrote timeseries.csv in place, the limit cut it mid-row, and
    the next resume said "complete" with the rows missing.  Now the kept rows go to a temporary
    file renamed into place: a limit below the file's size leaves it as it was; one that cuts the
    appended rows leaves a cut last row, which the next resume drops.  Either way the next resume,
    without the limit, ends with the uninterrupted run's files, bit for bit."""
    out = _copy_run(interrupted_run, tmp_path / "run")
    series = (out / "timeseries.csv").read_bytes()
    limit = len(series) // 2 if where.startswith("rewriting") else len(series) + 300
    proc = subprocess.run([sys.executable, "-m", "granlmp.cli", "run", "--resume", "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=TIMEOUT_S, preexec_fn=_file_size_limit(limit))
    line = refused(proc, 3, "File too large")
    record(10, f"--resume under a file-size limit (ulimit -f) {where}", "granlmp run --resume --out DIR",
           proc.returncode, line, {out: "DIR"})
    if where.startswith("rewriting"):
        assert (out / "timeseries.csv").read_bytes() == series
    assert not list(out.glob(".*.tmp")) and not (out / "run.lock").exists()
    proc = cli("run", "--resume", "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    for name in ("timeseries.csv", "profiles.csv", "velocity_hist.npz"):
        assert (out / name).read_bytes() == (uninterrupted_run / name).read_bytes(), name


@pytest.mark.parametrize("case", ["a row missing", "a garbage row", "a blank row"])
def test_a_time_series_with_a_gap_is_refused_on_resume(case, interrupted_run, tmp_path):
    """The rows up to the checkpoint's last stop must all be there, whole: never "complete" with a gap."""
    out = _copy_run(interrupted_run, tmp_path / "run")
    lines = (out / "timeseries.csv").read_text().splitlines(True)
    lines[5] = {"a row missing": "", "a garbage row": "12,abc,,,\n", "a blank row": "\n"}[case]
    (out / "timeseries.csv").write_text("".join(lines))
    proc = cli("run", "--resume", "--out", out, "--quiet")
    status, needle = (3, "expected 44, the first missing or extra at row 5") if case == "a row missing" else (2, "line 6")
    line = refused(proc, status, "timeseries.csv", needle)
    record(10, f"--resume with timeseries.csv: {case}", "granlmp run --resume --out DIR", proc.returncode, line,
           {out: "DIR"})
    assert RunDir(out).summary_status() == "interrupted" and not (out / "run.lock").exists()


def test_a_symbolic_link_in_a_run_directory_is_never_written_through(interrupted_run, tmp_path):
    out = _copy_run(interrupted_run, tmp_path / "run")
    outside = tmp_path / "outside.csv"
    outside.write_bytes((out / "timeseries.csv").read_bytes())
    before = outside.read_bytes()
    (out / "timeseries.csv").unlink()
    (out / "timeseries.csv").symlink_to(outside)
    proc = cli("run", "--resume", "--out", out, "--quiet")
    line = refused(proc, 3, "timeseries.csv: is a symbolic link")
    record(10, "--resume of a directory whose timeseries.csv is a symbolic link to a file outside",
           "granlmp run --resume --out DIR", proc.returncode, line, {out: "DIR"})
    assert outside.read_bytes() == before and (out / "timeseries.csv").is_symlink()


@pytest.mark.parametrize("case", ["user files with granlmp-like names", "an edited run file"])
def test_overwrite_removes_only_what_the_manifest_lists(case, tiny, complete_run, tmp_path):
    """--overwrite once deleted a user's lammps.in, checkpoint.docx and .draft.tmp (the patterns of
    OWN_FILES): now it removes the files the manifest lists with their SHA-256, and refuses, before
    removing anything, a directory with anything else or a listed file edited since."""
    out = _copy_run(complete_run, tmp_path / "run")
    if case.startswith("user"):
        for name in ("lammps.in", "checkpoint.docx", ".draft.tmp"):
            (out / name).write_text("mine\n")
        needle = "holds .draft.tmp, checkpoint.docx, lammps.in, which its manifest.json does not list"
    else:
        (out / "profiles.csv").write_text((out / "profiles.csv").read_text() + "\n")
        needle = "profiles.csv: edited since the run wrote it"
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = cli("run", tiny, "--set", "run.seed=2", "--out", out, "--quiet", "--overwrite")
    line = refused(proc, 3, needle)
    record(10, f"--overwrite beside {case}", f"granlmp run tiny.toml --set run.seed=2 --out {out} --overwrite",
           proc.returncode, line, {out: "DIR", tiny: "tiny.toml"})
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_complete_run_is_verified_against_its_manifest(complete_run, interrupted_run, tmp_path):
    import granlmp.runs
    from granlmp.errors import RunDirRefused

    manifest = granlmp.runs.verify_run(RunDir(complete_run))
    assert set(granlmp.runs.VERIFIED_FILES) <= set(manifest["files"])
    assert granlmp.runs.open_run(complete_run, verify=True).status == "complete"
    out = _copy_run(complete_run, tmp_path / "run")
    summary = json.loads((out / "summary.json").read_text())
    summary["pressure_far_wall"] *= 2
    (out / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(RunDirRefused, match="summary.json: edited since the run wrote it") as err:
        granlmp.runs.open_run(out, verify=True)
    record(10, "a complete run whose summary.json was edited, opened with verify", "granlmp.open_run(DIR, "
           "verify=True)", 3, str(err.value), {out: "DIR"})
    with pytest.raises(RunDirRefused, match="status 'interrupted'"):
        granlmp.runs.open_run(interrupted_run, verify=True)


def test_sigint_is_honoured_within_seconds_whatever_the_sample_interval(tmp_path):
    """The thermal wall refills the random numbers every ~10^4 wall hits; the budget of events of a
    kernel call once restarted at every refill, so with stops 1e8 apart SIGINT went unheard for
    30 s and more.  Now the budget holds across refills: exit 130 within 5 s, and a checkpoint that
    restores."""
    from granlmp.checkpoint import read_checkpoint
    from granlmp.reference import params_from_scene
    from granlmp.reference.engine import CHECKPOINT_VERSION
    from reference_sim.simulation import Simulation

    scene_file = tmp_path / "long.toml"
    scene_file.write_text(TINY.replace("sampling_time = 20.0", "sampling_time = 4e8")
                          .replace("sample_interval = 0.5", "sample_interval = 1e8"))
    out = tmp_path / "run"
    proc = _start_run(scene_file, out)
    _wait_for(lambda: RunDir(out).timeseries_file.exists(), proc=proc)
    time.sleep(1.5)  # in the event loop, between two stops 1e8 apart
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail("SIGINT not honoured within 5 s")
    waited = time.monotonic() - sent
    assert proc.returncode == 130, proc.stderr.read()
    rd = RunDir(out)
    assert rd.summary_status() == "interrupted" and not rd.lock_file.exists()
    ck = read_checkpoint(rd.checkpoint_file, engine="reference", version=CHECKPOINT_VERSION)
    sim = Simulation.restore(params_from_scene(rd.read_scene()), ck["simulation"])
    assert sim.time > 0
    record(10, "SIGINT with the thermal wall and sample_interval = 1e8", f"granlmp run long.toml --out DIR "
           f"(SIGINT after 1.5 s)", proc.returncode, f"(checked: exit within {waited:.1f} s, summary "
           "interrupted, the checkpoint restores)", {out: "DIR"})


def test_a_unicode_description_round_trips_and_zero_temperature_is_refused(tiny, tmp_path):
    scene_file = tmp_path / "smile.toml"
    scene_file.write_text(TINY.replace('name = "tiny"', 'name = "tiny"\ndescription = "😀 ünïcode \\u007f"'))
    out = tmp_path / "run"
    proc = cli("run", scene_file, "--out", out, "--quiet", "--set", "run.sampling_time=5",
               "--set", "run.equilibration_time=1", "--set", "run.blocks=2")
    assert proc.returncode == 0, proc.stderr
    proc = cli("check", out / "scene.toml")
    assert proc.returncode == 0 and "😀" in (out / "scene.toml").read_text(encoding="utf-8"), proc.stderr
    record(10, "a scene description \"😀\": the run's scene.toml is read back", "granlmp check DIR/scene.toml",
           proc.returncode, "(checked: exit 0)", {out: "DIR"})
    proc = cli("check", tiny, "--set", "system.initial_temperature=0")
    line = refused(proc, 2, "system.initial_temperature", "allowed > 0")
    record(10, "system.initial_temperature = 0 (disks at rest never reach the heated wall)",
           "granlmp check tiny.toml --set system.initial_temperature=0", proc.returncode, line, {tiny: "tiny.toml"})


@pytest.mark.parametrize("kind", ["summary.json", "scene.toml"])
def test_a_tree_nested_deeper_than_granlmp_reads_is_one_line(kind, complete_run, tmp_path):
    out = _copy_run(complete_run, tmp_path / "run")
    if kind == "summary.json":
        (out / kind).write_text('{"a": ' + "[" * 200_000 + "]" * 200_000 + "}")
        proc = cli("fit", out, "--out", tmp_path / "fit.json")
        status = 2
    else:
        (out / kind).write_text((out / kind).read_text() + "deep = " + "[" * 5000 + "]" * 5000 + "\n")
        proc = cli("check", out / kind)
        status = 2
    line = refused(proc, status, "nested", "allowed <= 64")
    record(10, f"{kind} nested 200,000 (JSON) or 5,000 (TOML) deep", f"granlmp {'fit' if kind == 'summary.json' else 'check'} "
           f"DIR/{kind}", proc.returncode, line, {out: "DIR", tmp_path: "TMP"})


def test_reading_a_small_file_allocates_what_it_holds(tmp_path):
    """Every CSV or JSON read once pre-allocated its 1 GiB limit: under a 1.2 GiB address-space cap
    a 3-line file failed with a MemoryError."""
    path = tmp_path / "small.csv"
    path.write_text("a,b\n1,2\n")
    code = ("import resource; resource.setrlimit(resource.RLIMIT_AS, (1200 << 20, 1200 << 20)); "
            f"from granlmp.paths import read_regular_text; print(len(read_regular_text({str(path)!r}, 1 << 30)))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "8", proc.stderr
