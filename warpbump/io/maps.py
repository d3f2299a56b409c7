"""Writing a bake's `MapSet` to a directory: images named after what they hold, plus a JSON
sidecar with every setting, ranges and statistics. All files appear together or not at all."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..encoding import encode_normals
from ..types import GreenConvention
from .files import staged_directory
from .images import write_image


def save_maps(
    maps,
    out_dir: str | os.PathLike,
    *,
    green: GreenConvention | str = GreenConvention.GL,
    bit_depth: int = 16,
    dither: bool = False,
) -> list[Path]:
    """Write the maps of `maps` (a `warpbump.bake.MapSet`) into `out_dir`.

    Files: ``normal_tangent.png`` and ``normal_object.png`` (PNG, `bit_depth`, linear, `green`
    convention for the tangent map), ``height.exr`` (float, signed mesh units),
    ``height_normalized.png`` (16-bit, h01 = (h − min)/(max − min); the range is in the sidecar),
    ``coverage.png`` (255 inside a face, 128 chart-border texel, 0 empty), ``miss.png`` (255 where
    every ray missed), ``fallback.png`` (closest-point fallback used; only when enabled),
    ``horizon_0_3.exr`` / ``horizon_4_7.exr`` (horizon angles in radians, 4 directions per RGBA
    file), and ``bake.json``.

    Returns:
        The paths written, in `out_dir`.
    """
    out_dir = Path(out_dir)
    green = GreenConvention(green)
    names: list[str] = []
    with staged_directory(out_dir) as tmp:

        def put(name: str, data: np.ndarray, **kwargs) -> None:
            write_image(tmp / name, data, **kwargs)
            names.append(name)

        png = {"bit_depth": bit_depth, "dither": dither}
        if maps.normal_tangent is not None:
            put("normal_tangent.png", encode_normals(maps.normal_tangent, green=green), **png)
        if maps.normal_object is not None:
            put("normal_object.png", encode_normals(maps.normal_object), **png)
        info = dict(maps.info)
        if maps.height is not None:
            put("height.exr", maps.height.astype(np.float32))
            lo, hi = info.get("height_range", [float(maps.height.min()), float(maps.height.max())])
            span = hi - lo
            h01 = (maps.height - lo) / span if span > 0 else np.full_like(maps.height, 0.5)
            put("height_normalized.png", np.clip(h01, 0.0, 1.0), bit_depth=16)
            info["height_normalized"] = {
                "file": "height_normalized.png",
                "min": lo,
                "max": hi,
                "scale": span,
                "mid_level": (-lo / span) if span > 0 else 0.5,
                "meaning": "height_mesh_units = scale * (h01 - mid_level)",
            }
        put("coverage.png", np.choose(maps.coverage, [0, 255, 128]).astype(np.uint8))
        put("miss.png", (maps.miss * 255).astype(np.uint8))
        if info.get("settings", {}).get("closest_if_miss"):
            put("fallback.png", (maps.fallback * 255).astype(np.uint8))
        if maps.horizon is not None:
            k = maps.horizon.shape[-1]
            for start in range(0, k, 4):
                block = maps.horizon[..., start : start + 4]
                name = f"horizon_{start}_{start + block.shape[-1] - 1}.exr"
                if block.shape[-1] == 2:  # EXR images here are grey, RGB or RGBA: pad with a zero channel
                    block = np.concatenate([block, np.zeros_like(block[..., :1])], axis=-1)
                put(name, block.astype(np.float32))
        info["files"] = [*names, "bake.json"]
        info["green"] = green.value
        (tmp / "bake.json").write_text(json.dumps(info, indent=2, default=_json_default) + "\n")
        names.append("bake.json")
    return [out_dir / n for n in names]


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if hasattr(value, "value"):
        return value.value
    return str(value)
