"""Tangent frames as Warp device functions, in the MikkTSpace shader/baker contract.

Spaces: every input and output vector here is in one common "world" space — object space for
bakers, world space for shaders, whatever space the mesh's normals and tangents are given in —
except ``n_ts``, the tangent-space normal (x along +u / the tangent, y along +v / the bitangent,
OpenGL green up, z out of the surface). Vectors are dimensionless directions.

Per-corner tangents are the (xyz, w) pairs of `warpbump.geometry.tangents` (unit xyz, w = ±1). The
MikkTSpace contract (``mikktspace.h``) is that the frame used per pixel is built from the
*unnormalised* barycentric interpolation of the corner normals and tangents, with the bitangent
reconstructed there, ``B = w · cross(N, T)``; the shader maps ``normalize(x·T + y·B + z·N)`` and
the baker applies the exact inverse of that map to the same three vectors. Doing anything else on
one side only (renormalising T or N, orthogonalising, per-vertex bitangents) breaks the round trip
and shows up as seams and shading error.

A frame is a `wp.mat33` whose rows are T, B, N (so ``frame[0]`` is T).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def interpolate_frame(
    n0: wp.vec3,
    n1: wp.vec3,
    n2: wp.vec3,
    t0: wp.vec4,
    t1: wp.vec4,
    t2: wp.vec4,
    b0: float,
    b1: float,
) -> wp.mat33:
    """The per-pixel MikkTSpace frame of a point inside a triangle.

    Args:
        n0, n1, n2: the corner normals (unit, world space).
        t0, t1, t2: the corner tangents: xyz unit tangent (world space), w = ±1 handedness.
        b0, b1: barycentric weights of corners 0 and 1, Warp's convention
            ``P = b0·v0 + b1·v1 + (1 − b0 − b1)·v2`` (as `wp.mesh_query_*` return u, v).

    Returns:
        mat33 with rows T, B, N: T and N are the plain, unnormalised interpolations of the
        corner tangents and normals; ``B = w · cross(N, T)`` with w = +1 where the interpolated
        w is ≥ 0, else −1 (glTF's "bitangent = cross(normal, tangent.xyz) · tangent.w").
    """
    b2 = 1.0 - b0 - b1
    n = n0 * b0 + n1 * b1 + n2 * b2
    t4 = t0 * b0 + t1 * b1 + t2 * b2
    t = wp.vec3(t4[0], t4[1], t4[2])
    w = 1.0
    if t4[3] < 0.0:
        w = -1.0
    b = wp.cross(n, t) * w
    return wp.matrix_from_rows(t, b, n)


@wp.func
def tangent_to_world(frame: wp.mat33, n_ts: wp.vec3) -> wp.vec3:
    """Tangent-space normal → unit world-space normal (``mikktspace.h``'s pixel-shader form).

    Args:
        frame: rows T, B, N from `interpolate_frame` (unnormalised, as they come).
        n_ts: tangent-space normal (x along T, y along B, z along N); need not be unit.

    Returns:
        ``normalize(n_ts.x·T + n_ts.y·B + n_ts.z·N)``; the zero vector if that sum is zero.
    """
    v = frame[0] * n_ts[0] + frame[1] * n_ts[1] + frame[2] * n_ts[2]
    return wp.normalize(v)


@wp.func
def corner_frame(
    normals: wp.array(dtype=wp.vec3), tangents: wp.array(dtype=wp.vec4), f: int, b0: float, b1: float
) -> wp.mat33:
    """`interpolate_frame` of face f's corners at barycentrics (b0, b1), from flattened
    per-corner arrays (corner 3f + k): rows T, B, N, unnormalised."""
    c = 3 * f
    return interpolate_frame(
        normals[c], normals[c + 1], normals[c + 2], tangents[c], tangents[c + 1], tangents[c + 2], b0, b1
    )


@wp.func
def world_to_tangent(frame: wp.mat33, n_ws: wp.vec3) -> wp.vec3:
    """World-space normal → unit tangent-space normal: the exact inverse of `tangent_to_world`.

    This is the baker ("sampler") side of ``mikktspace.h``: with the same unnormalised T, B, N,
    ``r0 = cross(B, N)``, ``r1 = cross(N, T)``, ``r2 = cross(T, B)`` are the rows of the inverse of
    the matrix with columns T, B, N scaled by its determinant ``dot(T, r0)``; its sign ``s`` keeps
    the result facing +z for mirrored (left-handed) frames.

    Args:
        frame: rows T, B, N from `interpolate_frame`.
        n_ws: world-space normal; need not be unit.

    Returns:
        ``normalize(s · (dot(n, r0), dot(n, r1), dot(n, r2)))`` with s = −1 if ``dot(T, r0) < 0``
        else 1; the zero vector for a zero input or a singular frame.
    """
    t = frame[0]
    b = frame[1]
    n = frame[2]
    r0 = wp.cross(b, n)
    r1 = wp.cross(n, t)
    r2 = wp.cross(t, b)
    s = 1.0
    if wp.dot(t, r0) < 0.0:
        s = -1.0
    return wp.normalize(wp.vec3(wp.dot(n_ws, r0), wp.dot(n_ws, r1), wp.dot(n_ws, r2)) * s)
