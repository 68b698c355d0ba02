# The paper's figures, read from the datasets only: Figs. 6-12 (MODEL.md
# section 7) from the summary, runs and fragments; Figs. 4-5 (fragments and a
# damage section, rendered headless) per velocity and side by side.  Every PNG
# is marked for `snakemake --report results/report.html` with its caption from
# workflow/report/.  The figures the paper does not have (the JKMRC breakage
# index, cdem.plot.figures.EXTRA_FIGURE_NAMES) come from the same rule, in their
# own report category.

EXTRA_CATEGORY = "Beyond the paper (JKMRC breakage index)"


rule figures:
    input:
        summary=SUMMARY,
        runs=ALL_RUNS,
        fragments=ALL_FRAGMENTS,
    output:
        [
            (
                report_figure(f, os.path.basename(f)[: -len(".png")], figure=os.path.basename(f)[3:5])
                if os.path.basename(f)[: -len(".png")] in cdem.plot.figures.PAPER_FIGURE_NAMES
                else report_figure(f, os.path.basename(f)[: -len(".png")], category=EXTRA_CATEGORY, figure="t10")
            )
            if f.endswith(".png")
            else f
            for f in FIGURES
        ],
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


rule figures_3d:
    input:
        run=RUN,
        fragments=FRAGMENTS,
    output:
        fig04=report_figure(FIG3D_RUN[0], "fig04_fragments_v", figure="04", velocity="{velocity} m/s"),
        fig05=report_figure(FIG3D_RUN[1], "fig05_damage_v", figure="05", velocity="{velocity} m/s"),
    params:
        outdir=lambda wildcards, output: os.path.dirname(output[0]),
        code=code_version("plot"),
    log:
        logfile("figures_3d", "v{velocity}.log"),
    benchmark:
        benchfile("figures_3d", "v{velocity}.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem figures3d --runs {input.run} --fragments {input.fragments} --labels {wildcards.velocity}"
        " --outdir {params.outdir} > {log} 2>&1"


rule figures_3d_panels:
    input:
        runs=ALL_RUNS,
        fragments=ALL_FRAGMENTS,
    output:
        fig04=report_figure(FIG3D_PANELS[0], "fig04_fragments", figure="04", velocity="all"),
        fig05=report_figure(FIG3D_PANELS[1], "fig05_damage", figure="05", velocity="all"),
    params:
        outdir=lambda wildcards, output: os.path.dirname(output[0]),
        labels=" ".join(VELOCITY_LABELS),
        code=code_version("plot"),
    log:
        logfile("figures_3d_panels.log"),
    benchmark:
        benchfile("figures_3d_panels.tsv")
    conda:
        "../envs/cdem.yaml"
    shell:
        "cdem figures3d --runs {input.runs} --fragments {input.fragments} --labels {params.labels}"
        " --outdir {params.outdir} --panels > {log} 2>&1"
