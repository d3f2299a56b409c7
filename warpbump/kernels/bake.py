"""High → low baking by ray tracing (device code only).

Each texel's N×N sub-samples are located on the low mesh (face + barycentrics in its UV atlas),
each sample searches the high mesh along the smoothed low normal (or from a cage), and each texel
averages the high mesh's interpolated normals — in object space and in the low mesh's MikkTSpace
frame — and the signed distances along the normal. The work is split into a short wavefront of
kernels (see the comment above `sample_slot`) so that the tracing kernel stays as lean as a bare
ray query.

Spaces and units: positions, distances (front, rear, height) are in mesh units, object space.
Barycentrics follow Warp's convention (weights of corners 0 and 1; corner 2 gets the rest).
"""

import warp as wp

from ..types import BakePolicyId
from . import raster
from .frames import corner_frame, world_to_tangent

wp.set_module_options({"enable_backward": False})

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
    if policy == BakePolicyId.OUTERMOST:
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


# Texels are visited in TILE × TILE blocks (the rays of one GPU warp then come from a compact
# patch of the atlas instead of a sliver of one row, so they visit the same BVH nodes: coherent
# traversal, whatever the image width), and inside a tile row by row or in Morton (Z) order.
TILE = wp.constant(8)
TILE_TEXELS = wp.constant(64)


@wp.struct
class SampleOrder:
    """How texels and their samples are laid out in a chunk's launches and buffers (see
    `tile_texel`, `sample_slot`). Any choice gives the same result; it only moves time between
    tracing (wants a warp's rays close together) and the per-texel loops (want a warp's loads
    side by side)."""

    lanes: int  # texels whose samples are interleaved: 1, 2, 4, … 64
    morton: int  # 1: texels of a tile in Morton order; 0: row by row


STATUS_MISS = wp.constant(1)  # covered, every ray missed, no fallback
STATUS_FALLBACK = wp.constant(2)  # used the closest-point fallback


