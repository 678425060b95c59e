import pytest
"""The reference benchmark's run-speed section end to end, on short scenes (rates not asserted)."""

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # the benchmarks are not installed: imported from the checkout
    sys.path.insert(0, str(REPO))

from benchmarks import reference as bench  # noqa: E402


@pytest.mark.slow  # 44 s of real runs; the other benchmark paths (memory scan, kernel probes, scripts) stay in the default run (tests/test_bench.py)
def test_run_speed_writes_both_scenes_side_by_side(tmp_path):
    out = tmp_path / "run_speed.json"
    assert bench.main(["--run-speed", "--run-repeat", "1", "--run-time-scale", "0.02", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert list(report["scenes"]) == ["n1000", "demo"]
    for label, row in report["scenes"].items():
        # the run and the kernel alone did the same events: the same trajectory
        assert row["same_events"] and row["collisions"] > 1000, label
        assert row["kernel_collisions_per_s"] > 0 and row["run_collisions_per_s"] > 0
        assert np.isclose(row["run_over_kernel"], row["run_collisions_per_s"] / row["kernel_collisions_per_s"])
        parts = row["breakdown_s"]
        whole = sum(v for k, v in parts.items() if not k.startswith("  "))
        assert np.isclose(whole, row["process_wall_s"]), label  # the parts add up to the process
        assert row["stop_costs_us"]["sample_us"] > 0
        # the floor of a numba process, measured beside each run
        assert len(row["numba_floor_repeats_s"]) == 1 and 0 < row["numba_floor_s"] < row["process_wall_s"] * 10
    assert report["scenes"]["demo"]["velocity_histograms"] and not report["scenes"]["n1000"]["mean_free_path"]
    su = report["start_up"]
    assert su["imports_s"] > 0 and "scipy.stats" not in su["heavy_modules_of_a_run"]
    md = out.with_suffix(".md").read_text()
    assert "| n1000 (N = 1000" in md and "| demo (N = 110" in md and "start and exit" in md
    assert "a minimal numba program" in md and "beyond it" in md
