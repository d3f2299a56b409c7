"""The triangle-mesh container every part of warpbump shares.

A `Mesh` keeps what baking and shading need and what generic mesh containers tend to weld away:

* ``positions`` (V, 3) float64, object space, one row per *geometric* vertex, shared by all the
  triangles that meet there (so topology and adjacency are explicit);
* ``faces`` (F, 3) int64 indices into ``positions``, counter-clockwise seen from the front;
* ``corner_uvs`` (F, 3, 2) float64 and ``corner_normals`` (F, 3, 3) float64: one value per face
  corner, so UV seams (one position, two UVs) and hard edges (one position, two normals) survive;
* ``face_polygons`` (F,) int64: the index of the source polygon each triangle came from, which
  records the triangulation of quads and n-gons;
* ``corner_tangents`` (F, 3, 4) float64 or None: tangents the file carried (glTF ``TANGENT``),
  unit xyz along +u and the handedness w = ±1 (B = w·N × T), per corner like the normals. They
  describe one UV layout and one set of normals: `Mesh.replace` drops them when either changes.

UVs follow the OBJ/Blender convention: (0, 0) is the bottom-left of the texture, v points up.
Construction validates hard errors (shapes, NaN/inf, index ranges, emptiness) and raises
`InputError`; soft problems (degenerate or zero-UV-area faces) are reported by `diagnose`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..types import MIN_UV_AREA, InputError


@dataclass(eq=False)
class Mesh:
    """A triangle mesh with per-corner UVs and normals. See the module docstring for layout."""

    positions: np.ndarray
    faces: np.ndarray
    corner_uvs: np.ndarray | None = None
    corner_normals: np.ndarray | None = None
    face_polygons: np.ndarray | None = None
    name: str = "mesh"
    metadata: dict = field(default_factory=dict)
    corner_tangents: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        where = f"mesh {self.name!r}"
        if self.positions.ndim != 2 or self.positions.shape[1] != 3:
            raise InputError(f"{where}: positions must have shape (V, 3), got {self.positions.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise InputError(f"{where}: faces must have shape (F, 3), got {self.faces.shape}")
        if len(self.faces) == 0 or len(self.positions) == 0:
            raise InputError(f"{where}: the mesh is empty (no triangles)")
        if not np.isfinite(self.positions).all():
            bad = int(np.count_nonzero(~np.isfinite(self.positions).all(axis=1)))
            raise InputError(f"{where}: {bad} vertex position(s) are NaN or infinite")
        lo, hi = int(self.faces.min()), int(self.faces.max())
        if lo < 0 or hi >= len(self.positions):
            raise InputError(
                f"{where}: face indices must lie in [0, {len(self.positions) - 1}], found [{lo}, {hi}]"
            )
        n = len(self.faces)
        if self.corner_uvs is not None:
            self.corner_uvs = np.ascontiguousarray(self.corner_uvs, dtype=np.float64)
            if self.corner_uvs.shape != (n, 3, 2):
                raise InputError(
                    f"{where}: corner_uvs must have shape ({n}, 3, 2), got {self.corner_uvs.shape}"
                )
            if not np.isfinite(self.corner_uvs).all():
                raise InputError(f"{where}: some texture coordinates are NaN or infinite")
        if self.corner_normals is not None:
            self.corner_normals = np.ascontiguousarray(self.corner_normals, dtype=np.float64)
            if self.corner_normals.shape != (n, 3, 3):
                raise InputError(
                    f"{where}: corner_normals must have shape ({n}, 3, 3), got {self.corner_normals.shape}"
                )
            if not np.isfinite(self.corner_normals).all():
                raise InputError(f"{where}: some normals are NaN or infinite")
            self.corner_normals = _normalize(self.corner_normals)
        if self.face_polygons is None:
            self.face_polygons = np.arange(n, dtype=np.int64)
        else:
            self.face_polygons = np.ascontiguousarray(self.face_polygons, dtype=np.int64)
            if self.face_polygons.shape != (n,):
                raise InputError(f"{where}: face_polygons must have shape ({n},)")
        if self.corner_tangents is not None:
            t = np.asarray(self.corner_tangents, dtype=np.float64)
            if t.shape != (n, 3, 4):
                raise InputError(f"{where}: corner_tangents must have shape ({n}, 3, 4), got {t.shape}")
            if not np.isfinite(t).all():
                raise InputError(f"{where}: some tangents are NaN or infinite")
            # the handedness is a sign: files store ±1, but a w of 0 (seen in the wild) means +1
            sign = np.where(t[..., 3:] < 0.0, -1.0, 1.0)
            self.corner_tangents = np.ascontiguousarray(np.concatenate([_normalize(t[..., :3]), sign], -1))

    # ------------------------------------------------------------------ basic properties
    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def n_vertices(self) -> int:
        return len(self.positions)

    @property
    def n_polygons(self) -> int:
        return len(np.unique(self.face_polygons))

    @property
    def has_uvs(self) -> bool:
        return self.corner_uvs is not None

    @property
    def has_normals(self) -> bool:
        return self.corner_normals is not None

    @property
    def has_tangents(self) -> bool:
        return self.corner_tangents is not None

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (min (3,), max (3,)) of the referenced vertices, object space."""
        used = np.zeros(len(self.positions), dtype=bool)
        used[self.faces.reshape(-1)] = True  # a mask, not np.unique: no sort of every corner
        referenced = self.positions[used]
        return referenced.min(axis=0), referenced.max(axis=0)

    def diagonal(self) -> float:
        """Length of the bounding-box diagonal, in mesh units."""
        lo, hi = self.bounds()
        return float(np.linalg.norm(hi - lo))

    def corner_positions(self) -> np.ndarray:
        """(F, 3, 3) positions of each face corner."""
        return self.positions[self.faces]

    def replace(self, **changes) -> Mesh:
        """A copy with some fields replaced (validated again). The file's tangents belong to its
        positions, faces, UVs and normals: changing any of those drops them, unless the change
        gives ``corner_tangents`` too."""
        if "corner_tangents" not in changes and _TANGENT_INPUTS & changes.keys():
            changes["corner_tangents"] = None
        return dataclasses.replace(self, **changes)

    def select_faces(self, faces: np.ndarray, *, name: str | None = None) -> Mesh:
        """The mesh of the triangles `faces` (indices), in that order, with only the vertices
        they use; per-corner data, polygons and tangents follow their faces."""
        faces = np.asarray(faces, dtype=np.int64)
        if not len(faces):
            raise InputError(f"mesh {self.name!r}: no faces selected")
        used, inverse = np.unique(self.faces[faces], return_inverse=True)

        def pick(corner_data):
            return None if corner_data is None else corner_data[faces]

        return Mesh(
            self.positions[used],
            inverse.reshape(-1, 3),
            pick(self.corner_uvs),
            pick(self.corner_normals),
            self.face_polygons[faces],
            name=self.name if name is None else name,
            metadata={"up": self.metadata["up"]} if "up" in self.metadata else {},
            corner_tangents=pick(self.corner_tangents),
        )

    # ------------------------------------------------------------------ derived geometry
    def face_normals(self) -> np.ndarray:
        """(F, 3) unit geometric normals (right-hand rule on the winding); zero for degenerate faces."""
        p = self.corner_positions()
        return _normalize(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))

    def face_areas(self) -> np.ndarray:
        """(F,) triangle areas in mesh units squared."""
        p = self.corner_positions()
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)

    def uv_signed_areas(self) -> np.ndarray:
        """(F,) signed UV-space areas; negative for mirrored (clockwise in UV) triangles.

        Raises:
            InputError: the mesh has no UVs.
        """
        uv = self.require_uvs()
        e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])

    def corner_angles(self) -> np.ndarray:
        """(F, 3) interior angle in radians at each corner (0 for degenerate corners)."""
        p = self.corner_positions()
        angles = np.zeros((self.n_faces, 3))
        for k in range(3):
            a = _normalize(p[:, (k + 1) % 3] - p[:, k])
            b = _normalize(p[:, (k + 2) % 3] - p[:, k])
            angles[:, k] = np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))
        return angles

    def vertex_normals(self) -> np.ndarray:
        """(V, 3) smooth normals: face normals summed per vertex weighted by the corner angle
        (Thürmer & Wüthrich 1998), normalised (`angle_weighted_normals`)."""
        return angle_weighted_normals(self.positions, self.faces)

    def smooth_corner_normals(self) -> np.ndarray:
        """(F, 3, 3) per-corner copy of `vertex_normals` (the 'averaged' normal bakers cast along)."""
        return self.vertex_normals()[self.faces]

    def shading_normals(self) -> np.ndarray:
        """(F, 3, 3) the file's corner normals when present, else `smooth_corner_normals`."""
        return self.corner_normals if self.corner_normals is not None else self.smooth_corner_normals()

    def require_uvs(self) -> np.ndarray:
        """The corner UVs, or an `InputError` telling the user how to get some."""
        if self.corner_uvs is None:
            raise InputError(
                f"mesh {self.name!r} has no texture coordinates: give it a UV atlas first (`warpbump "
                "bake --auto-uv` unwraps a low mesh with xatlas and saves it beside the maps as "
                "low_unwrapped.obj; in Python, atlas.ensure_uvs(mesh, auto_uv=True))"
            )
        return self.corner_uvs

    def diagnose(self) -> MeshDiagnostics:
        """Soft problems: degenerate faces, faces with (near) zero UV area, unused vertices."""
        f = self.faces
        repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        scale = max(self.diagonal(), np.finfo(np.float64).tiny)
        tiny_area = self.face_areas() <= 1e-14 * scale * scale
        degenerate = np.flatnonzero(repeated | tiny_area)
        zero_uv = np.empty(0, dtype=np.int64)
        mirrored = np.empty(0, dtype=np.int64)
        if self.corner_uvs is not None:
            area = self.uv_signed_areas()
            zero_uv = np.flatnonzero(np.abs(area) <= MIN_UV_AREA)
            mirrored = np.flatnonzero(area < -MIN_UV_AREA)
        used = np.zeros(self.n_vertices, dtype=bool)
        used[f.reshape(-1)] = True
        return MeshDiagnostics(
            degenerate_faces=degenerate,
            zero_uv_area_faces=zero_uv,
            mirrored_uv_faces=mirrored,
            unused_vertices=int(np.count_nonzero(~used)),
        )


