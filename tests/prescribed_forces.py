"""Tests that prescribe each node's block force instead of eq. (1): the solver's block pass
(kernels.block_forces, or block_forces_and_velocity_gradients where a rate pass reads the
blocks' L) is replaced by ``fill``, the L still computed by the real kernel."""

from cdem.sim import kernels


def prescribe_block_forces(monkeypatch, fill):
    """``fill(f, w_block)`` writes the forces (3, n_nodes) and block energies in place of
    eq. (1) in every block pass of the solver."""
    gradients = kernels.block_velocity_gradients

    def block_forces(x, grad, volume, lam, mu, f, w_block, record):
        fill(f, w_block)

    def block_forces_and_velocity_gradients(x, v, grad, volume, lam, mu, f, w_block, record, faces, live, grad_v):
        fill(f, w_block)
        gradients(x, v, grad, faces, live, grad_v)

    monkeypatch.setattr(kernels, "block_forces", block_forces)
    monkeypatch.setattr(kernels, "block_forces_and_velocity_gradients", block_forces_and_velocity_gradients)
