"""The config reference page, generated from the JSON schemas so that it cannot drift.

``config/README.md`` is the output of::

    python -m cdem.configdoc > config/README.md

It documents every key of the simulator's schema (``src/cdem/config.schema.json``:
sections material, scene, mesh, numerics) and of the workflow's own schema
(``workflow/schemas/workflow.schema.yaml``: the ``workflow`` section). The schemas are
the single source: a key's type, default and allowed range come from its schema
entry, its unit from the first ``[unit]`` in its description (the schemas'
convention; ``[1]`` means dimensionless), and ``tests/test_configdoc.py`` fails when
the committed page differs from what this module renders.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from decimal import Decimal
from importlib import resources
from pathlib import Path

import yaml

#: Command that regenerates the page (quoted on the page itself).
REGENERATE = "python -m cdem.configdoc > config/README.md"

#: The simulator's sections, in the order of MODEL.md section 8.
SECTIONS = ("material", "scene", "mesh", "numerics")

_UNIT = re.compile(r"\[([^\[\]]+)\]")


def load_schema() -> dict:
    """The simulator's config schema (package data ``cdem/config.schema.json``)."""
    text = resources.files("cdem").joinpath("config.schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def workflow_schema_path() -> Path:
    """Where the workflow's schema lies in a source checkout (editable install)."""
    return Path(__file__).resolve().parents[2] / "workflow" / "schemas" / "workflow.schema.yaml"


def load_workflow_schema(path: str | Path | None = None) -> dict | None:
    """The workflow's schema, or None when it is not there (an installed, non-source copy)."""
    p = Path(path) if path is not None else workflow_schema_path()
    if not p.is_file():
        if path is not None:
            raise FileNotFoundError(p)
        return None
    with open(p, encoding="utf-8") as f:
        return yaml.safe_load(f)


# ----------------------------------------------------------------------------- cells


def _text(s: str | None) -> str:
    """One table cell: whitespace collapsed (YAML folded text), pipes escaped."""
    return " ".join((s or "").split()).replace("|", r"\|")


def unit_of(prop: dict) -> str:
    """The key's unit: the first ``[...]`` of its description; '—' where it has none."""
    m = _UNIT.search(prop.get("description", ""))
    return m.group(1).strip() if m else "—"


def _types(prop: dict) -> list[str]:
    t = prop.get("type", [])
    return [t] if isinstance(t, str) else list(t)


def type_of(prop: dict) -> str:
    """Type cell: JSON types joined by 'or', array item types, enum values."""
    types = _types(prop)
    if "array" in types and isinstance(prop.get("items"), dict):
        item = type_of(prop["items"])
        types = [f"array of {item}" if t == "array" else t for t in types]
    out = " or ".join(types) if types else "any"
    if "enum" in prop:
        out += ": one of " + ", ".join(f"`{json.dumps(v)}`" for v in prop["enum"])
    return out


def _num(x) -> str:
    """A number as JSON that YAML also reads as a number: large and small floats in
    exponent form with a dot in the mantissa (``6.0e+10``), others as ``repr``."""
    if isinstance(x, bool) or not isinstance(x, float) or x == 0 or 1e-4 <= abs(x) < 1e5:
        return json.dumps(x)
    sign, digits, exp = Decimal(repr(x)).normalize().as_tuple()
    mantissa = str(digits[0]) + "." + ("".join(map(str, digits[1:])) or "0")
    return ("-" if sign else "") + f"{mantissa}e{exp + len(digits) - 1:+03d}"


def _json(v) -> str:
    """A default value as JSON, numbers written by :func:`_num`."""
    if isinstance(v, list):
        return "[" + ", ".join(_json(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)}: {_json(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return _num(v)
    return json.dumps(v)


def range_of(prop: dict) -> str:
    """Allowed-range cell from minimum/maximum/exclusive*, array and string limits."""
    lo = hi = None
    if "exclusiveMinimum" in prop:
        lo = ("(", prop["exclusiveMinimum"])
    elif "minimum" in prop:
        lo = ("[", prop["minimum"])
    if "exclusiveMaximum" in prop:
        hi = (")", prop["exclusiveMaximum"])
    elif "maximum" in prop:
        hi = ("]", prop["maximum"])
    parts = []
    if lo and hi:
        parts.append(f"{lo[0]}{_num(lo[1])}, {_num(hi[1])}{hi[0]}")
    elif lo:
        parts.append(("> " if lo[0] == "(" else "≥ ") + _num(lo[1]))
    elif hi:
        parts.append(("< " if hi[0] == ")" else "≤ ") + _num(hi[1]))
    if "minItems" in prop:
        n = prop["minItems"]
        parts.append(f"≥ {n} item" + ("" if n == 1 else "s"))
    if "maxItems" in prop:
        parts.append(f"≤ {prop['maxItems']} items")
    if isinstance(prop.get("items"), dict):
        inner = range_of(prop["items"])
        if inner != "—":
            parts.append("each " + inner)
    if prop.get("minLength") == 1:
        parts.append("non-empty")
    elif "minLength" in prop:
        parts.append(f"length ≥ {prop['minLength']}")
    return "; ".join(parts) if parts else "—"


def default_of(prop: dict) -> str:
    """Default cell, written as JSON (so null/true/false read as in the schema)."""
    if "default" not in prop:
        return "—"
    return f"`{_json(prop['default'])}`"


# ----------------------------------------------------------------------------- tables

_HEADER = "| key | type | unit | default | allowed | description |\n| --- | --- | --- | --- | --- | --- |\n"


def _rows(prefix: str, props: dict) -> list[str]:
    """One row per key; nested objects with their own properties are flattened (a.b.c)."""
    rows = []
    for key, prop in props.items():
        name = f"{prefix}.{key}"
        if "object" in _types(prop) and "properties" in prop:
            rows.extend(_rows(name, prop["properties"]))
            continue
        cells = [
            f"`{name}`",
            type_of(prop),
            _text(unit_of(prop)),
            _text(default_of(prop)),
            range_of(prop),
            _text(prop.get("description")),
        ]
        rows.append("| " + " | ".join(cells) + " |\n")
    return rows


def _section(name: str, sec: dict) -> str:
    out = f"## `{name}`\n\n"
    if sec.get("description"):
        out += _text(sec["description"]) + "\n"
    if sec.get("additionalProperties") is False:
        out += "Unknown keys are rejected.\n"
    out += "\n" + _HEADER + "".join(_rows(name, sec.get("properties", {}))) + "\n"
    return out


def render_config_readme(schema: dict, workflow_schema: dict | None = None) -> str:
    """The markdown page ``config/README.md`` for ``schema`` (the simulator's config schema).

    ``workflow_schema`` (the workflow's schema, ``workflow/schemas/workflow.schema.yaml``)
    adds the table of the ``workflow`` section; None leaves it out.
    """
    props = schema.get("properties", {})
    out = [
        "# Configuration keys\n\n",
        "<!-- Generated file: do not edit by hand. -->\n",
        "This page is generated from `src/cdem/config.schema.json`"
        + (" and `workflow/schemas/workflow.schema.yaml`" if workflow_schema else "")
        + f"; regenerate it with `{REGENERATE}` (run from the repository root). "
        "`tests/test_configdoc.py` fails when it is out of date.\n\n",
        _text(schema.get("description")) + "\n\n",
        (
            "Columns: *unit* is the bracketed unit of the key's description (`1` = "
            "dimensionless, — = none: flags, names and counts); *allowed* uses interval "
            "notation, `(` `)` open and `[` `]` closed; *default* is the value used when the "
            "key is absent, written as JSON. A key is set in a YAML file under its section, "
            "or on the command line with `cdem run --set section.key=value`.\n\n"
        ),
    ]
    order = [s for s in SECTIONS if s in props] + [s for s in props if s not in SECTIONS and s != "workflow"]
    for name in order:
        out.append(_section(name, props[name]))
    if "workflow" in props or workflow_schema:
        out.append("## `workflow`\n\n")
        if "workflow" in props:
            out.append(_text(props["workflow"].get("description")) + "\n")
        if workflow_schema:
            wf = workflow_schema.get("properties", {}).get("workflow", {})
            out.append(
                "Its keys are checked by the workflow's own schema, "
                "`workflow/schemas/workflow.schema.yaml`: " + _text(workflow_schema.get("description")) + "\n"
            )
            if wf.get("additionalProperties") is False:
                out.append("Unknown keys are rejected.\n")
            out.append("\n" + _HEADER + "".join(_rows("workflow", wf.get("properties", {}))))
        out.append("\n")
    return "".join(out).rstrip("\n") + "\n"


def generate(schema_path: str | Path | None = None, workflow_schema_path: str | Path | None = None) -> str:
    """The page as committed: the package's schema plus the checkout's workflow schema."""
    if schema_path is None:
        schema = load_schema()
    else:
        schema = json.loads(Path(schema_path).read_text(encoding="utf-8"))
    return render_config_readme(schema, load_workflow_schema(workflow_schema_path))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m cdem.configdoc",
        description="Print config/README.md, the table of every config key, generated from the JSON schemas.",
    )
    p.add_argument("--schema", help="simulator schema (default: the package's)")
    p.add_argument(
        "--workflow-schema",
        help="workflow schema (default: workflow/schemas/workflow.schema.yaml "
        "of the source checkout; left out when absent)",
    )
    p.add_argument("-o", "--output", help="write here instead of standard output")
    args = p.parse_args(argv)
    text = generate(args.schema, args.workflow_schema)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
    else:
        sys.stdout.buffer.write(text.encode("utf-8"))
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
