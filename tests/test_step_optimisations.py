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
    params = Parameters(time_step_method="power", time_step_factor=0.9, tensile_strength=1e6, cohesion=3e6)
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


def test_rate_enhanced_strength_bound_changes_nothing():
    """With a running-max rate (strain_rate_memory: max) the peak of eq. (5) can only grow,
    so spring_law stores the last peak of an undamaged spring as the elastic pass's
    strength: springs between σt0 (c0) and their rate-enhanced peak no longer go through
    the full law.  The run is bit-identical to one without the bound, and fewer springs
    reach the full law."""
    points, tets = box_mesh(4, 4, 4, 2e-3, 2e-3, 2e-3)
    params = Parameters(
        time_step_method="power",
        time_step_factor=0.9,
        tensile_strength=1e6,
        cohesion=3e6,
        strain_rate_measure="centroid",
        strain_rate_memory="max",
        damping="local_relative",
    )
    runs, counts, used = [], [], False
    for bound in (False, True):
        sim = Simulation(build_blocks(points + [0.0, 0.0, 1e-5], tets), params)
        sim.law = sim.law._replace(monotone_rate=bound)
        sim.v[2] = -100.0
        n_active = 0
        for _ in range(1500):
            sim.step(1)
            n_active += int(sim.active.sum())
            if bound:  # the bound was used: an undamaged spring's stored strength above σt0
                undamaged = (sim.softening_t == 0) & (sim.softening_c == 0)
                used |= bool((sim.strength_t[undamaged] > params.tensile_strength).any())
        runs.append(sim)
        counts.append(n_active)
    plain, bounded = runs
    for name in Simulation.STATE:
        if name != "strength_t" and name != "strength_c":  # the bound itself differs while undamaged
            assert np.array_equal(getattr(plain, name), getattr(bounded, name)), name
    assert (bounded.broken != 0).sum() > 50
    assert used
    assert counts[1] < counts[0]


def _breaking_box(steps=600, **kw):
    """A 4x4x4 box of weak rock 150 m/s into the plane, ``steps`` steps in: some springs
    broken, some softening, most intact."""
    points, tets = box_mesh(4, 4, 4, 2e-3, 2e-3, 2e-3)
    params = Parameters(time_step_method="power", time_step_factor=0.9, tensile_strength=1e6, cohesion=3e6, **kw)
    sim = Simulation(build_blocks(points + [0.0, 0.0, 1e-5], tets), params)
    sim.v[2] = -150.0
    sim.step(steps)
    return sim


def test_largest_node_speed_from_the_node_update():
    """The idle-pair skipping's bound on a step's displacements: the largest |v|² that the
    deformation-damped update leaves per block is the largest over all nodes, exactly."""
    sim = _breaking_box(steps=200)
    assert sim.params.damping == "deformation"
    v2 = sim.v[0] * sim.v[0] + sim.v[1] * sim.v[1] + sim.v[2] * sim.v[2]
    assert sim.block_speed2.max() == v2.max()
    per_block = v2.reshape(4, -1).max(axis=0)
    assert np.array_equal(sim.block_speed2, per_block)
