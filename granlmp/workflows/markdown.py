"""Cells and rows of the markdown tables the workflows write (validate, reproduce, tradeoff), and the
command line of the docs generated from a test run's records (docs/extremes.md, docs/reliability.md)."""

from __future__ import annotations

import json
import math
import sys


def fmt_cell(value, spec: str = ".3g") -> str:
    """A number for a report table cell; an empty cell for None, NaN and inf."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return format(value, spec)


def fmt_pct(value) -> str:
    """A fraction as a percentage with two decimals (0.0123 -> "1.23%"); empty for None, NaN, inf."""
    return "" if value is None or not math.isfinite(value) else f"{100 * value:.2f}%"


def or_not_tracked(value) -> str:
    """A summary value for a table cell; "not tracked" for null."""
    return "not tracked" if value is None else str(value)


def table_head(*columns: str) -> list[str]:
    """The header row and the separator row of a markdown table."""
    return ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]


def records_doc_main(argv, render, module: str, doc: str) -> int:
    """``python -m MODULE RESULTS.json > DOC``: the markdown ``render(records)`` of a test run's
    JSON records to stdout; 2 with a usage line for other arguments."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(f"usage: python -m {module} RESULTS.json > {doc}", file=sys.stderr)
        return 2
    with open(argv[0]) as fh:
        sys.stdout.write(render(json.load(fh)))
    return 0
