"""The cross-check of the two engines on the demo scene.

Both engines run inputs/scenes/demo.toml (110 disks, r = 0.99, mixed densities) from the same
initial state (granlmp.placement, same seed), side by side in two processes.  Criterion
(analysis.compare): per quantity, Bonferroni's bound on max |z| over bins at family-wise
level 1e-3, valid whatever the correlation between bins; plus the mean temperature and the
heated-wall power as scalars (Welch t, level 1e-3).  With seven comparisons, correct engines
fail by chance with probability below 0.7%; the seeds are fixed, so the outcome is
deterministic.
"""

import numpy as np
import pytest

from analysis.compare import energy_balance
from analysis.stress import momentum_balance
from granlmp.paths import DEFAULT_SCENE
from granlmp.rundir import RunDir
from granlmp.scene import load_scene
from granlmp.workflows.runner import RunTask, run_tasks
from granlmp.workflows.validate import cross_check_runs


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("crosscheck")
    scene = load_scene(DEFAULT_SCENE)
    # the deliberately wrong engine: restitution changed by 0.02
    wrong = scene.with_overrides({"system.restitution": scene.system.restitution - 0.02})
    tasks = [RunTask("reference", scene, "reference", out / "reference"),
             RunTask("lammps", scene, "lammps", out / "lammps"),
             RunTask("wrong", wrong, "reference", out / "wrong")]
    summaries = run_tasks(tasks, jobs=2, log=lambda *a: None)
    assert set(summaries) == {"reference", "lammps", "wrong"}
    return out, scene, summaries


def test_engines_agree_bin_by_bin(demo_runs):
    out, _, _ = demo_runs
    cc = cross_check_runs(out / "reference", out / "lammps")
    assert set(cc.comparisons) == {"density_ratio", "temperature", "temperature_plus",
                                   "temperature_minus", "mean_free_path"}
    for c in cc.comparisons.values():
        assert c.dof == 20, c.quantity  # every bin compared, mean free path included
    assert cc.passed, "\n" + cc.table()


def test_a_restitution_changed_by_002_is_caught(demo_runs):
    out, _, _ = demo_runs
    cc = cross_check_runs(out / "wrong", out / "lammps")
    assert not cc.passed
    assert not cc.comparisons["temperature"].passed, "\n" + cc.table()


@pytest.mark.parametrize("engine", ["reference", "lammps"])
def test_energy_balance_in_steady_state(demo_runs, engine):
    out, scene, summaries = demo_runs
    ts = RunDir(out / engine).read_timeseries()
    eb = energy_balance(ts, scene.run.equilibration_time, scene.run.blocks)
    # steady state: injected = dissipated within 4 block standard errors
    assert abs(eb.deviation) < 4, vars(eb)
    # bookkeeping: injected - dissipated = Delta KE; exact in the reference engine, and
    # exact by construction in the LAMMPS engine (dissipated is defined from it)
    assert abs(eb.bookkeeping_error) < 1e-9
    # the summary's sampling-window totals are the timeseries' differences
    t = ts["time"]
    sel = t >= scene.run.equilibration_time - 1e-9
    assert np.isclose(summaries[engine]["energy_injected"],
                      ts["energy_injected"][sel][-1] - ts["energy_injected"][sel][0], rtol=1e-6)


def test_pressure_is_the_same_on_the_walls_and_between_engines(demo_runs):
    out, _, summaries = demo_runs
    ref, lmp = summaries["reference"], summaries["lammps"]
    for s in (ref, lmp):
        assert s["pressure_far_wall"] > 0 and s["pressure_side_walls"] > 0
    # momentum balance, in both engines: P_xx(x) (kinetic + collisional) is flat and equals
    # the far-wall pressure.  Both spread each contact's transfer along the segment between
    # the centres: the reference engine bins every collision's impulse, LAMMPS samples compute
    # stress/cartesian every ~6 contact times, scaled to the exact pair virial.  Measured on
    # this scene: -0.13% (reference, chi2 1.3 / 17), -0.42% (LAMMPS, mean P_xx 0.8005 +- 0.004,
    # chi2 10.4 / 17; -0.13% and -0.02% in runs 4x longer).  The bound, 3%, is about 3 errors
    # of the difference: the wall pressure's own noise is ~1% (heated-wall power and mean T
    # differ by 1-1.4 sigma between the engines).
    for engine, s in summaries.items():
        mb = momentum_balance(RunDir(out / engine).read_profiles(), s["pressure_far_wall"])
        assert mb["available"], engine
        assert mb["p_value"] > 1e-3 and abs(mb["relative_difference_far_wall"]) < 0.03, mb


def test_validate_reports_on_the_same_runs(demo_runs):
    """`granlmp validate` (the main job) reuses the finished runs and writes its report."""
    import argparse
    import json

    from granlmp.workflows import validate
    out, _, _ = demo_runs
    args = argparse.Namespace(scene=str(DEFAULT_SCENE), out=str(out), np=1, quiet=True)
    assert validate.main(args) == 0
    text = (out / "report.md").read_text()
    assert "the engines agree" in text and "Momentum balance" in text
    for png in ("profiles.png", "deviations.png"):
        assert (out / png).stat().st_size > 1000
    results = json.loads((out / "validate.json").read_text())
    assert results["verdict"] == "pass"
    assert results["momentum_balance"]["reference"]["available"]
    assert results["momentum_balance"]["lammps"]["available"]
