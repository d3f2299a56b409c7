"""Shading throughput: every mode at 1920×1080 on the brick test scene.

The scene (a 2×2 plane with the built-in 512² brick height field, scale 0.08, camera at 30°
elevation filling most of the frame) is procedural. Each mode is rendered once to compile and
warm up, then `--repeat` times; the best time is reported (ms/frame and Mpixels/s), one JSON line
per mode. Needs only warp and numpy. `bench_all.py --only shade` measures the same scene.

    python scripts/bench_shade.py [--device cuda:0] [--size 1920x1080] [--repeat 5]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

import warp as wp
from bench_all import brick_scene  # the same scene as the full benchmark

from warpbump.config import ShadeConfig
from warpbump.types import ShadingMode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--res", type=int, default=512, help="height map resolution")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--modes", nargs="*", default=None)
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    t0 = time.perf_counter()
    renderer, cam, lights = brick_scene(width, height, args.res, args.device)
    setup = time.perf_counter() - t0
    modes = (
        [ShadingMode(m) for m in args.modes]
        if args.modes
        else [m for m in ShadingMode if m != ShadingMode.NORMAL_OBJECT]
    )
    dev = renderer.device
    common = {
        "date": datetime.date.today().isoformat(),
        "device": dev.alias,
        "device_name": dev.name,
        "warp": wp.__version__,
        "width": width,
        "height": height,
        "height_map": args.res,
    }
    print(json.dumps({"what": "setup", "seconds": round(setup, 3), **common}), flush=True)
    for mode in modes:
        config = ShadeConfig(mode=mode)
        first = renderer.render(cam, lights, config)  # compile, build the micro-mesh, warm up
        times = [renderer.render(cam, lights, config).info["seconds"] for _ in range(args.repeat)]
        best = min(times)
        print(
            json.dumps(
                {
                    "what": "shade",
                    "mode": mode.value,
                    "ms_per_frame": round(1000 * best, 3),
                    "mpixels_per_s": round(width * height / best / 1e6, 2),
                    "coverage": round(float(first.hit.mean()), 3),
                    **common,
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
