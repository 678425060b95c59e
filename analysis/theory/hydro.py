"""The paper's hydrodynamic density equation (eq. zgen + bcnorm), its limits, and closures.

:func:`solve` integrates (A z')' = B with dz/dx = 0 at x = L and the normalisation to N, in
s = ln(z - 1) (or linearly for closures finite at close packing); :func:`solve_quadrature`
is an independent first-integral method.  Closures "paper" (default), "enskog" and
"garzo-dufty"; d = 1, T in units of the heated wall's.  ``domain="centres"`` (default) spreads the N
disk centres over [d/2, L - d/2], where centres live; ``domain="box"`` over the paper's [0, L].  The
equation, the domains and the numerical method: docs/hydro.md ("The density equation and its solver").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.integrate import cumulative_simpson, solve_ivp
from scipy.optimize import brentq

from granlmp.analysis.theory.closures import PAPER_EOS, Closure, HydroError, PaperClosure, five_point_derivative
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER, close_packing_density
from granlmp.analysis.theory.enskog import EnskogClosure
from granlmp.analysis.theory.garzo_dufty import GarzoDuftyClosure

CLOSURES = ("paper", "enskog", "garzo-dufty")
#: where the N disks are spread: "centres", [d/2, L - d/2] (the measured profiles' density is that of
#: centres; the default), or "box", the paper's [0, L] (to reproduce the paper's numbers as it computed them)
DOMAINS = ("centres", "box")


def domain_bounds(length: float, diameter: float = 1.0, domain: str = "centres") -> tuple[float, float]:
    """(x_lo, x_hi) [length] of the solution: (d/2, L - d/2) for "centres", (0, L) for "box"."""
    if domain == "centres":
        return 0.5 * diameter, length - 0.5 * diameter
    if domain == "box":
        return 0.0, float(length)
    raise HydroError(f"domain: must be one of {', '.join(DOMAINS)}, got {domain!r}")


def dense_decay_length(restitution, gamma=GAMMA_PAPER, diameter: float = 1.0):
    """xi = d sqrt(gamma / (2 (1 - r^2))) [length], the dense-limit decay length.

    inf at r = 1.
    """
    one_minus = 1.0 - np.asarray(restitution, dtype=float) ** 2
    with np.errstate(divide="ignore"):
        return diameter * np.sqrt(gamma / (2.0 * one_minus))


def dilute_decay_length(restitution, gamma=GAMMA_PAPER, alpha=ALPHA_PAPER, diameter: float = 1.0):
    """eta = alpha d sqrt(3 gamma / (64 (1 - r^2))) [length], the dilute-limit decay length."""
    one_minus = 1.0 - np.asarray(restitution, dtype=float) ** 2
    with np.errstate(divide="ignore"):
        return alpha * diameter * np.sqrt(3.0 * gamma / (64.0 * one_minus))


def dense_profile(x, length: float, decay_length: float, temperature_far_wall: float = 1.0):
    """Dense-limit temperature T(x) = T(L) cosh^2((L - x) / (2 xi)) [energy].

    The paper's solution of d^2/dx^2 sqrt(T) = sqrt(T) / (4 xi^2) with dT/dx = 0 at
    x = L (the dense limit z - 1 << 1 of eq. zgen, where T is proportional to z - 1).

    Parameters
    ----------
    x : array_like [length]
    length : float [length]
    decay_length : float, xi [length]
    temperature_far_wall : float, T(L) [energy]
    """
    u = (length - np.asarray(x, dtype=float)) / (2.0 * decay_length)
    return temperature_far_wall * np.cosh(u) ** 2


def dense_z_profile(x, length: float, decay_length: float, z_far_wall: float):
    """Dense-limit z(x) = 1 + (z_L - 1) cosh^2((L - x)/(2 xi)) (z - 1 is proportional to T there)."""
    return 1.0 + (z_far_wall - 1.0) * dense_profile(x, length, decay_length, 1.0)


def dilute_linear_profile(x, z_heated_wall: float, decay_length: float):
    """Dilute limit near the heated wall, x << L and z >> z_L: z(x) = z0 - x / eta."""
    return z_heated_wall - np.asarray(x, dtype=float) / decay_length


def _dilute_primitive(z, z_far_wall):
    """S(z) = sqrt(z) sqrt(z - z_L) + z_L ln(sqrt(z) + sqrt(z - z_L)); dS/dz = sqrt(z/(z - z_L))."""
    z = np.asarray(z, dtype=float)
    root = np.sqrt(np.maximum(z - z_far_wall, 0.0))
    return np.sqrt(z) * root + z_far_wall * np.log(np.sqrt(z) + root)


def dilute_implicit_x(z, z_heated_wall: float, z_far_wall: float, decay_length: float):
    """The paper's implicit dilute solution: x/eta = -[sqrt(z) sqrt(z - z_L) + z_L ln(sqrt z + sqrt(z - z_L))]_{z0}^{z}.

    Exact solution of dz/dx = -(1/eta) sqrt((z - z_L)/z) (eq. lddzdx, the
    first integral of the dilute limit d^2 z^(3/2)/dx^2 = 16 (1 - r^2)/(gamma alpha^2 d^2) z^(-1/2)).

    Returns x(z) [length] for z_L <= z <= z0.
    """
    return decay_length * (_dilute_primitive(z_heated_wall, z_far_wall) - _dilute_primitive(z, z_far_wall))


def dilute_profile(x, length: float, decay_length: float, z_far_wall: float):
    """z(x) of the dilute limit with z(L) = z_L, from the implicit formula.

    z0 = z(0) follows from x(z_L) = L; z(x) is found by inverting the
    monotonic x(z) with a bracketing root find.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    s_far = _dilute_primitive(z_far_wall, z_far_wall)
    target0 = s_far + length / decay_length
    # S grows like z for large z: bracket z0 by doubling
    hi = max(2.0 * z_far_wall, z_far_wall + length / decay_length + 1.0)
    while _dilute_primitive(hi, z_far_wall) < target0:
        hi *= 2.0
    z0 = brentq(lambda z: _dilute_primitive(z, z_far_wall) - target0, z_far_wall, hi, xtol=1e-14, rtol=1e-15)
    out = np.empty_like(x)
    for i, xi_ in enumerate(x):
        target = target0 - xi_ / decay_length
        if target <= s_far:
            out[i] = z_far_wall
            continue
        out[i] = brentq(lambda z: _dilute_primitive(z, z_far_wall) - target, z_far_wall, z0 * (1 + 1e-12) + 1e-12,
                        xtol=1e-14, rtol=1e-15)
    return out


