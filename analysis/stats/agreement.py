"""Agreement of two engines, quantity by quantity, against a tolerance: the project's one
definition of "agree", and the bin-by-bin significance of one pair of profiles.

:func:`compare_scalar_runs` and :func:`compare_profile_runs` give each quantity a relative
difference D = (q_B - q_A) / q_A with a confidence interval (errors from the scatter between
independent runs) and a verdict against a relative tolerance: ``within``, ``outside`` or
``unresolved`` (with the effort that would resolve it).  :func:`compare_quantity` gives the
deviations of two profiles in units of their combined block error (the trade-off's
``max_abs_z`` and ``chi2_dof``).  Arrays and numbers only; the statistics are derived in
docs/validation.md ("The statistics of agreement").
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

    ``factor`` multiplies the number of independent runs of each engine (or the sampling time
    of every run, for runs much longer than the correlation time); inf when the difference
    sits on the tolerance, where no effort decides.  ``runs_needed`` = factor x ``runs_now``
    (the fewer runs of the two engines).  ``runs_a``, ``runs_b``: the runs now;
    ``runs_b_alone``: engine B's runs that would resolve it with A's runs as they are (inf
    when A's error alone is too large; NaN when not computed).  ``sampling_time`` [time]:
    of one run now, when known.  The estimate keeps today's Student t quantile, which more
    runs make smaller: it errs on the side of more effort.
    """

    factor: float
    runs_now: int
    runs_needed: float
    runs_a: int = 0
    runs_b: int = 0
    runs_b_alone: float = math.nan
    sampling_time: float | None = None

    def sentence(self, labels: tuple[str, str] = ("A", "B")) -> str:
        """The effort in words, e.g. "needs about 3.1x the effort: 25 reference and 13 LAMMPS
        independent runs (now 8 and 4), or 12 LAMMPS runs with the 8 reference runs as they are,
        or runs 3.1x longer (sampling time 4650)"."""
        if not math.isfinite(self.factor):
            return "the difference sits on the tolerance: no finite effort resolves it"
        a, b = labels
        runs_a, runs_b = (self.runs_a, self.runs_b) if self.runs_a else (self.runs_now, self.runs_now)
        text = (f"needs about {self.factor:.1f}x the effort: {math.ceil(self.factor * runs_a)} {a} and "
                f"{math.ceil(self.factor * runs_b)} {b} independent runs (now {runs_a} and {runs_b})")
        if math.isfinite(self.runs_b_alone) and self.runs_b_alone > runs_b:
            text += f", or {math.ceil(self.runs_b_alone)} {b} runs with the {runs_a} {a} runs as they are"
        longer = f" (sampling time {self.factor * self.sampling_time:.4g})" if self.sampling_time else ""
        return text + f", or runs {self.factor:.1f}x longer{longer}"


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
    labels : tuple of str
        Names of engines A and B in the sentences.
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
    labels: tuple[str, str] = ("A", "B")

    def to_dict(self) -> dict:
        out = {"quantity": self.quantity, "relative_difference": self.relative_difference,
               "error": self.error, "dof": self.dof, "interval": list(self.interval),
               "confidence": self.confidence, "tolerance": self.tolerance, "verdict": self.verdict,
               "a": self.a, "a_err": self.a_err, "b": self.b, "b_err": self.b_err,
               "runs_a": self.runs_a, "runs_b": self.runs_b, "half_width": self.half_width,
               "sentence": self.sentence()}
        if self.effort is not None:
            out["effort"] = {"factor": self.effort.factor, "runs_needed": self.effort.runs_needed,
                             "runs_b_alone": self.effort.runs_b_alone, "sentence": self.effort.sentence(self.labels)}
        if self.bins is not None:
            out["bins"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.bins.items()}
        return out

    @property
    def half_width(self) -> float:
        """Half the width of the interval [dimensionless]."""
        return (self.interval[1] - self.interval[0]) / 2

    def sentence(self) -> str:
        """The verdict in words, e.g. "off by -4.0% (90% interval -5.1% .. -2.9%), beyond 2%"."""
        lo, hi = self.interval
        span = f"{100 * self.relative_difference:+.2f}% ({100 * self.confidence:.0f}% interval " \
               f"{100 * lo:+.2f}% .. {100 * hi:+.2f}%)"
        if self.verdict == "within":
            return f"within {100 * self.tolerance:g}%: {span}"
        if self.verdict == "outside":
            return f"off by {span}, beyond the tolerance of {100 * self.tolerance:g}%"
        return f"unresolved at {100 * self.tolerance:g}%: {span}; " + self.effort.sentence(self.labels)


