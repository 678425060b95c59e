"""event_queue.py and calendar_queue.py: the calendar queue keeps the tree's order; its kernel is core.advance."""

import json
import math

import numpy as np
import pytest

from benchmarks import calendar_queue as cq
from benchmarks import event_queue as eq
from benchmarks.reference_rates import bench_scene, new_simulation
from reference_sim import core


def _tree(keys):
    n = len(keys)
    m = 1 << max(0, (n - 1).bit_length())
    tree, key = np.zeros(2 * m, dtype=np.int64), np.zeros(2 * m)
    key[m:m + n] = keys
    core.tree_build(tree, key, n, m)
    return tree, key, m


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_calendar_min_is_the_sorted_reference_and_the_tree_root_through_window_moves(seed):
    # an event loop's sequence: the smallest key's disk gets a later key, and now and then another disk
    # too; keys on a coarse grid (ties), leads far beyond the window (overflow), some inf
    rng = np.random.default_rng(seed)
    n, width = 40, 0.05
    keys = np.round(rng.exponential(1.0, n), 1)
    keys[:3] = math.inf
    q = cq.new_queue(n, nb=8)  # a window of 8 buckets (0.4 time units): it moves on every few events
    cq.cq_build(keys, 0.0, width, *cq.queue_args(q))
    tree, key, m = _tree(keys)
    ref = keys.copy()
    ties = 0
    for step in range(3000):
        i, t = cq.cq_min(*cq.queue_args(q))
        k_best, j_best = min((ref[j], j) for j in range(n))  # the sorted reference: least key, then least disk
        assert (i, t) == (j_best, k_best) == (tree[1], key[1])
        ties += int(np.count_nonzero(ref == t) > 1)
        for j in ([i] if rng.random() < 0.6 else [i, int(rng.integers(n))]):
            lead = rng.choice([0.0, np.round(rng.exponential(0.5), 1), 10 * rng.random(), math.inf],
                              p=[0.05, 0.75, 0.15, 0.05])
            ref[j] = key[m + j] = t + lead
            cq.cq_update(j, ref[j], *cq.queue_args(q))
            core.tree_update(tree, key, m, j)
    assert ties > 100  # ties at the top were exercised
    assert q["qi"][cq.Q_RESCANS] > 10 and q["qi"][cq.Q_JUMPS] > 0  # so were window moves and re-bucketing


def test_every_key_inf_gives_disk_0_as_the_tree_does():
    keys = np.full(5, math.inf)
    q = cq.new_queue(5)
    cq.cq_build(keys, 0.0, 1.0, *cq.queue_args(q))
    tree, key, _ = _tree(keys)
    assert cq.cq_min(*cq.queue_args(q)) == (0, math.inf) == (tree[1], key[1])
    cq.cq_update(3, 2.5, *cq.queue_args(q))
    assert cq.cq_min(*cq.queue_args(q)) == (3, 2.5)


def test_bucket_count_must_be_a_power_of_2():
    with pytest.raises(ValueError):
        cq.new_queue(10, nb=12)
    assert len(cq.new_queue(1000)["bhead"]) == 1024


@pytest.mark.slow  # compiles the kernel copy: 14 s on a cold cache
@pytest.mark.parametrize("restitution,kind", [(1.0, "specular"), (0.9, "thermal")])
def test_calendar_kernel_leaves_the_state_as_core_advance(restitution, kind):
    res = eq.same_as_core(200, restitution, kind, events=5000)
    assert res["events"] >= 5000 and res["codes"] == [core.DONE, core.DONE]
    assert res["same"], res["differ"]


@pytest.mark.slow  # compiles the recorder and the replays: 8 s on a cold cache
def test_the_recorded_sequence_replays_on_both_queues():
    sim = new_simulation(bench_scene(300, restitution=1.0, kind="specular"))
    eq._segment(sim, 3000, None)
    tape = eq.make_tape(sim, 20_000)
    assert len(tape["tape_i"]) > 19_000 and np.count_nonzero(tape["tape_i"] < 0) > 5000
    tree = eq.time_replay(tape, 300, None, tries=1)
    cal = eq.time_replay(tape, 300, 2.0 * eq.event_interval(sim), tries=1)
    assert tree["bad"] == 0 and cal["bad"] == 0
    assert cal["rescans"] > 0


def _report(ratios):
    sizes = [1000, 10000]
    res = {}
    for n, (med, lo, hi) in zip(sizes, ratios):
        res[str(n)] = {"n": n, "warmup_per_disk": 20.0,
                       "kernel": {"tree_collisions_per_cpu_s": 1.2e6, "calendar_collisions_per_cpu_s": 1.2e6 * med,
                                  "ratio_median": med, "ratio_min": lo, "ratio_max": hi, "width_scale": 2.0,
                                  "collisions_per_segment": 300_000},
                       "replay": {"ns_per_update": {"tree": 47.25, **{f"calendar {w:g}": 90.0 + w for w in eq.WIDTHS}},
                                  "updates": 123_456, "roots_differing": 0, "root_ties": 77, "pops": 99_999}}
    mach = {"platform": "test-box", "cpus": 2, "load_average": [1.0, 1.0, 1.0]}
    report = {"area_fraction": 0.3, "sizes": sizes, "repeat": 3, "machine_before": mach, "machine_after": mach,
              "checks": [{"n": 200, "restitution": 0.9, "heated_wall": "thermal", "events": 20_123,
                          "same": True, "differ": []}], "sizes_results": res}
    report["verdict"] = eq.verdict(report)
    return report


def test_markdown_states_the_recorded_numbers_and_the_verdict():
    report = _report([(0.812, 0.79, 0.83), (0.97, 0.95, 0.98)])
    md = eq.markdown(report)
    assert "0.812 (0.790-0.830)" in md and "1,200,000" in md and "974,400" in md
    assert "| tournament tree | 47.2 |" in md and "77 of 99,999" in md
    assert "N = 200, r = 0.9, thermal heated wall, 20,123 events: identical" in md
    assert "0.81x the tree at N = 1,000" in md and "so core.py keeps the tournament tree" in md


def test_verdict_switches_only_on_a_win_in_every_round():
    assert "should switch" in eq.verdict(_report([(0.9, 0.8, 1.0), (1.08, 1.02, 1.1)]))
    assert "keeps" in eq.verdict(_report([(0.9, 0.8, 1.0), (1.08, 0.97, 1.1)]))  # one round lost
    assert "keeps" in eq.verdict(_report([(0.9, 0.8, 1.0), (1.04, 1.02, 1.1)]))  # under 5%


def test_main_writes_json_and_markdown_whose_numbers_agree(tmp_path):
    out = tmp_path / "eq"
    assert eq.main(["--n", "300", "--repeat", "1", "--min-collisions", "3000", "--tape-events", "3000",
                    "--check-events", "2000", "--out", str(out)]) == 0
    report = json.loads(out.with_suffix(".json").read_text())
    md = out.with_suffix(".md").read_text()
    k = report["sizes_results"]["300"]["kernel"]
    assert f"{k['tree_collisions_per_cpu_s']:,.0f}" in md and f"{k['ratio_median']:.3f}" in md
    assert all(c["same"] for c in report["checks"]) and report["verdict"][1:] in md
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eq.json", "eq.md"]  # no temporary left


def test_bad_arguments_exit_2():
    assert eq.main(["--repeat", "0"]) == 2
