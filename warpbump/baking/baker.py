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

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import warp as wp

from ..config import BakeConfig
from ..geometry.atlas import UVRasterizer, ensure_uvs
from ..geometry.mesh import Mesh
from ..geometry.tangents import compute_tangents, file_tangent_disagreement, resolved_basis
from ..kernels import bake as bake_kernels
from ..kernels import raster
from ..runtime.device import available_host_memory, build_mesh, resolve_device
from ..runtime.transfer import download, upload, upload_many
from ..types import (
    BakePolicy,
    BakePolicyId,
    GreenConvention,
    HighNormals,
    InputError,
    RayNormals,
    TangentBasis,
    kernel_id,
)
from . import chunks as chunks_module
from .chunks import (
    CHUNK_BYTES_CPU,
    CHUNK_BYTES_CUDA,
    SAMPLE_BYTES,
    ChunkLaunches,
    StageTimer,
    chunking,
    normal_sources,
    run_chunks,
    texel_images,
)
from .dilation import Dilation

# (constructor, leaf size) of the high mesh's BVH on CPU / CUDA. On an H100 (docs/benchmarks/history.md, BVH
# table) LBVH builds in 5 ms (1M triangles) / 70 ms (10M) against 30-115 ms / 0.36-1.25 s for
# cuBQL and 0.4-6.4 s for SAH (a host build); cuBQL and SAH trees trace baking rays 15-38 %
# faster, which pays for the longer build only beyond ~2G rays (1M) / ~10G rays (10M).
DEFAULT_BVH = {False: ("sah", 4), True: ("lbvh", 1)}
# Default search distances, as a fraction of the low mesh's bounding-box diagonal.
DEFAULT_DISTANCE_FRACTION = 0.02


