"""The truly displaced surface of a height map on a base mesh, as a fine triangle mesh.

This is the geometry every shading trick approximates: the shader's `ground_truth` mode ray
traces it with Warp's BVH. The base mesh is tessellated until every edge spans at most
1/`subdivision` texel of the height map and displaced once per welded position along the base's
smoothed normal (interpolated over each base face, as the bake measures heights) by
``scale · (h(uv) − mid_level)`` (h bilinear, the shader's own reconstruction, through
`warpbump.displacement.displace.displace`) — crack-free across UV seams and chart borders.

`displaced_micro_mesh_on_base` also says where every micro-mesh corner lies on the base mesh (its
base face and barycentrics there, `base_barycentrics`): with a tangent-space normal map the ground
truth decodes the map at each hit in the base mesh's MikkTSpace frame at that point, exactly as
the `normal` mode does, instead of shading with the micro-mesh's own vertex normals.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import numpy as np

from ..displacement.displace import displace
from ..geometry.mesh import Mesh
from ..geometry.tessellate import DEFAULT_MAX_FACES, tessellate
from ..types import MIN_UV_AREA, InputError

# `fitting_subdivision` estimates the micro-mesh from a tessellation this many times coarser
# along u and v (so with about 1/16 of the triangles), where the map is large enough for it
_TRIAL_COARSENING = 4

# fitted subdivisions by (base mesh digest, shape, subdivision, max_faces): a scene checks the fit
# before baking and the renderer again before building, each estimate 0.05–2.5 s
_FITTED: dict[tuple, int] = {}

# `base_barycentrics` works through this many faces at a time
_CHUNK_FACES = 1 << 20

MICRO_HOST_BYTES_PER_FACE = 750
"""Host memory a micro-mesh takes while it is built, per triangle: the peak resident memory
grew by 685–730 bytes a triangle building 0.26–7.0 M-triangle micro-meshes (planes and a UV
sphere at 128²–512², subdivision 2) for the CPU device on this project's 2-core machine, and by
684–718 for an H100 on its host (`scripts/micro_mesh_memory.py`)."""
MICRO_DEVICE_BYTES_PER_FACE = 200
"""What a CUDA device holds per micro-mesh triangle (points, indices, UVs, the base frames and
the BVH): its free memory fell by 182–192 bytes a triangle building 1.0–7.0 M-triangle
micro-meshes on an H100 (`scripts/micro_mesh_memory.py --device cuda:0`)."""


def micro_memory_estimate(faces: int, device_is_cuda: bool) -> tuple[int, int]:
    """(host bytes, device bytes) the ground truth's micro-mesh of `faces` triangles needs
    while it is built (`MICRO_HOST_BYTES_PER_FACE`, `MICRO_DEVICE_BYTES_PER_FACE`); on the CPU
    device the device's share is host memory too, and is in the first number."""
    host = faces * MICRO_HOST_BYTES_PER_FACE
    return host, faces * MICRO_DEVICE_BYTES_PER_FACE if device_is_cuda else 0


def check_micro_memory(faces: int, device) -> dict:
    """The memory estimate of a micro-mesh of `faces` triangles on Warp `device`, as
    ``{"faces", "host_bytes", "device_bytes", "host_available", "device_free"}``.

    Raises:
        InputError: before any allocation, when the estimate passes this machine's available
            memory or the CUDA device's free memory.
    """
    from ..runtime.device import available_host_memory

    host, dev_bytes = micro_memory_estimate(faces, device.is_cuda)
    available = available_host_memory()
    free = int(device.free_memory) if device.is_cuda else None
    advice = "bake at a smaller size, or render ground_truth with micro_subdivision = 1"
    if available is not None and host > available:
        raise InputError(
            f"ground truth: a {faces / 1e6:.1f} M-triangle micro-mesh needs about {host / 2**30:.1f} GiB "
            f"of memory and this machine has {available / 2**30:.1f} GiB available: {advice}"
        )
    if free is not None and dev_bytes > free:
        raise InputError(
            f"ground truth: a {faces / 1e6:.1f} M-triangle micro-mesh needs about {dev_bytes / 2**30:.1f} "
            f"GiB on {device.alias} and it has {free / 2**30:.1f} GiB free: {advice}"
        )
    return {
        "faces": faces,
        "host_bytes": host,
        "device_bytes": dev_bytes,
        "host_available": available,
        "device_free": free,
    }


