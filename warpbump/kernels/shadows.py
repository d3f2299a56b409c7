"""Self-shadows of the height field (device code only): hard and soft shadow rays marched
through the height field (`shadow_hard`, `shadow_soft`, with the maximum mip-map of
`kernels.maxmip`) and horizon-map visibility (Max 1988; Sloan & Cohen 2000).
"""

import warp as wp

from .maxmip import shadow_march_max
from .sampling import wrap_or_clamp
from .uvz import MIN_NORMAL_COMPONENT, SHADOW_BIAS, HeightField, shadow_t_exit, surface_z

wp.set_module_options({"enable_backward": False})


@wp.func
def shadow_hard(
    hf: HeightField, hit_uv: wp.vec2, hit_z: float, light: wp.vec3, steps: int, linear: int
) -> float:
    """Hard self-shadowing: 1 lit, 0 shadowed. ``steps`` samples p_i = hit + t_i·light,
    t_i = i·t_exit/(steps + 1), i = 1..steps, evenly spaced in z strictly between the hit and the
    shell top (where the ray leaves the shell); shadowed if any has z_ray < z_s − SHADOW_BIAS·scale
    (heights bilinear or nearest per ``linear``). A light at or below the horizon (light.z ≤ 1e-8)
    gives 0. With a maximum mip-map the samples it proves to be lit are skipped
    (`shadow_march_max`, same result)."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    if hf.max_levels > 0:
        return shadow_march_max(hf, hit_uv, hit_z, light, steps, 0.0, linear, 0)
    dt = shadow_t_exit(hf, hit_z, light) / float(steps + 1)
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
    for softness ≳ 1–4. No bias. scale ≤ 0 gives 1; a light at or below the horizon gives 0.
    With a maximum mip-map the samples it proves to be below the light ray are skipped
    (`shadow_march_max`, same result)."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    if hf.scale <= 0.0:
        return 1.0
    if hf.max_levels > 0:
        return shadow_march_max(hf, hit_uv, hit_z, light, steps, softness, linear, 1)
    n = steps + 1
    dt = shadow_t_exit(hf, hit_z, light) / float(n)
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
    horizon: wp.array3d(dtype=float),
    uv: wp.vec2,
    light: wp.vec3,
    hf_wrap: int,
    soft_width: float,
    signed_map: int,
) -> float:
    """Horizon-map shadow ∈ [0, 1] (Max 1988; Sloan & Cohen 2000). The light elevation is
    θ_L = asin(light.z) (light = unit world vector in uvz). soft_width ≤ 0: 1 if θ_L > H(φ_L)
    else 0; soft_width = w > 0: smoothstep from H − w to H + w (radians). With signed_map = 0 a light
    at or below the tangent plane (light.z ≤ 1e-8) gives 0 in both modes; with signed_map = 1 it is
    compared with the horizon like any other (the signed horizons of
    `warpbump.baking.horizon.mesh_horizon_map`, where a convex base lets such a light through).

    The map must come from `warpbump.baking.horizon.horizon_map(scale·h, texel_size_world)` with
    square world texels (|Pu|/W = |Pv|/H), or from `mesh_horizon_map`, so its angles are world
    elevations like θ_L."""
    if signed_map == 0 and light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    theta = wp.asin(wp.clamp(light[2], -1.0, 1.0))
    h = horizon_angle(horizon, uv, light, hf_wrap)
    if soft_width <= 0.0:
        if theta > h:
            return 1.0
        return 0.0
    x = wp.clamp((theta - (h - soft_width)) / (2.0 * soft_width), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
