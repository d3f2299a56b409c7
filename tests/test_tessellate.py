"""Crack-free tessellation: watertight stays watertight, no T-junctions, per-corner data per side."""

from __future__ import annotations

import numpy as np
import pytest

from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh, weld_positions
from warpbump.geometry.tessellate import tessellate
from warpbump.types import InputError


# ------------------------------------------------------------------------------------ helpers
def welded_faces(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    pos, inv = weld_positions(mesh.positions)
    return pos, inv[mesh.faces]


def edge_table(mesh: Mesh):
    """Directed edges by welded positions: (keys (3F,), undirected keys (3F,), n positions)."""
    pos, f = welded_faces(mesh)
    a, b = f.reshape(-1), np.roll(f, -1, axis=1).reshape(-1)
    n = len(pos)
    return a * n + b, np.minimum(a, b) * n + np.maximum(a, b), n


def is_watertight(mesh: Mesh) -> bool:
    """Every edge (by welded positions) is used by exactly two faces, once in each direction."""
    directed, undirected, n = edge_table(mesh)
    _, counts = np.unique(undirected, return_counts=True)
    reverse = (directed % n) * n + directed // n
    return bool(
        (counts == 2).all() and len(np.unique(directed)) == len(directed) and np.isin(reverse, directed).all()
    )


def boundary_edges(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """(positions, (B, 2) welded vertex pairs) of the edges used by one face only."""
    pos, f = welded_faces(mesh)
    a, b = f.reshape(-1), np.roll(f, -1, axis=1).reshape(-1)
    key = np.minimum(a, b) * len(pos) + np.maximum(a, b)
    uniq, counts = np.unique(key, return_counts=True)
    once = uniq[counts == 1]
    return pos, np.stack([once // len(pos), once % len(pos)], axis=1)


def t_junctions(mesh: Mesh, rel_tol: float = 1e-9) -> int:
    """How many (vertex, edge) pairs have the vertex strictly inside the edge."""
    pos, f = welded_faces(mesh)
    a, b = f.reshape(-1), np.roll(f, -1, axis=1).reshape(-1)
    key = np.unique(np.minimum(a, b) * len(pos) + np.maximum(a, b))
    lo, hi = key // len(pos), key % len(pos)
    found = 0
    for s in range(0, len(lo), 256):
        p0, d = pos[lo[s : s + 256]], pos[hi[s : s + 256]] - pos[lo[s : s + 256]]
        length2 = np.einsum("ij,ij->i", d, d)[:, None]
        x = pos[None, :, :] - p0[:, None, :]
        t = np.einsum("evc,ec->ev", x, d) / length2
        off = x - t[..., None] * d[:, None, :]
        dist2 = np.einsum("evc,evc->ev", off, off)
        inside = (t > 1e-9) & (t < 1 - 1e-9) & (dist2 <= rel_tol**2 * length2)
        found += int(inside.sum())
    return found


def edge_lengths(mesh: Mesh) -> np.ndarray:
    p = mesh.positions[mesh.faces]
    return np.linalg.norm(np.roll(p, -1, axis=1) - p, axis=-1)


def source_barycentrics(src: Mesh, out: Mesh) -> np.ndarray:
    """(F, 3, 3) barycentric coordinates of every result corner in its source triangle."""
    tri = src.positions[src.faces[out.face_polygons]]  # (F, 3 source corners, 3)
    p = out.positions[out.faces]  # (F, 3 corners, 3)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = p - tri[:, None, 0]
    g = np.stack(
        [
            np.stack([np.einsum("fi,fi->f", e1, e1), np.einsum("fi,fi->f", e1, e2)], -1),
            np.stack([np.einsum("fi,fi->f", e2, e1), np.einsum("fi,fi->f", e2, e2)], -1),
        ],
        -2,
    )
    rhs = np.stack([np.einsum("fki,fi->fk", d, e1), np.einsum("fki,fi->fk", d, e2)], -1)
    st = np.linalg.solve(g[:, None], rhs[..., None])[..., 0]  # (F, 3, 2)
    return np.concatenate([1 - st.sum(-1, keepdims=True), st], axis=-1)


def jittered_plane(segments: int = 6, amount: float = 0.3, seed: int = 3) -> Mesh:
    """A plane grid with interior vertices moved in-plane (uneven edges, UVs of the original grid)."""
    m = procedural.plane(1.0, segments)
    rng = np.random.default_rng(seed)
    pos = m.positions.copy()
    interior = (np.abs(pos[:, :2]) < 0.5 - 1e-9).all(axis=1)
    pos[interior, :2] += rng.uniform(-amount, amount, (interior.sum(), 2)) / segments
    return m.replace(positions=pos)


SUBJECTS = {
    "uv_sphere": lambda: procedural.uv_sphere(1.0, 6, 12),
    "box": procedural.box,
    "mirrored_plane": lambda: procedural.plane(1.0, 2, mirrored_u=True),
}
CLOSED = ("uv_sphere", "box")


def test_helpers_detect_cracks_and_t_junctions():
    box = procedural.box()
    assert is_watertight(box) and t_junctions(box) == 0
    # split one triangle 1→2 without its neighbour: a T-junction and an open edge
    p = box.positions
    f0 = box.faces[0]
    mid = 0.5 * (p[f0[0]] + p[f0[1]])
    faces = np.concatenate([[[f0[0], 8, f0[2]], [8, f0[1], f0[2]]], box.faces[1:]])
    bad = Mesh(np.concatenate([p, [mid]]), faces)
    assert not is_watertight(bad)
    assert t_junctions(bad) == 1


# ------------------------------------------------------------------------------------ uniform
@pytest.mark.parametrize("name", SUBJECTS)
@pytest.mark.parametrize("levels", [0, 1, 2, 3])
def test_uniform_counts(name, levels):
    src = SUBJECTS[name]()
    out = tessellate(src, levels=levels)
    assert out.n_faces == src.n_faces * 4**levels
    # Euler bookkeeping per level: V' = V + E, E' = 2E + 3F, F' = 4F
    _, undirected, _ = edge_table(src)
    v, e, f = src.n_vertices, len(np.unique(undirected)), src.n_faces
    for _ in range(levels):
        v, e, f = v + e, 2 * e + 3 * f, 4 * f
    assert out.n_vertices == v
    assert len(np.unique(edge_table(out)[1])) == e
    assert out.metadata["tessellation"]["passes"] == levels
    # children of a source triangle are contiguous and in source order
    assert np.array_equal(out.face_polygons, np.repeat(np.arange(src.n_faces), 4**levels))


@pytest.mark.parametrize("name", CLOSED)
def test_uniform_stays_watertight_without_t_junctions(name):
    src = SUBJECTS[name]()
    assert is_watertight(src)
    for levels in (1, 2):
        out = tessellate(src, levels=levels)
        assert is_watertight(out)
        assert t_junctions(out) == 0


def test_mirrored_plane_boundary_unchanged():
    src = SUBJECTS["mirrored_plane"]()
    pos0, b0 = boundary_edges(src)
    for out in (tessellate(src, levels=2), tessellate(src, edge_length=0.07)):
        pos, b = boundary_edges(out)
        assert t_junctions(out) == 0
        # the boundary is the same square outline: same length, every boundary vertex on it
        length = np.linalg.norm(pos[b[:, 0]] - pos[b[:, 1]], axis=1).sum()
        assert length == pytest.approx(np.linalg.norm(pos0[b0[:, 0]] - pos0[b0[:, 1]], axis=1).sum())
        on = np.isclose(np.abs(pos[b.reshape(-1)][:, :2]), 0.5).any(axis=1)
        assert on.all()
        # interior edges are shared by exactly two faces
        _, undirected, _ = edge_table(out)
        _, counts = np.unique(undirected, return_counts=True)
        assert set(counts.tolist()) <= {1, 2}
    assert len(boundary_edges(tessellate(src, levels=2))[1]) == len(b0) * 4


@pytest.mark.parametrize("name", SUBJECTS)
def test_corner_attributes_interpolated_per_side(name):
    src = SUBJECTS[name]()
    for out in (tessellate(src, levels=2), tessellate(src, edge_length=0.2)):
        bary = source_barycentrics(src, out)
        assert (bary > -1e-9).all() and (bary < 1 + 1e-9).all()  # inside the recorded source
        uv = np.einsum("fkj,fjc->fkc", bary, src.corner_uvs[out.face_polygons])
        assert np.abs(uv - out.corner_uvs).max() < 1e-12
        n = np.einsum("fkj,fjc->fkc", bary, src.corner_normals[out.face_polygons])
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        assert np.abs(n - out.corner_normals).max() < 1e-12


def test_sphere_seam_stays_split():
    src = SUBJECTS["uv_sphere"]()
    out = tessellate(src, levels=2)
    p = out.positions[out.faces]
    # corners on the u = 0 ≡ 1 meridian, off the pole fans (whose pole corner has mid-segment u)
    cap = np.isin(src.faces, [0, 1]).any(axis=1)[out.face_polygons]
    seam = (np.abs(p[..., 1]) < 1e-12) & (p[..., 0] > 1e-9) & ~cap[:, None]
    u = out.corner_uvs[..., 0][seam]
    assert set(np.unique(u).tolist()) == {0.0, 1.0}
    # each face on the seam uses the side its other corners are on
    face_u = out.corner_uvs[..., 0].mean(axis=1, keepdims=True)
    side = np.broadcast_to(face_u, seam.shape)[seam]
    assert np.array_equal(u == 1.0, side > 0.5)
    # seam positions are shared: one welded position, two UVs
    for v in np.unique(out.faces[seam]):
        assert set(out.corner_uvs[..., 0][(out.faces == v) & ~cap[:, None]].tolist()) == {0.0, 1.0}


def test_box_hard_edges_and_charts_kept():
    src = procedural.box()
    out = tessellate(src, levels=3)
    assert np.array_equal(out.corner_normals, src.corner_normals[out.face_polygons])
    # on a cube edge, corners of the two faces keep their own normal and chart
    p = out.positions[out.faces]
    on_edge = (np.isclose(np.abs(p), 0.5).sum(axis=-1) >= 2) & ~(np.isclose(np.abs(p), 0.5).all(axis=-1))
    for v in np.unique(out.faces[on_edge])[:10]:
        normals = np.unique(out.corner_normals[out.faces == v], axis=0)
        assert len(normals) == 2
    assert is_watertight(out)


# ------------------------------------------------------------------------------------ adaptive
@pytest.mark.parametrize("name", SUBJECTS)
@pytest.mark.parametrize("target", [0.3, 0.11])
def test_adaptive_edge_length(name, target):
    src = SUBJECTS[name]()
    out = tessellate(src, edge_length=target)
    assert edge_lengths(out).max() <= target
    assert t_junctions(out) == 0
    if name in CLOSED:
        assert is_watertight(out)


def test_adaptive_is_conformal_on_uneven_mesh_and_cheaper_than_uniform():
    src = jittered_plane()
    target = 0.06
    out = tessellate(src, edge_length=target)
    assert edge_lengths(out).max() <= target
    assert t_junctions(out) == 0
    _, undirected, _ = edge_table(out)
    assert set(np.unique(undirected, return_counts=True)[1].tolist()) <= {1, 2}
    passes = out.metadata["tessellation"]["passes"]
    assert out.n_faces < src.n_faces * 4**passes  # only what needed splitting was split
    # every triangle keeps the source's orientation
    assert (out.face_normals()[:, 2] > 0).all()
    # uneven source: source triangles were refined to different depths
    children = np.bincount(out.face_polygons)
    assert len(np.unique(children)) > 1 and (children < 4**passes).all()


def test_adaptive_single_triangle_patterns():
    # edges 1, ~1.04, 0.3: the first pass splits two edges (1→3), later passes the rest
    tri = Mesh([[0, 0, 0], [1, 0, 0], [0, 0.3, 0]], [[0, 1, 2]], [[[0, 0], [1, 0], [0, 0.3]]])
    out = tessellate(tri, edge_length=0.5)
    assert edge_lengths(out).max() <= 0.5
    assert t_junctions(out) == 0
    assert out.face_areas().sum() == pytest.approx(0.15)
    one = tessellate(tri, edge_length=1.02)  # only the hypotenuse: one bisection
    assert one.n_faces == 2 and one.n_vertices == 4
    two = tessellate(tri, edge_length=0.99)  # the two long edges: one 1→3 split
    assert two.n_faces == 3 and two.n_vertices == 5 and edge_lengths(two).max() <= 0.99
    # the quad left beside the cut-off corner is split along its shorter diagonal, (0, 0)–(0.5, 0.15)
    # (0.522 long) rather than (0.5, 0)–(0, 0.3) (0.583)
    corners = two.positions[two.faces][:, :, :2]
    edges = {
        tuple(sorted((tuple(a), tuple(b))))
        for f in corners
        for a, b in zip(f, np.roll(f, 1, axis=0), strict=True)
    }
    assert ((0.0, 0.0), (0.5, 0.15)) in edges and ((0.0, 0.3), (0.5, 0.0)) not in edges


@pytest.mark.parametrize("name", SUBJECTS)
def test_adaptive_texel_density(name):
    src = SUBJECTS[name]()
    w, h = 24, 16
    out = tessellate(src, texel_density=(w, h))
    d = (np.roll(out.corner_uvs, -1, axis=1) - out.corner_uvs) * [w, h]
    assert np.linalg.norm(d, axis=-1).max() <= 1.0  # on every side of every edge
    assert t_junctions(out) == 0
    if name in CLOSED:
        assert is_watertight(out)
    assert out.metadata["tessellation"]["texel_density"] == (w, h)


def test_adaptive_combined_targets_and_no_op():
    src = procedural.box()
    both = tessellate(src, edge_length=0.2, texel_density=(16, 16))
    assert edge_lengths(both).max() <= 0.2
    d = (np.roll(both.corner_uvs, -1, axis=1) - both.corner_uvs) * 16
    assert np.linalg.norm(d, axis=-1).max() <= 1.0
    same = tessellate(src, edge_length=10.0)
    assert same.n_faces == src.n_faces and same.metadata["tessellation"]["passes"] == 0
    assert np.array_equal(same.faces, src.faces)


def test_unwelded_input_is_welded_first():
    box = procedural.box()
    soup = Mesh(box.positions[box.faces].reshape(-1, 3), np.arange(36).reshape(-1, 3), box.corner_uvs)
    out = tessellate(soup, levels=2)
    assert out.n_vertices == tessellate(box, levels=2).n_vertices
    directed = out.faces.reshape(-1) * out.n_vertices + np.roll(out.faces, -1, axis=1).reshape(-1)
    assert len(np.unique(directed)) == len(directed)
    assert is_watertight(out)
    assert out.corner_normals is None


def test_face_polygons_point_at_source_triangles():
    src = procedural.box()  # 2 triangles per quad, face_polygons 0..11 (one per triangle here)
    src = src.replace(face_polygons=np.arange(12) // 2)
    out = tessellate(src, levels=1)
    assert np.array_equal(out.face_polygons, np.repeat(np.arange(12), 4))
    assert np.array_equal(src.face_polygons[out.face_polygons], np.repeat(np.arange(6), 8))


# ------------------------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({}, "give levels"),
        ({"levels": 1, "edge_length": 0.1}, "either levels"),
        ({"levels": -1}, "levels must be"),
        ({"levels": 1.5}, "must be an integer"),
        ({"levels": True}, "must be an integer"),
        ({"levels": 9}, "exceeds max_levels"),
        ({"edge_length": 0.0}, "positive"),
        ({"edge_length": float("nan")}, "positive"),
        ({"edge_length": "1"}, "must be a number"),
        ({"texel_density": 16}, "width, height"),
        ({"texel_density": (16, 0)}, "height must be"),
        ({"levels": 5, "max_faces": 1000}, "max_faces"),
        ({"edge_length": 1e-2, "max_levels": 3}, "max_levels=3 passes"),
        ({"edge_length": 1e-3, "max_levels": 12, "max_faces": 100_000}, "max_faces"),
        ({"levels": 1, "max_levels": -1}, "max_levels must be"),
    ],
)
def test_bad_inputs(kwargs, message):
    with pytest.raises(InputError, match=message):
        tessellate(procedural.box(), **kwargs)


def test_texel_density_needs_uvs_and_mesh_type():
    with pytest.raises(InputError, match="texture coordinates"):
        tessellate(procedural.box().replace(corner_uvs=None), texel_density=(8, 8))
    with pytest.raises(InputError, match="needs a Mesh"):
        tessellate("box.obj", levels=1)
