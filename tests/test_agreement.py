"""The equivalence verdicts of analysis.agreement on synthetic runs with known offsets.

Each engine's runs are independent normal draws (a per-run value with a known spread),
so the true relative difference D is known and the interval's coverage can be counted.
"""

import math

import numpy as np
import pytest

from analysis.agreement import (CONFIDENCE, compare_profile_runs, compare_scalar_runs, effort_to_resolve,
                                exit_status, verdict)


def _runs(rng, mean, spread, n):
    return rng.normal(mean, spread, size=n)


def test_interval_logic_reaches_each_verdict():
    assert verdict(-0.01, 0.015, 0.02) == "within"
    assert verdict(0.025, 0.04, 0.02) == "outside"
    assert verdict(-0.06, -0.03, 0.02) == "outside"
    assert verdict(0.01, 0.03, 0.02) == "unresolved"
    assert verdict(-0.03, 0.03, 0.02) == "unresolved"
    assert verdict(math.nan, 0.0, 0.02) == "unresolved"


def test_scalar_runs_within_outside_and_unresolved_with_the_right_sign():
    rng = np.random.default_rng(1)
    a = _runs(rng, 1.0, 0.004, 12)
    within = compare_scalar_runs("p", a, _runs(rng, 1.002, 0.004, 12), tolerance=0.02)
    assert within.verdict == "within" and within.interval[0] > -0.02 and within.interval[1] < 0.02
    low = compare_scalar_runs("p", a, _runs(rng, 0.95, 0.004, 12), tolerance=0.02)
    assert low.verdict == "outside" and low.relative_difference < 0 and low.interval[1] < -0.02
    high = compare_scalar_runs("p", a, _runs(rng, 1.05, 0.004, 12), tolerance=0.02)
    assert high.verdict == "outside" and high.relative_difference > 0
    noisy = compare_scalar_runs("p", a, _runs(rng, 1.01, 0.04, 4), tolerance=0.02)
    assert noisy.verdict == "unresolved" and noisy.effort is not None
    assert noisy.effort.runs_needed > 4 and "independent runs" in noisy.sentence()
    assert exit_status([within]) == 0 and exit_status([within, low]) == 1
    assert exit_status([within, noisy]) == 4 and exit_status([noisy, high]) == 1


def test_the_predicted_effort_resolves_the_verdict():
    # an unresolved case at 4 runs, true D = +1% against 2%: with the predicted number of
    # runs (times 2, for the scatter of the estimate from 4 runs) most repetitions resolve
    rng = np.random.default_rng(7)
    a0, b0 = _runs(rng, 1.0, 0.03, 4), _runs(rng, 1.01, 0.03, 4)
    first = compare_scalar_runs("t", a0, b0, tolerance=0.02)
    assert first.verdict == "unresolved"
    n = int(math.ceil(2 * first.effort.runs_needed))
    resolved = sum(compare_scalar_runs("t", _runs(rng, 1.0, 0.03, n), _runs(rng, 1.01, 0.03, n),
                                       tolerance=0.02).verdict == "within" for _ in range(200))
    assert resolved > 150


def test_effort_is_infinite_on_the_tolerance():
    assert effort_to_resolve(0.02, 0.01, 0.02, 5).factor == math.inf
    e = effort_to_resolve(0.0, 0.04, 0.02, 5)
    assert e.factor == pytest.approx(4.0) and e.runs_needed == pytest.approx(20.0)


@pytest.mark.parametrize("n_runs", [3, 8])
def test_scalar_interval_has_its_nominal_coverage(n_runs):
    # 3000 repetitions: the coverage is binomial with sd sqrt(0.9 * 0.1 / 3000) = 0.0055.
    # Welch's degrees of freedom are estimated from the sample variances, which makes the
    # interval conservative for very few runs (measured 0.929 at 3 runs per engine): there
    # the test asks for at least the nominal coverage and no more than 0.95.
    rng = np.random.default_rng(11 + n_runs)
    true = 1.03 / 1.0 - 1.0
    hits = 0
    reps = 3000
    for _ in range(reps):
        r = compare_scalar_runs("q", _runs(rng, 1.0, 0.01, n_runs), _runs(rng, 1.03, 0.01, n_runs), 0.05)
        hits += r.interval[0] <= true <= r.interval[1]
    sd = math.sqrt(CONFIDENCE * (1 - CONFIDENCE) / reps)
    if n_runs < 5:
        assert CONFIDENCE - 4 * sd < hits / reps < 0.95
    else:
        assert abs(hits / reps - CONFIDENCE) < 4 * sd


