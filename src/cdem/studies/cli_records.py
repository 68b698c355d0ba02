"""``cdem records …`` (the kept records, :mod:`cdem.studies.record_index`) and the
``cdem study`` steps that make, compare, keep and harvest run records
(:mod:`cdem.studies.records`). Registered by :mod:`cdem.studies.cli`."""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

from ..cli import _check_output
from ..errors import CdemError, DifferenceFound


def cmd_records_list(args):
    from . import record_index

    rows = record_index.read_index(Path(args.root))
    if not rows:
        raise record_index.RecordIndexError(
            f"{Path(args.root) / record_index.INDEX_NAME}: no index (cdem records index)"
        )
    rows = [
        r
        for r in rows
        if (args.study is None or r["study"] == args.study)
        and (args.stage is None or r["stage"] == args.stage)
        and (args.kind is None or r["kind"] == args.kind)
    ]
    if args.study is None and args.stage is None and args.kind is None:
        counts = Counter((r["study"], r["stage"], r["kind"]) for r in rows)
        print(f"{'study':<18} {'stage':<28} {'kind':<11} {'files':>5}")
        for (study, stage, kind), n in sorted(counts.items()):
            print(f"{study:<18} {stage:<28} {kind:<11} {n:>5}")
        print(f"{len(rows)} kept files; cdem records list --study S [--stage X] lists them")
        return
    for r in rows:
        print("  ".join(r[k] or "-" for k in ("path", "velocity", "kind", "config_hash", "code", "date")))
    print(f"{len(rows)} kept files", file=sys.stderr)


def cmd_records_show(args):
    from . import record_index

    path = Path(args.record)
    root = Path(args.root)
    try:
        rel = path.resolve().relative_to(root.resolve())
    except ValueError:
        raise record_index.RecordIndexError(f"{path}: not under the records folder {root}") from None
    if not path.is_file():
        raise record_index.RecordIndexError(f"{path}: no such record")
    row = record_index.describe(root / rel, root)
    indexed = {r["path"]: r for r in record_index.read_index(root)}.get(row["path"])
    row["date"] = indexed["date"] if indexed else "(not indexed)"
    for k in record_index.COLUMNS:
        print(f"{k:>12}: {row[k]}")
    if path.suffix == ".nc" and row["kind"] == "run_record":
        import xarray as xr

        with xr.open_dataset(path) as ds:
            scalars = [v for v in ds.data_vars if ds[v].dims in ((), ("fragment_rule",))]
            print()
            if "fragment_rule" in ds.coords:
                print(f"{'fragment_rule':>40} : {', '.join(str(x) for x in ds.fragment_rule.values)}")
            for v in scalars:
                units = ds[v].attrs.get("units", "")
                values = ", ".join(f"{float(x):.6g}" for x in ds[v].values.ravel())
                print(f"{v:>40} = {values} {units}")
    elif path.suffix == ".csv":
        print()
        print(path.read_text().rstrip())


def cmd_records_index(args):
    from . import record_index

    root = Path(args.root)
    if args.check:
        problems = record_index.stale_rows(root)
        for p in problems:
            print(p)
        if problems:
            raise DifferenceFound(f"{len(problems)} differences; run `cdem records index`")
        print(f"{root / record_index.INDEX_NAME}: up to date")
        return
    from ..io import write_text_atomic

    rows = record_index.build_index(root)
    write_text_atomic(record_index.index_text(rows), root / record_index.INDEX_NAME)
    print(f"{root / record_index.INDEX_NAME}: {len(rows)} kept files")


def cmd_records_results(args):
    """docs/results.md (and its chart) from the kept records."""
    from ..io import write_text_atomic
    from . import results_page

    text = results_page.render(Path(args.root), figures=Path(args.figures) if args.figures else None)
    write_text_atomic(text, args.output)
    print(f"{args.output}: {len(text.splitlines())} lines from {args.root}")


