"""Agreement of two engines, quantity by quantity, against a tolerance: the project's one
definition of "agree".

A user asks how far a simulation (engine B, LAMMPS) is from the exact model (engine A,
the event-driven engine), not whether a difference is statistically significant.  So every
compared quantity gets a relative difference

    D = (q_B - q_A) / q_A

with a confidence interval, and one of three verdicts against a relative tolerance tau:

* ``within``: the whole interval lies inside [-tau, +tau].  With the (1 - 2 alpha) interval
  this is the two one-sided tests of equivalence (Schuirmann, J. Pharmacokin. Biopharm. 15,
  657 (1987)) at level alpha;
* ``outside``: the whole interval lies beyond +tau or beyond -tau: the difference is larger
  than the tolerance, with the sign of D;
* ``unresolved``: the interval straddles a bound.  The verdict then says how much more
  effort would resolve it: the error of a mean of n independent runs falls as 1/sqrt(n),
  so the interval's half-width h shrinks to the margin m = | tau - |D| | after about
  n (h/m)^2 runs per engine (or, for a per-run error that falls as 1/sqrt(time), that
  factor more sampling time).

Errors come from independent runs (seeds): each engine's value is the mean of its runs and
its standard error the scatter between them, s / sqrt(n), which holds whatever the
correlations inside a run.  The error of D is the delta-method one,

    se(D)^2 = se_B^2 / q_A^2 + q_B^2 se_A^2 / q_A^4,

with Welch-Satterthwaite degrees of freedom, and the interval uses Student's t, since the
errors are estimated from few runs.

Profiles (density, temperatures, mean free path, P_xx(x)) are compared bin by bin and by
one weighted mean relative difference over the bins.  The bins of one profile are not
independent (the whole gas wanders together, and P_xx is one number across the box by the
momentum balance), so the weighted mean is formed in each run first,

    S_j = sum_i w_i q_ij / qbar_A,i,   with sum_i w_i = 1,

and compared between engines like a scalar: mean_j S_B,j - mean_j S_A,j = sum_i w_i D_i,
its error from the scatter of S between runs, which carries every correlation between the
bins.  The weights are inverse squared relative errors of the bins (from the pooled
scatter between runs), so noisy bins count less.

The module takes arrays and numbers only (no run directory).  The coverage of the interval
and the three verdicts are tested on synthetic data (tests/test_agreement.py).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

VERDICTS = ("within", "outside", "unresolved")
#: Two-sided confidence of the reported interval; a within verdict is then the two
#: one-sided tests at level (1 - CONFIDENCE) / 2 = 5% each.
CONFIDENCE = 0.90


@dataclass(frozen=True)
class Effort:
    """How much more effort would resolve an ``unresolved`` verdict.

    ``factor`` multiplies the number of independent runs per engine (or a per-run error's
    sampling time); inf when the difference sits on the tolerance, where no effort decides.
    """

    factor: float
    runs_now: int
    runs_needed: float

    def sentence(self) -> str:
        if not math.isfinite(self.factor):
            return "the difference sits on the tolerance: no finite effort resolves it"
        return (f"needs about {math.ceil(self.runs_needed)} independent runs per engine "
                f"(now {self.runs_now}), or {self.factor:.1f}x the sampling time per run")


@dataclass
class Agreement:
    """One compared quantity: D = (B - A)/A, its interval, the tolerance and the verdict.

    Attributes
    ----------
    quantity : str
    relative_difference : float
        D [dimensionless].
    error : float
        Standard error of D.
    dof : float
        Degrees of freedom of the error (Welch-Satterthwaite).
    interval : tuple of float
        The ``confidence`` two-sided interval of D.
    tolerance : float
        tau, relative.
    verdict : str
        One of :data:`VERDICTS`.
    effort : Effort or None
        For ``unresolved`` only.
    a, a_err, b, b_err : float
        The engines' values (for a profile: the weighted mean of S, about 1 for A) and errors.
    runs_a, runs_b : int
    bins : dict or None
        For a profile: ``x``, ``relative_difference``, ``error`` per bin, ``weight``, and
        ``largest_deviation`` (the bin of largest |D_i| / se_i: x, D_i, in errors).
    """

    quantity: str
    relative_difference: float
    error: float
    dof: float
    interval: tuple[float, float]
    tolerance: float
    verdict: str
    a: float
    a_err: float
    b: float
    b_err: float
    runs_a: int
    runs_b: int
    confidence: float = CONFIDENCE
    effort: Effort | None = None
    bins: dict | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        out = {"quantity": self.quantity, "relative_difference": self.relative_difference,
               "error": self.error, "dof": self.dof, "interval": list(self.interval),
               "confidence": self.confidence, "tolerance": self.tolerance, "verdict": self.verdict,
               "a": self.a, "a_err": self.a_err, "b": self.b, "b_err": self.b_err,
               "runs_a": self.runs_a, "runs_b": self.runs_b}
        if self.effort is not None:
            out["effort"] = {"factor": self.effort.factor, "runs_needed": self.effort.runs_needed,
                             "sentence": self.effort.sentence()}
        if self.bins is not None:
            out["bins"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.bins.items()}
        return out

    def sentence(self) -> str:
        """The verdict in words, e.g. "off by -4.0% (90% interval -5.1% .. -2.9%), beyond 2%"."""
        lo, hi = self.interval
        span = f"{100 * self.relative_difference:+.2f}% ({100 * self.confidence:.0f}% interval " \
               f"{100 * lo:+.2f}% .. {100 * hi:+.2f}%)"
        if self.verdict == "within":
            return f"within {100 * self.tolerance:g}%: {span}"
        if self.verdict == "outside":
            return f"off by {span}, beyond the tolerance of {100 * self.tolerance:g}%"
        return f"unresolved at {100 * self.tolerance:g}%: {span}; " + self.effort.sentence()


def verdict(lo: float, hi: float, tolerance: float) -> str:
    """within / outside / unresolved of the interval [lo, hi] against [-tolerance, +tolerance]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "unresolved"
    if -tolerance < lo and hi < tolerance:
        return "within"
    if lo > tolerance or hi < -tolerance:
        return "outside"
    return "unresolved"


