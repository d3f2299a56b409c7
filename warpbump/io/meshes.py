"""Mesh files → `Mesh` and back.

OBJ is read by a small reader of our own because it is the format that carries per-corner data
natively (``f v/vt/vn``) and because we want to choose the triangulation of quads: by default a
quad is split along its shorter UV diagonal (ties: shorter 3-D diagonal), the rule MikkTSpace uses
internally, so tangents computed here match tools that feed quads to MikkTSpace. PLY, STL and
glTF/GLB go through trimesh (loaded with ``process=False`` so nothing is merged or reordered) and
their per-vertex attributes become per-corner ones. Bit-identical positions are welded so every
mesh has explicit topology; UVs and normals stay per corner, so seams and hard edges survive.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from ..geometry.mesh import Mesh, weld_positions
from ..types import InputError, InputWarning
from .files import atomic_outputs, check_input_file

TRIANGULATIONS = ("mikktspace", "fan")


UP_AXES = ("z", "y")
"""The up axes a mesh file may use: warpbump works Z-up; a Y-up file (glTF always, Blender's OBJ
export by default) is turned to Z-up on reading (`load_mesh(up="y")`)."""


def load_mesh(path: str | os.PathLike, *, triangulation: str = "mikktspace", up: str = "z") -> Mesh:
    """Load a mesh file into a `Mesh`.

    Args:
        path: an .obj, .ply, .stl, .glb or .gltf file. Scenes (several meshes, glTF node
            transforms) are flattened into one mesh in the scene's world space.
        triangulation: how OBJ quads are split: "mikktspace" (shorter UV diagonal) or "fan"
            (corner 0 to every other corner, what most exporters do). N-gons are always fanned.
        up: the file's up axis, "z" (kept as it is) or "y" (turned to Z-up: (x, y, z) →
            (x, −z, y), positions and normals, the inverse of Blender's glTF/OBJ Y-up export);
            recorded as ``metadata["up"]``.

    Raises:
        InputError: missing, unreadable or corrupt file; unsupported format; empty mesh;
            NaN/inf vertices; out-of-range indices.
    """
    path = check_input_file(path, MESH_EXTENSIONS, what="mesh")
    if triangulation not in TRIANGULATIONS:
        raise InputError(
            f"unknown triangulation {triangulation!r}; choose one of {', '.join(TRIANGULATIONS)}"
        )
    if up not in UP_AXES:
        raise InputError(f"unknown up axis {up!r}; choose one of {', '.join(UP_AXES)}")
    name = path.stem
    try:
        mesh = MESH_FORMATS[path.suffix.lower()][0](path, name, triangulation)
    except InputError:
        raise
    except (ValueError, IndexError, KeyError, TypeError, OSError, UnicodeDecodeError, AttributeError) as exc:
        raise InputError(f"cannot read mesh {path}: {_one_line(exc)}") from exc
    if up == "y":
        mesh = _y_up_to_z_up(mesh)
    mesh = _repair_zero_normals(mesh)
    mesh.metadata["source"] = str(path)
    mesh.metadata["up"] = up
    for message in mesh.metadata.get("warnings", []):
        warnings.warn(f"{path.name}: {message}", InputWarning, stacklevel=2)
    return mesh


def _repair_zero_normals(mesh: Mesh) -> Mesh:
    """The file's normals with every zero one (``vn 0 0 0``: no direction to normalise) replaced
    by the smooth vertex normal there, and a warning saying how many; unchanged without any."""
    normals = mesh.corner_normals
    if normals is None:
        return mesh
    zero = ~np.any(normals != 0.0, axis=-1)
    if not zero.any():
        return mesh
    fixed = np.where(zero[..., None], mesh.smooth_corner_normals(), normals)
    repaired = mesh.replace(corner_normals=fixed, corner_tangents=mesh.corner_tangents)
    note = f"{int(zero.sum())} face corner(s) have a zero normal: replaced by the smooth vertex normal"
    repaired.metadata["warnings"] = [*mesh.metadata.get("warnings", []), note]
    return repaired


def save_mesh(mesh: Mesh, path: str | os.PathLike, *, up: str = "z") -> Path:
    """Write `mesh` to .obj (per-corner UVs and normals kept as they are), or to .ply / .glb /
    .gltf / .stl through trimesh (corners with distinct attributes become distinct vertices).
    Tangents (`Mesh.corner_tangents`) are written to .glb as glTF ``TANGENT``; the other formats
    have no place for them.

    Args:
        up: the file's up axis: "z" (as the mesh is) or "y" (turned back from warpbump's Z-up,
            (x, y, z) → (x, z, −y), the inverse of `load_mesh(up="y")`).

    The write is atomic: on failure no partial file is left behind.
    """
    return save_meshes([(mesh, path)], up=up)[0]


def save_meshes(items: list[tuple[Mesh, str | os.PathLike]], *, up: str = "z") -> list[Path]:
    """`save_mesh` for meshes that belong together (a cage's two shells): all are written, or
    on a failure none (`io.files.atomic_outputs`)."""
    paths = [Path(p) for _, p in items]
    for path in paths:
        if path.suffix.lower() not in MESH_EXTENSIONS:
            raise InputError(
                f"cannot write {path}: unsupported mesh format {path.suffix or '(none)'}; use one of "
                f"{', '.join(MESH_EXTENSIONS)}"
            )
    if up not in UP_AXES:
        raise InputError(f"unknown up axis {up!r}; choose one of {', '.join(UP_AXES)}")
    with atomic_outputs(paths) as temps:
        for (mesh, _), path, tmp in zip(items, paths, temps, strict=True):
            if up == "y":
                mesh = _turn(mesh, _Z_UP_TO_Y_UP)
            ext = path.suffix.lower()
            MESH_FORMATS[ext][1](mesh, tmp, ext)
    return paths


# ---------------------------------------------------------------------------------------- OBJ
_OBJ_ARITY = {"v": 3, "vt": 1, "vn": 3}  # the fewest numbers each record needs


def _load_obj(path: Path, name: str, triangulation: str) -> Mesh:
    positions, uvs, normals = [], [], []
    polygons: list[list[tuple[int, int, int]]] = []
    part_names: list[str] = []  # `o` (else `g`) names, in order of first appearance
    polygon_part: list[int] = []
    current = -1  # faces before any `o`/`g` line belong to an unnamed part
    with open(path, encoding="utf-8-sig", errors="strict") as fh:  # -sig: a byte-order mark is text
        for lineno, line in enumerate(fh, start=1):
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            try:
                if tag in _OBJ_ARITY and len(parts) <= _OBJ_ARITY[tag]:
                    raise ValueError(f"'{tag}' needs {_OBJ_ARITY[tag]} numbers, got {len(parts) - 1}")
                if tag == "v":
                    positions.append((float(parts[1]), float(parts[2]), float(parts[3])))
                elif tag == "vt":
                    uvs.append((float(parts[1]), float(parts[2]) if len(parts) > 2 else 0.0))
                elif tag == "vn":
                    normals.append((float(parts[1]), float(parts[2]), float(parts[3])))
                elif tag == "f":
                    corners = [_obj_corner(tok, len(positions), len(uvs), len(normals)) for tok in parts[1:]]
                    if len(corners) < 3:
                        raise ValueError("a face needs at least 3 corners")
                    polygons.append(corners)
                    if current < 0:
                        part_names.append(name)
                        current = len(part_names) - 1
                    polygon_part.append(current)
                elif tag in ("o", "g") and len(parts) > 1:
                    part = " ".join(parts[1:])
                    if part not in part_names:
                        part_names.append(part)
                    current = part_names.index(part)
            except (ValueError, IndexError) as exc:
                raise InputError(f"cannot read mesh {path}: line {lineno}: {_one_line(exc)}") from exc
    if not polygons:
        raise InputError(f"mesh {path} has no faces")
    corners = np.array([c for poly in polygons for c in poly], dtype=np.int64)  # (K, 3) v, vt, vn
    sizes = np.array([len(p) for p in polygons], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    pos = np.array(positions, dtype=np.float64).reshape(-1, 3)
    uv_table = np.array(uvs, dtype=np.float64).reshape(-1, 2)
    tri_corner, tri_polygon = _triangulate(sizes, starts, corners, pos, uv_table, triangulation)

    has_uv = bool((corners[:, 1] >= 0).all()) and len(uv_table) > 0
    has_n = bool((corners[:, 2] >= 0).all()) and len(normals) > 0
    welded, inverse = weld_positions(pos) if len(pos) else (pos, np.zeros(0, np.int64))
    faces = inverse[corners[tri_corner, 0]]
    corner_uvs = uv_table[corners[tri_corner, 1]] if has_uv else None
    corner_normals = np.array(normals, dtype=np.float64)[corners[tri_corner, 2]] if has_n else None
    mesh = Mesh(welded, faces, corner_uvs, corner_normals, tri_polygon, name=name)
    mesh.metadata["polygon_sizes"] = sizes
    _record_parts(mesh, part_names, np.asarray(polygon_part, dtype=np.int64)[tri_polygon])
    if (corners[:, 1] >= 0).any() and not has_uv:
        mesh.metadata["warnings"] = ["some faces have texture coordinates and some do not; UVs ignored"]
    return mesh


def _obj_corner(token: str, nv: int, nt: int, nn: int) -> tuple[int, int, int]:
    """'v', 'v/vt', 'v//vn' or 'v/vt/vn' (1-based; negative = relative to the end) → 0-based
    (v, vt, vn), -1 where absent."""
    fields = token.split("/")
    out = []
    for k, count in enumerate((nv, nt, nn)):
        text = fields[k] if k < len(fields) else ""
        if not text:
            if k == 0:
                raise ValueError(f"face corner {token!r} has no vertex index")
            out.append(-1)
            continue
        i = int(text)
        i = i - 1 if i > 0 else count + i
        if not 0 <= i < count:
            raise ValueError(f"face corner {token!r} refers to an element that does not exist")
        out.append(i)
    return out[0], out[1], out[2]


def _triangulate(sizes, starts, corners, pos, uv_table, triangulation):
    """Split polygons into triangles. Returns (corner index per triangle corner (T, 3) into
    ``corners``, source polygon per triangle (T,))."""
    tris, owner = [], []
    for poly, (start, size) in enumerate(zip(starts.tolist(), sizes.tolist(), strict=True)):
        idx = list(range(start, start + size))
        if size == 4 and triangulation == "mikktspace" and _quad_split_13(corners[idx], pos, uv_table):
            tris += [(idx[0], idx[1], idx[3]), (idx[1], idx[2], idx[3])]
        else:
            tris += [(idx[0], idx[k], idx[k + 1]) for k in range(1, size - 1)]
        owner += [poly] * (size - 2)
    return np.array(tris, dtype=np.int64), np.array(owner, dtype=np.int64)


def _quad_split_13(quad_corners: np.ndarray, pos: np.ndarray, uv_table: np.ndarray) -> bool:
    """MikkTSpace's quad rule: split along 1-3 when that UV diagonal is shorter (ties: the 3-D
    diagonal decides; if that ties too, 0-2)."""
    if (quad_corners[:, 1] >= 0).all() and len(uv_table):
        t = uv_table[quad_corners[:, 1]].astype(np.float32)
        d02, d13 = np.sum((t[2] - t[0]) ** 2), np.sum((t[3] - t[1]) ** 2)
        if d02 != d13:
            return bool(d13 < d02)
    p = pos[quad_corners[:, 0]].astype(np.float32)
    return bool(np.sum((p[3] - p[1]) ** 2) < np.sum((p[2] - p[0]) ** 2))


def _format_obj(mesh: Mesh) -> str:
    lines = [f"# warpbump mesh {mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} triangles"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.positions]
    face_vt = face_vn = None
    if mesh.corner_uvs is not None:
        table, face_vt = np.unique(mesh.corner_uvs.reshape(-1, 2), axis=0, return_inverse=True)
        lines += [f"vt {u:.9g} {v:.9g}" for u, v in table]
        face_vt = face_vt.reshape(-1, 3) + 1
    if mesh.corner_normals is not None:
        table, face_vn = np.unique(mesh.corner_normals.reshape(-1, 3), axis=0, return_inverse=True)
        lines += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in table]
        face_vn = face_vn.reshape(-1, 3) + 1
    faces = mesh.faces + 1
    names, face_parts = mesh.metadata.get("part_names"), mesh.metadata.get("face_parts")
    named = bool(names) and face_parts is not None and len(face_parts) == mesh.n_faces and len(names) > 1
    part = -1
    for f in range(mesh.n_faces):
        if named and face_parts[f] != part:  # the file's named objects survive a save
            part = int(face_parts[f])
            lines.append(f"o {names[part]}")
        corner = []
        for k in range(3):
            v = str(faces[f, k])
            if face_vt is not None and face_vn is not None:
                v += f"/{face_vt[f, k]}/{face_vn[f, k]}"
            elif face_vt is not None:
                v += f"/{face_vt[f, k]}"
            elif face_vn is not None:
                v += f"//{face_vn[f, k]}"
            corner.append(v)
        lines.append("f " + " ".join(corner))
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------- trimesh formats
def _load_with_trimesh(path: Path, name: str) -> Mesh:
    import trimesh

    try:
        if path.suffix.lower() in (".glb", ".gltf"):
            loaded = _load_gltf_keeping_uvs(path)
        else:
            loaded = trimesh.load(str(path), process=False)
    except InputError:
        raise
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise InputError(f"cannot read mesh {path}: {_one_line(exc)}") from exc
    if isinstance(loaded, trimesh.Scene):
        parts = [g for g in _scene_meshes(loaded)]
    elif isinstance(loaded, trimesh.Trimesh):
        loaded._wb_part = name
        parts = [loaded]
    else:
        parts = []
    parts = [p for p in parts if len(p.faces)]
    part_names = list(dict.fromkeys(p._wb_part for p in parts))  # instances of one name: one part
    face_parts = (
        np.concatenate([np.full(len(p.faces), part_names.index(p._wb_part)) for p in parts])
        if parts
        else None
    )
    if not parts:
        raise InputError(f"mesh {path} has no triangles")
    positions, faces, uvs, normals, tangents = [], [], [], [], []
    offset = 0
    all_uv = all(_uv_of(p) is not None for p in parts)
    all_n = all(_file_normals(p) is not None for p in parts)
    # a tangent frame needs its UVs and normals (glTF requires NORMAL beside TANGENT)
    all_t = all_uv and all_n and all(_file_tangents(p) is not None for p in parts)
    for p in parts:
        v = np.asarray(p.vertices, dtype=np.float64)
        f = np.asarray(p.faces, dtype=np.int64)
        if f.size and (f.min() < 0 or f.max() >= len(v)):  # before any indexing wraps a −1 around
            raise InputError(
                f"mesh {path}: face indices must lie in [0, {len(v) - 1}], found [{f.min()}, {f.max()}]"
            )
        positions.append(v)
        faces.append(f + offset)
        if all_uv:
            uvs.append(_uv_of(p)[f])
        if all_n:
            normals.append(_file_normals(p)[f])
        if all_t:
            tangents.append(_file_tangents(p)[f])
        offset += len(v)
    pos = np.concatenate(positions)
    face_idx = np.concatenate(faces)
    if not np.isfinite(pos).all():
        bad = int(np.count_nonzero(~np.isfinite(pos).all(axis=1)))
        raise InputError(f"mesh {path}: {bad} vertex position(s) are NaN or infinite")
    welded, inverse = weld_positions(pos)
    mesh = Mesh(
        welded,
        inverse[face_idx],
        np.concatenate(uvs) if all_uv else None,
        np.concatenate(normals) if all_n else None,
        name=name,
        corner_tangents=np.concatenate(tangents) if all_t else None,
    )
    _record_parts(mesh, part_names, face_parts)
    return mesh


def _record_parts(mesh: Mesh, names: list[str], face_parts: np.ndarray) -> None:
    """Keep which named object (OBJ ``o``/``g``, glTF node) each triangle came from, for
    `mesh_parts`: ``metadata["part_names"]`` and ``metadata["face_parts"]`` (F,) indices."""
    mesh.metadata["part_names"] = list(names)
    mesh.metadata["face_parts"] = np.asarray(face_parts, dtype=np.int64)


def mesh_parts(mesh: Mesh) -> list[Mesh]:
    """The named objects a mesh file held (`load_mesh` records them), each as a mesh of its own
    triangles named after it; one part, the mesh itself, when the file had no names to tell."""
    names = mesh.metadata.get("part_names")
    face_parts = mesh.metadata.get("face_parts")
    if not names or face_parts is None or len(face_parts) != mesh.n_faces or len(names) == 1:
        return [mesh]
    return [mesh.select_faces(np.flatnonzero(face_parts == k), name=n) for k, n in enumerate(names)]


# Y-up → Z-up, (x, y, z) → (x, −z, y), and back: rotations about x by ±90°
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_Z_UP_TO_Y_UP = _Y_UP_TO_Z_UP.T


def _y_up_to_z_up(mesh: Mesh) -> Mesh:
    """The mesh turned from Y-up to Z-up: (x, y, z) → (x, −z, y)."""
    return _turn(mesh, _Y_UP_TO_Z_UP)


def _turn(mesh: Mesh, rotation: np.ndarray) -> Mesh:
    """The mesh rotated by the (3, 3) `rotation` (so faces keep their winding and UVs their
    meaning): positions, file normals and tangents (whose handedness a rotation keeps)."""
    normals = None if mesh.corner_normals is None else mesh.corner_normals @ rotation.T
    tangents = mesh.corner_tangents
    if tangents is not None:
        tangents = np.concatenate([tangents[..., :3] @ rotation.T, tangents[..., 3:]], axis=-1)
    return mesh.replace(
        positions=mesh.positions @ rotation.T, corner_normals=normals, corner_tangents=tangents
    )


_GLB_MAGIC, _GLB_JSON = 0x46546C67, 0x4E4F534A
# trimesh reads and writes only the glTF attributes it knows, and any other whose name starts
# with "_" as a custom one: TANGENT travels through it under this name
_TRIMESH_TANGENT = "_TANGENT"


def _load_gltf_keeping_uvs(path: Path):
    """trimesh's glTF/GLB reader, except that a primitive with TEXCOORD_0 but no material (an
    untextured export: Blender's default for an object without one) keeps its UVs (trimesh reads
    TEXCOORD_0 only with a material, so such primitives are given a plain default one first), and
    that TANGENT is kept (renamed so that trimesh reads it as a custom vertex attribute)."""
    import io
    import json

    import trimesh

    data = path.read_bytes()
    is_glb = path.suffix.lower() == ".glb"
    tree = _glb_json(data, path) if is_glb else json.loads(data)
    changed = _give_uv_primitives_a_material(tree)
    changed |= _rename_attribute(tree, "TANGENT", _TRIMESH_TANGENT)
    if not changed:
        return trimesh.load(str(path), process=False)
    if is_glb:
        return trimesh.load(io.BytesIO(_glb_with_json(data, tree)), file_type="glb", process=False)
    resolver = trimesh.resolvers.FilePathResolver(str(path))  # its buffers sit beside it
    return trimesh.load(
        io.BytesIO(json.dumps(tree).encode()), file_type="gltf", resolver=resolver, process=False
    )


def _glb_json(data: bytes, path) -> dict:
    """The JSON chunk of a GLB file's bytes."""
    import json
    import struct

    if len(data) < 20 or struct.unpack_from("<I", data, 0)[0] != _GLB_MAGIC:
        raise InputError(f"cannot read mesh {path}: not a GLB file (bad header)")
    length, kind = struct.unpack_from("<II", data, 12)
    if kind != _GLB_JSON or 20 + length > len(data):
        raise InputError(f"cannot read mesh {path}: its first GLB chunk is not JSON")
    return json.loads(data[20 : 20 + length])


