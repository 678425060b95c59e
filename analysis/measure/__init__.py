"""Measuring from frames: the frame type, streaming observables (profiles, flights, histograms), walls, P_xx, order."""