@wp.func
def tile_texel(i: int, tile_row0: int, width: int, morton: int) -> wp.vec2i:
    """(x, y) of the i-th texel of a launch over TILE×TILE tiles starting at tile row
    `tile_row0` of an image `width` texels wide (x may be ≥ width, y ≥ height: padding). Inside
    a tile the texels go row by row, or with `morton` in Morton order (x in the even bits of the
    local index, y in the odd ones: 2×2 quads, then 4×2, 4×4, …)."""
    tiles_x = (width + TILE - 1) // TILE
    tile = i // TILE_TEXELS
    local = i - tile * TILE_TEXELS
    lx = local % TILE
    ly = local // TILE
    if morton != 0:
        lx = (local & 1) | ((local >> 1) & 2) | ((local >> 2) & 4)
        ly = ((local >> 1) & 1) | ((local >> 2) & 2) | ((local >> 3) & 4)
    return wp.vec2i((tile % tiles_x) * TILE + lx, (tile_row0 + tile // tiles_x) * TILE + ly)


@wp.func
def low_point(positions: wp.array(dtype=wp.vec3), f: int, b: wp.vec2f) -> wp.vec3:
    """Point of low face f (flattened corners 3f..3f+2) at barycentrics b (corners 0, 1)."""
    c = 3 * f
    return positions[c] * b[0] + positions[c + 1] * b[1] + positions[c + 2] * (1.0 - b[0] - b[1])


@wp.func
def low_ray_normal(ray_normals: wp.array(dtype=wp.vec3), f: int, b: wp.vec2f) -> wp.vec3:
    """Unit interpolated (smoothed) normal of low face f at barycentrics b: the ray direction."""
    c = 3 * f
    return wp.normalize(
        ray_normals[c] * b[0] + ray_normals[c + 1] * b[1] + ray_normals[c + 2] * (1.0 - b[0] - b[1])
    )


@wp.func
def high_face_normal(high: wp.uint64, f: int) -> wp.vec3:
    """Unit geometric normal of high face f (its winding)."""
    mq = wp.mesh_get(high)
    a = mq.points[mq.indices[3 * f]]
    b = mq.points[mq.indices[3 * f + 1]]
    c = mq.points[mq.indices[3 * f + 2]]
    return wp.normalize(wp.cross(b - a, c - a))


@wp.func
def high_normal(
    high: wp.uint64, high_normals: wp.array(dtype=wp.vec3), face_normals: int, f: int, u: float, v: float
) -> wp.vec3:
    """Unit normal of the high mesh at barycentrics (u, v) of face f: the interpolated corner
    normals, or the geometric face normal."""
    hc = 3 * f
    if face_normals != 0:
        return high_face_normal(high, f)
    return wp.normalize(
        high_normals[hc] * u + high_normals[hc + 1] * v + high_normals[hc + 2] * (1.0 - u - v)
    )


# The bake runs as a short wavefront per chunk of tiles, so that the kernel that traces — by
# far the most threads and the most time — stays as small as a bare ray query: as few registers
# and as many threads per SM as the query itself allows, one ray per thread. Per-sample buffers
# carry the work from one kernel to the next, at the slots of `sample_slot`:
#   tile_faces_kernel      (per tile)   UV faces that may meet the tile's texels
#   locate_samples_kernel  (per texel)  UV faces of the texel, each sample's face + barycentrics
#   trace_rays_kernel      (per ray)    the common search (nearest hit along ±n), a ray per thread
#   trace_samples_kernel   (per sample) or every other search (cage, outermost, back faces)
#   reduce_texels_kernel   (per texel)  nearer hit of each ray pair, high normals, tangent frames,
#                                       averages; texels with a sample that found nothing are
#                                       queued for
#   repair_texels_kernel   (per queued texel) the same, with nudged retries and the closest-point
#                                       fallback for those samples (rare, so kept out of the rest)
FACE_NONE = wp.constant(-1)  # sample outside every face, or (results) nothing found
# Per-sample buffers interleave the samples of `SampleOrder.lanes` consecutive texels: in the
# per-texel loops over samples, lane l of a warp loads sample s of its texel next to lane
# l + 1's (whole sectors instead of scattered words), while the tracing kernel, one ray per
# slot, still sees the rays of a few neighbouring texels in each warp (on an H100, 4 lanes over
# Morton-ordered tiles beat both extremes: docs/benchmarks/history.md, sample layouts).


@wp.func
def sample_slot(texel: int, s: int, n_samples: int, lanes: int) -> int:
    """Index of sample s of the chunk's `texel`-th texel (tile order) in the per-sample buffers:
    (texel // lanes, s, texel % lanes) row-major. A chunk's texel count is a multiple of 64
    (whole 8×8 tiles) and `lanes` divides 64, so the slots of a chunk of T texels are exactly
    0 … T·n_samples − 1."""
    group = texel // lanes
    return (group * n_samples + s) * lanes + texel - group * lanes


@wp.kernel
def tile_faces_kernel(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    tile_row0: int,
    width: int,
    height: int,
    faces_of_tile: wp.array2d(dtype=wp.int32),
):
    """One thread per TILE×TILE tile of the chunk (row by row from tile row `tile_row0`): its UV
    faces (`raster.tile_faces`) into row t of `faces_of_tile` ((tiles, 1 + TILE_FACE_CAPACITY)),
    for `locate_samples_kernel`: one BVH query per tile instead of one per texel."""
    t = wp.tid()
    tiles_x = (width + TILE - 1) // TILE
    x0 = (t % tiles_x) * TILE
    y0 = (tile_row0 + t // tiles_x) * TILE
    raster.tile_faces(uv_mesh, uvs, x0, y0, TILE, width, height, faces_of_tile, t)


@wp.kernel
def locate_samples_kernel(
    uv_mesh: wp.uint64,
    uvs: wp.array(dtype=wp.vec2d),
    faces_of_tile: wp.array2d(dtype=wp.int32),
    n_grid: int,
    tile_row0: int,
    order: SampleOrder,
    coverage: wp.array2d(dtype=wp.uint8),
    sample_face: wp.array(dtype=wp.int32),
    sample_bary: wp.array(dtype=wp.vec2f),
):
    """One thread per texel of the chunk (tile order): the texel's UV faces from its tile's
    (`tile_faces_kernel`, same chunk), then each of its n_grid² sub-samples located in them (the
    `kernels.raster` rules, bit for bit); a texel with no sample inside a face but overlapping
    one is a conservative border texel whose samples take that face's nearest points. Writes
    coverage[y, x] (0 empty, 1 inside, 2 border) and, per sample (`sample_slot`), the face
    (FACE_NONE outside) and barycentrics."""
    i = wp.tid()
    img_h = coverage.shape[0]
    img_w = coverage.shape[1]
    xy = tile_texel(i, tile_row0, img_w, order.morton)
    x = xy[0]
    y = xy[1]
    n_samples = n_grid * n_grid
    if x >= img_w or y >= img_h:
        for s in range(n_samples):
            sample_face[sample_slot(i, s, n_samples, order.lanes)] = FACE_NONE
        return
    tile = i // TILE_TEXELS
    candidates = raster.texel_faces_in_tile(uv_mesh, uvs, faces_of_tile, tile, x, y, img_w, img_h)
    if candidates.count == 1:
        only = candidates.faces[0]
        if raster.texel_inside_face(uvs, only, x, y, img_w, img_h):
            # the common case: the whole texel inside its only face, so every sample is in it
            # (what `cover_texel_sample` would find, without a coverage test per sample)
            corners = raster.face_corners(uvs, only, raster.face_is_clockwise(uvs, only))
            for s in range(n_samples):
                k = sample_slot(i, s, n_samples, order.lanes)
                sample_face[k] = only
                sample_bary[k] = raster.corner_bary(corners, raster.sample_uv(x, y, s, n_grid, img_w, img_h))
            coverage[y, x] = wp.uint8(1)
            return
    n_inside = int(0)
    for s in range(n_samples):
        f = int(FACE_NONE)
        b = wp.vec2f(0.0, 0.0)
        if candidates.count > 0:
            p_uv = raster.sample_uv(x, y, s, n_grid, img_w, img_h)
            cover = raster.cover_texel_sample(uv_mesh, uvs, candidates, p_uv)
            f = cover.face
            b = cover.bary
        if f >= 0:
            n_inside += 1
        k = sample_slot(i, s, n_samples, order.lanes)
        sample_face[k] = f
        sample_bary[k] = b
    cov = int(0)
    if n_inside > 0:
        cov = 1
    elif candidates.count > 0:
        border_f = raster.border_face(uv_mesh, uvs, candidates, x, y, img_w, img_h)
        if border_f >= 0:
            cov = 2
            for s in range(n_samples):
                p_uv = raster.sample_uv(x, y, s, n_grid, img_w, img_h)
                k = sample_slot(i, s, n_samples, order.lanes)
                sample_face[k] = border_f
                sample_bary[k] = raster.border_sample_bary(uvs, border_f, p_uv)
    coverage[y, x] = wp.uint8(cov)


@wp.struct
class RaySlots:
    """The two ray slots of every sample slot k < N: k (along +n) and N + k (along −n), each
    with the hit's high face (FACE_NONE: none), barycentrics and distance along its ray."""

    face: wp.array(dtype=wp.int32)
    uv: wp.array(dtype=wp.vec2f)
    t: wp.array(dtype=float)


@wp.struct
class RayOfSlot:
    """Which sample ray slot r belongs to, its direction's sign along n and its search distance."""

    k: int
    sign: float
    max_t: float


@wp.func
def store_ray_hit(rays: RaySlots, r: int, found: bool, face: int, u: float, v: float, t: float):
    """Ray slot r gets the hit (high face, barycentrics u, v, distance t), or FACE_NONE."""
    if found:
        rays.face[r] = face
        rays.uv[r] = wp.vec2f(u, v)
        rays.t[r] = t
    else:
        rays.face[r] = FACE_NONE


@wp.func
def ray_of_slot(r: int, n_samples: int, front: float, rear: float) -> RayOfSlot:
    """Ray slot r of N = n_samples sample slots: r < N is sample r along +n (max `front`),
    r ≥ N is sample r − N along −n (max `rear`)."""
    ray = RayOfSlot()
    ray.k = r
    ray.sign = 1.0
    ray.max_t = front
    if r >= n_samples:
        ray.k = r - n_samples
        ray.sign = -1.0
        ray.max_t = rear
    return ray


@wp.kernel
def trace_rays_kernel(
    sample_face: wp.array(dtype=wp.int32),
    sample_bary: wp.array(dtype=wp.vec2f),
    low_positions: wp.array(dtype=wp.vec3),
    ray_normals: wp.array(dtype=wp.vec3),
    high: wp.uint64,
    front: float,
    rear: float,
    rays: RaySlots,
):
    """The common case's search (nearest hit, no cage, no back-face rejection) as one ray per
    thread, the shape of a bare ray query: ray r < N goes from the low point of sample slot r
    along +n (max `front`), ray N + r along −n (max `rear`). Writes the hit's face (FACE_NONE:
    none), barycentrics and distance; `reduce_texels_kernel` keeps the nearer of each pair, as
    `search_along_normal` would."""
    r = wp.tid()
    ray = ray_of_slot(r, sample_face.shape[0], front, rear)
    f = sample_face[ray.k]
    if f < 0:
        rays.face[r] = FACE_NONE
        return
    b = sample_bary[ray.k]
    q = wp.mesh_query_ray(
        high, low_point(low_positions, f, b), low_ray_normal(ray_normals, f, b) * ray.sign, ray.max_t
    )
    store_ray_hit(rays, r, q.result, q.face, q.u, q.v, q.t)


@wp.func
def cage_search(
    high: wp.uint64,
    cage: wp.vec3,
    p: wp.vec3,
    n: wp.vec3,
    front: float,
    rear: float,
    policy: int,
    reject_back: int,
) -> RayHit:
    """The search of a sample with a cage: from the cage point towards the low point p, up to
    `rear` past it; `t` is the signed distance of the hit in front of p along the ray. Where the
    cage point is the low point itself, the search along the normal instead."""
    to_low = p - cage
    dist = wp.length(to_low)
    if dist > 0.0:
        hit = closest_accepted_hit(high, cage, to_low / dist, dist + rear, n, reject_back)
        if hit.found:
            hit.t = dist - hit.t
        return hit
    return search_along_normal(high, p, n, front, rear, policy, reject_back)


@wp.kernel
def trace_samples_kernel(
    sample_face: wp.array(dtype=wp.int32),
    sample_bary: wp.array(dtype=wp.vec2f),
    low_positions: wp.array(dtype=wp.vec3),
    ray_normals: wp.array(dtype=wp.vec3),
    cage_positions: wp.array(dtype=wp.vec3),
    use_cage: int,
    high: wp.uint64,
    front: float,
    rear: float,
    policy: int,
    reject_back: int,
    rays: RaySlots,
    sample_rays: wp.array(dtype=wp.int32),
):
    """One thread per sample slot k < N: every search but the common one — along ± the
    smoothed normal with the outermost policy or back-face rejection (`search_along_normal`),
    or from the cage point. Writes the hit into the first ray slot k (its face, FACE_NONE when
    nothing was found, barycentrics, and the *signed* distance along the ray normal), marks the
    second ray slot N + k empty, so that `reduce_texels_kernel` reads both paths alike, and
    counts the rays cast in sample_rays[k]."""
    k = wp.tid()
    n_samples = sample_face.shape[0]
    rays.face[n_samples + k] = FACE_NONE
    f = sample_face[k]
    if f < 0:
        rays.face[k] = FACE_NONE
        sample_rays[k] = 0
        return
    b = sample_bary[k]
    p = low_point(low_positions, f, b)
    n = low_ray_normal(ray_normals, f, b)
    hit = RayHit()
    if use_cage != 0:
        hit = cage_search(high, low_point(cage_positions, f, b), p, n, front, rear, policy, reject_back)
    else:
        hit = search_along_normal(high, p, n, front, rear, policy, reject_back)
    sample_rays[k] = hit.rays
    store_ray_hit(rays, k, hit.found != 0, hit.face, hit.u, hit.v, hit.t)


@wp.struct
class SampleHit:
    """What one sample found: the high face (FACE_NONE: nothing), its barycentrics, the signed
    height along the low normal, and whether it is the closest-point fallback."""

    face: int
    u: float
    v: float
    height: float
    fallback: int


@wp.func
def nearer_ray_hit(rays: RaySlots, k: int) -> SampleHit:
    """The hit of sample slot k from its two ray slots k (in front, +t) and N + k (behind, −t):
    the nearer one, the front one on a tie — `search_along_normal`'s choice. (For the per-sample
    searches slot N + k is empty and slot k holds the signed height already.)"""
    n_samples = rays.face.shape[0] // 2
    hit = SampleHit()
    hit.fallback = 0
    out_f = rays.face[k]
    back_f = rays.face[k + n_samples]
    if back_f >= 0 and (out_f < 0 or rays.t[k + n_samples] < rays.t[k]):
        uv = rays.uv[k + n_samples]
        hit.face = back_f
        hit.u = uv[0]
        hit.v = uv[1]
        hit.height = -rays.t[k + n_samples]
        return hit
    hit.face = out_f
    if out_f >= 0:
        uv = rays.uv[k]
        hit.u = uv[0]
        hit.v = uv[1]
        hit.height = rays.t[k]
    return hit


@wp.struct
class NormalSources:
    """What a texel's normals are made of: the low mesh's flattened per-corner ray normals,
    shading normals and tangents (with `use_gap_normals`, the averaged normals that a ray along
    split ray normals which found nothing is cast again along), the high mesh (its BVH, its
    per-corner normals, or with `face_normals` its geometric ones) and each low face's world
    size of a texel."""

    ray_normals: wp.array(dtype=wp.vec3)
    gap_normals: wp.array(dtype=wp.vec3)  # averaged normals, for misses of split ones
    use_gap_normals: int
    frame_normals: wp.array(dtype=wp.vec3)
    low_tangents: wp.array(dtype=wp.vec4)
    high: wp.uint64
    high_normals: wp.array(dtype=wp.vec3)
    face_normals: int
    face_texel_size: wp.array(dtype=float)


@wp.struct
class TexelImages:
    """The bake's per-texel outputs, (H, W) each: object- and tangent-space normals, height,
    status bits (STATUS_MISS, STATUS_FALLBACK), rays cast and the world size of a texel."""

    normal_os: wp.array2d(dtype=wp.vec3)
    normal_ts: wp.array2d(dtype=wp.vec3)
    height: wp.array2d(dtype=float)
    status: wp.array2d(dtype=wp.uint8)
    rays: wp.array2d(dtype=wp.int32)
    texel_size: wp.array2d(dtype=float)


@wp.struct
class TexelSums:
    """A texel's running sums over its samples (see `add_sample`, `store_texel`)."""

    n_valid: int  # samples inside (or at the border of) a low face
    n_hit: int  # … that found the high mesh by ray
    n_fallback: int  # … that took the closest-point fallback
    n_rays: int
    size: float  # world size of a texel on the first valid sample's face
    sum_low: wp.vec3  # low ray normals (the output where nothing was found)
    sum_os: wp.vec3
    sum_ts: wp.vec3
    sum_h: float


@wp.func
def empty_sums() -> TexelSums:
    sums = TexelSums()
    sums.n_valid = 0
    sums.n_hit = 0
    sums.n_fallback = 0
    sums.n_rays = 0
    sums.size = 0.0
    sums.sum_low = wp.vec3(0.0, 0.0, 0.0)
    sums.sum_os = wp.vec3(0.0, 0.0, 0.0)
    sums.sum_ts = wp.vec3(0.0, 0.0, 0.0)
    sums.sum_h = 0.0
    return sums


@wp.func
def add_sample(
    sums: TexelSums,
    f: int,
    b: wp.vec2f,
    rays: int,
    hit: SampleHit,
    src: NormalSources,
) -> TexelSums:
    """`sums` with the valid sample of low face f at barycentrics b added: its ray count, and
    when it found something, the high normal in object space and in the low MikkTSpace frame
    and the height."""
    if sums.n_valid == 0:
        sums.size = src.face_texel_size[f]
    sums.n_valid += 1
    sums.n_rays += rays
    sums.sum_low += low_ray_normal(src.ray_normals, f, b)
    if hit.face < 0:
        return sums
    if hit.fallback != 0:
        sums.n_fallback += 1
    else:
        sums.n_hit += 1
    sums.sum_h += hit.height
    nh = high_normal(src.high, src.high_normals, src.face_normals, hit.face, hit.u, hit.v)
    sums.sum_os += nh
    sums.sum_ts += world_to_tangent(low_frame(src, f, b), nh)
    return sums


@wp.func
def low_frame(src: NormalSources, f: int, b: wp.vec2f) -> wp.mat33:
    """The low mesh's per-pixel tangent frame (rows T, B, N) at barycentrics b of face f."""
    return corner_frame(src.frame_normals, src.low_tangents, f, b[0], b[1])


@wp.func
def store_texel(sums: TexelSums, x: int, y: int, images: TexelImages):
    """The texel's outputs from its sums: renormalised mean normals, mean height, status bits
    (STATUS_MISS, STATUS_FALLBACK), rays and texel size. A texel whose every sample found
    nothing keeps the low surface's own normal (flat in tangent space) and zero height; the
    miss status says so."""
    found = sums.n_hit + sums.n_fallback
    out_os = wp.vec3(0.0, 0.0, 0.0)
    if sums.n_valid > 0:
        out_os = wp.normalize(sums.sum_low)
    out_ts = wp.vec3(0.0, 0.0, 1.0)
    out_h = float(0.0)
    if found > 0:
        out_os = wp.normalize(sums.sum_os)
        out_ts = wp.normalize(sums.sum_ts)
        out_h = sums.sum_h / float(found)
    st = int(0)
    if sums.n_valid > 0 and found == 0:
        st = STATUS_MISS
    elif sums.n_fallback > 0:
        st = STATUS_FALLBACK
    images.normal_os[y, x] = out_os
    images.normal_ts[y, x] = out_ts
    images.height[y, x] = out_h
    images.status[y, x] = wp.uint8(st)
    images.rays[y, x] = sums.n_rays
    images.texel_size[y, x] = sums.size


@wp.func
def sample_rays_cast(sample_rays: wp.array(dtype=wp.int32), per_sample_searches: int, k: int) -> int:
    """Rays the main search of sample slot k cast: two (one each way) for `trace_rays_kernel`,
    else what `trace_samples_kernel` counted."""
    if per_sample_searches != 0:
        return sample_rays[k]
    return 2


@wp.kernel
def reduce_texels_kernel(
    n_samples: int,
    tile_row0: int,
    order: SampleOrder,
    per_sample_searches: int,
    sample_face: wp.array(dtype=wp.int32),
    sample_bary: wp.array(dtype=wp.vec2f),
    rays: RaySlots,
    sample_rays: wp.array(dtype=wp.int32),
    src: NormalSources,
    images: TexelImages,
    repair_count: wp.array(dtype=wp.int32),
    repair_texels: wp.array(dtype=wp.int32),
):
    """One thread per texel of the chunk (tile order): each valid sample's nearer ray hit
    (`nearer_ray_hit`), then the texel's outputs (`add_sample`, `store_texel`). A texel with a
    valid sample that found nothing is also appended to repair_texels (repair_count[0] is the
    queue's length) for `repair_texels_kernel`, which overwrites its outputs. This kernel casts
    no ray, so it stays small."""
    i = wp.tid()
    img_h = images.height.shape[0]
    img_w = images.height.shape[1]
    xy = tile_texel(i, tile_row0, img_w, order.morton)
    x = xy[0]
    y = xy[1]
    if x >= img_w or y >= img_h:
        return
    sums = empty_sums()
    missed = int(0)
    for s in range(n_samples):
        k = sample_slot(i, s, n_samples, order.lanes)
        f = sample_face[k]
        if f < 0:
            continue
        hit = nearer_ray_hit(rays, k)
        if hit.face < 0:
            missed = 1
        sums = add_sample(
            sums, f, sample_bary[k], sample_rays_cast(sample_rays, per_sample_searches, k), hit, src
        )
    store_texel(sums, x, y, images)
    if missed != 0:
        repair_texels[wp.atomic_add(repair_count, 0, 1)] = i


@wp.struct
class Retry:
    """`retry_missed_sample`'s answer: the hit and the rays it cast."""

    hit: SampleHit
    rays: int


@wp.func
def retry_missed_sample(
    high: wp.uint64,
    p: wp.vec3,
    n: wp.vec3,
    front: float,
    rear: float,
    policy: int,
    reject_back: int,
    nudge_retries: int,
    use_gap: int,
    n_gap: wp.vec3,
    closest_if_miss: int,
) -> Retry:
    """The second chance of a sample at low point p (unit normal n) whose main search found
    nothing: with `nudge_retries`, the search along the normal again from origins nudged around
    it (rays aimed exactly at shared edges can slip through the BVH's non-watertight test; not
    for cage rays); with `use_gap`, the search along the averaged normal n_gap (a split normal's
    ray can leave through the gap at a hard edge), its height the distance along n_gap; then —
    with `closest_if_miss` — the closest point of the high mesh, marked as the fallback. The
    other heights are signed distances along n."""
    result = Retry()
    result.rays = 0
    hit = SampleHit()
    hit.face = FACE_NONE
    hit.fallback = 0
    if nudge_retries != 0:
        side = perpendicular(n)
        other = wp.cross(n, side)
        nudge = RETRY_NUDGE * (front + rear)
        for r in range(RETRIES):
            if hit.face < 0:
                angle = float(r) * 1.5707963
                nudged = p + (side * wp.cos(angle) + other * wp.sin(angle)) * nudge
                found = search_along_normal(high, nudged, n, front, rear, policy, reject_back)
                result.rays += found.rays
                if found.found:
                    hit.face = found.face
                    hit.u = found.u
                    hit.v = found.v
                    hit.height = found.t
    if hit.face < 0 and use_gap != 0:
        found = search_along_normal(high, p, n_gap, front, rear, policy, reject_back)
        result.rays += found.rays
        if found.found:
            hit.face = found.face
            hit.u = found.u
            hit.v = found.v
            hit.height = found.t
    if hit.face < 0 and closest_if_miss != 0:
        q = wp.mesh_query_point_no_sign(high, p, 1.0e30)
        if q.result:
            hit.face = q.face
            hit.u = q.u
            hit.v = q.v
            hit.height = wp.dot(wp.mesh_eval_position(high, q.face, q.u, q.v) - p, n)
            hit.fallback = 1
    result.hit = hit
    return result


@wp.kernel
def repair_texels_kernel(
    n_samples: int,
    tile_row0: int,
    order: SampleOrder,
    per_sample_searches: int,
    repair_count: wp.array(dtype=wp.int32),
    repair_texels: wp.array(dtype=wp.int32),
    sample_face: wp.array(dtype=wp.int32),
    sample_bary: wp.array(dtype=wp.vec2f),
    rays: RaySlots,
    sample_rays: wp.array(dtype=wp.int32),
    low_positions: wp.array(dtype=wp.vec3),
    src: NormalSources,
    front: float,
    rear: float,
    policy: int,
    reject_back: int,
    nudge_retries: int,
    closest_if_miss: int,
    images: TexelImages,
):
    """Thread j < repair_count[0] redoes queued texel repair_texels[j] as `reduce_texels_kernel`
    did, giving each sample that found nothing its second chance (`retry_missed_sample`).
    Launched over as many threads as the chunk has texels, since the queue's length stays on
    the device; the rest return at once. Each texel is computed on its own, so the result does
    not depend on the queue's order."""
    j = wp.tid()
    if j >= repair_count[0]:
        return
    i = repair_texels[j]
    img_w = images.height.shape[1]
    xy = tile_texel(i, tile_row0, img_w, order.morton)
    sums = empty_sums()
    for s in range(n_samples):
        k = sample_slot(i, s, n_samples, order.lanes)
        f = sample_face[k]
        if f < 0:
            continue
        b = sample_bary[k]
        n_rays = sample_rays_cast(sample_rays, per_sample_searches, k)
        hit = nearer_ray_hit(rays, k)
        if hit.face < 0:
            retry = retry_missed_sample(
                src.high,
                low_point(low_positions, f, b),
                low_ray_normal(src.ray_normals, f, b),
                front,
                rear,
                policy,
                reject_back,
                nudge_retries,
                src.use_gap_normals,
                low_ray_normal(src.gap_normals, f, b),
                closest_if_miss,
            )
            hit = retry.hit
            n_rays += retry.rays
        sums = add_sample(sums, f, b, n_rays, hit, src)
    store_texel(sums, xy[0], xy[1], images)


@wp.kernel
def bake_statistics_kernel(
    height: wp.array2d(dtype=float),
    coverage: wp.array2d(dtype=wp.uint8),
    status: wp.array2d(dtype=wp.uint8),
    rays: wp.array2d(dtype=wp.int32),
    counts: wp.array2d(dtype=wp.int64),
    height_range: wp.array2d(dtype=float),
):
    """One thread per image row: counts[y] = (covered, miss, fallback, rays) texels/rays of the
    row, height_range[y] = (min, max) height of its texels that found the high mesh (+inf, −inf
    when none). Per-row partials keep the totals exact (int64) and deterministic; the host adds
    the H rows."""
    y = wp.tid()
    covered = wp.int64(0)
    missed = wp.int64(0)
    fell_back = wp.int64(0)
    cast = wp.int64(0)
    lo = float(1.0e30)
    hi = float(-1.0e30)
    for x in range(height.shape[1]):
        cast += wp.int64(rays[y, x])
        if coverage[y, x] == wp.uint8(0):
            continue
        covered += wp.int64(1)
        st = int(status[y, x])
        if st == STATUS_MISS:
            missed += wp.int64(1)
            continue
        if st == STATUS_FALLBACK:
            fell_back += wp.int64(1)
        lo = wp.min(lo, height[y, x])
        hi = wp.max(hi, height[y, x])
    counts[y, 0] = covered
    counts[y, 1] = missed
    counts[y, 2] = fell_back
    counts[y, 3] = cast
    height_range[y, 0] = lo
    height_range[y, 1] = hi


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


@wp.kernel
def ray_skew_kernel(
    sample_face: wp.array3d(dtype=wp.int32),
    sample_bary: wp.array3d(dtype=wp.vec2f),
    ray_normals: wp.array(dtype=wp.vec3),
    frame_normals: wp.array(dtype=wp.vec3),
    skew: wp.array2d(dtype=float),
):
    """One thread per texel (y, x): the mean over its samples inside a low face of the angle,
    in degrees, between the ray direction (`low_ray_normal` of the ray normals) and the
    interpolated shading normal of the low mesh: how far the bake projects that texel's detail
    at a slant. 0 where no sample lies inside a face."""
    y, x = wp.tid()
    total = float(0.0)
    count = int(0)
    for s in range(sample_face.shape[2]):
        f = sample_face[y, x, s]
        if f >= 0:
            b = sample_bary[y, x, s]
            r = low_ray_normal(ray_normals, f, b)
            n = low_ray_normal(frame_normals, f, b)
            # atan2 of |r × n| and r · n: exact near 0°, where acos of a float dot is not
            total += wp.degrees(wp.atan2(wp.length(wp.cross(r, n)), wp.dot(r, n)))
            count += 1
    if count > 0:
        total /= float(count)
    skew[y, x] = total


# ------------------------------------------------------------------------ ambient occlusion
@wp.struct
class OcclusionSettings:
    """Ambient occlusion's rays: `rays` per sample (0: none), cosine-weighted inside a cone of
    half-angle θs about the high surface's normal (`sin2_spread` = sin² θs; 1 = the hemisphere),
    each looking `distance` mesh units far, from `offset` off the surface."""

    rays: int
    sin2_spread: float
    distance: float
    offset: float


@wp.struct
class OcclusionImages:
    """The occlusion bake's per-texel outputs, (H, W): ambient occlusion (1 = open), and the
    bent normal (mean unoccluded direction) in object space and in the low tangent frame."""

    ao: wp.array2d(dtype=float)
    bent_os: wp.array2d(dtype=wp.vec3)
    bent_ts: wp.array2d(dtype=wp.vec3)


@wp.func
def radical_inverse_2(i: int) -> float:
    """Van der Corput's radical inverse of i in base 2 (the bits of i mirrored about the point)."""
    result = float(0.0)
    digit = float(0.5)
    n = i
    while n > 0:
        if n % 2 == 1:
            result += digit
        n = n // 2
        digit *= 0.5
    return result


@wp.func
def sample_rotation(x: int, y: int, s: int) -> wp.vec2:
    """A per-(texel, sample) shift in [0, 1)² of the ray set (Cranley–Patterson rotation), from a
    hash of where the sample is, not of how the bake was chunked: the same bytes every run."""
    state = wp.rand_init(x * 73856093 + y * 19349663, s)
    return wp.vec2(wp.randf(state), wp.randf(state))


@wp.func
def occlusion_direction(n: wp.vec3, r: int, n_rays: int, shift: wp.vec2, sin2_spread: float) -> wp.vec3:
    """Ray r of `n_rays` about unit n: the shifted Hammersley point ((r + ½)/N, φ₂(r)) mapped
    cosine-weighted into the cone (sin²θ uniform in [0, sin2_spread], Malley's method)."""
    u1 = (float(r) + 0.5) / float(n_rays) + shift[0]
    u1 = u1 - wp.floor(u1)
    u2 = radical_inverse_2(r) + shift[1]
    u2 = u2 - wp.floor(u2)
    s2 = u1 * sin2_spread
    sin_t = wp.sqrt(s2)
    cos_t = wp.sqrt(wp.max(1.0 - s2, 0.0))
    phi = 6.283185307179586 * u2
    t = perpendicular(n)
    b = wp.cross(n, t)
    return t * (sin_t * wp.cos(phi)) + b * (sin_t * wp.sin(phi)) + n * cos_t


@wp.struct
class HighPoint:
    """A hit on the high mesh: its position, its shading normal `n`, and the face's geometric
    normal `ng` turned to n's side (rays leave from ±ng·offset to clear the face)."""

    p: wp.vec3
    n: wp.vec3
    ng: wp.vec3


@wp.func
def high_point(src: NormalSources, hit: SampleHit) -> HighPoint:
    """`HighPoint` of a sample's hit (face, barycentrics) on the high mesh."""
    h = HighPoint()
    h.p = wp.mesh_eval_position(src.high, hit.face, hit.u, hit.v)
    h.n = high_normal(src.high, src.high_normals, src.face_normals, hit.face, hit.u, hit.v)
    h.ng = high_face_normal(src.high, hit.face)
    if wp.dot(h.ng, h.n) < 0.0:
        h.ng = -h.ng
    return h


@wp.kernel
def occlusion_texels_kernel(
    n_samples: int,
    tile_row0: int,
    order: SampleOrder,
    sample_face: wp.array(dtype=wp.int32),
    sample_bary: wp.array(dtype=wp.vec2f),
    rays: RaySlots,
    src: NormalSources,
    settings: OcclusionSettings,
    images: TexelImages,
    occlusion: OcclusionImages,
):
    """One thread per texel of the chunk: from each sample's hit on the high mesh (its main
    search's; a sample only the repair pass found is left out), `settings.rays` rays into the
    cone about the high surface's shading normal; a ray below the hit face's own plane counts as
    occluded. AO is the texel's mean unoccluded share (cosine-weighted: the open share of the
    irradiance from a uniform sky), the bent normal the mean of its samples' unit mean
    unoccluded directions (the shading normal where none is open). Adds its rays to the
    texel's ray count. Texels without a hit keep AO 1 and zero bent normals."""
    i = wp.tid()
    img_h = occlusion.ao.shape[0]
    img_w = occlusion.ao.shape[1]
    xy = tile_texel(i, tile_row0, img_w, order.morton)
    x = xy[0]
    y = xy[1]
    if x >= img_w or y >= img_h:
        return
    open_sum = float(0.0)
    bent_os = wp.vec3(0.0, 0.0, 0.0)
    bent_ts = wp.vec3(0.0, 0.0, 0.0)
    count = int(0)
    cast = int(0)
    for s in range(n_samples):
        k = sample_slot(i, s, n_samples, order.lanes)
        f = sample_face[k]
        if f < 0:
            continue
        hit = nearer_ray_hit(rays, k)
        if hit.face < 0:
            continue
        hp = high_point(src, hit)
        n = hp.n
        ng = hp.ng
        origin = hp.p + ng * settings.offset
        shift = sample_rotation(x, y, s)
        seen = int(0)
        direction_sum = wp.vec3(0.0, 0.0, 0.0)
        for r in range(settings.rays):
            d = occlusion_direction(n, r, settings.rays, shift, settings.sin2_spread)
            if wp.dot(d, ng) > 0.0:
                cast += 1
                q = wp.mesh_query_ray(src.high, origin, d, settings.distance)
                if not q.result:
                    seen += 1
                    direction_sum += d
        open_sum += float(seen) / float(settings.rays)
        bent = n
        if seen > 0:
            bent = wp.normalize(direction_sum)
        bent_os += bent
        bent_ts += world_to_tangent(low_frame(src, f, sample_bary[k]), bent)
        count += 1
    ao = float(1.0)
    if count > 0:
        ao = open_sum / float(count)
        bent_os = wp.normalize(bent_os)
        bent_ts = wp.normalize(bent_ts)
    occlusion.ao[y, x] = ao
    occlusion.bent_os[y, x] = bent_os
    occlusion.bent_ts[y, x] = bent_ts
    images.rays[y, x] = images.rays[y, x] + cast


# ------------------------------------------------- position, curvature, thickness, part ids
@wp.struct
class SurfaceSettings:
    """The per-texel maps read off the high surface at each sample's hit: `thickness_rays`
    rays per sample into the surface (0: no thickness map), each looking `thickness_distance`
    mesh units far from `offset` inside it; `high_curvature`, the high mesh's signed mean
    curvature per corner (1/mesh units, empty: none); `high_face_id`, each high face's part."""

    thickness_rays: int
    thickness_distance: float
    offset: float
    high_curvature: wp.array(dtype=float)
    high_face_id: wp.array(dtype=wp.int32)


@wp.struct
class SurfaceImages:
    """(H, W) images of `surface_texels_kernel`: object-space position of the hit (mean over
    the samples), signed mean curvature there, thickness (mean distance through the surface,
    capped by the distance, over the distance: 0 thin … 1 thick) and the first sample's part
    id (−1: no hit)."""

    position: wp.array2d(dtype=wp.vec3)
    curvature: wp.array2d(dtype=float)
    thickness: wp.array2d(dtype=float)
    part: wp.array2d(dtype=wp.int32)


@wp.kernel
def surface_texels_kernel(
    n_samples: int,
    tile_row0: int,
    order: SampleOrder,
    sample_face: wp.array(dtype=wp.int32),
    rays: RaySlots,
    src: NormalSources,
    settings: SurfaceSettings,
    images: TexelImages,
    surface: SurfaceImages,
):
    """One thread per texel of the chunk: from each sample's hit on the high mesh (its main
    search's), its position, its interpolated curvature and — with `thickness_rays` — the
    cosine-weighted mean of min(distance to the surface's other side, the thickness distance)
    along rays about the inward normal (a ray that meets nothing counts the whole distance;
    one that would leave through the hit face itself is not cast);
    the first hit sample's part id. Adds its rays to the texel's ray count."""
    i = wp.tid()
    img_h = surface.position.shape[0]
    img_w = surface.position.shape[1]
    xy = tile_texel(i, tile_row0, img_w, order.morton)
    x = xy[0]
    y = xy[1]
    if x >= img_w or y >= img_h:
        return
    position = wp.vec3(0.0, 0.0, 0.0)
    curvature = float(0.0)
    depth = float(0.0)
    part = int(-1)
    count = int(0)
    cast = int(0)
    for s in range(n_samples):
        k = sample_slot(i, s, n_samples, order.lanes)
        if sample_face[k] < 0:
            continue
        hit = nearer_ray_hit(rays, k)
        if hit.face < 0:
            continue
        hp = high_point(src, hit)
        position += hp.p
        if settings.high_curvature.shape[0] > 0:
            hc = 3 * hit.face
            curvature += (
                settings.high_curvature[hc] * hit.u
                + settings.high_curvature[hc + 1] * hit.v
                + settings.high_curvature[hc + 2] * (1.0 - hit.u - hit.v)
            )
        if part < 0 and settings.high_face_id.shape[0] > 0:
            part = settings.high_face_id[hit.face]
        if settings.thickness_rays > 0:
            n = hp.n
            ng = hp.ng
            origin = hp.p - ng * settings.offset
            shift = sample_rotation(x, y, s)
            total = float(0.0)
            inward = int(0)
            for r in range(settings.thickness_rays):
                d = occlusion_direction(-n, r, settings.thickness_rays, shift, 1.0)
                if wp.dot(d, ng) < 0.0:  # (a ray out through the hit face crosses nothing)
                    inward += 1
                    reach = settings.thickness_distance
                    q = wp.mesh_query_ray(src.high, origin, d, settings.thickness_distance)
                    if q.result:
                        reach = q.t
                    total += reach
            cast += inward
            if inward > 0:
                depth += total / (float(inward) * settings.thickness_distance)
        count += 1
    if count > 0:
        position = position / float(count)
        curvature = curvature / float(count)
        depth = depth / float(count)
    surface.position[y, x] = position
    surface.curvature[y, x] = curvature
    surface.thickness[y, x] = depth
    surface.part[y, x] = part
    images.rays[y, x] = images.rays[y, x] + cast
