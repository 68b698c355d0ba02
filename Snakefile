# Entry point: `snakemake --cores 2` (or plain `snakemake`: the default profile
# profiles/default/ sets the cores).  The rules are in workflow/; see
# workflow/README.md.  `all` is defined here because an included Snakefile
# cannot set the default target.

include: "workflow/Snakefile"


report: "workflow/report/workflow.rst"


localrules:
    all,


rule all:
    default_target: True
    input:
        STUDY_CONFIG,
        SUMMARY,
        SUMMARY_TABLE,
        FIGURES,
        ALL_FIG3D,
