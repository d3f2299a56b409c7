"""Bake groups (`warpbump.baking.groups`): parts matched by name, each part's rays restricted to
its own high part, the whole atlas's maps merged from the groups."""

from __future__ import annotations

import json

import numpy as np
import pytest

from warpbump.baking.baker import bake
from warpbump.baking.groups import bake_groups, groups_from_table, match_by_name, part_key
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh, concatenate_meshes
from warpbump.io.meshes import load_mesh, mesh_parts
from warpbump.types import InputError


def _plane(z: float, u0: float, name: str, n: int = 1) -> Mesh:
    """The unit plane at height z, its UVs squeezed into [u0, u0 + 0.4] × [0, 1] (the atlas keeps
    a gap of 0.1 right of each chart, for the padding)."""
    m = procedural.plane(1.0, n)
    uv = m.corner_uvs.copy()
    uv[..., 0] = u0 + 0.4 * uv[..., 0]
    return m.replace(positions=m.positions + [0.0, 0.0, z], corner_uvs=uv, name=name)


def _wavy(z: float, amp: float, name: str) -> Mesh:
    m = procedural.plane(1.0, 64)
    p = m.positions
    return m.replace(
        positions=p + np.c_[0 * p[:, :2], z + amp * np.sin(8 * p[:, 0])], corner_normals=None, name=name
    )


def _with_parts(parts: list[Mesh], name: str) -> Mesh:
    """The parts as one mesh that remembers them, as `load_mesh` of a file of named objects does."""
    whole = concatenate_meshes(parts, name=name)
    whole.metadata["part_names"] = [p.name for p in parts]
    whole.metadata["face_parts"] = np.repeat(np.arange(len(parts)), [p.n_faces for p in parts])
    return whole


@pytest.fixture(scope="module")
def plate_and_lid():
    """A stacked asset: a wavy plate (z = 0.02·sin 8x) under a flat lid 0.09 above it; their low
    planes (z = 0 and 0.1) share one atlas, the plate left, the lid right. Searched from 0.12 in
    front (outermost hit), the plate's rays reach the lid's high part first."""
    lows = [_plane(0.0, 0.0, "Plate_low"), _plane(0.1, 0.5, "Lid_low")]
    highs = [_wavy(0.0, 0.02, "Plate_high"), _wavy(0.09, 0.0, "Lid_high")]
    return highs, lows, _with_parts(lows, "low")


CONFIG = BakeConfig(size=64, front=0.12, rear=0.05, policy="outermost", device="cpu")


def test_part_keys_drop_side_suffixes_and_copy_numbers():
    assert part_key("Bolt_high") == part_key("bolt_LOW") == part_key("Bolt") == "bolt"
    assert part_key("Bolt_high.001") == "bolt" and part_key("_high") == "_high"
    assert part_key("Bolt_highlight") == "bolt_highlight"


