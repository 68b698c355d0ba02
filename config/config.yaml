# Default study: the paper's six impact velocities over its full 150.67 us, at a
# mesh resolution that runs the whole pipeline in minutes on 2 cores.
# Every key not given here takes its default (the paper's values, MODEL.md
# section 8; the full list with ranges is src/cdem/config.schema.json).
# Override on the command line, e.g.
#   snakemake --config 'numerics={local_damping: 0.02}'
# or stack a file: snakemake --configfile config/paper.yaml

material:
  density: 3200.0                # kg/m3
  youngs_modulus: 60.0e9         # Pa
  poisson_ratio: 0.25
  cohesion: 36.0e6               # Pa
  tensile_strength: 12.0e6       # Pa
  friction_angle: 40.0           # deg
  dilation_angle: 10.0           # deg
  tensile_fracture_energy: 100.0 # Pa m
  shear_fracture_energy: 500.0   # Pa m
  rate_exponent_tensile: 0.3333  # e2; 0 switches the rate effect off
  rate_exponent_shear: 0.3333    # e1

scene:
  diameter: 0.010                # m
  velocities: [25, 50, 75, 100, 125, 150]   # m/s, one run each
  duration: 150.67e-6            # s
  output_interval: 0.5e-6        # s, sampling of the time histories
  wall_friction: 0.839           # tan(40 deg)

mesh:
  element_size: 0.0006           # m; ~11,400 tets: the cheapest mesh within 10 % of the paper mesh's D50 for the former
                                 # default model; for the new one no mesh coarser than the paper's is within tolerance
                                 # (docs/convergence.md, 2026-12-24): the mesh that runs in minutes, not the paper's numbers
  target_tets: null              # e.g. 79901 for the paper's mesh (config/paper.yaml)
  seed: 0

numerics:
  spring_stiffness_factor: 10.0  # alpha
  time_step_method: power        # 2/omega_max of the linearised model (deterministic Lanczos), not the Gershgorin bound
  time_step_factor: 0.9          # of that exact limit; answers unchanged over ten meshes, 28 % fewer steps (docs/stable_step.md)
  mass_scaling_ratio: 1.5        # mass added to the nodes whose own step is below 1.5 x the smallest one ...
  mass_scaling_budget: 0.005     # ... adding at most 0.5 % of the mass: 0.76 x the steps, answers unchanged (Amendment 3)
  local_damping: 0.05            # c_d
  fracture: true
  # eq. 5's rate and the fragment rule: the identification study's S2 winner
  # (docs/paper_match.md; why, and what it costs: docs/model_choices.md)
  strain_rate_measure: face      # the blocks' rate of deformation normal to the face
  strain_rate_memory: max        # the peak follows the largest rate seen before softening starts
  damping: deformation           # local damping of each block's deformation only: conserves momentum, never does positive work
  fragment_rule: two_of_three_broken   # a face separates once 2 of its 3 springs are broken

# Settings of the workflow itself (workflow/schemas/workflow.schema.yaml).
workflow:
  results: results               # where every output, log and benchmark goes
  threads_per_run: 1             # numba threads per simulation; 1 runs two velocities side by side on 2 cores
