"""The verification quantities of tests/test_dynamics.py at the defaults' steps, side by side.

Prints a markdown table of what the tests measure (their assertions' left-hand sides)
with the former default step (``bound`` × 0.5, the numerics the tests pinned until
0.2.0), the step of 0.2.0-0.3.0 (``power`` × 0.9) and the default since 0.4.0 (the same
with selective mass scaling, ``mass_scaling_ratio`` 1.5 within a ``mass_scaling_budget``
of 0.5 % of the mass), so that each tolerance can be sorted into a physical limit or a
regression pin and the pins set from measured values (docs/stable_step.md, "The
verification suite at the new step" and Amendment 3's criterion 4).

    python benchmarks/verification_at_two_steps.py        # about 3 min on 2 cores
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import test_dynamics as td  # noqa: E402  (the tests' own cases and helpers)

from cdem.mesh import box_mesh, sphere_mesh  # noqa: E402
from cdem.sim.solver import Parameters, impact_simulation  # noqa: E402
from cdem.sim.topology import build_blocks  # noqa: E402

NO_SCALING = dict(mass_scaling_ratio=None, mass_scaling_budget=None)
STEPS = {
    "bound × 0.5": dict(time_step_method="bound", time_step_factor=0.5, **NO_SCALING),
    "power × 0.9": dict(time_step_method="power", time_step_factor=0.9, **NO_SCALING),
    "power × 0.9, mass scaling 1.5": dict(
        time_step_method="power", time_step_factor=0.9, mass_scaling_ratio=1.5, mass_scaling_budget=0.005
    ),
}


def rigid_motion(numerics):
    strain, centripetal, strength, kinetic = td.free_rigid_motion(numerics)
    return {
        "rigid motion: max strain energy / E0": strain,
        "rigid motion: max spring force / max centripetal": centripetal,
        "rigid motion: max spring force / (σt A_c,min)": strength,
        "rigid motion: kinetic energy change / E0": kinetic,
    }


def bar(numerics, alpha):
    td.ELASTIC = dict(fracture=False, local_damping=0.0, **numerics)
    p = Parameters(**numerics)
    points, tets = box_mesh(80, 1, 1, 80e-3, 1e-3, 1e-3)
    c_ref = math.sqrt(td.series_bar_modulus(build_blocks(points, tets), p, alpha) / p.density)
    return {f"bar wave speed error, α = {alpha:g}": td.pulse_speed(alpha) / c_ref - 1.0}


def hertz(numerics, sphere):
    sim = impact_simulation(*sphere, Parameters(fracture=False, local_damping=0.0, **numerics), 25.0)
    hist = sim.run(24e-6, 0.1e-6)
    tc, fmax = td.hertz(25.0)
    force, t = hist["wall_force"], hist["time"]
    on = np.flatnonzero(force > 0)
    contact = t[on[-1] + 1] - t[max(on[0] - 1, 0)]
    e0 = sim.initial_kinetic_energy
    return {
        "Hertz: contact time error": contact / tc - 1.0,
        "Hertz: peak force error": force.max() / fmax - 1.0,
        "Hertz: rebound kinetic energy / E0": hist["kinetic_energy"][-1] / e0,
        "Hertz: mean upward velocity / 25 m/s": sim.v[2].mean() / 25.0,
        "Hertz: max |energy residual| / E0": np.abs(hist["energy_residual"]).max() / e0,
    }


def balance(numerics, sphere, model, velocity):
    settings, _ = td.BALANCE_MODELS[model]
    sim = impact_simulation(*sphere, Parameters(**numerics, **settings, local_damping=0.05), velocity)
    hist = sim.run(150.67e-6, 0.5e-6)
    e0 = sim.initial_kinetic_energy
    return {
        f"fracturing impact {model}, {velocity:g} m/s: max |energy residual| / E0": np.abs(
            hist["energy_residual"]
        ).max()
        / e0,
        f"fracturing impact {model}, {velocity:g} m/s: max speed / v": np.linalg.norm(sim.v, axis=0).max() / velocity,
        f"fracturing impact {model}, {velocity:g} m/s: steps": sim.n_steps,
    }


def main():
    coarse = sphere_mesh(0.01, element_size=1.5e-3, optimize="default")[:2]
    default_like = sphere_mesh(0.01, element_size=1.2e-3, optimize="default")[:2]
    rows = {}
    for label, numerics in STEPS.items():
        values = {**rigid_motion(numerics), **bar(numerics, 1.0), **bar(numerics, 10.0), **hertz(numerics, coarse)}
        for model in sorted(td.BALANCE_MODELS):
            for v in (125.0, 150.0):
                values.update(balance(numerics, default_like, model, v))
        for k, v in values.items():
            rows.setdefault(k, {})[label] = v
        print(f"{label} done", file=sys.stderr, flush=True)
    print("| quantity | " + " | ".join(STEPS) + " |")
    print("| --- |" + " ---: |" * len(STEPS))
    for k, vals in rows.items():
        print(f"| {k} | " + " | ".join(f"{vals[s]:.4g}" for s in STEPS) + " |")


if __name__ == "__main__":
    main()
