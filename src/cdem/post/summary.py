"""The study summary: one dataset over impact velocity (what `cdem summary` writes).

:func:`build_summary` reads the run datasets (``cdem run``) and the fragments
datasets (``cdem fragments``) of one study and collects, per impact velocity,
the final fracture and damage degrees, D50 (the mass-median on the equivalent
diameter and on the sieve size, and the D50 of a sieve analysis, ``d50_lab``),
the mean damage factors (plain and mass-weighted), the fragment statistics (with
the number of fragments that have no interior interface and so no damage
factor; the fragment rule in the attributes), the final value of every energy
normalised by the initial kinetic energy, the worst energy-balance residual and
the cost of the run.
Beyond the paper it adds the JKMRC breakage index t_n (``breakage_index`` over
``breakage_n``, from the fragments' sieve sizes and the sphere diameter), the
specific comminution energy E_cs and the fit t10 = A (1 - exp(-b E_cs)) over the
velocities (:func:`fit_t10`, docs/breakage.md).
For oblique impact (``scene.impact_angle``, docs/oblique.md) it carries the angle
(one per summary: runs at different angles are refused) and the final rigid-body
motion of each run (:func:`rigid_body_motion`: centre-of-mass velocity and the
angular velocity about the centre of mass, from the final node state).
Beside them it stores the numbers the paper reports (MODEL.md section 6) as
``paper_<name>`` variables (NaN where the paper gives none), so that a figure or
a user compares like with like from one file.

It only reads datasets; it never reruns physics.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

from cdem.errors import CdemError
from cdem.paper import PAPER_BEHAVIOUR, PAPER_CITATION, PAPER_VALUES  # noqa: F401  (re-exported)
from cdem.post.breakage import (  # noqa: F401  (fit_t10, t10_model re-exported)
    BREAKAGE_COMMENT,
    BREAKAGE_N,
    E_CS_COMMENT,
    breakage_n_attrs,
    breakage_row,
    breakage_variables,
    fit_t10,
    t10_model,
)
from cdem.post.fragments import RULE_OF_FILES_WITHOUT_THE_KEY
from cdem.post.quantities import POST_QUANTITIES
from cdem.variables import ENERGY_LONG_NAMES, ENERGY_NAMES, QUANTITIES

#: Variables a run dataset must have for the summary.
RUN_REQUIRED = ENERGY_NAMES + (
    "energy_residual",
    "fracture_degree",
    "damage_degree",
    "wall_force",
    "initial_kinetic_energy",
    "impact_velocity",
    "time_step",
    "n_steps",
    "n_tets",
    "wall_time",
)

#: Variables a fragments dataset must have for the summary.
FRAGMENTS_REQUIRED = (
    "d50",
    "d50_sieve",
    "fragment_count",
    "largest_fragment_mass_fraction",
    "mean_tensile_damage",
    "mean_shear_damage",
    "impact_velocity",
)

#: Fragment scalars added after the first fragments files: carried when present,
#: NaN where a fragments file predates them (the workflow regenerates such files).
FRAGMENTS_OPTIONAL = (
    "fragments_without_interior_interface",
    "fragments_with_interior_interface",
    "mean_tensile_damage_mass_weighted",
    "mean_shear_damage_mass_weighted",
    "d50_lab",
)

# Velocities closer than this (m/s) are the same velocity.
_VELOCITY_TOL = 1e-6

# (units, long_name) of the summary variables.
_META = {
    name: QUANTITIES[name] if name in QUANTITIES else POST_QUANTITIES[name]
    for name in (
        "d50",
        "d50_sieve",
        "fracture_degree",
        "damage_degree",
        "mean_tensile_damage",
        "mean_shear_damage",
        "fragment_count",
        "largest_fragment_mass_fraction",
        "initial_kinetic_energy",
        "wall_time",
        "n_tets",
        "n_steps",
        "time_step",
    )
    + FRAGMENTS_OPTIONAL
    + ("t10", "specific_comminution_energy")
}
_META.update(
    {
        "center_of_mass_velocity_x": (
            "m s-1",
            "final centre-of-mass velocity along x (the tangential direction of an oblique impact)",
        ),
        "center_of_mass_velocity_z": ("m s-1", "final centre-of-mass velocity along z (the plane's normal)"),
        "angular_velocity_y": (
            "rad s-1",
            "final angular velocity about y through the centre of mass (I^-1 L of the nodes; "
            "positive = rolling along +x)",
        ),
        "energy_residual_fraction": ("1", "final energy residual / initial kinetic energy"),
        "max_abs_energy_residual_fraction": ("1", "maximum over time of |energy residual| / initial kinetic energy"),
        "max_wall_force": ("N", "maximum over time of the wall contact force"),
        "final_time": ("s", "simulated time at the last output"),
        # mesh-objective measures (issue "Fracture answers that belong to the material"): per
        # volume and per area, not per interface like D_f and D_d
        "broken_area_per_volume": (
            "mm-1",
            "broken interface area per unit volume of the particle (mm2 per mm3): sum of A_c of the "
            "broken springs over the blocks' volume",
        ),
        "fracture_energy_per_broken_area": (
            "J m-2",
            "fracture energy dissipated per broken interface area: the springs' fracture work (broken "
            "and softened ones) over the broken area; Gft <= it <= Gfs where only broken springs dissipate",
        ),
        "mass_weighted_mean_size": (
            "m",
            "mass-weighted mean fragment size: sum of m d_eq over sum of m, d_eq the equivalent diameter",
        ),
    }
)
#: D_f and D_d (eqs. 16-17) are fractions of the total interface area, which grows as 1/h
DEGREE_COMMENT = (
    "a fraction of the total interface area, which grows as 1/h with the element size h: "
    "mesh-dependent by construction (eqs. 16-17); broken_area_per_volume is the per-volume measure"
)
for _name in ENERGY_NAMES:
    _META[f"{_name}_fraction"] = ("1", f"final {ENERGY_LONG_NAMES[_name]} / initial kinetic energy")


class SummaryInputError(CdemError):
    """Runs and fragments that do not make one study (the message names the file)."""


def _open(path, kind, required):
    """Load a cdem dataset of `kind`, checking that it has the `required` variables."""
    from cdem.io import open_cdem_dataset

    ds = open_cdem_dataset(path, kind)
    missing = [name for name in required if name not in ds.variables]
    if missing:
        raise SummaryInputError(f"{path}: {kind} dataset lacks variable(s) {', '.join(missing)}")
    return ds


def _config(ds, path, filled=None):
    """The resolved config (dict) from a dataset's `config` attribute.

    Keys that cdem added after the file was written are missing from its attribute;
    they are filled with cdem's defaults (which is what the older code did), and their
    dotted names added to the set ``filled``.
    """
    text = ds.attrs.get("config")
    if text is None:
        raise SummaryInputError(f"{path}: no 'config' attribute (not written by cdem run?)")
    try:
        cfg = json.loads(text)
    except ValueError as exc:
        raise SummaryInputError(f"{path}: 'config' attribute is not JSON ({exc})") from None
    if not isinstance(cfg, dict):
        raise SummaryInputError(f"{path}: 'config' attribute is not a mapping")
    from cdem.config import DEFAULTS

    for section, values in DEFAULTS.items():
        have = cfg.get(section)
        if isinstance(values, dict) and isinstance(have, dict):
            for key, value in values.items():
                if key not in have:
                    have[key] = json.loads(json.dumps(value))
                    if filled is not None:
                        filled.add(f"{section}.{key}")
    return cfg


def _without_velocities(cfg):
    """Copy of a config without scene.velocities (the one key runs of a study may differ in)."""
    cfg = json.loads(json.dumps(cfg))
    if isinstance(cfg.get("scene"), dict):
        cfg["scene"].pop("velocities", None)
    cfg.pop("workflow", None)
    return cfg


def _without_post(cfg):
    """Copy of a config without the post-processing keys a fragments file may set itself."""
    from cdem.config import POST_PROCESSING_KEYS

    cfg = json.loads(json.dumps(cfg))
    for section, key in POST_PROCESSING_KEYS:
        if isinstance(cfg.get(section), dict):
            cfg[section].pop(key, None)
    return cfg


def run_config(cfg):
    """What of a config makes the run: without the velocity list, the workflow section and
    the post-processing keys. Records, summaries and the run cache compare configs by it."""
    return _without_post(_without_velocities(cfg))


def _flatten(cfg, prefix=""):
    out = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _config_differences(a, b):
    """Dotted keys whose values differ between configs `a` and `b`, with both values."""
    fa, fb = _flatten(a), _flatten(b)
    keys = sorted(set(fa) | set(fb))
    return [
        f"{k}: {fa.get(k, '<missing>')!r} vs {fb.get(k, '<missing>')!r}"
        for k in keys
        if fa.get(k, "<missing>") != fb.get(k, "<missing>")
    ]


def _scalar(ds, name):
    value = np.asarray(ds[name].values)
    if value.size != 1:
        source = ds.encoding.get("source", "dataset")
        raise SummaryInputError(f"{source}: variable {name} is not a scalar (shape {value.shape})")
    return value.reshape(()).item()


def _final(ds, name):
    """Last value over `time` of a time history."""
    var = ds[name]
    return float(var.isel(time=-1).values) if "time" in var.dims else float(var.values)


def node_masses(ds):
    """The split nodes' masses (kg, node k*n_tets+e is corner k of tet e) of a run dataset:
    its ``node_mass`` (the masses the run integrated, selective mass scaling's addition
    included), or for a run file written before 0.4.1 without it the lumped masses
    density * tet_volume / 4 (the physical ones; a mass-scaled run's differ from them by
    its ``added_mass_fraction``)."""
    if "node_mass" in ds.variables:
        return np.asarray(ds["node_mass"].values, float)
    if "config" not in ds.attrs:
        source = ds.encoding.get("source", "the run dataset")
        raise SummaryInputError(f"{source}: neither node_mass nor a config (the density) to weigh the nodes by")
    density = float(json.loads(ds.attrs["config"])["material"]["density"])
    return np.tile(density * np.asarray(ds["tet_volume"].values, float) / 4.0, 4)


def rigid_body_motion(ds):
    """Final rigid-body motion of a run dataset from its node state (:func:`node_masses`).

    Returns ``(mass, v_c, omega)``: the total mass (kg), the centre-of-mass velocity
    (3,) in m/s and the angular velocity about the centre of mass (3,) in rad/s,
    omega = I^-1 L with L = sum m (x - x_c) x (v - v_c) and I the nodes' inertia tensor
    about x_c.  The masses are those the run integrated, so that a mass-scaled run's
    momentum balance holds (its momentum is that of the scaled masses).  For a body broken
    into pieces omega is the rigid-body fit of their angular momentum; it is NaN where
    the nodes' inertia tensor is singular (nodes on a line or at one point).
    """
    mass = node_masses(ds)
    x = np.asarray(ds["node_position"].values, float)
    v = np.asarray(ds["node_velocity"].values, float)
    total = mass.sum()
    # sums in a fixed order, not BLAS (whose threads split `mass @ x` differently)
    x_c = (mass[:, None] * x).sum(axis=0) / total
    v_c = (mass[:, None] * v).sum(axis=0) / total
    r, u = x - x_c, v - v_c
    ang = (mass[:, None] * np.cross(r, u)).sum(axis=0)
    inertia = (mass * (r * r).sum(axis=1)).sum() * np.eye(3) - np.einsum("n,ni,nj->ij", mass, r, r)
    scale = np.abs(inertia).max()
    if not scale > 0 or np.linalg.cond(inertia) > 1e12:
        return float(total), v_c, np.full(3, np.nan)
    return float(total), v_c, np.linalg.solve(inertia, ang)


def _rigid_body_row(ds):
    if not all(name in ds.variables for name in ("node_position", "node_velocity", "tet_volume")):
        return dict.fromkeys(("center_of_mass_velocity_x", "center_of_mass_velocity_z", "angular_velocity_y"), math.nan)
    _, v_c, omega = rigid_body_motion(ds)
    return {
        "center_of_mass_velocity_x": float(v_c[0]),
        "center_of_mass_velocity_z": float(v_c[2]),
        "angular_velocity_y": float(omega[1]),
    }


def _run_row(ds, path):
    e0 = float(_scalar(ds, "initial_kinetic_energy"))
    if not (math.isfinite(e0) and e0 > 0):
        raise SummaryInputError(f"{path}: initial_kinetic_energy = {e0} is not positive")
    row = {
        "fracture_degree": _final(ds, "fracture_degree"),
        "damage_degree": _final(ds, "damage_degree"),
        "energy_residual_fraction": _final(ds, "energy_residual") / e0,
        "max_abs_energy_residual_fraction": float(np.nanmax(np.abs(np.asarray(ds["energy_residual"].values, float))))
        / e0,
        "initial_kinetic_energy": e0,
        "max_wall_force": float(np.nanmax(np.asarray(ds["wall_force"].values, float))),
        "final_time": float(ds["time"].values[-1]) if "time" in ds.variables else math.nan,
        "wall_time": float(_scalar(ds, "wall_time")),
        "n_tets": int(_scalar(ds, "n_tets")),
        "n_steps": int(_scalar(ds, "n_steps")),
        "time_step": float(_scalar(ds, "time_step")),
    }
    for name in ENERGY_NAMES:
        row[f"{name}_fraction"] = _final(ds, name) / e0
    row.update(_rigid_body_row(ds))
    row.update(_broken_area_row(ds))
    return row


def _broken_area_row(ds):
    """Broken interface area per volume (1/mm) and fracture energy per broken area (J/m²)
    of a run, from its final spring state (NaN for a run file without it)."""
    names = ("spring_area", "spring_broken", "tet_volume")
    if not all(n in ds.variables for n in names):
        return {"broken_area_per_volume": math.nan, "fracture_energy_per_broken_area": math.nan}
    broken = np.asarray(ds["spring_broken"].values) != 0
    area = float(np.asarray(ds["spring_area"].values, float)[broken].sum())
    volume = float(np.asarray(ds["tet_volume"].values, float).sum())
    work = _final(ds, "spring_fracture_energy")
    return {
        "broken_area_per_volume": area / volume * 1e-3,  # m2/m3 -> mm2/mm3
        "fracture_energy_per_broken_area": work / area if area > 0 else math.nan,
    }


def _fragments_row(ds):
    if "fragment_mass" in ds.variables and "fragment_equivalent_diameter" in ds.variables:
        m = np.asarray(ds["fragment_mass"].values, float)
        weighted = float((m * np.asarray(ds["fragment_equivalent_diameter"].values, float)).sum() / m.sum())
    else:
        weighted = math.nan
    return {
        "mass_weighted_mean_size": weighted,
        "d50": float(_scalar(ds, "d50")),
        "d50_sieve": float(_scalar(ds, "d50_sieve")),
        "fragment_count": int(_scalar(ds, "fragment_count")),
        "largest_fragment_mass_fraction": float(_scalar(ds, "largest_fragment_mass_fraction")),
        "mean_tensile_damage": float(_scalar(ds, "mean_tensile_damage")),
        "mean_shear_damage": float(_scalar(ds, "mean_shear_damage")),
        **{name: float(_scalar(ds, name)) if name in ds.variables else math.nan for name in FRAGMENTS_OPTIONAL},
    }


def paper_value(name, velocity):
    """The paper's value of `name` at `velocity` (m/s), NaN where it gives none."""
    for v, value in PAPER_VALUES.get(name, {}).items():
        if abs(v - velocity) <= _VELOCITY_TOL:
            return value
    return math.nan


