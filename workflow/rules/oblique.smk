# Oblique impact series (docs/oblique.md): the study at each angle of
# config/oblique.yaml (scene.impact_angle, from the plane's normal), on the study's
# mesh; per angle the runs, fragments, one summary and Figs. 7 and 12 against the
# study's normal runs, under <results>/oblique/a{angle}/.  Not part of `rule all`:
#   snakemake oblique --cores 2
# Helpers (config, paths, input functions): oblique_common.smk.


include: "oblique_common.smk"


wildcard_constraints:
    angle=r"[0-9]+(\.[0-9]+)?",


rule oblique:
    input:
        OBLIQUE_TARGETS,


rule oblique_simulate:
    input:
        cfg=RUN_CONFIG,
        mesh=MESH,
        numba_cache=WARM_RUN,
    output:
        run=OBLIQUE_RUN,
    params:
        velocity=lambda wildcards: OBLIQUE_VELOCITIES[wildcards.velocity],
        angle=lambda wildcards: OBLIQUE_ANGLES[wildcards.angle],
        sets=OBLIQUE_SET,
        code=code_version("sim"),
    priority: resume_first(OBLIQUE_RUN)  # a run with a checkpoint is resumed first
    threads: THREADS
    log:
        logfile("oblique", "a{angle}", "simulate", "v{velocity}.log"),
    benchmark:
        benchfile("oblique", "a{angle}", "simulate", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} cdem run --config {input.cfg}"
        " --set scene.impact_angle={params.angle} {params.sets} --mesh {input.mesh}"
        " --velocity {params.velocity} --threads {threads} --quiet -o {output.run} > {log} 2>&1"


rule oblique_fragments:
    input:
        run=OBLIQUE_RUN,
    output:
        fragments=OBLIQUE_FRAGMENTS,
    params:
        code=code_version("post"),
        rule=FRAGMENT_RULE,
    log:
        logfile("oblique", "a{angle}", "fragments", "v{velocity}.log"),
    benchmark:
        benchfile("oblique", "a{angle}", "fragments", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem fragments {input.run} --rule {params.rule} -o {output.fragments} > {log} 2>&1"


rule oblique_summary:
    input:
        runs=expand(OBLIQUE_RUN, velocity=list(OBLIQUE_VELOCITIES), allow_missing=True),
        fragments=expand(OBLIQUE_FRAGMENTS, velocity=list(OBLIQUE_VELOCITIES), allow_missing=True),
    output:
        summary=OBLIQUE_SUMMARY,
        table=OBLIQUE_TABLE,
    params:
        code=code_version("post"),
    log:
        logfile("oblique", "a{angle}", "summary.log"),
    benchmark:
        benchfile("oblique", "a{angle}", "summary.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem summary --runs {input.runs} --fragments {input.fragments}"
        " -o {output.summary} --csv {output.table} > {log} 2>&1"


rule oblique_figures:
    input:
        summary=OBLIQUE_SUMMARY,
        runs=expand(OBLIQUE_RUN, velocity=list(OBLIQUE_VELOCITIES), allow_missing=True),
        normal_summary=SUMMARY,
        normal_runs=oblique_normal_runs,
    output:
        expand(
            OBLIQUE_FIGURES,
            name=cdem.plot.studies.OBLIQUE_FIGURE_NAMES,
            ext=FIGURE_FORMATS,
            allow_missing=True,
        ),
    params:
        code=code_version("plot", "studies"),
    log:
        logfile("oblique", "a{angle}", "figures.log"),
    benchmark:
        benchfile("oblique", "a{angle}", "figures.tsv")
    run:
        make_oblique_figures(input, output, log[0])
