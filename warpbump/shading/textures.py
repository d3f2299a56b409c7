"""Mip-mapped textures for device-side sampling (host side; the device code is `kernels.sampling`).

`build_mip_texture` turns a (H, W) or (H, W, C ≤ 4) float image into a full mip chain packed in
one flat ``wp.array`` of ``vec4`` and returns a `MipTextureHost`, whose ``.struct`` (a
`kernels.sampling.MipTexture`) kernels take and sample with ``texel_fetch``, ``sample_level``,
``sample_trilinear`` or ``sample_grad``.

Mip rule: level i + 1 has size (max(1, floor(w/2)), max(1, floor(h/2))) ("floor" convention, as
OpenGL/Vulkan/D3D), down to 1×1, and each of its texels is the exact **area average** of level i
over the texel's footprint (a separable box filter): along an even axis that is the 2-tap
(½, ½) average, along an odd axis of size 2n + 1 → n the polyphase 3-tap ((n − i), n, (i + 1))
/(2n + 1) of source texels 2i, 2i + 1, 2i + 2, and an axis that is already 1 texel is copied.
The weights sum to 1, so the mean of the image is kept at every level and a constant image stays
constant. For power-of-two sizes each level is the plain average of the level-0 texels it covers.

Normal maps (``normal_map=True``): the image holds unit tangent-space normals in [-1, 1] (decoded,
not rgb-encoded). Level 0 is the input; coarser levels store the plain (NOT renormalised)
averages, so |n| < 1 there measures the normal variance under the footprint (Toksvig 2005). The
shader renormalises the filtered normal for shading and passes the raw one to
``toksvig_exponent`` (Blinn-Phong) or ``vmf_roughness`` (GGX/Beckmann).

`build_max_mip` builds a height field's maximum mip-map (Tevs, Ihrke & Seidel 2008) for the
ray cast and the shadows of `kernels.heightmodes` (its docstring defines the cells): level 0
holds the max of each bilinear patch's four corner texels, each coarser level (ceil(w/2) ×
ceil(h/2), so that every level-0 cell has exactly one ancestor) the max of its 2×2 children.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels.maxmip import max_mip_base_kernel, max_mip_reduce_kernel
from ..kernels.sampling import MipTexture, mip_downsample_kernel
from ..runtime.device import resolve_device
from ..types import BorderMode, InputError

# |n| of every level-0 normal of a normal map must be within this of 1.
NORMAL_LENGTH_TOLERANCE = 1e-3

# Offsets are int32 on the device.
_MAX_TEXELS = 2**31 - 1


def mip_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """(width, height) of every mip level, level 0 first, down to 1×1 (floor convention)."""
    sizes = [(int(width), int(height))]
    while sizes[-1] != (1, 1):
        w, h = sizes[-1]
        sizes.append((max(1, w // 2), max(1, h // 2)))
    return sizes


class MipTextureHost:
    """Owner of a packed mip chain on one device: keeps the Warp arrays alive for as long as a
    kernel may read ``.struct``.

    Attributes:
        struct: the filled `kernels.sampling.MipTexture` to pass to kernels.
        levels: number of mip levels (level 0 = the input, the last one 1×1).
        sizes: (width, height) of each level.
        channels: channels of the input (1–4); the unused vec4 components are 0.
        wrap: True = repeat addressing, False = clamp to the edge.
        normal_map: True when the levels hold averaged, not renormalised, unit normals.
        device: the Warp device holding the data.
    """

    def __init__(
        self,
        data: wp.array,
        offsets: wp.array,
        widths: wp.array,
        heights: wp.array,
        sizes: list[tuple[int, int]],
        channels: int,
        squeeze: bool,
        wrap: bool,
        normal_map: bool,
    ) -> None:
        self.data = data
        self.offsets = offsets
        self.widths = widths
        self.heights = heights
        self.sizes = sizes
        self.levels = len(sizes)
        self.channels = channels
        self.wrap = wrap
        self.normal_map = normal_map
        self.device = data.device
        self._squeeze = squeeze
        self._offsets_host = np.concatenate([[0], np.cumsum([w * h for w, h in sizes])]).astype(np.int64)
        s = MipTexture()
        s.data = data
        s.offsets = offsets
        s.widths = widths
        s.heights = heights
        s.levels = self.levels
        s.wrap = int(wrap)
        self.struct = s

    @property
    def width(self) -> int:
        return self.sizes[0][0]

    @property
    def height(self) -> int:
        return self.sizes[0][1]

    def level(self, i: int) -> np.ndarray:
        """Level i as float32 NumPy: (h, w) for a 2-D input, else (h, w, channels). Row 0 = top."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.levels:
            raise InputError(f"mip level must be an integer in [0, {self.levels - 1}], got {i!r}")
        w, h = self.sizes[i]
        lo, hi = self._offsets_host[i], self._offsets_host[i + 1]
        texels = self.data[int(lo) : int(hi)].numpy().reshape(h, w, 4)[..., : self.channels]
        return texels[..., 0].copy() if self._squeeze else texels.copy()

    def __repr__(self) -> str:
        return (
            f"MipTextureHost({self.width}×{self.height}, {self.channels} ch, {self.levels} levels, "
            f"wrap={self.wrap}, normal_map={self.normal_map}, device={self.device})"
        )


