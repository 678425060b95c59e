"""A kinetic-theory closure of the steady energy balance: Enskog theory of inelastic hard disks.

Beside the paper's heuristic closure (eqs. pressgen, lgen and its kappa), the
steady one-dimensional balance at rest (u = 0, P constant) of revised Enskog
theory for smooth inelastic hard disks (d = 2, m = 1, T = <v^2>/2):

    P = n T [1 + (1 + r) phi chi(phi)]                                (pressure)
    d/dx ( kappa dT/dx ) = zeta n T                                    (energy, d/2 = 1)
    kappa = kappa_0(T) [ 1/chi + 3 phi + (9/4 + 4/pi) phi^2 chi ]      (conductivity)
    kappa_0 = (2 / sigma) sqrt(T / pi)                                  (dilute, first Sonine)
    zeta = sqrt(pi) (1 - r^2) chi n sigma sqrt(T)                      (cooling rate)

with n the number density, phi = pi n sigma^2 / 4, chi the pair correlation at contact.

Sources and approximations
--------------------------
* Pressure with the collisional transfer factor (1 + r)/2: Jenkins & Richman,
  Phys. Fluids 28, 3485 (1985) (disks); Garzo & Dufty, Phys. Rev. E 59, 5895 (1999),
  p* = 1 + 2^(d-2) (1 + alpha) chi phi at d = 2.
* kappa: the elastic Enskog conductivity of hard disks, Gass, J. Chem. Phys. 54, 1898
  (1971); it is Garzo & Dufty's kappa* at alpha = 1, d = 2,
  (1/chi)(1 + 3 2^(d-1) phi chi/(d+2))^2 + 2^(2d+2)(d-1) phi^2 chi / ((d+2)^2 pi).
  kappa_0 = d (d+2)^2 Gamma(d/2) / (16 (d-1) pi^((d-1)/2)) sigma^(1-d) sqrt(T/m) = (2/sigma) sqrt(T/(pi m)),
  the Chapman-Enskog (first Sonine) value for disks, 4 times the disk shear viscosity
  eta_0 = (1/(2 sigma)) sqrt(m T / pi) (Eucken ratio d(d+2)/(2(d-1)) = 4).
* zeta: the Enskog cooling rate for a local Maxwellian, computed directly:
  the energy lost per unit area and time is (n^2 chi sigma/2) <int dtheta Theta (g.k)^3> (1 - r^2)/4
  = sqrt(pi) (1 - r^2) chi n^2 sigma T^(3/2); it is Garzo & Dufty's
  zeta* = (d+2)(1 - alpha^2) chi / (4 d) at c* = 0.
* Neglected, all O(1 - r) and vanishing in the quasi-elastic regime the paper
  studies: the inelastic corrections to kappa, the Dufour-like term -mu dn/dx
  of the heat flux, the Sonine (a_2) correction to zeta.
* chi: Henderson's g(sigma) = (1 - 7 phi/16)/(1 - phi)^2 (Mol. Phys. 30, 971 (1975)),
  default, or the contact value of Luding's global EOS, chi = (Z_Luding - 1)/(2 phi)
  (``contact="luding"``), which diverges at close packing.

In z = rho_c/n and T = (P/rho_c) f(z), f = z / (1 + (1 + r) phi chi), the balance is
(A z')' = B with A = K(phi) f^(1/2) f'(z), B = (pi/2)(1 - r^2) chi sigma^2 rho_c^2 z^(-2) f^(3/2)
(K the bracket of kappa), the form :mod:`granlmp.analysis.theory.hydro` solves.  In the dilute limit
this is the paper's dilute equation with gamma alpha^2 = 16/pi, i.e. the
dilute decay length eta sqrt(1 - r^2) = sqrt(3/(4 pi)) = 0.489 (the paper's
fit: 0.542).
"""

from __future__ import annotations

import math

import numpy as np

from granlmp.analysis.theory import eos as _eos
from granlmp.analysis.theory.closures import Closure, HydroError, derivative_step
from granlmp.analysis.theory.constants import close_packing_density

CONTACT_VALUES = ("henderson", "luding")


def contact_value(area_fraction, contact: str = "henderson"):
    """Pair correlation at contact chi(phi) [dimensionless]."""
    phi = np.asarray(area_fraction, dtype=float)
    if contact == "henderson":
        return _eos.henderson_contact_value(phi)
    if contact == "luding":
        return (_eos.luding_compressibility(phi) - 1.0) / (2.0 * phi)
    raise HydroError(f"contact: must be one of {list(CONTACT_VALUES)}, got {contact!r}")


