"""The committed stand-ins for Blender exports (`tests/fixtures/blender/`, written byte by byte
as Blender's exporters lay the formats out by `scripts/make_fixtures.py`, not by the readers'
own writers): OBJ and GLB Y-up, PLY Z-up, quads and triangles, a GLB with and without a
material and with tangents computed on quads. Each reads back with its UVs, normals and frame
intact and bakes with them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from test_bake import angle_deg, decode_tangent_space

from warpbump.baking.baker import bake
from warpbump.config import BakeConfig
from warpbump.geometry import atlas, procedural
from warpbump.io.meshes import load_mesh

FIXTURES = Path(__file__).parent / "fixtures" / "blender"
sys.path.insert(0, str(Path(__file__).parents[1] / "scripts"))
import make_fixtures  # noqa: E402  (the shapes the files were made of)

SPHERES = [("sphere_quads_yup.obj", "y"), ("sphere_quads_zup.ply", "z"), ("sphere_tris_yup.glb", "y"),
           ("sphere_tris_yup_material.glb", "y")]  # fmt: skip


def _corner_rows(positions: np.ndarray, uvs: np.ndarray) -> np.ndarray:
    """(K, 5) rows (position, uv) rounded to the files' precision, sorted: a mesh's corners as a set."""
    rows = np.round(np.hstack([positions.reshape(-1, 3), uvs.reshape(-1, 2)]), 4) + 0.0
    return rows[np.lexsort(rows.T[::-1])]


@pytest.mark.parametrize(("name", "up"), SPHERES)
def test_each_file_reads_back_as_the_shape_it_was_made_of(name, up):
    """Turned Z-up, every corner of the file is a corner of the quad sphere it was written from
    (position and UV, bottom-left origin), its normals the sphere's; the GLB's tangents are the
    ones made on the quads; a material or none makes no difference."""
    mesh = load_mesh(FIXTURES / name, up=up)
    pos, polygons, uvs = make_fixtures.quad_sphere()
    triangles = sum(len(p) - 2 for p in polygons)
    assert mesh.n_faces == triangles and mesh.has_uvs and mesh.has_normals
    source_pos = np.concatenate([pos[p] for p in polygons])
    source = _corner_rows(source_pos, np.concatenate(uvs))
    got = _corner_rows(mesh.corner_positions(), mesh.corner_uvs)
    assert set(map(tuple, got)) <= set(map(tuple, source))
    assert len(set(map(tuple, got))) == len(set(map(tuple, source)))
    np.testing.assert_allclose(mesh.corner_normals, mesh.corner_positions(), atol=2e-4)
    assert mesh.has_tangents == name.endswith(".glb")
    if mesh.has_tangents:  # unit, ⊥ the normal, along +u: dP/du · T > 0 on every face
        t = mesh.corner_tangents
        np.testing.assert_allclose(np.linalg.norm(t[..., :3], axis=-1), 1.0, atol=1e-6)
        assert np.abs(np.einsum("fki,fki->fk", t[..., :3], mesh.corner_normals)).max() < 1e-3
        assert set(np.unique(t[..., 3])) == {1.0}


def test_a_y_up_file_read_z_up_is_tipped_over():
    """The same file read without its up axis stands on its side: the poles lie along ±y."""
    mesh = load_mesh(FIXTURES / "sphere_quads_yup.obj")
    assert np.abs(mesh.positions[:, 1]).max() == pytest.approx(1.0, abs=1e-6)
    pole = mesh.positions[np.argmax(mesh.positions[:, 1])]
    np.testing.assert_allclose(pole, [0.0, 1.0, 0.0], atol=1e-6)


@pytest.fixture(scope="module")
def high():
    h = procedural.bumpy_sphere(48, 96)
    return h.replace(positions=h.positions * 1.04)


@pytest.mark.parametrize(("name", "up"), SPHERES)
def test_each_file_bakes_in_its_own_frame(name, up, high, device):
    """A bumpy sphere baked onto each file: no misses, and the tangent-space map decodes in the
    file's frame (its own TANGENT for the GLBs, MikkTSpace otherwise; NumPy float64) to the
    object-space normal at every texel inside a face."""
    low = load_mesh(FIXTURES / name, up=up)
    config = BakeConfig(size=64, height=32, front=0.25, rear=0.05, device=device)
    maps = bake(high, low, config)
    assert maps.info["miss_percent"] == 0.0
    texels = atlas.rasterize_texels(low, 64, 32, device=device)
    inside = (texels.face[..., 0] >= 0) & (texels.mask == 1)
    decoded, *_ = decode_tangent_space(low, texels, maps.normal_tangent.astype(np.float64))
    assert angle_deg(decoded, maps.normal_object)[inside].max() < 0.05
    basis = maps.info["tangents"]["basis"]
    assert basis == ("file" if name.endswith(".glb") else "mikktspace")
    if basis == "file":  # tangents made on quads differ from the triangles' own MikkTSpace
        check = maps.info["tangents"]["file_vs_mikktspace"]
        assert check["over_1deg"] > 100 and check["max_degrees"] > 5.0
        assert any("differ from MikkTSpace" in w for w in maps.info["warnings"])


def test_the_glb_round_trip_keeps_its_tangents(capsys, tmp_path, high):
    """load → bake → low_with_tangents.glb → load: the file's tangents to 1e-6."""
    from warpbump.cli.main import main
    from warpbump.io.meshes import save_mesh

    high_path = save_mesh(high, tmp_path / "high.ply")
    glb = FIXTURES / "sphere_tris_yup.glb"
    argv = ["bake", "--high", high_path, "--low", glb, "--low-up", "y", "--out", tmp_path / "m"]
    assert main([str(a) for a in [*argv, "--size", 32, "--front", 0.25, "--rear", 0.05, "--quiet"]]) == 0
    capsys.readouterr()
    written = load_mesh(tmp_path / "m" / "low_with_tangents.glb", up="y")
    source = load_mesh(glb, up="y")
    np.testing.assert_allclose(written.corner_tangents, source.corner_tangents, atol=1e-6)
    np.testing.assert_allclose(written.corner_positions(), source.corner_positions(), atol=1e-6)
    assert json.loads((tmp_path / "m" / "bake.json").read_text())["low"]["up"] == "y"


