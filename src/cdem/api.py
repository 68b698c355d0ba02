"""Python API: mesh, one impact run, fragments — each a function over files/Datasets.

Workflow rules and the CLI are thin calls of these functions.
"""
from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from .fragments import fragments_from_run, label_fragments
from .config import config_json
from .io import code_version, open_cdem_dataset, provenance_attrs, write_netcdf_atomic
from .mesh import mesh_from_config, read_mesh, write_mesh
from .solver import ENERGIES, Checkpoint, Parameters, impact_simulation, print_progress

_ENERGY_LONG_NAMES = {
    "kinetic_energy": "kinetic energy of the nodes (W_EV)",
    "kinetic_energy_block": "kinetic energy of the block centroids (paper eq. 7)",
    "element_strain_energy": "elastic strain energy of the blocks (W_EE, eq. 6)",
    "spring_strain_energy": "elastic energy of the interface springs (W_PE, eqs. 8-9)",
    "spring_fracture_energy": "cumulative fracture work of the springs (W_PC, eqs. 10-11)",
    "friction_energy": "cumulative Coulomb slip work on interfaces (W_R, eqs. 12-14)",
    "damping_energy": "cumulative work of local damping (W_D, eq. 15)",
    "wall_strain_energy": "elastic energy of the rigid-plane penalty contact",
    "wall_friction_energy": "cumulative friction work on the rigid plane",
}


def make_mesh(cfg: dict, out_path) -> xr.Dataset:
    """Mesh the sphere of ``cfg`` and write it (UGRID netCDF) to ``out_path``."""
    points, tets, info = mesh_from_config(cfg)
    write_mesh(out_path, points, tets, info, cfg)
    return xr.load_dataset(out_path)


def run_impact(cfg: dict, points: np.ndarray, tets: np.ndarray, velocity: float, progress=None,
               checkpoint=None) -> xr.Dataset:
    """Simulate one impact at ``velocity`` (m/s) and return the run Dataset.

    ``checkpoint``: a :class:`cdem.solver.Checkpoint` to save to / resume from.
    """
    if not (velocity > 0 and math.isfinite(velocity)):
        raise ValueError(f"impact velocity {velocity!r}: must be a finite number > 0 (m/s)")
    params = Parameters.from_config(cfg)
    sim = impact_simulation(points, tets, params, velocity)
    scene = cfg["scene"]
    hist = sim.run(scene["duration"], scene["output_interval"], progress=progress, checkpoint=checkpoint,
                   snapshot_times=scene.get("snapshot_times", ()))
    return run_dataset(sim, hist, cfg, velocity)


def checkpoint_for(cfg: dict, points: np.ndarray, tets: np.ndarray, velocity: float, out_path) -> Checkpoint | None:
    """The checkpoint of a run written to ``out_path``: ``.<name>.checkpoint.npz`` beside it,
    keyed by the config, the mesh, the velocity and the code version."""
    interval = cfg["numerics"].get("checkpoint_interval")
    if not interval:
        return None
    out_path = Path(out_path)
    digest = hashlib.sha1()
    for part in (config_json(cfg), repr(float(velocity)), code_version()):
        digest.update(part.encode() + b"\0")
    digest.update(np.ascontiguousarray(points, np.float64).tobytes())
    digest.update(np.ascontiguousarray(tets, np.int64).tobytes())
    return Checkpoint(out_path.with_name(f".{out_path.name}.checkpoint.npz"), interval, digest.hexdigest())


