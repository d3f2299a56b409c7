"""The maximum mip-map (warpbump.shading.textures.build_max_mip) and the ray cast and shadows that skip
empty space with it (kernels.heightmodes: `_linear_march_max`, `_shadow_march_max`).

The max mip only decides which samples of a march are left out, so the accelerated searches must
give the hits and visibilities of the plain ones: bit for bit on the CPU (the same float32
operations on the same samples), and on any device to the near-tie rule of test_heightmodes (a
disagreeing ray must be a genuine float32 near-tie of the float64 oracle). Fields are analytic:
smooth waves plus a mesa with near-vertical walls and a one-texel spike, at sizes that are not
powers of two (partial cells at the coarse levels), read with wrap and clamp addressing from
points outside [0, 1]² (other tiling periods, clamped borders); rays from grazing (1°) to steep.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from oracles import heightmodes as th

from warpbump.baking.height_normals import demo_height_field
from warpbump.config import Camera, Light, ShadeConfig
from warpbump.geometry import procedural
from warpbump.kernels.uvz import HeightField
from warpbump.shading.renderer import Renderer, SurfaceMaps
from warpbump.shading.textures import build_max_mip, max_mip_sizes
from warpbump.types import InputError

RAYCAST = th.RAYCAST


# --------------------------------------------------------------------------------------------
# Float64 oracle of the structure
# --------------------------------------------------------------------------------------------


def o_max_mip(h: np.ndarray, wrap: bool) -> list[np.ndarray]:
    """Every level in float64: level 0 = the max of each bilinear patch's four corner texels
    (neighbours wrapped or clamped), then the max of the (up to) 2×2 children, ceil-halving to 1×1."""
    h = np.asarray(h, np.float64)
    rows, cols = h.shape
    c1 = (np.arange(cols) + 1) % cols if wrap else np.minimum(np.arange(cols) + 1, cols - 1)
    r1 = (np.arange(rows) + 1) % rows if wrap else np.minimum(np.arange(rows) + 1, rows - 1)
    levels = [np.maximum.reduce([h, h[:, c1], h[r1, :], h[r1][:, c1]])]
    while levels[-1].shape != (1, 1):
        a = levels[-1]
        hh, ww = a.shape
        nh, nw = (hh + 1) // 2, (ww + 1) // 2
        pad = np.full((2 * nh, 2 * nw), -np.inf)
        pad[:hh, :ww] = a
        levels.append(pad.reshape(nh, 2, nw, 2).max(axis=(1, 3)))
    return levels


def o_cell_value(levels: list[np.ndarray], level: int, px: float, py: float, wrap: bool) -> float:
    """The documented lookup: level-0 cell (wrap_or_clamp(floor x), wrap_or_clamp(floor y)), its
    ancestor (≫ level) at `level`."""
    rows, cols = levels[0].shape
    cx, cy = math.floor(px), math.floor(py)
    cx = cx % cols if wrap else min(max(cx, 0), cols - 1)
    cy = cy % rows if wrap else min(max(cy, 0), rows - 1)
    return float(levels[level][cy >> level, cx >> level])


# --------------------------------------------------------------------------------------------
# Fields
# --------------------------------------------------------------------------------------------


def analytic_height(rows: int, cols: int) -> np.ndarray:
    """Smooth waves, a mesa (h ≈ 0.9 with walls one texel wide) and a one-texel spike (h = 1) on a
    low plain, sampled at the texel centres; tiles seamlessly (integer frequencies)."""
    y, x = np.meshgrid((np.arange(rows) + 0.5) / rows, (np.arange(cols) + 0.5) / cols, indexing="ij")
    h = 0.25 + 0.1 * np.sin(2 * np.pi * (2 * x + y)) * np.cos(2 * np.pi * (x - 3 * y))
    mesa = (np.abs(x - 0.3) < 0.12) & (np.abs(y - 0.6) < 0.18)
    h = np.where(mesa, 0.9 + 0.05 * np.sin(6 * np.pi * x), h)
    h[rows // 4, (3 * cols) // 4] = 1.0
    return h


def with_max_mip(f: th.Field) -> HeightField:
    """A second HeightField on the same height array, with its maximum mip-map attached (kept
    alive on `f`)."""
    f.max_mip = build_max_mip(f.array, wrap=bool(f.wrap), device=f.device)
    hf = HeightField()
    hf.height = f.array
    hf.scale = f.scale
    hf.mid_level = f.mid
    hf.wrap = f.wrap
    return f.max_mip.attach(hf)


def run_search_hf(f: th.Field, hf: HeightField, uv0, rays, max_steps: int) -> dict:
    """`test_heightmodes.run_search` (bilinear ray cast) with another HeightField struct."""
    plain = f.hf
    f.hf = hf
    try:
        return th.run_search(f, uv0, rays, RAYCAST, 1, max_steps)
    finally:
        f.hf = plain


def run_shadow_hf(f: th.Field, hf: HeightField, uv, z, lights, steps, softness, linear):
    plain = f.hf
    f.hf = hf
    try:
        return th.run_shadow(f, uv, z, lights, steps, softness, linear)
    finally:
        f.hf = plain


def mixed_rays(rng, n: int) -> np.ndarray:
    """Half grazing (1°–10° elevation), half anywhere from 10° to 89°."""
    return np.concatenate(
        [th.random_rays(rng, n // 2, 1.0, 10.0), th.random_rays(rng, n - n // 2, 10.0, 89.0)]
    )


# --------------------------------------------------------------------------------------------
# The structure
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(1, 5), (7, 1), (23, 37), (64, 64), (48, 80)])
@pytest.mark.parametrize("wrap", [True, False])
def test_max_mip_matches_float64_oracle(device, rng, shape, wrap):
    h = rng.random(shape).astype(np.float32)
    mm = build_max_mip(h, wrap=wrap, device=device)
    want = o_max_mip(h, wrap)
    assert mm.sizes == max_mip_sizes(shape[1], shape[0]) == [(a.shape[1], a.shape[0]) for a in want]
    assert mm.levels == len(want) and mm.level(mm.levels - 1).shape == (1, 1)
    for i, w in enumerate(want):
        np.testing.assert_array_equal(mm.level(i), w.astype(np.float32))  # a max is exact
    assert float(mm.level(mm.levels - 1)[0, 0]) == h.max()


def test_max_mip_from_device_array_and_errors(device, rng):
    h = rng.random((12, 20)).astype(np.float32)
    arr = wp.array(h, dtype=float, device=device)
    a, b = build_max_mip(arr, wrap="clamp"), build_max_mip(h, wrap=False, device=device)
    for i in range(a.levels):
        np.testing.assert_array_equal(a.level(i), b.level(i))
    hf = HeightField()
    hf.height = arr
    hf.wrap = 1
    with pytest.raises(InputError):
        a.attach(hf)  # built for clamp addressing
    with pytest.raises(InputError):
        build_max_mip(np.zeros((3, 4, 2)), device=device)
    with pytest.raises(InputError):
        build_max_mip(np.array([[0.0, np.nan]]), device=device)
    with pytest.raises(InputError):
        a.level(a.levels)


@pytest.mark.parametrize("wrap", [True, False])
def test_max_mip_bounds_the_reconstructions(device, rng, wrap):
    """At any point (inside [0, 1]², in other periods, beyond clamped borders) the cell of the
    documented lookup, at every level, is ≥ the bilinear and the nearest-texel height there."""
    h = rng.random((23, 37))
    mm = build_max_mip(h, wrap=wrap, device=device)
    levels = [mm.level(i).astype(np.float64) for i in range(mm.levels)]
    f = th.Field(h, 1.0, 0.0, int(wrap), device)
    for u, v in rng.uniform(-1.5, 2.5, size=(400, 2)):
        px, py = u * f.cols - 0.5, (1.0 - v) * f.rows - 0.5
        bil, near = th.o_bilinear(f.h, u, v, wrap), th.o_nearest(f.h, u, v, wrap)
        for lv in range(mm.levels):
            cell = o_cell_value(levels, lv, px, py, wrap)
            assert cell >= bil - 1e-12 and cell >= near, (u, v, lv)
        # and level 0 is tight: it is the largest of the patch's corners, one of which is read
        assert o_cell_value(levels, 0, px, py, wrap) <= f.h.max()


def test_renderer_attaches_max_mip():
    maps = SurfaceMaps.from_height(demo_height_field(32), 0.05, 2.0 / 32, mid_level=1.0, device="cpu")
    r = Renderer(procedural.plane(2.0, 1), maps, device="cpu")
    assert r._hf.max_levels == len(max_mip_sizes(32, 32)) == 6
    np.testing.assert_array_equal(
        r._hf_arrays[1].level(0), o_max_mip(maps.height, True)[0].astype(np.float32)
    )


# --------------------------------------------------------------------------------------------
# The accelerated searches against the plain ones and the oracle
# --------------------------------------------------------------------------------------------


FIELDS = [  # (rows, cols, wrap, scale, mid_level)
    (23, 37, 1, 0.1, 0.5),
    (48, 80, 0, 0.05, 1.0),
    (40, 24, 1, 0.2, 0.0),
]


@pytest.mark.parametrize(("rows", "cols", "wrap", "scale", "mid"), FIELDS)
@pytest.mark.parametrize("max_steps", [512, 40])
def test_raycast_max_mip_finds_the_fine_march_hits(device, rng, rows, cols, wrap, scale, mid, max_steps):
    """The same hits as the plain march (max_levels = 0) and as the float64 fine-march oracle,
    for grazing and steep rays from inside and outside [0, 1]²; a step cap of 40 makes the samples
    sparser than two per texel."""
    f = th.Field(analytic_height(rows, cols), scale, mid, wrap, device)
    hf = with_max_mip(f)
    n = 600
    uv0 = th.f32(rng.uniform(-0.3, 1.3, size=(n, 2)))
    rays = mixed_rays(rng, n)
    fast = run_search_hf(f, hf, uv0, rays, max_steps)
    plain = th.run_search(f, uv0, rays, RAYCAST, 1, max_steps)
    want = np.array([th.o_raycast_linear(f, u, v, r, max_steps) for (u, v), r in zip(uv0, rays, strict=True)])
    same = (
        (fast["found"] == plain["found"])
        & (np.abs(fast["uv"] - plain["uv"]).max(axis=1) <= 1e-6)
        & (np.abs(fast["z"] - plain["z"]) <= 1e-6 * scale)
    )
    if device == "cpu":  # the same float32 operations on the same samples
        for key in ("found", "uv", "z", "t"):
            np.testing.assert_array_equal(fast[key], plain[key])
    assert same.mean() >= 0.99 and np.all(want[~same, 6] < 1e-4 * scale)
    # against the oracle as test_heightmodes does, except `steps` (which now counts cells too)
    ok = (
        (fast["found"] == want[:, 0])
        & (np.abs(fast["uv"] - want[:, 1:3]).max(axis=1) <= th.UV_TOL)
        & (np.abs(fast["z"] - want[:, 3]) <= 1e-5)
    )
    assert ok.mean() >= 0.99 and np.all(want[~ok, 6] < 1e-4 * scale)
    assert fast["found"].all()


def test_raycast_max_mip_skips_empty_space(device, rng):
    """Grazing rays over a low plain with one tall spike: the plain march reads every sample down
    to the plain, the accelerated one far fewer (steps = samples read + cells visited)."""
    h = np.full((128, 128), 0.1)
    h[40, 90] = 1.0
    f = th.Field(h, 0.2, 0.0, 1, device)
    hf = with_max_mip(f)
    n = 200
    uv0 = th.f32(rng.random((n, 2)))
    rays = th.random_rays(rng, n, 2.0, 6.0)
    fast = run_search_hf(f, hf, uv0, rays, 4096)
    plain = th.run_search(f, uv0, rays, RAYCAST, 1, 4096)
    np.testing.assert_allclose(fast["z"], plain["z"], atol=1e-6)
    assert fast["steps"].mean() < 0.15 * plain["steps"].mean(), (fast["steps"].mean(), plain["steps"].mean())


@pytest.mark.parametrize(("rows", "cols", "wrap", "scale", "mid"), FIELDS)
@pytest.mark.parametrize("linear", [0, 1])
def test_shadows_max_mip_match_plain_marches(device, rng, rows, cols, wrap, scale, mid, linear):
    """Hard and soft shadows from points on the surface (and a few above and below it), lights
    from below the horizon through grazing to overhead: the visibilities of the plain marches,
    and of the float64 oracle."""
    f = th.Field(analytic_height(rows, cols), scale, mid, wrap, device)
    hf = with_max_mip(f)
    n = 600
    uv = th.f32(rng.uniform(-0.3, 1.3, size=(n, 2)))
    z = np.array([th.o_zs(f, u, v, bool(linear)) for u, v in uv])
    z[:40] += rng.uniform(-0.3, 0.3, 40) * scale  # off the surface: inside a wall, in the air
    z = th.f32(z)
    lights = -np.concatenate(
        [th.random_rays(rng, n // 2, -3.0, 12.0), th.random_rays(rng, n - n // 2, 12.0, 89.0)]
    )
    for steps, softness in [(32, 4.0), (100, 0.5)]:
        hard_fast, soft_fast = run_shadow_hf(f, hf, uv, z, lights, steps, softness, linear)
        hard, soft = th.run_shadow(f, uv, z, lights, steps, softness, linear)
        want = np.array(
            [
                th.o_shadow(f, u, v, zz, lt, steps, softness, bool(linear))
                for (u, v), zz, lt in zip(uv, z, lights, strict=True)
            ]
        )
        if device == "cpu":
            np.testing.assert_array_equal(hard_fast, hard)
            np.testing.assert_array_equal(soft_fast, soft)
        ok = np.abs(hard_fast - hard) <= th.VIS_TOL
        assert ok.mean() >= 0.99 and np.all(want[~ok, 2] < 1e-4 * f.scale)
        np.testing.assert_allclose(soft_fast, soft, atol=th.VIS_TOL)
        ok = np.abs(hard_fast - want[:, 0]) <= th.VIS_TOL
        assert ok.mean() >= 0.99 and np.all(want[~ok, 2] < 1e-4 * f.scale)
        np.testing.assert_allclose(soft_fast, want[:, 1], atol=th.VIS_TOL)
        assert 0.05 < hard.mean() < 0.95  # lit and shadowed points both occur


@pytest.mark.parametrize("elevation", [8.0, 35.0])
def test_render_with_and_without_max_mip_is_identical(elevation):
    """Whole renders of displacement_raycast (hard, soft, piecewise-constant) with the renderer's
    max mip and with it detached (max_levels = 0): the same bytes on the CPU."""
    maps = SurfaceMaps.from_height(demo_height_field(64), 0.08, 2.0 / 64, mid_level=0.5, device="cpu")
    r = Renderer(procedural.plane(2.0, 1), maps, device="cpu")
    e = math.radians(elevation)
    cam = Camera(position=(0.3, -2.4 * math.cos(e), 2.4 * math.sin(e)), width=96, height=64, fov=45)
    lights = [Light(direction=(0.6, -0.5, 0.35)), Light(position=(-1.0, 0.5, 0.6))]
    configs = [
        ShadeConfig(mode="displacement_raycast"),
        ShadeConfig(mode="displacement_raycast", shadows="soft", softness=2.0),
        ShadeConfig(mode="displacement_raycast", interpolation="constant", shadows="soft"),
        ShadeConfig(mode="pom", shadows="hard"),
    ]
    levels = r._hf.max_levels
    for cfg in configs:
        fast = r.render(cam, lights, cfg)
        r._hf.max_levels = 0
        try:
            plain = r.render(cam, lights, cfg)
        finally:
            r._hf.max_levels = levels
        for name in ("color", "depth", "normal", "uv", "shadow"):
            np.testing.assert_array_equal(getattr(fast, name), getattr(plain, name), err_msg=f"{cfg} {name}")
        assert 0.0 < fast.shadow[fast.hit].mean() < 1.0
