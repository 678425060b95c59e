"""The LAMMPS engine's entry: :func:`run_scene`, serial in this process or under an MPI launcher.

Serial runs happen in this process (:func:`granlmp.lammps.driver.drive`).
``n_procs > 1`` starts ``mpiexec -n K python -m granlmp.lammps --worker OUT`` (the
mpich wheel's mpiexec, :func:`worker_main` on every rank) in OUT, in a process group of its
own; every rank drives the same LAMMPS instance, rank 0 samples and writes.  ``launcher``
puts any other command in the place of ``mpiexec -n K`` (``srun -n 64``, a site's
``mpiexec -f hosts -n 8``): it sets the rank count itself (docs/cluster.md).  A signal to
this process becomes the file ``OUT/.stop``, which every rank reads at the end of its
interval; the ranks stop the same way when this process dies, even by SIGKILL
(:mod:`granlmp.lammps.lifeline`).

Each rank checks, before it starts LAMMPS, that the MPI world it sees is the one its
launcher started (:func:`granlmp.lammps.lifeline.declared_world`): a launcher of an MPI
that the wheel's LAMMPS cannot speak to starts K processes that each see a world of one
rank, and those would run K copies of the run into one directory.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import shlex
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from granlmp.lammps.contact import RunError, time_step
from granlmp.lammps.driver import STOP_NAME, drive
from granlmp.lammps.inputs import DATA_NAME, write_data_file
from granlmp.lammps.lifeline import (LAUNCHER_ENV, declared_world, die_with_parent, launcher_token,
                                     mpiexec_pre_exec)
from granlmp.lammps.loader import LammpsUnavailable, finalize_mpi, load_lammps, mpi_world, mpiexec_path
from granlmp.lammps.runstate import prepare_resume
from granlmp.rundir import RunDir
from granlmp.scene import Scene, SceneError, bytes_text

#: The module whose ``python -m`` runs one MPI rank (granlmp/lammps/__main__.py).
WORKER_MODULE = "granlmp.lammps"
#: The first line world rank 0 writes on stderr: ``granlmp-worker: started K`` (K ranks).
STARTED_MARK = "granlmp-worker: started"
#: The prefix of a worker's line that blames the launcher (its MPI is not the one LAMMPS speaks).
LAUNCHER_ERROR = "LauncherError: "
#: The least file-size limit (ulimit -f) LAMMPS's MPI starts under [bytes]: UCX writes its shared-memory
#: pools as files of 4.3 MB; under 2 MB MPI_Init aborted with a page of messages and hung, the lock left.
MIN_FILE_SIZE = 8 << 20
#: The least address-space limit (ulimit -v) LAMMPS and its MPI start under [bytes]: MPI_Init aborted
#: (SIGABRT, the lock left) at 293 MiB; a 30-disk run completed at 391 MiB.
MIN_ADDRESS_SPACE = 384 << 20
#: What --launcher looks like, for the messages.
LAUNCHER_EXAMPLE = "e.g. --launcher 'srun -n 64' or --launcher 'mpiexec -f hosts -n 8'"


def parse_launcher(launcher) -> list[str]:
    """The launcher command as an argument list, its program found; ``launcher`` a string
    (split as the shell splits words, no expansions) or a sequence of arguments.

    Raises
    ------
    SceneError
        key ``--launcher``: empty, unbalanced quotes, or a program not found (on PATH or
        at the path given) or not executable.
    """
    if isinstance(launcher, str):
        try:
            argv = shlex.split(launcher)
        except ValueError as err:
            raise SceneError("--launcher", f"{launcher!r} cannot be split into words ({err}); "
                             f"{LAUNCHER_EXAMPLE}") from None
    else:
        argv = [str(a) for a in launcher]
    if not argv:
        raise SceneError("--launcher", f"empty; give the command that starts the ranks, {LAUNCHER_EXAMPLE}")
    if shutil.which(argv[0]) is None:
        where = "no executable file at that path" if os.sep in argv[0] else "not found on PATH"
        raise SceneError("--launcher", f"{argv[0]!r}: {where}; {LAUNCHER_EXAMPLE}")
    return argv


def run_scene(scene: Scene, out_dir, *, resume: bool = False, quiet: bool = False, n_procs: int = 1,
              launcher=None) -> dict:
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
    launcher : str or sequence of str, optional
        The command that starts the ranks instead (``"srun -n 64"``): the ranks run
        ``LAUNCHER python -m granlmp.lammps --worker OUT``; it sets the rank count, so
        ``n_procs`` must stay 1.

    Raises
    ------
    SceneError
        key ``--launcher`` (:func:`parse_launcher`; or the launcher exited before any rank
        started, or started ranks that do not form one MPI world); key ``--np``: both given.
    RunError
        lost atoms, a LAMMPS error, a time step too large for the stiffness, an
        overlap above 10% of d; the partial output is marked interrupted.
    """
    check_limits(out_dir)
    if launcher is not None:
        prefix = parse_launcher(launcher)
        if n_procs > 1:
            raise SceneError("--np", f"{n_procs} ranks, and --launcher {shlex.join(prefix)!r}: the launcher "
                             "sets the rank count (its -n); give one of the two")
    elif n_procs > 1:
        prefix = [mpiexec_path(), "-n", str(n_procs)]
    else:
        prefix = None
    out = Path(os.path.abspath(out_dir))
    rd = RunDir(out).create()
    if resume:
        scene = rd.read_scene()
    time_step(scene)  # refuse bad settings before writing anything else
    (out / STOP_NAME).unlink(missing_ok=True)  # left by an interrupted MPI run
    written = [DATA_NAME, rd.scene_file.name]  # what a launcher that ran no rank leaves behind: nothing
    if resume:
        prepare_resume(out, scene)
    else:
        rd.write_scene(scene)
        write_data_file(out / DATA_NAME, scene)
        rd.summary_file.unlink(missing_ok=True)
    if prefix is None:
        return drive(scene, out, resume, quiet)
    try:
        return _run_mpi(out, resume, quiet, prefix)
    except SceneError:  # no rank ran: leave the directory as this call found it
        if not resume:
            for name in written:
                (out / name).unlink(missing_ok=True)
        raise


