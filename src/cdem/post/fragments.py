"""Fragments, grading curve, D50 and per-fragment damage (MODEL.md section 5).

Post-processing of a finished run (Liu, Feng, Lin 2022, eqs. 16-21):

* fragments are the connected components of tets joined across interior faces; the
  rule that decides whether a face joins its two tets is ``numerics.fragment_rule``
  (:data:`FRAGMENT_RULES`): ``"any_spring_intact"`` joins them while any of the face's
  three springs is unbroken, ``"two_of_three_broken"`` (the default since 2026-12-24)
  separates them once two of the three springs are broken;
* the characteristic size of a fragment is its equivalent sphere diameter
  (6 V / pi)^(1/3); a sieve-like size (the intermediate principal extent) is kept too;
* the grading curve is the empirical mass distribution: the step function of the
  cumulative mass fraction passing vs size (:func:`grading_curve`); D50 is its
  mass-median, the size of the fragment whose mass step contains one half
  (:func:`d50`, the rule and its tie rule stated there), on the equivalent
  diameter and on the sieve size; beside it the D50 of a sieve analysis on the
  sieve size (:func:`d50_lab`: sqrt(2) series, log-linear between sieves);
* the JKMRC breakage index t_n (:func:`breakage_index`) and the specific
  comminution energy E_cs (:func:`specific_comminution_energy`) for the summary
  and its t10 fit (cdem.post.summary, docs/breakage.md);
* the per-fragment damage factor (eqs. 18-21) is F_Ai = sum(A_c F) / sum(A_c) over
  the springs of the interior interfaces of fragment i: the springs of every face
  whose two tets both belong to i (broken or not). Springs on faces between two
  fragments do not count. F = F_dt (tensile, eq. 20) or F = F_dc (shear, eq. 21).
  A fragment without an interior interface (a single tet) has no F_Ai (NaN) and
  is left out of the means; F_AT and F_AC (eqs. 18-19) are the plain means over the
  remaining fragments, mass-weighted means are stored beside them.

Data conventions (the solver's): split node id = k * n_tets + e is corner k of tet e;
spring s = 3 f + i is the i-th spring of interior face f, whose tets are face_tets[f].
"""

import json
import math

import numpy as np
import xarray as xr
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from cdem.config import DEFAULTS
from cdem.errors import CdemError
from cdem.io import XYZ_COORDINATE, cf_attrs, git_commit
from cdem.variables import QUANTITIES

from .breakage import (  # noqa: F401  (re-exported: the fragments' breakage index and E_cs)
    BREAKAGE_N,
    J_PER_KG_PER_KWH_PER_T,
    breakage_index,
    specific_comminution_energy,
)
from .grading import (  # noqa: F401  (re-exported: the fragments' grading curve and D50)
    HALF_TOLERANCE,
    SIEVE_BASE,
    SIEVE_STEPS,
    d50,
    d50_lab,
    grading_curve,
    lab_sieves,
    sieve_passing,
)
from .quantities import POST_QUANTITIES

RUN_VARIABLES = (
    "node_position",
    "node_velocity",
    "tet_volume",
    "face_tets",
    "spring_area",
    "spring_tensile_damage",
    "spring_shear_damage",
    "spring_broken",
)

#: Fragment rules (``numerics.fragment_rule``): the number of broken springs, of a
#: face's three, at which the face stops joining its two tets.
FRAGMENT_RULES = {"any_spring_intact": 3, "two_of_three_broken": 2}
#: the default rule: the schema's (numerics.fragment_rule)
DEFAULT_FRAGMENT_RULE = DEFAULTS["numerics"]["fragment_rule"]
#: the rule of a file whose config has no numerics.fragment_rule: it was made before the
#: key existed, when the rule was "any spring intact"
RULE_OF_FILES_WITHOUT_THE_KEY = "any_spring_intact"


