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

ω_max² is the largest eigenvalue of the symmetric A = M^-1/2 K M^-1/2, found by a
Lanczos iteration on the matrix-free operator (:func:`lanczos_max`): the accelerated
form of the power iteration, which converges in tens of products where the plain power
iteration needs thousands when the top of the spectrum is clustered (the worst elements
of a mesh give many nearly equal frequencies).  Every operation of it is fixed-order
arithmetic of this package (the dot products summed over fixed chunks in a fixed order,
the tridiagonal eigenvalue by bisection), with no BLAS, LAPACK or ARPACK routine, whose
kernels round differently from one CPU to the next: the step of a run is the same bits
on every machine (tests/test_stable_step.py forces OpenBLAS to another CPU's kernels).
Its Ritz value θ is a lower bound of λ_max; the returned ω_max² = θ + ‖A y − θ y‖ adds
the residual norm of the Ritz vector y (there is an eigenvalue within it of θ).  The
critical step 2/ω_max is rounded *down* to 4 significant digits.
"""

from __future__ import annotations

import math
import time as _time

import numba as nb
import numpy as np
from numba import prange

from cdem.errors import CdemError

from . import kernels

# iteration controls of :func:`max_frequency`
TOL = 1e-6  # relative accuracy of the Ritz value: Lanczos residual estimate ≤ TOL θ
MAX_ITERATIONS = 2_000
#: the looser tolerance of a slowly converging iteration (:func:`lanczos_max`), after
#: LOOSE_START iterations (the sphere meshes converge to TOL in 20-60)
LOOSE_START = 100
LOOSE_TOL = 1e-4
#: fixed chunks of :func:`fixed_order_dot` (the same partition for any thread count)
CHUNKS = 256


@nb.njit(cache=True, parallel=True)
def fixed_order_dot(a, b):
    """a·b of two 1-D arrays, summed chunk by chunk in a fixed order (no BLAS): the same
    bits for any CPU and thread count."""
    n = a.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    part = np.zeros(CHUNKS)
    for c in prange(CHUNKS):
        s = 0.0
        for i in range(c * size, min(n, (c + 1) * size)):
            s += a[i] * b[i]
        part[c] = s
    total = 0.0
    for c in range(CHUNKS):
        total += part[c]
    return total


@nb.njit(cache=True)
def tridiagonal_max(alpha, beta, k):
    """Largest eigenvalue θ of the k×k symmetric tridiagonal T (diagonal ``alpha[:k]``,
    off-diagonal ``beta[1:k]``), by bisection on the Sturm count, and |s_k|, the last
    component of its unit eigenvector (the Lanczos residual is β_{k+1} |s_k|).

    s follows from the rows of (θ − T) s = 0: s_{j+1} = d_j s_j / β_{j+1}, d_j the LDLᵀ
    pivots of θ − T_j, positive for j < k where θ is above every eigenvalue of the
    leading blocks (interlacing), so no cancellation; summed in logarithms.  Returns
    |s_k| = inf where a pivot is not positive (θ not yet separated)."""
    lo = alpha[0]
    hi = alpha[0]
    for j in range(k):  # Gershgorin interval
        r = (abs(beta[j]) if j > 0 else 0.0) + (abs(beta[j + 1]) if j + 1 < k else 0.0)
        lo = min(lo, alpha[j] - r)
        hi = max(hi, alpha[j] + r)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        count = 0  # eigenvalues of T above mid: negative pivots of mid - T
        d = 1.0
        for j in range(k):
            d = mid - alpha[j] - (beta[j] * beta[j] / d if j > 0 else 0.0)
            if d == 0.0:
                d = 1e-300
            if d < 0.0:
                count += 1
        if count > 0:
            lo = mid
        else:
            hi = mid
    theta = hi
    log_s = 0.0  # log s_1 = 0
    log_norm2 = 0.0  # log Σ s_j², accumulated stably
    d = 1.0
    for j in range(k - 1):
        d = theta - alpha[j] - (beta[j] * beta[j] / d if j > 0 else 0.0)
        if not d > 0.0:
            return theta, np.inf
        log_s += math.log(d) - math.log(abs(beta[j + 1]))
        big = max(log_norm2, 2.0 * log_s)
        log_norm2 = big + math.log(math.exp(log_norm2 - big) + math.exp(2.0 * log_s - big))
    return theta, math.exp(log_s - 0.5 * log_norm2)


def lanczos_max(matvec, v0, tol=TOL, max_iterations=MAX_ITERATIONS):
    """Largest eigenvalue of the symmetric operator ``matvec`` on 1-D vectors, by the
    Lanczos recurrence from ``v0`` without restarts: β_{j+1} v_{j+1} = A v_j − α_j v_j
    − β_j v_{j−1}.  Stops when the residual estimate β_{j+1}|s_j| ≤ tol θ (≤ LOOSE_TOL θ
    after LOOSE_START iterations: the dense band edge of a long regular mesh), then runs the
    recurrence again (the same arithmetic, so the same vectors) to form the Ritz vector
    y = Σ s_j v_j.  Loss of orthogonality only repeats converged Ritz values, it does not
    move the largest one.  Returns (θ, y, iterations)."""
    alpha = np.zeros(max_iterations + 1)
    beta = np.zeros(max_iterations + 2)
    v_first = v0 / math.sqrt(fixed_order_dot(v0, v0))
    v, v_old = v_first, np.zeros_like(v0)
    k = 0
    for j in range(max_iterations):
        w = matvec(v) - beta[j] * v_old
        alpha[j] = fixed_order_dot(w, v)
        w -= alpha[j] * v
        beta[j + 1] = math.sqrt(fixed_order_dot(w, w))
        theta, s_last = tridiagonal_max(alpha, beta, j + 1)
        k = j + 1
        if beta[j + 1] * s_last <= tol * abs(theta) or beta[j + 1] == 0.0:
            break
        # the dense top of the spectrum of a long regular mesh (a band edge) converges as
        # 1/k²: after LOOSE_START iterations the looser LOOSE_TOL (the step then moves by
        # < 1e-4 of itself; the caller checks the true residual)
        if k >= LOOSE_START and beta[j + 1] * s_last <= LOOSE_TOL * abs(theta):
            break
        v_old, v = v, w / beta[j + 1]
    else:
        raise RuntimeError(f"the Lanczos iteration for omega_max did not converge in {max_iterations} products")
    s = ritz_components(alpha, beta, k, theta)
    y = s[0] * v_first
    v, v_old = v_first, np.zeros_like(v0)
    for j in range(k - 1):  # the same recurrence, with the α, β already found
        w = matvec(v) - beta[j] * v_old
        w -= alpha[j] * v
        v_old, v = v, w / beta[j + 1]
        y += s[j + 1] * v
    return theta, y, k


@nb.njit(cache=True)
def ritz_components(alpha, beta, k, theta):
    """The unit eigenvector s of T_k for its largest eigenvalue θ (:func:`tridiagonal_max`'s
    recurrence, every component)."""
    log_s = np.zeros(k)
    d = 1.0
    for j in range(k - 1):
        d = theta - alpha[j] - (beta[j] * beta[j] / d if j > 0 else 0.0)
        d = max(d, 1e-300)
        log_s[j + 1] = log_s[j] + math.log(d) - math.log(abs(beta[j + 1]))
    big = log_s.max()
    s = np.exp(log_s - big)
    norm = 0.0
    for j in range(k):
        norm += s[j] * s[j]
    return s / math.sqrt(norm)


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
            b.x0, b.grad, b.volume, p.block_lambda, p.block_shear_modulus, self.f_ref, self._w, False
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
            self.x0 + s * u, b.grad, b.volume, p.block_lambda, p.block_shear_modulus, self.f, self._w, False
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
    (3, n_nodes) displacement, M-normalised).  Raises RuntimeError if the Lanczos
    iteration does not converge or the relative residual exceeds 1e-3.
    """
    t0 = _time.perf_counter()
    mass = sim.mass if mass is None else np.asarray(mass, float)
    op = StiffnessOperator(sim, wall=wall)
    nn = mass.shape[0]
    inv_sqrt_m = 1.0 / np.sqrt(mass)

    def matvec(y):
        y = np.asarray(y).reshape(3, nn)
        return (inv_sqrt_m * op(inv_sqrt_m * y)).ravel()

    v0 = np.random.default_rng(seed).standard_normal(3 * nn)  # deterministic start
    _, y, iterations = lanczos_max(matvec, v0, tol=tol)
    x = y / math.sqrt(fixed_order_dot(y, y))
    ax = matvec(x)
    theta = fixed_order_dot(x, ax)  # Rayleigh quotient of the Ritz vector
    r = ax - theta * x
    residual = math.sqrt(fixed_order_dot(r, r))
    if not theta > 0 or residual > 1e-3 * theta:
        raise RuntimeError(f"omega_max not converged: Ritz value {theta:.4g}, residual {residual:.3g}")
    return {
        "omega_max": math.sqrt(theta + residual),
        "ritz": theta,
        "residual": residual,
        "products": op.products,
        "iterations": iterations,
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
    c_p = math.sqrt(p.block_p_wave_modulus / p.density)  # the blocks' wave speed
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


def budget_target(sim, dt_target: float, budget: float) -> float:
    """The largest target step ≤ ``dt_target`` whose selective mass scaling
    (:func:`scaled_mass`) adds at most ``budget`` × the total mass.

    The added mass A(t) = Σ max(0, S_i t²/4 − m_i) grows with t and is quadratic in t
    between consecutive node steps t_i = 2 √(m_i/S_i): with the nodes sorted by t_i and
    the k fastest-to-limit ones scaled, A = t²/4 Σ_{i≤k} S_i − Σ_{i≤k} m_i, solved for
    A = budget × M on the first interval where the budget is reached (exact)."""
    s = node_stiffness(sim)
    m = sim.lumped_mass
    allowed = budget * float(m.sum())
    t_node = 2.0 * np.sqrt(m / s)
    order = np.argsort(t_node, kind="stable")
    t_sorted, s_cum, m_cum = t_node[order], np.cumsum(s[order]), np.cumsum(m[order])
    added_at_next = 0.25 * t_sorted[1:] ** 2 * s_cum[:-1] - m_cum[:-1]  # A at t_(k+1), k scaled
    reached = np.flatnonzero(added_at_next > allowed)
    if reached.size == 0 and 0.25 * dt_target**2 * s_cum[-1] - m_cum[-1] <= allowed:
        return float(dt_target)
    k = int(reached[0]) if reached.size else len(t_sorted) - 1  # nodes 0..k are scaled
    t_budget = 2.0 * math.sqrt((allowed + m_cum[k]) / s_cum[k])
    return float(min(dt_target, t_budget))


def apply_mass_scaling(sim) -> None:
    """Set up a new simulation's masses from ``numerics.mass_scaling_*``.

    ``sim.lumped_mass`` keeps the lumped masses; ``sim.mass`` becomes the scaled ones
    (:func:`scaled_mass`) at the target ``mass_scaling_dt``, or ``mass_scaling_ratio`` ×
    the mesh's own ``bound`` step, lowered to the budget's step (:func:`budget_target`)
    where ``mass_scaling_budget`` is set; ``sim.added_mass_fraction`` is what was added
    over the lumped total. Both targets given is refused."""
    p = sim.params
    sim.lumped_mass = sim.mass  # before mass scaling
    sim.added_mass_fraction = 0.0
    if p.mass_scaling_dt is not None and p.mass_scaling_ratio is not None:
        raise CdemError(
            f"numerics.mass_scaling_dt = {p.mass_scaling_dt} and numerics.mass_scaling_ratio = "
            f"{p.mass_scaling_ratio} are both set: give one target for the selective mass scaling "
            "(the ratio's default is 1.5 since 0.4.0: pass mass_scaling_ratio=None with an absolute target)"
        )
    sim.mass_scaling_target = p.mass_scaling_dt
    if p.mass_scaling_ratio is not None:  # the target relative to this mesh's own bound step
        sim.mass_scaling_target = p.mass_scaling_ratio * sim.critical_time_step("bound")
    if sim.mass_scaling_target is None:
        return
    if p.mass_scaling_budget is not None:  # lowered to the step that adds at most the budget
        sim.mass_scaling_target = budget_target(sim, sim.mass_scaling_target, p.mass_scaling_budget)
    sim.mass = scaled_mass(sim, sim.mass_scaling_target)
    sim.added_mass_fraction = float((sim.mass.sum() - sim.lumped_mass.sum()) / sim.lumped_mass.sum())
