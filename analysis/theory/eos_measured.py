"""The exact engine's measured equation of state (data/eos_measured.csv) as a contact value and a Z.

The table (made by :mod:`granlmp.workflows.eos_table`, never fitted to a profile) gives chi(phi) with
errors at N = 1000, in the bulk 8 d from every wall.  :func:`contact_value` interpolates its pressure
beta P(phi) (monotone cubic, C1, joined to Henderson's, measured within errors there, at 0.40) and takes
chi from the virial theorem; above the table's last point it follows Luding's chi scaled to meet the last
point.  docs/hydro.md ("The measured EOS").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

from granlmp.analysis.theory import eos as _eos
from granlmp.analysis.theory import measured_table

TABLE = Path(__file__).resolve().parent / "data" / "eos_measured.csv"
COLUMNS = ("area_fraction", "area_fraction_err", "compressibility", "compressibility_err", "contact_value",
           "contact_value_err", "converged", "n_particles", "length", "width", "equilibration_time",
           "sampling_time", "seed", "scene", "cpu_time_s", "bulk_margin", "margin3_area_fraction", "margin_factor",
           "margin_factor_err", "frames")
#: the columns read, each with its allowed values (Z > 1 and chi > 0: hard disks' virial theorem)
CHECKED = (measured_table.Column("area_fraction", 0.0, _eos.AREA_FRACTION_CLOSE, low_open=True, high_open=True),
           measured_table.positive("area_fraction_err"), measured_table.Column("compressibility", 1.0, low_open=True),
           measured_table.positive("compressibility_err"), measured_table.positive("contact_value"),
           measured_table.positive("contact_value_err"), measured_table.Column("converged", 0, 1, integer=True))
#: below this area fraction the interpolant is Henderson's chi (the ratio to it is held at 1 there)
JOIN_HENDERSON = 0.40


@dataclass(frozen=True)
class MeasuredEOS:
    """The table: arrays sorted by area fraction, and its provenance lines."""

    area_fraction: np.ndarray
    area_fraction_err: np.ndarray
    compressibility: np.ndarray
    compressibility_err: np.ndarray
    contact_value: np.ndarray
    contact_value_err: np.ndarray
    converged: np.ndarray
    provenance: tuple


def read_table(path=TABLE) -> MeasuredEOS:
    """The measured table at ``path``, every value read checked (InputError, one line naming the file and
    the column, if missing or malformed)."""
    t = measured_table.read(path, CHECKED, "measured equation of state", "python -m granlmp.workflows.eos_table")
    return MeasuredEOS(*(t.columns[c] for c in COLUMNS[:7]), t.provenance)


_CACHE: dict = {}


def _interpolant(path: str):
    """(beta P d^2 spline, its error's spline, last area fraction, Luding's scale there), cached per path.

    beta P = 4 phi Z / pi is interpolated, not chi: PCHIP keeps the measured pressure monotone, so the
    closure's compressibility dP/drho stays >= 0.  Knots: Henderson's at 0.30, 0.35, 0.40, then the
    measured points above 0.40; the slope at 0.40 is Henderson's, so the join is C1.
    """
    if path in _CACHE:
        return _CACHE[path]
    t = read_table(path)
    keep = t.area_fraction > JOIN_HENDERSON
    phi_h = np.array([0.30, 0.35, JOIN_HENDERSON])
    knots = np.concatenate([phi_h, t.area_fraction[keep]])
    beta_p = np.concatenate([_beta_p_henderson(phi_h), 4.0 * t.area_fraction[keep] * t.compressibility[keep] / math.pi])
    slopes = PchipInterpolator(knots, beta_p).derivative()(knots)
    h = 1e-6
    slopes[2] = (_beta_p_henderson(JOIN_HENDERSON + h) - _beta_p_henderson(JOIN_HENDERSON - h)) / (2 * h)
    errors = np.concatenate([np.zeros(3), 4.0 * t.area_fraction[keep] * t.compressibility_err[keep] / math.pi])
    top = float(knots[-1])
    chi_top = (math.pi * beta_p[-1] / (4.0 * top) - 1.0) / (2.0 * top)
    scale = chi_top / float((_eos.luding_compressibility(top) - 1.0) / (2.0 * top))
    out = (CubicHermiteSpline(knots[2:], beta_p[2:], slopes[2:]), PchipInterpolator(knots[2:], errors[2:]), top, scale)
    _CACHE[path] = out
    return out


def _beta_p_henderson(phi):
    return 4.0 * phi * _eos.henderson_compressibility(phi) / math.pi


def contact_value(area_fraction, path=TABLE, with_error: bool = False):
    """chi(phi) of the measured table (and its interpolated error with ``with_error``).

    phi <= 0.40: Henderson's; up to the table's last point: chi = (pi beta P / (4 phi) - 1) / (2 phi) of
    the interpolated beta P; beyond it: Luding's chi times the ratio that meets the last point.
    """
    phi = np.asarray(area_fraction, dtype=float)
    beta_p, beta_p_err, top, scale = _interpolant(str(path))
    mid = np.clip(phi, JOIN_HENDERSON, top)
    chi = (math.pi * beta_p(mid) / (4.0 * mid) - 1.0) / (2.0 * mid)
    low = phi <= JOIN_HENDERSON
    if low.any():
        chi = np.where(low, _eos.henderson_contact_value(phi), chi)
    high = phi > top
    if high.any():
        with np.errstate(divide="ignore", invalid="ignore"):
            chi = np.where(high, scale * (_eos.luding_compressibility(phi) - 1.0) / (2.0 * phi), chi)
    if not with_error:
        return chi
    err = np.where(low, 0.0, math.pi * beta_p_err(mid) / (8.0 * mid * mid))
    if high.any():
        err = np.where(high, chi * float(beta_p_err(top) / beta_p(top)), err)
    return chi, err


def contact_value_of_z(z_minus_one, path=TABLE):
    """:func:`contact_value` at z = rho_c/rho = 1 + eps, beyond the table with the exact gap to close
    packing (Luding's branch diverges there)."""
    eps = np.asarray(z_minus_one, dtype=float)
    phi = _eos.AREA_FRACTION_CLOSE / (1.0 + eps)
    _, _, top, scale = _interpolant(str(path))
    chi = contact_value(np.minimum(phi, top), path)
    high = phi > top
    if not high.any():
        return chi
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.where(high, scale * (_eos.compressibility_of_z("luding", eps) - 1.0) / (2.0 * phi), chi)


def compressibility(area_fraction, path=TABLE):
    """Z = 1 + 2 phi chi(phi) of :func:`contact_value` (the virial theorem of hard disks)."""
    phi = np.asarray(area_fraction, dtype=float)
    return 1.0 + 2.0 * phi * contact_value(phi, path)


def compressibility_of_z(z_minus_one, path=TABLE):
    """Z at z = 1 + eps from :func:`contact_value_of_z`."""
    eps = np.asarray(z_minus_one, dtype=float)
    return 1.0 + 2.0 * (_eos.AREA_FRACTION_CLOSE / (1.0 + eps)) * contact_value_of_z(eps, path)
