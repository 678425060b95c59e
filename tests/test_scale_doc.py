"""docs/scale.md is generated (benchmarks/scale_doc.py): its numbers are the computed ones, its
measurement-dependent sentences follow the measurement, and the committed page is what the
generator makes from the committed benchmarks/results/scale.json."""

import json
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # the benchmarks are not installed: imported from the checkout
    sys.path.insert(0, str(REPO))

from benchmarks import scale, scale_doc  # noqa: E402
from granlmp.scene import load_scene  # noqa: E402
RESULTS = REPO / "benchmarks" / "results"


def _case(engine, n, ranks, cost, rss, load=1.0, outside=0.5):
    common = {"engine": engine, "n_particles": n, "ranks": ranks, "length": 300.0, "width": 20.0,
              "process_wall_s": 12.0, "run_wall_s": 2.0, "peak_rss_bytes": rss, "rss_bytes_per_disk": rss / n,
              "load_average": load}
    if engine == "reference":
        return dict(common, simulated_time=100.0, wall_s_per_collision=cost, cpu_s_per_collision=cost / 2,
                    kernel_s_per_collision=cost, collisions=2 * n, collisions_per_disk_per_time=0.02)
    return dict(common, simulated_time=0.2, loop_s_per_atom_step=cost, wall_s_per_atom_step=1.25 * cost, steps=400,
                outside_loop_s_per_interval=outside)


def _results(load=1.0, small_2_rank=1e-7, large_2_rank=1e-7):
    """N = 100 and 10^4: the exact engine 2 -> 6 µs per collision (CPU half of it), LAMMPS 160 ns on 1 rank."""
    base = load_scene(scale.BASE_SCENE)
    mib = 2**20
    results = {
        "machine": {"platform": "p", "cpus": 2, "load_before": [load], "load_after": [0.5]},
        "base_scene": "inputs/scenes/fig5to9.toml", "script_wall_s": 600.0,
        "anchor": {"n_particles": 1500, "run_time": 60000.0, "collisions": 2_000_000, "run_wall_s": 10.0,
                   "steady_collisions_per_disk_per_time": 0.02},
        "cases": [_case("reference", 100, 1, 2e-6, 100 * mib), _case("lammps", 100, 1, 1.6e-7, 50 * mib),
                  _case("lammps", 100, 2, small_2_rank, 60 * mib),
                  _case("reference", 10_000, 1, 6e-6, 100 * mib + 9_900_000),
                  _case("lammps", 10_000, 1, 1.6e-7, 50 * mib + 19_800_000),
                  _case("lammps", 10_000, 2, large_2_rank, 60 * mib + 29_700_000, outside=0.25)]}
    results["derived"] = json.loads(json.dumps(scale.derived(base, results)))  # as read back from scale.json
    return base, results


def _page(results, base, **neighbours):
    return scale_doc.page(base, results, exact_interval=5.0, lammps_interval=0.05, rss_sample_s=0.1, **neighbours)


def test_the_numbers_are_the_computed_ones():
    base, results = _results()
    text = _page(results, base)
    d = results["derived"]
    assert "| exact engine, CPU per collision | 1 µs | 3 µs | 3.0x |" in text
    assert "| exact engine, wall per collision (the run loop) | 2 µs | 6 µs | 3.0x |" in text
    assert "| 1 kB per added disk |" in text and "| 3 kB per added disk |" in text  # 9.9 MB / 9900 disks, ...
    assert "| LAMMPS 2 ranks, wall per atom-step (loop) | 100 ns | 100 ns | 1.0x |" in text
    for e in d["extrapolated"]:
        assert (f"| {scale_doc.duration(e['reference_wall_s'])} ({scale_doc.duration(e['reference_cpu_s'])}) "
                f"| {scale_doc.duration(e['lammps_1_rank_wall_s'])} | {scale_doc.duration(e['lammps_2_ranks_wall_s'])} |"
                in text)
    big = d["extrapolated"][-1]
    # Amdahl from rank 0's time between intervals: the smaller of 0.5 s (1 rank) and 0.25 s (2 ranks)
    steps = d["run_time"] / big["intervals"] / d["timestep"]
    loop = 1.6e-7 * 10_000 * steps
    s = 0.25 / (0.25 + loop)
    assert f"= {scale_doc.sci(s, 2)} caps the speed-up at about {scale_doc.about(1 / s)} ranks" in text
    assert f"{big['intervals']:.0f} intervals = {scale_doc.duration(0.25 * big['intervals'])} of the run" in text
    loop_p = big["atom_steps"] / (scale_doc.CLUSTER_RANKS * 1e7 / 2)
    assert f"take {scale_doc.duration(loop_p)} of loop" in text
    assert f"about {scale_doc.sci(300 * 20 / 0.65**2, 2)} bins" in text
    assert "1.60x on the loop" in text and "above 2 because" not in text  # S(2) = 1.6: no cache reading
    assert "the 1.60x speed-up at 10^4 is above 2" not in text
    assert "reference.md" not in text  # no reference.json: its sentence is left out


def test_the_load_warning_only_above_the_threshold():
    base, idle = _results(load=scale_doc.LOAD_SHARED)
    assert "**The machine was shared**" not in _page(idle, base)
    assert f"at or below {scale_doc.LOAD_SHARED:g}" in _page(idle, base)
    base, shared = _results(load=scale_doc.LOAD_SHARED + 0.1)
    text = _page(shared, base)
    assert "**The machine was shared**" in text and f"above {scale_doc.LOAD_SHARED:g}, the threshold" in text


def test_a_slower_2_rank_run_is_read_as_load_and_a_speed_up_above_2_as_caches():
    base, results = _results(small_2_rank=2e-7, large_2_rank=7e-8)
    text = _page(results, base)
    assert "(slower than 1 rank: the load)" in text and "at 10^2 slower than 1 rank, which is the load" in text
    assert "2.29x speed-up at 10^4 is above 2" in text and "above 2 because each rank's half" in text
    base, results = _results()
    assert "the load)" not in _page(results, base)


def test_the_neighbouring_benchmarks_are_quoted_when_present():
    base, results = _results()
    reference = {"steady_n1000_compiled": {"wall_s": 0.7, "collisions": 1_000_000}}
    lammps = {"load_average_at_start": [0.3], "cases": [
        {"n_particles": 1000, "ranks": 1, "engine_mfp_median": 1e7}, {"n_particles": 1000, "ranks": 2,
                                                                      "engine_mfp_median": 1.9e7}]}
    text = _page(results, base, reference=reference, lammps=lammps)
    assert "against 0.7 µs in benchmarks/results/reference.md" in text
    assert "lammps.md measures 1.90x at N = 10^3" in text and "load average of 0.30 at its start" in text


def test_the_committed_page_is_the_generated_one(tmp_path):
    """--rederive from a copy of the committed results writes the committed docs/scale.md, byte for byte."""
    base = load_scene(scale.BASE_SCENE)
    committed = json.loads((RESULTS / "scale.json").read_text())
    assert json.loads(json.dumps(scale.derived(base, committed))) == committed["derived"]
    for name in ("scale.json", "reference.json", "lammps.json"):
        if (RESULTS / name).is_file():
            shutil.copy(RESULTS / name, tmp_path / name)
    assert scale.main(["--rederive", "--out", str(tmp_path / "scale.json"), "--doc", str(tmp_path / "page.md")]) == 0
    page = (tmp_path / "page.md").read_text()
    assert page == (REPO / "docs" / "scale.md").read_text(), "docs/scale.md is not what the generator makes: " \
        "python benchmarks/scale.py --rederive"
