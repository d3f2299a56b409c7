"""`warpbump shade MESH --maps DIR --mode MODE --out IMG`: render a mesh with its maps."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..config import ShadeConfig
from ..types import InputError
from .common import HelpFormatter, ProgressMeter, add_setting_flags, add_up_flag, given_settings


def add_parser(sub) -> None:
    sh = sub.add_parser(
        "shade",
        help="render a mesh with its maps in any mapping mode (normal, bump, parallax, pom, relief, ...)",
        description="Per-pixel ray-traced rendering of MESH with the maps of a bake directory "
        "(height, normal_tangent, normal_object, horizon). Writes the image (sRGB PNG, or linear EXR) "
        "and, with --aovs, depth / world normal / UV / shadow passes as EXR next to it.",
        epilog="modes: " + ", ".join(m.value for m in _shading_modes()) + "\n"
        "example:\n  warpbump shade low.obj --maps maps --mode pom --camera 0,-2,1.5 --light 0.5,-0.3,1 "
        "--out pom.png",
        formatter_class=HelpFormatter,
    )
    sh.add_argument("mesh", help="the low mesh (with UVs) the maps belong to")
    add_up_flag(sh, "--mesh-up", "mesh")
    sh.add_argument("--maps", required=True, help="directory of maps, as written by 'warpbump bake'")
    sh.add_argument("--out", "-o", required=True, help="output image (.png sRGB or .exr linear)")
    sh.add_argument(
        "--camera",
        default=None,
        metavar="X,Y,Z",
        help="eye position (default: in front of and above the mesh's bounding box)",
    )
    sh.add_argument(
        "--target", default=None, metavar="X,Y,Z", help="look-at point (default: the mesh's centre)"
    )
    sh.add_argument("--up", default="0,0,1", metavar="X,Y,Z", help="up direction (default 0,0,1)")
    sh.add_argument("--fov", type=float, default=None, help="vertical field of view, degrees (default 40)")
    sh.add_argument(
        "--ortho",
        type=float,
        default=None,
        metavar="HEIGHT",
        help="orthographic camera with this film height (mesh units)",
    )
    sh.add_argument("--size", default="640x480", metavar="WxH", help="image size (default 640x480)")
    sh.add_argument("--samples", type=int, default=1, help="N: N×N samples per pixel (default 1)")
    sh.add_argument(
        "--light",
        action="append",
        default=None,
        metavar="X,Y,Z",
        help="directional light towards X,Y,Z; 'point:X,Y,Z' for a point light (repeatable)",
    )
    sh.add_argument("--albedo", default=None, help="albedo texture (PNG = sRGB, EXR = linear)")
    sh.add_argument(
        "--aovs", action="store_true", help="also write depth, normal, uv and shadow passes (EXR)"
    )
    add_setting_flags(sh, ShadeConfig)


def cmd_shade(args: argparse.Namespace) -> int:
    import numpy as np

    from ..config import Camera, Light, ShadeConfig
    from ..encoding import linear_to_srgb
    from ..io import images
    from ..io.files import atomic_outputs, check_output_file
    from ..io.maps import baked_for, load_maps
    from ..io.meshes import load_mesh
    from ..shading.renderer import shade
    from ..types import ShadingMode

    out = Path(args.out)
    if args.ortho is not None and args.fov is not None:
        raise InputError("--fov is for perspective cameras; --ortho sets the film height instead")
    if out.suffix.lower() not in (".png", ".exr"):
        raise InputError(f"unsupported image format {out.suffix or '(none)'} for {out}; use .png or .exr")
    stem = out.with_suffix("")
    aovs = ("depth", "normal", "uv", "shadow") if args.aovs else ()
    aov_paths = [Path(f"{stem}_{aov}.exr") for aov in aovs]
    for path in [out, *aov_paths]:  # before any work
        check_output_file(path)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise InputError(f"--size must look like 640x480, got {args.size!r}") from None
    mesh = load_mesh(args.mesh, up=args.mesh_up)
    maps = load_maps(args.maps, albedo=args.albedo)
    mismatch = baked_for(args.maps, mesh)
    if mismatch:
        print(f"warpbump shade: warning: {mismatch}", file=sys.stderr)
    lo, hi = mesh.bounds()
    centre = (lo + hi) / 2
    extent = float(np.linalg.norm(hi - lo))
    target = _vec3_arg("--target", args.target) if args.target else tuple(centre)
    eye = (
        _vec3_arg("--camera", args.camera)
        if args.camera
        else tuple(centre + np.array([0, -1.2, 0.9]) * extent)
    )
    lights = []
    for text in args.light or ["0.5,-0.3,1"]:
        if text.startswith("point:"):
            lights.append(Light(direction=None, position=_vec3_arg("--light", text[6:])))
        else:
            lights.append(Light(direction=_vec3_arg("--light", text)))
    camera = Camera(
        position=eye,
        target=target,
        up=_vec3_arg("--up", args.up),
        fov=40.0 if args.fov is None else args.fov,
        orthographic=args.ortho is not None,
        ortho_height=args.ortho if args.ortho is not None else 2.0,
        width=width,
        height=height,
        samples=args.samples,
    )
    config = ShadeConfig(**given_settings(args, ShadeConfig))
    meter = None
    if config.mode == ShadingMode.GROUND_TRUTH:  # tens of seconds on a CPU for a large map
        print("building the ground truth's displaced micro-mesh ...", file=sys.stderr, flush=True)
        meter = ProgressMeter("micro-mesh", delay=0.0)
    image = shade(mesh, maps, camera, lights, config, progress=meter.update if meter else None)
    if meter is not None:
        meter.close()
    files = [linear_to_srgb(image.color) if out.suffix.lower() == ".png" else image.color]
    if args.aovs:
        depth = np.where(np.isfinite(image.depth), image.depth, 0.0).astype(np.float32)
        uv = np.dstack([image.uv, np.zeros_like(image.uv[..., :1])])
        files += [depth, image.normal, uv, image.shadow]
    # all or nothing: a failed write leaves every earlier file as it was
    with atomic_outputs([out, *aov_paths]) as temps:
        for tmp, data in zip(temps, files, strict=True):
            images.write_image(tmp, data, **({"bit_depth": 8} if tmp.suffix.lower() == ".png" else {}))
    print(
        f"{out}: {width}×{height} {config.mode.value} render in {1000 * image.info['seconds']:.1f} ms "
        f"on {image.info['device']} ({image.info['device_name']})"
    )
    build = image.info.get("micro_mesh_build")
    if build is not None:
        estimate = build["estimate"]
        print(
            f"ground truth: a {image.info['micro_faces'] / 1e6:.2f} M-triangle micro-mesh built in "
            f"{build['seconds']:.1f} s; estimated {estimate['host_bytes'] / 2**30:.2f} GiB of host memory"
            + (
                f" and {estimate['device_bytes'] / 2**30:.2f} GiB on the device"
                if estimate["device_bytes"]
                else ""
            )
            + f"; this process's peak resident memory {build['peak_resident_bytes'] / 2**30:.2f} GiB"
        )
    for note in image.info.get("notes", []):
        print(f"note: {note}")
    return 0


def _shading_modes():
    from ..types import ShadingMode

    return list(ShadingMode)


def _vec3_arg(name: str, text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(map(math.isfinite, values)):
        raise InputError(f"{name} needs three comma-separated numbers X,Y,Z, got {text!r}")
    return values
