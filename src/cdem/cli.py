"""Command line: ``cdem mesh | run | fragments | summary | figures | inspect | contacts | …``.

The stage commands are MODEL.md §8's; ``cdem study …`` (the studies' table and figure
steps that the workflow rules call) and ``cdem records …`` live in
:mod:`cdem.studies.cli` and are registered here (one entry point for everything).

A command here parses its arguments, checks them and calls the package; nothing that
shapes an output is computed here, so this file is not part of any code version
(:data:`cdem.io.CORE_FILES`): editing a command's help or message reruns nothing.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys

from .errors import CdemError


def _config(args):
    from .config import load_config

    return load_config(args.config, args.set or ())


def _add_config(p):
    p.add_argument("--config", "-c", help="YAML config file (empty or missing keys take the paper's values)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override one config key (repeatable)")


def _check_output(path):
    """Refuse an output path that can never be written, before any work is done."""
    from .io import CdemInputError

    if os.path.isdir(path):
        raise CdemInputError(f"{path}: is a directory, expected an output file name")
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise CdemInputError(f"{path}: cannot create the output, {parent} is not a directory")


def _threads(n):
    """Set numba's thread count before any kernel runs (Snakemake does not)."""
    if n is None:
        return
    import numba

    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


def _report_threads():
    """Log the numba threads the run's parallel kernels used (checked by tests/test_slurm.py)."""
    import numba

    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel kernel has run
        layer = "none"
    print(
        f"numba threads: {numba.get_num_threads()} (NUMBA_NUM_THREADS={numba.config.NUMBA_NUM_THREADS}, "
        f"threading layer {layer})",
        file=sys.stderr,
    )


def cmd_mesh(args):
    from .api import make_mesh

    cfg = _config(args)
    _check_output(args.output)
    ds = make_mesh(cfg, args.output)
    print(f"wrote {args.output}: {ds.sizes['tet']} tets, {ds.sizes['node']} nodes", file=sys.stderr)


def cmd_run(args):
    from .io import CdemInputError
    from .runcache import simulate_cached

    cfg = _config(args)
    if not (args.velocity > 0 and math.isfinite(args.velocity)):
        raise CdemInputError(f"--velocity {args.velocity:g}: must be a finite number > 0 (m/s)")
    if args.threads is not None and args.threads < 1:
        raise CdemInputError(f"--threads {args.threads}: must be >= 1")
    if not os.path.isfile(args.mesh):
        raise CdemInputError(f"{args.mesh}: no such mesh file")
    _check_output(args.output)
    _threads(args.threads)
    ds, cached = simulate_cached(
        cfg, args.mesh, args.velocity, args.output, progress=not args.quiet, use_cache=not args.no_cache
    )
    _report_threads()
    e0 = float(ds.initial_kinetic_energy)
    print(
        f"wrote {args.output}: v = {args.velocity:g} m/s, {int(ds.n_steps)} steps of {float(ds.time_step):.3e} s "
        f"in {float(ds.wall_time):.1f} s; D_f = {100 * float(ds.fracture_degree[-1]):.2f} %, "
        f"D_d = {100 * float(ds.damage_degree[-1]):.2f} %, max |residual| = "
        f"{100 * float(abs(ds.energy_residual).max()) / e0:.3f} % of E0",
        file=sys.stderr,
    )
    if cached is not None:
        print(f"  a copy of {cached} (CDEM_RUN_CACHE): nothing simulated, the wall time is that run's", file=sys.stderr)


def cmd_fragments(args):
    from .api import fragments_file

    _check_output(args.output)
    ds = fragments_file(args.run, args.output, rule=args.rule)
    print(
        f"wrote {args.output}: {int(ds.fragment_count)} fragments, D50 = {1e3 * float(ds.d50):.3f} mm", file=sys.stderr
    )


def cmd_fragments_crosscheck(args):
    from .api import crosscheck_file
    from .post.kinematic import crosscheck_table

    if args.output:
        _check_output(args.output)
    ds = crosscheck_file(args.run, args.output, args.velocity_tolerance, args.gap_tolerance)
    print(crosscheck_table(ds), end="")


