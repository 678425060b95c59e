"""``granlmp validate --budget``: the sequential stopping of granlmp.analysis.stats.sequential on a
real tiny scene through the command line (stopped by resolved verdicts, by the budget, then
resumed), its bad input, and the looks' correction against agreement.py's intervals."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from granlmp import cli
from granlmp.workflows import validate as validate_mod
from granlmp.analysis.stats import sequential
from granlmp.analysis.stats.agreement import compare_profile_runs, compare_scalar_runs

TINY = (Path(__file__).parent / "scenes" / "tiny.toml").read_text() + "mean_free_path = false\n"
#: every quantity the tiny scene measures, at the widest tolerance allowed (100%): resolved at the first look
LOOSE = "[validate]\n" + "\n".join(f'{q} = "100%"' for q in (
    "density_ratio", "density_tilt", "temperature", "temperature_plus", "temperature_minus", "pressure_xx",
    "pressure_far_wall", "pressure_side_walls", "mean_pressure_xx", "compressibility_far_wall_mid",
    "heated_wall_power", "mean_temperature")) + "\n"


def _scene(tmp_path, text=TINY, name="tiny.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("budget, match", [("soon", "is not a duration"), ("1e-4s", "less than one run of each engine")])
def test_bad_budget_is_one_line_naming_it_exit_2(tmp_path, capsys, budget, match):
    out = tmp_path / "out"
    assert cli.main(["validate", _scene(tmp_path), "--budget", budget, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--budget" in err and match in err, err
    assert not out.exists()  # refused before anything is written


def test_schedule_and_the_corrected_interval():
    """The looks' schedule keeps the first look's ratio; a corrected look is agreement.py's
    interval at 1 - 10%/max_looks on dof min(Welch, n_LAMMPS - 1), its verdict redone."""
    assert sequential.schedule(12, 3, 4) == [(12, 3), (20, 5), (28, 7), (36, 9)]
    assert sequential.schedule(3, 2, 2) == [(3, 2), (6, 4)]
    rng = np.random.default_rng(7)
    a, b = 1 + 0.02 * rng.normal(size=12), 1.01 + 0.02 * rng.normal(size=3)
    ag = compare_scalar_runs("q", a, b, 0.05)
    c = sequential.corrected_agreement(ag, 8)
    dof = min(ag.dof, 2.0)
    half = stats.t.isf((1 - sequential.look_confidence(8)) / 2, dof) * ag.error
    assert c.confidence == pytest.approx(1 - 0.1 / 8) and c.dof == pytest.approx(dof)
    assert c.interval == pytest.approx((ag.relative_difference - half, ag.relative_difference + half))
    assert c.relative_difference == ag.relative_difference and c.error == ag.error
    assert c.interval[1] - c.interval[0] > ag.interval[1] - ag.interval[0]  # wider than the single look's
    # a verdict within at one look, unresolved once corrected, gets its effort
    tol = 1.02 * max(abs(x) for x in ag.interval)
    single, corr = compare_scalar_runs("q", a, b, tol), sequential.corrected_agreement(compare_scalar_runs("q", a, b, tol), 8)
    assert single.verdict == "within" and corr.verdict == "unresolved" and corr.effort.factor > 1
    # a profile keeps its bins and its engine columns
    x = np.arange(4.0)
    pa, pb = 1 + 0.01 * rng.normal(size=(6, 4)), 1 + 0.01 * rng.normal(size=(4, 4))
    ap = compare_profile_runs("p", x, pa, pb, 0.05)
    cp = sequential.corrected_agreement(ap, 4)
    assert cp.bins is ap.bins and (cp.a, cp.b) == (ap.a, ap.b) and cp.dof <= 3


def _validate(args, monkeypatch, max_looks):
    monkeypatch.setattr(validate_mod, "MAX_LOOKS", max_looks)  # read at the call: the looks' schedule and confidence
    return cli.main(["validate"] + args + ["--quiet"])


def _measured(agreement: dict) -> bool:
    """A D was measured (validate.json writes NaN as null)."""
    d = agreement["relative_difference"]
    return d is not None and math.isfinite(d)


def _seeds(out):
    return sorted(p.name for p in out.glob("*_seed*"))


def test_budget_spent_part_way_then_resumed_then_stopped_by_the_verdicts(tmp_path, capsys, monkeypatch):
    """Through the command line on a real tiny scene (a LAMMPS run about 0.5 s):

    1. a budget of 0.5 s is spent by the first run of each engine: both kept, one line, exit 3;
    2. the same --out with 10 min goes on from them (not run again); at validate's default
       tolerances the tiny scene stays unresolved, so it adds seeds until both looks (2 + 2,
       then 4 + 4 runs) are spent: exit 4 or 1, the second look's intervals at 1 - 10%/3 = 96.67%
       (two thirds of the 10% spent at the first look, at 93.33%);
    3. the same runs against tolerances of 100% (a scene [validate] table, no part of a run)
       with 4 looks: every quantity is resolved before the last look, so it stops there and adds
       no seed of the next look although the budget and the looks allow it.
    """
    scene, out = _scene(tmp_path), tmp_path / "out"
    seeds = ["--seeds-reference", "2", "--seeds-lammps", "2", "--out", str(out)]
    assert _validate([scene, "--budget", "0.5s"] + seeds, monkeypatch, 2) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--budget 0.5 s was spent before the first look" in err[0], err
    assert "goes on from them" in err[0]
    assert _seeds(out) == ["lammps_seed3", "reference_seed3"]
    stamp = (out / "lammps_seed3" / "summary.json").stat().st_mtime_ns
    assert not (out / "validate.json").exists()

    status = _validate([scene, "--budget", "10m"] + seeds, monkeypatch, 2)
    assert (out / "lammps_seed3" / "summary.json").stat().st_mtime_ns == stamp  # reused, not run again
    found = json.loads((out / "validate.json").read_text())
    seq = found["sequential"]
    assert seq["schedule"] == [[2, 2], [4, 4]] and seq["max_looks"] == 2
    assert seq["stopped_by"] == "looks spent" and seq["looks"] == 2, seq
    assert seq["runs_compared"] == {"reference": 4, "lammps": 4}
    assert any(a["verdict"] == "unresolved" and _measured(a) for a in found["agreements"])
    assert status in (1, 4)
    assert seq["confidences"] == pytest.approx([1 - 0.2 / 3, 1 - 0.1 / 3])
    assert all(a["confidence"] == pytest.approx(1 - 0.1 / 3) for a in found["agreements"])
    report = (out / "report.md").read_text()
    assert "(96.67% interval)" in report and "stopped because its 2 looks were spent" in report
    assert "66.7% of it at the first look (its interval at 93.33%)" in report
    stamps = {p.name: (p / "summary.json").stat().st_mtime_ns for p in out.glob("*_seed*")}

    loose = _scene(tmp_path, TINY + LOOSE, "loose.toml")
    status = _validate([loose, "--budget", "10m"] + seeds, monkeypatch, 4)
    found = json.loads((out / "validate.json").read_text())
    seq = found["sequential"]
    assert seq["stopped_by"] == "resolved" and seq["looks"] < 4, seq
    made = seq["schedule"][seq["looks"] - 1]
    assert seq["runs_compared"] == {"reference": made[0], "lammps": made[1]}
    now = {p.name: (p / "summary.json").stat().st_mtime_ns for p in out.glob("*_seed*")}
    assert {k: v for k, v in now.items() if k in stamps} == stamps  # the earlier runs reused
    assert len(now) == max(made[0], 4) + max(made[1], 4)  # no seed of the next look
    measured = [a for a in found["agreements"] if _measured(a)]
    assert measured and all(a["verdict"] == "within" for a in measured)
    assert status == (0 if len(measured) == len(found["agreements"]) else 4)  # the unmeasured: unresolved
    assert "stopped because every quantity was resolved" in (out / "report.md").read_text()


def test_false_within_rate_of_the_looks_under_optional_stopping():
    """validate's looks (its schedule from the fixed design's 16 + 4: 16 + 4, 24 + 6, 32 + 8,
    40 + 10, two thirds of the error rate at the first look) on a synthetic quantity whose true D
    sits on its 2% tolerance, 2% noise a run on both engines, stopping at the first resolved
    verdict: over 400 seeded draws the corrected rule calls it within less than 5% of the time
    (its rate plus twice its binomial error); at the uncorrected 90% (400 draws) it exceeds 5% by
    twice its error.  Measured at 2000 draws each (seed 77): 0.75% corrected, 10.3% uncorrected."""
    rng = np.random.default_rng(77)
    points = sequential.schedule(*validate_mod.SEQUENTIAL_FIRST, validate_mod.MAX_LOOKS)
    levels = sequential.look_confidences(validate_mod.MAX_LOOKS, first_share=validate_mod.FIRST_SHARE)
    assert points[0] == (16, 4) and levels[0] == pytest.approx(1 - 0.2 / 3)
    assert sum(1 - c for c in levels) == pytest.approx(0.1)  # the union bound's total: 10% two-sided
    rates = {}
    for corrected, draws in ((True, 400), (False, 400)):
        hits = 0
        for _ in range(draws):
            a = 1 + 0.02 * rng.normal(size=points[-1][0])
            b = 1.02 * (1 + 0.02 * rng.normal(size=points[-1][1]))
            for (n_a, n_b), level in zip(points, levels):
                ag = compare_scalar_runs("q", a[:n_a], b[:n_b], 0.02)
                ag = sequential.corrected_agreement(ag, len(points), level=level) if corrected else ag
                if ag.verdict != "unresolved":
                    hits += ag.verdict == "within"
                    break
        rates[corrected] = hits / draws
    p = rates[True]
    assert p + 2 * math.sqrt(max(p * (1 - p), 1 / 400) / 400) < 0.05, rates
    assert rates[False] > 0.05 + 2 * math.sqrt(0.05 * 0.95 / 400), rates


def test_the_demo_resolves_at_the_first_look():
    """FIRST_SHARE's reason, on the committed demo (docs/demo/validate.json, 16 + 4 runs at the
    fixed 90%): every one of its quantities is within at the first look's corrected level (dof
    bounded by 3), and at an equal split over the looks (97.5%) some would not be."""
    found = json.loads((Path(__file__).parents[1] / "docs" / "demo" / "validate.json").read_text())
    first = sequential.look_confidences(validate_mod.MAX_LOOKS, first_share=validate_mod.FIRST_SHARE)[0]

    def verdicts(level):
        out = []
        for a in found["agreements"]:
            assert a["runs_a"] == 16 and a["runs_b"] == 4
            dof = min(a["dof"], a["runs_b"] - 1)
            half = stats.t.isf((1 - level) / 2, dof) * a["error"]
            out.append(abs(a["relative_difference"]) + half < a["tolerance"])
        return out

    assert len(found["agreements"]) == 14 and all(verdicts(first))
    assert not all(verdicts(sequential.look_confidence(validate_mod.MAX_LOOKS)))
