"""How far a fracturing run's outcome follows its last bits: one mesh, its coordinates moved
by one unit in the last place (cdem.mesh.perturb_last_bits, seeds 1..N; seed 0 is the mesh
itself), the same config, one run per realisation and velocity.

    python benchmarks/last_bit_scatter.py --config config/config.yaml --velocities 100 150 \
        --realizations 6 --jobs 2 --work /tmp/scatter -o docs/last_bit_scatter

Writes ``runs.csv`` (one row per run: the summary's quantities) and ``scatter.md`` (mean,
standard deviation and range per velocity) under ``-o``.  A perturbation of that size is
what another CPU's rounding does (docs/paper_match.md, Reproducibility), so the spread is
the floor under any comparison between two runs of "the same" mesh: the scatter a
topology ensemble contains without being asked.  Each worker runs numba on one thread.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

QUANTITIES = {  # summary variable: (column, scale)
    "d50": ("D50 (mm)", 1e3),
    "d50_lab": ("D50 sieve analysis (mm)", 1e3),
    "largest_fragment_mass_fraction": ("largest fragment (%)", 100.0),
    "fragment_count": ("fragments", 1.0),
    "fracture_degree": ("D_f (%)", 100.0),
    "damage_degree": ("D_d (%)", 100.0),
    "mean_tensile_damage": ("F_AT", 1.0),
    "mean_shear_damage": ("F_AC", 1.0),
    "kinetic_energy_fraction": ("kinetic energy (% E0)", 100.0),
    "friction_energy_fraction": ("friction (% E0)", 100.0),
    "damping_energy_fraction": ("damping (% E0)", 100.0),
    "spring_fracture_energy_fraction": ("fracture energy (% E0)", 100.0),
}


def one_run(job):
    """Simulate realisation ``seed`` at ``velocity``; return its summary row."""
    cfg, mesh_path, seed, velocity, work = job
    os.environ.pop("CDEM_RUN_CACHE", None)  # every realisation is simulated
    import numba

    numba.set_num_threads(1)
    from cdem.api import fragments_file, simulate_file
    from cdem.mesh import perturb_last_bits, read_mesh, write_mesh
    from cdem.post.summary import build_summary

    points, tets, _ = read_mesh(mesh_path)
    mesh = Path(work) / f"mesh_s{seed}.nc"
    if not mesh.exists():
        write_mesh(mesh, perturb_last_bits(points, seed), tets, cfg=cfg)
    run, frag = Path(work) / f"run_s{seed}_v{velocity:g}.nc", Path(work) / f"frag_s{seed}_v{velocity:g}.nc"
    start = time.perf_counter()
    if not run.exists():
        simulate_file(cfg, mesh, velocity, run, progress=False)
    if not frag.exists():
        fragments_file(run, frag)
    s = build_summary([run], [frag])
    row = {"seed": seed, "impact velocity (m/s)": velocity, "wall (s)": time.perf_counter() - start}
    for name, (column, scale) in QUANTITIES.items():
        row[column] = float(s[name].values[0]) * scale
    print(f"seed {seed}, {velocity:g} m/s: {row['wall (s)']:.0f} s", file=sys.stderr, flush=True)
    return row


def scatter_table(runs) -> str:
    """Markdown: per velocity and quantity, the unperturbed run, the mean, the standard
    deviation and the range over all realisations."""
    lines = []
    for velocity, group in runs.groupby("impact velocity (m/s)"):
        base = group[group.seed == 0]
        lines += [
            f"### {velocity:g} m/s ({len(group)} realisations, seed 0 = the mesh itself)",
            "",
            "| quantity | seed 0 | mean | std | min | max |",
            "| --- | ---: | ---: | ---: | ---: | ---: |",
        ]
        for column, _ in QUANTITIES.values():
            x = group[column]
            b = f"{float(base[column].iloc[0]):.4g}" if len(base) else "—"
            lines.append(f"| {column} | {b} | {x.mean():.4g} | {x.std(ddof=1):.3g} | {x.min():.4g} | {x.max():.4g} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None):
    import pandas as pd

    from cdem.api import make_mesh
    from cdem.config import load_config
    from cdem.io import code_version
    from cdem.mesh import read_mesh

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="config/config.yaml")
    ap.add_argument("--velocities", type=float, nargs="+", default=[100.0, 150.0])
    ap.add_argument("--realizations", type=int, default=6, help="seeds 0..N-1 (0: the mesh itself)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", default="/tmp/last_bit_scatter", help="meshes and run files (large)")
    ap.add_argument("-o", "--output", required=True, help="folder for runs.csv and scatter.md")
    args = ap.parse_args(argv)
    if args.realizations < 2:
        ap.error("--realizations must be at least 2 (a spread needs two runs)")
    cfg = load_config(args.config)
    work, out = Path(args.work), Path(args.output)
    work.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    mesh = work / "mesh.nc"
    if not mesh.exists():
        make_mesh(cfg, mesh)
    jobs = [(cfg, mesh, s, v, work) for v in args.velocities for s in range(args.realizations)]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = pd.DataFrame(list(pool.map(one_run, jobs)))
    runs.to_csv(out / "runs.csv", index=False, float_format="%.6g")
    n_tets = len(read_mesh(mesh)[1])
    head = (
        f"# Last-bit scatter\n\n`python benchmarks/last_bit_scatter.py --config {args.config} --velocities "
        f"{' '.join(f'{v:g}' for v in args.velocities)} --realizations {args.realizations}` "
        f"({n_tets} tets, code {code_version('sim')}); each realisation moves every node coordinate by one "
        "unit in the last place (`cdem.mesh.perturb_last_bits`). Rows: `runs.csv`.\n\n"
    )
    (out / "scatter.md").write_text(head + scatter_table(runs))
    print(scatter_table(runs))


if __name__ == "__main__":
    main()
