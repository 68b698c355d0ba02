"""Kinematic fragments (cdem.post.kinematic): the definition with no convention about partly broken faces.

References are built by hand from the geometry, independently of the module: the
solver's own spring pairs (cdem.sim.topology), rigid-body motions whose node pairs
coincide by construction, two halves of a box moved apart by a known amount, and
partitions whose mass-weighted Rand index is counted by hand.
"""

import json

import numpy as np
import pytest
import xarray as xr

from cdem.mesh import box_mesh
from cdem.post.kinematic import (
    bonded_faces,
    crosscheck,
    crosscheck_table,
    face_node_pairs,
    face_sizes,
    identical_mass_fraction,
)
from cdem.sim.topology import build_blocks

DENSITY = 2650.0
H = 1e-3  # cell size of the box, m


def box_blocks(nx=4, ny=2, nz=2):
    points, tets = box_mesh(nx, ny, nz, nx * H, ny * H, nz * H)
    return points, tets, build_blocks(points, tets)


def run_like(points, tets, blocks, x, v, broken, speed=100.0):
    """A dataset with the variables of a run file that the cross-check reads."""
    ns = blocks.n_springs
    config = {"material": {"density": DENSITY}, "numerics": {"fragment_rule": "any_spring_intact"}}
    return xr.Dataset(
        {
            "node_position": (("node", "xyz"), x),
            "node_velocity": (("node", "xyz"), v),
            "tet_volume": ("tet", blocks.volume),
            "face_tets": (("face", "side"), blocks.face_tets),
            "tet_node_connectivity": (("tet", "corner"), tets),
            "mesh_node_position": (("mesh_node", "xyz"), points),
            "spring_area": ("spring", blocks.spring_area),
            "spring_tensile_damage": ("spring", np.asarray(broken, float)),
            "spring_shear_damage": ("spring", np.zeros(ns)),
            "spring_broken": ("spring", np.asarray(broken, np.int8)),
            "impact_velocity": ((), speed),
        },
        attrs={"config": json.dumps(config)},
    )


def test_face_node_pairs_are_the_solvers_springs():
    points, tets, b = box_blocks()
    pairs = face_node_pairs(tets, b.face_tets)
    assert pairs.shape == (b.n_faces, 3, 2)
    springs = np.stack([b.spring_a, b.spring_b], axis=1).reshape(-1, 3, 2)
    for f in range(b.n_faces):
        assert sorted(map(tuple, pairs[f])) == sorted(map(tuple, springs[f]))
    # each pair starts at one point: the two copies of one mesh vertex
    x0 = b.x0.T
    assert np.array_equal(x0[pairs[:, :, 0]], x0[pairs[:, :, 1]])
    # the Kuhn cube's faces: edges (1, 1, sqrt 2) mm or (1, sqrt 2, sqrt 3) mm
    h = face_sizes(tets, points, pairs)
    kinds = np.array([(2 + np.sqrt(2)) / 3, (1 + np.sqrt(2) + np.sqrt(3)) / 3]) * H
    assert np.allclose(np.abs(h[:, None] - kinds[None, :]).min(axis=1), 0.0, atol=1e-15)


def test_a_rigid_motion_is_one_fragment_whatever_the_springs_say():
    points, tets, b = box_blocks()
    x0 = b.x0.T
    angle = 0.7
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x = x0 @ rot.T + np.array([0.01, -0.02, 0.005])
    omega = np.array([3e4, -1e4, 2e4])  # rad/s: 30 m/s at 1 mm
    v = np.array([5.0, 0.0, -80.0]) + np.cross(omega, x)
    ds = crosscheck(run_like(points, tets, b, x, v, np.ones(b.n_springs)))
    n = dict(zip(ds["definition"].values, ds["n_fragments"].values))
    assert n["any_spring_intact"] == b.n_tets  # every spring broken: every block alone
    for name in ds["definition"].values:
        if name.startswith("kinematic"):
            assert n[name] == 1
    assert ds["largest_fragment_mass_fraction"].sel(definition="kinematic_0.01") == 1.0