def verdict(lo: float, hi: float, tolerance: float) -> str:
    """within / outside / unresolved of the interval [lo, hi] against [-tolerance, +tolerance]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "unresolved"
    if -tolerance < lo and hi < tolerance:
        return "within"
    if lo > tolerance or hi < -tolerance:
        return "outside"
    return "unresolved"


def effort_to_resolve(difference: float, half_width: float, tolerance: float, runs: int, *,
                      runs_a: int = 0, runs_b: int = 0, var_a: float = math.nan, var_b: float = math.nan,
                      sampling_time: float | None = None) -> Effort:
    """The runs per engine (or the factor on sampling time) after which the interval,
    shrinking as 1/sqrt(effort), no longer straddles the tolerance.

    With the two parts of the variance of D, ``var_a`` and ``var_b`` (falling as 1/runs of
    each engine), also engine B's runs that resolve it alone: the half-width is
    t sqrt(var_a + var_b runs_b / n_b), so n_b = runs_b var_b / ((margin / t)^2 - var_a).
    """
    margin = abs(tolerance - abs(difference))
    factor = (half_width / margin) ** 2 if margin > 0 else math.inf
    b_alone = math.nan
    if math.isfinite(var_a) and math.isfinite(var_b) and var_a + var_b > 0 and runs_b:
        room = (margin / half_width) ** 2 * (var_a + var_b) - var_a  # (margin / t)^2 - var_a
        b_alone = runs_b * var_b / room if room > 0 else math.inf
    return Effort(factor, runs, runs * factor, runs_a, runs_b, b_alone, sampling_time)


def mean_and_error(values) -> tuple[float, float, int]:
    """Mean of independent values, its standard error s / sqrt(n), and n (NaN error for n < 2)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = v.size
    if n == 0:
        return math.nan, math.nan, 0
    err = float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return float(v.mean()), err, n


def _variances(a: float, a_err: float, b: float, b_err: float) -> tuple[float, float]:
    """The two parts of the delta-method variance of D = (b - a)/a: from a's error, from b's."""
    return (b * a_err / a ** 2) ** 2, (b_err / a) ** 2


def relative_difference(a: float, a_err: float, n_a: int, b: float, b_err: float,
                        n_b: int, dof_b: float | None = None) -> tuple[float, float, float]:
    """D = (b - a)/a, its delta-method error and the Welch-Satterthwaite degrees of freedom.

    ``dof_b``: the degrees of freedom of b's error when it is not n_b - 1 (an error taken
    from engine A's scatter, :func:`compare_scalar_runs` with ``borrow_scatter``)."""
    d = (b - a) / a
    va, vb = _variances(a, a_err, b, b_err)
    se = math.sqrt(va + vb)
    nu_b = (n_b - 1) if dof_b is None else dof_b
    denom = (va ** 2 / (n_a - 1) if n_a > 1 else math.inf) + (vb ** 2 / nu_b if nu_b > 0 else math.inf)
    dof = (va + vb) ** 2 / denom if denom > 0 else math.inf
    return d, se, dof