def estimated_micro_faces(
    base: Mesh, shape: tuple[int, int], subdivision: int, limit: float | None = None
) -> int | None:
    """About how many triangles `displaced_micro_mesh` makes of `base` for an (H, W) = `shape`
    height map at `subdivision`, or None once that is surely over `limit`.

    From a trial tessellation `_TRIAL_COARSENING` = c times coarser along u and v (about 1/c² of
    the work; it stops early past limit/c²). A base face the trial splits into n triangles gets
    n·c² (once triangles are smaller than their base face, their number grows with the density
    squared: exact for power-of-two densities, within a few percent else); one the trial leaves
    whole gets 4^⌈log₂ L⌉ ≤ c², L its longest UV edge in texels at full density (an upper bound,
    up to about twice the truth for faces near a texel's size; exact for finer ones)."""
    rows, cols = shape
    density = np.array([cols * subdivision, rows * subdivision])
    c = _TRIAL_COARSENING if density.min() >= 64 * _TRIAL_COARSENING else 1
    coarse = tuple(int(d) for d in density // c)
    cap = 2**62 if limit is None else max(base.n_faces, int(limit // (c * c)) + 1)
    try:
        trial = tessellate(base, texel_density=coarse, max_levels=24, max_faces=cap)
    except InputError:
        if limit is None:
            raise
        return None
    children = np.bincount(trial.face_polygons, minlength=base.n_faces)
    uv = base.corner_uvs
    edges = (np.roll(uv, -1, axis=1) - uv) * density  # (F, 3, 2) in texels at full density
    longest = np.sqrt(np.einsum("fkc,fkc->fk", edges, edges).max(axis=1))
    whole = np.minimum(4.0 ** np.ceil(np.log2(np.maximum(longest, 1.0))), c * c)
    faces = int(np.where(children > 1, children * c * c, whole).sum())
    return None if limit is not None and faces > limit else faces


def fitting_subdivision(
    base: Mesh, shape: tuple[int, int], subdivision: int, max_faces: int = DEFAULT_MAX_FACES
) -> int:
    """The largest micro-mesh subdivision ≤ `subdivision` whose estimated triangle count
    (`estimated_micro_faces`, with 5 % to spare) fits `max_faces` for an (H, W) = `shape`
    height map on `base`. The ground truth uses it so that a large map costs resolution of the
    micro-mesh (reported) rather than the render.

    Raises InputError, before any large allocation, when even one vertex per texel does not
    fit."""
    if subdivision < 1:
        raise InputError("subdivision must be ≥ 1")
    base.require_uvs()
    key = (_digest(base), tuple(int(n) for n in shape), int(subdivision), max_faces)
    if key in _FITTED:
        return _FITTED[key]
    budget = 0.95 * max_faces
    for s in range(subdivision, 0, -1):
        if estimated_micro_faces(base, shape, s, limit=budget) is not None:
            if len(_FITTED) >= 32:
                _FITTED.clear()
            _FITTED[key] = s
            return s
    raise InputError(
        f"ground truth: a {shape[1]}×{shape[0]} height map on {base.name or 'this mesh'} needs more "
        f"than {max_faces / 1e6:.0f} M micro-mesh triangles even at one vertex per texel; render "
        "ground_truth with a smaller height map (bake at a smaller size)"
    )


def _digest(mesh: Mesh) -> bytes:
    """What the micro-mesh's size depends on: positions, faces and UVs (milliseconds to hash)."""
    h = hashlib.blake2b(digest_size=16)
    for a in (mesh.positions, mesh.faces, mesh.corner_uvs):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.digest()


def displaced_micro_mesh(
    base: Mesh,
    height: np.ndarray,
    scale: float,
    mid_level: float = 0.0,
    *,
    subdivision: int = 1,
    wrap: bool = True,
    device: str | None = None,
) -> Mesh:
    """The micro-mesh of `base` displaced by `height`.

    `base` is tessellated (`warpbump.geometry.tessellate`, conformal, seams and charts kept together) until
    every edge spans at most 1/`subdivision` texel of the height map, then displaced
    (`warpbump.displacement.displace`: once per welded position, along the base's smooth vertex normals
    interpolated over each base face — the bake's ray direction — by
    scale·(h − mid_level) with h bilinear). Because both steps are crack-free, so is the result —
    across UV seams and chart borders too.

    Args:
        base: mesh with UVs (the low mesh of a bake, or any base surface).
        height: (H, W) heights h ∈ [0, 1] (any real values work), row 0 at the top.
        scale, mid_level: displacement in mesh units.
        subdivision: micro-mesh vertices per texel along an edge (≥ 1).

    Returns:
        A `Mesh` with the tessellation's corner UVs and its own smooth corner normals; its
        ``face_polygons`` is the base face each micro face was tessellated from.
    """
    dense = _tessellation(base, height, subdivision)
    return _displaced(dense, height, scale, mid_level, wrap, device, base.name)


def displaced_micro_mesh_on_base(
    base: Mesh,
    height: np.ndarray,
    scale: float,
    mid_level: float = 0.0,
    *,
    subdivision: int = 1,
    wrap: bool = True,
    device: str | None = None,
    base_offset: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> tuple[Mesh, np.ndarray]:
    """`displaced_micro_mesh`, and where each of its corners lies on `base` before displacement.

    `base_offset(faces, barycentrics)` → heights: where given, `height` is measured from another
    surface than `base`'s faces (its smooth base, `warpbump.baking.smooth_base.base_offsets`),
    whose height above a face at those barycentrics this returns; each micro vertex then also
    moves by it.

    Returns:
        (micro-mesh, barycentrics): the micro-mesh as `displaced_micro_mesh` makes it, and
        (F, 3, 2) float64 (b0, b1) of each micro corner in the base face it came from (its
        ``face_polygons``), Warp's convention (`base_barycentrics`). Anything the base
        interpolates per corner (its normals and MikkTSpace tangents, say) interpolated with them
        is that attribute at the corner's base point; and since interpolation is linear, the
        micro-mesh's barycentrics of a hit applied to them give the hit's base point.
    """
    dense = _tessellation(base, height, subdivision)
    bary = base_barycentrics(base, dense)
    extra = None
    if base_offset is not None:
        faces = np.broadcast_to(dense.face_polygons[:, None], dense.faces.shape)
        extra = base_offset(faces, bary)
    micro = _displaced(dense, height, scale, mid_level, wrap, device, base.name, extra)
    return micro, bary


def base_barycentrics(base: Mesh, tessellation: Mesh) -> np.ndarray:
    """(F, 3, 2) float64 barycentrics (b0, b1; corner 2 gets 1 − b0 − b1) of every corner of
    `tessellation` (a `warpbump.geometry.tessellate.tessellate` of `base`, not displaced) in its
    source face of `base` (``tessellation.face_polygons``).

    The tessellation is affine in each source face, in UV and in space alike, so the corner's UV
    in the source face's UV triangle gives them — the base point whose UV the corner has, as the
    shader pairs them. Where the source face's UV triangle is degenerate (area ≤ `MIN_UV_AREA`)
    the corner's position in the source triangle gives them instead, and where that is degenerate
    too, the centroid. Clipped to the triangle (rounding) and summing to 1."""
    parent = tessellation.face_polygons
    if len(parent) and (parent.min() < 0 or parent.max() >= base.n_faces):
        raise InputError("base_barycentrics: the tessellation's face_polygons are not faces of base")
    base_uv, uv = base.require_uvs(), tessellation.require_uvs()
    out = np.empty((len(parent), 3, 2))
    for lo in range(0, len(parent), _CHUNK_FACES):  # bounded temporaries for 20 M faces
        f = slice(lo, lo + _CHUNK_FACES)
        tri_uv = np.asarray(base_uv[parent[f]], dtype=np.float64)  # (n, 3, 2) source UV triangles
        b0, b1 = _solve_2d(tri_uv, np.asarray(uv[f], dtype=np.float64))
        e0, e1 = tri_uv[:, 0] - tri_uv[:, 2], tri_uv[:, 1] - tri_uv[:, 2]
        flat_uv = np.abs(e0[:, 0] * e1[:, 1] - e0[:, 1] * e1[:, 0]) / 2 <= MIN_UV_AREA
        if flat_uv.any():
            faces = base.faces[parent[f][flat_uv]]
            b0[flat_uv], b1[flat_uv] = _solve_3d(
                base.positions[faces], tessellation.positions[tessellation.faces[f][flat_uv]]
            )
        b = np.stack([b0, b1, 1.0 - b0 - b1], axis=-1)
        b = np.clip(np.nan_to_num(b, nan=1.0 / 3.0), 0.0, 1.0)
        out[f] = (b / b.sum(axis=-1, keepdims=True))[..., :2]
    return out


def _solve_2d(tri: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b0, b1) (F, 3) of the points q (F, 3, 2) in the triangles tri (F, 3, 2): q − t2 =
    b0·(t0 − t2) + b1·(t1 − t2); NaN for a degenerate triangle."""
    e0, e1 = (tri[:, 0] - tri[:, 2])[:, None], (tri[:, 1] - tri[:, 2])[:, None]
    d = q - tri[:, 2][:, None]
    det = e0[..., 0] * e1[..., 1] - e0[..., 1] * e1[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        b0 = (d[..., 0] * e1[..., 1] - d[..., 1] * e1[..., 0]) / det
        b1 = (e0[..., 0] * d[..., 1] - e0[..., 1] * d[..., 0]) / det
    return b0, b1


def _solve_3d(tri: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`_solve_2d` for points q (F, 3, 3) in space: least squares in the triangle's plane; NaN
    where the triangle has no area."""
    e0, e1 = (tri[:, 0] - tri[:, 2])[:, None], (tri[:, 1] - tri[:, 2])[:, None]
    d = q - tri[:, 2][:, None]
    g00, g01, g11 = (e0 * e0).sum(-1), (e0 * e1).sum(-1), (e1 * e1).sum(-1)
    r0, r1 = (e0 * d).sum(-1), (e1 * d).sum(-1)
    det = g00 * g11 - g01 * g01
    det = np.where(det > 1e-24 * np.maximum(g00 * g11, np.finfo(float).tiny), det, np.nan)
    return (r0 * g11 - r1 * g01) / det, (g00 * r1 - g01 * r0) / det


def _tessellation(base: Mesh, height: np.ndarray, subdivision: int) -> Mesh:
    """`base` tessellated for the micro-mesh of an (H, W) `height` map, not yet displaced, with
    the base's smooth corner normals interpolated over each base face (the displacement
    directions)."""
    h = np.asarray(height)
    if h.ndim != 2:
        raise InputError(f"height map must be 2-D, got shape {h.shape}")
    if subdivision < 1:
        raise InputError("subdivision must be ≥ 1")
    base.require_uvs()
    rows, cols = h.shape
    # Displace along the base's smooth normals interpolated over each base face — the direction
    # the bake measures heights along (CONVENTIONS.md, "height") and the shader's smoothed normal.
    # The tessellation's own vertex normals would be piecewise flat: constant inside a base face and
    # averaged only on its edges, so the rows of micro-vertices either side of a base edge would move
    # along directions a crease angle apart, squashing or folding the micro-triangles there (bright
    # and dark pixels along the base's edges in the ground truth).
    smooth = base.replace(corner_normals=base.smooth_corner_normals())
    return tessellate(smooth, texel_density=(cols * subdivision, rows * subdivision), max_levels=24)


def _displaced(dense: Mesh, height, scale, mid_level, wrap, device, name, extra=None) -> Mesh:
    result = displace(
        dense,
        np.asarray(height, dtype=np.float64).astype(np.float32),
        scale=scale,
        mid_level=mid_level,
        wrap=wrap,
        keep_hard_edges=False,
        directions=dense.corner_normals,
        extra=extra,
        device=device,
    )
    micro = result.mesh
    micro.name = f"{name}_displaced"
    return micro