def test_the_hard_edged_box_keeps_its_split_normals(device):
    """The box's quads come back as 12 triangles on 8 welded corners with 6 face normals; baked
    with ray_normals="mesh" its rays stand square on every face (skew 0), with the averaged
    normals they lean up to the cube corner's 54.7°."""
    low = load_mesh(FIXTURES / "box_hard_yup.obj", up="y")
    assert low.n_faces == 12 and low.n_vertices == 8
    assert len(np.unique(np.round(low.corner_normals.reshape(-1, 3), 6), axis=0)) == 6
    high = procedural.rounded_box(1.0, 0.1, 8)
    for rays, top in (("mesh", 0.0), ("averaged", 54.74)):
        config = BakeConfig(size=48, front=0.05, rear=0.1, ray_normals=rays, maps=("normal_tangent", "skew"),
                            device=device)  # fmt: skip
        maps = bake(high, low, config)
        assert abs(maps.info["skew_degrees"]["max"] - top) < 1.5


def test_the_committed_files_are_the_scripts(tmp_path, monkeypatch):
    """`scripts/make_fixtures.py` writes exactly the committed bytes (so they say what made them)."""
    monkeypatch.setattr(sys, "argv", ["make_fixtures.py", "--out", str(tmp_path)])
    make_fixtures.main()
    made = sorted(p.name for p in tmp_path.iterdir())
    assert made == sorted(p.name for p in FIXTURES.iterdir())
    for name in made:
        assert (tmp_path / name).read_bytes() == (FIXTURES / name).read_bytes(), name
