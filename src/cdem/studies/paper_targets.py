"""The paper's statements against the adopted model at the paper mesh, as an ensemble.

The identification study's issue ends on one table ("done when"): each statement of the
paper with a target, measured on the ensemble mean of the S2 members' runs of the adopted
model (the S2 winner, now the package default) at all six velocities.  Its targets are
not the pre-registered H1–H12 (docs/paper_match.md §2): they are the issue's, with
tighter bands for D_f, D_d (±20 % relative) and F_AT, F_AC (±0.1 absolute), and the 75 m/s
reading of §4.1 as "largest fragment ≥ 50 %".  Nothing here selects anything; the report
is derived from the kept run records like the held-out report, and shows each target on
the mean, on how many members, with the members' mean ± std and range beside it.
"""

from __future__ import annotations

import json
import math

import numpy as np

from cdem.errors import CdemError
from cdem.paper import paper_value

from .held_out import _json_safe
from .held_out import _spread as _spread_of
from .paper_match import d50_falls_at_a_slowing_rate, energy_order, ensemble_mean_summary, value_at

#: Per-velocity quantities of the README table: (summary name, label, scale, unit).
QUANTITIES = (
    ("d50", "D50", 1e3, "mm"),
    ("largest_fragment_mass_fraction", "largest fragment", 100.0, "%"),
    ("fracture_degree", "D_f", 100.0, "%"),
    ("damage_degree", "D_d", 100.0, "%"),
    ("mean_tensile_damage", "F_AT", 1.0, ""),
    ("mean_shear_damage", "F_AC", 1.0, ""),
)


def _scalar(quantity, velocity, test):
    """A check of one summary value: ``test`` on ``quantity`` at ``velocity``."""

    def check(s):
        x = value_at(s, quantity, velocity)
        return x, None if not math.isfinite(x) else bool(test(x))

    return check


def _tensile_dominates(s):
    """F_AT > F_AC at every velocity of the summary: the smallest F_AT − F_AC."""
    fat, fac = (np.asarray(s[q].values, float) for q in ("mean_tensile_damage", "mean_shear_damage"))
    gap = fat - fac
    if gap.size < 6 or not np.all(np.isfinite(gap)):
        return float(np.min(gap)) if gap.size else math.nan, None
    return float(np.min(gap)), bool(np.all(gap > 0))


def _fig12(s):
    """Fig. 12's order (:func:`energy_order`, H11's parts) with the issue's "damping above
    fracture energy at 150 m/s" in place of H11's rising excess; all five velocities ≥ 50 m/s."""
    order = energy_order(s)
    if len(order["velocities"]) < 5 or not order["evaluable"]:
        return {}, None
    parts = dict(
        friction_largest=order["friction_largest"],
        damping_above_fracture_150=bool(order["damping_minus_fracture"][-1] > 0),
        kinetic_next=order["kinetic_next"],
        strain_small=order["elastic_small"],
    )
    return parts, bool(all(parts.values()))


def _band(quantity, velocity, paper, half_width, relative):
    width = half_width * paper if relative else half_width
    return _scalar(quantity, velocity, lambda x: abs(x - paper) <= width)


def _at_least(quantity, velocity, bound):
    return _scalar(quantity, velocity, lambda x: x >= bound)


def _at_most(quantity, velocity, bound):
    return _scalar(quantity, velocity, lambda x: x <= bound)


_LARGEST = "largest_fragment_mass_fraction"
# the paper's numbers as its text gives them (cdem.paper), for the statements' labels
_D50_100, _D50_150 = (f"{1e3 * paper_value('d50', v):.2f}" for v in (100.0, 150.0))
_DF_150 = f"{100 * paper_value('fracture_degree', 150.0):.2f}"
_DD_150 = f"{100 * paper_value('damage_degree', 150.0):.2f}"
_FAT_150 = f"{paper_value('mean_tensile_damage', 150.0):.2f}"
_FAC_150 = f"{paper_value('mean_shear_damage', 150.0):.2f}"
_ORDER = "friction largest; damping above fracture energy at 150 m/s; residual kinetic next; strain energies ≤ 1 % E0"

