"""UV atlases: charts, overlaps, generation with xatlas and texel maps (padding past the charts:
`warpbump.baking.dilation`).

* `ensure_uvs` keeps a mesh's own UVs, or (opt-in) unwraps it with xatlas.
* `uv_charts` finds the UV charts (faces connected through edges that are continuous in UV).
* `rasterize_texels` maps every texel (and every N×N sub-sample) of a W×H image to the face that
  covers it and the barycentrics there — the input of every bake — with a coverage mask that is
  conservative at chart borders. It also counts UV overlaps (stacked or mirrored shells).

Texel-centre convention: texel (x, y), row 0 at the top, has centre
uv = ((x + 0.5)/W, 1 − (y + 0.5)/H). See `warpbump.kernels.raster`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ..config import check_image_size
from ..kernels import raster
from ..runtime.device import resolve_device
from ..types import MIN_UV_AREA, InputError
from .mesh import Mesh


# ---------------------------------------------------------------------------------- charts
def uv_charts(mesh: Mesh) -> tuple[np.ndarray, int]:
    """Label each face with its UV chart.

    Two faces are in one chart when they share an edge whose two endpoints have the same
    positions *and* the same UVs on both sides; a UV seam or a mirror line separates charts.

    Returns:
        (chart (F,) int64 labels 0..n-1 in order of first face, n_charts)
    """
    uv = mesh.require_uvs()
    _, uv_key = np.unique(uv.reshape(-1, 2), axis=0, return_inverse=True)
    uv_key = uv_key.reshape(-1, 3)
    # One row per directed face edge: (vertex, uv) at both ends, sorted so both sides match.
    ends_a = np.stack([mesh.faces, uv_key], axis=-1)  # (F, 3, 2)
    ends_b = np.roll(ends_a, -1, axis=1)
    a = ends_a.reshape(-1, 2)
    b = ends_b.reshape(-1, 2)
    swap = (a[:, 0] > b[:, 0]) | ((a[:, 0] == b[:, 0]) & (a[:, 1] > b[:, 1]))
    lo = np.where(swap[:, None], b, a)
    hi = np.where(swap[:, None], a, b)
    keys = np.concatenate([lo, hi], axis=1)
    face_of_edge = np.repeat(np.arange(mesh.n_faces), 3)
    _, edge_id = np.unique(keys, axis=0, return_inverse=True)
    order = np.argsort(edge_id, kind="stable")
    sorted_ids = edge_id[order]
    same = sorted_ids[1:] == sorted_ids[:-1]
    pairs = np.stack([face_of_edge[order][:-1][same], face_of_edge[order][1:][same]], axis=1)
    labels = _connected_components(mesh.n_faces, pairs)
    _, first, chart = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))  # relabel charts in order of their first face
    return rank[chart], len(first)


def _connected_components(n: int, pairs: np.ndarray) -> np.ndarray:
    """Smallest node index of each node's component (vectorised hook-and-compress union-find)."""
    parent = np.arange(n)
    if len(pairs) == 0:
        return parent
    a, b = pairs[:, 0], pairs[:, 1]
    while True:
        pa, pb = parent[a], parent[b]
        differ = pa != pb
        if not differ.any():
            return parent
        lo, hi = np.minimum(pa, pb)[differ], np.maximum(pa, pb)[differ]
        np.minimum.at(parent, hi, lo)
        while True:  # pointer jumping until every node points at a root
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand


# ----------------------------------------------------------------------------- generation
@dataclass(frozen=True)
class AtlasInfo:
    """What is known about a mesh's UV layout."""

    source: str  # "mesh" (the file's UVs) or "xatlas"
    n_charts: int
    uv_area: float  # sum of |UV area| of all faces (1.0 = the whole unit square)
    outside_unit_square: int  # faces with a corner outside [0, 1]² (tiling / UDIM layouts)
    xatlas_utilization: float | None = None


