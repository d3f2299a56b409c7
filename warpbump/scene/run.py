"""Run a validated scene (`warpbump.scene.format.load_scene`): bake → shade → displace/check → files.

`run_scene` builds the meshes, gets the maps (bakes them — reusing an up-to-date bake in the
output directory unless forced — or loads a maps directory, or derives them from a procedural
height field), renders every camera view in every mode, compares each mode with
`ground_truth`, displaces and checks a mesh when the scene asks, and writes what
``output.artefacts`` lists plus ``report.json`` and ``report.md`` (settings, timings per stage,
errors per mode, intersection summary). Every file goes through the atomic writers; images are
written as they are produced so a long run shows progress.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..geometry import procedural
from ..geometry.mesh import Mesh
from ..types import InputError
from .spec import HeightSpec, Scene

Progress = Callable[[str], None]


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """Overrides from the command line (None = the scene's own)."""

    out_dir: Path | None = None
    device: str | None = None
    modes: tuple[str, ...] | None = None
    size: tuple[int, int] | None = None
    samples: int | None = None
    bake_size: int | None = None
    force: bool = False


def run_scene(scene: Scene, options: RunOptions | None = None, progress: Progress | None = None) -> dict:
    """Run `scene`; returns the report (also written as report.json). See the module docstring."""
    from ..io.files import check_output_directory, made_directory

    options = options or RunOptions()
    say = progress or (lambda _msg: None)
    out = Path(options.out_dir) if options.out_dir else scene.output.directory
    check_output_directory(out)  # a read-only place fails now, not after the bake
    with made_directory(out):  # a run that fails before writing anything leaves no empty folder
        return _run(scene, options, say, out)


def _run(scene: Scene, options: RunOptions, say: Progress, out: Path) -> dict:
    from ..config import Light
    from ..shading.renderer import Renderer

    timings: dict[str, float] = {}
    report: dict = {
        "scene": scene.name,
        "file": str(scene.path),
        "settings": scene.as_dict(),
        "timings": timings,
    }
    modes = list(options.modes or scene.render.modes)
    unknown = [m for m in modes if m not in scene.render.modes and options.modes is None]
    if unknown:
        raise InputError(f"unknown modes {unknown}")
    device = options.device or scene.render.config.device

    t = time.perf_counter()
    meshes = {name: build_mesh(spec) for name, spec in scene.meshes.items()}
    timings["meshes"] = time.perf_counter() - t

    t = time.perf_counter()
    maps, maps_info = _scene_maps(scene, meshes, out, options, device, say, "ground_truth" in modes)
    timings["maps"] = time.perf_counter() - t
    report["maps"] = maps_info

    artefacts = set(scene.output.artefacts)
    lights = [Light(**spec.light_kwargs()) for spec in scene.lights]
    renders: dict[str, dict[str, object]] = {}
    if maps is not None and modes:
        t = time.perf_counter()
        renderer = Renderer(
            meshes[scene.render.mesh],
            maps,
            device=device,
            micro_subdivision=scene.render.config.micro_subdivision,
        )
        report["renders"] = _render_all(scene, renderer, lights, modes, out, artefacts, options, renders, say)
        timings["render"] = time.perf_counter() - t
        if "ground_truth" in modes and len(modes) > 1:
            report["errors"] = _errors(renders, maps, meshes[scene.render.mesh], device)
            if "report" in artefacts:
                report["errors_markdown"] = True

    if scene.displace is not None:
        t = time.perf_counter()
        report["displace"] = _displace(scene, meshes, maps, out, artefacts, device, say)
        timings["displace"] = time.perf_counter() - t

    _write_reports(out, report)
    say(f"wrote {out}")
    return report


# ------------------------------------------------------------------------------ meshes
def build_mesh(spec) -> Mesh:
    """The mesh of a `MeshSpec`: its file, or its procedural generator with its parameters."""
    if spec.source == "file":
        from ..io.meshes import load_mesh

        try:
            return load_mesh(spec.file, triangulation=spec.triangulation or "mikktspace", up=spec.up)
        except InputError as exc:  # say where the scene names the file
            raise InputError(f"{spec.origin}: {exc}" if spec.origin else str(exc)) from exc
    builder = getattr(procedural, spec.function, None)
    if builder is None:
        raise InputError(f"mesh {spec.name!r}: generator {spec.source!r} is not available in this version")
    mesh = builder(**dict(spec.params))
    mesh.name = spec.name
    return mesh


def height_field(spec: HeightSpec) -> np.ndarray:
    """The (H, W) float32 height field of a procedural or image `HeightSpec`."""
    from ..baking.height_normals import demo_height_field

    if spec.source == "bricks":
        return demo_height_field(int(spec.params["size"]))
    if spec.source == "sinusoid":
        size = int(spec.params["size"])
        pu, pv = spec.params["periods"]
        rows, cols = np.mgrid[:size, :size] / size
        return (0.5 + 0.5 * np.sin(2 * np.pi * pu * cols) * np.cos(2 * np.pi * pv * rows)).astype(np.float32)
    if spec.source == "image":
        from ..io.images import read_image

        img = read_image(spec.file)
        return (img[..., 0] if img.ndim == 3 else img).astype(np.float32)
    raise InputError(f"height source {spec.source!r} needs the scene's maps")


def _texel_size(mesh: Mesh, size: int) -> float:
    """World size of a texel if the mesh's UV layout were uniform: √(surface area / UV area) / size."""
    uv_area = float(np.abs(mesh.uv_signed_areas()).sum())
    return float(np.sqrt(mesh.face_areas().sum() / max(uv_area, 1e-30)) / size)


# -------------------------------------------------------------------------------- maps
def _scene_maps(scene, meshes, out, options, device, say, ground_truth: bool):
    from ..io.maps import baked_for, load_maps
    from ..jobs import bake_to, up_to_date
    from ..shading.renderer import SurfaceMaps

    if scene.bake is not None:
        maps_dir = out / "maps"
        key = _bake_key(scene, options)
        if not options.force and up_to_date(maps_dir, key):
            say(f"reusing the bake in {maps_dir} (--force to bake again)")
            return load_maps(maps_dir), {"source": "bake (reused)", "directory": str(maps_dir)}
        config = scene.bake.config
        if options.bake_size:
            config = dataclasses.replace(config, size=options.bake_size, height=None)
        if options.device:
            config = dataclasses.replace(config, device=options.device)
        if ground_truth:  # a bake too large for the ground truth's micro-mesh fails before baking
            from ..shading.ground_truth import fitting_subdivision

            shape = (config.height or config.size, config.size)
            fitting_subdivision(meshes[scene.render.mesh], shape, scene.render.config.micro_subdivision)
        cage = meshes[scene.bake.cage] if scene.bake.cage else None
        say(f"baking {scene.bake.high} → {scene.bake.low} at {config.size}² × {config.samples**2} spp")
        spec = scene.bake
        result = bake_to(
            maps_dir,
            meshes[spec.high],
            meshes[spec.low],
            config,
            key=key,
            cage=cage,
            bit_depth=spec.bit_depth,
            dither=spec.dither,
            exr=spec.exr,
            groups=spec.groups,
            say=say,
        )
        info = {
            k: result.info[k]
            for k in ("coverage_percent", "miss_percent", "rays_cast", "mrays_per_second", "device")
        }
        return load_maps(maps_dir), {"source": "bake", "directory": str(maps_dir), **info}
    if scene.maps is None:
        return None, {"source": None}
    if scene.maps.directory is not None:
        mismatch = baked_for(scene.maps.directory, meshes[scene.render.mesh])
        if mismatch:
            say(f"warning: {mismatch}")
        return load_maps(scene.maps.directory), {
            "source": "directory",
            "directory": str(scene.maps.directory),
        }
    spec = scene.maps.height
    h = height_field(spec)
    mesh = meshes[scene.render.mesh]
    texel = scene.maps.texel_size or _texel_size(mesh, h.shape[1])
    albedo = None
    if scene.material.albedo_texture is not None:
        from ..io.images import read_image

        albedo = read_image(scene.material.albedo_texture)[..., :3].astype(np.float32)
    maps = SurfaceMaps.from_height(
        h,
        spec.scale,
        texel,
        mid_level=spec.mid_level,
        albedo=albedo,
        wrap=bool(spec.wrap),
        horizon_directions=scene.maps.horizon_directions or 8,
        horizon_distance=scene.maps.horizon_distance or 32,
        device=device,
    )
    return maps, {
        "source": spec.source,
        "texel_size": texel,
        "scale": spec.scale,
        "mid_level": spec.mid_level,
    }


def _bake_key(scene: Scene, options: RunOptions) -> str:
    """A digest of everything the bake depends on: its settings, its meshes (and their files'
    sizes and times) and the size override."""
    spec = scene.bake  # the table's keys as a scene file has them (BakeSpec.config flattened)
    table = {"high": spec.high, "low": spec.low, "cage": spec.cage, **dataclasses.asdict(spec.config)}
    groups = spec.groups if isinstance(spec.groups, str) else {k: dict(v) for k, v in spec.groups.items()}
    table.update(bit_depth=spec.bit_depth, dither=spec.dither, groups=groups, exr=spec.exr)
    parts = {"bake": table, "bake_size": options.bake_size}
    for name in (scene.bake.high, scene.bake.low, scene.bake.cage):
        if name:
            spec = scene.meshes[name]
            parts[name] = {"source": spec.source, "params": dict(spec.params)}
            if spec.file is not None:
                st = spec.file.stat()
                parts[name]["file"] = [str(spec.file), st.st_size, st.st_mtime_ns]
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- render
def _render_all(scene, renderer, lights, modes, out, artefacts, options, renders, say) -> list[dict]:
    from ..config import Camera
    from ..encoding import linear_to_srgb
    from ..io.files import make_directory
    from ..io.images import write_image

    output = scene.output
    if options.size:
        output = dataclasses.replace(output, width=options.size[0], height=options.size[1])
    if options.samples:
        output = dataclasses.replace(output, samples=options.samples)
    material = scene.material
    done = []
    said: set[str] = set()  # notes are the same for every view: each is said once
    if "ground_truth" in modes:  # the one long step before the first frame: say what it is
        say("building the ground truth's displaced micro-mesh")
        micro = renderer.micro_mesh()
        say(f"micro-mesh: {micro['mesh'].n_faces:,} triangles, {micro['subdivision']} vertex/texel")
    for cam_spec in scene.cameras:
        views = cam_spec.camera_kwargs(output)
        for frame, cam_kwargs in enumerate(views):
            view = cam_spec.name if len(views) == 1 else f"{cam_spec.name}_{frame:03d}"
            camera = Camera(**cam_kwargs)
            images = {}
            for mode in modes:
                config = dataclasses.replace(
                    scene.render.shade_config(mode, material),
                    device=options.device or scene.render.config.device,
                )
                img = renderer.render(camera, lights, config)
                for note in img.info.get("notes", []):
                    if note not in said:
                        said.add(note)
                        say(note)
                images[mode] = img
                if "renders" in artefacts:
                    path = out / "renders" / f"{view}_{mode}.{output.format}"
                    make_directory(path.parent)
                    if output.format == "png":
                        write_image(path, linear_to_srgb(img.color), bit_depth=8)
                    else:
                        write_image(path, img.color)
                if "aovs" in artefacts:
                    _write_aovs(out / "aovs" / f"{view}_{mode}", img)
                done.append({"view": view, "mode": mode, "ms": 1000 * img.info["seconds"]})
                if "micro_subdivision" in img.info:
                    done[-1]["micro_subdivision"] = img.info["micro_subdivision"]
            say(f"rendered {view}: {len(modes)} mode(s)")
            renders[view] = images
            if "sheet" in artefacts and len(images) > 1:
                from ..io.sheets import write_sheet

                tiles = [(m, linear_to_srgb(i.color)) for m, i in images.items()]
                write_sheet(out / f"sheet_{view}.png", tiles, columns=min(4, len(tiles)))
    return done


def _write_aovs(stem: Path, img) -> None:
    from ..io.files import make_directory
    from ..io.images import write_image

    make_directory(stem.parent)
    depth = np.where(np.isfinite(img.depth), img.depth, 0.0).astype(np.float32)
    write_image(f"{stem}_depth.exr", depth)
    write_image(f"{stem}_normal.exr", img.normal)
    write_image(f"{stem}_uv.exr", np.dstack([img.uv, np.zeros_like(img.uv[..., :1])]))
    write_image(f"{stem}_shadow.exr", img.shadow)


def _errors(renders, maps, mesh, device) -> dict:
    """Every mode's metrics against the ground truth, per view; UV errors within one chart of
    `mesh`'s atlas, the share of hits in another chart apart."""
    from ..geometry.atlas import chart_map
    from ..shading.compare import compare

    h, w = maps.height.shape
    charts = chart_map(mesh, w, h, device=device)
    out = {}
    for view, images in renders.items():
        gt = images.get("ground_truth")
        if gt is None:
            continue
        out[view] = {
            m: compare(img, gt, (w, h), charts=charts) for m, img in images.items() if m != "ground_truth"
        }
        out[view]["ground_truth"] = {"seconds": gt.info["seconds"]}
    return out


# ---------------------------------------------------------------------------- displace
def _displace(scene, meshes, maps, out, artefacts, device, say) -> dict:
    from ..displacement.check import displace_and_check

    spec = scene.displace
    base = meshes[spec.mesh]
    if spec.height.source == "maps":
        if maps is None:
            raise InputError("[displace] height = 'maps' needs [bake] or [maps]")
        h, scale = maps.height, spec.height.scale if spec.height.scale is not None else maps.scale
        mid = spec.height.mid_level if spec.height.mid_level is not None else maps.mid_level
        wrap = maps.wrap if spec.height.wrap is None else bool(spec.height.wrap)
    else:
        h, scale, mid, wrap = (
            height_field(spec.height),
            spec.height.scale,
            spec.height.mid_level,
            bool(spec.height.wrap),
        )
    result = displace_and_check(
        base,
        h,
        scale=scale,
        mid_level=mid,
        wrap=wrap,
        config=spec.config,
        device=device,
    )
    displaced = result.displaced
    info = {"faces": result.mesh.n_faces, "max_displacement": float(displaced.max_displacement)}
    say(f"displaced {spec.mesh}: {result.mesh.n_faces} faces")
    if spec.config.check:
        report = result.report
        info.update(
            {
                "intersecting_faces": report.n_intersecting_faces,
                "intersecting_pairs": len(report.pairs),
                "flipped_faces": result.flipped_faces,
                "predicted_fold_faces": int(np.count_nonzero(result.predicted)),
                "largest_safe_scale": float(result.prediction.largest_safe_strength * scale),
                "seconds": report.seconds,
            }
        )
        if spec.screenshot:
            from ..viz.intersections import show_diagnostics

            cam = scene.camera(spec.camera).views()[0]
            show_diagnostics(
                result.mesh,
                report.face_flags,
                pairs=report.pairs,
                predicted=result.predicted,
                screenshot=out / "displace_check.png",
                title=f"{scene.name}: {spec.mesh}",
                camera=cam,
            )
            info["screenshot"] = "displace_check.png"
    if "displaced_mesh" in artefacts:
        from ..io.meshes import save_mesh

        save_mesh(result.mesh, out / f"{spec.mesh}_displaced.ply")
        info["mesh_file"] = f"{spec.mesh}_displaced.ply"
    return info


# ----------------------------------------------------------------------------- reports
def _write_reports(out: Path, report: dict) -> None:
    from ..io.files import atomic_output
    from ..shading.compare import markdown_table

    data = {k: v for k, v in report.items() if k != "errors_markdown"}
    with atomic_output(out / "report.json") as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")
    lines = [
        f"# {report['scene']}",
        "",
        f"Scene file: `{report['file']}`",
        "",
        "## Timings",
        "",
        "| stage | seconds |",
        "|---|---|",
    ]
    lines += [f"| {k} | {v:.2f} |" for k, v in report["timings"].items()]
    if report.get("maps"):
        lines += [
            "",
            "## Maps",
            "",
            "```json",
            json.dumps(report["maps"], indent=2, default=_json_default),
            "```",
        ]
    for view, metrics in report.get("errors", {}).items():
        lines += ["", markdown_table(metrics, f"Errors against ground_truth, view {view}")]
    if report.get("displace"):
        lines += ["", "## Displacement check", "", "```json", json.dumps(report["displace"], indent=2), "```"]
    with atomic_output(out / "report.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n")


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "value"):
        return value.value
    return str(value)