#: The issue's "done when" rows: (statement, [(criterion id, label, check, scale, unit)]).
#: A check maps a summary to (value, pass or None when it cannot be evaluated).
# fmt: off
TARGETS = (
    ("25 m/s rebound", (
        ("largest(25)", "largest fragment ≥ 99 %", _at_least(_LARGEST, 25.0, 0.99), 100, "%"),
        ("D_f(25)", "D_f ≤ 0.5 %", _at_most("fracture_degree", 25.0, 0.005), 100, "%"),
        ("F_AT(25)", "F_AT ≤ 0.1", _at_most("mean_tensile_damage", 25.0, 0.1), 1, ""),
        ("F_AC(25)", "F_AC ≤ 0.1", _at_most("mean_shear_damage", 25.0, 0.1), 1, ""),
    )),
    ("50 m/s rebound with local cracks", (
        ("largest(50)", "largest fragment ≥ 90 %", _at_least(_LARGEST, 50.0, 0.90), 100, "%"),
    )),
    ("≤ 75 m/s no through-going cracks", (
        ("largest(75)", "largest fragment ≥ 50 %", _at_least(_LARGEST, 75.0, 0.50), 100, "%"),
    )),
    (f"D50 {_D50_100} mm at 100, {_D50_150} mm at 150 m/s (mass-median)", (
        ("D50(100)", f"{_D50_100} mm ± 25 %", _band("d50", 100.0, paper_value("d50", 100.0), 0.25, True), 1e3, "mm"),
        ("D50(150)", f"{_D50_150} mm ± 25 %", _band("d50", 150.0, paper_value("d50", 150.0), 0.25, True), 1e3, "mm"),
        ("D50(100, 125, 150)", "falls at a slowing rate", d50_falls_at_a_slowing_rate, 1e3, "mm"),
    )),
    (f"D_f {_DF_150} %, D_d {_DD_150} % at 150 m/s", (
        ("D_f(150)", f"{_DF_150} % ± 20 % (relative)", _band("fracture_degree", 150.0, paper_value("fracture_degree", 150.0), 0.20, True), 100, "%"),
        ("D_d(150)", f"{_DD_150} % ± 20 % (relative)", _band("damage_degree", 150.0, paper_value("damage_degree", 150.0), 0.20, True), 100, "%"),
    )),
    (f"F_AT {_FAT_150}, F_AC {_FAC_150} at 150 m/s; tensile dominates", (
        ("F_AT(150)", f"{_FAT_150} ± 0.1", _band("mean_tensile_damage", 150.0, paper_value("mean_tensile_damage", 150.0), 0.1, False), 1, ""),
        ("F_AC(150)", f"{_FAC_150} ± 0.1", _band("mean_shear_damage", 150.0, paper_value("mean_shear_damage", 150.0), 0.1, False), 1, ""),
        ("min F_AT − F_AC", "F_AT > F_AC at every velocity", _tensile_dominates, 1, ""),
    )),
    ("Fig. 12 at 150 µs, v ≥ 50 m/s", (
        ("energy order", _ORDER, _fig12, 1, ""),
    )),
)
# fmt: on


def _spread(values):
    """Mean, std and range of the scalar ``values`` (the composite checks' values have none)."""
    return _spread_of([v for v in values if isinstance(v, (int, float))])


def paper_targets(members) -> dict:
    """``members``: the member summaries (over the same velocities).  Returns dict(members,
    velocities, targets [per criterion: statement, id, target, value and pass on the mean,
    per-member values and passes, members passing, the scalar values' spread], table
    {quantity: {velocity: spread}})."""
    mean = ensemble_mean_summary(list(members))
    if mean is None:
        raise CdemError("paper targets: a member summary is missing (a run diverged)")
    rows = []
    for statement, criteria in TARGETS:
        for cid, target, check, scale, unit in criteria:
            value, passed = check(mean)
            per = [check(m) for m in members]
            rows.append(
                dict(
                    statement=statement,
                    id=cid,
                    target=target,
                    scale=scale,
                    unit=unit,
                    value_on_mean=value,
                    pass_on_mean=passed,
                    per_member=[dict(value=v, **{"pass": p}) for v, p in per],
                    members_passing=int(sum(p is True for _, p in per)),
                    members_evaluated=int(sum(p is not None for _, p in per)),
                    **_spread([v for v, _ in per]),
                )
            )
    velocities = [float(v) for v in mean["impact_velocity"].values]
    table = {q: {v: _spread([value_at(m, q, v) for m in members]) for v in velocities} for q, *_ in QUANTITIES}
    return dict(members=len(members), velocities=velocities, targets=rows, table=table)


