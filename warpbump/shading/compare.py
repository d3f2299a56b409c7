"""How far each mapping mode is from the truth: render every mode and `ground_truth`, measure.

Metrics, each over the pixels where both images see the surface:

* PSNR of the linear colour (peak 1.0), and mean ꟻLIP (NVIDIA's `flip-evaluator`, LDR, on the
  colours clipped to [0, 1] and taken as linear) when that package is installed;
* hit-UV error in texels of the height map: |uv − uv_ref| · (W, H), mean and 95th percentile;
  given the atlas's chart labels, over the pixels whose two UVs lie in one chart only (across a
  UV seam one surface point has two UVs, a whole atlas apart), with the share of pixels whose
  UVs lie in different charts reported apart (``uv_cross_chart``);
* shadow agreement: the fraction of pixels where the mode's binary visibility of the first light
  (> 0.5) equals the reference's; given that light's direction, a pixel counts as lit only
  where its shading normal also faces the light (a light behind the normal adds nothing,
  whatever its visibility), and the two kinds of disagreement are counted apart, as shares of
  the compared pixels: false shadows (lit in the reference, dark in the mode) and false lights
  (the other way), leaving out pixels on the reference's own terminator (|n·l| < 0.02);
* given the atlas's chart mask, the share of the mode's hit pixels whose UV lands on a texel of
  no chart (a search that ran off its chart reads padding);
* render time of the mode (one launch, compile excluded).

The reference is `ground_truth` or a render of the high mesh itself (`shading.reference`, which
has no UVs: the UV error is then left out).
"""

from __future__ import annotations

import numpy as np

from ..config import Camera, Light, ShadeConfig
from ..types import MODES, MapName, ShadingMode
from .renderer import Image, Renderer

# |n·l| below which a reference pixel lies on its own terminator: there the light adds under 2 % of
# its full strength, and which side the pixel falls is decided by the last bits of the normals
# (the high mesh's facets, the map's quantisation), not by a shadow. Not counted as a false
# shadow or light.
TERMINATOR_BAND = 0.02


def compare(
    image: Image,
    reference: Image,
    texture_size: tuple[int, int],
    *,
    light: tuple[float, float, float] | None = None,
    chart: np.ndarray | None = None,
    charts: np.ndarray | None = None,
) -> dict:
    """Metrics of `image` against `reference` (see the module docstring). `light`: the first
    light's direction (towards it), for the lit test; `chart`: (H, W) bool mask of the texels
    inside the atlas's charts (a bake's ``coverage > 0``); `charts`: (H, W) int chart label of
    each texel, −1 outside every chart (`geometry.atlas.chart_map`), which also gives the mask."""
    if chart is None and charts is not None:
        chart = charts >= 0
    both = image.hit & reference.hit
    out: dict = {"pixels": int(both.sum())}
    if not both.any():
        return out
    diff = image.color[both].astype(np.float64) - reference.color[both]
    mse = float(np.mean(diff**2))
    out["psnr_db"] = float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))
    out["flip"] = _flip(image, reference, both)
    w, h = texture_size
    if reference.info.get("mode") != "mesh":  # a render of the high mesh has no UVs
        duv = (image.uv[both].astype(np.float64) - reference.uv[both]) * [w, h]
        # wrap-around: a UV error of almost a whole texture is a tiny error on a tiling map
        duv = (duv + [w / 2, h / 2]) % [w, h] - [w / 2, h / 2]
        err = np.linalg.norm(duv, axis=-1)
        if charts is not None:  # compare UVs only within one chart; count the others apart
            same = _chart_at(charts, image.uv[both]) == _chart_at(charts, reference.uv[both])
            same &= _chart_at(charts, reference.uv[both]) >= 0
            out["uv_cross_chart"] = float(np.mean(~same))
            err = err[same]
        if len(err):
            out["uv_error_texels_mean"] = float(err.mean())
            out["uv_error_texels_p95"] = float(np.percentile(err, 95))
    lit_ref = _lit(reference, both, light)
    lit = _lit(image, both, light)
    out["shadow_agreement"] = float(np.mean(lit == lit_ref))
    decided = np.ones_like(lit)
    if light is not None:  # a pixel on the reference's own terminator is neither lit nor dark
        ndl = reference.normal[both].astype(np.float64) @ np.asarray(light, dtype=np.float64)
        decided = np.abs(ndl / np.linalg.norm(light)) >= TERMINATOR_BAND
    out["false_shadows"] = float(np.mean(decided & lit_ref & ~lit))
    out["false_lights"] = float(np.mean(decided & ~lit_ref & lit))
    if chart is not None:
        out["off_chart"] = off_chart_share(image, chart)
    out["seconds"] = image.info.get("seconds")
    return out


def _lit(image: Image, pixels: np.ndarray, light) -> np.ndarray:
    lit = image.shadow[pixels] > 0.5
    if light is not None:
        lit &= image.normal[pixels].astype(np.float64) @ np.asarray(light, dtype=np.float64) > 0
    return lit


