"""True displacement: one move per welded position, along its smooth normal; no cracks."""

from __future__ import annotations

import numpy as np
import pytest

from warpbump.displacement.displace import DisplacedMesh, displace
from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh, weld_positions
from warpbump.geometry.tessellate import tessellate
from warpbump.io.meshes import load_mesh, save_mesh
from warpbump.types import InputError


def is_watertight(mesh: Mesh) -> bool:
    """Every edge, by welded (bit-identical) positions, is used once in each direction."""
    pos, inv = weld_positions(mesh.positions)
    f = inv[mesh.faces]
    a, b = f.reshape(-1), np.roll(f, -1, axis=1).reshape(-1)
    n = len(pos)
    directed = a * n + b
    _, counts = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_counts=True)
    return bool(
        (counts == 2).all()
        and len(np.unique(directed)) == len(directed)
        and np.isin(b * n + a, directed).all()
    )


def texel_aligned_plane(w: int, h: int) -> Mesh:
    """A unit plane whose UVs run from the first texel centre to the last, so that after
    ``levels`` uniform subdivisions with w = h = 2**levels + 1 every vertex sits on a texel centre."""
    m = procedural.plane(1.0, 1)
    uv = (0.5 + m.corner_uvs * [w - 1, h - 1]) / [w, h]
    return m.replace(corner_uvs=uv)


@pytest.fixture
def sphere():
    return tessellate(procedural.uv_sphere(1.0, 8, 16), levels=1)


# ------------------------------------------------------------------------------ normal mode
def test_zero_height_leaves_positions_unchanged(sphere):
    for height, mid in ((np.zeros((8, 8)), 0.0), (np.full((5, 7), 0.5), 0.5)):
        out = displace(sphere, height, scale=3.0, mid_level=mid)
        assert isinstance(out, DisplacedMesh)
        assert np.array_equal(out.mesh.positions, sphere.positions)
        assert np.array_equal(out.displacement, np.zeros(sphere.n_vertices))
        assert np.array_equal(out.mesh.faces, sphere.faces)
        assert np.array_equal(out.mesh.corner_uvs, sphere.corner_uvs)
        assert out.base is sphere and out.max_displacement == 0.0


@pytest.mark.parametrize("rings, segments, radial_tol", [(16, 32, 1e-5), (8, 16, 2e-5)])
def test_constant_height_on_sphere(rings, segments, radial_tol):
    src = procedural.uv_sphere(1.0, rings, segments)
    scale, h, mid = 0.1, 0.7, 0.2
    out = displace(src, np.full((6, 6), h), scale=scale, mid_level=mid)
    d = scale * (h - mid)
    # exactly scale·(h − mid) along the angle-weighted smooth normal of every position
    assert np.abs(out.displacement - d).max() < 1e-15
    move = out.mesh.positions - src.positions
    assert np.abs(move - src.vertex_normals() * d).max() < 1e-15
    assert np.abs(np.linalg.norm(move, axis=1) - d).max() < 1e-15
    # the radius grows by d (up to the tilt of the polyhedral normal from the radial direction)
    r = np.linalg.norm(out.mesh.positions, axis=1)
    assert np.abs(r - (1.0 + d)).max() < radial_tol
    assert np.allclose(out.mesh.positions[:2], [[0, 0, 1 + d], [0, 0, -1 - d]], atol=1e-15)  # poles
    assert out.max_displacement == pytest.approx(d)


def test_seam_positions_move_once_no_cracks(sphere):
    w = 16
    height = np.tile(np.arange(w, dtype=float) / (w - 1), (8, 1))  # ramp in u: 0 at u=0, 1 at u=1
    out = displace(sphere, height, scale=0.2, mid_level=0.5, wrap=False)
    assert is_watertight(sphere) and is_watertight(out.mesh)
    assert len(weld_positions(out.mesh.positions)[0]) == sphere.n_vertices
    # a seam position (u = 0 on one side, u = 1 on the other) gets the mean of its two samples
    p = sphere.positions
    seam = np.flatnonzero((np.abs(p[:, 1]) < 1e-12) & (p[:, 0] > 1e-9))
    assert len(seam) > 0
    assert np.allclose(out.displacement[seam], 0.2 * (0.5 * (0.0 + 1.0) - 0.5), atol=1e-15)
    # the naive per-corner displacement would crack along the seam
    corner_h = np.where(sphere.corner_uvs[..., 0] > 0.5, 1.0, 0.0)  # the clamped ramp at u ∈ {0, 1}
    n = sphere.vertex_normals()[sphere.faces]
    naive_pos = (sphere.positions[sphere.faces] + 0.2 * (corner_h - 0.5)[..., None] * n).reshape(-1, 3)
    on_seam = np.isin(sphere.faces, seam).reshape(-1)
    naive_pos[~on_seam] = sphere.positions[sphere.faces].reshape(-1, 3)[~on_seam]
    naive = Mesh(naive_pos, np.arange(naive_pos.shape[0]).reshape(-1, 3))
    assert not is_watertight(naive)


