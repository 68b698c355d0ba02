"""Hand-made cases with known answers for cdem.post.fragments (MODEL.md section 5)."""
import json
import math

import numpy as np
import pytest
import xarray as xr

from cdem.post.fragments import (d50, fragment_properties, fragments_dataset, fragments_from_run,
                            grading_curve, label_fragments, mean_damage)

RHO = 3200.0
MM = 1e-3


# ---------------------------------------------------------------- hand-built meshes

def box_row(n_boxes, h):
    """A row of boxes (dims h = (hx, hy, hz)) along x, each split into 5 tets.

    The central tet of every box is on the corners of even global parity
    (i + j + k), so the face diagonals of neighbouring boxes match. Returns points (P,3), tets (E,4),
    box index of every tet.
    """
    hx, hy, hz = h
    points, index = [], {}
    for i in range(n_boxes + 1):
        for j in range(2):
            for k in range(2):
                index[(i, j, k)] = len(points)
                points.append((i * hx, j * hy, k * hz))
    tets, box = [], []
    for b in range(n_boxes):
        corners = [(b + i, j, k) for i in range(2) for j in range(2) for k in range(2)]
        central = [c for c in corners if (c[0] + c[1] + c[2]) % 2 == 0]
        others = [c for c in corners if (c[0] + c[1] + c[2]) % 2 == 1]
        tets.append([index[c] for c in central])
        for o in others:   # corner tet: the corner and its 3 edge neighbours
            nb = [c for c in central if sum(abs(np.subtract(c, o))) == 1]
            tets.append([index[o]] + [index[c] for c in nb])
        box += [b] * 5
    return np.array(points, float), np.array(tets, np.int64), np.array(box)


def interior_faces(tets):
    """Interior faces (pairs of tets sharing 3 points) and each face's 3 point ids."""
    seen, face_tets, face_points = {}, [], []
    for e, t in enumerate(tets):
        for drop in range(4):
            key = tuple(sorted(np.delete(t, drop)))
            if key in seen:
                face_tets.append((seen[key], e))
                face_points.append(key)
            else:
                seen[key] = e
    return np.array(face_tets, np.int64), np.array(face_points, np.int64)


def tet_volumes(points, tets):
    p = points[tets]
    return np.abs(np.linalg.det(p[:, 1:] - p[:, :1])) / 6.0


def split_nodes(points, tets):
    """Node k * n_tets + e = corner k of tet e."""
    return points[tets.T.reshape(-1)]


# ---------------------------------------------------------------- labels

def test_two_tets_one_face():
    face_tets = np.array([[0, 1]])
    assert np.array_equal(label_fragments(2, face_tets, np.array([1, 0, 0], np.int8)), [0, 0])
    assert np.array_equal(label_fragments(2, face_tets, np.array([1, 1, 0], np.int8)), [0, 0])
    assert np.array_equal(label_fragments(2, face_tets, np.array([1, 1, 1], np.int8)), [0, 1])


def test_box_row_cut_volumes_diameters_masses():
    h = (1.5 * MM, 2.0 * MM, 4.0 * MM)
    points, tets, box = box_row(3, h)
    face_tets, face_points = interior_faces(tets)
    assert len(tets) == 15 and len(face_tets) == 3 * 4 + 2 * 2
    vol = tet_volumes(points, tets)
    # cut the plane x = 2 hx (between box 1 and box 2): break every spring there
    on_cut = np.all(np.isclose(points[face_points][:, :, 0], 2 * h[0]), axis=1)
    assert on_cut.sum() == 2
    broken = np.repeat(on_cut, 3).astype(np.int8)
    labels = label_fragments(len(tets), face_tets, broken, vol)
    assert np.array_equal(labels, np.where(box < 2, 0, 1))   # 2 boxes first (larger)

    pos = split_nodes(points, tets)
    A = np.array([[0.0, -3.0, 1.0], [3.0, 0.0, -2.0], [-1.0, 2.0, 0.0]]) * 1e3
    b = np.array([0.0, 0.0, -100.0])
    vel = pos @ A.T + b                               # linear field: v(centroid) is exact
    n_s = 3 * len(face_tets)
    props = fragment_properties(labels, vol, RHO, pos, vel, face_tets, np.ones(n_s),
                                np.zeros(n_s), np.zeros(n_s))
    box_v = h[0] * h[1] * h[2]
    V = np.array([2 * box_v, box_v])
    assert np.array_equal(props["n_tets"], [10, 5])
    np.testing.assert_allclose(props["volume"], V, rtol=1e-12)
    np.testing.assert_allclose(props["mass"], RHO * V, rtol=1e-12)
    np.testing.assert_allclose(props["equivalent_diameter"], (6 * V / math.pi) ** (1 / 3),
                               rtol=1e-12)
    # the 5-tet split weights the corners symmetrically, so the node covariance is
    # diagonal with distinct entries: principal axes = x, y, z. Extents
    # (2 hx, hy, hz) = (3, 2, 4) mm -> 3 mm; (hx, hy, hz) = (1.5, 2, 4) mm -> 2 mm
    np.testing.assert_allclose(props["sieve_size"], [2 * h[0], h[1]], rtol=1e-9)
    c = np.array([[h[0], h[1] / 2, h[2] / 2], [2.5 * h[0], h[1] / 2, h[2] / 2]])
    np.testing.assert_allclose(props["centroid"], c, rtol=1e-12)
    np.testing.assert_allclose(props["velocity"], c @ A.T + b, rtol=1e-9, atol=1e-12)
    # intact springs, zero damage everywhere except the cut (broken, F = 0 given here)
    np.testing.assert_allclose(props["tensile_damage"], [0.0, 0.0])


