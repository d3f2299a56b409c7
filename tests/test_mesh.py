"""Mesh container, loading and saving: per-corner data survives, bad input is refused clearly."""

from __future__ import annotations

import numpy as np
import pytest

from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh, weld_positions
from warpbump.io.meshes import load_mesh, save_mesh
from warpbump.types import InputError

QUAD_OBJ = """\
# one quad whose UV diagonal 1-3 is shorter than 0-2, then a triangle
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
vt 0 0
vt 1 0
vt 0.9 0.6
vt 0 1
vt 0.5 0.5
vn 0 0 1
vn 1 0 0
f 1/1/1 2/2/1 3/3/1 4/4/1
f 2/5/2 5/5/2 3/5/2
"""


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_obj_quads_triangulated_and_recorded(tmp_path):
    mesh = load_mesh(write(tmp_path, "q.obj", QUAD_OBJ))
    assert mesh.n_faces == 3 and mesh.n_polygons == 2
    assert mesh.face_polygons.tolist() == [0, 0, 1]
    assert mesh.metadata["polygon_sizes"].tolist() == [4, 3]
    # |uv3 - uv1|² = 2 > |uv2 - uv0|² = 1.17: MikkTSpace splits along 0-2
    assert mesh.faces[:2].tolist() == [[0, 1, 2], [0, 2, 3]]
    fan = load_mesh(write(tmp_path, "q.obj", QUAD_OBJ.replace("vt 0.9 0.6", "vt 1.4 1.4")))
    assert fan.faces[:2].tolist() == [[0, 1, 3], [1, 2, 3]]  # now 1-3 is shorter
    assert load_mesh(tmp_path / "q.obj", triangulation="fan").faces[:2].tolist() == [[0, 1, 2], [0, 2, 3]]


def test_obj_keeps_seams_and_hard_edges(tmp_path):
    mesh = load_mesh(write(tmp_path, "q.obj", QUAD_OBJ))
    # vertex 1 (0-based) is used with uv (1,0) by the quad and (0.5,0.5) by the triangle: a seam
    corners = mesh.faces == 1
    uvs = {tuple(u) for u in mesh.corner_uvs[corners]}
    normals = {tuple(n) for n in mesh.corner_normals[corners]}
    assert uvs == {(1.0, 0.0), (0.5, 0.5)}
    assert normals == {(0.0, 0.0, 1.0), (1.0, 0.0, 0.0)}
    assert mesh.n_vertices == 5  # positions are shared, not split


def test_every_mesh_format_writes_what_it_reads(tmp_path):
    """Each row of the format table saves a mesh that loads back with its faces and positions."""
    from warpbump.io.meshes import MESH_EXTENSIONS, MESH_FORMATS

    assert MESH_EXTENSIONS == tuple(MESH_FORMATS)
    mesh = procedural.uv_sphere(1, 6, 8)
    for ext in MESH_FORMATS:
        back = load_mesh(save_mesh(mesh, tmp_path / f"m{ext}"))
        assert back.n_faces == mesh.n_faces, ext
        np.testing.assert_allclose(back.corner_positions(), mesh.corner_positions(), atol=1e-6, err_msg=ext)


@pytest.mark.parametrize("ext", ["obj", "ply", "glb", "gltf"])
def test_round_trip_preserves_corner_data(tmp_path, ext):
    mesh = procedural.box()
    path = save_mesh(mesh, tmp_path / f"box.{ext}")
    back = load_mesh(path)
    assert back.n_faces == mesh.n_faces and back.n_vertices == mesh.n_vertices
    # face order is preserved, so corners compare one to one
    np.testing.assert_allclose(back.corner_positions(), mesh.corner_positions(), atol=1e-6)
    np.testing.assert_allclose(back.corner_uvs, mesh.corner_uvs, atol=1e-6)
    np.testing.assert_allclose(back.corner_normals, mesh.corner_normals, atol=1e-6)


def test_stl_has_no_uvs_or_normals(tmp_path):
    path = save_mesh(procedural.uv_sphere(1, 6, 8), tmp_path / "s.stl")
    mesh = load_mesh(path)
    assert not mesh.has_uvs and not mesh.has_normals
    assert mesh.n_vertices == 2 + 5 * 8  # welded back to shared positions
    n = mesh.vertex_normals()
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-9)
    assert (np.einsum("ij,ij->i", n, mesh.positions) > 0.9).all()  # outward on a sphere


