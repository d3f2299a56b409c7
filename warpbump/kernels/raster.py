"""UV-atlas rasterisation and dilation kernels (device code only).

Spaces and conventions:

* UV space: (0, 0) bottom-left, v up (OBJ/Blender). Texel (x, y) of a W×H image has row 0 at the
  top, so its centre is uv = ((x + 0.5)/W, 1 − (y + 0.5)/H).
* Sub-samples: an N×N stratified grid per texel; sample s = j·N + i sits at
  uv = ((x + (i + 0.5)/N)/W, 1 − (y + (j + 0.5)/N)/H).
* Barycentrics follow Warp's mesh convention: (b0, b1) weigh corners 0 and 1 of the face and
  corner 2 gets 1 − b0 − b1, so P = b0·P0 + b1·P1 + (1 − b0 − b1)·P2.

The coverage test runs in float64 with a top-left fill rule on triangles re-oriented to be
counter-clockwise in UV, so a sample on an edge shared by two triangles of one chart belongs to
exactly one of them, and the lowest face index wins where shells overlap: the result does not
depend on the BVH layout or the device.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

# Half-width of the point query box in UV units: the BVH stores float32 boxes, so pad them.
QUERY_PAD = 1.0e-6


@wp.func
def divide_by_count(a: wp.float64, n: int) -> wp.float64:
    """a / n, as a multiplication where n is a power of two (then exactly the same value, and
    much cheaper than a float64 division on a GPU)."""
    if (n & (n - 1)) == 0:
        return a * (wp.float64(1.0) / wp.float64(n))
    return a / wp.float64(n)


@wp.func
def sample_uv(x: int, y: int, s: int, n: int, width: int, height: int) -> wp.vec2d:
    """UV (float64) of sub-sample `s` of an n×n grid in texel (x, y) of a width×height image."""
    i = s % n
    j = s // n
    fx = divide_by_count(wp.float64(x) + divide_by_count(wp.float64(i) + wp.float64(0.5), n), width)
    fy = divide_by_count(wp.float64(y) + divide_by_count(wp.float64(j) + wp.float64(0.5), n), height)
    return wp.vec2d(fx, wp.float64(1.0) - fy)


@wp.func
def edge_function(a: wp.vec2d, b: wp.vec2d, p: wp.vec2d) -> wp.float64:
    """Twice the signed area of (a, b, p): > 0 when p lies left of the directed edge a→b."""
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])


# Coverage is decided in fixed point, as hardware rasterisers do: UVs are snapped to a grid of
# 2^-24 UV units (6e-8; a 16384² texture's texel is 6.1e-5) and edge functions are evaluated in
# exact int64 arithmetic. Two triangles sharing an edge then compute exactly opposite values for
# every sample and the top-left rule gives a sample on the edge to exactly one of them, on every
# device: in floating point the two orientations of an edge round differently, and CUDA's
# multiply-add contraction (FMA) makes the rounding depend on the call site as well, which
# dropped or double-counted samples lying on shared diagonal edges. |uv| must stay below
# MAX_FIXED_UV so that products of coordinate differences fit in int64.
UV_FIXED_SCALE = wp.constant(wp.float64(16777216.0))
MAX_FIXED_UV = 32.0


@wp.func
def to_fixed(p: wp.vec2d) -> wp.vec2l:
    """UV point snapped to the 2^-24 fixed-point grid (exact: a power-of-two scale, then round)."""
    return wp.vec2l(wp.int64(wp.round(p[0] * UV_FIXED_SCALE)), wp.int64(wp.round(p[1] * UV_FIXED_SCALE)))


@wp.func
def fixed_edge_function(a: wp.vec2l, b: wp.vec2l, p: wp.vec2l) -> wp.int64:
    """Exact `edge_function` on fixed-point points: > 0 when p lies left of a→b."""
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])


@wp.func
def fixed_is_top_left(a: wp.vec2l, b: wp.vec2l) -> bool:
    """`is_top_left` on fixed-point points."""
    dy = b[1] - a[1]
    return dy < wp.int64(0) or (dy == wp.int64(0) and b[0] - a[0] < wp.int64(0))


@wp.func
def fixed_edge_owns(w: wp.int64, a: wp.vec2l, b: wp.vec2l) -> bool:
    return w > wp.int64(0) or (w == wp.int64(0) and fixed_is_top_left(a, b))


@wp.func
def fixed_twice_area(uvs: wp.array(dtype=wp.vec2d), f: int) -> wp.int64:
    """Twice the signed fixed-point UV area of face f (0: no sample can be inside it)."""
    return fixed_edge_function(to_fixed(uvs[3 * f]), to_fixed(uvs[3 * f + 1]), to_fixed(uvs[3 * f + 2]))


@wp.func
def is_top_left(a: wp.vec2d, b: wp.vec2d) -> bool:
    """Top-left rule for a counter-clockwise triangle (v up): an edge owns the points on it when
    it is a 'left' edge (going down) or a 'top' edge (horizontal, going left)."""
    dy = b[1] - a[1]
    dx = b[0] - a[0]
    return dy < wp.float64(0.0) or (dy == wp.float64(0.0) and dx < wp.float64(0.0))


@wp.func
def edge_owns(w: wp.float64, a: wp.vec2d, b: wp.vec2d) -> bool:
    return w > wp.float64(0.0) or (w == wp.float64(0.0) and is_top_left(a, b))


@wp.func
def closest_point_barycentric(p: wp.vec2d, a: wp.vec2d, b: wp.vec2d, c: wp.vec2d) -> wp.vec3d:
    """Barycentric weights (wa, wb, wc) of the point of triangle abc closest to p (Ericson,
    Real-Time Collision Detection §5.1.5), in 2-D, float64."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    one = wp.float64(1.0)
    zero = wp.float64(0.0)
    if d1 <= zero and d2 <= zero:
        return wp.vec3d(one, zero, zero)
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= zero and d4 <= d3:
        return wp.vec3d(zero, one, zero)
    vc = d1 * d4 - d3 * d2
    if vc <= zero and d1 >= zero and d3 <= zero:
        t = d1 / (d1 - d3)
        return wp.vec3d(one - t, t, zero)
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= zero and d5 <= d6:
        return wp.vec3d(zero, zero, one)
    vb = d5 * d2 - d1 * d6
    if vb <= zero and d2 >= zero and d6 <= zero:
        t = d2 / (d2 - d6)
        return wp.vec3d(one - t, zero, t)
    va = d3 * d6 - d5 * d4
    if va <= zero and (d4 - d3) >= zero and (d5 - d6) >= zero:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return wp.vec3d(zero, one - t, t)
    denom = one / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return wp.vec3d(one - v - w, v, w)


