"""Whole-model dynamics against analytic references (MODEL.md §2, §4, §6)."""

import math

import numpy as np
import pytest
from forced_blas import run_on_cores

from cdem.mesh import box_mesh, sphere_mesh
from cdem.sim import kernels
from cdem.sim.solver import Parameters, Simulation, SimulationDiverged, impact_simulation
from cdem.sim.topology import build_blocks
from cdem.studies.paper_match import DEFAULT_AT_REGISTRATION

# the numerics the physics below depends on, pinned (the defaults may change): the
# default since 0.4.0, the step of 0.2.0 with selective mass scaling.  Which tolerance is
# a physical limit and which a regression pin re-set at this step: docs/stable_step.md,
# "The verification suite at the new step" and Amendment 3's criterion 4 (measured by
# benchmarks/verification_at_two_steps.py).
NUMERICS = dict(time_step_method="power", time_step_factor=0.9, mass_scaling_ratio=1.5, mass_scaling_budget=0.005)
ELASTIC = dict(fracture=False, local_damping=0.0, **NUMERICS)
#: the Gershgorin bound at half of it without mass scaling, the step these tests pinned
#: until 0.2.0; the tests of the bound itself, and the α = 1 bar whose physical limit
#: holds only at a finer step
BOUND = dict(time_step_method="bound", time_step_factor=0.5, mass_scaling_ratio=None, mass_scaling_budget=None)
#: the step of 0.2.0-0.3.0 on the lumped masses: the free rigid motion's physical limits
#: hold there (mass scaling's uneven masses double its small strain, pinned below)
UNSCALED = dict(NUMERICS, mass_scaling_ratio=None, mass_scaling_budget=None)


@pytest.fixture(scope="module")
def coarse_sphere():
    points, tets, _ = sphere_mesh(0.01, element_size=1.5e-3, optimize="default")  # 808 tets, pinned
    return points, tets


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def test_prescribed_rigid_rotation_carries_no_stress():
    """Blocks moved by an exact finite rotation: zero strain energy and zero force (objectivity)."""
    points, tets = box_mesh(2, 2, 2, 1e-3, 1e-3, 1e-3)
    blocks = build_blocks(points, tets)
    p = Parameters(**NUMERICS)
    sim = Simulation(blocks, p, wall=False)
    x = rotation([1, 2, 3], 1.0) @ blocks.x0 + np.array([[1e-3], [2e-3], [-5e-4]])
    kernels.block_forces(x, blocks.grad, blocks.volume, p.lame_lambda, p.shear_modulus, sim.f_block, sim.w_block, True)
    scale = p.youngs_modulus * 1e-3 * 1e-3  # force of a unit strain on a 1 mm block, N
    assert np.abs(sim.f_block).max() < 1e-9 * scale
    assert sim.w_block.sum() < 1e-20


def free_rigid_motion(numerics):
    """A 6-tet cube translating and spinning at 1e4 rad/s for 100 µs: (strain energy / E0
    at most, largest spring force / largest centripetal m ω² r, largest spring force /
    σt A_c,min, kinetic energy change / E0)."""
    points, tets = box_mesh(1, 1, 1, 1e-3, 1e-3, 1e-3)
    blocks = build_blocks(points, tets)
    p = Parameters(fracture=False, local_damping=0.0, **numerics)
    sim = Simulation(blocks, p, wall=False)
    omega = np.array([3e3, -4e3, 8.66e3])  # |omega| = 1e4 rad/s
    centre = blocks.x0.mean(axis=1, keepdims=True)
    sim.v[:] = np.array([[10.0], [-5.0], [2.0]]) + np.cross(omega, (blocks.x0 - centre).T).T
    hist = sim.run(100e-6, 5e-6)
    e0 = sim.initial_kinetic_energy
    strain = hist["element_strain_energy"] + hist["spring_strain_energy"]
    # the springs carry only the centripetal forces that hold the split nodes together
    # (of order m ω² r per node), far below their strength σt A_c
    centripetal = (sim.mass * np.linalg.norm(omega) ** 2 * np.linalg.norm(blocks.x0 - centre, axis=0)).max()
    fmax = np.abs(sim.spring_force[:, :-1]).max()
    return (
        strain.max() / e0,
        fmax / centripetal,
        fmax / (p.tensile_strength * blocks.spring_area.min()),
        hist["kinetic_energy"][-1] / e0 - 1.0,
    )


