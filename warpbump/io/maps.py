"""Writing a bake's `MapSet` to a directory: images named after what they hold, plus a JSON
sidecar with every setting, ranges and statistics. All files appear together or not at all."""

from __future__ import annotations

import enum
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..encoding import encode_normals
from ..types import GreenConvention, InputError, MapName
from .files import staged_directory
from .images import write_image


class Encoding(str, enum.Enum):
    """How a map's values become a file."""

    NORMALS = "normals"
    """Unit vectors as rgb = n/2 + 1/2, linear PNG at the save's bit depth (CONVENTIONS.md)."""
    MASK = "mask"
    """uint8 PNG: 255 where set, or a byte per value (`MapFile.values`)."""
    SIGNED_DISTANCE = "signed_distance"
    """Float EXR in mesh units, plus a normalised 16-bit PNG whose range bake.json records."""
    ANGLES = "angles"
    """Float EXR in radians, four directions per RGBA file (``horizon_<first>_<last>.exr``)."""
    UNIT = "unit"
    """Values in [0, 1] as a 16-bit grey linear PNG."""
    POSITION = "position"
    """Float EXR in object space, plus a 16-bit PNG normalised to the bounds bake.json records."""
    CURVATURE = "curvature"
    """Float EXR in 1/mesh units, plus a 16-bit grey PNG: ½ + ½·H/range, clipped (range recorded)."""
    ID = "id"
    """8-bit PNG, each part in its sRGB colour (bake.json's ``ids``), black where none."""
    DEGREES = "degrees"
    """Float EXR in degrees, plus an 8-bit grey PNG preview (255 = `DEGREES_PREVIEW_MAX`°)."""


@dataclass(frozen=True)
class MapFile:
    """One map of a maps directory: the `MapSet` field it holds, its file and its encoding.

    Attributes:
        name: the `MapName` (or, for ``fallback``, the MapSet field) it stores.
        file: its file name (for ANGLES, the prefix of its block files).
        encoding: how its values are written (and read back).
        green: the save's green convention applies (tangent-space normals only).
        values: MASK: the byte written for each value of an integer mask.
        setting: written only where this bake setting is on (else always, when the map exists).
    """

    name: str
    file: str
    encoding: Encoding
    green: bool = False
    values: tuple[int, ...] | None = None
    setting: str | None = None

    @property
    def field(self) -> str:
        """The `MapSet` field it stores."""
        return self.name.value if isinstance(self.name, MapName) else self.name


MAP_FILES: tuple[MapFile, ...] = (
    MapFile(MapName.NORMAL_TANGENT, "normal_tangent.png", Encoding.NORMALS, green=True),
    MapFile(MapName.NORMAL_OBJECT, "normal_object.png", Encoding.NORMALS),
    MapFile(MapName.HEIGHT, "height.exr", Encoding.SIGNED_DISTANCE),
    MapFile(MapName.COVERAGE, "coverage.png", Encoding.MASK, values=(0, 255, 128)),
    MapFile(MapName.MISS, "miss.png", Encoding.MASK),
    MapFile("fallback", "fallback.png", Encoding.MASK, setting="closest_if_miss"),
    MapFile(MapName.HORIZON, "horizon", Encoding.ANGLES),
    MapFile(MapName.SKEW, "skew.exr", Encoding.DEGREES),
    MapFile(MapName.AO, "ao.png", Encoding.UNIT),
    MapFile(MapName.BENT_NORMAL_TANGENT, "bent_normal_tangent.png", Encoding.NORMALS, green=True),
    MapFile(MapName.BENT_NORMAL_OBJECT, "bent_normal_object.png", Encoding.NORMALS),
    MapFile(MapName.POSITION, "position.exr", Encoding.POSITION),
    MapFile(MapName.CURVATURE, "curvature.exr", Encoding.CURVATURE),
    MapFile(MapName.THICKNESS, "thickness.png", Encoding.UNIT),
    MapFile(MapName.ID, "id.png", Encoding.ID),
)
"""Every file a bake writes, in the order it writes them; `save_maps` and `load_maps` follow it."""


LOW_WITH_TANGENTS = "low_with_tangents.glb"


