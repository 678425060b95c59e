"""Standard errors of time averages of correlated samples, by blocking, in bounded memory.

:class:`Blocking` applies the Flyvbjerg-Petersen blocking transformation as samples arrive
(memory log2 of their number), picks the level by Jonsson's M-test and reads the error two
levels further, marking it unconverged when the series is too short; :func:`combine` joins
independent series.  The method and its measured accuracy: docs/validation.md ("Errors of
correlated series by blocking").
"""

from __future__ import annotations

import math

import numpy as np

from granlmp.analysis.stats.block_sums import NotComputedError
from granlmp.analysis.measure.state import StateError, read_fields, read_state, state_array

#: the M-test's level of significance (Jonsson 2018)
ALPHA = 0.01
#: levels past the M-test's that the error is read at (docs/validation.md, "Errors of correlated series by blocking")
EXTRA_LEVELS = 2
#: fewest blocks an error is read from
MIN_BLOCKS = 8
#: scipy.stats.chi2.ppf(1 - ALPHA, df) for df = 1 .. 64 (a series of at most 2^64 samples has
#: no more levels), written out so that a run need not import scipy.stats (tests check them)
CHI2_QUANTILES = (
    6.6348966010212145, 9.21034037197618, 11.344866730144373, 13.276704135987622,
    15.08627246938899, 16.811893829770927, 18.475306906582357, 20.090235029663233,
    21.665994333461924, 23.209251158954356, 24.724970311318277, 26.216967305535853,
    27.68824961045705, 29.141237740672796, 30.57791416689249, 31.999926908815176,
    33.40866360500461, 34.805305734705065, 36.19086912927004, 37.56623478662507, 38.93217268351607,
    40.289360437593864, 41.638398118858476, 42.97982013935165, 44.31410489621915,
    45.64168266628317, 46.962942124751436, 48.27823577031548, 49.58788447289881, 50.89218131151707,
    52.19139483319193, 53.48577183623535, 54.77553976011035, 56.06090874778906, 57.3420734338592,
    58.61921450168706, 59.89250004508689, 61.1620867636897, 62.4281210161849, 63.690739751564465,
    64.9500713352112, 66.20623628399322, 67.45934792232582, 68.7095129693454, 69.95683206583814,
    71.20140024831149, 72.44330737654823, 73.68263852010573, 74.91947430847816, 76.1538912490127,
    77.38596201613736, 78.6157557150025, 79.84333812225145, 81.0687719062971, 82.29211682919967,
    83.51342993198946, 84.73276570506393, 85.95017624510335, 87.16571139978757, 88.37941890144937,
    89.59134449068712, 90.80153203083871, 92.01002361413214, 93.21685966023843,
)


def chi2_quantile(df: int) -> float:
    """The chi-square quantile at 1 - ALPHA for ``df`` degrees of freedom."""
    if ALPHA == 0.01 and 1 <= df <= len(CHI2_QUANTILES):
        return CHI2_QUANTILES[df - 1]
    from scipy import stats  # heavy to import: only for another ALPHA
    return float(stats.chi2.ppf(1.0 - ALPHA, df))


