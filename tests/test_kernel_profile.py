"""benchmarks/kernel_profile.py: the instrumented loop is the kernel, its accounting adds up, the report says it."""

import json

import numpy as np
import pytest

from benchmarks import kernel_profile as kp
from benchmarks.reference_rates import bench_scene, new_simulation


def test_instrumented_loop_leaves_the_state_as_core_advance():
    # bit for bit, every kernel array, flights on (the profile is of the kernel, not of a copy that drifted)
    assert kp.same_as_core(200, 5000)


def test_split_shares_add_up_and_the_timing_cost_is_taken_off():
    prof = np.zeros(kp.PROF_SIZE, dtype=np.int64)
    prof[kp.PH_TREE], prof[kp.N_PH + kp.PH_TREE] = 3000, 100
    prof[kp.PH_PRED_SCAN], prof[kp.N_PH + kp.PH_PRED_SCAN] = 5000, 100
    prof[kp.PH_TOTAL] = 9000
    out = kp.split(prof, collisions=10, cost=10.0, ghz=2.0)
    # the timing's cost (10 cycles x 200 timed phases) leaves 7000 cycles: 3500 ns over 10 collisions
    assert out["total_ns_per_collision"] == pytest.approx(350.0)
    assert out["ns_per_collision"]["tree"] == pytest.approx((3000 - 1000) / 2 / 10)
    assert out["share"]["pred_scan"] == pytest.approx(4000 / 7000)
    assert out["share"]["other"] == pytest.approx(1000 / 7000)
    assert sum(out["share"].values()) == pytest.approx(1.0)


def test_read_cost_in_situ_is_the_extra_time_per_read_within_its_bounds():
    # 100 ns more per collision over 20 reads at 2 cycles per ns: 10 cycles a read
    assert kp.read_cost_in_situ(500.0, 600.0, 20.0, 2.0, ceiling=30.0) == pytest.approx(10.0)
    assert kp.read_cost_in_situ(600.0, 500.0, 20.0, 2.0, ceiling=30.0) == 0.0
    assert kp.read_cost_in_situ(500.0, 900.0, 20.0, 2.0, ceiling=30.0) == 30.0


def test_every_event_is_a_collision_crossing_stale_event_or_wall_hit():
    sim = new_simulation(bench_scene(200, restitution=1.0, kind="specular"))
    seg = kp._segment(sim, 3000, kp.prof_advance)
    split = kp.events_split(seg["counts"])
    assert split["events"] == pytest.approx(1 + split["crossings"] + split["stale"] + split["walls"])
    # every timed phase is counted: the profile's phases cover the call
    assert seg["prof"][kp.PH_TOTAL] >= seg["prof"][:kp.N_PH].sum() > 0


def test_main_writes_the_report_whose_numbers_are_the_json_values(tmp_path):
    out = tmp_path / "kp"
    assert kp.main(["--n", "200", "--repeat", "1", "--min-collisions", "2000", "--out", str(out)]) == 0
    report = json.loads(out.with_suffix(".json").read_text())
    md = out.with_suffix(".md").read_text()
    med = report["sizes_results"]["200"]["median"]
    assert f"{med['plain_collisions_per_cpu_s']:,.0f}" in md
    assert f"{100 * med['share']['tree']:.1f}% ({med['ns_per_collision']['tree']:.0f} ns)" in md
    assert "checked on N = 200" in md
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kp.json", "kp.md"]  # no temporary left


def test_bad_arguments_exit_2(capsys):
    assert kp.main(["--repeat", "0"]) == 2
    assert "--repeat" in capsys.readouterr().err
