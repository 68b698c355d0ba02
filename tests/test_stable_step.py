"""The stable step from ω_max (numerics.time_step_method = power), mesh optimisers, mass scaling.

The reference is independent of :mod:`cdem.stable_step`: K assembled column by column
by central finite differences of the model's own (objective) force kernels, and the
dense eigenvalues of M^-1/2 K M^-1/2 by ``numpy.linalg.eigvalsh``.
"""

import math

import numpy as np
import pytest
from forced_blas import run_on_cores

from cdem.config import ConfigError, load_config
from cdem.errors import CdemError
from cdem.mesh import box_mesh, sphere_mesh, tet_altitudes
from cdem.sim import kernels
from cdem.sim.solver import Parameters, Simulation, SimulationDiverged
from cdem.sim.stable_step import max_frequency, round_down
from cdem.sim.topology import build_blocks

# the numerics these tests depend on, pinned (the defaults may change): the bound at half
# of it, without mass scaling
NO_SCALING = dict(mass_scaling_ratio=None, mass_scaling_budget=None)
NUMERICS = dict(time_step_method="bound", time_step_factor=0.5, **NO_SCALING)
ELASTIC = dict(fracture=False, local_damping=0.0, **NUMERICS)


@pytest.fixture(scope="module")
def tiny_sphere():
    points, tets, _ = sphere_mesh(0.01, element_size=4e-3, optimize="default")  # 60 tets, pinned
    assert 20 <= len(tets) <= 100
    return points, tets


def dense_stiffness(sim):
    """K (3n x 3n, dof 3-major like the (3, n) arrays) by central differences of the forces."""
    b, p = sim.blocks, sim.params
    nn = b.n_nodes

    def force(x):
        f, w = np.zeros((3, nn)), np.zeros(b.n_tets)
        kernels.block_forces(x, b.grad, b.volume, p.lame_lambda, p.shear_modulus, f, w, False)
        s = Simulation(b, p, wall=sim.wall)  # springs from zero: total force of the displacement x - x0
        s.x = x.copy()
        s.update_springs(x - b.x0, 1.0)
        f += (s.spring_force[:, b.node_spring] * b.node_sign).sum(axis=1)
        return f - sim.k_wall * (x - b.x0)  # the plane's penalty, every node in contact

    eps = 1e-9
    k = np.zeros((3 * nn, 3 * nn))
    for j in range(3 * nn):
        e = np.zeros(3 * nn)
        e[j] = eps
        e = e.reshape(3, nn)
        k[:, j] = -(force(b.x0 + e) - force(b.x0 - e)).ravel() / (2 * eps)
    return k


@pytest.mark.parametrize("wall", [True, False])
def test_omega_max_matches_dense_eigenvalues(tiny_sphere, wall):
    sim = Simulation(build_blocks(*tiny_sphere), Parameters(**NUMERICS), wall=wall)
    k = dense_stiffness(sim)
    assert np.abs(k - k.T).max() < 1e-8 * np.abs(k).max()  # symmetric: a conservative linear model
    m = np.tile(sim.mass, 3)
    lam = np.linalg.eigvalsh(0.5 * (k + k.T) / np.sqrt(np.outer(m, m)))
    r = max_frequency(sim, wall=wall)
    assert r["ritz"] == pytest.approx(lam[-1], rel=2.5e-10)  # measured -1.68e-10 (with and without the wall)
    assert r["omega_max"] >= math.sqrt(lam[-1]) * (1 - 1e-9)  # Ritz value + residual: not below the exact one
    dt_exact = 2.0 / math.sqrt(lam[-1])
    dt = sim.critical_time_step("power")
    assert dt <= dt_exact and dt == pytest.approx(dt_exact, rel=2e-3)  # rounded down to 4 digits
    # the Gershgorin bound is below the exact limit (pessimistic), not above
    assert sim.critical_time_step("bound") < dt_exact


def test_round_down():
    assert round_down(3.88691e-9) == pytest.approx(3.886e-9, rel=1e-12)
    assert round_down(3.88691e-9) <= 3.88691e-9


