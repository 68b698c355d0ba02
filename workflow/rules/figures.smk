# Figs. 6-12 (MODEL.md section 7), read from the datasets only.


rule figures:
    input:
        summary=SUMMARY,
        runs=ALL_RUNS,
        fragments=ALL_FRAGMENTS,
    output:
        FIGURES,
    params:
        outdir=lambda wildcards, output: os.path.dirname(output[0]),
        code=code_version("plot"),
    log:
        logfile("figures.log"),
    benchmark:
        benchfile("figures.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem figures --summary {input.summary} --runs {input.runs}"
        " --fragments {input.fragments} --outdir {params.outdir} > {log} 2>&1"
