# Where the method fails (docs/convergence.md): `snakemake stability --cores 2`.
# A stability map over time-step factor x spring stiffness factor x velocity
# (config/stability.yaml): short runs at dt = factor x the solver's critical-step
# estimate (factors above 1 through the Python API with an explicit dt; the CLI
# refuses them by design), each classified by the solver's own blow-up
# detection.  Not part of `all`.  See docs/convergence.md.

import cdem.studies.convergence
import cdem.studies.stability

STAB = cdem.studies.stability.load_stability_config("config/stability.yaml")
STAB_CELLS = cdem.studies.stability.stability_cells(STAB)
STAB_RES = STAB["results"] or res("stability")
STAB_CELL_REGEX = "|".join(re.escape(name) for name in STAB_CELLS)
STAB_OUTPUTS = expand(os.path.join(STAB_RES, "stability_table.{ext}"), ext=["nc", "csv"]) + expand(
    os.path.join(STAB_RES, "figures", "stability_map.{ext}"), ext=["png", "pdf"]
)


localrules:
    stability,
    stability_config,


rule stability:
    input:
        STAB_OUTPUTS,


rule stability_config:
    output:
        cfg=os.path.join(STAB_RES, "config", "base.yaml"),
    params:
        cfg=mesh_config_json(),
    log:
        os.path.join(STAB_RES, "logs", "config.log"),
    benchmark:
        os.path.join(STAB_RES, "benchmarks", "config.tsv")
    run:
        write_config_file(params.cfg, output.cfg, log[0])


rule stability_mesh:
    input:
        cfg=os.path.join(STAB_RES, "config", "base.yaml"),
    output:
        mesh=os.path.join(STAB_RES, "mesh", "mesh.nc"),
    params:
        tets=STAB["target_tets"],
        code=code_version("mesh"),
    log:
        os.path.join(STAB_RES, "logs", "mesh.log"),
    benchmark:
        os.path.join(STAB_RES, "benchmarks", "mesh.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem mesh --config {input.cfg} --set mesh.target_tets={params.tets} -o {output.mesh} > {log} 2>&1"


# numba warm-up (compiles the kernels once before the cells run in parallel).
rule stability_warm:
    output:
        mesh=os.path.join(STAB_RES, "warmup", "mesh.nc"),
        run=os.path.join(STAB_RES, "warmup", "run.nc"),
    params:
        code=code_version("sim", "mesh"),
    threads: 1
    log:
        os.path.join(STAB_RES, "logs", "warm.log"),
    benchmark:
        os.path.join(STAB_RES, "benchmarks", "warm.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "(cdem mesh -o {output.mesh} --set mesh.element_size=0.004"
        " && NUMBA_NUM_THREADS={threads} cdem run --mesh {output.mesh} --velocity 50 --no-cache"
        " --set scene.duration=2e-7 --set scene.output_interval=2e-7 --threads {threads} --quiet"
        " -o {output.run}) > {log} 2>&1"


rule stability_cell:
    input:
        cfg=os.path.join(STAB_RES, "config", "base.yaml"),
        mesh=os.path.join(STAB_RES, "mesh", "mesh.nc"),
        numba_cache=os.path.join(STAB_RES, "warmup", "run.nc"),
    output:
        cell=os.path.join(STAB_RES, "cells", "{cell}.nc"),
    wildcard_constraints:
        cell=STAB_CELL_REGEX,
    params:
        alpha=lambda wc: STAB_CELLS[wc.cell]["spring_stiffness_factor"],
        velocity=lambda wc: STAB_CELLS[wc.cell]["velocity"],
        factors=" ".join(str(f) for f in STAB["time_step_factors"]),
        duration=STAB["duration"],
        interval=STAB["output_interval"],
        code=code_version("sim", "studies"),
    threads: int(STAB["threads_per_run"])
    log:
        os.path.join(STAB_RES, "logs", "cells", "{cell}.log"),
    benchmark:
        os.path.join(STAB_RES, "benchmarks", "cells", "{cell}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} cdem study stability-cell --config {input.cfg}"
        " --mesh {input.mesh} --spring-stiffness-factor {params.alpha} --velocity {params.velocity}"
        " --time-step-factors {params.factors} --duration {params.duration}"
        " --output-interval {params.interval} --threads {threads} -o {output.cell} > {log} 2>&1"


rule stability_table:
    input:
        cells=expand(os.path.join(STAB_RES, "cells", "{cell}.nc"), cell=list(STAB_CELLS)),
    output:
        table=STAB_OUTPUTS[0],
        csv=STAB_OUTPUTS[1],
        figures=STAB_OUTPUTS[2:],
    params:
        code=code_version("studies", "plot"),
    log:
        os.path.join(STAB_RES, "logs", "table.log"),
    benchmark:
        os.path.join(STAB_RES, "benchmarks", "table.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem study stability --cells {input.cells} --table {output.table} --csv {output.csv}"
        " --figures {output.figures} > {log} 2>&1"
