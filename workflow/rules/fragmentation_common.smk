# Helpers of workflow/rules/fragmentation.smk (verification on dynamic fragmentation):
# its config, paths and input functions.  No rules in this file.

import cdem.studies.fragmentation as _fr

FR_CONFIG_FILE = "config/fragmentation.yaml"
FR = _fr.load_fragmentation_config(FR_CONFIG_FILE)
FR_RATES = {_fr.rate_label(r): r for r in FR["rates"]}
FR_RES = FR["results"] or res("fragmentation")  # fragmentation.results (null: <workflow.results>/fragmentation)

# the record of each point, written under results/ and kept as a copy under
# records/fragmentation/ (committed as batches finish): a kept copy stands for its
# point, so a fresh clone runs only the points not yet recorded (fr_records)
FR_RECORD = os.path.join(FR_RES, "records", "{frmodel}", "{benchmark}", "r{rate}", "c{cells}.csv")
FR_KEPT = os.path.join("records", "fragmentation", "{frmodel}", "{benchmark}", "r{rate}", "c{cells}.csv")
FR_TABLE = os.path.join(FR_RES, "table.csv")
FR_REPORT = os.path.join(FR_RES, "report.md")
FR_TABLE_KEPT = os.path.join("records", "fragmentation", "reports", "table.csv")
FR_REPORT_KEPT = os.path.join("docs", "fragmentation_verification", "report.md")


def fr_records(wildcards):
    """Every point's record: the kept copy where there is one (no job), else the job's."""
    paths = []
    for model, benchmark, rate, cells in _fr.points(FR):
        keys = dict(frmodel=model, benchmark=benchmark, rate=_fr.rate_label(rate), cells=str(cells))
        paths.append(kept_or(FR_KEPT.format(**keys), FR_RECORD.format(**keys)))
    return paths


# The sphere's refinement (fragmentation.sphere; cdem.studies.sphere_refinement): one mesh
# per (resolution, gmsh seed), one run per (model, mesh, velocity); the heavy run and
# fragments files are temporary, the compact record of each run is kept under
# records/fragmentation/sphere/ (commit it as batches finish: a kept copy stands for its run)
import cdem.studies.sphere_refinement as _sr

SR = FR["sphere"]
SR_RES = SR["results"] or res("sphere_refinement")
SR_VELOCITIES = {velocity_label(v): float(v) for v in SR["velocities"]}
SR_MESH = os.path.join(SR_RES, "meshes", "t{tets}", "g{gseed}.nc")
SR_RUN = os.path.join(SR_RES, "runs", "{frmodel}", "t{tets}", "g{gseed}", "v{velocity}.nc")
SR_FRAGMENTS = os.path.join(SR_RES, "fragments", "{frmodel}", "t{tets}", "g{gseed}", "{rule}", "v{velocity}.nc")
SR_RECORD = os.path.join(SR_RES, "records", "{frmodel}", "t{tets}", "g{gseed}", "v{velocity}.nc")
SR_KEPT = os.path.join("records", "fragmentation", "sphere", "{frmodel}", "t{tets}", "g{gseed}", "v{velocity}.nc")
SR_TABLE = os.path.join(SR_RES, "table.csv")
SR_REPORT = os.path.join(SR_RES, "report.md")
SR_TABLE_KEPT = os.path.join("records", "fragmentation", "reports", "sphere_table.csv")
SR_REPORT_KEPT = os.path.join("docs", "fragmentation_verification", "sphere.md")


def sr_records(wildcards):
    """Every run's record: the kept copy where there is one (no job), else the job's."""
    paths = []
    for model, tets, gseed, velocity in _sr.points(SR):
        keys = dict(frmodel=model, tets=str(tets), gseed=str(gseed), velocity=velocity_label(velocity))
        paths.append(kept_or(SR_KEPT.format(**keys), SR_RECORD.format(**keys)))
    return paths


def sr_mesh_sets(wildcards):
    return _sr.as_set_args(_sr.mesh_sets(int(wildcards.tets), int(wildcards.gseed)))


def sr_run_sets(wildcards):
    sets = {
        **_sr.mesh_sets(int(wildcards.tets), int(wildcards.gseed)),
        **SR.get("run_overrides", {}),
        **FR["models"][wildcards.frmodel],
    }
    return _sr.as_set_args(sets)


def sr_mesh_priority(wildcards):
    """Coarse meshes first (a run of a meshed coarse sphere outranks a fine mesh's job)."""
    return len(SR["target_tets"]) - sorted(SR["target_tets"]).index(int(wildcards.tets))


def sr_priority(wildcards):
    """Coarse meshes first (their records come soonest), and a run with a checkpoint first of all."""
    return resume_first(SR_RUN)(wildcards) + sr_mesh_priority(wildcards)


# Benchmark 2b, the long expanding bars (fragmentation.long_bar; cdem.studies.long_bar):
# one record per (model, rate, element size, seed), kept under
# records/fragmentation/long_bar/; a bar checkpoints itself, so a stopped batch resumes
import cdem.studies.long_bar as _lb

LB_RECORD = os.path.join(FR_RES, "long_bar", "{frmodel}", "r{rate}", "c{cells}", "s{seed}.csv")
LB_KEPT = os.path.join("records", "fragmentation", "long_bar", "{frmodel}", "r{rate}", "c{cells}", "s{seed}.csv")
LB_TABLE = os.path.join(FR_RES, "long_bar", "table.csv")
LB_REPORT = os.path.join(FR_RES, "long_bar", "report.md")
LB_TABLE_KEPT = os.path.join("records", "fragmentation", "reports", "long_bar_table.csv")
LB_REPORT_KEPT = os.path.join("docs", "fragmentation_verification", "long_bar.md")


def lb_keys(model, rate, cells, seed):
    return dict(frmodel=model, rate=_fr.rate_label(rate), cells=str(cells), seed=str(seed))


def lb_records(wildcards):
    """Every long bar's record: the kept copy where there is one (no job), else the job's."""
    return [kept_or(LB_KEPT.format(**lb_keys(*point)), LB_RECORD.format(**lb_keys(*point))) for point in _lb.points(FR)]


def lb_priority(wildcards):
    """The registered order of the batch (long_bar.models first to last), a bar with a
    checkpoint before all."""
    models = FR["long_bar"]["models"]
    order = len(models) - models.index(wildcards.frmodel) if wildcards.frmodel in models else 0
    return resume_first(LB_RECORD)(wildcards) + order  # a model outside the list: run_point names it
