"""The `warpbump` command line: argument parsing → API → io. No numerics of its own.

Every user mistake (missing file, corrupt input, impossible setting) ends with one line on stderr
and exit code 2; nothing is left half-written.
"""

from __future__ import annotations

import argparse
import contextlib
import enum
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

from ..config import BakeConfig, Kind, SettingField, ShadeConfig, settings_of
from ..io.meshes import MESH_EXTENSIONS
from ..types import BorderMode, GreenConvention, InputError, MapName, WarpbumpError, values

EPILOG = """\
conventions: UV (0,0) is the bottom-left of a texture, image row 0 is its top;
normal maps are linear (never sRGB), rgb = n/2 + 1/2, OpenGL green (+Y up)
unless --green dx. Run 'warpbump COMMAND --help' for the options of a command."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Wraps description paragraphs to the terminal but keeps indented lines (examples) as written."""

    def _fill_text(self, text, width, indent):
        import textwrap

        out = []
        for block in text.split("\n"):
            if block.startswith("  ") or not block.strip():
                out.append(indent + block)
            else:
                out.append(textwrap.fill(block, width, initial_indent=indent, subsequent_indent=indent))
        return "\n".join(out)


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line on stderr (and exit code 2), like every other
    user error of warpbump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


_MESH_FILES = " ".join(MESH_EXTENSIONS)  # the formats io.meshes reads and writes


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="warpbump",
        description="Surface detail for real-time graphics on NVIDIA Warp: bake, shade, displace.",
        epilog=EPILOG,
        formatter_class=HelpFormatter,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"warpbump {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    info = sub.add_parser(
        "info",
        help="describe a mesh: counts, bounds, UV charts, overlaps, degenerate faces, tangent frames",
        description=f"Load a mesh ({_MESH_FILES}) and report what a baker needs to know: "
        "vertex/triangle/polygon counts, bounds, UV charts and their texture-space use, "
        "overlapping (stacked or mirrored) UV shells, degenerate and zero-UV-area faces, and "
        "problems of its MikkTSpace tangent frame.",
    )
    info.add_argument("mesh", help=f"mesh file ({_MESH_FILES})")
    info.add_argument(
        "--size",
        type=int,
        default=1024,
        help="texel resolution used to measure UV coverage and overlaps (default 1024)",
    )
    info.add_argument("--auto-uv", action="store_true", help="unwrap with xatlas when the mesh has no UVs")
    info.add_argument("--json", action="store_true", help="print the report as JSON")
    info.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: Warp's)")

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
    _add_normal_map_output_options(nfh)
    nfh.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: Warp's)")

    bk = sub.add_parser(
        "bake",
        help="bake a high-poly mesh onto a low-poly mesh's UV atlas (normal, height, masks)",
        description="For every texel of the low mesh's UV atlas (and each N×N sub-sample) rays search "
        "along the low mesh's smoothed normal, in front and behind within --front/--rear (or from a "
        "--cage towards the low surface), for the closest hit on the high mesh. Writes tangent-space "
        "(MikkTSpace) and object-space normal maps, a height map (signed distance in mesh units, EXR, "
        "plus a normalised 16-bit PNG), coverage and miss masks, and bake.json with every setting "
        "and statistic.",
        epilog="example:\n"
        "  warpbump bake --high sculpt.obj --low game.obj --out maps --size 2048 --samples 2",
        formatter_class=HelpFormatter,
    )
    bk.add_argument("--high", required=True, help="high-poly mesh (source of detail)")
    bk.add_argument("--low", required=True, help="low-poly mesh with UVs (target)")
    bk.add_argument("--out", "-o", required=True, help="output directory")
    bk.add_argument(
        "--cage",
        default=None,
        help="cage mesh with the low mesh's topology: rays go from the cage towards the low surface",
    )
    _add_setting_flags(bk, BakeConfig)
    _add_normal_map_output_options(bk)
    bk.add_argument("--quiet", "-q", action="store_true", help="no progress display")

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
    _add_setting_flags(sh, ShadeConfig)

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
    ck.add_argument("mesh", help=f"mesh file ({_MESH_FILES})")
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
        help=f"write the checked mesh, displaced when --height is given ({_MESH_FILES})",
    )
    ck.add_argument(
        "--show",
        action="store_true",
        help="open an interactive pyvista window (needs a display; else use --screenshot)",
    )
    ck.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: Warp's)")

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
    return parser


