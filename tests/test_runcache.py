"""The run cache (cdem.runcache, CDEM_RUN_CACHE): a run is simulated once per key, and a
copy taken from the cache is the same run, variable by variable."""

import numpy as np
import pytest
import xarray as xr

from cdem import runcache
from cdem.cli import main
from cdem.config import load_config
from cdem.mesh import sphere_mesh

RUN = ["--velocity", "150", "--set", "scene.duration=3e-6", "--set", "scene.output_interval=1e-6", "--quiet"]


def test_the_key_is_what_the_run_depends_on():
    points, tets, _ = sphere_mesh(0.010, element_size=4e-3)
    cfg = load_config(None, ["scene.velocities=[50]"])
    key = runcache.run_key(cfg, points, tets, 50.0)
    # the post-processing rule and the study's velocity list leave the run as it is
    same = load_config(None, ["scene.velocities=[50, 100]", "numerics.fragment_rule=two_of_three_broken"])
    assert runcache.run_key(same, points, tets, 50.0) == key
    assert runcache.run_key(cfg, points, tets, 100.0) != key
    assert runcache.run_key(load_config(None, ["material.cohesion=30e6"]), points, tets, 50.0) != key
    moved = points.copy()
    moved[0, 0] += 1e-9
    assert runcache.run_key(cfg, moved, tets, 50.0) != key
    assert runcache.run_key(cfg, points, tets[::-1], 50.0) != key
    # the simulator's sources are in it, not the core modules (a default's change in the
    # schema leaves a run of the same resolved config the same run)
    names = {p.name for p in runcache.simulator_files()}
    assert {"kernels.py", "solver.py", "run.py", "variables.py"} <= names
    assert not names & {"cli.py", "config.py", "config.schema.json", "io.py"}


@pytest.fixture
def mesh(tmp_path):
    path = tmp_path / "mesh.nc"
    assert main(["mesh", "--set", "mesh.element_size=0.003", "-o", str(path)]) == 0
    return path


def test_without_the_variable_nothing_is_cached(mesh, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(runcache.RUN_CACHE_ENV, raising=False)
    assert runcache.cache_dir() is None
    assert main(["run", "--mesh", str(mesh), *RUN, "-o", str(tmp_path / "a.nc")]) == 0
    assert "CDEM_RUN_CACHE" not in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.nc", "mesh.nc"]


def test_a_cached_run_is_copied_not_simulated(mesh, tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    monkeypatch.setenv(runcache.RUN_CACHE_ENV, str(cache))
    first = tmp_path / "first.nc"
    rule = ["--set", "numerics.fragment_rule=any_spring_intact"]  # whatever the default rule
    assert main(["run", "--mesh", str(mesh), *RUN, *rule, "-o", str(first)]) == 0
    assert len(list(cache.glob("*.nc"))) == 1 and "a copy of" not in capsys.readouterr().err

    # the same run again (another fragment rule: post-processing only), with the solver
    # disabled: it must come from the cache
    import cdem.sim.run

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated although the run is in the cache")

    monkeypatch.setattr(cdem.sim.run, "run_impact", no_simulation)
    second = tmp_path / "second.nc"
    stale = tmp_path / ".second.nc.checkpoint.npz"  # left by a killed earlier try of this run
    stale.write_bytes(b"state")
    args = ["run", "--mesh", str(mesh), *RUN, "--set", "numerics.fragment_rule=two_of_three_broken"]
    assert main([*args, "-o", str(second)]) == 0
    assert "a copy of" in capsys.readouterr().err and not stale.exists()
    a, b = xr.load_dataset(first), xr.load_dataset(second)
    assert set(a.data_vars) == set(b.data_vars) and len(a.data_vars) > 20
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert b.attrs["source_mesh"] == str(mesh) and str(first.resolve()) in b.attrs["run_cache_origin"]
    assert "run_cache_origin" not in a.attrs  # the run first written is left as it was
    # the copy's config is this run's (its rule), its numbers the cached run's
    import json

    assert json.loads(b.attrs["config"])["numerics"]["fragment_rule"] == "two_of_three_broken"
    assert json.loads(a.attrs["config"])["numerics"]["fragment_rule"] == "any_spring_intact"

    # --no-cache (the numba warm-ups) simulates whatever the cache holds
    with pytest.raises(AssertionError, match="simulated although"):
        main(["run", "--mesh", str(mesh), *RUN, "--no-cache", "-o", str(tmp_path / "warm.nc")])

    # another velocity is another run: simulated (and so refused here)
    with pytest.raises(AssertionError, match="simulated although"):
        main(["run", "--mesh", str(mesh), *RUN[:1], "100", *RUN[2:], "-o", str(tmp_path / "third.nc")])
    assert not (tmp_path / "third.nc").exists() and len(list(cache.glob("*.nc"))) == 1


def test_a_bad_entry_is_ignored_and_a_failed_store_loses_no_run(mesh, tmp_path, monkeypatch, caplog):
    import logging

    from cdem.mesh import read_mesh

    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv(runcache.RUN_CACHE_ENV, str(cache))
    cfg = load_config(None, ["scene.duration=3e-6", "scene.output_interval=1e-6", "scene.velocities=[150]"])
    points, tets, _ = read_mesh(mesh)
    entry = cache / f"{runcache.run_key(cfg, points, tets, 150.0)}.nc"
    entry.write_bytes(b"half a file")  # e.g. left by a crash
    with caplog.at_level(logging.WARNING, logger="cdem.runcache"):
        ds, cached = runcache.simulate_cached(cfg, mesh, 150.0, tmp_path / "a.nc", progress=False)
    assert cached is None and "not a readable run" in caplog.text
    assert int(ds.n_steps) > 0 and runcache._entry_key(entry) == entry.stem  # simulated, then replaced

    blocked = tmp_path / "a_file"
    blocked.write_text("not a directory")
    monkeypatch.setenv(runcache.RUN_CACHE_ENV, str(blocked / "cache"))
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="cdem.runcache"):
        ds, cached = runcache.simulate_cached(cfg, mesh, 150.0, tmp_path / "b.nc", progress=False)
    assert cached is None and "could not keep" in caplog.text
    assert xr.load_dataset(tmp_path / "b.nc")["n_steps"] == ds["n_steps"]  # the run itself is written