@dataclass(eq=False)
class MapSet:
    """The result of a bake. Images are (H, W[, C]) float32, row 0 at the top.

    Attributes:
        normal_tangent: unit tangent-space normals (OpenGL green; encoding applies `green`).
        normal_object: unit object-space normals. In both, texels outside every chart that the
            padding did not reach hold the flat normal (0, 0, 1).
        height: signed distance from the low surface along its smoothed normal, mesh units.
        coverage: (H, W) uint8 texel-map mask: 0 empty, 1 inside a face, 2 chart-border texel.
        miss: (H, W) bool, covered texels whose rays all missed (and had no fallback).
        fallback: (H, W) bool, texels that used the closest-point fallback.
        horizon: (H, W, K) horizon elevation angles in radians (K directions) or None.
        skew: (H, W) degrees between each texel's ray direction and the low mesh's shading
            normal (the slant its detail is projected at; `ray_normals` decides it), or None.
        ao: (H, W) ambient occlusion of the high surface, 1 = open (`kernels.bake`'s occlusion
            rays), or None; bent_normal_tangent / bent_normal_object: (H, W, 3) unit mean
            unoccluded directions in the low tangent frame / object space, or None.
        position: (H, W, 3) object-space position of the hit on the high mesh; curvature:
            (H, W) its signed mean curvature, 1/mesh units (`geometry.curvature`); thickness:
            (H, W) mean distance through the surface over the thickness distance, 0 … 1;
            id: (H, W) int32 part of the high mesh hit (`geometry.components.face_parts`),
            −1 where nothing was; each None unless baked.
        info: settings, ranges, statistics and timings (the JSON sidecar).
        unwrapped_low: the low mesh with the UV atlas the maps were baked in, when the bake made
            that atlas (`auto_uv`); None when the low mesh brought its own UVs.
        low_with_tangents: the low mesh as the maps were baked on it: its UVs, the frame normals
            and the tangents of the tangent-space map (`Mesh.corner_tangents`), so the maps and
            their frame can travel together (`io.maps.save_maps` writes it as a GLB).
    """

    normal_tangent: np.ndarray | None
    normal_object: np.ndarray | None
    height: np.ndarray | None
    coverage: np.ndarray
    miss: np.ndarray
    fallback: np.ndarray
    horizon: np.ndarray | None = None
    skew: np.ndarray | None = None
    ao: np.ndarray | None = None
    bent_normal_tangent: np.ndarray | None = None
    bent_normal_object: np.ndarray | None = None
    position: np.ndarray | None = None
    curvature: np.ndarray | None = None
    thickness: np.ndarray | None = None
    id: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    unwrapped_low: Mesh | None = None
    low_with_tangents: Mesh | None = None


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
    basis = resolved_basis(low, config.tangent_basis)  # a refusal before any work
    dev = resolve_device(config.device)
    _check_memory(width, height, config.samples, dev)
    # Compile (or load from the kernel cache) before the clock starts: throughput numbers should
    # describe tracing, not the one-off JIT.
    t_compile = time.perf_counter()
    for module in (raster, bake_kernels):
        wp.load_module(module, device=dev)
    t_compile = time.perf_counter() - t_compile
    t_start = time.perf_counter()

    tangents = compute_tangents(low, basis)
    low_arrays = _low_arrays(low, cage, tangents, dev, ray_normals=RayNormals(config.ray_normals))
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
    occlusion, occlusion_images = _occlusion(config, maps, low, width, height, dev)
    out.update(ao=occlusion_images.ao, bent_os=occlusion_images.bent_os, bent_ts=occlusion_images.bent_ts)
    surface, surface_images, part_names = _surface(config, maps, low, high, width, height, dev)
    if surface_images is not None:
        out.update(
            position=surface_images.position,
            curvature=surface_images.curvature,
            thickness=surface_images.thickness,
            part=surface_images.part,
        )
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
    chunk_tiles, threads = chunking(config, tile_rows, tiles_x * tile * tile * n_samples, dev)
    chunks = [(r, min(chunk_tiles, tile_rows - r)) for r in range(0, tile_rows, chunk_tiles)]
    chunk_texels = chunk_tiles * tiles_x * tile * tile
    stages = StageTimer(dev)
    order = bake_kernels.SampleOrder()
    order.lanes = chunks_module.SAMPLE_LANES  # read at run time: the benchmark's sweeps set them
    order.morton = int(chunks_module.SAMPLE_MORTON)
    sources = normal_sources(low_arrays, high_bvh, high_normals_wp, config.high_normals == HighNormals.FACE)
    images = texel_images(out)

    launches = ChunkLaunches(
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
        occlusion=occlusion,
        occlusion_images=occlusion_images,
        surface=surface,
        surface_images=surface_images,
    )
    pooled = threads > 1 and len(chunks) > 1  # CPU worker threads allocate their own buffers
    if not pooled:
        # Allocated before the texel kernels' clock starts, as the bare-ray benchmark's buffers
        # are: a CUDA memory pool hands its unused reserve back at every synchronisation (Warp
        # keeps CUDA's default release threshold, 0), so these ~1 GB come from the driver anew.
        launches.preallocate()
    t_texels = time.perf_counter()
    run_chunks(launches, chunks, pooled, threads, progress)
    wp.synchronize_device(dev)
    stages.collect()
    t_trace = time.perf_counter()
    t_texels = t_trace - t_texels

    # one nearest-texel search for the padding of every map
    dilation = Dilation(out["coverage"], config.padding, device=dev) if config.padding != 0 else None
    result, rays = _finish(out, low, config, maps, front, rear, width, height, dilation, dev)
    if surface is not None:
        _finish_surface(result, out, low, config, maps, part_names, dilation)
    if "skew" in maps:
        directions = low_arrays["ray_normals"]
        if cage is not None:  # rays from the cage point to the low point: outwards, cage − low
            outwards = (cage.corner_positions() - low.corner_positions()).reshape(-1, 3)
            directions = wp.array(outwards.astype(np.float32), dtype=wp.vec3, device=dev)
        result.skew = ray_skew_map(uv_layout, directions, low_arrays["frame_normals"], height, dev)
        result.info["skew_degrees"] = _skew_statistics(result.skew, result.coverage)
    result.info["uv_layout"] = _uv_layout(low, atlas_info, dev)
    if atlas_info.source == "xatlas":
        result.unwrapped_low = low
    result.low_with_tangents = low.replace(corner_normals=low.shading_normals(), corner_tangents=tangents)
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
        {
            "settings": _settings(config, front, rear, maps, cage is not None, basis),
            "tangents": _tangent_record(low, basis),
            "low": {
                "name": low.name,
                "up": low.metadata.get("up", "z"),  # the file's up axis (turned Z-up on reading)
                "bounds": [v.tolist() for v in low.bounds()],
                "triangles": low.n_faces,
                "uv_charts": atlas_info.n_charts,
                "uv_source": atlas_info.source,
            },
            "high": {
                "name": high.name,
                "up": high.metadata.get("up", "z"),
                "bounds": [v.tolist() for v in high.bounds()],
                "triangles": high.n_faces,
                "normals": _high_normals_used(config, high),
            },
            "device": str(dev.alias),
            "device_name": dev.name,
            "rays_cast": rays,
            "seconds": seconds,
            "mrays_per_second": rays / max(t_texels, 1e-9) / 1e6,
            "bvh": {"constructor": high_bvh.constructor_name, "leaf_size": high_bvh.leaf_size},
            "kernel_seconds": stages.seconds(),
            "chunks": len(chunks),
            "threads": threads,
        }
    )
    result.info["warnings"] = bake_warnings(result.info)
    return result


