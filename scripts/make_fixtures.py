"""Write the small mesh files of `tests/fixtures/blender/`: stand-ins for what Blender 5's default
exporters write, made here because Blender is not available to the project's machines.

Each is a low mesh of two shapes real assets have, built as Blender holds them (quads, per-corner
UVs and normals) and written byte by byte the way Blender's exporter lays the format out — not
through warpbump's or trimesh's writers, so that reading them tests the readers against files
they did not make:

* ``sphere_quads_yup.obj`` — a smooth UV sphere of quads (triangle fans at the poles), Y-up
  (Blender's OBJ default: forward −Z, up Y), ``o``, ``vt``, ``vn`` per corner, ``s 1``;
* ``box_hard_yup.obj`` — a cube of quads with every edge hard (split normals), one UV chart per
  face, Y-up;
* ``sphere_quads_zup.ply`` — the sphere as ASCII PLY, Z-up (Blender's PLY default), quads kept,
  vertices split per UV and normal, UVs as ``s``/``t``;
* ``sphere_tris_yup.glb`` — the sphere triangulated along the quads' other diagonal (a fan from
  corner 0), no material (an untextured object), with ``TANGENT`` computed on the quads (MikkTSpace
  splitting them along their shorter UV diagonal, as Blender computes tangents before it
  triangulates), so the file's tangents differ from MikkTSpace's of its own triangles at some
  corners, as the Blender files of issue 21 did;
* ``sphere_tris_yup_material.glb`` — the same with a plain material.

    python scripts/make_fixtures.py [--out tests/fixtures/blender]
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

RINGS, SEGMENTS = 8, 12


def quad_sphere():
    """(positions (V, 3), polygons [list of vertex index lists], corner uvs [list of (k, 2)]):
    a unit UV sphere, Z-up, longitude → u, latitude → v, quads between rings and triangle fans
    at the poles; the seam's corners take u = 1."""
    pos = [(0.0, 0.0, 1.0)]
    for i in range(1, RINGS):
        theta = np.pi * i / RINGS
        for j in range(SEGMENTS):
            phi = 2 * np.pi * j / SEGMENTS
            pos.append((np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)))
    pos.append((0.0, 0.0, -1.0))
    pos = np.array(pos)
    # an irregular tessellation, as a modelled mesh has (a regular sphere's quads are so symmetric
    # that either split gives the same tangents): ring vertices moved along the sphere
    jitter = np.random.default_rng(5).uniform(-0.25, 0.25, (len(pos) - 2, 3)) * (np.pi / RINGS)
    pos[1:-1] += jitter - np.einsum("ij,ij->i", jitter, pos[1:-1])[:, None] * pos[1:-1]
    pos /= np.linalg.norm(pos, axis=1, keepdims=True)
    south = len(pos) - 1

    def ring(i, j):
        return 1 + (i - 1) * SEGMENTS + j % SEGMENTS

    polygons, uvs = [], []
    for j in range(SEGMENTS):
        u0, u1 = j / SEGMENTS, (j + 1) / SEGMENTS
        polygons.append([0, ring(1, j), ring(1, j + 1)])
        uvs.append([((u0 + u1) / 2, 1.0), (u0, 1 - 1 / RINGS), (u1, 1 - 1 / RINGS)])
        for i in range(1, RINGS - 1):
            v0, v1 = 1 - i / RINGS, 1 - (i + 1) / RINGS
            polygons.append([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)])
            uvs.append([(u0, v0), (u0, v1), (u1, v1), (u1, v0)])
        v = 1 / RINGS
        polygons.append([ring(RINGS - 1, j), south, ring(RINGS - 1, j + 1)])
        uvs.append([(u0, v), ((u0 + u1) / 2, 0.0), (u1, v)])
    return pos, polygons, [np.array(u) for u in uvs]


