# "Model no more than a scene needs" (the model study, docs/model_needs.md): at the
# highest velocity, each variant of config/model_study.yaml switches one piece
# of the model (objective stress update, damping, rate law) on the ensemble's
# meshes; every run (baseline = the ensemble member's own run) gets the
# interpenetration diagnostic of blocks that were never neighbours
# (cdem.post.diagnostics).  Table, dataset and figure under <results>/model_study/:
#   snakemake model_study --cores 2


MODEL_STUDY = cdem.studies.model_study.load_model_study_config("config/model_study.yaml", ENSEMBLE["seeds"])
MODEL_VELOCITY = velocity_label(MODEL_STUDY["velocity"])
MODEL_SEEDS = [str(s) for s in MODEL_STUDY["seeds"]]
MODEL_VARIANTS = MODEL_STUDY["variants"]
MODEL_VARIANT_SETS = {name: cdem.studies.ensemble.set_args(s) for name, s in MODEL_VARIANTS.items()}
MODEL_VARIANT_REGEX = "|".join(re.escape(name) for name in MODEL_VARIANTS)

MODEL_RUN = res("model_study", "{variant}", "seed{seed}", "run.nc")
MODEL_FRAGMENTS = res("model_study", "{variant}", "seed{seed}", "fragments.nc")
MODEL_CONTACTS = res("model_study", "{variant}", "seed{seed}", "contacts.json")
MODEL_BASELINE_CONTACTS = res("model_study", "baseline", "seed{seed}", "contacts.json")
MODEL_SUMMARY = res("model_study", "model_study.nc")
MODEL_TABLE = res("model_study", "model_study.csv")
MODEL_FIGURES = expand(
    res("model_study", "figures", "{name}.{ext}"),
    name=cdem.plot.studies.MODEL_STUDY_FIGURE_NAMES,
    ext=FIGURE_FORMATS,
)
MODEL_SNAPSHOT_SEED = MODEL_SEEDS[0]
MODEL_SNAPSHOT_CONTACTS = res("model_study", "snapshots", "seed{seed}", "t{t_us}us.json")
MODEL_SNAPSHOT_TABLE = res("model_study", "contacts_vs_time.csv")
MODEL_LABELS = [f"baseline/{s}" for s in MODEL_SEEDS] + [
    f"{v}/{s}" for v in MODEL_VARIANTS for s in MODEL_SEEDS
]
MODEL_ALL_RUNS = [
    ENSEMBLE_RUN.format(seed=s, velocity=MODEL_VELOCITY) for s in MODEL_SEEDS
] + [MODEL_RUN.format(variant=v, seed=s) for v in MODEL_VARIANTS for s in MODEL_SEEDS]
MODEL_ALL_FRAGMENTS = [
    ENSEMBLE_FRAGMENTS.format(seed=s, velocity=MODEL_VELOCITY) for s in MODEL_SEEDS
] + [MODEL_FRAGMENTS.format(variant=v, seed=s) for v in MODEL_VARIANTS for s in MODEL_SEEDS]
MODEL_ALL_CONTACTS = [MODEL_BASELINE_CONTACTS.format(seed=s) for s in MODEL_SEEDS] + [
    MODEL_CONTACTS.format(variant=v, seed=s) for v in MODEL_VARIANTS for s in MODEL_SEEDS
]


rule model_study:
    input:
        MODEL_SUMMARY,
        MODEL_TABLE,
        MODEL_FIGURES,
        MODEL_SNAPSHOT_TABLE,


