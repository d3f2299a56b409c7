"""The parts of a high mesh an ID map colours: its file's named objects where it has several
(`warpbump.io.meshes.mesh_parts` records them), else its connected components; and a stable
colour for each, from its name."""

from __future__ import annotations

import colorsys
import hashlib

import numpy as np

from .mesh import Mesh


def connected_components(mesh: Mesh) -> np.ndarray:
    """(F,) int64 component of each face (faces sharing a vertex are connected), numbered in
    order of each component's first face."""
    label = np.arange(mesh.n_vertices)
    faces = mesh.faces
    while True:
        lowest = label[faces].min(axis=1)
        before = label.copy()
        for k in range(3):
            np.minimum.at(label, faces[:, k], lowest)
        label = label[label]  # pointer jumping: a vertex takes its root's label at once
        if np.array_equal(label, before):
            break
    face_label = label[faces[:, 0]]
    _, first = np.unique(face_label, return_index=True)
    order = np.argsort(first)  # components by first face
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return rank[np.unique(face_label, return_inverse=True)[1].reshape(-1)]


def face_parts(mesh: Mesh) -> tuple[np.ndarray, list[str]]:
    """((F,) int64 part of each face, part names): the file's named objects when there are
    several, else the connected components ("component 0", "component 1", … by first face)."""
    names = mesh.metadata.get("part_names")
    parts = mesh.metadata.get("face_parts")
    if names and parts is not None and len(parts) == mesh.n_faces and len(names) > 1:
        return np.asarray(parts, dtype=np.int64), list(names)
    component = connected_components(mesh)
    return component, [f"component {k}" for k in range(int(component.max()) + 1)]


def name_colors(names: list[str]) -> np.ndarray:
    """(N, 3) float64 sRGB colours in [0, 1], one per name, the same for a name in every run and
    every mesh (its hue, saturation and value from a hash of the name)."""
    colors = []
    for name in names:
        digest = hashlib.blake2b(name.encode("utf-8"), digest_size=8).digest()
        hue = int.from_bytes(digest[:4], "little") / 2**32
        saturation = 0.55 + 0.4 * digest[4] / 255
        value = 0.65 + 0.35 * digest[5] / 255
        colors.append(colorsys.hsv_to_rgb(hue, saturation, value))
    return np.array(colors, dtype=np.float64).reshape(-1, 3)
