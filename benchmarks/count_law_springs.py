#!/usr/bin/env python
"""Counts, not timings: how many springs the elastic pass hands to the full interface law
per step, by kind, over an impact (what ``spring_law`` works on).

    python benchmarks/count_law_springs.py                    # 11,422 target tets, 150 m/s, 0-20 µs
    python benchmarks/count_law_springs.py --tets 79901 --duration 8e-6

Per simulated microsecond, the mean per tet over its steps of: the springs handed to the
full law, the broken ones among them (and those carrying a contact force), the
softening ones, the ones newly over their strength, and all broken springs.  Counts do
not depend on the machine or its load; one thread is used.
"""

from __future__ import annotations

import argparse

import numba
import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tets", type=int, default=11422)
    ap.add_argument("--velocity", type=float, default=150.0)
    ap.add_argument("--duration", type=float, default=20e-6)
    ap.add_argument("--config", default="config/config.yaml")
    args = ap.parse_args(argv)
    numba.set_num_threads(1)

    from cdem.config import load_config
    from cdem.mesh import mesh_from_config
    from cdem.sim.solver import Parameters, impact_simulation

    cfg = load_config(args.config, [f"mesh.target_tets={args.tets}"])
    points, tets, _ = mesh_from_config(cfg)
    sim = impact_simulation(points, tets, Parameters.from_config(cfg), args.velocity)
    nt, ns = sim.blocks.n_tets, sim.active.shape[0]
    print(f"{nt} tets, {ns} springs ({ns / nt:.2f} per tet), dt {sim.dt:.3e} s; per tet, mean over each µs:")
    print("  t (µs)   to the law   broken (loaded)   softening   newly over   all broken")
    per_us = max(1, round(1e-6 / sim.dt))
    while sim.time < args.duration:
        acc = np.zeros(6)
        for _ in range(per_us):
            sim.step(1)
            a, broken = sim.active, sim.broken != 0
            soft = (sim.softening_t != 0) | (sim.softening_c != 0)
            acc += (
                a.sum(),
                (a & broken).sum(),
                (a & broken & (sim.fn > 0)).sum(),
                (a & ~broken & soft).sum(),
                (a & ~broken & ~soft).sum(),
                broken.sum(),
            )
        r = acc / per_us / nt
        print(
            f"  {sim.time * 1e6:6.1f}   {r[0]:10.3f}   {r[1]:6.3f} ({r[2]:.3f})   {r[3]:9.3f}   {r[4]:10.4f}   {r[5]:10.3f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
