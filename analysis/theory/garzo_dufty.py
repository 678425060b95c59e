"""Inelastic Enskog transport (Garzo & Dufty 1999) and the closure with no fitted constant.

The Enskog closure of :mod:`granlmp.analysis.theory.enskog` keeps only the elastic conductivity and the
Maxwellian cooling rate.  Here the steady balance at rest is closed with the first-Sonine
Navier-Stokes coefficients of revised Enskog theory for smooth inelastic hard disks,
Garzo & Dufty, Phys. Rev. E 59, 5895 (1999) (GD99), written for d dimensions
(d = 2 here; d = 3 only to check against the published hard-sphere forms):

    q = -kappa dT/dx - mu dn/dx,   kappa = kappa_0 kappa*,   mu = (T kappa_0 / n) mu*,
    d/dx ( -q ) = (d/2) zeta n T,  zeta = zeta* nu_0,  nu_0 = n T / eta_0,

kappa_0 = d (d+2) eta_0 / (2 (d-1)), eta_0 = ((d+2)/8) Gamma(d/2) pi^((1-d)/2) sqrt(m T) sigma^(1-d)
(d = 2: kappa_0 = (2/sigma) sqrt(T/pi), nu_0 = 2 n sigma sqrt(pi T)), alpha = r the restitution,
phi the area fraction, chi the pair correlation at contact, and (all dimensionless)

    a2     = 16 (1-alpha)(1-2 alpha^2) / (9 + 24 d - alpha (41 - 8 d) + 30 alpha^2 (1-alpha))
             (van Noije & Ernst, Granular Matter 1, 57 (1998); GD99's c* = 2 a2)
    p*     = 1 + 2^(d-2) (1+alpha) phi chi
    zeta*  = ((d+2)/(4d)) chi (1 - alpha^2) (1 + 3 a2/16)
    nu_k*  = ((1+alpha)/d) chi [ (d-1)/2 + (3/16)(d+8)(1-alpha) + (4 + 5d - 3(4-d) alpha) a2/512 ]
    kappa_k* = ((d-1)/d) {1 + 2 a2 + (3 2^(d-3)/(d+2)) phi chi (1+alpha)^2 [2 alpha - 1 + a2 (1+alpha)]}
               / (nu_k* - 2 zeta*)
    kappa* = kappa_k* [1 + 3 2^(d-2)/(d+2) phi chi (1+alpha)]
             + 2^(2d+1) (d-1)/((d+2)^2 pi) phi^2 chi (1+alpha) (1 + 7 a2/16)
    mu_k*  = 2 {(1 + phi dln chi/dphi) zeta* kappa_k* + ((d-1)/d) N_B} / (2 nu_k* - 3 zeta*),
    N_B    = a2 (p* + phi dp*/dphi) - (3 2^(d-2)/(d+2)) phi chi (1 + (phi/2) dln chi/dphi) (1+alpha)
             [alpha (1-alpha) + (a2/2)(2(d-1)/3 + alpha (1-alpha))]
    mu*    = mu_k* [1 + 3 2^(d-2)/(d+2) phi chi (1+alpha)]

At d = 2: a2 = 16 (1-alpha)(1-2 alpha^2)/(57 - 25 alpha + 30 alpha^2 (1-alpha)),
zeta* = (chi/2)(1 - alpha^2)(1 + 3 a2/16), nu_k* = ((1+alpha)/2) chi [1/2 + (15/8)(1-alpha) + (7 - 3 alpha) a2/256],
the density factors 3/8, 3/4 and 32/(16 pi) = 2/pi, and the a2 constant 2/3.

Sources and checks
------------------
* The structure (kinetic part over nu_k* - 2 zeta* and 2 nu_k* - 3 zeta*, collisional
  transfer factor, collisional conductivity, the log-derivative of chi from grad zeta and from
  chi at the contact midpoint) is that of GD99's Chapman-Enskog solution; the d-dimensional
  forms are those collected in Garzo, *Granular Gaseous Flows* (Springer, 2019), ch. 5-6.
* tests/test_transport.py checks: at d = 3 the formulas reduce to GD99's hard-sphere
  expressions (e.g. kappa* = kappa_k* (1 + 6/5 phi chi (1+alpha)) + 256/(25 pi) phi^2 chi (1+alpha)(1 + 7 c*/32),
  nu_k* = (chi/3)(1+alpha)(1 + 33/16 (1-alpha) + (19 - 3 alpha) c*/1024)); at alpha = 1 and d = 2 they
  are Gass's elastic Enskog conductivity (:func:`granlmp.analysis.theory.enskog.conductivity_factor`) and mu* = 0;
  the dilute limit is the Boltzmann result (Brey, Dufty, Kim & Santos, PRE 58, 4638 (1998),
  in d dimensions) kappa* = ((d-1)/d)(1 + 2 a2)/(nu_k* - 2 zeta*),
  mu* = 2 [zeta* kappa* + ((d-1)/d) a2] / (2 nu_k* - 3 zeta*).
* The two collisional-transfer terms (the brackets with 2 alpha - 1 and alpha (1 - alpha)), whose
  d-dependence cannot be read from the d = 3 forms, were computed for this module by
  projecting the Enskog collisional-transfer operator K_i[X] on (m/2) V^2 V_i for the Sonine
  reference state (exact Gauss-Hermite moments, d = 2 and 3): d = 3 gives GD99's numbers, d = 2
  the factors above (tests/test_transport.py repeats that computation).  The (3/16)(d+8)(1-alpha)
  term of nu_k* was checked by a Monte Carlo collision integral in d = 2 to ~2%.

The heat flux at constant pressure (the effective coefficient)
---------------------------------------------------------------
With P = n T p*(phi) constant, 0 = dP = T d(n p*)/dn dn + n p* dT, so

    dn/dx = - n p* / (T (p* + phi dp*/dphi)) dT/dx,
    q = -[kappa - mu n p* / (T (p* + phi dp*/dphi))] dT/dx = -kappa_0 K_eff dT/dx,
    K_eff = kappa* - mu* p* / (p* + phi dp*/dphi)      (mu n / T = kappa_0 mu*).

mu* > 0 for alpha < 1 (a hot gas diffuses heat also down its density gradient, which at
constant pressure points against dT/dx), so K_eff < kappa*.  In z = rho_c/n and
T = (P/rho_c) f(z), f = z/p*, the balance becomes (A z')' = B with

    A = K_eff f^(1/2) f'(z),   B = (pi/2)(1 - r^2)(1 + 3 a2/16) chi sigma^2 rho_c^2 z^(-2) f^(3/2),

the Enskog closure's form with kappa* -> K_eff and zeta -> zeta (1 + 3 a2/16).  No constant
is fitted: chi is Henderson's (default) or Luding's contact value, as in the Enskog closure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granlmp.analysis.theory.closures import HydroError, derivative_step, five_point_derivative
from granlmp.analysis.theory.enskog import EnskogClosure, _contact_value_of_z, contact_value

DIMENSIONS = (2, 3)


def _check_dimension(dimension):
    if dimension not in DIMENSIONS:
        raise HydroError(f"dimension: must be one of {list(DIMENSIONS)}, got {dimension!r}")


def fourth_cumulant(restitution, dimension: int = 2):
    """a2 of the homogeneous cooling state, first Sonine approximation (van Noije & Ernst 1998).

    a2 = 16 (1-alpha)(1-2 alpha^2) / (9 + 24 d - alpha (41 - 8 d) + 30 alpha^2 (1-alpha));
    0 at alpha = 1 and alpha = 1/sqrt(2), negative in between (-0.0197 at alpha = 0.9, d = 2).
    """
    _check_dimension(dimension)
    a = np.asarray(restitution, dtype=float)
    d = dimension
    return 16.0 * (1.0 - a) * (1.0 - 2.0 * a * a) / (9.0 + 24.0 * d - a * (41.0 - 8.0 * d)
                                                     + 30.0 * a * a * (1.0 - a))


@dataclass(frozen=True)
class TransportCoefficients:
    """Reduced GD99 coefficients at one state (arrays broadcast over the inputs).

    Attributes
    ----------
    a2, pressure (p*), cooling_rate (zeta*), collision_frequency (nu_k*),
    conductivity_kinetic (kappa_k*), conductivity (kappa*), dufour_kinetic (mu_k*), dufour (mu*),
    effective_conductivity (K_eff, the conductivity at constant pressure)
    """

    a2: np.ndarray
    pressure: np.ndarray
    cooling_rate: np.ndarray
    collision_frequency: np.ndarray
    conductivity_kinetic: np.ndarray
    conductivity: np.ndarray
    dufour_kinetic: np.ndarray
    dufour: np.ndarray
    effective_conductivity: np.ndarray


def transport_coefficients(area_fraction, restitution, contact_value_, log_derivative, dimension: int = 2):
    """GD99's reduced coefficients (module docstring) for given phi, alpha, chi and phi dln chi/dphi.

    Parameters
    ----------
    area_fraction : array_like, phi (d = 3: volume fraction)
    restitution : float or array_like, alpha = r
    contact_value_ : array_like, chi(phi)
    log_derivative : array_like, phi d ln chi / d phi
    dimension : 2 (default) or 3

    Returns
    -------
    TransportCoefficients
    """
    _check_dimension(dimension)
    d = dimension
    phi, alpha = np.asarray(area_fraction, dtype=float), np.asarray(restitution, dtype=float)
    chi, dlnchi = np.asarray(contact_value_, dtype=float), np.asarray(log_derivative, dtype=float)
    a2 = fourth_cumulant(alpha, d)
    one_plus = 1.0 + alpha
    pressure = 1.0 + 2.0 ** (d - 2) * one_plus * phi * chi
    pressure_slope = 2.0 ** (d - 2) * one_plus * phi * chi * (1.0 + dlnchi)  # phi dp*/dphi
    zeta = (d + 2.0) / (4.0 * d) * chi * (1.0 - alpha ** 2) * (1.0 + 3.0 * a2 / 16.0)
    nu = (one_plus / d) * chi * ((d - 1.0) / 2.0 + 3.0 / 16.0 * (d + 8.0) * (1.0 - alpha)
                                 + (4.0 + 5.0 * d - 3.0 * (4.0 - d) * alpha) * a2 / 512.0)
    kappa_k = ((d - 1.0) / d) * (1.0 + 2.0 * a2 + 3.0 * 2.0 ** (d - 3) / (d + 2.0) * phi * chi * one_plus ** 2
                                 * (2.0 * alpha - 1.0 + a2 * one_plus)) / (nu - 2.0 * zeta)
    transfer = 1.0 + 3.0 * 2.0 ** (d - 2) / (d + 2.0) * phi * chi * one_plus
    kappa = kappa_k * transfer + (2.0 ** (2 * d + 1) * (d - 1.0) / ((d + 2.0) ** 2 * math.pi) * phi ** 2 * chi
                                  * one_plus * (1.0 + 7.0 * a2 / 16.0))
    n_b = (a2 * (pressure + pressure_slope)
           - 3.0 * 2.0 ** (d - 2) / (d + 2.0) * phi * chi * (1.0 + 0.5 * dlnchi) * one_plus
           * (alpha * (1.0 - alpha) + 0.5 * a2 * (2.0 * (d - 1.0) / 3.0 + alpha * (1.0 - alpha))))
    mu_k = 2.0 * ((1.0 + dlnchi) * zeta * kappa_k + ((d - 1.0) / d) * n_b) / (2.0 * nu - 3.0 * zeta)
    mu = mu_k * transfer
    k_eff = kappa - mu * pressure / (pressure + pressure_slope)
    return TransportCoefficients(a2 * np.ones_like(phi), pressure, zeta, nu, kappa_k, kappa, mu_k, mu, k_eff)


def _log_contact_slope_of_z(eps, contact, log_variables):
    """phi dln chi/dphi at z = 1 + eps, = -(1 + eps) d ln chi/d eps (phi = phi_c/(1 + eps))."""
    eps = np.asarray(eps, dtype=float)
    dchi = five_point_derivative(lambda e: np.log(_contact_value_of_z(e, contact)), eps,
                                 derivative_step(eps, log_variables))
    return -(1.0 + eps) * dchi


def garzo_dufty_coefficients(area_fraction, restitution, contact: str = "henderson"):
    """GD99's reduced coefficients for hard disks at area fraction phi with chi from ``contact``."""
    phi = np.asarray(area_fraction, dtype=float)
    h = 1e-4
    dlnchi = five_point_derivative(lambda lp: np.log(contact_value(np.exp(lp), contact)), np.log(phi), h)
    return transport_coefficients(phi, restitution, contact_value(phi, contact), dlnchi, 2)


