"""Self-intersection throughput on a ≥ 1M-triangle displaced mesh.

The mesh is `procedural.bumpy_sphere(rings, segments)` (default 512 × 1024 = 1,046,528 triangles;
``--rings 1582 --segments 3164`` gives 10,004,568): a unit UV sphere displaced radially by
amplitude·sin(f·x)·cos(f·y)·sin(f·z), checked against the undisplaced `uv_sphere` of the same
tessellation as the reference (so the FLIPPED test runs too). A small mesh is checked first so
kernel compilation is excluded; then the big mesh is checked `--repeat` times per BVH
constructor. One JSON line per run and a "best" line per constructor: seconds (whole check), its
phases (upload, prepare = device kernels for the centre / float32 BVH points / int32 indices /
face flags, BVH build, pairs = the pair search kernels and their read-back, host), triangles/s, candidate
pairs (narrow-phase tests) and the pairs found. A last line times `predict_folds` (NumPy) on the
same displacement (``--no-predict`` skips it). Needs only warp and numpy.

    python scripts/bench_intersect.py [--device cuda:0] [--rings 512] [--segments 1024]
        [--amplitude 0.03] [--frequency 5] [--repeat 3]
        [--bvh-constructor default|sah|median|lbvh|cubql ...] [--bvh-leaf-size N]
        [--pair-search fused|split] [--threads N ...] [--no-predict]

``--bvh-constructor sah lbvh cubql`` compares builders on one mesh ("default" is Warp's choice:
lbvh on CUDA, sah on the CPU); a builder this Warp cannot make is reported as an "error" line.
``--threads 1 2`` compares CPU thread counts of the pair search in one run.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import warp as wp

from warpbump.displacement.intersect import (
    BVH_CONSTRUCTORS,
    PAIR_SEARCHES,
    check_self_intersections,
    predict_folds,
)
from warpbump.geometry import procedural
from warpbump.runtime.device import init_warp, resolve_device
from warpbump.types import InputError


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None, help="Warp device (default: Warp's default device)")
    ap.add_argument("--rings", type=int, default=512)
    ap.add_argument("--segments", type=int, default=1024)
    ap.add_argument("--amplitude", type=float, default=0.03)
    ap.add_argument("--frequency", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--bvh-constructor",
        nargs="+",
        default=["default"],
        choices=["default", *BVH_CONSTRUCTORS],
        help="BVH builder(s) to time, in turn (default: Warp's default for the device)",
    )
    ap.add_argument(
        "--bvh-leaf-size", type=int, default=None, help="triangles per leaf (default: the check's)"
    )
    ap.add_argument(
        "--pair-search", choices=PAIR_SEARCHES, default=None, help="fused or split (default: the device's)"
    )
    ap.add_argument(
        "--threads",
        type=int,
        nargs="*",
        default=[None],
        help="CPU threads of the pair search (default: one per core)",
    )
    ap.add_argument("--no-predict", action="store_true", help="skip the predict_folds timing")
    args = ap.parse_args()

    init_warp()
    device = resolve_device(args.device)
    common = {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "device": str(device),
        "device_name": device.name,
        "host": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "warp": wp.__version__,
    }

    t0 = time.perf_counter()
    mesh = procedural.bumpy_sphere(
        args.rings, args.segments, amplitude=args.amplitude, frequency=args.frequency
    )
    reference = procedural.uv_sphere(1.0, args.rings, args.segments)
    build = time.perf_counter() - t0
    n = mesh.n_faces
    print(
        json.dumps(
            {
                **common,
                "stage": "setup",
                "triangles": n,
                "vertices": mesh.n_vertices,
                "mesh_build_seconds": build,
            }
        ),
        flush=True,
    )

    t0 = time.perf_counter()
    small = procedural.bumpy_sphere(8, 16)
    check_self_intersections(small, reference=procedural.uv_sphere(1.0, 8, 16), device=str(device))
    print(
        json.dumps(
            {**common, "stage": "warmup", "compile_and_small_check_seconds": time.perf_counter() - t0}
        ),
        flush=True,
    )

    for name, threads in itertools.product(args.bvh_constructor, args.threads):
        constructor = None if name == "default" else name
        best = None
        for run in range(args.repeat):
            try:
                report = check_self_intersections(
                    mesh,
                    reference=reference,
                    device=str(device),
                    bvh_constructor=constructor,
                    bvh_leaf_size=args.bvh_leaf_size,
                    pair_search=args.pair_search,
                    threads=threads,
                )
            except InputError as exc:
                print(
                    json.dumps({**common, "stage": "error", "bvh_constructor": name, "error": str(exc)}),
                    flush=True,
                )
                break
            t = report.timings
            row = {
                **common,
                "stage": "check",
                "run": run,
                "bvh_constructor": report.bvh_constructor,
                "bvh_leaf_size": args.bvh_leaf_size,
                "triangles": n,
                "seconds": report.seconds,
                "triangles_per_second": n / report.seconds,
                "upload_seconds": t["upload"],
                "prepare_seconds": t["prepare"],
                "bvh_build_seconds": t["bvh"],
                "pair_search": report.pair_search,
                "threads": None if device.is_cuda else threads or os.cpu_count(),
                "pair_search_seconds": t["pairs"],
                "host_seconds": t["host"],
                "pair_search_triangles_per_second": n / t["pairs"],
                "candidate_pairs": report.n_candidate_pairs,
                "intersecting_pairs": len(report.pairs),
                "intersecting_faces": report.n_intersecting_faces,
                "flipped_faces": len(report.flipped_faces),
                "degenerate_faces": len(report.degenerate_faces),
                "pair_buffer_reruns": t["reruns"],
            }
            print(json.dumps(row), flush=True)
            if best is None or row["seconds"] < best["seconds"]:
                best = row
        if best is not None:
            print(json.dumps({**best, "stage": "best", "repeat": args.repeat}), flush=True)

    if args.no_predict:
        return
    # the fold predictor on the same displacement (radial offset = along the sphere's normals)
    t0 = time.perf_counter()
    displacement = np.linalg.norm(mesh.positions, axis=1) - 1.0
    prediction = predict_folds(reference, displacement)
    print(
        json.dumps(
            {
                **common,
                "stage": "predict_folds",
                "triangles": n,
                "seconds": time.perf_counter() - t0,
                "largest_safe_strength": prediction.largest_safe_strength
                if np.isfinite(prediction.largest_safe_strength)
                else None,
                "predicted_fold_faces": int(prediction.folds_at(1.0).sum()),
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()
