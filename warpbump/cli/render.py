"""`warpbump render SCENE.toml` and `warpbump demo`: run a scene file (the demo: the showcase)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..types import InputError, values
from .common import HelpFormatter, size_arg


def add_parser(sub) -> None:
    rs = sub.add_parser(
        "render",
        help="run a scene file: bake, shade every mode, compare with the ground truth, check displacement",
        description="Run everything a scene file (scenes/*.toml, see scenes/README.md) asks: bake the "
        "maps (reused when up to date), render each camera view in each mode, compare the modes with "
        "ground_truth, displace and check a mesh; writes images, maps, a contact sheet, report.json "
        "and report.md.",
        epilog="example:\n  warpbump render scenes/bricks.toml --out out/bricks --size 320x240",
        formatter_class=HelpFormatter,
    )
    rs.add_argument("scene", help="scene file (.toml)")
    rs.add_argument("--out", default=None, help="output directory (default: the scene's output.directory)")
    rs.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: the scene's)")
    rs.add_argument("--modes", nargs="+", default=None, help="render only these modes")
    rs.add_argument("--size", default=None, metavar="WxH", help="override the image size")
    rs.add_argument(
        "--samples", type=int, choices=(1, 2, 4, 8), default=None, help="override the samples per pixel (N×N)"
    )
    rs.add_argument("--bake-size", type=int, default=None, help="override the bake's texture size")
    rs.add_argument("--force", action="store_true", help="bake again even if the maps are up to date")

    demo = sub.add_parser(
        "demo",
        help="run the built-in showcase scene (no input files needed) and say where the pictures are",
        description="Bake a bumpy sphere onto a plain one, render it in every shading mode (and the "
        "ray-traced ground truth) from the front and along a turntable, and report each mode's error. "
        "One to two minutes on two CPU cores; seconds on a GPU.",
    )
    demo.add_argument("--out", default="warpbump-demo", help="output directory (default ./warpbump-demo)")
    demo.add_argument("--size", default="320x240", help="image size (default 320x240)")
    demo.add_argument("--bake-size", type=int, default=512, help="texture size of the bake (default 512)")
    demo.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: Warp's)")


def cmd_render(args: argparse.Namespace) -> int:
    from ..runtime.device import resolve_device
    from ..scene.load import load_scene
    from ..scene.run import RunOptions, run_scene
    from ..types import ShadingMode

    scene = load_scene(args.scene)
    size = size_arg(args.size) if args.size else None
    if args.bake_size is not None and args.bake_size < 1:
        raise InputError(f"--bake-size must be ≥ 1, got {args.bake_size}")
    if args.bake_size is not None and scene.bake is None:
        raise InputError(f"--bake-size: scene {scene.name!r} has no [bake]")
    if args.device:
        resolve_device(args.device)
    if args.modes:
        bad = [m for m in args.modes if m not in values(ShadingMode)]
        if bad:
            raise InputError(f"unknown mode {bad[0]!r}; modes: {', '.join(values(ShadingMode))}")
    start = time.perf_counter()
    options = RunOptions(
        out_dir=Path(args.out) if args.out else None,
        device=args.device,
        modes=tuple(args.modes) if args.modes else None,
        size=size,
        samples=args.samples,
        bake_size=args.bake_size,
        force=args.force,
    )
    run_scene(scene, options, progress=lambda msg: print(f"  {msg}", flush=True))
    out = Path(args.out) if args.out else scene.output.directory
    print(f"{scene.name}: done in {time.perf_counter() - start:.1f} s; see {out / 'report.md'}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from importlib import resources

    from ..scene.load import load_scene
    from ..scene.run import RunOptions, run_scene

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"demo output {out} exists and is not a directory")
    size = size_arg(args.size)
    if args.bake_size < 1:
        raise InputError(f"--bake-size must be ≥ 1, got {args.bake_size}")
    start = time.perf_counter()
    with resources.as_file(resources.files("warpbump") / "scenes" / "showcase.toml") as path:
        scene = load_scene(path)
    print(f"warpbump demo: the showcase scene ({scene.description}) at {size[0]}×{size[1]}")
    options = RunOptions(out_dir=out, device=args.device, size=size, samples=1, bake_size=args.bake_size)
    run_scene(scene, options, progress=lambda msg: print(f"  {msg}", flush=True))
    print(f"done in {time.perf_counter() - start:.1f} s. Pictures:")
    print(f"  {out / 'sheet_front.png'}   every shading mode side by side")
    print(f"  {out / 'renders'}/          each mode, from the front and along an 8-frame turntable")
    print(f"  {out / 'maps'}/             the baked normal, height and horizon maps")
    print(f"  {out / 'report.md'}         timings and every mode's error against the ground truth")
    return 0
