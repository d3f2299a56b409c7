"""Scene files: the shipped scenes, defaults, paths, every kind of error with its file:line, the
line locator, and the generated schema and README staying in sync with the validator."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import tomllib

from warpbump.scene import format as sc
from warpbump.scene import reference as scene_reference
from warpbump.scene import schema as scene_toolkit
from warpbump.scene import spec as scene_spec
from warpbump.scene.load import load_scene
from warpbump.scene.reference import scene_reference_markdown, scene_schema
from warpbump.scene.toml_lines import Locator
from warpbump.types import GreenConvention, InputError, ShadingMode, TangentBasis

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
SHIPPED = ("showcase", "bricks", "engraved_box", "folds")

MINIMAL = """\
[meshes.low]
generator = "sphere"

[maps]
height = "bricks"
"""


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def error_of(path: Path) -> str:
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert "\n" not in message, message
    return message


def assert_error(path: Path, line: int, key: str, fragment: str = "") -> str:
    message = error_of(path)
    prefix = f"{path}:{line}: {key}: " if key else f"{path}:{line}: "
    assert message.startswith(prefix), f"{message!r} does not start with {prefix!r}"
    assert fragment in message, f"{fragment!r} not in {message!r}"
    return message


# ------------------------------------------------------------------ shipped scenes


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scene_validates(name):
    s = load_scene(SCENES / f"{name}.toml")
    assert s.name == name
    assert s.path == (SCENES / f"{name}.toml").resolve()
    assert s.description
    assert s.render.modes and s.cameras and s.lights
    assert s.output.directory.is_absolute()


def test_every_scene_file_in_scenes_validates():
    files = sorted(SCENES.glob("*.toml"))
    assert {f.stem for f in files} >= set(SHIPPED)
    for f in files:
        load_scene(f)


def test_showcase_content():
    s = load_scene(SCENES / "showcase.toml")
    assert s.bake is not None and s.maps is None
    high, low = s.meshes[s.bake.high], s.meshes[s.bake.low]
    assert (high.source, high.function) == ("bumpy_sphere", "bumpy_sphere")
    assert (low.source, low.function) == ("sphere", "uv_sphere")
    assert s.render.modes == tuple(m.value for m in ShadingMode)  # modes = "all"
    assert s.mesh is low
    orbits = [c for c in s.cameras if c.orbit is not None]
    fixed = [c for c in s.cameras if c.orbit is None]
    assert len(fixed) == 1 and len(orbits) == 1 and orbits[0].orbit.frames == 8
    assert len(orbits[0].views()) == 8


def test_bricks_content():
    s = load_scene(SCENES / "bricks.toml")
    assert s.maps.height.source == "bricks" and s.bake is None
    assert s.meshes["plane"].source == "plane"
    assert {"parallax", "pom", "relief", "ground_truth"} <= set(s.render.modes)
    elevations = sorted(c.orbit.elevation for c in s.cameras)
    assert elevations == [15.0, 45.0]
    for camera in s.cameras:
        ((position, target),) = camera.views()
        d = [p - t for p, t in zip(position, target, strict=True)]
        assert math.degrees(math.asin(d[2] / math.hypot(*d))) == pytest.approx(camera.orbit.elevation)


def test_engraved_box_and_folds_content():
    box = load_scene(SCENES / "engraved_box.toml")
    assert box.meshes[box.bake.low].source == "box"
    high = box.meshes[box.bake.high]
    assert high.source == "engraved_box" and {"depth", "pattern"} <= set(high.params)
    folds = load_scene(SCENES / "folds.toml")
    d = folds.displace
    assert d is not None and d.screenshot and d.config.check and d.camera == folds.cameras[0].name
    assert folds.meshes[d.mesh].source == "sphere"
    assert d.height.source == "maps" and folds.maps.height.mid_level == 1.0  # carved inward


# ------------------------------------------------------------------ defaults


def test_defaults_are_filled(tmp_path):
    from warpbump.config import Camera, Light, ShadeConfig

    s = load_scene(write(tmp_path, MINIMAL, "minimal.toml"))
    assert s.name == "minimal" and s.description == "" and s.version == 1
    assert s.meshes["low"].params == {"radius": 1.0, "rings": 16, "segments": 32}
    assert s.maps.height.params == {"size": 512}
    assert (s.maps.height.scale, s.maps.height.mid_level, s.maps.height.wrap) == (0.05, 0.0, True)
    assert s.maps.texel_size is None and s.maps.horizon_directions == 8
    assert s.render.mesh == "low" and s.render.modes == ("normal",)
    assert s.output.directory == (tmp_path / "out" / "minimal").resolve()
    assert (s.output.width, s.output.height, s.output.samples, s.output.format) == (640, 480, 1, "png")
    assert s.output.artefacts == ("renders",)
    assert s.bake is None and s.displace is None
    # the defaults are the API's defaults
    shade = ShadeConfig()
    material = s.material
    assert material.name == "default" and material.albedo_texture is None
    assert (material.albedo, material.specular, material.shininess) == (
        shade.albedo,
        shade.specular,
        shade.shininess,
    )
    assert s.render.shade_config("pom", material) == dataclasses.replace(shade, mode="pom")
    (light,) = s.lights
    assert light.direction == Light().direction and light.position is None and light.color == Light().color
    (camera,) = s.cameras
    assert camera.name == "camera0"
    (cam_kwargs,) = camera.camera_kwargs(s.output)
    default = Camera()
    for key in ("position", "target", "up", "fov", "orthographic", "ortho_height"):
        assert cam_kwargs[key] == getattr(default, key), key
    assert (cam_kwargs["width"], cam_kwargs["height"]) == (640, 480)
    json.dumps(s.as_dict())


def test_bake_defaults_are_bake_config_defaults(tmp_path):
    from warpbump.config import BakeConfig

    text = """\
    [meshes.high]
    generator = "bumpy_sphere"
    [meshes.low]
    generator = "sphere"
    [bake]
    high = "high"
    low = "low"
    """
    s = load_scene(write(tmp_path, text))
    assert s.bake.config == BakeConfig()
    assert s.bake.cage is None and (s.bake.bit_depth, s.bake.dither) == (16, False)
    assert s.render.mesh == "low" and s.mesh.name == "low"
    assert s.meshes["high"].params == {"rings": 128, "segments": 256, "amplitude": 0.03, "frequency": 5}


def test_bake_settings_convert(tmp_path):
    text = """\
    [meshes.high]
    generator = "bumpy_sphere"
    [meshes.low]
    generator = "sphere"
    [bake]
    high = "high"
    low = "low"
    padding = "full"
    green = "dx"
    tangent_basis = "averaged_tbn"
    front = 1
    """
    b = load_scene(write(tmp_path, text)).bake.config
    assert (
        b.padding is None and b.green is GreenConvention.DX and b.tangent_basis is TangentBasis.AVERAGED_TBN
    )
    assert b.front == 1.0 and isinstance(b.front, float)


def test_orbit_positions(tmp_path):
    text = (
        MINIMAL
        + """
    [[cameras]]
    name = "spin"
    orbit = { center = [1, 2, 3], radius = 2, elevation = 30, frames = 4 }
    """
    )
    (camera,) = load_scene(write(tmp_path, text)).cameras
    assert camera.position is None and camera.target == (1.0, 2.0, 3.0)
    views = camera.views()
    assert len(views) == 4
    first = views[0][0]
    assert first == pytest.approx((1.0, 2.0 - 2 * math.cos(math.radians(30)), 3.0 + 1.0))
    for position, target in views:
        assert math.dist(position, target) == pytest.approx(2.0)
    assert views[1][0] == pytest.approx((1.0 + 2 * math.cos(math.radians(30)), 2.0, 4.0))


# ------------------------------------------------------------------ paths


def test_relative_paths_resolve_against_the_scene_file(tmp_path):
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "low.obj").write_text("v 0 0 0\n")
    (tmp_path / "assets" / "albedo.png").write_bytes(b"")
    (tmp_path / "assets" / "h.exr").write_bytes(b"")
    text = """\
    [meshes.low]
    file = "../assets/low.obj"

    [maps]
    height = "image"
    file = "../assets/h.exr"

    [materials.default]
    albedo_texture = "../assets/albedo.png"

    [output]
    directory = "../renders/here"
    """
    s = load_scene(write(tmp_path, text, "scenes/scene.toml"))
    assert s.meshes["low"].file == (tmp_path / "assets" / "low.obj").resolve()
    assert s.meshes["low"].triangulation == "mikktspace"
    assert s.maps.height.file == (tmp_path / "assets" / "h.exr").resolve()
    assert s.material.albedo_texture == (tmp_path / "assets" / "albedo.png").resolve()
    assert s.material.albedo is None
    assert s.output.directory == (tmp_path / "renders" / "here").resolve()


def test_maps_directory(tmp_path):
    maps = tmp_path / "baked"
    maps.mkdir()
    (maps / "height.exr").write_bytes(b"")
    (maps / "normal_tangent.png").write_bytes(b"")
    text = """\
    [meshes.low]
    generator = "sphere"
    [maps]
    directory = "baked"
    [render]
    modes = ["normal", "pom"]
    """
    s = load_scene(write(tmp_path, text))
    assert s.maps.directory == maps.resolve() and s.maps.height is None and s.maps.source == "directory"
    # a mode whose map is not in the directory
    path = write(tmp_path, text.replace('"pom"]', '"pom", "horizon"]'))
    assert_error(path, 6, "render.modes[2]", "horizon_*.exr")
    (maps / "height.exr").unlink()
    assert_error(write(tmp_path, text), 4, "maps.directory", "no height map")


# ------------------------------------------------------------------ errors: keys and lines


def test_unknown_key_at_top_level(tmp_path):
    path = write(tmp_path, MINIMAL + "\n[camera]\nfov = 3\n")
    assert_error(path, 7, "camera", 'did you mean "cameras"?')


def test_unknown_top_level_key_before_tables(tmp_path):
    path = write(tmp_path, "title = 'x'\n" + MINIMAL)
    assert_error(path, 1, "title", "unknown key")


def test_unknown_key_in_a_table(tmp_path):
    path = write(tmp_path, MINIMAL + "\n[render]\nmodes = ['pom']\nzoom = 2\n")
    assert_error(path, 9, "render.zoom", "unknown key (allowed: mesh, material, modes")


def test_unknown_key_in_an_array_of_tables(tmp_path):
    text = (
        MINIMAL
        + """
    [[cameras]]
    name = "a"

    [[cameras]]
    name = "b"
    # fov = 3
    zoom = 3
    """
    )
    path = write(tmp_path, text)
    assert_error(path, 13, "cameras[1].zoom", "unknown key")


def test_unknown_key_in_an_inline_table(tmp_path):
    text = """\
    [meshes]
    low = { generator = "sphere", radius = 1, ringz = 3 }
    [maps]
    height = "bricks"
    """
    assert_error(write(tmp_path, text), 2, "meshes.low.ringz", 'did you mean "rings"?')


def test_unknown_key_in_an_inline_table_in_an_array(tmp_path):
    lights = (
        "lights = [\n"
        "  { direction = [0, 0, 1] },\n"
        '  # a comment, with [brackets] = and "quotes"\n'
        "  { position = [0, 0, 3], colour = [1, 1, 1] },\n"
        "]\n\n"
    )
    assert_error(write(tmp_path, lights + MINIMAL), 4, "lights[1].colour", 'did you mean "color"?')


def test_unknown_key_in_a_sub_table_of_an_array_item(tmp_path):
    text = (
        MINIMAL
        + """
    [[cameras]]
    position = [0, -2, 1]

    [[cameras]]
    [cameras.orbit]
    radius = 2
    spin = 3
    """
    )
    assert_error(write(tmp_path, text), 13, "cameras[1].orbit.spin", "unknown key")


def test_unknown_key_of_another_variant(tmp_path):
    text = MINIMAL.replace('generator = "sphere"', 'generator = "sphere"\namplitude = 0.1')
    assert_error(write(tmp_path, text), 3, "meshes.low.amplitude", 'it belongs to generator = "bumpy_sphere"')


def test_dotted_and_quoted_keys(tmp_path):
    text = """\
    "meshes".'low' . generator = "sphere"
    meshes.low."radiuss" = 2
    [maps]
    height = "bricks"
    """
    assert_error(write(tmp_path, text), 2, "meshes.low.radiuss", 'did you mean "radius"?')


def test_line_after_multiline_strings(tmp_path):
    q3, l3 = '"' * 3, "'" * 3
    text = (
        "[scene]\n"  # 1
        f'description = {q3}a "description"\n'  # 2
        "[render]\n"  # 3
        f"zoom = 1 # with \\{q3} escaped quotes and {l3} inside\n"  # 4
        f"{q3}\n"  # 5
        "[meshes.low]\n"  # 6
        'generator = "sphere" # "quoted" [comment]\n'  # 7
        f"note = {l3}\n"  # 8
        "[maps] = 3\n"  # 9
        f"{l3}\n"  # 10
    )
    assert tomllib.loads(text)["scene"]["description"].count(q3) == 1
    assert_error(write(tmp_path, text), 8, "meshes.low.note", "unknown key")


def test_crlf_line_endings(tmp_path):
    path = tmp_path / "crlf.toml"
    path.write_bytes((MINIMAL + "\n[output]\nsamples = 3\n").replace("\n", "\r\n").encode())
    assert_error(path, 8, "output.samples", "one of 1, 2, 4, 8, got 3")


def test_wrong_type(tmp_path):
    text = (
        MINIMAL
        + """
    [[cameras]]
    name = "a"

    [[cameras]]
    name = "b"
    fov = "wide"
    """
    )
    message = assert_error(write(tmp_path, text), 12, "cameras[1].fov")
    assert (
        message == f'{tmp_path / "scene.toml"}:12: cameras[1].fov: expected a number in (0, 180), got "wide"'
    )


@pytest.mark.parametrize(
    ("extra", "line", "key", "fragment"),
    [
        ("[output]\nwidth = 2.5", 8, "output.width", "expected an integer in [1, 16384], got 2.5"),
        ("[output]\nwidth = true", 8, "output.width", "got true"),
        ("[output]\nartefacts = 'renders'", 8, "output.artefacts", "expected a list"),
        ("[render]\nambient = [0.1, 0.1]", 8, "render.ambient", "a list of 3 numbers"),
        ("[render]\nambient = [0.1, -1, 0.1]", 8, "render.ambient[1]", "expected a number ≥ 0, got -1"),
        ("[render]\nmipmaps = 1", 8, "render.mipmaps", "expected true or false, got 1"),
        ("[render]\nmodes = ['pomm']", 8, "render.modes[0]", 'did you mean "pom"?'),
        ("[render]\nmodes = ['pom', 'pom']", 8, "render.modes[1]", "listed twice"),
        ("[render]\ndevice = 'gpu'", 8, "render.device", "a Warp device name"),
        ("[render]\nsoftness = nan", 8, "render.softness", "got nan"),
        ("[[render]]\nmodes = []", 7, "render", "expected a table"),
        ("[lights]\ndirection = [0, 0, 1]", 7, "lights", "expected an array of light tables"),
        ("[[lights]]\ndirection = [0, 0, 0]", 8, "lights[0].direction", "not all zero"),
        ("[[lights]]\ncolor = [1, 1, 1]", 7, "lights[0]", "missing key: give direction or position"),
        ("[[lights]]\ndirection = [0, 0, 1]\nposition = [0, 0, 1]", 9, "lights[0].position", "only one of"),
        ("[scene]\nversion = 2", 8, "scene.version", "an integer equal to 1"),
        ("[scene]\nname = '3d scene'", 8, "scene.name", "a name"),
        (
            "[[cameras]]\nname = 'a'\n[[cameras]]\nname = 'a'",
            10,
            "cameras[1].name",
            "also the name of cameras[0]",
        ),
    ],
)
def test_wrong_types_and_values(tmp_path, extra, line, key, fragment):
    assert_error(write(tmp_path, MINIMAL + "\n" + extra + "\n"), line, key, fragment)


@pytest.mark.parametrize(
    ("extra", "line", "key", "fragment"),
    [
        ("[[cameras]]\nfov = 180", 8, "cameras[0].fov", "expected a number in (0, 180), got 180"),
        ("[[cameras]]\nfov = 0", 8, "cameras[0].fov", "(0, 180)"),
        ("[output]\nsamples = 3", 8, "output.samples", "expected an integer, one of 1, 2, 4, 8, got 3"),
        ("[output]\nwidth = 0", 8, "output.width", "[1, 16384]"),
        ("[render]\nsteps_min = 16\nsteps_max = 8", 9, "render.steps_max", "≥ steps_min = 16, got 8"),
        ("[render]\nhorizon_soft = 2", 8, "render.horizon_soft", "[0, 1.5708]"),
        ("[[cameras]]\norbit = { radius = 0 }", 8, "cameras[0].orbit.radius", "expected a number > 0, got 0"),
        ("[[cameras]]\norbit = { radius = 1, elevation = 90 }", 8, "cameras[0].orbit.elevation", "(-90, 90)"),
        ("[[cameras]]\norbit = { radius = 1, sweep = 0 }", 8, "cameras[0].orbit.sweep", "non-zero"),
    ],
)
def test_out_of_range_values(tmp_path, extra, line, key, fragment):
    assert_error(write(tmp_path, MINIMAL + "\n" + extra + "\n"), line, key, fragment)


def test_wrong_type_of_a_whole_table(tmp_path):
    assert_error(write(tmp_path, "bake = 3\n" + MINIMAL), 1, "bake", "expected a table, got 3")


def test_camera_position_equal_to_target(tmp_path):
    text = (
        MINIMAL
        + """
    [[cameras]]
    name = "ok"

    [[cameras]]
    name = "stuck"
    position = [1, 2, 3]
    target = [1.0, 2.0, 3.0]
    """
    )
    assert_error(write(tmp_path, text), 12, "cameras[1].position", "equals the camera's target [1, 2, 3]")


@pytest.mark.parametrize(
    ("camera", "line", "key", "fragment"),
    [
        # a key left at its default is reported at its table
        ("position = [0, 0, 3]\ntarget = [0, 0, 0]", 7, "cameras[0].up", "parallel to the viewing direction"),
        ("orthographic = true\nfov = 30", 9, "cameras[0].fov", "no effect on an orthographic camera"),
        ("ortho_height = 3", 8, "cameras[0].ortho_height", "set orthographic = true"),
        ("orbit = { radius = 2 }\ntarget = [0, 0, 0]", 9, "cameras[0].target", "it belongs to position"),
        (
            "orbit = { radius = 2 }\nposition = [0, 0, 1]",
            9,
            "cameras[0].position",
            "give only one of orbit or position",
        ),
        ("orbit = { radius = 2, elevation = 45 }\nup = [1, 0, 1]", 9, "cameras[0].up", "parallel"),
    ],
)
def test_impossible_cameras(tmp_path, camera, line, key, fragment):
    assert_error(write(tmp_path, MINIMAL + "\n[[cameras]]\n" + camera + "\n"), line, key, fragment)


def test_missing_mesh_file(tmp_path):
    text = """\
    [meshes.high]
    generator = "bumpy_sphere"

    [meshes.low]
    file = "models/game.obj"

    [bake]
    high = "high"
    low = "low"
    """
    message = assert_error(write(tmp_path, text), 5, "meshes.low.file", "mesh file not found")
    assert str(tmp_path / "models" / "game.obj") in message


def test_mesh_file_with_unknown_extension(tmp_path):
    (tmp_path / "game.fbx").write_bytes(b"")
    text = '[meshes.low]\nfile = "game.fbx"\n[maps]\nheight = "bricks"\n'
    assert_error(write(tmp_path, text), 2, "meshes.low.file", "unsupported mesh file format .fbx")


def test_missing_texture_and_maps_directory(tmp_path):
    text = MINIMAL + '\n[materials.default]\nalbedo_texture = "albedo.png"\n'
    assert_error(write(tmp_path, text), 8, "materials.default.albedo_texture", "albedo texture not found")
    text = '[meshes.low]\ngenerator = "sphere"\n[maps]\ndirectory = "nowhere"\n'
    assert_error(write(tmp_path, text), 4, "maps.directory", "maps directory not found")


@pytest.mark.parametrize(
    ("text", "line", "key", "fragment"),
    [
        # a missing key is reported at its table's header
        ('[meshes.a]\ngenerator = "sphere"\n\n[bake]\nhigh = "a"\n', 4, "bake.low", "missing required key"),
        ("[maps]\nheight = 'bricks'\n", 1, "meshes", "missing required key"),
        ("[meshes]\n[maps]\nheight = 'bricks'\n", 1, "meshes", "at least one"),
        (
            '[meshes.a]\nfile = "a.obj"\ngenerator = "box"\n',
            3,
            "meshes.a.generator",
            "give only one of file or",
        ),
        ("[meshes.a]\nsize = 2\n", 1, "meshes.a", "missing key: give file or generator"),
        ('[meshes.a]\ngenerator = "cube"\n', 2, "meshes.a.generator", 'expected one of "plane", "sphere"'),
        (
            '[meshes.a]\ngenerator = "torus"\nminor_radius = 1.5\n',
            3,
            "meshes.a.minor_radius",
            "< major_radius",
        ),
        ('[meshes.a]\ngenerator = "engraved_box"\nwidth = 0.5\n', 3, "meshes.a.width", "< spacing = 0.2"),
        ('[meshes."a b"]\ngenerator = "box"\n', 1, 'meshes."a b"', "bad name"),
    ],
)
def test_mesh_table_errors(tmp_path, text, line, key, fragment):
    assert_error(write(tmp_path, text), line, key, fragment)


BAKE = """\
[meshes.high]
generator = "bumpy_sphere"

