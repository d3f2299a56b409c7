"""Image files ↔ NumPy arrays: PNG (8/16-bit, via pypng) and OpenEXR (half/float).

Array layout everywhere: shape (H, W) for one channel or (H, W, C) with C ∈ {3, 4}; row 0 is the
TOP row of the image (the PNG/EXR scanline order), so texel (x, y) is ``array[y, x]``. Values are
linear: no sRGB or gamma transfer is applied or written, which is what normal, height and mask
maps need.

Quantisation rule (float → PNG, no dither), with maxval = 2**bit_depth − 1::

    q = floor(clip(x, 0, 1) * maxval + 0.5 + QUANT_BIAS_LSB),   QUANT_BIAS_LSB = 1/64

computed in float64. It is round-to-nearest with a tiny upward bias (1/64 of a step) so that the
encoded flat normal 0.5 lands on 128 (8-bit) and 32768 (16-bit) even when float32 round-off
left it a few ulps below 0.5 (0.5·255 + 0.5 = 128 exactly; 0.5·65535 + 0.5 = 32768 exactly). The
bias is given in steps, not in value units: a bias of 1e-5 in value units (what Blender is said to
use for 8-bit bakes) would be 0.66 of a step at 16 bits. The cost: the worst-case rounding error is
0.5 + 1/64 steps instead of 0.5.
Reading divides by maxval, and writing what was read gives back the same integers.

Dither (optional, float → PNG): q = floor(clip(x, 0, 1) * maxval + t) with a threshold t ∈ [0, 1)
per texel, either an 8×8 Bayer matrix ("ordered") or uniform noise seeded by ``rng_seed``
("random"). For any t the error q − x·maxval lies in (−1, 1), so dither stays within ±1 step, and
a uniformly distributed t makes the mean error zero. We use a uniform (not triangular) t on purpose:
triangular noise would spread errors to ±1.5 steps. Exact levels (x = k/maxval) stay exact. Note
that an encoded flat normal is 127.5 steps at 8 bits, so dither turns it into a 127/128 pattern:
leave dither off for normal maps unless banding in smooth gradients matters more.
"""

from __future__ import annotations

import os
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..types import InputError
from .files import atomic_output, check_input_file, check_output_file

IMAGE_EXTENSIONS = (".png", ".exr")

QUANT_BIAS_LSB = 1.0 / 64.0
"""Upward bias of the float → integer rounding, in quantisation steps (see the module docstring)."""

# Largest finite float16; EXR half channels cannot hold anything bigger.
_HALF_MAX = 65504.0


def _bayer(n: int) -> np.ndarray:
    """The n×n (n a power of two) Bayer index matrix, values 0..n²−1, by the usual recursion."""
    m = np.zeros((1, 1), dtype=np.int64)
    while m.shape[0] < n:
        m = np.block([[4 * m, 4 * m + 2], [4 * m + 3, 4 * m + 1]])
    return m


# 8×8 Bayer index matrix (values 0..63); ordered-dither thresholds are (index + 0.5) / 64 ∈ (0, 1).
_BAYER8 = _bayer(8)

DITHER_MODES = ("ordered", "random")


