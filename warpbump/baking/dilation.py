"""Padding maps past their chart borders: `dilate` (and `Dilation`, which the baker reuses for
every map of a bake) pads a map outward from its covered texels by N texels or over the whole
image, each empty texel copying its nearest covered texel (jump flooding), so charts never blend
into each other."""

from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels import raster
from ..runtime.device import resolve_device
from ..types import InputError


# -------------------------------------------------------------------------------- dilation
class Dilation:
    """Nearest-covered-texel padding for maps sharing one coverage mask.

    The nearest covered texel of every texel is found once by jump flooding (Rong & Tan 2006,
    with one extra step-1 pass), then `apply` copies values outward. Each empty texel takes one
    texel's value, never a blend, so neighbouring charts do not bleed into each other; the gap
    between two charts is split along its Voronoi boundary. Everything stays on the device:
    `apply_array` pads device images in place of a host round trip.
    """

    def __init__(self, covered, padding: int | None = 16, *, device: str | None = None):
        """
        Args:
            covered: (H, W) texels holding real data: a bool/integer NumPy array (nonzero =
                covered), or a `wp.array2d` of uint8 on `device` (kept by reference).
            padding: fill texels within this Euclidean distance (texels) of covered ones;
                None fills the whole image.
        """
        if padding is not None and padding < 0:
            raise InputError(f"padding must be ≥ 0 texels (or None for the whole image), got {padding}")
        self.device = resolve_device(device)
        if isinstance(covered, wp.array):
            if covered.ndim != 2 or covered.dtype != wp.uint8:
                raise InputError(
                    f"a device coverage mask must be a 2-D uint8 array, got {covered.dtype} {covered.shape}"
                )
            self._covered = covered
            any_covered = None  # not known without a device round trip: flood anyway
        else:
            covered = np.asarray(covered)
            if covered.ndim != 2:
                raise InputError(f"coverage mask must be 2-D, got shape {covered.shape}")
            covered = covered.astype(bool)
            self._covered = wp.array(covered.astype(np.uint8), dtype=wp.uint8, device=self.device)
            any_covered = bool(covered.any())
        self.shape = tuple(self._covered.shape)
        self.padding = padding
        h, w = self.shape
        a = wp.empty((h, w), dtype=wp.int32, device=self.device)
        wp.launch(raster.seed_kernel, dim=(h, w), inputs=[self._covered], outputs=[a], device=self.device)
        if any_covered is not False and padding != 0:
            b = wp.empty_like(a)
            for k in _jump_flood_steps(h, w, padding):
                wp.launch(
                    raster.jump_flood_kernel, dim=(h, w), inputs=[a, k], outputs=[b], device=self.device
                )
                a, b = b, a
        self._seeds = a
        self._max_d2 = -1 if padding is None else int(padding) ** 2

    def nearest(self) -> np.ndarray:
        """(H, W) int32 linear index (y·W + x) of each texel's nearest covered texel, -1 if none."""
        return self._seeds.numpy()

    def apply(self, image: np.ndarray) -> np.ndarray:
        """Dilate `image` ((H, W) or (H, W, C), any real dtype; returned as float32)."""
        image = np.asarray(image)
        if image.shape[:2] != self.shape:
            raise InputError(f"image shape {image.shape} does not match the coverage mask {self.shape}")
        h, w = self.shape
        flat = np.ascontiguousarray(image.reshape(h * w, -1), dtype=np.float32)
        return self._fill(wp.array(flat, dtype=wp.float32, device=self.device)).numpy().reshape(image.shape)

    def apply_array(self, image: wp.array) -> wp.array:
        """Dilate an (H, W) float32 or vec3 image on the device; returns a new device array."""
        channels = {wp.float32: 1, wp.vec3: 3}.get(image.dtype)
        if channels is None or tuple(image.shape) != self.shape or not image.is_contiguous:
            raise InputError(
                f"cannot dilate a {image.dtype} array of shape {image.shape} with a {self.shape} mask"
            )
        out = wp.empty_like(image)
        # both images seen as (H·W, C) float32 rows (views: `image` and `out` own the memory)
        rows = (self.shape[0] * self.shape[1], channels)
        view_in = wp.array(ptr=image.ptr, dtype=wp.float32, shape=rows, device=self.device)
        view_out = wp.array(ptr=out.ptr, dtype=wp.float32, shape=rows, device=self.device)
        self._fill(view_in, view_out)
        return out

    def _fill(self, values: wp.array, out: wp.array | None = None) -> wp.array:
        """Run the fill kernel over (H·W, C) float32 `values` into `out` (new if None)."""
        out = wp.empty_like(values) if out is None else out
        wp.launch(
            raster.fill_from_seeds_kernel,
            dim=values.shape,
            inputs=[values, self._seeds, self._covered, self._max_d2],
            outputs=[out],
            device=self.device,
        )
        return out


def _jump_flood_steps(height: int, width: int, padding: int | None) -> list[int]:
    """Step lengths of JFA+1 covering `padding` texels (None: the whole image)."""
    reach = max(height, width) if padding is None else min(int(padding), max(height, width))
    step = 1 << max(int(np.ceil(np.log2(max(reach, 1)))) - 1, 0)
    steps = []
    while step >= 1:
        steps.append(step)
        step //= 2
    steps.append(1)  # JFA+1: one more unit step repairs most of JFA's rare errors
    return steps


def dilate(
    image: np.ndarray, covered: np.ndarray, padding: int | None = 16, *, device: str | None = None
) -> np.ndarray:
    """Pad `image` outward from its `covered` texels by `padding` texels (None: whole image).
    One-shot form of `Dilation`; build a `Dilation` to pad several maps with one mask."""
    return Dilation(covered, padding, device=device).apply(image)
