"""The paper-match study's ``cdem study …`` commands (gate, run status, stage tables,
refinement, held-out checks, the paper's statements; :mod:`cdem.studies.paper_match`).
Registered by :mod:`cdem.studies.cli`."""

from __future__ import annotations

import sys

from ..cli import _add_config, _check_output, _threads
from ..config import choices
from ..paper import PAPER_DURATION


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


def register_study(ss) -> None:
    """Add the paper-match study's ``cdem study …`` commands to the study subparsers ``ss``."""
    p = ss.add_parser("paper-match-gate", help="gate A4 of the paper-match study: Galilean invariance of the damping")
    _add_config(p)
    p.add_argument("--mesh", required=True)
    p.add_argument("--damping", required=True, choices=choices("numerics", "damping"))
    p.add_argument("--local-damping", type=float, required=True, help="c_d")
    p.add_argument("--velocity", type=float, default=25.0, help="impact velocity of the elastic run, m/s")
    p.add_argument("--contact-time", type=float, default=20.0e-6, help="time at which the plane is removed, s")
    p.add_argument(
        "--end-time", type=float, default=PAPER_DURATION, help="end of the free flight, s (the paper's duration)"
    )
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