def test_free_rigid_motion_gains_no_strain_energy():
    """A cluster translating and spinning stores no strain energy beyond the centripetal
    loading's (∝ ω⁴), keeps its kinetic energy and loads its springs far below their
    strength: physical limits, on the lumped masses (UNSCALED)."""
    strain, centripetal, strength, kinetic = free_rigid_motion(UNSCALED)
    assert strain < 1e-6  # measured 6.1e-7 (6.5e-7 at BOUND)
    assert centripetal < 1.7  # a regression pin: measured 1.13 (0.91 at BOUND)
    assert strength < 5.5e-3  # measured 4.6e-3
    assert abs(kinetic) < 3.5e-7  # measured -2.5e-7 (-2.3e-7 at BOUND)


def test_free_rigid_motion_with_mass_scaling():
    """The same at the default numerics (0.4.0): mass scaling adds its 0.5 % budget to a
    few of the cube's nodes, and the uneven masses double the strain (1.38e-6 of E0; with
    a random 5 % spread of the lumped masses and no scaling it is 1.27e-6, and at any step
    factor 0.3-0.9 it is 0.9-1.4e-6: a property of the mass distribution, not of the
    step).  Regression pins at 1.5 x the measured values; the strength's limit is kept."""
    strain, centripetal, strength, kinetic = free_rigid_motion(NUMERICS)
    assert strain < 2.1e-6  # pin: measured 1.375e-6
    assert centripetal < 0.65  # pin: measured 0.435 (1.13 on the lumped masses)
    assert strength < 5.5e-3  # measured 1.8e-3
    assert abs(kinetic) < 1.4e-6  # pin: measured -9.36e-7


def pulse_speed(alpha, numerics=None):
    """Speed of the right-going peak of a velocity pulse in a free bar of split tets."""
    n_cells, d = 80, 1e-3
    points, tets = box_mesh(n_cells, 1, 1, n_cells * d, d, d)
    blocks = build_blocks(points, tets)
    elastic = ELASTIC if numerics is None else dict(ELASTIC, **numerics)
    sim = Simulation(blocks, Parameters(**elastic, spring_stiffness_factor=alpha), wall=False)
    x = blocks.x0[0]
    # a d'Alembert pulse: v = f(x - c t) with the matching strain is approximated by
    # a symmetric velocity bump, which splits into two halves travelling at +/- c
    sim.v[0] = 1.0 * np.exp(-(((x - 20e-3) / 3e-3) ** 2))
    times, peaks = [], []
    bins = np.arange(0, n_cells * d + d / 2, d / 2)
    centres = 0.5 * (bins[1:] + bins[:-1])
    while sim.time < 12e-6:
        sim.step(max(1, int(0.5e-6 / sim.dt)))
        if sim.time < 3e-6:
            continue
        idx = np.clip(np.digitize(sim.x[0], bins) - 1, 0, centres.size - 1)
        vx = np.bincount(idx, weights=sim.v[0], minlength=centres.size)
        vx /= np.maximum(np.bincount(idx, minlength=centres.size), 1)
        right = centres > 20e-3 + 2e-3
        i = np.flatnonzero(right)[np.argmax(vx[right])]
        y0, y1, y2 = vx[i - 1], vx[i], vx[i + 1]  # parabolic peak interpolation
        shift = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        times.append(sim.time)
        peaks.append(centres[i] + shift * d / 2)
    return np.polyfit(times, peaks, 1)[0]


def series_bar_modulus(blocks, p, alpha):
    """Young's modulus of a bar with interfaces in series with the blocks (uniaxial stress).

    Each face (area A, unit normal n, x-component n_x) adds the compliance of its
    springs: normal traction σ n_x² opens it by σ n_x²/kn, shear traction
    σ n_x (1 − n_x²)^½ slides it by that over ks, so the strain along the bar grows by
    (A/V) σ [n_x⁴/kn + n_x² (1 − n_x²)/ks], with kn = α M/L, ks = kn G/M (MODEL.md §2).
    """
    x, f = blocks.x0, blocks.face_nodes
    n = np.cross(x[:, f[1]] - x[:, f[0]], x[:, f[2]] - x[:, f[0]], axis=0)
    nx = n[0] / np.linalg.norm(n, axis=0)
    kn = alpha * p.p_wave_modulus / blocks.spring_length[::3]
    ks = kn * p.shear_modulus / p.p_wave_modulus
    compliance = (blocks.face_area / blocks.volume.sum() * (nx**4 / kn + nx**2 * (1 - nx**2) / ks)).sum()
    return 1.0 / (1.0 / (p.block_stiffening * p.youngs_modulus) + compliance)  # blocks: E, or stiffened


