"""Datasets a user can slice: the labelled ``xyz`` coordinate, the CF global attributes
``source``/``references``/``history``, and the ``ds.cdem`` accessor (cdem.accessor)."""

import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import cdem
from cdem.accessor import AccessorError
from cdem.config import load_config
from cdem.io import provenance_attrs
from cdem.mesh import sphere_mesh
from cdem.paper import PAPER_CITATION, PAPER_VALUES
from cdem.post.fragments import fragments_from_run
from cdem.post.summary import build_summary
from cdem.sim.run import run_impact
from cdem.variables import ENERGY_TERMS

VELOCITY = 150.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One coarse 1 µs impact at 150 m/s written as cdem writes it: run, fragments, summary."""
    out = tmp_path_factory.mktemp("accessor")
    points, tets, _ = sphere_mesh(0.01, element_size=3e-3)
    cfg = load_config(None, ["scene.duration=1.0e-6", "scene.output_interval=0.25e-6"])
    run = run_impact(cfg, points, tets, VELOCITY)
    run.to_netcdf(out / "run.nc")
    fragments_from_run(xr.load_dataset(out / "run.nc")).to_netcdf(out / "fragments.nc")
    build_summary([out / "run.nc"], [out / "fragments.nc"]).to_netcdf(out / "summary.nc")
    return {kind: xr.load_dataset(out / f"{kind}.nc") for kind in ("run", "fragments", "summary")}


def test_vectors_are_sliced_by_their_labelled_component(files):
    run, fragments = files["run"], files["fragments"]
    assert list(run["xyz"].values) == ["x", "y", "z"]  # survives the netCDF round trip
    assert run["xyz"].attrs["long_name"] and run["xyz"].attrs["units"] == "1"
    for name in ("node_position", "node_velocity", "mesh_node_position"):
        np.testing.assert_array_equal(run[name].sel(xyz="z").values, run[name].values[:, 2])
    assert float(run["node_velocity"].sel(xyz="z").mean()) < 0  # falling onto the plane z = 0
    np.testing.assert_array_equal(fragments["fragment_velocity"].sel(xyz="x"), fragments["fragment_velocity"][:, 0])


def test_every_file_carries_the_cf_global_attributes(files):
    for kind, ds in files.items():
        assert ds.attrs["Conventions"].startswith("CF-"), kind
        assert f"cdem {cdem.__version__}" in ds.attrs["source"], kind
        assert ds.attrs["references"].startswith(PAPER_CITATION) and "docs/MODEL.md" in ds.attrs["references"], kind
        # written through the Python API here; by the command line it names the command
        assert ds.attrs["history"] == f"cdem {cdem.__version__} wrote this {kind} file (the Python API)", kind
    # no time stamp, no paths: the same inputs give the same file, byte for byte
    assert provenance_attrs({"a": 1}, kind="run") == provenance_attrs({"a": 1}, kind="run")


def test_the_command_line_names_itself_in_history(tmp_path):
    mesh = tmp_path / "mesh.nc"
    subprocess.run(["cdem", "mesh", "--set", "mesh.element_size=4e-3", "-o", str(mesh)], check=True)
    history = xr.load_dataset(mesh).attrs["history"]
    assert history == f"cdem {cdem.__version__} wrote this mesh file (cdem mesh)", history


def test_the_accessor_reads_the_files_own_config_and_kind(files):
    for kind, ds in files.items():
        assert ds.cdem.kind == kind and ds.cdem.version == cdem.__version__
        assert ds.cdem.config == json.loads(ds.attrs["config"])
    assert files["run"].cdem.config["scene"]["duration"] == 1.0e-6
    with pytest.raises(AccessorError, match="no 'config' attribute"):
        _ = xr.Dataset().cdem.config


def test_energy_fractions_close_the_balance(files):
    """E0 = Σ terms + residual (MODEL.md §4): the balance terms' fractions and the
    residual's sum to 1 at every output time, to round-off; the block kinetic energy (eq. 7)
    is reported beside them, not in the sum."""
    run = files["run"]
    fractions = run.cdem.energy_fractions()
    total = sum(fractions[e.name] for e in ENERGY_TERMS) + fractions["energy_residual"]
    np.testing.assert_allclose(total.values, 1.0, rtol=0, atol=1e-12)
    assert "kinetic_energy_block" in fractions and fractions["kinetic_energy"].dims == ("time",)
    assert float(fractions["kinetic_energy"][0]) == pytest.approx(1.0, rel=1e-12)  # all kinetic at t = 0
    assert all(v.attrs["units"] == "1" and v.attrs["long_name"].endswith("/ E0") for v in fractions.values())
    final = files["summary"].cdem.energy_fractions()
    for e in ENERGY_TERMS:
        assert float(final[e.name].sel(impact_velocity=VELOCITY)) == pytest.approx(float(fractions[e.name][-1]))
    with pytest.raises(AccessorError, match="'fragments'"):
        files["fragments"].cdem.energy_fractions()
    with pytest.raises(AccessorError, match="initial_kinetic_energy"):
        run.drop_vars("initial_kinetic_energy").cdem.energy_fractions()
    assert "not one of them" in fractions["kinetic_energy_block"].attrs["comment"]


def test_against_paper_puts_each_number_beside_the_papers(files):
    table = files["summary"].cdem.against_paper()
    assert list(table.index) == [VELOCITY]
    for name, values in PAPER_VALUES.items():
        row = table.loc[VELOCITY]
        assert row[f"paper_{name}"] == values[VELOCITY]  # the paper gives all five at 150 m/s
        assert row[name] == float(files["summary"][name].sel(impact_velocity=VELOCITY))
        assert row[f"{name}_relative_difference"] == pytest.approx(row[name] / values[VELOCITY] - 1.0)
    assert table.loc[VELOCITY, "paper_behaviour"] == "pulverised"
    # the paper's numbers come from cdem.paper: a summary rebuilt from records, without the
    # paper_* variables, answers the same; a velocity the paper gives no number at, NaN
    bare = files["summary"].drop_vars([n for n in files["summary"].data_vars if n.startswith("paper_")])
    assert bare.cdem.against_paper().equals(table)
    other = files["summary"].assign_coords(impact_velocity=[75.0]).cdem.against_paper()
    assert np.isnan(other.loc[75.0, "paper_d50"]) and np.isnan(other.loc[75.0, "d50_relative_difference"])
    assert other.loc[75.0, "paper_behaviour"] == "cracking, incomplete"
    with pytest.raises(AccessorError, match="'summary'"):
        files["run"].cdem.against_paper()


def test_import_cdem_accessor_registers_the_accessor_and_import_cdem_stays_light():
    code = "import xarray as xr, cdem.accessor; print(xr.Dataset(attrs={'cdem_kind': 'run'}).cdem.kind)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "run"
    code = "import sys, cdem, cdem.cli; print(sorted({'xarray', 'pandas', 'jsonschema'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"  # the command line starts without them
