"""Engine against engine, and the energy balance of one run, in units of the statistical error.

Whether two engines *agree* is decided elsewhere, against a tolerance, with errors from
independent runs (:mod:`granlmp.analysis.stats.agreement`, used by ``granlmp validate``, ``granlmp
tradeoff`` and the cross-check test).  This module keeps the significance statistics of
one pair of profiles (deviations in units of the combined block error; the trade-off's
``max_abs_z`` and ``chi2_dof`` columns describe its runs with them), the mean of a
time-series column with its block error, and the energy balance of a run.

Cross-check criterion
---------------------
For a quantity q and bin i, the two runs give q_a ± s_a and q_b ± s_b, each error from
n_blocks block means.  The difference in units of the combined error,
t_i = (q_a - q_b) / sqrt(s_a^2 + s_b^2), follows Student's t with the Welch-Satterthwaite
degrees of freedom nu_i (errors estimated from few blocks have heavy tails); each t_i is
mapped to the normal deviate z_i with the same tail probability.

The bins of one profile are *not* independent: a slow global fluctuation of the gas (its
temperature wanders on the time scale of heat diffusion across the box) moves all bins
together.  So the verdict uses a test that is valid under any correlation between bins:
Bonferroni's, which fails a quantity when max_i |z_i| exceeds the normal deviate of
``alpha / (2 n_bins)``.  With the default alpha = 1e-3 per quantity and five quantities, a
correct pair of engines fails by chance less than 0.5% of the time, whatever the
correlations.  The chi-square sum of z_i^2 is reported beside it as a description (it would
be the right test for independent bins, and is too liberal here).  Uniform shifts of a whole
profile, which the bin-wise test sees only weakly, are tested on scalars with honest block
errors: the mean temperature and the heated-wall power (:func:`compare_scalar`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

DEFAULT_QUANTITIES = ("density_ratio", "temperature", "temperature_plus", "temperature_minus",
                      "mean_free_path")


@dataclass
class QuantityComparison:
    """One quantity of two profiles, bin by bin."""

    quantity: str
    x: np.ndarray
    deviation: np.ndarray  # z_i, NaN where a bin was not compared
    relative_difference: np.ndarray  # (a - b) / b
    chi2: float
    dof: int
    p_value: float
    alpha: float

    @property
    def threshold(self) -> float:
        """Bonferroni bound on max |z| at family-wise level alpha over the compared bins."""
        return float(stats.norm.isf(self.alpha / (2 * max(self.dof, 1))))

    @property
    def passed(self) -> bool:
        return self.dof > 0 and self.max_abs_deviation < self.threshold

    @property
    def max_abs_deviation(self) -> float:
        d = np.abs(self.deviation[np.isfinite(self.deviation)])
        return float(d.max()) if d.size else float("nan")

    @property
    def mean_abs_relative_difference(self) -> float:
        d = np.abs(self.relative_difference[np.isfinite(self.relative_difference)])
        return float(d.mean()) if d.size else float("nan")


@dataclass
class ScalarComparison:
    """Two estimates of one number, each with a block error from n blocks."""

    name: str
    a: float
    a_err: float
    b: float
    b_err: float
    n_blocks_a: int
    n_blocks_b: int
    alpha: float = 1e-3

    @property
    def deviation(self) -> float:
        t = (self.a - self.b) / math.hypot(self.a_err, self.b_err)
        va, vb = self.a_err ** 2, self.b_err ** 2
        nu = (va + vb) ** 2 / (va ** 2 / max(self.n_blocks_a - 1, 1) + vb ** 2 / max(self.n_blocks_b - 1, 1))
        return float(np.sign(t) * stats.norm.isf(max(stats.t.sf(abs(t), nu), 1e-300)))

    @property
    def relative_difference(self) -> float:
        return (self.a - self.b) / self.b

    @property
    def threshold(self) -> float:
        return float(stats.norm.isf(self.alpha / 2))

    @property
    def passed(self) -> bool:
        return abs(self.deviation) < self.threshold


def compare_scalar(name: str, a: tuple[float, float], b: tuple[float, float], n_blocks_a: int,
                   n_blocks_b: int, alpha: float = 1e-3) -> ScalarComparison:
    """Compare (value, error) pairs; the test is two-sided at level alpha (Welch t)."""
    return ScalarComparison(name, a[0], a[1], b[0], b[1], n_blocks_a, n_blocks_b, alpha)


def timeseries_mean(timeseries: dict, column: str, t_start: float, n_blocks: int) -> tuple[float, float]:
    """Mean of a ``timeseries.csv`` column over t > t_start and its block standard error."""
    t = np.asarray(timeseries["time"], float)
    v = np.asarray(timeseries[column], float)[t > t_start + 1e-9]
    blocks = np.array_split(v, n_blocks)
    means = np.array([b.mean() for b in blocks])
    return float(v.mean()), float(means.std(ddof=1) / math.sqrt(n_blocks))


@dataclass
class CrossCheck:
    comparisons: dict[str, QuantityComparison] = field(default_factory=dict)
    scalars: dict[str, ScalarComparison] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.comparisons.values()) and \
            all(c.passed for c in self.scalars.values())

    def table(self) -> str:
        """A markdown table, one row per quantity."""
        rows = ["| quantity | bins | max abs z | bound | chi2 (independent bins) | mean abs rel. diff. | verdict |",
                "| --- | --- | --- | --- | --- | --- | --- |"]
        for c in self.comparisons.values():
            rows.append(f"| {c.quantity} | {c.dof} | {c.max_abs_deviation:.2f} | {c.threshold:.2f} | "
                        f"{c.chi2:.1f} | {c.mean_abs_relative_difference:.2%} | "
                        f"{'pass' if c.passed else 'FAIL'} |")
        for sc in self.scalars.values():
            rows.append(f"| {sc.name} (scalar) | 1 | {abs(sc.deviation):.2f} | {sc.threshold:.2f} | | "
                        f"{abs(sc.relative_difference):.2%} | {'pass' if sc.passed else 'FAIL'} |")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        out = {q: {"chi2": c.chi2, "dof": c.dof, "p_value_independent_bins": c.p_value,
                   "passed": c.passed, "max_abs_deviation": c.max_abs_deviation,
                   "bound": c.threshold,
                   "mean_abs_relative_difference": c.mean_abs_relative_difference}
               for q, c in self.comparisons.items()}
        out.update({name: {"a": c.a, "a_err": c.a_err, "b": c.b, "b_err": c.b_err,
                           "deviation": c.deviation, "passed": c.passed}
                    for name, c in self.scalars.items()})
        return out | {"passed": self.passed}


def compare_quantity(a: dict, b: dict, quantity: str, n_blocks_a: int, n_blocks_b: int,
                     alpha: float = 1e-3, min_reachable: float = 0.0) -> QuantityComparison:
    """Compare one column of two profile tables (see module docstring)."""
    qa, sa = np.asarray(a[quantity], float), np.asarray(a[f"{quantity}_err"], float)
    qb, sb = np.asarray(b[quantity], float), np.asarray(b[f"{quantity}_err"], float)
    if qa.shape != qb.shape:
        raise ValueError(f"{quantity}: profiles have {qa.size} and {qb.size} bins; compare equal bins")
    ok = np.isfinite(qa) & np.isfinite(qb) & np.isfinite(sa) & np.isfinite(sb) & ((sa > 0) | (sb > 0))
    if "reachable_fraction" in a:
        ok &= np.asarray(a["reachable_fraction"]) > min_reachable
    combined = np.sqrt(np.where(ok, sa ** 2 + sb ** 2, 1.0))
    t = np.where(ok, (qa - qb) / combined, np.nan)
    # Welch-Satterthwaite degrees of freedom of the combined error
    va, vb = sa ** 2, sb ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        nu = (va + vb) ** 2 / (va ** 2 / max(n_blocks_a - 1, 1) + vb ** 2 / max(n_blocks_b - 1, 1))
    nu = np.where(np.isfinite(nu), nu, 1.0)
    z = np.full(qa.shape, np.nan)
    if ok.any():
        tail = stats.t.sf(np.abs(t[ok]), nu[ok])
        z[ok] = np.sign(t[ok]) * stats.norm.isf(np.clip(tail, 1e-300, 0.5))
    chi2 = float(np.nansum(z[ok] ** 2))
    dof = int(ok.sum())
    p = float(stats.chi2.sf(chi2, dof)) if dof else float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(ok, (qa - qb) / qb, np.nan)
    return QuantityComparison(quantity, np.asarray(a["x"], float), z, rel, chi2, dof, p, alpha)


def cross_check(a: dict, b: dict, n_blocks_a: int, n_blocks_b: int,
                quantities=DEFAULT_QUANTITIES, alpha: float = 1e-3) -> CrossCheck:
    """Compare two profile tables (``RunDir.read_profiles()``) quantity by quantity."""
    out = CrossCheck()
    for q in quantities:
        out.comparisons[q] = compare_quantity(a, b, q, n_blocks_a, n_blocks_b, alpha)
    return out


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
