# Breakage probability and size effect (`snakemake breakage --cores 2`,
# workflow/rules/breakage.smk, cdem.studies.breakage; write-up in docs/breakage.md,
# issue 16, second bullet).
#
# Pre-registered 2026-12-18, before any run of this study (written in the same commit
# as this file; no record of it exists).  The only runs made before it were one
# timing/settling check on one coarse 10 mm mesh (gmsh_seed 1) at 65 and 100 m/s,
# which are not records of the study (docs/breakage.md, "Cost").
#
# Design: spheres of three diameters, each meshed at the SAME target tet count (the
# same relative resolution h/D), impacted at ten velocities of one grid (the same
# mass-specific energies W_m,kin = v^2/2 for every size), ten meshes per point.
# Members are mesh.gmsh_seed 1..10: each a uniformly random orientation of the
# geometry while meshing AND another gmsh topology (docs of cdem.mesh.gmsh_seed_rotation).
# gmsh_seed, not mesh.seed: mesh.seed rotates and jitters one and the same topology,
# so every member would carry the same crack network (the same flaws) merely turned;
# a population of particles differs in its flaws, which in CDEM are the mesh, so a
# member is a new mesh.  gmsh_seed 0 (the unrotated default) is left out so that every
# member is an independent draw.  The same ten seeds at every (diameter, energy): each
# energy of one diameter sees the same ten meshes, so P_B(W) is not confounded by a
# new draw of meshes at each energy.
#
# Breakage criterion (per run, fixed before any run): BROKEN if the largest fragment,
# under the default fragment rule (any_spring_intact: blocks stay together while any
# spring of their shared face is intact), holds less than 90 % of the initial mass at
# the end of the run (summary variable largest_fragment_mass_fraction < 0.9).
#
# Fit, per (diameter, resolution): the Vogel-Peukert form
#   P_B = 1 - exp(-f_Mat * x * k * (W_m,kin - W_m,min)),  P_B = 0 for W_m,kin <= W_m,min,
# x the diameter (m), k = 1 impact, W in J/kg, f_Mat in kg/(J m), by maximum likelihood
# on the binary outcomes (Bernoulli), W_m,min constrained to [0, lowest broken energy);
# 95 % intervals of f_Mat, W_m,min and W_50 (the energy of P_B = 0.5) from the profile
# likelihood (chi-square 1 d.o.f.).  Data that do not determine the fit (none broken,
# all broken, or complete separation) give a status, not numbers.
#
# Duration scales with the diameter, duration = 100 us * D / 10 mm (50, 100, 200 us):
# the same time in units of D / c (wave transits) at every size, and, since the step
# scales with h ~ D at a fixed tet count, the same number of steps per run.  Why
# 100 us suffices at 10 mm: docs/breakage.md, "Duration".
#
# Mesh check ("the criterion's threshold energy is not dominated by the mesh"): the
# 10 mm sphere again at a finer resolution (8,000 tets, h/D x 0.63) at four energies
# around the 10 mm threshold, same members; passes if its W_50 lies within
# max_relative_difference of the coarse 10 mm W_50.

pre_registered: 2026-12-18
# Amendment 1 (2026-12-24, after all 340 runs; no run changes): the model the study ran
# with, pinned.  It had none: every run took the package defaults, which were these until
# the identification study's winner replaced them on 2026-12-24.  Pinned so that the kept
# records and any run made from this file share one model.
model:
  numerics.strain_rate_measure: spring
  numerics.strain_rate_memory: current
  numerics.damping: local
  numerics.local_damping: 0.05
diameters: [0.005, 0.010, 0.020]      # m
target_tets: 2000                     # every diameter (the closest gmsh mesh within 2 %)
velocities: [15, 25, 35, 45, 55, 65, 80, 100, 125, 150]   # m/s; W_m,kin = 112.5 ... 11,250 J/kg
members: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]                 # mesh.gmsh_seed of each member
duration:
  reference: 100.0e-6                 # s at the reference diameter
  reference_diameter: 0.010           # m; duration = reference * D / reference_diameter
outputs: 20                           # output intervals of the histories over the duration (5 us at 10 mm)
criterion:
  fragment_rule: any_spring_intact    # cdem.post.fragments.DEFAULT_FRAGMENT_RULE
  largest_fragment_below: 0.9         # broken if largest_fragment_mass_fraction < this
fit:
  impacts: 1                          # k
  confidence: 0.95
mesh_check:
  diameter: 0.010                     # m; one of diameters
  target_tets: 8000
  velocities: [45, 55, 65, 80]        # m/s; W_m,kin = 1012.5 ... 3200 J/kg, a subset of velocities
  max_relative_difference: 0.25       # |W_50 fine - W_50 coarse| <= 0.25 W_50 coarse
threads_per_run: 1
