"""Reliability at the limits: the remaining rows of issue 26.

Each case goes through the real command line (``python -m granlmp.cli`` as a subprocess) and
checks the exit status, that stderr is one line without a traceback, what it names, and what
the directory holds afterwards: ``--jobs`` past the machine, a Dask scheduler file that is not
one, fit inputs no run can have, a number written ``1_0``, a run under an address-space or a
file-size limit (both engines), a forged LAMMPS checkpoint or restart file, and a LAMMPS time
series with a gap on resume.  Outcomes are added, as group 11, to the JSON file named by
``GRANLMP_RELIABILITY_REPORT`` (``make reliability-doc``; tests/test_reliability.py writes the others).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granlmp.rundir import RunDir

TIMEOUT_S = 120
GROUP = 11
#: the scene text of the tiny runs (its TOML keys are replaced in place by some tests)
TINY = (Path(__file__).parent / "scenes" / "reliability_tiny.toml").read_text()
_RECORDS: list[dict] = []


@pytest.fixture(scope="module", autouse=True)
def reliability_report():
    """Add this module's cases (group 11) to $GRANLMP_RELIABILITY_REPORT, replacing the group's earlier rows."""
    yield
    path = os.environ.get("GRANLMP_RELIABILITY_REPORT")
    if path:
        try:
            records = json.loads(Path(path).read_text())["records"]
        except (OSError, ValueError, KeyError, TypeError):
            records = []
        records = [r for r in records if r.get("group") != GROUP] + _RECORDS
        Path(path).write_text(json.dumps({"records": records}, indent=1) + "\n")


# ----------------------------------------------------------------------------- helpers
def _limits(memory: int | None = None, file_size: int | None = None):
    def apply():
        if memory is not None:
            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        if file_size is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))
    return apply


def cli(*args, timeout=TIMEOUT_S, memory=None, file_size=None):
    """``python -m granlmp.cli ARGS`` under the given limits (a hang is a failure); runs draw no figure."""
    args = (*args, "--no-figure") if args[:1] == ("run",) else args
    try:
        return subprocess.run([sys.executable, "-m", "granlmp.cli", *map(str, args)], capture_output=True,
                              text=True, timeout=timeout, preexec_fn=_limits(memory, file_size))
    except subprocess.TimeoutExpired:
        pytest.fail(f"granlmp {' '.join(map(str, args))}: no exit within {timeout} s")


def refused(proc, status: int, *needles: str) -> str:
    """Assert exit ``status`` and one line on stderr, no traceback, holding every needle; return it."""
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert proc.returncode == status, (proc.returncode, proc.stderr)
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def record(case: str, command: str, status: int, message: str, where: dict | None = None) -> None:
    """One row of docs/reliability.md; ``where`` maps real paths to their names in the doc."""
    for real, shown in sorted((where or {}).items(), key=lambda kv: -len(str(kv[0]))):
        message, command = message.replace(str(real), shown), command.replace(str(real), shown)
    _RECORDS.append({"group": GROUP, "case": case, "command": command, "exit": status, "message": message})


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


# ----------------------------------------------------------------------------- --jobs, the scheduler file
@pytest.mark.parametrize("scheduler", ["local", "dask"])
def test_jobs_past_the_machine_is_one_line(scheduler, tmp_path):
    """``--scheduler dask --jobs 10000`` once started 10,000 LocalCluster workers (20,000 open
    files, a hang without output): refused before any worker starts, naming --jobs and the range."""
    from granlmp.workflows.executors import jobs_bound

    bound, _ = jobs_bound(f"--scheduler {scheduler}")
    out = tmp_path / "r"
    proc = cli("reproduce", "--out", out, "--jobs", 10000, "--scheduler", scheduler, timeout=60)
    line = refused(proc, 2, "--jobs: 10000 is out of range", f"allowed 1 .. {bound} (")
    record(f"--jobs 10000 with --scheduler {scheduler}", f"granlmp reproduce --out DIR --jobs 10000 "
           f"--scheduler {scheduler}", proc.returncode, line, {out: "DIR"})
    assert not out.exists()


def test_jobs_bound_admits_the_machine_and_refuses_past_it():
    from granlmp.errors import InputError
    from granlmp.workflows.executors import JOBS_PER_CORE, LocalExecutor, check_jobs, jobs_bound

    bound, why = jobs_bound()
    assert bound == JOBS_PER_CORE * (os.cpu_count() or 1) and str(os.cpu_count()) in why
    assert LocalExecutor(bound).jobs == bound and check_jobs(1) == 1
    for jobs in (0, bound + 1, 2.0, True):
        with pytest.raises(InputError, match="--jobs"):
            check_jobs(jobs)
    dask_bound, _ = jobs_bound("--scheduler dask")
    assert 1 <= dask_bound <= bound


SCHEDULER_FILES = {  # case: (the file's bytes, what the one line says)
    "garbage": (b"\x01garbage{", "not JSON"),
    "a JSON list": (b'["tcp://127.0.0.1:8786"]\n', "a JSON array (a list)"),
    "a JSON object without an address": (b'{"type": "Scheduler"}\n', "a JSON object without an address"),
    "binary": (b"\xff\xfe\x00\x00", "not text"),
    "nested 100,000 deep": (b"[" * 100_000 + b"]" * 100_000, "nested deeper than 64"),
}


@pytest.mark.parametrize("case", list(SCHEDULER_FILES))
def test_a_scheduler_file_that_is_not_one_is_one_line(case, tmp_path):
    """A scheduler file that is garbage or a JSON list once gave a traceback: now one line naming the
    file (SceneError, exit 2), before distributed is imported.  One case through the command line
    (importing it takes 3-10 s on a loaded machine), the others as the command line's call."""
    from granlmp.errors import InputError
    from granlmp.workflows.executors import open_executor

    path = tmp_path / "scheduler.json"
    data, needle = SCHEDULER_FILES[case]
    path.write_bytes(data)
    out = tmp_path / "r"
    if case == "a JSON list":
        proc = cli("reproduce", "--out", out, "--scheduler-file", path, timeout=60)
        status, line = proc.returncode, refused(proc, 2, f"--scheduler-file: {path}: ", needle)
        command = "granlmp reproduce --out DIR --scheduler-file FILE"
    else:
        with pytest.raises(InputError) as err:
            open_executor("local", str(path), 2)
        status, line = err.value.exit_status, f"granlmp: error: {err.value}"
        assert status == 2 and "\n" not in line and f"--scheduler-file: {path}: " in line and needle in line, line
        command = "granlmp reproduce --out DIR --scheduler-file FILE (its open_executor call)"
    record(f"a Dask scheduler file that is {case}", command, status, line, {path: "FILE", out: "DIR"})
    assert not out.exists()