def ensure_uvs(
    mesh: Mesh, *, auto_uv: bool = False, resolution: int = 1024, padding: int = 4
) -> tuple[Mesh, AtlasInfo]:
    """Return `mesh` with UVs, and a description of its atlas.

    Args:
        auto_uv: when the mesh has no UVs, unwrap it with xatlas (charts packed for a
            `resolution`² texture with `padding` texels between charts). Without it a mesh
            without UVs is an error.

    Raises:
        InputError: no UVs and `auto_uv` is False.
    """
    utilization = None
    source = "mesh"
    if not mesh.has_uvs:
        if not auto_uv:
            mesh.require_uvs()
        mesh, utilization = _xatlas_unwrap(mesh, resolution, padding)
        source = "xatlas"
    _, n_charts = uv_charts(mesh)
    uv = mesh.corner_uvs
    outside = int(np.count_nonzero(((uv < 0.0) | (uv > 1.0)).any(axis=(1, 2))))
    return mesh, AtlasInfo(
        source=source,
        n_charts=n_charts,
        uv_area=float(np.abs(mesh.uv_signed_areas()).sum()),
        outside_unit_square=outside,
        xatlas_utilization=utilization,
    )


def _xatlas_unwrap(mesh: Mesh, resolution: int, padding: int) -> tuple[Mesh, float]:
    import xatlas

    atlas = xatlas.Atlas()
    atlas.add_mesh(mesh.positions.astype(np.float32), mesh.faces.astype(np.uint32))
    pack = xatlas.PackOptions()
    pack.resolution = int(resolution)
    pack.padding = int(padding)
    pack.bilinear = True
    atlas.generate(pack_options=pack)
    vmapping, indices, uvs = atlas[0]
    indices = np.asarray(indices, dtype=np.int64)
    if indices.shape != mesh.faces.shape or not np.array_equal(np.asarray(vmapping)[indices], mesh.faces):
        raise InputError(f"xatlas could not unwrap mesh {mesh.name!r} without changing its faces")
    corner_uvs = np.asarray(uvs, dtype=np.float64)[indices]
    return mesh.replace(corner_uvs=corner_uvs), float(atlas.utilization)


# ------------------------------------------------------------------------------ texel map
@dataclass(eq=False)
class TexelMap:
    """Per-texel, per-sub-sample surface points of a mesh's UV atlas.

    Attributes:
        face: (H, W, S) int32 covering face per sample, -1 where none.
        bary: (H, W, S, 2) float32 barycentric weights of the face's corners 0 and 1 (corner 2:
            1 − b0 − b1), Warp's mesh convention.
        mask: (H, W) uint8: 0 empty, 1 some sample lies inside a face, 2 border texel (no sample
            inside, but the texel square overlaps a face: its samples use the nearest point).
        overlap: (H, W) int32 number of faces covering the texel's samples beyond the first
            (max over samples); > 0 where UV shells overlap.
        overlap_face: (H, W, S) int32 the highest-index face covering each sample (== face when
            there is no overlap there).
        samples: N, the sub-sample grid is N×N and S = N².
    """

    face: np.ndarray
    bary: np.ndarray
    mask: np.ndarray
    overlap: np.ndarray
    overlap_face: np.ndarray
    samples: int

    @property
    def height(self) -> int:
        return self.face.shape[0]

    @property
    def width(self) -> int:
        return self.face.shape[1]

    @property
    def covered(self) -> np.ndarray:
        """(H, W) bool: texels with any surface point (inside or border)."""
        return self.mask > 0

    def coverage(self) -> float:
        """Fraction of texels with at least one sample inside a face (border texels excluded)."""
        return float(np.count_nonzero(self.mask == 1)) / self.mask.size

    def sample_uvs(self) -> np.ndarray:
        """(H, W, S, 2) float64 UV of every sub-sample (the texel-centre convention above)."""
        return sample_grid_uvs(self.width, self.height, self.samples)