@wp.func
def triangle_overlaps_box(a: wp.vec2d, b: wp.vec2d, c: wp.vec2d, lo: wp.vec2d, hi: wp.vec2d) -> bool:
    """Separating-axis test of a 2-D triangle against an axis-aligned box (closed sets)."""
    if wp.max(wp.max(a[0], b[0]), c[0]) < lo[0] or wp.min(wp.min(a[0], b[0]), c[0]) > hi[0]:
        return False
    if wp.max(wp.max(a[1], b[1]), c[1]) < lo[1] or wp.min(wp.min(a[1], b[1]), c[1]) > hi[1]:
        return False
    # Triangle edge normals: the box is separated when all its corners lie strictly outside
    # one edge (the triangle is counter-clockwise, so 'outside' means a negative edge function).
    for k in range(3):
        p = a
        q = b
        if k == 1:
            p = b
            q = c
        elif k == 2:
            p = c
            q = a
        e0 = edge_function(p, q, lo)
        e1 = edge_function(p, q, hi)
        e2 = edge_function(p, q, wp.vec2d(lo[0], hi[1]))
        e3 = edge_function(p, q, wp.vec2d(hi[0], lo[1]))
        if wp.max(wp.max(e0, e1), wp.max(e2, e3)) < wp.float64(0.0):
            return False
    return True


