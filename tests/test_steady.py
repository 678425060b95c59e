"""Steady-state detection on synthetic time series."""

import numpy as np
import pytest

from granlmp.analysis.stats.steady import clustering, steady_state, steady_state_fields


def _series(transient_amplitude=0.0, tau=200.0, seed=0):
    """AR(1) noise (correlation time ~10 samples) around 1, plus an exponential relaxation."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3000.0, 1.0)
    noise = np.zeros_like(t)
    for i in range(1, len(t)):
        noise[i] = 0.9 * noise[i - 1] + 0.02 * rng.standard_normal()
    q = 1.0 + noise + transient_amplitude * np.exp(-t / tau)
    return {"time": t, "temperature": q}


def test_stationary_series_is_steady():
    """Stationary noise: steady in (at least) 18 of 20 seeds at 3 sigma (block means are nearly independent)."""
    steady = sum(steady_state(_series(seed=s), 500.0).steady for s in range(20))
    assert steady >= 18


def test_transient_is_flagged_with_a_warning():
    """A relaxation with time 2000 (longer than the window) is caught, with a one-line warning."""
    rep = steady_state(_series(transient_amplitude=0.5, tau=2000.0), 500.0)
    assert not rep.steady and rep.verdict == "transient"
    assert "transient" in rep.warning and "\n" not in rep.warning
    assert rep.numbers["relative_drift_over_window"] < 0
    assert "equilibration_tail_relative" in rep.numbers


def test_too_few_samples_undetermined():
    rep = steady_state({"time": np.arange(5.0), "temperature": np.ones(5)}, 0.0)
    assert rep.verdict == "undetermined" and not rep.steady
    with pytest.raises(ValueError):
        steady_state(_series(), 0.0, n_blocks=3)


def _counter(rate, seed=0):
    """A cumulative collision counter sampled every unit of time: Poisson counts of mean rate(t),
    with the AR(1) series of _series as its temperature."""
    ts = _series(seed=seed)
    rng = np.random.default_rng(100 + seed)
    counts = rng.poisson(rate(ts["time"]))
    ts["collisions"] = np.cumsum(counts).astype(float)
    return ts


def test_a_collision_rate_that_grows_through_the_window_is_clustering():
    """The rate grows 50x over the window while the temperature stays stationary (as in a run
    that collapses into a cluster): steady_state_fields says "clustering", with its warning."""
    ts = _counter(lambda t: 300.0 * np.exp(np.log(50.0) * np.clip(t - 500.0, 0, None) / 2500.0))
    fields = steady_state_fields(ts, 500.0, 10)
    assert steady_state(ts, 500.0).verdict == "steady"
    assert fields["steady_state"] == "clustering" and "clustering" in fields["steady_state_warning"]
    assert 25 < fields["steady_state_numbers"]["collision_rate"]["growth_over_window"] < 100


def test_a_stationary_collision_rate_is_not_clustering():
    """Poisson counts at a constant rate: clustering in none of 20 seeds, and a falling rate
    (a gas cooling) is no clustering either."""
    assert not any(clustering(_counter(lambda t: 300.0 + 0 * t, seed=s), 500.0)["clustering"] for s in range(20))
    assert not clustering(_counter(lambda t: 300.0 * np.exp(-t / 1000.0)), 500.0)["clustering"]
    assert clustering({"time": np.arange(100.0), "temperature": np.ones(100)}, 0.0) is None
