"""The sequential stopping rule of ``granlmp tradeoff`` (granlmp.analysis.stats.sequential) on
synthetic engines of known offset and noise: every answer reached, and the false-"within"
rate under optional stopping."""

import math

import numpy as np
import pytest

from granlmp.analysis.stats.sequential import (COST_RESOLUTION, MAX_LOOKS, PAIRING_GAIN, Search, drive, estimate, look_confidence,
                                               pairing_gain)

K_REF = 40


def reference(rng, sigma=0.02, k=K_REF):
    """The exact engine: value 1 with seed scatter sigma, and each seed's standard deviate."""
    z = rng.normal(size=k)
    return {s: 1.0 + sigma * z[s] for s in range(k)}, z


def engine(rng, z_ref, offsets: dict, sigma=0.02, rho=0.0, cost=None):
    """A synthetic LAMMPS: candidate c's run of seed s is (1 + offsets[c]) + sigma (rho z_s +
    sqrt(1 - rho^2) e); z_s the reference's deviate of the same seed (pairing).  Returns
    run_round for :func:`drive`, seeds counted per candidate from 0."""
    def run_round(plan, search):
        wall = 0.0
        for name, n in plan:
            c = search.candidates[name]
            for _ in range(n):
                s = len(c.runs)
                zs = z_ref[s] if s < len(z_ref) else rng.normal()
                sg = sigma[name] if isinstance(sigma, dict) else sigma
                v = 1.0 + offsets[name] + sg * (rho * zs + math.sqrt(1 - rho ** 2) * rng.normal())
                search.observe(name, s, {"q": v})
                wall += c.cost
        return wall
    return run_round


def search_of(rng, offsets, costs, tol=0.02, sigma_l=0.02, rho=0.0, **kw):
    ref, z = reference(rng)
    s = Search(costs, {"q": tol}, {"q": ref}, **kw)
    run = engine(rng, z, offsets, sigma_l, rho)
    return s, (lambda plan: run(plan, s))


def test_certified_cheapest_within():
    """Cheapest 10% off (outside 2%), the next exact (within), the dearest exact too: the
    middle one is certified, the dearest never run once it is."""
    rng = np.random.default_rng(11)
    s, run = search_of(rng, {"cheap": 0.10, "mid": 0.0, "dear": 0.0}, {"cheap": 1.0, "mid": 2.0, "dear": 4.0},
                       width=1)
    out = drive(s, run)
    d = out["decision"]
    assert d.answer == "certified" and d.chosen == "mid"
    assert s.candidates["cheap"].status == "outside"
    assert not s.candidates["dear"].runs
    e = s.candidates["mid"].estimates["q"]
    assert -0.02 < e.low < e.high < 0.02


def test_none_when_every_candidate_is_outside():
    rng = np.random.default_rng(12)
    s, run = search_of(rng, {"a": 0.08, "b": -0.10}, {"a": 1.0, "b": 3.0})
    d = drive(s, run)["decision"]
    assert d.answer == "none" and d.chosen is None and d.closest == "a"


def test_unresolved_when_the_budget_is_spent():
    """An offset of 1% against 2% with 5% noise needs ~(t 5%/sqrt(n) / 1%)^2 runs: two rounds
    (5 runs of cost 1) do not decide it; the rule says how many more would."""
    rng = np.random.default_rng(13)
    s, run = search_of(rng, {"a": 0.01}, {"a": 1.0}, sigma_l=0.05)
    out = drive(s, run, budget_s=5.5, jobs=1)
    d = out["decision"]
    assert out["budget_stopped"] and out["rounds"] == 2 and out["spent_s"] == pytest.approx(5.0)
    assert d.answer == "unresolved" and d.open == ["a"]
    assert d.more_runs["a"] > 0
    assert math.isfinite(s.seconds_to_decide(d))


def test_unresolved_when_a_cheaper_candidate_exhausts_its_looks():
    """A cheaper candidate sitting on the tolerance keeps the dearer within one from being certified."""
    rng = np.random.default_rng(14)
    s, run = search_of(rng, {"edge": 0.02, "good": 0.0}, {"edge": 1.0, "good": 2.0},
                       sigma_l={"edge": 0.03, "good": 0.002}, max_looks=3)
    d = drive(s, run)["decision"]
    assert s.candidates["good"].status == "within"
    assert s.candidates["edge"].status in ("exhausted", "outside")
    if s.candidates["edge"].status == "exhausted":
        assert d.answer == "unresolved" and d.open == ["edge", "good"]
    else:
        assert d.answer == "certified"