class GarzoDuftyClosure(EnskogClosure):
    """Inelastic Enskog closure (GD99, d = 2) for :func:`granlmp.analysis.theory.hydro.solve` (``closure="garzo-dufty"``).

    A = K_eff f^(1/2) f'(z), B = Enskog B times (1 + 3 a2/16) (module docstring); at r = 1 it is
    :class:`granlmp.analysis.theory.enskog.EnskogClosure` (a2 = 0, mu* = 0, kappa* = Gass's).

    Parameters
    ----------
    restitution : float
    diameter : float
    contact : "henderson" or "luding"
    """

    name = "garzo-dufty"

    def coefficients(self, eps) -> TransportCoefficients:
        """The reduced coefficients at z = 1 + eps (shape (K,))."""
        eps = np.asarray(eps, dtype=float)
        dlnchi = _log_contact_slope_of_z(eps, self.contact, self.log_variables)
        return transport_coefficients(self._phi(eps), self.restitution, _contact_value_of_z(eps, self.contact),
                                      dlnchi, 2)

    def flux_coefficients(self, eps):
        eps = np.asarray(eps, dtype=float)
        z = 1.0 + eps
        f = self._f(eps)
        f_prime = five_point_derivative(self._f, eps, derivative_step(eps, self.log_variables))
        tc = self.coefficients(eps)
        chi = _contact_value_of_z(eps, self.contact)
        big_a = tc.effective_conductivity * np.sqrt(f) * f_prime
        big_b = (0.5 * math.pi * (1.0 - self.restitution ** 2) * (1.0 + 3.0 * tc.a2 / 16.0) * chi
                 * self.diameter ** 2 * self.rho_c ** 2 / z ** 2 * f ** 1.5)
        return big_a, big_b
