"""Command line: ``cdem mesh | run | fragments | summary | figures | inspect`` (MODEL.md §8)."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys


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


def cmd_mesh(args):
    from .api import make_mesh

    cfg = _config(args)
    _check_output(args.output)
    ds = make_mesh(cfg, args.output)
    print(f"wrote {args.output}: {ds.sizes['tet']} tets, {ds.sizes['node']} nodes", file=sys.stderr)


def cmd_run(args):
    from .api import simulate_file
    from .io import CdemInputError

    cfg = _config(args)
    if not (args.velocity > 0 and math.isfinite(args.velocity)):
        raise CdemInputError(f"--velocity {args.velocity:g}: must be a finite number > 0 (m/s)")
    if args.threads is not None and args.threads < 1:
        raise CdemInputError(f"--threads {args.threads}: must be >= 1")
    if not os.path.isfile(args.mesh):
        raise CdemInputError(f"{args.mesh}: no such mesh file")
    _check_output(args.output)
    _threads(args.threads)
    ds = simulate_file(cfg, args.mesh, args.velocity, args.output, progress=not args.quiet)
    e0 = float(ds.initial_kinetic_energy)
    print(
        f"wrote {args.output}: v = {args.velocity:g} m/s, {int(ds.n_steps)} steps of {float(ds.time_step):.3e} s "
        f"in {float(ds.wall_time):.1f} s; D_f = {100 * float(ds.fracture_degree[-1]):.2f} %, "
        f"D_d = {100 * float(ds.damage_degree[-1]):.2f} %, max |residual| = "
        f"{100 * float(abs(ds.energy_residual).max()) / e0:.3f} % of E0",
        file=sys.stderr,
    )


def cmd_fragments(args):
    from .api import fragments_file

    _check_output(args.output)
    ds = fragments_file(args.run, args.output)
    print(f"wrote {args.output}: {int(ds.fragment_count)} fragments, D50 = {1e3 * float(ds.d50):.3f} mm", file=sys.stderr)


def cmd_summary(args):
    from .summary import write_summary

    _check_output(args.output)
    write_summary(args.runs, args.fragments, args.output)
    print(f"wrote {args.output}", file=sys.stderr)


def cmd_figures(args):
    from .figures import make_figures

    make_figures(args.summary, args.runs, args.fragments, args.outdir)
    print(f"wrote figures to {args.outdir}", file=sys.stderr)


def cmd_inspect(args):
    from .inspect import describe
    from .io import open_cdem_dataset

    ds = open_cdem_dataset(args.file, None)
    print(describe(ds, args.file))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cdem", description="CDEM impact crushing of brittle particles")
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
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("fragments", help="fragment table, grading curve and D50 of a run")
    p.add_argument("run")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_fragments)

    p = sub.add_parser("summary", help="one dataset over impact velocity from runs and fragments")
    p.add_argument("--runs", nargs="+", required=True)
    p.add_argument("--fragments", nargs="+", required=True)
    p.add_argument("-o", "--output", required=True)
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
    return parser


def main(argv=None) -> int:
    from .config import ConfigError
    from .io import CdemInputError
    from .solver import SimulationDiverged

    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (ConfigError, CdemInputError, SimulationDiverged, ValueError) as exc:
        print(f"cdem {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # unwritable output, permission denied, disk full...
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"cdem {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
