"""Crack-free tessellation of a `Mesh` for true displacement.

Two schemes share one split pass (`_split_pass`):

* **uniform** (``levels=L``): every edge is halved ``L`` times, each triangle becomes 4 (1→4
  midpoint subdivision), so the result has ``F·4^L`` triangles;
* **adaptive** (``edge_length=`` and/or ``texel_density=``): mark-and-split. Each pass marks the
  *unique* edges that are too long and re-triangulates every triangle by the template of its
  number of marked edges — 0: kept, 1: bisected (1→2, the edge midpoint joined to the opposite
  corner), 2: 1→3 (the corner triangle between the two split edges, and the remaining quad cut
  along its shorter 3-D diagonal), 3: 1→4 — until no edge is marked.

Crack-free and T-junction-free by construction: edges are keyed by the pair of *welded* position
indices (bit-identical positions are merged first, `weld_positions`), an edge is marked or not
for all the triangles that share it, and a marked edge gets exactly one new vertex (its midpoint,
``0.5·(p_lo + p_hi)``, evaluated from the two endpoints) used by every side. Watertight inputs stay
watertight and boundaries keep their shape (boundary edges are only subdivided).

Per-corner attributes are interpolated *per corner*: the midpoint corner of a face gets the
average of that face's own two corner UVs (and of its two corner normals), so UV seams and hard
edges stay split — the midpoint position is shared, its UVs and normals may differ per side. At
every result corner the UV is exactly the source triangle's affine UV map and the normal is the
normalised linear interpolation of the source triangle's corner normals. ``face_polygons`` of the
result holds, for every triangle, the index of the *input triangle* it came from
(``mesh.face_polygons[result.face_polygons]`` gives the input's polygons); the children of a source
triangle are contiguous and in source order.

Texel density (``texel_density=(W, H)``): an edge is too long when, on EITHER side of it (each face
that uses it, with that face's own UVs), its UV extent in texels ``‖(Δu·W, Δv·H)‖`` exceeds 1.
Edge length (``edge_length=ℓ``): an edge is too long when its 3-D length exceeds ℓ. Both may be
given; an edge is split if either asks for it.
"""

from __future__ import annotations

import numbers

import numpy as np

from ..types import InputError, check_integer
from .mesh import Mesh, weld_positions

__all__ = ["DEFAULT_MAX_FACES", "tessellate"]

DEFAULT_MAX_FACES = 20_000_000
"""Refuse (InputError) to produce more triangles than this (≈ 3 GB of faces, UVs and normals): a
typo in a target length would otherwise exhaust memory."""

# Child triangles of each template, as indices into a face's six local vertices
# (corners c0, c1, c2, then the midpoints m01, m12, m20). Corners are rotated first so that for
# one marked edge it is edge 0 (c0→c1), and for two marked edges they are edges 0 and 1.
_T1 = np.array([[0, 3, 2], [3, 1, 2]])
_T2_A = np.array([[3, 1, 4], [0, 3, 4], [0, 4, 2]])  # quad c0 m01 m12 c2 cut along c0–m12
_T2_B = np.array([[3, 1, 4], [3, 4, 2], [0, 3, 2]])  # ... cut along m01–c2
_T3 = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])


