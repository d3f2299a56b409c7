"""Height-field shading modes (device code only): parallax (Kaneko et al. 2001), offset
limiting (Welsh 2004), steep parallax (McGuire & McGuire 2005), parallax occlusion mapping
(Tatarchuk 2006), relief mapping (Policarpo et al. 2005) and the exact ray cast, one function
per mode, in the (u, v, z) space of `kernels.uvz`. Results are `HeightHit`s; a ray that does
not go into the surface (ray.z > −1e-8) is never found: ``found`` = 0, uv = uv0, z = t = 0,
steps = 0. Hit uvs are neither wrapped nor clamped (research §2.13).
"""

import warp as wp

from .maxmip import linear_march_max
from .sampling import wrap_or_clamp
from .uvz import (
    MIN_NORMAL_COMPONENT,
    Bracket,
    HeightField,
    HeightHit,
    hit_at,
    layer_count,
    march_d,
    march_t,
    no_hit,
    shell_bounds,
    surface_z,
)

wp.set_module_options({"enable_backward": False})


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
def _linear_march(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n: int, linear: int) -> Bracket:
    """n equal z-steps from z_top to z_bot (n + 1 samples, t_i = t_top + i·(t_bot − t_top)/n,
    the last exactly at t_bot), stopping at the first sample with d = z_ray − z_s ≤ 0. The
    sample at z_bot always satisfies it, so found = 1 for every ray going down (ray.z < 0)."""
    br = Bracket()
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
        t = march_t(t0, t1, dt, nn, i)
        d = march_d(hf, uv0, ray, t, linear)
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
def _secant_t(br: Bracket) -> float:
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
        return no_hit(uv0)
    br = _linear_march(hf, uv0, ray, layer_count(ray, n_min, n_max), 1)
    return hit_at(uv0, ray, br.t_hi, br.found, br.steps)


@wp.func
def pom_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_min: int, n_max: int) -> HeightHit:
    """Parallax occlusion mapping (Tatarchuk 2006): the steep-parallax march, then the secant —
    the zero of the linear interpolation of (z_ray − z_s) between the last two samples. Exact
    where the height along the ray is linear (a planar height field)."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return no_hit(uv0)
    br = _linear_march(hf, uv0, ray, layer_count(ray, n_min, n_max), 1)
    return hit_at(uv0, ray, _secant_t(br), br.found, br.steps)


@wp.func
def relief_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_linear: int, n_binary: int) -> HeightHit:
    """Relief mapping (Policarpo et al. 2005): a linear search with n_linear equal z-steps (no
    angle dependence), then n_binary bisections of the bracket [last sample above, first sample
    at or below]. Returns the inside end of the final bracket (Policarpo's ``best_depth``), so
    its z error is ≤ (z_top − z_bot)/(n_linear·2^n_binary) when the bracket holds the first
    crossing. No bisection when the very first sample (at z_top) is already a hit."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return no_hit(uv0)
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
    return hit_at(uv0, ray, hi, br.found, steps)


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
    return hit_at(uv0, ray, t_hit, found, steps)


@wp.func
def raycast_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, linear: int, max_steps: int) -> HeightHit:
    """Displacement by ray casting with the step matched to the texel size.

    linear = 1: n = raycast_step_count(hf, ray, max_steps) equal steps over the shell with
    bilinear heights; within the first step that ends at or below the surface the ray is
    intersected exactly with the linear interpolation of (z_ray − z_s) between its end points.
    With a maximum mip-map (hf.max_levels > 0) the samples it proves to be above the surface
    are skipped (`linear_march_max`): the same hit, far fewer samples read.
    linear = 0: exact intersection with the nearest-texel columns (`_raycast_columns`, at most
    max_steps cells; found = 0 if the cap stops it). ``steps`` counts samples (linear = 1;
    plus the max-mip cells visited, if any) or cells (linear = 0)."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return no_hit(uv0)
    if linear != 0:
        n = raycast_step_count(hf, ray, max_steps)
        br = Bracket()
        if hf.max_levels > 0:
            br = linear_march_max(hf, uv0, ray, n)
        else:
            br = _linear_march(hf, uv0, ray, n, 1)
        return hit_at(uv0, ray, _secant_t(br), br.found, br.steps)
    return _raycast_columns(hf, uv0, ray, max_steps)
