"""Stable time step from the model's highest natural frequency (``numerics.time_step_method``).

The explicit scheme (symplectic Euler, the velocity form of central differences) is
stable for dt < 2 / ω_max, ω_max² the largest eigenvalue of M⁻¹K.  K is the stiffness
of the *linearised, undamaged* model at its reference state:

* blocks: constant-strain tets, K_e = V Bᵀ D B.  Applied with the model's own
  small-strain kernel :func:`cdem.sim.kernels.block_forces_small_strain`, which is affine in
  the positions, so ``f(x0 + s u) − f(x0) = −s K u`` exactly up to round-off; it is also
  the exact tangent of the objective (Saint-Venant–Kirchhoff) kernel at the stress-free
  reference (checked in tests/test_stable_step.py by finite differences of
  :func:`cdem.sim.kernels.block_forces`);
* springs: the model's :func:`cdem.sim.kernels.elastic_springs` with zero old forces,
  velocity ``u`` and dt = 1, which returns −(kn n nᵀ + ks (I − n nᵀ)) (u_B − u_A),
  gathered per node like :func:`cdem.sim.kernels.node_update` does;
* rigid plane: the penalty k_wall on every node in all three directions (normal
  penalty plus the incremental tangential spring of the same stiffness).  It acts only
  on nodes in contact; taking every node in contact is the worst case (adding a
  positive semi-definite term can only raise ω_max).

ω_max² is the largest eigenvalue of the symmetric A = M^-1/2 K M^-1/2, found by
Lanczos (ARPACK, ``scipy.sparse.linalg.eigsh``) on the matrix-free operator: the
accelerated form of the power iteration, which converges in a few hundred products
where the plain power iteration needs thousands when the top of the spectrum is
clustered (the worst elements of a mesh give many nearly equal frequencies).  Its Ritz
value θ is a lower bound of λ_max; the returned ω_max² = θ + ‖A x − θ x‖ adds the
residual norm (there is an eigenvalue within it of θ).  The critical step 2/ω_max is
rounded *down* to 4 significant digits, so that BLAS round-off in the iteration never
changes a run's time step in its last bits.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from . import kernels

# iteration controls of :func:`max_frequency`
TOL = 1e-6  # ARPACK's relative accuracy of the Ritz value
MAX_PRODUCTS = 20_000


class StiffnessOperator:
    """Matrix-free K of the linearised undamaged model of a :class:`cdem.solver.Simulation`.

    ``op(u)`` returns K u for a displacement ``u`` (3, n_nodes); ``op.products`` counts
    the calls.  Springs set to broken or softened in ``sim`` are ignored: this is the
    model at its reference state.
    """

    def __init__(self, sim, wall: bool = True):
        b, p = sim.blocks, sim.params
        self.sim, self.wall = sim, wall
        self.x0 = b.x0
        self.f_ref = np.zeros_like(b.x0)
        self.f = np.zeros_like(b.x0)
        self._w = np.zeros(b.n_tets)
        kernels.block_forces_small_strain(
            b.x0, b.grad, b.volume, p.lame_lambda, p.shear_modulus, self.f_ref, self._w, False
        )
        self.normal = np.zeros((3, b.n_faces))
        kernels.face_normals(b.x0, b.face_nodes, self.normal)
        ns = b.n_springs
        # an undamaged spring state with infinite strengths: the elastic pass stays linear
        self.springs = kernels.undamaged_springs(ns, np.inf, np.inf)
        self.force = self.springs.force
        self.law = sim.law._replace(fracture=False)
        self.active = np.zeros(ns, np.bool_)
        self._no_skip = np.zeros(ns)  # kernels.elastic_springs' skipping, off
        # displacement scale: small against the mesh (round-off of x0 + s u stays ~1e-9 relative)
        self.scale = 1e-4 * float(np.cbrt(b.volume).min())
        self.products = 0

    def __call__(self, u: np.ndarray) -> np.ndarray:
        sim, b, p = self.sim, self.sim.blocks, self.sim.params  # noqa: F841
        self.products += 1
        umax = float(np.abs(u).max())
        if umax == 0.0:
            return np.zeros_like(u)
        s = self.scale / umax
        kernels.block_forces_small_strain(
            self.x0 + s * u, b.grad, b.volume, p.lame_lambda, p.shear_modulus, self.f, self._w, False
        )
        ku = (self.f_ref - self.f) / s
        self.springs.fn[:] = 0.0
        self.springs.fs[:] = 0.0
        kernels.elastic_springs(
            u, 1.0, self.normal, sim.geometry, self.springs, self.law, self.active, self._no_skip, np.inf
        )
        # gather as kernels.node_update does: +force on side B, -force on side A
        ku -= (self.force[:, b.node_spring] * b.node_sign).sum(axis=1)
        if self.wall:
            ku += sim.k_wall * u
        return ku


def max_frequency(sim, mass: np.ndarray | None = None, wall: bool = True, tol: float = TOL, seed: int = 0) -> dict:
    """Largest natural frequency ω_max (rad/s) of the linearised model of ``sim``.

    ``mass`` (n_nodes,) defaults to ``sim.mass``.  Returns a dict with ``omega_max``
    (from θ + residual), ``ritz`` (θ), ``residual`` (‖A x − θ x‖, x normalised),
    ``products`` (K u evaluations), ``seconds`` and ``mode`` (the eigenvector as
    (3, n_nodes) displacement, M-normalised).  Raises RuntimeError if ARPACK does not
    converge or the relative residual exceeds 1e-3.
    """
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh

    t0 = _time.perf_counter()
    mass = sim.mass if mass is None else np.asarray(mass, float)
    op = StiffnessOperator(sim, wall=wall)
    nn = mass.shape[0]
    inv_sqrt_m = 1.0 / np.sqrt(mass)

    def matvec(y):
        y = np.asarray(y).reshape(3, nn)
        return (inv_sqrt_m * op(inv_sqrt_m * y)).ravel()

    a = LinearOperator((3 * nn, 3 * nn), matvec=matvec, dtype=np.float64)
    v0 = np.random.default_rng(seed).standard_normal(3 * nn)  # deterministic start
    try:
        vals, vecs = eigsh(a, k=1, which="LA", tol=tol, v0=v0, maxiter=MAX_PRODUCTS)
    except ArpackNoConvergence as exc:
        raise RuntimeError(f"the Lanczos iteration for omega_max did not converge in {op.products} products") from exc
    x = vecs[:, 0] / np.linalg.norm(vecs[:, 0])
    ax = matvec(x)
    theta = float(x @ ax)
    residual = float(np.linalg.norm(ax - theta * x))
    if not theta > 0 or residual > 1e-3 * theta:
        raise RuntimeError(f"omega_max not converged: Ritz value {theta:.4g}, residual {residual:.3g}")
    return {
        "omega_max": math.sqrt(theta + residual),
        "ritz": theta,
        "residual": residual,
        "products": op.products,
        "seconds": _time.perf_counter() - t0,
        "mode": (inv_sqrt_m * x.reshape(3, nn)),
    }


def round_down(x: float, digits: int = 4) -> float:
    """``x`` > 0 rounded down to ``digits`` significant digits."""
    e = math.floor(math.log10(x)) - digits + 1
    return math.floor(x / 10.0**e) * 10.0**e


def power_time_step(sim, mass: np.ndarray | None = None) -> tuple[float, dict]:
    """Critical step 2/ω_max of the linearised model (rounded down, 4 digits) and the
    :func:`max_frequency` record."""
    info = max_frequency(sim, mass=mass, wall=sim.wall)
    return round_down(2.0 / info["omega_max"]), info


def node_stiffness(sim) -> np.ndarray:
    """Per-node Gershgorin stiffness S (N/m) of the ``bound`` estimate: ω_node² = S / m.

    S = m (2 c_p / h_min)² + 2 Σ kn A_c of the node's springs + k_wall, m the lumped
    (unscaled) mass, so that :meth:`cdem.solver.Simulation.critical_time_step` =
    2 / √max(S / m).
    """
    b, p = sim.blocks, sim.params
    c_p = math.sqrt(p.p_wave_modulus / p.density)
    omega_block = np.tile(2.0 * c_p / b.h_min, 4)
    k_node = sim.k_wall.copy()
    np.add.at(k_node, b.spring_a, 2.0 * sim.k_normal)
    np.add.at(k_node, b.spring_b, 2.0 * sim.k_normal)
    return omega_block**2 * sim.lumped_mass + k_node


def scaled_mass(sim, dt_target: float) -> np.ndarray:
    """Selective mass scaling: the nodal masses with mass added only to the nodes whose
    own (Gershgorin) critical step 2 √(m / S) is below ``dt_target``, just enough to
    bring it to ``dt_target``: m' = max(m, S (dt_target / 2)²)."""
    return np.maximum(sim.mass, node_stiffness(sim) * (0.5 * dt_target) ** 2)
