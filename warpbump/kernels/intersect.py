"""Self-intersection detection of a triangle mesh (device code only).

One thread per triangle: the broad phase is ``wp.mesh_query_aabb`` on the mesh's (float32) BVH
with the triangle's padded box; every candidate ``j > i`` (so each pair is tested once) goes to a
float64 narrow phase chosen by *topology*, counted in shared **welded** vertices: corners at equal
float64 positions are one vertex (the two copies of a UV-seam vertex, and -0.0 == +0.0), compared
in the kernel — no host-side weld, the vertex ids themselves are never compared:

===========  ==========================================================================
shared       rule (CGAL Polygon Mesh Processing's rule set, with touching made precise)
===========  ==========================================================================
0            the general test `triangles_cross`
1 (vertex)   the edge opposite the shared vertex of one triangle properly crosses the other
             triangle's plane, and the two crossing chords leave the shared vertex in the
             *same* direction (`vertex_pair_crosses`; coplanar pairs: 2-D overlap)
2 (edge)     the triangles are coplanar and their apexes lie on the same side of the shared
             edge (they overlap / fold back onto each other; `edge_pair_overlaps`)
3            duplicate face (any winding): always intersecting
===========  ==========================================================================

**What counts as intersecting.** Two triangles intersect when their *relative interiors* (the open
triangles) meet; every rule above is that definition specialised to its topology. So only proper
crossings and coplanar overlaps of positive area count. Contact confined to the triangles'
boundaries is touching, never intersecting: triangles sharing an edge or a vertex, a vertex or an
edge resting on the other triangle (from one side), edges crossing edges, coplanar triangles
touching along an edge or at a point, T-junctions.

**Tolerance.** Every pair is first translated to the centre of its joint bounding box and divided
by that box's largest extent σ, so all decisions are scale-independent. Then a distance of at most
`TOUCH_TOLERANCE` (1e-10 σ) counts as zero: a vertex that close to the other triangle's plane lies
*on* it, triangles whose vertices all lie that close to the other's plane are coplanar (decided in
2-D on the dominant-axis projection, by separating edge lines), and interval overlaps or in-plane
penetrations of at most that length are touching. These are float64 decisions, not exact
predicates; they agree with an exact (rational) evaluation of the definition unless a
configuration is within ~1e-10 σ of touching.

Triangles whose area is (relatively) zero, ``|e1 × e2| <= DEGENERATE_RELATIVE_AREA · Lmax²``, are
flagged DEGENERATE by `prepare_faces` and skipped by the narrow phase (they have no plane). A face
with two corners at one position is always degenerate, so the narrow phase only ever sees faces
with three distinct positions.

Spaces and units: positions are float64 mesh units, object space. The BVH holds float32 copies of
``positions − center`` (`bvh_points`; center = middle of the bounding box of all positions,
`partial_bounds` + `reduce_bounds`, kept on the device); query boxes are built the same way and
padded by `BOX_PAD_FLOAT32` of the coordinate magnitude (covers float32 rounding of both boxes)
plus `BOX_PAD_RELATIVE` of the triangle's extent, so a pair that touches in float64 is always a
candidate. Warp's AABB query tests each triangle's own float32 box, so the candidate set does not
depend on the BVH constructor or its leaf size.

Launch order (host: `warpbump.displacement.intersect.check_self_intersections`): `partial_bounds`,
`reduce_bounds`, `bvh_points`, `prepare_faces` (int32 indices + per-face flags), ``wp.Mesh``,
then the pair search, one of two that find the same pairs:

* fused (the CPU's): `find_intersecting_pairs`, one thread per face, broad and narrow phase
  together;
* split (CUDA's): `count_candidates`, an inclusive scan of the counts, `gather_candidates`
  (candidate pairs into a buffer, in windows if they are many), `check_candidates` (one thread
  per candidate pair).

``counters`` (int64): [0] intersecting pairs, [1] candidate pairs (fused search only), [2]
flagged faces.
"""

