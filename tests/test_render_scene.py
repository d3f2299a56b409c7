"""Every shipped scene runs end to end (at a reduced size) and writes what it promises."""

from __future__ import annotations

import json

import numpy as np

from warpbump.cli import main
from warpbump.io.images import read_image
from warpbump.render_scene import RunOptions, run_scene
from warpbump.scene import load_scene
from warpbump.shade import ShadingMode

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
    from warpbump import procedural
    from warpbump.bake import BakeConfig, bake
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
