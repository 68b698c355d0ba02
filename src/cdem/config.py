"""Configuration: defaults, YAML loading, ``--set`` overrides and validation.

The config is a nested dict with the sections ``material``, ``scene``, ``mesh``
and ``numerics`` (MODEL.md section 8) plus an optional free-form ``workflow``
section for the Snakemake workflow.  :data:`DEFAULTS` holds the paper's values;
the JSON Schema :data:`SCHEMA_PATH` types and range-checks every key and is the
single source of the ranges.  :func:`validate` turns schema violations into
:class:`ConfigError` messages that name the key by its dotted path.
"""

from __future__ import annotations

import copy
import difflib
import json
import math
import re
from pathlib import Path

import jsonschema
import yaml

from cdem.errors import CdemError

SCHEMA_PATH = Path(__file__).parent / "config.schema.json"

#: (section, key) of the post-processing keys: a run does not depend on them (the workflow
#: leaves them out of the run configs; a fragments file may set them itself).
POST_PROCESSING_KEYS = (("numerics", "fragment_rule"),)


def _schema_defaults(schema: dict) -> dict:
    """{section: {key: default}} of the cdem sections of the JSON schema."""
    return {
        section: {key: copy.deepcopy(prop["default"]) for key, prop in spec["properties"].items()}
        for section, spec in schema["properties"].items()
        if "properties" in spec
    }


_SCHEMA = json.loads(SCHEMA_PATH.read_text())

#: Every key's default, read from the JSON schema (the single source of the defaults).
DEFAULTS = _schema_defaults(_SCHEMA)


def choices(section: str, key: str) -> tuple[str, ...]:
    """The allowed values of an enumerated key, from the JSON schema (the one place a
    vocabulary such as ``numerics.damping`` is defined)."""
    return tuple(_SCHEMA["properties"][section]["properties"][key]["enum"])


# Extra explanations appended to upper-bound range errors, by dotted key.
_HINTS = {
    "numerics.time_step_factor": "the explicit scheme's stability limit; values above it are refused",
    "material.poisson_ratio": "0.5 is incompressible: the bulk modulus would be infinite",
}

_TYPE_NAMES = {
    "number": "a number",
    "integer": "an integer",
    "boolean": "a boolean (true/false)",
    "array": "a list",
    "object": "a mapping",
    "null": "null",
    "string": "a string",
}


class ConfigError(CdemError):
    """An invalid configuration file, override or value."""


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``60.0e9`` and ``1e-6`` as floats (YAML 1.2).

    PyYAML follows YAML 1.1, where an exponent needs a dot and a sign
    (``6.0e+10``); otherwise the value silently becomes a string.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _yaml_load(text):
    """Parse YAML text with :class:`_Loader`."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)


def _schema():
    """The config JSON Schema as a dict."""
    return json.loads(SCHEMA_PATH.read_text())


def _deep_merge(base, update):
    """Merge mapping ``update`` into ``base`` in place (nested dicts merged, rest replaced)."""
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _deep_merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)
    return base


def _fmt(value):
    """Short display of a config value in error messages."""
    return repr(value) if isinstance(value, str) else json.dumps(value)


def _dotted(path):
    """``['scene', 'velocities', 1]`` -> ``'scene.velocities[1]'``."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "<config>"