def build_summary(run_paths, fragment_paths):
    """The summary dataset of one study (dimension `impact_velocity`, sorted).

    ``run_paths[i]`` and ``fragment_paths[i]`` are the run and fragments files of
    one velocity.  Raises :class:`SummaryInputError` (or
    :class:`cdem.io.CdemInputError` for unreadable / wrong-kind files), naming
    the file, when the lists differ in length, a file lacks a variable, the runs
    differ in config other than the velocity, two runs share a velocity, or a
    fragments file does not belong to its run.
    """
    from cdem.io import provenance_attrs

    run_paths = [str(p) for p in run_paths]
    fragment_paths = [str(p) for p in fragment_paths]
    if not run_paths:
        raise SummaryInputError("no run files given")
    if len(run_paths) != len(fragment_paths):
        raise SummaryInputError(
            f"{len(run_paths)} run files but {len(fragment_paths)} fragments files; "
            "give one fragments file per run, in the same order"
        )

    rows = []
    first_cfg = first_path = None
    filled = set()
    for run_path, frag_path in zip(run_paths, fragment_paths):
        run = _open(run_path, "run", RUN_REQUIRED)
        frag = _open(frag_path, "fragments", FRAGMENTS_REQUIRED)
        cfg = _config(run, run_path, filled)
        velocity = float(_scalar(run, "impact_velocity"))
        if first_cfg is None:
            first_cfg, first_path = cfg, run_path
        else:
            diff = _config_differences(_without_velocities(first_cfg), _without_velocities(cfg))
            angles = (first_cfg["scene"].get("impact_angle", 0.0), cfg["scene"].get("impact_angle", 0.0))
            if angles[0] != angles[1]:
                raise SummaryInputError(
                    f"{run_path}: impact angle {angles[1]:g} deg, but {first_path} is at {angles[0]:g} deg "
                    "(scene.impact_angle): a summary is over impact velocity at one angle; summarise each "
                    "angle on its own (snakemake oblique writes one summary per angle)"
                )
            if diff:
                raise SummaryInputError(
                    f"{run_path}: config differs from {first_path} in more than the velocity: " + "; ".join(diff)
                )
        frag_velocity = float(_scalar(frag, "impact_velocity"))
        if abs(frag_velocity - velocity) > _VELOCITY_TOL:
            raise SummaryInputError(
                f"{frag_path}: fragments at impact_velocity {frag_velocity:g} m/s, but its run "
                f"{run_path} is at {velocity:g} m/s"
            )
        if "config" in frag.attrs:
            diff = _config_differences(_without_post(cfg), _without_post(_config(frag, frag_path, filled)))
            if diff:
                raise SummaryInputError(f"{frag_path}: config differs from its run {run_path}: " + "; ".join(diff))
        rule = frag.attrs.get("fragment_rule", RULE_OF_FILES_WITHOUT_THE_KEY)
        if rows and rule != rows[0]["fragment_rule"]:
            raise SummaryInputError(
                f"{frag_path}: fragments made with fragment_rule {rule!r}, but {rows[0]['fragments']} "
                f"with {rows[0]['fragment_rule']!r}"
            )
        for other in rows:
            if abs(other["impact_velocity"] - velocity) <= _VELOCITY_TOL:
                raise SummaryInputError(f"{run_path}: impact_velocity {velocity:g} m/s already given by {other['run']}")
        row = {
            "impact_velocity": velocity,
            "run": Path(run_path).name,
            "fragments": Path(frag_path).name,
            "fragment_rule": rule,
        }
        row.update(_run_row(run, run_path))
        row.update(_fragments_row(frag))
        row.update(breakage_row(frag, cfg, velocity))
        rows.append(row)
        run.close()
        frag.close()

    rows.sort(key=lambda r: r["impact_velocity"])
    velocities = np.array([r["impact_velocity"] for r in rows], dtype=float)
    dim = ("impact_velocity",)
    data_vars = {}
    for name, (units, long_name) in _META.items():
        values = np.array([r[name] for r in rows])
        data_vars[name] = xr.Variable(dim, values, {"units": units, "long_name": long_name})
    data_vars["t10"].attrs["comment"] = BREAKAGE_COMMENT.replace("/ n", "/ 10")
    for name in ("fracture_degree", "damage_degree"):
        data_vars[name].attrs["comment"] = DEGREE_COMMENT
    data_vars["specific_comminution_energy"].attrs["comment"] = E_CS_COMMENT
    data_vars.update(breakage_variables(rows))
    for name in PAPER_VALUES:
        units, long_name = _META[name]
        values = np.array([paper_value(name, v) for v in velocities], dtype=float)
        data_vars[f"paper_{name}"] = xr.Variable(
            dim,
            values,
            {
                "units": units,
                "long_name": f"{long_name}, Liu et al. 2022",
                "comment": "NaN where the paper reports no value",
                "references": PAPER_CITATION,
            },
        )
    behaviour = []
    for v in velocities:
        match = [text for pv, text in PAPER_BEHAVIOUR.items() if abs(pv - v) <= _VELOCITY_TOL]
        behaviour.append(match[0] if match else "")
    data_vars["paper_behaviour"] = xr.Variable(
        dim,
        np.array(behaviour, dtype=object),
        {
            "long_name": "behaviour the paper reports, Liu et al. 2022",
            "comment": "empty where the paper reports none",
            "references": PAPER_CITATION,
        },
    )
    angle = float(first_cfg["scene"].get("impact_angle", 0.0))
    data_vars["impact_angle"] = xr.Variable(
        (),
        angle,
        {
            "units": "degree",
            "long_name": "angle of the impact velocity from the plane's normal, scene.impact_angle "
            "(tangential part along +x; impact_velocity is the speed)",
        },
    )
    data_vars["run_file"] = xr.Variable(
        dim, np.array([r["run"] for r in rows], dtype=object), {"long_name": "run file name"}
    )
    data_vars["fragments_file"] = xr.Variable(
        dim, np.array([r["fragments"] for r in rows], dtype=object), {"long_name": "fragments file name"}
    )
    coords = {
        "impact_velocity": xr.Variable(dim, velocities, {"units": "m s-1", "long_name": "impact velocity"}),
        "breakage_n": xr.Variable(("breakage_n",), np.array(BREAKAGE_N, dtype=np.int64), breakage_n_attrs()),
    }

    study_cfg = json.loads(json.dumps(first_cfg))
    study_cfg.setdefault("numerics", {})["fragment_rule"] = rows[0]["fragment_rule"]
    if isinstance(study_cfg.get("scene"), dict):
        study_cfg["scene"]["velocities"] = [float(v) for v in velocities]
    attrs = provenance_attrs(study_cfg, kind="summary")
    attrs.update(
        title="CDEM impact crushing of a brittle sphere: study summary"
        + (f", impact {angle:g} deg from the plane's normal" if angle != 0.0 else ""),
        comment=(
            "Final values at the end of each run; energies normalised by the initial "
            "kinetic energy E0. paper_* variables: the values Liu et al. 2022 report "
            "(NaN where none)."
        ),
    )
    attrs["fragment_rule"] = rows[0]["fragment_rule"]
    if filled:
        attrs["config_filled_defaults"] = ", ".join(sorted(filled))
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def write_summary(run_paths, fragment_paths, out_path, csv_path=None):
    """Build the summary (:func:`build_summary`) and write it atomically to `out_path`,
    and its run table (:func:`write_summary_table`) to `csv_path` if given."""
    from cdem.io import write_netcdf_atomic

    ds = build_summary(run_paths, fragment_paths)
    if csv_path is not None:
        write_summary_table(ds, csv_path)
    return write_netcdf_atomic(ds, out_path)


