"""warpbump: surface detail for real-time graphics on NVIDIA Warp.

``import warpbump`` stays light: submodules (and Warp, trimesh, OpenEXR) load on first use.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "Mesh": "warpbump.mesh",
    "load_mesh": "warpbump.io.meshes",
    "save_mesh": "warpbump.io.meshes",
    "read_image": "warpbump.io.images",
    "write_image": "warpbump.io.images",
    "InputError": "warpbump.types",
    "WarpbumpError": "warpbump.types",
    "GreenConvention": "warpbump.types",
    "BorderMode": "warpbump.types",
    "TangentBasis": "warpbump.types",
    "compute_tangents": "warpbump.tangents",
    "normals_from_height": "warpbump.heightfield",
    "build_atlas": "warpbump.atlas",
    "rasterize_texels": "warpbump.atlas",
    "dilate": "warpbump.atlas",
    "bake": "warpbump.bake",
    "BakeConfig": "warpbump.bake",
    "MapSet": "warpbump.bake",
    "save_maps": "warpbump.io.maps",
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
