"""Test subjects shared by several test files: meshes with the layouts users meet (mirrored UV
charts, seams, non-square atlases). Truths about them live with the tests that use them."""

from __future__ import annotations

from warpbump.geometry import procedural
from warpbump.geometry.mesh import Mesh


def mirrored_sphere(rings: int, segments: int) -> Mesh:
    """`procedural.uv_sphere` whose second half of longitudes (u > 0.5) is a mirrored chart of its
    own: u' = 1.5 − u, so the two charts tile [0, 1]² without overlapping and every texel of the
    right half is baked through a face with negative UV area (tangent sign w = −1)."""
    low = procedural.uv_sphere(1.0, rings, segments)
    uv = low.corner_uvs.copy()
    right = uv[:, :, 0].mean(axis=1) > 0.5
    uv[right, :, 0] = 1.5 - uv[right, :, 0]
    return low.replace(corner_uvs=uv, name="mirrored_sphere")


def rectangle(width: float, height: float, segments: int = 1) -> Mesh:
    """A width × height rectangle in z = 0 facing +z, UV the affine map of [0, 1]²: with a map of
    the same aspect ratio its texels are square in world units."""
    m = procedural.plane(1.0, segments)
    return m.replace(positions=m.positions * [width, height, 1.0])
