# Paper-match identification study (docs/paper_match.md, pre-registered, Amendment 1;
# config/paper_match.yaml; cdem.studies.paper_match).  Not part of `rule all`.
#
#   snakemake paper_match_gates --cores 2   # gates only: A3 (rigid-rotation test, JUnit
#                                           # XML) and A4 (Galilean gate, one JSON per
#                                           # damping level) on the S1a mesh
#   snakemake paper_match_s1a --cores 2     # S1a: gates, then the runs of every candidate
#                                           # whose damping level passed A4 and whose rate
#                                           # measure passed A3, x 6 velocities, fragments
#                                           # under both rules, summaries, the table
#   snakemake paper_match_s1b --cores 2     # S1b: the S1a table's selected candidates and
#                                           # today's model on the stage's mesh and numerics
#                                           # (mesh.s1b of config/paper_match.yaml)
#   snakemake paper_match_refinement --cores 2   # the refinement check (Amendment 2.3):
#                                           # stages ref2k, ref11k, ref80k (calibration
#                                           # velocities), then the gains side by side
#   snakemake paper_match_s2 --cores 2      # S2: the ref80k table's selection and today's
#                                           # model on each member mesh (mesh.s2 + s2_members)
#   snakemake paper_match_held_out --cores 2   # section 5, once the S2 winner is committed:
#                                           # the held-out checks H1-H12
#   snakemake paper_match_crosscheck_winner --cores 2   # and the winner's runs under both
#                                           # connectivity rules against the kinematic fragments
#   snakemake paper_match_targets --cores 2   # the paper's statements on the winner's
#                                           # ensemble mean, all six velocities
#   snakemake paper_match --cores 2         # the stage of config/paper_match.yaml
#
# The gates are Snakemake checkpoints: the DAG of the runs is built from their results,
# so one command is enough (the first is for looking at the gates before spending the
# compute).  A dry run of paper_match_s1a before the gates exist shows the gates and
# the table job only ("DAG of jobs will be updated after completion").
#
# A run that diverges (SimulationDiverged; gate A2) does not stop the study: its run,
# fragments and summary files are left empty and its status JSON says why; the table
# marks the candidate inadmissible (A2).  Any other failure fails the job.
#
# Outputs under <results>/paper_match/: s1a/a3.xml, s1a/gates/<level>.json, and per stage
# <stage>/mesh.nc, <stage>/runs/<setting>/v<velocity>.{nc,status.json}, <stage>/fragments/
# <setting>/<rule>/v<velocity>.nc, records/<stage>/<setting>/v<velocity>.nc,
# <stage>/summaries/<setting>/<rule>.nc, <stage>.{nc,csv,md}.
#
# Nothing is lost between sessions (Amendment 2.4): each run is reduced to a compact record
# (cdem study record: both fragment rules' summary values, the histories, config, code
# version; ~20 kB) and the gates' results, and each is copied to records/paper_match/
# as it is made, and so is each stage's table (table.csv: the next stage reads its
# selection from it).  Commit those copies as batches finish: a kept copy stands for its
# job, so a fresh clone schedules only the gates and runs not yet recorded, and the
# summaries and the tables are rebuilt from the records.  Every setting but
# the four factors is today's (config/config.yaml: A5 compares against it, so run the
# study without --config/--configfile overrides of the cdem sections).

include: "paper_match_common.smk"


wildcard_constraints:
    stage=_pm.STAGE_PATTERN,
    setting=r"(spring|face|principal|centroid)-(current|max)-(cd0|cl[0-9.]+|rel[0-9.]+)",
    rule=r"any_spring_intact|two_of_three_broken",
    level=r"cd0|cl[0-9.]+|rel[0-9.]+",


rule paper_match:
    input:
        pm_require_velocities(*pm_stage_outputs(PM["stage"])),


rule paper_match_gates:
    input:
        PM_S1A_A3,
        PM_S1A_GATES,


rule paper_match_s1a:
    input:
        pm_require_velocities(*pm_stage_outputs("s1a")),


rule paper_match_s1b:
    input:
        pm_require_velocities(*pm_stage_outputs("s1b")),


rule paper_match_s2:
    input:
        pm_require_velocities(*pm_stage_outputs("s2")),