def save_maps(
    maps,
    out_dir: str | os.PathLike,
    *,
    green: GreenConvention | str = GreenConvention.GL,
    bit_depth: int = 16,
    dither: bool = False,
    exr: bool = False,
) -> list[Path]:
    """Write the maps of `maps` (a `warpbump.baking.baker.MapSet`) into `out_dir`, one
    `MAP_FILES` row after the other.

    Files: ``normal_tangent.png`` and ``normal_object.png`` (PNG, `bit_depth`, linear, `green`
    convention for the tangent map), ``height.exr`` (float, signed mesh units),
    ``height_normalized.png`` (16-bit, h01 = (h − min)/(max − min); the range is in the sidecar),
    ``coverage.png`` (255 inside a face, 128 chart-border texel, 0 empty), ``miss.png`` (255 where
    every ray missed), ``fallback.png`` (closest-point fallback used; only when enabled),
    ``horizon_0_3.exr`` / ``horizon_4_7.exr`` (horizon angles in radians, 4 directions per RGBA
    file), ``skew.exr`` / ``skew.png`` (degrees between ray and shading normal, and a grey
    preview), ``low_unwrapped.obj`` (the low mesh with the atlas the bake made, when it made one:
    shade that mesh with these maps), ``low_with_tangents.glb`` (with a tangent-space map: the
    low mesh with its UVs, normals and the tangents the map was baked in, as glTF ``TANGENT``,
    in the low file's up axis) and ``bake.json``. With `exr`, every normal map and every [0, 1]
    map written as PNG is also written as a float EXR of the same name (normals as the unit
    vectors in the PNG's green convention).

    Returns:
        The paths written, in `out_dir`.
    """
    out_dir = Path(out_dir)
    green = GreenConvention(green)
    names: list[str] = []
    info = dict(maps.info)
    with staged_directory(out_dir) as tmp:

        def put(name: str, data: np.ndarray, **kwargs) -> None:
            write_image(tmp / name, data, **kwargs)
            names.append(name)

        for row in MAP_FILES:
            data = getattr(maps, row.field)
            if data is None or (row.setting and not info.get("settings", {}).get(row.setting)):
                continue
            _WRITERS[row.encoding](
                row, data, put, info, green=green, bit_depth=bit_depth, dither=dither, exr=exr
            )
        from .meshes import save_mesh

        if getattr(maps, "unwrapped_low", None) is not None:
            save_mesh(maps.unwrapped_low, tmp / "low_unwrapped.obj")
            names.append("low_unwrapped.obj")
        low = getattr(maps, "low_with_tangents", None)
        if low is not None and maps.normal_tangent is not None:
            # the frame the tangent-space map was baked in, with the mesh, in the file's own axes
            save_mesh(low, tmp / LOW_WITH_TANGENTS, up=low.metadata.get("up", "z"))
            names.append(LOW_WITH_TANGENTS)
        info["files"] = [*names, "bake.json"]
        info["green"] = green.value
        try:
            (tmp / "bake.json").write_text(json.dumps(info, indent=2, default=_json_default) + "\n")
        except OSError as exc:  # a full disk, as the image writes report it
            raise InputError(f"cannot write {out_dir / 'bake.json'}: {exc.strerror or exc}") from exc
        names.append("bake.json")
    return [out_dir / n for n in names]


def _write_normals(row, data, put, info, *, green, bit_depth, dither, exr=False, **_) -> None:
    convention = green if row.green else GreenConvention.GL
    put(row.file, encode_normals(data, green=convention), bit_depth=bit_depth, dither=dither)
    if exr:  # the unit vectors themselves, float, in the same green convention
        vectors = np.array(data, dtype=np.float32)
        if convention == GreenConvention.DX:
            vectors[..., 1] *= -1.0
        put(row.file.replace(".png", ".exr"), vectors)


def _write_mask(row, data, put, info, **_) -> None:
    put(row.file, (np.choose(data, row.values) if row.values else data * 255).astype(np.uint8))


def _write_signed_distance(row, data, put, info, **_) -> None:
    put(row.file, data.astype(np.float32))
    normalized = info.get("height_normalized_range")  # the bake's --height-range, resolved
    if normalized is not None:
        lo, hi = normalized["min"], normalized["max"]
    else:
        lo, hi = info.get("height_range", [float(data.min()), float(data.max())])
    span = hi - lo
    h01 = (data - lo) / span if span > 0 else np.full_like(data, 0.5)
    put("height_normalized.png", np.clip(h01, 0.0, 1.0), bit_depth=16)
    info["height_normalized"] = {
        "file": "height_normalized.png",
        "min": lo,
        "max": hi,
        "scale": span,
        "mid_level": (-lo / span) if span > 0 else 0.5,
        "meaning": "height_mesh_units = scale * (h01 - mid_level)",
    }
    if normalized is not None:  # which range, and how much of the bake lies outside it
        info["height_normalized"]["range_setting"] = normalized["setting"]
        info["height_normalized"]["clipped_percent"] = normalized["clipped_percent"]


def _write_angles(row, data, put, info, **_) -> None:
    for start in range(0, data.shape[-1], 4):
        block = data[..., start : start + 4]
        name = f"{row.file}_{start}_{start + block.shape[-1] - 1}.exr"
        if block.shape[-1] == 2:  # EXR images here are grey, RGB or RGBA: pad with a zero channel
            block = np.concatenate([block, np.zeros_like(block[..., :1])], axis=-1)
        put(name, block.astype(np.float32))


