"""One impact run from a config and a mesh to the run dataset (MODEL.md §1, §4–5).

The run dataset holds the simulator's own output only: the time histories of the
energies, degrees and wall force, and the final state (and the snapshots); fragments
and every other statistic are post-processing (:mod:`cdem.post`).
"""

from __future__ import annotations

import hashlib
import logging
import math

import numpy as np
import xarray as xr

from cdem.config import config_json
from cdem.io import XYZ_COORDINATE, checkpoint_path, code_version, provenance_attrs, write_netcdf_atomic
from cdem.mesh import read_mesh
from cdem.variables import ENERGY_NAMES, attrs

from .checkpoint import Checkpoint
from .progress import print_progress
from .solver import Parameters, impact_simulation

log = logging.getLogger(__name__)

#: The parts of the package a run depends on (its rerun trigger and checkpoint key).
CODE_PARTS = ("sim",)


def run_impact(
    cfg: dict, points: np.ndarray, tets: np.ndarray, velocity: float, progress=None, checkpoint=None
) -> xr.Dataset:
    """Simulate one impact at ``velocity`` (m/s) and return the run Dataset.

    ``checkpoint``: a :class:`cdem.sim.checkpoint.Checkpoint` to save to / resume from.
    """
    if not (velocity > 0 and math.isfinite(velocity)):
        raise ValueError(f"impact velocity {velocity!r}: must be a finite number > 0 (m/s)")
    params = Parameters.from_config(cfg)
    scene = cfg["scene"]
    sim = impact_simulation(points, tets, params, velocity, angle=scene.get("impact_angle", 0.0))
    hist = sim.run(
        scene["duration"],
        scene["output_interval"],
        progress=progress,
        checkpoint=checkpoint,
        snapshot_times=scene.get("snapshot_times", ()),
        settle=(scene["settled_window"], scene["settled_tolerance"]) if scene.get("stop_when_settled") else None,
    )
    return run_dataset(sim, hist, cfg, velocity)


def checkpoint_for(cfg: dict, points: np.ndarray, tets: np.ndarray, velocity: float, out_path) -> Checkpoint | None:
    """The checkpoint of a run written to ``out_path``: ``.<name>.checkpoint.npz`` beside it,
    keyed by the config, the mesh, the velocity and the code version."""
    interval = cfg["numerics"].get("checkpoint_interval")
    if not interval:
        return None
    digest = hashlib.sha1()
    for part in (config_json(cfg), repr(float(velocity)), code_version(*CODE_PARTS)):
        digest.update(part.encode() + b"\0")
    digest.update(np.ascontiguousarray(points, np.float64).tobytes())
    digest.update(np.ascontiguousarray(tets, np.int64).tobytes())
    return Checkpoint(checkpoint_path(out_path), interval, digest.hexdigest())


