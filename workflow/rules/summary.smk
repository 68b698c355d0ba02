# One dataset over impact_velocity: D50, degrees, damage factors, energies.


rule summary:
    input:
        runs=ALL_RUNS,
        fragments=ALL_FRAGMENTS,
    output:
        summary=SUMMARY,
        table=report(SUMMARY_TABLE, caption="../report/summary_table.rst", category="Run table"),
    params:
        code=code_version("post"),
    log:
        logfile("summary.log"),
    benchmark:
        benchfile("summary.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem summary --runs {input.runs} --fragments {input.fragments}"
        " -o {output.summary} --csv {output.table} > {log} 2>&1"
