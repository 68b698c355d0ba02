"""The strain-rate measures of eq. (5), the friction booking of eqs. (10)-(14) and the
Galilean-invariant local damping, each against an analytic expectation.

Rate measures: two blocks sharing the face z = 0 move under a prescribed velocity
field, a uniform dilatation at rate ε̇ (D = ε̇ I in both blocks) plus a rigid opening
velocity w of block B along the face normal.  Each measure's rate is then known in
closed form (face and principal: ε̇; centroid: ε̇ + w (n·ê)/d; spring: w/L), and the
peak tensile strength frozen when softening starts must be σt0 (1 + rate)^e2.
"""

import math

import numpy as np
import pytest

from cdem.mesh import box_mesh
from cdem.sim.solver import Parameters, Simulation
from cdem.sim.topology import build_blocks

POINTS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, -1], [0.3, 0.3, 1.0]]) * 1e-3
TETS = np.array([[0, 2, 1, 3], [0, 1, 2, 4]])
STRAIN_RATE = 2.0e4  # 1/s
OPENING_SPEED = 1.0  # m/s


def frozen_peak(measure, memory="current"):
    """Drive the pair until its face starts to soften in tension; the frozen σt_peak / σt0
    and the expected rate of ``measure`` for this field."""
    blocks = build_blocks(POINTS, TETS)
    params = Parameters(
        local_damping=0.0, rate_exponent_shear=0.0, strain_rate_measure=measure, strain_rate_memory=memory
    )
    sim = Simulation(blocks, params, wall=False)
    centre = blocks.x0.mean(axis=1, keepdims=True)
    v = STRAIN_RATE * (blocks.x0 - centre)
    in_b = np.arange(blocks.n_nodes) % blocks.n_tets == 1
    v[2, in_b] += OPENING_SPEED  # face normal (A -> B) is +z
    opening = params.tensile_strength * 40.0 / sim.k_normal.max() * blocks.spring_area.max()
    dt = opening / OPENING_SPEED / 2000.0
    for _ in range(100_000):
        sim.update_springs(v, dt)
        sim.x += v * dt
        if sim.softening_t.any():
            break
    assert sim.softening_t.any(), "the interface never reached its strength"
    s = np.flatnonzero(sim.softening_t)
    # expected rates, from the reference geometry (the motion until the peak is < 1e-4 strain)
    if measure in ("face", "principal"):
        rate = STRAIN_RATE
    elif measure == "centroid":
        c_a = blocks.x0.reshape(3, 4, 2)[:, :, 0].mean(axis=1)  # node k n_tets + e is corner k of tet e
        c_b = blocks.x0.reshape(3, 4, 2)[:, :, 1].mean(axis=1)
        d = np.linalg.norm(c_b - c_a)
        rate = STRAIN_RATE + OPENING_SPEED * (c_b - c_a)[2] / d**2
    else:
        rate = OPENING_SPEED / blocks.spring_length[s]
    return sim.peak_t[s] / params.tensile_strength, (1.0 + rate) ** params.rate_exponent_tensile, sim


@pytest.mark.parametrize("measure", ["face", "principal", "centroid", "spring"])
@pytest.mark.parametrize("memory", ["current", "max"])
def test_each_measure_reaches_the_rate_enhanced_strength(measure, memory):
    got, expected, _ = frozen_peak(measure, memory)
    np.testing.assert_allclose(got, expected, rtol=0.005)
    assert np.all(got > 5.0)  # the rate law acts: ε̇ = 2e4 1/s is a factor ≈ 27 at e2 = 1/3


def test_running_max_keeps_the_largest_rate_while_undamaged():
    blocks = build_blocks(POINTS, TETS)
    sim = Simulation(
        blocks, Parameters(local_damping=0.0, strain_rate_measure="face", strain_rate_memory="max"), wall=False
    )
    centre = blocks.x0.mean(axis=1, keepdims=True)
    fast, slow = 3.0e4 * (blocks.x0 - centre), 1.0e3 * (blocks.x0 - centre)
    sim.update_springs(fast, 1e-12)
    sim.update_springs(slow, 1e-12)
    np.testing.assert_allclose(sim.rate_t, 3.0e4, rtol=1e-9)
    sim_now = Simulation(blocks, Parameters(local_damping=0.0, strain_rate_measure="face"), wall=False)
    sim_now.update_springs(fast, 1e-12)
    sim_now.update_springs(slow, 1e-12)
    np.testing.assert_allclose(sim_now.rate_t, 1.0e3, rtol=1e-9)


