"""The energy balance of one run: energy injected at the heated wall against energy dissipated in
collisions, over the sampling window of its ``timeseries.csv``, in units of its block error."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class EnergyBalance:
    """Energy injected at the heated wall against energy dissipated, over the sampling window.

    Rates are per unit time [energy/time]; ``imbalance`` = injected - dissipated rate, with its
    standard error from the scatter of block rates.  In a steady state the imbalance is zero
    within error; ``bookkeeping_error`` = (injected - dissipated - Delta KE) / injected is zero
    to round-off for exact accounting.
    """

    injected_rate: float
    dissipated_rate: float
    imbalance: float
    imbalance_err: float
    bookkeeping_error: float
    n_blocks: int
    injected_rate_err: float = float("nan")
    dissipated_rate_err: float = float("nan")

    @property
    def deviation(self) -> float:
        return self.imbalance / self.imbalance_err if self.imbalance_err > 0 else float("inf")

    @property
    def relative_imbalance(self) -> float:
        return self.imbalance / self.injected_rate if self.injected_rate else float("nan")


def energy_balance(timeseries: dict, t_start: float, n_blocks: int = 10) -> EnergyBalance:
    """Energy balance of the window t >= t_start of a ``timeseries.csv`` (cumulative columns)."""
    t = np.asarray(timeseries["time"], float)
    sel = t >= t_start - 1e-9
    if sel.sum() < n_blocks + 1:
        raise ValueError(f"only {int(sel.sum())} samples after t = {t_start}; need > {n_blocks}")
    t, inj = t[sel], np.asarray(timeseries["energy_injected"], float)[sel]
    dis = np.asarray(timeseries["energy_dissipated"], float)[sel]
    ke = np.asarray(timeseries["kinetic_energy"], float)[sel]
    span = t[-1] - t[0]
    edges = np.linspace(0, len(t) - 1, n_blocks + 1).round().astype(int)
    dt = np.diff(t[edges])
    block_inj = np.diff(inj[edges]) / dt
    block_dis = np.diff(dis[edges]) / dt
    diff = block_inj - block_dis
    injected = (inj[-1] - inj[0]) / span
    dissipated = (dis[-1] - dis[0]) / span
    bookkeeping = ((inj[-1] - inj[0]) - (dis[-1] - dis[0]) - (ke[-1] - ke[0]))
    root_n = np.sqrt(n_blocks)
    return EnergyBalance(injected, dissipated, injected - dissipated,
                         float(diff.std(ddof=1) / root_n),
                         bookkeeping / (inj[-1] - inj[0]) if inj[-1] > inj[0] else float("nan"),
                         n_blocks, float(block_inj.std(ddof=1) / root_n),
                         float(block_dis.std(ddof=1) / root_n))
