"""Horizon maps of height fields (Max 1988; Sloan & Cohen 2000) — host side.

``horizon_map(height, texel_size)`` returns, per texel and per azimuth φ_k = 2πk/K (tangent space,
from +u towards +v, +v up the image), the elevation angle of the horizon in radians: a light in
that direction is self-shadowed when its elevation above the tangent plane is lower. The exact
rule is in `warpbump.kernels.horizon`.

``mesh_horizon_map(low, height)`` measures the same angles through a low mesh (what a bake
writes): the base's curvature and its UV seams are accounted for, and the angles are signed.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..geometry.mesh import Mesh
from ..geometry.surface import DeviceSurface, surface_derivatives
from ..kernels.horizon import horizon_kernel, mesh_horizon_kernel
from ..runtime.device import resolve_device
from ..runtime.launch import launch_in_row_chunks
from ..types import BorderMode, InputError
from .smooth_base import over_smooth_base, texel_base_points


def horizon_map(
    height: np.ndarray,
    texel_size: float | np.ndarray,
    *,
    directions: int = 8,
    max_distance: int = 32,
    border: BorderMode | str = BorderMode.WRAP,
    device: str | None = None,
) -> np.ndarray:
    """Horizon angles of a height field.

    Args:
        height: (H, W) heights in world units (mesh units for a baked height map).
        texel_size: world size of one texel, a scalar or (H, W) per texel (baked atlases vary).
        directions: K azimuths (Sloan & Cohen use 8).
        max_distance: how far to look, in texels.
        border: wrap (tiling) or clamp outside the image.

    Returns:
        (H, W, K) float32 horizon elevation angles in radians, in [0, π/2).

    Raises:
        InputError: bad shapes, non-finite values, non-positive sizes or counts.
    """
    h = np.asarray(height)
    if h.ndim != 2 or min(h.shape) < 1:
        raise InputError(f"height field must be 2-D (H, W), got shape {h.shape}")
    if not np.isfinite(h).all():
        raise InputError("height field contains NaN or infinite values")
    size = np.broadcast_to(np.asarray(texel_size, dtype=np.float32), h.shape)
    if not np.isfinite(size).all() or (size <= 0).any():
        raise InputError("texel_size must be positive and finite everywhere")
    if directions < 1 or max_distance < 1:
        raise InputError("directions and max_distance must be ≥ 1")
    border = BorderMode(border)
    dev = resolve_device(device)
    h_wp = wp.array(np.ascontiguousarray(h, dtype=np.float32), dtype=float, device=dev)
    s_wp = wp.array(np.ascontiguousarray(size), dtype=float, device=dev)
    out = wp.empty((*h.shape, directions), dtype=float, device=dev)
    inputs = [h_wp, s_wp, int(directions), int(max_distance), int(border == BorderMode.WRAP)]
    rows, cols = h.shape

    def launch(row0: int, n_rows: int) -> None:
        dim = (n_rows, cols, directions)
        wp.launch(horizon_kernel, dim=dim, inputs=[*inputs, row0], outputs=[out], device=dev)

    launch_in_row_chunks(dev, rows, launch)
    return out.numpy()


def mesh_horizon_map(
    low: Mesh,
    height: np.ndarray,
    *,
    directions: int = 8,
    max_distance: int = 32,
    device: str | None = None,
) -> np.ndarray:
    """Signed horizon angles of the displaced surface of `low`, measured on the mesh
    (`kernels.horizon.mesh_horizon_kernel`).

    Args:
        low: the low mesh, with UVs; its shading normals are the n̂ of the height convention.
        height: (H, W) signed distances along n̂ in mesh units (the bake's height map, padded so
            that bilinear reads at chart borders see chart values).
        directions: K azimuths. max_distance: how far to look, in texels (of each texel's face).

    Returns:
        (H, W, K) float32 horizon elevations in radians, in [−π/2, π/2), relative to the tangent
        plane of n̂; 0 for texels outside every chart.

    Raises:
        InputError: bad shapes, non-finite heights, non-positive counts.
    """
    h = np.asarray(height)
    if h.ndim != 2 or min(h.shape) < 1:
        raise InputError(f"height field must be 2-D (H, W), got shape {h.shape}")
    if not np.isfinite(h).all():
        raise InputError("height field contains NaN or infinite values")
    if directions < 1 or max_distance < 1:
        raise InputError("directions and max_distance must be ≥ 1")
    dev = resolve_device(device)
    rows, cols = h.shape
    faces, barys = texel_base_points(low, cols, rows, dev)
    surface = DeviceSurface(low, dev, smooth_base=True)
    pu, pv = surface_derivatives(low)
    step = max(float(np.linalg.norm(pu, axis=1).max()) / cols, float(np.linalg.norm(pv, axis=1).max()) / rows)
    # the walk's samples lie within max_distance steps of the texel's base point, and the
    # surface within max|height| of the mesh: the closest low face is never farther than that
    query = float((max_distance + 1) * step + np.abs(h).max()) or 1.0
    # measured from the smooth base, the heights read between texel centres have no ridge at
    # the low edges (the walk's nearest samples would turn one into a wrong horizon)
    smooth = over_smooth_base(surface, faces, barys, h)
    h_wp = wp.array(smooth, dtype=float, device=dev)
    out = wp.zeros((rows, cols, directions), dtype=float, device=dev)
    faces_wp = wp.array(np.ascontiguousarray(faces), dtype=wp.int32, device=dev)
    barys_wp = wp.array(np.ascontiguousarray(barys), dtype=wp.vec2, device=dev)
    inputs = [surface.struct, h_wp, faces_wp, barys_wp, int(directions), int(max_distance), query]

    def launch(row0: int, n_rows: int) -> None:
        dim = (n_rows, cols, directions)
        wp.launch(mesh_horizon_kernel, dim=dim, inputs=[*inputs, row0], outputs=[out], device=dev)

    launch_in_row_chunks(dev, rows, launch)
    return out.numpy()
