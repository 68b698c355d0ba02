"""Oblique impact (``scene.impact_angle``, docs/oblique.md) against closed forms.

The sphere starts at velocity v (sin a, 0, -cos a): the tangential part along +x,
``impact_velocity`` the speed.  Checked here, on an 808-tet elastic sphere (fracture
off, no local damping) at 25 m/s, through :func:`cdem.sim.run.run_impact` (the config
key to the run dataset):

* a frictionless plane exerts no tangential force: the centre-of-mass velocity along x
  is kept to round-off, and the normal motion is the normal impact's at v cos a;
* Coulomb friction bounds the tangential impulse J_t (change of M v_x of the centre of
  mass) by mu times the normal impulse J_n at every output time, with equality when the
  sphere slides throughout (60 deg, mu = 0.2: tan 60 > (7/2) mu (1 + e) for a rigid sphere);
* the rebound spin follows the impulse balance of a rigid sphere, I omega = R |J_t|,
  I = (2/5) M R², to the tolerance a vibrating, lumped-mass CDEM sphere allows;
* angle 0 is bit-identical to a config without the key; the summary carries the angle
  and refuses to mix angles.
"""

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from cdem.config import ConfigError, load_config
from cdem.mesh import sphere_mesh
from cdem.post.summary import SummaryInputError, build_summary, node_masses, rigid_body_motion, summary_table
from cdem.sim.run import run_impact
from cdem.sim.solver import Parameters, impact_simulation

REPO = Path(__file__).resolve().parents[1]
RADIUS = 0.005  # m, the default sphere
SPEED = 25.0  # m/s: contact time ~16-19 us (Hertz), over before DURATION
DURATION = 22.0e-6  # s
INTERVAL = 0.5e-6  # s
# the numerics the closed forms are measured with, pinned (the defaults may change)
ELASTIC = [
    "numerics.time_step_method=power",
    "numerics.time_step_factor=0.9",
    "numerics.mass_scaling_ratio=null",  # the tolerances below were measured on the lumped masses
    "numerics.fracture=false",
    "numerics.local_damping=0.0",
]


@pytest.fixture(scope="module")
def sphere():
    points, tets, _ = sphere_mesh(0.01, element_size=1.5e-3)  # 808 tets
    return points, tets


def elastic_run(sphere, angle, friction, speed=SPEED, snapshots=False):
    cfg = load_config(
        None,
        ELASTIC
        + [
            f"scene.impact_angle={angle}",
            f"scene.wall_friction={friction}",
            f"scene.duration={DURATION!r}",
            f"scene.output_interval={INTERVAL!r}",
        ],
    )
    if snapshots:  # the node state at every output time
        cfg["scene"]["snapshot_times"] = [k * INTERVAL for k in range(1, int(round(DURATION / INTERVAL)) + 1)]
    return run_impact(cfg, *sphere, speed)


def impulses(ds):
    """(J_t, J_n) at every snapshot: M times the change of the centre-of-mass velocity."""
    m = node_masses(ds)
    v = ds["snapshot_node_velocity"].values  # (snapshot, node, xyz)
    dp = np.einsum("n,snk->sk", m, v - initial_velocity(ds))
    return dp[:, 0], dp[:, 2]


def initial_velocity(ds):
    a = math.radians(float(ds["impact_angle"]))
    return float(ds["impact_velocity"]) * np.array([math.sin(a), 0.0, -math.cos(a)])


def test_initial_velocity_and_range():
    points, tets, _ = sphere_mesh(0.01, element_size=3e-3)
    normal = impact_simulation(points, tets, Parameters(), 50.0)
    zero = impact_simulation(points, tets, Parameters(), 50.0, angle=0.0)
    # exactly (0, 0, -v) at 0: no -0.0, no cos(0) rounding
    assert np.array_equal(zero.v, normal.v) and not np.signbit(zero.v[:2]).any()
    assert (zero.v[2] == -50.0).all() and (zero.v[:2] == 0.0).all()
    oblique = impact_simulation(points, tets, Parameters(), 50.0, angle=30.0)
    np.testing.assert_allclose(oblique.v[:, 0], [25.0, 0.0, -50.0 * math.sqrt(3) / 2], rtol=1e-15)
    assert np.allclose(np.linalg.norm(oblique.v, axis=0), 50.0, rtol=1e-15)  # the speed is the impact velocity
    with pytest.raises(ValueError, match="impact_angle"):
        impact_simulation(points, tets, Parameters(), 50.0, angle=90.0)
    assert load_config(None)["scene"]["impact_angle"] == 0.0
    for bad in ("90", "-1", "120"):
        with pytest.raises(ConfigError, match="scene.impact_angle"):
            load_config(None, [f"scene.impact_angle={bad}"])