def _glb_with_json(data: bytes, tree: dict) -> bytes:
    """GLB bytes `data` with its JSON chunk replaced by `tree` (the binary chunk kept)."""
    import json
    import struct

    (length,) = struct.unpack_from("<I", data, 12)
    chunk = json.dumps(tree, separators=(",", ":")).encode()
    chunk += b" " * (-len(chunk) % 4)  # chunks are 4-byte aligned, JSON padded with spaces
    body = struct.pack("<II", len(chunk), _GLB_JSON) + chunk + data[20 + length :]
    return struct.pack("<III", _GLB_MAGIC, 2, 12 + len(body)) + body


def _rename_attribute(tree: dict, old: str, new: str) -> bool:
    """Rename vertex attribute `old` to `new` in every primitive (in place); whether any had it."""
    found = False
    for m in tree.get("meshes", []):
        for p in m.get("primitives", []):
            attributes = p.get("attributes", {})
            if old in attributes:
                attributes[new] = attributes.pop(old)
                found = True
    return found


def _give_uv_primitives_a_material(tree: dict) -> bool:
    """Give every primitive with TEXCOORD_0 and no material a new plain material (in place);
    whether any needed one."""
    missing = [
        p
        for m in tree.get("meshes", [])
        for p in m.get("primitives", [])
        if "TEXCOORD_0" in p.get("attributes", {}) and "material" not in p
    ]
    if not missing:
        return False
    materials = tree.setdefault("materials", [])
    materials.append({"name": "warpbump_default", "pbrMetallicRoughness": {}})
    for p in missing:
        p["material"] = len(materials) - 1
    return True


