"""Run records (cdem.studies.records): a record keeps what the study scores, so the summary
rebuilt from records equals the summary built from the runs themselves."""

import json
import re

import numpy as np
import pytest
from test_summary_figures import make_fragments, make_run

from cdem.post.summary import build_summary
from cdem.studies import records as rec

RULES = ("any_spring_intact", "two_of_three_broken")
VELOCITIES = (150.0, 25.0, 100.0)  # deliberately unsorted


def _frag(tmp_path, v, rule, scale):
    # the two rules give different fragments: masses scaled so D50 and the largest differ
    sizes = np.array([0.45e-3, 0.9e-3, 1.8e-3, 3.6e-3]) * scale
    masses = np.array([0.1, 0.2, 0.3, 0.4]) * 1.6755e-3
    return make_fragments(tmp_path / f"frag_{rule}_v{v:g}.nc", v, rule=rule, sieve=(sizes, masses))


@pytest.fixture
def study(tmp_path):
    runs, frags, records = {}, {}, []
    for v in VELOCITIES:
        runs[v] = make_run(tmp_path / f"run_v{v:g}.nc", v)
        frags[v] = {rule: _frag(tmp_path, v, rule, scale) for rule, scale in zip(RULES, (1.0, 0.5))}
        r = rec.run_record(runs[v], frags[v], dict(stage="s1a", setting="face-max-cd0", velocity=v))
        records.append(rec.read_record(rec.write_record(r, tmp_path / f"record_v{v:g}.nc")))
    return runs, frags, records


def test_summary_from_records_equals_the_summary_of_the_runs(study):
    runs, frags, records = study
    for rule in RULES:
        direct = build_summary([runs[v] for v in VELOCITIES], [frags[v][rule] for v in VELOCITIES])
        rebuilt = rec.summary_from_records(records, rule)
        np.testing.assert_array_equal(rebuilt["impact_velocity"].values, [25.0, 100.0, 150.0])
        assert rebuilt.attrs["fragment_rule"] == rule and rebuilt.attrs["cdem_kind"] == "summary"
        assert json.loads(rebuilt.attrs["config"]) == json.loads(direct.attrs["config"])
        compared = 0
        for name, var in direct.data_vars.items():
            if var.dims[:1] != ("impact_velocity",) or name.startswith("paper_") or var.dtype.kind not in "fiu":
                continue
            np.testing.assert_array_equal(rebuilt[name].values, var.values, err_msg=name)
            compared += 1
        assert compared >= 25  # the scores' quantities and the energies among them
    # the rules really differ in what is kept (the breakage index of the halved sizes)
    a, b = (rec.summary_from_records(records, r) for r in RULES)
    assert not np.array_equal(a["breakage_index"].values, b["breakage_index"].values)


def test_record_is_self_describing_and_keeps_the_histories(study, tmp_path):
    runs, _, records = study
    r = records[0]
    assert r.attrs["record_setting"] == "face-max-cd0" and r.attrs["record_stage"] == "s1a"
    assert r.attrs["impact_velocity"] == 150.0 and r.attrs["diverged"] == 0
    assert "config" in r.attrs and "git_commit" in r.attrs
    for name, var in r.variables.items():
        assert "long_name" in var.attrs, name
        if var.dtype.kind in "fiu":
            assert "units" in var.attrs, name
    import xarray as xr

    run = xr.load_dataset(runs[150.0])
    np.testing.assert_allclose(r["fracture_degree_history"].values, run["fracture_degree"].values, rtol=1e-7)
    np.testing.assert_array_equal(r["time"].values, run["time"].values)
    h = rec.histories(records)
    assert set(h) == set(VELOCITIES)
    np.testing.assert_allclose(h[150.0]["damage_degree"].values, run["damage_degree"].values, rtol=1e-7)
    assert (tmp_path / "record_v150.nc").stat().st_size < 30_000