def test_pole_averages_its_uv_copies():
    src = procedural.uv_sphere(1.0, 4, 8)
    w = 8  # one texel per segment: each pole corner's u = (j + 0.5)/8 hits texel j's centre
    height = np.tile(np.arange(w, dtype=float), (4, 1))
    out = displace(src, height, scale=1.0)
    # the north pole has 8 corners with 8 distinct UVs, averaged with equal weight: mean(0..7)
    assert out.displacement[0] == pytest.approx(3.5, abs=1e-12)


def test_copy_weighting_is_per_uv_copy_not_per_corner():
    # a fan of 3 triangles on one chart and 1 on another meeting at the centre vertex
    pos = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]
    faces = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]]
    uv_a = [[0.25, 0.5], [0.3, 0.5], [0.25, 0.55]]  # chart A: left half of the map (h = 0)
    uv_b = [[0.75, 0.5], [0.8, 0.5], [0.75, 0.55]]  # chart B: right half (h = 1)
    mesh = Mesh(pos, faces, [uv_a, uv_a, uv_a, uv_b])
    height = np.tile([0.0, 0.0, 1.0, 1.0], (4, 1))
    out = displace(mesh, height, scale=1.0, wrap=False)
    assert out.displacement[0] == pytest.approx(0.5)  # (0 + 1)/2, not (0 + 0 + 0 + 1)/4


