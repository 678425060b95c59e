"""The exact engine's measured cooling rate (data/cooling_measured.csv) as an effective contact value.

The table (made by :mod:`granlmp.workflows.cooling_table`, homogeneous cooling, never fitted to a profile)
gives zeta / (sqrt(pi) (1 - r^2) n d sqrt(T)) = the effective chi of the bulk at its area fraction, with
errors, beside Enskog's Maxwellian chi times the homogeneous cooling state's a2 factor, at one r (the
table's).  :func:`effective_chi` interpolates it in phi and refuses phi outside the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from granlmp.analysis.theory import eos as _eos
from granlmp.analysis.theory import measured_table
from granlmp.errors import InputError

TABLE = Path(__file__).resolve().parent / "data" / "cooling_measured.csv"
#: the columns in their order; every one numeric (the provenance, commit included, is in '#' lines)
COLUMNS = ("area_fraction", "area_fraction_err", "effective_chi", "effective_chi_err", "ratio_measured",
           "ratio_measured_err", "elastic_collision_factor", "elastic_collision_factor_err", "ratio_elastic",
           "ratio_elastic_err", "enskog_measured", "enskog_henderson", "enskog_luding", "a2_factor",
           "bulk_collision_factor", "bulk_collision_factor_err", "peculiar_loss_factor", "peculiar_loss_factor_err",
           "flow_share", "flow_share_err", "loss_factor", "loss_factor_err",
           "nominal_area_fraction", "chi_dissipation", "chi_dissipation_err", "chi_haff_fit", "chi_haff_fit_err",
           "estimator_difference", "estimator_difference_err", "collision_factor", "collision_factor_err",
           "restitution", "n_particles", "side", "margin", "seeds", "cpu_time_s")
#: columns that are errors (> 0) and counts (integers >= 1; seeds >= 2, so that there is a scatter)
ERRORS = tuple(c for c in COLUMNS if c.endswith("_err"))
COUNTS = ("n_particles", "seeds")
#: hard disks' close packing, pi / (2 sqrt 3): no fluid area fraction reaches it
CLOSE_PACKING = math.pi / (2.0 * math.sqrt(3.0))


@dataclass(frozen=True)
class MeasuredCooling:
    """The table: one array per column (sorted by area fraction) and the provenance lines."""

    columns: dict
    provenance: tuple

    def __getattr__(self, name):
        try:
            return self.__dict__["columns"][name]
        except KeyError:
            raise AttributeError(name) from None


#: columns whose values are > 0 (beyond the errors); the others (flow_share, estimator_difference) only finite
POSITIVE = ("effective_chi", "chi_dissipation", "chi_haff_fit", "collision_factor", "loss_factor",
            "bulk_collision_factor", "peculiar_loss_factor", "elastic_collision_factor", "ratio_elastic",
            "enskog_measured", "enskog_henderson", "enskog_luding", "ratio_measured", "a2_factor", "side", "margin",
            "nominal_area_fraction")


def _column(name: str) -> measured_table.Column:
    if name == "area_fraction":
        return measured_table.Column(name, 0.0, CLOSE_PACKING, low_open=True, high_open=True)
    if name == "restitution":
        return measured_table.Column(name, 0.0, 1.0, low_open=True, high_open=True)
    if name in COUNTS:
        return measured_table.Column(name, 2 if name == "seeds" else 1, integer=True)
    return measured_table.positive(name) if name in ERRORS or name in POSITIVE else measured_table.Column(name)


#: every column, with its allowed values
CHECKED = tuple(_column(c) for c in COLUMNS)


def read_table(path=TABLE) -> MeasuredCooling:
    """The measured table at ``path``, every value checked (InputError, one line naming the file and the
    column, if missing or malformed)."""
    t = measured_table.read(path, CHECKED, "measured cooling", "python -m granlmp.workflows.cooling_table",
                            exact_header=COLUMNS)
    return MeasuredCooling(t.columns, t.provenance)


_CACHE: dict = {}


def _interpolants(path: str):
    """(spline of effective_chi / enskog_henderson, area fractions, errors, a2 factor, ratio spline, its errors).

    The ratio to Henderson x a2 is interpolated, not chi itself: it is within 2% of 1 and smooth, where
    chi rises fivefold over the table; chi = ratio x Henderson's chi x a2."""
    if path not in _CACHE:
        t = read_table(path)
        phi = t.area_fraction
        _CACHE[path] = (PchipInterpolator(phi, t.effective_chi / t.enskog_henderson), phi, t.effective_chi_err,
                        float(np.mean(t.a2_factor)), PchipInterpolator(phi, t.ratio_measured), t.ratio_measured_err)
    return _CACHE[path]


def _inside(phi, knots, path):
    lo, hi = float(knots[0]), float(knots[-1])
    outside = phi[~((phi >= lo) & (phi <= hi))]
    if outside.size:
        raise InputError(f"area_fraction: {float(outside.flat[0])!r} outside the measured cooling table "
                         f"({path}); allowed [{lo:.4f}, {hi:.4f}]")


def effective_chi(area_fraction, path=TABLE, with_error: bool = False):
    """zeta / (sqrt(pi) (1 - r^2) n d sqrt(T)) at ``area_fraction`` [dimensionless], from the table
    (its ratio to Henderson's chi x a2, monotone cubic in phi; the error linearly between the two nearest
    points).

    Refuses (InputError naming area_fraction and the allowed range) any phi outside the table.
    """
    phi = np.asarray(area_fraction, dtype=float)
    spline, knots, errors, factor, _, _ = _interpolants(str(path))
    _inside(phi, knots, path)
    chi = spline(phi) * _eos.henderson_contact_value(phi) * factor
    return (chi, np.interp(phi, knots, errors)) if with_error else chi


def ratio_to_enskog(area_fraction, path=TABLE, with_error: bool = False):
    """Measured effective chi over Enskog's (measured contact value x the a2 factor) at ``area_fraction``."""
    phi = np.asarray(area_fraction, dtype=float)
    _, knots, _, _, spline, errors = _interpolants(str(path))
    _inside(phi, knots, path)
    ratio = spline(phi)
    return (ratio, np.interp(phi, knots, errors)) if with_error else ratio
