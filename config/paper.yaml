# The paper's resolution (79,901 tets, mean edge ~0.38 mm).  Stack it on the
# default study:
#   snakemake --configfile config/paper.yaml
# Much slower than the default (7x the tets, 2x the steps): 10-18 min per velocity
# with 2 threads on a 2-core machine (benchmarks/README.md, at the default study's
# time-step factor 0.8), so about 1.5 h for the six velocities here; profiles/slurm/
# runs them in parallel on a cluster.

mesh:
  target_tets: 79901             # overrides mesh.element_size

workflow:
  results: results/paper         # keep the default study's results apart
  threads_per_run: 2             # two threads pay off above ~10k tets (1.9x at 80k)