#: α -> (tolerance, measured error, numerics) of the pulse speed against sqrt(E_eff/ρ):
#: physical limits.  α = 10 (the model's) holds at the default numerics (measured -1.35 %
#: at power × 0.9, -1.75 % with mass scaling); α = 1 holds only at BOUND (measured
#: +1.13e-3); at the default numerics the α = 1 bar is 2.8 % slow (pinned below).
BAR_TOLERANCE = {1.0: (1.7e-3, +1.13e-3, BOUND), 10.0: (0.024, -0.0175, NUMERICS)}


@pytest.mark.parametrize("alpha", sorted(BAR_TOLERANCE))
def test_bar_wave_speed(alpha):
    """Bar wave speed sqrt(E_eff/ρ), E_eff from E and the spring factor (series springs).

    At α = 1 the springs slow the bar by 46 %, at α = 10 by 10.5 %: several times the
    tolerance, so a bar whose springs soften nothing fails."""
    tolerance, _measured, numerics = BAR_TOLERANCE[alpha]
    p = Parameters(**numerics)
    points, tets = box_mesh(80, 1, 1, 80e-3, 1e-3, 1e-3)
    e_eff = series_bar_modulus(build_blocks(points, tets), p, alpha)
    c_ref, c_bulk = math.sqrt(e_eff / p.density), math.sqrt(p.youngs_modulus / p.density)
    assert 1.0 - c_ref / c_bulk > 4 * tolerance  # the springs shift the speed by more than the tolerance
    assert pulse_speed(alpha, numerics) == pytest.approx(c_ref, rel=tolerance)


def test_soft_spring_bar_at_the_default_step():
    """The accuracy the larger step costs (README, verification table): with α = 1 the
    bar's wave is 2.82 % slow at the default numerics (measured -2.817e-2; -2.392e-2 at
    ``power`` × 0.9 without mass scaling, the 0.5 % budget of mass all spent on this
    uniform bar; +1.1e-3 at BOUND).  A regression pin, not a physical limit: the model's
    α = 10 meets its limit above."""
    points, tets = box_mesh(80, 1, 1, 80e-3, 1e-3, 1e-3)
    p = Parameters(**NUMERICS)
    c_ref = math.sqrt(series_bar_modulus(build_blocks(points, tets), p, 1.0) / p.density)
    assert pulse_speed(1.0) / c_ref - 1.0 == pytest.approx(-0.0282, abs=0.004)


def hertz(v, d=0.01, rho=3200.0, e=60e9, nu=0.25):
    r = d / 2
    m = rho * 4 / 3 * math.pi * r**3
    es = e / (1 - nu**2)
    delta = (15 * m * v**2 / (16 * es * math.sqrt(r))) ** 0.4
    return 2.87 * (m**2 / (r * es**2 * v)) ** 0.2, 4 / 3 * es * math.sqrt(r) * delta**1.5


def test_hertz_reference_numbers():
    tc, fmax = hertz(25.0)
    assert tc == pytest.approx(16.0e-6, rel=0.01) and fmax == pytest.approx(9.6e3, rel=0.01)  # MODEL.md §6


def test_hertz_impact(coarse_sphere):
    """Elastic sphere at 25 m/s: contact time, peak force and rebound energy vs Hertz."""
    sim = impact_simulation(*coarse_sphere, Parameters(**ELASTIC), 25.0)
    hist = sim.run(24e-6, 0.1e-6)
    tc, fmax = hertz(25.0)
    force, t = hist["wall_force"], hist["time"]
    on = np.flatnonzero(force > 0)
    contact = t[on[-1] + 1] - t[max(on[0] - 1, 0)]
    e0 = sim.initial_kinetic_energy
    # measured at the default numerics (at power x 0.9 without mass scaling; at BOUND)
    assert contact == pytest.approx(tc, rel=0.072)  # measured -4.8 % (-5.2 %; -4.8 %)
    assert force.max() == pytest.approx(fmax, rel=0.12)  # measured -7.5 % (-7.7 %; -8.1 %)
    assert hist["kinetic_energy"][-1] == pytest.approx(e0, rel=0.0058)  # elastic rebound, measured 99.63 %
    assert sim.v[2].mean() > 0.993 * 25.0  # moving up again, measured 99.56 %
    assert np.abs(hist["energy_residual"]).max() < 5.8e-5 * e0  # pin: measured 3.90e-5 (2.44e-5; 4.9e-6)


