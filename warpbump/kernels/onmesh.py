"""Height-field searches and shadows on the low mesh itself (device code only): the ``mesh`` base.

The textbook modes (`kernels.heightmodes`, `kernels.shadows`) march through a flat height field
in the tangent plane of the one low face the camera ray hit. On a curved, seamed mesh that plane
is wrong everywhere but at that point: the real base bends away from it (a grazing shadow ray
sees bumps that lie below its horizon: false shadows near the terminator), its frame jumps at
every low edge, and its straight UV line runs off the chart at a seam into padding.

Here the rays are straight lines in WORLD space, and every sample x is taken back to the surface
coordinates the heights are defined in (CONVENTIONS.md, "height"): the point P(b) of the low
mesh and the height d with x = P(b) + d·n̂(b), n̂ the normalised interpolated smooth normal of the
face (`shell_point`: Warp's closest-point query on the low mesh's BVH, then fixed-point steps of
the projection along n̂). The sample is above the displaced surface where d > z_s(uv(b)). This
is the inverse shell mapping of shell maps (Porumbescu et al. 2005; curved shells: Jeschke,
Mantler & Wimmer 2007), with the low mesh itself as the inner shell: the base's curvature, the
frame and the chart are exact at every sample, so a search that crosses a seam continues in
the chart on the other side, and a UV off every chart is never read.

On a flat base it samples the same points as the tangent-plane methods (same step counts and
ray parameters), so the results agree there to float32 round-off. Each sample costs a BVH
point query instead of a texture fetch.
"""

import warp as wp

from .frames import corner_frame
from .heightmodes import raycast_step_count
from .uvz import (
    MIN_NORMAL_COMPONENT,
    SHADOW_BIAS,
    HeightField,
    layer_count,
    march_t,
    shell_bounds,
    surface_z,
)

wp.set_module_options({"enable_backward": False})

# Fixed-point steps of `shell_point` after the closest point: each projects x along the current
# interpolated normal onto the face plane. Two bring the height within ~1e-6 of the convention's
# on a face whose corner normals differ by 20°.
SHELL_REFINEMENTS = wp.constant(2)
# A shadow ray is marched at most this many shell thicknesses (scale) far: where the light
# grazes or lies below the tangent plane, the flat exit distance is infinite.
SHADOW_MAX_THICKNESSES = wp.constant(16.0)
# Samples farther than this many shell thicknesses from the low mesh count as above the surface.
QUERY_THICKNESSES = wp.constant(4.0)
# `shell_point_near` walks at most this many faces from its hint before asking the BVH.
WALK_FACES = wp.constant(6)
# A barycentric weight above −this counts as inside the face (float32 round-off on edges).
WALK_TOLERANCE = wp.constant(1.0e-6)
# Phong tessellation's shape factor (Boubekeur & Alexa 2008) for the smooth base: at ½ a sphere
# sampled with its exact normals is reproduced closely (a 12-ring UV sphere: 4e-4 off, 24 rings 3e-5,
# against 1.7e-2 for its flat faces and 8e-3 at ¾, the paper's choice for looks).
SMOOTH_BASE_SHAPE = wp.constant(0.5)


@wp.struct
class Surface:
    """Low mesh data, per corner (3·face + k) or per face."""

    mesh: wp.uint64
    uvs: wp.array(dtype=wp.vec2)
    normals: wp.array(dtype=wp.vec3)
    tangents: wp.array(dtype=wp.vec4)
    face_pu: wp.array(dtype=wp.vec3)  # ∂P/∂u per face, world units per UV unit
    face_pv: wp.array(dtype=wp.vec3)
    neighbors: wp.array(dtype=wp.vec3i)  # per face: the face across the edge opposite corner k, or −1
    smooth_base: int  # 1: the height field is measured from the smooth base (`smooth_offset`), 0: the faces
    base_reach: float  # the largest |smooth_offset| over the mesh (0 without smooth_base), mesh units


@wp.func
def surface_frame(surf: Surface, f: int, b0: float, b1: float) -> wp.mat33:
    """The MikkTSpace frame of face f at barycentrics (b0, b1) (`frames.interpolate_frame` of its
    corners): rows T, B, N, unnormalised."""
    return corner_frame(surf.normals, surf.tangents, f, b0, b1)


