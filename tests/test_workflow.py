"""The Snakemake workflow: dry run, lint, config validation, rerun triggers, end to end."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = shutil.which("snakemake")
pytestmark = pytest.mark.skipif(SNAKEMAKE is None, reason="snakemake is not installed")

FIGURES = (
    "fig06_grading",
    "fig07_d50",
    "fig08_fracture_degree",
    "fig09_damage_degree",
    "fig10_degrees_vs_velocity",
    "fig11_damage_factors",
    "fig12_energy",
)


def snakemake(*args, timeout=120, check=True):
    """Run the snakemake CLI in the repository root; return the completed process."""
    proc = subprocess.run([SNAKEMAKE, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        pytest.fail(
            f"snakemake {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
        )
    return proc


def results_config(path):
    return f"workflow={{results: {path}}}"


def job_counts(output):
    """{rule: count} from the 'Job stats' table of a (dry) run."""
    counts = {}
    table = output.split("Job stats:", 1)[1] if "Job stats:" in output else ""
    for line in table.splitlines()[3:]:
        m = re.match(r"^(\w+)\s+(\d+)$", line.strip())
        if not m:
            break
        counts[m.group(1)] = int(m.group(2))
    counts.pop("total", None)
    return counts


def test_dry_run_default_config(tmp_path):
    proc = snakemake("-n", "--config", results_config(tmp_path / "results"))
    out = proc.stdout + proc.stderr
    counts = job_counts(out)
    assert counts["simulate"] == 6, out
    assert counts["fragments"] == 6
    for rule in ("warm_numba", "mesh", "summary", "figures", "all"):
        assert counts[rule] == 1, rule
    for v in ("25", "50", "75", "100", "125", "150"):
        assert f"runs/v{v}.nc" in out
    assert not (tmp_path / "results").exists()


def test_dry_run_paper_config(tmp_path):
    proc = snakemake("-n", "--configfile", "config/paper.yaml", "--config", results_config(tmp_path / "results"))
    assert job_counts(proc.stdout + proc.stderr)["simulate"] == 6


def test_a_run_with_a_checkpoint_is_resumed_before_fresh_runs(tmp_path):
    """A run an earlier session stopped (its `.v100.nc.checkpoint.npz` is there) gets the
    resume priority; fresh runs keep priority 0, below it."""
    runs = tmp_path / "results" / "runs"
    runs.mkdir(parents=True)
    (runs / ".v100.nc.checkpoint.npz").write_bytes(b"")
    out = snakemake("-n", "--config", results_config(tmp_path / "results")).stdout
    priority = {}
    for block in out.split("\nrule simulate:")[1:]:
        block = block.split("\n\n", 1)[0]
        velocity = re.search(r"runs/v(\d+)\.nc", block).group(1)
        m = re.search(r"priority: (\d+)", block)
        priority[velocity] = int(m.group(1)) if m else 0
    assert priority == {"25": 0, "50": 0, "75": 0, "100": 10, "125": 0, "150": 0}, out


def test_lint():
    proc = snakemake("--lint", check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "good condition" in out


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("numerics={time_step_factor: 2}", "numerics.time_step_factor"),
        ("material={poisson_ratio: 0.5}", "material.poisson_ratio"),
        ("numerics={time_step_factr: 0.5}", "numerics.time_step_factr"),
        ("scene={velocities: [50, -1]}", "scene.velocities[1]"),
        ("scene={duration: 1.0e-6, output_interval: 2.0e-6}", "scene.output_interval"),
        ("mesh={seed: 1.5}", "mesh.seed"),
        ("workflow={threads_per_run: 0}", "threads_per_run"),
        ("workflow={result: out}", "result"),
    ],
)
def test_bad_config_value_stops_before_any_job(tmp_path, override, key):
    results = tmp_path / "results"
    proc = snakemake("--cores", "1", "--config", override, results_config(results), check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    assert key in out, out
    assert not results.exists()  # no job ran


def test_bad_config_file_names_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("mesh:\n  element_size: -0.001\n")
    results = tmp_path / "results"
    proc = snakemake("--cores", "1", "--configfile", str(bad), "--config", results_config(results), check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "mesh.element_size" in out, out
    assert not results.exists()


def test_numbers_from_the_command_line_and_yaml12_floats(tmp_path):
    # --config nests values as strings and YAML 1.1 reads 60.0e9 as a string;
    # the workflow reads both as numbers, like cdem does: the run config it
    # writes (the only job asked for) carries them as numbers of the right type.
    import yaml

    results = tmp_path / "results"
    snakemake(
        str(results / "config" / "v100.yaml"),
        "--cores",
        "1",
        "--config",
        "material={youngs_modulus: 60.0e9, density: 2700}",
        "numerics={time_step_factor: 0.7, fracture: false}",
        results_config(results),
    )
    cfg = yaml.safe_load((results / "config" / "v100.yaml").read_text())
    assert isinstance(cfg["material"]["youngs_modulus"], float)
    assert cfg["material"]["youngs_modulus"] == 60.0e9
    assert cfg["material"]["density"] == 2700
    assert cfg["numerics"]["time_step_factor"] == 0.7
    assert cfg["numerics"]["fracture"] is False
    assert cfg["scene"]["velocities"] == [100.0]


def test_velocity_labels(tmp_path):
    proc = snakemake("-n", "--config", "scene={velocities: [62.5, 100.0, 25]}", results_config(tmp_path / "results"))
    out = proc.stdout + proc.stderr
    assert "runs/v62.5.nc" in out and "runs/v100.nc" in out and "runs/v25.nc" in out
    assert "v100.0" not in out
    proc = snakemake(
        "-n", "--config", "scene={velocities: [100, 100.0]}", results_config(tmp_path / "results"), check=False
    )
    assert proc.returncode != 0
    assert "scene.velocities" in proc.stdout + proc.stderr


# ---------------------------------------------------------------------------
# End to end on .test/config/config.yaml (tiny mesh, 2 velocities, 3 us).
# ---------------------------------------------------------------------------
RUN_VARIABLES = {
    "kinetic_energy": "J",
    "kinetic_energy_block": "J",
    "element_strain_energy": "J",
    "spring_strain_energy": "J",
    "spring_fracture_energy": "J",
    "friction_energy": "J",
    "damping_energy": "J",
    "wall_strain_energy": "J",
    "wall_friction_energy": "J",
    "energy_residual": "J",
    "fracture_degree": "1",
    "damage_degree": "1",
    "wall_force": "N",
    "initial_kinetic_energy": "J",
    "impact_velocity": "m s-1",
    "time_step": "s",
    "wall_time": "s",
}
FRAGMENT_VARIABLES = {
    "fragment_mass": "kg",
    "fragment_equivalent_diameter": "m",
    "fragment_sieve_size": "m",
    "grading_size": "m",
    "grading_passing": "1",
    "d50": "m",
    "d50_sieve": "m",
    "fragment_count": "1",
    "largest_fragment_mass_fraction": "1",
    "mean_tensile_damage": "1",
    "mean_shear_damage": "1",
    "impact_velocity": "m s-1",
}
SUMMARY_VARIABLES = {
    "d50": "m",
    "d50_sieve": "m",
    "fracture_degree": "1",
    "damage_degree": "1",
    "mean_tensile_damage": "1",
    "mean_shear_damage": "1",
    "fragment_count": "1",
    "largest_fragment_mass_fraction": "1",
    "max_abs_energy_residual_fraction": "1",
    "wall_time": "s",
    "n_tets": "1",
    "n_steps": "1",
    "time_step": "s",
    "paper_d50": "m",
    **{
        f"{name}_fraction": "1"
        for name in RUN_VARIABLES
        if name.endswith("_energy") and name not in ("initial_kinetic_energy",)
    },
    "kinetic_energy_block_fraction": "1",
}


def _check_provenance(ds, kind):
    assert ds.attrs["cdem_kind"] == kind
    assert ds.attrs["cdem_version"]
    assert ds.attrs["git_commit"]
    return json.loads(ds.attrs["config"])


def _check_units(ds, expected, path):
    for name, units in expected.items():
        assert name in ds.variables, f"{path}: no {name}"
        assert ds[name].attrs.get("units") == units, f"{path}: {name} units"
        assert ds[name].attrs.get("long_name"), f"{path}: {name} long_name"


@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    pytest.importorskip("cdem.sim.solver", reason="the solver (cdem.sim.solver) is not there yet")
    pytest.importorskip("cdem.cli", reason="the cdem CLI (cdem.cli) is not there yet")
    if shutil.which("cdem") is None:
        pytest.skip("the cdem console script is not installed (pip install -e .)")
    results = tmp_path_factory.mktemp("e2e") / "results"
    args = ("--configfile", ".test/config/config.yaml", "--config", results_config(results))
    proc = snakemake("--cores", "2", *args, timeout=300)
    return results, args, proc


def test_end_to_end_outputs(e2e):
    from cdem.io import open_cdem_dataset

    results, _, _ = e2e
    mesh = open_cdem_dataset(results / "mesh" / "mesh.nc", "mesh")
    cfg = _check_provenance(mesh, "mesh")
    assert cfg["mesh"]["element_size"] == 0.003

    for v in (50, 150):
        run = open_cdem_dataset(results / "runs" / f"v{v}.nc", "run")
        cfg = _check_provenance(run, "run")
        assert cfg["scene"]["velocities"] == [float(v)]
        assert cfg["scene"]["duration"] == 3.0e-6
        _check_units(run, RUN_VARIABLES, f"runs/v{v}.nc")
        assert run["time"].attrs["units"] == "s"
        assert float(run["impact_velocity"]) == v
        assert float(run["time"][-1]) == pytest.approx(3.0e-6, rel=0.02)

        frag = open_cdem_dataset(results / "fragments" / f"v{v}.nc", "fragments")
        _check_provenance(frag, "fragments")
        _check_units(frag, FRAGMENT_VARIABLES, f"fragments/v{v}.nc")
        assert float(frag["impact_velocity"]) == v

    # physics of the tiny study: energy conserved in every run, more fracture at 150 m/s.
    # Measured (.test/config/config.yaml on the shipped defaults, which this end-to-end test does
    # not pin, so the bound is issue 18's 0.5 %, not 1.5x the measured value): residual
    # 1.8e-4 (50 m/s) and 1.9e-4 (150 m/s) of E0; D_f(3 µs) = 0.020 and 0.074 (2026-12-25, the
    # defaults of 0.4.1; the S2 winner's defaults gave 6.0e-5, 7.5e-5, 0.020, 0.079 and the
    # former defaults 2.6e-4, 3.2e-4, 0.032, 0.177).
    degrees = {}
    for v in (50, 150):
        run = open_cdem_dataset(results / "runs" / f"v{v}.nc", "run")
        e0 = float(run["initial_kinetic_energy"])
        assert e0 > 0.0
        assert float(abs(run["energy_residual"]).max()) < 0.005 * e0, f"v{v}: energy residual"
        degrees[v] = float(run["fracture_degree"][-1])
    assert degrees[150] > degrees[50], degrees  # D_f rises with velocity

    summary = open_cdem_dataset(results / "summary.nc", "summary")
    cfg = _check_provenance(summary, "summary")
    assert cfg["scene"]["velocities"] == [50.0, 150.0]
    assert list(summary["impact_velocity"].values) == [50.0, 150.0]
    assert summary["impact_velocity"].attrs["units"] == "m s-1"
    _check_units(summary, SUMMARY_VARIABLES, "summary.nc")

    for name in FIGURES:
        for ext, magic in (("png", b"\x89PNG"), ("pdf", b"%PDF")):
            path = results / "figures" / f"{name}.{ext}"
            assert path.read_bytes().startswith(magic), path
            assert path.stat().st_size > 5000, path

    assert (results / "config.resolved.yaml").is_file()
    for rule in ("mesh", "warm_numba", "summary", "figures", "simulate/v50", "fragments/v150"):
        assert (results / "logs" / f"{rule}.log").is_file(), rule
        assert (results / "benchmarks" / f"{rule}.tsv").is_file(), rule
    assert "wrote" in (results / "logs" / "simulate" / "v150.log").read_text()


def test_end_to_end_rerun_triggers(e2e):
    results, args, _ = e2e
    # Nothing changed: nothing to do (the params are stable between invocations).
    # (Fails also if the cdem sources are edited while the test runs: code params.)
    proc = snakemake("-n", *args)
    out = proc.stdout + proc.stderr
    assert "Nothing to be done" in out, out[-3000:]
    # A new velocity runs only itself (and the summary, figures and study record).
    config = (*args[:3], "scene={velocities: [50, 100, 150]}", *args[3:])
    proc = snakemake("-n", *config)
    counts = job_counts(proc.stdout + proc.stderr)
    assert counts.get("simulate") == 1 and "mesh" not in counts, counts
    assert "runs/v100.nc" in proc.stdout + proc.stderr
    # A physics parameter reruns every simulation.
    config = (*args[:3], "numerics={local_damping: 0.02}", *args[3:])
    counts = job_counts(snakemake("-n", *config).stdout)
    assert counts.get("simulate") == 2 and counts.get("figures") == 1, counts


def test_every_output_opens_with_plain_xarray(e2e):
    """Datasets tools read without help: plain xr.open_dataset (default time and timedelta
    decoding) opens every netCDF output; every variable has CF units and a long_name;
    time is in seconds without a calendar standard_name; flags carry their meanings."""
    import warnings

    import xarray as xr

    results, _, _ = e2e
    paths = sorted(results.rglob("*.nc"))
    assert len(paths) >= 6
    for path in paths:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no decoding warnings either
            ds = xr.open_dataset(path)
        with ds:
            assert ds.attrs.get("cdem_version") and ds.attrs.get("git_commit"), path
            for name, var in ds.variables.items():
                if name == "mesh" or var.dtype.kind in "OSU":  # UGRID dummy, strings
                    continue
                assert "units" in var.attrs, f"{path}: {name} has no units"
                assert var.attrs.get("long_name"), f"{path}: {name} has no long_name"
                assert var.attrs.get("standard_name") not in ("time", "speed"), f"{path}: {name}"
            if "time" in ds.variables:
                assert ds["time"].dtype.kind == "f" and ds["time"].attrs["units"] == "s", path
            if "spring_broken" in ds.variables:
                assert ds["spring_broken"].attrs["flag_meanings"] == "intact broken", path


def test_end_to_end_figures_3d_and_report(e2e, tmp_path):
    results, args, _ = e2e
    for name in ("fig04_fragments", "fig05_damage"):
        for suffix in ("", "_v50", "_v150"):
            path = results / "figures" / f"{name}{suffix}.png"
            assert path.read_bytes().startswith(b"\x89PNG") and path.stat().st_size > 5000, path
    assert "impact velocity (m/s)" in (results / "summary.csv").read_text().splitlines()[0]
    report = tmp_path / "report.html"
    snakemake(*args, "--report", str(report), timeout=120)
    text = report.read_text(errors="replace")
    assert report.stat().st_size > 100_000
    for caption in ("Fig. 4", "Fig. 5", "Fig. 6", "Fig. 12", "run table"):
        assert caption in text, caption
    assert "this study: 50, 150 m/s" in text  # the workflow's description reads the config
