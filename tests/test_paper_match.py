"""The paper-match study machinery (docs/paper_match.md): candidates, scoring and ranking
on hand-made summaries (expected numbers worked out by hand below), admissibility, the
stage table, the held-out checks, the A4 Galilean gate on a tiny mesh, dry runs."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from test_triggers import clone_dry_run
from test_workflow import snakemake

from cdem.config import load_config
from cdem.studies import paper_match as pm

REPO = Path(__file__).resolve().parents[1]
STUDY = pm.load_paper_match_config(REPO / "config" / "paper_match.yaml", [25, 50, 75, 100, 125, 150])
VELOCITIES = [25.0, 50.0, 75.0, 100.0, 125.0, 150.0]


def summary(overrides=None, velocities=VELOCITIES, cfg=None, rule="any_spring_intact", residual=0.001):
    """A summary dataset with the variables the scoring reads; ``overrides``:
    {(quantity, velocity): value}.  Defaults meet every calibration target."""
    base = {
        "largest_fragment_mass_fraction": dict(zip(VELOCITIES, [1.0, 0.95, 0.8, 0.3, 0.1, 0.05])),
        "fracture_degree": dict(zip(VELOCITIES, [0.0001, 0.01, 0.05, 0.2, 0.35, 0.48])),
        "damage_degree": dict(zip(VELOCITIES, [0.03, 0.08, 0.2, 0.4, 0.52, 0.61])),
        "mean_tensile_damage": dict(zip(VELOCITIES, [0.02, 0.05, 0.15, 0.35, 0.5, 0.59])),
        "mean_shear_damage": dict(zip(VELOCITIES, [0.01, 0.03, 0.1, 0.3, 0.45, 0.55])),
        "d50": dict(zip(VELOCITIES, [9.0e-3, 8.5e-3, 6e-3, 3.19e-3, 1.6e-3, 0.84e-3])),
    }
    for (q, v), x in (overrides or {}).items():
        base[q][v] = x
    data = {q: ("impact_velocity", np.array([vals[v] for v in velocities])) for q, vals in base.items()}
    data["max_abs_energy_residual_fraction"] = ("impact_velocity", np.full(len(velocities), residual))
    if cfg is None:
        cfg = load_config(str(REPO / "config" / "config.yaml"), ())
        cfg.pop("workflow")
    return xr.Dataset(
        data,
        coords={"impact_velocity": np.array(velocities)},
        attrs={"config": json.dumps(cfg), "fragment_rule": rule, "cdem_kind": "summary"},
    )


S2_KEYS = ("top_s2", "s2_members", "s2_min_members", "s2_velocities", "s2_reference_members", "s2_reuse")


def study_text_without_s2(path=REPO / "config" / "paper_match.yaml"):
    """The study config's text with its S2 settings (mesh.s2 and the s2 keys, Amendment 5)
    taken out, for tests that set up an S2 of their own."""
    import yaml

    data = yaml.safe_load(Path(path).read_text())
    data["mesh"].pop("s2", None)
    for key in S2_KEYS:
        data.pop(key, None)
    return yaml.safe_dump(data, sort_keys=False)


def passing_gates(levels=None):
    return {
        lv.name: {"damping_level": lv.name, "pass": True if levels is None else lv.name in levels}
        for lv in STUDY["factors"]["damping"]
    }


A3_ALL = {m: True for m in pm.RATE_MEASURES}


# ---------------------------------------------------------------------------
# Candidates
# ---------------------------------------------------------------------------
def test_candidate_factorial():
    cands = pm.candidates(STUDY["factors"])
    assert len(cands) == 4 * 2 * 7 * 2 == 112
    assert len({c.name for c in cands}) == 112
    assert len(pm.dynamic_candidates(STUDY["factors"])) == 56
    names = {c.name for c in cands}
    assert {"face-max-rel0.02-all3", "centroid-current-cd0-2of3", "spring-current-cl0.05-all3"} <= names
    today = [c for c in cands if c.is_today]
    assert [c.name for c in today] == ["spring-current-cl0.05-all3"]
    assert {lv.name for lv in STUDY["factors"]["damping"]} == {
        "cd0",
        "cl0.01",
        "cl0.02",
        "cl0.05",
        "rel0.01",
        "rel0.02",
        "rel0.05",
    }
    c = next(c for c in cands if c.name == "principal-max-rel0.01-2of3")
    assert c.factors_changed() == 4
    assert c.run_sets() == [
        "numerics.strain_rate_measure=principal",
        "numerics.strain_rate_memory=max",
        "numerics.damping=local_relative",
        "numerics.local_damping=0.01",
    ]
    # c_d = 0: one level whatever the form (Amendment 1.4), and a change from today's 0.05
    assert pm.damping_label("local_relative", 0.0) == pm.damping_label("local", 0.0) == "cd0"
    assert next(c for c in cands if c.name == "spring-current-cd0-all3").factors_changed() == 1


def test_targets_are_the_preregistered_ones():
    t = {x.id: x for x in pm.TARGETS}
    assert (t["C1"].quantity, t["C1"].velocity, t["C1"].lower, t["C1"].scale) == (
        "largest_fragment_mass_fraction",
        25.0,
        0.99,
        0.01,
    )
    assert (t["C2"].upper, t["C2"].scale, t["C2"].paper) == (0.005, 0.005, 0.0001)
    assert (t["C3"].upper, t["C3"].scale, t["C3"].paper) == (0.10, 0.10, 0.02)
    assert (t["C4"].upper, t["C4"].scale, t["C4"].paper) == (0.10, 0.10, 0.01)
    assert (t["C5"].velocity, t["C5"].lower, t["C5"].scale) == (50.0, 0.90, 0.10)
    assert (t["C6"].lower, t["C6"].upper, t["C6"].scale, t["C6"].paper) == (2.39e-3, 3.99e-3, 0.80e-3, 3.19e-3)
    assert sorted(pm.HELD_OUT) == sorted(f"H{i}" for i in range(1, 13))


# ---------------------------------------------------------------------------
# Scoring
# ---------------------------------------------------------------------------
def test_score_all_passed_and_tie_break():
    ds = summary(
        {
            ("fracture_degree", 25.0): 0.002,
            ("mean_tensile_damage", 25.0): 0.05,
            ("mean_shear_damage", 25.0): 0.03,
            ("d50", 100.0): 3.0e-3,
        }
    )
    s = pm.score(ds)
    assert s["n_passed"] == 6 and all(s["passed"].values())
    assert s["distance"] == 0.0
    # ((0.002-0.0001)/0.005)^2 + ((0.05-0.02)/0.1)^2 + ((0.03-0.01)/0.1)^2 + ((3.0-3.19)/0.8)^2
    #  = 0.1444 + 0.09 + 0.04 + 0.05640625
    assert s["tie_break"] == pytest.approx(0.33080625, rel=1e-12)


def test_score_violations_and_distance():
    ds = summary(
        {
            ("largest_fragment_mass_fraction", 25.0): 0.97,  # 0.02 short: r = 2
            ("fracture_degree", 25.0): 0.010,  # 0.005 over: r = 1
            ("largest_fragment_mass_fraction", 50.0): 0.75,  # 0.15 short: r = 1.5
            ("d50", 100.0): 4.79e-3,
        }
    )  # 0.8 mm over: r = 1
    s = pm.score(ds)
    assert s["passed"] == {"C1": False, "C2": False, "C3": True, "C4": True, "C5": False, "C6": False}
    assert s["n_passed"] == 2
    assert s["residuals"]["C1"] == pytest.approx(2.0)
    assert s["residuals"]["C5"] == pytest.approx(1.5)
    assert s["distance"] == pytest.approx(math.sqrt(4 + 1 + 2.25 + 1))
    # below the D50 band: 1.99 mm is 0.4 mm short, r = 0.5
    low = pm.score(summary({("d50", 100.0): 1.99e-3}))
    assert low["residuals"]["C6"] == pytest.approx(0.5) and low["n_passed"] == 5


def test_bounds_are_inclusive_and_missing_values_fail():
    s = pm.score(
        summary(
            {
                ("largest_fragment_mass_fraction", 25.0): 0.99,
                ("fracture_degree", 25.0): 0.005,
                ("mean_tensile_damage", 25.0): 0.10,
                ("largest_fragment_mass_fraction", 50.0): 0.90,
                ("d50", 100.0): 2.39e-3,
            }
        )
    )
    assert s["n_passed"] == 6
    assert pm.score(summary({("d50", 100.0): 3.99e-3}))["n_passed"] == 6
    missing = pm.score(summary({("mean_shear_damage", 25.0): math.nan}))
    assert not missing["passed"]["C4"] and missing["distance"] == math.inf
    no_100 = pm.score(summary(velocities=[25.0, 50.0, 75.0, 125.0, 150.0]))
    assert not no_100["passed"]["C6"]


def test_rank_order_and_ties():
    scores = {
        "a": dict(n_passed=5, distance=0.5, tie_break=1.0, factors_changed=1),
        "b": dict(n_passed=6, distance=0.0, tie_break=2.0, factors_changed=3),
        "c": dict(n_passed=6, distance=0.0, tie_break=2.0, factors_changed=1),  # fewer changes than b
        "d": dict(n_passed=6, distance=0.0, tie_break=0.5, factors_changed=4),  # best tie-break
        "e": dict(n_passed=5, distance=0.5, tie_break=1.0, factors_changed=1),  # equal to a in everything
        "f": dict(n_passed=5, distance=0.2, tie_break=9.0, factors_changed=2),
    }
    r = pm.rank(scores)
    assert r == {"d": 1, "c": 2, "b": 3, "f": 4, "a": 5, "e": 5}


# ---------------------------------------------------------------------------
# Admissibility
# ---------------------------------------------------------------------------
def cand(name):
    return next(c for c in pm.candidates(STUDY["factors"]) if c.name == name)


def today_cfg():
    return load_config(str(REPO / "config" / "config.yaml"), ())


def candidate_cfg(c):
    cfg = today_cfg()
    cfg.pop("workflow")
    cfg["numerics"].update(c.factors())
    cfg["mesh"]["element_size"] = 1.0e-3
    return cfg


def test_admissibility_gates():
    c = cand("face-max-rel0.02-all3")
    ok = pm.admissibility(summary(cfg=candidate_cfg(c)), c, VELOCITIES, passing_gates(), A3_ALL, today_cfg())
    assert ok["admissible"] and ok["reasons"] == ""
    # A1: 0.6 % E0 somewhere
    a1 = pm.admissibility(summary(cfg=candidate_cfg(c), residual=0.006), c, VELOCITIES, passing_gates(), A3_ALL)
    assert not a1["admissible"] and not a1["a1"] and a1["reasons"].startswith("A1")
    # A2: a velocity missing, or no summary at all
    a2 = pm.admissibility(
        summary(cfg=candidate_cfg(c), velocities=VELOCITIES[:-1]), c, VELOCITIES, passing_gates(), A3_ALL
    )
    assert not a2["a2"] and "150" in a2["reasons"]
    assert not pm.admissibility(None, c, VELOCITIES, passing_gates(), A3_ALL)["admissible"]
    # A4: its damping level failed the gate; A3: its measure failed the rotation test
    a4 = pm.admissibility(summary(cfg=candidate_cfg(c)), c, VELOCITIES, passing_gates(["cd0"]), A3_ALL)
    assert not a4["a4"] and not a4["admissible"]
    a3 = pm.admissibility(summary(cfg=candidate_cfg(c)), c, VELOCITIES, passing_gates(), dict(A3_ALL, face=False))
    assert not a3["a3"] and not a3["admissible"]
    # A5: another key changed, or the run is not at the candidate's levels
    other = candidate_cfg(c)
    other["material"]["tensile_strength"] = 13.0e6
    a5 = pm.admissibility(summary(cfg=other), c, VELOCITIES, passing_gates(), A3_ALL, today_cfg())
    assert not a5["a5"] and "material.tensile_strength" in a5["reasons"]
    wrong = pm.admissibility(
        summary(cfg=candidate_cfg(cand("face-max-rel0.05-all3"))), c, VELOCITIES, passing_gates(), A3_ALL, today_cfg()
    )
    assert not wrong["a5"] and "local_damping" in wrong["reasons"]


def test_a3_from_junit(tmp_path):
    cases = "".join(f'<testcase name="test_measures_are_zero_in_rigid_rotation[{m}]"/>' for m in ("spring", "face"))
    cases += '<testcase name="test_measures_are_zero_in_rigid_rotation[centroid]"><failure message="x"/></testcase>'
    path = tmp_path / "a3.xml"
    path.write_text(f"<testsuites><testsuite>{cases}</testsuite></testsuites>")
    expected = {"spring": True, "face": True, "principal": False, "centroid": False, "nonlocal": False}
    assert pm.a3_from_junit(path) == expected  # a measure without a passing case fails


def test_run_status(tmp_path):
    log = tmp_path / "v25.log"
    log.write_text("cdem run: error: run diverged at t = 3.000 us (step 10): ...\n")
    empty = tmp_path / "v25.nc"
    empty.write_bytes(b"")
    st = pm.run_status("face-max-cd0", 25, empty, log)
    assert st["diverged"] and st["message"].startswith("cdem run: error: run diverged")
    empty.write_bytes(b"CDF")
    assert not pm.run_status("face-max-cd0", 25, empty, log)["diverged"]


# ---------------------------------------------------------------------------
# The stage table
# ---------------------------------------------------------------------------
def test_table(tmp_path):
    from cdem.io import write_netcdf_atomic

    good, close, bad = cand("face-max-rel0.02-all3"), cand("spring-current-cd0-all3"), cand("face-max-cl0.05-all3")
    summaries = {
        good.name: summary(cfg=candidate_cfg(good)),
        close.name: summary({("d50", 100.0): 4.19e-3}, cfg=candidate_cfg(close)),
        cand("face-max-rel0.02-2of3").name: summary(cfg=candidate_cfg(good), rule="two_of_three_broken", residual=0.01),
        bad.name: summary(cfg=candidate_cfg(bad)),  # run although its gate failed: still excluded
        cand("centroid-max-rel0.01-all3").name: None,  # diverged
    }
    study = dict(STUDY, top_s1a=1)
    gates = passing_gates(["cd0", "rel0.01", "rel0.02", "rel0.05"])
    t = pm.build_table(
        study,
        summaries,
        gates,
        A3_ALL,
        today_cfg(),
        statuses=[
            {
                "setting": "centroid-max-rel0.01",
                "velocity": 75.0,
                "diverged": True,
                "message": "run diverged at t = 9 us",
            }
        ],
    )
    assert t.sizes == {"candidate": 112, "target": 6}
    at = lambda var, name: t[var].sel(candidate=name).values.item()  # noqa: E731
    assert at("rank", good.name) == 1 and at("selected", good.name) == 1
    assert at("rank", close.name) == 2 and at("selected", close.name) == 0
    assert at("distance", close.name) == pytest.approx(0.25)
    assert at("targets_passed", close.name) == 5
    assert at("rank", "face-max-rel0.02-2of3") == 0 and at("a1_pass", "face-max-rel0.02-2of3") == 0
    assert at("rank", bad.name) == 0 and at("a4_pass", bad.name) == 0
    assert "A2" in at("exclusion_reasons", "centroid-max-rel0.01-all3")
    assert "diverged" in at("exclusion_reasons", "centroid-max-rel0.01-all3")
    assert at("targets_passed", "principal-current-cl0.01-all3") == -1  # not run
    for name, var in t.variables.items():
        assert "long_name" in var.attrs, name
        if var.dtype.kind in "fiu" and name not in t.coords:
            assert "units" in var.attrs, name
    assert t.attrs["cdem_kind"] == "paper_match" and "git_commit" in t.attrs
    path = write_netcdf_atomic(t, tmp_path / "s1a.nc")
    back = xr.load_dataset(path)
    assert int(back["rank"].sel(candidate=good.name)) == 1
    df = pm.table_frame(t)
    assert list(df["candidate"][:2]) == [good.name, close.name]
    md = pm.table_markdown(t)
    assert "| 1 * | face-max-rel0.02-all3 |" in md and "Excluded candidates" in md
    assert t.attrs["selection_tie_at_cutoff"] == 0 and "tie in rank" not in md
    t.attrs["selection_tie_at_cutoff"] = 1  # the markdown says how a tie at the cut-off was broken
    assert "tie in rank at the cut-off of" in pm.table_markdown(t)


def test_write_table_cli(tmp_path):
    """``cdem study paper-match`` from files (a summary written by the test, an empty one
    standing for a diverged candidate)."""
    from cdem.cli import main
    from cdem.io import write_netcdf_atomic

    good = cand("face-max-rel0.02-all3")
    s = write_netcdf_atomic(summary(cfg=candidate_cfg(good)), tmp_path / "good.nc")
    empty = tmp_path / "diverged.nc"
    empty.write_bytes(b"")
    gates = []
    for lv in STUDY["factors"]["damping"]:
        p = tmp_path / f"{lv.name}.json"
        p.write_text(json.dumps({"damping_level": lv.name, "pass": not lv.name.startswith("cl")}))
        gates.append(str(p))
    a3 = tmp_path / "a3.xml"
    a3.write_text(
        "<testsuite>"
        + "".join(f'<testcase name="test_measures_are_zero_in_rigid_rotation[{m}]"/>' for m in pm.RATE_MEASURES)
        + "</testsuite>"
    )
    out = tmp_path / "s1a.nc"
    rc = main(
        [
            "study",
            "paper-match",
            "--study",
            str(REPO / "config" / "paper_match.yaml"),
            "--today",
            str(REPO / "config" / "config.yaml"),
            "--gates",
            *gates,
            "--a3",
            str(a3),
            "--candidates",
            good.name,
            "face-max-rel0.05-all3",
            "--summaries",
            str(s),
            str(empty),
            "-o",
            str(out),
            "--csv",
            str(tmp_path / "s1a.csv"),
            "--markdown",
            str(tmp_path / "s1a.md"),
        ]
    )
    assert rc == 0
    t = xr.load_dataset(out)
    assert int(t["rank"].sel(candidate=good.name)) == 1
    assert int(t["admissible"].sel(candidate="face-max-rel0.05-all3")) == 0
    assert "A2" in str(t["exclusion_reasons"].sel(candidate="face-max-rel0.05-all3").values)
    assert (tmp_path / "s1a.csv").read_text().startswith("candidate,rank")
    assert "face-max-rel0.02-all3" in (tmp_path / "s1a.md").read_text()


# ---------------------------------------------------------------------------
# Held-out checks (computed only on S2 runs; here on hand-made numbers)
# ---------------------------------------------------------------------------
def test_held_out():
    ds = summary({("fracture_degree", 125.0): 0.36, ("mean_tensile_damage", 50.0): 0.15})
    for name, vals in {
        "kinetic_energy": [0.9, 0.1, 0.05, 0.04, 0.03, 0.03],
        "element_strain_energy": [0.01] * 6,
        "spring_strain_energy": [0.005] * 6,
        "spring_fracture_energy": [0.01, 0.15, 0.16, 0.17, 0.18, 0.19],
        "friction_energy": [0.0, 0.45, 0.5, 0.52, 0.53, 0.53],
        "damping_energy": [0.07, 0.12, 0.15, 0.2, 0.22, 0.23],
    }.items():
        ds[f"{name}_fraction"] = ("impact_velocity", np.array(vals))
    h = pm.held_out(ds)
    assert all(h[f"H{i}"]["pass"] for i in range(1, 7))  # the defaults are the paper's numbers
    # H8: 3.19 > 1.6 > 0.84 and 1.59 > 0.76
    assert h["H8"]["pass"]
    # H9: increments of D_f 0.0099, 0.04, 0.15, 0.16, 0.12 rise, then fall; those of F_AT
    # 0.13, 0.0, 0.2, 0.15, 0.09 do not
    assert h["H9"]["fracture_degree"] and h["H9"]["damage_degree"] and h["H9"]["mean_shear_damage"]
    assert not h["H9"]["mean_tensile_damage"] and not h["H9"]["pass"]
    assert h["H10"]["pass"]
    # H11: W_D - W_PC = -0.03, -0.01, 0.03, 0.04, 0.04 over v >= 50: not strictly rising
    assert h["H11"]["friction_largest"] and not h["H11"]["damping_minus_fracture_rising"]
    assert h["H12"]["pass"] is None  # needs the runs' histories
    assert h["H7"]["section_4_1"] is False and h["H7"]["section_3_2"] is True
    assert pm._rise_then_fall([0, 1, 3, 6, 8, 9]) and not pm._rise_then_fall([0, 1, 2, 3, 4, 5])
    # a check that cannot be evaluated is not a failure: the calibration velocities only
    short = pm.held_out(summary(velocities=[25.0, 50.0, 100.0]))
    assert [short[h]["pass"] for h in ("H1", "H8", "H9", "H10", "H11")] == [None] * 5
    # H12 is the inequality itself: a degree that stays 0 has reached 80 % of its final 0
    t = np.arange(0.0, 150.67e-6, 0.5e-6)
    run = xr.Dataset({q: ("time", np.zeros(t.size)) for q in ("fracture_degree", "damage_degree")}, coords={"time": t})
    h12 = pm.held_out(summary(), {50.0: run})["H12"]
    assert h12["pass"] is True and math.isnan(h12["ratios"]["fracture_degree(50)"])


def _with_energies(ds, friction=0.5):
    """``ds`` with end-of-run energy fractions in Fig. 12's order at v >= 50 m/s."""
    for name, vals in {
        "kinetic_energy": [0.9, 0.1, 0.05, 0.04, 0.03, 0.03],
        "element_strain_energy": [0.01, 0.005, 0.005, 0.005, 0.005, 0.005],
        "spring_strain_energy": [0.005] * 6,
        "spring_fracture_energy": [0.01, 0.15, 0.16, 0.17, 0.18, 0.19],
        "friction_energy": [0.0, friction, 0.5, 0.52, 0.53, 0.53],
        "damping_energy": [0.07, 0.12, 0.15, 0.2, 0.22, 0.23],
    }.items():
        ds[f"{name}_fraction"] = ("impact_velocity", np.array(vals))
    return ds


