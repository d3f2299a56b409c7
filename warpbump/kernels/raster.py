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
def sample_uv(x: int, y: int, s: int, n: int, width: int, height: int) -> wp.vec2d:
    """UV (float64) of sub-sample `s` of an n×n grid in texel (x, y) of a width×height image."""
    i = s % n
    j = s // n
    fx = (wp.float64(x) + (wp.float64(i) + wp.float64(0.5)) / wp.float64(n)) / wp.float64(width)
    fy = (wp.float64(y) + (wp.float64(j) + wp.float64(0.5)) / wp.float64(n)) / wp.float64(height)
    return wp.vec2d(fx, wp.float64(1.0) - fy)


@wp.func
def edge_function(a: wp.vec2d, b: wp.vec2d, p: wp.vec2d) -> wp.float64:
    """Twice the signed area of (a, b, p): > 0 when p lies left of the directed edge a→b."""
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])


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
    p = sample_uv(x, y + row0, s, n, width, height)
    pf = wp.vec3(wp.float32(p[0]), wp.float32(p[1]), 0.0)
    pad = wp.vec3(QUERY_PAD, QUERY_PAD, 1.0)
    query = wp.mesh_query_aabb(uv_mesh, pf - pad, pf + pad)
    best = int(-1)
    highest = int(-1)
    count = int(0)
    best_bary = wp.vec2f(0.0, 0.0)
    f = int(0)
    while wp.mesh_query_aabb_next(query, f):
        order = ccw_corners(uvs, f)
        a = uvs[3 * f + order[0]]
        b = uvs[3 * f + order[1]]
        c = uvs[3 * f + order[2]]
        area = edge_function(a, b, c)
        if area <= wp.float64(0.0):
            continue  # zero UV area: no texel can be mapped onto this face
        wa = edge_function(b, c, p)
        wb = edge_function(c, a, p)
        wc = edge_function(a, b, p)
        if edge_owns(wa, b, c) and edge_owns(wb, c, a) and edge_owns(wc, a, b):
            count += 1
            highest = wp.max(highest, f)
            if best < 0 or f < best:
                best = f
                # weights in the face's own corner order
                w = wp.vec3d(wa / area, wb / area, wc / area)
                w0 = w[0]
                w1 = w[1]
                if order[1] == 2:  # corners were (0, 2, 1)
                    w1 = w[2]
                best_bary = wp.vec2f(wp.float32(w0), wp.float32(w1))
    face_out[y, x, s] = best
    bary_out[y, x, s] = best_bary
    cover_count[y, x, s] = count
    other_face[y, x, s] = highest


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
    lo = wp.vec2d(
        wp.float64(x) / wp.float64(width), wp.float64(1.0) - wp.float64(gy + 1) / wp.float64(height)
    )
    hi = wp.vec2d(
        wp.float64(x + 1) / wp.float64(width), wp.float64(1.0) - wp.float64(gy) / wp.float64(height)
    )
    centre = (lo + hi) * wp.float64(0.5)
    pad = wp.vec3(QUERY_PAD, QUERY_PAD, 1.0)
    lo_f = wp.vec3(wp.float32(lo[0]), wp.float32(lo[1]), 0.0) - pad
    hi_f = wp.vec3(wp.float32(hi[0]), wp.float32(hi[1]), 0.0) + pad
    query = wp.mesh_query_aabb(uv_mesh, lo_f, hi_f)
    best = int(-1)
    best_d2 = wp.float64(0.0)
    f = int(0)
    while wp.mesh_query_aabb_next(query, f):
        order = ccw_corners(uvs, f)
        a = uvs[3 * f + order[0]]
        b = uvs[3 * f + order[1]]
        c = uvs[3 * f + order[2]]
        if edge_function(a, b, c) <= wp.float64(0.0):
            continue
        if not triangle_overlaps_box(a, b, c, lo, hi):
            continue
        w = closest_point_barycentric(centre, a, b, c)
        q = a * w[0] + b * w[1] + c * w[2]
        d2 = wp.length_sq(q - centre)
        if best < 0 or d2 < best_d2 or (d2 == best_d2 and f < best):
            best = f
            best_d2 = d2
    if best < 0:
        return
    border[y, x] = 1
    a = uvs[3 * best + 0]
    b = uvs[3 * best + 1]
    c = uvs[3 * best + 2]
    for s in range(nn):
        p = sample_uv(x, gy, s, n, width, height)
        w = closest_point_barycentric(p, a, b, c)
        face_out[y, x, s] = best
        bary_out[y, x, s] = wp.vec2f(wp.float32(w[0]), wp.float32(w[1]))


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
def fill_from_seeds_kernel(
    values: wp.array2d(dtype=wp.float32),
    seeds: wp.array2d(dtype=wp.int32),
    covered: wp.array2d(dtype=wp.int32),
    max_d2: int,
    out: wp.array2d(dtype=wp.float32),
):
    """Copy each channel value (values is (H·W, C)) of the nearest seed into empty texels within
    sqrt(max_d2) texels of it (max_d2 < 0: no limit). Covered texels keep their own value."""
    t, ch = wp.tid()
    width = seeds.shape[1]
    y = t // width
    x = t % width
    v = values[t, ch]
    if covered[y, x] == 0:
        seed = seeds[y, x]
        v = 0.0
        if seed >= 0:
            dx = seed % width - x
            dy = seed // width - y
            if max_d2 < 0 or dx * dx + dy * dy <= max_d2:
                v = values[seed, ch]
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
