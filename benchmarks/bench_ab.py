#!/usr/bin/env python
"""Old code against new code, interleaved, so that the machine's drift falls on both.

    python benchmarks/bench_ab.py OLD_SRC NEW_SRC                       # paper mesh, 0-8 µs, 2 threads, 3 rounds
    python benchmarks/bench_ab.py /work/main/src /work/fl/src --tets 11422 --duration 10e-6 --rounds 4

``OLD_SRC`` and ``NEW_SRC`` are the ``src`` folders of two checkouts (``git worktree``).
Each round runs :mod:`bench_run` twice, once per tree, in fresh processes with that tree
first on ``PYTHONPATH``; the order alternates (A B, B A, A B, ...) so that a drift over
the sitting (benchmarks/README.md: the bare kernel drifted 30 % within minutes on the
2-core machine) does not favour one side. Every process times its own bare kernel
beside its run, as ``bench_run.py`` does. Printed: each process's ns per tet-step, its
bare kernel and its kernels; then, per round, new over old for the whole step and for
every kernel, and the median of those ratios. Run it on a quiet machine, and state the
load (printed before and after).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def one_process(src: Path, args, out: Path) -> dict:
    """One ``bench_run.py`` process on the tree ``src``; its results for the one thread count."""
    env = dict(os.environ, PYTHONPATH=str(src) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    check = subprocess.run(
        [sys.executable, "-c", "import cdem; print(cdem.__file__)"], env=env, capture_output=True, text=True, check=True
    )
    if not Path(check.stdout.strip()).resolve().is_relative_to(src.resolve()):
        raise SystemExit(f"{src}: cdem imports from {check.stdout.strip()}, not from this tree")
    cmd = [sys.executable, str(HERE / "bench_run.py"), "--tets", str(args.tets), "--duration", str(args.duration)]
    cmd += ["--velocity", str(args.velocity), "--threads", str(args.threads), "--json", str(out)]
    for s in args.set:
        cmd += ["--set", s]
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    data = json.loads(out.read_text())
    return data["threads"][str(args.threads)] | {"code_version": data.get("code_version")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("old", type=Path, help="src folder of the old tree")
    ap.add_argument("new", type=Path, help="src folder of the new tree")
    ap.add_argument("--tets", type=int, default=79901)
    ap.add_argument("--duration", type=float, default=8e-6)
    ap.add_argument("--velocity", type=float, default=150.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="config override")
    ap.add_argument("--json", help="also write every process's results as JSON")
    args = ap.parse_args(argv)
    for src in (args.old, args.new):
        if not (src / "cdem" / "__init__.py").is_file():
            ap.error(f"{src}: not a src folder with the cdem package")

    print(f"load average before: {os.getloadavg()[0]:.2f}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            order = ("old", "new") if r % 2 == 0 else ("new", "old")
            got = {}
            for side in order:
                res = one_process(getattr(args, side), args, Path(tmp) / f"{r}_{side}.json")
                got[side] = res
                print(
                    f"round {r + 1} {side}: {res['ns_per_tet_step']:.1f} ns/tet-step, bare {res['bare_ns']:.1f} "
                    f"({res['steps']} steps, code {res['code_version']}); "
                    + ", ".join(f"{k} {v:.1f}" for k, v in res["kernels_ns"].items()),
                    flush=True,
                )
            rows.append(got)
    print(f"load average after: {os.getloadavg()[0]:.2f}")

    def show(label, get):
        """new / old of ``get(result)`` in every round, and their median."""
        per = [get(row["new"]) / get(row["old"]) for row in rows]
        print(f"  {label} {', '.join(f'{x:.3f}' for x in per)}  (median {statistics.median(per):.3f})")

    print("\nnew / old, per round:")
    show("whole step", lambda res: res["ns_per_tet_step"])
    show("bare kernel", lambda res: res["bare_ns"])
    for key, prefix in (("kernels_ns", ""), ("bare_kernels_ns", "bare ")):  # the run's kernels, the bare kernel's
        for name in sorted(set(rows[0]["old"].get(key, {})) & set(rows[0]["new"].get(key, {}))):
            show(prefix + name, lambda res, key=key, name=name: res[key][name])
    if args.json:
        Path(args.json).write_text(
            json.dumps({"args": vars(args) | {"old": str(args.old), "new": str(args.new)}, "rounds": rows}, indent=1)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
