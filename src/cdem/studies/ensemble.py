"""Mesh ensembles (``snakemake ensemble``): the scatter of the answer over meshes.

:func:`build_ensemble` stacks the per-member study summaries (``cdem summary`` of one
mesh seed over the velocities) into one dataset over ``seed`` and ``impact_velocity``
with the mean, sample standard deviation, minimum and maximum over the members of
every summary quantity.  The config is ``config/ensemble.yaml``; the figures are drawn
by :func:`cdem.plot.studies.make_ensemble_figures`.
"""

from __future__ import annotations

import json
import math

import numpy as np
import xarray as xr

from cdem.errors import CdemError
from cdem.variables import ENERGY_FRACTIONS

#: Summary quantities carried into the ensemble (per member, then statistics).
ENSEMBLE_QUANTITIES = (
    "d50",
    "d50_sieve",
    "fracture_degree",
    "damage_degree",
    "mean_tensile_damage",
    "mean_shear_damage",
    "fragment_count",
    "largest_fragment_mass_fraction",
    "energy_residual_fraction",
    *ENERGY_FRACTIONS,
    "wall_time",
)

STATISTICS = ("mean", "std", "min", "max")


class EnsembleInputError(CdemError):
    """A bad ensemble/model-study config or input file (the message names it)."""


# ---------------------------------------------------------------------------
# Workflow helpers
# ---------------------------------------------------------------------------
def read_yaml(path):
    import yaml

    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except FileNotFoundError:
        raise EnsembleInputError(f"{path}: no such file") from None
    except yaml.YAMLError as exc:
        raise EnsembleInputError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise EnsembleInputError(f"{path}: must be a mapping of keys")
    return data


def check_sets(path, key, sets):
    """Validate a {section.key: value} mapping with cdem's own config checks; return --set args."""
    import cdem.config

    if sets is None:
        sets = {}
    if not isinstance(sets, dict):
        raise EnsembleInputError(f"{path}: {key} must be a mapping section.key: value")
    overrides = [f"{k}={json.dumps(v)}" for k, v in sets.items()]
    try:
        cdem.config.load_config(None, overrides)
    except cdem.config.ConfigError as exc:
        raise EnsembleInputError(f"{path}: {key}: {exc}") from None
    return overrides


def check_seeds(path, key, seeds):
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
    ):
        raise EnsembleInputError(f"{path}: {key} = {seeds!r}: must be a non-empty list of integers >= 0")
    if len(set(seeds)) != len(seeds):
        raise EnsembleInputError(f"{path}: {key} = {seeds!r}: seeds repeat")
    return [int(s) for s in seeds]


def study_velocities_of(path, velocities, study_velocities, why):
    """A series' ``velocities`` (null: the study's ``study_velocities``), each one of the
    study's, else an error naming them and ``why`` they must be."""
    velocities = velocities or list(study_velocities)
    outside = [v for v in velocities if not any(abs(float(v) - w) < 1e-9 for w in study_velocities)]
    if outside:
        raise EnsembleInputError(
            f"{path}: velocities {outside} are not in the study's scene.velocities {list(study_velocities)} ({why})"
        )
    return velocities


def load_ensemble_config(path, study_velocities):
    """Read config/ensemble.yaml; returns dict(seeds, velocities, set (list of --set args), spread)."""
    from .common import validate_study_config

    data = read_yaml(path)
    validate_study_config(data, "ensemble.schema.json", path, EnsembleInputError)  # keys, types, ranges
    seeds = check_seeds(path, "seeds", data.get("seeds", [1, 2, 3, 4, 5]))  # and no seed twice
    velocities = study_velocities_of(
        path, data.get("velocities"), study_velocities, "the runs reuse the study's per-velocity config"
    )
    spread = data.get("spread", 1.0)
    return dict(
        seeds=seeds,
        velocities=[float(v) for v in velocities],
        set=check_sets(path, "set", data.get("set")),
        spread=float(spread),
    )


def set_args(overrides):
    """Shell fragment ``--set 'k=v' ...`` of a list of overrides (single-quoted)."""
    return " ".join("--set '" + o.replace("'", "'\\''") + "'" for o in overrides)