def test_no_part_s_rays_reach_another_part_s_high_mesh(plate_and_lid, device):
    """One bake of both high parts lets the plate's rays stop on the lid (heights 0.09 off);
    the grouped bake gives every plate texel the plate's own analytic height and normal and
    every lid texel the lid's, with the whole atlas covered, padded and measured once."""
    import dataclasses

    highs, _, low = plate_and_lid
    config = dataclasses.replace(CONFIG, device=device)
    groups, unused = match_by_name(highs, low, mesh_parts(low))
    assert [(g.name, g.high_parts, g.low_parts) for g in groups] == [
        ("plate", ("Plate_high",), ("Plate_low",)),
        ("lid", ("Lid_high",), ("Lid_low",)),
    ] and unused == []
    grouped = bake_groups(groups, low, config)
    merged = bake(concatenate_meshes(highs), low, config)
    u = (np.arange(64) + 0.5) / 64
    x = np.broadcast_to(np.where(u < 0.5, u / 0.4, (u - 0.5) / 0.4) - 0.5, (64, 64))  # plane x at each texel
    plate = (grouped.coverage == 1) & (u < 0.5)[None, :]
    lid = (grouped.coverage == 1) & (u >= 0.5)[None, :]
    wave = 0.02 * np.sin(8 * x)
    assert np.abs(merged.height[plate] - wave[plate]).max() > 0.05  # the problem groups solve
    np.testing.assert_allclose(grouped.height[plate], wave[plate], atol=2e-4)
    np.testing.assert_allclose(grouped.height[lid], -0.01, atol=1e-5)
    slope = 0.16 * np.cos(8 * x)
    truth = np.stack([-slope, 0 * slope, np.ones_like(slope)], -1) / np.sqrt(1 + slope**2)[..., None]
    angle = np.degrees(np.arccos(np.clip((grouped.normal_object[plate] * truth[plate]).sum(-1), -1, 1)))
    assert angle.max() < 0.5
    np.testing.assert_allclose(
        grouped.normal_object[lid], np.tile([0.0, 0.0, 1.0], (lid.sum(), 1)), atol=1e-5
    )
    info = grouped.info
    assert info["coverage_percent"] == merged.info["coverage_percent"] and info["miss_percent"] == 0.0
    assert info["rays_cast"] == sum(g["rays_cast"] for g in info["groups"]) > 0
    assert [g["low_triangles"] for g in info["groups"]] == [2, 2]
    assert info["height_range"][0] == pytest.approx(-0.02, abs=1e-3)
    # padding reaches past both charts, as one bake's would: the texel right of the plate's
    # border copies the plate's last texel, a slanted normal (not the flat one of unbaked space)
    empty = grouped.coverage == 0
    assert empty[:, 26:31].all() and (grouped.coverage[:, 25] == 1).all()
    np.testing.assert_array_equal(grouped.normal_object[:, 26], grouped.normal_object[:, 25])
    assert np.abs(grouped.normal_object[:, 26, 0]).min() > 0.05
    # default search distances are the whole low mesh's (2 % of its diagonal), not each part's
    plain = bake_groups(groups, low, dataclasses.replace(config, front=None, rear=None, size=16))
    assert plain.info["settings"]["front"] == pytest.approx(0.02 * low.diagonal())


def test_unmatched_parts_and_tables(plate_and_lid):
    highs, lows, low = plate_and_lid
    # a low part named after nothing bakes from the high parts no low part took
    renamed = _with_parts([lows[0], lows[1].replace(name="Cap")], "low")
    groups, unused = match_by_name(highs, renamed, mesh_parts(renamed))
    assert [(g.name, g.high_parts, g.low_parts) for g in groups][-1] == (
        "(unmatched)",
        ("Lid_high",),
        ("Cap",),
    )
    assert unused == []
    with pytest.raises(InputError, match="match no high part"):
        match_by_name(highs[:1], renamed, mesh_parts(renamed))
    # an explicit table, and its mistakes
    groups, unused = groups_from_table(
        {"stack": {"high": ["Plate_high", "Lid_high"], "low": ["Plate_low"]}}, highs, low, mesh_parts(low)
    )
    assert groups[0].high.n_faces == highs[0].n_faces + highs[1].n_faces and unused == []
    assert groups[0].low_faces.tolist() == [0, 1]
    with pytest.raises(InputError, match="no high part named 'Bolt'"):
        groups_from_table({"a": {"high": ["Bolt"], "low": ["Plate_low"]}}, highs, low, mesh_parts(low))
    with pytest.raises(InputError, match="in another group"):
        groups_from_table(
            {
                "a": {"high": ["Lid_high"], "low": ["Plate_low"]},
                "b": {"high": ["Plate_high"], "low": ["Plate_low"]},
            },
            highs,
            low,
            mesh_parts(low),
        )


def test_named_objects_survive_obj_and_gltf_files(tmp_path, plate_and_lid):
    """OBJ `o` lines (written back by `save_mesh`) and glTF nodes are the parts."""
    import trimesh

    from warpbump.io.meshes import _to_trimesh, save_mesh

    _, lows, low = plate_and_lid
    back = mesh_parts(load_mesh(save_mesh(low, tmp_path / "low.obj")))
    assert [(p.name, p.n_faces) for p in back] == [("Plate_low", 2), ("Lid_low", 2)]
    np.testing.assert_allclose(back[1].corner_positions(), lows[1].corner_positions())
    scene = trimesh.Scene()
    for part in lows:
        scene.add_geometry(_to_trimesh(part), node_name=part.name, geom_name=part.name + "_mesh")
    path = tmp_path / "low.glb"
    path.write_bytes(trimesh.exchange.gltf.export_glb(scene))
    parts = {p.name: p for p in mesh_parts(load_mesh(path))}
    assert sorted(parts) == ["Lid_low", "Plate_low"] and parts["Lid_low"].has_uvs
    np.testing.assert_allclose(parts["Lid_low"].corner_uvs, lows[1].corner_uvs, atol=1e-6)


