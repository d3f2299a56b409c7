"""Scene files (``scenes/*.toml``): parsing and validation, `load_scene(path) -> Scene`.

A scene names its meshes (files or procedural generators), where the surface detail comes from
(a high → low ``[bake]``, or ready ``[maps]``: a bake directory or a procedural height field),
a material, lights, cameras (fixed, or orbits for turntables), the shading modes and settings of
``[render]``, an optional vertex ``[displace]`` with its self-intersection diagnostics, and the
``[output]``. `scenes/README.md` documents every key; `scene_schema()` is the same format as a
JSON Schema (draft 2020-12), written to `scenes/schema.json` by `scripts/write_scene_schema.py`.

Everything the format knows is in ONE table of fields (the ``_ROOT`` tree of `_Table`, `_Field`
and value types below): the validator walks it, `scene_schema()` and
`scene_reference_markdown()` are generated from it. `load_scene` returns frozen dataclasses with
every default filled in, every path resolved against the scene file's directory (and checked to
exist), every enum and range checked, and the cross references (mesh, material and camera names;
which maps a mode needs; which blocks an artefact needs) resolved. Nothing is silently ignored:
an unknown key, a key that has no effect (``fov`` of an orthographic camera), a mesh or material
that nothing uses, all are errors.

Errors are `InputError` with one line: ``FILE:LINE: dotted.key[1].path: what is wrong``. tomllib
gives no positions, so `_Locator` scans the (already parsed, hence valid) TOML text once and
records the line of every table header, key, inline-table key and array item under its path in
the document; a path with no line of its own (a missing key, a default) reports the line of the
nearest enclosing table that has one.

This module is plain Python (no Warp): the names it accepts are the closed sets of
`warpbump.types`, and the keys of ``[bake]`` and ``[render]`` are the settings of
`warpbump.config`'s `BakeConfig` and `ShadeConfig` (`BakeSpec` and `RenderSpec` hold one).
Running a scene is the runner's job (`warpbump.scene.run`).
"""

from __future__ import annotations

import bisect
import dataclasses
import difflib
import enum
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, NoReturn

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    try:
        import tomli as tomllib  # type: ignore[no-redef]
    except ModuleNotFoundError:
        tomllib = None  # type: ignore[assignment]

from ..config import BakeConfig, Kind, SettingField, ShadeConfig, settings_of
from ..io.meshes import MESH_EXTENSIONS, TRIANGULATIONS
from ..types import (
    MODES,
    InputError,
    MapName,
    ShadingMode,
    values,
)

__all__ = [
    "ARTEFACTS",
    "GENERATORS",
    "BakeSpec",
    "CameraSpec",
    "DisplaceSpec",
    "HeightSpec",
    "LightSpec",
    "MapsSpec",
    "MaterialSpec",
    "MeshSpec",
    "OrbitSpec",
    "OutputSpec",
    "RenderSpec",
    "Scene",
    "load_scene",
    "scene_reference_markdown",
    "scene_schema",
    "scene_schema_text",
]

# ------------------------------------------------------------------ names (from warpbump.types)

IMAGE_EXTENSIONS = (".png", ".exr")


def _mode_maps(mode) -> tuple[str, ...]:
    """The bake maps `mode` reads (its `MODES` row), by name. The validator insists on each, the
    normal map too: the renderer would silently shade a missing one flat."""
    return tuple(name.value for name in MODES[ShadingMode(mode)].reads)


_MAP_FILES = {
    "normal_tangent": "normal_tangent.png",
    "normal_object": "normal_object.png",
    "horizon": "horizon_*.exr",
}

ARTEFACTS = {
    "renders": "one image per camera view and mode (`output.format`)",
    "aovs": "depth, world normal, UV and shadow passes (EXR) of every render",
    "sheet": "per camera view, the modes side by side",
    "report": "every mode's error against `ground_truth` (PSNR, ꟻLIP, hit-UV, shadows), "
    "as Markdown and JSON; needs `ground_truth` and one other mode",
    "maps": "the bake's maps directory (`save_maps`); needs `[bake]`",
    "displaced_mesh": "the displaced mesh of `[displace]` as a mesh file; needs `[displace]`",
}
"""Artefact names of `output.artefacts` and what each is."""

NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_-]*$"
DEVICE_PATTERN = r"^(cpu|cuda(:[0-9]+)?)$"
SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


# ------------------------------------------------------------------ the dataclasses


@dataclass(frozen=True)
class MeshSpec:
    """One entry of ``[meshes.NAME]``.

    Attributes:
        name: the key under ``[meshes]``.
        source: ``"file"`` or a generator name (a key of `GENERATORS`).
        file: the mesh file, absolute (``source == "file"``), else None.
        triangulation: quad split of a file's polygons (``load_mesh(triangulation=...)``), or
            None for a generator.
        params: the generator's keyword arguments (every default filled), empty for a file.
        origin: ``FILE:LINE: meshes.NAME.file`` where the scene names its file ("" for a
            generator), the prefix of an error in reading it.
    """

    name: str
    source: str
    file: Path | None
    triangulation: str | None
    params: Mapping[str, Any]
    origin: str = field(default="", compare=False, metadata={"internal": True})

    @property
    def function(self) -> str | None:
        """Name of the `warpbump.geometry.procedural` function that builds it (None for a file)."""
        return None if self.source == "file" else GENERATORS[self.source][0]


@dataclass(frozen=True)
class HeightSpec:
    """A height field: procedural, an image, or (``[displace]`` only) the scene's maps.

    Attributes:
        source: ``"bricks"`` (`warpbump.baking.height_normals.demo_height_field(size)`), ``"sinusoid"``
            (h = 0.5 + 0.5·sin(2π·pu·col/size)·cos(2π·pv·row/size), pu, pv = ``periods``),
            ``"image"`` (``file``), or ``"maps"`` (the height of ``[bake]`` / ``[maps]``).
        file: the image (``source == "image"``), absolute, else None.
        params: ``size`` (bricks, sinusoid) and ``periods`` (sinusoid).
        scale, mid_level: displacement = scale·(h − mid_level) mesh units along the smoothed
            normal; None (``"maps"`` only) = the maps' own.
        wrap: the field tiles (wrap borders); None for ``"maps"`` (the maps' own).
    """

    source: str
    file: Path | None
    params: Mapping[str, Any]
    scale: float | None
    mid_level: float | None
    wrap: bool | None


@dataclass(frozen=True)
class BakeSpec:
    """``[bake]``: the meshes (names of ``[meshes]``), the `BakeConfig` (every field a key of
    the table, same names; None = its derived default), and how the maps are written."""

    high: str
    low: str
    cage: str | None
    config: BakeConfig = field(metadata={"flatten": True})
    bit_depth: int = 16
    dither: bool = False


@dataclass(frozen=True)
class MapsSpec:
    """``[maps]``: ready maps, a bake directory (`warpbump.io.maps.load_maps`) or a height field
    (`SurfaceMaps.from_height`).

    Attributes:
        directory: the bake directory (absolute), or None.
        height: the height field, or None for a directory.
        texel_size: world size of one texel for `SurfaceMaps.from_height`; None = derive it from
            the mesh (√(surface area / UV area) / size). Always None for a directory.
        horizon_directions, horizon_distance: horizon map of `SurfaceMaps.from_height` (None for
            a directory).
    """

    directory: Path | None
    height: HeightSpec | None
    texel_size: float | None
    horizon_directions: int | None
    horizon_distance: int | None

    @property
    def source(self) -> str:
        """``"directory"`` or the height field's source."""
        return "directory" if self.directory is not None else self.height.source


@dataclass(frozen=True)
class MaterialSpec:
    """``[materials.NAME]``: a constant ``albedo`` (linear RGB) or an ``albedo_texture`` (exactly
    one is not None), Blinn-Phong ``specular`` and ``shininess``."""

    name: str
    albedo: tuple[float, float, float] | None
    albedo_texture: Path | None
    specular: float
    shininess: float


