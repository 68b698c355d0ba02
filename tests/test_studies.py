"""The studies (src/cdem/studies/): metric, error and Pareto helpers on hand-made
numbers, the stability classification on a tiny mesh, and dry runs of the targets."""

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from cdem.config import load_config
from cdem.mesh import sphere_mesh
from cdem.studies import common, convergence, stability

REPO = Path(__file__).resolve().parents[1]
#: the S2 winner, the default since 2026-12-24 (the stability map ran with it)
S2_WINNER = [
    "numerics.strain_rate_measure=face",
    "numerics.strain_rate_memory=max",
    "numerics.damping=local_relative",
    "numerics.local_damping=0.05",
]


def test_relative_and_absolute_errors():
    assert np.allclose(common.relative_error([1.1, 0.9, 1.0], 1.0), [0.1, 0.1, 0.0])
    assert np.allclose(common.absolute_error([0.50, 0.45], 0.48), [0.02, 0.03])
    assert np.isnan(common.relative_error([1.0], 0.0)).all()
    assert np.isnan(common.relative_error([1.0], math.nan)).all()


def test_pareto_front_hand_made():
    cost = [1.0, 2.0, 3.0, 4.0, 2.5, 5.0, math.nan]
    error = [0.5, 0.3, 0.35, 0.1, 0.3, 0.1, 0.0]
    # 1: (1, .5) front; 2: (2, .3) front; 3: dominated by 2; 4: (4, .1) front;
    # 5: (2.5, .3) dominated by 2 (same error, more cost); 6: dominated by 4; NaN never
    assert common.pareto_front(cost, error).tolist() == [0, 1, 3]
    assert common.pareto_front([], []).tolist() == []


def test_cheapest_within_tolerance():
    cost = np.array([10.0, 1.0, 5.0, 100.0])
    errors = {"d50": np.array([0.05, 0.30, 0.08, 0.0]), "fracture_degree": np.array([0.01, 0.01, 0.06, 0.0])}
    tol = {"d50": 0.10, "fracture_degree": 0.05}
    assert common.cheapest_within(cost, errors, tol) == 0  # 1 fails d50, 2 fails D_f
    assert common.cheapest_within(cost, errors, {"d50": 0.01}) == 3
    assert common.cheapest_within(cost, errors, {"d50": -1.0}) is None


def test_contact_metrics_on_a_hertz_like_pulse():
    t = np.linspace(0.0, 30e-6, 301)
    tc, fmax = 16e-6, 9.6e3
    f = np.where(t < tc, fmax * np.sin(np.pi * np.clip(t / tc, 0, 1)) ** 1.5, 0.0)
    m = convergence.contact_metrics(t, f)
    assert m["peak_force"] == pytest.approx(fmax, rel=1e-3)
    assert m["contact_time"] == pytest.approx(tc, rel=0.01)
    still_on = convergence.contact_metrics(t[:100], f[:100])  # contact not over at the last sample
    assert math.isnan(still_on["contact_time"])


def test_hertz_reference_numbers():
    cfg = load_config(None, ())
    hz = common.hertz({**cfg["material"], "diameter": cfg["scene"]["diameter"]}, 25.0)
    assert hz["contact_time"] == pytest.approx(16.0e-6, rel=0.01)  # MODEL.md §6
    assert hz["peak_force"] == pytest.approx(9.6e3, rel=0.01)


def test_the_convergence_series_runs_the_study_configs_numerics():
    """The resolution series is the one that chooses the default mesh, so it runs at the
    stiffness and time-step factors a user of the default study gets (config/config.yaml),
    not at values of its own; the time-step sweep includes that factor."""
    conv = convergence.load_convergence_config(REPO / "config" / "convergence.yaml")
    study = load_config(REPO / "config" / "config.yaml", ())["numerics"]
    for key in ("spring_stiffness_factor", "time_step_factor"):
        assert conv["baseline"][key] == study[key], key
        assert convergence.CONVERGENCE_DEFAULTS["baseline"][key] == study[key], key
    assert study["time_step_factor"] in conv["time_step_factors"]
    assert study["spring_stiffness_factor"] in conv["spring_stiffness_factors"]


def test_study_configs_and_cases():
    conv = convergence.load_convergence_config(REPO / "config" / "convergence.yaml")
    cases = convergence.convergence_cases(conv)
    assert max(conv["resolutions"]) == 79901 and len(conv["resolutions"]) >= 4
    assert convergence.reference_case(conv) in cases
    groups = {g for c in cases.values() for g in c["groups"]}
    assert groups == {"resolution", "stiffness", "time_step", "elastic", "under_resolved"}
    # the baseline at the mid resolution is shared by three series and run once
    mid = convergence.case_name(
        conv["fracture_velocity"], conv["mid_resolution"], 10, conv["baseline"]["time_step_factor"]
    )
    assert set(cases[mid]["groups"]) == {"resolution", "stiffness", "time_step"}
    stab = stability.load_stability_config(REPO / "config" / "stability.yaml")
    assert len(stability.stability_cells(stab)) == len(stab["spring_stiffness_factors"]) * len(stab["velocities"])
    with pytest.raises(ValueError, match="unknown key"):
        common.merge_config(stability.STABILITY_DEFAULTS, {"duratoin": 1.0}, "stability")