def make_closure(closure: str, restitution: float, gamma: float, alpha: float, diameter: float = 1.0,
                 eos: str = "pressgen", contact: str = "henderson", conductivity: str = "enskog") -> Closure:
    """The closure object for ``solve`` (one of :data:`CLOSURES`); ``conductivity`` "measured" (the exact
    engine's Fourier-law table, granlmp.analysis.theory.transport_measured) is Enskog's closure's only."""
    if conductivity != "enskog" and closure != "enskog":
        raise HydroError(f"conductivity: {conductivity!r} is taken by closure enskog only; closure {closure!r} "
                         "has its own (allowed: enskog)")
    if closure == "paper":
        if eos not in PAPER_EOS:
            raise HydroError(f"eos: must be one of {sorted(PAPER_EOS)}, got {eos!r}")
        return PaperClosure(restitution, gamma, alpha, diameter, eos)
    if closure == "enskog":
        return EnskogClosure(restitution, diameter=diameter, contact=contact, conductivity=conductivity)
    if closure == "garzo-dufty":
        return GarzoDuftyClosure(restitution, diameter=diameter, contact=contact)
    raise HydroError(f"closure: must be one of {list(CLOSURES)}, got {closure!r}")


# ----------------------------------------------------------------------------- solver
@dataclass
class HydroSolution:
    """Result of :func:`solve`.

    Attributes
    ----------
    success : bool
    status : int
        0 converged; 1 the root find on z(L) stopped before the normalisation reached 1e-9.
    message : str
    x : ndarray (K,) [length], the lab position, x = 0 at the heated wall, on the solution's domain
        [x_lo, x_hi] (``parameters["x_lo"], parameters["x_hi"]``): [d/2, L - d/2] on the centres' domain,
        where the solution is the density of disk centres; [0, L] on the paper's box
    z : ndarray (K,), rho_c / rho
    z_minus_one : ndarray (K,), z - 1 without cancellation (dense profiles)
    density_ratio : ndarray (K,), rho / rho_c = 1 / z
    z_heated_wall, z_far_wall : float, z(x_lo) and z(x_hi) (z(0) and z(L) on the box)
    residual : ndarray (K,)
        Relative residual of eq. zgen in conservative form, |(A z')' - B| / (|(A z')'| + |B|),
        (A z')' from the dense interpolant by central differences; 0 where both vanish.  A diagnostic
        of the interpolant, not of the solution where A has a kink: with the measured EOS (a C1 spline,
        joined to Henderson's at area fraction 0.40) the interpolant's flux A(z) z' is off near the
        knot within the step that spans it, and the residual there reaches ~5e-3 while z agrees with
        :func:`solve_quadrature` (no ODE solver) to ~2e-6 (tests/test_eos.py).
    max_residual : float
    normalisation_error : float, rho_c W int_{x_lo}^{x_hi} dx/z / N - 1
    parameters : dict (the inputs, ``domain``, ``x_lo``, ``x_hi``, ``rho_close``)
    sol : callable, sol(x) -> (z - 1, A dz/dx) from the dense output (x outside the domain: the
        value at its nearest end), or None when uniform
    closure : Closure

    Every function of x below takes lab positions; outside [x_lo, x_hi] it gives the value at the
    nearest end, except :meth:`bin_density_ratio`, for which no centre is there.
    """

    success: bool
    status: int
    message: str
    x: np.ndarray
    z: np.ndarray
    z_minus_one: np.ndarray
    density_ratio: np.ndarray
    z_heated_wall: float
    z_far_wall: float
    residual: np.ndarray
    max_residual: float
    normalisation_error: float
    parameters: dict
    sol: Callable | None = field(repr=False, default=None)
    closure: Closure | None = field(repr=False, default=None)

    def z_minus_one_of(self, x):
        """z(x) - 1 at any x in [x_lo, x_hi]."""
        x = np.asarray(x, dtype=float)
        if self.sol is None:
            return np.full(x.shape, self.z_far_wall - 1.0)
        return self.sol(x)[0]

    def z_of(self, x):
        """z(x) = rho_c / rho(x) at any x in [x_lo, x_hi]."""
        return 1.0 + self.z_minus_one_of(x)

    def density_ratio_of(self, x):
        """rho(x)/rho_c at any x in [x_lo, x_hi]."""
        return 1.0 / self.z_of(x)

    def bin_density_ratio(self, edges, per: str = "bin"):
        """Bin averages of rho/rho_c over bins with the given edges [length], shape (len(edges) - 1,).

        ``per="bin"`` (default): (1/dx) int_{bin and [x_lo, x_hi]} rho/rho_c dx, per unit of the bin's
        full extent, no density outside the domain: the normalisation of the measured ``density_ratio``
        (centres counted over the bin's whole area).  ``per="reachable"``: per unit of the part of the
        bin inside the domain (nan for a bin wholly outside), the measured density divided by its
        ``reachable_fraction``.  On the box every bin inside [0, L] gives the same either way.
        """
        if per not in ("bin", "reachable"):
            raise HydroError(f"per: must be 'bin' or 'reachable', got {per!r}")
        edges = np.asarray(edges, dtype=float)
        nodes, weights = np.polynomial.legendre.leggauss(12)
        x_lo, x_hi = self.parameters["x_lo"], self.parameters["x_hi"]
        lo, hi = np.clip(edges[:-1], x_lo, x_hi)[:, None], np.clip(edges[1:], x_lo, x_hi)[:, None]
        xs = 0.5 * (hi - lo) * nodes[None, :] + 0.5 * (hi + lo)
        inside = (self.density_ratio_of(xs.ravel()).reshape(xs.shape) * weights[None, :]).sum(axis=1) / 2.0
        if per == "reachable":
            return np.where(hi[:, 0] > lo[:, 0], inside, np.nan)
        return inside * ((hi - lo)[:, 0] / np.diff(edges))  # exactly 1 for a bin inside the domain

    def pressure_from_temperature(self, x_reference: float, temperature: float) -> float:
        """P [energy/length^2] such that T(x_reference) = temperature, from the closure's EOS."""
        f = self.closure.temperature_factor(self.z_minus_one_of(np.array([x_reference])))[0]
        return self.parameters["rho_close"] * temperature / f

    def temperature(self, x=None, *, pressure: float | None = None,
                    reference: tuple[float, float] | None = None):
        """T(x) [energy] from the EOS, T = (P / rho_c) f(z) (pressgen: f = z (z - 1)/(z + 1)).

        Give either the pressure P or one measured temperature ``reference = (x0, T0)``.
        """
        if (pressure is None) == (reference is None):
            raise HydroError("temperature: give exactly one of pressure=P or reference=(x, T)")
        if pressure is None:
            pressure = self.pressure_from_temperature(*reference)
        if not pressure > 0:
            raise HydroError(f"pressure: must be > 0, got {pressure!r}")
        x = self.x if x is None else np.asarray(x, dtype=float)
        return pressure / self.parameters["rho_close"] * self.closure.temperature_factor(self.z_minus_one_of(x))


