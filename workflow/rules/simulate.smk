# One CDEM run per impact velocity: time histories and final state.


rule simulate:
    input:
        cfg=RUN_CONFIG,
        mesh=MESH,
        numba_cache=WARM_RUN,
    output:
        run=RUN,
    params:
        velocity=lambda wildcards: VELOCITIES[wildcards.velocity],
        cfg=run_config_json,
        code=code_version("sim"),
    priority: resume_first(RUN)  # a run with a checkpoint is resumed first
    threads: THREADS
    log:
        logfile("simulate", "v{velocity}.log"),
    benchmark:
        benchfile("simulate", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        # Snakemake sets OMP_NUM_THREADS etc. from threads, not numba's.
        "NUMBA_NUM_THREADS={threads} cdem run --config {input.cfg} --mesh {input.mesh}"
        " --velocity {params.velocity} --threads {threads} -o {output.run} > {log} 2>&1"
