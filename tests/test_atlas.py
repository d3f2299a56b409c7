"""Texel maps, charts, overlaps and dilation against independent NumPy computations."""

from __future__ import annotations

import numpy as np
import pytest

from warpbump.baking import dilation
from warpbump.geometry import atlas, procedural
from warpbump.geometry.mesh import Mesh
from warpbump.types import InputError


# ------------------------------------------------------------------------ NumPy oracle
def oracle_rasterize(mesh: Mesh, width: int, height: int, samples: int):
    """Brute force: every sample against every face, float64, top-left rule on CCW triangles.
    Returns (face (H, W, S) lowest covering face or -1, count (H, W, S))."""
    p = atlas.sample_grid_uvs(width, height, samples).reshape(-1, 2)
    uv = mesh.corner_uvs.copy()

    def e(a, b, q):  # twice the signed area of (a, b, q)
        return (b[..., 0] - a[..., 0]) * (q[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
            q[..., 0] - a[..., 0]
        )

    cw = e(uv[:, 0], uv[:, 1], uv[:, 2]) < 0
    uv[cw] = uv[cw][:, [0, 2, 1]]
    a, b, c = (uv[None, :, k] for k in range(3))
    q = p[:, None, :]

    def top_left(s, t):
        dy, dx = t[..., 1] - s[..., 1], t[..., 0] - s[..., 0]
        return (dy < 0) | ((dy == 0) & (dx < 0))

    inside = np.ones((len(p), mesh.n_faces), dtype=bool)
    for s_, t_ in ((b, c), (c, a), (a, b)):
        w = e(s_, t_, q)
        inside &= (w > 0) | ((w == 0) & top_left(s_, t_))
    inside &= e(a, b, c) > 0
    count = inside.sum(axis=1)
    first = np.where(count > 0, np.argmax(inside, axis=1), -1)
    shape = (height, width, samples * samples)
    return first.reshape(shape), count.reshape(shape)


def random_atlas_mesh(rng, n_faces=40) -> Mesh:
    """Random, overlapping UV triangles (positions irrelevant to rasterisation)."""
    uv = rng.uniform(0.0, 1.0, size=(n_faces, 3, 2))
    pos = rng.normal(size=(n_faces * 3, 3))
    return Mesh(pos, np.arange(n_faces * 3).reshape(-1, 3), uv)


def reconstruct_uv(mesh: Mesh, tm: atlas.TexelMap) -> np.ndarray:
    f = np.maximum(tm.face, 0)
    tri = mesh.corner_uvs[f]  # (H, W, S, 3, 2)
    b0, b1 = tm.bary[..., 0:1], tm.bary[..., 1:2]
    return b0 * tri[..., 0, :] + b1 * tri[..., 1, :] + (1 - b0 - b1) * tri[..., 2, :]


# ---------------------------------------------------------------------------- texel maps
@pytest.mark.parametrize("samples", [1, 2, 4])
def test_coverage_matches_independent_rasterisation(device, rng, samples):
    mesh = random_atlas_mesh(rng)
    tm = atlas.rasterize_texels(mesh, 24, 20, samples=samples, device=device)
    face, count = oracle_rasterize(mesh, 24, 20, samples)
    inside = count > 0
    assert inside.any()
    np.testing.assert_array_equal(tm.face[inside], face[inside])
    assert ((tm.mask == 1) == inside.any(axis=2)).all()
    assert np.array_equal(tm.overlap, np.maximum(count - 1, 0).max(axis=2))


def test_barycentrics_reproduce_uv(device):
    mesh = procedural.uv_sphere(1.0, 12, 24)
    tm = atlas.rasterize_texels(mesh, 64, 64, samples=2, device=device)
    _, count = oracle_rasterize(mesh, 64, 64, 2)
    inside = count > 0
    err = np.abs(reconstruct_uv(mesh, tm) - tm.sample_uvs())[inside]
    assert err.max() < 1e-5
    assert (tm.bary[inside] >= -1e-6).all() and (tm.bary[inside].sum(-1) <= 1 + 1e-6).all()


def test_texel_centre_convention(device):
    """Row 0 is the top of the image: a triangle in the top-left UV corner lands in row 0."""
    uv = np.array([[[0.0, 1.0], [0.0, 0.75], [0.25, 1.0]]])
    mesh = Mesh(np.eye(3), np.array([[0, 1, 2]]), uv)
    tm = atlas.rasterize_texels(mesh, 8, 8, device=device)
    rows, cols = np.nonzero(tm.mask == 1)
    assert rows.min() == 0 and cols.min() == 0 and rows.max() <= 1 and cols.max() <= 1
    # texel (0, 0) centre is (1/16, 15/16)
    assert np.allclose(tm.sample_uvs()[0, 0, 0], [1 / 16, 15 / 16])


def test_shared_edges_covered_exactly_once(device):
    """A finely tessellated plane whose vertices sit exactly on texel centres: no sample is lost
    or counted twice along shared edges and at shared vertices."""
    mesh = procedural.plane(1.0, 8)  # UV grid lines at k/8
    # 16×16: texel centres at (x + 0.5)/16, and with 2×2 samples at k/32 + 1/64 … also use 8×8
    # with samples that hit vertices: sample uvs (x + 0.5)/8 are cell centres; use N = 2 on 4×4
    # so samples land on 1/8 multiples (grid vertices and edges).
    tm = atlas.rasterize_texels(mesh, 4, 4, samples=2, device=device)
    face, count = oracle_rasterize(mesh, 4, 4, 2)
    assert (count == 1).all()
    np.testing.assert_array_equal(tm.face, face)
    assert tm.overlap.max() == 0


@pytest.mark.parametrize("cells, size, samples", [(40, 16, 2), (40, 16, 4), (30, 12, 4), (3, 9, 8)])
def test_samples_on_inexact_shared_edges_belong_to_one_face(device, cells, size, samples):
    """Grids whose vertices are not binary fractions (k/40, k/30, k/3) put samples exactly on
    shared diagonal edges with rounded coordinates: each still lands in exactly one face, on
    every device (CUDA contracts multiply-adds into FMAs, so the two faces must evaluate their
    shared edge identically; see `kernels.raster.shared_edge_function`)."""
    mesh = procedural.plane(1.0, cells)
    tm = atlas.rasterize_texels(mesh, size, size, samples=samples, device=device)
    assert (tm.face >= 0).all()
    assert tm.overlap.max() == 0


def test_border_texels_are_conservative(device):
    """A thin UV sliver covers no sample centre but its texels are still marked, with
    barycentrics of the nearest point on the face."""
    uv = np.array([[[0.11, 0.101], [0.89, 0.101], [0.5, 0.104]]])  # 0.3 texels tall at 100²
    mesh = Mesh(np.eye(3), np.array([[0, 1, 2]]), uv)
    tm = atlas.rasterize_texels(mesh, 100, 100, device=device)
    assert (tm.mask == 1).sum() == 0
    border = tm.mask == 2
    assert border.sum() >= 70  # the sliver crosses ~78 texel columns
    rows = np.nonzero(border)[0]
    assert set(rows.tolist()) <= {89}  # v in [0.101, 0.104] is row 89 (1 − 0.105 … 1 − 0.1)
    rec = reconstruct_uv(mesh, tm)[border][:, 0]
    assert np.all(np.abs(rec[:, 1] - 0.1025) < 0.0025)  # on the sliver
    assert (tm.face[border] == 0).all()


def test_degenerate_uv_faces_never_cover(device):
    uv = np.array([[[0.2, 0.2], [0.8, 0.8], [0.5, 0.5]], [[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]]])
    mesh = Mesh(np.eye(3), np.array([[0, 1, 2], [0, 1, 2]]), uv)
    tm = atlas.rasterize_texels(mesh, 32, device=device)
    assert set(np.unique(tm.face).tolist()) <= {-1, 1}
    assert atlas.zero_uv_area_faces(mesh).tolist() == [0]


def test_far_uvs_work_and_huge_uvs_are_refused(device):
    """Coverage is decided in int64 fixed point: UVs far outside the unit square (UDIM tiles up
    to ±31) leave the image's own coverage exact, and UVs too large for the int64 edge
    functions are an InputError, not a silent overflow."""
    mesh = procedural.plane(1.0, 7)
    far = mesh.corner_uvs.copy()
    far[0] += [30.0, -30.0]  # one face far away in UV
    base = atlas.rasterize_texels(mesh, 24, samples=2, device=device)
    moved = atlas.rasterize_texels(mesh.replace(corner_uvs=far), 24, samples=2, device=device)
    assert (base.face >= 0).all() and not (moved.face == 0).any()
    keep = (base.face != 0) & (moved.mask == 1)[..., None]  # samples of the other faces
    np.testing.assert_array_equal(moved.face[keep], base.face[keep])
    with pytest.raises(InputError, match="outside"):
        atlas.rasterize_texels(mesh.replace(corner_uvs=mesh.corner_uvs * 40.0), 8, device=device)


def test_bad_sizes_are_input_errors():
    mesh = procedural.plane()
    with pytest.raises(InputError, match="samples"):
        atlas.rasterize_texels(mesh, 16, samples=3, device="cpu")
    with pytest.raises(InputError, match="at least"):
        atlas.rasterize_texels(mesh, 0, device="cpu")
    with pytest.raises(InputError, match="no texture coordinates"):
        atlas.rasterize_texels(mesh.replace(corner_uvs=None), 16, device="cpu")


# ---------------------------------------------------------------------- charts, overlaps
def test_charts_follow_uv_seams():
    assert atlas.uv_charts(procedural.box())[1] == 6
    assert atlas.uv_charts(procedural.plane(1, 4))[1] == 1
    assert atlas.uv_charts(procedural.uv_sphere(1, 6, 8))[1] == 1  # seam is inside one chart's boundary
    # two disjoint copies of a plane = 2 charts
    p = procedural.plane(1, 2)
    two = Mesh(
        np.concatenate([p.positions, p.positions + 5]),
        np.concatenate([p.faces, p.faces + p.n_vertices]),
        np.concatenate([p.corner_uvs, p.corner_uvs]),
    )
    labels, n = atlas.uv_charts(two)
    assert n == 2 and (labels[: p.n_faces] == 0).all() and (labels[p.n_faces :] == 1).all()


def test_overlaps_detected_and_classified(device):
    p = procedural.plane(1, 2)
    stacked = Mesh(
        np.concatenate([p.positions, p.positions + 5]),
        np.concatenate([p.faces, p.faces + p.n_vertices]),
        np.concatenate([p.corner_uvs, p.corner_uvs]),
    )
    tm = atlas.rasterize_texels(stacked, 16, device=device)
    rep = atlas.find_overlaps(stacked, tm)
    assert rep.texels == 256 and rep.fraction == 1.0
    assert rep.chart_pairs.tolist() == [[0, 1]] and rep.mirrored.tolist() == [False]

    mirrored = procedural.plane(1, 4, mirrored_u=True)
    rep = atlas.find_overlaps(mirrored, atlas.rasterize_texels(mirrored, 16, device=device))
    assert rep.texels == 128  # the left half of the texture is used twice
    assert rep.mirrored.all()

    clean = procedural.box()
    assert atlas.find_overlaps(clean, atlas.rasterize_texels(clean, 32, device=device)).texels == 0


def test_xatlas_unwrap_on_request():
    mesh = procedural.uv_sphere(1, 8, 12).replace(corner_uvs=None)
    with pytest.raises(InputError, match="auto"):
        atlas.ensure_uvs(mesh)
    unwrapped, info = atlas.ensure_uvs(mesh, auto_uv=True, resolution=256)
    assert info.source == "xatlas" and info.n_charts >= 1
    assert 0 < info.xatlas_utilization <= 1
    assert np.array_equal(unwrapped.faces, mesh.faces)
    assert (unwrapped.corner_uvs >= 0).all() and (unwrapped.corner_uvs <= 1).all()
    tm = atlas.rasterize_texels(unwrapped, 128, device="cpu")
    assert atlas.find_overlaps(unwrapped, tm).texels == 0


# ------------------------------------------------------------------------------ dilation
def oracle_nearest_distance(covered: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(covered)
    gy, gx = np.mgrid[: covered.shape[0], : covered.shape[1]]
    d2 = (gy[..., None] - ys) ** 2 + (gx[..., None] - xs) ** 2
    return d2.min(axis=-1)


def test_dilation_finds_nearest_covered_texel(device, rng):
    covered = rng.random((40, 56)) < 0.01
    covered[5, 7] = True
    dil = dilation.Dilation(covered, None, device=device)
    seeds = dil.nearest()
    h, w = covered.shape
    sy, sx = np.divmod(seeds, w)
    gy, gx = np.mgrid[:h, :w]
    got = (sy - gy) ** 2 + (sx - gx) ** 2
    assert (seeds >= 0).all() and covered.reshape(-1)[seeds.reshape(-1)].all()
    np.testing.assert_array_equal(got, oracle_nearest_distance(covered))


def test_dilation_padding_limit_and_no_blending(device):
    covered = np.zeros((32, 32), dtype=bool)
    covered[4:10, 4:10] = True  # chart A
    covered[20:28, 12:30] = True  # chart B
    img = np.zeros((32, 32, 2), np.float32)
    img[4:10, 4:10] = [1.0, 0.0]
    img[20:28, 12:30] = [0.0, 1.0]
    out = dilation.dilate(img, covered, 3, device=device)
    d2 = oracle_nearest_distance(covered)
    filled = (d2 > 0) & (d2 <= 9)
    assert (out[covered] == img[covered]).all()
    assert (out[filled].sum(-1) == 1.0).all()  # every padded texel is exactly A or B, never a blend
    assert (out[d2 > 9] == 0).all()
    full = dilation.dilate(img[..., 0], covered, None, device=device)
    assert full.shape == (32, 32) and set(np.unique(full).tolist()) == {0.0, 1.0}


def test_dilation_on_device_arrays_matches_host_arrays(device, rng):
    """`apply_array` (device images, as the baker pads them) gives the bytes `apply` gives, for
    vec3 and scalar images; wrong shapes or dtypes are InputErrors."""
    import warp as wp

    covered = rng.random((23, 31)) < 0.05
    dil = dilation.Dilation(covered, 4, device=device)
    normals = rng.normal(size=(23, 31, 3)).astype(np.float32)
    heights = rng.normal(size=(23, 31)).astype(np.float32)
    on_device = dil.apply_array(wp.array(normals, dtype=wp.vec3, device=device)).numpy()
    np.testing.assert_array_equal(on_device, dil.apply(normals))
    np.testing.assert_array_equal(
        dil.apply_array(wp.array(heights, dtype=float, device=device)).numpy(), dil.apply(heights)
    )
    assert (on_device[~covered] == 0).any() and (on_device[covered] == normals[covered]).all()
    with pytest.raises(InputError, match="cannot dilate"):
        dil.apply_array(wp.zeros((5, 5), dtype=float, device=device))
