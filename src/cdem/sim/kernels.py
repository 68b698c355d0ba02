"""Numba kernels of one explicit CDEM step (MODEL.md §2–3).

Three passes, each a flat ``prange`` loop that writes only its own entries (no scatter
races, so a run is bit-identical for any thread count):

1. ``block_forces``  – constant-strain tets, nodal forces from the block stress (eq. 1);
2. ``spring_forces`` – interface springs: incremental trial forces (eq. 2), tension
   cut-off with linear fracture-energy softening (eq. 3), Mohr–Coulomb shear with
   softening (eq. 4), strain-rate peak strength (eq. 5), broken springs as frictional
   contacts;
3. ``node_update``   – gather spring forces, rigid-plane penalty contact with friction,
   Cundall local damping, explicit update v += a dt, x += v dt.

Arrays are structure-of-arrays: vectors are stored as (3, n).  Node ``k*n_tets + e``
is corner k of block e.  Dissipated work is accumulated per spring / per node so that
the energy sums are taken (deterministically) only at output times.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from numba import prange

JIT = dict(cache=True, parallel=True, fastmath=False, boundscheck=False, error_model="numpy")


@nb.njit(inline="always", cache=True)
def deformation_gradient(x, grad, e, n):
    """F = Σ_k (x_k − x_0) ⊗ ∇N_k of block ``e`` (constant over the tet), row-major."""
    i1 = n + e
    i2 = 2 * n + e
    i3 = 3 * n + e
    a1x = x[0, i1] - x[0, e]
    a1y = x[1, i1] - x[1, e]
    a1z = x[2, i1] - x[2, e]
    a2x = x[0, i2] - x[0, e]
    a2y = x[1, i2] - x[1, e]
    a2z = x[2, i2] - x[2, e]
    a3x = x[0, i3] - x[0, e]
    a3y = x[1, i3] - x[1, e]
    a3z = x[2, i3] - x[2, e]
    return (
        a1x * grad[0, e] + a2x * grad[3, e] + a3x * grad[6, e],
        a1x * grad[1, e] + a2x * grad[4, e] + a3x * grad[7, e],
        a1x * grad[2, e] + a2x * grad[5, e] + a3x * grad[8, e],
        a1y * grad[0, e] + a2y * grad[3, e] + a3y * grad[6, e],
        a1y * grad[1, e] + a2y * grad[4, e] + a3y * grad[7, e],
        a1y * grad[2, e] + a2y * grad[5, e] + a3y * grad[8, e],
        a1z * grad[0, e] + a2z * grad[3, e] + a3z * grad[6, e],
        a1z * grad[1, e] + a2z * grad[4, e] + a3z * grad[7, e],
        a1z * grad[2, e] + a2z * grad[5, e] + a3z * grad[8, e],
    )


@nb.njit(inline="always", cache=True)
def nodal_forces(f, grad, e, n, p00, p01, p02, p10, p11, p12, p20, p21, p22):
    """f_k = P ∇N_k on corners 1..3 of block ``e`` and f_0 = −(f_1 + f_2 + f_3).

    P is the (first Piola–Kirchhoff) stress already multiplied by −V.
    """
    for k in range(1, 4):
        gx = grad[3 * k - 3, e]
        gy = grad[3 * k - 2, e]
        gz = grad[3 * k - 1, e]
        f[0, k * n + e] = p00 * gx + p01 * gy + p02 * gz
        f[1, k * n + e] = p10 * gx + p11 * gy + p12 * gz
        f[2, k * n + e] = p20 * gx + p21 * gy + p22 * gz
    f[0, e] = -(f[0, n + e] + f[0, 2 * n + e] + f[0, 3 * n + e])
    f[1, e] = -(f[1, n + e] + f[1, 2 * n + e] + f[1, 3 * n + e])
    f[2, e] = -(f[2, n + e] + f[2, 2 * n + e] + f[2, 3 * n + e])


@nb.njit(inline="always", cache=True)
def strain_energy(volume, lam, mu, e00, e11, e22, e01, e02, e12):
    """V (μ E:E + λ tr(E)²/2) of a symmetric strain."""
    tr = e00 + e11 + e22
    return volume * (
        mu * (e00 * e00 + e11 * e11 + e22 * e22 + 2.0 * (e01 * e01 + e02 * e02 + e12 * e12)) + 0.5 * lam * tr * tr
    )


@nb.njit(**JIT)
def block_forces(x, grad, volume, lam, mu, f, w_block, record):
    """Elastic forces of constant-strain tets (eq. 1), written to ``f`` (3, 4n).

    Objective by construction: the Green–Lagrange strain E = (FᵀF − I)/2 vanishes in a
    rigid rotation.  The stress S = λ tr(E) I + 2μ E is eq. 1 integrated (linear
    elasticity, K − 2G/3 = λ, G = μ), the nodal forces f_k = −V (F S) ∇N_k.  With
    ``record`` the strain energy V (μ E:E + λ tr(E)²/2) of each block goes to ``w_block``.
    """
    n = volume.shape[0]
    for e in prange(n):
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = deformation_gradient(x, grad, e, n)
        # Green-Lagrange strain E = (F^T F - I) / 2
        e00 = 0.5 * (f00 * f00 + f10 * f10 + f20 * f20 - 1.0)
        e11 = 0.5 * (f01 * f01 + f11 * f11 + f21 * f21 - 1.0)
        e22 = 0.5 * (f02 * f02 + f12 * f12 + f22 * f22 - 1.0)
        e01 = 0.5 * (f00 * f01 + f10 * f11 + f20 * f21)
        e02 = 0.5 * (f00 * f02 + f10 * f12 + f20 * f22)
        e12 = 0.5 * (f01 * f02 + f11 * f12 + f21 * f22)
        # second Piola-Kirchhoff stress, eq. (1)
        tr = e00 + e11 + e22
        s00 = lam * tr + 2.0 * mu * e00
        s11 = lam * tr + 2.0 * mu * e11
        s22 = lam * tr + 2.0 * mu * e22
        s01 = 2.0 * mu * e01
        s02 = 2.0 * mu * e02
        s12 = 2.0 * mu * e12
        # first Piola-Kirchhoff P = F S, times -V
        v = -volume[e]
        nodal_forces(
            f,
            grad,
            e,
            n,
            v * (f00 * s00 + f01 * s01 + f02 * s02),
            v * (f00 * s01 + f01 * s11 + f02 * s12),
            v * (f00 * s02 + f01 * s12 + f02 * s22),
            v * (f10 * s00 + f11 * s01 + f12 * s02),
            v * (f10 * s01 + f11 * s11 + f12 * s12),
            v * (f10 * s02 + f11 * s12 + f12 * s22),
            v * (f20 * s00 + f21 * s01 + f22 * s02),
            v * (f20 * s01 + f21 * s11 + f22 * s12),
            v * (f20 * s02 + f21 * s12 + f22 * s22),
        )
        if record:
            w_block[e] = strain_energy(volume[e], lam, mu, e00, e11, e22, e01, e02, e12)


@nb.njit(**JIT)
def block_forces_small_strain(x, grad, volume, lam, mu, f, w_block, record):
    """Non-objective variant of :func:`block_forces` for the model study
    (docs/model_needs.md).

    Small-strain linear elasticity, ε = sym(F) − I, σ = λ tr(ε) I + 2μ ε, f_k = −V σ ∇N_k:
    eq. (1) without any rotation correction, so a rotating block is spuriously
    stressed.  Selected by ``numerics.objective_stress: false``.
    """
    n = volume.shape[0]
    for e in prange(n):
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = deformation_gradient(x, grad, e, n)
        e00 = f00 - 1.0
        e11 = f11 - 1.0
        e22 = f22 - 1.0
        e01 = 0.5 * (f01 + f10)
        e02 = 0.5 * (f02 + f20)
        e12 = 0.5 * (f12 + f21)
        tr = e00 + e11 + e22
        v = -volume[e]
        s01 = v * 2.0 * mu * e01
        s02 = v * 2.0 * mu * e02
        s12 = v * 2.0 * mu * e12
        nodal_forces(
            f,
            grad,
            e,
            n,
            v * (lam * tr + 2.0 * mu * e00),
            s01,
            s02,
            s01,
            v * (lam * tr + 2.0 * mu * e11),
            s12,
            s02,
            s12,
            v * (lam * tr + 2.0 * mu * e22),
        )
        if record:
            w_block[e] = strain_energy(volume[e], lam, mu, e00, e11, e22, e01, e02, e12)


@nb.njit(inline="always", cache=True)
def face_cross(x, p0, p1, p2):
    """(x1 − x0) × (x2 − x0) of the face (p0, p1, p2): twice its area times its normal."""
    ux = x[0, p1] - x[0, p0]
    uy = x[1, p1] - x[1, p0]
    uz = x[2, p1] - x[2, p0]
    wx = x[0, p2] - x[0, p0]
    wy = x[1, p2] - x[1, p0]
    wz = x[2, p2] - x[2, p0]
    return uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx


@nb.njit(**JIT)
def face_normals(x, face_nodes, normal):
    """Current outward unit normal of block A's face of every interface (A -> B)."""
    nf = face_nodes.shape[1]
    for f in prange(nf):
        nx, ny, nz = face_cross(x, face_nodes[0, f], face_nodes[1, f], face_nodes[2, f])
        inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
        normal[0, f] = nx * inv
        normal[1, f] = ny * inv
        normal[2, f] = nz * inv


