"""The LAMMPS engine's run directory is safe: checkpoints are data, a resumed run is the
uninterrupted one bit for bit, a damaged restart file never reaches LAMMPS, MPI workers die
with the process that started them, and any output path works (real LAMMPS, no mocks).
"""

import dataclasses
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granlmp.checkpoint import read_checkpoint, scene_digest, write_checkpoint
from granlmp.lammps import RunError, run_scene
from granlmp.lammps.events import FlightTracker
from granlmp.lammps.inputs import write_data_file
from granlmp.lammps.runstate import CHECKPOINT_VERSION, ENGINE_NAME, RESTART_TMP
from granlmp.rundir import RunDir
from granlmp.scene import scene_from_dict

#: summary.json keys that are wall-clock measurements, not results
TIMING_KEYS = {"wall_time_s", "atom_steps_per_second"}
#: the files a resumed run must write byte for byte as the uninterrupted one
SAME_FILES = ("timeseries.csv", "profiles.csv", "velocity_hist.npz", "trajectory.lammpstrj")


def resume_scene(kind="thermal", total=24.0, mean_free_path=True):
    """Dense enough (area fraction 0.52) that disks touch at the walls at interval boundaries.

    Without the mean free path the walls are tallied by the fix wall/tally plugin (no event dump)."""
    return scene_from_dict({"name": "resume", "system": {"n_particles": 300, "length": 30.0, "width": 15.0,
                                                         "restitution": 0.9},
                            "heated_wall": {"kind": kind},
                            "run": {"seed": 7, "equilibration_time": 4.0, "sampling_time": total - 4.0,
                                    "sample_interval": 1.0, "blocks": 4},
                            "measure": {"bins": 6, "velocity_bins": 20, "trajectory_interval": 2.0,
                                        "mean_free_path": mean_free_path}})