def _scene_meshes(scene):
    """Every mesh instance of a trimesh Scene, transformed into world space."""
    import trimesh

    out = []
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry[geom_name]
        if not isinstance(geom, trimesh.Trimesh):
            continue
        uv, normals, tangents = _uv_of(geom), _file_normals(geom), _file_tangents(geom)
        g = trimesh.Trimesh(geom.vertices.copy(), geom.faces.copy(), process=False)
        g.apply_transform(transform)
        if uv is not None:
            g.visual = trimesh.visual.TextureVisuals(uv=uv)
        if normals is not None:
            rot = np.linalg.inv(transform[:3, :3]).T  # normals transform by the inverse transpose
            g._wb_normals = normals @ rot.T
        g._wb_part = str(node)
        if tangents is not None:
            # tangents are directions along the surface: they transform as positions do; a
            # mirroring transform also flips the handedness, as N × T flips against B
            linear = transform[:3, :3]
            flip = 1.0 if np.linalg.det(linear) >= 0 else -1.0
            g._wb_tangents = np.hstack([tangents[:, :3] @ linear.T, flip * tangents[:, 3:4]])
        out.append(g)
    return out


def _uv_of(tm) -> np.ndarray | None:
    uv = getattr(tm.visual, "uv", None)
    if uv is None or len(uv) != len(tm.vertices):
        return None
    return np.asarray(uv, dtype=np.float64)