def test_a_diverged_run_leaves_a_record_and_no_summary(study, tmp_path):
    _, _, records = study
    status = dict(setting="face-max-cd0", velocity=100.0, diverged=True, message="run diverged at t = 9 us")
    d = rec.read_record(
        rec.write_record(rec.diverged_record(dict(setting="face-max-cd0"), 100.0, status), tmp_path / "d.nc")
    )
    assert rec.is_diverged(d) and rec.status_of(d)["message"] == "run diverged at t = 9 us"
    assert rec.summary_from_records([records[0], records[1], d], RULES[0]) is None
    assert set(rec.histories([records[0], d])) == {150.0}


def test_records_that_cannot_make_one_summary_are_refused(study, tmp_path):
    runs, frags, records = study
    with pytest.raises(rec.RecordError, match="second record at 150"):
        rec.summary_from_records([records[0], records[0]], RULES[0], paths=["a.nc", "b.nc"])
    with pytest.raises(rec.RecordError, match="no values for fragment rule"):
        rec.summary_from_records(records, "no_such_rule")
    from test_summary_figures import _cfg

    other = make_run(tmp_path / "other.nc", 50.0, cfg=_cfg(50.0, local_damping=0.01))
    odd = rec.run_record(
        other,
        {RULES[0]: make_fragments(tmp_path / "of.nc", 50.0, cfg=_cfg(50.0, local_damping=0.01))},
        dict(setting="x"),
    )
    with pytest.raises(rec.RecordError, match="odd.nc: config differs.*local_damping"):
        rec.summary_from_records([records[0], odd], RULES[0], paths=["first.nc", "odd.nc"])
    # a run whose config had another fragment rule is the same run: records keep both
    # rules, so it joins the others (a study's default rule may change between its runs)
    rule_cfg = _cfg(50.0, fragment_rule=RULES[1])
    same = rec.run_record(
        make_run(tmp_path / "rule.nc", 50.0, cfg=rule_cfg),
        {r: make_fragments(tmp_path / f"rf_{r}.nc", 50.0, cfg=rule_cfg, rule=r) for r in RULES},
        dict(setting="face-max-cd0"),
    )
    joined = rec.summary_from_records([*records, same], RULES[0])
    assert list(joined["impact_velocity"].values) == [25.0, 50.0, 100.0, 150.0]
    assert joined.attrs["fragment_rule"] == RULES[0]
    with pytest.raises(rec.RecordError, match="fragments made with rule"):
        rec.run_record(runs[25.0], {RULES[1]: frags[25.0][RULES[0]]}, dict(setting="x"))
    moved = records[1].copy()
    moved["n_tets"] = moved["n_tets"] + 7  # a record of the same setting from another mesh
    with pytest.raises(rec.RecordError, match=r"moved.nc: a run on \d+ tets, first.nc on \d+"):
        rec.summary_from_records([records[0], moved], RULES[0], paths=["first.nc", "moved.nc"])


def test_cli_record_and_summary(study, tmp_path):
    """``cdem study record`` / ``records-summary`` from files, and a diverged run through both."""
    from cdem.cli import main
    from cdem.io import open_cdem_dataset

    runs, frags, _ = study
    paths = []
    for v in VELOCITIES:
        out = tmp_path / "cli" / f"v{v:g}.nc"
        args = ["study", "record", "--run", str(runs[v]), "--fragments", *map(str, frags[v].values())]
        assert main([*args, "--rules", *RULES, "--key", "setting=face-max-cd0", "-o", str(out)]) == 0
        paths.append(str(out))
    out = tmp_path / "cli" / "summary.nc"
    assert main(["study", "records-summary", "--records", *paths, "--rule", RULES[1], "-o", str(out)]) == 0
    s = open_cdem_dataset(out, "summary")
    direct = build_summary([runs[v] for v in VELOCITIES], [frags[v][RULES[1]] for v in VELOCITIES])
    np.testing.assert_array_equal(s["d50"].values, direct["d50"].values)
    status = tmp_path / "status.json"
    status.write_text(json.dumps(dict(setting="s", velocity=50.0, diverged=True, message="run diverged at 3 us")))
    empty = tmp_path / "empty.nc"
    empty.write_bytes(b"")
    d = tmp_path / "cli" / "v50.nc"
    args = ["study", "record", "--run", str(empty), "--fragments", str(empty), str(empty), "--rules", *RULES]
    assert main([*args, "--status", str(status), "-o", str(d)]) == 0
    assert main(["study", "records-summary", "--records", *paths, str(d), "--rule", RULES[0], "-o", str(out)]) == 0
    assert out.stat().st_size == 0
    from cdem.studies.paper_match import _status

    assert _status(d) == dict(setting="", velocity=50.0, diverged=True, message="run diverged at 3 us")


