"""Horizon maps (Max 1988; Sloan & Cohen 2000), device code only.

For each texel and each of K azimuths φ_k = 2πk/K (measured in tangent space from +u towards
+v; +v is *up* the image, i.e. towards decreasing row index), the horizon angle is the largest
elevation, above the tangent plane, at which the height field around the texel is seen:

    horizon_k = max(0, max_{j=1..2R} atan2(h(p + (j/2)·d_k) − h(p), (j/2)·s))

with d_k the unit texel step in direction φ_k (sampled every half texel, so the crest of a
bilinear bump between texel centres is not stepped over), s the world size of one texel (mesh units), h in
mesh units, and heights between texel centres read bilinearly. A light at elevation θ_L in that
direction is shadowed when θ_L < horizon.

`mesh_horizon_kernel` measures the same angles on a curved, seamed low mesh, through the mesh
itself (the ``mesh`` base of `kernels.onmesh`): from the texel's surface point
S = P + z·n̂ it walks the tangent plane of n̂ in direction φ_k, takes each sample back to the
surface point above the low mesh there (`shell_point`, then the height at its uv) and keeps the
largest elevation above that tangent plane. The base's curvature lowers the horizon (a convex
base falls away from its tangent plane: horizons may be negative, a light below the tangent
plane may still reach the point) and a walk that crosses a UV seam reads the chart on the other
side, never the padding.
"""

import warp as wp

from .onmesh import Surface, shell_point_near, smooth_offset
from .sampling import bilinear_taps_at

wp.set_module_options({"enable_backward": False})


@wp.func
def height_at(height: wp.array2d(dtype=float), fx: float, fy: float, wrap: int) -> float:
    """Bilinear height at continuous texel coordinates (fx, fy) (texel centres at integers,
    rows down), wrapping or clamping outside the image."""
    t = bilinear_taps_at(fx, fy, height.shape[1], height.shape[0], wrap)
    top = height[t.y0, t.x0] * (1.0 - t.tx) + height[t.y0, t.x1] * t.tx
    bottom = height[t.y1, t.x0] * (1.0 - t.tx) + height[t.y1, t.x1] * t.tx
    return top * (1.0 - t.ty) + bottom * t.ty


@wp.kernel
def horizon_kernel(
    height: wp.array2d(dtype=float),
    texel_size: wp.array2d(dtype=float),
    directions: int,
    max_steps: int,
    wrap: int,
    row0: int,
    out: wp.array3d(dtype=float),
):
    """dim = (rows, W, K): horizon angle in radians of texel (row0 + row, x) in direction k
    (module doc); a launch covers rows row0 … row0 + rows − 1 (the CPU launches row chunks)."""
    row, x, k = wp.tid()
    y = row0 + row
    phi = 2.0 * wp.pi * float(k) / float(directions)
    dx = wp.cos(phi)
    dy = -wp.sin(phi)  # +v is up: rows decrease
    h0 = height[y, x]
    s = texel_size[y, x]
    best = float(0.0)
    for j in range(1, 2 * max_steps + 1):
        fj = 0.5 * float(j)
        h = height_at(height, float(x) + dx * fj, float(y) + dy * fj, wrap)
        best = wp.max(best, wp.atan2(h - h0, fj * s))
    out[y, x, k] = best


@wp.kernel
def mesh_horizon_kernel(
    surf: Surface,
    height: wp.array2d(dtype=float),
    faces: wp.array2d(dtype=wp.int32),
    barys: wp.array2d(dtype=wp.vec2),
    directions: int,
    max_steps: int,
    query_distance: float,
    row0: int,
    out: wp.array3d(dtype=float),
):
    """dim = (rows, W, K): signed horizon angle in radians (−π/2 … π/2) of texel (row0 + row, x) in
    direction k on the low mesh `surf` (module doc). height: signed distances along n̂ (mesh
    units, padded) from the base `surf` measures from (with ``surf.smooth_base`` the smooth base
    of `onmesh.smooth_offset`, else the faces: the bake's height map); faces, barys: the low face
    under each texel centre and its barycentrics (b0, b1), face −1 for texels outside every chart
    (they get 0).

    Direction φ_k is the world vector Pu·cos φ/W + Pv·sin φ/H of the texel's face, projected on
    the tangent plane of n̂ and normalised; one step of it is that vector's length (one texel
    along φ in world units). Samples lie every half step up to max_steps steps, as in
    `horizon_kernel`, so on a flat base the angles are that kernel's before its clamp at 0.
    Samples with no low face within query_distance are skipped."""
    row, x, k = wp.tid()
    y = row0 + row
    f = faces[y, x]
    if f < 0:
        out[y, x, k] = 0.0
        return
    c = 3 * f
    b = barys[y, x]
    bary = wp.vec3(b[0], b[1], 1.0 - b[0] - b[1])
    q0 = wp.mesh_eval_position(surf.mesh, f, 1.0, 0.0)
    q1 = wp.mesh_eval_position(surf.mesh, f, 0.0, 1.0)
    q2 = wp.mesh_eval_position(surf.mesh, f, 0.0, 0.0)
    p0 = q0 * bary[0] + q1 * bary[1] + q2 * bary[2]
    n0 = wp.normalize(
        surf.normals[c] * bary[0] + surf.normals[c + 1] * bary[1] + surf.normals[c + 2] * bary[2]
    )
    rows = height.shape[0]
    cols = height.shape[1]
    base0 = float(0.0)  # the base's height above the face at the texel
    if surf.smooth_base != 0:
        base0 = smooth_offset(surf, f, q0, q1, q2, bary, n0)
    s0 = p0 + n0 * (height[y, x] + base0)
    phi = 2.0 * wp.pi * float(k) / float(directions)
    w = surf.face_pu[f] * (wp.cos(phi) / float(cols)) + surf.face_pv[f] * (wp.sin(phi) / float(rows))
    w = w - n0 * wp.dot(w, n0)
    step = wp.length(w)
    if step <= 0.0:
        out[y, x, k] = 0.0
        return
    w = w / step
    best = float(-0.5 * wp.pi)
    face = f  # each sample's walk starts at the previous sample's face
    for j in range(1, 2 * max_steps + 1):
        xj = p0 + w * (0.5 * float(j) * step)
        sp = shell_point_near(surf, xj, query_distance, face)
        if sp.found == 0:
            continue
        face = sp.face
        hj = height_at(height, sp.uv[0] * float(cols) - 0.5, (1.0 - sp.uv[1]) * float(rows) - 0.5, 0)
        v = xj + sp.normal * (hj + sp.offset - sp.d) - s0  # from S to the surface point over the sample
        up = wp.dot(v, n0)
        best = wp.max(best, wp.atan2(up, wp.length(v - n0 * up)))
    out[y, x, k] = best