@wp.struct
class ShellPoint:
    """A world point in surface coordinates: x = P(b) + d·normal, b the barycentrics of `face`.
    found = 0 when no low face lies within the query distance (then only d = +query distance
    means anything: far above)."""

    found: int
    face: int
    bary: wp.vec3
    uv: wp.vec2
    d: float
    normal: wp.vec3
    offset: float  # the base's height above the face at b along normal: `smooth_offset`, or 0


@wp.struct
class MeshHit:
    """Result of a search on the mesh: like `uvz.HeightHit`, with the world point of the hit."""

    found: int
    uv: wp.vec2
    z: float
    t: float
    point: wp.vec3
    steps: int
    face: int  # the low face under the hit (-1: none), its barycentrics and interpolated normal
    bary: wp.vec3
    normal: wp.vec3
    offset: float  # the base's height above that face there (z is measured from the base)


@wp.func
def _plane_barycentric(p0: wp.vec3, p1: wp.vec3, p2: wp.vec3, x: wp.vec3) -> wp.vec3:
    """Barycentrics (b0, b1, b2) of x projected orthogonally on the triangle's plane, unclamped
    (negative outside the triangle); the centroid for a degenerate triangle."""
    e1 = p1 - p0
    e2 = p2 - p0
    nf = wp.cross(e1, e2)
    a2 = wp.dot(nf, nf)
    if a2 <= 0.0:
        return wp.vec3(1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)
    r = x - p0
    b1 = wp.dot(wp.cross(r, e2), nf) / a2
    b2 = wp.dot(wp.cross(e1, r), nf) / a2
    return wp.vec3(1.0 - b1 - b2, b1, b2)


@wp.func
def _clamped(b: wp.vec3) -> wp.vec3:
    """Barycentrics cut to the triangle: negative weights to 0, renormalised (for weights that
    are at most round-off outside, and for picking n̂ during the refinements)."""
    c = wp.vec3(wp.max(b[0], 0.0), wp.max(b[1], 0.0), wp.max(b[2], 0.0))
    return c / (c[0] + c[1] + c[2])


@wp.func
def _nearest_in_triangle(p0: wp.vec3, p1: wp.vec3, p2: wp.vec3, b: wp.vec3) -> wp.vec3:
    """Barycentrics of the point of the triangle nearest to the point of its plane with
    (unclamped) barycentrics b: b itself inside, else the nearest point of the nearest edge."""
    if b[0] >= 0.0 and b[1] >= 0.0 and b[2] >= 0.0:
        return b
    x = p0 * b[0] + p1 * b[1] + p2 * b[2]
    best = wp.vec3(1.0, 0.0, 0.0)
    best_d2 = float(-1.0)
    for k in range(3):
        a = p0
        e = p1 - p0
        if k == 1:
            a = p1
            e = p2 - p1
        elif k == 2:
            a = p2
            e = p0 - p2
        e2 = wp.dot(e, e)
        s = float(0.0)
        if e2 > 0.0:
            s = wp.clamp(wp.dot(x - a, e) / e2, 0.0, 1.0)
        d2 = wp.length_sq(a + e * s - x)
        if best_d2 < 0.0 or d2 < best_d2:
            best_d2 = d2
            if k == 0:
                best = wp.vec3(1.0 - s, s, 0.0)
            elif k == 1:
                best = wp.vec3(0.0, 1.0 - s, s)
            else:
                best = wp.vec3(s, 0.0, 1.0 - s)
    return best


@wp.func
def _projected(
    surf: Surface, f: int, p0: wp.vec3, p1: wp.vec3, p2: wp.vec3, x: wp.vec3, b_start: wp.vec3
) -> wp.vec3:
    """Barycentrics in face f (corners p0, p1, p2) of the point P(b) with x − P(b) ∥ n̂(b): from
    b_start, `SHELL_REFINEMENTS` projections of x along the interpolated normal onto the face's
    plane (each n̂ taken at the clamped weights; the result is unclamped)."""
    c = 3 * f
    nf = wp.normalize(wp.cross(p1 - p0, p2 - p0))
    b = b_start
    for _k in range(SHELL_REFINEMENTS):
        bc = _clamped(b)
        n = wp.normalize(surf.normals[c] * bc[0] + surf.normals[c + 1] * bc[1] + surf.normals[c + 2] * bc[2])
        den = wp.dot(n, nf)
        if wp.abs(den) < 1.0e-6:
            break
        # where the line x + s·n meets the face's plane
        b = _plane_barycentric(p0, p1, p2, x - n * (wp.dot(x - p0, nf) / den))
    return b


