"""Where the bake's device time goes: each bake kernel, launched once over a whole 4096² image,
next to bare-ray kernels that isolate one cost at a time (output writes, origin gathers, ray
order), with each kernel's registers per thread. A diagnostic companion to `bench_all.py` (whose
numbers are the ones docs/benchmarks/history.md reports); warp + numpy only, procedural inputs.

    python scripts/profile_bake.py --device cuda:0 [--size 4096] [--grid 4] [--rings 512]

Rows (JSON lines): "registers" per kernel; "kernel" with best-of-3 device seconds and Mrays/s.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

import warp as wp
from bench_all import FRONT, REAR, bake_rays, bare_rays_part_kernel, best_time

import warpbump.baking.chunks as chunks_module
from warpbump.baking.baker import _face_texel_size, _high_normals, _low_arrays, bake, high_mesh_bvh
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.geometry.atlas import UVRasterizer
from warpbump.geometry.tangents import compute_tangents
from warpbump.kernels import bake as bk
from warpbump.kernels import raster
from warpbump.runtime import transfer as _transfer
from warpbump.runtime.device import init_warp, resolve_device

wp.set_module_options({"enable_backward": False})


@wp.kernel
def bare_full_output_kernel(
    high: wp.uint64,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    front: float,
    rear: float,
    rays: bk.RaySlots,
):
    """Bare rays (compacted origins) writing what the baker's tracing kernel writes."""
    i = wp.tid()
    ray = bk.ray_of_slot(i, origins.shape[0], front, rear)
    q = wp.mesh_query_ray(high, origins[ray.k], directions[ray.k] * ray.sign, ray.max_t)
    bk.store_ray_hit(rays, i, q.result, q.face, q.u, q.v, q.t)


@wp.kernel
def trace_t_only_kernel(
    sample_face: wp.array(dtype=wp.int32),
    sample_bary: wp.array(dtype=wp.vec2f),
    low_positions: wp.array(dtype=wp.vec3),
    ray_normals: wp.array(dtype=wp.vec3),
    high: wp.uint64,
    front: float,
    rear: float,
    ray_t: wp.array(dtype=float),
):
    """The baker's tracing kernel (origins gathered from face + barycentrics) writing only t."""
    r = wp.tid()
    ray = bk.ray_of_slot(r, sample_face.shape[0], front, rear)
    f = sample_face[ray.k]
    if f < 0:
        return
    b = sample_bary[ray.k]
    q = wp.mesh_query_ray(
        high, bk.low_point(low_positions, f, b), bk.low_ray_normal(ray_normals, f, b) * ray.sign, ray.max_t
    )
    t = float(-1.0)
    if q.result:
        t = q.t
    ray_t[r] = t


@wp.kernel
def texel_faces_only_kernel(
    uv_mesh: wp.uint64, uvs: wp.array(dtype=wp.vec2d), width: int, counts: wp.array(dtype=wp.int32)
):
    """One UV-BVH query per texel alone (`raster.texel_faces`: what `locate_samples_kernel` did
    before the per-tile face lists), with its candidate count per texel."""
    i = wp.tid()
    xy = bk.tile_texel(i, 0, width, 0)
    counts[i] = raster.texel_faces(uv_mesh, uvs, xy[0], xy[1], width, width).count


