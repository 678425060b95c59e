"""Fits of the paper's decay lengths and constants to measured profiles.

Weighted least squares with the profiles' block errors; errors unscaled and scaled by
max(1, chi2/dof).  Wall bins (``reachable_fraction`` < 1) are excluded by default
(``walls="exclude"``, :func:`~granlmp.analysis.measure.bins.fully_reachable`) or corrected
(``walls="correct"``).  :func:`fit_constants` solves on the centres' domain [d/2, L - d/2] by
default (``domain="box"``: the paper's [0, L]).  The fits: docs/hydro.md ("Fits of the paper's constants").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.theory import hydro
from granlmp.analysis.theory.closures import HydroError
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER, close_packing_density


class FitError(HydroError):
    """A fit that cannot be made (too few points, bad weights); one line (the CLI exits 2)."""


@dataclass
class FitResult:
    """Values, uncertainties and goodness of a fit.

    Attributes
    ----------
    values : dict name -> float
    errors : dict name -> float, scaled by sqrt(max(1, chi2/dof))
    errors_unscaled : dict name -> float
    covariance : ndarray (P, P), unscaled
    chi2 : float
    dof : int
    extra : dict (model details: fit range, number of points, ...)
    """

    values: dict
    errors: dict
    errors_unscaled: dict
    covariance: np.ndarray
    chi2: float
    dof: int
    extra: dict = field(default_factory=dict)

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else math.nan


def _weighted_fit(model, p0, x, y, err, names, bounds=(-np.inf, np.inf), **kw) -> FitResult:
    x, y, err = (np.asarray(a, dtype=float) for a in (x, y, err))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(err) & (err > 0)
    x, y, err = x[ok], y[ok], err[ok]
    if len(x) <= len(p0):
        raise FitError(f"fit of {names}: needs more than {len(p0)} points with finite errors, got {len(x)}")
    res = least_squares(lambda p: (model(x, *p) - y) / err, p0, bounds=bounds, x_scale="jac", **kw)
    return _result_from_lsq(res, names, len(x), extra={"points": int(len(x))})


def _result_from_lsq(res, names, n_points, extra=None) -> FitResult:
    jac = res.jac
    chi2 = float(np.sum(res.fun ** 2))
    dof = int(n_points - len(names))
    try:
        cov = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((len(names), len(names)), np.inf)
    scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
    unscaled = {n: float(math.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(names)}
    scaled = {n: v * math.sqrt(scale) for n, v in unscaled.items()}
    values = {n: float(v) for n, v in zip(names, res.x)}
    return FitResult(values, scaled, unscaled, cov, chi2, dof, extra or {})


def _wall_mask(profile, walls: str):
    reach = np.asarray(profile.get("reachable_fraction", np.ones_like(profile["x"])), dtype=float)
    if walls == "exclude":
        return fully_reachable(reach), np.ones_like(reach)
    if walls == "correct":
        return reach > 0, np.where(reach > 0, reach, 1.0)
    raise FitError(f"walls: must be 'exclude' or 'correct', got {walls!r}")


# ----------------------------------------------------------------------------- single runs
#: forms of :func:`fit_dense_decay_length`
DENSE_FORMS = ("cosh2", "cosh2-free", "exp")


def fit_dense_decay_length(profile: dict, length: float, form: str = "cosh2",
                           x_range: tuple[float, float] | None = None, walls: str = "exclude",
                           mask=None) -> FitResult:
    """xi [length] from a dense run's temperature profile.

    Parameters
    ----------
    profile : dict of columns (``x``, ``temperature``, ``temperature_err``, ``reachable_fraction``)
    length : float, L [length]
    form : "cosh2" fits T(L) cosh^2((L - x)/2 xi) (parameters T_far_wall, decay_length), zero
        slope at the far wall x = L;
        "cosh2-free" fits T_m cosh^2((x_m - x)/2 xi) with the position x_m of the minimum free
        (parameters T_minimum, x_minimum, decay_length): the same dense-limit solution without
        the far-wall condition, for a fit range that ends before the far wall (e.g. where the
        disks freeze);
        "exp" fits T(0) exp(-x/xi) (parameters T_heated_wall, decay_length), the paper's
        eq. hdtemp, valid for L - x >> xi: restrict ``x_range`` accordingly.
    x_range : (lo, hi), optional, bins with lo <= x <= hi
    walls : "exclude" (default) drops bins within d/2 of a wall
    mask : bool array (M,), optional, further bins to use (e.g. the fluid bins)
    """
    x = np.asarray(profile["x"], dtype=float)
    t, terr = np.asarray(profile["temperature"], float), np.asarray(profile["temperature_err"], float)
    use, _ = _wall_mask(profile, walls)
    if x_range is not None:
        use &= (x >= x_range[0]) & (x <= x_range[1])
    if mask is not None:
        use &= np.asarray(mask, dtype=bool)
    mask = use
    x, t, terr = x[mask], t[mask], terr[mask]
    good = np.isfinite(t) & (t > 0)
    if good.sum() < 3:
        raise FitError("fit_dense_decay_length: fewer than 3 bins with a positive temperature")
    slope = np.polyfit(x[good], np.log(t[good]), 1)[0]
    xi0 = 1.0 / max(-slope, 1e-6)
    if form == "cosh2":
        def model(xx, t_far, xi):
            return hydro.dense_profile(xx, length, xi, t_far)
        p0 = (float(t[good][-1]), xi0)
        names = ("temperature_far_wall", "decay_length")
    elif form == "cosh2-free":
        def model(xx, t_min, x_min, xi):
            return t_min * np.cosh((x_min - xx) / (2.0 * xi)) ** 2
        p0 = (float(t[good][-1]), float(length), xi0)
        names = ("temperature_minimum", "x_minimum", "decay_length")
    elif form == "exp":
        def model(xx, t0, xi):
            return t0 * np.exp(-xx / xi)
        p0 = (float(t[good][0] * math.exp(x[good][0] / xi0)), xi0)
        names = ("temperature_heated_wall", "decay_length")
    else:
        raise FitError(f"form: must be one of {list(DENSE_FORMS)}, got {form!r}")
    lower = [0.0] * (len(names) - 1) + [1e-9]
    if form == "cosh2-free":
        lower[1] = -np.inf
    out = _weighted_fit(model, p0, x, t, terr, names, bounds=(lower, [np.inf] * len(names)))
    out.extra.update(form=form, x_range=None if x_range is None else list(x_range))
    return out


def fit_dilute_decay_length(profile: dict, length: float, form: str = "linear",
                            x_range: tuple[float, float] | None = None, walls: str = "exclude") -> FitResult:
    """eta [length] from a dilute run's z(x) = 1/density_ratio.

    Parameters
    ----------
    profile : dict of columns (``x``, ``density_ratio``, ``density_ratio_err``, ``reachable_fraction``)
    length : float, L [length]
    form : "linear" fits z0 - x/eta (default range: x <= L/4, the paper's x << L);
        "implicit" fits the paper's implicit solution with parameters (decay_length,
        z_far_wall) over the whole box.
    x_range : (lo, hi), optional
    walls : "exclude" (default) or "correct"

    Errors of z: z_err = density_ratio_err / density_ratio^2 (first order).
    """
    x = np.asarray(profile["x"], dtype=float)
    y = np.asarray(profile["density_ratio"], float)
    yerr = np.asarray(profile["density_ratio_err"], float)
    mask, reach = _wall_mask(profile, walls)
    y, yerr = y / reach, yerr / reach
    if x_range is None and form == "linear":
        x_range = (0.0, 0.25 * length)
    if x_range is not None:
        mask &= (x >= x_range[0]) & (x <= x_range[1])
    mask &= np.isfinite(y) & (y > 0)
    x, y, yerr = x[mask], y[mask], yerr[mask]
    if len(x) < 3:
        raise FitError("fit_dilute_decay_length: fewer than 3 usable bins")
    z, zerr = 1.0 / y, yerr / y ** 2
    slope, icpt = np.polyfit(x, z, 1)
    eta0 = 1.0 / max(-slope, 1e-9)
    if form == "linear":
        out = _weighted_fit(lambda xx, z0, eta: hydro.dilute_linear_profile(xx, z0, eta), (icpt, eta0),
                            x, z, zerr, ("z_heated_wall", "decay_length"), bounds=([0, 1e-9], [np.inf, np.inf]))
    elif form == "implicit":
        zl0 = float(np.min(z))
        out = _weighted_fit(lambda xx, eta, zl: hydro.dilute_profile(xx, length, eta, zl), (eta0, zl0),
                            x, z, zerr, ("decay_length", "z_far_wall"), bounds=([1e-9, 1e-9], [np.inf, np.inf]))
    else:
        raise FitError(f"form: must be 'linear' or 'implicit', got {form!r}")
    out.extra.update(form=form, x_range=None if x_range is None else list(x_range))
    return out


# ----------------------------------------------------------------------------- sweeps in r
def fit_prefactor(restitutions, decay_lengths, decay_length_errors) -> FitResult:
    """c in decay_length = c (1 - r^2)^(-1/2), weighted least squares over a sweep in r.

    Linear in c: c = sum(w_i q_i) / sum(w_i) with q_i = lambda_i sqrt(1 - r_i^2),
    w_i = 1/(err_i sqrt(1 - r_i^2))^2; its unscaled error 1/sqrt(sum w_i); chi2 with dof = n - 1.
    """
    r = np.asarray(restitutions, dtype=float)
    lam = np.asarray(decay_lengths, dtype=float)
    err = np.asarray(decay_length_errors, dtype=float)
    if np.any(r >= 1) or np.any(r < 0):
        raise FitError("restitutions: must lie in [0, 1) for a decay-length sweep")
    if len(r) < 2 or np.any(~(err > 0)):
        raise FitError("fit_prefactor: needs at least 2 runs with positive errors")
    s = np.sqrt(1.0 - r * r)
    q, qerr = lam * s, err * s
    w = 1.0 / qerr ** 2
    c = float(np.sum(w * q) / np.sum(w))
    c_err = float(1.0 / math.sqrt(np.sum(w)))
    chi2 = float(np.sum(w * (q - c) ** 2))
    dof = len(r) - 1
    scale = math.sqrt(max(1.0, chi2 / dof))
    return FitResult({"prefactor": c}, {"prefactor": c_err * scale}, {"prefactor": c_err},
                     np.array([[c_err ** 2]]), chi2, dof, {"points": len(r)})


def gamma_from_dense_prefactor(c: float, c_err: float = 0.0) -> tuple[float, float]:
    """gamma = 2 c^2 from xi sqrt(1 - r^2) = c = d sqrt(gamma/2); error 4 c c_err."""
    return 2.0 * c * c, 4.0 * abs(c) * c_err


def alpha_from_dilute_prefactor(c_dilute: float, gamma: float, c_dilute_err: float = 0.0,
                                gamma_err: float = 0.0) -> tuple[float, float]:
    """alpha = c' sqrt(64 / (3 gamma)) from eta sqrt(1 - r^2) = c' = alpha d sqrt(3 gamma/64).

    Error by linear propagation of independent c' and gamma errors.
    """
    alpha = c_dilute * math.sqrt(64.0 / (3.0 * gamma))
    rel = math.hypot(c_dilute_err / c_dilute, 0.5 * gamma_err / gamma)
    return alpha, alpha * rel


# ----------------------------------------------------------------------------- joint fit
@dataclass
class RunProfile:
    """One run's density profile and system, the input of :func:`fit_constants`."""

    n_particles: float
    width: float
    length: float
    restitution: float
    edges: np.ndarray
    density_ratio: np.ndarray
    density_ratio_err: np.ndarray
    reachable_fraction: np.ndarray
    name: str = ""

    @classmethod
    def from_columns(cls, columns: dict, n_particles, width, length, restitution, name=""):
        x = np.asarray(columns["x"], dtype=float)
        dx = length / len(x)
        edges = np.concatenate([x - 0.5 * dx, [x[-1] + 0.5 * dx]])
        reach = columns.get("reachable_fraction")
        reach = np.ones_like(x) if reach is None else np.asarray(reach, float)
        return cls(float(n_particles), float(width), float(length), float(restitution), edges,
                   np.asarray(columns["density_ratio"], float), np.asarray(columns["density_ratio_err"], float),
                   reach, name)


