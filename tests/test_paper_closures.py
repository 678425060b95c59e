"""The closures' side-by-side sentences are computed: a change in a measured chi2 changes the sentence."""

import copy
import math

from granlmp.workflows.paper_closures import DENSITY_CLASSES, PREDICTED_LABEL, _conclusions, closure_cases


def _result(chi2_enskog: float) -> dict:
    labels = list(closure_cases({"gamma": 1.7, "alpha": 1.2}, {"gamma": 1.9, "alpha": 1.1}))
    chi2 = {lb: 400.0 for lb in labels}
    chi2["Enskog, measured chi, centres"] = chi2_enskog
    per_class = {lb: [chi2[lb] / 100] * (len(DENSITY_CLASSES) - 1) for lb in labels}
    return {"all": {lb: {"chi2": chi2[lb], "bins": 100} for lb in labels},
            "by_density_class": per_class,
            "by_restitution": {lb: {"0.99": chi2[lb] / 100} for lb in labels}}, labels


def test_every_side_by_side_row_is_there():
    labels = list(closure_cases({"gamma": 1.7, "alpha": 1.2}, {"gamma": 1.9, "alpha": 1.1}))
    assert sum("box" in lb for lb in labels) == 4 and sum("measured chi" in lb for lb in labels) == 5
    assert sum("measured conductivity" in lb for lb in labels) == 2
    assert labels[-1] == PREDICTED_LABEL and closure_cases(None)[PREDICTED_LABEL]["phases"] == "coexistence"
    assert any("fitted on the box" in lb for lb in labels) and any("(fitted), centres" in lb for lb in labels)


def test_a_measured_number_changes_its_sentence():
    (res, labels) = _result(120.0)
    text = "\n".join(_conclusions(res, labels, DENSITY_CLASSES))
    assert "Enskog, measured chi, centres**: chi2 per bin 1.20 over 100 bins" in text
    assert "(chi2 per bin < 2) at 0.00-0.10, 0.10-0.20" in text and "at restitution 0.99." in text
    res2 = copy.deepcopy(res)
    res2["all"]["Enskog, measured chi, centres"]["chi2"] = 150.0
    res2["by_density_class"]["Enskog, measured chi, centres"] = [2.5] * (len(DENSITY_CLASSES) - 1)
    res2["by_restitution"]["Enskog, measured chi, centres"] = {"0.99": 2.5}
    text2 = "\n".join(_conclusions(res2, labels, DENSITY_CLASSES))
    assert "chi2 per bin 1.50 over 100 bins" in text2 and text2 != text
    assert "at no density class rho/rho_c, and at restitution none." in text2
    assert "with the measured contact value (centres)" in text2 and "1.50" in text2
    assert math.isclose(res2["all"]["Enskog, measured chi, centres"]["chi2"] / 100, 1.5)
    # the measured conductivity's sentence: Enskog's 1.50 -> the measured conductivity's (400 / 100 bins)
    assert ("in place of Enskog's: chi2 per bin 1.50 -> 4.00 (Enskog, measured chi, centres)" in text2
            and "1.20 -> 4.00" in text)
