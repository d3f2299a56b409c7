"""Per-corner tangent frames: MikkTSpace (the default) and the classic averaged T/B/N.

Both constructions return an (F, 3, 4) float32 array: for each face corner the unit tangent
xyz (object space, along +u of the texture) and the handedness sign w = ±1, so that the
bitangent (along +v) is ``B = w · cross(N, T)`` — the glTF ``TANGENT`` layout. Shaders and
bakers rebuild B that way per pixel from the interpolated N and T (`bitangents`, and the Warp
versions in `warpbump.kernels.frames`).

`mikktspace_tangents` is a port of Morten S. Mikkelsen's reference ``mikktspace.c``
(``genTangSpaceDefault``, zlib licence, Copyright (C) 2011 by Morten S. Mikkelsen; this is an
altered re-implementation in NumPy, not the original source). It follows the reference step by
step, in float32 where the reference computes in float, including the parts of the reference
whose *order* decides results (the welding representative, its edge sort, the traversal that
gives zero-UV-area triangles their orientation), so that it agrees with the C code to float
rounding and bit for bit on signs. Where the reference would hand back a tangent that is not a
unit vector orthogonal to the normal (unreached corners keep its placeholder (1, 0, 0); groups
whose tangents cancel give 0) we substitute a perpendicular of the normal; see
`mikktspace_tangents`.
"""

from __future__ import annotations

import numpy as np

from ..types import MIN_UV_AREA, InputError, TangentBasis
from .mesh import Mesh

__all__ = [
    "averaged_tbn_tangents",
    "bitangents",
    "compute_tangents",
    "file_tangent_disagreement",
    "mikktspace_tangents",
    "resolved_basis",
    "tangent_frame_problems",
]

_F32 = np.float32
_FLT_MIN = np.finfo(np.float32).tiny  # C's FLT_MIN: the smallest normal float
# The reference seeds its (deterministic) randomised quicksorts with this constant.
_SORT_SEED = 39871946
# The reference hashes corners into this many cells along the longest bounding-box axis.
_GRID_CELLS = 2048


# ================================================================================== public API
def compute_tangents(mesh: Mesh, basis: TangentBasis | str = TangentBasis.AUTO) -> np.ndarray:
    """Per-corner tangents (F, 3, 4) float32 (unit xyz, sign w = ±1) in the chosen basis.

    Args:
        mesh: a triangle mesh with UVs; its `Mesh.shading_normals` are the frame normals.
        basis: ``"auto"`` (default: the file's tangents when the mesh has them, else
            MikkTSpace), ``"file"``, ``"mikktspace"`` (what Blender, Substance, xNormal, Unreal
            and glTF compute) or ``"averaged_tbn"`` (`averaged_tbn_tangents`).

    Raises:
        InputError: the mesh has no UVs, `basis` names no known construction, or it is
            ``"file"`` and the mesh carries no tangents.
    """
    mesh.require_uvs()
    basis = resolved_basis(mesh, basis)
    if basis is TangentBasis.FILE:
        return mesh.corner_tangents.astype(np.float32)
    if basis is TangentBasis.MIKKTSPACE:
        return mikktspace_tangents(mesh)
    return averaged_tbn_tangents(mesh)


def resolved_basis(mesh: Mesh, basis: TangentBasis | str = TangentBasis.AUTO) -> TangentBasis:
    """The construction `compute_tangents` uses for `mesh`: ``auto`` resolved to ``file`` or
    ``mikktspace``; raises InputError for an unknown name or ``file`` on a mesh without tangents."""
    try:
        basis = TangentBasis(basis)
    except ValueError:
        names = ", ".join(b.value for b in TangentBasis)
        raise InputError(f"unknown tangent basis {basis!r}; choose one of: {names}") from None
    if basis is TangentBasis.AUTO:
        return TangentBasis.FILE if mesh.has_tangents else TangentBasis.MIKKTSPACE
    if basis is TangentBasis.FILE and not mesh.has_tangents:
        raise InputError(
            f"mesh {mesh.name!r} carries no tangents (only glTF/GLB files with a TANGENT attribute "
            "do): use --tangents mikktspace"
        )
    return basis


TANGENT_AGREEMENT_DEGREES = 1.0
"""A file tangent further than this from MikkTSpace's (or of the other handedness) counts as a
disagreement worth a warning: Blender's own triangle exports agree to ~0.01°."""


def file_tangent_disagreement(mesh: Mesh) -> dict | None:
    """How the file's tangents compare with MikkTSpace on the same UVs and normals, or None for a
    mesh without tangents: ``corners``, ``over_1deg`` (corners whose tangent direction differs
    by more than `TANGENT_AGREEMENT_DEGREES`, or whose handedness differs), ``max_degrees``."""
    if not mesh.has_tangents:
        return None
    ours = mikktspace_tangents(mesh).astype(np.float64).reshape(-1, 4)
    theirs = mesh.corner_tangents.reshape(-1, 4)
    cos = np.clip(np.einsum("ij,ij->i", ours[:, :3], theirs[:, :3]), -1.0, 1.0)
    degrees = np.degrees(np.arccos(cos))
    bad = (degrees > TANGENT_AGREEMENT_DEGREES) | (np.sign(ours[:, 3]) != np.sign(theirs[:, 3]))
    return {
        "corners": len(degrees),
        "over_1deg": int(np.count_nonzero(bad)),
        "max_degrees": float(degrees.max()),
    }