#: closures of :func:`fit_constants` with no fitted constant (chi2 only)
CONSTANT_FREE_CLOSURES = ("enskog", "garzo-dufty")


def fit_constants(runs, gamma0: float = GAMMA_PAPER, alpha0: float = ALPHA_PAPER, *,
                  closure: str = "paper", eos: str = "pressgen", walls: str = "exclude",
                  contact: str = "henderson", domain: str = "centres") -> FitResult:
    """(gamma, alpha) by weighted least squares of eq. zgen + bcnorm to density profiles.

    The model of each bin is the bin average of the solver's rho/rho_c (the
    measured density_ratio is a bin average per unit area of the bin's full
    extent); the residuals (model - data)/err of all runs are fitted together.
    Wall bins: docs/hydro.md, "Fits of the paper's constants" (default: excluded,
    :func:`~granlmp.analysis.measure.bins.fully_reachable`; there the model is the same per unit
    of the bin and per unit of its reachable part).  ``walls="correct"`` compares per unit of
    reachable area: the data divided by ``reachable_fraction`` and, on the centres' domain, the
    model averaged over the bin's part in [d/2, L - d/2] (on the box, over the whole bin, as before).

    Parameters
    ----------
    runs : sequence of :class:`RunProfile`
    gamma0, alpha0 : starting values
    closure : "paper" (fits gamma, alpha), or one of :data:`CONSTANT_FREE_CLOSURES` ("enskog",
        "garzo-dufty": no free constant; the result has chi2 and no values)
    eos : EOS of the paper closure (``granlmp.analysis.theory.eos.EOS_BY_NAME``)
    walls : "exclude" or "correct"
    contact : the kinetic closures' contact value ("henderson" or "luding")
    domain : "centres" (default: N over [d/2, L - d/2]) or "box" (the paper's [0, L])

    Returns
    -------
    FitResult with values gamma, alpha (closure "paper"); extra has the closure, the points,
    and (constant-free closures) ``chi2_per_run``.
    """
    runs = list(runs)
    if not runs:
        raise FitError("fit_constants: no runs")
    hydro.domain_bounds(1.0, 1.0, domain)  # one line naming domain if it is not one of hydro.DOMAINS
    per = "reachable" if (walls == "correct" and domain == "centres") else "bin"
    data = []
    for run in runs:
        mask, reach = _wall_mask({"x": run.edges[:-1], "reachable_fraction": run.reachable_fraction}, walls)
        y, err = run.density_ratio / reach, run.density_ratio_err / reach
        mask &= np.isfinite(y) & np.isfinite(err) & (err > 0)
        data.append((run, mask, y, err))
    n_points = int(sum(m.sum() for _, m, _, _ in data))
    guesses = [None] * len(runs)

    def residuals(params):
        gamma, alpha = params
        out = []
        for k, (run, mask, y, err) in enumerate(data):
            sol = hydro.solve(run.n_particles, run.width, run.length, run.restitution, gamma, alpha,
                              closure=closure, eos=eos, contact=contact, grid=2, s_guess=guesses[k],
                              domain=domain)
            guesses[k] = sol.parameters.get("ln_z_far_minus_one")
            model = sol.bin_density_ratio(run.edges, per=per)
            out.append(((model - y) / err)[mask])
        return np.concatenate(out)

    if closure in CONSTANT_FREE_CLOSURES:
        res = residuals((gamma0, alpha0))
        sizes = np.cumsum([0] + [int(m.sum()) for _, m, _, _ in data])
        per_run = [float(np.sum(res[a:b] ** 2)) for a, b in zip(sizes[:-1], sizes[1:])]
        return FitResult({}, {}, {}, np.zeros((0, 0)), float(np.sum(res ** 2)), n_points,
                         {"closure": closure, "contact": contact, "points": n_points, "chi2_per_run": per_run,
                          "domain": domain})
    if n_points <= 2:
        raise FitError(f"fit_constants: needs more than 2 bins with finite errors, got {n_points}")
    lower, upper = 1e-3, 1e3
    res = least_squares(residuals, [gamma0, alpha0], bounds=([lower, lower], [upper, upper]), x_scale="jac",
                        diff_step=1e-4, xtol=1e-8, ftol=1e-10)
    # a constant pinned at a search bound is not determined by these data
    at_bound = [name for name, v in zip(("gamma", "alpha"), res.x)
                if v <= lower * (1 + 1e-6) or v >= upper * (1 - 1e-6)]
    out = _result_from_lsq(res, ("gamma", "alpha"), n_points,
                           extra={"closure": closure, "eos": eos, "walls": walls, "domain": domain,
                                  "points": n_points,
                                  "runs": [r.name for r in runs], "nfev": int(res.nfev),
                                  "at_bound": at_bound})
    return out


def decay_lengths_for_run(run: RunProfile, profile: dict, regime_threshold: float = 0.5) -> dict:
    """The decay length that applies to one run: xi for dense runs, eta for dilute ones.

    A run is "dense" when its mean density_ratio N/(rho_c W L) >= ``regime_threshold``
    (the paper's dense runs: ~0.8; dilute: ~0.1).  Returns a dict with
    ``decay_length_dense`` / ``decay_length_dilute`` and its error, or {} on failure.
    """
    mean_ratio = run.n_particles / (close_packing_density() * run.width * run.length)
    out = {"mean_density_ratio": mean_ratio}
    try:
        if mean_ratio >= regime_threshold:
            fit = fit_dense_decay_length(profile, run.length)
            out["decay_length_dense"] = fit.values["decay_length"]
            out["decay_length_dense_err"] = fit.errors["decay_length"]
        else:
            fit = fit_dilute_decay_length(profile, run.length)
            out["decay_length_dilute"] = fit.values["decay_length"]
            out["decay_length_dilute_err"] = fit.errors["decay_length"]
    except FitError as err:
        out["decay_length_note"] = str(err)
    return out
