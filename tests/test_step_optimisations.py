"""Exact shortcuts of the time step: each must leave a run bit-identical."""

import numpy as np

from cdem.mesh import box_mesh
from cdem.sim.solver import Parameters, Simulation
from cdem.sim.topology import build_blocks


def test_skipping_idle_broken_pairs_changes_nothing():
    """Broken pairs certain to stay apart are left out of the full law (kernels.far_apart,
    a displacement bound from the largest node speed): the run is bit-identical with
    and without the skipping, and the skipping did happen."""
    points, tets = box_mesh(4, 4, 4, 2e-3, 2e-3, 2e-3)
    params = Parameters(time_step_method="bound", time_step_factor=0.5, tensile_strength=1e6, cohesion=3e6)
    runs = []
    for skip in (False, True):
        sim = Simulation(build_blocks(points + [0.0, 0.0, 1e-5], tets), params)
        sim.v[2] = -150.0
        sim.skip_idle_pairs = skip
        sim.step(3000)
        runs.append(sim)
    plain, skipped = runs
    for name in Simulation.STATE:
        assert np.array_equal(getattr(plain, name), getattr(skipped, name)), name
    broken = skipped.broken != 0
    assert broken.sum() > 100
    assert (skipped.skip_until[broken] > skipped.travel).sum() > 0  # some pairs are being skipped now
