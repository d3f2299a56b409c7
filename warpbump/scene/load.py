"""`load_scene(path) -> Scene`: read, validate against the format (`format._ROOT`) and resolve the
cross references (mesh, material and camera names; the maps a mode needs; what an artefact needs)."""

from __future__ import annotations

import re
from pathlib import Path
from types import MappingProxyType
from typing import NoReturn

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    try:
        import tomli as tomllib  # type: ignore[no-redef]
    except ModuleNotFoundError:
        tomllib = None  # type: ignore[assignment]

from ..config import DisplaceConfig, ShadeConfig
from ..types import (
    InputError,
)
from .format import MATERIAL, ROOT
from .schema import NAME, At, Context, config_from_table
from .spec import NAME_PATTERN, DisplaceSpec, OutputSpec, RenderSpec, Scene, mode_maps
from .toml_lines import Locator

# ------------------------------------------------------------------ loading


def map_file_pattern(name: str) -> str:
    """The file (a glob for the horizon's blocks) that holds map `name` in a maps directory."""
    from ..io.maps import MAP_FILES, Encoding

    row = next(r for r in MAP_FILES if r.name == name)
    return f"{row.file}_*.exr" if row.encoding == Encoding.ANGLES else row.file


def load_scene(path) -> Scene:
    """Read and validate a scene file (see the module docstring and scenes/README.md).

    Raises:
        InputError: ``FILE:LINE: key.path: message`` for anything wrong or unknown.
    """
    path_arg = str(path)
    file = Path(path)
    if file.is_dir():
        raise InputError(f"scene path is a directory, not a file: {path_arg}")
    if not file.is_file():
        raise InputError(f"scene file not found: {path_arg}")
    try:
        text = file.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read scene file {path_arg}: {exc}") from exc
    if tomllib is None:
        raise InputError("reading scene files needs Python ≥ 3.11 (tomllib) or the tomli package")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", message)
        if m:
            message = f"{message[: m.start()]} (column {m.group(2)})"
        line = m.group(1) if m else Locator(text).line(())
        raise InputError(f"{path_arg}:{line}: invalid TOML: {message}") from None
    ctx = Context(path_arg, Locator(text), file.resolve().parent)
    return _assemble(ROOT.check(data, At(ctx, ())), file.resolve(), ctx)


