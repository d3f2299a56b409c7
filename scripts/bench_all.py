"""Every hot path of warpbump on one device, in one invocation: bake, shade, self-intersection
check and BVH builds, with procedural inputs (no downloads) and only warp + numpy needed.

    python scripts/bench_all.py --device cuda:0 --out bench-out      # the full set (GPU)
    python scripts/bench_all.py --quick                              # small inputs (CPU smoke)
    python scripts/bench_all.py --device cuda:0 --only bake shade    # some sections
    python scripts/bench_all.py --device cuda:0 --no-tuning          # no block/layout sweeps

What is measured (every number after a warm-up, so kernel compilation is excluded; best of
`--repeat` runs; wall-clock seconds with the device synchronised):

* bake — a 960-triangle UV sphere (the low mesh) baked from `procedural.bumpy_sphere` high meshes
  of ~1M and ~10M triangles at 4096² texels × 4 and × 16 sub-samples, nearest-hit policy (two
  rays per sample), front = rear = 0.06. "end to end" is `bake()` from host meshes to host maps
  (uploads, BVH build, tracing, statistics, dilation, copies back). "texel kernel" is the device
  time of the per-texel work alone (UV location of every sub-sample, two rays, normal frames,
  averaging). "bare rays" casts the same rays — every valid sub-sample's origin ± its smoothed
  normal, same distances, the baker's ray order — through a kernel that does nothing but one
  `wp.mesh_query_ray` per thread, on the same BVH: the engine's ceiling.
* shade — 1920×1080, one sample per pixel, every mode, the brick scene of `bench_shade` (2×2
  plane, 512² height field, camera at 30°): ms/frame of the render kernel and Mpixels/s.
* intersect — `check_self_intersections` of the ~1M / ~10M bumpy spheres against their
  undisplaced spheres (FLIPPED test on): whole call and its phases, triangles/s, with the
  device's default pair search and then the other one.
* bvh — `wp.Mesh` builds of the high meshes with every constructor and several leaf sizes:
  build and refit seconds, and the bare-ray throughput of the 4096² × 4 bake rays on each.
* memory — on CUDA, the memory pool's high-water mark during each measurement (reset before it
  through the CUDA driver); on CPU not measured.

Output: one JSON object per line on stdout; with --out DIR also DIR/bench_all.jsonl and
DIR/bench_all.md (the tables for docs/benchmarks/history.md).
"""

from __future__ import annotations

import argparse
import ctypes
import datetime
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import warp as wp

import warpbump.baking.chunks as chunks_module
from warpbump.baking.baker import _low_arrays, bake, high_mesh_bvh
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.geometry.atlas import UVRasterizer
from warpbump.geometry.tangents import compute_tangents
from warpbump.kernels import bake as bake_kernels
from warpbump.runtime.device import init_warp, resolve_device

wp.set_module_options({"enable_backward": False})

FRONT = REAR = 0.06
FULL = {
    "bake_size": 4096,
    "bake_grids": (2, 4),  # N of the N×N sub-samples: 4 and 16 spp
    "high_rings": (512, 1600),  # bumpy_sphere(r, 2r): 1.05M and 10.2M triangles
    "shade_size": (1920, 1080),
    "shade_height_map": 512,
    "bvh_leaves": (1, 2, 4, 8),
}
QUICK = {
    "bake_size": 64,
    "bake_grids": (1, 2),
    "high_rings": (16, 24),
    "shade_size": (96, 54),
    "shade_height_map": 64,
    "bvh_leaves": (4,),
}


# ------------------------------------------------------------------------------ kernels
@wp.func
def slot_texel(j: int, n_samples: int, lanes: int, order: wp.array(dtype=wp.int32)) -> wp.vec2i:
    """(y·W + x, s) of the baker's sample slot j (`kernels.bake.sample_slot`; texel −1 in the
    padding of partial tiles), order[t] being the t-th texel in the baker's tile order."""
    group = j // (lanes * n_samples)
    rest = j - group * lanes * n_samples
    s = rest // lanes
    return wp.vec2i(order[group * lanes + rest - s * lanes], s)


