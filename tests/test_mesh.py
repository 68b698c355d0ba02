"""Tests of cdem.mesh: gmsh sphere, Kuhn box, UGRID netCDF round trip and checks."""

import hashlib
import math

import numpy as np
import pytest

from cdem.config import ConfigError, load_config
from cdem.io import CdemInputError, write_netcdf_atomic
from cdem.mesh import (
    boundary_nodes,
    box_mesh,
    mesh_dataset,
    mesh_from_config,
    read_mesh,
    sphere_mesh,
    tet_faces,
    tet_quality,
    tet_volumes,
    write_mesh,
)

D = 0.010
R = D / 2
SPHERE_VOLUME = 4.0 / 3.0 * math.pi * R**3


@pytest.fixture(scope="module")
def coarse():
    return sphere_mesh(D, element_size=1.5e-3)


def test_sphere_mesh_basic(coarse):
    points, tets, info = coarse
    assert points.dtype == np.float64 and points.shape[1] == 3
    assert tets.dtype == np.int64 and tets.shape[1] == 4
    assert (tet_volumes(points, tets) > 0).all()
    assert abs(tet_volumes(points, tets).sum() / SPHERE_VOLUME - 1) < 0.04
    # compact numbering: every node used, indices 0..n-1
    assert np.array_equal(np.unique(tets), np.arange(len(points)))
    assert points[:, 2].min() == 0.0 and points[:, 2].max() <= D * (1 + 1e-12)
    assert np.abs(points[:, :2]).max() <= R * (1 + 1e-12)
    assert np.linalg.norm(points - [0, 0, R], axis=1).max() <= R * (1 + 1e-9)  # nodes inside the sphere
    for key in ("element_size", "n_tets", "n_nodes", "seed", "gmsh_version", "min_quality", "mean_edge_length"):
        assert key in info
    assert info["n_tets"] == len(tets) and info["n_nodes"] == len(points)
    assert 0 < info["min_quality"] <= 1 and info["element_size"] == 1.5e-3


def test_sphere_volume_converges():
    errors = [abs(sphere_mesh(D, element_size=h)[2]["volume"] / SPHERE_VOLUME - 1) for h in (2.5e-3, 1.25e-3, 0.8e-3)]
    assert errors[1] < 0.03 and errors[2] < 0.03
    assert errors[0] > errors[1] > errors[2]


def test_sphere_mesh_reproducible(coarse):
    points, tets, info = sphere_mesh(D, element_size=1.5e-3)
    assert np.array_equal(points, coarse[0]) and np.array_equal(tets, coarse[1])
    assert info == coarse[2]


def test_target_tets_within_two_percent():
    points, tets, info = sphere_mesh(D, element_size=123.0, target_tets=2000)  # element_size ignored
    assert abs(len(tets) - 2000) <= 0.02 * 2000
    assert info["n_tets"] == len(tets) and info["target_tets"] == 2000
    assert 0.5e-3 < info["element_size"] < 2e-3
    assert (tet_volumes(points, tets) > 0).all()


def test_seed_rotates_and_perturbs(coarse):
    p0, t0, _ = coarse
    p1, t1, info1 = sphere_mesh(D, element_size=1.5e-3, seed=7)
    p1b, _, _ = sphere_mesh(D, element_size=1.5e-3, seed=7)
    p2, _, _ = sphere_mesh(D, element_size=1.5e-3, seed=8)
    assert np.array_equal(t1, t0)  # same topology
    assert np.array_equal(p1, p1b)  # reproducible
    assert not np.allclose(p1, p0) and not np.allclose(p1, p2)
    assert (tet_volumes(p1, t1) > 0).all()
    assert tet_volumes(p1, t1).sum() == pytest.approx(tet_volumes(p0, t0).sum(), rel=1e-12)
    assert info1["seed"] == 7 and p1[:, 2].min() == 0.0
    # the surface moves rigidly (rotation about the centre, interior-only jitter) ...
    surface = np.flatnonzero(boundary_nodes(t1, len(p1)))

    def spread(p):
        return np.linalg.norm(p[surface] - p[surface[0]], axis=1)

    np.testing.assert_allclose(spread(p1), spread(p0), rtol=0, atol=1e-15)
    # ... while interior nodes move relative to it
    interior = np.setdiff1d(np.arange(len(p1)), surface)

    def to_interior(p):
        return np.linalg.norm(p[interior] - p[surface[0]], axis=1)

    moved = np.abs(to_interior(p1) - to_interior(p0))
    assert moved.max() > 1e-2 * 1.5e-3 and moved.max() <= 0.1 * 1.5e-3 * (1 + 1e-9)


