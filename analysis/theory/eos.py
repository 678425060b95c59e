"""Equations of state of hard disks: the paper's interpolation and the literature's.

Every function returns the compressibility factor Z = P / (rho T) as a function of
``y = rho / rho_c`` (``density_ratio``) or ``phi`` (``area_fraction``): pressgen, Tonks,
Henderson (and its contact value), Luding.  The virial reference and the sources:
docs/hydro.md ("Equations of state of hard disks").
"""

from __future__ import annotations

import math

import numpy as np

from granlmp.analysis.theory.constants import AREA_FRACTION_CLOSE, RHO_CLOSE

#: Exact reduced virial coefficients of hard disks B_k / B_2^(k-1) (k = 3, 4, 5):
#: B3 from Tonks (1936), B4 from Rowlinson / Kratky, J. Stat. Phys. 15, 399 (1976)
#: (0.53223180); B5 from Kratky (1977) (0.33355604).
VIRIAL_REDUCED = {3: 4.0 / 3.0 - math.sqrt(3.0) / math.pi, 4: 0.5322318, 5: 0.3335560}


def _asarray(a):
    return np.asarray(a, dtype=float)


def area_fraction_from_density_ratio(density_ratio):
    """phi = (pi / (2 sqrt 3)) * rho / rho_c [dimensionless]."""
    return AREA_FRACTION_CLOSE * _asarray(density_ratio)


def pressgen_compressibility(density_ratio):
    """The paper's interpolation, eq. pressgen: P = rho T (rho_c + rho)/(rho_c - rho).

    Z = (1 + y) / (1 - y), y = rho/rho_c.  It is the ideal gas at y -> 0 and the
    free-volume limit P = 2 rho^2 T / (rho_c - rho) (eq. presshd) at y -> 1.
    In terms of z = rho_c / rho: Z = (z + 1)/(z - 1) and T = P z (z - 1) / (rho_c (z + 1)).

    Parameters
    ----------
    density_ratio : array_like, 0 <= y < 1

    Returns
    -------
    Z : ndarray; inf at and above close packing.
    """
    y = _asarray(density_ratio)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(y < 1.0, (1.0 + y) / (1.0 - y), np.inf)


def tonks_compressibility(density_ratio):
    """Tonks' formula for hard disks as the paper quotes it (Tonks, Phys. Rev. 50, 955 (1936)).

    Z = [1 + 1.814 y + 2.573 y^2] / [1 - 1.307 y^3 + 0.307 y^4], y = rho/rho_c.

    The numerator reproduces the exact B2 and B3 (2 phi = 1.8138 y and
    3.12802 phi^2 = 2.5728 y^2); the denominator equals (1 - y)(1 + y + y^2 - 0.307 y^3),
    so Z diverges as ~2.0004/(1 - y) at close packing, like eq. pressgen.  The
    paper states the two differ by less than 1.3% over the whole range
    (checked in tests/test_eos.py).

    Parameters
    ----------
    density_ratio : array_like, 0 <= y < 1
    """
    y = _asarray(density_ratio)
    num = 1.0 + 1.814 * y + 2.573 * y ** 2
    den = 1.0 - 1.307 * y ** 3 + 0.307 * y ** 4
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(y < 1.0, num / den, np.inf)


def henderson_compressibility(area_fraction):
    """Henderson's hard-disk equation of state, D. Henderson, Mol. Phys. 30, 971 (1975).

    Z = (1 + phi^2 / 8) / (1 - phi)^2.

    Its virial series 1 + 2 phi + 3.125 phi^2 + 4.25 phi^3 + ... is within 0.1% / 0.2%
    of the exact third / fourth coefficients (3.12802, 4.25786).  A fluid EOS:
    accurate to about 1% up to phi ~ 0.65; it stays finite at close packing
    (phi = 0.9069), where the true (solid) pressure diverges.

    Parameters
    ----------
    area_fraction : array_like, 0 <= phi < 1
    """
    phi = _asarray(area_fraction)
    return (1.0 + phi ** 2 / 8.0) / (1.0 - phi) ** 2


def henderson_contact_value(area_fraction):
    """Henderson's pair correlation at contact, g(d) = (1 - 7 phi/16) / (1 - phi)^2.

    Consistent with :func:`henderson_compressibility` through the virial
    theorem of hard disks Z = 1 + 2 phi g(d).

    Parameters
    ----------
    area_fraction : array_like, 0 <= phi < 1
    """
    phi = _asarray(area_fraction)
    return (1.0 - 7.0 * phi / 16.0) / (1.0 - phi) ** 2


#: Parameters of Luding's global EOS (Phys. Rev. E 63, 042201 (2001)).
LUDING_PARAMETERS = {"nu_max": AREA_FRACTION_CLOSE, "c1": -0.04, "c3": 3.25,
                     "nu_c": 0.699, "m0": 0.0111}


