"""Accuracy check of the step-count options (``snakemake numerics_check``).

Does a cheaper time integration (fewer steps: the ``power`` critical step, a larger
factor, a netgen-optimised mesh, selective mass scaling) change the answers by more
than the mesh does?  Every (model, numerics) pair runs on the same set of
topology-different meshes; :func:`record` keeps the compact record of each run (a few
rows of CSV, committed under ``docs/numerics_check/records/`` as runs finish, so that a
fresh clone schedules only the runs not yet recorded), :func:`collect` stacks them, :func:`compare` tests the pre-registered criterion of
``config/numerics_check.yaml`` (the difference of ensemble means within the baseline
ensemble's standard deviation, or a floor) and :func:`verdict_markdown` writes the
result.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .ensemble import EnsembleInputError, read_yaml

#: Config keys of config/numerics_check.yaml.
KEYS = (
    "members",
    "velocities",
    "models",
    "numerics",
    "quantities",
    "fragment_rules",
    "max_energy_residual",
    "threads_per_run",
)
BASELINE = "baseline"
#: Per-run columns carried beside the compared quantities.
RUN_COLUMNS = ("n_steps", "time_step", "wall_time", "n_tets", "max_abs_energy_residual_fraction")


def load_numerics_check_config(path) -> dict:
    """Read and check ``config/numerics_check.yaml`` (the message names the bad key)."""
    cfg = read_yaml(path)
    missing = [k for k in KEYS if k not in cfg]
    unknown = [k for k in cfg if k not in KEYS]
    if missing or unknown:
        raise EnsembleInputError(
            f"{path}: " + "; ".join([f"missing key {k!r}" for k in missing] + [f"unknown key {k!r}" for k in unknown])
        )
    if BASELINE not in cfg["numerics"]:
        raise EnsembleInputError(f"{path}: numerics must contain {BASELINE!r} (today's numerics)")
    for section in ("models", "numerics"):
        for name, sets in cfg[section].items():
            if not isinstance(sets, dict) and sets is not None:
                raise EnsembleInputError(f"{path}: {section}.{name} must be a mapping of cdem settings")
            cfg[section][name] = dict(sets or {})
            for key in cfg[section][name]:
                if key.count(".") != 1:
                    raise EnsembleInputError(f"{path}: {section}.{name}: {key!r} is not section.key")
    if len(cfg["members"]) < 2:
        raise EnsembleInputError(f"{path}: members: at least two meshes are needed for a standard deviation")
    for q, floor in cfg["quantities"].items():
        if not (isinstance(floor, int | float) and floor >= 0):
            raise EnsembleInputError(f"{path}: quantities.{q} = {floor!r}: the floor must be a number >= 0")
    cfg["velocities"] = [float(v) for v in cfg["velocities"]]
    return cfg


def mesh_sets(cfg, numerics: str, member: int) -> dict:
    """The mesh settings of one (numerics, member): the member's and the numerics' mesh keys."""
    sets = {k: v for k, v in cfg["members"][member].items()}
    sets.update({k: v for k, v in cfg["numerics"][numerics].items() if k.startswith("mesh.")})
    return sets


def run_sets(cfg, model: str, numerics: str, member: int) -> dict:
    """Every cdem setting of one run: mesh keys, the numerics' and the model's keys."""
    sets = mesh_sets(cfg, numerics, member)
    sets.update(cfg["numerics"][numerics])
    sets.update(cfg["models"][model])
    return sets


def record(run_path, fragment_paths: dict, model: str, numerics: str, member: int, quantities) -> pd.DataFrame:
    """The compact record of one run: one row per fragment rule with the compared
    quantities and the run's cost (``fragment_paths``: rule -> fragments file).

    Built with :func:`cdem.post.summary.build_summary` of the one run, so each value is
    the summary's own; the run's code version goes into every row.
    """
    from cdem.post.summary import build_summary

    rows = []
    for rule, frag in fragment_paths.items():
        ds = build_summary([run_path], [frag])
        row = dict(
            model=model,
            numerics=numerics,
            member=int(member),
            fragment_rule=rule,
            velocity=float(ds["impact_velocity"].values[0]),
        )
        for name in (*quantities, *RUN_COLUMNS):
            row[name] = float(ds[name].values[0]) if name in ds.variables else math.nan
        row["code_version"] = ds.attrs.get("cdem_version", "") + "+" + ds.attrs.get("git_commit", "")
        rows.append(row)
    return pd.DataFrame(rows)


def collect(paths) -> pd.DataFrame:
    """The records (CSV files written by :func:`record`) stacked and sorted."""
    frames = [pd.read_csv(p) for p in paths]
    if not frames:
        raise EnsembleInputError("no numerics-check records given")
    return pd.concat(frames, ignore_index=True).sort_values(
        ["model", "numerics", "fragment_rule", "velocity", "member"]
    )


def compare(records: pd.DataFrame, cfg) -> pd.DataFrame:
    """Criterion 1 of the config: per (model, candidate, rule, velocity, quantity) the
    difference of the ensemble means against max(baseline std, floor)."""
    out = []
    keys = ["model", "fragment_rule", "velocity"]
    base = records[records.numerics == BASELINE]
    for cand in [n for n in cfg["numerics"] if n != BASELINE]:
        cand_rows = records[records.numerics == cand]
        for key, b in base.groupby(keys):
            c = cand_rows.set_index(keys).loc[[key]] if key in cand_rows.set_index(keys).index else None
            for q, floor in cfg["quantities"].items():
                bv = b[q].to_numpy(float)
                cv = c[q].to_numpy(float) if c is not None else np.array([])
                tol = max(float(np.std(bv, ddof=1)) if bv.size > 1 else math.nan, float(floor))
                diff = float(np.mean(cv) - np.mean(bv)) if cv.size and bv.size else math.nan
                out.append(
                    dict(
                        zip(keys, key),
                        candidate=cand,
                        quantity=q,
                        baseline_mean=float(np.mean(bv)),
                        baseline_std=float(np.std(bv, ddof=1)) if bv.size > 1 else math.nan,
                        candidate_mean=float(np.mean(cv)) if cv.size else math.nan,
                        candidate_std=float(np.std(cv, ddof=1)) if cv.size > 1 else math.nan,
                        members=int(min(bv.size, cv.size)),
                        difference=diff,
                        tolerance=tol,
                        passed=bool(math.isfinite(diff) and abs(diff) <= tol),
                    )
                )
    return pd.DataFrame(out)


def verdict(records: pd.DataFrame, comparison: pd.DataFrame, cfg) -> dict:
    """Criteria 1-3 per candidate: {candidate: {"passed": bool, "failures": [str, ...], ...}}."""
    expected = len(cfg["members"]) * len(cfg["velocities"]) * len(cfg["models"]) * len(cfg["fragment_rules"])
    result = {}
    for cand in [n for n in cfg["numerics"] if n != BASELINE]:
        failures = []
        comp = comparison[comparison.candidate == cand]
        for _, r in comp[~comp.passed].iterrows():
            failures.append(
                f"{r.model} {r.fragment_rule} {r.velocity:g} m/s {r.quantity}: difference {r.difference:.4g} "
                f"> tolerance {r.tolerance:.4g}"
            )
        for name in (BASELINE, cand):
            rows = records[records.numerics == name]
            if len(rows) < expected:
                failures.append(f"{name}: {len(rows)} of {expected} run records present (missing or diverged)")
            bad = rows[~(rows.max_abs_energy_residual_fraction.abs() <= cfg["max_energy_residual"])]
            for _, r in bad.iterrows():
                failures.append(
                    f"{name} {r.model} member {r.member} {r.velocity:g} m/s: |energy residual| "
                    f"{r.max_abs_energy_residual_fraction:.3g} of E0 > {cfg['max_energy_residual']}"
                )
        steps = records[records.numerics == cand].n_steps.mean()
        base_steps = records[records.numerics == BASELINE].n_steps.mean()
        result[cand] = dict(
            passed=not failures,
            failures=sorted(set(failures)),
            comparisons=int(len(comp)),
            comparisons_passed=int(comp.passed.sum()),
            mean_steps=float(steps),
            baseline_mean_steps=float(base_steps),
        )
    return result


def _fmt(x):
    return "nan" if not math.isfinite(x) else f"{x:.4g}"


def verdict_markdown(records: pd.DataFrame, comparison: pd.DataFrame, cfg) -> str:
    """The result as markdown: verdict per candidate, steps and wall time, the comparisons."""
    v = verdict(records, comparison, cfg)
    lines = ["# Numerics accuracy check: result", ""]
    lines += [
        f"{len(cfg['members'])} meshes x {len(cfg['velocities'])} velocities x {len(cfg['models'])} models per "
        f"numerics; criterion of config/numerics_check.yaml (|difference of means| <= max(baseline std, floor), "
        f"|energy residual| <= {cfg['max_energy_residual']} E0 in every run, no divergence).",
        "",
        "| numerics | settings | runs | mean steps | mean wall time per run (s) | comparisons passed | verdict |",
        "| --- | --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for name, sets in cfg["numerics"].items():
        rows = records[(records.numerics == name) & (records.fragment_rule == cfg["fragment_rules"][0])]
        settings = ", ".join(f"`{k}: {val}`" for k, val in sets.items()) or "today's"
        if name == BASELINE:
            verdict_text, passed = "reference", ""
        else:
            verdict_text = "**pass**" if v[name]["passed"] else "**fail**"
            passed = f"{v[name]['comparisons_passed']} / {v[name]['comparisons']}"
        lines.append(
            f"| {name} | {settings} | {len(rows)} | {rows.n_steps.mean():.0f} | {rows.wall_time.mean():.1f} | "
            f"{passed} | {verdict_text} |"
        )
    for cand, r in v.items():
        if r["failures"]:
            lines += ["", f"Failures of {cand}:", ""] + [f"- {f}" for f in r["failures"]]
    lines += [
        "",
        "## Comparisons (mean ± std over the members)",
        "",
        "| model | rule | v (m/s) | quantity | baseline | "
        + " | ".join(n for n in cfg["numerics"] if n != BASELINE)
        + " | tolerance |",
        "| --- | --- | ---: | --- | --- | " + " | ".join("---" for n in cfg["numerics"] if n != BASELINE) + " | ---: |",
    ]
    for key, g in comparison.groupby(["model", "fragment_rule", "velocity", "quantity"], sort=False):
        model, rule, vel, q = key
        first = g.iloc[0]
        cells = []
        for cand in [n for n in cfg["numerics"] if n != BASELINE]:
            r = g[g.candidate == cand]
            if len(r):
                r = r.iloc[0]
                mark = "" if r.passed else " ✗"
                cells.append(f"{_fmt(r.candidate_mean)} ± {_fmt(r.candidate_std)}{mark}")
            else:
                cells.append("–")
        lines.append(
            f"| {model} | {rule} | {vel:g} | {q} | {_fmt(first.baseline_mean)} ± {_fmt(first.baseline_std)} | "
            + " | ".join(cells)
            + f" | {_fmt(first.tolerance)} |"
        )
    return "\n".join(lines) + "\n"


def write_outputs(paths, cfg, records_csv, comparison_csv, markdown):
    """Collect the records, compare and write the three outputs (atomically)."""
    from cdem.io import write_text_atomic

    records = collect(paths)
    comparison = compare(records, cfg)
    write_text_atomic(records.to_csv(index=False, float_format="%.6g"), records_csv)
    write_text_atomic(comparison.to_csv(index=False, float_format="%.6g"), comparison_csv)
    write_text_atomic(verdict_markdown(records, comparison, cfg), markdown)
    return records, comparison
