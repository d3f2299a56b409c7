"""The maps directory's table (`warpbump.io.maps.MAP_FILES`): every map has its row, a save writes
exactly the table's files in its order, and a load reads every normal map back."""

from __future__ import annotations

import json

import numpy as np

from warpbump.baking.baker import bake
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.io.maps import MAP_FILES, Encoding, load_maps, save_maps
from warpbump.types import MapName


def test_every_map_has_one_row():
    assert [r.name for r in MAP_FILES if r.name in set(MapName)] == list(MapName)
    assert len({r.file for r in MAP_FILES}) == len(MAP_FILES)


def test_a_save_writes_the_table_in_its_order_and_a_load_reads_it_back(tmp_path):
    high, low = procedural.bumpy_sphere(24, 48), procedural.uv_sphere(1.0, 8, 16)
    config = BakeConfig(size=24, height=16, front=0.1, rear=0.1, closest_if_miss=True, device="cpu",
                        maps=tuple(MapName), horizon_directions=6)  # fmt: skip
    maps = bake(high, low, config)
    written = [p.name for p in save_maps(maps, tmp_path / "m", green="dx", bit_depth=16)]
    expected = []
    for row in MAP_FILES:
        if row.encoding == Encoding.ANGLES:
            expected += [f"{row.file}_0_3.exr", f"{row.file}_4_5.exr"]  # 6 directions: 4 + 2
        elif row.encoding == Encoding.SIGNED_DISTANCE:
            expected += [row.file, "height_normalized.png"]
        elif row.encoding == Encoding.DEGREES or row.encoding == Encoding.CURVATURE:
            expected += [row.file, row.file.replace(".exr", ".png")]
        elif row.encoding == Encoding.POSITION:
            expected += [row.file, row.file.replace(".exr", "_normalized.png")]
        else:
            expected.append(row.file)
    assert written == [*expected, "low_with_tangents.glb", "bake.json"]
    assert json.loads((tmp_path / "m" / "bake.json").read_text())["files"] == written
    back = load_maps(tmp_path / "m")
    for row in MAP_FILES:
        if row.encoding == Encoding.NORMALS and hasattr(back, row.name.value):  # the ones shading reads
            got, want = getattr(back, row.name.value), getattr(maps, row.name.value)
            assert np.degrees(np.arccos(np.clip((got * want).sum(-1), -1, 1))).max() < 0.05, row.name
    np.testing.assert_allclose(back.horizon, maps.horizon, atol=1e-6)
    # the diagnostic maps no mode reads: in degrees, and their previews clipped at the top
    from warpbump.io.images import read_image
    from warpbump.io.maps import DEGREES_PREVIEW_MAX

    skew = read_image(tmp_path / "m" / "skew.exr")
    np.testing.assert_array_equal(skew, maps.skew)
    preview = read_image(tmp_path / "m" / "skew.png")
    np.testing.assert_allclose(preview, np.clip(maps.skew / DEGREES_PREVIEW_MAX, 0, 1), atol=0.5 / 255 + 1e-6)
