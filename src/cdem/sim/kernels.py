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

import numba as nb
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
    return volume * (mu * (e00 * e00 + e11 * e11 + e22 * e22 + 2.0 * (e01 * e01 + e02 * e02 + e12 * e12)) + 0.5 * lam * tr * tr)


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
            f, grad, e, n,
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
    """Non-objective variant of :func:`block_forces` for the model study (issue 4).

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
            f, grad, e, n,
            v * (lam * tr + 2.0 * mu * e00), s01, s02,
            s01, v * (lam * tr + 2.0 * mu * e11), s12,
            s02, s12, v * (lam * tr + 2.0 * mu * e22),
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


@nb.njit(**JIT)
def elastic_springs(
    v, dt, normal, spring_a, spring_b, spring_area, k_normal, shear_ratio, fn, fs, force, broken, strength_t,
    strength_c, active, fracture, tan_phi,
):
    """Elastic trial update, eq. (2), of every spring; flags the ones the full law needs.

    Branch-free so that it vectorises.  A spring is ``active`` (handed to
    :func:`spring_law`) if it is broken, or if its trial forces exceed its current
    strengths ``strength_t`` A_c (tension) or Fn tan φ + ``strength_c`` A_c (shear):
    σt0 and c0 while undamaged (the rate factor of eq. 5 is >= 1, so below them nothing
    can yield), the softened σt and c once damaged.  Inactive springs get their new
    forces here; active ones keep their old state for :func:`spring_law`.
    """
    ns = spring_a.shape[0]
    for s in prange(ns):
        kn = k_normal[s]
        nx, ny, nz, dux, duy, duz, dun, sx, sy, sz = trial_increment(
            v, dt, normal, spring_a, spring_b, fs, s, shear_ratio * kn
        )
        n_force = fn[s] - kn * dun
        area = spring_area[s]
        limit = max(0.0, n_force * tan_phi + strength_c[s] * area)
        over = (-n_force > strength_t[s] * area) | (sx * sx + sy * sy + sz * sz > limit * limit)
        act = (broken[s] != 0) | (fracture & over)
        active[s] = act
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
def faces_aligned(x, b0, b1, b2, nx, ny, nz):
    """Block B's face (nodes b0, b1, b2) within ~25° of parallel to block A's (normal n)."""
    mx, my, mz = face_cross(x, b0, b1, b2)
    return mx * nx + my * ny + mz * nz >= 0.9 * math.sqrt(mx * mx + my * my + mz * mz)


@nb.njit(**JIT)
def spring_law(
    x, v, dt, normal, spring_a, spring_b, spring_area, spring_length, k_normal,
    shear_ratio, fn, fs, u_pn, u_ps, peak_t, peak_c, broken, strength_t, strength_c, active, w_fracture, w_friction,
    force, fracture, tensile_strength, cohesion, tan_phi, gf_t, gf_s, e_t, e_s, rate_gf,
):
    """Full interface law of the springs listed in ``active``; stores their force on side B.

    (A compact index list, not a mask: the active springs cluster near the contact, and
    a list keeps the threads' shares of work equal.)

    ``k_normal`` is kn·A_c (N/m) per spring, ks·A_c = shear_ratio·kn·A_c.  State per
    spring: normal force ``fn`` (compression positive), shear force ``fs`` (3, S),
    plastic opening ``u_pn`` and slip ``u_ps``, peak strengths ``peak_t``, ``peak_c``
    (frozen once softening starts), ``broken`` flag, cumulative fracture and friction
    work.  ``force`` holds the spring's force on node B (node A gets −force) and, on
    entry, that of the previous step.  In a step where a spring yields, the dissipated
    work is E_old − E_new − ½ (F_old + F_new)·Δu, which closes the energy balance of
    the spring exactly; the Coulomb part of slip on intact springs goes to friction,
    the rest (softening of σt and c, and the stored energy a breaking spring can no
    longer hold) is fracture work.
    """
    for j in prange(active.shape[0]):
        s = active[j]
        # a broken pair that is apart and carries no force stays so: nothing to do
        idle = (
            broken[s] != 0
            and fn[s] == 0.0
            and fs[0, s] == 0.0
            and fs[1, s] == 0.0
            and fs[2, s] == 0.0
            and pair_apart(x, spring_a[s], spring_b[s], normal, s // 3, spring_area[s], spring_length[s])
        )
        if not idle:
            f = s // 3
            a = spring_a[s]
            b = spring_b[s]
            kn = k_normal[s]
            ks = shear_ratio * kn
            fn_old = fn[s]
            s_old2 = fs[0, s] * fs[0, s] + fs[1, s] * fs[1, s] + fs[2, s] * fs[2, s]
            nx, ny, nz, dux, duy, duz, dun, sx, sy, sz = trial_increment(v, dt, normal, spring_a, spring_b, fs, s, ks)
            dsx = dux - dun * nx  # slip increment (for the shear rate of eq. 5)
            dsy = duy - dun * ny
            dsz = duz - dun * nz
            s2 = sx * sx + sy * sy + sz * sz
            was_broken = broken[s] != 0
            yielded = False
            slip_friction = 0.0
            s_trial = 0.0
            s_new = 0.0
            if was_broken:
                # contact of a broken interface: compression while the pair overlaps
                # along the normal, Coulomb friction |Fs| <= Fn tan(phi)
                touching = not pair_apart(x, a, b, normal, f, spring_area[s], spring_length[s]) and faces_aligned(
                    x, spring_b[3 * f], spring_b[3 * f + 1], spring_b[3 * f + 2], nx, ny, nz
                )
                n_force = max(0.0, fn_old - kn * dun) if touching else 0.0
                limit = tan_phi * n_force
                if s2 > limit * limit:
                    yielded = True
                    s_trial = math.sqrt(s2)
                    s_new = limit
            else:
                n_force = fn_old - kn * dun
                area = spring_area[s]
                # the rate factor of eq. (5) is >= 1: below the static strengths nothing yields
                if fracture and (
                    u_pn[s] > 0.0
                    or u_ps[s] > 0.0
                    or -n_force > tensile_strength * area
                    or s2 > (max(0.0, n_force * tan_phi + cohesion * area)) ** 2
                ):
                    s_trial = math.sqrt(s2)
                    s_new = s_trial
                    kn_area = kn / area  # Pa/m
                    ks_area = ks / area
                    inv_rate = 1.0 / (dt * spring_length[s]) if dt > 0.0 else 0.0
                    # ---- tension cut-off with linear softening, eq. (3); peak by eq. (5)
                    if u_pn[s] > 0.0:
                        st_peak = peak_t[s]
                    elif -n_force <= tensile_strength * area or e_t == 0.0:
                        st_peak = tensile_strength
                    else:
                        st_peak = tensile_strength * (1.0 + max(dun, 0.0) * inv_rate) ** e_t
                    gft = gf_t * st_peak / tensile_strength if rate_gf and tensile_strength > 0.0 else gf_t
                    h_t = st_peak * st_peak / (2.0 * gft) if gft > 0.0 else math.inf  # Pa/m
                    st = max(0.0, st_peak - h_t * u_pn[s]) if gft > 0.0 else st_peak
                    t_trial = -n_force
                    if t_trial > st * area:
                        yielded = True
                        if u_pn[s] == 0.0:
                            peak_t[s] = st_peak  # frozen from now on
                        st_new = -1.0  # snap-back (h_t >= kn) or brittle: fails at once
                        dup = 0.0
                        if h_t < kn_area:
                            dup = (t_trial - st * area) / (area * (kn_area - h_t))
                            st_new = st - h_t * dup
                        if st_new <= 0.0:
                            st_new = 0.0
                            dup = st / h_t if h_t < math.inf else 0.0
                            broken[s] = 1
                        n_force = -st_new * area
                        u_pn[s] += max(dup, 1e-300)
                    # ---- Mohr-Coulomb shear with linear softening of c, eq. (4)
                    if u_ps[s] > 0.0:
                        c_peak = peak_c[s]
                    elif s_trial <= n_force * tan_phi + cohesion * area or e_s == 0.0:
                        c_peak = cohesion
                    else:
                        c_peak = cohesion * (1.0 + math.sqrt(dsx * dsx + dsy * dsy + dsz * dsz) * inv_rate) ** e_s
                    gfs = gf_s * c_peak / cohesion if rate_gf and cohesion > 0.0 else gf_s
                    h_s = c_peak * c_peak / (2.0 * gfs) if gfs > 0.0 else math.inf
                    c = max(0.0, c_peak - h_s * u_ps[s]) if gfs > 0.0 else c_peak
                    limit = max(0.0, n_force * tan_phi + c * area)
                    if broken[s] == 0 and s_trial > limit:
                        yielded = True
                        if u_ps[s] == 0.0:
                            peak_c[s] = c_peak
                        c_new = -1.0
                        dus = 0.0
                        if h_s < ks_area:
                            dus = (s_trial - limit) / (ks - area * h_s)
                            c_new = c - h_s * dus
                        if c_new <= 0.0:
                            c_new = 0.0
                            dus = (s_trial - limit) / ks + (c / h_s if h_s < math.inf else 0.0)
                            broken[s] = 1
                        s_new = max(0.0, n_force * tan_phi + c_new * area)
                        slip_friction = max(0.0, n_force) * tan_phi * dus
                        u_ps[s] += max(dus, 1e-300)
                    # current strengths for the elastic pass's check (static while undamaged)
                    if u_pn[s] > 0.0:
                        strength_t[s] = max(0.0, st_peak - h_t * u_pn[s]) if gft > 0.0 else st_peak
                    if u_ps[s] > 0.0:
                        strength_c[s] = max(0.0, c_peak - h_s * u_ps[s]) if gfs > 0.0 else c_peak
                    if broken[s] != 0:
                        # just broken: both strengths are zero (F_dt = F_dc = 1) and the
                        # interface becomes a contact of the node pair
                        if u_pn[s] == 0.0:
                            peak_t[s] = st_peak
                        if u_ps[s] == 0.0:
                            peak_c[s] = c_peak
                        u_pn[s] += 1e-300
                        u_ps[s] += 1e-300
                        touching = not pair_apart(x, a, b, normal, f, area, spring_length[s]) and faces_aligned(
                            x, spring_b[3 * f], spring_b[3 * f + 1], spring_b[3 * f + 2], nx, ny, nz
                        )
                        n_force = max(0.0, n_force) if touching else 0.0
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
                # work dissipated in this step: E_old - E_new - (F_old + F_new).du / 2
                e_old = 0.5 * fn_old * fn_old / kn + 0.5 * s_old2 / ks
                e_new = 0.5 * n_force * n_force / kn + 0.5 * s_new * s_new / ks
                work = 0.5 * ((force[0, s] + gx) * dux + (force[1, s] + gy) * duy + (force[2, s] + gz) * duz)
                w = e_old - e_new - work
                if was_broken:
                    w_friction[s] += w
                else:
                    wf = min(max(w, 0.0), slip_friction)
                    w_friction[s] += wf
                    w_fracture[s] += w - wf
            fn[s] = n_force
            fs[0, s] = sx
            fs[1, s] = sy
            fs[2, s] = sz
            force[0, s] = gx
            force[1, s] = gy
            force[2, s] = gz


@nb.njit(**JIT)
def node_update(
    x, v, dt, f_block, force, node_spring, node_sign, mass, k_wall, wall_friction,
    wall_fn, wall_ft, w_wall_friction, damping, w_damping, v_mid, record,
):
    """Sum the forces on each node, add the rigid plane z = 0 and local damping, step.

    Plane: penalty normal force k_wall·(−z) for z < 0 and an incremental tangential
    spring of the same stiffness capped by Coulomb friction.  Local damping (Cundall):
    F_d = −c_d |F| sign(v) per DOF.  Semi-implicit Euler: v += a dt, x += v dt.
    With ``record`` the mid-step velocity (v_old + v_new)/2 is stored in ``v_mid``.
    """
    nn = mass.shape[0]
    for p in prange(nn):
        fx = f_block[0, p]
        fy = f_block[1, p]
        fz = f_block[2, p]
        for j in range(3):  # gather: +force on side B, -force on side A (slot n_springs is 0)
            s = node_spring[j, p]
            sg = node_sign[j, p]
            fx += sg * force[0, s]
            fy += sg * force[1, s]
            fz += sg * force[2, s]
        vx = v[0, p]
        vy = v[1, p]
        vz = v[2, p]
        # rigid plane z = 0, normal +z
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
        wall_fn[p] = fnw
        fx += tx
        fy += ty
        fz += fnw
        # local damping on the unbalanced force
        dx = -damping * abs(fx) * (1.0 if vx > 0.0 else (-1.0 if vx < 0.0 else 0.0))
        dy = -damping * abs(fy) * (1.0 if vy > 0.0 else (-1.0 if vy < 0.0 else 0.0))
        dz = -damping * abs(fz) * (1.0 if vz > 0.0 else (-1.0 if vz < 0.0 else 0.0))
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
