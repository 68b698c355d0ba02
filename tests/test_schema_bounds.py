"""Every bound of the config schema, and of the nine study schemas, has a bad-input test at its edge.

The table below states each bounded key's physical range on its own, with the reason, so
that loosening a bound in the schema (say ``spring_stiffness_factor`` from > 0 to ≥ 0)
fails here and not only in the generated docs: the refused edge must be refused with the
key named, the accepted edge (or a value just inside an open one) accepted.  A bounded
key of the schema missing from the table fails too.
"""

import json
import math
from importlib.resources import files
from pathlib import Path

import pytest

from cdem.config import ConfigError, load_config

REPO = Path(__file__).resolve().parents[1]

# key: (low, low included, high, high included, why); None = no bound on that side
BOUNDS = {
    "material.density": (0, False, None, None, "a mass needs a positive density"),
    "material.youngs_modulus": (0, False, None, None, "a solid has a positive stiffness"),
    "material.poisson_ratio": (0, True, 0.5, False, "0.5 is incompressible: the bulk modulus is infinite"),
    "material.cohesion": (0, True, None, None, "a strength is not negative"),
    "material.tensile_strength": (0, True, None, None, "a strength is not negative"),
    "material.friction_angle": (0, True, 90, False, "tan 90 deg is infinite"),
    "material.dilation_angle": (0, True, 90, False, "tan 90 deg is infinite"),
    "material.tensile_fracture_energy": (0, True, None, None, "0 is perfectly brittle; an energy is not negative"),
    "material.shear_fracture_energy": (0, True, None, None, "0 is perfectly brittle; an energy is not negative"),
    "material.rate_exponent_tensile": (0, True, None, None, "a rate cannot weaken the material in eq. 5"),
    "material.rate_exponent_shear": (0, True, None, None, "a rate cannot weaken the material in eq. 5"),
    "material.weibull_modulus": (0, False, None, None, "the exponent 1/m"),
    "material.weibull_reference_area": (0, False, None, None, "the ratio A_ref / A_f"),
    "material.weibull_seed": (0, True, None, None, "numpy's seeds are non-negative"),
    "material.tuler_butcher_exponent": (0, False, None, None, "the onset exponent 1/(lambda + 1) needs lambda > 0"),
    "material.tuler_butcher_reference_rate": (0, False, None, None, "K divides by the rate"),
    "scene.diameter": (0, False, None, None, "a sphere has a positive size"),
    "scene.duration": (0, False, None, None, "a run lasts"),
    "scene.output_interval": (0, False, None, None, "a sampling interval is positive"),
    "scene.wall_friction": (0, True, None, None, "a friction coefficient is not negative"),
    "scene.impact_angle": (0, True, 90, False, "at 90 deg the sphere never reaches the plane"),
    "scene.settled_window": (0, False, None, None, "a window has a length"),
    "scene.settled_tolerance": (0, False, 1, False, "a relative change of the kinetic energy"),
    "mesh.element_size": (0, False, None, None, "an element has a size"),
    "mesh.target_tets": (4, True, None, None, "fewer than 4 tets cannot be meshed into a sphere"),
    "mesh.seed": (0, True, None, None, "numpy's seeds are non-negative"),
    "mesh.gmsh_seed": (0, True, 2147483646, True, "gmsh's RandomSeed = 1 + gmsh_seed is an int"),
    "numerics.spring_stiffness_factor": (0, False, None, None, "alpha = 0 is no spring: the blocks fall apart"),
    "numerics.time_step_factor": (0, False, 1, True, "above 1 the explicit scheme is unstable"),
    "numerics.local_damping": (0, True, 1, False, "c_d = 1 cancels the whole unbalanced force"),
    "numerics.wall_stiffness_factor": (0, False, None, None, "a penalty has a stiffness"),
    "numerics.blowup_energy_factor": (1, False, None, None, "below 1 every run would count as diverged"),
    "numerics.max_energy_residual": (0, False, None, None, "a tolerance is positive"),
    "numerics.checkpoint_interval": (0, False, None, None, "an interval is positive (null: off)"),
    "numerics.mass_scaling_dt": (0, False, None, None, "a target step is positive"),
    "numerics.mass_scaling_ratio": (1, True, None, None, "below 1 it would remove mass"),
    "numerics.mass_scaling_budget": (0, False, 0.1, True, "a budget is positive; above 10 % it is no longer selective"),
    "numerics.strain_rate_length": (0, False, None, None, "a material length is positive"),
}
# keys whose value must be an integer
INTEGERS = {"material.weibull_seed", "mesh.target_tets", "mesh.seed", "mesh.gmsh_seed"}
# what a value of a key needs besides to be accepted (cross-key rules)
COMPANIONS = {
    "scene.output_interval": lambda v: [f"scene.duration={max(v, 1e-6)!r}"],
    "scene.duration": lambda v: [f"scene.output_interval={min(v, 5e-7)!r}"],
    "numerics.strain_rate_length": lambda v: [],
}