def _sum_by(index, values, n):
    """Sum rows of `values` (1-D or (N, k)) into `n` bins given by `index`."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return np.bincount(index, weights=values, minlength=n)
    return np.stack([np.bincount(index, weights=values[:, j], minlength=n) for j in range(values.shape[1])], axis=1)


def label_fragments(n_tets, face_tets, spring_broken, tet_volume=None, rule=DEFAULT_FRAGMENT_RULE):
    """Label the fragments: connected components of tets (MODEL.md section 5).

    Two tets are joined across face f according to `rule` (:data:`FRAGMENT_RULES`):
    ``"any_spring_intact"`` while any of its springs 3f, 3f+1, 3f+2 is unbroken,
    ``"two_of_three_broken"`` while fewer than two of them are broken. Numbering is
    deterministic: by decreasing total volume if `tet_volume` is given, ties (and
    the no-volume case) by the smallest tet index in the fragment; label 0 is the
    largest fragment.

    Returns labels (n_tets,) int64 in 0..n_fragments-1.
    """
    if rule not in FRAGMENT_RULES:
        raise CdemError(
            f"unknown fragment rule {rule!r}; expected one of " + ", ".join(repr(r) for r in FRAGMENT_RULES)
        )
    face_tets = np.asarray(face_tets, dtype=np.int64).reshape(-1, 2)
    broken = np.asarray(spring_broken).reshape(-1, 3) != 0
    if broken.shape[0] != face_tets.shape[0]:
        raise ValueError("spring_broken must have 3 springs per face of face_tets")
    joined = face_tets[broken.sum(axis=1) < FRAGMENT_RULES[rule]]
    adjacency = coo_matrix((np.ones(len(joined)), (joined[:, 0], joined[:, 1])), shape=(n_tets, n_tets))
    n_comp, comp = connected_components(adjacency, directed=False)
    # np.unique's first-occurrence index of each component is its smallest tet index
    _, first_tet = np.unique(comp, return_index=True)
    if tet_volume is None:
        order = np.argsort(first_tet, kind="stable")
    else:
        volume = np.bincount(comp, weights=np.asarray(tet_volume, float), minlength=n_comp)
        order = np.lexsort((first_tet, -volume))
    rank = np.empty(n_comp, dtype=np.int64)
    rank[order] = np.arange(n_comp)
    return rank[comp]


def _sieve_size(node_frag, node_position, n_frag):
    """Intermediate principal extent of each fragment's nodes.

    The principal axes are the eigenvectors of the covariance of the fragment's
    node positions; the extent along an axis is max - min of the projections, and
    the sieve size is the middle one of the three extents (sorted).
    """
    count = np.bincount(node_frag, minlength=n_frag).astype(float)
    mean = _sum_by(node_frag, node_position, n_frag) / count[:, None]
    d = node_position - mean[node_frag]
    outer = (d[:, :, None] * d[:, None, :]).reshape(-1, 9)
    cov = (_sum_by(node_frag, outer, n_frag) / count[:, None]).reshape(-1, 3, 3)
    _, axes = np.linalg.eigh(cov)  # columns are the principal axes
    proj = np.einsum("ni,nij->nj", d, axes[node_frag])
    hi = np.full((n_frag, 3), -np.inf)
    lo = np.full((n_frag, 3), np.inf)
    np.maximum.at(hi, node_frag, proj)
    np.minimum.at(lo, node_frag, proj)
    return np.sort(hi - lo, axis=1)[:, 1]


def interior_damage(labels, face_tets, spring_area, spring_damage):
    """Per-fragment damage factor over its interior interfaces (eqs. 18-21).

    F_Ai = sum(A_c F) / sum(A_c) over the springs 3f, 3f+1, 3f+2 of every face f
    whose two tets both carry label i (broken springs included: a crack inside a
    fragment is its damage). Springs on faces between two fragments are not
    counted. Returns (F_A (n_frag,), area (n_frag,)): NaN and 0 for a fragment
    without an interior interface (a single tet).
    """
    labels = np.asarray(labels, dtype=np.int64)
    n_frag = int(labels.max()) + 1 if labels.size else 0
    face_tets = np.asarray(face_tets, dtype=np.int64).reshape(-1, 2)
    frag_a = np.repeat(labels[face_tets[:, 0]], 3)  # spring s = 3 f + i
    frag_b = np.repeat(labels[face_tets[:, 1]], 3)
    inside = frag_a == frag_b
    owner = frag_a[inside]
    area = np.asarray(spring_area, dtype=float)[inside]
    damage = np.asarray(spring_damage, dtype=float)[inside]
    total = np.bincount(owner, weights=area, minlength=n_frag)
    weighted = np.bincount(owner, weights=area * damage, minlength=n_frag)
    n_springs = np.bincount(owner, minlength=n_frag)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n_springs > 0, weighted / total, np.nan), total


def fragment_properties(
    labels,
    tet_volume,
    density,
    node_position,
    node_velocity,
    face_tets,
    spring_area,
    spring_tensile_damage,
    spring_shear_damage,
):
    """Per-fragment size, mass, kinematics and damage factors.

    `labels` (n_tets,) must use every label 0..n_frag-1 (as `label_fragments` does).
    Returns a dict of arrays over fragments: n_tets, volume (sum of reference tet
    volumes), mass (rho V), equivalent_diameter (6V/pi)^(1/3), sieve_size,
    centroid and velocity (mass-weighted means over tets, (n_frag, 3)),
    tensile_damage F_AT_i and shear_damage F_AC_i over the fragment's interior
    interfaces (:func:`interior_damage`; NaN for a fragment without one) and
    interior_area (sum of A_c over those springs, 0 without one).
    """
    labels = np.asarray(labels, dtype=np.int64)
    n_tets = labels.size
    n_frag = int(labels.max()) + 1 if n_tets else 0
    n_per = np.bincount(labels, minlength=n_frag)
    if np.any(n_per == 0):
        raise ValueError("labels must use every fragment number 0..max")
    tet_volume = np.asarray(tet_volume, dtype=float)
    tet_mass = density * tet_volume
    volume = np.bincount(labels, weights=tet_volume, minlength=n_frag)
    mass = density * volume

    pos = np.asarray(node_position, dtype=float)
    vel = np.asarray(node_velocity, dtype=float)
    tet_pos = pos.reshape(4, n_tets, 3).mean(axis=0)  # node k * n_tets + e
    tet_vel = vel.reshape(4, n_tets, 3).mean(axis=0)
    tet_mass_sum = np.bincount(labels, weights=tet_mass, minlength=n_frag)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid = _sum_by(labels, tet_mass[:, None] * tet_pos, n_frag) / tet_mass_sum
        velocity = _sum_by(labels, tet_mass[:, None] * tet_vel, n_frag) / tet_mass_sum

    node_frag = np.tile(labels, 4)
    sieve = _sieve_size(node_frag, pos, n_frag) if n_frag else np.zeros(0)
    tensile, interior_area = interior_damage(labels, face_tets, spring_area, spring_tensile_damage)
    shear, _ = interior_damage(labels, face_tets, spring_area, spring_shear_damage)
    return {
        "n_tets": n_per.astype(np.int64),
        "volume": volume,
        "mass": mass,
        "equivalent_diameter": np.cbrt(6.0 * volume / np.pi),
        "sieve_size": sieve,
        "centroid": centroid,
        "velocity": velocity,
        "tensile_damage": tensile,
        "shear_damage": shear,
        "interior_area": interior_area,
    }


def mean_damage(tensile_damage, shear_damage, weights=None):
    """Mean damage factors over fragments, F_AT and F_AC (eqs. 18-19).

    The mean of F_Ai over the fragments where it is finite (those with an interior
    interface); with `weights` (e.g. the fragment masses) the weighted mean over
    them. Returns (F_AT, F_AC); each NaN if no fragment has a finite value.
    """

    def mean(x):
        x = np.asarray(x, dtype=float)
        keep = np.isfinite(x)
        if not keep.any():
            return float("nan")
        if weights is None:
            return float(x[keep].mean())
        w = np.asarray(weights, dtype=float)[keep]
        return float(np.sum(w * x[keep]) / np.sum(w)) if np.sum(w) > 0 else float("nan")

    return mean(tensile_damage), mean(shear_damage)


def _var(dims, data, units, long_name, **extra):
    return xr.Variable(dims, data, {"units": units, "long_name": long_name, **extra})


def _q(dims, data, name, **extra):
    """A variable with the units and long_name of `name` in cdem.variables.QUANTITIES."""
    units, long_name = QUANTITIES[name]
    return _var(dims, data, units, long_name, **extra)


def _p(dims, data, name, **extra):
    """A variable with the units and long_name of `name` in :data:`POST_QUANTITIES`."""
    units, long_name = POST_QUANTITIES[name]
    return _var(dims, data, units, long_name, **extra)


_D50_COMMENT = (
    "mass-median of the empirical grading curve, a step function of the size: the size of "
    "the fragment whose mass step contains 50 % of the mass passing (no interpolation "
    "between fragments; a step ending exactly at 50 % gives its own size) "
    "(cdem.post.fragments.d50)"
)
_D50_LAB_COMMENT = (
    "mass passing a sqrt(2) sieve series (0.125 mm * sqrt(2)^k, 0.125-16 mm, extended so that "
    "the largest fragment passes the top sieve and the smallest stays on the bottom one; a "
    "fragment passes when its sieve size <= the aperture), log(size) interpolated linearly "
    "between the two sieves whose passing brackets 50 % (cdem.post.fragments.d50_lab)"
)
_DAMAGE_COMMENT = (
    "over the springs of the faces inside each fragment (both tets in it); "
    "fragments without an interior interface are left out"
)


def fragments_dataset(labels, props, impact_velocity=None, attrs=None, rule=DEFAULT_FRAGMENT_RULE):
    """Build the fragments dataset (CF units and long_name on every variable).

    Dimensions: `fragment`, `xyz` (3), `tet`, `grading_point` (grading curve of the
    equivalent diameter), `grading_sieve_point` (grading curve of the sieve size;
    its own dimension since the two curves have different numbers of distinct
    sizes) and `lab_sieve` (the sieve series of the laboratory D50). `impact_velocity` (m/s) is stored as a scalar if given;
    `attrs` become the dataset attributes, plus ``fragment_rule`` = `rule` (the
    rule `labels` were made with).
    """
    mass = np.asarray(props["mass"], dtype=float)
    total = float(mass.sum())
    g_size, g_pass = grading_curve(props["equivalent_diameter"], mass)
    s_size, s_pass = grading_curve(props["sieve_size"], mass)
    apertures = lab_sieves(props["sieve_size"])
    tensile = np.asarray(props["tensile_damage"], dtype=float)
    shear = np.asarray(props["shear_damage"], dtype=float)
    f_at, f_ac = mean_damage(tensile, shear)
    f_at_m, f_ac_m = mean_damage(tensile, shear, weights=mass)
    has_interior = np.isfinite(tensile)
    interior_area = props.get("interior_area")
    frag = ("fragment",)
    vec = ("fragment", "xyz")
    gp, sp, lp = ("grading_point",), ("grading_sieve_point",), ("lab_sieve",)
    v = {
        "fragment_n_tets": _var(frag, props["n_tets"], "1", "number of tetrahedra in fragment"),
        "fragment_volume": _var(frag, props["volume"], "m3", "fragment volume (reference tet volumes)"),
        "fragment_mass": _var(frag, mass, "kg", "fragment mass"),
        "fragment_equivalent_diameter": _var(
            frag, props["equivalent_diameter"], "m", "equivalent sphere diameter (6V/pi)^(1/3)"
        ),
        "fragment_sieve_size": _var(
            frag, props["sieve_size"], "m", "intermediate principal extent of fragment (sieve size)"
        ),
        "fragment_centroid": _var(vec, props["centroid"], "m", "mass-weighted fragment centroid"),
        "fragment_velocity": _var(vec, props["velocity"], "m s-1", "mass-weighted fragment velocity"),
        "fragment_tensile_damage": _q(
            frag, tensile, "fragment_tensile_damage", comment="NaN: no interior interface (single tet)"
        ),
        "fragment_shear_damage": _q(
            frag, shear, "fragment_shear_damage", comment="NaN: no interior interface (single tet)"
        ),
        "grading_size": _var(gp, g_size, "m", "equivalent diameter of grading curve point"),
        "grading_passing": _var(gp, g_pass, "1", "mass fraction passing (equivalent diameter <= grading_size)"),
        "grading_sieve_size": _var(sp, s_size, "m", "sieve size of grading curve point"),
        "grading_sieve_passing": _var(sp, s_pass, "1", "mass fraction passing (sieve size <= grading_sieve_size)"),
        "lab_sieve_aperture": _p(lp, apertures, "lab_sieve_aperture"),
        "lab_sieve_passing": _p(lp, sieve_passing(props["sieve_size"], mass, apertures), "lab_sieve_passing"),
        "d50": _q((), d50(props["equivalent_diameter"], mass), "d50", comment=_D50_COMMENT),
        "d50_sieve": _q((), d50(props["sieve_size"], mass), "d50_sieve", comment=_D50_COMMENT),
        "d50_lab": _p((), d50_lab(props["sieve_size"], mass), "d50_lab", comment=_D50_LAB_COMMENT),
        "fragment_count": _q((), np.int64(mass.size), "fragment_count"),
        "fragments_without_interior_interface": _q(
            (), np.int64(np.count_nonzero(~has_interior)), "fragments_without_interior_interface"
        ),
        "fragments_with_interior_interface": _q(
            (), np.int64(np.count_nonzero(has_interior)), "fragments_with_interior_interface"
        ),
        "largest_fragment_mass_fraction": _q(
            (), mass.max() / total if mass.size and total > 0 else np.nan, "largest_fragment_mass_fraction"
        ),
        "mean_tensile_damage": _q((), f_at, "mean_tensile_damage", comment=_DAMAGE_COMMENT),
        "mean_shear_damage": _q((), f_ac, "mean_shear_damage", comment=_DAMAGE_COMMENT),
        "mean_tensile_damage_mass_weighted": _q(
            (), f_at_m, "mean_tensile_damage_mass_weighted", comment=_DAMAGE_COMMENT
        ),
        "mean_shear_damage_mass_weighted": _q((), f_ac_m, "mean_shear_damage_mass_weighted", comment=_DAMAGE_COMMENT),
        "total_mass": _var((), total, "kg", "total mass of all fragments"),
        "tet_fragment": _var(
            ("tet",), np.asarray(labels, dtype=np.int64), "1", "fragment label of each tetrahedron (0 = largest)"
        ),
    }
    if interior_area is not None:
        v["fragment_interior_spring_area"] = _q(frag, np.asarray(interior_area, float), "fragment_interior_spring_area")
    if impact_velocity is not None:
        v["impact_velocity"] = _q((), float(impact_velocity), "impact_velocity")
    return xr.Dataset(v, coords={"xyz": XYZ_COORDINATE}, attrs={**dict(attrs or {}), "fragment_rule": rule})


#: The attributes that identify the code that wrote a run (cdem.io.provenance_attrs).
CODE_ATTRS = ("cdem_version", "git_commit", "cdem_source_sha1")


def code_attrs(run_ds):
    """The run's :data:`CODE_ATTRS` that it has, for a dataset derived from it."""
    return {k: run_ds.attrs[k] for k in CODE_ATTRS if k in run_ds.attrs}