def test_paper_targets_judge_the_ensemble_mean_against_the_issue_bands(tmp_path):
    """The issue's done-when rows on hand-made members: the paper's own numbers meet every
    row; a member off the band moves the mean and the member count, not the others."""
    from cdem.cli import main
    from cdem.io import write_netcdf_atomic
    from cdem.studies.paper_targets import paper_targets

    rows = lambda rep: {r["id"]: r for r in rep["targets"]}  # noqa: E731
    paper = rows(paper_targets([_with_energies(summary()) for _ in range(3)]))
    assert all(r["pass_on_mean"] is True and r["members_passing"] == 3 for r in paper.values()), paper
    # D_d(150) 0.61 on two members, 0.40 on the third: mean 0.54, inside 61.19 % ± 20 %
    # (0.4895-0.7343); the third member alone is outside
    low = _with_energies(summary({("damage_degree", 150.0): 0.40}))
    rep = paper_targets([_with_energies(summary()), _with_energies(summary()), low])
    dd = rows(rep)["D_d(150)"]
    assert dd["pass_on_mean"] is True and (dd["members_passing"], dd["members_evaluated"]) == (2, 3)
    assert dd["value_on_mean"] == pytest.approx((0.61 * 2 + 0.40) / 3) and dd["min"] == pytest.approx(0.40)
    assert dd["std"] == pytest.approx(np.std([0.61, 0.61, 0.40], ddof=1))
    # the D_f band is relative (48.04 % ± 20 %: 38.4-57.6 %), F_AT's absolute (0.59 ± 0.1)
    off = paper_targets(
        [_with_energies(summary({("fracture_degree", 150.0): 0.38, ("mean_tensile_damage", 150.0): 0.70}))]
    )
    assert rows(off)["D_f(150)"]["pass_on_mean"] is False and rows(off)["F_AT(150)"]["pass_on_mean"] is False
    # D50 that falls at a rising rate, shear above tensile at 25 m/s, friction below
    # damping at 50 m/s: each its own row
    bad = paper_targets(
        [_with_energies(summary({("d50", 125.0): 2.5e-3, ("mean_shear_damage", 25.0): 0.03}), friction=0.10)]
    )
    bad = rows(bad)
    assert bad["D50(100, 125, 150)"]["pass_on_mean"] is False and bad["min F_AT − F_AC"]["pass_on_mean"] is False
    assert bad["energy order"]["value_on_mean"]["friction_largest"] is False
    assert bad["energy order"]["value_on_mean"]["damping_above_fracture_150"] is True
    # the calibration velocities only: the rows above 50 m/s cannot be evaluated, not failed
    short = rows(paper_targets([summary(velocities=[25.0, 50.0, 100.0])]))
    assert short["largest(25)"]["pass_on_mean"] is True and short["largest(75)"]["pass_on_mean"] is None
    assert short["energy order"]["pass_on_mean"] is None
    # written from member files: markdown with the spread, JSON without NaN
    members = (_with_energies(summary()), _with_energies(summary()), low)
    paths = [str(write_netcdf_atomic(m, tmp_path / f"m{k}.nc")) for k, m in enumerate(members)]
    rc = main(
        ["study", "paper-targets", "--summaries", *paths, "-o", str(tmp_path / "t.md")]
        + ["--json", str(tmp_path / "t.json"), "--title", "T"]
    )
    assert rc == 0
    md = (tmp_path / "t.md").read_text()
    assert (
        md.startswith("# T\n")
        and "| D_d(150) | 61.19 % ± 20 % (relative) | 54.0 ± 12.1 (40.0–61.0) % | met | 2 of 3 |" in md
    )
    assert "| 150 | 0.840 ± 0.000 (0.840–0.840) | 5.00 ± 0.00 (5.00–5.00) |" in md
    saved = json.loads((tmp_path / "t.json").read_text())
    assert saved["members"] == 3 and saved["table"]["d50"]["150.0"]["mean"] == pytest.approx(0.84e-3)