def test_uv_copies_match_a_dictionary():
    """`_unique_copies` groups corners by (position, UV bits, -0.0 == 0.0) like a dict would, and
    names each group's first corner; positions with one UV and with several are mixed."""
    from warpbump.displacement.displace import _unique_copies

    rng = np.random.default_rng(3)
    for n in (1, 7, 300):
        vertex = rng.integers(0, max(n // 3, 1), n)
        uv = rng.integers(0, 3, (n, 2)) * 0.5
        uv[rng.random(n) < 0.7] = [0.25, 0.75]  # most corners agree, as off UV seams
        uv[rng.random(uv.shape) < 0.1] *= -1.0
        copy, first = _unique_copies(vertex, uv)
        groups: dict = {}
        for corner, key in enumerate(zip(vertex.tolist(), (uv + 0.0).tolist(), strict=True)):
            groups.setdefault((key[0], tuple(key[1])), []).append(corner)
        assert len(first) == len(groups) and sorted(first.tolist()) == sorted(g[0] for g in groups.values())
        for members in groups.values():
            assert len(set(copy[members].tolist())) == 1 and first[copy[members[0]]] == members[0]


def test_displacement_does_not_depend_on_the_order_of_faces():
    """A position's UV copies are summed in UV order, not in the order its corners come: the same
    fan listed face by face in any order moves its centre by exactly the same amount (to the bit;
    three copies, so a different order of summation would round differently)."""
    img = np.array([[0.1, 0.2, 0.4]])
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    uv = np.full((3, 3, 2), 0.5)
    uv[:, 0, 0] = [5 / 6, 1 / 6, 1 / 2]  # the centre's copy in each face: texels 2, 0, 1
    moved = set()
    for order in ([0, 1, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]):
        out = displace(Mesh(pos, faces[order], uv[order]), img, scale=1.0, wrap=False)
        moved.add(float(out.displacement[0]))
    assert moved == {((0.1 + 0.2) + 0.4) / 3}


def test_hard_edges_do_not_crack_and_stay_hard():
    box = tessellate(procedural.box(), levels=2)
    out = displace(box, np.full((4, 4), 1.0), scale=0.1)
    assert is_watertight(out.mesh)
    assert np.allclose(np.linalg.norm(out.offsets, axis=1), 0.1)
    # positions on a cube edge keep two normals (one per side); face-interior positions one
    p = box.positions
    on_edge = np.isclose(np.abs(p), 0.5).sum(axis=1) == 2
    interior = np.isclose(np.abs(p), 0.5).sum(axis=1) == 1
    cn = out.mesh.corner_normals
    for v in np.flatnonzero(on_edge):
        assert len(np.unique(np.round(cn[box.faces == v], 12), axis=0)) == 2
    for v in np.flatnonzero(interior):
        assert len(np.unique(np.round(cn[box.faces == v], 12), axis=0)) == 1
    smooth = displace(box, np.full((4, 4), 1.0), scale=0.1, keep_hard_edges=False)
    assert np.array_equal(smooth.mesh.positions, out.mesh.positions)
    assert np.allclose(smooth.mesh.corner_normals, smooth.mesh.smooth_corner_normals(), atol=1e-12)


def test_smooth_base_gets_smooth_normals(sphere):
    out = displace(sphere, np.random.default_rng(0).random((8, 8)), scale=0.05)
    assert np.allclose(out.mesh.corner_normals, out.mesh.smooth_corner_normals(), atol=1e-12)
    no_normals = displace(sphere.replace(corner_normals=None), np.zeros((2, 2)) + 1, scale=0.05)
    assert np.allclose(no_normals.mesh.corner_normals, no_normals.mesh.smooth_corner_normals(), atol=1e-12)


def test_analytic_height_at_texel_centres():
    levels = 3
    w = h = 2**levels + 1
    mesh = tessellate(texel_aligned_plane(w, h), levels=levels)

    def f(u, v):
        return 0.5 + 0.3 * np.sin(7.0 * u) * np.cos(5.0 * v) + 0.1 * u * u

    x, y = np.meshgrid(np.arange(w), np.arange(h))
    image = f((x + 0.5) / w, 1.0 - (y + 0.5) / h)
    scale, mid = 0.25, 0.4
    out = displace(mesh, image, scale=scale, mid_level=mid)
    uv = np.zeros((mesh.n_vertices, 2))
    uv[mesh.faces.reshape(-1)] = mesh.corner_uvs.reshape(-1, 2)
    expected = scale * (f(uv[:, 0], uv[:, 1]) - mid)
    assert np.abs(out.mesh.positions[:, 2] - expected).max() < 1e-6
    assert np.array_equal(out.mesh.positions[:, :2], mesh.positions[:, :2])


def test_bilinear_height_on_adaptive_plane():
    # a height bilinear in (u, v) is reproduced exactly by the bilinear sampler inside the map
    w, h = 12, 10
    mesh = tessellate(texel_aligned_plane(w, h), texel_density=(w, h))

    def f(u, v):
        return 0.2 + 0.5 * u - 0.3 * v + 0.8 * u * v

    x, y = np.meshgrid(np.arange(w), np.arange(h))
    image = f((x + 0.5) / w, 1.0 - (y + 0.5) / h)
    out = displace(mesh, image, scale=2.0, mid_level=0.5, wrap=False)
    uv = np.zeros((mesh.n_vertices, 2))
    uv[mesh.faces.reshape(-1)] = mesh.corner_uvs.reshape(-1, 2)
    assert np.abs(out.mesh.positions[:, 2] - 2.0 * (f(uv[:, 0], uv[:, 1]) - 0.5)).max() < 1e-6


# ------------------------------------------------------------------------------ vector mode
@pytest.mark.parametrize(
    "make", [lambda: tessellate(procedural.uv_sphere(1.0, 8, 16), levels=1), procedural.box]
)
def test_flat_vector_equals_normal_mode(make):
    mesh = make()
    vec = displace(mesh, np.broadcast_to([0.0, 0.0, 1.0], (4, 4, 3)), scale=0.3, mode="vector")
    nrm = displace(mesh, np.ones((4, 4)), scale=0.3)
    assert np.abs(vec.mesh.positions - nrm.mesh.positions).max() < 1e-12
    assert np.abs(vec.displacement - nrm.displacement).max() < 1e-12
    # mid-level applies per channel: (m, m, m + 1) is the same flat vector
    mid = displace(mesh, np.broadcast_to([0.5, 0.5, 1.5], (4, 4, 3)), scale=0.3, mid_level=0.5, mode="vector")
    assert np.abs(mid.mesh.positions - nrm.mesh.positions).max() < 1e-12


def test_vector_mode_tangent_axes_on_plane():
    plane = tessellate(procedural.plane(1.0, 2), levels=1)  # u = x + 0.5, v = y + 0.5: T = +x, B = +y
    for rgb, axis in (
        ([1.0, 0.0, 0.0], [1, 0, 0]),
        ([0.0, 1.0, 0.0], [0, 1, 0]),
        ([0.0, 0.0, -1.0], [0, 0, -1]),
    ):
        out = displace(plane, np.broadcast_to(rgb, (3, 3, 3)), scale=0.05, mode="vector")
        assert np.abs(out.offsets - 0.05 * np.array(axis, dtype=float)).max() < 1e-6
        assert is_watertight(out.mesh) is False  # a plane has a boundary; positions still one per vertex
        assert len(weld_positions(out.mesh.positions)[0]) == plane.n_vertices
    out = displace(plane, np.broadcast_to([1.0, 0.0, 0.0], (3, 3, 3)), scale=0.05, mode="vector")
    assert np.abs(out.displacement).max() < 1e-6  # purely tangential: no normal component


def test_vector_seam_vertices_move_identically():
    mesh = tessellate(procedural.uv_sphere(1.0, 8, 16), levels=1)
    rng = np.random.default_rng(1)
    out = displace(mesh, rng.uniform(-1, 1, (8, 16, 3)), scale=0.02, mode="vector")
    assert is_watertight(out.mesh)
    assert len(weld_positions(out.mesh.positions)[0]) == mesh.n_vertices


# ------------------------------------------------------------------------------ io + misc
@pytest.mark.parametrize("ext", [".obj", ".ply", ".glb"])
def test_result_saves_and_reloads(tmp_path, ext):
    box = tessellate(procedural.box(), levels=1)
    out = displace(box, np.random.default_rng(2).random((8, 8)), scale=0.05, mid_level=0.5)
    path = save_mesh(out.mesh, tmp_path / f"displaced{ext}")
    back = load_mesh(path)
    assert back.n_faces == out.mesh.n_faces
    assert np.allclose(np.sort(back.positions, axis=0), np.sort(out.mesh.positions, axis=0), atol=1e-6)
    assert is_watertight(back)


def test_unwelded_input_is_welded():
    box = procedural.box()
    soup = Mesh(box.positions[box.faces].reshape(-1, 3), np.arange(36).reshape(-1, 3), box.corner_uvs)
    out = displace(soup, np.ones((2, 2)), scale=0.1)
    assert out.base.n_vertices == 8 and out.displacement.shape == (8,)
    assert is_watertight(out.mesh)


def test_metadata_and_device(device):
    out = displace(procedural.box(), np.ones((2, 2)), scale=0.1, device=device)
    meta = out.mesh.metadata["displacement"]
    assert (
        meta["mode"] == "normal" and meta["scale"] == 0.1 and meta["max_displacement"] == pytest.approx(0.1)
    )
    assert out.scale == 0.1 and out.mid_level == 0.0 and out.mode == "normal"


@pytest.mark.parametrize(
    "height, kwargs, message",
    [
        (np.ones((4, 4, 3)), {}, "mode='vector'"),
        (np.ones((4, 4)), {"mode": "vector"}, r"shape \(H, W, 3\)"),
        (np.ones((4, 4, 2)), {"mode": "vector"}, r"shape \(H, W, 3\)"),
        (np.ones(4), {}, r"shape \(H, W\)"),
        (np.zeros((0, 4)), {}, "empty"),
        (np.array([[np.nan, 0.0]]), {}, "NaN"),
        ([["a"]], {}, "numeric"),
        (np.ones((4, 4)), {"scale": float("inf")}, "scale must be"),
        (np.ones((4, 4)), {"scale": True}, "scale must be"),
        (np.ones((4, 4)), {"mid_level": "0.5"}, "mid_level must be"),
        (np.ones((4, 4)), {"mode": "bump"}, "unknown displacement mode"),
        (np.ones((4, 4)), {"wrap": "yes"}, "wrap must be"),
        (np.ones((4, 4)), {"device": "cuda:99"}, "unknown device"),
    ],
)
def test_bad_inputs(height, kwargs, message):
    kwargs = {"scale": 1.0, **kwargs}
    with pytest.raises(InputError, match=message):
        displace(procedural.box(), height, **kwargs)


def test_needs_uvs_and_a_mesh():
    with pytest.raises(InputError, match="texture coordinates"):
        displace(procedural.box().replace(corner_uvs=None), np.ones((2, 2)), scale=1.0)
    with pytest.raises(InputError, match="needs a Mesh"):
        displace(np.zeros((3, 3)), np.ones((2, 2)), scale=1.0)


def test_single_channel_image_accepted():
    a = displace(procedural.box(), np.full((3, 3, 1), 0.5), scale=1.0)
    b = displace(procedural.box(), np.full((3, 3), 0.5), scale=1.0)
    assert np.array_equal(a.mesh.positions, b.mesh.positions)
