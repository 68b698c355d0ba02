"""Issue 4: the interpenetration diagnostic, the ensemble statistics, the band and
model-study figures (synthetic data), and dry runs of the ensemble/model_study targets."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from cdem.io import provenance_attrs, write_netcdf_atomic
from cdem.post.diagnostics import interpenetrations
from cdem.studies.ensemble import EnsembleInputError, build_ensemble, load_ensemble_config, member_statistics
from cdem.studies.model_study import load_model_study_config

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = shutil.which("snakemake")

UNIT_TET = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def split_positions(*tets_xyz):
    """Node positions in cdem's split-node order (node k*n + e = corner k of tet e)."""
    verts = np.stack(tets_xyz)  # (n, 4, 3)
    return np.transpose(verts, (1, 0, 2)).reshape(-1, 3)


# ---------------------------------------------------------------------------
# Interpenetration diagnostic
# ---------------------------------------------------------------------------
def test_two_separated_tets_no_penetration():
    x = split_positions(UNIT_TET, UNIT_TET + [3.0, 0.0, 0.0])
    out = interpenetrations(x, [[0, 1, 2, 3], [4, 5, 6, 7]], np.empty((0, 2), int))
    assert out["count"] == 0 and out["max_depth"] == 0.0 and out["volume_fraction"] == 0.0


def test_node_pushed_into_non_neighbour_tet_depth():
    # tet B's corner 0 moved to (0.1, 0.2, 0.3) inside tet A: depth = min(x, y, z,
    # (1 - x - y - z)/sqrt(3)) = 0.1 (distance to the face x = 0)
    b = UNIT_TET + [2.0, 2.0, 2.0]
    b[0] = [0.1, 0.2, 0.3]
    x = split_positions(UNIT_TET, b)
    out = interpenetrations(x, [[0, 1, 2, 3], [4, 5, 6, 7]], np.empty((0, 2), int))
    assert out["count"] == 1
    assert out["count_never_adjacent"] == 1
    assert out["max_depth"] == pytest.approx(0.1, rel=1e-12)
    assert out["mean_depth"] == pytest.approx(0.1, rel=1e-12)
    assert out["volume_fraction"] == pytest.approx(1.0)  # both blocks involved
    # the depth is to the nearest face: near the slanted face x + y + z = 1
    b[0] = [0.3, 0.3, 0.3]
    out = interpenetrations(split_positions(UNIT_TET, b), [[0, 1, 2, 3], [4, 5, 6, 7]], np.empty((0, 2), int))
    assert out["max_depth"] == pytest.approx(0.1 / np.sqrt(3), rel=1e-12)


def test_face_neighbours_and_own_block_are_not_counted():
    b = UNIT_TET + [2.0, 2.0, 2.0]
    b[0] = [0.1, 0.2, 0.3]
    x = split_positions(UNIT_TET, b)
    out = interpenetrations(x, [[0, 1, 2, 3], [4, 5, 6, 7]], np.array([[0, 1]]))
    assert out["count"] == 0


