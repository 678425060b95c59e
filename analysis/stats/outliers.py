"""Are the seeds of one engine one population?  A median/MAD outlier rule on per-seed scalars.

A seed is an outlier in a scalar when |x - median| > k(n) * MAD (MAD scaled to the standard
deviation of a Gaussian, with a floor), k(n) the Gaussian quantile that makes the rule flag
any of n seeds with probability :data:`FALSE_ALARM` (computed by a seeded simulation,
:func:`threshold`).  docs/validation.md ("One state") gives the rule's false alarms measured
on the demo's seeds.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import median_abs_deviation

#: Probability that the rule flags a seed among n Gaussian seeds, per scalar.
FALSE_ALARM = 0.01
#: Fewest seeds the rule is applied to: with 3 the MAD is one difference.
MIN_SEEDS = 4
#: Seeds beyond which the threshold is that of this many (it falls slowly with n).
_MAX_SIMULATED = 64


@functools.lru_cache(maxsize=None)
def threshold(n: int, false_alarm: float = FALSE_ALARM, draws: int = 100_000) -> float:
    """k(n): the (1 - false_alarm) quantile of max_i |x_i - median| / MAD over n Gaussian
    draws (MAD scaled to sigma), from ``draws`` seeded samples; n >= :data:`MIN_SEEDS`.
    About 16 for n = 4, 8 for 8, 5.6 for 16 at the default false alarm."""
    if n < MIN_SEEDS:
        raise ValueError(f"n: {n} seeds; the rule needs >= {MIN_SEEDS}")
    n = min(n, _MAX_SIMULATED)
    x = np.random.default_rng(20260).standard_normal((draws, n))
    z = np.abs(x - np.median(x, axis=1, keepdims=True)) / median_abs_deviation(x, axis=1, scale="normal")[:, None]
    return float(np.quantile(z.max(axis=1), 1.0 - false_alarm))


def robust_z(values, floor: float = 0.0) -> np.ndarray:
    """(x - median) / max(MAD scaled to sigma, floor) of each value; NaN stays NaN.

    Parameters
    ----------
    values : array_like, shape (n,)
    floor : float
        Least scale, in the units of ``values``: a scalar that is the same in most seeds (a TC
        fraction of 0) has MAD 0, and a small difference would be infinitely far out.
    """
    x = np.asarray(values, float)
    ok = np.isfinite(x)
    z = np.full(x.shape, np.nan)
    if ok.sum() == 0:
        return z
    med = float(np.median(x[ok]))
    scale = max(float(median_abs_deviation(x[ok], scale="normal")), floor)
    if scale == 0.0:
        z[ok] = np.where(x[ok] == med, 0.0, np.copysign(np.inf, x[ok] - med))
    else:
        z[ok] = (x[ok] - med) / scale
    return z


@dataclass
class OneState:
    """Outcome of :func:`one_population`: ``tested`` (enough seeds), ``outliers`` (indices of
    the seeds flagged in any scalar), ``flags`` {index: [scalar, ...]}, ``z`` {scalar: robust z
    per seed}, ``threshold`` k(n) and ``seeds`` n."""

    tested: bool
    seeds: int
    threshold: float
    outliers: list = field(default_factory=list)
    flags: dict = field(default_factory=dict)
    z: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"tested": self.tested, "seeds": self.seeds, "threshold": self.threshold,
                "outliers": list(self.outliers), "flags": {str(k): v for k, v in self.flags.items()},
                "robust_z": {q: [None if not math.isfinite(v) else float(v) for v in z] for q, z in self.z.items()}}


def one_population(scalars: dict, floors: dict | None = None, false_alarm: float = FALSE_ALARM) -> OneState:
    """The median/MAD rule on each per-seed scalar of one engine.

    Parameters
    ----------
    scalars : dict of array_like, each shape (n,)
        Per-seed values by name, in the seeds' order; a scalar NaN in every seed is skipped.
    floors : dict, optional
        Least scale of a scalar (:func:`robust_z`), by name.
    false_alarm : float
        Per scalar, the chance of flagging one of n Gaussian seeds.
    """
    floors = floors or {}
    n = len(next(iter(scalars.values()))) if scalars else 0
    if n < MIN_SEEDS:
        return OneState(False, n, math.nan)
    k = threshold(n, false_alarm)
    out = OneState(True, n, k)
    for name, values in scalars.items():
        if not np.isfinite(np.asarray(values, float)).any():
            continue
        z = robust_z(values, floors.get(name, 0.0))
        out.z[name] = z
        for i in np.flatnonzero(np.abs(np.nan_to_num(z, nan=0.0)) > k):
            out.flags.setdefault(int(i), []).append(name)
    out.outliers = sorted(out.flags)
    return out


# ----------------------------------------------------------------------------- the seeds of a validation
#: The scalars of one run that the rule tests: the log of the collision rate per disk, the
#: log of the side-wall pressure (a cluster against a side wall raises it) and the fraction
#: of TC collisions (the exact engine's; inelastic collapse makes them common).
ONE_STATE_SCALARS = ("log_collision_rate", "log_pressure_side_walls", "tc_fraction")
#: Least scales of those (:func:`robust_z`): 0.5% for the logs, one percentage point for the
#: TC fraction (0 in most seeds of a gas that does not collapse).
ONE_STATE_FLOORS = {"log_collision_rate": 0.005, "log_pressure_side_walls": 0.005, "tc_fraction": 0.01}


def seed_diagnostics(summary: dict) -> dict:
    """One run's diagnostics from its summary.json: ``collision_rate_per_disk`` (collisions per
    disk per unit time of the sampling window [1/time]), ``tc_fraction`` (TC collisions over
    collisions in the window; NaN where the engine has no TC model), ``steady_state``, the wall
    pressures, the wall time [s], and the scalars of :data:`ONE_STATE_SCALARS`."""
    def number(key):
        v = summary.get(key)
        return math.nan if v is None else float(v)

    n, window, coll = number("n_particles"), number("sampling_time"), number("collisions_sampled")
    tc = number("tc_collisions_sampled")
    rate = coll / (n * window) if n > 0 and window > 0 else math.nan
    p_side = number("pressure_side_walls")
    out = {"seed": summary.get("seed"), "collision_rate_per_disk": rate,
           "tc_fraction": tc / coll if coll > 0 and math.isfinite(tc) else math.nan,
           "steady_state": summary.get("steady_state"), "pressure_far_wall": number("pressure_far_wall"),
           "pressure_side_walls": p_side, "wall_time_s": number("wall_time_s")}
    out["log_collision_rate"] = math.log(rate) if rate > 0 else math.nan
    out["log_pressure_side_walls"] = math.log(p_side) if p_side > 0 else math.nan
    return out


def one_state(diagnostics: list[dict], false_alarm: float = FALSE_ALARM) -> OneState:
    """:func:`one_population` on :data:`ONE_STATE_SCALARS` of one engine's seeds (each a
    :func:`seed_diagnostics`)."""
    return one_population({q: [d[q] for d in diagnostics] for q in ONE_STATE_SCALARS}, ONE_STATE_FLOORS,
                          false_alarm)


def describe_outlier(engine: str, diagnostics: list[dict], index: int, flags: list[str]) -> str:
    """"exact seed 11 clustered (24% TC collisions, 53x the median collision rate, side-wall
    pressure 3.9x the median)": clustered when the seed collides more than the median seed, or
    its TC fraction is flagged; otherwise "an outlier in" the flagged scalars."""
    d = diagnostics[index]
    med = {q: float(np.nanmedian([x[q] for x in diagnostics])) for q in ("collision_rate_per_disk", "pressure_side_walls")}
    rate_ratio = d["collision_rate_per_disk"] / med["collision_rate_per_disk"]
    parts = [] if not math.isfinite(d["tc_fraction"]) else [f"{100 * d['tc_fraction']:.0f}% TC collisions"]
    parts += [f"{rate_ratio:.2g}x the median collision rate",
              f"side-wall pressure {d['pressure_side_walls'] / med['pressure_side_walls']:.2g}x the median"]
    clustered = "tc_fraction" in flags or ("log_collision_rate" in flags and rate_ratio > 1)
    what = "clustered" if clustered else "an outlier in " + ", ".join(f"`{f}`" for f in flags)
    return f"{engine} seed {d['seed']} {what} ({', '.join(parts)})"