def _check_inputs(n_particles, width, length, restitution, gamma, alpha, diameter, grid, domain):
    def need(cond, name, value, allowed):
        if not cond:
            raise HydroError(f"{name}: must be {allowed}, got {value!r}")

    for name, value in (("n_particles", n_particles), ("width", width), ("length", length),
                        ("gamma", gamma), ("alpha", alpha), ("diameter", diameter)):
        need(isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value) and value > 0,
             name, value, "a finite number > 0")
    need(isinstance(restitution, (int, float, np.integer, np.floating)) and 0.0 <= restitution <= 1.0,
         "restitution", restitution, "in [0, 1]")
    need(isinstance(grid, (int, np.integer)) and grid >= 2, "grid", grid, "an integer >= 2")
    x_lo, x_hi = domain_bounds(length, diameter, domain)
    if domain == "centres" and not x_hi > x_lo:
        raise HydroError(f"length: must be > d = {diameter:g} on the centres' domain [d/2, L - d/2], "
                         f"got {length!r}")
    capacity = close_packing_density(diameter) * width * (x_hi - x_lo)
    what = "rho_c W L" if domain == "box" else "rho_c W (L - d), the centres' domain"
    if not n_particles < capacity:
        raise HydroError(f"n_particles: must be below close packing of the box, {what} = {capacity:.6g} "
                         f"(W = {width:g}, L = {length:g}), got {n_particles!r}: no solution exists")
    return x_lo, x_hi