# ---------------------------------------------------------------------------
# Gate A4 on a tiny mesh
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny():
    from cdem.mesh import sphere_mesh

    cfg = load_config(str(REPO / "config" / "config.yaml"), ())
    cfg.pop("workflow")
    points, tets, _ = sphere_mesh(0.010, element_size=3e-3)  # ~90 tets
    return cfg, points, tets


def gate(tiny, damping, c_d):
    cfg, points, tets = tiny
    return pm.galilean_gate(cfg, points, tets, damping, c_d, contact_time=10e-6, end_time=40e-6)


def test_gate_without_damping_passes(tiny):
    g = gate(tiny, "local", 0.0)
    assert g["pass"] and g["damping_energy_difference_fraction"] == 0.0
    assert g["com_velocity_difference_norm"] < 1e-9  # momentum is conserved exactly up to round-off
    assert g["boosted"]["com_velocity"][0] == pytest.approx(g["rest"]["com_velocity"][0] + 100.0)


def test_gate_classical_damping_fails(tiny):
    g = gate(tiny, "local", 0.05)
    assert not g["pass"] and not g["velocity_pass"]
    assert g["com_velocity_difference"][0] < -1.0  # braked along the boost


def test_gate_relative_damping_passes(tiny):
    g = gate(tiny, "local_relative", 0.01)
    assert g["pass"], g
    assert g["com_velocity_difference_norm"] < 1e-6