def check_limits(out_dir) -> None:
    """Refuse (RunError, one line) a file-size or address-space limit of this process (which the ranks
    inherit) under which LAMMPS's MPI cannot start: there it aborts or hangs in MPI_Init, in C, where
    no lock can be released and no message made one line."""
    for limit, least, name, option in ((resource.RLIMIT_FSIZE, MIN_FILE_SIZE, "file-size", "ulimit -f"),
                                       (resource.RLIMIT_AS, MIN_ADDRESS_SPACE, "address-space", "ulimit -v")):
        soft = resource.getrlimit(limit)[0]
        if soft != resource.RLIM_INFINITY and soft < least:
            raise RunError(f"{out_dir}: the {name} limit ({option}) is {bytes_text(soft)}; LAMMPS's MPI does not "
                           f"start under {bytes_text(least)}: allowed >= {bytes_text(least)} (raise it, or "
                           "run --engine reference)")


def _run_mpi(out: Path, resume: bool, quiet: bool, prefix: list[str]) -> dict:
    """Run the ranks under ``prefix`` (the launcher's argv) in ``out``; the summary."""
    cmd = prefix + [sys.executable, "-m", WORKER_MODULE, "--worker", str(out)] + \
        (["--resume"] if resume else []) + (["--quiet"] if quiet else [])
    name = shlex.join(prefix)
    stop = out / STOP_NAME
    stop.unlink(missing_ok=True)
    # in the run directory (LAMMPS is given relative names only), in a process group of its own (setsid)
    # (terminal signals reach this process, which asks the ranks to stop through .stop),
    # and sent SIGTERM by the kernel when this process dies (lifeline)
    try:
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, bufsize=1, cwd=out, start_new_session=True,
                                preexec_fn=mpiexec_pre_exec(),
                                env=dict(os.environ, **{LAUNCHER_ENV: launcher_token()}))
    except OSError as err:  # found by parse_launcher, but it would not start (no permission, bad format)
        raise SceneError("--launcher", f"{name!r} could not be started: {err.strerror or err}") from None
    old = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError):  # off the main thread (a Dask worker's task): no handler
            old[s] = signal.signal(s, lambda *_: stop.touch())
    lines, started = [], False
    try:
        for ln in proc.stderr:  # progress lines pass through as they come
            ln = ln.rstrip("\n")
            if not ln.strip():
                continue
            if ln.startswith(STARTED_MARK):
                started = True
                if not quiet:
                    print(f"lammps: {ln.split()[-1]} MPI ranks under {name}", file=sys.stderr, flush=True)
                continue
            lines.append(ln)
            if ln.startswith("lammps: t =") and not quiet:
                print(ln, file=sys.stderr, flush=True)
        proc.wait()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    for ln in lines:
        if ln.startswith(LAUNCHER_ERROR):
            raise SceneError("--launcher", f"{name!r}: {ln[len(LAUNCHER_ERROR):]}")
        if ln.startswith("RunError: "):
            raise RunError(ln[len("RunError: "):])
    last = next((ln for ln in reversed(lines) if not ln.startswith("lammps: t =")), "no message")
    if proc.returncode != 0 and not started:
        raise SceneError("--launcher", f"{name!r} exited with status {proc.returncode} before any rank "
                         f"started: {last}")
    if proc.returncode != 0:
        raise RunError(f"{name} failed (exit {proc.returncode}): {last}")
    if not RunDir(out).summary_file.exists():
        tail = " | ".join(ln for ln in lines[-5:] if not ln.startswith("lammps: t ="))
        raise RunError(f"{name} ended without a summary in {out}: {tail or 'no message'}")
    return RunDir(out).read_summary()