def test_stability_classification_on_a_tiny_mesh():
    points, tets, _ = sphere_mesh(0.010, element_size=0.004)
    cfg = load_config(None, ())
    ds = stability.stability_cell(cfg, points, tets, 10.0, 150.0, [0.5, 3.0], 2e-6, 0.1e-6)
    stable = dict(zip(ds.time_step_factor.values.tolist(), ds.stable.values.tolist()))
    assert stable == {0.5: 1, 3.0: 0}
    assert np.isnan(float(ds.diverged_at.sel(time_step_factor=0.5)))
    assert 0 < float(ds.diverged_at.sel(time_step_factor=3.0)) <= 2e-6
    table = stability.stability_table([ds])
    assert table.stable.dims == ("impact_velocity", "spring_stiffness_factor", "time_step_factor")
    assert float(table.largest_stable_factor.squeeze()) == 0.5


def test_convergence_table_on_synthetic_runs(tmp_path):
    """The table on hand-made run/fragment Datasets: errors against the finest, Hertz, cheapest;
    and its figures are drawn from it."""
    cfg = load_config(None, ())
    study = {
        "study": {
            **convergence.CONVERGENCE_DEFAULTS,
            "resolutions": [100, 1000],
            "elastic_resolutions": [100],
            "mid_resolution": 100,
            "spring_stiffness_factors": [10.0],
            "time_step_factors": [convergence.CONVERGENCE_DEFAULTS["baseline"]["time_step_factor"]],
            "under_resolved": {"fracture_energy_factor": 0.01, "resolutions": [100]},
        },
        "base": cfg,
    }
    study["cases"] = convergence.convergence_cases(study["study"])
    study["reference"] = convergence.reference_case(study["study"])
    hz = common.hertz({**cfg["material"], "diameter": 0.01}, 25.0)
    t = np.linspace(0, 30e-6, 301)

    def run(wall, df, dd, tc=hz["contact_time"]):
        f = np.where(t < tc, np.sin(np.pi * np.clip(t / tc, 0, 1)) ** 1.5 * hz["peak_force"], 0.0)
        scal = dict(
            initial_kinetic_energy=1.0,
            wall_time=wall,
            n_tets=100,
            n_steps=10,
            time_step=1e-9,
            critical_time_step=2e-9,
            cohesive_zone_length=1e-3,
            cohesive_zone_length_static=4e-3,
            element_length=5e-4,
            cohesive_zone_resolution=2.0,
        )
        return xr.Dataset(
            {
                **{k: ((), v) for k, v in scal.items()},
                "fracture_degree": ("time", np.full(t.size, df)),
                "damage_degree": ("time", np.full(t.size, dd)),
                "energy_residual": ("time", np.full(t.size, 1e-3)),
                "wall_force": ("time", f),
                "kinetic_energy": ("time", np.ones(t.size)),
            },
            coords={"time": t},
        )

    names = list(study["cases"])
    coarse, fine, elastic, under = names
    runs = {
        coarse: run(1.0, 0.45, 0.58),
        fine: run(20.0, 0.50, 0.60),
        elastic: run(1.0, 0, 0, tc=1.1 * hz["contact_time"]),
        under: run(0.5, 0.50, 0.60),
    }

    def frag(d50, largest):
        return xr.Dataset({"d50": d50, "largest_fragment_mass_fraction": largest})

    frags = {coarse: frag(3.3e-3, 0.72), fine: frag(3.0e-3, 0.75), under: frag(3.0e-3, 0.75)}
    ds = convergence.convergence_table(study, runs, frags)
    e = ds
    i = names.index(coarse)
    assert float(e.d50_error[i]) == pytest.approx(0.1)
    assert float(e.fracture_degree_error[i]) == pytest.approx(0.05)
    assert float(e.damage_degree_error[i]) == pytest.approx(0.02)
    assert float(e.largest_fragment_error[i]) == pytest.approx(0.03)
    assert math.isnan(float(e.largest_fragment_error[names.index(elastic)]))
    assert float(e.contact_time_error[names.index(elastic)]) == pytest.approx(0.1, abs=0.01)
    assert math.isnan(float(e.d50_error[names.index(elastic)]))
    # the under-resolved run is another material: no error against the finest, never "cheapest"
    assert math.isnan(float(e.d50_error[names.index(under)]))
    assert ds.attrs["cheapest_within_tolerance"] == coarse  # 10 % D50 and 5 points D_f are inclusive
    assert ds.wall_time.attrs["units"] == "s" and ds.d50.attrs["long_name"]
    assert convergence.series_label("resolution", ds) == "mesh resolution (α = 10, Δt = 0.9 Δt_crit)"
    from cdem.plot.studies import convergence_figures

    figures = [tmp_path / "error_vs_wall_time.png", tmp_path / "cohesive_zone.png"]
    convergence_figures(ds, figures)
    assert all(f.stat().st_size > 10_000 for f in figures)


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")
@pytest.mark.parametrize(
    "target",
    ["convergence", "stability", "fragmentation_verification", "sphere_refinement", "long_bar", "mass_scaling_check"],
)
def test_dry_run_of_the_study_targets(target, tmp_path):
    proc = subprocess.run(
        ["snakemake", "-n", target, "--cores", "2", "--config", f"workflow={{results: {tmp_path}}}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"{target.removesuffix('_verification')}_table" in proc.stdout


def test_the_stability_maps_sentence():
    """README (Studies) and docs/convergence.md: on the map's own mesh and runs
    (config/stability.yaml: 1,500 target tets, 5 us, fracturing with damping, dt = factor x
    the ``bound`` estimate, stopped by the blow-up and energy-residual checks) every factor
    <= 1 is stable; alpha = 1 diverges from 1.05 at both velocities; alpha = 10 from 1.4 at
    25 m/s and 2.0 at 150 m/s; alpha = 100 from 2.0 (at 25 m/s 1.4 was the boundary for the
    former default and depended on the machine: its neighbours are checked).
    Recomputed here: the cells on both sides of each boundary."""
    stab = stability.load_stability_config(REPO / "config" / "stability.yaml")
    points, tets, _ = sphere_mesh(0.010, target_tets=stab["target_tets"])
    # the model the map was run with (2026-12-24, the S2 winner), whatever the defaults become
    cfg = load_config(None, ["numerics.time_step_method=bound", "numerics.mass_scaling_ratio=null", *S2_WINNER])
    expected = {
        (1.0, 25.0): {1.0: 1, 1.05: 0},
        (1.0, 150.0): {1.0: 1, 1.05: 0},
        (10.0, 25.0): {1.0: 1, 1.2: 1, 1.4: 0},
        (10.0, 150.0): {1.0: 1, 1.4: 1, 2.0: 0},
        # 1.4 is the boundary at 25 m/s: stable on the machine of 2026-12-18, diverged
        # after 0.61 us on the AVX-512 one of 2026-12-21 (docs/convergence.md)
        (100.0, 25.0): {1.0: 1, 1.2: 1, 2.0: 0},
        (100.0, 150.0): {1.0: 1, 1.4: 1, 2.0: 0},
    }
    for (alpha, v), cells in expected.items():
        ds = stability.stability_cell(
            cfg, points, tets, alpha, v, list(cells), stab["duration"], stab["output_interval"]
        )
        got = dict(zip(ds.time_step_factor.values.tolist(), ds.stable.values.tolist()))
        assert got == cells, (alpha, v, got)


def test_the_stability_map_at_the_defaults():
    """docs/convergence.md (the map of 2026-12-25, 0.4.1): at config/config.yaml's numerics
    (the ``power`` estimate of the mass-scaled model) every cell is stable at 1.0 x the
    estimate and diverges at 1.4 x at 25 m/s and 2.0 x at 150 m/s; the first unstable
    factors (1.1-1.2 at 25 m/s, 1.2-1.4 at 150 m/s) are boundary cells, which a machine's
    floating-point code can flip, and are left out."""
    stab = stability.load_stability_config(REPO / "config" / "stability.yaml")
    points, tets, _ = sphere_mesh(0.010, target_tets=stab["target_tets"])
    cfg = load_config(REPO / "config" / "config.yaml")
    assert cfg["numerics"]["time_step_method"] == "power" and cfg["numerics"]["mass_scaling_ratio"] == 1.5
    for alpha in stab["spring_stiffness_factors"]:
        for v in stab["velocities"]:
            beyond = 1.4 if v < 100 else 2.0
            ds = stability.stability_cell(
                cfg, points, tets, alpha, v, [1.0, beyond], stab["duration"], stab["output_interval"]
            )
            got = dict(zip(ds.time_step_factor.values.tolist(), ds.stable.values.tolist()))
            assert got == {1.0: 1, beyond: 0}, (alpha, v, got)


@pytest.mark.parametrize(
    "name, edit, where",
    [
        ("convergence", ("mid_resolution: 12000", "mid_resolution: 2"), "mid_resolution"),
        (
            "convergence",
            ("time_step_factors: [0.25, 0.5, 0.8, 0.9]", "time_step_factors: [0.25, 1.5]"),
            "time_step_factors",
        ),
        ("convergence", ("fracture_velocity: 100.0", "fracture_velocitx: 100.0"), "fracture_velocitx"),
        ("stability", ("velocities: [25, 150]", "velocities: [25, -150]"), "velocities"),
        ("stability", ("target_tets: 1500", "target_tets: 1500.5"), "target_tets"),
        ("stability", ("time_step_factors: [0.5", "time_step_factorz: [0.5"), "time_step_factorz"),
    ],
)
def test_the_study_config_is_checked_against_its_json_schema(name, edit, where, tmp_path):
    from cdem.errors import CdemError

    load = {"convergence": convergence.load_convergence_config, "stability": stability.load_stability_config}[name]
    text = (REPO / "config" / f"{name}.yaml").read_text()
    assert edit[0] in text, edit
    bad = tmp_path / f"{name}.yaml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(CdemError, match=where):
        load(bad)
