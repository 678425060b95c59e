"""The cross-check of the two engines on the demo scene, with the verdicts of ``granlmp validate``.

Both engines run inputs/scenes/demo.toml (110 disks, r = 0.99, mixed densities) with a
shorter sampling window (500 instead of 1500, so that the default test run stays short),
8 seeds of the exact engine and 3 of LAMMPS, through validate's own plan and comparison
(:func:`granlmp.workflows.validate.compare_runs`; errors from the scatter between seeds).

A pass is a real ``within``: for every quantity checked the whole 90% interval of
D = (LAMMPS - exact) / exact lies inside the tolerance, and the interval's half-width is
asserted to be below the tolerance, so wide error bars cannot pass.  The tolerances are
those this effort resolves (:data:`TOLERANCES`); the demo's full effort and its default
tolerances are tested in tests/test_validate_demo.py (slow).  A deliberately wrong engine
(the exact engine at restitution 0.97 instead of 0.99) is caught: outside, with the sign
of its colder gas.  The seeds are fixed, so the outcome is deterministic.
"""

import json

import numpy as np
import pytest

from granlmp.analysis.stats.balance import energy_balance
from granlmp.analysis.measure.stress import momentum_balance
from granlmp.paths import DEFAULT_SCENE
from granlmp.rundir import RunDir
from granlmp.scene import load_scene
from granlmp.workflows import validate
from granlmp.workflows.runner import RunTask, run_tasks

SEEDS_REFERENCE, SEEDS_LAMMPS, SEEDS_WRONG = 8, 3, 4
#: What 8 + 3 seeds of 500 time units resolve: each tolerance is above |D| + half-width as
#: measured (docs/validation.md, "The cross-check test"), with room for another platform's
#: realisation of the same seeds.  The bulk Z is left to the slow test: 3 short LAMMPS runs
#: resolve it only to 3.5%.
TOLERANCES = {"density_ratio": 0.01, "mean_free_path": 0.03, "temperature": 0.05,
              "collision_rate": 0.06, "pressure_far_wall": 0.10, "mean_pressure_xx": 0.10}
#: Compared at this effort but only required not to be outside: the density tilt's error from
#: 3 short LAMMPS runs (about 2 degrees of freedom) is itself too uncertain for a stable
#: within.  Two realisations of the same effort gave |D| + half-width of 3.3% and 5.6%; the
#: demo's full effort resolves it (+0.85% +- 1.06% against 3%, tests/test_validate_demo.py).
NOT_OUTSIDE = {"density_tilt": 0.05}


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("crosscheck")
    scene = load_scene(DEFAULT_SCENE).with_overrides({"run.sampling_time": 500.0}, source="crosscheck")
    scene_file = out / "crosscheck.toml"
    scene_file.write_text(scene.to_toml())
    plan = validate.plan(scene, out, SEEDS_REFERENCE, SEEDS_LAMMPS)
    # the deliberately wrong engine: restitution changed by 0.02
    wrong = [RunTask(f"wrong{k}", scene.with_overrides({"system.restitution": scene.system.restitution - 0.02,
                                                        "run.seed": scene.run.seed + k}), "reference",
                     out / f"wrong{k}") for k in range(SEEDS_WRONG)]
    summaries = run_tasks(plan["lammps"] + plan["reference"] + wrong, jobs=2, log=lambda *a: None)
    assert len(summaries) == SEEDS_REFERENCE + SEEDS_LAMMPS + SEEDS_WRONG
    values = {e: [validate.run_values(t.out) for t in ts] for e, ts in plan.items()}
    values["wrong"] = [validate.run_values(t.out) for t in wrong]
    return out, scene, scene_file, plan, summaries, values


def test_engines_agree_within_tolerances_they_resolve(demo_runs):
    _, scene, _, _, _, values = demo_runs
    results = validate.compare_runs(values["reference"], values["lammps"], TOLERANCES | NOT_OUTSIDE,
                                    scene.run.sampling_time)
    assert [r.quantity for r in results] == [q for q in validate.PROFILES + tuple(validate.TILTS) + validate.SCALARS
                                             if q in TOLERANCES | NOT_OUTSIDE]
    for r in results:
        assert r.runs_a == SEEDS_REFERENCE and r.runs_b == SEEDS_LAMMPS, r.quantity
        assert r.half_width < r.tolerance, r.sentence()  # error bars that could not tell are no pass
        if r.quantity in NOT_OUTSIDE:
            assert r.verdict != "outside", f"{r.quantity}: {r.sentence()}"
        else:
            assert r.verdict == "within", f"{r.quantity}: {r.sentence()}"
    profile = next(r for r in results if r.quantity == "mean_free_path")
    assert np.count_nonzero(profile.bins["weight"]) == 20  # every bin compared, mean free path included


