"""Mutation check (issue 18): does the test suite bite?

Run on demand, not by pytest::

    nice -n 19 python tests/mutations/run_mutations.py [--only NAME ...]

Copies the package source (src/cdem) to a temporary directory, applies one small
deliberate error at a time by exact text replacement (a target text that is not found,
or found more than once, stops the script: the mutations must not rot silently), runs
the relevant tests against the mutated copy (PYTHONPATH to the copy, a fresh
NUMBA_CACHE_DIR so that no cached kernel of the real package is reused) and prints a
table: mutation, failing tests, time.  Every mutation must make at least one test
fail; the exit status is 1 if one survives.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
T = "tests/"

#: name -> (file under src/cdem, old text, new text, tests to run)
MUTATIONS = {
    "spring stiffness 5 % high": (
        "sim/solver.py",
        "self.k_normal = p.spring_stiffness_factor * p.p_wave_modulus / b.spring_length * b.spring_area",
        "self.k_normal = 1.05 * p.spring_stiffness_factor * p.p_wave_modulus / b.spring_length * b.spring_area",
        [T + "test_dynamics.py::test_bar_wave_speed"],
    ),
    "Gft and Gfs swapped": (
        "sim/solver.py",
        "gf_t=float(p.tensile_fracture_energy),\n            gf_s=float(p.shear_fracture_energy),",
        "gf_t=float(p.shear_fracture_energy),\n            gf_s=float(p.tensile_fracture_energy),",
        [T + "test_interface_law.py"],
    ),
    "face and principal measures swapped": (
        "sim/kernels.py",
        '"face": RATE_FACE, "principal": RATE_PRINCIPAL',
        '"face": RATE_PRINCIPAL, "principal": RATE_FACE',
        [T + "test_rate_measures.py::test_each_measure_reaches_the_rate_enhanced_strength"],
    ),
    "wall friction energy not booked": (
        "sim/solver.py",
        '"wall_friction_energy": self.w_wall_friction.sum(),',
        '"wall_friction_energy": 0.0 * self.w_wall_friction.sum(),',
        [T + "test_wall_friction.py"],
    ),
    "wall Coulomb limit 10 % low": (
        "sim/kernels.py",
        "limit = wall_friction * fnw",
        "limit = 0.9 * wall_friction * fnw",
        [T + "test_wall_friction.py"],
    ),
    "damping sign flipped (x)": (
        "sim/kernels.py",
        "dx = -damping * abs(fx)",
        "dx = damping * abs(fx)",
        [T + "test_damping.py"],
    ),
    "a block node dropped from the mean-velocity gather": (
        "sim/kernels.py",
        "0.25 * (v[i, e] + v[i, n + e] + v[i, 2 * n + e] + v[i, 3 * n + e])",
        "0.25 * (v[i, e] + v[i, n + e] + v[i, 2 * n + e])",
        [T + "test_damping.py"],
    ),
    "a corner dropped from the block's nodal forces": (
        "sim/kernels.py",
        "f[0, e] = -(f[0, n + e] + f[0, 2 * n + e] + f[0, 3 * n + e])",
        "f[0, e] = -(f[0, n + e] + f[0, 2 * n + e])",
        [
            T + "test_dynamics.py::test_prescribed_rigid_rotation_carries_no_stress",
            T + "test_dynamics.py::test_bar_wave_speed",
        ],
    ),
    "eq. 5 shear exponent applied from the tensile one": (
        "sim/kernels.py",
        "c_peak = rate_peak(law.cohesion, rate, law.e_s)",
        "c_peak = rate_peak(law.cohesion, rate, law.e_t)",
        [T + "test_rate_measures.py::test_each_measure_reaches_the_rate_enhanced_strength"],
    ),
    "friction booked on intact springs": (
        "sim/kernels.py",
        "if was_broken:  # friction of a broken interface",
        "if True:  # friction of a broken interface",
        [T + "test_rate_measures.py::test_friction_is_booked_on_broken_springs_only", T + "test_interface_law.py"],
    ),
    "damage degree from F_dt only": (
        "sim/solver.py",
        "(area * np.maximum(f_dt, f_dc)).sum()",
        "(area * f_dt).sum()",
        [T + "test_damage_degrees.py"],
    ),
}


def mutate(copy: Path, name: str) -> None:
    rel, old, new, _ = MUTATIONS[name]
    path = copy / "cdem" / rel
    text = path.read_text()
    count = text.count(old)
    if count != 1:
        raise SystemExit(
            f"mutation {name!r}: target text found {count} times in src/cdem/{rel} (expected once):\n{old}"
        )
    path.write_text(text.replace(old, new))


def run(name: str, keep: bool = False) -> tuple[list[str], float, int]:
    tests = MUTATIONS[name][3]
    with tempfile.TemporaryDirectory(prefix="cdem-mutant-") as tmp:
        copy = Path(tmp) / "src"
        shutil.copytree(REPO / "src" / "cdem", copy / "cdem", ignore=shutil.ignore_patterns("__pycache__"))
        mutate(copy, name)
        env = dict(os.environ, PYTHONPATH=str(copy), NUMBA_CACHE_DIR=str(Path(tmp) / "numba_cache"))
        where = subprocess.run(
            [sys.executable, "-c", "import cdem; print(cdem.__file__)"], env=env, capture_output=True, text=True
        ).stdout.strip()
        if not where.startswith(str(copy)):
            raise SystemExit(f"the mutated copy is not the one imported (cdem from {where!r})")
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rf", "--tb=no", *tests],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
    failed = re.findall(r"^FAILED (\S+)", proc.stdout, re.M)
    if proc.returncode not in (0, 1):
        failed.append(f"(pytest exit {proc.returncode}: {proc.stdout.strip().splitlines()[-1:] or proc.stderr[-200:]})")
    return [f.replace("tests/", "") for f in failed], wall, proc.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="*", help="run only these mutations (names as in the table)")
    args = ap.parse_args()
    names = args.only or list(MUTATIONS)
    for name in names:  # every target first: fail before any run if one rotted
        if name not in MUTATIONS:
            raise SystemExit(f"unknown mutation {name!r}")
        rel, old, _, _ = MUTATIONS[name]
        if (REPO / "src" / "cdem" / rel).read_text().count(old) != 1:
            raise SystemExit(f"mutation {name!r}: target text not found exactly once in src/cdem/{rel}")
    rows, survived = [], []
    for name in names:
        failed, wall, rc = run(name)
        rows.append((name, failed, wall))
        if not failed:
            survived.append(name)
        print(f"{name}: {len(failed)} failing, {wall:.0f} s", file=sys.stderr, flush=True)
    print("| mutation | failing tests | time (s) |\n| --- | --- | --- |")
    for name, failed, wall in rows:
        shown = ", ".join(failed[:4]) + (f" (+{len(failed) - 4} more)" if len(failed) > 4 else "")
        print(f"| {name} | {len(failed)}: {shown or 'NONE (survived)'} | {wall:.0f} |")
    if survived:
        print(f"\nSURVIVED: {', '.join(survived)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