rule model_simulate:
    input:
        cfg=res("config", f"v{MODEL_VELOCITY}.yaml"),
        mesh=ENSEMBLE_MESH,
        numba_cache=WARM_RUN,
    output:
        run=MODEL_RUN,
    wildcard_constraints:
        variant=MODEL_VARIANT_REGEX,
    params:
        velocity=MODEL_STUDY["velocity"],
        sets=lambda wildcards: MODEL_VARIANT_SETS[wildcards.variant],
        ensemble_sets=ENSEMBLE_SET,
        code=code_version("sim"),
    priority: resume_first(MODEL_RUN)  # a run with a checkpoint is resumed first
    threads: THREADS
    log:
        logfile("model_study", "{variant}", "seed{seed}", "simulate.log"),
    benchmark:
        benchfile("model_study", "{variant}", "seed{seed}", "simulate.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} cdem run --config {input.cfg}"
        " --set mesh.seed={wildcards.seed} {params.ensemble_sets} {params.sets}"
        " --mesh {input.mesh} --velocity {params.velocity} --threads {threads} --quiet"
        " -o {output.run} > {log} 2>&1"


rule model_fragments:
    input:
        run=MODEL_RUN,
    output:
        fragments=MODEL_FRAGMENTS,
    wildcard_constraints:
        variant=MODEL_VARIANT_REGEX,
    params:
        code=code_version("post"),
        rule=FRAGMENT_RULE,
    log:
        logfile("model_study", "{variant}", "seed{seed}", "fragments.log"),
    benchmark:
        benchfile("model_study", "{variant}", "seed{seed}", "fragments.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem fragments {input.run} --rule {params.rule} -o {output.fragments} > {log} 2>&1"


rule model_contacts:
    input:
        run=MODEL_RUN,
    output:
        contacts=MODEL_CONTACTS,
    wildcard_constraints:
        variant=MODEL_VARIANT_REGEX,
    params:
        code=code_version("post"),
    log:
        logfile("model_study", "{variant}", "seed{seed}", "contacts.log"),
    benchmark:
        benchfile("model_study", "{variant}", "seed{seed}", "contacts.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem contacts {input.run} -o {output.contacts} > {log} 2>&1"


rule model_baseline_contacts:
    input:
        run=res("ensemble", "seed{seed}", "runs", f"v{MODEL_VELOCITY}.nc"),
    output:
        contacts=MODEL_BASELINE_CONTACTS,
    params:
        code=code_version("post"),
    log:
        logfile("model_study", "baseline", "seed{seed}", "contacts.log"),
    benchmark:
        benchfile("model_study", "baseline", "seed{seed}", "contacts.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem contacts {input.run} -o {output.contacts} > {log} 2>&1"


rule model_summary:
    input:
        runs=MODEL_ALL_RUNS,
        fragments=MODEL_ALL_FRAGMENTS,
        contacts=MODEL_ALL_CONTACTS,
        ensemble=ENSEMBLE_SUMMARY,
    output:
        summary=MODEL_SUMMARY,
        table=MODEL_TABLE,
        figures=MODEL_FIGURES,
    params:
        labels=" ".join(MODEL_LABELS),
        outdir=lambda wildcards, output: os.path.dirname(output.figures[0]),
        code=code_version("studies", "post", "plot"),
    log:
        logfile("model_study", "summary.log"),
    benchmark:
        benchfile("model_study", "summary.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study model --labels {params.labels} --runs {input.runs}"
        " --fragments {input.fragments} --contacts {input.contacts} --ensemble {input.ensemble}"
        " -o {output.summary} --csv {output.table} --outdir {params.outdir} > {log} 2>&1"


# (a) interpenetration against time: the baseline of the first seed rerun to
# shorter durations (the run files are temporary), plus the full-length run.


rule model_snapshots:
    input:
        expand(MODEL_SNAPSHOT_CONTACTS, seed=MODEL_SNAPSHOT_SEED, t_us=MODEL_STUDY["snapshots_us"]),
        MODEL_BASELINE_CONTACTS.format(seed=MODEL_SNAPSHOT_SEED),
    output:
        table=MODEL_SNAPSHOT_TABLE,
    params:
        code=code_version("studies"),
    log:
        logfile("model_study", "contacts_vs_time.log"),
    benchmark:
        benchfile("model_study", "contacts_vs_time.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study contacts-table {input} -o {output.table} > {log} 2>&1"


rule model_snapshot:
    input:
        cfg=res("config", f"v{MODEL_VELOCITY}.yaml"),
        mesh=ENSEMBLE_MESH,
        numba_cache=WARM_RUN,
    output:
        run=temp(res("model_study", "snapshots", "seed{seed}", "t{t_us}us.nc")),
        contacts=MODEL_SNAPSHOT_CONTACTS,
    wildcard_constraints:
        t_us=r"[0-9]+(\.[0-9]+)?",
    params:
        velocity=MODEL_STUDY["velocity"],
        duration=lambda wildcards: float(wildcards.t_us) * 1e-6,
        ensemble_sets=ENSEMBLE_SET,
        code=code_version("sim", "post"),
    threads: THREADS
    log:
        logfile("model_study", "snapshots", "seed{seed}", "t{t_us}us.log"),
    benchmark:
        benchfile("model_study", "snapshots", "seed{seed}", "t{t_us}us.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "(NUMBA_NUM_THREADS={threads} cdem run --config {input.cfg}"
        " --set mesh.seed={wildcards.seed} {params.ensemble_sets} --set scene.duration={params.duration}"
        " --mesh {input.mesh} --velocity {params.velocity} --threads {threads} --quiet"
        " -o {output.run} && cdem contacts {output.run} -o {output.contacts}) > {log} 2>&1"
