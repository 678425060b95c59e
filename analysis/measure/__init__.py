"""Measuring from frames: the frame type, the bins (and which of them disk centres reach), streaming
observables (profiles, flights, histograms), walls, P_xx, order."""
