"""Bake throughput benchmark: warpbump's baker against the bare ray-query ceiling.

A procedural bumpy sphere (~1M triangles by default, no download) is baked onto a 960-triangle
UV sphere at 2048² texels × 4 sub-samples. The same rays (origin on the low surface, ± the
smoothed normal, the front/rear distances) are then cast by a kernel that does nothing but
``wp.mesh_query_ray``: the engine's own limit, so the baker's overhead is a ratio.

Needs only warp and numpy (runs on the GPU machines as is):

    python scripts/bench_bake.py [--device cuda:0] [--size 2048] [--samples 2] [--rings 512]

Compile time is excluded (one small warm-up bake first). Prints one JSON line per measurement.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import warp as wp

from warpbump import _warp, procedural
from warpbump.atlas import rasterize_texels
from warpbump.bake import BakeConfig, bake
from warpbump.kernels import bake as bake_kernels


def bare_ray_inputs(low, size: int, samples: int, device) -> tuple[np.ndarray, np.ndarray]:
    """Origins and smoothed-normal directions of every valid sample, as the baker computes them."""
    tm = rasterize_texels(low, size, samples=samples, device=device)
    ok = tm.face >= 0
    f = tm.face[ok]
    b = tm.bary[ok].astype(np.float64)
    w = np.stack([b[:, 0], b[:, 1], 1 - b[:, 0] - b[:, 1]], -1)[..., None]
    p = (low.corner_positions()[f] * w).sum(1)
    n = (low.smooth_corner_normals()[f] * w).sum(1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return p.astype(np.float32), n.astype(np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--samples", type=int, default=2, help="N of the N×N sub-sample grid (2 → 4 spp)")
    ap.add_argument("--rings", type=int, default=512, help="high sphere rings; triangles ≈ 4·rings²")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()

    dev = _warp.resolve_device(args.device)
    t0 = time.perf_counter()
    high = procedural.bumpy_sphere(args.rings, 2 * args.rings)
    low = procedural.uv_sphere(1.0, 16, 32)
    t_build = time.perf_counter() - t0
    front = rear = 0.06
    config = BakeConfig(
        size=args.size,
        samples=args.samples,
        front=front,
        rear=rear,
        device=str(dev),
        maps=("normal_tangent", "normal_object", "height", "coverage", "miss"),
    )
    bake(high, low, BakeConfig(size=64, samples=1, front=front, rear=rear, device=str(dev)))  # warm-up
    common = {
        "date": datetime.date.today().isoformat(),
        "device": dev.alias,
        "device_name": dev.name,
        "warp": wp.__version__,
        "high_triangles": high.n_faces,
        "low_triangles": low.n_faces,
        "size": args.size,
        "spp": args.samples**2,
    }
    print(json.dumps({"what": "inputs", "procedural_seconds": round(t_build, 3), **common}), flush=True)
    for _ in range(args.repeat):
        t = time.perf_counter()
        maps = bake(high, low, config)
        wall = time.perf_counter() - t
        info = maps.info
        print(
            json.dumps(
                {
                    "what": "bake",
                    "seconds_end_to_end": round(wall, 3),
                    "seconds_trace": round(info["seconds"]["trace"], 3),
                    "rays": info["rays_cast"],
                    "mrays_per_s": round(info["rays_cast"] / info["seconds"]["trace"] / 1e6, 3),
                    "miss_percent": info["miss_percent"],
                    "threads": info["threads"],
                    **common,
                }
            ),
            flush=True,
        )

    # the ceiling: the same rays, nothing but mesh_query_ray (both directions per sample)
    origins, dirs = bare_ray_inputs(low, args.size, args.samples, dev)
    points = wp.array(high.positions.astype(np.float32), dtype=wp.vec3, device=dev)
    indices = wp.array(high.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev)
    t = time.perf_counter()
    mesh = wp.Mesh(points=points, indices=indices)
    wp.synchronize_device(dev)
    t_bvh = time.perf_counter() - t
    o = wp.array(np.concatenate([origins, origins]), dtype=wp.vec3, device=dev)
    d = wp.array(np.concatenate([dirs, -dirs]), dtype=wp.vec3, device=dev)
    t_out = wp.empty(len(o), dtype=float, device=dev)
    # on CPU, split the launch over the same number of threads the baker uses (launches release
    # the GIL); on CUDA one launch fills the GPU
    workers = 1 if dev.is_cuda else (os.cpu_count() or 1)
    bounds = np.linspace(0, len(o), workers + 1).astype(int)

    def cast(k: int) -> None:
        a, b = bounds[k], bounds[k + 1]
        wp.launch(
            bake_kernels.bare_rays_kernel,
            dim=int(b - a),
            inputs=[mesh.id, o[a:b], d[a:b], front],
            outputs=[t_out[a:b]],
            device=dev,
        )

    cast(0)  # compile and warm up
    wp.synchronize_device(dev)
    best = None
    for _ in range(3):
        t = time.perf_counter()
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(cast, range(workers)))
        wp.synchronize_device(dev)
        elapsed = time.perf_counter() - t
        best = elapsed if best is None else min(best, elapsed)
    print(
        json.dumps(
            {
                "what": "bare_mesh_query_ray",
                "rays": len(o),
                "seconds": round(best, 4),
                "mrays_per_s": round(len(o) / best / 1e6, 3),
                "bvh_build_seconds": round(t_bvh, 3),
                "threads": workers,
                **common,
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()
