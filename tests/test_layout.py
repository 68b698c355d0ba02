"""The code layout's limits (issue "A project a newcomer can pick up"): no module but the
kernels grows past 600 lines, so that each stays readable on its own."""

from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "cdem"
LIMIT = 600
EXEMPT = {"sim/kernels.py"}  # the numba kernels, exempt in the issue's own target


def test_no_module_but_the_kernels_is_over_600_lines():
    sizes = {p.relative_to(SRC).as_posix(): len(p.read_text().splitlines()) for p in SRC.rglob("*.py")}
    assert len(sizes) > 30 and "sim/solver.py" in sizes  # the package was found
    over = {name: n for name, n in sizes.items() if n > LIMIT and name not in EXEMPT}
    assert not over, f"modules over {LIMIT} lines: {over}"
