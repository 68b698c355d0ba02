"""The strain-rate measures of eq. (5), the friction booking of eqs. (10)-(14) and the
Galilean-invariant local damping, each against an analytic expectation.

Rate measures: two blocks sharing the face z = 0 (reference normal n0 = +z, centroid
offset d0 = c_B − c_A = 0.5 mm n0) move under a prescribed velocity field: a uniform,
anisotropic rate D in both blocks (v = s D (X − centre), s a scale) plus a rigid
velocity s w of block B (an opening along n, or a slide along x).  The coincident
nodes of a spring move together under D, so the springs see only w.  After a
"D-time" τ = ∫ s dt the geometry is x − centre = A (X − centre) (+ τ w in B) with
A = I + τ D, so the velocity gradient is L = s D A⁻¹, the face normal n ∝ A⁻ᵀ n0 and
d = A d0 + τ w: each measure's rate has a closed form, evaluated here with numpy:

* face: max(n·D̄·n, 0) and 2 |(I − nn) D̄ n|, D̄ = sym L;
* principal: max(λ1, 0) and λ1 − λ3 (numpy eigenvalues of D̄);
* centroid: Δv = s (D d0 + w), max(d·Δv, 0)/|d|² and |(I − nn)(Δv − W̄ d)|/|d|, W̄ = skew L;
* spring: s max(w·n, 0)/L and s |(I − nn) w|/L.

The fields are chosen so that the four measures give four different rates
(uniaxial-like for tension, pure shear plus stretch for shear), and the peak
strength frozen when softening starts must be σ0 (1 + rate)^e.
"""

import math

import numpy as np
import pytest

from cdem.mesh import box_mesh
from cdem.sim.solver import Parameters, Simulation
from cdem.sim.topology import build_blocks

POINTS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, -1], [0.3, 0.3, 1.0]]) * 1e-3
TETS = np.array([[0, 2, 1, 3], [0, 1, 2, 4]])
# the numerics these tests depend on, pinned (the steps are driven explicitly; the
# Simulation only computes its critical step, which must not change with the defaults)
NUMERICS = dict(time_step_method="power", time_step_factor=0.9, local_damping=0.0)
E_T, E_S = 1.0 / 3.0, 0.25  # rate exponents e2 (tensile, the paper's 1/3) and e1 (shear): unequal,
# so that an exponent applied to the wrong strength fails
#: tension: a uniaxial-like D (λ1 = 3e4 1/s along x, 1e4 along the normal)
D_TENSION = np.diag([3.0e4, -1.0e4, 1.0e4])
#: shear: pure shear in the xz plane plus a stretch along x
D_SHEAR = np.array([[2.0e4, 0.0, 1.0e4], [0.0, 0.0, 0.0], [1.0e4, 0.0, 0.0]])
W_OPEN = np.array([0.0, 0.0, 1.0])  # m/s, rigid opening of block B
W_SLIDE = np.array([1.0, 0.0, 0.0])  # m/s, rigid slide of block B
RTOL = 3e-14  # measured: < 2e-14 in every case (round-off: the reference follows the geometry)
MEASURES = ["face", "principal", "centroid", "spring"]


def expected_rates(measure, d_rate, w, blocks, tau=0.0, scale=1.0):
    """(ε̇, γ̇) of ``measure`` in closed form after the D-time ``tau`` at field scale ``scale``."""
    n0 = np.array([0.0, 0.0, 1.0])
    a = np.eye(3) + tau * d_rate
    n = np.linalg.solve(a.T, n0)
    n /= np.linalg.norm(n)
    t = np.eye(3) - np.outer(n, n)
    grad = scale * d_rate @ np.linalg.inv(a)
    sym, skew = 0.5 * (grad + grad.T), 0.5 * (grad - grad.T)
    if measure == "face":
        return max(n @ sym @ n, 0.0), 2.0 * np.linalg.norm(t @ sym @ n)
    if measure == "principal":
        lam = np.linalg.eigvalsh(sym)
        return max(lam[-1], 0.0), lam[-1] - lam[0]
    if measure == "centroid":
        corners = blocks.x0.reshape(3, 4, 2)  # node k n_tets + e is corner k of tet e
        d0 = corners[:, :, 1].mean(axis=1) - corners[:, :, 0].mean(axis=1)
        d = a @ d0 + tau * w
        dv = scale * (d_rate @ d0 + w)
        return max(d @ dv, 0.0) / (d @ d), np.linalg.norm(t @ (dv - skew @ d)) / np.linalg.norm(d)
    length = blocks.spring_length[0]
    assert np.allclose(blocks.spring_length, length)
    return scale * max(w @ n, 0.0) / length, scale * np.linalg.norm(t @ w) / length


