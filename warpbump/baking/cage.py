"""The cage a bake's search distances imply: the low mesh pushed out by `front` and in by
`rear` along the normals its rays follow (`BakeConfig.ray_normals`), for a look in any viewer
(`warpbump bake --write-cage`). Rays of the bake start on the outer shell and end on the
inner one; high-poly detail outside that band is not found.

With averaged normals the shells are closed envelopes; with the file's split normals they
open at hard edges, which shows where the rays of neighbouring faces part (the gap a
`RayNormals.MESH` bake fills by casting again along the averaged normal).
"""

from __future__ import annotations

import os
from pathlib import Path

from ..geometry.mesh import Mesh, weld_positions
from ..types import RayNormals


def implied_cage(
    low: Mesh, front: float, rear: float, ray_normals: RayNormals | str = RayNormals.AVERAGED
) -> tuple[Mesh, Mesh]:
    """(outer, inner): `low` with every corner moved by +front and −rear (mesh units) along its
    ray normal (the averaged normals, or with "mesh" the file's own when it has them), corners
    that land on one point welded. Both keep the low mesh's UVs and carry the ray normals."""
    normals = low.smooth_corner_normals()
    if RayNormals(ray_normals) is RayNormals.MESH and low.has_normals:
        normals = low.corner_normals
    corners = low.corner_positions()
    shells = []
    for name, distance in (("cage_outer", front), ("cage_inner", -rear)):
        welded, inverse = weld_positions((corners + distance * normals).reshape(-1, 3))
        shells.append(
            Mesh(welded, inverse.reshape(-1, 3), low.corner_uvs, normals, name=f"{low.name}_{name}")
        )
    outer, inner = shells
    outer.metadata["up"] = inner.metadata["up"] = low.metadata.get("up", "z")
    return outer, inner


def inner_cage_path(path: str | os.PathLike) -> Path:
    """Where `warpbump bake --write-cage PATH` writes the inner shell: PATH's stem + "_inner"."""
    path = Path(path)
    return path.with_name(f"{path.stem}_inner{path.suffix}")


__all__ = ["implied_cage", "inner_cage_path"]
