"""Readable summaries of the datasets cdem writes (``cdem inspect FILE``)."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from cdem.variables import ENERGIES


def _provenance(ds: xr.Dataset) -> list[str]:
    lines = [
        f"  cdem version : {ds.attrs.get('cdem_version', '?')}",
        f"  git commit   : {ds.attrs.get('git_commit', '?')}",
    ]
    if "config" in ds.attrs and ds.attrs.get("cdem_kind") != "mesh":  # a mesh depends on the mesh section only
        cfg = json.loads(ds.attrs["config"])
        n = cfg.get("numerics", {})
        lines.append("  numerics     : " + ", ".join(f"{k}={v}" for k, v in sorted(n.items())))
    return lines


def _run(ds: xr.Dataset) -> list[str]:
    e0 = float(ds.initial_kinetic_energy)
    lines = [
        f"  impact velocity {float(ds.impact_velocity):g} m/s, {int(ds.n_tets)} tets, "
        f"{int(ds.n_steps)} steps of {float(ds.time_step):.3e} s to t = {1e6 * float(ds.time[-1]):.2f} us, "
        f"solver {float(ds.wall_time):.1f} s",
        f"  final fracture degree {100 * float(ds.fracture_degree[-1]):.2f} %, damage degree "
        f"{100 * float(ds.damage_degree[-1]):.2f} %, peak wall force {1e-3 * float(ds.wall_force.max()):.2f} kN",
        f"  energies at the end, fraction of E0 = {e0:.4g} J:",
    ]
    for name in ENERGIES:
        lines.append(f"    {name:24s} {float(ds[name][-1]) / e0:8.4f}")
    lines.append(f"  max |energy residual| {100 * float(np.abs(ds.energy_residual).max()) / e0:.3f} % of E0")
    return lines


def _fragments(ds: xr.Dataset) -> list[str]:
    return [
        f"  {int(ds.fragment_count)} fragments, D50 = {1e3 * float(ds.d50):.3f} mm, largest fragment "
        f"{100 * float(ds.largest_fragment_mass_fraction):.1f} % of the mass",
        f"  mean tensile damage F_AT = {float(ds.mean_tensile_damage):.3f}, mean shear damage F_AC = "
        f"{float(ds.mean_shear_damage):.3f}",
    ]


def mesh_step_report(points, tets, cfg: dict | None = None, power: bool = True) -> dict:
    """Quality and smallest-altitude distributions of a mesh and the stable steps they imply.

    Quality is 3 r_in / r_circ (gmsh's gamma), altitude the smallest of each tet (m);
    each as (min, 1 % quantile, median).  The critical steps (s) are those of the model
    built on the mesh with the numerics of ``cfg`` (default: the package defaults), by
    the ``bound`` estimate and, with ``power``, by the Lanczos iteration of
    :mod:`cdem.stable_step` (``power_seconds``: its cost); ``steps_*`` are the steps to
    ``scene.duration`` at ``numerics.time_step_factor``.
    """
    import math

    from .config import DEFAULTS
    from .mesh import tet_altitudes, tet_quality
    from .sim.solver import Parameters, Simulation
    from .sim.topology import build_blocks

    cfg = cfg if cfg is not None else DEFAULTS
    q, alt = tet_quality(points, tets), tet_altitudes(points, tets)
    dist = lambda x: tuple(float(v) for v in (x.min(), np.quantile(x, 0.01), np.median(x)))  # noqa: E731
    out = {"n_tets": int(len(tets)), "quality": dist(q), "altitude": dist(alt)}
    params = Parameters.from_config(cfg)
    sim = Simulation(build_blocks(points, tets), params)
    duration, factor = float(cfg["scene"]["duration"]), params.time_step_factor
    out.update(time_step_factor=factor, dt_bound=sim.critical_time_step("bound"))
    out["steps_bound"] = int(math.ceil(duration / (factor * out["dt_bound"]) - 1e-9))
    if power:
        out["dt_power"] = sim.critical_time_step("power")
        out["power_seconds"] = float(sim.stable_step_info["seconds"])
        out["steps_power"] = int(math.ceil(duration / (factor * out["dt_power"]) - 1e-9))
    return out


def _mesh(ds: xr.Dataset) -> list[str]:
    a = ds.attrs
    fmt = lambda key, scale=1.0: f"{scale * float(a[key]):.3g}" if key in a else "?"  # noqa: E731
    lines = [
        f"  {ds.sizes['tet']} tets, {ds.sizes['node']} nodes, element size {fmt('element_size', 1e3)} mm, "
        f"mean edge {fmt('mean_edge_length', 1e3)} mm, min quality {fmt('min_quality')}, seed {a.get('seed', '?')}"
        + (f", gmsh optimiser {a['optimize']}" if "optimize" in a else "")
    ]
    import copy

    from .config import DEFAULTS, _deep_merge

    cfg = copy.deepcopy(DEFAULTS)
    if "config" in a:  # the mesh's own config (its numerics set the springs and so the step)
        _deep_merge(cfg, json.loads(a["config"]))
    points = np.column_stack([ds[f"node_{c}"].values for c in "xyz"]).astype(np.float64)
    tets = ds["tet_node_connectivity"].values.astype(np.int64) - int(
        ds["tet_node_connectivity"].attrs.get("start_index", 0)
    )
    r = mesh_step_report(points, tets, cfg)
    q, h = r["quality"], r["altitude"]
    lines += [
        f"  quality 3 r_in/r_circ: min {q[0]:.3f}, 1 % {q[1]:.3f}, median {q[2]:.3f}",
        f"  smallest altitude (mm): min {1e3 * h[0]:.4f}, 1 % {1e3 * h[1]:.4f}, median {1e3 * h[2]:.4f}",
        f"  critical step: bound {r['dt_bound']:.4g} s, power {r['dt_power']:.4g} s ({r['power_seconds']:.1f} s to "
        f"compute); at time_step_factor {r['time_step_factor']:g}: {r['steps_bound']} / {r['steps_power']} steps "
        f"to {1e6 * float(cfg['scene']['duration']):.2f} us",
    ]
    return lines


def _summary(ds: xr.Dataset) -> list[str]:
    lines = ["  v (m/s)   D50 (mm)   D_f (%)   D_d (%)   F_AT    F_AC   fragments"]
    for v in ds.impact_velocity.values:
        r = ds.sel(impact_velocity=v)
        lines.append(
            f"  {float(v):7g}  {1e3 * float(r.d50):9.3f}  {100 * float(r.fracture_degree):8.2f}  "
            f"{100 * float(r.damage_degree):8.2f}  {float(r.mean_tensile_damage):6.3f}  "
            f"{float(r.mean_shear_damage):6.3f}  {int(r.fragment_count):9d}"
        )
    return lines


def describe(ds: xr.Dataset, path="") -> str:
    kind = ds.attrs.get("cdem_kind", "?")
    dims = ", ".join(f"{k}={v}" for k, v in ds.sizes.items())
    lines = [f"{path}: cdem {kind} dataset", f"  dimensions   : {dims}"]
    lines += _provenance(ds)
    body = {"run": _run, "fragments": _fragments, "mesh": _mesh, "summary": _summary}.get(kind)
    if body is not None:
        try:
            lines += body(ds)
        except (KeyError, AttributeError) as exc:
            lines.append(f"  (incomplete {kind} dataset: missing {exc})")
    lines.append("  variables    : " + ", ".join(sorted(ds.data_vars)))
    return "\n".join(lines)


def checkpoint_progress(path, duration: float | None = None) -> dict:
    """How far the run that owns checkpoint ``path`` (``.<run>.checkpoint.npz``) has got,
    and nothing of its physics (so a pre-registered study's batch can be watched blind):
    the step, the simulated time, the solver wall time so far and when it was saved; with
    the run's simulated ``duration`` also the fraction done and the wall time left at the
    rate so far.  Reads only those entries of the file, not the solver state."""
    import os
    import time
    from pathlib import Path

    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        n_steps, times, wall = int(z["n_steps"]), np.asarray(z["times"], float), float(z["wall_time"])
    t = float(times[-1]) if times.size else 0.0
    name = path.name.removeprefix(".").removesuffix(".checkpoint.npz")
    out = {
        "run": str(path.with_name(name)),
        "n_steps": n_steps,
        "time": t,
        "wall_time": wall,
        "saved_ago": time.time() - os.path.getmtime(path),
    }
    if duration:
        out["fraction"] = t / duration
        out["wall_time_left"] = wall / t * (duration - t) if t > 0 else float("nan")
    return out


def progress_report(paths, duration: float | None = None) -> str:
    """A table of :func:`checkpoint_progress` over the checkpoints ``paths`` are or hold
    (a directory: every ``.*.checkpoint.npz`` under it)."""
    from pathlib import Path

    found = []
    for p in map(Path, paths):
        found += sorted(p.rglob(".*.checkpoint.npz")) if p.is_dir() else [p]
    if not found:
        return f"no run in progress (no checkpoint under {', '.join(map(str, paths))})"
    lines = ["run | step | t (us) | done | solver wall (min) | left at this rate (min) | saved (min ago)"]
    for p in found:
        try:
            r = checkpoint_progress(p, duration)
        except Exception as exc:  # truncated or foreign file (as Checkpoint.load)
            lines.append(f"{p} | unreadable checkpoint ({type(exc).__name__}: {exc})")
            continue
        done = f"{100 * r['fraction']:.0f} %" if "fraction" in r else "—"
        left = f"{r['wall_time_left'] / 60:.0f}" if "wall_time_left" in r else "—"
        lines.append(
            f"{r['run']} | {r['n_steps']} | {1e6 * r['time']:.1f} | {done} | {r['wall_time'] / 60:.1f} | {left} | "
            f"{r['saved_ago'] / 60:.0f}"
        )
    return "\n".join(lines)