def halves_apart(b, gap, rel_speed):
    """Blocks with centroid x < 2 mm moved by -gap/2 and -rel_speed/2 along x, the others by +."""
    x0 = b.x0.T
    centroid_x = x0.reshape(4, b.n_tets, 3).mean(axis=0)[:, 0]
    side = np.where(centroid_x < 2 * H, -0.5, 0.5)[np.tile(np.arange(b.n_tets), 4)]
    x = x0 + np.outer(side * gap, [1.0, 0.0, 0.0])
    v = np.outer(side * rel_speed, [1.0, 0.0, 0.0]) + np.array([0.0, 0.0, -100.0])
    return x, v, centroid_x < 2 * H


@pytest.mark.parametrize(
    "gap, rel_speed, expected",
    [
        (0.0, 0.0, 1),  # pressed together and at rest relative to each other
        (0.5 * 0.02 * 1.13e-3, 0.0, 1),  # closed: half the gap tolerance of the smallest face
        (0.03 * 1.39e-3, 0.0, 2),  # open: beyond the tolerance of the largest face
        (0.0, 0.5, 1),  # 0.5 m/s apart: below 1 % of 100 m/s
        (0.0, 2.0, 2),  # 2 m/s apart: above it
    ],
)
def test_two_halves_are_two_fragments_once_open_or_separating(gap, rel_speed, expected):
    points, tets, b = box_blocks()
    x, v, left = halves_apart(b, gap, rel_speed)
    ds = crosscheck(run_like(points, tets, b, x, v, np.zeros(b.n_springs)))
    kin = ds.sel(definition="kinematic_0.01")
    assert int(kin["n_fragments"]) == expected
    # every spring intact: the connectivity rules see one piece
    assert int(ds["n_fragments"].sel(definition="any_spring_intact")) == 1
    if expected == 2:
        # the halves have equal mass; the mass-median of two equal pieces is their size
        assert float(kin["largest_fragment_mass_fraction"]) == pytest.approx(0.5, rel=1e-12)
        volume = b.volume[left].sum()
        assert float(kin["d50"]) == pytest.approx(np.cbrt(6 * volume / np.pi), rel=1e-12)
        # one piece against two: no fragment in common
        assert float(ds["identical_mass_fraction"].sel(definition="any_spring_intact")) == 0.0
    assert float(kin["identical_mass_fraction"]) == 1.0


def test_the_velocity_tolerance_is_relative_to_the_impact_speed():
    points, tets, b = box_blocks()
    x, v, _ = halves_apart(b, 0.0, 3.0)  # 3 m/s apart: 3 % of 100 m/s
    ds = crosscheck(run_like(points, tets, b, x, v, np.zeros(b.n_springs)))
    n = dict(zip(ds["definition"].values, ds["n_fragments"].values))
    assert (n["kinematic_0.005"], n["kinematic_0.01"], n["kinematic_0.02"], n["kinematic_0.05"]) == (2, 2, 2, 1)
    assert np.isnan(ds["velocity_tolerance"].sel(definition="two_of_three_broken"))
    table = crosscheck_table(ds)
    assert "| kinematic_0.05 | 1 | 100.0 |" in table


def test_bonded_faces_needs_all_three_pairs():
    points, tets, b = box_blocks(1, 1, 1)
    pairs = face_node_pairs(tets, b.face_tets)
    h = face_sizes(tets, points, pairs)
    x = b.x0.T.copy()
    v = np.zeros_like(x)
    moved = pairs[0, 2, 1]
    x[moved] += [0.0, 0.0, 0.1 * h[0]]  # one vertex of face 0 opened on side B
    bonded = bonded_faces(x, v, pairs, h, 100.0, 0.01, 0.02)
    touches = (pairs == moved).any(axis=(1, 2))
    assert touches[0]
    assert np.array_equal(bonded, ~touches)