def _parse_wrap(wrap: bool | BorderMode | str) -> bool:
    if isinstance(wrap, (bool, np.bool_)):
        return bool(wrap)
    if isinstance(wrap, BorderMode):
        return wrap is BorderMode.WRAP
    if isinstance(wrap, str):
        try:
            return BorderMode(wrap.strip().lower()) is BorderMode.WRAP
        except ValueError:
            pass
    raise InputError(f"wrap must be True/False or 'wrap'/'clamp', got {wrap!r}")


def _check_image(image: np.ndarray, normal_map: bool) -> tuple[np.ndarray, bool]:
    """Validate; return ((H, W, C) contiguous float32, whether the input was 2-D)."""
    arr = np.asarray(image)
    if arr.ndim not in (2, 3):
        raise InputError(f"texture image must be (H, W) or (H, W, C), got shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"texture image must have at least 1×1 texels, got shape {arr.shape}")
    squeeze = arr.ndim == 2
    if squeeze:
        arr = arr[..., None]
    if not 1 <= arr.shape[2] <= 4:
        raise InputError(f"texture image must have 1 to 4 channels, got {arr.shape[2]}")
    if arr.dtype.kind not in "fiu":
        raise InputError(f"texture image must be numeric, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise InputError("texture image contains NaN or infinite values")
    if normal_map:
        if squeeze or arr.shape[2] != 3:
            raise InputError(f"a normal map must have shape (H, W, 3), got {np.asarray(image).shape}")
        err = np.abs(np.linalg.norm(arr.astype(np.float64), axis=-1) - 1.0)
        if err.max() > NORMAL_LENGTH_TOLERANCE:
            raise InputError(
                "a normal map must hold unit normals in [-1, 1] (decode rgb first, "
                f"see warpbump.encoding.decode_normals); largest | |n| - 1 | is {err.max():.3g}"
            )
    return arr, squeeze


def build_mip_texture(
    image: np.ndarray,
    *,
    wrap: bool | BorderMode | str = True,
    normal_map: bool = False,
    device: str | None = None,
) -> MipTextureHost:
    """Upload an image and build its full mip chain on the device (box filter, see the module
    docstring).

    Args:
        image: (H, W) or (H, W, C) with C ≤ 4, finite numbers (converted to float32); row 0 is
            the top of the texture. Channels are stored in a vec4, the unused ones 0.
        wrap: True (or "wrap") repeats the texture when sampling (tiling); False ("clamp")
            clamps coordinates to the edge texels. Mip generation itself never reads across an
            edge (level sizes are floor(w/2) and the box filter stays inside the image).
        normal_map: the image is (H, W, 3) unit normals in [-1, 1]; coarser levels keep the
            averaged normals unnormalised (|n| < 1 measures their variance).
        device: Warp device name; None = Warp's default.

    Returns:
        A `MipTextureHost`; pass ``.struct`` to kernels and keep the host object alive meanwhile.

    Raises:
        InputError: a bad shape, more than 4 channels, non-numeric or non-finite values, a normal
            map whose normals are not unit length, a bad ``wrap`` or an unknown device.
    """
    arr, squeeze = _check_image(image, normal_map)
    wrap_flag = _parse_wrap(wrap)
    dev = resolve_device(device)
    height, width, channels = arr.shape
    sizes = mip_sizes(width, height)
    counts = [w * h for w, h in sizes]
    total = int(sum(counts))
    if total > _MAX_TEXELS:
        raise InputError(f"texture too large: {width}×{height} needs {total} texels with its mips")
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)

    base = np.zeros((height * width, 4), dtype=np.float32)
    base[:, :channels] = arr.reshape(-1, channels)
    data = wp.zeros(total, dtype=wp.vec4, device=dev)
    wp.copy(data, wp.array(base, dtype=wp.vec4, device=dev), count=height * width)
    for i in range(1, len(sizes)):
        (sw, sh), (dw, dh) = sizes[i - 1], sizes[i]
        wp.launch(
            mip_downsample_kernel,
            dim=(dh, dw),
            inputs=[data, int(offsets[i - 1]), sw, sh, int(offsets[i]), dw, dh],
            device=dev,
        )
    return MipTextureHost(
        data=data,
        offsets=wp.array(offsets, dtype=int, device=dev),
        widths=wp.array(np.array([w for w, _ in sizes], dtype=np.int32), dtype=int, device=dev),
        heights=wp.array(np.array([h for _, h in sizes], dtype=np.int32), dtype=int, device=dev),
        sizes=sizes,
        channels=channels,
        squeeze=squeeze,
        wrap=wrap_flag,
        normal_map=normal_map,
    )


def max_mip_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """(width, height) of every maximum mip-map level, level 0 (= the height map's size) first,
    down to 1×1: ceil(w/2) × ceil(h/2) per level ("ceil" convention: a cell of level l covers
    level-0 cells [c·2^l, (c + 1)·2^l), so an odd last row or column is never dropped)."""
    sizes = [(int(width), int(height))]
    while sizes[-1] != (1, 1):
        w, h = sizes[-1]
        sizes.append(((w + 1) // 2, (h + 1) // 2))
    return sizes


class MaxMipHost:
    """Owner of a maximum mip-map on one device (keep it alive while a kernel may read it).

    Attributes:
        data: every level's cells, float32, row-major (row 0 = top), level 0 first.
        offsets: int32 index in ``data`` of each level's cell (0, 0).
        sizes: (width, height) of each level (`max_mip_sizes`); levels: their number.
        wrap: the addressing level 0 was built with (it must match the HeightField's).
        device: the Warp device holding the data.
    """

    def __init__(self, data: wp.array, offsets: wp.array, sizes: list[tuple[int, int]], wrap: bool) -> None:
        self.data = data
        self.offsets = offsets
        self.sizes = sizes
        self.levels = len(sizes)
        self.wrap = wrap
        self.device = data.device
        self._offsets_host = np.concatenate([[0], np.cumsum([w * h for w, h in sizes])]).astype(np.int64)

    def attach(self, hf):
        """Set ``hf``'s max-mip fields (a `kernels.heightmodes.HeightField` built on the same
        height array and wrap mode) and return it."""
        if int(hf.wrap) != int(self.wrap):
            raise InputError(f"max mip built with wrap={self.wrap} for a height field with wrap={hf.wrap}")
        hf.max_mip = self.data
        hf.max_offsets = self.offsets
        hf.max_levels = self.levels
        return hf

    def level(self, i: int) -> np.ndarray:
        """Level i as (h, w) float32 NumPy, row 0 = top."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.levels:
            raise InputError(f"max mip level must be an integer in [0, {self.levels - 1}], got {i!r}")
        w, h = self.sizes[i]
        lo, hi = self._offsets_host[i], self._offsets_host[i + 1]
        return self.data[int(lo) : int(hi)].numpy().reshape(h, w).copy()

    def __repr__(self) -> str:
        w, h = self.sizes[0]
        return f"MaxMipHost({w}×{h}, {self.levels} levels, wrap={self.wrap}, device={self.device})"


def build_max_mip(
    height: np.ndarray | wp.array,
    *,
    wrap: bool | BorderMode | str = True,
    device: str | None = None,
) -> MaxMipHost:
    """Build the maximum mip-map of a height field on the device (module docstring; cells as in
    `kernels.heightmodes`), one Warp launch per level.

    Args:
        height: (H, W) heights, row 0 = top: a NumPy array (uploaded as float32) or a 2-D float32
            ``wp.array`` already on the device (read in place; then ``device`` must be None or
            its device).
        wrap: True ("wrap") or False ("clamp"): the addressing of the bilinear taps at the edges,
            which level 0's corner maxima follow. Must match the HeightField's ``wrap``.
        device: Warp device name; None = the array's device, or Warp's default.

    Returns:
        A `MaxMipHost`; ``.attach(hf)`` sets a HeightField's ``max_mip``, ``max_offsets`` and
        ``max_levels``.

    Raises:
        InputError: not 2-D, empty, non-finite values, too large, a bad ``wrap``.
    """
    wrap_flag = _parse_wrap(wrap)
    if isinstance(height, wp.array):
        if height.ndim != 2 or height.dtype != wp.float32:
            raise InputError(f"height must be a 2-D float32 array, got {height.ndim}-D {height.dtype}")
        dev = height.device if device is None else resolve_device(device)
        if dev != height.device:
            raise InputError(f"height array is on {height.device}, not {dev}")
        h_dev = height
    else:
        arr = np.asarray(height)
        if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1 or arr.dtype.kind not in "fiu":
            raise InputError(f"height must be a non-empty numeric (H, W) array, got {arr.shape} {arr.dtype}")
        arr = np.ascontiguousarray(arr, dtype=np.float32)
        if not np.all(np.isfinite(arr)):
            raise InputError("height map contains NaN or infinite values")
        dev = resolve_device(device)
        h_dev = wp.array(arr, dtype=float, device=dev)
    rows, cols = h_dev.shape
    sizes = max_mip_sizes(cols, rows)
    counts = [w * h for w, h in sizes]
    if sum(counts) > _MAX_TEXELS:
        raise InputError(f"height map too large: {cols}×{rows} needs {sum(counts)} cells with its max mip")
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
    data = wp.empty(int(sum(counts)), dtype=float, device=dev)
    wp.launch(max_mip_base_kernel, dim=(rows, cols), inputs=[h_dev, int(wrap_flag), data], device=dev)
    for i in range(1, len(sizes)):
        (sw, sh), (dw, dh) = sizes[i - 1], sizes[i]
        wp.launch(
            max_mip_reduce_kernel,
            dim=(dh, dw),
            inputs=[data, int(offsets[i - 1]), sw, sh, int(offsets[i]), dw],
            device=dev,
        )
    return MaxMipHost(data, wp.array(offsets, dtype=int, device=dev), sizes, wrap_flag)