def test_friction_is_booked_on_broken_springs_only():
    """Eqs. (12)-(14): ΔU = 0 while a spring is intact.  Slip of an intact interface under
    compression is softening work (eqs. 10-11), including its Coulomb part; after the
    break the same slip is friction."""
    blocks = build_blocks(POINTS, TETS)
    p = Parameters(local_damping=0.0, rate_exponent_tensile=0.0, rate_exponent_shear=0.0)
    sim = Simulation(blocks, p, wall=False)
    in_b = np.arange(blocks.n_nodes) % blocks.n_tets == 1
    dt = 1e-9
    press = np.zeros_like(sim.v)
    press[2, in_b] = -0.05  # close the face: compression
    for _ in range(100):
        sim.update_springs(press, dt)
        sim.x += press * dt
    slide = np.zeros_like(sim.v)
    slide[0, in_b] = 1.0
    while not sim.broken.all():
        sim.update_springs(slide, dt)
        sim.x += slide * dt
        if not sim.broken.any():
            assert sim.w_friction.sum() == 0.0
    fracture = sim.w_fracture.sum()
    assert fracture > p.shear_fracture_energy * blocks.face_area.sum()  # Gfs A plus the Coulomb part
    for _ in range(200):
        sim.update_springs(slide, dt)
        sim.x += slide * dt
    assert sim.w_fracture.sum() == fracture  # no more fracture work once broken
    assert sim.w_friction.sum() > 0.0


def vibrating_block_run(damping, drift):
    """A free elastic bar, squeezed and released while drifting at ``drift`` m/s along z."""
    points, tets = box_mesh(4, 1, 1, 4e-3, 1e-3, 1e-3)
    blocks = build_blocks(points, tets)
    p = Parameters(local_damping=0.05, damping=damping, fracture=False)
    sim = Simulation(blocks, p, wall=False)
    centre = blocks.x0.mean(axis=1, keepdims=True)
    sim.v[0] = -20.0 * (blocks.x0[0] - centre[0]) / 2e-3  # breathing along the bar, 20 m/s at the ends
    sim.v[2] += drift
    sim.step(1500)
    return sim


def test_relative_local_damping_is_galilean_invariant():
    """The same vibration at rest and drifting at 50 m/s: the block-relative form damps
    both alike (up to the sign flips that round-off causes where a relative velocity
    passes zero); the classical form brakes the drifting body by metres per second."""

    def drift_loss(rest, moving):
        return 50.0 - (moving.v[2].mean() - rest.v[2].mean())

    rest, moving = vibrating_block_run("local_relative", 0.0), vibrating_block_run("local_relative", 50.0)
    assert abs(drift_loss(rest, moving)) < 0.01
    assert moving.w_damping.sum() == pytest.approx(rest.w_damping.sum(), rel=1e-3)
    classic_rest, classic_moving = vibrating_block_run("local", 0.0), vibrating_block_run("local", 50.0)
    assert drift_loss(classic_rest, classic_moving) > 1.0
    assert classic_moving.w_damping.sum() > 2.0 * classic_rest.w_damping.sum()


@pytest.mark.parametrize("measure", ["face", "principal", "centroid", "spring"])
def test_measures_are_zero_in_rigid_rotation(measure):
    """Objectivity (docs/paper_match.md, gate A3): two blocks spinning rigidly at 1e4 rad/s
    for 10 µs see no strain rate, so the rate law raises no strength."""
    blocks = build_blocks(POINTS, TETS)
    sim = Simulation(
        blocks, Parameters(local_damping=0.0, strain_rate_measure=measure, strain_rate_memory="max"), wall=False
    )
    omega = np.array([3.0e3, -4.0e3, 8.66e3])  # |ω| = 1e4 rad/s
    axis = omega / np.linalg.norm(omega)
    dt, steps = 1e-8, 1000
    for k in range(steps + 1):
        theta = np.linalg.norm(omega) * k * dt  # exact rotation of the reference about the axis
        kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + math.sin(theta) * kx + (1 - math.cos(theta)) * kx @ kx
        sim.x[:] = rot @ blocks.x0
        v = np.cross(omega, sim.x.T).T
        sim.update_springs(v, dt)
    strength_gain = (1.0 + max(sim.rate_t.max(), sim.rate_c.max())) ** (1 / 3) - 1.0
    assert strength_gain < 1e-3
