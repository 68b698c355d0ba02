# Oblique impact series (`snakemake oblique --cores 2`, workflow/rules/oblique.smk):
# the default study repeated at impact angles from the plane's normal
# (scene.impact_angle: velocity v (sin a, 0, -cos a), the tangential part along
# +x; the impact velocity v stays the speed, so E0 is the normal case's), on the
# study's own mesh, with one summary per angle and Figs. 7 and 12 of each angle
# against the study's normal runs.  Every other setting is the study's
# (config/config.yaml plus whatever --config/--configfile stacks on it).
# Outputs under <workflow.results>/oblique/a{angle}/; docs/oblique.md.
# Cost: one run per angle and velocity, about as long as the normal run at the
# same speed (2 x 6 runs of the default mesh, docs/oblique.md).

angles: [30, 60]           # deg from the plane's normal, each in (0, 90); 0 is the study itself
velocities: null           # m/s (the speed); null = the study's scene.velocities (25-150 m/s)
# Extra cdem settings of the oblique runs only (section.key: value), e.g.
# {scene.wall_friction: 0.2}; mesh keys are refused (the runs use the study's mesh).
set: {}