@nb.njit(inline="always", cache=True)
def trial_increment(v, dt, normal, spring_a, spring_b, fs, s, ks):
    """Relative displacement increment Δu of spring ``s``'s node pair (B w.r.t. A) over
    ``dt``, its normal part, and the elastic trial shear force of eq. (2), the old one
    carried into the current face plane first (objectivity; the magnitude lost,
    |Fs| θ²/2 per step, is negligible at θ = ω dt ~ 1e-4)."""
    f = s // 3
    nx = normal[0, f]
    ny = normal[1, f]
    nz = normal[2, f]
    a = spring_a[s]
    b = spring_b[s]
    dux = (v[0, b] - v[0, a]) * dt
    duy = (v[1, b] - v[1, a]) * dt
    duz = (v[2, b] - v[2, a]) * dt
    dun = dux * nx + duy * ny + duz * nz
    sx = fs[0, s]
    sy = fs[1, s]
    sz = fs[2, s]
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx + ks * (dux - dun * nx)
    sy -= sn * ny + ks * (duy - dun * ny)
    sz -= sn * nz + ks * (duz - dun * nz)
    return nx, ny, nz, dux, duy, duz, dun, sx, sy, sz


class SpringGeometry(NamedTuple):
    """The springs of the interfaces (spring ``3f + i`` is vertex i of face f)."""

    node_a: np.ndarray  # (S,) int32: the split node of block A
    node_b: np.ndarray  # (S,) int32: the coincident split node of block B
    area: np.ndarray  # (S,) tributary area A_c = face area / 3, m²
    length: np.ndarray  # (S,) characteristic length L of the two blocks (mean altitude), m
    k_normal: np.ndarray  # (S,) kn·A_c, N/m (ks·A_c = shear_ratio·kn·A_c)
    strength_factor: np.ndarray  # (S,) the face's static strengths σt0 w, c0 w over σt0, c0 (1: uniform)


class SpringState(NamedTuple):
    """State of every spring, carried from step to step."""

    fn: np.ndarray  # (S,) normal force, compression positive, N
    fs: np.ndarray  # (3, S) shear force in the face plane, N
    u_pn: np.ndarray  # (S,) accumulated plastic opening, m (eq. 3)
    u_ps: np.ndarray  # (S,) accumulated plastic slip, m (eq. 4)
    softening_t: np.ndarray  # (S,) int8: 1 once tensile softening has started (σt_peak frozen)
    softening_c: np.ndarray  # (S,) int8: 1 once shear softening has started (c_peak frozen)
    peak_t: np.ndarray  # (S,) frozen peak tensile strength σt_peak, Pa (eq. 5)
    peak_c: np.ndarray  # (S,) frozen peak cohesion c_peak, Pa (eq. 5)
    broken: np.ndarray  # (S,) int8: 1 once σt or c reached zero (a contact from then on)
    # strength_t, strength_c: the elastic pass's σt and c (Pa): the softened ones once
    # damaged; while undamaged σt0 and c0, or a lower bound on the peak of eq. (5)
    strength_t: np.ndarray  # (S,) σt of the elastic pass's check, Pa
    strength_c: np.ndarray  # (S,) c of the elastic pass's check, Pa
    rate_t: np.ndarray  # (S,) tensile strain rate of eq. (5) by the measure, current or running max, 1/s
    rate_c: np.ndarray  # (S,) shear strain rate of eq. (5), 1/s
    onset_t: np.ndarray  # (S,) Tuler-Butcher integral of the tensile excess, ∫ max(0, σ/σt0 − 1)^λ dt, s
    onset_c: np.ndarray  # (S,) the same of the shear excess over the static Mohr-Coulomb limit, s
    w_fracture: np.ndarray  # (S,) cumulative work of softening of the intact spring, J (eqs. 10-11)
    w_friction: np.ndarray  # (S,) cumulative Coulomb slip work of the broken spring, J (eqs. 12-14)
    force: np.ndarray  # (3, S + 1) force on node B (node A gets −force); column S stays 0


def undamaged_springs(n_springs: int, strength_t: float, strength_c: float) -> SpringState:
    """The state of ``n_springs`` unloaded, undamaged springs whose current strengths (for
    the elastic pass) are ``strength_t`` and ``strength_c`` (Pa; σt0 and c0 in a run)."""
    ns = n_springs
    return SpringState(
        fn=np.zeros(ns),
        fs=np.zeros((3, ns)),
        u_pn=np.zeros(ns),
        u_ps=np.zeros(ns),
        softening_t=np.zeros(ns, np.int8),
        softening_c=np.zeros(ns, np.int8),
        peak_t=np.zeros(ns),
        peak_c=np.zeros(ns),
        broken=np.zeros(ns, np.int8),
        strength_t=np.full(ns, strength_t),
        strength_c=np.full(ns, strength_c),
        rate_t=np.zeros(ns),
        rate_c=np.zeros(ns),
        onset_t=np.zeros(ns),
        onset_c=np.zeros(ns),
        w_fracture=np.zeros(ns),
        w_friction=np.zeros(ns),
        force=np.zeros((3, ns + 1)),
    )


class InterfaceLaw(NamedTuple):
    """Parameters of the interface law, eqs. 2-5 (Table 1 and the numerics)."""

    fracture: bool  # False: springs never soften or break (elastic runs)
    shear_ratio: float  # ks / kn
    tensile_strength: float  # static σt0, Pa
    cohesion: float  # static c0, Pa
    tan_phi: float  # tan φ
    gf_t: float  # tensile fracture energy Gft, Pa·m
    gf_s: float  # shear fracture energy Gfs, Pa·m
    e_t: float  # rate exponent e2 of σt (eq. 5)
    e_s: float  # rate exponent e1 of c (eq. 5)
    rate_scaled_gf: bool  # Gf scaled with the rate-enhanced peak (not the paper's choice)
    rate_from_state: bool  # eq. (5)'s rate from SpringState.rate_t/rate_c (False: the spring's own current rate)
    monotone_rate: bool  # rate_from_state and that rate is a running max (strain_rate_memory: max)
    tuler_butcher: bool  # softening starts by the Tuler-Butcher integral instead of eq. (5)
    tb_exponent: float  # λ of the integral
    tb_integral_t: float  # K of the tensile mode, s
    tb_integral_c: float  # K of the shear mode, s


@nb.njit(inline="always", cache=True)
def rate_peak(static, rate, exponent):
    """Rate-dependent peak strength, eq. (5): σ0 (1 + ε̇)^e with ε̇ in 1/s."""
    return static * (1.0 + rate) ** exponent


@nb.njit(inline="always", cache=True)
def fracture_energy(gf, peak, static, rate_scaled):
    """Gf, or Gf·σ_peak/σ0 when the fracture energy is rate-scaled (an option)."""
    return gf * peak / static if rate_scaled and static > 0.0 else gf


@nb.njit(inline="always", cache=True)
def linear_softening(peak, gf, u_p):
    """Softening modulus h = σ_peak² / (2 Gf) (Pa/m) and the softened strength
    max(0, σ_peak − h u_p) of eqs. (3)-(4): the work from peak to zero is exactly Gf per
    unit area.  Gf = 0 is perfectly brittle (h = ∞: the strength holds until it breaks)."""
    if gf > 0.0:
        h = peak * peak / (2.0 * gf)
        return h, max(0.0, peak - h * u_p)
    return math.inf, peak