def cmd_fragments_crosscheck_report(args):
    """The cross-checks of many runs side by side (a file's label: ``--labels``, else its folder's name)."""
    from pathlib import Path

    import xarray as xr

    from .io import write_text_atomic
    from .post.kinematic import crosscheck_overview

    paths, empty, datasets = [Path(p) for p in args.crosschecks], [], []
    labels = args.labels or [p.parent.name for p in paths]
    if len(labels) != len(paths):
        raise CdemError(f"{len(labels)} --labels for {len(paths)} files")
    for p, label in zip(paths, labels):  # every file checked before anything is written
        if not p.is_file():
            raise CdemError(f"{p}: no such file")
        if p.stat().st_size == 0:
            empty.append(p)
            continue
        try:
            ds = xr.load_dataset(p)
        except Exception as exc:
            raise CdemError(f"{p}: not a readable netCDF file ({exc})") from exc
        if "definition" not in ds.coords or "reference_velocity_tolerance" not in ds.attrs:
            raise CdemError(f"{p}: not a cross-check (cdem fragments-crosscheck)")
        datasets.append((label, ds))
    text = crosscheck_overview([ds for _, ds in datasets], [label for label, _ in datasets])
    if empty:
        text += f"\nNot shown (the run diverged, empty cross-check): {', '.join(map(str, empty))}\n"
    if args.output:
        write_text_atomic(text, args.output)
    print(text, end="")


def cmd_summary(args):
    from .post.summary import write_summary

    _check_output(args.output)
    write_summary(args.runs, args.fragments, args.output, args.csv)
    print(f"wrote {args.output}" + (f" and {args.csv}" if args.csv else ""), file=sys.stderr)


def cmd_figures(args):
    from .plot.figures import make_figures

    make_figures(args.summary, args.runs, args.fragments, args.outdir)
    print(f"wrote figures to {args.outdir}", file=sys.stderr)


def cmd_inspect(args):
    from .inspect import describe
    from .io import open_cdem_dataset

    ds = open_cdem_dataset(args.file, None)
    print(describe(ds, args.file))


def cmd_progress(args):
    from .config import load_config
    from .inspect import progress_report

    duration = args.duration if args.duration is not None else load_config(None, ())["scene"]["duration"]
    print(progress_report(args.paths, duration))


def cmd_export(args):
    from .post.export import export_run

    for path in export_run(args.run, args.output, args.fragments):
        print(f"wrote {path}", file=sys.stderr)


def cmd_figures3d(args):
    from .io import CdemInputError
    from .plot.render3d import render_panels, render_run_figures

    fragments = args.fragments or [None] * len(args.runs)
    labels = args.labels or [os.path.splitext(os.path.basename(p))[0].lstrip("v") for p in args.runs]
    if not (len(fragments) == len(labels) == len(args.runs)):
        raise CdemInputError("--runs, --fragments and --labels must have one entry per run, in the same order")
    if args.panels:
        written = render_panels(args.runs, fragments, labels, args.outdir)
    else:
        written = [
            p
            for run, frag, label in zip(args.runs, fragments, labels)
            for p in render_run_figures(run, frag, args.outdir, label)
        ]
    for path in written:
        print(f"wrote {path}", file=sys.stderr)


