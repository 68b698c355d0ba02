#!/usr/bin/env python
"""The memory traffic each pass of a step must move, and the floor it sets.

    python benchmarks/traffic.py                       # default mesh (11,422 tets), 150 m/s
    python benchmarks/traffic.py --tets 79901 --steps 20

For every kernel a step calls, the arrays handed to it are recorded (of a NamedTuple such
as the spring state, the fields its source uses, :func:`used_fields`; of the rate pass,
not the arrays only another measure reads, :data:`NOT_READ`); an array whose contents the
call changed is counted as written, every other as read.  Each array is counted once per call, in full,
whatever the access pattern: the bytes a pass cannot avoid moving if every element it
reads came from memory once.  ``spring_law`` touches only the springs it is handed (and
their nodes and faces), so its arrays count in proportion to them: its bytes per
tet-step depend on the state; its coefficients are those of the full arrays.

Each array is attributed to the element it is indexed by (from its shape): per block
``t``, per face ``f``, per spring ``s``, per split node ``n``; what is none of these
(scalars, the non-local grid) counts as it is.  The coefficients (bytes per element) do
not depend on the mesh; ``benchmarks/README.md`` lists them, and
``tests/test_traffic.py`` recomputes them on a tiny model so that the table cannot rot.

A STREAM-like triad (a = b + s c over three arrays of 128 MB, larger than any last-level
cache, numba-parallel, best of 10) measures the bandwidth the machine delivers in this
process; the floor of a pass is its bytes over that bandwidth, and a kernel's achieved
bandwidth is its bytes over its time (``benchmarks/bench_run.py`` prints both).
"""

from __future__ import annotations

import argparse
import inspect
import math
import time

import numpy as np

KINDS = ("t", "f", "s", "n")


#: arrays a kernel is handed that the default model's branch does not read (the rate
#: pass reads the nodes only for the centroid measure, the springs' ends and lengths only
#: for the spring measure; ``grad`` only for its shape)
NOT_READ = {
    "interface_strain_rates": {"x", "v", "grad", "geom.node_a", "geom.node_b", "geom.length"},
}


def used_fields(fn, param, seen=None):
    """The fields of the NamedTuple parameter ``param`` that the kernel ``fn`` (a jitted
    function or a plain one) reads or writes: ``param.field`` in its source and, where it
    hands ``param`` on to another function of its module, in that function's (recursively)."""
    import re

    from cdem.sim import kernels

    py = getattr(fn, "py_func", fn)
    seen = set() if seen is None else seen
    if (py, param) in seen:
        return set()
    seen.add((py, param))
    src = inspect.getsource(py)
    fields = set(re.findall(rf"\b{param}\.(\w+)", src))
    for call, args in re.findall(r"\b(\w+)\(([^()]*)\)", src):
        helper = getattr(kernels, call, None)
        if helper is None or not callable(helper):
            continue
        names = [a.strip() for a in args.split(",")]
        if param in names:
            params = list(inspect.signature(getattr(helper, "py_func", helper)).parameters)
            i = names.index(param)
            if i < len(params):
                fields |= used_fields(helper, params[i], seen)
    return fields


def _arrays(fn, name, value):
    """(label, array) pairs of an argument: an array, or the array fields of a NamedTuple
    that the kernel uses (:func:`used_fields`)."""
    if isinstance(value, np.ndarray):
        return [(name, value)]
    if hasattr(value, "_fields"):
        used = used_fields(fn, name)
        return [
            (f"{name}.{f}", getattr(value, f))
            for f in value._fields
            if f in used and isinstance(getattr(value, f), np.ndarray)
        ]
    return []


def kind_of(array, sizes):
    """(kind, count): the element an array is indexed by, the first of its dimensions equal
    to a count of ``sizes`` ({"t": n_tets, "f": n_faces, "s": n_springs, "n": n_nodes}; the
    spring force's extra zero column counts as a spring's), and that dimension's length; or
    ("", 1) for none."""
    for dim in array.shape:
        for kind in KINDS:
            if dim == sizes[kind] or (kind == "s" and dim == sizes["s"] + 1):
                return kind, dim
    return "", 1


def wrap_kernels(wrap):
    """Replace every jitted kernel of :mod:`cdem.sim.kernels` by ``wrap(name, kernel)``;
    returns the undo.  (A jitted kernel that calls another resolved it when it was
    compiled: compile the model's kernels before wrapping.)"""
    from cdem.sim import kernels

    originals = {n: f for n, f in vars(kernels).items() if hasattr(f, "py_func") and hasattr(f, "signatures")}
    for n, f in originals.items():
        setattr(kernels, n, wrap(n, f))

    def undo():
        for n, f in originals.items():
            setattr(kernels, n, f)

    return undo


