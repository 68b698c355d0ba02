"""Fragments, grading curve, D50 and per-fragment damage (MODEL.md section 5).

Post-processing of a finished run (Liu, Feng, Lin 2022, eqs. 16-21):

* fragments are the connected components of tets, two tets being joined across an
  interior face while any of the face's three springs is unbroken;
* the characteristic size of a fragment is its equivalent sphere diameter
  (6 V / pi)^(1/3); a sieve-like size (the intermediate principal extent) is kept too;
* the grading curve is the cumulative mass fraction passing vs size, D50 the size
  at 50 % passing, interpolated linearly in log(size);
* the per-fragment damage factor (eqs. 18-21) is F_Ai = sum(A_c F) / sum(A_c) over
  the springs belonging to fragment i: its internal springs plus its broken
  boundary springs (a boundary spring belongs to both fragments it separates),
  with F = F_dt (tensile, eq. 20) or F = F_dc (shear, eq. 21); F_AT and F_AC
  (eqs. 18-19) are the means over fragments.

Data conventions (the solver's): split node id = k * n_tets + e is corner k of tet e;
spring s = 3 f + i is the i-th spring of interior face f, whose tets are face_tets[f].
"""
import json

import numpy as np
import xarray as xr
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

RUN_VARIABLES = (
    "node_position", "node_velocity", "tet_volume", "face_tets",
    "spring_area", "spring_tensile_damage", "spring_shear_damage", "spring_broken",
)


def _sum_by(index, values, n):
    """Sum rows of `values` (1-D or (N, k)) into `n` bins given by `index`."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return np.bincount(index, weights=values, minlength=n)
    return np.stack([np.bincount(index, weights=values[:, j], minlength=n)
                     for j in range(values.shape[1])], axis=1)


def label_fragments(n_tets, face_tets, spring_broken, tet_volume=None):
    """Label the fragments: connected components of tets (MODEL.md section 5).

    Two tets are joined across face f while any of its springs 3f, 3f+1, 3f+2 is
    unbroken. Numbering is deterministic: by decreasing total volume if
    `tet_volume` is given, ties (and the no-volume case) by the smallest tet index
    in the fragment; label 0 is the largest fragment.

    Returns labels (n_tets,) int64 in 0..n_fragments-1.
    """
    face_tets = np.asarray(face_tets, dtype=np.int64).reshape(-1, 2)
    broken = np.asarray(spring_broken).reshape(-1, 3) != 0
    if broken.shape[0] != face_tets.shape[0]:
        raise ValueError("spring_broken must have 3 springs per face of face_tets")
    joined = face_tets[~broken.all(axis=1)]
    adjacency = coo_matrix((np.ones(len(joined)), (joined[:, 0], joined[:, 1])),
                           shape=(n_tets, n_tets))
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
    _, axes = np.linalg.eigh(cov)                      # columns are the principal axes
    proj = np.einsum("ni,nij->nj", d, axes[node_frag])
    hi = np.full((n_frag, 3), -np.inf)
    lo = np.full((n_frag, 3), np.inf)
    np.maximum.at(hi, node_frag, proj)
    np.minimum.at(lo, node_frag, proj)
    return np.sort(hi - lo, axis=1)[:, 1]


def fragment_properties(labels, tet_volume, density, node_position, node_velocity,
                        face_tets, spring_area, spring_tensile_damage, spring_shear_damage,
                        spring_broken=None):
    """Per-fragment size, mass, kinematics and damage factors.

    `labels` (n_tets,) must use every label 0..n_frag-1 (as `label_fragments` does).
    Returns a dict of arrays over fragments: n_tets, volume (sum of reference tet
    volumes), mass (rho V), equivalent_diameter (6V/pi)^(1/3), sieve_size,
    centroid and velocity (mass-weighted means over tets, (n_frag, 3)),
    tensile_damage F_AT_i and shear_damage F_AC_i (eqs. 18-21; NaN for a fragment
    with no springs).

    A spring on a face between two different fragments counts in both, if broken
    (`spring_broken`; when not given, such springs are all broken by the definition
    of a fragment and are all counted).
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
    tet_pos = pos.reshape(4, n_tets, 3).mean(axis=0)   # node k * n_tets + e
    tet_vel = vel.reshape(4, n_tets, 3).mean(axis=0)
    tet_mass_sum = np.bincount(labels, weights=tet_mass, minlength=n_frag)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid = _sum_by(labels, tet_mass[:, None] * tet_pos, n_frag) / tet_mass_sum
        velocity = _sum_by(labels, tet_mass[:, None] * tet_vel, n_frag) / tet_mass_sum

    node_frag = np.tile(labels, 4)
    sieve = _sieve_size(node_frag, pos, n_frag) if n_frag else np.zeros(0)

    # springs of fragment i: internal (both tets in i) + broken boundary springs (both sides)
    face_tets = np.asarray(face_tets, dtype=np.int64).reshape(-1, 2)
    frag_a = np.repeat(labels[face_tets[:, 0]], 3)     # spring s = 3 f + i
    frag_b = np.repeat(labels[face_tets[:, 1]], 3)
    boundary = frag_a != frag_b
    if spring_broken is not None:
        boundary &= np.asarray(spring_broken) != 0
        keep_a = (frag_a == frag_b) | boundary
    else:
        keep_a = np.ones(frag_a.size, dtype=bool)
    owner = np.concatenate([frag_a[keep_a], frag_b[boundary]])
    area = np.asarray(spring_area, dtype=float)
    area = np.concatenate([area[keep_a], area[boundary]])

    def area_mean(damage):
        damage = np.asarray(damage, dtype=float)
        damage = np.concatenate([damage[keep_a], damage[boundary]])
        total = np.bincount(owner, weights=area, minlength=n_frag)
        weighted = np.bincount(owner, weights=area * damage, minlength=n_frag)
        n_springs = np.bincount(owner, minlength=n_frag)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n_springs > 0, weighted / total, np.nan)

    return {
        "n_tets": n_per.astype(np.int64),
        "volume": volume,
        "mass": mass,
        "equivalent_diameter": np.cbrt(6.0 * volume / np.pi),
        "sieve_size": sieve,
        "centroid": centroid,
        "velocity": velocity,
        "tensile_damage": area_mean(spring_tensile_damage),
        "shear_damage": area_mean(spring_shear_damage),
    }