def mikktspace_tangents(mesh: Mesh) -> np.ndarray:
    """MikkTSpace tangents, a faithful port of the reference ``genTangSpaceDefault`` (180°).

    Input per face corner is the float32 position, shading normal (`Mesh.shading_normals`: the
    file's normals, else smooth ones) and UV, exactly what an exporter would hand the C library
    for this mesh de-indexed (one vertex per corner). Only triangles are handled: warpbump
    triangulates polygons before this, so the reference's quad paths (shortest-UV-diagonal
    split, quad orientation forcing, ``QUAD_ONE_DEGEN_TRI``) can never trigger and are left out.

    Steps, as in the reference:

    1. weld corners with bit-identical (position, normal, uv), choosing each welded vertex's
       representative exactly as the reference's spatial hash does;
    2. set aside degenerate triangles (two welded corners at the same position);
    3. per triangle: the UV gradients ``vOs``/``vOt`` (thesis eq. 18/19), normalised and signed by
       the orientation (signed UV area > 0), their magnitudes, and the "group with anything" flag
       for zero UV area or zero magnitude;
    4. edge neighbours across shared welded edges;
    5. per welded vertex, groups of edge-connected triangles of one orientation;
    6. per group (and sub-group, for the rare tangents that face exactly away from each other):
       tangents projected onto the plane ⟂ the vertex normal, weighted by the corner angle,
       summed, normalised;
    7. degenerate triangles copy the space of the first good corner of the same welded vertex.

    Deviation from the reference: a corner it leaves at its placeholder (a triangle with zero UV
    area that no group reached, or a degenerate one with no good neighbour) or that gets a zero
    or non-finite tangent (its group's tangents cancel) is given that value made orthogonal to
    its normal — the placeholder (1, 0, 0) Gram–Schmidt'ed, or the least aligned axis when the
    normal is along x — so every tangent is a finite unit vector ⟂ N. The sign is never changed.

    Returns:
        (F, 3, 4) float32: unit tangent xyz and sign w = ±1 per face corner.

    Raises:
        InputError: the mesh has no UVs.
    """
    uv = mesh.require_uvs()
    normals = mesh.shading_normals()
    pos32 = mesh.corner_positions().astype(np.float32)
    nrm32 = np.asarray(normals, dtype=np.float32)
    uv32 = uv.astype(np.float32)
    # Overflow and 0/0 take the same course as in the C code (and are repaired below): no warnings.
    with np.errstate(all="ignore"):
        tangent, sign, reached = _mikktspace(pos32, nrm32, uv32)
    tangent = _orthonormal_fallback(tangent, nrm32, ~reached)
    out = np.empty((mesh.n_faces, 3, 4), dtype=np.float32)
    out[..., :3] = tangent
    out[..., 3] = sign
    return out


def averaged_tbn_tangents(mesh: Mesh) -> np.ndarray:
    """The classic per-vertex tangent basis (Lengyel 2001) — the alternative, NOT MikkTSpace.

    Each triangle's object-space gradients of u and v (``T = dP/du``, ``B = dP/dv`` from its
    edges and UV deltas, unnormalised, as in Lengyel's listing) are summed over the corners of
    each *welded vertex key* — identical position, normal and uv — so UV seams and hard edges
    stay split. The key also holds the triangle's UV orientation (mirrored or not): a vertex
    buffer stores one w per vertex, so exporters split vertices whose handedness differs, and
    without that split the two halves of a mirrored layout cancel on the mirror line. Triangles
    with zero UV area join the unmirrored side and add nothing to the sums.

    Per corner: ``T' = normalize(T − N (N·T))`` (Gram–Schmidt against the corner normal) and
    ``w = +1`` if ``dot(cross(N, T'), B_sum) ≥ 0`` else ``−1``. A corner left with no usable
    tangent (its sum is zero or along N) gets a perpendicular of its normal.

    Returns:
        (F, 3, 4) float32: unit tangent xyz and sign w = ±1 per face corner.

    Raises:
        InputError: the mesh has no UVs.
    """
    uv = mesh.require_uvs()
    n = np.asarray(mesh.shading_normals(), dtype=np.float64)
    p = mesh.corner_positions()
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    usable = np.abs(det) > MIN_UV_AREA
    r = np.divide(1.0, det, out=np.zeros_like(det), where=usable)[:, None]
    sdir = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * r  # dP/du
    tdir = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * r  # dP/dv

    # Sum over welded vertex keys; -0.0 and +0.0 are the same value, so canonicalise first.
    mirrored = np.broadcast_to((det < 0) & usable, (3, len(det))).T[..., None].astype(np.float64)
    key = np.concatenate([p, n, uv, mirrored], axis=2).reshape(-1, 9) + 0.0
    _, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    t_sum = np.zeros((inverse.max() + 1, 3))
    b_sum = np.zeros_like(t_sum)
    np.add.at(t_sum, inverse, np.repeat(sdir, 3, axis=0))
    np.add.at(b_sum, inverse, np.repeat(tdir, 3, axis=0))
    t = t_sum[inverse].reshape(-1, 3, 3)
    b = b_sum[inverse].reshape(-1, 3, 3)

    # Gram–Schmidt; a tangent that (nearly) vanishes in the projection — T_sum zero or along N —
    # has no usable direction and gets the perpendicular fallback below.
    scale = np.linalg.norm(t, axis=-1, keepdims=True)
    t = t - n * np.sum(n * t, axis=-1, keepdims=True)
    length = np.linalg.norm(t, axis=-1, keepdims=True)
    ok = (length > 1e-6 * scale) & (length > 0)
    t = np.divide(t, length, out=np.zeros_like(t), where=ok)
    ok = ok[..., 0]
    sign = np.where(np.sum(np.cross(n, t) * b, axis=-1) < 0.0, -1.0, 1.0)
    t = _orthonormal_fallback(t, n, ~ok)
    out = np.empty((*t.shape[:-1], 4), dtype=np.float32)
    out[..., :3] = t
    out[..., 3] = sign
    return out


