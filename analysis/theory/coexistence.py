"""The density equation through the freezing front: a fluid branch, a jump, a solid branch.

:func:`solve_coexistence` shoots (A z')' = B from the far wall on a solid branch (the measured EOS's
solid part with Enskog-form transport) to the solid's coexistence density, jumps at equal beta P and
heat flux to the fluid's freezing density, and continues on a kinetic fluid closure to the heated
wall; :func:`solve_coexistence_quadrature` is the independent first-integral method.  docs/hydro.md
("Coexistence").
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import OdeSolution, cumulative_simpson, solve_ivp
from scipy.interpolate import CubicSpline, PPoly
from scipy.optimize import brentq

from granlmp.analysis.theory import eos_measured, hydro
from granlmp.analysis.theory.closures import Closure, HydroError
from granlmp.analysis.theory.constants import AREA_FRACTION_CLOSE, FREEZING_AREA_FRACTION, close_packing_density
from granlmp.analysis.theory.enskog import CONTACT_VALUES, EnskogClosure

#: fluid closures of the coexistence solve (kinetic, no fitted constant)
FLUID_CLOSURES = ("enskog", "garzo-dufty")
#: solid branches: "measured" (Enskog-form transport, the measured contact value) or "fluid" (the fluid
#: closure continued: no jump; the invariant of tests/test_coexistence.py)
SOLID_BRANCHES = ("measured", "fluid")
#: the project's best no-fitted-constant prediction (``granlmp solve --closure predicted``)
PREDICTED = dict(closure="enskog", contact="measured", solid="measured", domain="centres", conductivity="measured")
#: success of the coexistence solve: |normalisation error| below this.  Not hydro's 1e-9: the measured solid's
#: pressure is nearly flat at 0.70-0.74, so z(x) there is steep and the shot's mass carries ~1e-8 of
#: integration noise (rtol 1e-10), which the root find on z(L) cannot go below
NORMALISATION_TOLERANCE = 1e-7
#: lowest z - 1 of the far wall tried by the root find
MIN_EPS = 1e-8
#: equal pieces of each side of a bin (split at the front) in :meth:`CoexistenceSolution.bin_density_ratio`
BIN_PIECES = 5


class TabulatedClosure(Closure):
    """A closure's ln(A (z-1)), ln B, ln f tabulated on a grid in s = ln(z - 1) (cubic splines).

    The measured contact value costs ~2 ms per ODE step (finite differences of a spline of a spline);
    the table costs one vectorised call.  Outside [s_lo, s_hi] the closure itself is used.
    scipy's CubicSpline over a hand-written table: well kept, with exact derivatives (h' = d ln(A eps)/ds).
    """

    log_variables = True

    def __init__(self, base: Closure, s_lo: float, s_hi: float, step: float = 1e-3, breaks=()):
        self.base, self.name, self.dissipative = base, f"tabulated {base.name}", base.dissipative
        self.min_log_eps = base.min_log_eps
        self.s_lo, self.s_hi = float(s_lo), float(s_hi)
        # one spline per piece between the kinks of the closure (the measured EOS's knots, where A is only C0):
        # a spline across a kink rings, and the integrator then crawls
        cuts = np.unique(np.concatenate([[self.s_lo, self.s_hi],
                                         [b for b in breaks if self.s_lo + 4 * step < b < self.s_hi - 4 * step]]))
        xs, cs = [], []
        for a, b in zip(cuts[:-1], cuts[1:]):
            s = np.linspace(a, b, max(int(math.ceil((b - a) / step)) + 1, 5))
            eps = np.exp(s)
            big_a, big_b = base.flux_coefficients(eps)
            if not (np.all(big_a > 0) and np.all(big_b > 0)):
                raise HydroError(f"closure: {base.name} has A or B <= 0 between z - 1 = {eps[0]:.3g} and {eps[-1]:.3g}")
            piece = CubicSpline(s, np.stack([np.log(big_a * eps), np.log(big_b),
                                             np.log(base.temperature_factor(eps))], axis=-1))
            xs.append(s[:-1])
            cs.append(piece.c)
        self._spline = PPoly(np.concatenate(cs, axis=1), np.concatenate([*xs, [cuts[-1]]]))
        #: s = ln(z - 1) of the kinks inside the table, where the integration restarts
        self.cuts = tuple(float(c) for c in cuts[1:-1])
        self._dspline = self._spline.derivative()
        # per-interval coefficients for the scalar path of the ODE's right-hand side
        self._knots = self._spline.x[:-1].tolist()
        self._coef = [tuple(map(float, row)) for row in np.moveaxis(self._spline.c[:, :, :2], 0, 1).reshape(-1, 8)]

    def scalar_log_coefficients(self, s: float) -> tuple[float, float]:
        """(R, h') at one s = ln(z - 1), without array overhead (the ODE's right-hand side)."""
        if not self.s_lo <= s <= self.s_hi:
            rate, hprime = self.base.log_coefficients(np.array([math.exp(min(max(s, -700.0), 700.0))]))
            return float(rate[0]), float(hprime[0])
        i = max(bisect.bisect_right(self._knots, s) - 1, 0)
        a3, b3, a2, b2, a1, b1, a0, b0 = self._coef[i]  # (ln(A eps), ln B) coefficients of dx^3 .. dx^0
        dx = s - self._knots[i]
        log_a = ((a3 * dx + a2) * dx + a1) * dx + a0
        log_b = ((b3 * dx + b2) * dx + b1) * dx + b0
        return math.exp(log_b - log_a), (3.0 * a3 * dx + 2.0 * a2) * dx + a1

    def _split(self, eps):
        eps = np.asarray(eps, dtype=float)
        s = np.log(np.maximum(eps, 1e-300))
        return eps, s, (s >= self.s_lo) & (s <= self.s_hi)

    def flux_coefficients(self, eps):
        eps, s, inside = self._split(eps)
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            v = self._spline(np.clip(s, self.s_lo, self.s_hi))
        big_a, big_b = np.exp(v[..., 0]) / eps, np.exp(v[..., 1])
        if not inside.all():
            a0, b0 = self.base.flux_coefficients(np.where(inside, 1.0, eps))
            big_a, big_b = np.where(inside, big_a, a0), np.where(inside, big_b, b0)
        return big_a, big_b

    def log_coefficients(self, eps):
        eps, s, inside = self._split(eps)
        sc = np.clip(s, self.s_lo, self.s_hi)
        v, dv = self._spline(sc), self._dspline(sc)
        rate, hprime = np.exp(v[..., 1] - v[..., 0]), dv[..., 0]
        if not inside.all():
            r0, h0 = self.base.log_coefficients(np.where(inside, 1.0, eps))
            rate, hprime = np.where(inside, rate, r0), np.where(inside, hprime, h0)
        return rate, hprime

    def temperature_factor(self, eps):
        eps, s, inside = self._split(eps)
        f = np.exp(self._spline(np.clip(s, self.s_lo, self.s_hi))[..., 2])
        if not inside.all():
            f = np.where(inside, f, self.base.temperature_factor(np.where(inside, 1.0, eps)))
        return f


class PhaseClosure(Closure):
    """The solid closure for z - 1 <= eps_solid, the fluid one for z - 1 >= eps_fluid; in the gap (no
    point of a profile is there) T is the coexistence value and A, B are nan."""

    def __init__(self, fluid: Closure, solid: Closure, eps_fluid: float, eps_solid: float, f_coex: float):
        self.fluid, self.solid, self.eps_fluid, self.eps_solid, self.f_coex = fluid, solid, eps_fluid, eps_solid, f_coex
        self.name, self.dissipative = f"{fluid.name} | {solid.name}", fluid.dissipative

    def _pick(self, eps, fluid_value, solid_value, gap_value):
        return np.where(eps >= self.eps_fluid, fluid_value, np.where(eps <= self.eps_solid, solid_value, gap_value))

    def temperature_factor(self, eps):
        eps = np.asarray(eps, dtype=float)
        return self._pick(eps, self.fluid.temperature_factor(np.maximum(eps, self.eps_fluid)),
                          self.solid.temperature_factor(np.minimum(eps, self.eps_solid)), self.f_coex)

    def flux_coefficients(self, eps):
        eps = np.asarray(eps, dtype=float)
        af, bf = self.fluid.flux_coefficients(np.maximum(eps, self.eps_fluid))
        as_, bs = self.solid.flux_coefficients(np.minimum(eps, self.eps_solid))
        return self._pick(eps, af, as_, np.nan), self._pick(eps, bf, bs, np.nan)


@dataclass
class CoexistenceSolution(hydro.HydroSolution):
    """:class:`hydro.HydroSolution` of :func:`solve_coexistence`, plus the front.

    front : float [length], lab x of the freezing front (nan if none: all fluid, or all solid)
    phi_fluid, phi_solid : float, area fractions on the two sides of the front (phi_f and the solid's)
    beta_p_coexistence : float [1/d^2], beta P at the front, rho_c / f_fluid(z_f)
    phases : "fluid", "coexistence" or "solid"
    """

    front: float = math.nan
    phi_fluid: float = math.nan
    phi_solid: float = math.nan
    beta_p_coexistence: float = math.nan
    phases: str = "fluid"
    wall_time_s: float = field(default=math.nan, repr=False)

    def _pieces(self, lo, hi):
        """int_lo^hi rho/rho_c dx per interval, as BIN_PIECES equal pieces each with hydro's Gauss rule: the
        solid's z'' jumps at the measured EOS's knots, and one 12-point rule over a 0.5 d bin of it errs by
        ~6e-7 in N (the pieces: ~2e-8)."""
        m = BIN_PIECES
        frac = np.linspace(0.0, 1.0, m + 1)
        sub = lo[:, None] + (hi - lo)[:, None] * frac[None, :]
        pairs = np.stack([sub[:, :-1], sub[:, 1:]], axis=-1).reshape(-1, 2)
        vals = super().bin_density_ratio(pairs.ravel(), "bin")[::2] * (pairs[:, 1] - pairs[:, 0])
        return vals.reshape(-1, m).sum(axis=1)

    def bin_density_ratio(self, edges, per: str = "bin"):
        """As :meth:`hydro.HydroSolution.bin_density_ratio`, with each bin split at the front (the
        density jumps there; a Gauss rule over the step would not be exact) and into pieces."""
        if not math.isfinite(self.front):
            return super().bin_density_ratio(edges, per)
        edges = np.asarray(edges, dtype=float)
        lo, hi = edges[:-1], edges[1:]
        cut = np.clip(self.front, lo, hi)
        with np.errstate(invalid="ignore", divide="ignore"):  # a bin wholly on one side: 0 / 0 pieces, zero
            left, right = np.nan_to_num(self._pieces(lo, cut)), np.nan_to_num(self._pieces(cut, hi))
        total = (left + right) / (hi - lo)
        if per == "bin":
            return total
        if per != "reachable":
            raise HydroError(f"per: must be 'bin' or 'reachable', got {per!r}")
        x_lo, x_hi = self.parameters["x_lo"], self.parameters["x_hi"]
        inside = np.clip(hi, x_lo, x_hi) - np.clip(lo, x_lo, x_hi)
        return np.where(inside > 0, total * (hi - lo) / np.where(inside > 0, inside, 1.0), np.nan)


def _phi_of_eps(eps):
    return AREA_FRACTION_CLOSE / (1.0 + eps)


def _eps_of_phi(phi):
    return AREA_FRACTION_CLOSE / phi - 1.0


def coexistence_point(fluid: Closure, solid: Closure, phi_fluid: float = FREEZING_AREA_FRACTION):
    """(eps_fluid, eps_solid, f_coex): z - 1 on both sides and f = rho_c/(beta P) at the front.

    The fluid branch's beta P at ``phi_fluid`` is the coexistence beta P; the solid's density is where
    the solid branch has the same beta P, searched at phi >= phi_fluid (HydroError if the solid is
    already above it at phi_fluid, or never reaches it).
    """
    eps_f = float(_eps_of_phi(phi_fluid))
    f_coex = float(fluid.temperature_factor(np.array([eps_f]))[0])
    if solid is fluid:
        return eps_f, eps_f, f_coex

    def gap(eps):  # f decreases with density: f_solid - f_coex > 0 at low density
        return float(solid.temperature_factor(np.array([eps]))[0]) / f_coex - 1.0

    g_f = gap(eps_f)
    if abs(g_f) < 1e-12:
        return eps_f, eps_f, f_coex
    if g_f < 0:
        raise HydroError(f"closure: the fluid closure's beta P at the freezing area fraction {phi_fluid:g} "
                         f"({close_packing_density() / f_coex:.4g}) is below the solid branch's there "
                         f"({close_packing_density() / (f_coex * (1 + g_f)):.4g}): no coexistence density")
    lo = MIN_EPS
    if gap(lo) > 0:
        raise HydroError(f"closure: the solid branch never reaches the fluid's coexistence beta P "
                         f"{close_packing_density() / f_coex:.4g}")
    return eps_f, float(brentq(gap, lo, eps_f, xtol=1e-15, rtol=1e-14)), f_coex


def make_branches(restitution: float, closure: str = "enskog", contact: str = "henderson",
                  solid: str = "measured", diameter: float = 1.0, tabulate: bool | None = None,
                  conductivity: str = "enskog"):
    """(fluid, solid) closures; the measured contact value (or conductivity) is tabulated
    (:class:`TabulatedClosure`) unless ``tabulate=False``.  ``conductivity`` is the fluid's: the solid
    keeps Enskog's (no conductivity is measured in a crystal)."""
    if closure not in FLUID_CLOSURES:
        raise HydroError(f"closure: the coexistence solve takes a kinetic fluid closure, one of "
                         f"{', '.join(FLUID_CLOSURES)}; got {closure!r}")
    if contact not in CONTACT_VALUES:
        raise HydroError(f"contact: must be one of {', '.join(CONTACT_VALUES)}, got {contact!r}")
    if solid not in SOLID_BRANCHES:
        raise HydroError(f"solid: must be one of {', '.join(SOLID_BRANCHES)}, got {solid!r}")
    fluid = hydro.make_closure(closure, float(restitution), 1.0, 1.0, float(diameter), "pressgen", contact,
                               conductivity)
    eps_f = float(_eps_of_phi(FREEZING_AREA_FRACTION))
    if tabulate is None:
        tabulate = True
    table = eos_measured.read_table()
    breaks = np.log(AREA_FRACTION_CLOSE / table.area_fraction[table.area_fraction > eos_measured.JOIN_HENDERSON] - 1.0)
    if tabulate and "measured" in (contact, conductivity):
        fluid = TabulatedClosure(fluid, math.log(eps_f) - 0.01, math.log(1e4), breaks=breaks)
    if solid == "fluid":
        return fluid, fluid
    so = EnskogClosure(float(restitution), diameter=float(diameter), contact="measured")
    if tabulate:
        so = TabulatedClosure(so, math.log(MIN_EPS) - 0.01, math.log(eps_f) + 0.01, breaks=breaks)
    return fluid, so


# ----------------------------------------------------------------------------- shooting
def _rhs(cl: Closure):
    if isinstance(cl, TabulatedClosure):
        def rhs(_x, y):
            eps = math.exp(min(y[0], 700.0))
            rate, hprime = cl.scalar_log_coefficients(y[0])
            return [y[1], rate - hprime * y[1] * y[1], -1.0 / (1.0 + eps)]
    elif cl.log_variables:
        def rhs(_x, y):
            eps = math.exp(min(y[0], 700.0))
            rate, hprime = cl.log_coefficients(np.array([eps]))
            return [y[1], rate[0] - hprime[0] * y[1] * y[1], -1.0 / (1.0 + eps)]
    else:
        def rhs(_x, y):
            eps = max(y[0], 1e-300)
            big_a, big_b = cl.flux_coefficients(np.array([eps]))
            return [y[1] / big_a[0], big_b[0], -1.0 / (1.0 + eps)]
    return rhs


def _to_state(cl: Closure, eps: float, flux: float) -> list:
    """(z - 1, A z') -> the closure's ODE state (log: ln eps, d ln eps/dx; linear: eps, A z')."""
    if cl.log_variables:
        return [math.log(eps), flux / (float(cl.flux_coefficients(np.array([eps]))[0][0]) * eps)]
    return [eps, flux]


def _eps_flux(cl: Closure, y) -> tuple[float, float]:
    if cl.log_variables:
        eps = math.exp(y[0])
        return eps, float(cl.flux_coefficients(np.array([eps]))[0][0]) * eps * y[1]
    return float(y[0]), float(y[1])


def _integrate(cl, start, span_from, state, mass, rtol, dense, target=None):
    """Integrate one branch from x - x_lo = span_from to 0 (stopping where z - 1 reaches ``target``).

    A tabulated closure's kinks (:attr:`TabulatedClosure.cuts`) are integrated to and restarted from, so
    the step size does not collapse at each jump of h'.  Returns an OdeResult-like object (``status`` 1 when
    ``target`` was reached, ``t_events``/``y_events`` then, ``sol`` the joined dense output).
    """
    y0 = [*_to_state(cl, *state), mass]
    if cl.log_variables:
        atol = [1e-12, 1e-13, 1e-12 * max(start, 1.0)]
    else:
        atol = [1e-13 * max(state[0], 1e-3), 1e-14, 1e-12 * max(start, 1.0)]
    level = None if target is None else (math.log(target) if cl.log_variables else target)
    cuts = [c for c in getattr(cl, "cuts", ()) if c > y0[0] and (level is None or c < level)]
    rhs = _rhs(cl)
    t0, pieces, nfev = span_from, [], 0
    while True:
        stop = cuts.pop(0) if cuts else level
        events = None
        if stop is not None:
            def reach(_x, y, stop=stop):
                return y[0] - stop
            reach.terminal = True
            events = reach
        with np.errstate(**hydro.QUIET_TRIAL_STEPS):
            res = solve_ivp(rhs, (t0, 0.0), y0, method="DOP853", rtol=rtol, atol=atol, dense_output=dense,
                            events=events)
        nfev += res.nfev
        pieces.append(res)
        if not res.success or res.status != 1 or stop == level:
            break
        t0, y0 = float(res.t_events[0][0]), list(res.y_events[0][0])
        y0[0] = stop
    res.nfev = nfev
    if dense and len(pieces) > 1:
        ts = np.concatenate([pieces[0].sol.ts] + [p.sol.ts[1:] for p in pieces[1:]])
        res.sol = OdeSolution(ts, [i for p in pieces for i in p.sol.interpolants])
    if len(pieces) > 1 and res.status != 1:
        res.status = 0
    return res


def _shoot_coexistence(fluid, solid, span, eps_far, eps_solid, eps_fluid, rtol, dense=False):
    """(mass int dx/z, front position in x - x_lo or nan, solid result, fluid result or None)."""
    res_s = _integrate(solid, span, span, (eps_far, 0.0), 0.0, rtol, dense, target=eps_solid)
    if not res_s.success:
        raise HydroError(f"integration failed on the solid branch from z(L) - 1 = {eps_far:.6g}: {res_s.message}")
    if res_s.status != 1:  # the heated wall reached inside the solid
        return res_s.y[2, -1], math.nan, res_s, None
    xf = float(res_s.t_events[0][0])
    y_front = res_s.y_events[0][0]
    _, flux = _eps_flux(solid, y_front)
    res_f = _integrate(fluid, span, xf, (eps_fluid, flux), float(y_front[2]), rtol, dense)
    if not res_f.success:
        raise HydroError(f"closure: the fluid branch ({fluid.name}) cannot be integrated from the freezing front "
                         f"at x - x_lo = {xf:.6g} to the heated wall: {res_f.message}")
    return res_f.y[2, -1], xf, res_s, res_f


def solve_coexistence(n_particles: float, width: float, length: float, restitution: float, *,
                      closure: str = "enskog", contact: str = "henderson", solid: str = "measured",
                      diameter: float = 1.0, grid: int = 201, domain: str = "centres", rtol: float | None = None,
                      tabulate: bool | None = None, conductivity: str = "enskog") -> CoexistenceSolution:
    """Solve (A z')' = B with a fluid branch (phi <= FREEZING_AREA_FRACTION) and a solid branch.

    Pressure uniform; T (so beta P) and the heat flux A z' continuous at the front; the density jumps
    from phi_f to the solid's phi at the same beta P.  If the fluid solution's far-wall density is at
    most phi_f, the result is :func:`hydro.solve`'s (same arrays), with ``front`` nan.  Otherwise
    z(x_hi) is root-found in the solid on W int rho dx = N.  ``closure``/``contact``: the fluid's
    kinetic closure; ``solid``: "measured" (Enskog's transport with the measured contact value,
    extrapolated: it is not measured in a crystal) or "fluid" (the fluid closure on both sides).
    HydroError (one line) when no fluid + solid profile holds N.
    """
    t0 = time.perf_counter()
    x_lo, x_hi = hydro._check_inputs(n_particles, width, length, restitution, 1.0, 1.0, diameter, grid, domain)
    fl, so = make_branches(restitution, closure, contact, solid, diameter, tabulate, conductivity)
    eps_f, eps_s, f_coex = coexistence_point(fl, so)
    rho_c = close_packing_density(diameter)
    span = x_hi - x_lo
    if rtol is None:
        rtol = 1e-10 if (contact == "measured" or solid == "measured") else 1e-9
    extra = dict(phi_fluid=float(_phi_of_eps(eps_f)), phi_solid=float(_phi_of_eps(eps_s)),
                 beta_p_coexistence=rho_c / f_coex)
    params_extra = dict(solid=solid, phases_model="coexistence", **extra)
    if conductivity != "enskog":
        params_extra["conductivity"] = conductivity

    def fluid_only(message):
        sol = hydro.solve(n_particles, width, length, restitution, diameter=diameter, closure=closure,
                          contact=contact, grid=grid, domain=domain, conductivity=conductivity)
        out = CoexistenceSolution(**{k: getattr(sol, k) for k in hydro.HydroSolution.__dataclass_fields__},
                                  phases="fluid", **extra)
        out.parameters = {**out.parameters, **params_extra}
        out.message = f"{out.message}; {message}"
        out.wall_time_s = time.perf_counter() - t0
        return out

    capacity = rho_c * width * span
    if not restitution < 1.0:
        if n_particles / capacity * AREA_FRACTION_CLOSE <= extra["phi_fluid"]:
            return fluid_only("r = 1: uniform fluid")
        raise HydroError("restitution: r = 1 gives a uniform state; above the freezing density it has no front "
                         "(use phases fluid)")
    res0 = _integrate(fl, span, span, (eps_f, 0.0), 0.0, rtol, False)
    n_fluid_max = rho_c * width * res0.y[2, -1] if res0.success else math.inf
    if n_particles <= n_fluid_max:
        return fluid_only(f"all fluid (at most {n_fluid_max:.6g} disks in a fluid profile)")

    s_solid = math.log(eps_s)

    def mismatch(s):
        if s >= s_solid:  # no solid layer: the fluid profile from z_f (brentq evaluates its bracket's ends)
            return n_fluid_max / n_particles - 1.0
        return rho_c * width * _shoot_coexistence(fl, so, span, math.exp(s), eps_s, eps_f, rtol)[0] / n_particles - 1.0

    s_hi, f_hi = s_solid, n_fluid_max / n_particles - 1.0
    floor = math.log(MIN_EPS)
    s_guess = _quadrature_guess(fl, so, span, eps_s, eps_f, rho_c * width, n_particles)
    (s_lo, s_hi), (f_lo, f_hi) = hydro._bracket_low(mismatch, s_hi, f_hi, s_guess, floor)
    if f_lo <= 0:
        raise HydroError(f"n_particles: N = {n_particles:g} is more than the fluid + solid profile holds in this box "
                         f"(at most {n_particles * (1 + f_lo):.6g} with z(L) - 1 = {MIN_EPS:g}; close packing "
                         f"{capacity:.6g})")
    s_far = brentq(mismatch, s_lo, s_hi, xtol=1e-13, rtol=4 * np.finfo(float).eps, maxiter=200)
    mass, xf, res_s, res_f = _shoot_coexistence(fl, so, span, math.exp(s_far), eps_s, eps_f, rtol, dense=True)
    front = x_lo + xf if math.isfinite(xf) else math.nan
    solid_state = hydro._accessor(so, res_s.sol, x_lo, x_hi)
    fluid_state = hydro._accessor(fl, res_f.sol, x_lo, x_hi) if res_f is not None else None

    def state(x):
        x = np.asarray(x, dtype=float)
        if fluid_state is None:
            return solid_state(x)
        e_s, q_s = solid_state(np.maximum(x, front))
        e_f, q_f = fluid_state(np.minimum(x, front))
        return np.where(x >= front, e_s, e_f), np.where(x >= front, q_s, q_f)

    x = np.linspace(x_lo, x_hi, grid)
    eps = state(x)[0]
    residual = np.zeros(grid)
    in_solid = x >= front if fluid_state is not None else np.ones(grid, bool)
    residual[in_solid] = hydro._residual(so, solid_state, x[in_solid], front if fluid_state else x_lo, x_hi)
    if fluid_state is not None and (~in_solid).any():
        residual[~in_solid] = hydro._residual(fl, fluid_state, x[~in_solid], x_lo, front)
    norm_err = rho_c * width * mass / n_particles - 1.0
    status = 0 if abs(norm_err) < NORMALISATION_TOLERANCE else 1
    phases = "coexistence" if fluid_state is not None else "solid"
    message = ("converged" if status == 0 else f"normalisation error {norm_err:.3g} above {NORMALISATION_TOLERANCE:g}") + \
        (f"; freezing front at x = {front:.6g}" if phases == "coexistence" else "; all solid")
    params = dict(n_particles=float(n_particles), width=float(width), length=float(length),
                  restitution=float(restitution), gamma=None, alpha=None, diameter=float(diameter),
                  closure=closure, eos=None, contact=contact, rho_close=rho_c, domain=domain, x_lo=float(x_lo),
                  x_hi=float(x_hi), ln_z_far_minus_one=float(s_far), **params_extra)
    return CoexistenceSolution(status == 0, status, message, x, 1.0 + eps, eps, 1.0 / (1.0 + eps),
                               1.0 + float(eps[0]), 1.0 + float(eps[-1]), residual, float(np.max(residual)),
                               float(norm_err), params, state, PhaseClosure(fl, so, eps_f, eps_s, f_coex),
                               front=front, phases=phases, wall_time_s=time.perf_counter() - t0, **extra)


def _quadrature_guess(fl, so, span, eps_s, eps_f, scale, n_particles, points=401):
    """ln z(L) - 1 from the first integral on a coarse grid (a start for the shooting's bracket), or None."""
    def mismatch(s):
        return scale * _first_integral_branches(fl, so, span, math.exp(s), eps_s, eps_f, points)[2] / n_particles - 1.0

    try:
        s_hi = math.log(eps_s) - 1e-3
        if mismatch(s_hi) > 0:
            return None
        s_lo = s_hi - 0.5
        while mismatch(s_lo) <= 0:
            s_lo -= 1.0
            if s_lo < math.log(MIN_EPS):
                return None
        return brentq(mismatch, s_lo, s_hi, xtol=1e-6)
    except (HydroError, ValueError, FloatingPointError):
        return None


def solve_predicted(n_particles: float, width: float, length: float, restitution: float, *,
                    grid: int = 201) -> CoexistenceSolution:
    """The project's best prediction with no fitted constant (:data:`PREDICTED`): Enskog with the measured
    contact value, fluid + solid, on the centres' domain."""
    return solve_coexistence(n_particles, width, length, restitution, grid=grid, **PREDICTED)


# ----------------------------------------------------------------------------- second method
@dataclass
class CoexistenceQuadrature:
    """z(x) from :func:`solve_coexistence_quadrature`: points with x decreasing from x_hi to x_lo."""

    x: np.ndarray
    z_minus_one: np.ndarray
    front: float
    z_far_wall: float
    normalisation_error: float

    @property
    def z(self):
        return 1.0 + self.z_minus_one


def _first_integral_branches(fl, so, span, eps_far, eps_s, eps_f, points):
    """(distance from the far wall, z - 1, int dx/z so far, front distance) by quadrature.

    Solid: z = z_L + t^2, G = int 2 t A B dt = (A z')^2/2, distance int 2 t A / sqrt(2 G) dt, up to t_s
    (z = z_s).  Fluid: u = ln(z - 1) from ln eps_f, q^2/2 = G(t_s) + int A B eps du (the flux is
    continuous at the jump), distance int A eps / q du, extended until the heated wall.
    """
    t = math.sqrt(eps_s - eps_far) * np.linspace(0.0, 1.0, points)
    eps = eps_far + t * t
    a, b = so.flux_coefficients(eps)
    g = np.concatenate([[0.0], cumulative_simpson(2 * t * a * b, x=t)])
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(t > 0, 2 * t * a / np.sqrt(2 * np.maximum(g, 1e-300)), 0.0)
    ratio[0] = 2 * a[0] / math.sqrt(2 * a[0] * b[0])
    dist_s = np.concatenate([[0.0], cumulative_simpson(ratio, x=t)])
    mass_s = np.concatenate([[0.0], cumulative_simpson(ratio / (1 + eps), x=t)])
    if dist_s[-1] >= span:
        raise HydroError("solve_coexistence_quadrature: the box is all solid (not handled by this check)")
    g_front, rest = float(g[-1]), span - float(dist_s[-1])

    def fluid(u_end):
        u = np.linspace(math.log(eps_f), u_end, points)
        e = np.exp(u)
        af, bf = fl.flux_coefficients(e)
        q = np.sqrt(2 * (g_front + np.concatenate([[0.0], cumulative_simpson(af * bf * e, x=u)])))
        dist = np.concatenate([[0.0], cumulative_simpson(af * e / q, x=u)])
        mass = np.concatenate([[0.0], cumulative_simpson(af * e / (q * (1 + e)), x=u)])
        return e, dist, mass, af * e / q

    u_end = math.log(eps_f) + 1.0
    for _ in range(60):
        e, dist, mass, _ = fluid(u_end)
        if dist[-1] >= rest:
            break
        u_end += 2.0 * (u_end - math.log(eps_f))
    else:
        raise HydroError("solve_coexistence_quadrature: could not reach the heated wall")
    u_end = float(np.interp(rest, dist, np.log(e)))
    for _ in range(3):  # Newton on the end point: d dist / du = A eps / q
        e, dist, mass, slope = fluid(u_end)
        u_end += (rest - dist[-1]) / slope[-1]
    e, dist, mass, _ = fluid(u_end)
    distance = np.concatenate([dist_s, dist_s[-1] + dist])
    return distance, np.concatenate([eps, e]), float(mass_s[-1] + mass[-1]), float(dist_s[-1])


def solve_coexistence_quadrature(n_particles: float, width: float, length: float, restitution: float, *,
                                 closure: str = "enskog", contact: str = "henderson", solid: str = "measured",
                                 diameter: float = 1.0, domain: str = "centres", points: int = 4001,
                                 tabulate: bool | None = None, conductivity: str = "enskog") -> CoexistenceQuadrature:
    """An independent solution of the coexistence problem by quadrature of the first integral (no ODE
    solver): q^2/2 = int A B dz on each branch, q = A z' continuous at the jump, x(z) = int A/q dz, z_L by
    brentq on the normalisation.  For boxes with a front (tests); the main method is :func:`solve_coexistence`."""
    x_lo, x_hi = hydro._check_inputs(n_particles, width, length, restitution, 1.0, 1.0, diameter, 2, domain)
    fl, so = make_branches(restitution, closure, contact, solid, diameter, tabulate, conductivity)
    eps_f, eps_s, _ = coexistence_point(fl, so)
    span, rho_c = x_hi - x_lo, close_packing_density(diameter)

    def mismatch(s):
        return rho_c * width * _first_integral_branches(fl, so, span, math.exp(s), eps_s, eps_f, points)[2] \
            / n_particles - 1.0

    s_hi = math.log(eps_s) - 1e-3
    if mismatch(s_hi) > 0:
        raise HydroError("solve_coexistence_quadrature: N too close to an all-fluid box for this check")
    s_lo = s_hi - 0.5
    while mismatch(s_lo) <= 0:
        s_lo -= 1.0
        if s_lo < math.log(MIN_EPS):
            raise HydroError("solve_coexistence_quadrature: no bracket for z(L)")
    s = brentq(mismatch, s_lo, s_hi, xtol=1e-12)
    distance, eps, mass, front = _first_integral_branches(fl, so, span, math.exp(s), eps_s, eps_f, points)
    return CoexistenceQuadrature(x_hi - distance, eps, x_hi - front, 1.0 + math.exp(s),
                                 rho_c * width * mass / n_particles - 1.0)
