"""The (u, v, z) space of the height-field modes and what every search shares (device code only):
the `HeightField` and `HeightHit` structs, the uvz image of a world vector, the displaced surface
z_s, the layer count and march steps.

The shared geometric model ("uvz space")
-----------------------------------------

Every function here works in a per-pixel space whose coordinates are (u, v, z): u and v in UV
units, z in world units along the base surface's unit normal N. With the surface derivatives
Pu = ∂P/∂u, Pv = ∂P/∂v (world units per UV unit), a world vector d maps to (a, b, c) with
a·Pu + b·Pv + c·N = d (`world_to_uvz`).

* `HeightField.height` is h ∈ [0, 1], indexed ``[row, col]`` with row 0 the top of the texture
  and texel centres at uv = ((col + 0.5)/W, 1 − (row + 0.5)/H) (see `sampling`). It is read
  bilinearly (``linear`` = 1) or from the nearest texel (``linear`` = 0, a field of flat-topped
  texel columns). The texel size in UV is taken from the array shape (1/W, 1/H): there is no
  separate field that could disagree with it.
* The displaced surface is z_s(u, v) = scale·(h(u, v) − mid_level): ``scale`` ≥ 0 in world
  units, ``mid_level`` the h of the base surface (1: everything carved in, like POM; 0:
  everything raised; 0.5: bake-compatible). The shell is z ∈ [z_bot, z_top] =
  [−scale·mid_level, scale·(1 − mid_level)] (`shell_bounds`). scale = 0 is a flat surface.
* The view ray meets the base surface (z = 0) at ``uv0`` and has the uvz direction ``ray``
  (c < 0: going into the surface). It is the image of the UNIT world ray direction, so that
  |ray.z| = |cos θ| (view angle to N); the ray is p(t) = (uv0, 0) + t·ray and enters the shell
  at z_top with t = z_top/ray.z ≤ 0. Only the layer counts (`layer_count`) use the length of
  ``ray``; the intersections do not depend on it.
* ``view`` (to the eye) and ``light`` (to the light) are the uvz images of unit world vectors,
  so view.z = cos θ and light.z = sin(light elevation) when N is orthogonal to Pu and Pv.

Results of the searches are `HeightHit` values: ``found``, the hit ``uv`` (the UV to shade
with), its ``z`` (world units, on the ray), the ray parameter ``t`` (uv = uv0 + t·ray.xy,
z = t·ray.z) and ``steps``, the number of height samples (texture fetches, or texel cells for
the piecewise-constant ray cast) the search took. Hit uvs are neither wrapped nor clamped:
they may leave [0, 1] (a caller that wants silhouettes discards those, research §2.13).

A ray that does not go into the surface (ray.z > −1e-8) is never found: ``found`` = 0,
uv = uv0, z = t = 0, steps = 0.
"""

import warp as wp

from .sampling import sample_bilinear, sample_nearest

wp.set_module_options({"enable_backward": False})

# Hard shadow bias as a fraction of `scale`: a light-ray sample is shadowed only where the ray
# is more than SHADOW_BIAS·scale below the surface.
SHADOW_BIAS = wp.constant(1.0e-3)
# A ray or light direction whose normal component is not below/above ±this does not count as
# entering the surface / coming from above it.
MIN_NORMAL_COMPONENT = wp.constant(1.0e-8)
# Relative determinant below which world_to_uvz treats the frame as degenerate.
DEGENERATE_FRAME = wp.constant(1.0e-6)


@wp.struct
class HeightField:
    """A height map with its placement: see the module docstring. Build it on the host with
    ``hf = HeightField(); hf.height = wp.array(h, dtype=float); hf.scale = ...; hf.mid_level = ...;
    hf.wrap = 1`` (wrap = 1 tiles, 0 clamps to the edge texels), and optionally attach its maximum
    mip-map, ``warpbump.shading.textures.build_max_mip(hf.height, wrap=...).attach(hf)``: the ray cast and
    the shadows then skip empty space, with the same results. Unset, ``max_levels`` is 0 and every
    search reads every sample."""

    height: wp.array2d(dtype=float)
    scale: float
    mid_level: float
    wrap: int
    max_mip: wp.array(dtype=float)  # every level of the maximum mip-map, row-major, level 0 first
    max_offsets: wp.array(dtype=int)  # index in max_mip of level l's cell (0, 0)
    max_levels: int  # number of levels (0: no maximum mip-map)


@wp.struct
class HeightHit:
    """Result of a height-field search (module docstring)."""

    found: int
    uv: wp.vec2
    z: float
    t: float
    steps: int


