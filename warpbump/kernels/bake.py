"""High → low baking by ray tracing (device code only).

One thread per texel loops over the texel's N×N sub-samples. For each sample it rebuilds the low
surface point and frame from the texel map (face + barycentrics), searches the high mesh along the
smoothed low normal (or from a cage), and accumulates the high mesh's interpolated normal in
object space and in the low mesh's MikkTSpace frame, and the signed distance along the normal.

Spaces and units: positions, distances (front, rear, height) are in mesh units, object space.
Barycentrics follow Warp's convention (weights of corners 0 and 1; corner 2 gets the rest).
"""

import warp as wp

from .frames import interpolate_frame, world_to_tangent

wp.set_module_options({"enable_backward": False})

POLICY_NEAREST = wp.constant(0)  # the hit closest to the low surface, in front or behind
POLICY_OUTERMOST = wp.constant(1)  # the first hit of a ray cast inward from the front offset

# Back-face rejection continues a ray past rejected hits at most this many times.
MAX_REJECTED_HITS = wp.constant(16)
# Rays aimed exactly at shared edges/vertices can slip through Warp's BVH traversal (its slab
# test is not watertight): a missed sample is retried from origins nudged by this fraction of
# the search distance, in these many directions around the normal.
RETRY_NUDGE = wp.constant(1.0e-5)
RETRIES = wp.constant(4)


@wp.struct
class RayHit:
    """Closest accepted hit of a ray search. `t` is the distance along the unit direction."""

    found: int
    rays: int  # mesh_query_ray calls spent on this search
    t: float
    face: int
    u: float
    v: float


@wp.func
def closest_accepted_hit(
    mesh: wp.uint64, origin: wp.vec3, direction: wp.vec3, max_t: float, ref_normal: wp.vec3, reject_back: int
) -> RayHit:
    """Closest hit of the ray origin + t·direction (unit), 0 ≤ t < max_t. With reject_back, hits
    on high faces that face away from `ref_normal` (the low surface's normal) are skipped and the
    search goes on behind them."""
    hit = RayHit()
    hit.found = 0
    hit.rays = 0
    start = float(0.0)
    for _attempt in range(MAX_REJECTED_HITS):
        q = wp.mesh_query_ray(mesh, origin + direction * start, direction, max_t - start)
        hit.rays += 1
        if not q.result:
            return hit
        if reject_back == 0 or wp.dot(q.normal, ref_normal) >= 0.0:
            hit.found = 1
            hit.t = start + q.t
            hit.face = q.face
            hit.u = q.u
            hit.v = q.v
            return hit
        # step just past the rejected triangle; relative step keeps it above float32 rounding
        start = start + q.t + wp.max(1.0e-6 * max_t, 1.0e-7)
        if start >= max_t:
            return hit
    return hit


@wp.func
def search_along_normal(
    mesh: wp.uint64,
    p: wp.vec3,
    n: wp.vec3,
    front: float,
    rear: float,
    policy: int,
    reject_back: int,
) -> RayHit:
    """Search the high mesh around low point p along unit normal n within [−rear, +front].
    Returns the hit with `t` replaced by the signed distance along n (positive = in front)."""
    if policy == POLICY_OUTERMOST:
        origin = p + n * front
        hit = closest_accepted_hit(mesh, origin, -n, front + rear, n, reject_back)
        if hit.found:
            hit.t = front - hit.t
        return hit
    out = closest_accepted_hit(mesh, p, n, front, n, reject_back)
    back = closest_accepted_hit(mesh, p, -n, rear, n, reject_back)
    rays = out.rays + back.rays
    if back.found and (not out.found or back.t < out.t):
        back.t = -back.t
        back.rays = rays
        return back
    out.rays = rays
    return out


