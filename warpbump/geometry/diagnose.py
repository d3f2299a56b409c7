"""What `warpbump info` reports of a mesh: counts, bounds, degenerate faces, UV charts and their
texture-space use, overlapping shells and tangent-frame problems (`describe_mesh`)."""

from __future__ import annotations

import numpy as np

from .mesh import Mesh


def describe_mesh(
    mesh: Mesh, path: str, *, size: int = 1024, auto_uv: bool = False, device: str | None = None
) -> dict:
    """Everything `warpbump info` prints of `mesh` (read from `path`), as a JSON-ready dict: counts,
    bounds, degenerate faces, UV charts and texel use at `size`², overlaps, tangent-frame problems."""

    from . import atlas, tangents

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
    report["tangent_frame"] = {
        "source": tangents.resolved_basis(mesh).value,
        **tangents.tangent_frame_problems(mesh, frame),
    }
    check = tangents.file_tangent_disagreement(mesh)
    if check is not None:
        report["tangent_frame"]["corners_off_mikktspace"] = check["over_1deg"]
        report["tangent_frame"]["max_degrees_off_mikktspace"] = round(check["max_degrees"], 3)
    return report


def _ids(ids, limit: int = 20) -> dict:
    ids = [int(i) for i in ids]
    return {"count": len(ids), "first": ids[:limit]}