OCCLUSION_MAPS = ("ao", "bent_normal_tangent", "bent_normal_object")
DEFAULT_AO_DISTANCE_FRACTION = 0.1  # of the low mesh's bounding-box diagonal


def _occlusion(config: BakeConfig, maps, low: Mesh, width: int, height: int, dev):
    """The occlusion rays' settings (`kernels.bake.OcclusionSettings`; none unless an occlusion
    map is asked for) and their output images ((1, 1) placeholders when none is)."""
    settings = bake_kernels.OcclusionSettings()
    wanted = any(m in maps for m in OCCLUSION_MAPS)
    settings.rays = int(config.ao_rays) if wanted else 0
    settings.sin2_spread = float(np.sin(np.radians(config.ao_spread)) ** 2)
    settings.distance = float(ao_distance(low, config))
    settings.offset = float(1e-5 * max(low.diagonal(), 1e-12))  # float32 self-intersection guard
    shape = (height, width) if wanted else (1, 1)
    images = bake_kernels.OcclusionImages()
    images.ao = wp.ones(shape, dtype=float, device=dev)
    images.bent_os = wp.zeros(shape, dtype=wp.vec3, device=dev)
    images.bent_ts = wp.zeros(shape, dtype=wp.vec3, device=dev)
    return settings, images


SURFACE_MAPS = ("position", "curvature", "thickness", "id")


def _surface(config: BakeConfig, maps, low: Mesh, high: Mesh, width: int, height: int, dev):
    """The settings and images of `kernels.bake.surface_texels_kernel` and the high mesh's part
    names, or (None, None, None) when no position, curvature, thickness or ID map is asked for."""
    if not any(m in maps for m in SURFACE_MAPS):
        return None, None, None
    from ..geometry.components import face_parts
    from ..geometry.curvature import mean_curvature

    settings = bake_kernels.SurfaceSettings()
    settings.thickness_rays = int(config.thickness_rays) if "thickness" in maps else 0
    settings.thickness_distance = float(thickness_distance(low, config))
    settings.offset = float(1e-5 * max(low.diagonal(), 1e-12))
    curvature = mean_curvature(high)[high.faces] if "curvature" in maps else np.zeros((0, 3))
    settings.high_curvature = upload(curvature.reshape(-1).astype(np.float32), wp.float32, dev)
    names = None
    face_id = np.zeros(0, dtype=np.int32)
    if "id" in maps:
        parts, names = face_parts(high)
        face_id = parts.astype(np.int32)
    settings.high_face_id = upload(face_id, wp.int32, dev)
    images = bake_kernels.SurfaceImages()
    images.position = wp.zeros((height, width), dtype=wp.vec3, device=dev)
    images.curvature = wp.zeros((height, width), dtype=float, device=dev)
    images.thickness = wp.zeros((height, width), dtype=float, device=dev)
    images.part = wp.full((height, width), -1, dtype=wp.int32, device=dev)
    return settings, images, names


def _finish_surface(result: MapSet, out, low: Mesh, config: BakeConfig, maps, part_names, dilation) -> None:
    """The position, curvature, thickness and ID maps of `result`, padded like the others (by
    the bake's `Dilation`, None without padding), and what their files need in its info
    (ranges, the ID colours)."""
    from ..geometry.components import name_colors

    def padded(name: str) -> np.ndarray:
        image = out[name]
        return download(dilation.apply_array(image) if dilation is not None else image)

    info = result.info
    if "position" in maps:
        result.position = padded("position")
        lo, hi = low.bounds()
        info["position_range"] = {"min": lo.tolist(), "max": hi.tolist(), "of": "the low mesh's bounds"}
    if "curvature" in maps:
        result.curvature = padded("curvature")
        info["curvature_range"] = curvature_range(low, config)
    if "thickness" in maps:
        result.thickness = padded("thickness")
        info["thickness"] = {
            "rays_per_sample": config.thickness_rays,
            "distance": thickness_distance(low, config),
        }
    if "id" in maps:
        part = download(out["part"]).astype(np.float32)  # padded as floats: ids < 2^24 are exact
        if dilation is not None:
            part = dilation.apply(part)
        result.id = np.rint(part).astype(np.int32)
        colors = name_colors(part_names)
        info["ids"] = {
            name: [round(float(c), 6) for c in rgb] for name, rgb in zip(part_names, colors, strict=True)
        }