#: numpy's float warnings off in an integration: a DOP853 trial step overshooting to z ~ 1e300 overflows in
#: the closure, its error estimate is not finite, and scipy retries it 5x shorter; accepted steps are finite
#: (else the integration fails: HydroError), so the warnings told a user nothing; the floats are the same.
QUIET_TRIAL_STEPS = {"over": "ignore", "invalid": "ignore", "divide": "ignore"}


def _shoot(closure: Closure, length: float, start: float, dense: bool = False, rtol: float = 1e-11):
    """Integrate from x = L to x = 0 with m' = -1/z (m(L) = 0); returns the OdeResult.

    Log state (s, p, m) from (start = ln(z_L - 1), 0, 0), or linear state
    (z - 1, A z', m) from (start = z_L - 1, 0, 0); see :attr:`Closure.log_variables`.
    """
    if closure.log_variables:
        def rhs(_x, y):
            eps = math.exp(min(y[0], 700.0))
            rate, hprime = closure.log_coefficients(np.array([eps]))
            return [y[1], rate[0] - hprime[0] * y[1] * y[1], -1.0 / (1.0 + eps)]

        atol = [1e-12, 1e-13, 1e-12 * length]
    else:
        def rhs(_x, y):
            eps = max(y[0], 1e-300)
            big_a, big_b = closure.flux_coefficients(np.array([eps]))
            return [y[1] / big_a[0], big_b[0], -1.0 / (1.0 + eps)]

        atol = [1e-13 * max(start, 1e-3), 1e-14, 1e-12 * length]
    with np.errstate(**QUIET_TRIAL_STEPS):
        return solve_ivp(rhs, (length, 0.0), [start, 0.0, 0.0], method="DOP853", rtol=rtol,
                         atol=atol, dense_output=dense)


