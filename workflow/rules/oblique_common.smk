# Helpers of workflow/rules/oblique.smk (the oblique-impact series): its config, paths
# and input functions.  No rules in this file (lint: helpers and rules live apart).

import cdem.plot.studies
import cdem.studies.ensemble as _ens
import cdem.studies.oblique as _obl

OBLIQUE_CONFIG_FILE = "config/oblique.yaml"


def load_oblique_config(path, study_velocities):
    """config/oblique.yaml, checked (cdem.studies.oblique); a bad file stops the workflow."""
    try:
        return _obl.load_oblique_config(path, study_velocities)
    except _ens.EnsembleInputError as exc:
        raise WorkflowError(str(exc)) from None


OBLIQUE = load_oblique_config(OBLIQUE_CONFIG_FILE, list(VELOCITIES.values()))
OBLIQUE_ANGLES = OBLIQUE["angles"]  # label -> deg
OBLIQUE_VELOCITIES = {velocity_label(v): v for v in OBLIQUE["velocities"]}
OBLIQUE_SET = _ens.set_args(OBLIQUE["set"])

OBLIQUE_RUN = res("oblique", "a{angle}", "runs", "v{velocity}.nc")
OBLIQUE_FRAGMENTS = res("oblique", "a{angle}", "fragments", "v{velocity}.nc")
OBLIQUE_SUMMARY = res("oblique", "a{angle}", "summary.nc")
OBLIQUE_TABLE = res("oblique", "a{angle}", "summary.csv")
OBLIQUE_FIGURES = res("oblique", "a{angle}", "figures", "{name}.{ext}")
OBLIQUE_TARGETS = (
    expand(OBLIQUE_SUMMARY, angle=list(OBLIQUE_ANGLES))
    + expand(OBLIQUE_TABLE, angle=list(OBLIQUE_ANGLES))
    + expand(
        OBLIQUE_FIGURES,
        angle=list(OBLIQUE_ANGLES),
        name=cdem.plot.studies.OBLIQUE_FIGURE_NAMES,
        ext=FIGURE_FORMATS,
    )
)


def oblique_normal_runs(wildcards):
    """The study's normal runs at the oblique series' speeds (the figures' reference)."""
    angle = float(CDEM_CONFIG["scene"].get("impact_angle", 0.0))
    if angle != 0.0:
        raise WorkflowError(
            f"scene.impact_angle = {angle:g} in the study config: the oblique series draws each angle against "
            "the study's normal runs; leave it at 0 there and list the angles in config/oblique.yaml"
        )
    return expand(RUN, velocity=list(OBLIQUE_VELOCITIES))


def make_oblique_figures(input, output, log):
    """Figs. 7 and 12 of one angle against the normal case (cdem.plot.studies), noted in `log`."""
    written = cdem.plot.studies.make_oblique_figures(
        input.normal_summary, input.summary, input.normal_runs, input.runs, os.path.dirname(output[0])
    )
    Path(log).write_text("".join(f"wrote {p}\n" for p in written))
