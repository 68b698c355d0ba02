# The config files the cdem commands read (see common.smk: one per consumer,
# rewritten only when their content, the param, changes).


rule study_config:
    output:
        cfg=STUDY_CONFIG,
    params:
        cfg=study_config_json(),
    log:
        logfile("config", "study.log"),
    benchmark:
        benchfile("config", "study.tsv")
    run:
        write_config_file(params.cfg, output.cfg, log[0])


rule mesh_config:
    output:
        cfg=MESH_CONFIG,
    params:
        cfg=mesh_config_json(),
    log:
        logfile("config", "mesh.log"),
    benchmark:
        benchfile("config", "mesh.tsv")
    run:
        write_config_file(params.cfg, output.cfg, log[0])


rule run_config:
    output:
        cfg=RUN_CONFIG,
    params:
        cfg=run_config_json,
    log:
        logfile("config", "v{velocity}.log"),
    benchmark:
        benchfile("config", "v{velocity}.tsv")
    run:
        write_config_file(params.cfg, output.cfg, log[0])