def _rows(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def _start(scene, out: Path, n_procs: int = 1) -> subprocess.Popen:
    """``granlmp run`` of ``scene`` into ``out`` as a child process."""
    out.parent.mkdir(parents=True, exist_ok=True)
    scene_file = out.parent / f"{out.name}.toml"
    scene_file.write_text(scene.to_toml())
    return subprocess.Popen([sys.executable, "-m", "granlmp.cli", "run", str(scene_file), "--engine", "lammps",
                             "--out", str(out), "--quiet", "--np", str(n_procs)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_rows(proc, out: Path, rows: int, timeout: float = 120.0) -> None:
    deadline = time.time() + timeout
    while _rows(out / "timeseries.csv") < rows:
        assert proc.poll() is None, proc.stderr.read()
        assert time.time() < deadline, "the run did not start"
        time.sleep(0.05)


def interrupt(scene, out: Path, rows: int = 8, sig=signal.SIGINT, n_procs: int = 1) -> dict:
    """Run ``scene`` in a child process, send it ``sig`` once the timeseries has ``rows`` rows."""
    proc = _start(scene, out, n_procs)
    _wait_rows(proc, out, rows)
    proc.send_signal(sig)
    proc.wait(timeout=120)
    summary = RunDir(out).read_summary()
    assert summary["status"] == "interrupted" and 0 < summary["simulated_time"] < scene.total_time, summary
    return summary


def assert_same_run(a: Path, b: Path) -> None:
    """Every output file and every summary value (but the timings) equal, byte for byte."""
    for name in SAME_FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    sa, sb = RunDir(a).read_summary(), RunDir(b).read_summary()
    assert set(sa) == set(sb)
    differ = [k for k in sa if k not in TIMING_KEYS and sa[k] != sb[k]]
    assert not differ, {k: (sa[k], sb[k]) for k in differ}


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The scene run through, and the same scene interrupted by SIGINT (not resumed)."""
    base = tmp_path_factory.mktemp("resume")
    run_scene(resume_scene(), base / "whole", quiet=True)
    interrupt(resume_scene(), base / "part")
    return base / "whole", base / "part"


# ----- resume equals the uninterrupted run --------------------------------------------------
def test_resume_is_bit_identical_to_the_uninterrupted_run(runs, tmp_path):
    """Interrupted by SIGINT at whatever interval it was in, resumed: every file the same.

    Before, the runs differed from the first heated-wall hit after the resume point: the
    heated wall's random stream started again from the scene's seed on resume (fix
    wall/reflect/stochastic keeps no state in the restart file), and the first step after a
    resume tallied the wall events with the forces recomputed at the run's set-up where the
    uninterrupted run used the previous step's.
    Now the wall is re-seeded at every interval and the forces are recomputed at every
    interval start in both runs (heated_box.in ${heat_fix}, ${event_forces}).
    """
    whole, part = runs
    out = _copy(part, tmp_path / "run")
    frames_before = (out / "trajectory.lammpstrj").read_bytes().count(b"ITEM: TIMESTEP")
    assert frames_before >= 1
    summary = run_scene(None, out, resume=True, quiet=True)
    assert summary["status"] == "complete"
    assert_same_run(whole, out)


@pytest.mark.parametrize("kind", ["maxwell", "specular"])
def test_resume_is_bit_identical_for_every_wall(kind, tmp_path):
    scene = resume_scene(kind, total=14.0)
    run_scene(scene, tmp_path / "whole", quiet=True)
    interrupt(scene, tmp_path / "part", rows=5)
    run_scene(None, tmp_path / "part", resume=True, quiet=True)
    assert_same_run(tmp_path / "whole", tmp_path / "part")


def test_resume_is_bit_identical_with_the_wall_plugin(tmp_path):
    """The walls tallied inside LAMMPS (fix wall/tally, sums per interval's run): no state to carry."""
    scene = resume_scene(total=14.0, mean_free_path=False)
    run_scene(scene, tmp_path / "whole", quiet=True)
    assert not (tmp_path / "whole" / "lammps.walls.events").exists()
    interrupt(scene, tmp_path / "part", rows=5)
    run_scene(None, tmp_path / "part", resume=True, quiet=True)
    assert_same_run(tmp_path / "whole", tmp_path / "part")


def test_flights_under_way_carry_over_between_the_plugin_and_the_fallback(tmp_path, monkeypatch):
    """Interrupted without the plugin (no compiler: event dumps and FlightTracker), resumed with it
    (fix flight/tally): the flights under way at the checkpoint (FlightTracker's state, scattered into
    the fix) complete, so the run counts what the uninterrupted plugin run counts: the same
    collisions in every interval and flights in every bin, the mean free path to rounding (the
    same lengths summed in another order)."""
    scene = resume_scene(total=14.0)
    run_scene(scene, tmp_path / "whole", quiet=True)
    with monkeypatch.context() as m:
        m.setenv("CXX", str(tmp_path / "no-such-compiler"))
        m.setenv("XDG_CACHE_HOME", str(tmp_path / "empty-cache"))
        interrupt(scene, tmp_path / "part", rows=5)
    assert (tmp_path / "part" / "lammps.contacts.events").exists()
    run_scene(None, tmp_path / "part", resume=True, quiet=True)
    a, b = RunDir(tmp_path / "whole"), RunDir(tmp_path / "part")
    assert a.read_summary()["collisions_sampled"] == b.read_summary()["collisions_sampled"] > 1000
    assert np.array_equal(a.read_timeseries()["collisions"], b.read_timeseries()["collisions"])
    pa, pb = a.read_profiles(), b.read_profiles()
    assert np.array_equal(pa["flights"], pb["flights"])
    np.testing.assert_allclose(pa["mean_free_path"], pb["mean_free_path"], rtol=1e-12)
    assert np.array_equal(pa["temperature"], pb["temperature"])


@pytest.mark.slow  # 48 s; the one-rank resume is bit-identical in the default run, and 2 ranks agree with 1 in test_lammps_engine
def test_two_rank_resume_is_bit_identical(tmp_path):
    """Under mpiexec -n 2 too (measured: two uninterrupted 2-rank runs are identical, and so is
    one interrupted by SIGINT to the launcher, through .stop, and resumed on 2 ranks)."""
    scene = resume_scene(total=10.0)
    run_scene(scene, tmp_path / "whole", quiet=True, n_procs=2)
    interrupt(scene, tmp_path / "part", rows=4, n_procs=2)
    run_scene(None, tmp_path / "part", resume=True, quiet=True, n_procs=2)
    assert_same_run(tmp_path / "whole", tmp_path / "part")


def test_checkpoint_is_data_and_reads_back(runs):
    """checkpoint.npz is granlmp.checkpoint's npz: the engine, its version, the scene and the
    restart file's SHA-256, the sampler's and flight tracker's states as plain data."""
    _, part = runs
    rd = RunDir(part)
    ck = read_checkpoint(rd.checkpoint_file, engine=ENGINE_NAME, version=CHECKPOINT_VERSION,
                         scene_sha256=scene_digest(rd.read_scene()))
    import hashlib
    assert ck["restart_sha256"] == hashlib.sha256((part / "lammps.restart").read_bytes()).hexdigest()
    assert ck["time"] == RunDir(part).read_summary()["simulated_time"]
    tracker = FlightTracker.from_state(ck["flights"])
    assert tracker.n == 300 and tracker.started.dtype == bool and tracker.started[1:].any()
    assert not (part / "checkpoint.pkl").exists() and not (part / RESTART_TMP).exists()
    import granlmp.lammps
    sources = "".join(p.read_text() for p in Path(granlmp.lammps.__file__).parent.glob("*.py"))
    assert "import pickle" not in sources and "pickle." not in sources


def test_flight_tracker_state_round_trip():
    rng = np.random.default_rng(4)
    tracker = FlightTracker(5)
    tracker.update(np.array([1, 1, 2]), np.array([2, 4, 2]), rng.random((3, 2)))
    copy = FlightTracker.from_state(tracker.state())
    steps, ids, xy = np.array([3, 4]), np.array([2, 4]), rng.random((2, 2))
    for a, b in zip(tracker.update(steps, ids, xy), copy.update(steps, ids, xy)):
        assert np.array_equal(a, b) and len(a) == 2
    from granlmp.analysis.measure.state import StateError
    bad = tracker.state()
    bad["last"] = bad["last"][:-1]
    with pytest.raises(StateError, match="'last' has shape"):
        FlightTracker.from_state(bad)


# ----- checkpoints that are not this run's data are refused -----------------------------------
def _resume_cli(out: Path) -> subprocess.CompletedProcess:
    """``granlmp run --resume`` in a child process: a LAMMPS crash cannot take the tests with it."""
    return subprocess.run([sys.executable, "-m", "granlmp.cli", "run", "--resume", "--engine", "lammps",
                           "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)


def _refused(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 3, (proc.returncode, proc.stderr)
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    for needle in needles:
        assert needle in proc.stderr, (needle, proc.stderr)


def test_a_crafted_pickle_is_never_loaded(runs, tmp_path):
    _, part = runs
    marker = tmp_path / "marker"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))  # loading it would create the marker file

    crafted = pickle.dumps({"version": CHECKPOINT_VERSION, "sampler": Payload()})
    # as checkpoint.npz: not a checkpoint archive
    out = _copy(part, tmp_path / "renamed")
    RunDir(out).checkpoint_file.write_bytes(crafted)
    _refused(_resume_cli(out), str(RunDir(out).checkpoint_file), "not a checkpoint archive")
    with pytest.raises(RunError, match="not a checkpoint archive"):
        run_scene(None, out, resume=True, quiet=True)
    # as the checkpoint.pkl of the older version, without checkpoint.npz: not read
    out = _copy(part, tmp_path / "old")
    RunDir(out).checkpoint_file.unlink()
    (out / "checkpoint.pkl").write_bytes(crafted)
    _refused(_resume_cli(out), "no checkpoint.npz", "checkpoint.pkl")
    assert not marker.exists()


def test_a_damaged_restart_file_never_reaches_lammps(runs, tmp_path):
    """A bit flipped in lammps.restart crashed LAMMPS (exit 139, no message); now its SHA-256,
    kept in checkpoint.npz, is checked first and the resume is refused with one line."""
    _, part = runs
    out = _copy(part, tmp_path / "flipped")
    data = bytearray((out / "lammps.restart").read_bytes())
    data[len(data) // 2] ^= 0x10
    (out / "lammps.restart").write_bytes(bytes(data))
    _refused(_resume_cli(out), "lammps.restart does not match the SHA-256", str(out))
    (out / "lammps.restart").unlink()
    _refused(_resume_cli(out), "lammps.restart is missing")


def test_a_stop_between_checkpoint_and_restart_rename_resumes(runs, tmp_path):
    """checkpoint.npz is written before the new restart file is renamed into place: a run
    stopped in between finds its restart file as lammps.restart.tmp and resumes exactly."""
    whole, part = runs
    out = _copy(part, tmp_path / "torn")
    os.replace(out / "lammps.restart", out / RESTART_TMP)
    (out / "lammps.restart").write_bytes(b"the restart file of an earlier checkpoint")
    assert run_scene(None, out, resume=True, quiet=True)["status"] == "complete"
    assert not (out / RESTART_TMP).exists()
    assert_same_run(whole, out)


@pytest.mark.parametrize("edit, message", [
    (lambda ck: ck["flights"].update(last=ck["flights"]["last"][:-1]), "'last' has shape"),
    (lambda ck: ck["sampler"]["walls"].update(total_duration="long"), "'total_duration'"),
    (lambda ck: ck.update(time=3.5), "key 'time' is 3.5"),
    (lambda ck: ck.update(restart_sha256=None), "'restart_sha256'"),
])
def test_a_state_of_the_wrong_shape_is_refused_naming_the_key(runs, tmp_path, edit, message):
    _, part = runs
    out = _copy(part, tmp_path / "state")
    path = RunDir(out).checkpoint_file
    scene_sha = scene_digest(RunDir(out).read_scene())
    ck = read_checkpoint(path, engine=ENGINE_NAME, version=CHECKPOINT_VERSION)
    edit(ck)
    write_checkpoint(path, ck, engine=ENGINE_NAME, version=CHECKPOINT_VERSION, scene_sha256=scene_sha)
    with pytest.raises(RunError, match=message) as err:
        run_scene(None, out, resume=True, quiet=True)
    assert "\n" not in str(err.value) and str(out) in str(err.value)


def test_a_foreign_or_corrupt_checkpoint_is_refused(runs, tmp_path):
    _, part = runs
    out = _copy(part, tmp_path / "edited")
    (out / "scene.toml").write_text((out / "scene.toml").read_text().replace("restitution = 0.9",
                                                                             "restitution = 0.8"))
    with pytest.raises(RunError, match="another scene"):
        run_scene(None, out, resume=True, quiet=True)
    out = _copy(part, tmp_path / "flipped")
    path = RunDir(out).checkpoint_file
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x04
    path.write_bytes(bytes(data))
    with pytest.raises(RunError, match=str(path)):
        run_scene(None, out, resume=True, quiet=True)


# ----- the workers die with their parent -------------------------------------------------------
def _processes_of(out: Path) -> list[str]:
    """Command lines of the processes that name ``out`` on their command line or run in it."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            cwd = os.readlink(proc / "cwd")
        except OSError:
            continue
        if str(out) in cmdline or cwd == str(out):
            found.append(cmdline)
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and prctl are Linux's")
def test_mpi_workers_die_with_a_killed_parent(tmp_path):
    """SIGKILL to the process that ran ``granlmp run --np 2``: mpiexec, its proxy and both ranks
    are gone within seconds (before, they ran on and wrote status complete)."""
    scene = resume_scene(total=400.0)
    out = tmp_path / "orphaned"
    proc = _start(scene, out, n_procs=2)
    _wait_rows(proc, out, 3)
    workers = _processes_of(out)
    assert any("mpiexec" in c for c in workers) and sum("granlmp.lammps" in c for c in workers) >= 2, workers
    proc.kill()
    proc.wait()
    deadline = time.time() + 30
    while _processes_of(out) and time.time() < deadline:
        time.sleep(0.2)
    assert not _processes_of(out), _processes_of(out)
    summary = RunDir(out).read_summary()  # the ranks stopped at the end of an interval, as on SIGTERM
    assert summary["status"] == "interrupted" and summary["simulated_time"] < 100.0


# ----- any output path ------------------------------------------------------------------------
@pytest.mark.parametrize("n_procs", [1, 2])
def test_any_output_path(tmp_path, n_procs):
    """A space, non-ASCII characters and LAMMPS's own ``$(...)`` in the run directory's path:
    before, read_data split it, write_restart failed to decode it and LAMMPS computed
    $(2*3) into it; now LAMMPS sees only fixed names relative to the run directory."""
    scene = resume_scene(total=8.0)
    out = tmp_path / "a b" / "ü$(2*3)"
    summary = run_scene(scene, out, quiet=True, n_procs=n_procs)
    assert summary["status"] == "complete" and summary["simulated_time"] == 8.0
    for name in ("summary.json", "profiles.csv", "timeseries.csv", "lammps.restart", "checkpoint.npz",
                 "trajectory.lammpstrj", "lammps.log", "initial.data"):
        assert (out / name).is_file(), name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a b"]
    assert [p.name for p in (tmp_path / "a b").iterdir()] == ["ü$(2*3)"]
    assert run_scene(None, out, resume=True, quiet=True, n_procs=n_procs)["status"] == "complete"
    assert f"cd {__import__('shlex').quote(str(out))} && lmp" in (out / "lammps_command.txt").read_text()
    assert os.getcwd() != str(out)


def test_the_data_file_header_is_fixed(tmp_path):
    """The scene's name is free text; the data file's first line never carries it."""
    scene = dataclasses.replace(resume_scene(), name="x\n999 atoms $(2*3)")
    write_data_file(tmp_path / "initial.data", scene)
    lines = (tmp_path / "initial.data").read_text().splitlines()
    assert lines[0] == "LAMMPS data file: granlmp initial state" and lines[2] == "300 atoms"
    assert "999" not in lines[0] + lines[1]

