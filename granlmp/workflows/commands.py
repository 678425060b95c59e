"""``granlmp solve`` and ``granlmp fit``: argument definitions and entry points.

:mod:`granlmp.cli` wires them: ``add_solve_arguments(parser)`` /
``add_fit_arguments(parser)`` add the arguments to a subparser, and
``solve_main(args)`` / ``fit_main(args)`` take the parsed Namespace and return an
exit code.  Bad input raises :class:`granlmp.analysis.theory.closures.HydroError` (one line naming
the parameter and its allowed range); the CLI prints it and exits 2.  ``--domain``
(both commands): ``centres`` (default, N over [d/2, L - d/2]) or ``box`` (the paper's [0, L]).
``granlmp solve --phases coexistence`` and ``--closure predicted``: the fluid + solid solve.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from granlmp.analysis.fitting import fits

from granlmp.analysis.theory import coexistence, hydro
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER
from granlmp.analysis.theory.enskog import CONDUCTIVITIES, CONTACT_VALUES
from granlmp.analysis.theory.wall_layer import CONDITIONS as WALL_CONDITIONS, wall_layer
from granlmp.checkpoint import scene_digest
from granlmp.rundir import PathError, RunDir, check_output_path, write_json, write_text
from granlmp.runs import verify_run
from granlmp.workflows.rundata import run_profile

#: Largest ``granlmp solve --grid``: the grid is only where the solution is written (the ODE
#: solver chooses its own steps), and 1e6 points (1e-3 d apart at L = 1330) take ~90 MB and
#: a 100 MB CSV; 1e8 took 8.7 GB.
MAX_GRID = 10**6
#: Columns of profiles.csv that ``granlmp fit`` reads.
FIT_COLUMNS = ("x", "density_ratio", "density_ratio_err", "temperature", "temperature_err")
#: ``granlmp solve --phases``: one fluid closure through the box, or fluid + solid with a freezing front
PHASES = ("fluid", "coexistence")
DOMAIN_HELP = ("where the N disks are spread: centres (default), [d/2, L - d/2], where disk centres live "
               "and which the measured density counts; box, the paper's [0, L]")


def add_domain_argument(parser) -> None:
    """``--domain centres|box``, checked by :func:`domain_of` (one line and exit 2, not argparse's usage)."""
    parser.add_argument("--domain", default="centres", help=DOMAIN_HELP)


def add_contact_argument(parser) -> None:
    """``--contact henderson|luding|measured``: the kinetic closures' contact value, checked by :func:`contact_of`."""
    parser.add_argument("--contact", default="henderson",
                        help="contact value chi of the enskog and garzo-dufty closures: henderson (default), luding, "
                             "or measured (the exact engine's, analysis/theory/data/eos_measured.csv)")


def contact_of(args) -> str:
    """``args.contact`` if it is one of the kinetic closures' contact values, else HydroError naming --contact."""
    contact = getattr(args, "contact", "henderson")
    if contact not in CONTACT_VALUES:
        raise HydroError(f"--contact: must be one of {', '.join(CONTACT_VALUES)}, got {contact!r}")
    return contact


def domain_of(args) -> str:
    """``args.domain`` if it is one of :data:`hydro.DOMAINS`, else HydroError naming --domain."""
    domain = getattr(args, "domain", "centres")
    if domain not in hydro.DOMAINS:
        raise HydroError(f"--domain: must be one of {', '.join(hydro.DOMAINS)}, got {domain!r}")
    return domain


def add_solve_arguments(parser) -> None:
    """Arguments of ``granlmp solve``."""
    parser.add_argument("--n-particles", type=float, required=True, help="N, number of disks")
    parser.add_argument("--width", type=float, required=True, help="W [d]")
    parser.add_argument("--length", type=float, required=True, help="L [d]; heated wall at x = 0")
    parser.add_argument("--restitution", type=float, required=True, help="r in [0, 1]")
    parser.add_argument("--gamma", type=float, default=GAMMA_PAPER, help="the paper's gamma (2.26)")
    parser.add_argument("--alpha", type=float, default=ALPHA_PAPER, help="the paper's alpha (1.15)")
    parser.add_argument("--closure", choices=(*hydro.CLOSURES, "predicted"), default="paper",
                        help="paper: eq. zgen; enskog: Enskog kinetic theory (granlmp.analysis.theory.enskog); "
                             "predicted: the best prediction with no fitted constant (Enskog, the measured contact "
                             "value, --phases coexistence, --domain centres)")
    parser.add_argument("--phases", default="fluid",
                        help="fluid (default): one closure through the box; coexistence: the kinetic closure up to the "
                             "freezing area fraction 0.700, a solid branch beyond (granlmp.analysis.theory.coexistence)")
    parser.add_argument("--eos", default="pressgen",
                        help="EOS of the paper closure: pressgen, tonks, henderson, luding, measured")
    add_contact_argument(parser)
    parser.add_argument("--conductivity", default=None,
                        help="Enskog closure's conductivity: enskog (default) or measured (the exact engine's "
                             "Fourier-law table, granlmp.analysis.theory.transport_measured; the default with "
                             "--closure predicted is the prediction's)")
    parser.add_argument("--grid", type=int, default=201,
                        help=f"points on the domain, [d/2, L - d/2] or [0, L] (2 to {MAX_GRID})")
    add_domain_argument(parser)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--pressure", type=float, default=None, help="P [energy/d^2] for the temperature column")
    group.add_argument("--temperature-far-wall", type=float, default=None,
                       help="T at the domain's far end (x = L - d/2 or L) for the temperature column")
    group.add_argument("--temperature-heated-wall", type=float, default=None,
                       help="T at the domain's heated end (x = d/2 or 0) for the temperature column "
                            "(default 1, the heated wall's temperature)")
    group.add_argument("--wall-layer", default=None, metavar="CONDITION",
                       help="the heated wall's kinetic layer sets P (granlmp.analysis.theory.wall_layer): "
                            f"{', '.join(WALL_CONDITIONS)}; the gas at the wall colder than the wall at T = 1 "
                            "(default: maxwell with --closure predicted, else none: T(x_lo) = 1)")
    parser.add_argument("--out", required=True, help="output CSV")


def add_fit_arguments(parser) -> None:
    """Arguments of ``granlmp fit``."""
    parser.add_argument("rundirs", nargs="+", help="run directories (profiles.csv + scene.toml)")
    parser.add_argument("--closure", choices=hydro.CLOSURES, default="paper")
    parser.add_argument("--eos", default="pressgen", help="EOS of the paper closure")
    add_contact_argument(parser)
    parser.add_argument("--walls", choices=("exclude", "correct"), default="exclude",
                        help="bins within d/2 of a wall: exclude them (default) or divide by reachable_fraction")
    add_domain_argument(parser)
    parser.add_argument("--out", default="fit.json", help="output JSON (default fit.json)")
    parser.add_argument("--trust-edited", action="store_true",
                        help="fit runs without checking their outputs against their manifests (the JSON says so)")


def solve_main(args) -> int:
    """``granlmp solve``: write x, z, density_ratio, temperature, z_minus_one to ``args.out``.

    The temperature column is T = (P/rho_c) f(z) from the closure's EOS, with P
    from --pressure, or fixed by --temperature-far-wall T(x_hi) or
    --temperature-heated-wall T(x_lo); default T(x_lo) = 1 (the heated wall's temperature;
    the measured one is lower, the paper's Sec. III).  x: lab positions on the domain,
    [d/2, L - d/2] (centres) or [0, L] (box).  ``--phases coexistence`` (or ``--closure predicted``):
    :func:`granlmp.analysis.theory.coexistence.solve_coexistence`, the same columns (z jumps at the front).
    """
    domain, contact = domain_of(args), contact_of(args)
    check_output_path(args.out)
    grid = getattr(args, "grid", 201)
    if not 2 <= grid <= MAX_GRID:
        raise HydroError(f"--grid: {grid} is out of range; allowed [2, {MAX_GRID}] (the points where the "
                         "solution is written; the solver chooses its own steps)")
    closure, phases = getattr(args, "closure", "paper"), getattr(args, "phases", "fluid")
    conductivity = getattr(args, "conductivity", None)
    if conductivity is not None and conductivity not in CONDUCTIVITIES:
        raise HydroError(f"--conductivity: must be one of {', '.join(CONDUCTIVITIES)}, got {conductivity!r}")
    layer = getattr(args, "wall_layer", None) or ("maxwell" if closure == "predicted" else "none")
    if layer not in WALL_CONDITIONS:
        raise HydroError(f"--wall-layer: must be one of {', '.join(WALL_CONDITIONS)}, got {layer!r}")
    if phases not in PHASES:
        raise HydroError(f"--phases: must be one of {', '.join(PHASES)}, got {phases!r}")
    if closure == "predicted":
        for name, value, wanted in (("--contact", contact, ("henderson", "measured")), ("--domain", domain, ("centres",)),
                                    ("--phases", phases, ("fluid", "coexistence"))):
            if value not in wanted:
                raise HydroError(f"{name}: --closure predicted fixes it (Enskog, measured contact value, coexistence, "
                                 f"centres); got {value!r}")
        closure, contact, phases = coexistence.PREDICTED["closure"], coexistence.PREDICTED["contact"], "coexistence"
        fixed = coexistence.PREDICTED.get("conductivity", "enskog")
        if conductivity not in (None, fixed):
            raise HydroError(f"--conductivity: --closure predicted fixes it ({fixed}); got {conductivity!r}")
        conductivity = fixed
    conductivity = conductivity or "enskog"
    if phases == "coexistence":
        if closure not in coexistence.FLUID_CLOSURES:
            raise HydroError(f"--closure: --phases coexistence takes one of {', '.join(coexistence.FLUID_CLOSURES)} "
                             f"or predicted, got {closure!r}")
        sol = coexistence.solve_coexistence(args.n_particles, args.width, args.length, args.restitution,
                                            closure=closure, contact=contact, grid=grid, domain=domain,
                                            conductivity=conductivity)
    else:
        sol = hydro.solve(args.n_particles, args.width, args.length, args.restitution,
                          getattr(args, "gamma", GAMMA_PAPER), getattr(args, "alpha", ALPHA_PAPER),
                          closure=closure, eos=getattr(args, "eos", "pressgen") or "pressgen",
                          grid=grid, domain=domain, contact=contact, conductivity=conductivity)
    pressure = getattr(args, "pressure", None)
    t_far = getattr(args, "temperature_far_wall", None)
    t_heated = getattr(args, "temperature_heated_wall", None)
    for name, value in (("--pressure", pressure), ("--temperature-far-wall", t_far),
                        ("--temperature-heated-wall", t_heated)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise HydroError(f"{name}: must be a finite number > 0, got {value!r}")
    if pressure is None and t_far is None and t_heated is None and layer != "none":
        pressure = wall_layer(sol, 1.0, condition=layer).pressure
    if pressure is not None:
        temp = sol.temperature(pressure=pressure)
    elif t_far is not None:
        temp = sol.temperature(reference=(sol.parameters["x_hi"], t_far))
    else:
        temp = sol.temperature(reference=(sol.parameters["x_lo"], 1.0 if t_heated is None else t_heated))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    lines = ["x,z,density_ratio,temperature,z_minus_one"]
    lines += [",".join(repr(float(v)) for v in row)
              for row in zip(sol.x, sol.z, sol.density_ratio, temp, sol.z_minus_one)]
    write_text(out, "\n".join(lines) + "\n")
    return 0 if sol.success else 1


def check_run_for_fit(path, trust_edited: bool = False) -> None:
    """Refuse (:class:`PathError`, one line naming the file) a run directory that ``granlmp
    fit`` cannot trust: not a directory, being written (a live run.lock), not complete
    (summary.json's status), its summary disagreeing with its scene (n_particles, seed) or
    its manifest (engine, scene hash), or a profiles.csv that is not numeric, lacks a
    column the fit reads, or has not one row per bin of the scene; and, unless
    ``trust_edited``, outputs that are not the ones its manifest lists (:func:`granlmp.runs.verify_run`)."""
    rd = RunDir(path)
    if not rd.path.is_dir():
        raise PathError(f"{rd.path}: {'not a directory' if rd.path.exists() else 'no such run directory'}")
    for f in (rd.scene_file, rd.summary_file, rd.profiles_file):
        if not f.exists():
            raise PathError(f"{f}: missing; {rd.path} is not a run directory")
    holder = rd.live_lock()
    if holder is not None:
        raise PathError(f"{rd.lock_file}: the run is being written (pid {holder.get('pid', '?')}); fit it when it is done")
    summary = rd.read_summary()
    if summary.get("status") != "complete":
        raise PathError(f"{rd.summary_file}: status {summary.get('status')!r}: the run is not complete "
                        f"(continue it with granlmp run --resume --out {rd.path})")
    scene = rd.read_scene()
    for key, value in (("n_particles", scene.system.n_particles), ("seed", scene.run.seed)):
        if summary.get(key) != value:
            raise PathError(f"{rd.summary_file}: {key} = {summary.get(key)!r}, but scene.toml says {value!r}: "
                            "not the summary of this scene")
    manifest = rd.read_manifest()
    if manifest is not None:
        if summary.get("engine") != manifest["engine"]:
            raise PathError(f"{rd.summary_file}: engine {summary.get('engine')!r}, but manifest.json says "
                            f"{manifest['engine']!r}")
        if scene_digest(scene) != manifest["scene_sha256"]:
            raise PathError(f"{rd.scene_file}: not the scene of manifest.json (its sha256 differs)")
    columns = rd.read_profiles()
    missing = [c for c in FIT_COLUMNS if c not in columns]
    if missing:
        raise PathError(f"{rd.profiles_file}: no column {', '.join(missing)}; expected a run's profiles")
    rows = len(columns["x"])
    if rows != scene.measure.bins:
        raise PathError(f"{rd.profiles_file}: {rows} rows, but the scene has {scene.measure.bins} bins "
                        f"({'header only' if rows == 0 else 'truncated?'})")
    x = columns["x"]
    if not (np.all(np.isfinite(x)) and np.all(np.diff(x) > 0)):
        raise PathError(f"{rd.profiles_file}: column x is not finite and increasing")
    if not trust_edited:
        verify_run(rd)


def fit_main(args) -> int:
    """``granlmp fit RUNDIR ...``: fit (gamma, alpha) and write ``args.out`` (JSON).

    Keys: gamma, gamma_err, alpha, alpha_err (errors scaled by sqrt(max(1, chi2/dof))),
    gamma_err_unscaled, alpha_err_unscaled, chi2, dof, closure, eos, walls, and per
    run the decay length that applies (xi for mean density_ratio >= 0.5, eta below), and domain.
    """
    domain, contact = domain_of(args), contact_of(args)
    out_path = Path(getattr(args, "out", "fit.json"))
    check_output_path(out_path)
    if RunDir(out_path.parent).manifest_file.exists():  # a run directory's files are the run's own
        raise PathError(f"{out_path}: inside the run directory {out_path.parent}; write the fit elsewhere")
    trust = bool(getattr(args, "trust_edited", False))
    for path in args.rundirs:
        check_run_for_fit(path, trust_edited=trust)
    runs, per_run = [], []
    for path in args.rundirs:
        p = Path(path)
        run = run_profile(p)
        runs.append(run)
        entry = {"rundir": str(p)}
        entry.update(fits.decay_lengths_for_run(run, RunDir(p).read_profiles()))
        per_run.append(entry)
    closure = getattr(args, "closure", "paper")
    result = fits.fit_constants(runs, closure=closure, eos=getattr(args, "eos", "pressgen") or "pressgen",
                                walls=getattr(args, "walls", "exclude"), domain=domain, contact=contact)
    out = {"closure": closure, "eos": result.extra.get("eos"), "walls": getattr(args, "walls", "exclude"),
           "domain": domain, "contact": contact if closure != "paper" else None,
           "chi2": result.chi2, "dof": result.dof, "runs": per_run}
    if closure == "paper":
        out.update(gamma=result.values["gamma"], gamma_err=result.errors["gamma"],
                   alpha=result.values["alpha"], alpha_err=result.errors["alpha"],
                   gamma_err_unscaled=result.errors_unscaled["gamma"],
                   alpha_err_unscaled=result.errors_unscaled["alpha"],
                   covariance_unscaled=result.covariance.tolist())
        if result.extra.get("at_bound"):
            names = ", ".join(result.extra["at_bound"])
            out["warning"] = (f"{names} at the bound of the search ([1e-3, 1e3]): these runs do not "
                              "determine it; fit several runs with different densities together")
            print(f"granlmp fit: warning: {out['warning']}", file=sys.stderr)
    else:
        out.update(gamma=None, gamma_err=None, alpha=None, alpha_err=None)
    for entry in per_run:
        for key in ("decay_length_dense", "decay_length_dense_err", "decay_length_dilute", "decay_length_dilute_err"):
            if key in entry and len(per_run) == 1:
                out[key] = entry[key]
    out["runs_verified"] = not trust  # False: --trust-edited, the runs' outputs were not checked
    write_json(args.out, out)
    return 0
