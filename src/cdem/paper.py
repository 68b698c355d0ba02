"""The paper's reference numbers, in one place (docs/MODEL.md section 6): the summary
writes them beside each run's (``paper_*``), the studies score against them, the figures
draw them.

Liu, Feng & Lin (2022), *Analysis of 3D brittle particle impact crushing characteristics
based on CDEM*, Chinese Journal of Computational Mechanics 39(3).
"""

PAPER_CITATION = (
    "Liu, Feng, Lin (2022), Analysis of 3D brittle particle impact crushing "
    "characteristics based on CDEM, Chinese Journal of Computational Mechanics 39(3)"
)

#: The paper's numbers, SI / fractions: {quantity: {impact velocity (m/s): value}}.
PAPER_VALUES = {
    "d50": {100.0: 3.19e-3, 150.0: 0.84e-3},
    "fracture_degree": {25.0: 0.0001, 150.0: 0.4804},
    "damage_degree": {25.0: 0.0318, 150.0: 0.6119},
    "mean_tensile_damage": {25.0: 0.02, 150.0: 0.59},
    "mean_shear_damage": {25.0: 0.01, 150.0: 0.55},
}

#: The paper's simulated time (s): it reports its final values at the end of its runs.
PAPER_DURATION = 150.67e-6

#: The paper's qualitative behaviour per velocity.
PAPER_BEHAVIOUR = {
    25.0: "rebound, local cracks",
    50.0: "rebound, local cracks",
    75.0: "cracking, incomplete",
    100.0: "breaking",
    125.0: "breaking",
    150.0: "pulverised",
}


def paper_value(quantity: str, velocity: float) -> float:
    """The paper's number for ``quantity`` at ``velocity`` (KeyError where it gives none)."""
    return PAPER_VALUES[quantity][float(velocity)]
