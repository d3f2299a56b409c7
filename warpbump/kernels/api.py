"""warpbump's Warp device API: the ``@wp.func`` building blocks and structs to call from your own
``@wp.kernel``.

Everything here is defined elsewhere in `warpbump.kernels` (the module is named in each section)
and only re-exported under its own name; the defining module's docstring has the full contract.
Importing this module imports Warp and declares device functions, nothing more: it does not
initialise Warp, compile a module or launch a kernel. A kernel of yours that calls these
functions compiles them into *your* module on its first launch.

Usage::

    import warp as wp
    from warpbump.kernels import api as wbk

    wp.set_module_options({"enable_backward": False})  # warpbump's functions are forward-only

    @wp.kernel
    def my_kernel(hf: wbk.HeightField, uv0: wp.array(dtype=wp.vec2), ...):
        i = wp.tid()
        hit = wbk.pom_search(hf, uv0[i], ray_uvz, 8, 32)
        ...

Host-side helpers fill the structs: `warpbump.shading.renderer.camera_params(camera)` →
`CameraParams`, `warpbump.shading.renderer.light_struct(light)` → `Light`,
`warpbump.shading.textures.build_mip_texture(...).struct` → `MipTexture`,
`warpbump.shading.textures.build_max_mip(...).attach(hf)` → a `HeightField`'s maximum mip-map,
`warpbump.geometry.tangents.compute_tangents` (per-corner MikkTSpace tangents) and
`warpbump.geometry.surface.DeviceSurface(mesh, device).struct` → a `Surface` (its BVH, frames,
∂P/∂u, ∂P/∂v and face neighbours).
``examples/custom_pom_kernel.py`` is a complete user kernel (parallax occlusion mapping on a
plane) that reproduces the built-in renderer's ``pom`` mode to float rounding.

Spaces and units (CONVENTIONS.md)
---------------------------------

* **world**: the space the mesh's positions, normals and tangents are given in (object space for
  bakers, whatever the renderer's mesh uses for shading); positions and distances in mesh units,
  directions dimensionless.
* **tangent** (MikkTSpace): x along the tangent T (+u), y along the bitangent B (+v, OpenGL
  green up), z along the normal N; a frame is a ``mat33`` with rows T, B, N.
* **UV**: (0, 0) is the bottom-left of a texture, v up. Images are ``[row, col]`` arrays with
  row 0 the TOP; texel (col, row) of a W×H image has its centre at uv = ((col + 0.5)/W,
  1 − (row + 0.5)/H), i.e. continuous texel coordinates x = u·W − 0.5, y = (1 − v)·H − 0.5.
  ``wrap`` ≠ 0 repeats a texture, 0 clamps to the edge texels.
* **uvz** (height-field modes): (u, v, z) with u, v in UV units and z in world units along the
  base surface's unit normal; a world vector d maps to (a, b, c) with a·Pu + b·Pv + c·N = d,
  Pu = ∂P/∂u, Pv = ∂P/∂v in world units per UV unit (`world_to_uvz`). A height map h ∈ [0, 1]
  displaces the base surface to z_s = scale·(h − mid_level) (scale in world units).
* **pixels**: film point (px, py) in pixel units, row 0 at the top, pixel (x, y) spanning
  [x, x + 1] × [y, y + 1] (its centre is (x + 0.5, y + 0.5)).
* **barycentrics** (b0, b1): Warp's convention, weights of corners 0 and 1 (corner 2 gets
  1 − b0 − b1), as ``wp.mesh_query_ray`` returns them in ``u``, ``v``.

Colours are linear. Angles are radians. All device code is float32.

Reference
---------

Tangent frames — `warpbump.kernels.frames`. Source: Mikkelsen 2008, "Simulation of Wrinkled
Surfaces Revisited" (MSc thesis, Univ. Copenhagen) and its reference implementation
``mikktspace.h``; bitangent sign as in glTF 2.0 (``bitangent = cross(normal, tangent.xyz) ·
tangent.w``).

``interpolate_frame(n0: vec3, n1: vec3, n2: vec3, t0: vec4, t1: vec4, t2: vec4, b0: float,
  b1: float) -> mat33``
    Per-pixel MikkTSpace frame inside a triangle: rows T, B, N with T, N the UNnormalised
    barycentric interpolations of the corner tangents (xyz, world) and normals (unit, world) and
    B = w·cross(N, T), w = sign of the interpolated tangent.w. Don't renormalise or
    orthogonalise it: the shader/baker round trip relies on these exact vectors.
``tangent_to_world(frame: mat33, n_ts: vec3) -> vec3``
    Tangent-space normal → unit world normal, normalize(x·T + y·B + z·N) (the mikktspace.h
    pixel-shader form); zero vector for a zero sum.
``world_to_tangent(frame: mat33, n_ws: vec3) -> vec3``
    World normal → unit tangent-space normal: the exact inverse of `tangent_to_world` (the
    baker side of mikktspace.h: rows cross(B, N), cross(N, T), cross(T, B), sign-corrected for
    mirrored frames).

Normal encoding — `warpbump.kernels.encoding` (host twins in `warpbump.encoding`). The usual
linear [0, 1] encoding of normal maps; OpenGL (+y up) vs DirectX (+y down) green.

``encode_normal(n: vec3) -> vec3``
    Unit normal → linear colour rgb = n·0.5 + 0.5 ∈ [0, 1]³.
``decode_normal(rgb: vec3) -> vec3``
    Linear colour → unit normal normalize(2·rgb − 1); (0, 0, 1) when that is (almost) zero.
``flip_green(rgb: vec3) -> vec3``
    OpenGL ↔ DirectX encoded colour (g → 1 − g).

Texture sampling — `warpbump.kernels.sampling`. Software filtering of plain arrays, identical on
CPU and CUDA. Texel-centre convention and LOD formula as in the OpenGL 4.6 / Vulkan
specifications (§8.14 "Texture Minification", isotropic ρ = max footprint axis); mip chains
from `warpbump.shading.textures.build_mip_texture` (box/area-average filter). Normal variance: Toksvig
2005, "Mipmapping Normal Maps" (JGT 10(3)); von Mises–Fisher roughness: Neubelt & Pettineo 2013,
"Crafting a Next-Gen Material Pipeline for The Order: 1886" (after Han et al. 2007).

``wrap_or_clamp(i: int, n: int, wrap: int) -> int``
    Index i into [0, n): modulo (wrap ≠ 0) or clamped to the edge.
``uv_to_texel(uv: vec2, width: int, height: int) -> vec2``
    UV → continuous texel coordinates (x = column, y = row, centres at integers).
``sample_bilinear(image: array2d(float), uv: vec2, wrap: int) -> float``
    Bilinear value of a one-channel image at uv (UV units).
``sample_nearest(image: array2d(float), uv: vec2, wrap: int) -> float``
    Value of the texel containing uv.
``sample_bilinear_vec3(image: array2d(vec3), uv: vec2, wrap: int) -> vec3``
    Bilinear value of a three-channel image (e.g. a decoded normal map) at uv; not renormalised.
``MipTexture`` (struct)
    A whole mip chain in one flat vec4 array: ``data``, ``offsets``, ``widths``, ``heights``,
    ``levels``, ``wrap``. Fill with ``build_mip_texture(image, wrap=..., normal_map=...).struct``.
``texel_fetch(tex: MipTexture, level: int, col: int, row: int) -> vec4``
    One texel of one level, no filtering (level clamped, col/row wrapped or clamped).
``sample_level(tex: MipTexture, uv: vec2, level: int) -> vec4``
    Bilinear sample of one mip level (same reconstruction as `sample_bilinear`).
``sample_trilinear(tex: MipTexture, uv: vec2, lod: float) -> vec4``
    Trilinear sample; lod (in log2 level-0 texels) clamped to [0, levels − 1]; lod ≤ 0 is
    exactly ``sample_level(tex, uv, 0)``.
``lod_from_footprint(duv_dx: vec2, duv_dy: vec2, width: int, height: int) -> float``
    Isotropic LOD 0.5·log2(max(|duv_dx·(W, H)|², |duv_dy·(W, H)|²)) of a pixel footprint
    (UV change per pixel along screen x and y; W, H of level 0). Raw value, may be negative.
``sample_grad(tex: MipTexture, uv: vec2, duv_dx: vec2, duv_dy: vec2) -> vec4``
    ``tex2Dgrad``: `sample_trilinear` at `lod_from_footprint` of the footprint.
``toksvig_exponent(n_avg: vec3, exponent: float) -> float``
    Toksvig 2005: Blinn-Phong exponent s' = f·s, f = a/(a + s·(1 − a)), a = |n_avg| of a
    filtered (not renormalised) normal; shade with normalize(n_avg).
``vmf_roughness(n_avg: vec3, roughness: float) -> float``
    GGX/Beckmann roughness widened by the vMF fit κ = (3r − r³)/(1 − r²), r = |n_avg|:
    sqrt(roughness² + 1/κ), capped at max(1, roughness).

Height-field modes — `warpbump.kernels.heightmodes` (every function in uvz space; searches
return a `HeightHit`; a ray with ray.z > −1e-8 never hits). ``view``/``light``/``ray`` are the
uvz images (`world_to_uvz`) of UNIT world vectors: to the eye, to the light, and the camera ray
direction (going into the surface, z < 0).

``HeightField`` (struct)
    ``height`` (array2d(float), h ∈ [0, 1], row 0 top), ``scale`` (world units, ≥ 0),
    ``mid_level`` (the h of the base surface: 1 carves in like POM, 0 raises, 0.5 matches a
    bake), ``wrap``; optionally a maximum mip-map (``max_mip``, ``max_offsets``,
    ``max_levels``; 0 levels = none): fill them with
    ``warpbump.shading.textures.build_max_mip(hf.height, wrap=...).attach(hf)``. With it the bilinear
    ray cast and the shadow marches skip empty space (Tevs, Ihrke & Seidel 2008, "Maximum Mipmaps
    for Fast, Accurate, and Scalable Dynamic Height Field Rendering", I3D 2008) and return the
    same results.
``HeightHit`` (struct)
    ``found`` (0/1), ``uv`` (hit UV, unwrapped), ``z`` (world units, on the ray), ``t`` (ray
    parameter: uv = uv0 + t·ray.xy, z = t·ray.z), ``steps`` (height samples or texel cells).
``world_to_uvz(pu: vec3, pv: vec3, n: vec3, d: vec3) -> vec3``
    World vector d → (a, b, c) with a·pu + b·pv + c·n = d (Cramer's rule); pu, pv = ∂P/∂u,
    ∂P/∂v (world units per UV unit), n the unit normal. Degenerate frames give (0, 0, d·n).
``shell_bounds(hf: HeightField) -> vec2``
    (z_bot, z_top) = (−scale·mid_level, scale·(1 − mid_level)), world units.
``surface_z(hf: HeightField, uv: vec2, linear: int) -> float``
    z_s(uv) = scale·(h(uv) − mid_level), h bilinear (linear ≠ 0) or nearest texel; world units.
``parallax_uv(hf: HeightField, uv0: vec2, view: vec3) -> vec2``
    Parallax mapping, Kaneko et al. 2001, "Detailed Shape Representation with Parallax
    Mapping" (ICAT 2001): uv0 + z_s(uv0)·view.xy/view.z.
``parallax_limited_uv(hf: HeightField, uv0: vec2, view: vec3) -> vec2``
    Offset limiting, Welsh 2004, "Parallax Mapping with Offset Limiting" (Infiscape tech.
    report): uv0 + z_s(uv0)·view.xy.
``layer_count(ray: vec3, n_min: int, n_max: int) -> int``
    Angle-dependent layers round(mix(n_max, n_min, |ray.z|)) ≥ 1 of the searches below.
``steep_parallax_search(hf: HeightField, uv0: vec2, ray: vec3, n_min: int, n_max: int) -> HeightHit``
    Steep parallax, McGuire & McGuire 2005, "Steep Parallax Mapping" (I3D 2005 poster):
    `layer_count` equal z-steps through the shell; the first sample at or below the surface.
``pom_search(hf: HeightField, uv0: vec2, ray: vec3, n_min: int, n_max: int) -> HeightHit``
    Parallax occlusion mapping, Tatarchuk 2006, "Dynamic Parallax Occlusion Mapping with
    Approximate Soft Shadows" (I3D 2006): the steep-parallax march plus the secant between the
    last two samples.
``relief_search(hf: HeightField, uv0: vec2, ray: vec3, n_linear: int, n_binary: int) -> HeightHit``
    Relief mapping, Policarpo, Oliveira & Comba 2005, "Real-Time Relief Mapping on Arbitrary
    Polygonal Surfaces" (I3D 2005): n_linear linear steps, then n_binary bisections.
``raycast_step_count(hf: HeightField, ray: vec3, max_steps: int) -> int``
    Steps of `raycast_search` (linear = 1): 2 samples per texel crossed, in [1, max_steps].
``raycast_search(hf: HeightField, uv0: vec2, ray: vec3, linear: int, max_steps: int) -> HeightHit``
    Displacement by ray casting: linear = 1, texel-matched linear march + secant on bilinear
    heights (samples the max mip proves empty are skipped; ``steps`` then counts samples read
    plus max-mip cells visited); linear = 0, exact DDA through the nearest-texel columns
    (Amanatides & Woo 1987, "A Fast Voxel Traversal Algorithm for Ray Tracing").
``shadow_hard(hf: HeightField, hit_uv: vec2, hit_z: float, light: vec3, steps: int, linear: int) -> float``
    Hard self-shadow (1 lit, 0 shadowed) by marching ``steps`` samples from the hit (uv, z in
    world units) towards the light to the shell top (Policarpo et al. 2005; Tatarchuk 2006);
    bias SHADOW_BIAS·scale (``uvz.SHADOW_BIAS`` = 1e-3). The max mip, if any, skips
    samples it proves lit.
``shadow_soft(hf: HeightField, hit_uv: vec2, hit_z: float, light: vec3, steps: int,
  softness: float, linear: int) -> float``
    Soft self-shadow ∈ [0, 1] from the largest distance-weighted occluder height above the
    light ray (Tatarchuk 2006's approximate soft shadows); the max mip, if any, skips samples
    below the light ray.
``horizon_angle(horizon: array3d(float), uv: vec2, light: vec3, wrap: int) -> float``
    Horizon elevation (radians) towards the light's azimuth (texel space), hat-blended between
    the map's K azimuths 2πk/K and bilinear in uv (Sloan & Cohen 2000).
``horizon_visibility(horizon: array3d(float), uv: vec2, light: vec3, hf_wrap: int,
  soft_width: float, signed_map: int) -> float``
    Horizon-map shadow ∈ [0, 1]: asin(light.z) against `horizon_angle`, hard (soft_width ≤ 0)
    or a smoothstep of ±soft_width radians; signed_map = 0 darkens every light at or below the
    tangent plane, 1 compares it with the (signed) horizon too. Max 1988, "Horizon Mapping:
    Shadows for Bump-Mapped Surfaces" (The Visual Computer 4); Sloan & Cohen 2000, "Interactive
    Horizon Mapping" (EGWR 2000). The map comes from `warpbump.baking.horizon.horizon_map`
    (unsigned) or `mesh_horizon_map` (signed, measured on a low mesh).

On the low mesh — `warpbump.kernels.onmesh` (the ``mesh`` base: world-space rays whose every
sample is taken back to surface coordinates through the low mesh's BVH; shell maps, Porumbescu
et al. 2005, "Shell Maps" (SIGGRAPH 2005), with the low mesh as the inner shell).

``shell_point(surf: Surface, x: vec3, max_dist: float) -> ShellPoint``
    Surface coordinates of world point x: face, barycentrics, uv, height d and normal n̂ with
    x = P(b) + d·n̂(b) (the bake's height convention), from the closest point within max_dist,
    walking to the face x projects into along n̂; found = 0 (and d = max_dist) when no face is
    that close.
``shell_point_near(surf: Surface, x: vec3, max_dist: float, hint: int) -> ShellPoint``
    The same from a face near x (the previous sample's): a walk over neighbouring faces, the
    BVH only where the walk does not settle.
``mesh_search(surf: Surface, hf: HeightField, p: vec3, dir: vec3, ray_uvz: vec3, uv0: vec2,
  n: int, refine: int, n_binary: int) -> MeshHit``
    First crossing of p + t·dir with the displaced surface, sampled at the tangent-plane
    march's ray parameters (refine 0 steep, 1 secant, 2 bisections).
``mesh_steep_parallax(surf: Surface, hf: HeightField, p: vec3, dir: vec3, ray_uvz: vec3, uv0: vec2,
  n_min: int, n_max: int) -> MeshHit``
``mesh_pom(surf: Surface, hf: HeightField, p: vec3, dir: vec3, ray_uvz: vec3, uv0: vec2,
  n_min: int, n_max: int) -> MeshHit``
``mesh_relief(surf: Surface, hf: HeightField, p: vec3, dir: vec3, ray_uvz: vec3, uv0: vec2,
  n_linear: int, n_binary: int) -> MeshHit``
    The searches of the same names on the mesh (`mesh_search` with their step counts).
``smooth_offset(surf: Surface, f: int, p0: vec3, p1: vec3, p2: vec3, b: vec3, n: vec3) -> float``
    Height φ(b) of the smooth base (Phong tessellation, Boubekeur & Alexa 2008, "Phong
    Tessellation" (SIGGRAPH Asia 2008), shape factor ½) above face f at barycentrics b along n.
``mesh_raycast_step_count(surf: Surface, hf: HeightField, ray_uvz: vec3, max_steps: int) -> int``
    `raycast_step_count` for `mesh_search`'s march (the shell widened by the base's reach).
``ShellPoint`` (struct)
    ``found``, ``face``, ``bary`` (b0, b1, b2), ``uv``, ``d`` (height over the face, world
    units), ``normal``, ``offset`` (the base's height over the face there: the height over the
    base is d − offset).
``MeshHit`` (struct)
    Like ``HeightHit`` (``found``, ``uv``, ``z`` over the base, ``t``, ``steps``) plus the
    world ``point`` and the low ``face``, ``bary``, ``normal`` and base ``offset`` under it.
``mesh_shadow(surf: Surface, hf: HeightField, start: vec3, to_light: vec3, light_uvz_z: float,
  hit_z: float, steps: int, softness: float, soft: int) -> float``
    Hard (soft = 0) or soft self-shadow along a world light ray, marched even where the light
    lies below the tangent plane.

Height → normal — `warpbump.kernels.heightfield` and `warpbump.kernels.horizon`.

``height_slope(height: array2d(float), col: int, row: int, dx: float, dy: float, wrap: int) -> vec2``
    Central-difference gradient (∂h/∂u, ∂h/∂v) at a texel (+v towards row 0; one-sided at
    clamped edges), in height units per unit of dx, dy (the texel sizes).
``height_gradient_normal(height: array2d(float), col: int, row: int, dx: float, dy: float,
  strength: float, wrap: int) -> vec3``
    Unit tangent-space (OpenGL) normal normalize(−strength·∂h/∂u, −strength·∂h/∂v, 1).
``height_at(height: array2d(float), fx: float, fy: float, wrap: int) -> float``
    Bilinear height at continuous texel coordinates (centres at integers, rows down).

Camera — `warpbump.kernels.camera`. A pinhole (or orthographic) look-at camera; see
CONVENTIONS.md for the ray formula.

``CameraParams`` (struct)
    ``eye``, ``forward``, ``right``, ``up`` (world, unit), ``tan_half_fov``,
    ``ortho_half_height`` (world units), ``orthographic``, ``width``, ``height`` (pixels).
    Fill with `warpbump.shading.renderer.camera_params(Camera(...))`.
``camera_ray(cam: CameraParams, px: float, py: float) -> Ray``
    Primary ray through film point (px, py) (pixel units, row 0 top): a struct with
    ``origin`` (world) and unit ``direction``.
``plane_hit(origin: vec3, direction: vec3, p: vec3, n: vec3) -> vec3``
    Where a ray meets the plane through p with normal n (the origin if parallel); for ray
    differentials.

Shading — `warpbump.kernels.shade` (the built-in renderer's own pieces). Blinn 1977, "Models of
Light Reflection for Computer Synthesized Pictures" (SIGGRAPH 1977).

``blinn_phong(n: vec3, to_eye: vec3, to_light: vec3, visibility: float, light_color: vec3,
  albedo: vec3, specular: float, shininess: float) -> vec3``
    One light's diffuse + specular, light_color ⊙ (albedo·(n·l) + specular·max(n·h, 0)^shininess)
    · visibility, h = normalize(to_eye + to_light); zero when n·l ≤ 0 or visibility ≤ 0. Unit
    world vectors; ambient is the caller's (the renderer adds albedo ⊙ ambient).
``Light`` (struct)
    ``kind`` (0 directional: ``vector`` = unit direction TO the light; 1 point: ``vector`` =
    position, world units), ``color`` (linear). Fill with `warpbump.shading.renderer.Light(...).struct()`.
``Surface`` (struct)
    A mesh for shading: ``mesh`` (``wp.Mesh.id``), per-corner (index 3·face + k) ``uvs``,
    ``normals`` (unit, world), ``tangents`` (MikkTSpace xyz + sign), per-face ``face_pu``,
    ``face_pv`` (∂P/∂u, ∂P/∂v, world units per UV unit) and ``neighbors`` (the face across the
    edge opposite each corner, −1 on a boundary), ``smooth_base`` (1: the height fields given
    with it are measured from the smooth base, `smooth_offset`) and ``base_reach`` (a bound on
    |φ|). `warpbump.geometry.surface.DeviceSurface` fills it.

Baking — `warpbump.kernels.bake`.

``RayHit`` (struct)
    ``found``, ``rays`` (queries spent), ``t`` (distance, or signed distance along the normal
    for `search_along_normal`), ``face``, ``u``, ``v`` (Warp barycentrics).
``closest_accepted_hit(mesh: uint64, origin: vec3, direction: vec3, max_t: float, ref_normal: vec3,
  reject_back: int) -> RayHit``
    Closest hit along a unit direction within [0, max_t) (world units), optionally skipping
    faces that face away from ref_normal.
``search_along_normal(mesh: uint64, p: vec3, n: vec3, front: float, rear: float, policy: int,
  reject_back: int) -> RayHit``
    The baker's high-mesh search around p along unit n within [−rear, +front] (world units);
    policy 0 nearest hit, 1 outermost (first hit from p + front·n inwards).
``perpendicular(n: vec3) -> vec3``
    A unit vector ⊥ unit n: Duff et al. 2017, "Building an Orthonormal Basis, Revisited"
    (JCGT 6(1)).

Not re-exported: the kernels themselves (``shade_kernel``, ``bake_texels_kernel``, …, launched by
the host modules), private helpers (leading underscore), the UV-rasterisation and intersection
internals (`warpbump.kernels.raster`, `warpbump.kernels.intersect`), and ``camera.Ray``,
``shade.ShadeParams``, ``shade.light_direction`` and ``shade.uvz_to_world`` (no docstrings in
their modules yet; import them from there if needed: ``light_direction(light, p)`` is
normalize(vector) for a directional light, normalize(vector − p) for a point light, and
``uvz_to_world(pu, pv, n, d)`` = pu·d.x + pv·d.y + n·d.z).
"""

