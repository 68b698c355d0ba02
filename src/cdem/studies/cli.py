"""The studies' commands: ``cdem records …`` (the kept records,
:mod:`cdem.studies.record_index`) and ``cdem study …`` (the studies' table, record and
figure steps that the workflow rules call).

Registered on the main parser by :func:`register` and :func:`register_study_commands`.
Part of the ``studies`` code version only: editing a study command reruns the study
tables that carry it, never a simulation (tests/test_io.py).
"""

from __future__ import annotations

import os
import sys
from collections import Counter
from pathlib import Path

from ..cli import _add_config, _check_output, _threads
from ..config import choices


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
            raise SystemExit(f"cdem records index: {len(problems)} differences; run `cdem records index`")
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


def cmd_study_fragmentation_point(args):
    """One point of the fragmentation verification: its record (one CSV row)."""
    from cdem.io import code_version

    from . import fragmentation as fr

    cfg = fr.load_fragmentation_config(args.study_config)
    row = fr.run_point(
        cfg,
        args.model,
        args.benchmark,
        args.rate,
        args.cells_per_size,
        study_config=args.config,
        code=code_version("sim", "post", "studies"),
    )
    fr.write_record(row, args.output)
    print(
        f"{args.model} {args.benchmark} rate {args.rate:g}/s: peak ratio {row['peak_ratio']:.4g}, "
        f"mean size {row['mean_size']:.4g} m (ZMR {row['zmr_size']:.4g} m), {row['n_steps']:.0f} steps, "
        f"{row['wall_time']:.1f} s"
    )


def cmd_study_fragmentation_table(args):
    """The fragmentation verification's table (CSV) and markdown report of all records."""
    from cdem.io import write_text_atomic

    from . import fragmentation as fr

    cfg = fr.load_fragmentation_config(args.study_config)
    tab = fr.table(args.records)
    write_text_atomic(tab.to_csv(index=False, float_format="%.6g"), args.csv)
    write_text_atomic(fr.markdown(tab, cfg, fr.references(cfg, args.config)), args.markdown)


def cmd_study_sphere_refinement(args):
    """The sphere's refinement: table (CSV) and report of the kept run records."""
    from cdem.io import write_text_atomic

    from . import fragmentation as fr
    from . import sphere_refinement as sr

    sphere = fr.load_fragmentation_config(args.study_config)["sphere"]
    tab = sr.table(args.records)
    write_text_atomic(tab.to_csv(index=False, float_format="%.6g"), args.csv)
    write_text_atomic(sr.markdown(tab, sphere), args.markdown)
    print(f"{len(tab)} records -> {args.csv}, {args.markdown}")


def cmd_study_spring_compliance(args):
    """Hertz with and without the spring-compliance correction (one CSV row per run, resumable)."""
    from . import spring_compliance as sc

    rows = sc.run(args.tets, args.csv, dampings=args.damping)
    print(sc.markdown(rows))


def register_study(ss) -> None:
    """Add this module's ``cdem study …`` commands to the study subparsers ``ss``."""
    p = ss.add_parser("fragmentation-point", help="one point of the fragmentation verification (one CSV record)")
    p.add_argument("--study-config", required=True, help="config/fragmentation.yaml")
    p.add_argument("--config", help="the study config (config/config.yaml) the models start from")
    p.add_argument("--model", required=True)
    p.add_argument("--benchmark", required=True, choices=["homogeneous", "bar"])
    p.add_argument("--rate", type=float, required=True, help="strain rate, 1/s")
    p.add_argument("--cells-per-size", type=int, default=0, help="bar: element size = ZMR mean size / this")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_fragmentation_point)
    p = ss.add_parser("fragmentation-table", help="table and report of the fragmentation verification's records")
    p.add_argument("records", nargs="+")
    p.add_argument("--study-config", required=True)
    p.add_argument("--config", help="the study config (config/config.yaml) the models start from")
    p.add_argument("--csv", required=True)
    p.add_argument("--markdown", required=True)
    p.set_defaults(func=cmd_study_fragmentation_table)
    p = ss.add_parser("sphere-refinement", help="table and report of the sphere refinement's run records")
    p.add_argument("records", nargs="+", help="run records (cdem study record)")
    p.add_argument("--study-config", required=True, help="config/fragmentation.yaml")
    p.add_argument("--csv", required=True)
    p.add_argument("--markdown", required=True)
    p.set_defaults(func=cmd_study_sphere_refinement)
    p = ss.add_parser("spring-compliance", help="Hertz with and without numerics.spring_compliance_correction")
    p.add_argument("--tets", type=int, nargs="+", required=True, help="target tets of the gmsh spheres")
    p.add_argument("--damping", type=float, nargs="+", default=[0.0], help="local_damping c_d of the runs")
    p.add_argument("--csv", required=True, help="the record (appended to; points already in it are skipped)")
    p.set_defaults(func=cmd_study_spring_compliance)


