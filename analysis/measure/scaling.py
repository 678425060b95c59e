"""Velocity scaling (the paper's Sec. III, Figs. 5-9) from profiles and velocity histograms.

The velocity scale g(x).  The paper (Fig. 9) measures g from the mean speed,
<(v_x^2 + v_y^2)^(1/2)> proportional to g(x).  Here

    g_speed(x) = sqrt(2/pi) <|v|>      (default, ``definition="speed"``),
    g_v2(x)    = sqrt(<v^2>/2) = sqrt(T)  (``definition="v2"``),

normalised so that both equal sqrt(T), the standard deviation of one velocity
component, for a Maxwellian at temperature T (mean speed of a 2D Maxwellian:
sqrt(pi T / 2)).  The scaling functions are phi(u) = g P(v_x = u g | x) and
psi(u) = g P(v_y = u g | x) (eqs. vxprob, vyprob).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2 as _chi2_distribution

from granlmp.analysis.measure.bins import fully_reachable

SPEED_TO_SCALE = math.sqrt(2.0 / math.pi)


def velocity_scale(mean_speed=None, mean_v2=None, mean_speed_err=None, mean_v2_err=None,
                   definition: str = "speed"):
    """g(x) [length/time] and its error from <|v|> (default) or <v^2> (see module docstring)."""
    if definition == "speed":
        g = SPEED_TO_SCALE * np.asarray(mean_speed, dtype=float)
        err = None if mean_speed_err is None else SPEED_TO_SCALE * np.asarray(mean_speed_err, dtype=float)
    elif definition == "v2":
        v2 = np.asarray(mean_v2, dtype=float)
        g = np.sqrt(v2 / 2.0)
        err = None if mean_v2_err is None else np.asarray(mean_v2_err, dtype=float) / (4.0 * g)
    else:
        raise ValueError(f"definition: must be 'speed' or 'v2', got {definition!r}")
    return g, err


def histogram_velocity_scale(hist: dict, definition: str = "speed"):
    """g per slab of a ``velocity_hist.npz`` (keys mean_speed or mean_vx2 + mean_vy2)."""
    if definition == "speed":
        return velocity_scale(mean_speed=hist["mean_speed"], mean_speed_err=hist.get("mean_speed_err"))
    v2 = np.asarray(hist["mean_vx2"], float) + np.asarray(hist["mean_vy2"], float)
    err = None
    if "mean_vx2_err" in hist and "mean_vy2_err" in hist:
        err = np.hypot(hist["mean_vx2_err"], hist["mean_vy2_err"])
    return velocity_scale(mean_v2=v2, mean_v2_err=err, definition="v2")


def scaled_distributions(hist: dict, component: str = "vx", definition: str = "speed"):
    """phi (component "vx") or psi ("vy") per slab: u = v/g, phi = g P, phi_err = g P_err.

    Returns
    -------
    u : ndarray (slabs, bins), centres of the velocity bins divided by g
    phi, phi_err : ndarray (slabs, bins)
    g : ndarray (slabs,)
    """
    edges = np.asarray(hist["v_edges"], float)
    centres = 0.5 * (edges[1:] + edges[:-1])
    g, _ = histogram_velocity_scale(hist, definition)
    p = np.asarray(hist[f"p_{component}"], float)
    perr = np.asarray(hist[f"p_{component}_err"], float)
    return centres[None, :] / g[:, None], p * g[:, None], perr * g[:, None], g


def collapse_measure(u_list, phi_list, err_list, grid=None, min_error_fraction: float = 0.0):
    """How well scaled curves collapse: chi2 per degree of freedom against their weighted mean.

    Each curve is interpolated linearly onto a common grid (default: the overlap of
    the curves' ranges, 101 points, where all curves are defined); at each grid
    point the inverse-variance weighted mean is formed; chi2 = sum over curves and
    points of ((phi_k - mean)/err_k)^2, dof = (curves - 1) x points.  Also the
    largest L1 distance between any curve and the mean, int |phi_k - mean| du.
    Points where an error is not positive are skipped.  ``min_error_fraction``
    adds a floor err >= fraction * phi (e.g. for systematic binning effects).

    Returns
    -------
    dict with chi2, dof, chi2_per_dof, max_l1, grid, mean
    """
    lo = max(np.min(u) for u in u_list)
    hi = min(np.max(u) for u in u_list)
    if grid is None:
        if not hi > lo:
            raise ValueError("collapse_measure: the curves share no range of u")
        grid = np.linspace(lo, hi, 101)
    vals = np.array([np.interp(grid, u, f) for u, f, in zip(u_list, phi_list)])
    errs = np.array([np.interp(grid, u, e) for u, e in zip(u_list, err_list)])
    errs = np.maximum(errs, min_error_fraction * np.abs(vals))
    ok = np.all(errs > 0, axis=0)
    w = 1.0 / np.where(errs > 0, errs, np.inf) ** 2
    mean = np.sum(w * vals, axis=0) / np.sum(w, axis=0)
    chi2 = float(np.sum((((vals - mean) ** 2) * w)[:, ok]))
    dof = int((len(u_list) - 1) * ok.sum())
    l1 = np.trapezoid(np.abs(vals - mean), grid, axis=1)
    return {"chi2": chi2, "dof": dof, "chi2_per_dof": chi2 / dof if dof else math.nan,
            "max_l1": float(np.max(l1)), "grid": grid, "mean": mean}


def skewness_from_moments(mean_v, mean_v2, mean_v3):
    """Skewness of P(v_x): (m3 - 3 m1 m2 + 2 m1^3) / (m2 - m1^2)^(3/2), from raw moments."""
    m1, m2, m3 = (np.asarray(a, dtype=float) for a in (mean_v, mean_v2, mean_v3))
    var = m2 - m1 ** 2
    return (m3 - 3 * m1 * m2 + 2 * m1 ** 3) / var ** 1.5


def skewness_from_histogram(v_edges, p):
    """Skewness of a binned density p (shape (..., bins)) on ``v_edges`` (bin centres as values)."""
    edges = np.asarray(v_edges, dtype=float)
    c = 0.5 * (edges[1:] + edges[:-1])
    w = np.asarray(p, dtype=float) * np.diff(edges)
    w = w / w.sum(axis=-1, keepdims=True)
    m1 = (w * c).sum(axis=-1)
    m2 = (w * c ** 2).sum(axis=-1)
    m3 = (w * c ** 3).sum(axis=-1)
    return skewness_from_moments(m1, m2, m3)


def linear_fit(x, y, err):
    """Weighted straight line y = a + b x: returns dict a, b, a_err, b_err, chi2, dof (errors unscaled)."""
    x, y, err = (np.asarray(v, dtype=float) for v in (x, y, err))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(err) & (err > 0)
    x, y, err = x[ok], y[ok], err[ok]
    if len(x) < 3:
        raise ValueError("linear_fit: needs at least 3 points with positive errors")
    w = 1.0 / err ** 2
    design = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(design.T @ (design * w[:, None]))
    a, b = cov @ (design.T @ (w * y))
    chi2 = float(np.sum(w * (y - a - b * x) ** 2))
    return {"a": float(a), "b": float(b), "a_err": float(math.sqrt(cov[0, 0])),
            "b_err": float(math.sqrt(cov[1, 1])), "chi2": chi2, "dof": len(x) - 2}


def mean_square_velocity_line(profile: dict, x_range=None):
    """Straight-line fit of <v^2>(x) = 2 T(x) (the paper's Fig. 9, eq. g2linear)."""
    x = np.asarray(profile["x"], float)
    v2 = 2.0 * np.asarray(profile["temperature"], float)
    err = 2.0 * np.asarray(profile["temperature_err"], float)
    mask = np.ones_like(x, dtype=bool)
    if "reachable_fraction" in profile:
        mask &= fully_reachable(profile["reachable_fraction"])
    if x_range is not None:
        mask &= (x >= x_range[0]) & (x <= x_range[1])
    return linear_fit(x[mask], v2[mask], err[mask])


def temperature_drop_over_mean_free_path(profile: dict, x0: float | None = None):
    """Relative temperature drop over one mean free path next to the heated wall.

    Delta = [T(x0) - T(x0 + l(x0))] / T(x0), T and l linearly interpolated in
    the profile, x0 the first bin fully reachable by centres (default).  The
    paper reports ~15% for N = 1500, r = 0.95, area fraction 0.01 (Sec. III).
    The error combines the bins' temperature errors (first order, independent bins).

    Returns
    -------
    dict with drop, drop_err, x0, mean_free_path
    """
    x = np.asarray(profile["x"], float)
    t = np.asarray(profile["temperature"], float)
    terr = np.asarray(profile["temperature_err"], float)
    mfp = np.asarray(profile["mean_free_path"], float)
    if x0 is None:
        x0 = float(x[np.argmax(fully_reachable(profile.get("reachable_fraction", np.ones_like(x))))])
    ok = np.isfinite(mfp) & np.isfinite(t)
    l0 = float(np.interp(x0, x[ok], mfp[ok]))
    t0 = float(np.interp(x0, x[ok], t[ok]))
    t1 = float(np.interp(x0 + l0, x[ok], t[ok]))
    e0 = float(np.interp(x0, x[ok], terr[ok]))
    e1 = float(np.interp(x0 + l0, x[ok], terr[ok]))
    drop = (t0 - t1) / t0
    drop_err = math.hypot(e1 / t0, t1 * e0 / t0 ** 2)
    return {"drop": drop, "drop_err": drop_err, "x0": x0, "mean_free_path": l0}


def load_histograms(path) -> dict:
    """``velocity_hist.npz`` as a dict of arrays."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def temperature_drop_against_start(profile: dict, starts) -> list[dict]:
    """:func:`temperature_drop_over_mean_free_path` at every start x0 in ``starts`` [length]:
    the drop depends on x0 because the mean free path and the gradient change near the wall."""
    return [temperature_drop_over_mean_free_path(profile, float(x0)) for x0 in starts]


def linear_range(profile: dict, x_max: float, starts, p_min: float = 0.01) -> dict:
    """Where <v^2> = 2T is a straight line (the paper's eq. g2linear): the smallest start x_min in
    ``starts`` (increasing) from which the weighted line over [x_min, x_max] has a chi2 whose
    probability is at least ``p_min``.

    Returns
    -------
    dict with x_min (nan if no start qualifies), the line there (:func:`linear_fit`'s keys) under
    ``line``, and ``scan``: (start, chi2, dof, probability) for every start tried, in order
    """
    scan, chosen = [], None
    for x0 in starts:
        try:
            line = mean_square_velocity_line(profile, x_range=(float(x0), float(x_max)))
        except ValueError:
            continue
        prob = float(_chi2_distribution.sf(line["chi2"], line["dof"]))
        scan.append((float(x0), line["chi2"], line["dof"], prob))
        if chosen is None and prob >= p_min:
            chosen = (float(x0), line)
    if chosen is None:
        return {"x_min": math.nan, "line": None, "scan": scan}
    return {"x_min": chosen[0], "line": chosen[1], "scan": scan}