def _accessor(closure: Closure, sol, x_lo: float = 0.0, x_hi: float | None = None):
    """Lab x -> (z - 1, A dz/dx) from the dense output of :func:`_shoot` (integrated in x - x_lo over
    [0, x_hi - x_lo]; x clipped to [x_lo, x_hi] when x_hi is given)."""
    def state(x):
        x = np.asarray(x, dtype=float)
        y = sol(x if x_hi is None else np.clip(x, x_lo, x_hi) - x_lo)
        if closure.log_variables:
            eps = np.exp(y[0])
            return eps, closure.flux_coefficients(eps)[0] * eps * y[1]
        return y[0], y[1]

    return state


def _bracket_low(mismatch, s_hi, f_hi, s_guess=None, floor=-745.0):
    """A bracket [s_lo, s_hi] of the root of the decreasing ``mismatch``, f(s_lo) > 0 >= f(s_hi).

    Starts from ``s_guess`` when given (steps grow geometrically from 0.05),
    else steps down from ``s_hi`` (steps from 1).  Returns ((s_lo, s_hi), (f_lo, f_hi)).
    """
    if s_guess is not None and floor < s_guess < s_hi:
        f_g = mismatch(s_guess)
        step = 0.05
        if f_g > 0:  # root above the guess
            lo, f_lo, hi = s_guess, f_g, s_guess
            while True:
                hi = min(hi + step, s_hi)
                f_new = mismatch(hi) if hi < s_hi else f_hi
                if f_new <= 0:
                    return (lo, hi), (f_lo, f_new)
                lo, f_lo = hi, f_new
                step *= 2.0
        s_hi, f_hi = s_guess, f_g
    else:
        step = 1.0
    lo = s_hi
    while True:
        lo = max(lo - step, floor)
        f_lo = mismatch(lo)
        if f_lo > 0 or lo <= floor:
            return (lo, s_hi), (f_lo, f_hi)
        s_hi, f_hi = lo, f_lo
        step *= 2.0


