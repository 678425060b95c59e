"""Readers that turn a run directory into the analysis layer's inputs.

The analysis package takes arrays and plain numbers and never opens a run
directory; these readers sit above it and the contract.
"""

from __future__ import annotations

from granlmp.analysis.fitting.fits import RunProfile
from granlmp.rundir import RunDir


def run_profile(path) -> RunProfile:
    """The density profile of a run directory, with the scene's N, W, L and r, for
    :func:`granlmp.analysis.fitting.fits.fit_constants` and the decay-length fits."""
    run = RunDir(path)
    system = run.read_scene().system
    return RunProfile.from_columns(run.read_profiles(), system.n_particles, system.width, system.length,
                                   system.restitution, str(path))
