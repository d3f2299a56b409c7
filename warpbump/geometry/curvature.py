"""Signed mean curvature of a triangle mesh, per vertex: the cotangent Laplacian of the positions
(Meyer, Desbrun, Schröder & Barr 2003, with barycentric vertex areas), Δx ≈ −2H·n, so
H = −(Δx · n)/2 with n the angle-weighted vertex normal. Convex (a sphere seen from outside) is
positive, 1/r on a sphere of radius r; concave is negative; a plane is 0. Vertices on an open
boundary, where the Laplacian is incomplete, get 0."""

from __future__ import annotations

import numpy as np

from .mesh import Mesh


def mean_curvature(mesh: Mesh) -> np.ndarray:
    """(V,) float64 signed mean curvature at each vertex, 1/mesh units (see the module docstring)."""
    p = mesh.positions
    f = mesh.faces
    n_v = mesh.n_vertices
    laplace = np.zeros((n_v, 3))
    area = np.zeros(n_v)
    corners = p[f]  # (F, 3, 3)
    face_area = mesh.face_areas()
    for k in range(3):
        i, j, m = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
        # the cotangent of the angle at corner k weighs the opposite edge (j, m)
        a = corners[:, (k + 1) % 3] - corners[:, k]
        b = corners[:, (k + 2) % 3] - corners[:, k]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        cot = np.divide(np.einsum("ij,ij->i", a, b), cross, out=np.zeros(len(f)), where=cross > 0)
        edge = p[m] - p[j]
        np.add.at(laplace, j, (cot / 2)[:, None] * edge)
        np.add.at(laplace, m, -(cot / 2)[:, None] * edge)
        np.add.at(area, i, face_area / 3)
    laplace = np.divide(laplace, area[:, None], out=np.zeros_like(laplace), where=area[:, None] > 0)
    h = -0.5 * np.einsum("ij,ij->i", laplace, mesh.vertex_normals())
    h[boundary_vertices(mesh)] = 0.0
    return h


def boundary_vertices(mesh: Mesh) -> np.ndarray:
    """Indices of the vertices on an edge that only one face has."""
    edges = np.sort(
        np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]], mesh.faces[:, [2, 0]]]), axis=1
    )
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    return np.unique(unique[counts == 1])