def _correlated_profiles(rng, n_runs, bins, offset, common=0.02, local=0.01):
    """Profiles whose bins move together: a per-run common factor (the gas's slow wander)
    times 1 + independent bin noise."""
    base = 1.0 + 0.5 * np.linspace(0.0, 1.0, bins)
    common_factor = 1.0 + rng.normal(0.0, common, size=(n_runs, 1))
    return base * (1.0 + offset) * common_factor * (1.0 + rng.normal(0.0, local, size=(n_runs, bins)))


def test_profile_weighted_mean_covers_despite_correlated_bins():
    # the common mode makes the bins' errors correlated; a mean over bins that treated them
    # as independent would claim an error sqrt(bins) too small and cover far less than 90%
    rng = np.random.default_rng(5)
    bins, reps, offset = 16, 1500, -0.02
    x = np.arange(bins) + 0.5
    hits, naive_hits = 0, 0
    for _ in range(reps):
        a = _correlated_profiles(rng, 8, bins, 0.0)
        b = _correlated_profiles(rng, 8, bins, offset)
        r = compare_profile_runs("density_ratio", x, a, b, tolerance=0.05)
        hits += r.interval[0] <= offset <= r.interval[1]
        d, e = r.bins["relative_difference"], r.bins["error"]
        w = 1 / e ** 2
        naive = np.sum(w * d) / w.sum()
        naive_half = 1.9 / math.sqrt(w.sum())
        naive_hits += naive - naive_half <= offset <= naive + naive_half
    sd = math.sqrt(CONFIDENCE * (1 - CONFIDENCE) / reps)
    assert abs(hits / reps - CONFIDENCE) < 4 * sd
    assert naive_hits / reps < 0.7


def test_profile_verdicts_and_largest_bin():
    rng = np.random.default_rng(9)
    bins = 12
    x = np.arange(bins) + 0.5
    a = _correlated_profiles(rng, 10, bins, 0.0, common=0.002, local=0.003)
    b = _correlated_profiles(rng, 10, bins, 0.0, common=0.002, local=0.003)
    b[:, 3] *= 1.2  # one bin off by 20%
    r = compare_profile_runs("temperature", x, a, b, tolerance=0.1)
    assert r.bins["largest_deviation"]["x"] == pytest.approx(3.5)
    assert r.bins["largest_relative_difference"] == pytest.approx(0.2, abs=0.01)
    far = compare_profile_runs("temperature", x, a, _correlated_profiles(rng, 10, bins, 0.08, 0.002, 0.003),
                               tolerance=0.02)
    assert far.verdict == "outside" and far.relative_difference > 0
    near = compare_profile_runs("temperature", x, a, _correlated_profiles(rng, 10, bins, 0.0, 0.002, 0.003),
                                tolerance=0.02)
    assert near.verdict == "within"


def test_profile_with_unmeasured_bins_and_too_few_runs():
    x = np.arange(4) + 0.5
    a = np.array([[1.0, np.nan, 1.0, 1.0], [1.01, np.nan, 0.99, 1.0]])
    b = np.array([[1.0, 2.0, 1.0, 1.01], [1.0, 2.0, 1.01, 0.99]])
    r = compare_profile_runs("mean_free_path", x, a, b, tolerance=0.05)
    assert r.bins["weight"][1] == 0 and np.isnan(r.bins["relative_difference"][1])
    one = compare_profile_runs("mean_free_path", x, a[:1], b[:1], tolerance=0.05)
    assert one.verdict == "unresolved"
    with pytest.raises(ValueError, match="bins"):
        compare_profile_runs("mean_free_path", x, a, b[:, :3], tolerance=0.05)