@wp.func
def perpendicular(n: wp.vec3) -> wp.vec3:
    """A unit vector perpendicular to unit n (Duff et al. 2017 branchless basis)."""
    s = wp.where(n[2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + n[2])
    b = n[0] * n[1] * a
    return wp.vec3(1.0 + s * n[0] * n[0] * a, s * b, -s * n[0])


@wp.kernel
def bake_texels_kernel(
    face: wp.array3d(dtype=wp.int32),
    bary: wp.array3d(dtype=wp.vec2f),
    inside_count: wp.array3d(dtype=wp.int32),
    border_in: wp.array2d(dtype=wp.int32),
    row0: int,
    low_positions: wp.array(dtype=wp.vec3),
    ray_normals: wp.array(dtype=wp.vec3),
    frame_normals: wp.array(dtype=wp.vec3),
    low_tangents: wp.array(dtype=wp.vec4),
    cage_positions: wp.array(dtype=wp.vec3),
    use_cage: int,
    high: wp.uint64,
    high_normals: wp.array(dtype=wp.vec3),
    high_face_normals: int,
    front: float,
    rear: float,
    policy: int,
    reject_back: int,
    closest_if_miss: int,
    face_texel_size: wp.array(dtype=float),
    normal_os: wp.array2d(dtype=wp.vec3),
    normal_ts: wp.array2d(dtype=wp.vec3),
    height: wp.array2d(dtype=float),
    hits: wp.array2d(dtype=wp.int32),
    fallbacks: wp.array2d(dtype=wp.int32),
    valid: wp.array2d(dtype=wp.int32),
    rays: wp.array2d(dtype=wp.int32),
    border_out: wp.array2d(dtype=wp.int32),
    inside_out: wp.array2d(dtype=wp.int32),
    texel_size: wp.array2d(dtype=float),
):
    """One thread per texel of a row chunk (dim = (rows, W)); inputs indexed by chunk-local row,
    outputs by image row (row0 + local row).

    Per-corner low arrays are flattened (3·face + corner): rays follow the interpolated
    `ray_normals` (smoothed), the tangent frame uses `frame_normals` and `low_tangents`.
    Outputs per texel: the renormalised sums of the hit samples' high normals in object space and
    in the low tangent frame, the mean signed distance along the ray normal, counts of hit,
    fallback and valid samples and of rays cast, the texel-map coverage (border/inside), and the
    world size of a texel (mesh units, `face_texel_size` of the first covered sample's face)."""
    y, x = wp.tid()
    gy = y + row0
    n_rays = int(0)
    any_inside = int(0)
    size = float(0.0)
    sum_os = wp.vec3(0.0, 0.0, 0.0)
    sum_ts = wp.vec3(0.0, 0.0, 0.0)
    sum_h = float(0.0)
    sum_low = wp.vec3(0.0, 0.0, 0.0)
    n_hit = int(0)
    n_fallback = int(0)
    n_valid = int(0)
    for s in range(face.shape[2]):
        f = face[y, x, s]
        if f < 0:
            continue
        if n_valid == 0:
            size = face_texel_size[f]
        n_valid += 1
        if inside_count[y, x, s] > 0:
            any_inside = 1
        b = bary[y, x, s]
        w0 = b[0]
        w1 = b[1]
        w2 = 1.0 - w0 - w1
        c = 3 * f
        p = low_positions[c] * w0 + low_positions[c + 1] * w1 + low_positions[c + 2] * w2
        frame = interpolate_frame(
            frame_normals[c],
            frame_normals[c + 1],
            frame_normals[c + 2],
            low_tangents[c],
            low_tangents[c + 1],
            low_tangents[c + 2],
            w0,
            w1,
        )
        n = wp.normalize(ray_normals[c] * w0 + ray_normals[c + 1] * w1 + ray_normals[c + 2] * w2)
        sum_low += n
        hit = RayHit()
        hit.found = 0
        if use_cage != 0:
            cage = cage_positions[c] * w0 + cage_positions[c + 1] * w1 + cage_positions[c + 2] * w2
            to_low = p - cage
            dist = wp.length(to_low)
            if dist > 0.0:
                d = to_low / dist
                hit = closest_accepted_hit(high, cage, d, dist + rear, n, reject_back)
                n_rays += hit.rays
                if hit.found:
                    hit.t = dist - hit.t  # signed distance in front of the low point, along the ray
            else:
                hit = search_along_normal(high, p, n, front, rear, policy, reject_back)
                n_rays += hit.rays
        else:
            hit = search_along_normal(high, p, n, front, rear, policy, reject_back)
            n_rays += hit.rays
            if not hit.found:
                side = perpendicular(n)
                other = wp.cross(n, side)
                nudge = RETRY_NUDGE * (front + rear)
                for k in range(RETRIES):
                    if not hit.found:
                        angle = float(k) * 1.5707963
                        nudged = p + (side * wp.cos(angle) + other * wp.sin(angle)) * nudge
                        hit = search_along_normal(high, nudged, n, front, rear, policy, reject_back)
                        n_rays += hit.rays
        hf = int(-1)
        hu = float(0.0)
        hv = float(0.0)
        if hit.found:
            hf = hit.face
            hu = hit.u
            hv = hit.v
            n_hit += 1
            sum_h += hit.t
        elif closest_if_miss != 0:
            q = wp.mesh_query_point_no_sign(high, p, 1.0e30)
            if q.result:
                hf = q.face
                hu = q.u
                hv = q.v
                n_fallback += 1
                sum_h += wp.dot(wp.mesh_eval_position(high, hf, hu, hv) - p, n)
        if hf >= 0:
            hc = 3 * hf
            nh = wp.vec3(0.0, 0.0, 0.0)
            if high_face_normals != 0:
                mq = wp.mesh_get(high)
                a = mq.points[mq.indices[hc]]
                bb = mq.points[mq.indices[hc + 1]]
                cc = mq.points[mq.indices[hc + 2]]
                nh = wp.normalize(wp.cross(bb - a, cc - a))
            else:
                nh = wp.normalize(
                    high_normals[hc] * hu + high_normals[hc + 1] * hv + high_normals[hc + 2] * (1.0 - hu - hv)
                )
            sum_os += nh
            sum_ts += world_to_tangent(frame, nh)
    # A texel whose every sample missed keeps the low surface's own normal (flat in tangent
    # space) and zero height; the miss mask says so.
    out_os = wp.vec3(0.0, 0.0, 0.0)
    if n_valid > 0:
        out_os = wp.normalize(sum_low)
    out_ts = wp.vec3(0.0, 0.0, 1.0)
    out_h = float(0.0)
    if n_hit + n_fallback > 0:
        out_os = wp.normalize(sum_os)
        out_ts = wp.normalize(sum_ts)
        out_h = sum_h / float(n_hit + n_fallback)
    normal_os[gy, x] = out_os
    normal_ts[gy, x] = out_ts
    height[gy, x] = out_h
    hits[gy, x] = n_hit
    fallbacks[gy, x] = n_fallback
    valid[gy, x] = n_valid
    rays[gy, x] = n_rays
    inside_out[gy, x] = any_inside
    border_out[gy, x] = border_in[y, x]
    texel_size[gy, x] = size


@wp.kernel
def bare_rays_kernel(
    high: wp.uint64,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    max_t: float,
    t_out: wp.array(dtype=float),
):
    """The engine's own limit: one `mesh_query_ray` per thread, nothing else (benchmarks)."""
    i = wp.tid()
    q = wp.mesh_query_ray(high, origins[i], directions[i], max_t)
    t = float(-1.0)
    if q.result:
        t = q.t
    t_out[i] = t