@wp.func
def smooth_offset(
    surf: Surface, f: int, p0: wp.vec3, p1: wp.vec3, p2: wp.vec3, b: wp.vec3, n: wp.vec3
) -> float:
    """Height φ(b) of the smooth base above face f (corners p0, p1, p2) at barycentrics b, along
    the unit interpolated normal n: Phong tessellation (Boubekeur & Alexa 2008) with shape
    factor α = `SMOOTH_BASE_SHAPE`, p* = P + α·Σ_k b_k·((P_k − P)·n_k)·n_k for P = P(b) and the
    corner normals n_k, projected on n:

        φ(b) = α · Σ_k b_k · ((P_k − P(b))·n_k) · (n_k·n)

    0 at the corners and, with shared corner normals, equal on both sides of an edge; 0 on a
    flat face whose corner normals are its normal. Heights measured from it have no slope jump
    at the low edges of a smooth mesh (the flat faces' kink is in φ, evaluated exactly)."""
    c = 3 * f
    x = p0 * b[0] + p1 * b[1] + p2 * b[2]
    n0 = surf.normals[c]
    n1 = surf.normals[c + 1]
    n2 = surf.normals[c + 2]
    s = b[0] * wp.dot(p0 - x, n0) * wp.dot(n0, n)
    s += b[1] * wp.dot(p1 - x, n1) * wp.dot(n1, n)
    s += b[2] * wp.dot(p2 - x, n2) * wp.dot(n2, n)
    return SMOOTH_BASE_SHAPE * s


@wp.func
def _shell_point_at(
    surf: Surface, f: int, p0: wp.vec3, p1: wp.vec3, p2: wp.vec3, b: wp.vec3, x: wp.vec3
) -> ShellPoint:
    """The `ShellPoint` of x over face f (corners p0, p1, p2) at barycentrics b (inside it)."""
    c = 3 * f
    n = wp.normalize(surf.normals[c] * b[0] + surf.normals[c + 1] * b[1] + surf.normals[c + 2] * b[2])
    base = p0 * b[0] + p1 * b[1] + p2 * b[2]
    sp = ShellPoint()
    sp.offset = 0.0
    if surf.smooth_base != 0:
        sp.offset = smooth_offset(surf, f, p0, p1, p2, b, n)
    sp.found = 1
    sp.face = f
    sp.bary = b
    sp.uv = surf.uvs[c] * b[0] + surf.uvs[c + 1] * b[1] + surf.uvs[c + 2] * b[2]
    sp.d = wp.dot(x - base, n)
    sp.normal = n
    return sp


@wp.func
def _walk(surf: Surface, x: wp.vec3, start: int) -> ShellPoint:
    """From face `start`, walk to neighbouring faces (`Surface.neighbors`, across the edge whose
    weight is most negative) until x projects along n̂ inside one, at most `WALK_FACES` faces.
    found = 0 where it does not settle (a boundary, a fold, a walk too long)."""
    sp = ShellPoint()
    sp.found = 0
    sp.face = -1
    f = start
    for _step in range(WALK_FACES):
        p0 = wp.mesh_eval_position(surf.mesh, f, 1.0, 0.0)
        p1 = wp.mesh_eval_position(surf.mesh, f, 0.0, 1.0)
        p2 = wp.mesh_eval_position(surf.mesh, f, 0.0, 0.0)
        b = _projected(surf, f, p0, p1, p2, x, _plane_barycentric(p0, p1, p2, x))
        k = int(0)
        if b[1] < b[k]:
            k = 1
        if b[2] < b[k]:
            k = 2
        if b[k] >= -WALK_TOLERANCE:
            return _shell_point_at(surf, f, p0, p1, p2, _clamped(b), x)
        f = surf.neighbors[f][k]
        if f < 0:
            return sp
    return sp


