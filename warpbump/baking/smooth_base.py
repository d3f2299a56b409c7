"""Heights over the smooth base (issue 20, item 4): the bake's height map measures the high
surface from the FLAT low faces along n̂, so on a smooth mesh it has a slope jump at every low
edge (the faces' crease), which every bilinear read rounds off into a ridge. Measured instead
from the smooth base of `kernels.onmesh.smooth_offset` (Phong tessellation of the low mesh,
α = ½), the same surface is a height field without those jumps; the base's own height φ is
evaluated exactly wherever a kernel needs it.

``heights_over_smooth_base(low, height)`` turns a bake's height map into that one; the bake's
files keep the signed distances from the faces (CONVENTIONS.md, "height").
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..geometry.atlas import rasterize_texels
from ..geometry.mesh import Mesh
from ..geometry.surface import DeviceSurface
from ..kernels.onmesh import smooth_offset_kernel
from ..runtime.device import resolve_device
from .dilation import Dilation


def texel_base_points(low: Mesh, width: int, height: int, device) -> tuple[np.ndarray, np.ndarray]:
    """The low face under each texel centre (border texels: the nearest face) and its
    barycentrics (b0, b1): (H, W) int32, −1 outside every chart; (H, W, 2) float32."""
    texels = rasterize_texels(low, width, height, samples=1, device=device.alias)
    return texels.face[:, :, 0], texels.bary[:, :, 0]


def base_offsets(surface: DeviceSurface, faces: np.ndarray, barys: np.ndarray) -> np.ndarray:
    """φ, the smooth base's height above the faces (`kernels.onmesh.smooth_offset`), at surface
    points given by face (any shape, int, −1: none → 0) and barycentrics (same shape + (2,)):
    float32 of the faces' shape."""
    face = np.ascontiguousarray(faces, dtype=np.int32)
    dev = surface.points.device
    out = wp.empty(face.size, dtype=float, device=dev)
    wp.launch(
        smooth_offset_kernel,
        dim=face.size,
        inputs=[
            surface.struct,
            wp.array(face.reshape(-1), dtype=wp.int32, device=dev),
            wp.array(np.ascontiguousarray(barys, dtype=np.float32).reshape(-1, 2), dtype=wp.vec2, device=dev),
        ],
        outputs=[out],
        device=dev,
    )
    return out.numpy().reshape(face.shape)


def heights_over_smooth_base(low: Mesh, height: np.ndarray, *, device: str | None = None) -> np.ndarray:
    """(H, W) float32: signed distances along n̂ from the smooth base of `low`, h − φ, on every
    texel whose centre (or square, at a chart border) a face covers; the other texels take the
    value of the nearest such texel (`Dilation`), as the bake pads its own maps.

    Args:
        low: the low mesh with UVs (its shading normals are the n̂ of the height convention).
        height: (H, W) signed distances from the faces along n̂ (the bake's height map), mesh units.
    """
    dev = resolve_device(device)
    h = np.asarray(height)
    faces, barys = texel_base_points(low, h.shape[1], h.shape[0], dev)
    return over_smooth_base(DeviceSurface(low, dev), faces, barys, h)


def over_smooth_base(
    surface: DeviceSurface, faces: np.ndarray, barys: np.ndarray, height: np.ndarray
) -> np.ndarray:
    """`heights_over_smooth_base` for a surface on its device and the texels' base points."""
    h = np.ascontiguousarray(height, dtype=np.float32)
    phi = base_offsets(surface, faces, barys)
    covered = faces >= 0
    if not covered.any():
        return h.copy()
    return Dilation(covered, None, device=surface.points.device.alias).apply(np.where(covered, h - phi, 0.0))