@dataclass(frozen=True)
class LightSpec:
    """``[[lights]]``: directional (``direction`` towards the light) or point (``position``);
    exactly one is not None."""

    direction: tuple[float, float, float] | None
    position: tuple[float, float, float] | None
    color: tuple[float, float, float]

    def light_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of `warpbump.shading.renderer.Light`."""
        return {"direction": self.direction, "position": self.position, "color": self.color}


@dataclass(frozen=True)
class OrbitSpec:
    """A turntable orbit around the world Z axis through ``center``.

    Frame k (of ``frames``) sits at azimuth a = start_azimuth + k·sweep/frames degrees (a full
    turn never repeats its first frame) and the given elevation e: position = center +
    radius·(cos e·cos a, cos e·sin a, sin e); azimuth −90° is the −Y side. It looks at ``center``.
    """

    center: tuple[float, float, float]
    radius: float
    elevation: float
    frames: int
    start_azimuth: float
    sweep: float

    def positions(self) -> tuple[tuple[float, float, float], ...]:
        out = []
        e = math.radians(self.elevation)
        for k in range(self.frames):
            a = math.radians(self.start_azimuth + k * self.sweep / self.frames)
            offset = (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))
            out.append(tuple(c + self.radius * o for c, o in zip(self.center, offset, strict=True)))
        return tuple(out)


@dataclass(frozen=True)
class CameraSpec:
    """``[[cameras]]``: a fixed look-at camera (``position`` → ``target``) or an ``orbit`` (then
    ``position`` is None and ``target`` is the orbit's centre).

    Attributes:
        name: unique; default ``camera<index>``.
        up, fov, orthographic, ortho_height: as `warpbump.shading.renderer.Camera`.
    """

    name: str
    position: tuple[float, float, float] | None
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fov: float
    orthographic: bool
    ortho_height: float
    orbit: OrbitSpec | None

    def views(self) -> tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]:
        """(position, target) per frame: one for a fixed camera, ``orbit.frames`` for an orbit."""
        if self.orbit is None:
            return ((self.position, self.target),)
        return tuple((p, self.target) for p in self.orbit.positions())

    def camera_kwargs(self, output: OutputSpec) -> tuple[dict[str, Any], ...]:
        """Keyword arguments of `warpbump.shading.renderer.Camera`, one dict per view."""
        common = {
            "up": self.up,
            "fov": self.fov,
            "orthographic": self.orthographic,
            "ortho_height": self.ortho_height,
            "width": output.width,
            "height": output.height,
            "samples": output.samples,
        }
        return tuple({"position": p, "target": t, **common} for p, t in self.views())


@dataclass(frozen=True)
class RenderSpec:
    """``[render]``: the mesh and material to shade, the modes (`ShadingMode` values, in order)
    and the `ShadeConfig` of every setting a scene may give (all but the per-mode ``mode`` and
    the material's ``albedo``/``specular``/``shininess``)."""

    mesh: str
    material: str
    modes: tuple[str, ...]
    config: ShadeConfig = field(metadata={"flatten": True})

    def shade_config(self, mode: str, material: MaterialSpec) -> ShadeConfig:
        """The renderer's settings for `mode` with `material`. With an albedo texture the constant
        albedo is (1, 1, 1): the texture is the colour."""
        albedo = material.albedo if material.albedo is not None else (1.0, 1.0, 1.0)
        return dataclasses.replace(
            self.config,
            mode=ShadingMode(mode),
            albedo=albedo,
            specular=material.specular,
            shininess=material.shininess,
        )


@dataclass(frozen=True)
class DisplaceSpec:
    """``[displace]``: `warpbump.displacement.displace.displace` of ``mesh`` by ``height`` after `tessellate`
    (either ``levels``, or ``edge_length`` and/or ``texel_density``), with the diagnostics of
    `warpbump.displacement.intersect` (as ``warpbump check`` does). ``height.scale`` may be negative here.

    Attributes:
        texel_density: tessellate until every edge spans at most one texel of the height field.
        keep_hard_edges: `warpbump.displacement.displace.displace(keep_hard_edges=...)`.
        check: look for folds and self-intersections of the displaced mesh (a report).
        screenshot: render the displaced mesh with the problems highlighted from ``camera``.
        camera: a camera name (default: the first camera).
    """

    mesh: str
    height: HeightSpec
    levels: int | None
    edge_length: float | None
    texel_density: bool
    keep_hard_edges: bool
    check: bool
    screenshot: bool
    camera: str


@dataclass(frozen=True)
class OutputSpec:
    """``[output]``: where and what to write. ``directory`` is absolute (it need not exist yet);
    ``width``/``height`` in pixels, ``samples`` the n of the n×n sub-pixel grid; ``artefacts``
    names of `ARTEFACTS`; ``format`` of the renders."""

    directory: Path
    width: int
    height: int
    samples: int
    artefacts: tuple[str, ...]
    format: str


@dataclass(frozen=True)
class Scene:
    """A validated scene file (see `load_scene`).

    Attributes:
        path: the scene file, absolute. name: ``scene.name`` (default: the file's stem).
        meshes: every mesh by name (each is used by bake, render or displace).
        materials: every material by name; holds the built-in ``"default"`` when the render uses
            it without defining it.
        bake, maps: at most one is not None (neither: nothing to shade; ``render.modes`` is
            empty).
        lights, cameras: at least one each (defaults: one directional light, one camera).
    """

    path: Path
    name: str
    description: str
    version: int
    meshes: Mapping[str, MeshSpec]
    materials: Mapping[str, MaterialSpec]
    bake: BakeSpec | None
    maps: MapsSpec | None
    render: RenderSpec
    lights: tuple[LightSpec, ...]
    cameras: tuple[CameraSpec, ...]
    displace: DisplaceSpec | None
    output: OutputSpec

    @property
    def mesh(self) -> MeshSpec:
        """The mesh that is shaded (``render.mesh``)."""
        return self.meshes[self.render.mesh]

    @property
    def material(self) -> MaterialSpec:
        """The material of the shaded mesh (``render.material``)."""
        return self.materials[self.render.material]

    def camera(self, name: str) -> CameraSpec:
        return next(c for c in self.cameras if c.name == name)

    def as_dict(self) -> dict[str, Any]:
        """The whole scene as JSON-ready data (paths as strings), e.g. for a run's sidecar."""
        return _jsonable(self)


def _jsonable(value):
    if is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in fields(value):
            if f.metadata.get("internal"):
                continue
            if f.metadata.get("flatten"):  # a config's scene settings, as keys of the table
                config = getattr(value, f.name)
                out.update(
                    (c.name, _jsonable(getattr(config, c.name))) for c in _scene_settings(type(config))
                )
            else:
                out[f.name] = _jsonable(getattr(value, f.name))
        return out
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


# ------------------------------------------------------------------ locating lines

_BARE = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")
_ESCAPES = {"b": "\b", "t": "\t", "n": "\n", "f": "\f", "r": "\r", '"': '"', "\\": "\\", "e": "\x1b"}


class _Locator:
    """Line numbers (1-based) of a TOML document's tables, keys and array items by path.

    A path is a tuple of keys and array indices as in the parsed document: ``("cameras", 1,
    "fov")`` for the ``fov`` of the second ``[[cameras]]`` (or of the second inline table of
    ``cameras = [...]``). The scanner follows TOML's structure (headers, dotted and quoted keys,
    the four kinds of strings, arrays, inline tables, comments); the text has already been parsed
    by tomllib, so it is valid. Implicitly created tables (``meshes`` of ``[meshes.low]``) get the
    line where they first appear; an explicit header later replaces it.
    """

    def __init__(self, text: str):
        self.text = text
        self.lines: dict[tuple, int] = {}
        self._newlines = [i for i, c in enumerate(text) if c == "\n"]
        self._explicit: set[tuple] = set()
        self._aot: dict[tuple, int] = {}  # array-of-tables path -> number of [[...]] so far
        try:
            self._document()
        except (IndexError, ValueError):  # never expected on valid TOML; lookups fall back
            pass

    def line(self, path: tuple) -> int:
        """Line of `path`, else of its nearest enclosing table or array that has one, else 1."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return 1

    # -- scanning
    def _line_at(self, i: int) -> int:
        return bisect.bisect_left(self._newlines, i) + 1

    def _skip(self, i: int, newlines: bool = False) -> int:
        t, n = self.text, len(self.text)
        while i < n:
            c = t[i]
            if c in " \t\r" or (newlines and c == "\n"):
                i += 1
            elif newlines and c == "#":
                j = t.find("\n", i)
                i = n if j < 0 else j
            else:
                break
        return i

    def _document(self) -> None:
        t, n = self.text, len(self.text)
        table: tuple = ()
        i = 0
        while True:
            i = self._skip(i, newlines=True)
            if i >= n:
                return
            line = self._line_at(i)
            if t.startswith("[[", i):
                keys, i = self._key(i + 2)
                i = self._expect(i, "]]")
                base = (*self._resolve(keys[:-1], line), keys[-1])
                index = self._aot.get(base, 0)
                self._aot[base] = index + 1
                self.lines.setdefault(base, line)
                table = (*base, index)
                self._mark(table, line)
            elif t[i] == "[":
                keys, i = self._key(i + 1)
                i = self._expect(i, "]")
                table = self._resolve(keys, line)
                self._mark(table, line)
            else:
                keys, i = self._key(i)
                path = self._record(table, keys, line)
                i = self._skip(self._expect(i, "="))
                i = self._value(i, path)

    def _expect(self, i: int, token: str) -> int:
        i = self._skip(i)
        if not self.text.startswith(token, i):
            raise ValueError(f"expected {token!r} at {i}")
        return i + len(token)

    def _mark(self, path: tuple, line: int) -> None:
        if path not in self._explicit:
            self._explicit.add(path)
            self.lines[path] = line

    def _resolve(self, keys: list[str], line: int) -> tuple:
        """A header's keys as a document path: arrays of tables step into their last item."""
        path: tuple = ()
        for key in keys:
            path = (*path, key)
            self.lines.setdefault(path, line)
            if path in self._aot:
                path = (*path, self._aot[path] - 1)
        return path

    def _record(self, prefix: tuple, keys: list[str], line: int) -> tuple:
        for k in range(1, len(keys)):
            self.lines.setdefault((*prefix, *keys[:k]), line)
        path = (*prefix, *keys)
        self.lines[path] = line
        return path

    def _key(self, i: int) -> tuple[list[str], int]:
        t = self.text
        keys = []
        while True:
            i = self._skip(i)
            if t[i] == '"':
                key, i = self._basic_string(i)
            elif t[i] == "'":
                j = t.index("'", i + 1)
                key, i = t[i + 1 : j], j + 1
            else:
                j = i
                while j < len(t) and t[j] in _BARE:
                    j += 1
                if j == i:
                    raise ValueError(f"no key at {i}")
                key, i = t[i:j], j
            keys.append(key)
            i = self._skip(i)
            if i < len(t) and t[i] == ".":
                i += 1
                continue
            return keys, i

    def _basic_string(self, i: int) -> tuple[str, int]:
        t = self.text
        out = []
        j = i + 1
        while t[j] != '"':
            if t[j] == "\\":
                e = t[j + 1]
                if e in _ESCAPES:
                    out.append(_ESCAPES[e])
                    j += 2
                elif e in "xuU":
                    width = {"x": 2, "u": 4, "U": 8}[e]
                    out.append(chr(int(t[j + 2 : j + 2 + width], 16)))
                    j += 2 + width
                else:
                    j += 2
            else:
                out.append(t[j])
                j += 1
        return "".join(out), j + 1

    def _multiline_string(self, i: int, quote: str) -> int:
        t = self.text
        j = i + 3
        while True:
            if quote == '"' and t[j] == "\\":
                j += 2
            elif t.startswith(quote * 3, j):
                end = j + 3
                while end < len(t) and t[end] == quote and end < j + 5:
                    end += 1
                return end
            else:
                j += 1

    def _value(self, i: int, path: tuple) -> int:
        t, n = self.text, len(self.text)
        if t.startswith('"""', i) or t.startswith("'''", i):
            return self._multiline_string(i, t[i])
        c = t[i]
        if c == '"':
            return self._basic_string(i)[1]
        if c == "'":
            return t.index("'", i + 1) + 1
        if c == "[":
            i += 1
            k = 0
            while True:
                i = self._skip(i, newlines=True)
                if t[i] == "]":
                    return i + 1
                self.lines[(*path, k)] = self._line_at(i)
                i = self._skip(self._value(i, (*path, k)), newlines=True)
                k += 1
                if t[i] == ",":
                    i += 1
                elif t[i] != "]":
                    raise ValueError(f"bad array at {i}")
        if c == "{":
            i += 1
            while True:
                i = self._skip(i, newlines=True)
                if t[i] == "}":
                    return i + 1
                if t[i] == ",":
                    i += 1
                    continue
                line = self._line_at(i)
                keys, i = self._key(i)
                inner = self._record(path, keys, line)
                i = self._skip(self._expect(i, "="))
                i = self._value(i, inner)
        while i < n and t[i] not in ",]}\n#":
            i += 1
        return i


# ------------------------------------------------------------------ validation machinery


class _Context:
    def __init__(self, label: str, locator: _Locator, base: Path):
        self.label = label
        self.locator = locator
        self.base = base

    def error(self, path: tuple, message: str) -> InputError:
        where = f"{self.label}:{self.locator.line(path)}"
        dotted = dotted_path(path)
        return InputError(f"{where}: {dotted}: {message}" if dotted else f"{where}: {message}")


class _At:
    """A position in the document being validated."""

    __slots__ = ("ctx", "path")

    def __init__(self, ctx: _Context, path: tuple):
        self.ctx = ctx
        self.path = path

    def child(self, key) -> _At:
        return _At(self.ctx, (*self.path, key))

    def error(self, message: str) -> NoReturn:
        raise self.ctx.error(self.path, message)


def dotted_path(path: tuple) -> str:
    """``("cameras", 1, "fov")`` → ``cameras[1].fov`` (keys that are not bare are quoted)."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            key = part if part and all(c in _BARE for c in part) else json.dumps(part, ensure_ascii=False)
            out += f".{key}" if out else key
    return out


def _show(value) -> str:
    """A value as the user wrote it (TOML-ish), for 'got ...'."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        text = "[" + ", ".join(_show(v) for v in value) + "]"
        return text if len(text) <= 60 else f"a list of {len(value)} items"
    return f"{value} (a date/time)"


def _num(x: float) -> str:
    return f"{x:g}"


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _or(items) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def _toml(value) -> str:
    """A default value in TOML syntax, for the reference."""
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float):
        return _num(value) if value != int(value) else f"{value:.1f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


class _Type:
    """A value type: checks a parsed TOML value, describes itself, gives its JSON Schema."""

    def accepts(self, value) -> bool:  # the right kind of value (range aside), for _Either
        raise NotImplementedError

    def check(self, value, at: _At):
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError

    def schema(self) -> dict:
        raise NotImplementedError

    def fail(self, value, at: _At) -> NoReturn:
        at.error(f"expected {self.describe()}, got {_show(value)}")


class _Bool(_Type):
    def accepts(self, value) -> bool:
        return isinstance(value, bool)

    def check(self, value, at):
        if not isinstance(value, bool):
            self.fail(value, at)
        return value

    def describe(self):
        return "true or false"

    def schema(self):
        return {"type": "boolean"}


class _Number(_Type):
    def __init__(self, lo=None, hi=None, *, lo_open=False, hi_open=False, integer=False, choices=None):
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open
        self.integer, self.choices = integer, choices

    def accepts(self, value) -> bool:
        if isinstance(value, bool):
            return False
        return isinstance(value, int) or (not self.integer and isinstance(value, float))

    def check(self, value, at):
        if not self.accepts(value) or (isinstance(value, float) and not math.isfinite(value)):
            self.fail(value, at)
        if self.choices is not None and value not in self.choices:
            self.fail(value, at)
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            self.fail(value, at)
        if self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi):
            self.fail(value, at)
        return int(value) if self.integer else float(value)

    def describe(self):
        kind = "an integer" if self.integer else "a number"
        if self.choices is not None:
            if len(self.choices) == 1:
                return f"{kind} equal to {self.choices[0]}"
            return f"{kind}, one of {', '.join(map(str, self.choices))}"
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"{kind} in {left}{_num(self.lo)}, {_num(self.hi)}{right}"
        if self.lo is not None:
            return f"{kind} {'>' if self.lo_open else '≥'} {_num(self.lo)}"
        if self.hi is not None:
            return f"{kind} {'<' if self.hi_open else '≤'} {_num(self.hi)}"
        return kind

    def schema(self):
        out: dict[str, Any] = {"type": "integer" if self.integer else "number"}
        if self.choices is not None:
            out["enum"] = list(self.choices)
        if self.lo is not None:
            out["exclusiveMinimum" if self.lo_open else "minimum"] = self.lo
        if self.hi is not None:
            out["exclusiveMaximum" if self.hi_open else "maximum"] = self.hi
        return out