@wp.func
def shell_point(surf: Surface, x: wp.vec3, max_dist: float) -> ShellPoint:
    """Surface coordinates of world point x (module docstring): from the face of the closest
    point within max_dist (Warp's BVH query), the face into which x projects along n̂ (`_walk`:
    the closest face is not always it, near edges), with `SHELL_REFINEMENTS` projections there.
    Where the walk does not settle (past a boundary of an open mesh, say), the point of the
    closest face nearest to the projection."""
    sp = ShellPoint()
    sp.found = 0
    sp.face = -1
    sp.bary = wp.vec3(0.0, 0.0, 0.0)
    sp.uv = wp.vec2(0.0, 0.0)
    sp.d = max_dist
    sp.normal = wp.vec3(0.0, 0.0, 1.0)
    sp.offset = 0.0
    q = wp.mesh_query_point_no_sign(surf.mesh, x, max_dist)
    if not q.result:
        return sp
    f = q.face
    walked = _walk(surf, x, f)
    if walked.found != 0:
        return walked
    p0 = wp.mesh_eval_position(surf.mesh, f, 1.0, 0.0)
    p1 = wp.mesh_eval_position(surf.mesh, f, 0.0, 1.0)
    p2 = wp.mesh_eval_position(surf.mesh, f, 0.0, 0.0)
    b = _projected(surf, f, p0, p1, p2, x, wp.vec3(q.u, q.v, 1.0 - q.u - q.v))
    return _shell_point_at(surf, f, p0, p1, p2, _nearest_in_triangle(p0, p1, p2, b), x)


@wp.func
def shell_point_near(surf: Surface, x: wp.vec3, max_dist: float, hint: int) -> ShellPoint:
    """`shell_point` for a sample near face `hint` (the previous sample's face, say): `_walk`
    from there, and only where that does not settle within max_dist (or hint is −1) the BVH
    query of `shell_point`. The samples of a march then cost a few dot products each instead of
    a BVH query."""
    if hint >= 0:
        sp = _walk(surf, x, hint)
        if sp.found != 0 and wp.abs(sp.d) <= max_dist:
            return sp
    return shell_point(surf, x, max_dist)


@wp.func
def query_distance(surf: Surface, hf: HeightField) -> float:
    """The closest-point radius of the marches: QUERY_THICKNESSES shell thicknesses (≥ 1e-6),
    plus how far the base the heights are measured from lies from the faces (`Surface.base_reach`)."""
    return wp.max(QUERY_THICKNESSES * hf.scale, 1.0e-6) + surf.base_reach


@wp.func
def height_above(hf: HeightField, sp: ShellPoint, linear: int) -> float:
    """d − z_s(uv) of a sample: > 0 above the displaced surface (and for a sample far from the
    mesh, which counts as above)."""
    if sp.found == 0:
        return sp.d
    return sp.d - sp.offset - surface_z(hf, sp.uv, linear)


@wp.func
def _hit(
    surf: Surface, hf: HeightField, p: wp.vec3, dir: wp.vec3, t: float, found: int, steps: int, hint: int
) -> MeshHit:
    """The hit at ray parameter t: its surface coordinates (uv, z = d) and world point (`hint`:
    a face near it, for `shell_point_near`)."""
    x = p + dir * t
    sp = shell_point_near(surf, x, query_distance(surf, hf), hint)
    hit = MeshHit()
    hit.found = found
    hit.t = t
    hit.point = x
    hit.steps = steps
    hit.uv = sp.uv
    hit.z = sp.d - sp.offset
    hit.face = sp.face
    hit.bary = sp.bary
    hit.normal = sp.normal
    hit.offset = sp.offset
    return hit


