"""Height-field shading modes (warpbump.kernels.heightmodes) against NumPy float64 oracles of the
same algorithms, and against analytic cases (ramps, constant fields, walls, brute force).

About exactness. The searches take discrete decisions (is this sample at or below the surface?
how many layers? which texel cell comes next?). The Warp kernels decide in float32, the oracles in
float64, so a decision whose two sides differ by a few float32 ulps may go the other way and move a
hit by a whole step. Every oracle therefore also returns the *margin* of its closest decision
(e.g. min |z_ray − z_s| over the samples it tested). A test accepts a ray only if it agrees to
the stated tolerance; it then requires (a) ≥ 99 % of the rays to agree and (b) every disagreeing
ray to have a margin below 1e-4·scale (a genuine near-tie), so a real bug cannot hide in the 1 %.
In practice no ray disagrees for the seeds used here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from warpbump.horizon import horizon_map
from warpbump.kernels.heightmodes import (
    HeightField,
    horizon_visibility,
    parallax_limited_uv,
    parallax_uv,
    pom_search,
    raycast_search,
    relief_search,
    shadow_hard,
    shadow_soft,
    steep_parallax_search,
    surface_z,
    world_to_uvz,
)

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
    out: wp.array(dtype=float),
):
    i = wp.tid()
    out[i] = horizon_visibility(horizon, uv[i], light[i], wrap, soft_width)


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


def run_horizon(horizon, uv, lights, wrap, soft_width, device):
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


def o_horizon(hmap, u, v, light, wrap, soft_width):
    """(visibility, margin |θ_L − H|)."""
    rows, cols, k = hmap.shape
    if light[2] <= 1e-8:
        return 0.0, np.inf
    phi = math.atan2(light[1] * rows, light[0] * cols) % (2 * np.pi)
    s = phi * k / (2 * np.pi)
    k0 = math.floor(s)
    w = s - k0
    h0 = o_bilinear(hmap[:, :, k0 % k], u, v, wrap)
    h1 = o_bilinear(hmap[:, :, (k0 + 1) % k], u, v, wrap)
    hz = (1 - w) * h0 + w * h1
    theta = math.asin(min(light[2], 1.0))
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


# --------------------------------------------------------------------------------------------
# Oracle agreement
# --------------------------------------------------------------------------------------------


def test_world_to_uvz_matches_solve(device, rng):
    n = 300
    pu = rng.normal(size=(n, 3))
    pv = rng.normal(size=(n, 3))
    nn = np.cross(pu, pv) + 0.3 * rng.normal(size=(n, 3))  # not orthogonal to Pu, Pv
    nn /= np.linalg.norm(nn, axis=1, keepdims=True)
    d = rng.normal(size=(n, 3))
    pu, pv, nn, d = f32(pu), f32(pv), f32(nn), f32(d)
    # Degenerate frames at the end: Pv ∥ Pu, and a zero Pu.
    pu[-2], pv[-2] = [1.0, 2.0, 0.0], [2.0, 4.0, 0.0]
    pu[-1] = 0.0
    out = wp.zeros(n, dtype=wp.vec3, device=device)
    arrs = [wp_vec(x, wp.vec3, device) for x in (pu, pv, nn, d)]
    wp.launch(k_world_to_uvz, dim=n, inputs=arrs, outputs=[out], device=device)
    got = out.numpy().astype(np.float64)
    want = np.array([np.linalg.solve(np.stack([pu[i], pv[i], nn[i]], 1), d[i]) for i in range(n - 2)])
    cond = np.array([np.linalg.cond(np.stack([pu[i], pv[i], nn[i]], 1)) for i in range(n - 2)])
    err = np.abs(got[:-2] - want).max(axis=1) / (np.abs(want).max(axis=1) * cond)
    assert err.max() < 1e-5
    # Degenerate frames: no UV motion, the normal component kept.
    for i in (n - 2, n - 1):
        np.testing.assert_allclose(got[i], [0.0, 0.0, d[i] @ nn[i]], atol=1e-6)


@pytest.mark.parametrize("wrap", [0, 1])
def test_surface_z_matches_oracle(device, rng, wrap):
    f = Field(rng.random((12, 16)), 0.3, 0.4, wrap, device)
    uv = f32(rng.uniform(-0.3, 1.3, size=(400, 2)))
    for linear in (0, 1):
        out = wp.zeros(len(uv), dtype=float, device=device)
        wp.launch(
            k_surface_z,
            dim=len(uv),
            inputs=[f.hf, wp_vec(uv, wp.vec2, device), linear],
            outputs=[out],
            device=device,
        )
        want = [o_zs(f, u, v, bool(linear)) for u, v in uv]
        np.testing.assert_allclose(out.numpy(), want, atol=1e-6)


def test_parallax_matches_oracle(device, rng):
    f = Field(rng.random((12, 16)), 0.08, 0.5, 1, device)
    n = 400
    uv0 = f32(rng.random((n, 2)))
    view = -random_rays(rng, n, 5.0, 89.0)
    ka, we = wp.zeros(n, dtype=wp.vec2, device=device), wp.zeros(n, dtype=wp.vec2, device=device)
    wp.launch(
        k_parallax,
        dim=n,
        inputs=[f.hf, wp_vec(uv0, wp.vec2, device), wp_vec(view, wp.vec3, device)],
        outputs=[ka, we],
        device=device,
    )
    z = np.array([o_zs(f, u, v) for u, v in uv0])
    np.testing.assert_allclose(ka.numpy(), uv0 + z[:, None] * view[:, :2] / view[:, 2:3], atol=UV_TOL)
    np.testing.assert_allclose(we.numpy(), uv0 + z[:, None] * view[:, :2], atol=UV_TOL)


SEARCH_CASES = [
    ("steep", STEEP, 8, 32, o_steep),
    ("pom", POM, 8, 32, o_pom),
    ("relief", RELIEF, 16, 6, o_relief),
    ("raycast_linear", RAYCAST, 1, 256, lambda f, u, v, r, _lin, m: o_raycast_linear(f, u, v, r, m)),
    ("raycast_columns", RAYCAST, 0, 256, lambda f, u, v, r, _lin, m: o_raycast_columns(f, u, v, r, m)),
]


@pytest.mark.parametrize(
    ("name", "mode", "p0", "p1", "oracle"), SEARCH_CASES, ids=[c[0] for c in SEARCH_CASES]
)
@pytest.mark.parametrize(("wrap", "mid"), [(1, 0.5), (0, 1.0)])
def test_search_matches_oracle(device, rng, name, mode, p0, p1, oracle, wrap, mid):
    """Random (rough) 12×16 field, random rays from 10° to 80° elevation."""
    f = Field(rng.random((12, 16)), 0.1, mid, wrap, device)
    n = 300
    uv0 = f32(rng.uniform(0.1, 0.9, size=(n, 2)))
    rays = random_rays(rng, n)
    got = run_search(f, uv0, rays, mode, p0, p1)
    want = [oracle(f, u, v, r, p0, p1) for (u, v), r in zip(uv0, rays, strict=True)]
    assert got["found"].all()
    compare_hits(got, want, f.scale, z_tol=1e-5)


def test_searches_reject_rays_going_up(device):
    f = Field(np.full((4, 4), 0.5), 0.1, 0.5, 1, device)
    uv0 = np.array([[0.3, 0.6], [0.5, 0.5]])
    rays = np.array([[0.3, 0.1, 0.5], [0.2, 0.0, 0.0]])
    for mode, p0, p1 in [(STEEP, 8, 32), (POM, 8, 32), (RELIEF, 16, 6), (RAYCAST, 1, 64), (RAYCAST, 0, 64)]:
        got = run_search(f, uv0, rays, mode, p0, p1)
        assert not got["found"].any()
        np.testing.assert_allclose(got["uv"], uv0, atol=1e-7)
        assert (got["steps"] == 0).all()


def test_raycast_columns_step_cap(device):
    """A grazing ray over a deep field needs many cells; a cap of 2 stops it: found = 0."""
    f = Field(np.zeros((8, 8)), 0.5, 0.0, 1, device)
    ray = random_rays(np.random.default_rng(1), 1, 10.0, 10.0)
    got = run_search(f, np.array([[0.5, 0.5]]), ray, RAYCAST, 0, 2)
    assert got["found"][0] == 0 and got["steps"][0] == 2
    got = run_search(f, np.array([[0.5, 0.5]]), ray, RAYCAST, 0, 256)
    assert got["found"][0] == 1
    np.testing.assert_allclose(got["z"][0], f.z_bot, atol=1e-6)


@pytest.mark.parametrize("linear", [0, 1])
def test_shadows_match_oracle(device, rng, linear):
    f = Field(rng.random((12, 16)), 0.1, 0.5, 1, device)
    n = 400
    uv = f32(rng.random((n, 2)))
    z = f32([o_zs(f, u, v, bool(linear)) for u, v in uv])
    lights = -random_rays(rng, n, -5.0, 80.0)  # a few below the horizon
    hard, soft = run_shadow(f, uv, z, lights, 24, 2.0, linear)
    want = np.array(
        [o_shadow(f, u, v, zz, l, 24, 2.0, bool(linear)) for (u, v), zz, l in zip(uv, z, lights, strict=True)]
    )
    ok = np.abs(hard - want[:, 0]) <= VIS_TOL
    assert ok.mean() >= 0.99 and np.all(want[~ok, 2] < 1e-4 * f.scale)
    np.testing.assert_allclose(soft, want[:, 1], atol=VIS_TOL)
    assert 0.1 < hard.mean() < 0.9 and 0.1 < soft.mean() < 0.95  # both outcomes occur


@pytest.mark.parametrize("soft_width", [0.0, 0.1])
def test_horizon_visibility_matches_oracle(device, rng, soft_width):
    """Non-square texels (12 rows × 20 columns) so the texel-space azimuth matters."""
    hmap = f32(rng.uniform(0.0, 1.2, size=(12, 20, 8)))
    n = 500
    uv = f32(rng.uniform(-0.2, 1.2, size=(n, 2)))
    lights = -random_rays(rng, n, -5.0, 85.0)
    for wrap in (0, 1):
        got = run_horizon(hmap, uv, lights, wrap, soft_width, device)
        want = np.array(
            [o_horizon(hmap, u, v, l, wrap, soft_width) for (u, v), l in zip(uv, lights, strict=True)]
        )
        ok = np.abs(got - want[:, 0]) <= VIS_TOL
        assert ok.mean() >= 0.99 and np.all(want[~ok, 1] < 1e-5)


# --------------------------------------------------------------------------------------------
# Analytic checks
# --------------------------------------------------------------------------------------------


def ramp_field(device, size=64, scale=0.05, mid=0.5):
    """h rising along +u and +v: h(u, v) = ½(u·W − ½)/(W − 1) + ½(v·H − ½)/(H − 1), exactly linear
    (bilinear of linear data) between the outer texel centres; clamp border."""
    cols = np.arange(size) / (size - 1)
    h = 0.5 * cols[None, :] + 0.5 * cols[::-1, None]
    return Field(h, scale, mid, 0, device)


def ramp_truth(f, uv0, rays):
    """Analytic ray–plane intersection on `ramp_field`: (uv, z, t)."""
    gu = 0.5 * f.cols / (f.cols - 1)
    gv = 0.5 * f.rows / (f.rows - 1)
    h0 = gu * uv0[:, 0] - 0.25 / (f.cols - 1) + gv * uv0[:, 1] - 0.25 / (f.rows - 1)
    t = f.scale * (h0 - f.mid) / (rays[:, 2] - f.scale * (gu * rays[:, 0] + gv * rays[:, 1]))
    return uv0 + t[:, None] * rays[:, :2], t * rays[:, 2], t


def ramp_rays(rng, n=300):
    """Rays whose shell crossing stays inside the exactly linear part of `ramp_field`."""
    return f32(rng.uniform(0.3, 0.7, size=(n, 2))), random_rays(rng, n, 15.0, 80.0)


def texel_err(f, uv, uv_true):
    return (np.abs(uv - uv_true) * [f.cols, f.rows]).max()


def test_pom_exact_on_ramp(device, rng):
    f = ramp_field(device)
    uv0, rays = ramp_rays(rng)
    uv_true, z_true, _ = ramp_truth(f, uv0, rays)
    for n_min, n_max in [(8, 32), (2, 4)]:  # exact whatever the layer count
        got = run_search(f, uv0, rays, POM, n_min, n_max)
        assert got["found"].all()
        assert texel_err(f, got["uv"], uv_true) < 0.01
        np.testing.assert_allclose(got["z"], z_true, atol=1e-6)


def test_raycast_linear_exact_on_ramp(device, rng):
    f = ramp_field(device)
    uv0, rays = ramp_rays(rng)
    uv_true, z_true, _ = ramp_truth(f, uv0, rays)
    got = run_search(f, uv0, rays, RAYCAST, 1, 256)
    assert texel_err(f, got["uv"], uv_true) < 0.01
    np.testing.assert_allclose(got["z"], z_true, atol=1e-6)


@pytest.mark.parametrize("wrap", [0, 1])
def test_raycast_columns_matches_brute_force(device, rng, wrap):
    f = Field(rng.random((10, 14)), 0.15, 0.5, wrap, device)
    n = 300
    uv0 = f32(rng.uniform(0.2, 0.8, size=(n, 2)))
    rays = random_rays(rng, n, 8.0, 85.0)
    got = run_search(f, uv0, rays, RAYCAST, 0, 512)
    want = np.array([brute_columns(f, u, v, r) for (u, v), r in zip(uv0, rays, strict=True)])
    # Discrete: a float32 tie at a cell corner or column edge may pick the neighbour; see module doc.
    ok = (np.abs(got["uv"] - want[:, :2]).max(axis=1) < UV_TOL) & (np.abs(got["z"] - want[:, 2]) < 1e-5)
    assert got["found"].all() and ok.mean() >= 0.99
    walls = np.abs(got["z"] - f.scale * (np.array([o_nearest(f.h, *uv, wrap) for uv in got["uv"]]) - f.mid))
    assert (walls > 1e-4).mean() > 0.2  # many rays end on a column side wall, not only on tops


def sine_field(device, size=48, scale=0.05):
    """A gentle field whose slope (≤ 0.15 per UV unit) is below any ray's (≥ tan 15° = 0.27), so
    each ray crosses it exactly once."""
    x = (np.arange(size) + 0.5) / size
    h = 0.5 + 0.25 * np.sin(2 * np.pi * x)[None, :] * np.cos(2 * np.pi * x)[:, None]
    return Field(h, scale, 0.5, 1, device)


def sine_truth(f, uv0, rays):
    """The single crossing of the bilinear field, by float64 bisection on the shell: (uv, z)."""
    out_uv, out_z = [], []
    for (u0, v0), r in zip(uv0, rays, strict=True):
        lo, hi = f.z_top / r[2], f.z_bot / r[2]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if mid * r[2] - o_zs(f, u0 + mid * r[0], v0 + mid * r[1]) <= 0:
                hi = mid
            else:
                lo = mid
        out_uv.append([u0 + hi * r[0], v0 + hi * r[1]])
        out_z.append(hi * r[2])
    return np.array(out_uv), np.array(out_z)


@pytest.mark.parametrize("field", ["ramp", "sine"])
def test_steep_error_within_one_layer(device, rng, field):
    f = ramp_field(device) if field == "ramp" else sine_field(device)
    uv0, rays = ramp_rays(rng)
    uv_true, z_true = ramp_truth(f, uv0, rays)[:2] if field == "ramp" else sine_truth(f, uv0, rays)
    n_min, n_max = 8, 32
    got = run_search(f, uv0, rays, STEEP, n_min, n_max)
    layer = (f.z_top - f.z_bot) / np.array([o_layer_count(c, n_min, n_max)[0] for c in rays[:, 2]])
    dz = z_true - got["z"]  # the first sample at or below the surface is at or below the crossing
    assert dz.min() > -1e-6 and (dz - layer).max() < 1e-6
    duv = np.linalg.norm(got["uv"] - uv_true, axis=1)
    assert (duv - layer * np.linalg.norm(rays[:, :2], axis=1) / -rays[:, 2]).max() < 1e-5
    assert dz.mean() > 0.2 * layer.mean()  # and it really is quantised (not secretly interpolating)


@pytest.mark.parametrize("field", ["ramp", "sine"])
def test_relief_binary_search_halves_the_error(device, rng, field):
    f = ramp_field(device) if field == "ramp" else sine_field(device)
    uv0, rays = ramp_rays(rng)
    z_true = ramp_truth(f, uv0, rays)[1] if field == "ramp" else sine_truth(f, uv0, rays)[1]
    n_linear = 8
    layer = (f.z_top - f.z_bot) / n_linear
    means = []
    for k in range(11):
        got = run_search(f, uv0, rays, RELIEF, n_linear, k)
        dz = z_true - got["z"]  # the inside end of the bracket: 0 ≤ dz ≤ layer/2^k
        assert dz.min() > -1e-6 and dz.max() <= layer / 2**k + 1e-6
        means.append(dz.mean())
    ratios = np.array(means[:-1]) / np.array(means[1:])
    assert np.all((ratios > 1.6) & (ratios < 2.5)), ratios
    assert means[-1] < 2.0**-9 * means[0]  # ~2^-10 after ten bisections


def test_kaneko_and_welsh_on_constant_field(device, rng):
    n = 200
    h0 = 0.8
    f = Field(np.full((8, 8), h0), 0.1, 0.5, 1, device)
    uv0 = f32(rng.random((n, 2)))
    view = -random_rays(rng, 1, 5.0, 85.0).repeat(n, axis=0)  # one view, many points
    ka, we = wp.zeros(n, dtype=wp.vec2, device=device), wp.zeros(n, dtype=wp.vec2, device=device)
    wp.launch(
        k_parallax,
        dim=n,
        inputs=[f.hf, wp_vec(uv0, wp.vec2, device), wp_vec(view, wp.vec3, device)],
        outputs=[ka, we],
        device=device,
    )
    off_k, off_w = ka.numpy() - uv0, we.numpy() - uv0
    z = f.scale * (h0 - f.mid)
    np.testing.assert_allclose(off_k, np.broadcast_to(z * view[0, :2] / view[0, 2], off_k.shape), atol=1e-6)
    np.testing.assert_allclose(off_w, np.broadcast_to(z * view[0, :2], off_w.shape), atol=1e-6)
    assert np.all(np.linalg.norm(off_w, axis=1) <= np.linalg.norm(off_k, axis=1) + 1e-9)
    # mid_level = h: the base surface is the relief, no offset at all.
    f0 = Field(np.full((8, 8), h0), 0.1, h0, 1, device)
    wp.launch(
        k_parallax,
        dim=n,
        inputs=[f0.hf, wp_vec(uv0, wp.vec2, device), wp_vec(view, wp.vec3, device)],
        outputs=[ka, we],
        device=device,
    )
    np.testing.assert_allclose(ka.numpy(), uv0, atol=1e-6)
    np.testing.assert_allclose(we.numpy(), uv0, atol=1e-6)


@pytest.mark.parametrize("linear", [0, 1])
def test_flat_field_is_lit(device, rng, linear):
    f = Field(np.full((16, 16), 0.3), 0.1, 0.6, 1, device)
    n = 300
    uv = f32(rng.random((n, 2)))
    z = np.full(n, f.scale * (0.3 - f.mid))
    lights = -random_rays(rng, n, 0.5, 90.0)
    hard, soft = run_shadow(f, uv, z, lights, 32, 4.0, linear)
    assert np.all(hard == 1.0)
    assert soft.min() > 1 - 1e-5


def wall_field(device, wall_height, linear_col=20):
    h = np.zeros((32, 32))
    h[:, linear_col] = wall_height
    return Field(h, 0.1, 0.0, 1, device)


def test_wall_casts_shadows(device):
    """A one-texel wall (h = 1 at column 20, raised: mid_level 0, scale 0.1, texel 1/32) with the
    light coming from +u at 30°: points 1 and 3 texels in front of it (columns 19 and 17) are in
    its shadow, points behind the light's side of it (column 23) are lit."""
    f = wall_field(device, 1.0)
    light = np.array([np.cos(np.radians(30)), 0.0, np.sin(np.radians(30))])
    cols = np.array([17, 19, 23, 26])
    uv = np.stack([(cols + 0.5) / 32, np.full(len(cols), 0.5 + 0.5 / 32)], 1)
    for linear in (0, 1):
        z = np.array([o_zs(f, u, v, bool(linear)) for u, v in uv])
        hard, soft = run_shadow(f, uv, z, np.tile(light, (len(cols), 1)), 32, 4.0, linear)
        np.testing.assert_array_equal(hard, [0.0, 0.0, 1.0, 1.0])
        assert soft[1] == 0.0 and soft[0] < 1.0 and np.all(soft[2:] == 1.0)


