"""Every shipped scene runs end to end (at a reduced size) and writes what it promises."""

from __future__ import annotations

import json

import numpy as np

from warpbump.cli.main import main
from warpbump.io.images import read_image
from warpbump.scene.load import load_scene
from warpbump.scene.run import RunOptions, run_scene
from warpbump.types import ShadingMode

SMALL = RunOptions(size=(64, 48), samples=1, bake_size=96)


def test_bricks_scene(tmp_path):
    scene = load_scene("scenes/bricks.toml")
    report = run_scene(scene, RunOptions(out_dir=tmp_path, size=(80, 60), samples=1))
    for view in ("elevation_45", "elevation_15"):
        for mode in scene.render.modes:
            img = read_image(tmp_path / "renders" / f"{view}_{mode}.png")
            assert img.shape == (60, 80, 3)
        assert (tmp_path / f"sheet_{view}.png").exists()
        errors = report["errors"][view]
        # sane numbers: the searching modes land within a texel, plain normal mapping does not
        assert errors["relief"]["uv_error_texels_mean"] < 0.5 < errors["normal"]["uv_error_texels_mean"]
        assert 5 < errors["pom"]["psnr_db"] < 80
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["timings"]["render"] > 0 and "errors" in data
    assert "Errors against ground_truth" in (tmp_path / "report.md").read_text()


def test_showcase_scene_bakes_once_and_reuses(tmp_path):
    scene = load_scene("scenes/showcase.toml")
    options = RunOptions(
        out_dir=tmp_path, size=(48, 36), samples=1, bake_size=64, modes=("normal", "pom", "ground_truth")
    )
    first = run_scene(scene, options)
    assert first["maps"]["source"] == "bake" and first["maps"]["miss_percent"] == 0.0
    for name in ("normal_tangent.png", "normal_object.png", "height.exr", "horizon_0_3.exr", "bake.json"):
        assert (tmp_path / "maps" / name).exists()
    assert read_image(tmp_path / "maps" / "normal_tangent.png").shape == (64, 64, 3)
    frames = sorted(p.name for p in (tmp_path / "renders").glob("turntable_*_pom.png"))
    assert len(frames) == 8  # the turntable's numbered frames
    again = run_scene(scene, options)
    assert again["maps"]["source"] == "bake (reused)"
    forced = run_scene(scene, RunOptions(**{**options.__dict__, "force": True}))
    assert forced["maps"]["source"] == "bake"


def test_folds_scene_reports_intersections_and_draws_them(tmp_path):
    scene = load_scene("scenes/folds.toml")
    report = run_scene(scene, RunOptions(out_dir=tmp_path, size=(48, 48), samples=1, modes=("pom",)))
    d = report["displace"]
    assert d["intersecting_pairs"] > 0 and d["predicted_fold_faces"] > 0
    assert 0 < d["largest_safe_scale"] < 0.45
    shot = read_image(tmp_path / "displace_check.png")
    assert shot.std() > 0.05
    assert (tmp_path / "sphere_displaced.ply").exists()


def test_engraved_box_scene(tmp_path):
    scene = load_scene("scenes/engraved_box.toml")
    report = run_scene(
        scene,
        RunOptions(
            out_dir=tmp_path, size=(48, 48), samples=1, bake_size=128, modes=("normal", "ground_truth")
        ),
    )
    assert report["maps"]["miss_percent"] < 1.0
    assert (tmp_path / "renders" / "corner_normal.png").exists()


