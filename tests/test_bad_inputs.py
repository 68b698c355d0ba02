"""Bad input through the CLI and the workflow.

Every case asserts (1) a non-zero exit, (2) a message that names the bad key or
file and says what is wrong, (3) that no file was created and that the files
already there (including a previous output) are byte-for-byte and mtime
unchanged.  All refusals must happen before any work: the config, the
velocity, the mesh and the output path are checked before the solver starts.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from cdem.cli import main
from cdem.mesh import read_mesh, sphere_mesh, write_mesh

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = shutil.which("snakemake")
TINY = ("--set", "mesh.element_size=4e-3", "--set", "scene.duration=1e-6")


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def mesh_arrays():
    points, tets, _ = sphere_mesh(0.010, element_size=4e-3)
    return points, tets


@pytest.fixture
def files(tmp_path, mesh_arrays):
    """A directory with a valid mesh, a few bad inputs and a previous output ``out.nc``."""
    points, tets = mesh_arrays
    d = tmp_path
    write_mesh(d / "mesh.nc", points, tets)

    inverted = tets.copy()
    inverted[5, [0, 1]] = inverted[5, [1, 0]]  # swap two nodes: negative volume
    write_mesh(d / "inverted.nc", points, inverted)

    degenerate = tets.copy()
    degenerate[3, 3] = degenerate[3, 2]  # a repeated node: zero volume
    write_mesh(d / "degenerate.nc", points, degenerate)

    ds = xr.load_dataset(d / "mesh.nc")
    ds.drop_vars("node_z").to_netcdf(d / "no_node_z.nc")
    run_like = ds.copy()
    run_like.attrs["cdem_kind"] = "run"
    run_like.to_netcdf(d / "run.nc")

    xr.Dataset({"temperature": ("x", np.arange(3.0))}, attrs={"title": "not cdem"}).to_netcdf(d / "foreign.nc")
    (d / "garbage.nc").write_bytes(np.random.default_rng(1).bytes(4096))
    (d / "empty.nc").write_bytes(b"")
    (d / "bad.yaml").write_text("material:\n  density: [3200\nscene: {}\n")
    (d / "list.yaml").write_text("- material\n- scene\n")
    (d / "negative_density.yaml").write_text("material:\n  density: -3200.0\n")
    (d / "out.nc").write_bytes(b"previous output, must survive a refused run\n")
    (d / "outdir").mkdir()
    return d


def snapshot(root):
    """{relative path: (bytes, mtime_ns)} of every file and directory under ``root`` (hidden ones too)."""
    out = {}
    for p in sorted(Path(root).rglob("*")):
        st = p.stat()
        out[p.relative_to(root).as_posix()] = (p.read_bytes() if p.is_file() else None, st.st_mtime_ns)
    return out


def cdem(capsys, *argv):
    """Run ``main(argv)`` in-process; return (exit code, stderr).  argparse errors count too."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    return rc, capsys.readouterr().err


def assert_refused(rc, err, command, *expected):
    assert rc == 2, err
    assert "Traceback" not in err, err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"cdem {command}: error: "), err
    for text in expected:
        assert text in line, f"{text!r} not in {line!r}"


# --------------------------------------------------------------------------- CLI cases

RUN = ("run", "--mesh", "{d}/mesh.nc", "--velocity", "50", "-o", "{d}/out.nc", "--quiet", *TINY)

