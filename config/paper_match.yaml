# Paper-match identification study (docs/paper_match.md, pre-registered, with
# Amendment 1), workflow/rules/paper_match.smk.  Two commands:
#   snakemake paper_match_gates --cores 2     # gates A3 and A4 on the S1a mesh
#   snakemake paper_match_s1a --cores 2       # the runs of the candidates that passed
# The levels below are the pre-registration's and may not be changed.  Every
# other setting is today's (config/config.yaml); A5 checks it.

stage: s1a                # which stage `snakemake paper_match` builds (S1b/S2 follow S1a)
top_s1a: 8                # S1a keeps the 8 best admissible candidates for S1b (Amendment 1.1)
threads_per_run: 1        # numba threads per run (2 runs side by side on 2 cores)
velocities: [25, 50, 75, 100, 125, 150]   # m/s, all six at every stage

# Mesh and time integration of each stage (section.key: value, given to `cdem mesh` and
# every run).  S1a: ~2.6k tets (Amendment 1.1); its numerics are pinned to those it ran
# with on 2026-12-15 (the package defaults then), so that its rescoring (Amendment 2.1)
# runs them whatever the defaults become.
mesh:
  s1a: {mesh.element_size: 1.0e-3, mesh.seed: 0, mesh.optimize: default,
        numerics.time_step_method: bound, numerics.time_step_factor: 0.8,
        numerics.mass_scaling_ratio: null, numerics.mass_scaling_dt: null}
  # S1b and the refinement check (Amendment 4): today's numerics, as the numerics check
  # adopted no candidate; pinned like S1a's
  s1b: {mesh.element_size: 0.6e-3, mesh.seed: 0, mesh.optimize: default,
        numerics.time_step_method: bound, numerics.time_step_factor: 0.8,
        numerics.mass_scaling_ratio: null, numerics.mass_scaling_dt: null}
  ref2k: {mesh.element_size: 1.0e-3, mesh.seed: 0, mesh.gmsh_seed: 0, mesh.optimize: default,
          numerics.time_step_method: bound, numerics.time_step_factor: 0.8,
          numerics.mass_scaling_ratio: null, numerics.mass_scaling_dt: null}
  ref11k: {mesh.element_size: 0.6e-3, mesh.seed: 0, mesh.gmsh_seed: 0, mesh.optimize: default,
           numerics.time_step_method: bound, numerics.time_step_factor: 0.8,
           numerics.mass_scaling_ratio: null, numerics.mass_scaling_dt: null}
  ref80k: {mesh.target_tets: 79901, mesh.seed: 0, mesh.gmsh_seed: 0, mesh.optimize: default,
           numerics.time_step_method: bound, numerics.time_step_factor: 0.8,
           numerics.mass_scaling_ratio: null, numerics.mass_scaling_dt: null}

  # S2 (Amendment 5, 2026-12-21): the paper mesh with today's numerics, as ref80k; the
  # members below set the mesh generator's seed and algorithm
  s2: {mesh.target_tets: 79901, mesh.seed: 0, mesh.optimize: default,
       numerics.time_step_method: bound, numerics.time_step_factor: 0.8,
       numerics.mass_scaling_ratio: null, numerics.mass_scaling_dt: null}

# S2 as amended (docs/paper_match.md, Amendment 5, 2026-12-21, before the ref80k table):
# the 2 best of the ref80k table and today's model; members 1, 3 and 4 of
# config/paper_match_s2_meshes.yaml (no Netgen member), a target met by the mean and
# at least 2 of the 3; the candidates at the calibration velocities, then the winner at
# the others for the held-out checks once the S2 winner is committed; today's model at
# the calibration velocities on every member and at the other three on the first (s2m0) only.
top_s2: 2
s2_members:
  - {mesh.algorithm: delaunay, mesh.gmsh_seed: 0, mesh.optimize: default}   # = ref80k's mesh
  - {mesh.algorithm: hxt, mesh.gmsh_seed: 2, mesh.optimize: default}
  - {mesh.algorithm: delaunay, mesh.gmsh_seed: 3, mesh.optimize: default}
s2_min_members: 2
s2_velocities: [25, 50, 100]
s2_reference_members: [0]
# s2_reuse: [ref80k] lets an S2 member whose mesh and numerics are a refinement stage's
# take that stage's kept record of the same run (checked against the member's settings,
# its origin kept in record_reused_from) instead of running it again.
s2_reuse: [ref80k]
# s1b_reuse: [ref11k] does the same for S1b: its mesh and numerics are ref11k's (ref11k
# also sets mesh.gmsh_seed: 0, today's value, which the reused record must have too).
s1b_reuse: [ref11k]

# Candidate factors of section 1: full factorial 4 x 2 x 7 x 2 = 112 candidates,
# 56 run settings (the fragment rule is post-processing).
factors:
  strain_rate_measure: [spring, face, principal, centroid]
  strain_rate_memory: [current, max]
  damping:                  # c_d = 0 is one level (Amendment 1.4)
    - {damping: local, local_damping: 0.0}
    - {damping: local, local_damping: 0.01}
    - {damping: local, local_damping: 0.02}
    - {damping: local, local_damping: 0.05}
    - {damping: local_relative, local_damping: 0.01}
    - {damping: local_relative, local_damping: 0.02}
    - {damping: local_relative, local_damping: 0.05}
  fragment_rule: [any_spring_intact, two_of_three_broken]

# Gate A4 (section 3.1): elastic 25 m/s impact to 20 us, then without the plane to
# 150.67 us, with and without 100 m/s added along x.
gate:
  velocity: 25.0
  contact_time: 20.0e-6
  end_time: 150.67e-6
  boost: 100.0
  velocity_tolerance: 1.0          # m/s, besides the boost
  damping_energy_tolerance: 0.01   # fraction of E0