def download(image: wp.array, dev) -> None:
    """Seconds to bring one device image to a host NumPy array: `.numpy()` (pageable), a fresh
    pinned array + copy, and a copy into a pinned array allocated beforehand."""
    row = {"section": "download", "mib": round(image.capacity / 2**20, 1)}
    row["numpy_s"] = round(best_time(image.numpy, dev, 3), 4)

    def pinned_fresh():
        host = wp.empty(image.shape, dtype=image.dtype, device="cpu", pinned=True)
        wp.copy(host, image)
        return host

    row["pinned_fresh_s"] = round(best_time(pinned_fresh, dev, 3), 4)
    host = wp.empty(image.shape, dtype=image.dtype, device="cpu", pinned=True)
    row["pinned_reused_s"] = round(best_time(lambda: wp.copy(host, image), dev, 3), 4)
    array = np.empty((image.capacity // 4,), dtype=np.float32)
    row["host_memcpy_s"] = round(
        best_time(lambda: np.copyto(array, host.numpy().reshape(-1).view(np.float32)), dev, 3), 4
    )
    row["staged_s"] = round(best_time(lambda: _transfer.download(image), dev, 3), 4)
    print(json.dumps(row), flush=True)


def upload(values: np.ndarray, dev) -> None:
    """Seconds to bring (N, 3) float64 host values to a device vec3 array: `astype` + `wp.array`
    (pageable) against `_transfer.upload` (cast on the way through pinned staging)."""
    row = {"section": "upload", "mib_float32": round(values.size * 4 / 2**20, 1)}
    row["plain_s"] = round(
        best_time(lambda: wp.array(values.astype(np.float32), dtype=wp.vec3, device=dev), dev, 3), 4
    )
    row["staged_s"] = round(best_time(lambda: _transfer.upload(values, wp.vec3, dev), dev, 3), 4)
    print(json.dumps(row), flush=True)


def bake_once(high, low, config: BakeConfig, dev) -> None:
    """The whole bake (after a small warm-up one): its stage and kernel seconds."""
    bake(high, low, BakeConfig(size=64, samples=config.samples, front=FRONT, rear=REAR, device=str(dev)))
    t = time.perf_counter()
    info = bake(high, low, config).info
    row = {
        "section": "bake",
        "wall": round(time.perf_counter() - t, 4),
        "seconds": {k: round(v, 4) for k, v in info["seconds"].items()},
        "kernel_seconds": {k: round(v, 4) for k, v in info["kernel_seconds"].items()},
        "download_seconds": round(info["download_seconds"], 4),
        "rays": info["rays_cast"],
        "chunks": info["chunks"],
    }
    print(json.dumps(row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--grid", type=int, default=4)
    ap.add_argument("--rings", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per kernel (after a warm-up)")
    ap.add_argument("--no-bake", action="store_true", help="skip the whole bake (e.g. under ncu)")
    args = ap.parse_args()
    init_warp()
    dev = resolve_device(args.device)
    print(
        json.dumps({"section": "tools", "ncu": shutil.which("ncu"), "nsys": shutil.which("nsys")}), flush=True
    )
    size, grid = args.size, args.grid
    low = procedural.uv_sphere(1.0, 16, 32)
    high = procedural.bumpy_sphere(args.rings, 2 * args.rings)
    config = BakeConfig(size=size, samples=grid, front=FRONT, rear=REAR, device=str(dev))
    if not args.no_bake:
        bake_once(high, low, config, dev)

    mesh = high_mesh_bvh(high, config, dev)
    la = _low_arrays(low, None, compute_tangents(low, config.tangent_basis), dev)
    uv = UVRasterizer(low, size, size, grid, dev)
    tile = int(bk.TILE)
    texels = (-(-size // tile) * tile) ** 2
    n = texels * grid * grid
    face = wp.empty(n, dtype=wp.int32, device=dev)
    bary = wp.empty(n, dtype=wp.vec2f, device=dev)
    coverage = wp.empty((size, size), dtype=wp.uint8, device=dev)
    ray_t = wp.empty(2 * n, dtype=float, device=dev)
    rays = chunks_module.ray_slots(
        wp.empty(2 * n, dtype=wp.int32, device=dev), wp.empty(2 * n, dtype=wp.vec2f, device=dev), ray_t
    )
    counts = wp.empty(texels, dtype=wp.int32, device=dev)
    high_normals = wp.array(
        _high_normals(high, "auto").reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=dev
    )
    la["texel_size"] = wp.array(_face_texel_size(low, size, size), dtype=float, device=dev)
    out = {
        name: wp.empty((size, size), dtype=d, device=dev)
        for name, d in zip(
            ("normal_os", "normal_ts", "height", "status", "rays", "texel_size"),
            (wp.vec3, wp.vec3, float, wp.uint8, wp.int32, float),
            strict=True,
        )
    }
    images = chunks_module.texel_images(out)
    sources = chunks_module.normal_sources(la, mesh, high_normals, face_normals=False)
    origins, directions = bake_rays(low, mesh, size, grid, dev)
    n_rays = 2 * origins.shape[0]
    samples_in = [face, bary, la["positions"], la["ray_normals"]]
    order = bk.SampleOrder()
    order.lanes, order.morton = chunks_module.SAMPLE_LANES, int(chunks_module.SAMPLE_MORTON)

    def launch(kernel, dim, inputs, block=None):
        return lambda: wp.launch(
            kernel, dim=dim, inputs=inputs, device=dev, block_dim=block or chunks_module.TEXEL_BLOCK_DIM
        )

    rows = []
    repeat = args.repeat

    def measure(name, fn, rays=None, kernel=None, block=None):
        block = block or chunks_module.TEXEL_BLOCK_DIM
        sec = best_time(fn, dev, repeat)
        row = {"section": "kernel", "name": name, "block": block, "seconds": round(sec, 5)}
        if rays:
            row["mrays_per_s"] = round(rays / sec / 1e6, 1)
        if kernel is not None and dev.is_cuda:
            try:
                row.update(wp.get_cuda_kernel_properties(kernel, dev, block_dim=block))
            except Exception as exc:
                row["properties_error"] = str(exc)[:120]
        rows.append(row)
        print(json.dumps(row), flush=True)

    tile_faces = chunks_module.tile_faces_buffer(texels, dev)
    tiles = texels // int(bk.TILE_TEXELS)
    measure(
        "tile_faces",
        launch(bk.tile_faces_kernel, tiles, [uv.bvh_id, uv.uvs, 0, size, size, tile_faces]),
        kernel=bk.tile_faces_kernel,
    )
    measure(
        "locate",
        launch(
            bk.locate_samples_kernel,
            texels,
            [uv.bvh_id, uv.uvs, tile_faces, grid, 0, order, coverage, face, bary],
        ),
        kernel=bk.locate_samples_kernel,
    )
    measure(
        "texel_faces_only",
        launch(texel_faces_only_kernel, texels, [uv.bvh_id, uv.uvs, size, counts]),
        kernel=texel_faces_only_kernel,
    )
    trace_in = [*samples_in, mesh.id, FRONT, REAR, rays]
    for block in (64, 128, 256):
        measure(
            "trace_rays",
            launch(bk.trace_rays_kernel, 2 * n, trace_in, block),
            n_rays,
            bk.trace_rays_kernel,
            block,
        )
        measure(
            "bare",
            launch(
                bare_rays_part_kernel, n_rays, [mesh.id, origins, directions, FRONT, REAR, 0, ray_t], block
            ),
            n_rays,
            bare_rays_part_kernel,
            block,
        )
    measure(
        "bare_full_output",
        launch(
            bare_full_output_kernel,
            n_rays,
            [mesh.id, origins, directions, FRONT, REAR, rays],
            64,
        ),
        n_rays,
        bare_full_output_kernel,
        64,
    )
    measure(
        "trace_t_only",
        launch(trace_t_only_kernel, 2 * n, [*samples_in, mesh.id, FRONT, REAR, ray_t], 64),
        n_rays,
        trace_t_only_kernel,
        64,
    )
    wp.launch(bk.trace_rays_kernel, dim=2 * n, inputs=trace_in, device=dev, block_dim=64)
    repair_count = wp.zeros(1, dtype=wp.int32, device=dev)
    repair_texels = wp.empty(texels, dtype=wp.int32, device=dev)
    sample_rays = wp.empty(1, dtype=wp.int32, device=dev)
    texel_in = [grid * grid, 0, order, 0]  # samples, first tile row, layout, per-sample searches

    def reduce():
        repair_count.zero_()
        launch(
            bk.reduce_texels_kernel,
            texels,
            [*texel_in, face, bary, rays, sample_rays, sources, images, repair_count, repair_texels],
        )()

    measure("reduce", reduce, kernel=bk.reduce_texels_kernel)
    repair_in = [
        *texel_in,
        repair_count,
        repair_texels,
        face,
        bary,
        rays,
        sample_rays,
        la["positions"],
        sources,
    ]
    repair_in += [FRONT, REAR, 0, 0, 1, 0, images]  # nearest policy, no back-face rejection, nudges
    measure("repair", launch(bk.repair_texels_kernel, texels, repair_in), kernel=bk.repair_texels_kernel)
    print(json.dumps({"section": "repair_queue", "texels": int(repair_count.numpy()[0])}), flush=True)
    if dev.is_cuda:
        download(out["normal_os"], dev)
        upload(high.corner_normals.reshape(-1, 3), dev)
    print(json.dumps({"section": "done", "valid_samples": origins.shape[0], "samples": n}), flush=True)


if __name__ == "__main__":
    main()