def _message(err, schema):
    """A readable message for one ``jsonschema`` ValidationError."""
    key = _dotted(err.absolute_path)
    kind, limit = err.validator, err.validator_value
    if kind == "additionalProperties":
        known = list(err.schema.get("properties", {}))
        msgs = []
        for extra in sorted(set(err.instance) - set(known)):
            prefix = f"{key}." if err.absolute_path else ""
            msg = f"unknown key '{prefix}{extra}'"
            close = difflib.get_close_matches(str(extra), known, n=1)
            if close:
                msg += f" (did you mean '{prefix}{close[0]}'?)"
            else:
                msg += f" (known keys: {', '.join(known)})"
            msgs.append(msg)
        return "; ".join(msgs)
    rule = {
        "minimum": f"must be >= {_fmt(limit)}",
        "exclusiveMinimum": f"must be > {_fmt(limit)}",
        "maximum": f"must be <= {_fmt(limit)}",
        "exclusiveMaximum": f"must be < {_fmt(limit)}",
        "minItems": "must be a non-empty list",
    }.get(kind)
    if kind == "type":
        types = limit if isinstance(limit, list) else [limit]
        rule = "must be " + " or ".join(_TYPE_NAMES.get(t, t) for t in types)
        rule += f", not {type(err.instance).__name__}"
    if rule is None:
        rule = err.message
    hint = _HINTS.get(key)
    if hint and kind in ("maximum", "exclusiveMaximum"):
        rule += f" ({hint})"
    return f"{key} = {_fmt(err.instance)}: {rule}"


def _walk_numbers(cfg, path=()):
    """Yield ``(path, value)`` for every float/int leaf (lists included)."""
    if isinstance(cfg, dict):
        for k, v in cfg.items():
            yield from _walk_numbers(v, path + (k,))
    elif isinstance(cfg, list):
        for i, v in enumerate(cfg):
            yield from _walk_numbers(v, path + (i,))
    elif isinstance(cfg, (int, float)) and not isinstance(cfg, bool):
        yield path, cfg


def validate(cfg):
    """Check a full (merged) config; raise :class:`ConfigError` naming every bad key.

    Checks the JSON Schema (types, ranges, unknown keys with a suggestion),
    finiteness of all numbers and the cross-key rules
    ``scene.output_interval <= scene.duration``, snapshot times within the duration,
    at most one mass-scaling target, and a ``strain_rate_length`` for the ``nonlocal``
    measure and the ``filtered`` memory (the latter with ``nonlocal`` only).  Does not modify ``cfg``.
    """
    if not isinstance(cfg, dict):
        raise ConfigError(f"the config must be a mapping of sections, not {type(cfg).__name__}")
    schema = _schema()
    validator = jsonschema.Draft7Validator(schema)
    errors = sorted(validator.iter_errors(cfg), key=lambda e: [str(p) for p in e.absolute_path])
    msgs = [_message(e, schema) for e in errors]
    for path, value in _walk_numbers({k: v for k, v in cfg.items() if k != "workflow"}):
        if not math.isfinite(value):
            msgs.append(f"{_dotted(path)} = {value}: must be finite")
    if not msgs:
        scene = cfg.get("scene", {})
        if scene.get("output_interval", 0) > scene.get("duration", math.inf):
            msgs.append(
                f"scene.output_interval = {_fmt(scene['output_interval'])}: must be <= "
                f"scene.duration = {_fmt(scene['duration'])}"
            )
        numerics = cfg.get("numerics", {})
        if numerics.get("mass_scaling_dt") is not None and numerics.get("mass_scaling_ratio") is not None:
            msgs.append(
                f"numerics.mass_scaling_ratio = {_fmt(numerics['mass_scaling_ratio'])}: give either it or "
                f"numerics.mass_scaling_dt = {_fmt(numerics['mass_scaling_dt'])}, not both (two targets for one "
                "mass scaling)"
            )
        for key, needs in (("strain_rate_measure", "nonlocal"), ("strain_rate_memory", "filtered")):
            if numerics.get(key) == needs and numerics.get("strain_rate_length") is None:
                msgs.append(f"numerics.{key} = {needs}: needs numerics.strain_rate_length (the material length, m)")
        if (
            numerics.get("strain_rate_memory") == "filtered"
            and numerics.get("strain_rate_measure", DEFAULTS["numerics"]["strain_rate_measure"]) != "nonlocal"
        ):
            msgs.append(
                f"numerics.strain_rate_memory = filtered: only with numerics.strain_rate_measure = nonlocal "
                f"(got {numerics.get('strain_rate_measure', 'face')})"
            )
        late = [t for t in scene.get("snapshot_times", []) if t > scene.get("duration", math.inf)]
        if late:
            msgs.append(
                f"scene.snapshot_times contains {_fmt(late[0])}: must be <= scene.duration = {_fmt(scene['duration'])}"
            )
    if msgs:
        raise ConfigError(msgs[0] if len(msgs) == 1 else "invalid config:\n" + "\n".join(msgs))