def _chart_at(charts: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The chart label of the texel (nearest, clamped to the map) under each (N, 2) uv."""
    rows, cols = charts.shape
    uv = np.asarray(uv, dtype=np.float64)
    col = np.clip(np.floor(uv[:, 0] * cols), 0, cols - 1).astype(int)
    row = np.clip(np.floor((1.0 - uv[:, 1]) * rows), 0, rows - 1).astype(int)
    return charts[row, col]


def off_chart_share(image: Image, chart: np.ndarray) -> float:
    """The share of `image`'s hit pixels whose UV (nearest texel, clamped to the map) lies outside
    every chart of the (H, W) bool mask `chart`."""
    uv = image.uv[image.hit].astype(np.float64)
    if not len(uv):
        return 0.0
    return float(np.mean(~_chart_at(chart, uv).astype(bool)))


def _flip(image: Image, reference: Image, both: np.ndarray) -> float | None:
    try:
        import flip_evaluator
    except ImportError:
        return None
    ref = np.where(both[..., None], np.clip(reference.color, 0, 1), 0).astype(np.float32)
    test = np.where(both[..., None], np.clip(image.color, 0, 1), 0).astype(np.float32)
    _, mean, _ = flip_evaluator.evaluate(ref, test, "LDR", inputsRGB=False, applyMagma=False)
    # FLIP's mean runs over the whole image; rescale to the pixels compared
    return float(mean * both.size / max(both.sum(), 1))


def modes_the_maps_allow(maps) -> list[ShadingMode]:
    """Every mode but the ground truth whose maps `maps` (`SurfaceMaps`) has, by its `MODES` row (a
    missing normal map reads as the flat normal, so it does not rule a mode out)."""
    return [
        m
        for m in ShadingMode
        if m != ShadingMode.GROUND_TRUTH
        and all(n == MapName.NORMAL_TANGENT or getattr(maps, n.value) is not None for n in MODES[m].reads)
    ]


def mode_errors(
    renderer: Renderer,
    camera: Camera,
    lights: list[Light],
    config: ShadeConfig,
    modes: list[ShadingMode] | None = None,
) -> tuple[dict[str, dict], dict[str, Image]]:
    """Render `modes` (default: every mode the maps allow) and the ground truth with the same
    camera, lights and settings; returns (metrics per mode, images per mode incl. ground_truth)."""
    import dataclasses

    if modes is None:
        modes = modes_the_maps_allow(renderer.maps)
    images = {
        "ground_truth": renderer.render(
            camera, lights, dataclasses.replace(config, mode=ShadingMode.GROUND_TRUTH)
        )
    }
    h, w = renderer.maps.height.shape
    from ..geometry.atlas import chart_map

    charts = chart_map(renderer.mesh, w, h, device=renderer.device.alias)
    metrics = {}
    for mode in modes:
        img = renderer.render(camera, lights, dataclasses.replace(config, mode=mode))
        images[ShadingMode(mode).value] = img
        metrics[ShadingMode(mode).value] = compare(img, images["ground_truth"], (w, h), charts=charts)
    metrics["ground_truth"] = {"seconds": images["ground_truth"].info["seconds"]}
    return metrics, images


def markdown_table(metrics: dict[str, dict], title: str = "") -> str:
    """The metrics as a Markdown table, one row per mode; a column only where some mode has it
    (UV errors need a reference with UVs, the off-chart share a chart mask)."""
    columns = [
        ("PSNR dB", lambda m: f"{m['psnr_db']:.2f}", "psnr_db"),
        ("ꟻLIP", lambda m: "—" if m.get("flip") is None else f"{m['flip']:.4f}", "psnr_db"),
        (
            "UV error texels (mean / p95)",
            lambda m: f"{m['uv_error_texels_mean']:.3f} / {m['uv_error_texels_p95']:.3f}",
            "uv_error_texels_mean",
        ),
        ("UVs in another chart", lambda m: f"{100 * m['uv_cross_chart']:.2f}%", "uv_cross_chart"),
        ("shadow agreement", lambda m: f"{100 * m['shadow_agreement']:.1f}%", "shadow_agreement"),
        ("false shadows", lambda m: f"{100 * m['false_shadows']:.2f}%", "false_shadows"),
        ("false lights", lambda m: f"{100 * m['false_lights']:.2f}%", "false_lights"),
        ("off chart", lambda m: f"{100 * m['off_chart']:.2f}%", "off_chart"),
    ]
    columns = [c for c in columns if any(c[2] in m for m in metrics.values())]
    rows = [f"### {title}", ""] if title else []
    rows += [
        "| mode | " + " | ".join(c[0] for c in columns) + " | ms |",
        "|---|" + "---|" * len(columns) + "---|",
    ]
    for mode, m in metrics.items():
        cells = [c[1](m) if c[2] in m else "—" for c in columns]
        rows.append(f"| {mode} | " + " | ".join(cells) + f" | {1000 * (m.get('seconds') or 0):.1f} |")
    return "\n".join(rows) + "\n"
