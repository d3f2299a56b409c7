"""Height-field shading modes: parallax, steep parallax, POM, relief, ray casting, self-shadowing
and horizon-map shadows (device code only).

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

from .sampling import sample_bilinear, sample_nearest, wrap_or_clamp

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
    hf.wrap = 1`` (wrap = 1 tiles, 0 clamps to the edge texels)."""

    height: wp.array2d(dtype=float)
    scale: float
    mid_level: float
    wrap: int


@wp.struct
class HeightHit:
    """Result of a height-field search (module docstring)."""

    found: int
    uv: wp.vec2
    z: float
    t: float
    steps: int


@wp.struct
class _Bracket:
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
def parallax_uv(hf: HeightField, uv0: wp.vec2, view: wp.vec3) -> wp.vec2:
    """Kaneko et al. 2001: uv0 + z_s(uv0)·view.xy/view.z (z_s bilinear). view.z is clamped to
    ≥ 1e-8 (the offset explodes towards grazing angles, as the method does)."""
    vz = wp.max(view[2], MIN_NORMAL_COMPONENT)
    z = surface_z(hf, uv0, 1)
    return uv0 + wp.vec2(view[0], view[1]) * (z / vz)


@wp.func
def parallax_limited_uv(hf: HeightField, uv0: wp.vec2, view: wp.vec3) -> wp.vec2:
    """Welsh 2004, offset limiting: uv0 + z_s(uv0)·view.xy (no 1/view.z; view is a unit world
    vector in uvz, so the offset never exceeds the height times the UV-per-world scale)."""
    z = surface_z(hf, uv0, 1)
    return uv0 + wp.vec2(view[0], view[1]) * z


@wp.func
def layer_count(ray: wp.vec3, n_min: int, n_max: int) -> int:
    """Angle-dependent layer count n = round(mix(n_max, n_min, |cos θ|)), |cos θ| = min(|ray.z|, 1)
    (ray = image of a unit world direction), at least 1."""
    c = wp.min(wp.abs(ray[2]), 1.0)
    nf = float(n_max) + (float(n_min) - float(n_max)) * c
    return wp.max(int(wp.floor(nf + 0.5)), 1)


@wp.func
def _no_hit(uv0: wp.vec2) -> HeightHit:
    hit = HeightHit()
    hit.found = 0
    hit.uv = uv0
    hit.z = 0.0
    hit.t = 0.0
    hit.steps = 0
    return hit


@wp.func
def _hit_at(uv0: wp.vec2, ray: wp.vec3, t: float, found: int, steps: int) -> HeightHit:
    hit = HeightHit()
    hit.found = found
    hit.uv = uv0 + wp.vec2(ray[0], ray[1]) * t
    hit.z = t * ray[2]
    hit.t = t
    hit.steps = steps
    return hit


@wp.func
def _linear_march(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n: int, linear: int) -> _Bracket:
    """n equal z-steps from z_top to z_bot (n + 1 samples, t_i = t_top + i·(t_bot − t_top)/n,
    the last exactly at t_bot), stopping at the first sample with d = z_ray − z_s ≤ 0. The
    sample at z_bot always satisfies it, so found = 1 for every ray going down (ray.z < 0)."""
    br = _Bracket()
    br.found = 0
    br.index = 0
    br.t_lo = 0.0
    br.t_hi = 0.0
    br.d_lo = 0.0
    br.d_hi = 0.0
    br.steps = 0
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return br
    zb = shell_bounds(hf)
    t0 = zb[1] / ray[2]
    t1 = zb[0] / ray[2]
    nn = wp.max(n, 1)
    dt = (t1 - t0) / float(nn)
    t_prev = float(t0)
    d_prev = float(0.0)
    t_hit = float(t1)
    d_hit = float(0.0)
    index = int(0)
    found = int(0)
    steps = int(0)
    for i in range(nn + 1):
        t = t0 + float(i) * dt
        if i == nn:
            t = t1
        d = t * ray[2] - surface_z(hf, uv0 + wp.vec2(ray[0], ray[1]) * t, linear)
        steps += 1
        if d <= 0.0:
            found = 1
            index = i
            t_hit = t
            d_hit = d
            if i == 0:
                t_prev = t
                d_prev = d
            break
        t_prev = t
        d_prev = d
    br.found = found
    br.index = index
    br.t_lo = t_prev
    br.t_hi = t_hit
    br.d_lo = d_prev
    br.d_hi = d_hit
    br.steps = steps
    return br


