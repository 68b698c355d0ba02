"""Headless renderings of Figs. 4 and 5 (cdem.render3d) and their geometry."""

import numpy as np
import pytest
import xarray as xr
from matplotlib.image import imread

from cdem.api import fragments_file, run_impact
from cdem.config import load_config
from cdem.io import CdemInputError, write_netcdf_atomic
from cdem.mesh import box_mesh, sphere_mesh
from cdem.plot.render3d import (
    DAMAGE_LABEL,
    cut_points,
    face_section,
    fig04_fragments,
    fig05_damage,
    plane_section,
    reference_positions,
    render_panels,
    render_run_figures,
)
from cdem.post.export import face_corner, fragment_surface_slots, interface_triangles, outer_face_slots


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Two tiny runs (92 tets, 8 us; 150 m/s fragments, 50 m/s stays nearly whole)
    with a t = 0 snapshot, and their fragments files."""
    d = tmp_path_factory.mktemp("render")
    points, tets, _ = sphere_mesh(0.010, element_size=3.0e-3)
    cfg = load_config(
        None,
        [
            "scene.duration=8e-6",
            "scene.output_interval=1e-6",
            "scene.snapshot_times=[0.0]",
            "numerics.checkpoint_interval=null",
        ],
    )
    for v in (50, 150):
        write_netcdf_atomic(run_impact(cfg, points, tets, float(v)), d / f"v{v}.nc")
        fragments_file(d / f"v{v}.nc", d / f"f{v}.nc")
    return d


def assert_png(path, name):
    assert path.name == name and path.is_file()
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 300
    assert image[..., :3].std() > 0.05, "not a blank image"


def test_render_run_figures_writes_two_pngs(files, tmp_path):
    paths = render_run_figures(files / "v150.nc", files / "f150.nc", tmp_path / "figs", "150")
    assert [p.name for p in paths] == ["fig04_fragments_v150.png", "fig05_damage_v150.png"]
    for p in paths:
        assert_png(p, p.name)
    assert not list((tmp_path / "figs").glob(".*")), "no temporary file left behind"


def test_render_panels(files, tmp_path):
    runs = [files / "v50.nc", files / "v150.nc"]
    frags = [files / "f50.nc", None]  # None: fragments labelled from the run itself
    paths = render_panels(runs, frags, ["50", "150"], tmp_path)
    assert [p.name for p in paths] == ["fig04_fragments.png", "fig05_damage.png"]
    for p in paths:
        assert_png(p, p.name)
    wide, single = imread(paths[0]), imread(render_run_figures(runs[1], None, tmp_path, "150")[0])
    assert wide.shape[1] > 1.5 * single.shape[1], "panels side by side"
    with pytest.raises(ValueError, match="one length"):
        render_panels(runs, frags, ["50"], tmp_path)
    with pytest.raises(CdemInputError, match="f50.nc.*expected 'run'"):
        render_panels([files / "f50.nc"], [None], ["50"], tmp_path)


def test_fig04_draws_the_facing_fragment_surfaces(files):
    run, frag = xr.load_dataset(files / "v150.nc"), xr.load_dataset(files / "f150.nc")
    n = run.sizes["tet"]
    ax = fig04_fragments(run, frag)
    (polys,) = ax.collections
    ax.figure.canvas.draw()  # 3D collections are projected at draw time
    k_a, k_b = face_corner(run.tet_node_connectivity.values, run.face_tets.values)
    tet, _, fragment = fragment_surface_slots(n, run.face_tets.values, k_a, k_b, frag.tet_fragment.values)
    # back faces culled: about half of the closed fragment surfaces face the viewer
    assert 0.3 * tet.size < len(polys.get_paths()) < 0.7 * tet.size
    assert "150 m/s" in ax.get_title() and f"{int(frag.fragment_count)} fragments" in ax.get_title()
    assert ax.get_xlabel() == "x (mm)" and ax.get_zlabel() == "z (mm)"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0].startswith("#0: ") and labels[0].endswith(" mm")
    assert np.unique(fragment).size == int(frag.fragment_count)


def test_fragment_surface_of_an_intact_sphere_is_its_outer_surface(files):
    run = xr.load_dataset(files / "v150.nc")
    n = run.sizes["tet"]
    tets = run.tet_node_connectivity.values
    _, counts = np.unique(
        np.sort(tets[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), axis=1),
        axis=0,
        return_counts=True,
    )
    n_outer = int(np.sum(counts == 1))
    k_a, k_b = face_corner(tets, run.face_tets.values)
    assert outer_face_slots(n, run.face_tets.values, k_a, k_b)[0].size == n_outer
    tet, _, _ = fragment_surface_slots(n, run.face_tets.values, k_a, k_b, np.zeros(n, int))
    assert tet.size == n_outer
    # every block its own fragment: all 4 faces of every block
    tet, _, fragment = fragment_surface_slots(n, run.face_tets.values, k_a, k_b, np.arange(n))
    assert tet.size == 4 * n and np.array_equal(np.sort(fragment), np.repeat(np.arange(n), 4))


def test_fig05_section_and_colorbar(files):
    run = xr.load_dataset(files / "v150.nc")
    ax = fig05_damage(run)
    blocks, lines = ax.collections
    assert len(blocks.get_paths()) > 10 and len(lines.get_paths()) > 10
    for c in (blocks, lines):
        values = np.asarray(c.get_array())
        assert values.min() >= 0.0 and values.max() <= 1.0 and c.get_clim() == (0.0, 1.0)
    assert np.asarray(lines.get_array()).max() > 0.5, "a fragmented run has damaged interfaces"
    cbar_axes = [a for a in ax.figure.axes if a is not ax]
    assert cbar_axes and cbar_axes[0].get_ylabel() == DAMAGE_LABEL
    assert "original positions" in ax.get_title()
    assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "z (mm)"
    np.testing.assert_allclose(reference_positions(run), run.snapshot_node_position.values[0])


def test_plane_section_of_a_box_has_the_box_cross_section():
    """A 2 x 1 x 3 box cut at y = 0.37: polygons cover 2 x 3 exactly, face segments lie in the plane."""
    points, tets = box_mesh(3, 2, 4, 2.0, 1.0, 3.0)
    n = len(tets)
    x = points[tets.T.reshape(-1)]  # split nodes k n + e
    tet, a, b, t, count = plane_section(x, n, 0.37)
    assert set(np.unique(count)) <= {3, 4}
    p = cut_points(x, n, tet, a, b, t)
    np.testing.assert_allclose(p[:, :, 1], 0.37)
    xz = p[:, :, [0, 2]]
    area = 0.5 * (xz[:, :, 0] * np.roll(xz[:, :, 1], -1, axis=1) - np.roll(xz[:, :, 0], -1, axis=1) * xz[:, :, 1])
    area = area.sum(axis=1)
    assert np.all(np.abs(area) > 0), "no degenerate polygon"
    assert np.all(np.sign(area) == np.sign(area[0])), "points ordered around every polygon"
    np.testing.assert_allclose(np.abs(area).sum(), 6.0)
    # the same cut mapped through a uniform stretch: area scales by the stretch of x and z (2 x 3)
    stretched = x * np.array([2.0, 1.0, 3.0])
    q = cut_points(stretched, n, tet, a, b, t)[:, :, [0, 2]]
    area2 = 0.5 * (q[:, :, 0] * np.roll(q[:, :, 1], -1, axis=1) - np.roll(q[:, :, 0], -1, axis=1) * q[:, :, 1])
    np.testing.assert_allclose(np.abs(area2.sum(axis=1)).sum(), 36.0)
    # interior faces crossed by the plane: segments in the plane
    from cdem.sim.topology import build_blocks

    blocks = build_blocks(points, tets)
    tri = interface_triangles(n, blocks.face_tets, face_corner(tets, blocks.face_tets)[0])
    faces, seg = face_section(x, x, tri, 0.37)
    assert faces.size > 0
    np.testing.assert_allclose(seg[:, :, 1], 0.37)
