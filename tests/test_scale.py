"""benchmarks/scale.py: the scaled scene, the process-tree memory probe, and the extrapolation (rates not asserted)."""

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # the benchmarks are not installed: imported from the checkout
    sys.path.insert(0, str(REPO))

from benchmarks import scale  # noqa: E402
from granlmp.lammps.contact import time_step  # noqa: E402
from granlmp.scene import load_scene  # noqa: E402


def test_scaled_scene_keeps_area_fraction_and_aspect():
    base = load_scene(scale.BASE_SCENE)
    big = scale.scaled_scene(base, 1_000_000, 0.2, 0.05)
    assert big.system.n_particles == 1_000_000
    assert big.area_fraction == pytest.approx(base.area_fraction, rel=1e-12)
    assert big.system.length / big.system.width == pytest.approx(base.system.length / base.system.width, rel=1e-12)
    assert big.run.equilibration_time == 0.0 and big.n_samples == 4
    # the same contact model; dt is lowered to divide the sample interval into whole steps
    assert time_step(big).dt == pytest.approx(time_step(base).dt, rel=5e-3)


def test_tree_rss_counts_the_children():
    """A child holding 200 MiB: the tree's RSS grows by about that much."""
    before = scale.tree_rss(os.getpid())
    child = subprocess.Popen([sys.executable, "-c", "import sys, time; b = bytearray(200 << 20); "
                              "print('ready', flush=True); time.sleep(30)"], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        grown = scale.tree_rss(os.getpid()) - before
    finally:
        child.kill()
        child.wait()
    assert 200 << 20 <= grown < 300 << 20


def _case(engine, n, ranks, cost, rss):
    common = {"engine": engine, "n_particles": n, "ranks": ranks, "length": 1.0, "width": 1.0,
              "simulated_time": 1.0, "peak_rss_bytes": rss, "rss_bytes_per_disk": rss / n, "load_average": 1.0}
    if engine == "reference":
        return dict(common, wall_s_per_collision=cost, cpu_s_per_collision=cost, kernel_s_per_collision=cost,
                    collisions=10)
    return dict(common, loop_s_per_atom_step=cost, wall_s_per_atom_step=cost, steps=10,
                outside_loop_s_per_interval=0.5)


def test_derived_extrapolates_and_reads_amdahl():
    """Collisions = steady rate x N x run time; atom-steps = N x run time / dt; S(2) = 1.6 -> serial 0.25."""
    base = load_scene(scale.BASE_SCENE)
    results = {"anchor": {"steady_collisions_per_disk_per_time": 0.02},
               "cases": [_case("reference", 10, 1, 1e-6, 100), _case("reference", 1000, 1, 2e-6, 1090),
                         _case("lammps", 10, 1, 1.6e-7, 200), _case("lammps", 10, 2, 1e-7, 300),
                         _case("lammps", 1000, 1, 1.6e-7, 200), _case("lammps", 1000, 2, 1e-7, 3270)]}
    d = scale.derived(base, results)
    run_time = base.run.equilibration_time + base.run.sampling_time
    assert d["growth_exact_per_collision"] == pytest.approx(2.0) == d["growth_exact_per_collision_cpu"]
    assert d["marginal_bytes_per_disk"] == pytest.approx({"reference": 1.0, "lammps_2_ranks": 3.0})
    assert d["speedup_2_ranks"][1000]["loop"] == pytest.approx(1.6)
    assert d["serial_fraction_2_ranks"][1000]["loop"] == pytest.approx(0.25)
    big = d["extrapolated"][-1]
    assert big["collisions"] == pytest.approx(0.02 * 1000 * run_time)
    assert big["reference_wall_s"] == pytest.approx(big["collisions"] * 2e-6)
    assert big["atom_steps"] == pytest.approx(1000 * run_time / time_step(base).dt)
    intervals = run_time / base.run.sample_interval
    assert math.isclose(big["lammps_2_ranks_wall_s"], big["atom_steps"] * 1e-7 + 0.5 * intervals)
    results.update(derived=d, machine={"platform": "p", "cpus": 2, "load_before": [1.0], "load_after": [1.0]})
    results["anchor"].update(n_particles=1500, run_time=run_time, collisions=10, run_wall_s=1.0)
    text = scale.markdown(results)
    assert "| 1,000 | 1.60x | 1.60x | 0.25 | 0.25 |" in text and "from N = 10 to 1,000" in text
