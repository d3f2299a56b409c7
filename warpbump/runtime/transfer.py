"""Fast host ↔ device copies of whole arrays (bake inputs and results: hundreds of MB).

`wp.array.numpy()` on a CUDA array copies into pageable host memory, which the driver stages
itself at a fraction of the bus speed: 1.3 GB/s for a 192 MiB image on an H200 host, against
52 GB/s into page-locked (pinned) memory (`scripts/profile_bake.py`, docs/benchmarks/history.md). Allocating
pinned memory per copy costs about as much as it saves, so `download` streams an array through
two small pinned buffers kept for the process, one filling by DMA while the host copies the
other into the NumPy result (NumPy releases the GIL for such copies, so a few threads share it).
`upload` is the same in the other direction, converting to the device dtype on the way (float64
meshes become float32 without a full-size temporary).
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

# Bytes of each of the two pinned staging buffers per device, and host threads copying out.
STAGING_BYTES = 32 << 20
COPY_THREADS = 4
# Tests set this to run the staged path on CPU arrays too (plain buffers, no events), so that
# its chunking is checked on machines without a GPU.
STAGE_CPU_FOR_TESTS = False

_lock = threading.Lock()  # the pool and the buffers' creation
_download_lock = threading.Lock()  # one transfer at a time uses the buffers
_staging: dict[str, list[wp.array]] = {}
_pool: ThreadPoolExecutor | None = None


def download(array: wp.array) -> np.ndarray:
    """A NumPy copy of `array` (the shape and dtype `array.numpy()` gives: vector dtypes add a
    trailing axis). CPU arrays come back as `array.numpy()` itself; contiguous CUDA arrays go
    through pinned staging buffers; anything else falls back to `array.numpy()`."""
    if not _stages(array.device) or not array.is_contiguous or array.size == 0:
        return array.numpy()
    buffers = _staging_buffers(array.device)
    if buffers is None:
        return array.numpy()
    with _download_lock:
        return _download_staged(array, buffers)


def _download_staged(array: wp.array, buffers: list[wp.array]) -> np.ndarray:
    scalar = getattr(array.dtype, "_wp_scalar_type_", array.dtype)
    inner = tuple(getattr(array.dtype, "_shape_", ()))
    out = np.empty(tuple(array.shape) + inner, dtype=wp.dtype_to_numpy(scalar))
    out_bytes = out.reshape(-1).view(np.uint8)
    nbytes = out_bytes.size
    # a byte view of the device array (non-owning; `array` stays referenced until we return)
    src = wp.array(ptr=array.ptr, dtype=wp.uint8, shape=(nbytes,), device=array.device)
    chunk = buffers[0].size
    starts = list(range(0, nbytes, chunk))

    def enqueue(i: int) -> wp.Event | None:
        start = starts[i]
        count = min(chunk, nbytes - start)
        wp.copy(buffers[i % 2], src, dest_offset=0, src_offset=start, count=count)
        return _mark(array.device)

    pending = enqueue(0)
    for i, start in enumerate(starts):
        ready = pending
        if i + 1 < len(starts):
            # the other buffer was copied out (synchronously) in the previous iteration
            pending = enqueue(i + 1)
        _wait(ready)
        count = min(chunk, nbytes - start)
        _copy_out(out_bytes[start : start + count], buffers[i % 2].numpy()[:count])
    return out


def upload(values: np.ndarray, dtype, device) -> wp.array:
    """`wp.array(values, dtype=dtype, device=device)` for `values` whose trailing axis matches a
    vector dtype (e.g. (N, 3) float64 → vec3 float32). On CUDA, values that need converting to
    the dtype's scalar type are converted as they stream through the pinned staging buffers."""
    return upload_many([(values, dtype)], device)[0]


def upload_many(items: Sequence[tuple[np.ndarray, object]], device) -> list[wp.array]:
    """`upload` of several (values, dtype) at once: on CUDA their pieces stream through the two
    staging buffers back to back, so the host copy of one piece overlaps the DMA of the one
    before it, across arrays too (three 12 MB mesh arrays: the DMA of all but the last is
    hidden)."""
    device = wp.get_device(device)
    buffers = _staging_buffers(device) if _stages(device) else None
    arrays: list[wp.array] = []
    pieces = []  # (destination bytes, flat source, target dtype, first element, elements)
    for values, dtype in items:
        scalar = getattr(dtype, "_wp_scalar_type_", dtype)
        target = np.dtype(wp.dtype_to_numpy(scalar))
        inner = tuple(getattr(dtype, "_shape_", ()))
        shape = values.shape[: values.ndim - len(inner)] if inner else values.shape
        if buffers is None or values.size == 0:
            arrays.append(wp.array(np.ascontiguousarray(values, dtype=target), dtype=dtype, device=device))
            continue
        flat = np.ascontiguousarray(values).reshape(-1)
        array = wp.empty(shape, dtype=dtype, device=device)
        arrays.append(array)
        dest = wp.array(ptr=array.ptr, dtype=wp.uint8, shape=(flat.size * target.itemsize,), device=device)
        per_piece = buffers[0].size // target.itemsize
        for first in range(0, flat.size, per_piece):
            pieces.append((dest, flat, target, first, min(per_piece, flat.size - first)))
    if not pieces:
        return arrays
    with _download_lock:
        in_use: list[wp.Event | None] = [None, None]  # last DMA out of each buffer
        for n, (dest, flat, target, first, count) in enumerate(pieces):
            buffer = buffers[n % 2]
            _wait(in_use[n % 2])
            _copy_out(buffer.numpy()[: count * target.itemsize].view(target), flat[first : first + count])
            nbytes = count * target.itemsize
            wp.copy(dest, buffer, dest_offset=first * target.itemsize, src_offset=0, count=nbytes)
            in_use[n % 2] = _mark(device)
        _wait(in_use[0])
        _wait(in_use[1])
    return arrays


def _stages(device) -> bool:
    return device.is_cuda or STAGE_CPU_FOR_TESTS


def _mark(device) -> wp.Event | None:
    """An event at the current end of the device's stream (None on the CPU: copies are done)."""
    return wp.get_stream(device).record_event() if device.is_cuda else None


def _wait(event: wp.Event | None) -> None:
    if event is not None:
        wp.synchronize_event(event)


def _copy_out(dest: np.ndarray, source: np.ndarray) -> None:
    """dest[:] = source (1-D, cast to dest's dtype), split over the copy threads."""
    global _pool
    if _pool is None:
        with _lock:
            if _pool is None:
                _pool = ThreadPoolExecutor(max_workers=COPY_THREADS, thread_name_prefix="warpbump-copy")
    bounds = np.linspace(0, dest.size, COPY_THREADS + 1).astype(np.int64)
    parts = [
        _pool.submit(np.copyto, dest[lo:hi], source[lo:hi], casting="same_kind")
        for lo, hi in itertools.pairwise(bounds)
        if hi > lo
    ]
    for part in parts:
        part.result()


def _staging_buffers(device) -> list[wp.array] | None:
    """The device's two pinned staging buffers (allocated on first use; None where pinned memory
    cannot be had, e.g. a locked-memory limit)."""
    key = str(device)
    with _lock:
        if key not in _staging:
            try:
                _staging[key] = [
                    wp.empty(STAGING_BYTES, dtype=wp.uint8, device="cpu", pinned=device.is_cuda)
                    for _ in range(2)
                ]
            except RuntimeError:
                _staging[key] = None
        return _staging[key]
