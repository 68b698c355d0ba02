# Helpers of workflow/rules/paper_match.smk (the paper-match study): its config, paths
# and input functions.  No rules in this file (lint: helpers and rules live apart).

import cdem.studies.ensemble
import cdem.studies.paper_match as _pm

PM_CONFIG_FILE = "config/paper_match.yaml"
PM_TODAY_FILE = "config/config.yaml"
PM = _pm.load_paper_match_config(PM_CONFIG_FILE)
PM_VELOCITIES = {velocity_label(v): v for v in PM["velocities"]}
# the runs reuse the study's per-velocity config files: a study without the six velocities
# (e.g. config/test.yaml) still parses, but cannot build the paper-match runs
PM_MISSING = [v for v in PM_VELOCITIES if v not in VELOCITIES]
PM_CANDIDATES = _pm.candidates(PM["factors"])
PM_SETTINGS = {c.dynamic: c for c in _pm.dynamic_candidates(PM["factors"])}
PM_LEVELS = {lv.name: lv for lv in PM["factors"]["damping"]}
PM_MESH_SET = cdem.studies.ensemble.set_args(PM["mesh"]["s1a"])
PM_GATE = PM["gate"]

PM_WARM = res("paper_match", "warmup", "run.nc")
PM_S1A_MESH = res("paper_match", "s1a", "mesh.nc")
PM_S1A_A3 = res("paper_match", "s1a", "a3.xml")
PM_S1A_GATE = res("paper_match", "s1a", "gates", "{level}.json")
PM_S1A_GATES = expand(PM_S1A_GATE, level=list(PM_LEVELS))
PM_S1A_RUN = res("paper_match", "s1a", "runs", "{setting}", "v{velocity}.nc")
PM_S1A_STATUS = res("paper_match", "s1a", "runs", "{setting}", "v{velocity}.status.json")
PM_S1A_FRAGMENTS = res("paper_match", "s1a", "fragments", "{setting}", "{rule}", "v{velocity}.nc")
PM_S1A_SUMMARY = res("paper_match", "s1a", "summaries", "{setting}", "{rule}.nc")
PM_S1A_TABLE = res("paper_match", "s1a.nc")
PM_S1A_CSV = res("paper_match", "s1a.csv")
PM_S1A_MARKDOWN = res("paper_match", "s1a.md")
PM_STAGE_OUTPUTS = {"s1a": [PM_S1A_TABLE, PM_S1A_CSV, PM_S1A_MARKDOWN]}


def pm_screened(wildcards):
    """The candidates of S1a: those whose damping level passed A4 and whose rate measure
    passed A3 (read from the checkpoints' outputs, so the DAG waits for the gates)."""
    gates = {}
    for level in PM_LEVELS:
        with open(checkpoints.paper_match_gate.get(level=level).output.gate) as fh:
            gates[level] = json.load(fh)
    a3 = _pm.a3_from_junit(checkpoints.paper_match_a3.get().output.xml)
    return [c for c in PM_CANDIDATES if gates[c.damping_level]["pass"] and a3[c.strain_rate_measure]]


def pm_require_velocities(*targets):
    """Input function of the stage targets: refuse a study that lacks the paper-match velocities."""

    def inputs(wildcards):
        if PM_MISSING:
            raise WorkflowError(
                f"{PM_CONFIG_FILE}: velocities {', '.join(PM_MISSING)} m/s are not in the study's "
                f"scene.velocities ({', '.join(VELOCITY_LABELS)}); run the paper-match study on the default config")
        return list(targets)

    return inputs


def pm_s1a_summaries(wildcards):
    return [PM_S1A_SUMMARY.format(setting=c.dynamic, rule=c.fragment_rule) for c in pm_screened(wildcards)]


def pm_s1a_statuses(wildcards):
    settings = dict.fromkeys(c.dynamic for c in pm_screened(wildcards))
    return [PM_S1A_STATUS.format(setting=s, velocity=v) for s in settings for v in PM_VELOCITIES]


def pm_run_sets(wildcards):
    """--set arguments of one run: the stage's mesh, then the setting's four factor keys."""
    return " ".join([PM_MESH_SET, cdem.studies.ensemble.set_args(PM_SETTINGS[wildcards.setting].run_sets())])


def pm_present_test(wildcards, input):
    """Shell test: every run of the summary has a non-empty file (none diverged)."""
    return " && ".join(f"[ -s '{p}' ]" for p in input.runs)