@pytest.fixture(scope="module")
def default_like_sphere():
    points, tets, _ = sphere_mesh(0.01, element_size=1.2e-3, optimize="default")  # pinned
    return points, tets


#: the models the energy balance is checked for, each pinned (not the defaults), with its
#: bound on the residual: a regression pin, 1.5x the larger of its two measured values at
#: the default numerics (the physical limit is criterion 2 of the numerics check, 5e-3 E0;
#: the measured values at BOUND were 1.1-1.8e-4, at power x 0.9 without mass scaling
#: 3.9-5.2e-4)
BALANCE_MODELS = {
    # the former default: the spring's own rate, classical damping; measured 7.80e-4
    # (125 m/s) and 7.72e-4 (150 m/s)
    "former_default": (dict(strain_rate_measure="spring", strain_rate_memory="current", damping="local"), 1.17e-3),
    # the S2 winner (the default from 2026-12-24 to 0.2.0); measured 7.46e-4 and 7.56e-4
    "s2_winner": (dict(strain_rate_measure="face", strain_rate_memory="max", damping="local_relative"), 1.13e-3),
    # the default since 0.2.0: the S2 winner with the momentum-conserving damping;
    # measured 6.86e-4 and 5.82e-4
    "default": (dict(strain_rate_measure="face", strain_rate_memory="max", damping="deformation"), 1.03e-3),
}


@pytest.mark.parametrize("model", sorted(BALANCE_MODELS))
@pytest.mark.parametrize("velocity", [125.0, 150.0])
def test_energy_balance_fracturing_impact(default_like_sphere, velocity, model):
    """Full 150.67 µs with fracture and damping on a 1.2 mm mesh: the residual stays below
    its bound at every output, for the former default and for the S2 winner (bounds and
    measured values in BALANCE_MODELS).

    125 m/s once lost 17 % when spinning fragments kicked node-pair contacts (regression).
    """
    settings, bound = BALANCE_MODELS[model]
    sim = impact_simulation(*default_like_sphere, Parameters(**NUMERICS, **settings, local_damping=0.05), velocity)
    hist = sim.run(150.67e-6, 0.5e-6)
    e0 = sim.initial_kinetic_energy
    assert hist["fracture_degree"][-1] > 0.05  # it did fracture
    assert hist["spring_fracture_energy"][-1] > 0.0 and hist["damping_energy"][-1] > 0.0
    assert np.abs(hist["energy_residual"]).max() < bound * e0
    assert np.all(hist["damage_degree"] >= hist["fracture_degree"] - 1e-12)  # D_d >= D_f (MODEL.md §5)
    assert np.all(np.diff(hist["fracture_degree"]) >= 0)
    assert np.linalg.norm(sim.v, axis=0).max() < 3 * velocity  # no runaway fragments (measured <= 2.04 v)


def test_critical_time_step_bounds_the_true_one(coarse_sphere):
    """The step estimate is below the exact limit 2/ω_max (power iteration on the model's K,
    the plane's penalty on every node included, as in the estimate): a test of the
    ``bound`` method, so at BOUND."""
    blocks = build_blocks(*coarse_sphere)
    p = Parameters(fracture=False, local_damping=0.0, **BOUND)
    sim = Simulation(blocks, p)
    rng = np.random.default_rng(1)
    u = rng.standard_normal(sim.x.shape)
    eps = 1e-9
    lam = 0.0
    for _ in range(300):
        u /= np.linalg.norm(u)
        f = np.zeros_like(u)
        kernels.block_forces(
            blocks.x0 + eps * u, blocks.grad, blocks.volume, p.lame_lambda, p.shear_modulus, f, sim.w_block, False
        )
        sim.fn[:] = 0.0
        sim.fs[:] = 0.0
        sim.update_springs(eps * u, 1.0)  # du = eps u
        f += np.einsum("jn,ijn->in", blocks.node_sign, sim.spring_force[:, blocks.node_spring])
        f -= sim.k_wall * eps * u  # the plane's penalty, every node in contact (the estimate's worst case)
        ku = -(f / eps) / sim.mass  # M^-1 K u
        lam = float(np.sum(ku * u))
        u = ku
    dt_exact = 2.0 / math.sqrt(lam)
    assert sim.dt_critical <= dt_exact
    assert sim.dt_critical / dt_exact == pytest.approx(0.80, abs=0.01)  # measured 0.801 on 808 tets