def register(sub) -> None:
    """Add ``cdem records`` to the main parser's subcommands ``sub``."""
    p = sub.add_parser("records", help="the studies' kept run records (records/index.csv)")
    rs = p.add_subparsers(dest="records", required=True)
    q = rs.add_parser("list", help="the index, by study and stage, or the files of one")
    q.add_argument("--study")
    q.add_argument("--stage")
    q.add_argument("--kind", choices=["run_record", "crosscheck", "gate", "table", "report"])
    q.add_argument("--root", default="records", help="the records folder (default records)")
    q.set_defaults(func=cmd_records_list)
    q = rs.add_parser("show", help="one record: its index row and its summary quantities")
    q.add_argument("record")
    q.add_argument("--root", default="records", help="the records folder (default records)")
    q.set_defaults(func=cmd_records_show)
    q = rs.add_parser("index", help="rebuild records/index.csv from the kept files (--check: only compare)")
    q.add_argument("--check", action="store_true")
    q.add_argument("--root", default="records", help="the records folder (default records)")
    q.set_defaults(func=cmd_records_index)
    q = rs.add_parser("results", help="docs/results.md, generated from the kept records")
    q.add_argument("-o", "--output", default="docs/results.md")
    q.add_argument("--figures", default="docs/img", help="folder of the page's chart ('' : none)")
    q.add_argument("--root", default="records", help="the records folder (default records)")
    q.set_defaults(func=cmd_records_results)


def cmd_study_record(args):
    import json
    from pathlib import Path

    from . import records

    _check_output(args.output)
    if len(args.rules) != len(args.fragments):
        raise CdemError("give one --rules entry per --fragments file")
    keys = {}
    for item in args.key or ():
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise CdemError(f"--key {item!r} is not name=value")
        keys[name] = value
    status = json.loads(Path(args.status).read_text()) if args.status else None
    if status and status.get("diverged"):
        ds = records.diverged_record(keys, status["velocity"], status)
    else:
        ds = records.run_record(args.run, dict(zip(args.rules, args.fragments)), keys, status)
    records.write_record(ds, args.output)


def cmd_study_compare_records(args):
    """Print the comparison of two records; exit 4 (cdem.errors.DifferenceFound) where their run's data differ."""
    import json

    from ..io import write_text_atomic
    from . import records
    from .held_out import _json_safe

    if args.json:
        _check_output(args.json)
    a, b = args.records
    result = records.compare_records(records.read_record(a), records.read_record(b), a, b)
    differing = [v for v in result["variables"] if not v["equal"]]
    n = len(result["variables"])
    print(f"{a}\n{b}")
    print(
        f"{n - len(differing)} of {n} variables equal; output times {'equal' if result['same_output_times'] else 'differ'}"
    )
    for v in differing:
        print(f"  differs: {v['name']} (largest difference {v['max_abs_difference']:.3g})")
    for path, names in result["only_in"].items():
        if names:
            print(f"  only in {path}: {', '.join(names)}")
    for line in result["config_differences"]:
        print(f"  config differs: {line}")
    for name, values in result["cost"].items():
        print(f"  {name} (not compared): " + ", ".join(f"{v:.6g}" for v in values.values()))
    print("same run data" if result["same_data"] else "the run data differ")
    if args.json:
        write_text_atomic(json.dumps(_json_safe(result), indent=1) + "\n", args.json)
    if not result["same_data"]:
        raise DifferenceFound("the run data differ")


def cmd_study_record_reuse(args):
    from . import records

    _check_output(args.output)
    src = records.read_record(args.record)
    records.write_record(records.reused_record(src, args.record, args.stage, args.expect or ()), args.output)


def cmd_study_keep(args):
    """Copy a finished output to its kept place (records/, or a docs/ page) atomically (never half-written)."""
    import filecmp
    import shutil
    from pathlib import Path

    from ..io import atomic_output

    src, dst = Path(args.source), Path(args.kept)
    if not src.is_file():
        raise CdemError(f"{src}: no such file")
    if dst.exists() and filecmp.cmp(src, dst, shallow=False):
        return
    if dst.exists() and args.refuse_different:
        new = dst.with_name(dst.name + ".new")
        shutil.copyfile(src, new)
        raise DifferenceFound(
            f"{dst} is kept (committed results stand for their jobs) and {src} differs from it: the new one is "
            f"in {new}; compare them, and replace the kept copy only in a dated amendment"
        )
    with atomic_output(dst) as tmp:
        shutil.copyfile(src, tmp)


