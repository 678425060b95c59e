"""Theory: constants, equations of state, closures (the paper's, Enskog, Garzo-Dufty) and the density equation (eq. zgen + bcnorm)."""