def _tiny_run(tmp_path, name, *sets):
    from cdem.cli import main

    mesh = tmp_path / "mesh.nc"
    if not mesh.exists():
        assert main(["mesh", "--set", "mesh.element_size=0.003", "-o", str(mesh)]) == 0
    out = tmp_path / f"{name}.nc"
    args = ["run", "--mesh", str(mesh), "--velocity", "150", "--set", "scene.duration=4e-6"]
    assert main([*args, "--set", "scene.output_interval=1e-6", *sets, "--threads", "1", "--quiet", "-o", str(out)]) == 0
    return out


def test_peak_strength_gains_of_a_run(tmp_path):
    """Eq. (5) with both rate exponents 0 freezes every reached peak at the static strength:
    the gains are exactly 1; with the paper's exponents they are above 1.  The record keeps them."""
    import xarray as xr

    static = xr.load_dataset(
        _tiny_run(
            tmp_path, "static", "--set", "material.rate_exponent_tensile=0", "--set", "material.rate_exponent_shear=0"
        )
    )
    assert static["softened_tensile_fraction"] > 0  # something softened at 150 m/s
    for s in ("median", "mean", "p90"):
        assert float(static[f"peak_tensile_gain_{s}"]) == 1.0
    rate = _tiny_run(tmp_path, "rate")
    ds = xr.load_dataset(rate)
    assert float(ds["peak_tensile_gain_median"]) > 1.0
    assert float(ds["peak_tensile_gain_p90"]) >= float(ds["peak_tensile_gain_median"])
    from cdem.cli import main

    frag = tmp_path / "frag.nc"
    assert main(["fragments", str(rate), "--rule", "any_spring_intact", "-o", str(frag)]) == 0
    r = rec.run_record(rate, {"any_spring_intact": frag}, dict(setting="spring-current-cl0.05"))
    assert float(r["peak_tensile_gain_median"]) == float(ds["peak_tensile_gain_median"])
    assert r["peak_tensile_gain_median"].attrs["units"] == "1"


def test_a_stale_or_misplaced_record_is_refused(study):
    _, _, records = study
    r = records[0]  # 150 m/s, setting face-max-cd0, the default config
    rec.check_record(
        r, "ok.nc", ["numerics.local_damping=0.05", "mesh.element_size=0.0006"], {"setting": "face-max-cd0"}
    )
    with pytest.raises(rec.RecordError, match="stale.nc: mesh.element_size = 0.0006.*sets 0.001"):
        rec.check_record(r, "stale.nc", ["mesh.element_size=0.001"])
    assert json.loads(r.attrs["config"])["numerics"]["strain_rate_measure"] != "centroid"
    with pytest.raises(rec.RecordError, match="numerics.strain_rate_measure"):
        rec.check_record(r, "stale.nc", ["numerics.strain_rate_measure=centroid"])
    with pytest.raises(rec.RecordError, match="a record of setting 'face-max-cd0', expected 'x'"):
        rec.check_record(r, "moved.nc", (), {"setting": "x"})
    with pytest.raises(rec.RecordError, match="a record of velocity"):
        rec.check_record(r, "moved.nc", (), {"velocity": 25.0})