import warp as wp

from ..types import IntersectionFlag

wp.set_module_options({"enable_backward": False})

DEGENERATE_RELATIVE_AREA = 1.0e-10
"""A face is degenerate when twice its area is at most this times its longest edge squared
(its smallest height is below ~1e-10 of its longest edge)."""
TOUCH_TOLERANCE = 1.0e-10
"""Distances up to this fraction of a pair's size count as zero (contact, not crossing)."""
BOX_PAD_RELATIVE = 1.0e-6
BOX_PAD_FLOAT32 = 4.0e-7

_DEGENERATE = wp.constant(wp.float64(DEGENERATE_RELATIVE_AREA))
_EPS = wp.constant(wp.float64(TOUCH_TOLERANCE))
_PAD_REL = wp.constant(wp.float64(BOX_PAD_RELATIVE))
_PAD_F32 = wp.constant(wp.float64(BOX_PAD_FLOAT32))
_BIG = wp.constant(wp.float64(1.0e300))


# ----------------------------------------------------------------------------------- helpers
@wp.func
def triangle_degenerate(a: wp.vec3d, b: wp.vec3d, c: wp.vec3d) -> int:
    """1 when the triangle's area is zero relative to its size (scale-free), else 0."""
    e0 = b - a
    e1 = c - b
    e2 = a - c
    lmax = wp.max(wp.max(wp.length_sq(e0), wp.length_sq(e1)), wp.length_sq(e2))
    twice_area = wp.length(wp.cross(e0, c - a))
    if lmax <= wp.float64(0.0) or twice_area <= _DEGENERATE * lmax:
        return 1
    return 0


@wp.func
def snap(d: wp.float64) -> wp.float64:
    """A normalised distance of at most the tolerance is exactly zero (contact)."""
    if wp.abs(d) <= _EPS:
        return wp.float64(0.0)
    return d


@wp.func
def dominant_axis(n: wp.vec3d) -> int:
    ax = wp.abs(n[0])
    ay = wp.abs(n[1])
    az = wp.abs(n[2])
    if ax >= ay and ax >= az:
        return 0
    if ay >= az:
        return 1
    return 2


@wp.func
def project2(p: wp.vec3d, axis: int) -> wp.vec2d:
    """Drop coordinate `axis` (the dominant axis of the plane normal)."""
    if axis == 0:
        return wp.vec2d(p[1], p[2])
    if axis == 1:
        return wp.vec2d(p[2], p[0])
    return wp.vec2d(p[0], p[1])


@wp.func
def cross2(a: wp.vec2d, b: wp.vec2d) -> wp.float64:
    return a[0] * b[1] - a[1] * b[0]


@wp.func
def edge_separates(a: wp.vec2d, b: wp.vec2d, c: wp.vec2d, q0: wp.vec2d, q1: wp.vec2d, q2: wp.vec2d) -> int:
    """1 when the line through edge ab (of a triangle whose third vertex is c) has q0, q1, q2 all
    on its far side or on it (within the tolerance): the open triangles cannot overlap."""
    e = b - a
    length = wp.length(e)
    side = cross2(e, c - a)
    if side < wp.float64(0.0):
        length = -length
    s0 = cross2(e, q0 - a) / length
    s1 = cross2(e, q1 - a) / length
    s2 = cross2(e, q2 - a) / length
    if s0 <= _EPS and s1 <= _EPS and s2 <= _EPS:
        return 1
    return 0


