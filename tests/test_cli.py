"""The command line as a user meets it: outputs, one-line errors, exit codes, no partial files."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import warp as wp

from warpbump.cli.main import main
from warpbump.geometry import procedural
from warpbump.io.images import read_image, read_image_raw, write_image
from warpbump.io.meshes import load_mesh, save_mesh


@pytest.fixture
def meshes(tmp_path):
    box = save_mesh(procedural.box(), tmp_path / "box.obj")
    low = save_mesh(procedural.plane(1.0, 2), tmp_path / "low.obj")
    high_mesh = procedural.plane(1.0, 16)
    z = 0.01 * np.sin(6 * high_mesh.positions[:, 0])
    high = save_mesh(
        high_mesh.replace(positions=high_mesh.positions + np.c_[0 * z, 0 * z, z], corner_normals=None),
        tmp_path / "high.ply",
    )
    return {"box": box, "low": low, "high": high}


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *needles):
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_info_reports_charts_and_overlaps(capsys, meshes):
    code, out, _ = run(capsys, "info", meshes["box"], "--size", 128)
    assert code == 0
    assert "12 triangles" in out and "6 chart(s)" in out and "overlaps   0 texels" in out
    code, out, _ = run(capsys, "info", meshes["box"], "--size", 128, "--json")
    report = json.loads(out)
    assert report["uv"]["charts"] == 6 and report["tangent_frame"]["zero_or_nonfinite_tangents"] == 0


def test_info_flags_mirrored_overlap_and_missing_uvs(capsys, tmp_path):
    path = save_mesh(procedural.plane(1.0, 4, mirrored_u=True), tmp_path / "m.obj")
    code, out, _ = run(capsys, "info", path, "--size", 64, "--json")
    report = json.loads(out)
    assert report["uv"]["overlaps"]["texels"] > 0
    assert report["uv"]["overlaps"]["chart_pairs"][0]["kind"] == "mirrored"
    stl = save_mesh(procedural.box(), tmp_path / "b.stl")
    code, out, _ = run(capsys, "info", stl)
    assert code == 0 and "no texture coordinates" in out
    code, out, _ = run(capsys, "info", stl, "--auto-uv", "--size", 64)
    assert code == 0 and "(xatlas)" in out


def test_normals_from_height_file_and_demo(capsys, tmp_path):
    h = np.zeros((32, 32), np.float32)
    write_image(tmp_path / "flat.png", h, bit_depth=16)
    code, out, _ = run(
        capsys, "normals-from-height", tmp_path / "flat.png", "--out", tmp_path / "n.png", "--bit-depth", 8
    )
    assert code == 0 and "32×32" in out
    data, info = read_image_raw(tmp_path / "n.png")
    assert info["bit_depth"] == 8 and (data.reshape(-1, 3) == [128, 128, 255]).all()
    code, _, _ = run(capsys, "normals-from-height", "--demo", "--out", tmp_path / "d.exr", "--green", "dx")
    assert code == 0 and read_image(tmp_path / "d.exr").shape == (512, 512, 3)


def test_bake_writes_every_map(capsys, tmp_path, meshes):
    out_dir = tmp_path / "maps"
    code, out, err = run(
        capsys,
        "bake",
        "--high",
        meshes["high"],
        "--low",
        meshes["low"],
        "--out",
        out_dir,
        "--size",
        32,
        "--samples",
        2,
        "--front",
        0.05,
        "--rear",
        0.05,
        "--quiet",
    )
    assert code == 0 and "miss 0.000%" in out and "Mrays/s" in out and "warning" not in err
    # the summary's numbers add up: the rate is the rays over the tracing time it names
    import re

    m = re.search(r"([\d.]+) Mrays in ([\d.]+) s \(([\d.]+) Mrays/s over its ([\d.]+) s of tracing\)", out)
    assert m, out
    info = json.loads((out_dir / "bake.json").read_text())
    rays, seconds = info["rays_cast"], info["seconds"]
    assert info["mrays_per_second"] == pytest.approx(rays / 1e6 / seconds["texels"], rel=1e-9)
    assert m.groups() == (
        f"{rays / 1e6:.2f}",
        f"{seconds['total']:.2f}",
        f"{info['mrays_per_second']:.2f}",
        f"{seconds['texels']:.2f}",
    )
    assert seconds["texels"] <= seconds["total"]
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == [
        "bake.json",
        "coverage.png",
        "height.exr",
        "height_normalized.png",
        "low_with_tangents.glb",
        "miss.png",
        "normal_object.png",
        "normal_tangent.png",
    ]
    info = json.loads((out_dir / "bake.json").read_text())
    assert info["settings"]["samples"] == 2 and info["coverage_percent"] == 100.0
    assert info["rays_cast"] == 32 * 32 * 4 * 2
    lo, hi = info["height_range"]
    assert -0.0101 < lo < -0.009 and 0.009 < hi < 0.0101
    h = read_image(out_dir / "height.exr")
    assert h.shape == (32, 32) and np.abs(h).max() <= 0.0101


@pytest.fixture(scope="module")
def mirrored_pair(tmp_path_factory):
    """A bumpy sphere (PLY, analytic normals) 1.05× outside a low UV sphere with a mirrored chart
    (OBJ), and the API bake of the loaded files with the settings of `ROUND_TRIP_ARGS`."""
    from subjects import mirrored_sphere

    from warpbump.baking.baker import bake
    from warpbump.config import BakeConfig
    from warpbump.io.meshes import load_mesh

    d = tmp_path_factory.mktemp("pair")
    high = procedural.bumpy_sphere(48, 96)
    low_path = save_mesh(mirrored_sphere(12, 24), d / "low.obj")
    high_path = save_mesh(high.replace(positions=high.positions * 1.05), d / "high.ply")
    config = BakeConfig(size=40, height=24, samples=2, front=0.12, rear=0.01, padding=3, device="cpu")
    maps = bake(load_mesh(high_path), load_mesh(low_path), config)
    return {"low": low_path, "high": high_path, "maps": maps}


ROUND_TRIP_ARGS = ["--size", 40, "--height-px", 24, "--samples", 2, "--front", 0.12, "--rear", 0.01]


def quantise(x: np.ndarray, bits: int) -> np.ndarray:
    """CONVENTIONS.md's quantisation: floor(clip(x, 0, 1)·(2ᵇ − 1) + 0.5 + 1/64), in float64."""
    return np.floor(np.clip(np.asarray(x, np.float64), 0, 1) * (2**bits - 1) + 0.5 + 1 / 64)


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("green", ["gl", "dx"])
def test_bake_files_read_back_as_the_in_memory_bake(capsys, tmp_path, mirrored_pair, green, bits):
    """CLI bake → files → load_maps → shade, against the API bake of the same inputs: the PNGs
    hold exactly CONVENTIONS.md's encoding (green flipped for DX in the tangent map only), the
    sidecar records every setting, both height files give the EXR's heights, and the maps
    read back shade like the in-memory ones."""
    from warpbump.config import Camera, Light, ShadeConfig
    from warpbump.io.maps import load_maps
    from warpbump.io.meshes import load_mesh
    from warpbump.shading.renderer import Renderer, SurfaceMaps

    mem = mirrored_pair["maps"]
    out = tmp_path / "maps"
    argv = ["bake", "--high", mirrored_pair["high"], "--low", mirrored_pair["low"], "--out", out]
    code, _, err = run(
        capsys, *argv, *ROUND_TRIP_ARGS, "--padding", 3, "--green", green, "--bit-depth", bits, "--quiet"
    )
    assert code == 0 and "warning" not in err
    # the files, sample by sample
    tangent, t_info = read_image_raw(out / "normal_tangent.png")
    obj, o_info = read_image_raw(out / "normal_object.png")
    assert t_info["bit_depth"] == o_info["bit_depth"] == bits and tangent.shape == (24, 40, 3)
    expected = quantise(mem.normal_tangent * 0.5 + 0.5, bits)
    if green == "dx":
        expected[..., 1] = quantise(0.5 - mem.normal_tangent[..., 1] * 0.5, bits)
    assert np.abs(tangent.astype(np.float64) - expected).max() <= 1  # float32 rounding of n/2 + 1/2
    assert (tangent.astype(np.float64) == expected).mean() > 0.99
    assert np.abs(obj.astype(np.float64) - quantise(mem.normal_object * 0.5 + 0.5, bits)).max() <= 1
    np.testing.assert_array_equal(read_image(out / "height.exr"), mem.height)
    assert (read_image_raw(out / "coverage.png")[0] == np.choose(mem.coverage, [0, 255, 128])).all()
    assert (read_image_raw(out / "miss.png")[0] == mem.miss * 255).all()
    # the sidecar: every setting as given or derived, and the files it lists
    info = json.loads((out / "bake.json").read_text())
    assert info["green"] == green and info["settings"]["green"] == green
    settings = info["settings"]
    for key, value in {
        "size": 40, "height": 24, "samples": 2, "front": 0.12, "rear": 0.01, "policy": "nearest",
        "padding": 3, "maps": ["normal_tangent", "normal_object", "height", "coverage", "miss"],
        "cage": False, "ignore_backfaces": False, "closest_if_miss": False, "high_normals": "auto",
        "tangent_basis": "mikktspace", "auto_uv": False,
    }.items():  # fmt: skip
        assert settings[key] == value, key
    assert info["width"] == 40 and info["height"] == 24 and info["samples_per_texel"] == 4
    assert info["low"]["triangles"] == load_mesh(mirrored_pair["low"]).n_faces
    assert sorted(info["files"]) == sorted(p.name for p in out.iterdir())
    h = info["height_normalized"]
    assert [h["min"], h["max"]] == info["height_range"] and h["scale"] == pytest.approx(h["max"] - h["min"])
    h01 = read_image(out / h["file"])
    covered = mem.coverage > 0
    step = h["scale"] / 65535
    np.testing.assert_allclose((h["scale"] * (h01 - h["mid_level"]))[covered], mem.height[covered], atol=step)
    # read back: decoded normals within the quantisation, heights exact
    back = load_maps(out)
    ref = SurfaceMaps.from_mapset(mem)
    tol = {8: 0.5, 16: 0.005}[bits]  # degrees: half a step of 2/255 or 2/65535 in each channel
    assert angle_deg(back.normal_tangent, ref.normal_tangent).max() < tol
    assert angle_deg(back.normal_object, ref.normal_object).max() < tol
    np.testing.assert_array_equal(back.height, ref.height)
    assert (back.scale, back.mid_level, back.wrap) == (ref.scale, ref.mid_level, ref.wrap)
    # the normalised PNG with the sidecar's range instead of the EXR: the same heights
    (out / "height.exr").unlink()
    info["files"].remove("height.exr")
    (out / "bake.json").write_text(json.dumps(info))
    png = load_maps(out)
    np.testing.assert_allclose(png.scale * (png.height - png.mid_level), mem.height, atol=step)
    # shading with the maps read back is shading with the bake's own
    low = load_mesh(mirrored_pair["low"])
    cam = Camera(position=(0.4, -2.2, 1.2), target=(0, 0, 0), fov=40, width=48, height=36)
    lights = [Light(direction=(0.6, -0.5, 0.6))]
    cfg = ShadeConfig(mode="normal", device="cpu")
    a = Renderer(low, back, device="cpu").render(cam, lights, cfg)
    b = Renderer(low, ref, device="cpu").render(cam, lights, cfg)
    hit = np.isfinite(b.depth)
    assert hit.mean() > 0.3
    assert angle_deg(a.normal[hit], b.normal[hit]).max() < 2 * tol + 0.01
    # the low mesh written beside the maps carries the maps' frame: shaded from its own TANGENT
    # (mirrored chart included) it gives the picture of the OBJ with MikkTSpace's
    glb = load_mesh(out / "low_with_tangents.glb")
    assert glb.has_tangents and glb.n_faces == low.n_faces
    assert info["tangents"] == {"basis": "mikktspace", "file_has_tangents": False}
    c = Renderer(glb, back, device="cpu").render(cam, lights, cfg)
    assert np.array_equal(np.isfinite(c.depth), hit)
    assert angle_deg(c.normal[hit], a.normal[hit]).max() < 1e-3


