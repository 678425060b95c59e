"""The ``granlmp`` command: one console script with subcommands.

Exit status: 0 success; 2 bad input (a scene key, a parameter: one line, no
traceback); 3 a run that stopped (LAMMPS error, lost atoms, watchdog: the
partial output is marked interrupted); 130
interrupted by the user (the run keeps what it measured; continue with
``granlmp run --resume DIR``).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

from analysis.closures import HydroError
from granlmp.paths import DEFAULT_SCENE, SCENES_DIR
from granlmp.rundir import RunStopped
from granlmp.scene import SceneError, load_scene, parse_override

ENGINES = ("reference", "lammps")


def default_run_dir(scene, engine: str) -> Path:
    """runs/<name>-<engine>-<hash of the resolved scene>: reruns of one scene share it."""
    digest = hashlib.sha1(scene.to_toml().encode()).hexdigest()[:8]
    return Path("runs") / f"{scene.name}-{engine}-{digest}"


def run_engine(scene, engine: str, out: Path, *, resume: bool = False, quiet: bool = False,
               n_procs: int = 1) -> dict:
    """Run ``scene`` on ``engine`` into ``out``; returns the summary."""
    if engine == "reference":
        import reference_sim
        return reference_sim.run_scene(scene, out, resume=resume, quiet=quiet)
    from granlmp.lammps import run_scene
    return run_scene(scene, out, resume=resume, quiet=quiet, n_procs=n_procs)


# ----------------------------------------------------------------------------- subcommands
def cmd_run(args) -> int:
    if args.resume:
        if args.out is None:
            raise SceneError("--out", "--resume needs the run directory: granlmp run --resume --out DIR")
        scene = load_scene(Path(args.out) / "scene.toml")
        if args.set:
            raise SceneError("--set", "cannot change a scene on --resume; start a new run instead")
    else:
        if args.scene is None:
            raise SceneError("SCENE", "give a scene file (see inputs/scenes/), or --resume --out DIR")
        scene = load_scene(args.scene)
        if args.set:
            scene = scene.with_overrides(dict(parse_override(s) for s in args.set))
    if args.np > 1 and args.engine != "lammps":
        raise SceneError("--np", f"{args.np} ranks: --np applies to --engine lammps only (the reference "
                         "engine is serial; run independent scenes in parallel instead)")
    out = Path(args.out) if args.out else default_run_dir(scene, args.engine)
    summary = run_engine(scene, args.engine, out, resume=args.resume, quiet=args.quiet,
                         n_procs=args.np)
    if not args.quiet:
        print(f"{summary.get('status', '?')}: {out}")
    if summary.get("steady_state_warning"):
        print(f"granlmp run: warning: {summary['steady_state_warning']}", file=sys.stderr)
    return 0 if summary.get("status") == "complete" else 130


def cmd_check(args) -> int:
    scene = load_scene(args.scene)
    if args.set:
        scene = scene.with_overrides(dict(parse_override(s) for s in args.set))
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
    p.add_argument("--engine", choices=ENGINES, default="reference")
    p.add_argument("--out", help="run directory (default runs/NAME-ENGINE-HASH)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set system.restitution=0.95 (repeatable)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted run in --out")
    p.add_argument("--np", type=_count, default=1, help="MPI ranks for the LAMMPS engine (default 1)")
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
    p.add_argument("dump", help="LAMMPS text dump (id type x y z vx vy vz)")
    p.add_argument("--scene", required=True, help="the scene the dump belongs to")
    p.add_argument("--out", required=True, help="directory for profiles.csv and friends")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("bench", help="speed benchmarks (see benchmarks/)")
    p.add_argument("engine", choices=ENGINES)
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options of the benchmark (--help)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("validate", help="the main job: demo scene on both engines, cross-check, "
                                        "fit, short report")
    p.add_argument("scene", nargs="?", default=str(DEFAULT_SCENE),
                   help=f"scene file (default {DEFAULT_SCENE.relative_to(SCENES_DIR.parent.parent)})")
    p.add_argument("--out", default="runs/validate", help="output directory (default runs/validate)")
    p.add_argument("--np", type=_count, default=1, help="MPI ranks for the LAMMPS run")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("report", help="report with figures from run directories")
    p.add_argument("rundirs", nargs="+")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("reproduce", help="run the paper's scenes and write the reproduction report")
    p.add_argument("--out", required=True)
    p.add_argument("--jobs", type=_count, default=2, help="parallel processes (default 2)")
    p.add_argument("--quick", action="store_true", help="reduced version, same report structure")
    p.set_defaults(func=cmd_reproduce)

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
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(next((a for a in argv if not a.startswith("-")), None))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (SceneError, HydroError) as err:
        print(f"granlmp: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granlmp: interrupted", file=sys.stderr)
        return 130
    except RunStopped as err:
        print(f"granlmp {args.command}: stopped: {err}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