DEGREES_PREVIEW_MAX = 45.0
"""The angle a DEGREES map's PNG preview shows white (larger ones clip): a slant past 45°
projects detail at twice its size or more."""


_SHADED_NORMAL_MAPS = ("normal_tangent", "normal_object")  # the normal maps SurfaceMaps reads


def _write_unit(row, data, put, info, *, exr=False, **_) -> None:
    put(row.file, np.clip(data, 0.0, 1.0), bit_depth=16)
    if exr:
        put(row.file.replace(".png", ".exr"), data.astype(np.float32))


def _write_position(row, data, put, info, **_) -> None:
    put(row.file, data.astype(np.float32))
    bounds = info["position_range"]
    lo, hi = np.asarray(bounds["min"]), np.asarray(bounds["max"])
    span = np.where(hi > lo, hi - lo, 1.0)
    preview = row.file.replace(".exr", "_normalized.png")
    put(preview, np.clip((data - lo) / span, 0.0, 1.0), bit_depth=16)
    bounds["file"] = preview
    bounds["meaning"] = "position = min + (max - min) * rgb, per axis"


def _write_curvature(row, data, put, info, **_) -> None:
    put(row.file, data.astype(np.float32))
    scale = info["curvature_range"]
    preview = row.file.replace(".exr", ".png")
    put(preview, np.clip(0.5 + 0.5 * data / scale, 0.0, 1.0), bit_depth=16)
    info["curvature_png"] = {"file": preview, "range": scale, "meaning": "H = range * (2 * grey - 1)"}


def _write_ids(row, data, put, info, **_) -> None:
    table = np.array(list(info["ids"].values()), dtype=np.float64).reshape(-1, 3)
    rgb = np.zeros((*data.shape, 3), dtype=np.float64)
    known = (data >= 0) & (data < len(table))
    rgb[known] = table[data[known]]
    # PNG values are written as given (no transfer curve applied): these are the sRGB colours
    put(row.file, rgb.astype(np.float32), bit_depth=8)


def _write_degrees(row, data, put, info, **_) -> None:
    put(row.file, data.astype(np.float32))
    preview = row.file.rsplit(".", 1)[0] + ".png"
    put(preview, np.clip(data / DEGREES_PREVIEW_MAX, 0.0, 1.0), bit_depth=8)
    info.setdefault("previews", {})[preview] = f"{row.file} as grey, 255 = {DEGREES_PREVIEW_MAX:g}° or more"


_WRITERS = {
    Encoding.NORMALS: _write_normals,
    Encoding.MASK: _write_mask,
    Encoding.SIGNED_DISTANCE: _write_signed_distance,
    Encoding.ANGLES: _write_angles,
    Encoding.DEGREES: _write_degrees,
    Encoding.UNIT: _write_unit,
    Encoding.POSITION: _write_position,
    Encoding.CURVATURE: _write_curvature,
    Encoding.ID: _write_ids,
}


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if hasattr(value, "value"):
        return value.value
    return str(value)


def baked_for(maps_dir: str | os.PathLike, mesh) -> str | None:
    """A warning where the bake in `maps_dir` was made for another low mesh than `mesh` (a
    `warpbump.geometry.mesh.Mesh`): its ``bake.json`` records the low mesh's triangle count, and maps
    read through another mesh's UVs shade as noise. None where they agree or nothing is
    recorded (maps not from a bake)."""
    try:
        low = json.loads((Path(maps_dir) / "bake.json").read_text()).get("low", {})
        triangles, name = int(low["triangles"]), str(low.get("name", "?"))
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None
    if triangles == mesh.n_faces:
        return None
    return (
        f"{maps_dir} was baked for a low mesh of {triangles:,} triangles ({name}), but "
        f"{mesh.name or 'this mesh'} has {mesh.n_faces:,}: its UVs will not match the maps"
    )