# ---------------------------------------------------------------------------- cdem study …
def _case_datasets(paths):
    import xarray as xr

    from .common import case_of

    return {case_of(p): xr.load_dataset(p) for p in paths}


def cmd_study_convergence(args):
    import yaml

    from ..io import write_netcdf_atomic
    from ..plot.studies import convergence_figures
    from .common import table_to_csv
    from .convergence import convergence_table

    with open(args.study) as fh:
        study = yaml.safe_load(fh)
    ds = convergence_table(study, _case_datasets(args.runs), _case_datasets(args.fragments))
    write_netcdf_atomic(ds, args.table)
    table_to_csv(ds, args.csv)
    convergence_figures(ds, args.figures)
    print(
        ds[
            [
                "n_tets",
                "wall_time",
                "d50",
                "fracture_degree",
                "damage_degree",
                "d50_error",
                "fracture_degree_error",
                "damage_degree_error",
                "energy_residual_error",
                "contact_time_error",
                "peak_force_error",
                "cohesive_zone_resolution",
            ]
        ]
        .to_dataframe()
        .to_string(),
        file=sys.stderr,
    )
    print(
        f"cheapest within tolerance {ds.attrs['tolerance']}: {ds.attrs['cheapest_within_tolerance'] or 'none'}",
        file=sys.stderr,
    )


def cmd_study_stability_cell(args):
    from ..config import load_config
    from ..io import write_netcdf_atomic
    from ..mesh import read_mesh
    from .stability import stability_cell

    _threads(args.threads)
    cfg = load_config(args.config, ())
    points, tets, _ = read_mesh(args.mesh)
    ds = stability_cell(
        cfg,
        points,
        tets,
        args.spring_stiffness_factor,
        args.velocity,
        args.time_step_factors,
        args.duration,
        args.output_interval,
    )
    ds.attrs["duration"] = args.duration
    write_netcdf_atomic(ds, args.output)


def cmd_study_stability(args):
    import xarray as xr

    from ..io import write_netcdf_atomic
    from ..plot.studies import stability_figure
    from .common import table_to_csv
    from .stability import stability_table

    ds = stability_table([xr.load_dataset(p) for p in args.cells])
    write_netcdf_atomic(ds, args.table)
    table_to_csv(ds, args.csv)
    stability_figure(ds, args.figures)
    print(ds["stable"].to_dataframe().unstack("time_step_factor").to_string(), file=sys.stderr)


def cmd_study_ensemble(args):
    from .ensemble import ensemble_table, write_ensemble

    ens = write_ensemble(args.members, args.seeds, args.output, args.csv, args.spread)
    print(ensemble_table(ens).to_string(), file=sys.stderr)


def cmd_study_ensemble_figures(args):
    from ..plot.studies import make_ensemble_figures

    for path in make_ensemble_figures(args.ensemble, args.outdir):
        print(f"wrote {path}", file=sys.stderr)


def cmd_study_model(args):
    from ..io import write_netcdf_atomic
    from .model_study import build_model_study, model_study_table

    ms = build_model_study(args.labels, args.runs, args.fragments, args.contacts, args.ensemble)
    write_netcdf_atomic(ms, args.output)
    if args.csv:
        model_study_table(ms).to_csv(args.csv, index=False, float_format="%.6g")
    if args.outdir:
        from ..plot.studies import make_model_study_figures

        for path in make_model_study_figures(args.output, args.outdir):
            print(f"wrote {path}", file=sys.stderr)
    print(model_study_table(ms).T.to_string(), file=sys.stderr)