@wp.func
def coplanar_overlap(
    p0: wp.vec3d, p1: wp.vec3d, p2: wp.vec3d, q0: wp.vec3d, q1: wp.vec3d, q2: wp.vec3d, axis: int
) -> int:
    """1 when two coplanar triangles overlap with positive area (separating-axis test on the
    edge lines of both, in the projection that drops `axis`); touching is not overlap."""
    a0 = project2(p0, axis)
    a1 = project2(p1, axis)
    a2 = project2(p2, axis)
    b0 = project2(q0, axis)
    b1 = project2(q1, axis)
    b2 = project2(q2, axis)
    if edge_separates(a0, a1, a2, b0, b1, b2) != 0:
        return 0
    if edge_separates(a1, a2, a0, b0, b1, b2) != 0:
        return 0
    if edge_separates(a2, a0, a1, b0, b1, b2) != 0:
        return 0
    if edge_separates(b0, b1, b2, a0, a1, a2) != 0:
        return 0
    if edge_separates(b1, b2, b0, a0, a1, a2) != 0:
        return 0
    if edge_separates(b2, b0, b1, a0, a1, a2) != 0:
        return 0
    return 1


@wp.func
def chord_interval(
    p0: wp.vec3d,
    p1: wp.vec3d,
    p2: wp.vec3d,
    d0: wp.float64,
    d1: wp.float64,
    d2: wp.float64,
    u: wp.vec3d,
) -> wp.vec2d:
    """(lo, hi) of the chord where a triangle with snapped signed plane distances d0..d2 (both
    signs present) crosses the other plane, as positions along the unit line direction u."""
    lo = _BIG
    hi = -_BIG
    zero = wp.float64(0.0)
    if d0 == zero:
        t = wp.dot(u, p0)
        lo = wp.min(lo, t)
        hi = wp.max(hi, t)
    if d1 == zero:
        t = wp.dot(u, p1)
        lo = wp.min(lo, t)
        hi = wp.max(hi, t)
    if d2 == zero:
        t = wp.dot(u, p2)
        lo = wp.min(lo, t)
        hi = wp.max(hi, t)
    if d0 * d1 < zero:
        t = wp.dot(u, p0 + (p1 - p0) * (d0 / (d0 - d1)))
        lo = wp.min(lo, t)
        hi = wp.max(hi, t)
    if d1 * d2 < zero:
        t = wp.dot(u, p1 + (p2 - p1) * (d1 / (d1 - d2)))
        lo = wp.min(lo, t)
        hi = wp.max(hi, t)
    if d2 * d0 < zero:
        t = wp.dot(u, p2 + (p0 - p2) * (d2 / (d2 - d0)))
        lo = wp.min(lo, t)
        hi = wp.max(hi, t)
    return wp.vec2d(lo, hi)


# ------------------------------------------------------------------------------ narrow phase
@wp.func
def triangles_cross(
    p0: wp.vec3d, p1: wp.vec3d, p2: wp.vec3d, q0: wp.vec3d, q1: wp.vec3d, q2: wp.vec3d
) -> int:
    """General test for triangles with no shared vertex, normalised coordinates: 1 when the open
    triangles meet (a proper crossing, or a coplanar overlap of positive area)."""
    zero = wp.float64(0.0)
    n1 = wp.normalize(wp.cross(p1 - p0, p2 - p0))
    n2 = wp.normalize(wp.cross(q1 - q0, q2 - q0))
    dp0 = snap(wp.dot(n2, p0 - q0))
    dp1 = snap(wp.dot(n2, p1 - q0))
    dp2 = snap(wp.dot(n2, p2 - q0))
    if dp0 == zero and dp1 == zero and dp2 == zero:
        return coplanar_overlap(p0, p1, p2, q0, q1, q2, dominant_axis(n2))
    dq0 = snap(wp.dot(n1, q0 - p0))
    dq1 = snap(wp.dot(n1, q1 - p0))
    dq2 = snap(wp.dot(n1, q2 - p0))
    if dq0 == zero and dq1 == zero and dq2 == zero:
        return coplanar_overlap(p0, p1, p2, q0, q1, q2, dominant_axis(n1))
    # each open triangle must have vertices strictly on both sides of the other's plane
    if wp.min(wp.min(dp0, dp1), dp2) >= zero or wp.max(wp.max(dp0, dp1), dp2) <= zero:
        return 0
    if wp.min(wp.min(dq0, dq1), dq2) >= zero or wp.max(wp.max(dq0, dq1), dq2) <= zero:
        return 0
    # both chords lie on the planes' common line: the open chords must overlap
    u = wp.normalize(wp.cross(n1, n2))
    i1 = chord_interval(p0, p1, p2, dp0, dp1, dp2, u)
    i2 = chord_interval(q0, q1, q2, dq0, dq1, dq2, u)
    overlap = wp.min(i1[1], i2[1]) - wp.max(i1[0], i2[0])
    if overlap > _EPS:
        return 1
    return 0