def test_box_mesh_kuhn():
    nx, ny, nz, lx, ly, lz = 3, 2, 4, 0.3, 0.2, 0.5
    points, tets = box_mesh(nx, ny, nz, lx, ly, lz, origin=(1.0, -1.0, 2.0))
    assert points.shape == ((nx + 1) * (ny + 1) * (nz + 1), 3)
    assert tets.shape == (6 * nx * ny * nz, 4)
    vol = tet_volumes(points, tets)
    assert (vol > 0).all()
    assert vol.sum() == pytest.approx(lx * ly * lz, rel=1e-12)
    np.testing.assert_allclose(vol, lx * ly * lz / len(tets), rtol=1e-12)  # Kuhn tets have equal volume
    np.testing.assert_allclose(points.min(axis=0), [1.0, -1.0, 2.0])
    np.testing.assert_allclose(points.max(axis=0), [1.3, -0.8, 2.5])
    faces, counts = np.unique(tet_faces(tets), axis=0, return_counts=True)
    assert set(counts) == {1, 2}  # conforming: interior faces shared by exactly two tets
    boundary = faces[counts == 1]
    # boundary faces are exactly the 2 triangles per cell face on the box surface
    assert len(boundary) == 2 * 2 * (nx * ny + ny * nz + nx * nz)
    on_surface = np.zeros(len(boundary), dtype=bool)
    for axis, (lo, hi) in enumerate(zip(points.min(axis=0), points.max(axis=0))):
        c = points[boundary][:, :, axis]
        on_surface |= np.isclose(c, lo).all(axis=1) | np.isclose(c, hi).all(axis=1)
    assert on_surface.all()


def test_tet_quality_regular_and_flat():
    regular = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    assert tet_quality(regular, np.array([[0, 1, 2, 3]]))[0] == pytest.approx(1.0)
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    assert tet_quality(flat, np.array([[0, 1, 2, 3]]))[0] == pytest.approx(0.0, abs=1e-12)


def test_write_read_round_trip(tmp_path, coarse):
    points, tets, info = coarse
    cfg = load_config()
    path = tmp_path / "mesh.nc"
    write_mesh(path, points, tets, info, cfg)
    p, t, ds = read_mesh(path)
    assert np.array_equal(p, points) and np.array_equal(t, tets)
    assert ds.attrs["cdem_kind"] == "mesh"
    assert ds.attrs["Conventions"] == "CF-1.10, UGRID-1.0"
    assert ds.attrs["n_tets"] == len(tets) and ds.attrs["gmsh_version"] == info["gmsh_version"]
    assert ds["mesh"].attrs["cf_role"] == "mesh_topology" and ds["mesh"].attrs["topology_dimension"] == 3
    assert ds["mesh"].attrs["node_coordinates"] == "node_x node_y node_z"
    assert ds["tet_node_connectivity"].attrs["cf_role"] == "volume_node_connectivity"
    assert ds["tet_node_connectivity"].attrs["start_index"] == 0
    assert dict(ds.sizes) == {"node": len(points), "tet": len(tets), "corner": 4}
    for name, var in ds.variables.items():
        assert "units" in var.attrs and "long_name" in var.attrs, name
    np.testing.assert_allclose(ds["tet_volume"].values, tet_volumes(points, tets))


def test_read_mesh_rejects_inverted_tet(tmp_path):
    points, tets = box_mesh(2, 2, 2, 1.0, 1.0, 1.0)
    bad = tets.copy()
    bad[5, [1, 2]] = bad[5, [2, 1]]
    bad[9, [0, 3]] = bad[9, [3, 0]]
    ds = mesh_dataset(points, bad, {})
    path = tmp_path / "inverted.nc"
    write_netcdf_atomic(ds, path)
    with pytest.raises(CdemInputError, match=r"inverted\.nc: 2 tets have non-positive volume .*first: tet 5"):
        read_mesh(path)