def _add_setting_flags(parser: argparse.ArgumentParser, config: type) -> None:
    """One flag per field of `config` that has one (`warpbump.config.Setting.flag`), with its
    doc, choices and default as help. Every flag defaults to None, "not given": the command
    passes only the given ones to `config`, whose own defaults stay the only ones."""
    for f in settings_of(config):
        if f.flag is None:
            continue
        s = f.setting
        kw = {"dest": f.name, "default": None}
        if f.type == "bool":
            kw["action"] = "store_true"
        elif s.kind == Kind.MAPS:
            kw.update(nargs="+", metavar="MAP")
        elif s.closed_set is not None:
            kw["choices"] = values(s.closed_set)
        elif s.kind is None:
            kw["type"] = int if f.type.startswith("int") else float
            if s.choices is not None:
                kw["choices"] = s.choices
        # (a padding, "full" or texels, and a device name are parsed by the command)
        if s.metavar:
            kw["metavar"] = s.metavar
        parser.add_argument(f.flag, help=_flag_help(f).replace("%", "%%"), **kw)


def _flag_help(f: SettingField) -> str:
    s = f.setting
    if f.type == "bool":
        return s.doc
    if s.kind == Kind.MAPS:
        return f"{s.doc}: {' '.join(values(MapName))} (default: all but horizon)"
    default = f.default.value if isinstance(f.default, enum.Enum) else f.default
    return f"{s.doc} (default: {(s.default_doc or _flag_text(default)).replace('`', '')})"


def _flag_text(value) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


def _given_settings(args: argparse.Namespace, config: type) -> dict:
    """The settings of `config` given on the command line (flags left out are None)."""
    given = {f.name: getattr(args, f.name) for f in settings_of(config) if f.flag}
    return {k: tuple(v) if isinstance(v, list) else v for k, v in given.items() if v is not None}


def _add_normal_map_output_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--green",
        choices=[g.value for g in GreenConvention],
        default="gl",
        help="green channel: gl = OpenGL/Blender/glTF +Y (default), dx = DirectX/Unreal −Y",
    )
    parser.add_argument(
        "--bit-depth", type=int, choices=(8, 16), default=16, help="PNG bit depth (default 16)"
    )
    parser.add_argument("--dither", action="store_true", help="dither when writing 8-bit PNG")


# ------------------------------------------------------------------------------ commands
def cmd_info(args: argparse.Namespace) -> int:
    report = mesh_report(args.mesh, size=args.size, auto_uv=args.auto_uv, device=args.device)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_report(report))
    return 0


def mesh_report(path: str, *, size: int = 1024, auto_uv: bool = False, device: str | None = None) -> dict:
    """Everything `warpbump info` prints, as a JSON-ready dict."""
    import numpy as np

    from ..geometry import atlas, tangents
    from ..io.meshes import load_mesh

    mesh = load_mesh(path)
    lo, hi = mesh.bounds()
    diag = mesh.diagnose()
    report: dict = {
        "file": str(path),
        "vertices": mesh.n_vertices,
        "triangles": mesh.n_faces,
        "polygons": mesh.n_polygons,
        "bounds": {"min": lo.tolist(), "max": hi.tolist(), "diagonal": float(np.linalg.norm(hi - lo))},
        "normals": "from file (per corner)" if mesh.has_normals else "none in file (smooth normals computed)",
        "degenerate_faces": _ids(diag.degenerate_faces),
        "unused_vertices": diag.unused_vertices,
        "warnings": list(mesh.metadata.get("warnings", [])),
    }
    if not mesh.has_uvs and not auto_uv:
        report["uv"] = None
        report["warnings"].append("no texture coordinates: baking needs UVs (use --auto-uv to generate them)")
        return report
    mesh, info = atlas.ensure_uvs(mesh, auto_uv=auto_uv, resolution=size)
    diag = mesh.diagnose()
    texels = atlas.rasterize_texels(mesh, size, device=device)
    overlaps = atlas.find_overlaps(mesh, texels)
    report["uv"] = {
        "source": info.source,
        "charts": info.n_charts,
        "uv_area": info.uv_area,
        "texel_utilisation": float(np.count_nonzero(texels.covered)) / texels.covered.size,
        "resolution": size,
        "faces_outside_unit_square": info.outside_unit_square,
        "zero_uv_area_faces": _ids(diag.zero_uv_area_faces),
        "mirrored_faces": len(diag.mirrored_uv_faces),
        "overlaps": {
            "texels": overlaps.texels,
            "fraction": overlaps.fraction,
            "chart_pairs": [
                {"charts": pair.tolist(), "kind": "mirrored" if m else "stacked"}
                for pair, m in zip(overlaps.chart_pairs, overlaps.mirrored, strict=True)
            ][:50],
        },
    }
    if info.xatlas_utilization is not None:
        report["uv"]["xatlas_utilisation"] = info.xatlas_utilization
    frame = tangents.compute_tangents(mesh)
    report["tangent_frame"] = tangents.tangent_frame_problems(mesh, frame)
    return report


