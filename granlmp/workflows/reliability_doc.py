"""docs/reliability.md from the reliability tests' records.

Usage::

    GRANLMP_RELIABILITY_REPORT=/tmp/reliability.json python -m pytest tests/test_reliability.py \
        tests/test_reliability_limits.py
    python -m granlmp.workflows.reliability_doc /tmp/reliability.json > docs/reliability.md

(``make reliability-doc`` does both.)  The JSON holds one record per case that ran: its
group (the numbered sections below), what was tried, the command, the exit status and
the one line on stderr (or what the case checks instead when there is none).  Paths of the
test's temporary directories are written as DIR, RUN and the like.
"""

from __future__ import annotations

import sys

from granlmp.workflows.markdown import records_doc_main

GROUPS = {
    1: ("Two writers into one run directory",
        "`granlmp run` takes `run.lock` in the run directory (created with O_CREAT | O_EXCL; pid, host, "
        "start time) before it writes anything and removes it however the run ends. A lock whose process "
        "is gone on this host is taken over, with a note; any other is a refusal."),
    2: ("What a run directory holds",
        "`manifest.json` (engine, sha256 of the resolved scene, granlmp version, creation time) is written "
        "when a run starts. A directory holding another run, files without a manifest or files granlmp did "
        "not write is refused; `--overwrite` removes only the files the manifest lists with their SHA-256 "
        "(and never anything else); the same scene into its own complete directory runs nothing."),
    3: ("`--resume` from the manifest",
        "`granlmp run --resume --out DIR` takes the engine and the scene from the directory."),
    4: ("`granlmp fit` and `granlmp solve`: what they read and what they replace",
        "fit refuses a run directory that is not complete, whose summary disagrees with its scene or "
        "manifest, or whose profiles.csv is not one numeric row per bin; neither command replaces "
        "anything but a regular file."),
    5: ("Bounds before allocation, scene paths, overrides",
        "What a run would allocate (disks, box area, time-series rows, profile and velocity bins) is "
        "checked against half of the machine's memory at validation; the trajectory and time series "
        "against the free space of `--out` before the run; the solver's grid against 10^6 points. A scene "
        "path is read only if it is a regular file of at most 1 MiB. `--set` overrides are applied before "
        "the scene is validated."),
    6: ("Scene names", "A name is 1-64 characters of A-Z a-z 0-9 . _ - +, starting with a letter or a digit."),
    7: ("File-system errors",
        "One line naming the path: exit 3 for a run that could not write (and a full disk for any "
        "command), 2 for a path that cannot be used."),
    8: ("The installed wheel", "The package works installed, away from the checkout."),
    9: ("Forged checkpoints",
        "A checkpoint whose checksum was recomputed by whoever edited it is data to check, not to trust: "
        "the event calendar's tree is rebuilt, every index array is checked against its bounds and the "
        "cell lists walked before any kernel sees them; the physics is the scene's (stored parameters "
        "that differ are refused); positions finite, inside the box and their cells, no overlap, velocities "
        "and time finite. Member sizes are read from the zip's central directory and array shapes from their "
        "headers, and refused past a bound from the scene before anything is inflated."),
    10: ("Writes at a limit, links, what `--overwrite` removes, stops, trees, Unicode",
         "The time series is rewritten through a temporary file and checked for gaps on resume; no run file "
         "is written through a symbolic link; `--overwrite` removes what the manifest lists with the same "
         "SHA-256 and refuses anything else; `granlmp.open_run(DIR, verify=True)` checks a complete run's "
         "files against the manifest; a signal is honoured within a second whatever the sample interval; "
         "JSON and TOML nest at most 64 deep."),
    11: ("Limits: --jobs, scheduler files, fit inputs, numbers, resource limits, LAMMPS checkpoints",
         "`--jobs` is at most 4 x the machine's cores (and, for `--scheduler dask`, the open-file limit over 16 "
         "per worker); a scheduler file is a JSON object with an address; the profiles a fit reads are "
         "refused outside what a run can hold (a bin's density at most all N disks in it) before any fit; a "
         "number is never read with Python's underscores outside TOML; a run under an address-space or "
         "file-size limit ends in one line and releases its lock; every float of a LAMMPS checkpoint is "
         "checked, and its time series' rows up to the checkpoint must all be there, as for the exact "
         "engine (tests/test_reliability_limits.py)."),
}


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render(report: dict) -> str:
    lines = ["# Reliability: what was tried and what each attempt gets", "",
             "Generated from the test results by `python -m granlmp.workflows.reliability_doc RESULTS.json` "
             "(`GRANLMP_RELIABILITY_REPORT=RESULTS.json python -m pytest tests/test_reliability.py`, or "
             "`make reliability-doc`); do not edit by hand. Every row is a case of `tests/test_reliability.py` (groups 1-10) or "
             "`tests/test_reliability_limits.py` (group 11) through the real command line: the exit status, and "
             "stderr, which is exactly one line and never "
             "a traceback (a row whose stderr is empty says what the test checks instead). Exit status: 0 "
             "success, 2 bad input (a scene key, an argument, a path), 3 a run that stopped, was refused or "
             "could not write, 130 interrupted. Limits that depend on the machine are those of the machine "
             "that ran the tests.", ""]
    records = report["records"]
    for group, (title, text) in GROUPS.items():
        rows = [r for r in records if r["group"] == group]
        lines += [f"## {group}. {title}", "", text, ""]
        if not rows:
            lines += ["(not run in this session)", ""]
            continue
        lines += ["| case | command | exit | message |", "| --- | --- | --- | --- |"]
        lines += [f"| {_cell(r['case'])} | `{_cell(r['command'])}` | {r['exit']} | `{_cell(r['message'])}` |"
                  for r in rows]
        lines.append("")
    lines += [f"{len(records)} cases.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    return records_doc_main(argv, render, "granlmp.workflows.reliability_doc", "docs/reliability.md")


if __name__ == "__main__":
    sys.exit(main())
