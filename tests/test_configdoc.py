"""config/README.md is generated from the schemas (cdem.configdoc) and must not drift."""

from pathlib import Path

import pytest

from cdem import configdoc

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "config" / "README.md"


def _keys(prefix, props):
    for key, prop in props.items():
        name = f"{prefix}.{key}"
        if "properties" in prop:
            yield from _keys(name, prop["properties"])
        else:
            yield name, prop


def _all_keys():
    schema = configdoc.load_schema()
    wf = configdoc.load_workflow_schema(ROOT / "workflow" / "schemas" / "workflow.schema.yaml")
    keys = []
    for section in configdoc.SECTIONS:
        keys += _keys(section, schema["properties"][section]["properties"])
    keys += _keys("workflow", wf["properties"]["workflow"]["properties"])
    return keys


def test_committed_readme_is_the_generated_one():
    """The drift test: regenerate with `python -m cdem.configdoc > config/README.md`."""
    expected = configdoc.generate(workflow_schema_path=ROOT / "workflow" / "schemas" / "workflow.schema.yaml")
    assert README.read_text(encoding="utf-8") == expected, (
        "config/README.md is out of date; run: " + configdoc.REGENERATE
    )


def test_every_schema_key_has_a_row():
    text = README.read_text(encoding="utf-8")
    missing = [k for k, _ in _all_keys() if f"| `{k}` |" not in text]
    assert not missing


def test_every_cdem_quantity_states_its_unit():
    """The convention the unit column relies on: numeric keys carry a [unit]."""
    schema = configdoc.load_schema()
    bad = []
    for section in configdoc.SECTIONS:
        for k, prop in _keys(section, schema["properties"][section]["properties"]):
            types = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
            items = prop.get("items", {}).get("type")
            if {"number", "integer"} & set(types + [items]) and configdoc.unit_of(prop) == "—":
                bad.append(k)
    assert not bad


@pytest.mark.parametrize(
    "prop, unit, rng, typ",
    [
        ({"type": "number", "exclusiveMinimum": 0, "description": "Size [m]."}, "m", "> 0", "number"),
        (
            {"type": "number", "minimum": 0, "exclusiveMaximum": 0.5, "description": "nu [1]; x."},
            "1",
            "[0, 0.5)",
            "number",
        ),
        (
            {"type": ["number", "null"], "exclusiveMinimum": 0, "maximum": 1, "description": "f"},
            "—",
            "(0, 1]",
            "number or null",
        ),
        (
            {"type": "string", "enum": ["spring", "face"], "description": "Rate measure."},
            "—",
            "—",
            'string: one of `"spring"`, `"face"`',
        ),
        (
            {
                "type": "array",
                "minItems": 1,
                "items": {"type": "number", "exclusiveMinimum": 0},
                "description": "Velocities [m/s].",
            },
            "m/s",
            "≥ 1 item; each > 0",
            "array of number",
        ),
    ],
)
def test_cells(prop, unit, rng, typ):
    assert configdoc.unit_of(prop) == unit
    assert configdoc.range_of(prop) == rng
    assert configdoc.type_of(prop) == typ


def test_defaults_read_back_as_the_same_values():
    yaml = pytest.importorskip("yaml")
    for k, prop in _all_keys():
        if "default" in prop:
            cell = configdoc.default_of(prop).strip("`")
            assert yaml.safe_load(cell) == prop["default"], k
