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


def test_one_block_pass_for_forces_and_velocity_gradients_is_the_two_passes():
    """kernels.block_forces_and_velocity_gradients (each block's F once) gives the same
    bits as block_forces followed by block_velocity_gradients."""
    from cdem.sim import kernels

    sim = _breaking_box()
    b, p = sim.blocks, sim.params
    sim.face_live[::3] = 0  # some blocks skipped by both
    out = []
    for fused in (False, True):
        f, w, g = np.zeros_like(sim.f_block), np.zeros_like(sim.w_block), np.full_like(sim.grad_v, -7.0)
        if fused:
            kernels.block_forces_and_velocity_gradients(
                sim.x, sim.v, b.grad, b.volume, p.lame_lambda, p.shear_modulus, f, w, True,
                b.block_faces, sim.face_live, g,
            )  # fmt: skip
        else:
            kernels.block_forces(sim.x, b.grad, b.volume, p.lame_lambda, p.shear_modulus, f, w, True)
            kernels.block_velocity_gradients(sim.x, sim.v, b.grad, b.block_faces, sim.face_live, g)
        out.append((f, w, g))
    for a, c in zip(*out):
        assert np.array_equal(a, c)
    assert (out[1][2] == -7.0).all(axis=1).any()  # a block with no live face kept its row


def test_largest_node_speed_from_the_node_update():
    """The idle-pair skipping's bound on a step's displacements: the largest |v|² that the
    deformation-damped update leaves per block is the largest over all nodes, exactly."""
    sim = _breaking_box(steps=200)
    assert sim.params.damping == "deformation"
    v2 = sim.v[0] * sim.v[0] + sim.v[1] * sim.v[1] + sim.v[2] * sim.v[2]
    assert sim.block_speed2.max() == v2.max()
    per_block = v2.reshape(4, -1).max(axis=0)
    assert np.array_equal(sim.block_speed2, per_block)


def test_springs_listed_and_flagged_as_the_full_arrays_say():
    """partition_springs lists every spring once (intact, broken, each in order) and
    active_springs the flagged ones: np.flatnonzero's lists, without an allocation."""
    from cdem.sim import kernels

    sim = _breaking_box()
    broken = sim.broken
    assert 0 < (broken != 0).sum() < broken.size
    intact, broken_list = np.zeros(broken.size, np.int32), np.zeros(broken.size, np.int32)
    n = kernels.partition_springs(broken, intact, broken_list)
    assert np.array_equal(intact[:n], np.flatnonzero(broken == 0))
    assert np.array_equal(broken_list[: broken.size - n], np.flatnonzero(broken != 0))
    index = np.zeros(broken.size, np.int32)
    count = kernels.active_springs(sim.active, index)
    assert np.array_equal(index[:count], np.flatnonzero(sim.active))


def test_the_elastic_pass_leaves_broken_springs_to_the_law():
    """kernels.elastic_springs over the intact list is eq. (2)'s trial (computed here in
    numpy) for the intact springs below their strengths, and leaves every broken spring's
    state alone, flagged unless its skip is still valid."""
    from cdem.sim import kernels

    sim = _breaking_box()
    g, st, law = sim.geometry, sim.springs, sim.law
    kernels.face_normals(sim.x, sim.blocks.face_nodes, sim.normal)
    before = {name: getattr(st, name).copy() for name in ("fn", "fs", "force")}
    travel = sim.travel
    skip_until = sim.skip_until.copy()
    broken = st.broken != 0
    skip_until[np.flatnonzero(broken)[::2]] = travel + 1.0  # half the broken pairs: skip still valid
    n = kernels.partition_springs(st.broken, sim.intact, sim.broken_list)
    active = np.zeros(broken.size, np.bool_)
    kernels.elastic_springs(
        sim.v, sim.dt, sim.normal, g, st, law, active, skip_until, travel, sim.intact[:n],
        sim.broken_list[: broken.size - n],
    )  # fmt: skip
    # numpy's eq. (2): Δu of B relative to A, the old shear carried into the face plane
    nrm = sim.normal[:, np.arange(broken.size) // 3]
    du = (sim.v[:, g.node_b] - sim.v[:, g.node_a]) * sim.dt
    dun = (du * nrm).sum(axis=0)
    fs_old = before["fs"]
    shear = fs_old - (fs_old * nrm).sum(axis=0) * nrm - law.shear_ratio * g.k_normal * (du - dun * nrm)
    fn = before["fn"] - g.k_normal * dun
    limit = np.maximum(0.0, fn * law.tan_phi + st.strength_c * g.area)
    over = (-fn > st.strength_t * g.area) | ((shear * shear).sum(axis=0) > limit * limit)
    elastic = ~broken & ~over
    assert elastic.sum() > 100 and over[~broken].any()
    np.testing.assert_allclose(st.fn[elastic], fn[elastic], rtol=1e-12, atol=1e-12 * np.abs(fn).max())
    np.testing.assert_allclose(st.fs[:, elastic], shear[:, elastic], rtol=1e-12, atol=1e-12 * np.abs(shear).max())
    assert np.array_equal(active[~broken], over[~broken])
    kept = ~elastic
    assert np.array_equal(st.fn[kept], before["fn"][kept])
    assert np.array_equal(st.force[:, :-1][:, kept], before["force"][:, :-1][:, kept])
    assert np.array_equal(active[broken], ~(travel < skip_until[broken]))
