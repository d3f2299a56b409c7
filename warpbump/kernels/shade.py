"""The per-pixel renderer (device code only): one thread per pixel, every mapping mode.

A camera ray hits the low mesh (`wp.mesh_query_ray`); the hit gives the position, UV, per-pixel
MikkTSpace frame and the surface derivatives ∂P/∂u, ∂P/∂v. The mode turns these into a shading
normal, a (possibly offset) UV and a light visibility; Blinn-Phong with an albedo texture does
the rest. `ground_truth_kernel` instead traces the truly displaced micro-mesh with real shadow
rays, shading it with the tangent-space normal map decoded as the `normal` mode decodes it (or,
without a map, with the mesh's own normals: so it also renders any mesh as it is).
Spaces: world = the mesh's object space; tangent-space normals are MikkTSpace;
height-field modes work in the (u, v, z) space of `kernels.heightmodes`.
"""

import warp as wp

from ..types import SearchBaseId, ShadingModeId, ShadowKind
from .camera import CameraParams, Ray, camera_ray, plane_hit
from .frames import corner_frame, tangent_to_world
from .heightmodes import (
    parallax_limited_uv,
    parallax_uv,
    pom_search,
    raycast_search,
    relief_search,
    steep_parallax_search,
)
from .onmesh import (
    MeshHit,
    Surface,
    mesh_pom,
    mesh_raycast_step_count,
    mesh_relief,
    mesh_search,
    mesh_shadow,
    mesh_steep_parallax,
    surface_frame,
)
from .sampling import MipTexture, lod_from_footprint, sample_trilinear, toksvig_exponent
from .shadows import horizon_visibility, shadow_hard, shadow_soft
from .uvz import HeightField, HeightHit, shell_bounds, surface_z, world_to_uvz

wp.set_module_options({"enable_backward": False})


@wp.struct
class Light:
    """kind 0: directional, `vector` points towards the light; kind 1: point light at `vector`."""

    kind: int
    vector: wp.vec3
    color: wp.vec3


@wp.struct
class ShadeParams:
    """Every renderer setting a kernel reads (filled from `warpbump.shading.renderer.ShadeConfig`)."""

    mode: int
    samples: int  # n of the n×n sub-pixel grid
    steps_min: int  # steep / POM layers at normal incidence
    steps_max: int  # … at grazing incidence
    relief_linear: int
    relief_binary: int
    raycast_max_steps: int
    linear_heights: int  # displacement_raycast: 1 piecewise-linear, 0 piecewise-constant
    shadows: int  # a ShadowKind, for the height-field modes
    base: int  # a SearchBaseId: what the searches and their shadows march over
    macro_shadows: int  # 1: a shadow ray against the low mesh from above the shell (`macro_visibility`)
    macro_offset: float  # how far above the shell top that ray starts, mesh units
    shadow_steps: int
    softness: float
    horizon_soft: float  # radians; 0 = hard horizon shadows
    toksvig: int  # variance-aware specular from the normal map's mip chain
    mipmaps: int  # 0: always sample level 0 (no level of detail)
    ambient: wp.vec3
    specular: float
    shininess: float
    background: wp.vec3
    use_albedo_map: int
    use_ao_map: int  # multiply the ambient term by the ambient occlusion map
    albedo: wp.vec3


@wp.func
def blinn_phong(
    n: wp.vec3,
    to_eye: wp.vec3,
    to_light: wp.vec3,
    visibility: float,
    light_color: wp.vec3,
    albedo: wp.vec3,
    specular: float,
    shininess: float,
) -> wp.vec3:
    """Diffuse + Blinn-Phong specular from one light (ambient is added by the caller)."""
    ndl = wp.dot(n, to_light)
    if ndl <= 0.0 or visibility <= 0.0:
        return wp.vec3(0.0, 0.0, 0.0)
    h = wp.normalize(to_eye + to_light)
    spec = specular * wp.pow(wp.max(wp.dot(n, h), 0.0), shininess)
    return wp.cw_mul(light_color, albedo * ndl + wp.vec3(spec, spec, spec)) * visibility


@wp.func
def light_direction(light: Light, p: wp.vec3) -> wp.vec3:
    """Unit world vector from point p towards the light."""
    if light.kind == 1:
        return wp.normalize(light.vector - p)
    return wp.normalize(light.vector)


