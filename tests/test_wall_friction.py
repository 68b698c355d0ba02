"""Coulomb friction on the rigid plane (MODEL.md §3, "Rigid plane") against closed forms.

A node pressed onto the plane z = 0 by a constant force N (a stand-in for gravity: its
penalty force balances N at z = −N/k_w) slides at v0 along x.  Coulomb's law gives a
constant deceleration μN/m, a stop after t = m v0/(μN), a slide Δs = m v0²/(2μN), and a
friction work μN Δs, which the kernel books in the wall friction energy.  A whole block
bouncing off the plane while sliding takes a tangential impulse μ times the normal one.
"""

import math

import numpy as np
import pytest

from cdem.mesh import box_mesh
from cdem.sim import kernels
from cdem.sim.solver import Parameters, Simulation
from cdem.sim.topology import build_blocks

MU = 0.839  # tan 40°, the config default
MASS = 1.0e-6  # kg
NORMAL = 1.0  # N
K_WALL = 1.0e8  # N/m
V0 = 10.0  # m/s
DT = 1.0e-9  # s; k_w dt² / m = 1e-4: far below the stability limit 4


def pressed_nodes(monkeypatch, force):
    """One tet whose four nodes feel the constant ``force`` (3,) instead of their block's
    elastic force (its block kernel replaced), each of mass ``MASS`` on a plane of
    stiffness ``K_WALL``, at rest on its penalty spring, stepped by the solver at ``DT``."""
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) * 1e-3
    blocks = build_blocks(points, np.array([[0, 1, 2, 3]]))
    p = Parameters(fracture=False, local_damping=0.0, wall_friction=MU, time_step_method="power", time_step_factor=0.9)
    sim = Simulation(blocks, p)

    def constant_force(*args):  # (x, grad, volume, lam, mu, f, w_block, record)
        args[5][:] = np.asarray(force, float)[:, None]
        args[6][:] = 0.0

    monkeypatch.setattr(kernels, "block_forces", constant_force)
    sim.mass[:] = MASS
    sim.k_wall[:] = K_WALL
    sim.dt = DT
    sim.x[2] = min(force[2], 0.0) / K_WALL  # on the penalty spring that balances the push
    return sim


def test_node_sliding_on_the_plane_follows_coulomb(monkeypatch):
    sim = pressed_nodes(monkeypatch, [0.0, 0.0, -NORMAL])
    sim.v[0] = V0
    decel = MU * NORMAL / MASS
    t_stop = V0 / decel  # 11.9 µs
    x0 = sim.x[0].copy()
    half = int(0.5 * t_stop / DT)
    sim.step(half)
    # the normal force is N throughout (the nodes stay on their penalty springs)
    np.testing.assert_allclose(sim.wall_fn, NORMAL, rtol=1e-12)
    # constant deceleration μN/m while sliding (measured error 3.8e-13: round-off; tolerance 6e-13)
    np.testing.assert_allclose(sim.v[0], V0 - decel * half * DT, rtol=6e-13)
    sim.step(int(0.7 * t_stop / DT))
    # stopped, at the closed-form slide distance (measured error 1.87e-4: the discrete
    # sum of v dt and the stick oscillation, amplitude μN/k_w; tolerance 2.8e-4)
    # (left: the stick oscillation on the tangential spring, amplitude μN/√(k_w m))
    assert np.abs(sim.v[0]).max() <= 1.001 * MU * NORMAL / np.sqrt(K_WALL * MASS)
    slide = sim.x[0] - x0
    np.testing.assert_allclose(slide, MASS * V0**2 / (2 * MU * NORMAL), rtol=2.8e-4)
    # the friction work μN Δs is booked in the wall friction energy (measured 1.16e-4: Δs
    # includes the stick displacement; tolerance 1.75e-4), and with the tangential spring's
    # energy and the oscillation it is all of ½ m v0² (measured 1.8e-7; tolerance 2.7e-7)
    np.testing.assert_allclose(sim.w_wall_friction, MU * NORMAL * slide, rtol=1.75e-4)
    stored = 0.5 * (sim.wall_ft**2).sum(axis=0) / K_WALL
    np.testing.assert_allclose(
        sim.w_wall_friction + stored + 0.5 * MASS * sim.v[0] ** 2, 0.5 * MASS * V0**2, rtol=2.7e-7
    )
    assert np.all(sim.wall_ft[0] < 0.0)  # the friction force opposes the slide


def test_node_that_sticks_books_no_friction(monkeypatch):
    """Below the Coulomb limit the node sticks on its tangential spring: no friction work."""
    sim = pressed_nodes(monkeypatch, [0.0, 0.0, -NORMAL])
    sim.v[0] = 1e-4  # m v² / 2 = 5e-15 J << (μN)² / (2 k_w) = 3.5e-9 J: the spring never reaches μN
    sim.step(2000)
    assert sim.w_wall_friction.sum() == 0.0
    assert np.abs(sim.wall_ft[0]).max() < MU * NORMAL


def test_block_bouncing_while_sliding_takes_mu_times_the_normal_impulse():
    """A cube of tets hits the plane at 5 m/s while sliding at 20 m/s: every contact node
    slides the whole time, so the block's tangential momentum drops by μ times the normal
    momentum change (measured 1.13e-3 of it at the default numerics, 1.11e-3 without mass
    scaling, 1.06e-3 at bound x 0.5; tolerance 1.6e-3)."""
    points, tets = box_mesh(1, 1, 1, 1e-3, 1e-3, 1e-3)
    blocks = build_blocks(points, tets)
    p = Parameters(
        fracture=False,
        local_damping=0.0,
        wall_friction=MU,
        time_step_method="power",
        time_step_factor=0.9,
    )
    sim = Simulation(blocks, p)
    sim.v[0] = 20.0
    sim.v[2] = -5.0
    m = sim.mass.sum()
    p0 = (sim.mass * sim.v).sum(axis=1)
    hist = sim.run(2.0e-6, 0.05e-6)
    assert hist["wall_force"][-1] == 0.0 and hist["wall_force"].max() > 0.0  # in contact, then released
    p1 = (sim.mass * sim.v).sum(axis=1)
    normal_impulse = p1[2] - p0[2]
    assert normal_impulse > 1.5 * 5.0 * m  # a bounce, not a stop
    assert p0[0] - p1[0] == pytest.approx(MU * normal_impulse, rel=1.6e-3)
    # the friction work is booked: the energy balance closes (a pin: measured residual
    # 3.9e-3 E0 at the default numerics, 4.3e-3 without mass scaling, 9.2e-4 at bound x 0.5;
    # tolerance 6.5e-3)
    assert hist["wall_friction_energy"][-1] > 0.1 * sim.initial_kinetic_energy
    assert np.abs(hist["energy_residual"]).max() < 6.5e-3 * sim.initial_kinetic_energy
    assert math.isclose(hist["friction_energy"][-1], 0.0)  # no spring is broken