@nb.njit(inline="always", cache=True)
def softening_return(excess, strength, h, k_area, denominator):
    """Return mapping of linear softening, shared by eqs. (3) and (4).

    A trial force ``excess`` (N) above the current limit is taken back by a plastic
    increment du = excess / (k A_c − h A_c) (``denominator``, N/m), which lowers the
    strength to strength − h du.  Returns (du, new strength); the new strength is
    negative (the spring fails in this step) where softening is steeper than the
    spring (h ≥ k: snap-back) or it passes zero.
    """
    if h < k_area:
        du = excess / denominator
        return du, strength - h * du
    return 0.0, -1.0


@nb.njit(inline="always", cache=True)
def dissipated_work(fn_old, s_old2, fn_new, s_new, kn, ks, f_old, gx, gy, gz, dux, duy, duz):
    """Work dissipated by a spring over one step: E_old − E_new − ½ (F_old + F_new)·Δu,
    which closes the spring's energy balance exactly (``f_old``: (3,) force of the
    previous step on node B)."""
    e_old = 0.5 * fn_old * fn_old / kn + 0.5 * s_old2 / ks
    e_new = 0.5 * fn_new * fn_new / kn + 0.5 * s_new * s_new / ks
    return e_old - e_new - 0.5 * ((f_old[0] + gx) * dux + (f_old[1] + gy) * duy + (f_old[2] + gz) * duz)


@nb.njit(**JIT)
def elastic_springs(v, dt, normal, geom, st, law, active, skip_until, travel):
    """Elastic trial update, eq. (2), of every spring; flags the ones the full law needs.

    Branch-free so that it vectorises.  A spring is ``active`` (handed to
    :func:`spring_law`) if it is broken, or if its trial forces exceed its current
    strengths σt A_c (tension) or Fn tan φ + c A_c (shear): while undamaged σt0 and c0
    (the rate factor of eq. 5 is >= 1, so below them nothing can yield), raised with a
    running-max rate to the largest rate-enhanced peak :func:`spring_law` has found
    (the rate can only grow, so σ0 (1 + ε̇)^e stays above it); the softened σt and c
    once damaged.  Inactive springs get their new forces here; active ones
    keep their old state for :func:`spring_law`.  Broken pairs whose ``skip_until`` is
    beyond ``travel`` (certain to stay apart, see :func:`spring_law`) keep their state
    but are not flagged (``travel`` = inf: none is skipped).
    """
    ns = geom.node_a.shape[0]
    fn, fs, force = st.fn, st.fs, st.force
    for s in prange(ns):
        kn = geom.k_normal[s]
        nx, ny, nz, dux, duy, duz, dun, sx, sy, sz = trial_increment(
            v, dt, normal, geom.node_a, geom.node_b, fs, s, law.shear_ratio * kn
        )
        n_force = fn[s] - kn * dun
        area = geom.area[s]
        limit = max(0.0, n_force * law.tan_phi + st.strength_c[s] * area)
        over = (-n_force > st.strength_t[s] * area) | (sx * sx + sy * sy + sz * sz > limit * limit)
        broken = st.broken[s] != 0
        act = broken | (law.fracture & over)
        active[s] = act & ~(broken & (travel < skip_until[s]))
        keep = 1.0 if act else 0.0
        new = 1.0 - keep
        fn[s] = keep * fn[s] + new * n_force
        fs[0, s] = keep * fs[0, s] + new * sx
        fs[1, s] = keep * fs[1, s] + new * sy
        fs[2, s] = keep * fs[2, s] + new * sz
        force[0, s] = keep * force[0, s] + new * (n_force * nx + sx)
        force[1, s] = keep * force[1, s] + new * (n_force * ny + sy)
        force[2, s] = keep * force[2, s] + new * (n_force * nz + sz)


@nb.njit(inline="always", cache=True)
def pair_apart(x, a, b, normal, f, area, length):
    """The node pair of a broken interface is certainly not touching.

    A pair touches only while the two crack faces still face each other: overlap
    (negative gap along A's normal) below the blocks' characteristic length, tangential
    offset below the tributary patch size √A_c, and the faces aligned
    (:func:`faces_aligned`).  A pair whose fragments have flown apart, passed through
    each other or turned away exerts no force: the node-pair contact acts along A's
    normal only, so it is not conservative once the faces rotate apart, and without
    these limits a spinning fragment can pump energy into the model.  The contact force
    itself is incremental (it builds up from zero with the approach after first touch),
    so a pair that comes into contact already overlapped is not kicked apart.
    """
    dx = x[0, b] - x[0, a]
    dy = x[1, b] - x[1, a]
    dz = x[2, b] - x[2, a]
    gap = dx * normal[0, f] + dy * normal[1, f] + dz * normal[2, f]
    return gap >= 0.0 or -gap >= length or dx * dx + dy * dy + dz * dz - gap * gap >= area


@nb.njit(inline="always", cache=True)
def node_distance(x, i, j):
    """|x_j − x_i| of two nodes."""
    dx = x[0, j] - x[0, i]
    dy = x[1, j] - x[1, i]
    dz = x[2, j] - x[2, i]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@nb.njit(inline="always", cache=True)
def far_apart(x, a, b, area, length):
    """How far the nodes of a broken pair may still move, each, before :func:`pair_apart`
    could turn false: half of |d| − R(1 + 1e-6), with R² = L² + A_c, or 0.

    Whatever the normal n, |d|² >= L² + A_c means gap = d·n >= 0, or −gap >= L, or a
    tangential offset |d|² − gap² > A_c: apart.  The pair's distance changes by at most
    the sum of the two nodes' displacements; the factor 1 + 1e-6 keeps round-off of the
    tests far below the margin.
    """
    excess = node_distance(x, a, b) - (1.0 + 1e-6) * math.sqrt(length * length + area)
    return 0.5 * excess if excess > 0.0 else 0.0


@nb.njit(inline="always", cache=True)
def open_apart(x, a, b, normal, f, p0, p1, p2):
    """How far the nodes may still move, each, before the gap g = d·n > 0 of an open
    broken pair could close (:func:`pair_apart` is true while g >= 0), or 0.

    With every node moved by at most δ, d changes by at most 2δ and the edges u, w of
    A's face (p0, p1, p2) by 2δ, so c = u × w by at most 2δ(|u| + |w|) + 4δ², and the
    unit normal by at most 2|Δc|/|c|; the gap then changes by at most
    2δ + |d| |Δn| = k1 δ + k2 δ² (k1 = 2 + 4|d|(|u| + |w|)/|c|, k2 = 8|d|/|c|).  Returns
    0.999 of the root of k1 δ + k2 δ² = g; gaps below 1e-6 of the face size give 0 (the
    margin then stays far above round-off).
    """
    dx = x[0, b] - x[0, a]
    dy = x[1, b] - x[1, a]
    dz = x[2, b] - x[2, a]
    gap = dx * normal[0, f] + dy * normal[1, f] + dz * normal[2, f]
    cx, cy, cz = face_cross(x, p0, p1, p2)
    lu = node_distance(x, p0, p1)
    lw = node_distance(x, p0, p2)
    lc = math.sqrt(cx * cx + cy * cy + cz * cz)
    if not (gap > 1e-6 * (lu + lw)) or lc <= 0.0:
        return 0.0
    ld = node_distance(x, a, b)
    k1 = 2.0 + 4.0 * ld * (lu + lw) / lc
    k2 = 8.0 * ld / lc
    return 0.999 * 2.0 * gap / (k1 + math.sqrt(k1 * k1 + 4.0 * k2 * gap))


@nb.njit(inline="always", cache=True)
def idle_margin(x, geom, normal, s):
    """How far every node may move before the idle broken pair ``s`` could stop being
    apart: the larger of :func:`far_apart` and :func:`open_apart`."""
    a = geom.node_a[s]
    b = geom.node_b[s]
    f = s // 3
    far = far_apart(x, a, b, geom.area[s], geom.length[s])
    a0 = geom.node_a[3 * f]
    a1 = geom.node_a[3 * f + 1]
    a2 = geom.node_a[3 * f + 2]
    return max(far, open_apart(x, a, b, normal, f, a0, a1, a2))


@nb.njit(inline="always", cache=True)
def faces_aligned(x, b0, b1, b2, nx, ny, nz):
    """Block B's face (nodes b0, b1, b2) within ~25° of parallel to block A's (normal n)."""
    mx, my, mz = face_cross(x, b0, b1, b2)
    return mx * nx + my * ny + mz * nz >= 0.9 * math.sqrt(mx * mx + my * my + mz * mz)


