"""The answer's two checks (granlmp.workflows.tradeoff_checks) on synthetic input: the crystal
warning from a bond-order profile, and the re-validation of a certified setting on fresh seeds of
synthetic engines (granlmp.analysis.stats.sequential), which withholds "certified" when it disagrees."""

import json
import math

import numpy as np
import pytest

from granlmp.analysis.measure.order import local_psi6
from granlmp.analysis.stats.sequential import Search, drive
from granlmp.workflows.tradeoff_checks import (CRYSTAL_PSI6, REVALIDATION_LOOKS, CheckedAnswer, crystal_verdict,
                                               fresh_seeds, not_run, revalidate, revalidation)
from granlmp.workflows.tradeoff_grid import Setting

X = np.arange(8) + 0.5
REACH = np.array([0.6] + [1.0] * 6 + [0.6])  # the wall bins are not fully reachable


def test_crystal_verdict_on_synthetic_profiles():
    """A fluid (0.45, docs/reference_engine.md's hard-disk fluid) is no crystal; a profile that
    rises past 0.8 in its last bins is, in those bins only; a wall bin is never counted."""
    fluid = crystal_verdict(X, np.full(8, 0.45), REACH, frames=20)
    assert fluid["measured"] and not fluid["crystal"] and fluid["warning"] is None and fluid["bins"] == 6
    prof = np.array([0.99, 0.4, 0.45, 0.5, 0.7, 0.85, 0.93, 0.99])
    c = crystal_verdict(X, prof, REACH, frames=20)
    assert c["crystal"] and c["crystal_bins"] == 2 and c["crystal_x"] == [5.5, 6.5]
    assert c["max_local_psi6"] == pytest.approx(0.93) and c["threshold"] == CRYSTAL_PSI6 == 0.8
    assert c["warning"].startswith("warning: this scene is crystalline in 2 of 6 bins") and "0.93" in c["warning"]
    assert not crystal_verdict(X, np.where(X < 7, 0.5, 0.99), REACH)["crystal"]  # only the wall bin is ordered


def test_psi6_of_a_triangular_lattice_and_of_random_disks_against_the_threshold():
    """The threshold separates the two limits of local |psi_6| (exactly 1 on a triangular
    lattice; a random gas well below 0.8), seeded."""
    i, j = np.meshgrid(np.arange(12), np.arange(12))
    lattice = np.c_[(i + 0.5 * (j % 2)).ravel(), (j * math.sqrt(3) / 2).ravel()] * 1.05
    inner = (lattice[:, 0] > 2) & (lattice[:, 0] < 10) & (lattice[:, 1] > 2) & (lattice[:, 1] < 8)
    assert np.abs(local_psi6(lattice))[inner].mean() == pytest.approx(1.0, abs=1e-9)
    gas = np.random.default_rng(4).uniform(0, 12, size=(100, 2))
    psi = np.abs(local_psi6(gas))
    assert psi[psi > 0].mean() < CRYSTAL_PSI6


def _search(offset_fresh, seed=21):
    """Two candidates on synthetic engines (value 1 + offset, 1% noise a run): the cheap one 10%
    off, the dear one exact and certified; then its fresh seeds at ``offset_fresh``."""
    rng = np.random.default_rng(seed)
    cheap, dear = Setting("hertz", 1e5, 5), Setting("hooke", 1e5, 15)
    offsets = {cheap.key: 0.10, dear.key: 0.0}
    ref = {s: 1.0 + 0.01 * rng.normal() for s in range(40)}
    search = Search({cheap.key: 1.0, dear.key: 2.0}, {"density_ratio": 0.03}, {"density_ratio": ref}, width=1)

    def run_round(plan):
        for name, n in plan:
            c = search.candidates[name]
            for _ in range(n):
                search.observe(name, len(c.runs), {"density_ratio": 1.0 + offsets[name] + 0.01 * rng.normal()})
        return 0.0

    decision = drive(search, run_round)["decision"]
    assert decision.answer == "certified" and decision.chosen == dear.key
    n = len(search.candidates[dear.key].runs)
    fresh = {s: {"density_ratio": 1.0 + offset_fresh + 0.01 * rng.normal()} for s in fresh_seeds(3, n)}
    return search, decision, {cheap.key: cheap, dear.key: dear}, fresh


