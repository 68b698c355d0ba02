#!/usr/bin/env python
"""Throughput benchmark of the CDEM step (all physics on) and of numba compilation.

For each target tet count it meshes the 10 mm sphere, sets up the 150 m/s impact,
advances into the middle of the impact (springs loaded and breaking), and times the
step as a real run does it: chunks of one output interval (0.5 us) with the last step
recorded and the statistics sampled.  Reports ns per tet-step, steps/s and the
projected wall time of one full 150.67 us run on each thread count, a per-kernel
split on 1 thread, and the cold/cached numba compile time (two subprocesses sharing
a fresh NUMBA_CACHE_DIR).

    python benchmarks/bench_kernel.py                 # 10k, 40k, 80k tets; 1 and 2 threads
    python benchmarks/bench_kernel.py --quick         # 5k-tet smoke run
    python benchmarks/bench_kernel.py --json out.json
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import platform
import statistics as pystats
import subprocess
import sys
import tempfile
import time

DURATION = 150.67e-6  # s, one full impact run
OUTPUT_INTERVAL = 0.5e-6  # s, statistics sampling interval of a real run
VELOCITY = 150.0  # m/s
DIAMETER = 0.01  # m
ADVANCE_STEPS = 300  # default steps into the impact before timing (--advance)
REPS = 3

# figures of the 2-core development machine of 2026-12-15 (ns per tet-step), kept in the
# JSON for context only: machines differ by 2-3x, so the table compares each figure
# with the bare kernel timed here, in this process, on the same mesh and thread count
REFERENCE_MACHINE_NS = {"target": {1: 150.0, 2: 90.0}, "bare_kernel": {1: 85.0, 2: 48.0}}


# ---------------------------------------------------------------------- helpers
def _chunks(total: int, k: int) -> list[int]:
    """Split ``total`` steps into output-interval chunks of ``k`` (last one shorter)."""
    out = [k] * (total // k)
    if total % k:
        out.append(total % k)
    return out


def _timed_run(sim, chunks) -> float:
    """Wall time of stepping ``chunks`` with statistics after each chunk (a real run)."""
    t0 = time.perf_counter()
    for n in chunks:
        sim.step(n, record_last=True)
        sim.statistics()
    return time.perf_counter() - t0


def _kernel_group(name: str) -> str:
    if "block" in name:
        return "block"
    if "node" in name:
        return "node"
    return "spring"  # spring_forces, or face_normals / elastic_springs / spring_law


def _kernel_split(sim, chunks) -> dict[str, float]:
    """Seconds spent in each numba kernel while ``sim.step`` advances ``chunks``.

    Every jitted function of :mod:`cdem.sim.kernels` is wrapped (temporarily) by a timer, so
    the kernels run exactly as ``Simulation.step`` calls them, with its arguments, and
    the split follows the solver if its kernel set changes.  No statistics are taken.
    """
    from cdem.sim import kernels

    originals = {n: f for n, f in vars(kernels).items() if hasattr(f, "py_func") and hasattr(f, "signatures")}
    spent = dict.fromkeys(originals, 0.0)
    pc = time.perf_counter

    def wrap(name, fn):
        def timed(*args, **kw):
            t0 = pc()
            out = fn(*args, **kw)
            spent[name] += pc() - t0
            return out

        return timed

    try:
        for n, f in originals.items():
            setattr(kernels, n, wrap(n, f))
        for n in chunks:
            sim.step(n, record_last=True)
    finally:
        for n, f in originals.items():
            setattr(kernels, n, f)
    return {n: t for n, t in spent.items() if t > 0}


def _loadavg() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def _code_version() -> str:
    """Git commit of the package, with '+dirty(kernels.py ...)' when the sources differ."""
    import cdem

    src = os.path.dirname(os.path.abspath(cdem.__file__))
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=src, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "."], cwd=src, capture_output=True, text=True, check=True
        ).stdout.split("\n")
        files = sorted(os.path.basename(ln[3:]) for ln in dirty if ln.strip())
        return head + (f"+dirty({', '.join(files)})" if files else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _fmt_time(s: float) -> str:
    if s < 120:
        return f"{s:.1f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"


# ---------------------------------------------------------------------- throughput
def bench_size(target: int, steps: int, threads: list[int], advance: int = 300) -> dict:
    import numba
    import numpy as np
    from bench_run import bare_kernel_ns  # beside this script (benchmarks/ is on sys.path)

    from cdem.mesh import sphere_mesh
    from cdem.sim.solver import Parameters, impact_simulation

    t0 = time.perf_counter()
    points, tets, info = sphere_mesh(DIAMETER, target_tets=target)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = impact_simulation(points, tets, Parameters(), VELOCITY)
    t_setup = time.perf_counter() - t0
    n_tets = int(sim.blocks.n_tets)
    dt = float(sim.dt)
    full_steps = int(math.ceil(DURATION / dt - 1e-9))
    k = max(1, int(round(OUTPUT_INTERVAL / dt)))
    chunks = _chunks(steps, k)

    # into the impact (on the most threads available: just getting there); every timing
    # below starts from a copy of this state, so each thread count and repetition does
    # exactly the same work
    numba.set_num_threads(max(threads))
    sim.step(1, record_last=True)  # loads/compiles the kernels
    sim.statistics()
    sim.step(advance - 1, record_last=True)
    sim.statistics()
    snapshot = copy.deepcopy(sim)
    broken_before = int((sim.broken != 0).sum())

    res = {
        "target_tets": target,
        "n_tets": n_tets,
        "n_nodes": int(sim.blocks.n_nodes),
        "n_springs": int(sim.blocks.n_springs),
        "dt": dt,
        "full_run_steps": full_steps,
        "output_interval_steps": k,
        "timed_steps": steps,
        "advance_steps": advance,
        "mesh_s": t_mesh,
        "setup_s": t_setup,
        "threads": {},
        "loadavg_start": _loadavg(),
    }
    for nt in threads:
        numba.set_num_threads(nt)
        _timed_run(copy.deepcopy(snapshot), _chunks(min(steps, 2 * k), k))  # warm-up on this thread count
        times = [_timed_run(copy.deepcopy(snapshot), chunks) for _ in range(REPS)]
        med = pystats.median(times)
        ns = med / (steps * n_tets) * 1e9
        bare = bare_kernel_ns(points, tets)  # the floor of the data layout, this machine, nt threads
        res["threads"][str(nt)] = {
            "bare_ns_per_tet_step": bare,
            "times_bare": ns / bare,
            "ns_per_tet_step": ns,
            "best_ns_per_tet_step": min(times) / (steps * n_tets) * 1e9,
            "steps_per_s": steps / med,
            "full_run_s": full_steps * med / steps,
            "rep_s": times,
        }

    # per-kernel split on 1 thread (no statistics: kernels only)
    numba.set_num_threads(1)
    _kernel_split(copy.deepcopy(snapshot), _chunks(min(steps, 2 * k), k))  # warm-up
    splits = [_kernel_split(copy.deepcopy(snapshot), chunks) for _ in range(REPS)]
    names = sorted(set().union(*splits))
    per_kernel = {n: pystats.median(sp.get(n, 0.0) for sp in splits) / (steps * n_tets) * 1e9 for n in names}
    groups = {"block": 0.0, "spring": 0.0, "node": 0.0}
    for n, v in per_kernel.items():
        groups[_kernel_group(n)] += v
    groups["sum"] = sum(per_kernel.values())
    res["kernel_split_1thread_ns"] = groups
    res["kernels_1thread_ns"] = per_kernel
    res["broken_springs_at_timing_start"] = broken_before
    res["broken_springs_at_end"] = int((sim.broken != 0).sum())
    res["steps_simulated"] = int(sim.n_steps)
    res["finite"] = bool(np.isfinite(sim.x).all())
    return res


# ---------------------------------------------------------------------- compile time
_CHILD = r"""
import json, time
t0 = time.perf_counter()
from cdem.mesh import box_mesh
from cdem.sim.solver import Parameters, impact_simulation
from cdem.sim import kernels
t_import = time.perf_counter() - t0
points, tets = box_mesh(2, 2, 2, 1e-3, 1e-3, 1e-3)
sim = impact_simulation(points, tets, Parameters(), 150.0)
t0 = time.perf_counter()
sim.step(1, record_last=True)
t_first = time.perf_counter() - t0
t0 = time.perf_counter()
sim.step(1, record_last=True)
t_second = time.perf_counter() - t0
used = {n: f for n, f in vars(kernels).items() if hasattr(f, "py_func") and hasattr(f, "stats") and f.signatures}
hits = {n: sum(f.stats.cache_hits.values()) for n, f in used.items()}
miss = {n: sum(f.stats.cache_misses.values()) for n, f in used.items()}
print("RESULT " + json.dumps(dict(import_s=t_import, first_step_s=t_first, second_step_s=t_second,
                                  cache_hits=hits, cache_misses=miss)))
