"""The ray-traced baker against analytic surfaces and NumPy float64 decodes of its own output."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from subjects import mirrored_sphere, rectangle

from warpbump.baking.baker import bake
from warpbump.config import BakeConfig
from warpbump.geometry import atlas, procedural
from warpbump.geometry.mesh import Mesh
from warpbump.geometry.tangents import compute_tangents
from warpbump.types import InputError


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors in float64, robust near 0 (atan2 of |a×b| and a·b; arccos of a
    float32 dot product cannot resolve angles below ~0.02°)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("...i,...i->...", a, b)))


# ------------------------------------------------------------------------- test subjects
def height_field_grid(n: int, amp: float = 0.02, k: float = 1.0, size: float = 1.0) -> tuple[Mesh, callable]:
    """A z = amp·sin(ωx)·cos(ωy) surface over the unit square, tessellated n×n, with the analytic
    normals as file normals; returns the mesh and the analytic normal function n(x, y)."""
    w = 2 * np.pi * k / size

    def normal(x, y):
        dzdx = amp * w * np.cos(w * x) * np.cos(w * y)
        dzdy = -amp * w * np.sin(w * x) * np.sin(w * y)
        nrm = np.stack(np.broadcast_arrays(-dzdx, -dzdy, np.ones_like(dzdx)), -1)
        return nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)

    t = np.linspace(-0.5 * size, 0.5 * size, n + 1)
    gx, gy = np.meshgrid(t, t)
    pos = np.stack([gx, gy, amp * np.sin(w * gx) * np.cos(w * gy)], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return Mesh(pos, faces, None, normal(pos[:, 0], pos[:, 1])[faces], name="height_field"), normal


def bumpy_sphere(rings: int, segments: int):
    """The package's bumpy sphere and its analytic normal function."""
    return procedural.bumpy_sphere(rings, segments), procedural.bumpy_sphere_normal


def decode_tangent_space(
    low: Mesh, texels: atlas.TexelMap, n_ts: np.ndarray, sample: int = 0, basis: str = "auto"
):
    """NumPy float64 decode of a tangent-space map with the low mesh's per-pixel frame (its file
    tangents, else MikkTSpace; n = normalize(x·T + y·B + z·N), B = w·cross(N, T)) at each
    texel's first sample."""
    tang = compute_tangents(low, basis).astype(np.float64)
    nrm = low.shading_normals()
    f = texels.face[..., sample]
    ok = f >= 0
    b = texels.bary[..., sample, :].astype(np.float64)
    w = np.stack([b[..., 0], b[..., 1], 1 - b[..., 0] - b[..., 1]], -1)[..., None]
    fi = np.maximum(f, 0)
    n = (nrm[fi] * w).sum(-2)
    t4 = (tang[fi] * w).sum(-2)
    t = t4[..., :3]
    sign = np.where(t4[..., 3] < 0, -1.0, 1.0)[..., None]
    bt = sign * np.cross(n, t)
    out = n_ts[..., 0:1] * t + n_ts[..., 1:2] * bt + n_ts[..., 2:3] * n
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    pos = (low.corner_positions()[fi] * w).sum(-2)
    ray_n = (low.smooth_corner_normals()[fi] * w).sum(-2)
    ray_n /= np.linalg.norm(ray_n, axis=-1, keepdims=True)
    return out, pos, ray_n, ok


def interior(mask: np.ndarray, border: int = 2) -> np.ndarray:
    """Covered texels at least `border` texels from any uncovered texel or the image edge."""
    keep = mask.copy()
    h, w = mask.shape
    padded = np.pad(mask, border, constant_values=False)
    for dy in range(-border, border + 1):
        for dx in range(-border, border + 1):
            keep &= padded[border + dy : border + dy + h, border + dx : border + dx + w]
    return keep


# ------------------------------------------------------------------------------- accuracy
def test_plane_over_height_field_matches_analytic_normal(device):
    """One sample per texel, a 200×200 high grid not aligned with the 96² texels."""
    high, normal = height_field_grid(200, amp=0.02, k=1.5)
    low = procedural.plane(1.0, 1)
    maps = bake(high, low, BakeConfig(size=96, samples=1, device=device))
    uv = atlas.sample_grid_uvs(96, 96)[..., 0, :]
    truth = normal(uv[..., 0] - 0.5, uv[..., 1] - 0.5)  # the plane's tangent frame is the identity
    err = angle_deg(maps.normal_tangent, truth)[interior(maps.coverage > 0)]
    assert err.mean() < 0.1 and np.percentile(err, 95) < 0.3, (err.mean(), np.percentile(err, 95))
    assert maps.miss.sum() == 0
    np.testing.assert_allclose(maps.normal_object, maps.normal_tangent, atol=1e-6)
    # height: signed distance along +z equals the surface height at the texel
    z = 0.02 * np.sin(3 * np.pi * (uv[..., 0] - 0.5)) * np.cos(3 * np.pi * (uv[..., 1] - 0.5))
    assert np.abs(maps.height - z)[interior(maps.coverage > 0)].max() < 2e-4


def test_sphere_round_trip_recovers_high_normals(device):
    """Decoding the baked tangent-space map with the low frame gives the high surface's normal at
    the hit point (reconstructed from the height map along the ray normal)."""
    low = procedural.uv_sphere(1.0, 16, 32)  # 960 triangles
    high, normal = bumpy_sphere(96, 192)
    size = 128
    maps = bake(high, low, BakeConfig(size=size, samples=1, front=0.08, rear=0.08, device=device))
    texels = atlas.rasterize_texels(low, size, device=device)
    decoded, pos, ray_n, ok = decode_tangent_space(low, texels, maps.normal_tangent.astype(np.float64))
    hit = pos + maps.height[..., None].astype(np.float64) * ray_n
    sel = interior(ok & (texels.mask == 1))
    err = angle_deg(decoded, normal(hit))[sel]
    assert maps.miss.sum() == 0
    assert err.mean() < 0.25, err.mean()
    # object space and tangent space agree (decode one, compare with the other)
    consistency = angle_deg(decoded, maps.normal_object)[sel]
    assert consistency.mean() < 0.1, consistency.mean()