def _page(make_scene, search, decision, settings, reval, crystal=None):
    return CheckedAnswer(scene=make_scene(), search=search, decision=decision, settings=settings, refused={},
                         tolerances=dict(search.tolerances), reference_runs=40, reference_cost=0.1, scaling={},
                         budget_s=600.0, wall_s=10.0, budget_stopped=False, jobs=2, default_cost=(2.0, True),
                         sampling_time=10.0, equilibration_time=0.0, command="granlmp tradeoff test",
                         crystal=crystal, revalidation=reval)


def test_revalidation_agrees_on_fresh_seeds_and_the_answer_stays_certified(make_scene, tmp_path):
    search, decision, settings, fresh = _search(0.0)
    assert min(fresh) == 3 + 5000 and not set(fresh) & set(search.candidates[decision.chosen].runs)
    r = revalidation(search, decision.chosen, fresh)
    q = r["quantities"]["density_ratio"]
    assert r["agree"] and r["runs"] == len(fresh) and q["fresh"]["verdict"] == "within"
    assert q["search"]["verdict"] == "within" and -0.03 < q["fresh"]["low"] < q["fresh"]["high"] < 0.03
    page = _page(make_scene, search, decision, settings, r,
                 crystal_verdict(X, np.full(8, 0.45), REACH, frames=20))
    js = page.to_json()
    assert js["answer"] == "certified" and js["setting"] == "hooke:1e5:15"
    assert js["revalidation"]["agree"] and js["runs"]["revalidation_lammps"] == len(fresh)
    assert js["crystal"]["crystal"] is False
    assert page.line().startswith("cheapest within tolerances: hooke k=1e5") and "re-validated on" in page.line()
    md = page.markdown()
    assert "## Re-validation of hooke:1e5:15" in md and "it agrees" in md and "a fluid." in md
    json.dumps(js)  # answer.json can hold it


def test_revalidation_that_disagrees_withholds_certified(make_scene):
    """Fresh runs 5% off (the search's seeds were exact): outside the 3% tolerance on the fresh
    seeds, so answer.json says unresolved, names what was certified before, and the line says why."""
    search, decision, settings, fresh = _search(0.05)
    r = revalidation(search, decision.chosen, fresh)
    assert not r["agree"] and r["quantities"]["density_ratio"]["fresh"]["verdict"] == "outside"
    warn = crystal_verdict(X, np.array([0.5] * 5 + [0.9] * 3), REACH, frames=20)
    page = _page(make_scene, search, decision, settings, r, warn)
    js = page.to_json()
    assert js["answer"] == "unresolved" and js["setting"] is None and js["cost_per_run_s"] is None
    assert js["certified_before_revalidation"] == "hooke:1e5:15"
    assert page.line().startswith("not certified: hooke k=1e5, 15 steps per contact was within")
    md = page.markdown().splitlines()
    assert md[0] == page.line() and md[2] == warn["warning"]  # the warning among the first lines
    assert js["crystal"]["warning"] == warn["warning"]


def test_revalidation_the_budget_has_no_room_for(make_scene):
    search, decision, settings, _ = _search(0.0)
    page = _page(make_scene, search, decision, settings, not_run(decision.chosen, "the budget has 3 s left", 40.0))
    js = page.to_json()
    assert js["answer"] == "unresolved" and js["revalidation"]["run"] is False
    assert page.line().startswith("not certified:") and "did not fit in the budget" in page.line()
    assert math.isnan(js["quantities"]["density_ratio"]["difference"]) is False  # the search's numbers stay