#: Columns of the run table (:func:`summary_table`), with their display scale and unit.
TABLE_COLUMNS = (
    ("d50", 1e3, "mm"),
    ("d50_lab", 1e3, "mm"),
    ("largest_fragment_mass_fraction", 100.0, "%"),
    ("fragment_count", 1, "1"),
    ("fracture_degree", 100.0, "%"),
    ("damage_degree", 100.0, "%"),
    ("mean_tensile_damage", 1, "1"),
    ("mean_shear_damage", 1, "1"),
    ("mass_weighted_mean_size", 1e3, "mm"),
    ("broken_area_per_volume", 1, "mm2/mm3"),
    ("fracture_energy_per_broken_area", 1, "J/m2"),
    ("kinetic_energy_fraction", 100.0, "% E0"),
    ("spring_fracture_energy_fraction", 100.0, "% E0"),
    ("friction_energy_fraction", 100.0, "% E0"),
    ("damping_energy_fraction", 100.0, "% E0"),
    ("max_abs_energy_residual_fraction", 100.0, "% E0"),
    ("specific_comminution_energy", 1, "kWh/t"),
    ("t10", 1, "%"),
    ("n_tets", 1, "1"),
    ("n_steps", 1, "1"),
    ("wall_time", 1, "s"),
)


def summary_table(ds):
    """The run table of a summary: one row per impact velocity, the main results beside the
    paper's values (columns named ``quantity (unit)``), as a pandas DataFrame."""
    import pandas as pd

    table = {"impact velocity (m/s)": ds["impact_velocity"].values}
    if "impact_angle" in ds and float(ds["impact_angle"]) != 0.0:  # oblique: say so in every row
        table["impact angle (deg)"] = np.full(ds.sizes["impact_velocity"], float(ds["impact_angle"]))
    for name, scale, unit in TABLE_COLUMNS:
        if name in ds:
            table[f"{name} ({unit})"] = ds[name].values * scale
        if f"paper_{name}" in ds:
            table[f"paper {name} ({unit})"] = ds[f"paper_{name}"].values * scale
    table["paper behaviour"] = ds["paper_behaviour"].values
    return pd.DataFrame(table)


def write_summary_table(ds, path):
    """:func:`summary_table` as CSV, written atomically."""
    from cdem.io import atomic_output

    with atomic_output(path) as tmp:
        summary_table(ds).to_csv(tmp, index=False, float_format="%.6g")
    return Path(path)