def run_dataset(sim, hist: dict, cfg: dict, velocity: float) -> xr.Dataset:
    """Pack the time histories and final state of a Simulation into a Dataset."""
    b = sim.blocks
    time = ("time", hist["time"])
    v = {}
    for name in ENERGY_NAMES:
        v[name] = (("time",), hist[name], attrs(name))
    for name in ("energy_residual", "fracture_degree", "damage_degree", "wall_force"):
        v[name] = (("time",), hist[name], attrs(name))
    scalars = {
        "initial_kinetic_energy": sim.initial_kinetic_energy,
        "impact_velocity": float(velocity),
        "time_step": sim.dt,
        "critical_time_step": sim.dt_critical,
        "n_steps": np.int64(sim.n_steps),
        "n_tets": np.int64(b.n_tets),
        "wall_time": sim.wall_time,
    }
    for name, val in scalars.items():
        v[name] = ((), val, attrs(name))
    v["impact_angle"] = (
        (),
        float(cfg["scene"].get("impact_angle", 0.0)),
        {
            "units": "degree",
            "long_name": "angle of the impact velocity from the plane's normal (tangential part along +x; "
            "impact_velocity is the speed)",
        },
    )
    for name, (val, units, long_name) in {**cohesive_zone(sim), **peak_strength_gains(sim)}.items():
        v[name] = ((), val, {"units": units, "long_name": long_name})
    # final state
    f_dt, f_dc = sim.damage_factors()
    broken = sim.broken.astype(np.int8)
    v.update(
        node_position=(
            ("node", "xyz"),
            sim.x.T.copy(),
            {"units": "m", "long_name": "final position of the split nodes (node k*n_tets+e is corner k of tet e)"},
        ),
        node_velocity=(
            ("node", "xyz"),
            sim.v.T.copy(),
            {"units": "m s-1", "long_name": "final velocity of the split nodes"},
        ),
        node_mass=(
            ("node",),
            sim.mass.copy(),
            {
                "units": "kg",
                "long_name": "mass of each split node as integrated: the lumped density*V/4 plus what selective mass scaling added (added_mass_fraction)",
            },
        ),
        tet_volume=(("tet",), b.volume, {"units": "m3", "long_name": "reference volume of each block"}),
        mesh_node_position=(
            ("mesh_node", "xyz"),
            _mesh_points(b),
            {
                "units": "m",
                "long_name": "reference position of the mesh nodes (the split nodes of corner k of tet e start at mesh_node_position[tet_node_connectivity[e, k]])",
            },
        ),
        tet_node_connectivity=(
            ("tet", "corner"),
            b.tets,
            {"units": "1", "long_name": "mesh nodes of each block", "start_index": 0},
        ),
        face_tets=(("face", "side"), b.face_tets, {"units": "1", "long_name": "blocks A and B of each interior face"}),
        spring_area=(
            ("spring",),
            b.spring_area,
            {"units": "m2", "long_name": "tributary area A_c of each spring (spring 3f+i on face f)"},
        ),
        spring_tensile_damage=(("spring",), f_dt, {"units": "1", "long_name": "tensile damage factor F_dt (eq. 20)"}),
        spring_shear_damage=(("spring",), f_dc, {"units": "1", "long_name": "shear damage factor F_dc (eq. 21)"}),
        spring_broken=(
            ("spring",),
            broken,
            {
                "units": "1",
                "long_name": "spring broken flag",
                "flag_values": np.array([0, 1], np.int8),
                "flag_meanings": "intact broken",
            },
        ),
        spring_normal_force=(
            ("spring",),
            sim.fn,
            {"units": "N", "long_name": "final normal spring force (compression positive)"},
        ),
    )
    v.update(snapshot_variables(sim))
    ds = xr.Dataset(v, coords={"time": time, "xyz": XYZ_COORDINATE})
    ds["time"].attrs.update(units="s", long_name="simulated time")
    ds.attrs.update(provenance_attrs(cfg, kind="run"))
    ds.attrs["title"] = f"CDEM impact of a brittle sphere at {velocity:g} m/s"
    if float(ds["impact_angle"]) != 0.0:
        ds.attrs["title"] += f", {float(ds['impact_angle']):g} deg from the plane's normal"
    ds["added_mass_fraction"] = (
        (),
        float(sim.added_mass_fraction),
        {
            "units": "1",
            "long_name": "mass added by selective mass scaling over the lumped mass (numerics.mass_scaling_dt or _ratio)",
        },
    )
    settled_at = getattr(sim, "settled_at", None)  # scene.stop_when_settled
    ds["settled_time"] = (
        (),
        float(settled_at) if settled_at is not None else math.nan,
        {
            "units": "s",
            "long_name": "time at which the run settled and was ended (scene.stop_when_settled; NaN: ran to duration)",
        },
    )
    info = getattr(sim, "stable_step_info", None)  # numerics.time_step_method = power
    if info is not None:
        ds.attrs.update(
            omega_max=float(info["omega_max"]),
            omega_max_products=int(info["products"]),
            omega_max_seconds=float(info["seconds"]),
        )
    return ds


def _mesh_points(blocks) -> np.ndarray:
    """(n_mesh_nodes, 3) reference positions of the mesh nodes, recovered from the split nodes."""
    points = np.zeros((int(blocks.tets.max()) + 1, 3))
    points[blocks.tets.T.reshape(-1)] = blocks.x0.T
    return points


def snapshot_variables(sim) -> dict:
    """The full-state snapshots taken at ``scene.snapshot_times`` (dimension ``snapshot``)."""
    snaps = getattr(sim, "snapshots", [])
    if not snaps:
        return {}
    damage = [sim.damage_factors(s) for s in snaps]
    stack = lambda values: np.stack(values)  # noqa: E731
    return {
        "snapshot_time": (
            ("snapshot",),
            np.array([float(s["time"]) for s in snaps]),
            {"units": "s", "long_name": "simulated time of each full-state snapshot"},
        ),
        "snapshot_node_position": (
            ("snapshot", "node", "xyz"),
            stack([s["x"].T for s in snaps]),
            {"units": "m", "long_name": "position of the split nodes at each snapshot"},
        ),
        "snapshot_node_velocity": (
            ("snapshot", "node", "xyz"),
            stack([s["v"].T for s in snaps]),
            {"units": "m s-1", "long_name": "velocity of the split nodes at each snapshot"},
        ),
        "snapshot_spring_broken": (
            ("snapshot", "spring"),
            stack([s["broken"].astype(np.int8) for s in snaps]),
            {"units": "1", "long_name": "spring broken flag at each snapshot"},
        ),
        "snapshot_spring_tensile_damage": (
            ("snapshot", "spring"),
            stack([d[0] for d in damage]),
            {"units": "1", "long_name": "tensile damage factor F_dt at each snapshot (eq. 20)"},
        ),
        "snapshot_spring_shear_damage": (
            ("snapshot", "spring"),
            stack([d[1] for d in damage]),
            {"units": "1", "long_name": "shear damage factor F_dc at each snapshot (eq. 21)"},
        ),
    }