[meshes.low]
generator = "sphere"

[bake]
high = "high"
low = "low"
"""


@pytest.mark.parametrize(
    ("extra", "line", "key", "fragment"),
    [
        ("samples = 3", 10, "bake.samples", "one of 1, 2, 4, 8, got 3"),
        ("front = 0", 10, "bake.front", "> 0"),
        ("padding = 'none'", 10, "bake.padding", 'an integer ≥ 0 or "full", got "none"'),
        ("maps = []", 10, "bake.maps", "non-empty"),
        ("maps = ['normal', 'height']", 10, "bake.maps[0]", 'got "normal"; did you mean'),
        ("cage = 'cage'", 10, "bake.cage", 'unknown mesh "cage" (meshes: high, low)'),
        ("policy = 'closest'", 10, "bake.policy", '"nearest", "outermost"'),
        ("\n[maps]\nheight = 'bricks'", 11, "maps", "either [bake] or [maps], not both"),
        ("\n[render]\nmesh = 'high'", 12, "render.mesh", 'fit only its low mesh "low"'),
        (
            "\n[render]\nmodes = ['horizon']",
            12,
            "render.modes[0]",
            'needs the "horizon" map: add it to bake.maps',
        ),
        ("maps = ['normal_tangent']", 10, "bake.maps", 'reads the "height" map'),
        ("\n[meshes.extra]\ngenerator = 'box'", 11, "meshes.extra", "defined but not used"),
        (
            "\n[materials.red]\nalbedo = [1, 0, 0]",
            11,
            "materials.red",
            'not used (render.material is "default")',
        ),
        ("\n[render]\nmaterial = 'red'", 12, "render.material", 'unknown material "red"'),
        ("\n[output]\nartefacts = ['renders', 'displaced_mesh']", 12, "output.artefacts[1]", "no [displace]"),
        ("\n[output]\nartefacts = ['report']", 12, "output.artefacts[0]", '"report" is impossible'),
    ],
)
def test_bake_and_cross_reference_errors(tmp_path, extra, line, key, fragment):
    assert_error(write(tmp_path, BAKE + extra + "\n"), line, key, fragment)


def test_bake_high_must_name_a_mesh(tmp_path):
    assert_error(
        write(tmp_path, BAKE.replace('high = "high"', 'high = "sculpt"')), 8, "bake.high", "unknown mesh"
    )


@pytest.mark.parametrize(
    ("text", "line", "key", "fragment"),
    [
        (MINIMAL + "[displace]\ncheck = true\n", 6, "displace", "give levels, edge_length or texel_density"),
        (MINIMAL + "[displace]\nlevels = 2\nedge_length = 0.1\n", 8, "displace.edge_length", "not both"),
        (MINIMAL + "[displace]\nlevels = 9\n", 7, "displace.levels", "[0, 8]"),
        (MINIMAL + "[displace]\nlevels = 1\ncamera = 'x'\n", 8, "displace.camera", "set screenshot = true"),
        (
            MINIMAL + "[displace]\nlevels = 1\nscreenshot = true\ncamera = 'x'\n",
            9,
            "displace.camera",
            'unknown camera "x" (cameras: camera0)',
        ),
        (
            MINIMAL + "[displace]\nlevels = 1\nheight = 'maps'\nwrap = false\n",
            9,
            "displace.wrap",
            "unknown key",
        ),
        (
            '[meshes.s]\ngenerator = "sphere"\n[render]\nmodes = []\n[displace]\nlevels = 1\n',
            5,
            "displace",
            'height = "maps" needs [bake] or [maps]',
        ),
        (
            '[meshes.s]\ngenerator = "sphere"\n[render]\nmodes = ["pom"]\n',
            4,
            "render.modes",
            "shading needs maps",
        ),
        ('[meshes.s]\ngenerator = "sphere"\n', 1, "output.artefacts[0]", "render.modes is empty"),
        (MINIMAL + "[render]\nmodes = ['normal_object']\n", 7, "render.modes[0]", "a height field has none"),
    ],
)
def test_displace_and_render_errors(tmp_path, text, line, key, fragment):
    assert_error(write(tmp_path, text), line, key, fragment)


def test_displace_with_its_own_height_field_and_no_maps(tmp_path):
    text = """\
    [meshes.s]
    generator = "sphere"
    [render]
    modes = []
    [displace]
    height = "sinusoid"
    periods = [8, 4]
    scale = -0.3
    mid_level = 1
    edge_length = 0.05
    [output]
    artefacts = ["displaced_mesh"]
    """
    s = load_scene(write(tmp_path, text))
    assert s.render.modes == () and s.maps is None
    d = s.displace
    assert d.mesh == "s" and d.camera == "camera0"
    assert d.config.levels is None and d.config.edge_length == 0.05
    assert (d.height.source, dict(d.height.params), d.height.scale, d.height.wrap) == (
        "sinusoid",
        {"size": 256, "periods": (8, 4)},
        -0.3,  # displacement may go inward; a shading height field may not
        True,
    )
    assert d.config.keep_hard_edges and d.config.check and not d.screenshot
    assert_error(
        write(tmp_path, MINIMAL + "scale = -0.3\n"), 6, "maps.scale", "expected a number ≥ 0, got -0.3"
    )


def test_several_meshes_need_a_render_mesh(tmp_path):
    text = MINIMAL + '[meshes.other]\ngenerator = "box"\n'
    assert_error(write(tmp_path, text), 1, "render", "missing key mesh")
    s = load_scene(write(tmp_path, text + "[render]\nmesh = 'low'\n[displace]\nmesh = 'other'\nlevels = 1\n"))
    assert (s.render.mesh, s.displace.mesh) == ("low", "other")


def test_invalid_toml_reports_its_line(tmp_path):
    path = write(tmp_path, MINIMAL + "\n[render\n")
    message = error_of(path)
    assert message.startswith(f"{path}:7: invalid TOML: ")


def test_missing_scene_file(tmp_path):
    with pytest.raises(InputError, match="scene file not found"):
        load_scene(tmp_path / "nope.toml")


# ------------------------------------------------------------------ the locator


def test_locator_paths_and_lines():
    text = textwrap.dedent(
        '''\
        top = 1                          # 1
        "quoted.key" = { a = 1, b = [   # 2
          10,                            # 3
          { c = 2 },                     # 4
        ] }                              # 5
        s = """                          # 6
        [not] = "a table" """
        [x.y]                            # 8
        z.w = 'lit'                      # 9
        [[arr]]                          # 10
        k = 1                            # 11
        [[arr]]                          # 12
        [arr.sub]                        # 13
        k = [                            # 14
          1, 2,                          # 15
          3 ]                            # 16
        [[arr.inner]]                    # 17
        q = 0                            # 18
        '''
    )
    tomllib.loads(text)  # it is valid TOML
    lines = Locator(text).lines
    expect = {
        ("top",): 1,
        ("quoted.key",): 2,
        ("quoted.key", "a"): 2,
        ("quoted.key", "b", 0): 3,
        ("quoted.key", "b", 1): 4,
        ("quoted.key", "b", 1, "c"): 4,
        ("s",): 6,
        ("x",): 8,
        ("x", "y"): 8,
        ("x", "y", "z"): 9,
        ("x", "y", "z", "w"): 9,
        ("arr",): 10,
        ("arr", 0): 10,
        ("arr", 0, "k"): 11,
        ("arr", 1): 12,
        ("arr", 1, "sub"): 13,
        ("arr", 1, "sub", "k"): 14,
        ("arr", 1, "sub", "k", 0): 15,
        ("arr", 1, "sub", "k", 1): 15,
        ("arr", 1, "sub", "k", 2): 16,
        ("arr", 1, "inner", 0): 17,
        ("arr", 1, "inner", 0, "q"): 18,
    }
    for path, line in expect.items():
        assert lines.get(path) == line, (path, lines.get(path), line)
    assert ("not",) not in lines
    locator = Locator(text)
    assert locator.line(("arr", 1, "sub", "missing")) == 13
    assert locator.line(("nothing",)) == 1


def test_locator_explicit_header_after_implicit():
    text = "[a.b]\nx = 1\n\n[a]\ny = 2\n"
    locator = Locator(text)
    assert locator.line(("a",)) == 4 and locator.line(("a", "b")) == 1 and locator.line(("a", "y")) == 5


def test_dotted_path_formatting():
    assert scene_toolkit.dotted_path(("cameras", 1, "fov")) == "cameras[1].fov"
    assert scene_toolkit.dotted_path(("meshes", "a b", "file")) == 'meshes."a b".file'
    assert scene_toolkit.dotted_path(()) == ""


# ------------------------------------------------------------------ schema and README in sync


def test_schema_file_is_current():
    on_disk = (SCENES / "schema.json").read_text(encoding="utf-8")
    assert json.loads(on_disk) == scene_schema(), "run: python scripts/write_scene_schema.py"
    assert on_disk == scene_reference.scene_schema_text(), "run: python scripts/write_scene_schema.py"
    assert scene_schema()["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def _schema_paths(schema: dict, prefix: str = "") -> set[str]:
    """Every key of the format in the README's notation: `cameras[].orbit.radius`."""
    out: set[str] = set()
    for key, sub in schema.get("properties", {}).items():
        path = f"{prefix}.{key}" if prefix else key
        out.add(path)
        out |= _schema_paths(sub, path)
    for branch in schema.get("oneOf", []):
        out |= _schema_paths(branch, prefix)
    if isinstance(schema.get("additionalProperties"), dict):
        out |= _schema_paths(schema["additionalProperties"], f"{prefix}.<name>")
    if isinstance(schema.get("items"), dict):
        out |= _schema_paths(schema["items"], f"{prefix}[]")
    return out


