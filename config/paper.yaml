# The paper's resolution (79,901 tets, mean edge ~0.38 mm).  Stack it on the
# default study:
#   snakemake --configfile config/paper.yaml
# Much slower than the default (7x the tets, 2x the steps): a whole run of today's
# model took 44.5 min on 1 thread and projects to 32.5 min on 2 threads, at the default
# study's time-step factor 0.8, on a 2-core machine whose bare kernel runs at 233 ns per
# tet-step on 2 threads (README, Speed); about 3 h for the six velocities there.
# profiles/slurm/ runs them in parallel on a cluster.

mesh:
  target_tets: 79901             # overrides mesh.element_size

workflow:
  results: results/paper         # keep the default study's results apart
  threads_per_run: 2             # each velocity sooner; only 1.37x one thread at 80k tets, so on 2 cores
                                 # threads_per_run: 1 (two velocities side by side) may use them better
