"""The cross-check statistic on synthetic profiles with known errors."""

import numpy as np

from analysis.compare import compare_quantity, cross_check, energy_balance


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


def test_false_alarm_rate_is_near_alpha():
    # 400 pairs of statistically identical runs: with alpha = 0.01 per quantity, the
    # fraction failing should be ~0.01; its binomial sd over 400*5 trials is 0.0022
    rng = np.random.default_rng(7)
    fails = trials = 0
    for _ in range(400):
        cc = cross_check(synthetic_profiles(rng), synthetic_profiles(rng), 20, 20, alpha=0.01)
        fails += sum(not c.passed for c in cc.comparisons.values())
        trials += len(cc.comparisons)
    assert abs(fails / trials - 0.01) < 4 * np.sqrt(0.01 * 0.99 / trials)


def test_a_shift_of_a_few_errors_is_caught():
    rng = np.random.default_rng(8)
    # per-bin error ~0.05/sqrt(20)=0.011 per run; a shift of 0.03 is ~2 combined sigma in every bin
    a, b = synthetic_profiles(rng), synthetic_profiles(rng, shift=0.03)
    c = compare_quantity(a, b, "temperature", 20, 20)
    assert not c.passed and c.p_value < 1e-6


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