@wp.func
def ccw_corners(uvs: wp.array(dtype=wp.vec2d), f: int) -> wp.vec3i:
    """Corner order (into uvs[3f + k]) that makes face f counter-clockwise in UV."""
    a = uvs[3 * f + 0]
    b = uvs[3 * f + 1]
    c = uvs[3 * f + 2]
    if edge_function(a, b, c) < wp.float64(0.0):
        return wp.vec3i(0, 2, 1)
    return wp.vec3i(0, 1, 2)


@wp.struct
class FaceSample:
    """Whether a UV point lies in a face (top-left rule) and its barycentrics there."""

    inside: int
    bary: wp.vec2f  # weights of the face's corners 0 and 1, in the face's own corner order


@wp.func
def sample_in_face(uvs: wp.array(dtype=wp.vec2d), f: int, p: wp.vec2d) -> FaceSample:
    """Coverage test of UV point p against face f, exact in fixed point (see UV_FIXED_SCALE): inside
    when the top-left rule gives it to the (counter-clockwise re-oriented) triangle; faces of zero
    fixed-point area contain nothing. The barycentrics are float64."""
    result = FaceSample()
    result.inside = 0
    swapped = False
    a = to_fixed(uvs[3 * f])
    b = to_fixed(uvs[3 * f + 1])
    c = to_fixed(uvs[3 * f + 2])
    area = fixed_edge_function(a, b, c)
    if area == wp.int64(0):
        return result  # zero UV area: no texel can be mapped onto this face
    if area < wp.int64(0):  # clockwise in UV: test the corners in the order (0, 2, 1)
        b = to_fixed(uvs[3 * f + 2])
        c = to_fixed(uvs[3 * f + 1])
        swapped = True
    q = to_fixed(p)
    wa = fixed_edge_function(b, c, q)
    wb = fixed_edge_function(c, a, q)
    wc = fixed_edge_function(a, b, q)
    if fixed_edge_owns(wa, b, c) and fixed_edge_owns(wb, c, a) and fixed_edge_owns(wc, a, b):
        result.inside = 1
        result.bary = face_bary(uvs, f, p, swapped)
    return result


@wp.struct
class FaceCorners:
    """A face's float64 UV corners in its test order (see `sample_in_face`) and the reciprocal
    of twice its signed area: what barycentrics at any point of it need."""

    a: wp.vec2d
    b: wp.vec2d
    c: wp.vec2d
    inv_area: wp.float64
    swapped: int


@wp.func
def face_corners(uvs: wp.array(dtype=wp.vec2d), f: int, swapped: bool) -> FaceCorners:
    """`FaceCorners` of face f (`swapped`: clockwise in UV, tested in corner order (0, 2, 1))."""
    corners = FaceCorners()
    corners.a = uvs[3 * f]
    corners.b = uvs[3 * f + 1]
    corners.c = uvs[3 * f + 2]
    corners.swapped = 0
    if swapped:
        corners.b = uvs[3 * f + 2]
        corners.c = uvs[3 * f + 1]
        corners.swapped = 1
    corners.inv_area = wp.float64(1.0) / edge_function(corners.a, corners.b, corners.c)
    return corners


@wp.func
def corner_bary(corners: FaceCorners, p: wp.vec2d) -> wp.vec2f:
    """Barycentrics of UV point p in the face, in the face's own corner order (float64, then
    rounded to float32)."""
    w0 = edge_function(corners.b, corners.c, p) * corners.inv_area
    w1 = edge_function(corners.c, corners.a, p) * corners.inv_area
    if corners.swapped != 0:  # corners were (0, 2, 1): corner 1's weight is the third one
        w1 = edge_function(corners.a, corners.b, p) * corners.inv_area
    return wp.vec2f(wp.float32(w0), wp.float32(w1))


@wp.func
def face_bary(uvs: wp.array(dtype=wp.vec2d), f: int, p: wp.vec2d, swapped: bool) -> wp.vec2f:
    """Barycentrics of UV point p in face f, in the face's own corner order (`corner_bary`)."""
    return corner_bary(face_corners(uvs, f, swapped), p)


