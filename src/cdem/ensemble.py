"""Mesh ensembles and the model study (issue 4: scatter of the answer; model no more
than a scene needs).

* :func:`build_ensemble` stacks the per-member study summaries (``cdem summary``
  of one mesh seed over the velocities) into one dataset over ``seed`` and
  ``impact_velocity`` with the mean, sample standard deviation, minimum and
  maximum over the members of every summary quantity.
* :func:`build_model_study` collects the variant runs of the model study (one
  piece of the model switched, same meshes as the ensemble members) into a table
  over ``variant`` and ``seed``, with the paired change against the baseline run
  on the same mesh and the ensemble's spread at that velocity.
* Helpers the workflow rules call (``load_ensemble_config`` ...), kept here so
  the rule files hold rules only.

Command line (what the workflow's rules run)::

    python -m cdem.ensemble summary --members S1.nc S2.nc ... --seeds 1 2 ... -o ensemble.nc [--csv t.csv]
    python -m cdem.ensemble figures --ensemble ensemble.nc --outdir DIR
    python -m cdem.ensemble model-study --ensemble ensemble.nc --labels VARIANT/SEED ... \\
        --runs ... --fragments ... --contacts ... -o model_study.nc --csv t.csv --outdir DIR
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import xarray as xr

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
    "kinetic_energy_fraction",
    "element_strain_energy_fraction",
    "spring_strain_energy_fraction",
    "spring_fracture_energy_fraction",
    "friction_energy_fraction",
    "damping_energy_fraction",
    "wall_strain_energy_fraction",
    "wall_friction_energy_fraction",
    "wall_time",
)
STATISTICS = ("mean", "std", "min", "max")


class EnsembleInputError(ValueError):
    """A bad ensemble/model-study config or input file (the message names it)."""


# ---------------------------------------------------------------------------
# Workflow helpers
# ---------------------------------------------------------------------------
def _read_yaml(path):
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


def _check_sets(path, key, sets):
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


def _check_seeds(path, key, seeds):
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise EnsembleInputError(f"{path}: {key} = {seeds!r}: must be a non-empty list of integers >= 0")
    if len(set(seeds)) != len(seeds):
        raise EnsembleInputError(f"{path}: {key} = {seeds!r}: seeds repeat")
    return [int(s) for s in seeds]


def load_ensemble_config(path, study_velocities):
    """Read config/ensemble.yaml; returns dict(seeds, velocities, set (list of --set args), spread)."""
    data = _read_yaml(path)
    unknown = set(data) - {"seeds", "velocities", "set", "spread"}
    if unknown:
        raise EnsembleInputError(f"{path}: unknown keys {sorted(unknown)}")
    seeds = _check_seeds(path, "seeds", data.get("seeds", [1, 2, 3, 4, 5]))
    velocities = data.get("velocities") or list(study_velocities)
    if not all(isinstance(v, (int, float)) and v > 0 for v in velocities):
        raise EnsembleInputError(f"{path}: velocities = {velocities!r}: must be numbers > 0")
    outside = [v for v in velocities if not any(abs(v - w) < 1e-9 for w in study_velocities)]
    if outside:
        raise EnsembleInputError(f"{path}: velocities {outside} are not in the study's scene.velocities "
                                 f"{list(study_velocities)} (the runs reuse the study's per-velocity config)")
    spread = data.get("spread", 1.0)
    if not isinstance(spread, (int, float)) or not spread > 0:
        raise EnsembleInputError(f"{path}: spread = {spread!r}: must be a number > 0")
    return dict(seeds=seeds, velocities=[float(v) for v in velocities],
                set=_check_sets(path, "set", data.get("set")), spread=float(spread))


def load_model_study_config(path, ensemble_seeds):
    """Read config/model_study.yaml; returns dict(velocity, seeds, variants {name: [--set args]})."""
    data = _read_yaml(path)
    unknown = set(data) - {"velocity", "seeds", "variants", "snapshots_us"}
    if unknown:
        raise EnsembleInputError(f"{path}: unknown keys {sorted(unknown)}")
    velocity = data.get("velocity", 150)
    if not isinstance(velocity, (int, float)) or not velocity > 0:
        raise EnsembleInputError(f"{path}: velocity = {velocity!r}: must be a number > 0")
    seeds = _check_seeds(path, "seeds", data.get("seeds", list(ensemble_seeds)))
    missing = [s for s in seeds if s not in ensemble_seeds]
    if missing:
        raise EnsembleInputError(f"{path}: seeds {missing} are not ensemble members ({ensemble_seeds})")
    variants = data.get("variants") or {}
    if not isinstance(variants, dict) or not variants:
        raise EnsembleInputError(f"{path}: variants must be a non-empty mapping name: {{section.key: value}}")
    out = {}
    for name, sets in variants.items():
        if not isinstance(name, str) or not name or name == "baseline" or "/" in name:
            raise EnsembleInputError(f"{path}: variant name {name!r}: must be a non-empty string without '/', not 'baseline'")
        out[name] = _check_sets(path, f"variants.{name}", sets)
    snapshots = data.get("snapshots_us") or []
    if not isinstance(snapshots, list) or not all(isinstance(t, (int, float)) and t > 0 for t in snapshots):
        raise EnsembleInputError(f"{path}: snapshots_us = {snapshots!r}: must be a list of durations > 0 (us)")
    return dict(velocity=float(velocity), seeds=seeds, variants=out,
                snapshots_us=[f"{float(t):g}" for t in snapshots])


def contacts_table(paths, out_csv):
    """CSV of interpenetration diagnostics (one JSON per run) against the run's end time."""
    import pandas as pd

    rows = []
    for p in paths:
        c = json.loads(Path(p).read_text())
        c["file"] = str(p)
        rows.append(c)
    df = pd.DataFrame(rows).sort_values("final_time")
    df.to_csv(out_csv, index=False, float_format="%.6g")
    return df


