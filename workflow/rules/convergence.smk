# Speed against accuracy (docs/convergence.md): `snakemake convergence --cores 2`.
# One impact over mesh resolutions, spring stiffness factors and time-step
# factors (config/convergence.yaml); wall time and errors against the finest run
# (and Hertz for the elastic case), the Pareto front and the cheapest setting
# within tolerance.  Not part of `all`.  Results, docs: docs/convergence.md.

import cdem.studies.convergence
import cdem.studies.stability

CONV = cdem.studies.convergence.load_convergence_config("config/convergence.yaml")
CONV_CASES = cdem.studies.convergence.convergence_cases(CONV)
CONV_REFERENCE = cdem.studies.convergence.reference_case(CONV)
CONV_RES = CONV["results"] or res("convergence")
CONV_CASE_REGEX = "|".join(re.escape(name) for name in CONV_CASES)
CONV_TETS_REGEX = "|".join(str(c["target_tets"]) for c in CONV_CASES.values())
CONV_FRACTURE_CASES = [name for name, c in CONV_CASES.items() if c["fracture"]]
CONV_OUTPUTS = expand(
    os.path.join(CONV_RES, "{name}.{ext}"),
    name=["convergence_table"],
    ext=["nc", "csv"],
) + expand(
    os.path.join(CONV_RES, "figures", "{name}.{ext}"),
    name=["convergence_error_vs_wall_time", "convergence_cohesive_zone"],
    ext=["png", "pdf"],
)


localrules:
    convergence,
    convergence_config,
    convergence_study,


rule convergence:
    input:
        CONV_OUTPUTS,


rule convergence_config:
    output:
        cfg=os.path.join(CONV_RES, "config", "base.yaml"),
    params:
        cfg=mesh_config_json(),
    log:
        os.path.join(CONV_RES, "logs", "config.log"),
    benchmark:
        os.path.join(CONV_RES, "benchmarks", "config.tsv")
    run:
        write_config_file(params.cfg, output.cfg, log[0])


rule convergence_study:
    output:
        study=os.path.join(CONV_RES, "config", "study.json"),
    params:
        study=json.dumps(
            {"study": CONV, "cases": CONV_CASES, "reference": CONV_REFERENCE, "base": json.loads(mesh_config_json())},
            sort_keys=True,
        ),
    log:
        os.path.join(CONV_RES, "logs", "study.log"),
    benchmark:
        os.path.join(CONV_RES, "benchmarks", "study.tsv")
    run:
        write_config_file(params.study, output.study, log[0])