def cmd_study_harvest(args):
    """Copy the records a batch checkout kept (its records/<study>/) into this checkout's, file by
    file: new files are copied atomically, equal ones skipped, and a file that differs from the
    one already here is refused by name before anything is copied (kept records stand). Hidden
    files (another writer's temporaries) and ``.new`` copies are not records."""
    import filecmp
    import shutil
    from pathlib import Path

    from ..io import atomic_output

    src, dst = Path(args.source), Path(args.kept)
    if not src.is_dir():
        raise CdemError(f"{src}: no such directory")
    files = sorted(
        p.relative_to(src)
        for p in src.rglob("*")
        if p.is_file() and not p.name.startswith(".") and not p.name.endswith(".new")
    )
    differ = [f for f in files if (dst / f).exists() and not filecmp.cmp(src / f, dst / f, shallow=False)]
    if differ:
        raise DifferenceFound(
            f"{len(differ)} file(s) of {src} differ from the kept ones in {dst}, nothing copied: "
            + ", ".join(str(f) for f in differ)
        )
    new = [f for f in files if not (dst / f).exists()]
    for f in new:
        with atomic_output(dst / f) as tmp:
            shutil.copyfile(src / f, tmp)
        print(f"harvested {dst / f}")
    print(f"cdem study harvest: {len(new)} new, {len(files) - len(new)} already kept")


def cmd_study_records_summary(args):
    from ..io import write_netcdf_atomic, write_text_atomic
    from . import records

    _check_output(args.output)
    recs = [records.read_record(p) for p in args.records]
    keys = dict(kv.partition("=")[::2] for kv in (args.expect_key or ()))
    if args.velocities and len(args.velocities) != len(recs):
        raise CdemError("give one --velocities entry per record")
    for i, (p, r) in enumerate(zip(args.records, recs)):
        expect = dict(keys, **({"velocity": args.velocities[i]} if args.velocities else {}))
        records.check_record(r, p, args.expect or (), expect)
    summary = records.summary_from_records(recs, args.rule, args.records)
    if summary is None:  # a run diverged: the empty file the stage tables read as such
        write_text_atomic("", args.output)
        print(f"a run diverged: empty summary {args.output}", file=sys.stderr)
    else:
        write_netcdf_atomic(summary, args.output)


def register_study(ss) -> None:
    """Add the run records' ``cdem study …`` commands to the study subparsers ``ss``."""
    p = ss.add_parser("record", help="the compact record (netCDF) of one study run (cdem.studies.records)")
    p.add_argument("--run", required=True, help="run file (empty, with a diverged --status: the run diverged)")
    p.add_argument("--fragments", nargs="+", required=True, help="fragments files, one per rule")
    p.add_argument("--rules", nargs="+", required=True, help="the fragment rule of each fragments file")
    p.add_argument("--key", action="append", help="name=value identifying the run in its study (repeatable)")
    p.add_argument("--status", help="status JSON of the run (cdem study paper-match-status)")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_record)
    p = ss.add_parser("compare-records", help="whether two run records hold the same run (a rerun of a kept run)")
    p.add_argument("records", nargs=2, help="two record files (cdem study record)")
    p.add_argument("--json", help="the comparison as JSON")
    p.set_defaults(func=cmd_study_compare_records)
    p = ss.add_parser("record-reuse", help="an earlier stage's record standing for the same run in another stage")
    p.add_argument("--record", required=True, help="the earlier stage's (kept) record")
    p.add_argument("--stage", required=True, help="the stage the record is to stand in")
    p.add_argument("--expect", nargs="*", help="section.key=value settings of the new place (refused if any differs)")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_record_reuse)
    p = ss.add_parser("keep", help="copy a finished study output to its kept place (atomic)")
    p.add_argument("source")
    p.add_argument("kept")
    p.add_argument("--refuse-different", action="store_true", help="fail if a different kept copy exists")
    p.set_defaults(func=cmd_study_keep)
    p = ss.add_parser("harvest", help="copy the records a batch checkout kept into this one (refuses differing ones)")
    p.add_argument("source", help="the batch checkout's kept directory, e.g. ../batch/records/paper_match")
    p.add_argument("kept", help="this checkout's kept directory, e.g. records/paper_match")
    p.set_defaults(func=cmd_study_harvest)
    p = ss.add_parser("records-summary", help="the summary over velocity rebuilt from run records (one rule)")
    p.add_argument("--records", nargs="+", required=True, help="record files of one setting")
    p.add_argument("--rule", required=True, help="fragment rule")
    p.add_argument(
        "--expect", nargs="*", help="section.key=value settings every record's run must have (stale records refused)"
    )
    p.add_argument("--expect-key", action="append", help="name=value every record's record_<name> must equal")
    p.add_argument("--velocities", nargs="*", type=float, help="the impact velocity of each record, in order")
    p.add_argument("-o", "--output", required=True, help="summary netCDF (empty when a run diverged)")
    p.set_defaults(func=cmd_study_records_summary)
