"""The studies' commands: ``cdem records …`` and ``cdem study …`` (the studies' table,
record and figure steps that the workflow rules call).

Registered on the main parser by :func:`register` and :func:`register_study_commands`;
the commands of the convergence, stability, ensemble, model, numerics-check and
breakage studies are here, those of the run records (and ``cdem records``), the
paper-match study and the fragmentation verification in :mod:`.cli_records`,
:mod:`.cli_paper_match` and :mod:`.cli_fragmentation`.
Part of the ``studies`` code version only: editing a study command reruns the study
tables that carry it, never a simulation (tests/test_io.py).
"""

from __future__ import annotations

import os
import sys

from ..cli import _threads
from ..errors import CdemError
from . import cli_fragmentation, cli_paper_match, cli_records
from .cli_records import register  # noqa: F401  (cdem records …, registered by cdem.cli)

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


def cmd_study_numerics_check_record(args):
    from ..io import write_text_atomic
    from .numerics_check import load_numerics_check_config, record

    cfg = load_numerics_check_config(args.config)
    if len(args.rules) != len(args.fragments):
        raise CdemError("give one --rules entry per --fragments file")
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
    for group in (cli_fragmentation, cli_paper_match, cli_records):
        group.register_study(ss)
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
