"""granlmp.analysis.stats.systematics on a synthetic extraction with a known answer."""

import math

import numpy as np
import pytest

from granlmp.analysis.stats.systematics import SystematicsError, distance, extract


def test_half_range_and_distance():
    e = extract({"nominal": (1.0, 0.1), "wide window": 1.2, "quadratic T_L": 0.9})
    assert (e.value, e.stat) == (1.0, 0.1)
    assert e.syst == pytest.approx(0.15, rel=1e-15)
    assert e.total == pytest.approx(math.sqrt(0.01 + 0.0225), rel=1e-15)
    assert e.distance(1.5) == pytest.approx(-0.5 / math.sqrt(0.0325), rel=1e-15)
    assert distance(1.0, 0.1, 0.15, 1.5) == e.distance(1.5)


def test_a_variant_inside_the_envelope_changes_nothing():
    base = {"a": (1.0, 0.1), "b": 1.2, "c": 0.9}
    more = dict(base, d=1.05, e=1.05)
    assert extract(more).syst == extract(base).syst
    # the standard deviation would shrink: the reason half-range is the default
    assert extract(more, spread="std").syst < extract(base, spread="std").syst
    assert extract(base, spread="std").syst == pytest.approx(np.std([1.0, 1.2, 0.9], ddof=1), rel=1e-14)


def test_callables_are_evaluated_once():
    """A synthetic extraction: the mean of noisy data under two estimators, stat from the nominal."""
    rng = np.random.default_rng(3)
    data = 2.0 + 0.1 * rng.standard_normal(400)
    calls = []

    def mean():
        calls.append("mean")
        return float(data.mean()), float(data.std(ddof=1) / math.sqrt(len(data)))

    def trimmed():
        calls.append("trimmed")
        s = np.sort(data)
        return float(s[20:-20].mean())

    e = extract({"mean": mean, "trimmed mean": trimmed})
    assert calls == ["mean", "trimmed"]
    assert e.value == pytest.approx(2.0, abs=4 * e.stat)
    assert e.syst == pytest.approx(0.5 * abs(e.variants["mean"] - e.variants["trimmed mean"]), rel=1e-14)
    assert abs(e.distance(2.0)) < 4


def test_bad_input():
    with pytest.raises(SystematicsError, match="^variants"):
        extract({})
    with pytest.raises(SystematicsError, match="^nominal"):
        extract({"a": (1.0, 0.1)}, nominal="b")
    with pytest.raises(SystematicsError, match="^stat"):
        extract({"a": 1.0, "b": 2.0})
    with pytest.raises(SystematicsError, match="^spread"):
        extract({"a": (1.0, 0.1)}, spread="max")
    with pytest.raises(SystematicsError, match=r"^variants\['b'\]"):
        extract({"a": (1.0, 0.1), "b": math.nan})
    with pytest.raises(SystematicsError, match="^stat, syst"):
        distance(1.0, 0.0, 0.0, 2.0)
