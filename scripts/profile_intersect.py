"""Where the self-intersection check's time goes: each kernel of both pair searches (fused, and
split: count, scan, gather, check), launched on its own over the whole mesh, on LBVH trees with
leaves of 1 and 4, and the host → device copies of the inputs by each path. A diagnostic
companion to `bench_all.py` (whose whole-check numbers docs/benchmarks/history.md reports); warp + numpy
only, procedural inputs.

    python scripts/profile_intersect.py --device cuda:0 [--rings 512] [--repeat 5]

Rows (JSON lines): "kernel" (best device seconds of one kernel), "upload" (best seconds and
GB/s of the three input arrays: positions, faces, reference positions).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

import warp as wp
from bench_all import best_time

from warpbump.displacement import intersect
from warpbump.geometry import procedural
from warpbump.kernels import intersect as kern
from warpbump.runtime import transfer as _transfer
from warpbump.runtime.device import build_mesh, init_warp, resolve_device

wp.set_module_options({"enable_backward": False})


def emit(**row) -> None:
    print(json.dumps(row), flush=True)


def profile_uploads(mesh, reference, dev, repeat: int) -> None:
    items = [(mesh.positions, wp.vec3d), (mesh.faces, wp.vec3i), (reference.positions, wp.vec3d)]
    host = [np.ascontiguousarray(v, dtype=wp.dtype_to_numpy(t._wp_scalar_type_)) for v, t in items]
    mb = sum(h.nbytes for h in host) / 1e6

    def row(what, seconds):
        emit(
            section="upload",
            what=what,
            seconds=round(seconds, 5),
            mb=round(mb, 1),
            gb_per_s=round(mb / 1e3 / seconds, 1),
        )

    row("upload_many (the check's path)", best_time(lambda: _transfer.upload_many(items, dev), dev, repeat))
    row(
        "upload one array at a time",
        best_time(lambda: [_transfer.upload(v, t, dev) for v, t in items], dev, repeat),
    )
    row(
        "wp.array from pageable memory (pre-converted)",
        best_time(
            lambda: [wp.array(h, dtype=t, device=dev) for h, (_, t) in zip(host, items, strict=True)],
            dev,
            repeat,
        ),
    )
    if dev.is_cuda:
        pinned = [
            wp.empty(len(h), dtype=t, device="cpu", pinned=True)
            for h, (_, t) in zip(host, items, strict=True)
        ]
        device = [wp.empty(len(h), dtype=t, device=dev) for h, (_, t) in zip(host, items, strict=True)]
        row(
            "host copy into pinned memory alone",
            best_time(
                lambda: [np.copyto(p.numpy(), h) for p, h in zip(pinned, host, strict=True)], dev, repeat
            ),
        )
        row(
            "DMA from pinned memory alone",
            best_time(lambda: [wp.copy(d, p) for d, p in zip(device, pinned, strict=True)], dev, repeat),
        )


def launcher(kernel, dim: int, inputs: list, outputs: list, block_dim: int):
    return lambda: wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, block_dim=block_dim)


def profile_kernels(mesh, dev, repeat: int) -> None:
    n_faces = mesh.n_faces
    with wp.ScopedDevice(dev):
        points, faces = _transfer.upload_many([(mesh.positions, wp.vec3d), (mesh.faces, wp.vec3i)], dev)
        bounds = wp.array(np.stack([mesh.positions.min(axis=0), mesh.positions.max(axis=0)]), dtype=wp.vec3d)
        points32 = wp.empty(mesh.n_vertices, dtype=wp.vec3)
        wp.launch(kern.bvh_points, dim=mesh.n_vertices, inputs=[points, bounds], outputs=[points32])
        flags = wp.empty(n_faces, dtype=wp.uint8)
        counters = wp.zeros(3, dtype=wp.int64)
        wp.launch(
            kern.prepare_faces, dim=n_faces, inputs=[faces, points, points, 0], outputs=[flags, counters]
        )
        indices = wp.array(ptr=faces.ptr, dtype=wp.int32, shape=(3 * n_faces,), device=dev)
        for constructor, leaf in (("lbvh", 1), ("lbvh", 4)) if dev.is_cuda else (("sah", 4),):
            bvh, _ = build_mesh(points32, indices, constructor=constructor, leaf_size=leaf)
            tree = {"bvh": constructor, "leaf": leaf, "triangles": n_faces}
            profile_tree([bvh.id, points, bounds, faces, flags], counters, tree, dev, repeat)
            del bvh


def profile_tree(traverse: list, counters: wp.array, tree: dict, dev, repeat: int) -> None:
    """Each pair-search kernel alone on one BVH; `traverse` = the kernels' first five inputs."""
    _, points, _, faces, flags = traverse
    n_faces = len(flags)
    block = intersect.PAIR_BLOCK_DIM
    pairs = wp.empty(max(1024, n_faces), dtype=wp.vec2i)
    counts = wp.empty(n_faces, dtype=wp.int64)
    ends = wp.empty(n_faces, dtype=wp.int64)

    def row(kernel, fn, **extra):
        emit(section="kernel", kernel=kernel, **tree, seconds=round(best_time(fn, dev, repeat), 5), **extra)

    fused = launcher(kern.find_intersecting_pairs, n_faces, [*traverse, 0], [pairs, counters], block)
    row("find_intersecting_pairs (fused)", fused)
    row("count_candidates", launcher(kern.count_candidates, n_faces, traverse, [counts], block))
    row("array_scan", lambda: wp.utils.array_scan(counts, ends, inclusive=True))
    total = int(ends[n_faces - 1 :].numpy()[0])
    candidates = wp.empty(total, dtype=wp.vec2i)
    gather_inputs = [*traverse, counts, ends, wp.int64(0)]
    gather = launcher(kern.gather_candidates, n_faces, gather_inputs, [candidates], block)
    row("gather_candidates", gather, candidates=total)
    for b in sorted({64, 128, 256, block}):
        check = launcher(kern.check_candidates, total, [candidates, points, faces], [pairs, counters], b)
        row("check_candidates", check, block_dim=b, candidates=total)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None)
    ap.add_argument(
        "--rings", type=int, default=512, help="bumpy_sphere(rings, 2·rings): 512 gives 1.05M triangles"
    )
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per measurement (after a warm-up)")
    args = ap.parse_args()
    init_warp()
    dev = resolve_device(args.device)
    emit(section="environment", device=str(dev), device_name=dev.name, warp=wp.__version__)
    mesh = procedural.bumpy_sphere(args.rings, 2 * args.rings)
    reference = procedural.uv_sphere(1.0, args.rings, 2 * args.rings)
    profile_uploads(mesh, reference, dev, args.repeat)
    profile_kernels(mesh, dev, args.repeat)


if __name__ == "__main__":
    main()
