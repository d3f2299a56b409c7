"""The truly displaced surface of a height map on a base mesh, as a fine triangle mesh.

This is the geometry every shading trick approximates: the shader's `ground_truth` mode ray
traces it with Warp's BVH. The base mesh is tessellated until every edge spans at most
1/`subdivision` texel of the height map and displaced once per welded position along its
smoothed normal by ``scale · (h(uv) − mid_level)`` (h bilinear, the shader's own
reconstruction) — crack-free across UV seams and chart borders. `bilinear` is the NumPy twin of
the device sampler, shared by the displacement code and the tests.
"""

from __future__ import annotations

import numpy as np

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

    `base` is tessellated (`warpbump.tessellate`, conformal, seams and charts kept together) until
    every edge spans at most 1/`subdivision` texel of the height map, then displaced
    (`warpbump.displace`: once per welded position, along its smoothed normal, by
    scale·(h − mid_level) with h bilinear). Because both steps are crack-free, so is the result —
    across UV seams and chart borders too.

    Args:
        base: mesh with UVs (the low mesh of a bake, or any base surface).
        height: (H, W) heights h ∈ [0, 1] (any real values work), row 0 at the top.
        scale, mid_level: displacement in mesh units.
        subdivision: micro-mesh vertices per texel along an edge (≥ 1).

    Returns:
        A `Mesh` with the tessellation's corner UVs and its own smooth corner normals.
    """
    from .displace import displace
    from .tessellate import tessellate

    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2:
        raise InputError(f"height map must be 2-D, got shape {h.shape}")
    if subdivision < 1:
        raise InputError("subdivision must be ≥ 1")
    base.require_uvs()
    rows, cols = h.shape
    dense = tessellate(base, texel_density=(cols * subdivision, rows * subdivision), max_levels=24)
    result = displace(
        dense,
        h.astype(np.float32),
        scale=scale,
        mid_level=mid_level,
        wrap=wrap,
        keep_hard_edges=False,
        device=device,
    )
    micro = result.mesh
    micro.name = f"{base.name}_displaced"
    return micro