def test_mesh_adjacent_blocks_counted_separately_and_shared_vertices_ignored():
    # two tets sharing mesh node 0 (a vertex neighbour): in the reference state the
    # shared corner lies on A's boundary -> not counted
    b = np.array([[0.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    conn = [[0, 1, 2, 3], [0, 4, 5, 6]]
    x = split_positions(UNIT_TET, b)
    assert interpenetrations(x, conn, np.empty((0, 2), int))["count"] == 0
    b2 = b.copy()
    b2[0] = [0.05, 0.05, 0.05]  # B's copy of the shared node pushed into A
    out = interpenetrations(split_positions(UNIT_TET, b2), conn, np.empty((0, 2), int))
    # B's pushed corner is inside A, and A's corner at the origin is now inside the
    # enlarged B: two penetrating nodes, both of mesh-adjacent (vertex-sharing) blocks
    assert out["count"] == 2 and out["count_never_adjacent"] == 0
    assert out["max_depth"] >= 0.05 - 1e-12


def test_relative_kinetic_energy():
    b = UNIT_TET + [2.0, 2.0, 2.0]
    b[0] = [0.1, 0.2, 0.3]
    x = split_positions(UNIT_TET, b)
    v = np.zeros_like(x)
    v[1] = [0.0, 0.0, -2.0]  # node 1 = corner 0 of tet 1 (the penetrating one)
    out = interpenetrations(x, [[0, 1, 2, 3], [4, 5, 6, 7]], np.empty((0, 2), int), v, np.full(8, 0.5))
    assert out["relative_kinetic_energy"] == pytest.approx(0.5 * 0.5 * 4.0)


# ---------------------------------------------------------------------------
# Ensemble statistics on synthetic member summaries
# ---------------------------------------------------------------------------
VELOCITIES = np.array([25.0, 100.0, 150.0])


def member_summary(path, d50, df):
    names = (
        "d50",
        "fracture_degree",
        "damage_degree",
        "mean_tensile_damage",
        "mean_shear_damage",
        "friction_energy_fraction",
    )
    data = {
        n: (
            "impact_velocity",
            np.asarray(d50 if n == "d50" else df, float) * (1 if n in ("d50", "fracture_degree") else 1.1),
        )
        for n in names
    }
    data["paper_d50"] = ("impact_velocity", [np.nan, 3.19e-3, 0.84e-3])
    data["paper_fracture_degree"] = ("impact_velocity", [1e-4, np.nan, 0.4804])
    data["paper_damage_degree"] = ("impact_velocity", [0.0318, np.nan, 0.6119])
    data["paper_mean_tensile_damage"] = ("impact_velocity", [0.02, np.nan, 0.59])
    data["paper_mean_shear_damage"] = ("impact_velocity", [0.01, np.nan, 0.55])
    ds = xr.Dataset(
        data,
        coords={"impact_velocity": VELOCITIES},
        attrs=provenance_attrs({"scene": {"velocities": list(VELOCITIES)}}, kind="summary"),
    )
    write_netcdf_atomic(ds, path)
    return path


@pytest.fixture
def members(tmp_path):
    rng = np.random.default_rng(1)
    d50 = 4e-3 - 2e-5 * VELOCITIES + rng.normal(0, 1e-4, (5, 3))
    df = 0.004 * VELOCITIES + rng.normal(0, 0.01, (5, 3))
    paths = [member_summary(tmp_path / f"s{i}.nc", d50[i], df[i]) for i in range(5)]
    return paths, d50, df


def test_member_statistics():
    x = np.array([[1.0, 2.0], [3.0, np.nan], [5.0, 4.0]])
    st = member_statistics(x, axis=0)
    np.testing.assert_allclose(st["mean"], [3.0, 3.0])
    np.testing.assert_allclose(st["std"], [2.0, np.sqrt(2.0)])
    np.testing.assert_allclose(st["min"], [1.0, 2.0])
    np.testing.assert_allclose(st["max"], [5.0, 4.0])
    one = member_statistics(np.array([[7.0]]), axis=0)
    assert one["std"][0] == 0.0 and one["mean"][0] == 7.0


def test_build_ensemble(members):
    paths, d50, df = members
    ens = build_ensemble(paths, [1, 2, 3, 4, 5])
    assert ens.attrs["cdem_kind"] == "ensemble"
    assert ens["d50"].dims == ("seed", "impact_velocity")
    assert ens.sizes == {"seed": 5, "impact_velocity": 3}
    np.testing.assert_allclose(ens["d50_mean"], d50.mean(axis=0))
    np.testing.assert_allclose(ens["d50_std"], d50.std(axis=0, ddof=1))
    np.testing.assert_allclose(ens["fracture_degree_max"], df.max(axis=0))
    np.testing.assert_allclose(ens["paper_d50"], [np.nan, 3.19e-3, 0.84e-3])
    assert list(ens["seed"].values) == [1, 2, 3, 4, 5]


def test_build_ensemble_rejects_mismatched_velocities(tmp_path, members):
    paths, d50, df = members
    odd = tmp_path / "odd.nc"
    ds = xr.load_dataset(paths[0]).isel(impact_velocity=[0, 1])
    write_netcdf_atomic(ds, odd)
    with pytest.raises(EnsembleInputError, match="velocities"):
        build_ensemble([paths[0], odd], [1, 2])


def test_band_figures_written(tmp_path, members):
    from cdem.plot.studies import ENSEMBLE_FIGURE_NAMES, make_ensemble_figures

    paths, _, _ = members
    ens_path = tmp_path / "ensemble.nc"
    write_netcdf_atomic(build_ensemble(paths, [1, 2, 3, 4, 5]), ens_path)
    written = make_ensemble_figures(ens_path, tmp_path / "fig")
    names = {Path(p).name for p in written}
    for name in ENSEMBLE_FIGURE_NAMES:
        assert f"{name}.png" in names and f"{name}.pdf" in names
        assert (tmp_path / "fig" / f"{name}.png").stat().st_size > 5000


def test_model_study_figure_written(tmp_path):
    from cdem.plot.studies import make_model_study_figures

    variants = ["baseline", "rate_off"]
    rng = np.random.default_rng(0)
    data = {
        q: (("variant", "seed"), rng.random((2, 3)))
        for q in ("d50", "fracture_degree", "damage_degree", "friction_energy_fraction")
    }
    data["d50_ensemble_mean"] = ((), 0.5)
    data["d50_ensemble_std"] = ((), 0.1)
    ms = xr.Dataset(
        data,
        coords={"variant": np.array(variants, dtype=object), "seed": [1, 2, 3]},
        attrs={"impact_velocity": 150.0, "ensemble_members": 5},
    )
    ms.to_netcdf(tmp_path / "ms.nc")
    written = make_model_study_figures(tmp_path / "ms.nc", tmp_path / "fig")
    assert any(str(p).endswith("model_study.png") for p in written)


def test_config_files_load():
    ens = load_ensemble_config(REPO / "config" / "ensemble.yaml", [25, 50, 75, 100, 125, 150])
    assert len(ens["seeds"]) >= 5 and ens["velocities"] == [25.0, 50.0, 75.0, 100.0, 125.0, 150.0]
    ms = load_model_study_config(REPO / "config" / "model_study.yaml", ens["seeds"])
    assert ms["velocity"] == 150.0
    assert any("objective_stress=false" in a for v in ms["variants"].values() for a in v)


def test_config_errors(tmp_path):
    bad = tmp_path / "e.yaml"
    bad.write_text("seeds: [1, 1]\n")
    with pytest.raises(EnsembleInputError, match="repeat"):
        load_ensemble_config(bad, [150])
    bad.write_text("seeds: [1]\nset: {numerics.local_damping: 7}\n")
    with pytest.raises(EnsembleInputError, match="local_damping"):
        load_ensemble_config(bad, [150])
    bad.write_text("seeds: [1]\nspred: 2\n")  # its JSON Schema (src/cdem/studies/ensemble.schema.json)
    with pytest.raises(EnsembleInputError, match="spred"):
        load_ensemble_config(bad, [150])
    bad.write_text("seeds: [1]\nspread: 0\n")
    with pytest.raises(EnsembleInputError, match="spread"):
        load_ensemble_config(bad, [150])
    bad.write_text("seeds: [1]\nvelocities: [33]\n")
    with pytest.raises(EnsembleInputError, match="not in the study"):
        load_ensemble_config(bad, [150])
    bad.write_text("seeds: [1]\nvariants: {baseline: {numerics.local_damping: 0}}\n")  # model_study.schema.json
    with pytest.raises(EnsembleInputError, match="variants"):
        load_model_study_config(bad, [1, 2])
    bad.write_text("seeds: [1]\nvelocity: -3\nvariants: {x: {numerics.local_damping: 0}}\n")
    with pytest.raises(EnsembleInputError, match="velocity"):
        load_model_study_config(bad, [1, 2])
    bad.write_text("seeds: [9]\nvariants: {x: {numerics.local_damping: 0}}\n")
    with pytest.raises(EnsembleInputError, match="not ensemble members"):
        load_model_study_config(bad, [1, 2])


# ---------------------------------------------------------------------------
# Workflow dry runs
# ---------------------------------------------------------------------------
def _dry(target, tmp_path):
    proc = subprocess.run(
        [SNAKEMAKE, "-n", target, "--config", f"workflow={{results: {tmp_path / 'r'}}}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    counts = {}
    out = proc.stdout + proc.stderr
    for m in re.finditer(r"^(\w+)\s+(\d+)$", out.split("Job stats:", 1)[1], re.M):
        counts[m.group(1)] = int(m.group(2))
    assert not (tmp_path / "r").exists()
    return counts


@pytest.mark.skipif(SNAKEMAKE is None, reason="snakemake is not installed")
def test_dry_run_ensemble(tmp_path):
    counts = _dry("ensemble", tmp_path)
    assert counts["ensemble_simulate"] == 30 and counts["ensemble_mesh"] == 5
    assert counts["ensemble_summary"] == 1 and counts["ensemble_figures"] == 1
    assert "simulate" not in counts and "figures" not in counts  # the default study is not needed


@pytest.mark.skipif(SNAKEMAKE is None, reason="snakemake is not installed")
def test_dry_run_model_study(tmp_path):
    counts = _dry("model_study", tmp_path)
    assert counts["model_simulate"] == 8  # 4 variants x 2 seeds
    assert counts["model_baseline_contacts"] == 2 and counts["model_contacts"] == 8
    assert counts["model_summary"] == 1