def cmd_study_contacts_table(args):
    from .model_study import contacts_table

    print(contacts_table(args.contacts, args.output).to_string(), file=sys.stderr)


def cmd_study_report(args):
    import xarray as xr

    from .ensemble import ensemble_markdown
    from .model_study import model_study_markdown

    if args.ensemble:
        print(ensemble_markdown(xr.load_dataset(args.ensemble)))
    if args.model_study:
        print(model_study_markdown(xr.load_dataset(args.model_study)))


def cmd_study_paper_match_gate(args):
    import json

    from .paper_match import gate_from_files

    _check_output(args.output)
    _threads(args.threads)
    g = gate_from_files(
        args.config,
        args.set or (),
        args.mesh,
        args.damping,
        args.local_damping,
        args.output,
        velocity=args.velocity,
        contact_time=args.contact_time,
        end_time=args.end_time,
        boost=args.boost,
        velocity_tolerance=args.velocity_tolerance,
        damping_energy_tolerance=args.damping_energy_tolerance,
    )
    print(
        json.dumps(
            {
                k: g[k]
                for k in ("damping_level", "com_velocity_difference_norm", "damping_energy_difference_fraction", "pass")
            }
        ),
        file=sys.stderr,
    )


def cmd_study_paper_match_status(args):
    import json

    from ..io import write_text_atomic
    from .paper_match import run_status

    st = run_status(args.setting, args.velocity, args.run, args.log)
    write_text_atomic(json.dumps(st, indent=1) + "\n", args.output)
    print(json.dumps(st), file=sys.stderr)


def cmd_study_paper_match(args):
    from .paper_match import table_markdown, write_table

    _check_output(args.output)
    table = write_table(
        args.study,
        args.candidates or [],
        args.summaries or [],
        args.gates,
        args.output,
        args.csv,
        args.markdown,
        args.a3,
        args.today,
        args.status or [],
        stage=args.stage,
        members=args.members,
    )
    print(table_markdown(table), file=sys.stderr)


def cmd_study_record(args):
    import json
    from pathlib import Path

    from . import records

    _check_output(args.output)
    if len(args.rules) != len(args.fragments):
        raise SystemExit("cdem study record: give one --rules entry per --fragments file")
    keys = {}
    for item in args.key or ():
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise SystemExit(f"cdem study record: --key {item!r} is not name=value")
        keys[name] = value
    status = json.loads(Path(args.status).read_text()) if args.status else None
    if status and status.get("diverged"):
        ds = records.diverged_record(keys, status["velocity"], status)
    else:
        ds = records.run_record(args.run, dict(zip(args.rules, args.fragments)), keys, status)
    records.write_record(ds, args.output)


