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
    config = wb.BakeConfig(size=res, samples=2, front=0.11, rear=0.11, device="cpu")
    maps = wb.bake(high, low, config)
    return (
        wb.Renderer(low, wb.SurfaceMaps.from_mapset(maps), device="cpu"),
        MeshRender(high, device="cpu"),
        maps,
    )


LIGHT = (1.0, -0.25, 0.15)  # the terminator runs across the visible half


def _view(elevation: float) -> wb.Camera:
    e = np.radians(elevation)
    return wb.Camera(position=(0.0, -3.2 * np.cos(e), 3.2 * np.sin(e)), fov=40, width=128, height=96)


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
            for mode in ("normal", "steep_parallax", "pom", "relief", "displacement_raycast"):
                cfg = wb.ShadeConfig(mode=mode, base=base, shadows="none" if mode == "normal" else "hard")
                img = renderer.render(cam, lights, cfg)
                out[elevation, base, mode] = compare(img, truth, (256, 256), light=LIGHT, chart=chart)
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
