"""Steady-state detection on synthetic time series."""

import numpy as np
import pytest

from granlmp.analysis.stats.steady import steady_state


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
