"""Tangent frames: the MikkTSpace port against the C reference, the averaged T/B/N basis against
analytic gradients, and the Warp frame functions against a NumPy float64 oracle.

The reference is Mikkelsen's ``mikktspace.c``, vendored in ``tests/oracles/mikktspace/`` and
compiled with the system C compiler on first use (``oracles.mikktspace_reference``). Without a C
compiler the reference tests fail, saying so; they never skip.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from oracles.mikktspace_reference import reference_tangents

from warpbump.geometry import tangents as tg
from warpbump.geometry.mesh import Mesh, weld_positions
from warpbump.kernels import frames
from warpbump.types import InputError, TangentBasis


def sane(tangents: np.ndarray, normals: np.ndarray, tol: float = 1e-4) -> np.ndarray:
    """(F, 3) bool: finite unit tangent orthogonal to the normal, sign exactly ±1."""
    t = tangents[..., :3].astype(np.float64)
    ok = np.isfinite(tangents).all(axis=-1)
    t = np.where(ok[..., None], t, 0.0)
    ok &= np.abs(np.linalg.norm(t, axis=-1) - 1.0) < tol
    ok &= np.abs(np.sum(t * normals, axis=-1)) < tol
    return ok & ((tangents[..., 3] == 1.0) | (tangents[..., 3] == -1.0))


def compare_with_reference(mesh: Mesh, ref: np.ndarray, ours: np.ndarray) -> dict:
    """Per-corner agreement: signs must be identical everywhere; tangents must agree wherever the
    reference's own tangent is a unit vector ⟂ N (elsewhere we substitute one, and check it)."""
    n = mesh.shading_normals()
    assert ours.shape == (mesh.n_faces, 3, 4) and ours.dtype == np.float32
    assert sane(ours, n).all(), "every output tangent must be a finite unit vector ⟂ N, w = ±1"
    ref_ok = sane(ref, n)
    err = np.abs(ours[..., :3] - ref[..., :3]).max(axis=-1)
    return {
        "max_err": float(err[ref_ok].max(initial=0.0)),
        "sign_mismatch": int(np.count_nonzero(ours[..., 3] != ref[..., 3])),
        "substituted": int(np.count_nonzero(~ref_ok)),
    }


# ============================================================================== test meshes
def grid(nx: int, ny: int):
    """Vertex (u, v) in [0, 1]² of an (nx+1)×(ny+1) grid and its CCW triangles (a, b, c), (a, c, d)."""
    i, j = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="xy")
    idx = j * (nx + 1) + i
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return np.stack([i.ravel() / nx, j.ravel() / ny], axis=1), faces


