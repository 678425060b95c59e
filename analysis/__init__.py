"""Engine-agnostic analysis, installed as ``granlmp.analysis``: frames, arrays and numbers in, never a run directory.

Rooms by role: :mod:`~granlmp.analysis.measure` (frames, streaming observables, wall and
stress tallies), :mod:`~granlmp.analysis.stats` (block sums, correlated errors, agreement,
seed ensembles), :mod:`~granlmp.analysis.theory` (equations of state, closures, the density
equation) and :mod:`~granlmp.analysis.fitting` (the paper's constants, the local decay constant).
"""
