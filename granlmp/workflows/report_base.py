"""What every section of the reproduction report shares: the :class:`ReproductionReport` being
written, the readers of ``OUT/runs/KEY``, the rule that says which bins are fluid
(:func:`fluid_mask`: fully reachable, below the freezing density and before the freezing
front; docs/hydro.md, "The fluid bins of the reproduction's fits"), and a cache of slow
theory results.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.plots import pyplot, save_figure
from granlmp.analysis.theory.constants import DENSE_PREFACTOR_PAPER, FREEZING_DENSITY_RATIO
from granlmp.rundir import RunDir, write_json

#: [d] the layering next to the heated wall: a contact layer at x = d/2 (rho/rho_c ~ 1), a depleted
#: bin behind it, and oscillations of period ~d that decay within ~3 d (the equation-of-state
#: section keeps the disks 3 d from every wall for the same reason)
HEATED_WALL_LAYER = 3.0


class ReproductionReport:
    """Collects markdown lines, figures and results.  ``quick``: a ``--quick`` reproduction, whose
    sections leave out the slowest theory (solves with Luding's contact value or EOS, minutes each)."""

    def __init__(self, out: Path, quick: bool = False):
        self.out = out
        self.quick = quick
        self.lines: list[str] = []
        self.results: dict = {}
        self.plt = pyplot()

    def add(self, *lines):
        self.lines.extend(lines)

    def figure(self, fig, name: str, caption: str):
        if fig.get_layout_engine() is None:  # a figure made in the style has constrained layout already
            fig.tight_layout()
        save_figure(fig, self.out / name)
        self.add(f"![{caption}]({name})", "", f"*{caption}*", "")


def read_profiles(out: Path, key: str) -> dict:
    """The profiles.csv columns of run ``key``."""
    return RunDir(out / "runs" / key).read_profiles()


def read_scene(out: Path, key: str):
    """The scene of run ``key``."""
    return RunDir(out / "runs" / key).read_scene()


def xi_paper(restitution: float) -> float:
    """The paper's dense decay length 1.06 d (1 - r^2)^(-1/2) [length]."""
    return DENSE_PREFACTOR_PAPER / math.sqrt(1.0 - restitution ** 2)


def freezing_front(profile: dict, layer: float = HEATED_WALL_LAYER) -> float:
    """x [length] of the first bin at least ``layer`` from the heated wall whose rho/rho_c reaches
    the freezing density; inf if none does."""
    x = np.asarray(profile["x"], dtype=float)
    rho = np.asarray(profile["density_ratio"], dtype=float)
    hit = (x >= layer) & (rho >= FREEZING_DENSITY_RATIO)
    return float(x[np.argmax(hit)]) if hit.any() else math.inf


def fluid_mask(profile: dict, *, cut: float = FREEZING_DENSITY_RATIO, contiguous: bool = True,
               layer: float = 0.0) -> np.ndarray:
    """The bins a fluid fit uses (docs/hydro.md, "The fluid bins of the reproduction's fits"), bool (M,).

    Parameters
    ----------
    profile : profile columns (x, density_ratio, reachable_fraction)
    cut : float, bins at or above this rho/rho_c are left out (default the freezing density)
    contiguous : bool, also leave out every bin beyond the freezing front (default)
    layer : float [length], also leave out the bins nearer the heated wall than this
    """
    x = np.asarray(profile["x"], dtype=float)
    rho = np.asarray(profile["density_ratio"], dtype=float)
    ok = fully_reachable(profile.get("reachable_fraction", np.ones_like(x))) & np.isfinite(rho) & (rho < cut) & (x >= layer)
    if contiguous:
        ok &= x < freezing_front(profile)
    return ok


def is_cached(out: Path, name: str, params: dict) -> bool:
    """Whether :func:`cached` holds ``name`` with ``params``."""
    path = out / "runs" / "theory_cache.json"
    return path.exists() and (name + " " + json.dumps(params, sort_keys=True)) in json.loads(path.read_text())


def cached(out: Path, name: str, params: dict, compute):
    """``compute()`` (a JSON-able result), stored in ``OUT/runs/theory_cache.json`` under
    ``name`` and ``params``: slow solves (Luding's contact value, the EOS fits) are done once
    per output directory; a change of any parameter computes again."""
    path = out / "runs" / "theory_cache.json"
    store = json.loads(path.read_text()) if path.exists() else {}
    key = name + " " + json.dumps(params, sort_keys=True)
    if key not in store:
        store[key] = compute()
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, store)
    return store[key]
