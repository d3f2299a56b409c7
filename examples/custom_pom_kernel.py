"""Write your own Warp kernel with warpbump's device functions: parallax occlusion mapping.

The kernel below (`pom_kernel`, defined here, not in warpbump) renders a plane carved by a
brick height field. Per pixel it does what the built-in renderer's ``pom`` mode does, with the
functions of `warpbump.kernels.api`:

1. ``camera_ray`` → ``wp.mesh_query_ray`` against the mesh's BVH: the base-surface point p, the
   face and its barycentrics;
2. the base UV and the MikkTSpace frame (``interpolate_frame``) from per-corner data;
3. ``world_to_uvz`` turns the view ray into (u, v, z) space with the face's ∂P/∂u, ∂P/∂v;
4. ``pom_search`` (Tatarchuk 2006) finds where the ray meets the height field;
5. the normal map is read there (``sample_bilinear_vec3``) and mapped to world space
   (``tangent_to_world``);
6. optional self-shadows (``shadow_hard`` / ``shadow_soft``), then ``blinn_phong`` per light
   plus ambient.

Everything the kernel reads is built here from public host functions (`procedural.plane`,
`DeviceSurface`, `camera_params`, `light_struct`), and the normal map
itself comes from a second small user kernel (``height_gradient_normal``). With the same mesh,
maps, camera, lights and a `ShadeConfig(mode="pom", mipmaps=False, base="plane")`, `render_pom` gives the
built-in `Renderer.render` image to float rounding (``tests/test_kernel_api.py`` checks it).

Run::

    python examples/custom_pom_kernel.py --out out/example.png [--device cpu]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpbump.baking.height_normals import demo_height_field
from warpbump.config import Camera, Light, ShadeConfig
from warpbump.encoding import linear_to_srgb
from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh
from warpbump.geometry.surface import DeviceSurface
from warpbump.io.images import write_image
from warpbump.kernels import api as wbk
from warpbump.shading.renderer import SurfaceMaps, camera_params, light_struct
from warpbump.types import ShadingMode

# warpbump's device functions are forward-only; skipping adjoints also halves the compile time.
wp.set_module_options({"enable_backward": False})

SHADOWS = {"none": 0, "auto": 0, "hard": 1, "soft": 2}  # "auto" is no shadows for POM


# --------------------------------------------------------------------------- device code
@wp.kernel
def normal_map_kernel(
    height: wp.array2d(dtype=float),
    texel_size: float,
    scale: float,
    wrap: int,
    out: wp.array2d(dtype=wp.vec3),
):
    """Tangent-space normal of the displaced surface z = scale·h (texel_size world units wide)."""
    row, col = wp.tid()
    out[row, col] = wbk.height_gradient_normal(height, col, row, texel_size, texel_size, scale, wrap)


@wp.func
def shade_pom(
    origin: wp.vec3,
    direction: wp.vec3,
    face: int,
    b0: float,
    b1: float,
    t: float,
    surf: wbk.Surface,
    hf: wbk.HeightField,
    normal_map: wp.array2d(dtype=wp.vec3),
    albedo_map: wp.array2d(dtype=wp.vec3),
    use_albedo_map: int,
    lights: wp.array(dtype=wbk.Light),
    steps_min: int,
    steps_max: int,
    shadows: int,
    shadow_steps: int,
    softness: float,
    ambient: wp.vec3,
    albedo_const: wp.vec3,
    specular: float,
    shininess: float,
) -> wp.vec3:
    """Linear colour of the camera ray origin + t·direction (unit) that hit `face` of the base
    mesh with barycentrics (b0, b1) at distance t (world units)."""
    c = 3 * face
    b2 = 1.0 - b0 - b1
    p = origin + direction * t  # world units
    uv0 = surf.uvs[c] * b0 + surf.uvs[c + 1] * b1 + surf.uvs[c + 2] * b2
    frame = wbk.interpolate_frame(
        surf.normals[c],
        surf.normals[c + 1],
        surf.normals[c + 2],
        surf.tangents[c],
        surf.tangents[c + 1],
        surf.tangents[c + 2],
        b0,
        b1,
    )
    n_smooth = wp.normalize(frame[2])  # the base surface's unit normal: z of uvz space
    pu = surf.face_pu[face]
    pv = surf.face_pv[face]
    to_eye = -direction

    # the view ray in (u, v, z) space, then the height-field intersection
    dir_uvz = wbk.world_to_uvz(pu, pv, n_smooth, direction)
    hit = wbk.pom_search(hf, uv0, dir_uvz, steps_min, steps_max)
    uv = hit.uv
    # shadow rays start on the height field, not on the secant chord just under it
    hit_z = wp.max(hit.z, wbk.surface_z(hf, uv, 1))
    d = dir_uvz * hit.t  # back to world space: Pu·d.x + Pv·d.y + N·d.z
    point = p + (pu * d[0] + pv * d[1] + n_smooth * d[2])

    # normal map (decoded unit tangent-space normals) at the parallax-corrected UV
    nt = wbk.sample_bilinear_vec3(normal_map, uv, hf.wrap)
    normal = wbk.tangent_to_world(frame, nt)
    albedo = albedo_const
    if use_albedo_map != 0:
        albedo = wbk.sample_bilinear_vec3(albedo_map, uv, hf.wrap)

    color = wp.cw_mul(albedo, ambient)
    for k in range(lights.shape[0]):
        light = lights[k]
        to_light = wp.normalize(light.vector)  # directional: vector points to the light
        if light.kind == 1:
            to_light = wp.normalize(light.vector - point)  # point light at `vector`
        vis = wp.float32(1.0)
        if wp.dot(n_smooth, to_light) <= 0.0:
            vis = 0.0  # the light is below the base surface
        elif shadows != 0:
            lv = wbk.world_to_uvz(pu, pv, n_smooth, to_light)
            if shadows == 1:
                vis = wbk.shadow_hard(hf, uv, hit_z, lv, shadow_steps, 1)
            else:
                vis = wbk.shadow_soft(hf, uv, hit_z, lv, shadow_steps, softness, 1)
        color += wbk.blinn_phong(normal, to_eye, to_light, vis, light.color, albedo, specular, shininess)
    return color


@wp.kernel
def pom_kernel(
    cam: wbk.CameraParams,
    surf: wbk.Surface,
    hf: wbk.HeightField,
    normal_map: wp.array2d(dtype=wp.vec3),
    albedo_map: wp.array2d(dtype=wp.vec3),
    use_albedo_map: int,
    lights: wp.array(dtype=wbk.Light),
    samples: int,
    steps_min: int,
    steps_max: int,
    shadows: int,
    shadow_steps: int,
    softness: float,
    ambient: wp.vec3,
    albedo: wp.vec3,
    specular: float,
    shininess: float,
    background: wp.vec3,
    color_out: wp.array2d(dtype=wp.vec3),
):
    """One thread per pixel (dim = (H, W)): the mean colour of an n×n grid of sub-samples."""
    y, x = wp.tid()
    n = samples
    total = wp.vec3(0.0, 0.0, 0.0)
    for s in range(n * n):
        px = float(x) + (float(s % n) + 0.5) / float(n)
        py = float(y) + (float(s // n) + 0.5) / float(n)
        ray = wbk.camera_ray(cam, px, py)
        q = wp.mesh_query_ray(surf.mesh, ray.origin, ray.direction, 1.0e30)
        if q.result:
            total += shade_pom(
                ray.origin,
                ray.direction,
                q.face,
                q.u,
                q.v,
                q.t,
                surf,
                hf,
                normal_map,
                albedo_map,
                use_albedo_map,
                lights,
                steps_min,
                steps_max,
                shadows,
                shadow_steps,
                softness,
                ambient,
                albedo,
                specular,
                shininess,
            )
        else:
            total += background
    color_out[y, x] = total / float(n * n)


# --------------------------------------------------------------------------- host code
def make_scene(size: int = 128, device: str | None = None) -> tuple[Mesh, SurfaceMaps]:
    """A 2×2 plane (z = 0, facing +z) carved 0.08 units deep by the demo bricks (mid_level 1,
    POM's convention), with its tangent-space normal map from `normal_map_kernel`."""
    mesh = procedural.plane(2.0, 1)
    height = demo_height_field(size)
    scale, texel = 0.08, 2.0 / size
    h = wp.array(height, dtype=float, device=device)
    normals = wp.empty(h.shape, dtype=wp.vec3, device=device)
    wp.launch(normal_map_kernel, dim=h.shape, inputs=[h, texel, scale, 1], outputs=[normals], device=device)
    maps = SurfaceMaps(height, scale, mid_level=1.0, normal_tangent=normals.numpy(), wrap=True)
    return mesh, maps


def default_camera(width: int = 320, height: int = 240, elevation_deg: float = 35.0) -> Camera:
    e = math.radians(elevation_deg)
    return Camera(position=(0.0, -3.0 * math.cos(e), 3.0 * math.sin(e)), fov=30.0, width=width, height=height)


def default_lights() -> list[Light]:
    return [Light(direction=(0.5, -0.6, 0.7)), Light(position=(-1.5, -1.0, 1.2), color=(0.3, 0.25, 0.2))]


def render_pom(
    mesh: Mesh,
    maps: SurfaceMaps,
    camera: Camera,
    lights: list[Light],
    config: ShadeConfig | None = None,
    device: str | None = None,
) -> np.ndarray:
    """(H, W, 3) linear colour of `mesh` with `maps` by `pom_kernel`.

    `config` supplies the same settings the built-in renderer reads (steps_min/steps_max,
    shadows, shadow_steps, softness, ambient, albedo, specular, shininess, background); it must
    be a ``pom`` config on the ``plane`` base without mip-mapping or Toksvig, which this kernel
    does not do.
    """
    config = config or ShadeConfig(mode="pom", mipmaps=False, base="plane")
    if (
        ShadingMode(config.mode) is not ShadingMode.POM
        or config.mipmaps
        or config.toksvig
        or config.base != "plane"
    ):
        raise ValueError(
            "render_pom does the textbook POM in the tangent plane, without mip-mapping: use "
            "ShadeConfig(mode='pom', mipmaps=False, base='plane')"
        )
    if config.shadows not in SHADOWS:
        raise ValueError(f"shadows must be one of {', '.join(SHADOWS)}")
    dev = wp.get_device(device)

    def vec3_array(a: np.ndarray, dtype=wp.vec3):
        return wp.array(np.ascontiguousarray(a, dtype=np.float32), dtype=dtype, device=dev)

    # the low mesh: BVH + per-corner UVs, normals, MikkTSpace tangents + per-face ∂P/∂u, ∂P/∂v
    low = DeviceSurface(mesh, dev)  # keep it alive while the kernel runs: it owns the arrays
    surf = low.struct

    hf = wbk.HeightField()
    hf.height = wp.array(np.ascontiguousarray(maps.height, dtype=np.float32), dtype=float, device=dev)
    hf.scale = float(maps.scale)
    hf.mid_level = float(maps.mid_level)
    hf.wrap = int(maps.wrap)
    flat = np.zeros((*maps.height.shape, 3), np.float32)
    flat[..., 2] = 1.0
    normal_map = vec3_array(maps.normal_tangent if maps.normal_tangent is not None else flat)
    has_albedo = maps.albedo is not None
    albedo_map = vec3_array(maps.albedo if has_albedo else np.ones((1, 1, 3), np.float32))
    light_arr = wp.array([light_struct(light) for light in lights], dtype=wbk.Light, device=dev)

    color = wp.empty((camera.height, camera.width), dtype=wp.vec3, device=dev)
    wp.launch(
        pom_kernel,
        dim=color.shape,
        inputs=[
            camera_params(camera),
            surf,
            hf,
            normal_map,
            albedo_map,
            int(has_albedo),
            light_arr,
            int(camera.samples),
            int(config.steps_min),
            int(config.steps_max),
            SHADOWS[config.shadows],
            int(config.shadow_steps),
            float(config.softness),
            wp.vec3(*map(float, config.ambient)),
            wp.vec3(*map(float, config.albedo)),
            float(config.specular),
            float(config.shininess),
            wp.vec3(*map(float, config.background)),
        ],
        outputs=[color],
        device=dev,
    )
    return color.numpy()


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/example.png"), help="PNG to write")
    parser.add_argument("--device", default=None, help="Warp device (cpu, cuda:0); default: Warp's")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--elevation", type=float, default=35.0, help="camera elevation, degrees")
    parser.add_argument("--shadows", choices=("none", "hard", "soft"), default="hard")
    args = parser.parse_args(argv)
    wp.config.quiet = True  # no start-up banner

    start = time.perf_counter()
    mesh, maps = make_scene(device=args.device)
    camera = default_camera(args.width, args.height, args.elevation)
    config = ShadeConfig(mode="pom", mipmaps=False, base="plane", shadows=args.shadows)
    color = render_pom(mesh, maps, camera, default_lights(), config, device=args.device)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    path = write_image(args.out, linear_to_srgb(color), bit_depth=8)
    seconds = time.perf_counter() - start
    print(f"wrote {path.resolve()} ({args.width}×{args.height}, {seconds:.1f} s incl. compile)")
    return path


if __name__ == "__main__":
    main()