def bitangents(normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """NumPy reference of the per-pixel bitangent ``B = w · cross(N, T)``.

    Args:
        normals: (..., 3) interpolated normals, used as they are (not renormalised — the
            MikkTSpace contract for per-pixel reconstruction).
        tangents: (..., 4) interpolated tangents xyz (unnormalised) and w; the handedness is
            +1 where the interpolated w ≥ 0, else −1 (as `warpbump.kernels.frames` does).

    Returns:
        (..., 3) float64 bitangents, unnormalised.
    """
    n = np.asarray(normals, dtype=np.float64)
    t = np.asarray(tangents, dtype=np.float64)
    if n.shape[-1] != 3 or t.shape[-1] != 4:
        raise InputError(f"bitangents needs (..., 3) normals and (..., 4) tangents, got {n.shape}, {t.shape}")
    w = np.where(t[..., 3] >= 0.0, 1.0, -1.0)
    return w[..., None] * np.cross(n, t[..., :3])


def tangent_frame_problems(mesh: Mesh, tangents: np.ndarray) -> dict:
    """Count the problems of a per-corner tangent array, for diagnostics.

    Keys (all ints): ``faces``, ``corners``; ``zero_or_nonfinite_tangents`` (corners whose xyz is
    non-finite or shorter than 1e-6); ``non_unit_tangents`` and ``non_orthogonal_tangents``
    (finite non-zero tangents off unit length, or off perpendicular to the shading normal, by
    more than 1e-3); ``invalid_signs`` (w not exactly ±1); ``mixed_sign_faces`` (faces whose three
    corner signs disagree — a mirrored seam running through a triangle); ``degenerate_uv_faces``
    (UV area ≤ `MIN_UV_AREA`: no texture mapping; they still get a usable frame).

    Raises:
        InputError: `tangents` is not (F, 3, 4), or the mesh has no UVs.
    """
    t = np.asarray(tangents, dtype=np.float64)
    if t.shape != (mesh.n_faces, 3, 4):
        raise InputError(f"tangents must have shape ({mesh.n_faces}, 3, 4), got {t.shape}")
    xyz, w = t[..., :3], t[..., 3]
    n = mesh.shading_normals()
    finite = np.isfinite(t).all(axis=-1)
    length = np.linalg.norm(np.where(finite[..., None], xyz, 0.0), axis=-1)
    zero = ~finite | (length < 1e-6)
    healthy = ~zero
    unit = np.divide(xyz, length[..., None], out=np.zeros_like(xyz), where=healthy[..., None])
    non_unit = healthy & (np.abs(length - 1.0) > 1e-3)
    non_orth = healthy & (np.abs(np.sum(unit * n, axis=-1)) > 1e-3)
    invalid_sign = ~((w == 1.0) | (w == -1.0))
    signs = np.where(w >= 0.0, 1, -1)
    mixed = (signs != signs[:, :1]).any(axis=1)
    degenerate_uv = np.abs(mesh.uv_signed_areas()) <= MIN_UV_AREA
    return {
        "faces": int(mesh.n_faces),
        "corners": int(3 * mesh.n_faces),
        "zero_or_nonfinite_tangents": int(np.count_nonzero(zero)),
        "non_unit_tangents": int(np.count_nonzero(non_unit)),
        "non_orthogonal_tangents": int(np.count_nonzero(non_orth)),
        "invalid_signs": int(np.count_nonzero(invalid_sign)),
        "mixed_sign_faces": int(np.count_nonzero(mixed)),
        "degenerate_uv_faces": int(np.count_nonzero(degenerate_uv)),
    }


# ============================================================================ shared helpers
def _orthonormal_fallback(t: np.ndarray, n: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Make every tangent a finite unit vector ⟂ its normal, touching only the broken ones.

    A corner is repaired when `force` says so or its tangent is non-finite or not of unit
    length. The repair Gram–Schmidts the current value (or, when that is not usable, the
    reference's placeholder (1, 0, 0)) against the normal; if that is (nearly) parallel to the
    normal, it uses the coordinate axis least aligned with it. Corners with a zero normal keep
    the unit candidate. Healthy corners are returned bit for bit.
    """
    t = np.array(t, copy=True)
    n64 = np.asarray(n, dtype=np.float64)
    t64 = t.astype(np.float64)
    finite = np.isfinite(t64).all(axis=-1)
    length = np.linalg.norm(np.where(finite[..., None], t64, 0.0), axis=-1)
    broken = force | ~finite | (np.abs(length - 1.0) > 1e-3)
    if not broken.any():
        return t
    nb = n64[broken]
    cand = np.where((finite & (length > 0.5))[broken][:, None], t64[broken], [1.0, 0.0, 0.0])
    cand = cand / np.linalg.norm(cand, axis=-1, keepdims=True)
    g = cand - nb * np.sum(nb * cand, axis=-1, keepdims=True)
    gl = np.linalg.norm(g, axis=-1)
    parallel = gl < 0.1
    if parallel.any():
        axis = np.eye(3)[np.argmin(np.abs(nb[parallel]), axis=-1)]
        q = axis - nb[parallel] * np.sum(nb[parallel] * axis, axis=-1, keepdims=True)
        g[parallel] = q
        gl[parallel] = np.linalg.norm(q, axis=-1)
    g = g / gl[:, None]
    t[broken] = g.astype(t.dtype)
    return t


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x·x' + y·y' + z·z' summed left to right, like the reference's ``vdot`` (keeps float32)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _not_zero(x: np.ndarray) -> np.ndarray:
    """The reference's ``NotZero``: |x| > FLT_MIN, so denormals count as zero."""
    return np.abs(x) > _FLT_MIN


def _normalize_if_nonzero(v: np.ndarray) -> np.ndarray:
    """``if (VNotZero(v)) v = Normalize(v)``: scale by the float32 reciprocal of the length."""
    nz = _not_zero(v).any(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = _F32(1.0) / np.sqrt(_dot(v, v))
        return np.where(nz[..., None], inv[..., None] * v, v)


def _project(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``v − (n·v) n``, projection onto the plane ⟂ the (unit) normal, in the reference's order."""
    return v - _dot(n, v)[..., None] * n


def _rank_in_runs(keys: np.ndarray) -> np.ndarray:
    """For a non-decreasing key array, each element's index within its run of equal keys."""
    idx = np.arange(len(keys))
    if len(keys) == 0:
        return idx
    boundary = np.r_[True, keys[1:] != keys[:-1]]
    return idx - idx[boundary][np.cumsum(boundary) - 1]


# ===================================================================== MikkTSpace, the port
def _mikktspace(pos: np.ndarray, nrm: np.ndarray, uv: np.ndarray):
    """The reference algorithm on float32 (F, 3, 3) positions and normals and (F, 3, 2) UVs.

    Returns (tangent (F, 3, 3) float32, sign (F, 3) float32 ±1, reached (F, 3) bool) where
    `reached` is False for corners the reference leaves at its placeholder space.
    """
    n_tris = len(pos)
    # --- 1. weld: welded[c] is the reference's MakeIndex(face, vert) = 4·face + vert of the
    # representative corner of corner c = 3·face + vert.
    welded = _weld_representatives(pos.reshape(-1, 3), nrm.reshape(-1, 3), uv.reshape(-1, 2))
    welded = welded.reshape(n_tris, 3)

    # --- 2. degenerate triangles: two corners at the same (welded) position. Welded corners share
    # their position bit for bit, so compare the corners' own positions.
    def same(a, b):
        return (pos[:, a] == pos[:, b]).all(axis=1)

    degenerate = same(0, 1) | same(0, 2) | same(1, 2)
    # DegenPrologue moves the good triangles to the front keeping their order; for triangles
    # (no quads) the rest of its bookkeeping is inert.
    good = np.flatnonzero(~degenerate)
    w_good = welded[good]
    p, t = pos[good], uv[good]
    n_corner = nrm[good]

    # --- 3. InitTriInfo: first-order derivatives and flags, per good triangle, in float32.
    vos, vot, orient, any_group = _triangle_info(p, t)

    # --- 4. neighbours across shared welded edges (BuildNeighborsFast, including its sort).
    neighbours = _build_neighbours(w_good)

    # --- 5. Build4RuleGroups.
    corner_group, orient, group_orient = _build_groups(w_good, neighbours, any_group, orient)

    # --- 6. GenerateTSpaces.
    tangent = np.zeros((n_tris, 3, 3), dtype=np.float32)
    tangent[..., 0] = 1.0  # the reference's placeholder space: vOs = (1, 0, 0) ...
    orient_out = np.zeros((n_tris, 3), dtype=bool)  # ... and bOrient = false (memset)
    reached = np.zeros((n_tris, 3), dtype=bool)
    if len(good):
        g_tan = _group_tangents(p, n_corner, vos, vot, any_group, corner_group, len(group_orient))
        fi, ci = np.nonzero(corner_group >= 0)
        grp = corner_group[fi, ci]
        tangent[good[fi], ci] = g_tan[fi, ci]
        orient_out[good[fi], ci] = np.asarray(group_orient, dtype=bool)[grp]
        reached[good[fi], ci] = True

    # --- 7. DegenEpilogue: each corner of a degenerate triangle copies the space of the first
    # corner (in good-triangle order) with the same welded index, if any.
    bad = np.flatnonzero(degenerate)
    if len(bad) and len(good):
        flat = w_good.reshape(-1)
        keys, first = np.unique(flat, return_index=True)
        want = welded[bad].reshape(-1)
        at = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
        hit = keys[at] == want
        src = first[at[hit]]
        src_face, src_vert = good[src // 3], src % 3
        dst_face = np.repeat(bad, 3)[hit]
        dst_vert = np.tile(np.arange(3), len(bad))[hit]
        tangent[dst_face, dst_vert] = tangent[src_face, src_vert]
        orient_out[dst_face, dst_vert] = orient_out[src_face, src_vert]
        reached[dst_face, dst_vert] = reached[src_face, src_vert]

    sign = np.where(orient_out, _F32(1.0), _F32(-1.0))
    return tangent, sign, reached


def _weld_representatives(pos: np.ndarray, nrm: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """GenerateSharedVerticesIndexList: the welded index of every corner.

    Corners with bit-identical (position, normal, uv) form one welded vertex; which of its
    corners represents it matters later (the representative's index is the sort key of the
    reference's edge sort, which leaves its last key group half sorted — see
    `_build_neighbours`), so this reproduces the reference's choice: corners are hashed into
    2048 cells along the longest axis, each cell is split recursively at the mid-value of its
    longest axis by an in-place two-pointer partition (MergeVertsFast), and the first corner of a
    vertex in the resulting order represents it. The partitions of all cells at one recursion
    depth are run together, vectorised. A range whose split value is not finite is not welded,
    as in the reference.

    Returns:
        (C,) int64 welded index per corner, in the reference's MakeIndex encoding 4·face + vert.
    """
    n = len(pos)
    key = np.concatenate([pos, nrm, uv], axis=1) + _F32(0.0)  # C's == treats -0.0 as 0.0
    _, vertex = np.unique(key, axis=0, return_inverse=True)
    vertex = vertex.reshape(-1)

    lo, hi = pos.min(axis=0), pos.max(axis=0)
    dim = hi - lo
    channel = 1 if (dim[1] > dim[0] and dim[1] > dim[2]) else (2 if dim[2] > dim[0] else 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        f_index = _F32(_GRID_CELLS) * ((pos[:, channel] - lo[channel]) / (hi[channel] - lo[channel]))
    # (int) of NaN/inf/out-of-range floats is INT_MIN on x86, which FindGridCell clamps to 0.
    in_range = np.isfinite(f_index) & (np.abs(f_index) < 2.0**31)
    cell = np.where(in_range, np.trunc(np.where(in_range, f_index, 0.0)), 0.0).astype(np.int64)
    cell = np.clip(cell, 0, _GRID_CELLS - 1)

    order = np.argsort(cell, kind="stable")  # cells in order, corners ascending within a cell
    _, starts, counts = np.unique(cell[order], return_index=True, return_counts=True)
    keep = counts >= 2
    starts, lengths = starts[keep], counts[keep]
    unwelded = np.zeros(n, dtype=bool)

    while len(starts):
        n_seg = len(starts)
        offs = np.r_[0, np.cumsum(lengths)[:-1]]
        seg = np.repeat(np.arange(n_seg), lengths)
        slot = np.arange(int(lengths.sum())) - offs[seg] + starts[seg]  # positions in `order`
        xyz = pos[order[slot]]
        mn = np.minimum.reduceat(xyz, offs, axis=0)
        mx = np.maximum.reduceat(xyz, offs, axis=0)
        d = mx - mn
        ch = np.where((d[:, 1] > d[:, 0]) & (d[:, 1] > d[:, 2]), 1, np.where(d[:, 2] > d[:, 0], 2, 0))
        rows = np.arange(n_seg)
        lo_c, hi_c = mn[rows, ch], mx[rows, ch]
        with np.errstate(over="ignore", invalid="ignore"):
            sep = _F32(0.5) * (hi_c + lo_c)
        finite = np.isfinite(sep)
        unwelded[order[slot[~finite[seg]]]] = True
        split = finite & (sep < hi_c) & (sep > lo_c)  # otherwise a leaf: the order is final

        e = split[seg]
        e_slot, e_seg = slot[e], seg[e]
        small = xyz[e, ch[e_seg]] < sep[e_seg]
        n_small = np.bincount(e_seg[small], minlength=n_seg)
        n_big = lengths - n_small
        pairs = np.minimum(n_small, n_big)
        # The two-pointer partition swaps the k-th ">= sep" element from the left with the k-th
        # "< sep" element from the right for as long as the former lies left of the latter.
        b_slot, b_seg = e_slot[~small], e_seg[~small]
        b_rank = _rank_in_runs(b_seg)
        s_slot, s_seg = e_slot[small], e_seg[small]
        s_rank = n_small[s_seg] - 1 - _rank_in_runs(s_seg)
        bsel = b_rank < pairs[b_seg]
        ssel = s_rank < pairs[s_seg]
        left = b_slot[bsel]
        s_keep = np.lexsort((s_rank[ssel], s_seg[ssel]))
        right = s_slot[ssel][s_keep]
        swap = left < right
        a, b = left[swap], right[swap]
        order[a], order[b] = order[b], order[a].copy()

        st, ln, ns = starts[split], lengths[split], n_small[split]
        starts = np.concatenate([st, st + ns])
        lengths = np.concatenate([ns, ln - ns])
        keep = lengths >= 2
        starts, lengths = starts[keep], lengths[keep]

    # First corner of each welded vertex in the final order represents it.
    _, first = np.unique(vertex[order], return_index=True)
    rep = order[first][vertex]
    rep = np.where(unwelded, np.arange(n), rep)
    return 4 * (rep // 3) + rep % 3


def _triangle_info(p: np.ndarray, t: np.ndarray):
    """InitTriInfo for good triangles (float32): normalised signed vOs, vOt and the flags.

    Returns (vos (T, 3), vot (T, 3), orientation-preserving (T,), group-with-anything (T,)).
    """
    t21x, t21y = t[:, 1, 0] - t[:, 0, 0], t[:, 1, 1] - t[:, 0, 1]
    t31x, t31y = t[:, 2, 0] - t[:, 0, 0], t[:, 2, 1] - t[:, 0, 1]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area2 = t21x * t31y - t21y * t31x  # signed UV area ×2
    vos = t31y[:, None] * d1 - t21y[:, None] * d2  # eq. 18
    vot = (-t31x)[:, None] * d1 + t21x[:, None] * d2  # eq. 19
    orient = area2 > 0
    usable = _not_zero(area2)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        abs_area = np.abs(area2)
        len_s = np.sqrt(_dot(vos, vos))
        len_t = np.sqrt(_dot(vot, vot))
        sgn = np.where(orient, _F32(1.0), _F32(-1.0))
        # Mirrored triangles flip both gradients so a group's sum keeps one handedness.
        out_s = np.where((usable & _not_zero(len_s))[:, None], (sgn / len_s)[:, None] * vos, _F32(0.0))
        out_t = np.where((usable & _not_zero(len_t))[:, None], (sgn / len_t)[:, None] * vot, _F32(0.0))
        mag_s = np.where(usable, len_s / abs_area, _F32(0.0))
        mag_t = np.where(usable, len_t / abs_area, _F32(0.0))
    any_group = ~(usable & _not_zero(mag_s) & _not_zero(mag_t))
    return out_s.astype(np.float32), out_t.astype(np.float32), orient, any_group


def _quicksort_order_of_max(keys: np.ndarray) -> np.ndarray:
    """Order of the entries holding the largest key after the reference's QuickSortEdges.

    The reference sorts its edge list by i0 with a seeded Hoare quicksort, and then sub-sorts
    each run of equal i0 by i1 — except the last run, which its loop never closes. That run keeps
    the order the quicksort left it in, so we replay the quicksort, but only into the ranges that
    hold largest-key entries (all other ranges cannot move them). Each partition is vectorised:
    the k-th element ">= pivot" from the left swaps with the k-th "<= pivot" from the right for as
    long as the former does not lie right of the latter.
    """
    n = len(keys)
    perm = np.arange(n)
    kmax = keys.max()
    stack = [(0, n - 1, _SORT_SEED)]
    while stack:
        lo, hi, seed = stack.pop()
        size = hi - lo + 1
        if size < 2:
            continue
        k = keys[perm[lo : hi + 1]]
        if not (k == kmax).any():
            continue
        if size == 2:
            if k[0] > k[1]:
                perm[lo], perm[hi] = perm[hi], perm[lo]
            continue
        rot = seed & 31
        rot = ((seed << rot) | (seed >> (32 - rot))) & 0xFFFFFFFF
        seed = (seed + rot + 3) & 0xFFFFFFFF
        mid = k[seed % size]
        a = np.flatnonzero(k >= mid)
        b = np.flatnonzero(k <= mid)[::-1]
        m = min(len(a), len(b))
        n_swap = int(np.count_nonzero(a[:m] <= b[:m]))
        sa, sb = lo + a[:n_swap], lo + b[:n_swap]
        perm[sa], perm[sb] = perm[sb], perm[sa].copy()
        i_left, i_right = a[n_swap - 1] + 1, b[n_swap - 1] - 1
        if i_left <= i_right:  # one more scan, which stops without swapping
            i_left = min(a[n_swap], b[n_swap - 1]) if n_swap < len(a) else b[n_swap - 1]
            i_right = max(b[n_swap], a[n_swap - 1]) if n_swap < len(b) else a[n_swap - 1]
        stack.append((lo + i_left, hi, seed))
        stack.append((lo, lo + i_right, seed))
    tail = perm[keys[perm] == kmax]
    return tail


def _build_neighbours(w: np.ndarray) -> np.ndarray:
    """BuildNeighborsFast: (T, 3) index of the triangle across edge k (vert k → k+1), or −1.

    Edges are keyed by their sorted welded endpoints (i0, i1). The reference sorts the edge list
    by (i0, i1, face) and pairs each unpaired edge with the next unpaired one of the same key
    that runs the other way. Its sort leaves the run of the largest i0 unsorted by i1 (and the
    very last (i0, i1) run unsorted by face); those stay in the quicksort's order here too, so
    edges of that run pair up exactly when they do in the reference.
    """
    n_tris = len(w)
    neighbours = np.full((n_tris, 3), -1, dtype=np.int64)
    if n_tris == 0:
        return neighbours
    a, b = w, np.roll(w, -1, axis=1)
    i0 = np.minimum(a, b).reshape(-1)
    i1 = np.maximum(a, b).reshape(-1)
    forward = (a < b).reshape(-1)  # the face runs i0 → i1
    face = np.repeat(np.arange(n_tris), 3)

    kmax = i0.max()
    head = np.flatnonzero(i0 != kmax)
    head = head[np.lexsort((face[head], i1[head], i0[head]))]
    tail = _quicksort_order_of_max(i0)
    # Within the last i0 run, contiguous i1 runs get sorted by face — all but the final one.
    t_i1 = i1[tail]
    run = np.r_[0, np.cumsum(t_i1[1:] != t_i1[:-1])]
    last = run == run[-1]
    sort_key = np.where(last, n_tris + np.arange(len(tail)), face[tail])
    tail = tail[np.lexsort((sort_key, run))]
    order = np.concatenate([head, tail])

    o0, o1 = i0[order], i1[order]
    boundary = np.r_[True, (o0[1:] != o0[:-1]) | (o1[1:] != o1[:-1])]
    starts = np.flatnonzero(boundary)
    sizes = np.diff(np.r_[starts, len(order)])

    # Manifold edges (two entries) pair when they run opposite ways: vectorised.
    s2 = starts[sizes == 2]
    x, y = order[s2], order[s2 + 1]
    ok = forward[x] != forward[y]
    x, y = x[ok], y[ok]
    neighbours[x // 3, x % 3] = face[y]
    neighbours[y // 3, y % 3] = face[x]

    # Edges shared by three or more triangles: the reference's greedy scan.
    nb = neighbours.reshape(-1)
    for s, size in zip(starts[sizes > 2].tolist(), sizes[sizes > 2].tolist(), strict=True):
        entries = order[s : s + size].tolist()
        for j, ea in enumerate(entries):
            if nb[ea] != -1:
                continue
            for eb in entries[j + 1 :]:
                if forward[eb] != forward[ea] and nb[eb] == -1:
                    nb[ea] = eb // 3
                    nb[eb] = ea // 3
                    break
    return neighbours


def _build_groups(w: np.ndarray, neighbours: np.ndarray, any_group: np.ndarray, orient: np.ndarray):
    """Build4RuleGroups: assign each corner of a good triangle to a per-vertex group.

    A group starts at every unassigned corner of a triangle with a usable UV mapping and grows
    depth first over edge neighbours (first across the corner's outgoing edge, then its incoming
    one) that share the welded vertex and the orientation. A group-with-anything triangle takes
    the orientation of the first group that reaches it — the reference's one order dependency,
    reproduced by keeping its traversal order.

    Returns (corner group (T, 3) int64 or −1, final orientations (T,), per-group orientation).
    """
    n_tris = len(w)
    wl = w.tolist()
    nbl = neighbours.tolist()
    anyl = any_group.tolist()
    ori = orient.tolist()
    assigned = [[-1, -1, -1] for _ in range(n_tris)]
    group_orient: list[bool] = []
    for f in range(n_tris):
        if anyl[f]:
            continue
        af = assigned[f]
        for i in range(3):
            if af[i] != -1:
                continue
            g = len(group_orient)
            rep = wl[f][i]
            go = ori[f]
            group_orient.append(go)
            af[i] = g
            stack = [nbl[f][(i + 2) % 3], nbl[f][i]]  # pop order: outgoing edge first
            while stack:
                t = stack.pop()
                if t < 0:
                    continue
                wt = wl[t]
                k = 0 if wt[0] == rep else (1 if wt[1] == rep else 2)
                at = assigned[t]
                if at[k] != -1:  # already in this group, or in another
                    continue
                if anyl[t] and at[0] == -1 and at[1] == -1 and at[2] == -1:
                    ori[t] = go
                if ori[t] != go:
                    continue
                at[k] = g
                stack.append(nbl[t][(k + 2) % 3])
                stack.append(nbl[t][k])
    corner_group = np.array(assigned, dtype=np.int64).reshape(n_tris, 3)
    return corner_group, np.array(ori, dtype=bool), group_orient


def _group_tangents(p, n, vos, vot, any_group, corner_group, n_groups) -> np.ndarray:
    """GenerateTSpaces + EvalTspace: the tangent of every grouped corner, (T, 3, 3) float32.

    With the default 180° threshold (cos = −1 in float) every triangle of a group shares one
    sub-group unless two projected tangents (or bitangents) are exactly opposite (cos ≤ −1 in
    float32); groups without such a pair are summed together, vectorised. The angle-weighted sum
    runs over the members in ascending triangle order, in float32, as in the reference.
    """
    # Per corner: vOs/vOt projected on the plane ⟂ the corner (= welded vertex) normal, and the
    # corner angle between the projected edges (the reference's EvalTspace weights).
    n_tris = len(p)
    pos_s = _normalize_if_nonzero(_project(vos[:, None, :], n))
    pos_t = _normalize_if_nonzero(_project(vot[:, None, :], n))
    prev, nxt = [2, 0, 1], [1, 2, 0]
    v1 = _normalize_if_nonzero(_project(p[:, prev] - p, n))
    v2 = _normalize_if_nonzero(_project(p[:, nxt] - p, n))
    cos = _dot(v1, v2)
    cos = np.where(cos > 1, _F32(1.0), np.where(cos < -1, _F32(-1.0), cos))
    angle = np.arccos(cos.astype(np.float64)).astype(np.float32)
    contrib = angle[..., None] * pos_s  # vscale(fAngle, vOs)

    out = np.zeros((n_tris, 3, 3), dtype=np.float32)
    fi, ci = np.nonzero(corner_group >= 0)
    grp = corner_group[fi, ci]
    srt = np.lexsort((fi, grp))
    fi, ci, grp = fi[srt], ci[srt], grp[srt]
    sizes = np.bincount(grp, minlength=n_groups)
    starts = np.r_[0, np.cumsum(sizes)[:-1]]
    ms, mt = pos_s[fi, ci], pos_t[fi, ci]
    wild = any_group[fi]
    thres = _threshold_cos(180.0)

    # Which groups split into sub-groups: some pair (f, t), f ≠ t, both usable, with
    # cos(vOs_f, vOs_t) <= thres or cos(vOt_f, vOt_t) <= thres.
    split = np.zeros(n_groups, dtype=bool)
    small = np.flatnonzero(sizes <= 64)
    if len(small):
        sel = np.isin(grp, small)
        g_el = grp[sel]
        el = np.flatnonzero(sel)
        reps = sizes[g_el]
        a = np.repeat(el, reps)
        offset = np.arange(len(a)) - np.repeat(np.r_[0, np.cumsum(reps)[:-1]], reps)
        b = starts[grp[a]] + offset
        fails = ~(wild[a] | wild[b] | (a == b)) & (
            (_dot(ms[a], ms[b]) <= thres) | (_dot(mt[a], mt[b]) <= thres)
        )
        split[grp[a[fails]]] = True
    for g in np.flatnonzero(sizes > 64).tolist():
        sl = slice(starts[g], starts[g] + sizes[g])
        split[g] = _member_matrix(ms[sl], mt[sl], wild[sl], thres).sum() < sizes[g] ** 2

    # Groups that stay whole: sum the members in ascending face order, all groups at once.
    res = np.zeros((n_groups, 3), dtype=np.float32)
    rank = np.arange(len(grp)) - starts[grp]
    use = ~wild & ~split[grp]
    by_rank = np.argsort(rank, kind="stable")
    bounds = np.searchsorted(rank[by_rank], np.arange(int(rank.max(initial=-1)) + 2))
    cf = contrib[fi, ci]
    for r in range(len(bounds) - 1):
        idx = by_rank[bounds[r] : bounds[r + 1]]
        idx = idx[use[idx]]
        res[grp[idx]] = res[grp[idx]] + cf[idx]
    res = _normalize_if_nonzero(res)
    whole = ~split[grp]
    out[fi[whole], ci[whole]] = res[grp[whole]]

    # Groups with sub-groups: per member, the set of members it may average with.
    for g in np.flatnonzero(split).tolist():
        sl = slice(starts[g], starts[g] + sizes[g])
        member = _member_matrix(ms[sl], mt[sl], wild[sl], thres)
        g_cf, g_wild = cf[sl], wild[sl]
        cache: dict[tuple, np.ndarray] = {}
        for row in range(sizes[g]):
            key = tuple(np.flatnonzero(member[row]).tolist())  # members are in face order
            if key not in cache:
                acc = np.zeros(3, dtype=np.float32)
                for j in key:
                    if not g_wild[j]:
                        acc = acc + g_cf[j]
                cache[key] = _normalize_if_nonzero(acc)
            out[fi[sl][row], ci[sl][row]] = cache[key]
    return out


def _member_matrix(ms, mt, wild, thres) -> np.ndarray:
    """(S, S) bool: may member t join member f's sub-group (GenerateTSpaces' test, f ≠ t)."""
    s = len(ms)
    cos_s = _dot(ms[:, None, :], ms[None, :, :])
    cos_t = _dot(mt[:, None, :], mt[None, :, :])
    return (wild[:, None] | wild[None, :] | np.eye(s, dtype=bool)) | ((cos_s > thres) & (cos_t > thres))


def _threshold_cos(degrees: float) -> np.float32:
    """``(float) cos((fAngularThreshold * (float) M_PI) / 180.0f)``, evaluated like the C code."""
    x = _F32(degrees) * _F32(np.pi) / _F32(180.0)
    return _F32(np.cos(np.float64(x)))