def _normalise(cfg):
    """Canonical number types: floats for number keys, ints for integer keys (stable JSON/hashes)."""
    props = _schema()["properties"]
    for section, values in cfg.items():
        sprops = props.get(section, {}).get("properties", {})
        for key, value in values.items() if section != "workflow" else ():
            spec = sprops.get(key, {})
            types = spec.get("type")
            types = types if isinstance(types, list) else [types]
            if "number" in types and isinstance(value, int):
                values[key] = float(value)
            elif "integer" in types and isinstance(value, float):  # 2000.0 -> 2000
                values[key] = int(value)
            elif spec.get("type") == "array" and spec["items"].get("type") == "number":
                values[key] = [float(v) for v in value]
    return cfg


def _apply_override(cfg, override):
    """Apply one ``"section.key=value"`` override to ``cfg`` in place."""
    key, sep, text = str(override).partition("=")
    parts = key.strip().split(".")
    if not sep or len(parts) < 2 or not all(parts):
        raise ConfigError(f"malformed override {override!r}: expected section.key=value")
    try:
        value = _yaml_load(text)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or exc
        raise ConfigError(f"malformed override {override!r}: value is not valid YAML ({problem})") from None
    node = cfg
    for i, part in enumerate(parts[:-1]):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"malformed override {override!r}: '{'.'.join(parts[: i + 1])}' is not a section")
    node[parts[-1]] = value


def _absolute_target_replaces_default_ratio(cfg, data, overrides):
    """A ``mass_scaling_dt`` (null by default, so the user's) replaces the default
    ``mass_scaling_ratio`` (0.4.0) unless the file ``data`` or an override gives the ratio
    too, which stays an error (left for :func:`validate` to name)."""
    numerics = cfg.get("numerics")
    given = isinstance(data.get("numerics"), dict) and "mass_scaling_ratio" in data["numerics"]
    given = given or any(str(o).partition("=")[0].strip() == "numerics.mass_scaling_ratio" for o in overrides)
    if isinstance(numerics, dict) and numerics.get("mass_scaling_dt") is not None and not given:
        numerics["mass_scaling_ratio"] = None


def load_config(path=None, overrides=()):
    """Read a YAML config, merge it onto :data:`DEFAULTS`, apply overrides, validate.

    ``path`` None means all defaults; an empty file is valid.  ``overrides`` are
    strings ``"section.key=value"`` whose value is parsed as YAML (so
    ``numerics.fracture=false`` is a bool).  Numbers of float-typed keys are
    returned as floats.  Returns a new dict; :data:`DEFAULTS` is never modified.
    """
    cfg = copy.deepcopy(DEFAULTS)
    if path is not None:
        path = Path(path)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise ConfigError(f"config file not found: {path}") from None
        except OSError as exc:
            raise ConfigError(f"cannot read config file {path}: {exc}") from None
        try:
            data = _yaml_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError(f"invalid YAML in {path}{where}: {problem}") from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: the config must be a mapping of sections, not {type(data).__name__}")
        _deep_merge(cfg, data)
    else:
        data = {}
    for override in overrides:
        _apply_override(cfg, override)
    _absolute_target_replaces_default_ratio(cfg, data, overrides)
    validate(cfg)
    return _normalise(cfg)


def config_json(cfg):
    """Canonical JSON of a resolved config (sorted keys, no whitespace variation)."""
    return json.dumps(cfg, sort_keys=True, separators=(",", ":"))
