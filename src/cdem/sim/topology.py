"""CDEM topology: split-node blocks, interior faces and node-pair springs (MODEL.md §2).

A mesh of linear tets becomes a set of *blocks* that each own four private nodes.
Node ``k * n_tets + e`` is corner ``k`` of block ``e`` (this numbering lets the element
pass stream through memory).  Every interior face shared by blocks A and B becomes a
virtual *interface* carrying three node-pair *springs*, spring ``3 f + i`` joining the
copies in A and B of the face's i-th vertex, with tributary area A_c = face area / 3.

Everything here is plain numpy arrays, built once before the time loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# corners of the face opposite corner k, ordered so that (p1-p0) x (p2-p0) points out
# of a positively oriented tet
FACE_CORNERS = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


@dataclass(frozen=True)
class Blocks:
    """Static data of a CDEM model: blocks (tets), interfaces (faces) and springs."""

    n_tets: int
    x0: np.ndarray  # (3, 4 n_tets) reference positions of the split nodes, m
    tets: np.ndarray  # (n_tets, 4) connectivity into the original mesh nodes
    volume: np.ndarray  # (n_tets,) block volumes, m3
    grad: np.ndarray  # (9, n_tets) reference gradients of shape functions N1..N3, 1/m
    h_min: np.ndarray  # (n_tets,) smallest altitude of each block, m
    face_tets: np.ndarray  # (n_faces, 2) blocks A, B of each interior face
    face_nodes: np.ndarray  # (3, n_faces) split nodes of A on the face, outward order
    face_area: np.ndarray  # (n_faces,) reference face area, m2
    spring_a: np.ndarray  # (n_springs,) split node on side A
    spring_b: np.ndarray  # (n_springs,) split node on side B
    spring_area: np.ndarray  # (n_springs,) tributary area A_c, m2
    spring_length: np.ndarray  # (n_springs,) characteristic length L of the two blocks, m
    node_spring: np.ndarray  # (3, n_nodes) springs acting on each node; n_springs = none (a zero slot)
    node_sign: np.ndarray  # (3, n_nodes) +1 if the node is side B of that spring, -1 if A, 0 none
    block_faces: np.ndarray  # (4, n_tets) interfaces of each block (face opposite corner k), -1 on the surface

    @property
    def n_nodes(self) -> int:
        return 4 * self.n_tets

    @property
    def n_faces(self) -> int:
        return self.face_tets.shape[0]

    @property
    def n_springs(self) -> int:
        return self.spring_a.shape[0]

    def node_tet(self) -> np.ndarray:
        """Block that owns each split node."""
        return np.tile(np.arange(self.n_tets), 4)


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (..., 3) arrays, summed in a fixed order: elementwise IEEE
    arithmetic only, so the result is the same on every CPU (no BLAS, no SIMD reduction)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def signed_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume of every tet (positive for right-handed corner order)."""
    p = points[tets]
    return _dot3(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0


def shape_gradients(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Gradients of the linear shape functions N1..N3 of every tet, (n, 3, 3) with row k =
    grad N_{k+1}: the rows of the inverse of the edge matrix [a b c] (columns
    a, b, c = x1 - x0, x2 - x0, x3 - x0), i.e. (b x c, c x a, a x b) / det.  In closed form
    rather than by LAPACK, whose kernels (chosen by CPU) round differently from machine to
    machine, so that a run does not depend on them (docs/paper_match.md, Reproducibility)."""
    p = points[tets]
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    bc = np.cross(b, c)
    det = _dot3(a, bc)
    return np.stack([bc, np.cross(c, a), np.cross(a, b)], axis=1) / det[:, None, None]


def build_blocks(points: np.ndarray, tets: np.ndarray) -> Blocks:
    """Split the nodes of a tet mesh and find its interfaces and springs.

    ``points`` (n, 3) and ``tets`` (m, 4) with positive orientation; raises ValueError
    on inverted or degenerate tets.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    tets = np.ascontiguousarray(tets, dtype=np.int64)
    n = tets.shape[0]
    vol = signed_volumes(points, tets)
    bad = np.flatnonzero(vol <= 1e-12 * np.abs(vol).mean())
    if bad.size:
        raise ValueError(f"{bad.size} inverted or degenerate tets (first: tet {bad[0]}, volume {vol[bad[0]]:.3e} m3)")

    # split nodes: node k*n + e is corner k of tet e
    x0 = np.ascontiguousarray(points[tets.T.reshape(-1)].T)

    # shape-function gradients: row k of g = grad N_{k+1}
    g = shape_gradients(points, tets)
    grad = np.ascontiguousarray(g.reshape(n, 9).T)  # index 3*(k-1) + j

    # faces: 4 per tet, the face opposite corner k
    corner_idx = FACE_CORNERS  # (4, 3)
    face_nodes_all = tets[:, corner_idx]  # (n, 4, 3) mesh node ids
    area_vec = np.cross(
        points[face_nodes_all[..., 1]] - points[face_nodes_all[..., 0]],
        points[face_nodes_all[..., 2]] - points[face_nodes_all[..., 0]],
    )
    area_all = 0.5 * np.sqrt(_dot3(area_vec, area_vec))  # (n, 4)
    h_min = 3.0 * vol / area_all.max(axis=1)

    key = np.sort(face_nodes_all.reshape(-1, 3), axis=1)
    order = np.lexsort(key.T[::-1])
    key_sorted = key[order]
    same = np.all(key_sorted[1:] == key_sorted[:-1], axis=1)
    first = np.flatnonzero(same)
    if np.any(same[1:] & same[:-1]):
        raise ValueError("a face is shared by more than two tets: the mesh is not a valid tet mesh")
    ga, gb = order[first], order[first + 1]  # global face slots (tet*4 + k)
    # side A = the lower block index, faces ordered by it: the spring pass then streams
    # through block A's nodes (memory locality: the step is memory-bandwidth bound)
    ga, gb = np.minimum(ga, gb), np.maximum(ga, gb)
    by_a = np.argsort(ga, kind="stable")
    ga, gb = ga[by_a], gb[by_a]
    ta, ka = ga // 4, ga % 4
    tb = gb // 4
    nf = ta.size

    # springs: vertex i of A's face (outward order) and the same mesh node in B
    verts = face_nodes_all[ta, ka]  # (nf, 3) mesh node ids
    corners_a = corner_idx[ka]  # (nf, 3) corner index in A
    spring_a = (corners_a * n + ta[:, None]).reshape(-1).astype(np.int32)
    tb_nodes = tets[tb]  # (nf, 4)
    corners_b = np.argmax(tb_nodes[:, None, :] == verts[:, :, None], axis=2)  # (nf, 3)
    spring_b = (corners_b * n + tb[:, None]).reshape(-1).astype(np.int32)
    face_nodes = np.ascontiguousarray(spring_a.reshape(nf, 3).T)

    face_area = area_all[ta, ka]
    # characteristic length: mean of the two blocks' altitudes over the face, L = 3V/A
    length = 0.5 * (3.0 * vol[ta] / face_area + 3.0 * vol[tb] / face_area)
    spring_area = np.repeat(face_area / 3.0, 3)
    spring_length = np.repeat(length, 3)

    # node -> springs (each node lies on at most 3 faces of its block)
    ns = spring_a.size
    node_ids = np.concatenate([spring_a, spring_b])
    springs = np.concatenate([np.arange(ns), np.arange(ns)])
    signs = np.concatenate([-np.ones(ns, np.int8), np.ones(ns, np.int8)])
    order = np.argsort(node_ids, kind="stable")
    node_ids, springs, signs = node_ids[order], springs[order], signs[order]
    start = np.searchsorted(node_ids, node_ids, side="left")
    slot = np.arange(node_ids.size) - start
    node_spring = np.full((3, 4 * n), ns, np.int32)
    node_sign = np.zeros((3, 4 * n), np.int8)
    node_spring[slot, node_ids] = springs
    node_sign[slot, node_ids] = signs

    # block -> its interfaces (gathers of per-block data by the faces need the inverse map)
    block_faces = np.full((4, n), -1, np.int32)
    block_faces[ka, ta] = np.arange(nf)
    block_faces[gb % 4, tb] = np.arange(nf)

    return Blocks(
        n_tets=n,
        x0=x0,
        tets=tets,
        volume=vol,
        grad=grad,
        h_min=h_min,
        face_tets=np.stack([ta, tb], axis=1),
        face_nodes=face_nodes,
        face_area=face_area,
        spring_a=spring_a,
        spring_b=spring_b,
        spring_area=spring_area,
        spring_length=spring_length,
        node_spring=node_spring,
        node_sign=node_sign,
        block_faces=block_faces,
    )
