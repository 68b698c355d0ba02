"""Compact run records: what a study keeps of each run, so that nothing is lost between sessions.

A study run (a ``cdem run`` file of tens to hundreds of MB) is reduced, once its fragments
are labelled, to a record of a few tens of kB (``cdem_kind`` ``run_record``):

* per fragment rule (dimension ``fragment_rule``): every per-velocity variable of the
  study summary of that one run (:func:`cdem.post.summary.build_summary`, so each value is
  the summary's own): D50 under both definitions (mass-median ``d50`` / ``d50_sieve``
  and the sieve analysis ``d50_lab``), the largest fragment, D_f, D_d, F_AT, F_AC, the
  fragment counts, the final energies over E0, the worst energy residual, the breakage
  index, the cost (steps, dt, wall time);
* the histories of the run at its output times (dimension ``time``): the six energies
  and the block kinetic energy, the energy residual, D_f and D_d;
* the run's resolved config, the code version, the record's keys (stage, setting,
  velocity, ...) and, for a run that diverged, ``diverged = 1`` and the message.

The records are committed as batches finish (``records/<study>/``); a workflow
reads the committed copy where there is one instead of scheduling the run again.
:func:`summary_from_records` rebuilds, from the records of one setting, the summary
dataset over impact velocity that the scoring code reads.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

from cdem.errors import CdemError
from cdem.variables import ENERGY_NAMES

KIND = "run_record"
#: Run histories kept at the output times.
HISTORIES = (*ENERGY_NAMES, "energy_residual", "fracture_degree", "damage_degree")
#: Run scalars kept beside the summary's: the rate law's peak-strength gains and the
#: cohesive-zone resolution (the refinement check of docs/paper_match.md, Amendment 2.3).
RUN_SCALARS = tuple(f"peak_{k}_gain_{s}" for k in ("tensile", "cohesion") for s in ("median", "mean", "p90")) + (
    "softened_tensile_fraction",
    "softened_cohesion_fraction",
    "cohesive_zone_length",
    "cohesive_zone_resolution",
    "element_length",
)
#: Summary variables not kept per record: the paper's own numbers (constants of the
#: summary) and the file names of a study directory.
_NOT_KEPT = ("run_file", "fragments_file", "paper_behaviour")


class RecordError(CdemError):
    """A record file that cannot be used (names the file)."""


def _keys_attrs(keys):
    return {
        f"record_{k}": (float(v) if isinstance(v, int | float) and not isinstance(v, bool) else str(v))
        for k, v in keys.items()
    }


def run_record(run_path, fragment_paths: dict, keys: dict, status: dict | None = None) -> xr.Dataset:
    """The record of one finished run.

    ``fragment_paths``: {fragment rule: fragments file of the run}; ``keys``: what
    identifies the run in its study (stored as ``record_<key>`` attributes);
    ``status``: the run's status dict (``diverged`` False here).
    """
    from cdem.io import open_cdem_dataset, provenance_attrs
    from cdem.post.summary import build_summary

    if status and status.get("diverged"):
        raise RecordError(f"{run_path}: the status says the run diverged, but the run file is complete")
    if not fragment_paths:
        raise RecordError(f"{run_path}: no fragments files given for the record")
    rules = list(fragment_paths)
    summaries = [build_summary([run_path], [fragment_paths[r]]) for r in rules]
    for rule, s in zip(rules, summaries):
        if s.attrs.get("fragment_rule", rule) != rule:
            raise RecordError(
                f"{fragment_paths[rule]}: fragments made with rule {s.attrs.get('fragment_rule')!r}, given as {rule!r}"
            )
    first = summaries[0]
    data = {}
    for name, var in first.data_vars.items():
        if not var.dims or var.dims[0] != "impact_velocity" or name.startswith("paper_") or name in _NOT_KEPT:
            continue
        stacked = np.stack([np.asarray(s[name].values)[0] for s in summaries])
        data[name] = xr.Variable(("fragment_rule", *var.dims[1:]), stacked, dict(var.attrs))
    run = open_cdem_dataset(run_path, "run")
    for name in RUN_SCALARS:  # NaN where a run file predates the variable
        var = run[name] if name in run.variables else None
        data[name] = xr.Variable(
            (),
            float(var.values) if var is not None else math.nan,
            dict(var.attrs) if var is not None else {"units": "1", "long_name": f"{name} (not in the run file)"},
        )
    for name in HISTORIES:
        var = run[name]
        data[f"{name}_history"] = xr.Variable(
            ("time",),
            np.asarray(var.values, np.float32),  # 7 digits are plenty for a history
            dict(units=var.attrs.get("units", "1"), long_name=f"{var.attrs.get('long_name', name)} (history)"),
        )
    coords = {
        "fragment_rule": xr.Variable(("fragment_rule",), np.array(rules, object), {"long_name": "fragment rule"}),
        "time": xr.Variable(
            ("time",),
            np.asarray(run["time"].values, float),
            {"units": "s", "long_name": "time since first contact (output times)"},
        ),
    }
    for dim in first.dims:
        if dim != "impact_velocity" and dim in first.coords:
            coords[dim] = first.coords[dim].variable
    cfg = json.loads(run.attrs["config"])  # the run's own (its summary's adds the rule)
    attrs = provenance_attrs(cfg, KIND)
    attrs.update(
        title="Compact record of one study run (cdem.studies.records)",
        impact_velocity=float(first["impact_velocity"].values[0]),
        diverged=0,
        message="",
        run_git_commit=str(run.attrs.get("git_commit", "")),
        run_cdem_version=str(run.attrs.get("cdem_version", "")),
        run_cdem_source_sha1=str(run.attrs.get("cdem_source_sha1", "")),
        **_keys_attrs(keys),
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


def diverged_record(keys: dict, velocity: float, status: dict, cfg=None) -> xr.Dataset:
    """The record of a run that diverged: no values, ``diverged = 1`` and the message."""
    from cdem.io import provenance_attrs

    attrs = provenance_attrs(cfg, KIND)
    attrs.update(
        title="Compact record of one study run that diverged (cdem.studies.records)",
        impact_velocity=float(velocity),
        diverged=1,
        message=str(status.get("message", "")),
        **_keys_attrs(keys),
    )
    return xr.Dataset(attrs=attrs)


def write_record(ds, path):
    """Write a record atomically as netCDF (the 64-bit-data classic format: a record of a
    few dozen variables is ~20 kB there, ~160 kB in netCDF-4/HDF5)."""
    from cdem.io import atomic_output

    with atomic_output(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF3_64BIT_DATA")
    return Path(path)


def read_record(path) -> xr.Dataset:
    from cdem.io import open_cdem_dataset

    return open_cdem_dataset(path, KIND)


def is_diverged(record) -> bool:
    return bool(int(record.attrs.get("diverged", 0)))


def status_of(record) -> dict:
    """The status dict of the record's run (the form of ``paper_match.run_status``)."""
    return dict(
        setting=str(record.attrs.get("record_setting", "")),
        velocity=float(record.attrs["impact_velocity"]),
        diverged=is_diverged(record),
        message=str(record.attrs.get("message", "")),
    )


