"""How host code spreads a launch over the CPU cores: Warp runs a CPU launch on one thread but
releases the GIL, so chunks launched from a thread pool use every core."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import warp as wp


def cpu_workers(device, requested: int | None = None) -> int:
    """How many host threads drive CPU launches: `requested`, else every core; 1 on CUDA (one
    launch covers the whole grid there). The one worker policy of the bake, the renderer, the
    horizon map and the self-intersection search."""
    if device.is_cuda:
        return 1
    return int(requested or os.cpu_count() or 1)


def launch_in_row_chunks(device: wp.context.Device, n_rows: int, launch: Callable[[int, int], None]) -> None:
    """Run ``launch(row0, rows)`` over rows 0 … n_rows − 1: once on CUDA; on the CPU in chunks of
    about n_rows / (4 · cores) rows from a thread pool, because Warp runs a CPU launch on one
    thread but releases the GIL. The kernel must write only its own rows, so the result does
    not depend on the split."""
    if device.is_cuda or n_rows <= 1:
        launch(0, n_rows)
        return
    workers = cpu_workers(device)
    chunk = max(1, -(-n_rows // (4 * workers)))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(lambda row0: launch(row0, min(chunk, n_rows - row0)), range(0, n_rows, chunk)))
