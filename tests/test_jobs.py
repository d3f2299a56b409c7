"""`warpbump.jobs`: a bake is reused only where its folder records the same key."""

from __future__ import annotations

import json

from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.jobs import bake_to, up_to_date


def test_a_bake_is_up_to_date_only_for_its_own_key(tmp_path):
    maps = tmp_path / "maps"
    assert not up_to_date(maps, "k1")  # nothing there
    said = []
    high, low = procedural.bumpy_sphere(16, 32), procedural.uv_sphere(1.0, 8, 16)
    result = bake_to(
        maps, high, low, BakeConfig(size=16, front=0.1, rear=0.1, device="cpu"), key="k1", say=said.append
    )
    assert json.loads((maps / "bake.json").read_text())["scene_key"] == "k1" == result.info["scene_key"]
    assert up_to_date(maps, "k1") and not up_to_date(maps, "k2")
    (maps / "bake.json").write_text("[1, 2]")  # not an object: not ours
    assert not up_to_date(maps, "k1")
    (maps / "bake.json").write_text("{broken")
    assert not up_to_date(maps, "k1")