@wp.func
def face_is_clockwise(uvs: wp.array(dtype=wp.vec2d), f: int) -> bool:
    """Whether face f is clockwise in fixed-point UV (`sample_in_face` then swaps corners 1, 2)."""
    return fixed_twice_area(uvs, f) < wp.int64(0)


@wp.func
def texel_inside_face(uvs: wp.array(dtype=wp.vec2d), f: int, x: int, y: int, width: int, height: int) -> bool:
    """Whether the whole square of texel (x, y) lies strictly inside face f in fixed point: then
    `sample_in_face` puts every sample of the texel in f (snapping is monotone, so a sample's
    fixed-point position lies in the box of the snapped corners, and edge functions positive at
    the four corners of a box are positive inside it)."""
    a = to_fixed(uvs[3 * f])
    b = to_fixed(uvs[3 * f + 1])
    c = to_fixed(uvs[3 * f + 2])
    area = fixed_edge_function(a, b, c)
    if area == wp.int64(0):
        return False
    if area < wp.int64(0):
        b = to_fixed(uvs[3 * f + 2])
        c = to_fixed(uvs[3 * f + 1])
    lo = to_fixed(texel_lo(x, y, width, height))
    hi = to_fixed(texel_hi(x, y, width, height))
    for k in range(4):
        q = lo
        if k == 1:
            q = hi
        elif k == 2:
            q = wp.vec2l(lo[0], hi[1])
        elif k == 3:
            q = wp.vec2l(hi[0], lo[1])
        zero = wp.int64(0)
        if fixed_edge_function(b, c, q) <= zero or fixed_edge_function(c, a, q) <= zero:
            return False
        if fixed_edge_function(a, b, q) <= zero:
            return False
    return True


@wp.struct
class SampleCover:
    """Every face containing one UV sample: the lowest-index one (the sample's face), how many
    contain it and the highest index (differs from `face` only where UV shells overlap)."""

    face: int
    bary: wp.vec2f
    count: int
    highest: int


@wp.func
def empty_cover() -> SampleCover:
    cover = SampleCover()
    cover.face = -1
    cover.bary = wp.vec2f(0.0, 0.0)
    cover.count = 0
    cover.highest = -1
    return cover


@wp.func
def add_to_cover(cover: SampleCover, uvs: wp.array(dtype=wp.vec2d), f: int, p: wp.vec2d) -> SampleCover:
    """`cover` updated with face f (a candidate that may or may not contain p)."""
    hit = sample_in_face(uvs, f, p)
    if hit.inside != 0:
        cover.count += 1
        cover.highest = wp.max(cover.highest, f)
        if cover.face < 0 or f < cover.face:
            cover.face = f
            cover.bary = hit.bary
    return cover


@wp.func
def cover_sample(uv_mesh: wp.uint64, uvs: wp.array(dtype=wp.vec2d), p: wp.vec2d) -> SampleCover:
    """The faces containing UV point p, found through the UV BVH (result independent of the
    BVH's layout: every containing face is visited and the lowest index wins)."""
    pf = wp.vec3(wp.float32(p[0]), wp.float32(p[1]), 0.0)
    pad = wp.vec3(QUERY_PAD, QUERY_PAD, 1.0)
    query = wp.mesh_query_aabb(uv_mesh, pf - pad, pf + pad)
    cover = empty_cover()
    f = int(0)
    while wp.mesh_query_aabb_next(query, f):
        cover = add_to_cover(cover, uvs, f, p)
    return cover


# Faces a texel keeps in registers: a texel whose square overlaps more faces than this falls
# back to one BVH query per sample (tiny triangles, far below a texel in UV).
TEXEL_FACE_CAPACITY = 8
vec8i = wp.types.vector(length=TEXEL_FACE_CAPACITY, dtype=wp.int32)


@wp.struct
class TexelFaces:
    """The faces of non-zero UV area whose triangle overlaps a texel's square (closed sets):
    a superset of the faces that contain any of its samples or make it a border texel."""

    count: int  # all of them, possibly more than TEXEL_FACE_CAPACITY
    faces: vec8i  # the first min(count, TEXEL_FACE_CAPACITY), in BVH order


