"""The numerics accuracy check's criterion (cdem.studies.numerics_check) on hand-made records."""

import numpy as np
import pandas as pd
import pytest

from cdem.studies import numerics_check as nc
from cdem.studies.ensemble import EnsembleInputError

CFG = {
    "members": [{"mesh.gmsh_seed": i} for i in range(5)],
    "velocities": [100.0],
    "models": {"today": {}},
    "numerics": {"baseline": {}, "a": {"numerics.time_step_factor": 0.9, "mesh.optimize": "netgen"}},
    "quantities": {"d50": 1e-4, "fracture_degree": 0.005},
    "fragment_rules": ["any_spring_intact"],
    "max_energy_residual": 0.005,
    "threads_per_run": 1,
}


def records(d50_shift=0.0, residual=1e-4, drop=0):
    """Five baseline members with d50 = 3, 4, 5, 6, 7 mm (std 1.58 mm) and D_f 0.5 ± 0.01;
    the candidate the same shifted by ``d50_shift`` (m)."""
    rows = []
    for numerics, shift in (("baseline", 0.0), ("a", d50_shift)):
        for m in range(5 - (drop if numerics == "a" else 0)):
            rows.append(
                dict(
                    model="today",
                    numerics=numerics,
                    member=m,
                    fragment_rule="any_spring_intact",
                    velocity=100.0,
                    d50=(3 + m) * 1e-3 + shift,
                    fracture_degree=0.5 + 0.01 * (m - 2),
                    n_steps=100 if numerics == "a" else 170,
                    time_step=1e-9,
                    wall_time=1.0,
                    n_tets=1000,
                    max_abs_energy_residual_fraction=residual,
                )
            )
    return pd.DataFrame(rows)


def test_difference_within_the_baseline_spread_passes_and_beyond_it_fails():
    std = np.std([3e-3, 4e-3, 5e-3, 6e-3, 7e-3], ddof=1)  # 1.58 mm
    ok = nc.compare(records(d50_shift=0.9 * std), CFG)
    row = ok[ok.quantity == "d50"].iloc[0]
    assert row.tolerance == pytest.approx(std)
    assert row.difference == pytest.approx(0.9 * std)
    assert row.passed
    assert nc.verdict(records(d50_shift=0.9 * std), ok, CFG)["a"]["passed"]
    bad = nc.compare(records(d50_shift=1.1 * std), CFG)
    assert not bad[bad.quantity == "d50"].iloc[0].passed
    v = nc.verdict(records(d50_shift=1.1 * std), bad, CFG)["a"]
    assert not v["passed"] and any("d50" in f for f in v["failures"])


def test_floor_applies_where_the_baseline_spread_is_degenerate():
    rec = records()
    rec["d50"] = 10e-3  # every member the same: std 0
    rec.loc[rec.numerics == "a", "d50"] = 10e-3 + 0.5e-4  # below the 0.1 mm floor
    comp = nc.compare(rec, CFG)
    row = comp[comp.quantity == "d50"].iloc[0]
    assert row.baseline_std == 0.0 and row.tolerance == pytest.approx(1e-4) and row.passed


def test_energy_residual_and_missing_runs_fail_the_candidate():
    rec = records(residual=0.006)
    assert any("energy residual" in f for f in nc.verdict(rec, nc.compare(rec, CFG), CFG)["a"]["failures"])
    rec = records(drop=1)
    v = nc.verdict(rec, nc.compare(rec, CFG), CFG)["a"]
    assert not v["passed"] and any("4 of 5 run records" in f for f in v["failures"])


def test_markdown_names_the_verdict_and_the_steps():
    rec = records(d50_shift=2e-3)
    text = nc.verdict_markdown(rec, nc.compare(rec, CFG), CFG)
    assert "**fail**" in text and "| a |" in text and " 100 |" in text and "✗" in text


def test_run_sets_stack_member_numerics_and_model():
    cfg = dict(CFG, models={"leader": {"numerics.strain_rate_measure": "centroid"}})
    sets = nc.run_sets(cfg, "leader", "a", 3)
    assert sets == {
        "mesh.gmsh_seed": 3,
        "mesh.optimize": "netgen",
        "numerics.time_step_factor": 0.9,
        "numerics.strain_rate_measure": "centroid",
    }
    assert nc.mesh_sets(cfg, "baseline", 1) == {"mesh.gmsh_seed": 1}


def test_config_errors_name_the_key(tmp_path):
    path = tmp_path / "nc.yaml"
    path.write_text("members: [{mesh.gmsh_seed: 0}]\n")
    with pytest.raises(EnsembleInputError, match="missing key 'velocities'"):
        nc.load_numerics_check_config(path)
    cfg = nc.load_numerics_check_config("config/numerics_check.yaml")
    assert set(cfg["numerics"]) == {"baseline", "a", "b", "c", "d"} and len(cfg["members"]) == 5
    # Amendment 1: c and d each make one of a's two changes
    a, c, d = (cfg["numerics"][k] for k in "acd")
    assert {**c, **d} == a and not set(c) & set(d)


def test_a_clone_schedules_only_the_runs_not_yet_recorded(tmp_path):
    """Committed records stand for their runs: in a copy of the repository (no results,
    no .snakemake, as a fresh clone) with every record but two present, a dry run of
    the check schedules exactly two runs, their fragments and records, and the table."""
    from test_triggers import clone_dry_run, fresh_clone

    repo = fresh_clone(tmp_path, "docs/numerics_check/records")
    cfg = nc.load_numerics_check_config(repo / "config" / "numerics_check.yaml")
    missing = {("leader", "b", 4, "150"), ("today", "baseline", 0, "25")}
    for model in cfg["models"]:
        for numerics in cfg["numerics"]:
            for member in range(len(cfg["members"])):
                for v in ("25", "100", "150"):
                    if (model, numerics, member, v) in missing:
                        continue
                    path = repo / "docs" / "numerics_check" / "records" / model / numerics / f"m{member}" / f"v{v}.csv"
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_text("model\n" + model + "\n")
    proc, counts = clone_dry_run(repo, "numerics_check")
    assert counts["numerics_check_run"] == 2
    assert counts["numerics_check_record"] == 2
    assert counts["numerics_check_fragments"] == 4  # two rules each
    assert counts["numerics_check_table"] == 1
    assert "leader/b/m4/runs/v150.nc" in proc.stdout and "today/baseline/m0/runs/v25.nc" in proc.stdout
