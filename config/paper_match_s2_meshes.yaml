# S2 mesh ensemble of docs/paper_match.md section 4: 5 meshes of the paper's size
# that differ in topology (a mesh option, not a physics parameter).  Each member is
# a set of cdem settings (section.key: value, as `set` in config/ensemble.yaml) on
# top of the study's; all share `mesh.target_tets` below and mesh.seed 0.
#
# What makes the topologies differ (src/cdem/mesh.py, _gmsh_sphere): mesh.algorithm
# (gmsh Mesh.Algorithm3D, Delaunay 1 / HXT 10), mesh.optimize netgen (Delaunay only:
# gmsh 4.15 applies no Netgen optimisation to an HXT mesh, so that pair is refused),
# and mesh.gmsh_seed > 0 (gmsh Mesh.RandomSeed = 1 + gmsh_seed, plus a seed-derived
# rotation of the geometry while meshing, undone after).  Member 1 is today's paper mesh.
#
# Measured at target_tets 79901 (gmsh 4.15.2, this machine, 2 shared cores, one at a time):
# quality = 3 r_in / r_circ (tet_quality), altitude = smallest altitude (tet_altitudes).
#
# | member | algorithm | gmsh_seed | optimize | tets   | nodes  | h (mm) | quality min / 1 % | altitude (mm) min / 1 % | meshing (s) |
# |--------|-----------|-----------|----------|--------|--------|--------|-------------------|-------------------------|-------------|
# | 1      | delaunay  | 0         | default  | 79,722 | 14,773 | 0.3106 | 0.273 / 0.365     | 0.0818 / 0.1126         |  5.0        |
# | 2      | delaunay  | 1         | netgen   | 79,540 | 15,561 | 0.2971 | 0.325 / 0.649     | 0.0899 / 0.1584         | 23.1        |
# | 3      | hxt       | 2         | default  | 79,648 | 14,999 | 0.2963 | 0.275 / 0.398     | 0.0857 / 0.1218         |  2.5        |
# | 4      | delaunay  | 3         | default  | 79,802 | 14,764 | 0.3104 | 0.300 / 0.360     | 0.0780 / 0.1117         |  4.6        |
# | 5      | delaunay  | 4         | netgen   | 79,464 | 15,545 | 0.2972 | 0.196 / 0.648     | 0.0796 / 0.1589         | 20.3        |
#
# The worst tet is an extreme of one mesh: Netgen lifts the 1 % quantile of quality
# from ~0.36 to ~0.65 on both its members, but its minimum is 0.425 for gmsh_seed 0
# (docs/stable_step.md), 0.325 for 1 and 0.196 for 4; the stable step follows the
# worst tets, so it differs between members (see docs/stable_step.md).

target_tets: 79901
members:
  - {mesh.algorithm: delaunay, mesh.gmsh_seed: 0, mesh.optimize: default}
  - {mesh.algorithm: delaunay, mesh.gmsh_seed: 1, mesh.optimize: netgen}
  - {mesh.algorithm: hxt, mesh.gmsh_seed: 2, mesh.optimize: default}
  - {mesh.algorithm: delaunay, mesh.gmsh_seed: 3, mesh.optimize: default}
  - {mesh.algorithm: delaunay, mesh.gmsh_seed: 4, mesh.optimize: netgen}