def test_time_step_factor_above_limit_is_refused(coarse_sphere):
    with pytest.raises(ValueError, match="time_step_factor = 1.2.*stability limit"):
        impact_simulation(*coarse_sphere, Parameters(time_step_factor=1.2), 25.0)


def test_divergence_is_detected(coarse_sphere):
    """A step far above the critical one blows up; the run stops with a clear error."""
    blocks = build_blocks(*coarse_sphere)
    sim = Simulation(blocks, Parameters(**NUMERICS))
    sim = Simulation(blocks, Parameters(**NUMERICS), dt=3.0 * sim.dt_critical)
    sim.v[2] = -25.0
    with pytest.raises(SimulationDiverged, match="diverged at t = .* us"):
        sim.run(20e-6, 0.5e-6)


def test_slow_drift_is_detected(coarse_sphere):
    """1.4x the critical step drifts (residual ~20 % of E0 in 5 µs) without blowing up;
    the residual check stops it."""
    blocks = build_blocks(*coarse_sphere)
    # today's model, with which the drift was measured (with face-max-rel0.05 the same step
    # stayed within 0.21 % of E0 over the 5 us, 2026-12-23)
    model = {**BOUND, **{k: v for k, v in DEFAULT_AT_REGISTRATION.items() if k != "fragment_rule"}}  # 1.4 x the bound
    dt = 1.4 * Simulation(blocks, Parameters(**model)).dt_critical
    lenient = Simulation(blocks, Parameters(**model, max_energy_residual=1e9), dt=dt)
    lenient.v[2] = -25.0
    hist = lenient.run(5e-6, 0.5e-6)  # no blow-up: the energy stays below 10 E0 ...
    assert np.abs(hist["energy_residual"]).max() > 0.05 * lenient.initial_kinetic_energy  # ... but drifts
    sim = Simulation(blocks, Parameters(**model), dt=dt)
    sim.v[2] = -25.0
    with pytest.raises(
        SimulationDiverged, match=r"energy residual .*numerics\.max_energy_residual = 0\.05.*1\.4 x the critical"
    ):
        sim.run(5e-6, 0.5e-6)


def test_runs_are_deterministic_across_thread_counts(coarse_sphere):
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip(f"numba has {numba.config.NUMBA_NUM_THREADS} thread(s) here: cannot compare 1 with 2 threads")
    results = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        assert numba.get_num_threads() == threads
        sim = impact_simulation(*coarse_sphere, Parameters(**NUMERICS), 150.0)
        hist = sim.run(5e-6, 1e-6)
        results.append((sim.x.copy(), hist["fracture_degree"].copy(), hist["damping_energy"].copy()))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for a, b in zip(results[0], results[1]):
        np.testing.assert_array_equal(a, b)


def test_shape_gradients_are_the_inverse_of_the_edge_matrix(coarse_sphere):
    """The closed-form gradients (b x c, c x a, a x b) / det are inv([a b c]): their product
    with the edge matrix is the identity, and linear fields are differentiated exactly."""
    from cdem.sim.topology import shape_gradients

    points, tets = coarse_sphere
    g = shape_gradients(points, tets)
    p = points[tets]
    edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)
    np.testing.assert_allclose(g @ edges, np.broadcast_to(np.eye(3), g.shape), rtol=0, atol=1e-12)
    # a linear field u = A x: grad u = sum over corners of u_k grad N_k (grad N_0 = -sum of the rest)
    a = np.array([[0.3, -1.2, 0.5], [2.0, 0.1, -0.7], [-0.4, 0.9, 1.1]])
    u = p @ a.T  # (n, 4, 3)
    grad_u = np.einsum("nki,nkj->nij", u[:, 1:] - u[:, :1], g)
    np.testing.assert_allclose(grad_u, np.broadcast_to(a, grad_u.shape), rtol=0, atol=1e-10)


