"""The renderer (warpbump.shading.renderer, warpbump.kernels.shade) against a NumPy float64 oracle of its
whole per-pixel pipeline, for every shading mode.

The oracle re-implements, from the float32 data the renderer uploads (widened to float64):
camera ray (`kernels.camera.camera_ray`) → brute-force ray/triangle hit on the low mesh (Warp's
barycentrics: b0 weighs corner 0, b1 corner 1) → UV, per-pixel MikkTSpace frame
(`kernels.frames.interpolate_frame`), ∂P/∂u, ∂P/∂v → the mode, line by line as
`kernels.shade.shade_kernel` defines it → Blinn-Phong with ambient and the albedo texture →
the average of the n×n sub-samples. The height-field searches, shadows and horizon lookups are the
oracles of tests/test_heightmodes.py, imported. `ShadingMode.GROUND_TRUTH` is mirrored from
`ground_truth_kernel`: brute force against the triangles of
`ground_truth.displaced_micro_mesh`, the tangent-space normal map decoded in the low mesh's frame at
each hit's base point (the point of its micro face's base face with the hit's uv) or, without a
map, the micro-mesh's smooth normals, any-hit shadow rays from the point offset along the facing
geometric normal.
Every texture is sampled bilinearly at level 0 (`ShadeConfig(mipmaps=False)`).

Exactness. Colour and every AOV (depth, normal, uv, shadow) must agree within 1e-4 on every
pixel, except where a discrete decision legitimately goes the other way in float32: a ray within
1e-4 (barycentric) of a triangle edge, a height-field step whose two sides differ by less than
1e-5·scale, a horizon comparison closer than 1e-5 rad, a light at |n·l| < 1e-5, a nearest-texel read
within 1e-4 texel of a texel edge that would change a shadow. The oracle records, per sub-sample,
its closest decision (margin / threshold < 1 marks a near-tie); a test then requires ≥ 99 % of
the pixels to agree and every disagreeing pixel to be a near-tie, so a real bug cannot hide.

One decision is ambiguous by construction rather than by chance: the piecewise-constant ray cast
(`_raycast_columns`) often ends exactly on a column's side wall, i.e. with its uv exactly on a texel
edge, and `shade_kernel` then lifts the shadow-ray start to ``max(hit.z, surface_z(uv, 0))`` — the
top of whichever column float32 rounding put uv in. For such samples the oracle returns both
outcomes and a pixel agrees if it matches either (see `o_search_hit_z`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from oracles import heightmodes as th
from oracles.smooth_base import o_heights_over_smooth_base, o_offset_at

from warpbump.baking.height_normals import demo_height_field, normals_from_height
from warpbump.config import Camera, Light, ShadeConfig
from warpbump.displacement.displace import bilinear
from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh
from warpbump.geometry.tangents import compute_tangents
from warpbump.shading.ground_truth import displaced_micro_mesh_on_base
from warpbump.shading.renderer import Renderer, SurfaceMaps, surface_derivatives
from warpbump.types import ShadingMode

TOL = 1e-4  # colour and every AOV, absolute, per pixel
MATCH_FRACTION = 0.99
# Near-tie thresholds of the discrete decisions (see the module docstring).
BARY_TIE = 1e-4
Z_TIE = 1e-5  # × scale
ANGLE_TIE = 1e-5
DOT_TIE = 1e-5
TEXEL_TIE = 1e-4
T_TIE = 1e-6  # world units along a ray

MODE = ShadingMode
SIZE = 24  # height-field texels per side
BRICKS = 32  # texels per side of the brick scene's height field
STRIP_ROWS, STRIP_COLS = 16, 32  # the mirrored strip's non-square maps
MICRO_SUBDIVISION = 1  # ground-truth micro-mesh: one vertex per texel corner (2 × 24² triangles)


def f32(a) -> np.ndarray:
    """What the device sees: float32, widened back to float64."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def normalize(v: np.ndarray) -> np.ndarray:
    """`wp.normalize`: v/|v|, the zero vector for a zero input."""
    n = math.sqrt(float(np.dot(v, v)))
    return v / n if n > 0.0 else np.zeros_like(v)


# ============================================================================ scenes


def smooth_height(rows: int, cols: int, seed: int) -> np.ndarray:
    """A tiling, smooth random height field in [0, 1]: a few integer-frequency sinusoids."""
    rng = np.random.default_rng(seed)
    y, x = np.meshgrid((np.arange(rows) + 0.5) / rows, (np.arange(cols) + 0.5) / cols, indexing="ij")
    h = np.zeros((rows, cols))
    for fx, fy in [(1, 0), (0, 1), (1, 1), (2, -1), (1, 2), (3, 1)]:
        amp, phase = rng.uniform(0.3, 1.0) / math.hypot(fx, fy), rng.uniform(0, 2 * np.pi)
        h += amp * np.sin(2 * np.pi * (fx * x + fy * y) + phase)
    return (h - h.min()) / (h.max() - h.min())


def bent_plane() -> Mesh:
    """plane(2, 3) bent into a gentle saddle, smooth (angle-weighted) normals: per-face ∂P/∂u, ∂P/∂v
    and MikkTSpace frames that vary and are not orthonormal."""
    m = procedural.plane(2.0, 3)
    pos = m.positions.copy()
    pos[:, 2] = 0.12 * pos[:, 0] ** 2 - 0.08 * pos[:, 0] * pos[:, 1]
    return Mesh(pos, m.faces, m.corner_uvs, None, name="bent")


def mirrored_strip() -> Mesh:
    """A curved 2 × 1 strip whose right half (x > 0) is a mirrored UV chart of its own (u' = 1.5 − u:
    negative UV area, MikkTSpace sign w = −1), so a seam runs along x = 0 where the charts meet;
    smooth (angle-weighted) normals, continuous across the seam."""
    m = procedural.plane(2.0, 4)
    pos = m.positions * [1.0, 0.5, 1.0]
    pos[:, 2] = 0.12 * pos[:, 0] ** 2 + 0.2 * pos[:, 1] ** 2 - 0.05 * pos[:, 0] * pos[:, 1]
    uv = m.corner_uvs.copy()
    right = m.corner_positions()[:, :, 0].mean(axis=1) > 0
    uv[right, :, 0] = 1.5 - uv[right, :, 0]
    return Mesh(pos, m.faces, uv, None, name="mirrored_strip")


@dataclass(eq=False)
class Scene:
    mesh: Mesh
    maps: SurfaceMaps