from .bake import RayHit, closest_accepted_hit, perpendicular, search_along_normal
from .camera import CameraParams, camera_ray, plane_hit
from .encoding import decode_normal, encode_normal, flip_green
from .frames import interpolate_frame, tangent_to_world, world_to_tangent
from .heightfield import height_gradient_normal, height_slope
from .heightmodes import (
    parallax_limited_uv,
    parallax_uv,
    pom_search,
    raycast_search,
    raycast_step_count,
    relief_search,
    steep_parallax_search,
)
from .horizon import height_at
from .onmesh import (
    MeshHit,
    ShellPoint,
    Surface,
    mesh_pom,
    mesh_raycast_step_count,
    mesh_relief,
    mesh_search,
    mesh_shadow,
    mesh_steep_parallax,
    shell_point,
    shell_point_near,
    smooth_offset,
)
from .sampling import (
    MipTexture,
    lod_from_footprint,
    sample_bilinear,
    sample_bilinear_vec3,
    sample_grad,
    sample_level,
    sample_nearest,
    sample_trilinear,
    texel_fetch,
    toksvig_exponent,
    uv_to_texel,
    vmf_roughness,
    wrap_or_clamp,
)
from .shade import Light, blinn_phong
from .shadows import horizon_angle, horizon_visibility, shadow_hard, shadow_soft
from .uvz import HeightField, HeightHit, layer_count, shell_bounds, surface_z, world_to_uvz