def thickness_distance(low: Mesh, config: BakeConfig) -> float:
    """How far a thickness ray looks: `BakeConfig.thickness_distance`, or 10 % of the low
    mesh's bounding-box diagonal."""
    if config.thickness_distance is not None:
        return float(config.thickness_distance)
    return DEFAULT_AO_DISTANCE_FRACTION * low.diagonal()


def curvature_range(low: Mesh, config: BakeConfig) -> float:
    """The mean curvature the curvature PNG shows as white: `BakeConfig.curvature_range`, or
    10 / the low mesh's bounding-box diagonal."""
    if config.curvature_range is not None:
        return float(config.curvature_range)
    return 10.0 / max(low.diagonal(), 1e-30)


def ao_distance(low: Mesh, config: BakeConfig) -> float:
    """How far the occlusion rays look: `BakeConfig.ao_distance`, or 10 % of the low mesh's
    bounding-box diagonal."""
    if config.ao_distance is not None:
        return float(config.ao_distance)
    return DEFAULT_AO_DISTANCE_FRACTION * low.diagonal()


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
    """This machine's available memory in bytes (`runtime.device.available_host_memory`)."""
    return available_host_memory()


def _one_ray_per_thread(config: BakeConfig, cage: Mesh | None) -> bool:
    """The common case — nearest hit along the normal, no cage, no back-face rejection — traces
    one ray per thread (`kernels.bake.trace_rays_kernel`); every other search runs per sample."""
    return cage is None and config.policy == BakePolicy.NEAREST and not config.ignore_backfaces


