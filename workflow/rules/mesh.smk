# The sphere mesh shared by all runs, and the numba warm-up.
#
# numba cache: the kernels are compiled with cache=True into one cache next to
# the package sources, and two processes writing the same cache at once have
# crashed numba (issues #4807, #10128).  Rather than per-job NUMBA_CACHE_DIRs
# (every job would compile from scratch, ~tens of seconds each, and the cache
# would never be shared with interactive `cdem` use), warm_numba compiles
# everything once with a tiny run (default config, coarse mesh, a fraction of a
# microsecond) before any simulation starts; the simulations then only read the
# cache.  It reruns when the simulator's sources change, i.e. exactly when the
# cache is stale (the simulations rerun then anyway).  Kernels that only a
# non-default setting reaches would still compile in the simulation jobs.


rule warm_numba:
    output:
        mesh=WARM_MESH,
        run=WARM_RUN,
    params:
        element_size=WORKFLOW["warmup_element_size"],
        duration=WORKFLOW["warmup_duration"],
        code=code_version("sim", "mesh"),
    threads: 1
    log:
        logfile("warm_numba.log"),
    benchmark:
        benchfile("warm_numba.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "(cdem mesh -o {output.mesh} --set mesh.element_size={params.element_size}"
        " && NUMBA_NUM_THREADS={threads} cdem run --mesh {output.mesh} --velocity 50 --no-cache"
        " --set scene.duration={params.duration} --set scene.output_interval={params.duration}"
        " --threads {threads} -o {output.run}) > {log} 2>&1"


rule mesh:
    input:
        cfg=MESH_CONFIG,
    output:
        mesh=MESH,
    params:
        cfg=mesh_config_json(),
        code=code_version("mesh"),
    log:
        logfile("mesh.log"),
    benchmark:
        benchfile("mesh.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem mesh --config {input.cfg} -o {output.mesh} > {log} 2>&1"