def concatenate_meshes(meshes: list[Mesh], *, name: str = "mesh") -> Mesh:
    """One mesh of all the triangles of `meshes`, in order (vertices not welded across them).
    UVs and tangents are kept where every mesh has them; normals where any has them (the others
    contribute their `Mesh.shading_normals`)."""
    if len(meshes) == 1:
        return meshes[0].replace(name=name)
    offsets = np.cumsum([0] + [m.n_vertices for m in meshes[:-1]])

    def joined(field: str):
        values = [getattr(m, field) for m in meshes]
        return None if any(v is None for v in values) else np.concatenate(values)

    normals = None
    if any(m.has_normals for m in meshes):
        normals = np.concatenate([m.shading_normals() for m in meshes])
    return Mesh(
        np.concatenate([m.positions for m in meshes]),
        np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]),
        joined("corner_uvs"),
        normals,
        name=name,
        metadata={"up": meshes[0].metadata["up"]} if "up" in meshes[0].metadata else {},
        corner_tangents=joined("corner_tangents") if normals is not None else None,
    )


_TANGENT_INPUTS = frozenset({"positions", "faces", "corner_uvs", "corner_normals"})


@dataclass(frozen=True)
class MeshDiagnostics:
    """Soft problems of a mesh; every array holds face indices."""

    degenerate_faces: np.ndarray
    zero_uv_area_faces: np.ndarray
    mirrored_uv_faces: np.ndarray
    unused_vertices: int