def agreement(quantity: str, a: float, a_err: float, n_a: int, b: float, b_err: float, n_b: int,
              tolerance: float, confidence: float = CONFIDENCE, bins: dict | None = None,
              dof_b: float | None = None, sampling_time: float | None = None) -> Agreement:
    """The :class:`Agreement` of two estimates (value, standard error, number of runs).

    ``dof_b``: as :func:`relative_difference`; ``sampling_time`` [time] of one run, for the
    effort sentence of an unresolved verdict."""
    if not tolerance > 0:
        raise ValueError(f"tolerance of {quantity}: must be > 0, got {tolerance!r}")
    d, se, dof = relative_difference(a, a_err, n_a, b, b_err, n_b, dof_b)
    if math.isfinite(se) and math.isfinite(dof) and dof > 0:
        half = float(stats.t.isf((1 - confidence) / 2, dof)) * se
    elif math.isfinite(se):
        half = float(stats.norm.isf((1 - confidence) / 2)) * se
    else:
        half = math.inf
    lo, hi = d - half, d + half
    v = verdict(lo, hi, tolerance)
    va, vb = _variances(a, a_err, b, b_err)
    effort = (effort_to_resolve(d, half, tolerance, min(n_a, n_b), runs_a=n_a, runs_b=n_b, var_a=va, var_b=vb,
                                sampling_time=sampling_time) if v == "unresolved" else None)
    return Agreement(quantity, d, se, dof, (lo, hi), tolerance, v, a, a_err, b, b_err, n_a, n_b,
                     confidence, effort, bins)


def compare_scalar_runs(quantity: str, a_values, b_values, tolerance: float,
                        confidence: float = CONFIDENCE, borrow_scatter: bool = False,
                        sampling_time: float | None = None) -> Agreement:
    """Agreement of a scalar measured in independent runs of each engine (errors from the
    scatter between runs).

    ``borrow_scatter``: engine B's scatter between runs is taken to be A's (same scene, same
    effort), its error s_A / sqrt(n_B) on n_A - 1 degrees of freedom: the one way to give a
    single run of B an error.  ``sampling_time`` [time]: of one run, for the effort sentence."""
    a, a_err, n_a = mean_and_error(a_values)
    b, b_err, n_b = mean_and_error(b_values)
    dof_b = None
    if borrow_scatter and n_a > 1 and n_b:
        b_err, dof_b = a_err * math.sqrt(n_a / n_b), n_a - 1
    return agreement(quantity, a, a_err, n_a, b, b_err, n_b, tolerance, confidence, dof_b=dof_b,
                     sampling_time=sampling_time)


def compare_profile_runs(quantity: str, x, a_profiles, b_profiles, tolerance: float,
                         mask=None, confidence: float = CONFIDENCE, borrow_scatter: bool = False,
                         sampling_time: float | None = None, tilt: bool = False) -> Agreement:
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
    borrow_scatter : bool
        Take engine B's scatter between runs to be A's (as :func:`compare_scalar_runs`), so
        that B may be a single run.
    sampling_time : float [time], optional
        Of one run, for the effort sentence.
    tilt : bool
        Compare the shape instead of the level: each run's statistic is the weighted
        least-squares slope of its relative profile q_ij / qbar_A,i against x, times the span
        of the compared bins, so D is how much more the relative difference grows from the
        first compared bin to the last (zero for a profile that differs by a constant
        factor).  A profile whose level is fixed (the density, normalised to N) shows a
        difference in its tilt, not in its level.

    Returns
    -------
    Agreement
        ``relative_difference`` is sum_i w_i D_i (docs/validation.md, "The statistics of agreement"); ``bins`` holds the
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
        sb = (sa * np.sqrt(na_bin) if borrow_scatter else np.nanstd(b, axis=0, ddof=1)) / np.sqrt(nb_bin)
    ok = (na_bin >= 2) & (nb_bin >= (1 if borrow_scatter else 2)) & np.isfinite(ma) & np.isfinite(mb) & (ma != 0)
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
    coef = weight
    if tilt:  # the weighted slope against x, times the span: sum_i coef_i = 0
        dx = np.where(usable, x - weight @ np.where(usable, x, 0.0), 0.0)
        coef = weight * dx / (weight @ dx ** 2) * (x[usable].max() - x[usable].min())
    # per-run weighted means (or slopes) normalised by the reference mean profile; a run
    # missing a used bin is left out of this quantity
    s_a = (np.where(usable, a, 0.0) / np.where(usable, ma, 1.0)) @ coef
    s_b = (np.where(usable, b, 0.0) / np.where(usable, ma, 1.0)) @ coef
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
    dof_b = None
    if borrow_scatter and an > 1 and bn:
        be, dof_b = ae * math.sqrt(an / bn), an - 1
    # D = mean S_B - mean S_A: the scalar form with a = 1 reproduces it to first order;
    # use the exact difference for the value and the scalar errors
    out = agreement(quantity, 1.0, ae, an, 1.0 + (bm - am), be, bn, tolerance, confidence, bins, dof_b,
                    sampling_time)
    out.a, out.b = am, bm
    return out


