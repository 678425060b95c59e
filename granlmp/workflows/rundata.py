"""Readers that turn a run directory into the analysis layer's inputs.

The analysis package takes arrays and plain numbers and never opens a run
directory; these readers sit above it and the contract, and refuse (one line naming
the file and the column) values no run can have, before any fit sees them.
"""

from __future__ import annotations

import numpy as np

from granlmp.analysis.fitting.fits import RunProfile
from granlmp.rundir import PathError, RunDir
from granlmp.scene import RHO_CLOSE

#: The most a bin's temperature may be, over max(the wall's, the initial temperature): the
#: disks' only source of energy is the wall (temperature 1), and they start at initial_temperature.
TEMPERATURE_FACTOR = 1e3


def profile_bounds(system, bins: int) -> dict[str, tuple[float, float, str]]:
    """(low, high, why) of each column the fit reads: a bin's density_ratio (and its error) is at
    most N / (rho_c W dx), all N disks in that bin; a temperature at most
    :data:`TEMPERATURE_FACTOR` x max(1, initial_temperature)."""
    dx = system.length / bins
    dense = system.n_particles / (RHO_CLOSE * system.width * dx)
    hot = TEMPERATURE_FACTOR * max(1.0, system.initial_temperature)
    all_in_one = f"all {system.n_particles} disks in one bin of {dx:g} x {system.width:g}"
    hottest = f"{TEMPERATURE_FACTOR:g} x max(the wall's 1, initial_temperature)"
    return {"density_ratio": (0.0, dense, all_in_one), "density_ratio_err": (0.0, dense, all_in_one),
            "temperature": (0.0, hot, hottest), "temperature_err": (0.0, hot, hottest),
            "reachable_fraction": (0.0, 1.0, "a fraction")}


def check_profiles(path, columns: dict, system, bins: int) -> None:
    """Refuse (:class:`PathError`, one line naming the file, the column, the row and the allowed
    range) a value of a column the fit reads that is infinite or outside :func:`profile_bounds`
    (an empty cell, NaN, is a quantity the run did not define, and the fit leaves it out)."""
    for name, (lo, hi, why) in profile_bounds(system, bins).items():
        if name not in columns:
            continue
        values = np.asarray(columns[name], dtype=float)
        bad = np.flatnonzero(np.isinf(values) | (values < lo) | (values > hi))
        if bad.size:
            i = int(bad[0])
            raise PathError(f"{path}: column {name!r}, line {i + 2}: {float(values[i])!r} is out of range; allowed "
                            f"{lo:g} <= {name} <= {hi:.6g} ({why}); not a profile of a run")


def run_profile(path) -> RunProfile:
    """The density profile of a run directory, with the scene's N, W, L and r, for
    :func:`granlmp.analysis.fitting.fits.fit_constants` and the decay-length fits; its values
    checked first (:func:`check_profiles`)."""
    run = RunDir(path)
    scene = run.read_scene()
    system, columns = scene.system, run.read_profiles()
    check_profiles(run.profiles_file, columns, system, scene.measure.bins)
    return RunProfile.from_columns(columns, system.n_particles, system.width, system.length,
                                   system.restitution, str(path))
