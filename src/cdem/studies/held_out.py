"""Held-out checks H1-H12 of the paper-match study on the S2 runs (docs/paper_match.md §5).

Run only after the S2 winner and its scores are committed (the workflow refuses
otherwise): for the winner and for today's model, each check on the members' mean
summary, on each member (its own runs' histories for H12), with the band checks' mean ±
std and member range, H7's values against both readings, and the values behind H8–H12.
A check that cannot be evaluated shows "—", not a failure; a member with a diverged run
is named as left out.  Reported whatever they show; nothing here is used to select.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .paper_match import HELD_OUT, HELD_OUT_BAND, HELD_OUT_BANDS, candidate_members, ensemble_mean_summary, held_out


def _spread(values) -> dict:
    """Mean, std (ddof 1) and range of the finite ``values`` (NaN where there are too few)."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    return dict(
        mean=float(x.mean()) if x.size else math.nan,
        std=float(x.std(ddof=1)) if x.size > 1 else math.nan,
        min=float(x.min()) if x.size else math.nan,
        max=float(x.max()) if x.size else math.nan,
    )


def held_out_report(candidates: dict, band=HELD_OUT_BAND) -> dict:
    """``candidates``: {name: [(member summary, {velocity: history dataset}), ...]}.

    Returns {name: {id: dict(statement, pass on the mean, members passing, members
    evaluated, the check's values on the mean and on each member (``on_mean``,
    ``per_member``), and for the band checks and H7 the values' mean, std, min, max),
    "members": count, "members_ran": count}}.  A member with a diverged run has no
    summary: it is left out of the mean and the counts, and ``members_diverged`` says so.
    """
    out = {}
    for name, members in candidates.items():
        ran = [(m, h) for m, h in members if m is not None]  # a member with a diverged run has no summary
        if not ran:
            out[name] = {"error": "a run of every member diverged: no held-out checks"}
            continue
        mean = ensemble_mean_summary([m for m, _ in ran])
        on_mean = held_out(mean, None, band)
        per_member = [held_out(m, h, band) for m, h in ran]
        rep = {}
        for hid in HELD_OUT:
            passes = [pm[hid]["pass"] for pm in per_member if pm[hid]["pass"] is not None]
            entry = {
                "statement": HELD_OUT[hid],
                "pass_on_mean": on_mean[hid]["pass"],
                "members_passing": int(sum(bool(p) for p in passes)),
                "members_evaluated": len(passes),
                "members_diverged": len(members) - len(ran),
                "on_mean": on_mean[hid],
                "per_member": [pm[hid] for pm in per_member],
            }
            if hid == "H12":  # the degrees at 20 us need each member's own histories
                entry["pass_on_mean"] = None
                entry["on_mean"] = None
            rep[hid] = entry
        for hid, _, _, paper in HELD_OUT_BANDS:
            rep[hid].update(paper=paper, **_spread([pm[hid]["value"] for pm in per_member]))
        for key in ("largest", "fracture_degree"):  # H7: reported against both readings, no pass/fail
            rep["H7"][key] = _spread([pm["H7"][key] for pm in per_member])
        rep["H7"]["members_section_4_1"] = int(sum(pm["H7"]["section_4_1"] is True for pm in per_member))
        rep["members"] = len(members)
        rep["members_ran"] = len(ran)
        out[name] = rep
    return out


def _fmt(x, scale=1.0, digits=4):
    return "—" if x is None or not np.isfinite(x) else f"{scale * x:.{digits}g}"


def _spread_text(r, scale, unit):
    std = r["std"]
    if np.isfinite(std) and std <= 1e-9 * abs(r["mean"]):  # equal members, up to the mean's round-off
        std = 0.0
    text = f"{_fmt(r['mean'], scale)} ± {_fmt(std, scale, 2)} ({_fmt(r['min'], scale)}–{_fmt(r['max'], scale)})"
    return f"{text} {unit}".rstrip()


def _yes(flag):
    return {True: "yes", False: "no", None: "—"}[flag]


def _details(rep) -> list[str]:
    """The values behind H7–H12 (on the members' mean; H12 per member), as markdown rows."""
    h7 = rep["H7"]
    m = rep["H8"]["on_mean"]["value"]
    h9, h10, h11 = rep["H9"]["on_mean"], rep["H10"]["on_mean"], rep["H11"]["on_mean"]
    rows = [
        "| check | values (on the members' mean unless said) |",
        "| --- | --- |",
        f"| H7 | largest(75) {_spread_text(h7['largest'], 100.0, '%')}; D_f(75) "
        f"{_spread_text(h7['fracture_degree'], 100.0, '%')}; the mean supports §4.1 (largest ≥ 90 %): "
        f"{_yes(h7['on_mean']['section_4_1'])}, §3.2: {_yes(h7['on_mean']['section_3_2'])}; members supporting "
        f"§4.1: {h7['members_section_4_1']}/{len(h7['per_member'])} (a report, no pass/fail) |",
        f"| H8 | D50(100, 125, 150) = {', '.join(_fmt(x, 1e3, 3) for x in m)} mm |",
        "| H9 | rise then fall of the increments: "
        + "; ".join(
            f"{q} {_yes(h9[q])}"
            for q in ("fracture_degree", "damage_degree", "mean_tensile_damage", "mean_shear_damage")
        )
        + " |",
        f"| H10 | F_AT − F_AC over the velocities: {', '.join(_fmt(x, 1.0, 2) for x in h10['tensile_minus_shear'])} |",
        f"| H11 | at {', '.join(f'{v:g}' for v in h11['velocities'])} m/s: W_R largest {_yes(h11['friction_largest'])}; "
        f"(W_D − W_PC)/E0 = {', '.join(_fmt(x, 1.0, 2) for x in h11['damping_minus_fracture'])}, rising and > 0 at "
        f"the top {_yes(h11['damping_minus_fracture_rising'])}; W_EV next {_yes(h11['kinetic_next'])}; "
        f"W_PE, W_EE ≤ 1 % E0 {_yes(h11['elastic_small'])} |",
    ]
    for k, pm in enumerate(rep["H12"]["per_member"]):
        finite = {q: r for q, r in pm["ratios"].items() if np.isfinite(r)}
        if not pm["ratios"]:
            text = "no histories"
        elif not finite:
            text = "every final degree is 0"
        else:
            q = min(finite, key=finite.get)
            text = f"lowest {q} {_fmt(finite[q], 100.0, 3)} % of {len(pm['ratios'])} (all in the JSON)"
        rows.append(f"| H12, member {k + 1} that ran | degree at 20 µs over its final value: {text} |")
    return rows