class Blocking:
    """Online blocking analysis of a series of vectors of ``m`` quantities.

    Errors are of linear combinations c . x of the quantities' means, each judged by
    the M-test on its own series: a ratio of two quantities that wander together
    (a pressure over rho T) decorrelates much faster than either.

    Parameters
    ----------
    m : int
        Quantities per sample.
    """

    STATE_VERSION = 1
    LEVEL_SUMS = ("s1", "s2", "lag")

    def __init__(self, m: int = 1):
        self.m = int(m)
        self.levels: list[dict] = []

    def _level(self, k: int) -> dict:
        while len(self.levels) <= k:
            m = self.m
            self.levels.append({"n": 0, "s1": np.zeros(m), "s2": np.zeros((m, m)), "lag": np.zeros((m, m)),
                                "first": None, "last": None})
        return self.levels[k]

    def update(self, values) -> None:
        """One sample (a vector of ``m`` values)."""
        x = np.array(values, dtype=float).reshape(self.m)  # a copy: levels keep it
        k = 0
        while True:
            lv = self._level(k)
            previous = lv["last"]
            lv["n"] += 1
            lv["s1"] += x
            lv["s2"] += np.outer(x, x)
            if previous is None:
                lv["first"] = x
            else:
                lv["lag"] += np.outer(previous, x)
            lv["last"] = x
            if lv["n"] % 2:  # the first of a pair waits (it is the level's last value) for the second
                return
            x = 0.5 * (previous + x)
            k += 1

    def update_many(self, values) -> None:
        """Samples in order, shape (k, m): the same state, bit for bit, as k calls of :meth:`update`.

        Each level takes its new values at once: the sums run over them in order (np.cumsum
        adds one after the other, as the calls do), and the completed pairs go up a level.
        """
        x = np.array(values, dtype=float).reshape(-1, self.m)
        k = 0
        while len(x):
            lv = self._level(k)
            waiting = lv["last"] if lv["n"] % 2 else None  # the first of a pair, waiting for its second
            earlier = x[:-1] if lv["last"] is None else np.concatenate([lv["last"][None, :], x[:-1]])
            later = x[1:] if lv["last"] is None else x
            for key, terms in (("s1", x), ("s2", x[:, :, None] * x[:, None, :]),
                               ("lag", earlier[:, :, None] * later[:, None, :])):
                lv[key] = np.cumsum(np.concatenate([lv[key][None], terms]), axis=0)[-1]
            if lv["first"] is None:
                lv["first"] = x[0].copy()
            lv["last"] = x[-1].copy()
            lv["n"] += len(x)
            seq = x if waiting is None else np.concatenate([waiting[None, :], x])
            pairs = len(seq) // 2
            x = 0.5 * (seq[0:2 * pairs:2] + seq[1:2 * pairs:2])
            k += 1

    @property
    def n(self) -> int:
        return self.levels[0]["n"] if self.levels else 0

    def merge(self, other: "Blocking") -> "Blocking":
        """Adopt the samples of ``other`` when this series has none; two series with samples
        cannot be joined (keep them apart and :func:`combine` them)."""
        if other.m != self.m:
            raise ValueError(f"cannot merge series of {other.m} and {self.m} quantities")
        if other.n and self.n:
            raise ValueError("cannot join two series from their sums: combine() them instead")
        if other.n:
            self.levels = Blocking.from_state(other.state()).levels
        return self

    def results(self) -> dict:
        """``n`` samples, ``mean``, ``error`` (standard error of the mean) and ``converged``,
        each of shape (m,) but n; reading before any sample raises NotComputedError."""
        if not self.n:
            raise NotComputedError("no samples were added to the series")
        errors = [self.error(i) for i in range(self.m)]
        return {"n": self.n, "mean": self.mean(), "error": np.array([e for e, _ in errors]),
                "converged": np.array([ok for _, ok in errors])}

    def state(self) -> dict:
        """Plain-data state: ``m`` and ``levels``, a list of dicts of ``n`` (int), ``s1``
        (shape (m,)), ``s2`` and ``lag`` (shape (m, m)), ``first`` and ``last`` (shape (m,)
        or None)."""
        levels = [{"n": lv["n"], **{k: lv[k].copy() for k in self.LEVEL_SUMS},
                   "first": None if lv["first"] is None else lv["first"].copy(),
                   "last": None if lv["last"] is None else lv["last"].copy()} for lv in self.levels]
        return {"version": self.STATE_VERSION, "m": self.m, "levels": levels}

    @classmethod
    def from_state(cls, state: dict) -> "Blocking":
        kind = cls.__name__
        read_state(state, kind, cls.STATE_VERSION, {"m": int, "levels": list})
        self = cls(state["m"])
        m = self.m
        shapes = {"s1": (m,), "s2": (m, m), "lag": (m, m), "first": (m,), "last": (m,)}
        for k, lv in enumerate(state["levels"]):
            where = f"{kind} level {k}"
            read_fields(lv, where, {"n": int, "s1": np.ndarray, "s2": np.ndarray, "lag": np.ndarray,
                                    "first": (np.ndarray, type(None)), "last": (np.ndarray, type(None))})
            if (lv["first"] is None) != (lv["n"] == 0) or (lv["last"] is None) != (lv["n"] == 0):
                raise StateError(f"{where} state: keys 'first' and 'last' must be null exactly when 'n' is 0")
            self.levels.append({"n": lv["n"], **{name: (None if lv[name] is None else
                                                       state_array(lv, where, name, float, shape))
                                                for name, shape in shapes.items()}})
        return self

    def mean(self) -> np.ndarray:
        if not self.n:
            return np.full(self.m, np.nan)
        return self.levels[0]["s1"] / self.n

    def _moments(self, k: int, c: np.ndarray) -> tuple[int, float, float]:
        """Level k, combination c: blocks, variance (1/n) and lag-1 autocovariance (1/n)."""
        lv = self.levels[k]
        n = lv["n"]
        # only the quantities in the combination: another one may be NaN (not measured)
        nz = np.flatnonzero(c)
        c, sub = c[nz], np.ix_(nz, nz)
        s1, first, last = lv["s1"][nz], lv["first"][nz], lv["last"][nz]
        mu = s1 / n
        cov = lv["s2"][sub] / n - np.outer(mu, mu)
        # sum_{i<n} (x_i - mu)(x_{i+1} - mu)^T from the sums: the lag products, less the
        # sums without the last (first) value times mu, plus (n - 1) mu mu^T
        lag = (lv["lag"][sub] - np.outer(s1 - last, mu) - np.outer(mu, s1 - first)
               + (n - 1) * np.outer(mu, mu)) / n
        return n, float(c @ cov @ c), float(c @ lag @ c)

    def level(self, c) -> int:
        """The first level at which blocks of c . x are uncorrelated (M-test); -1 if none is."""
        c = np.asarray(c, dtype=float)
        usable = [k for k in range(len(self.levels)) if self.levels[k]["n"] >= 2]
        terms = []
        for k in usable:
            n, var, lag = self._moments(k, c)
            terms.append(n * (lag / var) ** 2 if var > 0 else 0.0)
        tail = np.cumsum(terms[::-1])[::-1]  # M_j
        for j, k in enumerate(usable):
            if tail[j] < chi2_quantile(len(usable) - j):
                return k
        return -1

    def variance_of_mean(self, c) -> tuple[float, int, bool]:
        """(variance of c . mean, level read, converged); NaN with fewer than MIN_BLOCKS blocks.

        Read EXTRA_LEVELS past the M-test's level; when that level has fewer than
        MIN_BLOCKS blocks the deepest level that has them is read and the variance is
        marked unconverged (a lower bound)."""
        c = np.asarray(c, dtype=float)
        deepest = max((k for k, lv in enumerate(self.levels) if lv["n"] >= MIN_BLOCKS), default=-1)
        if deepest < 0:
            return math.nan, -1, False
        j = self.level(c)
        k, converged = (j + EXTRA_LEVELS, True) if 0 <= j and j + EXTRA_LEVELS <= deepest else (deepest, False)
        n, var, _ = self._moments(k, c)
        return var / (n - 1), k, converged  # the unbiased variance of n block means, over n

    def error(self, i: int = 0) -> tuple[float, bool]:
        """(standard error of the mean of quantity i, converged)."""
        var, _, ok = self.variance_of_mean(np.eye(self.m)[i])
        return math.sqrt(var) if var >= 0 else math.nan, ok


def combine(series: list[Blocking], c=None, ratio: tuple[int, int] | None = None) -> tuple[float, float, bool]:
    """Estimate, standard error and convergence over independent series (runs), weighted by length.

    Either a linear combination ``c`` of the means, or ``ratio = (i, j)``: mean_i / mean_j
    with the delta-method error, whose series is x_i - R x_j (the covariance included).
    """
    series = [s for s in series if s.n]
    if not series:
        return math.nan, math.nan, False
    m = series[0].m
    total = sum(s.n for s in series)
    mean = sum(s.n * s.mean() for s in series) / total
    if ratio is not None:
        i, j = ratio
        if mean[j] == 0:
            return math.nan, math.nan, False
        value = mean[i] / mean[j]
        c = (np.eye(m)[i] - value * np.eye(m)[j]) / mean[j]
    else:
        c = np.asarray(c, dtype=float)
        value = float(c @ mean)
    parts = [s.variance_of_mean(c) for s in series]
    var = sum((s.n / total) ** 2 * v for s, (v, _, _) in zip(series, parts))
    err = math.sqrt(var) if var >= 0 else math.nan
    return float(value), float(err), all(ok for _, _, ok in parts)
