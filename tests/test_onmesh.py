"""The ``mesh`` base of the height-field searches and shadows (`warpbump.kernels.onmesh`).

* `shell_point` inverts the bake's height convention x = P(b) + d·n̂(b): points made by that
  forward map in float64 come back with their uv and height.
* On a flat base the mesh base samples what the tangent-plane methods sample (those are checked
  against a NumPy oracle in test_shade_oracle.py), so both render the same picture.
* On a curved, seamed subject — a bumpy sphere baked onto an xatlas-unwrapped icosphere — every
  mode is compared with a render of the HIGH MESH ITSELF (`shading.reference`): the shadowing
  modes must be at least as close as normal mapping, pom/relief/raycast ≥ 3 dB closer, with
  false shadows ≤ 0.1 % of pixels (`compare`'s count, which leaves out the reference's own
  terminator band) and no search ending off the charts; the tangent-plane base
  fails those bounds on the same subject (so the subject shows what the mesh base fixes).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
import warp as wp
from subjects import hit_points

import warpbump as wb
from warpbump.geometry import procedural
from warpbump.geometry.atlas import ensure_uvs
from warpbump.geometry.mesh import Mesh
from warpbump.kernels import onmesh
from warpbump.shading.compare import compare
from warpbump.shading.reference import MeshRender

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _shell_point_kernel(
    surf: onmesh.Surface,
    x: wp.array(dtype=wp.vec3),
    max_dist: float,
    uv: wp.array(dtype=wp.vec2),
    d: wp.array(dtype=float),
    face: wp.array(dtype=int),
):
    i = wp.tid()
    sp = onmesh.shell_point(surf, x[i], max_dist)
    uv[i] = sp.uv
    d[i] = sp.d
    face[i] = sp.face


def _surface(mesh: Mesh):
    """An `onmesh.Surface` of `mesh` on the CPU (the arrays the renderer builds), kept alive."""
    from warpbump.shading.renderer import Renderer

    maps = wb.SurfaceMaps(np.zeros((4, 4), np.float32), 0.1)
    r = Renderer(mesh, maps, device="cpu")
    return r, r._surface


def test_shell_point_inverts_the_height_convention():
    """Random points P(b) + d·n̂(b) inside the faces of a UV sphere (corner normals 11° apart)
    come back with uv(b) and d: the NumPy float64 forward map is the truth."""
    low = procedural.uv_sphere(1.0, 16, 32)
    _renderer, surf = _surface(low)
    rng = np.random.default_rng(7)
    n = 2000
    f = rng.integers(0, low.n_faces, n)
    b = rng.dirichlet([4, 4, 4], n)
    b = b[b.min(axis=1) > 0.1][:500]  # inside the face: the nearest face is the one made from
    f = f[: len(b)]
    d = rng.uniform(-0.03, 0.03, len(b))
    p = np.einsum("pk,pkc->pc", b, low.positions[low.faces[f]])
    nrm = np.einsum("pk,pkc->pc", b, low.shading_normals()[f])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    x = p + d[:, None] * nrm
    want_uv = np.einsum("pk,pkc->pc", b, low.corner_uvs[f])
    out = [wp.empty(len(b), dtype=t, device="cpu") for t in (wp.vec2, float, int)]
    xs = wp.array(x.astype(np.float32), dtype=wp.vec3, device="cpu")
    wp.launch(_shell_point_kernel, dim=len(b), inputs=[surf, xs, 0.5], outputs=out, device="cpu")
    uv, got_d, face = (a.numpy() for a in out)
    assert (face == f).mean() > 0.99
    same = face == f
    assert np.abs(got_d[same] - d[same]).max() < 2e-5
    assert np.abs(uv[same] - want_uv[same]).max() < 2e-5
    # the closest point alone (no refinement) is off by the normal's tilt: the refinement matters
    tilt = np.abs(np.einsum("pc,pc->p", x - p, nrm) - d)  # 0: d is the projection along n̂ …
    assert tilt.max() < 1e-12  # … which is what the forward map says


def test_far_points_are_not_found():
    low = procedural.uv_sphere(1.0, 8, 16)
    _renderer, surf = _surface(low)
    xs = wp.array(np.array([[0.0, 0.0, 3.0]], np.float32), dtype=wp.vec3, device="cpu")
    out = [wp.empty(1, dtype=t, device="cpu") for t in (wp.vec2, float, int)]
    wp.launch(_shell_point_kernel, dim=1, inputs=[surf, xs, 0.5], outputs=out, device="cpu")
    assert out[2].numpy()[0] == -1 and out[1].numpy()[0] == pytest.approx(0.5)


# ------------------------------------------------------------------ flat base: same as the plane


@pytest.fixture(scope="module")
def plane_renderer():
    from warpbump.baking.height_normals import demo_height_field

    res = 64
    maps = wb.SurfaceMaps.from_height(demo_height_field(res), 0.08, 2.0 / res, mid_level=1.0)
    return wb.Renderer(procedural.plane(2.0, 1), maps, device="cpu"), res


@pytest.mark.parametrize("mode", ["steep_parallax", "pom", "relief", "displacement_raycast"])
@pytest.mark.parametrize("shadows", ["hard", "soft"])
def test_mesh_base_on_a_plane_is_the_tangent_plane_method(plane_renderer, mode, shadows):
    """Away from the plane's borders (where a tiling map and an ending mesh differ) the two bases
    give the same colours and UVs, up to float32 decisions on a handful of pixels."""
    renderer, res = plane_renderer
    cam = wb.Camera(position=(0.0, -1.2, 1.0), target=(0.0, 0.0, 0.0), fov=30, width=64, height=48)
    lights = [wb.Light(direction=(0.6, -0.5, 0.35))]
    cfg = wb.ShadeConfig(mode=mode, shadows=shadows, mipmaps=False)
    plane = renderer.render(cam, lights, dataclasses.replace(cfg, base="plane"))
    mesh = renderer.render(cam, lights, dataclasses.replace(cfg, base="mesh"))
    inner = plane.hit & np.all((plane.uv > 0.15) & (plane.uv < 0.85), axis=-1)
    assert inner.sum() > 1000
    close = np.abs(mesh.color - plane.color).max(axis=-1)[inner] < 1e-3
    assert close.mean() > 0.99
    duv = np.abs(mesh.uv - plane.uv).max(axis=-1)[inner] * res
    assert np.median(duv) < 1e-3


# ------------------------------------------------------------------ curved, seamed: the high mesh


@pytest.fixture(scope="module")
def bumpy_sphere_subject():
    """A bumpy sphere (0.05 bumps, 10 per radian) baked at 256² onto an xatlas atlas of a
    1,280-triangle icosphere; the renderer of its maps and the renderer of the high mesh."""
    res = 256
    high = procedural.bumpy_sphere(128, 256, amplitude=0.05, frequency=10)
    ico = trimesh.creation.icosphere(3)
    low, _ = ensure_uvs(
        Mesh(np.asarray(ico.vertices, float), np.asarray(ico.faces)), auto_uv=True, resolution=res
    )
    config = wb.BakeConfig(
        size=res, samples=2, front=0.11, rear=0.11, maps=(*wb.BakeConfig().maps, "horizon"), device="cpu"
    )
    maps = wb.bake(high, low, config)
    return (
        wb.Renderer(low, wb.SurfaceMaps.from_mapset(maps), device="cpu"),
        MeshRender(high, device="cpu"),
        maps,
    )


LIGHT = (1.0, -0.25, 0.15)  # the terminator runs across the visible half


def _view(elevation: float) -> wb.Camera:
    e = np.radians(elevation)
    return wb.Camera(position=(0.0, -3.2 * np.cos(e), 3.2 * np.sin(e)), fov=40, width=160, height=120)


@pytest.fixture(scope="module")
def curved_metrics(bumpy_sphere_subject):
    renderer, high, maps = bumpy_sphere_subject
    chart = maps.coverage > 0
    lights = [wb.Light(direction=LIGHT)]
    out = {}
    for elevation in (60, 15):
        cam = _view(elevation)
        truth = high.render(cam, lights, wb.ShadeConfig())
        for base in ("mesh", "plane"):
            for mode in ("normal", "horizon", "steep_parallax", "pom", "relief", "displacement_raycast"):
                cfg = wb.ShadeConfig(mode=mode, base=base, shadows="none" if mode == "normal" else "hard")
                img = renderer.render(cam, lights, cfg)
                out[elevation, base, mode] = compare(img, truth, (256, 256), light=LIGHT, chart=chart)
            cfg = wb.ShadeConfig(mode="pom", base=base, shadows="horizon")
            img = renderer.render(cam, lights, cfg)
            out[elevation, base, "pom_horizon"] = compare(img, truth, (256, 256), light=LIGHT, chart=chart)
    return out


@pytest.mark.parametrize("elevation", [60, 15])
def test_searches_on_the_mesh_beat_normal_mapping_against_the_high_mesh(curved_metrics, elevation):
    m = {
        mode: curved_metrics[elevation, "mesh", mode]
        for mode in ("normal", "steep_parallax", "pom", "relief", "displacement_raycast")
    }
    normal = m["normal"]["psnr_db"]
    assert m["steep_parallax"]["psnr_db"] >= normal
    for mode in ("pom", "relief", "displacement_raycast"):
        assert m[mode]["psnr_db"] >= normal + 3.0, (mode, m[mode]["psnr_db"], normal)
    for mode in ("steep_parallax", "pom", "relief", "displacement_raycast"):
        assert m[mode]["false_shadows"] <= 0.001, (mode, m[mode]["false_shadows"])
        assert m[mode]["off_chart"] == 0.0, mode


@pytest.mark.parametrize("elevation", [60, 15])
def test_the_tangent_plane_fails_on_the_same_subject(curved_metrics, elevation):
    """What the mesh base fixes, seen on this subject: false shadows near the terminator and
    searches that end on no chart."""
    pom = curved_metrics[elevation, "plane", "pom"]
    assert pom["false_shadows"] > 0.01
    assert pom["off_chart"] > 0.001
    assert pom["psnr_db"] < curved_metrics[elevation, "mesh", "pom"]["psnr_db"] - 3.0


@pytest.mark.parametrize("elevation", [60, 15])
def test_horizon_maps_on_the_mesh_beat_normal_mapping(curved_metrics, elevation):
    """The bake's horizon map is measured on the low mesh (signed: the sphere falls away from
    each tangent plane) and read with signed angles: horizon mode is closer to the high mesh
    than normal mapping, with fewer false shadows; read at POM's hit (``--shadows horizon``) its
    false shadows drop further. The textbook reading (plane base: every light below the tangent
    plane is dark) keeps normal mapping's false shadows near the terminator."""
    m = {key[2]: v for key, v in curved_metrics.items() if key[:2] == (elevation, "mesh")}
    plane = curved_metrics[elevation, "plane", "horizon"]
    assert m["horizon"]["psnr_db"] >= m["normal"]["psnr_db"] + 2.0, (m["horizon"], m["normal"])
    assert m["horizon"]["false_shadows"] < 0.5 * m["normal"]["false_shadows"]
    assert m["pom_horizon"]["false_shadows"] < 0.5 * m["horizon"]["false_shadows"]
    assert m["pom_horizon"]["psnr_db"] >= m["normal"]["psnr_db"] + 3.0
    assert plane["false_shadows"] > 2.0 * m["horizon"]["false_shadows"]


