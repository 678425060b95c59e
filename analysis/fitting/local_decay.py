"""The local decay constant c_loc(x) of a temperature profile, against density and from theory.

c_loc = (T (T - T_L))^(1/2) / |dT/dx| (1 - r^2)^(1/2) is the paper's dense prefactor measured
locally: :func:`local_decay_constant` (windows of a profile, errors propagated through T_L),
:func:`c_loc_against_density` and :func:`density_where` (a table over runs), and the closures'
curves (:func:`theory_c_loc`).  Estimator, errors, the far-wall temperature and the theory:
docs/hydro.md ("The local decay constant c_loc").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import quad
from scipy.optimize import least_squares

from granlmp.analysis.theory import hydro
from granlmp.analysis.theory.closures import HydroError, derivative_step, five_point_derivative
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER

FAR_WALL_METHODS = ("cosh2", "quadratic", "last-bins")


class DecayError(HydroError):
    """Bad input or an estimate that cannot be made; ``str(err)`` is one line naming the field."""


@dataclass
class FarWallTemperature:
    """T_L [energy], its error, the method, and dT_L/dT_j for every bin j (shape (M,))."""

    value: float
    error: float
    method: str
    gradient: np.ndarray = field(repr=False)


def far_wall_temperature(x, temperature, temperature_err, length: float, window: float,
                         method: str = "cosh2") -> FarWallTemperature:
    """T_L from the bins with L - x <= window (docs/hydro.md, "The local decay constant c_loc": "The far-wall temperature").

    Parameters
    ----------
    x, temperature, temperature_err : arrays (M,) [length], [energy], [energy]
    length : float, L [length]
    window : float [length]
    method : "cosh2", "quadratic" or "last-bins"
    """
    x, t, s = (np.asarray(a, dtype=float) for a in (x, temperature, temperature_err))
    near = (length - x) <= window
    if method not in FAR_WALL_METHODS:
        raise DecayError(f"far_wall: must be one of {list(FAR_WALL_METHODS)}, got {method!r}")
    need = 1 if method == "last-bins" else 3
    if near.sum() < need:
        raise DecayError(f"far_wall_window: needs at least {need} bins within {window:g} of the far wall, "
                         f"got {int(near.sum())}")
    xn, tn, sn = x[near], t[near], s[near]
    wt = 1.0 / sn ** 2
    grad = np.zeros_like(x)
    if method == "last-bins":
        value = float(np.sum(wt * tn) / np.sum(wt))
        grad[near] = wt / np.sum(wt)
    elif method == "quadratic":
        design = np.column_stack([np.ones_like(xn), (length - xn) ** 2])
        gram = design.T @ (design * wt[:, None])
        response = np.linalg.solve(gram, design.T * wt[None, :])  # d(params)/d(T_j)
        value = float(response[0] @ tn)
        grad[near] = response[0]
    else:
        def model(p):
            return p[0] * np.cosh((length - xn) / (2.0 * p[1])) ** 2

        t0 = float(tn[np.argmax(xn)])
        res = least_squares(lambda p: (model(p) - tn) / sn, [t0, max(window, 1.0)],
                            bounds=([0.0, 1e-3], [np.inf, np.inf]), x_scale="jac", xtol=1e-14, ftol=1e-14)
        jac = res.jac * sn[:, None]  # d model / d params
        gram = jac.T @ (jac * wt[:, None])
        response = np.linalg.solve(gram, jac.T * wt[None, :])
        value = float(res.x[0])
        grad[near] = response[0]
    error = float(math.sqrt(np.sum((grad * s) ** 2)))
    return FarWallTemperature(value, error, method, grad)


@dataclass(frozen=True)
class LocalDecayOptions:
    """Settings of the estimator of :func:`local_decay_constant` (docs/hydro.md, "The local decay constant c_loc").

    Attributes
    ----------
    far_wall : "cosh2" (default), "quadratic" or "last-bins": how T_L is estimated when not given
    far_wall_window : float, bins within this distance of the far wall give T_L (default the window)
    step : float, spacing of the windows (default the window: no overlap)
    min_bins : int, fewest bins for a window
    min_excess : float, bins with T - T_L below this many errors are not used
    max_relative_error : float, windows whose c_loc_err / c_loc exceeds this are dropped (next to
        the far wall T - T_L is small and the estimate is no longer linear in the noise: on the
        synthetic profiles of tests/test_decay.py a window with 30% error is biased by +20%)
    """

    far_wall: str = "cosh2"
    far_wall_window: float | None = None
    step: float | None = None
    min_bins: int = 3
    min_excess: float = 3.0
    max_relative_error: float = 0.25


@dataclass(frozen=True)
class LocalDecayConstant:
    """Result of :func:`local_decay_constant` for one profile; arrays have one entry per window (K).

    Attributes
    ----------
    x : window centres, the weighted mean x of the window's bins [length]
    x_lo, x_hi : window edges [length]
    c_loc, c_loc_err : the local decay constant and its total error
    c_loc_err_bins : the part from the window's own bins (the line fit alone)
    covariance : (K, K), all windows (they share T_L)
    density_ratio, density_ratio_err : mean rho/rho_c over the window's bins (nan if not given)
    chi2, bins : chi^2 of the line in w and the number of bins of each window
    temperature_far_wall : FarWallTemperature
    restitution, window : the inputs
    """

    x: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    c_loc: np.ndarray
    c_loc_err: np.ndarray
    c_loc_err_bins: np.ndarray
    covariance: np.ndarray
    density_ratio: np.ndarray
    density_ratio_err: np.ndarray
    chi2: np.ndarray
    bins: np.ndarray
    temperature_far_wall: FarWallTemperature
    restitution: float
    window: float


@dataclass(frozen=True)
class _Window:
    """One window's line fit in w = arccosh (T/T_L)^(1/2), before the windows' covariance is formed."""

    x: float
    x_lo: float
    x_hi: float
    c_loc: float
    c_loc_err_bins: float
    density_ratio: float
    density_ratio_err: float
    chi2: float
    bins: int
    gradient: np.ndarray  # dc_loc / dT_j over the used bins
    gradient_far_wall: float  # dc_loc / dT_L


def _as_profile(x, temperature, temperature_err, mask):
    x, t, s = (np.asarray(a, dtype=float) for a in (x, temperature, temperature_err))
    if not (x.ndim == 1 and x.shape == t.shape == s.shape and len(x) >= 3):
        raise DecayError(f"x, temperature, temperature_err: must be 1-d arrays of one length >= 3, "
                         f"got shapes {x.shape}, {t.shape}, {s.shape}")
    ok = np.isfinite(x) & np.isfinite(t) & np.isfinite(s) & (s > 0) & (t > 0)
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    return x, t, s, ok


def local_decay_constant(x, temperature, temperature_err, restitution: float, window: float, *,
                         length: float | None = None, density_ratio=None, density_ratio_err=None, mask=None,
                         temperature_far_wall: float | None = None, temperature_far_wall_err: float = 0.0,
                         options: LocalDecayOptions = LocalDecayOptions()) -> LocalDecayConstant:
    """c_loc in windows of a temperature profile (docs/hydro.md, "The local decay constant c_loc": estimator, errors, T_L).

    Parameters
    ----------
    x, temperature, temperature_err : arrays (M,), bin centres [length], T and its standard error [energy]
    restitution : float, r in [0, 1)
    window : float, window width [length], about xi
    length : float, optional, L; default the last bin centre plus half a bin
    density_ratio, density_ratio_err : arrays (M,), optional, rho/rho_c per bin
    mask : bool array (M,), optional, bins to use (e.g. :func:`~granlmp.analysis.measure.bins.fully_reachable`)
    temperature_far_wall : float, optional, T_L given; otherwise estimated by ``options.far_wall``
    temperature_far_wall_err : float, the error of a given T_L
    options : :class:`LocalDecayOptions`, the estimator's settings
    """
    if not (isinstance(restitution, (int, float, np.floating)) and 0.0 <= restitution < 1.0):
        raise DecayError(f"restitution: must be in [0, 1), got {restitution!r}")
    if not (isinstance(window, (int, float, np.floating)) and window > 0 and math.isfinite(window)):
        raise DecayError(f"window: must be a finite number > 0, got {window!r}")
    x, t, s, ok = _as_profile(x, temperature, temperature_err, mask)
    xs = np.sort(x)
    length = float(xs[-1] + 0.5 * (xs[-1] - xs[-2])) if length is None else float(length)
    xu, tu, su = x[ok], t[ok], s[ok]
    if temperature_far_wall is None:
        far = far_wall_temperature(xu, tu, su, length, options.far_wall_window or window, options.far_wall)
    else:
        if not temperature_far_wall > 0:
            raise DecayError(f"temperature_far_wall: must be > 0, got {temperature_far_wall!r}")
        far = FarWallTemperature(float(temperature_far_wall), float(temperature_far_wall_err), "given",
                                 np.zeros_like(xu))
    t_l = far.value
    usable = (tu - t_l) > options.min_excess * np.sqrt(su ** 2 + far.error ** 2)
    if density_ratio is not None:
        rho = np.asarray(density_ratio, dtype=float)[ok]
        rho_err = (np.zeros_like(rho) if density_ratio_err is None
                   else np.asarray(density_ratio_err, dtype=float)[ok])
    step = window if options.step is None else float(options.step)
    prefactor = math.sqrt(1.0 - restitution ** 2)

    excess = np.where(usable, tu - t_l, 1.0)
    w = np.where(usable, np.arccosh(np.sqrt(np.where(usable, tu / t_l, 1.0))), 0.0)
    dw_dt = 0.5 / np.sqrt(tu * excess)
    dw_dtl = -np.sqrt(tu) / (2.0 * t_l * np.sqrt(excess))
    sigma_w = su * dw_dt

    windows: list[_Window] = []
    hi = length
    while hi > xs[0]:
        lo = hi - window
        sel = usable & (xu > lo) & (xu <= hi)
        hi -= step
        if sel.sum() < options.min_bins:
            continue
        wt = 1.0 / sigma_w[sel] ** 2
        xbar = float(np.sum(wt * xu[sel]) / np.sum(wt))
        sxx = float(np.sum(wt * (xu[sel] - xbar) ** 2))
        a = wt * (xu[sel] - xbar) / sxx  # slope = sum a w
        slope = float(np.sum(a * w[sel]))
        if slope == 0.0:
            continue
        c = prefactor / (2.0 * abs(slope))
        dc_db = -c / slope
        g = np.zeros_like(xu)
        g[np.flatnonzero(sel)] = dc_db * a * dw_dt[sel]
        dc_dtl = dc_db * float(np.sum(a * dw_dtl[sel]))
        g += dc_dtl * far.gradient
        intercept = float(np.sum(wt * w[sel]) / np.sum(wt)) - slope * xbar
        chi2 = float(np.sum(wt * (w[sel] - intercept - slope * xu[sel]) ** 2))
        err_bins = abs(dc_db) / math.sqrt(sxx)
        if density_ratio is not None:
            rsel = sel & np.isfinite(rho)
            nr = max(int(rsel.sum()), 1)
            dens, dens_err = float(np.mean(rho[rsel])), float(math.sqrt(np.sum(rho_err[rsel] ** 2)) / nr)
        else:
            dens, dens_err = math.nan, math.nan
        windows.append(_Window(xbar, lo, lo + window, c, err_bins, dens, dens_err, chi2, int(sel.sum()), g, dc_dtl))
    if windows:
        gm = np.array([wd.gradient for wd in windows])
        errs = np.sqrt(((gm * su[None, :] ** 2) @ gm.T).diagonal()
                       + (np.array([wd.gradient_far_wall for wd in windows]) * far.error) ** 2
                       * (far.method == "given"))
        windows = [wd for wd, err in zip(windows, errs) if err <= options.max_relative_error * wd.c_loc]
    if not windows:
        raise DecayError(f"window: no window of width {window:g} holds {options.min_bins} bins with T - T_L above "
                         f"{options.min_excess:g} errors")
    windows = windows[::-1]
    gmat = np.array([wd.gradient for wd in windows])
    gtl = np.array([wd.gradient_far_wall for wd in windows])
    cov = (gmat * su[None, :] ** 2) @ gmat.T
    if far.method == "given":
        cov = cov + np.outer(gtl, gtl) * far.error ** 2

    def column(name, dtype=float):
        return np.array([getattr(wd, name) for wd in windows], dtype=dtype)

    return LocalDecayConstant(
        x=column("x"), x_lo=column("x_lo"), x_hi=column("x_hi"), c_loc=column("c_loc"),
        c_loc_err=np.sqrt(np.diag(cov)), c_loc_err_bins=column("c_loc_err_bins"), covariance=cov,
        density_ratio=column("density_ratio"), density_ratio_err=column("density_ratio_err"),
        chi2=column("chi2"), bins=column("bins", int), temperature_far_wall=far,
        restitution=float(restitution), window=float(window))


# ----------------------------------------------------------------------------- against density
@dataclass
class DensityTable:
    """c_loc against rho/rho_c from :func:`c_loc_against_density`; one row per density bin (R).

    Attributes
    ----------
    edges : (R + 1,) the density bins' edges
    density_ratio, density_ratio_err : the rows' weighted mean density and its error
    c_loc, c_loc_err : generalised-least-squares mean of the windows in the row and its error
    c_loc_err_scaled : c_loc_err times sqrt(max(1, chi2/dof)) (the scatter of the windows)
    chi2, dof : the windows' scatter about the row mean (dof = windows - 1)
    windows : number of windows in each row
    covariance : (R, R) of c_loc between rows (windows of one run share T_L)
    """

    edges: np.ndarray
    density_ratio: np.ndarray
    density_ratio_err: np.ndarray
    c_loc: np.ndarray
    c_loc_err: np.ndarray
    c_loc_err_scaled: np.ndarray
    chi2: np.ndarray
    dof: np.ndarray
    windows: np.ndarray
    covariance: np.ndarray


def c_loc_against_density(results, edges) -> DensityTable:
    """Merge the windows of several runs (other r, seeds, boxes) into a table c_loc(rho/rho_c).

    Each row averages the windows whose density falls in [edges[k], edges[k+1]) by generalised
    least squares, mean = (1' C^-1 c)/(1' C^-1 1), with C the windows' covariance (block
    diagonal over runs: windows of one run are correlated through T_L).  The row's density is
    the same weighted mean of the windows' densities.  Rows with no window are left out.

    Parameters
    ----------
    results : list of LocalDecayConstant (with densities)
    edges : array (R + 1,), increasing rho/rho_c
    """
    results = list(results)
    edges = np.asarray(edges, dtype=float)
    if not results:
        raise DecayError("results: needs at least one LocalDecayConstant, got none")
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
        raise DecayError("edges: must be an increasing 1-d array of at least 2 densities")
    c = np.concatenate([r.c_loc for r in results])
    rho = np.concatenate([r.density_ratio for r in results])
    rho_err = np.concatenate([r.density_ratio_err for r in results])
    if not np.all(np.isfinite(rho)):
        raise DecayError("results: every LocalDecayConstant needs a density profile (density_ratio=)")
    size = len(c)
    cov = np.zeros((size, size))
    start = 0
    for r in results:
        k = len(r.c_loc)
        cov[start:start + k, start:start + k] = r.covariance
        start += k
    which = np.digitize(rho, edges) - 1
    weights, rows = [], []
    for b in range(len(edges) - 1):
        idx = np.flatnonzero(which == b)
        if len(idx) == 0:
            continue
        inv = np.linalg.inv(cov[np.ix_(idx, idx)])
        g = np.zeros(size)
        g[idx] = inv.sum(axis=1) / inv.sum()
        mean = float(g @ c)
        resid = c[idx] - mean
        chi2 = float(resid @ inv @ resid)
        weights.append(g)
        rows.append((float(g @ rho), float(math.sqrt(np.sum((g * rho_err) ** 2))), mean, chi2, len(idx) - 1, len(idx)))
    gmat = np.array(weights)
    row_cov = gmat @ cov @ gmat.T
    err = np.sqrt(np.diag(row_cov))
    cols = [np.array(v) for v in zip(*rows)]
    dof = cols[4].astype(int)
    birge = np.sqrt(np.maximum(1.0, np.where(dof > 0, cols[3] / np.maximum(dof, 1), 1.0)))
    return DensityTable(edges, cols[0], cols[1], cols[2], err, err * birge, cols[3], dof, cols[5].astype(int), row_cov)


def density_where(table: DensityTable, c_value: float, scaled: bool = True) -> tuple[float, float]:
    """rho/rho_c where c_loc = c_value, by linear interpolation between the two rows that bracket it.

    The first crossing in increasing density is used.  The error propagates the two rows' c_loc
    covariance (scaled by their Birge ratios if ``scaled``) and their density errors:
    rho* = rho1 + (c* - c1)(rho2 - rho1)/(c2 - c1).

    Returns
    -------
    (rho*, error) : floats
    """
    c, rho = table.c_loc, table.density_ratio
    for k in range(len(c) - 1):
        c1, c2 = c[k], c[k + 1]
        if (c1 - c_value) * (c2 - c_value) <= 0 and c1 != c2:
            break
    else:
        raise DecayError(f"c_value: {c_value!r} is not crossed by the table (c_loc from {c.min():.4g} to {c.max():.4g})")
    drho, dc = rho[k + 1] - rho[k], c2 - c1
    frac = (c_value - c1) / dc
    value = float(rho[k] + frac * drho)
    grad_c = np.array([drho * (c_value - c2) / dc ** 2, -drho * (c_value - c1) / dc ** 2])
    cov = table.covariance[k:k + 2, k:k + 2].copy()
    if scaled:
        scale = table.c_loc_err_scaled[k:k + 2] / table.c_loc_err[k:k + 2]
        cov = cov * np.outer(scale, scale)
    var = float(grad_c @ cov @ grad_c) + ((1 - frac) * table.density_ratio_err[k]) ** 2 \
        + (frac * table.density_ratio_err[k + 1]) ** 2
    return value, math.sqrt(var)


# ----------------------------------------------------------------------------- theory
def _f_and_slope(closure, eps):
    eps = np.asarray(eps, dtype=float)
    f = closure.temperature_factor(eps)
    f_prime = five_point_derivative(closure.temperature_factor, eps, derivative_step(eps, closure.log_variables))
    return f, f_prime


def closure_decay_constant(closure, restitution: float, z_minus_one, dz_dx, z_far_minus_one: float):
    """c_loc at points with z - 1 and dz/dx given (docs/hydro.md, "The local decay constant c_loc": "Theory").

    c_loc = (1 - r^2)^(1/2) (f (f - f_L))^(1/2) / (|f'(z)| |dz/dx|), T = (P/rho_c) f(z).

    Parameters
    ----------
    closure : an :class:`granlmp.analysis.theory.closures.Closure`
    restitution : float
    z_minus_one, dz_dx : arrays (K,), z - 1 and dz/dx [1/length]
    z_far_minus_one : float, z(L) - 1
    """
    f, f_prime = _f_and_slope(closure, z_minus_one)
    f_far = closure.temperature_factor(np.array([z_far_minus_one]))[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return math.sqrt(1.0 - restitution ** 2) * np.sqrt(f * np.maximum(f - f_far, 0.0)) \
            / (np.abs(f_prime) * np.abs(np.asarray(dz_dx, dtype=float)))


def first_integral_slope(closure, z_minus_one, z_far_minus_one: float):
    """|dz/dx| = (2 int_{z_L}^{z} A B dz)^(1/2) / A(z) [1/length], by quadrature (no ODE solver).

    The integral is done in t = (z - z_L)^(1/2) (A B is finite at close packing for every closure).
    """
    eps = np.atleast_1d(np.asarray(z_minus_one, dtype=float))

    def integrand(tv):
        a, b = closure.flux_coefficients(np.array([z_far_minus_one + tv * tv]))
        return 2.0 * tv * a[0] * b[0]

    out = np.empty_like(eps)
    for i, e in enumerate(eps):
        top = math.sqrt(max(e - z_far_minus_one, 0.0))
        integral = quad(integrand, 0.0, top, epsabs=0.0, epsrel=1e-12, limit=400)[0]
        out[i] = math.sqrt(2.0 * integral) / closure.flux_coefficients(np.array([e]))[0][0]
    return out


@dataclass
class TheoryCurve:
    """c_loc of a solved long box against the local density (:func:`theory_c_loc`).

    density_ratio, c_loc : arrays (K,); solution : the HydroSolution; closure : its name
    """

    density_ratio: np.ndarray
    c_loc: np.ndarray
    closure: str
    restitution: float
    solution: hydro.HydroSolution = field(repr=False)


def theory_c_loc(closure: str, restitution: float, density_ratios, *, gamma: float = GAMMA_PAPER,
                 alpha: float = ALPHA_PAPER, eos: str = "pressgen", contact: str = "luding",
                 length: float | None = None, fill: float = 0.6, width: float = 20.0,
                 grid: int = 4001) -> TheoryCurve:
    """c_loc(rho/rho_c) of a closure's solved profile, pointwise from z and the solution's A z'.

    The box: L = 12 xi_paper(r) by default (xi_paper = 1.06 d (1 - r^2)^(-1/2)), W = 20, N =
    ``fill`` rho_c W L, long enough that the local densities asked for lie where T >> T_L for
    the paper's closure; c_loc at each density is interpolated on a grid of ``grid`` points.

    Parameters
    ----------
    closure : "paper", "enskog" or "garzo-dufty"
    restitution : float, r in (0, 1)
    density_ratios : array_like, rho/rho_c inside the solved profile's range
    gamma, alpha, eos : the paper closure's constants and EOS
    contact : the kinetic closures' contact value, default "luding": with Henderson's chi the
        temperature stays finite at close packing, so no long box exists (the solver says so) and
        c_loc near the far wall depends on the box through T_L; Luding's diverges there, as the
        hard-disk pressure does.  A Luding solve takes ~30 s, Henderson's ~1 s.
    """
    if not 0.0 < restitution < 1.0:
        raise DecayError(f"restitution: must be in (0, 1), got {restitution!r}")
    if length is None:
        length = 12.0 * 1.06 / math.sqrt(1.0 - restitution ** 2)
    n_particles = fill * hydro.close_packing_density() * width * length
    # an artificial box for a curve c_loc(rho/rho_c): the paper's domain keeps the report's curves as they were
    sol = hydro.solve(n_particles, width, length, restitution, gamma, alpha, closure=closure, eos=eos,
                      contact=contact, grid=grid, domain="box")
    eps, flux = sol.sol(sol.x)
    a = sol.closure.flux_coefficients(eps)[0]
    c = closure_decay_constant(sol.closure, restitution, eps, flux / a, sol.z_far_wall - 1.0)
    density = 1.0 / (1.0 + eps)
    keep = np.isfinite(c) & (sol.x < length - 1e-9)
    asked = np.atleast_1d(np.asarray(density_ratios, dtype=float))
    lo, hi = density[keep].min(), density[keep].max()
    if np.any(asked < lo) or np.any(asked > hi):
        raise DecayError(f"density_ratios: must lie in the solved profile's range [{lo:.4g}, {hi:.4g}] "
                         f"(closure {closure!r}, r = {restitution:g}, L = {length:.4g}, fill = {fill:g})")
    order = np.argsort(density[keep])
    return TheoryCurve(asked, np.interp(asked, density[keep][order], c[keep][order]), closure,
                       float(restitution), sol)
