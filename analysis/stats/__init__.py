"""Statistics: block sums, errors of correlated series, steady-state checks, the energy balance of a
run, seed ensembles, systematics and agreement."""
