"""Host time to build the ground truth's displaced micro-mesh (NumPy, one thread).

The input is the showcase's: a UV sphere (radius 1, 32 rings × 64 segments) with a procedural
height map (sines plus seeded noise), displaced at `--subdivision` vertices per texel — the
`ground_truth` mode builds this once per renderer before its first frame. Reports, best of
`--repeat`, the two stages (`tessellate` to one texel / subdivision per edge, then `displace`) and
the whole `microsurface.displaced_micro_mesh`, one JSON line. Needs only numpy (and warpbump).

    python scripts/bench_micro_mesh.py [--map 512] [--subdivision 2] [--repeat 2]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np

from warpbump.displacement.displace import displace
from warpbump.geometry import procedural
from warpbump.geometry.tessellate import tessellate
from warpbump.shading.ground_truth import displaced_micro_mesh


def height_map(size: int) -> np.ndarray:
    """(size, size) heights in [0.2, 0.85]: a smooth pattern plus a little seeded noise."""
    y, x = np.mgrid[0:size, 0:size] / size
    noise = np.random.default_rng(1).random((size, size))
    return 0.5 + 0.3 * np.sin(12 * np.pi * x) * np.cos(10 * np.pi * y) + 0.05 * noise


def cpu_name() -> str:
    """The CPU's model name (Linux), else what `platform` knows."""
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    return f"{line.split(':', 1)[1].strip()}, {os.cpu_count()} cores"
    except OSError:
        pass
    return platform.processor() or platform.machine()


def commit() -> str:
    try:
        command = ["git", "rev-parse", "--short", "HEAD"]
        out = subprocess.run(command, capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def positive(text: str) -> int:
    """argparse type: an integer ≥ 1 (a one-line usage error otherwise)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {value}")
    return value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", type=positive, default=512, help="height map resolution (square)")
    ap.add_argument("--subdivision", type=positive, default=2, help="micro-mesh vertices per texel")
    ap.add_argument("--repeat", type=positive, default=2)
    args = ap.parse_args()
    base = procedural.uv_sphere(1.0, 32, 64)
    height = height_map(args.map)
    density = (args.map * args.subdivision, args.map * args.subdivision)
    best: dict[str, float] = {}
    faces = 0
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        smooth = base.replace(corner_normals=base.smooth_corner_normals())
        dense = tessellate(smooth, texel_density=density, max_levels=24)
        t1 = time.perf_counter()
        normals = dense.corner_normals
        displace(dense, height, scale=0.04, mid_level=0.5, keep_hard_edges=False, directions=normals)
        t2 = time.perf_counter()
        micro = displaced_micro_mesh(base, height, 0.04, 0.5, subdivision=args.subdivision)
        t3 = time.perf_counter()
        faces = micro.n_faces
        for stage, seconds in (("tessellate", t1 - t0), ("displace", t2 - t1), ("micro_mesh", t3 - t2)):
            best[stage] = min(best.get(stage, np.inf), seconds)
    print(
        json.dumps(
            {
                "what": "micro_mesh_build",
                "date": datetime.date.today().isoformat(),
                "cpu": cpu_name(),
                "commit": commit(),
                "map": args.map,
                "subdivision": args.subdivision,
                "faces": faces,
                **{f"{stage}_s": round(s, 2) for stage, s in best.items()},
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()
