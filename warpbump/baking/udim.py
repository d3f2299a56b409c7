"""UDIM tiles: a low mesh whose UVs spread over several unit tiles of the UV plane, baked as one
map set per tile (`warpbump bake --udim`).

Tile (i, j) holds the UVs [i, i + 1) × [j, j + 1) and is numbered 1001 + i + 10·j (the UDIM
convention: ten tiles a row, i ∈ 0…9, j ≥ 0). Each face belongs to the tile of its UV centroid; a
face that reaches over its tile's border is baked only where it lies inside the tile, which the
bake reports. Every tile is baked on its own (its faces, UVs moved into [0, 1]²) in the whole low
mesh's tangent frames, computed once, so a seam between two tiles is the same frame on both sides.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import BakeConfig
from ..geometry.mesh import Mesh
from ..geometry.tangents import compute_tangents, resolved_basis
from ..types import InputError, TangentBasis

TILES_PER_ROW = 10


def udim_number(i: int, j: int) -> int:
    """The UDIM number of tile (i, j): 1001 + i + 10·j."""
    return 1001 + i + TILES_PER_ROW * j


def udim_tiles(low: Mesh) -> dict[int, np.ndarray]:
    """{UDIM number: the low mesh's face indices whose UV centroid lies in that tile}, in
    increasing order of number.

    Raises:
        InputError: UVs without a tile (u < 0, u ≥ 10 or v < 0 at a centroid).
    """
    centroid = low.require_uvs().mean(axis=1)
    tile = np.floor(centroid).astype(np.int64)
    bad = (tile[:, 0] < 0) | (tile[:, 0] >= TILES_PER_ROW) | (tile[:, 1] < 0)
    if bad.any():
        raise InputError(
            f"{int(bad.sum())} face(s) of {low.name!r} have UVs outside the UDIM tiles "
            f"(0 ≤ u < {TILES_PER_ROW}, v ≥ 0), e.g. face {int(np.flatnonzero(bad)[0])} at u, v = "
            f"{centroid[bad][0][0]:.3g}, {centroid[bad][0][1]:.3g}"
        )
    numbers = 1001 + tile[:, 0] + TILES_PER_ROW * tile[:, 1]
    return {int(n): np.flatnonzero(numbers == n) for n in np.unique(numbers)}


def straddling_faces(low: Mesh, tiles: dict[int, np.ndarray]) -> dict[int, int]:
    """{UDIM number: how many of its faces reach outside the tile (baked only inside it)}."""
    uv = low.require_uvs()
    counts = {}
    for number, faces in tiles.items():
        local = uv[faces] - tile_offset(number)
        counts[number] = int(((local < -1e-9) | (local > 1 + 1e-9)).any(axis=(1, 2)).sum())
    return counts


def tile_offset(number: int) -> tuple[int, int]:
    """(i, j): where UDIM tile `number` starts in the UV plane."""
    return (number - 1001) % TILES_PER_ROW, (number - 1001) // TILES_PER_ROW


def bake_udim(
    high: Mesh, low: Mesh, config: BakeConfig | None = None, *, cage: Mesh | None = None, progress=None
):
    """Bake `high` onto every UDIM tile of `low`: {UDIM number: `MapSet`}, each in that tile's
    [0, 1]² (its ``info["udim"]`` says which tile and how many faces reach past it).

    Raises:
        InputError: as `bake` does; UVs outside the tiles; ``auto_uv`` (an atlas made here has
            one tile).
    """
    from .baker import _search_distances, _tangent_record, bake, bake_warnings

    config = config or BakeConfig()
    if config.auto_uv and not low.has_uvs:
        raise InputError("--udim bakes the tiles of a low mesh's own UVs; it has none (drop --udim)")
    tiles = udim_tiles(low)
    straddling = straddling_faces(low, tiles)
    basis = resolved_basis(low, config.tangent_basis)
    # one frame for the whole mesh (MikkTSpace does not move with the UVs, and a tile's own
    # could differ at the faces where two tiles meet)
    framed = low.replace(corner_normals=low.shading_normals(), corner_tangents=compute_tangents(low, basis))
    front, rear = _search_distances(low, config)  # the whole mesh's, as one bake would have
    tile_config = dataclasses.replace(config, front=front, rear=rear, tangent_basis=TangentBasis.FILE)
    height = config.height or config.size
    frame_record = _tangent_record(low, basis)  # the whole mesh's, once (MikkTSpace of it)
    out = {}
    for k, (number, faces) in enumerate(tiles.items()):
        i, j = tile_offset(number)
        part = framed.select_faces(faces, name=f"{low.name}.{number}")
        part = part.replace(corner_uvs=part.corner_uvs - [i, j], corner_tangents=part.corner_tangents)
        part_cage = cage.select_faces(faces) if cage is not None else None

        def report(done, total, k=k):
            if progress is not None:
                progress(k * height + done * height // max(total, 1), len(tiles) * height)

        maps = bake(high, part, tile_config, cage=part_cage, progress=report)
        # the whole mesh's frame, as the user chose it (the tile took it as "file" tangents)
        maps.info["settings"]["tangent_basis"] = TangentBasis(basis).value
        maps.info["tangents"] = frame_record
        maps.info["udim"] = {
            "tile": number,
            "uv_offset": [i, j],
            "faces": len(faces),
            "faces_reaching_past_the_tile": straddling[number],
        }
        maps.info["warnings"] = bake_warnings(maps.info)
        out[number] = maps
    return out


__all__ = ["bake_udim", "straddling_faces", "udim_number", "udim_tiles"]
