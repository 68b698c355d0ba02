"""Tests of cdem.config: defaults, YAML loading, overrides, validation messages."""

import copy
import json

import pytest

from cdem.config import DEFAULTS, SCHEMA_PATH, ConfigError, config_json, load_config, validate

# MODEL.md section 8, verbatim values.
MODEL_SECTION_8 = {
    "material": {
        "density": 3200.0,
        "youngs_modulus": 60.0e9,
        "poisson_ratio": 0.25,
        "cohesion": 36.0e6,
        "tensile_strength": 12.0e6,
        "friction_angle": 40.0,
        "dilation_angle": 10.0,
        "tensile_fracture_energy": 100.0,
        "shear_fracture_energy": 500.0,
        "rate_exponent_tensile": 0.3333,
        "rate_exponent_shear": 0.3333,
    },
    "scene": {
        "diameter": 0.010,
        "velocities": [25, 50, 75, 100, 125, 150],
        "duration": 150.67e-6,
        "output_interval": 0.5e-6,
        "wall_friction": 0.839,
    },
    "mesh": {"element_size": 0.6e-3, "target_tets": None, "seed": 0},
    "numerics": {
        "spring_stiffness_factor": 10.0,
        "time_step_factor": 0.9,
        "local_damping": 0.05,
        "fracture": True,
    },
}
EXTRA_NUMERICS = {
    "wall_stiffness_factor": 1.0,
    "rate_scaled_fracture_energy": False,
    "blowup_energy_factor": 10.0,
    "max_energy_residual": 0.05,
    "checkpoint_interval": 10.0e-6,
    "objective_stress": True,
    "time_step_method": "power",
    "mass_scaling_dt": None,
    "mass_scaling_ratio": 1.5,  # since 0.4.0 (docs/stable_step.md, Amendment 3)
    "mass_scaling_budget": 0.005,
    "fragment_rule": "two_of_three_broken",
    "strain_rate_measure": "face",
    "strain_rate_memory": "max",
    "strain_rate_length": None,  # the nonlocal measure's material length (candidate R1)
    "damping": "deformation",
}


