"""The model study (``snakemake model_study``): model no more than a scene needs.

:func:`build_model_study` collects the variant runs of the model study (one piece of
the model switched, same meshes as the ensemble members) into a table over
``variant`` and ``seed``, with the paired change against the baseline run on the same
mesh and the ensemble's spread at that velocity.  The config is
``config/model_study.yaml``; the figure is drawn by
:func:`cdem.plot.studies.make_model_study_figures`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

from cdem.variables import ENERGY_FRACTIONS

from .ensemble import EnsembleInputError, check_seeds, check_sets, fmt_number, member_statistics, read_yaml


def load_model_study_config(path, ensemble_seeds):
    """Read config/model_study.yaml; returns dict(velocity, seeds, variants {name: [--set args]})."""
    from .common import validate_study_config

    data = read_yaml(path)
    validate_study_config(data, "model_study.schema.json", path, EnsembleInputError)  # keys, types, ranges
    velocity = data.get("velocity", 150)
    seeds = check_seeds(path, "seeds", data.get("seeds", list(ensemble_seeds)))
    missing = [s for s in seeds if s not in ensemble_seeds]
    if missing:
        raise EnsembleInputError(f"{path}: seeds {missing} are not ensemble members ({ensemble_seeds})")
    out = {name: check_sets(path, f"variants.{name}", sets) for name, sets in data["variants"].items()}
    snapshots = data.get("snapshots_us") or []
    return dict(velocity=float(velocity), seeds=seeds, variants=out, snapshots_us=[f"{float(t):g}" for t in snapshots])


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


#: Quantities of the model-study table (summary names; energies over E0).
MODEL_QUANTITIES = (
    "d50",
    "fracture_degree",
    "damage_degree",
    "mean_tensile_damage",
    "mean_shear_damage",
    "fragment_count",
    *ENERGY_FRACTIONS,
    "energy_residual_fraction",
    "wall_time",
)

CONTACT_QUANTITIES = (
    "count",
    "count_never_adjacent",
    "count_over_1pct",
    "count_over_10pct",
    "max_depth",
    "mean_depth",
    "max_depth_over_element",
    "volume_fraction",
    "volume_fraction_over_10pct",
    "relative_kinetic_energy_fraction",
)


def build_model_study(labels, run_paths, fragment_paths, contact_paths, ensemble_path=None):
    """Model-study dataset over (variant, seed).

    ``labels[i]`` is "VARIANT/SEED" of run i; "baseline/SEED" entries are the
    reference.  For each quantity Q: ``Q`` (variant, seed), ``Q_change`` (variant
    minus baseline on the same seed), ``Q_change_mean`` over seeds, and, from the
    ensemble at the study velocity, ``Q_ensemble_mean``/``_std``; plus the
    interpenetration diagnostics ``contact_*``.
    """
    from cdem.post.summary import build_summary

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
        settings.setdefault(
            name,
            dict(
                objective_stress=int(bool(num.get("objective_stress", True))),
                local_damping=float(num.get("local_damping", np.nan)),
                rate_exponent_tensile=float(mat.get("rate_exponent_tensile", np.nan)),
                rate_exponent_shear=float(mat.get("rate_exponent_shear", np.nan)),
            ),
        )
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
    attrs = {
        "cdem_kind": "model_study",
        "impact_velocity": velocity,
        "title": "Model study: what each piece of the model changes at the highest velocity",
    }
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
    coords = {
        "variant": xr.Variable(("variant",), np.array(variants, dtype=object)),
        "seed": xr.Variable(("seed",), np.asarray(seeds, np.int64)),
    }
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


_MD_QUANTITIES = (
    ("d50", "D50 (mm)", 1e3),
    ("fracture_degree", "D_f (%)", 100.0),
    ("damage_degree", "D_d (%)", 100.0),
    ("mean_tensile_damage", "F_AT", 1.0),
    ("mean_shear_damage", "F_AC", 1.0),
    ("kinetic_energy_fraction", "kinetic", 100.0),
    ("spring_fracture_energy_fraction", "fracture", 100.0),
    ("friction_energy_fraction", "friction", 100.0),
    ("damping_energy_fraction", "damping", 100.0),
    ("wall_friction_energy_fraction", "wall friction", 100.0),
    ("element_strain_energy_fraction", "element strain", 100.0),
    ("spring_strain_energy_fraction", "spring strain", 100.0),
    ("wall_time", "wall time (s)", 1.0),
)


def model_study_markdown(ms):
    """Two tables: mean over the meshes per variant, and the paired change over the ensemble std."""
    names = [str(v) for v in ms["variant"].values]
    head = "| quantity | " + " | ".join(names) + " | ensemble mean ± std |"
    sep = "| --- |" + " --- |" * (len(names) + 1)
    rows = [head, sep]
    for q, label, sc in _MD_QUANTITIES:
        if f"{q}_mean" not in ms:
            continue
        cells = [label] + [fmt_number(float(ms[f"{q}_mean"][i]) * sc) for i in range(len(names))]
        if f"{q}_ensemble_mean" in ms:
            cells.append(
                f"{fmt_number(float(ms[f'{q}_ensemble_mean']) * sc)} ± "
                f"{fmt_number(float(ms[f'{q}_ensemble_std']) * sc, 2)}"
            )
        else:
            cells.append("—")
        rows.append("| " + " | ".join(cells) + " |")
    rows += [
        "",
        "Paired change (variant − baseline on the same mesh, mean ± std over the meshes), "
        "in units of the ensemble std:",
        "",
        "| quantity | " + " | ".join(names[1:]) + " |",
        "| --- |" + " --- |" * (len(names) - 1),
    ]
    for q, label, sc in _MD_QUANTITIES:
        if f"{q}_ensemble_std" not in ms or q == "wall_time":
            continue
        sd = float(ms[f"{q}_ensemble_std"])
        cells = [label]
        for i in range(1, len(names)):
            c, cs = float(ms[f"{q}_change_mean"][i]), float(ms[f"{q}_change_std"][i])
            ratio = c / sd if sd > 0 else math.nan
            cells.append(f"{fmt_number(c * sc)} ± {fmt_number(cs * sc, 2)} (**{ratio:+.1f} σ**)")
        rows.append("| " + " | ".join(cells) + " |")
    rows += [
        "",
        "Interpenetration of blocks that were never face neighbours, at the end of the run (mean over the meshes):",
        "",
        "| variant | nodes inside | never adjacent | > 1 % of h | > 10 % of h | max depth (mm) | "
        "mean depth (µm) | max / h | volume involved (%) | volume, > 10 % of h (%) | rel. KE / E0 (%) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for i, name in enumerate(names):

        def c(q, sc=1.0, d=3, i=i):
            key = f"contact_{q}"
            return fmt_number(float(np.nanmean(ms[key].values[i])) * sc, d) if key in ms else "—"

        rows.append(
            f"| {name} | {c('count', d=4)} | {c('count_never_adjacent', d=4)} | "
            f"{c('count_over_1pct', d=4)} | {c('count_over_10pct', d=4)} | {c('max_depth', 1e3)} | "
            f"{c('mean_depth', 1e6)} | {c('max_depth_over_element')} | {c('volume_fraction', 100.0)} | "
            f"{c('volume_fraction_over_10pct', 100.0)} | {c('relative_kinetic_energy_fraction', 100.0)} |"
        )
    return "\n".join(rows)