@wp.func
def texel_lo(x: int, y: int, width: int, height: int) -> wp.vec2d:
    """Lower-left UV corner of texel (x, y) (row 0 at the top)."""
    return wp.vec2d(
        wp.float64(x) / wp.float64(width), wp.float64(1.0) - wp.float64(y + 1) / wp.float64(height)
    )


@wp.func
def texel_hi(x: int, y: int, width: int, height: int) -> wp.vec2d:
    """Upper-right UV corner of texel (x, y)."""
    return wp.vec2d(
        wp.float64(x + 1) / wp.float64(width), wp.float64(1.0) - wp.float64(y) / wp.float64(height)
    )


@wp.func
def square_query_box(lo: wp.vec2d, hi: wp.vec2d):
    """The float32 UV-BVH query box (lower, upper) of the UV square [lo, hi]: grown by QUERY_PAD
    so that float32 rounding never drops a face that meets the square."""
    pad = wp.vec3(QUERY_PAD, QUERY_PAD, 1.0)
    lo_f = wp.vec3(wp.float32(lo[0]), wp.float32(lo[1]), 0.0) - pad
    hi_f = wp.vec3(wp.float32(hi[0]), wp.float32(hi[1]), 0.0) + pad
    return lo_f, hi_f


@wp.func
def face_overlaps_square(uvs: wp.array(dtype=wp.vec2d), f: int, lo: wp.vec2d, hi: wp.vec2d) -> bool:
    """Whether UV face f meets the square [lo, hi] (`triangle_overlaps_box`, corners in
    counter-clockwise order)."""
    order = ccw_corners(uvs, f)
    return triangle_overlaps_box(uvs[3 * f + order[0]], uvs[3 * f + order[1]], uvs[3 * f + order[2]], lo, hi)


@wp.func
def keep_if_overlapping(
    faces: TexelFaces, uvs: wp.array(dtype=wp.vec2d), f: int, lo: wp.vec2d, hi: wp.vec2d
) -> TexelFaces:
    """`faces` with face f counted (and kept, while there is room) if it meets the texel's
    square [lo, hi]: the per-face step of `texel_faces` and `texel_faces_in_tile`."""
    result = faces
    if face_overlaps_square(uvs, f, lo, hi):
        if result.count < TEXEL_FACE_CAPACITY:
            result.faces[result.count] = f
        result.count += 1
    return result


@wp.func
def texel_faces(
    uv_mesh: wp.uint64, uvs: wp.array(dtype=wp.vec2d), x: int, y: int, width: int, height: int
) -> TexelFaces:
    """One UV BVH query for the whole texel (instead of one per sample)."""
    lo = texel_lo(x, y, width, height)
    hi = texel_hi(x, y, width, height)
    lo_f, hi_f = square_query_box(lo, hi)
    result = TexelFaces()
    result.count = 0
    query = wp.mesh_query_aabb(uv_mesh, lo_f, hi_f)
    f = int(0)
    while wp.mesh_query_aabb_next(query, f):
        if fixed_twice_area(uvs, f) == wp.int64(0):
            continue  # contains no sample (`sample_in_face`)
        result = keep_if_overlapping(result, uvs, f, lo, hi)
    return result


# UV faces a tile of texels keeps for its texels (`tile_faces`, `texel_faces_in_tile`): a tile
# meeting more falls back to one BVH query per texel (`texel_faces`).
TILE_FACE_CAPACITY = wp.constant(16)