def angle_weighted_corner_terms(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3, 3) corner angle × unit face normal of every face corner (zero for degenerate
    faces): the terms angle-weighted vertex normals sum (angle = atan2(|e1 × e2|, e1 · e2), which
    stays accurate for needle-thin corners where arccos does not)."""
    pos = np.asarray(positions, dtype=np.float64)
    # (3, F) coordinate rows per corner: whole-row arithmetic instead of np.cross and np.roll on
    # (F, 3, 3) arrays, which were 60 % of the time for a 7 M-triangle micro-mesh
    corner = [pos[faces[:, k]].T for k in range(3)]
    terms = np.empty((len(faces), 3, 3))
    for k in range(3):
        e_next = corner[(k + 1) % 3] - corner[k]  # corner k → k+1
        e_prev = corner[(k + 2) % 3] - corner[k]  # corner k → k−1
        cross = np.stack(
            [
                e_next[1] * e_prev[2] - e_next[2] * e_prev[1],
                e_next[2] * e_prev[0] - e_next[0] * e_prev[2],
                e_next[0] * e_prev[1] - e_next[1] * e_prev[0],
            ]
        )
        length = np.sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2])
        angle = np.arctan2(length, e_next[0] * e_prev[0] + e_next[1] * e_prev[1] + e_next[2] * e_prev[2])
        if k == 0:  # the face's unit normal, from corner 0 as before
            normal = np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)
        terms[:, k, :] = (angle * normal).T
    return terms


def angle_weighted_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit vertex normals: corner-angle-weighted sums of the face normals (zero for a
    vertex used only by degenerate faces)."""
    return unit_vertex_sums(angle_weighted_corner_terms(positions, faces), faces, len(positions))