@wp.func
def vertex_pair_crosses(v: wp.vec3d, a: wp.vec3d, b: wp.vec3d, c: wp.vec3d, d: wp.vec3d) -> int:
    """Triangles (v, a, b) and (v, c, d) sharing only the vertex v (normalised coordinates).

    Non-coplanar: the open triangles meet iff the opposite edge ab crosses the plane of (v, c, d)
    strictly (a and b on opposite sides), cd crosses the plane of (v, a, b) strictly, and the two
    chords v→x1 (x1 on ab) and v→x2 (x2 on cd), which lie on the planes' common line, point the
    same way. Coplanar: 2-D overlap of positive area. Touching at v (or along a line from v) is
    not intersecting."""
    zero = wp.float64(0.0)
    n1 = wp.normalize(wp.cross(a - v, b - v))
    n2 = wp.normalize(wp.cross(c - v, d - v))
    da = snap(wp.dot(n2, a - v))
    db = snap(wp.dot(n2, b - v))
    if da == zero and db == zero:
        return coplanar_overlap(v, a, b, v, c, d, dominant_axis(n2))
    dc = snap(wp.dot(n1, c - v))
    dd = snap(wp.dot(n1, d - v))
    if dc == zero and dd == zero:
        return coplanar_overlap(v, a, b, v, c, d, dominant_axis(n1))
    if da * db >= zero or dc * dd >= zero:
        return 0
    x1 = a + (b - a) * (da / (da - db)) - v
    x2 = c + (d - c) * (dc / (dc - dd)) - v
    if wp.dot(x1, x2) > zero:
        return 1
    return 0


@wp.func
def edge_pair_overlaps(v0: wp.vec3d, v1: wp.vec3d, a1: wp.vec3d, a2: wp.vec3d) -> int:
    """Triangles (v0, v1, a1) and (v0, v1, a2) sharing the edge v0v1 (normalised coordinates):
    1 iff they are coplanar (either apex within the tolerance of the other's plane) and the apexes
    lie on the same side of the shared edge, i.e. one folds back onto the other."""
    e = v1 - v0
    n1 = wp.normalize(wp.cross(e, a1 - v0))
    n2 = wp.normalize(wp.cross(e, a2 - v0))
    h2 = wp.abs(wp.dot(n1, a2 - v0))
    h1 = wp.abs(wp.dot(n2, a1 - v0))
    if h1 > _EPS and h2 > _EPS:
        return 0
    s1 = wp.dot(wp.cross(e, a1 - v0), n1)
    s2 = wp.dot(wp.cross(e, a2 - v0), n1)
    if s1 * s2 > wp.float64(0.0):
        return 1
    return 0


@wp.func
def single_bit(m: int) -> int:
    """Index of the set bit of a one-bit mask over three corners."""
    if m == 1:
        return 0
    if m == 2:
        return 1
    return 2


@wp.func
def rotated_rows(m: wp.mat33d, k: int) -> wp.mat33d:
    """Rows k, k+1, k+2 (mod 3) of m. Written with constant indices only: indexing a matrix by
    a runtime value would put it in local memory (7 % slower narrow phase on an H100)."""
    if k == 0:
        return m
    if k == 1:
        return wp.mat33d(m[1, 0], m[1, 1], m[1, 2], m[2, 0], m[2, 1], m[2, 2], m[0, 0], m[0, 1], m[0, 2])
    return wp.mat33d(m[2, 0], m[2, 1], m[2, 2], m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2])