def solve(n_particles: float, width: float, length: float, restitution: float,
          gamma: float = GAMMA_PAPER, alpha: float = ALPHA_PAPER, *, diameter: float = 1.0,
          closure: str = "paper", eos: str = "pressgen", contact: str = "henderson",
          grid: int = 201, s_guess: float | None = None, rtol: float | None = None,
          domain: str = "centres", conductivity: str = "enskog") -> HydroSolution:
    """Solve eq. zgen with dz/dx = 0 at x = x_hi and W int_{x_lo}^{x_hi} rho_c/z dx = N (eq. bcnorm).

    [x_lo, x_hi] is ``domain``'s: [d/2, L - d/2] ("centres", default: the density of disk centres,
    which is what a measured profile bins) or [0, L] ("box", the paper's).  The equation is autonomous,
    so the centres' solution is the box solution of length L - d shifted by d/2.

    Parameters
    ----------
    n_particles : float, N
    width, length : float, W and L [length]
    restitution : float, r in [0, 1]
    gamma, alpha : float, the paper's constants (> 0); ignored by ``closure="enskog"``
    diameter : float, d [length]
    closure : "paper" (eq. zgen with ``eos``), "enskog" (:mod:`granlmp.analysis.theory.enskog`) or
        "garzo-dufty" (:mod:`granlmp.analysis.theory.garzo_dufty`)
    eos : name in ``granlmp.analysis.theory.eos.EOS_BY_NAME`` for the paper closure (default eq. pressgen)
    contact : pair correlation at contact for the kinetic closures ("henderson", "luding" or "measured")
    conductivity : "enskog" (default) or "measured" (the exact engine's Fourier-law conductivity,
        :mod:`granlmp.analysis.theory.transport_measured`; Enskog's closure only)
    grid : int, points of the returned grid on [x_lo, x_hi]
    s_guess : float, optional, a guess of ln(z(L) - 1) (speeds up fits)
    rtol : float, optional, relative tolerance of the integration; default 1e-11 for eq. zgen
        (closed-form coefficients), 1e-9 for closures with finite-difference derivatives
        (their rounding noise, ~1e-10, must stay below the tolerance), 1e-10 with the measured EOS
    domain : "centres" (default) or "box", see above

    Returns
    -------
    HydroSolution

    Raises
    ------
    HydroError
        Bad parameters, or N at or above close packing of the box (no solution).

    Examples
    --------
    >>> sol = solve(1000, 20.0, 60.0, 0.99)
    >>> abs(sol.normalisation_error) < 1e-9
    True
    """
    x_lo, x_hi = _check_inputs(n_particles, width, length, restitution, gamma, alpha, diameter, grid, domain)
    span = x_hi - x_lo
    rho_c = close_packing_density(diameter)
    cl = make_closure(closure, float(restitution), float(gamma), float(alpha), float(diameter), eos, contact,
                      conductivity)
    if rtol is None:
        rtol = 1e-11 if (closure == "paper" and eos == "pressgen") else 1e-9
        if "measured" in ((eos,) if closure == "paper" else (contact, conductivity)):
            rtol = 1e-10  # the measured EOS is a C1 spline: its second derivative jumps at the knots
    params = dict(n_particles=float(n_particles), width=float(width), length=float(length),
                  restitution=float(restitution), gamma=float(gamma), alpha=float(alpha),
                  diameter=float(diameter), closure=closure, eos=eos if closure == "paper" else None,
                  contact=contact if closure != "paper" else None, rho_close=rho_c, domain=domain,
                  conductivity=conductivity if closure == "enskog" else None,
                  x_lo=float(x_lo), x_hi=float(x_hi))
    x = np.linspace(x_lo, x_hi, grid)
    capacity = rho_c * width * span
    z_mean_minus_one = capacity / n_particles - 1.0  # z of the uniform state, minus 1, exact
    if not cl.dissipative:
        eps = np.full(grid, z_mean_minus_one)
        return HydroSolution(True, 0, "no dissipation (r = 1): uniform density", x, 1.0 + eps, eps,
                             1.0 / (1.0 + eps), 1.0 + z_mean_minus_one, 1.0 + z_mean_minus_one,
                             np.zeros(grid), 0.0, 0.0, params, None, cl)

    def mismatch(start):
        res = _shoot(cl, span, start, rtol=rtol)
        if not res.success:
            raise HydroError(f"integration failed from z(L) - 1 = {math.exp(start) if cl.log_variables else start:.6g}: "
                             f"{res.message}")
        return rho_c * width * res.y[2, -1] / n_particles - 1.0

    too_dense = (f"n_particles: N = {n_particles!r} is too close to close packing of the box "
                 f"({'rho_c W L' if domain == 'box' else 'rho_c W (L - d)'} = {capacity:.6g}) for closure {closure!r}{'' if closure != 'paper' else ' with eos ' + eos}: "
                 f"no profile with z(L) - 1 >= {math.exp(cl.min_log_eps):.3g} holds N particles; need a smaller "
                 f"N/capacity (now {n_particles / capacity:.17g})")
    if cl.log_variables:
        s_hi = math.log(z_mean_minus_one)  # z(L) <= mean z: mismatch(s_hi) <= 0
        f_hi = mismatch(s_hi)
        if f_hi > 0:  # only by rounding in a nearly uniform state
            s_hi += 1e-6
            f_hi = mismatch(s_hi)
        (s_lo, s_hi), (f_lo, f_hi) = _bracket_low(mismatch, s_hi, f_hi, s_guess, cl.min_log_eps)
        if f_lo <= 0:
            raise HydroError(too_dense)
        start = s_hi if f_hi == 0.0 else brentq(mismatch, s_lo, s_hi, xtol=1e-13, rtol=4 * np.finfo(float).eps,
                                                 maxiter=200)
    else:
        lo, hi = math.exp(cl.min_log_eps), z_mean_minus_one
        f_hi = mismatch(hi)
        if f_hi > 0:
            hi *= 1 + 1e-9
            f_hi = mismatch(hi)
        if mismatch(lo) <= 0:
            raise HydroError(too_dense)
        start = hi if f_hi == 0.0 else brentq(mismatch, lo, hi, xtol=1e-14 * hi, rtol=4 * np.finfo(float).eps,
                                               maxiter=200)
    res = _shoot(cl, span, start, dense=True, rtol=rtol)
    norm_err = rho_c * width * res.y[2, -1] / n_particles - 1.0
    state = _accessor(cl, res.sol, x_lo, x_hi)
    eps = state(x)[0]
    residual = _residual(cl, state, x, x_lo, x_hi)
    status = 0 if abs(norm_err) < 1e-9 else 1
    message = "converged" if status == 0 else f"normalisation error {norm_err:.3g} above 1e-9"
    s_far = start if cl.log_variables else math.log(start)
    return HydroSolution(status == 0, status, message, x, 1.0 + eps, eps, 1.0 / (1.0 + eps),
                         1.0 + float(eps[0]), 1.0 + float(eps[-1]), residual, float(np.max(residual)),
                         float(norm_err), {**params, "ln_z_far_minus_one": float(s_far)}, state, cl)


