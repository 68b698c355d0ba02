"""Two study summaries side by side, every quantity, as a markdown table.

    python benchmarks/compare_summaries.py FULL.nc OTHER.nc [--velocities 25 50] [--labels full settled]

One row per summary variable along ``impact_velocity`` (with its ``units``), one column
pair per velocity; a name marked "(same)" has identical values at every velocity shown.
Then the velocities at which the two summaries agree in every quantity. Used for
docs/stop_when_settled.md (the default study with and without ``scene.stop_when_settled``).
"""

from __future__ import annotations

import argparse

import numpy as np
import xarray as xr

SKIP = {"run_file", "fragments_file", "paper_behaviour", "wall_time"}


def _fmt(x) -> str:
    return f"{x:.6g}" if isinstance(x, (float, np.floating)) else str(x)


def compare(a: xr.Dataset, b: xr.Dataset, velocities, labels) -> str:
    names = [n for n in a.data_vars if n in b.data_vars and a[n].dims == ("impact_velocity",) and n not in SKIP]
    head = " | ".join(f"{v:g} m/s, {lab}" for v in velocities for lab in labels)
    lines = [f"| quantity | unit | {head} |", "| --- | --- |" + " ---: |" * (2 * len(velocities))]
    for n in names:
        va = a[n].sel(impact_velocity=list(velocities)).values
        vb = b[n].sel(impact_velocity=list(velocities)).values
        same = " (same)" if np.array_equal(va, vb, equal_nan=True) else ""
        cells = " | ".join(f"{_fmt(x)} | {_fmt(y)}" for x, y in zip(va, vb))
        lines.append(f"| `{n}`{same} | {a[n].attrs.get('units', '')} | {cells} |")
    agree = [
        float(v)
        for v in a.impact_velocity.values
        if v in b.impact_velocity.values
        and all(
            np.array_equal(a[n].sel(impact_velocity=v).values, b[n].sel(impact_velocity=v).values, equal_nan=True)
            for n in names
        )
    ]
    lines.append("")
    lines.append(f"Identical in every quantity at: {', '.join(f'{v:g}' for v in agree) or 'no velocity'} m/s.")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first")
    ap.add_argument("second")
    ap.add_argument("--velocities", type=float, nargs="+", default=None)
    ap.add_argument("--labels", nargs=2, default=("first", "second"))
    args = ap.parse_args(argv)
    a, b = xr.load_dataset(args.first), xr.load_dataset(args.second)
    velocities = args.velocities or [float(v) for v in a.impact_velocity.values]
    print(compare(a, b, velocities, args.labels))


if __name__ == "__main__":
    main()
