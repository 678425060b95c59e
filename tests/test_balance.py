"""The energy balance of one run on synthetic time series: steady and heating."""

import numpy as np

from granlmp.analysis.stats.balance import energy_balance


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
