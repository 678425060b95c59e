"""The median/MAD rule that the seeds of an engine are one population
(granlmp.analysis.stats.outliers): its false alarms on Gaussian seeds and on the demo's seeds,
and a scene that clusters for some seeds and not for others, through validate.

The clustering scene is the issue's (200 disks in a 30 x 10 box, r = 0.95) at a short run:
exact seeds 8 .. 12, of which seed 11 clusters (about a quarter of its collisions TC ones,
some 50 times the others' collision rate; measured, see the report of issue 26).  LAMMPS is
too slow for a default test on this scene (a run of it takes minutes), so the LAMMPS seats of
that validation are taken by exact-engine runs of other seeds.
"""

import json

import numpy as np
import pytest
from scipy.stats import median_abs_deviation

from granlmp import runs
from granlmp.analysis.stats.outliers import (FALSE_ALARM, MIN_SEEDS, ONE_STATE_SCALARS, describe_outlier,
                                             one_population, one_state, robust_z, seed_diagnostics, threshold)
from granlmp.rundir import RunDir
from granlmp.scene import load_scene
from granlmp.workflows import validate as validate_module

CLUSTERING = {"system.n_particles": 200, "system.length": 30.0, "system.width": 10.0, "system.restitution": 0.95,
              "run.equilibration_time": 100.0, "run.sampling_time": 200.0, "run.seed": 8,
              "measure.velocity_histograms": False}


def test_gaussian_false_alarm_per_scalar_for_4_to_16_seeds():
    """Fresh Gaussian seeds (another generator than the threshold's): one scalar flags any of n
    seeds with probability FALSE_ALARM, within 4 binomial standard errors of 20000 draws."""
    rng = np.random.default_rng(7)
    draws = 20_000
    for n in range(MIN_SEEDS, 17):
        x = rng.standard_normal((draws, n))
        z = np.abs(x - np.median(x, axis=1, keepdims=True))
        z /= median_abs_deviation(x, axis=1, scale="normal")[:, None]
        rate = float((z.max(axis=1) > threshold(n)).mean())
        sigma = np.sqrt(FALSE_ALARM * (1 - FALSE_ALARM) / draws)
        assert abs(rate - FALSE_ALARM) < 4 * sigma, (n, rate)


def test_gaussian_false_alarm_of_the_whole_rule():
    """The rule on the three scalars of 300 ensembles of n Gaussian seeds (the TC fraction at 0,
    as in a gas that does not collapse): flagged at most at 2 FALSE_ALARM + 4 standard errors,
    since two scalars can flag (the TC fraction never does at its floor)."""
    rng = np.random.default_rng(11)
    for n in (4, 8, 16):
        flagged = 0
        for _ in range(300):
            st = one_population({"log_collision_rate": rng.standard_normal(n) * 0.05,
                                 "log_pressure_side_walls": rng.standard_normal(n) * 0.05,
                                 "tc_fraction": np.zeros(n)}, {"tc_fraction": 0.01})
            flagged += bool(st.outliers)
        bound = 2 * FALSE_ALARM + 4 * np.sqrt(2 * FALSE_ALARM / 300)
        assert flagged / 300 <= bound, (n, flagged)


def test_robust_z_floor_and_a_constant_scalar():
    assert robust_z([0.0, 0.0, 0.0, 0.0, 0.02], floor=0.01)[-1] == pytest.approx(2.0)
    z = robust_z([1.0, 1.0, 1.0, 1.0, 2.0])
    assert z[-1] == np.inf and z[0] == 0.0
    assert np.isnan(robust_z([1.0, np.nan, 1.0])[1])


def test_one_far_seed_is_flagged_and_too_few_seeds_are_not_tested():
    x = np.array([1.0, 1.02, 0.98, 1.01, 0.99, 3.0])
    st = one_population({"a": x})
    assert st.tested and st.outliers == [5] and st.flags == {5: ["a"]}
    assert not one_population({"a": x[:3]}).tested


@pytest.fixture(scope="module")
def clustered_validation(tmp_path_factory):
    """validate() on the clustering scene, exact seeds 8 .. 12; its two 'LAMMPS' seats run by
    the exact engine at seeds 108, 109 (too few for the rule: untested)."""
    def exact_run_tasks(tasks, jobs=2, log=print, executor=None, failures=None, progress=False):
        summaries = {}
        for t in tasks:
            sc = t.scene if t.engine == "reference" else t.scene.with_overrides(
                {"run.seed": t.scene.run.seed + 100}, source="test")
            runs.run(sc, engine="reference", out=t.out, overwrite=True)
            summaries[t.key] = RunDir(t.out).read_summary()
        return summaries

    out = tmp_path_factory.mktemp("clustered")
    scene = load_scene("demo").with_overrides(CLUSTERING, source="test")
    mp = pytest.MonkeyPatch()
    mp.setattr(validate_module, "run_tasks", exact_run_tasks)
    try:
        found = validate_module.validate(scene, seeds_reference=5, seeds_lammps=2, out=out, quiet=True)
    finally:
        mp.undo()
    return found, out