def unit_vertex_sums(corner_vectors: np.ndarray, faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(V, 3) normalised sums of (F, 3, 3) per-corner vectors over the corners of each vertex
    (zero for a vertex no corner uses, or whose vectors cancel)."""
    w = np.asarray(corner_vectors, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(faces).reshape(-1)
    sums = np.stack([np.bincount(v, weights=w[:, c], minlength=n_vertices) for c in range(3)], axis=1)
    return _normalize(sums)


def _mix64(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser: every input bit reaches every output bit. (A bare odd multiply keeps
    its input's trailing zero bits, and integer or dyadic coordinates — a grid, a box and its
    midpoints — have dozens: nearly every row then shared a hash with another.)"""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def _row_hashes(rows: np.ndarray) -> np.ndarray:
    """(N,) uint64 hash of each row of (N, 3) float64 `rows`, from their bit patterns."""
    bits = rows.view(np.uint64)
    return _mix64(_mix64(_mix64(bits[:, 0]) ^ bits[:, 1]) ^ bits[:, 2])


def weld_positions(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge bit-identical positions.

    Returns:
        (unique (U, 3), inverse (N,)) with ``unique[inverse] == positions``; the unique rows are in
        order of first appearance, so an already-welded array comes back unchanged.
    """
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    # +0.0 and -0.0 compare equal but differ in bytes: canonicalise first.
    canon = positions.reshape(-1, 3) + 0.0
    n = len(canon)
    # Only rows whose 64-bit hash of the bits is shared can be copies of each other: hashing and a
    # value sort are linear-ish, where np.unique(axis=0) sorts every row lexicographically (6 s
    # for a 3.6 M-vertex micro-mesh, which has no copies at all).
    hashed = _row_hashes(canon)
    ordered = np.sort(hashed)
    shared = np.unique(ordered[1:][ordered[1:] == ordered[:-1]])
    representative = np.arange(n)
    if len(shared):
        suspects = np.flatnonzero(np.isin(hashed, shared))
        _, first, inverse = np.unique(canon[suspects], axis=0, return_index=True, return_inverse=True)
        representative[suspects] = suspects[first][inverse.reshape(-1)]  # first row of its copies
    is_first = representative == np.arange(n)
    rank = np.cumsum(is_first) - 1
    return canon[is_first], rank[representative]


def _normalize(v: np.ndarray) -> np.ndarray:
    """Normalise along the last axis; zero vectors stay zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)
