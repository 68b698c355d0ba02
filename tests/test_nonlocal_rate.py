"""The non-local strain rate of eq. (5) (numerics.strain_rate_measure: nonlocal; candidate
R1 of docs/mesh_objective.md): the blocks' rate of deformation averaged with the weight
exp(−r²/ℓ²), and the ``filtered`` memory (first-order relaxation, τ = ℓ/c_p)."""

import math

import numpy as np
import pytest
from scipy.special import erfc

from cdem.config import ConfigError, load_config
from cdem.mesh import box_mesh
from cdem.sim.solver import Parameters, Simulation
from cdem.sim.topology import build_blocks

ELL = 1.0e-3
NONLOCAL = dict(
    local_damping=0.0,
    time_step_method="power",
    time_step_factor=0.9,
    mass_scaling_ratio=None,  # the benchmarks' numerics (config/fragmentation.yaml): a uniform bar stays uniform
    strain_rate_measure="nonlocal",
    strain_rate_length=ELL,
)


def _slab(n, length=24e-3, width=2e-3, memory="current"):
    points, tets = box_mesh(n, 2, 2, length, width, width)
    points[:, 0] -= 0.5 * length  # x in [-length/2, length/2]
    blocks = build_blocks(points, tets)
    return Simulation(blocks, Parameters(**NONLOCAL, strain_rate_memory=memory), wall=False)


def _x_faces(sim):
    """Faces normal to x (|n_x| > 0.99) and their centroids' x."""
    from cdem.sim import kernels

    b = sim.blocks
    normal = np.zeros((3, b.n_faces))
    kernels.face_normals(b.x0, b.face_nodes, normal)
    x_face = b.x0[0][b.face_nodes].mean(axis=0)
    return np.flatnonzero(np.abs(normal[0]) > 0.99), x_face


def test_a_homogeneous_rate_is_averaged_to_itself():
    """v = L x with a constant L (stretch, shear and spin): every face sees n·D·n and
    2 |Dn − (n·D·n) n| of D = sym L, exactly (a normalised average of a constant)."""
    sim = _slab(12, length=12e-3)
    lg = np.array([[300.0, 120.0, -40.0], [-20.0, 150.0, 60.0], [80.0, -10.0, 200.0]])  # 1/s
    d = 0.5 * (lg + lg.T)
    v = lg @ sim.blocks.x0
    sim.update_springs(v, sim.dt)
    n = sim.normal
    dn = d @ n
    dnn = np.einsum("if,if->f", n, dn)
    shear = 2.0 * np.linalg.norm(dn - dnn * n, axis=0)
    np.testing.assert_allclose(sim.rate_t.reshape(-1, 3), np.repeat(np.maximum(dnn, 0.0)[:, None], 3, 1), rtol=1e-9)
    np.testing.assert_allclose(sim.rate_c.reshape(-1, 3), np.repeat(shear[:, None], 3, 1), rtol=1e-9)


def test_a_step_in_the_rate_is_smoothed_over_the_material_length_whatever_the_mesh():
    """v_x = ε̇ min(x, 0): D_xx = ε̇ on x < 0 and 0 beyond.  The weight exp(−r²/ℓ²) averages
    the step to ε̇ erfc(x/ℓ)/2 at distance x (its 1-D marginal is a Gaussian of variance
    ℓ²/2), on a mesh of h = ℓ/2 and on one of h = ℓ/4 alike: the rate is the material's,
    not the element's.  (The face measure gives the two blocks' mean: a step of one
    element's width.)"""
    rate = 1.0e3
    profiles = []
    for n in (48, 96):  # h = 0.5 and 0.25 mm
        sim = _slab(n)
        v = np.zeros_like(sim.v)
        v[0] = rate * np.minimum(sim.blocks.x0[0], 0.0)
        sim.update_springs(v, sim.dt)
        faces, x_face = _x_faces(sim)
        near = faces[np.abs(x_face[faces]) < 2.5 * ELL]
        got = sim.rate_t[3 * near] / rate
        expected = 0.5 * erfc(x_face[near] / ELL)
        assert np.abs(got - expected).max() < 0.02  # measured 0.012 (h = ℓ/2), 0.008 (h = ℓ/4)
        profiles.append(np.interp(np.linspace(-2e-3, 2e-3, 9), x_face[near], got))
    assert np.abs(profiles[0] - profiles[1]).max() < 0.02


