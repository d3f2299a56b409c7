"""`warpbump check MESH [--height H --scale S]`: self-intersections and folds of a (displaced) mesh."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from ..io.meshes import MESH_EXTENSIONS
from ..types import InputError
from .common import MESH_FILES, HelpFormatter, add_up_flag


def add_parser(sub) -> None:
    ck = sub.add_parser(
        "check",
        help="find self-intersections of a mesh, or of a mesh displaced by a height map",
        description="Without --height the mesh is checked as given (displaced geometry from any tool). "
        "With --height the mesh is tessellated (--subdivide L levels, or --edge-length E), displaced "
        "along its smoothed normals by scale·(h − mid_level), and checked; folds are also predicted "
        "from curvature before the check. Exit code 0: clean, 1: intersections found, 2: bad input.",
        epilog="example:\n  warpbump check rock.obj --height rock_h.png --scale 0.05 --subdivide 3 "
        "--report r.json --screenshot r.png",
        formatter_class=HelpFormatter,
    )
    ck.add_argument("mesh", help=f"mesh file ({MESH_FILES})")
    add_up_flag(ck, "--mesh-up", "mesh")
    ck.add_argument("--height", default=None, help="height map to displace by (.png or .exr)")
    ck.add_argument(
        "--scale", type=float, default=None, help="displacement scale in mesh units (with --height)"
    )
    ck.add_argument("--mid-level", type=float, default=None, help="height that does not move (default 0)")
    group = ck.add_mutually_exclusive_group()
    group.add_argument(
        "--subdivide", type=int, default=None, metavar="L", help="uniform 1→4 subdivision levels"
    )
    group.add_argument(
        "--edge-length",
        type=float,
        default=None,
        metavar="E",
        help="adaptive subdivision to edges ≤ E mesh units",
    )
    ck.add_argument("--report", default=None, help="write a JSON report (face ids and pairs)")
    ck.add_argument("--screenshot", default=None, help="write a PNG of the diagnostics (offscreen)")
    ck.add_argument(
        "--save-mesh",
        default=None,
        help=f"write the checked mesh, displaced when --height is given ({MESH_FILES})",
    )
    ck.add_argument(
        "--show",
        action="store_true",
        help="open an interactive pyvista window (needs a display; else use --screenshot)",
    )
    ck.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: Warp's)")


def cmd_check(args: argparse.Namespace) -> int:
    import numpy as np

    from ..config import DisplaceConfig
    from ..displacement.check import displace_and_check
    from ..io.files import atomic_output, check_output_file
    from ..io.meshes import load_mesh, save_mesh

    for path in (args.report, args.screenshot, args.save_mesh):
        if path:
            check_output_file(path)
    if args.screenshot and Path(args.screenshot).suffix.lower() != ".png":
        raise InputError(f"--screenshot writes a PNG: name it .png, got {args.screenshot}")
    if args.save_mesh and Path(args.save_mesh).suffix.lower() not in MESH_EXTENSIONS:
        raise InputError(
            f"--save-mesh: unsupported mesh format {Path(args.save_mesh).suffix or '(none)'}; "
            f"use one of {', '.join(MESH_EXTENSIONS)}"
        )
    given = [
        a
        for a, v in (
            ("--scale", args.scale),
            ("--mid-level", args.mid_level),
            ("--subdivide", args.subdivide),
            ("--edge-length", args.edge_length),
        )
        if v is not None
    ]
    if args.height is None and given:
        raise InputError(f"{given[0]} needs --height")
    if args.edge_length is not None and not (math.isfinite(args.edge_length) and args.edge_length > 0):
        raise InputError(f"--edge-length must be > 0 mesh units, got {args.edge_length}")
    if args.subdivide is not None and args.subdivide < 0:
        raise InputError(f"--subdivide must be ≥ 0 levels, got {args.subdivide}")
    mid_level = 0.0 if args.mid_level is None else args.mid_level
    if args.scale is not None and not math.isfinite(args.scale):
        raise InputError(f"--scale must be a finite number of mesh units, got {args.scale}")
    if args.height is not None and args.scale is None:
        raise InputError("--height needs --scale (mesh units)")
    if args.show:
        from ..viz.intersections import can_show_windows

        if not can_show_windows():
            raise InputError("--show needs a display (DISPLAY is not set): use --screenshot FILE.png")
    start = time.perf_counter()
    height = None
    if args.height is not None:
        from ..io import images

        height = images.read_image(args.height)
        if height.ndim == 3:
            height = height[..., 0]
    result = displace_and_check(
        load_mesh(args.mesh, up=args.mesh_up),
        height,
        scale=args.scale,
        mid_level=mid_level,
        config=DisplaceConfig(levels=args.subdivide, edge_length=args.edge_length),
        device=args.device,
    )
    mesh, report = result.mesh, result.report
    elapsed = time.perf_counter() - start
    data = report.to_json()
    data.update({"file": str(args.mesh), "faces": mesh.n_faces, "seconds_total": elapsed})
    predicted = result.predicted
    if result.prediction is not None:
        data["prediction"] = result.prediction_summary()
    if args.report:
        with atomic_output(args.report) as tmp:
            tmp.write_text(json.dumps(data, indent=2) + "\n")
    if args.save_mesh:
        save_mesh(mesh, args.save_mesh)
    if args.screenshot or args.show:
        from ..viz.intersections import show_diagnostics

        show_diagnostics(
            mesh,
            report.face_flags,
            pairs=report.pairs,
            predicted=predicted,
            screenshot=args.screenshot,
            show=args.show,
            title=Path(args.mesh).name,
        )
    folds = "" if predicted is None else f", {int(np.count_nonzero(predicted))} predicted-fold faces"
    print(
        f"{args.mesh}: {mesh.n_faces} faces, {report.n_intersecting_faces} intersecting faces in "
        f"{len(report.pairs)} pairs, {result.flipped_faces} flipped{folds}, "
        f"{elapsed:.2f} s on {report.device}"
    )
    # a folded (flipped) surface is as broken as an intersecting one; degenerate faces are only reported
    return 1 if result.broken.any() else 0