def _num(x, scale, digits=3):
    return "—" if x is None or not math.isfinite(x) else f"{scale * x:.{digits}g}"


def _decimals(x, scale):
    """The decimal places of ``scale * x`` at three significant digits."""
    y = abs(scale * x)
    return 0 if not math.isfinite(y) or y == 0 else max(0, 2 - int(math.floor(math.log10(y))))


def _spread_text(spread, scale, unit, ref=None):
    """``mean ± std (min–max) unit`` with the mean's decimals (``ref``: another mean)."""
    k = _decimals(spread["mean"] if ref is None else ref, scale)
    f = lambda x: "—" if not math.isfinite(x) else f"{scale * x:.{k}f}"  # noqa: E731
    text = f(spread["mean"])
    if math.isfinite(spread["std"]):
        text += f" ± {f(spread['std'])} ({f(spread['min'])}–{f(spread['max'])})"
    return f"{text} {unit}".rstrip()


def _value_text(row):
    """The criterion's value on the mean, and for a scalar the members' spread."""
    v, s = row["value_on_mean"], row["scale"]
    if isinstance(v, list):
        return ", ".join(_num(x, s) for x in v) + f" {row['unit']}".rstrip()
    if isinstance(v, dict):
        return "; ".join(f"{k.replace('_', ' ')}: {'yes' if ok else 'no'}" for k, ok in v.items()) or "—"
    if len(row["per_member"]) > 1:
        return _spread_text(row, s, row["unit"], ref=v)
    return f"{_num(v, s)} {row['unit']}".rstrip()


def _verdict(p):
    return "—" if p is None else ("met" if p else "**missed**")


def paper_targets_markdown(report: dict, title: str) -> str:
    n = report["members"]
    lines = [
        f"# {title}",
        "",
        f"Ensemble of {n} member meshes (the S2 members), each run at "
        + ", ".join(f"{v:g}" for v in report["velocities"])
        + " m/s. A target is judged on the members' mean; beside it the members' mean ± "
        "standard deviation and range (scalar targets), and how many members meet it. "
        "Derived from the kept run records (`cdem study paper-targets`).",
        "",
        "| statement of the paper | measure | target | ensemble mean ± std (range) | on the mean | members |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    last = None
    for row in report["targets"]:
        statement = row["statement"] if row["statement"] != last else ""
        last = row["statement"]
        lines.append(
            f"| {statement} | {row['id']} | {row['target']} | {_value_text(row)} | {_verdict(row['pass_on_mean'])} "
            f"| {row['members_passing']} of {row['members_evaluated']} |"
        )
    lines += ["", "Per velocity, members' mean ± std (range):", ""]
    head = [f"{label} ({unit})" if unit else label for _, label, _, unit in QUANTITIES]
    lines += ["| v (m/s) | " + " | ".join(head) + " |", "| ---: |" + " ---: |" * len(head)]
    for v in report["velocities"]:
        cells = [_spread_text(report["table"][q][v], scale, "") for q, _, scale, _ in QUANTITIES]
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_paper_targets(summary_paths, out_markdown, out_json=None, title=None):
    """``cdem study paper-targets``: the report of the member summaries at ``summary_paths``."""
    from cdem.io import open_cdem_dataset, write_text_atomic

    members = [open_cdem_dataset(p, "summary") for p in summary_paths]
    report = paper_targets(members)
    if out_json:
        write_text_atomic(
            json.dumps(_json_safe(dict(report, summaries=[str(p) for p in summary_paths])), indent=1, allow_nan=False)
            + "\n",
            out_json,
        )
    write_text_atomic(paper_targets_markdown(report, title or "The paper's statements at the paper mesh"), out_markdown)
    return report