def test_single_tet_sieve_size_same_way():
    # right-angle tet with legs 1, 2, 3 mm along the axes; its 4 points' covariance
    # is computed here by hand-coded formulas and the extents along its eigenvectors
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]], float) * MM
    d = p - p.mean(axis=0)
    _, axes = np.linalg.eigh(d.T @ d / 4)
    proj = d @ axes
    expected = np.sort(proj.max(axis=0) - proj.min(axis=0))[1]
    props = fragment_properties(np.array([0]), np.array([1e-9]), RHO, p, np.zeros((4, 3)),
                                np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0),
                                np.zeros(0))
    np.testing.assert_allclose(props["sieve_size"], [expected], rtol=1e-9)
    assert math.isnan(props["tensile_damage"][0])


def test_labels_deterministic():
    # 4 tets in a chain 0-1-2-3, face (1,2) cut: fragments {0,1} and {2,3}
    face_tets = np.array([[0, 1], [1, 2], [2, 3]])
    broken = np.array([0, 0, 0, 1, 1, 1, 0, 1, 0], np.int8)
    assert np.array_equal(label_fragments(4, face_tets, broken), [0, 0, 1, 1])
    # equal volumes: tie broken by the smallest tet index
    assert np.array_equal(label_fragments(4, face_tets, broken, np.ones(4)), [0, 0, 1, 1])
    # larger volume first
    assert np.array_equal(label_fragments(4, face_tets, broken, [1, 1, 1, 5]), [1, 1, 0, 0])
    # face order (and the side order within a face) does not change the labels
    perm = [2, 0, 1]
    shuffled = label_fragments(4, face_tets[perm][:, ::-1], broken.reshape(3, 3)[perm].ravel())
    assert np.array_equal(shuffled, [0, 0, 1, 1])
    # isolated tets (no faces) are their own fragments, numbered by tet index
    assert np.array_equal(label_fragments(3, np.zeros((0, 2), int), np.zeros(0)), [0, 1, 2])


# ---------------------------------------------------------------- grading and D50

def test_grading_curve_equal_masses():
    sizes, passing = grading_curve(np.array([8, 2, 1, 4]) * MM, np.ones(4))
    np.testing.assert_array_equal(sizes, np.array([1, 2, 4, 8]) * MM)
    np.testing.assert_array_equal(passing, [0.25, 0.5, 0.75, 1.0])
    assert d50(np.array([8, 2, 1, 4]) * MM, np.ones(4)) == 2 * MM


def test_grading_curve_merges_equal_sizes():
    sizes, passing = grading_curve([2.0, 1.0, 2.0], [1.0, 1.0, 2.0])
    np.testing.assert_array_equal(sizes, [1.0, 2.0])
    np.testing.assert_array_equal(passing, [0.25, 1.0])


def test_d50_log_interpolation():
    # masses 1,2,3,4 -> passing 0.1, 0.3, 0.6, 1.0; 0.5 lies 2/3 of the way from
    # size 2 to size 4 in log size: exp(ln 2 + (2/3) ln 2) = 2 * 2**(2/3)
    assert d50([1.0, 2.0, 4.0, 8.0], [1.0, 2.0, 3.0, 4.0]) == pytest.approx(2 * 2 ** (2 / 3),
                                                                             rel=1e-12)


