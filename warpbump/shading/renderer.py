"""The per-pixel renderer: `shade(mesh, maps, camera, lights, config) -> Image`.

One Warp thread per pixel traces the camera ray to the low mesh and applies the chosen mapping
mode (`ShadingMode`); `ShadingMode.GROUND_TRUTH` traces the truly displaced micro-mesh instead,
with real shadow rays, so every mode's error can be measured (`warpbump.shading.compare`). It
shades with the tangent-space normal map where the maps have one, decoded as the `normal` mode
decodes it, in the low mesh's frame at each hit's base point (`Renderer.micro_mesh`); else with the
micro-mesh's own normals (`Image.info["ground_truth_normals"]` says which).

Conventions: world space = the mesh's object space; the camera is a look-at camera with Z up by
default; image row 0 is the top; colours are linear. Heights follow CONVENTIONS.md:
h ∈ [0, 1], displacement = scale·(h − mid_level) along the smoothed normal, in mesh units.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from ..baking.smooth_base import base_offsets, over_smooth_base
from ..config import Camera, Light, ShadeConfig
from ..encoding import unit_or_flat
from ..geometry.mesh import Mesh
from ..geometry.surface import DeviceSurface, surface_derivatives  # noqa: F401 (re-exported)
from ..geometry.tessellate import DEFAULT_MAX_FACES
from ..kernels import camera as camera_kernels
from ..kernels import shade as shade_kernels
from ..kernels.uvz import HeightField
from ..runtime.device import resolve_device
from ..runtime.launch import launch_in_row_chunks
from ..types import (
    MODES,
    InputError,
    Interpolation,
    MapName,
    SearchBase,
    SearchBaseId,
    ShadingMode,
    ShadingModeId,
    ShadowKind,
    Shadows,
    TangentBasis,
    kernel_id,
    values,
)
from .textures import build_max_mip, build_mip_texture

MAX_MICRO_FACES = DEFAULT_MAX_FACES
"""The most triangles the ground truth's micro-mesh may have: a larger height map gets fewer
micro-mesh vertices per texel than `ShadeConfig.micro_subdivision` asks (and a note says so)."""


def camera_params(camera: Camera) -> camera_kernels.CameraParams:
    """The device struct of `camera` (float32; raises InputError for an impossible camera)."""
    eye, forward, right, up = camera.frame()
    p = camera_kernels.CameraParams()
    p.eye, p.forward, p.right, p.up = (wp.vec3(*map(float, v)) for v in (eye, forward, right, up))
    p.tan_half_fov = math.tan(math.radians(camera.fov) / 2)
    p.ortho_half_height = camera.ortho_height / 2
    p.orthographic = int(camera.orthographic)
    p.width, p.height = int(camera.width), int(camera.height)
    return p


def light_struct(light: Light) -> shade_kernels.Light:
    """The device struct of `light` (a unit direction, or a position)."""
    s = shade_kernels.Light()
    if light.position is not None:
        s.kind, s.vector = 1, wp.vec3(*map(float, light.position))
    else:
        d = np.asarray(light.direction, dtype=np.float64)
        if np.linalg.norm(d) == 0:
            raise InputError("light direction must not be zero")
        s.kind, s.vector = 0, wp.vec3(*map(float, d / np.linalg.norm(d)))
    s.color = wp.vec3(*map(float, light.color))
    return s


@dataclass(eq=False)
class SurfaceMaps:
    """The textures a mode reads. Images are (H, W[, C]) float32, row 0 at the top.

    Attributes:
        height: h ∈ [0, 1]; displacement = scale·(h − mid_level) mesh units along the normal.
        normal_tangent: unit tangent-space normals (MikkTSpace, OpenGL green), decoded.
        normal_object: unit object-space normals, or None.
        horizon: (H, W, K) horizon angles in radians of the displaced surface, or None.
        albedo: (H, W, 3) linear colours, or None for the material's constant albedo.
        ao: (H, W) ambient occlusion in [0, 1] (a bake's ``ao`` map), or None.
        tangent_basis: the frame the tangent-space map was baked in (a bake's resolved
            ``tangent_basis``: "file", "mikktspace" or "averaged_tbn"), or None for the mesh's
            own (`TangentBasis.AUTO`: its file tangents, else MikkTSpace).
    """

    height: np.ndarray
    scale: float
    mid_level: float = 0.0
    normal_tangent: np.ndarray | None = None
    normal_object: np.ndarray | None = None
    horizon: np.ndarray | None = None
    albedo: np.ndarray | None = None
    wrap: bool = True
    tangent_basis: str | None = None
    ao: np.ndarray | None = None

    @staticmethod
    def from_height(
        height: np.ndarray,
        scale: float,
        texel_size: float,
        *,
        mid_level: float = 0.0,
        albedo: np.ndarray | None = None,
        wrap: bool = True,
        horizon_directions: int = 8,
        horizon_distance: int = 32,
        device: str | None = None,
    ) -> SurfaceMaps:
        """Maps derived from one height field on a surface where a texel is `texel_size` mesh
        units wide: the tangent-space normal map (central differences in world units) and the
        horizon map of the displaced surface."""
        from ..baking.height_normals import normals_from_height
        from ..baking.horizon import horizon_map

        h = np.asarray(height, dtype=np.float32)
        world = h * np.float32(scale)
        border = "wrap" if wrap else "clamp"
        normals = normals_from_height(
            world, units="world", texel_size=texel_size, border=border, device=device
        )
        horizon = horizon_map(
            world,
            texel_size,
            directions=horizon_directions,
            max_distance=horizon_distance,
            border=border,
            device=device,
        )
        return SurfaceMaps(h, float(scale), float(mid_level), normals, None, horizon, albedo, wrap)

    @staticmethod
    def from_signed_height(
        height: np.ndarray,
        *,
        normal_tangent: np.ndarray | None = None,
        normal_object: np.ndarray | None = None,
        horizon: np.ndarray | None = None,
        albedo: np.ndarray | None = None,
        height_range: tuple[float, float] | None = None,
        tangent_basis: str | None = None,
        ao: np.ndarray | None = None,
    ) -> SurfaceMaps:
        """Maps of a bake: `height` (H, W) signed distances in mesh units (the bake's height map)
        becomes h ∈ [0, 1] over `height_range` (default: its own min and max), with `scale` =
        max − min and `mid_level` where the low surface (distance 0) lies; the other maps are
        taken as they are (normals unit, OpenGL green). Atlas maps do not tile (`wrap` False)."""
        h = np.asarray(height)
        lo, hi = (float(h.min()), float(h.max())) if height_range is None else map(float, height_range)
        scale = hi - lo
        h01 = (h - lo) / scale if scale > 0 else np.zeros_like(h)
        mid = -lo / scale if scale > 0 else 0.0
        return SurfaceMaps(
            height=h01.astype(np.float32),
            scale=float(scale),
            mid_level=float(mid),
            normal_tangent=normal_tangent,
            normal_object=normal_object,
            horizon=horizon,
            albedo=albedo,
            wrap=False,
            tangent_basis=tangent_basis,
            ao=None if ao is None else np.asarray(ao, dtype=np.float32),
        )

    @staticmethod
    def from_mapset(maps, *, albedo: np.ndarray | None = None) -> SurfaceMaps:  # a bake.MapSet
        """The maps of an in-memory bake (a `warpbump.baking.baker.MapSet` with a height map), as
        `warpbump.io.maps.load_maps` reads them from its saved directory — without the files'
        quantisation. `albedo`: (H, W, 3) linear colours or None."""
        if maps.height is None:
            raise InputError("shading needs the bake's height map: bake with maps including 'height'")

        # texels no face covers and dilation did not reach hold zero vectors in memory; their
        # files decode to the flat normal (`decode_normals`), and so do they here
        def unit(n):
            return None if n is None else unit_or_flat(n)

        return SurfaceMaps.from_signed_height(
            maps.height,
            normal_tangent=unit(maps.normal_tangent),
            normal_object=unit(maps.normal_object),
            horizon=maps.horizon,
            albedo=albedo,
            tangent_basis=maps.info.get("settings", {}).get("tangent_basis"),
            ao=maps.ao,
        )


@dataclass(eq=False)
class Image:
    """A render: colour plus AOVs, (H, W[, C]) float32, row 0 at the top.

    Attributes:
        color: linear RGB. depth: distance along the camera ray from its origin (the eye; the
        film point for orthographic cameras) to the shaded point (inf where nothing was hit).
        normal: world-space shading normal. uv: UV after the mode's offset.
        shadow: visibility of the first light in [0, 1] (1 = lit). info: mode, timings, device.
    """

    color: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    uv: np.ndarray
    shadow: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def hit(self) -> np.ndarray:
        return np.isfinite(self.depth)


class Renderer:
    """A mesh and its maps on a Warp device, ready to render any mode many times.

    Builds once: the low mesh's BVH, MikkTSpace frames, ∂P/∂u, ∂P/∂v and face neighbours; mip
    chains of the normal, object-normal and albedo maps; the height field with its maximum
    mip-map, over the faces and (``smooth_base``) over the low mesh's smooth base
    (`warpbump.baking.smooth_base`); and, on first use, the displaced micro-mesh of the ground
    truth.

    Attributes:
        smooth_base: whether the mesh-base searches, `bump` on the mesh and the ground truth read
            the heights over the smooth base: True unless a texel lies on two faces (overlapping
            UV shells, or UVs past [0, 1]²), where φ has no one value.
    """

    def __init__(
        self, mesh: Mesh, maps: SurfaceMaps, *, device: str | None = None, micro_subdivision: int = 2
    ):
        self.device = resolve_device(device)
        self.mesh = mesh
        self.maps = _check_maps(maps)
        self.micro_subdivision = micro_subdivision
        self.progress = None  # progress(done, total) of slow first uses (the ground truth's build)
        dev = self.device
        h = self.maps.height
        # the texels' base points; heights over the smooth base where each texel has one face
        faces, barys, smooth = _smooth_base_texels(mesh, h.shape, dev)
        # the low mesh's BVH and frames (`kernels.onmesh.Surface`)
        self._low = DeviceSurface(mesh, dev, smooth_base=smooth, tangent_basis=_frame_of(mesh, self.maps))
        self._surface = self._low.struct
        flat = np.zeros((*h.shape, 3), np.float32)
        flat[..., 2] = 1.0
        self._normal_tex = build_mip_texture(
            self.maps.normal_tangent if self.maps.normal_tangent is not None else flat,
            wrap=self.maps.wrap,
            normal_map=True,
            device=dev,
        )
        self._object_tex = build_mip_texture(
            self.maps.normal_object if self.maps.normal_object is not None else flat,
            wrap=self.maps.wrap,
            normal_map=True,
            device=dev,
        )
        albedo = self.maps.albedo if self.maps.albedo is not None else np.ones((1, 1, 3), np.float32)
        self._albedo_tex = build_mip_texture(albedo, wrap=self.maps.wrap, device=dev)
        ao = self.maps.ao if self.maps.ao is not None else np.ones((1, 1), np.float32)
        self._ao_tex = build_mip_texture(
            np.repeat(ao[..., None], 3, axis=-1), wrap=self.maps.wrap, device=dev
        )
        self._hf, self._hf_arrays = _height_field(
            h, self.maps.scale, self.maps.mid_level, self.maps.wrap, dev
        )
        self._hf_base, self._hf_base_arrays = self._hf, self._hf_arrays
        self.smooth_base = smooth
        if smooth:
            signed = np.float32(self.maps.scale) * (h.astype(np.float32) - np.float32(self.maps.mid_level))
            over = over_smooth_base(self._low, faces, barys, signed)
            lo, hi = float(over.min()), float(over.max())
            span = hi - lo
            h01 = (over - lo) / span if span > 0 else np.zeros_like(over)
            mid = -lo / span if span > 0 else 0.0
            self._hf_base, self._hf_base_arrays = _height_field(h01, span, mid, self.maps.wrap, dev)
            self._base_height = (h01, span, mid)
        horizon = self.maps.horizon if self.maps.horizon is not None else np.zeros((*h.shape, 1), np.float32)
        self._horizon = wp.array(np.ascontiguousarray(horizon, dtype=np.float32), dtype=float, device=dev)
        self._micro = None

    # ------------------------------------------------------------------ rendering
    def render(self, camera: Camera, lights: list[Light] | tuple[Light, ...], config: ShadeConfig) -> Image:
        mode = _mode(config.mode)
        for name in MODES[mode].reads:
            if name != MapName.NORMAL_TANGENT and getattr(self.maps, name.value) is None:
                raise InputError(f"{mode.value} mode needs {_MAP_SOURCES[name]}")
        if Shadows(config.shadows) == Shadows.HORIZON and self.maps.horizon is None:
            raise InputError(f"horizon shadows need {_MAP_SOURCES[MapName.HORIZON]}")
        if not lights:
            raise InputError("at least one light is needed")
        if config.ao and self.maps.ao is None:
            raise InputError("--ao needs an ambient occlusion map: bake with --maps ... ao")
        dev = self.device
        cam = camera_params(camera)
        params = shade_params(config, camera.samples, mode, self.maps.albedo is not None)
        # macro shadow rays start this far above the shell: the float32 self-intersection guard
        params.macro_offset = float(1e-5 * max(self.mesh.diagonal(), 1e-12))
        light_arr = wp.array([light_struct(light) for light in lights], dtype=shade_kernels.Light, device=dev)
        shape = (camera.height, camera.width)
        out = [wp.empty(shape, dtype=t, device=dev) for t in (wp.vec3, float, wp.vec3, wp.vec2, float)]
        if mode == ShadingMode.GROUND_TRUTH:
            micro = self.micro_mesh()
            kernel, inputs = (
                shade_kernels.ground_truth_kernel,
                [
                    cam,
                    micro["bvh"].id,
                    micro["uvs"],
                    micro["normals"],
                    micro["frames"],
                    params,
                    self._albedo_tex.struct,
                    self._ao_tex.struct,
                    light_arr,
                    micro["offset"],
                ],
            )
        else:
            kernel, inputs = (
                shade_kernels.shade_kernel,
                [
                    cam,
                    self._surface,
                    params,
                    self._hf,
                    self._hf_base,
                    self._normal_tex.struct,
                    self._object_tex.struct,
                    self._albedo_tex.struct,
                    self._ao_tex.struct,
                    self._horizon,
                    light_arr,
                ],
            )
        wp.load_module(shade_kernels, device=dev)  # compile outside the timing
        start = time.perf_counter()

        def launch(row0: int, rows: int) -> None:  # rows row0 … row0 + rows − 1 of the image
            wp.launch(kernel, dim=(rows, camera.width), inputs=[*inputs, row0], outputs=out, device=dev)

        launch_in_row_chunks(dev, camera.height, launch)
        wp.synchronize_device(dev)
        elapsed = time.perf_counter() - start
        color, depth, normal, uv, shadow = (a.numpy() for a in out)
        info = {
            "mode": mode.value,
            "seconds": elapsed,
            "device": dev.alias,
            "device_name": dev.name,
            "width": camera.width,
            "height": camera.height,
            "samples": camera.samples,
        }
        if mode == ShadingMode.GROUND_TRUTH:
            info["micro_subdivision"] = micro["subdivision"]
            info["micro_faces"] = micro["mesh"].n_faces
            info["ground_truth_normals"] = micro["shading_normals"]
            info["micro_mesh_build"] = micro["build"]
            if micro["subdivision"] < self.micro_subdivision:
                rows, cols = self.maps.height.shape
                info["notes"] = [
                    f"ground truth: micro-mesh at {micro['subdivision']} vertex/texel "
                    f"(of {self.micro_subdivision} asked): more would pass the "
                    f"{MAX_MICRO_FACES / 1e6:g} M triangle limit for a {cols}×{rows} height map"
                ]
        return Image(color, depth, normal, uv, shadow, info=info)

    def micro_mesh(self) -> dict:
        """The ground truth's displaced micro-mesh on the device (built once).

        Keys: ``mesh`` (the `Mesh`), ``bvh``, ``uvs``, ``offset`` (of the shadow rays),
        ``subdivision``; ``shading_normals``: ``"normal_map"`` where the maps have a tangent-space
        normal map — ``frames`` (`kernels.shade.MicroFrames`) then holds each micro corner's base
        face and barycentrics on the low mesh, and ``normals`` is empty — else ``"micro_mesh"``,
        ``normals`` the micro-mesh's corner normals and ``frames`` the default struct."""
        if self._micro is None:
            import resource

            from .ground_truth import (
                check_micro_memory,
                displaced_micro_mesh,
                displaced_micro_mesh_on_base,
                estimated_micro_faces,
                fitting_subdivision,
            )

            dev = self.device
            started = time.perf_counter()
            stage = self._micro_progress(4)
            subdivision = fitting_subdivision(
                self.mesh, self.maps.height.shape, self.micro_subdivision, MAX_MICRO_FACES
            )
            # refused here, before any large allocation, when it cannot fit
            memory = check_micro_memory(
                estimated_micro_faces(self.mesh, self.maps.height.shape, subdivision), dev
            )
            stage(1)
            args = (self.mesh, self.maps.height, self.maps.scale, self.maps.mid_level)
            kwargs = {"subdivision": subdivision, "wrap": self.maps.wrap, "device": dev}
            if self.smooth_base:  # the same surface, over the smooth base: no ridge at low edges
                args = (self.mesh, *self._base_height)
                kwargs["base_offset"] = lambda faces, bary: base_offsets(self._low, faces, bary)
            # With a normal map the ground truth decodes it in the low mesh's frames, as the
            # `normal` mode does: each micro corner's base point (low face, barycentrics) is all it
            # needs, and the micro-mesh's own normals are not uploaded.
            frames = shade_kernels.MicroFrames()
            frames.use_normal_map = int(self.maps.normal_tangent is not None)
            if frames.use_normal_map:
                m, base_barycentrics = displaced_micro_mesh_on_base(*args, **kwargs)
                stage(2)
                frames.base_faces = wp.array(m.face_polygons.astype(np.int32), dtype=wp.int32, device=dev)
                frames.base_barycentrics = wp.array(
                    base_barycentrics.reshape(-1, 2).astype(np.float32), dtype=wp.vec2, device=dev
                )
                del base_barycentrics
                frames.normals = self._surface.normals
                frames.tangents = self._surface.tangents
                frames.normal_map = self._normal_tex.struct
                normals = wp.empty(0, dtype=wp.vec3, device=dev)
            else:
                # the base points are needed only for the base's height (smooth base)
                m = (
                    displaced_micro_mesh_on_base(*args, **kwargs)[0]
                    if self.smooth_base
                    else displaced_micro_mesh(*args, **kwargs)
                )
                normals = wp.array(
                    m.corner_normals.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=dev
                )
            stage(3)
            points = wp.array(m.positions.astype(np.float32), dtype=wp.vec3, device=dev)
            indices = wp.array(m.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev)
            self._micro = {
                "mesh": m,
                "points": points,
                "indices": indices,
                "bvh": wp.Mesh(points=points, indices=indices),
                "uvs": wp.array(m.corner_uvs.reshape(-1, 2).astype(np.float32), dtype=wp.vec2, device=dev),
                "normals": normals,
                "frames": frames,
                "shading_normals": "normal_map" if frames.use_normal_map else "micro_mesh",
                # shadow rays start this far off the surface: float32 self-intersection guard
                "offset": float(1e-5 * max(m.diagonal(), 1e-12)),
                "subdivision": subdivision,
            }
            wp.synchronize_device(dev)
            stage(4)
            # ru_maxrss is in KiB on Linux: the process's peak so far, which the build sets
            self._micro["build"] = {
                "seconds": time.perf_counter() - started,
                "estimate": memory,
                "peak_resident_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
            }
        return self._micro

    def _micro_progress(self, stages: int):
        """progress(done, stages) for the micro-mesh's build, to `self.progress` if it is set."""

        def stage(done: int) -> None:
            if self.progress is not None:
                self.progress(done, stages)

        return stage


def shade(
    mesh: Mesh, maps: SurfaceMaps, camera: Camera, lights, config: ShadeConfig | None = None, *, progress=None
) -> Image:
    """Render `mesh` with `maps` in `config.mode` (one-shot form of `Renderer`); `progress`:
    progress(done, total) of the ground truth's micro-mesh build."""
    config = config or ShadeConfig()
    renderer = Renderer(mesh, maps, device=config.device, micro_subdivision=config.micro_subdivision)
    renderer.progress = progress
    return renderer.render(camera, list(lights), config)


def _height_field(
    h01: np.ndarray, scale: float, mid_level: float, wrap: bool, dev
) -> tuple[HeightField, tuple]:
    """The device `HeightField` of heights h01 ∈ [0, 1] (displacement scale·(h − mid_level)) with
    its maximum mip-map attached, and the arrays it points at (keep them alive with it)."""
    height = wp.array(np.ascontiguousarray(h01, dtype=np.float32), dtype=float, device=dev)
    hf = HeightField()
    hf.height = height
    hf.scale = float(scale)
    hf.mid_level = float(mid_level)
    hf.wrap = int(wrap)
    # the ray cast's and the shadows' empty-space skipping (same results, far fewer samples)
    max_mip = build_max_mip(height, wrap=wrap, device=dev)
    return max_mip.attach(hf), (height, max_mip)


def _smooth_base_texels(mesh: Mesh, shape: tuple[int, int], dev) -> tuple[np.ndarray, np.ndarray, bool]:
    """The base points of a (H, W) map's texel centres on `mesh` (face, −1 outside every chart;
    barycentrics (b0, b1)) and whether heights over the smooth base are well defined there: each
    texel on one face only, so no UV overlaps (stacked or mirrored charts) and no tiling past
    the unit square."""
    from ..geometry.atlas import rasterize_texels

    texels = rasterize_texels(mesh, shape[1], shape[0], device=dev.alias)
    uv = mesh.require_uvs()
    inside = bool(len(uv)) and float(uv.min()) >= -1e-6 and float(uv.max()) <= 1.0 + 1e-6
    return texels.face[:, :, 0], texels.bary[:, :, 0], inside and not texels.overlap.max() > 0


def _frame_of(mesh: Mesh, maps: SurfaceMaps) -> TangentBasis:
    """The tangent basis to decode `maps` on `mesh` with: the one they were baked in, else the
    mesh's own; an InputError for maps baked in a file's tangents shaded on a mesh without any."""
    if maps.tangent_basis == TangentBasis.FILE and not mesh.has_tangents:
        raise InputError(
            f"these maps were baked in the tangents of the low mesh's file, and mesh {mesh.name!r} "
            "carries none: shade the bake's low_with_tangents.glb (or bake with --tangents mikktspace)"
        )
    return TangentBasis(maps.tangent_basis or TangentBasis.AUTO)


def _check_maps(maps: SurfaceMaps) -> SurfaceMaps:
    h = np.asarray(maps.height)
    if h.ndim != 2 or min(h.shape) < 2:
        raise InputError(f"height map must be 2-D and at least 2×2, got shape {h.shape}")
    if not np.isfinite(h).all():
        raise InputError("height map contains NaN or infinite values")
    if not (np.isfinite(maps.scale) and maps.scale >= 0):
        raise InputError(f"height scale must be ≥ 0 mesh units, got {maps.scale}")
    for name in ("normal_tangent", "normal_object", "albedo"):
        img = getattr(maps, name)
        if img is not None and (np.asarray(img).ndim != 3 or np.asarray(img).shape[2] != 3):
            raise InputError(f"{name} map must have shape (H, W, 3), got {np.asarray(img).shape}")
    return maps


def _mode(mode) -> ShadingMode:
    try:
        return ShadingMode(mode)
    except ValueError:
        raise InputError(f"unknown shading mode {mode!r}; modes: {', '.join(values(ShadingMode))}") from None


# what a mode that reads a map says when the maps lack it (a missing normal_tangent map reads as
# the flat +Z normal: see `ModeInfo.reads`)
_MAP_SOURCES = {
    MapName.HEIGHT: "a height map",
    MapName.NORMAL_OBJECT: "an object-space normal map",
    MapName.HORIZON: "a horizon map (bake with --maps horizon, or SurfaceMaps.from_height)",
}


def shade_params(
    config: ShadeConfig, samples: int, mode: ShadingMode | None, has_albedo: bool
) -> shade_kernels.ShadeParams:
    """The device struct of `config` for `mode` (None: a render that reads no mode id, like
    `ground_truth` or `shading.reference`)."""
    shadows = config.shadows
    if shadows == Shadows.AUTO:
        shadows = Shadows.HARD if mode == ShadingMode.DISPLACEMENT_RAYCAST else Shadows.NONE
    p = shade_kernels.ShadeParams()
    if mode not in (None, ShadingMode.GROUND_TRUTH):  # it has a kernel of its own, which reads no mode id
        p.mode = kernel_id(ShadingModeId, mode)
    p.samples = int(samples)
    p.steps_min, p.steps_max = int(config.steps_min), int(config.steps_max)
    p.relief_linear, p.relief_binary = int(config.relief_linear), int(config.relief_binary)
    p.raycast_max_steps = int(config.raycast_max_steps)
    p.linear_heights = int(config.interpolation == Interpolation.LINEAR)
    p.shadows = kernel_id(ShadowKind, Shadows(shadows))
    p.base = kernel_id(SearchBaseId, SearchBase(config.base))
    p.macro_shadows = int(config.macro_shadows)
    p.macro_offset = 0.0  # set by `Renderer.render`, which knows the mesh's size
    p.shadow_steps = int(config.shadow_steps)
    p.softness = float(config.softness)
    p.horizon_soft = float(config.horizon_soft)
    p.toksvig = int(config.toksvig)
    p.mipmaps = int(config.mipmaps)
    p.ambient = wp.vec3(*map(float, config.ambient))
    p.specular = float(config.specular)
    p.shininess = float(config.shininess)
    p.background = wp.vec3(*map(float, config.background))
    p.use_albedo_map = int(has_albedo)
    p.use_ao_map = int(config.ao)
    p.albedo = wp.vec3(*map(float, config.albedo))
    return p
