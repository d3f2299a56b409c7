"""Horizon maps of height fields (Max 1988; Sloan & Cohen 2000) — host side.

``horizon_map(height, texel_size)`` returns, per texel and per azimuth φ_k = 2πk/K (tangent space,
from +u towards +v, +v up the image), the elevation angle of the horizon in radians: a light in
that direction is self-shadowed when its elevation above the tangent plane is lower. The exact
rule is in `warpbump.kernels.horizon`.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels.horizon import horizon_kernel
from ..runtime.device import resolve_device
from ..runtime.launch import launch_in_row_chunks
from ..types import BorderMode, InputError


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