def grading_curve(size, mass):
    """Grading curve (Fig. 6): cumulative mass fraction passing vs size.

    Returns (sizes, passing): the distinct sizes ascending and the fraction of the
    total mass in fragments of size <= each of them (equal sizes merged).
    """
    size = np.asarray(size, dtype=float)
    mass = np.asarray(mass, dtype=float)
    sizes, inverse = np.unique(size, return_inverse=True)
    mass_at = np.bincount(inverse.ravel(), weights=mass, minlength=sizes.size)
    total = mass_at.sum()
    passing = np.cumsum(mass_at) / total if total > 0 else np.full(sizes.size, np.nan)
    return sizes, passing


def d50(size, mass):
    """D50: the size at 50 % mass passing, interpolated linearly in log(size).

    Between the two grading points that bracket 0.5; if the smallest size already
    passes >= 50 %, that size (one intact sphere gives its own diameter). NaN for
    no fragments or zero mass.
    """
    sizes, passing = grading_curve(size, mass)
    if sizes.size == 0 or not np.isfinite(passing[-1]):
        return float("nan")
    j = int(np.argmax(passing >= 0.5))   # first point at or above 50 %
    if j == 0 or passing[j] == 0.5:
        return float(sizes[j])
    p0, p1 = passing[j - 1], passing[j]
    t = (0.5 - p0) / (p1 - p0)
    return float(np.exp(np.log(sizes[j - 1]) + t * (np.log(sizes[j]) - np.log(sizes[j - 1]))))


def mean_damage(tensile_damage, shear_damage):
    """Mean damage factors over fragments, F_AT and F_AC (eqs. 18-19), NaN ignored.

    Returns (F_AT, F_AC); each NaN if no fragment has springs.
    """
    def nanmean(x):
        x = np.asarray(x, dtype=float)
        x = x[np.isfinite(x)]
        return float(x.mean()) if x.size else float("nan")
    return nanmean(tensile_damage), nanmean(shear_damage)


def _var(dims, data, units, long_name, **extra):
    return xr.Variable(dims, data, {"units": units, "long_name": long_name, **extra})


