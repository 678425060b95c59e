"""Inelastic Enskog transport (Garzo & Dufty 1999) and the closure with no fitted constant.

The steady balance at rest closed with GD99's first-Sonine Navier-Stokes coefficients for
smooth inelastic hard disks (written for d dimensions; d = 3 only to check the published
forms), including the mu dn/dx heat flux through the effective coefficient at constant
pressure.  The formulas, their sources and checks: docs/hydro.md ("Inelastic Enskog transport
(Garzo & Dufty 1999)").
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
    """GD99's reduced coefficients (docs/hydro.md, "Inelastic Enskog transport (Garzo & Dufty 1999)") for given phi, alpha, chi and phi dln chi/dphi.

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

    A = K_eff f^(1/2) f'(z), B = Enskog B times (1 + 3 a2/16) (docs/hydro.md, "Inelastic Enskog transport (Garzo & Dufty 1999)"); at r = 1 it is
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
