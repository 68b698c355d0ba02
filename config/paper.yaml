# The paper's resolution (79,901 tets, mean edge ~0.38 mm).  Stack it on the
# default study:
#   snakemake --configfile config/paper.yaml
# Hours on 2 cores; see workflow/README.md for a cluster profile.

mesh:
  target_tets: 79901             # overrides mesh.element_size

workflow:
  results: results/paper         # keep the default study's results apart
