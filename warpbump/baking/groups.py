"""Bake groups: an asset of many parts baked in one run, each part's rays restricted to its own
high part (Substance's *match by name*, Toolbag's *bake groups*).

The parts are the named objects of the mesh files (OBJ ``o``/``g``, glTF nodes; see
`warpbump.io.meshes.mesh_parts`). `match_by_name` pairs them by name with the ``_high``/``_low``
suffixes taken off (``Bolt_high`` ↔ ``Bolt_low`` ↔ ``Bolt``; a Blender copy's ``.001`` too), or
`groups_from_table` takes an explicit table (the scene file's ``bake.groups``). A low part that
matches no high part is baked against the high parts no low part matched.

`bake_groups` bakes each group on its own (`warpbump.baking.baker.bake` of the group's high parts
onto the group's low faces, without padding), so a ray can only ever meet its own group's high
mesh, then puts the texels of all groups into one map set of the whole low mesh's atlas (each
texel from the group of the face that covers it) and pads, measures and warns once over the
whole. The tangent frames are the whole low mesh's, computed once.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import numpy as np

from ..config import BakeConfig
from ..geometry.atlas import ensure_uvs
from ..geometry.mesh import Mesh, concatenate_meshes
from ..geometry.tangents import compute_tangents, resolved_basis
from ..types import InputError, TangentBasis

SUFFIXES = ("_high", "_low")
"""Name endings that mark a part's side (case ignored) and are taken off to match it."""


@dataclass(frozen=True)
class BakeGroup:
    """One group of a bake: its `name`, the high parts it bakes from (`high`, concatenated) and
    the low mesh's faces it bakes onto (`low_faces`, indices into the whole low mesh)."""

    name: str
    high: Mesh
    low_faces: np.ndarray
    high_parts: tuple[str, ...]
    low_parts: tuple[str, ...]


def part_key(name: str) -> str:
    """The name two parts match by: lower case, without a Blender copy's ``.NNN`` and without a
    `SUFFIXES` ending (``"Bolt_High.001"`` → ``"bolt"``)."""
    key = re.sub(r"\.\d{3}$", "", name.strip()).lower()
    for suffix in SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            return key[: -len(suffix)]
    return key


def match_by_name(
    high_parts: list[Mesh], low: Mesh, low_parts: list[Mesh]
) -> tuple[list[BakeGroup], list[str]]:
    """Groups of the parts whose `part_key` agree; low parts with no match go to one group of
    the high parts no low part matched. Returns (groups, names of high parts no group uses).

    Raises:
        InputError: a low part matches nothing and every high part is taken, or no two parts match.
    """
    highs: dict[str, list[Mesh]] = {}
    for part in high_parts:
        highs.setdefault(part_key(part.name), []).append(part)
    lows: dict[str, list[int]] = {}
    for k, part in enumerate(low_parts):
        lows.setdefault(part_key(part.name), []).append(k)
    faces = _part_faces(low, low_parts)
    groups = [
        _group(key, highs[key], [low_parts[k] for k in ks], [faces[k] for k in ks])
        for key, ks in lows.items()
        if key in highs
    ]
    lonely_low = [k for key, ks in lows.items() if key not in highs for k in ks]
    free_high = [p for key, ps in highs.items() if key not in lows for p in ps]
    if lonely_low:
        names = ", ".join(low_parts[k].name for k in lonely_low)
        if not free_high:
            raise InputError(
                f"low part(s) {names} match no high part by name (Bolt_low ↔ Bolt_high), and every "
                "high part belongs to another group: rename them, or list the groups in a scene file"
            )
        groups.append(
            _group(
                "(unmatched)", free_high, [low_parts[k] for k in lonely_low], [faces[k] for k in lonely_low]
            )
        )
        free_high = []
    if not groups:
        raise InputError("no high and low parts match by name")
    return groups, [p.name for p in free_high]


def groups_from_table(
    table: dict[str, dict[str, list[str]]], high_parts: list[Mesh], low: Mesh, low_parts: list[Mesh]
) -> tuple[list[BakeGroup], list[str]]:
    """Groups as a table names them: ``{group: {"high": [part names], "low": [part names]}}``.
    Returns (groups, names of high parts no group uses); low parts no group lists are not baked.

    Raises:
        InputError: a name the files do not have, or a low part in two groups.
    """
    highs = {p.name: p for p in high_parts}
    lows = {p.name: k for k, p in enumerate(low_parts)}
    faces = _part_faces(low, low_parts)
    groups, seen = [], set()
    for name, sides in table.items():
        for side, known in (("high", highs), ("low", lows)):
            missing = [n for n in sides[side] if n not in known]
            if missing:
                raise InputError(
                    f"bake group {name!r}: no {side} part named {', '.join(map(repr, missing))} "
                    f"(the {side} file has {', '.join(map(repr, known)) or 'no named parts'})"
                )
        twice = [n for n in sides["low"] if n in seen]
        if twice:
            raise InputError(f"bake group {name!r}: low part(s) {', '.join(twice)} are in another group too")
        seen.update(sides["low"])
        groups.append(
            _group(
                name,
                [highs[n] for n in sides["high"]],
                [low_parts[lows[n]] for n in sides["low"]],
                [faces[lows[n]] for n in sides["low"]],
            )
        )
    used = {n for sides in table.values() for n in sides["high"]}
    return groups, [n for n in highs if n not in used]


def _group(name: str, highs: list[Mesh], lows: list[Mesh], faces: list[np.ndarray]) -> BakeGroup:
    return BakeGroup(
        name=name,
        high=concatenate_meshes(highs, name=f"{name}_high"),
        low_faces=np.concatenate(faces),
        high_parts=tuple(p.name for p in highs),
        low_parts=tuple(p.name for p in lows),
    )


