"""What the verification tests measure: the values their passing assertions compared.

Each tolerance in ``tests/`` is set from a measured error that is written beside it
(docs/verification.md). When the default numerics change, those measured values have to
be re-measured, not carried over. This runs the given test files under pytest with its
assertion-pass hook and a wrapper of ``numpy.testing.assert_allclose``, and prints one
row per assertion (test, line, the expression, what it compared: pytest's explanation,
and for ``pytest.approx`` and ``assert_allclose`` the largest relative error)::

    python benchmarks/assertion_values.py tests/test_interface_law.py tests/test_damping.py

Assertions inside loops are listed once, with what their first three passes compared
and the largest relative error over all of them. Nothing is asserted here; the tests themselves still decide pass or fail.
"""

from __future__ import annotations

import re
import sys
import traceback
from collections import OrderedDict

import numpy as np
import numpy.testing as npt
import pytest

_WHERE = re.compile(r"\s\+\s+where\s")  # pytest's explanation of the operands, left out
_APPROX = re.compile(r"Obtained: ([-+\d.eE]+).*?Expected: ([-+\d.eE]+)", re.S)


class AssertionValues:
    """A pytest plugin that keeps (test, line) -> [expression, explanations, errors]."""

    def __init__(self):
        self.rows = OrderedDict()
        self.current = None
        self._allclose = npt.assert_allclose

    def _add(self, line, orig, expl, rel=None):
        row = self.rows.setdefault((self.current, line), {"orig": orig, "expl": expl, "n": 0, "rel": None})
        row["n"] += 1
        if 1 < row["n"] <= 3 and expl not in row["expl"]:  # a loop's first three passes
            row["expl"] += "; " + expl
        if rel is not None and np.isfinite(rel) and (row["rel"] is None or abs(rel) > abs(row["rel"])):
            row["rel"] = rel

    def pytest_runtest_setup(self, item):
        self.current = item.nodeid

    def pytest_assertion_pass(self, item, lineno, orig, expl):
        match = _APPROX.search(expl)
        rel, text = None, " ".join(_WHERE.split(expl)[0].split())[:120]
        if match:
            got, want = float(match.group(1)), float(match.group(2))
            rel, text = ((got - want) / want if want else got), f"obtained {got:.10g}, expected {want:.10g}"
        self._add(lineno, orig, text, rel)

    def allclose(self, actual, desired, rtol=1e-7, atol=0, *args, **kwargs):
        a, d = np.asarray(actual, float), np.asarray(desired, float)
        diff = np.abs(a - d)
        nonzero = np.abs(d) > 0
        rel = float(np.max(diff[nonzero] / np.abs(d[nonzero]))) if nonzero.any() else None
        line = traceback.extract_stack(limit=2)[0].lineno
        largest = float(diff.max()) if diff.size else 0.0
        self._add(line, "assert_allclose", f"largest |difference| {largest:.3g} (rtol {rtol:g}, atol {atol:g})", rel)
        return self._allclose(actual, desired, rtol, atol, *args, **kwargs)


def main(argv):
    plugin = AssertionValues()
    npt.assert_allclose = np.testing.assert_allclose = plugin.allclose
    code = pytest.main(
        ["-q", "-p", "no:cacheprovider", "-o", "enable_assertion_pass_hook=true", *argv], plugins=[plugin]
    )
    print("\n| test | line | assertion | passes | compared | largest relative error |")
    print("| --- | --- | --- | --- | --- | --- |")
    for (test, line), row in plugin.rows.items():
        rel = "" if row["rel"] is None else f"{row['rel']:.3g}"
        expr = " ".join(row["orig"].split())[:80].replace("|", "\\|")
        print(f"| {test} | {line} | `{expr}` | {row['n']} | {row['expl'].replace('|', '/')} | {rel} |")
    return int(code)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
