"""``granlmp validate``'s inputs: tolerances (scene [validate] table, --tolerance) and seeds.

Bad input gives one line naming the field, exit status 2, before any run starts.
"""

import subprocess
import sys

import numpy as np
import pytest

from granlmp.paths import DEFAULT_SCENE
from granlmp.scene import VALIDATE_TOLERANCES, SceneError, load_scene, scene_from_dict
from granlmp.workflows.validate import PROFILES, SCALARS, TILTS, parse_tolerances
from granlmp.workflows.validate_report import _signed_pct

SMALL = {"name": "small", "system": {"n_particles": 40, "length": 10.0, "width": 6.0, "restitution": 0.9}}


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "granlmp.cli", *args], capture_output=True, text=True, timeout=120)


def test_every_quantity_with_a_default_is_compared():
    assert set(VALIDATE_TOLERANCES) == set(PROFILES) | set(TILTS) | set(SCALARS)


def test_tolerances_defaults_scene_table_and_command_line_in_that_order():
    scene = scene_from_dict(dict(SMALL, validate={"pressure_far_wall": 0.03, "temperature": "4%"}))
    tol, src = parse_tolerances(scene, ["pressure_far_wall=1%, density_ratio=0.02", "mean_temperature=2.5%"])
    assert tol["pressure_far_wall"] == 0.01 and src["pressure_far_wall"] == "command line"
    assert tol["temperature"] == 0.04 and src["temperature"] == "scene"
    assert tol["density_ratio"] == 0.02 and tol["mean_temperature"] == pytest.approx(0.025)
    assert tol["heated_wall_power"] == VALIDATE_TOLERANCES["heated_wall_power"]
    assert src["heated_wall_power"] == "default"


def test_quantities_the_scene_does_not_measure_are_not_compared():
    scene = scene_from_dict(dict(SMALL, measure={"mean_free_path": False}))
    tol, _ = parse_tolerances(scene, None)
    assert "mean_free_path" not in tol and "collision_rate" not in tol and "pressure_xx" in tol
    with pytest.raises(SceneError, match="--tolerance mean_free_path: the scene does not measure mean_free_path"):
        parse_tolerances(scene, ["mean_free_path=5%"])


@pytest.mark.parametrize("spec, expected", [
    ("pressure_far_wal=1%", "--tolerance pressure_far_wal: unknown quantity (did you mean 'pressure_far_wall'?)"),
    ("pressure_far_wall=-1%", "--tolerance pressure_far_wall: '-1%' is not a tolerance; allowed a fraction"),
    ("pressure_far_wall=abc", "--tolerance pressure_far_wall: 'abc' is not a tolerance"),
    ("pressure_far_wall", "--tolerance: 'pressure_far_wall' is not quantity=tolerance"),
    ("pressure_far_wall=", "--tolerance pressure_far_wall: '' is not a tolerance"),
])
def test_bad_tolerance_on_the_command_line_is_one_line_exit_2(tmp_path, spec, expected):
    res = run_cli("validate", "--out", str(tmp_path / "out"), "--tolerance", spec)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_tolerance_on_an_unmeasured_quantity_on_the_command_line(tmp_path):
    scene = tmp_path / "nomfp.toml"
    scene.write_text(load_scene(DEFAULT_SCENE).with_overrides({"measure.mean_free_path": False}).to_toml())
    res = run_cli("validate", str(scene), "--out", str(tmp_path / "out"), "--tolerance", "collision_rate=2%")
    assert res.returncode == 2
    assert res.stderr.strip() == ("granlmp: error: --tolerance collision_rate: the scene does not measure "
                                  "collision_rate (measure.mean_free_path = false)")


@pytest.mark.parametrize("args, expected", [(["--seeds", "1"], "--seeds: 1: one run has no scatter"),
                                            (["--seeds-lammps", "1"], "--seeds-lammps: 1: one run has no scatter"),
                                            (["--seeds-reference", "0"], "--seeds-reference: 0: one run"),
                                            (["--seeds", "many"], "--seeds: 'many' is not an integer; allowed >= 2")])