# strain-rate measures of eq. (5) (numerics.strain_rate_measure)
RATE_SPRING, RATE_FACE, RATE_PRINCIPAL, RATE_CENTROID, RATE_NONLOCAL = 0, 1, 2, 3, 4
RATE_MEASURES = {
    "spring": RATE_SPRING,
    "face": RATE_FACE,
    "principal": RATE_PRINCIPAL,
    "centroid": RATE_CENTROID,
    "nonlocal": RATE_NONLOCAL,  # cdem.sim.nonlocal_rate: D averaged over numerics.strain_rate_length
}


@nb.njit(inline="always", cache=True)
def velocity_gradient(x, v, grad, e, n):
    """L = Ḟ F⁻¹ of block ``e`` in the current configuration (1/s), row-major: exactly the
    spin (L = −Lᵀ, D = 0) in a rigid rotation, so the rate measures are objective."""
    f00, f01, f02, f10, f11, f12, f20, f21, f22 = deformation_gradient(x, grad, e, n)
    g00, g01, g02, g10, g11, g12, g20, g21, g22 = deformation_gradient(v, grad, e, n)  # Ḟ
    c00 = f11 * f22 - f12 * f21  # cofactors: F⁻¹ = adj(F) / det F
    c01 = f02 * f21 - f01 * f22
    c02 = f01 * f12 - f02 * f11
    c10 = f12 * f20 - f10 * f22
    c11 = f00 * f22 - f02 * f20
    c12 = f02 * f10 - f00 * f12
    c20 = f10 * f21 - f11 * f20
    c21 = f01 * f20 - f00 * f21
    c22 = f00 * f11 - f01 * f10
    inv = 1.0 / (f00 * c00 + f01 * c10 + f02 * c20)
    return (
        (g00 * c00 + g01 * c10 + g02 * c20) * inv,
        (g00 * c01 + g01 * c11 + g02 * c21) * inv,
        (g00 * c02 + g01 * c12 + g02 * c22) * inv,
        (g10 * c00 + g11 * c10 + g12 * c20) * inv,
        (g10 * c01 + g11 * c11 + g12 * c21) * inv,
        (g10 * c02 + g11 * c12 + g12 * c22) * inv,
        (g20 * c00 + g21 * c10 + g22 * c20) * inv,
        (g20 * c01 + g21 * c11 + g22 * c21) * inv,
        (g20 * c02 + g21 * c12 + g22 * c22) * inv,
    )


@nb.njit(**JIT)
def block_velocity_gradients(x, v, grad, block_faces, face_live, grad_v):
    """L = Ḟ F⁻¹ (:func:`velocity_gradient`) of every block, once per step, into
    ``grad_v`` (n_tets, 9), block-major so that a face's gather of one block's L
    reads one or two cache lines, for the interface pass to gather.  Blocks none of whose
    interfaces is live (``face_live``: some spring of the face has not started softening,
    :func:`interface_strain_rates`) are skipped: no rate of theirs is used any more."""
    n = grad.shape[1]
    for e in prange(n):
        live = False
        for k in range(4):
            f = block_faces[k, e]
            if f >= 0 and face_live[f] != 0:
                live = True
        if live:
            l00, l01, l02, l10, l11, l12, l20, l21, l22 = velocity_gradient(x, v, grad, e, n)
            grad_v[e, 0] = l00
            grad_v[e, 1] = l01
            grad_v[e, 2] = l02
            grad_v[e, 3] = l10
            grad_v[e, 4] = l11
            grad_v[e, 5] = l12
            grad_v[e, 6] = l20
            grad_v[e, 7] = l21
            grad_v[e, 8] = l22