def _file_normals(tm) -> np.ndarray | None:
    """Vertex normals stored in the file, or None. trimesh computes normals lazily when asked, so
    we look at what the loader put in its cache instead of asking (which would invent them)."""
    n = getattr(tm, "_wb_normals", None)
    if n is None:
        n = tm._cache.cache.get("vertex_normals")
    if n is None or len(n) != len(tm.vertices):
        return None
    return np.asarray(n, dtype=np.float64)


def _file_tangents(tm) -> np.ndarray | None:
    """(V, 4) tangents the glTF file stored (read as trimesh's custom attribute), or None."""
    t = getattr(tm, "_wb_tangents", None)
    if t is None:
        t = getattr(tm, "vertex_attributes", {}).get(_TRIMESH_TANGENT)
    if t is None or len(t) != len(tm.vertices) or np.ndim(t) != 2 or np.shape(t)[1] != 4:
        return None
    return np.asarray(t, dtype=np.float64)


def _to_trimesh(mesh: Mesh):
    """Split corners into unique (position, uv, normal, tangent) vertices for vertex-attribute
    formats; tangents go into trimesh's custom attribute `_TRIMESH_TANGENT`."""
    import trimesh

    keys = [mesh.faces.reshape(-1, 1).astype(np.float64)]
    for corner_values in (mesh.corner_uvs, mesh.corner_normals, mesh.corner_tangents):
        if corner_values is not None:
            keys.append(corner_values.reshape(len(keys[0]), -1))
    _, first, inverse = np.unique(np.hstack(keys), axis=0, return_index=True, return_inverse=True)
    flat_vertex = mesh.faces.reshape(-1)[first]
    tm = trimesh.Trimesh(
        mesh.positions[flat_vertex],
        inverse.reshape(-1, 3),
        vertex_normals=mesh.corner_normals.reshape(-1, 3)[first] if mesh.corner_normals is not None else None,
        process=False,
    )
    if mesh.corner_uvs is not None:
        # a plain material: trimesh's default one would embed a placeholder texture image
        material = trimesh.visual.material.PBRMaterial(name=mesh.name)
        tm.visual = trimesh.visual.TextureVisuals(uv=mesh.corner_uvs.reshape(-1, 2)[first], material=material)
    if mesh.corner_tangents is not None:
        tm.vertex_attributes[_TRIMESH_TANGENT] = mesh.corner_tangents.reshape(-1, 4)[first].astype(np.float32)
    return tm


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


