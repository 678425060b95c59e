"""The LAMMPS engine under an external MPI launcher, and granlmp analyse of a direct lmp run.

The launcher here is the mpich wheel's own mpiexec given by its absolute path, so the
ranks and their domain decomposition are those of ``--np 2``: the results must be the
same bit for bit.  A bad launcher is refused with one line and exit 2 (real LAMMPS, no mocks).
"""

import os
import shlex
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granlmp.cli import main
from granlmp.lammps import run_scene
from granlmp.lammps.lifeline import declared_world, launcher_alive, launcher_token
from granlmp.lammps.loader import mpiexec_path
from granlmp.rundir import RunDir
from granlmp.scene import SceneError, scene_from_dict

#: summary.json keys that are wall-clock measurements, not results
TIMING_KEYS = {"wall_time_s", "atom_steps_per_second", "created"}
#: the files that must be byte for byte the same under the two launchers
SAME_FILES = ("timeseries.csv", "profiles.csv", "velocity_hist.npz", "trajectory.lammpstrj")
GRANLMP = [sys.executable, "-m", "granlmp.cli"]


def launcher_scene():
    """A short run with a trajectory dump (the frames granlmp analyse reads)."""
    return scene_from_dict({"name": "launcher", "system": {"n_particles": 200, "length": 30.0, "width": 15.0,
                                                           "restitution": 0.9},
                            "run": {"seed": 3, "equilibration_time": 2.0, "sampling_time": 6.0, "blocks": 3},
                            "measure": {"bins": 6, "velocity_bins": 10, "trajectory_interval": 1.0}})


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The same scene on --np 2 and under --launcher '<wheel mpiexec> -n 2', through the CLI."""
    base = tmp_path_factory.mktemp("launcher")
    scene_file = base / "scene.toml"
    scene_file.write_text(launcher_scene().to_toml())
    np_run = subprocess.run(GRANLMP + ["run", str(scene_file), "--engine", "lammps", "--np", "2", "--quiet",
                                       "--out", str(base / "np2")], capture_output=True, text=True)
    ext = subprocess.run(GRANLMP + ["run", str(scene_file), "--engine", "lammps", "--quiet",
                                    "--launcher", f"{shlex.quote(mpiexec_path())} -n 2",
                                    "--out", str(base / "ext")], capture_output=True, text=True)
    return base, np_run, ext


def test_external_launcher_equals_np(two_runs):
    """Bit-identical summary numbers and files: the same MPI, ranks and decomposition."""
    base, np_run, ext = two_runs
    assert np_run.returncode == 0, np_run.stderr
    assert ext.returncode == 0, ext.stderr
    a, b = RunDir(base / "np2").read_summary(), RunDir(base / "ext").read_summary()
    assert a["status"] == b["status"] == "complete"
    assert {k: v for k, v in a.items() if k not in TIMING_KEYS} == \
        {k: v for k, v in b.items() if k not in TIMING_KEYS}
    for name in SAME_FILES:
        assert (base / "np2" / name).read_bytes() == (base / "ext" / name).read_bytes(), name


@pytest.mark.slow  # 50 s of bare lmp; the launcher itself is checked by test_external_launcher_equals_np
def test_direct_lmp_run_analysed_equals_engine(two_runs, tmp_path):
    """lammps_command.txt, run as it is under the launcher (mpiexec -n 2 before lmp) in a copy of
    the run directory, writes the engine's trajectory, from which granlmp analyse computes the
    engine's profiles to the dump's precision."""
    base, _, ext = two_runs
    assert ext.returncode == 0, ext.stderr
    command = (base / "ext" / "lammps_command.txt").read_text().strip()
    cd, _, lmp = command.partition(" && ")
    assert cd == f"cd {shlex.quote(str(base / 'ext'))}" and lmp.startswith("lmp -in ")
    direct = tmp_path / "direct"
    direct.mkdir()
    for name in ("initial.data", "scene.toml"):
        (direct / name).write_bytes((base / "ext" / name).read_bytes())
    launched = f"cd {shlex.quote(str(direct))} && {shlex.quote(mpiexec_path())} -n 2 {lmp} -screen none"
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    done = subprocess.run(launched, shell=True, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (direct / "lammps.profile").exists()
    # the same physics: the bare run's trajectory is the engine's, byte for byte
    assert (direct / "trajectory.lammpstrj").read_bytes() == (base / "ext" / "trajectory.lammpstrj").read_bytes()
    out = subprocess.run(GRANLMP + ["analyse", str(direct), "--out", str(tmp_path / "analysed")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    got, engine = RunDir(tmp_path / "analysed").read_profiles(), RunDir(base / "ext").read_profiles()
    for name in ("density_ratio", "temperature", "temperature_x", "temperature_plus", "mean_speed"):
        # measured: 1.5e-8 at most (the dump's %.10g against the engine's float64 frames)
        np.testing.assert_allclose(got[name], engine[name], rtol=1e-7, err_msg=name)


@pytest.mark.parametrize("launcher, words", [
    ("no-such-launcher-xyz -n 2", "'no-such-launcher-xyz': not found on PATH"),
    ("/nonexistent/mpiexec -n 2", "no executable file at that path"),
    ("'mpiexec -n 2", "cannot be split into words"),
    ("", "empty"),
    ("false", "exited with status 1 before any rank started"),
])
def test_bad_launcher_one_line_exit_2(tmp_path, capsys, launcher, words):
    """Not found, unsplittable, empty, or exits at once: one line, exit 2, the run directory left empty."""
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text(launcher_scene().to_toml())
    out = tmp_path / "run"
    code = main(["run", str(scene_file), "--engine", "lammps", "--quiet", "--launcher", launcher, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("granlmp: error: --launcher: ") and words in err, err
    assert not out.exists() or not any(out.iterdir())


def test_launcher_with_np_or_reference_refused(tmp_path, capsys):
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text(launcher_scene().to_toml())
    launcher = f"{mpiexec_path()} -n 2"
    assert main(["run", str(scene_file), "--engine", "lammps", "--np", "2", "--launcher", launcher,
                 "--out", str(tmp_path / "a")]) == 2
    assert "--np: 2, and --launcher" in capsys.readouterr().err
    assert main(["run", str(scene_file), "--launcher", launcher, "--out", str(tmp_path / "b")]) == 2
    assert "--launcher: applies to --engine lammps only" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_mismatched_world_is_refused(tmp_path):
    """A launcher that starts 2 processes which each see a world of 1 (an MPI that is not the one
    liblammps speaks): refused with one line before any rank runs, not 2 runs into one directory."""
    script = tmp_path / "two-singletons"
    script.write_text('#!/bin/sh\nOMPI_COMM_WORLD_SIZE=2 OMPI_COMM_WORLD_RANK=0 "$@" &\n'
                      'OMPI_COMM_WORLD_SIZE=2 OMPI_COMM_WORLD_RANK=1 "$@"\nwait $!\n')
    script.chmod(0o755)
    with pytest.raises(SceneError) as info:
        run_scene(launcher_scene(), tmp_path / "run", quiet=True, launcher=[str(script)])
    assert "it started 2 processes (OMPI_COMM_WORLD_SIZE=2), but the MPI world that LAMMPS sees has 1 rank" \
        in str(info.value)
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())  # left as it was found


def test_lifeline_token_names_the_host():
    token = launcher_token()
    assert token.endswith(f":{socket.gethostname()}") and launcher_alive(token)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    assert not launcher_alive(f"{dead.pid}:1:{socket.gethostname()}")
    assert launcher_alive(f"{dead.pid}:1:another-host-{os.getpid()}")  # cannot be looked at from here


def test_declared_world():
    assert declared_world({"PMI_SIZE": "4", "PMI_RANK": "3"}) == (4, 3, "PMI_SIZE=4")
    assert declared_world({"OMPI_COMM_WORLD_SIZE": "2", "PMI_SIZE": "4"})[0] == 2
    assert declared_world({"SLURM_STEP_NUM_TASKS": "64", "SLURM_PROCID": "0"}) == (64, 0, "SLURM_STEP_NUM_TASKS=64")
    assert declared_world({"PMI_SIZE": "x"}) == (None, None, "")


def test_analyse_refuses_a_directory_without_dump(tmp_path, capsys):
    """A run directory without a trajectory, a dump without --scene, a missing path: one line, exit 2."""
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "scene.toml").write_text(launcher_scene().to_toml())
    (tmp_path / "d.lammpstrj").write_text("")
    for argv, words in (([str(tmp_path / "run")], "holds no lammps.lammpstrj"),
                        ([str(tmp_path / "d.lammpstrj")], "--scene: "),
                        ([str(tmp_path / "nothing")], "no such dump file or run directory")):
        assert main(["analyse", *argv, "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and words in err, err


RANK0_LAST = """
import sys, time
from pathlib import Path
from granlmp.lammps.loader import finalize_mpi, load_lammps, mpi_world
load_lammps()
rank, size = mpi_world()
if rank == 0:
    time.sleep(2.0)  # rank 0 writing the run's outputs while rank 1 is done
    Path(sys.argv[1]).write_text(f"rank 0 of {size} done")