def frozen_peak(measure, memory, mode, fall=1.0):
    """Drive the pair until its face starts to soften (``mode`` "tension": opening,
    "shear": slide).  With ``fall`` < 1 the whole field drops to ``fall`` times its
    value once the springs carry 5 σ0 A_c: the rate rises (from 0), then falls.

    Returns the frozen peak / static strength of the three springs, the expected one
    (``max``: the largest rate, at the first step of the high field, where the rates of
    this field are largest since they fall as A grows; ``current``: the rate at the
    step where softening started) and the largest expected rate of all measures."""
    blocks = build_blocks(POINTS, TETS)
    params = Parameters(
        **NUMERICS,
        rate_exponent_tensile=E_T,
        rate_exponent_shear=E_S,
        strain_rate_measure=measure,
        strain_rate_memory=memory,
    )
    sim = Simulation(blocks, params, wall=False)
    d_rate, w = (D_TENSION, W_OPEN) if mode == "tension" else (D_SHEAR, W_SLIDE)
    centre = blocks.x0.mean(axis=1, keepdims=True)
    v0 = d_rate @ (blocks.x0 - centre)
    in_b = np.arange(blocks.n_nodes) % blocks.n_tets == 1
    v0[:, in_b] += w[:, None]
    static = params.tensile_strength if mode == "tension" else params.cohesion
    k = sim.k_normal.max() * (1.0 if mode == "tension" else sim.shear_ratio)
    dt = static * 40.0 / k * blocks.spring_area.max() / 400.0  # at 1 m/s: 400 steps to 40 σ0
    area = blocks.spring_area
    i = 0 if mode == "tension" else 1
    scale, tau = 1.0, 0.0
    for _ in range(100_000):
        tau_step = tau  # the geometry at which this step's rates are taken
        sim.update_springs(scale * v0, dt)
        sim.x += scale * v0 * dt
        tau += scale * dt
        softening = sim.softening_t if mode == "tension" else sim.softening_c
        if softening.any():
            break
        load = -sim.fn if mode == "tension" else np.linalg.norm(sim.fs, axis=0)
        if scale == 1.0 and fall < 1.0 and np.all(load > 5.0 * static * area):
            scale = fall
    assert softening.all(), "the interface never reached its strength (all three springs at once)"
    assert scale == fall, "the field fell before the peak"
    if memory == "max":
        rate = expected_rates(measure, d_rate, w, blocks)[i]
    else:
        rate = expected_rates(measure, d_rate, w, blocks, tau_step, scale)[i]
    peak = sim.peak_t if mode == "tension" else sim.peak_c
    return peak / static, (1.0 + rate) ** (E_T if mode == "tension" else E_S)


def test_the_cases_separate_the_measures():
    """The prescribed fields give four different rates per mode, far apart in strength."""
    blocks = build_blocks(POINTS, TETS)
    for i, (d_rate, w) in enumerate(((D_TENSION, W_OPEN), (D_SHEAR, W_SLIDE))):
        e = (E_T, E_S)[i]
        gains = sorted((1.0 + expected_rates(m, d_rate, w, blocks)[i]) ** e for m in MEASURES)
        assert min(b / a - 1.0 for a, b in zip(gains, gains[1:])) > 0.05, gains
        # the geometry change until the peak (τ >= 0.1 µs) matters at this tolerance: the reference follows it
        moved = [(1.0 + expected_rates(m, d_rate, w, blocks, 1e-7)[i]) ** e for m in MEASURES]
        still = [(1.0 + expected_rates(m, d_rate, w, blocks)[i]) ** e for m in MEASURES[:3]]
        assert min(abs(b / a - 1.0) for a, b in zip(still, moved)) > 1e6 * RTOL


