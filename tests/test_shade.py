"""The renderer against analytic truths and its own ground truth.

Per-mode NumPy float64 oracles of the whole pipeline are in test_shade_oracle.py; here: exact
equalities between modes, an analytic ramp, convergence, the error ordering of the modes against
the ray-traced displaced micro-mesh, horizon shadows. (The brick scene that stored golden images
once showed is now one of the oracle's scenes: renders are checked against the oracle, never
against their own earlier output.)
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from warpbump.baking.height_normals import demo_height_field
from warpbump.config import Camera, Light, ShadeConfig
from warpbump.geometry import procedural
from warpbump.shading.compare import compare, mode_errors
from warpbump.shading.renderer import Renderer, SurfaceMaps, camera_params
from warpbump.types import InputError, ShadingMode

PLANE = procedural.plane(2.0, 1)
LIGHTS = [Light(direction=(0.5, -0.6, 0.7))]


def camera_at(elevation_deg: float, width=96, height=72, **kw) -> Camera:
    e = np.radians(elevation_deg)
    return Camera(
        position=(0.0, -3 * np.cos(e), 3 * np.sin(e)),
        target=(0, 0, 0),
        fov=30,
        width=width,
        height=height,
        **kw,
    )


def sinusoid(res: int, k: int = 4) -> np.ndarray:
    yy, xx = np.mgrid[:res, :res] / res
    return (0.5 + 0.5 * np.sin(2 * np.pi * k * xx) * np.cos(2 * np.pi * k * yy)).astype(np.float32)


def angle_deg(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("...i,...i", a, b)))


@pytest.fixture(scope="module")
def bricks():
    maps = SurfaceMaps.from_height(demo_height_field(128), 0.08, 2.0 / 128, mid_level=1.0, device="cpu")
    return Renderer(PLANE, maps, device="cpu")


@pytest.fixture(scope="module")
def waves():
    maps = SurfaceMaps.from_height(sinusoid(128), 0.08, 2.0 / 128, mid_level=1.0, device="cpu")
    return Renderer(PLANE, maps, device="cpu")


# ------------------------------------------------------------------------- exact relations
def test_smooth_equals_normal_with_flat_map(device):
    flat = np.zeros((16, 16, 3), np.float32)
    flat[..., 2] = 1.0
    maps = SurfaceMaps(np.zeros((16, 16), np.float32), 0.0, 0.0, normal_tangent=flat)
    r = Renderer(procedural.uv_sphere(1.0, 8, 16), maps, device=device)
    cam = Camera(position=(0, -3, 1), width=48, height=40)
    smooth = r.render(cam, LIGHTS, ShadeConfig(mode="smooth"))
    normal = r.render(cam, LIGHTS, ShadeConfig(mode="normal"))
    assert smooth.hit.mean() > 0.2
    np.testing.assert_array_equal(normal.color, smooth.color)
    np.testing.assert_array_equal(normal.normal, smooth.normal)


def test_bump_equals_normal_map_from_same_height(device):
    maps = SurfaceMaps.from_height(sinusoid(64, k=3), 0.05, 2.0 / 64, device=device)
    r = Renderer(PLANE, maps, device=device)
    cam = camera_at(60)
    bump = r.render(cam, LIGHTS, ShadeConfig(mode="bump", mipmaps=False))
    normal = r.render(cam, LIGHTS, ShadeConfig(mode="normal", mipmaps=False))
    hit = bump.hit & normal.hit
    err = angle_deg(bump.normal[hit], normal.normal[hit])
    assert err.mean() < 0.5, err.mean()
    assert angle_deg(bump.normal[hit], [0, 0, 1]).mean() > 2  # and both really are bumpy


def test_pom_exact_on_a_linear_ramp(device):
    """h = u: the surface is a tilted plane, so POM's secant step lands on the exact
    intersection of each camera ray with it."""
    res = 64
    h = np.tile((np.arange(res) + 0.5) / res, (res, 1)).astype(np.float32)  # h = u at texel centres
    scale, mid = 0.1, 1.0
    maps = SurfaceMaps(h, scale, mid, wrap=False)
    r = Renderer(PLANE, maps, device=device)
    cam = camera_at(40)
    img = r.render(cam, LIGHTS, ShadeConfig(mode="pom", steps_min=4, steps_max=8, mipmaps=False))
    # analytic: the plane z = scale·(u − 1) over the base plane (x = 2u − 1, y = 2v − 1)
    params = camera_params(cam)
    eye = np.array([params.eye[i] for i in range(3)])
    uv, hit = img.uv, img.hit
    p = np.stack([2 * uv[..., 0] - 1, 2 * uv[..., 1] - 1, scale * (uv[..., 0] - 1)], -1)
    # the ray from the eye through the found point must hit the base plane where the pixel's
    # primary ray does; equivalently the point lies on the pixel's ray: distance to it ~ 0
    xs, ys = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    f = np.array([params.forward[i] for i in range(3)])
    rt = np.array([params.right[i] for i in range(3)])
    up = np.array([params.up[i] for i in range(3)])
    aspect = cam.width / cam.height
    d = (
        f
        + (2 * xs / cam.width - 1)[..., None] * params.tan_half_fov * aspect * rt
        + (1 - 2 * ys / cam.height)[..., None] * params.tan_half_fov * up
    )
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    off = p - eye
    miss_dist = np.linalg.norm(off - np.einsum("...i,...i", off, d)[..., None] * d, axis=-1)
    inner = hit & (uv[..., 0] > 0.02) & (uv[..., 0] < 0.98) & (uv[..., 1] > 0.02) & (uv[..., 1] < 0.98)
    texel_world = 2.0 / res
    assert inner.sum() > 1000
    assert (miss_dist[inner] / texel_world).max() < 0.01


def test_relief_converges_with_binary_steps(waves):
    cam = camera_at(30)
    truth = waves.render(
        cam, LIGHTS, ShadeConfig(mode="relief", relief_linear=32, relief_binary=20, mipmaps=False)
    )
    errors = []
    for k in (0, 2, 4, 6, 8):
        img = waves.render(
            cam, LIGHTS, ShadeConfig(mode="relief", relief_linear=32, relief_binary=k, mipmaps=False)
        )
        both = img.hit & truth.hit
        errors.append(np.abs(img.uv[both] - truth.uv[both]).max() * 128)
    assert all(b < a for a, b in itertools.pairwise(errors)), errors
    assert errors[-1] < errors[0] / 50


# ------------------------------------------------------------------ against the ground truth
@pytest.mark.parametrize("elevation", [45, 15])
@pytest.mark.parametrize("scene", ["bricks", "waves"])
def test_error_ordering_against_ground_truth(request, scene, elevation):
    """Hit-UV error (texels) against the ray-traced micro-mesh: the searching modes beat the
    one-step ones, which beat plain normal mapping. Relief gets as many linear steps as POM's
    maximum, so the comparison is about the refinement, not the step budget."""
    renderer = request.getfixturevalue(scene)
    config = ShadeConfig(mipmaps=False, relief_linear=32)
    modes = [
        ShadingMode.NORMAL,
        ShadingMode.PARALLAX,
        ShadingMode.PARALLAX_LIMITED,
        ShadingMode.STEEP_PARALLAX,
        ShadingMode.POM,
        ShadingMode.RELIEF,
        ShadingMode.DISPLACEMENT_RAYCAST,
    ]
    metrics, _ = mode_errors(renderer, camera_at(elevation, 120, 90), LIGHTS, config, modes)
    uv = {m: metrics[m]["uv_error_texels_mean"] for m in metrics if m != "ground_truth"}
    # at 45° the searching modes all land within a few hundredths of a texel of the micro-mesh,
    # below what the ground truth itself resolves: there they may tie within `tie` texels
    tie = 0.02
    assert uv["displacement_raycast"] <= uv["pom"] + tie and uv["relief"] <= uv["pom"] + tie, uv
    assert uv["pom"] <= uv["steep_parallax"], uv
    assert uv["steep_parallax"] <= min(uv["parallax"], uv["parallax_limited"]), uv
    assert max(uv["parallax"], uv["parallax_limited"]) <= uv["normal"], uv
    assert uv["displacement_raycast"] < 0.35 and uv["normal"] > 1.0


def test_horizon_shadows_agree_with_shadow_rays():
    """A smooth, shadow-rich field seen from above (horizon mapping has no parallax, so a
    grazing view would measure misregistration, not shadows), light 20° above the horizon."""
    maps = SurfaceMaps.from_height(
        sinusoid(128), 0.15, 2.0 / 128, mid_level=1.0, horizon_directions=16, device="cpu"
    )
    r = Renderer(PLANE, maps, device="cpu")
    le = np.radians(20)
    lights = [Light(direction=(0.6 * np.cos(le), -0.8 * np.cos(le), np.sin(le)))]
    cam = camera_at(89.5, 160, 120)
    gt = r.render(cam, lights, ShadeConfig(mode="ground_truth"))
    hz = r.render(cam, lights, ShadeConfig(mode="horizon", mipmaps=False))
    both = gt.hit & hz.hit
    assert 0.3 < (gt.shadow[both] > 0.5).mean() < 0.7  # plenty of shadow to agree about
    assert compare(hz, gt, (128, 128))["shadow_agreement"] > 0.9


def test_raycast_shadows_match_shadow_rays(bricks):
    cam = camera_at(45, 120, 90)
    gt = bricks.render(cam, LIGHTS, ShadeConfig(mode="ground_truth"))
    hard = bricks.render(cam, LIGHTS, ShadeConfig(mode="displacement_raycast", mipmaps=False))
    soft = bricks.render(cam, LIGHTS, ShadeConfig(mode="displacement_raycast", shadows="soft", mipmaps=False))
    assert compare(hard, gt, (128, 128))["shadow_agreement"] > 0.95
    both = soft.hit & hard.hit
    assert (soft.shadow[both] >= hard.shadow[both] - 1e-6).mean() > 0.99  # soft never darker … almost


# ------------------------------------------------------------------------------ AOVs, input
def test_aovs_and_background(bricks):
    cam = camera_at(30, 64, 48)
    img = bricks.render(cam, LIGHTS, ShadeConfig(mode="pom"))
    assert img.color.shape == (48, 64, 3) and img.uv.shape == (48, 64, 2)
    assert (~img.hit).any() and img.hit.any()
    assert np.isinf(img.depth[~img.hit]).all() and (img.color[~img.hit] == 0).all()
    assert np.allclose(np.linalg.norm(img.normal[img.hit], axis=-1), 1, atol=1e-4)
    assert (
        (img.uv[img.hit] > -0.2) & (img.uv[img.hit] < 1.2)
    ).all()  # offsets may leave the texture a little
    gt = bricks.render(cam, LIGHTS, ShadeConfig(mode="ground_truth"))
    both = gt.hit & img.hit
    assert np.abs(gt.depth[both] - img.depth[both]).mean() < 0.01


def test_bad_configurations():
    r = Renderer(PLANE, SurfaceMaps(np.zeros((4, 4), np.float32), 0.1), device="cpu")
    with pytest.raises(InputError, match="horizon map"):
        r.render(camera_at(45), LIGHTS, ShadeConfig(mode="horizon"))
    with pytest.raises(InputError, match="light"):
        r.render(camera_at(45), [], ShadeConfig())
    with pytest.raises(InputError, match="differ"):
        r.render(Camera(position=(0, 0, 0), target=(0, 0, 0)), LIGHTS, ShadeConfig())
    with pytest.raises(InputError, match="steps"):
        r.render(camera_at(45), LIGHTS, ShadeConfig(steps_min=10, steps_max=5))
    with pytest.raises(InputError, match="NaN"):
        Renderer(PLANE, SurfaceMaps(np.full((4, 4), np.nan, np.float32), 0.1), device="cpu")


def test_ground_truth_micro_mesh_resolution_converges(bricks):
    """A finer micro-mesh changes the ground truth less and less."""
    cam = camera_at(40, 64, 48)
    images = []
    for sub in (2, 4):
        r = Renderer(PLANE, bricks.maps, device="cpu", micro_subdivision=sub)
        images.append(r.render(cam, LIGHTS, dataclasses.replace(ShadeConfig(), mode="ground_truth")))
    both = images[0].hit & images[1].hit
    assert np.abs(images[0].uv[both] - images[1].uv[both]).mean() * 128 < 0.05


def test_toksvig_keeps_minified_specular_close_to_supersampled(device):
    """A normal map of alternating ±35° tilts, seen from far away (many texels per pixel): the
    mip chain averages the normals to 'flat', so plain mip-mapping shows a sharp highlight the
    real surface does not have; Toksvig widens the lobe by the averaged normal's shortening and
    lands much closer to a supersampled render of the full-resolution map."""
    res = 256
    tilt = np.radians(35)
    x = np.arange(res)
    sign = np.where((x[None, :] + x[:, None]) % 2 == 0, 1.0, -1.0)
    n = np.stack([np.sin(tilt) * sign, np.zeros_like(sign), np.full_like(sign, np.cos(tilt))], -1).astype(
        np.float32
    )
    maps = SurfaceMaps(np.zeros((res, res), np.float32), 0.0, normal_tangent=n)
    r = Renderer(PLANE, maps, device=device)
    cam = Camera(position=(0, -1.5, 6.0), target=(0, 0, 0), fov=12, width=24, height=24)
    lights = [Light(direction=(0.0, 1.5, 6.0))]  # mirror direction: the highlight sits mid-plane
    base = dict(mode="normal", specular=1.0, shininess=200.0, ambient=(0, 0, 0))
    reference = r.render(dataclasses.replace(cam, samples=8), lights, ShadeConfig(mipmaps=False, **base))
    plain = r.render(cam, lights, ShadeConfig(mipmaps=True, **base))
    toksvig = r.render(cam, lights, ShadeConfig(mipmaps=True, toksvig=True, **base))
    both = reference.hit & plain.hit
    err_plain = np.abs(plain.color - reference.color)[both].mean()
    err_toksvig = np.abs(toksvig.color - reference.color)[both].mean()
    assert err_toksvig < 0.5 * err_plain, (err_plain, err_toksvig)


def test_interpolation_setting_only_affects_raycast(bricks):
    """`interpolation` is displacement_raycast's choice; POM's shadows keep the bilinear field."""
    cam = camera_at(35, 64, 48)
    a = bricks.render(cam, LIGHTS, ShadeConfig(mode="pom", shadows="hard", interpolation="linear"))
    b = bricks.render(cam, LIGHTS, ShadeConfig(mode="pom", shadows="hard", interpolation="constant"))
    np.testing.assert_array_equal(a.color, b.color)
    c = bricks.render(cam, LIGHTS, ShadeConfig(mode="displacement_raycast", interpolation="constant"))
    assert np.abs(c.color - a.color).max() > 0.05


@pytest.mark.parametrize(
    ("mesh", "shape", "subdivision"),
    [
        (procedural.uv_sphere(1.0, 16, 32), (300, 300), 1),  # not a power of two: scaled estimate
        (procedural.rounded_box(), (128, 96), 2),
        (procedural.engraved_box(), (96, 96), 1),  # base faces finer than a texel: the bound
        (PLANE, (64, 64), 2),
    ],
)
def test_micro_mesh_estimate_tracks_the_tessellation(mesh, shape, subdivision):
    """`estimated_micro_faces` against the real micro-mesh: within 3 % below, at most twice over."""
    from warpbump.geometry.tessellate import tessellate
    from warpbump.shading.ground_truth import estimated_micro_faces

    rows, cols = shape
    actual = tessellate(mesh, texel_density=(cols * subdivision, rows * subdivision), max_levels=24).n_faces
    estimate = estimated_micro_faces(mesh, shape, subdivision)
    assert 0.97 * actual <= estimate <= 2.0 * actual, (estimate, actual)
    assert estimated_micro_faces(mesh, shape, subdivision, limit=actual / 4) is None


def test_ground_truth_steps_down_its_micro_mesh_to_fit_and_says_so(bricks, monkeypatch):
    """A height map too large for the micro-mesh limit at the asked subdivision renders at a
    coarser one (reported in info and a note); one too large even at one vertex per texel is a
    clear error before anything is built."""
    import warpbump.shading.renderer as shade_module
    from warpbump.geometry.tessellate import tessellate
    from warpbump.shading.ground_truth import fitting_subdivision

    h, _ = bricks.maps.height.shape
    at = {s: tessellate(PLANE, texel_density=(h * s, h * s), max_levels=24).n_faces for s in (1, 2)}
    assert fitting_subdivision(PLANE, (h, h), 2, max_faces=2 * at[2]) == 2
    assert fitting_subdivision(PLANE, (h, h), 2, max_faces=2 * at[1]) == 1
    with pytest.raises(InputError, match="even at one vertex per texel"):
        fitting_subdivision(PLANE, (h, h), 2, max_faces=at[1] // 2)

    monkeypatch.setattr(shade_module, "MAX_MICRO_FACES", 2 * at[1])
    cam = camera_at(40, 16, 12)
    img = Renderer(PLANE, bricks.maps, device="cpu", micro_subdivision=2).render(
        cam, LIGHTS, dataclasses.replace(ShadeConfig(), mode="ground_truth")
    )
    assert img.info["micro_subdivision"] == 1 and img.info["micro_faces"] == at[1]
    assert "1 vertex/texel (of 2 asked)" in img.info["notes"][0]
    monkeypatch.setattr(shade_module, "MAX_MICRO_FACES", at[1] // 2)
    with pytest.raises(InputError, match="smaller height map"):
        Renderer(PLANE, bricks.maps, device="cpu").render(
            cam, LIGHTS, dataclasses.replace(ShadeConfig(), mode="ground_truth")
        )