def test_the_order_run_of_a_real_tiny_scene(make_scene, tmp_path):
    """One exact-engine run with frames (about 3 s with its process): psi_6 measured from its
    trajectory after equilibration, in the fully reachable bins; this fluid (area fraction 0.52,
    rho/rho_c 0.58) is no crystal (its mean local |psi_6| below the threshold)."""
    from granlmp.workflows.runner import run_tasks
    from granlmp.workflows.tradeoff_checks import measure_crystal, order_task
    scene = make_scene(n_particles=40, length=10.0, width=6.0, restitution=0.9, run__seed=3,
                       run__equilibration_time=2.0, run__sampling_time=6.0, run__sample_interval=0.5,
                       run__blocks=4, measure__bins=4)
    task = order_task(scene, tmp_path)
    assert task.scene.measure.trajectory_interval == pytest.approx(0.5)  # 20 frames at most, one a sample
    c = measure_crystal(task, run_tasks([task], jobs=1, log=lambda *a: None))
    assert c["measured"] and c["frames"] >= 10 and c["bins"] == 2
    assert not c["crystal"] and c["max_local_psi6"] < CRYSTAL_PSI6 and c["warning"] is None


def test_an_unresolved_revalidation_looks_again_on_as_many_fresh_seeds(make_scene, tmp_path):
    """Fresh runs scattered +-3% (tolerance 3%) leave the first look unresolved; a second batch of as many
    fresh seeds, all at the reference, resolves it within: two looks, each at the corrected confidence.
    With room in the budget for one batch only it stops unresolved and says so."""
    search, decision, settings, _ = _search(0.0)
    n = len(search.candidates[decision.chosen].runs)
    batches = []

    def run(tasks):
        batches.append([t.scene.run.seed for t in tasks])
        return {}

    def values_of(tasks, _summaries):
        out = {}
        for k, t in enumerate(tasks):
            s = t.scene.run.seed
            first = len(batches) == 1
            out[s] = {"density_ratio": (1.0 + (0.03 if k % 2 else -0.03)) if first else 1.0}
        return out

    scene = make_scene(run__seed=3)
    r = revalidate(search, decision.chosen, scene, tmp_path, run, values_of, left_s=1e9, jobs=2)
    assert r["looks"] == 2 and r["agree"] and r["runs"] == 2 * n and len(batches) == 2
    assert batches[0] == fresh_seeds(3, n) and batches[1] == fresh_seeds(3, 2 * n)[n:]
    assert r["confidence"] == pytest.approx(1 - 0.10 / REVALIDATION_LOOKS)
    batches.clear()
    cost = search.candidates[decision.chosen].cost
    short = revalidate(search, decision.chosen, scene, tmp_path, run, values_of, left_s=math.ceil(n / 2) * cost,
                       jobs=2)
    assert short["looks"] == 1 and not short["agree"] and "look 2" in short["stopped"] and len(batches) == 1
    page = _page(make_scene, search, decision, settings, short)
    assert page.to_json()["answer"] == "unresolved" and "still unresolved" in page.markdown()


def test_the_run_length_choice_is_stated_from_its_numbers(make_scene):
    """tradeoff.md's run-length sentence and answer.json's run_length carry the choice's own numbers:
    changing a number changes the sentence."""
    import dataclasses
    search, decision, settings, _ = _search(0.0)
    rl = {"factor": 2, "factors": {1: {"runs": None, "cost_per_run_s": 3.0, "seconds": math.inf},
                                   2: {"runs": 11, "cost_per_run_s": 5.0, "seconds": 55.0},
                                   4: {"runs": 9, "cost_per_run_s": 9.0, "seconds": 81.0}}}
    page = dataclasses.replace(_page(make_scene, search, decision, settings, None), run_length=rl)
    md = page.markdown()
    assert "every LAMMPS run samples 20, 2x the scene's 10: the least expected wall time" in md
    assert "1x: no look of the schedule resolves it; 2x: 11 runs of 5 s, 55 s; 4x: 9 runs of 9 s, 81 s" in md
    js = page.to_json()["run_length"]
    assert js == {"factor": 2, "lammps_sampling_time": 20.0,
                  "expected": {"1": {"runs": None, "cost_per_run_s": 3.0, "seconds": None},
                               "2": {"runs": 11, "cost_per_run_s": 5.0, "seconds": 55.0},
                               "4": {"runs": 9, "cost_per_run_s": 9.0, "seconds": 81.0}}}
    rl["factors"][2]["runs"] = 13
    assert "2x: 13 runs of 5 s" in page.markdown()
