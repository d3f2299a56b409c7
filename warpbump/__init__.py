"""warpbump: surface detail for real-time graphics on NVIDIA Warp.

``import warpbump`` stays light: submodules (and Warp, trimesh, OpenEXR) load on first use.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> the module that defines it: one import path per name, in the data flow's order
# (meshes → bake → maps → shade → image; mesh + height → displace → check; scenes run it all)
_EXPORTS = {
    # errors and closed sets
    "InputError": "warpbump.types",
    "WarpbumpError": "warpbump.types",
    "ShadingMode": "warpbump.types",
    "MODES": "warpbump.types",
    "MapName": "warpbump.types",
    "BakePolicy": "warpbump.types",
    "HighNormals": "warpbump.types",
    "Interpolation": "warpbump.types",
    "Shadows": "warpbump.types",
    "GreenConvention": "warpbump.types",
    "BorderMode": "warpbump.types",
    "TangentBasis": "warpbump.types",
    "IntersectionFlag": "warpbump.types",
    # settings
    "BakeConfig": "warpbump.config",
    "ShadeConfig": "warpbump.config",
    "Camera": "warpbump.config",
    "Light": "warpbump.config",
    "DisplaceConfig": "warpbump.config",
    # meshes and images
    "Mesh": "warpbump.geometry.mesh",
    "load_mesh": "warpbump.io.meshes",
    "save_mesh": "warpbump.io.meshes",
    "read_image": "warpbump.io.images",
    "write_image": "warpbump.io.images",
    "compute_tangents": "warpbump.geometry.tangents",
    "tessellate": "warpbump.geometry.tessellate",
    "ensure_uvs": "warpbump.geometry.atlas",
    "rasterize_texels": "warpbump.geometry.atlas",
    # bake
    "bake": "warpbump.baking.baker",
    "MapSet": "warpbump.baking.baker",
    "dilate": "warpbump.baking.dilation",
    "normals_from_height": "warpbump.baking.height_normals",
    "save_maps": "warpbump.io.maps",
    "load_maps": "warpbump.io.maps",
    # shade
    "SurfaceMaps": "warpbump.shading.renderer",
    "Renderer": "warpbump.shading.renderer",
    "Image": "warpbump.shading.renderer",
    "shade": "warpbump.shading.renderer",
    "mode_errors": "warpbump.shading.compare",
    # displace and check
    "displace": "warpbump.displacement.displace",
    "check_self_intersections": "warpbump.displacement.intersect",
    "predict_folds": "warpbump.displacement.folds",
    "displace_and_check": "warpbump.displacement.check",
    # scenes
    "load_scene": "warpbump.scene.load",
    "run_scene": "warpbump.scene.run",
    "RunOptions": "warpbump.scene.run",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'warpbump' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