def cmd_study_compare_records(args):
    """Print the comparison of two records; exit 1 where their run's data differ."""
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
        raise SystemExit(1)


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
        raise SystemExit(f"cdem study keep: {src}: no such file")
    if dst.exists() and filecmp.cmp(src, dst, shallow=False):
        return
    if dst.exists() and args.refuse_different:
        new = dst.with_name(dst.name + ".new")
        shutil.copyfile(src, new)
        raise SystemExit(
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
        raise SystemExit(f"cdem study harvest: {src}: no such directory")
    files = sorted(
        p.relative_to(src)
        for p in src.rglob("*")
        if p.is_file() and not p.name.startswith(".") and not p.name.endswith(".new")
    )
    differ = [f for f in files if (dst / f).exists() and not filecmp.cmp(src / f, dst / f, shallow=False)]
    if differ:
        raise SystemExit(
            f"cdem study harvest: {len(differ)} file(s) of {src} differ from the kept ones in {dst}, nothing copied: "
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
        raise SystemExit("cdem study records-summary: give one --velocities entry per record")
    for i, (p, r) in enumerate(zip(args.records, recs)):
        expect = dict(keys, **({"velocity": args.velocities[i]} if args.velocities else {}))
        records.check_record(r, p, args.expect or (), expect)
    summary = records.summary_from_records(recs, args.rule, args.records)
    if summary is None:  # a run diverged: the empty file the stage tables read as such
        write_text_atomic("", args.output)
        print(f"a run diverged: empty summary {args.output}", file=sys.stderr)
    else:
        write_netcdf_atomic(summary, args.output)


def cmd_study_paper_match_refinement(args):
    from .refinement import refinement_markdown, write_refinement

    _check_output(args.output)
    table = write_refinement(args.tables, args.records, args.output, args.csv, args.markdown)
    print(refinement_markdown(table), file=sys.stderr)


def cmd_study_paper_match_held_out(args):
    from .held_out import write_held_out

    _check_output(args.output)
    winner, _ = write_held_out(
        args.table,
        args.candidates,
        args.summaries,
        args.records,
        args.members,
        args.output,
        args.markdown,
        reference_members=args.reference_members,
    )
    print(f"held-out checks written for the S2 winner {winner}", file=sys.stderr)


def cmd_study_paper_targets(args):
    from .paper_targets import write_paper_targets

    _check_output(args.output)
    write_paper_targets(args.summaries, args.output, args.json, args.title)
    print(f"paper targets written: {args.output}", file=sys.stderr)


def cmd_study_numerics_check_record(args):
    from ..io import write_text_atomic
    from .numerics_check import load_numerics_check_config, record

    cfg = load_numerics_check_config(args.config)
    if len(args.rules) != len(args.fragments):
        raise SystemExit("cdem study numerics-check-record: give one --rules entry per --fragments file")
    rec = record(
        args.run, dict(zip(args.rules, args.fragments)), args.model, args.numerics, args.member, cfg["quantities"]
    )
    write_text_atomic(rec.to_csv(index=False, float_format="%.9g"), args.output)


def cmd_study_numerics_check(args):
    from .numerics_check import load_numerics_check_config, write_outputs

    cfg = load_numerics_check_config(args.config)
    _records, _comparison, text = write_outputs(args.records, cfg, args.output, args.comparison, args.markdown)
    print(text, file=sys.stderr)


def cmd_study_breakage_record(args):
    from ..io import write_text_atomic
    from .breakage import load_breakage_config, record

    cfg = load_breakage_config(args.config)
    rec = record(args.run, args.fragments, cfg, args.resolution, args.diameter, args.member)
    write_text_atomic(rec.to_csv(index=False, float_format="%.9g"), args.output)


def cmd_study_breakage(args):
    from ..plot.breakage import FIGURE_NAMES, make_breakage_figures
    from .breakage import load_breakage_config, result_markdown, write_outputs

    cfg = load_breakage_config(args.config)
    table, prob, fit_table, check = write_outputs(
        args.records, cfg, args.output, args.probability, args.fit, args.markdown
    )
    outputs = {name: [f for f in args.figures if os.path.basename(f).startswith(name + ".")] for name in FIGURE_NAMES}
    make_breakage_figures(prob, fit_table, cfg["fit"]["impacts"], outputs)
    print(result_markdown(table, prob, fit_table, check, cfg), file=sys.stderr)


def register_study_commands(sub) -> None:
    """Add ``cdem study …`` to the main parser's subcommands ``sub``."""
    study = sub.add_parser("study", help="table and figure steps of the studies (called by the workflow)")
    ss = study.add_subparsers(dest="study", required=True)
    register_study(ss)
    p = ss.add_parser("convergence", help="table and figures of the convergence study")
    p.add_argument("--study", required=True, help="study file (YAML/JSON) written by the workflow")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="*", default=[])
    p.add_argument("--table", required=True, help="netCDF output")
    p.add_argument("--csv", required=True)
    p.add_argument("--figures", nargs="+", required=True, help="PNG/PDF outputs")
    p.set_defaults(func=cmd_study_convergence)
    p = ss.add_parser("stability-cell", help="one (stiffness, velocity) cell of the stability map")
    p.add_argument("--config", help="cdem YAML config (defaults: the paper's)")
    p.add_argument("--mesh", required=True)
    p.add_argument("--spring-stiffness-factor", type=float, required=True)
    p.add_argument("--velocity", type=float, required=True)
    p.add_argument("--time-step-factors", type=float, nargs="+", required=True)
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--output-interval", type=float, required=True)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_stability_cell)
    p = ss.add_parser("stability", help="table and figure of the stability map")
    p.add_argument("--cells", nargs="+", required=True)
    p.add_argument("--table", required=True)
    p.add_argument("--csv", required=True)
    p.add_argument("--figures", nargs="+", required=True)
    p.set_defaults(func=cmd_study_stability)
    p = ss.add_parser("ensemble", help="ensemble dataset from per-member summaries")
    p.add_argument("--members", nargs="+", required=True)
    p.add_argument("--seeds", nargs="+", type=int, required=True)
    p.add_argument("--spread", type=float, default=1.0)
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--csv")
    p.set_defaults(func=cmd_study_ensemble)
    p = ss.add_parser("ensemble-figures", help="Figs. 7, 10, 11 with ensemble bands")
    p.add_argument("--ensemble", required=True)
    p.add_argument("--outdir", required=True)
    p.set_defaults(func=cmd_study_ensemble_figures)
    p = ss.add_parser("model", help="model-study table and figure")
    p.add_argument("--labels", nargs="+", required=True)
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="+", required=True)
    p.add_argument("--contacts", nargs="+", required=True)
    p.add_argument("--ensemble")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--csv")
    p.add_argument("--outdir")
    p.set_defaults(func=cmd_study_model)
    p = ss.add_parser("contacts-table", help="CSV of interpenetration JSONs against end time")
    p.add_argument("contacts", nargs="+")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_contacts_table)
    p = ss.add_parser("report", help="markdown tables of an ensemble and/or model study")
    p.add_argument("--ensemble")
    p.add_argument("--model-study")
    p.set_defaults(func=cmd_study_report)
    p = ss.add_parser("paper-match-gate", help="gate A4 of the paper-match study: Galilean invariance of the damping")
    _add_config(p)
    p.add_argument("--mesh", required=True)
    p.add_argument("--damping", required=True, choices=choices("numerics", "damping"))
    p.add_argument("--local-damping", type=float, required=True, help="c_d")
    p.add_argument("--velocity", type=float, default=25.0, help="impact velocity of the elastic run, m/s")
    p.add_argument("--contact-time", type=float, default=20.0e-6, help="time at which the plane is removed, s")
    p.add_argument("--end-time", type=float, default=150.67e-6, help="end of the free flight, s")
    p.add_argument("--boost", type=float, default=100.0, help="velocity added along x, m/s")
    p.add_argument("--velocity-tolerance", type=float, default=1.0, help="m/s")
    p.add_argument("--damping-energy-tolerance", type=float, default=0.01, help="fraction of E0")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("-o", "--output", required=True, help="JSON file")
    p.set_defaults(func=cmd_study_paper_match_gate)
    p = ss.add_parser("paper-match-status", help="status JSON of one paper-match run (diverged or not)")
    p.add_argument("--setting", required=True, help="run setting (candidate without the fragment rule)")
    p.add_argument("--velocity", type=float, required=True)
    p.add_argument("--run", required=True, help="run file (empty: the run diverged)")
    p.add_argument("--log", required=True, help="log of the run (the divergence message is taken from it)")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_paper_match_status)
    p = ss.add_parser("paper-match", help="table of a paper-match stage (scores, admissibility, ranking)")
    p.add_argument("--study", required=True, help="config/paper_match.yaml")
    p.add_argument("--stage", help="the stage of the table (default: the config's stage)")
    p.add_argument(
        "--members", type=int, help="S2: member summaries per candidate (given candidate by candidate, member order)"
    )
    p.add_argument("--candidates", nargs="*", help="candidate names, one per summary")
    p.add_argument("--summaries", nargs="*", help="summary files (an empty file: a run of it diverged)")
    p.add_argument("--gates", nargs="+", required=True, help="A4 gate JSON files, one per damping level")
    p.add_argument("--a3", help="JUnit XML of the rigid-rotation test (gate A3)")
    p.add_argument("--today", help="today's config file (A5)")
    p.add_argument("--status", nargs="*", help="run status JSON files or run records (which runs diverged)")
    p.add_argument("-o", "--output", required=True, help="netCDF table")
    p.add_argument("--csv")
    p.add_argument("--markdown")
    p.set_defaults(func=cmd_study_paper_match)
    p = ss.add_parser("paper-match-refinement", help="the refinement check of the paper-match study")
    p.add_argument("--tables", nargs="+", required=True, help="stage tables (netCDF) of ref2k, ref11k, ref80k")
    p.add_argument("--records", nargs="+", required=True, help="run records of those stages")
    p.add_argument("-o", "--output", required=True, help="netCDF")
    p.add_argument("--csv")
    p.add_argument("--markdown")
    p.set_defaults(func=cmd_study_paper_match_refinement)
    p = ss.add_parser("paper-match-held-out", help="held-out checks H1-H12 on the S2 runs (after the winner)")
    p.add_argument("--table", required=True, help="the committed S2 table (CSV; rank 1 is the winner)")
    p.add_argument("--candidates", nargs="+", required=True, help="the winner and today's model")
    p.add_argument("--members", type=int, required=True, help="number of S2 members (the winner runs on all)")
    p.add_argument(
        "--reference-members",
        type=int,
        nargs="+",
        help="member indices (from 0) of today's model's runs at every velocity (default: all members)",
    )
    p.add_argument("--summaries", nargs="+", required=True, help="member summaries, candidate by candidate")
    p.add_argument("--records", nargs="+", required=True, help="the members' run records (H12)")
    p.add_argument("-o", "--output", required=True, help="JSON")
    p.add_argument("--markdown", required=True)
    p.set_defaults(func=cmd_study_paper_match_held_out)
    p = ss.add_parser(
        "paper-targets", help="the paper's statements on the ensemble mean of member summaries (all six velocities)"
    )
    p.add_argument("--summaries", nargs="+", required=True, help="member summaries (cdem study records-summary)")
    p.add_argument("-o", "--output", required=True, help="markdown")
    p.add_argument("--json", help="the report as JSON")
    p.add_argument("--title", help="the markdown's heading")
    p.set_defaults(func=cmd_study_paper_targets)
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
    p = ss.add_parser("numerics-check-record", help="the compact record (CSV) of one numerics-check run")
    p.add_argument("--config", required=True, help="config/numerics_check.yaml")
    p.add_argument("--run", required=True)
    p.add_argument("--fragments", nargs="+", required=True, help="fragments files, one per rule")
    p.add_argument("--rules", nargs="+", required=True, help="the fragment rule of each fragments file")
    p.add_argument("--model", required=True)
    p.add_argument("--numerics", required=True)
    p.add_argument("--member", type=int, required=True)
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_numerics_check_record)
    p = ss.add_parser("numerics-check", help="records, comparisons and verdict of the numerics accuracy check")
    p.add_argument("--config", required=True, help="config/numerics_check.yaml")
    p.add_argument("--records", nargs="+", required=True, help="record CSVs (cdem study numerics-check-record)")
    p.add_argument("-o", "--output", required=True, help="all records in one CSV")
    p.add_argument("--comparison", required=True, help="comparison CSV")
    p.add_argument("--markdown", required=True, help="verdict (markdown)")
    p.set_defaults(func=cmd_study_numerics_check)
    p = ss.add_parser("breakage-record", help="the compact record (CSV) of one breakage-probability run")
    p.add_argument("--config", required=True, help="config/breakage.yaml")
    p.add_argument("--run", required=True)
    p.add_argument("--fragments", required=True, help="fragments file under the criterion's rule")
    p.add_argument("--resolution", required=True, choices=["coarse", "fine"])
    p.add_argument("--diameter", type=float, required=True, help="sphere diameter, m")
    p.add_argument("--member", type=int, required=True, help="mesh.gmsh_seed of the member")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_study_breakage_record)
    p = ss.add_parser("breakage", help="records, P_B, Vogel-Peukert fits, mesh check and figures of the breakage study")
    p.add_argument("--config", required=True, help="config/breakage.yaml")
    p.add_argument("--records", nargs="+", required=True, help="record CSVs (cdem study breakage-record)")
    p.add_argument("-o", "--output", required=True, help="all records in one CSV")
    p.add_argument("--probability", required=True, help="P_B per point (CSV)")
    p.add_argument("--fit", required=True, help="fit per (resolution, diameter) (CSV)")
    p.add_argument("--markdown", required=True, help="result (markdown)")
    p.add_argument("--figures", nargs="+", required=True, help="figure paths (master_curve.*, probability.*)")
    p.set_defaults(func=cmd_study_breakage)