def quad_box():
    """A unit cube (side 1) of six quads, each its own chart in a 3 × 2 grid, every edge hard."""
    pos, polygons, uvs, normals = [], [], [], []
    for k, (axis, sign) in enumerate([(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]):
        n = np.zeros(3)
        n[axis] = sign
        t = np.roll(np.abs(n), 1) * sign
        b = np.cross(n, t)
        base = len(pos)
        pos += [0.5 * (n + s * t + r * b) for s, r in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        col, row = k % 3, k // 3
        u0, v0 = col / 3 + 0.02, row / 2 + 0.02
        polygons.append([base, base + 1, base + 2, base + 3])
        uvs.append(np.array([(u0, v0), (u0 + 0.29, v0), (u0 + 0.29, v0 + 0.46), (u0, v0 + 0.46)]))
        normals.append(np.tile(n, (4, 1)))
    return np.array(pos), polygons, uvs, normals


def y_up(v: np.ndarray) -> np.ndarray:
    """Blender's Y-up export of Z-up data: (x, y, z) → (x, z, −y)."""
    return np.stack([v[..., 0], v[..., 2], -v[..., 1]], axis=-1)


def write_obj(path, name, pos, polygons, uvs, normals, smooth: bool) -> None:
    lines = ["# Blender 5.0.1 (stand-in written by scripts/make_fixtures.py)", "# www.blender.org"]
    lines += [f"o {name}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in y_up(pos)]
    table_n, index_n = np.unique(np.round(y_up(np.concatenate(normals)), 4), axis=0, return_inverse=True)
    lines += [f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in table_n]
    table_t, index_t = np.unique(np.round(np.concatenate(uvs), 6), axis=0, return_inverse=True)
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in table_t]
    lines.append(f"s {1 if smooth else 0}")
    k = 0
    for poly in polygons:
        corners = []
        for v in poly:
            corners.append(f"{v + 1}/{index_t[k] + 1}/{index_n[k] + 1}")
            k += 1
        lines.append("f " + " ".join(corners))
    path.write_text("\n".join(lines) + "\n")


def write_ply(path, pos, polygons, uvs, normals) -> None:
    """ASCII PLY, Z-up, one vertex per distinct (position, normal, uv) corner, quads kept."""
    rows, faces, seen = [], [], {}
    for poly, uv, nrm in zip(polygons, uvs, normals, strict=True):
        face = []
        for v, t, n in zip(poly, uv, nrm, strict=True):
            key = (v, *np.round(t, 6), *np.round(n, 4))
            if key not in seen:
                seen[key] = len(rows)
                rows.append((*pos[v], *n, *t))
            face.append(seen[key])
        faces.append(face)
    head = [
        "ply",
        "format ascii 1.0",
        "comment Created in Blender version 5.0.1 (stand-in written by scripts/make_fixtures.py)",
        f"element vertex {len(rows)}",
        *[f"property float {p}" for p in ("x", "y", "z", "nx", "ny", "nz", "s", "t")],
        f"element face {len(faces)}",
        "property list uchar uint vertex_indices",
        "end_header",
    ]
    body = [" ".join(f"{x:.6f}" for x in r) for r in rows] + [
        f"{len(f)} " + " ".join(map(str, f)) for f in faces
    ]
    path.write_text("\n".join(head + body) + "\n")


def write_glb(path, name, pos, polygons, uvs, normals, tangents, material: bool) -> None:
    """GLB with one node and one primitive: vertices per corner of a fan triangulation (corner
    0 to each other), POSITION / NORMAL / TEXCOORD_0 (v flipped: glTF's origin is top-left) /
    TANGENT, Y-up, little-endian float32 and uint32 indices."""
    p, n, t, tan, index = [], [], [], [], []
    for poly, uv, nrm, tg in zip(polygons, uvs, normals, tangents, strict=True):
        base = len(p)
        for k, v in enumerate(poly):
            p.append(y_up(pos[v]))
            n.append(y_up(nrm[k]))
            t.append((uv[k][0], 1.0 - uv[k][1]))
            tan.append((*y_up(tg[k][:3]), tg[k][3]))
        index += [(base, base + k, base + k + 1) for k in range(1, len(poly) - 1)]
    arrays = [np.array(a, np.float32) for a in (p, n, t, tan)] + [np.array(index, np.uint32).reshape(-1)]
    blob, views, accessors = b"", [], []
    kinds = [("VEC3", 5126), ("VEC3", 5126), ("VEC2", 5126), ("VEC4", 5126), ("SCALAR", 5125)]
    for a, (kind, component) in zip(arrays, kinds, strict=True):
        data = a.tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        accessor = {"bufferView": len(views) - 1, "componentType": component, "count": len(a), "type": kind}
        if kind == "VEC3" and len(accessors) == 0:
            accessor.update(min=a.min(axis=0).tolist(), max=a.max(axis=0).tolist())
        accessors.append(accessor)
        blob += data + b"\0" * (-len(data) % 4)
    primitive = {"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "TANGENT": 3}, "indices": 4}
    tree = {
        "asset": {
            "generator": "Khronos glTF Blender I/O v5.0 (stand-in: scripts/make_fixtures.py)",
            "version": "2.0",
        },
        "scene": 0,
        "scenes": [{"name": "Scene", "nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"name": name, "primitives": [primitive]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    if material:
        tree["materials"] = [{"name": "Material", "pbrMetallicRoughness": {"metallicFactor": 0.0}}]
        primitive["material"] = 0
    chunk = json.dumps(tree, separators=(",", ":")).encode()
    chunk += b" " * (-len(chunk) % 4)
    body = (
        struct.pack("<II", len(chunk), 0x4E4F534A) + chunk + struct.pack("<II", len(blob), 0x004E4942) + blob
    )
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)


def quad_tangents(pos, polygons, uvs, normals):
    """MikkTSpace tangents computed on the quads (warpbump's port, splitting each quad along its
    shorter UV diagonal as MikkTSpace does), per polygon corner."""
    from warpbump.geometry.mesh import Mesh
    from warpbump.geometry.tangents import mikktspace_tangents

    faces, face_uv, face_n, owner = [], [], [], []
    for k, (poly, uv, nrm) in enumerate(zip(polygons, uvs, normals, strict=True)):
        if len(poly) == 4:
            split = _shorter_uv_diagonal_13(uv, pos[poly])
            tris = [(0, 1, 3), (1, 2, 3)] if split else [(0, 1, 2), (0, 2, 3)]
        else:
            tris = [(0, 1, 2)]
        for tri in tris:
            faces.append([poly[i] for i in tri])
            face_uv.append(uv[list(tri)])
            face_n.append(nrm[list(tri)])
            owner.append((k, tri))
    mesh = Mesh(pos, np.array(faces), np.array(face_uv), np.array(face_n))
    t = mikktspace_tangents(mesh)
    out = [np.zeros((len(p), 4)) for p in polygons]
    for (k, tri), ft in zip(owner, t, strict=True):
        for c, i in enumerate(tri):
            out[k][i] = ft[c]
    return out


def _shorter_uv_diagonal_13(uv, p) -> bool:
    """MikkTSpace's quad rule: split along 1-3 when that UV diagonal is shorter (ties: 3-D)."""
    t = np.asarray(uv, np.float32)
    d02, d13 = np.sum((t[2] - t[0]) ** 2), np.sum((t[3] - t[1]) ** 2)
    if d02 != d13:
        return bool(d13 < d02)
    q = np.asarray(p, np.float32)
    return bool(np.sum((q[3] - q[1]) ** 2) < np.sum((q[2] - q[0]) ** 2))


def main() -> None:
    from pathlib import Path

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--out", default=os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "blender")
    )
    out = Path(ap.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    pos, polygons, uvs = quad_sphere()
    normals = [pos[p] for p in polygons]  # smooth: the sphere's own normals
    write_obj(out / "sphere_quads_yup.obj", "Sphere_low", pos, polygons, uvs, normals, smooth=True)
    write_ply(out / "sphere_quads_zup.ply", pos, polygons, uvs, normals)
    tangents = quad_tangents(pos, polygons, uvs, normals)
    for name, material in (("sphere_tris_yup.glb", False), ("sphere_tris_yup_material.glb", True)):
        write_glb(out / name, "Sphere_low", pos, polygons, uvs, normals, tangents, material)
    bpos, bpolys, buvs, bnormals = quad_box()
    write_obj(out / "box_hard_yup.obj", "Box_low", bpos, bpolys, buvs, bnormals, smooth=False)
    for f in sorted(out.iterdir()):
        print(f"{f}: {f.stat().st_size} bytes")


if __name__ == "__main__":
    main()
