"""Every map a bake makes, side by side: `docs/bake_maps.png`.

The subject has what the maps are for: a hard-edged box low (every edge hard, one chart a face)
baked from a high box with rounded edges and a bolt ring (a torus) sunk into its top, two parts
the ID map tells apart, crevices for ambient occlusion, convex and concave curvature, a thin
part for the thickness map. Rays along the averaged normals (the default; the skew map shows
how they lean), the outermost hit from 0.06 out.

    python scripts/bake_maps_sheet.py [--size 256] [--out docs/bake_maps.png]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from warpbump.baking.baker import bake
from warpbump.config import BakeConfig
from warpbump.encoding import linear_to_srgb
from warpbump.geometry import procedural
from warpbump.geometry.mesh import concatenate_meshes
from warpbump.io.sheets import write_sheet

MAPS = ("normal_tangent", "normal_object", "height", "ao", "bent_normal_tangent", "curvature",
        "thickness", "position", "id", "skew")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs", "bake_maps.png"))
    args = ap.parse_args()
    low = procedural.box(1.0)
    body = procedural.rounded_box(0.96, 0.08, 8)
    ring = procedural.torus(0.25, 0.05, 64, 24)
    ring = ring.replace(positions=ring.positions + [0.0, 0.0, 0.5])  # half sunk into the top
    high = concatenate_meshes([body, ring], name="engraved_box")
    config = BakeConfig(size=args.size, samples=2, front=0.06, rear=0.06, maps=MAPS, policy="outermost",
                        ao_rays=64, ao_distance=0.3, thickness_distance=0.3, device=args.device)  # fmt: skip
    maps = bake(high, low, config)
    info = maps.info
    lo, hi = (np.asarray(v) for v in (info["position_range"]["min"], info["position_range"]["max"]))
    ids = np.array(list(info["ids"].values()))
    hrange = max(abs(v) for v in info["height_range"]) or 1.0

    def grey(x):
        return np.repeat(np.clip(x, 0, 1)[..., None], 3, axis=-1)

    tiles = [
        ("normal (tangent)", maps.normal_tangent * 0.5 + 0.5),
        ("normal (object)", maps.normal_object * 0.5 + 0.5),
        ("height", grey(0.5 + 0.5 * maps.height / hrange)),
        ("ambient occlusion", linear_to_srgb(grey(maps.ao))),
        ("bent normal (tangent)", maps.bent_normal_tangent * 0.5 + 0.5),
        ("curvature", grey(0.5 + 0.5 * maps.curvature / info["curvature_range"])),
        ("thickness", linear_to_srgb(grey(maps.thickness))),
        ("position", np.clip((maps.position - lo) / np.where(hi > lo, hi - lo, 1), 0, 1)),
        ("id", np.where(maps.id[..., None] >= 0, ids[np.maximum(maps.id, 0)], 0.0)),
        ("skew, 0 to 45 degrees", grey(maps.skew / 45.0)),
    ]
    path = write_sheet(args.out, [(name, np.asarray(t, dtype=np.float64)) for name, t in tiles], columns=5)
    print(
        f"{path}: {len(tiles)} maps of {high.n_faces} high triangles onto the 12-triangle box, {args.size}²"
    )


if __name__ == "__main__":
    main()