def test_identical_mass_fraction_by_hand():
    mass = np.array([1.0, 2.0, 3.0])
    assert identical_mass_fraction([0, 1, 2], [0, 1, 2], mass) == 1.0
    assert identical_mass_fraction([0, 0, 1], [1, 1, 0], mass) == 1.0  # the labels' names do not matter
    assert identical_mass_fraction([0, 0, 1], [0, 1, 1], mass) == 0.0  # {1, 2} {3} against {1} {2, 3}
    assert identical_mass_fraction([0, 0, 1], [0, 1, 2], mass) == 0.5  # only {3} (mass 3 of 6) in both
    assert identical_mass_fraction([0, 1, 2], [0, 0, 1], mass) == 0.5  # symmetric


def test_bad_input_names_what_is_missing():
    points, tets, b = box_blocks(1, 1, 1)
    ds = run_like(points, tets, b, b.x0.T, np.zeros((b.n_nodes, 3)), np.zeros(b.n_springs))
    with pytest.raises(ValueError, match="mesh_node_position"):
        crosscheck(ds.drop_vars("mesh_node_position"))
    with pytest.raises(ValueError, match="reference velocity tolerance"):
        crosscheck(ds, velocity_tolerances=(0.02,), reference=0.01)
    shared = [len(set(tets[0]) & set(tets[e])) for e in range(b.n_tets)]
    not_neighbours = [[0, e] for e in range(1, b.n_tets) if shared[e] < 3]
    assert not_neighbours  # the Kuhn cube: tet 0 shares only an edge with some tets
    with pytest.raises(ValueError, match="three vertices"):
        face_node_pairs(tets, not_neighbours[:1])


def test_the_command_on_a_real_run_agrees_with_cdem_fragments(tmp_path, capsys):
    from cdem.cli import main

    tiny = ["--set", "mesh.element_size=4e-3", "--set", "scene.duration=3e-6"]
    assert main(["mesh", *tiny, "-o", str(tmp_path / "mesh.nc")]) == 0
    run = tmp_path / "run.nc"
    assert (
        main(["run", "--mesh", str(tmp_path / "mesh.nc"), "--velocity", "100", "-o", str(run), "--quiet", *tiny]) == 0
    )
    capsys.readouterr()
    assert main(["fragments-crosscheck", str(run), "-o", str(tmp_path / "cc.nc")]) == 0
    table = capsys.readouterr().out
    assert table.count("\n| ") == 2 + 2 + 4  # header, separator and a row per definition
    ds = xr.load_dataset(tmp_path / "cc.nc")
    for rule in ("any_spring_intact", "two_of_three_broken"):
        assert main(["fragments", str(run), "--rule", rule, "-o", str(tmp_path / f"{rule}.nc")]) == 0
        frag = xr.load_dataset(tmp_path / f"{rule}.nc")
        row = ds.sel(definition=rule)
        assert int(row["n_fragments"]) == int(frag["fragment_count"])
        assert float(row["d50"]) == float(frag["d50"])
    for name, var in ds.data_vars.items():
        assert var.attrs.get("units") and var.attrs.get("long_name"), name
    assert ds.attrs["config"] and ds.attrs["impact_velocity"] == 100.0
    # a file that is not a run is refused by name, and nothing is written
    try:
        rc = main(["fragments-crosscheck", str(tmp_path / "mesh.nc"), "-o", str(tmp_path / "bad.nc")])
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2 and "mesh.nc" in capsys.readouterr().err
    assert not (tmp_path / "bad.nc").exists()