def run_dataset(sim, hist: dict, cfg: dict, velocity: float) -> xr.Dataset:
    """Pack the time histories and final state of a Simulation into a Dataset."""
    b = sim.blocks
    time = ("time", hist["time"])
    v = {}
    for name in ENERGIES + ("kinetic_energy_block",):
        v[name] = (("time",), hist[name], {"units": "J", "long_name": _ENERGY_LONG_NAMES[name]})
    v["energy_residual"] = (("time",), hist["energy_residual"], {
        "units": "J", "long_name": "energy residual: initial kinetic energy minus the sum of all energies"})
    v["fracture_degree"] = (("time",), hist["fracture_degree"], {
        "units": "1", "long_name": "fracture degree D_f: broken spring area over total spring area (eq. 16)"})
    v["damage_degree"] = (("time",), hist["damage_degree"], {
        "units": "1", "long_name": "damage degree D_d: area-weighted joint damage max(F_dt, F_dc) (eq. 17)"})
    v["wall_force"] = (("time",), hist["wall_force"], {"units": "N", "long_name": "normal force on the rigid plane"})
    scalars = {
        "initial_kinetic_energy": (sim.initial_kinetic_energy, "J", "initial kinetic energy E0"),
        "impact_velocity": (float(velocity), "m s-1", "impact velocity"),
        "time_step": (sim.dt, "s", "time step"),
        "critical_time_step": (sim.dt_critical, "s", "estimated critical time step of the explicit scheme"),
        "n_steps": (np.int64(sim.n_steps), "1", "number of time steps"),
        "n_tets": (np.int64(b.n_tets), "1", "number of blocks (tetrahedra)"),
        "wall_time": (sim.wall_time, "s", "wall-clock time of the solver loop"),
    }
    scalars.update(cohesive_zone(sim))
    for name, (val, units, long_name) in scalars.items():
        v[name] = ((), val, {"units": units, "long_name": long_name})
    # final state
    f_dt, f_dc = sim.damage_factors()
    broken = sim.broken.astype(np.int8)
    labels = label_fragments(b.n_tets, b.face_tets, broken, b.volume)
    v.update(
        node_position=(("node", "xyz"), sim.x.T.copy(), {"units": "m", "long_name": "final position of the split nodes (node k*n_tets+e is corner k of tet e)"}),
        node_velocity=(("node", "xyz"), sim.v.T.copy(), {"units": "m s-1", "long_name": "final velocity of the split nodes"}),
        tet_volume=(("tet",), b.volume, {"units": "m3", "long_name": "reference volume of each block"}),
        tet_node_connectivity=(("tet", "corner"), b.tets, {"units": "1", "long_name": "mesh nodes of each block", "start_index": 0}),
        tet_fragment=(("tet",), labels, {"units": "1", "long_name": "fragment id of each block (0 = largest)"}),
        face_tets=(("face", "side"), b.face_tets, {"units": "1", "long_name": "blocks A and B of each interior face"}),
        spring_area=(("spring",), b.spring_area, {"units": "m2", "long_name": "tributary area A_c of each spring (spring 3f+i on face f)"}),
        spring_tensile_damage=(("spring",), f_dt, {"units": "1", "long_name": "tensile damage factor F_dt (eq. 20)"}),
        spring_shear_damage=(("spring",), f_dc, {"units": "1", "long_name": "shear damage factor F_dc (eq. 21)"}),
        spring_broken=(("spring",), broken, {"units": "1", "long_name": "spring broken flag (1 = broken)"}),
        spring_normal_force=(("spring",), sim.fn, {"units": "N", "long_name": "final normal spring force (compression positive)"}),
    )
    v.update(snapshot_variables(sim))
    ds = xr.Dataset(v, coords={"time": time})
    ds["time"].attrs.update(units="s", long_name="simulated time", standard_name="time")
    ds.attrs.update(provenance_attrs(cfg, kind="run"))
    ds.attrs["title"] = f"CDEM impact of a brittle sphere at {velocity:g} m/s"
    if sim.added_mass_fraction:  # numerics.mass_scaling_dt
        ds.attrs["added_mass_fraction"] = float(sim.added_mass_fraction)
    info = getattr(sim, "stable_step_info", None)  # numerics.time_step_method = power
    if info is not None:
        ds.attrs.update(omega_max=float(info["omega_max"]), omega_max_products=int(info["products"]),
                        omega_max_seconds=float(info["seconds"]))
    return ds