# ------------------------------------------------------------------------------ inputs
def _low_arrays(
    low: Mesh, cage: Mesh | None, tangents: np.ndarray, dev, *, ray_normals: RayNormals = RayNormals.AVERAGED
) -> dict[str, wp.array]:
    """Per-corner device arrays of the low mesh (flattened 3·face + corner); `tangents` (F, 3, 4)
    the frame's (`compute_tangents`). ``gap_normals`` is ``ray_normals`` itself unless the rays
    follow the file's normals (`RayNormals.MESH`), where it holds the averaged ones."""

    def corner(a: np.ndarray, dtype) -> wp.array:
        return wp.array(
            np.ascontiguousarray(a.reshape(low.n_faces * 3, -1), dtype=np.float32), dtype=dtype, device=dev
        )

    cage_pos = cage.corner_positions() if cage is not None else np.zeros((1, 3, 3))
    # by default rays follow the averaged normal, so that hard edges of the low mesh leave no gaps …
    averaged = corner(low.smooth_corner_normals(), wp.vec3)
    along = averaged
    if ray_normals is RayNormals.MESH and low.has_normals:  # … or the file's, square to each face
        along = corner(low.corner_normals, wp.vec3)
    return {
        "positions": corner(low.corner_positions(), wp.vec3),
        "ray_normals": along,
        "gap_normals": averaged,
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


def _flat_where_empty(normals: np.ndarray | None) -> np.ndarray | None:
    """(H, W, 3) normals with every zero vector (a texel left unbaked) set to (0, 0, 1)."""
    if normals is None:
        return None
    empty = ~np.any(normals != 0.0, axis=-1)
    normals[empty] = (0.0, 0.0, 1.0)
    return normals


def ray_skew_map(uv_layout, directions: wp.array, frame_normals: wp.array, height: int, dev) -> np.ndarray:
    """(H, W) float32 degrees between the bake's ray direction (interpolated from the flattened
    per-corner `directions`) and the low mesh's shading normal (`frame_normals`) at each texel
    (`kernels.bake.ray_skew_kernel`, over its N×N samples)."""
    texels = uv_layout.allocate(height)
    uv_layout.rasterize_rows(0, height, texels)
    skew = wp.empty((height, uv_layout.width), dtype=float, device=dev)
    wp.launch(
        bake_kernels.ray_skew_kernel,
        dim=(height, uv_layout.width),
        inputs=[texels["face"], texels["bary"], directions, frame_normals],
        outputs=[skew],
        device=dev,
    )
    return download(skew)


def _coverage_percentages(stats: dict, texels: int) -> dict:
    """bake.json's coverage, miss and fallback percentages and height range from
    `texel_statistics`: coverage of all `texels`, misses and fallbacks of the covered ones."""
    n_cov = max(stats["covered"], 1)
    return {
        "coverage_percent": 100.0 * stats["covered"] / texels,
        "miss_percent": 100.0 * stats["miss"] / n_cov,
        "fallback_percent": 100.0 * stats["fallback"] / n_cov,
        "height_range": stats["height_range"],
    }


def merged_statistics(
    results: list[MapSet], merged: MapSet, low: Mesh, config: BakeConfig, atlas_info, basis
) -> dict:
    """`MapSet.info` entries of a bake made of several (`baking.groups.bake_groups`): the
    whole atlas's coverage, misses, heights and UV layout measured on the merged maps; rays,
    times and kernel times summed over the parts; the settings as the user gave them."""
    dev = resolve_device(config.device)
    status = np.where(
        merged.miss, bake_kernels.STATUS_MISS, np.where(merged.fallback, bake_kernels.STATUS_FALLBACK, 0)
    )
    height = merged.height if merged.height is not None else np.zeros(merged.coverage.shape, np.float32)
    stats = texel_statistics(
        wp.array(height.astype(np.float32), dtype=float, device=dev),
        wp.array(merged.coverage, dtype=wp.uint8, device=dev),
        wp.array(status.astype(np.uint8), dtype=wp.uint8, device=dev),
        wp.zeros(merged.coverage.shape, dtype=wp.int32, device=dev),  # rays: summed below
        dev,
    )
    rays = sum(r.info["rays_cast"] for r in results)
    seconds = {k: sum(r.info["seconds"][k] for r in results) for k in results[0].info["seconds"]}
    stage_names = sorted({k for r in results for k in r.info["kernel_seconds"]})
    stages = {k: sum(r.info["kernel_seconds"].get(k, 0.0) for r in results) for k in stage_names}
    first = results[0].info
    front, rear = first["search"]["front"], first["search"]["rear"]
    settings = _settings(config, front, rear, config.maps, first["settings"]["cage"], basis)
    full = stats["height_range"]
    info = {
        **_coverage_percentages(stats, merged.coverage.size),
        "rays_cast": rays,
        "seconds": seconds,
        "kernel_seconds": stages,
        "chunks": sum(r.info["chunks"] for r in results),
        "download_seconds": sum(r.info["download_seconds"] for r in results),
        "mrays_per_second": rays / max(seconds["texels"], 1e-9) / 1e6,
        "uv_layout": _uv_layout(low, atlas_info, dev),
        "settings": settings,
        "tangents": _tangent_record(low, basis),
        "low": {**first["low"], "name": low.name, "bounds": [v.tolist() for v in low.bounds()],
                "triangles": low.n_faces, "uv_charts": atlas_info.n_charts, "uv_source": atlas_info.source},
        "high": {**first["high"], "name": "+".join(r.info["high"]["name"] for r in results),
                 "triangles": sum(r.info["high"]["triangles"] for r in results)},
    }  # fmt: skip
    if merged.height is not None:
        info["height_normalized_range"] = normalized_height_range(
            merged.height, (merged.coverage > 0) & ~merged.miss, config.height_range, full
        )
    if merged.skew is not None:
        info["skew_degrees"] = _skew_statistics(merged.skew, merged.coverage)
    return info


def _skew_statistics(skew: np.ndarray, coverage: np.ndarray) -> dict:
    """bake.json's ``skew_degrees``: the mean, 99th percentile and largest skew over the texels
    inside a face, and the share of them over 5°."""
    inside = skew[coverage == 1].astype(np.float64)
    if not len(inside):
        return {"mean": 0.0, "p99": 0.0, "max": 0.0, "over_5deg_percent": 0.0}
    return {
        "mean": float(inside.mean()),
        "p99": float(np.percentile(inside, 99)),
        "max": float(inside.max()),
        "over_5deg_percent": float(100.0 * np.mean(inside > 5.0)),
    }


# the resolution at which a bake looks for overlapping UV shells (a property of the layout, not
# of the map size: a coarse raster finds any overlap wider than its texels, at little cost)
OVERLAP_SCAN_SIZE = 512


def _uv_layout(low: Mesh, atlas_info, dev) -> dict:
    """What the bake's warnings say about the low mesh's UV layout (`MapSet.info["uv_layout"]`):
    the share of covered texels that two or more faces map to (at `OVERLAP_SCAN_SIZE`²), the
    chart pairs involved and how many of them are mirrored, and the faces that reach outside
    the [0, 1]² tile."""
    from ..geometry.atlas import find_overlaps, rasterize_texels

    texels = rasterize_texels(low, OVERLAP_SCAN_SIZE, OVERLAP_SCAN_SIZE, device=dev.alias)
    overlaps = find_overlaps(low, texels)
    return {
        "overlap_percent": 100.0 * overlaps.fraction,
        "overlapping_chart_pairs": len(overlaps.chart_pairs),
        "mirrored_chart_pairs": int(np.count_nonzero(overlaps.mirrored)),
        "faces_outside_unit_square": atlas_info.outside_unit_square,
    }


def _box_overlap(lo_a, hi_a, lo_b, hi_b) -> float:
    """How well two boxes agree, 0 … 1: the product over the axes of their intervals'
    intersection over union, each interval grown by 5 % of the larger box's diagonal (so that
    flat boxes, a plane's, compare by where they lie)."""
    lo_a, hi_a, lo_b, hi_b = (np.asarray(v, dtype=float) for v in (lo_a, hi_a, lo_b, hi_b))
    grow = 0.05 * max(float(np.linalg.norm(hi_a - lo_a)), float(np.linalg.norm(hi_b - lo_b)), 1e-30)
    lo_a, lo_b, hi_a, hi_b = lo_a - grow, lo_b - grow, hi_a + grow, hi_b + grow
    inter = np.maximum(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b), 0.0)
    union = np.maximum(hi_a, hi_b) - np.minimum(lo_a, lo_b)
    return float(np.prod(inter / union))


