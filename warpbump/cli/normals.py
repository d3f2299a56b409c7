"""`warpbump normals-from-height HEIGHT --out NORMAL`: a tangent-space normal map from a height map."""

from __future__ import annotations

import argparse
import time

from ..types import BorderMode, InputError
from .common import HelpFormatter, add_normal_map_output_options, check_png_options


def add_parser(sub) -> None:
    nfh = sub.add_parser(
        "normals-from-height",
        help="turn a height map into a tangent-space normal map",
        description="Central differences of a height map give a tangent-space normal per texel: "
        "N = (2Δx, 0, h(x+1,y) − h(x−1,y)) × (0, 2Δy, h(x,y+1) − h(x,y−1)). The height is read "
        "as grey (the first channel of a colour image), in [0, 1] for PNG or raw values for EXR.",
        epilog="examples:\n  warpbump normals-from-height height.png --out normal.png --strength 4\n"
        "  warpbump normals-from-height disp.exr --out n.png --units world --texel-size 0.001\n"
        "  warpbump normals-from-height --demo --out demo_normal.png",
        formatter_class=HelpFormatter,
    )
    nfh.add_argument("height", nargs="?", help="height map (.png 8/16-bit or .exr)")
    nfh.add_argument("--demo", action="store_true", help="use the built-in procedural height field")
    nfh.add_argument("--out", "-o", required=True, help="output normal map (.png or .exr)")
    nfh.add_argument(
        "--strength",
        type=float,
        default=1.0,
        help="height scale: with --units texels, a height step of 1 equals `strength` texels (default 1)",
    )
    nfh.add_argument(
        "--units",
        choices=("texels", "world"),
        default="texels",
        help="texels: height × strength is measured in texels (default); world: height is in "
        "world units and --texel-size gives the texel spacing",
    )
    nfh.add_argument(
        "--texel-size",
        type=float,
        default=None,
        help="world units per texel for --units world (default 1/width)",
    )
    nfh.add_argument(
        "--border",
        choices=[b.value for b in BorderMode],
        default="wrap",
        help="outside the image: wrap (tiling textures, default) or clamp",
    )
    add_normal_map_output_options(nfh)
    nfh.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: Warp's)")


def cmd_normals_from_height(args: argparse.Namespace) -> int:
    from ..baking import height_normals as heightfield
    from ..io import images

    if args.demo == bool(args.height):
        raise InputError("give either a height map file or --demo")
    check_png_options(args, args.out)
    if args.demo:
        height = heightfield.demo_height_field(512)
        source = "built-in demo height field"
    else:
        height = images.read_image(args.height)
        if height.ndim == 3:
            height = height[..., 0]
        source = args.height
    texel = None
    if args.units == "world":
        ts = args.texel_size if args.texel_size is not None else 1.0 / height.shape[1]
        texel = (ts, ts)
    elif args.texel_size is not None:
        raise InputError("--texel-size only applies with --units world")
    start = time.perf_counter()
    normals = heightfield.normals_from_height(
        height,
        strength=args.strength,
        units=args.units,
        texel_size=texel,
        border=args.border,
        device=args.device,
    )
    write_normal_map(args.out, normals, args)
    h, w = height.shape
    print(
        f"{args.out}: {w}×{h} normal map from {source} ({args.green.upper()} green, "
        f"{depth_text(args)}) in {time.perf_counter() - start:.2f} s"
    )
    return 0


def write_normal_map(out: str, normals, args: argparse.Namespace) -> None:
    from ..encoding import encode_normals
    from ..io import images

    rgb = encode_normals(normals, green=args.green)
    if str(out).lower().endswith(".png"):
        images.write_image(out, rgb, bit_depth=args.bit_depth, dither=args.dither)
    else:
        images.write_image(out, rgb)


def depth_text(args: argparse.Namespace) -> str:
    if str(args.out).lower().endswith(".exr"):
        return "EXR float"
    return f"{args.bit_depth}-bit PNG" + (", dithered" if args.dither else "")