@wp.func
def mesh_search(
    surf: Surface,
    hf: HeightField,
    p: wp.vec3,
    dir: wp.vec3,
    ray_uvz: wp.vec3,
    uv0: wp.vec2,
    n: int,
    refine: int,
    n_binary: int,
) -> MeshHit:
    """First crossing of the world ray p + t·dir with the displaced surface, sampled through the
    low mesh (p: where the camera ray meets the low mesh, at uv0; dir: unit world direction).

    The samples are those of the tangent-plane march (`heightmodes._linear_march`): n equal steps
    between the ray parameters where the uvz image ``ray_uvz`` crosses z_top and z_bot. On a
    curved base the ray may pass that range without crossing: the march then goes on with the
    same step for up to n more samples. refine: 0 the first sample at or below (steep
    parallax), 1 the secant of the bracket (POM, the ray cast), 2 n_binary bisections (relief).
    Not found (a ray that leaves the shell or does not go into the surface): uv0 at t = 0."""
    hit = MeshHit()
    hit.found = 0
    hit.uv = uv0
    hit.z = 0.0
    hit.t = 0.0
    hit.point = p
    hit.steps = 0
    hit.face = -1
    hit.bary = wp.vec3(0.0, 0.0, 0.0)
    hit.normal = wp.vec3(0.0, 0.0, 0.0)
    hit.offset = 0.0
    if ray_uvz[2] > -MIN_NORMAL_COMPONENT:
        return hit
    qd = query_distance(surf, hf)
    # the shell lies about the base, which is `offset` above p's face there; along the ray the
    # base bends away from p's tangent plane by up to its reach over the faces: march that too
    start = shell_point(surf, p, qd)
    zb = shell_bounds(hf) + wp.vec2(start.offset - surf.base_reach, start.offset + surf.base_reach)
    t0 = zb[1] / ray_uvz[2]
    t1 = zb[0] / ray_uvz[2]
    nn = wp.max(n, 1)
    dt = (t1 - t0) / float(nn)
    linear = int(1)
    t_lo = float(t0)
    d_lo = float(0.0)
    t_hi = float(t0)
    d_hi = float(0.0)
    index = int(-1)
    steps = int(0)
    face = start.face  # the last sample's face: where the next one's walk starts
    for i in range(2 * nn + 1):
        t = t0 + float(i) * dt
        if i <= nn:
            t = march_t(t0, t1, dt, nn, i)
        sp = shell_point_near(surf, p + dir * t, qd, face)
        face = sp.face
        d = height_above(hf, sp, linear)
        steps += 1
        if d <= 0.0:
            index = i
            t_hi = t
            d_hi = d
            if i == 0:
                t_lo = t
                d_lo = d
            break
        t_lo = t
        d_lo = d
    if index < 0:
        hit.steps = steps
        return hit
    t_hit = t_hi
    if index > 0:
        if refine == 1:
            den = d_lo - d_hi
            if den > 0.0:
                t_hit = t_lo + d_lo / den * (t_hi - t_lo)
        elif refine == 2:
            lo = t_lo
            hi = t_hi
            for _k in range(n_binary):
                mid = 0.5 * (lo + hi)
                steps += 1
                sp = shell_point_near(surf, p + dir * mid, qd, face)
                face = sp.face
                if height_above(hf, sp, linear) <= 0.0:
                    hi = mid
                else:
                    lo = mid
            t_hit = hi
    return _hit(surf, hf, p, dir, t_hit, 1, steps, face)


@wp.func
def mesh_raycast_step_count(surf: Surface, hf: HeightField, ray_uvz: wp.vec3, max_steps: int) -> int:
    """`heightmodes.raycast_step_count` for `mesh_search`'s march, which spans the shell widened
    by the base's reach on either side: as many more steps, so each still advances at most
    1/RAYCAST_STEPS_PER_TEXEL texel; capped to max_steps."""
    n = raycast_step_count(hf, ray_uvz, max_steps)
    zb = shell_bounds(hf)
    thickness = zb[1] - zb[0]
    if thickness <= 0.0:
        return n
    widened = float(n) * (thickness + 2.0 * surf.base_reach) / thickness
    return wp.max(int(wp.min(wp.ceil(widened), float(max_steps))), 1)


@wp.func
def mesh_steep_parallax(
    surf: Surface,
    hf: HeightField,
    p: wp.vec3,
    dir: wp.vec3,
    ray_uvz: wp.vec3,
    uv0: wp.vec2,
    n_min: int,
    n_max: int,
) -> MeshHit:
    """Steep parallax (McGuire & McGuire 2005) on the mesh: `mesh_search` with its layer count."""
    return mesh_search(surf, hf, p, dir, ray_uvz, uv0, layer_count(ray_uvz, n_min, n_max), 0, 0)


