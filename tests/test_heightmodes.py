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

import numpy as np
import pytest
import warp as wp
from oracles.heightmodes import (
    POM,
    RAYCAST,
    RELIEF,
    STEEP,
    UV_TOL,
    VIS_TOL,
    Field,
    brute_columns,
    compare_hits,
    f32,
    k_parallax,
    k_surface_z,
    k_world_to_uvz,
    o_horizon,
    o_layer_count,
    o_nearest,
    o_pom,
    o_raycast_columns,
    o_raycast_linear,
    o_relief,
    o_shadow,
    o_steep,
    o_zs,
    random_rays,
    run_horizon,
    run_search,
    run_shadow,
    wp_vec,
)

from warpbump.baking.horizon import horizon_map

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
@pytest.mark.parametrize("signed", [False, True])
def test_horizon_visibility_matches_oracle(device, rng, soft_width, signed):
    """Non-square texels (12 rows × 20 columns) so the texel-space azimuth matters; signed maps
    (the mesh's horizons, some below the tangent plane) with lights down to 30° below it."""
    lo, hi = (-0.9, 0.9) if signed else (0.0, 1.2)
    hmap = f32(rng.uniform(lo, hi, size=(12, 20, 8)))
    n = 500
    uv = f32(rng.uniform(-0.2, 1.2, size=(n, 2)))
    lights = -random_rays(rng, n, -30.0 if signed else -5.0, 85.0)
    for wrap in (0, 1):
        got = run_horizon(hmap, uv, lights, wrap, soft_width, device, signed_map=int(signed))
        want = np.array(
            [o_horizon(hmap, u, v, l, wrap, soft_width, signed) for (u, v), l in zip(uv, lights, strict=True)]
        )
        ok = np.abs(got - want[:, 0]) <= VIS_TOL
        assert ok.mean() >= 0.99 and np.all(want[~ok, 1] < 1e-5)
        if signed:  # lights below the tangent plane do get through a negative horizon
            below = lights[:, 2] < 0
            assert (got[below] > 0.5).mean() > 0.2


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