def placement_hint(info: dict) -> str | None:
    """Why most rays of a bake probably missed, from the meshes' bounds (`MapSet.info`): one mesh
    much larger than the other (units), or the low mesh's box matching the high mesh's only once
    turned between Y-up and Z-up (a glTF or Blender OBJ export read as Z-up); None otherwise."""
    (lo_h, hi_h), (lo_l, hi_l) = (np.asarray(info[k]["bounds"], dtype=float) for k in ("high", "low"))
    ratio = max(float(np.linalg.norm(hi_h - lo_h)), 1e-30) / max(float(np.linalg.norm(hi_l - lo_l)), 1e-30)
    if not 0.25 < ratio < 4.0:
        return (
            f"the high mesh is {ratio:.3g}× the size of the low mesh: are both in the same units? "
            "Scale one of them before baking"
        )
    as_is = _box_overlap(lo_h, hi_h, lo_l, hi_l)
    # the low mesh's box turned Y-up → Z-up ((x, y, z) → (x, −z, y)) and Z-up → Y-up
    y_to_z = (np.array([lo_l[0], -hi_l[2], lo_l[1]]), np.array([hi_l[0], -lo_l[2], hi_l[1]]))
    z_to_y = (np.array([lo_l[0], lo_l[2], -hi_l[1]]), np.array([hi_l[0], hi_l[2], -lo_l[1]]))
    turned = max(_box_overlap(lo_h, hi_h, *y_to_z), _box_overlap(lo_h, hi_h, *z_to_y))
    if turned > 0.8 and turned > as_is + 0.2:
        return (
            "the two meshes' bounds match once one is turned between Y-up and Z-up: is one of "
            "them a Y-up file (glTF, Blender's OBJ export)? Say so with --low-up y or --high-up y"
        )
    if as_is < 0.05:
        return "the two meshes' bounds hardly overlap: are they in the same place and units?"
    return None


