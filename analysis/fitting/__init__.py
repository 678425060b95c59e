"""Fits: the paper's constants (decay lengths, gamma and alpha) and the local decay constant c_loc."""
