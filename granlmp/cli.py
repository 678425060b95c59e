"""The ``granlmp`` command: one console script with subcommands.

Exit status: 0 success (also a run that is already complete in its directory; for
``granlmp validate``: every quantity within its tolerance); 1 ``granlmp validate`` only:
LAMMPS is outside the tolerance in some quantity; 4 ``granlmp validate`` only: none outside,
some unresolved at this effort (more seeds or longer runs would decide); 2 bad
input (a scene key, a parameter, a path that cannot be used: one line, no traceback);
3 a run that stopped (LAMMPS error, lost atoms, watchdog: the partial output is marked
interrupted), was refused (its directory is locked by another run or holds another
run or files granlmp did not write) or could not write (a read-only file system, a
full disk: one line naming the path); 130 interrupted by the user (the run keeps what
it measured; continue with ``granlmp run --resume --out DIR``).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import functools
import gc
import os
import shutil
import signal
import sys
import threading
from pathlib import Path

from granlmp.errors import GranlmpError
from granlmp.paths import DEFAULT_SCENE, SCENES_DIR
from granlmp.checkpoint import scene_digest
from granlmp.rundir import HEARTBEAT_SECONDS, STOP_WITH_PARENT, PathError, RunDir, RunDirRefused, RunStopped
from granlmp.scene import SceneError, bytes_text, load_scene, parse_override

ENGINES = ("reference", "lammps")
#: Output a run streams to disk [bytes]: per time-series row, and per disk and frame of
#: a trajectory (a text line of id, position, velocity); checked against the free space.
DISK_BYTES_PER_ROW, DISK_BYTES_PER_FRAME_DISK = 160, 100


def default_run_dir(scene, engine: str) -> Path:
    """runs/<name>-<engine>-<hash of the resolved scene>: reruns of one scene share it."""
    return Path("runs") / f"{scene.name}-{engine}-{scene_digest(scene)[:8]}"


def run_engine(scene, engine: str, out: Path, *, resume: bool = False, quiet: bool = False,
               n_procs: int = 1, launcher=None) -> dict:
    """Run ``scene`` on ``engine`` into ``out``; returns the summary (``launcher``: LAMMPS only)."""
    if engine == "reference":
        import reference_sim
        return reference_sim.run_scene(scene, out, resume=resume, quiet=quiet)
    from granlmp.lammps import run_scene
    return run_scene(scene, out, resume=resume, quiet=quiet, n_procs=n_procs, launcher=launcher)


# ----------------------------------------------------------------------------- subcommands
def _check_np(args, engine: str) -> None:
    """--np and --launcher of ``granlmp run`` against the engine and each other."""
    if args.launcher is not None:
        if engine != "lammps":
            raise SceneError("--launcher", "applies to --engine lammps only (the reference engine is serial; "
                             "run independent scenes in parallel instead: docs/cluster.md)")
        if args.np is not None:
            raise SceneError("--np", f"{args.np}, and --launcher {args.launcher!r}: the launcher sets the rank "
                             "count (its -n); give one of the two")
    if (args.np or 1) > 1 and engine != "lammps":
        raise SceneError("--np", f"{args.np} ranks: --np applies to --engine lammps only (the reference "
                         "engine is serial; run independent scenes in parallel instead)")


def _check_disk(scene, out: Path) -> None:
    """Refuse a run whose time series and trajectory would not fit the free space of ``out``."""
    rows = scene.total_time / scene.run.sample_interval
    interval = scene.measure.trajectory_interval
    frames = scene.total_time / interval + 1 if interval > 0 else 0.0
    need = rows * DISK_BYTES_PER_ROW + frames * scene.system.n_particles * DISK_BYTES_PER_FRAME_DISK
    free = shutil.disk_usage(out).free
    if need > free:
        raise RunDirRefused(f"{out}: the run writes ~{bytes_text(need)} (time series, trajectory: "
                            f"measure.trajectory_interval = {interval:g}) and its file system has "
                            f"{bytes_text(free)} free")


def _resume_target(rd: RunDir, engine: str | None):
    """(scene, engine) of the run to continue in ``rd``, from its manifest; None when complete."""
    manifest = rd.read_manifest()
    if manifest is None:
        raise RunDirRefused(f"{rd.path}: no manifest.json, so not a run started by granlmp run: nothing to "
                            "resume (start it again: granlmp run SCENE --out DIR --overwrite)")
    if manifest["engine"] not in ENGINES:
        raise RunDirRefused(f"{rd.manifest_file}: engine {manifest['engine']!r} is none of {', '.join(ENGINES)}")
    if engine is not None and engine != manifest["engine"]:
        raise SceneError("--engine", f"{engine!r}, but {rd.path} holds a {manifest['engine']!r} run "
                         "(manifest.json); give no --engine with --resume")
    scene = rd.read_scene()
    if scene_digest(scene) != manifest["scene_sha256"]:
        raise RunDirRefused(f"{rd.scene_file}: changed since the run started (its sha256 is not the one of "
                            "manifest.json); cannot resume")
    return None if rd.summary_status() == "complete" else (scene, manifest["engine"])


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _on_sigterm(handler):
    """Install ``handler`` for SIGTERM and return the previous one (None off the main thread)."""
    if handler is None:
        return None
    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:
        return None


@contextlib.contextmanager
def _heartbeat(lock):
    """While the block runs, a thread refreshes ``lock``'s heartbeat every ``lock.heartbeat``
    seconds (a lock of another host whose heartbeat stopped is stale), and, for a run a
    cluster worker started (``GRANLMP_STOP_WITH_PARENT`` = the worker's pid), stops the run
    as SIGTERM does (interrupted, resumable) within a second of the worker's end."""
    parent = os.environ.get(STOP_WITH_PARENT)
    stop = threading.Event()

    def beat():
        last, watching = 0.0, parent is not None
        while not stop.wait(1.0):
            if watching and str(os.getppid()) != parent:
                watching = False
                os.kill(os.getpid(), signal.SIGTERM)
                with contextlib.suppress(OSError):  # stderr was the worker's: maybe a broken pipe
                    print(f"granlmp run: note: the worker that started this run (pid {parent}) is gone; "
                          "stopping (resume it with --resume)", file=sys.stderr)
            last += 1.0
            if last >= lock.heartbeat:
                last = 0.0
                with contextlib.suppress(OSError):  # a file system hiccup: the next beat may pass
                    lock.beat()

    thread = threading.Thread(target=beat, name="run.lock heartbeat", daemon=True)
    thread.start()
    try:
        yield lock
    finally:
        stop.set()
        thread.join()


def _run_target(args):
    """(scene, engine, out) of ``granlmp run`` from its arguments, checked before anything is
    written; scene and engine are None with --resume (the run directory holds them)."""
    if args.resume:
        for given, option in ((args.out is None, "--out"), (args.set, "--set"), (args.scene, "SCENE"),
                              (args.overwrite, "--overwrite")):
            if given:
                raise SceneError(option, "--resume takes the run directory alone: granlmp run --resume --out DIR "
                                 "(its scene and engine are in DIR/manifest.json)" if option == "--out" else
                                 "not with --resume: the run directory holds the scene and the engine")
        out = Path(args.out)
        if not out.is_dir():
            raise PathError(f"{out}: {'is not a directory' if out.exists() else 'no such run directory'}")
        return None, None, out
    if args.scene is None:
        raise SceneError("SCENE", "give a scene file (see inputs/scenes/), or --resume --out DIR")
    scene = load_scene(args.scene, dict(parse_override(s) for s in args.set))
    engine = args.engine or "reference"
    _check_np(args, engine)
    out = Path(args.out) if args.out else default_run_dir(scene, engine)
    if out.exists() and not out.is_dir():
        raise PathError(f"{out}: exists and is not a directory; --out names a run directory")
    return scene, engine, out


def cmd_run(args) -> int:
    """``granlmp run``: lock the run directory, check it may take the run, write the
    manifest, run the engine; the lock is released however the run ends, and a run
    refused before it wrote anything leaves nothing behind."""
    scene, engine, out = _run_target(args)
    created = not out.exists()
    rd = RunDir(out).create()
    previous = _on_sigterm(_raise_interrupt)  # the lock is released on SIGTERM too
    try:
        with rd.lock(heartbeat=HEARTBEAT_SECONDS) as lock, _heartbeat(lock):
            if lock.note:
                print(f"granlmp run: note: {lock.note}", file=sys.stderr)
            if args.resume:
                target = _resume_target(rd, args.engine)
                if target is None:
                    print(f"complete: {out} (already complete; nothing to resume)")
                    return 0
                scene, engine = target
                _check_np(args, engine)
            else:
                if rd.claim(scene, engine, overwrite=args.overwrite) == "complete":
                    print(f"complete: {out} (already complete: this scene on {engine}; --overwrite runs it again)")
                    return 0
                _check_disk(scene, out)
                rd.write_manifest(scene, engine)
            try:
                summary = run_engine(scene, engine, out, resume=args.resume, quiet=args.quiet,
                                     n_procs=args.np or 1, launcher=args.launcher)
            except BaseException as err:
                if isinstance(err, OSError) and not err.filename:
                    err.filename = str(out)  # a failed write names no file: name the run directory
                rd.remove_temporaries()
                if not args.resume and [e.name for e in rd.entries()] == [rd.manifest_file.name]:
                    rd.manifest_file.unlink()
                raise
    finally:
        _on_sigterm(previous)
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
    if not args.quiet:
        print(f"{summary.get('status', '?')}: {out}")
    if summary.get("steady_state_warning"):
        print(f"granlmp run: warning: {summary['steady_state_warning']}", file=sys.stderr)
    return 0 if summary.get("status") == "complete" else 130


def cmd_check(args) -> int:
    scene = load_scene(args.scene, dict(parse_override(s) for s in args.set))
    sys.stdout.write(scene.to_toml())
    print(f"# area fraction {scene.area_fraction:.4f}, rho/rho_c {scene.density_ratio:.4f}, "
          f"{scene.n_samples} samples", file=sys.stderr)
    return 0


def cmd_solve(args) -> int:
    from granlmp.workflows import commands
    return commands.solve_main(args)


def cmd_fit(args) -> int:
    from granlmp.workflows import commands
    return commands.fit_main(args)


def cmd_analyse(args) -> int:
    from granlmp.lammps import analyse
    return analyse.main(args.dump, args.scene, args.out) or 0


def cmd_bench(args) -> int:
    if args.engine == "reference":
        from benchmarks import reference
        return reference.main(args.rest) or 0
    if args.engine == "scale":
        from benchmarks import scale
        return scale.main(args.rest) or 0
    from benchmarks import lammps as lammps_bench
    return lammps_bench.bench_main(args.rest) or 0


def cmd_validate(args) -> int:
    from granlmp.workflows import validate
    return validate.main(args)


def cmd_report(args) -> int:
    from granlmp.workflows import reproduce
    return reproduce.report_main(args)


def cmd_reproduce(args) -> int:
    from granlmp.workflows import reproduce
    return reproduce.main(args)


def cmd_tradeoff(args) -> int:
    from granlmp.workflows import tradeoff
    return tradeoff.main(args)


# ----------------------------------------------------------------------------- parser
def _count(text: str) -> int:
    """argparse type of --np, --jobs, --seeds: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed >= 1") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is out of range; allowed >= 1")
    return value


def add_scheduler_arguments(p: argparse.ArgumentParser) -> None:
    """--scheduler and --scheduler-file of a sweeping command (after its ``set_defaults(func=...)``):
    the command then sends its runs where they say (:mod:`granlmp.workflows.executors`)."""
    from granlmp.workflows import executors
    p.add_argument("--scheduler", type=executors.parse_scheduler, default="local",
                   metavar="local|dask|tcp://HOST:PORT|file:PATH",
                   help="where the runs go: local (this machine's processes, the default), dask (a Dask "
                        "cluster of --jobs workers on this machine), a running Dask scheduler, or one of a "
                        "scheduler file; a cluster needs a file system shared at the same path (docs/cluster.md)")
    p.add_argument("--scheduler-file", metavar="PATH",
                   help="the Dask scheduler of this scheduler file (dask scheduler --scheduler-file, dask-jobqueue)")
    p.set_defaults(func=functools.partial(executors.run_command, p.get_default("func")))


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; ``command``, the subcommand to be parsed (None: any), spares the others the
    options that need granlmp.workflows.commands (it imports scipy)."""
    parser = argparse.ArgumentParser(
        prog="granlmp",
        description="Granular hydrodynamics in 2D: the exact event-driven model, LAMMPS, and the "
                    "hydrodynamic theory of Grossman, Zhou & Ben-Naim (PRE 55, 4200, 1997).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run a scene on one engine into a run directory")
    p.add_argument("scene", nargs="?", help="scene file (TOML)")
    p.add_argument("--engine", choices=ENGINES, default=None,
                   help="default reference; with --resume, the engine of DIR/manifest.json")
    p.add_argument("--out", help="run directory (default runs/NAME-ENGINE-HASH)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run in --out (granlmp's files only; other files are never removed)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set system.restitution=0.95 (repeatable)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted run in --out")
    p.add_argument("--np", type=_count, default=None, help="MPI ranks for the LAMMPS engine, under the mpich "
                                                           "wheel's mpiexec (default 1)")
    p.add_argument("--launcher", metavar="COMMAND",
                   help="start the LAMMPS engine's ranks with this command instead, e.g. 'srun -n 64' or "
                        "'mpiexec -f hosts -n 8' (it sets the rank count: not with --np; docs/cluster.md)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("check", help="validate a scene and print it fully resolved")
    p.add_argument("scene")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("solve", help="solve the hydrodynamic density equation (eq. zgen) to CSV")
    if command in (None, "solve"):
        from granlmp.workflows import commands
        commands.add_solve_arguments(p)
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("fit", help="fit gamma and alpha to run directories")
    if command in (None, "fit"):
        from granlmp.workflows import commands
        commands.add_fit_arguments(p)
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("analyse", help="profiles of a run directory from a LAMMPS dump alone")
    p.add_argument("dump", help="LAMMPS text dump (id type x y z vx vy vz), or a run directory holding "
                                "lammps.lammpstrj (a direct lmp run of its lammps_command.txt)")
    p.add_argument("--scene", help="the scene the dump belongs to (default: the run directory's scene.toml)")
    p.add_argument("--out", required=True, help="directory for profiles.csv and friends")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("bench", help="speed benchmarks (see benchmarks/)")
    p.add_argument("engine", choices=(*ENGINES, "scale"),
                   help="reference or lammps: one engine's speed; scale: both engines at N = 10^4 ... 10^6")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options of the benchmark (--help)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser(
        "validate", help="the main job: how far LAMMPS is from the exact engine, quantity by quantity",
        description="Runs the scene (default: the demo) on both engines, several seeds each, and gives for "
                    "each quantity D = (LAMMPS - exact) / exact with its 90%% interval (errors from the "
                    "scatter between seeds) against a relative tolerance: within, outside or unresolved "
                    "(with the effort that would decide). Report in OUT/report.md. Exit status: 0 every "
                    "quantity within; 1 any outside; 4 none outside, some unresolved; 2 bad input; 3 a run "
                    "failed. Tolerances: docs/validation.md.")
    p.add_argument("scene", nargs="?", default=str(DEFAULT_SCENE),
                   help=f"scene file (default {DEFAULT_SCENE.relative_to(SCENES_DIR.parent.parent)})")
    p.add_argument("--out", default="runs/validate", help="output directory (default runs/validate)")
    p.add_argument("--seeds", metavar="N", help="seeds per engine, >= 2 (default: 16 reference, 4 LAMMPS)")
    p.add_argument("--seeds-reference", metavar="N", help="seeds of the exact engine, >= 2 (default 16)")
    p.add_argument("--seeds-lammps", metavar="M", help="seeds of LAMMPS, >= 2 (default 4)")
    p.add_argument("--tolerance", action="append", metavar="Q=TOL",
                   help="relative tolerances, e.g. pressure_far_wall=1%%,density_ratio=0.02 (repeatable; "
                        "over the scene's [validate] table and the defaults)")
    p.add_argument("--jobs", type=_count, default=2, help="parallel runs (default 2)")
    p.add_argument("--np", type=_count, default=1, help="MPI ranks of each LAMMPS run")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_validate)
    if command in (None, "validate"):  # the run path stays free of the workflows
        add_scheduler_arguments(p)

    p = sub.add_parser("report", help="report with figures from run directories")
    p.add_argument("rundirs", nargs="+")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("reproduce", help="run the paper's scenes and write the reproduction report")
    p.add_argument("--out", required=True)
    p.add_argument("--jobs", type=_count, default=2, help="parallel processes (default 2)")
    p.add_argument("--quick", action="store_true", help="reduced version, same report structure")
    p.set_defaults(func=cmd_reproduce)
    if command in (None, "reproduce"):  # the run path stays free of the workflows
        add_scheduler_arguments(p)

    p = sub.add_parser("tradeoff", help="LAMMPS speed against accuracy, measured against the reference")
    p.add_argument("scene")
    p.add_argument("--out", required=True)
    p.add_argument("--quick", action="store_true", help="two settings and one refusal: the machinery only")
    p.add_argument("--runs", help="directory of the runs (default OUT/runs); complete runs are reused")
    p.add_argument("--jobs", type=_count, default=2, help="parallel runs (default 2)")
    p.add_argument("--seeds", type=_count, help="reference seeds of the reference profile (default 8; --quick 3)")
    p.add_argument("--lammps-seeds", type=int, help="LAMMPS seeds per setting, compared as their mean (default 1)")
    p.add_argument("--settings", help="LAMMPS settings instead of the grid, e.g. hooke:1e5:15,hertz:1e5:5")
    p.set_defaults(func=cmd_tradeoff)
    if command in (None, "tradeoff"):  # the run path stays free of the workflows
        add_scheduler_arguments(p)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(next((a for a in argv if not a.startswith("-")), None))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("granlmp: interrupted", file=sys.stderr)
        return 130
    except GranlmpError as err:  # the class says the exit status and the word before the line
        where = "granlmp" if err.exit_status == 2 else f"granlmp {args.command}"
        print(f"{where}: {err.label}: {err}", file=sys.stderr)
        return err.exit_status
    except OSError as err:  # a path that cannot be written: read-only, permission, full disk
        where = f"{err.filename}: " if err.filename else ""
        print(f"granlmp {args.command}: error: {where}{err.strerror or err}", file=sys.stderr)
        full = err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO)
        return 3 if args.command == "run" or full else 2


def console() -> int:
    """The ``granlmp`` command: :func:`main`, then a quick exit.

    Once the command is done, the garbage it left is collected and everything still
    alive is moved to the collector's permanent generation (:func:`gc.freeze`), so the
    interpreter's shutdown does not traverse the numba and LLVM objects of a run again:
    0.15 s less per process on the demo (docs/reference_engine.md, "Fixed cost").
    Finalizers of the garbage still run (the collection), files are closed by then.
    """
    code = main()
    gc.collect()
    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(console())
