"""True (vertex) displacement of a `Mesh` by a height map or a tangent-space vector map.

Crack-free rules (research: selfintersect.md §3.2), all per *welded position* (bit-identical
positions merged, `weld_positions`), so every corner of a position moves identically:

* **direction**: the angle-weighted smooth normal of the welded position (`Mesh.vertex_normals`),
  ignoring the file's corner normals, so hard edges do not open (RenderMan's
  ``smoothdisplacement``); at the base's own vertices this is also the normal along which warpbump
  bakes heights (CONVENTIONS.md, "height"). Alternatively, explicit per-corner ``directions``
  (summed per welded position): `microsurface.displaced_micro_mesh` passes the base's smooth
  normals interpolated over a tessellation, which follow the bake between the base's vertices;
* **one value per position**: the map is sampled once per distinct (position, UV) pair — the UV
  copies of a seam vertex — and the copies' samples are *averaged* with equal weight (not per
  corner, so a copy touched by many triangles does not outweigh the other side of the seam);
* **normal mode**: offset = scale·(h − mid_level)·N, h bilinear (`bilinear`, the
  project's texel convention; ``wrap`` or clamp at the borders);
* **vector mode**: the map's three channels are a tangent-space vector, *raw values* (a signed
  float EXR), offset = scale·((r − m)·T + (g − m)·B + (b − m)·N) with m = mid_level (Blender's
  Vector Displacement convention: mid_level 0 for signed maps; for an 8-bit map encoded as
  ``rgb = 0.5·v + 0.5`` pass mid_level=0.5 and twice the scale). The frame is MikkTSpace
  (`compute_tangents`) built on the smooth normals: T per corner, B = w·N × T, N the smooth normal
  of the position — channel order R = T, G = B, B = N (Mudbox/ZBrush/Maya "tangent" space; note
  that Cycles' tangent space is R = T, G = N, B = B). The object-space offsets of the seam copies
  are averaged as above, so a flat vector (m, m, m + z) equals normal mode with h − m = z.

The displaced mesh keeps the base's faces, corner UVs and ``face_polygons``; its corner normals
are recomputed from the displaced geometry (angle-weighted). With ``keep_hard_edges`` (default)
they are recomputed per *smoothing group*: the corners around a position that the base mesh
joins through edges whose corner normals agree at that position (within `SMOOTH_NORMAL_COS`)
share one normal, so a hard edge of the base stays hard and a UV seam stays smooth; a base
without normals (or ``keep_hard_edges=False``) gets smooth normals everywhere.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from ..geometry.mesh import Mesh, angle_weighted_corner_terms, unit_vertex_sums, weld_positions
from ..types import InputError

__all__ = ["MODES", "SMOOTH_NORMAL_COS", "DisplacedMesh", "displace"]

MODES = ("normal", "vector")

SMOOTH_NORMAL_COS = 1.0 - 1e-6
"""Two corner normals of the base at one position belong to one smoothing group when their cosine
is at least this (≈ 0.08°): identical normals up to float32 rounding."""


def bilinear(image: np.ndarray, uv: np.ndarray, wrap: bool) -> np.ndarray:
    """NumPy float64 twin of `kernels.sampling.sample_bilinear`: image (H, W[, C]) at uv (..., 2)."""
    img = np.asarray(image, dtype=np.float64)
    rows, cols = img.shape[:2]
    x = uv[..., 0] * cols - 0.5
    y = (1.0 - uv[..., 1]) * rows - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    tx, ty = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    if wrap:
        xs, ys = [x0 % cols, (x0 + 1) % cols], [y0 % rows, (y0 + 1) % rows]
    else:
        xs = [np.clip(x0, 0, cols - 1), np.clip(x0 + 1, 0, cols - 1)]
        ys = [np.clip(y0, 0, rows - 1), np.clip(y0 + 1, 0, rows - 1)]
    if img.ndim == 3:
        tx, ty = tx[..., None], ty[..., None]
    top = img[ys[0], xs[0]] * (1 - tx) + img[ys[0], xs[1]] * tx
    bottom = img[ys[1], xs[0]] * (1 - tx) + img[ys[1], xs[1]] * tx
    return top * (1 - ty) + bottom * ty


@dataclass(eq=False)
class DisplacedMesh:
    """The result of `displace`.

    Attributes:
        mesh: the displaced mesh (same faces, UVs and face_polygons as `base`, recomputed normals).
        base: the undisplaced mesh, positions welded (``mesh.positions[i]`` moved from
            ``base.positions[i]``).
        displacement: (V,) signed distance each welded vertex moved along its smooth normal (in
            vector mode, the normal component of its offset).
        scale, mid_level, mode: the settings used.
        offsets: (V, 3) object-space offset of each welded vertex (mesh − base positions).
        normals: (V, 3) the smooth displacement directions of the base (zero for unused vertices).
    """

    mesh: Mesh
    base: Mesh
    displacement: np.ndarray
    scale: float
    mid_level: float
    mode: str = "normal"
    offsets: np.ndarray | None = None
    normals: np.ndarray | None = None

    @property
    def max_displacement(self) -> float:
        """Largest distance any vertex moved (bound padding for BVH/ray queries)."""
        if self.offsets is None:
            return float(np.abs(self.displacement).max(initial=0.0))
        return float(np.linalg.norm(self.offsets, axis=1).max(initial=0.0))


def displace(
    mesh: Mesh,
    height: np.ndarray,
    *,
    scale: float,
    mid_level: float = 0.0,
    mode: str = "normal",
    wrap: bool = True,
    keep_hard_edges: bool = True,
    directions: np.ndarray | None = None,
    extra: np.ndarray | None = None,
    device=None,
) -> DisplacedMesh:
    """Move every welded vertex of `mesh` by the map `height` (rules in the module docstring).

    Args:
        mesh: a mesh with UVs (tessellate it first: only vertices move, see `tessellate`).
        height: (H, W) heights (normal mode; (H, W, 1) is accepted) or (H, W, 3|4) tangent-space
            vectors (vector mode; a 4th channel is ignored), row 0 at the top.
        scale: mesh units per unit of (value − mid_level); may be negative.
        mid_level: the map value meaning "no displacement".
        mode: "normal" or "vector".
        wrap: wrap the map at its borders (tiling), else clamp to the edge texels.
        keep_hard_edges: recompute normals per smoothing group of the base (see module docstring);
            False: smooth everywhere.
        directions: optional (F, 3, 3) per-corner displacement directions replacing the
            angle-weighted vertex normals, summed per welded position and normalised (so every
            corner of a position still moves identically). `microsurface.displaced_micro_mesh`
            passes the base's smooth normals interpolated by `tessellate` — the direction the
            bake measured heights along, which, unlike the tessellation's own vertex normals, does
            not jump at the base's edges.
        extra: optional (F, 3) per-corner displacement in mesh units added to the map's (normal
            mode), averaged per welded position like the map's samples: the height of the base
            the map is measured from, where that is not the mesh itself (the ground truth over
            the low mesh's smooth base, `warpbump.baking.smooth_base`).
        device: optional Warp device name, validated only; sampling runs in NumPy float64
            (`bilinear`, the twin of `kernels.sampling.sample_bilinear`).

    Raises:
        InputError: no UVs, a map of the wrong shape or with NaN/inf, a non-finite scale or
            mid_level, an unknown mode or device.
    """
    if not isinstance(mesh, Mesh):
        raise InputError(f"displace needs a Mesh, got {type(mesh).__name__}")
    uvs = mesh.require_uvs()
    scale = _finite(scale, "scale")
    mid_level = _finite(mid_level, "mid_level")
    if mode not in MODES:
        raise InputError(f"unknown displacement mode {mode!r}; choose one of: {', '.join(MODES)}")
    if not isinstance(wrap, (bool, np.bool_)):
        raise InputError(f"wrap must be True or False, got {wrap!r}")
    if device is not None:
        from ..runtime.device import resolve_device

        resolve_device(device)
    image = _check_map(height, mode)

    positions, inverse = weld_positions(mesh.positions)
    if len(positions) == mesh.n_vertices and np.array_equal(inverse, np.arange(len(inverse))):
        base = mesh
    else:
        base = mesh.replace(positions=positions, faces=inverse[mesh.faces])
    n_vertices = base.n_vertices
    if directions is None:
        normals = _vertex_normals(base)  # (V, 3) angle-weighted, ignoring hard edges
    else:
        normals = _directions_per_position(directions, base.faces, n_vertices)

    # one sample per distinct (position, uv) copy; copies averaged with equal weight per position
    corner_vertex = base.faces.reshape(-1)
    copy_of_corner, copy_first = _unique_copies(corner_vertex, uvs.reshape(-1, 2))
    copy_vertex = corner_vertex[copy_first]
    copy_uv = uvs.reshape(-1, 2)[copy_first]
    n_copies = np.bincount(copy_vertex, minlength=n_vertices).astype(np.float64)
    used = n_copies > 0

    if mode == "normal":
        h = bilinear(image, copy_uv, bool(wrap))
        mean_h = np.bincount(copy_vertex, weights=h, minlength=n_vertices)
        mean_h = np.divide(mean_h, n_copies, out=np.zeros(n_vertices), where=used)
        displacement = np.where(used, scale * (mean_h - mid_level), 0.0)
        if extra is not None:
            e = np.asarray(extra, dtype=np.float64)
            if e.shape != base.faces.shape or not np.isfinite(e).all():
                raise InputError(f"extra must be finite with shape {base.faces.shape}, got {e.shape}")
            mean_e = np.bincount(corner_vertex, weights=e.reshape(-1), minlength=n_vertices)
            counts = np.bincount(corner_vertex, minlength=n_vertices)
            displacement = displacement + np.divide(
                mean_e, counts, out=np.zeros(n_vertices), where=counts > 0
            )
        offsets = normals * displacement[:, None]
    else:
        if extra is not None:
            raise InputError("extra displacement applies to normal mode only")
        offsets = _vector_offsets(base, normals, image, scale, mid_level, bool(wrap))
        offsets = _mean_per_copy_then_vertex(offsets, copy_of_corner, copy_vertex, n_copies, used)
        displacement = np.einsum("ij,ij->i", offsets, normals)

    moved = base.positions + offsets
    displaced = Mesh(
        moved,
        base.faces,
        base.corner_uvs,
        None,
        base.face_polygons,
        name=f"{base.name}_displaced",
        metadata=dict(base.metadata),
    )
    if keep_hard_edges and base.corner_normals is not None:
        corner_normals = _group_normals(displaced, _smoothing_groups(base))
    else:
        corner_normals = _vertex_normals(displaced)[displaced.faces]
    displaced = displaced.replace(corner_normals=corner_normals)
    displaced.metadata["displacement"] = {
        "mode": mode,
        "scale": scale,
        "mid_level": mid_level,
        "wrap": bool(wrap),
        "map_shape": list(image.shape),
        "max_displacement": float(np.linalg.norm(offsets, axis=1).max(initial=0.0)),
    }
    return DisplacedMesh(
        mesh=displaced,
        base=base,
        displacement=displacement,
        scale=scale,
        mid_level=mid_level,
        mode=mode,
        offsets=offsets,
        normals=normals,
    )


# ------------------------------------------------------------------------------------ internals
def _directions_per_position(directions, faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(V, 3) unit sums of per-corner (F, 3, 3) directions per welded vertex (zero if unused)."""
    d = np.asarray(directions, dtype=np.float64)
    if d.shape != (*faces.shape, 3) or not np.isfinite(d).all():
        raise InputError(f"directions must be finite with shape {(*faces.shape, 3)}, got {d.shape}")
    return unit_vertex_sums(d, faces, n_vertices)


def _finite(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise InputError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def _check_map(height, mode: str) -> np.ndarray:
    try:
        image = np.asarray(height, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"the displacement map must be a numeric array: {exc}") from None
    if image.ndim == 3 and mode == "normal" and image.shape[2] == 1:
        image = image[..., 0]
    if mode == "normal" and image.ndim != 2:
        raise InputError(
            f"a height map must have shape (H, W), got {image.shape}; "
            "for a 3-channel vector displacement map use mode='vector'"
        )
    if mode == "vector":
        if image.ndim != 3 or image.shape[2] not in (3, 4):
            raise InputError(f"a vector displacement map must have shape (H, W, 3), got {image.shape}")
        image = image[..., :3]
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise InputError(f"the displacement map is empty: shape {image.shape}")
    if not np.isfinite(image).all():
        raise InputError("the displacement map has NaN or infinite values")
    return image


def _unique_copies(vertex: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group corners by (vertex, uv bits). Returns (copy id per corner, first corner of each copy)."""
    bits = (uv + 0.0).view(np.int64)  # +0.0: -0.0 and 0.0 are one UV
    corners = np.arange(len(vertex))
    # Most positions have one UV (all but those on seams): each such position's first corner
    # starts its only copy, and only the corners of positions with several UVs are sorted — a
    # lexsort of every corner took 12 s for a 7 M-triangle micro-mesh.
    first = np.full(int(vertex.max(initial=-1)) + 1, len(vertex), dtype=np.int64)
    np.minimum.at(first, vertex, corners)
    own = first[vertex]
    differs = (bits[:, 0] != bits[own, 0]) | (bits[:, 1] != bits[own, 1])
    # all corners of a position with several UVs are sorted (not only those differing from its
    # first): its copies then come in (uv bits) order, as from a full sort, and the per-position
    # sums over copies (bincount, in copy order) round as before
    mixed = np.zeros(len(first), dtype=bool)
    mixed[vertex[differs]] = True
    single = np.flatnonzero((first < len(vertex)) & ~mixed)
    copy = np.empty(len(vertex), dtype=np.int64)
    copy_of_position = np.zeros(len(first), dtype=np.int64)
    copy_of_position[single] = np.arange(len(single))
    plain = ~mixed[vertex]
    copy[plain] = copy_of_position[vertex[plain]]
    if not differs.any():
        return copy, first[single]
    seam = np.flatnonzero(~plain)
    order = seam[np.lexsort((bits[seam, 1], bits[seam, 0], vertex[seam]))]
    v, b = vertex[order], bits[order]
    new = np.ones(len(order), dtype=bool)
    new[1:] = (v[1:] != v[:-1]) | (b[1:, 0] != b[:-1, 0]) | (b[1:, 1] != b[:-1, 1])
    copy[order] = len(single) + np.cumsum(new) - 1
    return copy, np.concatenate([first[single], order[new]])


def _vector_offsets(base, normals, image, scale, mid_level, wrap) -> np.ndarray:
    """(F·3, 3) object-space offset per corner from the tangent-space vector map."""
    from ..geometry.tangents import compute_tangents

    smooth = base.replace(corner_normals=normals[base.faces])
    tangents = compute_tangents(smooth).reshape(-1, 4).astype(np.float64)
    n = normals[base.faces.reshape(-1)]
    t = tangents[:, :3]
    b = np.where(tangents[:, 3:] >= 0.0, 1.0, -1.0) * np.cross(n, t)
    vec = bilinear(image, base.corner_uvs.reshape(-1, 2), wrap) - mid_level  # (F·3, 3)
    return scale * (vec[:, :1] * t + vec[:, 1:2] * b + vec[:, 2:3] * n)


def _mean_per_copy_then_vertex(values, copy_of_corner, copy_vertex, n_copies, used) -> np.ndarray:
    n_copy = len(copy_vertex)
    corners_per_copy = np.bincount(copy_of_corner, minlength=n_copy).astype(np.float64)
    out = np.zeros((len(n_copies), values.shape[1]))
    for c in range(values.shape[1]):
        per_copy = np.bincount(copy_of_corner, weights=values[:, c], minlength=n_copy) / corners_per_copy
        out[:, c] = np.bincount(copy_vertex, weights=per_copy, minlength=len(n_copies))
    return np.divide(out, n_copies[:, None], out=np.zeros_like(out), where=used[:, None])


def _smoothing_groups(base: Mesh) -> np.ndarray:
    """(F·3,) smoothing-group label per corner: the corners around a position joined through
    shared edges whose base corner normals agree at that position."""
    faces = base.faces
    n_corners = faces.size
    vertex = faces.reshape(-1)
    n = base.corner_normals.reshape(-1, 3)
    # fast path: a position whose corner normals all agree with its first corner's is one group
    first_corner = np.full(base.n_vertices, n_corners, dtype=np.int64)
    np.minimum.at(first_corner, vertex, np.arange(n_corners))
    agree = np.einsum("ij,ij->i", n, n[first_corner[vertex]]) >= SMOOTH_NORMAL_COS
    mixed = np.zeros(base.n_vertices, dtype=bool)  # positions with a corner that disagrees
    mixed[vertex[~agree]] = True
    labels = first_corner[vertex]
    if not mixed.any():
        return labels
    # the rest: connected corners through shared edges, per end, where the normals agree
    corner = np.arange(n_corners).reshape(-1, 3)
    a, b = faces, np.roll(faces, -1, axis=1)  # face edge k: corner k → corner k+1
    ca, cb = corner.reshape(-1), np.roll(corner, -1, axis=1).reshape(-1)
    a, b = a.reshape(-1), b.reshape(-1)
    keep = mixed[a] | mixed[b]
    ca, cb, a, b = ca[keep], cb[keep], a[keep], b[keep]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.argsort(lo * np.int64(base.n_vertices) + hi, kind="stable")
    lo, hi, ca, cb, a = lo[order], hi[order], ca[order], cb[order], a[order]
    # pair every face edge with the first face edge of its run (same unordered edge)
    run_start = np.ones(len(lo), dtype=bool)
    run_start[1:] = (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
    first = np.maximum.accumulate(np.where(run_start, np.arange(len(lo)), 0))
    other = np.flatnonzero(~run_start)
    f = first[other]
    same_dir = a[other] == a[f]  # corners of `other` at the first edge's ends a[f] and b[f]
    i = np.concatenate([ca[f], cb[f]])
    j = np.concatenate([np.where(same_dir, ca[other], cb[other]), np.where(same_dir, cb[other], ca[other])])
    ok = mixed[vertex[i]] & (np.einsum("ij,ij->i", n[i], n[j]) >= SMOOTH_NORMAL_COS)
    i, j = i[ok], j[ok]
    labels = np.where(mixed[vertex], np.arange(n_corners), labels)
    while True:  # min-label propagation with pointer jumping; fans are small, this is quick
        m = np.minimum(labels[i], labels[j])
        new = labels.copy()
        np.minimum.at(new, i, m)
        np.minimum.at(new, j, m)
        new = new[new]
        if np.array_equal(new, labels):
            return labels
        labels = new


def _group_normals(mesh: Mesh, labels: np.ndarray) -> np.ndarray:
    """(F, 3, 3) angle-weighted normals of `mesh` summed per smoothing group."""
    weights = _angle_weighted_corners(mesh).reshape(-1, 3)
    sums = np.stack([np.bincount(labels, weights=weights[:, c], minlength=len(labels)) for c in range(3)], 1)
    return sums[labels].reshape(-1, 3, 3)


def _angle_weighted_corners(mesh: Mesh) -> np.ndarray:
    """(F, 3, 3) corner angle × unit face normal (the terms of `Mesh.vertex_normals`)."""
    return angle_weighted_corner_terms(mesh.positions, mesh.faces)


def _vertex_normals(mesh: Mesh) -> np.ndarray:
    """(V, 3) angle-weighted smooth normals per welded position (`Mesh.vertex_normals`)."""
    return mesh.vertex_normals()