def tessellate(
    mesh: Mesh,
    *,
    levels: int | None = None,
    edge_length: float | None = None,
    texel_density: tuple[int, int] | None = None,
    max_levels: int = 8,
    max_faces: int = DEFAULT_MAX_FACES,
) -> Mesh:
    """Subdivide `mesh` without cracks or T-junctions (see the module docstring for the rules).

    Args:
        mesh: any triangle mesh; UVs are needed only for `texel_density`.
        levels: uniform 1→4 subdivision this many times (0 returns a welded copy). Exclusive with
            the adaptive targets.
        edge_length: adaptive: split until every edge is at most this long (mesh units).
        texel_density: adaptive: (W, H) of a height map; split until every edge spans at most one
            texel, ``‖(Δu·W, Δv·H)‖ ≤ 1``, on every side.
        max_levels: the most passes (halvings of an edge) allowed; uniform `levels` above it, or an
            adaptive target still unmet after it, raise `InputError`.
        max_faces: the most triangles the result may have (checked before each pass).

    Returns:
        A new `Mesh`: welded input positions first (in their order), then the new midpoints;
        interpolated per-corner UVs/normals (when present); ``face_polygons`` = source triangle
        index; ``metadata["tessellation"]`` records the scheme, passes and counts.

    Raises:
        InputError: bad arguments, no UVs for `texel_density`, or a result over the limits.
    """
    if not isinstance(mesh, Mesh):
        raise InputError(f"tessellate needs a Mesh, got {type(mesh).__name__}")
    max_levels = check_integer(max_levels, "max_levels", 0)
    max_faces = check_integer(max_faces, "max_faces", 1)
    adaptive = edge_length is not None or texel_density is not None
    if levels is not None and adaptive:
        raise InputError("tessellate: give either levels (uniform) or edge_length/texel_density (adaptive)")
    if levels is None and not adaptive:
        raise InputError("tessellate: give levels, edge_length or texel_density")
    if levels is not None:
        levels = check_integer(levels, "levels", 0)
        if levels > max_levels:
            raise InputError(f"tessellate: levels={levels} exceeds max_levels={max_levels}")
    if edge_length is not None:
        if isinstance(edge_length, bool) or not isinstance(edge_length, numbers.Real):
            raise InputError(f"edge_length must be a number, got {edge_length!r}")
        edge_length = float(edge_length)
        if not np.isfinite(edge_length) or edge_length <= 0:
            raise InputError(f"edge_length must be a positive finite length, got {edge_length}")
    texels = None
    if texel_density is not None:
        try:
            w, h = texel_density
        except (TypeError, ValueError):
            raise InputError(f"texel_density must be (width, height), got {texel_density!r}") from None
        texels = np.array(
            [check_integer(w, "texel_density width", 1), check_integer(h, "texel_density height", 1)]
        )
        mesh.require_uvs()

    positions, inverse = weld_positions(mesh.positions)
    state = _State.start(
        positions,
        inverse[mesh.faces],
        mesh.corner_uvs,
        mesh.corner_normals,
        np.arange(mesh.n_faces, dtype=np.int64),
    )
    passes = 0
    if levels is not None:
        for _ in range(levels):
            _check_faces(4 * len(state.faces), max_faces)
            state = _split_pass(state, np.ones(_edge_count(state), dtype=bool))
            passes += 1
    else:
        while True:
            marked = _too_long(state, edge_length, texels)
            if marked is None or not marked.any():
                break
            if passes >= max_levels:
                raise InputError(
                    f"tessellate: {int(marked.sum())} edge(s) are still longer than the target after "
                    f"max_levels={max_levels} passes; relax edge_length/texel_density or raise max_levels"
                )
            state = _split_pass(state, marked, max_faces)
            passes += 1

    out = Mesh(
        state.positions,
        state.faces,
        state.corner_values(0, 2) if state.has_uvs else None,
        state.corner_values(2 * state.has_uvs, 3) if state.has_normals else None,
        state.source,
        name=mesh.name,
        metadata=dict(mesh.metadata),
    )
    out.metadata["tessellation"] = {
        "scheme": "uniform" if levels is not None else "adaptive",
        "passes": passes,
        "edge_length": edge_length,
        "texel_density": None if texels is None else (int(texels[0]), int(texels[1])),
        "source_faces": mesh.n_faces,
        "faces": out.n_faces,
        "vertices": out.n_vertices,
    }
    return out