# ----------------------------------------------------------------------------------------------
# reading


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG or EXR file as float32.

    Returns:
        (H, W) for one channel, else (H, W, C) with C ∈ {3, 4}; row 0 is the top row. PNG values
        are normalised to [0, 1] (divided by 2**bit_depth − 1); EXR values are returned as stored
        (half widened to float32). Grey+alpha PNGs become RGBA (grey copied to R, G and B).

    Raises:
        InputError: missing file, unsupported extension, or a file the decoder rejects.
    """
    data, info = read_image_raw(path)
    if info["format"] == "png":
        return (data.astype(np.float64) / float(2 ** info["bit_depth"] - 1)).astype(np.float32)
    return data.astype(np.float32)


def read_image_raw(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, Any]]:
    """Read a PNG or EXR file without any conversion of its sample values.

    Returns:
        ``(array, info)``. PNG: uint8 for bit depths ≤ 8 (values 0..2**b − 1), uint16 for 16.
        EXR: float16, float32 or uint32 as stored (float32 when the channels mix types).
        ``info`` holds ``format`` ("png"/"exr"), ``channels`` (1, 3 or 4), and ``bit_depth``
        (PNG: 1, 2, 4, 8 or 16) or ``pixel_type`` ("half", "float", "uint") and ``channel_names``
        (EXR). The shape convention is that of `read_image`.

    Raises:
        InputError: missing file, unsupported extension, or a file the decoder rejects.
    """
    path = check_input_file(path, IMAGE_EXTENSIONS, what="image")
    if path.suffix.lower() == ".png":
        return _read_png(path)
    return _read_exr(path)


def _one_line(exc: BaseException) -> str:
    """An exception as a single line of text (decoder messages sometimes span several)."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _read_png(path: Path) -> tuple[np.ndarray, dict[str, Any]]:
    import png

    try:
        width, height, rows, meta = png.Reader(filename=str(path)).read()
        dtype = np.uint16 if meta["bitdepth"] > 8 else np.uint8
        # pypng yields one array('B'/'H') or bytearray per row, in native byte order.
        flat = np.stack([np.frombuffer(row, dtype=dtype) for row in rows])
    except MemoryError:
        raise
    except Exception as exc:  # pypng raises png.Error, zlib.error, ValueError, EOFError, ...
        raise InputError(f"cannot read PNG {path}: {_one_line(exc)}") from exc
    if flat.shape != (height, width * meta["planes"]):
        raise InputError(f"cannot read PNG {path}: truncated image data")

    planes = meta["planes"]
    data = flat.reshape(height, width, planes)
    bit_depth = meta["bitdepth"]
    if meta.get("palette"):
        # Indexed colour: look the indices up (palette entries are RGB or RGBA, 8-bit).
        palette = np.asarray(meta["palette"], dtype=np.uint8)
        index = data[..., 0]
        if index.max(initial=0) >= len(palette):
            raise InputError(f"cannot read PNG {path}: palette index out of range")
        data, bit_depth = palette[index], 8
    elif planes == 2:
        # Grey + alpha has no place in our (H, W) / (H, W, 3|4) layout: widen it to RGBA.
        data = np.concatenate([np.repeat(data[..., :1], 3, axis=2), data[..., 1:]], axis=2)
    if data.shape[2] == 1:
        data = data[..., 0]
    info = {"format": "png", "bit_depth": int(bit_depth), "channels": _channel_count(data)}
    return np.ascontiguousarray(data), info


def _read_exr(path: Path) -> tuple[np.ndarray, dict[str, Any]]:
    import OpenEXR

    try:
        exr = OpenEXR.File(str(path), separate_channels=True)
        channels = {name: np.asarray(ch.pixels) for name, ch in exr.channels().items()}
    except MemoryError:
        raise
    except Exception as exc:  # OpenEXR raises RuntimeError / ValueError with the library message
        raise InputError(f"cannot read EXR {path}: {_one_line(exc)}") from exc

    names = _pick_exr_channels(channels, path)
    planes = [channels[n] for n in names]
    if len({p.shape for p in planes}) != 1 or planes[0].ndim != 2:
        raise InputError(f"cannot read EXR {path}: subsampled channels are not supported")
    dtypes = {p.dtype for p in planes}
    dtype = dtypes.pop() if len(dtypes) == 1 else np.dtype(np.float32)
    if len(names) == 2:  # Y + A → RGBA, as for grey+alpha PNGs
        names = ["Y", "Y", "Y", names[1]]
        planes = [planes[0]] * 3 + [planes[1]]
    data = planes[0].astype(dtype) if len(planes) == 1 else np.stack(planes, axis=2).astype(dtype)
    pixel_type = {np.dtype(np.float16): "half", np.dtype(np.float32): "float"}.get(np.dtype(dtype), "uint")
    info = {
        "format": "exr",
        "pixel_type": pixel_type,
        "channels": _channel_count(data),
        "channel_names": list(names),
    }
    return np.ascontiguousarray(data), info


def _pick_exr_channels(channels: dict[str, np.ndarray], path: Path) -> list[str]:
    """Choose which EXR channels make the image: R,G,B(,A); else Y(,A); else a lone channel."""
    names = set(channels)
    if {"R", "G", "B"} <= names:
        return ["R", "G", "B", "A"] if "A" in names else ["R", "G", "B"]
    if "Y" in names:
        return ["Y", "A"] if "A" in names else ["Y"]
    if len(names) == 1:
        return list(names)
    listed = ", ".join(sorted(names)) or "none"
    raise InputError(f"cannot read EXR {path}: expected channels R,G,B(,A) or Y(,A), found {listed}")


