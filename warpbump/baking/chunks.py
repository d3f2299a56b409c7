"""The bake's wavefront, one chunk of tile rows at a time (the host side of `kernels.bake`):
locate every sub-sample in the UV atlas, trace its rays, reduce each texel's samples, repair the
texels with misses, and cast the occlusion rays when an occlusion map is asked for.
`ChunkLaunches.run` makes a chunk's four (or five) launches; `run_chunks` schedules
the chunks (CPU worker threads, or one CUDA stream kept busy). The block sizes and the sample
layout are tuned on an H100 (docs/benchmarks/history.md); results do not depend on them, and
the benchmark's sweeps set them here (`scripts/bench_all.py`)."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import warp as wp

from ..config import BakeConfig
from ..geometry.atlas import UVRasterizer
from ..kernels import bake as bake_kernels
from ..kernels import raster
from ..runtime.launch import cpu_workers

# CUDA threads per block of the tracing kernel: on an H100 both the baker's tracing kernel and the
# bare ray kernel ran 10-12 % faster at 64 than at 256 (docs/benchmarks/history.md, block sizes; 512 does
# not compile: Warp's BVH stacks need more than 48 KiB of shared memory per block).
TRACE_BLOCK_DIM = 64
# CUDA threads per block of the per-texel kernels (locate, reduce). Locating needs ~136 registers
# and a BVH stack per thread, so an SM holds few threads of it; small blocks keep a block's slow
# texels (many faces, borders) from holding up the rest: locate ran in 7.2 ms at 64 against
# 13.5 ms at 256 (docs/benchmarks/history.md, block sizes).
TEXEL_BLOCK_DIM = 64
# Layout of a chunk's texels and samples (`kernels.bake.SampleOrder`): (texels whose samples
# are interleaved, Morton order inside a tile). See docs/benchmarks/history.md (bake layouts).
SAMPLE_LANES = 4
SAMPLE_MORTON = True
# The per-sample buffers: bytes per sample (face, barycentrics, two ray slots of face,
# barycentrics and distance, a ray count) and the budget of one chunk.
SAMPLE_BYTES = 4 + 8 + 2 * (4 + 8 + 4) + 4
CHUNK_BYTES_CUDA = 1 << 30
CHUNK_BYTES_CPU = 1 << 26


@dataclass
class ChunkLaunches:
    """What the four launches of every chunk read, set up once per bake (`bake`): the output
    images, the low mesh's arrays and UV layout, the high BVH, the search settings and the
    per-thread sample buffers (CPU worker threads allocate their own)."""

    dev: wp.context.Device
    out: dict[str, wp.array]
    images: Any  # kernels.bake texel images over `out`
    low_arrays: dict
    uv_layout: UVRasterizer
    high_bvh_id: int
    sources: Any  # kernels.bake normal sources (low frames, high normals)
    cage_wp: wp.array
    use_cage: int
    along_normal: int  # 1 without a cage: the repair pass may search along the normal again
    policy: int
    reject_back: int
    closest_if_miss: int
    front: float
    rear: float
    fast_path: bool
    samples: int
    n_samples: int
    width: int
    height: int
    tile: int
    tiles_x: int
    chunk_texels: int
    order: bake_kernels.SampleOrder
    stages: StageTimer
    occlusion: Any = None  # kernels.bake.OcclusionSettings (rays 0: no occlusion maps)
    occlusion_images: Any = None  # kernels.bake.OcclusionImages
    surface: Any = None  # kernels.bake.SurfaceSettings, or None: no position/curvature/… maps
    surface_images: Any = None  # kernels.bake.SurfaceImages
    local: threading.local = field(default_factory=threading.local)

    def preallocate(self) -> None:
        """The calling thread's sample buffers, allocated now (before the clock starts)."""
        self.local.buffers = sample_buffers(self.chunk_texels, self.n_samples, not self.fast_path, self.dev)

    def run(self, chunk: tuple[int, int]) -> int:
        """Locate, trace, reduce and repair one chunk of tile rows; returns the image rows done."""
        tile_row0, n_tile_rows = chunk
        texels = n_tile_rows * self.tiles_x * self.tile * self.tile
        buffers = getattr(self.local, "buffers", None)
        if buffers is None:
            buffers = self.local.buffers = sample_buffers(
                self.chunk_texels, self.n_samples, not self.fast_path, self.dev
            )
        n = texels * self.n_samples
        face, bary = buffers["face"][:n], buffers["bary"][:n]
        rays = ray_slots(*(buffers[k][: 2 * n] for k in ("ray_face", "ray_uv", "ray_t")))
        sample_rays = buffers["sample_rays"][:n] if not self.fast_path else buffers["sample_rays"]
        repair_count, repair_texels = buffers["repair_count"], buffers["repair_texels"]
        # every per-sample kernel starts from the sample's low point and ray normal
        samples_in = [face, bary, self.low_arrays["positions"], self.low_arrays["ray_normals"]]
        # the per-texel kernels read the samples' locations and rays the same way
        texel_in = [self.n_samples, tile_row0, self.order, int(not self.fast_path)]
        with self.stages.time("locate"):
            tile_faces = buffers["tile_faces"]
            wp.launch(
                bake_kernels.tile_faces_kernel,
                dim=n_tile_rows * self.tiles_x,
                inputs=[self.uv_layout.bvh_id, self.uv_layout.uvs, tile_row0, self.width, self.height],
                outputs=[tile_faces],
                device=self.dev,
                block_dim=TEXEL_BLOCK_DIM,
            )
            wp.launch(
                bake_kernels.locate_samples_kernel,
                dim=texels,
                inputs=[
                    self.uv_layout.bvh_id,
                    self.uv_layout.uvs,
                    tile_faces,
                    self.samples,
                    tile_row0,
                    self.order,
                ],
                outputs=[self.out["coverage"], face, bary],
                device=self.dev,
                block_dim=TEXEL_BLOCK_DIM,
            )
        with self.stages.time("trace"):
            if self.fast_path:
                wp.launch(
                    bake_kernels.trace_rays_kernel,
                    dim=2 * n,
                    inputs=[*samples_in, self.high_bvh_id, float(self.front), float(self.rear)],
                    outputs=[rays],
                    device=self.dev,
                    block_dim=TRACE_BLOCK_DIM,
                )
            else:
                wp.launch(
                    bake_kernels.trace_samples_kernel,
                    dim=n,
                    inputs=[
                        *samples_in,
                        self.cage_wp,
                        self.use_cage,
                        self.high_bvh_id,
                        float(self.front),
                        float(self.rear),
                        self.policy,
                        self.reject_back,
                    ],
                    outputs=[rays, sample_rays],
                    device=self.dev,
                    block_dim=TRACE_BLOCK_DIM,
                )
        with self.stages.time("reduce"):
            repair_count.zero_()
            wp.launch(
                bake_kernels.reduce_texels_kernel,
                dim=texels,
                inputs=[*texel_in, face, bary, rays, sample_rays, self.sources],
                outputs=[self.images, repair_count, repair_texels],
                device=self.dev,
                block_dim=TEXEL_BLOCK_DIM,
            )
        with self.stages.time("repair"):
            wp.launch(
                bake_kernels.repair_texels_kernel,
                dim=texels,
                inputs=[
                    *texel_in,
                    repair_count,
                    repair_texels,
                    face,
                    bary,
                    rays,
                    sample_rays,
                    self.low_arrays["positions"],
                    self.sources,
                    float(self.front),
                    float(self.rear),
                    self.policy,
                    self.reject_back,
                    self.along_normal,
                    self.closest_if_miss,
                ],
                outputs=[self.images],
                device=self.dev,
            )
        if self.occlusion is not None and self.occlusion.rays > 0:
            with self.stages.time("occlusion"):
                wp.launch(
                    bake_kernels.occlusion_texels_kernel,
                    dim=texels,
                    inputs=[*texel_in[:3], face, bary, rays, self.sources, self.occlusion],
                    outputs=[self.images, self.occlusion_images],
                    device=self.dev,
                    block_dim=TEXEL_BLOCK_DIM,
                )
        if self.surface is not None:
            with self.stages.time("surface"):
                wp.launch(
                    bake_kernels.surface_texels_kernel,
                    dim=texels,
                    inputs=[*texel_in[:3], face, rays, self.sources, self.surface],
                    outputs=[self.images, self.surface_images],
                    device=self.dev,
                    block_dim=TEXEL_BLOCK_DIM,
                )
        return min(self.height, (tile_row0 + n_tile_rows) * self.tile) - tile_row0 * self.tile


