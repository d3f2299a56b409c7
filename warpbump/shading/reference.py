"""A render of any mesh itself — the high-poly mesh of a bake, say — with the renderer's camera,
lights and Blinn-Phong model: the independent reference the mapping modes (and `ground_truth`)
approximate.

The same kernel as `ground_truth` (`kernels.shade.ground_truth_kernel`: camera rays against the
mesh's BVH, its interpolated corner normals, real shadow rays towards every light), pointed at the
given mesh instead of a micro-mesh made from maps. No texture is read: the material's constant
albedo is used, and the UV AOV is zero. Depth, normal and shadow AOVs mean what they mean in
`Renderer.render`.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..config import Camera, Light, ShadeConfig
from ..geometry.mesh import Mesh
from ..kernels import shade as shade_kernels
from ..runtime.device import resolve_device
from ..runtime.launch import launch_in_row_chunks
from ..types import InputError
from .renderer import Image, camera_params, light_struct, shade_params
from .textures import build_mip_texture


class MeshRender:
    """`mesh` on a Warp device, ready to be rendered from many cameras (its BVH is built once)."""

    def __init__(self, mesh: Mesh, *, device: str | None = None):
        self.device = dev = resolve_device(device)
        self.mesh = mesh
        self._points = wp.array(mesh.positions.astype(np.float32), dtype=wp.vec3, device=dev)
        self._indices = wp.array(mesh.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev)
        self._bvh = wp.Mesh(points=self._points, indices=self._indices)
        normals = mesh.shading_normals().reshape(-1, 3).astype(np.float32)
        self._normals = wp.array(normals, dtype=wp.vec3, device=dev)
        self._uvs = wp.zeros(len(normals), dtype=wp.vec2, device=dev)
        self._albedo = build_mip_texture(np.ones((1, 1, 3), np.float32), wrap=True, device=dev)
        # shadow rays start this far off the surface: the float32 self-intersection guard the
        # ground truth uses for its micro-mesh
        self._offset = float(1e-5 * max(mesh.diagonal(), 1e-12))

    def render(self, camera: Camera, lights: list[Light] | tuple[Light, ...], config: ShadeConfig) -> Image:
        """The mesh seen by `camera` under `lights`, with `config`'s material and samples."""
        if not lights:
            raise InputError("at least one light is needed")
        dev = self.device
        params = shade_params(config, camera.samples, None, False)
        light_arr = wp.array([light_struct(light) for light in lights], dtype=shade_kernels.Light, device=dev)
        shape = (camera.height, camera.width)
        out = [wp.empty(shape, dtype=t, device=dev) for t in (wp.vec3, float, wp.vec3, wp.vec2, float)]
        inputs = [
            camera_params(camera),
            self._bvh.id,
            self._uvs,
            self._normals,
            shade_kernels.MicroFrames(),  # use_normal_map 0: the mesh's own normals
            params,
            self._albedo.struct,
            self._albedo.struct,  # the AO map's place: white, an AO of 1 (the mesh is the truth)
            light_arr,
            self._offset,
        ]
        wp.load_module(shade_kernels, device=dev)  # compile outside the timing
        start = time.perf_counter()

        def launch(row0: int, rows: int) -> None:
            wp.launch(
                shade_kernels.ground_truth_kernel,
                dim=(rows, camera.width),
                inputs=[*inputs, row0],
                outputs=out,
                device=dev,
            )

        launch_in_row_chunks(dev, camera.height, launch)
        wp.synchronize_device(dev)
        color, depth, normal, uv, shadow = (a.numpy() for a in out)
        info = {
            "mode": "mesh",
            "mesh": self.mesh.name,
            "faces": self.mesh.n_faces,
            "seconds": time.perf_counter() - start,
            "device": dev.alias,
            "device_name": dev.name,
            "width": camera.width,
            "height": camera.height,
            "samples": camera.samples,
        }
        return Image(color, depth, normal, uv, shadow, info=info)
