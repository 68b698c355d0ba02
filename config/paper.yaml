# The paper's resolution (79,901 tets, mean edge ~0.38 mm).  Stack it on the
# default study:
#   snakemake --configfile config/paper.yaml
# Much slower than the default (7x the tets, 2x the steps): a run of the default model
# (the S2 winner) took 1,644-4,320 s, median 3,204 s, in the identification study's 11
# paper-mesh runs of it (1 thread, beside another paper-mesh run; records' wall_time);
# about 3 h for the six velocities on 2 cores.  The former default took 44.5 min on
# 1 thread on a quiet 2-core machine whose bare kernel runs at 233 ns per tet-step on
# 2 threads (README, The paper's resolution).
# profiles/slurm/ runs them in parallel on a cluster.

mesh:
  target_tets: 79901             # overrides mesh.element_size

numerics:
  time_step_method: power        # as config/config.yaml (docs/stable_step.md): 2/omega_max of the linearised model
  time_step_factor: 0.9
  mass_scaling_ratio: 1.5
  mass_scaling_budget: 0.005

workflow:
  results: results/paper         # keep the default study's results apart
  threads_per_run: 2             # each velocity sooner; only 1.37x one thread at 80k tets, so on 2 cores
                                 # threads_per_run: 1 (two velocities side by side) may use them better
