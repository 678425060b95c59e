"""The memory benchmark (benchmarks/memory.py) without its runs: the parsers, the slope, the
child's peak as GNU time measures it, and the no-peer path of the command (the benchmark stubbed)."""

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # the benchmarks are not installed: imported from the checkout
    sys.path.insert(0, str(REPO))

from benchmarks import memory  # noqa: E402

MIB = 2 ** 20


def test_slope_fit_recovers_a_line_and_the_marginal_steps():
    ns = [1000, 10_000, 100_000, 1_000_000]
    line = memory.slope_fit(ns, [50e6 + 700 * n for n in ns])
    assert line["slope_bytes_per_disk"] == pytest.approx(700, rel=1e-12)
    assert line["intercept_bytes"] == pytest.approx(50e6, rel=1e-12)
    assert [m["bytes_per_disk"] for m in line["marginal"]] == pytest.approx([700] * 3, rel=1e-12)
    # unsorted input, a bend at 10^5: the marginals follow the sizes in order, the slope is between them
    bent = memory.slope_fit([100_000, 1000, 10_000], [50e6 + 900 * 100_000, 50e6 + 100 * 1000, 50e6 + 100 * 10_000])
    assert [(m["n_from"], m["n_to"]) for m in bent["marginal"]] == [(1000, 10_000), (10_000, 100_000)]
    assert bent["marginal"][0]["bytes_per_disk"] == pytest.approx(100)
    assert bent["marginal"][1]["bytes_per_disk"] == pytest.approx((900 * 100_000 - 100 * 10_000) / 90_000)
    assert 100 < bent["slope_bytes_per_disk"] < bent["marginal"][1]["bytes_per_disk"]
    with pytest.raises(ValueError, match="two distinct sizes"):
        memory.slope_fit([1000, 1000], [1.0, 2.0])


def test_sizes_and_the_gnu_time_record_are_parsed():
    assert memory.parse_sizes("1e4,1e5,1e6") == [10_000, 100_000, 1_000_000]
    assert memory.parse_sizes("2000, 3e3") == [2000, 3000]
    for bad in ("", "1", "2.5", "1e4,x", "nan", "-1e4"):
        with pytest.raises(Exception, match="--sizes: comma-separated integers >= 2"):
            memory.parse_sizes(bad)
    # the peer exits 1 when done: GNU time says so first, then writes the record
    text = "Command exited with non-zero status 1\nGRANLMP_MEM 5944 0.05 0.03 0.01 1\n"
    assert memory.parse_time_output(text) == {"max_rss_bytes": 5944 * 1024, "wall_s": 0.05,
                                              "cpu_s": pytest.approx(0.04), "exit_status": 1}
    with pytest.raises(ValueError, match="GRANLMP_MEM"):
        memory.parse_time_output("Command terminated by signal 9\n")


@pytest.mark.skipif(not os.access(memory.GNU_TIME, os.X_OK), reason="needs GNU time at /usr/bin/time")
def test_measure_reports_the_child_peak_not_the_parents(tmp_path):
    ballast = np.ones(200 * MIB // 8)  # this process: over 200 MiB resident
    ballast[::512] += 1.0
    small = memory.measure(["true"], tmp_path / "true")
    # a direct child's ru_maxrss would start at this process's high-water mark (over 200 MiB)
    assert small["max_rss_bytes"] < 20 * MIB and small["exit_status"] == 0
    big = memory.measure([sys.executable, "-c", "b = bytearray(150 * 2**20)"], tmp_path / "big")
    empty = memory.measure([sys.executable, "-c", "pass"], tmp_path / "empty")
    # the 150 MiB the child touched, on top of its interpreter (to within a few MiB of allocator slack)
    assert big["max_rss_bytes"] - empty["max_rss_bytes"] == pytest.approx(150 * MIB, abs=8 * MIB)
    assert ballast.sum() > 0


def _fake_report(sizes):
    rows = {str(n): {"max_rss_bytes": 100 * MIB + 500 * n, "processes": 1, "process_names": ["python"]}
            for n in sizes}
    api = {str(n): dict(rows[str(n)], child={
        "arrays": {"rx": 8 * n, "tree": 16 * n, "urand": 4096}, "state_grow_bytes": 24 * n, "state_fixed_bytes": 4096,
        "imported": {"VmRSS": 90 * MIB}, "built": {"VmRSS": 95 * MIB, "VmHWM": 96 * MIB},
        "after_run": {"VmRSS": 97 * MIB}, "collisions": 2 * n}) for n in sizes}
    cases = {"exact_api": api, "lammps_run": rows}
    machine = {"platform": "test", "cpus": 2, "load_average": [0.5, 0.5, 0.5]}
    return {"area_fraction": 0.3, "sizes": sizes, "baseline_n": sizes[0], "machine_before": machine,
            "machine_after": machine, "memory_bytes": 8 * 2 ** 30, "peer": None,
            "times": {"exact": 2.0, "lammps": 0.14, "peer": 2.0},
            "baselines": {k: {"max_rss_bytes": 10 * MIB} for k in memory.BASELINES},
            "cases": {k: {"label": memory.CASES[k], "by_n": v,
                          "fit": memory.slope_fit(sizes, [v[str(n)]["max_rss_bytes"] for n in sizes])}
                      for k, v in cases.items()}}


def test_without_peer_it_says_so_and_writes_both_files(tmp_path, monkeypatch, capsys):
    called = {}

    def stub(sizes, peer, keep=None):  # no runs: the report the benchmark would return
        called.update(sizes=sizes, peer=peer)
        return _fake_report(sorted({memory.BASELINE_N, *sizes}))
    monkeypatch.setattr(memory, "benchmark", stub)
    out = tmp_path / "res" / "memory"
    assert memory.main(["--sizes", "1e4", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert called == {"sizes": [10_000], "peer": None}
    assert printed.splitlines()[0] == memory.PEER_SKIPPED and "no --peer given" in printed
    assert "git clone https://github.com/Syrocco/Graphical-EDMD" in printed
    md = (out.with_suffix(".md")).read_text()
    assert "The peer was skipped: no --peer given" in md
    # 100 MiB + 500 B x N: 500 B/disk of slope, and the per-disk total at N = 10^4
    assert "| 500 B/disk + 100.0 MiB |" in md and f"({(100 * MIB + 500 * 10_000) / 10_000:,.0f} B/disk)" in md
    assert "24 B/disk in the arrays that grow with N" in md
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["cases"]["lammps_run"]["fit"]["slope_bytes_per_disk"] == pytest.approx(500)
    assert sorted(p.name for p in out.parent.iterdir()) == ["memory.json", "memory.md"]  # no temporary left
    # --rederive: the same page again from the JSON alone (the stubbed benchmark is not called again)
    called.clear()
    out.with_suffix(".md").unlink()
    assert memory.main(["--rederive", "--out", str(out)]) == 0
    assert out.with_suffix(".md").read_text() == md and called == {}


def test_bad_arguments_are_refused_in_one_line(tmp_path, capsys):
    assert memory.main(["--peer", str(tmp_path / "missing"), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"--peer: not an executable file: {tmp_path / 'missing'}"]
    assert memory.main(["--sizes", "1", "--out", str(tmp_path / "m")]) == 2
    assert "--sizes: comma-separated integers >= 2" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
