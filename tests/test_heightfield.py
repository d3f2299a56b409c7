"""Height field → normal map: analytic fields, a float64 oracle, orientation and validation.

Coordinates used below (texel units): texel (col, row) of a W×H field has centre
x = col + 0.5 along +u and y = H − (row + 0.5) along +v (row 0 is the top, v points up). For a
height h(x, y) scaled by s the exact tangent-space normal is
n = normalize(−s·∂h/∂x, −s·∂h/∂y, 1), with x/y measured in the same units as h.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpbump.baking.height_normals import demo_height_field, normals_from_height
from warpbump.encoding import decode_normals, encode_normals
from warpbump.kernels.encoding import decode_normal, encode_normal, flip_green
from warpbump.kernels.heightfield import height_to_normal_kernel
from warpbump.types import BorderMode, InputError


def texel_centres(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of every texel centre in texel units, y up (see the module docstring)."""
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    return cols + 0.5, height - (rows + 0.5)


def analytic_normal(gx: np.ndarray, gy: np.ndarray, strength: float = 1.0) -> np.ndarray:
    """normalize(−s·gx, −s·gy, 1) for gradients gx = ∂h/∂x, gy = ∂h/∂y."""
    n = np.stack([-strength * gx, -strength * gy, np.ones_like(gx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors, via atan2(|a×b|, a·b) (accurate for tiny angles)."""
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def oracle(h: np.ndarray, dx: float, dy: float, strength: float, border: str) -> np.ndarray:
    """NumPy float64 version of the kernel's formula (independent code, same definition)."""
    h = h.astype(np.float32).astype(np.float64)
    rows, cols = h.shape
    if border == "wrap":
        left, right = np.roll(h, 1, axis=1), np.roll(h, -1, axis=1)
        up, down = np.roll(h, 1, axis=0), np.roll(h, -1, axis=0)  # up = row − 1 = the +v neighbour
        span_x, span_y = 2.0, 2.0
    else:
        c = np.arange(cols)
        lo_c, hi_c = np.maximum(c - 1, 0), np.minimum(c + 1, cols - 1)
        r = np.arange(rows)
        lo_r, hi_r = np.maximum(r - 1, 0), np.minimum(r + 1, rows - 1)
        left, right = h[:, lo_c], h[:, hi_c]
        up, down = h[lo_r, :], h[hi_r, :]
        span_x, span_y = (hi_c - lo_c)[None, :], (hi_r - lo_r)[:, None]
    gx = (right - left) / (span_x * dx)
    gy = (up - down) / (span_y * dy)
    return analytic_normal(gx, gy, strength)


def interior(a: np.ndarray) -> np.ndarray:
    return a[1:-1, 1:-1]


# ---------------------------------------------------------------------------------------------
# analytic fields


@pytest.mark.parametrize("border", ["wrap", "clamp"])
def test_constant_plane_is_flat(device, border):
    n = normals_from_height(np.full((9, 13), 3.25), strength=7.0, border=border, device=device)
    assert n.shape == (9, 13, 3) and n.dtype == np.float32
    np.testing.assert_array_equal(n, np.broadcast_to([0.0, 0.0, 1.0], n.shape))


@pytest.mark.parametrize("border", ["wrap", "clamp"])
@pytest.mark.parametrize(("a", "b", "strength"), [(0.3, -0.2, 1.0), (-1.5, 0.75, 2.0), (0.0, 4.0, 0.5)])
def test_ramp_texel_units(device, border, a, b, strength):
    # h = a·x + b·y (texel units): n = normalize(−s·a, −s·b, 1) at every texel centre.
    x, y = texel_centres(24, 32)
    n = normals_from_height(a * x + b * y, strength=strength, border=border, device=device)
    expected = analytic_normal(np.full_like(x, a), np.full_like(y, b), strength)
    err = angles_deg(n, expected)
    assert interior(err).mean() < 0.1
    assert interior(err).max() < 1e-3
    if border == "clamp":
        # One-sided differences at the edges keep a ramp exact up to the border.
        assert err.max() < 1e-3


def test_ramp_world_units(device):
    # h = a·X + b·Y in world units with X = x·du, Y = y·dv: n = normalize(−a, −b, 1).
    du, dv, a, b = 0.02, 0.05, 0.8, -1.7
    x, y = texel_centres(20, 30)
    h = a * x * du + b * y * dv
    n = normals_from_height(h, units="world", texel_size=(du, dv), border="clamp", device=device)
    err = angles_deg(n, analytic_normal(np.full_like(x, a), np.full_like(y, b)))
    assert err.max() < 1e-3


def test_orientation_ramp_towards_top_tilts_negative_y(device):
    # Heights rise towards row 0, i.e. towards +v: ∂h/∂v > 0, so n_y = −∂h/∂v < 0 (the surface
    # faces down the slope, towards −v). The analogous ramp along +u gives n_x < 0.
    rows, cols = np.mgrid[0:16, 0:16].astype(np.float64)
    n_v = normals_from_height(16.0 - rows, border="clamp", device=device)
    assert np.all(n_v[..., 1] < -0.5) and np.allclose(n_v[..., 0], 0.0) and np.all(n_v[..., 2] > 0)
    np.testing.assert_allclose(n_v[5, 5], [0.0, -np.sqrt(0.5), np.sqrt(0.5)], atol=1e-6)
    n_u = normals_from_height(cols, border="clamp", device=device)
    assert np.all(n_u[..., 0] < -0.5) and np.allclose(n_u[..., 1], 0.0)
    # The encoded OpenGL map of the first ramp has green below 0.5; the DirectX one above.
    assert np.all(encode_normals(n_v, "gl")[..., 1] < 0.5)
    assert np.all(encode_normals(n_v, "dx")[..., 1] > 0.5)


SINE_W, SINE_H = 256, 192
SINE_CASES = [
    # (amplitude A in texels, k cycles across, m cycles down, strength)
    (8.0, 3, 2, 1.0),
    (2.0, 5, 4, 3.0),
    (1.5, 1, 6, 1.0),
]


def sine_field(amplitude: float, k: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """h = A·sin(2πk·x/W)·cos(2πm·y/H) and its exact gradient (∂h/∂x, ∂h/∂y), texel units."""
    x, y = texel_centres(SINE_H, SINE_W)
    wx, wy = 2 * np.pi * k / SINE_W, 2 * np.pi * m / SINE_H
    h = amplitude * np.sin(wx * x) * np.cos(wy * y)
    gx = amplitude * wx * np.cos(wx * x) * np.cos(wy * y)
    gy = -amplitude * wy * np.sin(wx * x) * np.sin(wy * y)
    return h, gx, gy


@pytest.mark.parametrize(("amplitude", "k", "m", "strength"), SINE_CASES)
@pytest.mark.parametrize("border", ["wrap", "clamp"])
def test_sinusoid_matches_analytic_normal(device, border, amplitude, k, m, strength):
    # Central differences see sin(ω) / ω of the true slope (ω = 2πk/W per texel); with ω ≤ 0.2
    # that is a relative slope error below 0.7 %, well under 0.1° here.
    h, gx, gy = sine_field(amplitude, k, m)
    n = normals_from_height(h, strength=strength, border=border, device=device)
    err = angles_deg(n, analytic_normal(gx, gy, strength))
    # Whole periods fit the image, so "wrap" is exact at the borders too; "clamp" only inside.
    region = err if border == "wrap" else interior(err)
    assert region.mean() < 0.1
    assert region.max() < 0.25
    assert np.all(np.isfinite(n)) and np.allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# the exact formula, against a float64 oracle


ORACLE_CASES = [
    # (field, units, texel size, strength)
    ("random", "texels", None, 1.0),
    ("random", "texels", None, 12.5),
    ("random", "world", (0.013, 0.031), 0.04),
    ("demo", "texels", None, 40.0),
    ("sine", "texels", None, -2.0),
]


def oracle_field(kind: str, rng) -> np.ndarray:
    if kind == "random":
        return rng.random((37, 53))
    if kind == "demo":
        return demo_height_field(64).astype(np.float64)
    return sine_field(3.0, 2, 3)[0]


@pytest.mark.parametrize("border", ["wrap", "clamp"])
@pytest.mark.parametrize(("kind", "units", "texel_size", "strength"), ORACLE_CASES)
def test_matches_float64_oracle(device, rng, border, kind, units, texel_size, strength):
    h = oracle_field(kind, rng)
    n = normals_from_height(
        h, strength=strength, units=units, texel_size=texel_size, border=border, device=device
    )
    dx, dy = texel_size or (1.0, 1.0)
    expected = oracle(h, dx, dy, strength, border)
    np.testing.assert_allclose(n, expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("strength", [1e17, 1e19, 1e30, 3e38, -3e38])
def test_extreme_strengths_stay_unit_and_match_the_oracle(device, rng, strength):
    """Past |strength·∇h| ≈ 1.8e19 the float32 vector's squared length overflows: the kernel
    must still return unit normals (nearly horizontal), not zero or NaN ones."""
    h = rng.random((19, 23))
    h[5:9, 5:9] = 0.25  # a flat patch: its normals stay (0, 0, 1) at any strength
    n = normals_from_height(h, strength=strength, device=device)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-6)
    np.testing.assert_allclose(n, oracle(h, 1.0, 1.0, strength, "wrap"), rtol=0, atol=1e-5)
    np.testing.assert_array_equal(n[6:8, 6:8], [[[0, 0, 1]] * 2] * 2)


@pytest.mark.parametrize("border", [BorderMode.WRAP, BorderMode.CLAMP, "CLAMP"])
def test_smallest_field_and_border_enum(device, border):
    h = np.array([[0.0, 1.0], [2.0, 4.0]])
    n = normals_from_height(h, border=border, device=device)
    mode = BorderMode(str(getattr(border, "value", border)).lower())
    np.testing.assert_allclose(n, oracle(h, 1.0, 1.0, 1.0, mode.value), atol=1e-6)


def test_kernel_green_dx_flag_negates_y(device, rng):
    h = rng.random((8, 9)).astype(np.float32)
    args = [wp.array(h, dtype=float, device=device), 1.0, 1.0, 3.0, 1]
    outs = []
    for green_dx in (0, 1):
        out = wp.empty((8, 9), dtype=wp.vec3, device=device)
        wp.launch(height_to_normal_kernel, dim=(8, 9), inputs=[*args, green_dx], outputs=[out], device=device)
        outs.append(out.numpy())
    np.testing.assert_array_equal(outs[1], outs[0] * np.array([1, -1, 1], np.float32))


# ---------------------------------------------------------------------------------------------
# device encoding helpers


@wp.kernel
def _encode_decode_kernel(
    n: wp.array(dtype=wp.vec3),
    rgb: wp.array(dtype=wp.vec3),
    enc: wp.array(dtype=wp.vec3),
    dec: wp.array(dtype=wp.vec3),
    dx: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    enc[i] = encode_normal(n[i])
    dec[i] = decode_normal(rgb[i])
    dx[i] = flip_green(encode_normal(n[i]))


def test_device_encoding_matches_host(device, rng):
    n = rng.standard_normal((64, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[0] = (0.0, 0.0, 1.0)
    rgb = rng.random((64, 3))
    rgb[1] = (0.5, 0.5, 0.5)  # decodes to the zero vector → flat by definition
    arrays = [wp.array(a.astype(np.float32), dtype=wp.vec3, device=device) for a in (n, rgb)]
    outs = [wp.empty(64, dtype=wp.vec3, device=device) for _ in range(3)]
    wp.launch(_encode_decode_kernel, dim=64, inputs=arrays, outputs=outs, device=device)
    enc, dec, dx = (o.numpy() for o in outs)
    np.testing.assert_allclose(enc, encode_normals(n, "gl"), atol=1e-7)
    np.testing.assert_allclose(dx, encode_normals(n, "dx"), atol=1e-7)
    np.testing.assert_allclose(dec, decode_normals(rgb.astype(np.float32), "gl"), atol=1e-6)
    np.testing.assert_array_equal(enc[0], [0.5, 0.5, 1.0])
    np.testing.assert_array_equal(dec[1], [0.0, 0.0, 1.0])


# ---------------------------------------------------------------------------------------------
# demo field and validation


def test_demo_height_field_tiles_and_is_normalised(device):
    h = demo_height_field(128)
    assert h.shape == (128, 128) and h.dtype == np.float32
    assert h.min() == 0.0 and h.max() == 1.0
    np.testing.assert_array_equal(h, demo_height_field(128))
    # Seamless tiling: the jump across the wrap seam is no bigger than jumps inside the image.
    inner = max(np.abs(np.diff(h, axis=0)).max(), np.abs(np.diff(h, axis=1)).max())
    assert np.abs(h[0] - h[-1]).max() <= inner and np.abs(h[:, 0] - h[:, -1]).max() <= inner
    n = normals_from_height(h, strength=20.0, device=device)
    assert np.all(np.isfinite(n)) and n[..., 2].min() > 0


@pytest.mark.parametrize("size", [8, 0, 2.5, True, 100000])
def test_demo_height_field_rejects_bad_size(size):
    with pytest.raises(InputError):
        demo_height_field(size)


@pytest.mark.parametrize(
    ("height", "kwargs"),
    [
        (np.zeros(5), {}),
        (np.zeros((4, 4, 1)), {}),
        (np.zeros((1, 5)), {}),
        (np.array([[0.0, np.nan], [0.0, 0.0]]), {}),
        (np.array([[0.0, np.inf], [0.0, 0.0]]), {}),
        (np.array([["a", "b"], ["c", "d"]]), {}),
        (np.zeros((4, 4)), {"strength": float("nan")}),
        (np.zeros((4, 4)), {"strength": float("inf")}),
        (np.zeros((4, 4)), {"strength": "2"}),
        (np.zeros((4, 4)), {"units": "pixels"}),
        (np.zeros((4, 4)), {"units": "world"}),
        (np.zeros((4, 4)), {"texel_size": (1.0, 1.0)}),
        (np.zeros((4, 4)), {"units": "world", "texel_size": (1.0, -1.0)}),
        (np.zeros((4, 4)), {"units": "world", "texel_size": (1.0, 2.0, 3.0)}),
        (np.zeros((4, 4)), {"border": "mirror"}),
        (np.zeros((4, 4)), {"device": "cuda:99"}),
    ],
    ids=[
        "1d",
        "3d",
        "one-row",
        "nan",
        "inf",
        "strings",
        "strength-nan",
        "strength-inf",
        "strength-str",
        "units",
        "world-no-size",
        "size-with-texels",
        "negative-size",
        "size-3",
        "border",
        "device",
    ],
)
def test_invalid_inputs(height, kwargs):
    with pytest.raises(InputError):
        normals_from_height(height, **kwargs)