def _crosscheck_like(velocity, d50_any, d50_two, d50_kin, largest=(0.9, 0.8, 0.7)):
    """A dataset shaped like :func:`crosscheck`'s (the two rules, kinematic at 0.01)."""
    import xarray as xr

    names = ["any_spring_intact", "two_of_three_broken", "kinematic_0.01"]
    return xr.Dataset(
        {
            "largest_fragment_mass_fraction": ("definition", np.array(largest)),
            "d50": ("definition", np.array([d50_any, d50_two, d50_kin])),
            "identical_mass_fraction": ("definition", np.array([0.5, 0.75, 1.0])),
        },
        coords={"definition": ("definition", np.array(names, dtype=object))},
        attrs={"impact_velocity": velocity, "reference_velocity_tolerance": 0.01},
    )


def test_crosscheck_overview_says_which_rule_the_kinematics_support():
    """Per rule: the median of |D50_rule - D50_kin| / D50_kin over the runs, and in how many
    runs its D50 is the closer one. Run a: 2-of-3 closer (10 % against 50 %); run b: 'any'
    closer (0 % against 20 %); run c: both equal (25 %), counted for neither."""
    from cdem.post.kinematic import crosscheck_overview

    runs = [
        _crosscheck_like(100.0, 3e-3, 2.2e-3, 2e-3),
        _crosscheck_like(50.0, 5e-3, 6e-3, 5e-3),
        _crosscheck_like(25.0, 5e-3, 3e-3, 4e-3),
    ]
    md = crosscheck_overview(runs, ["a", "b", "c"])
    assert "| a | 100 | 90.0 | 3.00 | 80.0 | 2.20 | 70.0 | 2.00 | 50.0 | 75.0 |" in md
    assert md.index("| a | 100 |") < md.index("| b | 50 |") < md.index("| c | 25 |")
    assert "| any_spring_intact | 25.0 | 1 of 3 |" in md  # median of 50, 0, 25 %
    assert "| two_of_three_broken | 20.0 | 1 of 3 |" in md  # median of 10, 20, 25 %
    runs.append(_crosscheck_like(25.0, 10e-3, 10e-3, 10e-3, largest=(1.0, 1.0, 0.995)))  # intact: not counted
    md = crosscheck_overview(runs, ["a", "b", "c", "d"])
    assert "Over the 3 of 4 runs" in md and "| two_of_three_broken | 20.0 | 1 of 3 |" in md


def test_crosscheck_report_cli_lists_diverged_runs_and_refuses_other_files(tmp_path, capsys):
    from cdem.cli import main

    (tmp_path / "s1").mkdir()
    (tmp_path / "s2").mkdir()
    _crosscheck_like(100.0, 3e-3, 2.2e-3, 2e-3).to_netcdf(tmp_path / "s1" / "v100.nc")
    (tmp_path / "s2" / "v50.nc").write_bytes(b"")  # a diverged run's placeholder
    out = tmp_path / "report.md"
    assert (
        main(["fragments-crosscheck-report", str(tmp_path / "s1/v100.nc"), str(tmp_path / "s2/v50.nc"), "-o", str(out)])
        == 0
    )
    text = out.read_text()
    assert "| s1 | 100 |" in text and "Not shown (the run diverged" in text and "s2/v50.nc" in text
    main(["fragments-crosscheck-report", str(tmp_path / "s1/v100.nc"), "--labels", "member 1", "-o", str(out)])
    assert "| member 1 | 100 |" in out.read_text()  # a label of one's own instead of the folder's name
    capsys.readouterr()
    two = [str(tmp_path / "s1/v100.nc"), str(tmp_path / "s2/v50.nc")]
    assert main(["fragments-crosscheck-report", *two, "--labels", "a"]) == 2  # bad input: exit 2
    assert "1 --labels for 2 files" in capsys.readouterr().err
    (tmp_path / "other.nc").write_text("not netcdf")
    assert main(["fragments-crosscheck-report", str(tmp_path / "other.nc"), "-o", str(tmp_path / "x.md")]) == 2
    assert "other.nc: not a readable netCDF" in capsys.readouterr().err
    assert not (tmp_path / "x.md").exists()