def _int(lo=None, hi=None, **kw) -> _Number:
    return _Number(lo, hi, integer=True, **kw)


class _String(_Type):
    def __init__(self, choices=None, pattern=None, what=None):
        self.choices, self.pattern, self.what = choices, pattern, what

    def accepts(self, value) -> bool:
        return isinstance(value, str)

    def check(self, value, at):
        if not isinstance(value, str):
            self.fail(value, at)
        if self.choices is not None and value not in self.choices:
            close = difflib.get_close_matches(value, self.choices, n=1)
            hint = f'; did you mean "{close[0]}"?' if close else ""
            at.error(f"expected {self.describe()}, got {_show(value)}{hint}")
        if self.pattern is not None and not re.match(self.pattern, value):
            self.fail(value, at)
        return value

    def describe(self):
        if self.choices is not None:
            options = ", ".join(json.dumps(c) for c in self.choices)
            return f"one of {options}" if len(self.choices) > 1 else options
        return self.what or "a string"

    def schema(self):
        out: dict[str, Any] = {"type": "string"}
        if self.choices is not None:
            out["enum"] = list(self.choices)
        if self.pattern is not None:
            out["pattern"] = self.pattern
        return out


_NAME = _String(
    pattern=NAME_PATTERN, what="a name (letters, digits, _ and -; not starting with a digit or -)"
)
_DEVICE = _String(pattern=DEVICE_PATTERN, what='a Warp device name ("cpu", "cuda", "cuda:N")')