def _ids(ids, limit: int = 20) -> dict:
    ids = [int(i) for i in ids]
    return {"count": len(ids), "first": ids[:limit]}


def format_report(r: dict) -> str:
    lines = [
        f"{r['file']}",
        f"  geometry   {r['vertices']} vertices, {r['triangles']} triangles from {r['polygons']} polygons",
        "  bounds     min ({}) max ({}), diagonal {:.6g}".format(
            ", ".join(f"{v:.6g}" for v in r["bounds"]["min"]),
            ", ".join(f"{v:.6g}" for v in r["bounds"]["max"]),
            r["bounds"]["diagonal"],
        ),
        f"  normals    {r['normals']}",
        f"  degenerate {_count_line(r['degenerate_faces'])}",
    ]
    uv = r.get("uv")
    if uv:
        ov = uv["overlaps"]
        kinds = {p["kind"] for p in ov["chart_pairs"]}
        lines += [
            f"  uv         {uv['charts']} chart(s) ({uv['source']}), UV area {uv['uv_area']:.4f}, "
            f"{100 * uv['texel_utilisation']:.1f}% of texels used at {uv['resolution']}²",
            f"  uv faces   zero-area {_count_line(uv['zero_uv_area_faces'])}; "
            f"mirrored {uv['mirrored_faces']}; "
            f"outside [0,1]² {uv['faces_outside_unit_square']}",
            f"  overlaps   {ov['texels']} texels ({100 * ov['fraction']:.2f}% of covered)"
            + (
                f", {len(ov['chart_pairs'])} chart pair(s): {', '.join(sorted(kinds))}"
                if ov["texels"]
                else ""
            ),
        ]
        tf = r["tangent_frame"]
        lines.append("  tangents   " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in tf.items()))
    for w in r["warnings"]:
        lines.append(f"  warning    {w}")
    return "\n".join(lines)


def _count_line(d: dict) -> str:
    if not d["count"]:
        return "none"
    more = " …" if d["count"] > len(d["first"]) else ""
    return f"{d['count']} (faces {', '.join(map(str, d['first']))}{more})"


def cmd_normals_from_height(args: argparse.Namespace) -> int:
    from ..baking import height_normals as heightfield
    from ..io import images

    if args.demo == bool(args.height):
        raise InputError("give either a height map file or --demo")
    _check_png_options(args, args.out)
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
    _write_normal_map(args.out, normals, args)
    h, w = height.shape
    print(
        f"{args.out}: {w}×{h} normal map from {source} ({args.green.upper()} green, "
        f"{_depth_text(args)}) in {time.perf_counter() - start:.2f} s"
    )
    return 0


def _write_normal_map(out: str, normals, args: argparse.Namespace) -> None:
    from ..encoding import encode_normals
    from ..io import images

    rgb = encode_normals(normals, green=args.green)
    if str(out).lower().endswith(".png"):
        images.write_image(out, rgb, bit_depth=args.bit_depth, dither=args.dither)
    else:
        images.write_image(out, rgb)


def _depth_text(args: argparse.Namespace) -> str:
    if str(args.out).lower().endswith(".exr"):
        return "EXR float"
    return f"{args.bit_depth}-bit PNG" + (", dithered" if args.dither else "")


def cmd_demo(args: argparse.Namespace) -> int:
    from importlib import resources

    from ..scene.format import load_scene
    from ..scene.run import RunOptions, run_scene

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"demo output {out} exists and is not a directory")
    size = _size_arg(args.size)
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


def _size_arg(text: str) -> tuple[int, int]:
    try:
        size = tuple(int(v) for v in text.lower().split("x"))
    except ValueError:
        size = ()
    if len(size) != 2 or min(size) < 1:
        raise InputError(f"size must look like 640x480, got {text!r}")
    return size