def write(tmp_path, text, name="c.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_defaults_match_model_and_validate():
    expected = copy.deepcopy(MODEL_SECTION_8)
    expected["numerics"].update(EXTRA_NUMERICS)
    expected["scene"]["snapshot_times"] = []  # extra key: state snapshots
    expected["scene"]["impact_angle"] = 0.0  # extra key: oblique impact (docs/oblique.md)
    # extra keys: the early stop, off (docs/stop_when_settled.md)
    expected["scene"].update(stop_when_settled=False, settled_window=10.0e-6, settled_tolerance=1.0e-3)
    expected["numerics"]["spring_compliance_correction"] = False  # extra key, off (docs/spring_compliance.md)
    expected["numerics"]["strain_rate_jumps"] = True  # extra key: the non-local rate's interface share
    expected["mesh"]["optimize"] = "default"  # extra key: gmsh optimiser (docs/stable_step.md)
    expected["mesh"]["algorithm"] = "delaunay"  # extra keys: gmsh volume algorithm and topology seed
    expected["mesh"]["gmsh_seed"] = 0
    # extra keys: Weibull interface strengths, off (candidate R0 of docs/mesh_objective.md)
    expected["material"].update(weibull_modulus=None, weibull_reference_area=None, weibull_seed=0)
    # extra keys: the Tuler-Butcher onset, off (candidate R2)
    expected["material"].update(
        strength_onset="stress", tuler_butcher_exponent=2.0, tuler_butcher_reference_rate=1000.0
    )
    assert DEFAULTS == expected
    validate(DEFAULTS)
    assert load_config() == expected


def test_schema_defaults_equal_defaults():
    schema = json.loads(SCHEMA_PATH.read_text())
    assert schema["$schema"].startswith("http://json-schema.org/draft-07")
    for section, values in DEFAULTS.items():
        props = schema["properties"][section]["properties"]
        assert set(props) == set(values)
        for key, value in values.items():
            assert props[key]["default"] == value, (section, key)
            assert props[key]["description"]


def test_snakemake_validate_fills_defaults():
    utils = pytest.importorskip("snakemake.utils")
    cfg = {"scene": {"velocities": [100]}, "workflow": {"anything": [1, 2]}}
    utils.validate(cfg, str(SCHEMA_PATH))
    assert cfg["material"]["density"] == 3200.0
    assert cfg["numerics"]["fracture"] is True
    assert cfg["scene"]["duration"] == pytest.approx(150.67e-6)
    with pytest.raises(Exception):  # noqa: B017 (snakemake raises its own WorkflowError)
        utils.validate({"numerics": {"time_step_factor": 1.5}}, str(SCHEMA_PATH))


def test_empty_file_is_all_defaults(tmp_path):
    assert load_config(write(tmp_path, "")) == load_config()
    assert load_config(write(tmp_path, "# only a comment\n")) == load_config()


def test_file_merge_and_yaml_floats(tmp_path):
    path = write(tmp_path, "material:\n  youngs_modulus: 30.0e9\nscene:\n  velocities: [25, 50]\n  duration: 1e-5\n")
    cfg = load_config(path)
    assert cfg["material"]["youngs_modulus"] == 30.0e9  # not the string '30.0e9'
    assert cfg["material"]["density"] == 3200.0
    assert cfg["scene"]["velocities"] == [25.0, 50.0]
    assert all(isinstance(v, float) for v in cfg["scene"]["velocities"])
    assert cfg["scene"]["duration"] == 1e-5


def test_overrides_parse_values():
    cfg = load_config(
        overrides=[
            "numerics.fracture=false",
            "mesh.target_tets=2000",
            "scene.velocities=[100]",
            "material.density=2500",
            "workflow.label=test",
        ]
    )
    assert cfg["numerics"]["fracture"] is False
    assert cfg["mesh"]["target_tets"] == 2000
    assert cfg["scene"]["velocities"] == [100.0]
    assert cfg["material"]["density"] == 2500.0 and isinstance(cfg["material"]["density"], float)
    assert cfg["workflow"] == {"label": "test"}


def test_defaults_not_mutated(tmp_path):
    before = copy.deepcopy(DEFAULTS)
    cfg = load_config(write(tmp_path, "scene:\n  velocities: [10]\n"), ["numerics.fracture=false"])
    cfg["scene"]["velocities"].append(5)
    cfg["material"]["density"] = 1.0
    assert DEFAULTS == before


def test_config_json_canonical():
    a = load_config(overrides=["material.density=3200"])
    text = config_json(a)
    assert json.loads(text) == a
    assert text == config_json(json.loads(text))
    assert text.index('"material"') < text.index('"mesh"') < text.index('"numerics"')


@pytest.mark.parametrize(
    "override, match",
    [
        (
            "numerics.time_step_fator=0.5",
            r"unknown key 'numerics\.time_step_fator' \(did you mean 'numerics\.time_step_factor'\?\)",
        ),
        ("material.density=-1", r"material\.density = -1: must be > 0"),
        ("material.poisson_ratio=0.5", r"material\.poisson_ratio = 0\.5: must be < 0\.5"),
        (
            "numerics.time_step_factor=1.5",
            r"numerics\.time_step_factor = 1\.5: must be <= 1 \(the explicit scheme's stability limit",
        ),
        ("numerics.time_step_factor=0", r"numerics\.time_step_factor = 0: must be > 0"),
        ("scene.output_interval=1.0e-3", r"scene\.output_interval = 0\.001: must be <= scene\.duration"),
        ("scene.velocities=[]", r"scene\.velocities = \[\]: must be a non-empty list"),
        ("scene.velocities=[25, -50]", r"scene\.velocities\[1\] = -50: must be > 0"),
        ("material.youngs_modulus=high", r"material\.youngs_modulus = 'high': must be a number"),
        ("material.density=true", r"material\.density = true: must be a number"),
        ("numerics.fracture=1", r"numerics\.fracture = 1: must be a boolean"),
        ("mesh.target_tets=3", r"mesh\.target_tets = 3: must be >= 4"),
        ("mesh.seed=-1", r"mesh\.seed = -1: must be >= 0"),
        ("material.friction_angle=90", r"material\.friction_angle = 90: must be < 90"),
        ("numerics.local_damping=1", r"numerics\.local_damping = 1: must be < 1"),
        ("numerics.blowup_energy_factor=1", r"numerics\.blowup_energy_factor = 1: must be > 1"),
        ("material.density=.inf", r"material\.density = inf: must be finite"),
        ("materials.density=1", r"unknown key 'materials' \(did you mean 'material'\?\)"),
        ("density=1", r"malformed override 'density=1'"),
        ("material.density", r"malformed override 'material\.density'"),
    ],
)
def test_bad_overrides_name_the_key(override, match):
    with pytest.raises(ConfigError, match=match):
        load_config(overrides=[override])


def test_bad_value_in_file_names_key(tmp_path):
    with pytest.raises(ConfigError, match=r"scene\.diameter = 'ten': must be a number"):
        load_config(write(tmp_path, "scene:\n  diameter: ten\n"))
    with pytest.raises(ConfigError, match=r"scene = 5: must be a mapping"):
        load_config(write(tmp_path, "scene: 5\n"))


def test_bad_yaml_names_file_and_line(tmp_path):
    path = write(tmp_path, "material:\n  density: 3200\n  poisson_ratio: [0.25\nscene: {}\n")
    with pytest.raises(ConfigError, match=r"invalid YAML in .*c\.yaml at line \d+"):
        load_config(path)


def test_missing_file_names_file(tmp_path):
    with pytest.raises(ConfigError, match=r"config file not found: .*nope\.yaml"):
        load_config(tmp_path / "nope.yaml")


def test_top_level_not_a_mapping(tmp_path):
    with pytest.raises(ConfigError, match="mapping"):
        load_config(write(tmp_path, "- 1\n- 2\n"))


def test_several_errors_reported_together():
    with pytest.raises(ConfigError) as info:
        load_config(overrides=["material.density=-1", "scene.diameter=0"])
    assert "material.density" in str(info.value) and "scene.diameter" in str(info.value)