@wp.func
def _secant_t(br: _Bracket) -> float:
    """Zero of the linear interpolation of d between (t_lo, d_lo > 0) and (t_hi, d_hi ≤ 0)."""
    den = br.d_lo - br.d_hi
    if br.index == 0 or den <= 0.0:
        return br.t_hi
    w = br.d_lo / den
    return br.t_lo + w * (br.t_hi - br.t_lo)


@wp.func
def steep_parallax_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_min: int, n_max: int) -> HeightHit:
    """McGuire & McGuire 2005: n = layer_count(ray, n_min, n_max) equal z-steps from z_top to
    z_bot (bilinear heights); returns the first sample at or below the surface, without
    interpolation. Its z is within one layer, (z_top − z_bot)/n, below the crossing bracketed by
    the last two samples."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    br = _linear_march(hf, uv0, ray, layer_count(ray, n_min, n_max), 1)
    return _hit_at(uv0, ray, br.t_hi, br.found, br.steps)


@wp.func
def pom_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_min: int, n_max: int) -> HeightHit:
    """Parallax occlusion mapping (Tatarchuk 2006): the steep-parallax march, then the secant —
    the zero of the linear interpolation of (z_ray − z_s) between the last two samples. Exact
    where the height along the ray is linear (a planar height field)."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    br = _linear_march(hf, uv0, ray, layer_count(ray, n_min, n_max), 1)
    return _hit_at(uv0, ray, _secant_t(br), br.found, br.steps)


@wp.func
def relief_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_linear: int, n_binary: int) -> HeightHit:
    """Relief mapping (Policarpo et al. 2005): a linear search with n_linear equal z-steps (no
    angle dependence), then n_binary bisections of the bracket [last sample above, first sample
    at or below]. Returns the inside end of the final bracket (Policarpo's ``best_depth``), so
    its z error is ≤ (z_top − z_bot)/(n_linear·2^n_binary) when the bracket holds the first
    crossing. No bisection when the very first sample (at z_top) is already a hit."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    br = _linear_march(hf, uv0, ray, n_linear, 1)
    lo = float(br.t_lo)
    hi = float(br.t_hi)
    steps = int(br.steps)
    if br.index > 0:
        for _k in range(n_binary):
            mid = 0.5 * (lo + hi)
            d = mid * ray[2] - surface_z(hf, uv0 + wp.vec2(ray[0], ray[1]) * mid, 1)
            steps += 1
            if d <= 0.0:
                hi = mid
            else:
                lo = mid
    return _hit_at(uv0, ray, hi, br.found, steps)


# displacement_raycast samples the height field this many times per texel crossed: at two the
# chord between samples stays within a quarter of the one-texel chord's error on curved heights.
RAYCAST_STEPS_PER_TEXEL = wp.constant(2.0)


@wp.func
def raycast_step_count(hf: HeightField, ray: wp.vec3, max_steps: int) -> int:
    """Steps of `raycast_search` (linear = 1): n = ceil(k·max(|Δu|·W, |Δv|·H)) + 1 over the
    shell with k = RAYCAST_STEPS_PER_TEXEL, so that each step advances at most 1/k texel in u and
    in v; capped to [1, max_steps]."""
    zb = shell_bounds(hf)
    span = (zb[1] - zb[0]) / wp.max(-ray[2], MIN_NORMAL_COMPONENT)
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    texels = RAYCAST_STEPS_PER_TEXEL * wp.max(
        wp.abs(ray[0]) * span * float(cols), wp.abs(ray[1]) * span * float(rows)
    )
    nf = wp.min(wp.ceil(texels) + 1.0, float(max_steps))
    return wp.max(int(nf), 1)


@wp.func
def _raycast_columns(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, max_steps: int) -> HeightHit:
    """Exact intersection with the nearest-texel field: a DDA through the texel cells (cell
    (col, row) = (floor(u·W), floor((1 − v)·H)), the cells of `sample_nearest`), each a column
    with a flat top at z_c = scale·(h − mid_level). In a cell entered at t_in the ray hits the
    side wall (t_in) if it is already at or below z_c there, else the top (z_c/ray.z) if that
    comes before the cell exit. Visits at most max_steps cells; if the cap stops it first,
    found = 0 with uv/z/t at the point where it stopped."""
    zb = shell_bounds(hf)
    t0 = zb[1] / ray[2]
    t1 = zb[0] / ray[2]
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    ux0 = uv0[0] * float(cols)
    uy0 = (1.0 - uv0[1]) * float(rows)
    dux = ray[0] * float(cols)
    duy = -ray[1] * float(rows)
    ix = int(wp.floor(ux0 + t0 * dux))
    iy = int(wp.floor(uy0 + t0 * duy))
    step_x = int(0)
    step_y = int(0)
    bx = int(0)
    by = int(0)
    tx = float(1.0e30)
    ty = float(1.0e30)
    if dux > 0.0:
        step_x = 1
        bx = ix + 1
        tx = (float(bx) - ux0) / dux
    elif dux < 0.0:
        step_x = -1
        bx = ix
        tx = (float(bx) - ux0) / dux
    if duy > 0.0:
        step_y = 1
        by = iy + 1
        ty = (float(by) - uy0) / duy
    elif duy < 0.0:
        step_y = -1
        by = iy
        ty = (float(by) - uy0) / duy
    t = float(t0)
    t_hit = float(0.0)
    found = int(0)
    steps = int(0)
    for _s in range(max_steps):
        h = hf.height[wrap_or_clamp(iy, rows, hf.wrap), wrap_or_clamp(ix, cols, hf.wrap)]
        zc = hf.scale * (h - hf.mid_level)
        t_out = wp.min(wp.min(tx, ty), t1)
        steps += 1
        if t * ray[2] <= zc:
            found = 1
            t_hit = t
            break
        t_top = zc / ray[2]
        if t_top <= t_out:
            found = 1
            t_hit = t_top
            break
        t = t_out
        if t_out >= t1:
            break  # left the shell bottom: only possible for heights outside [0, 1]
        if tx <= ty:
            ix += step_x
            bx += step_x
            tx = (float(bx) - ux0) / dux
        else:
            iy += step_y
            by += step_y
            ty = (float(by) - uy0) / duy
    if found == 0:
        t_hit = t
    return _hit_at(uv0, ray, t_hit, found, steps)


@wp.func
def raycast_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, linear: int, max_steps: int) -> HeightHit:
    """Displacement by ray casting with the step matched to the texel size.

    linear = 1: n = raycast_step_count(hf, ray, max_steps) equal steps over the shell with
    bilinear heights; within the first step that ends at or below the surface the ray is
    intersected exactly with the linear interpolation of (z_ray − z_s) between its end points.
    linear = 0: exact intersection with the nearest-texel columns (`_raycast_columns`, at most
    max_steps cells; found = 0 if the cap stops it). ``steps`` counts samples (linear = 1) or
    cells (linear = 0)."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    if linear != 0:
        br = _linear_march(hf, uv0, ray, raycast_step_count(hf, ray, max_steps), 1)
        return _hit_at(uv0, ray, _secant_t(br), br.found, br.steps)
    return _raycast_columns(hf, uv0, ray, max_steps)


