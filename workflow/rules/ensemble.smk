# Mesh ensemble ("scatter of the answer", docs/model_needs.md): the study on meshes that
# differ only by mesh.seed (config/ensemble.yaml), a summary per member, the
# ensemble dataset over (seed, impact_velocity) and Figs. 7, 10, 11 with
# mean +- std bands under <results>/ensemble/.  Not part of `rule all`:
#   snakemake ensemble --cores 2
# Each rule carries the code version of the parts it depends on (common.smk):
# editing figures or diagnostics reruns no run.

import cdem.plot.studies
import cdem.studies.ensemble
import cdem.studies.model_study

ENSEMBLE_CONFIG_FILE = "config/ensemble.yaml"
ENSEMBLE = cdem.studies.ensemble.load_ensemble_config(ENSEMBLE_CONFIG_FILE, list(VELOCITIES.values()))
ENSEMBLE_SEEDS = [str(s) for s in ENSEMBLE["seeds"]]
ENSEMBLE_VELOCITIES = {velocity_label(v): v for v in ENSEMBLE["velocities"]}
ENSEMBLE_SET = cdem.studies.ensemble.set_args(ENSEMBLE["set"])

ENSEMBLE_MESH = res("ensemble", "seed{seed}", "mesh.nc")
ENSEMBLE_RUN = res("ensemble", "seed{seed}", "runs", "v{velocity}.nc")
ENSEMBLE_FRAGMENTS = res("ensemble", "seed{seed}", "fragments", "v{velocity}.nc")
ENSEMBLE_MEMBER = res("ensemble", "seed{seed}", "summary.nc")
ENSEMBLE_SUMMARY = res("ensemble", "summary.nc")
ENSEMBLE_TABLE = res("ensemble", "summary.csv")
ENSEMBLE_FIGURES = expand(
    res("ensemble", "figures", "{name}.{ext}"),
    name=cdem.plot.studies.ENSEMBLE_FIGURE_NAMES,
    ext=FIGURE_FORMATS,
)


wildcard_constraints:
    seed=r"[0-9]+",


rule ensemble:
    input:
        ENSEMBLE_SUMMARY,
        ENSEMBLE_TABLE,
        ENSEMBLE_FIGURES,


rule ensemble_mesh:
    input:
        cfg=MESH_CONFIG,
    output:
        mesh=ENSEMBLE_MESH,
    params:
        sets=ENSEMBLE_SET,
        code=code_version("mesh"),
    log:
        logfile("ensemble", "seed{seed}", "mesh.log"),
    benchmark:
        benchfile("ensemble", "seed{seed}", "mesh.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem mesh --config {input.cfg} --set mesh.seed={wildcards.seed} {params.sets}"
        " -o {output.mesh} > {log} 2>&1"


rule ensemble_simulate:
    input:
        cfg=RUN_CONFIG,
        mesh=ENSEMBLE_MESH,
        numba_cache=WARM_RUN,
    output:
        run=ENSEMBLE_RUN,
    params:
        velocity=lambda wildcards: ENSEMBLE_VELOCITIES[wildcards.velocity],
        sets=ENSEMBLE_SET,
        code=code_version("sim"),
    priority: resume_first(ENSEMBLE_RUN)  # a run with a checkpoint is resumed first
    threads: THREADS
    log:
        logfile("ensemble", "seed{seed}", "simulate", "v{velocity}.log"),
    benchmark:
        benchfile("ensemble", "seed{seed}", "simulate", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} cdem run --config {input.cfg}"
        " --set mesh.seed={wildcards.seed} {params.sets} --mesh {input.mesh}"
        " --velocity {params.velocity} --threads {threads} --quiet -o {output.run} > {log} 2>&1"


rule ensemble_fragments:
    input:
        run=ENSEMBLE_RUN,
    output:
        fragments=ENSEMBLE_FRAGMENTS,
    params:
        code=code_version("post"),
        rule=FRAGMENT_RULE,
    log:
        logfile("ensemble", "seed{seed}", "fragments", "v{velocity}.log"),
    benchmark:
        benchfile("ensemble", "seed{seed}", "fragments", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem fragments {input.run} --rule {params.rule} -o {output.fragments} > {log} 2>&1"


rule ensemble_member:
    input:
        runs=expand(ENSEMBLE_RUN, velocity=list(ENSEMBLE_VELOCITIES), allow_missing=True),
        fragments=expand(ENSEMBLE_FRAGMENTS, velocity=list(ENSEMBLE_VELOCITIES), allow_missing=True),
    output:
        summary=ENSEMBLE_MEMBER,
    params:
        code=code_version("post"),
    log:
        logfile("ensemble", "seed{seed}", "summary.log"),
    benchmark:
        benchfile("ensemble", "seed{seed}", "summary.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        # config keys added to cdem after a run was written are filled with
        # their defaults by cdem summary (cdem.post.summary)
        "cdem summary --runs {input.runs} --fragments {input.fragments}"
        " -o {output.summary} > {log} 2>&1"


rule ensemble_summary:
    input:
        members=expand(ENSEMBLE_MEMBER, seed=ENSEMBLE_SEEDS),
    output:
        summary=ENSEMBLE_SUMMARY,
        table=ENSEMBLE_TABLE,
    params:
        seeds=" ".join(ENSEMBLE_SEEDS),
        spread=ENSEMBLE["spread"],
        code=code_version("studies"),
    log:
        logfile("ensemble", "summary.log"),
    benchmark:
        benchfile("ensemble", "summary.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study ensemble --members {input.members} --seeds {params.seeds}"
        " --spread {params.spread} -o {output.summary} --csv {output.table} > {log} 2>&1"


rule ensemble_figures:
    input:
        summary=ENSEMBLE_SUMMARY,
    output:
        ENSEMBLE_FIGURES,
    params:
        outdir=lambda wildcards, output: os.path.dirname(output[0]),
        code=code_version("plot", "studies"),
    log:
        logfile("ensemble", "figures.log"),
    benchmark:
        benchfile("ensemble", "figures.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study ensemble-figures --ensemble {input.summary} --outdir {params.outdir}"
        " > {log} 2>&1"
