"""How far each mapping mode is from the truth: render every mode and `ground_truth`, measure.

Metrics, each over the pixels where both images see the surface:

* PSNR of the linear colour (peak 1.0), and mean ꟻLIP (NVIDIA's `flip-evaluator`, LDR, on the
  colours clipped to [0, 1] and taken as linear) when that package is installed;
* hit-UV error in texels of the height map: |uv − uv_ref| · (W, H), mean and 95th percentile;
* shadow agreement: among pixels whose light is above the surface in the reference, the fraction
  where the mode's binary visibility (> 0.5) equals the reference's;
* render time of the mode (one launch, compile excluded).
"""

from __future__ import annotations

import numpy as np

from ..config import Camera, Light, ShadeConfig
from ..types import MODES, MapName, ShadingMode
from .renderer import Image, Renderer


def compare(image: Image, reference: Image, texture_size: tuple[int, int]) -> dict:
    """Metrics of `image` against `reference` (see the module docstring)."""
    both = image.hit & reference.hit
    out: dict = {"pixels": int(both.sum())}
    if not both.any():
        return out
    diff = image.color[both].astype(np.float64) - reference.color[both]
    mse = float(np.mean(diff**2))
    out["psnr_db"] = float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))
    out["flip"] = _flip(image, reference, both)
    w, h = texture_size
    duv = (image.uv[both].astype(np.float64) - reference.uv[both]) * [w, h]
    # wrap-around: a UV error of almost a whole texture is a tiny error on a tiling map
    duv = (duv + [w / 2, h / 2]) % [w, h] - [w / 2, h / 2]
    err = np.linalg.norm(duv, axis=-1)
    out["uv_error_texels_mean"] = float(err.mean())
    out["uv_error_texels_p95"] = float(np.percentile(err, 95))
    lit_ref = reference.shadow[both] > 0.5
    lit = image.shadow[both] > 0.5
    out["shadow_agreement"] = float(np.mean(lit == lit_ref))
    out["seconds"] = image.info.get("seconds")
    return out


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
    metrics = {}
    for mode in modes:
        img = renderer.render(camera, lights, dataclasses.replace(config, mode=mode))
        images[ShadingMode(mode).value] = img
        metrics[ShadingMode(mode).value] = compare(img, images["ground_truth"], (w, h))
    metrics["ground_truth"] = {"seconds": images["ground_truth"].info["seconds"]}
    return metrics, images


def markdown_table(metrics: dict[str, dict], title: str = "") -> str:
    """The metrics as a Markdown table, one row per mode."""
    rows = [f"### {title}", ""] if title else []
    rows += [
        "| mode | PSNR dB | ꟻLIP | UV error texels (mean / p95) | shadow agreement | ms |",
        "|---|---|---|---|---|---|",
    ]
    for mode, m in metrics.items():
        if "psnr_db" not in m:
            rows.append(f"| {mode} | — | — | — | — | {1000 * (m.get('seconds') or 0):.1f} |")
            continue
        flip = "—" if m.get("flip") is None else f"{m['flip']:.4f}"
        rows.append(
            f"| {mode} | {m['psnr_db']:.2f} | {flip} | {m['uv_error_texels_mean']:.3f} / "
            f"{m['uv_error_texels_p95']:.3f} | {100 * m['shadow_agreement']:.1f}% | "
            f"{1000 * (m.get('seconds') or 0):.1f} |"
        )
    return "\n".join(rows) + "\n"
