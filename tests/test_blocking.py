"""Blocking analysis (granlmp.analysis.stats.correlated) against series whose error of the mean is known exactly."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from granlmp.analysis.stats.correlated import Blocking, combine


def ar1(phi, n, seed, mean=0.0):
    """x_t = phi x_{t-1} + e_t, e ~ N(0, 1), started in its stationary state."""
    rng = np.random.default_rng(seed)
    return lfilter([1.0], [1.0, -phi], rng.normal(size=n + 3000))[3000:] + mean


def ar1_error(phi, n):
    """Standard error of the mean of n AR(1) samples (large n): var x (1 + phi) / (1 - phi) / n."""
    return math.sqrt((1.0 / (1.0 - phi ** 2)) * (1.0 + phi) / (1.0 - phi) / n)


def fed(x):
    b = Blocking(np.size(x[0]))
    for v in x:
        b.update(np.atleast_1d(v))
    return b


def test_uncorrelated_series_gives_the_naive_error():
    x = np.random.default_rng(1).normal(size=4096)
    err, converged = fed(x).error(0)
    assert converged
    assert err == pytest.approx(x.std(ddof=1) / math.sqrt(len(x)), rel=0.03)


def test_levels_and_sums_match_a_direct_blocking():
    # the online sums equal those of the series blocked in pairs, level by level
    x = np.random.default_rng(2).normal(size=1000)
    b = fed(x)
    assert b.n == 1000 and b.mean()[0] == pytest.approx(x.mean())
    level = x.copy()
    for lv in b.levels:
        assert lv["n"] == len(level)
        assert lv["s1"][0] == pytest.approx(level.sum())
        assert lv["lag"][0, 0] == pytest.approx(np.dot(level[:-1], level[1:]))
        level = 0.5 * (level[0:len(level) // 2 * 2:2] + level[1:len(level) // 2 * 2:2])
    assert len(b.levels) <= math.log2(1000) + 1  # memory: log2 of the samples


@pytest.mark.slow  # a long physics check (the default run stays under 10 minutes)
@pytest.mark.parametrize("phi", [0.9, 0.99])
def test_correlated_series_error_matches_the_exact_one(phi):
    # measured over 40 seeds: ratio 1.00 (spread 0.11) at phi = 0.9, 1.01 (0.22) at 0.99;
    # the mean over 20 seeds is within 3 spreads / sqrt(20) of 1
    n, seeds = 10_000, 20
    ratios = []
    for seed in range(seeds):
        err, converged = fed(ar1(phi, n, seed)).error(0)
        assert converged
        ratios.append(err / ar1_error(phi, n))
    spread = {0.9: 0.11, 0.99: 0.22}[phi]
    assert np.mean(ratios) == pytest.approx(1.0, abs=3 * spread / math.sqrt(seeds))
    # the naive error is far too small for such series: the blocking is doing the work
    naive = ar1(phi, n, 0).std() / math.sqrt(n)
    assert naive < 0.5 * ar1_error(phi, n)


def test_a_series_short_for_its_correlation_time_is_marked():
    err, converged = fed(ar1(0.999, 2000, 3)).error(0)
    assert not converged and err > 0


def test_ratio_of_two_series_that_wander_together():
    # P = 2 E + small noise, E wandering slowly: the ratio's error is that of the noise,
    # far below the error of either mean, and its series decorrelates at once
    n = 8192
    e = 5.0 + ar1(0.995, n, 4)
    noise = np.random.default_rng(5).normal(0.0, 0.01, n)
    b = fed(np.column_stack([2.0 * e + noise, e]))
    value, err, converged = combine([b], ratio=(0, 1))
    assert value == pytest.approx(2.0, abs=1e-3)
    assert converged
    expected = 0.01 / math.sqrt(n) / e.mean()  # d(P/E) = dP / E for fixed E
    assert err == pytest.approx(expected, rel=0.15)
    assert err < 0.01 * b.error(0)[0]


def test_combine_weights_independent_runs_by_length():
    a, b = fed(ar1(0.5, 4000, 6, mean=1.0)), fed(ar1(0.5, 2000, 7, mean=1.0))
    value, err, converged = combine([a, b], [1.0])
    assert value == pytest.approx((4000 * a.mean()[0] + 2000 * b.mean()[0]) / 6000)
    ea, eb = a.error(0)[0], b.error(0)[0]
    assert err == pytest.approx(math.hypot(4000 / 6000 * ea, 2000 / 6000 * eb))
    assert converged
    assert combine([], [1.0])[0] != combine([], [1.0])[0]  # NaN


def test_a_quantity_not_measured_leaves_the_others_their_errors():
    # the bulk of a narrow channel is empty (NaN): the wall pressures keep their errors
    x = np.random.default_rng(8).normal(size=512)
    b = fed(np.column_stack([x, np.full_like(x, np.nan)]))
    err, converged = b.error(0)
    assert converged and err == pytest.approx(x.std(ddof=1) / math.sqrt(len(x)), rel=0.05)
    assert math.isnan(b.error(1)[0])
