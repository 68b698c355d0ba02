"""The traffic table of benchmarks/README.md (benchmarks/traffic.py) is what the kernels
really take: recomputed here on a 1,516-tet sphere in its breaking phase, every kernel's
reads and writes per element must match the committed table."""

import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

import traffic  # noqa: E402


def _readme_table():
    text = (REPO / "benchmarks" / "README.md").read_text(encoding="utf-8")
    section = text.split("## `traffic.py`", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for m in re.finditer(r"^\| `(\w+)` \| ([^|]+) \| ([^|]+) \|", section, re.M):
        rows[m.group(1)] = (m.group(2).strip(), m.group(3).strip())
    return rows


def test_the_traffic_table_is_the_kernels():
    from cdem.mesh import sphere_mesh
    from cdem.sim.solver import Parameters, impact_simulation

    points, tets, _ = sphere_mesh(0.010, target_tets=1500)
    sim = impact_simulation(points, tets, Parameters(), 150.0)
    sim.step(int(8e-6 / sim.dt))
    table = traffic.count_traffic(sim, 3)
    counted = {name: traffic.coefficients(row) for name, row in table.items()}
    assert counted == _readme_table()
    # the figures are bytes: a float64 node array is 24 B per node (3 components), an
    # int8 flag 1 B per element
    assert counted["block_forces"] == ("88 t + 24 n", "24 n")


def test_a_model_in_one_arena_steps_bit_identically():
    """benchmarks/arena.py moves the arrays, not the numbers: 20 steps of an impact in the
    arena equal 20 steps of the same model where numpy put its arrays."""
    import arena
    import numpy as np

    from cdem.mesh import sphere_mesh
    from cdem.sim.solver import Parameters, impact_simulation

    points, tets, _ = sphere_mesh(0.010, target_tets=1500)
    plain = impact_simulation(points, tets, Parameters(), 150.0)
    moved = impact_simulation(points, tets, Parameters(), 150.0)
    buffer = arena.rehome(moved)
    assert moved.x.ctypes.data % arena.ALIGN == 0 and np.shares_memory(moved.x, buffer)
    assert np.shares_memory(moved.springs.fn, buffer) and np.shares_memory(moved.blocks.grad, buffer)
    plain.step(20)
    moved.step(20)
    np.testing.assert_array_equal(moved.x, plain.x)
    np.testing.assert_array_equal(moved.springs.fn, plain.springs.fn)
    np.testing.assert_array_equal(moved.v, plain.v)