@wp.struct
class Bracket:
    """Result of a linear march: the first sample at or below the surface (t_hi, d_hi) and the
    one before it (t_lo, d_lo; equal to the first when the very first sample is a hit);
    d = z_ray − z_s."""

    found: int
    index: int
    t_lo: float
    t_hi: float
    d_lo: float
    d_hi: float
    steps: int


@wp.func
def world_to_uvz(pu: wp.vec3, pv: wp.vec3, n: wp.vec3, d: wp.vec3) -> wp.vec3:
    """(a, b, c) with a·pu + b·pv + c·n = d (Cramer's rule on the 3×3 frame [pu pv n]).

    ``n`` should be the unit normal (then c is in world units); it need not be orthogonal to
    pu and pv. Degenerate frames — |det| ≤ 1e-6·|pu|·|pv|·|n|, e.g. a zero or collapsed UV
    mapping — return (0, 0, d·n): no motion in UV, so every search returns (about) uv0 and the
    shading falls back to the base surface."""
    pvxn = wp.cross(pv, n)
    det = wp.dot(pu, pvxn)
    if wp.abs(det) <= DEGENERATE_FRAME * wp.length(pu) * wp.length(pv) * wp.length(n):
        return wp.vec3(0.0, 0.0, wp.dot(d, n))
    inv = 1.0 / det
    a = wp.dot(d, pvxn) * inv
    b = wp.dot(d, wp.cross(n, pu)) * inv
    c = wp.dot(d, wp.cross(pu, pv)) * inv
    return wp.vec3(a, b, c)


@wp.func
def shell_bounds(hf: HeightField) -> wp.vec2:
    """(z_bot, z_top) = (−scale·mid_level, scale·(1 − mid_level)), world units."""
    return wp.vec2(-hf.scale * hf.mid_level, hf.scale * (1.0 - hf.mid_level))


@wp.func
def surface_z(hf: HeightField, uv: wp.vec2, linear: int) -> float:
    """z_s(uv) = scale·(h(uv) − mid_level); h bilinear (linear != 0) or nearest texel."""
    h = float(0.0)
    if linear != 0:
        h = sample_bilinear(hf.height, uv, hf.wrap)
    else:
        h = sample_nearest(hf.height, uv, hf.wrap)
    return hf.scale * (h - hf.mid_level)


@wp.func
def layer_count(ray: wp.vec3, n_min: int, n_max: int) -> int:
    """Angle-dependent layer count n = round(mix(n_max, n_min, |cos θ|)), |cos θ| = min(|ray.z|, 1)
    (ray = image of a unit world direction), at least 1."""
    c = wp.min(wp.abs(ray[2]), 1.0)
    nf = float(n_max) + (float(n_min) - float(n_max)) * c
    return wp.max(int(wp.floor(nf + 0.5)), 1)


@wp.func
def no_hit(uv0: wp.vec2) -> HeightHit:
    hit = HeightHit()
    hit.found = 0
    hit.uv = uv0
    hit.z = 0.0
    hit.t = 0.0
    hit.steps = 0
    return hit


@wp.func
def hit_at(uv0: wp.vec2, ray: wp.vec3, t: float, found: int, steps: int) -> HeightHit:
    hit = HeightHit()
    hit.found = found
    hit.uv = uv0 + wp.vec2(ray[0], ray[1]) * t
    hit.z = t * ray[2]
    hit.t = t
    hit.steps = steps
    return hit


@wp.func
def march_t(t0: float, t1: float, dt: float, n: int, i: int) -> float:
    """Ray parameter of sample i of `_linear_march` (the last one, i = n, exactly at t1)."""
    if i == n:
        return t1
    return t0 + float(i) * dt


@wp.func
def march_uv(uv0: wp.vec2, ray: wp.vec3, t: float) -> wp.vec2:
    """UV of the view ray at ray parameter t (the one expression every march samples at)."""
    return uv0 + wp.vec2(ray[0], ray[1]) * t


@wp.func
def march_d(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, t: float, linear: int) -> float:
    """d = z_ray − z_s at ray parameter t: > 0 above the surface."""
    return t * ray[2] - surface_z(hf, march_uv(uv0, ray, t), linear)


@wp.func
def shadow_t_exit(hf: HeightField, hit_z: float, light: wp.vec3) -> float:
    """Ray parameter at which hit + t·light leaves the shell top (≥ 0)."""
    zb = shell_bounds(hf)
    return wp.max(zb[1] - hit_z, 0.0) / light[2]