def _residual(cl: Closure, state, x, x_lo, x_hi):
    """|(A z')' - B| / (|(A z')'| + |B|) from the dense interpolant (see HydroSolution)."""
    h = 1e-6 * max(x_hi - x_lo, 1.0)

    def flux(xx):
        xx = np.asarray(xx, dtype=float)
        return state(np.clip(xx.ravel(), x_lo, x_hi))[1].reshape(xx.shape)

    xin = np.clip(x, x_lo + 2 * h, x_hi - 2 * h)
    dflux = five_point_derivative(flux, xin, h)
    _, big_b = cl.flux_coefficients(state(xin)[0])
    scale = np.abs(dflux) + np.abs(big_b)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(scale > 0, np.abs(dflux - big_b) / np.where(scale > 0, scale, 1.0), 0.0)
    return out


# ----------------------------------------------------------------------------- second method
@dataclass
class QuadratureProfile:
    """z(x) from :func:`solve_quadrature`: points (x, z) with x decreasing from L to 0."""

    x: np.ndarray
    z_minus_one: np.ndarray
    z_far_wall: float
    normalisation_error: float

    @property
    def z(self):
        return 1.0 + self.z_minus_one


def _quadrature_profile(cl: Closure, length: float, eps_far: float, points: int = 4001):
    """x(z) and int dx/z from the first integral, for a given z(L) - 1 = eps_far.

    With z = z_L + t^2:  G(t) = int_0^t 2 t' A B dt' = (A z')^2 / 2, and
    L - x(t) = int_0^t 2 t' A / sqrt(2 G) dt' (regular: G ~ A B t^2 at t -> 0).
    Simpson quadrature on a grid in t, extended until x reaches 0.
    """
    t_max = math.sqrt(max(eps_far, 1e-3))
    for _ in range(60):
        t = t_max * np.linspace(0.0, 1.0, points) ** 2  # fine near t = 0
        eps = eps_far + t * t
        big_a, big_b = cl.flux_coefficients(eps)
        g = np.concatenate([[0.0], cumulative_simpson(2 * t * big_a * big_b, x=t)])
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(t > 0, 2 * t * big_a / np.sqrt(2 * np.maximum(g, 1e-300)), 0.0)
        ratio[0] = 2 * big_a[0] / math.sqrt(2 * big_a[0] * big_b[0])  # limit t -> 0
        dist = np.concatenate([[0.0], cumulative_simpson(ratio, x=t)])
        if dist[-1] >= length:
            break
        t_max *= 2.0
    else:
        raise HydroError("solve_quadrature: could not reach the heated wall")
    x = length - dist
    keep = x >= 0.0
    # add the end point x = 0 by interpolation in t
    j = int(np.argmax(~keep))
    frac = (length - dist[j - 1]) / (dist[j] - dist[j - 1])
    t0 = t[j - 1] + frac * (t[j] - t[j - 1])
    tt = np.concatenate([t[:j], [t0]])
    eps_t = eps_far + tt * tt
    xa = np.concatenate([x[:j], [0.0]])
    big_a, big_b = cl.flux_coefficients(eps_t)
    g = np.concatenate([[0.0], cumulative_simpson(2 * tt * big_a * big_b, x=tt)])
    with np.errstate(invalid="ignore", divide="ignore"):
        integrand = np.where(tt > 0, 2 * tt * big_a / np.sqrt(2 * np.maximum(g, 1e-300)) / (1 + eps_t), 0.0)
    integrand[0] = 2 * big_a[0] / math.sqrt(2 * big_a[0] * big_b[0]) / (1 + eps_t[0])
    mass = float(cumulative_simpson(integrand, x=tt)[-1])
    return xa, eps_t, mass


