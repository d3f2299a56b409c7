"""Ambient occlusion's speed against its ceiling: the AO bake of a ~1M-triangle high mesh (the
bake benchmark's bumpy sphere, onto a 912-triangle UV sphere of 20 rings × 24 segments) at
SIZE² × N×N samples × RAYS rays, beside a bare kernel that casts as many occlusion rays, one
`mesh_query_ray` per thread and nothing else, from the same hit points (the bake's position
map) about the same normals.

    python scripts/bench_ao.py [--device cuda:0] [--size 4096] [--samples 2] [--rays 64]

Prints one JSON line (best of --repeat each): the AO bake's seconds and the same bake's without
AO, the occlusion rays over the time AO adds, the occlusion stage's kernel seconds, the bare
kernel's seconds and rays/s, the device and the commit.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from warpbump.baking.baker import bake
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.kernels import bake as bake_kernels
from warpbump.runtime.device import resolve_device


@wp.kernel
def bare_occlusion_rays_kernel(
    high: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    rays_per_point: int,
    distance: float,
    open_out: wp.array(dtype=wp.int32),
):
    """The ceiling: thread t casts ray t % rays_per_point of point t // rays_per_point, cosine
    weighted about its normal (`kernels.bake.occlusion_direction`), and stores whether it is open."""
    t = wp.tid()
    p = t // rays_per_point
    r = t - p * rays_per_point
    n = normals[p]
    d = bake_kernels.occlusion_direction(n, r, rays_per_point, wp.vec2(0.37, 0.61), 1.0)
    q = wp.mesh_query_ray(high, points[p] + n * 1.0e-4, d, distance)
    open_out[t] = wp.where(q.result, 0, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--samples", type=int, default=2)
    ap.add_argument("--rays", type=int, default=64)
    ap.add_argument(
        "--rings", type=int, default=512, help="bumpy_sphere(rings, 2·rings): 512 → 1.05M triangles"
    )
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    dev = resolve_device(args.device)
    high = procedural.bumpy_sphere(args.rings, 2 * args.rings)
    low = procedural.uv_sphere(1.0, 20, 24)
    base = dict(size=args.size, samples=args.samples, front=0.1, rear=0.1, device=dev.alias)
    config = BakeConfig(**base, maps=("ao",), ao_rays=args.rays, ao_distance=0.5)
    best_stage, best_total, rays_cast, info = float("inf"), float("inf"), 0, {}
    for _ in range(args.repeat + 1):  # the first compiles and warms up
        maps = bake(high, low, config)
        info = maps.info
        best_stage = min(best_stage, info["kernel_seconds"]["occlusion"])
        best_total = min(best_total, info["seconds"]["total"])
    without = float("inf")
    for _ in range(args.repeat):
        plain = bake(high, low, BakeConfig(**base, maps=("normal_object",)))
        without = min(without, plain.info["seconds"]["total"])
    plain = bake(high, low, BakeConfig(**base, maps=("normal_object", "position")))
    rays_cast = info["rays_cast"] - plain.info["rays_cast"]  # the occlusion rays alone
    covered = (plain.coverage == 1) & ~plain.miss
    points = wp.array(plain.position[covered].astype(np.float32), dtype=wp.vec3, device=dev)
    normals = wp.array(plain.normal_object[covered].astype(np.float32), dtype=wp.vec3, device=dev)
    per_point = args.rays * args.samples**2  # each texel's samples' rays, from its mean hit
    n_rays = len(points) * per_point
    # each worker's launches reuse one output buffer
    outs = [wp.empty(min(n_rays, 1 << 30), dtype=wp.int32, device=dev) for _ in range(workers_of(dev))]
    bvh = high_bvh(high, dev)
    # on a CPU, one launch per core (Warp runs a CPU launch on one thread), as the bake does;
    # on CUDA launches of at most 2^30 rays (a launch's size is a 32-bit integer)
    workers = workers_of(dev)
    bounds = np.linspace(0, len(points), workers + 1).astype(int)
    step = max(1, (1 << 30) // per_point)

    def cast(k: int) -> None:
        for lo in range(int(bounds[k]), int(bounds[k + 1]), step):
            hi = min(lo + step, int(bounds[k + 1]))
            wp.launch(
                bare_occlusion_rays_kernel,
                dim=(hi - lo) * per_point,
                inputs=[bvh.id, points[lo:hi], normals[lo:hi], per_point, 0.5],
                outputs=[outs[k][: (hi - lo) * per_point]],
                device=dev,
            )

    bare = float("inf")
    for _ in range(args.repeat + 1):
        wp.synchronize_device(dev)
        t = time.perf_counter()
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(cast, range(workers)))
        wp.synchronize_device(dev)
        bare = min(bare, time.perf_counter() - t)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    print(
        json.dumps(
            {
                "device": dev.name,
                "commit": commit or None,
                "high_triangles": high.n_faces,
                "size": args.size,
                "samples_per_texel": args.samples**2,
                "rays_per_sample": args.rays,
                # kernel time of the occlusion stage (on a CPU summed over its worker threads)
                "ao_stage_kernel_seconds": best_stage,
                "ao_rays_cast": rays_cast,
                "bake_seconds": best_total,
                "bake_without_ao_seconds": without,
                # the occlusion rays over the wall time AO adds to the bake
                "ao_mrays_per_second": rays_cast / max(best_total - without, 1e-9) / 1e6,
                "bare_rays": n_rays,
                "bare_seconds": bare,
                "bare_mrays_per_second": n_rays / bare / 1e6,
            }
        )
    )


def workers_of(dev) -> int:
    return 1 if dev.is_cuda else (os.cpu_count() or 1)


_BVH = {}


def high_bvh(high, dev):
    """The high mesh's BVH for the bare kernel (built once)."""
    if dev.alias not in _BVH:
        points = wp.array(high.positions.astype(np.float32), dtype=wp.vec3, device=dev)
        indices = wp.array(high.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev)
        _BVH[dev.alias] = (wp.Mesh(points=points, indices=indices), points, indices)
    return _BVH[dev.alias][0]


if __name__ == "__main__":
    main()
