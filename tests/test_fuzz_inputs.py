"""Property-based fuzzing of the inputs (hypothesis, derandomised so that CI sees the same
1,000+ cases every time): generated configs for ``cdem mesh``, damaged mesh files for
``cdem run`` and damaged run files for ``cdem fragments``.  Each either works or ends with
exit code 2 and one line naming the bad key or file (the file's path, or a key the
config gave): never a traceback, and nothing left behind when it is refused (no output,
no checkpoint, no temporary file). The last test checks that all 1,000 cases ran.
"""

import json
import math
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from test_bad_inputs import cdem as _cdem  # noqa: E402  (main in-process: exit code and stderr)

from cdem.cli import main  # noqa: E402
from cdem.config import ConfigError, load_config  # noqa: E402
from cdem.mesh import sphere_mesh, write_mesh  # noqa: E402

SCHEMA = json.loads(files("cdem").joinpath("config.schema.json").read_text())
KEYS = [(s, k) for s, spec in SCHEMA["properties"].items() for k in spec.get("properties", {})]


def fuzz(n):
    """Settings of a fuzz test of ``n`` cases: derandomised (the same cases in every run), no
    deadline, no example database (nothing written into the checkout)."""
    return settings(
        max_examples=n, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck), database=None
    )


TINY_RUN = ["--set", "scene.duration=1e-6", "--set", "scene.output_interval=5e-7", "--quiet"]

#: the cases each fuzz test ran, checked by the last test of the module
CASES = {"configs": 0, "mesh files": 0, "run files": 0}

values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


@st.composite
def configs(draw):
    """A config document: a few keys of the schema (and some misspelt or unknown ones) set
    to values of any type and range, sometimes not even a mapping."""
    if draw(st.integers(0, 30)) == 0:
        return draw(values)
    doc = {}
    for _ in range(draw(st.integers(1, 4))):
        section, key = draw(st.sampled_from(KEYS))
        if draw(st.integers(0, 9)) == 0:
            key = key[:-1] + draw(st.sampled_from("xz_"))  # a typo
        if draw(st.integers(0, 19)) == 0:
            section = draw(st.sampled_from(["materials", "Scene", "numeric", "workflow"]))
        doc.setdefault(section, {})[key] = draw(values)
    return doc


def _left(d):
    """What a folder holds, hidden files (checkpoints, temporaries) included."""
    return sorted(p.name for p in Path(d).iterdir())


def _refused(rc, err, *names):
    """Exit code 2, the command's error line (a multi-line message lists each bad key
    below it), the bad key or file named, no traceback."""
    assert rc == 2, err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    first = next(i for i, line in enumerate(lines) if ": error: " in line)
    message = "\n".join([lines[first].split(": error: ", 1)[1], *lines[first + 1 :]])  # not the command's name
    assert any(name in message for name in names), (names, message)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    points, tets, _ = sphere_mesh(0.010, element_size=4e-3)
    write_mesh(d / "mesh.nc", points, tets)
    assert main(["run", "--mesh", str(d / "mesh.nc"), "--velocity", "150", "-o", str(d / "run.nc"), *TINY_RUN]) == 0
    return d


@fuzz(700)
@given(doc=configs())
def test_generated_configs(doc, tmp_path_factory, capsys):
    import yaml

    CASES["configs"] += 1
    d = tmp_path_factory.mktemp("cfg")
    path = d / "c.yaml"
    path.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    try:
        load_config(path)
    except ConfigError:
        out = d / "mesh.nc"
        rc, err = _cdem(capsys, "mesh", "--config", path, "-o", out)
        sections = doc.items() if isinstance(doc, dict) else []
        keys = [f"{s}.{k}" for s, sec in sections for k in (sec if isinstance(sec, dict) else {})]
        sections = [  # a section named in the message: one that is not a mapping, or not the schema's
            s
            for s, sec in (doc.items() if isinstance(doc, dict) else [])
            if not isinstance(sec, dict) or s not in SCHEMA["properties"]
        ]
        _refused(rc, err, str(path), *keys, *sections)
        assert _left(d) == ["c.yaml"]  # no output, no temporary file
        return
    # accepted: the schema's types and ranges hold for every key given
    cfg = load_config(path)
    for section, spec in (doc or {}).items():
        for key, value in spec.items():
            if isinstance(value, float) and not math.isnan(value):
                assert math.isfinite(cfg[section][key]), (section, key)