def _check_world() -> int:
    """Start MPI (through LAMMPS) and check the world against the launcher's word; returns the exit status.

    0: this rank goes on (world rank 0 has written :data:`STARTED_MARK`).  1: the world
    is not the launcher's (the launcher's rank 0 has written a :data:`LAUNCHER_ERROR`
    line; the other processes say nothing, so that the launcher reports one line).
    """
    try:
        load_lammps()
    except LammpsUnavailable as err:
        print(f"RunError: {err}", file=sys.stderr, flush=True)
        return 1
    rank, size = mpi_world()
    declared, declared_rank, source = declared_world()
    if declared is not None and declared != size:
        if declared_rank in (None, 0):
            print(f"{LAUNCHER_ERROR}it started {declared} processes ({source}), but the MPI world that LAMMPS "
                  f"sees has {size} rank{'s' if size != 1 else ''}: the launcher's MPI is not the one "
                  "liblammps is linked to (MPICH ABI, libmpi.so.12); use an MPICH-ABI MPI (MPICH, Intel MPI, "
                  "Cray MPICH, MVAPICH; GRANLMP_MPI_LIBRARY names its libmpi.so.12) or run LAMMPS "
                  "built against this MPI directly (docs/cluster.md)", file=sys.stderr, flush=True)
        return 1
    if rank == 0:
        print(f"{STARTED_MARK} {size}", file=sys.stderr, flush=True)
    return 0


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
    status = _check_world()
    if status:
        return status
    out = Path(args.worker)
    scene = RunDir(out).read_scene()
    try:
        drive(scene, out, args.resume, args.quiet)
    except RunError as err:
        # no MPI_Finalize: the other ranks may be in a collective call; the launcher ends them
        print(f"RunError: {err}", file=sys.stderr, flush=True)
        return 1
    # every rank is past the run: MPI_Finalize waits for all, where a rank that exited first would
    # have the launcher (Hydra) kill rank 0 while it writes the outputs
    finalize_mpi()
    return 0