class _Vector(_Type):
    def __init__(self, n=3, lo=None, hi=None, *, integer=False, nonzero=False, what="numbers"):
        self.n, self.nonzero, self.what = n, nonzero, what
        self.item = _Number(lo, hi, integer=integer)

    def accepts(self, value) -> bool:
        return isinstance(value, list)

    def check(self, value, at):
        if not isinstance(value, list) or len(value) != self.n:
            self.fail(value, at)
        out = tuple(self.item.check(v, at.child(k)) for k, v in enumerate(value))
        if self.nonzero and not any(out):
            self.fail(value, at)
        return out

    def describe(self):
        parts = self.item.describe().split(" ", 2)  # "a number ≥ 0" → the bounds "≥ 0"
        bounds = parts[2] if len(parts) > 2 else ""
        kind = "integers" if self.item.integer else self.what
        text = f"a list of {self.n} {kind}" + (f" {bounds}" if bounds else "")
        return text + (", not all zero" if self.nonzero else "")

    def schema(self):
        out = {"type": "array", "items": self.item.schema(), "minItems": self.n, "maxItems": self.n}
        if self.nonzero:
            out["not"] = {"items": {"const": 0}}
        return out


_COLOR = _Vector(3, 0, what="numbers (linear RGB)")
_ALBEDO = _Vector(3, 0, 1, what="numbers (linear RGB)")
_VEC3 = _Vector(3)
_DIRECTION = _Vector(3, nonzero=True)


class _List(_Type):
    def __init__(self, item: _Type, *, min_items=0, unique=True):
        self.item, self.min_items, self.unique = item, min_items, unique

    def accepts(self, value) -> bool:
        return isinstance(value, list)

    def check(self, value, at):
        if not isinstance(value, list) or len(value) < self.min_items:
            self.fail(value, at)
        out = []
        for k, v in enumerate(value):
            item = self.item.check(v, at.child(k))
            if self.unique and item in out:
                at.child(k).error(f"{_show(v)} is listed twice")
            out.append(item)
        return tuple(out)

    def describe(self):
        what = "a list" if not self.min_items else "a non-empty list"
        return f"{what} of distinct items, each {self.item.describe()}"

    def schema(self):
        out = {"type": "array", "items": self.item.schema()}
        if self.min_items:
            out["minItems"] = self.min_items
        if self.unique:
            out["uniqueItems"] = True
        return out


class _Either(_Type):
    """The first alternative whose kind of value matches; `convert` maps the result."""

    def __init__(self, *alternatives: _Type, convert: Callable = lambda v: v):
        self.alternatives, self.convert = alternatives, convert

    def accepts(self, value) -> bool:
        return any(a.accepts(value) for a in self.alternatives)

    def check(self, value, at):
        for alternative in self.alternatives:
            if alternative.accepts(value):
                if isinstance(alternative, (_Bool, _Number, _String)):
                    try:
                        return self.convert(alternative.check(value, at))
                    except InputError:
                        self.fail(value, at)  # name every alternative
                return self.convert(alternative.check(value, at))
        self.fail(value, at)

    def describe(self):
        return " or ".join(a.describe() for a in self.alternatives)

    def schema(self):
        return {"oneOf": [a.schema() for a in self.alternatives]}


class _Path(_Type):
    """A path relative to the scene file's directory (or absolute), resolved and checked."""

    def __init__(self, what: str, *, extensions=None, directory=False, must_exist=True):
        self.what, self.extensions, self.directory, self.must_exist = what, extensions, directory, must_exist

    def accepts(self, value) -> bool:
        return isinstance(value, str)

    def check(self, value, at):
        if not isinstance(value, str) or not value:
            self.fail(value, at)
        path = (at.ctx.base / value).resolve()
        if self.directory:
            if path.exists() and not path.is_dir():
                at.error(f"{self.what} is not a directory: {path}")
            if self.must_exist and not path.is_dir():
                at.error(f"{self.what} not found: {path}")
            return path
        if self.extensions and path.suffix.lower() not in self.extensions:
            at.error(
                f"unsupported {self.what} format {path.suffix or '(no extension)'} for {path}; "
                f"use one of {', '.join(self.extensions)}"
            )
        if not path.exists():
            at.error(f"{self.what} not found: {path}")
        if not path.is_file():
            at.error(f"{self.what} is not a file: {path}")
        return path

    def describe(self):
        if self.directory:
            return "a directory path (string)"
        exts = f" ({', '.join(self.extensions)})" if self.extensions else ""
        return f"a file path{exts}"

    def schema(self):
        return {"type": "string", "minLength": 1}