# ----------------------------------------------------------------------------- fit inputs out of range
def _edit_profiles(out: Path, column: str, value: str, line: int = 2) -> None:
    rows = (out / "profiles.csv").read_text().splitlines(True)
    header = rows[0].rstrip("\n").split(",")
    cells = rows[line - 1].rstrip("\n").split(",")
    cells[header.index(column)] = value
    rows[line - 1] = ",".join(cells) + "\n"
    (out / "profiles.csv").write_text("".join(rows))


FIT_VALUES = {  # case: (column, cell, what the one line names)
    "a density of 1e308": ("density_ratio", "1e308", "allowed 0 <= density_ratio <= "),
    "a density of -5": ("density_ratio", "-5", "-5.0 is out of range; allowed 0 <= density_ratio"),
    "an infinite density error": ("density_ratio_err", "inf", "'density_ratio_err', line 2: inf"),
    "a temperature of 1e300": ("temperature", "1e300", "allowed 0 <= temperature <= 1000"),
    "a reachable fraction of 2": ("reachable_fraction", "2", "allowed 0 <= reachable_fraction <= 1"),
}


THROUGH_THE_COMMAND_LINE = ("a density of 1e308", "a density of -5")


@pytest.mark.parametrize("case", list(FIT_VALUES))
def test_fit_refuses_values_no_run_has_before_fitting(case, complete_run, tmp_path):
    """A density of -5 once ran 141 s and returned gamma 0.0156: now refused in one line naming the
    file, the column, the row and the range (a bin holds at most all N disks: N / (rho_c W dx)),
    before any fit, also with --trust-edited (which skips only the manifest's hashes)."""
    out = tmp_path / "run"
    shutil.copytree(complete_run, out)
    column, cell, needle = FIT_VALUES[case]
    _edit_profiles(out, column, cell)
    if case not in THROUGH_THE_COMMAND_LINE:  # the reader the command calls first (a subprocess costs 3-8 s)
        from granlmp.errors import InputError
        from granlmp.workflows.rundata import run_profile

        with pytest.raises(InputError) as err:
            run_profile(out)
        line = f"granlmp: error: {err.value}"
        assert err.value.exit_status == 2 and f"{out / 'profiles.csv'}: column {column!r}" in line and needle in line
        record(f"granlmp fit: profiles.csv with {case}", "granlmp fit DIR --trust-edited --out fit.json (its reader)",
               2, line, {out: "DIR"})
        return
    t0 = time.monotonic()
    proc = cli("fit", out, "--out", tmp_path / "fit.json", "--trust-edited", timeout=60)
    line = refused(proc, 2, f"{out / 'profiles.csv'}: column {column!r}", needle)
    record(f"granlmp fit --trust-edited: profiles.csv with {case}", "granlmp fit DIR --trust-edited --out fit.json",
           proc.returncode, line, {out: "DIR"})
    assert not (tmp_path / "fit.json").exists() and time.monotonic() - t0 < 30