def test_angle_zero_is_bit_identical_to_no_key():
    points, tets, _ = sphere_mesh(0.01, element_size=3e-3)
    cfg = load_config(None, ["scene.duration=2.0e-6", "scene.output_interval=0.5e-6"] + ELASTIC[:2])
    assert cfg["scene"]["impact_angle"] == 0.0
    without = json.loads(json.dumps(cfg))
    del without["scene"]["impact_angle"]
    a = run_impact(cfg, points, tets, 100.0)
    b = run_impact(without, points, tets, 100.0)
    assert float(a["damage_degree"][-1]) > 0  # fracturing physics on, not a trivial run
    for name in a.data_vars:
        if name != "wall_time":
            assert np.array_equal(a[name].values, b[name].values, equal_nan=name == "settled_time"), name
    assert float(a["impact_angle"]) == 0.0 and a["impact_angle"].attrs["units"] == "degree"


def test_frictionless_plane_keeps_the_tangential_velocity(sphere):
    oblique = elastic_run(sphere, 30.0, 0.0)
    normal = elastic_run(sphere, 0.0, 0.0, speed=SPEED * math.cos(math.radians(30.0)))
    assert float(oblique["wall_force"][-1]) == 0.0 and float(oblique["wall_force"].max()) > 0  # bounced off
    assert float(oblique["impact_velocity"]) == SPEED and float(oblique["impact_angle"]) == 30.0
    mass, v_c, _ = rigid_body_motion(oblique)
    assert float(oblique["initial_kinetic_energy"]) == pytest.approx(0.5 * mass * SPEED**2, rel=1e-12)  # E0: the speed
    # tangential: exactly v sin a (measured |error| 0: no tangential force at all; tolerance: round-off)
    assert abs(v_c[0] - SPEED * 0.5) <= 1e-13 * SPEED
    # normal: the rebound of the normal impact at v cos a (measured 8.1e-15 relative: round-off of
    # the shifted x coordinates; tolerance 1.2e-14)
    _, v_n, _ = rigid_body_motion(normal)
    assert v_c[2] > 0.99 * SPEED * math.cos(math.radians(30.0))  # an elastic rebound
    assert v_c[2] == pytest.approx(v_n[2], rel=1.2e-14, abs=0)
    # and so is the whole kinetic-energy history, less the tangential part, to round-off of
    # the history's scale (measured 6.6e-15 of the normal impact's E0, 5.4e-13 relative at
    # the history's minimum, where the subtraction cancels; tolerance 1e-14 of E0)
    normal_ke = normal["kinetic_energy"].values
    np.testing.assert_allclose(
        oblique["kinetic_energy"] - 0.5 * mass * (SPEED * 0.5) ** 2, normal_ke, rtol=0, atol=1e-14 * normal_ke.max()
    )


@pytest.fixture(scope="module")
def sliding(sphere):
    return elastic_run(sphere, 60.0, 0.2, snapshots=True)


def test_sliding_bounce_takes_mu_times_the_normal_impulse(sliding):
    j_t, j_n = impulses(sliding)
    mu = 0.2
    assert j_n[-1] > 1.9 * node_masses(sliding).sum() * SPEED * 0.5  # an elastic bounce
    # never above Coulomb's bound (to round-off), at every output time
    assert np.all(-j_t <= mu * j_n * (1 + 1e-12) + 1e-15)
    # sliding throughout: equal at the end (measured -1.44e-4 relative; tolerance 2.2e-4)
    assert -j_t[-1] == pytest.approx(mu * j_n[-1], rel=2.2e-4)


def test_sticking_bounce_stays_below_the_coulomb_bound(sphere):
    """30 deg with the default mu = 0.839: the contact sticks, the elastic sphere's tangential
    compliance reverses the tangential impulse, and J_t stays well below mu J_n."""
    ds = elastic_run(sphere, 30.0, 0.839, snapshots=True)
    j_t, j_n = impulses(ds)
    assert np.all(-j_t <= 0.839 * j_n * (1 + 1e-12) + 1e-15)
    ratio = -j_t[j_n > 0] / (0.839 * j_n[j_n > 0])
    assert ratio.max() < 0.8  # measured 0.745 (0.743 at bound x 0.5): never sliding as a whole
    assert ratio[-1] < 0.058  # measured 0.038: the tangential impulse reversed during restitution


