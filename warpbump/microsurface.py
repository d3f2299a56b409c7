"""The truly displaced surface of a height map on a base mesh, as a fine triangle mesh.

This is the geometry every shading trick approximates: the shader's `ground_truth` mode ray
traces it with Warp's BVH. A regular grid of UV points (the height map's texel *corners*, times
`subdivision` per texel, so the grid covers [0, 1]² exactly) is located on the base mesh's UV
atlas; each located point moves along the base mesh's smoothed normal by
``scale · (h(uv) − mid_level)`` (h bilinear, the shader's own reconstruction); grid cells whose
four corners lie in one UV chart become two triangles facing the base normal.
"""

from __future__ import annotations

import numpy as np

from .atlas import UVRasterizer, uv_charts
from .mesh import Mesh
from .types import InputError


def bilinear(image: np.ndarray, uv: np.ndarray, wrap: bool) -> np.ndarray:
    """NumPy float64 twin of `kernels.sampling.sample_bilinear`: image (H, W[, C]) at uv (..., 2)."""
    img = np.asarray(image, dtype=np.float64)
    rows, cols = img.shape[:2]
    x = uv[..., 0] * cols - 0.5
    y = (1.0 - uv[..., 1]) * rows - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    tx, ty = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    if wrap:
        xs, ys = [x0 % cols, (x0 + 1) % cols], [y0 % rows, (y0 + 1) % rows]
    else:
        xs = [np.clip(x0, 0, cols - 1), np.clip(x0 + 1, 0, cols - 1)]
        ys = [np.clip(y0, 0, rows - 1), np.clip(y0 + 1, 0, rows - 1)]
    if img.ndim == 3:
        tx, ty = tx[..., None], ty[..., None]
    top = img[ys[0], xs[0]] * (1 - tx) + img[ys[0], xs[1]] * tx
    bottom = img[ys[1], xs[0]] * (1 - tx) + img[ys[1], xs[1]] * tx
    return top * (1 - ty) + bottom * ty


def displaced_micro_mesh(
    base: Mesh,
    height: np.ndarray,
    scale: float,
    mid_level: float = 0.0,
    *,
    subdivision: int = 1,
    wrap: bool = True,
    device: str | None = None,
) -> Mesh:
    """The micro-mesh of `base` displaced by `height`.

    Args:
        base: mesh with UVs (the low mesh of a bake, or any base surface).
        height: (H, W) heights h ∈ [0, 1] (any real values work), row 0 at the top.
        scale, mid_level: displacement = scale·(h − mid_level) along the smoothed normal, in mesh
            units.
        subdivision: grid points per texel along u and v (1 = one vertex per texel corner).

    Returns:
        A `Mesh` whose corner UVs are the grid UVs and whose corner normals are its own smooth
        (angle-weighted) normals.
    """
    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2:
        raise InputError(f"height map must be 2-D, got shape {h.shape}")
    if subdivision < 1:
        raise InputError("subdivision must be ≥ 1")
    rows, cols = h.shape
    gw, gh = cols * subdivision + 1, rows * subdivision + 1
    gu, gv = np.meshgrid(np.arange(gw) / (gw - 1), 1.0 - np.arange(gh) / (gh - 1))  # grid row 0 = top
    uv = np.stack([gu, gv], axis=-1).reshape(-1, 2)
    locator = UVRasterizer(base, cols, rows, 1, device)
    face, bary = locator.locate(uv, tolerance=1e-9)
    ok = face >= 0
    if not ok.any():
        raise InputError(f"no grid point of the height map lies on mesh {base.name!r}'s UV atlas")
    f = np.maximum(face, 0)
    w = np.stack([bary[:, 0], bary[:, 1], 1.0 - bary[:, 0] - bary[:, 1]], axis=-1).astype(np.float64)[
        ..., None
    ]
    base_pos = (base.corner_positions()[f] * w).sum(axis=1)
    normal = (base.smooth_corner_normals()[f] * w).sum(axis=1)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    disp = scale * (bilinear(h, uv, wrap) - mid_level)
    pos = base_pos + normal * disp[:, None]

    chart, _ = uv_charts(base)
    vchart = np.where(ok, chart[f], -1).reshape(gh, gw)
    idx = np.arange(gh * gw).reshape(gh, gw)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]  # tl, tr, br, bl
    ca = vchart[:-1, :-1]
    same = (ca >= 0) & (ca == vchart[:-1, 1:]) & (ca == vchart[1:, 1:]) & (ca == vchart[1:, :-1])
    a, b, c, d = a[same], b[same], c[same], d[same]
    # (bl, br, tr) and (bl, tr, tl) are counter-clockwise in UV (v up); flip where the chart is
    # mirrored so every triangle faces along the base normal
    tris = np.concatenate([np.stack([d, c, b], 1), np.stack([d, b, a], 1)])
    geo = np.cross(pos[tris[:, 1]] - pos[tris[:, 0]], pos[tris[:, 2]] - pos[tris[:, 0]])
    flip = np.einsum("ij,ij->i", geo, normal[tris].sum(axis=1)) < 0
    tris[flip] = tris[flip][:, ::-1]
    used, remap = np.unique(tris, return_inverse=True)
    faces = remap.reshape(-1, 3)
    micro = Mesh(pos[used], faces, uv[used][faces], None, name=f"{base.name}_displaced")
    return micro.replace(corner_normals=micro.smooth_corner_normals())