def bake_warnings(info: dict) -> list[str]:
    """What a finished bake's statistics (`MapSet.info`) say is probably wrong, as sentences
    for the user: no texel covered, every ray missed or many covered texels missed; UV shells
    sharing texels, faces outside the [0, 1]² tile."""
    if info["coverage_percent"] == 0.0:
        return ["the low mesh's UVs cover no texel: are they outside [0, 1]² or degenerate?"]
    warnings = []
    miss = info["miss_percent"]
    hint = placement_hint(info) if miss > 50.0 else None
    if miss == 100.0:
        warnings.append(
            "every ray missed the high mesh: "
            + (
                hint
                or "do the two meshes overlap (same units and placement)? Otherwise widen the "
                "search distances (front/rear)"
            )
        )
    elif miss > MISS_WARNING_PERCENT:
        warnings.append(
            f"{miss:.1f}% of covered texels missed the high mesh (marked in the miss map): "
            + (
                hint
                or "widen the search distances (front/rear), give a cage, or fill them with closest_if_miss"
            )
        )
    uv = info.get("uv_layout", {})
    if uv.get("overlap_percent", 0.0) > 0.0:
        pairs, mirrored = uv["overlapping_chart_pairs"], uv["mirrored_chart_pairs"]
        warnings.append(
            f"UV shells overlap on {uv['overlap_percent']:.1f}% of the covered texels ({pairs} chart "
            f"pair{'s' if pairs != 1 else ''}, {mirrored} mirrored): each shared texel holds the bake "
            "of the lowest-numbered face over it, and the other faces read it too (`warpbump info` "
            "lists the pairs)"
        )
    check = info.get("tangents", {}).get("file_vs_mikktspace")
    if check and check["over_1deg"] > 0:
        used = info["tangents"]["basis"]
        warnings.append(
            f"the low mesh's own tangents differ from MikkTSpace's by more than 1° at "
            f"{check['over_1deg']} of {check['corners']} corners (up to {check['max_degrees']:.1f}°; "
            "quads triangulated after the tangents were computed do this): the maps follow "
            + (
                "the file's, as glTF viewers will (--tangents mikktspace for MikkTSpace's)"
                if used == "file"
                else "MikkTSpace's; viewers that use the file's tangents will decode them "
                "in another frame (--tangents file follows the file)"
            )
        )
    if uv.get("faces_outside_unit_square", 0) > 0:
        n = uv["faces_outside_unit_square"]
        warnings.append(
            f"{n} face{'s' if n != 1 else ''} reach outside the [0, 1]² UV tile: what lies outside "
            "is not baked" + ("" if "udim" in info else " (--udim bakes one map set per UDIM tile)")
        )
    return warnings


def texel_statistics(height, coverage, status, rays, dev) -> dict:
    """What a bake's (H, W) device images add up to (`kernels.bake.bake_statistics_kernel`):
    texels ``covered`` (by a face), ``miss`` and ``fallback`` among them, ``rays`` cast, and
    the ``height_range`` [min, max] of the covered texels that found the high mesh ([0, 0]
    where none did)."""
    rows = height.shape[0]
    counts = wp.empty((rows, 4), dtype=wp.int64, device=dev)
    h_range = wp.empty((rows, 2), dtype=float, device=dev)
    wp.launch(
        bake_kernels.bake_statistics_kernel,
        dim=rows,
        inputs=[height, coverage, status, rays],
        outputs=[counts, h_range],
        device=dev,
    )
    covered, miss, fallback, cast = (int(v) for v in counts.numpy().sum(axis=0, dtype=np.int64))
    ranges = h_range.numpy()
    found = covered - miss > 0
    return {
        "covered": covered,
        "miss": miss,
        "fallback": fallback,
        "rays": cast,
        "height_range": [float(ranges[:, 0].min()), float(ranges[:, 1].max())] if found else [0.0, 0.0],
    }