def fragments_dataset(labels, props, impact_velocity=None, attrs=None):
    """Build the fragments dataset (CF units and long_name on every variable).

    Dimensions: `fragment`, `xyz` (3), `tet`, `grading_point` (grading curve of the
    equivalent diameter) and `grading_sieve_point` (grading curve of the sieve
    size; its own dimension since the two curves have different numbers of
    distinct sizes). `impact_velocity` (m/s) is stored as a scalar if given;
    `attrs` become the dataset attributes.
    """
    mass = np.asarray(props["mass"], dtype=float)
    total = float(mass.sum())
    g_size, g_pass = grading_curve(props["equivalent_diameter"], mass)
    s_size, s_pass = grading_curve(props["sieve_size"], mass)
    f_at, f_ac = mean_damage(props["tensile_damage"], props["shear_damage"])
    frag = ("fragment",)
    vec = ("fragment", "xyz")
    v = {
        "fragment_n_tets": _var(frag, props["n_tets"], "1", "number of tetrahedra in fragment"),
        "fragment_volume": _var(frag, props["volume"], "m3", "fragment volume (reference tet volumes)"),
        "fragment_mass": _var(frag, mass, "kg", "fragment mass"),
        "fragment_equivalent_diameter": _var(frag, props["equivalent_diameter"], "m",
                                             "equivalent sphere diameter (6V/pi)^(1/3)"),
        "fragment_sieve_size": _var(frag, props["sieve_size"], "m",
                                    "intermediate principal extent of fragment (sieve size)"),
        "fragment_centroid": _var(vec, props["centroid"], "m", "mass-weighted fragment centroid"),
        "fragment_velocity": _var(vec, props["velocity"], "m s-1", "mass-weighted fragment velocity"),
        "fragment_tensile_damage": _var(frag, props["tensile_damage"], "1",
                                        "fragment tensile damage factor F_AT_i (eqs. 18, 20)"),
        "fragment_shear_damage": _var(frag, props["shear_damage"], "1",
                                      "fragment shear damage factor F_AC_i (eqs. 19, 21)"),
        "grading_size": _var(("grading_point",), g_size, "m",
                             "equivalent diameter of grading curve point"),
        "grading_passing": _var(("grading_point",), g_pass, "1",
                                "mass fraction passing (equivalent diameter <= grading_size)"),
        "grading_sieve_size": _var(("grading_sieve_point",), s_size, "m",
                                   "sieve size of grading curve point"),
        "grading_sieve_passing": _var(("grading_sieve_point",), s_pass, "1",
                                      "mass fraction passing (sieve size <= grading_sieve_size)"),
        "d50": _var((), d50(props["equivalent_diameter"], mass), "m",
                    "equivalent diameter at 50 % mass passing (log interpolation)"),
        "d50_sieve": _var((), d50(props["sieve_size"], mass), "m",
                          "sieve size at 50 % mass passing (log interpolation)"),
        "fragment_count": _var((), np.int64(mass.size), "1", "number of fragments"),
        "largest_fragment_mass_fraction": _var((), mass.max() / total if mass.size and total > 0
                                               else np.nan, "1",
                                               "mass of largest fragment / total mass"),
        "mean_tensile_damage": _var((), f_at, "1", "mean tensile damage factor F_AT (eq. 18)"),
        "mean_shear_damage": _var((), f_ac, "1", "mean shear damage factor F_AC (eq. 19)"),
        "total_mass": _var((), total, "kg", "total mass of all fragments"),
        "tet_fragment": _var(("tet",), np.asarray(labels, dtype=np.int64), "1",
                             "fragment label of each tetrahedron (0 = largest)"),
    }
    if impact_velocity is not None:
        v["impact_velocity"] = _var((), float(impact_velocity), "m s-1", "impact velocity")
    return xr.Dataset(v, attrs=dict(attrs or {}))


def fragments_from_run(run_ds):
    """Fragments dataset of a run dataset (what `cdem fragments run.nc` writes).

    Reads the variables in RUN_VARIABLES and the density from the run's JSON
    `config` attribute (material.density); raises ValueError naming any missing
    one. Copies `impact_velocity` if present and the attributes `config`,
    `cdem_version`, `git_commit`; sets `cdem_kind = "fragments"` and `source_run`
    (the run's file name if xarray knows it, else ""; the caller may overwrite it).
    """
    what = str(run_ds.encoding.get("source", "")) or "run dataset"
    missing = [name for name in RUN_VARIABLES if name not in run_ds.variables]
    if missing:
        raise ValueError(f"{what}: run dataset lacks variable(s): {', '.join(missing)}")
    if "config" not in run_ds.attrs:
        raise ValueError(f"{what}: run dataset lacks attribute: config")
    density = float(json.loads(run_ds.attrs["config"])["material"]["density"])
    a = {name: np.asarray(run_ds[name].values) for name in RUN_VARIABLES}
    n_tets = a["tet_volume"].size
    labels = label_fragments(n_tets, a["face_tets"], a["spring_broken"], a["tet_volume"])
    props = fragment_properties(labels, a["tet_volume"], density, a["node_position"],
                                a["node_velocity"], a["face_tets"], a["spring_area"],
                                a["spring_tensile_damage"], a["spring_shear_damage"],
                                a["spring_broken"])
    attrs = {k: run_ds.attrs[k] for k in ("config", "cdem_version", "git_commit")
             if k in run_ds.attrs}
    source = str(run_ds.encoding.get("source", ""))
    attrs.update(cdem_kind="fragments", source_run=source.replace("\\", "/").split("/")[-1])
    impact = run_ds["impact_velocity"].values if "impact_velocity" in run_ds.variables else None
    return fragments_dataset(labels, props, impact_velocity=impact, attrs=attrs)