def test_gltf_uv_origin_flipped_to_bottom_left(tmp_path):
    """glTF stores v from the top; the loaded mesh must be in OBJ convention again."""
    mesh = procedural.plane(1.0, 2)
    back = load_mesh(save_mesh(mesh, tmp_path / "p.glb"))
    np.testing.assert_allclose(back.corner_uvs, mesh.corner_uvs, atol=1e-6)
    top = back.corner_positions()[..., 1] > 0.49
    assert np.allclose(back.corner_uvs[top][:, 1], 1.0)


def test_validation_errors():
    pos = np.zeros((3, 3))
    with pytest.raises(InputError, match="empty"):
        Mesh(pos, np.zeros((0, 3), int))
    with pytest.raises(InputError, match="NaN"):
        Mesh(np.array([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    with pytest.raises(InputError, match="indices"):
        Mesh(pos, np.array([[0, 1, 3]]))
    with pytest.raises(InputError, match="corner_uvs"):
        Mesh(pos, np.array([[0, 1, 2]]), corner_uvs=np.zeros((2, 3, 2)))


def test_diagnose_reports_degenerate_and_zero_uv_faces():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], float)
    faces = np.array([[0, 1, 2], [0, 1, 3], [1, 1, 2]])  # face 1 collinear, face 2 repeated index
    uv = np.array([[[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0, 1]], [[0, 0], [0, 0], [0, 0]]], float)
    d = Mesh(pos, faces, uv).diagnose()
    assert d.degenerate_faces.tolist() == [1, 2]
    assert d.zero_uv_area_faces.tolist() == [2]


def test_weld_positions_is_stable():
    p = np.array([[1, 0, 0], [0, 0, 0], [1, 0, 0], [-0.0, 0, 0]], float)
    u, inv = weld_positions(p)
    assert u.tolist() == [[1, 0, 0], [0, 0, 0]] and inv.tolist() == [0, 1, 0, 1]


def test_angle_weighted_normals_are_triangulation_invariant_at_a_cube_corner():
    """Thürmer–Wüthrich weighting: a cube corner's normal is (1, 1, 1)/√3 however its three faces
    are split and however large they are: one face is a fan of 3 triangles, two are of 2."""
    from warpbump.geometry.mesh import angle_weighted_normals

    o, x, y, z = [0, 0, 0], [-1, 0, 0], [0, -1, 0], [0, 0, -1]
    # the z = 0 face is wider than the others (xy at x = −2): area weights would tilt the normal
    xy, yz, zx, xy2 = [-2, -1, 0], [0, -1, -1], [-1, 0, -1], [-0.3, -1, 0]
    pos = np.array([o, x, y, z, xy, yz, zx, xy2], float)
    # the cube fills the negative octant; every triangle is wound inwards (normals −x, −y, −z)
    faces = np.array([[0, 2, 7], [0, 7, 4], [0, 4, 1], [0, 3, 5], [0, 5, 2], [0, 1, 6], [0, 6, 3]])
    normal = angle_weighted_normals(pos, faces)[0]
    np.testing.assert_allclose(normal, np.full(3, -1 / np.sqrt(3)), atol=1e-15)


def test_angle_weighted_corner_terms_match_a_per_corner_loop():
    """Against plain Python per corner (atan2 of |e1 × e2| and e1 · e2; corner 0's unit normal),
    with needle-thin and collapsed faces among random ones."""
    import math

    from warpbump.geometry.mesh import angle_weighted_corner_terms

    rng = np.random.default_rng(5)
    pos = rng.normal(size=(40, 3))
    pos[1] = pos[0] + [1e-9, 0, 0]  # a needle with vertices 0 and 1
    pos[3] = pos[2]  # a collapsed edge
    faces = np.vstack([[[0, 1, 5], [2, 3, 6], [7, 7, 7]], rng.integers(0, 40, (60, 3))])
    got = angle_weighted_corner_terms(pos, faces)
    for f, tri in enumerate(faces):
        p = [np.asarray(pos[i], float) for i in tri]
        n0 = np.cross(p[1] - p[0], p[2] - p[0])
        unit = n0 / np.linalg.norm(n0) if np.linalg.norm(n0) > 0 else np.zeros(3)
        for k in range(3):
            a, b = p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]
            angle = math.atan2(float(np.linalg.norm(np.cross(a, b))), float(a @ b))
            np.testing.assert_allclose(got[f, k], angle * unit, rtol=1e-12, atol=1e-300)


def _weld_oracle(positions):
    """Plain Python: rows merged by value (-0.0 == 0.0), in order of first appearance."""
    index, unique, inverse = {}, [], []
    for row in positions.tolist():
        key = tuple(v + 0.0 for v in row)
        if key not in index:
            index[key] = len(unique)
            unique.append(key)
        inverse.append(index[key])
    return np.array(unique).reshape(-1, 3), np.array(inverse, dtype=np.int64)