def test_rebound_spin_matches_the_rigid_impulse_balance(sliding):
    """I omega_y = R |J_t| with I = (2/5) M R²: measured omega_y = 0.966 x the rigid value
    (the lever arm and the shifted pressure give L_y = 1.024 R |J_t|, the lumped masses an
    inertia 1.060 x (2/5) M R²; the sphere vibrates after the bounce, which omega = I^-1 L of
    the nodes averages out).  Tolerance 5 %."""
    mass, v_c, omega = rigid_body_motion(sliding)
    j_t, _ = impulses(sliding)
    rigid = RADIUS * -j_t[-1] / (0.4 * mass * RADIUS**2)
    assert omega[1] > 0  # rolling forward, along +x
    assert omega[1] == pytest.approx(rigid, rel=0.05)
    # the final node state and the last snapshot agree (the helper of the summary)
    assert v_c[0] == pytest.approx(SPEED * math.sin(math.radians(60.0)) + j_t[-1] / mass, rel=1e-12)


def test_a_mass_scaled_run_keeps_the_momentum_of_the_masses_it_integrates(sphere):
    """At the default numerics (selective mass scaling adds 0.5 % of the mass to this
    mesh's smallest blocks) a frictionless plane still exerts no tangential force: the
    centre-of-mass velocity along x is kept to round-off when weighed by the masses the run
    integrated (its ``node_mass``), and E0 is half their sum times v².  Weighed by the
    physical lumped masses it is not (measured 2.1e-4 m/s off, 1.7e-5 of v sin a), which is
    why the run file stores them."""
    cfg = load_config(
        None,
        [item for item in ELASTIC if not item.startswith("numerics.mass_scaling")]
        + ["scene.impact_angle=30.0", "scene.wall_friction=0.0", f"scene.duration={DURATION!r}"],
    )
    assert cfg["numerics"]["mass_scaling_ratio"] == 1.5  # the default since 0.4.0
    run = run_impact(cfg, *sphere, SPEED)
    added = float(run["added_mass_fraction"])
    assert added > 0.004  # measured 0.0050: the budget's cap
    assert run["node_mass"].attrs["units"] == "kg"
    lumped = np.tile(json.loads(run.attrs["config"])["material"]["density"] * run["tet_volume"].values / 4.0, 4)
    assert (run["node_mass"].values >= lumped).all()
    assert run["node_mass"].values.sum() == pytest.approx(lumped.sum() * (1.0 + added), rel=1e-13)
    assert float(run["wall_force"].max()) > 0 and float(run["wall_force"][-1]) == 0.0  # bounced off
    mass, v_c, _ = rigid_body_motion(run)
    assert float(run["initial_kinetic_energy"]) == pytest.approx(0.5 * mass * SPEED**2, rel=1e-12)
    assert abs(v_c[0] - SPEED * 0.5) <= 1e-13 * SPEED  # measured 7.1e-15 m/s
    v_lumped = (lumped[:, None] * run["node_velocity"].values).sum(axis=0) / lumped.sum()
    assert abs(v_lumped[0] - SPEED * 0.5) > 1e-6 * SPEED  # the physical masses' momentum is not the one kept
    # a file without node_mass (written before 0.4.1) falls back to the lumped masses
    np.testing.assert_array_equal(node_masses(run.drop_vars("node_mass")), lumped)


def test_rigid_body_motion_does_not_depend_on_the_blas_threads(tmp_path):
    """The centre-of-mass velocity and spin of 80,000 tets' nodes are the same bits with 1
    and 4 BLAS threads (a `mass @ v` through BLAS splits its sum by thread count and
    changed the last bits).  Subprocesses: OpenBLAS reads its thread count at load."""
    import os
    import sys

    rng = np.random.default_rng(3)
    n_tets = 80_000
    ds = xr.Dataset(
        {
            "node_position": (("node", "xyz"), rng.normal(size=(4 * n_tets, 3)) * 5e-3),
            "node_velocity": (("node", "xyz"), rng.normal(size=(4 * n_tets, 3)) * 30.0),
            "tet_volume": (("tet",), rng.uniform(1e-12, 3e-12, n_tets)),
        },
        attrs={"config": json.dumps({"material": {"density": 3200.0}})},
    )
    path = tmp_path / "state.nc"
    ds.to_netcdf(path)
    code = (
        "import sys, xarray as xr\n"
        "from cdem.post.summary import rigid_body_motion\n"
        "mass, v_c, omega = rigid_body_motion(xr.load_dataset(sys.argv[1]))\n"
        "print(mass.hex(), *(float(c).hex() for c in (*v_c, *omega)))\n"
    )
    out = []
    for threads in ("1", "4"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads)
        out.append(
            subprocess.run(
                [sys.executable, "-c", code, str(path)], env=env, capture_output=True, text=True, check=True
            ).stdout
        )
    assert out[0] == out[1] and len(out[0].split()) == 7


