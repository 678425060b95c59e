"""The reference benchmark's memory scan: its pieces, and the command end to end (rates not asserted);
the benchmarks as scripts of the checkout, outside the wheel."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # the benchmarks are not installed: imported from the checkout
    sys.path.insert(0, str(REPO))

from benchmarks import reference as bench  # noqa: E402
from benchmarks import reference_memory as memory  # noqa: E402
from benchmarks.reference_rates import bench_scene, new_simulation  # noqa: E402


def test_chase_cycle_visits_every_line_once():
    # every load must touch a new cache line, or the latency would be that of a smaller set
    lines = 1000
    nxt = memory.chase_cycle(lines, seed=3)
    seen, j = set(), 0
    for _ in range(lines):
        assert j % 8 == 0  # one int64 per 64-byte line
        seen.add(j)
        j = int(nxt[j])
    assert j == 0 and len(seen) == lines


def test_state_bytes_grow_with_n_and_buffers_do_not():
    rows = {}
    for n in (500, 2000):
        scene = bench_scene(n)
        rows[n] = new_simulation(scene).state_bytes()
    (g1, f1), (g2, f2) = rows[500], rows[2000]
    assert f1 == f2  # random numbers, flight buffer and counters do not depend on N
    # 11 floats + 8 ints per disk, the tree (2 entries per leaf, leaves a power of 2) and cells
    for n, g in ((500, g1), (2000, g2)):
        assert 150 <= g / n <= 300, g / n


def test_memory_scan_writes_its_table_fit_and_plot(tmp_path):
    out = tmp_path / "mem.json"
    assert bench.main(["--memory-scan", "--memory-sizes", "200", "800", "--repeat", "1",
                       "--memory-collisions", "20000", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert list(report["memory"]) == ["200", "800"]
    for row in report["memory"].values():
        assert row["load_latency_ns"] > 0 and row["collisions_per_cpu_s"] > 0
        assert np.isclose(row["ns_per_collision"], 1e9 / row["collisions_per_cpu_s"])
        assert row["tree_update_ns"] > 0 and row["pair_search_ns"] > 0
    assert np.isfinite(report["fit"]["serial_loads_per_collision"])
    md = out.with_suffix(".md").read_text()
    assert "| 800 |" in md and "Least-squares line" in md
    assert out.with_suffix(".png").stat().st_size > 10_000


def test_kernel_costs_probe_a_copy_and_leave_the_run_as_it_was():
    # the probes time the engine's own kernels; the run they measure must continue unchanged
    scene = bench_scene(400)
    sim = new_simulation(scene)
    sim.advance(5.0, 10**6)
    before = {k: np.array(v) for k, v in sim._state.items()}
    costs = memory.kernel_costs(sim, probes=20_000)
    assert costs["tree_update_ns"] > 0 and costs["pair_search_ns"] > 0
    for k, v in sim._state.items():
        assert np.array_equal(np.asarray(v), before[k]), k


def test_the_wheel_installs_no_benchmarks_package():
    """benchmarks/ are scripts of the checkout: no entry of the wheel's package list is benchmarks."""
    setuptools = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = setuptools["packages"]
    assert packages and not [p for p in packages if p == "benchmarks" or p.startswith("benchmarks.")], packages
    assert not [k for k in setuptools.get("package-dir", {}) if k.split(".")[0] == "benchmarks"]


@pytest.mark.parametrize("script", ["reference", "lammps", "scale"])
def test_each_benchmark_runs_as_a_script_from_the_checkout(script):
    """python benchmarks/NAME.py from the root: its imports of benchmarks.* resolve, and its own
    directory is off sys.path (benchmarks/lammps.py would be found as the LAMMPS module)."""
    done = subprocess.run([sys.executable, f"benchmarks/{script}.py", "--help"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"usage: python benchmarks/{script}.py")
