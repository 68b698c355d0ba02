"""A cache of finished runs shared between studies (opt-in: ``CDEM_RUN_CACHE=DIR``).

Runs are deterministic for a config, whatever the thread count, so two studies that
need the same run (the paper configuration's 75 m/s impact and the identification
study's held-out run of the same model on the same mesh, say) need to compute it once.
With the environment variable ``CDEM_RUN_CACHE`` naming a directory, ``cdem run``
looks there first for a run with the same key and copies it to its output instead of
simulating, and puts a copy of every run it simulates there.

The key is what a run's numbers depend on, the inputs of its checkpoint: the resolved
config (without the post-processing keys and the velocity list, which do not change the
run), the impact velocity, the mesh's node coordinates and tets, and the simulator's
sources (:func:`simulator_files`: ``src/cdem/sim/`` and the variables' names and units).
Unlike the rerun triggers it leaves out the core modules (the CLI, the config schema and
its defaults...): the config in the key is already resolved, so a change of a default
leaves a cached run with the same config valid.  The cache is meant for one machine: a
run on another CPU may differ in the last bits.  A copy taken from the cache says so in
its ``run_cache_origin`` attribute.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from pathlib import Path

import numpy as np

from cdem.config import POST_PROCESSING_KEYS, config_json
from cdem.io import atomic_output

log = logging.getLogger(__name__)

RUN_CACHE_ENV = "CDEM_RUN_CACHE"


def simulator_files() -> list[Path]:
    """The sources a run's numbers and variables come from: ``cdem/sim/**.py`` and
    ``cdem/variables.py``."""
    root = Path(__file__).resolve().parent
    sim = [p for p in (root / "sim").rglob("*.py") if "__pycache__" not in p.parts]
    return sorted([*sim, root / "variables.py"])


def _simulator_version() -> str:
    root = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in simulator_files():
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def run_key(cfg: dict, points: np.ndarray, tets: np.ndarray, velocity: float) -> str:
    """sha1 of what the run's numbers depend on (module docstring)."""
    cfg = json.loads(config_json(cfg))
    for section, key in POST_PROCESSING_KEYS:
        cfg.get(section, {}).pop(key, None)
    cfg.get("scene", {}).pop("velocities", None)
    digest = hashlib.sha1()
    for part in (json.dumps(cfg, sort_keys=True), repr(float(velocity)), _simulator_version()):
        digest.update(part.encode() + b"\0")
    digest.update(np.ascontiguousarray(points, np.float64).tobytes())
    digest.update(np.ascontiguousarray(tets, np.int64).tobytes())
    return digest.hexdigest()


def cache_dir() -> Path | None:
    """The run cache's directory (``CDEM_RUN_CACHE``), or None when it is not set."""
    value = os.environ.get(RUN_CACHE_ENV, "").strip()
    return Path(value).expanduser() if value else None


def _copy_with_attrs(src, dst, **attrs) -> None:
    """Copy the netCDF file ``src`` to ``dst`` (atomically) with global ``attrs`` set."""
    import netCDF4

    with atomic_output(dst) as tmp:
        shutil.copyfile(src, tmp)
        with netCDF4.Dataset(tmp, "a") as nc:
            for name, value in attrs.items():
                nc.setncattr(name, value)


def take(key: str, out_path, mesh_path) -> Path | None:
    """Copy the cached run ``key`` to ``out_path`` (atomically; its ``source_mesh`` set to
    ``mesh_path``, the same mesh as the key says) and return its cache file, or return
    None when the cache is off or has no such run."""
    folder = cache_dir()
    if folder is None:
        return None
    cached = folder / f"{key}.nc"
    if not cached.is_file():
        return None
    _copy_with_attrs(cached, out_path, source_mesh=str(mesh_path))
    log.info(f"run taken from the run cache: {cached}")
    return cached


def put(key: str, run_path) -> Path | None:
    """Keep a copy of the finished run ``run_path`` in the cache as ``key`` (atomically; its
    ``run_cache_origin`` names the cache file and where the run was first written), or
    return None when the cache is off."""
    folder = cache_dir()
    if folder is None:
        return None
    cached = folder / f"{key}.nc"
    origin = f"{cached} (key {key}); first written as {Path(run_path).resolve()}"
    _copy_with_attrs(run_path, cached, run_cache_origin=origin)
    return cached


def simulate_cached(cfg: dict, mesh_path, velocity: float, out_path, progress=True):
    """:func:`cdem.sim.run.simulate_file` through the run cache: the cached run if there is
    one (a copy, nothing simulated), else the simulation, kept in the cache.  Returns
    (dataset, cache file taken from or None)."""
    import xarray as xr

    from cdem.mesh import read_mesh
    from cdem.sim.run import checkpoint_for, simulate_file, warn_under_resolved

    if cache_dir() is None:
        return simulate_file(cfg, mesh_path, velocity, out_path, progress=progress), None
    points, tets, _ = read_mesh(mesh_path)
    key = run_key(cfg, points, tets, velocity)
    cached = take(key, out_path, mesh_path)
    if cached is not None:
        checkpoint = checkpoint_for(cfg, points, tets, velocity, out_path)
        if checkpoint is not None:  # a killed earlier try's state: the run is complete now
            checkpoint.remove()
        ds = xr.load_dataset(out_path, engine="netcdf4")
        warn_under_resolved(ds)
        return ds, cached
    ds = simulate_file(cfg, mesh_path, velocity, out_path, progress=progress)
    put(key, out_path)
    return ds, None