@wp.func
def tile_faces(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    x0: int,
    y0: int,
    size: int,
    width: int,
    height: int,
    out: wp.array2d(dtype=wp.int32),
    row: int,
):
    """One UV BVH query for the size×size texels from (x0, y0): out[row, 0] = the number of
    faces of non-zero area whose boxes meet the block's padded square, out[row, 1 …] the first
    TILE_FACE_CAPACITY of them (BVH order). The block's square contains each of its texels'
    squares (also in float32), so these faces include every face `texel_faces` finds for any
    of its texels; the per-texel tests are left to `texel_faces_in_tile`."""
    lo = texel_lo(x0, y0 + size - 1, width, height)
    hi = texel_hi(x0 + size - 1, y0, width, height)
    lo_f, hi_f = square_query_box(lo, hi)
    count = int(0)
    query = wp.mesh_query_aabb(uv_mesh, lo_f, hi_f)
    f = int(0)
    while wp.mesh_query_aabb_next(query, f):
        if fixed_twice_area(uvs, f) == wp.int64(0):
            continue  # contains no sample (`sample_in_face`)
        if count < TILE_FACE_CAPACITY:
            out[row, 1 + count] = f
        count += 1
    out[row, 0] = count


@wp.func
def texel_faces_in_tile(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    faces_of_tile: wp.array2d(dtype=wp.int32),
    row: int,
    x: int,
    y: int,
    width: int,
    height: int,
) -> TexelFaces:
    """`texel_faces` of texel (x, y) from its tile's faces (row `row` of `tile_faces`'s output),
    the same set without a BVH query: the faces of the tile whose triangle overlaps the texel's
    square. (`texel_faces` tests exactly these faces, after a box test that every one of them
    passes: a triangle meeting the square has a float32 box within QUERY_PAD of it.) A tile with
    more than TILE_FACE_CAPACITY faces queries the BVH (`texel_faces`)."""
    n = faces_of_tile[row, 0]
    if n > TILE_FACE_CAPACITY:
        return texel_faces(uv_mesh, uvs, x, y, width, height)
    lo = texel_lo(x, y, width, height)
    hi = texel_hi(x, y, width, height)
    result = TexelFaces()
    result.count = 0
    for k in range(n):
        result = keep_if_overlapping(result, uvs, faces_of_tile[row, 1 + k], lo, hi)
    return result


@wp.func
def cover_texel_sample(
    uv_mesh: wp.uint64, uvs: wp.array(dtype=wp.vec2d), candidates: TexelFaces, p: wp.vec2d
) -> SampleCover:
    """`cover_sample` for a sample of the texel whose overlapping faces are `candidates`: the
    same answer, from registers unless the texel overflowed its capacity."""
    if candidates.count > TEXEL_FACE_CAPACITY:
        return cover_sample(uv_mesh, uvs, p)
    cover = empty_cover()
    for k in range(candidates.count):
        cover = add_to_cover(cover, uvs, candidates.faces[k], p)
    return cover


@wp.func
def border_distance_sq(uvs: wp.array(dtype=wp.vec2d), f: int, lo: wp.vec2d, hi: wp.vec2d) -> wp.float64:
    """Squared UV distance from the texel centre to face f when f overlaps the texel square,
    else -1 (not a border candidate)."""
    order = ccw_corners(uvs, f)
    a = uvs[3 * f + order[0]]
    b = uvs[3 * f + order[1]]
    c = uvs[3 * f + order[2]]
    if edge_function(a, b, c) <= wp.float64(0.0):
        return wp.float64(-1.0)
    if not triangle_overlaps_box(a, b, c, lo, hi):
        return wp.float64(-1.0)
    centre = (lo + hi) * wp.float64(0.5)
    w = closest_point_barycentric(centre, a, b, c)
    q = a * w[0] + b * w[1] + c * w[2]
    return wp.length_sq(q - centre)


