"""Statistics: block sums, errors of correlated series, steady-state checks, seed ensembles, systematics and agreement."""