@nb.njit(inline="always", cache=True)
def mean_block_gradient(grad_v, ea, eb):
    """D̄ = sym(L̄) (six components xx, yy, zz, xy, xz, yz) and the spin W̄ = skew(L̄)
    (three components xy, xz, yz) of L̄ = (L_A + L_B) / 2 of blocks ``ea``, ``eb``, from
    their velocity gradients stored by :func:`block_velocity_gradients`."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = (
        grad_v[ea, 0],
        grad_v[ea, 1],
        grad_v[ea, 2],
        grad_v[ea, 3],
        grad_v[ea, 4],
        grad_v[ea, 5],
        grad_v[ea, 6],
        grad_v[ea, 7],
        grad_v[ea, 8],
    )
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = (
        grad_v[eb, 0],
        grad_v[eb, 1],
        grad_v[eb, 2],
        grad_v[eb, 3],
        grad_v[eb, 4],
        grad_v[eb, 5],
        grad_v[eb, 6],
        grad_v[eb, 7],
        grad_v[eb, 8],
    )
    return (
        0.5 * (a00 + b00),
        0.5 * (a11 + b11),
        0.5 * (a22 + b22),
        0.25 * (a01 + a10 + b01 + b10),
        0.25 * (a02 + a20 + b02 + b20),
        0.25 * (a12 + a21 + b12 + b21),
        0.25 * (a01 - a10 + b01 - b10),
        0.25 * (a02 - a20 + b02 - b20),
        0.25 * (a12 - a21 + b12 - b21),
    )


@nb.njit(inline="always", cache=True)
def extreme_eigenvalues(d00, d11, d22, d01, d02, d12):
    """Largest and smallest eigenvalue of a symmetric 3×3 tensor (closed form)."""
    q = (d00 + d11 + d22) / 3.0
    p1 = d01 * d01 + d02 * d02 + d12 * d12
    p2 = (d00 - q) ** 2 + (d11 - q) ** 2 + (d22 - q) ** 2 + 2.0 * p1
    if p2 <= 1e-30 * (q * q + 1e-300):
        return q, q
    p = math.sqrt(p2 / 6.0)
    b00, b11, b22 = (d00 - q) / p, (d11 - q) / p, (d22 - q) / p
    b01, b02, b12 = d01 / p, d02 / p, d12 / p
    r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
    r = min(1.0, max(-1.0, r))
    phi = math.acos(r) / 3.0
    return q + 2.0 * p * math.cos(phi), q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)


@nb.njit(inline="always", cache=True)
def principal_rate_bounds(d00, d11, d22, d01, d02, d12):
    """Upper bounds of max(λ1, 0) and λ1 − λ3 of a symmetric 3×3 tensor as
    :func:`extreme_eigenvalues` computes them: λ1 = q + 2p cos φ ≤ q + 2p and
    λ3 ≥ q − 2p, and rounding is monotone, so the bounds hold for the computed values."""
    q = (d00 + d11 + d22) / 3.0
    p1 = d01 * d01 + d02 * d02 + d12 * d12
    p2 = (d00 - q) ** 2 + (d11 - q) ** 2 + (d22 - q) ** 2 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    return max(q + 2.0 * p, 0.0), (q + 2.0 * p) - (q - 2.0 * p)


@nb.njit(inline="always", cache=True)
def face_projection(d00, d11, d22, d01, d02, d12, nx, ny, nz):
    """The opening and shear rates of a rate of deformation D on the face of normal n:
    max(n·D·n, 0) and the engineering shear rate 2 |Dn − (n·D·n) n|."""
    tx = d00 * nx + d01 * ny + d02 * nz
    ty = d01 * nx + d11 * ny + d12 * nz
    tz = d02 * nx + d12 * ny + d22 * nz
    dnn = tx * nx + ty * ny + tz * nz
    tx -= dnn * nx
    ty -= dnn * ny
    tz -= dnn * nz
    return max(dnn, 0.0), 2.0 * math.sqrt(tx * tx + ty * ty + tz * tz)


@nb.njit(**JIT)
def interface_strain_rates(x, v, grad, normal, face_tets, geom, st, measure, running_max, grad_v, face_live):
    """Tensile and shear strain rates ε̇, γ̇ (1/s) of eq. (5) at every interface, by ``measure``:

    * ``RATE_SPRING``: the spring's own opening and sliding rates over L,
      max(Δv·n, 0)/L and |Δv − (Δv·n) n|/L (per spring);
    * ``RATE_FACE``: the two blocks' mean rate of deformation D̄ projected on the face:
      max(n·D̄·n, 0) and the engineering shear rate 2 |D̄n − (n·D̄·n) n|;
    * ``RATE_PRINCIPAL``: the largest principal rate of D̄, max(λ1, 0), and the largest
      engineering shear rate λ1 − λ3;
    * ``RATE_CENTROID``: the relative velocity Δv of the two block centroids over their
      distance d (d = c_B − c_A): stretching max(d·Δv, 0)/|d|², and the sliding rate
      |(I − nn)(Δv − W̄ d)|/|d| with the blocks' mean spin W̄ taken out.

    Velocity gradients are taken in the current configuration (:func:`velocity_gradient`),
    so every measure is zero in a rigid motion.

    Only springs still undamaged (no softening started) are updated: ``running_max``
    keeps the largest rate seen so far, otherwise the current rate is stored.  With
    ``running_max`` the principal measure skips a face whose rates cannot exceed its
    undamaged springs' remembered ones (:func:`principal_rate_bounds`): the same result
    without the eigenvalues' trigonometry.  A face
    none of whose springs can use a rate any more is skipped; ``face_live`` records which
    faces are live, so that the next step's :func:`block_velocity_gradients` (``grad_v``,
    the blocks' L of this step) skips the blocks that only border dead faces.
    """
    n = grad.shape[1]
    nf = face_tets.shape[0]
    # the state arrays by name, outside the loop (see spring_law)
    rate_t, rate_c, softening_t, softening_c = st.rate_t, st.rate_c, st.softening_t, st.softening_c
    for f in prange(nf):
        live = 0
        for i in range(3):
            if softening_t[3 * f + i] == 0 or softening_c[3 * f + i] == 0:
                live = 1
        face_live[f] = live
        if live == 0:
            continue
        nx = normal[0, f]
        ny = normal[1, f]
        nz = normal[2, f]
        ea = face_tets[f, 0]
        eb = face_tets[f, 1]
        et = 0.0
        gt = 0.0
        if measure == RATE_FACE or measure == RATE_PRINCIPAL:
            d00, d11, d22, d01, d02, d12, w01, w02, w12 = mean_block_gradient(grad_v, ea, eb)
            if measure == RATE_FACE:
                et, gt = face_projection(d00, d11, d22, d01, d02, d12, nx, ny, nz)
            else:
                if running_max:  # skip the eigenvalues where no remembered rate can rise
                    floor_t = math.inf
                    floor_c = math.inf
                    for i in range(3):
                        if softening_t[3 * f + i] == 0:
                            floor_t = min(floor_t, rate_t[3 * f + i])
                        if softening_c[3 * f + i] == 0:
                            floor_c = min(floor_c, rate_c[3 * f + i])
                    bound_t, bound_c = principal_rate_bounds(d00, d11, d22, d01, d02, d12)
                    if bound_t <= floor_t and bound_c <= floor_c:
                        continue
                l1, l3 = extreme_eigenvalues(d00, d11, d22, d01, d02, d12)
                et = max(l1, 0.0)
                gt = l1 - l3
        elif measure == RATE_CENTROID:
            cx = 0.0
            cy = 0.0
            cz = 0.0
            wx = 0.0
            wy = 0.0
            wz = 0.0
            for k in range(4):
                cx += 0.25 * (x[0, k * n + eb] - x[0, k * n + ea])
                cy += 0.25 * (x[1, k * n + eb] - x[1, k * n + ea])
                cz += 0.25 * (x[2, k * n + eb] - x[2, k * n + ea])
                wx += 0.25 * (v[0, k * n + eb] - v[0, k * n + ea])
                wy += 0.25 * (v[1, k * n + eb] - v[1, k * n + ea])
                wz += 0.25 * (v[2, k * n + eb] - v[2, k * n + ea])
            d2 = cx * cx + cy * cy + cz * cz
            et = max(cx * wx + cy * wy + cz * wz, 0.0) / d2  # stretching of the centroid line
            # transverse part of Δv without the blocks' mean spin (objective): (I - nn)(Δv - W̄ d)
            d00, d11, d22, d01, d02, d12, w01, w02, w12 = mean_block_gradient(grad_v, ea, eb)
            rx = wx - (w01 * cy + w02 * cz)
            ry = wy - (-w01 * cx + w12 * cz)
            rz = wz - (-w02 * cx - w12 * cy)
            rn = rx * nx + ry * ny + rz * nz
            rx -= rn * nx
            ry -= rn * ny
            rz -= rn * nz
            gt = math.sqrt((rx * rx + ry * ry + rz * rz) / d2)
        for i in range(3):
            s = 3 * f + i
            if measure == RATE_SPRING:
                a = geom.node_a[s]
                b = geom.node_b[s]
                dvx = v[0, b] - v[0, a]
                dvy = v[1, b] - v[1, a]
                dvz = v[2, b] - v[2, a]
                dvn = dvx * nx + dvy * ny + dvz * nz
                dvx -= dvn * nx
                dvy -= dvn * ny
                dvz -= dvn * nz
                et = max(dvn, 0.0) / geom.length[s]
                gt = math.sqrt(dvx * dvx + dvy * dvy + dvz * dvz) / geom.length[s]
            if softening_t[s] == 0:
                rate_t[s] = max(rate_t[s], et) if running_max else et
            if softening_c[s] == 0:
                rate_c[s] = max(rate_c[s], gt) if running_max else gt


@nb.njit(inline="always", cache=True)
def touching(x, geom, normal, s, nx, ny, nz):
    """The node pair of broken spring ``s`` is in contact: close (:func:`pair_apart`) and
    the two crack faces still facing each other (:func:`faces_aligned`)."""
    f = s // 3
    b = geom.node_b
    return not pair_apart(x, geom.node_a[s], b[s], normal, f, geom.area[s], geom.length[s]) and faces_aligned(
        x, b[3 * f], b[3 * f + 1], b[3 * f + 2], nx, ny, nz
    )


@nb.njit(**JIT)
def spring_law(x, v, dt, normal, geom, st, law, active, skip_until, travel):
    """Full interface law, eqs. (2)-(5), of the springs listed in ``active``.

    (A compact index list, not a mask: the active springs cluster near the contact, and
    a list keeps the threads' shares of work equal.)

    Per spring: the elastic trial of eq. (2); while intact, the tension cut-off with
    linear softening of eq. (3), then Mohr-Coulomb shear with linear softening of the
    cohesion, eq. (4), each from a peak set by eq. (5) when softening starts and frozen
    afterwards; once σt or c reaches zero the spring is broken (F_dt = F_dc = 1) and
    becomes a contact of its node pair: compression while the pair overlaps along the
    normal, Coulomb friction |Fs| <= Fn tan φ, no tension.  The work dissipated in a
    step where a spring yields is :func:`dissipated_work`: on an intact spring it is
    fracture energy W_PC (eqs. 10-11: the softening of σt and c, the Coulomb part of its
    slip and the stored energy a breaking spring can no longer hold); on a broken one it
    is friction W_R (eqs. 12-14, which count friction on broken springs only).  The
    peak strength of eq. (5) takes the rate of ``st.rate_t`` / ``st.rate_c`` (the
    configured measure, :func:`interface_strain_rates`) or, with ``law.rate_from_state``
    off, the spring's own opening and slip rates over L in this step.

    A broken pair found idle is certain to stay idle until the nodes have moved by
    :func:`idle_margin` (farther apart than R = √(L² + A_c), or an open gap): its
    ``skip_until`` is set to ``travel`` (the bound on any node's displacement since the
    start of the run, from :func:`node_update`) plus that, and :func:`elastic_springs`
    leaves it out of ``active`` until then.  Exact: a skipped spring is one that would
    have done nothing.  ``travel`` = inf switches the skipping off.
    """
    tan_phi = law.tan_phi
    # the state arrays by name, outside the loop: numba's parallel loops do not write
    # through arrays reached inside a tuple
    fn, fs, u_pn, u_ps = st.fn, st.fs, st.u_pn, st.u_ps
    softening_t, softening_c, peak_t, peak_c, broken = st.softening_t, st.softening_c, st.peak_t, st.peak_c, st.broken
    strength_t, strength_c, w_fracture, w_friction, force = (
        st.strength_t,
        st.strength_c,
        st.w_fracture,
        st.w_friction,
        st.force,
    )
    rate_t, rate_c, onset_t, onset_c = st.rate_t, st.rate_c, st.onset_t, st.onset_c
    for j in prange(active.shape[0]):
        s = active[j]
        f = s // 3
        # a broken pair that is apart and carries no force stays so: nothing to do
        idle = (
            broken[s] != 0
            and fn[s] == 0.0
            and fs[0, s] == 0.0
            and fs[1, s] == 0.0
            and fs[2, s] == 0.0
            and pair_apart(x, geom.node_a[s], geom.node_b[s], normal, f, geom.area[s], geom.length[s])
        )
        if idle:
            if travel < math.inf:
                skip_until[s] = travel + idle_margin(x, geom, normal, s)
        else:
            kn = geom.k_normal[s]
            ks = law.shear_ratio * kn
            area = geom.area[s]
            fn_old = fn[s]
            s_old2 = fs[0, s] * fs[0, s] + fs[1, s] * fs[1, s] + fs[2, s] * fs[2, s]
            nx, ny, nz, dux, duy, duz, dun, sx, sy, sz = trial_increment(
                v, dt, normal, geom.node_a, geom.node_b, fs, s, ks
            )
            s2 = sx * sx + sy * sy + sz * sz
            was_broken = broken[s] != 0
            yielded = False
            s_trial = 0.0
            s_new = 0.0
            if was_broken:
                # contact of a broken interface
                n_force = max(0.0, fn_old - kn * dun) if touching(x, geom, normal, s, nx, ny, nz) else 0.0
                limit = tan_phi * n_force
                if s2 > limit * limit:
                    yielded = True
                    s_trial = math.sqrt(s2)
                    s_new = limit
            else:
                n_force = fn_old - kn * dun
                soft_t = softening_t[s] != 0
                soft_c = softening_c[s] != 0
                st0 = law.tensile_strength * geom.strength_factor[s]  # the face's static σt0, c0
                c0 = law.cohesion * geom.strength_factor[s]
                # the rate factor of eq. (5) is >= 1: below the static strengths nothing yields
                if law.fracture and (
                    soft_t or soft_c or -n_force > st0 * area or s2 > (max(0.0, n_force * tan_phi + c0 * area)) ** 2
                ):
                    s_trial = math.sqrt(s2)
                    s_new = s_trial
                    inv_rate = 1.0 / (dt * geom.length[s]) if dt > 0.0 else 0.0  # relative rate -> strain rate
                    # ---- tension cut-off with linear softening, eq. (3); peak by eq. (5)
                    if soft_t:
                        st_peak = peak_t[s]
                    elif law.tuler_butcher:  # the stress once ∫ max(0, σ/σt0 − 1)^λ dt reaches K
                        sigma = -n_force / area
                        if sigma > st0:
                            onset_t[s] += dt * (sigma / st0 - 1.0) ** law.tb_exponent
                        # reached: the peak just below the stress (it softens now); else above it
                        reached = sigma > st0 and onset_t[s] >= law.tb_integral_t
                        st_peak = sigma * (1.0 - 1e-12) if reached else max(sigma, 0.0) + st0
                    elif -n_force <= st0 * area or law.e_t == 0.0:
                        st_peak = st0
                    else:
                        rate = rate_t[s] if law.rate_from_state else max(dun, 0.0) * inv_rate
                        st_peak = rate_peak(st0, rate, law.e_t)
                    gft = fracture_energy(law.gf_t, st_peak, st0, law.rate_scaled_gf)
                    h_t, sigma_t = linear_softening(st_peak, gft, u_pn[s])
                    t_trial = -n_force
                    if t_trial > sigma_t * area:
                        yielded = True
                        if not soft_t:
                            peak_t[s] = st_peak
                            softening_t[s] = 1
                        dup, sigma_new = softening_return(
                            t_trial - sigma_t * area, sigma_t, h_t, kn / area, area * (kn / area - h_t)
                        )
                        if sigma_new <= 0.0:
                            sigma_new = 0.0
                            dup = sigma_t / h_t if h_t < math.inf else 0.0
                            broken[s] = 1
                        n_force = -sigma_new * area
                        u_pn[s] += dup
                    # ---- Mohr-Coulomb shear with linear softening of c, eq. (4)
                    if soft_c:
                        c_peak = peak_c[s]
                    elif law.tuler_butcher:  # likewise with the excess over the static limit, in c0 A
                        static = max(0.0, n_force * tan_phi + c0 * area)
                        if s_trial > static and c0 > 0.0:
                            onset_c[s] += dt * ((s_trial - static) / (c0 * area)) ** law.tb_exponent
                        yielding = (s_trial - n_force * tan_phi) / area  # the cohesion at which it yields now
                        if s_trial > static and onset_c[s] >= law.tb_integral_c:
                            c_peak = yielding * (1.0 - 1e-12)
                        else:
                            c_peak = max(yielding, 0.0) + c0
                    elif s_trial <= n_force * tan_phi + c0 * area or law.e_s == 0.0:
                        c_peak = c0
                    else:
                        if law.rate_from_state:
                            rate = rate_c[s]
                        else:  # the spring's own slip rate over L
                            dsx = dux - dun * nx
                            dsy = duy - dun * ny
                            dsz = duz - dun * nz
                            rate = math.sqrt(dsx * dsx + dsy * dsy + dsz * dsz) * inv_rate
                        c_peak = rate_peak(c0, rate, law.e_s)
                    gfs = fracture_energy(law.gf_s, c_peak, c0, law.rate_scaled_gf)
                    h_s, c = linear_softening(c_peak, gfs, u_ps[s])
                    limit = max(0.0, n_force * tan_phi + c * area)
                    if broken[s] == 0 and s_trial > limit:
                        yielded = True
                        if not soft_c:
                            peak_c[s] = c_peak
                            softening_c[s] = 1
                        dus, c_new = softening_return(s_trial - limit, c, h_s, ks / area, ks - area * h_s)
                        if c_new <= 0.0:
                            c_new = 0.0
                            dus = (s_trial - limit) / ks + (c / h_s if h_s < math.inf else 0.0)
                            broken[s] = 1
                        s_new = max(0.0, n_force * tan_phi + c_new * area)
                        u_ps[s] += dus
                    # strengths for the elastic pass's check: the softened ones once damaged;
                    # while undamaged σt0, c0, raised, with a running-max rate from the state
                    # (it only grows while undamaged), to the largest peak of eq. (5) seen
                    # (1e-12 below it, far above pow's round-off): σ0 (1 + ε̇)^e of every later
                    # step is at least that, and where the law takes the static σ0 instead
                    # nothing yields, so a spring below the bound would not yield in the law
                    if softening_t[s] != 0:
                        strength_t[s] = linear_softening(st_peak, gft, u_pn[s])[1]
                    elif law.monotone_rate:
                        strength_t[s] = max(strength_t[s], st_peak * (1.0 - 1e-12))
                    if softening_c[s] != 0:
                        strength_c[s] = linear_softening(c_peak, gfs, u_ps[s])[1]
                    elif law.monotone_rate:
                        strength_c[s] = max(strength_c[s], c_peak * (1.0 - 1e-12))
                    if broken[s] != 0:
                        # just broken: both strengths are zero (F_dt = F_dc = 1) and the
                        # interface becomes a contact of the node pair; a mode whose
                        # Tuler-Butcher onset was never reached keeps its static strength
                        if softening_t[s] == 0:
                            peak_t[s] = st0 if law.tuler_butcher else st_peak
                            softening_t[s] = 1
                        if softening_c[s] == 0:
                            peak_c[s] = c0 if law.tuler_butcher else c_peak
                            softening_c[s] = 1
                        n_force = max(0.0, n_force) if touching(x, geom, normal, s, nx, ny, nz) else 0.0
                        s_new = min(s_new, tan_phi * n_force)
            if yielded:
                scale = s_new / s_trial if s_trial > 0.0 else 0.0
                sx *= scale
                sy *= scale
                sz *= scale
            gx = n_force * nx + sx
            gy = n_force * ny + sy
            gz = n_force * nz + sz
            if yielded:
                w = dissipated_work(fn_old, s_old2, n_force, s_new, kn, ks, force[:, s], gx, gy, gz, dux, duy, duz)
                if was_broken:  # friction of a broken interface, eqs. (12)-(14)
                    w_friction[s] += w
                else:  # softening work of an intact spring, its Coulomb part included: eqs. (10)-(11)
                    w_fracture[s] += w
            fn[s] = n_force
            fs[0, s] = sx
            fs[1, s] = sy
            fs[2, s] = sz
            force[0, s] = gx
            force[1, s] = gy
            force[2, s] = gz


@nb.njit(**JIT)
def block_mean_velocity(v, v_mean):
    """Mean velocity (3, n_tets) of the four nodes of every block (gather, no race)."""
    n = v_mean.shape[1]
    for e in prange(n):
        for i in range(3):
            v_mean[i, e] = 0.25 * (v[i, e] + v[i, n + e] + v[i, 2 * n + e] + v[i, 3 * n + e])


@nb.njit(inline="always", cache=True)
def unbalanced_force(
    p, x, v, dt, f_block, force, node_spring, node_sign, k_wall, wall_friction, wall_fn, wall_ft, w_wall_friction
):
    """The unbalanced force on node ``p``: its block's force, the gathered spring forces
    (+ on side B, − on side A; slot n_springs is 0) and the rigid plane z = 0.

    Plane: penalty normal force k_wall·(−z) for z < 0 and an incremental tangential
    spring of the same stiffness capped by Coulomb friction; updates the node's plane
    state (``wall_fn``, ``wall_ft``) and its friction work."""
    fx = f_block[0, p]
    fy = f_block[1, p]
    fz = f_block[2, p]
    for j in range(3):
        s = node_spring[j, p]
        sg = node_sign[j, p]
        fx += sg * force[0, s]
        fy += sg * force[1, s]
        fz += sg * force[2, s]
    vx = v[0, p]
    vy = v[1, p]
    kw = k_wall[p]
    z = x[2, p]
    fnw = -kw * z if z < 0.0 else 0.0
    tx = wall_ft[0, p]
    ty = wall_ft[1, p]
    if fnw > 0.0 or tx != 0.0 or ty != 0.0:  # in contact, or releasing a tangential force
        t0x = tx
        t0y = ty
        if fnw > 0.0:  # incremental tangential spring while in contact
            tx -= kw * vx * dt
            ty -= kw * vy * dt
        t_trial = math.sqrt(tx * tx + ty * ty)
        limit = wall_friction * fnw
        if t_trial > limit:  # Coulomb slip: E_old - E_new - (T_old + T_new).du / 2
            scale = limit / t_trial
            tx *= scale
            ty *= scale
            w_wall_friction[p] += 0.5 * (t0x * t0x + t0y * t0y - tx * tx - ty * ty) / kw - 0.5 * dt * (
                (t0x + tx) * vx + (t0y + ty) * vy
            ) * (1.0 if fnw > 0.0 else 0.0)
        wall_ft[0, p] = tx
        wall_ft[1, p] = ty
    if fnw != 0.0 or wall_fn[p] != 0.0:  # written where it changes: most nodes never touch the plane
        wall_fn[p] = fnw
    return fx + tx, fy + ty, fz + fnw


@nb.njit(**JIT)
def node_update(
    x,
    v,
    dt,
    f_block,
    force,
    node_spring,
    node_sign,
    mass,
    k_wall,
    wall_friction,
    wall_fn,
    wall_ft,
    w_wall_friction,
    damping,
    w_damping,
    v_mid,
    record,
    v_ref,
    ref_of_node,
):
    """Sum the forces on each node (:func:`unbalanced_force`), add local damping per DOF, step.

    Local damping (Cundall): F_d = −c_d |F| sign(v − v_ref) per DOF, with ``v_ref``
    (3, n_tets) the reference velocity of each node's block: zero for the classical form
    (``numerics.damping: local``), the block's mean velocity for ``local_relative`` (see
    :func:`block_mean_velocity`; its forces do not sum to zero over a block, which
    :func:`deformation_damped_update` mends); ``ref_of_node`` (n_nodes,) is each node's
    column of it.  Semi-implicit Euler: v += a dt, x += v dt.  With ``record`` the
    mid-step velocity (v_old + v_new)/2 is stored in ``v_mid``.
    """
    nn = mass.shape[0]
    for p in prange(nn):
        vx = v[0, p]
        vy = v[1, p]
        vz = v[2, p]
        fx, fy, fz = unbalanced_force(
            p,
            x,
            v,
            dt,
            f_block,
            force,
            node_spring,
            node_sign,
            k_wall,
            wall_friction,
            wall_fn,
            wall_ft,
            w_wall_friction,
        )
        # local damping on the unbalanced force, against the velocity relative to v_ref
        e = ref_of_node[p]
        rx = vx - v_ref[0, e]
        ry = vy - v_ref[1, e]
        rz = vz - v_ref[2, e]
        dx = -damping * abs(fx) * (1.0 if rx > 0.0 else (-1.0 if rx < 0.0 else 0.0))
        dy = -damping * abs(fy) * (1.0 if ry > 0.0 else (-1.0 if ry < 0.0 else 0.0))
        dz = -damping * abs(fz) * (1.0 if rz > 0.0 else (-1.0 if rz < 0.0 else 0.0))
        inv_m = dt / mass[p]
        vnx = vx + (fx + dx) * inv_m
        vny = vy + (fy + dy) * inv_m
        vnz = vz + (fz + dz) * inv_m
        # damping work over the step, at the mid-step velocity
        w_damping[p] -= 0.5 * dt * (dx * (vx + vnx) + dy * (vy + vny) + dz * (vz + vnz))
        v[0, p] = vnx
        v[1, p] = vny
        v[2, p] = vnz
        x[0, p] += vnx * dt
        x[1, p] += vny * dt
        x[2, p] += vnz * dt
        if record:
            v_mid[0, p] = 0.5 * (vx + vnx)
            v_mid[1, p] = 0.5 * (vy + vny)
            v_mid[2, p] = 0.5 * (vz + vnz)


@nb.njit(**JIT)
def unbalanced_forces(
    x, v, dt, f_block, force, node_spring, node_sign, k_wall, wall_friction, wall_fn, wall_ft, w_wall_friction
):
    """The unbalanced force of every node (:func:`unbalanced_force`), written over ``f_block``."""
    for p in prange(k_wall.shape[0]):
        fx, fy, fz = unbalanced_force(
            p,
            x,
            v,
            dt,
            f_block,
            force,
            node_spring,
            node_sign,
            k_wall,
            wall_friction,
            wall_fn,
            wall_ft,
            w_wall_friction,
        )
        f_block[0, p] = fx
        f_block[1, p] = fy
        f_block[2, p] = fz


@nb.njit(inline="always", cache=True)
def solve_inertia(i00, i11, i22, i01, i02, i12, hx, hy, hz):
    """ω with I ω = h for a symmetric positive definite 3×3 I (Cramer's rule)."""
    c00 = i11 * i22 - i12 * i12
    c01 = i02 * i12 - i01 * i22
    c02 = i01 * i12 - i02 * i11
    c11 = i00 * i22 - i02 * i02
    c12 = i01 * i02 - i00 * i12
    c22 = i00 * i11 - i01 * i01
    inv_det = 1.0 / (i00 * c00 + i01 * c01 + i02 * c02)
    return (
        (c00 * hx + c01 * hy + c02 * hz) * inv_det,
        (c01 * hx + c11 * hy + c12 * hz) * inv_det,
        (c02 * hx + c12 * hy + c22 * hz) * inv_det,
    )


@nb.njit(inline="always", cache=True)
def mid_step_velocity(i, p, v, f, mass, dt):
    """Component ``i`` of node ``p``'s undamped mid-step velocity v + F dt/(2m)."""
    return v[i, p] + 0.5 * dt * f[i, p] / mass[p]


@nb.njit(cache=True)  # not inlined into the prange loop: its tuples confuse the parfor pass
def corner_damping(p, x, v, f, mass, dt, damping, rigid):
    """d = −c_d |F| w/|w| of node ``p`` and its power term c_d |F||w|, with w its mid-step
    velocity less the block's rigid motion ``rigid`` = (centre, u, ω) (see
    :func:`deformation_damping`)."""
    cx, cy, cz, ux, uy, uz, ox, oy, oz = rigid
    rx = x[0, p] - cx
    ry = x[1, p] - cy
    rz = x[2, p] - cz
    wx = mid_step_velocity(0, p, v, f, mass, dt) - ux - (oy * rz - oz * ry)
    wy = mid_step_velocity(1, p, v, f, mass, dt) - uy - (oz * rx - ox * rz)
    wz = mid_step_velocity(2, p, v, f, mass, dt) - uz - (ox * ry - oy * rx)
    speed = math.sqrt(wx * wx + wy * wy + wz * wz)
    fmag = math.sqrt(f[0, p] * f[0, p] + f[1, p] * f[1, p] + f[2, p] * f[2, p])
    scale = -damping * fmag / speed if speed > 0.0 else 0.0
    return scale * wx, scale * wy, scale * wz, damping * fmag * speed


@nb.njit(cache=True)  # not inlined into the prange loop: its tuples confuse the parfor pass
def deformation_damping(e, n, x, v, f, mass, dt, damping):
    """Local damping of block ``e``'s deformation (``numerics.damping: deformation``).

    With vs = v + F dt/(2m) the undamped mid-step velocity of the block's corners, r their
    positions about its centre of mass and w = vs − (u + ω × r) the velocity left after
    the block's rigid motion (u, ω of the mass-weighted projection: Σ m w = 0,
    Σ m r × w = 0), each corner's damping force is d = −c_d |F| w/|w|, and the block's
    rigid part of d is removed: d' = d − m (a + β × r) with a = Σ d/Σ m, I β = Σ r × d,
    so that Σ d' = 0 and Σ r × d' = 0.  The damping then conserves the block's linear
    and angular momentum, does no work on its rigid motion, and does not depend on the
    axes.  Its power on vs is Σ d'·vs = Σ d·w = −c_d Σ |F||w| =: −A ≤ 0.

    Returns (d'₀, d'₁, d'₂, d'₃, A, B): the four corners' forces (each a 3-tuple) and
    the terms of the step's damping work, B = Σ |d'|²/m (:func:`deformation_damped_update`).
    """
    m_tot = 0.0
    cx = 0.0
    cy = 0.0
    cz = 0.0
    px = 0.0
    py = 0.0
    pz = 0.0
    for k in range(4):
        p = k * n + e
        m = mass[p]
        m_tot += m
        cx += m * x[0, p]
        cy += m * x[1, p]
        cz += m * x[2, p]
        px += m * mid_step_velocity(0, p, v, f, mass, dt)
        py += m * mid_step_velocity(1, p, v, f, mass, dt)
        pz += m * mid_step_velocity(2, p, v, f, mass, dt)
    cx /= m_tot
    cy /= m_tot
    cz /= m_tot
    # inertia tensor I = Σ m (|r|² 1 − r r) and angular momentum h = Σ m r × vs about the centre
    i00 = 0.0
    i11 = 0.0
    i22 = 0.0
    i01 = 0.0
    i02 = 0.0
    i12 = 0.0
    hx = 0.0
    hy = 0.0
    hz = 0.0
    for k in range(4):
        p = k * n + e
        m = mass[p]
        rx = x[0, p] - cx
        ry = x[1, p] - cy
        rz = x[2, p] - cz
        i00 += m * (ry * ry + rz * rz)
        i11 += m * (rx * rx + rz * rz)
        i22 += m * (rx * rx + ry * ry)
        i01 -= m * rx * ry
        i02 -= m * rx * rz
        i12 -= m * ry * rz
        vx = mid_step_velocity(0, p, v, f, mass, dt)
        vy = mid_step_velocity(1, p, v, f, mass, dt)
        vz = mid_step_velocity(2, p, v, f, mass, dt)
        hx += m * (ry * vz - rz * vy)
        hy += m * (rz * vx - rx * vz)
        hz += m * (rx * vy - ry * vx)
    ox, oy, oz = solve_inertia(i00, i11, i22, i01, i02, i12, hx, hy, hz)
    rigid = (cx, cy, cz, px / m_tot, py / m_tot, pz / m_tot, ox, oy, oz)
    # each corner's d (once), their resultant and moment, and the power A
    d0 = corner_damping(e, x, v, f, mass, dt, damping, rigid)
    d1 = corner_damping(n + e, x, v, f, mass, dt, damping, rigid)
    d2 = corner_damping(2 * n + e, x, v, f, mass, dt, damping, rigid)
    d3 = corner_damping(3 * n + e, x, v, f, mass, dt, damping, rigid)
    power = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for k in range(4):
        p = k * n + e
        dx, dy, dz, pk = d0 if k == 0 else (d1 if k == 1 else (d2 if k == 2 else d3))
        rx = x[0, p] - cx
        ry = x[1, p] - cy
        rz = x[2, p] - cz
        power += pk
        ax += dx
        ay += dy
        az += dz
        gx += ry * dz - rz * dy
        gy += rz * dx - rx * dz
        gz += rx * dy - ry * dx
    a = (ax / m_tot, ay / m_tot, az / m_tot)
    beta = solve_inertia(i00, i11, i22, i01, i02, i12, gx, gy, gz)
    q0 = rigid_part_removed(e, x, mass, d0, cx, cy, cz, a, beta)
    q1 = rigid_part_removed(n + e, x, mass, d1, cx, cy, cz, a, beta)
    q2 = rigid_part_removed(2 * n + e, x, mass, d2, cx, cy, cz, a, beta)
    q3 = rigid_part_removed(3 * n + e, x, mass, d3, cx, cy, cz, a, beta)
    b2 = 0.0
    for k in range(4):
        dx, dy, dz = q0 if k == 0 else (q1 if k == 1 else (q2 if k == 2 else q3))
        b2 += (dx * dx + dy * dy + dz * dz) / mass[k * n + e]
    return q0, q1, q2, q3, power, b2


@nb.njit(inline="always", cache=True)
def rigid_part_removed(p, x, mass, d, cx, cy, cz, a, beta):
    """d' = d − m (a + β × r) of node ``p``, r about the block's centre (cx, cy, cz)
    (:func:`deformation_damping`)."""
    m = mass[p]
    rx = x[0, p] - cx
    ry = x[1, p] - cy
    rz = x[2, p] - cz
    bx, by, bz = beta
    return (
        d[0] - m * (a[0] + (by * rz - bz * ry)),
        d[1] - m * (a[1] + (bz * rx - bx * rz)),
        d[2] - m * (a[2] + (bx * ry - by * rx)),
    )


@nb.njit(**JIT)
def deformation_damped_update(x, v, dt, f, mass, damping, w_damping, v_mid, record, block_speed2):
    """Step every block's four nodes under their unbalanced forces ``f`` (3, n_nodes) and
    the deformation damping λ d' of :func:`deformation_damping` (``numerics.damping:
    deformation``): v += (F + λ d') dt/m, x += v dt.

    The damping work of the step at the mid-step velocity vs + λ d' dt/(2m) is
    ΔW = λ dt (A − λ dt B/2).  λ = min(1, A/(dt B)) keeps it ≥ 0: where the full damping
    force would reverse the deformation motion it opposes within the step, it is scaled
    down to the force that stops it (the discrete sign(0) = 0).  ΔW is booked on corner 0
    of the block (``w_damping`` is summed over nodes).  One block per iteration, each
    writing only its own four nodes: no race.  ``block_speed2`` gets the largest |v|² of
    each block's new velocities (the maximum over them is :func:`chunk_max_speed2`'s,
    taken from the velocities in registers instead of in a pass of its own).
    """
    n = mass.shape[0] // 4
    for e in prange(n):
        # d' of every corner before any velocity changes (it reads the four corners' v)
        d0, d1, d2, d3, power, b2 = deformation_damping(e, n, x, v, f, mass, dt, damping)
        lam = 1.0
        if dt * b2 > power:
            lam = power / (dt * b2)
        w_damping[e] += lam * dt * (power - 0.5 * lam * dt * b2)
        speed2 = 0.0
        for k in range(4):
            p = k * n + e
            d = d0 if k == 0 else (d1 if k == 1 else (d2 if k == 2 else d3))
            inv_m = dt / mass[p]
            node_speed2 = 0.0
            for i in range(3):
                vn = v[i, p] + (f[i, p] + lam * d[i]) * inv_m
                if record:
                    v_mid[i, p] = 0.5 * (v[i, p] + vn)
                v[i, p] = vn
                x[i, p] += vn * dt
                node_speed2 += vn * vn
            speed2 = max(speed2, node_speed2)
        block_speed2[e] = speed2


@nb.njit(**JIT)
def chunk_max_speed2(v, chunk_speed2):
    """The largest |v|² of each of a fixed set of node chunks (the same partition for
    any thread count, so the maximum is too): the bound on a step's displacements
    that :func:`spring_law`'s skipping needs."""
    nn = v.shape[1]
    nc = chunk_speed2.shape[0]
    size = (nn + nc - 1) // nc
    for c in prange(nc):
        speed2 = 0.0
        for p in range(c * size, min(nn, (c + 1) * size)):
            speed2 = max(speed2, v[0, p] * v[0, p] + v[1, p] * v[1, p] + v[2, p] * v[2, p])
        chunk_speed2[c] = speed2
