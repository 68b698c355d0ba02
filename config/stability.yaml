# Where the method fails (docs/convergence.md): `snakemake stability --cores 2`.
# Read by workflow/rules/stability.smk.  Each point is a short run on a coarse
# mesh at dt = factor x the solver's critical-step estimate, classified by the
# solver's own blow-up detection (cdem.sim.solver.SimulationDiverged).
stability:
  results: null                  # null: <workflow.results>/stability (default results/stability)
  threads_per_run: 1
  target_tets: 1500
  duration: 5.0e-6               # s
  output_interval: 0.1e-6        # s (blow-up is checked at every output)
  time_step_factors: [0.5, 0.8, 1.0, 1.1, 1.2, 1.4, 2.0]
  spring_stiffness_factors: [1, 10, 100]
  velocities: [25, 150]          # m/s