rule convergence_mesh:
    input:
        cfg=os.path.join(CONV_RES, "config", "base.yaml"),
    output:
        mesh=os.path.join(CONV_RES, "mesh", "t{tets}.nc"),
    wildcard_constraints:
        tets=CONV_TETS_REGEX,
    params:
        code=code_version("mesh"),
    log:
        os.path.join(CONV_RES, "logs", "mesh", "t{tets}.log"),
    benchmark:
        os.path.join(CONV_RES, "benchmarks", "mesh", "t{tets}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem mesh --config {input.cfg} --set mesh.target_tets={wildcards.tets} -o {output.mesh} > {log} 2>&1"


# Compiles the kernels once (fracture on and off) with a tiny run, before the
# study runs read the numba cache (see mesh.smk: concurrent cache writes have
# crashed numba).  Own warm-up, so the study does not wait on the default study.
rule convergence_warm:
    output:
        mesh=os.path.join(CONV_RES, "warmup", "mesh.nc"),
        run=os.path.join(CONV_RES, "warmup", "elastic.nc"),
    params:
        code=code_version("sim", "mesh"),
    threads: 1
    log:
        os.path.join(CONV_RES, "logs", "warm.log"),
    benchmark:
        os.path.join(CONV_RES, "benchmarks", "warm.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "(cdem mesh -o {output.mesh} --set mesh.element_size=0.004"
        " && for fracture in true false; do NUMBA_NUM_THREADS={threads} cdem run --mesh {output.mesh} --no-cache"
        " --velocity 50 --set numerics.fracture=$fracture --set scene.duration=2e-7"
        " --set scene.output_interval=2e-7 --threads {threads} --quiet -o {output.run} || exit 1; done)"
        " > {log} 2>&1"


rule convergence_run:
    input:
        cfg=os.path.join(CONV_RES, "config", "base.yaml"),
        mesh=lambda wc: os.path.join(CONV_RES, "mesh", f"t{CONV_CASES[wc.case]['target_tets']}.nc"),
        warm=os.path.join(CONV_RES, "warmup", "elastic.nc"),
    output:
        run=os.path.join(CONV_RES, "runs", "{case}.nc"),
    wildcard_constraints:
        case=CONV_CASE_REGEX,
    params:
        velocity=lambda wc: CONV_CASES[wc.case]["velocity"],
        tets=lambda wc: CONV_CASES[wc.case]["target_tets"],
        alpha=lambda wc: CONV_CASES[wc.case]["spring_stiffness_factor"],
        factor=lambda wc: CONV_CASES[wc.case]["time_step_factor"],
        fracture=lambda wc: "true" if CONV_CASES[wc.case]["fracture"] else "false",
        gft=lambda wc: CDEM_CONFIG["material"]["tensile_fracture_energy"] * CONV_CASES[wc.case]["fracture_energy_factor"],
        gfs=lambda wc: CDEM_CONFIG["material"]["shear_fracture_energy"] * CONV_CASES[wc.case]["fracture_energy_factor"],
        duration=CONV["duration"],
        interval=CONV["output_interval"],
        code=code_version("sim"),
    priority: resume_first(os.path.join(CONV_RES, "runs", "{case}.nc"))  # a run with a checkpoint is resumed first
    threads: int(CONV["threads_per_run"])
    log:
        os.path.join(CONV_RES, "logs", "runs", "{case}.log"),
    benchmark:
        os.path.join(CONV_RES, "benchmarks", "runs", "{case}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} cdem run --config {input.cfg} --mesh {input.mesh}"
        " --velocity {params.velocity} --set mesh.target_tets={params.tets}"
        " --set scene.duration={params.duration} --set scene.output_interval={params.interval}"
        " --set numerics.spring_stiffness_factor={params.alpha} --set numerics.time_step_factor={params.factor}"
        " --set numerics.fracture={params.fracture} --set material.tensile_fracture_energy={params.gft}"
        " --set material.shear_fracture_energy={params.gfs} --threads {threads} -o {output.run} > {log} 2>&1"


rule convergence_fragments:
    input:
        run=os.path.join(CONV_RES, "runs", "{case}.nc"),
    output:
        fragments=os.path.join(CONV_RES, "fragments", "{case}.nc"),
    wildcard_constraints:
        case=CONV_CASE_REGEX,
    params:
        code=code_version("post"),
        rule=FRAGMENT_RULE,
    log:
        os.path.join(CONV_RES, "logs", "fragments", "{case}.log"),
    benchmark:
        os.path.join(CONV_RES, "benchmarks", "fragments", "{case}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem fragments {input.run} --rule {params.rule} -o {output.fragments} > {log} 2>&1"


rule convergence_table:
    input:
        study=os.path.join(CONV_RES, "config", "study.json"),
        runs=expand(os.path.join(CONV_RES, "runs", "{case}.nc"), case=list(CONV_CASES)),
        fragments=expand(os.path.join(CONV_RES, "fragments", "{case}.nc"), case=CONV_FRACTURE_CASES),
    output:
        table=CONV_OUTPUTS[0],
        csv=CONV_OUTPUTS[1],
        figures=CONV_OUTPUTS[2:],
    params:
        code=code_version("studies", "post", "plot"),
    log:
        os.path.join(CONV_RES, "logs", "table.log"),
    benchmark:
        os.path.join(CONV_RES, "benchmarks", "table.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study convergence --study {input.study} --runs {input.runs}"
        " --fragments {input.fragments} --table {output.table} --csv {output.csv}"
        " --figures {output.figures} > {log} 2>&1"
