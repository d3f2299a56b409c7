"""A low mesh on a Warp device as the shading kernels read it: its BVH and the arrays of a
`kernels.onmesh.Surface` (per-corner UVs, shading normals and MikkTSpace tangents; per-face
∂P/∂u, ∂P/∂v and neighbours). The renderer and the horizon bake build it the same way, here.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels import onmesh
from .mesh import Mesh
from .tangents import compute_tangents


def surface_derivatives(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Per-face ∂P/∂u and ∂P/∂v (F, 3), world units per UV unit, from positions and UVs.
    Faces with zero UV area get the MikkTSpace-like fallback of zero derivatives."""
    p = mesh.corner_positions()
    uv = mesh.require_uvs()
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    safe = np.where(np.abs(det) > 1e-20, det, 1.0)
    pu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) / safe[:, None]
    pv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) / safe[:, None]
    bad = np.abs(det) <= 1e-20
    pu[bad] = 0.0
    pv[bad] = 0.0
    return pu, pv


def face_neighbors(mesh: Mesh) -> np.ndarray:
    """(F, 3) int32: the face across the edge opposite each corner k of each face (the edge
    between corners k + 1 and k + 2), −1 on a boundary. Adjacency is geometric: corners at equal
    positions count as one vertex, so a UV seam (vertices split for their UVs) is crossed. Where
    more than two faces share an edge, the first two (by face and corner order) are paired."""
    _, welded = np.unique(mesh.positions, axis=0, return_inverse=True)
    w = welded.reshape(-1)[mesh.faces].astype(np.int64)  # (F, 3) welded vertex ids
    n_faces = len(w)
    a = np.stack([w[:, 1], w[:, 2], w[:, 0]], axis=1)  # the edge opposite corner k: (k+1, k+2)
    b = np.stack([w[:, 2], w[:, 0], w[:, 1]], axis=1)
    keys = (np.minimum(a, b) * (int(w.max()) + 1) + np.maximum(a, b)).reshape(-1)
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    same_next = np.zeros(len(sk), dtype=bool)
    same_next[:-1] = sk[:-1] == sk[1:]
    first = np.ones(len(sk), dtype=bool)
    first[1:] = sk[1:] != sk[:-1]
    i = np.nonzero(same_next & first)[0]  # the first two half-edges of every shared edge
    out = np.full(3 * n_faces, -1, dtype=np.int64)
    out[order[i]] = order[i + 1] // 3
    out[order[i + 1]] = order[i] // 3
    return out.reshape(n_faces, 3).astype(np.int32)


class DeviceSurface:
    """`mesh` (with UVs) on device `device`: ``bvh`` (a `wp.Mesh` of its triangles) and
    ``struct``, the `kernels.onmesh.Surface` that points at it. Keep this object alive while a
    kernel uses the struct: it owns the arrays. `smooth_base`: the height fields the kernels get
    with it are measured from the mesh's smooth base (`warpbump.baking.smooth_base`), not from
    its faces. `tangent_basis`: the frame of the tangent-space maps (`compute_tangents`)."""

    def __init__(self, mesh: Mesh, device, *, smooth_base: bool = True, tangent_basis="auto"):
        uv = mesh.require_uvs()
        self.points = wp.array(mesh.positions.astype(np.float32), dtype=wp.vec3, device=device)
        self.indices = wp.array(mesh.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=device)
        self.bvh = wp.Mesh(points=self.points, indices=self.indices)
        pu, pv = surface_derivatives(mesh)
        s = onmesh.Surface()
        s.mesh = self.bvh.id
        s.uvs = wp.array(uv.reshape(-1, 2).astype(np.float32), dtype=wp.vec2, device=device)
        s.normals = wp.array(
            mesh.shading_normals().reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=device
        )
        tangents = compute_tangents(mesh, tangent_basis)
        s.tangents = wp.array(tangents.reshape(-1, 4), dtype=wp.vec4, device=device)
        s.face_pu = wp.array(pu.astype(np.float32), dtype=wp.vec3, device=device)
        s.face_pv = wp.array(pv.astype(np.float32), dtype=wp.vec3, device=device)
        s.neighbors = wp.array(face_neighbors(mesh), dtype=wp.vec3i, device=device)
        s.smooth_base = int(smooth_base)
        s.base_reach = _base_reach(s, mesh.n_faces, device) if smooth_base else 0.0
        self.struct = s


# barycentrics (b0, b1) where `_base_reach` samples each face: φ is nearly quadratic in b and 0
# at the corners, so its extremes lie near the centroid and the edge midpoints
_REACH_SAMPLES = np.array(
    [[1 / 3, 1 / 3], [0.5, 0.5], [0.0, 0.5], [0.5, 0.0], [2 / 3, 1 / 6], [1 / 6, 2 / 3], [1 / 6, 1 / 6]]
)


def _base_reach(struct: onmesh.Surface, n_faces: int, device) -> float:
    """A bound on |φ| over the mesh (`kernels.onmesh.smooth_offset`): its largest value at
    `_REACH_SAMPLES` of every face, with a quarter more for what lies between them."""
    k = len(_REACH_SAMPLES)
    faces = np.repeat(np.arange(n_faces, dtype=np.int32), k)
    bary = np.tile(_REACH_SAMPLES, (n_faces, 1)).astype(np.float32)
    out = wp.empty(len(faces), dtype=float, device=device)
    wp.launch(
        onmesh.smooth_offset_kernel,
        dim=len(faces),
        inputs=[
            struct,
            wp.array(faces, dtype=wp.int32, device=device),
            wp.array(bary, dtype=wp.vec2, device=device),
        ],
        outputs=[out],
        device=device,
    )
    return 1.25 * float(np.abs(out.numpy()).max(initial=0.0))