@wp.kernel
def valid_sample_flags(
    face: wp.array3d(dtype=wp.int32),
    lanes: int,
    order: wp.array(dtype=wp.int32),
    flags: wp.array(dtype=wp.int32),
):
    """flags[j] = 1 for the valid sub-samples, j running over the baker's sample slots."""
    j = wp.tid()
    ts = slot_texel(j, face.shape[2], lanes, order)
    width = face.shape[1]
    valid = 0
    if ts[0] >= 0:
        valid = wp.where(face[ts[0] // width, ts[0] % width, ts[1]] >= 0, 1, 0)
    flags[j] = valid


@wp.kernel
def sample_rays_kernel(
    face: wp.array3d(dtype=wp.int32),
    bary: wp.array3d(dtype=wp.vec2f),
    lanes: int,
    order: wp.array(dtype=wp.int32),
    offsets: wp.array(dtype=wp.int32),
    flags: wp.array(dtype=wp.int32),
    positions: wp.array(dtype=wp.vec3),
    ray_normals: wp.array(dtype=wp.vec3),
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
):
    """The baker's ray of each valid sub-sample: the low point and its unit smoothed normal."""
    j = wp.tid()
    if flags[j] == 0:
        return
    ts = slot_texel(j, face.shape[2], lanes, order)
    width = face.shape[1]
    y = ts[0] // width
    x = ts[0] % width
    s = ts[1]
    f = face[y, x, s]
    k = offsets[j]
    b = bary[y, x, s]
    origins[k] = bake_kernels.low_point(positions, f, b)
    directions[k] = bake_kernels.low_ray_normal(ray_normals, f, b)


@wp.kernel
def bare_rays_part_kernel(
    high: wp.uint64,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    front: float,
    rear: float,
    first: int,
    t_out: wp.array(dtype=float),
):
    """The ceiling: ray i (thread i − first) < n casts origin i along +direction (max `front`),
    ray n + i along −direction (max `rear`); one `mesh_query_ray` per thread, nothing else."""
    i = wp.tid() + first
    ray = bake_kernels.ray_of_slot(i, origins.shape[0], front, rear)
    q = wp.mesh_query_ray(high, origins[ray.k], directions[ray.k] * ray.sign, ray.max_t)
    t = float(-1.0)
    if q.result:
        t = q.t
    t_out[i] = t


# ------------------------------------------------------------------------------ helpers
class PeakMemory:
    """CUDA memory-pool high-water mark, reset through the driver before each measurement."""

    USED_MEM_HIGH = 8  # CU_MEMPOOL_ATTR_USED_MEM_HIGH

    def __init__(self, device):
        self.device = device
        self._pool = None
        self._base = 0
        if not device.is_cuda:
            return
        try:
            cuda = ctypes.CDLL("libcuda.so.1")
            handle = ctypes.c_int()
            pool = ctypes.c_void_p()
            if cuda.cuDeviceGet(ctypes.byref(handle), device.ordinal) == 0 and (
                cuda.cuDeviceGetDefaultMemPool(ctypes.byref(pool), handle) == 0
            ):
                self._cuda, self._pool = cuda, pool
        except OSError:
            pass

    def reset(self) -> None:
        """Start a measurement: the mark drops to what is in use now (inputs, other buffers)."""
        if self._pool is not None:
            zero = ctypes.c_uint64(0)
            self._cuda.cuMemPoolSetAttribute(self._pool, self.USED_MEM_HIGH, ctypes.byref(zero))
            self._base = wp.get_mempool_used_mem_current(self.device)

    def peak_mib(self) -> float | None:
        """High-water mark since `reset`, MiB, everything in use included (None where not
        measured: CPU, or no driver access to reset the mark)."""
        if self._pool is None:
            return None
        return round(wp.get_mempool_used_mem_high(self.device) / 2**20, 1)

    def added_mib(self) -> float | None:
        """How far the high-water mark rose above what was in use at `reset`, MiB."""
        if self._pool is None:
            return None
        return round((wp.get_mempool_used_mem_high(self.device) - self._base) / 2**20, 1)


def best_time(fn: Callable[[], object], device, repeat: int) -> float:
    """Best wall time of `repeat` synchronised calls after one warm-up call."""
    fn()
    wp.synchronize_device(device)
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        best = min(best, time.perf_counter() - t)
    return best


class Report:
    def __init__(self, common: dict, out_dir: str | None):
        self.common = common
        self.rows: list[dict] = []
        self._file = None
        if out_dir:
            os.makedirs(out_dir, exist_ok=True)
            self._file = open(os.path.join(out_dir, "bench_all.jsonl"), "w")

    def emit(self, **row) -> dict:
        row = {"section": row.pop("section"), **row}
        self.rows.append(row)
        line = json.dumps(row)
        print(line, flush=True)
        if self._file:
            self._file.write(line + "\n")
            self._file.flush()
        return row


def high_meshes(rings: tuple[int, ...], report: Report) -> list:
    meshes = []
    for r in rings:
        t = time.perf_counter()
        mesh = procedural.bumpy_sphere(r, 2 * r)
        report.emit(
            section="inputs",
            mesh=f"bumpy_sphere({r}, {2 * r})",
            triangles=mesh.n_faces,
            seconds=round(time.perf_counter() - t, 2),
        )
        meshes.append((r, mesh))
    return meshes


def tile_order(width: int, height: int, morton: bool) -> np.ndarray:
    """Linear texel indices y·W + x in the order the baker's threads visit them (TILE×TILE tiles
    row by row; inside a tile row by row or in Morton order: `kernels.bake.tile_texel`), −1 for
    the padding of partial tiles."""
    tile = int(bake_kernels.TILE)
    tiles_x, tiles_y = -(-width // tile), -(-height // tile)
    t = np.arange(tiles_x * tiles_y * tile * tile, dtype=np.int64)
    tile_id, local = np.divmod(t, tile * tile)
    lx, ly = local % tile, local // tile
    if morton:
        lx = (local & 1) | ((local >> 1) & 2) | ((local >> 2) & 4)
        ly = ((local >> 1) & 1) | ((local >> 2) & 2) | ((local >> 3) & 4)
    x = (tile_id % tiles_x) * tile + lx
    y = (tile_id // tiles_x) * tile + ly
    keep = (x < width) & (y < height)
    return np.where(keep, y * width + x, -1).astype(np.int32)


def bake_rays(low, high_device_mesh, size: int, grid: int, device):
    """Device arrays (origins, directions) of every valid sub-sample of a size² bake, in the
    order of the baker's sample slots (`kernels.bake.sample_slot` with the baker's current
    `SAMPLE_LANES` and `SAMPLE_MORTON`)."""
    config = BakeConfig(size=size, samples=grid, front=FRONT, rear=REAR, device=str(device))
    low_arrays = _low_arrays(low, None, compute_tangents(low, config.tangent_basis), device)
    rasterizer = UVRasterizer(low, size, size, grid, device)
    texels = rasterizer.allocate(size)
    rasterizer.rasterize_rows(0, size, texels)
    lanes = chunks_module.SAMPLE_LANES
    order = wp.array(tile_order(size, size, chunks_module.SAMPLE_MORTON), dtype=wp.int32, device=device)
    n_slots = order.shape[0] * grid * grid
    flags = wp.empty(n_slots, dtype=wp.int32, device=device)
    wp.launch(
        valid_sample_flags, dim=n_slots, inputs=[texels["face"], lanes, order], outputs=[flags], device=device
    )
    offsets = wp.empty_like(flags)
    wp.utils.array_scan(flags, offsets, inclusive=False)
    n_valid = int(offsets[-1:].numpy()[0] + flags[-1:].numpy()[0])
    origins = wp.empty(n_valid, dtype=wp.vec3, device=device)
    directions = wp.empty(n_valid, dtype=wp.vec3, device=device)
    wp.launch(
        sample_rays_kernel,
        dim=n_slots,
        inputs=[
            texels["face"],
            texels["bary"],
            lanes,
            order,
            offsets,
            flags,
            low_arrays["positions"],
            low_arrays["ray_normals"],
        ],
        outputs=[origins, directions],
        device=device,
    )
    wp.synchronize_device(device)
    return origins, directions


def bare_rays_seconds(
    mesh: wp.Mesh, origins, directions, device, repeat: int, block_dim: int | None = None
) -> float:
    """Best time of the bare-ray kernel over all the rays. On CPU the launch is split over as
    many threads as the baker uses (Warp CPU launches release the GIL); on CUDA one launch."""
    block_dim = block_dim or chunks_module.TRACE_BLOCK_DIM  # the baker's, unless a sweep says
    n_rays = 2 * origins.shape[0]
    t_out = wp.empty(n_rays, dtype=float, device=device)
    workers = 1 if device.is_cuda else (os.cpu_count() or 1)
    bounds = np.linspace(0, n_rays, workers + 1).astype(int)

    def cast_part(k: int) -> None:
        lo, hi = int(bounds[k]), int(bounds[k + 1])
        wp.launch(
            bare_rays_part_kernel,
            dim=hi - lo,
            inputs=[mesh.id, origins, directions, FRONT, REAR, lo],
            outputs=[t_out],
            device=device,
            block_dim=block_dim,
        )

    def cast() -> None:
        if workers == 1:
            cast_part(0)
            return
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(cast_part, range(workers)))

    return best_time(cast, device, repeat)


# ------------------------------------------------------------------------------ sections
def bench_bake(
    dev, highs, low, sizes, report: Report, peak: PeakMemory, repeat: int, sweep_layouts: bool, tuning: bool
) -> None:
    size = sizes["bake_size"]
    bake(highs[0][1], low, BakeConfig(size=64, samples=2, front=FRONT, rear=REAR, device=str(dev)))  # compile
    for _rings, high in highs:
        for grid in sizes["bake_grids"]:
            config = BakeConfig(size=size, samples=grid, front=FRONT, rear=REAR, device=str(dev))
            peak.reset()
            best = None
            for _ in range(repeat):
                t = time.perf_counter()
                maps = bake(high, low, config)
                wall = time.perf_counter() - t
                if best is None or wall < best[0]:
                    best = (wall, maps.info)
            wall, info = best
            mem = peak.peak_mib()
            mem_added = peak.added_mib()
            del maps
            mesh = high_mesh_bvh(high, config, dev)
            origins, directions = bake_rays(low, mesh, size, grid, dev)
            bare = bare_rays_seconds(mesh, origins, directions, dev, 3)
            bare_rays = 2 * origins.shape[0]
            if tuning and dev.is_cuda and high is highs[0][1] and grid == max(sizes["bake_grids"]):
                block_sizes(dev, high, low, config, mesh, origins, directions, report)
            if tuning and sweep_layouts and high is highs[0][1]:
                layouts(dev, high, low, config, mesh, report)
            del origins, directions
            secs = info["seconds"]
            bake_mrays = info["rays_cast"] / secs["texels"] / 1e6
            bare_mrays = bare_rays / bare / 1e6
            report.emit(
                section="bake",
                high_triangles=high.n_faces,
                texels=f"{size}x{size}",
                spp=grid * grid,
                rays=info["rays_cast"],
                bare_rays=bare_rays,
                miss_percent=round(info["miss_percent"], 4),
                seconds_end_to_end=round(wall, 4),
                seconds_inputs=round(secs["inputs"], 4),
                seconds_texel_kernel=round(secs["texels"], 4),
                seconds_finish=round(secs["finish"], 4),
                seconds_download=round(info["download_seconds"], 4),
                seconds_bare_rays=round(bare, 4),
                mrays_per_s_bake=round(bake_mrays, 1),
                mrays_per_s_bare=round(bare_mrays, 1),
                bake_percent_of_bare=round(100 * bake_mrays / bare_mrays, 1),
                kernel_seconds={k: round(v, 4) for k, v in info["kernel_seconds"].items()},
                chunks=info["chunks"],
                bvh=info["bvh"],
                peak_mib=mem,
                added_mib=mem_added,
            )


def block_sizes(dev, high, low, config, mesh, origins, directions, report: Report) -> None:
    """Texel-kernel and bare-ray times for several CUDA block sizes of the tracing kernel, then
    of the per-texel kernels (tuning rows)."""
    default = chunks_module.TRACE_BLOCK_DIM, chunks_module.TEXEL_BLOCK_DIM
    try:
        for block in (64, 128, 256, 512):
            chunks_module.TRACE_BLOCK_DIM = block
            try:
                runs = [bake(high, low, config).info for _ in range(2)]
                bare = bare_rays_seconds(mesh, origins, directions, dev, 3, block_dim=block)
            except Exception as exc:  # e.g. too much shared memory (BVH stacks) per block
                report.emit(section="bake_block_dim", block_dim=block, error=str(exc).splitlines()[0][:200])
                continue
            report.emit(
                section="bake_block_dim",
                high_triangles=high.n_faces,
                spp=config.samples**2,
                block_dim=block,
                seconds_texel_kernel=round(min(r["seconds"]["texels"] for r in runs), 4),
                seconds_trace_kernel=round(min(r["kernel_seconds"]["trace"] for r in runs), 4),
                seconds_bare_rays=round(bare, 4),
            )
        chunks_module.TRACE_BLOCK_DIM = default[0]
        for block in (64, 128, 256):
            chunks_module.TEXEL_BLOCK_DIM = block
            runs = [bake(high, low, config).info for _ in range(2)]
            best = min(runs, key=lambda r: r["seconds"]["texels"])
            report.emit(
                section="bake_texel_block_dim",
                high_triangles=high.n_faces,
                spp=config.samples**2,
                block_dim=block,
                seconds_texel_kernel=round(best["seconds"]["texels"], 4),
                kernel_seconds={k: round(v, 4) for k, v in best["kernel_seconds"].items()},
            )
    finally:
        chunks_module.TRACE_BLOCK_DIM, chunks_module.TEXEL_BLOCK_DIM = default


LAYOUTS = ((1, False), (1, True), (4, False), (4, True), (8, True), (32, False), (32, True))


def layouts(dev, high, low, config, mesh, report: Report) -> None:
    """Texel-kernel times (per kernel) and bare-ray times, both in the same ray order, for
    several sample layouts (`kernels.bake.SampleOrder`: interleaved lanes, Morton tiles)."""
    default = chunks_module.SAMPLE_LANES, chunks_module.SAMPLE_MORTON
    try:
        for lanes, morton in LAYOUTS:
            chunks_module.SAMPLE_LANES, chunks_module.SAMPLE_MORTON = lanes, morton
            runs = [bake(high, low, config).info for _ in range(2)]
            best = min(runs, key=lambda r: r["seconds"]["texels"])
            origins, directions = bake_rays(low, mesh, config.size, config.samples, dev)
            bare = bare_rays_seconds(mesh, origins, directions, dev, 3)
            n_rays = 2 * origins.shape[0]
            del origins, directions
            report.emit(
                section="bake_layout",
                high_triangles=high.n_faces,
                spp=config.samples**2,
                lanes=lanes,
                morton=morton,
                default=(lanes, morton) == default,
                seconds_texel_kernel=round(best["seconds"]["texels"], 4),
                kernel_seconds={k: round(v, 4) for k, v in best["kernel_seconds"].items()},
                seconds_bare_rays=round(bare, 4),
                bake_percent_of_bare=round(
                    100 * (best["rays_cast"] / best["seconds"]["texels"]) / (n_rays / bare), 1
                ),
            )
    finally:
        chunks_module.SAMPLE_LANES, chunks_module.SAMPLE_MORTON = default


def bench_bvh(dev, highs, low, sizes, report: Report, peak: PeakMemory, repeat: int) -> None:
    constructors = ["sah", "median", "lbvh", "cubql"]
    for _rings, high in highs:
        base = BakeConfig(size=sizes["bake_size"], samples=sizes["bake_grids"][0], front=FRONT, rear=REAR)
        origins, directions = bake_rays(low, high_mesh_bvh(high, base, dev), base.size, base.samples, dev)
        for constructor in constructors:
            for leaf in sizes["bvh_leaves"]:
                config = BakeConfig(bvh_constructor=constructor, bvh_leaf_size=leaf)
                try:
                    peak.reset()
                    # the host-side constructors take seconds on 10M triangles: time them once
                    cpu_builder = constructor in ("sah", "median")
                    if cpu_builder and high.n_faces > 4_000_000 and leaf not in (1, 4):
                        continue
                    builds = 1 if (cpu_builder and high.n_faces > 4_000_000) else repeat
                    built = []
                    build = best_time(
                        lambda h=high, c=config, b=built: b.append(high_mesh_bvh(h, c, dev)), dev, builds
                    )
                    mem = peak.peak_mib()
                    mem_added = peak.added_mib()
                    mesh = built[-1]
                    built.clear()
                    refit = best_time(mesh.refit, dev, repeat)
                    bare = bare_rays_seconds(mesh, origins, directions, dev, repeat)
                except Exception as exc:  # a constructor this build of Warp lacks: say so
                    report.emit(
                        section="bvh",
                        high_triangles=high.n_faces,
                        constructor=constructor,
                        leaf_size=leaf,
                        error=str(exc).splitlines()[0][:200],
                    )
                    continue
                report.emit(
                    section="bvh",
                    high_triangles=high.n_faces,
                    constructor=constructor,
                    leaf_size=leaf,
                    seconds_build=round(build, 4),
                    seconds_refit=round(refit, 5),
                    bare_rays=2 * origins.shape[0],
                    mrays_per_s_bare=round(2 * origins.shape[0] / bare / 1e6, 1),
                    peak_mib_build=mem,
                    added_mib_build=mem_added,
                )
                del mesh
        del origins, directions


def brick_scene(width: int, height: int, res: int, device):
    """The shading benchmark's scene: the built-in brick height field (res², scale 0.08) on a
    2×2 plane, a camera at 30° elevation filling most of a width×height frame, one directional
    light. Returns (renderer, camera, lights)."""
    from warpbump.baking.height_normals import demo_height_field
    from warpbump.config import Camera, Light
    from warpbump.shading.renderer import Renderer, SurfaceMaps

    device = None if device is None else str(device)
    maps = SurfaceMaps.from_height(
        demo_height_field(res), 0.08, 2.0 / res, mid_level=1.0, horizon_directions=8, device=device
    )
    renderer = Renderer(procedural.plane(2.0, 1), maps, device=device)
    e = np.radians(30)
    camera = Camera(
        position=(0.0, -2.2 * np.cos(e), 2.2 * np.sin(e)),
        target=(0, 0.15, 0),
        fov=40,
        width=width,
        height=height,
    )
    return renderer, camera, [Light(direction=(0.5, -0.6, 0.7))]


def bench_shade(dev, sizes, report: Report, peak: PeakMemory, repeat: int) -> None:
    from warpbump.config import ShadeConfig
    from warpbump.types import ShadingMode

    width, height = sizes["shade_size"]
    renderer, camera, lights = brick_scene(width, height, sizes["shade_height_map"], dev)
    searches = (
        ShadingMode.STEEP_PARALLAX,
        ShadingMode.POM,
        ShadingMode.RELIEF,
        ShadingMode.DISPLACEMENT_RAYCAST,
    )
    runs = [(mode, {}) for mode in ShadingMode if mode != ShadingMode.NORMAL_OBJECT]
    # (normal_object is the same kernel path as normal.) Beside the defaults: the searches on the
    # tangent plane (the same pictures on this flat scene) and normal mapping without macro shadows
    runs += [(mode, {"base": "plane"}) for mode in searches]
    runs.append((ShadingMode.NORMAL, {"macro_shadows": False}))
    for mode, options in runs:
        config = ShadeConfig(mode=mode, **options)
        first = renderer.render(camera, lights, config)  # compile, build the micro-mesh, warm up
        peak.reset()
        best = min(renderer.render(camera, lights, config).info["seconds"] for _ in range(max(repeat, 5)))
        report.emit(
            section="shade",
            mode=mode.value,
            options=",".join(f"{k}={v}" for k, v in options.items()) or "default",
            pixels=f"{width}x{height}",
            ms_per_frame=round(1000 * best, 3),
            mpixels_per_s=round(width * height / best / 1e6, 1),
            coverage=round(float(first.hit.mean()), 3),
            peak_mib=peak.peak_mib(),
        )


def bench_intersect(dev, highs, report: Report, peak: PeakMemory, repeat: int) -> None:
    """The whole check with the device's default pair search, then the other search on the same
    meshes (the side-by-side behind `intersect.DEFAULT_PAIR_SEARCH`)."""
    from warpbump.displacement.intersect import DEFAULT_PAIR_SEARCH, PAIR_SEARCHES, check_self_intersections

    default = DEFAULT_PAIR_SEARCH["cuda" if dev.is_cuda else "cpu"]
    searches = [default] + [s for s in PAIR_SEARCHES if s != default]
    small = procedural.bumpy_sphere(8, 16)
    for search in searches:  # compile
        check_self_intersections(
            small, reference=procedural.uv_sphere(1.0, 8, 16), device=str(dev), pair_search=search
        )
    for rings, mesh in highs:
        reference = procedural.uv_sphere(1.0, rings, 2 * rings)
        for search in searches:
            peak.reset()
            best = None
            for _ in range(repeat):
                r = check_self_intersections(mesh, reference=reference, device=str(dev), pair_search=search)
                if best is None or r.seconds < best.seconds:
                    best = r
            kernel = best.timings.get("pairs")
            report.emit(
                section="intersect",
                triangles=mesh.n_faces,
                pair_search=search,
                default=search == default,
                bvh=f"{best.bvh_constructor}",
                candidate_pairs=best.n_candidate_pairs,
                intersecting_pairs=len(best.pairs),
                flipped_faces=len(best.flipped_faces),
                seconds=round(best.seconds, 4),
                triangles_per_s=round(mesh.n_faces / best.seconds),
                seconds_kernels=round(kernel, 4) if kernel is not None else None,
                triangles_per_s_kernels=round(mesh.n_faces / kernel) if kernel else None,
                phases={k: (round(v, 4) if isinstance(v, float) else v) for k, v in best.timings.items()},
                peak_mib=peak.peak_mib(),
            )
        del reference


# ------------------------------------------------------------------------------ summary
def write_markdown(rows: list[dict], common: dict, path: str, command: str) -> None:
    head = f"{common['date']} · {common['device_name']} ({common['device']}) · warp {common['warp']}"
    head += f" · `{command}`"
    lines = [f"# bench_all — {head}", ""]

    def kernel_split(r):
        return " / ".join(f"{k} {1e3 * v:.1f}" for k, v in r["kernel_seconds"].items())

    def table(title, cols, section):
        picked = [r for r in rows if r["section"] == section]
        if not picked:
            return
        lines.extend(
            [f"## {title}", "", "| " + " | ".join(c for c, _ in cols) + " |", "|" + "---|" * len(cols)]
        )
        for r in picked:
            lines.append("| " + " | ".join(str(fn(r)) for _, fn in cols) + " |")
        lines.append("")

    table(
        "Bake",
        [
            ("high tris", lambda r: f"{r['high_triangles'] / 1e6:.2f} M"),
            ("texels × spp", lambda r: f"{r['texels']} × {r['spp']}"),
            ("rays", lambda r: f"{r['rays'] / 1e6:.0f} M"),
            ("end to end s", lambda r: r["seconds_end_to_end"]),
            ("texel kernel s", lambda r: r["seconds_texel_kernel"]),
            ("bake Mrays/s", lambda r: r["mrays_per_s_bake"]),
            ("bare Mrays/s", lambda r: r["mrays_per_s_bare"]),
            ("bake % of bare", lambda r: r["bake_percent_of_bare"]),
            ("peak MiB", lambda r: r["peak_mib"]),
        ],
        "bake",
    )
    table(
        "Bake: per-kernel split and download",
        [
            ("high tris", lambda r: f"{r['high_triangles'] / 1e6:.2f} M"),
            ("spp", lambda r: r["spp"]),
            ("inputs s", lambda r: r["seconds_inputs"]),
            ("kernels ms", kernel_split),
            ("finish s", lambda r: r["seconds_finish"]),
            ("download s", lambda r: r["seconds_download"]),
            ("bare s", lambda r: r["seconds_bare_rays"]),
        ],
        "bake",
    )
    table(
        "Bake: sample layouts (1M triangles)",
        [
            ("spp", lambda r: r["spp"]),
            ("lanes", lambda r: r["lanes"]),
            ("Morton", lambda r: r["morton"]),
            ("default", lambda r: "yes" if r["default"] else ""),
            ("texel kernels s", lambda r: r["seconds_texel_kernel"]),
            ("kernels ms", kernel_split),
            ("bare s", lambda r: r["seconds_bare_rays"]),
            ("bake % of bare", lambda r: r["bake_percent_of_bare"]),
        ],
        "bake_layout",
    )
    table(
        "Bake: tracing block size (1M triangles)",
        [
            ("block", lambda r: r["block_dim"]),
            ("texel kernels s", lambda r: r.get("seconds_texel_kernel", r.get("error", "—"))),
            ("trace s", lambda r: r.get("seconds_trace_kernel", "—")),
            ("bare s", lambda r: r.get("seconds_bare_rays", "—")),
        ],
        "bake_block_dim",
    )
    table(
        "Bake: per-texel kernels' block size (1M triangles)",
        [
            ("block", lambda r: r["block_dim"]),
            ("texel kernels s", lambda r: r["seconds_texel_kernel"]),
            ("kernels ms", kernel_split),
        ],
        "bake_texel_block_dim",
    )
    table(
        "Shade",
        [
            ("mode", lambda r: r["mode"]),
            ("settings", lambda r: r.get("options", "default")),
            ("ms/frame", lambda r: r["ms_per_frame"]),
            ("Mpixels/s", lambda r: r["mpixels_per_s"]),
            ("peak MiB", lambda r: r["peak_mib"]),
        ],
        "shade",
    )
    table(
        "Self-intersection",
        [
            ("triangles", lambda r: f"{r['triangles'] / 1e6:.2f} M"),
            ("pair search", lambda r: r["pair_search"] + (" (default)" if r["default"] else "")),
            ("candidate pairs", lambda r: r["candidate_pairs"]),
            ("whole check s", lambda r: r["seconds"]),
            (
                "phases ms",
                lambda r: " / ".join(f"{k} {1e3 * v:.1f}" for k, v in r["phases"].items() if k != "reruns"),
            ),
            ("Mtri/s", lambda r: round(r["triangles_per_s"] / 1e6, 1)),
            ("pair search s", lambda r: r["seconds_kernels"]),
            (
                "pair search Mtri/s",
                lambda r: (
                    round(r["triangles_per_s_kernels"] / 1e6, 1) if r["triangles_per_s_kernels"] else "—"
                ),
            ),
            ("peak MiB", lambda r: r["peak_mib"]),
        ],
        "intersect",
    )
    table(
        "BVH",
        [
            ("tris", lambda r: f"{r['high_triangles'] / 1e6:.2f} M"),
            ("constructor", lambda r: r["constructor"]),
            ("leaf", lambda r: r["leaf_size"]),
            ("build s", lambda r: r.get("seconds_build", r.get("error", "—"))),
            ("refit s", lambda r: r.get("seconds_refit", "—")),
            ("bare Mrays/s", lambda r: r.get("mrays_per_s_bare", "—")),
            ("peak MiB", lambda r: r.get("peak_mib_build", "—")),
        ],
        "bvh",
    )
    with open(path, "w") as fh:
        fh.write("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None, help="Warp device (default: Warp's default device)")
    ap.add_argument("--only", nargs="*", default=None, choices=["bake", "shade", "intersect", "bvh"])
    ap.add_argument("--quick", action="store_true", help="small inputs: a smoke test, not a measurement")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--no-tuning",
        action="store_true",
        help="skip the bake's block-size and sample-layout sweeps (the headline rows only)",
    )
    ap.add_argument("--out", default=None, help="directory for bench_all.jsonl and bench_all.md")
    ap.add_argument("--bake-size", type=int, default=None, help="override the bake's texels per side")
    ap.add_argument("--bake-samples", type=int, nargs="*", default=None, help="override N of the N×N grids")
    ap.add_argument("--high-rings", type=int, nargs="*", default=None, help="override the high meshes' rings")
    args = ap.parse_args()

    init_warp()
    dev = resolve_device(args.device)
    sizes = dict(QUICK if args.quick else FULL)
    if args.bake_size:
        sizes["bake_size"] = args.bake_size
    if args.bake_samples:
        sizes["bake_grids"] = tuple(args.bake_samples)
    if args.high_rings:
        sizes["high_rings"] = tuple(args.high_rings)
    sections = args.only or ["bake", "shade", "intersect", "bvh"]
    common = {
        "date": datetime.date.today().isoformat(),
        "device": str(dev),
        "device_name": dev.name,
        "warp": wp.__version__,
        "host": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "quick": args.quick,
    }
    report = Report(common, args.out)
    report.emit(
        section="environment",
        **common,
        device_memory_gib=round(dev.total_memory / 2**30, 1) if dev.is_cuda else None,
    )
    peak = PeakMemory(dev)
    t0 = time.perf_counter()
    low = procedural.uv_sphere(1.0, 16, 32)
    highs = high_meshes(sizes["high_rings"], report) if set(sections) & {"bake", "intersect", "bvh"} else []
    if "bake" in sections:
        # the layout sweep: on GPUs (where it matters), and in the smoke run so that it runs here
        bench_bake(
            dev, highs, low, sizes, report, peak, args.repeat, dev.is_cuda or args.quick, not args.no_tuning
        )
    if "shade" in sections:
        bench_shade(dev, sizes, report, peak, args.repeat)
    if "intersect" in sections:
        bench_intersect(dev, highs, report, peak, args.repeat)
    if "bvh" in sections:
        bench_bvh(dev, highs, low, sizes, report, peak, args.repeat)
    report.emit(section="done", seconds=round(time.perf_counter() - t0, 1))
    if args.out:
        write_markdown(
            report.rows, common, os.path.join(args.out, "bench_all.md"), "python " + " ".join(sys.argv)
        )


if __name__ == "__main__":
    main()
