"""The reproduction report, generated from tiny runs of the whole plan, so it cannot rot.

The runs are far too short for physics: this checks the machinery (the plan covers every
figure, runs go in parallel processes and are reused, every section and figure is written).
"""

import json

import pytest

from granlmp.analysis.theory.constants import RHO_CLOSE
from granlmp.workflows.reproduce import plan
from granlmp.workflows.report import write_reproduction_report
from granlmp.workflows.runner import run_tasks

TINY = {"run.equilibration_time": 4.0, "run.sampling_time": 16.0, "run.sample_interval": 1.0,
        "run.blocks": 4}


@pytest.fixture(scope="module")
def tiny_reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    tasks = plan(out, quick=True)
    for t in tasks:
        t.scene = t.scene.with_overrides(TINY)
    summaries = run_tasks(tasks, jobs=2, log=lambda *a: None)
    return out, tasks, summaries


def test_plan_covers_every_figure(tmp_path):
    groups = {t.extra["group"] for t in plan(tmp_path, quick=False)}
    assert groups == {"fig2", "fig3", "fig4", "mixed", "fluid", "fig5to9", "eos", "decay"}
    full = plan(tmp_path, quick=False)
    assert sum(t.extra["group"] == "fig2" for t in full) >= 5
    assert sum(t.extra["group"] == "fig3" for t in full) >= 5
    eos = [t for t in full if t.extra["group"] == "eos"]
    assert {t.engine for t in eos} == {"reference", "lammps"} and len(eos) >= 10
    assert {t.engine for t in full if t.extra["group"] == "fig4"} == {"reference", "lammps"}
    fluid = [t.scene.system for t in full if t.extra["group"] == "fluid"]
    assert len(fluid) >= 3 and {s.restitution for s in fluid} >= {0.97, 0.99}
    assert all(s.n_particles / (RHO_CLOSE * s.width * s.length) < 0.6 for s in fluid)  # mean density of a fluid box
    decay = [t for t in full if t.extra["group"] == "decay"]
    exact = [t for t in decay if t.engine == "reference"]
    # r = 0.99 and 0.995, boxes 4 xi and 8 xi, two seeds each, and one LAMMPS run
    assert len(exact) == 8 and sum(t.engine == "lammps" for t in decay) == 1
    assert {t.scene.system.restitution for t in exact} == {0.99, 0.995}
    assert len({(t.scene.system.restitution, t.scene.system.length, t.scene.run.seed) for t in exact}) == 8
    for t in exact:  # mean rho/rho_c = 0.8 and L = 4 or 8 xi_paper, W = 20
        s = t.scene.system
        assert s.n_particles / (RHO_CLOSE * s.width * s.length) == pytest.approx(0.8, abs=2e-3)
        xi = 1.06 / (1 - s.restitution ** 2) ** 0.5
        assert min(abs(s.length / xi - 4), abs(s.length / xi - 8)) < 0.1 and s.width == 20


@pytest.mark.slow  # about 4.5 min on 2 cores (the report's theory sections); the default run's budget is 10 min
def test_report_sections_and_figures(tiny_reproduction):
    out, tasks, summaries = tiny_reproduction
    assert set(summaries) == {t.key for t in tasks}
    write_reproduction_report(out, tasks, summaries, quick=True, jobs=2, command_wall_time=1.0)
    text = (out / "report.md").read_text()
    for heading in ("Fig. 2", "Fig. 3", "joint fit", "Fig. 4", "Figs. 5-9", "equation of state", "## Runs"):
        assert heading in text
    for png in ("fig2_decay_length.png", "fig3_decay_length.png", "fig4_profiles.png",
                "fig5_temperature_split.png", "fig6_mean_free_path.png", "fig7_p_vx.png",
                "fig8_phi_collapse.png", "fig9_psi.png", "fig9_velocity_scale.png", "eos.png"):
        assert (out / png).stat().st_size > 1000, png
        assert png in text
    results = json.loads((out / "results.json").read_text())
    assert {"fig2", "fig3", "joint_fit", "fig4", "fig5to9", "eos", "decay_study", "closures"} <= set(results)
    for name in ("prefactor", "gamma"):  # every headline constant with both errors
        assert {name, f"{name}_stat", f"{name}_syst"} <= set(results["fig2"])
    assert {"prefactor_stat", "prefactor_syst"} <= set(results["fig3"])
    study = results["decay_study"]  # the tiny runs may be too noisy for any window: then none is tabulated
    assert len(study["runs"]) == 4 and len(study.get("c_loc", [])) == len(study.get("density_ratio", []))
    assert "## The headline numbers" in text and "~0.3" not in text


@pytest.mark.slow  # shares the tiny reproduction's 40 runs (1.5 min); reuse is tested by tests/test_api.py and tests/test_dask.py
def test_finished_runs_are_not_run_again(tiny_reproduction):
    out, tasks, _ = tiny_reproduction
    messages = []
    again = run_tasks(tasks, jobs=2, log=messages.append)
    assert set(again) == {t.key for t in tasks} and messages == []
