"""High-poly → low-poly baking: `bake(high, low, config) -> MapSet`.

For every texel of the low mesh's UV atlas (and each of its N×N stratified sub-samples) the
baker finds the low surface point and its smoothed (averaged) normal, searches the high mesh along
that normal in both directions within a front and a rear distance (or from a cage point towards
the low point), and records the high mesh's normal at the hit — in object space and in the low
mesh's MikkTSpace frame — and the signed distance along the normal. Sub-samples are averaged as
decoded unit vectors and renormalised. Texels whose rays all miss are marked, never hidden.

The work runs as a short wavefront of kernels per chunk of the image (`kernels.bake` says what
each does): locate every sub-sample in the UV atlas (the rasteriser's rules, bit for bit), trace
— one ray per thread in the common case, shaped like a bare ray query — then reduce each texel's
samples, and give the few texels whose samples found nothing a second chance (nudged retries,
the closest-point fallback). Threads go over the atlas in 8×8 tiles so the rays of a GPU warp are
neighbours (coherent BVH traversal). Statistics, masks and dilation run on the device too, and
each map crosses to the host once. Chunks bound the per-sample buffers' memory and report
progress (on the CPU a thread pool runs them, since Warp CPU launches release the GIL); the
result is the same bytes whatever the chunking.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import warp as wp

from ..config import BakeConfig
from ..geometry.atlas import UVRasterizer, ensure_uvs
from ..geometry.mesh import Mesh
from ..geometry.tangents import compute_tangents
from ..kernels import bake as bake_kernels
from ..kernels import raster
from ..runtime.device import build_mesh, resolve_device
from ..runtime.launch import cpu_workers
from ..runtime.transfer import download, upload, upload_many
from ..types import (
    BakePolicy,
    BakePolicyId,
    GreenConvention,
    HighNormals,
    InputError,
    TangentBasis,
    kernel_id,
)
from .dilation import Dilation

# (constructor, leaf size) of the high mesh's BVH on CPU / CUDA. On an H100 (docs/benchmarks/history.md, BVH
# table) LBVH builds in 5 ms (1M triangles) / 70 ms (10M) against 30-115 ms / 0.36-1.25 s for
# cuBQL and 0.4-6.4 s for SAH (a host build); cuBQL and SAH trees trace baking rays 15-38 %
# faster, which pays for the longer build only beyond ~2G rays (1M) / ~10G rays (10M).
DEFAULT_BVH = {False: ("sah", 4), True: ("lbvh", 1)}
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
# Default search distances, as a fraction of the low mesh's bounding-box diagonal.
DEFAULT_DISTANCE_FRACTION = 0.02


@dataclass(eq=False)
class MapSet:
    """The result of a bake. Images are (H, W[, C]) float32, row 0 at the top.

    Attributes:
        normal_tangent: unit tangent-space normals (OpenGL green; encoding applies `green`).
        normal_object: unit object-space normals.
        height: signed distance from the low surface along its smoothed normal, mesh units.
        coverage: (H, W) uint8 texel-map mask: 0 empty, 1 inside a face, 2 chart-border texel.
        miss: (H, W) bool, covered texels whose rays all missed (and had no fallback).
        fallback: (H, W) bool, texels that used the closest-point fallback.
        horizon: (H, W, K) horizon elevation angles in radians (K directions) or None.
        info: settings, ranges, statistics and timings (the JSON sidecar).
        unwrapped_low: the low mesh with the UV atlas the maps were baked in, when the bake made
            that atlas (`auto_uv`); None when the low mesh brought its own UVs.
    """

    normal_tangent: np.ndarray | None
    normal_object: np.ndarray | None
    height: np.ndarray | None
    coverage: np.ndarray
    miss: np.ndarray
    fallback: np.ndarray
    horizon: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    unwrapped_low: Mesh | None = None


ProgressCallback = Callable[[int, int], None]


def bake(
    high: Mesh,
    low: Mesh,
    config: BakeConfig | None = None,
    *,
    cage: Mesh | None = None,
    progress: ProgressCallback | None = None,
) -> MapSet:
    """Bake `high` onto the UV atlas of `low` (see the module docstring).

    Args:
        cage: optional cage mesh with the low mesh's topology; rays go from the cage point
            towards the low point.
        progress: called as progress(rows_done, rows_total) from the calling thread.

    Raises:
        InputError: a bad setting, a low mesh without UVs (and no auto_uv), a cage of another
            topology, or an image too large for the device's memory.
    """
    config = config or BakeConfig()  # validated when it was made
    t_start = time.perf_counter()
    low, atlas_info = ensure_uvs(low, auto_uv=config.auto_uv, resolution=config.size)
    width, height = config.size, config.height or config.size
    front, rear = _search_distances(low, config)
    maps = _check_config(config, cage, low)
    dev = resolve_device(config.device)
    _check_memory(width, height, config.samples, dev)
    # Compile (or load from the kernel cache) before the clock starts: throughput numbers should
    # describe tracing, not the one-off JIT.
    t_compile = time.perf_counter()
    for module in (raster, bake_kernels):
        wp.load_module(module, device=dev)
    t_compile = time.perf_counter() - t_compile
    t_start = time.perf_counter()

    low_arrays = _low_arrays(low, cage, config, dev)
    high_bvh = high_mesh_bvh(high, config, dev)
    high_normals = _high_normals(high, config.high_normals)
    high_normals_wp = upload(high_normals.reshape(-1, 3), wp.vec3, dev)
    wp.synchronize_device(dev)
    t_inputs = time.perf_counter()

    out = {
        "normal_os": wp.empty((height, width), dtype=wp.vec3, device=dev),
        "normal_ts": wp.empty((height, width), dtype=wp.vec3, device=dev),
        "height": wp.empty((height, width), dtype=float, device=dev),
        "coverage": wp.empty((height, width), dtype=wp.uint8, device=dev),
        "status": wp.empty((height, width), dtype=wp.uint8, device=dev),
        "rays": wp.empty((height, width), dtype=wp.int32, device=dev),
        "texel_size": wp.empty((height, width), dtype=float, device=dev),
    }
    low_arrays["texel_size"] = wp.array(_face_texel_size(low, width, height), dtype=float, device=dev)
    uv_layout = UVRasterizer(low, width, height, config.samples, dev)
    cage_wp = low_arrays["cage"]
    use_cage = int(cage is not None)
    policy = kernel_id(BakePolicyId, BakePolicy(config.policy))
    reject_back = int(config.ignore_backfaces)

    fast_path = _one_ray_per_thread(config, cage)
    tile = int(bake_kernels.TILE)
    tiles_x = -(-width // tile)
    tile_rows = -(-height // tile)
    n_samples = config.samples**2
    chunk_tiles, threads = _chunking(config, tile_rows, tiles_x * tile * tile * n_samples, dev)
    chunks = [(r, min(chunk_tiles, tile_rows - r)) for r in range(0, tile_rows, chunk_tiles)]
    chunk_texels = chunk_tiles * tiles_x * tile * tile
    stages = _StageTimer(dev)
    order = bake_kernels.SampleOrder()
    order.lanes = SAMPLE_LANES
    order.morton = int(SAMPLE_MORTON)
    sources = normal_sources(low_arrays, high_bvh, high_normals_wp, config.high_normals == HighNormals.FACE)
    images = texel_images(out)

    launches = _ChunkLaunches(
        dev=dev,
        out=out,
        images=images,
        low_arrays=low_arrays,
        uv_layout=uv_layout,
        high_bvh_id=high_bvh.id,
        sources=sources,
        cage_wp=cage_wp,
        use_cage=use_cage,
        along_normal=int(cage is None),
        policy=policy,
        reject_back=reject_back,
        closest_if_miss=int(config.closest_if_miss),
        front=float(front),
        rear=float(rear),
        fast_path=fast_path,
        samples=config.samples,
        n_samples=n_samples,
        width=width,
        height=height,
        tile=tile,
        tiles_x=tiles_x,
        chunk_texels=chunk_texels,
        order=order,
        stages=stages,
    )
    pooled = threads > 1 and len(chunks) > 1  # CPU worker threads allocate their own buffers
    if not pooled:
        # Allocated before the texel kernels' clock starts, as the bare-ray benchmark's buffers
        # are: a CUDA memory pool hands its unused reserve back at every synchronisation (Warp
        # keeps CUDA's default release threshold, 0), so these ~1 GB come from the driver anew.
        launches.preallocate()
    t_texels = time.perf_counter()
    _run_chunks(launches, chunks, pooled, threads, progress)
    wp.synchronize_device(dev)
    stages.collect()
    t_trace = time.perf_counter()
    t_texels = t_trace - t_texels

    result, rays = _finish(out, config, maps, front, rear, width, height, dev)
    result.info["warnings"] = bake_warnings(result.info)
    if atlas_info.source == "xatlas":
        result.unwrapped_low = low
    t_end = time.perf_counter()
    seconds = {
        "total": t_end - t_start,
        "inputs": t_inputs - t_start,
        "texels": t_texels,
        "trace": t_trace - t_start,
        "finish": t_end - t_trace,
        "compile": t_compile,
    }
    result.info.update(
        _report(
            config,
            front,
            rear,
            maps,
            cage,
            low,
            atlas_info,
            high,
            high_bvh,
            dev,
            rays,
            stages,
            len(chunks),
            threads,
            seconds,
        )
    )
    return result


@dataclass
class _ChunkLaunches:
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
    stages: _StageTimer
    local: threading.local = field(default_factory=threading.local)

    def preallocate(self) -> None:
        """The calling thread's sample buffers, allocated now (before the clock starts)."""
        self.local.buffers = _sample_buffers(self.chunk_texels, self.n_samples, not self.fast_path, self.dev)

    def run(self, chunk: tuple[int, int]) -> int:
        """Locate, trace, reduce and repair one chunk of tile rows; returns the image rows done."""
        tile_row0, n_tile_rows = chunk
        texels = n_tile_rows * self.tiles_x * self.tile * self.tile
        buffers = getattr(self.local, "buffers", None)
        if buffers is None:
            buffers = self.local.buffers = _sample_buffers(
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
        return min(self.height, (tile_row0 + n_tile_rows) * self.tile) - tile_row0 * self.tile


def _run_chunks(launches: _ChunkLaunches, chunks, pooled: bool, threads: int, progress) -> None:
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
            done += _wait_for_chunk(*in_flight)
            if progress:
                progress(done, height)
        in_flight = (marker, rows)
    done += _wait_for_chunk(*in_flight)
    if progress:
        progress(done, height)


def _report(
    config,
    front,
    rear,
    maps,
    cage,
    low,
    atlas_info,
    high,
    high_bvh,
    dev,
    rays,
    stages,
    n_chunks,
    threads,
    seconds,
) -> dict:
    """What `MapSet.info` (bake.json) records of a bake beside its maps: the settings as used, the
    meshes, the device, the rays, the timings (`seconds`) and how the work was split."""
    return {
        "settings": _settings(config, front, rear, maps, cage is not None),
        "low": {
            "name": low.name,
            "triangles": low.n_faces,
            "uv_charts": atlas_info.n_charts,
            "uv_source": atlas_info.source,
        },
        "high": {
            "name": high.name,
            "triangles": high.n_faces,
            "normals": _high_normals_used(config, high),
        },
        "device": str(dev.alias),
        "device_name": dev.name,
        "rays_cast": rays,
        "seconds": seconds,
        "mrays_per_second": rays / max(seconds["texels"], 1e-9) / 1e6,
        "bvh": {"constructor": high_bvh.constructor_name, "leaf_size": high_bvh.leaf_size},
        "kernel_seconds": stages.seconds(),
        "chunks": n_chunks,
        "threads": threads,
    }


def _high_normals_used(config: BakeConfig, high: Mesh) -> str:
    """Which high-mesh normals the normal maps carry: "file", "smooth" or "face"."""
    if config.high_normals == HighNormals.AUTO and high.has_normals:
        return "file"
    return HighNormals.FACE.value if config.high_normals == HighNormals.FACE else HighNormals.SMOOTH.value


def high_mesh_bvh(high: Mesh, config: BakeConfig, device) -> wp.Mesh:
    """The high mesh on `device` as a `wp.Mesh` with the BVH the bake traces (float32 points,
    config.bvh_constructor / bvh_leaf_size, else `DEFAULT_BVH` for the device kind). The returned
    mesh also carries `constructor_name` (the builder actually used) and `leaf_size` for reports.

    Raises:
        InputError: bad BVH options, or a BVH this Warp build cannot make.
    """
    dev = resolve_device(device)
    constructor = config.bvh_constructor or DEFAULT_BVH[dev.is_cuda][0]
    leaf = DEFAULT_BVH[dev.is_cuda][1] if config.bvh_leaf_size is None else config.bvh_leaf_size
    points, indices = upload_many([(high.positions, wp.vec3), (high.faces.reshape(-1), wp.int32)], dev)
    mesh, mesh.constructor_name = build_mesh(points, indices, constructor=constructor, leaf_size=leaf)
    mesh.leaf_size = leaf
    return mesh


# ----------------------------------------------------------------------------- checks
def _search_distances(low: Mesh, config: BakeConfig) -> tuple[float, float]:
    default = DEFAULT_DISTANCE_FRACTION * low.diagonal()
    front = default if config.front is None else config.front
    rear = default if config.rear is None else config.rear
    for name, value in (("front", front), ("rear", rear)):
        if not np.isfinite(value) or value <= 0:
            raise InputError(f"search distance {name} must be > 0 mesh units, got {value}")
    return float(front), float(rear)


def _check_config(config: BakeConfig, cage: Mesh | None, low: Mesh) -> tuple[str, ...]:
    """The maps to bake, each once; raises InputError for a cage of another topology (the
    config itself was checked when it was made)."""
    maps = tuple(dict.fromkeys(config.maps))
    if cage is not None and (cage.n_faces != low.n_faces or not np.array_equal(cage.faces, low.faces)):
        raise InputError(
            f"cage {cage.name!r} must have the low mesh's topology: {cage.n_faces} triangles / "
            f"{cage.n_vertices} vertices vs {low.n_faces} / {low.n_vertices}, and the same faces"
        )
    return maps


def estimate_memory(width: int, height: int, samples: int = 1, device_is_cuda: bool = True) -> int:
    """Bytes of device memory a bake needs: the images, their dilated copies, and one chunk's
    per-sample buffers (bounded by the chunk budget)."""
    per_texel = 3 * 4 + 3 * 4 + 4 + 1 + 1 + 4 + 4  # normals, height, coverage, status, rays, size
    padded = 3 * 4 + 3 * 4 + 4 + 4 + 4  # dilated copies and the jump-flood seeds
    budget = CHUNK_BYTES_CUDA if device_is_cuda else CHUNK_BYTES_CPU
    chunk = min(budget, 8 * -(-width // 8) * 8 * samples * samples * SAMPLE_BYTES * max(1, -(-height // 8)))
    return width * height * (per_texel + padded) + chunk


def _check_memory(width: int, height: int, samples: int, dev) -> None:
    need = estimate_memory(width, height, samples, dev.is_cuda)
    host_need = width * height * 4 * 8  # the host copies of every map
    if dev.is_cuda:
        free = dev.free_memory
        if need > free:
            raise InputError(
                f"a {width}×{height} bake needs about {need / 2**30:.1f} GiB on {dev.alias}, "
                f"which has {free / 2**30:.1f} GiB free"
            )
        need = 0
    available = _available_host_memory()
    if available is not None and need + host_need > available:
        raise InputError(
            f"a {width}×{height} bake needs about {(need + host_need) / 2**30:.1f} GiB of memory, "
            f"this machine has {available / 2**30:.1f} GiB available"
        )


def _available_host_memory() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
        return None


def _chunking(config: BakeConfig, tile_rows: int, samples_per_tile_row: int, dev) -> tuple[int, int]:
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


def _wait_for_chunk(marker: wp.Event | None, rows: int) -> int:
    """Wait until the device reaches `marker` (None: nothing to wait for); returns `rows`."""
    if marker is not None:
        wp.synchronize_event(marker)
    return rows


class _StageTimer:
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


def _one_ray_per_thread(config: BakeConfig, cage: Mesh | None) -> bool:
    """The common case — nearest hit along the normal, no cage, no back-face rejection — traces
    one ray per thread (`kernels.bake.trace_rays_kernel`); every other search runs per sample."""
    return cage is None and config.policy == BakePolicy.NEAREST and not config.ignore_backfaces


def _sample_buffers(texels: int, n_samples: int, per_sample_searches: bool, dev) -> dict[str, wp.array]:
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


# ------------------------------------------------------------------------------ inputs
def _low_arrays(low: Mesh, cage: Mesh | None, config: BakeConfig, dev) -> dict[str, wp.array]:
    """Per-corner device arrays of the low mesh (flattened 3·face + corner)."""
    tangents = compute_tangents(low, config.tangent_basis)

    def corner(a: np.ndarray, dtype) -> wp.array:
        return wp.array(
            np.ascontiguousarray(a.reshape(low.n_faces * 3, -1), dtype=np.float32), dtype=dtype, device=dev
        )

    cage_pos = cage.corner_positions() if cage is not None else np.zeros((1, 3, 3))
    return {
        "positions": corner(low.corner_positions(), wp.vec3),
        # rays follow the averaged normal so hard edges of the low mesh leave no gaps …
        "ray_normals": corner(low.smooth_corner_normals(), wp.vec3),
        # … while the tangent frame is the one the shader will use (file normals if any)
        "frame_normals": corner(low.shading_normals(), wp.vec3),
        "tangents": corner(tangents, wp.vec4),
        "cage": wp.array(cage_pos.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=dev),
    }


def _face_texel_size(low: Mesh, width: int, height: int) -> np.ndarray:
    """(F,) float32 world size of one texel on each face: sqrt(3-D area / texel area in UV)."""
    texels = np.abs(low.uv_signed_areas()) * width * height
    size = np.sqrt(np.divide(low.face_areas(), texels, out=np.zeros(low.n_faces), where=texels > 0))
    return size.astype(np.float32)


def _high_normals(high: Mesh, source: str) -> np.ndarray:
    if source == "auto":
        return high.shading_normals()
    if source == "smooth":
        return high.smooth_corner_normals()
    return np.repeat(high.face_normals()[:, None, :], 3, axis=1)


# ------------------------------------------------------------------------------ outputs
MISS_WARNING_PERCENT = 1.0  # a bake missing more of its covered texels than this is suspect


def bake_warnings(info: dict) -> list[str]:
    """What a finished bake's statistics (`MapSet.info`) say is probably wrong, as sentences
    for the user: no texel covered, every ray missed, or many covered texels missed."""
    if info["coverage_percent"] == 0.0:
        return ["the low mesh's UVs cover no texel: are they outside [0, 1]² or degenerate?"]
    miss = info["miss_percent"]
    if miss == 100.0:
        return [
            "every ray missed the high mesh: do the two meshes overlap (same units and "
            "placement)? Otherwise widen the search distances (front/rear)"
        ]
    if miss > MISS_WARNING_PERCENT:
        return [
            f"{miss:.1f}% of covered texels missed the high mesh (marked in the miss map): widen "
            "the search distances (front/rear), give a cage, or fill them with closest_if_miss"
        ]
    return []


def _finish(out, config, maps, front, rear, width, height, dev) -> tuple[MapSet, int]:
    """Statistics, masks and padding on the device, then one copy of each requested map to
    the host. Returns the MapSet and the number of rays cast."""
    counts = wp.empty((height, 4), dtype=wp.int64, device=dev)
    h_range = wp.empty((height, 2), dtype=float, device=dev)
    wp.launch(
        bake_kernels.bake_statistics_kernel,
        dim=height,
        inputs=[out["height"], out["coverage"], out["status"], out["rays"]],
        outputs=[counts, h_range],
        device=dev,
    )
    dilation = Dilation(out["coverage"], config.padding, device=dev) if config.padding != 0 else None

    def pad(a: wp.array) -> wp.array:
        return dilation.apply_array(a) if dilation is not None else a

    padded = {
        "normal_ts": pad(out["normal_ts"]) if "normal_tangent" in maps else None,
        "normal_os": pad(out["normal_os"]) if "normal_object" in maps else None,
        "height": pad(out["height"]) if ("height" in maps or "horizon" in maps) else None,
    }
    wp.synchronize_device(dev)
    t_device = time.perf_counter()
    host = {k: (download(v) if v is not None else None) for k, v in padded.items()}
    normal_ts, normal_os, height_map = host["normal_ts"], host["normal_os"], host["height"]
    coverage = download(out["coverage"])
    status = download(out["status"])
    t_download = time.perf_counter() - t_device
    miss = status == bake_kernels.STATUS_MISS
    fallback = status == bake_kernels.STATUS_FALLBACK
    covered_n, miss_n, fallback_n, rays = (int(v) for v in counts.numpy().sum(axis=0, dtype=np.int64))
    ranges = h_range.numpy()
    found = covered_n - miss_n > 0
    n_cov = max(covered_n, 1)
    info = {
        "width": width,
        "height": height,
        "samples_per_texel": config.samples**2,
        "coverage_percent": 100.0 * covered_n / (width * height),
        "miss_percent": 100.0 * miss_n / n_cov,
        "fallback_percent": 100.0 * fallback_n / n_cov,
        "height_range": [float(ranges[:, 0].min()), float(ranges[:, 1].max())] if found else [0.0, 0.0],
        "search": {"front": front, "rear": rear},
        "download_seconds": t_download,
    }
    horizon = None
    if "horizon" in maps:
        horizon = _horizon(height_map, out["texel_size"], out["coverage"], covered_n > 0, config, dev)
    result = MapSet(
        normal_tangent=normal_ts,
        normal_object=normal_os,
        height=height_map if "height" in maps else None,
        coverage=coverage,
        miss=miss,
        fallback=fallback,
        horizon=horizon,
        info=info,
    )
    return result, rays


def _horizon(
    height_map: np.ndarray,
    texel_size: wp.array,
    coverage: wp.array,
    any_covered: bool,
    config: BakeConfig,
    dev,
):
    """Horizon angles of the (padded) baked height field, with each texel's own world size.
    Texels far outside every chart borrow the nearest chart's texel size."""
    from .horizon import horizon_map

    size = (
        Dilation(coverage, None, device=dev).apply_array(texel_size) if any_covered else texel_size
    ).numpy()
    size = np.where(size > 0, size, size[size > 0].mean() if (size > 0).any() else 1.0)
    return horizon_map(
        height_map,
        size,
        directions=config.horizon_directions,
        max_distance=config.horizon_distance,
        border="clamp",
        device=dev,
    )


def _settings(config: BakeConfig, front: float, rear: float, maps, has_cage: bool) -> dict:
    settings = asdict(config)
    settings.update(
        front=front,
        rear=rear,
        maps=list(maps),
        cage=has_cage,
        green=GreenConvention(config.green).value,
        tangent_basis=TangentBasis(config.tangent_basis).value,
    )
    return settings