def test_read_mesh_rejects_degenerate_and_out_of_range(tmp_path):
    points, tets = box_mesh(1, 1, 1, 1.0, 1.0, 1.0)
    flat = tets.copy()
    flat[3, 3] = flat[3, 0]
    write_mesh(tmp_path / "flat.nc", points, flat)
    with pytest.raises(CdemInputError, match=r"flat\.nc: 1 tets have non-positive volume"):
        read_mesh(tmp_path / "flat.nc")
    ds = mesh_dataset(points, tets)
    ds["tet_node_connectivity"][2, 1] = len(points)
    write_netcdf_atomic(ds, tmp_path / "far.nc")
    with pytest.raises(CdemInputError, match=r"far\.nc: 1 tets have node indices outside .*first: tet 2"):
        read_mesh(tmp_path / "far.nc")


def test_read_mesh_rejects_other_kinds(tmp_path):
    ds = mesh_dataset(*box_mesh(1, 1, 1, 1, 1, 1))
    ds.attrs["cdem_kind"] = "run"
    write_netcdf_atomic(ds, tmp_path / "run.nc")
    with pytest.raises(CdemInputError, match=r"run\.nc is a 'run' dataset, expected 'mesh'"):
        read_mesh(tmp_path / "run.nc")


def test_mesh_from_config():
    cfg = load_config(overrides=["mesh.element_size=2.5e-3", "scene.diameter=0.02"])
    points, tets, info = mesh_from_config(cfg)
    assert info["diameter"] == 0.02 and points[:, 2].max() == pytest.approx(0.02)
    assert (tet_volumes(points, tets) > 0).all()


# sha256 of points.tobytes() + tets.tobytes() of the default 1.5 mm mesh and of the
# optimize='hxt' 1 mm mesh, saved with the code before mesh.algorithm / mesh.gmsh_seed.
REFERENCE_SHA256 = {
    "default_1.5mm": "c7e52c27eb6cf0bf481b609b2892581b47704b70e107ae43a60e55a2daf19804",
    "hxt_1.0mm": "33fe6924fd68d8085f1285b33d09bf39f955820eeb7971e9bf0d6798ed2c308f",
}


def _sha(points, tets):
    return hashlib.sha256(points.tobytes() + tets.tobytes()).hexdigest()


def test_defaults_reproduce_earlier_meshes_bit_for_bit():
    gmsh = pytest.importorskip("gmsh")
    if gmsh.__version__ != "4.15.2":
        pytest.skip(f"reference hashes are of gmsh 4.15.2, not {gmsh.__version__}")
    points, tets, info = mesh_from_config(load_config(overrides=["mesh.element_size=1.5e-3"]))
    assert _sha(points, tets) == REFERENCE_SHA256["default_1.5mm"]
    assert info["algorithm"] == "delaunay" and info["gmsh_seed"] == 0
    points, tets, info = sphere_mesh(D, element_size=1e-3, algorithm="hxt")  # = the old optimize='hxt'
    assert _sha(points, tets) == REFERENCE_SHA256["hxt_1.0mm"] and info["algorithm"] == "hxt"
    p2, t2, _ = sphere_mesh(D, element_size=1e-3, optimize="hxt")
    assert np.array_equal(p2, points) and np.array_equal(t2, tets)


def _node_keys(points):
    """Node positions in the sphere's frame (nm), as a set: shared by two meshes only where they coincide."""
    return set(map(tuple, np.round(points * 1e9).astype(np.int64)))


