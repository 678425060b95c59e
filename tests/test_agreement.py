"""The equivalence verdicts of granlmp.analysis.stats.agreement on synthetic runs with known offsets.

Each engine's runs are independent normal draws (a per-run value with a known spread),
so the true relative difference D is known and the interval's coverage can be counted.
"""

import math

import numpy as np
import pytest

from granlmp.analysis.stats.agreement import (CONFIDENCE, compare_profile_runs, compare_quantity, compare_scalar_runs,
                                              effort_to_resolve, error_coverage, exit_status, verdict)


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


def test_tilt_sees_a_shape_change_the_level_does_not():
    # B's profile tilts by +3% from the first bin to the last around an unchanged mean: the
    # weighted mean level stays within 1%, the tilt is resolved near +3% and outside 1%
    rng = np.random.default_rng(21)
    bins = 16
    x = np.arange(bins) + 0.5
    a = _correlated_profiles(rng, 10, bins, 0.0, common=0.01, local=0.003)
    shape = 1.0 + 0.03 * (x - x.mean()) / (x[-1] - x[0])
    b = _correlated_profiles(rng, 10, bins, 0.0, common=0.01, local=0.003) * shape
    level = compare_profile_runs("density_ratio", x, a, b, tolerance=0.01)
    tilt = compare_profile_runs("density_tilt", x, a, b, tolerance=0.01, tilt=True)
    assert level.verdict == "within"
    assert tilt.verdict == "outside" and tilt.relative_difference == pytest.approx(0.03, abs=0.006)
    # a common factor (the gas's slow wander) moves the level, never the tilt
    flat = compare_profile_runs("density_tilt", x, a, 1.05 * a[::-1], tolerance=0.01, tilt=True)
    assert flat.verdict == "within" and abs(flat.relative_difference) < 0.003


def test_tilt_interval_has_its_nominal_coverage():
    rng = np.random.default_rng(23)
    bins, reps, true = 12, 1500, 0.02
    x = np.arange(bins) + 0.5
    shape = 1.0 + true * (x - x.mean()) / (x[-1] - x[0])
    hits = 0
    for _ in range(reps):
        a = _correlated_profiles(rng, 8, bins, 0.0)
        b = _correlated_profiles(rng, 8, bins, 0.0) * shape
        r = compare_profile_runs("t", x, a, b, tolerance=0.05, tilt=True)
        hits += r.interval[0] <= true <= r.interval[1]
    sd = math.sqrt(CONFIDENCE * (1 - CONFIDENCE) / reps)
    assert abs(hits / reps - CONFIDENCE) < 4 * sd


@pytest.mark.parametrize("kind", ["scalar", "profile"])
def test_a_single_run_with_the_scatter_of_the_other_engine_covers(kind):
    # one B run, its error the A runs' scatter (same scene, same effort): nominal coverage
    rng = np.random.default_rng(31)
    reps, hits = 2000, 0
    bins = 10
    x = np.arange(bins) + 0.5
    for _ in range(reps):
        if kind == "scalar":
            r = compare_scalar_runs("p", _runs(rng, 1.0, 0.02, 8), _runs(rng, 0.98, 0.02, 1), 0.05,
                                    borrow_scatter=True)
            true = -0.02
        else:
            r = compare_profile_runs("p", x, _correlated_profiles(rng, 8, bins, 0.0),
                                     _correlated_profiles(rng, 1, bins, -0.02), 0.05, borrow_scatter=True)
            true = -0.02
        hits += r.interval[0] <= true <= r.interval[1]
    sd = math.sqrt(CONFIDENCE * (1 - CONFIDENCE) / reps)
    assert abs(hits / reps - CONFIDENCE) < 4 * sd
    # without borrowing, one run has no error: unresolved
    one = compare_scalar_runs("p", _runs(rng, 1.0, 0.02, 8), _runs(rng, 1.0, 0.02, 1), 0.05)
    assert one.verdict == "unresolved"