def test_too_few_seeds(tmp_path, args, expected):
    res = run_cli("validate", "--out", str(tmp_path / "out"), *args)
    assert res.returncode == 2 and expected in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_bad_validate_table_in_the_scene_is_one_line_exit_2(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text(DEFAULT_SCENE.read_text() + '\n[validate]\npressure_far_wall = "-2%"\n')
    for command in (["validate", str(scene), "--out", str(tmp_path / "out")], ["check", str(scene)]):
        res = run_cli(*command)
        assert res.returncode == 2
        assert res.stderr.strip().splitlines() == [
            f"granlmp: error: {scene}: validate.pressure_far_wall: '-2%' is not a tolerance; allowed a fraction "
            "in (0, 1] or a percentage, e.g. 0.02 or 2%"]


def test_check_prints_the_validate_table(tmp_path):
    scene = tmp_path / "tol.toml"
    scene.write_text(DEFAULT_SCENE.read_text() + '\n[validate]\npressure_far_wall = "3%"\n')
    res = run_cli("check", str(scene))
    assert res.returncode == 0
    assert "[validate]\npressure_far_wall = 0.03\n" in res.stdout


def test_validate_help_documents_the_exit_statuses():
    res = run_cli("validate", "--help")
    assert res.returncode == 0
    text = " ".join(res.stdout.split())
    for part in ("0 every quantity within", "1 any outside", "4 none outside, some unresolved", "--tolerance"):
        assert part in text


def test_signed_percentages_give_a_rounded_zero_no_sign_of_its_own():
    """A quantity against itself differs by round-off of either sign: both print +0.00%."""
    assert _signed_pct(-1e-17, 0.0036) == _signed_pct(1e-17, 0.0036) == "+0.00% ± 0.36%"
    assert _signed_pct(-0.0129) == "-1.29%" and _signed_pct(-0.00004) == "+0.00%"
    assert _signed_pct(float("nan")) == ""


def test_time_left_comes_from_each_engines_measured_cost():
    """Issue 27: the old estimate was (elapsed / runs done) x runs left, so one LAMMPS run of
    374 s made 7 runs left "44 min" when 6 of them were exact runs of 5 s.  The time left is
    each engine's mean cost times its runs left over the slots (a full queue), a run in flight
    counts its cost less what it has run, and an engine with no finished run is named apart."""
    from granlmp.workflows.runner import _left_words, time_left
    walls = {"reference": [0.3, 0.5], "lammps": [90.0, 110.0]}
    seconds, untimed = time_left(walls, [], ["lammps", "lammps"] + ["reference"] * 4, 2)
    assert seconds == pytest.approx((0.4 * 4 + 100.0 * 2) / 2) and untimed == {}
    assert time_left({"reference": [10.0]}, [], ["reference"], 4)[0] == pytest.approx(10.0)  # one run: one slot
    assert time_left({"lammps": [374.0]}, [("lammps", 300.0)], [], 2)[0] == pytest.approx(74.0)
    seconds, untimed = time_left({"lammps": [374.0], "reference": []}, [("lammps", 374.0)], ["reference"] * 6, 2)
    assert seconds == 0.0 and untimed == {"reference": 6}
    words = _left_words({"reference": [20.0], "lammps": []}, [], ["reference"] * 2 + ["lammps"] * 4, 2)
    assert words.startswith("about 0.3 min at the measured cost") and words.endswith("plus 4 lammps runs not timed yet")


def test_the_kernel_cache_is_cold_in_an_empty_numba_cache_dir(tmp_path, monkeypatch):
    from granlmp.workflows.runner import kernel_cache_cold
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert kernel_cache_cold()


def test_validate_figures_are_labelled_in_words(tmp_path):
    """deviations.png's axes say which quantity in words, profiles.png's with units."""
    import matplotlib.pyplot as plt
    from granlmp.analysis.stats.agreement import compare_profile_runs, compare_scalar_runs
    from granlmp.workflows import validate as v
    rng = np.random.default_rng(0)
    x = np.linspace(0.5, 9.5, 10)
    runs = {e: [v.RunValues(x, np.ones(10, bool), {"density_ratio": 1 + 0.01 * rng.standard_normal(10)},
                            {"pressure_far_wall": 1 + 0.01 * rng.standard_normal()}) for _ in range(4)]
            for e in ("reference", "lammps")}
    results = [compare_profile_runs("density_ratio", x, [r.profiles["density_ratio"] for r in runs["reference"]],
                                    [r.profiles["density_ratio"] for r in runs["lammps"]], 0.02),
               compare_scalar_runs("pressure_far_wall", [r.scalars["pressure_far_wall"] for r in runs["reference"]],
                                   [r.scalars["pressure_far_wall"] for r in runs["lammps"]], 0.02)]
    captured = []
    monkeypatch = pytest.MonkeyPatch()
    monkeypatch.setattr(v, "save_figure", lambda fig, path: captured.append(fig))
    try:
        v._write_figures(tmp_path, runs, results, None)
    finally:
        monkeypatch.undo()
    profiles, deviations = captured
    assert profiles.axes[0].get_ylabel() == r"density $\rho/\rho_c$"
    assert deviations.axes[0].get_ylabel() == "D of the density profile rho/rho_c [%]"
    assert [t.get_text() for t in deviations.axes[1].get_yticklabels()] == ["far-wall pressure"]
    plt.close("all")