def test_a_restitution_changed_by_002_is_caught(demo_runs):
    _, scene, _, _, _, values = demo_runs
    results = {r.quantity: r for r in validate.compare_runs(values["reference"], values["wrong"], TOLERANCES,
                                                            scene.run.sampling_time)}
    # more dissipation: a colder gas, by far more than the tolerance
    for q in ("temperature", "pressure_far_wall"):
        assert results[q].verdict == "outside" and results[q].relative_difference < 0, results[q].sentence()


def test_energy_balance_in_steady_state(demo_runs):
    _, scene, _, plan, summaries, _ = demo_runs
    for engine in ("reference", "lammps"):
        task = plan[engine][0]
        ts = RunDir(task.out).read_timeseries()
        eb = energy_balance(ts, scene.run.equilibration_time, scene.run.blocks)
        # steady state: injected = dissipated within 4 block standard errors
        assert abs(eb.deviation) < 4, vars(eb)
        # bookkeeping: injected - dissipated = Delta KE; exact in the reference engine, and
        # exact by construction in the LAMMPS engine (dissipated is defined from it)
        assert abs(eb.bookkeeping_error) < 1e-9
        # the summary's sampling-window totals are the timeseries' differences
        t = ts["time"]
        sel = t >= scene.run.equilibration_time - 1e-9
        assert np.isclose(summaries[task.key]["energy_injected"],
                          ts["energy_injected"][sel][-1] - ts["energy_injected"][sel][0], rtol=1e-6)


def test_momentum_balance_over_the_seeds(demo_runs):
    # P_xx(x) (kinetic + collisional) is flat and equals the far-wall pressure, in both
    # engines; the mean over the seeds of the relative difference, with the seed scatter as
    # its error, is zero within 3 errors and below 2%
    _, _, _, plan, summaries, _ = demo_runs
    for engine, tasks in plan.items():
        diffs = []
        for t in tasks:
            mb = momentum_balance(RunDir(t.out).read_profiles(), summaries[t.key]["pressure_far_wall"])
            assert mb["available"], engine
            diffs.append(mb["relative_difference_far_wall"])
        mean, err = np.mean(diffs), np.std(diffs, ddof=1) / np.sqrt(len(diffs))
        assert abs(mean) < 3 * err + 1e-3 and abs(mean) < 0.02, (engine, diffs)


def test_validate_reports_on_the_same_runs(demo_runs):
    """`granlmp validate` (the main job) reuses the finished runs and writes its report."""
    out, _, scene_file, _, _, _ = demo_runs
    spec = ",".join(f"{q}={t}" for q, t in (TOLERANCES | NOT_OUTSIDE).items())
    status = validate.validate(scene_file, tolerances=spec, seeds_reference=SEEDS_REFERENCE,
                               seeds_lammps=SEEDS_LAMMPS, out=out, jobs=2).exit_status
    text = (out / "report.md").read_text()
    results = json.loads((out / "validate.json").read_text())
    verdicts = {a["quantity"]: a["verdict"] for a in results["agreements"]}
    assert all(verdicts[q] == "within" for q in TOLERANCES), verdicts
    # the quantities left at their default tolerances are reported too; none is outside
    assert set(verdicts) == set(validate.scene_tolerances(load_scene(scene_file)))
    assert status in (0, 4) and status == (0 if set(verdicts.values()) == {"within"} else 4)
    assert results["status"] == status and "Energy and momentum balance" in text
    assert "| `density_tilt` | ±5% | --tolerance |" in text
    for png in ("profiles.png", "deviations.png"):
        assert (out / png).stat().st_size > 1000
    assert results["balances"]["reference"]["momentum_runs"] == SEEDS_REFERENCE
    assert results["balances"]["lammps"]["momentum_runs"] == SEEDS_LAMMPS