def _parse(value):
    try:
        return json.loads(value)
    except ValueError:
        return value


def check_record(record, path, expect_sets=(), expect_keys=None):
    """Refuse a record that is not the run its place stands for (a kept copy made with
    another mesh or numerics, or moved): ``expect_sets``, the ``section.key=value``
    settings of its stage and setting, must all hold in the record's config, and
    ``expect_keys`` ({key: value}) must equal its ``record_<key>`` attributes (the
    velocity compared as a number).  The message names the file and the key."""
    from cdem.post.summary import _config, _flatten

    for key, want in (expect_keys or {}).items():
        have = record.attrs.get("impact_velocity" if key == "velocity" else f"record_{key}")
        same = (
            have is not None and abs(float(have) - float(want)) < 1e-6 if key == "velocity" else str(have) == str(want)
        )
        if not same:
            raise RecordError(
                f"{path}: a record of {key} {have!r}, expected {want!r} (a record kept in the wrong place?)"
            )
    if is_diverged(record) or not expect_sets:
        return
    flat = _flatten(_config(record, path))
    for item in expect_sets:
        key, _, value = item.partition("=")
        want, have = _parse(value), flat.get(key, "<missing>")
        if isinstance(want, int | float) and isinstance(have, int | float) and not isinstance(want, bool):
            same = float(want) == float(have)
        else:
            same = want == have
        if not same:
            raise RecordError(
                f"{path}: {key} = {have!r} in the record's run, but its stage sets {want!r}: the record is stale "
                "(made before the stage's settings changed); delete it to run it again"
            )


