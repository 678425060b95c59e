"""The report's "which input is off": the measured inputs' departures come from their tables, and each
sentence changes with the numbers it states."""

import copy

import numpy as np
import pytest

from granlmp.analysis.theory import cooling_measured, enskog, transport_measured
from granlmp.analysis.theory.eos import AREA_FRACTION_CLOSE
from granlmp.workflows.paper_inputs import _sentences, input_departures, swaps


def test_departures_are_the_tables_ratios_at_the_bins_densities():
    rho = np.array([0.25, 0.40, 0.55])
    dep = input_departures(rho)
    phi = rho * AREA_FRACTION_CLOSE
    kappa = transport_measured.ratio_to_enskog(phi)
    assert dep["conductivity"] == pytest.approx((kappa.min(), kappa.max()))
    chi = enskog.contact_value(phi, "measured") / enskog.contact_value(phi, "henderson")
    assert dep["contact"] == pytest.approx((chi.min(), chi.max()))
    cool = cooling_measured.ratio_to_enskog(phi)
    assert dep["cooling"] == pytest.approx((cool.min(), cool.max()))
    # the densest bin beyond the conductivity table is clipped to its end, not refused
    lo, hi = transport_measured.range_of_table()
    beyond = input_departures(np.array([0.76]))["conductivity"][0]
    assert beyond == pytest.approx(float(transport_measured.ratio_to_enskog(hi)))


def _result(pred):
    names = list(swaps())
    return {"run_a": {"chi2_per_bin": {names[0]: pred, names[1]: 3.0, names[2]: 1.2}, "density_ratio": (0.2, 0.5),
                      "departures": {"conductivity": (1.05, 1.10), "contact": (1.0, 1.01), "cooling": (0.99, 1.0)}},
            "run_b": {"chi2_per_bin": {names[0]: 1.0, names[1]: 2.0, names[2]: 0.9}, "density_ratio": (0.1, 0.3),
                      "departures": {"conductivity": (1.02, 1.08), "contact": (1.0, 1.0), "cooling": (0.995, 1.0)}}}, names


def test_a_changed_number_changes_its_sentence():
    res, names = _result(2.0)
    text = "\n".join(_sentences(res, names))
    assert f"With {names[1]} in place of the measured one, chi2 per bin is higher on 2 of 2 runs (median ratio 1.75)" in text
    assert "by -1.0% to +0.0%" in text and "+2.0% to +10.0% off Enskog's" in text
    assert "Still off the target (chi2 per bin <= 1.5) with every measured input: run_a (2.0, rho/rho_c 0.20-0.50)." in text
    assert "The target holds on 1 of 2 runs: run_b." in text
    res2, _ = _result(1.4)
    text2 = "\n".join(_sentences(res2, names))
    assert "Still off" not in text2 and "The target holds on 2 of 2 runs" in text2 and text2 != text
    res3 = copy.deepcopy(res)
    res3["run_a"]["departures"]["cooling"] = (0.97, 1.0)
    assert "by -3.0% to +0.0%" in "\n".join(_sentences(res3, names))