def _part_faces(low: Mesh, low_parts: list[Mesh]) -> list[np.ndarray]:
    """The whole low mesh's face indices of each of its parts (`mesh_parts` order)."""
    face_parts = low.metadata.get("face_parts")
    if face_parts is None or len(low_parts) == 1:
        return [np.arange(low.n_faces)]
    return [np.flatnonzero(face_parts == k) for k in range(len(low_parts))]


def bake_groups(
    groups: list[BakeGroup],
    low: Mesh,
    config: BakeConfig | None = None,
    *,
    cage: Mesh | None = None,
    unused_high: list[str] = (),
    progress=None,
):
    """Bake every group onto its faces of `low` (the whole low mesh) and merge the results into
    one `MapSet` of the whole atlas (see the module docstring). `bake.json`'s ``groups`` lists
    each group's parts and statistics; ``unused_high`` (high parts no group uses) is warned of.

    Raises:
        InputError: as `bake` does, or a low face in two groups.
    """
    from .baker import _search_distances, bake, bake_warnings, merged_statistics

    config = config or BakeConfig()
    low, atlas_info = ensure_uvs(low, auto_uv=config.auto_uv, resolution=config.size)
    owner = np.full(low.n_faces, -1)
    for g, group in enumerate(groups):
        if (owner[group.low_faces] >= 0).any():
            raise InputError(f"bake group {group.name!r} shares low faces with another group")
        owner[group.low_faces] = g
    basis = resolved_basis(low, config.tangent_basis)
    # one frame for the whole low mesh: a part's own MikkTSpace could differ where parts touch
    framed = low.replace(corner_normals=low.shading_normals(), corner_tangents=compute_tangents(low, basis))
    part_maps = [m for m in config.maps if m != "horizon"]
    if "horizon" in config.maps and "height" not in part_maps:
        part_maps.append("height")
    front, rear = _search_distances(low, config)  # the whole mesh's, as one bake would have
    part_config = dataclasses.replace(
        config,
        front=front,
        rear=rear,
        padding=0,
        maps=tuple(part_maps),
        tangent_basis=TangentBasis.FILE,
        auto_uv=False,
    )
    height = config.height or config.size
    results = []
    for g, group in enumerate(groups):
        # the whole mesh's shading normals and tangents on the group's corners
        part_low = framed.select_faces(group.low_faces, name=f"{low.name}:{group.name}")
        part_cage = cage.select_faces(group.low_faces) if cage is not None else None

        def report(done, total, g=g):
            if progress is not None:
                progress(g * height + done * height // max(total, 1), len(groups) * height)

        results.append(bake(group.high, part_low, part_config, cage=part_cage, progress=report))
    merged = _merge(results, low, config)
    if "horizon" in config.maps:
        from .horizon import mesh_horizon_map

        merged.horizon = mesh_horizon_map(
            low,
            merged.height,
            directions=config.horizon_directions,
            max_distance=config.horizon_distance,
            device=config.device,
        )
    info = merged.info
    info.update(merged_statistics(results, merged, low, config, atlas_info, basis))
    info["groups"] = [
        {
            "name": group.name,
            "high_parts": list(group.high_parts),
            "low_parts": list(group.low_parts),
            "high_triangles": group.high.n_faces,
            "low_triangles": len(group.low_faces),
            "coverage_percent": r.info["coverage_percent"],
            "miss_percent": r.info["miss_percent"],
            "rays_cast": r.info["rays_cast"],
        }
        for group, r in zip(groups, results, strict=True)
    ]
    if "height" not in config.maps:
        merged.height = None  # baked for the horizon map only
    info["warnings"] = bake_warnings(info)
    if unused_high:
        info["warnings"].append(
            f"high part(s) {', '.join(unused_high)} belong to no group and were not baked"
        )
    if atlas_info.source == "xatlas":
        merged.unwrapped_low = low
    merged.low_with_tangents = framed
    return merged


def _merge(results, low: Mesh, config: BakeConfig):
    """One unpadded map set from the groups' (each texel from the first group whose face lies
    over it, a border texel only where no face does), then padded as `config` says."""
    from .baker import MapSet, _flat_where_empty
    from .dilation import Dilation

    first = results[0]
    shape = first.coverage.shape
    take = np.full(shape, -1)
    for g, r in enumerate(results):
        take[(take < 0) & (r.coverage == 1)] = g
    for g, r in enumerate(results):
        take[(take < 0) & (r.coverage == 2)] = g

    def merged(field: str):
        images = [getattr(r, field) for r in results]
        if images[0] is None:
            return None
        out = np.zeros_like(images[0])
        for g, image in enumerate(images):
            out[take == g] = image[take == g]
        return out

    coverage = merged("coverage")
    dilation = Dilation(coverage, config.padding, device=config.device) if config.padding != 0 else None

    def pad(image):
        return image if image is None or dilation is None else dilation.apply(image)

    height = merged("height")
    normal_tangent = _flat_where_empty(pad(merged("normal_tangent")))
    normal_object = _flat_where_empty(pad(merged("normal_object")))
    result = MapSet(
        normal_tangent=normal_tangent,
        normal_object=normal_object,
        height=pad(height),
        coverage=coverage,
        miss=merged("miss"),
        fallback=merged("fallback"),
        skew=merged("skew"),
        info=dict(first.info),
    )
    return result


__all__ = ["BakeGroup", "bake_groups", "groups_from_table", "match_by_name", "part_key"]