# ---------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------
def member_statistics(values, axis=0):
    """mean, sample std (ddof 1; 0 for one member), min, max over `axis`, NaN-aware."""
    values = np.asarray(values, dtype=float)
    n = np.sum(np.isfinite(values), axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(values, axis=axis)
            std = np.where(n > 1, np.nanstd(values, axis=axis, ddof=1) if values.shape[axis] > 1 else 0.0, 0.0)
            std = np.where(n > 0, std, np.nan)
            lo = np.nanmin(values, axis=axis)
            hi = np.nanmax(values, axis=axis)
    return {"mean": mean, "std": std, "min": lo, "max": hi, "count": n}


def build_ensemble(member_paths, seeds, spread=1.0):
    """Ensemble dataset (dims seed, impact_velocity) from per-member summary files.

    Every member must cover the same velocities.  Variables: each quantity of
    ENSEMBLE_QUANTITIES per member, and ``{name}_mean``, ``_std`` (sample, ddof 1),
    ``_min``, ``_max`` over the members; ``paper_*`` from the first member.
    """
    from cdem.io import open_cdem_dataset, provenance_attrs

    if len(member_paths) != len(seeds) or not member_paths:
        raise EnsembleInputError(f"{len(member_paths)} member summaries for {len(seeds)} seeds")
    members = []
    velocities = None
    for path in member_paths:
        ds = open_cdem_dataset(path, "summary")
        v = np.asarray(ds["impact_velocity"].values, float)
        if velocities is None:
            velocities, first = v, ds
        elif v.shape != velocities.shape or not np.allclose(v, velocities):
            raise EnsembleInputError(
                f"{path}: velocities {v.tolist()} differ from the first member's {velocities.tolist()}"
            )
        members.append(ds)
    dims = ("seed", "impact_velocity")
    data = {}
    for name in ENSEMBLE_QUANTITIES:
        if name not in first:
            continue
        stack = np.stack([np.asarray(ds[name].values, float) for ds in members])
        attrs = dict(first[name].attrs)
        data[name] = xr.Variable(dims, stack, attrs)
        stats = member_statistics(stack, axis=0)
        for stat in STATISTICS:
            a = dict(attrs)
            a["long_name"] = f"{stat} over the ensemble members of: {attrs.get('long_name', name)}"
            if stat == "std":
                a["comment"] = "sample standard deviation (ddof = 1)"
            data[f"{name}_{stat}"] = xr.Variable(("impact_velocity",), stats[stat], a)
    for name in first.data_vars:
        if name.startswith("paper_") and name != "paper_behaviour":
            data[name] = first[name].variable.copy()
    coords = {
        "seed": xr.Variable(
            ("seed",), np.asarray(seeds, np.int64), {"long_name": "mesh seed (mesh.seed) of the member"}
        ),
        "impact_velocity": first["impact_velocity"].variable.copy(),
    }
    cfg = json.loads(first.attrs.get("config", "{}") or "{}")
    attrs = provenance_attrs(cfg, kind="ensemble") if cfg else {"cdem_kind": "ensemble"}
    attrs.update(
        title="CDEM impact crushing of a brittle sphere: mesh ensemble",
        comment=(
            "Members differ only by mesh.seed (random rotation and interior node "
            "perturbation). *_std: sample std over the members; bands in the ensemble "
            f"figures: mean +- {spread:g} std."
        ),
        spread=float(spread),
        member_files=json.dumps([str(p) for p in member_paths]),
    )
    for ds in members:
        ds.close()
    return xr.Dataset(data, coords=coords, attrs=attrs)


def ensemble_table(ens):
    """A flat table (one row per velocity) of mean and std of the main quantities."""
    import pandas as pd

    rows = []
    for i, v in enumerate(ens["impact_velocity"].values):
        row = {"impact_velocity": float(v), "members": int(ens.sizes["seed"])}
        for name in (
            "d50",
            "fracture_degree",
            "damage_degree",
            "mean_tensile_damage",
            "mean_shear_damage",
            "fragment_count",
            "friction_energy_fraction",
            "damping_energy_fraction",
            "spring_fracture_energy_fraction",
            "kinetic_energy_fraction",
        ):
            if f"{name}_mean" in ens:
                row[f"{name}_mean"] = float(ens[f"{name}_mean"].values[i])
                row[f"{name}_std"] = float(ens[f"{name}_std"].values[i])
        rows.append(row)
    return pd.DataFrame(rows)


def write_ensemble(member_paths, seeds, out_path, csv_path=None, spread=1.0):
    from cdem.io import write_netcdf_atomic

    ens = build_ensemble(member_paths, seeds, spread)
    write_netcdf_atomic(ens, out_path)
    if csv_path:
        ensemble_table(ens).to_csv(csv_path, index=False, float_format="%.6g")
    return ens


def fmt_number(x, digits=3):
    return "—" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def ensemble_markdown(ens):
    """Mean ± std (min–max) of D50, D_f, D_d, F_AT, F_AC per velocity, paper values beside."""
    rows = [
        "| v (m/s) | D50 (mm) | paper | D_f (%) | paper | D_d (%) | paper | F_AT | paper | F_AC | paper |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    spec = (
        ("d50", 1e3),
        ("fracture_degree", 100.0),
        ("damage_degree", 100.0),
        ("mean_tensile_damage", 1.0),
        ("mean_shear_damage", 1.0),
    )
    for i, v in enumerate(ens["impact_velocity"].values):
        cells = [f"{v:g}"]
        for name, sc in spec:
            m, sd = float(ens[f"{name}_mean"][i]) * sc, float(ens[f"{name}_std"][i]) * sc
            lo, hi = float(ens[f"{name}_min"][i]) * sc, float(ens[f"{name}_max"][i]) * sc
            cells.append(f"{fmt_number(m)} ± {fmt_number(sd, 2)} ({fmt_number(lo)}–{fmt_number(hi)})")
            pv = float(ens[f"paper_{name}"][i]) * sc if f"paper_{name}" in ens else math.nan
            cells.append(fmt_number(pv))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)
