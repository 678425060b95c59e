"""Errors of a profile against an ensemble of seeds, with the noise separated out.

:func:`profile_errors` gives ``max_abs_z``, ``z_bound``, ``chi2_dof``, ``rel`` and the
noise-corrected ``sys``; also the cost of a target error (:func:`wall_time_for_error`,
:func:`runs_for_error`) and the Pareto front of cost against error (:func:`pareto_front`).
Profiles are dicts of arrays with ``x``, a quantity and its ``<quantity>_err``; the definitions
are in docs/validation.md ("Errors against a seed ensemble").
"""

from __future__ import annotations

import math

import numpy as np

from granlmp.analysis.stats.agreement import compare_quantity
from granlmp.analysis.stats.pareto import pareto_front  # noqa: F401  (its home is pareto, which needs no scipy)


def profile_errors(a: dict, b: dict, quantity: str, n_blocks_a: int, n_blocks_b: int) -> dict:
    """Errors of profile ``a`` against reference ``b`` for one quantity (docs/validation.md, "Errors against a seed ensemble").

    Parameters
    ----------
    a, b : dict of ndarray, shape (bins,)
        ``x``, ``quantity`` and ``<quantity>_err`` (the standard error of each bin).
    quantity : str
    n_blocks_a, n_blocks_b : int
        Blocks (or seeds) behind each error: the Welch degrees of freedom.

    Returns
    -------
    dict
        ``max_abs_z``, ``z_bound``, ``chi2_dof``, ``rel`` (mean |rel. diff.|), ``sys``
        (noise-corrected rms relative difference), ``noise_rel`` (rms of the combined relative
        standard error) and ``bins`` (the bins compared).
    """
    c = compare_quantity(a, b, quantity, n_blocks_a, n_blocks_b)
    qa, sa = np.asarray(a[quantity], float), np.asarray(a[f"{quantity}_err"], float)
    qb, sb = np.asarray(b[quantity], float), np.asarray(b[f"{quantity}_err"], float)
    ok = np.isfinite(c.deviation) & (qb != 0)
    if not ok.any():
        return {"max_abs_z": math.nan, "z_bound": math.nan, "chi2_dof": math.nan, "rel": math.nan,
                "sys": math.nan, "noise_rel": math.nan, "bins": 0}
    excess = ((qa - qb) ** 2 - sa ** 2 - sb ** 2)[ok] / qb[ok] ** 2
    noise = (sa ** 2 + sb ** 2)[ok] / qb[ok] ** 2
    return {"max_abs_z": c.max_abs_deviation, "z_bound": c.threshold,
            "chi2_dof": c.chi2 / c.dof if c.dof else math.nan,
            "rel": c.mean_abs_relative_difference,
            "sys": float(math.sqrt(max(0.0, excess.mean()))),
            "noise_rel": float(math.sqrt(noise.mean())), "bins": int(ok.sum())}


def wall_time_for_error(wall_time: float, equilibration_time: float, sampling_time: float,
                        relative_error: float, target: float) -> float:
    """Wall time [s] for a mean relative error bar ``target``, from one measured at this effort.

    Error bars scale as 1/sqrt(sampling time) (blocks longer than the correlation time),
    so the sampling time needed is T_s (relative_error / target)^2; the wall time scales
    with the simulated time, equilibration included once:
    wall (t_eq + T_needed) / (t_eq + T_s).

    Parameters
    ----------
    wall_time : float [s]
        Of the measured run.
    equilibration_time, sampling_time : float [time]
        Of the measured run.
    relative_error, target : float
        The measured relative error bar and the one wanted.
    """
    needed = sampling_time * (relative_error / target) ** 2
    return float(wall_time * (equilibration_time + needed) / (equilibration_time + sampling_time))


def runs_for_error(relative_error: float, target: float) -> int:
    """Independent runs whose mean has relative error bar ``target``: ceil((err / target)^2)."""
    return max(1, int(math.ceil((relative_error / target) ** 2 - 1e-9))) if math.isfinite(relative_error) else 0


class Ensemble:
    """K runs of one scene that differ only in the seed.

    The reference profile of a quantity is their mean; the standard deviation over the K
    runs (ddof = 1) is the noise sigma_i of *one* run at this effort, bin by bin.  It is
    used instead of the block errors because in a dense, cold gas the blocks can be
    shorter than the correlation time (see :meth:`block_error_check`); it is assumed to
    hold for a run of another engine on the same scene too (same physics, same effort).

    Parameters
    ----------
    profiles : list of dict of ndarray, shape (bins,)
        One per seed, at least 3: ``x`` and the quantities (with ``<quantity>_err`` for
        :meth:`block_error_check`).
    """

    def __init__(self, profiles: list[dict]):
        if len(profiles) < 3:
            raise ValueError("an ensemble needs at least 3 seeds (2 to compare leave-one-out)")
        self.profiles = profiles
        self.k = len(profiles)

    def _stack(self, quantity: str, leave_out: int | None = None) -> np.ndarray:
        return np.array([p[quantity] for i, p in enumerate(self.profiles) if i != leave_out], float)

    def sigma(self, quantity: str) -> np.ndarray:
        """The standard deviation over the seeds, shape (bins,): the noise of one run."""
        return self._stack(quantity).std(axis=0, ddof=1)

    def mean_relative_sigma(self, quantity: str) -> float:
        """Mean over bins of sigma_i / |mean_i|: the relative error bar of one run."""
        m, sg = self._stack(quantity).mean(axis=0), self.sigma(quantity)
        ok = np.isfinite(m) & np.isfinite(sg) & (m != 0)
        return float(np.mean(sg[ok] / np.abs(m[ok]))) if ok.any() else math.nan

    def errors(self, profiles: dict, quantity: str, leave_out: int | None = None, n_runs: int = 1) -> dict:
        """:func:`profile_errors` of a profile against the ensemble mean (without run ``leave_out``).

        The profile is one run (``n_runs = 1``) or the mean of ``n_runs`` runs: its error is
        sigma_i / sqrt(n_runs), the ensemble mean's sigma_i / sqrt(K'), K' the seeds in the
        mean; degrees of freedom K - 1 for both (Welch).
        """
        stack = self._stack(quantity, leave_out)
        sg = self.sigma(quantity)
        x = np.asarray(self.profiles[0]["x"], float)
        a = {"x": x, quantity: np.asarray(profiles[quantity], float), f"{quantity}_err": sg / math.sqrt(n_runs)}
        b = {"x": x, quantity: stack.mean(axis=0), f"{quantity}_err": sg / math.sqrt(len(stack))}
        return profile_errors(a, b, quantity, self.k, self.k)

    def block_error_check(self, quantity: str, n_blocks: int) -> dict:
        """Seed scatter against block errors: rms over bins of sigma_i / mean block error_i.

        About 1 when blocks are longer than the correlation time; above 1 when block errors
        underestimate the noise.
        """
        errs = np.array([p[f"{quantity}_err"] for p in self.profiles], float).mean(axis=0)
        sg = self.sigma(quantity)
        ok = np.isfinite(errs) & np.isfinite(sg) & (errs > 0)
        ratio = sg[ok] / errs[ok]
        return {"rms_ratio": float(np.sqrt(np.mean(ratio ** 2))) if ok.any() else math.nan,
                "seeds": self.k, "bins": int(ok.sum())}
