"""The tradeoff machinery on a tiny scene and grid (``granlmp tradeoff --quick``), and its statistics."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granlmp.analysis.stats.ensemble import Ensemble, pareto_front, profile_errors, wall_time_for_error
from granlmp.scene import SceneError
from granlmp.workflows.tradeoff_grid import parse_settings

TINY = (Path(__file__).parent / "scenes" / "tiny.toml").read_text()


def test_profile_errors_noise_correction():
    """Two profiles equal up to noise of the size of their error bars: sys ~ 0, rel ~ noise.

    Synthetic: b exact, a = b + noise of standard deviation s in each of 400 bins, errors s.
    E[(a-b)^2] = s^2 while the subtracted noise variance is s_a^2 + s_b^2 = 2 s^2 (both
    errors given as s), so the excess is negative and sys is clipped to 0; with a true 5%
    shift added, sys recovers it to a few tenths of a percent.
    """
    rng = np.random.default_rng(1)
    x = np.arange(400.0)
    b = np.full(400, 2.0)
    s = np.full(400, 0.02)  # 1% relative
    a = b + rng.normal(0, 0.02, 400)
    prof = lambda v, e: {"x": x, "q": v, "q_err": e}
    e0 = profile_errors(prof(a, s), prof(b, s), "q", 20, 20)
    assert e0["sys"] == 0.0
    assert e0["rel"] == pytest.approx(0.01 * math.sqrt(2 / math.pi), rel=0.15)
    e1 = profile_errors(prof(a * 1.05, s), prof(b, s / 1e3), "q", 20, 20)
    assert e1["sys"] == pytest.approx(0.05, abs=0.005)
    assert e1["max_abs_z"] > e1["z_bound"]


def test_pareto_front_and_wall_time_scaling():
    cost = np.array([1.0, 2.0, 3.0, 4.0, np.nan])
    err = np.array([0.5, 0.6, 0.1, 0.1, 0.0])
    assert pareto_front(cost, err).tolist() == [0, 2]
    # a 2% error bar needs 4x the sampling time for 1% (no equilibration: wall time 4x too)
    assert wall_time_for_error(10.0, 0.0, 100.0, 0.02, 0.01) == pytest.approx(40.0)


def test_ensemble_errors_leave_one_out():
    """Seeds drawn with a known sigma: the ensemble recovers it, and a seed scores at the floor."""
    rng = np.random.default_rng(2)
    x = np.arange(50.0)
    profs = [{"x": x, "q": 1.0 + rng.normal(0, 0.03, 50), "q_err": np.full(50, 0.01)} for _ in range(8)]
    ens = Ensemble(profs)
    assert ens.mean_relative_sigma("q") == pytest.approx(0.03, rel=0.15)
    assert ens.block_error_check("q", 10)["rms_ratio"] == pytest.approx(3.0, rel=0.15)
    e = ens.errors(profs[0], "q", leave_out=0)
    assert e["rel"] == pytest.approx(0.03 * math.sqrt(1 + 1 / 7) * math.sqrt(2 / math.pi), rel=0.3)
    assert e["max_abs_z"] < e["z_bound"]
    # a mean of 4 runs shifted by 3 sigma/2 per bin: resolved as a mean (error sigma/2), not as one run
    shifted = {"x": x, "q": np.mean([p["q"] for p in profs[:4]], axis=0) + 0.045}
    assert ens.errors(shifted, "q", n_runs=4)["chi2_dof"] > 2 * ens.errors(shifted, "q", n_runs=1)["chi2_dof"]


def test_tradeoff_command_quick(tmp_path):
    """`granlmp tradeoff --quick` end to end: csv, md, png and json, a refused row, no NaN text."""
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "granlmp.cli", "tradeoff", str(scene), "--out", str(out),
                           "--quick"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("tradeoff.csv", "tradeoff.md", "tradeoff.png", "tradeoff.json"):
        assert (out / name).exists(), name
    with open(out / "tradeoff.csv") as fh:
        rows = list(csv.DictReader(fh))
    by_key = {r["key"]: r for r in rows}
    assert by_key["lammps_hooke_k1e03_s15"]["status"] == "refused"
    assert "lammps.stiffness" in by_key["lammps_hooke_k1e03_s15"]["message"]
    ran = by_key["lammps_hooke_k1e05_s15"]
    assert ran["status"] == "complete"
    assert float(ran["wall_time_s"]) > 0 and float(ran["atom_steps_per_second"]) > 0
    # effective restitution at the default: within 1.5% of (1 - r) (tests/test_lammps_engine.py)
    assert abs(float(ran["restitution_relative_error"])) < 0.015
    for q in ("density_ratio", "temperature", "mean_free_path", "pressure_xx"):
        assert float(ran[f"{q}_rel"]) >= 0 and float(ran[f"{q}_sys"]) >= 0
        # the verdicts' interval of D (one LAMMPS run, the reference seeds' scatter as its error)
        assert float(ran[f"{q}_D_lo"]) < float(ran[f"{q}_D"]) < float(ran[f"{q}_D_hi"])
    assert "reference_seed2" in by_key and "reference_tc0.0001" in by_key
    text = (out / "tradeoff.csv").read_text() + (out / "tradeoff.md").read_text()
    assert "nan" not in text.lower().replace("mean_free_path", "")
    js = json.loads((out / "tradeoff.json").read_text())
    assert js["speed"]["interpreted"]["compiled"] is False and js["speed"]["compiled"]["compiled"] is True
    assert "| 1% |" in (out / "tradeoff.md").read_text()


def test_parse_settings():
    assert [s.key for s in parse_settings("hooke:1e5:15, hertz:1e6:5")] == [
        "lammps_hooke_k1e05_s15", "lammps_hertz_k1e06_s5"]
    with pytest.raises(SceneError, match="--settings"):
        parse_settings("soft:1e5:15")
    with pytest.raises(SceneError, match="model:stiffness:steps"):
        parse_settings("hooke:1e5")


def test_settings_cells_use_the_verdicts():
    """The cheapest setting *within* a tolerance; "unresolved at this effort" where the intervals
    are too wide to tell, never a setting that merely shows no resolved error."""
    from granlmp.workflows.tradeoff_report import _settings_cell, cheapest, tightest_verdict

    def row(key, model, wall, lo, hi):
        r = {"key": key, "normal_model": model, "stiffness": 1e5, "steps_per_contact": 15.0, "wall_time_s": wall}
        r.update({"density_ratio_D": (lo + hi) / 2, "density_ratio_D_lo": lo, "density_ratio_D_hi": hi})
        return r

    precise = row("precise", "hooke", 10.0, -0.004, 0.006)   # within 1%
    cheap_noisy = row("noisy", "hertz", 2.0, -0.02, 0.03)    # straddles 1% and 3%
    off = row("off", "hooke", 1.0, 0.04, 0.06)               # outside 3%
    runs = [precise, cheap_noisy, off]
    assert cheapest(runs, ("density_ratio",), 0.01) is precise
    assert cheapest(runs, ("density_ratio",), 0.10) is off  # within 10% and the cheapest
    cell, js = _settings_cell([cheap_noisy, off], ("density_ratio",), 0.01)
    assert "unresolved at this effort" in cell and js["verdict"] == "unresolved" and js["key"] == "noisy"
    assert "2.50%" in cell  # the interval's half-width that could not tell
    cell, js = _settings_cell([off], ("density_ratio",), 0.03)
    assert cell.startswith("none in the grid") and js["verdict"] == "outside"
    # rows as read back from tradeoff.csv are text
    text_row = {k: str(v) for k, v in precise.items()}
    assert tightest_verdict(text_row, "density_ratio") == "within 1%"
    assert tightest_verdict(off, "density_ratio") == "within 10%"
    assert tightest_verdict({"density_ratio_D_lo": "", "density_ratio_D_hi": ""}, "density_ratio") == "unresolved at 10%"


# ----------------------------------------------------------------------------- the answer (--tolerance, --budget)
def _answer_options(tmp_path, text=TINY, **kw):
    from granlmp.workflows.tradeoff import TradeoffOptions
    scene = tmp_path / "tiny.toml"
    scene.write_text(text)
    base = dict(scene=str(scene), out=tmp_path / "out", tolerance="density_ratio=5%", budget="10m",
                settings="hooke:1e5:15,hertz:1e5:5", reference_seeds=4, max_looks=2)
    base.update(kw)
    return TradeoffOptions(**base)


@pytest.mark.parametrize("field, kw, match", [
    ("--tolerance", {"tolerance": "mean_free_path=3%", "text": TINY + "mean_free_path = false\n"},
     "does not measure"),
    ("--tolerance", {"tolerance": "density=1%"}, "unknown quantity"),
    ("--budget", {"budget": "soon"}, "not a duration"),
    ("--budget", {"budget": "0.1s"}, "less than one LAMMPS run"),
    ("--settings", {"settings": ""}, "empty"),
    ("--settings", {"settings": "hooke:1e3:15"}, "no setting LAMMPS runs"),
])
def test_answer_bad_input_names_the_field(tmp_path, field, kw, match):
    """Each bad input is one SceneError (exit 2) naming the field, before any run."""
    from granlmp.workflows.tradeoff import tradeoff
    opts = _answer_options(tmp_path, **kw)
    with pytest.raises(SceneError, match=match) as err:
        tradeoff(opts)
    assert str(err.value).startswith(field) and "\n" not in str(err.value)
    assert not (tmp_path / "out" / "runs").exists()


def test_parse_budget_and_tolerances():
    from granlmp.scene import load_scene
    from granlmp.workflows.tradeoff_grid import answer_tolerances, parse_budget
    assert [parse_budget(t) for t in ("45s", "30m", "2h", "90")] == [45.0, 1800.0, 7200.0, 90.0]
    scene = load_scene("inputs/scenes/demo.toml")
    tol = answer_tolerances(scene, "density_ratio=1%,pressure_far_wall=2%")
    assert tol == pytest.approx({"density_ratio": 0.01, "pressure_far_wall": 0.02})
    assert answer_tolerances(scene, "temperature") == {"temperature": 0.05}  # validate's default
    assert set(answer_tolerances(scene, None)) == {"density_ratio", "pressure_far_wall"}


def _tradeoff_cli(args: list[str]) -> int:
    """`granlmp tradeoff` through granlmp.cli.main where its parser takes --budget, else the
    same options straight to granlmp.workflows.tradeoff.tradeoff."""
    from granlmp import cli
    sub = cli.build_parser("tradeoff")._subparsers._group_actions[0].choices["tradeoff"]
    if any("--budget" in a.option_strings for a in sub._actions):
        return cli.main(["tradeoff"] + args)
    from granlmp.workflows.tradeoff import TradeoffOptions, tradeoff
    opt = dict(zip(args[1::2], args[2::2]))
    return tradeoff(TradeoffOptions(scene=args[0], out=opt["--out"], tolerance=opt["--tolerance"],
                                    budget=opt["--budget"], settings=opt["--settings"], quiet=False))


def test_answer_tiny_scene_budget_then_resumed(tmp_path, capsys, monkeypatch):
    """A real tiny scene: a budget spent by the reference runs (unresolved, no LAMMPS run),
    then the same OUT with a budget that lets the rule run out its looks (the reference runs
    reused, untouched), then once more (every run reused, the same answer)."""
    from granlmp.analysis.stats import sequential
    from granlmp.analysis.stats.sequential import ANSWERS
    monkeypatch.setattr(sequential, "MAX_LOOKS", 2)  # 3 + 2 LAMMPS seeds a candidate, 5 reference seeds
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out = tmp_path / "out"
    args = [str(scene), "--tolerance", "density_ratio=5%", "--settings", "hooke:1e5:15,hertz:1e5:5",
            "--out", str(out)]
    assert _tradeoff_cli(args + ["--budget", "1s"]) == 0
    first = json.loads((out / "answer.json").read_text())
    assert first["answer"] == "unresolved" and first["budget_stopped"] and first["runs"]["lammps"] == 0
    stdout = capsys.readouterr().out
    assert stdout.splitlines()[0] == (out / "tradeoff.md").read_text().splitlines()[0]
    assert stdout.startswith("unresolved within the budget")
    ref_summary = out / "runs" / "reference_seed3" / "summary.json"
    stamp = ref_summary.stat().st_mtime_ns

    assert _tradeoff_cli(args + ["--budget", "10m"]) == 0
    second = json.loads((out / "answer.json").read_text())
    assert ref_summary.stat().st_mtime_ns == stamp  # reused, not run again
    assert second["answer"] in ANSWERS and second["runs"]["reference_full_length"] == 5
    assert second["runs"]["reference"] == 5 + 8  # and the short runs of the noise's scaling
    assert second["runs"]["lammps"] in (6, 8, 10)  # first round 3 + 3, then 2 more to the open ones
    for q in ("difference", "low", "high", "tolerance", "verdict"):
        assert q in second["quantities"]["density_ratio"]
    assert second["quantities"]["density_ratio"]["tolerance"] == pytest.approx(0.05)
    if second["answer"] == "certified":
        assert second["setting"] in ("hooke:1e5:15", "hertz:1e5:5") and second["cost_per_run_s"] > 0
        assert capsys.readouterr().out.startswith("cheapest within tolerances: ")
    # the pairing, measured on these real runs (6 pairs or more), and used only where it helps
    pair = second["pairing"]["density_ratio"]
    assert pair["paired_over_unpaired_error"] > 0
    assert pair["used"] == (pair["paired_over_unpaired_error"] < sequential.PAIRING_GAIN)
    assert (out / "tradeoff.png").stat().st_size > 0
    # the run length, chosen from the reference runs before any LAMMPS run, and the LAMMPS runs made at it
    rl = second["run_length"]
    assert rl["factor"] in sequential.RUN_LENGTHS and set(rl["expected"]) == {f"{f:g}" for f in sequential.RUN_LENGTHS}
    import tomllib
    made = {tomllib.loads(p.read_text())["run"]["sampling_time"] for p in (out / "runs").glob("lammps_*_seed*/scene.toml")}
    assert made == {rl["factor"] * 6.0} and rl["lammps_sampling_time"] == pytest.approx(rl["factor"] * 6.0)
    assert rl["factor"] == 1 or all("_x" in p.name for p in (out / "runs").glob("lammps_*_seed*"))

    lammps_summary = next((out / "runs").glob("lammps_*_seed3/summary.json"))
    stamp = lammps_summary.stat().st_mtime_ns
    assert _tradeoff_cli(args + ["--budget", "10m"]) == 0
    third = json.loads((out / "answer.json").read_text())
    assert lammps_summary.stat().st_mtime_ns == stamp
    assert (third["answer"], third["runs"], third["quantities"]) == (second["answer"], second["runs"],
                                                                      second["quantities"])
    assert third["wall_s"] < second["wall_s"]


def test_readme_leads_with_the_answers(tmp_path):
    """The summary README puts each answer's line (from its answer.json) first."""
    from granlmp.workflows.tradeoff_report import readme
    d = tmp_path / "demo"
    d.mkdir()
    line = "unresolved within the budget: about 40 min more would decide between A and B; 3 LAMMPS runs"
    rl = {"factor": 1, "lammps_sampling_time": 1500.0,
          "expected": {"1": {"seconds": 129.8}, "2": {"seconds": 209.4}, "4": {"seconds": None}}}
    (d / "answer.json").write_text(json.dumps({"line": line, "command": "granlmp tradeoff demo.toml", "run_length": rl}))
    text = readme([str(d)])
    assert f"- [demo](demo/tradeoff.md): {line} (`granlmp tradeoff demo.toml`)" in text
    assert "sampled 1500 (1x the scene's)" in text and "1x 2.2 min; 2x 3.5 min; 4x not within the looks" in text
    assert text.index("The answer") < text.index("| scene |")