def _contact_value_of_z(eps, contact):
    """chi at z = 1 + eps (exact gap to close packing for Luding's)."""
    eps = np.asarray(eps, dtype=float)
    phi = _eos.AREA_FRACTION_CLOSE / (1.0 + eps)
    if contact == "henderson":
        return _eos.henderson_contact_value(phi)
    if contact == "luding":
        return (_eos.compressibility_of_z("luding", eps) - 1.0) / (2.0 * phi)
    raise HydroError(f"contact: must be one of {list(CONTACT_VALUES)}, got {contact!r}")


def conductivity_factor(area_fraction, contact: str = "henderson"):
    """kappa / kappa_0 = 1/chi + 3 phi + (9/4 + 4/pi) phi^2 chi (Enskog, hard disks)."""
    phi = np.asarray(area_fraction, dtype=float)
    chi = contact_value(phi, contact)
    return 1.0 / chi + 3.0 * phi + (9.0 / 4.0 + 4.0 / math.pi) * phi ** 2 * chi


def dilute_conductivity(temperature, diameter: float = 1.0):
    """kappa_0 = (2/sigma) sqrt(T/pi) [1/time] (m = k_B = 1), dilute elastic disks."""
    return 2.0 / diameter * np.sqrt(np.asarray(temperature, dtype=float) / math.pi)


def thermal_conductivity(number_density, temperature, restitution: float = 1.0, diameter: float = 1.0,
                         contact: str = "henderson"):
    """Enskog kappa(n, T) [1/time] of hard disks (see module docstring); r enters at O(1 - r) only."""
    phi = math.pi * np.asarray(number_density, dtype=float) * diameter ** 2 / 4.0
    return dilute_conductivity(temperature, diameter) * conductivity_factor(phi, contact)


def cooling_rate(number_density, temperature, restitution: float, diameter: float = 1.0,
                 contact: str = "henderson"):
    """zeta = sqrt(pi) (1 - r^2) chi n sigma sqrt(T) [1/time]: dT/dt = -zeta T in a homogeneous gas."""
    n = np.asarray(number_density, dtype=float)
    phi = math.pi * n * diameter ** 2 / 4.0
    return math.sqrt(math.pi) * (1.0 - restitution ** 2) * contact_value(phi, contact) * n * diameter \
        * np.sqrt(np.asarray(temperature, dtype=float))


def enskog_compressibility(area_fraction, restitution: float = 1.0, contact: str = "henderson"):
    """P / (n T) = 1 + (1 + r) phi chi(phi); Henderson's EOS at r = 1 with the default chi."""
    phi = np.asarray(area_fraction, dtype=float)
    return 1.0 + (1.0 + restitution) * phi * contact_value(phi, contact)


class EnskogClosure(Closure):
    """Enskog closure for :func:`granlmp.analysis.theory.hydro.solve` (``closure="enskog"``).

    Parameters
    ----------
    restitution : float
    diameter : float
    contact : "henderson" or "luding"
    """

    name = "enskog"

    def __init__(self, restitution: float, diameter: float = 1.0, contact: str = "henderson"):
        if contact not in CONTACT_VALUES:
            raise HydroError(f"contact: must be one of {list(CONTACT_VALUES)}, got {contact!r}")
        self.restitution, self.diameter, self.contact = restitution, diameter, contact
        self.rho_c = close_packing_density(diameter)
        self.dissipative = restitution < 1.0
        # Luding's chi diverges at close packing, so T -> 0 there: log variables
        self.log_variables = contact == "luding"

    def _phi(self, eps):
        return _eos.AREA_FRACTION_CLOSE / (1.0 + eps)

    def _f(self, eps):
        z = 1.0 + eps
        return z / (1.0 + (1.0 + self.restitution) * self._phi(eps) * _contact_value_of_z(eps, self.contact))

    def temperature_factor(self, eps):
        return self._f(np.asarray(eps, dtype=float))

    def flux_coefficients(self, eps):
        eps = np.asarray(eps, dtype=float)
        z = 1.0 + eps
        phi = self._phi(eps)
        f = self._f(eps)
        h = derivative_step(eps, self.log_variables)
        f_prime = (self._f(eps - 2 * h) - 8 * self._f(eps - h) + 8 * self._f(eps + h) - self._f(eps + 2 * h)) / (12 * h)
        chi = _contact_value_of_z(eps, self.contact)
        kfac = 1.0 / chi + 3.0 * phi + (9.0 / 4.0 + 4.0 / math.pi) * phi ** 2 * chi
        big_a = kfac * np.sqrt(f) * f_prime
        big_b = (0.5 * math.pi * (1.0 - self.restitution ** 2) * chi
                 * self.diameter ** 2 * self.rho_c ** 2 / z ** 2 * f ** 1.5)
        return big_a, big_b


def enskog_dilute_decay_length(restitution, diameter: float = 1.0):
    """eta of the Enskog closure in the dilute limit, sqrt(3/(4 pi (1 - r^2))) d [length]."""
    return diameter * np.sqrt(3.0 / (4.0 * math.pi * (1.0 - np.asarray(restitution, dtype=float) ** 2)))
