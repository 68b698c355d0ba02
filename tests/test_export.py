"""Export of a run to VTU + PVD (cdem.export): read back with meshio and checked
against the run and fragments files."""

import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
import xarray as xr

from cdem.api import fragments_file, run_impact
from cdem.config import load_config
from cdem.io import CdemInputError, write_netcdf_atomic
from cdem.mesh import sphere_mesh
from cdem.post.export import BLOCK_CELL_FIELDS, INTERFACE_CELL_FIELDS, block_damage, export_run, face_corner, run_states
from cdem.post.fragments import label_fragments

SNAPSHOTS = [0.0, 2.0e-6, 5.0e-6]  # s, all before the end (8 us)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A tiny, partly fragmented run (92 tets, 150 m/s, 8 us) with 3 snapshots, its
    fragments file, and the same run without its snapshots."""
    d = tmp_path_factory.mktemp("export")
    points, tets, _ = sphere_mesh(0.010, element_size=3.0e-3)
    cfg = load_config(
        None,
        [
            "scene.duration=8e-6",
            "scene.output_interval=1e-6",
            f"scene.snapshot_times={SNAPSHOTS}",
            "numerics.checkpoint_interval=null",
        ],
    )
    ds = run_impact(cfg, points, tets, 150.0)
    write_netcdf_atomic(ds, d / "run.nc")
    fragments_file(d / "run.nc", d / "fragments.nc")
    plain = ds.drop_vars([v for v in ds.variables if str(v).startswith("snapshot_")])
    write_netcdf_atomic(plain, d / "plain.nc")
    return d


def load(d, name):
    return xr.load_dataset(d / name)


def pvd_entries(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    return [(float(e.get("timestep")), e.get("file")) for e in root.iter("DataSet")]


def test_final_blocks_and_interfaces(files, tmp_path):
    run, frag = load(files, "run.nc"), load(files, "fragments.nc")
    n, n_faces = run.sizes["tet"], run.sizes["face"]
    written = export_run(files / "run.nc", tmp_path / "v150", files / "fragments.nc")
    assert all(p.is_file() for p in written)
    assert not list(tmp_path.glob(".*")), "no temporary file left behind"

    blocks = meshio.read(tmp_path / "v150_blocks.vtu")
    assert blocks.points.shape == (4 * n, 3)
    np.testing.assert_allclose(blocks.points, run.node_position.values)
    assert [c.type for c in blocks.cells] == ["tetra"]
    assert blocks.cells[0].data.shape == (n, 4)
    # block e owns split nodes k * n + e
    np.testing.assert_array_equal(blocks.cells[0].data[:, 2], 2 * n + np.arange(n))
    assert set(blocks.cell_data) == set(BLOCK_CELL_FIELDS)
    cd = {k: v[0] for k, v in blocks.cell_data.items()}
    assert cd["velocity"].shape == (n, 3)
    for name in ("fragment_id", "fragment_size", "damage"):
        assert cd[name].shape == (n,), name
    labels = frag.tet_fragment.values
    np.testing.assert_array_equal(cd["fragment_id"], labels)
    assert labels.max() > 0, "the test run should be fragmented"
    np.testing.assert_allclose(cd["fragment_size"], frag.fragment_equivalent_diameter.values[labels])
    np.testing.assert_allclose(cd["velocity"], run.node_velocity.values.reshape(4, n, 3).mean(axis=0))
    np.testing.assert_allclose(blocks.point_data["velocity"], run.node_velocity.values)

    # block damage by a plain loop: A_c-weighted F_d = max(F_dt, F_dc) over the springs of its faces
    f_d = np.maximum(run.spring_tensile_damage.values, run.spring_shear_damage.values)
    area = run.spring_area.values
    expected = np.zeros(n)
    for e in range(n):
        faces = np.flatnonzero((run.face_tets.values == e).any(axis=1))
        springs = (3 * faces[:, None] + np.arange(3)).ravel()
        expected[e] = np.sum(area[springs] * f_d[springs]) / np.sum(area[springs])
    np.testing.assert_allclose(cd["damage"], expected)
    assert 0.0 < cd["damage"].max() <= 1.0

    faces = meshio.read(tmp_path / "v150_interfaces.vtu")
    assert [c.type for c in faces.cells] == ["triangle"]
    tri = faces.cells[0].data
    assert tri.shape == (n_faces, 3)
    assert set(faces.cell_data) == set(INTERFACE_CELL_FIELDS)
    fc = {k: v[0] for k, v in faces.cell_data.items()}
    for name in INTERFACE_CELL_FIELDS:
        assert fc[name].shape == (n_faces,), name
    np.testing.assert_allclose(fc["F_dt"], run.spring_tensile_damage.values.reshape(-1, 3).mean(axis=1))
    np.testing.assert_allclose(fc["F_dc"], run.spring_shear_damage.values.reshape(-1, 3).mean(axis=1))
    np.testing.assert_allclose(fc["F_d"], f_d.reshape(-1, 3).mean(axis=1))
    np.testing.assert_allclose(fc["broken_fraction"], run.spring_broken.values.reshape(-1, 3).mean(axis=1))
    np.testing.assert_array_equal(fc["fragment_a"], labels[run.face_tets.values[:, 0]])
    np.testing.assert_array_equal(fc["fragment_b"], labels[run.face_tets.values[:, 1]])
    # triangles are drawn on block A's nodes: split node k * n + A
    np.testing.assert_array_equal(tri % n, np.repeat(run.face_tets.values[:, :1], 3, axis=1))


def test_interface_triangles_match_the_mesh_faces(files, tmp_path):
    """At t = 0 every triangle lies on the common face of its blocks A and B, with its
    normal pointing from A to B."""
    run = load(files, "run.nc")
    n = run.sizes["tet"]
    export_run(files / "run.nc", tmp_path / "v150")
    first = meshio.read(tmp_path / "v150_interfaces_0000.vtu")
    x = first.points
    np.testing.assert_allclose(x, run.snapshot_node_position.values[0])
    tri = x[first.cells[0].data]  # (n_faces, 3, 3)
    a, b = run.face_tets.values.T
    corners_b = x.reshape(4, n, 3)[:, b].transpose(1, 0, 2)  # (n_faces, 4, 3)
    dist = np.linalg.norm(tri[:, :, None, :] - corners_b[:, None, :, :], axis=3).min(axis=2)
    assert dist.max() < 1e-12, "each A-side vertex coincides with a node of B"
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = x.reshape(4, n, 3).mean(axis=0)
    assert np.all(np.einsum("ij,ij->i", normal, centre[b] - centre[a]) > 0)
    k_a, k_b = face_corner(run.tet_node_connectivity.values, run.face_tets.values)
    assert np.all((k_a >= 0) & (k_a < 4) & (k_b >= 0) & (k_b < 4))


def test_snapshot_series_and_pvd(files, tmp_path):
    run = load(files, "run.nc")
    n = run.sizes["tet"]
    written = export_run(files / "run.nc", tmp_path / "v150")
    assert written[-2:] == [tmp_path / "v150_blocks.pvd", tmp_path / "v150_interfaces.pvd"]
    times = list(run.snapshot_time.values) + [float(run.time.values[-1])]
    for part in ("blocks", "interfaces"):
        entries = pvd_entries(tmp_path / f"v150_{part}.pvd")
        assert len(entries) == len(SNAPSHOTS) + 1
        np.testing.assert_allclose([t for t, _ in entries], times, rtol=1e-8)
        assert entries[-1][1] == f"v150_{part}.vtu"
        for _, name in entries:
            assert (tmp_path / name).is_file(), name
    for i in range(len(SNAPSHOTS)):
        blocks = meshio.read(tmp_path / f"v150_blocks_{i:04d}.vtu")
        np.testing.assert_allclose(blocks.points, run.snapshot_node_position.values[i])
        expected = label_fragments(n, run.face_tets.values, run.snapshot_spring_broken.values[i], run.tet_volume.values)
        np.testing.assert_array_equal(blocks.cell_data["fragment_id"][0], expected)
        faces = meshio.read(tmp_path / f"v150_interfaces_{i:04d}.vtu")
        np.testing.assert_allclose(
            faces.cell_data["broken_fraction"][0], run.snapshot_spring_broken.values[i].reshape(-1, 3).mean(axis=1)
        )
    first = meshio.read(tmp_path / "v150_blocks_0000.vtu")
    assert np.all(first.cell_data["fragment_id"][0] == 0), "one piece at t = 0"
    assert np.all(first.cell_data["damage"][0] == 0)


def test_no_snapshots_gives_two_files_and_no_pvd(files, tmp_path):
    written = export_run(files / "plain.nc", tmp_path)  # a directory: names from the run file
    assert sorted(p.name for p in written) == ["plain_blocks.vtu", "plain_interfaces.vtu"]
    assert not list(tmp_path.glob("*.pvd"))


def test_a_snapshot_at_the_final_time_is_not_repeated(files):
    run = load(files, "run.nc")
    at_end = run.assign(snapshot_time=run.snapshot_time.copy(data=[0.0, 2e-6, float(run.time.values[-1])]))
    states = run_states(at_end)
    assert len(states) == len(SNAPSHOTS)
    assert len(run_states(run)) == len(SNAPSHOTS) + 1 and run_states(run)[-1].get("final")


def test_wrong_inputs_name_the_file(files, tmp_path):
    with pytest.raises(CdemInputError, match="fragments.nc.*expected 'run'"):
        export_run(files / "fragments.nc", tmp_path / "x")
    with pytest.raises(CdemInputError, match="nothere.nc: no such file"):
        export_run(files / "nothere.nc", tmp_path / "x")
    # a fragments file of another run (other number of tets)
    other = load(files, "fragments.nc").isel(tet=slice(0, 10))
    write_netcdf_atomic(other, tmp_path / "other_fragments.nc")
    with pytest.raises(CdemInputError, match="other_fragments.nc: 10 tets, but the run has"):
        export_run(files / "run.nc", tmp_path / "x", tmp_path / "other_fragments.nc")
    # a run file lacking a variable export needs
    broken = load(files, "plain.nc").drop_vars("tet_node_connectivity")
    write_netcdf_atomic(broken, tmp_path / "old_run.nc")
    with pytest.raises(CdemInputError, match="old_run.nc.*tet_node_connectivity"):
        export_run(tmp_path / "old_run.nc", tmp_path / "x")
    assert not list(tmp_path.glob("x*")), "nothing written on a bad input"


def test_block_damage_ignores_outer_faces():
    """Two tets sharing one face: each block's damage is the mean of that face's springs."""
    face_tets = np.array([[0, 1]])
    area = np.array([1.0, 1.0, 2.0])
    f_d = np.array([0.0, 0.5, 1.0])
    np.testing.assert_allclose(block_damage(3, face_tets, area, f_d), [2.5 / 4, 2.5 / 4, 0.0])