def _schema_bounds():
    schema = json.loads(files("cdem").joinpath("config.schema.json").read_text())
    out = {}
    for section, spec in schema["properties"].items():
        for key, prop in spec.get("properties", {}).items():
            if any(b in prop for b in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum")):
                out[f"{section}.{key}"] = prop
    return out


def test_the_table_covers_every_bounded_key_and_agrees_with_the_schema():
    schema = _schema_bounds()
    assert set(schema) == set(BOUNDS), sorted(set(schema) ^ set(BOUNDS))
    for key, (lo, lo_in, hi, hi_in, _) in BOUNDS.items():
        prop = schema[key]
        assert prop.get("minimum" if lo_in else "exclusiveMinimum") == lo, key
        if hi is not None:
            assert prop.get("maximum" if hi_in else "exclusiveMaximum") == hi, key


def _just_inside(edge, upwards, integer):
    if integer:
        return edge + (1 if upwards else -1)
    step = max(abs(edge) * 1e-6, 1e-9)
    return edge + step if upwards else edge - step


CASES = []
for _key, (_lo, _lo_in, _hi, _hi_in, _why) in BOUNDS.items():
    integer = _key in INTEGERS
    if _lo is not None:
        bad = _lo if not _lo_in else _just_inside(_lo, False, integer)
        good = _lo if _lo_in else _just_inside(_lo, True, integer)
        CASES.append(pytest.param(_key, bad, good, id=f"{_key}-low"))
    if _hi is not None:
        bad = _hi if not _hi_in else _just_inside(_hi, True, integer)
        good = _hi if _hi_in else _just_inside(_hi, False, integer)
        CASES.append(pytest.param(_key, bad, good, id=f"{_key}-high"))


@pytest.mark.parametrize("key, bad, good", CASES)
def test_the_edge_of_every_bound(key, bad, good):
    extra = COMPANIONS.get(key, lambda v: [])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(None, [f"{key}={bad!r}", *extra(bad)])
    cfg = load_config(None, [f"{key}={good!r}", *extra(good)])
    section, name = key.split(".")
    assert math.isclose(cfg[section][name], good)


@pytest.mark.parametrize(
    "key, bad, good",
    [("scene.velocities", "[50, 0]", "[50, 1e-3]"), ("scene.snapshot_times", "[-1e-9]", "[0.0]")],
)
def test_the_edge_of_the_list_items(key, bad, good):
    """scene.velocities > 0 (an impact moves), snapshot times >= 0 (not before contact)."""
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(None, [f"{key}={bad}"])
    load_config(None, [f"{key}={good}"])


# ---------------------------------------------------------------- the study configs' bounds
STUDY_SCHEMAS = sorted(p.name for p in files("cdem.studies").iterdir() if p.name.endswith(".schema.json"))
BOUND_KEYS = ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum")


def _bounds(schema, path=(), kinds=BOUND_KEYS):
    """Every (path, keyword, bound, integer) of a bound of ``kinds`` in a JSON schema; "[]"
    in a path stands for an array's items, "{}" for a map's values."""
    if not isinstance(schema, dict):
        return
    for kw in kinds:
        if kw in schema and not isinstance(schema[kw], bool):
            yield path, kw, schema[kw], schema.get("type") == "integer"
    for key, sub in schema.get("properties", {}).items():
        yield from _bounds(sub, (*path, key), kinds)
    if isinstance(schema.get("items"), dict):
        yield from _bounds(schema["items"], (*path, "[]"), kinds)
    if isinstance(schema.get("additionalProperties"), dict):
        yield from _bounds(schema["additionalProperties"], (*path, "{}"), kinds)
    for kw in ("anyOf", "oneOf", "allOf"):
        for sub in schema.get(kw, []):
            yield from _bounds(sub, path, kinds)


def _place(data, path):
    """The container and key at ``path`` in the shipped config (an array's first item, a
    map's first entry, a missing leaf added under an existing parent); None where the
    config has no such place."""
    node = data
    for i, key in enumerate(path):
        last = i == len(path) - 1
        if key in ("[]", "{}"):
            if not node:
                return None
            key = 0 if key == "[]" else next(iter(node))
        elif not isinstance(node, dict):
            return None
        if last:
            return node, key
        if isinstance(node, dict) and key not in node:
            return None
        node = node[key]
    return None


#: the shipped configs of each study schema
STUDY_CONFIGS = {"numerics_check": ("numerics_check", "mass_scaling_check")}


def _study_cases(kinds=BOUND_KEYS):
    for schema_name in STUDY_SCHEMAS:
        name = schema_name.removesuffix(".schema.json")
        schema = json.loads(files("cdem.studies").joinpath(schema_name).read_text())
        for config in STUDY_CONFIGS.get(name, (name,)):
            for path, kw, bound, integer in _bounds(schema, kinds=kinds):
                yield pytest.param(config, name, path, kw, bound, integer, id=f"{config}:{'.'.join(path)}:{kw}")


@pytest.mark.parametrize("config, name, path, kw, bound, integer", list(_study_cases()))
def test_every_study_config_bound_is_refused_at_its_edge(config, name, path, kw, bound, integer):
    """Each bound of the nine study schemas: the value just outside it is refused with the
    file and the key named (before any work: the schema check), the edge itself (or the
    value just inside an open bound) accepted, on the shipped config/<study>.yaml."""
    import copy

    import yaml

    from cdem.errors import CdemError
    from cdem.studies.common import validate_study_config

    shipped = yaml.safe_load((REPO / "config" / f"{config}.yaml").read_text())
    place = _place(copy.deepcopy(shipped), path)
    if place is None:  # the shipped config has no such place (an optional list left empty)
        pytest.skip(f"config/{config}.yaml has no value at {'.'.join(path)}")
    step = 1 if integer else max(abs(bound) * 1e-9, 1e-12)
    below = kw in ("minimum", "exclusiveMinimum")
    inside = bound + (step if below else -step)
    outside = {"minimum": bound - step, "maximum": bound + step}.get(kw, bound)
    edge = bound if kw in ("minimum", "maximum") else inside
    for value, refused in ((outside, True), (edge, False)):
        data = copy.deepcopy(shipped)
        container, key = _place(data, path)
        container[key] = value
        where = f"config/{config}.yaml"
        if refused:
            with pytest.raises(CdemError) as exc:
                validate_study_config(data, f"{name}.schema.json", where)
            dotted = ".".join(str(k) for k in _resolved(path, data))
            assert where in str(exc.value) and dotted in str(exc.value), (value, str(exc.value))
        else:
            validate_study_config(data, f"{name}.schema.json", where)


def _resolved(path, data):
    """``path`` with "[]" and "{}" replaced by the index or key :func:`_place` used."""
    out, node = [], data
    for key in path:
        if key == "[]":
            key = 0
        elif key == "{}":
            key = next(iter(node))
        out.append(key)
        node = node[key] if isinstance(node, dict | list) and (isinstance(node, list) or key in node) else None
    return out


@pytest.mark.parametrize("config, name, path, kw, bound, integer", list(_study_cases(("minItems", "minLength"))))
def test_every_study_config_length_bound_is_refused_at_its_edge(config, name, path, kw, bound, integer):
    """Each minItems / minLength of the study schemas: one item (character) short is refused
    with the key named, the shortest allowed accepted."""
    import copy

    import yaml

    from cdem.errors import CdemError
    from cdem.studies.common import validate_study_config

    shipped = yaml.safe_load((REPO / "config" / f"{config}.yaml").read_text())
    place = _place(copy.deepcopy(shipped), path)
    if place is None or bound < 1:
        pytest.skip(f"config/{config}.yaml has no value at {'.'.join(path)}, or no shorter value exists")
    container, key = place
    value = container[key] if isinstance(container, list) or key in container else None
    if value is None:
        pytest.skip(f"config/{config}.yaml leaves {'.'.join(path)} out (optional)")
    if len(value) < bound:
        pytest.skip(f"config/{config}.yaml's {'.'.join(path)} is shorter than {bound} (its own check refuses it)")
    where = f"config/{config}.yaml"
    for length, refused in ((bound - 1, True), (bound, False)):
        data = copy.deepcopy(shipped)
        container, key = _place(data, path)
        container[key] = value[:length]
        if refused:
            with pytest.raises(CdemError) as exc:
                validate_study_config(data, f"{name}.schema.json", where)
            dotted = ".".join(str(k) for k in _resolved(path, data))
            assert where in str(exc.value) and dotted in str(exc.value), str(exc.value)
        else:
            validate_study_config(data, f"{name}.schema.json", where)
