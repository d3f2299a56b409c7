"""`warpbump bake --high H --low L --out DIR`: bake a high-poly mesh onto a low-poly mesh's UV atlas."""

from __future__ import annotations

import argparse
import sys

from ..config import BakeConfig
from ..types import GreenConvention, InputError
from .common import (
    HelpFormatter,
    ProgressMeter,
    add_normal_map_output_options,
    add_setting_flags,
    add_up_flag,
    check_png_options,
    given_settings,
    int_arg,
)


def add_parser(sub) -> None:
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
    bk.add_argument(
        "--write-cage",
        default=None,
        metavar="FILE",
        help="also write the cage the search distances imply: the low mesh pushed out by --front "
        "along the ray normals to FILE, and in by --rear to FILE's stem + _inner (any mesh format)",
    )
    bk.add_argument(
        "--groups",
        choices=("none", "name"),
        default="none",
        help="bake groups: name = bake each named part of the low file (OBJ o/g, glTF node) from "
        "the high file's part of the same name (Bolt_low ↔ Bolt_high) only, so no part's rays meet "
        "another part's detail (default: none, one high mesh)",
    )
    bk.add_argument(
        "--udim",
        action="store_true",
        help="the low mesh's UVs spread over UDIM tiles: bake one map set per tile, into "
        "OUT/1001, OUT/1002, … (tile 1001 + i + 10·j holds UVs [i, i+1) × [j, j+1))",
    )
    bk.add_argument(
        "--exr",
        action="store_true",
        help="also write every normal map and [0, 1] map as a float EXR beside its PNG",
    )
    add_up_flag(bk, "--high-up", "high")
    add_up_flag(bk, "--low-up", "low (and cage)")
    add_setting_flags(bk, BakeConfig)
    add_normal_map_output_options(bk)
    bk.add_argument("--quiet", "-q", action="store_true", help="no progress display")


def cmd_bake(args: argparse.Namespace) -> int:
    from ..baking.baker import bake
    from ..io.files import check_output_directory
    from ..io.maps import save_maps
    from ..io.meshes import load_mesh

    given = given_settings(args, BakeConfig)
    if args.padding is not None:
        given["padding"] = None if str(args.padding).lower() == "full" else int_arg("--padding", args.padding)
    if not str(args.out).strip():
        raise InputError("--out must name a directory")
    check_png_options(args, None)
    if args.horizon_distance is not None and "horizon" not in (args.maps or ()):
        raise InputError("--horizon-distance applies to the horizon map: add --maps ... horizon")
    config = BakeConfig(**given, green=GreenConvention(args.green))
    out = check_output_directory(args.out)  # before the bake, not after it
    cage_paths = None
    if args.write_cage:
        from ..baking.cage import inner_cage_path
        from ..io.files import check_output_file
        from ..io.meshes import MESH_EXTENSIONS

        if args.cage:
            raise InputError("--write-cage writes the cage --front/--rear imply; with --cage there is none")
        cage_paths = [check_output_file(args.write_cage), inner_cage_path(args.write_cage)]
        if cage_paths[0].suffix.lower() not in MESH_EXTENSIONS:
            raise InputError(f"--write-cage {args.write_cage}: use one of {', '.join(MESH_EXTENSIONS)}")
    high = load_mesh(args.high, up=args.high_up)
    low = load_mesh(args.low, up=args.low_up)
    cage = load_mesh(args.cage, up=args.low_up) if args.cage else None
    meter = ProgressMeter("baking", enabled=not args.quiet)
    if args.udim:
        if args.groups != "none" or cage_paths is not None:
            raise InputError("--udim cannot be combined with --groups or --write-cage yet")
        return _bake_udim(high, low, config, cage, out, args, meter)
    if args.groups == "name":
        from ..baking.groups import bake_groups, match_by_name
        from ..io.meshes import mesh_parts

        groups, unused = match_by_name(mesh_parts(high), low, mesh_parts(low))
        maps = bake_groups(groups, low, config, cage=cage, unused_high=unused, progress=meter.update)
    else:
        maps = bake(high, low, config, cage=cage, progress=meter.update)
    meter.close()
    save_maps(maps, out, green=args.green, bit_depth=args.bit_depth, dither=args.dither, exr=args.exr)
    i = maps.info
    print(
        f"{out}: {i['width']}×{i['height']} × {i['samples_per_texel']} spp, "
        f"coverage {i['coverage_percent']:.1f}%, "
        f"miss {i['miss_percent']:.3f}%, {i['rays_cast'] / 1e6:.2f} Mrays in {i['seconds']['total']:.2f} s "
        f"({i['mrays_per_second']:.2f} Mrays/s over its {i['seconds']['texels']:.2f} s of tracing) "
        f"on {i['device']} ({i['device_name']})"
    )
    for g in i.get("groups", []):
        print(
            f"  group {g['name']}: high {', '.join(g['high_parts'])} → low {', '.join(g['low_parts'])}, "
            f"{g['low_triangles']} low triangles, miss {g['miss_percent']:.3f}%"
        )
    normalized = i.get("height_normalized_range")
    if normalized is not None and normalized["setting"] != "auto":
        print(
            f"height_normalized.png spans {normalized['min']:.6g} … {normalized['max']:.6g} "
            f"(--height-range {normalized['setting']}); {normalized['clipped_percent']:.2f}% of "
            "the baked texels lie outside it and are clipped there (height.exr keeps them)"
        )
    if maps.unwrapped_low is not None:
        print(f"{out / 'low_unwrapped.obj'}: the low mesh with the xatlas UV atlas these maps use")
    if cage_paths is not None:
        from ..baking.cage import implied_cage
        from ..io.meshes import save_meshes

        search = i["search"]
        shells = implied_cage(maps.low_with_tangents, search["front"], search["rear"], config.ray_normals)
        save_meshes(list(zip(shells, cage_paths, strict=True)), up=low.metadata.get("up", "z"))
        print(
            f"{cage_paths[0]}, {cage_paths[1]}: the cage, the low mesh {search['front']:.6g} out and "
            f"{search['rear']:.6g} in along the ray normals ({config.ray_normals.value})"
        )
    for warning in i["warnings"]:
        print(f"warpbump bake: warning: {warning}", file=sys.stderr)
    return 0


def _bake_udim(high, low, config, cage, out, args, meter) -> int:
    """`bake --udim`: every tile baked first, then each written to OUT/<tile> (a whole maps
    directory each, as `save_maps` writes one)."""
    from ..baking.udim import bake_udim
    from ..io.maps import save_maps

    tiles = bake_udim(high, low, config, cage=cage, progress=meter.update)
    meter.close()
    for number, maps in tiles.items():
        save_maps(
            maps,
            out / str(number),
            green=args.green,
            bit_depth=args.bit_depth,
            dither=args.dither,
            exr=args.exr,
        )
        i, u = maps.info, maps.info["udim"]
        print(
            f"{out / str(number)}: tile {number}, {u['faces']} faces, {i['width']}×{i['height']} × "
            f"{i['samples_per_texel']} spp, coverage {i['coverage_percent']:.1f}%, "
            f"miss {i['miss_percent']:.3f}%"
        )
        for warning in i["warnings"]:
            print(f"warpbump bake: warning: tile {number}: {warning}", file=sys.stderr)
    return 0
