"""`warpbump info MESH`: what a baker needs to know of a mesh (`geometry.diagnose.describe_mesh`)."""

from __future__ import annotations

import argparse
import json

from .common import MESH_FILES, add_up_flag


def add_parser(sub) -> None:
    info = sub.add_parser(
        "info",
        help="describe a mesh: counts, bounds, UV charts, overlaps, degenerate faces, tangent frames",
        description=f"Load a mesh ({MESH_FILES}) and report what a baker needs to know: "
        "vertex/triangle/polygon counts, bounds, UV charts and their texture-space use, "
        "overlapping (stacked or mirrored) UV shells, degenerate and zero-UV-area faces, and "
        "problems of its MikkTSpace tangent frame.",
    )
    info.add_argument("mesh", help=f"mesh file ({MESH_FILES})")
    add_up_flag(info, "--mesh-up", "mesh")
    info.add_argument(
        "--size",
        type=int,
        default=1024,
        help="texel resolution used to measure UV coverage and overlaps (default 1024)",
    )
    info.add_argument("--auto-uv", action="store_true", help="unwrap with xatlas when the mesh has no UVs")
    info.add_argument("--json", action="store_true", help="print the report as JSON")
    info.add_argument("--device", default=None, help="Warp device: cpu, cuda, cuda:0 (default: Warp's)")


def cmd_info(args: argparse.Namespace) -> int:
    from ..geometry.diagnose import describe_mesh
    from ..io.meshes import load_mesh

    report = describe_mesh(
        load_mesh(args.mesh, up=args.mesh_up),
        args.mesh,
        size=args.size,
        auto_uv=args.auto_uv,
        device=args.device,
    )
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_report(report))
    return 0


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