@functools.cache
def scene(name: str) -> Scene:
    """The two test scenes. `plane`: procedural.plane(2, 1) (two triangles), h raised and carved
    (mid_level 0.5), with an object-space normal map; `bent`: `bent_plane`, h carved in
    (mid_level 1). Both: a 24×24 tiling height field and a smooth 16×20 albedo map. `mirror`:
    `mirrored_strip` with non-square 16×32 maps (height raised and carved, an object-space map).
    `bare`: the plane scene without its tangent-space normal map (the ground truth's micro-mesh
    normals)."""
    h = smooth_height(SIZE, SIZE, seed=3).astype(np.float32)
    rng = np.random.default_rng(7)
    albedo = (0.25 + 0.6 * bilinear(rng.random((4, 5, 3)), _texel_uvs(16, 20), True)).astype(np.float32)
    if name == "plane":
        maps = SurfaceMaps.from_height(h, 0.2, 2.0 / SIZE, mid_level=0.5, albedo=albedo, device="cpu")
        # The plane's frame is the identity (T = x, B = y, N = z): any unit normal field is a valid
        # object-space map; take another height field's, so normal_object ≠ normal.
        other = smooth_height(SIZE, SIZE, seed=11).astype(np.float32) * np.float32(0.1)
        maps.normal_object = normals_from_height(other, units="world", texel_size=2.0 / SIZE, device="cpu")
        return Scene(procedural.plane(2.0, 1), maps)
    if name == "bent":
        maps = SurfaceMaps.from_height(h, 0.15, 2.0 / SIZE, mid_level=1.0, albedo=albedo, device="cpu")
        return Scene(bent_plane(), maps)
    if name == "bare":  # the plane without a tangent-space normal map
        return Scene(procedural.plane(2.0, 1), replace(scene("plane").maps, normal_tangent=None))
    if name == "bricks":
        # the brick wall the stored golden images once showed, at BRICKS² texels
        bricks = demo_height_field(BRICKS)
        maps = SurfaceMaps.from_height(bricks, 0.08, 2.0 / BRICKS, mid_level=1.0, device="cpu")
        return Scene(procedural.plane(2.0, 1), maps)
    if name == "mirror":
        # a non-square map: STRIP_ROWS × STRIP_COLS square texels of 1/16 mesh units on the 2 × 1 strip
        wide = smooth_height(STRIP_ROWS, STRIP_COLS, seed=5).astype(np.float32)
        maps = SurfaceMaps.from_height(
            wide, 0.12, 1.0 / STRIP_ROWS, mid_level=0.5, albedo=albedo, device="cpu"
        )
        other = smooth_height(STRIP_ROWS, STRIP_COLS, seed=13).astype(np.float32) * np.float32(0.1)
        maps.normal_object = normals_from_height(
            other, units="world", texel_size=1.0 / STRIP_ROWS, device="cpu"
        )
        return Scene(mirrored_strip(), maps)
    raise KeyError(name)


def _texel_uvs(rows: int, cols: int) -> np.ndarray:
    y, x = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    return np.stack([(x + 0.5) / cols, 1.0 - (y + 0.5) / rows], -1)


PERSPECTIVE = Camera(position=(0.2, -1.0, 1.2), target=(0.0, 0.1, 0.0), fov=50.0, width=40, height=30)
ORTHO = Camera(
    position=(-0.3, -1.4, 1.7),
    target=(0.0, 0.05, 0.0),
    orthographic=True,
    ortho_height=1.7,
    width=40,
    height=30,
)
# the old goldens' view of the bricks: 40° above the plane, from 3 units
BRICK_VIEW = Camera(
    position=(0.0, -3 * math.cos(math.radians(40)), 3 * math.sin(math.radians(40))),
    target=(0.0, 0.0, 0.0),
    fov=30.0,
    width=40,
    height=30,
)
STRIP = Camera(position=(0.15, -0.75, 0.95), target=(0.0, 0.0, 0.05), fov=50.0, width=40, height=30)
SUN = Light(direction=(0.895, -0.417, 0.156), color=(0.95, 0.9, 0.8))  # 9° elevation: shadows
LAMP = Light(position=(-1.1, 0.8, 0.9), color=(0.5, 0.6, 0.9))
LIGHTS = (SUN, LAMP)
BASE = ShadeConfig(
    mipmaps=False,
    base="plane",  # the textbook tangent-plane methods; the mesh base: tests/test_onmesh.py
    background=(0.05, 0.1, 0.15),
    ambient=(0.1, 0.09, 0.08),
    micro_subdivision=MICRO_SUBDIVISION,
    device="cpu",
)


@dataclass(frozen=True)
class Case:
    name: str
    scene: str
    config: ShadeConfig
    camera: Camera = PERSPECTIVE
    lights: tuple = LIGHTS


def _case(name, scene_name="plane", camera=PERSPECTIVE, **cfg) -> Case:
    return Case(name, scene_name, replace(BASE, **cfg), camera)


CASES = [
    _case("flat", mode=MODE.FLAT),
    _case("smooth", mode=MODE.SMOOTH),
    _case("normal", mode=MODE.NORMAL),
    _case("normal_object", mode=MODE.NORMAL_OBJECT),
    _case("bump", mode=MODE.BUMP),
    _case("horizon", mode=MODE.HORIZON),
    _case("horizon_soft", mode=MODE.HORIZON, horizon_soft=0.1),
    _case("normal_horizon_shadows", mode=MODE.NORMAL, shadows="horizon"),
    _case("parallax_limited_horizon", mode=MODE.PARALLAX_LIMITED, shadows="horizon"),
    _case("pom_horizon", mode=MODE.POM, shadows="horizon"),
    _case("parallax", mode=MODE.PARALLAX),
    _case("parallax_limited", mode=MODE.PARALLAX_LIMITED),
    _case("steep_parallax", mode=MODE.STEEP_PARALLAX),
    _case("steep_parallax_hard", mode=MODE.STEEP_PARALLAX, shadows="hard"),
    _case("pom", mode=MODE.POM),
    _case("pom_hard", mode=MODE.POM, shadows="hard", shadow_steps=24),
    _case("pom_soft", mode=MODE.POM, shadows="soft", softness=3.0),
    _case("relief", mode=MODE.RELIEF),
    _case("relief_soft", mode=MODE.RELIEF, shadows="soft", relief_linear=12, relief_binary=5),
    _case("raycast_linear", mode=MODE.DISPLACEMENT_RAYCAST),  # auto: hard shadows
    _case("raycast_linear_none", mode=MODE.DISPLACEMENT_RAYCAST, shadows="none"),
    _case("raycast_constant", mode=MODE.DISPLACEMENT_RAYCAST, interpolation="constant"),
    _case("raycast_constant_soft", mode=MODE.DISPLACEMENT_RAYCAST, interpolation="constant", shadows="soft"),
    _case("ground_truth", mode=MODE.GROUND_TRUTH),
    _case("normal_x2", camera=replace(PERSPECTIVE, samples=2), mode=MODE.NORMAL),
    _case("pom_hard_x2", camera=replace(PERSPECTIVE, samples=2), mode=MODE.POM, shadows="hard"),
    _case("ortho_normal", camera=ORTHO, mode=MODE.NORMAL),
    _case("ortho_raycast_linear", camera=ORTHO, mode=MODE.DISPLACEMENT_RAYCAST),
    _case("ortho_ground_truth", camera=ORTHO, mode=MODE.GROUND_TRUTH),
    _case("bent_flat", "bent", mode=MODE.FLAT),
    _case("bent_normal", "bent", mode=MODE.NORMAL),
    _case("bent_bump", "bent", mode=MODE.BUMP),
    _case("bent_parallax", "bent", mode=MODE.PARALLAX),
    _case("bent_pom_hard", "bent", mode=MODE.POM, shadows="hard"),
    _case("bent_raycast_constant", "bent", mode=MODE.DISPLACEMENT_RAYCAST, interpolation="constant"),
    _case("bent_ground_truth", "bent", mode=MODE.GROUND_TRUTH),
    *(
        _case(f"bricks_{mode.value}", "bricks", BRICK_VIEW, mode=mode)
        for mode in (MODE.NORMAL, MODE.BUMP, MODE.HORIZON, MODE.PARALLAX, MODE.POM, MODE.RELIEF)
    ),
    _case("bricks_displacement_raycast", "bricks", BRICK_VIEW, mode=MODE.DISPLACEMENT_RAYCAST),
    _case("bricks_ground_truth", "bricks", BRICK_VIEW, mode=MODE.GROUND_TRUTH),
    _case("mirror_normal", "mirror", STRIP, mode=MODE.NORMAL),
    _case("mirror_normal_object", "mirror", STRIP, mode=MODE.NORMAL_OBJECT),
    _case("mirror_bump", "mirror", STRIP, mode=MODE.BUMP),
    _case("mirror_horizon", "mirror", STRIP, mode=MODE.HORIZON),
    _case("mirror_pom_hard", "mirror", STRIP, mode=MODE.POM, shadows="hard"),
    _case("mirror_relief_soft", "mirror", STRIP, mode=MODE.RELIEF, shadows="soft"),
    _case("mirror_ground_truth", "mirror", STRIP, mode=MODE.GROUND_TRUTH),
    _case("bare_ground_truth", "bare", mode=MODE.GROUND_TRUTH),
]
CASE_BY_NAME = {c.name: c for c in CASES}


