"""Diagnostics of a run's final state that the solver itself does not model.

:func:`interpenetrations` measures what the missing contact between blocks that
were never neighbours costs (the model study, docs/model_needs.md): the
solver has contact only between the node pairs of former interfaces (broken
springs act as frictional contacts) and with the rigid plane, so a block can
pass into a block it never shared a face with.  At the end of a run, every split
node that lies strictly inside a tetrahedron other than its own block and its
face neighbours is an interpenetration; its depth is its distance to the nearest
face of the containing tet.

Command line (the workflow's model study): ``cdem contacts RUN.nc -o contacts.json``.
"""

from __future__ import annotations

import numpy as np

#: Relative tolerance of the inside test (barycentric coordinates > TOL): nodes on a
#: shared vertex, edge or face of the reference mesh are not counted.
INSIDE_TOL = 1e-9


def _split_node_ids(n_tets):
    """(n_tets, 4) split-node ids of every block: corner k of tet e is node k*n_tets + e."""
    return np.arange(4)[None, :] * n_tets + np.arange(n_tets)[:, None]


def interpenetrations(
    node_position, tet_node_connectivity, face_tets, node_velocity=None, node_mass=None, chunk=200_000
):
    """Split nodes inside blocks that are neither their own block nor a face neighbour.

    Parameters
    ----------
    node_position : (4*n_tets, 3) final positions of the split nodes; node
        ``k*n_tets + e`` is corner ``k`` of tet ``e``.
    tet_node_connectivity : (n_tets, 4) mesh nodes of each tet (reference mesh);
        used to tell tets that touched at a vertex or an edge of the mesh from
        tets that were never adjacent at all.
    face_tets : (n_faces, 2) blocks A and B of each interior face (spring-connected
        pairs; the node pairs of these faces carry the solver's own contacts).

    Candidates come from a cKDTree over the tet centroids searched within the
    largest centroid-to-vertex distance of any tet (a point inside a tet is never
    farther from its centroid; this is tighter than the largest circumradius and
    equally safe), then an exact barycentric inside test.  Returns a dict:

    ``count`` (split nodes inside a non-neighbour block), ``count_never_adjacent``
    (of those, the ones whose block shared no mesh node with the containing
    block), ``max_depth``, ``mean_depth`` (m; depth = distance to the nearest face
    of the containing tet, the largest over containing tets per node),
    ``max_depth_over_element`` (max depth / median tet edge length),
    ``volume_fraction`` (current volume of the blocks involved, penetrating and
    penetrated, over the total; ``volume_fraction_over_10pct`` the same for the
    penetrations deeper than 10 % of the element length), ``count_over_1pct`` and ``count_over_10pct`` (nodes
    deeper than 1 % / 10 % of the element length), ``n_tets``, ``element_length`` (m).
    With ``node_velocity`` (4*n_tets, 3) and ``node_mass`` (4*n_tets,) also
    ``relative_kinetic_energy`` (J): sum of 1/2 m |v_node - v_containing tet|^2 over
    the penetrating nodes, the kinetic energy a contact would have had to deal with.
    """
    from scipy.spatial import cKDTree

    tets = np.asarray(tet_node_connectivity, dtype=np.int64)
    n = tets.shape[0]
    x = np.asarray(node_position, dtype=float)
    if x.shape != (4 * n, 3):
        raise ValueError(f"node_position has shape {x.shape}, expected (4*n_tets, 3) = {(4 * n, 3)}")
    face_tets = np.asarray(face_tets, dtype=np.int64).reshape(-1, 2)
    ids = _split_node_ids(n)
    verts = x[ids]  # (n, 4, 3)
    centroid = verts.mean(axis=1)
    radius = np.linalg.norm(verts - centroid[:, None, :], axis=2).max(axis=1)
    edges = np.linalg.norm(verts[:, [0, 0, 0, 1, 1, 2]] - verts[:, [1, 2, 3, 2, 3, 3]], axis=2)
    element = float(np.median(edges)) if n else float("nan")

    # Barycentric map per tet: lambda_{1..3} = Minv (p - v0), lambda_0 = 1 - sum.
    mat = np.transpose(verts[:, 1:] - verts[:, :1], (0, 2, 1))  # columns v1-v0, v2-v0, v3-v0
    det = np.linalg.det(mat)
    volume = np.abs(det) / 6.0
    scale = np.maximum(edges.max(axis=1), 1e-300) ** 3
    good = np.abs(det) > 1e-12 * scale
    minv = np.zeros_like(mat)
    minv[good] = np.linalg.inv(mat[good])
    # heights h_i: distance of vertex i to its opposite face = 3 V / area_i
    faces = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
    heights = np.empty((n, 4))
    for i, (a, b, c) in enumerate(faces):
        area = 0.5 * np.linalg.norm(np.cross(verts[:, b] - verts[:, a], verts[:, c] - verts[:, a]), axis=1)
        heights[:, i] = np.where(area > 0, 3.0 * volume / np.maximum(area, 1e-300), 0.0)

    # face-neighbour pairs as sorted keys
    if face_tets.size:
        lo, hi = face_tets.min(axis=1), face_tets.max(axis=1)
        neighbour_keys = np.unique(lo * n + hi)
    else:
        neighbour_keys = np.empty(0, np.int64)

    result = dict(
        count=0,
        count_never_adjacent=0,
        max_depth=0.0,
        mean_depth=0.0,
        max_depth_over_element=0.0,
        volume_fraction=0.0,
        count_over_1pct=0,
        count_over_10pct=0,
        volume_fraction_over_10pct=0.0,
        n_tets=int(n),
        element_length=element,
    )
    with_energy = node_velocity is not None and node_mass is not None
    if with_energy:
        vel = np.asarray(node_velocity, dtype=float)
        mass = np.asarray(node_mass, dtype=float)
        result["relative_kinetic_energy"] = 0.0
    if n < 2:
        return result
    tree = cKDTree(centroid)
    search = float(radius.max()) * (1 + 1e-9)
    node_depth = np.zeros(4 * n)
    node_never = np.zeros(4 * n, dtype=bool)
    node_tet = np.full(4 * n, -1, dtype=np.int64)  # the deepest containing tet
    involved = np.zeros(n, dtype=bool)
    involved_deep = np.zeros(n, dtype=bool)
    for start in range(0, 4 * n, chunk):
        pts = x[start : start + chunk]
        hits = tree.query_ball_point(pts, search)
        lens = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
        if not lens.sum():
            continue
        node = np.repeat(np.arange(start, start + len(pts)), lens)
        tet = np.concatenate([np.asarray(h, dtype=np.int64) for h in hits if h])
        own = node % n
        keep = (tet != own) & good[tet]
        a, b = np.minimum(own, tet), np.maximum(own, tet)
        keep &= ~np.isin(a * n + b, neighbour_keys)
        node, tet, own = node[keep], tet[keep], own[keep]
        if not node.size:
            continue
        rel = x[node] - verts[tet, 0]
        lam123 = np.einsum("pij,pj->pi", minv[tet], rel)
        lam = np.concatenate([1.0 - lam123.sum(axis=1, keepdims=True), lam123], axis=1)
        inside = lam.min(axis=1) > INSIDE_TOL
        if not inside.any():
            continue
        node, tet, own, lam = node[inside], tet[inside], own[inside], lam[inside]
        depth = (lam * heights[tet]).min(axis=1)
        shared = (tets[own][:, :, None] == tets[tet][:, None, :]).any(axis=(1, 2))
        order = np.argsort(depth)  # last write wins: the deepest containing tet
        deeper = depth[order] > node_depth[node[order]]
        node_tet[node[order][deeper]] = tet[order][deeper]
        np.maximum.at(node_depth, node, depth)
        node_never[node[~shared]] = True
        involved[tet] = True
        involved[own] = True
        deep = depth > 0.10 * element
        involved_deep[tet[deep]] = True
        involved_deep[own[deep]] = True
    pen = node_depth > 0
    if pen.any():
        d = node_depth[pen]
        total = volume.sum()
        result.update(
            count=int(pen.sum()),
            count_never_adjacent=int(node_never.sum()),
            max_depth=float(d.max()),
            mean_depth=float(d.mean()),
            max_depth_over_element=float(d.max() / element) if element > 0 else float("nan"),
            volume_fraction=float(volume[involved].sum() / total) if total > 0 else float("nan"),
            count_over_1pct=int((d > 0.01 * element).sum()),
            count_over_10pct=int((d > 0.10 * element).sum()),
            volume_fraction_over_10pct=float(volume[involved_deep].sum() / total) if total > 0 else float("nan"),
        )
        if with_energy:
            nodes = np.flatnonzero(pen)
            v_tet = vel[ids[node_tet[nodes]]].mean(axis=1)
            dv = vel[nodes] - v_tet
            result["relative_kinetic_energy"] = float(0.5 * (mass[nodes] * (dv * dv).sum(axis=1)).sum())
    return result


def run_interpenetrations(run_ds):
    """:func:`interpenetrations` of a run dataset's final state (plus its velocity)."""
    from cdem.post.summary import node_masses

    mass = node_masses(run_ds)  # node k*n + e, as integrated
    out = interpenetrations(
        run_ds["node_position"].values,
        run_ds["tet_node_connectivity"].values,
        run_ds["face_tets"].values,
        run_ds["node_velocity"].values,
        mass,
    )
    e0 = float(run_ds["initial_kinetic_energy"].values)
    out["relative_kinetic_energy_fraction"] = out["relative_kinetic_energy"] / e0 if e0 > 0 else float("nan")
    out["impact_velocity"] = float(run_ds["impact_velocity"].values)
    out["final_time"] = float(run_ds["time"].values[-1])
    return out