def test_keep_is_atomic_and_refuses_to_replace_a_different_kept_table(tmp_path, capsys):
    from cdem.cli import main

    src, kept = tmp_path / "table.csv", tmp_path / "docs" / "table.csv"
    src.write_text("candidate,rank\na,1\n")
    assert main(["study", "keep", "--refuse-different", str(src), str(kept)]) == 0
    assert kept.read_text() == src.read_text() and not list(kept.parent.glob(".*tmp*"))
    assert main(["study", "keep", "--refuse-different", str(src), str(kept)]) == 0  # same content: nothing to do
    src.write_text("candidate,rank\nb,1\n")
    assert main(["study", "keep", "--refuse-different", str(src), str(kept)]) == 4  # differences: exit 4
    assert "differs from it" in capsys.readouterr().err
    assert kept.read_text() == "candidate,rank\na,1\n"  # the kept one untouched
    assert (kept.parent / "table.csv.new").read_text() == src.read_text()
    assert main(["study", "keep", str(src), str(kept)]) == 0  # records: the newest wins
    assert kept.read_text() == src.read_text()


def test_a_record_reused_in_another_stage_is_checked_and_says_where_it_came_from(study, tmp_path, capsys):
    """An earlier stage's kept record may stand for the same run in an S2 member
    (docs/paper_match.md, s2_reuse): only when its run's config meets every setting of the
    new place; the copy names the new stage and keeps its origin, its values unchanged."""
    from cdem.cli import main

    path = tmp_path / "record_v150.nc"  # the study fixture's record: stage s1a, default config
    sets = ["mesh.element_size=0.0006", "numerics.local_damping=0.05"]
    assert rec.reusable(path, sets)
    assert not rec.reusable(path, ["mesh.element_size=0.001"])
    assert not rec.reusable(tmp_path / "missing.nc", sets)
    # with the resolved config of the new place's run: every key compared, velocities and
    # post-processing keys aside
    from cdem.config import load_config

    run_cfg = load_config(None, ["scene.velocities=[25]", "numerics.fragment_rule=two_of_three_broken"])
    assert rec.reusable(path, sets, run_cfg)
    other = load_config(None, ["material.cohesion=30e6"])
    assert not rec.reusable(path, sets, other)
    with pytest.raises(rec.RecordError, match=r"not the same run.*material\.cohesion: 36000000\.0 vs 30000000\.0"):
        rec.check_reusable(rec.read_record(path), path, sets, other)
    src = rec.read_record(path)
    r = rec.reused_record(src, path, "s2m0", sets)
    assert r.attrs["record_stage"] == "s2m0"
    assert r.attrs["record_reused_from"] == f"s1a: {path.as_posix()}"
    rec.check_record(r, "new.nc", sets, {"stage": "s2m0", "setting": "face-max-cd0", "velocity": 150.0})
    for name in src.data_vars:
        assert np.array_equal(src[name].values, r[name].values, equal_nan=True), name
    with pytest.raises(rec.RecordError, match="mesh.element_size = 0.0006.*sets 0.001"):
        rec.reused_record(src, path, "s2m0", ["mesh.element_size=0.001"])
    diverged = rec.write_record(
        rec.diverged_record(dict(stage="ref80k", setting="x", velocity=50.0), 50.0, {"message": "run diverged"}),
        tmp_path / "diverged.nc",
    )
    assert not rec.reusable(diverged, sets)  # keeps no config to compare: its place runs again
    out = tmp_path / "reused.nc"
    assert (
        main(["study", "record-reuse", "--record", str(path), "--stage", "s2m1", "--expect", *sets, "-o", str(out)])
        == 0
    )
    assert rec.read_record(out).attrs["record_stage"] == "s2m1"
    bad = ["--expect", "mesh.element_size=0.001", "-o", str(tmp_path / "bad.nc")]
    assert main(["study", "record-reuse", "--record", str(path), "--stage", "s2m1", *bad]) != 0
    assert "mesh.element_size = 0.0006" in capsys.readouterr().err
    assert not (tmp_path / "bad.nc").exists()


