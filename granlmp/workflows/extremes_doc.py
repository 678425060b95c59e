"""docs/extremes.md from the extremes matrix's test results.

Usage::

    GRANLMP_EXTREMES_REPORT=/tmp/extremes.json python -m pytest tests/test_extremes.py --runslow
    python -m granlmp.workflows.extremes_doc /tmp/extremes.json > docs/extremes.md

The JSON holds the matrix (every cell, its scene, which engines' cells are in the slow set)
and one outcome per cell and engine that ran: ``pass`` (completed, invariants checked),
``refused`` (the exit status and the one-line message) or ``no solution`` (the solver's
message).  Cells that did not run in that test run are listed as such.
"""

from __future__ import annotations

import sys

from granlmp.workflows.markdown import records_doc_main

ENGINES = (("reference", "reference (event-driven)"), ("lammps", "LAMMPS"), ("hydro", "granlmp.analysis.theory.hydro.solve"))


def _cell_text(o: dict | None, slow: bool) -> str:
    if o is None:
        return "not run in this test run" + (" (slow set: `--runslow`)" if slow else "")
    if o["outcome"] == "pass":
        d = o.get("details") or {}
        bits = []
        if o["engine"] == "hydro":
            bits.append(f"rho/rho_c {d['density_ratio_heated_wall']:.3g} -> {d['density_ratio_far_wall']:.3g}")
        else:
            bits.append(f"{o['wall_time_s']:.1f} s")
            if "max_overlap" in d and d["max_overlap"] is not None:
                bits.append(f"max overlap {d['max_overlap']:.2g}")
            if d.get("tc_collisions"):
                bits.append(f"TC collisions {d['tc_collisions']}")
            if "balance_deviation" in d:
                bits.append(f"balance {d['balance_deviation']:+.2f} sigma")
        return "pass (" + ", ".join(bits) + ")"
    if o["outcome"] == "refused":
        status = f"exit {o['exit_code']}: " if o.get("exit_code") is not None else "HydroError: "
        return f"refused, {status}`{o['message']}`".replace("|", "\\|")
    return f"{o['outcome']}: `{o.get('message', '')}`".replace("|", "\\|")


def render(report: dict) -> str:
    outcomes = {(o["id"], o["engine"]): o for o in report["outcomes"]}
    lines = ["# The extremes matrix", "",
             "Generated from the test results by `python -m granlmp.workflows.extremes_doc RESULTS.json` "
             "(`GRANLMP_EXTREMES_REPORT=RESULTS.json python -m pytest tests/test_extremes.py --runslow`); "
             "do not edit by hand. Each cell is a test, `tests/test_extremes.py::test_extreme_cell[ID-ENGINE]`.", "",
             "**pass**: the run completed and its invariants held: `summary.json` without NaN, status "
             "complete, N disks; no NaN or inf in any CSV or npz; the particle count from the density "
             "profile (sum of rho x bin width x W, eq. bcnorm) equal to N to 1e-9; reference: no overlap "
             "at any event (`debug_overlaps`, max overlap listed, <= 1e-8 d), energy bookkeeping exact to "
             "1e-9, nothing dissipated at r = 1; LAMMPS: no atoms lost, max overlap < 0.1 d. In the "
             "restitution row (a steady window: 40 time units after 40) also the energy balance, injected "
             "against dissipated power in units of its block error (`balance`), below Student's t at "
             "two-sided 1e-3 (5.41 for 8 blocks). **refused**: through `python -m granlmp.cli run`, the "
             "exit status (2 bad input, 3 a stopped or refused run), exactly one line on stderr, no "
             "traceback, the message checked against the expected one. Every run is a subprocess with a "
             "timeout (a hang fails the test). For the solver: `solve(N, W, L, r)` with the paper's gamma "
             "and alpha returns a finite, positive profile (heated-wall -> far-wall rho/rho_c listed) or "
             "a one-line HydroError, never NaN.", "",
             "Run lengths are tiny (a few time units; the restitution row 80): these cells test that the "
             "engines work and refuse correctly at the edges, not the physics of those states.", ""]
    rows = []
    for cell in report["matrix"]:
        if cell["row"] not in rows:
            rows.append(cell["row"])
    for row in rows:
        lines += [f"## {row}", "", "| cell | scene | " + " | ".join(name for _, name in ENGINES) + " |",
                  "| --- | --- |" + " --- |" * len(ENGINES)]
        for cell in (c for c in report["matrix"] if c["row"] == row):
            s = cell["scene"]["system"]
            run = cell["scene"]["run"]
            scene = (f"N = {s['n_particles']}, {s['length']:g} x {s['width']:g}, r = {s['restitution']:g}, "
                     f"{run['equilibration_time']:g} + {run['sampling_time']:g} time units"
                     + (f", placement {s['placement']}" if "placement" in s else ""))
            cells = [_cell_text(outcomes.get((cell["id"], e)), e in cell["slow"]) for e, _ in ENGINES]
            lines.append(f"| {cell['value']} (`{cell['id']}`) | {scene} | " + " | ".join(cells) + " |")
        lines.append("")
    n_pass = sum(o["outcome"] == "pass" for o in report["outcomes"])
    n_ref = sum(o["outcome"] == "refused" for o in report["outcomes"])
    n_all = len(report["matrix"]) * len(ENGINES)
    lines += [f"{len(report['outcomes'])} of {n_all} cells ran: {n_pass} pass, {n_ref} refused as expected, "
              f"{len(report['outcomes']) - n_pass - n_ref} other.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    return records_doc_main(argv, render, "granlmp.workflows.extremes_doc", "docs/extremes.md")


if __name__ == "__main__":
    sys.exit(main())
