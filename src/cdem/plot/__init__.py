"""Figures, drawn from the datasets alone: the paper's Figs. 6-12 (:mod:`.figures`) and
the studies' figures (:mod:`.studies`).  Code version: ``code_version("plot")``."""
