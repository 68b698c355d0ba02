# "Model no more than a scene needs" (`snakemake model_study --cores 2`,
# workflow/rules/model_study.smk, docs/model_needs.md): at the highest impact
# velocity, each variant switches one piece of the model and is run on the
# same meshes as the ensemble members (paired comparison), against the
# ensemble's spread.  The baseline is the ensemble's own run (the study's
# config: objective stress update, c_d = 0.05, rate law e1 = e2 = 1/3).

velocity: 150              # m/s
seeds: [1, 2]              # ensemble members (config/ensemble.yaml seeds) to rerun per variant
variants:                  # name: {section.key: value} changes against the baseline
  small_strain:            # (b) no objective stress update: small-strain blocks without rotation
    numerics.objective_stress: false
  damping_0:               # (c) no local damping
    numerics.local_damping: 0.0
  damping_0.01:            # (c)
    numerics.local_damping: 0.01
  rate_off:                # (d) strain-rate law off
    material.rate_exponent_tensile: 0.0
    material.rate_exponent_shear: 0.0
# (a) when do never-neighbour blocks interpenetrate?  The baseline on the first
# seed is rerun to these shorter durations (us) and the diagnostic applied to
# each final state; the full-length run is the baseline itself.
snapshots_us: [10, 20, 40, 80]
