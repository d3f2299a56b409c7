"""Texture sampling (`warpbump.kernels.sampling`) and mip chains (`warpbump.shading.textures`) against
NumPy float64 oracles, on every Warp device.

Conventions under test: row 0 is the top of an image, v points up, texel (col, row) of a W×H
image has its centre at uv = ((col + 0.5)/W, 1 − (row + 0.5)/H), so continuous texel
coordinates are x = u·W − 0.5, y = (1 − v)·H − 0.5. Mip level i + 1 is floor(w/2) × floor(h/2)
(at least 1) and holds the exact area average of level i.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpbump.kernels.sampling import (
    MipTexture,
    lod_from_footprint,
    sample_bilinear,
    sample_bilinear_vec3,
    sample_grad,
    sample_level,
    sample_nearest,
    sample_trilinear,
    texel_fetch,
    toksvig_exponent,
    vmf_roughness,
)
from warpbump.shading.textures import build_mip_texture, mip_sizes
from warpbump.types import InputError

TOL = 1e-5

# ---------------------------------------------------------------------------------------------
# test kernels (module scope: one compile per device)


@wp.kernel
def scalar_sample_kernel(
    image: wp.array2d(dtype=float),
    uvs: wp.array(dtype=wp.vec2),
    wrap: int,
    nearest: int,
    out: wp.array(dtype=float),
):
    i = wp.tid()
    if nearest != 0:
        out[i] = sample_nearest(image, uvs[i], wrap)
    else:
        out[i] = sample_bilinear(image, uvs[i], wrap)


@wp.kernel
def vec3_sample_kernel(
    image: wp.array2d(dtype=wp.vec3), uvs: wp.array(dtype=wp.vec2), wrap: int, out: wp.array(dtype=wp.vec3)
):
    i = wp.tid()
    out[i] = sample_bilinear_vec3(image, uvs[i], wrap)


@wp.kernel
def fetch_kernel(
    tex: MipTexture,
    levels: wp.array(dtype=int),
    cols: wp.array(dtype=int),
    rows: wp.array(dtype=int),
    out: wp.array(dtype=wp.vec4),
):
    i = wp.tid()
    out[i] = texel_fetch(tex, levels[i], cols[i], rows[i])


@wp.kernel
def level_kernel(
    tex: MipTexture, uvs: wp.array(dtype=wp.vec2), levels: wp.array(dtype=int), out: wp.array(dtype=wp.vec4)
):
    i = wp.tid()
    out[i] = sample_level(tex, uvs[i], levels[i])


@wp.kernel
def trilinear_kernel(
    tex: MipTexture, uvs: wp.array(dtype=wp.vec2), lods: wp.array(dtype=float), out: wp.array(dtype=wp.vec4)
):
    i = wp.tid()
    out[i] = sample_trilinear(tex, uvs[i], lods[i])


@wp.kernel
def grad_kernel(
    tex: MipTexture,
    uvs: wp.array(dtype=wp.vec2),
    dx: wp.array(dtype=wp.vec2),
    dy: wp.array(dtype=wp.vec2),
    out: wp.array(dtype=wp.vec4),
):
    i = wp.tid()
    out[i] = sample_grad(tex, uvs[i], dx[i], dy[i])


@wp.kernel
def lod_kernel(
    dx: wp.array(dtype=wp.vec2),
    dy: wp.array(dtype=wp.vec2),
    width: int,
    height: int,
    out: wp.array(dtype=float),
):
    i = wp.tid()
    out[i] = lod_from_footprint(dx[i], dy[i], width, height)


@wp.kernel
def variance_kernel(
    normals: wp.array(dtype=wp.vec3),
    params: wp.array(dtype=float),
    toksvig: wp.array(dtype=float),
    vmf: wp.array(dtype=float),
):
    i = wp.tid()
    toksvig[i] = toksvig_exponent(normals[i], params[i])
    vmf[i] = vmf_roughness(normals[i], params[i])


# ---------------------------------------------------------------------------------------------
# NumPy float64 oracles


def address(i: np.ndarray, n: int, wrap: bool) -> np.ndarray:
    return np.mod(i, n) if wrap else np.clip(i, 0, n - 1)


def oracle_bilinear(img: np.ndarray, uv: np.ndarray, wrap: bool) -> np.ndarray:
    """img (H, W) or (H, W, C); uv (N, 2) → (N,) or (N, C)."""
    img = np.asarray(img, dtype=np.float64)
    h, w = img.shape[:2]
    uv = uv.astype(np.float64)
    x = uv[:, 0] * w - 0.5
    y = (1.0 - uv[:, 1]) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    tx, ty = x - x0, y - y0
    if img.ndim == 3:
        tx, ty = tx[:, None], ty[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    c0, c1 = address(x0, w, wrap), address(x0 + 1, w, wrap)
    r0, r1 = address(y0, h, wrap), address(y0 + 1, h, wrap)
    top = img[r0, c0] * (1 - tx) + img[r0, c1] * tx
    bottom = img[r1, c0] * (1 - tx) + img[r1, c1] * tx
    return top * (1 - ty) + bottom * ty


def oracle_nearest(img: np.ndarray, uv: np.ndarray, wrap: bool) -> np.ndarray:
    h, w = img.shape[:2]
    uv = uv.astype(np.float64)
    col = address(np.floor(uv[:, 0] * w).astype(np.int64), w, wrap)
    row = address(np.floor((1.0 - uv[:, 1]) * h).astype(np.int64), h, wrap)
    return np.asarray(img, dtype=np.float64)[row, col]


def box_matrix(n_src: int) -> np.ndarray:
    """(n_dst, n_src) area-overlap weights: destination texel i covers source [i·s, (i + 1)·s),
    s = n_src/n_dst, and averages the source over it."""
    n_dst = max(1, n_src // 2)
    s = n_src / n_dst
    a = np.zeros((n_dst, n_src))
    for i in range(n_dst):
        lo, hi = i * s, (i + 1) * s
        for j in range(n_src):
            a[i, j] = max(0.0, min(hi, j + 1) - max(lo, j)) / s
    return a


def oracle_mips(img: np.ndarray) -> list[np.ndarray]:
    """Float64 mip chain of an (H, W, C) image."""
    levels = [np.asarray(img, dtype=np.float64)]
    while levels[-1].shape[:2] != (1, 1):
        cur = levels[-1]
        ay, ax = box_matrix(cur.shape[0]), box_matrix(cur.shape[1])
        levels.append(np.einsum("ij,jkc,lk->ilc", ay, cur, ax))
    return levels


def pad4(a: np.ndarray) -> np.ndarray:
    """(..., C) → (..., 4) with zeros in the unused channels."""
    out = np.zeros((*a.shape[:-1], 4))
    out[..., : a.shape[-1]] = a
    return out


def oracle_trilinear(levels: list[np.ndarray], uv: np.ndarray, lod: np.ndarray, wrap: bool) -> np.ndarray:
    n = len(levels)
    lod = np.clip(np.nan_to_num(lod.astype(np.float64), nan=0.0), 0.0, n - 1)
    l0 = np.floor(lod).astype(np.int64)
    l1 = np.minimum(l0 + 1, n - 1)
    t = (lod - l0)[:, None]
    per_level = np.stack([pad4(oracle_bilinear(lv, uv, wrap)) for lv in levels])  # (L, N, 4)
    idx = np.arange(len(uv))
    return per_level[l0, idx] * (1 - t) + per_level[l1, idx] * t


def oracle_lod(dx: np.ndarray, dy: np.ndarray, w: int, h: int) -> np.ndarray:
    s = np.array([w, h], dtype=np.float64)
    ax, ay = dx.astype(np.float64) * s, dy.astype(np.float64) * s
    return 0.5 * np.log2(np.maximum(np.sum(ax * ax, axis=1), np.sum(ay * ay, axis=1)))


def oracle_toksvig(n: np.ndarray, s: np.ndarray) -> np.ndarray:
    a = np.minimum(np.linalg.norm(n.astype(np.float64), axis=1), 1.0)
    return a / (a + s * (1 - a)) * s


def oracle_vmf(n: np.ndarray, rough: np.ndarray) -> np.ndarray:
    r = np.minimum(np.linalg.norm(n.astype(np.float64), axis=1), 1.0)
    out = rough.astype(np.float64).copy()
    m = r < 1
    kappa = (3 * r[m] - r[m] ** 3) / (1 - r[m] ** 2)
    out[m] = np.minimum(np.sqrt(rough[m] ** 2 + 1 / kappa), np.maximum(1.0, rough[m]))
    return out


# ---------------------------------------------------------------------------------------------
# helpers


def run(kernel, n: int, inputs: list, out_dtype, device: str) -> np.ndarray:
    out = wp.zeros(n, dtype=out_dtype, device=device)
    wp.launch(kernel, dim=n, inputs=inputs, outputs=[out], device=device)
    return out.numpy()


def v2(a: np.ndarray, device: str) -> wp.array:
    return wp.array(np.asarray(a, dtype=np.float32), dtype=wp.vec2, device=device)


def random_uvs(rng, n: int, lo: float = -1.25, hi: float = 2.25) -> np.ndarray:
    return rng.uniform(lo, hi, size=(n, 2)).astype(np.float32)


def centre_uvs(w: int, h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = np.mgrid[0:h, 0:w]
    uv = np.stack([(cols + 0.5) / w, 1.0 - (rows + 0.5) / h], axis=-1).reshape(-1, 2)
    return uv.astype(np.float32), rows.ravel(), cols.ravel()


def sample_tex(tex, kernel, uvs: np.ndarray, extra: wp.array, device: str) -> np.ndarray:
    return run(kernel, len(uvs), [tex.struct, v2(uvs, device), extra], wp.vec4, device)


# ---------------------------------------------------------------------------------------------
# existing single-level samplers


@pytest.mark.parametrize("wrap", [True, False])
@pytest.mark.parametrize(("h", "w"), [(5, 7), (8, 8), (1, 6), (3, 1)])
def test_sample_bilinear_matches_oracle(device, rng, wrap, h, w):
    img = rng.random((h, w)).astype(np.float32)
    uvs = random_uvs(rng, 4000)
    got = run(
        scalar_sample_kernel,
        len(uvs),
        [wp.array(img, device=device), v2(uvs, device), int(wrap), 0],
        float,
        device,
    )
    np.testing.assert_allclose(got, oracle_bilinear(img, uvs, wrap), rtol=0, atol=TOL)


@pytest.mark.parametrize("wrap", [True, False])
def test_sample_nearest_matches_oracle(device, rng, wrap):
    h, w = 6, 9
    img = rng.random((h, w)).astype(np.float32)
    uvs = random_uvs(rng, 4000).astype(np.float64)
    # keep away from the texel edges, where a float32 rounding may pick the neighbour
    frac_x, frac_y = np.mod(uvs[:, 0] * w, 1.0), np.mod((1 - uvs[:, 1]) * h, 1.0)
    keep = (np.abs(frac_x - 0.5) < 0.49) & (np.abs(frac_y - 0.5) < 0.49) & (frac_x > 1e-3) & (frac_y > 1e-3)
    uvs = uvs[keep].astype(np.float32)
    got = run(
        scalar_sample_kernel,
        len(uvs),
        [wp.array(img, device=device), v2(uvs, device), int(wrap), 1],
        float,
        device,
    )
    np.testing.assert_allclose(got, oracle_nearest(img, uvs, wrap), rtol=0, atol=TOL)


@pytest.mark.parametrize("wrap", [True, False])
def test_sample_bilinear_vec3_matches_oracle(device, rng, wrap):
    img = rng.uniform(-1, 1, (7, 4, 3)).astype(np.float32)
    uvs = random_uvs(rng, 3000)
    got = run(
        vec3_sample_kernel,
        len(uvs),
        [wp.array(img, dtype=wp.vec3, device=device), v2(uvs, device), int(wrap)],
        wp.vec3,
        device,
    )
    np.testing.assert_allclose(got, oracle_bilinear(img, uvs, wrap), rtol=0, atol=TOL)


@pytest.mark.parametrize("wrap", [True, False])
def test_texel_centres_and_orientation(device, wrap):
    h, w = 4, 6
    img = (np.arange(h * w, dtype=np.float32) + 1.0).reshape(h, w)  # distinct, row 0 = 1..6
    uvs, rows, cols = centre_uvs(w, h)
    arr = wp.array(img, device=device)
    for nearest in (0, 1):
        got = run(scalar_sample_kernel, len(uvs), [arr, v2(uvs, device), int(wrap), nearest], float, device)
        np.testing.assert_allclose(got, img[rows, cols], rtol=0, atol=1e-5)
    # uv (0.5/W, 1 − 0.5/H) is row 0, col 0 (the top-left texel); v up means row H−1 is at v ≈ 0
    probe = np.array([[0.5 / w, 1 - 0.5 / h], [0.5 / w, 0.5 / h], [1 - 0.5 / w, 1 - 0.5 / h]], np.float32)
    got = run(scalar_sample_kernel, 3, [arr, v2(probe, device), int(wrap), 0], float, device)
    np.testing.assert_allclose(got, [img[0, 0], img[h - 1, 0], img[0, w - 1]], rtol=0, atol=1e-5)
    vimg = np.stack([img, -img, 2 * img], axis=-1)
    got = run(
        vec3_sample_kernel,
        len(uvs),
        [wp.array(vimg, dtype=wp.vec3, device=device), v2(uvs, device), int(wrap)],
        wp.vec3,
        device,
    )
    np.testing.assert_allclose(got, vimg[rows, cols], rtol=0, atol=1e-5)


def test_wrap_repeats_and_clamp_holds_the_edge(device, rng):
    h, w = 5, 7
    img = rng.random((h, w)).astype(np.float32)
    arr = wp.array(img, device=device)
    uvs = rng.uniform(0, 1, (500, 2)).astype(np.float32)
    shifted = (uvs + np.array([2.0, -1.0], np.float32)).astype(np.float32)
    a = run(scalar_sample_kernel, 500, [arr, v2(uvs, device), 1, 0], float, device)
    b = run(scalar_sample_kernel, 500, [arr, v2(shifted, device), 1, 0], float, device)
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
    # clamp: far outside the square, the nearest corner/edge texel
    far = np.array([[-5.0, 7.0], [9.0, -3.0], [-2.0, 0.5 - 0.5 / h + 0.5]], np.float32)
    got = run(scalar_sample_kernel, 3, [arr, v2(far, device), 0, 0], float, device)
    np.testing.assert_allclose(got[:2], [img[0, 0], img[h - 1, w - 1]], rtol=0, atol=1e-6)
    np.testing.assert_allclose(got[2], oracle_bilinear(img, far[2:], False)[0], rtol=0, atol=TOL)


# ---------------------------------------------------------------------------------------------
# mip chains


@pytest.mark.parametrize(
    ("h", "w", "c"), [(16, 16, 1), (5, 7, 4), (1, 9, 2), (12, 3, 3), (1, 1, 1), (33, 20, 4)]
)
def test_mip_chain_matches_box_filter_oracle(device, rng, h, w, c):
    img = rng.random((h, w, c)).astype(np.float32)
    tex = build_mip_texture(img, device=device)
    want = oracle_mips(img)
    assert tex.levels == len(want) == len(mip_sizes(w, h))
    assert tex.sizes[-1] == (1, 1)
    for i, lv in enumerate(want):
        got = tex.level(i)
        assert got.shape == lv.shape and got.dtype == np.float32
        np.testing.assert_allclose(got, lv, rtol=0, atol=TOL)
    np.testing.assert_array_equal(tex.level(0), img)  # level 0 is the input, bit for bit
    np.testing.assert_allclose(tex.level(tex.levels - 1).reshape(c), img.mean(axis=(0, 1)), atol=TOL)
    # the unused vec4 channels are zero
    assert not np.any(tex.data.numpy()[:, c:])


def test_power_of_two_levels_are_block_means(device, rng):
    img = rng.random((32, 16)).astype(np.float32)
    tex = build_mip_texture(img, device=device)
    assert tex.sizes == [(16, 32), (8, 16), (4, 8), (2, 4), (1, 2), (1, 1)]
    assert tex.level(0).shape == (32, 16)
    for k in range(1, 5):
        b = 2**k
        want = img.astype(np.float64).reshape(32 // b, b, 16 // b, b).mean(axis=(1, 3))
        np.testing.assert_allclose(tex.level(k), want, rtol=0, atol=TOL)
    np.testing.assert_allclose(tex.level(4)[:, 0], img.reshape(2, 16, 16).mean(axis=(1, 2)), atol=TOL)


@pytest.mark.parametrize(("h", "w"), [(16, 16), (9, 13)])
def test_constant_image_is_constant_at_every_level_and_lod(device, rng, h, w):
    value = np.array([0.3, -1.7, 2.5], np.float32)
    img = np.broadcast_to(value, (h, w, 3)).copy()
    tex = build_mip_texture(img, wrap=False, device=device)
    for i in range(tex.levels):
        np.testing.assert_allclose(tex.level(i), np.broadcast_to(value, tex.level(i).shape), rtol=0, atol=TOL)
    uvs = random_uvs(rng, 2000)
    lods = rng.uniform(-2, tex.levels + 2, 2000).astype(np.float32)
    got = sample_tex(tex, trilinear_kernel, uvs, wp.array(lods, dtype=float, device=device), device)
    np.testing.assert_allclose(got, np.broadcast_to(pad4(value), got.shape), rtol=0, atol=TOL)


@pytest.mark.parametrize("wrap", [True, False])
def test_texel_fetch_addressing(device, rng, wrap):
    img = rng.random((6, 11, 4)).astype(np.float32)
    tex = build_mip_texture(img, wrap=wrap, device=device)
    levels = oracle_mips(img)
    n = 3000
    lv = rng.integers(-2, tex.levels + 2, n)
    cols = rng.integers(-25, 40, n)
    rows = rng.integers(-25, 40, n)
    ints = [wp.array(a.astype(np.int32), dtype=int, device=device) for a in (lv, cols, rows)]
    got = run(fetch_kernel, n, [tex.struct, *ints], wp.vec4, device)
    lc = np.clip(lv, 0, tex.levels - 1)
    want = np.empty((n, 4))
    for k in range(n):
        L = levels[lc[k]]
        want[k] = L[address(rows[k], L.shape[0], wrap), address(cols[k], L.shape[1], wrap)]
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


@pytest.mark.parametrize("wrap", [True, False])
def test_sample_level_matches_oracle(device, rng, wrap):
    img = rng.random((13, 10, 3)).astype(np.float32)
    tex = build_mip_texture(img, wrap=wrap, device=device)
    levels = oracle_mips(img)
    uvs = random_uvs(rng, 3000)
    lv = rng.integers(-1, tex.levels + 1, len(uvs))
    got = sample_tex(tex, level_kernel, uvs, wp.array(lv.astype(np.int32), dtype=int, device=device), device)
    lc = np.clip(lv, 0, tex.levels - 1)
    want = np.empty((len(uvs), 4))
    for k in range(tex.levels):
        m = lc == k
        want[m] = pad4(oracle_bilinear(levels[k], uvs[m], wrap))
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    # level 0 of sample_level is the existing sample_bilinear_vec3
    got0 = sample_tex(tex, level_kernel, uvs, wp.zeros(len(uvs), dtype=int, device=device), device)
    ref = run(
        vec3_sample_kernel,
        len(uvs),
        [wp.array(img, dtype=wp.vec3, device=device), v2(uvs, device), int(wrap)],
        wp.vec3,
        device,
    )
    np.testing.assert_allclose(got0[:, :3], ref, rtol=0, atol=1e-6)


@pytest.mark.parametrize("wrap", [True, False])
def test_sample_trilinear_matches_oracle(device, rng, wrap):
    img = rng.random((24, 17, 4)).astype(np.float32)
    tex = build_mip_texture(img, wrap=wrap, device=device)
    levels = oracle_mips(img)
    uvs = random_uvs(rng, 4000)
    lods = rng.uniform(-1.5, tex.levels + 1.5, len(uvs)).astype(np.float32)
    lods[:40] = np.arange(40) % tex.levels  # exact integers
    lods[40] = -np.inf
    lods[41] = np.nan
    lods[42] = np.inf
    got = sample_tex(tex, trilinear_kernel, uvs, wp.array(lods, dtype=float, device=device), device)
    want = oracle_trilinear(levels, uvs, np.nan_to_num(lods, posinf=1e9, neginf=-1e9), wrap)
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_lod_from_footprint(device, rng):
    w, h = 64, 32
    n = 2000
    dx = (rng.normal(size=(n, 2)) * 10.0 ** rng.uniform(-4, 0, (n, 1))).astype(np.float32)
    dy = (rng.normal(size=(n, 2)) * 10.0 ** rng.uniform(-4, 0, (n, 1))).astype(np.float32)
    known_dx = np.array([[1 / w, 0], [2 / w, 0], [0.5 / w, 0], [0, 0], [0, 0]], np.float32)
    known_dy = np.array([[0, 1 / h], [0, 1 / h], [0, 0.25 / h], [0, 8 / h], [0, 0]], np.float32)
    dx, dy = np.concatenate([known_dx, dx]), np.concatenate([known_dy, dy])
    got = run(lod_kernel, len(dx), [v2(dx, device), v2(dy, device), w, h], float, device)
    np.testing.assert_allclose(got[:4], [0.0, 1.0, -1.0, 3.0], rtol=0, atol=TOL)
    assert got[4] == -np.inf  # zero footprint: raw value, clamped by sample_trilinear
    np.testing.assert_allclose(got[5:], oracle_lod(dx[5:], dy[5:], w, h), rtol=0, atol=TOL)


def test_sample_grad_is_trilinear_at_the_footprint_lod(device, rng):
    img = rng.random((32, 32, 2)).astype(np.float32)
    tex = build_mip_texture(img, device=device)
    levels = oracle_mips(img)
    n = 2000
    uvs = random_uvs(rng, n)
    dx = (rng.normal(size=(n, 2)) * 10.0 ** rng.uniform(-3, 0, (n, 1))).astype(np.float32)
    dy = (rng.normal(size=(n, 2)) * 10.0 ** rng.uniform(-3, 0, (n, 1))).astype(np.float32)
    got = run(grad_kernel, n, [tex.struct, v2(uvs, device), v2(dx, device), v2(dy, device)], wp.vec4, device)
    want = oracle_trilinear(levels, uvs, oracle_lod(dx, dy, 32, 32), True)
    # a float32 LOD differs from the float64 one by ~1e-6 levels; the blend is Lipschitz in lod
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


# ---------------------------------------------------------------------------------------------
# normal maps: variance from shortened averages


def checkerboard_normals(size: int, tilt: float) -> np.ndarray:
    """Per-texel checkerboard of two normals tilted ±tilt radians about the v axis."""
    rows, cols = np.mgrid[0:size, 0:size]
    sign = np.where((rows + cols) % 2 == 0, 1.0, -1.0)
    n = np.stack([sign * np.sin(tilt), np.zeros_like(sign), np.full_like(sign, np.cos(tilt))], axis=-1)
    return n.astype(np.float32)


def test_checkerboard_normal_map_averages_shorter_and_lowers_toksvig_exponent(device):
    tilt, s = 0.6, 64.0
    img = checkerboard_normals(16, tilt)
    tex = build_mip_texture(img, normal_map=True, device=device)
    assert tex.normal_map and tex.levels == 5
    lengths = [np.linalg.norm(tex.level(i).astype(np.float64), axis=-1) for i in range(tex.levels)]
    np.testing.assert_allclose(lengths[0], 1.0, atol=1e-6)  # level 0 is the input
    for i in range(1, tex.levels):
        np.testing.assert_allclose(
            tex.level(i), np.broadcast_to([0, 0, np.cos(tilt)], tex.level(i).shape), atol=TOL
        )
        np.testing.assert_allclose(lengths[i], np.cos(tilt), atol=TOL)
    for i, lv in enumerate(oracle_mips(img)):
        np.testing.assert_allclose(tex.level(i), lv, rtol=0, atol=TOL)

    # trilinear samples at a level-0 texel centre for rising lod, then Toksvig on each
    uv = np.array([[0.5 / 16, 1 - 0.5 / 16]], np.float32)
    lods = np.array([0.0, 0.25, 0.5, 1.0, 2.0, 4.0], np.float32)
    got = sample_tex(
        tex, trilinear_kernel, np.repeat(uv, len(lods), 0), wp.array(lods, dtype=float, device=device), device
    )
    navg = got[:, :3]
    norms = np.linalg.norm(navg.astype(np.float64), axis=1)
    assert np.all(np.diff(norms) <= 1e-7) and norms[0] > 1 - 1e-6 and norms[-1] < np.cos(tilt) + TOL
    params = np.full(len(lods), s, np.float32)
    tok, _ = variance(navg, params, device)
    np.testing.assert_allclose(tok, oracle_toksvig(navg, params), rtol=TOL, atol=0)
    np.testing.assert_allclose(tok[0], s, rtol=TOL)  # |Na| = 1: unchanged
    assert np.all(np.diff(tok) <= s * 1e-6) and tok[3] < tok[1] < tok[0]  # coarser → lower exponent
    c = np.cos(tilt)
    assert tok[-1] == pytest.approx(c / (c + s * (1 - c)) * s, rel=TOL)
    assert tok[-1] < 0.2 * s  # a strongly widened lobe


def variance(normals: np.ndarray, params: np.ndarray, device: str) -> tuple[np.ndarray, np.ndarray]:
    n = len(normals)
    tok = wp.zeros(n, dtype=float, device=device)
    vmf = wp.zeros(n, dtype=float, device=device)
    wp.launch(
        variance_kernel,
        dim=n,
        inputs=[
            wp.array(np.asarray(normals, np.float32), dtype=wp.vec3, device=device),
            wp.array(np.asarray(params, np.float32), dtype=float, device=device),
        ],
        outputs=[tok, vmf],
        device=device,
    )
    return tok.numpy(), vmf.numpy()


def test_toksvig_and_vmf_match_oracles(device, rng):
    n = 2000
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(0.05, 0.99, (n, 1))  # near |n| = 1, float32 |n| (±6e-8) moves s' by ~s·6e-8 relative
    normals = (d * r).astype(np.float32)
    s = rng.uniform(1, 512, n).astype(np.float32)
    tok, _ = variance(normals, s, device)
    np.testing.assert_allclose(tok, oracle_toksvig(normals, s), rtol=TOL, atol=0)
    rough = rng.uniform(0.01, 0.9, n).astype(np.float32)
    _, vmf = variance(normals, rough, device)
    np.testing.assert_allclose(vmf, oracle_vmf(normals, rough), rtol=TOL, atol=0)
    assert np.all(vmf >= rough) and np.all(tok <= s)

    # unit normals leave the exponent / roughness unchanged, exactly
    unit = np.array([[0, 0, 1], [1, 0, 0], [0, -1, 0], [0, 0, 1.0000001]], np.float32)
    tok, vmf = variance(unit, np.full(4, 128.0, np.float32), device)
    np.testing.assert_array_equal(tok, 128.0)
    tok, vmf = variance(unit, np.full(4, 0.3, np.float32), device)
    np.testing.assert_array_equal(vmf, np.float32(0.3))
    # zero-length average: uniform lobe
    tok, vmf = variance(np.zeros((1, 3), np.float32), np.array([0.3], np.float32), device)
    assert tok[0] == 0.0 and vmf[0] == pytest.approx(1.0)
    # shorter → lower exponent, higher roughness (monotone)
    lengths = np.linspace(1.0, 0.1, 50)
    normals = np.stack([np.zeros(50), np.zeros(50), lengths], axis=1).astype(np.float32)
    tok, _ = variance(normals, np.full(50, 100.0, np.float32), device)
    _, vmf = variance(normals, np.full(50, 0.2, np.float32), device)
    assert np.all(np.diff(tok) < 0) and np.all(np.diff(vmf) >= 0)


# ---------------------------------------------------------------------------------------------
# validation


@pytest.mark.parametrize(
    ("image", "kwargs"),
    [
        (np.zeros(5, np.float32), {}),
        (np.zeros((2, 2, 2, 2), np.float32), {}),
        (np.zeros((4, 4, 5), np.float32), {}),
        (np.zeros((4, 4, 0), np.float32), {}),
        (np.zeros((0, 4), np.float32), {}),
        (np.array([[0.0, np.nan]], np.float32), {}),
        (np.array([[0.0, np.inf]], np.float32), {}),
        (np.zeros((2, 2), bool), {}),
        (np.zeros((2, 2), np.float32), {"wrap": "mirror"}),
        (np.zeros((2, 2), np.float32), {"wrap": 1}),
        (np.zeros((4, 4, 3), np.float32), {"normal_map": True}),  # not unit length
        (np.full((4, 4, 3), 0.5, np.float32), {"normal_map": True}),  # rgb-encoded
        (np.zeros((4, 4), np.float32), {"normal_map": True}),  # one channel
        (np.tile(np.float32([0, 0, 1, 0]), (4, 4, 1)), {"normal_map": True}),  # four channels
    ],
)
def test_build_mip_texture_rejects_bad_input(image, kwargs):
    with pytest.raises(InputError):
        build_mip_texture(image, device="cpu", **kwargs)


def test_build_mip_texture_options(device):
    img = np.zeros((4, 4), np.float32)
    assert build_mip_texture(img, wrap="clamp", device=device).struct.wrap == 0
    assert build_mip_texture(img, wrap=True, device=device).struct.wrap == 1
    tex = build_mip_texture(img, wrap=False, device=device)
    assert not tex.wrap and tex.channels == 1 and tex.levels == 3 and tex.level(2).shape == (1, 1)
    with pytest.raises(InputError):
        tex.level(3)
    with pytest.raises(InputError):
        build_mip_texture(img, device="cuda:99")