class _Required:
    def __repr__(self):
        return "REQUIRED"


REQUIRED = _Required()


@dataclass(frozen=True)
class _Fill:
    """Default of a table or list: validate this value as if it had been written."""

    value: Any


@dataclass(frozen=True)
class _Field:
    name: str
    type: _Type
    default: Any = REQUIRED  # REQUIRED, None (absent = None), a value, or a _Fill
    doc: str = ""
    default_doc: str | None = None  # the reference's text for a derived default

    def reference_default(self) -> str:
        if self.default_doc is not None:
            return self.default_doc
        if self.default is REQUIRED:
            return "required"
        if self.default is None:
            return "—"
        if isinstance(self.default, _Fill):
            return "see below"
        return f"`{_toml(self.default)}`"

    def schema(self) -> dict:
        out = {"description": self.doc, **self.type.schema()}
        if self.default is not REQUIRED and self.default is not None and not isinstance(self.default, _Fill):
            out["default"] = _jsonable(self.default)
        return out


@dataclass(frozen=True)
class _Variant:
    """One shape of a table: chosen by the presence of `tag` (value None) or by `tag = value`."""

    name: str
    tag: str
    value: str | None
    fields: tuple[_Field, ...]
    doc: str = ""
    validate: Callable | None = None

    def title(self) -> str:
        return f"{self.tag} = {json.dumps(self.value)}" if self.value is not None else self.tag


class _Table(_Type):
    """A table of known keys, optionally in several shapes (variants); `build` makes the spec."""

    def __init__(
        self,
        fields: tuple[_Field, ...] = (),
        *,
        variants: tuple[_Variant, ...] = (),
        default_variant: str | None = None,
        tag_docs: Mapping[str, str] = MappingProxyType({}),
        validate: Callable | None = None,
        build: Callable | None = None,
        doc: str = "",
        what: str = "a table",
        schema_extra: Mapping[str, Any] = MappingProxyType({}),
    ):
        self.fields, self.variants, self.default_variant = fields, variants, default_variant
        self.tag_docs, self.validate, self.build, self.doc = tag_docs, validate, build, doc
        self.what, self.schema_extra = what, schema_extra

    def accepts(self, value) -> bool:
        return isinstance(value, dict)

    def describe(self):
        return self.what

    def _tags(self) -> list[str]:
        return list(dict.fromkeys(v.tag for v in self.variants))

    def _select(self, data: dict, at: _At) -> _Variant | None:
        if not self.variants:
            return None
        tags = self._tags()
        present = [key for key in data if key in tags]  # in the file's order
        if len(present) > 1:
            at.child(present[1]).error(f"give only one of {_or(present)}")
        if not present:
            if self.default_variant is not None:
                return next(v for v in self.variants if v.name == self.default_variant)
            at.error(f"missing key: give {_or(tags)}")
        candidates = [v for v in self.variants if v.tag == present[0]]
        if candidates[0].value is None:
            return candidates[0]
        value = data[present[0]]
        for v in candidates:
            if isinstance(value, str) and v.value == value:
                return v
        options = ", ".join(json.dumps(v.value) for v in candidates)
        at.child(present[0]).error(f"expected one of {options}, got {_show(value)}")

    def _fields_of(self, variant: _Variant | None) -> tuple[_Field, ...]:
        return self.fields + (variant.fields if variant else ())

    def check(self, value, at):
        if not isinstance(value, dict):
            self.fail(value, at)
        variant = self._select(value, at)
        known = {f.name: f for f in self._fields_of(variant)}
        out: dict[str, Any] = {}
        for key, item in value.items():
            if variant is not None and variant.value is not None and key == variant.tag:
                continue
            if key not in known:
                self._unknown(key, variant, known, at)
            out[key] = known[key].type.check(item, at.child(key))
        for f in known.values():
            if f.name in out:
                continue
            if f.default is REQUIRED:
                at.child(f.name).error(f"missing required key ({f.type.describe()})")
            out[f.name] = (
                f.type.check(f.default.value, at.child(f.name)) if isinstance(f.default, _Fill) else f.default
            )
        present = set(value)
        if variant is not None and variant.validate is not None:
            variant.validate(out, present, at)
        if self.validate is not None:
            self.validate(out, present, at)
        return self.build(out, variant, at) if self.build else out

    def _unknown(self, key: str, variant: _Variant | None, known: Mapping, at: _At) -> NoReturn:
        allowed = [*([variant.tag] if variant is not None and variant.value is not None else []), *known]
        close = difflib.get_close_matches(key, allowed, n=1)
        hint = f'; did you mean "{close[0]}"?' if close else ""
        owners = [
            v.title() for v in self.variants if v is not variant and any(f.name == key for f in v.fields)
        ]
        if variant is not None and owners:
            at.child(key).error(
                f"unknown key for {variant.title()} (its keys: {', '.join(allowed)}); "
                f"it belongs to {_or(owners)}"
            )
        at.child(key).error(f"unknown key (allowed: {', '.join(allowed)}){hint}")

    def schema(self):
        def branch(variant: _Variant | None) -> dict:
            props, required = {}, []
            if variant is not None and variant.value is not None:
                props[variant.tag] = {
                    "description": self.tag_docs.get(variant.tag, ""),
                    "const": variant.value,
                }
                required.append(variant.tag)
            for f in self._fields_of(variant):
                props[f.name] = f.schema()
                if f.default is REQUIRED:
                    required.append(f.name)
            out: dict[str, Any] = {"type": "object"}
            if variant is not None:
                out = {"title": variant.title(), "description": variant.doc, **out}
            out["properties"] = props
            if required:
                out["required"] = required
            out["additionalProperties"] = False
            return out

        head: dict[str, Any] = {"description": self.doc} if self.doc else {}
        if not self.variants:
            return {**head, **branch(None), **self.schema_extra}
        return {**head, "type": "object", "oneOf": [branch(v) for v in self.variants], **self.schema_extra}


class _TableMap(_Type):
    """``[NAME.<name>]`` tables: any names, each a `_Table`."""

    def __init__(self, item: _Table, what: str, *, min_items: int = 0):
        self.item, self.what, self.min_items = item, what, min_items

    def accepts(self, value) -> bool:
        return isinstance(value, dict)

    def check(self, value, at):
        if not isinstance(value, dict) or len(value) < self.min_items:
            self.fail(value, at)
        out = {}
        for name, item in value.items():
            if not re.match(NAME_PATTERN, name):
                at.child(name).error(f"bad name: use {_NAME.describe()}")
            out[name] = self.item.check(item, at.child(name))
        return MappingProxyType(out)

    def describe(self):
        some = " (at least one)" if self.min_items else ""
        return f"a table of named {self.what}{some}"

    def schema(self):
        out = {"type": "object", "propertyNames": {"pattern": NAME_PATTERN}}
        if self.min_items:
            out["minProperties"] = self.min_items
        return {**out, "additionalProperties": self.item.schema()}


class _ArrayOf(_Type):
    """``[[NAME]]`` (or ``NAME = [{...}, ...]``): a list of `_Table`."""

    def __init__(self, item: _Table, what: str, *, min_items=1):
        self.item, self.what, self.min_items = item, what, min_items

    def accepts(self, value) -> bool:
        return isinstance(value, list)

    def check(self, value, at):
        if not isinstance(value, list) or len(value) < self.min_items:
            self.fail(value, at)
        return tuple(self.item.check(v, at.child(k)) for k, v in enumerate(value))

    def describe(self):
        return f"an array of {self.what} tables (at least {self.min_items})"

    def schema(self):
        return {"type": "array", "items": self.item.schema(), "minItems": self.min_items}


def _positive(name, default, doc, **kw) -> _Field:
    return _Field(name, _Number(0, lo_open=True, **kw), default, doc)


def _scene_settings(config: type) -> tuple[SettingField, ...]:
    return tuple(f for f in settings_of(config) if f.setting.scene)