def test_the_filtered_memory_relaxes_with_time_constant_ell_over_cp():
    """Under a constant rate ε̇ the filtered rate after k steps is ε̇ (1 − e^(−k Δt/τ)),
    τ = ℓ/c_p (the exact integral of ṙ = (ε̇ − r)/τ)."""
    sim = _slab(12, length=12e-3, memory="filtered")
    p = sim.params
    tau = ELL / math.sqrt(p.p_wave_modulus / p.density)
    rate = 2.0e3
    v = np.zeros_like(sim.v)
    v[0] = rate * sim.blocks.x0[0]
    faces, _ = _x_faces(sim)
    for k in range(1, 41):
        sim.update_springs(v, sim.dt)
        if k in (1, 10, 40):
            expected = rate * (1.0 - math.exp(-k * sim.dt / tau))
            np.testing.assert_allclose(sim.rate_t[3 * faces], expected, rtol=1e-9)


@pytest.mark.parametrize(
    "sets, words",
    [
        (["numerics.strain_rate_measure=nonlocal"], "strain_rate_length"),
        (["numerics.strain_rate_memory=filtered", "numerics.strain_rate_length=1e-3"], "only with"),
        (["numerics.strain_rate_length=0"], "strain_rate_length"),
    ],
)
def test_bad_nonlocal_settings_are_refused(sets, words):
    with pytest.raises(ConfigError, match=words):
        load_config(None, sets)


def test_a_length_far_below_the_body_is_refused_before_any_work():
    points, tets = box_mesh(2, 1, 1, 2.0, 1.0, 1.0)  # a 2 m bar with ℓ = 10 µm
    with pytest.raises(ValueError, match="strain_rate_length"):
        Simulation(build_blocks(points, tets), Parameters(**{**NONLOCAL, "strain_rate_length": 1e-5}), wall=False)


def test_the_material_rate_includes_the_interfaces_share():
    """A bar stretched at ε̇ (v = ε̇ x, free ends): until the release waves arrive, its
    central part deforms at ε̇, but the blocks alone carry only part of it (the springs
    take their compliance's share and the blocks ring): the blocks' mean D_xx settles
    near 0.77 ε̇.  The non-local rate, blocks and interface jumps together, sees ε̇
    (measured 0.9990 after 80 steps); and eq. 5's homogeneous peak of R1 follows
    (ratio 0.9995 at 10³ /s)."""
    from cdem.studies import fragmentation as fr

    rate = 1.0e3
    p = Parameters(**NONLOCAL, strain_rate_memory="filtered", rate_scaled_fracture_energy=True)
    sim = fr.stretched_bar(p, rate, 1e-3, 200)
    central = fr._central_normal_springs(sim)
    sim.step(80)
    assert sim.rate_t[central] / rate == pytest.approx(1.0, abs=3e-3)
    blocks_only = np.median(sim.grad_v[:, 0]) / rate
    assert blocks_only < 0.9  # what a blocks-only average would have seen
    assert fr.homogeneous_rate_peak(p, rate)["ratio"] == pytest.approx(1.0, abs=2e-3)


def test_without_the_jumps_the_rate_is_the_blocks_alone():
    """numerics.strain_rate_jumps: false (a diagnostic): the same stretched bar's non-local
    rate is then the blocks' average alone, below ε̇ by the springs' share, as the blocks'
    own mean D_xx is."""
    from cdem.studies import fragmentation as fr

    rate = 1.0e3
    p = Parameters(**NONLOCAL, strain_rate_memory="filtered", rate_scaled_fracture_energy=True, strain_rate_jumps=False)
    sim = fr.stretched_bar(p, rate, 1e-3, 200)
    central = fr._central_normal_springs(sim)
    sim.step(80)
    blocks_only = np.median(sim.grad_v[:, 0]) / rate
    assert blocks_only < 0.9
    assert np.median(sim.rate_t[central]) / rate == pytest.approx(blocks_only, abs=0.03)