def luding_compressibility(area_fraction):
    """Luding's global equation of state of hard disks, fluid to solid.

    S. Luding, "Global equation of state of two-dimensional hard sphere
    systems", Phys. Rev. E 63, 042201 (2001).  With nu the area fraction:

    * low density: Z_4 = 1 + 2 nu g_4(nu), g_4 = (1 - 7 nu/16)/(1 - nu)^2 - nu^3 / (2^7 (1 - nu)^4)
      (Henderson's contact value with a fourth-order correction);
    * high density (free volume of the crystal): Z_dense = 2 nu_max / (nu_max - nu) h(nu_max - nu),
      h(x) = 1 + c1 x + c3 x^3, c1 = -0.04, c3 = 3.25, nu_max = pi / (2 sqrt 3);
    * merged with m(nu) = 1 / (1 + exp(-(nu - nu_c)/m0)), nu_c = 0.699, m0 = 0.0111:
      Z = Z_4 + m(nu) (Z_dense - Z_4).

    Checked numerically (tests/test_eos.py): the virial coefficients to fourth
    order agree with the exact ones within 0.5%, Z agrees with Henderson's within 1%
    for phi <= 0.5, and diverges as 2/(1 - phi/phi_c) at close packing.

    Parameters
    ----------
    area_fraction : array_like, 0 <= phi < nu_max

    Returns
    -------
    Z : ndarray; inf at and above close packing.
    """
    p = LUDING_PARAMETERS
    nu = _asarray(area_fraction)
    g4 = (1.0 - 7.0 * nu / 16.0) / (1.0 - nu) ** 2 - nu ** 3 / (2.0 ** 7 * (1.0 - nu) ** 4)
    z4 = 1.0 + 2.0 * nu * g4
    gap = p["nu_max"] - nu
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        h = 1.0 + p["c1"] * gap + p["c3"] * gap ** 3
        zdense = 2.0 * p["nu_max"] / gap * h
        merge = 1.0 / (1.0 + np.exp(-(nu - p["nu_c"]) / p["m0"]))
        z = z4 + merge * (zdense - z4)
    return np.where(gap > 0, z, np.inf)


#: EOS names accepted by the solver (``granlmp.analysis.theory.hydro.solve(..., eos=NAME)``),
#: each a function of the density ratio y = rho/rho_c.
EOS_BY_NAME = {
    "pressgen": pressgen_compressibility,
    "tonks": tonks_compressibility,
    "henderson": lambda y: henderson_compressibility(area_fraction_from_density_ratio(y)),
    "luding": lambda y: luding_compressibility(area_fraction_from_density_ratio(y)),
}


def compressibility_of_z(name: str, z_minus_one):
    """Z of the EOS ``name`` at z = rho_c/rho, given z - 1 (no cancellation in 1 - rho/rho_c).

    Used by the solver near close packing, where 1 - y = (z - 1)/z is formed
    exactly from z - 1 instead of by subtraction.
    """
    eps = _asarray(z_minus_one)
    z = 1.0 + eps
    y = 1.0 / z
    gap = eps / z  # 1 - y, exact
    if name == "pressgen":
        return (1.0 + y) / gap
    if name == "tonks":
        return (1.0 + 1.814 * y + 2.573 * y ** 2) / (gap * (1.0 + y + y ** 2 - 0.307 * y ** 3))
    if name == "henderson":
        return henderson_compressibility(AREA_FRACTION_CLOSE * y)
    if name == "luding":
        p = LUDING_PARAMETERS
        nu = AREA_FRACTION_CLOSE * y
        g4 = (1.0 - 7.0 * nu / 16.0) / (1.0 - nu) ** 2 - nu ** 3 / (2.0 ** 7 * (1.0 - nu) ** 4)
        z4 = 1.0 + 2.0 * nu * g4
        dgap = p["nu_max"] * gap
        zdense = 2.0 * p["nu_max"] / dgap * (1.0 + p["c1"] * dgap + p["c3"] * dgap ** 3)
        merge = 1.0 / (1.0 + np.exp(-(nu - p["nu_c"]) / p["m0"]))
        return z4 + merge * (zdense - z4)
    raise ValueError(f"eos must be one of {sorted(EOS_BY_NAME)}, got {name!r}")


def compressibility(name: str, density_ratio):
    """Z of the EOS ``name`` (one of :data:`EOS_BY_NAME`) at y = rho/rho_c."""
    try:
        fn = EOS_BY_NAME[name]
    except KeyError:
        raise ValueError(f"eos must be one of {sorted(EOS_BY_NAME)}, got {name!r}") from None
    return fn(density_ratio)


def temperature_from_pressure(pressure, density_ratio, eos: str = "pressgen"):
    """T = P / (rho Z(rho)) [energy] for P [energy/length^2] and y = rho/rho_c."""
    y = _asarray(density_ratio)
    return _asarray(pressure) / (RHO_CLOSE * y * compressibility(eos, y))


def pressure_from_temperature(temperature, density_ratio, eos: str = "pressgen"):
    """P = rho T Z(rho) [energy/length^2] for T [energy] and y = rho/rho_c."""
    y = _asarray(density_ratio)
    return _asarray(temperature) * RHO_CLOSE * y * compressibility(eos, y)