@wp.func
def border_face(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    candidates: TexelFaces,
    x: int,
    y: int,
    width: int,
    height: int,
) -> int:
    """Conservative rasterisation of a texel none of whose samples lies inside a face: the
    overlapping face nearest to the texel centre (ties: lowest index), -1 when none overlaps."""
    lo = texel_lo(x, y, width, height)
    hi = texel_hi(x, y, width, height)
    best = int(-1)
    best_d2 = wp.float64(0.0)
    if candidates.count <= TEXEL_FACE_CAPACITY:
        for k in range(candidates.count):
            f = candidates.faces[k]
            d2 = border_distance_sq(uvs, f, lo, hi)
            if d2 >= wp.float64(0.0) and (best < 0 or d2 < best_d2 or (d2 == best_d2 and f < best)):
                best = f
                best_d2 = d2
        return best
    lo_f, hi_f = square_query_box(lo, hi)
    query = wp.mesh_query_aabb(uv_mesh, lo_f, hi_f)
    f = int(0)
    while wp.mesh_query_aabb_next(query, f):
        d2 = border_distance_sq(uvs, f, lo, hi)
        if d2 >= wp.float64(0.0) and (best < 0 or d2 < best_d2 or (d2 == best_d2 and f < best)):
            best = f
            best_d2 = d2
    return best


@wp.func
def border_sample_bary(uvs: wp.array(dtype=wp.vec2d), f: int, p: wp.vec2d) -> wp.vec2f:
    """Barycentrics (face's own corner order) of the point of face f nearest to UV point p."""
    w = closest_point_barycentric(p, uvs[3 * f + 0], uvs[3 * f + 1], uvs[3 * f + 2])
    return wp.vec2f(wp.float32(w[0]), wp.float32(w[1]))


@wp.kernel
def rasterize_samples_kernel(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    n: int,
    width: int,
    height: int,
    row0: int,
    face_out: wp.array3d(dtype=wp.int32),
    bary_out: wp.array3d(dtype=wp.vec2f),
    cover_count: wp.array3d(dtype=wp.int32),
    other_face: wp.array3d(dtype=wp.int32),
):
    """One thread per sub-sample (dim = (rows, W, n·n)) of image rows row0 … row0 + rows − 1:
    the lowest-index face whose UV triangle contains the sample, its barycentrics, how many
    faces contain it and the highest such face (equal to face_out unless UV shells overlap).
    Output arrays are indexed by chunk-local row."""
    y, x, s = wp.tid()
    cover = cover_sample(uv_mesh, uvs, sample_uv(x, y + row0, s, n, width, height))
    face_out[y, x, s] = cover.face
    bary_out[y, x, s] = cover.bary
    cover_count[y, x, s] = cover.count
    other_face[y, x, s] = cover.highest


@wp.kernel
def rasterize_border_kernel(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    n: int,
    width: int,
    height: int,
    row0: int,
    face_out: wp.array3d(dtype=wp.int32),
    bary_out: wp.array3d(dtype=wp.vec2f),
    border: wp.array2d(dtype=wp.int32),
):
    """Conservative rasterisation (dim = (H, W)): a texel none of whose samples lies inside a face,
    but whose square footprint overlaps one, is given the face nearest to its centre (ties: lowest
    index); each of its samples gets the barycentrics of the nearest point of that face.
    Rows as in `rasterize_samples_kernel`."""
    y, x = wp.tid()
    gy = y + row0
    nn = n * n
    for s in range(nn):
        if face_out[y, x, s] >= 0:
            return
    best = border_face(uv_mesh, uvs, texel_faces(uv_mesh, uvs, x, gy, width, height), x, gy, width, height)
    if best < 0:
        return
    border[y, x] = 1
    for s in range(nn):
        face_out[y, x, s] = best
        bary_out[y, x, s] = border_sample_bary(uvs, best, sample_uv(x, gy, s, n, width, height))


@wp.kernel
def jump_flood_kernel(
    seeds_in: wp.array2d(dtype=wp.int32),
    step: int,
    seeds_out: wp.array2d(dtype=wp.int32),
):
    """One jump-flooding pass (Rong & Tan 2006): each texel keeps the nearest seed (a covered
    texel, stored as its linear index y·W + x) among its own and those of the 8 texels `step`
    away. Ties go to the lowest seed index, so the result is deterministic."""
    y, x = wp.tid()
    height = seeds_in.shape[0]
    width = seeds_in.shape[1]
    best = seeds_in[y, x]
    best_d2 = int(-1)
    if best >= 0:
        dx = best % width - x
        dy = best // width - y
        best_d2 = dx * dx + dy * dy
    for j in range(-1, 2):
        for i in range(-1, 2):
            sx = x + i * step
            sy = y + j * step
            if sx < 0 or sy < 0 or sx >= width or sy >= height:
                continue
            cand = seeds_in[sy, sx]
            if cand < 0:
                continue
            cx = cand % width - x
            cy = cand // width - y
            d2 = cx * cx + cy * cy
            if best_d2 < 0 or d2 < best_d2 or (d2 == best_d2 and cand < best):
                best = cand
                best_d2 = d2
    seeds_out[y, x] = best


