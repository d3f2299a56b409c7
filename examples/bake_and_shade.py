"""Bake a high-poly mesh onto a low-poly one and shade the result, all in memory.

The data flow of warpbump from the public API alone (`import warpbump as wb`): a bumpy sphere
(the high mesh) is baked onto a plain UV sphere (the low mesh) — tangent- and object-space normal
maps, the signed height and the horizon map — then the low mesh is rendered with those maps in
parallax occlusion mapping and compared with the ray-traced ground truth of the same maps,
without writing the maps to disk. With ``--out`` the render and the maps are written too.

Run::

    python examples/bake_and_shade.py [--device cpu|cuda:0] [--size 256] [--out DIR] [--headless]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import warpbump as wb
from warpbump.geometry import procedural


def bake_and_shade(size: int = 256, device: str | None = None, width: int = 320, height: int = 240):
    """Bake at `size`² texels and render `width`×`height` pixels in POM and the ground truth;
    returns (maps, pom image, ground-truth image, PSNR of POM against the truth in dB)."""
    high = procedural.bumpy_sphere(128, 256, amplitude=0.04, frequency=6)
    low = procedural.uv_sphere(1.0, 24, 48)
    maps_to_bake = (*wb.BakeConfig().maps, "horizon")
    config = wb.BakeConfig(size=size, samples=2, front=0.08, rear=0.08, maps=maps_to_bake, device=device)
    maps = wb.bake(high, low, config)

    renderer = wb.Renderer(low, wb.SurfaceMaps.from_mapset(maps), device=device)  # no files between
    camera = wb.Camera(position=(0.0, -3.2, 1.4), width=width, height=height, samples=2)
    lights = [wb.Light(direction=(0.5, -0.6, 0.7))]
    metrics, images = wb.mode_errors(renderer, camera, lights, wb.ShadeConfig(), modes=[wb.ShadingMode.POM])
    return maps, images["pom"], images["ground_truth"], metrics["pom"]["psnr_db"]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default=None, help="Warp device (cpu, cuda:0); default: Warp's")
    parser.add_argument("--size", type=int, default=256, help="bake size in texels")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--out", type=Path, default=None, help="also write the render and the maps here")
    parser.add_argument("--headless", action="store_true", help="no window (this example opens none)")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    maps, pom, truth, psnr = bake_and_shade(args.size, args.device, args.width, args.height)
    print(
        f"baked {maps.info['width']}×{maps.info['height']} × {maps.info['samples_per_texel']} spp "
        f"(coverage {maps.info['coverage_percent']:.1f} %), rendered pom at {psnr:.1f} dB PSNR "
        f"against the ground truth, {time.perf_counter() - start:.1f} s incl. compile"
    )
    if args.out is not None:
        from warpbump.encoding import linear_to_srgb

        wb.save_maps(maps, args.out / "maps")
        wb.write_image(args.out / "pom.png", linear_to_srgb(pom.color), bit_depth=8)
        wb.write_image(args.out / "ground_truth.png", linear_to_srgb(truth.color), bit_depth=8)
        print(f"wrote {args.out.resolve()}/: maps/, pom.png, ground_truth.png")
    return {"maps": maps, "pom": pom, "ground_truth": truth, "psnr_db": psnr}


if __name__ == "__main__":
    main()