def angle_deg(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("...i,...i", a, b)))


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["info", "{missing}"], ["not found"]),
        (["info", "{corrupt}"], ["cannot read mesh"]),
        (["info", "{nan}"], ["NaN"]),
        (["info", "{empty}"], ["no faces"]),
        (["bake", "--high", "{empty}", "--low", "{low}", "--out", "{out}"], ["no faces"]),
        (["bake", "--high", "{high}", "--low", "{nouv}", "--out", "{out}"], ["no texture coordinates"]),
        (["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--front", "0"], ["front", "> 0"]),
        (["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--cage", "{box}"], ["topology"]),
        (["normals-from-height", "{missing}", "--out", "{out}.png"], ["not found"]),
        (["normals-from-height", "--demo", "--out", "{tmp}/no/such/dir/n.png"], ["does not exist"]),
        (["normals-from-height", "--demo", "--out", "{tmp}/n.jpg"], ["unsupported"]),
        (["normals-from-height", "--demo", "--out", "{tmp}/n.png", "--strength", "nan"], ["strength"]),
        (["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--size", "-1"], ["at least 1"]),
        (["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--height-px", "0"], ["height"]),
        (
            ["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--padding", "none"],
            ["--padding"],
        ),
        (
            ["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--samples", "3"],
            ["invalid choice"],
        ),
        (["check", "{box}", "--report", "/proc/warpbump-r.json"], ["cannot write"]),
        (["check", "{box}", "--mid-level", "0.5"], ["needs --height"]),
        (["check", "{box}", "--report", "{tmp}/r.json", "--save-mesh", "{tmp}/m.xyz"], ["unsupported"]),
        (["render", "scenes/bricks.toml", "--out", "/proc/warpbump-r"], ["cannot create"]),
        (["render", "scenes/bricks.toml", "--out", "{out}", "--samples", "0"], ["--samples"]),
        (["render", "scenes/bricks.toml", "--out", "{out}", "--device", "cuda:7"], ["device"]),
        (["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--dither"], ["8-bit"]),
        (
            ["bake", "--high", "{high}", "--low", "{low}", "--out", "{out}", "--horizon-distance", "4"],
            ["horizon"],
        ),
        (["normals-from-height", "--demo", "--out", "{tmp}/n.exr", "--bit-depth", "8"], ["PNG output only"]),
        (
            ["shade", "{low}", "--maps", "{tmp}", "--out", "{tmp}/s.png", "--ortho", "2", "--fov", "30"],
            ["--fov"],
        ),
        (["render", "scenes/bricks.toml", "--out", "{out}", "--samples", "3"], ["invalid choice"]),
        (["demo", "--out", "{out}", "--bake-size", "0"], ["--bake-size"]),
        (["info", "{short}"], ["line 2", "needs 3 numbers"]),
        (["check", "{box}", "--height", "{tmp}/h.png", "--scale", "nan"], ["--scale", "finite"]),
        (["render", "{tmp}"], ["directory"]),
        (["check", "{box}", "--report", "{tmp}/r.json", "--screenshot", "{tmp}/s.gif"], ["PNG"]),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(capsys, tmp_path, meshes, argv, needles):
    (tmp_path / "corrupt.obj").write_text("v 0 0 zero\n")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "empty.obj").write_text("# no faces\nv 0 0 0\n")
    (tmp_path / "short.obj").write_text("v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n")
    nouv = save_mesh(procedural.plane(1.0, 2).replace(corner_uvs=None), tmp_path / "nouv.obj")
    subst = {
        "missing": tmp_path / "missing.obj",
        "corrupt": tmp_path / "corrupt.obj",
        "nan": tmp_path / "nan.obj",
        "empty": tmp_path / "empty.obj",
        "short": tmp_path / "short.obj",
        "nouv": nouv,
        "out": tmp_path / "out",
        "tmp": tmp_path,
        **meshes,
    }
    before = sorted(p.name for p in tmp_path.iterdir())
    code, _, err = run(capsys, *[a.format(**subst) for a in argv])
    assert_one_line_error(code, err, *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written, no temp files


def test_bake_warns_when_the_meshes_do_not_meet(capsys, tmp_path, meshes):
    """A high mesh placed away from the low one: the bake finishes (its maps are honest, every
    texel marked missed) but the user is told why they are empty, on stderr."""
    far = save_mesh(
        procedural.plane(1.0, 4).replace(positions=procedural.plane(1.0, 4).positions + [0, 0, 5]),
        tmp_path / "far.obj",
    )
    code, out, err = run(
        capsys,
        "bake",
        "--high",
        far,
        "--low",
        meshes["low"],
        "--out",
        tmp_path / "m",
        "--size",
        16,
        "--quiet",
    )
    assert code == 0 and "miss 100.000%" in out
    assert "warning: every ray missed the high mesh" in err and "Traceback" not in err
    assert json.loads((tmp_path / "m" / "bake.json").read_text())["warnings"]


@pytest.mark.parametrize("module", ["warpbump", "warpbump.cli.main"])
def test_console_script_has_no_traceback(tmp_path, module):
    """`python -m warpbump` as a separate process: clean one-line error and exit code 2."""
    proc = subprocess.run(
        [sys.executable, "-m", module, "info", str(tmp_path / "nope.obj")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "not found" in proc.stderr
    assert proc.stdout == ""


@pytest.mark.no_cuda  # allowed to skip on a CUDA machine (tests/conftest.py)
@pytest.mark.skipif(wp.is_cuda_available(), reason="checks the message of a machine without CUDA")
def test_cuda_on_a_machine_without_it_is_one_line(tmp_path):
    """Warp's CUDA probe prints driver errors on fd 2 of a CPU-only machine: not reached."""
    height = tmp_path / "h.exr"
    write_image(height, np.zeros((4, 4), np.float32))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "warpbump.cli.main",
            "normals-from-height",
            str(height),
            "--out",
            str(tmp_path / "n.png"),
            "--device",
            "cuda",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "no CUDA device" in proc.stderr and not (tmp_path / "n.png").exists()


def test_sigterm_mid_write_leaves_no_staging_folder(tmp_path, meshes):
    """A SIGTERM that lands while the maps are being written (here: sent by the writer itself
    after its first file) exits with status 143 and takes the half-written staging folder away."""
    script = f"""
import os, signal, sys
import warpbump.io.maps as maps
from warpbump.cli.main import main

real = maps.write_image
def write_then_terminate(*args, **kwargs):
    real(*args, **kwargs)
    os.kill(os.getpid(), signal.SIGTERM)
maps.write_image = write_then_terminate
sys.exit(main(["bake", "--high", {str(meshes["high"])!r}, "--low", {str(meshes["low"])!r},
               "--out", {str(tmp_path / "maps")!r}, "--size", "16", "--quiet"]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 143 and "terminated" in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.obj", "high.ply", "low.obj"]


def test_failed_shade_keeps_the_existing_image(capsys, tmp_path, meshes):
    """An AOV path that cannot be written is refused before rendering; the image already at
    --out stays as it was and nothing new appears."""
    maps_dir = tmp_path / "maps"
    code, _, _ = run(capsys, "bake", "--high", meshes["high"], "--low", meshes["low"], "--out", maps_dir)
    assert code == 0
    (tmp_path / "a.png").write_bytes(b"the user's picture")
    (tmp_path / "a_normal.exr").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = ["shade", meshes["low"], "--maps", maps_dir, "--out", tmp_path / "a.png", "--size", "16x12"]
    code, _, err = run(capsys, *argv, "--aovs")
    assert_one_line_error(code, err, "a_normal.exr", "directory")
    assert (tmp_path / "a.png").read_bytes() == b"the user's picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    (tmp_path / "a_normal.exr").rmdir()
    code, _, _ = run(capsys, *argv, "--aovs")
    assert code == 0 and read_image(tmp_path / "a.png").shape == (12, 16, 3)
    assert read_image(tmp_path / "a_normal.exr").shape == (12, 16, 3)


def test_shade_warns_when_the_maps_were_baked_for_another_mesh(capsys, tmp_path, meshes):
    maps_dir = tmp_path / "maps"
    bake = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--out", maps_dir, "--quiet"]
    assert run(capsys, *bake, "--size", 16)[0] == 0
    shade = ["--maps", maps_dir, "--out", tmp_path / "s.png", "--size", "16x12", "--mode", "normal"]
    code, _, err = run(capsys, "shade", meshes["low"], *shade)
    assert code == 0 and "warning" not in err
    code, _, err = run(capsys, "shade", meshes["box"], *shade)  # 12 triangles, baked for 8
    assert code == 0 and "warning" in err and "8 triangles" in err and "has 12" in err


def test_rebake_with_fewer_maps_leaves_no_stale_map_in_use(capsys, tmp_path, meshes):
    """Maps left in a directory by an earlier bake are not read with a later one's (bake.json
    lists its files), and maps of different sizes in one directory are an error."""
    from warpbump.io.maps import load_maps

    maps_dir = tmp_path / "maps"
    bake = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--out", maps_dir, "--quiet"]
    assert run(capsys, *bake, "--size", 32, "--maps", "height", "horizon")[0] == 0
    assert load_maps(maps_dir).horizon is not None
    assert run(capsys, *bake, "--size", 16, "--maps", "height")[0] == 0
    assert (maps_dir / "horizon_0_3.exr").exists()  # the earlier bake's file is still there ...
    maps = load_maps(maps_dir)
    assert maps.horizon is None and maps.height.shape == (16, 16)  # ... and not used
    code, _, err = run(
        capsys, "shade", meshes["low"], "--maps", maps_dir, "--out", tmp_path / "s.png", "--mode", "horizon"
    )
    assert_one_line_error(code, err, "horizon")
    (maps_dir / "bake.json").unlink()  # without the list every file counts: sizes must agree
    code, _, err = run(capsys, "shade", meshes["low"], "--maps", maps_dir, "--out", tmp_path / "s.png")
    assert_one_line_error(code, err, "32×32", "16×16")


def test_bake_auto_uv_saves_the_unwrapped_low_mesh(capsys, tmp_path, meshes):
    """`--auto-uv` bakes into an xatlas atlas and writes the low mesh with it, so the maps can
    be used: shading that mesh works, shading the UV-less original is a clear error."""
    nouv = save_mesh(procedural.uv_sphere(1.0, 8, 16).replace(corner_uvs=None), tmp_path / "nouv.obj")
    high = save_mesh(procedural.bumpy_sphere(rings=32, segments=64), tmp_path / "high.obj")
    maps_dir = tmp_path / "maps"
    code, out, _ = run(
        capsys, "bake", "--high", high, "--low", nouv, "--out", maps_dir, "--size", 64, "--auto-uv", "--quiet"
    )
    assert code == 0 and "low_unwrapped.obj" in out
    info = json.loads((maps_dir / "bake.json").read_text())
    assert "low_unwrapped.obj" in info["files"] and info["low"]["uv_source"] == "xatlas"
    shade = ["shade", "--maps", maps_dir, "--out", tmp_path / "s.png", "--size", "24x18"]
    assert run(capsys, shade[0], maps_dir / "low_unwrapped.obj", *shade[1:])[0] == 0
    code, _, err = run(capsys, shade[0], nouv, *shade[1:])
    assert_one_line_error(code, err, "no texture coordinates", "low_unwrapped.obj")


def test_render_into_a_blocked_layout_is_a_one_line_error(capsys, tmp_path):
    """A file where the scene's renders/ directory goes: exit 2, no traceback."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "renders").write_text("in the way")
    code, _, err = run(
        capsys, "render", "scenes/bricks.toml", "--out", out, "--size", "8x6", "--modes", "normal"
    )
    assert_one_line_error(code, err, "renders", "in the way")


def test_out_of_memory_is_a_one_line_error(capsys, monkeypatch, meshes):
    """A job too big for the machine's memory (numpy's MemoryError) ends in one line, exit 2."""
    import warpbump.cli.main as cli

    def too_big(*_args, **_kwargs):
        np.empty((1 << 62,), np.uint8)  # numpy refuses at once: it can never be allocated

    monkeypatch.setitem(cli.COMMANDS, "info", too_big)
    code, _, err = run(capsys, "info", meshes["box"])
    assert_one_line_error(code, err, "out of memory")


def test_unwritable_bake_output_fails_before_baking(capsys, monkeypatch, tmp_path, meshes):
    """An output place that cannot be written is refused before the (long) bake starts."""
    import os

    import warpbump.baking.baker

    def no_bake(*_args, **_kwargs):
        raise AssertionError("the bake ran before the output was checked")

    monkeypatch.setattr(warpbump.baking.baker, "bake", no_bake)
    bake = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--quiet", "--out"]
    code, _, err = run(capsys, *bake, meshes["box"] / "maps")
    assert_one_line_error(code, err, "is not a directory")
    real_access = os.access
    monkeypatch.setattr(
        os, "access", lambda p, mode: False if str(p) == str(tmp_path) else real_access(p, mode)
    )
    code, _, err = run(capsys, *bake, tmp_path / "new" / "maps")
    assert_one_line_error(code, err, "read-only")
    assert not (tmp_path / "new").exists()


def test_cli_defaults_are_the_api_defaults(capsys, tmp_path, meshes):
    """A horizon bake without --horizon-distance records BakeConfig's own default."""
    from warpbump.config import BakeConfig

    out = tmp_path / "maps"
    argv = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--out", out, "--size", 16]
    code, _, _ = run(capsys, *argv, "--maps", "height", "horizon", "--quiet")
    assert code == 0
    settings = json.loads((out / "bake.json").read_text())["settings"]
    default = BakeConfig()
    for key in ("horizon_distance", "horizon_directions", "samples", "policy", "high_normals"):
        assert settings[key] == getattr(default, key), key


def test_shade_png_is_the_srgb_encoding_of_the_linear_exr(capsys, tmp_path, meshes):
    from warpbump.encoding import linear_to_srgb

    maps = tmp_path / "maps"
    bake = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--out", maps, "--size", 32, "--quiet"]
    assert run(capsys, *bake)[0] == 0
    shade = ["shade", meshes["low"], "--maps", maps, "--mode", "pom", "--camera", "0,-1.5,1.2"]
    assert run(capsys, *shade, "--out", tmp_path / "a.png")[0] == 0
    assert run(capsys, *shade, "--out", tmp_path / "a.exr")[0] == 0
    png, linear = read_image(tmp_path / "a.png"), read_image(tmp_path / "a.exr")
    assert linear.std() > 0.02  # a picture, not a blank
    np.testing.assert_allclose(png, linear_to_srgb(np.clip(linear, 0, 1)), atol=0.6 / 255 + 2e-3)


@pytest.mark.parametrize(
    ("flag", "setting"),
    [("--closest-if-miss", "closest_if_miss"), ("--ignore-backfaces", "ignore_backfaces")],
)
def test_each_bake_switch_sets_its_own_setting(capsys, tmp_path, meshes, flag, setting):
    out = tmp_path / "maps"
    code, _, err = run(capsys, "bake", "--high", meshes["high"], "--low", meshes["low"], "--out", out,
                       "--size", 16, "--quiet", flag)  # fmt: skip
    assert code == 0, err
    settings = json.loads((out / "bake.json").read_text())["settings"]
    others = {"closest_if_miss", "ignore_backfaces"} - {setting}
    assert settings[setting] is True and all(settings[o] is False for o in others)
    assert (out / "fallback.png").exists() == (setting == "closest_if_miss")


def test_shade_aovs_hold_the_passes_they_name(capsys, tmp_path, meshes):
    """Each AOV file holds its own pass, as the API's `Image` has it."""
    from warpbump.config import Camera, Light, ShadeConfig
    from warpbump.io.maps import load_maps
    from warpbump.shading.renderer import shade

    maps_dir = tmp_path / "maps"
    assert run(capsys, "bake", "--high", meshes["high"], "--low", meshes["low"], "--out", maps_dir,
               "--size", 16, "--quiet")[0] == 0  # fmt: skip
    eye, target = (0.2, -0.9, 1.0), (0.0, 0.0, 0.0)  # the 1×1 plane fills most of the frame
    code, _, err = run(capsys, "shade", meshes["low"], "--maps", maps_dir, "--out", tmp_path / "a.exr",
                       "--size", "20x14", "--camera", "0.2,-0.9,1.0", "--target", "0,0,0",
                       "--light", "0.5,-0.3,1", "--mode", "pom", "--aovs")  # fmt: skip
    assert code == 0, err
    camera = Camera(position=eye, target=target, width=20, height=14)
    ref = shade(load_mesh(meshes["low"]), load_maps(maps_dir), camera, [Light(direction=(0.5, -0.3, 1.0))],
                ShadeConfig(mode="pom"))  # fmt: skip
    assert ref.hit.mean() > 0.2
    np.testing.assert_allclose(read_image(tmp_path / "a.exr"), ref.color, atol=1e-6)
    np.testing.assert_allclose(
        read_image(tmp_path / "a_depth.exr"), np.where(ref.hit, ref.depth, 0), atol=1e-5
    )
    np.testing.assert_allclose(read_image(tmp_path / "a_normal.exr"), ref.normal, atol=1e-6)
    uv = read_image(tmp_path / "a_uv.exr")
    np.testing.assert_allclose(uv[..., :2], ref.uv, atol=1e-6)
    assert (uv[..., 2] == 0).all()
    np.testing.assert_allclose(read_image(tmp_path / "a_shadow.exr"), ref.shadow, atol=1e-6)


def test_bake_reads_a_y_up_low_and_records_it(capsys, tmp_path, meshes):
    """The low plane exported Y-up ((x, y, z) → (x, z, −y): it stands upright) misses the Z-up
    high everywhere; with --low-up y it is read lying flat again, and bake.json says so."""
    from warpbump.io.meshes import load_mesh

    flat = load_mesh(meshes["low"])
    p = flat.positions
    upright = save_mesh(
        flat.replace(positions=np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)), tmp_path / "up.obj"
    )
    base = ("bake", "--high", meshes["high"], "--size", 16, "--front", 0.05, "--rear", 0.05, "--quiet")
    code, _, err = run(capsys, *base, "--low", upright, "--out", tmp_path / "a")
    assert code == 0 and "--low-up y" in err
    code, _, err = run(capsys, *base, "--low", upright, "--low-up", "y", "--out", tmp_path / "b")
    info = json.loads((tmp_path / "b" / "bake.json").read_text())
    assert code == 0 and "warning" not in err and info["miss_percent"] == 0.0
    assert (info["low"]["up"], info["high"]["up"]) == ("y", "z")


def test_a_glb_low_bakes_in_its_own_tangents_and_writes_them_back(capsys, tmp_path, mirrored_pair):
    """load → bake → write → load: a Y-up GLB low whose TANGENT differs from MikkTSpace (7° on
    every other face) bakes in the file's frame with a warning that says so, and the
    low_with_tangents.glb written beside the maps holds the same tangents (to 1e-6), UVs and
    positions, Y-up like its source; --tangents file on an OBJ is a one-line error."""
    from test_mesh import _with_file_tangents

    from warpbump.io.meshes import load_mesh

    low = _with_file_tangents(load_mesh(mirrored_pair["low"]), 7.0)
    glb = save_mesh(low, tmp_path / "low.glb", up="y")
    argv = ["bake", "--high", mirrored_pair["high"], *ROUND_TRIP_ARGS, "--quiet"]
    code, _, err = run(capsys, *argv, "--low", glb, "--low-up", "y", "--out", tmp_path / "maps")
    assert code == 0 and "differ from MikkTSpace" in err and "follow the file's" in err
    source = load_mesh(glb, up="y")
    written = load_mesh(tmp_path / "maps" / "low_with_tangents.glb", up="y")
    assert written.n_faces == source.n_faces
    np.testing.assert_allclose(written.corner_tangents, source.corner_tangents, atol=1e-6)
    np.testing.assert_allclose(written.corner_uvs, source.corner_uvs, atol=1e-6)
    np.testing.assert_allclose(written.corner_positions(), source.corner_positions(), atol=1e-6)
    info = json.loads((tmp_path / "maps" / "bake.json").read_text())
    assert info["tangents"]["basis"] == "file" and info["tangents"]["file_vs_mikktspace"]["over_1deg"] > 0
    code, out, _ = run(capsys, "info", glb, "--json")
    frame = json.loads(out)["tangent_frame"]
    assert (
        frame["source"] == "file"
        and frame["corners_off_mikktspace"] == info["tangents"]["file_vs_mikktspace"]["over_1deg"]
    )
    # the maps shade on the mesh that carries their frame, and refuse one that does not
    maps, shot = tmp_path / "maps", ("--size", "32x24", "--mode", "normal")
    code, _, err = run(
        capsys, "shade", glb, "--maps", maps, "--out", tmp_path / "a.png", *shot, "--mesh-up", "y"
    )
    assert code == 0 and (tmp_path / "a.png").exists(), err
    obj = mirrored_pair["low"]
    code, _, err = run(capsys, "shade", obj, "--maps", maps, "--out", tmp_path / "b.png", *shot)
    assert_one_line_error(code, err, "low_with_tangents.glb")
    assert not (tmp_path / "b.png").exists()
    code, _, err = run(capsys, *argv, "--low", obj, "--tangents", "file", "--out", tmp_path / "x")
    assert_one_line_error(code, err, "carries no tangents", "--tangents mikktspace")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(("given", "expect"), [("90", "percent"), ("-0.005,0.004", "manual"), (None, "auto")])
def test_height_range_sets_what_the_normalised_png_spans(capsys, tmp_path, meshes, given, expect):
    """--height-range: the 16-bit PNG spans the central P % of the baked heights (or MIN,MAX, or
    all of them), clips the rest, and says so in bake.json; read back without the EXR it gives
    the clipped heights."""
    from warpbump.io.maps import load_maps

    out = tmp_path / "m"
    argv = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--out", out, "--size", 48, "--quiet"]
    code, _, err = run(capsys, *argv, *([f"--height-range={given}"] if given else []))
    assert code == 0, err
    info = json.loads((out / "bake.json").read_text())
    h = read_image(out / "height.exr").astype(np.float64)
    baked = (read_image_raw(out / "coverage.png")[0] > 0) & (read_image_raw(out / "miss.png")[0] == 0)
    meta = info["height_normalized"]
    lo, hi = meta["min"], meta["max"]
    if expect == "percent":
        np.testing.assert_allclose([lo, hi], np.percentile(h[baked], [5, 95]), rtol=1e-6)
        assert meta["range_setting"] == 90.0 and 0.0 < meta["clipped_percent"] <= 10.5
    elif expect == "manual":
        assert (lo, hi) == (-0.005, 0.004) and meta["range_setting"] == [-0.005, 0.004]
    else:
        assert [lo, hi] == info["height_range"] and meta["clipped_percent"] == 0.0
    clipped = np.mean((h[baked] < lo) | (h[baked] > hi)) * 100
    assert meta["clipped_percent"] == pytest.approx(clipped)
    h01 = read_image(out / "height_normalized.png").astype(np.float64)
    step = (hi - lo) / 65535
    np.testing.assert_allclose(lo + (hi - lo) * h01[baked], np.clip(h[baked], lo, hi), atol=step)
    (out / "height.exr").unlink()
    info["files"].remove("height.exr")
    (out / "bake.json").write_text(json.dumps(info))
    back = load_maps(out)
    heights = back.scale * (back.height - back.mid_level)
    np.testing.assert_allclose(heights[baked], np.clip(h[baked], lo, hi), atol=step)


def test_a_bad_height_range_is_a_one_line_error(capsys, tmp_path, meshes):
    argv = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--out", tmp_path / "m"]
    code, _, err = run(capsys, *argv, "--height-range=0.01,-0.01")
    assert_one_line_error(code, err, "height_range", "MIN < MAX")
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize("rays", ["averaged", "mesh"])
def test_write_cage_writes_the_shells_the_search_distances_imply(capsys, tmp_path, rays):
    """--write-cage FILE: the low box pushed out by --front (FILE) and in by --rear
    (FILE_inner) along the ray normals, read back: closed envelopes of 8 welded corners along
    averaged normals, faces parted at every hard edge (24 corners) along the file's; every
    corner the given distance from its low corner along its ray normal."""
    from warpbump.io.meshes import load_mesh

    low = procedural.box(1.0)
    low_path = save_mesh(low, tmp_path / "box.obj")
    high_path = save_mesh(procedural.rounded_box(1.0, 0.2, 8), tmp_path / "high.ply")
    cage = tmp_path / "cage.ply"
    argv = ["bake", "--high", high_path, "--low", low_path, "--out", tmp_path / "m", "--size", 32]
    code, out, err = run(
        capsys, *argv, "--front", 0.04, "--rear", 0.07, "--ray-normals", rays, "--write-cage", cage, "--quiet"
    )
    assert code == 0 and "cage_inner.ply" in out, err
    normals = low.smooth_corner_normals() if rays == "averaged" else low.corner_normals
    for path, distance in ((cage, 0.04), (tmp_path / "cage_inner.ply", -0.07)):
        shell = load_mesh(path)
        assert shell.n_faces == low.n_faces and shell.n_vertices == (8 if rays == "averaged" else 24)
        moved = shell.corner_positions() - low.corner_positions()
        np.testing.assert_allclose(moved, distance * normals, atol=1e-6)


def test_write_cage_refusals_leave_nothing_behind(capsys, tmp_path, meshes):
    argv = ["bake", "--high", meshes["high"], "--low", meshes["low"], "--out", tmp_path / "m"]
    code, _, err = run(capsys, *argv, "--write-cage", tmp_path / "c.png")
    assert_one_line_error(code, err, "--write-cage", ".obj")
    code, _, err = run(capsys, *argv, "--write-cage", tmp_path / "c.obj", "--cage", meshes["low"])
    assert_one_line_error(code, err, "--write-cage", "--cage")
    code, _, err = run(capsys, *argv, "--write-cage", tmp_path / "nope" / "c.obj")
    assert_one_line_error(code, err, "does not exist")
    assert not (tmp_path / "m").exists() and not list(tmp_path.glob("c*"))


@pytest.mark.parametrize("green", ["gl", "dx"])
def test_bake_exr_writes_every_normal_and_unit_map_as_float_too(capsys, tmp_path, mirrored_pair, green):
    """--exr: beside each normal-map and [0, 1] PNG a float EXR of the same name, the unit
    normals themselves in the PNG's green convention (DX: y negated, the tangent map only)."""
    mem = mirrored_pair["maps"]
    out = tmp_path / "maps"
    argv = ["bake", "--high", mirrored_pair["high"], "--low", mirrored_pair["low"], "--out", out]
    code, _, err = run(capsys, *argv, *ROUND_TRIP_ARGS, "--padding", 3, "--green", green, "--exr", "--quiet")
    assert code == 0, err
    tangent = read_image(out / "normal_tangent.exr")
    expected = mem.normal_tangent.copy()
    if green == "dx":
        expected[..., 1] *= -1
    np.testing.assert_array_equal(tangent, expected)
    np.testing.assert_array_equal(read_image(out / "normal_object.exr"), mem.normal_object)
    info = json.loads((out / "bake.json").read_text())
    assert {"normal_tangent.exr", "normal_object.exr"} <= set(info["files"])
    assert sorted(info["files"]) == sorted(p.name for p in out.iterdir())