def _setting_type(f: SettingField) -> _Type:
    """The scene format's type of a config field, from its `Setting`."""
    s = f.setting
    if s.kind == Kind.DEVICE:
        return _DEVICE
    if s.kind == Kind.MAPS:
        return _List(_String(values(MapName)), min_items=1)
    if s.kind == Kind.PADDING:
        return _Either(_int(0), _String(("full",)), convert=lambda v: None if v == "full" else v)
    if s.kind == Kind.COLOR:
        return _COLOR
    if s.closed_set is not None:
        return _String(values(s.closed_set))
    if f.type == "bool":
        return _Bool()
    if s.choices is not None and all(isinstance(c, str) for c in s.choices):
        return _String(s.choices)
    return _Number(s.lo, s.hi, lo_open=s.lo_open, integer=f.type.startswith("int"), choices=s.choices)


def _config_fields(config: type) -> tuple[_Field, ...]:
    """The keys of a table that sets the fields of `config` (a `warpbump.config` class)."""
    return tuple(
        _Field(
            f.name,
            _setting_type(f),
            f.default.value if isinstance(f.default, enum.Enum) else f.default,
            f.setting.doc,
            f.setting.default_doc,
        )
        for f in _scene_settings(config)
    )


def _config(config: type, checked: Mapping[str, Any]):
    """`config` built from a table's checked values (closed sets as their enum members)."""
    kwargs = {}
    for f in _scene_settings(config):
        value = checked[f.name]
        if isinstance(f.default, enum.Enum) and value is not None:
            value = type(f.default)(value)
        kwargs[f.name] = value
    return config(**kwargs)


# ------------------------------------------------------------------ the format: meshes


def _check_less(small: str, big: str, what: str, *, factor: float = 1.0, strict: bool = True):
    def validate(values, present, at):
        limit = values[big] * factor
        if values[small] > limit or (strict and values[small] == limit):
            rel = "<" if strict else "≤"
            scale = f"{_num(factor)}·" if factor != 1 else ""
            at.child(small).error(
                f"{what}: expected {rel} {scale}{big} = {_num(limit)}, got {_num(values[small])}"
            )

    return validate


def _all(*validators):
    def validate(values, present, at):
        for v in validators:
            v(values, present, at)

    return validate


_GEN_RINGS = _int(2, 8192)
_GEN_SEGMENTS = _int(3, 16384)