def test_weld_hash_spreads_grid_coordinates():
    """Integer and dyadic coordinates (grids, boxes and their midpoints) end in dozens of zero
    bits: their row hashes must still differ, or welding falls back to sorting every row."""
    from warpbump.geometry.mesh import _row_hashes

    grid = np.stack(np.meshgrid(*[np.arange(40) * 0.5] * 3, indexing="ij"), -1).reshape(-1, 3)
    assert len(np.unique(_row_hashes(grid + 0.0))) == len(grid)


@pytest.mark.parametrize("collide", [False, True])
def test_weld_positions_matches_a_dictionary(monkeypatch, collide):
    """Random rows with many copies and signed zeros; with `collide` every row hashes alike, so
    the exact comparison among hash-sharing rows decides alone."""
    import warpbump.geometry.mesh as mesh_module

    if collide:
        monkeypatch.setattr(mesh_module, "_row_hashes", lambda rows: np.zeros(len(rows), np.uint64))
    rng = np.random.default_rng(7)
    for n in (0, 1, 5, 400):
        pool = rng.integers(-2, 3, (max(n // 4, 1), 3)) * 0.5
        p = pool[rng.integers(0, len(pool), n)]
        p[rng.random(p.shape) < 0.2] *= -1.0  # signed zeros among them
        unique, inverse = weld_positions(p)
        want_unique, want_inverse = _weld_oracle(p)
        assert np.array_equal(unique, want_unique) and np.array_equal(inverse, want_inverse)
        assert np.array_equal(unique[inverse], p + 0.0)


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("missing.obj", None, "not found"),
        ("bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n", "does not exist"),
        ("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "NaN"),
        ("empty.obj", "# nothing\n", "no faces"),
        ("text.obj", "v 0 zero 0\n", "line 1"),
        ("junk.ply", "\x00\x01garbage" * 10, "cannot read mesh"),
        ("junk.glb", "not a gltf" * 10, "cannot read mesh"),
        ("mesh.xyz", "1 2 3", "unsupported"),
    ],
)
def test_bad_files_give_input_errors(tmp_path, name, content, message):
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    with pytest.raises(InputError, match=message):
        load_mesh(path)


def test_save_failure_leaves_nothing(tmp_path, monkeypatch):
    import warpbump.io.meshes as meshes

    def boom(mesh):
        raise RuntimeError("disk full")

    monkeypatch.setattr(meshes, "_format_obj", boom)
    with pytest.raises(RuntimeError):
        save_mesh(procedural.plane(), tmp_path / "p.obj")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="does not exist"):
        save_mesh(procedural.plane(), tmp_path / "nope" / "p.obj")


def _strip_materials(tree: dict) -> None:
    """What Blender writes for an object without a material: primitives with TEXCOORD_0 and no
    material, and no materials (textures, images, samplers) at all."""
    for m in tree["meshes"]:
        for p in m["primitives"]:
            p.pop("material", None)
    for key in ("materials", "textures", "images", "samplers"):
        tree.pop(key, None)


@pytest.mark.parametrize("ext", ["glb", "gltf"])
def test_gltf_without_a_material_keeps_its_uvs(tmp_path, ext):
    """trimesh reads TEXCOORD_0 only for primitives with a material; the loader gives such
    primitives one, so an untextured export keeps the artist's atlas (and a file without UVs
    still loads without)."""
    import json
    import struct

    mesh = procedural.box()
    path = save_mesh(mesh, tmp_path / f"box.{ext}")
    if ext == "glb":
        data = path.read_bytes()
        length = struct.unpack_from("<I", data, 12)[0]
        tree = json.loads(data[20 : 20 + length])
        assert "TEXCOORD_0" in tree["meshes"][0]["primitives"][0]["attributes"]
        _strip_materials(tree)
        chunk = json.dumps(tree).encode()
        chunk += b" " * (-len(chunk) % 4)
        body = struct.pack("<II", len(chunk), 0x4E4F534A) + chunk + data[20 + length :]
        path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    else:
        tree = json.loads(path.read_text())
        _strip_materials(tree)
        path.write_text(json.dumps(tree))
    back = load_mesh(path)
    assert back.has_uvs
    np.testing.assert_allclose(back.corner_uvs, mesh.corner_uvs, atol=1e-6)
    np.testing.assert_allclose(back.corner_positions(), mesh.corner_positions(), atol=1e-6)
    stl = load_mesh(save_mesh(back, tmp_path / "box.stl"))
    bare = load_mesh(save_mesh(stl, tmp_path / f"bare.{ext}"))
    assert not bare.has_uvs


# ----------------------------------------------------------------------------- glTF tangents
def _with_file_tangents(mesh: Mesh, twist_degrees: float = 0.0) -> Mesh:
    """`mesh` with tangents as a file would carry them: MikkTSpace's, every other face's turned
    about the normal by `twist_degrees` (a frame computed before the quads were split differs
    so), handedness kept."""
    from warpbump.geometry.tangents import mikktspace_tangents

    t = mikktspace_tangents(mesh).astype(np.float64)
    n = mesh.shading_normals()
    a = np.radians(twist_degrees) * (np.arange(mesh.n_faces) % 2)[:, None, None]
    xyz = t[..., :3]
    turned = xyz * np.cos(a) + np.cross(n, xyz) * np.sin(a)  # Rodrigues about n ⊥ t
    return mesh.replace(corner_tangents=np.concatenate([turned, t[..., 3:]], axis=-1))


@pytest.mark.parametrize("up", ["z", "y"])
def test_glb_tangents_round_trip(tmp_path, up):
    """TANGENT written and read back per corner to float32 precision, handedness (a mirrored
    chart: w = −1) included, in either up axis; OBJ and PLY have no place for them."""
    from subjects import mirrored_sphere

    mesh = _with_file_tangents(mirrored_sphere(6, 12), 7.0)
    assert (mesh.corner_tangents[..., 3] < 0).any() and (mesh.corner_tangents[..., 3] > 0).any()
    back = load_mesh(save_mesh(mesh, tmp_path / "t.glb", up=up), up=up)
    assert back.has_tangents and back.n_faces == mesh.n_faces
    np.testing.assert_allclose(back.corner_positions(), mesh.corner_positions(), atol=1e-6)
    np.testing.assert_allclose(back.corner_tangents, mesh.corner_tangents, atol=1e-6)
    assert not load_mesh(save_mesh(mesh, tmp_path / "t.obj")).has_tangents


def test_glb_tangents_follow_node_transforms(tmp_path):
    """A glTF node's transform turns tangents as it turns the surface: the bitangent rebuilt from
    the loaded frame (w·N × T) is the transformed bitangent of the file, also through a mirroring
    transform (which flips the handedness)."""
    import trimesh

    from warpbump.geometry.tangents import bitangents
    from warpbump.io.meshes import _glb_json, _glb_with_json, _rename_attribute, _to_trimesh

    mesh = _with_file_tangents(procedural.uv_sphere(1.0, 6, 12))
    b_file = bitangents(mesh.corner_normals, mesh.corner_tangents)
    angle = np.radians(30)
    turn = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    for linear in (2.0 * turn, turn @ np.diag([-1.0, 1.0, 1.0])):
        transform = np.eye(4)
        transform[:3, :3] = linear
        scene = trimesh.Scene()
        scene.add_geometry(_to_trimesh(mesh), transform=transform)
        data = trimesh.exchange.gltf.export_glb(scene)
        tree = _glb_json(data, "scene")
        assert _rename_attribute(tree, "_TANGENT", "TANGENT")
        path = tmp_path / "node.glb"
        path.write_bytes(_glb_with_json(data, tree))
        back = load_mesh(path)
        assert back.has_tangents
        # the faces keep their order; a mirroring transform may reverse a face's corners
        expected = mesh.corner_positions() @ linear.T
        got = back.corner_positions()
        np.testing.assert_allclose(got.mean(axis=1), expected.mean(axis=1), atol=1e-5)
        match = np.argmin(np.linalg.norm(got[:, :, None] - expected[:, None], axis=-1), axis=2)
        b_expected = np.take_along_axis(b_file @ linear.T, match[..., None], axis=1)
        b_expected /= np.linalg.norm(b_expected, axis=-1, keepdims=True)
        b_back = bitangents(back.corner_normals, back.corner_tangents)
        assert np.einsum("fki,fki->fk", b_back, b_expected).min() > 1 - 1e-6


def test_replacing_uvs_or_normals_drops_file_tangents():
    mesh = _with_file_tangents(procedural.uv_sphere(1.0, 4, 8))
    assert mesh.replace(name="x").has_tangents
    assert not mesh.replace(corner_uvs=mesh.corner_uvs * 0.5).has_tangents
    assert not mesh.replace(corner_normals=mesh.smooth_corner_normals()).has_tangents
    with pytest.raises(InputError, match="corner_tangents"):
        Mesh(mesh.positions, mesh.faces, corner_tangents=np.zeros((mesh.n_faces, 3, 3)))