def test_gate_cli(tmp_path):
    from cdem.cli import main

    mesh = tmp_path / "mesh.nc"
    assert main(["mesh", "--set", "mesh.element_size=3e-3", "-o", str(mesh)]) == 0
    out = tmp_path / "gate.json"
    assert (
        main(
            [
                "study",
                "paper-match-gate",
                "--config",
                str(REPO / "config" / "config.yaml"),
                "--mesh",
                str(mesh),
                "--damping",
                "local",
                "--local-damping",
                "0",
                "--contact-time",
                "5e-6",
                "--end-time",
                "8e-6",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    g = json.loads(out.read_text())
    assert g["pass"] and g["damping_level"] == "cd0" and g["mesh"] == str(mesh)
    assert json.loads(g["config"])["numerics"]["fracture"] is False


# ---------------------------------------------------------------------------
# Workflow (dry runs)
# ---------------------------------------------------------------------------
@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_dry_run_gates(tmp_path):
    proc = snakemake("-n", "--cores", "2", "paper_match_gates", "--config", f"workflow={{results: {tmp_path}}}")
    out = proc.stdout + proc.stderr
    assert "paper_match_gate" in out and "paper_match_a3" in out
    assert "paper_match_run" not in out


def _clone_with_kept_gates(tmp_path):
    """A copy of the repository (no results, no .snakemake, as a fresh clone) with kept
    S1a gate results (the classical damping fails A4, as in S1a; A3 passes)."""
    from test_triggers import fresh_clone

    repo = fresh_clone(tmp_path, "records/paper_match")
    kept = repo / "records" / "paper_match" / "s1a"
    (kept / "gates").mkdir(parents=True)
    for lv in STUDY["factors"]["damping"]:
        gate = {"damping_level": lv.name, "pass": not lv.name.startswith("cl")}
        (kept / "gates" / f"{lv.name}.json").write_text(json.dumps(gate))
    (kept / "a3.xml").write_text(
        "<testsuite>"
        + "".join(f'<testcase name="test_measures_are_zero_in_rigid_rotation[{m}]"/>' for m in pm.RATE_MEASURES)
        + "</testsuite>"
    )
    return repo, kept


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_a_clone_schedules_only_the_s1a_runs_not_yet_recorded(tmp_path):
    """Kept gates and run records stand for their jobs (Amendment 2.4): in a copy of the
    repository (no results, no .snakemake, as a fresh clone) with the gates and every run
    record but two kept, a dry run of S1a schedules no gate, exactly the two runs, their
    fragments (both rules) and records, the summaries and the table."""
    repo, kept = _clone_with_kept_gates(tmp_path)
    settings = sorted({c.dynamic for c in pm.candidates(STUDY["factors"]) if not c.damping_level.startswith("cl")})
    assert len(settings) == 32
    missing = {("centroid-max-rel0.05", "100"), ("spring-current-cd0", "25")}
    for s in settings:
        for v in ("25", "50", "75", "100", "125", "150"):
            if (s, v) not in missing:
                (kept / s).mkdir(exist_ok=True)
                (kept / s / f"v{v}.nc").write_bytes(b"kept record")
    proc, counts = clone_dry_run(repo, "paper_match_s1a")
    assert "paper_match_gate" not in counts and "paper_match_a3" not in counts
    assert counts["paper_match_run"] == 2
    assert counts["paper_match_fragments"] == 4
    assert counts["paper_match_record"] == 2
    assert counts["paper_match_summary"] == 64  # 32 settings x 2 rules, from the records
    assert counts["paper_match_table"] == 1
    out = proc.stdout
    assert "s1a/runs/centroid-max-rel0.05/v100.nc" in out and "s1a/runs/spring-current-cd0/v25.nc" in out


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_s1b_runs_the_s1a_selection_and_today_from_the_kept_table(tmp_path):
    """S1b takes its candidates from the kept S1a table (no S1a job at all) and adds today's
    model; with every S1b record kept but one, only that run is scheduled."""
    import pandas as pd

    repo, kept = _clone_with_kept_gates(tmp_path)  # config/paper_match.yaml sets mesh.s1b (Amendment 4)
    chosen = ["centroid-max-rel0.05-2of3", "face-max-cd0-all3", "centroid-max-rel0.05-all3"]
    names = [c.name for c in pm.candidates(STUDY["factors"])]
    pd.DataFrame({"candidate": names, "selected": [int(n in chosen) for n in names]}).to_csv(
        kept / "table.csv", index=False
    )
    s1b = kept.parent / "s1b"
    settings = ["centroid-max-rel0.05", "face-max-cd0", "spring-current-cl0.05"]  # + today's
    for s in settings:
        (s1b / s).mkdir(parents=True)
        for v in ("25", "50", "75", "100", "125", "150"):
            if (s, v) != ("spring-current-cl0.05", "150"):
                (s1b / s / f"v{v}.nc").write_bytes(b"kept record")
    proc, counts = clone_dry_run(repo, "paper_match_s1b")
    assert "paper_match_gate" not in counts and "paper_match_a3" not in counts
    assert counts["paper_match_run"] == 1 and counts["paper_match_record"] == 1
    assert counts["paper_match_summary"] == 4  # the 3 chosen and today's (all3)
    assert counts["paper_match_table"] == 1  # S1b's only: S1a's is kept
    assert counts["paper_match_mesh"] == 1
    assert "s1b/runs/spring-current-cl0.05/v150.nc" in proc.stdout
    assert "numerics.time_step_method" in proc.stdout  # the stage's numerics reach the run
    assert "--stage s1b" in proc.stdout


def test_reuse_sets_add_the_keys_only_the_source_stage_sets_at_todays_values(tmp_path):
    """A kept record of a refinement stage stands for a run of S1b or an S2 member only if
    it also has today's value of every key the source sets and the stage leaves alone."""
    today = load_config(str(REPO / "config" / "config.yaml"), ())
    study = dict(
        STUDY,
        mesh={
            "s1b": ["mesh.element_size=0.0006", "mesh.seed=0"],
            "ref11k": ["mesh.element_size=0.0006", "mesh.seed=0", "mesh.gmsh_seed=0"],
        },
        s1b_reuse=["ref11k"],
    )
    assert pm.reuse_sources(study, "s1b") == ["ref11k"] and pm.reuse_sources(study, "s1a") == []
    assert pm.reuse_sources(STUDY, "s2m1") == STUDY["s2_reuse"]
    assert pm.reuse_sets(study, "ref11k", "s1b", today) == [
        "mesh.element_size=0.0006",
        "mesh.seed=0",
        f"mesh.gmsh_seed={json.dumps(today['mesh']['gmsh_seed'])}",
    ]
    study["mesh"]["ref11k"] = [*study["mesh"]["ref11k"], "mesh.no_such_key=1"]
    with pytest.raises(pm.EnsembleInputError, match="mesh.no_such_key"):
        pm.reuse_sets(study, "ref11k", "s1b", today)
    bad = REPO / "config" / "paper_match.yaml"
    text = bad.read_text().replace("s1b_reuse: [ref11k]", "s1b_reuse: [s1a]")
    assert text != bad.read_text()
    tmp = tmp_path / "paper_match.yaml"
    tmp.write_text(text)
    with pytest.raises(pm.EnsembleInputError, match="s1b_reuse"):
        pm.load_paper_match_config(tmp, [25, 50, 75, 100, 125, 150])


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_s1b_reuses_the_kept_ref11k_records_of_the_same_run(tmp_path):
    """With s1b_reuse: [ref11k], S1b takes the kept ref11k record of the same run (same mesh
    and numerics) instead of running it again; a record whose mesh had another gmsh seed
    (a key S1b leaves at today's value), one made with another material (a key neither
    stage sets), a diverged one and the velocities ref11k did not run are run."""
    import pandas as pd
    from test_summary_figures import make_fragments, make_run

    from cdem.studies import records as rec

    repo, kept = _clone_with_kept_gates(tmp_path)
    chosen = ["centroid-max-rel0.05-2of3", "face-max-cd0-all3"]
    names = [c.name for c in pm.candidates(STUDY["factors"])]
    pd.DataFrame({"candidate": names, "selected": [int(n in chosen) for n in names]}).to_csv(
        kept / "table.csv", index=False
    )
    assert STUDY["s1b_reuse"] == ["ref11k"]
    ref11k = kept.parent / "ref11k"
    settings = {c.dynamic: c for c in pm.candidates(STUDY["factors"])}

    def record(setting, v, extra=()):
        sets = [*STUDY["mesh"]["ref11k"], *settings[setting].run_sets(), f"scene.velocities=[{v}]", *extra]
        run_cfg = load_config(REPO / "config" / "config.yaml", sets)
        run = make_run(tmp_path / f"run_{setting}_{v}.nc", float(v), cfg=run_cfg)
        frags = {
            r: make_fragments(tmp_path / f"f_{setting}_{v}_{r}.nc", float(v), cfg=run_cfg, rule=r)
            for r in pm.FRAGMENT_RULES
        }
        (ref11k / setting).mkdir(parents=True, exist_ok=True)
        rec.write_record(
            rec.run_record(run, frags, dict(stage="ref11k", setting=setting, velocity=v)), ref11k / setting / f"v{v}.nc"
        )

    for v in (25, 50, 100):
        record("centroid-max-rel0.05", v)
    record("face-max-cd0", 25, extra=["mesh.gmsh_seed=5"])  # another mesh topology
    record("face-max-cd0", 100, extra=["material.cohesion=30e6"])  # a key no stage sets
    rec.write_record(
        rec.diverged_record(dict(stage="ref11k", setting="face-max-cd0", velocity=50), 50.0, {"message": "x"}),
        ref11k / "face-max-cd0" / "v50.nc",
    )
    proc, counts = clone_dry_run(repo, "paper_match_s1b")
    assert counts["paper_match_reuse"] == 3
    assert counts["paper_match_run"] == 3 * 6 - 3  # (2 chosen + today's) x 6 velocities
    out = proc.stdout
    for v in (25, 50, 100):
        assert f"reused/s1b/centroid-max-rel0.05/v{v}.nc" in out
        assert f"s1b/runs/centroid-max-rel0.05/v{v}.nc" not in out
    for v in (25, 50, 100):
        assert f"s1b/runs/face-max-cd0/v{v}.nc" in out
    assert "--stage s1b --expect" in out and "mesh.gmsh_seed=0" in out  # the reuse job checks it again


def test_the_paper_configuration_runs_are_member_1s_runs_of_the_same_model():
    """config/paper.yaml stacked on the study config is S2 member 1's mesh and numerics, so
    its run of a model at a velocity is the member's run of that model (the run cache
    shares them, docs/paper_match.md 2026-12-23): the resolved configs are equal, velocity
    list, post-processing keys and workflow section aside, and the step: the study froze
    ``bound`` × 0.8, the default since 0.2.0 is ``power`` × 0.9, with mass scaling since
    0.4.0 (docs/stable_step.md).
    Checked for the model the defaults give, whatever it becomes."""
    import yaml

    from cdem.config import POST_PROCESSING_KEYS
    from cdem.post.summary import _flatten

    # Snakemake's --configfile stacking: paper.yaml's keys over the study config's
    on_top = yaml.safe_load((REPO / "config" / "paper.yaml").read_text())
    sets = [f"{s}.{k}={json.dumps(v)}" for s, vals in on_top.items() if s != "workflow" for k, v in vals.items()]
    paper = load_config(str(REPO / "config" / "config.yaml"), sets)
    model = [f"numerics.{k}={json.dumps(paper['numerics'][k])}" for _, k in pm.FACTOR_KEYS]
    member = load_config(str(REPO / "config" / "config.yaml"), [*pm.stage_sets(STUDY, "s2m0"), *model])

    def comparable(cfg):
        flat = _flatten(cfg)
        flat.pop("scene.velocities")
        for section, key in POST_PROCESSING_KEYS:
            flat.pop(f"{section}.{key}")
        return flat

    a, b = comparable(paper), comparable(member)
    assert {k: (a.get(k), b.get(k)) for k in set(a) | set(b) if a.get(k) != b.get(k)} == {
        "numerics.time_step_method": ("power", "bound"),
        "numerics.time_step_factor": (0.9, 0.8),
        "numerics.mass_scaling_ratio": (1.5, None),
    }
    assert a["mesh.target_tets"] == 79901 and a["mesh.gmsh_seed"] == 0


def test_stage_candidates_from_the_previous_table():
    import pandas as pd

    names = [c.name for c in pm.candidates(STUDY["factors"])]
    sel = ["face-max-cd0-all3", "spring-current-cl0.05-all3"]
    table = pd.DataFrame({"candidate": names, "selected": [int(n in sel) for n in names]})
    got = [c.name for c in pm.stage_candidates(STUDY, "s1b", table)]
    assert sorted(got) == ["face-max-cd0-all3", "spring-current-cl0.05-all3"]  # today's not repeated
    table["selected"] = [int(n == "face-max-cd0-all3") for n in names]
    got = [c.name for c in pm.stage_candidates(STUDY, "s1b", table)]
    assert got == ["face-max-cd0-all3", "spring-current-cl0.05-all3"]  # today's added
    with pytest.raises(pm.EnsembleInputError, match="no candidate selected"):
        pm.stage_candidates(STUDY, "s1b", table.assign(selected=0))
    with pytest.raises(pm.EnsembleInputError, match="no column"):
        pm.stage_candidates(STUDY, "s1b", table.drop(columns="selected"))
    with pytest.raises(pm.EnsembleInputError, match="from the gates"):
        pm.stage_candidates(STUDY, "s1a", table)


def test_s1b_table_selects_top_s1b():
    good, close = cand("face-max-rel0.02-all3"), cand("face-max-cd0-all3")
    summaries = {
        good.name: summary(cfg=candidate_cfg(good)),
        close.name: summary({("d50", 100.0): 4.19e-3}, cfg=candidate_cfg(close)),
    }
    t = pm.build_table(dict(STUDY, top_s1b=1), summaries, passing_gates(), A3_ALL, today_cfg(), stage="s1b")
    assert t.attrs["stage"] == "s1b" and t.attrs["top"] == 1
    assert int(t["selected"].sel(candidate=good.name)) == 1 and int(t["selected"].sel(candidate=close.name)) == 0


def _record(stage, setting, velocity, n_tets, gain):
    rules = ("any_spring_intact", "two_of_three_broken")
    return xr.Dataset(
        {
            "n_tets": (("fragment_rule",), np.full(2, n_tets)),
            "peak_tensile_gain_median": ((), gain),
            "peak_cohesion_gain_median": ((), 1.0),
            "peak_tensile_gain_p90": ((), 2 * gain),
        },
        coords={"fragment_rule": list(rules)},
        attrs=dict(
            record_stage=stage, record_setting=setting, impact_velocity=velocity, diverged=0, cdem_kind="run_record"
        ),
    )


def test_refinement_table_recovers_the_gain_exponent(tmp_path):
    """Gains made to grow as h^-s with h ~ n_tets^(-1/3), a different s at each velocity:
    the table's exponent is that s; a constant gain has s = 0.  Scores, ranks and the
    ref80k selection (top_s2 = 2 of 3 scored) come from the stage tables; a candidate whose
    run diverged at one stage keeps its other runs' gains and is shown as excluded."""
    from cdem.studies.refinement import refinement_markdown, refinement_table

    drifting, steady = cand("face-max-rel0.02-all3"), cand("centroid-max-cd0-2of3")
    weak, lost = cand("spring-current-cd0-all3"), cand("principal-max-rel0.05-2of3")
    tets = {"ref2k": 2600, "ref11k": 11400, "ref80k": 79900}
    exponent = {25.0: 0.1, 50.0: 0.25, 100.0: 0.4}
    cal = [25.0, 50.0, 100.0]
    tables, records = {}, []
    for st, n in tets.items():
        summaries = {
            drifting.name: summary(cfg=candidate_cfg(drifting), velocities=cal),
            steady.name: summary(
                {("d50", 100.0): 5e-3}, cfg=candidate_cfg(steady), velocities=cal, rule="two_of_three_broken"
            ),
            weak.name: summary(  # misses C6 by more than steady: ranked last
                {("d50", 100.0): 7e-3}, cfg=candidate_cfg(weak), velocities=cal
            ),
            lost.name: None
            if st == "ref80k"
            else summary(cfg=candidate_cfg(lost), velocities=cal, rule="two_of_three_broken"),
        }
        statuses = (
            [{"setting": lost.dynamic, "velocity": 50.0, "diverged": True, "message": "run diverged at 9 us"}]
            if st == "ref80k"
            else []
        )
        tables[st] = pm.build_table(STUDY, summaries, passing_gates(), A3_ALL, today_cfg(), stage=st, statuses=statuses)
        h = n ** (-1 / 3) / 2600 ** (-1 / 3)
        for v in cal:
            records.append(_record(st, drifting.dynamic, v, n, 1.5 * h ** -exponent[v]))
            records.append(_record(st, steady.dynamic, v, n, 1.2))
            records.append(_record(st, weak.dynamic, v, n, 1.0 + v / 100))
            if not (st == "ref80k" and v == 50.0):
                records.append(_record(st, lost.dynamic, v, n, 2.0))
    t = refinement_table(tables, records)
    assert list(t["stage"].values) == ["ref2k", "ref11k", "ref80k"]
    np.testing.assert_array_equal(t["n_tets"].values, [2600, 11400, 79900])
    np.testing.assert_array_equal(t["velocity"].values, cal)
    s = t["peak_tensile_gain_median_exponent"]
    np.testing.assert_allclose(s.sel(candidate=drifting.name).values, [0.1, 0.25, 0.4], rtol=1e-9)
    np.testing.assert_allclose(s.sel(candidate=steady.name).values, 0.0, atol=1e-12)
    np.testing.assert_allclose(t["peak_tensile_gain_p90_exponent"].sel(candidate=drifting.name), [0.1, 0.25, 0.4])
    np.testing.assert_allclose(t["peak_cohesion_gain_median_exponent"].values, 0.0, atol=1e-12)
    np.testing.assert_allclose(t["peak_tensile_gain_median"].sel(candidate=weak.name, stage="ref80k"), [1.25, 1.5, 2])
    assert (t["targets_passed"].sel(candidate=drifting.name).values == 6).all()
    assert (t["targets_passed"].sel(candidate=steady.name).values == 5).all()  # C6 missed
    np.testing.assert_array_equal(
        t["rank"].sel(stage="ref80k", candidate=[drifting.name, steady.name, weak.name]), [1, 2, 3]
    )
    # the ref80k table alone selects, the best two of the three scored (top_s2)
    sel = tables["ref80k"]["selected"]
    assert {str(c) for c in sel["candidate"].values[sel.values == 1]} == {drifting.name, steady.name}
    assert int(tables["ref2k"]["selected"].sum()) == 0  # the coarser meshes select none
    # diverged at ref80k: no scores there, its other velocities' gains kept, shown as excluded
    lost_80k = t.sel(candidate=lost.name, stage="ref80k")
    assert int(lost_80k["targets_passed"]) == -1 and (lost_80k["target_passed"].values == -1).all()
    np.testing.assert_array_equal(lost_80k["peak_tensile_gain_median"].values, [2.0, np.nan, 2.0])
    assert "A2" in str(lost_80k["exclusion_reasons"].values)
    assert np.isfinite(t["peak_tensile_gain_median_exponent"].sel(candidate=lost.name, velocity=50.0))  # 2 stages
    md = refinement_markdown(t)
    assert "| face-max-rel0.02-all3 | #1, 6, 3.19 | #1, 6, 3.19 | #1, 6, 3.19 |" in md
    # 4th where the one that diverges at ref80k is still ranked (2nd: one factor more), 3rd at ref80k
    assert "| spring-current-cd0-all3 | #4, 5, 7 | #4, 5, 7 | #3, 5, 7 |" in md
    assert "| principal-max-rel0.05-2of3 | #2, 6, 3.19 | #2, 6, 3.19 | excluded (A2 [diverged: 50 m/s" in md
    assert "| face-max-rel0.02-all3 | 100 | 1.5 |" in md and "| 0.40 |" in md and "79,900 tets" in md
    assert md.count("exponent s (g ~ h^-s)") == 3  # median and p90 tensile, median cohesion
    # the files the rule writes: the CSV has a row per candidate, stage and velocity with the exponents
    import pandas as pd

    from cdem.io import write_netcdf_atomic
    from cdem.studies.records import write_record
    from cdem.studies.refinement import write_refinement

    table_paths = [write_netcdf_atomic(tb, tmp_path / f"{st}.nc") for st, tb in tables.items()]
    record_paths = [tmp_path / f"r{i}.nc" for i in range(len(records))]
    for r, path in zip(records, record_paths):
        write_record(r, path)
    write_refinement(table_paths, record_paths, tmp_path / "ref.nc", tmp_path / "ref.csv", tmp_path / "ref.md")
    df = pd.read_csv(tmp_path / "ref.csv")
    assert len(df) == 4 * 3 * 3 and {"n_tets", "peak_tensile_gain_median_exponent"} <= set(df.columns)
    row = df[(df.candidate == drifting.name) & (df.stage == "ref80k") & (df.velocity == 100.0)]
    assert float(row["peak_tensile_gain_median_exponent"].iloc[0]) == pytest.approx(0.4)
    assert (tmp_path / "ref.md").read_text() == md
    # the stage table refuses summaries from two meshes (one stage is one mesh)
    on = {
        drifting.name: summary(cfg=candidate_cfg(drifting), velocities=cal).assign(
            n_tets=("impact_velocity", [79900.0] * 3)
        ),
        weak.name: summary(cfg=candidate_cfg(weak), velocities=cal).assign(n_tets=("impact_velocity", [79901.0] * 3)),
    }
    with pytest.raises(ValueError, match="ref80k: the summaries are on meshes of different sizes"):
        pm.build_table(STUDY, on, passing_gates(), A3_ALL, today_cfg(), stage="ref80k")
    records[0] = _record("ref2k", drifting.dynamic, 25.0, 2700, 1.5)  # a stale record on another mesh
    with pytest.raises(ValueError, match="ref2k: records on meshes of (2700 and 2600|2600 and 2700) tets"):
        refinement_table(tables, records)


def test_a_tie_at_the_s2_cut_off_is_broken_by_name_and_said():
    """Two candidates equal on every criterion of §3.3 (the same summary, the same number of
    factors changed) share rank 2 behind a better one; top_s2 = 2 takes the first by name,
    and the table says the cut-off fell in a tie (Amendment 5, second correction)."""
    best, b, a = cand("principal-max-rel0.02-all3"), cand("face-max-rel0.02-all3"), cand("centroid-max-rel0.02-all3")
    assert a.factors_changed() == b.factors_changed()
    cal = [25.0, 50.0, 100.0]
    summaries = {best.name: summary(cfg=candidate_cfg(best), velocities=cal)}
    for c in (a, b):
        summaries[c.name] = summary({("d50", 100.0): 5e-3}, cfg=candidate_cfg(c), velocities=cal)
    t = pm.build_table(STUDY, summaries, passing_gates(), A3_ALL, today_cfg(), stage="ref80k")
    at = lambda var, name: t[var].sel(candidate=name).values.item()  # noqa: E731
    assert [at("rank", c.name) for c in (best, a, b)] == [1, 2, 2]
    assert [at("selected", c.name) for c in (best, a, b)] == [1, 1, 0]  # 'centroid...' before 'face...'
    assert t.attrs["selection_tie_at_cutoff"] == 1
    assert "tie in rank at the cut-off of" in pm.table_markdown(t)
    del summaries[b.name]  # no tie: the flag stays down
    assert (
        pm.build_table(STUDY, summaries, passing_gates(), A3_ALL, today_cfg(), stage="ref80k").attrs[
            "selection_tie_at_cutoff"
        ]
        == 0
    )


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_refinement_check_runs_the_best_of_each_pair_at_the_calibration_velocities(tmp_path):
    """The refinement stages take the best admissible candidate of each measure x memory
    pair from the kept S1a table (no run of today's model, Amendment 3.2), at 25, 50 and
    100 m/s only."""
    import pandas as pd

    repo, kept = _clone_with_kept_gates(tmp_path)  # config/paper_match.yaml sets the meshes (Amendment 4)
    rows = [  # two of the pair face/max; the better one goes on
        ("face-max-cd0-all3", 2, 1, "face", "max"),
        ("face-max-rel0.05-2of3", 5, 1, "face", "max"),
        ("centroid-max-rel0.05-2of3", 1, 1, "centroid", "max"),
        ("spring-current-rel0.05-all3", 9, 1, "spring", "current"),
        ("spring-current-cl0.05-all3", 0, 0, "spring", "current"),  # today's: inadmissible, still run
    ]
    frame = pd.DataFrame(rows, columns=["candidate", "rank", "admissible", "strain_rate_measure", "strain_rate_memory"])
    frame.assign(selected=0).to_csv(kept / "table.csv", index=False)
    proc, counts = clone_dry_run(repo, "paper_match_refinement")
    # 3 settings (the 3 pairs' best; no reference run, Amendment 2.3) x 3 stages x 3 velocities
    assert counts["paper_match_run"] == 27 and counts["paper_match_record"] == 27
    assert counts["paper_match_table"] == 3 and counts["paper_match_mesh"] == 3
    assert counts["paper_match_refinement"] == 1
    assert counts["paper_match_crosscheck"] == 9  # the paper-mesh stage's runs only, kept with their records
    out = proc.stdout
    assert "crosscheck/ref80k/face-max-cd0/v100.nc" in out and "crosscheck/ref11k" not in out
    assert "ref80k/runs/face-max-cd0/v100.nc" in out and "face-max-rel0.05" not in out
    assert "ref2k/runs/spring-current-rel0.05/v25.nc" in out and "spring-current-cl0.05" not in out
    assert "v75.nc" not in out and "v150.nc" not in out


def test_s2_table_scores_the_ensemble_mean_and_counts_members():
    """S2 (§4): scored on the member mean; a target counts only if at least 3 of 5 members
    meet it too.  A: mean D50(100) 3.44 mm in the band but only 2 members in it; B: 4."""
    a, b = cand("face-max-rel0.02-all3"), cand("centroid-max-cd0-2of3")
    d50 = {a: [3.0, 3.1, 4.5, 4.6, 2.0], b: [3.0, 3.2, 3.3, 3.4, 4.5]}
    members = {
        c.name: [summary({("d50", 100.0): x * 1e-3}, cfg=candidate_cfg(c), rule=c.fragment_rule) for x in d50[c]]
        for c in (a, b)
    }
    means = {n: pm.ensemble_mean_summary(m) for n, m in members.items()}
    assert float(means[a.name]["d50"].sel(impact_velocity=100.0)) == pytest.approx(3.44e-3)
    study = dict(STUDY, s2_min_members=3)
    t = pm.build_table(study, means, passing_gates(), A3_ALL, today_cfg(), stage="s2", member_summaries=members)
    at = lambda var, name: t[var].sel(candidate=name).values.item()  # noqa: E731
    assert int(t["target_member_passes"].sel(candidate=a.name, target="C6")) == 2
    assert int(t["target_member_passes"].sel(candidate=b.name, target="C6")) == 4
    assert at("targets_passed", a.name) == 5 and at("targets_passed", b.name) == 6
    assert at("rank", b.name) == 1 and at("selected", b.name) == 1 and at("selected", a.name) == 0
    assert pm.ensemble_mean_summary([members[a.name][0], None]) is None
    worst = summary(residual=0.008, cfg=candidate_cfg(a))  # A1 holds for every run, not for the mean
    mixed = pm.ensemble_mean_summary([members[a.name][0], worst])
    assert float(mixed["max_abs_energy_residual_fraction"].max()) == 0.008


def test_s2_member_stages_stack_the_member_keys():
    study = dict(
        STUDY,
        mesh={**STUDY["mesh"], "s2": ["mesh.target_tets=79901"]},
        s2_members=[["mesh.gmsh_seed=0"], ["mesh.gmsh_seed=1", 'mesh.algorithm="hxt"']],
    )
    assert pm.member_stages(study) == ["s2m0", "s2m1"]
    assert pm.stage_sets(study, "s2m1") == ["mesh.target_tets=79901", "mesh.gmsh_seed=1", 'mesh.algorithm="hxt"']
    assert pm.base_stage("s2m1") == "s2" and pm.stage_velocities(study, "s2m0") == [25.0, 50.0, 100.0]  # Amendment 5


def _clone_for_s2(tmp_path, s2_mesh, extra=""):
    """A fresh-clone copy with kept gates, S2 set up (mesh.s2 = ``s2_mesh``, two members:
    gmsh_seed 0 and gmsh_seed 1 with HXT, ``extra`` config lines) and a kept ref80k table
    that selects centroid-max-rel0.05-2of3 and face-max-cd0-all3."""
    import pandas as pd

    repo, kept = _clone_with_kept_gates(tmp_path)
    cfg = repo / "config" / "paper_match.yaml"
    text = study_text_without_s2(cfg).replace("mesh:\n", f"mesh:\n  s2: {s2_mesh}\n", 1)
    text += "s2_members:\n  - {mesh.gmsh_seed: 0}\n  - {mesh.gmsh_seed: 1, mesh.algorithm: hxt}\ns2_min_members: 2\n"
    cfg.write_text(text + extra)
    chosen = ["centroid-max-rel0.05-2of3", "face-max-cd0-all3"]
    names = [c.name for c in pm.candidates(STUDY["factors"])]
    ref80k = kept.parent / "ref80k"
    ref80k.mkdir()
    pd.DataFrame({"candidate": names, "selected": [int(n in chosen) for n in names]}).to_csv(
        ref80k / "table.csv", index=False
    )
    return repo, kept, ref80k


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_s2_runs_every_member_mesh_from_the_kept_refinement_table(tmp_path):
    """S2 takes the ref80k table's selection and today's model to every member mesh; with
    every member record kept but one, only that run is scheduled, and one S2 table."""

    repo, kept, _ = _clone_for_s2(tmp_path, "{mesh.element_size: 3.0e-3}")
    for member in ("s2m0", "s2m1"):
        for s in ("centroid-max-rel0.05", "face-max-cd0", "spring-current-cl0.05"):
            (kept.parent / member / s).mkdir(parents=True)
            for v in ("25", "50", "75", "100", "125", "150"):
                if (member, s, v) != ("s2m1", "face-max-cd0", "75"):
                    (kept.parent / member / s / f"v{v}.nc").write_bytes(b"kept record")
    proc, counts = clone_dry_run(repo, "paper_match_s2")
    assert counts["paper_match_run"] == 1 and counts["paper_match_mesh"] == 1
    assert counts["paper_match_summary"] == 6  # (2 chosen + today's) x 2 members
    assert counts["paper_match_s2_table"] == 1 and "paper_match_table" not in counts
    out = proc.stdout
    assert "s2m1/runs/face-max-cd0/v75.nc" in out and "mesh.algorithm" in out
    assert "--stage s2 --members 2" in out


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_s2_reuses_the_kept_refinement_records_of_the_same_run(tmp_path):
    """With s2_reuse: [ref80k], an S2 member whose mesh and numerics are ref80k's takes the
    kept ref80k record of the same run (its config checked) instead of running it again;
    a record made with another mesh, a diverged one, the other member and today's model
    (not in ref80k) are run."""
    from test_summary_figures import make_fragments, make_run

    from cdem.studies import records as rec

    ref80k_sets = STUDY["mesh"]["ref80k"]
    s2 = "{" + ", ".join(f"{k}: {v}" for k, v in (x.split("=", 1) for x in ref80k_sets) if k != "mesh.gmsh_seed") + "}"
    repo, kept, ref80k = _clone_for_s2(tmp_path, s2, "s2_reuse: [ref80k]\n")
    settings = {c.dynamic: c for c in pm.candidates(STUDY["factors"])}

    def record(setting, v, extra=()):
        sets = [*ref80k_sets, *settings[setting].run_sets(), f"scene.velocities=[{v}]", *extra]
        run_cfg = load_config(REPO / "config" / "config.yaml", sets)
        run = make_run(tmp_path / f"run_{setting}_{v}.nc", float(v), cfg=run_cfg)
        frags = {
            r: make_fragments(tmp_path / f"f_{setting}_{v}_{r}.nc", float(v), cfg=run_cfg, rule=r)
            for r in pm.FRAGMENT_RULES
        }
        r = rec.run_record(run, frags, dict(stage="ref80k", setting=setting, velocity=v))
        (ref80k / setting).mkdir(exist_ok=True)
        rec.write_record(r, ref80k / setting / f"v{v}.nc")

    for v in (25, 50, 100):
        record("centroid-max-rel0.05", v)
    record("face-max-cd0", 25, extra=["mesh.gmsh_seed=5"])  # another mesh: not the same run
    (ref80k / "face-max-cd0").mkdir(exist_ok=True)
    rec.write_record(
        rec.diverged_record(dict(stage="ref80k", setting="face-max-cd0", velocity=50), 50.0, {"message": "x"}),
        ref80k / "face-max-cd0" / "v50.nc",
    )
    proc, counts = clone_dry_run(repo, "paper_match_s2")
    assert counts["paper_match_reuse"] == 3
    assert counts["paper_match_run"] == 3 * 2 * 6 - 3  # (2 chosen + today's) x 2 members x 6 velocities
    out = proc.stdout
    for v in (25, 50, 100):
        assert f"reused/s2m0/centroid-max-rel0.05/v{v}.nc" in out
        assert f"s2m0/runs/centroid-max-rel0.05/v{v}.nc" not in out
    assert "s2m0/runs/face-max-cd0/v25.nc" in out and "s2m0/runs/face-max-cd0/v50.nc" in out

    # section 5's cross-check of the committed winner reads a reused run's kept ref80k
    # cross-check and schedules the cross-checks of the winner's other runs only
    import pandas as pd

    for v in (25, 50, 100):
        crosscheck = repo / "records" / "paper_match" / "crosscheck" / "ref80k" / "centroid-max-rel0.05" / f"v{v}.nc"
        crosscheck.parent.mkdir(parents=True, exist_ok=True)
        crosscheck.write_bytes(b"")
    (kept.parent / "s2").mkdir()
    pd.DataFrame({"candidate": ["centroid-max-rel0.05-2of3", "face-max-cd0-all3"], "rank": [1, 2]}).to_csv(
        kept.parent / "s2" / "table.csv", index=False
    )
    doc = repo / "docs" / "paper_match.md"
    doc.write_text(doc.read_text() + "\nS2 winner: `centroid-max-rel0.05-2of3`\n")
    _commit_clone(repo)
    proc, counts = clone_dry_run(repo, "paper_match_crosscheck_winner")
    assert counts["paper_match_crosscheck_winner"] == 1
    assert counts["paper_match_crosscheck"] == 3 + 6  # s2m0 at 75, 125, 150 m/s; s2m1 at all six
    out = proc.stdout
    assert "records/paper_match/crosscheck/ref80k/centroid-max-rel0.05/v25.nc" in out
    assert "crosscheck/s2m0/centroid-max-rel0.05/v25.nc" not in out
    assert "crosscheck/s2m0/centroid-max-rel0.05/v150.nc" in out and "crosscheck/s2m1/face-max-cd0" not in out
    assert "--labels " + " ".join(["s2m0"] * 6 + ["s2m1"] * 6) in out


def test_write_table_groups_member_summaries_candidate_by_candidate(tmp_path):
    from cdem.io import write_netcdf_atomic

    a, b = cand("face-max-rel0.02-all3"), cand("face-max-cd0-all3")
    paths = []
    for c, d50s in ((a, (3.0, 3.2)), (b, (9.0, 9.5))):  # b misses C6 in both members
        for k, x in enumerate(d50s):
            ds = summary({("d50", 100.0): x * 1e-3}, cfg=candidate_cfg(c))
            paths.append(str(write_netcdf_atomic(ds, tmp_path / f"{c.name}-m{k}.nc")))
    gates = []
    for lv in STUDY["factors"]["damping"]:
        p = tmp_path / f"{lv.name}.json"
        p.write_text(json.dumps({"damping_level": lv.name, "pass": True}))
        gates.append(str(p))
    cfg = tmp_path / "pm.yaml"
    text = study_text_without_s2().replace("mesh:\n", "mesh:\n  s2: {mesh.element_size: 3.0e-3}\n", 1)
    cfg.write_text(text + "s2_members:\n  - {mesh.gmsh_seed: 0}\n  - {mesh.gmsh_seed: 1}\ns2_min_members: 2\n")
    args = (str(cfg), [a.name, b.name], paths, gates, tmp_path / "s2.nc")
    t = pm.write_table(*args, today_path=str(REPO / "config" / "config.yaml"), stage="s2", members=2, a3_path=None)
    assert float(t["target_value"].sel(candidate=a.name, target="C6")) == pytest.approx(3.1e-3)
    assert float(t["target_value"].sel(candidate=b.name, target="C6")) == pytest.approx(9.25e-3)
    assert int(t["target_member_passes"].sel(candidate=b.name, target="C6")) == 0
    with pytest.raises(pm.EnsembleInputError, match="2 member summaries per candidate"):
        pm.write_table(str(cfg), [a.name, b.name], paths[:3], gates, tmp_path / "x.nc", stage="s2", members=2)


def test_held_out_report_over_members():
    """H1-H6 on the members' mean and per member: D50(150) of 0.84, 0.84, 1.5 mm gives a
    mean of 1.06 mm (outside the ±25 % band) while two of three members pass."""
    from cdem.studies.held_out import held_out_markdown, held_out_report

    c = cand("face-max-rel0.02-all3")
    members = [(summary({("d50", 150.0): x * 1e-3}, cfg=candidate_cfg(c)), {}) for x in (0.84, 0.84, 1.5)]
    rep = held_out_report({c.name: members})[c.name]
    assert rep["H1"]["pass_on_mean"] is False
    assert rep["H1"]["members_passing"] == 2 and rep["H1"]["members_evaluated"] == 3
    assert rep["H1"]["mean"] == pytest.approx(1.06e-3) and rep["H1"]["max"] == pytest.approx(1.5e-3)
    assert rep["H1"]["std"] == pytest.approx(np.std([0.84e-3, 0.84e-3, 1.5e-3], ddof=1))
    assert rep["H2"]["pass_on_mean"] is True and rep["H12"]["members_evaluated"] == 0  # no histories
    md = held_out_markdown({c.name: rep}, c.name)
    assert "| H1 | fail | 2/3 | 1.06 ± 0.38 (0.84–1.5) mm | 0.84 mm |" in md
    diverged = held_out_report({c.name: [members[0], (None, {})]})[c.name]  # reported from the member that ran
    assert diverged["H1"]["members_diverged"] == 1 and diverged["H1"]["members_evaluated"] == 1
    assert "error" in held_out_report({c.name: [(None, {})]})[c.name]


def test_the_committed_s2_winner_is_the_kept_tables_rank_1():
    """The repository's S2 winner (section 5): the kept S2 table has exactly one candidate
    of rank 1, docs/paper_match.md names it with the winner line, and names no other one.
    (Before the winner was committed this test checked that the held-out runs waited for
    it; that gate is tested on a clone in
    test_amended_s2_runs_the_calibration_velocities_then_the_committed_winners_held_out_runs.)"""
    import re

    import pandas as pd

    table = pd.read_csv(REPO / "records" / "paper_match" / "s2" / "table.csv")
    rank1 = table.loc[table["rank"] == 1, "candidate"].tolist()
    assert len(rank1) == 1
    named = re.findall(r"^S2 winner: `([^`]+)`", (REPO / "docs" / "paper_match.md").read_text(), re.M)
    assert named == rank1 == ["face-max-rel0.05-2of3"]
    assert bool(table.loc[table["rank"] == 1, "admissible"].item())


def test_s2_members_from_the_mesh_ensemble_file(tmp_path):
    text = study_text_without_s2().replace("mesh:\n", "mesh:\n  s2: {mesh.target_tets: 79901}\n", 1)
    (tmp_path / "config").mkdir()
    cfg = tmp_path / "config" / "paper_match.yaml"
    cfg.write_text(text + "s2_members: config/paper_match_s2_meshes.yaml\n")
    shutil.copy(REPO / "config" / "paper_match_s2_meshes.yaml", tmp_path / "config")
    study = pm.load_paper_match_config(cfg)
    assert len(study["s2_members"]) == 5 and pm.member_stages(study)[-1] == "s2m4"
    assert study["s2_members"][0][0] == "mesh.target_tets=79901"  # the file's size reaches every member
    assert 'mesh.algorithm="hxt"' in pm.stage_sets(study, "s2m2")
    cfg.write_text(text + "s2_members: config/nothing.yaml\n")
    with pytest.raises(pm.EnsembleInputError, match="s2_members.*no such file"):
        pm.load_paper_match_config(cfg)


# ---------------------------------------------------------------------------
# Amendment 5: S2 at the calibration velocities, the winner's and today's held-out runs
def _amended_study(tmp_path, extra):
    cfg = tmp_path / "pm.yaml"
    text = study_text_without_s2().replace("mesh:\n", "mesh:\n  s2: {mesh.element_size: 3.0e-3}\n", 1)
    members = "s2_members:\n  - {mesh.gmsh_seed: 0}\n  - {mesh.gmsh_seed: 1}\n  - {mesh.gmsh_seed: 2}\n"
    cfg.write_text(text + members + "s2_min_members: 2\n" + extra)
    return cfg


def test_s2_velocities_and_reference_members_are_checked(tmp_path):
    study = pm.load_paper_match_config(
        _amended_study(tmp_path, "s2_velocities: [100, 25, 50]\ns2_reference_members: [0]\n"), VELOCITIES
    )
    assert study["s2_velocities"] == [25.0, 50.0, 100.0]  # in the study's order
    assert study["s2_reference_members"] == [0]
    assert pm.stage_velocities(study, "s2") == pm.stage_velocities(study, "s2m2") == [25.0, 50.0, 100.0]
    default = pm.load_paper_match_config(_amended_study(tmp_path, ""), VELOCITIES)
    assert default["s2_velocities"] == VELOCITIES and default["s2_reference_members"] == [0, 1, 2]
    for bad, key in (
        ("s2_velocities: [25, 50]\n", "s2_velocities"),  # C6 needs 100 m/s
        ("s2_velocities: [25, 50, 100, 110]\n", "s2_velocities"),  # not a velocity of the study
        ("s2_reference_members: [3]\n", "s2_reference_members"),  # three members: 0, 1, 2
        ("s2_reference_members: []\n", "s2_reference_members"),
        ("s2_reference_members: [0, 0]\n", "s2_reference_members"),
    ):
        with pytest.raises(pm.EnsembleInputError, match=key):
            pm.load_paper_match_config(_amended_study(tmp_path, bad), VELOCITIES)


def test_setting_velocities_of_the_amended_s2(tmp_path):
    study = pm.load_paper_match_config(
        _amended_study(tmp_path, "s2_velocities: [25, 50, 100]\ns2_reference_members: [0]\n"), VELOCITIES
    )
    today = pm.today_candidate(study["factors"]).dynamic
    calib = [25.0, 50.0, 100.0]
    assert pm.setting_velocities(study, "s2m0", today) == VELOCITIES  # the reference member
    assert pm.setting_velocities(study, "s2m1", today) == calib
    assert pm.setting_velocities(study, "s2m1", "face-max-cd0") == calib  # a candidate before the table
    assert pm.setting_velocities(study, "s2m1", "face-max-cd0", winner="face-max-cd0") == VELOCITIES
    assert pm.setting_velocities(study, "s2m1", "centroid-max-rel0.05", winner="face-max-cd0") == calib
    assert (
        pm.setting_velocities(study, "ref80k", today) == calib
        and pm.setting_velocities(study, "s1b", today) == VELOCITIES
    )
    assert pm.held_out_members(study, 0) == [0, 1, 2] and pm.held_out_members(study, 1) == [0]


def test_the_study_config_is_amendment_5():
    """config/paper_match.yaml holds S2 as Amendment 5 fixed it: the 2 best, members 1, 3
    and 4 of the mesh file, the mean and 2 of 3, the calibration velocities, today's model
    at every velocity on member 1 only: 33 new runs (member 1's candidate runs are the kept
    ref80k records)."""
    import yaml

    study = pm.load_paper_match_config(REPO / "config" / "paper_match.yaml")
    assert (study["top_s2"], study["s2_min_members"], study["s2_reuse"]) == (2, 2, ["ref80k"])
    assert study["s2_velocities"] == [25.0, 50.0, 100.0] and study["s2_reference_members"] == [0]
    listed = yaml.safe_load((REPO / "config" / "paper_match_s2_meshes.yaml").read_text())["members"]
    assert study["s2_members"] == [[f"{k}={json.dumps(v)}" for k, v in listed[i].items()] for i in (0, 2, 3)]
    sets = lambda stage: dict(kv.split("=", 1) for kv in pm.stage_sets(study, stage))  # noqa: E731
    assert sets("s2m0") == {**sets("ref80k"), "mesh.algorithm": '"delaunay"'}  # member 1: ref80k's mesh
    members = pm.member_stages(study)
    today = pm.today_candidate(study["factors"]).dynamic
    calib = len(study["s2_velocities"])
    candidates_new = study["top_s2"] * (len(members) - 1) * calib
    today_runs = sum(len(pm.setting_velocities(study, m, today)) for m in members)
    winner_extra = sum(len(pm.setting_velocities(study, m, "w", winner="w")) - calib for m in members)
    assert (candidates_new, today_runs, winner_extra) == (12, 12, 9)
    assert candidates_new + today_runs + winner_extra == 33


def test_s2_table_scores_only_the_s2_velocities(tmp_path):
    """A member summary with more velocities (the winner's held-out runs, today's model on
    the reference member) gives the same S2 table as the calibration velocities alone."""
    from cdem.io import write_netcdf_atomic

    cfg = _amended_study(tmp_path, "s2_velocities: [25, 50, 100]\n")
    a = cand("face-max-rel0.02-all3")
    gates = []
    for lv in STUDY["factors"]["damping"]:
        p = tmp_path / f"{lv.name}.json"
        p.write_text(json.dumps({"damping_level": lv.name, "pass": True}))
        gates.append(str(p))
    tables = []
    for label, first in (("all six", VELOCITIES), ("calibration", [25.0, 50.0, 100.0])):
        paths = []
        for k, x in enumerate((3.0, 3.2, 3.4)):
            vels = first if k == 0 else [25.0, 50.0, 100.0]
            ds = summary({("d50", 100.0): x * 1e-3}, velocities=vels, cfg=candidate_cfg(a))
            paths.append(str(write_netcdf_atomic(ds, tmp_path / f"{label}-m{k}.nc")))
        t = pm.write_table(
            str(cfg),
            [a.name],
            paths,
            gates,
            tmp_path / f"{label}.nc",
            today_path=str(REPO / "config" / "config.yaml"),
            stage="s2",
            members=3,
        )
        tables.append(t)
    assert float(tables[0]["target_value"].sel(candidate=a.name, target="C6")) == pytest.approx(3.2e-3)
    for var in ("target_value", "target_passed", "target_member_passes", "rank", "admissible"):
        np.testing.assert_array_equal(tables[0][var].values, tables[1][var].values)


def _history_record(path, stage, setting, velocity, early, final, reused_from=None):
    """A run record with the degree histories H12 reads: both degrees at ``early`` (a
    fraction of ``final``) from 20 us on, ``final`` at the end (0.5 us output spacing)."""
    from cdem.studies import records as rec

    t = np.arange(0.0, 150.67e-6, 0.5e-6)
    degree = np.where(t < 19.9e-6, 0.0, early * final)
    degree[-1] = final
    attrs = {"cdem_kind": rec.KIND, "record_stage": stage, "record_setting": setting, "impact_velocity": velocity}
    if reused_from:
        attrs["record_reused_from"] = reused_from
    ds = xr.Dataset(
        {"fracture_degree_history": ("time", degree), "damage_degree_history": ("time", degree)},
        coords={"time": t},
        attrs=attrs,
    )
    return str(rec.write_record(ds, path))


def test_held_out_reads_today_on_the_reference_members_only(tmp_path):
    """Today's model on the reference member only; H12 from each member's own records (a
    member-1 record reused from ref80k keyed like the member's own); H7 reported with its
    values and no verdict; H8-H12's values in the report; a missing record refused."""
    import pandas as pd

    from cdem.io import write_netcdf_atomic
    from cdem.studies.held_out import write_held_out

    w, today = cand("face-max-rel0.02-all3"), pm.today_candidate(STUDY["factors"])
    table = tmp_path / "s2.csv"
    pd.DataFrame({"candidate": [w.name, today.name], "rank": [1, 2]}).to_csv(table, index=False)
    paths = [
        str(write_netcdf_atomic(summary({("d50", 150.0): x * 1e-3}, cfg=candidate_cfg(c)), tmp_path / f"{n}.nc"))
        for c, x, n in ((w, 0.84, "w0"), (w, 0.84, "w1"), (w, 1.5, "w2"), (today, 2.0, "t0"))
    ]
    records = []
    for c, k, early in ((w, 0, 0.9), (w, 1, 0.9), (w, 2, 0.5), (today, 0, 0.9)):
        for v in VELOCITIES:
            reused = "ref80k: docs/x.nc" if (c, k) == (w, 0) else None
            setting = c.name.rsplit("-", 1)[0]
            records.append(
                _history_record(tmp_path / f"r-{c.name}-{k}-{v:g}.nc", f"s2m{k}", setting, v, early, 0.4, reused)
            )
    args = (str(table), [w.name, today.name], paths, records, 3, tmp_path / "h.json", tmp_path / "h.md")
    _, report = write_held_out(*args, reference_members=[0])
    assert report[w.name]["H1"]["members_evaluated"] == 3
    assert report[today.name]["H1"]["members_evaluated"] == 1
    assert report[today.name]["H1"]["mean"] == pytest.approx(2.0e-3) and math.isnan(report[today.name]["H1"]["std"])
    # H12: 90 % of the final degrees by 20 us on members 1 and 2, 50 % on member 3
    h12 = report[w.name]["H12"]
    assert (h12["members_passing"], h12["members_evaluated"], h12["pass_on_mean"]) == (2, 3, None)
    assert h12["per_member"][2]["ratios"]["fracture_degree(150)"] == pytest.approx(0.5)
    md = (tmp_path / "h.md").read_text()
    assert md.count("One mesh only") == 1 and (report[w.name]["members"], report[today.name]["members"]) == (3, 1)
    assert "| H7 | report | — |" in md and "| H12 | — | 2/3 |" in md
    assert "largest(75) 80 ± 0 (80–80) %" in md  # the summaries' largest(75), 0.8 on every member
    assert "D50(100, 125, 150) = 3.19, 1.6, 1.06 mm" in md  # member D50(150) 0.84, 0.84, 1.5 mm: mean 1.06
    assert (
        "| H12, member 3 that ran | degree at 20 µs over its final value: lowest fracture_degree(50) 50 % of 10" in md
    )
    saved = json.loads((tmp_path / "h.json").read_text())
    assert saved["report"][today.name]["H1"]["std"] is None  # JSON: null, not NaN
    with pytest.raises(pm.EnsembleInputError, match=r"on s2m2: run records .* at \[25.0, 50.0, 75.0, 100.0, 125.0\]"):
        write_held_out(*args[:3], records[:17] + records[18:], *args[4:], reference_members=[0])
    with pytest.raises(pm.EnsembleInputError, match="the others on members"):
        write_held_out(*args)  # default: today's model on all three members, six summaries expected
    with pytest.raises(pm.EnsembleInputError, match="reference members"):
        write_held_out(*args, reference_members=[3])


def _commit_clone(repo):
    """Make the fresh-clone copy a git repository with everything committed."""
    git = ["git", "-c", "user.name=test", "-c", "user.email=test@example.org"]
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    subprocess.run(git + ["add", "-A"], cwd=repo, check=True)
    subprocess.run(git + ["commit", "-q", "-m", "S2 table"], cwd=repo, check=True)


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
def test_amended_s2_runs_the_calibration_velocities_then_the_committed_winners_held_out_runs(tmp_path):
    """Amendment 5: the S2 table needs only the calibration velocities (25, 50, 100 m/s) of
    every candidate and of today's model on every member; the held-out runs (the winner's
    other velocities on every member, today's on the reference member) start only once the
    kept S2 table is committed with the winner named in docs/paper_match.md."""
    import pandas as pd

    extra = "s2_velocities: [25, 50, 100]\ns2_reference_members: [0]\n"
    repo, kept, _ = _clone_for_s2(tmp_path, "{mesh.element_size: 3.0e-3}", extra)
    proc, counts = clone_dry_run(repo, "paper_match_s2")
    assert counts["paper_match_run"] == 2 * 2 * 3 + 2 * 3  # candidates and today's model, both members
    assert counts["paper_match_crosscheck"] == counts["paper_match_run"]  # every S2 member is a paper mesh
    out = proc.stdout
    assert "s2m0/runs/spring-current-cl0.05/v100.nc" in out and "s2m0/runs/spring-current-cl0.05/v150.nc" not in out
    assert "s2m1/runs/spring-current-cl0.05/v100.nc" in out and "s2m0/runs/face-max-cd0/v75.nc" not in out

    s2 = kept.parent / "s2"
    s2.mkdir()
    pd.DataFrame({"candidate": ["face-max-cd0-all3", "centroid-max-rel0.05-2of3"], "rank": [1, 2]}).to_csv(
        s2 / "table.csv", index=False
    )
    _, counts = clone_dry_run(repo, "paper_match_s2")
    assert counts["paper_match_run"] == 2 * 2 * 3 + 2 * 3  # a kept table alone starts no held-out run

    def held_out_refusal(target="paper_match_held_out"):
        """The output of a section-5 dry run, which must refuse before the winner is committed."""
        proc = subprocess.run(
            [str(Path(sys.executable).with_name("snakemake")), "-n", target, "--cores", "1"],
            cwd=repo,
            capture_output=True,
            text=True,
            timeout=300,
        )
        out = proc.stdout + proc.stderr
        assert proc.returncode != 0 and "wait for the committed S2 winner" in out
        return out

    held_out_refusal()  # the table is kept but not committed
    held_out_refusal("paper_match_crosscheck_winner")  # nor the winner's cross-check
    held_out_refusal("paper_match_targets")  # nor the paper's statements on the winner's ensemble
    _commit_clone(repo)  # committed, but the doc does not name the winner yet
    assert "S2 winner: `face-max-cd0-all3`" in held_out_refusal()
    doc = repo / "docs" / "paper_match.md"
    doc.write_text(doc.read_text() + "\nS2 winner: `face-max-cd0-all3`\n")
    _commit_clone(repo)
    proc, counts = clone_dry_run(repo, "paper_match_held_out")
    assert counts["paper_match_held_out"] == 1 and counts["paper_match_held_out_summary"] == 3
    assert counts["paper_match_run"] == 2 * 6 + 6  # the winner on both members, today's on s2m0
    assert (
        "s2m1/runs/face-max-cd0/v150.nc" in proc.stdout and "s2m1/runs/centroid-max-rel0.05/v150.nc" not in proc.stdout
    )
    assert "--reference-members 0" in proc.stdout
    proc, counts = clone_dry_run(repo, "paper_match_targets")  # the winner's two members, all six velocities
    assert counts["paper_match_targets"] == 1 and counts["paper_match_held_out_summary"] == 2
    assert (
        counts["paper_match_run"] == 2 * 6
        and "s2m1/held_out_summaries/face-max-cd0/any_spring_intact.nc" in proc.stdout
    )
    _, counts = clone_dry_run(repo, "paper_match_s2")
    assert counts["paper_match_run"] == 2 * 2 * 3 + 2 * 3  # the S2 table still needs only the calibration runs


@pytest.mark.parametrize(
    "edit, where",
    [
        (("top_s1a: 8", "top_s1a: 0"), "top_s1a"),
        (("stage: ", "stage: s9 #"), "stage"),
        (("velocities:", "velocitiez:"), "velocit"),
        (("threads_per_run: 1", "threads_per_run: 1.5"), "threads_per_run"),
    ],
)
def test_the_study_config_is_checked_against_its_json_schema(edit, where, tmp_path):
    """config/paper_match.yaml's types, ranges and keys by its JSON Schema (the error names
    the file and the key), like the main config's."""
    text = (REPO / "config" / "paper_match.yaml").read_text()
    assert edit[0] in text, edit
    bad = tmp_path / "paper_match.yaml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(pm.EnsembleInputError, match=where):
        pm.load_paper_match_config(bad, [25, 50, 75, 100, 125, 150])
