"""Procedural meshes with UVs and normals: test subjects, demo scenes and benchmark inputs.

Every generator returns a `Mesh` whose UVs lie in [0, 1]² (OBJ convention, v up) and whose
corner normals are the analytic ones of the ideal surface.
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh
from .types import InputError


def plane(size: float = 1.0, segments: int = 1, *, mirrored_u: bool = False) -> Mesh:
    """A square of side `size` in the z = 0 plane, centred at the origin, facing +z.

    UV is the affine map u = x/size + 0.5, v = y/size + 0.5. With `mirrored_u` the right half
    (x > 0) reuses the left half's texture mirrored, u = 0.5 − x/size, the classic mirrored-UV
    layout of symmetric models (its triangles have negative UV area).
    """
    if segments < 1 or (mirrored_u and segments % 2):
        raise InputError("plane segments must be ≥ 1 (and even when mirrored)")
    t = np.linspace(0.0, 1.0, segments + 1)
    gx, gy = np.meshgrid(t, t, indexing="xy")
    pos = np.stack([(gx - 0.5) * size, (gy - 0.5) * size, np.zeros_like(gx)], axis=-1).reshape(-1, 3)
    idx = np.arange((segments + 1) ** 2).reshape(segments + 1, segments + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    u = pos[:, 0] / size + 0.5
    if mirrored_u:
        u = np.where(pos[:, 0] > 0, 0.5 - pos[:, 0] / size, u)
    uv = np.stack([u, pos[:, 1] / size + 0.5], axis=-1)
    normals = np.broadcast_to([0.0, 0.0, 1.0], (len(faces), 3, 3))
    return Mesh(pos, faces, uv[faces], normals, name="mirrored_plane" if mirrored_u else "plane")


def uv_sphere(radius: float = 1.0, rings: int = 16, segments: int = 32) -> Mesh:
    """A latitude/longitude sphere centred at the origin, with a UV seam and two poles.

    u = longitude / 2π (seam at u = 0 ≡ 1: one position, two UVs), v = 1 − colatitude / π (north
    pole, +z, at v = 1). Each pole is one vertex shared by a fan of triangles whose pole corner has
    u at the middle of its segment.
    """
    if rings < 2 or segments < 3:
        raise InputError("a UV sphere needs rings ≥ 2 and segments ≥ 3")
    theta = np.arange(1, rings) * np.pi / rings  # colatitudes of the inner rings
    phi = np.arange(segments) * 2.0 * np.pi / segments
    ring = np.stack(
        [
            np.outer(np.sin(theta), np.cos(phi)),
            np.outer(np.sin(theta), np.sin(phi)),
            np.repeat(np.cos(theta)[:, None], segments, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    pos = np.concatenate([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], ring]) * radius
    north, south = 0, 1

    def vid(i: int, j: np.ndarray) -> np.ndarray:  # ring i in 1..rings-1, any j (wraps)
        return 2 + (i - 1) * segments + (j % segments)

    j = np.arange(segments)
    faces, uvs = [], []
    # caps: the pole corner's u sits in the middle of its segment
    faces.append(np.stack([np.full(segments, north), vid(1, j), vid(1, j + 1)], 1))
    uvs.append(
        np.stack(
            [
                np.stack([(j + 0.5) / segments, np.ones(segments)], 1),
                np.stack([j / segments, np.full(segments, 1 - 1 / rings)], 1),
                np.stack([(j + 1) / segments, np.full(segments, 1 - 1 / rings)], 1),
            ],
            1,
        )
    )
    for i in range(1, rings - 1):
        v0, v1 = 1 - i / rings, 1 - (i + 1) / rings
        a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
        ua, ub = j / segments, (j + 1) / segments
        faces.append(np.stack([a, b, c], 1))
        uvs.append(
            np.stack(
                [
                    np.stack([ua, np.full(segments, v0)], 1),
                    np.stack([ua, np.full(segments, v1)], 1),
                    np.stack([ub, np.full(segments, v1)], 1),
                ],
                1,
            )
        )
        faces.append(np.stack([a, c, d], 1))
        uvs.append(
            np.stack(
                [
                    np.stack([ua, np.full(segments, v0)], 1),
                    np.stack([ub, np.full(segments, v1)], 1),
                    np.stack([ub, np.full(segments, v0)], 1),
                ],
                1,
            )
        )
    v1 = 1 - (rings - 1) / rings  # bit-identical to the last band's lower v
    faces.append(np.stack([np.full(segments, south), vid(rings - 1, j + 1), vid(rings - 1, j)], 1))
    uvs.append(
        np.stack(
            [
                np.stack([(j + 0.5) / segments, np.zeros(segments)], 1),
                np.stack([(j + 1) / segments, np.full(segments, v1)], 1),
                np.stack([j / segments, np.full(segments, v1)], 1),
            ],
            1,
        )
    )
    faces = np.concatenate(faces)
    normals = pos[faces] / radius
    return Mesh(pos, faces, np.concatenate(uvs), normals, name="uv_sphere")


def box(size: float = 1.0) -> Mesh:
    """An axis-aligned cube of side `size` centred at the origin with hard edges: each of the six
    faces has its own flat normal and its own UV chart, laid out in a 3×2 grid of the unit square
    with a gap between charts."""
    faces, uvs, normals, pos = [], [], [], []
    cell = 1.0 / 3.0
    margin = 0.02
    axes = [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]
    for k, (axis, sign) in enumerate(axes):
        n = np.zeros(3)
        n[axis] = sign
        # in-plane axes (t, b) with t × b = n, so the quad is counter-clockwise seen from outside
        t = np.roll(n, 1) if sign > 0 else -np.roll(n, 1)
        t = np.abs(t) * (1 if sign > 0 else -1)
        b = np.cross(n, t)
        corners = [n - t - b, n + t - b, n + t + b, n - t + b]
        base = len(pos)
        pos += [c * size / 2 for c in corners]
        col, row = k % 3, k // 3
        u0, v0 = col * cell + margin, row * 0.5 + margin
        du, dv = cell - 2 * margin, 0.5 - 2 * margin
        quad_uv = np.array([[u0, v0], [u0 + du, v0], [u0 + du, v0 + dv], [u0, v0 + dv]])
        for tri in ((0, 1, 2), (0, 2, 3)):
            faces.append([base + i for i in tri])
            uvs.append(quad_uv[list(tri)])
            normals.append([n, n, n])
    from .mesh import weld_positions

    welded, inverse = weld_positions(np.array(pos))
    return Mesh(welded, inverse[np.array(faces)], np.array(uvs), np.array(normals, dtype=float), name="box")


def bumpy_sphere(
    rings: int = 128, segments: int = 256, *, amplitude: float = 0.03, frequency: int = 5
) -> Mesh:
    """A unit sphere with smooth bumps: radius r(x̂) = 1 + amplitude·sin(f·x)·cos(f·y)·sin(f·z) on the
    unit direction x̂ = (x, y, z), tessellated as a `uv_sphere` (2·rings·segments − 2·segments
    triangles), with the analytic surface normal at every corner (see `bumpy_sphere_normal`).
    The high-poly test subject and benchmark input: ``bumpy_sphere(512, 1024)`` has ~1M triangles.
    """
    base = uv_sphere(1.0, rings, segments)
    r, _, unit = _bump_radius(base.positions, amplitude, frequency)
    pos = unit * r[:, None]
    normals = bumpy_sphere_normal(pos, amplitude=amplitude, frequency=frequency)
    return Mesh(pos, base.faces, base.corner_uvs, normals[base.faces], name="bumpy_sphere")


def bumpy_sphere_normal(points: np.ndarray, *, amplitude: float = 0.03, frequency: int = 5) -> np.ndarray:
    """Analytic unit normal (..., 3) of `bumpy_sphere`'s surface at the point in the direction of
    each of `points` (..., 3): the gradient of F(x) = |x| − r(x/|x|) on the surface."""
    r, grad, unit = _bump_radius(points, amplitude, frequency)
    tangential = grad - np.einsum("...i,...i->...", grad, unit)[..., None] * unit
    n = unit - tangential / r[..., None]
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _bump_radius(points, amplitude, frequency):
    """Radius, its gradient (as a function on R³, evaluated at the unit direction) and the unit
    direction of each point."""
    p = np.asarray(points, dtype=np.float64)
    p = p / np.linalg.norm(p, axis=-1, keepdims=True)
    f = frequency
    sx, cx = np.sin(f * p[..., 0]), np.cos(f * p[..., 0])
    sy, cy = np.sin(f * p[..., 1]), np.cos(f * p[..., 1])
    sz, cz = np.sin(f * p[..., 2]), np.cos(f * p[..., 2])
    r = 1.0 + amplitude * sx * cy * sz
    grad = amplitude * f * np.stack([cx * cy * sz, -sx * sy * sz, sx * cy * cz], axis=-1)
    return r, grad, p
