"""Ambient occlusion and bent normals (`kernels.bake.occlusion_texels_kernel`) against analytic
view factors: a flat plane, the floor of a long trench, a floor beside a wall, the inside of a
dome; the same bytes every run and for any chunking; the files read back."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_bake import angle_deg

from warpbump.baking.baker import bake
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh, concatenate_meshes

MAPS = ("ao", "bent_normal_tangent", "bent_normal_object", "normal_object", "height")


def rect(origin, u, v, nu: int = 1, nv: int = 1) -> Mesh:
    """The parallelogram origin + s·u + t·v, s, t ∈ [0, 1], nu × nv quads, facing u × v."""
    o, u, v = (np.asarray(a, float) for a in (origin, u, v))
    g = np.stack(np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij"), -1)
    pos = (o + g[..., :1] * u + g[..., 1:] * v).reshape(-1, 3)
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return Mesh(pos, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))


def texel_x(size: int) -> np.ndarray:
    """x of each texel centre of the unit plane low (its UVs are x + ½, y + ½)."""
    return np.broadcast_to((np.arange(size) + 0.5) / size - 0.5, (size, size))


def config(**kw) -> BakeConfig:
    base = dict(size=48, front=0.05, rear=0.4, maps=MAPS, ao_rays=128, ao_distance=100.0)
    return BakeConfig(**{**base, "high_normals": "face", **kw})


def test_an_open_plane_is_unoccluded(device):
    """Every ray of a flat plane's texels escapes: AO exactly 1, the bent normal the plane's
    normal (the mean of a cosine-weighted hemisphere of rays, to its sampling), in both spaces."""
    high = rect((-2, -2, 0.01), (4, 0, 0), (0, 4, 0))
    maps = bake(high, procedural.plane(1.0, 1), config(device=device))
    inside = maps.coverage == 1
    assert (maps.ao[inside] == 1.0).all()
    assert angle_deg(maps.bent_normal_object[inside], [0.0, 0.0, 1.0]).mean() < 2.0
    # the plane's tangent frame is the identity: both bent normals agree
    np.testing.assert_allclose(maps.bent_normal_tangent[inside], maps.bent_normal_object[inside], atol=1e-5)
    assert maps.info["ao"] == {"rays_per_sample": 128, "distance": 100.0, "spread_degrees": 90.0}


def _trench(w: float, d: float, length: float = 40.0) -> Mesh:
    """A trench along y, floor width w at depth d, between two ground planes at z = 0."""
    half = length / 2
    return concatenate_meshes([
        rect((-w / 2, -half, -d), (w, 0, 0), (0, length, 0)),
        rect((-w / 2, -half, -d), (0, length, 0), (0, 0, d)),
        rect((w / 2, -half, -d), (0, 0, d), (0, length, 0)),
        rect((-half, -half, 0), (half - w / 2, 0, 0), (0, length, 0)),
        rect((w / 2, -half, 0), (half - w / 2, 0, 0), (0, length, 0)),
    ])  # fmt: skip


def test_the_floor_of_a_long_trench_sees_the_sky_through_its_slot(device):
    """On the floor of an infinitely long trench (width w, depth d) at x from its middle, the
    open share of a cosine-weighted hemisphere is the view factor of the slot,
    (sin α₁ + sin α₂)/2, tan α₁,₂ = (w/2 ∓ x)/d (Hottel's strings); the ground outside is open."""
    w, d = 0.5, 0.25
    maps = bake(_trench(w, d), procedural.plane(1.0, 1), config(device=device, ao_rays=256))
    x = texel_x(48)
    floor = (maps.coverage == 1) & (np.abs(x) < w / 2 - 0.02)
    a1, a2 = np.arctan((w / 2 - x) / d), np.arctan((w / 2 + x) / d)
    truth = (np.sin(a1) + np.sin(a2)) / 2
    err = maps.ao[floor] - truth[floor]
    assert floor.sum() > 400 and maps.miss[floor].sum() == 0
    assert abs(err.mean()) < 0.005 and np.abs(err).max() < 0.08, (err.mean(), np.abs(err).max())
    assert (maps.ao[(maps.coverage == 1) & (np.abs(x) > w / 2 + 0.02)] == 1.0).all()


def test_a_floor_beside_a_wall_and_its_bent_normal(device):
    """A floor beside a wall of height H (along y, at x = −½): at distance s from it the floor
    sees (1 + s/√(s² + H²))/2 of the sky; beside a wall ten times taller than the floor is wide,
    the open directions are the half hemisphere away from it, whose mean (cosine-weighted)
    direction leans atan(2/π) = 32.5° from the normal, away from the wall."""
    for height in (0.5, 10.0):
        wall = rect((-0.5, -20, 0), (0, 40, 0), (0, 0, height))  # facing +x
        floor = rect((-0.5, -20, 0), (20, 0, 0), (0, 40, 0))
        maps = bake(
            concatenate_meshes([wall, floor]), procedural.plane(1.0, 1), config(device=device, ao_rays=256)
        )
        s = texel_x(48) + 0.5
        inside = maps.coverage == 1
        truth = (1 + s / np.hypot(s, height)) / 2
        err = maps.ao[inside] - truth[inside]
        assert abs(err.mean()) < 0.005 and np.abs(err).max() < 0.08, (height, err.mean(), np.abs(err).max())
    lean = np.degrees(np.arctan2(maps.bent_normal_object[..., 0], maps.bent_normal_object[..., 2]))
    near = inside & (s < 0.5)  # the wall is 20 times taller than these are far from it
    assert abs(lean[near].mean() - np.degrees(np.arctan(2 / np.pi))) < 1.0, lean[near].mean()


def test_inside_a_dome_nothing_is_open(device):
    """A floor under a closed hemispherical dome of radius 2: every ray meets the dome."""
    dome = procedural.uv_sphere(2.0, 24, 48)
    keep = dome.corner_positions()[..., 2].min(axis=1) >= -1e-9  # the upper half, facing out
    dome = dome.select_faces(np.flatnonzero(keep))
    dome = dome.replace(faces=dome.faces[:, ::-1], corner_uvs=None, corner_normals=None)  # facing in
    floor = rect((-3, -3, 0), (6, 0, 0), (0, 6, 0))
    maps = bake(
        concatenate_meshes([dome, floor]), procedural.plane(1.0, 1), config(device=device, ao_rays=64)
    )
    assert (maps.ao[maps.coverage == 1] == 0.0).all()


def test_occlusion_is_the_same_bytes_for_any_chunking(device):
    """The ray sets rotate with where a sample is, not with how the bake was cut into launches."""
    w, d = 0.5, 0.25
    # one launch of all 48 rows against six of 8 rows: every texel's index in its launch differs
    a = bake(_trench(w, d), procedural.plane(1.0, 1), config(device=device, ao_rays=32, chunk_rows=48))
    b = bake(
        _trench(w, d), procedural.plane(1.0, 1), config(device=device, ao_rays=32, chunk_rows=8, threads=1)
    )
    for field in ("ao", "bent_normal_tangent", "bent_normal_object"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert (
        a.info["rays_cast"]
        > bake(_trench(w, d), procedural.plane(1.0, 1), config(device=device, maps=("normal_object",))).info[
            "rays_cast"
        ]
    )


def test_occlusion_files_read_back(tmp_path):
    from warpbump.io.images import read_image
    from warpbump.io.maps import load_maps, save_maps

    maps = bake(_trench(0.5, 0.25), procedural.plane(1.0, 1), config(device="cpu", ao_rays=16, size=24))
    names = [p.name for p in save_maps(maps, tmp_path / "m")]
    assert {"ao.png", "bent_normal_tangent.png", "bent_normal_object.png"} <= set(names)
    np.testing.assert_allclose(read_image(tmp_path / "m" / "ao.png"), maps.ao, atol=0.5 / 65535 + 1e-7)
    for name in ("bent_normal_tangent", "bent_normal_object"):
        back = read_image(tmp_path / "m" / f"{name}.png") * 2 - 1
        assert angle_deg(back, getattr(maps, name)).max() < 0.01
    assert load_maps(tmp_path / "m").height.shape == (24, 24)  # the other maps still load


def test_bad_occlusion_settings_are_refused():
    from warpbump.types import InputError

    for kw, fragment in (
        (dict(ao_rays=0), "ao_rays"),
        (dict(ao_spread=0.0), "ao_spread"),
        (dict(ao_distance=-1.0), "ao_distance"),
    ):
        with pytest.raises(InputError, match=fragment):
            dataclasses.replace(config(), **kw)


def test_the_tangent_space_bent_normal_decodes_to_the_object_space_one(device):
    """On a curved low mesh with a mirrored chart (tangent frames far from the identity, of
    either handedness), the tangent-space bent normal decoded in the low frame (NumPy float64)
    is the object-space one."""
    from subjects import mirrored_sphere
    from test_bake import decode_tangent_space

    from warpbump.geometry import atlas

    low = mirrored_sphere(12, 24)
    high = procedural.bumpy_sphere(48, 96)
    high = high.replace(positions=high.positions * 1.05)
    maps = bake(
        high, low, config(device=device, size=48, front=0.12, rear=0.02, ao_rays=32, high_normals="auto")
    )
    texels = atlas.rasterize_texels(low, 48, 48, device=device)
    inside = (texels.face[..., 0] >= 0) & (texels.mask == 1)
    decoded, *_ = decode_tangent_space(low, texels, maps.bent_normal_tangent.astype(np.float64))
    assert angle_deg(decoded, maps.bent_normal_object)[inside].max() < 0.05
    assert angle_deg(maps.bent_normal_tangent, maps.bent_normal_object)[inside].max() > 30.0


def test_a_narrow_cone_sees_only_the_slot(device):
    """--ao-spread narrows the cone: at the middle of a trench whose walls stand 45° off the
    floor's normal, a 30° cone sees only sky (AO exactly 1), a 60° one meets the walls."""
    high, low = _trench(0.5, 0.25), procedural.plane(1.0, 1)
    x = texel_x(48)
    middle = np.abs(x) < 0.25 - 0.25 * np.tan(np.radians(31))  # both walls past 30° from here
    for spread, open_ in ((30.0, True), (60.0, False)):
        maps = bake(high, low, config(device=device, ao_rays=64, ao_spread=spread))
        sel = middle & (maps.coverage == 1)
        assert sel.sum() > 100
        assert (maps.ao[sel] == 1.0).all() == open_, spread


@pytest.mark.parametrize("mode", ["normal", "pom", "ground_truth"])
def test_shading_with_ao_darkens_the_ambient_term_only(mode, tmp_path, capsys):
    """`ShadeConfig.ao`: every mode's ambient term (the ground truth's too) is multiplied by the
    AO map at the shaded uv, the lights' terms are not: with an AO of 0.25 everywhere the
    picture darkens by exactly ¾ of albedo × ambient; without an AO map it is refused."""
    from warpbump.cli.main import main
    from warpbump.config import Camera, Light, ShadeConfig
    from warpbump.io.maps import save_maps
    from warpbump.io.meshes import save_mesh
    from warpbump.shading.renderer import Renderer, SurfaceMaps

    low = procedural.plane(1.0, 1)
    baked = bake(rect((-2, -2, 0.01), (4, 0, 0), (0, 4, 0)), low, config(size=16, ao_rays=4))
    baked.ao[:] = 0.25
    maps = SurfaceMaps.from_mapset(baked)
    renderer = Renderer(low, maps, device="cpu")
    cam = Camera(position=(0.3, -1.5, 1.2), target=(0, 0, 0), width=24, height=18)
    lights = [Light(direction=(0.3, -0.2, 1.0))]
    plain = ShadeConfig(mode=mode, device="cpu", ambient=(0.2, 0.1, 0.05))
    a = renderer.render(cam, lights, plain)
    b = renderer.render(cam, lights, dataclasses.replace(plain, ao=True))
    hit = np.isfinite(a.depth)
    assert hit.mean() > 0.2
    drop = np.array(plain.albedo) * np.array(plain.ambient) * 0.75
    np.testing.assert_allclose((a.color - b.color)[hit], np.broadcast_to(drop, (hit.sum(), 3)), atol=2e-6)
    baked.ao = None
    save_maps(baked, tmp_path / "m")
    argv = ["shade", save_mesh(low, tmp_path / "low.obj"), "--maps", tmp_path / "m", "--ao", "--size", "8x6"]
    assert main([str(v) for v in [*argv, "--out", tmp_path / "x.png"]]) == 2
    assert "--ao needs an ambient occlusion map" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_a_scene_bakes_ao_and_writes_exr(tmp_path):
    """The scene format reaches every occlusion setting: `[bake] maps = [..., "ao"]`, `ao_rays`,
    `ao_distance`, `exr = true`; the maps directory it writes has the AO map and the EXRs."""
    import json
    import textwrap

    from warpbump.io.images import read_image
    from warpbump.io.meshes import save_mesh
    from warpbump.jobs import bake_to
    from warpbump.scene.load import load_scene
    from warpbump.scene.run import build_mesh

    save_mesh(_trench(0.5, 0.25), tmp_path / "high.ply")
    save_mesh(procedural.plane(1.0, 1), tmp_path / "low.obj")
    (tmp_path / "s.toml").write_text(
        textwrap.dedent("""\
        [meshes.high]
        file = "high.ply"
        [meshes.low]
        file = "low.obj"
        [bake]
        high = "high"
        low = "low"
        size = 16
        rear = 0.4
        maps = ["normal_tangent", "height", "ao"]
        ao_rays = 8
        ao_distance = 3.0
        exr = true
        """)
    )
    scene = load_scene(tmp_path / "s.toml")
    meshes = {name: build_mesh(m) for name, m in scene.meshes.items()}
    spec = scene.bake
    result = bake_to(tmp_path / "m", meshes["high"], meshes["low"], spec.config, key="k", exr=spec.exr)
    info = json.loads((tmp_path / "m" / "bake.json").read_text())
    assert info["ao"] == {"rays_per_sample": 8, "distance": 3.0, "spread_degrees": 90.0}
    np.testing.assert_array_equal(read_image(tmp_path / "m" / "ao.exr"), result.ao)
    assert "normal_tangent.exr" in info["files"] and result.ao.min() < 1.0