def test_the_profile_bounds_admit_a_run_and_hold_all_disks_in_one_bin(complete_run):
    """The run's own profiles pass; the density bound is N / (rho_c W dx) (all N disks in one bin)."""
    from granlmp.scene import RHO_CLOSE
    from granlmp.workflows.rundata import check_profiles, profile_bounds, run_profile

    rd = RunDir(complete_run)
    scene = rd.read_scene()
    s = scene.system
    check_profiles(rd.profiles_file, rd.read_profiles(), s, scene.measure.bins)
    lo, hi, _ = profile_bounds(s, scene.measure.bins)["density_ratio"]
    assert lo == 0 and hi == pytest.approx(s.n_particles / (RHO_CLOSE * s.width * s.length / scene.measure.bins))
    # the mean over the bins is the box's density ratio N / (rho_c W L), within the bound
    assert np.mean(rd.read_profiles()["density_ratio"]) < hi
    assert run_profile(complete_run).n_particles == s.n_particles


# ----------------------------------------------------------------------------- 1_0
def test_a_number_with_underscores_is_not_a_number_outside_toml():
    """Python's float() reads "1_0" as 10.0; :func:`granlmp.paths.parse_float` refuses it.  TOML's own
    1_0 (an integer of TOML's grammar) stays legal in a scene and in --set, which read TOML."""
    from granlmp.paths import parse_float
    from granlmp.scene import parse_override

    assert float("1_0") == 10.0  # what Python's float() does (the reason for parse_float)
    with pytest.raises(ValueError, match="'1_0' is not a number"):
        parse_float("1_0")
    assert [parse_float(t) for t in ("1e308", "-5", "0.5", "10")] == [1e308, -5.0, 0.5, 10.0]
    assert parse_override("system.length=1_0") == ("system.length", 10)  # TOML's grammar, left alone


def test_a_csv_cell_1_0_is_refused(tmp_path):
    from granlmp.paths import PathError
    from granlmp.rundir import read_csv_columns

    path = tmp_path / "profiles.csv"
    path.write_text("x,density_ratio\n1_0,0.5\n")
    with pytest.raises(PathError, match="'1_0' is not a number"):
        read_csv_columns(path)


def test_jobs_1_0_is_refused():
    import argparse

    from granlmp.cli import _count

    with pytest.raises(argparse.ArgumentTypeError):
        _count("1_0")


# ----------------------------------------------------------------------------- resource limits
#: An address-space limit under which the exact engine's compiler (llvmlite) cannot be loaded.
SMALL_MEMORY = 300 << 20