@wp.func
def _shadow_t_exit(hf: HeightField, hit_z: float, light: wp.vec3) -> float:
    """Ray parameter at which hit + t·light leaves the shell top (≥ 0)."""
    zb = shell_bounds(hf)
    return wp.max(zb[1] - hit_z, 0.0) / light[2]


@wp.func
def shadow_hard(
    hf: HeightField, hit_uv: wp.vec2, hit_z: float, light: wp.vec3, steps: int, linear: int
) -> float:
    """Hard self-shadowing: 1 lit, 0 shadowed. ``steps`` samples p_i = hit + t_i·light,
    t_i = i·t_exit/(steps + 1), i = 1..steps, evenly spaced in z strictly between the hit and the
    shell top (where the ray leaves the shell); shadowed if any has z_ray < z_s − SHADOW_BIAS·scale
    (heights bilinear or nearest per ``linear``). A light at or below the horizon (light.z ≤ 1e-8)
    gives 0."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    dt = _shadow_t_exit(hf, hit_z, light) / float(steps + 1)
    bias = SHADOW_BIAS * hf.scale
    vis = float(1.0)
    for i in range(1, steps + 1):
        t = float(i) * dt
        z_ray = hit_z + t * light[2]
        if z_ray < surface_z(hf, hit_uv + wp.vec2(light[0], light[1]) * t, linear) - bias:
            vis = 0.0
            break
    return vis


@wp.func
def shadow_soft(
    hf: HeightField,
    hit_uv: wp.vec2,
    hit_z: float,
    light: wp.vec3,
    steps: int,
    softness: float,
    linear: int,
) -> float:
    """Layered soft self-shadowing, ∈ [0, 1]. With the samples of `shadow_hard` (n = steps + 1
    intervals, samples i = 1..steps):

        visibility = 1 − clamp(softness · max_i [(z_s(p_i) − z_ray_i)/scale · (1 − i/n)], 0, 1)

    i.e. how far (in units of the relief depth) the surface rises above the light ray, weighted
    so near occluders count more. 1 when nothing rises above the ray; → 0 under a tall occluder
    for softness ≳ 1–4. No bias. scale ≤ 0 gives 1; a light at or below the horizon gives 0."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    if hf.scale <= 0.0:
        return 1.0
    n = steps + 1
    dt = _shadow_t_exit(hf, hit_z, light) / float(n)
    worst = float(0.0)
    for i in range(1, steps + 1):
        t = float(i) * dt
        z_ray = hit_z + t * light[2]
        above = surface_z(hf, hit_uv + wp.vec2(light[0], light[1]) * t, linear) - z_ray
        worst = wp.max(worst, above / hf.scale * (1.0 - float(i) / float(n)))
    return 1.0 - wp.clamp(worst * softness, 0.0, 1.0)