@wp.func
def row(m: wp.mat33d, r: int) -> wp.vec3d:
    return wp.vec3d(m[r, 0], m[r, 1], m[r, 2])


@wp.func
def shared_corners(
    p0: wp.vec3d, p1: wp.vec3d, p2: wp.vec3d, q0: wp.vec3d, q1: wp.vec3d, q2: wp.vec3d
) -> wp.vec2i:
    """(mi, mj): bit k of mi is set when corner k of the first face lies at the position of a
    corner of the second (float64 ``==``: bit-identical, or differing only in the sign of zero),
    and bit l of mj likewise — the welded-vertex topology, without vertex ids."""
    pp = wp.mat33d(p0[0], p0[1], p0[2], p1[0], p1[1], p1[2], p2[0], p2[1], p2[2])
    qq = wp.mat33d(q0[0], q0[1], q0[2], q1[0], q1[1], q1[2], q2[0], q2[1], q2[2])
    mi = int(0)
    mj = int(0)
    for k in range(3):
        for l in range(3):
            if pp[k] == qq[l]:
                mi = mi | (1 << k)
                mj = mj | (1 << l)
    return wp.vec2i(mi, mj)


@wp.func
def faces_intersect(
    p0: wp.vec3d, p1: wp.vec3d, p2: wp.vec3d, q0: wp.vec3d, q1: wp.vec3d, q2: wp.vec3d
) -> int:
    """Narrow phase for two non-degenerate faces given by their corner positions (mesh units).

    Topology is decided by *position*: corners at equal positions (float64 ``==``, so bit-identical
    positions and also -0.0 == +0.0) are shared, whatever their vertex ids — the welded-vertex rule
    without a weld. A non-degenerate face has three distinct positions, so each corner of one face
    matches at most one corner of the other."""
    masks = shared_corners(p0, p1, p2, q0, q1, q2)
    mi = masks[0]
    mj = masks[1]
    shared = (mi & 1) + ((mi >> 1) & 1) + ((mi >> 2) & 1)
    if shared == 3:
        return 1  # duplicate face
    lo = wp.min(wp.min(wp.min(p0, p1), wp.min(p2, q0)), wp.min(q1, q2))
    hi = wp.max(wp.max(wp.max(p0, p1), wp.max(p2, q0)), wp.max(q1, q2))
    ext = hi - lo
    sigma = wp.max(wp.max(ext[0], ext[1]), ext[2])
    origin = (lo + hi) * wp.float64(0.5)
    inv = wp.float64(1.0) / sigma
    a0 = (p0 - origin) * inv
    a1 = (p1 - origin) * inv
    a2 = (p2 - origin) * inv
    b0 = (q0 - origin) * inv
    b1 = (q1 - origin) * inv
    b2 = (q2 - origin) * inv
    if shared == 0:
        return triangles_cross(a0, a1, a2, b0, b1, b2)
    # the corners of both faces rotated so that the shared corner(s) come first (shared edge:
    # the apex first); constant-index rotations keep the corners in registers
    k = int(0)
    l = int(0)
    if shared == 1:
        k = single_bit(mi)
        l = single_bit(mj)
    else:
        k = single_bit(7 ^ mi)  # the free (apex) corner
        l = single_bit(7 ^ mj)
    pn = rotated_rows(wp.mat33d(a0[0], a0[1], a0[2], a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]), k)
    qn = rotated_rows(wp.mat33d(b0[0], b0[1], b0[2], b1[0], b1[1], b1[2], b2[0], b2[1], b2[2]), l)
    if shared == 1:
        return vertex_pair_crosses(row(pn, 0), row(pn, 1), row(pn, 2), row(qn, 1), row(qn, 2))
    # shared edge: the shared vertices are fi's corners other than its apex; take them from fi
    return edge_pair_overlaps(row(pn, 1), row(pn, 2), row(pn, 0), row(qn, 0))