def count_traffic(sim, steps=3):
    """Per kernel, over ``steps`` steps of ``sim``: {kernel: {"read": {kind: bytes per
    element}, "write": {...}, "other": bytes, "calls": n, "active": springs handed to
    spring_law per call}} and the per-step bytes at this mesh ("bytes": total per step)."""
    b = sim.blocks
    sizes = {"t": b.n_tets, "f": b.n_faces, "s": b.n_springs, "n": b.n_nodes}
    table = {}

    def wrap(name, fn):
        params = list(inspect.signature(fn.py_func).parameters)

        def counted(*args):
            skip = NOT_READ.get(name, set())
            arrays = [pair for p, a in zip(params, args) for pair in _arrays(fn, p, a) if pair[0] not in skip]
            before = [a.copy() for _, a in arrays]
            out = fn(*args)
            row = table.setdefault(name, {"read": {}, "write": {}, "arrays": {}, "calls": 0, "bytes": 0.0})
            row["calls"] += 1
            active = args[params.index("active")] if name == "spring_law" else None
            share = (active.size / sizes["s"]) if active is not None else 1.0
            for (label, a), old in zip(arrays, before):
                written = not np.array_equal(a, old, equal_nan=True)
                if active is not None and label == "active":  # the list handed to spring_law
                    kind, count, scale = "s", a.size, 1.0
                else:
                    kind, count = kind_of(a, sizes)
                    scale = share  # spring_law: only the springs handed to it, and their nodes and faces
                row["bytes"] += a.nbytes * scale
                prev = row["arrays"].get(label)
                row["arrays"][label] = (kind, a.nbytes / count, written or bool(prev and prev[2]))
            if active is not None:
                row.setdefault("active", []).append(int(active.size))
            return out

        return counted

    undo = wrap_kernels(wrap)
    try:
        sim.step(steps)
    finally:
        undo()
    for row in table.values():
        for kind, per, written in row["arrays"].values():
            side = row["write" if written else "read"]
            side[kind] = side.get(kind, 0.0) + per
        row["bytes"] /= steps
    return table


def per_tet_step(table, sizes):
    """Bytes per tet-step of each kernel at a mesh of ``sizes``."""
    return {k: row["bytes"] / sizes["t"] for k, row in table.items()}


def coefficients(row):
    """A kernel's reads and writes as "24 t + 12 f" style sums (bytes per element)."""

    def fmt(side):
        terms = [f"{side[k]:g} {k}" for k in KINDS if side.get(k)]
        if side.get(""):
            terms.append(f"{side['']:g} B")
        return " + ".join(terms) or "0"

    return fmt(row["read"]), fmt(row["write"])


def triad_bandwidth(n=1 << 24, repeats=10, threads=None):
    """Bytes per second of a = b + s c over three float64 arrays of ``n`` (24 bytes per
    element, as STREAM counts it), numba-parallel, the best of ``repeats``."""
    import numba

    if threads is not None:
        numba.set_num_threads(threads)

    @numba.njit(parallel=True, cache=False)
    def triad(a, b, c, s):
        for i in numba.prange(a.shape[0]):
            a[i] = b[i] + s * c[i]

    a, bb, c = np.ones(n), np.full(n, 2.0), np.full(n, 0.5)  # touched: no first-use page faults
    triad(a, bb, c, 3.0)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        triad(a, bb, c, 3.0)
        best = min(best, time.perf_counter() - t0)
    return 24.0 * n / best


def markdown(table, sizes, bandwidth=None):
    lines = [
        "| kernel | reads (B per element) | writes (B per element) | B per tet-step here |"
        + (" floor (ns per tet-step) |" if bandwidth else ""),
        "| --- | --- | --- | ---: |" + (" ---: |" if bandwidth else ""),
    ]
    total = 0.0
    for name, row in sorted(table.items(), key=lambda kv: -kv[1]["bytes"]):
        r, w = coefficients(row)
        per = row["bytes"] / sizes["t"]
        total += per
        cell = f" {1e9 * per / bandwidth:.1f} |" if bandwidth else ""
        lines.append(f"| `{name}` | {r} | {w} | {per:.0f} |" + cell)
    cell = f" **{1e9 * total / bandwidth:.1f}** |" if bandwidth else ""
    lines.append(f"| **step** | | | **{total:.0f}** |" + cell)
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tets", type=int, default=11422, help="target tets of the gmsh sphere")
    parser.add_argument("--velocity", type=float, default=150.0)
    parser.add_argument("--advance", type=float, default=10e-6, help="simulated time run before counting (s)")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--no-triad", action="store_true", help="only count (no bandwidth, no floor)")
    args = parser.parse_args(argv)
    from cdem.mesh import sphere_mesh
    from cdem.sim.solver import Parameters, impact_simulation

    points, tets, _ = sphere_mesh(0.010, target_tets=args.tets)
    sim = impact_simulation(points, tets, Parameters(), args.velocity)
    sim.step(max(1, int(args.advance / sim.dt)))  # into the breaking phase
    table = count_traffic(sim, args.steps)
    b = sim.blocks
    sizes = {"t": b.n_tets, "f": b.n_faces, "s": b.n_springs, "n": b.n_nodes}
    bandwidth = None if args.no_triad else triad_bandwidth(threads=args.threads)
    active = table.get("spring_law", {}).get("active", [0])
    print(
        f"{b.n_tets} tets, {b.n_faces} faces, {b.n_springs} springs at t = {sim.time * 1e6:.1f} us; "
        f"spring_law handed {np.mean(active):.0f} springs per step"
        + (f"; triad {bandwidth / 1e9:.2f} GB/s" if bandwidth else "")
    )
    print(markdown(table, sizes, bandwidth))


if __name__ == "__main__":
    main()