GENERATORS: dict[str, tuple[str, str, tuple[_Field, ...], Callable | None]] = {
    "plane": (
        "plane",
        "A square in the z = 0 plane facing +z, centred at the origin, UVs over [0, 1]².",
        (
            _positive("size", 1.0, "side length, mesh units"),
            _Field("segments", _int(1, 4096), 1, "quads along each side"),
            _Field("mirrored_u", _Bool(), False, "mirror the UVs along u (a mirrored shell)"),
        ),
        None,
    ),
    "sphere": (
        "uv_sphere",
        "A latitude/longitude sphere centred at the origin, with a UV seam and two poles.",
        (
            _positive("radius", 1.0, "radius, mesh units"),
            _Field("rings", _GEN_RINGS, 16, "rings from pole to pole"),
            _Field("segments", _GEN_SEGMENTS, 32, "segments around the equator"),
        ),
        None,
    ),
    "box": (
        "box",
        "An axis-aligned cube centred at the origin with hard edges; one UV chart per face.",
        (_positive("size", 1.0, "side length, mesh units"),),
        None,
    ),
    "rounded_box": (
        "rounded_box",
        "A cube whose edges and corners are rounded with `radius` (smooth normals across them).",
        (
            _positive("size", 1.0, "side length, mesh units"),
            _positive("radius", 0.1, "rounding radius, mesh units (at most size/2)"),
            _Field("segments", _int(1, 256), 4, "segments across each rounded edge"),
        ),
        _check_less("radius", "size", "rounding radius", factor=0.5, strict=False),
    ),
    "torus": (
        "torus",
        "A torus around the z axis, centred at the origin; UV seams along both circles.",
        (
            _positive("major_radius", 1.0, "distance from the centre to the tube's centre line"),
            _positive("minor_radius", 0.25, "the tube's radius (less than major_radius)"),
            _Field("major_segments", _GEN_SEGMENTS, 64, "segments around the z axis"),
            _Field("minor_segments", _GEN_SEGMENTS, 32, "segments around the tube"),
        ),
        _check_less("minor_radius", "major_radius", "tube radius"),
    ),
    "bumpy_sphere": (
        "bumpy_sphere",
        "A unit sphere with smooth bumps r = 1 + amplitude·sin(f·x)·cos(f·y)·sin(f·z) and analytic "
        "normals: the high-poly test subject.",
        (
            _Field("rings", _GEN_RINGS, 128, "rings from pole to pole"),
            _Field("segments", _GEN_SEGMENTS, 256, "segments around the equator"),
            _Field("amplitude", _Number(-1, 1, lo_open=True, hi_open=True), 0.03, "bump height"),
            _Field("frequency", _int(1, 1000), 5, "f: bump frequency"),
        ),
        None,
    ),
    "engraved_box": (
        "engraved_box",
        "A finely tessellated cube (the `box` layout) with a pattern of grooves of `width` and "
        "`depth` engraved into each face, repeating every `spacing`: the high mesh of a box bake.",
        (
            _positive("size", 1.0, "side length, mesh units"),
            _Field(
                "pattern",
                _String(("grid", "stripes", "diamonds", "rings")),
                "grid",
                "grid: lines along both face axes; stripes: along one; diamonds: along both "
                "diagonals; rings: concentric squares around each face centre",
            ),
            _positive("depth", 0.02, "groove depth, mesh units (less than size/2)"),
            _positive("width", 0.02, "groove width, mesh units (less than spacing)"),
            _positive("spacing", 0.2, "distance between grooves, mesh units"),
            _Field("segments", _int(1, 4096), 256, "grid cells along each face edge"),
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
        return MeshSpec(name, "file", values["file"], values["triangulation"], MappingProxyType({}), origin)
    params = {f.name: values[f.name] for f in variant.fields}
    return MeshSpec(name, variant.name, None, None, MappingProxyType(params))


_MESH = _Table(
    variants=(
        _Variant(
            "file",
            "file",
            None,
            (
                _Field(
                    "file",
                    _Path("mesh file", extensions=MESH_EXTENSIONS),
                    REQUIRED,
                    "a mesh file (OBJ, PLY, STL, glTF/GLB), relative to the scene file",
                ),
                _Field(
                    "triangulation",
                    _String(TRIANGULATIONS),
                    "mikktspace",
                    "how polygons are split: along the shorter UV diagonal (mikktspace) or as fans",
                ),
            ),
            "A mesh file (`warpbump.load_mesh`).",
        ),
        *(
            _Variant(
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
        (_Field("size", _int(16, 8192), 512, "width and height in texels"),),
    ),
    "sinusoid": (
        "h = 0.5 + 0.5·sin(2π·pu·col/size)·cos(2π·pv·row/size) with [pu, pv] = periods.",
        (
            _Field("size", _int(2, 8192), 256, "width and height in texels"),
            _Field("periods", _Vector(2, 1, integer=True), (4, 4), "[pu, pv]: whole waves across u and v"),
        ),
    ),
    "image": (
        "A height image (PNG values in [0, 1], or EXR); its first channel.",
        (
            _Field(
                "file",
                _Path("height image", extensions=IMAGE_EXTENSIONS),
                REQUIRED,
                "the image, relative to the scene file",
            ),
        ),
    ),
}
_SCALE = _Field("scale", _Number(0), 0.05, "displacement = scale·(h − mid_level), mesh units")
_MID = _Field("mid_level", _Number(), 0.0, "the height that stays on the surface (1 carves in, 0.5 = a bake)")
_WRAP = _Field("wrap", _Bool(), True, "the height field tiles (wrapping borders)")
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


_SIGNED_SCALE = _Field(
    "scale", _Number(), 0.05, "displacement = scale·(h − mid_level), mesh units (negative: inward)"
)


def _height_variants(extra: tuple[_Field, ...], scale: _Field = _SCALE) -> tuple[_Variant, ...]:
    return tuple(
        _Variant(name, "height", name, (*params, scale, _MID, _WRAP, *extra), doc)
        for name, (doc, params) in _HEIGHT_PARAMS.items()
    )


def _build_bake(values, variant, at):
    return BakeSpec(
        values["high"],
        values["low"],
        values["cage"],
        _config(BakeConfig, values),
        values["bit_depth"],
        values["dither"],
    )


_BAKE = _Table(
    (
        _Field("high", _NAME, REQUIRED, "the high-poly mesh (a name under [meshes])"),
        _Field("low", _NAME, REQUIRED, "the low-poly mesh whose UV atlas receives the maps"),
        _Field("cage", _NAME, None, "a cage mesh with the low mesh's topology; rays go cage → low"),
        *_config_fields(BakeConfig),
        _Field("bit_depth", _int(choices=(8, 16)), 16, "PNG bit depth of the written normal maps"),
        _Field("dither", _Bool(), False, "dither the written 8-bit maps"),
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


_MAPS = _Table(
    variants=(
        _Variant(
            "directory",
            "directory",
            None,
            (
                _Field(
                    "directory",
                    _Path("maps directory", directory=True),
                    REQUIRED,
                    "a bake's output directory (`warpbump.io.maps.load_maps`)",
                ),
            ),
            "The maps of an earlier bake.",
        ),
        *_height_variants(
            (
                _Field(
                    "texel_size",
                    _Number(0, lo_open=True),
                    None,
                    "world size of one texel, mesh units",
                    "√(mesh area / UV area) / size",
                ),
                _Field("horizon_directions", _int(1, 64), 8, "azimuths of the horizon map"),
                _Field("horizon_distance", _int(1, 4096), 32, "how far the horizon search looks, texels"),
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


_MATERIAL = _Table(
    (
        _Field("specular", _Number(0), 0.25, "Blinn-Phong specular weight"),
        _Field("shininess", _Number(0, lo_open=True), 48.0, "Blinn-Phong exponent"),
    ),
    variants=(
        _Variant(
            "albedo", "albedo", None, (_Field("albedo", _ALBEDO, (0.8, 0.8, 0.8), "constant linear albedo"),)
        ),
        _Variant(
            "albedo_texture",
            "albedo_texture",
            None,
            (
                _Field(
                    "albedo_texture",
                    _Path("albedo texture", extensions=IMAGE_EXTENSIONS),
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


_LIGHT = _Table(
    (_Field("color", _COLOR, (1.0, 1.0, 1.0), "linear RGB intensity"),),
    variants=(
        _Variant(
            "direction", "direction", None, (_Field("direction", _DIRECTION, REQUIRED, "towards the light"),)
        ),
        _Variant(
            "position", "position", None, (_Field("position", _VEC3, REQUIRED, "a point light, world units"),)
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


_ORBIT = _Table(
    (
        _Field("center", _VEC3, (0.0, 0.0, 0.0), "the point orbited and looked at"),
        _Field("radius", _Number(0, lo_open=True), REQUIRED, "distance from the centre"),
        _Field("elevation", _Number(-90, 90, lo_open=True, hi_open=True), 30.0, "degrees above the XY plane"),
        _Field("frames", _int(1, 3600), 8, "views along the orbit (1 = a camera placed by angles)"),
        _Field("start_azimuth", _Number(-360, 360), -90.0, "azimuth of frame 0, degrees (−90 = the −Y side)"),
        _Field("sweep", _Number(-360, 360), 360.0, "degrees covered: frame k at start + k·sweep/frames"),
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
            at.child("position").error(f"equals the camera's target {_vec(values['target'])}")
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
            at.child("up").error(f"{_vec(up)} is parallel to the viewing direction")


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


_CAMERA = _Table(
    (
        _Field("name", _NAME, None, "used in output file names; unique", "`camera<index>`"),
        _Field("up", _DIRECTION, (0.0, 0.0, 1.0), "world up direction"),
        _Field("fov", _Number(0, 180, lo_open=True, hi_open=True), 40.0, "vertical field of view, degrees"),
        _Field("orthographic", _Bool(), False, "parallel projection"),
        _Field(
            "ortho_height",
            _Number(0, lo_open=True),
            2.0,
            "film height of an orthographic camera, world units",
        ),
    ),
    variants=(
        _Variant(
            "position",
            "position",
            None,
            (
                _Field("position", _VEC3, (0.0, -2.0, 2.0), "the eye, world units"),
                _Field("target", _VEC3, (0.0, 0.0, 0.0), "the point looked at (not the position)"),
            ),
            "A fixed look-at camera.",
        ),
        _Variant(
            "orbit",
            "orbit",
            None,
            (_Field("orbit", _ORBIT, REQUIRED, "a turntable orbit (a [cameras.orbit] or inline table)"),),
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


_RENDER = _Table(
    (
        _Field("mesh", _NAME, None, "the mesh to shade", "the bake's low mesh, else the only mesh"),
        _Field("material", _NAME, "default", "its material (a name under [materials]; built-in default)"),
        _Field(
            "modes",
            _Either(
                _String(("all",)),
                _List(_String(values(ShadingMode))),
                convert=lambda v: values(ShadingMode) if v == "all" else v,
            ),
            None,
            '"all" or a list of shading modes, rendered in that order',
            '`["normal"]` with [bake] or [maps], else `[]`',
        ),
        *_config_fields(ShadeConfig),
    ),
    validate=_check_render,
    doc="What to shade and how (`warpbump.shading.renderer.ShadeConfig`); every mode is rendered from every "
    "camera view.",
)


def _check_displace(values, present, at):
    adaptive = values["edge_length"] is not None or values["texel_density"]
    if values["levels"] is not None and adaptive:
        key = "edge_length" if values["edge_length"] is not None else "texel_density"
        at.child(key).error("give levels (uniform) or edge_length / texel_density (adaptive), not both")
    if values["levels"] is None and not adaptive:
        at.error("give levels, edge_length or texel_density = true (how to tessellate)")
    if values["camera"] is not None and not values["screenshot"]:
        at.child("camera").error("only used by the screenshot (set screenshot = true)")


def _build_displace(values, variant, at):
    # mesh and camera defaults need the rest of the scene: `_assemble` makes the DisplaceSpec
    common = {f.name: values[f.name] for f in _DISPLACE.fields}
    return {**common, "height": _height_spec(values, variant)}


_DISPLACE = _Table(
    (
        _Field("mesh", _NAME, None, "the mesh to displace", "render.mesh"),
        _Field("levels", _int(0, 8), None, "uniform 1→4 subdivisions before displacing"),
        _Field(
            "edge_length",
            _Number(0, lo_open=True),
            None,
            "adaptive: split edges longer than this, mesh units",
        ),
        _Field("texel_density", _Bool(), False, "adaptive: split edges spanning more than one texel"),
        _Field("check", _Bool(), True, "look for folds and self-intersections (a report)"),
        _Field("keep_hard_edges", _Bool(), True, "recompute normals per smoothing group of the base mesh"),
        _Field("screenshot", _Bool(), False, "render the displaced mesh with its problems highlighted"),
        _Field("camera", _NAME, None, "the camera of the screenshot", "the first camera"),
    ),
    variants=(
        _Variant(
            "maps",
            "height",
            "maps",
            (
                _Field(
                    "scale",
                    _Number(),
                    None,
                    "displacement scale, mesh units (negative: inward)",
                    "the maps' own",
                ),
                _Field("mid_level", _Number(), None, "the height that stays on the surface", "the maps' own"),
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

_OUTPUT = _Table(
    (
        _Field(
            "directory",
            _Path("output directory", directory=True, must_exist=False),
            None,
            "where everything is written (created), relative to the scene file",
            '`"out/<scene.name>"`',
        ),
        _Field("width", _int(1, 16384), 640, "image width, pixels"),
        _Field("height", _int(1, 16384), 480, "image height, pixels"),
        _Field("samples", _int(choices=(1, 2, 4, 8)), 1, "n of the n×n sub-pixel samples"),
        _Field(
            "artefacts",
            _List(_String(tuple(ARTEFACTS))),
            ("renders",),
            "what to write: " + ", ".join(ARTEFACTS),
        ),
        _Field("format", _String(("png", "exr")), "png", "renders: PNG (sRGB) or EXR (linear)"),
    ),
    doc="Where and what to write.",
)

_SCENE = _Table(
    (
        _Field("name", _NAME, None, "the scene's name", "the file name without .toml"),
        _Field("description", _String(), "", "one line about the scene"),
        _Field("version", _int(choices=(1,)), 1, "version of the scene format"),
    ),
    doc="About the scene.",
)

_ROOT = _Table(
    (
        _Field("scene", _SCENE, _Fill({}), "about the scene"),
        _Field("meshes", _TableMap(_MESH, "meshes", min_items=1), REQUIRED, "the meshes, by name"),
        _Field("materials", _TableMap(_MATERIAL, "materials"), _Fill({}), "the materials, by name"),
        _Field("bake", _BAKE, None, "a high → low bake (exclusive with [maps])"),
        _Field("maps", _MAPS, None, "ready maps (exclusive with [bake])"),
        _Field("render", _RENDER, _Fill({}), "what to shade and how"),
        _Field(
            "lights",
            _ArrayOf(_LIGHT, "light"),
            _Fill([{"direction": [0.5, -0.3, 1.0]}]),
            "the lights",
            "one directional light `[0.5, -0.3, 1.0]`",
        ),
        _Field("cameras", _ArrayOf(_CAMERA, "camera"), _Fill([{}]), "the cameras", "one default camera"),
        _Field("displace", _DISPLACE, None, "a vertex displacement with diagnostics"),
        _Field("output", _OUTPUT, _Fill({}), "where and what to write"),
    ),
    doc="A warpbump scene file (TOML). Paths are relative to the scene file.",
    schema_extra={"not": {"required": ["bake", "maps"]}},
)


# ------------------------------------------------------------------ loading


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
        line = m.group(1) if m else _Locator(text).line(())
        raise InputError(f"{path_arg}:{line}: invalid TOML: {message}") from None
    ctx = _Context(path_arg, _Locator(text), file.resolve().parent)
    return _assemble(_ROOT.check(data, _At(ctx, ())), file.resolve(), ctx)


def _assemble(v: dict, file: Path, ctx: _Context) -> Scene:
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
        for needed in _mode_maps(mode):
            if bake is not None and needed not in bake.config.maps:
                fail(where, f'mode "{mode}" needs the "{needed}" map: add it to bake.maps')
            if maps is not None and maps.directory is not None and needed != "height":
                pattern = _MAP_FILES[needed]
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
        materials["default"] = _MATERIAL.check({}, _At(ctx, ("materials", "default")))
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
        displace = DisplaceSpec(**d)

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
        fail(("scene",), f"missing key name: the file name {file.stem!r} is not {_NAME.describe()}")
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

    render = RenderSpec(mesh, render_values["material"], tuple(modes), _config(ShadeConfig, render_values))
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


# ------------------------------------------------------------------ schema and reference


def scene_schema() -> dict:
    """The scene format as a JSON Schema (draft 2020-12), generated from the validator's table.

    The schema checks keys, types, enums and ranges; cross references (mesh, material and
    camera names, the maps a mode needs, files on disk) are `load_scene`'s alone."""
    return {
        "$schema": SCHEMA_DIALECT,
        "title": "warpbump scene",
        **_ROOT.schema(),
    }


def scene_schema_text() -> str:
    """`scene_schema()` as the text of scenes/schema.json."""
    return json.dumps(scene_schema(), indent=2, ensure_ascii=False) + "\n"


def scene_reference_markdown() -> str:
    """The reference of every key (Markdown), generated from the validator's table: the part of
    scenes/README.md between its reference markers."""
    out: list[str] = []
    header = ["| key | value | default | meaning |", "|---|---|---|---|"]

    def row(path: str, f: _Field) -> str:
        cells = (f"`{path}`", f.type.describe(), f.reference_default(), f.doc)
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    def section(title: str, prefix: str, table: _Table) -> None:
        out.extend([f"### {title}", "", table.doc, ""])
        tag_rows = []
        for tag in table._tags():
            variants = [v for v in table.variants if v.tag == tag]
            if variants[0].value is None:
                continue
            default = next((v for v in variants if v.name == table.default_variant), None)
            others = [f"`{t}`" for t in table._tags() if t != tag]
            tag_field = _Field(
                tag,
                _String(tuple(v.value for v in variants)),
                REQUIRED if default is None else default.value,
                table.tag_docs.get(tag, ""),
                f"required unless {_or(others)} is given" if others and default is None else None,
            )
            tag_rows.append(row(f"{prefix}.{tag}", tag_field))
        if tag_rows or table.fields:
            out.extend([*header, *tag_rows, *(row(f"{prefix}.{f.name}", f) for f in table.fields), ""])
        for variant in table.variants:
            default = " (the default)" if variant.name == table.default_variant else ""
            out.extend([f"#### {table_label(prefix)} with `{variant.title()}`{default}", ""])
            if variant.doc:
                out.extend([variant.doc, ""])
            out.extend([*header, *(row(f"{prefix}.{f.name}", f) for f in variant.fields), ""])
        nested = {f.name: f.type for v in (None, *table.variants) for f in table._fields_of(v)}
        for name, sub in nested.items():
            if isinstance(sub, _Table):
                section(f"`{prefix}.{name}`", f"{prefix}.{name}", sub)

    def table_label(prefix: str) -> str:
        return f"`{prefix}`"

    out.extend(["### Top-level tables", "", *header, *(row(f.name, f) for f in _ROOT.fields), ""])
    for f in _ROOT.fields:
        if isinstance(f.type, _TableMap):
            section(f"`[{f.name}.<name>]`", f"{f.name}.<name>", f.type.item)
        elif isinstance(f.type, _ArrayOf):
            section(f"`[[{f.name}]]`", f"{f.name}[]", f.type.item)
        else:
            section(f"`[{f.name}]`", f.name, f.type)
    out.extend(["### Shading modes and the maps they read", "", "| mode | maps |", "|---|---|"])
    out.extend(
        f"| `{m}` | {', '.join(f'`{n}`' for n in maps)} |"
        for m, maps in ((m.value, _mode_maps(m)) for m in ShadingMode)
    )
    out.extend(["", "### Artefacts", "", "| artefact | what |", "|---|---|"])
    out.extend(f"| `{name}` | {what} |" for name, what in ARTEFACTS.items())
    return "\n".join(out).rstrip() + "\n"


README_BEGIN = (
    "<!-- BEGIN REFERENCE: generated by scripts/write_scene_schema.py from warpbump/scene/format.py -->"
)
README_END = "<!-- END REFERENCE -->"


def readme_with_reference(readme: str) -> str:
    """`readme` with the text between `README_BEGIN` and `README_END` replaced by the current
    `scene_reference_markdown()`."""
    start, end = readme.index(README_BEGIN) + len(README_BEGIN), readme.index(README_END)
    return readme[:start] + "\n\n" + scene_reference_markdown() + "\n" + readme[end:]
