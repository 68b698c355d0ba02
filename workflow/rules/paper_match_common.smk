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
# The compact record of each run (cdem.studies.records), written under results/ and kept
# as a copy under docs/paper_match/records/ (committed as batches finish), and the kept
# copies of the gates: a kept copy stands for its job, so a fresh clone schedules only
# what is not yet recorded (Amendment 2.4)
PM_KEPT_DIR = os.path.join("docs", "paper_match", "records")
PM_S1A_RECORD = res("paper_match", "records", "s1a", "{setting}", "v{velocity}.nc")
PM_S1A_KEPT = os.path.join(PM_KEPT_DIR, "s1a", "{setting}", "v{velocity}.nc")
PM_S1A_GATE_KEPT = os.path.join(PM_KEPT_DIR, "s1a", "gates", "{level}.json")
PM_S1A_A3_KEPT = os.path.join(PM_KEPT_DIR, "s1a", "a3.xml")


def pm_kept_or(kept, made):
    """The kept copy if it exists (a source file: no job), else the file a job makes."""
    return kept if os.path.exists(kept) else made


def pm_gate_file(level):
    kept = PM_S1A_GATE_KEPT.format(level=level)
    if os.path.exists(kept):
        return kept
    return checkpoints.paper_match_gate.get(level=level).output.gate


def pm_a3_file():
    if os.path.exists(PM_S1A_A3_KEPT):
        return PM_S1A_A3_KEPT
    return checkpoints.paper_match_a3.get().output.xml


def pm_s1a_gate_inputs(wildcards):
    return {"a3": pm_kept_or(PM_S1A_A3_KEPT, PM_S1A_A3),
            "gates": [pm_kept_or(PM_S1A_GATE_KEPT.format(level=lv), PM_S1A_GATE.format(level=lv)) for lv in PM_LEVELS]}


def pm_s1a_records_of(wildcards):
    """The records of one setting at every velocity (kept copy or job)."""
    return [pm_kept_or(PM_S1A_KEPT.format(setting=wildcards.setting, velocity=v),
                       PM_S1A_RECORD.format(setting=wildcards.setting, velocity=v)) for v in PM_VELOCITIES]


def pm_screened(wildcards):
    """The candidates of S1a: those whose damping level passed A4 and whose rate measure
    passed A3 (read from the checkpoints' outputs, so the DAG waits for the gates)."""
    gates = {}
    for level in PM_LEVELS:
        with open(pm_gate_file(level)) as fh:
            gates[level] = json.load(fh)
    a3 = _pm.a3_from_junit(pm_a3_file())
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
    """The run records of the screened settings (they say which runs diverged)."""
    settings = dict.fromkeys(c.dynamic for c in pm_screened(wildcards))
    return [pm_kept_or(PM_S1A_KEPT.format(setting=s, velocity=v), PM_S1A_RECORD.format(setting=s, velocity=v))
            for s in settings for v in PM_VELOCITIES]


def pm_run_sets(wildcards):
    """--set arguments of one run: the stage's mesh, then the setting's four factor keys."""
    return " ".join([PM_MESH_SET, cdem.studies.ensemble.set_args(PM_SETTINGS[wildcards.setting].run_sets())])


