"""The cross-check statistic on synthetic profiles with known errors."""

import numpy as np

from granlmp.analysis.stats.compare import compare_quantity, compare_scalar, cross_check, energy_balance


def synthetic_profiles(rng, shift=0.0, bins=30, blocks=20, sigma=0.05):
    """Two runs' profiles: true value 1 + x/30, each bin the mean of `blocks` noisy block means."""
    x = np.arange(bins) + 0.5
    out = {"x": x}
    for q in ("density_ratio", "temperature", "temperature_plus", "temperature_minus",
              "mean_free_path"):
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
        cc = cross_check(synthetic_profiles(rng), synthetic_profiles(rng), 20, 20, alpha=0.01)
        fails += sum(not c.passed for c in cc.comparisons.values())
        trials += len(cc.comparisons)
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


def test_scalar_comparison():
    ok = compare_scalar("T", (1.00, 0.01), (1.02, 0.01), 10, 10)
    bad = compare_scalar("T", (1.00, 0.01), (1.10, 0.01), 10, 10)
    assert ok.passed and not bad.passed and abs(ok.deviation) < 2


def test_energy_balance_of_a_steady_and_a_heating_run():
    t = np.arange(0, 1001.0)
    rng = np.random.default_rng(9)
    inj = np.cumsum(np.r_[0, 2.0 + rng.normal(0, 0.5, 1000)])
    dis = np.cumsum(np.r_[0, 2.0 + rng.normal(0, 0.5, 1000)])
    ke = 100 + inj - dis
    ts = {"time": t, "energy_injected": inj, "energy_dissipated": dis, "kinetic_energy": ke}
    eb = energy_balance(ts, 200.0)
    assert abs(eb.deviation) < 4 and abs(eb.bookkeeping_error) < 1e-12
    heating = dict(ts, energy_dissipated=np.cumsum(np.r_[0, 1.5 + rng.normal(0, 0.5, 1000)]))
    assert energy_balance(heating, 200.0).deviation > 10