def run_chunks(launches: ChunkLaunches, chunks, pooled: bool, threads: int, progress) -> None:
    """Every chunk, from a pool of CPU worker threads or, on one thread, one queued ahead of the
    wait for the previous one (so a CUDA device never idles while the host reports progress)."""
    done, height = 0, launches.height
    if pooled:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            for rows in pool.map(launches.run, chunks):
                done += rows
                if progress:
                    progress(done, height)
        return
    in_flight = None  # (event at the end of the last queued chunk, its rows)
    for chunk in chunks:
        rows = launches.run(chunk)
        marker = wp.get_stream(launches.dev).record_event() if launches.dev.is_cuda else None
        if in_flight is not None:
            done += wait_for_chunk(*in_flight)
            if progress:
                progress(done, height)
        in_flight = (marker, rows)
    done += wait_for_chunk(*in_flight)
    if progress:
        progress(done, height)


def chunking(config: BakeConfig, tile_rows: int, samples_per_tile_row: int, dev) -> tuple[int, int]:
    """Tile rows per chunk and worker threads. A chunk's per-sample buffers stay within a
    memory budget (SAMPLE_BYTES per sample); on the CPU there are also enough chunks to keep
    every core busy and report progress."""
    tile = int(bake_kernels.TILE)
    threads = cpu_workers(dev, config.threads)
    if config.chunk_rows is not None:
        return min(max(1, -(-int(config.chunk_rows) // tile)), tile_rows), threads
    budget = CHUNK_BYTES_CUDA if dev.is_cuda else CHUNK_BYTES_CPU
    rows = max(1, min(tile_rows, budget // (samples_per_tile_row * SAMPLE_BYTES)))
    if dev.is_cuda:
        rows = min(rows, max(1, -(-tile_rows // 4)))  # a few chunks: progress, bounded memory
    else:
        rows = min(rows, max(1, -(-tile_rows // (8 * threads))))
    return int(rows), threads


def wait_for_chunk(marker: wp.Event | None, rows: int) -> int:
    """Wait until the device reaches `marker` (None: nothing to wait for); returns `rows`."""
    if marker is not None:
        wp.synchronize_event(marker)
    return rows


class StageTimer:
    """Device seconds per bake kernel, summed over chunks (CUDA events on a GPU; wall time of the
    synchronous launches on the CPU, summed over worker threads)."""

    def __init__(self, dev):
        self.dev = dev
        self.totals: dict[str, float] = {}
        self._lock = threading.Lock()
        self._pending: list[tuple[str, wp.Event, wp.Event]] = []

    @contextmanager
    def time(self, name: str):
        if self.dev.is_cuda:
            start = wp.Event(self.dev, enable_timing=True)
            end = wp.Event(self.dev, enable_timing=True)
            stream = wp.get_stream(self.dev)
            stream.record_event(start)
            yield
            stream.record_event(end)
            self._pending.append((name, start, end))
            return
        t = time.perf_counter()
        yield
        self._add(name, time.perf_counter() - t)

    def collect(self) -> None:
        """Add up the CUDA events recorded so far (call once the device is synchronised)."""
        for name, start, end in self._pending:
            self._add(name, wp.get_event_elapsed_time(start, end) / 1000.0)
        self._pending.clear()

    def _add(self, name: str, seconds: float) -> None:
        with self._lock:
            self.totals[name] = self.totals.get(name, 0.0) + seconds

    def seconds(self) -> dict[str, float]:
        return dict(self.totals)


def sample_buffers(texels: int, n_samples: int, per_sample_searches: bool, dev) -> dict[str, wp.array]:
    """Buffers of one chunk of `texels` texels (see `kernels.bake`): each sample's location, its
    two ray slots, (for the per-sample searches) its ray count, and the repair queue."""
    n = texels * n_samples
    return {
        "face": wp.empty(n, dtype=wp.int32, device=dev),
        "bary": wp.empty(n, dtype=wp.vec2f, device=dev),
        "ray_face": wp.empty(2 * n, dtype=wp.int32, device=dev),
        "ray_uv": wp.empty(2 * n, dtype=wp.vec2f, device=dev),
        "ray_t": wp.empty(2 * n, dtype=float, device=dev),
        "sample_rays": wp.empty(n if per_sample_searches else 1, dtype=wp.int32, device=dev),
        "repair_count": wp.zeros(1, dtype=wp.int32, device=dev),
        "repair_texels": wp.empty(texels, dtype=wp.int32, device=dev),
        "tile_faces": tile_faces_buffer(texels, dev),
    }


def tile_faces_buffer(texels: int, dev) -> wp.array:
    """The per-tile UV face lists of a chunk of `texels` texels (`kernels.bake.tile_faces_kernel`)."""
    tiles = texels // int(bake_kernels.TILE_TEXELS)
    return wp.empty((tiles, 1 + int(raster.TILE_FACE_CAPACITY)), dtype=wp.int32, device=dev)


def ray_slots(face: wp.array, uv: wp.array, t: wp.array) -> bake_kernels.RaySlots:
    """`kernels.bake.RaySlots` over the given (2N,) face, barycentric and distance arrays."""
    slots = bake_kernels.RaySlots()
    slots.face, slots.uv, slots.t = face, uv, t
    return slots


def normal_sources(
    low_arrays: dict[str, wp.array], high_bvh: wp.Mesh, high_normals: wp.array, face_normals: bool
) -> bake_kernels.NormalSources:
    """`kernels.bake.NormalSources` from `_low_arrays` (with "texel_size"), the high mesh's BVH
    and its per-corner normals."""
    src = bake_kernels.NormalSources()
    src.ray_normals = low_arrays["ray_normals"]
    src.gap_normals = low_arrays["gap_normals"]
    src.use_gap_normals = int(low_arrays["gap_normals"] is not low_arrays["ray_normals"])
    src.frame_normals = low_arrays["frame_normals"]
    src.low_tangents = low_arrays["tangents"]
    src.high = high_bvh.id
    src.high_normals = high_normals
    src.face_normals = int(face_normals)
    src.face_texel_size = low_arrays["texel_size"]
    return src


def texel_images(out: dict[str, wp.array]) -> bake_kernels.TexelImages:
    """`kernels.bake.TexelImages` over the bake's (H, W) output images."""
    images = bake_kernels.TexelImages()
    for name in ("normal_os", "normal_ts", "height", "status", "rays", "texel_size"):
        setattr(images, name, out[name])
    return images