@pytest.mark.parametrize("algorithm", ["delaunay", "hxt"])
def test_gmsh_seed_changes_topology(algorithm):
    h = 1e-3
    meshes = {s: sphere_mesh(D, element_size=h, algorithm=algorithm, gmsh_seed=s) for s in (0, 1, 2)}
    again = sphere_mesh(D, element_size=h, algorithm=algorithm, gmsh_seed=2)
    assert np.array_equal(again[0], meshes[2][0]) and np.array_equal(again[1], meshes[2][1])  # reproducible
    n0 = len(meshes[0][1])
    for s, (points, tets, info) in meshes.items():
        assert info["gmsh_seed"] == s and info["algorithm"] == algorithm
        assert (tet_volumes(points, tets) > 0).all()
        assert abs(len(tets) - n0) <= 0.03 * n0  # same size field: same count within 3 %
        assert abs(tet_volumes(points, tets).sum() / SPHERE_VOLUME - 1) < 0.03
        assert points[:, 2].min() == 0.0
        assert np.linalg.norm(points - [0, 0, R], axis=1).max() <= R * (1 + 1e-9)
    for a, b in ((0, 1), (0, 2), (1, 2)):
        (pa, ta, _), (pb, tb, _) = meshes[a], meshes[b]
        # not the same mesh, nor a rigid motion of it: the sorted tet volumes differ ...
        va, vb = np.sort(tet_volumes(pa, ta)), np.sort(tet_volumes(pb, tb))
        assert len(va) != len(vb) or not np.allclose(va, vb, rtol=1e-6, atol=0)
        # ... and (both in the sphere's own frame) hardly any node coincides
        shared = len(_node_keys(pa) & _node_keys(pb)) / min(len(pa), len(pb))
        assert shared < 0.2, (a, b, shared)


def test_gmsh_seed_and_mesh_seed_compose():
    p1, t1, _ = sphere_mesh(D, element_size=1.5e-3, gmsh_seed=1)
    p2, t2, info = sphere_mesh(D, element_size=1.5e-3, gmsh_seed=1, seed=5)
    assert np.array_equal(t1, t2) and not np.allclose(p1, p2)  # mesh.seed: same topology, moved nodes
    assert (tet_volumes(p2, t2) > 0).all() and info["seed"] == 5 and info["gmsh_seed"] == 1


def test_algorithm_hxt_and_netgen():
    points, tets, info = sphere_mesh(D, element_size=1e-3, algorithm="hxt")
    assert (tet_volumes(points, tets) > 0).all() and info["algorithm"] == "hxt"
    delaunay = sphere_mesh(D, element_size=1e-3)[1]
    assert len(tets) != len(delaunay)
    netgen = sphere_mesh(D, element_size=1.5e-3, optimize="netgen", gmsh_seed=1)
    assert (tet_volumes(netgen[0], netgen[1]) > 0).all() and netgen[2]["algorithm"] == "delaunay"
    with pytest.raises(ValueError, match=r"mesh\.algorithm = 'hxt' with mesh\.optimize = 'netgen'"):
        sphere_mesh(D, element_size=1e-3, algorithm="hxt", optimize="netgen")


def test_bad_algorithm_and_gmsh_seed_are_named():
    with pytest.raises(ValueError, match=r"mesh\.algorithm = 'tetgen'"):
        sphere_mesh(D, element_size=1e-3, algorithm="tetgen")
    with pytest.raises(ValueError, match=r"mesh\.gmsh_seed = -1"):
        sphere_mesh(D, element_size=1e-3, gmsh_seed=-1)
    with pytest.raises(ConfigError, match=r"mesh\.algorithm = 'tetgen'"):
        load_config(overrides=["mesh.algorithm=tetgen"])
    with pytest.raises(ConfigError, match=r"mesh\.gmsh_seed = -2"):
        load_config(overrides=["mesh.gmsh_seed=-2"])
    with pytest.raises(ConfigError, match=r"mesh\.gmsh_seed"):
        load_config(overrides=["mesh.gmsh_seed=1.5"])
    cfg = load_config(overrides=["mesh.element_size=2.5e-3", "mesh.algorithm=hxt", "mesh.gmsh_seed=3"])
    _, _, info = mesh_from_config(cfg)
    assert info["algorithm"] == "hxt" and info["gmsh_seed"] == 3


def test_perturb_last_bits_moves_every_coordinate_by_one_ulp(coarse):
    from cdem.mesh import perturb_last_bits

    points, tets = coarse[0], coarse[1]
    moved = perturb_last_bits(points, 3)
    step = np.abs(moved - points)
    assert np.all(step > 0) and np.all(step <= np.spacing(np.abs(points)) * (1 + 1e-12))
    assert np.any(moved > points) and np.any(moved < points)
    np.testing.assert_array_equal(perturb_last_bits(points, 3), moved)  # seeded
    assert not np.array_equal(perturb_last_bits(points, 4), moved)
    np.testing.assert_array_equal(perturb_last_bits(points, 0), points)
    assert np.all(tet_volumes(moved, tets) > 0)
