"""The one checked reader of the measured tables in data/ (equation of state, conductivity, cooling).

A table is '#' provenance lines, a header, then comma-separated rows; :func:`read` returns the named
columns as float arrays sorted by area fraction, every value parsed, finite and in its column's range,
or raises one line naming the file, the line and the column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granlmp.errors import InputError

# Our own parser, not pandas.read_csv(comment="#"): float() per cell is exactly what the writers' repr()
# round-trips (read_csv needs float_precision="round_trip" for that), names the bad cell itself, and the
# '#' lines are kept as provenance, which read_csv drops.


@dataclass(frozen=True)
class Column:
    """A column read from a table and its allowed values: ``low`` .. ``high`` (open ends where
    ``low_open`` / ``high_open``), an integer where ``integer``."""

    name: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    integer: bool = False

    def allowed(self) -> str:
        """The allowed range in words, e.g. "(0, 0.9069)", "> 0", "[0.5, 100]", "an integer >= 2"."""
        if self.integer:
            return f"an integer >= {self.low:g}" if self.high == math.inf else f"an integer in [{self.low:g}, {self.high:g}]"
        if self.high == math.inf:
            return f"{'>' if self.low_open else '>='} {self.low:g}" if self.low > -math.inf else "a finite number"
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:.6g}{')' if self.high_open else ']'}"

    def admits(self, v: float) -> bool:
        above = v > self.low if self.low_open else v >= self.low
        below = v < self.high if self.high_open else v <= self.high
        return above and below and (not self.integer or v == int(v))


def positive(name: str, high: float = math.inf) -> Column:
    """A column of values > 0 (and <= ``high``): errors, factors."""
    return Column(name, 0.0, high, low_open=True)


@dataclass(frozen=True)
class Table:
    """The columns read (name -> float array, rows sorted by ``sort_by``) and the '#' lines."""

    columns: dict
    provenance: tuple


def read(path, columns, what: str, make: str, error=InputError, exact_header=None, min_rows: int = 2,
         sort_by: str = "area_fraction") -> Table:
    """Read the table at ``path``: the ``columns`` (:class:`Column`) by name, every cell of them parsed
    with float(), finite and allowed, the rows sorted by ``sort_by`` (distinct values).

    ``what`` names the table in messages ("measured conductivity"), ``make`` the command that makes it;
    ``exact_header`` (a tuple) demands that header; every row must have the header's number of cells.
    Raises ``error`` (an :class:`InputError`) in one line naming the file, the line and the column.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no {what} table; make it with {make}")
    lines = path.read_text().splitlines()
    provenance = tuple(line[2:] for line in lines if line.startswith("#"))
    body = [(n, line) for n, line in enumerate(lines, start=1) if line.strip() and not line.startswith("#")]
    head = body[0][1].split(",") if body else []
    names = [c.name for c in columns]
    if (exact_header is not None and tuple(head) != tuple(exact_header)) or any(c not in head for c in names):
        raise error(f"{path}: not a {what} table (columns {', '.join(exact_header or names)})")
    if len(body) - 1 < min_rows:
        raise error(f"{path}: {len(body) - 1} rows; allowed >= {min_rows} (an interpolation needs two points)")
    index = [head.index(c) for c in names]
    values = np.empty((len(body) - 1, len(columns)))
    for r, (n, line) in enumerate(body[1:]):
        cells = line.split(",")
        if len(cells) != len(head):
            raise error(f"{path}: line {n}: {len(cells)} cells; allowed {len(head)} (the header's)")
        for j, (k, col) in enumerate(zip(index, columns)):
            try:
                v = float(cells[k])
            except ValueError:
                raise error(f"{path}: line {n}, column {col.name}: {cells[k][:40]!r} is not a number") from None
            if not math.isfinite(v):
                raise error(f"{path}: line {n}, column {col.name}: {v!r} is not a finite number")
            if not col.admits(v):
                raise error(f"{path}: line {n}, column {col.name}: {v!r}; allowed {col.allowed()}")
            values[r, j] = v
    key = values[:, names.index(sort_by)]
    order = np.argsort(key)
    twice = np.diff(key[order]) <= 0.0
    if twice.any():
        raise error(f"{path}: column {sort_by}: {float(key[order][1:][twice][0])!r} appears twice")
    return Table({name: values[order, j] for j, name in enumerate(names)}, provenance)