@wp.func
def _horizon_bilinear(horizon: wp.array3d(dtype=float), uv: wp.vec2, k: int, wrap: int) -> float:
    """Channel k of an (H, W, K) map, bilinear in uv (sampling conventions)."""
    rows = horizon.shape[0]
    cols = horizon.shape[1]
    px = uv[0] * float(cols) - 0.5
    py = (1.0 - uv[1]) * float(rows) - 0.5
    x0f = wp.floor(px)
    y0f = wp.floor(py)
    tx = px - x0f
    ty = py - y0f
    x0 = wrap_or_clamp(int(x0f), cols, wrap)
    x1 = wrap_or_clamp(int(x0f) + 1, cols, wrap)
    y0 = wrap_or_clamp(int(y0f), rows, wrap)
    y1 = wrap_or_clamp(int(y0f) + 1, rows, wrap)
    top = horizon[y0, x0, k] * (1.0 - tx) + horizon[y0, x1, k] * tx
    bottom = horizon[y1, x0, k] * (1.0 - tx) + horizon[y1, x1, k] * tx
    return top * (1.0 - ty) + bottom * ty


@wp.func
def horizon_angle(horizon: wp.array3d(dtype=float), uv: wp.vec2, light: wp.vec3, wrap: int) -> float:
    """Horizon elevation H(φ_L) towards the light's azimuth. φ_L = atan2(light.y·H, light.x·W)
    ∈ [0, 2π) is measured in TEXEL space (x = columns = +u, y = +v), as the horizon map's
    azimuths φ_k = 2πk/K are; the two neighbouring azimuths are blended with hat functions that
    sum to 1 (Sloan & Cohen 2000), each channel bilinear in uv. A vertical light uses φ_L = 0."""
    rows = horizon.shape[0]
    cols = horizon.shape[1]
    dirs = horizon.shape[2]
    phi = wp.atan2(light[1] * float(rows), light[0] * float(cols))
    if phi < 0.0:
        phi += 2.0 * wp.pi
    s = phi * float(dirs) / (2.0 * wp.pi)
    sf = wp.floor(s)
    w = s - sf
    k0 = wrap_or_clamp(int(sf), dirs, 1)
    k1 = wrap_or_clamp(k0 + 1, dirs, 1)
    return (1.0 - w) * _horizon_bilinear(horizon, uv, k0, wrap) + w * _horizon_bilinear(horizon, uv, k1, wrap)


@wp.func
def horizon_visibility(
    horizon: wp.array3d(dtype=float), uv: wp.vec2, light: wp.vec3, hf_wrap: int, soft_width: float
) -> float:
    """Horizon-map shadow ∈ [0, 1] (Max 1988; Sloan & Cohen 2000). The light elevation is
    θ_L = asin(light.z) (light = unit world vector in uvz). soft_width ≤ 0: 1 if θ_L > H(φ_L)
    else 0; soft_width = w > 0: smoothstep from H − w to H + w (radians). A light at or below the
    horizon (light.z ≤ 1e-8) gives 0 in both modes.

    The map must come from `warpbump.horizon.horizon_map(scale·h, texel_size_world)` with
    square world texels (|Pu|/W = |Pv|/H), so its angles are world elevations like θ_L."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    theta = wp.asin(wp.min(light[2], 1.0))
    h = horizon_angle(horizon, uv, light, hf_wrap)
    if soft_width <= 0.0:
        if theta > h:
            return 1.0
        return 0.0
    x = wp.clamp((theta - (h - soft_width)) / (2.0 * soft_width), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
