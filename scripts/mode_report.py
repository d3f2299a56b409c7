"""Every shading mode against the ray-traced ground truth, on the brick and sinusoid test scenes.

Renders each mode and `ground_truth` (the displaced micro-mesh, real shadow rays) at 45° and
15° view elevation and writes, into --out (default out/mode_report):

* ``report.md`` and ``report.json``: PSNR, ꟻLIP, hit-UV error in texels, shadow agreement and
  render time per mode;
* ``<scene>_<elevation>.png``: the modes side by side, and under each its |colour error| heat map.

    python scripts/mode_report.py [--device cuda:0] [--size 320x240] [--out out/mode_report]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from warpbump.baking.height_normals import demo_height_field
from warpbump.config import Camera, Light, ShadeConfig
from warpbump.encoding import linear_to_srgb
from warpbump.geometry import procedural
from warpbump.io.sheets import heat_map, write_sheet
from warpbump.shading.compare import markdown_table, mode_errors
from warpbump.shading.renderer import Renderer, SurfaceMaps


def scenes(res: int) -> dict[str, np.ndarray]:
    yy, xx = np.mgrid[:res, :res] / res
    waves = (0.5 + 0.5 * np.sin(2 * np.pi * 4 * xx) * np.cos(2 * np.pi * 4 * yy)).astype(np.float32)
    return {"bricks": demo_height_field(res), "sinusoid": waves}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--res", type=int, default=128, help="height map resolution")
    ap.add_argument("--out", default="out/mode_report")
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    os.makedirs(args.out, exist_ok=True)
    plane = procedural.plane(2.0, 1)
    lights = [Light(direction=(0.5, -0.6, 0.7))]
    config = ShadeConfig(relief_linear=32)
    report, md = (
        {},
        [
            "# Shading modes against the ground truth",
            "",
            f"Plane 2×2 mesh units, height map {args.res}², scale 0.08, mid-level 1 (carved in), "
            f"{width}×{height} px, light (0.5, −0.6, 0.7), relief 32 + 6 steps, POM 8–32 layers.",
            "",
        ],
    )
    for name, h in scenes(args.res).items():
        maps = SurfaceMaps.from_height(
            h, 0.08, 2.0 / args.res, mid_level=1.0, horizon_directions=16, device=args.device
        )
        renderer = Renderer(plane, maps, device=args.device)
        for elevation in (45, 15):
            e = np.radians(elevation)
            cam = Camera(
                position=(0.0, -3 * np.cos(e), 3 * np.sin(e)),
                target=(0, 0, 0),
                fov=30,
                width=width,
                height=height,
            )
            metrics, images = mode_errors(renderer, cam, lights, config)
            key = f"{name}_{elevation}"
            report[key] = metrics
            dev = images["ground_truth"].info
            md.append(markdown_table(metrics, f"{name}, {elevation}° elevation ({dev['device_name']})"))
            gt = images["ground_truth"]
            tiles = [(m, linear_to_srgb(img.color)) for m, img in images.items()]
            tiles += [
                (f"|error| {m}", heat_map(np.abs(img.color - gt.color).max(axis=-1), 0.25))
                for m, img in images.items()
                if m != "ground_truth"
            ]
            write_sheet(os.path.join(args.out, f"{key}.png"), tiles, columns=(len(images) + 1) // 2)
            print(md[-1], flush=True)
    with open(os.path.join(args.out, "report.md"), "w") as fh:
        fh.write("\n".join(md))
    with open(os.path.join(args.out, "report.json"), "w") as fh:
        json.dump(report, fh, indent=2)
    print(f"wrote {args.out}/report.md, report.json and the side-by-side pictures")


if __name__ == "__main__":
    main()