# ------------------------------------------------------------------------------------ internals
class _State:
    """The mesh being refined: welded positions, faces, source ids, and the corner attributes.

    Corner attributes (UVs, then normals: the columns of `values`) are stored once per distinct
    value and referenced per corner by `attributes` (F, 3): a pass appends each split face edge's
    midpoint value ``0.5·(a + b)`` once, and the templates then move (F, 3) indices instead of
    (F, 3, 5) floats — the same numbers as carrying the values per corner."""

    def __init__(self, positions, faces, attributes, values, has_uvs, has_normals, source):
        self.positions = positions
        self.faces = faces
        self.attributes = attributes  # (F, 3) int64 rows of `values`, or None without attributes
        self.values = values  # (A, 2·has_uvs + 3·has_normals) float64, or None
        self.has_uvs = has_uvs
        self.has_normals = has_normals
        self.source = source
        self._edges = None

    @classmethod
    def start(cls, positions, faces, uvs, normals, source) -> _State:
        columns = [
            np.asarray(a, dtype=np.float64).reshape(-1, a.shape[-1]) for a in (uvs, normals) if a is not None
        ]
        if not columns:
            return cls(positions, faces, None, None, False, False, source)
        values = np.concatenate(columns, axis=1)
        attributes = np.arange(len(values), dtype=np.int64).reshape(-1, 3)
        return cls(positions, faces, attributes, values, uvs is not None, normals is not None, source)

    def replace(self, positions, faces, attributes, values, source) -> _State:
        return _State(positions, faces, attributes, values, self.has_uvs, self.has_normals, source)

    def corner_values(self, first: int, width: int) -> np.ndarray:
        """(F, 3, width) columns first … first + width − 1 of every corner's attribute values."""
        return self.values[:, first : first + width][self.attributes]

    def edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(edge id per face edge (F, 3), lo (E,), hi (E,)); face edge k runs corner k → k+1."""
        if self._edges is None:
            f = self.faces
            a, b = f, np.roll(f, -1, axis=1)
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            key = lo * np.int64(len(self.positions)) + hi
            uniq, eid = np.unique(key.reshape(-1), return_inverse=True)
            n = np.int64(len(self.positions))
            self._edges = (eid.reshape(-1, 3), uniq // n, uniq % n)
        return self._edges


def _edge_count(state: _State) -> int:
    return len(state.edges()[1])


def _too_long(state: _State, edge_length: float | None, texels: np.ndarray | None) -> np.ndarray | None:
    """(E,) bool: the unique edges an adaptive pass must split (None: none, and the unique edges
    were not needed to tell — finding them is the costliest step of the last pass)."""
    side = None
    if texels is not None:
        uv = state.corner_values(0, 2)
        d = (np.roll(uv, -1, axis=1) - uv) * texels  # (F, 3, 2): face edge k in texels, this side
        side = np.einsum("fkc,fkc->fk", d, d) > 1.0
    too_far = None
    if edge_length is not None:
        f = state.faces
        p = state.positions
        too_far = np.linalg.norm(p[np.roll(f, -1, axis=1)] - p[f], axis=-1) > edge_length  # (F, 3)
    if not ((side is not None and side.any()) or (too_far is not None and too_far.any())):
        return None
    eid, lo, hi = state.edges()
    marked = np.zeros(len(lo), dtype=bool)
    for face_edges in (side, too_far):
        if face_edges is not None:
            marked[eid[face_edges]] = True
    marked &= lo != hi  # a collapsed edge has nothing to split
    return marked


def _split_pass(state: _State, marked: np.ndarray, max_faces: int | None = None) -> _State:
    """Split every marked unique edge at one shared midpoint and re-triangulate each face."""
    eid, lo, hi = state.edges()
    pos = state.positions
    n_old = len(pos)
    # one new vertex per marked, non-collapsed edge; a collapsed edge's "midpoint" is its vertex
    real = marked & (lo != hi)
    mid_index = np.where(real, n_old + np.cumsum(real) - 1, lo)
    new_pos = 0.5 * (pos[lo[real]] + pos[hi[real]])
    positions = np.concatenate([pos, new_pos]) if len(new_pos) else pos

    fmark = marked[eid]  # (F, 3)
    count = fmark.sum(axis=1)
    n_children = count + 1
    total = int(n_children.sum())
    if max_faces is not None:
        _check_faces(total, max_faces)
    start = np.cumsum(n_children) - n_children
    faces = np.empty((total, 3), dtype=np.int64)
    has_attributes = state.attributes is not None
    attributes = np.empty((total, 3), dtype=np.int64) if has_attributes else None
    source = np.repeat(state.source, n_children)
    # unchanged faces are copied; the others are rebuilt from templates
    kept = np.flatnonzero(count == 0)
    if len(kept) == len(count):
        return state.replace(positions, state.faces, state.attributes, state.values, state.source)
    if len(kept):
        faces[start[kept]] = state.faces[kept]
        if has_attributes:
            attributes[start[kept]] = state.attributes[kept]
    split = slice(None) if len(kept) == 0 else np.flatnonzero(count > 0)
    fmark, count, start = fmark[split], count[split], start[split]

    # rotate corners: one marked edge → edge 0; two marked → edges 0, 1 (edge 2 unmarked)
    first_marked = np.argmax(fmark, axis=1)
    first_unmarked = np.argmax(~fmark, axis=1)
    shift = np.where(count == 1, first_marked, np.where(count == 2, (first_unmarked + 1) % 3, 0))
    rot = (np.arange(3)[None, :] + shift[:, None]) % 3 if shift.any() else None

    def rotate(a):  # rotated corner k = original corner rot[k]; rotated edge k = original edge rot[k]
        if a is None:
            return None
        a = a[split]
        return a if rot is None else np.take_along_axis(a, rot.reshape(rot.shape + (1,) * (a.ndim - 2)), 1)

    local_v = np.concatenate([rotate(state.faces), mid_index[rotate(eid)]], axis=1)
    values, local_a = state.values, None
    if has_attributes:
        # (n, 6): the corners' attribute rows, then new rows for the face's own edge midpoints
        # (normals stay unnormalised: the result's are normalize(linear interpolation) of the input's)
        corner_a = rotate(state.attributes)
        mids = 0.5 * (values[corner_a] + values[np.roll(corner_a, -1, axis=1)])
        new_rows = len(values) + np.arange(mids.shape[0] * 3, dtype=np.int64).reshape(-1, 3)
        values = np.concatenate([values, mids.reshape(-1, values.shape[1])])
        local_a = np.concatenate([corner_a, new_rows], axis=1)

    # two marked edges: cut the quad c0 m01 m12 c2 along its shorter diagonal (ties: c0–m12)
    pattern = count.copy()
    two = np.flatnonzero(count == 2)
    if len(two):
        lp = positions[local_v[two]]
        diag_a = np.linalg.norm(lp[:, 0] - lp[:, 4], axis=1)
        diag_b = np.linalg.norm(lp[:, 3] - lp[:, 2], axis=1)
        pattern[two[diag_b < diag_a]] = 4
    templates = {1: _T1, 2: _T2_A, 3: _T3, 4: _T2_B}  # 4: the two-edge template cut the other way
    for p, tpl in templates.items():
        sel = np.flatnonzero(pattern == p)
        if len(sel) == 0:
            continue
        whole = len(sel) == len(pattern)
        if whole and p == 3 and len(kept) == 0:
            dst = slice(None)  # every face 1→4 (uniform): the children are already in order
        else:
            dst = (start[sel][:, None] + np.arange(len(tpl))).reshape(-1)
        faces[dst] = (local_v if whole else local_v[sel])[:, tpl].reshape(-1, 3)
        if has_attributes:
            attributes[dst] = (local_a if whole else local_a[sel])[:, tpl].reshape(-1, 3)
    return state.replace(positions, faces, attributes, values, source)


def _check_faces(n: int, max_faces: int) -> None:
    if n > max_faces:
        raise InputError(
            f"tessellate: the result would have {n} triangles, more than max_faces={max_faces}; "
            "use fewer levels or a coarser target"
        )