def check_reusable(record, path, expect_sets, expect_config=None):
    """Refuse an earlier stage's record as the run of a place with the settings
    ``expect_sets``: a diverged record (it keeps no config to compare), one whose run's
    config misses a setting (:func:`check_record`, naming the key), or, given the resolved
    config of the place's run (``expect_config``), one whose run's config differs from it
    in any key but the velocities and the post-processing keys (naming the keys)."""
    from cdem.post.summary import _config, _config_differences, run_config

    if is_diverged(record):
        raise RecordError(f"{path}: a diverged record keeps no config to compare: run the stage's own run")
    check_record(record, path, expect_sets)
    if expect_config is not None:
        diff = _config_differences(run_config(_config(record, path)), run_config(expect_config))
        if diff:
            raise RecordError(f"{path}: not the same run (the record's value vs the run's): " + "; ".join(diff))


def reusable(path, expect_sets, expect_config=None) -> bool:
    """Whether the kept record ``path`` of an earlier stage exists and passes
    :func:`check_reusable`."""
    if not Path(path).is_file():
        return False
    try:
        check_reusable(read_record(path), path, expect_sets, expect_config)
    except (CdemError, OSError):  # not the same run, or not a readable record; a bug's error goes through
        return False
    return True


def reused_record(record, path, stage, expect_sets) -> xr.Dataset:
    """An earlier stage's record (``path``) standing for the same run in ``stage``
    (:func:`check_reusable`), its ``record_stage`` set to ``stage`` and its origin kept in
    ``record_reused_from``.  Runs are deterministic for a config, so the run it records is
    the one the new place would make."""
    check_reusable(record, path, expect_sets)
    out = record.copy()
    out.attrs["record_reused_from"] = f"{record.attrs.get('record_stage', '?')}: {Path(path).as_posix()}"
    out.attrs["record_stage"] = str(stage)
    return out


def _n_tets(record):
    """The number of tets of a record's mesh (None for a record without it)."""
    return float(np.ravel(record["n_tets"].values)[0]) if "n_tets" in record else None


def summary_from_records(records, rule, paths=None) -> xr.Dataset | None:
    """The summary dataset over impact velocity (sorted) of one setting's records under
    one fragment rule; None when a run diverged.  Config keys added to cdem after a record
    was written are filled with their defaults, as :func:`cdem.post.summary.build_summary`
    does (named in ``config_filled_defaults``).  Raises :class:`RecordError` when two
    records share a velocity, a record lacks the rule, the records' configs differ in
    more than the velocity (and the post-processing keys, which leave the run as it is),
    or their meshes differ in size."""
    from cdem.io import provenance_attrs
    from cdem.post.summary import _config, _config_differences, run_config

    paths = list(paths) if paths is not None else [f"record {i}" for i in range(len(records))]
    if not records:
        raise RecordError("no records given")
    if any(is_diverged(r) for r in records):
        return None
    filled = set()
    configs = [_config(r, p, filled) for r, p in zip(records, paths)]
    velocities = [float(r.attrs["impact_velocity"]) for r in records]
    for i, v in enumerate(velocities):
        if any(abs(v - w) < 1e-6 for w in velocities[:i]):
            raise RecordError(f"{paths[i]}: a second record at {v:g} m/s")
    rows = []
    cfg0, n0 = configs[0], _n_tets(records[0])
    for path, r, cfg in zip(paths, records, configs):
        if rule not in list(r["fragment_rule"].values):
            raise RecordError(f"{path}: no values for fragment rule {rule!r} (has {list(r['fragment_rule'].values)})")
        # a post-processing key (the run's own fragment rule) does not change the run: a
        # record keeps both rules, and the summary takes ``rule`` below
        diff = _config_differences(run_config(cfg0), run_config(cfg))
        if diff:
            raise RecordError(f"{path}: config differs from {paths[0]} in more than the velocity: " + "; ".join(diff))
        n = _n_tets(r)
        if n is not None and n0 is not None and n != n0:
            raise RecordError(f"{path}: a run on {n:g} tets, {paths[0]} on {n0:g}: the same mesh expected")
        one = r.sel(fragment_rule=rule).drop_vars("fragment_rule")
        rows.append(one[[n for n in one.data_vars if "time" not in one[n].dims]])
    order = np.argsort(velocities)
    summary = xr.concat([rows[k] for k in order], dim="impact_velocity", data_vars="all", coords="minimal")
    summary = summary.assign_coords(
        impact_velocity=xr.Variable(
            ("impact_velocity",),
            np.array([velocities[k] for k in order]),
            {"units": "m s-1", "long_name": "impact velocity"},
        )
    )
    study_cfg = json.loads(json.dumps(cfg0))
    study_cfg.setdefault("numerics", {})["fragment_rule"] = rule
    if isinstance(study_cfg.get("scene"), dict):
        study_cfg["scene"]["velocities"] = [velocities[k] for k in order]
    summary.attrs = provenance_attrs(study_cfg, "summary")
    summary.attrs.update(title="Study summary rebuilt from run records (cdem.studies.records)", fragment_rule=rule)
    if filled:
        summary.attrs["config_filled_defaults"] = ", ".join(sorted(filled))
    return summary