def test_mirrored_uvs_bake_without_seam(device):
    """A symmetric high surface baked onto a plane whose right half mirrors the left half's UVs:
    decoding on both sides reproduces the surface, and nothing jumps at the mirror line."""
    n = 120
    t = np.linspace(-0.5, 0.5, n + 1)
    gx, gy = np.meshgrid(t, t)
    amp, w = 0.02, 2 * np.pi

    def surf_normal(x, y):
        # z = amp·cos(ω·x)·sin(ω·y) is symmetric in x
        dzdx = -amp * w * np.sin(w * x) * np.sin(w * y)
        dzdy = amp * w * np.cos(w * x) * np.cos(w * y)
        nn = np.stack(np.broadcast_arrays(-dzdx, -dzdy, np.ones_like(dzdx)), -1)
        return nn / np.linalg.norm(nn, axis=-1, keepdims=True)

    pos = np.stack([gx, gy, amp * np.cos(w * gx) * np.sin(w * gy)], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    high = Mesh(pos, faces, None, surf_normal(pos[:, 0], pos[:, 1])[faces])
    low = procedural.plane(1.0, 8, mirrored_u=True)
    maps = bake(high, low, BakeConfig(size=64, samples=1, device=device))
    # decode with each half's own frame, on points of both halves mapped to the same texels
    tang = compute_tangents(low)
    right = low.corner_positions()[:, :, 0].mean(1) > 0
    assert (tang[right, :, 3] == -1).all() and (tang[~right, :, 3] == 1).all()
    ys = np.linspace(-0.45, 0.45, 40)
    xs = np.array([-0.02, -0.005, 0.005, 0.02])
    X, Y = np.meshgrid(xs, ys)
    u = np.where(X > 0, 0.5 - X, X + 0.5)
    v = Y + 0.5
    col = np.clip((u * 64 - 0.5).round().astype(int), 0, 63)
    row = np.clip(((1 - v) * 64 - 0.5).round().astype(int), 0, 63)
    n_ts = maps.normal_tangent[row, col].astype(np.float64)
    t_world = np.where((X > 0)[..., None], [-1.0, 0, 0], [1.0, 0, 0])
    sign = np.where(X > 0, -1.0, 1.0)[..., None]
    b_world = sign * np.cross([0.0, 0, 1], t_world)
    decoded = n_ts[..., :1] * t_world + n_ts[..., 1:2] * b_world + n_ts[..., 2:3] * [0.0, 0, 1]
    # the texel centre is up to half a texel from (X, Y): compare with the normal at the centre
    centre_u = (col + 0.5) / 64
    centre_x = np.where(X > 0, 0.5 - centre_u, centre_u - 0.5)
    truth = surf_normal(centre_x, 1 - (row + 0.5) / 64 - 0.5)
    assert angle_deg(decoded, truth).max() < 0.5
    jump = angle_deg(decoded[:, 1], decoded[:, 2])  # -0.005 vs +0.005: the same texel, mirrored
    assert jump.max() < 1.0


def test_every_texel_of_a_mirrored_non_square_atlas_decodes_to_the_high_normal(device):
    """A curved low mesh with a seam and a mirrored chart, a non-square map and unequal search
    distances: every texel inside a face, mirrored or not, decodes (NumPy float64, the low mesh's
    per-pixel MikkTSpace frame with its sign) to the analytic normal of the high surface at the
    hit, and the object-space map is that normal itself."""
    low = mirrored_sphere(16, 32)
    high, normal = bumpy_sphere(96, 192)
    high = high.replace(positions=high.positions * 1.05)  # 0.018–0.095 outside the low faces
    width, height = 96, 40
    config = BakeConfig(size=width, height=height, samples=1, front=0.12, rear=0.01, device=device)
    maps = bake(high, low, config)
    assert maps.normal_tangent.shape == (height, width, 3) and maps.miss.sum() == 0
    texels = atlas.rasterize_texels(low, width, height, device=device)
    decoded, pos, ray_n, ok = decode_tangent_space(low, texels, maps.normal_tangent.astype(np.float64))
    hit = pos + maps.height[..., None].astype(np.float64) * ray_n
    truth = normal(hit)
    inside = ok & (texels.mask == 1)
    mirrored = inside & (compute_tangents(low)[np.maximum(texels.face[..., 0], 0), 0, 3] < 0)
    assert 0.4 < mirrored.sum() / inside.sum() < 0.6
    for name, got in (("tangent space", decoded), ("object space", maps.normal_object)):
        err = angle_deg(got, truth)
        for part, sel in (("mirrored", mirrored), ("unmirrored", inside & ~mirrored)):
            e = err[sel]
            assert e.mean() < 0.25 and np.percentile(e, 99) < 1.5, (name, part, e.mean(), e.max())
    # the heights are the distances to the scaled sphere along the ray (within its bumps)
    assert (maps.height[inside] > 0.0).all() and maps.height[inside].max() < 0.1


def test_the_low_files_tangents_are_the_tangent_maps_frame(device):
    """A low mesh whose file carries tangents (MikkTSpace's turned 7° on every other face, as a
    frame computed on quads before their split is): by default the map is baked in that frame
    (NumPy decode with the file's frame gives the object-space normal, mirrored chart included),
    `--tangents mikktspace` bakes in MikkTSpace's, the two differ by the twist, and the bake
    says so."""
    from test_mesh import _with_file_tangents

    low = _with_file_tangents(mirrored_sphere(12, 24), 7.0)
    high, _ = bumpy_sphere(48, 96)
    high = high.replace(positions=high.positions * 1.05)
    config = BakeConfig(size=64, height=32, samples=1, front=0.12, rear=0.01, device=device)
    texels = atlas.rasterize_texels(low, 64, 32, device=device)
    inside = (texels.face[..., 0] >= 0) & (texels.mask == 1)
    decoded = {}
    for basis in ("auto", "mikktspace"):
        maps = bake(high, low, dataclasses.replace(config, tangent_basis=basis))
        frame = "file" if basis == "auto" else "mikktspace"
        got, *_ = decode_tangent_space(low, texels, maps.normal_tangent.astype(np.float64), basis=frame)
        assert angle_deg(got, maps.normal_object)[inside].max() < 0.05, basis
        decoded[basis] = maps.normal_tangent
        assert maps.info["tangents"]["basis"] == frame == maps.info["settings"]["tangent_basis"]
        check = maps.info["tangents"]["file_vs_mikktspace"]
        assert check["over_1deg"] == 3 * (low.n_faces // 2) and abs(check["max_degrees"] - 7.0) < 0.01
        assert any("differ from MikkTSpace" in w for w in maps.info["warnings"])
        np.testing.assert_allclose(
            maps.low_with_tangents.corner_tangents, compute_tangents(low, frame), atol=1e-6
        )
    twisted = inside & (texels.face[..., 0] % 2 == 1)
    xy = {k: np.arctan2(v[..., 1], v[..., 0]) for k, v in decoded.items()}
    tilt = np.linalg.norm(decoded["auto"][..., :2], axis=-1)
    turned = np.degrees((xy["mikktspace"] - xy["auto"] + np.pi) % (2 * np.pi) - np.pi)[twisted & (tilt > 0.1)]
    assert len(turned) > 50 and np.median(np.abs(turned)) > 5.0
    with pytest.raises(InputError, match="carries no tangents"):
        bake(high, mirrored_sphere(12, 24), dataclasses.replace(config, tangent_basis="file"))


def test_front_and_rear_distances_are_not_interchangeable(device):
    """High sheets 0.03 above and 0.045 below a tilted low plane: front 0.05 / rear 0.02 finds
    only the upper one, front 0.02 / rear 0.05 only the lower one, and 0.02 / 0.02 neither —
    a missed texel keeps the low surface's own normal (object space) and the flat tangent normal."""
    tilt = np.array([[0.8, 0.0, 0.6], [0.0, 1.0, 0.0], [-0.6, 0.0, 0.8]])
    sheet = procedural.plane(1.4, 2)
    up, down = (sheet.replace(positions=sheet.positions + [0, 0, dz]) for dz in (0.03, -0.045))
    two = Mesh(
        np.concatenate([up.positions, down.positions]) @ tilt.T,
        np.concatenate([up.faces, down.faces + up.n_vertices]),
        None,
        np.concatenate([up.corner_normals, down.corner_normals]) @ tilt.T,
    )
    low = procedural.plane(1.0, 1)
    low = low.replace(positions=low.positions @ tilt.T, corner_normals=low.corner_normals @ tilt.T)
    cfg = dict(size=16, height=12, device=device, padding=0)
    ahead = bake(two, low, BakeConfig(front=0.05, rear=0.02, **cfg))
    behind = bake(two, low, BakeConfig(front=0.02, rear=0.05, **cfg))
    neither = bake(two, low, BakeConfig(front=0.02, rear=0.02, **cfg))
    assert ahead.miss.sum() == 0 and np.allclose(ahead.height, 0.03, atol=1e-5)
    assert behind.miss.sum() == 0 and np.allclose(behind.height, -0.045, atol=1e-5)
    assert ahead.info["settings"]["front"] == 0.05 and ahead.info["settings"]["rear"] == 0.02
    assert ahead.info["search"] == {"front": 0.05, "rear": 0.02}
    assert neither.miss.all() and neither.info["miss_percent"] == 100.0
    np.testing.assert_allclose(
        neither.normal_object.reshape(-1, 3), np.tile(tilt[:, 2], (16 * 12, 1)), atol=1e-6
    )
    np.testing.assert_allclose(
        neither.normal_tangent.reshape(-1, 3), np.tile([0.0, 0, 1], (16 * 12, 1)), atol=1e-6
    )
    assert (neither.height == 0).all()


def test_default_distances_are_derived_per_side_and_recorded(device):
    """An unset distance is 2 % of the low mesh's bounding-box diagonal; the other keeps its
    value, and the sidecar's settings record both as used."""
    high, _ = height_field_grid(8, amp=0.0)
    low = rectangle(1.0, 0.5)
    diagonal = np.sqrt(1.0 + 0.25)
    maps = bake(high, low, BakeConfig(size=8, front=0.07, device=device))
    assert maps.info["settings"]["front"] == 0.07
    assert maps.info["settings"]["rear"] == pytest.approx(0.02 * diagonal, rel=1e-12)
    maps = bake(high, low, BakeConfig(size=8, rear=0.07, device=device))
    assert maps.info["settings"]["front"] == pytest.approx(0.02 * diagonal, rel=1e-12)
    assert maps.info["settings"]["rear"] == 0.07


def test_non_square_map_of_a_rectangle_matches_the_analytic_surface(device):
    """A 2 × 1 rectangle baked at 64 × 32 (square texels of 1/32 mesh units): normals and heights
    at the texel centres of every row and column, and the horizon map (measured on the mesh) is
    on this flat base the horizon of the baked height field at that texel size, signed: below 0
    where the surface falls away on every side of a texel along a direction."""
    from warpbump.baking.horizon import horizon_map

    high, normal = height_field_grid(160, amp=0.02, k=1.0, size=2.0)
    low = rectangle(2.0, 1.0)
    maps = bake(
        high, low, BakeConfig(size=64, height=32, maps=("normal_tangent", "height", "horizon"), device=device)
    )
    assert maps.normal_tangent.shape == (32, 64, 3) and maps.horizon.shape == (32, 64, 8)
    uv = atlas.sample_grid_uvs(64, 32)[..., 0, :]
    x, y = 2.0 * uv[..., 0] - 1.0, uv[..., 1] - 0.5
    keep = interior(maps.coverage > 0)
    err = angle_deg(maps.normal_tangent, normal(x, y))[keep]
    assert err.mean() < 0.1 and np.percentile(err, 95) < 0.3, (err.mean(), np.percentile(err, 95))
    z = 0.02 * np.sin(np.pi * x) * np.cos(np.pi * y)
    assert np.abs(maps.height - z)[keep].max() < 2e-4
    expected = horizon_map(
        maps.height, 1.0 / 32, directions=8, max_distance=32, border="clamp", device=device
    )
    np.testing.assert_allclose(np.maximum(maps.horizon, 0.0), expected, atol=1e-4)
    assert (maps.horizon < -0.01).mean() > 0.05  # the crests see below their tangent plane


def test_supersampling_averages_decoded_normals(device):
    """The 4×4 sub-samples of a 32² bake sit exactly on the texel centres of a 128² bake, so
    each supersampled texel must be the renormalised mean of 16 single-sample texels."""
    high, _ = height_field_grid(150, amp=0.03, k=2)
    low = procedural.plane(1.0, 1)
    cfg = dict(front=0.05, rear=0.05, device=device, padding=0)  # the surface spans ±0.03
    fine = bake(high, low, BakeConfig(size=128, samples=1, **cfg))
    four = bake(high, low, BakeConfig(size=32, samples=4, **cfg))
    assert fine.miss.sum() == 0
    for name in ("normal_tangent", "normal_object"):
        blocks = getattr(fine, name).astype(np.float64).reshape(32, 4, 32, 4, 3).sum(axis=(1, 3))
        expected = blocks / np.linalg.norm(blocks, axis=-1, keepdims=True)
        assert angle_deg(getattr(four, name), expected).max() < 1e-3
    np.testing.assert_allclose(four.height, fine.height.reshape(32, 4, 32, 4).mean(axis=(1, 3)), atol=1e-6)
    assert angle_deg(four.normal_tangent, fine.normal_tangent[::4, ::4]).mean() > 0.1  # they differ


def test_horizon_map_from_baked_height(device):
    """The baker's horizon maps are the horizon of its own height map in world units."""
    from warpbump.baking.horizon import horizon_map

    high, _ = height_field_grid(100, amp=0.02, k=2)
    low = procedural.plane(2.0, 1)  # 2 units wide: a texel is 2/48 mesh units
    maps = bake(high, low, BakeConfig(size=48, maps=("height", "horizon"), horizon_distance=8, device=device))
    assert maps.horizon.shape == (48, 48, 8) and maps.normal_tangent is None
    expected = horizon_map(maps.height, 2.0 / 48, directions=8, max_distance=8, border="clamp", device=device)
    np.testing.assert_allclose(np.maximum(maps.horizon, 0.0), expected, atol=1e-4)
    assert (maps.horizon < -0.01).mean() > 0.02  # the crests see below their tangent plane
    assert maps.horizon.max() > 0.1  # the bumps do cast horizons


def test_partly_missed_texels_average_the_hits_only(device):
    """A sheet at z = 0.01 ending half a texel into column 4 of an 8-texel bake with 2×2 samples:
    that column's left samples hit and its right ones miss. Its height is the hits' mean (0.01),
    it is not a miss, and the miss percentage counts covered texels only."""
    sheet = procedural.plane(1.0, 4)
    x = sheet.positions[:, 0]
    pos = sheet.positions.copy()
    pos[:, 0] = -0.5 + (x + 0.5) * (0.5 + 0.0625)  # x from -0.5 to 0.0625
    high = sheet.replace(positions=pos + [0, 0, 0.01])
    low = procedural.plane(1.0, 1)
    low = low.replace(corner_uvs=low.corner_uvs * 0.5 + 0.25)  # the chart covers a quarter of the atlas
    maps = bake(high, low, BakeConfig(size=16, samples=2, front=0.02, rear=0.02, padding=0, device=device))
    covered = maps.coverage == 1
    rows = covered.any(axis=1)
    half = 8  # atlas columns 4 … 11 hold the chart's 8 texels; the sheet ends in the middle of 8
    assert np.allclose(maps.height[rows, 4 : half + 1], 0.01, atol=1e-6)
    assert not maps.miss[rows, : half + 1].any() and maps.miss[rows, half + 1 : 12].all()
    baked = maps.coverage > 0  # inside a face or a chart-border texel (10 × 10 of 16 × 16)
    assert maps.info["miss_percent"] == pytest.approx(100.0 * maps.miss.sum() / baked.sum())
    assert maps.info["coverage_percent"] == pytest.approx(100.0 * baked.sum() / 256)


def test_closest_point_fallback_heights_keep_their_sign(device):
    """Texels beyond the edge of a sheet 0.01 above the low plane fall back to the closest point of
    the sheet: it is above the low surface too, so their height is positive, ≥ 0.01."""
    high, _ = height_field_grid(20, amp=0.0, size=0.5)
    high = high.replace(positions=high.positions + [0, 0, 0.01])
    low = procedural.plane(1.0, 1)
    fb = bake(high, low, BakeConfig(size=32, closest_if_miss=True, front=0.02, rear=0.02, device=device))
    assert fb.fallback.any() and (~fb.fallback & (fb.coverage > 0)).any()
    assert (fb.height[fb.fallback] > 0.0099).all()
    assert np.allclose(fb.height[~fb.fallback & (fb.coverage == 1)], 0.01, atol=1e-6)


# ------------------------------------------------------------------------------ robustness
def test_no_holes_on_vertex_aligned_rays(device):
    """Texel centres landing exactly on vertices and edges of the high mesh (the BVH traversal's
    weak spot): the miss mask stays empty on a watertight pair."""
    high, _ = height_field_grid(64, amp=0.0)  # flat: every ray is axis-aligned and hits edges/vertices
    rot = np.array([[0.8, 0.0, 0.6], [0.0, 1.0, 0.0], [-0.6, 0.0, 0.8]])  # tilt: rays not axis aligned
    high = high.replace(positions=high.positions @ rot.T, corner_normals=high.corner_normals @ rot.T)
    low = procedural.plane(1.0, 4)
    low = low.replace(positions=low.positions @ rot.T, corner_normals=low.corner_normals @ rot.T)
    maps = bake(high, low, BakeConfig(size=128, samples=2, device=device))
    assert maps.miss.sum() == 0 and maps.info["miss_percent"] == 0.0


def test_sphere_pair_has_no_misses(device):
    low = procedural.uv_sphere(1.0, 12, 24)
    high, _ = bumpy_sphere(64, 128)
    maps = bake(high, low, BakeConfig(size=64, samples=2, front=0.06, rear=0.06, device=device))
    assert maps.miss.sum() == 0


def test_misses_are_marked_and_fallback_fills_them(device):
    high, _ = height_field_grid(20, amp=0.0, size=0.5)  # covers only the middle of the low plane
    low = procedural.plane(1.0, 1)
    maps = bake(high, low, BakeConfig(size=32, device=device))
    assert 0 < maps.info["miss_percent"] < 100
    assert len(maps.info["warnings"]) == 1 and "of covered texels missed" in maps.info["warnings"][0]
    uv = atlas.sample_grid_uvs(32, 32)[..., 0, :]
    outside = (np.abs(uv[..., 0] - 0.5) > 0.26) | (np.abs(uv[..., 1] - 0.5) > 0.26)
    assert maps.miss[outside].all() and not maps.miss[~outside & interior(~outside)].any()
    fb = bake(high, low, BakeConfig(size=32, closest_if_miss=True, device=device))
    assert fb.miss.sum() == 0 and np.array_equal(fb.fallback, maps.miss) and fb.info["warnings"] == []


def test_uvs_outside_the_atlas_are_reported(device):
    high, _ = height_field_grid(8, amp=0.0)
    low = procedural.plane(1.0, 1)
    low = low.replace(corner_uvs=low.corner_uvs + 2.0)  # the whole chart beyond [0, 1]²
    maps = bake(high, low, BakeConfig(size=16, device=device))
    assert maps.info["coverage_percent"] == 0.0 and "cover no texel" in maps.info["warnings"][0]


def test_outermost_policy_and_backface_rejection(device):
    """Two parallel high sheets at z = +0.01 and z = −0.005 over the low plane."""
    sheet = procedural.plane(1.2, 2)
    top = sheet.replace(positions=sheet.positions + [0, 0, 0.01])
    bottom = sheet.replace(positions=sheet.positions + [0, 0, -0.005])
    both = Mesh(
        np.concatenate([top.positions, bottom.positions]),
        np.concatenate([top.faces, bottom.faces + top.n_vertices]),
        None,
        np.concatenate([top.corner_normals, bottom.corner_normals]),
    )
    low = procedural.plane(1.0, 1)
    cfg = dict(size=16, front=0.02, rear=0.02, device=device, padding=0)
    nearest = bake(both, low, BakeConfig(**cfg))
    outer = bake(both, low, BakeConfig(policy="outermost", **cfg))
    assert np.allclose(nearest.height, -0.005, atol=1e-6)
    assert np.allclose(outer.height, 0.01, atol=1e-6)
    # flip the bottom sheet: with back-face rejection the nearest accepted hit is the top one
    flipped = Mesh(
        both.positions,
        np.concatenate([top.faces, bottom.faces[:, ::-1] + top.n_vertices]),
        None,
        np.concatenate([top.corner_normals, -bottom.corner_normals]),
    )
    rejected = bake(flipped, low, BakeConfig(ignore_backfaces=True, **cfg))
    assert np.allclose(rejected.height, 0.01, atol=1e-6)


def test_cage_rays_go_from_cage_to_low(device):
    high, _ = height_field_grid(40, amp=0.0)
    high = high.replace(positions=high.positions + [0, 0, 0.01])
    low = procedural.plane(1.0, 2)
    cage = low.replace(positions=low.positions + [0, 0, 0.05])
    maps = bake(high, low, BakeConfig(size=16, rear=0.01, device=device), cage=cage)
    assert np.allclose(maps.height, 0.01, atol=1e-6) and maps.miss.sum() == 0
    bad_cage = procedural.plane(1.0, 3)
    with pytest.raises(InputError, match="topology"):
        bake(high, low, BakeConfig(size=16, device=device), cage=bad_cage)


@pytest.mark.parametrize(
    "low",
    [procedural.plane(1.0, 3), procedural.uv_sphere(0.5, 6, 12)],  # all hits; mostly misses, some hits
    ids=["plane", "sphere"],
)
def test_same_bytes_for_any_chunking_and_sample_layout(device, low, monkeypatch):
    """Chunks, worker threads and the layout of texels and samples in the launches
    (`SAMPLE_LANES`, `SAMPLE_MORTON`) change only where work happens, never the result."""
    import warpbump.baking.chunks as chunks_module

    high, _ = height_field_grid(50, amp=0.03, k=2)

    def run(rows, threads, lanes, morton):
        monkeypatch.setattr(chunks_module, "SAMPLE_LANES", lanes)
        monkeypatch.setattr(chunks_module, "SAMPLE_MORTON", morton)
        config = BakeConfig(
            size=40, samples=2, device=device, chunk_rows=rows, threads=threads, closest_if_miss=True
        )
        return bake(high, low, config)

    runs = [
        run(*args)
        for args in (
            (None, None, 4, True),
            (1, 2, 4, True),
            (7, 1, 1, False),
            (40, 1, 32, True),
            (None, 1, 64, False),
        )
    ]
    for other in runs[1:]:
        for name in ("normal_tangent", "normal_object", "height", "coverage", "miss", "fallback"):
            assert getattr(other, name).tobytes() == getattr(runs[0], name).tobytes(), name
        assert other.info["rays_cast"] == runs[0].info["rays_cast"]


@pytest.mark.parametrize(
    "low, size",
    [
        (procedural.uv_sphere(1.0, 8, 16), (37, 29)),  # seams, poles, border texels, partial tiles
        (procedural.plane(1.0, 40), (16, 16)),  # ~12 faces per texel: past the register capacity
    ],
    ids=["sphere", "fine_plane"],
)
def test_texel_location_matches_the_per_sample_rasterizer(device, low, size):
    """The baker locates its sub-samples itself (one UV query per texel); its coverage must be
    exactly the texel map of the per-sample rasterizer (one BVH query per sample)."""
    width, height = size
    high = low.replace(positions=low.positions * 1.001)
    maps = bake(high, low, BakeConfig(size=width, height=height, samples=2, device=device, padding=0))
    texels = atlas.rasterize_texels(low, width, height, samples=2, device=device)
    assert np.array_equal(maps.coverage, texels.mask)
    assert (texels.mask == 2).any() or low.n_faces > 1000


@pytest.mark.parametrize("lanes, morton", [(4, True), (1, False), (32, False)])
@pytest.mark.parametrize(
    "low, size",
    [
        (procedural.uv_sphere(1.0, 8, 16), (37, 29)),  # seams, poles, border texels, partial tiles
        (procedural.plane(1.0, 2), (24, 24)),  # nearly every texel inside one face: the fast path
        (procedural.plane(1.0, 40), (16, 16)),  # ~12 faces per texel: past the register capacity
        (procedural.uv_sphere(1.0, 8, 16), (200, 152)),  # tiles of 1-16 faces: the tile lists
    ],
    ids=["sphere", "coarse_plane", "fine_plane", "sphere_tiles"],
)
def test_located_samples_are_the_rasterizers_bit_for_bit(device, low, size, lanes, morton):
    """`locate_samples_kernel` (its tile's UV faces, the whole-texel shortcut) gives every
    sub-sample exactly the rasteriser's face and barycentrics, in any sample layout."""
    import warp as wp

    import warpbump.baking.chunks as chunks_module
    from warpbump.kernels import bake as bake_kernels

    width, height = size
    grid = 2
    tile = int(bake_kernels.TILE)
    tiles_x, tiles_y = -(-width // tile), -(-height // tile)
    texels = tiles_x * tiles_y * tile * tile
    uv = atlas.UVRasterizer(low, width, height, grid, device)
    order = bake_kernels.SampleOrder()
    order.lanes, order.morton = lanes, int(morton)
    coverage = wp.empty((height, width), dtype=wp.uint8, device=device)
    face = wp.empty(texels * grid * grid, dtype=wp.int32, device=device)
    bary = wp.empty(texels * grid * grid, dtype=wp.vec2f, device=device)
    tile_faces = chunks_module.tile_faces_buffer(texels, device)
    wp.launch(
        bake_kernels.tile_faces_kernel,
        dim=tiles_x * tiles_y,
        inputs=[uv.bvh_id, uv.uvs, 0, width, height],
        outputs=[tile_faces],
        device=device,
    )
    wp.launch(
        bake_kernels.locate_samples_kernel,
        dim=texels,
        inputs=[uv.bvh_id, uv.uvs, tile_faces, grid, 0, order],
        outputs=[coverage, face, bary],
        device=device,
    )
    # NumPy: slot of (texel i in tile order, sample s) and the texel's (x, y)
    i = np.arange(texels)
    local = i % (tile * tile)
    lx, ly = local % tile, local // tile
    if morton:
        lx = (local & 1) | ((local >> 1) & 2) | ((local >> 2) & 4)
        ly = ((local >> 1) & 1) | ((local >> 2) & 2) | ((local >> 3) & 4)
    x = (i // (tile * tile)) % tiles_x * tile + lx
    y = (i // (tile * tile)) // tiles_x * tile + ly
    keep = (x < width) & (y < height)
    s = np.arange(grid * grid)
    slots = ((i[:, None] // lanes) * grid * grid + s[None, :]) * lanes + (i % lanes)[:, None]
    texel_map = atlas.rasterize_texels(low, width, height, samples=grid, device=device)
    got_face = face.numpy()[slots[keep]]
    got_bary = bary.numpy()[slots[keep]]
    want_face = texel_map.face[y[keep], x[keep]]
    want_bary = texel_map.bary[y[keep], x[keep]]
    assert np.array_equal(got_face, want_face)
    valid = want_face >= 0
    assert np.array_equal(got_bary[valid], want_bary[valid])
    assert np.array_equal(coverage.numpy(), texel_map.mask)
    assert (face.numpy()[slots[~keep]] == -1).all()


def test_fine_and_coarse_low_meshes_of_one_plane_bake_alike(device):
    """A plane tessellated 2×2 or 40×40 is one surface: the baked heights and normals agree,
    whichever path (registers or per-sample queries) located the samples."""
    high, _ = height_field_grid(60, amp=0.02, k=2)
    config = BakeConfig(size=16, samples=2, front=0.05, rear=0.05, device=device, padding=0)
    coarse = bake(high, procedural.plane(1.0, 2), config)
    fine = bake(high, procedural.plane(1.0, 40), config)
    assert np.array_equal(coarse.coverage, fine.coverage)
    assert np.abs(coarse.height - fine.height).max() < 1e-5
    assert angle_deg(coarse.normal_object, fine.normal_object).max() < 0.01


def test_one_ray_per_thread_path_matches_the_general_search(device, monkeypatch):
    """The common case's ray-per-thread kernel and the general per-sample search are the same
    computation: identical bytes, misses and retries included."""
    import warpbump.baking.baker as bake_module

    high, _ = height_field_grid(50, amp=0.03, k=2)
    low = procedural.uv_sphere(0.5, 6, 12)  # mostly misses: exercises the retry path
    config = BakeConfig(size=32, samples=2, device=device, closest_if_miss=True)
    fast = bake(high, low, config)
    monkeypatch.setattr(bake_module, "_one_ray_per_thread", lambda config, cage: False)
    general = bake(high, low, config)
    for name in ("normal_tangent", "normal_object", "height", "coverage", "miss", "fallback"):
        assert getattr(fast, name).tobytes() == getattr(general, name).tobytes(), name
    assert fast.info["rays_cast"] == general.info["rays_cast"]
    assert fast.fallback.any() and (fast.coverage > 0).any()


# ------------------------------------------------------------------------------ bad input
def test_bad_settings_are_input_errors():
    high, _ = height_field_grid(4)
    low = procedural.plane()
    with pytest.raises(InputError, match="front"):
        bake(high, low, BakeConfig(size=8, front=0.0, device="cpu"))
    with pytest.raises(InputError, match="rear"):
        bake(high, low, BakeConfig(size=8, rear=-1.0, device="cpu"))
    with pytest.raises(InputError, match="no texture coordinates"):
        bake(high, low.replace(corner_uvs=None), BakeConfig(size=8, device="cpu"))
    with pytest.raises(InputError, match="unknown map"):
        bake(high, low, BakeConfig(size=8, maps=("normals",), device="cpu"))
    with pytest.raises(InputError, match="samples"):
        bake(high, low, BakeConfig(size=8, samples=3, device="cpu"))
    with pytest.raises(InputError, match="bvh_constructor"):
        bake(high, low, BakeConfig(size=8, bvh_constructor="octree", device="cpu"))
    with pytest.raises(InputError, match="bvh_leaf_size"):
        bake(high, low, BakeConfig(size=8, bvh_leaf_size=0, device="cpu"))


def test_bvh_options_are_used_and_reported(device):
    """Every builder gives the same bake; the report names the builder actually used (LBVH is a
    GPU builder: on the CPU Warp, and warpbump's report, fall back to SAH)."""
    high, _ = height_field_grid(30, amp=0.02)
    low = procedural.plane(1.0, 2)
    runs = {
        (c, leaf): bake(high, low, BakeConfig(size=16, device=device, bvh_constructor=c, bvh_leaf_size=leaf))
        for c, leaf in (("sah", 1), ("median", 8), ("lbvh", 2))
    }
    heights = [r.height for r in runs.values()]
    assert all(np.allclose(h, heights[0], atol=1e-6) for h in heights)
    lbvh = runs[("lbvh", 2)].info["bvh"]
    assert lbvh == {"constructor": "sah" if device == "cpu" else "lbvh", "leaf_size": 2}


def test_memory_estimate_refuses_too_large(monkeypatch):
    import warpbump.baking.baker as bake_module

    monkeypatch.setattr(bake_module, "_available_host_memory", lambda: 2 * 2**30)
    high, _ = height_field_grid(4)
    with pytest.raises(InputError, match=r"needs about \d+\.\d GiB"):
        bake(high, procedural.plane(), BakeConfig(size=16384, samples=8, device="cpu"))


def test_face_normals_follow_the_high_mesh_facets_outward(device):
    """high_normals="face": each texel carries the normal of the high triangle it hit — within
    a facet's angle of the smooth normals there, pointing out of the surface as they do."""
    low = procedural.uv_sphere(1.0, 16, 32)
    high = procedural.bumpy_sphere(48, 96)
    cfg = BakeConfig(size=64, front=0.08, rear=0.08, device=device)
    smooth = bake(high, low, dataclasses.replace(cfg, high_normals="smooth"))
    face = bake(high, low, dataclasses.replace(cfg, high_normals="face"))
    sel = interior(face.coverage > 0)
    err = angle_deg(face.normal_object, smooth.normal_object)[sel]
    assert 0.1 < err.mean() < 2.0 and err.max() < 8.0, (err.mean(), err.max())
    assert (face.normal_tangent[..., 2][sel] > 0.9).all()


def test_progress_counts_rows_up_to_the_image_height(device):
    """`progress(rows_done, rows_total)` rises to (height, height), one call per chunk."""
    high, _ = height_field_grid(16)
    calls = []
    config = BakeConfig(size=40, height=36, chunk_rows=8, threads=1, device=device)
    bake(high, procedural.plane(), config, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (36, 36) and len(calls) == 5  # 8-row tiles: 8 + 8 + 8 + 8 + 4
    assert all(b[0] > a[0] for a, b in itertools.pairwise(calls))


def test_texels_no_chart_reaches_hold_the_flat_normal(device, tmp_path):
    """A chart covering a quarter of the map, padded 4 texels: past the padding both normal maps
    hold (0, 0, 1) — in memory and, written at 8 bits, as (128, 128, 255), Blender's and
    xNormal's background — not the zero vector (0.5 grey); inside, the baked normals."""
    from warpbump.io.images import read_image_raw
    from warpbump.io.maps import save_maps

    high, _ = height_field_grid(40, amp=0.02, k=1)
    low = procedural.plane(1.0, 1)
    low = low.replace(corner_uvs=low.corner_uvs * 0.5)
    maps = bake(high, low, BakeConfig(size=32, padding=4, device=device))
    far = np.zeros((32, 32), bool)
    far[:8, :] = True  # rows 0–7 lie ≥ 8 texels above the chart (rows 16–31)
    for n in (maps.normal_tangent, maps.normal_object):
        np.testing.assert_array_equal(n[far], np.broadcast_to([0.0, 0.0, 1.0], n[far].shape))
        assert np.abs(np.linalg.norm(n, axis=-1) - 1.0).max() < 1e-5  # no zero vector anywhere
    save_maps(maps, tmp_path, bit_depth=8)
    for name in ("normal_tangent", "normal_object"):
        rgb, info = read_image_raw(tmp_path / f"{name}.png")
        assert info["bit_depth"] == 8
        assert (rgb[far] == [128, 128, 255]).all(), name


def test_bake_warns_about_shared_texels_and_faces_outside_the_tile(device):
    """Two faces on one UV triangle (a stacked copy) and a mirrored copy of it: the bake says how
    much of the atlas is shared and by how many chart pairs, mirrored or not; a layout reaching
    past u = 1 is named; a mirrored atlas whose halves do not overlap draws no warning."""
    high, _ = height_field_grid(16, amp=0.01)
    square = procedural.plane(1.0, 1)
    uv = square.corner_uvs.copy()
    uv[1] = uv[0]  # face 1 stacked on face 0's UV triangle
    maps = bake(high, square.replace(corner_uvs=uv), BakeConfig(size=32, device=device))
    layout = maps.info["uv_layout"]
    assert layout["overlap_percent"] == pytest.approx(100.0, abs=5.0)
    assert (layout["overlapping_chart_pairs"], layout["mirrored_chart_pairs"]) == (1, 0)
    assert any("overlap on" in w and "1 chart pair, 0 mirrored" in w for w in maps.info["warnings"])
    mirror = uv.copy()
    mirror[1] = uv[0][[0, 2, 1]]  # the same triangle, the other way round
    maps = bake(high, square.replace(corner_uvs=mirror), BakeConfig(size=32, device=device))
    assert maps.info["uv_layout"]["mirrored_chart_pairs"] == 1
    shifted = square.replace(corner_uvs=square.corner_uvs + [0.5, 0.0])
    maps = bake(high, shifted, BakeConfig(size=32, device=device))
    assert maps.info["uv_layout"]["faces_outside_unit_square"] == 2
    assert any("2 faces reach outside the [0, 1]² UV tile" in w for w in maps.info["warnings"])
    sphere = bake(
        procedural.uv_sphere(1.0, 32, 64),
        mirrored_sphere(8, 16),
        BakeConfig(size=32, front=0.1, rear=0.1, device=device),
    )
    assert sphere.info["uv_layout"]["overlap_percent"] == 0.0 and sphere.info["warnings"] == []


def _tall_box():
    box = procedural.box(1.0)
    return box.replace(positions=box.positions * [1.0, 1.0, 3.0])  # Z-up: tall along z


def test_a_y_up_low_against_a_z_up_high_is_named_and_fixed_by_its_up_axis(device, tmp_path):
    """A Z-up high and the same shape exported Y-up (Blender's glTF/OBJ: (x, y, z) → (x, z, −y))
    bake with most rays missing; the warning says the bounds match once turned, not just "widen
    the distances". Read with up="y" the low is the high's shape again and bakes cleanly."""
    from warpbump.io.meshes import load_mesh, save_mesh

    high = _tall_box()
    p = high.positions
    y_up = high.replace(positions=np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1))
    maps = bake(high, y_up, BakeConfig(size=32, device=device))
    assert maps.info["miss_percent"] > 50.0
    assert any("Y-up and Z-up" in w and "--low-up y" in w for w in maps.info["warnings"]), maps.info[
        "warnings"
    ]
    low = load_mesh(save_mesh(y_up, tmp_path / "low_y_up.obj"), up="y")
    np.testing.assert_allclose(low.corner_positions(), high.corner_positions(), atol=1e-6)
    maps = bake(high, low, BakeConfig(size=32, device=device))
    assert maps.info["miss_percent"] == 0.0 and maps.info["low"]["up"] == "y"
    assert not any("missed" in w for w in maps.info["warnings"])


def test_a_low_in_other_units_is_named(device):
    high = _tall_box()
    maps = bake(high, high.replace(positions=high.positions * 100.0), BakeConfig(size=16, device=device))
    assert any("same units" in w for w in maps.info["warnings"]), maps.info["warnings"]


# ------------------------------------------------------------------ ray normals on hard edges
def grooved_box(size: float, n: int, amp: float):
    """A box of side `size` whose every face carries h(s, r) = amp·sin(π(s+1))·sin(π(r+1)) along
    its normal (s, r ∈ [−1, 1] across the face, h = 0 at its border), n×n quads per face with
    the analytic normals; and the analytic normal function normal(face normal, s, r)."""
    half = size / 2
    low = procedural.box(size)
    pos, faces, normals = [], [], []

    def frame(nrm):
        t = np.roll(nrm, 1) if nrm.sum() > 0 else -np.roll(nrm, 1)
        t = np.abs(t) * (1 if nrm.sum() > 0 else -1)
        return t, np.cross(nrm, t)

    def normal(nrm, s, r):
        t, b = frame(nrm)
        hs = amp * np.pi * np.cos(np.pi * (s + 1)) * np.sin(np.pi * (r + 1))
        hr = amp * np.pi * np.sin(np.pi * (s + 1)) * np.cos(np.pi * (r + 1))
        v = half * nrm - hs[..., None] * t - hr[..., None] * b
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    g = np.linspace(-1, 1, n + 1)
    s, r = (a.ravel() for a in np.meshgrid(g, g))
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)
    for axis, sign in [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]:
        nrm = np.zeros(3)
        nrm[axis] = sign
        t, b = frame(nrm)
        h = amp * np.sin(np.pi * (s + 1)) * np.sin(np.pi * (r + 1))
        base = sum(len(p) for p in pos)
        pos.append(half * (nrm + s[:, None] * t + r[:, None] * b) + h[:, None] * nrm)
        tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]) + base
        faces.append(tri)
        normals.append(normal(nrm, s, r))
    pos, faces, normals = np.concatenate(pos), np.concatenate(faces), np.concatenate(normals)
    return low, Mesh(pos, faces, None, normals[faces], name="grooved_box"), normal


@pytest.mark.parametrize("samples", [1, 2])
def test_mesh_ray_normals_on_a_hard_edged_low_match_per_face_rays(device, samples):
    """A box low with every edge hard, grooves on every flat face: with ray_normals="mesh" each
    texel's ray stands square on its face, so the baked normal is the high surface's normal
    straight above the texel (the per-face-ray reference, analytic) to ≤ 0.1° away from the
    edges, on all six faces; the averaged normals (leaning up to 55° at the corners) project
    the grooves at a slant, and the heights are those of the grooves over each texel."""
    size, amp = 1.0, 0.03
    low, high, normal = grooved_box(size, 64, amp)
    config = BakeConfig(size=96, height=64, samples=samples, front=0.1, rear=0.1, padding=0, device=device)
    texels = atlas.rasterize_texels(low, 96, 64, device=device)
    inside = (texels.face[..., 0] >= 0) & (texels.mask == 1)
    _, pos, _, _ = decode_tangent_space(low, texels, np.tile([0.0, 0.0, 1.0], (64, 96, 1)))
    face_n = low.face_normals()[np.maximum(texels.face[..., 0], 0)]
    tangent = np.where(face_n.sum(-1, keepdims=True) > 0, 1.0, -1.0) * np.abs(np.roll(face_n, 1, axis=-1))
    s = np.einsum("...i,...i", pos, tangent) / (size / 2)
    r = np.einsum("...i,...i", pos, np.cross(face_n, tangent)) / (size / 2)
    away = inside & (np.abs(s) < 0.8) & (np.abs(r) < 0.8)
    truth = np.zeros_like(pos)
    for nrm in np.unique(face_n[away], axis=0):
        sel = away & (face_n == nrm).all(-1)
        truth[sel] = normal(nrm, s[sel], r[sel])
    errors = {}
    for rays in ("mesh", "averaged"):
        maps = bake(high, low, dataclasses.replace(config, ray_normals=rays))
        assert maps.miss[inside].sum() == 0 and maps.info["settings"]["ray_normals"] == rays
        errors[rays] = angle_deg(maps.normal_object[away], truth[away])
        if rays == "mesh":
            h = amp * np.sin(np.pi * (s + 1)) * np.sin(np.pi * (r + 1))
            assert np.abs(maps.height[away] - h[away]).max() < 2e-4
    assert away.sum() > 0.4 * inside.sum() and len(np.unique(face_n[away], axis=0)) == 6
    assert errors["mesh"].max() <= 0.1, errors["mesh"].max()
    assert np.percentile(errors["averaged"], 90) > 0.8, np.percentile(errors["averaged"], 90)


def test_mesh_ray_normals_cast_a_miss_again_along_the_averaged_normal(device, monkeypatch):
    """A box low over a rounded box high, rays reaching 0.05 inwards: near the edges a ray
    square to the face passes the rounded edge by; with ray_normals="mesh" such a texel is cast
    again along the averaged normal, so it finds exactly what the averaged bake finds there (and
    the misses left are the averaged bake's own), where without the retry it stays a miss."""
    import warpbump.baking.baker as baker

    low, high = procedural.box(1.0), procedural.rounded_box(1.0, 0.2, 16)
    config = BakeConfig(size=96, height=64, front=0.02, rear=0.05, padding=0, device=device)
    averaged = bake(high, low, dataclasses.replace(config, ray_normals="averaged"))
    mesh = bake(high, low, dataclasses.replace(config, ray_normals="mesh"))
    plain = baker.normal_sources

    def without_retry(*args, **kwargs):
        sources = plain(*args, **kwargs)
        sources.use_gap_normals = 0
        return sources

    monkeypatch.setattr(baker, "normal_sources", without_retry)
    square = bake(high, low, dataclasses.replace(config, ray_normals="mesh"))
    retried = square.miss & ~mesh.miss
    assert retried.sum() > 100 and np.array_equal(mesh.miss, averaged.miss)
    np.testing.assert_allclose(mesh.height[retried], averaged.height[retried], atol=1e-6)
    np.testing.assert_allclose(mesh.normal_object[retried], averaged.normal_object[retried], atol=1e-5)


@pytest.mark.parametrize("rays", ["averaged", "mesh", "cage"])
def test_skew_map_is_the_angle_between_ray_and_shading_normal(device, rays):
    """The skew map against a NumPy float64 oracle: per texel, the mean over its samples of the
    angle between the ray direction (the interpolated averaged or file normal, or cage − low)
    and the interpolated shading normal; on a hard-edged box the averaged rays lean up to 54.7°
    (a cube corner's), the file's not at all."""
    low, high = procedural.box(1.0), procedural.rounded_box(1.0, 0.2, 16)
    cage = None
    if rays == "cage":  # a cage grown along the averaged normals, twice as far at +x corners
        grow = 0.05 * (1.0 + (low.positions[:, 0] > 0))
        cage = low.replace(positions=low.positions + grow[:, None] * low.vertex_normals())
    config = BakeConfig(size=48, height=32, samples=2, front=0.1, rear=0.1, device=device,
                        ray_normals="mesh" if rays == "mesh" else "averaged", maps=("skew",))  # fmt: skip
    maps = bake(high, low, config, cage=cage)
    texels = atlas.rasterize_texels(low, 48, 32, samples=2, device=device)
    f = np.maximum(texels.face, 0)
    b = texels.bary.astype(np.float64)
    w = np.stack([b[..., 0], b[..., 1], 1 - b[..., 0] - b[..., 1]], -1)[..., None]
    direction = {"averaged": low.smooth_corner_normals(), "mesh": low.corner_normals}.get(rays)
    if cage is not None:
        direction = cage.corner_positions() - low.corner_positions()
    angle = angle_deg((direction[f] * w).sum(-2), (low.corner_normals[f] * w).sum(-2))
    inside = texels.face >= 0
    count = inside.sum(-1)
    expected = np.where(count > 0, np.where(inside, angle, 0).sum(-1) / np.maximum(count, 1), 0.0)
    np.testing.assert_allclose(maps.skew, expected, atol=2e-3)
    top = {"averaged": 54.74, "mesh": 0.0}.get(rays)
    if top is not None:
        assert abs(maps.info["skew_degrees"]["max"] - top) < 1.5
