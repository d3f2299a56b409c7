"""Normal ↔ colour encoding on the host (NumPy); the device versions are in `kernels.encoding`.

Convention (ARCHITECTURE.md): a unit tangent-space normal n is stored as rgb = n·0.5 + 0.5,
linear (never sRGB), so the flat normal (0, 0, 1) is (0.5, 0.5, 1.0), which the PNG writer turns
into (128, 128, 255) at 8 bits and (32768, 32768, 65535) at 16 bits. Green is +Y (OpenGL,
towards +v) by default; the DirectX convention stores g = 1 − g_gl, i.e. it encodes −n_y.
"""

from __future__ import annotations

import numpy as np

from .types import GreenConvention, InputError

_GREEN_ALIASES = {
    "gl": GreenConvention.GL,
    "opengl": GreenConvention.GL,
    "dx": GreenConvention.DX,
    "directx": GreenConvention.DX,
}


def parse_green(green: GreenConvention | str) -> GreenConvention:
    """Return the GreenConvention for an enum value or a name ("gl"/"opengl", "dx"/"directx").

    Raises:
        InputError: an unknown name.
    """
    if isinstance(green, GreenConvention):
        return green
    if isinstance(green, str) and green.strip().lower() in _GREEN_ALIASES:
        return _GREEN_ALIASES[green.strip().lower()]
    raise InputError(f"unknown green convention {green!r}; use 'gl' (OpenGL, +Y) or 'dx' (DirectX, -Y)")


def _last_axis_3(arr: np.ndarray, what: str) -> None:
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise InputError(f"{what} must have shape (..., 3), got {arr.shape}")


def encode_normals(n: np.ndarray, green: GreenConvention | str = GreenConvention.GL) -> np.ndarray:
    """Encode tangent-space normals as linear colours.

    Args:
        n: (..., 3) normals (expected unit length; not renormalised here), in the OpenGL
            tangent frame: x along +u (tangent), y along +v (bitangent), z out of the surface.
        green: output convention; DX stores the green channel flipped.

    Returns:
        (..., 3) float32 rgb = n·0.5 + 0.5 (DX: g = 0.5 − n_y·0.5 = 1 − g_gl), clipped to [0, 1].
    """
    convention = parse_green(green)
    n = np.asarray(n)
    _last_axis_3(n, "normals")
    n = n.astype(np.float32)
    if convention is GreenConvention.DX:
        n = n * np.array([1.0, -1.0, 1.0], dtype=np.float32)
    # 0·0.5 + 0.5 is exactly 0.5 in float32, so a flat normal encodes exactly (0.5, 0.5, 1).
    return np.clip(n * np.float32(0.5) + np.float32(0.5), 0.0, 1.0)


def decode_normals(rgb: np.ndarray, green: GreenConvention | str = GreenConvention.GL) -> np.ndarray:
    """Decode linear colours to unit tangent-space normals (OpenGL frame, see `encode_normals`).

    Args:
        rgb: (..., 3) colours; float in [0, 1], or uint8/uint16 samples as read from a PNG
            (divided by 255 / 65535 first). Extra channels are not accepted: slice off alpha.
        green: the convention the colours were stored in.

    Returns:
        (..., 3) float32 unit normals: n = normalize(2·rgb − 1), with n_y negated for DX. A
        colour that decodes to a zero vector (e.g. (0.5, 0.5, 0.5)) gives the flat normal (0, 0, 1).
    """
    convention = parse_green(green)
    rgb = np.asarray(rgb)
    _last_axis_3(rgb, "colours")
    if rgb.dtype in (np.uint8, np.uint16):
        values = rgb.astype(np.float64) / float(np.iinfo(rgb.dtype).max)
    elif rgb.dtype.kind == "f":
        values = rgb.astype(np.float64)
    else:
        raise InputError(f"colours must be float, uint8 or uint16, got {rgb.dtype}")
    n = values * 2.0 - 1.0
    if convention is GreenConvention.DX:
        n[..., 1] = -n[..., 1]
    return unit_or_flat(n)


def unit_or_flat(n: np.ndarray) -> np.ndarray:
    """(..., 3) vectors normalised to float32 unit normals; a zero vector (an unbaked texel of a
    normal map) becomes the flat normal (0, 0, 1), as the peers' bakers fill them."""
    n = np.asarray(n, dtype=np.float64)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    zero = length[..., 0] < 1e-12
    n = np.divide(n, length, out=np.zeros_like(n), where=length >= 1e-12)
    n[zero] = (0.0, 0.0, 1.0)
    return n.astype(np.float32)


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """The inverse of `linear_to_srgb` (IEC 61966-2-1): sRGB-encoded values in [0, 1] → linear,
    for colour textures (albedo) stored as sRGB PNG."""
    x = np.asarray(rgb)
    x = x.astype(np.result_type(x.dtype, np.float32), copy=False)  # float32 stays float32
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(rgb: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) for display images; maps are never encoded so."""
    x = np.clip(np.asarray(rgb, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)
