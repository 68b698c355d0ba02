"""Held-out checks H1-H12 of the paper-match study on the S2 runs (docs/paper_match.md §5).

Run only after the S2 winner and its scores are committed (the workflow refuses
otherwise): for the winner and for today's model, each check on the members' mean
summary, on each member (its own runs' histories for H12), with the band checks' mean ±
std and member range.  Reported whatever they show; nothing here is used to select.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .paper_match import HELD_OUT, HELD_OUT_BAND, HELD_OUT_BANDS, candidate_members, ensemble_mean_summary, held_out


def held_out_report(candidates: dict, band=HELD_OUT_BAND) -> dict:
    """``candidates``: {name: [(member summary, {velocity: history dataset}), ...]}.

    Returns {name: {id: dict(pass on the mean, members passing, members evaluated,
    and for the band checks the value's mean, std, min, max), "members": count}}.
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
            }
            if hid == "H12":  # the degrees at 20 us need each member's own histories
                entry["pass_on_mean"] = None
            rep[hid] = entry
        for hid, _, _, paper in HELD_OUT_BANDS:
            values = np.array([pm[hid]["value"] for pm in per_member], float)
            rep[hid].update(
                paper=paper,
                mean=float(np.nanmean(values)) if np.isfinite(values).any() else math.nan,
                std=float(np.nanstd(values, ddof=1)) if np.isfinite(values).sum() > 1 else math.nan,
                min=float(np.nanmin(values)) if np.isfinite(values).any() else math.nan,
                max=float(np.nanmax(values)) if np.isfinite(values).any() else math.nan,
            )
        rep["H7"].update(
            largest_mean=on_mean["H7"]["largest"],
            fracture_degree_mean=on_mean["H7"]["fracture_degree"],
            section_4_1=on_mean["H7"]["section_4_1"],
            section_3_2=on_mean["H7"]["section_3_2"],
        )
        rep["members"] = len(members)
        out[name] = rep
    return out


def _fmt(x, scale=1.0, digits=3):
    return "—" if x is None or not np.isfinite(x) else f"{scale * x:.{digits}g}"


def held_out_markdown(report: dict, winner: str) -> str:
    units = {"H1": ("mm", 1e3), "H2": ("%", 100.0), "H3": ("%", 100.0), "H6": ("%", 100.0)}
    lines = [f"Held-out checks on the S2 runs (winner: {winner}); band ±{100 * HELD_OUT_BAND:.0f} % of the paper", ""]
    for name, rep in report.items():
        lines += [f"### {name}", ""]
        if "error" in rep:
            lines += [rep["error"], ""]
            continue
        if rep.get("members") == 1:
            lines += ["One mesh only: no ensemble spread, the mean is that member's value (Amendment 5.4).", ""]
        lines += ["| check | on the mean | members passing | mean ± std (range) | paper |", "| --- " * 5 + "|"]
        for hid in HELD_OUT:
            r = rep[hid]
            verdict = {True: "pass", False: "fail", None: "—"}[r["pass_on_mean"]]
            spread = ""
            if "mean" in r:
                unit, sc = units.get(hid, ("", 1.0))
                spread = f"{_fmt(r['mean'], sc)} ± {_fmt(r['std'], sc, 2)} ({_fmt(r['min'], sc)}–{_fmt(r['max'], sc)}) {unit}"
                paper = f"{_fmt(r['paper'], sc)} {unit}"
            else:
                paper = ""
            lines.append(
                f"| {hid} | {verdict} | {r['members_passing']}/{r['members_evaluated']} | {spread} | {paper} |"
            )
        lines.append("")
    return "\n".join(lines)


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
            stage = f"s2m{k}"
            entries.append((summary, histories(by_member.get((stage, name.rsplit("-", 1)[0]), []))))
        cands[name] = entries
    report = held_out_report(cands)
    write_text_atomic(json.dumps({"winner": winners[0], "report": report}, indent=1, default=str) + "\n", out_json)
    write_text_atomic(held_out_markdown(report, winners[0]), out_markdown)
    return winners[0], report
