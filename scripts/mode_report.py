"""Every shading mode against the truth: flat brick and sinusoid planes, and a curved, seamed sphere.

Renders each mode and `ground_truth` (the displaced micro-mesh, real shadow rays) and writes,
into --out (default out/mode_report):

* ``report.md`` and ``report.json``: PSNR, ꟻLIP, hit-UV error in texels, shadow agreement, false
  shadows and lights, off-chart hits and render time per mode;
* ``<scene>_<elevation>.png``: the modes side by side, and under each its |colour error| heat map.

The planes (height maps made in memory) are seen at 45° and 15° and compared with `ground_truth`.
The sphere is baked: a bumpy sphere high mesh (0.05 bumps, 10 per radian, 262k triangles) onto
an xatlas atlas of a 1,280-triangle icosphere, 512² × 2×2; it is seen at 60° and 15° with the
light's terminator across the view and compared with a render of the HIGH MESH ITSELF
(`warpbump.shading.reference`) — and `ground_truth` with it, as one more mode.

    python scripts/mode_report.py [--device cuda:0] [--size 320x240] [--out out/mode_report]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from warpbump.baking.height_normals import demo_height_field
from warpbump.config import Camera, Light, ShadeConfig
from warpbump.encoding import linear_to_srgb
from warpbump.geometry import procedural
from warpbump.io.sheets import heat_map, write_sheet
from warpbump.shading.compare import compare, markdown_table, mode_errors, modes_the_maps_allow
from warpbump.shading.reference import MeshRender
from warpbump.shading.renderer import Renderer, SurfaceMaps
from warpbump.types import ShadingMode


def scenes(res: int) -> dict[str, np.ndarray]:
    yy, xx = np.mgrid[:res, :res] / res
    waves = (0.5 + 0.5 * np.sin(2 * np.pi * 4 * xx) * np.cos(2 * np.pi * 4 * yy)).astype(np.float32)
    return {"bricks": demo_height_field(res), "sinusoid": waves}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default=None)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--res", type=int, default=128, help="height map resolution")
    ap.add_argument("--out", default="out/mode_report")
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    os.makedirs(args.out, exist_ok=True)
    plane = procedural.plane(2.0, 1)
    lights = [Light(direction=(0.5, -0.6, 0.7))]
    config = ShadeConfig(relief_linear=32)
    report, md = (
        {},
        [
            "# Shading modes against the ground truth",
            "",
            f"Plane 2×2 mesh units, height map {args.res}², scale 0.08, mid-level 1 (carved in), "
            f"{width}×{height} px, light (0.5, −0.6, 0.7), relief 32 + 6 steps, POM 8–32 layers.",
            "",
        ],
    )
    for name, h in scenes(args.res).items():
        maps = SurfaceMaps.from_height(
            h, 0.08, 2.0 / args.res, mid_level=1.0, horizon_directions=16, device=args.device
        )
        renderer = Renderer(plane, maps, device=args.device)
        for elevation in (45, 15):
            e = np.radians(elevation)
            cam = Camera(
                position=(0.0, -3 * np.cos(e), 3 * np.sin(e)),
                target=(0, 0, 0),
                fov=30,
                width=width,
                height=height,
            )
            metrics, images = mode_errors(renderer, cam, lights, config)
            key = f"{name}_{elevation}"
            report[key] = metrics
            dev = images["ground_truth"].info
            md.append(markdown_table(metrics, f"{name}, {elevation}° elevation ({dev['device_name']})"))
            gt = images["ground_truth"]
            tiles = [(m, linear_to_srgb(img.color)) for m, img in images.items()]
            tiles += [
                (f"|error| {m}", heat_map(np.abs(img.color - gt.color).max(axis=-1), 0.25))
                for m, img in images.items()
                if m != "ground_truth"
            ]
            write_sheet(os.path.join(args.out, f"{key}.png"), tiles, columns=(len(images) + 1) // 2)
            print(md[-1], flush=True)
    sphere_report(args, width, height, report, md)
    with open(os.path.join(args.out, "report.md"), "w") as fh:
        fh.write("\n".join(md))
    with open(os.path.join(args.out, "report.json"), "w") as fh:
        json.dump(report, fh, indent=2)
    print(f"wrote {args.out}/report.md, report.json and the side-by-side pictures")


def bumpy_sphere_pair(res: int):
    """(high, low, maps): the bumpy sphere baked onto an icosphere's xatlas atlas at res²."""
    import trimesh

    import warpbump as wb
    from warpbump.geometry.atlas import ensure_uvs
    from warpbump.geometry.mesh import Mesh

    high = procedural.bumpy_sphere(256, 512, amplitude=0.05, frequency=10)
    ico = trimesh.creation.icosphere(3)
    low, _ = ensure_uvs(
        Mesh(np.asarray(ico.vertices, float), np.asarray(ico.faces), name="icosphere"),
        auto_uv=True,
        resolution=res,
    )
    maps = (*wb.BakeConfig().maps, "horizon")
    config = wb.BakeConfig(size=res, samples=2, front=0.11, rear=0.11, maps=maps, horizon_directions=32)
    return high, low, wb.bake(high, low, config)