def test_the_clustered_seed_is_named_and_the_verdict_says_not_one_state(clustered_validation):
    found, out = clustered_validation
    assert found.exit_status == validate_module.NOT_ONE_STATE == 5
    assert found.outliers == {"reference": [11], "lammps": []}
    assert found.results_without is not None
    data = json.loads((out / "validate.json").read_text())
    assert data["status"] == 5 and data["one_state"]["lammps"]["tested"] is False
    assert len(data["outliers"]) == 1 and data["outliers"][0].startswith("exact seed 11 clustered (")
    diag = {d["seed"]: d for d in data["one_state"]["reference"]["diagnostics"]}
    assert diag[11]["tc_fraction"] > 0.1 and all(diag[s]["tc_fraction"] < 0.01 for s in (8, 9, 10, 12))
    rate = [diag[s]["collision_rate_per_disk"] for s in (8, 9, 10, 12)]
    assert diag[11]["collision_rate_per_disk"] > 10 * max(rate)
    text = (out / "report.md").read_text()
    assert "**Verdict: not one state: the seeds of an engine are not one population**; exact seed 11 clustered" in text
    assert "### Verdicts with every seed, the outliers included" in text and "### Verdicts without the outliers" in text
    assert "## One state" in text


def test_without_the_clustered_seed_the_collision_rate_comes_back(clustered_validation):
    """With seed 11 the exact engine's mean collision rate is several times the rest's; without
    it, D of the collision rate is within a few of its own half-widths of zero (both seats
    hold the exact engine)."""
    found, _ = clustered_validation
    with_all = {r.quantity: r for r in found.results}["collision_rate"]
    without = {r.quantity: r for r in found.results_without}["collision_rate"]
    assert with_all.relative_difference < -0.5
    assert abs(without.relative_difference) < 3 * without.half_width
    assert without.runs_a == 4 and with_all.runs_a == 5


def test_the_steady_state_check_of_the_clustering_run_says_clustering(clustered_validation):
    _, out = clustered_validation
    verdicts = {s: RunDir(out / f"reference_seed{s}").read_summary()["steady_state"] for s in range(8, 13)}
    assert verdicts[11] == "clustering"
    assert all(v != "clustering" for s, v in verdicts.items() if s != 11)
    warning = RunDir(out / "reference_seed11").read_summary()["steady_state_warning"]
    assert "clustering" in warning and "\n" not in warning


def test_describe_names_an_outlier_that_did_not_cluster():
    d = [seed_diagnostics({"seed": s, "n_particles": 10, "sampling_time": 1.0, "collisions_sampled": 100,
                           "tc_collisions_sampled": 0, "pressure_side_walls": p})
         for s, p in zip(range(1, 7), (1.0, 1.01, 0.99, 1.0, 1.02, 0.3))]
    st = one_state(d)
    assert st.outliers == [5] and st.flags[5] == ["log_pressure_side_walls"]
    assert describe_outlier("LAMMPS", d, 5, st.flags[5]).startswith(
        "LAMMPS seed 6 an outlier in `log_pressure_side_walls` (0% TC collisions, 1x the median collision rate")
    assert set(ONE_STATE_SCALARS) <= set(d[0])


@pytest.mark.slow
def test_no_false_alarm_on_16_exact_seeds_of_the_demo(tmp_path):
    """16 exact-engine seeds of the demo (sampling 300): one population; and of all their
    subsets of n = 4, 8 and 12 seeds (up to 500 drawn), at most 3 FALSE_ALARM are flagged."""
    summaries = []
    for seed in range(1, 17):
        r = runs.run("demo", engine="reference", out=tmp_path / f"s{seed}",
                     overrides={"run.sampling_time": 300.0, "run.seed": seed})
        summaries.append(RunDir(r.path).read_summary())
    d = [seed_diagnostics(s) for s in summaries]
    assert one_state(d).outliers == []
    rng = np.random.default_rng(3)
    for n in (4, 8, 12):
        flagged = sum(bool(one_state([d[i] for i in rng.choice(16, n, replace=False)]).outliers) for _ in range(500))
        assert flagged / 500 <= 3 * FALSE_ALARM, (n, flagged)