if sys.argv[2] == "finalize":
    finalize_mpi()
"""


@pytest.mark.parametrize("ending, kept", [("finalize", True), ("exit", False)])
def test_ranks_wait_for_rank_0_at_exit(tmp_path, ending, kept):
    """With MPI_Finalize on every rank, rank 0 finishes its writing; without it, Hydra kills
    rank 0 as soon as rank 1 exits, silently and with exit status 0 (what worker_main avoids)."""
    script, mark = tmp_path / "ranks.py", tmp_path / "rank0.txt"
    script.write_text(RANK0_LAST)
    done = subprocess.run([mpiexec_path(), "-n", "2", sys.executable, str(script), str(mark), ending],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert mark.exists() == kept
    if kept:
        assert mark.read_text() == "rank 0 of 2 done"


LOAD = ("from granlmp.lammps.loader import LammpsUnavailable, load_lammps, mpi_world\n"
        "try:\n    load_lammps()\nexcept LammpsUnavailable as err:\n    print('unavailable:', err)\n"
        "else:\n    print('world', *mpi_world())\n")


def test_mpi_library_from_the_environment():
    """GRANLMP_MPI_LIBRARY names the libmpi.so.12 to load: 'system' finds it on LD_LIBRARY_PATH;
    a path that is not a library is refused in one line naming the variable."""
    from granlmp.lammps.loader import MPI_LIBRARY_ENV, mpich_library
    wheel = Path(mpich_library())
    system = dict(os.environ, **{MPI_LIBRARY_ENV: "system", "LD_LIBRARY_PATH": str(wheel.parent)})
    out = subprocess.run([sys.executable, "-c", LOAD], env=system, capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "world 0 1", out.stderr
    bad = dict(os.environ, **{MPI_LIBRARY_ENV: "/nonexistent/libmpi.so.12"})
    out = subprocess.run([sys.executable, "-c", LOAD], env=bad, capture_output=True, text=True, timeout=120)
    line = out.stdout.strip()
    assert line.startswith("unavailable: cannot load /nonexistent/libmpi.so.12 "
                           "(GRANLMP_MPI_LIBRARY=/nonexistent/libmpi.so.12: ") and "\n" not in line, line
