"""Test subjects shared by several test files: meshes with the layouts users meet (mirrored UV
charts, seams, non-square atlases). Truths about them live with the tests that use them."""

from __future__ import annotations

import numpy as np

from warpbump.config import Camera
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


def hit_points(cam: Camera, depth: np.ndarray) -> np.ndarray:
    """(H, W, 3) world points at `depth` (an `Image.depth`) along each pixel-centre ray of a
    one-sample perspective look-at camera (forward = target − eye, right = forward × up, the
    vertical field of view `fov`): where each pixel's shading happened."""
    eye, target, up = (np.array(v, float) for v in (cam.position, cam.target, cam.up))
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    half = np.tan(np.radians(cam.fov) / 2)
    ys, xs = np.mgrid[0 : cam.height, 0 : cam.width] + 0.5
    sx = (2 * xs / cam.width - 1) * half * cam.width / cam.height
    sy = (1 - 2 * ys / cam.height) * half
    d = fwd + sx[..., None] * right + sy[..., None] * true_up
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return eye + d * np.where(np.isfinite(depth), depth, 0)[..., None]