__all__ = [
    "CameraParams",
    "HeightField",
    "HeightHit",
    "Light",
    "MeshHit",
    "MipTexture",
    "RayHit",
    "ShellPoint",
    "Surface",
    "blinn_phong",
    "camera_ray",
    "closest_accepted_hit",
    "decode_normal",
    "encode_normal",
    "flip_green",
    "height_at",
    "height_gradient_normal",
    "height_slope",
    "horizon_angle",
    "horizon_visibility",
    "interpolate_frame",
    "layer_count",
    "lod_from_footprint",
    "mesh_pom",
    "mesh_raycast_step_count",
    "mesh_relief",
    "mesh_search",
    "mesh_shadow",
    "mesh_steep_parallax",
    "parallax_limited_uv",
    "parallax_uv",
    "perpendicular",
    "plane_hit",
    "pom_search",
    "raycast_search",
    "raycast_step_count",
    "relief_search",
    "sample_bilinear",
    "sample_bilinear_vec3",
    "sample_grad",
    "sample_level",
    "sample_nearest",
    "sample_trilinear",
    "search_along_normal",
    "shadow_hard",
    "shadow_soft",
    "shell_bounds",
    "shell_point",
    "shell_point_near",
    "smooth_offset",
    "steep_parallax_search",
    "surface_z",
    "tangent_to_world",
    "texel_fetch",
    "toksvig_exponent",
    "uv_to_texel",
    "vmf_roughness",
    "world_to_tangent",
    "world_to_uvz",
    "wrap_or_clamp",
]