# ============================================================================ oracle data


@dataclass(eq=False)
class Data:
    """The float32 inputs the renderer uploads, widened to float64 (per face corner)."""

    tri_p: np.ndarray  # (F, 3, 3) positions
    tri_uv: np.ndarray  # (F, 3, 2)
    tri_n: np.ndarray  # (F, 3, 3) shading normals
    tri_t: np.ndarray  # (F, 3, 4) MikkTSpace tangents (xyz, w)
    pu: np.ndarray  # (F, 3) ∂P/∂u
    pv: np.ndarray  # (F, 3) ∂P/∂v
    field: object  # test_heightmodes.Field: height, scale, mid_level, wrap
    normal_map: np.ndarray | None
    object_map: np.ndarray | None
    albedo: np.ndarray | None
    horizon: np.ndarray
    macro_offset: float  # `ShadeParams.macro_offset`


@functools.cache
def data(name: str) -> Data:
    s = scene(name)
    m, maps = s.mesh, s.maps
    tri_p = f32(m.corner_positions())
    tri_uv = f32(m.require_uvs())
    pu, pv = o_surface_derivatives(tri_p, tri_uv)
    return Data(
        tri_p=tri_p,
        tri_uv=tri_uv,
        tri_n=f32(m.shading_normals()),
        tri_t=f32(compute_tangents(m)),
        pu=f32(pu),
        pv=f32(pv),
        field=th.Field(maps.height, maps.scale, maps.mid_level, int(maps.wrap), "cpu"),
        normal_map=None if maps.normal_tangent is None else f32(maps.normal_tangent),
        object_map=None if maps.normal_object is None else f32(maps.normal_object),
        albedo=None if maps.albedo is None else f32(maps.albedo),
        horizon=f32(maps.horizon),
        macro_offset=float(np.float32(1e-5 * max(m.diagonal(), 1e-12))),
    )


@functools.cache
def micro(name: str) -> dict:
    """The ground truth's micro-mesh as `Renderer.micro_mesh` builds it, float32: over the smooth
    base on the curved scenes (their atlases have no overlap and stay in [0, 1]), its heights
    h − φ and the base's φ from the float64 oracle (`oracles.smooth_base`)."""
    s = scene(name)
    args = (s.mesh, s.maps.height, s.maps.scale, s.maps.mid_level)
    kwargs = {}
    if name in ("bent", "mirror"):
        signed = np.float32(s.maps.scale) * (s.maps.height.astype(np.float32) - np.float32(s.maps.mid_level))
        over = o_heights_over_smooth_base(s.mesh, signed)
        lo, hi = float(over.min()), float(over.max())
        args = (s.mesh, (over - lo) / (hi - lo), hi - lo, -lo / (hi - lo))
        kwargs["base_offset"] = lambda faces, bary: o_offset_at(s.mesh, faces, bary)
    mm, _ = displaced_micro_mesh_on_base(
        *args, subdivision=MICRO_SUBDIVISION, wrap=s.maps.wrap, device="cpu", **kwargs
    )
    return {
        "tri_p": f32(mm.corner_positions()),
        "tri_uv": f32(mm.corner_uvs),
        "tri_n": f32(mm.corner_normals),
        "base_face": mm.face_polygons,
        "offset": float(np.float32(1e-5 * max(mm.diagonal(), 1e-12))),
    }


def o_surface_derivatives(p: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """∂P/∂u, ∂P/∂v per face: [e1 e2] = [Pu Pv]·[d1 d2] for the edge vectors in space and in UV
    (`shade.surface_derivatives`)."""
    e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=-1)  # (F, 3, 2) columns e1, e2
    d = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=-1)  # (F, 2, 2) columns d1, d2
    puv = e @ np.linalg.inv(d)  # (F, 3, 2) columns Pu, Pv
    return puv[..., 0], puv[..., 1]


# ============================================================================ camera and hits


@dataclass(frozen=True)
class CameraOracle:
    """`camera_params(camera)` as uploaded (float32), for `o_camera_rays`."""

    eye: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    tan_half_fov: float
    ortho_half_height: float
    orthographic: bool
    width: int
    height: int
    samples: int


def o_camera(cam: Camera) -> CameraOracle:
    """The look-at basis of `Camera.params`: forward = normalize(target − eye), right =
    normalize(forward × up), up = right × forward."""
    eye = np.asarray(cam.position, float)
    fwd = np.asarray(cam.target, float) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, np.asarray(cam.up, float))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return CameraOracle(
        *(f32(v) for v in (eye, fwd, right, up)),
        float(np.float32(math.tan(math.radians(cam.fov) / 2))),
        float(np.float32(cam.ortho_height / 2)),
        cam.orthographic,
        cam.width,
        cam.height,
        cam.samples,
    )


