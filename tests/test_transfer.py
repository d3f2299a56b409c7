"""Device → host copies through pinned staging buffers give exactly `array.numpy()`."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpbump.runtime import transfer as _transfer


@pytest.mark.parametrize(
    "dtype, shape", [(wp.vec3, (37, 53)), (wp.float32, (301, 7)), (wp.uint8, (1000,)), (wp.int32, (3, 5))]
)
def test_download_equals_numpy(device, dtype, shape, monkeypatch, rng):
    # small staging buffers: many chunks, the last one partial, both buffers in turn
    monkeypatch.setattr(_transfer, "STAGING_BYTES", 4096)
    monkeypatch.setattr(_transfer, "_staging", {})
    monkeypatch.setattr(_transfer, "STAGE_CPU_FOR_TESTS", True)
    inner = getattr(dtype, "_shape_", ())
    values = rng.integers(0, 250, size=shape + tuple(inner)).astype(
        wp.dtype_to_numpy(getattr(dtype, "_wp_scalar_type_", dtype))
    )
    array = wp.array(values, dtype=dtype, device=device)
    host = _transfer.download(array)
    assert host.dtype == values.dtype and host.shape == values.shape
    assert np.array_equal(host, values) and np.array_equal(host, array.numpy())


def test_download_of_empty_and_strided_arrays(device, monkeypatch):
    monkeypatch.setattr(_transfer, "STAGE_CPU_FOR_TESTS", True)
    empty = wp.empty(0, dtype=float, device=device)
    assert _transfer.download(empty).shape == (0,)
    a = wp.array(np.arange(20, dtype=np.float32).reshape(4, 5), dtype=float, device=device)
    column = a[:, 1]  # not contiguous: falls back to numpy()
    assert np.array_equal(_transfer.download(column), np.arange(20, dtype=np.float32).reshape(4, 5)[:, 1])


@pytest.mark.parametrize(
    "values, dtype",
    [
        (np.linspace(-3.0, 7.0, 3 * 1001).reshape(1001, 3), wp.vec3),  # float64 → float32, many chunks
        (np.arange(-5000, 5000, dtype=np.int64), wp.int32),
        (np.arange(12, dtype=np.float32).reshape(2, 3, 2), wp.vec2),
    ],
    ids=["vec3_from_float64", "int32_from_int64", "vec2_2d"],
)
def test_upload_equals_a_plain_array(device, values, dtype, monkeypatch):
    monkeypatch.setattr(_transfer, "STAGING_BYTES", 4096)
    monkeypatch.setattr(_transfer, "_staging", {})
    monkeypatch.setattr(_transfer, "STAGE_CPU_FOR_TESTS", True)
    scalar = np.dtype(wp.dtype_to_numpy(getattr(dtype, "_wp_scalar_type_", dtype)))
    got = _transfer.upload(values, dtype, device)
    want = wp.array(values.astype(scalar), dtype=dtype, device=device)
    assert got.shape == want.shape and got.dtype == want.dtype
    assert np.array_equal(got.numpy(), want.numpy())


def test_upload_many_streams_several_arrays(device, monkeypatch, rng):
    # pieces of all three arrays share the two buffers back to back (4 KiB: many pieces each)
    monkeypatch.setattr(_transfer, "STAGING_BYTES", 4096)
    monkeypatch.setattr(_transfer, "_staging", {})
    monkeypatch.setattr(_transfer, "STAGE_CPU_FOR_TESTS", True)
    positions = rng.normal(size=(777, 3))
    faces = rng.integers(0, 777, size=(1201, 3))
    empty = np.zeros((0, 3))
    got = _transfer.upload_many(
        [(positions, wp.vec3d), (faces, wp.vec3i), (empty, wp.vec3d), (positions, wp.vec3)], device
    )
    assert [a.dtype for a in got] == [wp.vec3d, wp.vec3i, wp.vec3d, wp.vec3]
    assert np.array_equal(got[0].numpy(), positions)
    assert np.array_equal(got[1].numpy(), faces.astype(np.int32))
    assert got[2].shape == (0,)
    assert np.array_equal(got[3].numpy(), positions.astype(np.float32))
