# Mesh ensemble (`snakemake ensemble --cores 2`, workflow/rules/ensemble.smk):
# the default study repeated on meshes that differ only by mesh.seed (a
# reproducible random rotation of the sphere plus a perturbation of its
# interior nodes, src/cdem/mesh.py).  Every other setting is the study's
# (config/config.yaml plus whatever --config/--configfile stacks on it).
# Outputs under <workflow.results>/ensemble/; docs/model_needs.md uses them.

seeds: [1, 2, 3, 4, 5]     # >= 5 members; 0 would be the unperturbed default mesh
velocities: null           # m/s; null = the study's scene.velocities
# Extra cdem settings of the ensemble only (section.key: value), e.g. a coarser
# mesh when compute is short: {mesh.element_size: 0.001}.  Empty = the study's.
set: {}
# Spread shown as bands: mean +- spread * std (sample std, ddof = 1); the
# min-max envelope of the members is stored too.
spread: 1.0
