"""The scene file format (``scenes/*.toml``): one table of fields, the ``ROOT`` tree of `Table`s,
`Field`s and value types (`warpbump.scene.schema`), for meshes (files or procedural generators,
`GENERATORS`), ``[bake]`` or ``[maps]``, the material, lights, cameras (fixed or orbiting),
``[render]``, ``[displace]`` and ``[output]``. The validator walks it (`warpbump.scene.load`);
the JSON Schema and the key reference of `scenes/README.md` are generated from it
(`warpbump.scene.reference`). The keys of ``[bake]`` and ``[render]`` are the settings of
`warpbump.config`'s `BakeConfig` and `ShadeConfig`. Plain Python (no Warp).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from types import MappingProxyType

from ..config import BakeConfig, DisplaceConfig, ShadeConfig
from ..io.meshes import MESH_EXTENSIONS, TRIANGULATIONS, UP_AXES
from ..types import (
    ShadingMode,
    values,
)
from .schema import (
    ALBEDO,
    COLOR,
    DIRECTION,
    NAME,
    REQUIRED,
    VEC3,
    ArrayOf,
    Bool,
    Either,
    Field,
    FilePath,
    Fill,
    ListOf,
    Number,
    String,
    Table,
    TableMap,
    Variant,
    Vector,
    config_fields,
    config_from_table,
    dotted_path,
    integer,
    number_text,
    positive,
    vector_text,
)
from .spec import (
    ARTEFACTS,
    IMAGE_EXTENSIONS,
    BakeSpec,
    CameraSpec,
    HeightSpec,
    LightSpec,
    MapsSpec,
    MaterialSpec,
    MeshSpec,
    OrbitSpec,
)

# ------------------------------------------------------------------ the format: meshes


def _check_less(small: str, big: str, what: str, *, factor: float = 1.0, strict: bool = True):
    def validate(values, present, at):
        limit = values[big] * factor
        if values[small] > limit or (strict and values[small] == limit):
            rel = "<" if strict else "≤"
            scale = f"{number_text(factor)}·" if factor != 1 else ""
            at.child(small).error(
                f"{what}: expected {rel} {scale}{big} = {number_text(limit)}, "
                f"got {number_text(values[small])}"
            )

    return validate


def _all(*validators):
    def validate(values, present, at):
        for v in validators:
            v(values, present, at)

    return validate


_GEN_RINGS = integer(2, 8192)
_GEN_SEGMENTS = integer(3, 16384)

GENERATORS: dict[str, tuple[str, str, tuple[Field, ...], Callable | None]] = {
    "plane": (
        "plane",
        "A square in the z = 0 plane facing +z, centred at the origin, UVs over [0, 1]².",
        (
            positive("size", 1.0, "side length, mesh units"),
            Field("segments", integer(1, 4096), 1, "quads along each side"),
            Field("mirrored_u", Bool(), False, "mirror the UVs along u (a mirrored shell)"),
        ),
        None,
    ),
    "sphere": (
        "uv_sphere",
        "A latitude/longitude sphere centred at the origin, with a UV seam and two poles.",
        (
            positive("radius", 1.0, "radius, mesh units"),
            Field("rings", _GEN_RINGS, 16, "rings from pole to pole"),
            Field("segments", _GEN_SEGMENTS, 32, "segments around the equator"),
        ),
        None,
    ),
    "box": (
        "box",
        "An axis-aligned cube centred at the origin with hard edges; one UV chart per face.",
        (positive("size", 1.0, "side length, mesh units"),),
        None,
    ),
    "rounded_box": (
        "rounded_box",
        "A cube whose edges and corners are rounded with `radius` (smooth normals across them).",
        (
            positive("size", 1.0, "side length, mesh units"),
            positive("radius", 0.1, "rounding radius, mesh units (at most size/2)"),
            Field("segments", integer(1, 256), 4, "segments across each rounded edge"),
        ),
        _check_less("radius", "size", "rounding radius", factor=0.5, strict=False),
    ),
    "torus": (
        "torus",
        "A torus around the z axis, centred at the origin; UV seams along both circles.",
        (
            positive("major_radius", 1.0, "distance from the centre to the tube's centre line"),
            positive("minor_radius", 0.25, "the tube's radius (less than major_radius)"),
            Field("major_segments", _GEN_SEGMENTS, 64, "segments around the z axis"),
            Field("minor_segments", _GEN_SEGMENTS, 32, "segments around the tube"),
        ),
        _check_less("minor_radius", "major_radius", "tube radius"),
    ),
    "bumpy_sphere": (
        "bumpy_sphere",
        "A unit sphere with smooth bumps r = 1 + amplitude·sin(f·x)·cos(f·y)·sin(f·z) and analytic "
        "normals: the high-poly test subject.",
        (
            Field("rings", _GEN_RINGS, 128, "rings from pole to pole"),
            Field("segments", _GEN_SEGMENTS, 256, "segments around the equator"),
            Field("amplitude", Number(-1, 1, lo_open=True, hi_open=True), 0.03, "bump height"),
            Field("frequency", integer(1, 1000), 5, "f: bump frequency"),
        ),
        None,
    ),
    "engraved_box": (
        "engraved_box",
        "A finely tessellated cube (the `box` layout) with a pattern of grooves of `width` and "
        "`depth` engraved into each face, repeating every `spacing`: the high mesh of a box bake.",
        (
            positive("size", 1.0, "side length, mesh units"),
            Field(
                "pattern",
                String(("grid", "stripes", "diamonds", "rings")),
                "grid",
                "grid: lines along both face axes; stripes: along one; diamonds: along both "
                "diagonals; rings: concentric squares around each face centre",
            ),
            positive("depth", 0.02, "groove depth, mesh units (less than size/2)"),
            positive("width", 0.02, "groove width, mesh units (less than spacing)"),
            positive("spacing", 0.2, "distance between grooves, mesh units"),
            Field("segments", integer(1, 4096), 256, "grid cells along each face edge"),
        ),
        _all(
            _check_less("depth", "size", "groove depth", factor=0.5),
            _check_less("width", "spacing", "groove width"),
        ),
    ),
}
"""Mesh generators: name → (`warpbump.geometry.procedural` function, description, parameters, check).
``rounded_box``, ``torus`` and ``engraved_box`` are for the runner to add to procedural.py."""


def _build_mesh(values, variant, at):
    name = at.path[-1]
    if variant.name == "file":
        path = (*at.path, "file")
        origin = f"{at.ctx.label}:{at.ctx.locator.line(path)}: {dotted_path(path)}"
        return MeshSpec(
            name,
            "file",
            values["file"],
            values["triangulation"],
            MappingProxyType({}),
            origin,
            up=values["up"],
        )
    params = {f.name: values[f.name] for f in variant.fields}
    return MeshSpec(
        name, variant.name, None, None, MappingProxyType(params), function=GENERATORS[variant.name][0]
    )


MESH = Table(
    variants=(
        Variant(
            "file",
            "file",
            None,
            (
                Field(
                    "file",
                    FilePath("mesh file", extensions=MESH_EXTENSIONS),
                    REQUIRED,
                    "a mesh file (OBJ, PLY, STL, glTF/GLB), relative to the scene file",
                ),
                Field(
                    "triangulation",
                    String(TRIANGULATIONS),
                    "mikktspace",
                    "how polygons are split: along the shorter UV diagonal (mikktspace) or as fans",
                ),
                Field(
                    "up",
                    String(UP_AXES),
                    "z",
                    "the file's up axis: y (glTF, Blender's OBJ export) is turned Z-up on reading",
                ),
            ),
            "A mesh file (`warpbump.load_mesh`).",
        ),
        *(
            Variant(
                name,
                "generator",
                name,
                params,
                f"{doc} Built by `warpbump.geometry.procedural.{function}`.",
                check,
            )
            for name, (function, doc, params, check) in GENERATORS.items()
        ),
    ),
    tag_docs={"generator": "a procedural generator: " + ", ".join(GENERATORS)},
    build=_build_mesh,
    doc="A mesh: a file, or a procedural generator and its parameters.",
    what="a mesh table",
)

# ------------------------------------------------------------------ height fields, bake, maps

_HEIGHT_PARAMS = {
    "bricks": (
        "The built-in brick height field (`warpbump.baking.height_normals.demo_height_field(size)`).",
        (Field("size", integer(16, 8192), 512, "width and height in texels"),),
    ),
    "sinusoid": (
        "h = 0.5 + 0.5·sin(2π·pu·col/size)·cos(2π·pv·row/size) with [pu, pv] = periods.",
        (
            Field("size", integer(2, 8192), 256, "width and height in texels"),
            Field("periods", Vector(2, 1, integer=True), (4, 4), "[pu, pv]: whole waves across u and v"),
        ),
    ),
    "image": (
        "A height image (PNG values in [0, 1], or EXR); its first channel.",
        (
            Field(
                "file",
                FilePath("height image", extensions=IMAGE_EXTENSIONS),
                REQUIRED,
                "the image, relative to the scene file",
            ),
        ),
    ),
}
_SCALE = Field("scale", Number(0), 0.05, "displacement = scale·(h − mid_level), mesh units")
_MID = Field("mid_level", Number(), 0.0, "the height that stays on the surface (1 carves in, 0.5 = a bake)")
_WRAP = Field("wrap", Bool(), True, "the height field tiles (wrapping borders)")
_HEIGHT_TAG_DOC = "where the height field comes from"


def _height_spec(values, variant) -> HeightSpec:
    own = _HEIGHT_PARAMS[variant.value][1] if variant.value in _HEIGHT_PARAMS else ()
    params = {f.name: values[f.name] for f in own if f.name != "file"}
    return HeightSpec(
        variant.value,
        values.get("file"),
        MappingProxyType(params),
        values["scale"],
        values["mid_level"],
        values.get("wrap"),
    )


_SIGNED_SCALE = Field(
    "scale", Number(), 0.05, "displacement = scale·(h − mid_level), mesh units (negative: inward)"
)


def _height_variants(extra: tuple[Field, ...], scale: Field = _SCALE) -> tuple[Variant, ...]:
    return tuple(
        Variant(name, "height", name, (*params, scale, _MID, _WRAP, *extra), doc)
        for name, (doc, params) in _HEIGHT_PARAMS.items()
    )


def _build_bake(values, variant, at):
    return BakeSpec(
        values["high"],
        values["low"],
        values["cage"],
        config_from_table(BakeConfig, values),
        values["bit_depth"],
        values["dither"],
        values["groups"],
        values["exr"],
    )


BAKE_GROUP = Table(
    (
        Field("high", ListOf(String(what="a part name"), min_items=1), REQUIRED, "the high parts"),
        Field("low", ListOf(String(what="a part name"), min_items=1), REQUIRED, "the low parts"),
    ),
    build=lambda values, variant, at: MappingProxyType({"high": values["high"], "low": values["low"]}),
    doc="One bake group: the named parts (OBJ o/g, glTF nodes) of the high and the low mesh file.",
)


BAKE = Table(
    (
        Field("high", NAME, REQUIRED, "the high-poly mesh (a name under [meshes])"),
        Field("low", NAME, REQUIRED, "the low-poly mesh whose UV atlas receives the maps"),
        Field("cage", NAME, None, "a cage mesh with the low mesh's topology; rays go cage → low"),
        *config_fields(BakeConfig),
        Field("bit_depth", integer(choices=(8, 16)), 16, "PNG bit depth of the written normal maps"),
        Field("dither", Bool(), False, "dither the written 8-bit maps"),
        Field("exr", Bool(), False, "also write every normal and [0, 1] map as a float EXR"),
        Field(
            "groups",
            Either(String(("none", "name")), TableMap(BAKE_GROUP, "bake groups", min_items=1)),
            "none",
            'bake groups: "none" (one high mesh), "name" (parts matched by name, Bolt_low ↔ '
            "Bolt_high) or a table of groups, each with its high and low part names",
        ),
    ),
    build=_build_bake,
    doc="Bake the high mesh onto the low mesh's UV atlas (`warpbump.baking.baker`); the low mesh is shaded.",
)


def _build_maps(values, variant, at):
    if variant.name == "directory":
        return MapsSpec(values["directory"], None, None, None, None)
    return MapsSpec(
        None,
        _height_spec(values, variant),
        values["texel_size"],
        values["horizon_directions"],
        values["horizon_distance"],
    )


MAPS = Table(
    variants=(
        Variant(
            "directory",
            "directory",
            None,
            (
                Field(
                    "directory",
                    FilePath("maps directory", directory=True),
                    REQUIRED,
                    "a bake's output directory (`warpbump.io.maps.load_maps`)",
                ),
            ),
            "The maps of an earlier bake.",
        ),
        *_height_variants(
            (
                Field(
                    "texel_size",
                    Number(0, lo_open=True),
                    None,
                    "world size of one texel, mesh units",
                    "√(mesh area / UV area) / size",
                ),
                Field("horizon_directions", integer(1, 64), 8, "azimuths of the horizon map"),
                Field("horizon_distance", integer(1, 4096), 32, "how far the horizon search looks, texels"),
            )
        ),
    ),
    tag_docs={"height": _HEIGHT_TAG_DOC},
    build=_build_maps,
    doc="Ready maps instead of a bake: a bake directory or a height field "
    "(normal and horizon maps derived by `SurfaceMaps.from_height`).",
)

# ------------------------------------------------------------------ material, lights, cameras


def _build_material(values, variant, at):
    return MaterialSpec(
        at.path[-1],
        values.get("albedo"),
        values.get("albedo_texture"),
        values["specular"],
        values["shininess"],
    )


MATERIAL = Table(
    (
        Field("specular", Number(0), 0.25, "Blinn-Phong specular weight"),
        Field("shininess", Number(0, lo_open=True), 48.0, "Blinn-Phong exponent"),
    ),
    variants=(
        Variant(
            "albedo", "albedo", None, (Field("albedo", ALBEDO, (0.8, 0.8, 0.8), "constant linear albedo"),)
        ),
        Variant(
            "albedo_texture",
            "albedo_texture",
            None,
            (
                Field(
                    "albedo_texture",
                    FilePath("albedo texture", extensions=IMAGE_EXTENSIONS),
                    REQUIRED,
                    "albedo image (PNG is sRGB, EXR linear), relative to the scene file",
                ),
            ),
        ),
    ),
    default_variant="albedo",
    build=_build_material,
    doc="A material: a constant albedo or an albedo texture, and a specular lobe.",
)


def _build_light(values, variant, at):
    return LightSpec(values.get("direction"), values.get("position"), values["color"])


LIGHT = Table(
    (Field("color", COLOR, (1.0, 1.0, 1.0), "linear RGB intensity"),),
    variants=(
        Variant(
            "direction", "direction", None, (Field("direction", DIRECTION, REQUIRED, "towards the light"),)
        ),
        Variant(
            "position", "position", None, (Field("position", VEC3, REQUIRED, "a point light, world units"),)
        ),
    ),
    build=_build_light,
    doc="A directional light (`direction`) or a point light (`position`).",
)


def _check_orbit(values, present, at):
    if values["sweep"] == 0 and values["frames"] > 1:
        at.child("sweep").error("expected a non-zero angle for an orbit of several frames, got 0")


def _build_orbit(values, variant, at):
    return OrbitSpec(**values)


ORBIT = Table(
    (
        Field("center", VEC3, (0.0, 0.0, 0.0), "the point orbited and looked at"),
        Field("radius", Number(0, lo_open=True), REQUIRED, "distance from the centre"),
        Field("elevation", Number(-90, 90, lo_open=True, hi_open=True), 30.0, "degrees above the XY plane"),
        Field("frames", integer(1, 3600), 8, "views along the orbit (1 = a camera placed by angles)"),
        Field("start_azimuth", Number(-360, 360), -90.0, "azimuth of frame 0, degrees (−90 = the −Y side)"),
        Field("sweep", Number(-360, 360), 360.0, "degrees covered: frame k at start + k·sweep/frames"),
    ),
    validate=_check_orbit,
    build=_build_orbit,
    doc="A turntable orbit around the world Z axis through `center`, looking at `center`.",
)


def _check_camera(values, present, at):
    if values["orthographic"] and "fov" in present:
        at.child("fov").error("has no effect on an orthographic camera (ortho_height sets its size)")
    if not values["orthographic"] and "ortho_height" in present:
        at.child("ortho_height").error("only for an orthographic camera (set orthographic = true)")
    up = values["up"]
    if "orbit" in values:
        orbit = values["orbit"]
        views = [(p, orbit.center) for p in orbit.positions()]
    else:
        if values["position"] == values["target"]:
            at.child("position").error(f"equals the camera's target {vector_text(values['target'])}")
        views = [(values["position"], values["target"])]
    for position, target in views:
        forward = [t - p for t, p in zip(target, position, strict=True)]
        cross = (
            forward[1] * up[2] - forward[2] * up[1],
            forward[2] * up[0] - forward[0] * up[2],
            forward[0] * up[1] - forward[1] * up[0],
        )
        scale = math.hypot(*forward) * math.hypot(*up)
        if math.hypot(*cross) <= 1e-9 * scale:
            at.child("up").error(f"{vector_text(up)} is parallel to the viewing direction")


def _build_camera(values, variant, at):
    orbit = values.get("orbit")
    return CameraSpec(
        values["name"] or f"camera{at.path[-1]}",
        None if orbit else values["position"],
        orbit.center if orbit else values["target"],
        values["up"],
        values["fov"],
        values["orthographic"],
        values["ortho_height"],
        orbit,
    )


CAMERA = Table(
    (
        Field("name", NAME, None, "used in output file names; unique", "`camera<index>`"),
        Field("up", DIRECTION, (0.0, 0.0, 1.0), "world up direction"),
        Field("fov", Number(0, 180, lo_open=True, hi_open=True), 40.0, "vertical field of view, degrees"),
        Field("orthographic", Bool(), False, "parallel projection"),
        Field(
            "ortho_height",
            Number(0, lo_open=True),
            2.0,
            "film height of an orthographic camera, world units",
        ),
    ),
    variants=(
        Variant(
            "position",
            "position",
            None,
            (
                Field("position", VEC3, (0.0, -2.0, 2.0), "the eye, world units"),
                Field("target", VEC3, (0.0, 0.0, 0.0), "the point looked at (not the position)"),
            ),
            "A fixed look-at camera.",
        ),
        Variant(
            "orbit",
            "orbit",
            None,
            (Field("orbit", ORBIT, REQUIRED, "a turntable orbit (a [cameras.orbit] or inline table)"),),
            "A turntable: one view per frame.",
        ),
    ),
    default_variant="position",
    validate=_check_camera,
    build=_build_camera,
    doc="A look-at camera (Z up by default), fixed or orbiting.",
)

# ------------------------------------------------------------------ render, displace, output


def _check_render(values, present, at):
    if values["steps_max"] < values["steps_min"]:
        at.child("steps_max").error(
            f"expected an integer ≥ steps_min = {values['steps_min']}, got {values['steps_max']}"
        )


RENDER = Table(
    (
        Field("mesh", NAME, None, "the mesh to shade", "the bake's low mesh, else the only mesh"),
        Field("material", NAME, "default", "its material (a name under [materials]; built-in default)"),
        Field(
            "modes",
            Either(
                String(("all",)),
                ListOf(String(values(ShadingMode))),
                convert=lambda v: values(ShadingMode) if v == "all" else v,
            ),
            None,
            '"all" or a list of shading modes, rendered in that order',
            '`["normal"]` with [bake] or [maps], else `[]`',
        ),
        *config_fields(ShadeConfig),
    ),
    validate=_check_render,
    doc="What to shade and how (`warpbump.shading.renderer.ShadeConfig`); every mode is rendered from every "
    "camera view.",
)


def _check_displace(values, present, at):
    adaptive = values["edge_length"] is not None or values["texel_density"]
    if values["levels"] is not None and adaptive:
        key = "edge_length" if values["edge_length"] is not None else "texel_density"
        at.child(key).error(DisplaceConfig.BOTH)
    if values["levels"] is None and not adaptive:
        at.error("give levels, edge_length or texel_density = true (how to tessellate)")
    if values["camera"] is not None and not values["screenshot"]:
        at.child("camera").error("only used by the screenshot (set screenshot = true)")


def _build_displace(values, variant, at):
    # mesh and camera defaults need the rest of the scene: `_assemble` makes the DisplaceSpec
    common = {f.name: values[f.name] for f in DISPLACE.fields}
    return {**common, "height": _height_spec(values, variant)}


DISPLACE = Table(
    (
        Field("mesh", NAME, None, "the mesh to displace", "render.mesh"),
        *config_fields(DisplaceConfig),
        Field("screenshot", Bool(), False, "render the displaced mesh with its problems highlighted"),
        Field("camera", NAME, None, "the camera of the screenshot", "the first camera"),
    ),
    variants=(
        Variant(
            "maps",
            "height",
            "maps",
            (
                Field(
                    "scale",
                    Number(),
                    None,
                    "displacement scale, mesh units (negative: inward)",
                    "the maps' own",
                ),
                Field("mid_level", Number(), None, "the height that stays on the surface", "the maps' own"),
            ),
            "The height of the scene's [bake] or [maps].",
        ),
        *_height_variants((), _SIGNED_SCALE),
    ),
    default_variant="maps",
    tag_docs={"height": _HEIGHT_TAG_DOC},
    validate=_check_displace,
    build=_build_displace,
    doc="Vertex displacement (`warpbump.geometry.tessellate`, then `warpbump.displacement.displace` "
    "along the smoothed normals), with the self-intersection diagnostics of "
    "`warpbump.displacement.intersect`.",
)

OUTPUT = Table(
    (
        Field(
            "directory",
            FilePath("output directory", directory=True, must_exist=False),
            None,
            "where everything is written (created), relative to the scene file",
            '`"out/<scene.name>"`',
        ),
        Field("width", integer(1, 16384), 640, "image width, pixels"),
        Field("height", integer(1, 16384), 480, "image height, pixels"),
        Field("samples", integer(choices=(1, 2, 4, 8)), 1, "n of the n×n sub-pixel samples"),
        Field(
            "artefacts",
            ListOf(String(tuple(ARTEFACTS))),
            ("renders",),
            "what to write: " + ", ".join(ARTEFACTS),
        ),
        Field("format", String(("png", "exr")), "png", "renders: PNG (sRGB) or EXR (linear)"),
    ),
    doc="Where and what to write.",
)

SCENE = Table(
    (
        Field("name", NAME, None, "the scene's name", "the file name without .toml"),
        Field("description", String(), "", "one line about the scene"),
        Field("version", integer(choices=(1,)), 1, "version of the scene format"),
    ),
    doc="About the scene.",
)

ROOT = Table(
    (
        Field("scene", SCENE, Fill({}), "about the scene"),
        Field("meshes", TableMap(MESH, "meshes", min_items=1), REQUIRED, "the meshes, by name"),
        Field("materials", TableMap(MATERIAL, "materials"), Fill({}), "the materials, by name"),
        Field("bake", BAKE, None, "a high → low bake (exclusive with [maps])"),
        Field("maps", MAPS, None, "ready maps (exclusive with [bake])"),
        Field("render", RENDER, Fill({}), "what to shade and how"),
        Field(
            "lights",
            ArrayOf(LIGHT, "light"),
            Fill([{"direction": [0.5, -0.3, 1.0]}]),
            "the lights",
            "one directional light `[0.5, -0.3, 1.0]`",
        ),
        Field("cameras", ArrayOf(CAMERA, "camera"), Fill([{}]), "the cameras", "one default camera"),
        Field("displace", DISPLACE, None, "a vertex displacement with diagnostics"),
        Field("output", OUTPUT, Fill({}), "where and what to write"),
    ),
    doc="A warpbump scene file (TOML). Paths are relative to the scene file.",
    schema_extra={"not": {"required": ["bake", "maps"]}},
)
