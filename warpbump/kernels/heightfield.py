"""Height field → tangent-space normal, by central differences (device code only).

Spaces and orientation:

* The height field is a ``wp.array2d(dtype=float)`` indexed ``height[row, col]``; row 0 is the
  TOP row of the texture. Texel (col, row) has centre uv = ((col + 0.5)/W, 1 − (row + 0.5)/H).
* Tangent space (OpenGL): x along +u (increasing column), y along +v (DECREASING row, because v
  points up while rows go down), z out of the surface.
* ``dx``, ``dy`` are the texel sizes along u and v, in the units of the height values (1 when
  heights are measured in texels). ``strength`` multiplies the height.

Construction: the surface P(u, v) = (u, v, s·h) has tangents
Tu = (2·dx, 0, s·(h[row, col+1] − h[row, col−1])) and Tv = (0, 2·dy, s·(h[row−1, col] − h[row+1, col]))
over the two-texel spans (note row−1 is the +v neighbour). Their cross product is
N = Tu × Tv = (−2·dy·Δh_u, −2·dx·Δh_v, 4·dx·dy) ∝ (−s·∂h/∂u, −s·∂h/∂v, 1), which is what we
normalise, with ∂h/∂u ≈ Δh_u / (2·dx) and ∂h/∂v ≈ Δh_v / (2·dy).

Borders (``wrap`` = 1): neighbours wrap around (tiling textures); the formula is the same
everywhere. Borders (``wrap`` = 0, clamp): neighbour indices are clamped into the image and the
difference is divided by the actual index span, so edge texels use one-sided differences
(h[0] and h[1] over one texel). That keeps linear ramps exact up to the edge, where clamped
samples over a two-texel span would halve the slope.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def _neighbours(i: int, n: int, wrap: int) -> wp.vec3i:
    """(lower index, upper index, index span) of texel i's neighbours along an axis of n texels."""
    if wrap != 0:
        return wp.vec3i((i - 1 + n) % n, (i + 1) % n, 2)
    lo = wp.max(i - 1, 0)
    hi = wp.min(i + 1, n - 1)
    return wp.vec3i(lo, hi, hi - lo)


@wp.func
def height_slope(
    height: wp.array2d(dtype=float), col: int, row: int, dx: float, dy: float, wrap: int
) -> wp.vec2:
    """Central-difference gradient (∂h/∂u, ∂h/∂v) at texel (col, row), in height units per unit
    of dx/dy; +v is towards row 0. ``wrap``: 1 wraps around the edges, 0 clamps (one-sided
    differences at the edges). A one-texel axis has zero slope."""
    nu = _neighbours(col, height.shape[1], wrap)
    nv = _neighbours(row, height.shape[0], wrap)
    gu = wp.float32(0.0)
    gv = wp.float32(0.0)
    if nu[2] > 0:
        gu = (height[row, nu[1]] - height[row, nu[0]]) / (wp.float32(nu[2]) * dx)
    if nv[2] > 0:
        # nv[0] is the row above, i.e. the +v neighbour.
        gv = (height[nv[0], col] - height[nv[1], col]) / (wp.float32(nv[2]) * dy)
    return wp.vec2(gu, gv)


@wp.func
def height_gradient_normal(
    height: wp.array2d(dtype=float),
    col: int,
    row: int,
    dx: float,
    dy: float,
    strength: float,
    wrap: int,
) -> wp.vec3:
    """Unit tangent-space normal (OpenGL frame) of the height field at texel (col, row):
    normalize(−strength·∂h/∂u, −strength·∂h/∂v, 1), the gradients from `height_slope`."""
    g = height_slope(height, col, row, dx, dy, wrap)
    g_max = wp.max(wp.abs(g[0]), wp.abs(g[1]))
    steepness = g_max * wp.abs(strength)
    if steepness <= 1.0e18:
        return wp.normalize(wp.vec3(-strength * g[0], -strength * g[1], 1.0))
    # Past this, the vector's squared length overflows float32 and normalize() returns zero:
    # divide through by the steepness first (which may itself be inf: then z is 0, exactly).
    s = wp.sign(strength)
    return wp.normalize(wp.vec3(-s * g[0] / g_max, -s * g[1] / g_max, 1.0 / steepness))


@wp.kernel
def height_to_normal_kernel(
    height: wp.array2d(dtype=float),
    dx: float,
    dy: float,
    strength: float,
    wrap: int,
    green_dx: int,
    out: wp.array2d(dtype=wp.vec3),
):
    """One thread per texel, launched with dim = (H, W): out[row, col] = unit tangent-space
    normal of ``strength·height`` (see the module docstring). ``green_dx`` = 1 returns the
    DirectX frame (y negated); warpbump itself always computes OpenGL normals and flips green
    only when encoding."""
    row, col = wp.tid()
    n = height_gradient_normal(height, col, row, dx, dy, strength, wrap)
    if green_dx != 0:
        n = wp.vec3(n[0], -n[1], n[2])
    out[row, col] = n