def test_d50_single_fragment_and_dominant_smallest():
    assert d50([0.01], [4.0]) == 0.01
    assert d50([1.0, 5.0], [3.0, 1.0]) == 1.0       # smallest size passes 75 %
    assert math.isnan(d50([], []))


# ---------------------------------------------------------------- damage factors

def damage_case():
    """Tets 0-1-2 in a chain plus isolated tet 3; face (0,1) fully broken.

    Springs 0-2 (face 0, broken): area 1, 2, 3, F = 1.
    Springs 3-5 (face 1, intact face): area 1, 1, 2; F_dt 0.2, 0.4, 1; F_dc 0, 0.3, 1
    (spring 5 broken, the face still joins tets 1 and 2).
    """
    face_tets = np.array([[0, 1], [1, 2]])
    broken = np.array([1, 1, 1, 0, 0, 1], np.int8)
    area = np.array([1.0, 2.0, 3.0, 1.0, 1.0, 2.0])
    f_dt = np.array([1.0, 1.0, 1.0, 0.2, 0.4, 1.0])
    f_dc = np.array([1.0, 1.0, 1.0, 0.0, 0.3, 1.0])
    vol = np.array([1.0, 2.0, 2.0, 0.5]) * 1e-9
    return face_tets, broken, area, f_dt, f_dc, vol


def test_fragment_damage_by_hand():
    face_tets, broken, area, f_dt, f_dc, vol = damage_case()
    labels = label_fragments(4, face_tets, broken, vol)
    assert np.array_equal(labels, [1, 0, 0, 2])   # {1,2} V=4, {0} V=1, {3} V=0.5
    pos = np.random.default_rng(0).normal(size=(16, 3)) * MM
    props = fragment_properties(labels, vol, RHO, pos, np.zeros((16, 3)), face_tets,
                                area, f_dt, f_dc, broken)
    # fragment 0: internal springs 3-5 plus broken boundary springs 0-2
    #   sum A = 4 + 6 = 10; sum A F_dt = 0.2 + 0.4 + 2 + 6 = 8.6; sum A F_dc = 8.3
    # fragment 1: boundary springs 0-2 only -> 1, 1; fragment 2: no springs -> NaN
    np.testing.assert_allclose(props["tensile_damage"][:2], [0.86, 1.0], rtol=1e-12)
    np.testing.assert_allclose(props["shear_damage"][:2], [0.83, 1.0], rtol=1e-12)
    assert np.isnan(props["tensile_damage"][2]) and np.isnan(props["shear_damage"][2])
    f_at, f_ac = mean_damage(props["tensile_damage"], props["shear_damage"])
    assert f_at == pytest.approx((0.86 + 1.0) / 2, rel=1e-12)
    assert f_ac == pytest.approx((0.83 + 1.0) / 2, rel=1e-12)
    # without spring_broken the boundary springs (all broken by definition) count too
    props2 = fragment_properties(labels, vol, RHO, pos, np.zeros((16, 3)), face_tets,
                                 area, f_dt, f_dc)
    np.testing.assert_allclose(props2["tensile_damage"], props["tensile_damage"])


def test_mean_damage_all_nan():
    f_at, f_ac = mean_damage([np.nan], [np.nan])
    assert math.isnan(f_at) and math.isnan(f_ac)


# ---------------------------------------------------------------- run dataset

def synthetic_run():
    h = (1.5 * MM, 2.0 * MM, 4.0 * MM)
    points, tets, box = box_row(3, h)
    face_tets, face_points = interior_faces(tets)
    on_cut = np.all(np.isclose(points[face_points][:, :, 0], 2 * h[0]), axis=1)
    n_s = 3 * len(face_tets)
    broken = np.repeat(on_cut, 3).astype(np.int8)
    damage = np.where(broken == 1, 1.0, 0.25)
    pos = split_nodes(points, tets)
    vel = np.tile([0.0, 0.0, -50.0], (len(pos), 1))
    config = {"material": {"density": RHO}}
    run = xr.Dataset(
        {
            "node_position": (("node", "xyz"), pos),
            "node_velocity": (("node", "xyz"), vel),
            "tet_volume": (("tet",), tet_volumes(points, tets)),
            "face_tets": (("face", "side"), face_tets),
            "spring_area": (("spring",), np.full(n_s, 1e-7)),
            "spring_tensile_damage": (("spring",), damage),
            "spring_shear_damage": (("spring",), damage / 2),
            "spring_broken": (("spring",), broken),
            "impact_velocity": ((), 50.0, {"units": "m s-1"}),
        },
        attrs={"config": json.dumps(config), "cdem_version": "0.1.0", "git_commit": "abc"},
    )
    return run, h, box