def test_render_cli_and_demo(capsys, tmp_path):
    code = main(
        [
            "render",
            "scenes/bricks.toml",
            "--out",
            str(tmp_path / "b"),
            "--size",
            "40x30",
            "--modes",
            "normal",
            "pom",
            "--samples",
            "1",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "report.md" in out
    code = main(["demo", "--out", str(tmp_path / "demo"), "--size", "40x30", "--bake-size", "48"])
    out = capsys.readouterr().out
    assert code == 0 and "sheet_front.png" in out
    sheet = read_image(tmp_path / "demo" / "sheet_front.png")
    assert sheet.shape[2] == 3 and np.std(sheet) > 0.05
    assert len([m for m in ShadingMode]) == len(list((tmp_path / "demo" / "renders").glob("front_*.png")))


def test_render_cli_bad_input(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scene]\nname = "x"\nbogus = 1\n')
    code = main(["render", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "bad.toml:3" in err and "bogus" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_unreadable_mesh_file_is_reported_at_its_scene_line(tmp_path, capsys):
    (tmp_path / "bad.obj").write_text("v 1 2\n")
    scene = tmp_path / "s.toml"
    scene.write_text('[meshes.low]\nfile = "bad.obj"\n\n[maps]\nheight = "bricks"\n')
    code = main(["render", str(scene), "--out", str(tmp_path / "out"), "--size", "8x6"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert f"{scene}:2: meshes.low.file: cannot read mesh" in err and "needs 3 numbers" in err


def test_maps_directory_baked_for_another_mesh_is_warned(tmp_path):
    from warpbump.baking.baker import bake
    from warpbump.config import BakeConfig
    from warpbump.geometry import procedural
    from warpbump.io.maps import save_maps

    plane = procedural.plane(1.0, 2)  # 8 triangles; the scene shades a sphere
    save_maps(bake(plane, plane, BakeConfig(size=16, maps=("height", "normal_tangent"))), tmp_path / "maps")
    scene_file = tmp_path / "s.toml"
    scene_file.write_text('[meshes.low]\ngenerator = "sphere"\n\n[maps]\ndirectory = "maps"\n')
    said = []
    run_scene(
        load_scene(scene_file),
        RunOptions(out_dir=tmp_path / "out", size=(8, 6), samples=1, modes=("normal",)),
        progress=said.append,
    )
    assert any(m.startswith("warning:") and "8 triangles" in m for m in said), said


def test_scene_renders_what_the_api_renders_from_an_in_memory_bake(tmp_path):
    """The scene runner (bake → files → read back → render → PNG) against the same bake and
    render through the API with no files in between (`SurfaceMaps.from_mapset`): the written
    renders are the API's pixels, to the 16-bit maps' quantisation and 8-bit sRGB rounding."""
    import dataclasses

    from warpbump.baking.baker import bake
    from warpbump.config import Camera, Light
    from warpbump.encoding import linear_to_srgb
    from warpbump.scene.run import build_mesh
    from warpbump.shading.renderer import Renderer, SurfaceMaps

    scene = load_scene("scenes/showcase.toml")
    modes = ("normal", "bump", "pom")
    run_scene(scene, RunOptions(out_dir=tmp_path, size=(64, 48), samples=1, bake_size=64, modes=modes))
    meshes = {name: build_mesh(spec) for name, spec in scene.meshes.items()}
    config = dataclasses.replace(scene.bake.config, size=64, height=None, device="cpu")
    maps = bake(meshes[scene.bake.high], meshes[scene.bake.low], config)
    renderer = Renderer(meshes[scene.render.mesh], SurfaceMaps.from_mapset(maps), device="cpu")
    output = dataclasses.replace(scene.output, width=64, height=48, samples=1)
    camera = Camera(**scene.cameras[0].camera_kwargs(output)[0])
    lights = [Light(**spec.light_kwargs()) for spec in scene.lights]
    for mode in modes:
        config = dataclasses.replace(scene.render.shade_config(mode, scene.material), device="cpu")
        api = renderer.render(camera, lights, config)
        expected = np.floor(np.clip(linear_to_srgb(api.color), 0, 1) * 255 + 0.5)
        written = read_image(tmp_path / "renders" / f"{scene.cameras[0].name}_{mode}.png") * 255
        diff = np.abs(written - expected)
        assert np.isfinite(api.depth).mean() > 0.3
        assert diff.mean() < 0.2 and (diff <= 2).mean() > 0.995, (mode, diff.mean(), diff.max())


def test_every_bake_setting_and_the_size_override_invalidate_the_cached_maps(tmp_path):
    """The scene's map cache key changes with each `[bake]` field, the --bake-size override and
    the meshes' parameters; a rerun with another --bake-size bakes again at that size."""
    import dataclasses

    from warpbump.config import BakeConfig
    from warpbump.scene.run import _bake_key
    from warpbump.scene.spec import BakeSpec, MeshSpec

    scene = load_scene("scenes/showcase.toml")
    base = _bake_key(scene, RunOptions())
    other = {bool: lambda v: not v, int: lambda v: v + 1, float: lambda v: v * 1.5}
    changed = {
        "high": "low", "low": "high", "cage": "low", "height": 7, "front": 0.5, "rear": 0.5,
        "policy": "outermost", "high_normals": "face", "maps": ("height",), "padding": 2,
        "green": "dx", "tangent_basis": "averaged_tbn", "device": "cuda:0", "chunk_rows": 8,
        "threads": 1, "bvh_constructor": "median", "bvh_leaf_size": 4, "samples": 4,
        "ray_normals": "mesh", "height_range": 99.0, "groups": "name", "ao_distance": 0.5, "ao_spread": 45.0,
        "thickness_distance": 0.5, "curvature_range": 3.0,
    }  # fmt: skip
    for f in dataclasses.fields(BakeSpec) + dataclasses.fields(BakeConfig):
        if f.name == "config":
            continue
        in_config = f.name not in {g.name for g in dataclasses.fields(BakeSpec)}
        value = getattr(scene.bake.config if in_config else scene.bake, f.name)
        new = changed[f.name] if f.name in changed else other[type(value)](value)
        if in_config:
            bake = dataclasses.replace(
                scene.bake, config=dataclasses.replace(scene.bake.config, **{f.name: new})
            )
        else:
            bake = dataclasses.replace(scene.bake, **{f.name: new})
        assert _bake_key(dataclasses.replace(scene, bake=bake), RunOptions()) != base, f.name
    assert _bake_key(scene, RunOptions(bake_size=64)) != base
    assert _bake_key(scene, RunOptions(bake_size=64)) != _bake_key(scene, RunOptions(bake_size=96))
    low = scene.meshes["low"]
    params = {**dict(low.params), "rings": 33}
    meshes = {**scene.meshes, "low": dataclasses.replace(low, params=tuple(params.items()))}
    assert (
        isinstance(low, MeshSpec)
        and _bake_key(dataclasses.replace(scene, meshes=meshes), RunOptions()) != base
    )
    # end to end: the override reaches the cache
    options = RunOptions(out_dir=tmp_path, size=(32, 24), samples=1, bake_size=32, modes=("normal",))
    assert run_scene(scene, options)["maps"]["source"] == "bake"
    bigger = run_scene(scene, dataclasses.replace(options, bake_size=48))
    assert bigger["maps"]["source"] == "bake"
    assert read_image(tmp_path / "maps" / "normal_tangent.png").shape == (48, 48, 3)
    assert run_scene(scene, dataclasses.replace(options, bake_size=48))["maps"]["source"] == "bake (reused)"


def test_sinusoid_height_field_is_the_documented_formula(tmp_path):
    """h = 0.5 + 0.5·sin(2π·pu·col/size)·cos(2π·pv·row/size), written out here, for unequal
    periods (a transposed field would swap the waves across u and down v)."""
    from warpbump.scene.run import height_field

    path = tmp_path / "s.toml"
    path.write_text(
        '[meshes.m]\ngenerator = "plane"\n[maps]\nheight = "sinusoid"\nsize = 32\nperiods = [3, 1]\n'
    )
    h = height_field(load_scene(path).maps.height)
    row, col = np.mgrid[:32, :32]
    expected = 0.5 + 0.5 * np.sin(2 * np.pi * 3 * col / 32) * np.cos(2 * np.pi * 1 * row / 32)
    np.testing.assert_allclose(h, expected, atol=1e-6)