def histories(records) -> dict:
    """{impact velocity: dataset with ``time``, ``fracture_degree``, ``damage_degree``} of the
    records (diverged ones left out), the form the held-out check H12 reads."""
    out = {}
    for r in records:
        if is_diverged(r):
            continue
        out[float(r.attrs["impact_velocity"])] = xr.Dataset(
            {q: ("time", np.asarray(r[f"{q}_history"].values)) for q in ("fracture_degree", "damage_degree")},
            coords={"time": r["time"].values},
        )
    return out


#: Record variables that measure the machine, not the run: reported, never compared.
COST = ("wall_time",)


def compare_records(a, b, path_a="a", path_b="b") -> dict:
    """Whether records ``a`` and ``b`` hold the same run, variable by variable.

    Runs are deterministic for a config, so a rerun of a kept run must give its record
    bit for bit: every data variable but the machine's cost (:data:`COST`) is compared
    exactly (NaN equal to NaN), and so are the fragment rules, the output times and the
    configs that make the run (:func:`cdem.post.summary.run_config`: not the velocity list,
    the workflow section or the post-processing keys).  Returns a dict: ``identical``,
    ``same_data`` (the run's data alone), ``variables`` (name, largest absolute difference, equal), ``only_in`` (variables one
    record lacks), ``config_differences`` and ``cost`` (the :data:`COST` values of both).
    """
    from cdem.post.summary import _config, _config_differences, run_config

    for rec, path in ((a, path_a), (b, path_b)):
        if is_diverged(rec):
            raise RecordError(f"{path}: a diverged record holds no run to compare")
    rules_a, rules_b = (list(map(str, r["fragment_rule"].values)) for r in (a, b))
    if rules_a != rules_b:
        raise RecordError(f"{path_a} has fragment rules {rules_a}, {path_b} {rules_b}: not comparable")
    names = [n for n in a.data_vars if n in b.data_vars and n not in COST]
    only_in = {path_a: sorted(set(a.data_vars) - set(b.data_vars)), path_b: sorted(set(b.data_vars) - set(a.data_vars))}
    variables = []
    for name in names:
        va, vb = np.asarray(a[name].values, float), np.asarray(b[name].values, float)
        if va.shape != vb.shape:
            variables.append(dict(name=name, max_abs_difference=math.inf, equal=False))
            continue
        diff = np.where(np.isnan(va) & np.isnan(vb), 0.0, np.abs(va - vb))  # NaN only where one is NaN
        worst = math.inf if np.isnan(diff).any() else float(diff.max(initial=0.0))
        variables.append(dict(name=name, max_abs_difference=worst, equal=worst == 0.0))
    same_times = a["time"].shape == b["time"].shape and bool(np.array_equal(a["time"].values, b["time"].values))
    config_differences = _config_differences(run_config(_config(a, path_a)), run_config(_config(b, path_b)))
    cost = {
        name: {p: float(np.ravel(r[name].values)[0]) for r, p in ((a, path_a), (b, path_b)) if name in r}
        for name in COST
    }
    same_data = same_times and all(v["equal"] for v in variables) and not any(only_in.values())
    return dict(
        identical=same_data and not config_differences,
        same_data=same_data,
        same_output_times=same_times,
        variables=variables,
        only_in=only_in,
        config_differences=config_differences,
        cost=cost,
    )
