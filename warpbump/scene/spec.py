"""What a loaded scene is: `Scene` and its parts (`MeshSpec`, `BakeSpec`, …), frozen, every default
filled in, plus the scene format's own names (artefacts, patterns). Plain Python (no Warp)."""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from ..config import BakeConfig, DisplaceConfig, SettingField, ShadeConfig, settings_of
from ..types import (
    MODES,
    ShadingMode,
)

# ------------------------------------------------------------------ names (from warpbump.types)

IMAGE_EXTENSIONS = (".png", ".exr")


def mode_maps(mode) -> tuple[str, ...]:
    """The bake maps `mode` reads (its `MODES` row), by name. The validator insists on each, the
    normal map too: the renderer would silently shade a missing one flat."""
    return tuple(name.value for name in MODES[ShadingMode(mode)].reads)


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
        function: the `warpbump.geometry.procedural` function of a generator (None for a file).
        up: the file's up axis, "z" or "y" (turned Z-up on reading, ``load_mesh(up=...)``).
    """

    name: str
    source: str
    file: Path | None
    triangulation: str | None
    params: Mapping[str, Any]
    origin: str = field(default="", compare=False, metadata={"internal": True})
    function: str | None = field(default=None, metadata={"internal": True})
    """Name of the `warpbump.geometry.procedural` function that builds it (None for a file)."""
    up: str = "z"
    """The file's up axis (``load_mesh(up=...)``); "z" for a generator."""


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
    groups: str | Mapping = "none"  # "none", "name" or {group: {"high": [...], "low": [...]}}
    exr: bool = False  # every normal and [0, 1] map also as float EXR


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
        config: how to tessellate, displace and check (`DisplaceConfig`; its fields are the
            table's keys).
        screenshot: render the displaced mesh with the problems highlighted from ``camera``.
        camera: a camera name (default: the first camera).
    """

    mesh: str
    height: HeightSpec
    config: DisplaceConfig = field(metadata={"flatten": True})
    screenshot: bool = False
    camera: str = ""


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
        return jsonable(self)


def scene_settings(config: type) -> tuple[SettingField, ...]:
    """The fields of a `warpbump.config` class a scene file may set."""
    return tuple(f for f in settings_of(config) if f.setting.scene)


def jsonable(value):
    if is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in fields(value):
            if f.metadata.get("internal"):
                continue
            if f.metadata.get("flatten"):  # a config's scene settings, as keys of the table
                config = getattr(value, f.name)
                out.update((c.name, jsonable(getattr(config, c.name))) for c in scene_settings(type(config)))
            else:
                out[f.name] = jsonable(getattr(value, f.name))
        return out
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value
