"""Do the error bars of ``granlmp validate`` cover the real scatter?  Measured on 16 seeds of
the demo on the exact engine (validate's default reference runs: seeds 1 .. 16, the demo's
run length).

validate's error of an engine's mean is the scatter between its seeds, s / sqrt(n).  That
is right when the seeds are independent draws of one distribution (no shared start, no
drift, no run that is not steady); then:

* two disjoint halves of the seeds, compared as validate compares two engines, differ by
  D within a few of their predicted errors, in every quantity (true D = 0);
* the scatter of one half predicts that of the other: their variance ratio follows
  F(7, 7);

while the errors a single run claims for itself are not all honest: the momentum-balance
mean of P_xx treats 17 correlated bins as independent and claims ~6x too little, the
far-wall pressure's blocking error ~1.6x too little (measured: docs/validation.md), so
validate does not use them.

Slow (16 runs of the exact engine, ~1-2 min on 2 cores): ``pytest --runslow``.
"""

import numpy as np
import pytest
from scipy import stats

from granlmp.analysis.stats.agreement import error_coverage
from granlmp.paths import DEFAULT_SCENE
from granlmp.scene import VALIDATE_TOLERANCES, load_scene
from granlmp.workflows.runner import RunTask, run_tasks
from granlmp.workflows.validate import CLAIMED, compare_runs, run_values

SEEDS = 16
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    out = tmp_path_factory.mktemp("coverage")
    scene = load_scene(DEFAULT_SCENE)
    tasks = [RunTask(f"s{k}", scene.with_overrides({"run.seed": scene.run.seed + k}), "reference", out / f"s{k}")
             for k in range(SEEDS)]
    summaries = run_tasks(tasks, jobs=2, log=lambda *a: None)
    assert len(summaries) == SEEDS
    return [run_values(t.out) for t in tasks], scene


SPLITS = {"first and second half": (slice(0, 8), slice(8, 16)), "even and odd seeds": (slice(0, 16, 2), slice(1, 16, 2))}


@pytest.mark.parametrize("split", sorted(SPLITS))
def test_two_halves_of_the_seeds_agree_within_their_errors(seeds, split):
    values, scene = seeds
    ia, ib = SPLITS[split]
    results = compare_runs(values[ia], values[ib], dict(VALIDATE_TOLERANCES), scene.run.sampling_time)
    assert {r.quantity for r in results} == set(VALIDATE_TOLERANCES)
    for r in results:
        # |t| < 3.5 on ~14 degrees of freedom: a false alarm 0.4% per quantity.  The pressures,
        # the temperatures and the power move together (one slow mode of the gas's energy),
        # so their pulls share one sign and size; measured: largest |t| 1.35 and 2.58
        assert abs(r.relative_difference / r.error) < 3.5, r.to_dict()


def test_the_scatter_of_one_half_predicts_the_other(seeds):
    values, _ = seeds
    lo, hi = stats.f.ppf([0.005, 0.995], 7, 7)
    for q in CLAIMED | {"collision_rate": None}:
        a = np.array([v.scalars[q] for v in values[:8]])
        b = np.array([v.scalars[q] for v in values[8:]])
        ratio = a.var(ddof=1) / b.var(ddof=1)
        assert lo < ratio < hi, (q, ratio)
    for q in ("density_ratio", "temperature", "mean_free_path", "pressure_xx"):
        a = np.array([v.profiles[q] for v in values[:8]])
        b = np.array([v.profiles[q] for v in values[8:]])
        ok = np.isfinite(a).all(axis=0) & np.isfinite(b).all(axis=0)
        # bins: the rms over bins of the variance ratio's log, against that of F(7, 7) (0.80)
        spread = np.sqrt(np.mean(np.log(a[:, ok].var(axis=0, ddof=1) / b[:, ok].var(axis=0, ddof=1)) ** 2))
        assert spread < 1.3, (q, spread)


def test_per_run_claims_that_do_not_cover_the_scatter(seeds):
    values, _ = seeds
    cov = {q: error_coverage([v.scalars[q] for v in values], [v.claimed[q] for v in values]) for q in CLAIMED}
    # the momentum-balance mean of P_xx (bins as independent): measured 5.8x too small
    assert cov["mean_pressure_xx"]["ratio"] > 3 and cov["mean_pressure_xx"]["p_high"] < 1e-6
    # the far-wall pressure's blocking error: measured 1.6x too small, chi2 39 / 15
    assert cov["pressure_far_wall"]["ratio"] > 1.2 and cov["pressure_far_wall"]["p_high"] < 0.01
