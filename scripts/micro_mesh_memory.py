"""How much host memory the ground truth's micro-mesh takes while it is built, per triangle:
the figure behind `warpbump.shading.ground_truth.MICRO_HOST_BYTES_PER_FACE`.

Each case runs in a fresh process (the peak resident memory, ru_maxrss, only grows): a height
map on a plane or a UV sphere, the micro-mesh built at subdivision 2 on the CPU device, and the
growth of the peak over the process's peak before the build, divided by the triangles.

    python scripts/micro_mesh_memory.py [--sizes 128 256 512] [--device cuda:0]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CASE = r"""
import json, resource, sys, time
import numpy as np
sys.path.insert(0, sys.argv[3])
from warpbump.geometry import procedural
from warpbump.shading.renderer import Renderer, SurfaceMaps
import warp as wp
res, kind, device = int(sys.argv[1]), sys.argv[2], sys.argv[4]
mesh = procedural.plane(2.0, 1) if kind == "plane" else procedural.uv_sphere(1.0, 16, 32)
h = (0.5 + 0.5 * np.sin(np.arange(res * res).reshape(res, res) * 0.01)).astype(np.float32)
maps = SurfaceMaps.from_height(h, 0.05, 2.0 / res, wrap=False, device=device)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
renderer = Renderer(mesh, maps, device=device)
dev = wp.get_device(device)
wp.synchronize_device(dev)
free_before = dev.free_memory if dev.is_cuda else 0
t = time.perf_counter()
micro = renderer.micro_mesh()
faces = micro["mesh"].n_faces
wp.synchronize_device(dev)
# what the device holds for it: its free memory before and after (CUDA's pool keeps freed
# temporaries, so this counts what the build reserved, an upper bound of what it keeps)
device_bytes = free_before - dev.free_memory if dev.is_cuda else 0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"case": kind, "size": res, "faces": faces, "seconds": time.perf_counter() - t,
                  "peak_growth_bytes": peak - before, "bytes_per_face": (peak - before) / faces,
                  "device_bytes_per_face": device_bytes / faces}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 512])
    ap.add_argument("--device", default="cpu", help="Warp device the micro-mesh is built for")
    args = ap.parse_args()
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    rows = []
    for kind in ("plane", "sphere"):
        for size in args.sizes:
            out = subprocess.run(
                [sys.executable, "-c", CASE, str(size), kind, root, args.device],
                capture_output=True,
                text=True,
                check=True,
            )
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            r = rows[-1]
            print(
                f"{kind:6s} {size:5d}²: {r['faces'] / 1e6:6.2f} M triangles, {r['seconds']:6.1f} s, "
                f"host peak +{r['peak_growth_bytes'] / 2**30:5.2f} GiB = "
                f"{r['bytes_per_face']:5.0f} B/triangle"
                + (f", device {r['device_bytes_per_face']:5.0f} B/triangle" if args.device != "cpu" else "")
            )


if __name__ == "__main__":
    main()