def test_a_run_does_not_depend_on_the_cpus_blas_kernels(tmp_path):
    """The same run with OpenBLAS forced to another CPU's kernels (OPENBLAS_CORETYPE) is
    bit-identical: the setup uses no LAPACK routine, whose kernels round differently from
    one CPU to the next (a last-bit difference in the shape-function gradients grows, at
    the paper's mesh and 100 m/s, into a different fragment count; docs/paper_match.md,
    Reproducibility).  Runs in subprocesses, since OpenBLAS reads the variable at load."""
    code = (
        "import sys, numpy as np\n"
        "from cdem.mesh import sphere_mesh\n"
        "from cdem.sim.solver import Parameters, impact_simulation\n"
        "points, tets, _ = sphere_mesh(0.01, element_size=1.5e-3, optimize='default')\n"
        "sim = impact_simulation(points, tets, Parameters(time_step_method='bound', time_step_factor=0.5), 150.0)\n"
        "hist = sim.run(3e-6, 1e-6)\n"
        "np.savez(sys.argv[1], x=sim.x, grad=sim.blocks.grad, fd=hist['fracture_degree'], wd=hist['damping_energy'])\n"
    )
    out = run_on_cores(code, tmp_path)
    for name in ("grad", "x", "fd", "wd"):
        np.testing.assert_array_equal(out["", "1"][name], out["Nehalem", "1"][name], err_msg=name)


def test_small_strain_blocks_fail_in_rotation_and_agree_when_small():
    """Where the non-objective variant fails: a rotated block is stressed; for a small
    deformation it agrees with the objective block (both are eq. 1)."""
    points, tets = box_mesh(1, 1, 1, 1e-3, 1e-3, 1e-3)
    blocks = build_blocks(points, tets)
    p = Parameters(**NUMERICS)
    f_obj, f_lin = np.zeros((3, blocks.n_nodes)), np.zeros((3, blocks.n_nodes))
    w_obj, w_lin = np.zeros(blocks.n_tets), np.zeros(blocks.n_tets)
    args = (blocks.grad, blocks.volume, p.lame_lambda, p.shear_modulus)
    rotated = rotation([0, 0, 1], 0.1) @ blocks.x0
    kernels.block_forces(rotated, *args, f_obj, w_obj, True)
    kernels.block_forces_small_strain(rotated, *args, f_lin, w_lin, True)
    assert w_obj.sum() < 1e-20
    assert w_lin.sum() > 1e-6 * p.youngs_modulus * blocks.volume.sum()  # spurious strain ~ θ²/2
    strain = np.array([[1.0, 0.3, 0.0], [0.3, -0.5, 0.2], [0.0, 0.2, 0.7]]) * 1e-6
    stretched = blocks.x0 + strain @ blocks.x0
    kernels.block_forces(stretched, *args, f_obj, w_obj, True)
    kernels.block_forces_small_strain(stretched, *args, f_lin, w_lin, True)
    np.testing.assert_allclose(f_lin, f_obj, rtol=0, atol=1e-5 * np.abs(f_obj).max())
    assert w_lin.sum() == pytest.approx(w_obj.sum(), rel=1e-5)


def test_cohesive_zone_is_reported_and_under_resolution_warned(tmp_path, caplog):
    import logging

    from cdem.api import make_mesh, simulate_file
    from cdem.config import load_config

    sets = ["mesh.element_size=3e-3", "scene.duration=6e-6", "scene.output_interval=1e-6"]
    cfg = load_config(None, sets)
    make_mesh(cfg, tmp_path / "mesh.nc")

    def warned(run_cfg, name):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="cdem.sim.run"):
            ds = simulate_file(run_cfg, tmp_path / "mesh.nc", 150.0, tmp_path / name, progress=False)
        return ds, any("under-resolved" in r.getMessage() for r in caplog.records)

    ds, warning = warned(cfg, "run.nc")
    p = Parameters(**NUMERICS)
    static = p.youngs_modulus * p.tensile_fracture_energy / p.tensile_strength**2  # Hillerborg length, 41.7 mm
    assert float(ds.cohesive_zone_length_static) == pytest.approx(static) and static == pytest.approx(0.04167, rel=1e-3)
    # the rate-enhanced strength (eq. 5) shortens the zone below the static one
    assert 0 < float(ds.cohesive_zone_length) < static
    resolution = float(ds.cohesive_zone_resolution)
    assert resolution == pytest.approx(float(ds.cohesive_zone_length) / float(ds.element_length))
    assert warning == (resolution < 1.0)
    # Gft 100x lower: a static zone of 0.42 mm on 3 mm elements, warned whatever the model
    weak, warning = warned(load_config(None, [*sets, "material.tensile_fracture_energy=1.0"]), "weak.nc")
    assert float(weak.cohesive_zone_resolution) < 0.2 and warning
