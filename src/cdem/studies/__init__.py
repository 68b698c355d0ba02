"""Numerical studies, one module each: convergence, stability map, mesh ensemble,
model study (the experiments; the figures are in :mod:`cdem.plot.studies`)."""