# ------------------------------------------------------------------------------ the formats


def _save_obj(mesh: Mesh, tmp: Path, ext: str) -> None:
    tmp.write_text(_format_obj(mesh))


def _load_trimesh_format(path: Path, name: str, triangulation: str) -> Mesh:
    return _load_with_trimesh(path, name)  # trimesh triangulates polygons itself


def _save_trimesh_format(mesh: Mesh, tmp: Path, ext: str) -> None:
    tm = _to_trimesh(mesh)
    if ext == ".glb" and mesh.corner_tangents is not None:
        import trimesh

        data = trimesh.exchange.gltf.export_glb(tm)
        tree = _glb_json(data, tmp)
        _rename_attribute(tree, _TRIMESH_TANGENT, "TANGENT")  # the glTF name of what it holds
        tmp.write_bytes(_glb_with_json(data, tree))
        return
    tm.export(str(tmp), file_type=ext[1:])


MESH_FORMATS = {
    ".obj": (_load_obj, _save_obj),
    ".ply": (_load_trimesh_format, _save_trimesh_format),
    ".stl": (_load_trimesh_format, _save_trimesh_format),
    ".glb": (_load_trimesh_format, _save_trimesh_format),
    ".gltf": (_load_trimesh_format, _save_trimesh_format),
}
"""(load, save) per file extension: load(path, name, triangulation) -> Mesh and
save(mesh, temporary path, extension). A new format is one row (and its functions); the CLI's
help, the scene format's checks and both functions follow it."""
MESH_EXTENSIONS = tuple(MESH_FORMATS)
