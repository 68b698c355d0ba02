"""A cache of finished runs shared between studies (opt-in: ``CDEM_RUN_CACHE=DIR``).

Runs are deterministic for a config, whatever the thread count, so two studies that
need the same run (the paper configuration's 75 m/s impact and the identification
study's held-out run of the same model on the same mesh, say) need to compute it once.
With the environment variable ``CDEM_RUN_CACHE`` naming a directory, ``cdem run``
looks there first for a run with the same key and copies it to its output instead of
simulating, and puts a copy of every run it simulates there.

The key is what a run's numbers depend on: the resolved config (without the
post-processing keys and the velocity list, which do not change the run), the impact
velocity, the mesh's node coordinates and tets, the simulator's sources
(:func:`simulator_files`: ``src/cdem/sim/`` and the variables' names and units) and the
versions of numpy and numba.  Unlike the rerun triggers it leaves out the core modules
(the CLI, the config schema and its defaults...): the config in the key is already
resolved, so a change of a default leaves a cached run with the same config valid.

A copy is the cached run's numbers with this run's ``config`` and ``source_mesh``
attributes, and ``run_cache_origin`` naming the cache file and where the run was first
written; its provenance (``git_commit``, ``cdem_source_sha1``) and its ``wall_time`` are
those of the run that computed it.  The cache is meant for one machine's local disk: a
run on another CPU may differ in the last bits, and the cache is not safe on a disk
shared by several hosts.  Storing is best effort (a failure is a warning, never a lost
run); an entry that cannot be read, or is not the key's, is ignored and replaced.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import socket
from pathlib import Path

import numpy as np

from cdem.config import config_json

log = logging.getLogger(__name__)

RUN_CACHE_ENV = "CDEM_RUN_CACHE"


def simulator_files() -> list[Path]:
    """The sources a run's numbers and variables come from: ``cdem/sim/**.py`` and
    ``cdem/variables.py``."""
    root = Path(__file__).resolve().parent
    sim = [p for p in (root / "sim").rglob("*.py") if "__pycache__" not in p.parts]
    return sorted([*sim, root / "variables.py"])


def _simulator_version() -> str:
    import numba

    root = Path(__file__).resolve().parent
    digest = hashlib.sha1(f"numpy {np.__version__}, numba {numba.__version__}\0".encode())
    for path in simulator_files():
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def run_key(cfg: dict, points: np.ndarray, tets: np.ndarray, velocity: float) -> str:
    """sha1 of what the run's numbers depend on (module docstring)."""
    from cdem.post.summary import run_config

    cfg = run_config(json.loads(config_json(cfg)))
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
    """Copy the netCDF file ``src`` to ``dst`` with global ``attrs`` set, through a
    temporary file named by host and process, renamed onto ``dst`` when complete."""
    import netCDF4

    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp-{socket.gethostname()}-{os.getpid()}")
    try:
        shutil.copyfile(src, tmp)
        with netCDF4.Dataset(tmp, "a") as nc:
            for name, value in attrs.items():
                nc.setncattr(name, value)
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)


def _entry_key(path) -> str | None:
    """The key a cache file says it holds, or None when it is not a readable run."""
    import netCDF4

    try:
        with netCDF4.Dataset(path, "r") as nc:
            if getattr(nc, "cdem_kind", None) != "run":
                return None
            return str(getattr(nc, "run_cache_key", "")) or None
    except OSError:
        return None


def take(key: str, cfg: dict, out_path, mesh_path) -> Path | None:
    """Copy the cached run ``key`` to ``out_path`` with this run's ``config`` and
    ``source_mesh`` (the same mesh, as the key says) and return its cache file; None when
    the cache is off or holds no readable run of that key (a bad entry is ignored)."""
    folder = cache_dir()
    if folder is None:
        return None
    cached = folder / f"{key}.nc"
    if not cached.is_file():
        return None
    if _entry_key(cached) != key:
        log.warning(f"run cache: {cached} is not a readable run of its key: ignored, the run is simulated")
        return None
    _copy_with_attrs(cached, out_path, config=config_json(cfg), source_mesh=str(mesh_path))
    log.info(f"run taken from the run cache: {cached}")
    return cached


def put(key: str, run_path) -> Path | None:
    """Keep a copy of the finished run ``run_path`` in the cache as ``key`` (``run_cache_key``
    and ``run_cache_origin`` set); None when the cache is off or the copy failed (a
    warning: the run itself is written and kept)."""
    folder = cache_dir()
    if folder is None:
        return None
    cached = folder / f"{key}.nc"
    origin = f"{cached}; first written as {Path(run_path).resolve()}"
    try:
        _copy_with_attrs(run_path, cached, run_cache_key=key, run_cache_origin=origin)
    except OSError as exc:
        log.warning(f"run cache: could not keep {run_path} as {cached} ({exc}); the run itself is written")
        return None
    return cached


def simulate_cached(cfg: dict, mesh_path, velocity: float, out_path, progress=True, use_cache=True):
    """:func:`cdem.sim.run.simulate_file` through the run cache: the cached run if there is
    one (a copy, nothing simulated), else the simulation, kept in the cache.  Returns
    (dataset, cache file taken from or None).  ``use_cache=False`` simulates and keeps
    nothing (a numba warm-up run, whose point is compiling)."""
    import xarray as xr

    from cdem.mesh import read_mesh
    from cdem.sim.run import checkpoint_for, simulate_file, warn_under_resolved

    if cache_dir() is None or not use_cache:
        return simulate_file(cfg, mesh_path, velocity, out_path, progress=progress), None
    points, tets, _ = read_mesh(mesh_path)
    key = run_key(cfg, points, tets, velocity)
    cached = take(key, cfg, out_path, mesh_path)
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
