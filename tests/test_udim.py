"""UDIM tiles (`warpbump.baking.udim`, `bake --udim`): one map set per tile of the UV plane."""

from __future__ import annotations

import json

import numpy as np
import pytest

from warpbump.baking.baker import bake
from warpbump.baking.udim import bake_udim, udim_number, udim_tiles
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.geometry.mesh import concatenate_meshes
from warpbump.types import InputError


def _tile_plane(x0: float, i: int, j: int, segments: int = 1):
    """The unit plane moved to x0 along x, its UVs moved into tile (i, j)."""
    m = procedural.plane(1.0, segments)
    return m.replace(positions=m.positions + [x0, 0.0, 0.0], corner_uvs=m.corner_uvs + [i, j])


def _wavy(x0: float, k: float):
    m = procedural.plane(1.0, 48)
    p = m.positions
    z = 0.02 * np.sin(k * p[:, 0])
    return m.replace(positions=p + np.c_[x0 + 0 * z, 0 * z, z], corner_normals=None)


@pytest.fixture(scope="module")
def three_tiles():
    """Three planes side by side, their UVs in tiles 1001, 1002 and 1011, each over a high plane
    of its own wave."""
    lows = [_tile_plane(0.0, 0, 0), _tile_plane(1.5, 1, 0), _tile_plane(3.0, 0, 1)]
    highs = [_wavy(0.0, 6.0), _wavy(1.5, 9.0), _wavy(3.0, 12.0)]
    return concatenate_meshes(highs, name="high"), concatenate_meshes(lows, name="low"), lows


def test_tiles_are_numbered_as_udim_does(three_tiles):
    _, low, _ = three_tiles
    assert udim_number(0, 0) == 1001 and udim_number(9, 0) == 1010 and udim_number(0, 1) == 1011
    tiles = udim_tiles(low)
    assert list(tiles) == [1001, 1002, 1011] and [len(f) for f in tiles.values()] == [2, 2, 2]
    bad = low.replace(corner_uvs=low.corner_uvs - [0.5, 0.0])
    with pytest.raises(InputError, match="outside the UDIM tiles"):
        udim_tiles(bad)


def test_each_tile_is_the_bake_of_its_own_faces(three_tiles, device):
    """Every tile's maps are those of a bake of that tile's plane alone with its UVs in [0, 1]²
    (the oracle a user would make by hand), and its heights are its own wave's."""
    high, low, lows = three_tiles
    config = BakeConfig(size=32, front=0.05, rear=0.05, device=device)
    tiles = bake_udim(high, low, config)
    assert list(tiles) == [1001, 1002, 1011]
    u = (np.arange(32) + 0.5) / 32
    offsets = ((0, 0), (1, 0), (0, 1))
    for (number, maps), part, k, ij in zip(tiles.items(), lows, (6.0, 9.0, 12.0), offsets, strict=True):
        alone = bake(high, part.replace(corner_uvs=part.corner_uvs - ij), config)
        np.testing.assert_allclose(maps.normal_tangent, alone.normal_tangent, atol=1e-6)
        np.testing.assert_allclose(maps.height, alone.height, atol=1e-7)
        covered = maps.coverage == 1
        wave = np.broadcast_to(0.02 * np.sin(k * (u - 0.5)), (32, 32))
        np.testing.assert_allclose(maps.height[covered], wave[covered], atol=2e-4)
        assert maps.info["udim"]["tile"] == number and maps.info["miss_percent"] == 0.0
        assert not maps.info["warnings"]


def test_bake_udim_writes_a_maps_directory_per_tile(capsys, tmp_path, three_tiles):
    from warpbump.cli.main import main
    from warpbump.io.maps import load_maps
    from warpbump.io.meshes import save_mesh

    high, low, _ = three_tiles
    argv = [
        "bake",
        "--high",
        save_mesh(high, tmp_path / "h.ply"),
        "--low",
        save_mesh(low, tmp_path / "l.obj"),
    ]
    argv += ["--size", 16, "--front", 0.05, "--rear", 0.05, "--quiet"]
    assert main([str(a) for a in [*argv, "--out", tmp_path / "one"]]) == 0
    _, err = capsys.readouterr()
    assert "reach outside the [0, 1]² UV tile" in err and "--udim" in err
    assert main([str(a) for a in [*argv, "--udim", "--out", tmp_path / "m"]]) == 0
    out, err = capsys.readouterr()
    assert "tile 1002, 2 faces" in out and "warning" not in err
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["1001", "1002", "1011"]
    for number in ("1001", "1002", "1011"):
        info = json.loads((tmp_path / "m" / number / "bake.json").read_text())
        assert info["udim"]["tile"] == int(number)
        assert load_maps(tmp_path / "m" / number).height.shape == (16, 16)
    code = main([str(a) for a in [*argv, "--udim", "--groups", "name", "--out", tmp_path / "x"]])
    assert code == 2 and not (tmp_path / "x").exists()