def set_args(overrides):
    """Shell fragment ``--set 'k=v' ...`` of a list of overrides (single-quoted)."""
    return " ".join("--set '" + o.replace("'", "'\\''") + "'" for o in overrides)


def _fill_defaults(cfg, defaults):
    """cfg with the keys it lacks taken from `defaults` (recursively); returns (new cfg, filled keys)."""
    out, filled = json.loads(json.dumps(cfg)), []
    for section, values in defaults.items():
        if not isinstance(values, dict):
            continue
        have = out.setdefault(section, {})
        if not isinstance(have, dict):
            continue
        for key, value in values.items():
            if key not in have:
                have[key] = json.loads(json.dumps(value))
                filled.append(f"{section}.{key}")
    return out, filled


def write_member_summary(run_paths, fragment_paths, out_path):
    """``cdem summary`` of one ensemble member, tolerant of config keys added to cdem later.

    A run written before a config key existed lacks it in its ``config``
    attribute; such a key is filled with cdem's default (which is what the older
    code did) before the runs are compared.  If any run needed it, the summary is
    built from copies of the files whose ``config`` attribute is the filled one
    (data untouched), and the summary's ``config_filled_defaults`` attribute names
    the keys and files.  Any other config difference is still an error.
    """
    import os
    import shutil
    import tempfile

    import netCDF4

    import cdem.config
    from cdem.summary import write_summary

    notes = []
    fixed = {}
    for path in list(run_paths) + list(fragment_paths):
        with netCDF4.Dataset(path) as nc:
            text = nc.getncattr("config") if "config" in nc.ncattrs() else None
        if text is None:
            continue
        cfg, filled = _fill_defaults(json.loads(text), cdem.config.DEFAULTS)
        if filled:
            fixed[path] = cdem.config.config_json(cfg)
            notes.append(f"{os.path.basename(os.path.dirname(path))}/{os.path.basename(path)}: {', '.join(filled)}")
    if not fixed:
        write_summary(run_paths, fragment_paths, out_path)
        return
    with tempfile.TemporaryDirectory(prefix="cdem-member-") as tmp:
        def copy(paths, sub):
            out = []
            os.makedirs(os.path.join(tmp, sub), exist_ok=True)
            for path in paths:
                if path in fixed:
                    dst = os.path.join(tmp, sub, os.path.basename(path))
                    shutil.copyfile(path, dst)
                    with netCDF4.Dataset(dst, "a") as nc:
                        nc.setncattr("config", fixed[path])
                    out.append(dst)
                else:
                    out.append(path)
            return out
        write_summary(copy(run_paths, "runs"), copy(fragment_paths, "fragments"), out_path)
    with netCDF4.Dataset(out_path, "a") as nc:
        nc.setncattr("config_filled_defaults", "; ".join(notes))
    print("filled config defaults (keys added to cdem after these files were written): "
          + "; ".join(notes), file=sys.stderr)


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
    for path, seed in zip(member_paths, seeds):
        ds = open_cdem_dataset(path, "summary")
        v = np.asarray(ds["impact_velocity"].values, float)
        if velocities is None:
            velocities, first = v, ds
        elif v.shape != velocities.shape or not np.allclose(v, velocities):
            raise EnsembleInputError(f"{path}: velocities {v.tolist()} differ from the first member's {velocities.tolist()}")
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
        "seed": xr.Variable(("seed",), np.asarray(seeds, np.int64), {"long_name": "mesh seed (mesh.seed) of the member"}),
        "impact_velocity": first["impact_velocity"].variable.copy(),
    }
    cfg = json.loads(first.attrs.get("config", "{}") or "{}")
    attrs = provenance_attrs(cfg, kind="ensemble") if cfg else {"cdem_kind": "ensemble"}
    attrs.update(
        title="CDEM impact crushing of a brittle sphere: mesh ensemble",
        comment=("Members differ only by mesh.seed (random rotation and interior node "
                 "perturbation). *_std: sample std over the members; bands in the ensemble "
                 f"figures: mean +- {spread:g} std."),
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
        for name in ("d50", "fracture_degree", "damage_degree", "mean_tensile_damage",
                     "mean_shear_damage", "fragment_count", "friction_energy_fraction",
                     "damping_energy_fraction", "spring_fracture_energy_fraction",
                     "kinetic_energy_fraction"):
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


# ---------------------------------------------------------------------------
# Model study
# ---------------------------------------------------------------------------
#: Quantities of the model-study table (summary names; energies over E0).
MODEL_QUANTITIES = (
    "d50",
    "fracture_degree",
    "damage_degree",
    "mean_tensile_damage",
    "mean_shear_damage",
    "fragment_count",
    "kinetic_energy_fraction",
    "element_strain_energy_fraction",
    "spring_strain_energy_fraction",
    "spring_fracture_energy_fraction",
    "friction_energy_fraction",
    "damping_energy_fraction",
    "wall_strain_energy_fraction",
    "wall_friction_energy_fraction",
    "energy_residual_fraction",
    "wall_time",
)
CONTACT_QUANTITIES = ("count", "count_never_adjacent", "count_over_1pct", "count_over_10pct",
                      "max_depth", "mean_depth", "max_depth_over_element", "volume_fraction",
                      "volume_fraction_over_10pct", "relative_kinetic_energy_fraction")


def build_model_study(labels, run_paths, fragment_paths, contact_paths, ensemble_path=None):
    """Model-study dataset over (variant, seed).

    ``labels[i]`` is "VARIANT/SEED" of run i; "baseline/SEED" entries are the
    reference.  For each quantity Q: ``Q`` (variant, seed), ``Q_change`` (variant
    minus baseline on the same seed), ``Q_change_mean`` over seeds, and, from the
    ensemble at the study velocity, ``Q_ensemble_mean``/``_std``; plus the
    interpenetration diagnostics ``contact_*``.
    """
    from cdem.summary import build_summary

    n = len(labels)
    if not (n and len(run_paths) == n and len(fragment_paths) == n and len(contact_paths) == n):
        raise EnsembleInputError("give one run, fragments and contacts file per label, in the same order")
    parsed = []
    for lab in labels:
        if "/" not in lab:
            raise EnsembleInputError(f"label {lab!r}: must be VARIANT/SEED")
        name, seed = lab.rsplit("/", 1)
        parsed.append((name, int(seed)))
    variants = list(dict.fromkeys(v for v, _ in parsed))
    if "baseline" not in variants:
        raise EnsembleInputError("no baseline/SEED entries")
    variants = ["baseline"] + [v for v in variants if v != "baseline"]
    seeds = sorted({s for _, s in parsed})
    shape = (len(variants), len(seeds))
    table = {q: np.full(shape, np.nan) for q in MODEL_QUANTITIES}
    contacts = {q: np.full(shape, np.nan) for q in CONTACT_QUANTITIES}
    velocity = None
    settings = {}
    for (name, seed), rp, fp, cp in zip(parsed, run_paths, fragment_paths, contact_paths):
        i, j = variants.index(name), seeds.index(seed)
        s = build_summary([rp], [fp])
        velocity = float(s["impact_velocity"].values[0])
        for q in MODEL_QUANTITIES:
            if q in s:
                table[q][i, j] = float(s[q].values[0])
        c = json.loads(Path(cp).read_text())
        for q in CONTACT_QUANTITIES:
            contacts[q][i, j] = float(c.get(q, np.nan))
        cfg = json.loads(s.attrs.get("config", "{}") or "{}")
        num, mat = cfg.get("numerics", {}), cfg.get("material", {})
        settings.setdefault(name, dict(objective_stress=int(bool(num.get("objective_stress", True))),
                                       local_damping=float(num.get("local_damping", np.nan)),
                                       rate_exponent_tensile=float(mat.get("rate_exponent_tensile", np.nan)),
                                       rate_exponent_shear=float(mat.get("rate_exponent_shear", np.nan))))
    dims = ("variant", "seed")
    data = {}
    for q in MODEL_QUANTITIES:
        vals = table[q]
        data[q] = xr.Variable(dims, vals)
        change = vals - vals[0:1, :]
        data[f"{q}_change"] = xr.Variable(dims, change, {"long_name": f"{q}: variant minus baseline on the same mesh"})
        st = member_statistics(vals, axis=1)
        data[f"{q}_mean"] = xr.Variable(("variant",), st["mean"])
        data[f"{q}_change_mean"] = xr.Variable(("variant",), member_statistics(change, axis=1)["mean"])
        data[f"{q}_change_std"] = xr.Variable(("variant",), member_statistics(change, axis=1)["std"])
    for q in CONTACT_QUANTITIES:
        data[f"contact_{q}"] = xr.Variable(dims, contacts[q])
    for key in ("objective_stress", "local_damping", "rate_exponent_tensile", "rate_exponent_shear"):
        data[key] = xr.Variable(("variant",), np.array([settings[v][key] for v in variants]))
    attrs = {"cdem_kind": "model_study", "impact_velocity": velocity,
             "title": "Model study: what each piece of the model changes at the highest velocity"}
    if ensemble_path:
        ens = xr.open_dataset(ensemble_path)
        k = int(np.argmin(np.abs(ens["impact_velocity"].values - velocity)))
        if abs(float(ens["impact_velocity"].values[k]) - velocity) > 1e-6:
            raise EnsembleInputError(f"{ensemble_path}: no ensemble at {velocity:g} m/s")
        for q in MODEL_QUANTITIES:
            if f"{q}_mean" in ens:
                data[f"{q}_ensemble_mean"] = xr.Variable((), float(ens[f"{q}_mean"].values[k]))
                data[f"{q}_ensemble_std"] = xr.Variable((), float(ens[f"{q}_std"].values[k]))
        attrs["ensemble_members"] = int(ens.sizes["seed"])
        ens.close()
    coords = {"variant": xr.Variable(("variant",), np.array(variants, dtype=object)),
              "seed": xr.Variable(("seed",), np.asarray(seeds, np.int64))}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def model_study_table(ms):
    """One row per variant: mean over seeds, mean paired change, and its ratio to the ensemble std."""
    import pandas as pd

    rows = []
    for i, v in enumerate(ms["variant"].values):
        row = {"variant": str(v), "seeds": int(np.isfinite(ms["d50"].values[i]).sum())}
        for q in MODEL_QUANTITIES:
            row[q] = float(ms[f"{q}_mean"].values[i])
            row[f"{q}_change"] = float(ms[f"{q}_change_mean"].values[i])
            if f"{q}_ensemble_std" in ms:
                sd = float(ms[f"{q}_ensemble_std"].values)
                row[f"{q}_change_over_std"] = row[f"{q}_change"] / sd if sd > 0 else math.nan
        for q in CONTACT_QUANTITIES:
            row[f"contact_{q}"] = float(np.nanmean(ms[f"contact_{q}"].values[i]))
        rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------
# Markdown tables (docs/model_needs.md is written from these)
# ---------------------------------------------------------------------------
def _fmt(x, digits=3):
    return "—" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def ensemble_markdown(ens):
    """Mean ± std (min–max) of D50, D_f, D_d, F_AT, F_AC per velocity, paper values beside."""
    rows = ["| v (m/s) | D50 (mm) | paper | D_f (%) | paper | D_d (%) | paper | F_AT | paper | F_AC | paper |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    spec = (("d50", 1e3), ("fracture_degree", 100.0), ("damage_degree", 100.0),
            ("mean_tensile_damage", 1.0), ("mean_shear_damage", 1.0))
    for i, v in enumerate(ens["impact_velocity"].values):
        cells = [f"{v:g}"]
        for name, sc in spec:
            m, sd = float(ens[f"{name}_mean"][i]) * sc, float(ens[f"{name}_std"][i]) * sc
            lo, hi = float(ens[f"{name}_min"][i]) * sc, float(ens[f"{name}_max"][i]) * sc
            cells.append(f"{_fmt(m)} ± {_fmt(sd, 2)} ({_fmt(lo)}–{_fmt(hi)})")
            pv = float(ens[f"paper_{name}"][i]) * sc if f"paper_{name}" in ens else math.nan
            cells.append(_fmt(pv))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


_MD_QUANTITIES = (("d50", "D50 (mm)", 1e3), ("fracture_degree", "D_f (%)", 100.0),
                  ("damage_degree", "D_d (%)", 100.0), ("mean_tensile_damage", "F_AT", 1.0),
                  ("mean_shear_damage", "F_AC", 1.0),
                  ("kinetic_energy_fraction", "kinetic", 100.0),
                  ("spring_fracture_energy_fraction", "fracture", 100.0),
                  ("friction_energy_fraction", "friction", 100.0),
                  ("damping_energy_fraction", "damping", 100.0),
                  ("wall_friction_energy_fraction", "wall friction", 100.0),
                  ("element_strain_energy_fraction", "element strain", 100.0),
                  ("spring_strain_energy_fraction", "spring strain", 100.0),
                  ("wall_time", "wall time (s)", 1.0))


def model_study_markdown(ms):
    """Two tables: mean over the meshes per variant, and the paired change over the ensemble std."""
    names = [str(v) for v in ms["variant"].values]
    head = "| quantity | " + " | ".join(names) + " | ensemble mean ± std |"
    sep = "| --- |" + " --- |" * (len(names) + 1)
    rows = [head, sep]
    for q, label, sc in _MD_QUANTITIES:
        if f"{q}_mean" not in ms:
            continue
        cells = [label] + [_fmt(float(ms[f"{q}_mean"][i]) * sc) for i in range(len(names))]
        if f"{q}_ensemble_mean" in ms:
            cells.append(f"{_fmt(float(ms[f'{q}_ensemble_mean']) * sc)} ± "
                         f"{_fmt(float(ms[f'{q}_ensemble_std']) * sc, 2)}")
        else:
            cells.append("—")
        rows.append("| " + " | ".join(cells) + " |")
    rows += ["", "Paired change (variant − baseline on the same mesh, mean ± std over the meshes), "
             "in units of the ensemble std:", "",
             "| quantity | " + " | ".join(names[1:]) + " |", "| --- |" + " --- |" * (len(names) - 1)]
    for q, label, sc in _MD_QUANTITIES:
        if f"{q}_ensemble_std" not in ms or q == "wall_time":
            continue
        sd = float(ms[f"{q}_ensemble_std"])
        cells = [label]
        for i in range(1, len(names)):
            c, cs = float(ms[f"{q}_change_mean"][i]), float(ms[f"{q}_change_std"][i])
            ratio = c / sd if sd > 0 else math.nan
            cells.append(f"{_fmt(c * sc)} ± {_fmt(cs * sc, 2)} (**{ratio:+.1f} σ**)")
        rows.append("| " + " | ".join(cells) + " |")
    rows += ["", "Interpenetration of blocks that were never face neighbours, at the end of the run "
             "(mean over the meshes):", "",
             "| variant | nodes inside | never adjacent | > 1 % of h | > 10 % of h | max depth (mm) | "
             "mean depth (µm) | max / h | volume involved (%) | volume, > 10 % of h (%) | rel. KE / E0 (%) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for i, name in enumerate(names):
        def c(q, sc=1.0, d=3):
            key = f"contact_{q}"
            return _fmt(float(np.nanmean(ms[key].values[i])) * sc, d) if key in ms else "—"
        rows.append(f"| {name} | {c('count', d=4)} | {c('count_never_adjacent', d=4)} | "
                    f"{c('count_over_1pct', d=4)} | {c('count_over_10pct', d=4)} | {c('max_depth', 1e3)} | "
                    f"{c('mean_depth', 1e6)} | {c('max_depth_over_element')} | {c('volume_fraction', 100.0)} | "
                    f"{c('volume_fraction_over_10pct', 100.0)} | {c('relative_kinetic_energy_fraction', 100.0)} |")
    return "\n".join(rows)


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------
def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m cdem.ensemble", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("member-summary", help="cdem summary of one member (fills config keys added later)")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="+", required=True)
    p.add_argument("-o", "--output", required=True)
    p = sub.add_parser("summary", help="ensemble dataset from per-member summaries")
    p.add_argument("--members", nargs="+", required=True)
    p.add_argument("--seeds", nargs="+", type=int, required=True)
    p.add_argument("--spread", type=float, default=1.0)
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--csv")
    p = sub.add_parser("figures", help="Figs. 7, 10, 11 with ensemble bands")
    p.add_argument("--ensemble", required=True)
    p.add_argument("--outdir", required=True)
    p = sub.add_parser("model-study", help="model-study table and figure")
    p.add_argument("--labels", nargs="+", required=True)
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="+", required=True)
    p.add_argument("--contacts", nargs="+", required=True)
    p.add_argument("--ensemble")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--csv")
    p.add_argument("--outdir")
    p = sub.add_parser("contacts-table", help="CSV of interpenetration JSONs vs end time")
    p.add_argument("contacts", nargs="+")
    p.add_argument("-o", "--output", required=True)
    p = sub.add_parser("report", help="markdown tables of an ensemble and/or model study")
    p.add_argument("--ensemble")
    p.add_argument("--model-study")
    args = parser.parse_args(argv)
    try:
        if args.command == "member-summary":
            write_member_summary(args.runs, args.fragments, args.output)
            print(f"wrote {args.output}", file=sys.stderr)
        elif args.command == "summary":
            ens = write_ensemble(args.members, args.seeds, args.output, args.csv, args.spread)
            print(ensemble_table(ens).to_string(), file=sys.stderr)
        elif args.command == "contacts-table":
            print(contacts_table(args.contacts, args.output).to_string(), file=sys.stderr)
        elif args.command == "report":
            if args.ensemble:
                print(ensemble_markdown(xr.load_dataset(args.ensemble)))
            if args.model_study:
                print(model_study_markdown(xr.load_dataset(args.model_study)))
        elif args.command == "figures":
            from cdem.figures import make_ensemble_figures

            for path in make_ensemble_figures(args.ensemble, args.outdir):
                print(f"wrote {path}", file=sys.stderr)
        else:
            from cdem.io import write_netcdf_atomic

            ms = build_model_study(args.labels, args.runs, args.fragments, args.contacts, args.ensemble)
            write_netcdf_atomic(ms, args.output)
            if args.csv:
                model_study_table(ms).to_csv(args.csv, index=False, float_format="%.6g")
            if args.outdir:
                from cdem.figures import make_model_study_figures

                for path in make_model_study_figures(args.output, args.outdir):
                    print(f"wrote {path}", file=sys.stderr)
            print(model_study_table(ms).T.to_string(), file=sys.stderr)
    except (EnsembleInputError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