def test_harvest_copies_new_records_skips_equal_ones_and_refuses_a_different_one(tmp_path, capsys):
    """A batch checkout's kept records come into this checkout file by file; one that differs
    from a kept one stops the harvest by name before anything is copied."""
    from cdem.cli import main

    batch, kept = tmp_path / "batch" / "records" / "paper_match", tmp_path / "records" / "paper_match"
    for rel, text in {"records/ref80k/a/v25.nc": "a25", "crosscheck/ref80k/a/v25.nc": "x25"}.items():
        (batch / rel).parent.mkdir(parents=True, exist_ok=True)
        (batch / rel).write_text(text)
    (batch / "records/ref80k/a/.v50.nc.tmp-1").write_text("half")  # another writer's temporary
    (kept / "records/ref80k/a").mkdir(parents=True)
    (kept / "records/ref80k/a/v25.nc").write_text("a25")  # kept before, the same
    assert main(["study", "harvest", str(batch), str(kept)]) == 0
    assert (kept / "crosscheck/ref80k/a/v25.nc").read_text() == "x25"
    assert not (kept / "records/ref80k/a/.v50.nc.tmp-1").exists()
    assert "1 new, 1 already kept" in capsys.readouterr().out

    (batch / "records/ref80k/a/v100.nc").write_text("a100")
    (batch / "records/ref80k/a/v25.nc").write_text("rerun")  # differs from the kept record
    capsys.readouterr()
    assert main(["study", "harvest", str(batch), str(kept)]) == 4
    assert re.search(r"differ from the kept ones.*records/ref80k/a/v25.nc", capsys.readouterr().err)
    assert (kept / "records/ref80k/a/v25.nc").read_text() == "a25"
    assert not (kept / "records/ref80k/a/v100.nc").exists()  # nothing copied
    assert main(["study", "harvest", str(tmp_path / "nowhere"), str(kept)]) == 2  # bad input
    assert "no such directory" in capsys.readouterr().err


def test_a_rerun_compares_equal_and_a_changed_run_does_not(tmp_path, capsys):
    """`cdem study compare-records`: two runs of one config give records equal in every
    variable but the wall time; a run with another density differs, and the comparison
    names the config key and exits 4 (a check found differences)."""
    from cdem.cli import main

    def record(name, *sets):
        run = _tiny_run(tmp_path, name, *sets)
        frags = []
        for rule in RULES:
            frags.append(tmp_path / f"{name}_{rule}.nc")
            assert main(["fragments", str(run), "--rule", rule, "-o", str(frags[-1])]) == 0
        out = tmp_path / f"{name}_record.nc"
        args = ["study", "record", "--run", str(run), "--fragments", *map(str, frags), "--rules", *RULES]
        assert main([*args, "--key", f"setting={name}", "-o", str(out)]) == 0
        return out

    first, again, denser = record("first"), record("again"), record("denser", "--set", "material.density=3500")
    result = rec.compare_records(rec.read_record(first), rec.read_record(again), "first", "again")
    assert result["identical"] and result["same_data"] and result["config_differences"] == []
    assert len(result["variables"]) >= 50 and all(v["equal"] for v in result["variables"])
    assert set(result["cost"]["wall_time"]) == {"first", "again"}

    report = tmp_path / "compare.json"
    assert main(["study", "compare-records", str(first), str(denser), "--json", str(report)]) == 4
    out = capsys.readouterr().out
    assert "material.density: 3200.0 vs 3500.0" in out and "differs: initial_kinetic_energy" in out
    saved = json.loads(report.read_text())
    assert not saved["same_data"] and not saved["identical"]
    assert main(["study", "compare-records", str(first), str(again)]) == 0
    assert capsys.readouterr().out.rstrip().endswith("same run data")