rule paper_match_s2_table:
    # S2 (section 4): scored on the members' mean; a target counts only if at least
    # s2_min_members members meet it too; rank 1 is the winner
    input:
        unpack(pm_s2_inputs),
        study=PM_CONFIG_FILE,
        today=PM_TODAY_FILE,
    output:
        table=PM_TABLE.format(stage="s2"),
        csv=PM_CSV.format(stage="s2"),
        markdown=PM_MARKDOWN.format(stage="s2"),
    params:
        candidates=pm_s2_candidates,
        members=len(PM_MEMBER_STAGES),
        kept=PM_TABLE_KEPT.format(stage="s2"),
        code=code_version("studies", "post"),
    threads: 1
    log:
        logfile("paper_match", "s2", "table.log"),
    benchmark:
        benchfile("paper_match", "s2", "table.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study paper-match --study {input.study} --stage s2 --members {params.members} --today {input.today}"
        " --a3 {input.a3} --gates {input.gates} --candidates {params.candidates} --summaries {input.summaries}"
        " --status {input.status} -o {output.table} --csv {output.csv} --markdown {output.markdown}"
        " > {log} 2>&1 && cdem study keep --refuse-different {output.csv} {params.kept}"


rule paper_match_held_out:
    # section 5: the held-out checks H1-H12 on the S2 runs of the winner and of today's model,
    # only once the S2 table is kept under records/paper_match/ and committed with the winner and its
    # scores in docs/paper_match.md (pm_s2_uncommitted: the DAG refuses before); the
    # report (JSON and markdown) is kept under records/paper_match/reports/ (the markdown under docs/paper_match/)
    input:
        unpack(pm_held_out_inputs),
    output:
        json=PM_HELD_OUT_JSON,
        markdown=PM_HELD_OUT_MARKDOWN,
    params:
        candidates=lambda wildcards: " ".join(c.name for c in pm_held_out_candidates()),
        members=len(PM_MEMBER_STAGES),
        reference=" ".join(str(k) for k in PM.get("s2_reference_members", [])),
        code=code_version("studies", "post"),
        kept_json=os.path.join("records", "paper_match", "reports", "held_out.json"),  # a report, derived from kept records
        kept_markdown=os.path.join("docs", "paper_match", "held_out.md"),
    threads: 1
    log:
        logfile("paper_match", "held_out.log"),
    benchmark:
        benchfile("paper_match", "held_out.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study paper-match-held-out --table {input.table} --candidates {params.candidates}"
        " --members {params.members} --reference-members {params.reference} --summaries {input.summaries}"
        " --records {input.records}"
        " -o {output.json} --markdown {output.markdown} > {log} 2>&1"
        " && cdem study keep {output.json} {params.kept_json} && cdem study keep {output.markdown} {params.kept_markdown}"


rule paper_match_crosscheck_winner:
    # section 5's fragment-definition cross-check (a report, not a selection criterion):
    # the S2 winner's runs on every member at every velocity, both connectivity rules
    # against the kinematic fragments; waits for the committed winner like the held-out
    # checks; its markdown is kept under docs/paper_match/, its data under records/paper_match/
    input:
        lambda wildcards: [path for _, path in pm_winner_crosschecks()],
    output:
        markdown=PM_CROSSCHECK_WINNER,
    params:
        labels=lambda wildcards: " ".join(member for member, _ in pm_winner_crosschecks()),
        kept=PM_CROSSCHECK_WINNER_KEPT,
        code=code_version("post"),
    threads: 1
    log:
        logfile("paper_match", "crosscheck_winner.log"),
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem fragments-crosscheck-report {input} --labels {params.labels} -o {output.markdown} > {log} 2>&1"
        " && cdem study keep {output.markdown} {params.kept}"


rule paper_match_targets:
    # the paper's statements (the issue's "done when" table) on the ensemble mean of the S2
    # winner's members at all six velocities, with the members' spread; a report derived
    # from the kept records like the held-out checks, kept under records/paper_match/reports/
    input:
        pm_winner_summaries,
    output:
        markdown=PM_TARGETS_MARKDOWN,
        json=PM_TARGETS_JSON,
    params:
        title=lambda wildcards: f"The paper's statements: {pm_held_out_candidates()[0].name} at the paper mesh",
        kept_markdown=os.path.join("docs", "paper_match", "paper_targets.md"),
        kept_json=os.path.join("records", "paper_match", "reports", "paper_targets.json"),
        code=code_version("studies", "post"),
    threads: 1
    log:
        logfile("paper_match", "paper_targets.log"),
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study paper-targets --summaries {input} --title {params.title:q} -o {output.markdown}"
        " --json {output.json} > {log} 2>&1"
        " && cdem study keep {output.markdown} {params.kept_markdown} && cdem study keep {output.json} {params.kept_json}"


rule paper_match_refinement:
    # the refinement check (Amendment 2.3): the three refinement stages' tables side by side
    # with the peak-strength gains of their runs; its CSV is kept under records/paper_match/,
    # its markdown under docs/paper_match/
    input:
        unpack(pm_refinement_inputs),
    output:
        table=PM_REFINEMENT,
        csv=PM_REFINEMENT_CSV,
        markdown=PM_REFINEMENT_MARKDOWN,
    params:
        code=code_version("studies"),
        kept_csv=os.path.join("records", "paper_match", "reports", "refinement.csv"),  # a report, derived from kept records
        kept_markdown=os.path.join("docs", "paper_match", "refinement.md"),
    threads: 1
    log:
        logfile("paper_match", "refinement.log"),
    benchmark:
        benchfile("paper_match", "refinement.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study paper-match-refinement --tables {input.tables} --records {input.records}"
        " -o {output.table} --csv {output.csv} --markdown {output.markdown} > {log} 2>&1"
        " && cdem study keep {output.csv} {params.kept_csv} && cdem study keep {output.markdown} {params.kept_markdown}"


rule paper_match_warmup:
    # compiles the kernels that only non-default factor levels reach (the rate-measure
    # kernel, the block mean velocity of local_relative) once, before the runs read the
    # numba cache side by side (see mesh.smk, warm_numba)
    input:
        mesh=WARM_MESH,
        numba_cache=WARM_RUN,
    output:
        run=PM_WARM,
    params:
        duration=WORKFLOW["warmup_duration"],
        code=code_version("sim"),
    threads: 1
    log:
        logfile("paper_match", "warmup.log"),
    benchmark:
        benchfile("paper_match", "warmup.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} cdem run --mesh {input.mesh} --velocity 50 --no-cache"
        " --set numerics.strain_rate_measure=face --set numerics.strain_rate_memory=max"
        " --set numerics.damping=local_relative"
        " --set scene.duration={params.duration} --set scene.output_interval={params.duration}"
        " --threads {threads} --quiet -o {output.run} > {log} 2>&1"


rule paper_match_mesh:
    input:
        cfg=MESH_CONFIG,
    output:
        mesh=PM_MESH,
    params:
        sets=lambda wildcards: PM_STAGE_SETS[wildcards.stage],
        code=code_version("mesh"),
    threads: 1
    log:
        logfile("paper_match", "{stage}", "mesh.log"),
    benchmark:
        benchfile("paper_match", "{stage}", "mesh.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem mesh --config {input.cfg} {params.sets} -o {output.mesh} > {log} 2>&1"


checkpoint paper_match_a3:
    # gate A3 (Amendment 1.2): the rigid-rotation objectivity test of every rate measure;
    # a failing case is recorded in the XML (the job itself succeeds)
    input:
        test="tests/test_rate_measures.py",
    output:
        xml=PM_S1A_A3,
    params:
        case="test_measures_are_zero_in_rigid_rotation",
        kept=PM_S1A_A3_KEPT,
        code=code_version("sim"),
    threads: 1
    log:
        logfile("paper_match", "s1a", "a3.log"),
    benchmark:
        benchfile("paper_match", "s1a", "a3.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "( python -m pytest -q -p no:cacheprovider '{input.test}::{params.case}' --junitxml={output.xml}"
        " > {log} 2>&1 || test -s {output.xml} ) && cdem study keep {output.xml} {params.kept}"


checkpoint paper_match_gate:
    # gate A4 (section 3.1, Amendment 1.2) of one damping level, on the S1a mesh
    input:
        cfg=MESH_CONFIG,
        mesh=PM_S1A_MESH,
        numba_cache=PM_WARM,
    output:
        gate=PM_S1A_GATE,
    params:
        sets=PM_MESH_SET,
        damping=lambda wildcards: PM_LEVELS[wildcards.level].damping,
        local_damping=lambda wildcards: repr(PM_LEVELS[wildcards.level].local_damping),
        gate=" ".join(f"--{k.replace('_', '-')} {v!r}" for k, v in PM_GATE.items()),
        kept=lambda wildcards: PM_S1A_GATE_KEPT.format(level=wildcards.level),
        code=code_version("sim", "studies"),
    threads: PM["threads_per_run"]
    log:
        logfile("paper_match", "s1a", "gates", "{level}.log"),
    benchmark:
        benchfile("paper_match", "s1a", "gates", "{level}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} cdem study paper-match-gate --config {input.cfg} {params.sets}"
        " --mesh {input.mesh} --damping {params.damping} --local-damping {params.local_damping}"
        " {params.gate} --threads {threads} -o {output.gate} > {log} 2>&1"
        " && cdem study keep {output.gate} {params.kept}"


rule paper_match_run:
    input:
        cfg=RUN_CONFIG,
        mesh=PM_MESH,
        numba_cache=PM_WARM,
    output:
        run=PM_RUN,
        status=PM_STATUS,
    params:
        velocity=lambda wildcards: PM_VELOCITIES[wildcards.velocity],
        sets=pm_run_sets,
        checkpoint_file=lambda wildcards, output: str(cdem.io.checkpoint_path(output.run)),
        code=code_version("sim"),
    priority: resume_first(PM_RUN)  # a run with a checkpoint is resumed first
    threads: PM["threads_per_run"]
    log:
        logfile("paper_match", "{stage}", "runs", "{setting}", "v{velocity}.log"),
    benchmark:
        benchfile("paper_match", "{stage}", "runs", "{setting}", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        # a diverged run (A2) leaves an empty run file and says so in its status JSON
        "( NUMBA_NUM_THREADS={threads} cdem run --config {input.cfg} {params.sets} --mesh {input.mesh}"
        " --velocity {params.velocity} --threads {threads} --quiet -o {output.run} > {log} 2>&1"
        " || ( grep -q 'run diverged' {log} && : > {output.run} && rm -f '{params.checkpoint_file}' ) )"
        " && cdem study paper-match-status --setting {wildcards.setting} --velocity {params.velocity}"
        " --run {output.run} --log {log} -o {output.status} 2>> {log}"


rule paper_match_fragments:
    input:
        run=PM_RUN,
    output:
        fragments=PM_FRAGMENTS,
    params:
        code=code_version("post"),
    priority: 50  # as soon as its run has finished: a record is what a session keeps
    threads: 1
    log:
        logfile("paper_match", "{stage}", "fragments", "{setting}", "{rule}", "v{velocity}.log"),
    benchmark:
        benchfile("paper_match", "{stage}", "fragments", "{setting}", "{rule}", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "if [ -s {input.run} ]; then"
        " cdem fragments {input.run} --rule {wildcards.rule} -o {output.fragments} > {log} 2>&1;"
        " else : > {output.fragments}; echo 'run diverged: empty placeholder' > {log}; fi"


rule paper_match_record:
    # the compact record of one run (Amendment 2.4), kept as a copy under records/paper_match/ (commit it)
    input:
        unpack(pm_record_inputs),
    output:
        record=PM_RECORD,
    params:
        rules=" ".join(_pm.FRAGMENT_RULES),
        kept=lambda wildcards: PM_KEPT.format(**wildcards),
        code=code_version("post", "studies"),
    priority: 50  # as soon as its run has finished: a record is what a session keeps
    threads: 1
    log:
        logfile("paper_match", "{stage}", "records", "{setting}", "v{velocity}.log"),
    benchmark:
        benchfile("paper_match", "{stage}", "records", "{setting}", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study record --run {input.run} --fragments {input.fragments} --rules {params.rules}"
        " --status {input.status} --key stage={wildcards.stage} --key setting={wildcards.setting}"
        " --key velocity={wildcards.velocity} -o {output.record} > {log} 2>&1"
        " && cdem study keep {output.record} {params.kept}"


rule paper_match_crosscheck:
    # a paper-mesh run's fragments under both connectivity rules and the kinematic
    # definition (about 30 kB), kept under records/paper_match/ (commit it); empty for a diverged run
    input:
        run=PM_RUN,
    output:
        crosscheck=PM_CROSSCHECK,
    params:
        kept=lambda wildcards: PM_CROSSCHECK_KEPT.format(**wildcards),
        code=code_version("post"),
    priority: 50
    threads: 1
    log:
        logfile("paper_match", "{stage}", "crosscheck", "{setting}", "v{velocity}.log"),
    conda:
        "../envs/cdem.yaml"
    shell:
        "( if [ -s {input.run} ]; then cdem fragments-crosscheck {input.run} -o {output.crosscheck};"
        " else : > {output.crosscheck}; fi ) > {log} 2>&1 && cdem study keep {output.crosscheck} {params.kept}"


rule paper_match_reuse:
    # an S2 member's (S1b's) record from the kept record of the same run in a stage of
    # s2_reuse (s1b_reuse), checked against the stage's mesh, numerics and setting; its
    # origin kept in record_reused_from; kept like a record of the stage's own run
    wildcard_constraints:
        stage=f"{_pm.S2_MEMBER_PREFIX}[0-9]+|s1b",
    input:
        unpack(pm_reuse_inputs),
    output:
        record=PM_REUSED,
    params:
        expect=pm_reuse_expect,
        kept=lambda wildcards: PM_KEPT.format(**wildcards),
        code=code_version("studies"),
    priority: 50
    threads: 1
    log:
        logfile("paper_match", "{stage}", "reused", "{setting}", "v{velocity}.log"),
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study record-reuse --record {input.record} --stage {wildcards.stage} {params.expect}"
        " -o {output.record} > {log} 2>&1 && cdem study keep {output.record} {params.kept}"


rule paper_match_summary:
    # the summary of one candidate (setting x rule) rebuilt from its runs' records; empty
    # when a run diverged
    input:
        records=pm_records_of,
    output:
        summary=PM_SUMMARY,
    params:
        expect=pm_expect,
        code=code_version("post", "studies"),
    threads: 1
    log:
        logfile("paper_match", "{stage}", "summaries", "{setting}", "{rule}.log"),
    benchmark:
        benchfile("paper_match", "{stage}", "summaries", "{setting}", "{rule}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study records-summary --records {input.records} --rule {wildcards.rule} {params.expect}"
        " -o {output.summary} > {log} 2>&1"


use rule paper_match_summary as paper_match_held_out_summary with:
    # the same over every velocity the setting runs at (the held-out checks' input)
    input:
        records=pm_held_out_records_of,
    output:
        summary=PM_HELD_OUT_SUMMARY,
    params:
        expect=pm_held_out_expect,
        code=code_version("post", "studies"),
    log:
        logfile("paper_match", "{stage}", "held_out_summaries", "{setting}", "{rule}.log"),
    benchmark:
        benchfile("paper_match", "{stage}", "held_out_summaries", "{setting}", "{rule}.tsv")


checkpoint paper_match_table:
    # a checkpoint: the next stage's candidates are read from this table (or its kept copy);
    # S2's table over its members is paper_match_s2_table
    wildcard_constraints:
        stage=_pm.STAGE_PATTERN,
    input:
        unpack(pm_gate_inputs),
        study=PM_CONFIG_FILE,
        today=PM_TODAY_FILE,
        summaries=pm_summaries,
        status=pm_statuses,
    output:
        table=PM_TABLE,
        csv=PM_CSV,
        markdown=PM_MARKDOWN,
    params:
        candidates=lambda wildcards: " ".join(c.name for c in pm_candidates(wildcards.stage)),
        kept=lambda wildcards: PM_TABLE_KEPT.format(stage=wildcards.stage),
        code=code_version("studies", "post"),
    threads: 1
    log:
        logfile("paper_match", "{stage}", "table.log"),
    benchmark:
        benchfile("paper_match", "{stage}", "table.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study paper-match --study {input.study} --stage {wildcards.stage} --today {input.today}"
        " --a3 {input.a3} --gates {input.gates} --candidates {params.candidates} --summaries {input.summaries}"
        " --status {input.status} -o {output.table} --csv {output.csv} --markdown {output.markdown}"
        " > {log} 2>&1 && cdem study keep --refuse-different {output.csv} {params.kept}"
