"""Heights over the smooth base (issue 20, item 4; `warpbump.baking.smooth_base`,
`kernels.onmesh.smooth_offset`).

A bake measures heights from the FLAT low faces, so the height map of a smooth surface has a
slope jump at every low edge; bilinear reads round it off into ridges that bump mapping, the
mesh horizon and the ground truth's micro-mesh showed. Measured from the smooth base (Phong
tessellation of the low mesh with α = ½) the same surface has no such jumps. Checked against
independent truth: the φ formula in NumPy float64; a sphere, whose smooth base is the sphere
itself to within 5e-4 on 15° faces; bump mapping and the ground truth's own normals against the analytic
sphere normal, beside the flat-face reading that shows the ridges.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles.smooth_base import o_smooth_offset
from subjects import hit_points

import warpbump as wb
from warpbump.baking.smooth_base import base_offsets, heights_over_smooth_base
from warpbump.geometry import procedural
from warpbump.geometry.surface import DeviceSurface
from warpbump.runtime.device import resolve_device

COARSE = procedural.uv_sphere(1.0, 12, 24)  # 15° creases between its faces


def _random_points(mesh, n, seed=1):
    rng = np.random.default_rng(seed)
    faces = rng.integers(0, mesh.n_faces, n)
    b = rng.dirichlet([1.0, 1.0, 1.0], n)
    return faces, b


def test_smooth_offset_matches_the_float64_formula():
    faces, b = _random_points(COARSE, 4000)
    surface = DeviceSurface(COARSE, resolve_device("cpu"))
    got = base_offsets(surface, faces, b[:, :2])
    p = COARSE.positions[COARSE.faces[faces]]
    n = COARSE.shading_normals()[faces].astype(np.float32).astype(np.float64)
    want = o_smooth_offset(p, n, b)
    assert np.abs(got - want).max() < 1e-6
    assert np.abs(want).max() > 5e-3  # the base does rise above the faces


def test_the_smooth_base_of_a_sphere_is_the_sphere():
    """On a UV sphere with its exact (radial) normals the flat faces lie up to 1.7e-2 below the
    sphere along n̂; the smooth base, up to 5e-4 (measured: α = ½ is where a circle's sag cancels)."""
    faces, b = _random_points(COARSE, 4000, seed=2)
    p = COARSE.positions[COARSE.faces[faces]]
    n = COARSE.shading_normals()[faces]
    x = np.einsum("sk,skc->sc", b, p)
    nh = np.einsum("sk,skc->sc", b, n)
    nh /= np.linalg.norm(nh, axis=-1, keepdims=True)
    xn = np.einsum("sc,sc->s", x, nh)
    along = -xn + np.sqrt(xn**2 - np.einsum("sc,sc->s", x, x) + 1.0)  # |x + t·n̂| = 1
    phi = o_smooth_offset(p, n, b)
    assert np.abs(along).max() > 0.015
    assert np.abs(along - phi).max() < 5e-4


@pytest.fixture(scope="module")
def smooth_sphere():
    """A smooth unit sphere (UV sphere of 192 rings) baked at 128² onto the 12-ring UV sphere."""
    high = procedural.uv_sphere(1.0, 192, 384)
    maps = wb.bake(high, COARSE, wb.BakeConfig(size=128, front=0.05, rear=0.05, device="cpu"))
    return maps


def test_heights_over_the_smooth_base_of_a_baked_sphere_vanish(smooth_sphere):
    """The bake's heights of a sphere over its coarse UV sphere are the faces' sag (up to 1.7e-2,
    with a kink at every edge); over the smooth base they are the smooth base's small error."""
    h = smooth_sphere.height
    over = heights_over_smooth_base(COARSE, h, device="cpu")
    covered = smooth_sphere.coverage > 0
    assert np.abs(h[covered]).max() > 0.01
    assert np.abs(over[covered]).max() < 1e-3


def _sphere_normal_error(img: wb.Image, cam: wb.Camera) -> np.ndarray:
    """Degrees between each hit pixel's shading normal and the sphere's normal at the point over
    it (the radial direction of the shaded point)."""
    p = hit_points(cam, img.depth)[img.hit]
    radial = p / np.linalg.norm(p, axis=-1, keepdims=True)
    cos = np.clip(np.einsum("pc,pc->p", img.normal[img.hit], radial), -1, 1)
    return np.degrees(np.arccos(cos))


CAMERA = wb.Camera(position=(0.0, -3.0, 1.2), target=(0.0, 0.0, 0.0), fov=40, width=160, height=120)
LIGHTS = [wb.Light(direction=(0.4, -0.7, 0.6))]


def test_bump_mapping_on_the_mesh_shows_no_low_poly_edges(smooth_sphere):
    """Bump mapping a sphere baked onto a coarse UV sphere: from the heights over the faces
    (the tangent-plane reading, ``base = "plane"``) its normals tilt by up to half a crease angle
    along every low edge; from the heights over the smooth base (``base = "mesh"``) they are
    the sphere's."""
    maps = wb.SurfaceMaps.from_mapset(smooth_sphere)
    renderer = wb.Renderer(COARSE, maps, device="cpu")
    assert renderer.smooth_base
    mesh = _sphere_normal_error(renderer.render(CAMERA, LIGHTS, wb.ShadeConfig(mode="bump")), CAMERA)
    plane = _sphere_normal_error(
        renderer.render(CAMERA, LIGHTS, wb.ShadeConfig(mode="bump", base="plane")), CAMERA
    )
    assert np.percentile(plane, 99) > 3.0, np.percentile(plane, 99)
    assert np.percentile(mesh, 99) < 0.5 and mesh.max() < 1.5, (np.percentile(mesh, 99), mesh.max())


def test_the_ground_truth_micro_mesh_lies_on_the_sphere(smooth_sphere):
    """Without a normal map the ground truth shades with its micro-mesh's own normals: displaced
    over the smooth base, they are the sphere's (over the faces they showed the faces' kinks as
    ridges of up to half a crease angle along the low edges)."""
    maps = wb.SurfaceMaps.from_mapset(smooth_sphere)
    maps.normal_tangent = None
    img = wb.Renderer(COARSE, maps, device="cpu").render(CAMERA, LIGHTS, wb.ShadeConfig(mode="ground_truth"))
    assert img.info["ground_truth_normals"] == "micro_mesh"
    err = _sphere_normal_error(img, CAMERA)
    assert np.percentile(err, 99) < 0.5 and err.max() < 1.5, (np.percentile(err, 99), err.max())


def test_overlapping_or_tiling_uvs_keep_the_heights_over_the_faces():
    """A texel shared by two faces (mirrored, stacked or tiled charts) has no one smooth-base
    height: there the renderer keeps the bake's convention for every mode."""
    from subjects import mirrored_sphere

    tiled = procedural.plane(2.0, 2)
    tiled = tiled.replace(corner_uvs=tiled.corner_uvs * 3.0)
    for mesh, smooth in ((mirrored_sphere(8, 16), True), (tiled, False)):
        r = wb.Renderer(mesh, wb.SurfaceMaps(np.zeros((32, 32), np.float32), 0.1), device="cpu")
        assert r.smooth_base is smooth, mesh.name
    square = procedural.plane(2.0, 1)
    uv = square.corner_uvs.copy()
    uv[1] = uv[0]  # both triangles on the same half of the map
    r = wb.Renderer(
        square.replace(corner_uvs=uv), wb.SurfaceMaps(np.zeros((32, 32), np.float32), 0.1), device="cpu"
    )
    assert not r.smooth_base


@pytest.mark.parametrize("mode", ["pom", "displacement_raycast"])
def test_searches_on_the_mesh_find_the_sphere_itself(smooth_sphere, mode):
    """The searches on the mesh base march the heights over the smooth base (a relief only 4e-4
    thick here), laid out about that base and as far as it bends away from the tangent plane:
    each pixel's depth is where its camera ray meets the unit sphere (ray–sphere, float64), not
    the faces the base rises above by up to 1.7e-2."""
    maps = wb.SurfaceMaps.from_mapset(smooth_sphere)
    img = wb.Renderer(COARSE, maps, device="cpu").render(CAMERA, LIGHTS, wb.ShadeConfig(mode=mode))
    eye = np.array(CAMERA.position, float)
    d = hit_points(CAMERA, np.ones(img.depth.shape)) - eye  # unit ray directions
    b = np.einsum("...c,c->...", d, eye)
    disc = b**2 - (eye @ eye - 1.0)
    sphere = img.hit & (disc > 0.05)  # away from the silhouette, where rays graze
    t = -b - np.sqrt(np.where(disc > 0, disc, 0.0))
    err = np.abs(img.depth - t)[sphere]
    assert sphere.sum() > 3000
    assert np.percentile(err, 95) < 1e-3 and err.max() < 5e-3, (np.percentile(err, 95), err.max())
