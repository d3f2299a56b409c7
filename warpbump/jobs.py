"""Work that leaves its result in a folder and can tell whether it is already there: the
"bake unless up to date" step of scene runs (and of batches). A job is keyed by a digest of its
inputs, which the caller computes (`warpbump.scene.run` hashes the scene's bake table and its
meshes); the key is recorded in the folder's ``bake.json``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path

from .baking.baker import MapSet, bake
from .config import BakeConfig
from .geometry.mesh import Mesh
from .io.maps import save_maps


def up_to_date(maps_dir: Path, key: str) -> bool:
    """Whether `maps_dir` holds a bake whose ``bake.json`` records `key` (an unreadable sidecar
    counts as not up to date)."""
    try:
        return json.loads((Path(maps_dir) / "bake.json").read_text()).get("scene_key") == key
    except (OSError, ValueError, AttributeError):
        return False


def bake_to(
    maps_dir: Path,
    high: Mesh,
    low: Mesh,
    config: BakeConfig,
    *,
    key: str,
    cage: Mesh | None = None,
    bit_depth: int = 16,
    dither: bool = False,
    exr: bool = False,
    groups: str | Mapping = "none",
    say: Callable[[str], None] | None = None,
) -> MapSet:
    """Bake `high` onto `low` with `config` and write the maps into `maps_dir` (all files or
    none, `save_maps`), recording `key`; `say` hears the bake's warnings. `groups`: "none",
    "name" (`baking.groups.match_by_name`) or a table of groups (`groups_from_table`). Returns
    the MapSet."""
    if groups == "none":
        result = bake(high, low, config, cage=cage)
    else:
        from .baking.groups import bake_groups, groups_from_table, match_by_name
        from .io.meshes import mesh_parts

        highs, lows = mesh_parts(high), mesh_parts(low)
        match = match_by_name if groups == "name" else lambda *a: groups_from_table(groups, *a)
        chosen, unused = match(highs, low, lows)
        result = bake_groups(chosen, low, config, cage=cage, unused_high=unused)
    result.info["scene_key"] = key
    for warning in result.info["warnings"]:
        if say is not None:
            say(f"warning: {warning}")
    save_maps(result, maps_dir, green=config.green, bit_depth=bit_depth, dither=dither, exr=exr)
    return result