def peak_strength_gains(sim) -> dict:
    """How much eq. (5) raised the strengths that were reached: σt_peak/σt0 and c_peak/c0
    (median, mean, 90th percentile) over the springs whose softening in that mode started,
    and the share of springs that started softening.  A spring that breaks starts softening
    in both modes at once (kernels.spring_law), so the other mode's peak is the eq. (5)
    strength of the breaking step: the statistics are over the springs that softened in
    that mode or broke.  A rate law whose gains grow without bound
    under mesh refinement is not a material property (docs/paper_match.md, Amendment 2.3).
    Returns the dataset scalars (NaN where no spring softened)."""
    p = sim.params
    n = max(1, sim.peak_t.size)
    out = {}
    w = sim.strength_factor  # each face's static strengths are sigma_t0 w, c0 w
    for key, word, peaks, soft, static in (
        ("tensile", "tensile strength sigma_t_peak / sigma_t0", sim.peak_t, sim.softening_t, p.tensile_strength),
        ("cohesion", "cohesion c_peak / c0", sim.peak_c, sim.softening_c, p.cohesion),
    ):
        gains = peaks[soft != 0] / (static * w[soft != 0]) if static > 0 else np.zeros(0)
        stats = (np.median(gains), gains.mean(), np.quantile(gains, 0.9)) if gains.size else (math.nan,) * 3
        for stat, value in zip(("median", "mean", "p90"), stats):
            label = {"median": "median", "mean": "mean", "p90": "90th percentile"}[stat]
            out[f"peak_{key}_gain_{stat}"] = (
                float(value),
                "1",
                f"{label} over the springs that started softening in this mode or broke of the frozen peak {word} (eq. 5)",
            )
        out[f"softened_{key}_fraction"] = (
            float(np.count_nonzero(soft)) / n,
            "1",
            f"share of the interface springs whose {key} softening started",
        )
    return out


def cohesive_zone(sim) -> dict:
    """Cohesive-zone (Hillerborg) length E·Gft/σ² of the run against its element length.

    σ is the rate-enhanced peak strength of each spring that reached it (eq. 5), so at
    high impact velocity the zone shrinks as (1 + ε̇)^(-2 e2).  A zone shorter than the
    elements means the fractures are under-resolved.  Returns the dataset scalars.
    """
    p, b = sim.params, sim.blocks
    softened = sim.softening_t != 0
    peaks = sim.peak_t[softened]
    static_peaks = p.tensile_strength * sim.strength_factor[softened]
    gf = p.tensile_fracture_energy * (peaks / static_peaks if p.rate_scaled_fracture_energy else 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        zones = p.youngs_modulus * gf / peaks**2
    zone = float(np.median(zones)) if zones.size else float("nan")
    static = (
        p.youngs_modulus * p.tensile_fracture_energy / p.tensile_strength**2 if p.tensile_strength > 0 else math.inf
    )
    element = float(np.median(b.spring_length))
    return {
        "cohesive_zone_length": (
            zone,
            "m",
            "median cohesive-zone length E Gft / sigma_peak^2 over the springs that reached their rate-enhanced tensile peak",
        ),
        "cohesive_zone_length_static": (static, "m", "cohesive-zone length E Gft / sigma_t0^2 at the static strength"),
        "element_length": (
            element,
            "m",
            "median characteristic length L of the interface springs (mean block altitude)",
        ),
        "cohesive_zone_resolution": (
            zone / element,
            "1",
            "cohesive-zone length over element length (< 1: fractures under-resolved)",
        ),
    }


def warn_under_resolved(ds) -> None:
    """Warn when the run's cohesive zone is shorter than its elements (:func:`cohesive_zone`)."""
    resolution = float(ds.cohesive_zone_resolution)
    if resolution < 1.0:
        log.warning(
            f"fractures are under-resolved: the cohesive zone (E Gft / sigma^2 with the rate-enhanced "
            f"strength, median {1e3 * float(ds.cohesive_zone_length):.3f} mm) is {resolution:.2f} x the element "
            f"length ({1e3 * float(ds.element_length):.3f} mm); refine the mesh for mesh-independent fracture"
        )


def simulate_file(cfg: dict, mesh_path, velocity: float, out_path, progress=True) -> xr.Dataset:
    """Read a mesh file, run one impact (resuming from a checkpoint if one matches),
    write the run dataset atomically, then drop the checkpoint."""
    points, tets, _ = read_mesh(mesh_path)
    callback = print_progress() if progress is True else (progress or None)
    checkpoint = checkpoint_for(cfg, points, tets, velocity, out_path)
    ds = run_impact(cfg, points, tets, float(velocity), progress=callback, checkpoint=checkpoint)
    ds.attrs["source_mesh"] = str(mesh_path)
    warn_under_resolved(ds)
    write_netcdf_atomic(ds, out_path)
    if checkpoint is not None:
        checkpoint.remove()
    return ds