def snapshot_variables(sim) -> dict:
    """The full-state snapshots taken at ``scene.snapshot_times`` (dimension ``snapshot``)."""
    snaps = getattr(sim, "snapshots", [])
    if not snaps:
        return {}
    b = sim.blocks
    damage = [sim.damage_factors(s) for s in snaps]
    stack = lambda values: np.stack(values)  # noqa: E731
    return {
        "snapshot_time": (("snapshot",), np.array([float(s["time"]) for s in snaps]), {
            "units": "s", "long_name": "simulated time of each full-state snapshot"}),
        "snapshot_node_position": (("snapshot", "node", "xyz"), stack([s["x"].T for s in snaps]), {
            "units": "m", "long_name": "position of the split nodes at each snapshot"}),
        "snapshot_node_velocity": (("snapshot", "node", "xyz"), stack([s["v"].T for s in snaps]), {
            "units": "m s-1", "long_name": "velocity of the split nodes at each snapshot"}),
        "snapshot_spring_broken": (("snapshot", "spring"), stack([s["broken"].astype(np.int8) for s in snaps]), {
            "units": "1", "long_name": "spring broken flag at each snapshot"}),
        "snapshot_spring_tensile_damage": (("snapshot", "spring"), stack([d[0] for d in damage]), {
            "units": "1", "long_name": "tensile damage factor F_dt at each snapshot (eq. 20)"}),
        "snapshot_spring_shear_damage": (("snapshot", "spring"), stack([d[1] for d in damage]), {
            "units": "1", "long_name": "shear damage factor F_dc at each snapshot (eq. 21)"}),
        "snapshot_tet_fragment": (("snapshot", "tet"), stack([
            label_fragments(b.n_tets, b.face_tets, s["broken"].astype(np.int8), b.volume) for s in snaps]), {
            "units": "1", "long_name": "fragment id of each block at each snapshot (0 = largest)"}),
    }


def cohesive_zone(sim) -> dict:
    """Cohesive-zone (Hillerborg) length E·Gft/σ² of the run against its element length.

    σ is the rate-enhanced peak strength of each spring that reached it (eq. 5), so at
    high impact velocity the zone shrinks as (1 + ε̇)^(-2 e2).  A zone shorter than the
    elements means the fractures are under-resolved.  Returns the dataset scalars.
    """
    p, b = sim.params, sim.blocks
    peaks = sim.peak_t[sim.u_pn > 0]
    gf = p.tensile_fracture_energy * (peaks / p.tensile_strength if p.rate_scaled_fracture_energy else 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        zones = p.youngs_modulus * gf / peaks**2
    zone = float(np.median(zones)) if zones.size else float("nan")
    static = p.youngs_modulus * p.tensile_fracture_energy / p.tensile_strength**2 if p.tensile_strength > 0 else math.inf
    element = float(np.median(b.spring_length))
    return {
        "cohesive_zone_length": (zone, "m", "median cohesive-zone length E Gft / sigma_peak^2 over the springs that reached their rate-enhanced tensile peak"),
        "cohesive_zone_length_static": (static, "m", "cohesive-zone length E Gft / sigma_t0^2 at the static strength"),
        "element_length": (element, "m", "median characteristic length L of the interface springs (mean block altitude)"),
        "cohesive_zone_resolution": (zone / element, "1", "cohesive-zone length over element length (< 1: fractures under-resolved)"),
    }


def simulate_file(cfg: dict, mesh_path, velocity: float, out_path, progress=True) -> xr.Dataset:
    """Read a mesh file, run one impact (resuming from a checkpoint if one matches),
    write the run dataset atomically, then drop the checkpoint."""
    points, tets, _ = read_mesh(mesh_path)
    callback = print_progress() if progress is True else (progress or None)
    checkpoint = checkpoint_for(cfg, points, tets, velocity, out_path)
    ds = run_impact(cfg, points, tets, float(velocity), progress=callback, checkpoint=checkpoint)
    ds.attrs["source_mesh"] = str(mesh_path)
    resolution = float(ds.cohesive_zone_resolution)
    if resolution < 1.0:
        print(
            f"warning: fractures are under-resolved: the cohesive zone (E Gft / sigma^2 with the rate-enhanced "
            f"strength, median {1e3 * float(ds.cohesive_zone_length):.3f} mm) is {resolution:.2f} x the element "
            f"length ({1e3 * float(ds.element_length):.3f} mm); refine the mesh for mesh-independent fracture",
            file=sys.stderr,
        )
    write_netcdf_atomic(ds, out_path)
    if checkpoint is not None:
        checkpoint.remove()
    return ds


def fragments_file(run_path, out_path) -> xr.Dataset:
    """Fragment table of a run file, written atomically."""
    run = open_cdem_dataset(run_path, "run")
    ds = fragments_from_run(run)
    ds.attrs["source_run"] = str(run_path)
    write_netcdf_atomic(ds, out_path)
    return ds


def run_config(ds: xr.Dataset) -> dict:
    """The resolved config stored in a dataset's attributes."""
    return json.loads(ds.attrs["config"])