def sample_grid_uvs(width: int, height: int, samples: int = 1) -> np.ndarray:
    """(H, W, N², 2) float64 UVs of an N×N stratified sample grid; NumPy twin of the kernel's."""
    n = samples
    x = np.arange(width)[None, :, None]
    y = np.arange(height)[:, None, None]
    s = np.arange(n * n)[None, None, :]
    u = (x + ((s % n) + 0.5) / n) / width
    v = 1.0 - (y + ((s // n) + 0.5) / n) / height
    u, v = np.broadcast_arrays(u, v)
    return np.stack([u, v], axis=-1)


class UVRasterizer:
    """The UV layout of a mesh on a Warp device, ready to be rasterised in row chunks.

    Holds a BVH over the UV triangles (a `wp.Mesh` with points (u, v, 0)) and float64 corner
    UVs. `rasterize_rows` fills device arrays for image rows [row0, row0 + rows), so a baker can
    stream a large image through bounded memory; `rasterize_texels` does the whole image.
    """

    def __init__(self, mesh: Mesh, width: int, height: int, samples: int, device: str | None = None):
        check_image_size(width, height, samples)
        uv = mesh.require_uvs()
        if len(uv) and not np.abs(uv).max() < raster.MAX_FIXED_UV:
            raise InputError(
                f"mesh {mesh.name!r} has UVs outside ±{raster.MAX_FIXED_UV:g} (max |uv| = "
                f"{np.abs(uv).max():g}); the rasteriser's fixed-point coverage test supports |uv| below that"
            )
        self.device = resolve_device(device)
        self.width, self.height, self.samples = int(width), int(height), int(samples)
        n_corners = mesh.n_faces * 3
        uv_points = np.zeros((n_corners, 3), dtype=np.float32)
        uv_points[:, :2] = uv.reshape(-1, 2)
        self._points = wp.array(uv_points, dtype=wp.vec3, device=self.device)
        self._indices = wp.array(np.arange(n_corners, dtype=np.int32), dtype=wp.int32, device=self.device)
        self._bvh = wp.Mesh(points=self._points, indices=self._indices)
        self._uvs = wp.array(uv.reshape(-1, 2), dtype=wp.vec2d, device=self.device)

    @property
    def bvh_id(self) -> int:
        """Id of the BVH over the UV triangles (points (u, v, 0), one per face corner)."""
        return self._bvh.id

    @property
    def uvs(self) -> wp.array:
        """(3F,) vec2d corner UVs, flattened 3·face + corner."""
        return self._uvs

    def allocate(self, rows: int) -> dict[str, wp.array]:
        """Device arrays for a chunk of `rows` image rows (see `rasterize_rows`)."""
        shape = (rows, self.width, self.samples * self.samples)
        dev = self.device
        return {
            "face": wp.empty(shape, dtype=wp.int32, device=dev),
            "bary": wp.empty(shape, dtype=wp.vec2f, device=dev),
            "count": wp.empty(shape, dtype=wp.int32, device=dev),
            "other": wp.empty(shape, dtype=wp.int32, device=dev),
            "border": wp.empty(shape[:2], dtype=wp.int32, device=dev),
        }

    def rasterize_rows(self, row0: int, rows: int, out: dict[str, wp.array]) -> None:
        """Fill `out` (from `allocate`, at least `rows` rows) for image rows [row0, row0 + rows):
        face/bary per sample (border texels included), count = faces containing each sample,
        other = highest such face, border = 1 for conservative border texels."""
        s = self.samples * self.samples
        common = [self._bvh.id, self._uvs, self.samples, self.width, self.height, row0]
        out["border"].zero_()
        wp.launch(
            raster.rasterize_samples_kernel,
            dim=(rows, self.width, s),
            inputs=common,
            outputs=[out["face"], out["bary"], out["count"], out["other"]],
            device=self.device,
        )
        wp.launch(
            raster.rasterize_border_kernel,
            dim=(rows, self.width),
            inputs=common,
            outputs=[out["face"], out["bary"], out["border"]],
            device=self.device,
        )

    def locate(self, points: np.ndarray, tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Faces and barycentrics of arbitrary UV points (N, 2), boundaries included (see
        `kernels.raster.locate_points_kernel`). Returns (face (N,) int32, -1 where outside;
        bary (N, 2) float32)."""
        pts = wp.array(
            np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2), dtype=wp.vec2d, device=self.device
        )
        face = wp.empty(len(pts), dtype=wp.int32, device=self.device)
        bary = wp.empty(len(pts), dtype=wp.vec2f, device=self.device)
        wp.launch(
            raster.locate_points_kernel,
            dim=len(pts),
            inputs=[self._bvh.id, self._uvs, pts, tolerance],
            outputs=[face, bary],
            device=self.device,
        )
        return face.numpy(), bary.numpy().reshape(-1, 2)


def rasterize_texels(
    mesh: Mesh, width: int, height: int | None = None, *, samples: int = 1, device: str | None = None
) -> TexelMap:
    """Rasterise the mesh's UV atlas into a `TexelMap` (see its attributes).

    Args:
        width, height: image size in texels (height defaults to width).
        samples: N of the N×N stratified sub-sample grid, one of 1, 2, 4, 8.
        device: Warp device ("cpu", "cuda:0"); None = Warp's default.

    Raises:
        InputError: no UVs, a bad size or sample count.
    """
    height = width if height is None else height
    rasterizer = UVRasterizer(mesh, width, height, samples, device)
    arrays = rasterizer.allocate(height)
    rasterizer.rasterize_rows(0, height, arrays)
    count = arrays["count"].numpy()
    inside = (count > 0).any(axis=2)
    mask = np.where(inside, 1, np.where(arrays["border"].numpy() > 0, 2, 0)).astype(np.uint8)
    return TexelMap(
        face=arrays["face"].numpy(),
        bary=arrays["bary"].numpy().reshape(height, width, samples * samples, 2),
        mask=mask,
        overlap=np.maximum(count - 1, 0).max(axis=2).astype(np.int32),
        overlap_face=arrays["other"].numpy(),
        samples=samples,
    )


def chart_map(mesh: Mesh, width: int, height: int | None = None, *, device: str | None = None) -> np.ndarray:
    """(H, W) int32 `uv_charts` label of the face over each texel's first sample (border texels
    included), -1 where no face is."""
    texels = rasterize_texels(mesh, width, height, device=device)
    chart, _ = uv_charts(mesh)
    face = texels.face[..., 0]
    return np.where(face >= 0, chart[np.maximum(face, 0)], -1).astype(np.int32)


# ------------------------------------------------------------------------------- overlaps
@dataclass(frozen=True)
class OverlapReport:
    """UV regions mapped by more than one face, measured on a texel map.

    Attributes:
        texels: texels where two or more faces cover a sample.
        fraction: `texels` over the number of covered texels.
        chart_pairs: (K, 2) int64 chart pairs (a ≤ b) that overlap; a == b is a chart folding
            onto itself.
        mirrored: (K,) bool, True where the two faces have opposite UV orientation (mirrored
            shells, e.g. symmetric halves sharing one texture region); False for stacked copies.
    """

    texels: int
    fraction: float
    chart_pairs: np.ndarray
    mirrored: np.ndarray


def find_overlaps(mesh: Mesh, texels: TexelMap) -> OverlapReport:
    """Summarise UV overlaps from a texel map of `mesh` (see `OverlapReport`)."""
    chart, _ = uv_charts(mesh)
    inside = texels.face >= 0
    multi = inside & (texels.overlap_face >= 0) & (texels.overlap_face != texels.face)
    n_texels = int(np.count_nonzero(multi.any(axis=2)))
    covered = max(int(np.count_nonzero(texels.mask == 1)), 1)
    fa = texels.face[multi]
    fb = texels.overlap_face[multi]
    if len(fa) == 0:
        empty = np.empty((0, 2), dtype=np.int64)
        return OverlapReport(0, 0.0, empty, np.empty(0, dtype=bool))
    orient = np.sign(mesh.uv_signed_areas())
    ca, cb = chart[fa], chart[fb]
    mirrored = orient[fa] != orient[fb]
    rows = np.stack([np.minimum(ca, cb), np.maximum(ca, cb), mirrored.astype(np.int64)], axis=1)
    rows = np.unique(rows, axis=0)
    return OverlapReport(
        texels=n_texels,
        fraction=n_texels / covered,
        chart_pairs=rows[:, :2],
        mirrored=rows[:, 2].astype(bool),
    )


def zero_uv_area_faces(mesh: Mesh) -> np.ndarray:
    """Indices of faces whose UV triangle has (near) zero area: no texel maps onto them."""
    return np.flatnonzero(np.abs(mesh.uv_signed_areas()) <= MIN_UV_AREA)