@wp.func
def uvz_to_world(pu: wp.vec3, pv: wp.vec3, n: wp.vec3, d: wp.vec3) -> wp.vec3:
    """Inverse of `heightmodes.world_to_uvz`: (u, v, z) components back to a world vector."""
    return pu * d[0] + pv * d[1] + n * d[2]


@wp.func
def macro_visibility(
    surf: Surface,
    hf: HeightField,
    base_point: wp.vec3,
    normal: wp.vec3,
    to_light: wp.vec3,
    light: Light,
    offset: float,
) -> float:
    """Shadows of the low mesh on itself: 0 where the ray towards the light from above the shell
    (base_point + normal·(z_top + offset), base_point on the low mesh under the shaded point)
    meets the low mesh before the light, else 1. Starting above every displaced point, the ray
    cannot hit the face it starts on or the relief's own bumps (the height-field shadows' job),
    and on a convex base it clears the terminator by as much as the relief does."""
    origin = base_point + normal * (wp.max(shell_bounds(hf)[1], 0.0) + offset)
    max_t = float(1.0e30)
    if light.kind == 1:
        max_t = wp.length(light.vector - origin)
    if wp.mesh_query_ray_anyhit(surf.mesh, origin, to_light, max_t):
        return 0.0
    return 1.0


@wp.struct
class PixelSum:
    """Running sums over a pixel's sub-samples (colour over all of them, AOVs over hits)."""

    color: wp.vec3
    normal: wp.vec3
    uv: wp.vec2
    depth: float
    visibility: float
    hits: int


