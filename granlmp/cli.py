"""The ``granlmp`` command: one console script with subcommands.

Exit status: 0 success (also a run that is already complete in its directory; for
``granlmp validate``: every quantity within its tolerance); 1 ``granlmp validate`` only:
LAMMPS is outside the tolerance in some quantity; 4 ``granlmp validate`` only: none outside,
some unresolved at this effort (more seeds or longer runs would decide); 5 ``granlmp
validate`` only: not one state (an engine's seeds are not one population); 2 bad
input (a scene key, a parameter, a path that cannot be used: one line, no traceback);
3 a run that stopped (LAMMPS error, lost atoms, watchdog: the partial output is marked
interrupted), was refused (its directory is locked by another run or holds another
run or files granlmp did not write) or could not write (a read-only file system, a
full disk: one line naming the path); 130 interrupted by the user (the run keeps what
it measured; continue with ``granlmp run --resume --out DIR``).
"""

from __future__ import annotations

import argparse
import errno
import gc
import shlex
import sys

from granlmp import runs
from granlmp.errors import GranlmpError
from granlmp.paths import DEFAULT_SCENE, SCENES_DIR
from granlmp.scene import SceneError, load_scene, parse_override


def cmd_run(args) -> int:
    """``granlmp run``: :func:`granlmp.runs.run` with the command line's arguments."""
    if args.np is not None and args.launcher is not None:
        raise SceneError("--np", f"{args.np}, and --launcher {args.launcher!r}: the launcher sets the rank "
                         "count (its -n); give one of the two")
    overrides = dict(parse_override(s) for s in args.set)
    if (args.engine or "reference") == "reference" and not args.resume and not args.quiet:
        from granlmp.workflows import runner  # a cold numba cache: the first run compiles the kernel
        if runner.kernel_cache_cold():
            print(f"granlmp run: note: {runner.compile_note('this run')}", file=sys.stderr)
    result = runs.run(args.scene, engine=args.engine, out=args.out, overwrite=args.overwrite, resume=args.resume,
                      ranks=args.np or 1, launcher=args.launcher, quiet=args.quiet, overrides=overrides or None,
                      call=shlex.join(["granlmp", *sys.argv[1:]]) if sys.argv[1:2] == ["run"] else None,
                      figure=not args.no_figure)
    if result.outcome == "reused":
        print(f"complete: {result.path} (already complete; nothing to resume)" if args.resume else
              f"complete: {result.path} (already complete: this scene on {result.engine}; --overwrite runs it again)")
        return 0
    if not args.quiet:
        print(f"{result.outcome}: {result.path}")
    if not args.quiet and result.summary.get("steady_state_warning"):
        print(f"granlmp run: warning: {result.summary['steady_state_warning']}", file=sys.stderr)
    return 0 if result.outcome == "complete" else 130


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
    result = runs.analyse(args.dump, scene=args.scene, out=args.out, call=shlex.join(["granlmp", *sys.argv[1:]]))
    print(f"granlmp analyse: {result.path / 'profiles.csv'}")
    return 0


def _executor(args):
    """The executor of a sweeping command's --scheduler, --scheduler-file and --jobs."""
    from granlmp.workflows import executors
    return executors.open_executor(args.scheduler, args.scheduler_file, args.jobs) or \
        executors.LocalExecutor(args.jobs)


def cmd_validate(args) -> int:
    from granlmp.workflows.validate import validate
    with _executor(args) as executor:
        found = validate(args.scene, tolerances=args.tolerance, seeds=args.seeds, seeds_reference=args.seeds_reference,
                         seeds_lammps=args.seeds_lammps, executor=executor, out=args.out, jobs=args.jobs,
                         ranks=args.np, quiet=args.quiet, label=str(args.scene), trust_edited=args.trust_edited,
                         budget=args.budget)
    return found.exit_status


def cmd_report(args) -> int:
    from granlmp.workflows import reproduce
    print(f"granlmp report: {reproduce.report(args.rundirs, args.out, trust_edited=args.trust_edited)}")
    return 0


def cmd_reproduce(args) -> int:
    from granlmp.workflows import reproduce
    with _executor(args) as executor:
        return reproduce.reproduce(args.out, quick=args.quick, jobs=args.jobs, executor=executor)


def cmd_tradeoff(args) -> int:
    from granlmp.workflows import tradeoff
    options = tradeoff.TradeoffOptions(scene=args.scene, out=args.out, quick=args.quick, runs=args.runs,
                                       jobs=args.jobs, seeds=args.seeds, lammps_seeds=args.lammps_seeds,
                                       settings=args.settings, tolerance=args.tolerance, budget=args.budget,
                                       quiet=False)
    with _executor(args) as executor:
        return tradeoff.tradeoff(options, executor=executor)


# ----------------------------------------------------------------------------- parser
def _count(text: str) -> int:
    """argparse type of --np, --jobs, --seeds: an integer >= 1."""
    try:
        if "_" in text:  # int("1_0") is 10: an option's value is not Python source
            raise ValueError(text)
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed >= 1") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is out of range; allowed >= 1")
    return value


