"""The sequential stopping rule of ``granlmp tradeoff``: which setting is the cheapest one
within the tolerances, with LAMMPS seeds given in rounds where the answer is decided.

Candidates (a cost per run) and quantities (a tolerance each); per quantity D = (LAMMPS -
exact)/exact with :mod:`granlmp.analysis.stats.agreement`'s interval (Welch dof, t quantile),
its confidence corrected for the repeated looks by Bonferroni alpha-spending over at most
``max_looks`` looks per candidate (Dunn 1961, "Multiple comparisons among means", JASA 56, 52;
the union bound needs no independence between looks): each look's two-sided interval has
confidence 1 - (1 - 0.90)/max_looks, so under optional stopping a quantity whose true D sits
on the tolerance is called ``within`` with probability at most 5%.  The Welch dof is bounded
by the LAMMPS runs' n - 1 (Welch's conservative bound): with 3 runs, Welch-Satterthwaite grows
with a small sample variance, and measured (tests/test_sequential.py) the false-within rate
was then 4.1% of 1000 draws, with it 0.8% (tests/test_sequential.py).  ``granlmp validate
--budget`` uses the same correction on its fixed schedule of looks (:func:`schedule`,
:func:`corrected_agreement`), with the error rate spent unequally (:func:`look_confidences`).  Arrays and numbers only.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy import stats

from granlmp.errors import InputError
from granlmp.analysis.stats.agreement import (CONFIDENCE, Agreement, _variances, effort_to_resolve,
                                             relative_difference, verdict)

ANSWERS = ("certified", "none", "unresolved")
#: looks per candidate the error rate is spent over (and the most a candidate gets)
MAX_LOOKS = 8
#: LAMMPS seeds of a candidate's first round, and of each round after it
FIRST_SEEDS, STEP_SEEDS = 3, 2
#: candidates funded per round, cheapest first
WIDTH = 2
#: pairing is used where the paired standard error is below this fraction of the unpaired one
PAIRING_GAIN = 0.8
#: a candidate is cheaper than another only when its cost per run is lower by more than this share:
#: a run's wall time scatters by a few % between runs on one machine, so a 0.2% difference (the demo's
#: hertz 1e5 and hooke 1e4 at 5 steps per contact) is no difference, and waiting on the marginally
#: cheaper one would leave the answer unresolved for nothing
COST_RESOLUTION = 0.05
#: pairs (over all candidates) before pairing is decided
PAIRING_PAIRS = 6


def look_confidence(max_looks: int = MAX_LOOKS, confidence: float = CONFIDENCE) -> float:
    """Two-sided confidence of each look's interval: 1 - (1 - confidence) / max_looks."""
    return 1.0 - (1.0 - confidence) / max(int(max_looks), 1)


def look_confidences(max_looks: int = MAX_LOOKS, confidence: float = CONFIDENCE,
                     first_share: float | None = None) -> list[float]:
    """Each look's two-sided confidence when the error rate 1 - ``confidence`` is spent unequally:
    ``first_share`` of it at the first look, the rest equally over the others (None: all looks
    equal, :func:`look_confidence`).  Any split is valid under optional stopping: the union bound
    (Bonferroni) needs only that the looks' rates sum to the total."""
    n = max(int(max_looks), 1)
    if first_share is None or n == 1:
        return [look_confidence(n, confidence)] * n
    if not 0.0 < first_share < 1.0:
        raise ValueError(f"first_share must be in (0, 1), got {first_share!r}")
    alpha = 1.0 - confidence
    return [1.0 - alpha * first_share] + [1.0 - alpha * (1.0 - first_share) / (n - 1)] * (n - 1)