def test_more_runs_of_b_alone_resolve_when_b_dominates_the_error():
    rng = np.random.default_rng(41)
    a, b = _runs(rng, 1.0, 0.01, 16), _runs(rng, 1.0, 0.04, 3)
    first = compare_scalar_runs("p", a, b, tolerance=0.03, sampling_time=1500.0)
    assert first.verdict == "unresolved"
    e = first.effort
    assert 3 < e.runs_b_alone < math.inf and e.runs_a == 16 and e.runs_b == 3
    assert "with the 16 A runs as they are" in first.sentence() and "sampling time" in first.sentence()
    n = int(math.ceil(2 * e.runs_b_alone))
    resolved = sum(compare_scalar_runs("p", a, _runs(rng, 1.0, 0.04, n), 0.03).verdict == "within"
                   for _ in range(200))
    assert resolved > 150
    # when A's error alone exceeds the margin, B's runs alone cannot resolve it
    assert effort_to_resolve(0.0, 0.05, 0.02, 4, runs_a=4, runs_b=4, var_a=1e-3, var_b=1e-4).runs_b_alone == math.inf


def test_error_coverage_of_honest_and_of_underestimated_errors():
    rng = np.random.default_rng(51)
    values = rng.normal(1.0, 0.02, 16)
    honest = error_coverage(values, np.full(16, 0.02))
    assert 0.7 < honest["ratio"] < 1.3 and honest["dof"] == 15 and 0.01 < honest["p_high"] < 0.99
    low = error_coverage(values, np.full(16, 0.02 / 6))
    assert low["ratio"] > 4 and low["p_high"] < 1e-6
    assert math.isnan(error_coverage([1.0], [0.1])["ratio"])


# ----------------------------------------------------------------------------- compare_quantity: significance of one pair
QUANTITIES = ("density_ratio", "temperature", "temperature_plus", "temperature_minus", "mean_free_path")


def synthetic_profiles(rng, shift=0.0, bins=30, blocks=20, sigma=0.05):
    """Two runs' profiles: true value 1 + x/30, each bin the mean of `blocks` noisy block means."""
    x = np.arange(bins) + 0.5
    out = {"x": x}
    for q in QUANTITIES:
        blocks_ = 1 + x / 30 + shift + rng.normal(0, sigma, (blocks, bins))
        out[q] = blocks_.mean(axis=0)
        out[f"{q}_err"] = blocks_.std(axis=0, ddof=1) / np.sqrt(blocks)
    return out


def test_false_alarm_rate_is_at_most_alpha():
    # 400 pairs of statistically identical runs, independent bins: Bonferroni's family-wise
    # rate is just below alpha = 0.01 per quantity; binomial sd over 2000 trials is 0.0022
    rng = np.random.default_rng(7)
    fails = trials = 0
    for _ in range(400):
        a, b = synthetic_profiles(rng), synthetic_profiles(rng)
        comparisons = [compare_quantity(a, b, q, 20, 20, alpha=0.01) for q in QUANTITIES]
        fails += sum(not c.passed for c in comparisons)
        trials += len(comparisons)
    assert fails / trials < 0.01 + 3 * np.sqrt(0.01 * 0.99 / trials)
    assert fails / trials > 0.002


def test_correlated_bins_do_not_raise_false_alarms():
    # a global fluctuation shared by all bins of a block (sd 0.05) on top of bin noise:
    # chi2 over bins would reject far too often, the Bonferroni max-|z| test stays below alpha
    rng = np.random.default_rng(10)

    def correlated():
        x = np.arange(30) + 0.5
        out = {"x": x}
        blocks = 1 + x / 30 + rng.normal(0, 0.05, (20, 1)) + rng.normal(0, 0.01, (20, 30))
        out["temperature"] = blocks.mean(axis=0)
        out["temperature_err"] = blocks.std(axis=0, ddof=1) / np.sqrt(20)
        return out

    results = [compare_quantity(correlated(), correlated(), "temperature", 20, 20, alpha=0.01)
               for _ in range(300)]
    bonferroni_rate = np.mean([not c.passed for c in results])
    chi2_rate = np.mean([c.p_value < 0.01 for c in results])
    assert bonferroni_rate < 0.01 + 3 * np.sqrt(0.01 / 300)
    assert chi2_rate > 0.1  # ten times alpha: why the chi-square is only descriptive here


def test_a_shift_of_a_few_errors_is_caught():
    rng = np.random.default_rng(8)
    # per-bin error ~0.05/sqrt(20) = 0.011 per run, combined 0.016; a shift of 0.08 is 5 combined
    # sigma in every bin, well above the Bonferroni bound 4.15 for 30 bins at alpha = 1e-3
    a, b = synthetic_profiles(rng), synthetic_profiles(rng, shift=0.08)
    c = compare_quantity(a, b, "temperature", 20, 20)
    assert not c.passed and c.max_abs_deviation > c.threshold