def test_readme_lists_every_field():
    readme = (SCENES / "README.md").read_text(encoding="utf-8")
    paths = _schema_paths(scene_schema())
    assert {"meshes.<name>.generator", "cameras[].orbit.radius", "lights[].color", "bake.samples"} <= paths
    missing = sorted(p for p in paths if f"`{p}`" not in readme)
    assert not missing, f"not in scenes/README.md: {missing}; run python scripts/write_scene_schema.py"


def test_readme_reference_is_current():
    readme = (SCENES / "README.md").read_text(encoding="utf-8")
    assert scene_reference.readme_with_reference(readme) == readme, (
        "run: python scripts/write_scene_schema.py"
    )
    assert scene_reference_markdown() in readme


def test_readme_example_validates(tmp_path):
    readme = (SCENES / "README.md").read_text(encoding="utf-8")
    example = re.search(r"## A full example.*?```toml\n(.*?)```", readme, re.S).group(1)
    s = load_scene(write(tmp_path, example, "example.toml"))
    tables = {k for k, v in tomllib.loads(example).items()}
    assert tables == {f.name for f in sc.ROOT.fields} - {"maps"}, "the example should use every table"
    assert s.displace is not None and s.bake is not None


def test_write_scene_schema_check_passes():
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "write_scene_schema.py"), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr


# A JSON Schema validator for the keywords scene_schema() uses (no dependency needed).
def _validate(instance, schema: dict, path: str = "$") -> list[str]:
    errors: list[str] = []
    kind = schema.get("type")
    kinds = {
        "object": lambda v: isinstance(v, dict),
        "array": lambda v: isinstance(v, list),
        "string": lambda v: isinstance(v, str),
        "boolean": lambda v: isinstance(v, bool),
        "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
        "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    }
    if kind is not None and not kinds[kind](instance):
        return [f"{path}: not {kind}"]
    if "const" in schema and instance != schema["const"]:
        errors.append(f"{path}: not {schema['const']!r}")
    if "enum" in schema and instance not in schema["enum"]:
        errors.append(f"{path}: not in enum")
    for key, test in (
        ("minimum", lambda v, b: v >= b),
        ("maximum", lambda v, b: v <= b),
        ("exclusiveMinimum", lambda v, b: v > b),
        ("exclusiveMaximum", lambda v, b: v < b),
    ):
        if key in schema and not test(instance, schema[key]):
            errors.append(f"{path}: {key}")
    if "pattern" in schema and not re.search(schema["pattern"], instance):
        errors.append(f"{path}: pattern")
    if "minLength" in schema and len(instance) < schema["minLength"]:
        errors.append(f"{path}: minLength")
    if isinstance(instance, list):
        if len(instance) < schema.get("minItems", 0) or len(instance) > schema.get("maxItems", math.inf):
            errors.append(f"{path}: length")
        if schema.get("uniqueItems") and len({json.dumps(v) for v in instance}) != len(instance):
            errors.append(f"{path}: not unique")
        if "items" in schema:
            for k, v in enumerate(instance):
                errors += _validate(v, schema["items"], f"{path}[{k}]")
    if isinstance(instance, dict):
        props = schema.get("properties", {})
        errors += [f"{path}: missing {r}" for r in schema.get("required", []) if r not in instance]
        if len(instance) < schema.get("minProperties", 0):
            errors.append(f"{path}: minProperties")
        for key, v in instance.items():
            if "propertyNames" in schema:
                errors += _validate(key, schema["propertyNames"], f"{path}.{key}(name)")
            if key in props:
                errors += _validate(v, props[key], f"{path}.{key}")
            elif schema.get("additionalProperties") is False:
                errors.append(f"{path}: unknown {key}")
            elif isinstance(schema.get("additionalProperties"), dict):
                errors += _validate(v, schema["additionalProperties"], f"{path}.{key}")
    if "oneOf" in schema:
        passing = [b for b in schema["oneOf"] if not _validate(instance, b, path)]
        if len(passing) != 1:
            errors.append(f"{path}: matches {len(passing)} of oneOf")
    if "not" in schema and not _validate(instance, schema["not"], path):
        errors.append(f"{path}: matches not")
    return errors


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenes_match_the_json_schema(name):
    data = tomllib.loads((SCENES / f"{name}.toml").read_text(encoding="utf-8"))
    assert _validate(data, scene_schema()) == []


@pytest.mark.parametrize(
    "change",
    [
        lambda d: d["output"].update(samples=3),
        lambda d: d["output"].update(zoom=1),
        lambda d: d["cameras"][0].update(fov=180),
        lambda d: d.update(maps={"height": "bricks"}),
        lambda d: d["meshes"]["low"].update(file="x.obj"),
        lambda d: d["meshes"]["low"].update(generator="cube"),
        lambda d: d["lights"][0].update(direction=[0, 0, 0]),
        lambda d: d["bake"].update(maps=["height", "height"]),
    ],
)
def test_json_schema_rejects_what_the_validator_rejects(change):
    data = tomllib.loads((SCENES / "showcase.toml").read_text(encoding="utf-8"))
    change(data)
    assert _validate(data, scene_schema()) != []


# ------------------------------------------------------------------ mirrors of the Warp modules


def test_tables_are_built_from_the_configs():
    """[bake] and [render] take their keys, in order, and their defaults from the configs'
    settings (plus the keys only a scene has)."""
    import enum

    from warpbump.config import BakeConfig, ShadeConfig, settings_of

    for table, config, own in (
        (sc.BAKE, BakeConfig, {"high", "low", "cage", "bit_depth", "dither", "groups", "exr"}),
        (sc.RENDER, ShadeConfig, {"mesh", "material", "modes"}),
    ):
        keys = [f for f in table.fields if f.name not in own]
        settings = [f for f in settings_of(config) if f.setting.scene]
        assert [k.name for k in keys] == [f.name for f in settings]
        for key, f in zip(keys, settings, strict=True):
            default = f.default.value if isinstance(f.default, enum.Enum) else f.default
            assert (key.default, key.doc, key.default_doc) == (default, f.setting.doc, f.setting.default_doc)
    assert {f.name for f in dataclasses.fields(scene_spec.OutputSpec)} == {f.name for f in sc.OUTPUT.fields}
    assert {f.name for f in dataclasses.fields(scene_spec.OrbitSpec)} == {f.name for f in sc.ORBIT.fields}


def test_generator_parameters_match_procedural():
    from warpbump.geometry import procedural

    for name, (function, _doc, params, _check) in sc.GENERATORS.items():
        fn = getattr(procedural, function, None)
        if fn is None:  # rounded_box, torus, engraved_box: specified here, built by the runner
            assert name in ("rounded_box", "torus", "engraved_box"), name
            continue
        signature = inspect.signature(fn).parameters
        for field in params:
            assert field.name in signature, (name, field.name)
            default = signature[field.name].default
            if default is not inspect.Parameter.empty:
                assert field.default == default, (name, field.name)


def test_scene_module_does_not_import_warp():
    code = "import sys, warpbump.scene.format; assert 'warp' not in sys.modules, 'warp imported'"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


@pytest.mark.parametrize(
    ("params", "ok"),
    [
        ("size = 1.0\nradius = 0.5\n", True),  # "at most size/2": the limit itself is allowed
        ("size = 1.0\nradius = 0.5000001\n", False),
        ("major_radius = 1.0\nminor_radius = 0.999\n", True),
        ("major_radius = 1.0\nminor_radius = 1.0\n", False),  # "less than": the limit is not
    ],
)
def test_generator_limits_are_inclusive_or_strict_as_documented(tmp_path, params, ok):
    generator = "rounded_box" if "radius = 0.5" in params else "torus"
    path = write(tmp_path, f'[meshes.a]\ngenerator = "{generator}"\n{params}\n[maps]\nheight = "bricks"\n')
    if ok:
        assert load_scene(path).meshes["a"].source == generator
    else:
        assert "expected" in error_of(path)


def test_the_scene_as_data_has_the_configs_settings_as_keys_of_their_tables():
    """`Scene.as_dict()` (report.json's settings) writes a table's config fields as its own keys,
    in the config's order, as a scene file has them (no nested "config")."""
    d = load_scene(SCENES / "showcase.toml").as_dict()
    assert "config" not in d["bake"] and "config" not in d["render"]
    assert d["bake"]["size"] == 1024 and d["bake"]["green"] == "gl" and d["render"]["relief_linear"] == 32
    assert list(d["bake"])[:4] == ["high", "low", "cage", "size"] and list(d["bake"])[-4:] == [
        "bit_depth",
        "dither",
        "groups",
        "exr",
    ]
    assert "mode" not in d["render"] and "albedo" not in d["render"]  # per mode / the material's


def test_a_mesh_file_can_be_read_y_up(tmp_path):
    """`up = "y"` on a mesh file reads it turned Z-up, as `load_mesh(up="y")` does; "z" (the
    default) leaves it as it is, and another value is refused with the key's line."""
    import numpy as np

    from warpbump.geometry import procedural
    from warpbump.io.meshes import save_mesh
    from warpbump.scene.run import build_mesh

    box = procedural.box(1.0)
    box = box.replace(positions=box.positions * [1.0, 1.0, 3.0])
    p = box.positions
    save_mesh(box.replace(positions=np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)), tmp_path / "tall.obj")
    text = """\
    [meshes.low]
    file = "tall.obj"
    up = "y"
    [bake]
    high = "low"
    low = "low"
    """
    spec = load_scene(write(tmp_path, text)).meshes["low"]
    assert spec.up == "y"
    np.testing.assert_allclose(build_mesh(spec).corner_positions(), box.corner_positions(), atol=1e-6)
    assert load_scene(write(tmp_path, text.replace('up = "y"', ""))).meshes["low"].up == "z"
    with pytest.raises(InputError, match="up"):
        load_scene(write(tmp_path, text.replace('up = "y"', 'up = "x"')))
