"""Float64 oracle of the smooth base (`kernels.onmesh.smooth_offset`) and of heights measured
from it, for the tests that need one."""

from __future__ import annotations

import numpy as np

from warpbump.baking.dilation import Dilation
from warpbump.baking.smooth_base import texel_base_points
from warpbump.runtime.device import resolve_device


def o_smooth_offset(p: np.ndarray, n: np.ndarray, b: np.ndarray) -> np.ndarray:
    """φ(b) = ½·Σ_k b_k·((P_k − P(b))·n_k)·(n_k·n̂(b)): p, n (..., 3, 3) corner positions and
    unit corner normals, b (..., 3) barycentrics; n̂(b) the normalised interpolated normal."""
    x = np.einsum("...k,...kc->...c", b, p)
    nh = np.einsum("...k,...kc->...c", b, n)
    nh = nh / np.linalg.norm(nh, axis=-1, keepdims=True)
    along = np.einsum("...kc,...kc->...k", p - x[..., None, :], n)
    toward = np.einsum("...kc,...c->...k", n, nh)
    return 0.5 * np.einsum("...k,...k,...k->...", b, along, toward)


def o_offset_at(mesh, faces: np.ndarray, bary2: np.ndarray) -> np.ndarray:
    """`o_smooth_offset` at points (face, (b0, b1)) of `mesh` (its float32 shading normals, as
    uploaded); 0 where face is −1."""
    f = np.asarray(faces)
    b2 = np.asarray(bary2, dtype=np.float64)
    b = np.concatenate([b2, 1.0 - b2.sum(axis=-1, keepdims=True)], axis=-1)
    safe = np.where(f >= 0, f, 0)
    p = mesh.positions.astype(np.float32).astype(np.float64)[mesh.faces[safe]]
    n = mesh.shading_normals().astype(np.float32).astype(np.float64)[safe]
    return np.where(f >= 0, o_smooth_offset(p, n, b), 0.0)


def o_heights_over_smooth_base(mesh, signed: np.ndarray) -> np.ndarray:
    """signed − φ at every texel centre a face covers, the rest padded from the nearest one."""
    faces, bary = texel_base_points(mesh, signed.shape[1], signed.shape[0], resolve_device("cpu"))
    covered = faces >= 0
    over = np.where(covered, signed - o_offset_at(mesh, faces, bary), 0.0)
    return Dilation(covered, None, device="cpu").apply(over)