def read_run(run_ds, names):
    """The variables ``names`` of a run dataset as numpy arrays, and its config dict.

    Raises ValueError naming every missing variable, or a missing config attribute.
    """
    what = str(run_ds.encoding.get("source", "")) or "run dataset"
    missing = [name for name in names if name not in run_ds.variables]
    if missing:
        raise CdemError(f"{what}: run dataset lacks variable(s): {', '.join(missing)}")
    if "config" not in run_ds.attrs:
        raise CdemError(f"{what}: run dataset lacks attribute: config")
    try:
        config = json.loads(run_ds.attrs["config"])
    except (TypeError, ValueError):
        config = None
    if not isinstance(config, dict):
        raise CdemError(f"{what}: the config attribute is not a JSON mapping (a damaged file?)")
    arrays = {name: np.asarray(run_ds[name].values) for name in names}
    check_run_arrays(arrays, config, what)
    return arrays, config


def check_run_arrays(a, config, what):
    """Refuse, naming the file and the variable, a run whose arrays cannot belong together
    (a damaged or hand-edited file): the shapes of the blocks, faces, springs and nodes,
    face indices within the blocks, finite volumes, positions and velocities, a density."""
    try:
        density = float(config["material"]["density"])
    except (KeyError, TypeError, ValueError):
        density = math.nan
    if not (math.isfinite(density) and density > 0):
        raise CdemError(f"{what}: config material.density is missing or not a number > 0")

    def bad(name, why):
        return CdemError(f"{what}: {name} {why} (a damaged file?)")

    n_tets = a["tet_volume"].size if "tet_volume" in a else None
    if n_tets is not None:
        if n_tets == 0 or not np.all(np.isfinite(a["tet_volume"])) or np.any(a["tet_volume"] <= 0):
            raise bad("tet_volume", "must hold a finite volume > 0 per block")
    if "face_tets" in a:
        ft = a["face_tets"]
        if ft.ndim != 2 or ft.shape[1] != 2 or ft.dtype.kind not in "iu":
            raise bad("face_tets", f"has shape {ft.shape} and type {ft.dtype}, expected (faces, 2) integers")
        if n_tets is not None and ft.size and (ft.min() < 0 or ft.max() >= n_tets):
            raise bad("face_tets", f"names blocks outside 0..{n_tets - 1}")
        for name in ("spring_broken", "spring_area", "spring_tensile_damage", "spring_shear_damage"):
            if name in a and a[name].size != 3 * ft.shape[0]:
                raise bad(name, f"has {a[name].size} values for {ft.shape[0]} faces (3 springs each)")
    for name in ("node_position", "node_velocity"):
        if name in a:
            x = a[name]
            if n_tets is not None and x.shape != (4 * n_tets, 3):
                raise bad(name, f"has shape {x.shape}, expected ({4 * n_tets}, 3) for {n_tets} blocks")
            if x.dtype.kind != "f" or not np.all(np.isfinite(x)):
                raise bad(name, "must be finite numbers")