def load_maps(maps_dir: str | os.PathLike, *, albedo: str | os.PathLike | None = None):
    """Read a bake's output directory back as `warpbump.shading.renderer.SurfaceMaps` (see `_load_maps`);
    anything malformed in it is an `InputError` naming the directory."""
    from ..types import InputError

    try:
        return _load_maps(maps_dir, albedo=albedo)
    except InputError:
        raise
    except (ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
        raise InputError(f"maps directory {maps_dir} is malformed: {' '.join(str(exc).split())}") from exc


def _load_maps(maps_dir: str | os.PathLike, *, albedo: str | os.PathLike | None = None):
    """Read a bake's output directory back as `warpbump.shading.renderer.SurfaceMaps`.

    Uses ``height.exr`` (mesh units; normalised with its own range) or ``height_normalized.png``
    with the range in ``bake.json``; ``normal_tangent.png`` (green convention from ``bake.json``),
    ``normal_object.png`` and ``horizon_*.exr`` when present; `albedo` an optional colour image
    (PNG colours are taken as sRGB and linearised, EXR as linear). Where ``bake.json`` lists its
    bake's files, other map files in the directory (left by an earlier bake) are ignored.

    Raises:
        InputError: the directory or its height map is missing or unreadable, or a map's size
            is not the height map's.
    """
    from ..encoding import decode_normals, srgb_to_linear
    from ..shading.renderer import SurfaceMaps
    from ..types import InputError
    from .images import read_image

    d = Path(maps_dir)
    if d.exists() and not d.is_dir():
        raise InputError(f"maps path is a file, not a directory (a bake's --out): {d}")
    if not d.is_dir():
        raise InputError(f"maps directory not found: {d}")
    info = {}
    if (d / "bake.json").exists():
        try:
            info = json.loads((d / "bake.json").read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read {d / 'bake.json'}: {exc}") from exc
        if not isinstance(info, dict):
            raise InputError(f"{d / 'bake.json'} is not a JSON object")
    green = info.get("green", "gl")
    # a bake.json lists the files of its bake: others beside it are left from an earlier bake
    listed = info.get("files")
    listed = {str(n) for n in listed} if isinstance(listed, list) else None

    def ours(name: str) -> bool:
        return (d / name).is_file() and (listed is None or name in listed)

    height_range = None  # the height map's own
    if ours("height.exr"):
        h = read_image(d / "height.exr")
        h = h[..., 0] if h.ndim == 3 else h
    elif ours("height_normalized.png") and "height_normalized" in info:
        h01 = read_image(d / "height_normalized.png")
        meta = info["height_normalized"]
        height_range = lo, hi = float(meta["min"]), float(meta["max"])
        h = lo + (hi - lo) * (h01[..., 0] if h01.ndim == 3 else h01)
    else:
        raise InputError(f"{d} has no height map (height.exr, or height_normalized.png with bake.json)")

    def same_size(name: str, image: np.ndarray) -> np.ndarray:
        if image.shape[:2] != h.shape:
            raise InputError(
                f"{d / name} is {image.shape[1]}×{image.shape[0]} but the height map is "
                f"{h.shape[1]}×{h.shape[0]}: the maps of one directory come from one bake"
            )
        return image

    def normals(name: str, green_convention: str):
        if not ours(name):
            return None
        return decode_normals(same_size(name, read_image(d / name))[..., :3], green=green_convention)

    horizon = None
    # horizon_<first>_<last>.exr blocks as save_maps writes them; other files are not ours
    prefix = next(row.file for row in MAP_FILES if row.encoding == Encoding.ANGLES)
    named = [(p, re.fullmatch(prefix + r"_(\d+)_(\d+)", p.stem)) for p in d.glob(f"{prefix}_*.exr")]
    blocks = sorted(((int(m[1]), int(m[2]), p) for p, m in named if m and ours(p.name)), key=lambda b: b[0])
    if blocks:
        parts, expected = [], 0
        for first, last, p in blocks:
            if first != expected or last < first:
                raise InputError(
                    f"{d}: horizon blocks do not follow on from each other at {p.name} "
                    f"(expected one starting at direction {expected})"
                )
            img = same_size(p.name, read_image(p))
            img = img[..., None] if img.ndim == 2 else img
            if img.shape[-1] < last - first + 1:
                raise InputError(f"{p} holds {img.shape[-1]} directions, its name says {last - first + 1}")
            parts.append(img[..., : last - first + 1])
            expected = last + 1
        horizon = np.concatenate(parts, axis=-1).astype(np.float32)
    color = None
    if albedo is not None:
        color = read_image(albedo)
        color = color[..., None].repeat(3, -1) if color.ndim == 2 else color[..., :3]
        if str(albedo).lower().endswith(".png"):
            color = srgb_to_linear(color)
    normal_maps = {  # the NORMALS rows of MAP_FILES, decoded (tangent ones in the bake's green)
        row.field: normals(row.file, green if row.green else "gl")
        for row in MAP_FILES
        if row.encoding == Encoding.NORMALS and row.field in _SHADED_NORMAL_MAPS
    }
    return SurfaceMaps.from_signed_height(
        h,
        **normal_maps,
        horizon=horizon,
        albedo=None if color is None else color.astype(np.float32),
        height_range=height_range,
        tangent_basis=info.get("settings", {}).get("tangent_basis"),
        ao=same_size("ao.png", _grey(read_image(d / "ao.png"))) if ours("ao.png") else None,
    )


def _grey(image: np.ndarray) -> np.ndarray:
    """The first channel of an image (a grey PNG reads (H, W) already)."""
    return image[..., 0] if image.ndim == 3 else image
