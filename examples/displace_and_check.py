"""Displace a mesh by a height map and find where the displacement breaks the surface.

A sphere is carved by deep bands (a height field made here with NumPy) until it folds through
itself; `wb.displace_and_check` tessellates it, displaces it along its smoothed normals, finds the
faces that intersect each other or flip, and predicts the folds from the displacement and the
curvature. With a display (or ``--screenshot FILE.png``) pyvista draws the problems.

Run::

    python examples/displace_and_check.py [--device cpu|cuda:0] [--scale -1.2] [--screenshot F.png]
        [--headless]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import warpbump as wb
from warpbump.geometry import procedural


def bands(width: int = 64, height: int = 32, waves: int = 4) -> np.ndarray:
    """(height, width) heights in [0, 1]: `waves` sine bands across u."""
    u = (np.arange(width) + 0.5) / width
    return np.tile(0.5 + 0.5 * np.sin(2 * np.pi * waves * u), (height, 1)).astype(np.float32)


def main(argv: list[str] | None = None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default=None, help="Warp device (cpu, cuda:0); default: Warp's")
    parser.add_argument("--scale", type=float, default=-1.2, help="displacement scale, mesh units")
    parser.add_argument("--screenshot", type=Path, default=None, help="draw the problems into this PNG")
    parser.add_argument("--headless", action="store_true", help="never open a window")
    args = parser.parse_args(argv)

    sphere = procedural.uv_sphere(1.0, 16, 32)
    config = wb.DisplaceConfig(levels=1)  # one 1→4 split: the bands are wider than a face
    result = wb.displace_and_check(sphere, bands(), scale=args.scale, config=config, device=args.device)
    report = result.report
    print(
        f"{result.mesh.n_faces} faces displaced by {args.scale:+g}: "
        f"{report.n_intersecting_faces} intersecting faces in {len(report.pairs)} pairs, "
        f"{result.flipped_faces} flipped, "
        f"{int(result.predicted.sum())} predicted to fold; safe up to "
        f"{result.prediction.largest_safe_strength * args.scale:+.3g}"
    )
    if args.screenshot is not None or not args.headless:
        from warpbump.viz.intersections import can_show_windows, show_diagnostics

        show = not args.headless and can_show_windows()
        if args.screenshot is not None or show:
            show_diagnostics(
                result.mesh,
                report.face_flags,
                pairs=report.pairs,
                predicted=result.predicted,
                screenshot=args.screenshot,
                show=show,
                title="displace_and_check",
            )
    return result


if __name__ == "__main__":
    main()
