"""The exact engine's measured thermal conductivity (data/conductivity_measured.csv) as kappa / kappa_0(phi).

The table (made by :mod:`granlmp.workflows.conductivity_table`, Fourier's law between two thermal walls,
never fitted to a profile) holds the factor kappa / kappa_0 with errors at its boxes' size (2D transport
coefficients grow logarithmically with the system: long-time tails).  :func:`conductivity_factor`
interpolates it smoothly in phi (monotone cubic), or its ratio to a reference factor (Enskog's, from
:mod:`granlmp.analysis.theory.enskog`, which uses this module); outside the table it refuses.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from granlmp.analysis.theory import measured_table
from granlmp.errors import InputError

TABLE = Path(__file__).resolve().parent / "data" / "conductivity_measured.csv"
COLUMNS = ("area_fraction", "area_fraction_err", "conductivity_factor", "conductivity_factor_err",
           "temperature", "temperature_err", "enskog_factor", "factor_block_err", "factor_seed_err", "seed_chi2",
           "heat_flux", "heat_flux_err", "heat_flux_hot", "heat_flux_far", "gradient", "gradient_err",
           "central_from", "central_to", "n_seeds", "n_particles", "length", "width", "far_wall_temperature",
           "equilibration_time", "sampling_time", "seeds", "scene", "cpu_time_s", "side_wall_ratio", "bulk_margin")
#: the columns read and checked: (name, lowest, highest) allowed
CHECKED = (("area_fraction", 0.0, 0.75), ("area_fraction_err", 0.0, 0.05), ("conductivity_factor", 0.5, 100.0),
           ("conductivity_factor_err", 0.0, 50.0), ("temperature", 0.0, 2.0), ("temperature_err", 0.0, 1.0),
           ("enskog_factor", 0.5, 100.0))
#: the same as :class:`measured_table.Column`: errors > 0 but the area fraction's (>= 0)
_COLUMNS = tuple(measured_table.Column(c, lo, hi, low_open=c.endswith("_err") and c != "area_fraction_err")
                 for c, lo, hi in CHECKED)


class TableError(InputError):
    """A missing or malformed measured conductivity table (one line naming the file and the column)."""


@dataclass(frozen=True)
class MeasuredConductivity:
    """The table: arrays sorted by area fraction, and its provenance lines."""

    area_fraction: np.ndarray
    area_fraction_err: np.ndarray
    conductivity_factor: np.ndarray
    conductivity_factor_err: np.ndarray
    temperature: np.ndarray
    temperature_err: np.ndarray
    enskog_factor: np.ndarray
    provenance: tuple


def read_table(path=TABLE) -> MeasuredConductivity:
    """The measured table at ``path``, every checked value finite and in range (TableError otherwise)."""
    t = measured_table.read(path, _COLUMNS, "measured conductivity",
                            "python -m granlmp.workflows.conductivity_table", error=TableError)
    return MeasuredConductivity(*(t.columns[c] for c, _, _ in CHECKED), t.provenance)


_CACHE: dict = {}


def _interpolant(path: str):
    """(factor spline, ratio-to-Enskog spline, relative error spline, lowest phi, highest phi), per path."""
    if path not in _CACHE:
        t = read_table(path)
        phi = t.area_fraction
        _CACHE[path] = (PchipInterpolator(phi, t.conductivity_factor),
                        PchipInterpolator(phi, t.conductivity_factor / t.enskog_factor),
                        PchipInterpolator(phi, t.conductivity_factor_err / t.conductivity_factor),
                        float(phi[0]), float(phi[-1]))
    return _CACHE[path]


def range_of_table(path=TABLE) -> tuple[float, float]:
    """(lowest, highest) area fraction of the table."""
    return _interpolant(str(path))[3:]


def _inside(area_fraction, path) -> np.ndarray:
    lo, hi = range_of_table(path)
    phi = np.asarray(area_fraction, dtype=float)
    if not np.all(np.isfinite(phi)) or np.any(phi < lo) or np.any(phi > hi):
        bad = phi[~((phi >= lo) & (phi <= hi))].ravel()
        raise TableError(f"area fraction {float(bad[0]) if bad.size else float('nan')!r} is outside the measured "
                         f"conductivity table; allowed [{lo:.4f}, {hi:.4f}] ({path})")
    return phi


def ratio_to_enskog(area_fraction, path=TABLE, with_error: bool = False):
    """The measured factor over the table's Enskog factor (measured contact value), monotone cubic (PCHIP)
    in phi between the table's points, with its error.  TableError outside the table."""
    phi = _inside(area_fraction, path)
    _, ratio, rel, _, _ = _interpolant(str(path))
    r = ratio(phi)
    return (r, r * rel(phi)) if with_error else r


def conductivity_factor(area_fraction, path=TABLE, with_error: bool = False, reference=None):
    """kappa / kappa_0 measured at any phi inside the table (TableError outside): a monotone cubic (PCHIP)
    through the points, or with ``reference`` (a function of phi: Enskog's factor with the measured
    contact value) :func:`ratio_to_enskog` times it, smooth where the reference is.  With ``with_error``
    also its error (the relative error interpolated the same way)."""
    phi = _inside(area_fraction, path)
    factor, _, rel, _, _ = _interpolant(str(path))
    f = factor(phi) if reference is None else ratio_to_enskog(phi, path) * reference(phi)
    return (f, f * rel(phi)) if with_error else f