CLI_CASES = {
    # config keys: typed, range-checked, unknown keys with a suggestion
    "unknown_key": (
        RUN + ("--set", "numerics.time_step_fator=0.5"),
        ["numerics.time_step_fator", "did you mean 'numerics.time_step_factor'"],
    ),
    "negative_density_in_file": (
        RUN + ("--config", "{d}/negative_density.yaml"),
        ["material.density", "-3200", "must be > 0"],
    ),
    "poisson_half": (
        RUN + ("--set", "material.poisson_ratio=0.5"),
        ["material.poisson_ratio", "must be < 0.5", "incompressible"],
    ),
    "time_step_factor_above_stability": (
        RUN + ("--set", "numerics.time_step_factor=1.5"),
        ["numerics.time_step_factor", "must be <= 1", "stability"],
    ),
    "time_step_factor_zero": (
        RUN + ("--set", "numerics.time_step_factor=0"),
        ["numerics.time_step_factor", "must be > 0"],
    ),
    "output_interval_above_duration": (
        RUN + ("--set", "scene.output_interval=2e-6"),
        ["scene.output_interval", "must be <=", "scene.duration"],
    ),
    "string_for_number": (RUN + ("--set", "material.density=abc"), ["material.density", "'abc'", "must be a number"]),
    "non_finite_number": (RUN + ("--set", "scene.duration=.inf"), ["scene.duration", "must be finite"]),
    "integer_key_float": (RUN + ("--set", "mesh.seed=1.5"), ["mesh.seed", "must be an integer"]),
    "malformed_set_no_equals": (
        RUN + ("--set", "material.density"),
        ["malformed override 'material.density'", "section.key=value"],
    ),
    "invalid_yaml": (RUN + ("--config", "{d}/bad.yaml"), ["bad.yaml", "invalid YAML", "line"]),
    "config_not_a_mapping": (RUN + ("--config", "{d}/list.yaml"), ["list.yaml", "must be a mapping"]),
    "missing_config": (RUN + ("--config", "{d}/nope.yaml"), ["nope.yaml", "not found"]),
    # command-line values
    "negative_velocity": (
        ("run", "--mesh", "{d}/mesh.nc", "--velocity", "-5", "-o", "{d}/out.nc", *TINY),
        ["--velocity -5", "must be a finite number > 0"],
    ),
    "zero_velocity": (
        ("run", "--mesh", "{d}/mesh.nc", "--velocity", "0", "-o", "{d}/out.nc", *TINY),
        ["--velocity 0", "> 0"],
    ),
    "velocity_not_a_number": (
        ("run", "--mesh", "{d}/mesh.nc", "--velocity", "fast", "-o", "{d}/out.nc"),
        ["--velocity", "invalid float value: 'fast'"],
    ),
    "zero_threads": (RUN + ("--threads", "0"), ["--threads 0", "must be >= 1"]),
    "output_is_a_directory": (
        ("run", "--mesh", "{d}/mesh.nc", "--velocity", "50", "-o", "{d}/outdir", *TINY),
        ["outdir", "is a directory"],
    ),
    "output_under_a_file": (
        ("run", "--mesh", "{d}/mesh.nc", "--velocity", "50", "-o", "{d}/mesh.nc/x.nc", *TINY),
        ["mesh.nc/x.nc", "is not a directory"],
    ),
    # mesh files
    "missing_mesh": (
        ("run", "--mesh", "{d}/nope.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["nope.nc", "no such mesh file"],
    ),
    "corrupt_mesh": (
        ("run", "--mesh", "{d}/garbage.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["garbage.nc", "not a readable netCDF file"],
    ),
    "empty_mesh_file": (
        ("run", "--mesh", "{d}/empty.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["empty.nc", "not a readable netCDF file"],
    ),
    "foreign_netcdf_as_mesh": (
        ("run", "--mesh", "{d}/foreign.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["foreign.nc", "not written by cdem"],
    ),
    "run_file_as_mesh": (
        ("run", "--mesh", "{d}/run.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["run.nc", "'run' dataset, expected 'mesh'"],
    ),
    "inverted_tet": (
        ("run", "--mesh", "{d}/inverted.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["inverted.nc", "1 tets have non-positive volume", "inverted", "tet 5"],
    ),
    "degenerate_tet": (
        ("run", "--mesh", "{d}/degenerate.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["degenerate.nc", "non-positive volume", "tet 3"],
    ),
    "mesh_missing_variable": (
        ("run", "--mesh", "{d}/no_node_z.nc", "--velocity", "50", "-o", "{d}/out.nc", *TINY),
        ["no_node_z.nc", "missing", "node_z"],
    ),
    # cdem mesh
    "mesh_negative_element_size": (
        ("mesh", "--set", "mesh.element_size=-1e-3", "-o", "{d}/new_mesh.nc"),
        ["mesh.element_size", "must be > 0"],
    ),
    "mesh_output_is_a_directory": (
        ("mesh", "--set", "mesh.element_size=4e-3", "-o", "{d}/outdir"),
        ["outdir", "is a directory"],
    ),
    # cdem fragments
    "fragments_of_a_mesh": (
        ("fragments", "{d}/mesh.nc", "-o", "{d}/out.nc"),
        ["mesh.nc", "'mesh' dataset, expected 'run'"],
    ),
    "fragments_of_a_missing_file": (("fragments", "{d}/nope.nc", "-o", "{d}/out.nc"), ["nope.nc", "no such file"]),
    "fragments_of_a_foreign_file": (
        ("fragments", "{d}/foreign.nc", "-o", "{d}/out.nc"),
        ["foreign.nc", "not written by cdem"],
    ),
    # cdem inspect, cdem summary
    "inspect_foreign_file": (("inspect", "{d}/foreign.nc"), ["foreign.nc", "not written by cdem"]),
    "inspect_corrupt_file": (("inspect", "{d}/garbage.nc"), ["garbage.nc", "not a readable netCDF file"]),
    "inspect_missing_file": (("inspect", "{d}/nope.nc"), ["nope.nc", "no such file"]),
    "summary_of_a_mesh": (
        ("summary", "--runs", "{d}/mesh.nc", "--fragments", "{d}/mesh.nc", "-o", "{d}/out.nc"),
        ["mesh.nc", "'mesh' dataset, expected 'run'"],
    ),
}


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_bad_input(case, files, capsys):
    argv, expected = CLI_CASES[case]
    argv = [a.format(d=files) for a in argv]
    before = snapshot(files)
    rc, err = cdem(capsys, *argv)
    assert_refused(rc, err, argv[0], *expected)
    assert snapshot(files) == before  # nothing created, the previous out.nc untouched


def test_cli_cases_are_many_and_distinct():
    assert len(CLI_CASES) >= 12
    assert len({tuple(argv) for argv, _ in CLI_CASES.values()}) == len(CLI_CASES)


def test_fragments_of_a_run_file_missing_a_variable(files, capsys):
    ds = xr.load_dataset(files / "run.nc")
    ds.attrs["config"] = "{}"
    ds.to_netcdf(files / "run_without_springs.nc")  # a 'run' lacking the spring variables
    before = snapshot(files)
    rc, err = cdem(capsys, "fragments", files / "run_without_springs.nc", "-o", files / "fragments.nc")
    assert_refused(rc, err, "fragments", "run_without_springs.nc", "lacks variable(s)", "spring_broken")
    assert snapshot(files) == before


def test_real_process_exit_code_and_previous_output_untouched(files):
    """Through a real ``cdem`` process: exit status 2, one clean line, out.nc unchanged."""
    out = files / "out.nc"
    before = snapshot(files)
    for extra, key in (
        (["--set", "numerics.time_step_factor=1.5"], "numerics.time_step_factor = 1.5"),
        (["--velocity", "-5"], "--velocity -5"),
    ):
        argv = ["run", "--mesh", files / "inverted.nc", "--velocity", "50", "-o", out, "--quiet", *TINY, *extra]
        proc = subprocess.run(
            [sys.executable, "-m", "cdem.cli", *map(str, argv)], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        assert proc.stderr.startswith("cdem run: error: "), proc.stderr
        assert key in proc.stderr  # names the bad key/option (the inverted mesh is not even read)
        assert proc.stdout == ""
    assert snapshot(files) == before


def test_validation_of_the_bad_mesh_fixtures_themselves(files):
    # the fixtures really are what they claim: the valid mesh reads, its broken copies do not
    read_mesh(files / "mesh.nc")
    for name in ("inverted.nc", "degenerate.nc", "no_node_z.nc"):
        with pytest.raises(ValueError, match=name):
            read_mesh(files / name)


# --------------------------------------------------------------------------- workflow cases

WORKFLOW_CASES = {
    "negative_velocity": (["--config", "scene={velocities: [50, -5]}"], ["scene.velocities[1]", "must be > 0"]),
    "zero_velocity": (["--config", "scene={velocities: [0]}"], ["scene.velocities[0]", "must be > 0"]),
    "unknown_key": (
        ["--config", "numerics={time_step_fator: 0.5}"],
        ["numerics.time_step_fator", "did you mean 'numerics.time_step_factor'"],
    ),
    "string_for_number": (["--config", "material={density: abc}"], ["material.density", "must be a number"]),
    "time_step_factor_zero": (
        ["--config", "numerics={time_step_factor: 0}"],
        ["numerics.time_step_factor", "must be > 0"],
    ),
    "poisson_half_in_file": (["--configfile", "{d}/poisson.yaml"], ["material.poisson_ratio", "must be < 0.5"]),
    "missing_configfile": (["--configfile", "{d}/nope.yaml"], ["nope.yaml"]),
}


@pytest.mark.skipif(SNAKEMAKE is None, reason="snakemake is not installed")
@pytest.mark.parametrize("case", sorted(WORKFLOW_CASES))
def test_workflow_bad_input_stops_before_any_job(case, tmp_path):
    args, expected = WORKFLOW_CASES[case]
    (tmp_path / "poisson.yaml").write_text("material:\n  poisson_ratio: 0.5\n")
    results = tmp_path / "results"
    # a previous study in the results directory must be left as it was
    (results / "runs").mkdir(parents=True)
    (results / "runs" / "v50.nc").write_bytes(b"previous run\n")
    before = snapshot(tmp_path)
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    # --config must come last: it takes several values
    config = ["--config"] + (args[1:] if args[0] == "--config" else [])
    other = args if args[0] != "--config" else []
    proc = subprocess.run(
        [SNAKEMAKE, "--cores", "1", *other, *config, f"workflow={{results: {results}}}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    for text in expected:
        assert text in out, out
    assert "rule " not in out and "localrule " not in out, out  # no job started
    assert snapshot(tmp_path) == before


def test_workflow_cases_are_distinct():
    assert len(WORKFLOW_CASES) >= 3
    assert len({tuple(a) for a, _ in WORKFLOW_CASES.values()}) == len(WORKFLOW_CASES)