def effort_to_resolve(difference: float, half_width: float, tolerance: float, runs: int) -> Effort:
    """The runs per engine (or the factor on sampling time) after which the interval,
    shrinking as 1/sqrt(effort), no longer straddles the tolerance."""
    margin = abs(tolerance - abs(difference))
    factor = (half_width / margin) ** 2 if margin > 0 else math.inf
    return Effort(factor, runs, runs * factor)


def mean_and_error(values) -> tuple[float, float, int]:
    """Mean of independent values, its standard error s / sqrt(n), and n (NaN error for n < 2)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = v.size
    if n == 0:
        return math.nan, math.nan, 0
    err = float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return float(v.mean()), err, n


def relative_difference(a: float, a_err: float, n_a: int, b: float, b_err: float,
                        n_b: int) -> tuple[float, float, float]:
    """D = (b - a)/a, its delta-method error and the Welch-Satterthwaite degrees of freedom."""
    d = (b - a) / a
    va = (b * a_err / a ** 2) ** 2
    vb = (b_err / a) ** 2
    se = math.sqrt(va + vb)
    denom = (va ** 2 / (n_a - 1) if n_a > 1 else math.inf) + (vb ** 2 / (n_b - 1) if n_b > 1 else math.inf)
    dof = (va + vb) ** 2 / denom if denom > 0 else math.inf
    return d, se, dof


def agreement(quantity: str, a: float, a_err: float, n_a: int, b: float, b_err: float, n_b: int,
              tolerance: float, confidence: float = CONFIDENCE, bins: dict | None = None) -> Agreement:
    """The :class:`Agreement` of two estimates (value, standard error, number of runs)."""
    if not tolerance > 0:
        raise ValueError(f"tolerance of {quantity}: must be > 0, got {tolerance!r}")
    d, se, dof = relative_difference(a, a_err, n_a, b, b_err, n_b)
    if math.isfinite(se) and math.isfinite(dof) and dof > 0:
        half = float(stats.t.isf((1 - confidence) / 2, dof)) * se
    elif math.isfinite(se):
        half = float(stats.norm.isf((1 - confidence) / 2)) * se
    else:
        half = math.inf
    lo, hi = d - half, d + half
    v = verdict(lo, hi, tolerance)
    effort = effort_to_resolve(d, half, tolerance, min(n_a, n_b)) if v == "unresolved" else None
    return Agreement(quantity, d, se, dof, (lo, hi), tolerance, v, a, a_err, b, b_err, n_a, n_b,
                     confidence, effort, bins)


def compare_scalar_runs(quantity: str, a_values, b_values, tolerance: float,
                        confidence: float = CONFIDENCE) -> Agreement:
    """Agreement of a scalar measured in independent runs of each engine (errors from the
    scatter between runs)."""
    a, a_err, n_a = mean_and_error(a_values)
    b, b_err, n_b = mean_and_error(b_values)
    return agreement(quantity, a, a_err, n_a, b, b_err, n_b, tolerance, confidence)


def compare_profile_runs(quantity: str, x, a_profiles, b_profiles, tolerance: float,
                         mask=None, confidence: float = CONFIDENCE) -> Agreement:
    """Agreement of a profile measured in independent runs of each engine.

    Parameters
    ----------
    quantity : str
    x : array_like, shape (bins,)
        Bin centres [length].
    a_profiles, b_profiles : array_like, shapes (n_a, bins) and (n_b, bins)
        One row per run; NaN where a run did not measure a bin.
    tolerance : float
        Relative tolerance on the weighted mean relative difference.
    mask : array_like of bool, shape (bins,), optional
        Bins to compare (default: every bin measured in at least two runs of each engine
        with a nonzero reference mean).

    Returns
    -------
    Agreement
        ``relative_difference`` is sum_i w_i D_i (see module docstring); ``bins`` holds the
        per-bin differences, their errors, the weights and the largest bin deviation.
    """
    a = np.atleast_2d(np.asarray(a_profiles, dtype=float))
    b = np.atleast_2d(np.asarray(b_profiles, dtype=float))
    x = np.asarray(x, dtype=float)
    if a.shape[1] != b.shape[1] or a.shape[1] != x.size:
        raise ValueError(f"{quantity}: profiles have {a.shape[1]} and {b.shape[1]} bins for {x.size} "
                         "bin centres; compare equal bins")
    na_bin, nb_bin = np.isfinite(a).sum(axis=0), np.isfinite(b).sum(axis=0)
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # bins no run measured: NaN
        ma, mb = np.nanmean(a, axis=0), np.nanmean(b, axis=0)
        sa = np.nanstd(a, axis=0, ddof=1) / np.sqrt(na_bin)
        sb = np.nanstd(b, axis=0, ddof=1) / np.sqrt(nb_bin)
    ok = (na_bin >= 2) & (nb_bin >= 2) & np.isfinite(ma) & np.isfinite(mb) & (ma != 0)
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    d_bin = np.full(x.shape, np.nan)
    e_bin = np.full(x.shape, np.nan)
    d_bin[ok] = (mb[ok] - ma[ok]) / ma[ok]
    e_bin[ok] = np.sqrt((sb[ok] / ma[ok]) ** 2 + (mb[ok] * sa[ok] / ma[ok] ** 2) ** 2)
    weight = np.zeros(x.shape)
    usable = ok & (e_bin > 0) & np.isfinite(e_bin)
    if not usable.any():
        nan = math.nan
        return Agreement(quantity, nan, nan, nan, (nan, nan), tolerance, "unresolved", nan, nan, nan, nan,
                         int(a.shape[0]), int(b.shape[0]), confidence,
                         Effort(math.inf, int(min(a.shape[0], b.shape[0])), math.inf),
                         {"x": x, "relative_difference": d_bin, "error": e_bin, "weight": weight})
    weight[usable] = 1.0 / e_bin[usable] ** 2
    weight /= weight.sum()
    # per-run weighted means normalised by the reference mean profile; a run missing a used
    # bin is left out of this quantity
    s_a = (np.where(usable, a, 0.0) / np.where(usable, ma, 1.0)) @ weight
    s_b = (np.where(usable, b, 0.0) / np.where(usable, ma, 1.0)) @ weight
    s_a = np.where(np.isfinite(a[:, usable]).all(axis=1), s_a, np.nan)
    s_b = np.where(np.isfinite(b[:, usable]).all(axis=1), s_b, np.nan)
    pulls = np.where(usable, np.abs(d_bin) / np.where(usable, e_bin, 1.0), -np.inf)
    worst = int(np.argmax(pulls))
    bins = {"x": x, "relative_difference": d_bin, "error": e_bin, "weight": weight,
            "largest_deviation": {"x": float(x[worst]), "relative_difference": float(d_bin[worst]),
                                  "in_errors": float(pulls[worst])},
            "largest_relative_difference": float(np.nanmax(np.abs(d_bin[usable])))}
    am, ae, an = mean_and_error(s_a)
    bm, be, bn = mean_and_error(s_b)
    # D = mean S_B - mean S_A: the scalar form with a = 1 reproduces it to first order;
    # use the exact difference for the value and the scalar errors
    out = agreement(quantity, 1.0, ae, an, 1.0 + (bm - am), be, bn, tolerance, confidence, bins)
    out.a, out.b = am, bm
    return out


def resolution_sentence(results: list[Agreement]) -> str:
    """One line over several quantities: how many are within, outside, unresolved."""
    counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS}
    return ", ".join(f"{counts[v]} {v}" for v in VERDICTS)


def exit_status(results: list[Agreement]) -> int:
    """0 when every quantity is within; 1 when any is outside; 4 when none is outside but
    some are unresolved (the command line's documented statuses)."""
    if any(r.verdict == "outside" for r in results):
        return 1
    if any(r.verdict == "unresolved" for r in results):
        return 4
    return 0