@wp.func
def subpixel_ray(cam: CameraParams, x: int, y: int, s: int, n: int) -> Ray:
    """Camera ray of sub-sample s of the n×n grid in pixel (x, y)."""
    px = float(x) + (float(s % n) + 0.5) / float(n)
    py = float(y) + (float(s // n) + 0.5) / float(n)
    return camera_ray(cam, px, py)


@wp.func
def add_sample(
    acc: PixelSum, color: wp.vec3, normal: wp.vec3, uv: wp.vec2, depth: float, visibility: float
) -> PixelSum:
    acc.color += color
    acc.normal += normal
    acc.uv += uv
    acc.depth += depth
    acc.visibility += visibility
    acc.hits += 1
    return acc


@wp.func
def store_pixel(
    acc: PixelSum,
    samples: int,
    y: int,
    x: int,
    color_out: wp.array2d(dtype=wp.vec3),
    depth_out: wp.array2d(dtype=float),
    normal_out: wp.array2d(dtype=wp.vec3),
    uv_out: wp.array2d(dtype=wp.vec2),
    shadow_out: wp.array2d(dtype=float),
):
    """Average the sums into the outputs: colour over every sub-sample (misses count as
    background), AOVs over the hits; a pixel without hits gets depth inf and zeros."""
    color_out[y, x] = acc.color / float(samples * samples)
    if acc.hits > 0:
        k = float(acc.hits)
        depth_out[y, x] = acc.depth / k
        normal_out[y, x] = wp.normalize(acc.normal)
        uv_out[y, x] = acc.uv / k
        shadow_out[y, x] = acc.visibility / k
    else:
        depth_out[y, x] = wp.inf
        normal_out[y, x] = wp.vec3(0.0, 0.0, 0.0)
        uv_out[y, x] = wp.vec2(0.0, 0.0)
        shadow_out[y, x] = 0.0


@wp.kernel
def shade_kernel(
    cam: CameraParams,
    surf: Surface,
    params: ShadeParams,
    hf: HeightField,
    hf_base: HeightField,
    normal_map: MipTexture,
    object_normal_map: MipTexture,
    albedo_map: MipTexture,
    ao_map: MipTexture,
    horizon: wp.array3d(dtype=float),
    lights: wp.array(dtype=Light),
    row0: int,
    color_out: wp.array2d(dtype=wp.vec3),
    depth_out: wp.array2d(dtype=float),
    normal_out: wp.array2d(dtype=wp.vec3),
    uv_out: wp.array2d(dtype=wp.vec2),
    shadow_out: wp.array2d(dtype=float),
):
    """One thread per pixel (dim = (H, W)): every sub-sample's colour and AOVs, averaged. `hf`: the
    height field over the faces (the bake's convention; the tangent-plane modes read it);
    `hf_base`: the same surface over the base `surf` measures from (its smooth base with
    ``surf.smooth_base``, else `hf` again), read by the searches and shadows on the mesh and by
    ``bump`` on the mesh base.
    AOVs: depth = distance along the camera ray from its origin (the eye; for orthographic
    cameras the film point) to the shaded point (inf on background), world-space
    shading normal, UV after the mode's offset, light visibility of the first light."""
    local_y, x = wp.tid()
    y = local_y + row0  # rows [row0, row0 + launch rows): the CPU renders row chunks in parallel
    n = params.samples
    acc = PixelSum()
    for s in range(n * n):
        ray = subpixel_ray(cam, x, y, s, n)
        q = wp.mesh_query_ray(surf.mesh, ray.origin, ray.direction, 1.0e30)
        if not q.result:
            acc.color += params.background
            continue
        f = q.face
        c = 3 * f
        b0 = q.u
        b1 = q.v
        b2 = 1.0 - b0 - b1
        p = ray.origin + ray.direction * q.t
        uv0 = surf.uvs[c] * b0 + surf.uvs[c + 1] * b1 + surf.uvs[c + 2] * b2
        frame = surface_frame(surf, f, b0, b1)
        n_smooth = wp.normalize(wp.vec3(frame[2, 0], frame[2, 1], frame[2, 2]))
        pu = surf.face_pu[f]
        pv = surf.face_pv[f]
        to_eye = -ray.direction
        # each texture's level of detail is measured in its own level-0 texels
        lod = float(0.0)
        albedo_lod = float(0.0)
        duv_dx = wp.vec2(0.0, 0.0)
        duv_dy = wp.vec2(0.0, 0.0)
        if params.mipmaps != 0:  # nothing else reads the footprint: skip it without mip-maps
            # ray differentials: the neighbouring pixels' rays against the tangent plane → UV footprint
            rx = subpixel_ray(cam, x + 1, y, s, n)  # the same sub-sample one pixel over: px + 1
            ry = subpixel_ray(cam, x, y + 1, s, n)
            dx_uvz = world_to_uvz(pu, pv, n_smooth, plane_hit(rx.origin, rx.direction, p, q.normal) - p)
            dy_uvz = world_to_uvz(pu, pv, n_smooth, plane_hit(ry.origin, ry.direction, p, q.normal) - p)
            duv_dx = wp.vec2(dx_uvz[0], dx_uvz[1])
            duv_dy = wp.vec2(dy_uvz[0], dy_uvz[1])
            lod = lod_from_footprint(duv_dx, duv_dy, normal_map.widths[0], normal_map.heights[0])
            albedo_lod = lod_from_footprint(duv_dx, duv_dy, albedo_map.widths[0], albedo_map.heights[0])
        uv = uv0
        point = p
        normal = n_smooth
        use_normal_map = int(1)
        shadow_kind = int(0)  # 0 none, 1 horizon map, 2 height-field march, 3 … on the mesh
        shaded_face = f  # the low face under the shaded point (a search on the mesh may move it)
        base_point = p  # … and the point of the base under it
        linear = int(1)  # height reconstruction of the search and its shadows: bilinear …
        hit_z = float(0.0)
        hit_normal = n_smooth  # the base normal under the shaded point (the mesh base moves it)
        mode = params.mode
        if mode == ShadingModeId.FLAT:
            normal = q.normal
            use_normal_map = 0
        elif mode == ShadingModeId.SMOOTH:
            use_normal_map = 0
        elif mode == ShadingModeId.NORMAL:
            use_normal_map = 1  # the tangent-space normal map at uv0, read below
        elif mode == ShadingModeId.NORMAL_OBJECT:
            use_normal_map = 0
            object_lod = float(0.0)
            if params.mipmaps != 0:
                object_lod = lod_from_footprint(
                    duv_dx, duv_dy, object_normal_map.widths[0], object_normal_map.heights[0]
                )
            no = sample_trilinear(object_normal_map, uv, object_lod)
            normal = wp.normalize(wp.vec3(no[0], no[1], no[2]))
        elif mode == ShadingModeId.BUMP:
            use_normal_map = 0
            # central differences of the height field one texel either side, in world units
            bump_hf = hf
            tu = pu
            tv = pv
            if params.base == SearchBaseId.MESH:
                # heights over the smooth base, whose tangent plane is n̂'s: no crease at low edges
                bump_hf = hf_base
                tu = pu - n_smooth * wp.dot(pu, n_smooth)
                tv = pv - n_smooth * wp.dot(pv, n_smooth)
            du = 1.0 / float(bump_hf.height.shape[1])
            dv = 1.0 / float(bump_hf.height.shape[0])
            dzu = (
                surface_z(bump_hf, uv + wp.vec2(du, 0.0), 1) - surface_z(bump_hf, uv - wp.vec2(du, 0.0), 1)
            ) / (2.0 * du)
            dzv = (
                surface_z(bump_hf, uv + wp.vec2(0.0, dv), 1) - surface_z(bump_hf, uv - wp.vec2(0.0, dv), 1)
            ) / (2.0 * dv)
            # surface Pb(u, v) + z(u, v)·N: its normal is ∝ (Pu + z_u N) × (Pv + z_v N)
            bumped = wp.cross(tu + n_smooth * dzu, tv + n_smooth * dzv)
            if wp.dot(bumped, n_smooth) < 0.0:
                bumped = -bumped
            normal = wp.normalize(bumped)
        elif mode == ShadingModeId.HORIZON:
            shadow_kind = 1
        elif mode == ShadingModeId.PARALLAX or mode == ShadingModeId.PARALLAX_LIMITED:
            view = world_to_uvz(pu, pv, n_smooth, to_eye)
            if mode == ShadingModeId.PARALLAX:
                uv = parallax_uv(hf, uv0, view)
            else:
                uv = parallax_limited_uv(hf, uv0, view)
        elif (
            mode == ShadingModeId.STEEP_PARALLAX
            or mode == ShadingModeId.POM
            or mode == ShadingModeId.RELIEF
            or mode == ShadingModeId.DISPLACEMENT_RAYCAST
        ):
            dir_uvz = world_to_uvz(pu, pv, n_smooth, ray.direction)
            if params.base == SearchBaseId.MESH:
                mh = MeshHit()
                if mode == ShadingModeId.STEEP_PARALLAX:
                    mh = mesh_steep_parallax(
                        surf, hf_base, p, ray.direction, dir_uvz, uv0, params.steps_min, params.steps_max
                    )
                elif mode == ShadingModeId.POM:
                    mh = mesh_pom(
                        surf, hf_base, p, ray.direction, dir_uvz, uv0, params.steps_min, params.steps_max
                    )
                elif mode == ShadingModeId.RELIEF:
                    mh = mesh_relief(
                        surf,
                        hf_base,
                        p,
                        ray.direction,
                        dir_uvz,
                        uv0,
                        params.relief_linear,
                        params.relief_binary,
                    )
                else:  # DISPLACEMENT_RAYCAST: bilinear heights, its step matched to the texels
                    n_cast = mesh_raycast_step_count(surf, hf_base, dir_uvz, params.raycast_max_steps)
                    mh = mesh_search(surf, hf_base, p, ray.direction, dir_uvz, uv0, n_cast, 1, 0)
                if mh.found != 0 and mh.face >= 0:
                    uv = mh.uv
                    # the shadow ray starts on the height field (see the plane branch below)
                    hit_z = wp.max(mh.z, surface_z(hf_base, uv, 1))
                    hit_normal = mh.normal
                    shaded_face = mh.face
                    base_point = mh.point - mh.normal * (mh.z + mh.offset)
                    point = mh.point + mh.normal * (hit_z - mh.z)
                    # the hit may lie in another face or chart: decode its normals in its frame
                    frame = surface_frame(surf, mh.face, mh.bary[0], mh.bary[1])
                if params.shadows != ShadowKind.NONE:
                    shadow_kind = 3
            else:
                hit = HeightHit()
                if mode == ShadingModeId.STEEP_PARALLAX:
                    hit = steep_parallax_search(hf, uv0, dir_uvz, params.steps_min, params.steps_max)
                elif mode == ShadingModeId.POM:
                    hit = pom_search(hf, uv0, dir_uvz, params.steps_min, params.steps_max)
                elif mode == ShadingModeId.RELIEF:
                    hit = relief_search(hf, uv0, dir_uvz, params.relief_linear, params.relief_binary)
                else:  # DISPLACEMENT_RAYCAST, the last of the four this branch admits
                    hit = raycast_search(hf, uv0, dir_uvz, params.linear_heights, params.raycast_max_steps)
                uv = hit.uv
                # Shadow rays start on the height field itself: a search's hit lies on a chord of the
                # sampled profile, which can sit just under a convex bilinear surface and would shadow
                # itself.
                if mode == ShadingModeId.DISPLACEMENT_RAYCAST:
                    linear = params.linear_heights
                if linear != 0:
                    hit_z = wp.max(hit.z, surface_z(hf, uv, linear))
                else:
                    hit_z = hit.z  # exact on a column top or wall; the wall's uv sits on a texel edge
                point = p + uvz_to_world(pu, pv, n_smooth, dir_uvz * hit.t)
                base_point = point - n_smooth * hit.z
                if params.shadows != ShadowKind.NONE:
                    shadow_kind = 2
        if (
            params.shadows == ShadowKind.HORIZON
            and mode != ShadingModeId.FLAT
            and mode != ShadingModeId.SMOOTH
        ):
            shadow_kind = 1  # the horizon map at the uv the mode shades
        nt = wp.vec4(0.0, 0.0, 1.0, 0.0)
        if use_normal_map != 0:
            nt = sample_trilinear(normal_map, uv, lod)
            normal = tangent_to_world(frame, wp.vec3(nt[0], nt[1], nt[2]))
        shininess = params.shininess
        specular = params.specular
        if params.toksvig != 0 and use_normal_map != 0:
            # the filtered, not renormalised normal read above: its length is the variance cue
            shininess = toksvig_exponent(wp.vec3(nt[0], nt[1], nt[2]), params.shininess)
            # a wider lobe must also be a dimmer one: keep the lobe's energy, with the usual
            # (s + 8)/(8π) normalisation of Blinn-Phong, relative to the unfiltered exponent
            specular = params.specular * (shininess + 8.0) / (params.shininess + 8.0)
        albedo = params.albedo
        if params.use_albedo_map != 0:
            a4 = sample_trilinear(albedo_map, uv, albedo_lod)
            albedo = wp.vec3(a4[0], a4[1], a4[2])
        color = wp.cw_mul(albedo, params.ambient)
        if params.use_ao_map != 0:  # the baked ambient occlusion darkens the ambient term only
            color = color * sample_trilinear(ao_map, uv, 0.0)[0]
        first_vis = float(1.0)
        for k in range(lights.shape[0]):
            light = lights[k]
            to_light = light_direction(light, point)
            vis = float(1.0)
            if shadow_kind == 3:  # on the mesh: marched even past the base's terminator
                vis = mesh_shadow(
                    surf,
                    hf_base,
                    point,
                    to_light,
                    wp.dot(hit_normal, to_light),
                    hit_z,
                    params.shadow_steps,
                    params.softness,
                    int(params.shadows == ShadowKind.SOFT),
                )
            elif shadow_kind == 1 and params.base == SearchBaseId.MESH:
                # signed horizons about the base normal under the shaded point: a light below
                # the tangent plane is compared like any other (a convex base lets it through)
                lv = world_to_uvz(surf.face_pu[shaded_face], surf.face_pv[shaded_face], hit_normal, to_light)
                lv[2] = wp.dot(hit_normal, to_light)
                vis = horizon_visibility(horizon, uv, lv, hf.wrap, params.horizon_soft, 1)
            elif wp.dot(n_smooth, to_light) <= 0.0:
                vis = 0.0  # the light is below the base surface
            elif shadow_kind == 1:
                lv = world_to_uvz(pu, pv, n_smooth, to_light)
                vis = horizon_visibility(horizon, uv, lv, hf.wrap, params.horizon_soft, 0)
            elif shadow_kind == 2:
                lv = world_to_uvz(pu, pv, n_smooth, to_light)
                if params.shadows == ShadowKind.HARD:
                    vis = shadow_hard(hf, uv, hit_z, lv, params.shadow_steps, linear)
                else:
                    vis = shadow_soft(hf, uv, hit_z, lv, params.shadow_steps, params.softness, linear)
            if params.macro_shadows != 0 and vis > 0.0:
                vis *= macro_visibility(
                    surf, hf, base_point, hit_normal, to_light, light, params.macro_offset
                )
            if k == 0:
                first_vis = vis
            color += blinn_phong(normal, to_eye, to_light, vis, light.color, albedo, specular, shininess)
        acc = add_sample(acc, color, normal, uv, wp.length(point - ray.origin), first_vis)
    store_pixel(acc, n, y, x, color_out, depth_out, normal_out, uv_out, shadow_out)


@wp.struct
class MicroFrames:
    """Where the ground truth's micro-mesh lies on the low mesh, so that it can decode the
    tangent-space normal map in the low mesh's MikkTSpace frame (`ground_truth_kernel`). The
    default struct (use_normal_map 0) shades with the mesh's own normals instead."""

    use_normal_map: int
    base_faces: wp.array(dtype=wp.int32)  # per micro face: the low face it was tessellated from
    base_barycentrics: wp.array(dtype=wp.vec2)  # per micro corner (3·face + k): (b0, b1) in that low face
    normals: wp.array(dtype=wp.vec3)  # per low corner: the low mesh's shading normals (`Surface.normals`)
    tangents: wp.array(dtype=wp.vec4)  # … and its MikkTSpace tangents (`Surface.tangents`)
    normal_map: MipTexture  # tangent-space, read at level 0


@wp.kernel
def ground_truth_kernel(
    cam: CameraParams,
    micro: wp.uint64,
    uvs: wp.array(dtype=wp.vec2),
    normals: wp.array(dtype=wp.vec3),
    frames: MicroFrames,
    params: ShadeParams,
    albedo_map: MipTexture,
    ao_map: MipTexture,
    lights: wp.array(dtype=Light),
    shadow_offset: float,
    row0: int,
    color_out: wp.array2d(dtype=wp.vec3),
    depth_out: wp.array2d(dtype=float),
    normal_out: wp.array2d(dtype=wp.vec3),
    uv_out: wp.array2d(dtype=wp.vec2),
    shadow_out: wp.array2d(dtype=float),
):
    """`ShadingMode.GROUND_TRUTH` (and `shading.reference`): camera rays against the mesh `micro`
    (per corner `uvs`), real shadow rays (`mesh_query_ray_anyhit`) towards every light. The
    shading normal is the interpolated `normals` of the mesh or, with `frames.use_normal_map`, the
    tangent-space normal map read at level 0 at the hit's uv and decoded in the low mesh's frame
    at the hit's base point — the frame `shade_kernel` builds there: `interpolate_frame` of the
    low face's corners at the base point's barycentrics, which are linear over the micro face.
    One thread per pixel, dim = (H, W), rows from `row0`; same outputs as `shade_kernel`."""
    local_y, x = wp.tid()
    y = local_y + row0  # rows [row0, row0 + launch rows): the CPU renders row chunks in parallel
    n = params.samples
    acc = PixelSum()
    for s in range(n * n):
        ray = subpixel_ray(cam, x, y, s, n)
        q = wp.mesh_query_ray(micro, ray.origin, ray.direction, 1.0e30)
        if not q.result:
            acc.color += params.background
            continue
        c = 3 * q.face
        b0 = q.u
        b1 = q.v
        b2 = 1.0 - b0 - b1
        p = ray.origin + ray.direction * q.t
        uv = uvs[c] * b0 + uvs[c + 1] * b1 + uvs[c + 2] * b2
        normal = wp.vec3(0.0, 0.0, 0.0)
        if frames.use_normal_map != 0:
            bb = frames.base_barycentrics
            base = bb[c] * b0 + bb[c + 1] * b1 + bb[c + 2] * b2
            frame = corner_frame(frames.normals, frames.tangents, frames.base_faces[q.face], base[0], base[1])
            n_ts = sample_trilinear(frames.normal_map, uv, 0.0)
            normal = tangent_to_world(frame, wp.vec3(n_ts[0], n_ts[1], n_ts[2]))
        else:
            normal = wp.normalize(normals[c] * b0 + normals[c + 1] * b1 + normals[c + 2] * b2)
        geo = q.normal
        if wp.dot(geo, ray.direction) > 0.0:
            geo = -geo
        albedo = params.albedo
        if params.use_albedo_map != 0:
            a4 = sample_trilinear(albedo_map, uv, 0.0)
            albedo = wp.vec3(a4[0], a4[1], a4[2])
        color = wp.cw_mul(albedo, params.ambient)
        if params.use_ao_map != 0:  # the baked ambient occlusion darkens the ambient term only
            color = color * sample_trilinear(ao_map, uv, 0.0)[0]
        first_vis = float(1.0)
        for k in range(lights.shape[0]):
            light = lights[k]
            to_light = light_direction(light, p)
            max_t = float(1.0e30)
            if light.kind == 1:
                max_t = wp.length(light.vector - p)
            vis = float(1.0)
            if wp.dot(geo, to_light) <= 0.0:
                vis = 0.0
            elif wp.mesh_query_ray_anyhit(micro, p + geo * shadow_offset, to_light, max_t):
                vis = 0.0
            if k == 0:
                first_vis = vis
            color += blinn_phong(
                normal, -ray.direction, to_light, vis, light.color, albedo, params.specular, params.shininess
            )
        acc = add_sample(acc, color, normal, uv, q.t, first_vis)
    store_pixel(acc, n, y, x, color_out, depth_out, normal_out, uv_out, shadow_out)