def test_a_cost_within_the_resolution_is_no_cheaper():
    """The same undecided cheaper candidate as above, but 1% cheaper instead of 2x: costs that close are
    one cost (COST_RESOLUTION), so the within one is certified at once; at 2x cheaper it still waits."""
    rng = np.random.default_rng(14)
    s, run = search_of(rng, {"edge": 0.02, "good": 0.0}, {"edge": 1.98, "good": 2.0},
                       sigma_l={"edge": 0.03, "good": 0.002}, max_looks=3)
    d = drive(s, run)["decision"]
    assert s.candidates["good"].status == "within" and 1.98 > 2.0 * (1 - COST_RESOLUTION)
    assert d.answer == "certified" and d.chosen == "good"


def test_false_within_rate_under_optional_stopping():
    """True D exactly at the tolerance (2%), noise 2% a run, looks after 3, 5, ... 17 seeds,
    stopping at the first resolved verdict.  1000 seeded draws: the corrected rule's false-
    within rate plus twice its binomial error sqrt(p(1-p)/1000) (0.69% at p = 5%) must be below
    5%; the plain 90% interval at every look (500 draws) exceeds 5% by twice its error (the
    correction is needed).  Measured: 0.80% +- 0.28% and 11.6% +- 1.4% (seed 2024)."""
    rng = np.random.default_rng(2024)
    rates = {}
    for corrected, draws in ((True, 1000), (False, 500)):
        hits = 0
        for _ in range(draws):
            s, run = search_of(rng, {"a": 0.02}, {"a": 1.0}, corrected=corrected)
            hits += drive(s, run)["decision"].answer == "certified"
        rates[corrected] = hits / draws
    p = rates[True]
    assert p + 2 * math.sqrt(max(p * (1 - p), 1 / 1000) / 1000) < 0.05, rates
    assert rates[False] > 0.05 + 2 * math.sqrt(0.05 * 0.95 / 500), rates


def test_look_confidence_and_estimate_against_agreement():
    """Each look's interval is agreement.py's (delta-method error, t quantile) at 1 - 10%/max_looks,
    on Welch's dof bounded by the LAMMPS runs' n - 1."""
    from scipy import stats
    from granlmp.analysis.stats.agreement import compare_scalar_runs
    assert look_confidence(8) == pytest.approx(1 - 0.1 / 8) and MAX_LOOKS >= 4
    rng = np.random.default_rng(3)
    ref = {s: v for s, v in enumerate(1 + 0.02 * rng.normal(size=10))}
    lmp = {s: v for s, v in enumerate(1.01 + 0.03 * rng.normal(size=4))}
    e = estimate(ref, lmp, 0.05, 0.9)
    ag = compare_scalar_runs("q", list(ref.values()), list(lmp.values()), 0.05)
    assert e.difference == pytest.approx(ag.relative_difference)
    assert e.error == pytest.approx(ag.error)
    assert e.dof == pytest.approx(min(ag.dof, 3)) and ag.dof > 3
    half = stats.t.isf(0.05, min(ag.dof, 3)) * ag.error
    assert (e.low, e.high) == pytest.approx((ag.relative_difference - half, ag.relative_difference + half))


def test_pairing_measured_and_used_only_where_it_helps():
    """Runs correlated with the reference's seed by rho = 0.95: the paired error is well below
    the unpaired (gain sqrt(2 (1 - rho) / (1 + n/40)) ~ 0.3 at n = 6 pairs), so pairing is
    chosen; uncorrelated runs: pairing costs (gain ~ sqrt(2 / (1 + 6/40)) = 1.3), not used.
    A tolerance of 0.5% keeps the search going past the 6 pairs of the decision."""
    for rho, used in ((0.95, True), (0.0, False)):
        rng = np.random.default_rng(5)
        s, run = search_of(rng, {"a": 0.0}, {"a": 1.0}, rho=rho, tol=0.005)
        drive(s, run)
        assert s.pairing["q"] is used
        assert (s.pairing_measured["q"] < PAIRING_GAIN) is used
    rng = np.random.default_rng(6)
    ref, z = reference(rng)
    lmp = {j: 1.0 + 0.02 * (0.95 * z[j] + math.sqrt(1 - 0.95 ** 2) * rng.normal()) for j in range(12)}
    assert pairing_gain([(ref, lmp)]) == pytest.approx(math.sqrt(2 * 0.05 / (1 + 12 / 40)), rel=0.4)
    assert math.isnan(pairing_gain([(ref, {0: 1.0, 1: 1.0})]))  # too few pairs to tell


def test_unresolved_names_the_frontier_and_the_candidates_waiting():
    """Four undecided candidates, a budget of one round: the answer is between the two the next
    round would go to (WIDTH = 2), cheapest first; the two dearer ones wait behind them."""
    rng = np.random.default_rng(15)
    names = {"a": 1.0, "b": 2.0, "c": 3.0, "d": 4.0}
    s, run = search_of(rng, {n: 0.01 for n in names}, names, sigma_l=0.05)
    d = drive(s, run, budget_s=9.5, jobs=1)["decision"]
    assert d.answer == "unresolved" and d.open == ["a", "b"] and d.waiting == ["c", "d"]
    assert set(d.more_runs) == {"a", "b"}
    assert s.seconds_to_decide(d) == pytest.approx(d.more_runs["a"] * 1.0 + d.more_runs["b"] * 2.0)


