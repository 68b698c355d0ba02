"""Python API: each stage of the study as a function over files and Datasets.

The CLI (:mod:`cdem.cli`) and the workflow rules are thin calls of these functions;
each stage lives in its own subpackage (see ``docs/architecture.md``):

* meshing: :mod:`cdem.mesh`;
* one impact run: :mod:`cdem.sim` (:func:`run_impact`, :func:`simulate_file`);
* fragments and statistics: :mod:`cdem.post` (:func:`fragments_file`);
* figures: :mod:`cdem.plot`.
"""

from __future__ import annotations

import json

import xarray as xr

from .io import open_cdem_dataset, write_netcdf_atomic
from .mesh import mesh_from_config, write_mesh
from .post.fragments import fragments_from_run
from .sim.run import checkpoint_for, run_dataset, run_impact, simulate_file  # noqa: F401 (the API)


def make_mesh(cfg: dict, out_path) -> xr.Dataset:
    """Mesh the sphere of ``cfg`` and write it (UGRID netCDF) to ``out_path``."""
    points, tets, info = mesh_from_config(cfg)
    write_mesh(out_path, points, tets, info, cfg)
    return xr.load_dataset(out_path)


def fragments_file(run_path, out_path, rule=None) -> xr.Dataset:
    """Fragment table of a run file, written atomically (``rule``: the fragment rule,
    default the run's ``numerics.fragment_rule``)."""
    run = open_cdem_dataset(run_path, "run")
    ds = fragments_from_run(run, rule=rule)
    ds.attrs["source_run"] = str(run_path)
    write_netcdf_atomic(ds, out_path)
    return ds


def crosscheck_file(run_path, out_path=None, velocity_tolerances=None, gap_tolerance=None):
    """The fragments of a run under both connectivity rules and the kinematic definition
    (:func:`cdem.post.kinematic.crosscheck`), written atomically to ``out_path`` if given."""
    from .post import kinematic

    run = open_cdem_dataset(run_path, "run")
    options = {}
    if velocity_tolerances:
        options["velocity_tolerances"] = tuple(velocity_tolerances)
    if gap_tolerance is not None:
        options["gap_tolerance"] = gap_tolerance
    ds = kinematic.crosscheck(run, **options)
    ds.attrs["source_run"] = str(run_path)
    if out_path is not None:
        write_netcdf_atomic(ds, out_path)
    return ds


def run_config(ds: xr.Dataset) -> dict:
    """The resolved config stored in a dataset's attributes."""
    return json.loads(ds.attrs["config"])