@wp.func
def mesh_pom(
    surf: Surface,
    hf: HeightField,
    p: wp.vec3,
    dir: wp.vec3,
    ray_uvz: wp.vec3,
    uv0: wp.vec2,
    n_min: int,
    n_max: int,
) -> MeshHit:
    """Parallax occlusion mapping (Tatarchuk 2006) on the mesh: the march, then the secant."""
    return mesh_search(surf, hf, p, dir, ray_uvz, uv0, layer_count(ray_uvz, n_min, n_max), 1, 0)


@wp.func
def mesh_relief(
    surf: Surface,
    hf: HeightField,
    p: wp.vec3,
    dir: wp.vec3,
    ray_uvz: wp.vec3,
    uv0: wp.vec2,
    n_linear: int,
    n_binary: int,
) -> MeshHit:
    """Relief mapping (Policarpo et al. 2005) on the mesh: n_linear steps, n_binary bisections."""
    return mesh_search(surf, hf, p, dir, ray_uvz, uv0, n_linear, 2, n_binary)


@wp.func
def mesh_shadow(
    surf: Surface,
    hf: HeightField,
    start: wp.vec3,
    to_light: wp.vec3,
    light_uvz_z: float,
    hit_z: float,
    steps: int,
    softness: float,
    soft: int,
) -> float:
    """Self-shadowing of the displaced surface along the world ray start + t·to_light, sampled
    through the low mesh; hard (soft = 0: 1 lit, 0 shadowed, with the bias of
    `shadows.shadow_hard`) or soft (the layered penumbra of `shadows.shadow_soft`).

    The samples t_i = i·D/(steps + 1), i = 1..steps, are those of the tangent-plane shadows,
    D = (z_top − hit_z)/light.z where the light is above the tangent plane, capped at
    SHADOW_MAX_THICKNESSES·scale — so a light at or below the tangent plane is marched too: on a
    convex base the ray can still clear the bumps. The march stops lit at the first sample
    above the shell top."""
    if hf.scale <= 0.0:
        return 1.0
    zb = shell_bounds(hf)
    reach = SHADOW_MAX_THICKNESSES * hf.scale
    if light_uvz_z > MIN_NORMAL_COMPONENT:
        reach = wp.min(reach, wp.max(zb[1] - hit_z, 0.0) / light_uvz_z)
    n = steps + 1
    dt = reach / float(n)
    qd = query_distance(surf, hf)
    bias = SHADOW_BIAS * hf.scale
    worst = float(0.0)
    face = int(-1)
    for i in range(1, steps + 1):
        sp = shell_point_near(surf, start + to_light * (float(i) * dt), qd, face)
        face = sp.face
        z = sp.d - sp.offset  # the sample's height above the base
        if sp.found == 0 or z >= zb[1]:
            break  # left the shell
        above = surface_z(hf, sp.uv, 1) - z
        if soft == 0:
            if above > bias:
                return 0.0
        else:
            worst = wp.max(worst, above / hf.scale * (1.0 - float(i) / float(n)))
    if soft == 0:
        return 1.0
    return 1.0 - wp.clamp(worst * softness, 0.0, 1.0)


@wp.kernel
def smooth_offset_kernel(
    surf: Surface,
    faces: wp.array(dtype=wp.int32),
    barys: wp.array(dtype=wp.vec2),
    out: wp.array(dtype=float),
):
    """dim = N: `smooth_offset` at N surface points given as a face and barycentrics (b0, b1);
    0 where the face is −1."""
    i = wp.tid()
    f = faces[i]
    if f < 0:
        out[i] = 0.0
        return
    b = barys[i]
    bary = wp.vec3(b[0], b[1], 1.0 - b[0] - b[1])
    c = 3 * f
    n = wp.normalize(
        surf.normals[c] * bary[0] + surf.normals[c + 1] * bary[1] + surf.normals[c + 2] * bary[2]
    )
    p0 = wp.mesh_eval_position(surf.mesh, f, 1.0, 0.0)
    p1 = wp.mesh_eval_position(surf.mesh, f, 0.0, 1.0)
    p2 = wp.mesh_eval_position(surf.mesh, f, 0.0, 0.0)
    out[i] = smooth_offset(surf, f, p0, p1, p2, bary, n)