# ----------------------------------------------------------------------------- run length against seeds
def test_looks_to_resolve_is_the_first_look_whose_half_width_clears_the_tolerance():
    """Against the t quantile written out: the schedule 3, 5, 7, ... and half = t sqrt(sd^2/n + se_ref^2)."""
    from scipy import stats
    from granlmp.analysis.stats.sequential import looks_to_resolve
    conf = look_confidence(MAX_LOOKS)
    sd, se_ref, tol = 0.02, 0.002, 0.02
    n = looks_to_resolve(sd, se_ref, tol, conf)
    half = lambda m: stats.t.isf((1 - conf) / 2, m - 1) * math.sqrt(sd ** 2 / m + se_ref ** 2)
    assert n is not None and (n - 3) % 2 == 0
    assert half(n) < tol and (n == 3 or half(n - 2) >= tol)
    assert looks_to_resolve(sd, tol, tol, conf) is None  # the reference alone is as wide as the tolerance


def test_run_length_frozen_noise_or_no_fixed_cost_keeps_seeds():
    """Frozen noise (beta 0): a longer run costs more and resolves nothing sooner.  Pure 1/sqrt(T)
    with no cost per run but the sampling: F runs of 1 and one of F give the same error for the same
    seconds, and the seeds' dof make the t quantile smaller, so seeds win, until the schedule's most
    runs (17) cannot resolve it: then longer runs reach what seeds cannot."""
    from granlmp.analysis.stats.sequential import choose_run_length
    conf = look_confidence(MAX_LOOKS)
    frozen = {"q": {"sd": 0.03, "se_ref": 0.001, "beta": 0.0, "tolerance": 0.02}}
    assert choose_run_length(frozen, lambda f: 1.0 + f, conf)["factor"] == 1
    free = {"q": {"sd": 0.02, "se_ref": 0.001, "beta": 0.5, "tolerance": 0.02}}
    rl = choose_run_length(free, lambda f: float(f), conf)
    assert rl["factor"] == 1
    assert rl["factors"][1]["seconds"] < rl["factors"][2]["seconds"] < rl["factors"][4]["seconds"]
    beyond = {"q": dict(free["q"], sd=0.03)}
    rl = choose_run_length(beyond, lambda f: float(f), conf)
    assert rl["factors"][1]["runs"] is None and rl["factor"] == 2


def test_run_length_longer_where_equilibration_dominates():
    """1/sqrt(T) noise and a run that is mostly equilibration (cost 10 + F): longer runs are cheaper,
    and the seconds are the runs times the cost per run."""
    from granlmp.analysis.stats.sequential import choose_run_length, looks_to_resolve
    conf = look_confidence(MAX_LOOKS)
    q = {"sd": 0.04, "se_ref": 0.001, "beta": 0.5, "tolerance": 0.02}
    rl = choose_run_length({"q": q}, lambda f: 10.0 + f, conf)
    assert rl["factor"] == 4
    for f, row in rl["factors"].items():
        n = looks_to_resolve(q["sd"] * f ** -0.5, q["se_ref"], q["tolerance"], conf)
        assert row["runs"] == n and (n is None or row["seconds"] == pytest.approx(n * (10.0 + f)))
    assert rl["factors"][4]["seconds"] < rl["factors"][1]["seconds"]


def test_run_length_takes_the_quantity_hardest_to_resolve_and_falls_back_to_seeds():
    """Each factor needs the most runs any quantity needs; where no factor resolves within the
    schedule the choice is seeds (factor 1)."""
    from granlmp.analysis.stats.sequential import choose_run_length, looks_to_resolve
    conf = look_confidence(MAX_LOOKS)
    easy = {"sd": 0.005, "se_ref": 0.001, "beta": 0.5, "tolerance": 0.02}
    hard = {"sd": 0.02, "se_ref": 0.001, "beta": 0.5, "tolerance": 0.02}
    rl = choose_run_length({"a": easy, "b": hard}, lambda f: 10.0 + f, conf)
    assert rl["factors"][1]["runs"] == looks_to_resolve(0.02, 0.001, 0.02, conf) > looks_to_resolve(0.005, 0.001, 0.02, conf)
    never = {"sd": 0.5, "se_ref": 0.001, "beta": 0.5, "tolerance": 0.02}
    rl = choose_run_length({"a": easy, "b": never}, lambda f: 10.0 + f, conf)
    assert rl["factor"] == 1 and all(v["runs"] is None and math.isinf(v["seconds"]) for v in rl["factors"].values())