def held_out_markdown(report: dict, winner: str) -> str:
    units = {"H1": ("mm", 1e3), "H2": ("%", 100.0), "H3": ("%", 100.0), "H6": ("%", 100.0)}
    lines = [f"Held-out checks on the S2 runs (winner: {winner}); band ±{100 * HELD_OUT_BAND:.0f} % of the paper", ""]
    for name, rep in report.items():
        lines += [f"### {name}", ""]
        if "error" in rep:
            lines += [rep["error"], ""]
            continue
        diverged = rep["members"] - rep["members_ran"]
        if diverged:
            lines += [
                f"{diverged} of {rep['members']} members have a diverged run: they are left out of the mean "
                "and of the member counts.",
                "",
            ]
        if rep["members_ran"] == 1:
            lines += ["One mesh only: no ensemble spread, the mean is that member's value (Amendment 5.4).", ""]
        lines += ["| check | on the mean | members passing | mean ± std (range) | paper |", "| --- " * 5 + "|"]
        for hid in HELD_OUT:
            r = rep[hid]
            verdict = "report" if hid == "H7" else {True: "pass", False: "fail", None: "—"}[r["pass_on_mean"]]
            spread = paper = ""
            if "paper" in r:
                unit, sc = units.get(hid, ("", 1.0))
                spread = _spread_text(r, sc, unit)
                paper = f"{_fmt(r['paper'], sc)} {unit}".rstrip()
            passing = "—" if hid == "H7" else f"{r['members_passing']}/{r['members_evaluated']}"
            lines.append(f"| {hid} | {verdict} | {passing} | {spread} | {paper} |")
        lines += ["", *_details(rep), ""]
    return "\n".join(lines)


def _json_safe(x):
    """``x`` with every non-finite float as None (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_held_out(
    table_csv, names, summary_paths, record_paths, members, out_json, out_markdown, reference_members=None
):
    """``cdem study paper-match-held-out``: the winner is rank 1 of the committed S2 table;
    ``names``: candidates (the winner and today's model), ``summary_paths`` candidate by
    candidate, member by member: the winner on all ``members`` members, every later
    candidate on ``reference_members`` (member indices; default all, Amendment 5.4);
    ``record_paths``: the members' run records (their histories give H12)."""
    from pathlib import Path

    import pandas as pd

    from cdem.io import open_cdem_dataset, write_text_atomic

    from .ensemble import EnsembleInputError
    from .records import histories, read_record

    table = pd.read_csv(table_csv)
    winners = list(table.loc[table["rank"] == 1, "candidate"])
    if len(winners) != 1:
        raise EnsembleInputError(f"{table_csv}: {len(winners)} candidates of rank 1; the S2 winner must be one")
    if not names or names[0] != winners[0]:
        raise EnsembleInputError(f"the first candidate must be the S2 winner {winners[0]} (rank 1 of {table_csv})")
    per_candidate = [candidate_members(i, members, reference_members) for i in range(len(names))]
    if len(summary_paths) != sum(len(ks) for ks in per_candidate):
        raise EnsembleInputError(
            f"{len(summary_paths)} summaries for {len(names)} candidates: the winner on {members} members, "
            f"the others on members {candidate_members(1, members, reference_members)}"
        )
    records = [read_record(p) for p in record_paths]
    by_member = {}
    for r in records:
        by_member.setdefault((str(r.attrs.get("record_stage")), str(r.attrs.get("record_setting"))), []).append(r)
    cands = {}
    paths = iter(summary_paths)
    for i, name in enumerate(names):
        entries = []
        for k in per_candidate[i]:
            path = next(paths)
            summary = None if Path(path).stat().st_size == 0 else open_cdem_dataset(path, "summary")
            stage, setting = f"s2m{k}", name.rsplit("-", 1)[0]
            hist = histories(by_member.get((stage, setting), []))
            if summary is not None:  # H12 reads every run of the member: none may be missing
                want = sorted(float(v) for v in summary["impact_velocity"].values)
                if sorted(hist) != want:
                    raise EnsembleInputError(
                        f"{name} on {stage}: run records (setting {setting}) at {sorted(hist)} m/s, "
                        f"its summary at {want} m/s: H12 needs the record of every run"
                    )
            entries.append((summary, hist))
        cands[name] = entries
    report = held_out_report(cands)
    text = json.dumps(_json_safe({"winner": winners[0], "report": report}), indent=1, allow_nan=False)
    write_text_atomic(text + "\n", out_json)
    write_text_atomic(held_out_markdown(report, winners[0]), out_markdown)
    return winners[0], report