def _assemble(v: dict, file: Path, ctx: Context) -> Scene:
    """The cross-table checks and defaults, then the `Scene`."""

    def fail(path: tuple, message: str) -> NoReturn:
        raise ctx.error(path, message)

    info, meshes, bake, maps = v["scene"], v["meshes"], v["bake"], v["maps"]
    if bake is not None and maps is not None:
        fail(("maps",), "give either [bake] or [maps], not both")
    mesh_names = ", ".join(meshes)

    def mesh_ref(path: tuple, name: str) -> str:
        if name not in meshes:
            fail(path, f'unknown mesh "{name}" (meshes: {mesh_names})')
        return name

    if bake is not None:
        for key in ("high", "low", "cage"):
            if getattr(bake, key) is not None:
                mesh_ref(("bake", key), getattr(bake, key))

    render_values = v["render"]
    displace_values = v["displace"]
    mesh = render_values["mesh"]
    if bake is not None:
        if mesh is not None and mesh != bake.low:
            fail(("render", "mesh"), f'the bake\'s maps fit only its low mesh "{bake.low}", got "{mesh}"')
        mesh = bake.low
    elif mesh is not None:
        mesh_ref(("render", "mesh"), mesh)
    elif displace_values is not None and displace_values["mesh"] is not None:
        mesh = mesh_ref(("displace", "mesh"), displace_values["mesh"])
    elif len(meshes) == 1:
        mesh = next(iter(meshes))
    else:
        fail(("render",), f"missing key mesh: which of the meshes ({mesh_names}) is shaded?")

    # shading modes and the maps they need
    has_maps = bake is not None or maps is not None
    modes = render_values["modes"]
    if modes is None:
        modes = ("normal",) if has_maps else ()
    if modes and not has_maps:
        fail(("render", "modes"), "shading needs maps: add [bake] or [maps], or set modes = []")
    if bake is not None and modes and "height" not in bake.config.maps:
        fail(("bake", "maps"), 'shading reads the "height" map: add it (or set render.modes = [])')
    for k, mode in enumerate(modes):
        where = ("render", "modes", k)
        for needed in mode_maps(mode):
            if bake is not None and needed not in bake.config.maps:
                fail(where, f'mode "{mode}" needs the "{needed}" map: add it to bake.maps')
            if maps is not None and maps.directory is not None and needed != "height":
                pattern = map_file_pattern(needed)
                if not any(maps.directory.glob(pattern)):
                    fail(where, f'mode "{mode}" needs {pattern} in {maps.directory}, which has none')
            if maps is not None and maps.height is not None and needed == "normal_object":
                fail(where, f'mode "{mode}" needs an object-space normal map; a height field has none')
    if maps is not None and maps.directory is not None:
        d = maps.directory
        if not (
            (d / "height.exr").is_file()
            or ((d / "height_normalized.png").is_file() and (d / "bake.json").is_file())
        ):
            fail(
                ("maps", "directory"),
                f"{d} has no height map (height.exr, or height_normalized.png with bake.json)",
            )

    # materials
    materials = dict(v["materials"])
    material = render_values["material"]
    if material not in materials:
        if material != "default":
            fail(
                ("render", "material"),
                f'unknown material "{material}" (materials: {", ".join(materials) or "none"})',
            )
        materials["default"] = MATERIAL.check({}, At(ctx, ("materials", "default")))
    for name in materials:
        if name != material:
            fail(("materials", name), f'defined but not used (render.material is "{material}")')

    # cameras
    cameras = v["cameras"]
    seen: dict[str, int] = {}
    for k, camera in enumerate(cameras):
        if camera.name in seen:
            fail(("cameras", k, "name"), f'"{camera.name}" is also the name of cameras[{seen[camera.name]}]')
        seen[camera.name] = k

    # displacement
    displace = None
    if displace_values is not None:
        d = dict(displace_values)
        d["mesh"] = mesh_ref(("displace", "mesh"), d["mesh"]) if d["mesh"] is not None else mesh
        if d["height"].source == "maps":
            if not has_maps:
                fail(("displace",), 'height = "maps" needs [bake] or [maps] (or give a height field)')
            if bake is not None and d["mesh"] != bake.low:
                fail(("displace", "mesh"), f'the bake\'s height fits only its low mesh "{bake.low}"')
        if d["camera"] is None:
            d["camera"] = cameras[0].name
        elif d["camera"] not in seen:
            fail(("displace", "camera"), f'unknown camera "{d["camera"]}" (cameras: {", ".join(seen)})')
        config = config_from_table(DisplaceConfig, d)
        displace = DisplaceSpec(d["mesh"], d["height"], config, d["screenshot"], d["camera"])

    # every mesh is used
    used = (
        {mesh}
        | ({bake.high, bake.low, bake.cage} if bake else set())
        | ({displace.mesh} if displace else set())
    )
    for name in meshes:
        if name not in used:
            fail(("meshes", name), "defined but not used by [bake], [render] or [displace]")

    # output
    name = info["name"] or file.stem
    if info["name"] is None and not re.match(NAME_PATTERN, name):
        fail(("scene",), f"missing key name: the file name {file.stem!r} is not {NAME.describe()}")
    out = dict(v["output"])
    if out["directory"] is None:
        out["directory"] = (ctx.base / "out" / name).resolve()
        if out["directory"].exists() and not out["directory"].is_dir():
            fail(("output",), f"the default output directory is not a directory: {out['directory']}")
    needs = {
        "renders": (bool(modes), "render.modes is empty"),
        "aovs": (bool(modes), "render.modes is empty"),
        "sheet": (bool(modes), "render.modes is empty"),
        "report": (
            "ground_truth" in modes and len(modes) > 1,
            'it compares modes with "ground_truth": render.modes needs both',
        ),
        "maps": (bake is not None, "the scene has no [bake]"),
        "displaced_mesh": (displace is not None, "the scene has no [displace]"),
    }
    for k, artefact in enumerate(out["artefacts"]):
        ok, why = needs[artefact]
        if not ok:
            fail(("output", "artefacts", k), f'"{artefact}" is impossible: {why}')

    render = RenderSpec(
        mesh, render_values["material"], tuple(modes), config_from_table(ShadeConfig, render_values)
    )
    return Scene(
        path=file,
        name=name,
        description=info["description"],
        version=info["version"],
        meshes=meshes,
        materials=MappingProxyType(materials),
        bake=bake,
        maps=maps,
        render=render,
        lights=v["lights"],
        cameras=cameras,
        displace=displace,
        output=OutputSpec(**out),
    )
