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


def _bad(path, message):
    return InputError(f"{path}: {message}")


def _check(path, cols: dict) -> None:
    """Every value of the table in its range (one-line InputError naming the column and the row)."""
    for name, values in cols.items():
        for k, v in enumerate(float(x) for x in values):
            if not math.isfinite(v):
                raise _bad(path, f"{name} row {k + 1}: {v!r} is not a finite number")
            if name in ERRORS and v <= 0.0:
                raise _bad(path, f"{name} row {k + 1}: {v!r}; allowed > 0")
            if name in COUNTS and (v != int(v) or v < (2 if name.startswith("seeds") else 1)):
                least = 2 if name.startswith("seeds") else 1
                raise _bad(path, f"{name} row {k + 1}: {v!r}; allowed an integer >= {least}")
    for name, lo, hi in (("area_fraction", 0.0, CLOSE_PACKING), ("restitution", 0.0, 1.0)):
        bad = [v for v in cols[name] if not lo < v < hi]
        if bad:
            raise _bad(path, f"{name}: {float(bad[0])!r}; allowed ({lo}, {hi:.4f})")
    for name in ("effective_chi", "chi_dissipation", "chi_haff_fit", "collision_factor", "loss_factor",
                 "bulk_collision_factor", "peculiar_loss_factor", "elastic_collision_factor", "ratio_elastic", "enskog_measured", "enskog_henderson", "enskog_luding", "ratio_measured",
                 "a2_factor", "side", "margin", "nominal_area_fraction"):
        if (cols[name] <= 0.0).any():
            raise _bad(path, f"{name}: {float(cols[name][cols[name] <= 0.0][0])!r}; allowed > 0")
    phi = np.sort(cols["area_fraction"])
    if (np.diff(phi) <= 0.0).any():
        raise _bad(path, f"area_fraction: {float(phi[1:][np.diff(phi) <= 0.0][0])!r} appears twice")


def read_table(path=TABLE) -> MeasuredCooling:
    """The measured table at ``path``, every value checked (InputError, one line naming the file and the
    column, if missing or malformed)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no measured cooling table; make it with python -m granlmp.workflows.cooling_table")
    lines = path.read_text().splitlines()
    provenance = tuple(line[2:] for line in lines if line.startswith("#"))
    body = [line for line in lines if line.strip() and not line.startswith("#")]
    head = body[0].split(",") if body else []
    if tuple(head) != COLUMNS:
        raise _bad(path, f"not a measured cooling table (columns {', '.join(COLUMNS)})")
    if len(body) < 3:
        raise _bad(path, f"{len(body) - 1} rows; allowed >= 2 (an interpolation needs two points)")
    rows = []
    for k, line in enumerate(body[1:]):
        cells = line.split(",")
        if len(cells) != len(COLUMNS):
            raise _bad(path, f"row {k + 1}: {len(cells)} cells; allowed {len(COLUMNS)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise _bad(path, f"row {k + 1}: a cell is not a number: {line[:80]!r}") from None
    data = np.array(rows)
    data = data[np.argsort(data[:, 0])]
    cols = {name: data[:, j] for j, name in enumerate(COLUMNS)}
    _check(path, cols)
    return MeasuredCooling(cols, provenance)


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