def test_bake_groups_by_name_from_the_command_line(capsys, tmp_path, plate_and_lid):
    """`bake --groups name`: one run, the groups listed in its summary and bake.json, every
    file as one bake writes; the same without --groups warns nothing but bakes the lid into
    the plate."""
    from warpbump.cli.main import main
    from warpbump.io.images import read_image
    from warpbump.io.meshes import save_mesh

    highs, _, low = plate_and_lid
    low_path = save_mesh(low, tmp_path / "low.obj")
    high_path = save_mesh(_with_parts(highs, "high"), tmp_path / "high.obj")
    argv = ["bake", "--high", high_path, "--low", low_path, "--size", 64, "--front", 0.12, "--rear", 0.05]
    argv += ["--policy", "outermost", "--quiet"]
    assert main([str(a) for a in [*argv, "--groups", "name", "--out", tmp_path / "g"]]) == 0
    out, err = capsys.readouterr()
    assert "group plate: high Plate_high → low Plate_low" in out and "warning" not in err
    info = json.loads((tmp_path / "g" / "bake.json").read_text())
    assert [g["name"] for g in info["groups"]] == ["plate", "lid"]
    assert sorted(info["files"]) == sorted(p.name for p in (tmp_path / "g").iterdir())
    assert main([str(a) for a in [*argv, "--out", tmp_path / "one"]]) == 0
    h_group = read_image(tmp_path / "g" / "height.exr")
    h_one = read_image(tmp_path / "one" / "height.exr")
    plate = np.zeros((64, 64), bool)
    plate[:, 2:30] = True
    assert np.abs(h_group[plate]).max() < 0.021 and np.abs(h_one[plate]).max() > 0.05


@pytest.mark.parametrize("groups", ['"name"', "table"])
def test_a_scene_names_its_bake_groups(tmp_path, plate_and_lid, groups):
    """`[bake] groups = "name"` or `[bake.groups.NAME] high = [...]  low = [...]`: the scene's
    bake bakes those groups (and a table naming a part the file lacks is refused)."""
    import textwrap

    from warpbump.io.meshes import save_mesh
    from warpbump.jobs import bake_to
    from warpbump.scene.load import load_scene
    from warpbump.scene.run import build_mesh

    highs, _, low = plate_and_lid
    save_mesh(low, tmp_path / "low.obj")
    save_mesh(_with_parts(highs, "high"), tmp_path / "high.obj")
    table = {
        '"name"': 'groups = "name"',
        "table": '[bake.groups.top]\nhigh = ["Lid_high"]\nlow = ["Lid_low"]\n'
        '[bake.groups.bottom]\nhigh = ["Plate_high"]\nlow = ["Plate_low"]',
    }[groups]
    text = (
        textwrap.dedent("""\
        [meshes.high]
        file = "high.obj"
        [meshes.low]
        file = "low.obj"
        [bake]
        high = "high"
        low = "low"
        size = 32
        front = 0.12
        rear = 0.05
        policy = "outermost"
        """)
        + table
        + "\n"
    )
    (tmp_path / "s.toml").write_text(text)
    scene = load_scene(tmp_path / "s.toml")
    spec = scene.bake
    meshes = {name: build_mesh(m) for name, m in scene.meshes.items()}
    result = bake_to(
        tmp_path / "maps", meshes["high"], meshes["low"], spec.config, key="k", groups=spec.groups
    )
    names = [g["name"] for g in json.loads((tmp_path / "maps" / "bake.json").read_text())["groups"]]
    assert names == (["plate", "lid"] if groups == '"name"' else ["top", "bottom"])
    assert np.abs(result.height[result.coverage == 1]).max() < 0.021
    if groups == "table":
        (tmp_path / "s.toml").write_text(text.replace('high = ["Lid_high"]', 'high = ["Lid"]'))
        scene = load_scene(tmp_path / "s.toml")
        with pytest.raises(InputError, match="no high part named 'Lid'"):
            bake_to(
                tmp_path / "m2", meshes["high"], meshes["low"], spec.config, key="k", groups=scene.bake.groups
            )
