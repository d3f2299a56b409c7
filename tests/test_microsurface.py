"""The ground truth's displaced micro-mesh (`microsurface.displaced_micro_mesh`).

Regression: the micro-vertices were displaced along the tessellation's own vertex normals, which
are flat inside each base face and averaged only on its edges. Either side of a creased base edge
the rows of micro-vertices then moved along directions half a crease angle apart: inward
displacement folded the micro-triangles there, and the ground truth showed dark and bright single
pixels along the base's edges. They now move along the base's smooth normals interpolated over
each base face (the direction the bake measures heights along).
"""

from __future__ import annotations

import numpy as np

from warpbump.config import Camera, Light, ShadeConfig
from warpbump.geometry import procedural
from warpbump.geometry.tessellate import tessellate
from warpbump.shading.ground_truth import displaced_micro_mesh
from warpbump.shading.renderer import SurfaceMaps, shade
from warpbump.types import ShadingMode

# a coarse UV sphere: 30° creases between its faces
BASE = procedural.uv_sphere(1.0, 6, 12)


def _interpolated_smooth_normals(base, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(positions, unit directions) of the tessellated base's corners, directions = the base's
    smooth vertex normals interpolated linearly over its faces (what the bake casts along)."""
    dense = tessellate(
        base.replace(corner_normals=base.smooth_corner_normals()), texel_density=(size, size), max_levels=24
    )
    n = dense.corner_normals / np.linalg.norm(dense.corner_normals, axis=-1, keepdims=True)
    return dense.corner_positions(), n


def test_micro_mesh_moves_along_interpolated_smooth_normals():
    size, scale, mid = 64, 0.2, 0.5
    mm = displaced_micro_mesh(BASE, np.zeros((size, size)), scale, mid, subdivision=1)
    p, n = _interpolated_smooth_normals(BASE, size)
    np.testing.assert_allclose(mm.corner_positions(), p + scale * (0.0 - mid) * n, atol=1e-12)


def test_inward_displacement_does_not_fold_at_base_edges():
    """Constant inward displacement of a smooth sphere gives a smooth, smaller sphere: no micro-
    triangle may face against its corner normals (before the fix: 432 of 23 040 did)."""
    mm = displaced_micro_mesh(BASE, np.zeros((64, 64)), 0.2, 0.5, subdivision=1)
    geo = mm.face_normals()
    n = mm.corner_normals / np.linalg.norm(mm.corner_normals, axis=-1, keepdims=True)
    cos = np.einsum("fkc,fc->fk", n, geo).min(axis=1)
    assert cos.min() > 0.8, f"{int((cos < 0.0).sum())} folded micro-triangles"


def test_ground_truth_has_no_isolated_pixels_at_base_edges():
    """Render that smaller sphere: no hit pixel may stand out from all of its 8 neighbours."""
    maps = SurfaceMaps(np.zeros((64, 64), np.float32), scale=0.2, mid_level=0.5)
    camera = Camera(position=(0.0, -2.6, 1.6), target=(0, 0, 0), fov=30, width=64, height=48)
    img = shade(
        BASE, maps, camera, [Light(direction=(0.5, -0.6, 0.7))], ShadeConfig(ShadingMode.GROUND_TRUTH)
    )
    c = img.color.mean(axis=-1)
    rows, cols = c.shape
    pad, hit = np.pad(c, 1, mode="edge"), np.pad(img.hit, 1)
    shifts = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]
    neigh = np.stack([pad[1 + dy : 1 + dy + rows, 1 + dx : 1 + dx + cols] for dy, dx in shifts])
    all_hit = np.stack([hit[1 + dy : 1 + dy + rows, 1 + dx : 1 + dx + cols] for dy, dx in shifts]).all(0)
    dev = np.abs(c - np.median(neigh, axis=0))
    outliers = img.hit & all_hit & (dev > 0.05) & (dev > 2 * (neigh.max(0) - neigh.min(0)))
    assert img.hit.sum() > 500
    assert not outliers.any(), f"isolated pixels at {np.argwhere(outliers).tolist()}"


def test_fitting_subdivision_estimates_each_mesh_and_map_once(monkeypatch):
    """A scene checks the fit before baking and the renderer checks it again: one estimate."""
    from warpbump.shading import ground_truth as microsurface

    calls = []
    real = microsurface.estimated_micro_faces
    monkeypatch.setattr(
        microsurface, "estimated_micro_faces", lambda *a, **k: calls.append(a) or real(*a, **k)
    )
    base = procedural.uv_sphere(1.0, 6, 12)
    first = microsurface.fitting_subdivision(base, (64, 64), 2, max_faces=10**6)
    assert microsurface.fitting_subdivision(base, (64, 64), 2, max_faces=10**6) == first and len(calls) == 1
    moved = base.replace(corner_uvs=base.corner_uvs * 0.5)  # another atlas: estimated anew
    microsurface.fitting_subdivision(moved, (64, 64), 2, max_faces=10**6)
    assert len(calls) == 2
