# Helpers of workflow/rules/oblique.smk (the oblique-impact series): its config, paths
# and input functions.  No rules in this file (lint: helpers and rules live apart).

import cdem.plot.studies
import cdem.studies.ensemble as _ens

OBLIQUE_CONFIG_FILE = "config/oblique.yaml"


def load_oblique_config(path, study_velocities):
    """Read config/oblique.yaml: dict(angles, velocities, set (list of --set args))."""
    data = _ens.read_yaml(path)
    unknown = set(data) - {"angles", "velocities", "set"}
    if unknown:
        raise WorkflowError(f"{path}: unknown keys {sorted(unknown)} (allowed: angles, velocities, set)")
    angles = data.get("angles", [30, 60])
    if (
        not isinstance(angles, list)
        or not angles
        or not all(isinstance(a, (int, float)) and not isinstance(a, bool) and 0 < a < 90 for a in angles)
    ):
        raise WorkflowError(
            f"{path}: angles = {angles!r}: must be a non-empty list of angles in (0, 90) degrees from the "
            "plane's normal (0, the normal impact, is the study itself)"
        )
    labels = [velocity_label(a) for a in angles]
    if len(set(labels)) != len(labels):
        raise WorkflowError(f"{path}: angles = {angles!r}: angles repeat")
    velocities = data.get("velocities") or list(study_velocities)
    outside = [v for v in velocities if not any(abs(float(v) - w) < 1e-9 for w in study_velocities)]
    if outside:
        raise WorkflowError(
            f"{path}: velocities {outside} are not in the study's scene.velocities {list(study_velocities)} "
            "(the runs reuse the study's per-velocity config and are drawn against its normal runs)"
        )
    sets = data.get("set") or {}
    if isinstance(sets, dict) and any(str(k).startswith("mesh.") or str(k) == "scene.impact_angle" for k in sets):
        raise WorkflowError(
            f"{path}: set: mesh keys and scene.impact_angle are not allowed (the runs use the study's mesh; "
            "the angles are the angles list)"
        )
    try:
        overrides = _ens.check_sets(path, "set", sets)
    except _ens.EnsembleInputError as exc:
        raise WorkflowError(str(exc)) from None
    return dict(angles={velocity_label(a): float(a) for a in angles}, velocities=[float(v) for v in velocities], set=overrides)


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
