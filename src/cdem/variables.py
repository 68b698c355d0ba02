"""Names, units and long names of the quantities cdem writes: one source of truth.

The solver, the run and summary datasets, the fragment tables and the figures all
take their names, CF ``units`` and ``long_name`` from here, so that a quantity is
called the same everywhere (MODEL.md §4–5 vocabulary; equation numbers are the
paper's).
"""

from __future__ import annotations

from typing import NamedTuple


class Energy(NamedTuple):
    name: str
    symbol: str  # the paper's symbol, "" where it has none
    long_name: str  # for datasets
    label: str  # short legend label for figures


#: The terms of the energy balance E0 = Σ terms + residual (MODEL.md §4), in figure order.
ENERGY_TERMS = (
    Energy("kinetic_energy", "W_EV", "kinetic energy of the nodes (W_EV)", "kinetic (nodal)"),
    Energy("element_strain_energy", "W_EE", "elastic strain energy of the blocks (W_EE, eq. 6)", "element strain"),
    Energy("spring_strain_energy", "W_PE", "elastic energy of the interface springs (W_PE, eqs. 8-9)", "spring strain"),
    Energy(
        "spring_fracture_energy",
        "W_PC",
        "cumulative softening work of intact springs, tensile and shear (W_PC, eqs. 10-11)",
        "spring fracture",
    ),
    Energy("friction_energy", "W_R", "cumulative Coulomb slip work on broken springs (W_R, eqs. 12-14)", "friction"),
    Energy("damping_energy", "W_D", "cumulative work of local damping (W_D, eq. 15)", "damping"),
    Energy("wall_strain_energy", "", "elastic energy of the rigid-plane penalty contact", "wall strain"),
    Energy("wall_friction_energy", "", "cumulative friction work on the rigid plane", "wall friction"),
)

#: Kinetic energy of the block centroids (the paper's eq. 7): reported, not a balance term.
KINETIC_ENERGY_BLOCK = Energy(
    "kinetic_energy_block", "", "kinetic energy of the block centroids (paper eq. 7)", "kinetic (block, eq. 7)"
)

#: Names of the balance terms.
ENERGIES = tuple(e.name for e in ENERGY_TERMS)

#: The paper's six energies (eqs. 6-15), without the rigid plane's two.
PAPER_ENERGIES = tuple(e.name for e in ENERGY_TERMS if e.symbol)

#: Summary names of the balance terms at the end of a run over E0 (``<energy>_fraction``).
ENERGY_FRACTIONS = tuple(f"{name}_fraction" for name in ENERGIES)

#: Every energy history of a run dataset (J over time): the balance terms and the block kinetic energy.
ENERGY_HISTORIES = ENERGY_TERMS[:1] + (KINETIC_ENERGY_BLOCK,) + ENERGY_TERMS[1:]
ENERGY_NAMES = tuple(e.name for e in ENERGY_HISTORIES)
ENERGY_LONG_NAMES = {e.name: e.long_name for e in ENERGY_HISTORIES}
ENERGY_LABELS = {e.name: e.label for e in ENERGY_HISTORIES}

#: (units, long_name) of the per-run scalars and histories shared by run, fragments and summary datasets.
QUANTITIES = {
    "d50": ("m", "mass-median equivalent diameter of the fragments (D50)"),
    "d50_sieve": ("m", "mass-median sieve size of the fragments"),
    "fracture_degree": ("1", "fracture degree D_f: broken spring area over total spring area (eq. 16)"),
    "damage_degree": ("1", "damage degree D_d: area-weighted joint damage max(F_dt, F_dc) (eq. 17)"),
    "mean_tensile_damage": ("1", "mean tensile damage factor F_AT over fragments (eqs. 18, 20)"),
    "mean_shear_damage": ("1", "mean shear damage factor F_AC over fragments (eqs. 19, 21)"),
    "fragment_count": ("1", "number of fragments"),
    "mean_tensile_damage_mass_weighted": ("1", "mass-weighted mean tensile damage factor over fragments (eqs. 18, 20)"),
    "mean_shear_damage_mass_weighted": ("1", "mass-weighted mean shear damage factor over fragments (eqs. 19, 21)"),
    "fragments_without_interior_interface": (
        "1",
        "number of fragments without an interior interface (single blocks; no F_Ai)",
    ),
    "fragments_with_interior_interface": (
        "1",
        "number of fragments with an interior interface (those averaged in F_AT, F_AC)",
    ),
    "fragment_tensile_damage": (
        "1",
        "fragment tensile damage factor F_AT_i over its interior interfaces (eqs. 18, 20)",
    ),
    "fragment_shear_damage": ("1", "fragment shear damage factor F_AC_i over its interior interfaces (eqs. 19, 21)"),
    "fragment_interior_spring_area": ("m2", "total area A_c of the springs on the faces inside the fragment"),
    "grading_plotting_position": (
        "1",
        "plotting position of grading_size: mass fraction passing at the middle of its step",
    ),
    "grading_sieve_plotting_position": (
        "1",
        "plotting position of grading_sieve_size: mass fraction passing at the middle of its step",
    ),
    "largest_fragment_mass_fraction": ("1", "mass of the largest fragment over the total mass"),
    "energy_residual": ("J", "energy residual: initial kinetic energy minus the sum of all energies"),
    "wall_force": ("N", "normal force on the rigid plane"),
    "initial_kinetic_energy": ("J", "initial kinetic energy E0"),
    "impact_velocity": ("m s-1", "impact velocity"),
    "time_step": ("s", "time step"),
    "critical_time_step": ("s", "estimated critical time step of the explicit scheme"),
    "n_steps": ("1", "number of time steps"),
    "n_tets": ("1", "number of blocks (tetrahedra)"),
    "wall_time": ("s", "wall-clock time of the solver loop"),
}


def attrs(name: str, **extra) -> dict:
    """CF attributes (``units``, ``long_name``, and ``extra``) of a quantity named in this module."""
    if name in ENERGY_LONG_NAMES:
        out = {"units": "J", "long_name": ENERGY_LONG_NAMES[name]}
    else:
        units, long_name = QUANTITIES[name]
        out = {"units": units, "long_name": long_name}
    out.update(extra)
    return out
