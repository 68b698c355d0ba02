"""netCDF input/output: atomic writes, provenance attributes, checked reads.

Every file cdem writes carries a ``cdem_kind`` attribute ("mesh", "run",
"fragments", "summary", ...) so that readers can refuse foreign or wrong files
with a clear message instead of a KeyError deep inside the code.
"""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import xarray as xr

import cdem
from cdem.config import config_json
from cdem.errors import CdemError


class CdemInputError(CdemError):
    """An input file that is missing, unreadable, foreign or of the wrong kind."""


def _encoding(ds):
    """Per-variable netCDF encoding: zlib for numeric data, no fill value on coords/ints."""
    encoding = {}
    for name, var in ds.variables.items():
        enc = {}
        if name in ds.coords or var.dtype.kind in "iub":
            enc["_FillValue"] = None
        if name in ds.data_vars and var.dtype.kind in "iuf" and var.ndim > 0:
            enc.update(zlib=True, complevel=4)
        if enc:
            encoding[name] = enc
    return encoding


@contextmanager
def atomic_output(path):
    """Context manager for writing ``path`` so that it is never half-written.

    Yields a hidden temporary path in the same directory to write to; when the block
    ends without error it is renamed onto ``path``, on any error it is removed and the
    error re-raised (an existing ``path`` is left untouched).  The parent directory is
    created if needed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def checkpoint_path(run_path) -> Path:
    """Where a run written to ``run_path`` keeps its checkpoint while in progress:
    ``.<name>.checkpoint.npz`` beside it (the solver writes it, the workflow and
    ``cdem progress`` look for it)."""
    run_path = Path(run_path)
    return run_path.with_name(f".{run_path.name}.checkpoint.npz")


def write_text_atomic(text, path):
    """Write the string ``text`` to ``path`` (UTF-8) through :func:`atomic_output`; returns the path."""
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_netcdf_atomic(ds, path):
    """Write Dataset ``ds`` to ``path`` (netCDF4) through :func:`atomic_output`; returns the path."""
    with atomic_output(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=_encoding(ds))
    return Path(path)


def _git(args, cwd):
    """stdout of ``git args`` in ``cwd``; raise on any failure."""
    out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True)
    return out.stdout.strip()


def git_commit():
    """HEAD commit of the git checkout holding the cdem sources (+"-dirty"), or "unknown".

    "-dirty" means tracked files have uncommitted changes.  Returns "unknown"
    when git is missing, the package is not inside a checkout or its sources
    are not tracked there (e.g. a site-packages inside some other repository).
    Never raises.
    """
    src = Path(cdem.__file__).resolve().parent
    try:
        _git(["ls-files", "--error-unmatch", "__init__.py"], src)
        commit = _git(["rev-parse", "HEAD"], src)
        dirty = _git(["status", "--porcelain", "--untracked-files=no"], src)
    except (OSError, subprocess.SubprocessError, ValueError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def source_sha1(root=None) -> str:
    """SHA-1 (first 16 hex digits) of the package's sources: every .py and .json file under
    ``root`` (default: the imported cdem package), by relative path and content.

    Identifies the code where :func:`git_commit` cannot (a non-editable install, as the
    study batches use, is not inside a checkout): the same function on ``src/cdem`` of a
    checkout of any commit gives that commit's value, so a file's ``cdem_source_sha1``
    can be matched to the commit that wrote it.
    """
    if root is None:
        return _package_sha1()
    digest = hashlib.sha1()
    root = Path(root)
    files = sorted(
        p for p in root.rglob("*") if p.suffix in (".py", ".json") and p.is_file() and "__pycache__" not in p.parts
    )
    for p in files:
        digest.update(p.relative_to(root).as_posix().encode() + b"\0")
        digest.update(p.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def _package_sha1():
    """:func:`source_sha1` of the imported package, once per process."""
    return source_sha1(Path(cdem.__file__).resolve().parent)


def netcdf_attrs(attrs):
    """Copy of ``attrs`` made netCDF-safe: bools -> 0/1, numpy scalars -> Python, None dropped.

    Dicts and lists are not accepted (store them as JSON strings).
    """
    out = {}
    for key, value in attrs.items():
        if value is None:
            continue
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, bool):
            value = int(value)
        if not isinstance(value, (str, int, float)):
            raise TypeError(f"attribute {key!r} = {value!r} is not netCDF-safe (str, int or float)")
        out[key] = value
    return out


def _writer() -> str:
    """The command that is writing (``cdem run``, ``cdem study keep``, ...), or "the Python
    API" when cdem was not started by its command line.  Its arguments (paths) are left
    out, so that the same run written twice is the same file, byte for byte."""
    import sys

    if sys.argv and Path(sys.argv[0]).name == "cdem":
        words = [a for a in sys.argv[1:3] if not a.startswith("-")]
        return " ".join(["cdem", *words[: 2 if words[:1] in (["study"], ["records"]) else 1]])
    return "the Python API"


def cf_attrs(kind, commit):
    """CF's global attributes of a ``kind`` file written by this code at git ``commit``:
    ``Conventions``, ``source``, ``references`` and ``history`` (see :func:`provenance_attrs`)."""
    from cdem.paper import PAPER_CITATION

    return {
        "Conventions": "CF-1.10",
        "source": f"cdem {cdem.__version__} (cdem-impact: Continuum-Discontinuum Element Method "
        f"impact crushing of brittle particles; git {commit})",
        "references": f"{PAPER_CITATION}; the model as implemented: docs/MODEL.md and docs/model_choices.md of cdem-impact",
        "history": f"cdem {cdem.__version__} wrote this {kind} file ({_writer()})",
    }


def provenance_attrs(cfg=None, kind="run"):
    """Global attributes identifying what wrote a file: kind, version, git commit, config,
    and CF's ``source``, ``references`` and ``history``.

    ``kind`` is the file's ``cdem_kind`` ("mesh", "run", "fragments", "summary", ...).
    ``config`` (canonical JSON) is included when ``cfg`` is given.  ``history`` is
    "cdem <version> wrote this <kind> file (<command>)", without a time stamp: runs are
    deterministic, and a file written again from the same inputs by the same code is the
    same file (the kept records are compared byte for byte).  All values are
    str/int/float.  Meshes should append ", UGRID-1.0" to ``Conventions``.
    """
    commit = git_commit()
    cf = cf_attrs(kind, commit)
    attrs = {
        "Conventions": cf.pop("Conventions"),
        "cdem_kind": str(kind),
        "cdem_version": str(cdem.__version__),
        "git_commit": commit,
        "cdem_source_sha1": source_sha1(),
        **cf,
    }
    if cfg is not None:
        attrs["config"] = config_json(cfg)
    return attrs


#: The labelled Cartesian component of every vector variable (``.sel(xyz="z")``).
XYZ_COORDINATE = (
    ("xyz",),
    ["x", "y", "z"],
    {"units": "1", "long_name": "Cartesian component (z: the plane's normal, pointing away from it)"},
)


def open_cdem_dataset(path, kind):
    """Load a netCDF file written by cdem fully into memory (the file is closed).

    ``kind`` is the expected ``cdem_kind`` (a str, a tuple of accepted kinds or
    None for any).  Raises :class:`CdemInputError` naming the file if it is
    missing, not a readable netCDF/HDF5 file, not written by cdem, or of
    another kind.
    """
    path = Path(path)
    if not path.is_file():
        raise CdemInputError(f"{path}: no such file")
    try:
        ds = xr.load_dataset(path, engine="netcdf4", decode_times=False, decode_timedelta=False)
    except Exception as exc:  # netCDF4/HDF5 raise OSError, RuntimeError, ValueError...
        raise CdemInputError(f"{path}: not a readable netCDF file ({type(exc).__name__}: {exc})") from exc
    found = ds.attrs.get("cdem_kind")
    if found is None:
        raise CdemInputError(f"{path} was not written by cdem (no cdem_kind attribute)")
    accepted = (kind,) if isinstance(kind, str) else kind
    if accepted is not None and found not in accepted:
        expected = " or ".join(repr(k) for k in accepted)
        raise CdemInputError(f"{path} is a {found!r} dataset, expected {expected}")
    return ds


#: Files every stage depends on: a change to any of them changes every code version.
#: the files every code version depends on; cli.py is not one (its commands parse, check
#: and call: editing a command's help or message reruns nothing)
CORE_FILES = ("__init__.py", "api.py", "config.py", "config.schema.json", "io.py", "paper.py", "variables.py")


def code_files(*parts) -> list[Path]:
    """The source files of the package ``parts`` ("sim", "post", "mesh", ...) and the core.

    A part is a subpackage (every .py/.json file under it) or a module ("mesh" ->
    ``mesh.py``).  An unknown part is an error, so a renamed folder cannot silently drop
    out of a rerun trigger.
    """
    root = Path(cdem.__file__).resolve().parent
    files = {root / name for name in CORE_FILES}
    for part in parts:
        folder, module = root / part, root / f"{part}.py"
        if folder.is_dir():
            files.update(
                p
                for p in folder.rglob("*")
                if p.suffix in (".py", ".json") and p.is_file() and "__pycache__" not in p.parts
            )
        elif module.is_file():
            files.add(module)
        else:
            raise ValueError(f"code_version: {part!r} is neither a subpackage nor a module of cdem ({root})")
    return sorted(files)


def code_version(*parts) -> str:
    """``cdem.__version__ + "+" + sha1[:12]`` of the sources of ``parts`` (:func:`code_files`).

    Meant as a Snakemake param (rerun trigger): any edit of those sources, including an
    editable install's, changes it; edits elsewhere in the package do not.  Each rule
    names the parts its output depends on: a run ``("sim",)``, a fragment table
    ``("post",)``, a figure ``("plot",)`` (see ``docs/architecture.md``).
    """
    root = Path(cdem.__file__).resolve().parent
    digest = hashlib.sha1()
    for p in code_files(*parts):
        digest.update(p.relative_to(root).as_posix().encode() + b"\0")
        digest.update(p.read_bytes() + b"\0")
    return f"{cdem.__version__}+{digest.hexdigest()[:12]}"


from cdem import accessor as _accessor  # noqa: E402, F401  (registers ds.cdem for every reader of cdem files)