def test_a_run_under_an_address_space_limit_says_not_enough_memory(tiny, tmp_path):
    """``ulimit -v 300M``: llvmlite's library does not load (an OSError of no system call, errno None),
    which the command line printed as "error: DIR: [Errno None] None"; now one line naming the limit,
    exit 3, no lock, and the directory the run created removed."""
    out = tmp_path / "run"
    proc = cli("run", tiny, "--out", out, "--quiet", memory=SMALL_MEMORY, timeout=60)
    line = refused(proc, 3, f"{out}: not enough memory under the address-space limit (ulimit -v) of 315 MB")
    assert "[Errno None]" not in line
    record("granlmp run under ulimit -v 300M (the exact engine's compiler cannot load)",
           "granlmp run tiny.toml --out DIR (ulimit -v 307200)", proc.returncode, line, {out: "DIR", tiny: "tiny.toml"})
    assert not out.exists()


LAMMPS_LIMITS = {  # case: (limits, what the one line names)
    "a file-size limit of 50 kB (ulimit -f 100)": ({"file_size": 51200}, "the file-size limit (ulimit -f) is 51.2 kB"),
    "an address-space limit of 300 MiB (ulimit -v)": ({"memory": SMALL_MEMORY},
                                                      "the address-space limit (ulimit -v) is 315 MB"),
}


@pytest.mark.parametrize("case", list(LAMMPS_LIMITS))
def test_lammps_under_a_resource_limit_is_one_line_and_releases_its_lock(case, tiny, tmp_path):
    """LAMMPS's MPI once aborted in MPI_Init under these limits (a page of UCX messages, then a hang or
    SIGABRT, run.lock left): now refused before LAMMPS is loaded, one line, exit 3, nothing left."""
    limits, needle = LAMMPS_LIMITS[case]
    out = tmp_path / "run"
    proc = cli("run", tiny, "--engine", "lammps", "--out", out, "--quiet", timeout=60, **limits)
    line = refused(proc, 3, needle, "allowed >=")
    record(f"granlmp run --engine lammps under {case}", "granlmp run tiny.toml --engine lammps --out DIR",
           proc.returncode, line, {out: "DIR", tiny: "tiny.toml"})
    assert not out.exists()


