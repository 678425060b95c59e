"""The peer benchmark (benchmarks/peer_edmd.py) without the peer: its parser and its no-peer path.

tests/data/edmd_output.txt is a real standard output of Graphical-EDMD (Syrocco/Graphical-EDMD,
commit 6adee80, built with its Makefile's ``make``), recorded with
``OMP_NUM_THREADS=1 ./a.out -N 1000 --phi 0.3 --sizeratio 1 --xs 0 -t 200``: ANSI colours and
carriage returns as the peer wrote them.
"""

import json
import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # the benchmarks are not installed: imported from the checkout
    sys.path.insert(0, str(REPO))

from benchmarks import peer_edmd  # noqa: E402
from benchmarks.peer_edmd import main, parse_peer_output  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"


def _recorded() -> str:
    with open(DATA / "edmd_output.txt", encoding="utf-8", newline="") as fh:  # its carriage returns kept
        return fh.read()


def test_parser_reads_the_recorded_peer_output():
    out = parse_peer_output(_recorded())
    # the settings the benchmark asks for: elastic, monodisperse, periodic, no thermostat
    assert out["settings"] == {"BOUNDARY CONDITIONS": "PERIODICS", "THERMOSTAT": "OFF", "DISSIPATION": "OFF",
                               "COLLISION ENERGY INPUT": "NONE", "BOX SHAPE": "SQUARE"}
    assert out["n"] == 1000 and out["restitution"] == 1.0 and out["size_ratio"] == 1.0
    assert out["area_fraction"] == 0.3
    # radius-1 disks: the square box's side is sqrt(pi N / phi), printed to 3 decimals
    assert out["length"] == pytest.approx(math.sqrt(math.pi * 1000 / 0.3), abs=5e-4)
    # the three progress records as printed (3 significant digits), the last one the result
    assert [(r["time"], r["collisions"]) for r in out["records"]] == [(11.0, 591), (111.0, 60600), (210.0, 120000)]
    assert out["collisions"] == 120000 and out["simulated_time"] == 210.0
    # elastic: the energy per disk is the same at every record
    assert len({r["energy_per_disk"] for r in out["records"]}) == 1
    assert out["energy_per_disk"] == pytest.approx(0.23895814)


def test_parser_refuses_text_without_a_progress_record():
    header_only = _recorded().split("\r")[0]
    with pytest.raises(ValueError, match="no progress record"):
        parse_peer_output(header_only)


def test_without_a_peer_it_says_so_and_still_times_our_kernel(tmp_path, capsys):
    out = tmp_path / "peer"
    assert main(["--n", "50", "--rounds", "1", "--min-collisions", "5000", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[0].startswith("peer comparison skipped") and "make" in printed
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["peer"] is None and len(report["runs"]) == 1
    row = report["runs"][0]
    assert "peer" not in row and "ratio_cpu" not in row
    assert row["ours"]["collisions"] >= 5000 and row["ours"]["collisions_per_cpu_s"] > 0
    assert "not given" in out.with_suffix(".md").read_text()


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["--peer", str(tmp_path / "none"), "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.strip() == f"--peer: not an executable file: {tmp_path / 'none'}"
    assert main(["--n", "1", "--out", str(tmp_path / "x")]) == 2
    assert "--n: comma-separated integers >= 2" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_markdown_ratios_come_from_the_rows():
    row = {"round": 1, "n": 10, "ours": {"collisions_per_cpu_s": 3.0, "collisions_per_s": 2.0},
           "peer": {"collisions_per_cpu_s": 2.0, "collisions_per_s": 4.0}, "ratio_cpu": 1.5, "ratio_wall": 0.5}
    m = {"platform": "p", "cpus": 2, "load_average": [1, 1, 1]}
    report = {"area_fraction": 0.3, "rounds": 1, "sizes": [10], "machine_before": m, "machine_after": m,
              "peer": {"path": "a.out", "sha256": "0" * 64}, "runs": [row]}
    text = peer_edmd.markdown(report)
    assert "| 1 | 10 | 3 | 2 | 2 | 4 | 1.50 | 0.50 |" in text
    assert "ours over the peer 1.50-1.50 per CPU second, 0.50-0.50 per wall second" in text


def test_a_peer_run_is_parsed_and_checked_against_the_gas_asked(tmp_path):
    """A stand-in peer that prints the recorded output: run, parsed, timed, and refused on another N."""
    fake = tmp_path / "a.out"
    fake.write_text(f"#!/bin/sh\ncat '{DATA / 'edmd_output.txt'}'\nexit 1\n")  # the real peer exits 1
    fake.chmod(0o755)
    run = peer_edmd.run_peer(fake, 1000, 200.0)
    assert run["collisions"] == 120000 and run["returncode"] == 1
    assert run["command"][1:3] == ["-N", "1000"] and run["wall_s"] > 0 and run["cpu_s"] >= 0
    with pytest.raises(RuntimeError, match="another gas"):
        peer_edmd.run_peer(fake, 500, 200.0)
