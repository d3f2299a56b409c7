"""Procedural meshes with UVs and normals: test subjects, demo scenes and benchmark inputs.

Every generator returns a `Mesh` whose UVs lie in [0, 1]² (OBJ convention, v up) and whose
corner normals are the analytic ones of the ideal surface.
"""

from __future__ import annotations

import numpy as np

from ..types import InputError
from .mesh import Mesh, angle_weighted_normals


def plane(size: float = 1.0, segments: int = 1, *, mirrored_u: bool = False) -> Mesh:
    """A square of side `size` in the z = 0 plane, centred at the origin, facing +z.

    UV is the affine map u = x/size + 0.5, v = y/size + 0.5. With `mirrored_u` the right half
    (x > 0) reuses the left half's texture mirrored, u = 0.5 − x/size, the classic mirrored-UV
    layout of symmetric models (its triangles have negative UV area).
    """
    if segments < 1 or (mirrored_u and segments % 2):
        raise InputError("plane segments must be ≥ 1 (and even when mirrored)")
    t = np.linspace(0.0, 1.0, segments + 1)
    gx, gy = np.meshgrid(t, t, indexing="xy")
    pos = np.stack([(gx - 0.5) * size, (gy - 0.5) * size, np.zeros_like(gx)], axis=-1).reshape(-1, 3)
    idx = np.arange((segments + 1) ** 2).reshape(segments + 1, segments + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    u = pos[:, 0] / size + 0.5
    if mirrored_u:
        u = np.where(pos[:, 0] > 0, 0.5 - pos[:, 0] / size, u)
    uv = np.stack([u, pos[:, 1] / size + 0.5], axis=-1)
    normals = np.broadcast_to([0.0, 0.0, 1.0], (len(faces), 3, 3))
    return Mesh(pos, faces, uv[faces], normals, name="mirrored_plane" if mirrored_u else "plane")


def uv_sphere(radius: float = 1.0, rings: int = 16, segments: int = 32) -> Mesh:
    """A latitude/longitude sphere centred at the origin, with a UV seam and two poles.

    u = longitude / 2π (seam at u = 0 ≡ 1: one position, two UVs), v = 1 − colatitude / π (north
    pole, +z, at v = 1). Each pole is one vertex shared by a fan of triangles whose pole corner has
    u at the middle of its segment.
    """
    if rings < 2 or segments < 3:
        raise InputError("a UV sphere needs rings ≥ 2 and segments ≥ 3")
    theta = np.arange(1, rings) * np.pi / rings  # colatitudes of the inner rings
    phi = np.arange(segments) * 2.0 * np.pi / segments
    ring = np.stack(
        [
            np.outer(np.sin(theta), np.cos(phi)),
            np.outer(np.sin(theta), np.sin(phi)),
            np.repeat(np.cos(theta)[:, None], segments, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    pos = np.concatenate([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], ring]) * radius
    north, south = 0, 1

    def vid(i: int, j: np.ndarray) -> np.ndarray:  # ring i in 1..rings-1, any j (wraps)
        return 2 + (i - 1) * segments + (j % segments)

    j = np.arange(segments)
    faces, uvs = [], []
    # caps: the pole corner's u sits in the middle of its segment
    faces.append(np.stack([np.full(segments, north), vid(1, j), vid(1, j + 1)], 1))
    uvs.append(
        np.stack(
            [
                np.stack([(j + 0.5) / segments, np.ones(segments)], 1),
                np.stack([j / segments, np.full(segments, 1 - 1 / rings)], 1),
                np.stack([(j + 1) / segments, np.full(segments, 1 - 1 / rings)], 1),
            ],
            1,
        )
    )
    for i in range(1, rings - 1):
        v0, v1 = 1 - i / rings, 1 - (i + 1) / rings
        a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
        ua, ub = j / segments, (j + 1) / segments
        faces.append(np.stack([a, b, c], 1))
        uvs.append(
            np.stack(
                [
                    np.stack([ua, np.full(segments, v0)], 1),
                    np.stack([ua, np.full(segments, v1)], 1),
                    np.stack([ub, np.full(segments, v1)], 1),
                ],
                1,
            )
        )
        faces.append(np.stack([a, c, d], 1))
        uvs.append(
            np.stack(
                [
                    np.stack([ua, np.full(segments, v0)], 1),
                    np.stack([ub, np.full(segments, v1)], 1),
                    np.stack([ub, np.full(segments, v0)], 1),
                ],
                1,
            )
        )
    v1 = 1 - (rings - 1) / rings  # bit-identical to the last band's lower v
    faces.append(np.stack([np.full(segments, south), vid(rings - 1, j + 1), vid(rings - 1, j)], 1))
    uvs.append(
        np.stack(
            [
                np.stack([(j + 0.5) / segments, np.zeros(segments)], 1),
                np.stack([(j + 1) / segments, np.full(segments, v1)], 1),
                np.stack([j / segments, np.full(segments, v1)], 1),
            ],
            1,
        )
    )
    faces = np.concatenate(faces)
    normals = pos[faces] / radius
    return Mesh(pos, faces, np.concatenate(uvs), normals, name="uv_sphere")


def box(size: float = 1.0) -> Mesh:
    """An axis-aligned cube of side `size` centred at the origin with hard edges: each of the six
    faces has its own flat normal and its own UV chart, laid out in a 3×2 grid of the unit square
    with a gap between charts."""
    faces, uvs, normals, pos = [], [], [], []
    cell = 1.0 / 3.0
    margin = 0.02
    axes = [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]
    for k, (axis, sign) in enumerate(axes):
        n = np.zeros(3)
        n[axis] = sign
        # in-plane axes (t, b) with t × b = n, so the quad is counter-clockwise seen from outside
        t = np.roll(n, 1) if sign > 0 else -np.roll(n, 1)
        t = np.abs(t) * (1 if sign > 0 else -1)
        b = np.cross(n, t)
        corners = [n - t - b, n + t - b, n + t + b, n - t + b]
        base = len(pos)
        pos += [c * size / 2 for c in corners]
        col, row = k % 3, k // 3
        u0, v0 = col * cell + margin, row * 0.5 + margin
        du, dv = cell - 2 * margin, 0.5 - 2 * margin
        quad_uv = np.array([[u0, v0], [u0 + du, v0], [u0 + du, v0 + dv], [u0, v0 + dv]])
        for tri in ((0, 1, 2), (0, 2, 3)):
            faces.append([base + i for i in tri])
            uvs.append(quad_uv[list(tri)])
            normals.append([n, n, n])
    from .mesh import weld_positions

    welded, inverse = weld_positions(np.array(pos))
    return Mesh(welded, inverse[np.array(faces)], np.array(uvs), np.array(normals, dtype=float), name="box")


def bumpy_sphere(
    rings: int = 128, segments: int = 256, *, amplitude: float = 0.03, frequency: int = 5
) -> Mesh:
    """A unit sphere with smooth bumps: radius r(x̂) = 1 + amplitude·sin(f·x)·cos(f·y)·sin(f·z) on the
    unit direction x̂ = (x, y, z), tessellated as a `uv_sphere` (2·rings·segments − 2·segments
    triangles), with the analytic surface normal at every corner (see `bumpy_sphere_normal`).
    The high-poly test subject and benchmark input: ``bumpy_sphere(512, 1024)`` has ~1M triangles.
    """
    base = uv_sphere(1.0, rings, segments)
    r, _, unit = _bump_radius(base.positions, amplitude, frequency)
    pos = unit * r[:, None]
    normals = bumpy_sphere_normal(pos, amplitude=amplitude, frequency=frequency)
    return Mesh(pos, base.faces, base.corner_uvs, normals[base.faces], name="bumpy_sphere")


def bumpy_sphere_normal(points: np.ndarray, *, amplitude: float = 0.03, frequency: int = 5) -> np.ndarray:
    """Analytic unit normal (..., 3) of `bumpy_sphere`'s surface at the point in the direction of
    each of `points` (..., 3): the gradient of F(x) = |x| − r(x/|x|) on the surface."""
    r, grad, unit = _bump_radius(points, amplitude, frequency)
    tangential = grad - np.einsum("...i,...i->...", grad, unit)[..., None] * unit
    n = unit - tangential / r[..., None]
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _bump_radius(points, amplitude, frequency):
    """Radius, its gradient (as a function on R³, evaluated at the unit direction) and the unit
    direction of each point."""
    p = np.asarray(points, dtype=np.float64)
    p = p / np.linalg.norm(p, axis=-1, keepdims=True)
    f = frequency
    sx, cx = np.sin(f * p[..., 0]), np.cos(f * p[..., 0])
    sy, cy = np.sin(f * p[..., 1]), np.cos(f * p[..., 1])
    sz, cz = np.sin(f * p[..., 2]), np.cos(f * p[..., 2])
    r = 1.0 + amplitude * sx * cy * sz
    grad = amplitude * f * np.stack([cx * cy * sz, -sx * sy * sz, sx * cy * cz], axis=-1)
    return r, grad, p


# ------------------------------------------------------------------ rounded box, torus, engraved box

_BOX_CELL = 1.0 / 3.0
_BOX_MARGIN = 0.02
_ENGRAVING_PATTERNS = ("grid", "stripes", "diamonds", "rings")


def _box_charts() -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float]]]:
    """The six face frames and UV rectangles of `box`, in its order: (axis, n, t, b, (u0, v0, du, dv))
    with integer unit vectors n, t, b (t × b = n) and u growing along t, v along b."""
    charts = []
    for k, (axis, sign) in enumerate([(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]):
        n = np.zeros(3, dtype=np.int64)
        n[axis] = sign
        t = np.roll(np.abs(n), 1) * sign
        b = np.cross(n, t)
        col, row = k % 3, k // 3
        rect = (
            col * _BOX_CELL + _BOX_MARGIN,
            row * 0.5 + _BOX_MARGIN,
            _BOX_CELL - 2 * _BOX_MARGIN,
            0.5 - 2 * _BOX_MARGIN,
        )
        charts.append((axis, n, t, b, rect))
    return charts


def _grid_faces(n: int, base: int = 0, flip: np.ndarray | None = None) -> np.ndarray:
    """(2n², 3) triangles of an (n+1)×(n+1) vertex grid (vertex (i, j) at base + i·(n+1) + j), each
    quad a, b, c, d = (i, j), (i+1, j), (i+1, j+1), (i, j+1) split along its a–c diagonal like
    `box`, or along b–d where the (n, n) bool `flip` says: counter-clockwise seen from i × j."""
    idx = base + np.arange((n + 1) ** 2, dtype=np.int64).reshape(n + 1, n + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    first, second = np.stack([a, b, c], 1), np.stack([a, c, d], 1)
    if flip is not None:
        f = flip.ravel()[:, None]
        first, second = (
            np.where(f, np.stack([a, b, d], 1), first),
            np.where(f, np.stack([b, c, d], 1), second),
        )
    return np.concatenate([first, second])


def _require_int(value, name: str, lo: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < lo:
        raise InputError(f"{name} must be an integer ≥ {lo}, got {value!r}")
    return int(value)


def _require_positive(value, name: str) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a positive finite number, got {value!r}")
    return value


def rounded_box(size: float = 1.0, radius: float = 0.1, segments: int = 4) -> Mesh:
    """An axis-aligned cube of side `size` centred at the origin whose edges and corners are rounded
    with `radius` (0 < radius ≤ size/2; size/2 gives a sphere): the set of points at distance
    `radius` from the inner box [−a, a]³, a = size/2 − radius. Smooth: every corner normal is the
    analytic one, (p − nearest point of the inner box)/radius, so normals are continuous everywhere.

    Tessellation and UVs: one chart per cube face direction, in `box`'s order, orientation and 3×2
    layout (same margins). A chart holds its flat face (one quad), half of each of its four rounded
    edges (up to the 45° line) and a third of each of its four corners (a gnomonic, cube-sphere
    patch), so charts meet along the 45° lines (positions shared, UVs split there). `segments` is
    the number of segments per quarter circle; each chart gets ceil(segments/2) of them on each
    side, so an odd count is rounded up to the next even one. Inside a chart u and v are
    proportional to arc length across the flat face and the rounded edges.
    """
    size = _require_positive(size, "rounded_box size")
    radius = _require_positive(radius, "rounded_box radius")
    if radius > size / 2:
        raise InputError(f"rounded_box radius must be ≤ size/2 = {size / 2!r}, got {radius!r}")
    segments = _require_int(segments, "rounded_box segments", 1)
    inner = max(size / 2 - radius, 0.0)
    m = -(-segments // 2)  # steps per half quarter circle
    phi = np.arange(m + 1) * (np.pi / 4) / m
    tan = np.tan(phi)
    tan[0], tan[-1] = 0.0, 1.0  # exact ends (np.tan(π/4) rounds below 1)
    # per-axis samples, from −size/2 to +size/2: inner-box coordinate c, gnomonic offset w, arc length
    c = np.concatenate([np.full(m + 1, -inner), np.full(m + 1, inner)])
    w = np.concatenate([-tan[::-1], tan])
    arc = np.concatenate([-inner - radius * phi[::-1], inner + radius * phi])
    if inner == 0.0:  # a sphere: no flat band, the two middle samples coincide
        keep = np.arange(len(c)) != m + 1
        c, w, arc = c[keep], w[keep], arc[keep]
    last = len(c) - 1
    arc_max = inner + radius * np.pi / 4
    along = (arc + arc_max) / (2 * arc_max)  # 0 … 1 across a chart
    along[0], along[-1] = 0.0, 1.0

    g = np.arange(last + 1)
    gi, gj = np.meshgrid(g, g, indexing="ij")
    positions, normals, uvs = [], [], []
    for axis, n, t, b, (u0, v0, du, dv) in _box_charts():
        # per-axis sample index of every chart vertex: the normal axis sits at its last (or first)
        # sample (c = ±inner, w = ±1); the in-plane axes run with or against t and b
        sample = np.empty((last + 1, last + 1, 3), dtype=np.int64)
        sample[..., axis] = last if n[axis] > 0 else 0
        for vec, grid in ((t, gi), (b, gj)):
            k = int(np.flatnonzero(vec)[0])
            sample[..., k] = grid if vec[k] > 0 else last - grid
        d = w[sample]
        length = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])
        unit = d / length[..., None]
        pos = c[sample] + radius * unit
        pos = np.where(np.abs(unit) == 1.0, unit * (size / 2), pos)  # flat faces exactly at ±size/2
        positions.append(pos.reshape(-1, 3))
        normals.append(unit.reshape(-1, 3))
        uvs.append(np.stack([u0 + du * along[gi], v0 + dv * along[gj]], axis=-1).reshape(-1, 2))
    nv = (last + 1) ** 2
    faces = np.concatenate([_grid_faces(last, base=k * nv) for k in range(6)])
    positions, normals, uvs = np.concatenate(positions), np.concatenate(normals), np.concatenate(uvs)
    from .mesh import weld_positions

    welded, inverse = weld_positions(positions)
    return Mesh(welded, inverse[faces], uvs[faces], normals[faces], name="rounded_box")


def torus(
    major_radius: float = 1.0, minor_radius: float = 0.25, major_segments: int = 64, minor_segments: int = 32
) -> Mesh:
    """A torus around the z axis, centred at the origin: the points at distance `minor_radius`
    (< `major_radius`) from the circle of radius `major_radius` in the z = 0 plane.

    u = θ/2π runs along the major circle (θ the angle around z from +x, counter-clockwise seen from
    +z), v = φ/2π along the minor circle (φ = 0 on the outer equator, π/2 on top): the point is
    ((R + r cos φ) cos θ, (R + r cos φ) sin θ, r sin φ) with the analytic normal
    (cos φ cos θ, cos φ sin θ, sin φ). Seams at u = 0 ≡ 1 and v = 0 ≡ 1: one position, two UVs.
    """
    major_radius = _require_positive(major_radius, "torus major_radius")
    minor_radius = _require_positive(minor_radius, "torus minor_radius")
    if minor_radius >= major_radius:
        raise InputError(
            f"torus minor_radius must be < major_radius = {major_radius!r}, got {minor_radius!r}"
        )
    nu = _require_int(major_segments, "torus major_segments", 3)
    nv = _require_int(minor_segments, "torus minor_segments", 3)
    theta = np.arange(nu) * (2.0 * np.pi / nu)
    phi = np.arange(nv) * (2.0 * np.pi / nv)
    ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
    cp, sp = np.cos(phi)[None, :], np.sin(phi)[None, :]
    normal = np.stack(np.broadcast_arrays(cp * ct, cp * st, sp * np.ones_like(ct)), axis=-1).reshape(-1, 3)
    ring = major_radius + minor_radius * cp
    pos = np.stack(np.broadcast_arrays(ring * ct, ring * st, minor_radius * sp * np.ones_like(ct)), axis=-1)
    pos = pos.reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    i, j = i.ravel(), j.ravel()

    def vid(a, b):
        return (a % nu) * nv + (b % nv)

    def uv(a, b):
        return np.stack([a / nu, b / nv], axis=-1)

    quad = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
    faces, uvs = [], []
    for tri in ((0, 1, 2), (0, 2, 3)):
        faces.append(np.stack([vid(*quad[k]) for k in tri], axis=1))
        uvs.append(np.stack([uv(*quad[k]) for k in tri], axis=1))
    faces = np.concatenate(faces)
    return Mesh(pos, faces, np.concatenate(uvs), normal[faces], name="torus")


def engraved_box(
    size: float = 1.0,
    pattern: str = "grid",
    depth: float = 0.02,
    width: float = 0.02,
    spacing: float = 0.2,
    segments: int = 256,
) -> Mesh:
    """The high-poly companion of ``box(size)``: the same cube, each face a `segments`×`segments`
    grid (2·segments² triangles), with grooves engraved into every face.

    Engraved grid vertices are pushed inward by `depth` (< size/2) along the face normal; the walls
    of a groove are the one-cell-wide triangles between engraved and flat vertices. Quads are split
    along the diagonal `box` uses, except where a groove outline cuts a quad's corner off: those are
    split along the other diagonal, so diagonal outlines give straight walls. The pattern is
    the same on every face, in face-local coordinates (x, y) ∈ [−size/2, size/2]² centred on the face,
    x along the chart's u and y along its v (see `box`), grooves `width` wide (< `spacing`):

    * ``grid``: lines x = k·spacing and y = k·spacing;
    * ``stripes``: the lines x = k·spacing only (running along v);
    * ``diamonds``: lines along both diagonals, (x ± y)/√2 = k·spacing;
    * ``rings``: concentric squares max(|x|, |y|) = k·spacing, k ≥ 1.

    The engraving stays inside a flat rim so the low box bakes it cleanly and grooves of adjacent
    faces never meet under a cube edge: with rim = max(width, depth) + 2·size/segments and K the
    largest k with k·spacing + width/2 ≤ size/2 − rim,
    only the grooves k = −K … K (rings: 1 … K) are cut, clipped to the square max(|x|, |y|) ≤ E,
    E = K·spacing + width/2 (the outer edge of the outermost groove, so grid lines end on a frame);
    when K = 0 (only the centre groove fits) E = size/2 − rim. No cube edge vertex, nor the row next
    to it, moves, so the cube edges are shared and the surface is watertight (and free of
    self-intersections). ``metadata["engraving"]`` records the pattern, E ("extent") and K
    ("grooves"). An `InputError` says when no groove fits.

    Corner normals are smooth within each face, computed from the displaced geometry (corner-angle
    weighted, like `Mesh.vertex_normals`), and hard across the cube edges like `box`'s, so on the
    flat rim they equal the low box's normals. UVs are `box`'s: each face's chart maps its grid
    affinely onto the same rectangle of the 3×2 layout.
    """
    size = _require_positive(size, "engraved_box size")
    if pattern not in _ENGRAVING_PATTERNS:
        raise InputError(
            f"engraved_box pattern must be one of {', '.join(_ENGRAVING_PATTERNS)}, got {pattern!r}"
        )
    depth = _require_positive(depth, "engraved_box depth")
    width = _require_positive(width, "engraved_box width")
    spacing = _require_positive(spacing, "engraved_box spacing")
    segments = _require_int(segments, "engraved_box segments", 1)
    if depth >= size / 2:
        raise InputError(f"engraved_box depth must be < size/2 = {size / 2!r}, got {depth!r}")
    if width >= spacing:
        raise InputError(f"engraved_box width must be < spacing = {spacing!r}, got {width!r}")
    half, N = size / 2, segments
    limit = half - (max(width, depth) + 2.0 * size / N)  # size/2 − rim
    count = int(np.floor((limit - width / 2) / spacing)) if limit >= width / 2 else -1
    if count < (1 if pattern == "rings" else 0):
        raise InputError(
            f"engraved_box: no {pattern} groove fits inside a face with a flat rim of "
            f"max(width, depth) + 2·size/segments = {half - limit!r}: use a smaller width, depth "
            "or spacing, or more segments"
        )
    extent = count * spacing + width / 2 if count >= 1 else limit

    g = 2 * np.arange(N + 1, dtype=np.int64) - N  # integer lattice coordinates, −N … N
    gi, gj = np.meshgrid(g, g, indexing="ij")  # i along the chart's t (u), j along b (v)
    x, y = (gi / N) * half, (gj / N) * half
    engraved = _engraving_mask(x, y, pattern, width, spacing, count, extent)

    charts = _box_charts()
    lattice = np.empty((6, N + 1, N + 1, 3), dtype=np.int64)
    positions = np.empty((6, N + 1, N + 1, 3))
    uvs = np.empty((6, N + 1, N + 1, 2))
    for k, (_axis, n, t, b, (u0, v0, du, dv)) in enumerate(charts):
        lattice[k] = n * N + gi[..., None] * t + gj[..., None] * b
        positions[k] = (lattice[k] / N) * half
        positions[k][engraved] -= depth * n
        uvs[k, ..., 0] = u0 + du * ((gi + N) / (2 * N))
        uvs[k, ..., 1] = v0 + dv * ((gj + N) / (2 * N))
    # split a quad along b–d where a or c is its only corner engraved (or flat), so groove
    # outlines running diagonally become straight walls instead of staircases
    qa, qb = engraved[:-1, :-1], engraved[1:, :-1]
    qc, qd = engraved[1:, 1:], engraved[:-1, 1:]
    flip = (qb == qd) & (qa != qc)
    faces = np.concatenate([_grid_faces(N, base=k * (N + 1) ** 2, flip=flip) for k in range(6)])
    normals = angle_weighted_normals(positions.reshape(-1, 3), faces)  # per chart: hard cube edges
    # weld by lattice point: only the (never engraved) cube edge vertices are shared
    span = 2 * N + 1
    key = ((lattice[..., 0] + N) * span + (lattice[..., 1] + N)) * span + (lattice[..., 2] + N)
    _, first, inverse = np.unique(key.reshape(-1), return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    welded = positions.reshape(-1, 3)[first[order]]
    mesh = Mesh(
        welded,
        rank[inverse.reshape(-1)][faces],
        uvs.reshape(-1, 2)[faces],
        normals[faces],
        name="engraved_box",
    )
    mesh.metadata["engraving"] = {"pattern": pattern, "extent": float(extent), "grooves": count}
    return mesh


def _engraving_mask(x, y, pattern, width, spacing, count, extent) -> np.ndarray:
    """Which face-local points (x, y) `engraved_box` pushes in (see its docstring)."""

    def groove(s, lo, hi=count):  # within width/2 of k·spacing, lo ≤ |k| ≤ hi
        s = np.abs(s)  # symmetric about the face centre, ties included
        k = np.round(s / spacing)
        return (np.abs(s - k * spacing) < width / 2) & (k >= lo) & (k <= hi)

    inside = np.maximum(np.abs(x), np.abs(y)) <= extent
    if pattern == "grid":
        cut = groove(x, 0) | groove(y, 0)
    elif pattern == "stripes":
        cut = groove(x, 0)
    elif pattern == "diamonds":
        # every diagonal groove, clipped by the square only
        cut = groove((x + y) / np.sqrt(2), 0, np.inf) | groove((x - y) / np.sqrt(2), 0, np.inf)
    else:  # rings
        cut = groove(np.maximum(np.abs(x), np.abs(y)), 1)
    return cut & inside