@dataclass
class Estimate:
    """D of one quantity of one candidate at one look, its interval and verdict."""

    difference: float
    error: float
    dof: float
    low: float
    high: float
    tolerance: float
    verdict: str
    paired: bool
    runs: int

    def to_dict(self) -> dict:
        return {"difference": self.difference, "low": self.low, "high": self.high, "tolerance": self.tolerance,
                "verdict": self.verdict, "error": self.error, "dof": self.dof, "paired": self.paired,
                "lammps_runs": self.runs}


def _finite(values: dict) -> dict:
    return {k: float(v) for k, v in values.items() if v is not None and math.isfinite(float(v))}


def _mean_sd(v: list) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1) of a short list (plain floats: fast)."""
    n = len(v)
    m = math.fsum(v) / n
    return m, math.sqrt(math.fsum((x - m) ** 2 for x in v) / (n - 1)) if n > 1 else math.nan


@lru_cache(maxsize=4096)
def _t_isf(p: float, dof: float) -> float:
    return float(stats.t.isf(p, dof))


def estimate(reference: dict, lammps: dict, tolerance: float, confidence: float, paired: bool = False) -> Estimate:
    """D, its interval at ``confidence`` and the verdict, from per-run values by seed.

    Unpaired: agreement.py's D = (mean_L - mean_R)/mean_R with the delta-method error and
    Welch dof (:func:`~granlmp.analysis.stats.agreement.relative_difference`), the dof at most
    n - 1.  Paired: over the seeds both engines ran, d_j = (L_j - R_j)/mean_R, D = mean d_j,
    error sd(d)/sqrt(n), n - 1 dof (the error of mean_R in the denominator, second order, is
    left out)."""
    return _estimate(_finite(reference), _finite(lammps), tolerance, confidence, paired)


def _estimate(ref: dict, lmp: dict, tolerance: float, confidence: float, paired: bool) -> Estimate:
    """:func:`estimate` of values already finite."""
    r = list(ref.values())
    nan = math.nan
    rbar, rsd = _mean_sd(r) if r else (nan, nan)
    if paired:
        d = [(lmp[s] - ref[s]) / rbar for s in ref.keys() & lmp.keys()]
        n = len(d)
        diff, sd = _mean_sd(d) if n else (nan, nan)
        se, dof = sd / math.sqrt(n) if n > 1 else nan, n - 1.0
    else:
        lv = list(lmp.values())
        n = len(lv)
        lbar, lsd = _mean_sd(lv) if n else (nan, nan)
        if n < 2 or len(r) < 2:
            diff, se, dof = (lbar - rbar) / rbar if n and r else nan, nan, nan
        else:
            diff, se, dof = relative_difference(rbar, rsd / math.sqrt(len(r)), len(r), lbar, lsd / math.sqrt(n), n)
            dof = min(dof, n - 1.0)  # Welch's lower bound: see the module docstring
    if math.isfinite(se) and math.isfinite(dof) and dof > 0:
        half = _t_isf((1 - confidence) / 2, dof) * se
    else:
        half = math.inf
    lo, hi = diff - half, diff + half
    return Estimate(diff, se, dof, lo, hi, tolerance, verdict(lo, hi, tolerance), paired, int(n))


def pairing_gain(pairs: list[tuple[dict, dict]]) -> float:
    """Paired over unpaired standard error of D, pooled over (reference, lammps) value dicts
    by seed (one per candidate with 2 or more pairs; NaN below :data:`PAIRING_PAIRS` pairs in
    all): below 1 where starting both engines from the same state makes their runs correlate.
    Variances pooled with weights n_c - 1, at the mean number of runs n of a candidate:
    sqrt(var(L - R) / (var(L) + var(R) n / K)), K the reference runs."""
    num = den = var_r = 0.0
    ns = []
    for reference, lammps in pairs:
        ref, lmp = _finite(reference), _finite(lammps)
        common = sorted(set(ref) & set(lmp))
        if len(common) < 2 or len(ref) < 2:
            continue
        d = np.array([lmp[s] - ref[s] for s in common])
        lv = np.array([lmp[s] for s in common])
        num += d.var(ddof=1) * (d.size - 1)
        den += lv.var(ddof=1) * (d.size - 1)
        r = np.array(list(ref.values()))
        var_r, k = r.var(ddof=1), r.size
        ns.append(d.size)
    if sum(ns) < PAIRING_PAIRS or den <= 0:
        return math.nan
    n = float(np.mean(ns))
    w = sum(m - 1 for m in ns)
    return float(math.sqrt((num / w) / (den / w + var_r * n / k)))


@dataclass
class Candidate:
    """One setting: its name and cost per run [s] (estimated, then measured)."""

    name: str
    cost: float
    runs: dict = field(default_factory=dict)  # seed -> {quantity: value}
    looks: int = 0
    max_looks: int = MAX_LOOKS
    fresh: bool = False  # runs added since the last look
    failed: str = ""  # why its runs failed: out of the search
    estimates: dict = field(default_factory=dict)  # quantity -> Estimate at the last look

    @property
    def status(self) -> str:
        """failed, within (every quantity), outside (any), exhausted (looks spent) or open."""
        if self.failed:
            return "failed"
        v = [e.verdict for e in self.estimates.values()]
        if v and "outside" in v:
            return "outside"
        if v and all(x == "within" for x in v):
            return "within"
        return "exhausted" if self.looks >= self.max_looks else "open"


@dataclass
class Decision:
    """The answer: ``certified`` (``chosen`` within, every cheaper one outside), ``none``
    (every candidate outside; ``closest`` the least far) or ``unresolved`` (``open``: the
    candidates the next rounds go to, cheapest first, and the cheapest within if any;
    ``more_runs``: LAMMPS runs each of them needs; ``waiting``: dearer undecided ones)."""

    answer: str
    chosen: str | None
    closest: str | None
    open: list
    more_runs: dict
    waiting: list = field(default_factory=list)  # dearer undecided candidates behind ``open``


class Search:
    """The stopping rule over ``candidates`` (name -> cost per run [s]) and ``tolerances``
    (quantity -> relative tolerance) against ``reference`` (quantity -> {seed: value}).

    ``pairing``: quantity -> True/False, or left out to decide it once :data:`PAIRING_PAIRS`
    pairs are in (:func:`pairing_gain` < :data:`PAIRING_GAIN`; unpaired until then), then
    fixed for the whole search (from variances only, not from D).  ``corrected=False`` uses the plain
    90% interval at every look (for comparison only: its error rate under optional stopping
    exceeds 5%)."""

    def __init__(self, candidates: dict, tolerances: dict, reference: dict, *, max_looks: int = MAX_LOOKS,
                 confidence: float = CONFIDENCE, pairing: dict | None = None, corrected: bool = True,
                 first: int = FIRST_SEEDS, step: int = STEP_SEEDS, width: int = WIDTH):
        if not candidates:
            raise ValueError("no candidates")
        self.candidates = {n: Candidate(n, float(c), max_looks=max_looks) for n, c in candidates.items()}
        self.tolerances = dict(tolerances)
        self.reference = {q: _finite(reference[q]) for q in self.tolerances}
        self.confidence = look_confidence(max_looks, confidence) if corrected else confidence
        self.pairing = dict(pairing or {})
        self.pairing_measured: dict = {}
        self.first, self.step, self.width = first, step, width

    # ------------------------------------------------------------------ data
    def set_cost(self, name: str, cost: float) -> None:
        self.candidates[name].cost = float(cost)

    def observe(self, name: str, seed, values: dict) -> None:
        """One finished LAMMPS run of candidate ``name``: its value of each quantity."""
        c = self.candidates[name]
        c.runs[seed] = {q: values.get(q, math.nan) for q in self.tolerances}
        c.fresh = True

    def fail(self, name: str, why: str) -> None:
        """Candidate ``name`` could not run (LAMMPS refused, or a run failed): out of the search."""
        self.candidates[name].failed = why or "failed"

    def lammps_values(self, name: str, quantity: str) -> dict:
        return {s: v[quantity] for s, v in self.candidates[name].runs.items()}

    def _decide_pairing(self) -> None:
        for q in self.tolerances:
            if q in self.pairing:
                continue
            g = pairing_gain([(self.reference[q], self.lammps_values(c.name, q)) for c in self.candidates.values()])
            if math.isfinite(g):
                self.pairing_measured[q] = g
                self.pairing[q] = g < PAIRING_GAIN

    def look(self) -> None:
        """A look at every candidate with new runs: one of its ``max_looks`` spent."""
        self._decide_pairing()
        for c in self.candidates.values():
            if not c.fresh or len(c.runs) < 2 or c.status != "open":
                continue
            c.estimates = {q: _estimate(self.reference[q], _finite(self.lammps_values(c.name, q)), t,
                                        self.confidence, bool(self.pairing.get(q, False)))
                           for q, t in self.tolerances.items()}
            c.looks += 1
            c.fresh = False

    # ------------------------------------------------------------------ the rule
    def by_cost(self) -> list[Candidate]:
        return sorted(self.candidates.values(), key=lambda c: (c.cost, c.name))

    def best_within(self) -> Candidate | None:
        return next((c for c in self.by_cost() if c.status == "within"), None)

    def _cheaper(self) -> list[Candidate]:
        """The candidates cheaper than the cheapest within by more than :data:`COST_RESOLUTION` of its
        cost (all, when none is within)."""
        w = self.best_within()
        return [c for c in self.by_cost() if w is None or c.cost < w.cost * (1.0 - COST_RESOLUTION)]

    def next_round(self) -> list[tuple[str, int]]:
        """(candidate, new seeds) of the next round: the ``width`` cheapest open candidates
        that could still be the cheapest within; empty when the rule has stopped."""
        open_ = [c for c in self._cheaper() if c.status == "open"][: self.width]
        return [(c.name, self.first if not c.runs else self.step) for c in open_]

    def decision(self, jobs: int = 1) -> Decision:
        w = self.best_within()
        cheaper = self._cheaper()
        undecided = [c.name for c in cheaper if c.status in ("open", "exhausted")]
        if w is not None and not undecided:
            return Decision("certified", w.name, w.name, [], {})
        if w is None and all(c.status in ("outside", "failed") for c in self.candidates.values()):
            return Decision("none", None, self.closest(), [], {})
        frontier = undecided[: self.width]  # where the next rounds go; the dearer ones wait behind them
        more = {n: self.runs_to_decide(n) for n in frontier}
        return Decision("unresolved", None, self.closest(), frontier + ([w.name] if w else []), more,
                        undecided[self.width:])

    def closest(self) -> str | None:
        """The candidate of least max over quantities of |D| / tolerance at its last look."""
        def far(c):
            r = [abs(e.difference) / e.tolerance for e in c.estimates.values() if math.isfinite(e.difference)]
            return max(r) if r else math.inf
        looked = [c for c in self.by_cost() if c.estimates]
        return min(looked, key=far).name if looked else None

    def runs_to_decide(self, name: str) -> int:
        """More LAMMPS runs of ``name`` after which its widest undecided interval, shrinking
        as 1/sqrt(runs) at today's quantile, clears the tolerance (agreement.py's effort)."""
        c = self.candidates[name]
        if not c.estimates:
            return self.first
        need = len(c.runs)
        for e in c.estimates.values():
            if e.verdict != "unresolved":
                continue
            margin = abs(e.tolerance - abs(e.difference))
            half = (e.high - e.low) / 2
            if margin <= 0 or not math.isfinite(half):
                return -1  # no finite effort decides
            need = max(need, math.ceil(len(c.runs) * (half / margin) ** 2))
        return need - len(c.runs)

    def seconds_to_decide(self, decision: Decision, jobs: int = 1) -> float:
        """Wall time [s] of the runs that would decide the open candidates (inf if none would)."""
        if any(v < 0 for v in decision.more_runs.values()):
            return math.inf
        return sum(v * self.candidates[n].cost for n, v in decision.more_runs.items()) / max(jobs, 1)


def drive(search: Search, run_round, budget_s: float | None = None, jobs: int = 1, spent_s: float = 0.0,
          predict=None, on_look=None) -> dict:
    """Rounds until the rule stops or the next round would overrun ``budget_s``.

    ``run_round([(candidate, seeds)])`` runs them and returns the wall time it took [s],
    having called ``search.observe`` for each finished run (and ``search.set_cost``).  The
    predicted wall time of a round is its runs' costs over ``jobs`` (or ``predict(plan)`` [s],
    e.g. leaving out runs already complete); ``on_look(search)`` after each look.  Returns the decision,
    the rounds made, the wall time spent and whether the budget stopped it."""
    rounds, stopped = 0, False
    while True:
        plan = search.next_round()
        if not plan:
            break
        predicted = (predict(plan) if predict else
                     sum(n * search.candidates[c].cost for c, n in plan) / max(jobs, 1))
        if budget_s is not None and spent_s + predicted > budget_s:
            stopped = True
            break
        spent_s += float(run_round(plan))
        rounds += 1
        search.look()
        if on_look:
            on_look(search)
    return {"decision": search.decision(jobs), "rounds": rounds, "spent_s": spent_s, "budget_stopped": stopped}


# ----------------------------------------------------------------------------- run length or seeds
#: sampling-time factors the search may give every LAMMPS run of a scene (1: the scene's own)
RUN_LENGTHS = (1, 2, 4)


def looks_to_resolve(sd: float, se_ref: float, tolerance: float, confidence: float, *, first: int = FIRST_SEEDS,
                     step: int = STEP_SEEDS, max_looks: int = MAX_LOOKS) -> int | None:
    """LAMMPS runs after which a candidate that agrees exactly (D = 0) is called within on one
    quantity: the first look of the schedule (n = first, first + step, ...) whose half-width
    t(confidence, n - 1) sqrt(sd^2 / n + se_ref^2) is below ``tolerance`` (sd: one run's relative
    error, se_ref: the reference mean's); None when no look of ``max_looks`` is."""
    for k in range(max_looks):
        n = first + step * k
        if _t_isf((1 - confidence) / 2, n - 1.0) * math.sqrt(sd * sd / n + se_ref * se_ref) < tolerance:
            return n
    return None


def choose_run_length(quantities: dict, cost_of, confidence: float, factors=RUN_LENGTHS, **schedule) -> dict:
    """The sampling-time factor F of every LAMMPS run: the one of least expected wall time until an
    exactly agreeing candidate is within on every quantity (:func:`looks_to_resolve`).

    ``quantities``: q -> {"sd": one run's relative error at F = 1, "se_ref": the reference mean's,
    "beta": the exponent of error ~ T^-beta taken (a measured one less its error, in [0, 0.5]: a
    noisy exponent buys no longer runs), "tolerance"}; ``cost_of(F)``: seconds per run.  A run F
    times longer has error sd F^-beta at the cost of one equilibration, but gives the t quantile
    fewer dof per second: the choice weighs both.  Where no factor resolves within the schedule,
    F = 1 (seeds: the effort that also averages frozen noise).  Returns the factor and, per
    factor, the runs and seconds expected."""
    rows = {}
    for f in factors:
        runs = [looks_to_resolve(v["sd"] * f ** -v["beta"], v["se_ref"], v["tolerance"], confidence, **schedule)
                for v in quantities.values()]
        n = None if any(r is None for r in runs) else max(runs, default=schedule.get("first", FIRST_SEEDS))
        rows[f] = {"runs": n, "cost_per_run_s": float(cost_of(f)),
                   "seconds": n * float(cost_of(f)) if n is not None else math.inf}
    best = min(factors, key=lambda f: (rows[f]["seconds"], f))
    return {"factor": best if math.isfinite(rows[best]["seconds"]) else 1, "factors": rows}


# ----------------------------------------------------------------------------- validate's looks
def schedule(first_a: int, first_b: int, max_looks: int = MAX_LOOKS, step_b: int = STEP_SEEDS) -> list[tuple[int, int]]:
    """Runs of engines A (exact) and B (LAMMPS) at each look of ``granlmp validate --budget``:
    look j at n_b = first_b + step_b j, and n_a in the first look's ratio, ceil(n_b first_a /
    first_b) (the exact engine is cheap: it keeps its share).  Fixed in advance, so a call that
    goes on from an earlier one looks again at the same points."""
    if first_a < 2 or first_b < 2 or max_looks < 1:
        raise ValueError("each engine needs 2 runs at the first look, and one look at least")
    out = []
    for j in range(max_looks):
        n_b = first_b + step_b * j
        out.append((math.ceil(n_b * first_a / first_b - 1e-9), n_b))
    return out


def corrected_agreement(ag: Agreement, max_looks: int = MAX_LOOKS, confidence: float = CONFIDENCE,
                        sampling_time: float | None = None, level: float | None = None) -> Agreement:
    """``ag`` (:mod:`granlmp.analysis.stats.agreement`) at one of ``max_looks`` looks: its
    interval at :func:`look_confidence` (or at ``level``, one of :func:`look_confidences`) on
    Welch's dof bounded by engine B's runs - 1 (as :class:`Search` does), the verdict and the
    effort of an unresolved one redone from it."""
    c = look_confidence(max_looks, confidence) if level is None else float(level)
    dof = min(ag.dof, ag.runs_b - 1.0) if math.isfinite(ag.dof) else ag.runs_b - 1.0
    d, se = ag.relative_difference, ag.error
    half = _t_isf((1 - c) / 2, dof) * se if math.isfinite(se) and dof > 0 else math.inf
    lo, hi = d - half, d + half
    v = verdict(lo, hi, ag.tolerance)
    effort = None
    if v == "unresolved":
        a, b = (1.0, 1.0 + (ag.b - ag.a)) if ag.bins is not None else (ag.a, ag.b)  # a profile: as agreement.py
        va, vb = _variances(a, ag.a_err, b, ag.b_err) if a else (math.nan, math.nan)
        effort = effort_to_resolve(d, half, ag.tolerance, min(ag.runs_a, ag.runs_b), runs_a=ag.runs_a,
                                   runs_b=ag.runs_b, var_a=va, var_b=vb,
                                   sampling_time=sampling_time or (ag.effort.sampling_time if ag.effort else None))
    return dataclasses.replace(ag, dof=dof, interval=(lo, hi), confidence=c, verdict=v, effort=effort)


def all_resolved(results: list) -> bool:
    """Every quantity within or outside, or with no D that more runs could give (not measured
    in this scene's runs, NaN): validate's sequential stop."""
    return all(r.verdict != "unresolved" or not math.isfinite(r.relative_difference) for r in results)


_UNITS = {"s": 1.0, "m": 60.0, "min": 60.0, "h": 3600.0}


def parse_duration(text, field: str = "--budget") -> float:
    """A budget of wall time: ``"45s"``, ``"30m"``, ``"2h"`` (or a number of seconds) -> seconds, > 0;
    else one line naming ``field`` (exit 2)."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*(s|m|min|h)?\s*", str(text))
    if not m or not float(m.group(1)) > 0:
        raise InputError(f"{field}: {text!r} is not a duration; allowed a number > 0 with s, m or h, e.g. 30m")
    return float(m.group(1)) * _UNITS[m.group(2) or "s"]
