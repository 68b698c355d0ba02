"""Summary dataset and figures, on small synthetic run and fragments datasets."""

import json
import math

import numpy as np
import pytest
import xarray as xr

from cdem.config import load_config
from cdem.io import CdemInputError, open_cdem_dataset, provenance_attrs, write_netcdf_atomic
from cdem.post.summary import (
    ENERGY_NAMES,
    PAPER_VALUES,
    SummaryInputError,
    build_summary,
    write_summary,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _cfg(velocity, **numerics):
    cfg = load_config(None, [f"scene.velocities=[{velocity}]"])
    cfg["numerics"].update(numerics)
    return cfg


def _var(dims, data, units, long_name):
    return xr.Variable(dims, data, {"units": units, "long_name": long_name})


def make_run(path, velocity, cfg=None, n_t=21, n_tets=8):
    """A run dataset with the variables and attributes `cdem run` writes."""
    cfg = cfg or _cfg(velocity)
    e0 = 0.5 * 1.6755e-3 * velocity**2  # 10 mm sphere of 3200 kg/m3
    t = np.linspace(0.0, 10e-6, n_t)
    s = 1.0 - np.exp(-t / 3e-6)  # share of E0 that has left the kinetic energy
    shares = {  # final fractions of the non-kinetic energies (sum 0.6)
        "element_strain_energy": 0.01,
        "spring_strain_energy": 0.02,
        "spring_fracture_energy": 0.1,
        "friction_energy": 0.3,
        "damping_energy": 0.15,
        "wall_strain_energy": 0.005,
        "wall_friction_energy": 0.015,
    }
    energies = {name: e0 * share * s / s[-1] * 0.6 / 0.6 for name, share in shares.items()}
    energies["kinetic_energy"] = e0 * (1.0 - 0.6 * s / s[-1])
    energies["kinetic_energy_block"] = 0.98 * energies["kinetic_energy"]
    residual = e0 - sum(energies[n] for n in ENERGY_NAMES if n != "kinetic_energy_block")
    residual = residual + e0 * 1e-3 * np.sin(np.arange(n_t))  # a visible residual
    ramp = s / s[-1]
    v = {name: _var(("time",), energies[name], "J", name.replace("_", " ")) for name in ENERGY_NAMES}
    v.update(
        energy_residual=_var(("time",), residual, "J", "energy residual"),
        fracture_degree=_var(("time",), 0.003 * velocity * ramp, "1", "fracture degree"),
        damage_degree=_var(("time",), 0.004 * velocity * ramp, "1", "damage degree"),
        wall_force=_var(("time",), 100.0 * velocity * np.exp(-(((t - 2e-6) / 1e-6) ** 2)), "N", "wall force"),
        initial_kinetic_energy=_var((), e0, "J", "initial kinetic energy"),
        impact_velocity=_var((), float(velocity), "m s-1", "impact velocity"),
        time_step=_var((), 1e-9, "s", "time step"),
        n_steps=_var((), np.int64(10000), "1", "number of steps"),
        n_tets=_var((), np.int64(n_tets), "1", "number of tets"),
        wall_time=_var((), 1.5, "s", "wall-clock time"),
        node_position=_var(("node", "xyz"), np.zeros((4 * n_tets, 3)), "m", "node position"),
        node_velocity=_var(("node", "xyz"), np.zeros((4 * n_tets, 3)), "m s-1", "node velocity"),
        tet_volume=_var(("tet",), np.full(n_tets, 1e-9), "m3", "tet volume"),
        tet_fragment=_var(("tet",), np.zeros(n_tets, np.int64), "1", "fragment label"),
    )
    coords = {"time": ("time", t, {"units": "s", "long_name": "time"})}
    ds = xr.Dataset(v, coords=coords, attrs=provenance_attrs(cfg, kind="run"))
    write_netcdf_atomic(ds, path)
    return path


def make_fragments(path, velocity, cfg=None, new=True, rule="any_spring_intact", sieve=None):
    """A fragments dataset with the variables and attributes `cdem fragments` writes.

    new=False: as written before the interior-interface damage factors (without
    the mass-weighted means, the counts and the laboratory D50). `sieve`: (sizes,
    masses), the four fragments' sieve sizes (m) and masses (kg) instead of 0.45 ...
    3.6 mm and the masses of the grading curve (the breakage index is read from them).
    """
    cfg = cfg or _cfg(velocity)
    d = np.array([0.5e-3, 1e-3, 2e-3, 4e-3])
    mass = np.array([0.1, 0.2, 0.3, 0.4]) * 1.6755e-3
    passing = np.cumsum(mass) / mass.sum()
    sieve_size, sieve_mass = (0.9 * d, mass) if sieve is None else (np.asarray(sieve[0]), np.asarray(sieve[1]))
    frag = ("fragment",)
    v = {
        "fragment_mass": _var(frag, sieve_mass, "kg", "fragment mass"),
        "fragment_volume": _var(("fragment",), mass / 3200, "m3", "fragment volume"),
        "fragment_equivalent_diameter": _var(("fragment",), d, "m", "equivalent diameter"),
        "fragment_sieve_size": _var(frag, sieve_size, "m", "sieve size"),
        "fragment_tensile_damage": _var(("fragment",), np.full(4, 0.3), "1", "F_AT_i"),
        "fragment_shear_damage": _var(("fragment",), np.full(4, 0.2), "1", "F_AC_i"),
        "grading_size": _var(("grading_point",), d, "m", "grading size"),
        "grading_passing": _var(("grading_point",), passing, "1", "mass passing"),
        "d50": _var((), 2e-3 * 100.0 / velocity, "m", "D50"),
        "d50_sieve": _var((), 1.8e-3 * 100.0 / velocity, "m", "D50 sieve"),
        "fragment_count": _var((), np.int64(4 + int(velocity)), "1", "number of fragments"),
        "largest_fragment_mass_fraction": _var((), 0.4, "1", "largest fragment"),
        "mean_tensile_damage": _var((), 0.003 * velocity, "1", "F_AT"),
        "mean_shear_damage": _var((), 0.002 * velocity, "1", "F_AC"),
        "total_mass": _var((), float(mass.sum()), "kg", "total mass"),
        "impact_velocity": _var((), float(velocity), "m s-1", "impact velocity"),
    }
    if new:
        v.update(
            d50_lab=_var((), 2.1e-3 * 100.0 / velocity, "m", "D50 sieve analysis"),
            fragments_without_interior_interface=_var(
                (), np.int64(int(velocity) // 25), "1", "without interior interface"
            ),
            fragments_with_interior_interface=_var((), np.int64(4), "1", "with interior interface"),
            mean_tensile_damage_mass_weighted=_var((), 0.0025 * velocity, "1", "F_AT mass-weighted"),
            mean_shear_damage_mass_weighted=_var((), 0.0015 * velocity, "1", "F_AC mass-weighted"),
        )
    attrs = provenance_attrs(cfg, kind="fragments")
    if new:
        attrs["fragment_rule"] = rule
    ds = xr.Dataset(v, attrs=attrs)
    write_netcdf_atomic(ds, path)
    return path


@pytest.fixture
def study(tmp_path):
    """Runs and fragments at 150, 25, 100 m/s (deliberately unsorted)."""
    velocities = [150, 25, 100]
    runs = [make_run(tmp_path / f"run_v{v}.nc", v) for v in velocities]
    frags = [make_fragments(tmp_path / f"frag_v{v}.nc", v) for v in velocities]
    return runs, frags


def test_summary_values(study):
    runs, frags = study
    ds = build_summary(runs, frags)
    assert list(ds.sizes) == ["impact_velocity", "breakage_n"]
    np.testing.assert_array_equal(ds["impact_velocity"].values, [25.0, 100.0, 150.0])
    v = ds["impact_velocity"].values
    np.testing.assert_allclose(ds["fracture_degree"].values, 0.003 * v)
    np.testing.assert_allclose(ds["damage_degree"].values, 0.004 * v)
    np.testing.assert_allclose(ds["d50"].values, 2e-3 * 100.0 / v)
    np.testing.assert_allclose(ds["d50_sieve"].values, 1.8e-3 * 100.0 / v)
    np.testing.assert_allclose(ds["d50_lab"].values, 2.1e-3 * 100.0 / v)
    # breakage index of the sieve sizes 0.45, 0.9, 1.8, 3.6 mm (10, 20, 30, 40 % of the
    # mass) against the 10 mm sphere: 5, 2.5, 1, 0.4, 0.2, 0.133 mm pass 100, 60, 30, 0, 0, 0 %
    np.testing.assert_array_equal(ds["breakage_n"].values, [2, 4, 10, 25, 50, 75])
    np.testing.assert_allclose(ds["breakage_index"].values, [[100, 60, 30, 0, 0, 0]] * 3, atol=1e-12)
    np.testing.assert_allclose(ds["t10"].values, 30.0)
    np.testing.assert_allclose(ds["specific_comminution_energy"].values, v**2 / 2 / 3600)
    assert float(ds["initial_size"]) == 0.01
    np.testing.assert_allclose(ds["mean_tensile_damage"].values, 0.003 * v)
    np.testing.assert_allclose(ds["mean_shear_damage"].values, 0.002 * v)
    np.testing.assert_array_equal(ds["fragment_count"].values, 4 + v.astype(int))
    np.testing.assert_allclose(ds["largest_fragment_mass_fraction"].values, 0.4)
    np.testing.assert_allclose(ds["friction_energy_fraction"].values, 0.3)
    np.testing.assert_allclose(ds["spring_fracture_energy_fraction"].values, 0.1)
    np.testing.assert_allclose(ds["kinetic_energy_fraction"].values, 0.4)
    np.testing.assert_allclose(ds["kinetic_energy_block_fraction"].values, 0.98 * 0.4)
    # residual: e0 * 1e-3 * sin(i), i = 0..20 -> max |sin| over those samples
    np.testing.assert_allclose(
        ds["max_abs_energy_residual_fraction"].values, 1e-3 * np.abs(np.sin(np.arange(21))).max(), rtol=1e-6
    )
    np.testing.assert_allclose(ds["wall_time"].values, 1.5)
    np.testing.assert_array_equal(ds["n_tets"].values, 8)
    np.testing.assert_array_equal(ds["n_steps"].values, 10000)
    np.testing.assert_allclose(ds["time_step"].values, 1e-9)
    np.testing.assert_allclose(ds["max_wall_force"].values, 100.0 * v, rtol=1e-3)
    for name in ENERGY_NAMES:
        assert f"{name}_fraction" in ds

    np.testing.assert_allclose(ds["mean_tensile_damage_mass_weighted"].values, 0.0025 * v)
    np.testing.assert_allclose(ds["mean_shear_damage_mass_weighted"].values, 0.0015 * v)
    np.testing.assert_array_equal(ds["fragments_without_interior_interface"].values, v // 25)
    np.testing.assert_array_equal(ds["fragments_with_interior_interface"].values, 4)
    assert ds.attrs["fragment_rule"] == "any_spring_intact"
    for name in ("mean_tensile_damage_mass_weighted", "fragments_without_interior_interface"):
        assert ds[name].attrs["units"] == "1" and ds[name].attrs["long_name"], name


def test_summary_of_fragments_without_the_new_scalars(tmp_path):
    """Fragments files written before the interior-interface factors: NaN, not an error."""
    runs = [make_run(tmp_path / "a.nc", 50), make_run(tmp_path / "b.nc", 100)]
    frags = [make_fragments(tmp_path / "fa.nc", 50, new=False), make_fragments(tmp_path / "fb.nc", 100)]
    ds = build_summary(runs, frags)
    assert math.isnan(ds["mean_tensile_damage_mass_weighted"].sel(impact_velocity=50.0).item())
    assert ds["mean_tensile_damage_mass_weighted"].sel(impact_velocity=100.0).item() == pytest.approx(0.25)
    assert math.isnan(ds["fragments_without_interior_interface"].sel(impact_velocity=50.0).item())


def test_summary_fragment_rule(tmp_path):
    cfg = _cfg(50, fragment_rule="two_of_three_broken")
    runs = [make_run(tmp_path / "a.nc", 50, cfg=cfg)]
    ds = build_summary(runs, [make_fragments(tmp_path / "fa.nc", 50, cfg=cfg, rule="two_of_three_broken")])
    assert ds.attrs["fragment_rule"] == "two_of_three_broken"
    assert json.loads(ds.attrs["config"])["numerics"]["fragment_rule"] == "two_of_three_broken"
    # the rule is post-processing: fragments made with another rule than the run's config
    # names are fine (cdem fragments --rule), but the fragments of one study share a rule
    other = make_fragments(tmp_path / "fo.nc", 50, cfg=cfg, rule="any_spring_intact")
    assert build_summary(runs, [other]).attrs["fragment_rule"] == "any_spring_intact"
    runs.append(make_run(tmp_path / "b.nc", 150, cfg=_cfg(150, fragment_rule="two_of_three_broken")))
    mixed = [
        make_fragments(tmp_path / "fa.nc", 50, cfg=cfg, rule="two_of_three_broken"),
        make_fragments(
            tmp_path / "fb.nc", 150, cfg=_cfg(150, fragment_rule="two_of_three_broken"), rule="any_spring_intact"
        ),
    ]
    with pytest.raises(SummaryInputError, match=r"fb\.nc.*fragment_rule"):
        build_summary(runs, mixed)


def test_summary_paper_reference(study):
    ds = build_summary(*study)
    d50 = ds["paper_d50"].sel(impact_velocity=100.0).item()
    assert d50 == pytest.approx(3.19e-3)
    assert math.isnan(ds["paper_d50"].sel(impact_velocity=25.0).item())
    assert ds["paper_fracture_degree"].sel(impact_velocity=150.0).item() == pytest.approx(0.4804)
    assert ds["paper_damage_degree"].sel(impact_velocity=25.0).item() == pytest.approx(0.0318)
    assert ds["paper_mean_tensile_damage"].sel(impact_velocity=150.0).item() == pytest.approx(0.59)
    assert ds["paper_mean_shear_damage"].sel(impact_velocity=25.0).item() == pytest.approx(0.01)
    assert ds["paper_behaviour"].sel(impact_velocity=150.0).item() == "pulverised"
    for name in PAPER_VALUES:
        assert ds[f"paper_{name}"].attrs["units"] == ds[name].attrs["units"]


def test_summary_units_and_attributes(study, tmp_path):
    out = write_summary(*study, tmp_path / "out" / "summary.nc")
    ds = open_cdem_dataset(out, "summary")
    assert ds["impact_velocity"].attrs["units"] == "m s-1"
    for name, var in ds.data_vars.items():
        assert var.attrs.get("long_name"), name
        if var.dtype.kind in "iuf":
            assert "units" in var.attrs, name
    assert ds["d50"].attrs["units"] == "m"
    assert ds["wall_time"].attrs["units"] == "s"
    assert ds["time_step"].attrs["units"] == "s"
    assert ds["fracture_degree"].attrs["units"] == "1"
    assert ds.attrs["cdem_kind"] == "summary"
    for key in ("cdem_version", "git_commit", "Conventions"):
        assert ds.attrs[key]
    cfg = json.loads(ds.attrs["config"])
    assert cfg["scene"]["velocities"] == [25.0, 100.0, 150.0]
    assert cfg["material"]["density"] == 3200.0
    assert not list(out.parent.glob(".*tmp*"))  # atomic write left no temporary file


def test_summary_rejects_different_configs(tmp_path):
    runs = [make_run(tmp_path / "a.nc", 50), make_run(tmp_path / "b.nc", 100, cfg=_cfg(100, local_damping=0.02))]
    frags = [make_fragments(tmp_path / "fa.nc", 50), make_fragments(tmp_path / "fb.nc", 100)]
    with pytest.raises(SummaryInputError, match=r"b\.nc.*numerics\.local_damping"):
        build_summary(runs, frags)


def test_summary_rejects_fragments_of_another_velocity(tmp_path):
    runs = [make_run(tmp_path / "a.nc", 50), make_run(tmp_path / "b.nc", 100)]
    frags = [make_fragments(tmp_path / "fa.nc", 50), make_fragments(tmp_path / "fb.nc", 150)]
    with pytest.raises(SummaryInputError, match=r"fb\.nc.*150.*b\.nc.*100"):
        build_summary(runs, frags)


def test_summary_rejects_fragments_of_another_config(tmp_path):
    runs = [make_run(tmp_path / "a.nc", 50)]
    frags = [make_fragments(tmp_path / "fa.nc", 50, cfg=_cfg(50, fracture=False))]
    with pytest.raises(SummaryInputError, match=r"fa\.nc.*numerics\.fracture"):
        build_summary(runs, frags)


def test_summary_rejects_bad_inputs(tmp_path):
    a, b = make_run(tmp_path / "a.nc", 50), make_run(tmp_path / "b.nc", 50)
    fa, fb = make_fragments(tmp_path / "fa.nc", 50), make_fragments(tmp_path / "fb.nc", 50)
    with pytest.raises(SummaryInputError, match="2 run files but 1 fragments"):
        build_summary([a, b], [fa])
    with pytest.raises(SummaryInputError, match=r"b\.nc.*50 m/s already given by a\.nc"):
        build_summary([a, b], [fa, fb])
    with pytest.raises(CdemInputError, match=r"fa\.nc.*'fragments'.*expected 'run'"):
        build_summary([fa], [a])
    with pytest.raises(SummaryInputError, match="no run files"):
        build_summary([], [])
    ds = xr.load_dataset(a).drop_vars("damping_energy")
    write_netcdf_atomic(ds, tmp_path / "c.nc")
    with pytest.raises(SummaryInputError, match=r"c\.nc.*damping_energy"):
        build_summary([tmp_path / "c.nc"], [fa])


def test_figures(study, tmp_path):
    from cdem.plot.figures import FIGURE_NAMES, make_figures

    runs, frags = study
    summary = write_summary(runs, frags, tmp_path / "summary.nc")
    outdir = tmp_path / "figs"
    written = make_figures(summary, runs, frags, outdir)
    expected = [outdir / f"{n}.{ext}" for n in FIGURE_NAMES for ext in ("png", "pdf")]
    assert written == expected
    assert len(FIGURE_NAMES) == 8 and FIGURE_NAMES[-1] == "t10_breakage_index"
    for path in expected:
        data = path.read_bytes()
        assert len(data) > 5000, path
        assert data.startswith(PNG_MAGIC if path.suffix == ".png" else b"%PDF"), path
    assert sorted(p.name for p in outdir.iterdir()) == sorted(p.name for p in expected)


def test_fig_grading_step_function(study, tmp_path):
    from cdem.plot.figures import fig_grading, grading_step_xy

    runs, frags = study
    summary = build_summary(runs, frags)
    # 150 m/s as written before the laboratory D50 (and with the old plotting positions)
    old = make_fragments(tmp_path / "old.nc", 150, new=False)
    datasets = [open_cdem_dataset(p, "fragments") for p in frags[1:]] + [open_cdem_dataset(old, "fragments")]
    fig = fig_grading(summary, datasets)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and "Mass passing" in ax.get_ylabel()
    # per velocity one step function: 0 % left of the smallest size, a riser at each size
    # as high as its mass share (10, 20, 30, 40 %), 100 % right of the largest size
    d = np.array([0.5, 1.0, 2.0, 4.0])
    passing = np.cumsum([10.0, 20.0, 30.0, 40.0])
    steps = [ln for ln in ax.get_lines() if ln.get_drawstyle() == "steps-post"]
    assert len(steps) == 3
    for ln in steps:
        np.testing.assert_allclose(ln.get_xdata(), np.r_[d[0] / math.sqrt(2), d, d[-1] * math.sqrt(2)])
        np.testing.assert_allclose(ln.get_ydata(), np.r_[0.0, passing, 100.0])
    # no plotting-position markers any more; the D50 circles sit on the 50 % line
    assert not [ln for ln in ax.get_lines() if ln.get_marker() == "."]
    circles = [ln for ln in ax.get_lines() if ln.get_marker() == "o" and len(ln.get_xdata()) == 1]
    assert len(circles) == 3 and all(ln.get_ydata()[0] == 50.0 for ln in circles)
    x, y = grading_step_xy([], [])
    assert x.size == 0 and y.size == 0


def test_figures_refuse_wrong_kind(study, tmp_path):
    from cdem.plot.figures import make_figures

    runs, frags = study
    with pytest.raises(CdemInputError, match="expected 'summary'"):
        make_figures(runs[0], runs, frags, tmp_path / "figs")


def test_velocity_colors_fixed_and_distinct():
    from cdem.plot.figures import velocity_color

    colors = [velocity_color(v) for v in (25, 50, 75, 100, 125, 150)]
    assert len(set(colors)) == 6
    assert velocity_color(100) == velocity_color(100.0)
    assert velocity_color(10) == velocity_color(25)  # outside the range: end colours
    assert velocity_color(300) == velocity_color(150)