def test_fragments_from_run(tmp_path):
    run, h, box = synthetic_run()
    ds = fragments_from_run(run)
    box_v = h[0] * h[1] * h[2]
    assert int(ds["fragment_count"]) == 2
    assert np.array_equal(ds["tet_fragment"].values, np.where(box < 2, 0, 1))
    np.testing.assert_allclose(ds["fragment_volume"].values, [2 * box_v, box_v], rtol=1e-12)
    assert float(ds["total_mass"]) == pytest.approx(RHO * 3 * box_v, rel=1e-12)
    assert float(ds["largest_fragment_mass_fraction"]) == pytest.approx(2 / 3, rel=1e-12)
    d_eq = (6 * np.array([2 * box_v, box_v]) / math.pi) ** (1 / 3)
    # passing: smaller diameter holds 1/3, the larger 1 -> 0.5 at 1/4 of the log step
    expected_d50 = math.exp(math.log(d_eq[1]) + 0.25 * (math.log(d_eq[0]) - math.log(d_eq[1])))
    assert float(ds["d50"]) == pytest.approx(expected_d50, rel=1e-12)
    np.testing.assert_allclose(ds["grading_passing"].values, [1 / 3, 1.0], rtol=1e-12)
    np.testing.assert_allclose(ds["fragment_velocity"].values, [[0, 0, -50.0]] * 2, atol=1e-9)
    # fragment 0: 4 + 4 faces inside boxes 0, 1 + 2 between them, at 0.25, plus the 2
    # broken cut faces at 1 (all spring areas equal); fragment 1: 4 internal + 2 cut
    np.testing.assert_allclose(ds["fragment_tensile_damage"].values,
                               [(10 * 0.25 + 2) / 12, (4 * 0.25 + 2) / 6], rtol=1e-12)
    np.testing.assert_allclose(ds["fragment_shear_damage"].values,
                               [(10 * 0.125 + 1) / 12, (4 * 0.125 + 1) / 6], rtol=1e-12)
    assert float(ds["mean_tensile_damage"]) == pytest.approx((0.375 + 0.5) / 2, rel=1e-12)
    assert float(ds["mean_shear_damage"]) == pytest.approx((0.1875 + 0.25) / 2, rel=1e-12)
    assert float(ds["impact_velocity"]) == 50.0
    assert ds.attrs["cdem_kind"] == "fragments"
    assert ds.attrs["git_commit"] == "abc" and ds.attrs["cdem_version"] == "0.1.0"
    assert json.loads(ds.attrs["config"])["material"]["density"] == RHO

    for name, var in ds.variables.items():
        assert "units" in var.attrs and "long_name" in var.attrs, name
    path = tmp_path / "fragments.nc"
    ds.to_netcdf(path)
    with xr.open_dataset(path) as back:
        assert int(back["fragment_count"]) == 2
        np.testing.assert_allclose(back["d50"].values, ds["d50"].values)
        for name, var in back.variables.items():
            assert "units" in var.attrs and "long_name" in var.attrs, name

    run.to_netcdf(tmp_path / "run_050.nc")
    with xr.open_dataset(tmp_path / "run_050.nc") as r:
        assert fragments_from_run(r).attrs["source_run"] == "run_050.nc"


def test_fragments_from_run_missing_variable():
    run, _, _ = synthetic_run()
    with pytest.raises(ValueError, match="spring_area"):
        fragments_from_run(run.drop_vars("spring_area"))
    with pytest.raises(ValueError, match="config"):
        no_config = run.copy(deep=True)
        del no_config.attrs["config"]
        fragments_from_run(no_config)


def test_intact_sphere_like_single_fragment():
    face_tets, broken, area, f_dt, f_dc, vol = damage_case()
    broken[:] = 0
    labels = label_fragments(3, face_tets, broken, vol[:3])
    assert np.array_equal(labels, [0, 0, 0])
    props = fragment_properties(labels, vol[:3], RHO, np.zeros((12, 3)), np.zeros((12, 3)),
                                face_tets, area, f_dt * 0, f_dc * 0, broken)
    ds = fragments_dataset(labels, props)
    assert float(ds["d50"]) == pytest.approx((6 * 5e-9 / math.pi) ** (1 / 3), rel=1e-12)
    assert float(ds["largest_fragment_mass_fraction"]) == 1.0