def o_camera_rays(c: CameraOracle, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`camera_ray` for film points (px, py) (R,): (origins (R, 3), unit directions (R, 3))."""
    aspect = c.width / c.height
    sx = (2.0 * px / c.width - 1.0)[:, None]
    sy = (1.0 - 2.0 * py / c.height)[:, None]
    if c.orthographic:
        origin = c.eye + c.right * (sx * c.ortho_half_height * aspect) + c.up * (sy * c.ortho_half_height)
        return origin, np.broadcast_to(c.forward, origin.shape).copy()
    d = c.forward + c.right * (sx * c.tan_half_fov * aspect) + c.up * (sy * c.tan_half_fov)
    return np.broadcast_to(c.eye, d.shape).copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


def o_sample_points(c: CameraOracle) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pixel (y, x) and film point (px, py) of every sub-sample s of the n×n grid, in the kernel's
    order: px = x + (s % n + 0.5)/n, py = y + (s // n + 0.5)/n. Arrays (H·W·n²,), pixel-major."""
    n = c.samples
    y, x, s = np.meshgrid(np.arange(c.height), np.arange(c.width), np.arange(n * n), indexing="ij")
    y, x, s = y.ravel(), x.ravel(), s.ravel()
    return y, x, x + (s % n + 0.5) / n, y + (s // n + 0.5) / n


def o_ray_triangles(origin: np.ndarray, direction: np.ndarray, tri: np.ndarray):
    """Every ray (R) against every triangle (F), double-sided (Möller–Trumbore, float64):
    (t (R, F), barycentrics (R, F, 3) with b_k the weight of corner k), t = inf where the ray is
    parallel to the triangle's plane."""
    a = tri[:, 0]
    e1, e2 = tri[:, 1] - a, tri[:, 2] - a
    pvec = np.cross(direction[:, None, :], e2[None])
    det = np.einsum("fk,rfk->rf", e1, pvec)
    ok = np.abs(det) > 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = origin[:, None, :] - a[None]
    b1 = np.einsum("rfk,rfk->rf", tvec, pvec) * inv
    qvec = np.cross(tvec, e1[None])
    b2 = np.einsum("rk,rfk->rf", direction, qvec) * inv
    t = np.where(ok, np.einsum("fk,rfk->rf", e2, qvec) * inv, np.inf)
    return t, np.stack([1.0 - b1 - b2, b1, b2], axis=-1)


@dataclass
class Hits:
    """Closest hits (`wp.mesh_query_ray`, max_t = 1e30): per ray hit?, face, t, b0, b1, the
    geometric normal normalize((p1 − p0) × (p2 − p0)), and the margin (barycentric) of the
    hit/miss and which-face decisions."""

    hit: np.ndarray
    face: np.ndarray
    t: np.ndarray
    b0: np.ndarray
    b1: np.ndarray
    geo: np.ndarray
    margin: np.ndarray


def o_closest_hits(origin: np.ndarray, direction: np.ndarray, tri: np.ndarray, chunk: int = 256) -> Hits:
    """Brute force over all triangles. Margin: the smallest |min_k b_k| over the chosen triangle and
    every triangle in front of it (t ≥ 0, t ≤ t_hit) that the ray just misses — a ray this close to
    an edge may hit the neighbour (or nothing) in float32."""
    out = {k: [] for k in ("hit", "face", "t", "b0", "b1", "margin")}
    for i in range(0, len(origin), chunk):
        t, b = o_ray_triangles(origin[i : i + chunk], direction[i : i + chunk], tri)
        inside = b.min(axis=-1)
        valid = (inside >= 0.0) & (t >= 0.0)
        tv = np.where(valid, t, np.inf)
        face = np.argmin(tv, axis=1)
        rows = np.arange(len(face))
        t_hit = tv[rows, face]
        hit = np.isfinite(t_hit)
        near_miss = np.where(~valid & (t >= 0.0) & (t <= t_hit[:, None] * (1 + 1e-9)), -inside, np.inf)
        margin = np.minimum(near_miss.min(axis=1), np.where(hit, inside[rows, face], np.inf))
        out["hit"].append(hit)
        out["face"].append(face)
        out["t"].append(np.where(hit, t_hit, 0.0))
        out["b0"].append(b[rows, face, 0])
        out["b1"].append(b[rows, face, 1])
        out["margin"].append(margin)
    r = {k: np.concatenate(v) for k, v in out.items()}
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    geo = np.cross(e1, e2)
    geo /= np.linalg.norm(geo, axis=1, keepdims=True)
    return Hits(r["hit"], r["face"], r["t"], r["b0"], r["b1"], geo[r["face"]], r["margin"])


def o_any_hits(origin: np.ndarray, direction: np.ndarray, max_t: np.ndarray, tri: np.ndarray, chunk=256):
    """`wp.mesh_query_ray_anyhit`: does any triangle meet the ray with 0 ≤ t < max_t? Returns
    (hit (R,), tie ratio (R,)): for a hit the best 'inside-ness' min(b_k/BARY_TIE, t/T_TIE,
    (max_t − t)/T_TIE) of a hitting triangle, for a miss how close the nearest came to a hit."""
    hits, margins = [], []
    for i in range(0, len(origin), chunk):
        t, b = o_ray_triangles(origin[i : i + chunk], direction[i : i + chunk], tri)
        s = np.minimum.reduce(
            [b.min(axis=-1) / BARY_TIE, t / T_TIE, (max_t[i : i + chunk, None] - t) / T_TIE]
        )
        s = np.where(np.isfinite(t), s, -np.inf)
        best = s.max(axis=1)
        hits.append(best > 0.0)
        margins.append(np.abs(best))
    return np.concatenate(hits), np.concatenate(margins)


# ============================================================================ frames, textures


def o_interpolate_frame(n: np.ndarray, t: np.ndarray, b0: float, b1: float):
    """`frames.interpolate_frame`: unnormalised N, T; B = w·(N × T), w = sign of interpolated w."""
    w = np.array([b0, b1, 1.0 - b0 - b1])
    nn = w @ n
    t4 = w @ t
    tt = t4[:3]
    b = np.cross(nn, tt) * (-1.0 if t4[3] < 0.0 else 1.0)
    return tt, b, nn


def o_base_frame(d: Data, face: int, uv: np.ndarray):
    """The low mesh's frame (`o_interpolate_frame`) at the point of low face `face` whose UV is
    `uv`: its barycentrics from the face's UV triangle, b0·uv0 + b1·uv1 + b2·uv2 = uv."""
    t = d.tri_uv[face]
    b0, b1 = np.linalg.solve(np.stack([t[0] - t[2], t[1] - t[2]], axis=1), uv - t[2])
    return o_interpolate_frame(d.tri_n[face], d.tri_t[face], b0, b1)


def o_tangent_to_world(frame, n_ts: np.ndarray) -> np.ndarray:
    """`frames.tangent_to_world`: normalize(x·T + y·B + z·N)."""
    t, b, n = frame
    return normalize(t * n_ts[0] + b * n_ts[1] + n * n_ts[2])


def o_world_to_uvz(pu: np.ndarray, pv: np.ndarray, n: np.ndarray, d: np.ndarray) -> np.ndarray:
    """`heightmodes.world_to_uvz`: (a, b, c) with a·Pu + b·Pv + c·N = d; degenerate → (0, 0, d·n)."""
    m = np.stack([pu, pv, n], axis=1)
    if abs(np.linalg.det(m)) <= 1e-6 * np.linalg.norm(pu) * np.linalg.norm(pv) * np.linalg.norm(n):
        return np.array([0.0, 0.0, float(d @ n)])
    return np.linalg.solve(m, d)


def o_uvz_to_world(pu, pv, n, d) -> np.ndarray:
    """`shade.uvz_to_world`: Pu·a + Pv·b + N·c."""
    return pu * d[0] + pv * d[1] + n * d[2]


def o_texture(image: np.ndarray, uv: np.ndarray, wrap: bool) -> np.ndarray:
    """`sample_trilinear(tex, uv, 0)` with mipmaps off: bilinear in level 0 (wrap or clamp)."""
    return bilinear(image, np.asarray(uv, float)[None], wrap)[0]


def o_surface_z(f, uv, linear: bool = True) -> float:
    """`heightmodes.surface_z`."""
    return th.o_zs(f, float(uv[0]), float(uv[1]), linear)


def o_nearest_candidates(f, u: float, v: float) -> set[float]:
    """Heights `sample_nearest` may read at (u, v) in float32: the texel containing it and, within
    TEXEL_TIE of a texel edge, the neighbour across it."""
    x, y = u * f.cols, (1.0 - v) * f.rows
    cols = {math.floor(x - TEXEL_TIE), math.floor(x + TEXEL_TIE)}
    rows = {math.floor(y - TEXEL_TIE), math.floor(y + TEXEL_TIE)}
    return {
        f.scale * (f.h[th._idx(r, f.rows, f.wrap), th._idx(c, f.cols, f.wrap)] - f.mid)
        for r in rows
        for c in cols
    }


# ============================================================================ modes


@dataclass
class Ties:
    """The closest discrete decision of one sub-sample, as margin/threshold (< 1: a near-tie)."""

    ratio: float = math.inf
    reason: str = ""

    def note(self, reason: str, margin: float, threshold: float) -> None:
        if margin / threshold < self.ratio:
            self.ratio, self.reason = margin / threshold, reason


@dataclass
class Ctx:
    """Per-sub-sample state of `shade_kernel` after the hit (its lines 'f = q.face' … 'to_eye')."""

    d: Data
    cfg: ShadeConfig
    direction: np.ndarray
    p: np.ndarray
    geo: np.ndarray
    uv0: np.ndarray
    frame: tuple
    n_smooth: np.ndarray
    pu: np.ndarray
    pv: np.ndarray
    ties: Ties = field(default_factory=Ties)


@dataclass
class ModeOut:
    """What a mode hands to the lighting: the UV to shade with, the shaded point, the shading
    normal (None: the tangent-space normal map at uv through the pixel's frame), the shadow kind
    (0 none, 1 horizon map, 2 height-field march) and the possible shadow-ray start heights."""

    uv: np.ndarray
    point: np.ndarray
    normal: np.ndarray | None
    shadow_kind: int = 0
    hit_zs: list = field(default_factory=lambda: [0.0])
    base: np.ndarray | None = None  # the base point under the shaded point (None: point)


def o_mode_flat(c: Ctx) -> ModeOut:
    """FLAT: the hit's geometric normal `q.normal`, as it comes (not flipped)."""
    return ModeOut(c.uv0, c.p, c.geo)


def o_mode_smooth(c: Ctx) -> ModeOut:
    """SMOOTH: n_smooth = normalize(interpolated N)."""
    return ModeOut(c.uv0, c.p, c.n_smooth)


def o_mode_normal(c: Ctx) -> ModeOut:
    """NORMAL: the tangent-space normal map at uv0 (`use_normal_map`)."""
    return ModeOut(c.uv0, c.p, None)


def o_mode_normal_object(c: Ctx) -> ModeOut:
    """NORMAL_OBJECT: normalize(object-space normal map at uv0)."""
    return ModeOut(c.uv0, c.p, normalize(o_texture(c.d.object_map, c.uv0, bool(c.d.field.wrap))))


def o_mode_bump(c: Ctx) -> ModeOut:
    """BUMP: central differences of the bilinear z_s one texel either side (du = 1/W,
    dv = 1/H), normalize((Pu + z_u·N) × (Pv + z_v·N)), flipped to the side of N."""
    f, uv, n = c.d.field, c.uv0, c.n_smooth
    du, dv = float(np.float32(1.0 / f.cols)), float(np.float32(1.0 / f.rows))
    dzu = (o_surface_z(f, uv + [du, 0.0]) - o_surface_z(f, uv - [du, 0.0])) / (2.0 * du)
    dzv = (o_surface_z(f, uv + [0.0, dv]) - o_surface_z(f, uv - [0.0, dv])) / (2.0 * dv)
    bumped = np.cross(c.pu + n * dzu, c.pv + n * dzv)
    if bumped @ n < 0.0:
        bumped = -bumped
    return ModeOut(uv, c.p, normalize(bumped))


def o_mode_horizon(c: Ctx) -> ModeOut:
    """HORIZON: the normal map at uv0, horizon-map shadows (shadow_kind 1)."""
    return ModeOut(c.uv0, c.p, None, shadow_kind=1)


def o_mode_parallax(c: Ctx) -> ModeOut:
    """PARALLAX (`parallax_uv`, Kaneko) / PARALLAX_LIMITED (`parallax_limited_uv`,
    Welsh): uv0 + z_s(uv0)·view.xy (/ max(view.z, 1e-8) for Kaneko), view = the uvz image of the
    unit vector to the eye; the point stays on the base surface."""
    view = o_world_to_uvz(c.pu, c.pv, c.n_smooth, -c.direction)
    z = o_surface_z(c.d.field, c.uv0)
    if c.cfg.mode == MODE.PARALLAX_LIMITED:
        return ModeOut(c.uv0 + view[:2] * z, c.p, None)
    return ModeOut(c.uv0 + view[:2] * (z / max(view[2], 1e-8)), c.p, None)


def o_mode_search(c: Ctx) -> ModeOut:
    """STEEP_PARALLAX … DISPLACEMENT_RAYCAST: dir_uvz = the uvz image of the view ray,
    searched from uv0 by the test_heightmodes oracle of the mode; uv = hit.uv, point = p +
    uvz_to_world(dir_uvz·hit.t), hit_z = max(hit.z, z_s(uv)) (`o_search_hit_z`); shadow_kind 2
    unless shadows are off."""
    f, cfg = c.d.field, c.cfg
    mode = ShadingMode(cfg.mode)
    ray = o_world_to_uvz(c.pu, c.pv, c.n_smooth, c.direction)
    u0, v0 = float(c.uv0[0]), float(c.uv0[1])
    if ray[2] > -1e-8:  # MIN_NORMAL_COMPONENT: not going into the surface → `_no_hit`
        hit = (0, u0, v0, 0.0, 0.0, 0, math.inf)
    elif mode == MODE.STEEP_PARALLAX:
        hit = th.o_steep(f, u0, v0, ray, cfg.steps_min, cfg.steps_max)
    elif mode == MODE.POM:
        hit = th.o_pom(f, u0, v0, ray, cfg.steps_min, cfg.steps_max)
    elif mode == MODE.RELIEF:
        hit = th.o_relief(f, u0, v0, ray, cfg.relief_linear, cfg.relief_binary)
    elif cfg.interpolation == "linear":
        hit = th.o_raycast_linear(f, u0, v0, ray, cfg.raycast_max_steps)
    else:
        hit = th.o_raycast_columns(f, u0, v0, ray, cfg.raycast_max_steps)
    _found, u, v, z, t, _steps, margin = hit
    c.ties.note(f"{mode.value} step", margin, Z_TIE * f.scale)
    uv = np.array([u, v])
    point = c.p + o_uvz_to_world(c.pu, c.pv, c.n_smooth, ray * t)
    return ModeOut(
        uv,
        point,
        None,
        shadow_kind=0 if _shadows(cfg) == "none" else 2,
        hit_zs=o_search_hit_z(c, uv, z),
        base=point - c.n_smooth * z,
    )


MODES = {
    MODE.FLAT: o_mode_flat,
    MODE.SMOOTH: o_mode_smooth,
    MODE.NORMAL: o_mode_normal,
    MODE.NORMAL_OBJECT: o_mode_normal_object,
    MODE.BUMP: o_mode_bump,
    MODE.HORIZON: o_mode_horizon,
    MODE.PARALLAX: o_mode_parallax,
    MODE.PARALLAX_LIMITED: o_mode_parallax,
    MODE.STEEP_PARALLAX: o_mode_search,
    MODE.POM: o_mode_search,
    MODE.RELIEF: o_mode_search,
    MODE.DISPLACEMENT_RAYCAST: o_mode_search,
}


def o_search_hit_z(c: Ctx, uv: np.ndarray, z: float) -> list[float]:
    """The shadow-ray start `hit_z = max(hit.z, surface_z(uv, linear))` (linear = 0 only for the
    piecewise-constant ray cast). With nearest-texel heights, uv within TEXEL_TIE of a texel edge
    (every side-wall hit of the column DDA) may read either column: all the possible values."""
    f = c.d.field
    if c.cfg.mode == MODE.DISPLACEMENT_RAYCAST and c.cfg.interpolation == "constant":
        return sorted({max(z, zc) for zc in o_nearest_candidates(f, float(uv[0]), float(uv[1]))})
    return [max(z, o_surface_z(f, uv))]


def o_shadow_nearest_ambiguous(f, uv, z, light, steps, softness, hard: bool) -> bool:
    """Nearest-texel shadows (`shadow_hard`/`shadow_soft` with linear = 0): would reading the
    neighbouring texel at a light-ray sample within TEXEL_TIE of a texel edge change the result?
    Same samples as the kernel: t_i = i·t_exit/(steps + 1), i = 1..steps."""
    if light[2] <= 1e-8:
        return False
    n = steps + 1
    dt = max(f.z_top - z, 0.0) / light[2] / n
    bias = 1e-3 * f.scale
    shadow_lo = shadow_hi = False  # certainly / possibly shadowed so far
    worst_lo = worst_hi = 0.0
    for i in range(1, steps + 1):
        t = i * dt
        zr = z + t * light[2]
        zs = o_nearest_candidates(f, uv[0] + t * light[0], uv[1] + t * light[1])
        if hard and not shadow_lo:
            below = [zr < s - bias for s in zs]
            shadow_lo, shadow_hi = shadow_lo or all(below), shadow_hi or any(below)
        w = 1.0 - i / n
        worst_lo = max(worst_lo, (min(zs) - zr) / f.scale * w)
        worst_hi = max(worst_hi, (max(zs) - zr) / f.scale * w)
    if hard:
        return shadow_lo != shadow_hi
    return abs(_soft(worst_hi, softness) - _soft(worst_lo, softness)) > TOL / 10


def _soft(worst: float, softness: float) -> float:
    return 1.0 - min(max(worst * softness, 0.0), 1.0)


# ============================================================================ lighting


def o_light_direction(light: Light, p: np.ndarray) -> np.ndarray:
    """`light_direction`: towards the point light, or the (normalised) directional vector."""
    if light.position is not None:
        return normalize(f32(light.position) - p)
    d = np.asarray(light.direction, float)
    return normalize(f32(d / np.linalg.norm(d)))


def o_blinn_phong(n, to_eye, to_light, vis, light_color, albedo, specular, shininess, ties: Ties):
    """`blinn_phong`: (albedo·(n·l) + specular·max(n·h, 0)^shininess)·colour·visibility, zero when
    n·l ≤ 0 or visibility ≤ 0 (the specular term jumps there: a near-tie)."""
    ndl = float(n @ to_light)
    if vis > 0.0:
        ties.note("n·l of the shading normal", abs(ndl), DOT_TIE)
    if ndl <= 0.0 or vis <= 0.0:
        return np.zeros(3)
    h = normalize(to_eye + to_light)
    spec = specular * max(float(n @ h), 0.0) ** shininess
    return light_color * (albedo * ndl + spec) * vis


def o_visibility(c: Ctx, to_light, shadow_kind: int, uv, hit_z: float) -> float:
    """The light loop's visibility: 0 below the base surface (N·l ≤ 0); horizon map (kind 1);
    height-field march, hard or soft (kind 2); else 1."""
    f, cfg = c.d.field, c.cfg
    nl = float(c.n_smooth @ to_light)
    c.ties.note("N·l of the base surface", abs(nl), DOT_TIE)
    if nl <= 0.0:
        return 0.0
    if shadow_kind == 1:
        lv = o_world_to_uvz(c.pu, c.pv, c.n_smooth, to_light)
        vis, margin = th.o_horizon(
            c.d.horizon, float(uv[0]), float(uv[1]), lv, f.wrap, cfg.horizon_soft, False
        )
        c.ties.note("horizon angle", margin, ANGLE_TIE)
        return vis
    if shadow_kind == 2:
        lv = o_world_to_uvz(c.pu, c.pv, c.n_smooth, to_light)
        linear = cfg.interpolation == "linear"  # params.linear_heights, whatever the mode
        hard, soft, margin = th.o_shadow(
            f,
            float(uv[0]),
            float(uv[1]),
            hit_z,
            lv,
            cfg.shadow_steps,
            float(np.float32(cfg.softness)),
            linear,
        )
        is_hard = _shadows(cfg) == "hard"
        if is_hard:
            c.ties.note("shadow step", margin, Z_TIE * f.scale)
        if not linear and o_shadow_nearest_ambiguous(
            f, uv, hit_z, lv, cfg.shadow_steps, cfg.softness, is_hard
        ):
            c.ties.note("shadow texel edge", 0.0, 1.0)
        return hard if is_hard else soft
    return 1.0


def o_macro_visibility(c: Ctx, base: np.ndarray, to_light: np.ndarray, light: Light) -> float:
    """`macro_visibility`: 0 where the ray from base + N·(max(z_top, 0) + offset) towards the
    light meets the low mesh before it (offset = 1e-5 × the mesh's diagonal), else 1."""
    f = c.d.field
    z_top = float(np.float32(f.scale * (1.0 - f.mid)))
    origin = base + c.n_smooth * (max(z_top, 0.0) + c.d.macro_offset)
    max_t = np.inf if light.position is None else float(np.linalg.norm(f32(light.position) - origin))
    hit, tie = o_any_hits(origin[None], to_light[None], np.array([max_t]), c.d.tri_p)
    c.ties.note("macro shadow ray at a mesh edge", float(tie[0]), 1.0)
    return 0.0 if hit[0] else 1.0


def _shadows(cfg: ShadeConfig) -> str:
    if cfg.shadows == "auto":
        return "hard" if cfg.mode == MODE.DISPLACEMENT_RAYCAST else "none"
    return cfg.shadows


@dataclass
class Sample:
    """One sub-sample's contribution: colour and AOVs (hit = False: background only)."""

    color: np.ndarray
    hit: bool = False
    depth: float = 0.0
    normal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    uv: np.ndarray = field(default_factory=lambda: np.zeros(2))
    vis: float = 0.0


def o_albedo(d: Data, cfg: ShadeConfig, uv) -> np.ndarray:
    """The albedo texture at uv (bilinear, level 0), or the constant `ShadeConfig.albedo`."""
    if d.albedo is None:
        return f32(cfg.albedo)
    return o_texture(d.albedo, uv, bool(d.field.wrap))


def o_shade(c: Ctx, lights, eye: np.ndarray) -> list[Sample]:
    """`shade_kernel` from 'uv = uv0' to the end of the sub-sample loop: the mode (`MODES`), the
    normal map, the albedo, ambient + Σ Blinn-Phong over the lights, depth = |point − ray origin|
    (`eye` is the ray's origin: the film point for orthographic cameras). A list
    of every possible outcome (one, except for the ambiguous shadow start of `o_search_hit_z`)."""
    d, cfg = c.d, c.cfg
    m = MODES[ShadingMode(cfg.mode)](c)
    if _shadows(cfg) == "horizon" and cfg.mode not in (MODE.FLAT, MODE.SMOOTH):
        m.shadow_kind = 1  # the horizon map at the uv the mode shades
    normal = m.normal
    if normal is None:
        normal = o_tangent_to_world(c.frame, o_texture(d.normal_map, m.uv, bool(d.field.wrap)))
    albedo = o_albedo(d, cfg, m.uv)
    to_eye = -c.direction
    out = []
    for hit_z in m.hit_zs:
        color = albedo * f32(cfg.ambient)
        first_vis = 1.0
        for k, light in enumerate(lights):
            to_light = o_light_direction(light, m.point)
            vis = o_visibility(c, to_light, m.shadow_kind, m.uv, hit_z)
            if cfg.macro_shadows and vis > 0.0:
                vis *= o_macro_visibility(c, m.point if m.base is None else m.base, to_light, light)
            if k == 0:
                first_vis = vis
            color = color + o_blinn_phong(
                normal, to_eye, to_light, vis, f32(light.color), albedo, cfg.specular, cfg.shininess, c.ties
            )
        out.append(Sample(color, True, float(np.linalg.norm(m.point - eye)), normal, m.uv, first_vis))
    return out


def o_shade_kernel(case: Case):
    """All sub-samples of `shade_kernel`: (list per sub-sample of its possible Samples, Ties)."""
    d, cfg = data(case.scene), case.config
    cam = o_camera(case.camera)
    _y, _x, px, py = o_sample_points(cam)
    origin, direction = o_camera_rays(cam, px, py)
    hits = o_closest_hits(origin, direction, d.tri_p)
    background = f32(cfg.background)
    samples, ties = [], []
    for r in range(len(px)):
        tie = Ties()
        tie.note("camera ray at a triangle edge", hits.margin[r], BARY_TIE)
        if not hits.hit[r]:
            samples.append([Sample(background)])
            ties.append(tie)
            continue
        f, b0, b1 = hits.face[r], hits.b0[r], hits.b1[r]
        w = np.array([b0, b1, 1.0 - b0 - b1])
        frame = o_interpolate_frame(d.tri_n[f], d.tri_t[f], b0, b1)
        c = Ctx(
            d=d,
            cfg=cfg,
            direction=direction[r],
            p=origin[r] + direction[r] * hits.t[r],
            geo=hits.geo[r],
            uv0=w @ d.tri_uv[f],
            frame=frame,
            n_smooth=normalize(frame[2]),
            pu=d.pu[f],
            pv=d.pv[f],
            ties=tie,
        )
        samples.append(o_shade(c, case.lights, origin[r]))
        ties.append(tie)
    return samples, ties


def o_ground_truth_kernel(case: Case):
    """`ground_truth_kernel`: camera rays against the micro-mesh; uv interpolated; the
    normal map at uv through the low mesh's frame at the base point with that uv in the micro
    face's base face (`o_base_frame`), or without a map normalize(smooth normals) interpolated;
    geometric normal flipped towards the ray; per light: 0 if geo·l ≤ 0, else 0 if
    an any-hit ray from p + geo·offset towards the light (up to the point light) meets the mesh;
    Blinn-Phong with the smooth normal. Depth = the ray's t."""
    d, cfg, mm = data(case.scene), case.config, micro(case.scene)
    cam = o_camera(case.camera)
    _y, _x, px, py = o_sample_points(cam)
    origin, direction = o_camera_rays(cam, px, py)
    hits = o_closest_hits(origin, direction, mm["tri_p"])
    w = np.stack([hits.b0, hits.b1, 1.0 - hits.b0 - hits.b1], axis=-1)[..., None]
    p = origin + direction * hits.t[:, None]
    uv = (mm["tri_uv"][hits.face] * w).sum(axis=1)
    if d.normal_map is None:
        normal = (mm["tri_n"][hits.face] * w).sum(axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    else:
        normal = np.zeros_like(p)
        for r in np.flatnonzero(hits.hit):
            frame = o_base_frame(d, mm["base_face"][hits.face[r]], uv[r])
            normal[r] = o_tangent_to_world(frame, o_texture(d.normal_map, uv[r], bool(d.field.wrap)))
    geo = np.where((hits.geo * direction).sum(axis=1, keepdims=True) > 0.0, -hits.geo, hits.geo)
    rays = np.flatnonzero(hits.hit)
    per_light = []
    for light in case.lights:
        to_light = np.array([o_light_direction(light, p[r]) for r in rays]).reshape(-1, 3)
        if light.position is not None:
            max_t = np.linalg.norm(f32(light.position) - p[rays], axis=1)
        else:
            max_t = np.full(len(rays), 1e30)
        blocked, margin = o_any_hits(p[rays] + geo[rays] * mm["offset"], to_light, max_t, mm["tri_p"])
        per_light.append((to_light, blocked, margin))
    background = f32(cfg.background)
    samples, ties = [], []
    slot = {r: i for i, r in enumerate(rays)}
    for r in range(len(px)):
        tie = Ties()
        tie.note("camera ray at a micro-triangle edge", hits.margin[r], BARY_TIE)
        ties.append(tie)
        if not hits.hit[r]:
            samples.append([Sample(background)])
            continue
        i = slot[r]
        albedo = o_albedo(d, cfg, uv[r])
        color = albedo * f32(cfg.ambient)
        first_vis = 1.0
        for k, (light, (to_light, blocked, margin)) in enumerate(zip(case.lights, per_light, strict=True)):
            gl = float(geo[r] @ to_light[i])
            tie.note("geo·l", abs(gl), DOT_TIE)
            vis = 0.0
            if gl > 0.0:
                tie.note("shadow ray at a micro-triangle edge", margin[i], 1.0)
                vis = 0.0 if blocked[i] else 1.0
            if k == 0:
                first_vis = vis
            color = color + o_blinn_phong(
                normal[r],
                -direction[r],
                to_light[i],
                vis,
                f32(light.color),
                albedo,
                cfg.specular,
                cfg.shininess,
                tie,
            )
        samples.append([Sample(color, True, float(hits.t[r]), normal[r], uv[r], first_vis)])
    return samples, ties


# ============================================================================ images


@dataclass
class OracleImage:
    """Per pixel: every possible (colour, depth, normal, uv, shadow), and the near-tie ratio."""

    alternatives: list  # [H·W] lists of tuples of arrays
    tie_ratio: np.ndarray  # (H, W), min over the pixel's sub-samples
    tie_reason: np.ndarray  # (H, W) str
    width: int
    height: int


def o_resolve(samples: list[Sample]) -> tuple:
    """The kernel's epilogue: colour = Σ/n² (background for misses); depth, uv, shadow averaged
    over the hits and the normal normalised from the sum; inf, 0, 0, 0 without a hit."""
    nn = len(samples)
    color = sum((s.color for s in samples), np.zeros(3)) / nn
    hit = [s for s in samples if s.hit]
    if not hit:
        return color, np.inf, np.zeros(3), np.zeros(2), 0.0
    k = len(hit)
    return (
        color,
        sum(s.depth for s in hit) / k,
        normalize(sum((s.normal for s in hit), np.zeros(3))),
        sum((s.uv for s in hit), np.zeros(2)) / k,
        sum(s.vis for s in hit) / k,
    )


@functools.cache
def oracle(name: str) -> OracleImage:
    case = CASE_BY_NAME[name]
    if case.config.mode == MODE.GROUND_TRUTH:
        samples, ties = o_ground_truth_kernel(case)
    else:
        samples, ties = o_shade_kernel(case)
    cam = case.camera
    nn = cam.samples**2
    alternatives, ratio, reason = [], [], []
    for i in range(cam.width * cam.height):
        subs = samples[i * nn : (i + 1) * nn]
        combos = [[]]
        for options in subs:  # every combination of the sub-samples' possible outcomes
            combos = [c + [o] for c in combos for o in options][:64]
        alternatives.append([o_resolve(c) for c in combos])
        worst = min(ties[i * nn : (i + 1) * nn], key=lambda t: t.ratio)
        ratio.append(worst.ratio)
        reason.append(worst.reason)
    shape = (cam.height, cam.width)
    return OracleImage(
        alternatives, np.reshape(ratio, shape), np.reshape(reason, shape), cam.width, cam.height
    )


# ============================================================================ renders, comparison


@functools.cache
def renderer(scene_name: str, device: str) -> Renderer:
    s = scene(scene_name)
    return Renderer(s.mesh, s.maps, device=device, micro_subdivision=MICRO_SUBDIVISION)


def render(case: Case, device: str):
    return renderer(case.scene, device).render(
        case.camera, list(case.lights), replace(case.config, device=device)
    )


AOVS = ("color", "depth", "normal", "uv", "shadow")


def pixel_errors(img, orc: OracleImage) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel: the largest error over all AOVs against the best-matching oracle alternative
    (H, W); that alternative's error per AOV (H, W, 5); whether the oracle had > 1 alternative."""
    got = [img.color, img.depth, img.normal, img.uv, img.shadow]
    err = np.zeros((orc.height, orc.width, len(AOVS)))
    ambiguous = np.zeros((orc.height, orc.width), bool)
    for i, alts in enumerate(orc.alternatives):
        y, x = divmod(i, orc.width)
        best = None
        for alt in alts:
            e = []
            for g, want in zip(got, alt, strict=True):
                g = np.asarray(g[y, x], np.float64)
                if not np.all(np.isfinite(want)) or not np.all(np.isfinite(g)):
                    e.append(0.0 if np.array_equal(np.isfinite(g), np.isfinite(want)) else np.inf)
                else:
                    e.append(float(np.max(np.abs(g - want))))
            if best is None or max(e) < max(best):
                best = e
        err[y, x] = best
        ambiguous[y, x] = (
            len({tuple(np.round(np.concatenate([np.ravel(a) for a in alt]), 6)) for alt in alts}) > 1
        )
    return err.max(axis=-1), err, ambiguous


def compare(case: Case, device: str) -> dict:
    img = render(case, device)
    orc = oracle(case.name)
    worst, per_aov, ambiguous = pixel_errors(img, orc)
    ok = worst <= TOL
    tie = orc.tie_ratio < 1.0
    return {
        "ok": ok,
        "tie": tie,
        "ambiguous": ambiguous,
        "per_aov_max": {a: float(per_aov[..., k][ok].max(initial=0.0)) for k, a in enumerate(AOVS)},
        "bad_reasons": sorted(set(orc.tie_reason[~ok & tie])),
        "unexplained": np.argwhere(~ok & ~tie),
        "worst": worst,
        "hit_fraction": float(np.isfinite(img.depth).mean()),
        "shadow_mean": float(img.shadow[np.isfinite(img.depth)].mean()),
    }


@pytest.mark.parametrize("scene_name", ["plane", "bent", "mirror", "bricks"])
def test_oracle_inputs_match_renderer_inputs(scene_name):
    """The oracle derives ∂P/∂u, ∂P/∂v and the micro-mesh itself; they must be what the renderer
    uploads (`shade.surface_derivatives`, `Renderer.micro_mesh`)."""
    s, d = scene(scene_name), data(scene_name)
    pu, pv = surface_derivatives(s.mesh)
    np.testing.assert_allclose(d.pu, pu, atol=1e-6)
    np.testing.assert_allclose(d.pv, pv, atol=1e-6)
    m = renderer(scene_name, "cpu").micro_mesh()
    np.testing.assert_allclose(micro(scene_name)["tri_p"], m["mesh"].corner_positions(), atol=1e-6)
    np.testing.assert_allclose(micro(scene_name)["tri_n"], m["mesh"].corner_normals, atol=1e-6)
    np.testing.assert_array_equal(micro(scene_name)["base_face"], m["mesh"].face_polygons)
    assert micro(scene_name)["offset"] == pytest.approx(m["offset"], rel=1e-6)


@pytest.mark.parametrize("name", [c.name for c in CASES])
def test_renderer_matches_oracle(device, name):
    case = CASE_BY_NAME[name]
    r = compare(case, device)
    ok, tie = r["ok"], r["tie"]
    assert r["hit_fraction"] > 0.6, "the scene should fill most of the image"
    assert ok.mean() >= MATCH_FRACTION, f"{name}: only {ok.mean():.2%} of pixels agree: {r}"
    assert len(r["unexplained"]) == 0, (
        f"{name}: pixels disagree away from any near-tie at (y, x) {r['unexplained'][:10].tolist()}, "
        f"errors {r['worst'][~ok & ~tie][:10]}"
    )


def test_shadowed_cases_have_both_outcomes():
    """The shadow cases are only meaningful if the scene really has lit and shadowed pixels."""
    for name in ("horizon", "steep_parallax_hard", "pom_hard", "raycast_linear", "raycast_constant"):
        r = compare(CASE_BY_NAME[name], "cpu")
        assert 0.05 < r["shadow_mean"] < 0.95, (name, r["shadow_mean"])
    gt = compare(CASE_BY_NAME["ground_truth"], "cpu")
    assert 0.05 < gt["shadow_mean"] < 0.95, gt["shadow_mean"]