# ----------------------------------------------------------------------------------- kernels
@wp.func
def face_inverted(ra: wp.vec3d, rb: wp.vec3d, rc: wp.vec3d, a: wp.vec3d, b: wp.vec3d, c: wp.vec3d) -> int:
    """1 when the map from the rest triangle (ra, rb, rc) to (a, b, c) turns the face over: its
    2×2 tangential Jacobian J does not have both eigenvalues' real parts positive, i.e.
    not (det J > 0 and tr J > 0). det J < 0: the normal points against the rest normal;
    det J > 0, tr J < 0: the face collapsed through a point and came out everted."""
    e1 = rb - ra
    e2 = rc - ra
    m1 = b - a
    m2 = c - a
    n0 = wp.cross(e1, e2)
    det = wp.dot(wp.cross(m1, m2), n0)  # = det J · |n0|²
    tr = wp.dot(wp.cross(m1, e2) + wp.cross(e1, m2), n0)  # = tr J · |n0|²
    zero = wp.float64(0.0)
    if det > zero and tr > zero:
        return 0
    return 1


@wp.func
def bounds_center(bounds: wp.array(dtype=wp.vec3d)) -> wp.vec3d:
    """Centre of the box (bounds[0], bounds[1]): the origin of the float32 BVH copy."""
    return (bounds[0] + bounds[1]) * wp.float64(0.5)


@wp.kernel
def partial_bounds(
    points: wp.array(dtype=wp.vec3d),
    lowers: wp.array(dtype=wp.vec3d),
    uppers: wp.array(dtype=wp.vec3d),
):
    """Thread t of T = len(lowers) <= len(points): bounds of points t, t + T, t + 2T, ...
    (grid-stride, so neighbouring threads read neighbouring points)."""
    t = wp.tid()
    stride = lowers.shape[0]
    n = points.shape[0]
    lo = points[t]
    hi = lo
    i = t + stride
    while i < n:
        p = points[i]
        lo = wp.min(lo, p)
        hi = wp.max(hi, p)
        i += stride
    lowers[t] = lo
    uppers[t] = hi


@wp.kernel
def reduce_bounds(
    lowers: wp.array(dtype=wp.vec3d),
    uppers: wp.array(dtype=wp.vec3d),
    stride: int,
    bounds: wp.array(dtype=wp.vec3d),
):
    """Thread t of `stride` folds partials t, t + stride, ... into bounds[0] (min) and bounds[1]
    (max), which start at (+inf, -inf). Few threads, so the atomics hardly contend."""
    t = wp.tid()
    n = lowers.shape[0]
    lo = lowers[t]
    hi = uppers[t]
    i = t + stride
    while i < n:
        lo = wp.min(lo, lowers[i])
        hi = wp.max(hi, uppers[i])
        i += stride
    wp.atomic_min(bounds, 0, lo)
    wp.atomic_max(bounds, 1, hi)


@wp.kernel
def bvh_points(
    points: wp.array(dtype=wp.vec3d),
    bounds: wp.array(dtype=wp.vec3d),
    out: wp.array(dtype=wp.vec3),
):
    """out[v] = float32(points[v] − centre of bounds): the BVH's copy (float64 subtraction, one
    rounding)."""
    v = wp.tid()
    out[v] = wp.vec3(points[v] - bounds_center(bounds))