def sphere_report(args, width: int, height: int, report: dict, md: list[str]) -> None:
    """The curved, seamed subject and a baked height-field plane: every mode (searches with hard
    shadows) and ground_truth against the high mesh itself."""
    res = 512
    md += [
        "",
        "## Baked subjects against the high mesh itself",
        "",
        f"Each high mesh is baked at {res}² × 2×2 onto its low mesh and every mode is compared with "
        "a render of the high mesh (`shading.reference`); searches with hard shadows on the `mesh` "
        "base (default) and the `plane` base (the textbook methods), the horizon map (32 "
        "directions, measured on the mesh) read with signed angles (mesh) or as the textbook does "
        "(plane: dark below the tangent plane), and at POM's hit (`--shadows horizon`); macro "
        "shadows on (the default). False shadows/lights leave out the reference's own terminator "
        "(|n·l| < 0.02).",
        "",
        "* **bumpy sphere**: 262k triangles, bumps 0.05, 10 per radian, onto an xatlas atlas of a "
        "1,280-triangle icosphere; light (1, −0.25, 0.15), its terminator across the view.",
        "* **height-field plane**: z = w·(0.07·sin(4πx)·cos(3πy) + 0.02·sin(11πx + 7πy)) over the "
        "2 × 2 plane, w = (1 − x⁸)(1 − y⁸) taking it to 0 at the border (so that the outlines "
        "agree), 320k triangles, onto the two-triangle plane; light (1, −0.6, 0.5).",
        "",
    ]
    high, low, baked = bumpy_sphere_pair(res)
    subject_report(
        args,
        "sphere",
        "bumpy sphere",
        high,
        low,
        baked,
        (1.0, -0.25, 0.15),
        (60, 15),
        3.2,
        width,
        height,
        report,
        md,
    )
    high, low, baked = heightfield_plane_pair(res)
    subject_report(
        args,
        "heightfield",
        "height-field plane",
        high,
        low,
        baked,
        (1.0, -0.6, 0.5),
        (45, 15),
        3.0,
        width,
        height,
        report,
        md,
    )


def subject_report(
    args, name, title, high, low, baked, light, elevations, distance, width, height, report, md
):
    """Every mode of `baked` on `low` against the render of `high`, at each camera elevation."""
    res = baked.height.shape[0]
    maps = SurfaceMaps.from_mapset(baked)
    renderer = Renderer(low, maps, device=args.device)
    truth_renderer = MeshRender(high, device=args.device)
    lights = [Light(direction=light)]
    chart = baked.coverage > 0
    for elevation in elevations:
        e = np.radians(elevation)
        cam = Camera(
            position=(0.0, -distance * np.cos(e), distance * np.sin(e)), fov=40, width=width, height=height
        )
        truth = truth_renderer.render(cam, lights, ShadeConfig())
        images, metrics = {}, {}
        modes = [ShadingMode.GROUND_TRUTH, *modes_the_maps_allow(maps)]
        rows = [(m.value, m, "mesh", "hard" if m in SEARCHES else "auto") for m in modes]
        rows.append(("pom, horizon shadows", ShadingMode.POM, "mesh", "horizon"))
        rows += [
            (f"{m.value} (plane)", m, "plane", "hard" if m in SEARCHES else "auto")
            for m in (ShadingMode.HORIZON, *SEARCHES)
        ]
        for key, mode, base, shadows in rows:
            img = renderer.render(cam, lights, ShadeConfig(mode=mode, base=base, shadows=shadows))
            images[key] = img
            metrics[key] = compare(img, truth, (res, res), light=light, chart=chart)
        key = f"{name}_{elevation}"
        report[key] = metrics
        md.append(markdown_table(metrics, f"{title}, {elevation}° elevation ({truth.info['device_name']})"))
        tiles = [("high mesh", linear_to_srgb(truth.color))] + [
            (m, linear_to_srgb(i.color)) for m, i in images.items()
        ]
        tiles += [
            (f"|error| {m}", heat_map(np.abs(i.color - truth.color).max(axis=-1), 0.25))
            for m, i in images.items()
        ]
        write_sheet(os.path.join(args.out, f"{key}.png"), tiles, columns=(len(tiles) + 1) // 2)
        print(md[-1], flush=True)


def heightfield_plane_pair(res: int):
    """(high, low, maps): a smooth height field over the 2 × 2 plane as a 400² grid mesh, baked
    onto the two-triangle plane at res²."""
    import warpbump as wb
    from warpbump.geometry.mesh import Mesh

    n = 400
    t = np.linspace(-1.0, 1.0, n + 1)
    gx, gy = np.meshgrid(t, t)
    # a window takes the relief to 0 at the border, where the low plane's outline is the high
    # mesh's too: per-pixel modes cannot move a silhouette against the background
    window = (1 - gx**8) * (1 - gy**8)
    waves = 0.07 * np.sin(4 * np.pi * gx) * np.cos(3 * np.pi * gy) + 0.02 * np.sin(
        11 * np.pi * gx + 7 * np.pi * gy
    )
    z = window * waves
    pos = np.stack([gx, gy, z], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    high = Mesh(pos, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]), name="height_field")
    low = procedural.plane(2.0, 1)
    maps = (*wb.BakeConfig().maps, "horizon")
    config = wb.BakeConfig(size=res, samples=2, front=0.12, rear=0.12, maps=maps, horizon_directions=32)
    return high, low, wb.bake(high, low, config)


SEARCHES = (ShadingMode.STEEP_PARALLAX, ShadingMode.POM, ShadingMode.RELIEF, ShadingMode.DISPLACEMENT_RAYCAST)


if __name__ == "__main__":
    main()