def _channel_count(data: np.ndarray) -> int:
    return 1 if data.ndim == 2 else int(data.shape[2])


# ----------------------------------------------------------------------------------------------
# writing


def write_image(
    path: str | os.PathLike,
    data: np.ndarray,
    *,
    bit_depth: int | None = None,
    dither: bool | str = False,
    exr_type: str = "float",
    rng_seed: int = 0,
) -> Path:
    """Write an image atomically (a temporary file in the same directory, then one rename; on
    failure nothing is left behind).

    Args:
        path: ``.png`` or ``.exr`` (case-insensitive).
        data: (H, W), (H, W, 1), (H, W, 3) or (H, W, 4); row 0 is the top row. Float data are
            linear values (PNG: [0, 1], clipped); uint8/uint16 data are PNG samples, written as
            they are (for EXR they are normalised to [0, 1] first).
        bit_depth: PNG only: 8 or 16. Default: 16 for float data, the dtype's depth for integers.
        dither: PNG float data only: False, True (= "ordered"), "ordered" (8×8 Bayer) or "random"
            (uniform noise from ``rng_seed``). See the module docstring for the exact rule.
        exr_type: EXR only: "float" (32-bit) or "half" (16-bit). Compression is ZIP (lossless).
        rng_seed: seed of the "random" dither.

    Returns:
        The path written.

    Raises:
        InputError: unsupported extension, missing or unwritable output directory, bad shape or
            dtype, NaN in PNG data, values too large for half, or any write failure.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in IMAGE_EXTENSIONS:
        raise InputError(
            f"unsupported image format {path.suffix or '(no extension)'} for {path}; "
            f"use one of {', '.join(IMAGE_EXTENSIONS)}"
        )
    check_output_file(path)
    data = _as_image_array(data)
    if suffix == ".png":
        if exr_type != "float":
            raise InputError("exr_type applies to .exr outputs only")
        samples, depth = to_png_samples(data, bit_depth=bit_depth, dither=dither, rng_seed=rng_seed)
        _atomic(path, lambda tmp: _write_png(tmp, samples, depth))
    else:
        if bit_depth is not None or dither:
            raise InputError("bit_depth and dither apply to .png outputs only; use exr_type for .exr")
        channels = _exr_channels(data, exr_type)
        _atomic(path, lambda tmp: _write_exr(tmp, channels))
    return path


def _atomic(path: Path, write) -> None:
    """Run ``write(tmp_path)`` inside `atomic_output`, turning I/O and codec errors into InputError."""
    try:
        with atomic_output(path) as tmp:
            write(tmp)
    except InputError:
        raise
    except (OSError, RuntimeError, ValueError, zlib.error) as exc:
        raise InputError(f"cannot write {path}: {_one_line(exc)}") from exc


def _as_image_array(data: Any) -> np.ndarray:
    """Check the layout and dtype of image data; (H, W, 1) becomes (H, W)."""
    arr = np.asarray(data)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))):
        raise InputError(f"image data must have shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"image data is empty: shape {arr.shape}")
    if not (arr.dtype.kind == "f" or arr.dtype in (np.uint8, np.uint16)):
        raise InputError(f"image data must be float, uint8 or uint16, got {arr.dtype}")
    return arr


def to_png_samples(
    data: np.ndarray, *, bit_depth: int | None = None, dither: bool | str = False, rng_seed: int = 0
) -> tuple[np.ndarray, int]:
    """Convert image data to PNG integer samples by the module's quantisation rule.

    Args:
        data: float (values in [0, 1], clipped; NaN rejected) or uint8/uint16 (kept as they are),
            shape (H, W) or (H, W, C).
        bit_depth, dither, rng_seed: as for `write_image`.

    Returns:
        ``(samples, bit_depth)``: uint8 for 8 bits, uint16 for 16 bits, same shape as ``data``.
    """
    data = np.asarray(data)
    if data.dtype in (np.uint8, np.uint16):
        native = 8 if data.dtype == np.uint8 else 16
        if bit_depth not in (None, native):
            raise InputError(
                f"{data.dtype} data cannot be written at {bit_depth} bits; convert it explicitly "
                "(or pass float data in [0, 1])"
            )
        if dither:
            raise InputError("dither applies to float data only")
        return data, native
    if data.dtype.kind != "f":
        raise InputError(f"image data must be float, uint8 or uint16, got {data.dtype}")
    depth = 16 if bit_depth is None else bit_depth
    if depth not in (8, 16):
        raise InputError(f"PNG bit depth must be 8 or 16, got {bit_depth!r}")
    if np.isnan(data).any():
        raise InputError("image data contains NaN; PNG cannot store it (clean it or write EXR)")
    mode = _dither_mode(dither)
    maxval = float(2**depth - 1)
    out = np.empty(data.shape, dtype=np.uint8 if depth == 8 else np.uint16)
    rng = np.random.default_rng(rng_seed)
    # Work in float64 (exact for x·maxval + t at 16 bits) but in blocks of rows, so a 4k RGBA
    # image needs tens of MB of temporaries rather than GBs.
    for r0 in range(0, data.shape[0], _ROWS_PER_BLOCK):
        block = data[r0 : r0 + _ROWS_PER_BLOCK]
        scaled = np.clip(block.astype(np.float64), 0.0, 1.0) * maxval
        q = np.floor(scaled + _threshold(mode, block.shape, r0, rng))
        out[r0 : r0 + _ROWS_PER_BLOCK] = np.clip(q, 0.0, maxval)  # clip guards round-off only
    return out, depth


# Rows quantised at a time; the "random" dither draws its noise block by block in this order.
_ROWS_PER_BLOCK = 256


def _dither_mode(dither: bool | str | None) -> str | None:
    """None (no dither), "ordered" or "random"; True means "ordered"."""
    if dither is False or dither is None:
        return None
    mode = "ordered" if dither is True else dither
    if mode not in DITHER_MODES:
        raise InputError(f"unknown dither {dither!r}; use False, True or one of {', '.join(DITHER_MODES)}")
    return mode


def _threshold(
    mode: str | None, shape: tuple[int, ...], row0: int, rng: np.random.Generator
) -> np.ndarray | float:
    """The rounding threshold t of ``floor(x·maxval + t)`` for a block of rows starting at image
    row ``row0``: 0.5 + bias without dither, else a per-sample t ∈ [0, 1) ("ordered": one Bayer
    value per texel, shared by its channels; "random": independent uniform noise)."""
    if mode is None:
        return 0.5 + QUANT_BIAS_LSB
    if mode == "random":
        return rng.random(shape)
    rows = (row0 + np.arange(shape[0]))[:, None] % 8
    cols = np.arange(shape[1])[None, :] % 8
    t = (_BAYER8[rows, cols] + 0.5) / 64.0
    return t if len(shape) == 2 else t[:, :, None]


def _write_png(tmp: Path, samples: np.ndarray, bit_depth: int) -> None:
    import png

    height, width = samples.shape[:2]
    planes = 1 if samples.ndim == 2 else samples.shape[2]
    writer = png.Writer(
        width=width,
        height=height,
        greyscale=planes == 1,
        alpha=planes == 4,
        bitdepth=bit_depth,
        compression=6,
    )
    # Pack rows ourselves (PNG stores 16-bit samples big-endian): far faster than pypng's
    # per-value packing, and write_packed is pypng's documented entry point for packed rows.
    packed = samples.astype(">u2" if bit_depth == 16 else np.uint8).reshape(height, -1)
    with open(tmp, "wb") as f:
        writer.write_packed(f, (row.tobytes() for row in packed))


def _exr_channels(data: np.ndarray, exr_type: str) -> dict[str, np.ndarray]:
    """Split image data into named EXR channel planes (Y, or R, G, B(, A)) of the chosen type."""
    if exr_type not in ("float", "half"):
        raise InputError(f"exr_type must be 'float' or 'half', got {exr_type!r}")
    if data.dtype in (np.uint8, np.uint16):
        data = data.astype(np.float64) / float(np.iinfo(data.dtype).max)
    values = data.astype(np.float32)
    if exr_type == "half":
        finite = np.abs(values[np.isfinite(values)])
        if finite.size and finite.max() > _HALF_MAX:
            raise InputError(
                f"values up to {finite.max():.6g} do not fit EXR half (max {_HALF_MAX:g}); "
                "use exr_type='float'"
            )
        values = values.astype(np.float16)
    if values.ndim == 2:
        return {"Y": np.ascontiguousarray(values)}
    names = "RGBA"[: values.shape[2]]
    return {n: np.ascontiguousarray(values[..., i]) for i, n in enumerate(names)}


def _write_exr(tmp: Path, channels: dict[str, np.ndarray]) -> None:
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, channels).write(str(tmp))