@wp.kernel
def prepare_faces(
    faces: wp.array(dtype=wp.vec3i),
    points: wp.array(dtype=wp.vec3d),
    ref_points: wp.array(dtype=wp.vec3d),
    has_reference: int,
    flags: wp.array(dtype=wp.uint8),
    counters: wp.array(dtype=wp.int64),
):
    """Per face f: flags[f] = IntersectionFlag.DEGENERATE for faces of (relatively) zero area; else, with a
    reference (the same faces over rest positions `ref_points`), IntersectionFlag.FLIPPED when
    `face_inverted` (never for faces that are degenerate in the reference); else 0. counters[2]
    counts the flagged faces."""
    f = wp.tid()
    idx = faces[f]
    i0 = idx[0]
    i1 = idx[1]
    i2 = idx[2]
    a = points[i0]
    b = points[i1]
    c = points[i2]
    flag = int(0)
    if triangle_degenerate(a, b, c) != 0:
        flag = IntersectionFlag.DEGENERATE
    elif has_reference != 0:
        ra = ref_points[i0]
        rb = ref_points[i1]
        rc = ref_points[i2]
        if triangle_degenerate(ra, rb, rc) == 0 and face_inverted(ra, rb, rc, a, b, c) != 0:
            flag = IntersectionFlag.FLIPPED
    flags[f] = wp.uint8(flag)
    if flag != 0:
        wp.atomic_add(counters, 2, wp.int64(1))


@wp.func
def query_box(p0: wp.vec3d, p1: wp.vec3d, p2: wp.vec3d, center: wp.vec3d):
    """(lower, upper) float32 query box of the triangle (p0, p1, p2) in the BVH's frame (points
    − center), padded so that every face within float64 contact of it is a candidate."""
    a = p0 - center
    b = p1 - center
    c = p2 - center
    lo = wp.min(wp.min(a, b), c)
    hi = wp.max(wp.max(a, b), c)
    ext = hi - lo
    extent = wp.max(wp.max(ext[0], ext[1]), ext[2])
    mag = wp.max(
        wp.max(wp.max(wp.abs(lo[0]), wp.abs(lo[1])), wp.abs(lo[2])),
        wp.max(wp.max(wp.abs(hi[0]), wp.abs(hi[1])), wp.abs(hi[2])),
    )
    pad = _PAD_REL * extent + _PAD_F32 * mag
    lo32 = wp.vec3(wp.float32(lo[0] - pad), wp.float32(lo[1] - pad), wp.float32(lo[2] - pad))
    hi32 = wp.vec3(wp.float32(hi[0] + pad), wp.float32(hi[1] + pad), wp.float32(hi[2] + pad))
    return lo32, hi32


@wp.func
def is_degenerate(flags: wp.array(dtype=wp.uint8), f: int) -> bool:
    return (wp.int32(flags[f]) & IntersectionFlag.DEGENERATE) != 0


@wp.func
def append_pair(pair: wp.vec2i, pairs: wp.array(dtype=wp.vec2i), counters: wp.array(dtype=wp.int64)):
    """pairs[atomic_add(counters[0], 1)] = pair while that slot is below the capacity
    (counters[0] may end above it: overflow, the host re-runs with a bigger buffer)."""
    slot = wp.atomic_add(counters, 0, wp.int64(1))
    if slot < wp.int64(pairs.shape[0]):
        pairs[int(slot)] = pair


@wp.kernel
def find_intersecting_pairs(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3d),
    bounds: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    flags: wp.array(dtype=wp.uint8),
    first_face: int,
    pairs: wp.array(dtype=wp.vec2i),
    counters: wp.array(dtype=wp.int64),
):
    """The fused pair search (the CPU's): one thread per face i = first_face + tid, broad and
    narrow phase together (a launch may cover a range of the faces).

    mesh: the BVH of float32(points − centre of bounds) with the same faces. Every intersecting
    pair (i, j), i < j, is appended to `pairs` (`append_pair`). counters[1] sums the narrow-phase
    tests (candidate pairs) over all threads.
    """
    i = first_face + wp.tid()
    if is_degenerate(flags, i):
        return
    fi = faces[i]
    p0 = points[fi[0]]
    p1 = points[fi[1]]
    p2 = points[fi[2]]
    lo32, hi32 = query_box(p0, p1, p2, bounds_center(bounds))
    tested = int(0)
    j = int(0)
    query = wp.mesh_query_aabb(mesh, lo32, hi32)
    while wp.mesh_query_next(query, j):
        if j > i and not is_degenerate(flags, j):
            tested += 1
            fj = faces[j]
            if faces_intersect(p0, p1, p2, points[fj[0]], points[fj[1]], points[fj[2]]) != 0:
                append_pair(wp.vec2i(i, j), pairs, counters)
    if tested > 0:
        wp.atomic_add(counters, 1, wp.int64(tested))