def _study(tmp_path, name, angles):
    from cdem.api import fragments_file, make_mesh, simulate_file

    cfg = load_config(None, ["mesh.element_size=3e-3", "scene.duration=1.0e-6", "scene.output_interval=0.5e-6"])
    mesh = tmp_path / "mesh.nc"
    if not mesh.exists():
        make_mesh(cfg, mesh)
    runs, frags = [], []
    for k, angle in enumerate(angles):
        cfg["scene"]["impact_angle"] = float(angle)
        run, frag = tmp_path / f"{name}_r{k}.nc", tmp_path / f"{name}_f{k}.nc"
        simulate_file(cfg, mesh, 50.0 + 50.0 * k, run, progress=False)
        fragments_file(run, frag)
        runs.append(run)
        frags.append(frag)
    return runs, frags


def test_summary_carries_the_angle_and_refuses_mixed_angles(tmp_path):
    summary = build_summary(*_study(tmp_path, "oblique", [30.0, 30.0]))
    assert float(summary["impact_angle"]) == 30.0 and summary["impact_angle"].attrs["units"] == "degree"
    assert "30 deg" in summary.attrs["title"]
    for name in ("center_of_mass_velocity_x", "center_of_mass_velocity_z", "angular_velocity_y"):
        assert summary[name].attrs["units"] and summary[name].attrs["long_name"]
    # 1 us in: still in contact, the tangential velocity barely touched
    np.testing.assert_allclose(summary["center_of_mass_velocity_x"], [25.0, 50.0], rtol=0.05)
    assert (summary_table(summary)["impact angle (deg)"] == 30.0).all()
    with pytest.raises(SummaryInputError, match="impact angle 60 deg.*scene.impact_angle"):
        build_summary(*_study(tmp_path, "mixed", [30.0, 60.0]))


SNAKEMAKE = shutil.which("snakemake")


@pytest.mark.skipif(SNAKEMAKE is None, reason="snakemake is not installed")
def test_oblique_target_dry_run(tmp_path):
    proc = subprocess.run(
        [SNAKEMAKE, "-n", "oblique", "--config", f"workflow={{results: {tmp_path / 'results'}}}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    for rule, count in (("oblique_simulate", 12), ("oblique_fragments", 12), ("oblique_summary", 2)):
        assert f"{rule}" in out and any(line.split() == [rule, str(count)] for line in out.splitlines()), (
            rule,
            out[-3000:],
        )
    for angle in ("a30", "a60"):
        assert f"oblique/{angle}/figures/fig07_d50.png" in out and f"oblique/{angle}/summary.nc" in out


def test_the_oblique_config_is_checked_before_any_work(tmp_path):
    """config/oblique.yaml against its JSON Schema (src/cdem/studies/oblique.schema.json) and
    the study it extends: each bad file refused with its key named."""
    from cdem.studies.ensemble import EnsembleInputError
    from cdem.studies.oblique import load_oblique_config

    study = [25.0, 50.0, 150.0]
    path = tmp_path / "oblique.yaml"
    ok = load_oblique_config(Path(__file__).resolve().parents[1] / "config" / "oblique.yaml", study)
    assert ok["angles"] == {"30": 30.0, "60": 60.0} and ok["velocities"] == study
    for text, words in [
        ("angles: [0]\n", "angles"),  # the normal impact is the study itself
        ("angles: [90]\n", "angles"),
        ("angles: [30, 30.0]\n", "repeat"),
        ("angel: [30]\n", "angel"),
        ("velocities: [33]\n", "not in the study"),
        ("set: {mesh.seed: 3}\n", "mesh.seed"),
        ("set: {scene.impact_angle: 10}\n", "impact_angle"),
        ("set: {numerics.local_damping: 7}\n", "local_damping"),
    ]:
        path.write_text(text)
        with pytest.raises(EnsembleInputError, match=words):
            load_oblique_config(path, study)