@pytest.mark.parametrize("mode", ["tension", "shear"])
@pytest.mark.parametrize("measure", MEASURES)
def test_each_measure_reaches_the_rate_enhanced_strength(measure, mode):
    got, expected = frozen_peak(measure, "current", mode)
    np.testing.assert_allclose(got, expected, rtol=RTOL)
    assert np.all(got > 5.0)  # the rate law acts: rates >= 1e4 1/s are a factor > 9 at e = 1/4


@pytest.mark.parametrize("mode", ["tension", "shear"])
@pytest.mark.parametrize("measure", MEASURES)
@pytest.mark.parametrize("memory", ["current", "max"])
def test_memory_of_a_rate_that_rises_then_falls(measure, memory, mode):
    """The field drops to a quarter before the peak: ``max`` keeps the strength of the
    high rate, ``current`` takes the low one (eq. 5's memory, numerics.strain_rate_memory)."""
    got, expected = frozen_peak(measure, memory, mode, fall=0.25)
    np.testing.assert_allclose(got, expected, rtol=RTOL)


@pytest.mark.parametrize("measure", ["face", "principal"])
def test_running_max_keeps_the_largest_rate_while_undamaged(measure):
    """An isotropic expansion at 3e4 1/s, then at 1e3 1/s: ``max`` keeps 3e4 (for the
    principal measure the second step is the one its bound skips), ``current`` 1e3."""
    blocks = build_blocks(POINTS, TETS)
    sim = Simulation(blocks, Parameters(**NUMERICS, strain_rate_measure=measure, strain_rate_memory="max"), wall=False)
    centre = blocks.x0.mean(axis=1, keepdims=True)
    fast, slow = 3.0e4 * (blocks.x0 - centre), 1.0e3 * (blocks.x0 - centre)
    sim.update_springs(fast, 1e-12)
    sim.update_springs(slow, 1e-12)
    np.testing.assert_allclose(sim.rate_t, 3.0e4, rtol=1e-9)
    sim_now = Simulation(
        blocks, Parameters(**NUMERICS, strain_rate_measure=measure, strain_rate_memory="current"), wall=False
    )
    sim_now.update_springs(fast, 1e-12)
    sim_now.update_springs(slow, 1e-12)
    np.testing.assert_allclose(sim_now.rate_t, 1.0e3, rtol=1e-9)


def test_friction_is_booked_on_broken_springs_only():
    """Eqs. (12)-(14): ΔU = 0 while a spring is intact.  Slip of an intact interface under
    compression is softening work (eqs. 10-11), including its Coulomb part; after the
    break the same slip is friction."""
    blocks = build_blocks(POINTS, TETS)
    p = Parameters(**NUMERICS, rate_exponent_tensile=0.0, rate_exponent_shear=0.0)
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


def vibrating_block_run(damping, drift, numerics=NUMERICS):
    """A free elastic bar, squeezed and released while drifting at ``drift`` m/s along z."""
    points, tets = box_mesh(4, 1, 1, 4e-3, 1e-3, 1e-3)
    blocks = build_blocks(points, tets)
    p = Parameters(**dict(numerics, local_damping=0.05), damping=damping, fracture=False)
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

    # at the step these numbers were measured with (bound x 0.5): local_relative's sign
    # flips grow with the step (0.7 % in the damping work at the default step)
    old = dict(NUMERICS, time_step_method="bound", time_step_factor=0.5)
    rest, moving = vibrating_block_run("local_relative", 0.0, old), vibrating_block_run("local_relative", 50.0, old)
    classic_rest, classic_moving = vibrating_block_run("local", 0.0, old), vibrating_block_run("local", 50.0, old)
    classic_loss = drift_loss(classic_rest, classic_moving)
    assert classic_loss > 4.1  # measured 6.3 m/s at 0.4.0 (6.2 before)
    assert classic_moving.w_damping.sum() > 3.7 * classic_rest.w_damping.sum()  # measured 5.7 (5.6)
    # In exact arithmetic the two relative runs are the same motion.  In floating point a
    # relative velocity that passes zero can take the other sign in one of them, and that
    # step kicks the node by 2 c_d |F| dt / m; how many such flips happen depends on the
    # CPU's code (FMA, vector width), not on the law: the drift loss was 2.1e-13 m/s on the
    # machine of 2026-12-14 and 6.4e-4 m/s on an AVX-512 one (2026-12-21), against the
    # classical form's 6.2 m/s.  The bound is on the physics: at most 1 % of the classical
    # brake, and the same damping work to 0.1 % (measured 3.5e-4 and 2.7e-4; with the closed-form
    # gradients, 2026-12-24 on an AVX2 machine: 2.3e-4, drift loss -2.0e-12 m/s; at 0.4.0,
    # 2026-12-25: 1.8e-4 and -1.1e-12 m/s).
    assert abs(drift_loss(rest, moving)) < 0.01 * classic_loss
    assert moving.w_damping.sum() == pytest.approx(rest.w_damping.sum(), rel=1e-3)