def cmd_contacts(args):
    import json

    from .io import open_cdem_dataset, write_text_atomic
    from .post.diagnostics import run_interpenetrations

    _check_output(args.output)
    out = run_interpenetrations(open_cdem_dataset(args.run, "run"))
    out["run"] = str(args.run)
    write_text_atomic(json.dumps(out, indent=1), args.output)
    print(json.dumps(out), file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .config import choices
    from .studies import cli as studies_cli

    parser = argparse.ArgumentParser(prog="cdem", description="CDEM impact crushing of brittle particles")
    parser.add_argument("--version", action="version", version=f"cdem {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("mesh", help="mesh the sphere (gmsh) into a UGRID netCDF file")
    _add_config(p)
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_mesh)

    p = sub.add_parser("run", help="simulate one impact velocity")
    _add_config(p)
    p.add_argument("--mesh", required=True, help="mesh file from `cdem mesh`")
    p.add_argument("--velocity", type=float, required=True, help="impact velocity, m/s")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="simulate even where the run cache (CDEM_RUN_CACHE) has the run (the numba warm-up runs)",
    )
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("fragments", help="fragment table, grading curve and D50 of a run")
    p.add_argument("run")
    p.add_argument(
        "--rule",
        choices=choices("numerics", "fragment_rule"),
        help="fragment rule (default: the run's numerics.fragment_rule)",
    )
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_fragments)

    p = sub.add_parser(
        "fragments-crosscheck",
        help="a run's fragments under both connectivity rules and the kinematic definition (cdem.post.kinematic)",
    )
    p.add_argument("run")
    p.add_argument(
        "--velocity-tolerance",
        type=float,
        nargs="+",
        metavar="ETA",
        help="relative speeds of a bonded node pair over the impact speed (default 0.005 0.01 0.02 0.05; "
        "the rules are compared with 0.01, or with the first if 0.01 is not given)",
    )
    p.add_argument("--gap-tolerance", type=float, help="closed pair: distance over the face size (default 0.02)")
    p.add_argument("-o", "--output", help="also write the table as netCDF")
    p.set_defaults(func=cmd_fragments_crosscheck)

    p = sub.add_parser(
        "fragments-crosscheck-report",
        help="many runs' cross-checks side by side, and which connectivity rule the kinematics support",
    )
    p.add_argument("crosschecks", nargs="+", help="cross-check files (each labelled by its folder's name)")
    p.add_argument("--labels", nargs="+", help="one label per file instead (e.g. the mesh member)")
    p.add_argument("-o", "--output", help="also write the markdown here")
    p.set_defaults(func=cmd_fragments_crosscheck_report)

    p = sub.add_parser("summary", help="one dataset over impact velocity from runs and fragments")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="+", required=True)
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--csv", help="also the run table (one row per velocity, beside the paper's values) as CSV")
    p.set_defaults(func=cmd_summary)

    p = sub.add_parser("figures", help="Figs. 6-12 of the paper from the datasets")
    p.add_argument("--summary", required=True)
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="+", required=True)
    p.add_argument("--outdir", required=True)
    p.set_defaults(func=cmd_figures)

    p = sub.add_parser("inspect", help="print a readable summary of any cdem dataset")
    p.add_argument("file")
    p.set_defaults(func=cmd_inspect)

    p = sub.add_parser(
        "progress",
        help="how far the runs in progress have got, from their checkpoints (no physics shown)",
    )
    p.add_argument("paths", nargs="+", help="checkpoint files, or folders searched for .*.checkpoint.npz")
    p.add_argument("--duration", type=float, help="the runs' simulated time in s (default: scene.duration's default)")
    p.set_defaults(func=cmd_progress)

    p = sub.add_parser("export", help="a run's blocks and interfaces as VTU/PVD files for ParaView")
    p.add_argument("run")
    p.add_argument("-o", "--output", required=True, help="base path (or a directory) of the VTU/PVD files")
    p.add_argument("--fragments", help="fragments file of the run (fragment ids and sizes; default: from the run)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("figures3d", help="Figs. 4 and 5 (fragments, damage section) of runs, rendered headless")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="+", help="fragments files, one per run")
    p.add_argument("--labels", nargs="+", help="velocity labels of the file names (default: from the run file names)")
    p.add_argument("--outdir", required=True)
    p.add_argument(
        "--panels",
        action="store_true",
        help="all runs side by side (fig04_fragments.png, fig05_damage.png) instead of one figure pair per run",
    )
    p.set_defaults(func=cmd_figures3d)

    p = sub.add_parser("contacts", help="interpenetration of never-neighbour blocks at the end of a run (JSON)")
    p.add_argument("run")
    p.add_argument("-o", "--output", required=True, help="JSON file")
    p.set_defaults(func=cmd_contacts)

    studies_cli.register_study_commands(sub)
    studies_cli.register(sub)
    return parser


def main(argv=None) -> int:
    """Run one command; the exit codes are :mod:`cdem.errors`' (0 done, 2 bad input, 3 the
    run diverged, 4 a check found differences; a bug's traceback goes through with 1)."""
    from .errors import EXIT_DIFFERENT, EXIT_DIVERGED, EXIT_OK, EXIT_USER_ERROR, DifferenceFound
    from .sim.solver import SimulationDiverged

    args = build_parser().parse_args(argv)
    sub = {"study": getattr(args, "study", None), "records": getattr(args, "records", None)}.get(args.command)
    command = f"{args.command} {sub}" if isinstance(sub, str) else args.command  # e.g. "study keep"
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    try:
        args.func(args)
    except BrokenPipeError:  # the reader (e.g. `| head`) stopped reading: not an error
        sys.stderr.close()
        return EXIT_OK
    except DifferenceFound as exc:  # a comparison found differences, named in the message
        print(f"cdem {command}: {exc}", file=sys.stderr)
        return EXIT_DIFFERENT
    except CdemError as exc:  # bad input, named in the message
        print(f"cdem {command}: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except SimulationDiverged as exc:
        print(f"cdem {command}: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except OSError as exc:  # unwritable output, permission denied, disk full...
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"cdem {command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
