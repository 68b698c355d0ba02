"""Cundall local damping (MODEL.md §3): F_damp = −c_d |F| sign(v) on every node and DOF.

One block whose four nodes feel a prescribed unbalanced force F (its block kernel
replaced) is stepped once by the solver: the velocity change m Δv/Δt must be
F − c_d |F| sign(v) per DOF exactly, zero damping where a velocity component is zero,
and the damping work booked is −Δt F_damp·(v_old + v_new)/2.
"""

import numpy as np
import pytest

from cdem.sim import kernels
from cdem.sim.solver import Parameters, Simulation
from cdem.sim.topology import build_blocks

C_D = 0.05
POINTS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) * 1e-3 + [0.0, 0.0, 1e-2]


def one_block(monkeypatch, force, damping="local"):
    blocks = build_blocks(POINTS, np.array([[0, 1, 2, 3]]))
    p = Parameters(fracture=False, local_damping=C_D, damping=damping, time_step_method="bound", time_step_factor=0.5)
    sim = Simulation(blocks, p, wall=False)

    def prescribed(*args):  # (x, grad, volume, lam, mu, f, w_block, record)
        args[5][:] = force
        args[6][:] = 0.0

    monkeypatch.setattr(kernels, "block_forces", prescribed)
    return sim


def test_damping_force_is_cd_times_the_unbalanced_force(monkeypatch):
    rng = np.random.default_rng(3)
    force = rng.uniform(-2.0, 2.0, (3, 4))  # N, per node and DOF
    v = np.array([[1.0, -2.0, 0.5, 0.0], [-0.3, 0.0, 2.0, -1.0], [0.0, 4.0, -0.7, 0.2]])  # m/s, zeros included
    sim = one_block(monkeypatch, force)
    sim.v[:] = v
    sim.step(1)
    damping_force = sim.mass * (sim.v - v) / sim.dt - force
    expected = -C_D * np.abs(force) * np.sign(v)
    # measured error 1e-15 N (round-off of m Δv/Δt; the forces are O(1) N); tolerance 1e-13 N
    np.testing.assert_allclose(damping_force, expected, rtol=0, atol=1e-13)
    assert np.count_nonzero(v == 0.0) == 3  # where sign(v) = 0 the expected damping is 0
    # the damping work over the step, at the mid-step velocity (eq. 15: positive, dissipated)
    work = -0.5 * sim.dt * (expected * (v + sim.v)).sum(axis=0)
    np.testing.assert_allclose(sim.w_damping, work, rtol=1e-12)
    assert sim.w_damping.sum() > 0.0


def test_relative_damping_acts_on_the_velocity_relative_to_the_block(monkeypatch):
    """``damping: local_relative``: sign(v − v̄), v̄ the block's mean velocity; a drift of
    the whole block changes nothing."""
    rng = np.random.default_rng(4)
    force = rng.uniform(-2.0, 2.0, (3, 4))
    v = rng.uniform(-1.0, 1.0, (3, 4)) + np.array([[30.0], [-20.0], [10.0]])  # drifting block
    sim = one_block(monkeypatch, force, damping="local_relative")
    sim.v[:] = v
    sim.step(1)
    damping_force = sim.mass * (sim.v - v) / sim.dt - force
    relative = v - v.mean(axis=1, keepdims=True)
    np.testing.assert_allclose(damping_force, -C_D * np.abs(force) * np.sign(relative), rtol=0, atol=1e-11)
    assert np.any(np.sign(relative) != np.sign(v))  # the classical form would differ here


@pytest.mark.parametrize("c_d", [0.0, 0.2])
def test_damping_coefficient_scales_the_force(monkeypatch, c_d):
    force = np.full((3, 4), 1.5)
    v = np.ones((3, 4))
    sim = one_block(monkeypatch, force)
    sim = Simulation(sim.blocks, Parameters(**{**sim.params.__dict__, "local_damping": c_d}), wall=False)
    sim.v[:] = v
    sim.step(1)
    np.testing.assert_allclose(sim.mass * (sim.v - v) / sim.dt, force * (1.0 - c_d), rtol=1e-12)
