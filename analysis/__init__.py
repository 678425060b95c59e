"""Engine-agnostic analysis: frames, streaming observables, the hydrodynamic solver and fits."""