@wp.kernel
def count_candidates(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3d),
    bounds: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    flags: wp.array(dtype=wp.uint8),
    counts: wp.array(dtype=wp.int64),
):
    """Split pair search, step 1 of 3 (CUDA): counts[i] = the candidates of face i, the faces
    j > i whose boxes meet its query box (`query_box`), neither face degenerate.

    Why split: fused, the BVH traversal runs at the narrow phase's register count (188
    registers, 12.5 % occupancy on an H100); apart, the traversals take 46 registers (62.5 %)
    and the narrow phase runs one pair per thread, without waiting for the slowest traversal
    of its warp. On the 1M-triangle benchmark (H100), count + scan + gather + check took 4.6 ms
    against the fused kernel's 9.0 ms (`scripts/profile_intersect.py`, docs/benchmarks/history.md).
    """
    i = wp.tid()
    n = wp.int64(0)
    if not is_degenerate(flags, i):
        fi = faces[i]
        lo32, hi32 = query_box(points[fi[0]], points[fi[1]], points[fi[2]], bounds_center(bounds))
        j = int(0)
        query = wp.mesh_query_aabb(mesh, lo32, hi32)
        while wp.mesh_query_next(query, j):
            if j > i and not is_degenerate(flags, j):
                n += wp.int64(1)
    counts[i] = n


@wp.kernel
def gather_candidates(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3d),
    bounds: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    flags: wp.array(dtype=wp.uint8),
    counts: wp.array(dtype=wp.int64),
    ends: wp.array(dtype=wp.int64),
    window_start: wp.int64,
    candidates: wp.array(dtype=wp.vec2i),
):
    """Split pair search, step 2 of 3: the same traversal as `count_candidates`, writing face
    i's candidates (i, j) to slots ends[i] − counts[i], ... (ends: the inclusive prefix sum of
    counts), shifted by −window_start; only slots in [window_start, window_start +
    len(candidates)) are written, and faces with none there return before traversing."""
    i = wp.tid()
    n = counts[i]
    end = ends[i]
    window_end = window_start + wp.int64(candidates.shape[0])
    if n == wp.int64(0) or end <= window_start or end - n >= window_end:
        return
    slot = end - n - window_start
    fi = faces[i]
    lo32, hi32 = query_box(points[fi[0]], points[fi[1]], points[fi[2]], bounds_center(bounds))
    j = int(0)
    query = wp.mesh_query_aabb(mesh, lo32, hi32)
    while wp.mesh_query_next(query, j):
        if j > i and not is_degenerate(flags, j):
            if slot >= wp.int64(0) and slot < wp.int64(candidates.shape[0]):
                candidates[int(slot)] = wp.vec2i(i, j)
            slot += wp.int64(1)


@wp.kernel
def check_candidates(
    candidates: wp.array(dtype=wp.vec2i),
    points: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    pairs: wp.array(dtype=wp.vec2i),
    counters: wp.array(dtype=wp.int64),
):
    """Split pair search, step 3 of 3: one thread per candidate pair, the narrow phase
    (`faces_intersect`); intersecting pairs are appended to `pairs` (`append_pair`)."""
    k = wp.tid()
    pair = candidates[k]
    fi = faces[pair[0]]
    fj = faces[pair[1]]
    hit = faces_intersect(
        points[fi[0]], points[fi[1]], points[fi[2]], points[fj[0]], points[fj[1]], points[fj[2]]
    )
    if hit != 0:
        append_pair(pair, pairs, counters)