def uv_sphere(rings: int = 12, segments: int = 20) -> Mesh:
    """Unit latitude/longitude sphere: a UV seam at u = 0 ≡ 1 (one position, two UVs) and two
    poles, each one vertex shared by a fan whose pole corners sit mid-segment in u."""
    theta = np.arange(1, rings) * np.pi / rings
    phi = np.arange(segments) * 2.0 * np.pi / segments
    ring = np.stack(
        [
            np.outer(np.sin(theta), np.cos(phi)),
            np.outer(np.sin(theta), np.sin(phi)),
            np.repeat(np.cos(theta)[:, None], segments, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    pos = np.concatenate([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], ring])

    def vid(i, j):  # ring i in 1..rings-1
        return 2 + (i - 1) * segments + (j % segments)

    faces, uvs = [], []
    for j in range(segments):
        u0, u1, um = j / segments, (j + 1) / segments, (j + 0.5) / segments
        faces.append([0, vid(1, j), vid(1, j + 1)])
        uvs.append([[um, 1.0], [u0, 1 - 1 / rings], [u1, 1 - 1 / rings]])
        faces.append([1, vid(rings - 1, j + 1), vid(rings - 1, j)])
        uvs.append([[um, 0.0], [u1, 1 / rings], [u0, 1 / rings]])
        for i in range(1, rings - 1):
            va, vb = 1 - i / rings, 1 - (i + 1) / rings
            a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            faces += [[a, b, c], [a, c, d]]
            uvs += [[[u0, va], [u0, vb], [u1, vb]], [[u0, va], [u1, vb], [u1, va]]]
    faces = np.array(faces)
    return Mesh(pos, faces, np.array(uvs), pos[faces], name="uv_sphere")


def mirrored_plane(n: int = 8) -> Mesh:
    """A plane whose right half reuses the left half's texture mirrored: u = x on the left,
    u = 1 − x on the right (negative UV area), meeting on the mirror line u = 0.5."""
    uv, faces = grid(n, n)
    pos = np.c_[uv, np.zeros(len(uv))]
    u = np.where(uv[:, 0] > 0.5, 1.0 - uv[:, 0], uv[:, 0])
    cuv = np.stack([u, uv[:, 1]], 1)[faces]
    return Mesh(pos, faces, cuv, np.broadcast_to([0.0, 0.0, 1.0], (len(faces), 3, 3)), name="mirrored_plane")


def hard_cube(n: int = 3) -> Mesh:
    """Cube [-1, 1]³ with hard edges: per-face normals and six UV charts in a 3×2 atlas; the
    positions along the edges are shared between the faces that meet there."""
    g, f = grid(n, n)
    s = 2.0 * g - 1.0
    axes = [  # (normal, in-plane u axis, in-plane v axis): right-handed, outward
        ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
        ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
        ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
        ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
        ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
        ((0, 0, -1), (0, 1, 0), (1, 0, 0)),
    ]
    pos, faces, uvs, normals = [], [], [], []
    for k, (nrm, ua, va) in enumerate(axes):
        nrm, ua, va = (np.array(x, dtype=float) for x in (nrm, ua, va))
        p = nrm + s[:, :1] * ua + s[:, 1:] * va
        chart = (g + np.array([k % 3, k // 3])) / [3.0, 2.0]
        faces.append(f + len(pos) * len(g))
        pos.append(p)
        uvs.append(chart[f])
        normals.append(np.broadcast_to(nrm, (len(f), 3, 3)))
    pos = np.concatenate(pos)
    upos, inv = weld_positions(np.round(pos, 12))
    faces = inv[np.concatenate(faces)]
    return Mesh(upos, faces, np.concatenate(uvs), np.concatenate(normals), name="hard_cube")


def cylinder(segments: int = 16, stacks: int = 3) -> Mesh:
    """Capped cylinder (radius 1, z in [0, 2]): the side has a UV seam and radial normals; each cap
    is a fan around a centre vertex with its own planar chart and the cap normal (hard rims)."""
    phi = np.arange(segments) * 2 * np.pi / segments
    z = np.linspace(0.0, 2.0, stacks + 1)
    ring = np.stack([np.cos(phi), np.sin(phi)], 1)
    pos = np.concatenate(
        [np.c_[np.tile(ring, (stacks + 1, 1)), np.repeat(z, segments)], [[0, 0, 0], [0, 0, 2.0]]]
    )
    bottom, top = len(pos) - 2, len(pos) - 1

    def vid(k, j):
        return k * segments + (j % segments)

    faces, uvs, normals = [], [], []
    for j in range(segments):
        u0, u1 = j / segments, (j + 1) / segments
        n0, n1 = np.r_[ring[j], 0.0], np.r_[ring[(j + 1) % segments], 0.0]
        for k in range(stacks):
            v0, v1 = 0.5 * k / stacks, 0.5 * (k + 1) / stacks
            a, b, c, d = vid(k, j), vid(k, j + 1), vid(k + 1, j + 1), vid(k + 1, j)
            faces += [[a, b, c], [a, c, d]]
            uvs += [[[u0, v0], [u1, v0], [u1, v1]], [[u0, v0], [u1, v1], [u0, v1]]]
            normals += [[n0, n1, n1], [n0, n1, n0]]
        cap = lambda p, off: 0.25 + 0.2 * np.asarray(p)[:2] + off  # noqa: E731
        a, b = vid(stacks, j), vid(stacks, j + 1)
        faces.append([top, a, b])
        uvs.append([cap(np.zeros(3), [0.0, 0.5]), cap(pos[a], [0.0, 0.5]), cap(pos[b], [0.0, 0.5])])
        normals.append([[0, 0, 1.0]] * 3)
        a, b = vid(0, j), vid(0, j + 1)
        faces.append([bottom, b, a])
        uvs.append([cap(np.zeros(3), [0.5, 0.5]), cap(pos[b], [0.5, 0.5]), cap(pos[a], [0.5, 0.5])])
        normals.append([[0, 0, -1.0]] * 3)
    return Mesh(pos, np.array(faces), np.array(uvs), np.array(normals), name="cylinder")


def noisy_grid(seed: int = 7, n: int = 10) -> Mesh:
    """A bumpy grid with random vertex jitter, per-vertex UV noise strong enough to fold some
    triangles over (mixed orientations) and extra per-corner UV noise on a third of the faces
    (their corners weld with nothing); smooth normals from the mesh."""
    rng = np.random.default_rng(seed)
    uv, faces = grid(n, n)
    pos = np.c_[uv + rng.normal(0, 0.02, uv.shape), 0.3 * np.sin(5 * uv[:, 0]) * uv[:, 1]]
    pos[:, 2] += rng.normal(0, 0.03, len(uv))
    cuv = (uv + rng.normal(0, 0.05, uv.shape))[faces]
    noisy = rng.random(len(faces)) < 1 / 3
    cuv[noisy] += rng.normal(0, 0.02, cuv[noisy].shape)
    return Mesh(pos, faces, cuv, None, name="noisy_grid")


def height(p):
    return 0.2 * np.sin(3 * p[..., 0]) * np.cos(2 * p[..., 1])


def height_normal(p):
    dx = 0.6 * np.cos(3 * p[..., 0]) * np.cos(2 * p[..., 1])
    dy = -0.4 * np.sin(3 * p[..., 0]) * np.sin(2 * p[..., 1])
    n = np.stack([-dx, -dy, np.ones_like(dx)], -1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def flawed_grid(n: int = 6) -> Mesh:
    """A height-field grid (analytic normals, shared UVs) plus one degenerate triangle (two
    distinct vertices at the same position) and one triangle with zero UV area (collinear UVs,
    still connected to its neighbours)."""
    uv, faces = grid(n, n)
    pos = np.c_[uv, np.zeros(len(uv))]
    pos[:, 2] = height(pos)
    vuv = uv.copy()
    # Zero UV area: move the UV of corner c of triangle (a, b, c) onto the line through a and b.
    a, b, c = faces[n + 2]
    vuv[c] = vuv[b] + 0.5 * (vuv[b] - vuv[a])
    # Degenerate: a twin of vertex a (same position, uv, normal) next to a and a neighbour.
    twin = len(pos)
    pos = np.vstack([pos, pos[a]])
    vuv = np.vstack([vuv, vuv[a]])
    faces = np.vstack([faces[: n + 5], [[a, twin, b]], faces[n + 5 :]])
    return Mesh(pos, faces, vuv[faces], height_normal(pos[faces]), name="flawed_grid")


def double_cover_fan() -> Mesh:
    """Six flat triangles around a vertex whose UV fan wraps around twice (120° per triangle in
    UV, 60° in space): opposite triangles get exactly opposite tangents (cos = −1 in float32),
    which splits the vertex's group into sub-groups — the reference's angular-threshold path
    that a 180° threshold still takes."""
    ang = np.arange(3) * np.pi / 3
    rim = np.c_[np.cos(ang), np.sin(ang), np.zeros(3)]
    pos = np.vstack([[0.0, 0.0, 0.0], rim, -rim])
    centre = np.array([0.5, 0.5])
    rim_uv = centre + 0.4 * np.c_[np.cos(2 * ang), np.sin(2 * ang)]
    rim_uv[0] = [0.9, 0.5]  # exactly along +u: the tangents come out axis-aligned, exactly opposite
    faces = np.array([[0, 1 + k, 1 + (k + 1) % 6] for k in range(6)])
    uvs = np.array([[centre, rim_uv[k % 3], rim_uv[(k + 1) % 3]] for k in range(6)])
    return Mesh(pos, faces, uvs, np.tile([0.0, 0.0, 1.0], (6, 3, 1)), name="double_cover_fan")


MESHES = {
    "uv_sphere": uv_sphere,
    "mirrored_plane": mirrored_plane,
    "hard_cube": hard_cube,
    "cylinder": cylinder,
    "noisy_grid": noisy_grid,
    "flawed_grid": flawed_grid,
    "double_cover_fan": double_cover_fan,
}


def random_soup(seed: int) -> Mesh:
    """Small random meshes that stress the reference's order dependencies: coincident and quantised
    positions, duplicated and flipped (non-manifold) triangles, degenerate triangles, snapped UVs,
    per-corner UV noise, shuffled face order, quantised normals."""
    rng = np.random.default_rng(seed)
    nx, ny = rng.integers(1, 7, 2)
    uv, faces = grid(int(nx), int(ny))
    pos = np.c_[uv * rng.uniform(0.5, 2, 2), rng.normal(0, 0.2, len(uv))]
    if rng.random() < 0.3:
        pos = np.round(pos * 2) / 2
    vuv = uv + rng.normal(0, rng.choice([0.0, 0.05, 0.3]), uv.shape)
    if rng.random() < 0.3:
        vuv = np.round(vuv * 4) / 4
    cuv = vuv[faces]
    noisy = rng.random(len(faces)) < rng.choice([0, 0.2, 1.0])
    cuv[noisy] += rng.normal(0, 0.1, cuv[noisy].shape)
    if rng.random() < 0.3:
        extra = faces[rng.integers(0, len(faces), rng.integers(1, 4))]
        if rng.random() < 0.5:
            extra = extra[:, ::-1]
        faces, cuv = np.concatenate([faces, extra]), np.concatenate([cuv, vuv[extra]])
    if rng.random() < 0.3:
        ends = rng.integers(0, len(pos), (rng.integers(1, 3), 2))
        extra = np.c_[ends[:, 0], ends[:, 0], ends[:, 1]]
        faces, cuv = np.concatenate([faces, extra]), np.concatenate([cuv, vuv[extra]])
    perm = rng.permutation(len(faces))
    faces, cuv = faces[perm], cuv[perm]
    normals = None
    if rng.random() < 0.5:
        normals = rng.normal(size=(len(faces), 3, 3)) * 0.2 + [0, 0, 1]
    if rng.random() < 0.2:
        normals = np.round(normals if normals is not None else np.tile([0, 0, 1.0], (len(faces), 3, 1)), 1)
    return Mesh(pos, faces, cuv, normals, name=f"soup{seed}")


# ===================================================================== MikkTSpace vs reference
@pytest.mark.parametrize("name", sorted(MESHES))
def test_mikktspace_matches_reference(name):
    mesh = MESHES[name]()
    got = compare_with_reference(mesh, reference_tangents(mesh), tg.mikktspace_tangents(mesh))
    assert got["sign_mismatch"] == 0, got
    assert got["max_err"] <= 1e-4, got
    assert got["substituted"] == 0, got  # the reference gives sane frames on all of these


# `random_soup` seeds on which simpler ports go wrong (found by swapping parts of the port out):
# 3, 195 and 1119 depend on the reference's choice of welding representative, 70, 162, 513 and
# 715 also on the order its quicksort leaves the unsorted last run of the edge list in. The rest
# are plain random cases.
SOUP_SEEDS = [3, 70, 162, 195, 513, 715, 1119, *range(0, 60, 4)]


@pytest.mark.parametrize("seed", SOUP_SEEDS)
def test_mikktspace_matches_reference_on_random_soups(seed):
    mesh = random_soup(seed)
    got = compare_with_reference(mesh, reference_tangents(mesh), tg.mikktspace_tangents(mesh))
    assert got["sign_mismatch"] == 0, got
    assert got["max_err"] <= 1e-4, got


def test_unreached_corner_gets_a_perpendicular_but_keeps_the_reference_sign():
    """An isolated triangle with zero UV area is left at the reference's placeholder (1, 0, 0),
    w = −1; with a normal that is not ⟂ x we substitute Gram–Schmidt((1, 0, 0)) and keep w."""
    pos = np.array([[0.0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 1, 1]])
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    uvs = np.array([[[0.3, 0.3]] * 3, [[0, 0], [1, 0], [0, 1]]])
    normals = np.broadcast_to(np.array([1.0, 1.0, 0.0]) / np.sqrt(2), (2, 3, 3))
    mesh = Mesh(pos, faces, uvs, normals)
    ref, ours = reference_tangents(mesh), tg.mikktspace_tangents(mesh)
    np.testing.assert_array_equal(ref[0], [[1, 0, 0, -1]] * 3)
    np.testing.assert_array_equal(ours[..., 3], ref[..., 3])
    np.testing.assert_allclose(ours[0, :, :3], [[np.sqrt(0.5), -np.sqrt(0.5), 0]] * 3, atol=1e-6)
    np.testing.assert_allclose(ours[1], ref[1], atol=1e-6)
    assert sane(ours, mesh.shading_normals()).all()


def test_mikktspace_splits_groups_at_opposite_tangents():
    out = tg.mikktspace_tangents(double_cover_fan())
    centre = out[:, 0, :3]  # corner 0 of every face is the shared centre vertex
    # Face k and face k + 3 have opposite tangents and may not average together, so the centre
    # gets several tangents instead of one; each is still a unit vector in the plane.
    assert len(np.unique(np.round(centre, 5), axis=0)) > 1
    np.testing.assert_allclose(centre[:, 2], 0.0, atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(centre, axis=1), 1.0, atol=1e-6)


def test_mikktspace_on_all_degenerate_mesh_is_still_sane():
    pos = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    mesh = Mesh(pos, np.array([[0, 0, 1], [1, 2, 2]]), np.zeros((2, 3, 2)))
    out = tg.mikktspace_tangents(mesh)
    assert out.shape == (2, 3, 4)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(np.linalg.norm(out[..., :3], axis=-1), 1.0, atol=1e-6)


# ========================================================================= averaged T/B/N
@pytest.mark.parametrize("mirror", [False, True])
@pytest.mark.parametrize("basis", ["auto", "mikktspace", "averaged_tbn"])
def test_affine_plane_tangent_is_dpdu(basis, mirror):
    """On a tilted plane with an affine UV map both bases give the analytic dP/du, w = det sign."""
    uv, faces = grid(5, 4)
    # Plane spanned by orthonormal e1, e2; in-plane coordinates q = M uv + c, M invertible.
    e1 = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    e2 = np.cross(e1, [0.0, 0.0, 1.0])
    e2 /= np.linalg.norm(e2)
    normal = np.cross(e1, e2)
    m = np.array([[1.3, 0.4], [-0.2, 0.9]])
    if mirror:  # u runs the other way: the UV layout is mirrored, the triangles still face +normal
        m[:, 0] *= -1
        faces = faces[:, ::-1]
    q = uv @ m.T + [0.3, -0.1]
    pos = q[:, :1] * e1 + q[:, 1:] * e2 + [0.2, -0.4, 1.0]
    mesh = Mesh(pos, faces, uv[faces], np.broadcast_to(normal, (len(faces), 3, 3)))
    dpdu = m[0, 0] * e1 + m[1, 0] * e2
    dpdv = m[0, 1] * e1 + m[1, 1] * e2
    expected_sign = 1.0 if np.dot(np.cross(normal, dpdu), dpdv) > 0 else -1.0
    out = tg.compute_tangents(mesh, basis)
    np.testing.assert_allclose(
        out[..., :3], np.broadcast_to(dpdu / np.linalg.norm(dpdu), (len(faces), 3, 3)), atol=1e-5
    )
    assert (out[..., 3] == expected_sign).all()
    assert expected_sign == (-1.0 if mirror else 1.0)


def test_averaged_tbn_differs_from_mikktspace_on_sphere():
    mesh = uv_sphere(10, 16)
    mikk = tg.mikktspace_tangents(mesh)
    avg = tg.averaged_tbn_tangents(mesh)
    n = mesh.shading_normals()
    assert sane(mikk, n).all() and sane(avg, n).all()
    np.testing.assert_array_equal(mikk[..., 3], avg[..., 3])  # same handedness everywhere
    diff = np.linalg.norm(mikk[..., :3] - avg[..., :3], axis=-1)
    # Close in general (both average the same per-triangle dP/du around a vertex), but weighted
    # differently (corner angle on unit vectors vs raw gradients): measurably apart (~0.09 here).
    assert diff.max() > 0.05, diff.max()
    assert np.median(diff) < 0.02


def test_averaged_tbn_keeps_seams_and_hard_edges_split():
    mesh = hard_cube(2)
    out = tg.averaged_tbn_tangents(mesh)
    assert sane(out, mesh.shading_normals()).all()
    # Per-face charts: each cube face's tangent is constant (its own dP/du), never averaged with
    # the neighbouring face across the hard edge.
    per_face = out[..., :3].reshape(6, -1, 3)
    np.testing.assert_allclose(per_face, per_face[:, :1].repeat(per_face.shape[1], axis=1), atol=1e-6)


def test_averaged_tbn_sign_follows_mirroring():
    mesh = mirrored_plane(6)
    out = tg.averaged_tbn_tangents(mesh)
    right = mesh.corner_positions()[..., 0].mean(axis=1) > 0.5
    assert (out[right, :, 3] == -1).all() and (out[~right, :, 3] == 1).all()
    np.testing.assert_allclose(out[right, :, :3], [[[-1, 0, 0]] * 3] * int(right.sum()), atol=1e-6)


# ============================================================================ API and tools
def test_compute_tangents_dispatch_and_errors():
    mesh = uv_sphere(6, 8)
    np.testing.assert_array_equal(tg.compute_tangents(mesh), tg.mikktspace_tangents(mesh))
    np.testing.assert_array_equal(tg.compute_tangents(mesh, "averaged_tbn"), tg.averaged_tbn_tangents(mesh))
    np.testing.assert_array_equal(
        tg.compute_tangents(mesh, TangentBasis.MIKKTSPACE), tg.mikktspace_tangents(mesh)
    )
    with pytest.raises(InputError, match="unknown tangent basis"):
        tg.compute_tangents(mesh, "bogus")
    no_uv = mesh.replace(corner_uvs=None)
    for basis in ("mikktspace", "averaged_tbn", "bogus"):
        with pytest.raises(InputError, match="no texture coordinates"):
            tg.compute_tangents(no_uv, basis)
    with pytest.raises(InputError):
        tg.mikktspace_tangents(no_uv)


def test_tangent_frame_problems():
    mesh = flawed_grid()
    clean = tg.tangent_frame_problems(mesh, tg.mikktspace_tangents(mesh))
    assert clean["degenerate_uv_faces"] == 2  # the collinear one and the degenerate triangle
    assert clean["zero_or_nonfinite_tangents"] == 0
    assert clean["non_orthogonal_tangents"] == 0 and clean["non_unit_tangents"] == 0
    assert clean["invalid_signs"] == 0
    assert clean["faces"] == mesh.n_faces and clean["corners"] == 3 * mesh.n_faces

    bad = tg.mikktspace_tangents(mesh).copy()
    bad[0, 0, :3] = 0.0
    bad[1, 1, 0] = np.nan
    bad[2, 0, :3] *= 2.0
    bad[3, 2, 3] = -bad[3, 2, 3]
    bad[4, 0, 3] = 0.5
    got = tg.tangent_frame_problems(mesh, bad)
    assert got["zero_or_nonfinite_tangents"] == 2
    assert got["non_unit_tangents"] == 1
    assert got["invalid_signs"] == 1
    assert got["mixed_sign_faces"] == clean["mixed_sign_faces"] + 1  # face 4's 0.5 counts as +
    with pytest.raises(InputError):
        tg.tangent_frame_problems(mesh, bad[:-1])


def test_mirrored_plane_signs_and_no_mixed_faces():
    mesh = mirrored_plane(8)
    out = tg.mikktspace_tangents(mesh)
    right = mesh.corner_positions()[..., 0].mean(axis=1) > 0.5
    assert (out[right, :, 3] == -1).all() and (out[~right, :, 3] == 1).all()
    assert tg.tangent_frame_problems(mesh, out)["mixed_sign_faces"] == 0
    # The mirror line is shared, but the two orientations never average: ±x on either side.
    np.testing.assert_allclose(out[right, :, 0], -1.0, atol=1e-6)
    np.testing.assert_allclose(out[~right, :, 0], 1.0, atol=1e-6)


def test_bitangents_reference():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(4, 5, 3))
    t = rng.normal(size=(4, 5, 4))
    b = tg.bitangents(n, t)
    w = np.where(t[..., 3] >= 0, 1.0, -1.0)
    np.testing.assert_allclose(b, w[..., None] * np.cross(n, t[..., :3]))
    t[0, 0, 3] = 0.0
    np.testing.assert_allclose(tg.bitangents(n, t)[0, 0], np.cross(n[0, 0], t[0, 0, :3]))
    with pytest.raises(InputError):
        tg.bitangents(n, t[..., :3])


# ======================================================================= Warp frame functions
@wp.kernel
def _frame_kernel(
    n0: wp.array(dtype=wp.vec3),
    n1: wp.array(dtype=wp.vec3),
    n2: wp.array(dtype=wp.vec3),
    t0: wp.array(dtype=wp.vec4),
    t1: wp.array(dtype=wp.vec4),
    t2: wp.array(dtype=wp.vec4),
    bary: wp.array(dtype=wp.vec2),
    n_ts: wp.array(dtype=wp.vec3),
    n_ws: wp.array(dtype=wp.vec3),
    frame_out: wp.array(dtype=wp.mat33),
    world_out: wp.array(dtype=wp.vec3),
    tangent_out: wp.array(dtype=wp.vec3),
    round_trip_out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    f = frames.interpolate_frame(n0[i], n1[i], n2[i], t0[i], t1[i], t2[i], bary[i][0], bary[i][1])
    frame_out[i] = f
    w = frames.tangent_to_world(f, n_ts[i])
    world_out[i] = w
    tangent_out[i] = frames.world_to_tangent(f, n_ws[i])
    round_trip_out[i] = frames.world_to_tangent(f, w)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _random_corner_frames(rng, count):
    """Corner normals and tangents of `count` triangles: unit, near a common per-triangle frame
    (as on a real mesh), signs mostly shared per triangle with some mixed-sign triangles."""
    base_n = _unit(rng.normal(size=(count, 1, 3)))
    n = _unit(base_n + 0.3 * rng.normal(size=(count, 3, 3)))
    base_t = _unit(np.cross(base_n, rng.normal(size=(count, 1, 3))))
    t = base_t + 0.3 * rng.normal(size=(count, 3, 3))
    t = _unit(t - n * np.sum(n * t, axis=-1, keepdims=True))
    w = np.where(rng.random((count, 1)) < 0.5, -1.0, 1.0).repeat(3, axis=1)
    mixed = rng.random(count) < 0.2
    w[mixed] = np.where(rng.random((int(mixed.sum()), 3)) < 0.5, -1.0, 1.0)
    return n, np.concatenate([t, w[..., None]], axis=-1)


def test_frame_functions_match_numpy_oracle(device):
    rng = np.random.default_rng(2024)
    count = 512
    n, t = _random_corner_frames(rng, count)
    b01 = rng.dirichlet([1.0, 1.0, 1.0], size=count)[:, :2]
    n_ts = rng.normal(size=(count, 3)) * [0.5, 0.5, 1.0] + [0, 0, 1.0]
    n_ws = rng.normal(size=(count, 3))
    # Every other world normal is the frame's own interpolated normal: it must map to +z, also in
    # mirrored (w < 0) frames.
    b_all = np.c_[b01, 1.0 - b01.sum(axis=1)]
    n_ws[::2] = np.einsum("ik,ikj->ij", b_all, n)[::2]

    def arr(x, dtype):
        return wp.array(np.ascontiguousarray(x, dtype=np.float32), dtype=dtype, device=device)

    outs = [wp.empty(count, dtype=d, device=device) for d in (wp.mat33, wp.vec3, wp.vec3, wp.vec3)]
    inputs = [arr(n[:, k], wp.vec3) for k in range(3)] + [arr(t[:, k], wp.vec4) for k in range(3)]
    inputs += [arr(b01, wp.vec2), arr(n_ts, wp.vec3), arr(n_ws, wp.vec3)]
    wp.launch(_frame_kernel, dim=count, inputs=inputs, outputs=outs, device=device)
    frame, world, tangent, round_trip = (o.numpy().astype(np.float64) for o in outs)

    # float64 oracle, computed independently (solve instead of the adjugate formula).
    n32, t32 = n.astype(np.float32).astype(np.float64), t.astype(np.float32).astype(np.float64)
    b = np.c_[b01, 1.0 - b01.sum(axis=1)].astype(np.float32).astype(np.float64)
    b[:, 2] = 1.0 - b[:, 0] - b[:, 1]
    ni = np.einsum("ik,ikj->ij", b, n32)
    ti = np.einsum("ik,ikj->ij", b, t32)
    bi = tg.bitangents(ni, ti)
    np.testing.assert_allclose(frame[:, 0], ti[:, :3], atol=1e-5)
    np.testing.assert_allclose(frame[:, 1], bi, atol=1e-5)
    np.testing.assert_allclose(frame[:, 2], ni, atol=1e-5)

    cols = np.stack([ti[:, :3], bi, ni], axis=-1)  # columns T, B, N
    n_ts32 = n_ts.astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(world, _unit(np.einsum("ijk,ik->ij", cols, n_ts32)), atol=1e-5)
    solved = np.linalg.solve(cols, n_ws.astype(np.float32).astype(np.float64)[..., None])[..., 0]
    np.testing.assert_allclose(tangent, _unit(solved), atol=1e-5)
    np.testing.assert_allclose(round_trip, _unit(n_ts32), atol=1e-5)
    np.testing.assert_allclose(tangent[::2], np.tile([0.0, 0.0, 1.0], (count // 2, 1)), atol=1e-5)
    assert (ti[::2, 3] < 0).any() and (ti[::2, 3] > 0).any()


def test_frame_functions_on_baked_mesh_tangents(device):
    """The per-corner output of `mikktspace_tangents` feeds the Warp frame: across a mirrored
    plane the frame maps +z to the normal and +x to ±u as the sign says."""
    mesh = mirrored_plane(4)
    tan = tg.mikktspace_tangents(mesh)
    nrm = np.asarray(mesh.shading_normals(), dtype=np.float32)
    count = mesh.n_faces

    def arr(x, dtype):
        return wp.array(np.ascontiguousarray(x, dtype=np.float32), dtype=dtype, device=device)

    third = np.full((count, 2), 1.0 / 3.0)
    x_axis = np.tile([1.0, 0.0, 0.0], (count, 1))
    outs = [wp.empty(count, dtype=d, device=device) for d in (wp.mat33, wp.vec3, wp.vec3, wp.vec3)]
    inputs = [arr(nrm[:, k], wp.vec3) for k in range(3)] + [arr(tan[:, k], wp.vec4) for k in range(3)]
    inputs += [arr(third, wp.vec2), arr(x_axis, wp.vec3), arr(x_axis, wp.vec3)]
    wp.launch(_frame_kernel, dim=count, inputs=inputs, outputs=outs, device=device)
    frame, world, tangent, _ = (o.numpy() for o in outs)
    sign = tan[:, 0, 3]
    np.testing.assert_allclose(world, sign[:, None] * x_axis, atol=1e-6)  # x_ts ↦ ±u direction
    np.testing.assert_allclose(tangent, sign[:, None] * x_axis, atol=1e-6)
    np.testing.assert_allclose(frame[:, 1], np.tile([0.0, 1.0, 0.0], (count, 1)), atol=1e-6)  # +v