@wp.kernel
def seed_kernel(covered: wp.array2d(dtype=wp.uint8), seeds: wp.array2d(dtype=wp.int32)):
    """Jump-flooding seeds: each covered texel (covered > 0) is its own seed (linear index
    y·W + x), every other texel has none (-1)."""
    y, x = wp.tid()
    seeds[y, x] = wp.where(covered[y, x] > wp.uint8(0), y * covered.shape[1] + x, -1)


@wp.func
def fill_source(
    seeds: wp.array2d(dtype=wp.int32), covered: wp.array2d(dtype=wp.uint8), max_d2: int, y: int, x: int
) -> int:
    """Linear index of the texel whose value texel (x, y) takes: itself when covered, its nearest
    seed within sqrt(max_d2) texels (max_d2 < 0: no limit), or -1 (stays zero)."""
    width = seeds.shape[1]
    if covered[y, x] > wp.uint8(0):
        return y * width + x
    seed = seeds[y, x]
    if seed >= 0:
        dx = seed % width - x
        dy = seed // width - y
        if max_d2 < 0 or dx * dx + dy * dy <= max_d2:
            return seed
    return -1


@wp.kernel
def fill_from_seeds_kernel(
    values: wp.array2d(dtype=wp.float32),
    seeds: wp.array2d(dtype=wp.int32),
    covered: wp.array2d(dtype=wp.uint8),
    max_d2: int,
    out: wp.array2d(dtype=wp.float32),
):
    """Dilate channel `ch` of values ((H·W, C), one thread per (texel, channel)): each texel
    takes the value of its `fill_source`, or 0."""
    t, ch = wp.tid()
    width = seeds.shape[1]
    source = fill_source(seeds, covered, max_d2, t // width, t % width)
    v = wp.float32(0.0)
    if source >= 0:
        v = values[source, ch]
    out[t, ch] = v


@wp.kernel
def locate_points_kernel(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    points: wp.array(dtype=wp.vec2d),
    tolerance: wp.float64,
    face_out: wp.array(dtype=wp.int32),
    bary_out: wp.array(dtype=wp.vec2f),
):
    """Point location in UV space (dim = number of points): the lowest-index face whose closed
    UV triangle, grown by `tolerance` (UV units) at its edges, contains each point, with its
    barycentrics clamped to the triangle. Unlike texel sampling this includes boundaries, so
    grid points on a chart's outline (u = 0, say) are found."""
    i = wp.tid()
    p = points[i]
    pf = wp.vec3(wp.float32(p[0]), wp.float32(p[1]), 0.0)
    pad = wp.vec3(QUERY_PAD + wp.float32(tolerance), QUERY_PAD + wp.float32(tolerance), 1.0)
    query = wp.mesh_query_aabb(uv_mesh, pf - pad, pf + pad)
    best = int(-1)
    best_bary = wp.vec2f(0.0, 0.0)
    f = int(0)
    while wp.mesh_query_aabb_next(query, f):
        a = uvs[3 * f + 0]
        b = uvs[3 * f + 1]
        c = uvs[3 * f + 2]
        area = edge_function(a, b, c)
        if area == wp.float64(0.0):
            continue
        w = closest_point_barycentric(p, a, b, c)
        q = a * w[0] + b * w[1] + c * w[2]
        if wp.length(q - p) <= tolerance and (best < 0 or f < best):
            best = f
            best_bary = wp.vec2f(wp.float32(w[0]), wp.float32(w[1]))
    face_out[i] = best
    bary_out[i] = best_bary