def add_scheduler_arguments(p: argparse.ArgumentParser) -> None:
    """--scheduler and --scheduler-file of a sweeping command: where its runs go
    (:mod:`granlmp.workflows.executors`)."""
    from granlmp.workflows import executors
    p.add_argument("--scheduler", type=executors.parse_scheduler, default="local",
                   metavar="local|dask|tcp://HOST:PORT|file:PATH",
                   help="where the runs go: local (this machine's processes, the default), dask (a Dask "
                        "cluster of --jobs workers on this machine), a running Dask scheduler, or one of a "
                        "scheduler file; a cluster needs a file system shared at the same path (docs/cluster.md)")
    p.add_argument("--scheduler-file", metavar="PATH",
                   help="the Dask scheduler of this scheduler file (dask scheduler --scheduler-file, dask-jobqueue)")


def version_text() -> str:
    """``granlmp --version``: the package's version and the engines' (from the installed distributions)."""
    import importlib.metadata

    from granlmp import __version__
    try:
        lammps = f"lammps {importlib.metadata.version('lammps')}"
    except importlib.metadata.PackageNotFoundError:
        lammps = "lammps not installed"
    return f"granlmp {__version__} (engines: reference, exact event-driven; {lammps}, soft-sphere)"


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; ``command``, the subcommand to be parsed (None: any), spares the others the
    options that need granlmp.workflows.commands (it imports scipy)."""
    parser = argparse.ArgumentParser(
        prog="granlmp",
        description="Granular hydrodynamics in 2D: the exact event-driven model, LAMMPS, and the "
                    "hydrodynamic theory of Grossman, Zhou & Ben-Naim (PRE 55, 4200, 1997).")
    parser.add_argument("--version", action="version", version=version_text())
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run a scene on one engine into a run directory")
    p.add_argument("scene", nargs="?", help="scene file (TOML)")
    p.add_argument("--engine", choices=runs.ENGINES, default=None,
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
    p.add_argument("--no-figure", action="store_true",
                   help="draw no profiles.png (the run's profiles and time series; 1-3 s of matplotlib)")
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
    p.add_argument("dump", help="trajectory dump of either engine (id type x y z vx vy vz [radius]), or a run "
                                "directory holding trajectory.lammpstrj or lammps.lammpstrj (e.g. a direct lmp "
                                "run of its lammps_command.txt)")
    p.add_argument("--scene", help="the scene the dump belongs to (default: the run directory's scene.toml)")
    p.add_argument("--out", required=True, help="directory for profiles.csv and friends")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser(
        "validate", help="the main job: how far LAMMPS is from the exact engine, quantity by quantity",
        description="Runs the scene (default: the demo) on both engines, several seeds each, and gives for "
                    "each quantity D = (LAMMPS - exact) / exact with its 90%% interval (errors from the "
                    "scatter between seeds) against a relative tolerance: within, outside or unresolved "
                    "(with the effort that would decide). Report in OUT/report.md. Exit status: 0 every "
                    "quantity within; 1 any outside; 4 none outside, some unresolved; 5 not one state (a seed of "
                    "an engine is an outlier, e.g. it clustered; the report gives the verdicts with and without "
                    "it); 2 bad input; 3 a run failed. Tolerances: docs/validation.md.")
    p.add_argument("scene", nargs="?", default=str(DEFAULT_SCENE),
                   help=f"scene file (default {DEFAULT_SCENE.relative_to(SCENES_DIR.parent.parent)})")
    p.add_argument("--out", default="runs/validate", help="output directory (default runs/validate)")
    p.add_argument("--seeds", metavar="N", help="seeds per engine, >= 2 (default: 16 reference, 4 LAMMPS)")
    p.add_argument("--seeds-reference", metavar="N", help="seeds of the exact engine, >= 2 (default 16)")
    p.add_argument("--seeds-lammps", metavar="M", help="seeds of LAMMPS, >= 2 (default 4)")
    p.add_argument("--tolerance", action="append", metavar="Q=TOL",
                   help="relative tolerances, e.g. pressure_far_wall=1%%,density_ratio=0.02 (repeatable; "
                        "over the scene's [validate] table and the defaults)")
    p.add_argument("--budget", metavar="DURATION",
                   help="wall time for all the runs (45s, 30m, 2h): seeds in looks, stopping once every quantity is "
                        "resolved (intervals corrected for the repeated looks); --seeds are then the first look's "
                        "(default 12 reference, 3 LAMMPS); a second call with the same --out goes on")
    p.add_argument("--jobs", type=_count, default=2, help="parallel runs (default 2)")
    p.add_argument("--np", type=_count, default=1, help="MPI ranks of each LAMMPS run")
    p.add_argument("--trust-edited", action="store_true",
                   help="reuse complete runs without checking their outputs against their manifests' SHA-256 "
                        "(the report says so)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_validate)
    if command in (None, "validate"):  # the run path stays free of the workflows
        add_scheduler_arguments(p)

    p = sub.add_parser("report", help="report with figures from run directories")
    p.add_argument("rundirs", nargs="+")
    p.add_argument("--out", required=True)
    p.add_argument("--trust-edited", action="store_true",
                   help="report runs without checking their outputs against their manifests (the report says so)")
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
    p.add_argument("--tolerance", action="append", metavar="QUANTITY=TOL,...",
                   help="answer the question: the cheapest setting within these tolerances (validate's syntax, "
                        "e.g. density_ratio=1%%,pressure_far_wall=2%%; a bare quantity takes validate's default; "
                        "repeatable)")
    p.add_argument("--budget", metavar="DURATION",
                   help="wall time for all the runs of the answer together, e.g. 45s, 30m, 2h (default 30m)")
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
    except MemoryError:
        print(f"granlmp {args.command}: error: not enough memory (MemoryError); raise the address-space limit "
              "(ulimit -v) or use a smaller scene", file=sys.stderr)
        return 3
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