def _finish(out, low, config, maps, front, rear, width, height, dilation, dev) -> tuple[MapSet, int]:
    """Statistics, masks and padding (`dilation`, None without) on the device, then one copy of
    each requested map to the host. Returns the MapSet and the number of rays cast."""
    stats = texel_statistics(out["height"], out["coverage"], out["status"], out["rays"], dev)

    def pad(a: wp.array) -> wp.array:
        return dilation.apply_array(a) if dilation is not None else a

    padded = {
        "normal_ts": pad(out["normal_ts"]) if "normal_tangent" in maps else None,
        "normal_os": pad(out["normal_os"]) if "normal_object" in maps else None,
        "height": pad(out["height"]) if ("height" in maps or "horizon" in maps) else None,
        "ao": pad(out["ao"]) if "ao" in maps else None,
        "bent_ts": pad(out["bent_ts"]) if "bent_normal_tangent" in maps else None,
        "bent_os": pad(out["bent_os"]) if "bent_normal_object" in maps else None,
    }
    wp.synchronize_device(dev)
    t_device = time.perf_counter()
    host = {k: (download(v) if v is not None else None) for k, v in padded.items()}
    # texels no face covers and the padding did not reach hold the flat normal (0, 0, 1), as in
    # Blender's and xNormal's maps (128, 128, 255 in 8 bits), not the zero vector
    normal_ts, normal_os, bent_ts, bent_os = (
        _flat_where_empty(host[k]) for k in ("normal_ts", "normal_os", "bent_ts", "bent_os")
    )
    height_map = host["height"]
    coverage = download(out["coverage"])
    status = download(out["status"])
    t_download = time.perf_counter() - t_device
    miss = status == bake_kernels.STATUS_MISS
    fallback = status == bake_kernels.STATUS_FALLBACK
    rays = stats["rays"]
    info = {
        "width": width,
        "height": height,
        "samples_per_texel": config.samples**2,
        **_coverage_percentages(stats, width * height),
        "search": {"front": front, "rear": rear},
        "download_seconds": t_download,
    }
    if height_map is not None:
        baked = (coverage > 0) & ~miss
        info["height_normalized_range"] = normalized_height_range(
            height_map, baked, config.height_range, info["height_range"]
        )
    horizon = None
    if "horizon" in maps:
        from .horizon import mesh_horizon_map

        # on the low mesh itself: its curvature and seams count, the angles are signed
        horizon = mesh_horizon_map(
            low,
            height_map,
            directions=config.horizon_directions,
            max_distance=config.horizon_distance,
            device=dev.alias,
        )
    result = MapSet(
        normal_tangent=normal_ts,
        normal_object=normal_os,
        height=height_map if "height" in maps else None,
        coverage=coverage,
        miss=miss,
        fallback=fallback,
        horizon=horizon,
        ao=host["ao"],
        bent_normal_tangent=bent_ts,
        bent_normal_object=bent_os,
        info=info,
    )
    if any(m in maps for m in OCCLUSION_MAPS):
        info["ao"] = {
            "rays_per_sample": config.ao_rays,
            "distance": ao_distance(low, config),
            "spread_degrees": config.ao_spread,
        }
    return result, rays


def normalized_height_range(height: np.ndarray, baked: np.ndarray, setting, full: list[float]) -> dict:
    """The range the normalised height PNG spans (`BakeConfig.height_range`), recorded in
    bake.json: ``setting`` as given, ``min``/``max`` in mesh units and ``clipped_percent``, the
    share of the baked texels (`baked`, (H, W) bool) whose height lies outside it. "auto" spans
    `full` (the bake's own min and max); a percentage P the central P % of the baked heights
    ((100 − P)/2 % cut at either end); a pair is taken as it is."""
    values = height[baked].astype(np.float64)
    if setting == "auto" or not len(values):
        lo, hi = full
    elif isinstance(setting, float):
        cut = (100.0 - setting) / 2.0
        lo, hi = (float(v) for v in np.percentile(values, [cut, 100.0 - cut]))
    else:
        lo, hi = setting
    clipped = np.count_nonzero((values < lo) | (values > hi))
    return {
        "setting": list(setting) if isinstance(setting, tuple) else setting,
        "min": float(lo),
        "max": float(hi),
        "clipped_percent": 100.0 * clipped / max(len(values), 1),
    }


def _settings(config: BakeConfig, front: float, rear: float, maps, has_cage: bool, basis) -> dict:
    settings = asdict(config)
    settings.update(
        front=front,
        rear=rear,
        maps=list(maps),
        cage=has_cage,
        green=GreenConvention(config.green).value,
        tangent_basis=TangentBasis(basis).value,  # "auto" resolved: what the maps were baked in
    )
    return settings


def _tangent_record(low: Mesh, basis: TangentBasis) -> dict:
    """bake.json's ``tangents``: the basis used, whether the file had tangents, and how they
    compare with MikkTSpace (`file_tangent_disagreement`) when it did."""
    record = {"basis": TangentBasis(basis).value, "file_has_tangents": low.has_tangents}
    if low.has_tangents:
        record["file_vs_mikktspace"] = file_tangent_disagreement(low)
    return record