def test_the_walk_and_the_bvh_find_the_same_surface_point():
    """`shell_point_near` (a walk over neighbouring faces from a hint) and `shell_point` (the BVH's
    closest face, then the walk) agree on random points of the shell around an xatlas-unwrapped
    icosphere — seams included, where the walk crosses into another chart — and both invert
    the height convention: |x − (P(b) + d·n̂(b))| stays at float32 round-off."""
    from warpbump.geometry.surface import face_neighbors

    ico = trimesh.creation.icosphere(3)
    low, _ = ensure_uvs(
        Mesh(np.asarray(ico.vertices, float), np.asarray(ico.faces)), auto_uv=True, resolution=128
    )
    neighbors = face_neighbors(low)
    assert (neighbors >= 0).all()  # closed, although xatlas split its vertices at the seams
    rows = np.repeat(np.arange(low.n_faces), 3)
    assert (neighbors[neighbors.reshape(-1)] == rows[:, None]).any(axis=1).all()  # symmetric
    _renderer, surf = _surface(low)
    rng = np.random.default_rng(3)
    n = 3000
    d = rng.normal(size=(n, 3))
    x = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.95, 1.05, n)[:, None]
    centres = low.corner_positions().mean(axis=1)
    nearest = np.argmin(((x[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
    hint = neighbors[nearest, rng.integers(0, 3, n)]  # a face next to the right one
    out = [wp.empty(n, dtype=t, device="cpu") for t in (wp.vec3, wp.vec3, float, float)]
    wp.launch(
        _walk_kernel,
        dim=n,
        inputs=[surf, wp.array(x.astype(np.float32), dtype=wp.vec3, device="cpu"), wp.array(hint, dtype=int)],
        outputs=out,
        device="cpu",
    )
    a, b, res_a, res_b = (o.numpy() for o in out)  # (face, d, seam-free uv key), residuals
    assert (a[:, 0] == b[:, 0]).mean() > 0.999
    assert np.abs(a[:, 1] - b[:, 1]).max() < 1e-5
    assert res_a.max() < 2e-5 and res_b.max() < 2e-5


@wp.kernel
def _walk_kernel(
    surf: onmesh.Surface,
    x: wp.array(dtype=wp.vec3),
    hint: wp.array(dtype=int),
    a: wp.array(dtype=wp.vec3),
    b: wp.array(dtype=wp.vec3),
    res_a: wp.array(dtype=float),
    res_b: wp.array(dtype=float),
):
    i = wp.tid()
    pa = onmesh.shell_point(surf, x[i], 0.5)
    pb = onmesh.shell_point_near(surf, x[i], 0.5, hint[i])
    a[i] = wp.vec3(float(pa.face), pa.d, 0.0)
    b[i] = wp.vec3(float(pb.face), pb.d, 0.0)
    base_a = wp.mesh_eval_position(surf.mesh, pa.face, pa.bary[0], pa.bary[1])
    base_b = wp.mesh_eval_position(surf.mesh, pb.face, pb.bary[0], pb.bary[1])
    res_a[i] = wp.length(x[i] - base_a - pa.normal * pa.d)
    res_b[i] = wp.length(x[i] - base_b - pb.normal * pb.d)


def test_mesh_horizon_of_a_smooth_sphere_is_its_curvature():
    """A smooth sphere (R = 1) baked onto a UV sphere: the horizon of a sphere is the elevation of
    the walk's first sample, a point at arc angle α ≈ atan(s/R) seen at −α/2 below the tangent
    plane, s = half a texel step (|Pu·cos φ/W + Pv·sin φ/H| / 2 of the texel's face). A walk on
    the flat tangent plane would say 0 everywhere; one that read the bake's heights (over the
    faces) between texel centres scattered by 0.04 rad at the low edges, where bilinear reads
    round off the faces' kink: the walk reads heights over the smooth base."""
    from warpbump.baking.horizon import mesh_horizon_map
    from warpbump.geometry.atlas import rasterize_texels
    from warpbump.geometry.surface import surface_derivatives

    res = 64
    low = procedural.uv_sphere(1.0, 24, 48)
    high = procedural.uv_sphere(1.0, 192, 384)
    maps = wb.bake(high, low, wb.BakeConfig(size=res, front=0.05, rear=0.05, device="cpu"))
    horizon = mesh_horizon_map(low, maps.height, directions=4, max_distance=8, device="cpu")
    texels = rasterize_texels(low, res, res, device="cpu")
    v = 1.0 - (np.arange(res) + 0.5) / res
    inside = (texels.mask == 1) & (np.abs(v - 0.5) < 0.3)[:, None]  # away from the poles
    face = texels.face[:, :, 0]
    pu, pv = surface_derivatives(low)
    for k, (cu, cv) in enumerate([(1, 0), (0, 1), (-1, 0), (0, -1)]):
        s = 0.5 * np.linalg.norm(pu[face] * (cu / res) + pv[face] * (cv / res), axis=-1)
        want = (-0.5 * np.arctan(s))[inside]
        got = horizon[..., k][inside]
        assert np.abs(got - want).max() < 1e-3, (k, np.abs(got - want).max(), want.mean())


# ------------------------------------------------------------------ macro shadows


def _plane_under_a_square():
    """A 4 × 4 floor (z = 0) and a 1 × 1 square floating 0.5 above it, centred on (0.5, 0)."""
    floor = procedural.plane(4.0, 4)
    top = procedural.plane(1.0, 1)
    pos = np.concatenate([floor.positions, top.positions + [0.5, 0.0, 0.5]])
    faces = np.concatenate([floor.faces, top.faces + len(floor.positions)])
    uvs = np.concatenate([floor.corner_uvs, top.corner_uvs])
    return Mesh(pos, faces, uvs, name="floor_and_square")


@pytest.mark.parametrize("mode", ["normal", "pom"])
def test_macro_shadows_are_the_shadow_of_the_mesh_on_itself(mode):
    """A floating square over a floor, lit from (1, 0.5, 0.6)/|·|: with macro shadows on, a floor
    point is dark exactly where the analytic shadow of the square (its corners projected along
    the light onto z = 0) covers it, in every mode; with them off, nowhere. Flat maps (scale 0),
    so nothing else shades."""
    mesh = _plane_under_a_square()
    maps = wb.SurfaceMaps(np.zeros((8, 8), np.float32), 0.0)
    renderer = wb.Renderer(mesh, maps, device="cpu")
    light = np.array([1.0, 0.5, 0.6])
    cam = wb.Camera(
        position=(0.0, 0.0, 6.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=40, width=96, height=96
    )
    on = renderer.render(cam, [wb.Light(direction=tuple(light))], wb.ShadeConfig(mode=mode))
    off = renderer.render(
        cam, [wb.Light(direction=tuple(light))], wb.ShadeConfig(mode=mode, macro_shadows=False)
    )
    # the floor's pixels: hit points at z = 0 (depth from the eye at z = 6 straight down ≈ 6)
    point = hit_points(cam, on.depth)
    floor = on.hit & (np.abs(point[..., 2]) < 1e-4)
    # the square [0, 1] × [−0.5, 0.5] at z = 0.5, shifted by −0.5·(lx, ly)/lz on the floor
    shift = -0.5 * light[:2] / light[2]
    x, y = point[..., 0] - shift[0], point[..., 1] - shift[1]
    margin = 0.03
    inside = floor & (x > margin) & (x < 1 - margin) & (np.abs(y) < 0.5 - margin)
    outside = floor & ((x < -margin) | (x > 1 + margin) | (np.abs(y) > 0.5 + margin))
    assert inside.sum() > 200 and outside.sum() > 2000
    assert (on.shadow[inside] == 0).all() and (on.shadow[outside] == 1).all()
    assert (off.shadow[floor] == 1).all()
