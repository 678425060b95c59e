"""What every section of the reproduction report shares: the :class:`Report` being written, the
readers of ``OUT/runs/KEY``, the rule that says which bins are fluid, and a cache of slow
theory results.

The fluid bins (:func:`fluid_mask`), used by every fit of a density or temperature profile:

* bins reachable by disk centres in full (no bin within d/2 of a wall);
* below the hard-disk freezing density (rho/rho_c < FREEZING_DENSITY_RATIO, area fraction 0.700):
  there the disks order, the block errors of a frozen structure understate its scatter, and no
  fluid closure applies;
* and nearer the heated wall than the freezing front, the first bin at least
  :data:`HEATED_WALL_LAYER` from the heated wall that reaches the freezing density: in a crystal
  the 0.5 d bins cut the lattice rows, so single bins dip below the freezing density between
  rows; the crystal is one region, not a set of bins.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from granlmp.analysis.theory.constants import DENSE_PREFACTOR_PAPER, FREEZING_DENSITY_RATIO
from granlmp.rundir import RunDir, write_json

#: [d] the layering next to the heated wall: a contact layer at x = d/2 (rho/rho_c ~ 1), a depleted
#: bin behind it, and oscillations of period ~d that decay within ~3 d (the equation-of-state
#: section keeps the disks 3 d from every wall for the same reason)
HEATED_WALL_LAYER = 3.0


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


class Report:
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
        fig.tight_layout()
        fig.savefig(self.out / name, dpi=110)
        self.plt.close(fig)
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
    """The bins a fluid fit uses (module docstring), bool (M,).

    Parameters
    ----------
    profile : profile columns (x, density_ratio, reachable_fraction)
    cut : float, bins at or above this rho/rho_c are left out (default the freezing density)
    contiguous : bool, also leave out every bin beyond the freezing front (default)
    layer : float [length], also leave out the bins nearer the heated wall than this
    """
    x = np.asarray(profile["x"], dtype=float)
    rho = np.asarray(profile["density_ratio"], dtype=float)
    reach = np.asarray(profile.get("reachable_fraction", np.ones_like(x)), dtype=float)
    ok = (reach >= 1.0 - 1e-12) & np.isfinite(rho) & (rho < cut) & (x >= layer)
    if contiguous:
        ok &= x < freezing_front(profile)
    return ok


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