def _damage_dataset(ds, draw):
    """A mesh or run dataset with one thing broken the way a damaged file can be."""
    ds = ds.copy(deep=True)
    names = sorted(ds.data_vars)
    name = draw(st.sampled_from(names))
    kind = draw(st.sampled_from(["drop", "nan", "scale", "shuffle", "truncate", "dtype", "attr"]))
    var = ds[name]
    if kind == "drop":
        return ds.drop_vars(name)
    if kind == "attr":
        ds.attrs[draw(st.sampled_from(sorted(ds.attrs) or ["title"]))] = draw(st.text(max_size=8))
        return ds
    values_ = np.array(var.values)
    if values_.size == 0:
        return ds
    i = draw(st.integers(0, values_.size - 1))
    flat = values_.reshape(-1)
    if kind == "nan" and flat.dtype.kind == "f":
        flat[i] = np.nan
    elif kind == "scale":  # (an integer wraps around in its own type, as in a damaged file)
        scaled = np.array([float(flat[i]) * draw(st.sampled_from([-1, 0, 7, 10**6]))])
        flat[i] = scaled.astype(np.int64).astype(flat.dtype)[0] if flat.dtype.kind in "iu" else scaled[0]
    elif kind == "shuffle":
        np.random.default_rng(i).shuffle(flat)
    elif kind == "truncate" and var.dims:
        return ds.isel({var.dims[0]: slice(0, max(0, var.shape[0] - 1 - i % 3))})
    elif kind == "dtype":
        ds[name] = var.astype("float32" if flat.dtype.kind != "f" else "int8")
        return ds
    ds[name] = (var.dims, values_, var.attrs)
    return ds


@st.composite
def damaged_files(draw, source):
    raw = Path(source).read_bytes()
    how = draw(st.sampled_from(["bytes", "cut", "dataset", "dataset"]))
    if how == "bytes":
        data = bytearray(raw)
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data), None
    if how == "cut":
        return raw[: draw(st.integers(0, len(raw) - 1))], None
    return None, lambda ds: _damage_dataset(ds, draw)


def _write_damaged(d, source, damage):
    data, edit = damage
    path = d / "damaged.nc"
    if data is not None:
        path.write_bytes(data)
    else:
        with xr.open_dataset(source) as ds:
            damaged = edit(ds.load())
        for var in damaged.variables.values():  # the source file's chunking need not fit the damaged shapes
            var.encoding.clear()
        damaged.to_netcdf(path)
    return path


@fuzz(200)
@given(data=st.data())
def test_damaged_mesh_files(data, tiny, tmp_path_factory, capsys):
    CASES["mesh files"] += 1
    d = tmp_path_factory.mktemp("mesh")
    path = _write_damaged(d, tiny / "mesh.nc", data.draw(damaged_files(tiny / "mesh.nc")))
    out = d / "run.nc"
    rc, err = _cdem(capsys, "run", "--mesh", path, "--velocity", "50", "-o", out, *TINY_RUN)
    if rc == 0:
        assert out.exists()
    elif rc == 3:  # a mesh the damage left valid but bad enough to blow up, said so
        assert "diverged" in err and _left(d) == ["damaged.nc"]
    else:
        _refused(rc, err, str(path))
        assert _left(d) == ["damaged.nc"]  # no output, no checkpoint, no temporary file


@fuzz(100)
@given(data=st.data())
def test_damaged_run_files(data, tiny, tmp_path_factory, capsys):
    CASES["run files"] += 1
    d = tmp_path_factory.mktemp("run")
    path = _write_damaged(d, tiny / "run.nc", data.draw(damaged_files(tiny / "run.nc")))
    out = d / "fragments.nc"
    rc, err = _cdem(capsys, "fragments", path, "-o", out)
    if rc == 0:
        assert out.exists()
    else:
        _refused(rc, err, str(path))
        assert _left(d) == ["damaged.nc"]


def test_the_fuzzing_ran_its_cases():
    """The three fuzz tests above ran 1,000 generated inputs in all (hypothesis's
    max_examples is an upper limit: this says they were not cut short)."""
    if not all(CASES.values()):
        pytest.skip(f"not every fuzz test of this module ran in this session: {CASES}")
    assert CASES == {"configs": 700, "mesh files": 200, "run files": 100}, CASES