def test_deformation_damping_is_galilean_invariant():
    """``damping: deformation`` (the default) at the default step: the vibration at rest and
    drifting at 50 m/s is damped alike to round-off, with no sign function to flip (the
    drift is part of each block's rigid motion, which it does not see)."""
    rest, moving = vibrating_block_run("deformation", 0.0), vibrating_block_run("deformation", 50.0)
    assert rest.w_damping.sum() > 0.0
    # measured: drift loss 0 m/s, damping work equal to 1.0e-13 (round-off of x + 50 m/s · t)
    assert abs(50.0 - (moving.v[2].mean() - rest.v[2].mean())) < 1e-9
    assert moving.w_damping.sum() == pytest.approx(rest.w_damping.sum(), rel=1e-9)


@pytest.mark.parametrize("measure", ["face", "principal", "centroid", "spring", "nonlocal"])
def test_measures_are_zero_in_rigid_rotation(measure):
    """Objectivity (docs/paper_match.md, gate A3): two blocks spinning rigidly at 1e4 rad/s
    for 10 µs see no strain rate, so the rate law raises no strength."""
    blocks = build_blocks(POINTS, TETS)
    length = 1e-3 if measure == "nonlocal" else None
    p = Parameters(**NUMERICS, strain_rate_measure=measure, strain_rate_memory="max", strain_rate_length=length)
    sim = Simulation(blocks, p, wall=False)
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
    assert strength_gain < 2.8e-12  # measured <= 1.8e-12 (principal), 0 (spring)


def test_principal_rate_bounds_hold_for_the_computed_eigenvalues():
    """The principal measure skips a face when max(λ1, 0) and λ1 − λ3 cannot exceed the
    remembered rates; that is exact only if the bounds hold for the *computed* eigenvalues,
    rounding included: checked on random symmetric tensors over twelve decades, isotropic
    and nearly isotropic ones, and a large trace on a small deviator."""
    from cdem.sim.kernels import extreme_eigenvalues, principal_rate_bounds

    rng = np.random.default_rng(7)
    cases = []
    for scale in 10.0 ** np.arange(-3, 9):
        cases += list(scale * rng.standard_normal((200, 6)))
    for q in (1.0, -2.0e5, 3.0e4):
        cases += [np.array([q, q, q, 0.0, 0.0, 0.0])]  # isotropic (the closed form's degenerate branch)
        cases += list(np.array([q, q, q, 0, 0, 0]) + q * 1e-9 * rng.standard_normal((50, 6)))
    cases += list(np.array([1e6, 1e6, 1e6, 0, 0, 0]) + rng.standard_normal((50, 6)))
    for d00, d11, d22, d01, d02, d12 in cases:
        l1, l3 = extreme_eigenvalues(d00, d11, d22, d01, d02, d12)
        bound_t, bound_c = principal_rate_bounds(d00, d11, d22, d01, d02, d12)
        assert max(l1, 0.0) <= bound_t and l1 - l3 <= bound_c
        # and not vacuous: λ1 − λ3 of a deviator of norm √6 p is at least 3p, so 4p is within 4/3 of it
        if bound_c > 1e-6 * abs(l1):  # (where the deviator is not lost in the trace's rounding)
            assert bound_c <= 4.0 / 3.0 * (l1 - l3) * (1.0 + 1e-9)
