"""Side-by-side pictures: labelled tiles of renders and error heat maps, written as PNG."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .images import write_image


def heat_map(error: np.ndarray, vmax: float) -> np.ndarray:
    """(H, W) non-negative error → (H, W, 3) display colours (black → purple → orange → yellow,
    a magma-like ramp), linear in error up to `vmax`."""
    stops = np.array(
        [[0.0, 0.0, 0.02], [0.32, 0.07, 0.47], [0.85, 0.27, 0.35], [0.99, 0.65, 0.22], [0.99, 0.99, 0.75]]
    )
    t = np.clip(np.asarray(error, dtype=np.float64) / max(vmax, 1e-12), 0.0, 1.0) * (len(stops) - 1)
    i = np.minimum(t.astype(int), len(stops) - 2)
    f = (t - i)[..., None]
    return (stops[i] * (1 - f) + stops[i + 1] * f).astype(np.float32)


def write_sheet(
    path: str | os.PathLike, tiles: list[tuple[str, np.ndarray]], columns: int = 4, pad: int = 4
) -> Path:
    """Compose display-ready RGB tiles (each (H, W, 3) in [0, 1], same size) into a grid with a
    caption over each tile, and write it as an 8-bit PNG."""
    from PIL import Image, ImageDraw, ImageFont

    h, w = tiles[0][1].shape[:2]
    caption = 14
    rows = -(-len(tiles) // columns)
    sheet = np.full((rows * (h + caption + pad) + pad, columns * (w + pad) + pad, 3), 0.12, np.float32)
    for k, (_, img) in enumerate(tiles):
        r, c = divmod(k, columns)
        y0, x0 = pad + r * (h + caption + pad) + caption, pad + c * (w + pad)
        sheet[y0 : y0 + h, x0 : x0 + w] = np.clip(img[..., :3], 0, 1)
    canvas = Image.fromarray((sheet * 255 + 0.5).astype(np.uint8))
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default()
    for k, (label, _) in enumerate(tiles):
        r, c = divmod(k, columns)
        draw.text(
            (pad + c * (w + pad) + 2, pad + r * (h + caption + pad)), label, fill=(235, 235, 235), font=font
        )
    return write_image(path, np.asarray(canvas), bit_depth=8)
