"""Systematic errors of an extraction: the spread over a declared set of defensible analyses.

Each analysis choice is a declared *variant*; :func:`extract` gives value +- stat +- syst,
value and stat from the nominal variant, syst the half range (default) or the standard
deviation of all variants; :func:`distance` measures a reference in units of the total error.
Why the half range: docs/validation.md ("Systematic errors over declared variants").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

from granlmp.errors import InputError

SPREADS = ("half-range", "std")


class SystematicsError(InputError):
    """Bad input; ``str(err)`` is one line naming the field and the allowed values."""


@dataclass(frozen=True)
class Extraction:
    """value +- stat +- syst over declared variants.

    Attributes
    ----------
    value, stat : the nominal variant's value and statistical error
    syst : the spread of the variants (``spread``)
    nominal : label of the nominal variant
    variants : dict label -> value
    spread : "half-range" or "std"
    """

    value: float
    stat: float
    syst: float
    nominal: str
    variants: dict = field(default_factory=dict)
    spread: str = "half-range"

    @property
    def total(self) -> float:
        """(stat^2 + syst^2)^(1/2)."""
        return math.hypot(self.stat, self.syst)

    def distance(self, reference: float) -> float:
        """(value - reference) / total (see :func:`distance`)."""
        return distance(self.value, self.stat, self.syst, reference)


def _evaluate(label, variant):
    """A variant is a number, (value, stat), or a callable returning either."""
    out = variant() if callable(variant) else variant
    if isinstance(out, (tuple, list)):
        if len(out) != 2:
            raise SystematicsError(f"variants[{label!r}]: must give a value or (value, stat), got {out!r}")
        value, stat = float(out[0]), float(out[1])
    else:
        value, stat = float(out), math.nan
    if not math.isfinite(value):
        raise SystematicsError(f"variants[{label!r}]: must give a finite value, got {value!r}")
    return value, stat


def extract(variants: Mapping[str, float | tuple | Callable], nominal: str | None = None,
            stat: float | None = None, spread: str = "half-range") -> Extraction:
    """value +- stat +- syst over the declared variants (docs/validation.md, "Systematic errors over declared variants").

    Parameters
    ----------
    variants : mapping label -> value, (value, stat) or a callable returning either
        (called once each, in order)
    nominal : label of the nominal variant (default: the first)
    stat : statistical error of the nominal value, if its variant does not give one
    spread : "half-range" (default) or "std"

    Examples
    --------
    >>> e = extract({"cosh2": (0.96, 0.01), "exp": 1.20, "cosh2, dense half": 0.99})
    >>> round(e.syst, 3), e.value
    (0.12, 0.96)
    """
    if spread not in SPREADS:
        raise SystematicsError(f"spread: must be one of {list(SPREADS)}, got {spread!r}")
    if not variants:
        raise SystematicsError("variants: must declare at least one variant, got none")
    labels = list(variants)
    nominal = labels[0] if nominal is None else nominal
    if nominal not in variants:
        raise SystematicsError(f"nominal: must be one of {labels}, got {nominal!r}")
    evaluated = {label: _evaluate(label, variants[label]) for label in labels}
    values = [v for v, _ in evaluated.values()]
    value, nominal_stat = evaluated[nominal]
    stat = nominal_stat if stat is None else float(stat)
    if not (math.isfinite(stat) and stat >= 0):
        raise SystematicsError(f"stat: the nominal variant {nominal!r} needs a finite error >= 0 "
                               f"(give (value, stat) or stat=), got {stat!r}")
    if spread == "half-range":
        syst = 0.5 * (max(values) - min(values))
    else:
        if len(values) < 2:
            raise SystematicsError("variants: spread='std' needs at least 2 variants")
        mean = sum(values) / len(values)
        syst = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))
    return Extraction(value, stat, syst, nominal, {k: v for k, (v, _) in evaluated.items()}, spread)


def distance(value: float, stat: float, syst: float, reference: float) -> float:
    """(value - reference) / (stat^2 + syst^2)^(1/2): a reference in units of the total error."""
    total = math.hypot(stat, syst)
    if not total > 0:
        raise SystematicsError(f"stat, syst: need a total error > 0, got stat = {stat!r}, syst = {syst!r}")
    return (value - reference) / total
