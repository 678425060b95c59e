"""The reproduction report, generated from tiny runs of the whole plan, so it cannot rot.

The runs are far too short for physics: this checks the machinery (the plan covers every
figure, runs go in parallel processes and are reused, every section and figure is written).
"""

import json

import pytest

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
    assert groups == {"fig2", "fig3", "fig4", "mixed", "fig5to9", "eos"}
    full = plan(tmp_path, quick=False)
    assert sum(t.extra["group"] == "fig2" for t in full) >= 5
    assert sum(t.extra["group"] == "fig3" for t in full) >= 5
    eos = [t for t in full if t.extra["group"] == "eos"]
    assert {t.engine for t in eos} == {"reference", "lammps"} and len(eos) >= 10
    assert {t.engine for t in full if t.extra["group"] == "fig4"} == {"reference", "lammps"}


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
    assert {"fig2", "fig3", "joint_fit", "fig4", "fig5to9", "eos"} <= set(results)


def test_finished_runs_are_not_run_again(tiny_reproduction):
    out, tasks, _ = tiny_reproduction
    messages = []
    again = run_tasks(tasks, jobs=2, log=messages.append)
    assert set(again) == {t.key for t in tasks} and messages == []
