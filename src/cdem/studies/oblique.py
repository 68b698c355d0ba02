"""The oblique-impact series' config (``config/oblique.yaml``; workflow/rules/oblique.smk,
docs/oblique.md): the angles from the plane's normal, the speeds, and the overrides of
every run, checked against ``oblique.schema.json`` and against the study it extends."""

from __future__ import annotations

from .common import label, validate_study_config
from .ensemble import EnsembleInputError, check_sets, read_yaml, study_velocities_of


def load_oblique_config(path, study_velocities) -> dict:
    """Read config/oblique.yaml: dict(angles {label: deg}, velocities, set (--set args))."""
    data = read_yaml(path)
    validate_study_config(data, "oblique.schema.json", path, EnsembleInputError)  # keys, types, ranges
    angles = data.get("angles", [30, 60])
    labels = [label(a) for a in angles]
    if len(set(labels)) != len(labels):
        raise EnsembleInputError(f"{path}: angles = {angles!r}: angles repeat")
    velocities = study_velocities_of(
        path, data.get("velocities"), study_velocities,
        "the runs reuse the study's per-velocity config and are drawn against its normal runs",
    )  # fmt: skip
    overrides = check_sets(path, "set", data.get("set"))
    return dict(angles={label(a): float(a) for a in angles}, velocities=[float(v) for v in velocities], set=overrides)