"""


def bench_compile() -> dict:
    with tempfile.TemporaryDirectory(prefix="cdem_numba_cache_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = {}
        for label in ("cold", "cached"):
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise RuntimeError(f"compile-time subprocess ({label}) failed:\n{proc.stderr}")
            line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")][-1]
            out[label] = json.loads(line[7:])
            out[label]["process_wall_s"] = wall
        out["compile_s"] = out["cold"]["first_step_s"] - out["cached"]["first_step_s"]
        out["cached_is_compile_free"] = sum(out["cached"]["cache_misses"].values()) == 0 and all(
            v > 0 for v in out["cached"]["cache_hits"].values()
        )
        return out


# ---------------------------------------------------------------------- report
def print_report(results: list[dict], comp: dict | None, threads: list[int], flush: bool = False) -> None:
    print()
    print("Mesh and time step")
    print(f"{'target':>8} {'n_tets':>8} {'springs':>8} {'dt (ns)':>9} {'full-run steps':>15} {'steps/0.5us':>12}")
    for r in results:
        print(
            f"{r['target_tets']:>8} {r['n_tets']:>8} {r['n_springs']:>8} {r['dt'] * 1e9:>9.3f} "
            f"{r['full_run_steps']:>15} {r['output_interval_steps']:>12}"
        )
    print()
    print(
        "All physics on (fracture, wall, damping, statistics every 0.5 us); median of "
        f"{REPS} x {results[0]['timed_steps'] if results else 0} steps after {ADVANCE_STEPS} steps of impact"
    )
    hdr = (
        f"{'n_tets':>8} {'thr':>3} {'ns/tet-step':>12} {'(best)':>7} {'bare here':>10} {'x bare':>7} {'steps/s':>9} "
        f"{'full run':>10}"
    )
    print(hdr)
    for r in results:
        for nt in threads:
            t = r["threads"][str(nt)]
            print(
                f"{r['n_tets']:>8} {nt:>3} {t['ns_per_tet_step']:>12.1f} {t['best_ns_per_tet_step']:>7.1f} "
                f"{t['bare_ns_per_tet_step']:>10.1f} {t['times_bare']:>7.2f} "
                f"{t['steps_per_s']:>9.1f} {_fmt_time(t['full_run_s']):>10}"
            )
        if len(threads) > 1 and "1" in r["threads"] and "2" in r["threads"]:
            sp = r["threads"]["1"]["ns_per_tet_step"] / r["threads"]["2"]["ns_per_tet_step"]
            print(f"{'':>8} 2-thread speed-up {sp:.2f}x")
    print()
    print("Per-kernel split, 1 thread (ns per tet-step, time inside each kernel as sim.step calls it, no statistics)")
    print(f"{'n_tets':>8} {'block':>8} {'spring':>8} {'node':>8} {'sum':>8} {'stats+py':>9}")
    for r in results:
        s = r["kernel_split_1thread_ns"]
        rest = r["threads"]["1"]["ns_per_tet_step"] - s["sum"] if "1" in r["threads"] else float("nan")
        print(
            f"{r['n_tets']:>8} {s['block']:>8.1f} {s['spring']:>8.1f} {s['node']:>8.1f} {s['sum']:>8.1f} {rest:>9.1f}"
        )
        print(f"{'':>8} " + ", ".join(f"{n} {v:.1f}" for n, v in r["kernels_1thread_ns"].items()))
    print()
    for r in results:
        print(
            f"  {r['n_tets']} tets: broken springs {r['broken_springs_at_timing_start']} at timing start -> "
            f"{r['broken_springs_at_end']} after {r['steps_simulated']} steps; mesh {r['mesh_s']:.1f} s, "
            f"setup {r['setup_s']:.1f} s; load average at start {r['loadavg_start']}"
        )
    print_compile(comp)
    if flush:
        sys.stdout.flush()


def print_compile(comp: dict | None) -> None:
    if comp is not None and "error" in comp:
        print("\nnumba compile: FAILED\n" + comp["error"])
    elif comp is not None:
        c, w = comp["cold"], comp["cached"]
        print()
        print("numba compile (tiny 48-tet model, first step in a fresh process)")
        print(
            f"  cold cache   : first step {c['first_step_s']:7.2f} s   (import {c['import_s']:.2f} s, process {c['process_wall_s']:.1f} s)"
        )
        print(
            f"  cached       : first step {w['first_step_s']:7.2f} s   (import {w['import_s']:.2f} s, process {w['process_wall_s']:.1f} s)"
        )
        print(
            f"  compile time : {comp['compile_s']:7.2f} s   cached run compile-free: {comp['cached_is_compile_free']}"
            f" (cache hits {sum(w['cache_hits'].values())}, misses {sum(w['cache_misses'].values())})"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 40000, 80000], help="target tet counts")
    ap.add_argument("--steps", type=int, default=200, help="timed steps per repetition")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="numba thread counts")
    ap.add_argument(
        "--advance",
        type=int,
        default=ADVANCE_STEPS,
        help="steps into the 150 m/s impact before timing (300: fracture onset; "
        "3000: fragmentation, about half the springs broken)",
    )
    ap.add_argument("--quick", action="store_true", help="5k-tet smoke run")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time subprocesses")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    args = ap.parse_args(argv)
    sizes = [5000] if args.quick else args.sizes

    import numba

    avail = numba.config.NUMBA_NUM_THREADS
    threads = [t for t in args.threads if 1 <= t <= avail]
    if len(threads) < len(args.threads):
        print(f"note: only {avail} numba threads available; skipping {sorted(set(args.threads) - set(threads))}")
    code = _code_version()
    load0 = _loadavg()
    print(
        f"cdem kernel benchmark: python {platform.python_version()}, numba {numba.__version__}, "
        f"{os.cpu_count()} CPUs; code {code}; load average {load0}"
    )

    results = []
    for n in sizes:
        t0 = time.perf_counter()
        print(f"  size {n} ...", flush=True)
        r = bench_size(n, args.steps, threads, args.advance)
        print(f"  size {n}: {r['n_tets']} tets done in {time.perf_counter() - t0:.1f} s", flush=True)
        results.append(r)
    print_report(results, None, threads, flush=True)  # throughput first: a compile failure must not lose it
    comp = None
    if not args.no_compile:
        try:
            comp = bench_compile()
        except Exception as exc:  # noqa: BLE001 - report, keep the throughput results
            comp = {"error": str(exc)}
    try:
        layer = numba.threading_layer()
    except ValueError:
        layer = "unknown"
    load1 = _loadavg()
    print_compile(comp)
    print(
        f"\nthreading layer {layer}; load average before {load0}, after {load1} "
        f"(other processes on the machine inflate the figures)"
    )
    if args.json:
        payload = dict(
            machine=dict(
                cpus=os.cpu_count(),
                python=platform.python_version(),
                numba=numba.__version__,
                threading_layer=layer,
                platform=platform.platform(),
                loadavg_before=load0,
                loadavg_after=load1,
            ),
            code_version=code,
            reference_machine_ns=REFERENCE_MACHINE_NS,
            duration_s=DURATION,
            output_interval_s=OUTPUT_INTERVAL,
            velocity=VELOCITY,
            reps=REPS,
            sizes=results,
            compile=comp,
        )
        with open(args.json, "w") as fh:
            json.dump(payload, fh, indent=2)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
