"""The heated wall's kinetic layer: the pressure that makes the gas at a thermal wall colder than the wall.

:func:`wall_layer` takes a :class:`~granlmp.analysis.theory.hydro.HydroSolution` and the wall temperature
T_w and returns the pressure P at which the gas's temperature at x_lo obeys a temperature-jump condition,
so that ``sol.temperature(pressure=P)`` is the predicted profile (the density profile does not depend on P).
Conditions, their sources and approximations: :func:`wall_layer` and docs/hydro.md ("The heated wall's
kinetic layer").  d = m = k_B = 1 unless ``diameter`` is in the solution's parameters; T = <v^2>/2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import simpson

from granlmp.analysis.theory.closures import HydroError, derivative_step, five_point_derivative
from granlmp.analysis.theory.eos import AREA_FRACTION_CLOSE
from granlmp.analysis.theory.enskog import conductivity_factor, contact_value

#: Conditions of :func:`wall_layer`: the wall's half-range balances with the incoming half's Chapman-Enskog
#: distortion (default) or without, Smoluchowski's jump, none (T(x_lo) = T_w).
CONDITIONS = ("energy-flux", "maxwell", "smoluchowski", "none")
#: 2D hard disks: c_p / c_v = 2 (c_v = d/2 = 1, c_p = c_v + 1) and Pr = c_p eta / kappa = 2 / 4 = 1/2
#: (first Sonine: kappa_0 = 4 eta_0, docs/hydro.md "The Enskog closure").
GAMMA_DISKS = 2.0
PRANDTL_DISKS = 0.5
#: Maxwell-Smoluchowski jump coefficient (2 gamma / (gamma + 1)) / Pr at full accommodation: 8/3 for disks.
JUMP_COEFFICIENT = (2.0 * GAMMA_DISKS / (GAMMA_DISKS + 1.0)) / PRANDTL_DISKS
#: (3/2) sqrt(2/pi): q = C P (sqrt(T_w) - sqrt(T_in)), from the wall's momentum and energy fluxes.
FLUX_CONSTANT = 1.5 * math.sqrt(2.0 / math.pi)


@dataclass(frozen=True)
class WallLayer:
    """Result of :func:`wall_layer`.

    pressure : P [energy/length^2], to pass to ``sol.temperature(pressure=P)``
    temperature_gas : T(x_lo) of the hydrodynamic solution at that P [energy], the gas next to the wall
    temperature_wall : T_w [energy]
    temperature_contact : sqrt(T_gas T_w), the density-weighted temperature of the two half-streams at the
        wall itself (incoming at T_gas, emitted at T_w, no collision in between) [energy]
    heat_flux : q, the heat the wall puts in per unit wall length and time (the solution's dissipation)
    wall_flux : j, disks hitting the wall per unit length and time, P / (sqrt(pi/2) (sqrt(T_gas) + sqrt(T_w)))
    jump : T_w - T_gas [energy]
    condition : the condition used (one of :data:`CONDITIONS`)
    """

    pressure: float
    temperature_gas: float
    temperature_wall: float
    temperature_contact: float
    heat_flux: float
    wall_flux: float
    jump: float
    condition: str


def _diameter(solution) -> float:
    return float(solution.parameters.get("diameter", 1.0))


def _contact(solution, contact):
    return contact or solution.parameters.get("contact") or "henderson"


def dissipation_coefficient(solution, *, contact: str | None = None, points: int = 4001) -> float:
    """q1 in q = q1 P^(3/2): the solution's total dissipation per unit wall length at pressure P.

    Enskog's cooling of a local Maxwellian, sqrt(pi) (1 - r^2) chi(phi) n^2 d T^(3/2) per unit area
    (:func:`granlmp.analysis.theory.enskog.cooling_rate`), integrated over [x_lo, x_hi] with
    T = (P/rho_c) f(z); in a steady state it is the heat the wall puts in (the other walls are elastic).
    """
    p = solution.parameters
    r, d, rho_c = p["restitution"], _diameter(solution), p["rho_close"]
    if solution.sol is None or r >= 1.0:
        return 0.0
    x = np.linspace(p["x_lo"], p["x_hi"], points)
    eps = solution.z_minus_one_of(x)
    n = rho_c / (1.0 + eps)
    chi = contact_value(AREA_FRACTION_CLOSE / (1.0 + eps), _contact(solution, contact))
    t = solution.closure.temperature_factor(eps) / rho_c  # T / P
    rate = math.sqrt(math.pi) * (1.0 - r * r) * chi * n * n * d * t ** 1.5
    return float(simpson(rate, x=x))


def mean_free_path(number_density, chi, diameter: float = 1.0):
    """Enskog's 2D mean free path 1/(sqrt(2) n d chi) [length]: mean speed sqrt(pi T/2) over the collision
    rate n d chi sqrt(pi T) (the mean relative speed of two disks is sqrt(pi T))."""
    return 1.0 / (math.sqrt(2.0) * np.asarray(number_density, dtype=float) * diameter * np.asarray(chi, dtype=float))


def kinetic_fraction(eps, contact: str = "henderson") -> float:
    """q_kinetic / q of Enskog's heat flux at z = 1 + eps: (1/chi)(1 + (3/2) phi chi) / K(phi), K the
    bracket of :func:`granlmp.analysis.theory.enskog.conductivity_factor`; 1 dilute, -> 0 dense."""
    phi = AREA_FRACTION_CLOSE / (1.0 + eps)
    chi = float(contact_value(phi, contact))
    return (1.0 + 1.5 * phi * chi) / chi / float(conductivity_factor(phi, contact))


def gradient_factor(solution) -> float:
    """|dT/dx| / P at x_lo, from the closure's f'(z) and the solver's A z'."""
    if solution.sol is None:
        return 0.0
    x_lo = solution.parameters["x_lo"]
    eps, flux = solution.sol(np.array([x_lo]))
    cl = solution.closure
    big_a = cl.flux_coefficients(eps)[0]
    fprime = five_point_derivative(cl.temperature_factor, eps, derivative_step(eps, cl.log_variables))
    return float(abs(fprime[0] * flux[0] / big_a[0]) / solution.parameters["rho_close"])


def wall_layer(solution, wall_temperature: float = 1.0, *, condition: str = "maxwell",
               contact: str | None = None) -> WallLayer:
    """P such that the gas's T(x_lo) obeys the heated wall's jump condition (default Maxwell's energy flux).

    ``condition="energy-flux"``.  The engine's thermal wall emits the flux-weighted Maxwellian at
    T_w (normal speed Rayleigh, tangential Gaussian).  If the disks that reach the wall are a half-range
    Maxwellian at T_in, the wall's normal momentum flux and energy flux are, exactly,

        P = j sqrt(pi/2) (sqrt(T_in) + sqrt(T_w)),     q = (3/2) j (T_w - T_in)

    (flux-weighted means: |v_x| sqrt(pi T/2), energy 3/2 T in 2D), so q = (3/2) sqrt(2/pi) P (sqrt(T_w) -
    sqrt(T_in)).  q is the solution's total dissipation, q1 P^(3/2) (:func:`dissipation_coefficient`), and
    T_in = P t0 the solution's T(x_lo); then sqrt(P) = C sqrt(T_w) / (q1 + C sqrt(t0)), C = (3/2) sqrt(2/pi),
    explicit.  Approximated: the incoming half is a Maxwellian at the hydrodynamic T(x_lo) (it carries the
    Chapman-Enskog heat-flux distortion and comes from about a mean free path out); the dissipation is
    Enskog's for a local Maxwellian (no a2, no velocity correlations).  Density corrections need none:
    the wall's momentum balance is exact at any density (the contact theorem), and q is a global balance.

    ``condition="maxwell"`` (default): the same balances with the incoming half taken from the gas's
    first-Sonine Chapman-Enskog distribution at T(x_lo) (Maxwell's half-range argument, as in Kennard,
    Kinetic Theory of Gases (1938) Sec. 185; half-range fluxes at the walls of a disk gas as Jenkins &
    Richman, J. Fluid Mech. 171, 53 (1986)).  Its kinetic heat flux q_k makes the incoming energy flux
    (3/2) j T - q_k/2 (2D moments of f_M (1 + a v_x (v^2/2T - 2)); its number flux is unchanged), so
    q - q_k/2 = (3/2) j (T_w - T), i.e.
    q1 -> q1 (1 - eps_k/2) above, eps_k = q_k/q Enskog's kinetic fraction at x_lo (:func:`kinetic_fraction`,
    1 dilute, -> 0 dense, where collisional transfer carries the heat).  Neglected: the distortion's
    O(q_k) change of the incoming momentum flux.  Default because, of the four, it lies nearest the exact
    engine dense and dilute (docs/hydro.md, "The heated wall's kinetic layer"), and it uses neither the
    closure's conductivity nor its gradient at the wall, where the closure is worst.

    ``condition="smoluchowski"``: T_w - T(x_lo) = zeta lambda |dT/dx| at x_lo, zeta = 8/3
    (:data:`JUMP_COEFFICIENT`, Maxwell's half-range argument, Kennard, Kinetic Theory of Gases (1938)
    Sec. 185, with gamma = 2 and Pr = 1/2), lambda the Enskog mean free path 1/(sqrt(2) n d chi) at x_lo
    (:func:`mean_free_path`); T' = P t1 from the closure, so P = T_w / (t0 + zeta lambda t1).  In the dilute
    limit and a small jump it is the "energy-flux" condition: linearised, that is
    T_w - T = 2 sqrt(T) kappa_0 |T'| / (C n T) = (4 sqrt(2)/3) |T'| / n = zeta lambda |T'| with kappa_0 =
    2 sqrt(T/pi); "maxwell" is half of it there, zeta lambda = (4/3) lambda, which is 8/3 times
    1/(2 sqrt(2) n d) (tests/test_wall_layer.py checks both).  The exact 2D linearised-Boltzmann
    coefficient is not computed here; in 3D the same two estimates bracket the hard-sphere value of the
    linearised Boltzmann equation (Sone, Molecular Gas Dynamics (2007), d_1 = 2.40).

    ``condition="none"``: T(x_lo) = T_w, the solver's old scaling.

    Raises HydroError for a bad condition or T_w.

    Examples
    --------
    >>> from granlmp.analysis.theory import hydro
    >>> sol = hydro.solve(100, 20.0, 40.0, 0.95, closure="enskog")
    >>> layer = wall_layer(sol, 1.0)
    >>> round(layer.pressure, 4), round(layer.temperature_gas, 3)  # measured 0.0426, T ~ 0.67-0.70
    (0.0448, 0.652)
    >>> profile = sol.temperature(pressure=layer.pressure)
    """
    if condition not in CONDITIONS:
        raise HydroError(f"condition: must be one of {', '.join(CONDITIONS)}, got {condition!r}")
    if not (isinstance(wall_temperature, (int, float, np.integer, np.floating)) and math.isfinite(wall_temperature)
            and wall_temperature > 0):
        raise HydroError(f"wall_temperature: must be a finite number > 0, got {wall_temperature!r}")
    tw = float(wall_temperature)
    p = solution.parameters
    eps_lo = solution.z_minus_one_of(np.array([p["x_lo"]]))
    t0 = float(solution.closure.temperature_factor(eps_lo)[0]) / p["rho_close"]  # T(x_lo) / P
    q1 = dissipation_coefficient(solution, contact=contact)
    if condition in ("energy-flux", "maxwell"):
        # the part of q the wall's half-range balance sees: all of it, or less the incoming half's distortion
        seen = q1 if condition == "energy-flux" else \
            q1 * (1.0 - 0.5 * kinetic_fraction(float(eps_lo[0]), _contact(solution, contact)))
        pressure = (FLUX_CONSTANT * math.sqrt(tw) / (seen + FLUX_CONSTANT * math.sqrt(t0))) ** 2
    elif condition == "smoluchowski":
        n_lo = p["rho_close"] / (1.0 + float(eps_lo[0]))
        chi = contact_value(AREA_FRACTION_CLOSE / (1.0 + float(eps_lo[0])), _contact(solution, contact))
        lam = float(mean_free_path(n_lo, chi, _diameter(solution)))
        pressure = tw / (t0 + JUMP_COEFFICIENT * lam * gradient_factor(solution))
    else:
        pressure = tw / t0
    tg = pressure * t0
    j = pressure / (math.sqrt(math.pi / 2.0) * (math.sqrt(tg) + math.sqrt(tw)))
    return WallLayer(pressure=pressure, temperature_gas=tg, temperature_wall=tw,
                     temperature_contact=math.sqrt(tg * tw), heat_flux=q1 * pressure ** 1.5, wall_flux=j,
                     jump=tw - tg, condition=condition)