# ----------------------------------------------------------------------------- LAMMPS checkpoints
@pytest.fixture(scope="module")
def lammps_interrupted(tmp_path_factory) -> Path:
    """A LAMMPS run of the tiny scene (sampling 200) stopped through OUT/.stop after 40 rows."""
    root = tmp_path_factory.mktemp("lammps")
    scene = root / "long.toml"
    scene.write_text(TINY.replace("sampling_time = 20.0", "sampling_time = 200.0"))
    out = root / "run"
    proc = subprocess.Popen([sys.executable, "-m", "granlmp.cli", "run", str(scene), "--engine", "lammps", "--out",
                             str(out), "--quiet", "--no-figure"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + TIMEOUT_S
    while not (out / "timeseries.csv").exists() or (out / "timeseries.csv").read_text().count("\n") < 40:
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else "slow"
        time.sleep(0.1)
    (out / ".stop").touch()
    assert proc.wait(timeout=TIMEOUT_S) == 130, proc.stderr.read()  # the outcome interrupted
    assert RunDir(out).summary_status() == "interrupted"
    return out


def _forge_lammps(out: Path, edit) -> None:
    """Edit the LAMMPS checkpoint (and the restart file) and write them back as a forger would: the
    checkpoint's checksum, the restart file's SHA-256 and the manifest's hashes recomputed."""
    import granlmp.runs
    from granlmp.checkpoint import read_checkpoint, scene_digest, write_checkpoint
    from granlmp.lammps.runstate import CHECKPOINT_VERSION, ENGINE_NAME, file_sha256

    rd = RunDir(out)
    ck = read_checkpoint(rd.checkpoint_file, engine=ENGINE_NAME, version=CHECKPOINT_VERSION)
    restart = out / "lammps.restart"
    if edit(ck, restart):
        ck["restart_sha256"] = file_sha256(restart)
    write_checkpoint(rd.checkpoint_file, ck, engine=ENGINE_NAME, version=CHECKPOINT_VERSION,
                     scene_sha256=scene_digest(rd.read_scene()))
    granlmp.runs.finish_manifest(rd, None)


def _flip_bytes(path: Path) -> None:
    raw = bytearray(path.read_bytes())
    for offset in range(200, len(raw), 97):
        raw[offset] ^= 0xFF
    path.write_bytes(bytes(raw))


FORGED_LAMMPS = {  # case: (edit(checkpoint, restart) -> recompute the restart's SHA-256?, needle)
    "time NaN": (lambda ck, r: ck.update(time=float("nan")), "key 'time' is nan; allowed finite and >= 0"),
    "kinetic energy at t = 0 infinite": (lambda ck, r: ck.update(ke0=float("inf")), "key 'ke0' is inf"),
    "wall hits negative": (lambda ck, r: ck.update(hits=-3.0), "key 'hits' is -3.0"),
    "the restart file patched (its SHA-256 recomputed)": (lambda ck, r: _flip_bytes(r) or True,
                                                          "LAMMPS rejected the input: ERROR:"),
    "the restart file cut in half (its SHA-256 recomputed)": (
        lambda ck, r: r.write_bytes(r.read_bytes()[:r.stat().st_size // 2]) or True, "LAMMPS rejected the input"),
    "the restart file patched (the checkpoint's SHA-256 kept)": (lambda ck, r: _flip_bytes(r),
                                                                 "does not match the SHA-256"),
}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if "restart file" in c else c
                                  for c in FORGED_LAMMPS])  # LAMMPS reads the restart file: slow
def test_a_forged_lammps_checkpoint_or_restart_is_one_line(case, lammps_interrupted, tmp_path):
    """A NaN time in the checkpoint once gave a traceback (ValueError in round()), an infinite kinetic
    energy ran to "complete": now every float is checked; a patched restart file never reaches LAMMPS
    unless its SHA-256 was recomputed too, and then LAMMPS's own error is the one line.  Exit 3, the
    lock released."""
    out = tmp_path / "run"
    shutil.copytree(lammps_interrupted, out)
    edit, needle = FORGED_LAMMPS[case]
    _forge_lammps(out, edit)
    proc = cli("run", "--resume", "--out", out, "--quiet")
    line = refused(proc, 3, needle)
    record(f"a forged LAMMPS checkpoint: {case}", "granlmp run --resume --out DIR", proc.returncode, line,
           {out: "DIR"})
    assert not (out / "run.lock").exists() and RunDir(out).summary_status() == "interrupted"


@pytest.mark.parametrize("case", ["a row missing", "a row's time changed"])
def test_a_lammps_time_series_with_a_gap_is_refused_on_resume(case, lammps_interrupted, tmp_path):
    """As for the exact engine: the rows up to the checkpoint's time must be 0, dt_s, 2 dt_s, ... all
    there (once a LAMMPS resume kept a series with a gap and said "complete")."""
    out = tmp_path / "run"
    shutil.copytree(lammps_interrupted, out)
    lines = (out / "timeseries.csv").read_text().splitlines(True)
    if case == "a row missing":
        del lines[5]
    else:
        cells = lines[5].split(",")
        lines[5] = ",".join([repr(float(cells[0]) + 0.25), *cells[1:]])
    (out / "timeseries.csv").write_text("".join(lines))
    proc = cli("run", "--resume", "--out", out, "--quiet")
    line = refused(proc, 3, "timeseries.csv", "the first missing or extra at row 5")
    record(f"LAMMPS --resume with timeseries.csv: {case}", "granlmp run --resume --out DIR", proc.returncode, line,
           {out: "DIR"})
    assert RunDir(out).summary_status() == "interrupted" and not (out / "run.lock").exists()


@pytest.mark.slow
def test_an_intact_lammps_run_still_resumes_to_complete(lammps_interrupted, tmp_path):
    """The control of the two tests above: the same directory, not edited, resumes to complete with one
    row per sample interval, 0 .. total_time."""
    out = tmp_path / "run"
    shutil.copytree(lammps_interrupted, out)
    proc = cli("run", "--resume", "--out", out, "--quiet", timeout=300)
    assert proc.returncode == 0, proc.stderr
    scene = RunDir(out).read_scene()
    t = RunDir(out).read_timeseries()["time"]
    k = int(round(scene.total_time / scene.run.sample_interval))
    assert t.tolist() == [i * scene.run.sample_interval for i in range(k + 1)]