@pytest.mark.parametrize("linear", [0, 1])
def test_soft_shadow_grows_with_occluder_height(device, linear):
    light = np.array([[np.cos(np.radians(30)), 0.0, np.sin(np.radians(30))]])
    uv = np.array([[17.5 / 32, 0.5 + 0.5 / 32]])
    vis = []
    for wh in np.linspace(0.0, 1.0, 11):
        f = wall_field(device, wh)
        vis.append(run_shadow(f, uv, np.zeros(1), light, 32, 1.0, linear)[1][0])
    vis = np.array(vis)
    assert vis[0] == 1.0 and vis[-1] < 0.9
    assert np.all(np.diff(vis) <= 1e-7)  # never lighter under a taller wall
    assert np.all(np.diff(vis[vis < 1.0]) < 0)  # strictly darker once the wall reaches the light ray


def test_horizon_map_agrees_with_hard_shadows(device, rng):
    """Horizon map (16 azimuths) of a smooth tiling field vs marched hard shadows on random points
    and lights (5° to 45° elevation): world texel 1/32 (Pu = Pv = unit), horizon_map(scale·h, 1/32).
    Measured on this seed: about half the points are shadowed and 95 % agree (8 azimuths: 91 %)."""
    size, scale = 32, 0.3
    x = (np.arange(size) + 0.5) / size
    X, Y = np.meshgrid(x, x)
    h = 0.5 + 0.2 * np.sin(2 * np.pi * (X + 2 * Y)) + 0.2 * np.cos(2 * np.pi * (2 * X - Y) + 1.0)
    h = (h - h.min()) / (h.max() - h.min())
    f = Field(h, scale, 0.5, 1, device)
    hmap = horizon_map(
        scale * h.astype(np.float32), 1.0 / size, directions=16, max_distance=32, border="wrap", device=device
    )
    n = 1000
    uv = f32(rng.random((n, 2)))
    z = f32([o_zs(f, u, v) for u, v in uv])
    lights = -random_rays(rng, n, 5.0, 45.0)
    hard, _ = run_shadow(f, uv, z, lights, 96, 1.0, 1)
    hv = run_horizon(hmap, uv, lights, 1, 0.0, device)
    agree = (hv == hard).mean()
    assert 0.25 < hard.mean() < 0.75  # a meaningful mix of lit and shadowed
    assert agree >= 0.90, agree