def error_coverage(values, errors) -> dict:
    """Do per-run error bars cover the scatter between independent runs?

    Parameters
    ----------
    values, errors : array_like, shape (n,)
        One value per run and the error that run claims for it (blocks, blocking).

    Returns
    -------
    dict
        ``ratio``: the standard deviation of the values over the rms claimed error (1 when the
        claims are honest; its own relative uncertainty is about 1 / sqrt(2 (n - 1)));
        ``chi2``, ``dof``: sum_j ((v_j - mean) / e_j)^2 on n - 1 degrees of freedom;
        ``p_low``, ``p_high``: the chi-square tail probabilities below and above it;
        ``runs``.  NaN entries where fewer than two runs have both.
    """
    v, e = np.asarray(values, dtype=float), np.asarray(errors, dtype=float)
    ok = np.isfinite(v) & np.isfinite(e) & (e > 0)
    v, e = v[ok], e[ok]
    n = int(v.size)
    if n < 2:
        nan = math.nan
        return {"ratio": nan, "chi2": nan, "dof": max(n - 1, 0), "p_low": nan, "p_high": nan, "runs": n}
    chi2 = float((((v - v.mean()) / e) ** 2).sum())
    return {"ratio": float(v.std(ddof=1) / math.sqrt(np.mean(e ** 2))), "chi2": chi2, "dof": n - 1,
            "p_low": float(stats.chi2.cdf(chi2, n - 1)), "p_high": float(stats.chi2.sf(chi2, n - 1)), "runs": n}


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


# ----------------------------------------------------------------------------- significance of one pair
@dataclass
class QuantityComparison:
    """One quantity of two profiles, bin by bin (:func:`compare_quantity`)."""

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


def compare_quantity(a: dict, b: dict, quantity: str, n_blocks_a: int, n_blocks_b: int,
                     alpha: float = 1e-3) -> QuantityComparison:
    """One column of two profile tables in units of the combined block error: z_i per bin (Welch t
    mapped to a normal deviate), chi2 = sum z_i^2 and Bonferroni's bound on max |z_i|
    (docs/validation.md, "The significance of one pair of profiles")."""
    qa, sa = np.asarray(a[quantity], float), np.asarray(a[f"{quantity}_err"], float)
    qb, sb = np.asarray(b[quantity], float), np.asarray(b[f"{quantity}_err"], float)
    if qa.shape != qb.shape:
        raise ValueError(f"{quantity}: profiles have {qa.size} and {qb.size} bins; compare equal bins")
    ok = np.isfinite(qa) & np.isfinite(qb) & np.isfinite(sa) & np.isfinite(sb) & ((sa > 0) | (sb > 0))
    if "reachable_fraction" in a:
        ok &= np.asarray(a["reachable_fraction"]) > 0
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