def free_vibration(blocks, dt, n_steps=4000):
    """Free body (no wall), damping 0, fracture off, random nodal velocities of 1 m/s (every
    mode excited, linear range) for ``n_steps``: the largest |energy residual| / E0 over
    the first and the second half.  The stability map's criterion (the solver's own
    blow-up detection, SimulationDiverged); the residual check is relaxed because the
    energy sampled at mid-step velocities is off by O(1) for modes near ω dt = 2 (the
    scheme conserves a shadow energy), without growing."""
    sim = Simulation(blocks, Parameters(**ELASTIC, max_energy_residual=1e9), wall=False, dt=dt)
    sim.v[:] = np.random.default_rng(1).standard_normal(sim.v.shape)
    hist = sim.run(n_steps * dt, 100 * dt)
    r = np.abs(hist["energy_residual"]) / sim.initial_kinetic_energy
    return r[: r.size // 2].max(), r[r.size // 2 :].max()


def test_power_step_is_the_stability_limit(tiny_sphere):
    blocks = build_blocks(*tiny_sphere)
    dt = Simulation(blocks, Parameters(**{**NUMERICS, "time_step_method": "power"}), wall=False).dt_critical
    first, second = free_vibration(blocks, 0.95 * dt)
    assert first < 0.5 and second < 1.2 * first  # bounded, not growing
    with pytest.raises(SimulationDiverged):
        free_vibration(blocks, 1.02 * dt)


def test_bound_method_is_the_gershgorin_bound_bit_for_bit(tiny_sphere):
    """``bound`` (the default until 0.2.0) is the earlier estimate, recomputed here from its
    formula; the default is now ``power`` × 0.9."""
    assert load_config()["numerics"]["time_step_method"] == "power"
    assert Parameters.from_config(load_config()).time_step_method == "power"
    assert Parameters().time_step_factor == 0.9
    b = build_blocks(*tiny_sphere)
    p = Parameters(time_step_method="bound", time_step_factor=0.5, **NO_SCALING)
    sim = Simulation(b, p)
    c_p = math.sqrt(p.p_wave_modulus / p.density)
    k_node = sim.k_wall.copy()
    np.add.at(k_node, b.spring_a, 2.0 * sim.k_normal)
    np.add.at(k_node, b.spring_b, 2.0 * sim.k_normal)
    expected = float(2.0 / math.sqrt((np.tile(2.0 * c_p / b.h_min, 4) ** 2 + k_node / sim.mass).max()))
    assert sim.dt_critical == expected
    assert sim.dt == p.time_step_factor * expected
    assert sim.added_mass_fraction == 0.0 and sim.mass is sim.lumped_mass


def test_config_keys():
    cfg = load_config(
        overrides=["numerics.time_step_method=power", "mesh.optimize=netgen", "numerics.mass_scaling_dt=5e-9"]
    )
    p = Parameters.from_config(cfg)
    assert (p.time_step_method, p.mass_scaling_dt) == ("power", 5e-9)
    for bad in ("numerics.time_step_method=exact", "mesh.optimize=best", "numerics.mass_scaling_dt=0"):
        with pytest.raises(ConfigError):
            load_config(overrides=[bad])


def test_mass_scaling_is_the_default_and_an_absolute_target_replaces_it():
    """0.4.0: ratio 1.5 within a budget of 0.5 % by default (docs/stable_step.md,
    Amendment 3); a config's mass_scaling_dt replaces the default ratio; both given by the
    user are refused, naming both keys, and so is a Parameters with both."""
    numerics = load_config()["numerics"]
    assert (numerics["mass_scaling_ratio"], numerics["mass_scaling_budget"]) == (1.5, 0.005)
    assert (Parameters().mass_scaling_ratio, Parameters().mass_scaling_budget) == (1.5, 0.005)
    absolute = load_config(overrides=["numerics.mass_scaling_dt=5e-9"])["numerics"]
    assert (absolute["mass_scaling_dt"], absolute["mass_scaling_ratio"], absolute["mass_scaling_budget"]) == (
        5e-9,
        None,
        0.005,
    )
    off = load_config(overrides=["numerics.mass_scaling_ratio=null"])["numerics"]
    assert off["mass_scaling_ratio"] is None and off["mass_scaling_dt"] is None
    with pytest.raises(ConfigError, match=r"numerics\.mass_scaling_ratio = 1\.2.*numerics\.mass_scaling_dt = 5e-09"):
        load_config(overrides=["numerics.mass_scaling_dt=5e-9", "numerics.mass_scaling_ratio=1.2"])
    b = build_blocks(*box_mesh(1, 1, 1, 1e-3, 1e-3, 1e-3))
    with pytest.raises(CdemError, match="mass_scaling_ratio=None"):
        Simulation(b, Parameters(mass_scaling_dt=1e-9), wall=False)


def test_mass_scaling_adds_mass_only_where_needed(tiny_sphere):
    b = build_blocks(*tiny_sphere)
    dt0 = Simulation(b, Parameters(**NUMERICS)).dt_critical
    target = 1.1 * dt0
    sim = Simulation(b, Parameters(**NUMERICS, mass_scaling_dt=target))
    assert sim.dt_critical == pytest.approx(target, rel=1e-12)  # the bound now sits at the target
    added = sim.mass > sim.lumped_mass
    assert 0 < added.sum() < added.size and 0 < sim.added_mass_fraction < 0.2
    # the power step with the scaled masses still limits stability
    power = Simulation(b, Parameters(mass_scaling_dt=target, time_step_method="power", **NO_SCALING), wall=False)
    assert power.dt_critical > target
    r = max_frequency(power, wall=False)
    assert 2.0 / r["omega_max"] >= power.dt_critical
    # unchanged below the smallest per-node step: nothing added
    assert Simulation(b, Parameters(**NUMERICS, mass_scaling_dt=0.5 * dt0)).added_mass_fraction == 0.0


def test_the_mass_scaling_budget_caps_the_added_mass_exactly():
    """On a uniform bar every node limits the step about equally, so ratio 1.5 alone adds
    about 60 % of the mass; with a budget of 0.5 % exactly that is added, and the target
    step is the one a bisection on :func:`scaled_mass` itself finds for 0.5 %.  On a
    sphere whose scaling adds less than the budget, the budget changes nothing."""
    from cdem.sim.stable_step import budget_target, scaled_mass

    bar = build_blocks(*box_mesh(20, 1, 1, 0.02, 0.001, 0.001))
    free = Simulation(bar, Parameters(**dict(NUMERICS, mass_scaling_ratio=1.5)), wall=False)
    assert free.added_mass_fraction > 0.5
    capped = Simulation(
        bar, Parameters(**dict(NUMERICS, mass_scaling_ratio=1.5, mass_scaling_budget=0.005)), wall=False
    )
    assert capped.added_mass_fraction == pytest.approx(0.005, rel=1e-9)
    plain = Simulation(bar, Parameters(**NUMERICS), wall=False)
    lo, hi = plain.dt_critical, 1.5 * plain.dt_critical  # bisection on the added mass itself
    total = plain.lumped_mass.sum()
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if scaled_mass(plain, mid).sum() - total <= 0.005 * total else (lo, mid)
    assert capped.mass_scaling_target == pytest.approx(lo, rel=1e-9)
    assert budget_target(plain, 1.5 * plain.dt_critical, 0.9) == pytest.approx(1.5 * plain.dt_critical)
    assert plain.dt_critical < capped.dt_critical < free.dt_critical
    sphere = build_blocks(*sphere_mesh(0.01, target_tets=1500)[:2])
    a = Simulation(sphere, Parameters(**dict(NUMERICS, mass_scaling_ratio=1.2)))
    b = Simulation(sphere, Parameters(**dict(NUMERICS, mass_scaling_ratio=1.2, mass_scaling_budget=0.1)))
    assert a.added_mass_fraction < 0.1 and np.array_equal(a.mass, b.mass)


def test_mesh_optimisers_and_altitudes():
    pts, tets = box_mesh(1, 1, 1, 1e-3, 1e-3, 1e-3)
    alt = tet_altitudes(pts, tets)
    assert alt == pytest.approx(build_blocks(pts, tets).h_min, rel=1e-12)
    p0, t0, i0 = sphere_mesh(0.01, element_size=1.5e-3)
    p1, t1, i1 = sphere_mesh(0.01, element_size=1.5e-3, optimize="default")
    assert np.array_equal(p0, p1) and np.array_equal(t0, t1)
    _, _, i2 = sphere_mesh(0.01, element_size=1.5e-3, optimize="netgen")
    assert i2["optimize"] == "netgen" and i2["min_quality"] > i0["min_quality"]
    with pytest.raises(ValueError, match="optimize"):
        sphere_mesh(0.01, element_size=1.5e-3, optimize="best")


def test_inspect_reports_quality_altitude_and_steps(tmp_path, tiny_sphere):
    import xarray as xr

    from cdem.inspect import describe
    from cdem.mesh import write_mesh

    write_mesh(tmp_path / "m.nc", *tiny_sphere, {"optimize": "default"})
    text = describe(xr.load_dataset(tmp_path / "m.nc"), "m.nc")
    assert "smallest altitude (mm): min" in text and "critical step: bound" in text and "power" in text


def test_power_step_does_not_depend_on_the_cpus_blas_kernels(tmp_path):
    """The ``power`` step (the default) is the same bits with OpenBLAS forced to another
    CPU's kernels (OPENBLAS_CORETYPE): the Lanczos iteration uses no BLAS, LAPACK or
    ARPACK routine (ARPACK's Ritz value, used until 0.2.0, differed in its last bit on
    this mesh between the native and the Nehalem kernels).  Subprocesses, since OpenBLAS
    reads the variable at load."""
    code = (
        "import sys, numpy as np\n"
        "from cdem.mesh import sphere_mesh\n"
        "from cdem.sim.solver import Parameters, Simulation\n"
        "from cdem.sim.stable_step import max_frequency\n"
        "from cdem.sim.topology import build_blocks\n"
        "points, tets, _ = sphere_mesh(0.01, element_size=2.5e-3, optimize='default')\n"
        "sim = Simulation(build_blocks(points, tets), Parameters(time_step_method='power'), wall=True)\n"
        "r = max_frequency(sim)\n"
        "np.savez(sys.argv[1], dt=sim.dt, omega=r['omega_max'], mode=r['mode'])\n"
    )
    out = run_on_cores(code, tmp_path, variants=(("", "1"), ("Nehalem", "1"), ("", "2")))
    for key in (("Nehalem", "1"), ("", "2")):
        for name in ("dt", "omega", "mode"):
            np.testing.assert_array_equal(out["", "1"][name], out[key][name], err_msg=f"{name} {key}")


def test_power_step_on_a_long_regular_bar():
    """A bar of identical cells (the fragmentation benchmarks' mesh) has a dense band edge
    at the top of its spectrum, where the Lanczos iteration converges slowly (as 1/k²):
    it stops at the looser tolerance and still bounds ω_max² from above (reference: the
    dense eigenvalues of M^-1/2 K M^-1/2, K from the operator's columns)."""
    from cdem.sim.stable_step import StiffnessOperator

    points, tets = box_mesh(40, 1, 1, 40 * 0.4e-3, 0.4e-3, 0.4e-3)
    sim = Simulation(build_blocks(points, tets), Parameters(**NUMERICS), wall=False)
    r = max_frequency(sim, wall=False)
    assert r["iterations"] > 100  # measured 147: the loose tolerance was needed
    op, nn = StiffnessOperator(sim, wall=False), sim.mass.shape[0]
    inv = np.tile(1.0 / np.sqrt(sim.mass), 3)
    eye = np.eye(3 * nn)
    a = np.array([op(col.reshape(3, nn)).ravel() for col in eye]).T * np.outer(inv, inv)
    lam = np.linalg.eigvalsh(0.5 * (a + a.T))[-1]
    assert r["omega_max"] ** 2 >= lam * (1 - 1e-9)  # θ + residual: not below the exact one
    assert r["omega_max"] ** 2 == pytest.approx(lam, rel=1.1e-4)  # measured +7.1e-5 (Ritz value -2.3e-5)
