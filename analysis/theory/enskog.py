"""A kinetic-theory closure of the steady energy balance: Enskog theory of inelastic hard disks.

Pressure with the collisional transfer factor, Gass's elastic conductivity and the Maxwellian
cooling rate, with Henderson's (default), Luding's or the exact engine's measured contact value
(:mod:`granlmp.analysis.theory.eos_measured`), and Enskog's or the exact engine's measured conductivity
(``conductivity="measured"``: :mod:`granlmp.analysis.theory.transport_measured`), put in the form
(A z')' = B that :mod:`granlmp.analysis.theory.hydro` solves.  Equations, sources and approximations:
docs/hydro.md ("The Enskog closure").
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.interpolate import PchipInterpolator

from granlmp.analysis.theory import eos as _eos
from granlmp.analysis.theory import eos_measured, transport_measured
from granlmp.analysis.theory.closures import Closure, HydroError, derivative_step
from granlmp.analysis.theory.constants import close_packing_density

CONTACT_VALUES = ("henderson", "luding", "measured")
#: ``measured``: kappa / kappa_0 of the exact engine's Fourier-law table (no constant fitted to a profile);
#: outside the table the ratio to Enskog's is held at the nearest end's: below it (towards the dilute limit)
#: and above it up to the freezing area fraction (0.70; the table ends a little below), not beyond
CONDUCTIVITIES = ("enskog", "measured")


def contact_value(area_fraction, contact: str = "henderson"):
    """Pair correlation at contact chi(phi) [dimensionless]."""
    phi = np.asarray(area_fraction, dtype=float)
    if contact == "henderson":
        return _eos.henderson_contact_value(phi)
    if contact == "luding":
        return (_eos.luding_compressibility(phi) - 1.0) / (2.0 * phi)
    if contact == "measured":
        return eos_measured.contact_value(phi)
    raise HydroError(f"contact: must be one of {list(CONTACT_VALUES)}, got {contact!r}")


def _contact_value_of_z(eps, contact):
    """chi at z = 1 + eps (exact gap to close packing for Luding's)."""
    eps = np.asarray(eps, dtype=float)
    phi = _eos.AREA_FRACTION_CLOSE / (1.0 + eps)
    if contact == "henderson":
        return _eos.henderson_contact_value(phi)
    if contact == "luding":
        return (_eos.compressibility_of_z("luding", eps) - 1.0) / (2.0 * phi)
    if contact == "measured":
        return eos_measured.contact_value_of_z(eps)
    raise HydroError(f"contact: must be one of {list(CONTACT_VALUES)}, got {contact!r}")


def conductivity_factor(area_fraction, contact: str = "henderson", conductivity: str = "enskog"):
    """kappa / kappa_0 = 1/chi + 3 phi + (9/4 + 4/pi) phi^2 chi (Enskog, hard disks), or the measured one."""
    phi = np.asarray(area_fraction, dtype=float)
    if conductivity == "measured":
        return measured_conductivity_factor(phi)
    if conductivity != "enskog":
        raise HydroError(f"conductivity: must be one of {list(CONDUCTIVITIES)}, got {conductivity!r}")
    chi = contact_value(phi, contact)
    return 1.0 / chi + 3.0 * phi + (9.0 / 4.0 + 4.0 / math.pi) * phi ** 2 * chi


@lru_cache(maxsize=None)
def _measured_ratio():
    """(PCHIP in phi of the measured kappa / kappa_0 over Enskog's with today's measured contact value, the
    table's lowest and highest phi): the ratio is formed here from the measured factors, so a remade EOS
    table cannot leave it against another contact value."""
    t = transport_measured.read_table()
    phi = t.area_fraction
    return PchipInterpolator(phi, t.conductivity_factor / conductivity_factor(phi, contact="measured")), \
        float(phi[0]), float(phi[-1])


def measured_conductivity_factor(area_fraction):
    """The exact engine's kappa / kappa_0: Enskog's (measured chi) times the measured ratio to it (a
    monotone cubic through the table's points), the ratio held at the nearest end's outside the table:
    below it towards the dilute limit, above it (to 0.70, where the coexistence solve's fluid branch
    ends, and through a crystal when one closure is run through the box) an extrapolation, not a
    measurement.  HydroError for a non-finite area fraction."""
    phi = np.asarray(area_fraction, dtype=float)
    if not np.all(np.isfinite(phi)):
        raise HydroError("conductivity = measured: the area fraction must be finite")
    ratio, lo, hi = _measured_ratio()
    return ratio(np.clip(phi, lo, hi)) * conductivity_factor(phi, contact="measured")


def dilute_conductivity(temperature, diameter: float = 1.0):
    """kappa_0 = (2/sigma) sqrt(T/pi) [1/time] (m = k_B = 1), dilute elastic disks."""
    return 2.0 / diameter * np.sqrt(np.asarray(temperature, dtype=float) / math.pi)


def thermal_conductivity(number_density, temperature, restitution: float = 1.0, diameter: float = 1.0,
                         contact: str = "henderson", conductivity: str = "enskog"):
    """Enskog kappa(n, T) [1/time] of hard disks (docs/hydro.md, "The Enskog closure"); r enters at O(1 - r) only.
    ``conductivity="measured"``: the exact engine's factor instead of Enskog's."""
    phi = math.pi * np.asarray(number_density, dtype=float) * diameter ** 2 / 4.0
    return dilute_conductivity(temperature, diameter) * conductivity_factor(phi, contact, conductivity)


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
    contact : one of :data:`CONTACT_VALUES`
    conductivity : one of :data:`CONDUCTIVITIES` (default Enskog's)
    """

    name = "enskog"

    def __init__(self, restitution: float, diameter: float = 1.0, contact: str = "henderson",
                 conductivity: str = "enskog"):
        if contact not in CONTACT_VALUES:
            raise HydroError(f"contact: must be one of {list(CONTACT_VALUES)}, got {contact!r}")
        if conductivity not in CONDUCTIVITIES:
            raise HydroError(f"conductivity: must be one of {list(CONDUCTIVITIES)}, got {conductivity!r}")
        self.restitution, self.diameter, self.contact = restitution, diameter, contact
        self.conductivity = conductivity
        self.rho_c = close_packing_density(diameter)
        self.dissipative = restitution < 1.0
        # Luding's chi (and the measured one beyond its table, Luding's scaled) diverges at close
        # packing, so T -> 0 there: log variables
        self.log_variables = contact in ("luding", "measured")
        self.tabulated = "measured" in (contact, conductivity)  # the closures module's table: ~12 spline calls a step otherwise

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
        if self.conductivity == "measured":
            kfac = measured_conductivity_factor(phi)
        else:
            kfac = 1.0 / chi + 3.0 * phi + (9.0 / 4.0 + 4.0 / math.pi) * phi ** 2 * chi
        big_a = kfac * np.sqrt(f) * f_prime
        big_b = (0.5 * math.pi * (1.0 - self.restitution ** 2) * chi
                 * self.diameter ** 2 * self.rho_c ** 2 / z ** 2 * f ** 1.5)
        return big_a, big_b


def enskog_dilute_decay_length(restitution, diameter: float = 1.0):
    """eta of the Enskog closure in the dilute limit, sqrt(3/(4 pi (1 - r^2))) d [length]."""
    return diameter * np.sqrt(3.0 / (4.0 * math.pi * (1.0 - np.asarray(restitution, dtype=float) ** 2)))
