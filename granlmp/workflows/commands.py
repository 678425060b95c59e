"""``granlmp solve`` and ``granlmp fit``: argument definitions and entry points.

:mod:`granlmp.cli` wires them: ``add_solve_arguments(parser)`` /
``add_fit_arguments(parser)`` add the arguments to a subparser, and
``solve_main(args)`` / ``fit_main(args)`` take the parsed Namespace and return an
exit code.  Bad input raises :class:`analysis.closures.HydroError` (one line naming
the parameter and its allowed range); the CLI prints it and exits 2.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

from analysis import fits, hydro
from analysis.closures import HydroError
from analysis.constants import ALPHA_PAPER, GAMMA_PAPER
from granlmp.rundir import RunDir, write_json
from granlmp.workflows.rundata import run_profile


def add_solve_arguments(parser) -> None:
    """Arguments of ``granlmp solve``."""
    parser.add_argument("--n-particles", type=float, required=True, help="N, number of disks")
    parser.add_argument("--width", type=float, required=True, help="W [d]")
    parser.add_argument("--length", type=float, required=True, help="L [d]; heated wall at x = 0")
    parser.add_argument("--restitution", type=float, required=True, help="r in [0, 1]")
    parser.add_argument("--gamma", type=float, default=GAMMA_PAPER, help="the paper's gamma (2.26)")
    parser.add_argument("--alpha", type=float, default=ALPHA_PAPER, help="the paper's alpha (1.15)")
    parser.add_argument("--closure", choices=hydro.CLOSURES, default="paper",
                        help="paper: eq. zgen; enskog: Enskog kinetic theory (analysis.kinetic)")
    parser.add_argument("--eos", default="pressgen", help="EOS of the paper closure: pressgen, tonks, henderson, luding")
    parser.add_argument("--grid", type=int, default=201, help="points on [0, L]")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--pressure", type=float, default=None, help="P [energy/d^2] for the temperature column")
    group.add_argument("--temperature-far-wall", type=float, default=None, help="T(L) for the temperature column")
    group.add_argument("--temperature-heated-wall", type=float, default=None,
                       help="T(0) for the temperature column (default 1, the heated wall's temperature)")
    parser.add_argument("--out", required=True, help="output CSV")


def add_fit_arguments(parser) -> None:
    """Arguments of ``granlmp fit``."""
    parser.add_argument("rundirs", nargs="+", help="run directories (profiles.csv + scene.toml)")
    parser.add_argument("--closure", choices=hydro.CLOSURES, default="paper")
    parser.add_argument("--eos", default="pressgen", help="EOS of the paper closure")
    parser.add_argument("--walls", choices=("exclude", "correct"), default="exclude",
                        help="bins within d/2 of a wall: exclude them (default) or divide by reachable_fraction")
    parser.add_argument("--out", default="fit.json", help="output JSON (default fit.json)")


def solve_main(args) -> int:
    """``granlmp solve``: write x, z, density_ratio, temperature, z_minus_one to ``args.out``.

    The temperature column is T = (P/rho_c) f(z) from the closure's EOS, with P
    from --pressure, or fixed by --temperature-far-wall T(L) or
    --temperature-heated-wall T(0); default T(0) = 1 (the heated wall's temperature;
    the measured T(0) is lower, the paper's Sec. III).
    """
    sol = hydro.solve(args.n_particles, args.width, args.length, args.restitution,
                      getattr(args, "gamma", GAMMA_PAPER), getattr(args, "alpha", ALPHA_PAPER),
                      closure=getattr(args, "closure", "paper"), eos=getattr(args, "eos", "pressgen") or "pressgen",
                      grid=getattr(args, "grid", 201))
    pressure = getattr(args, "pressure", None)
    t_far = getattr(args, "temperature_far_wall", None)
    t_heated = getattr(args, "temperature_heated_wall", None)
    for name, value in (("--pressure", pressure), ("--temperature-far-wall", t_far),
                        ("--temperature-heated-wall", t_heated)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise HydroError(f"{name}: must be a finite number > 0, got {value!r}")
    if pressure is not None:
        temp = sol.temperature(pressure=pressure)
    elif t_far is not None:
        temp = sol.temperature(reference=(args.length, t_far))
    else:
        temp = sol.temperature(reference=(0.0, 1.0 if t_heated is None else t_heated))
    out = Path(args.out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["x", "z", "density_ratio", "temperature", "z_minus_one"])
        for row in zip(sol.x, sol.z, sol.density_ratio, temp, sol.z_minus_one):
            w.writerow([repr(float(v)) for v in row])
    return 0 if sol.success else 1



def fit_main(args) -> int:
    """``granlmp fit RUNDIR ...``: fit (gamma, alpha) and write ``args.out`` (JSON).

    Keys: gamma, gamma_err, alpha, alpha_err (errors scaled by sqrt(max(1, chi2/dof))),
    gamma_err_unscaled, alpha_err_unscaled, chi2, dof, closure, eos, walls, and per
    run the decay length that applies (xi for mean density_ratio >= 0.5, eta below).
    """
    runs, per_run = [], []
    for path in args.rundirs:
        p = Path(path)
        if not (p / "profiles.csv").exists() or not (p / "scene.toml").exists():
            raise HydroError(f"rundirs: {path} is not a run directory (needs profiles.csv and scene.toml)")
        run = run_profile(p)
        runs.append(run)
        entry = {"rundir": str(p)}
        entry.update(fits.decay_lengths_for_run(run, RunDir(p).read_profiles()))
        per_run.append(entry)
    closure = getattr(args, "closure", "paper")
    result = fits.fit_constants(runs, closure=closure, eos=getattr(args, "eos", "pressgen") or "pressgen",
                                walls=getattr(args, "walls", "exclude"))
    out = {"closure": closure, "eos": result.extra.get("eos"), "walls": getattr(args, "walls", "exclude"),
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
    write_json(args.out, out)
    return 0
