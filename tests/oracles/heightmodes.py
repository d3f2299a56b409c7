"""NumPy float64 oracles of the height-field modes (`warpbump.kernels.heightmodes`), the test
kernels that run the device functions on arrays of rays, and the near-tie-aware comparison.

Shared by tests/test_heightmodes.py, tests/test_maxmip.py and tests/test_shade_oracle.py (see the
first for what "exact up to near-ties" means).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from warpbump.kernels.heightmodes import (
    parallax_limited_uv,
    parallax_uv,
    pom_search,
    raycast_search,
    relief_search,
    steep_parallax_search,
)
from warpbump.kernels.shadows import horizon_visibility, shadow_hard, shadow_soft
from warpbump.kernels.uvz import HeightField, surface_z, world_to_uvz

wp.set_module_options({"enable_backward": False})

STEEP, POM, RELIEF, RAYCAST = 0, 1, 2, 3
UV_TOL = 1e-4
VIS_TOL = 1e-4


# --------------------------------------------------------------------------------------------
# Test kernels (module scope: one compile for the whole file)
# --------------------------------------------------------------------------------------------


@wp.kernel
def k_world_to_uvz(
    pu: wp.array(dtype=wp.vec3),
    pv: wp.array(dtype=wp.vec3),
    n: wp.array(dtype=wp.vec3),
    d: wp.array(dtype=wp.vec3),
    out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    out[i] = world_to_uvz(pu[i], pv[i], n[i], d[i])


@wp.kernel
def k_surface_z(hf: HeightField, uv: wp.array(dtype=wp.vec2), linear: int, out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = surface_z(hf, uv[i], linear)


@wp.kernel
def k_parallax(
    hf: HeightField,
    uv: wp.array(dtype=wp.vec2),
    view: wp.array(dtype=wp.vec3),
    out_kaneko: wp.array(dtype=wp.vec2),
    out_welsh: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    out_kaneko[i] = parallax_uv(hf, uv[i], view[i])
    out_welsh[i] = parallax_limited_uv(hf, uv[i], view[i])


@wp.kernel
def k_search(
    hf: HeightField,
    uv: wp.array(dtype=wp.vec2),
    ray: wp.array(dtype=wp.vec3),
    mode: int,
    p0: int,
    p1: int,
    found: wp.array(dtype=int),
    hit_uv: wp.array(dtype=wp.vec2),
    hit_z: wp.array(dtype=float),
    hit_t: wp.array(dtype=float),
    steps: wp.array(dtype=int),
):
    i = wp.tid()
    hit = steep_parallax_search(hf, uv[i], ray[i], p0, p1)
    if mode == 1:
        hit = pom_search(hf, uv[i], ray[i], p0, p1)
    elif mode == 2:
        hit = relief_search(hf, uv[i], ray[i], p0, p1)
    elif mode == 3:
        hit = raycast_search(hf, uv[i], ray[i], p0, p1)
    found[i] = hit.found
    hit_uv[i] = hit.uv
    hit_z[i] = hit.z
    hit_t[i] = hit.t
    steps[i] = hit.steps


@wp.kernel
def k_shadow(
    hf: HeightField,
    uv: wp.array(dtype=wp.vec2),
    z: wp.array(dtype=float),
    light: wp.array(dtype=wp.vec3),
    steps: int,
    softness: float,
    linear: int,
    hard: wp.array(dtype=float),
    soft: wp.array(dtype=float),
):
    i = wp.tid()
    hard[i] = shadow_hard(hf, uv[i], z[i], light[i], steps, linear)
    soft[i] = shadow_soft(hf, uv[i], z[i], light[i], steps, softness, linear)


@wp.kernel
def k_horizon(
    horizon: wp.array3d(dtype=float),
    uv: wp.array(dtype=wp.vec2),
    light: wp.array(dtype=wp.vec3),
    wrap: int,
    soft_width: float,
    signed_map: int,
    out: wp.array(dtype=float),
):
    i = wp.tid()
    out[i] = horizon_visibility(horizon, uv[i], light[i], wrap, soft_width, signed_map)


# --------------------------------------------------------------------------------------------
# Host helpers
# --------------------------------------------------------------------------------------------


class Field:
    """A height field on both sides: the Warp struct and the float64 copy the oracles read
    (the float32 values the kernel sees, widened)."""

    def __init__(self, h, scale, mid_level, wrap, device):
        h32 = np.ascontiguousarray(h, dtype=np.float32)
        self.h = h32.astype(np.float64)
        self.rows, self.cols = h32.shape
        self.scale = float(np.float32(scale))
        self.mid = float(np.float32(mid_level))
        self.wrap = int(wrap)
        self.array = wp.array(h32, dtype=float, device=device)
        self.hf = HeightField()
        self.hf.height = self.array
        self.hf.scale = self.scale
        self.hf.mid_level = self.mid
        self.hf.wrap = self.wrap
        self.device = device

    @property
    def z_bot(self):
        return -self.scale * self.mid

    @property
    def z_top(self):
        return self.scale * (1.0 - self.mid)


def wp_vec(a, dtype, device):
    return wp.array(np.ascontiguousarray(a, dtype=np.float32), dtype=dtype, device=device)


def run_search(field, uv0, rays, mode, p0, p1):
    dev = field.device
    n = len(uv0)
    outs = [
        wp.zeros(n, dtype=int, device=dev),
        wp.zeros(n, dtype=wp.vec2, device=dev),
        wp.zeros(n, dtype=float, device=dev),
        wp.zeros(n, dtype=float, device=dev),
        wp.zeros(n, dtype=int, device=dev),
    ]
    wp.launch(
        k_search,
        dim=n,
        inputs=[field.hf, wp_vec(uv0, wp.vec2, dev), wp_vec(rays, wp.vec3, dev), mode, p0, p1],
        outputs=outs,
        device=dev,
    )
    found, uv, z, t, steps = (o.numpy() for o in outs)
    return {"found": found, "uv": uv.astype(np.float64), "z": z, "t": t, "steps": steps}


def run_shadow(field, uv, z, lights, steps, softness, linear):
    dev = field.device
    n = len(uv)
    hard = wp.zeros(n, dtype=float, device=dev)
    soft = wp.zeros(n, dtype=float, device=dev)
    wp.launch(
        k_shadow,
        dim=n,
        inputs=[
            field.hf,
            wp_vec(uv, wp.vec2, dev),
            wp_vec(z, float, dev),
            wp_vec(lights, wp.vec3, dev),
            steps,
            softness,
            linear,
        ],
        outputs=[hard, soft],
        device=dev,
    )
    return hard.numpy().astype(np.float64), soft.numpy().astype(np.float64)


def run_horizon(horizon, uv, lights, wrap, soft_width, device, signed_map=0):
    n = len(uv)
    out = wp.zeros(n, dtype=float, device=device)
    wp.launch(
        k_horizon,
        dim=n,
        inputs=[
            wp.array(np.ascontiguousarray(horizon, np.float32), dtype=float, device=device),
            wp_vec(uv, wp.vec2, device),
            wp_vec(lights, wp.vec3, device),
            wrap,
            soft_width,
            signed_map,
        ],
        outputs=[out],
        device=device,
    )
    return out.numpy().astype(np.float64)


def random_rays(rng, n, min_elev_deg=10.0, max_elev_deg=80.0, lu=1.0, lv=1.0):
    """uvz images of unit world directions going into the surface, for the orthogonal frame
    Pu = (lu, 0, 0), Pv = (0, lv, 0), N = (0, 0, 1); elevation above the tangent plane uniform in
    the given range. Returned as float32 (what the kernel sees) widened to float64."""
    elev = np.radians(rng.uniform(min_elev_deg, max_elev_deg, n))
    az = rng.uniform(0, 2 * np.pi, n)
    d = np.stack([np.cos(elev) * np.cos(az) / lu, np.cos(elev) * np.sin(az) / lv, -np.sin(elev)], 1)
    return d.astype(np.float32).astype(np.float64)


def f32(a):
    return np.asarray(a, np.float32).astype(np.float64)


# --------------------------------------------------------------------------------------------
# Float64 oracles (scalar Python, same algorithms as the device code)
# --------------------------------------------------------------------------------------------


def _idx(i, n, wrap):
    return i % n if wrap else min(max(i, 0), n - 1)


def o_bilinear(h, u, v, wrap):
    rows, cols = h.shape
    px, py = u * cols - 0.5, (1.0 - v) * rows - 0.5
    x0, y0 = math.floor(px), math.floor(py)
    tx, ty = px - x0, py - y0
    xa, xb = _idx(x0, cols, wrap), _idx(x0 + 1, cols, wrap)
    ya, yb = _idx(y0, rows, wrap), _idx(y0 + 1, rows, wrap)
    top = h[ya, xa] * (1 - tx) + h[ya, xb] * tx
    bottom = h[yb, xa] * (1 - tx) + h[yb, xb] * tx
    return top * (1 - ty) + bottom * ty


def o_nearest(h, u, v, wrap):
    rows, cols = h.shape
    return h[_idx(math.floor((1.0 - v) * rows), rows, wrap), _idx(math.floor(u * cols), cols, wrap)]


def o_zs(f, u, v, linear=True):
    h = o_bilinear(f.h, u, v, f.wrap) if linear else o_nearest(f.h, u, v, f.wrap)
    return f.scale * (h - f.mid)


def o_layer_count(rz, n_min, n_max):
    c = min(abs(rz), 1.0)
    nf = n_max + (n_min - n_max) * c
    return max(math.floor(nf + 0.5), 1), abs(nf + 0.5 - round(nf + 0.5))


def o_march(f, u0, v0, ray, n, linear=True):
    """(found, index, t_lo, t_hi, d_lo, d_hi, steps, margin) of the linear march."""
    a, b, c = ray
    t0, t1 = f.z_top / c, f.z_bot / c
    n = max(n, 1)
    dt = (t1 - t0) / n
    t_prev, d_prev, margin = t0, 0.0, np.inf
    for i in range(n + 1):
        t = t1 if i == n else t0 + i * dt
        d = t * c - o_zs(f, u0 + t * a, v0 + t * b, linear)
        margin = min(margin, abs(d))
        if d <= 0:
            if i == 0:
                t_prev, d_prev = t, d
            return 1, i, t_prev, t, d_prev, d, i + 1, margin
        t_prev, d_prev = t, d
    raise AssertionError("the march always ends at or below the surface")


def o_secant(index, t_lo, t_hi, d_lo, d_hi):
    if index == 0 or d_lo - d_hi <= 0:
        return t_hi
    return t_lo + d_lo / (d_lo - d_hi) * (t_hi - t_lo)


def o_hit(u0, v0, ray, t, found, steps, margin):
    return (found, u0 + t * ray[0], v0 + t * ray[1], t * ray[2], t, steps, margin)


def o_steep(f, u0, v0, ray, n_min, n_max):
    n, m_n = o_layer_count(ray[2], n_min, n_max)
    fnd, _i, _tl, th, _dl, _dh, steps, m = o_march(f, u0, v0, ray, n)
    return o_hit(u0, v0, ray, th, fnd, steps, min(m, m_n * f.scale))


def o_pom(f, u0, v0, ray, n_min, n_max):
    n, m_n = o_layer_count(ray[2], n_min, n_max)
    fnd, i, tl, th, dl, dh, steps, m = o_march(f, u0, v0, ray, n)
    return o_hit(u0, v0, ray, o_secant(i, tl, th, dl, dh), fnd, steps, min(m, m_n * f.scale))


def o_relief(f, u0, v0, ray, n_linear, n_binary):
    fnd, i, lo, hi, _dl, _dh, steps, m = o_march(f, u0, v0, ray, n_linear)
    if i > 0:
        for _ in range(n_binary):
            mid = 0.5 * (lo + hi)
            d = mid * ray[2] - o_zs(f, u0 + mid * ray[0], v0 + mid * ray[1])
            m = min(m, abs(d))
            steps += 1
            if d <= 0:
                hi = mid
            else:
                lo = mid
    return o_hit(u0, v0, ray, hi, fnd, steps, m)


def o_raycast_n(f, ray, max_steps):
    span = (f.z_top - f.z_bot) / max(-ray[2], 1e-8)
    texels = 2.0 * max(abs(ray[0]) * span * f.cols, abs(ray[1]) * span * f.rows)  # RAYCAST_STEPS_PER_TEXEL
    nf = min(math.ceil(texels) + 1.0, float(max_steps))
    return max(int(nf), 1), abs(texels - round(texels)) * f.scale


def o_raycast_linear(f, u0, v0, ray, max_steps):
    n, m_n = o_raycast_n(f, ray, max_steps)
    fnd, i, tl, th, dl, dh, steps, m = o_march(f, u0, v0, ray, n)
    return o_hit(u0, v0, ray, o_secant(i, tl, th, dl, dh), fnd, steps, min(m, m_n))


def o_raycast_columns(f, u0, v0, ray, max_steps):
    """The DDA of the device code in float64; margin = closest of its comparisons, in z units."""
    a, b, c = ray
    t0, t1 = f.z_top / c, f.z_bot / c
    ux0, uy0, dux, duy = u0 * f.cols, (1.0 - v0) * f.rows, a * f.cols, -b * f.rows
    ix, iy = math.floor(ux0 + t0 * dux), math.floor(uy0 + t0 * duy)
    sx = 1 if dux > 0 else (-1 if dux < 0 else 0)
    sy = 1 if duy > 0 else (-1 if duy < 0 else 0)
    bx, by = ix + (sx > 0), iy + (sy > 0)
    tx = (bx - ux0) / dux if sx else 1e30
    ty = (by - uy0) / duy if sy else 1e30
    t, margin = t0, np.inf
    for s in range(max_steps):
        zc = f.scale * (f.h[_idx(iy, f.rows, f.wrap), _idx(ix, f.cols, f.wrap)] - f.mid)
        t_out = min(tx, ty, t1)
        margin = min(margin, abs(t * c - zc), abs(tx - ty) * abs(c))
        if t * c <= zc:
            return o_hit(u0, v0, ray, t, 1, s + 1, margin)
        t_top = zc / c
        margin = min(margin, abs(t_top - t_out) * abs(c))
        if t_top <= t_out:
            return o_hit(u0, v0, ray, t_top, 1, s + 1, margin)
        t = t_out
        if t_out >= t1:
            return o_hit(u0, v0, ray, t, 0, s + 1, margin)
        if tx <= ty:
            ix, bx = ix + sx, bx + sx
            tx = (bx - ux0) / dux
        else:
            iy, by = iy + sy, by + sy
            ty = (by - uy0) / duy
    return o_hit(u0, v0, ray, t, 0, max_steps, margin)


def brute_columns(f, u0, v0, ray):
    """Independent brute force: the first entry of the ray segment [t_top, t_bot] into any of the
    boxes [col/W, (col+1)/W] × [1 − (row+1)/H, 1 − row/H] × (−∞, z_c] of the nearest-texel field."""
    a, b, c = ray
    t0, t1 = f.z_top / c, f.z_bot / c
    ux = np.array([u0 + t0 * a, u0 + t1 * a]) * f.cols
    uy = (1.0 - np.array([v0 + t0 * b, v0 + t1 * b])) * f.rows
    xs = np.arange(math.floor(ux.min()) - 1, math.floor(ux.max()) + 2)
    ys = np.arange(math.floor(uy.min()) - 1, math.floor(uy.max()) + 2)
    X, Y = np.meshgrid(xs, ys)
    wrapx = X % f.cols if f.wrap else np.clip(X, 0, f.cols - 1)
    wrapy = Y % f.rows if f.wrap else np.clip(Y, 0, f.rows - 1)
    zc = f.scale * (f.h[wrapy, wrapx] - f.mid)

    def slab(lo, hi, p0, dp):
        if dp == 0:
            inside = (lo <= p0) & (p0 <= hi)
            return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
        ta, tb = (lo - p0) / dp, (hi - p0) / dp
        return np.minimum(ta, tb), np.maximum(ta, tb)

    ulo, uhi = slab(X / f.cols, (X + 1) / f.cols, u0, a)
    vlo, vhi = slab(1.0 - (Y + 1) / f.rows, 1.0 - Y / f.rows, v0, b)
    enter = np.maximum.reduce([np.full_like(zc, t0), ulo, vlo, zc / c])
    leave = np.minimum.reduce([np.full_like(zc, t1), uhi, vhi])
    t = enter[enter <= leave].min()
    return u0 + t * a, v0 + t * b, t * c


def o_shadow(f, u, v, z, light, steps, softness, linear):
    """(hard, soft, margin of the hard decision)."""
    if light[2] <= 1e-8:
        return 0.0, 0.0, np.inf
    n = steps + 1
    dt = max(f.z_top - z, 0.0) / light[2] / n
    bias = 1e-3 * f.scale
    hard, worst, margin = 1.0, 0.0, np.inf
    for i in range(1, steps + 1):
        t = i * dt
        zr = z + t * light[2]
        zs = o_zs(f, u + t * light[0], v + t * light[1], linear)
        if hard == 1.0:
            margin = min(margin, abs(zr - (zs - bias)))
            if zr < zs - bias:
                hard = 0.0
        worst = max(worst, (zs - zr) / f.scale * (1 - i / n))
    return hard, 1.0 - min(max(worst * softness, 0.0), 1.0), margin


def o_horizon(hmap, u, v, light, wrap, soft_width, signed=False):
    """(visibility, margin |θ_L − H|). Unsigned: a light at or below the tangent plane is 0;
    signed: compared with the horizon like any other."""
    rows, cols, k = hmap.shape
    if not signed and light[2] <= 1e-8:
        return 0.0, np.inf
    phi = math.atan2(light[1] * rows, light[0] * cols) % (2 * np.pi)
    s = phi * k / (2 * np.pi)
    k0 = math.floor(s)
    w = s - k0
    h0 = o_bilinear(hmap[:, :, k0 % k], u, v, wrap)
    h1 = o_bilinear(hmap[:, :, (k0 + 1) % k], u, v, wrap)
    hz = (1 - w) * h0 + w * h1
    theta = math.asin(min(max(light[2], -1.0), 1.0))
    if soft_width <= 0:
        return float(theta > hz), abs(theta - hz)
    x = min(max((theta - (hz - soft_width)) / (2 * soft_width), 0.0), 1.0)
    return x * x * (3 - 2 * x), np.inf


def compare_hits(got, want, scale, z_tol):
    """Per-ray agreement (see the module docstring); returns the agreeing fraction."""
    w = np.array(want, dtype=np.float64)  # columns: found, u, v, z, t, steps, margin
    uv_err = np.abs(got["uv"] - w[:, 1:3]).max(axis=1)
    z_err = np.abs(got["z"] - w[:, 3])
    ok = (got["found"] == w[:, 0]) & (got["steps"] == w[:, 5]) & (uv_err <= UV_TOL) & (z_err <= z_tol)
    assert ok.mean() >= 0.99, f"only {ok.mean():.3%} of rays agree with the oracle"
    bad_margin = w[~ok, 6]
    assert np.all(bad_margin < 1e-4 * scale), f"disagreement away from a near-tie: margins {bad_margin}"
    return ok.mean(), uv_err[ok].max(), z_err[ok].max()
