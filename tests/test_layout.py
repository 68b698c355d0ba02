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


def test_every_vocabulary_is_the_schemas():
    """The rate measures, memories, damping forms and fragment rules are the schema's enums
    (``cdem.config.choices``): the tables keyed by them name exactly those values."""
    import argparse

    from cdem import cli
    from cdem.config import choices
    from cdem.post.fragments import FRAGMENT_RULES
    from cdem.sim import kernels, solver

    assert set(kernels.RATE_MEASURES) == set(choices("numerics", "strain_rate_measure"))
    assert set(FRAGMENT_RULES) == set(choices("numerics", "fragment_rule"))
    assert solver.DAMPING_FORMS == choices("numerics", "damping")
    assert solver.RATE_MEMORIES == choices("numerics", "strain_rate_memory")
    assert solver.STRENGTH_ONSETS == choices("material", "strength_onset")
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    rule = next(a for a in sub.choices["fragments"]._actions if "--rule" in a.option_strings)
    assert tuple(rule.choices) == choices("numerics", "fragment_rule")
