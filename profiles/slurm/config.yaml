# SLURM cluster profile (Snakemake >= 8 executor plugin):
#   pip install snakemake-executor-plugin-slurm
#   snakemake --workflow-profile profiles/slurm [--configfile config/paper.yaml]
# (--workflow-profile, not --profile: it replaces profiles/default, whose
# `cores: 2` would otherwise also cap the threads of every SLURM job).
# Set the account and partition of your cluster below (or on the command line:
# --default-resources slurm_account=ACC slurm_partition=PART).  Run it from a
# login node of a cluster whose compute nodes share this checkout's filesystem
# and Python environment (`pip install -e .` on shared storage), or add
# `software-deployment-method: conda` to build workflow/envs/cdem.yaml there.
executor: slurm
jobs: 12                      # concurrent SLURM jobs
latency-wait: 60              # shared filesystems can be slow to show outputs
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
default-resources:
  slurm_account: "CHANGE_ME"
  slurm_partition: "CHANGE_ME"
  runtime: 30                 # minutes
  mem_mb: 2000
set-threads:
  simulate: 4                 # numba threads per run (two threads pay off above ~10k tets)
set-resources:
  simulate:
    runtime: 240              # the paper resolution (79,901 tets) needs the most
    mem_mb: 8000
  mesh:
    mem_mb: 4000
