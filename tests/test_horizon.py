"""Horizon maps against a NumPy float64 oracle and analytic ramps and walls."""

from __future__ import annotations

import numpy as np
import pytest

from warpbump.baking.horizon import horizon_map
from warpbump.types import InputError


def oracle(height, texel_size, directions, max_distance, wrap):
    h = np.asarray(height, np.float64)
    rows, cols = h.shape
    s = np.broadcast_to(np.asarray(texel_size, np.float64), h.shape)
    out = np.zeros((rows, cols, directions))
    yy, xx = np.mgrid[:rows, :cols].astype(np.float64)
    for k in range(directions):
        phi = 2 * np.pi * k / directions
        dx, dy = np.cos(phi), -np.sin(phi)
        best = np.zeros_like(h)
        for jj in range(1, 2 * max_distance + 1):
            j = 0.5 * jj
            fx, fy = xx + dx * j, yy + dy * j
            x0, y0 = np.floor(fx), np.floor(fy)
            tx, ty = fx - x0, fy - y0
            x0, y0 = x0.astype(int), y0.astype(int)
            x1, y1 = x0 + 1, y0 + 1
            if wrap:
                x0, x1, y0, y1 = x0 % cols, x1 % cols, y0 % rows, y1 % rows
            else:
                x0, x1 = np.clip(x0, 0, cols - 1), np.clip(x1, 0, cols - 1)
                y0, y1 = np.clip(y0, 0, rows - 1), np.clip(y1, 0, rows - 1)
            top = h[y0, x0] * (1 - tx) + h[y0, x1] * tx
            bottom = h[y1, x0] * (1 - tx) + h[y1, x1] * tx
            sample = top * (1 - ty) + bottom * ty
            best = np.maximum(best, np.arctan2(sample - h, j * s))
        out[..., k] = best
    return out


@pytest.mark.parametrize("wrap", [True, False])
def test_matches_numpy_oracle(device, rng, wrap):
    h = rng.random((24, 20)).astype(np.float32) * 0.05
    size = rng.uniform(0.01, 0.02, size=h.shape).astype(np.float32)
    got = horizon_map(
        h, size, directions=8, max_distance=6, border="wrap" if wrap else "clamp", device=device
    )
    np.testing.assert_allclose(got, oracle(h, size, 8, 6, wrap), atol=2e-5)


def test_ramp_horizon_is_its_slope(device):
    """h = a·u (rising towards +u, image columns to the right): the horizon towards azimuth φ is
    atan(a·cos φ) where that is positive, and 0 where the ground falls away."""
    a, s = 0.3, 0.01
    cols = np.arange(64) * s
    h = np.tile(a * cols, (64, 1))
    got = horizon_map(h, s, directions=8, max_distance=8, border="clamp", device=device)[20:44, 20:44]
    phi = 2 * np.pi * np.arange(8) / 8
    expected = np.maximum(np.arctan(a * np.cos(phi)), 0.0)
    np.testing.assert_allclose(got, np.broadcast_to(expected, got.shape), atol=1e-5)


def test_ramp_up_the_image_is_plus_v(device):
    """Height rising towards row 0 (the top, +v) casts its horizon at azimuth 90°."""
    s = 0.01
    h = np.tile((63 - np.arange(64))[:, None] * s * 0.5, (1, 64))
    got = horizon_map(h, s, directions=4, max_distance=4, border="clamp", device=device)[32, 32]
    np.testing.assert_allclose(got, [0.0, np.arctan(0.5), 0.0, 0.0], atol=1e-5)


def test_wall_angle(device):
    h = np.zeros((32, 32), np.float32)
    h[:, 20] = 1.0  # a one-texel-thick wall of height 1 at column 20
    got = horizon_map(h, 0.1, directions=2, max_distance=16, border="clamp", device=device)
    assert got[5, 10, 0] == pytest.approx(np.arctan2(1.0, 10 * 0.1), abs=1e-5)  # looking +u at the wall
    assert got[5, 10, 1] == 0.0


def test_bad_input():
    with pytest.raises(InputError):
        horizon_map(np.zeros(4), 1.0, device="cpu")
    with pytest.raises(InputError):
        horizon_map(np.zeros((4, 4)), 0.0, device="cpu")
    with pytest.raises(InputError):
        horizon_map(np.full((4, 4), np.nan), 1.0, device="cpu")


@pytest.mark.parametrize("n_rows", [0, 1, 7, 1000])
def test_cpu_row_chunks_cover_every_row_once(n_rows):
    """`launch_in_row_chunks`, shared by the horizon map and the renderer on the CPU."""
    import threading

    import warp as wp

    from warpbump.runtime.launch import launch_in_row_chunks

    seen, lock = [], threading.Lock()

    def launch(row0, rows):
        with lock:
            seen.extend(range(row0, row0 + rows))

    launch_in_row_chunks(wp.get_device("cpu"), n_rows, launch)
    assert sorted(seen) == list(range(n_rows))