def cmd_bake(args: argparse.Namespace) -> int:
    from ..baking.baker import bake
    from ..io.files import check_output_directory
    from ..io.maps import save_maps
    from ..io.meshes import load_mesh

    given = _given_settings(args, BakeConfig)
    if args.padding is not None:
        given["padding"] = (
            None if str(args.padding).lower() == "full" else _int_arg("--padding", args.padding)
        )
    if not str(args.out).strip():
        raise InputError("--out must name a directory")
    _check_png_options(args, None)
    if args.horizon_distance is not None and "horizon" not in (args.maps or ()):
        raise InputError("--horizon-distance applies to the horizon map: add --maps ... horizon")
    config = BakeConfig(**given, green=GreenConvention(args.green))
    out = check_output_directory(args.out)  # before the bake, not after it
    high = load_mesh(args.high)
    low = load_mesh(args.low)
    cage = load_mesh(args.cage) if args.cage else None
    meter = ProgressMeter("baking", enabled=not args.quiet)
    maps = bake(high, low, config, cage=cage, progress=meter.update)
    meter.close()
    save_maps(maps, out, green=args.green, bit_depth=args.bit_depth, dither=args.dither)
    i = maps.info
    print(
        f"{out}: {i['width']}×{i['height']} × {i['samples_per_texel']} spp, "
        f"coverage {i['coverage_percent']:.1f}%, "
        f"miss {i['miss_percent']:.3f}%, {i['rays_cast'] / 1e6:.2f} Mrays in {i['seconds']['total']:.2f} s "
        f"({i['mrays_per_second']:.2f} Mrays/s) on {i['device']} ({i['device_name']})"
    )
    if maps.unwrapped_low is not None:
        print(f"{out / 'low_unwrapped.obj'}: the low mesh with the xatlas UV atlas these maps use")
    for warning in i["warnings"]:
        print(f"warpbump bake: warning: {warning}", file=sys.stderr)
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    import numpy as np

    from ..displacement.check import displace_and_check
    from ..io.files import atomic_output, check_output_file
    from ..io.meshes import MESH_EXTENSIONS, load_mesh, save_mesh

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
        load_mesh(args.mesh),
        height,
        scale=args.scale,
        mid_level=mid_level,
        levels=args.subdivide,
        edge_length=args.edge_length,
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
    mesh = load_mesh(args.mesh)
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
    config = ShadeConfig(**_given_settings(args, ShadeConfig))
    if config.mode == ShadingMode.GROUND_TRUTH:  # tens of seconds on a CPU for a large map
        print("building the ground truth's displaced micro-mesh ...", file=sys.stderr, flush=True)
    image = shade(mesh, maps, camera, lights, config)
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
    for note in image.info.get("notes", []):
        print(f"note: {note}")
    return 0


def _check_png_options(args: argparse.Namespace, out: str | None) -> None:
    """--dither makes sense for 8-bit PNG only, --bit-depth for PNG only: refuse the rest
    instead of ignoring it."""
    if out is not None and not str(out).lower().endswith(".png") and args.bit_depth != 16:
        raise InputError("--bit-depth applies to PNG output only")
    if args.dither and args.bit_depth != 8:
        raise InputError("--dither applies to 8-bit PNG output (add --bit-depth 8)")


def _int_arg(name: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise InputError(f"{name} must be an integer or 'full', got {text!r}") from None


class ProgressMeter:
    """A one-line progress display on stderr, shown only for work that lasts over a second and
    only on a terminal (CI logs and pipes stay clean)."""

    def __init__(self, label: str, *, enabled: bool = True, delay: float = 1.0):
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()
        self.delay = delay
        self.shown = False

    def update(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.start
        if not self.enabled or elapsed < self.delay:
            return
        frac = done / max(total, 1)
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  {elapsed:6.1f} s, ~{eta:5.1f} s left"
        )
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 79 + "\r")
            sys.stderr.flush()


def cmd_render(args: argparse.Namespace) -> int:
    from ..runtime.device import resolve_device
    from ..scene.format import load_scene
    from ..scene.run import RunOptions, run_scene
    from ..types import ShadingMode, values

    scene = load_scene(args.scene)
    size = _size_arg(args.size) if args.size else None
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


COMMANDS = {
    "bake": cmd_bake,
    "shade": cmd_shade,
    "check": cmd_check,
    "render": cmd_render,
    "info": cmd_info,
    "normals-from-height": cmd_normals_from_height,
    "demo": cmd_demo,
}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a usage error (already printed, one line)
        return int(stop.code or 0)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        with _terminate_as_exit(args.command):
            return COMMANDS[args.command](args)
    except WarpbumpError as exc:
        print(f"warpbump {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"warpbump {args.command}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:  # numpy's _ArrayMemoryError too: the job is too big for this machine
        print(
            f"warpbump {args.command}: error: out of memory; use a smaller size or fewer samples",
            file=sys.stderr,
        )
        return 2


@contextlib.contextmanager
def _terminate_as_exit(command: str):
    """SIGTERM (a job scheduler, `timeout`, `kill`) unwinds like an exception, so the writers'
    cleanup runs and no staging folder or temporary file is left; exit status 128 + 15."""
    if threading.current_thread() is not threading.main_thread():  # only there can it be set
        yield
        return

    def stop(signum, _frame):
        print(f"warpbump {command}: terminated", file=sys.stderr)
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
