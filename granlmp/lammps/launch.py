"""The LAMMPS engine's entry: :func:`run_scene`, serial in this process or under mpiexec.

Serial runs happen in this process (:func:`granlmp.lammps.driver.drive`).
``n_procs > 1`` starts ``mpiexec -n K python -m granlmp.lammps --worker OUT`` (the
mpich wheel's mpiexec, :func:`worker_main` on every rank) in OUT, in a process group of its
own; every rank drives the same LAMMPS instance, rank 0 samples and writes.  A signal to
this process becomes the file ``OUT/.stop``, which every rank reads at the end of its
interval; the ranks stop the same way when this process dies, even by SIGKILL
(:mod:`granlmp.lammps.lifeline`).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from pathlib import Path

from granlmp.lammps.contact import RunError, time_step
from granlmp.lammps.driver import STOP_NAME, drive
from granlmp.lammps.inputs import DATA_NAME, write_data_file
from granlmp.lammps.lifeline import LAUNCHER_ENV, die_with_parent, launcher_token, mpiexec_pre_exec
from granlmp.lammps.loader import mpiexec_path
from granlmp.lammps.runstate import ENGINE_NAME, prepare_resume
from granlmp.rundir import RunDir
from granlmp.scene import Scene

#: The module whose ``python -m`` runs one MPI rank (granlmp/lammps/__main__.py).
WORKER_MODULE = "granlmp.lammps"


def run_scene(scene: Scene, out_dir, *, resume: bool = False, quiet: bool = False, n_procs: int = 1) -> dict:
    """Run a scene with LAMMPS and write the run directory; return the summary.

    Parameters
    ----------
    scene : Scene
        Ignored with ``resume=True`` (scene.toml of out_dir is read instead).
    out_dir : path
    resume : bool
        Continue from ``lammps.restart`` and ``checkpoint.npz`` of out_dir (both checked first).
    quiet : bool
        No progress on stderr.
    n_procs : int
        MPI ranks; > 1 runs under the mpich wheel's ``mpiexec -n n_procs``.

    Raises
    ------
    RunError
        lost atoms, a LAMMPS error, a time step too large for the stiffness, an
        overlap above 10% of d; the partial output is marked interrupted.
    """
    out = Path(os.path.abspath(out_dir))
    rd = RunDir(out).create()
    if resume:
        scene = rd.read_scene()
    time_step(scene)  # refuse bad settings before writing anything else
    (out / STOP_NAME).unlink(missing_ok=True)  # left by an interrupted MPI run
    if resume:
        prepare_resume(out, scene)
    else:
        if not rd.manifest_file.exists():  # a run of the Python API (the CLI wrote it already)
            rd.write_manifest(scene, ENGINE_NAME)
        rd.write_scene(scene)
        write_data_file(out / DATA_NAME, scene)
        rd.summary_file.unlink(missing_ok=True)
    if n_procs <= 1:
        return drive(scene, out, resume, quiet)
    return _run_mpi(out, resume, quiet, n_procs)


def _run_mpi(out: Path, resume: bool, quiet: bool, n_procs: int) -> dict:
    cmd = [mpiexec_path(), "-n", str(n_procs), sys.executable, "-m", WORKER_MODULE,
           "--worker", str(out)] + (["--resume"] if resume else []) + (["--quiet"] if quiet else [])
    stop = out / STOP_NAME
    stop.unlink(missing_ok=True)
    # in the run directory (LAMMPS is given relative names only), in a process group of its own (setsid)
    # (terminal signals reach this process, which asks the ranks to stop through .stop),
    # and sent SIGTERM by the kernel when this process dies (lifeline)
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, bufsize=1, cwd=out, start_new_session=True,
                            preexec_fn=mpiexec_pre_exec(), env=dict(os.environ, **{LAUNCHER_ENV: launcher_token()}))
    old = {s: signal.signal(s, lambda *_: stop.touch()) for s in (signal.SIGINT, signal.SIGTERM)}
    lines = []
    try:
        for ln in proc.stderr:  # progress lines pass through as they come
            ln = ln.rstrip("\n")
            if not ln.strip():
                continue
            lines.append(ln)
            if ln.startswith("lammps: t =") and not quiet:
                print(ln, file=sys.stderr, flush=True)
        proc.wait()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    for ln in lines:
        if ln.startswith("RunError: "):
            raise RunError(ln[len("RunError: "):])
    if proc.returncode != 0:
        raise RunError(f"mpiexec -n {n_procs} failed (exit {proc.returncode}): "
                       f"{lines[-1] if lines else 'no message'}")
    if not RunDir(out).summary_file.exists():
        tail = " | ".join(ln for ln in lines[-5:] if not ln.startswith("lammps: t ="))
        raise RunError(f"mpiexec -n {n_procs} ended without a summary in {out}: {tail or 'no message'}")
    return RunDir(out).read_summary()


def worker_main(argv=None) -> int:
    """One MPI rank of a run: ``python -m granlmp.lammps --worker OUT [--resume] [--quiet]``.

    The scene is read from ``OUT/scene.toml``; a RunError is printed as one line
    ``RunError: ...`` on stderr, which :func:`run_scene` raises again; returns the exit status.
    """
    ap = argparse.ArgumentParser(prog=f"python -m {WORKER_MODULE}")
    ap.add_argument("--worker", required=True)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    die_with_parent()  # SIGTERM, a stop at the end of the interval, if the MPI proxy dies
    out = Path(args.worker)
    scene = RunDir(out).read_scene()
    try:
        drive(scene, out, args.resume, args.quiet)
    except RunError as err:
        print(f"RunError: {err}", file=sys.stderr, flush=True)
        return 1
    return 0
