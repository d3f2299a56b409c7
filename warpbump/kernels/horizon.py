"""Horizon maps (Max 1988; Sloan & Cohen 2000), device code only.

For each texel and each of K azimuths φ_k = 2πk/K (measured in tangent space from +u towards
+v; +v is *up* the image, i.e. towards decreasing row index), the horizon angle is the largest
elevation, above the tangent plane, at which the height field around the texel is seen:

    horizon_k = max(0, max_{j=1..2R} atan2(h(p + (j/2)·d_k) − h(p), (j/2)·s))

with d_k the unit texel step in direction φ_k (sampled every half texel, so the crest of a
bilinear bump between texel centres is not stepped over), s the world size of one texel (mesh units), h in
mesh units, and heights between texel centres read bilinearly. A light at elevation θ_L in that
direction is shadowed when θ_L < horizon.
"""

import warp as wp

from .sampling import bilinear_taps_at

wp.set_module_options({"enable_backward": False})


@wp.func
def height_at(height: wp.array2d(dtype=float), fx: float, fy: float, wrap: int) -> float:
    """Bilinear height at continuous texel coordinates (fx, fy) (texel centres at integers,
    rows down), wrapping or clamping outside the image."""
    t = bilinear_taps_at(fx, fy, height.shape[1], height.shape[0], wrap)
    top = height[t.y0, t.x0] * (1.0 - t.tx) + height[t.y0, t.x1] * t.tx
    bottom = height[t.y1, t.x0] * (1.0 - t.tx) + height[t.y1, t.x1] * t.tx
    return top * (1.0 - t.ty) + bottom * t.ty


@wp.kernel
def horizon_kernel(
    height: wp.array2d(dtype=float),
    texel_size: wp.array2d(dtype=float),
    directions: int,
    max_steps: int,
    wrap: int,
    row0: int,
    out: wp.array3d(dtype=float),
):
    """dim = (rows, W, K): horizon angle in radians of texel (row0 + row, x) in direction k
    (module doc); a launch covers rows row0 … row0 + rows − 1 (the CPU launches row chunks)."""
    row, x, k = wp.tid()
    y = row0 + row
    phi = 2.0 * wp.pi * float(k) / float(directions)
    dx = wp.cos(phi)
    dy = -wp.sin(phi)  # +v is up: rows decrease
    h0 = height[y, x]
    s = texel_size[y, x]
    best = float(0.0)
    for j in range(1, 2 * max_steps + 1):
        fj = 0.5 * float(j)
        h = height_at(height, float(x) + dx * fj, float(y) + dy * fj, wrap)
        best = wp.max(best, wp.atan2(h - h0, fj * s))
    out[y, x, k] = best
