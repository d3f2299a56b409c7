"""Height fields → tangent-space normal maps (host side; the kernel is `kernels.heightfield`).

Conventions: ``height[row, col]`` with row 0 the TOP of the texture; normals are in the OpenGL
tangent frame (x = +u = increasing column, y = +v = decreasing row, z = out of the surface), unit
length. Green conversion (DirectX) happens only when encoding (`warpbump.encoding`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import warp as wp

from ..kernels.heightfield import height_to_normal_kernel
from ..runtime.device import resolve_device
from ..types import BorderMode, InputError

UNITS = ("texels", "world")


def parse_border(border: BorderMode | str) -> BorderMode:
    """Return the BorderMode for an enum value or its name ("wrap", "clamp").

    Raises:
        InputError: an unknown name.
    """
    if isinstance(border, BorderMode):
        return border
    try:
        return BorderMode(str(border).strip().lower())
    except ValueError:
        names = ", ".join(m.value for m in BorderMode)
        raise InputError(f"unknown border mode {border!r}; use one of {names}") from None


def _texel_steps(units: str, texel_size: float | Sequence[float] | None) -> tuple[float, float]:
    """(dx, dy): texel size along u and v in the units of the height values."""
    if units not in UNITS:
        raise InputError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    if units == "texels":
        if texel_size is not None:
            raise InputError("texel_size applies only to units='world'")
        return 1.0, 1.0
    if texel_size is None:
        raise InputError("units='world' needs texel_size=(du, dv), world units per texel")
    size = np.atleast_1d(np.asarray(texel_size, dtype=np.float64))
    if size.shape == (1,):
        size = np.repeat(size, 2)
    if size.shape != (2,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise InputError(f"texel_size must be one or two positive finite numbers, got {texel_size!r}")
    return float(size[0]), float(size[1])


def _check_height(height: np.ndarray) -> np.ndarray:
    """Validate a height field and return it as contiguous float32 (H, W)."""
    arr = np.asarray(height)
    if arr.ndim != 2:
        raise InputError(f"height field must be 2-D (H, W), got shape {arr.shape}")
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InputError(f"height field must be at least 2×2 texels, got {arr.shape[1]}×{arr.shape[0]}")
    if arr.dtype.kind not in "fiu":
        raise InputError(f"height field must be numeric, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise InputError("height field contains NaN or infinite values")
    return arr


def normals_from_height(
    height: np.ndarray,
    *,
    strength: float = 1.0,
    units: str = "texels",
    texel_size: float | Sequence[float] | None = None,
    border: BorderMode | str = "wrap",
    device: str | None = None,
) -> np.ndarray:
    """Tangent-space normals of a height field by central differences.

    Args:
        height: (H, W) heights, H, W ≥ 2; row 0 is the top of the texture. Converted to float32.
        strength: multiplies the heights (any finite number; negative inverts, 0 gives flat).
        units: "texels": heights are measured in texel widths (a height step of 1 between
            neighbours is a 45° slope when strength = 1); dx = dy = 1. "world": heights are in
            world units and ``texel_size`` gives the texel size along u and v in the same units.
        texel_size: (du, dv) world units per texel (or one number for both); only with "world".
        border: "wrap" (tiling texture) or "clamp" (one-sided differences at the edges).
        device: Warp device name; None = Warp's default.

    Returns:
        (H, W, 3) float32 unit normals, OpenGL frame: n ∝ (−s·∂h/∂u, −s·∂h/∂v, 1) with +u along
        increasing column and +v along decreasing row.

    Raises:
        InputError: a non-2-D, too small, non-numeric or non-finite height field, a non-finite
            strength, bad units/texel_size/border, or an unknown device.
    """
    h = _check_height(height)
    if not isinstance(strength, (int, float, np.integer, np.floating)) or not math.isfinite(strength):
        raise InputError(f"strength must be a finite number, got {strength!r}")
    dx, dy = _texel_steps(units, texel_size)
    mode = parse_border(border)
    dev = resolve_device(device)
    out = normals_from_height_device(
        wp.array(h, dtype=float, device=dev), dx=dx, dy=dy, strength=float(strength), border=mode
    )
    return out.numpy()


def normals_from_height_device(
    height: wp.array,
    *,
    dx: float = 1.0,
    dy: float = 1.0,
    strength: float = 1.0,
    border: BorderMode | str = BorderMode.WRAP,
) -> wp.array:
    """Device-side `normals_from_height`: a float32 ``wp.array2d`` (H, W) in, a ``wp.array2d`` of
    ``wp.vec3`` (H, W) out, on the same device, no host copies. ``dx``/``dy`` are the texel sizes
    along u and v in height units (see `kernels.heightfield`). Inputs are not validated here."""
    mode = parse_border(border)
    out = wp.empty(height.shape, dtype=wp.vec3, device=height.device)
    wp.launch(
        height_to_normal_kernel,
        dim=height.shape,
        inputs=[height, float(dx), float(dy), float(strength), int(mode is BorderMode.WRAP), 0],
        outputs=[out],
        device=height.device,
    )
    return out


def demo_height_field(size: int = 512) -> np.ndarray:
    """A procedural, seamlessly tiling height field: staggered bricks with rounded edges and
    per-brick height variation, two rivets per brick, and low sinusoidal ripples.

    Args:
        size: width and height in texels (16..8192).

    Returns:
        (size, size) float32 heights in [0, 1] (1 = the highest rivet tops, 0 = mortar).
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 16 <= size <= 8192:
        raise InputError(f"demo size must be an integer from 16 to 8192, got {size!r}")
    t = (np.arange(size, dtype=np.float64) + 0.5) / size
    u, v = t[None, :], t[:, None]  # texture coordinates across columns / down rows

    # Staggered 4 × 8 bricks (2:1 in uv); odd rows shift by half a brick. Integer counts keep
    # the pattern periodic in u and v, so "wrap" borders are seamless.
    per_row, rows = 4, 8
    by = v * rows
    row_i = np.floor(by)
    fy = by - row_i
    bx = u * per_row + 0.5 * (row_i % 2)
    col_i = np.floor(bx)
    fx = bx - col_i
    edge = np.minimum(np.minimum(fx, 1 - fx) / per_row, np.minimum(fy, 1 - fy) / rows)  # uv units
    mortar, bevel = 0.004, 0.018
    s = np.clip((edge - mortar) / bevel, 0.0, 1.0)
    brick = np.sqrt(1.0 - (1.0 - s) ** 2)  # quarter-circle bevel: a rounded edge
    # A cheap deterministic hash per brick gives each one its own height.
    cell = (row_i * 7 + (col_i % per_row) * 13) % 29
    brick = brick * (0.82 + 0.18 * np.abs(np.sin(cell * 12.9898)))

    # Two dome-shaped rivets per brick, at 20 % and 80 % of its length.
    radius = 0.011
    rivets = np.zeros_like(brick)
    for cx in (0.2, 0.8):
        r2 = (((fx - cx) / per_row) ** 2 + ((fy - 0.5) / rows) ** 2) / radius**2
        rivets = np.maximum(rivets, np.sqrt(np.clip(1.0 - r2, 0.0, 1.0)))

    ripples = np.sin(2 * np.pi * (6 * u + 3 * v)) * np.sin(2 * np.pi * (2 * u - 9 * v))
    h = 0.78 * brick + 0.16 * rivets + 0.03 * (ripples + 1.0) * (brick > 0)
    h = (h - h.min()) / (h.max() - h.min())
    return h.astype(np.float32)
