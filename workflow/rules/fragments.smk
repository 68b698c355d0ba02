# Fragments, grading curve and damage factors of each run.


rule fragments:
    input:
        run=RUN,
    output:
        fragments=FRAGMENTS,
    params:
        code=code_version("post"),
        rule=FRAGMENT_RULE,
    log:
        logfile("fragments", "v{velocity}.log"),
    benchmark:
        benchfile("fragments", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem fragments {input.run} --rule {params.rule} -o {output.fragments} > {log} 2>&1"
