"""Compare two run files variable by variable, bit for bit (refactors must not change results).

    python benchmarks/compare_runs.py REF.nc NEW.nc

Prints the variables whose values differ (wall_time is ignored) and exits 1 if any do.
Used for the interface-law refactor: a 2,595-tet sphere at 50 and 150 m/s over 25 µs
(mesh.element_size = 1 mm) gave identical files before and after.
"""

import sys

import numpy as np
import xarray as xr


def differing(ref, new):
    a = xr.load_dataset(ref, decode_times=False)
    b = xr.load_dataset(new, decode_times=False)
    names = sorted(set(a.data_vars) | set(b.data_vars))
    return [
        n
        for n in names
        if n != "wall_time"
        and (n not in a or n not in b or not np.array_equal(a[n].values, b[n].values, equal_nan=True))
    ]


if __name__ == "__main__":
    bad = differing(sys.argv[1], sys.argv[2])
    print("identical" if not bad else "differ: " + ", ".join(bad))
    sys.exit(1 if bad else 0)