def solve_quadrature(n_particles: float, width: float, length: float, restitution: float,
                     gamma: float = GAMMA_PAPER, alpha: float = ALPHA_PAPER, *, diameter: float = 1.0,
                     closure: str = "paper", eos: str = "pressgen", contact: str = "henderson",
                     points: int = 4001, domain: str = "centres") -> QuadratureProfile:
    """An independent solution of eq. zgen + bcnorm by quadrature of the first integral.

    On ``domain``'s [x_lo, x_hi] (see :func:`solve`); x of the result in lab positions.
    The equation is autonomous: multiplying (A z')' = B by A z' gives
    (A z')^2 / 2 = int_{z_L}^{z} A B dz (A z' = 0 at x = L), so x(z) is a
    quadrature, and the normalisation fixes z_L (brentq on ln(z_L - 1)).
    No ODE integrator is used.  Meant for moderate profiles (tests); the main
    method is :func:`solve`.
    """
    x_lo, x_hi = _check_inputs(n_particles, width, length, restitution, gamma, alpha, diameter, 2, domain)
    span = x_hi - x_lo
    if restitution == 1.0:
        raise HydroError("restitution: solve_quadrature needs r < 1 (r = 1 is uniform)")
    rho_c = close_packing_density(diameter)
    cl = make_closure(closure, float(restitution), float(gamma), float(alpha), float(diameter), eos, contact)
    z_mean_minus_one = rho_c * width * span / n_particles - 1.0

    def mismatch(s):
        return rho_c * width * _quadrature_profile(cl, span, math.exp(s), points)[2] / n_particles - 1.0

    s_hi = math.log(z_mean_minus_one)
    s_lo = s_hi - 1.0
    while mismatch(s_lo) <= 0:
        s_lo -= 2.0
        if s_lo < -200:
            raise HydroError("solve_quadrature: no bracket for z(L)")
    s = brentq(mismatch, s_lo, s_hi, xtol=1e-12)
    x, eps, mass = _quadrature_profile(cl, span, math.exp(s), points)
    return QuadratureProfile(x + x_lo, eps, 1.0 + math.exp(s), rho_c * width * mass / n_particles - 1.0)


def dense_limit_solution(n_particles: float, width: float, length: float, restitution: float,
                         gamma: float = GAMMA_PAPER, diameter: float = 1.0, domain: str = "centres"):
    """z(x_hi) of the dense-limit profile z = 1 + (z_L - 1) cosh^2((x_hi - x)/2 xi) normalised by eq. bcnorm
    on ``domain``'s [x_lo, x_hi] (see :func:`solve`).

    Returns (z_far_wall, decay_length).
    """
    x_lo, x_hi = _check_inputs(n_particles, width, length, restitution, gamma, 1.0, diameter, 2, domain)
    length = x_hi - x_lo  # the profile is a function of x_hi - x
    xi = float(dense_decay_length(restitution, gamma, diameter))
    rho_c = close_packing_density(diameter)
    nodes, weights = np.polynomial.legendre.leggauss(200)
    xs = 0.5 * length * (nodes + 1.0)

    def mismatch(s):
        z = dense_z_profile(xs, length, xi, 1.0 + math.exp(s))
        return rho_c * width * 0.5 * length * np.sum(weights / z) / n_particles - 1.0

    s_hi = math.log(rho_c * width * length / n_particles - 1.0)
    s_lo = s_hi - 1.0
    while mismatch(s_lo) <= 0:
        s_lo -= 2.0
    return 1.0 + math.exp(brentq(mismatch, s_lo, s_hi, xtol=1e-13)), xi
