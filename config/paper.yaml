# The paper's resolution (79,901 tets, mean edge ~0.38 mm).  Stack it on the
# default study:
#   snakemake --configfile config/paper.yaml
# Much slower than the default (53x the tets, ~3x the steps): expect tens of
# minutes per velocity on one core; profiles/slurm/ runs it on a cluster.

mesh:
  target_tets: 79901             # overrides mesh.element_size

workflow:
  results: results/paper         # keep the default study's results apart