def run_fragment_properties(labels, arrays, density):
    """:func:`fragment_properties` of the run variables ``arrays`` (a dict over :data:`RUN_VARIABLES`)."""
    return fragment_properties(
        labels,
        arrays["tet_volume"],
        density,
        arrays["node_position"],
        arrays["node_velocity"],
        arrays["face_tets"],
        arrays["spring_area"],
        arrays["spring_tensile_damage"],
        arrays["spring_shear_damage"],
    )


def fragment_rule_of(config):
    """The fragment rule of a config dict: numerics.fragment_rule (a config without the key
    was made before it existed: :data:`RULE_OF_FILES_WITHOUT_THE_KEY`)."""
    rule = (config.get("numerics") or {}).get("fragment_rule", RULE_OF_FILES_WITHOUT_THE_KEY)
    if rule not in FRAGMENT_RULES:
        raise CdemError(
            f"numerics.fragment_rule = {rule!r}; expected one of " + ", ".join(repr(r) for r in FRAGMENT_RULES)
        )
    return rule


def fragments_from_run(run_ds, rule=None):
    """Fragments dataset of a run dataset (what `cdem fragments run.nc` writes).

    ``rule`` (a :data:`FRAGMENT_RULES` key) overrides the run's numerics.fragment_rule:
    the fragment rule is post-processing, so a study of rules reuses the same runs
    (the fragments' ``config`` attribute then carries the rule used).

    Reads the variables in RUN_VARIABLES, the density (material.density) and the
    fragment rule (numerics.fragment_rule; the default "any_spring_intact" when
    the key is missing, e.g. a run written before it existed) from the run's JSON
    `config` attribute; raises ValueError naming any missing variable or a
    missing config. Copies `impact_velocity` if present and the attributes
    `config` and :data:`CODE_ATTRS`; sets `cdem_kind = "fragments"`,
    `fragment_rule` and `source_run` (the run's file name if xarray knows it,
    else ""; the caller may overwrite it).
    """
    a, config = read_run(run_ds, RUN_VARIABLES)
    density = float(config["material"]["density"])
    if rule is not None:
        config.setdefault("numerics", {})["fragment_rule"] = rule
    rule = fragment_rule_of(config)
    n_tets = a["tet_volume"].size
    labels = label_fragments(n_tets, a["face_tets"], a["spring_broken"], a["tet_volume"], rule=rule)
    props = run_fragment_properties(labels, a, density)
    attrs = cf_attrs("fragments", git_commit())  # CF's attributes: this writer's
    attrs.update(code_attrs(run_ds))  # the version, commit and sources of the run's code
    attrs["config"] = json.dumps(config, sort_keys=True)
    source = str(run_ds.encoding.get("source", ""))
    attrs.update(cdem_kind="fragments", source_run=source.replace("\\", "/").split("/")[-1])
    impact = run_ds["impact_velocity"].values if "impact_velocity" in run_ds.variables else None
    return fragments_dataset(labels, props, impact_velocity=impact, attrs=attrs, rule=rule)
