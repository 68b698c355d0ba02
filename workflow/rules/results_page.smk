# docs/results.md from the kept records (cdem.studies.results_page):
#   snakemake results_page --cores 1
# It reads only committed records, so it runs after a study's records are kept (or on a
# fresh clone); tests/test_results_page.py fails while the committed page is stale.

import cdem.studies.results_page as _results_page

RESULTS_PAGE_INPUTS = [
    p
    for p in (
        "records/default/summary.csv",
        "records/default/summary.nc",
        "records/paper/summary.csv",
        "records/paper_match/reports/paper_targets.json",
        "records/paper_match/reports/held_out.json",
        os.path.join("records", _results_page.CONVERGENCE_TABLE),
        "records/fragmentation/reports/table.csv",
        "records/fragmentation/reports/sphere_table.csv",
        "records/fragmentation/reports/long_bar_table.csv",
    )
    if os.path.exists(p)
]


localrules:
    results_page,


rule results_page:
    input:
        RESULTS_PAGE_INPUTS,
    output:
        page="docs/results.md",
        chart=os.path.join("docs", "img", _results_page.CONVERGENCE_FIGURE),
    params:
        code=code_version("studies"),
    log:
        logfile("results_page.log"),
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem records results -o {output.page} --figures docs/img > {log} 2>&1"
