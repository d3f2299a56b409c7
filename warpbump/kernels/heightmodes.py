"""Height-field shading modes: parallax, steep parallax, POM, relief, ray casting, self-shadowing
and horizon-map shadows (device code only).

The shared geometric model ("uvz space")
-----------------------------------------

Every function here works in a per-pixel space whose coordinates are (u, v, z): u and v in UV
units, z in world units along the base surface's unit normal N. With the surface derivatives
Pu = ∂P/∂u, Pv = ∂P/∂v (world units per UV unit), a world vector d maps to (a, b, c) with
a·Pu + b·Pv + c·N = d (`world_to_uvz`).

* `HeightField.height` is h ∈ [0, 1], indexed ``[row, col]`` with row 0 the top of the texture
  and texel centres at uv = ((col + 0.5)/W, 1 − (row + 0.5)/H) (see `sampling`). It is read
  bilinearly (``linear`` = 1) or from the nearest texel (``linear`` = 0, a field of flat-topped
  texel columns). The texel size in UV is taken from the array shape (1/W, 1/H): there is no
  separate field that could disagree with it.
* The displaced surface is z_s(u, v) = scale·(h(u, v) − mid_level): ``scale`` ≥ 0 in world
  units, ``mid_level`` the h of the base surface (1: everything carved in, like POM; 0:
  everything raised; 0.5: bake-compatible). The shell is z ∈ [z_bot, z_top] =
  [−scale·mid_level, scale·(1 − mid_level)] (`shell_bounds`). scale = 0 is a flat surface.
* The view ray meets the base surface (z = 0) at ``uv0`` and has the uvz direction ``ray``
  (c < 0: going into the surface). It is the image of the UNIT world ray direction, so that
  |ray.z| = |cos θ| (view angle to N); the ray is p(t) = (uv0, 0) + t·ray and enters the shell
  at z_top with t = z_top/ray.z ≤ 0. Only the layer counts (`layer_count`) use the length of
  ``ray``; the intersections do not depend on it.
* ``view`` (to the eye) and ``light`` (to the light) are the uvz images of unit world vectors,
  so view.z = cos θ and light.z = sin(light elevation) when N is orthogonal to Pu and Pv.

Results of the searches are `HeightHit` values: ``found``, the hit ``uv`` (the UV to shade
with), its ``z`` (world units, on the ray), the ray parameter ``t`` (uv = uv0 + t·ray.xy,
z = t·ray.z) and ``steps``, the number of height samples (texture fetches, or texel cells for
the piecewise-constant ray cast) the search took. Hit uvs are neither wrapped nor clamped:
they may leave [0, 1] (a caller that wants silhouettes discards those, research §2.13).

A ray that does not go into the surface (ray.z > −1e-8) is never found: ``found`` = 0,
uv = uv0, z = t = 0, steps = 0.

The maximum mip-map (Tevs, Ihrke & Seidel 2008)
-----------------------------------------------

A `HeightField` may carry a quadtree of maximum heights (``max_mip``, built by
`warpbump.shading.textures.build_max_mip`). Its level 0 has one cell per bilinear patch: cell (cx, cy),
cx ∈ [0, W), cy ∈ [0, H), spans the continuous texel coordinates [cx, cx + 1] × [cy, cy + 1]
(x = u·W − 0.5 columns, y = (1 − v)·H − 0.5 rows, texel centres at integers) and holds the max
of its four corner texels (cx, cy), (cx + 1, cy), (cx, cy + 1), (cx + 1, cy + 1), wrapped or
clamped like the bilinear taps — the largest value the bilinear patch, and the nearest-texel
field, takes there. Level l has ceil(W/2^l) × ceil(H/2^l) cells, each the max of its (up to)
2×2 children, down to 1×1. A point lies in level-0 cell (wrap_or_clamp(floor(x)),
wrap_or_clamp(floor(y))) and in that cell's ancestor (≫ l) at level l; with clamp addressing
the cells on the border reach to infinity (the clamped field is constant out there).

`raycast_search` (bilinear heights) and the shadow marches use it only to leave out samples:
a run of samples is skipped where the ray is above the bound of the cell they lie in (plus
MAX_MIP_SLACK), which proves z_ray > z_s for each of them, and every other sample is read with
the same float32 operations as before. Hits and shadows are therefore the same with or without
the max mip (bit for bit on the CPU, tests/test_maxmip.py); only ``steps`` changes (with it: the
height samples read plus the max-mip cells visited).
"""

import warp as wp

from .sampling import sample_bilinear, sample_nearest, uv_to_texel, wrap_or_clamp

wp.set_module_options({"enable_backward": False})

# Hard shadow bias as a fraction of `scale`: a light-ray sample is shadowed only where the ray
# is more than SHADOW_BIAS·scale below the surface.
SHADOW_BIAS = wp.constant(1.0e-3)
# A ray or light direction whose normal component is not below/above ±this does not count as
# entering the surface / coming from above it.
MIN_NORMAL_COMPONENT = wp.constant(1.0e-8)
# Relative determinant below which world_to_uvz treats the frame as degenerate.
DEGENERATE_FRAME = wp.constant(1.0e-6)
# A max-mip bound h is raised by MAX_MIP_SLACK·(1 + |h|) (height units) before a ray is compared
# with it: float32 rounding can put a bilinear value a few ulps above its largest corner (more
# where a compiler fuses multiply-adds differently at two call sites), and a skipped sample must
# be above the surface.
MAX_MIP_SLACK = wp.constant(1.0e-5)
# With clamp addressing the border cells of the max mip reach this far (level-0 cells): infinity.
_FAR_CELL = wp.constant(1073741824)
# The max-mip traversals find a cell's samples and those above its bound from the ray's cell exit
# and bound crossing, not sample by sample. Samples within _EDGE_MARGIN texels of a cell's far side
# are left to the next cell, and within _STEP_MARGIN of a step of the bound crossing count as below
# the bound: both margins are far above the float32 rounding of those estimates, so a skipped
# sample really lies in the cell and above its bound.
_EDGE_MARGIN = wp.constant(2.0e-3)
_STEP_MARGIN = wp.constant(1.0e-3)
# The traversals start at, and read samples in, cells of this level (2^3 = 8 texels wide): on the
# brick benchmark finer cells cost more descents than the samples they save (levels 1, 2 and 3 read
# 2.8, 4.1 and 6.8 samples per ray with 7.3, 5.2 and 3.4 cells). Skipping a whole cell climbs a
# level, so a long ray over empty space still takes big steps.
MAX_MIP_READ_LEVEL = wp.constant(3)


@wp.struct
class HeightField:
    """A height map with its placement: see the module docstring. Build it on the host with
    ``hf = HeightField(); hf.height = wp.array(h, dtype=float); hf.scale = ...; hf.mid_level = ...;
    hf.wrap = 1`` (wrap = 1 tiles, 0 clamps to the edge texels), and optionally attach its maximum
    mip-map, ``warpbump.shading.textures.build_max_mip(hf.height, wrap=...).attach(hf)``: the ray cast and
    the shadows then skip empty space, with the same results. Unset, ``max_levels`` is 0 and every
    search reads every sample."""

    height: wp.array2d(dtype=float)
    scale: float
    mid_level: float
    wrap: int
    max_mip: wp.array(dtype=float)  # every level of the maximum mip-map, row-major, level 0 first
    max_offsets: wp.array(dtype=int)  # index in max_mip of level l's cell (0, 0)
    max_levels: int  # number of levels (0: no maximum mip-map)


@wp.struct
class HeightHit:
    """Result of a height-field search (module docstring)."""

    found: int
    uv: wp.vec2
    z: float
    t: float
    steps: int


@wp.struct
class _Bracket:
    """Result of a linear march: the first sample at or below the surface (t_hi, d_hi) and the
    one before it (t_lo, d_lo; equal to the first when the very first sample is a hit);
    d = z_ray − z_s."""

    found: int
    index: int
    t_lo: float
    t_hi: float
    d_lo: float
    d_hi: float
    steps: int


@wp.struct
class _MaxCell:
    """A max-mip cell around a point: ``zmax`` = scale·(bound + slack − mid_level), world units,
    at or above every height the field takes in the cell; the cell spans the level-0 cells
    x_lo..x_hi, y_lo..y_hi (floor of the texel coordinates, unwrapped: in the tiling period of
    the point it was looked up from; ±_FAR_CELL on a clamped border)."""

    zmax: float
    x_lo: int
    x_hi: int
    y_lo: int
    y_hi: int


@wp.struct
class _Patch:
    """The corner heights of the bilinear patch whose taps start at floor texel coordinates
    (x, y): h00 = (x, y), h01 = (x + 1, y), h10 = (x, y + 1), h11 = (x + 1, y + 1) (wrapped or
    clamped). Consecutive samples of a march often share a patch; this keeps its four reads."""

    x: float
    y: float
    h00: float
    h01: float
    h10: float
    h11: float


@wp.func
def world_to_uvz(pu: wp.vec3, pv: wp.vec3, n: wp.vec3, d: wp.vec3) -> wp.vec3:
    """(a, b, c) with a·pu + b·pv + c·n = d (Cramer's rule on the 3×3 frame [pu pv n]).

    ``n`` should be the unit normal (then c is in world units); it need not be orthogonal to
    pu and pv. Degenerate frames — |det| ≤ 1e-6·|pu|·|pv|·|n|, e.g. a zero or collapsed UV
    mapping — return (0, 0, d·n): no motion in UV, so every search returns (about) uv0 and the
    shading falls back to the base surface."""
    pvxn = wp.cross(pv, n)
    det = wp.dot(pu, pvxn)
    if wp.abs(det) <= DEGENERATE_FRAME * wp.length(pu) * wp.length(pv) * wp.length(n):
        return wp.vec3(0.0, 0.0, wp.dot(d, n))
    inv = 1.0 / det
    a = wp.dot(d, pvxn) * inv
    b = wp.dot(d, wp.cross(n, pu)) * inv
    c = wp.dot(d, wp.cross(pu, pv)) * inv
    return wp.vec3(a, b, c)


@wp.func
def shell_bounds(hf: HeightField) -> wp.vec2:
    """(z_bot, z_top) = (−scale·mid_level, scale·(1 − mid_level)), world units."""
    return wp.vec2(-hf.scale * hf.mid_level, hf.scale * (1.0 - hf.mid_level))


@wp.func
def surface_z(hf: HeightField, uv: wp.vec2, linear: int) -> float:
    """z_s(uv) = scale·(h(uv) − mid_level); h bilinear (linear != 0) or nearest texel."""
    h = float(0.0)
    if linear != 0:
        h = sample_bilinear(hf.height, uv, hf.wrap)
    else:
        h = sample_nearest(hf.height, uv, hf.wrap)
    return hf.scale * (h - hf.mid_level)


@wp.func
def parallax_uv(hf: HeightField, uv0: wp.vec2, view: wp.vec3) -> wp.vec2:
    """Kaneko et al. 2001: uv0 + z_s(uv0)·view.xy/view.z (z_s bilinear). view.z is clamped to
    ≥ 1e-8 (the offset explodes towards grazing angles, as the method does)."""
    vz = wp.max(view[2], MIN_NORMAL_COMPONENT)
    z = surface_z(hf, uv0, 1)
    return uv0 + wp.vec2(view[0], view[1]) * (z / vz)


@wp.func
def parallax_limited_uv(hf: HeightField, uv0: wp.vec2, view: wp.vec3) -> wp.vec2:
    """Welsh 2004, offset limiting: uv0 + z_s(uv0)·view.xy (no 1/view.z; view is a unit world
    vector in uvz, so the offset never exceeds the height times the UV-per-world scale)."""
    z = surface_z(hf, uv0, 1)
    return uv0 + wp.vec2(view[0], view[1]) * z


@wp.func
def layer_count(ray: wp.vec3, n_min: int, n_max: int) -> int:
    """Angle-dependent layer count n = round(mix(n_max, n_min, |cos θ|)), |cos θ| = min(|ray.z|, 1)
    (ray = image of a unit world direction), at least 1."""
    c = wp.min(wp.abs(ray[2]), 1.0)
    nf = float(n_max) + (float(n_min) - float(n_max)) * c
    return wp.max(int(wp.floor(nf + 0.5)), 1)


@wp.func
def _no_hit(uv0: wp.vec2) -> HeightHit:
    hit = HeightHit()
    hit.found = 0
    hit.uv = uv0
    hit.z = 0.0
    hit.t = 0.0
    hit.steps = 0
    return hit


@wp.func
def _hit_at(uv0: wp.vec2, ray: wp.vec3, t: float, found: int, steps: int) -> HeightHit:
    hit = HeightHit()
    hit.found = found
    hit.uv = uv0 + wp.vec2(ray[0], ray[1]) * t
    hit.z = t * ray[2]
    hit.t = t
    hit.steps = steps
    return hit


@wp.func
def _max_cell_axis(f: int, n: int, level: int, wrap: int) -> wp.vec3i:
    """One axis of `_max_cell`: for the point in (unwrapped) level-0 cell f of an axis of n cells,
    (its level-`level` cell index, the first and the last unwrapped level-0 cell that cell spans)."""
    c0 = wrap_or_clamp(f, n, wrap)
    c = c0 >> level
    lo = c << level
    hi = wp.min((c + 1) << level, n) - 1
    if wrap != 0:
        lo += f - c0  # back to the point's own tiling period
        hi += f - c0
    else:
        if lo == 0:
            lo = -_FAR_CELL
        if hi == n - 1:
            hi = _FAR_CELL
    return wp.vec3i(c, lo, hi)


@wp.func
def _max_cell(hf: HeightField, p: wp.vec2, level: int) -> _MaxCell:
    """The level-`level` max-mip cell containing texel coordinates p (x column, y row; the cell
    that `sample_bilinear`'s taps at p belong to). Needs hf.max_levels > level ≥ 0."""
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    ax = _max_cell_axis(int(wp.floor(p[0])), cols, level, hf.wrap)
    ay = _max_cell_axis(int(wp.floor(p[1])), rows, level, hf.wrap)
    width = ((cols - 1) >> level) + 1
    h = hf.max_mip[hf.max_offsets[level] + ay[0] * width + ax[0]]
    cell = _MaxCell()
    cell.zmax = hf.scale * (h + MAX_MIP_SLACK * (1.0 + wp.abs(h)) - hf.mid_level)
    cell.x_lo = ax[1]
    cell.x_hi = ax[2]
    cell.y_lo = ay[1]
    cell.y_hi = ay[2]
    return cell


@wp.func
def _cell_exit(cell: _MaxCell, o: wp.vec2, d: wp.vec2, inv_d: wp.vec2) -> float:
    """Ray parameter at which o + t·d (texel coordinates; inv_d = 1/d where d ≠ 0) comes within
    _EDGE_MARGIN texels of the cell's far side; 1e30 if it never does."""
    te = float(1.0e30)
    if d[0] > 0.0:
        te = (float(cell.x_hi + 1) - _EDGE_MARGIN - o[0]) * inv_d[0]
    elif d[0] < 0.0:
        te = (float(cell.x_lo) + _EDGE_MARGIN - o[0]) * inv_d[0]
    if d[1] > 0.0:
        te = wp.min(te, (float(cell.y_hi + 1) - _EDGE_MARGIN - o[1]) * inv_d[1])
    elif d[1] < 0.0:
        te = wp.min(te, (float(cell.y_lo) + _EDGE_MARGIN - o[1]) * inv_d[1])
    return te


@wp.func
def _safe_inverse(d: wp.vec2) -> wp.vec2:
    """1/d per component, 0 where d = 0 (`_cell_exit` does not read those)."""
    r = wp.vec2(0.0, 0.0)
    if d[0] != 0.0:
        r[0] = 1.0 / d[0]
    if d[1] != 0.0:
        r[1] = 1.0 / d[1]
    return r


@wp.func
def _safe_reciprocal(x: float) -> float:
    """1/x for x > 0, else 0 (a march of zero length never divides by its step)."""
    if x > 0.0:
        return 1.0 / x
    return 0.0


@wp.struct
class _TexelRay:
    """A ray's footprint on the height texture in continuous texel coordinates: o + t·d, with
    inv_d = 1/d per component (0 where d = 0), as `_cell_exit` takes it."""

    o: wp.vec2
    d: wp.vec2
    inv_d: wp.vec2


@wp.func
def _texel_ray(hf: HeightField, uv: wp.vec2, direction: wp.vec3) -> _TexelRay:
    """`_TexelRay` of the ray from UV point uv along `direction` (tangent space, u = x, v = y;
    texel rows grow as v falls)."""
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    tray = _TexelRay()
    tray.o = uv_to_texel(uv, cols, rows)
    tray.d = wp.vec2(direction[0] * float(cols), -direction[1] * float(rows))
    tray.inv_d = _safe_inverse(tray.d)
    return tray


@wp.func
def _no_patch() -> _Patch:
    """A `_Patch` that matches no texel coordinates (the cache starts empty)."""
    patch = _Patch()
    patch.x = -1.0e30
    patch.y = -1.0e30
    patch.h00 = 0.0
    patch.h01 = 0.0
    patch.h10 = 0.0
    patch.h11 = 0.0
    return patch


@wp.func
def _patch_for(hf: HeightField, p: wp.vec2, patch: _Patch) -> _Patch:
    """The patch under texel coordinates p: ``patch`` itself if it is that one, else read."""
    x0f = wp.floor(p[0])
    y0f = wp.floor(p[1])
    if x0f == patch.x and y0f == patch.y:
        return patch
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    x0 = wrap_or_clamp(int(x0f), cols, hf.wrap)
    x1 = wrap_or_clamp(int(x0f) + 1, cols, hf.wrap)
    y0 = wrap_or_clamp(int(y0f), rows, hf.wrap)
    y1 = wrap_or_clamp(int(y0f) + 1, rows, hf.wrap)
    out = _Patch()
    out.x = x0f
    out.y = y0f
    out.h00 = hf.height[y0, x0]
    out.h01 = hf.height[y0, x1]
    out.h10 = hf.height[y1, x0]
    out.h11 = hf.height[y1, x1]
    return out


@wp.func
def _patch_z(hf: HeightField, patch: _Patch, p: wp.vec2) -> float:
    """`surface_z(hf, uv, 1)` at texel coordinates p = uv_to_texel(uv) inside ``patch``: the same
    float32 operations as `sample_bilinear`, so the same value."""
    tx = p[0] - patch.x
    ty = p[1] - patch.y
    top = patch.h00 * (1.0 - tx) + patch.h01 * tx
    bottom = patch.h10 * (1.0 - tx) + patch.h11 * tx
    return hf.scale * ((top * (1.0 - ty) + bottom * ty) - hf.mid_level)


@wp.func
def _march_t(t0: float, t1: float, dt: float, n: int, i: int) -> float:
    """Ray parameter of sample i of `_linear_march` (the last one, i = n, exactly at t1)."""
    if i == n:
        return t1
    return t0 + float(i) * dt


@wp.func
def _march_uv(uv0: wp.vec2, ray: wp.vec3, t: float) -> wp.vec2:
    """UV of the view ray at ray parameter t (the one expression every march samples at)."""
    return uv0 + wp.vec2(ray[0], ray[1]) * t


@wp.func
def _march_d(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, t: float, linear: int) -> float:
    """d = z_ray − z_s at ray parameter t: > 0 above the surface."""
    return t * ray[2] - surface_z(hf, _march_uv(uv0, ray, t), linear)


@wp.func
def _linear_march_max(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n: int) -> _Bracket:
    """`_linear_march` (bilinear heights) through the maximum mip-map: the same n + 1 samples and
    the same bracket, but runs of samples that the max mip proves to be above the surface are
    never read (Tevs et al. 2008's traversal, on the march's own sample grid).

    Starting at level MAX_MIP_READ_LEVEL, for the cell holding the next sample i: j = its last
    sample, from the ray's exit; the samples still above the cell's bound — a prefix, as z falls
    along the ray — are skipped. If that empties the cell, the next cell is looked up one level
    coarser (unless it lies in the cell the traversal came down from, whose bound failed); else,
    above MAX_MIP_READ_LEVEL, one level finer, and at it the rest of the cell's samples are read,
    consecutive samples sharing a bilinear patch's four texels (`_patch_for`). ``steps`` counts
    the height samples read plus the cells visited. Needs ray.z < −MIN_NORMAL_COMPONENT and
    hf.max_levels ≥ 1."""
    zb = shell_bounds(hf)
    t0 = zb[1] / ray[2]
    t1 = zb[0] / ray[2]
    nn = wp.max(n, 1)
    dt = (t1 - t0) / float(nn)
    inv_dt = _safe_reciprocal(dt)
    inv_rz = 1.0 / ray[2]
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    tray = _texel_ray(hf, uv0, ray)
    top = hf.max_levels - 1
    read_level = wp.min(MAX_MIP_READ_LEVEL, top)
    level = read_level
    i = int(0)
    steps = int(0)
    found = int(0)
    index = int(0)
    t_lo = float(t1)
    t_hi = float(t1)
    d_lo = float(0.0)
    d_hi = float(0.0)
    last = int(-1)  # the last sample read, with its t and d (the bracket's other end, usually)
    t_last = float(0.0)
    d_last = float(0.0)
    parent_end = int(-1)  # last sample of the cell we descended from (-1: not known)
    patch = _no_patch()
    while i <= nn:
        t = _march_t(t0, t1, dt, nn, i)
        cell = _max_cell(hf, uv_to_texel(_march_uv(uv0, ray, t), cols, rows), level)
        steps += 1
        j = int(nn)  # the cell's last sample
        k = int(i - 1)  # its last sample above the bound (i − 1: none)
        if dt > 0.0:
            # clamped as floats (no int overflow) and as ints (progress even for a NaN)
            jf = (_cell_exit(cell, tray.o, tray.d, tray.inv_d) - t0) * inv_dt
            j = wp.clamp(int(wp.floor(wp.clamp(jf, float(i), float(nn)))), i, nn)
            kf = (cell.zmax * inv_rz - t0) * inv_dt - _STEP_MARGIN
            k = wp.clamp(int(wp.floor(wp.clamp(kf, float(i - 1), float(j)))), i - 1, j)
        elif t * ray[2] > cell.zmax:
            k = j  # a shell of zero thickness: every sample is at t0
        if k >= j:
            i = j + 1  # the whole cell is above its bound
            if i > parent_end:  # out of the cell we came down from: its neighbour may be empty too
                level = wp.min(level + 1, top)
                parent_end = -1
            continue
        i = k + 1
        if level > read_level:
            level -= 1
            parent_end = j
            continue
        for m in range(i, j + 1):
            tm = _march_t(t0, t1, dt, nn, m)
            p = uv_to_texel(_march_uv(uv0, ray, tm), cols, rows)
            patch = _patch_for(hf, p, patch)
            d = tm * ray[2] - _patch_z(hf, patch, p)
            steps += 1
            if d <= 0.0:
                found = 1
                index = m
                t_hi = tm
                d_hi = d
                if m == 0:
                    t_lo = tm
                    d_lo = d
                elif last == m - 1:
                    t_lo = t_last
                    d_lo = d_last
                else:  # the sample before was skipped: read it for the secant
                    t_lo = _march_t(t0, t1, dt, nn, m - 1)
                    d_lo = _march_d(hf, uv0, ray, t_lo, 1)
                    steps += 1
                break
            last = m
            t_last = tm
            d_last = d
        if found != 0:
            break
        i = j + 1
    br = _Bracket()
    br.found = found
    br.index = index
    br.t_lo = t_lo
    br.t_hi = t_hi
    br.d_lo = d_lo
    br.d_hi = d_hi
    br.steps = steps
    return br


@wp.func
def _linear_march(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n: int, linear: int) -> _Bracket:
    """n equal z-steps from z_top to z_bot (n + 1 samples, t_i = t_top + i·(t_bot − t_top)/n,
    the last exactly at t_bot), stopping at the first sample with d = z_ray − z_s ≤ 0. The
    sample at z_bot always satisfies it, so found = 1 for every ray going down (ray.z < 0)."""
    br = _Bracket()
    br.found = 0
    br.index = 0
    br.t_lo = 0.0
    br.t_hi = 0.0
    br.d_lo = 0.0
    br.d_hi = 0.0
    br.steps = 0
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return br
    zb = shell_bounds(hf)
    t0 = zb[1] / ray[2]
    t1 = zb[0] / ray[2]
    nn = wp.max(n, 1)
    dt = (t1 - t0) / float(nn)
    t_prev = float(t0)
    d_prev = float(0.0)
    t_hit = float(t1)
    d_hit = float(0.0)
    index = int(0)
    found = int(0)
    steps = int(0)
    for i in range(nn + 1):
        t = _march_t(t0, t1, dt, nn, i)
        d = _march_d(hf, uv0, ray, t, linear)
        steps += 1
        if d <= 0.0:
            found = 1
            index = i
            t_hit = t
            d_hit = d
            if i == 0:
                t_prev = t
                d_prev = d
            break
        t_prev = t
        d_prev = d
    br.found = found
    br.index = index
    br.t_lo = t_prev
    br.t_hi = t_hit
    br.d_lo = d_prev
    br.d_hi = d_hit
    br.steps = steps
    return br


@wp.func
def _secant_t(br: _Bracket) -> float:
    """Zero of the linear interpolation of d between (t_lo, d_lo > 0) and (t_hi, d_hi ≤ 0)."""
    den = br.d_lo - br.d_hi
    if br.index == 0 or den <= 0.0:
        return br.t_hi
    w = br.d_lo / den
    return br.t_lo + w * (br.t_hi - br.t_lo)


@wp.func
def steep_parallax_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_min: int, n_max: int) -> HeightHit:
    """McGuire & McGuire 2005: n = layer_count(ray, n_min, n_max) equal z-steps from z_top to
    z_bot (bilinear heights); returns the first sample at or below the surface, without
    interpolation. Its z is within one layer, (z_top − z_bot)/n, below the crossing bracketed by
    the last two samples."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    br = _linear_march(hf, uv0, ray, layer_count(ray, n_min, n_max), 1)
    return _hit_at(uv0, ray, br.t_hi, br.found, br.steps)


@wp.func
def pom_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_min: int, n_max: int) -> HeightHit:
    """Parallax occlusion mapping (Tatarchuk 2006): the steep-parallax march, then the secant —
    the zero of the linear interpolation of (z_ray − z_s) between the last two samples. Exact
    where the height along the ray is linear (a planar height field)."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    br = _linear_march(hf, uv0, ray, layer_count(ray, n_min, n_max), 1)
    return _hit_at(uv0, ray, _secant_t(br), br.found, br.steps)


@wp.func
def relief_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n_linear: int, n_binary: int) -> HeightHit:
    """Relief mapping (Policarpo et al. 2005): a linear search with n_linear equal z-steps (no
    angle dependence), then n_binary bisections of the bracket [last sample above, first sample
    at or below]. Returns the inside end of the final bracket (Policarpo's ``best_depth``), so
    its z error is ≤ (z_top − z_bot)/(n_linear·2^n_binary) when the bracket holds the first
    crossing. No bisection when the very first sample (at z_top) is already a hit."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    br = _linear_march(hf, uv0, ray, n_linear, 1)
    lo = float(br.t_lo)
    hi = float(br.t_hi)
    steps = int(br.steps)
    if br.index > 0:
        for _k in range(n_binary):
            mid = 0.5 * (lo + hi)
            d = mid * ray[2] - surface_z(hf, uv0 + wp.vec2(ray[0], ray[1]) * mid, 1)
            steps += 1
            if d <= 0.0:
                hi = mid
            else:
                lo = mid
    return _hit_at(uv0, ray, hi, br.found, steps)


# displacement_raycast samples the height field this many times per texel crossed: at two the
# chord between samples stays within a quarter of the one-texel chord's error on curved heights.
RAYCAST_STEPS_PER_TEXEL = wp.constant(2.0)


@wp.func
def raycast_step_count(hf: HeightField, ray: wp.vec3, max_steps: int) -> int:
    """Steps of `raycast_search` (linear = 1): n = ceil(k·max(|Δu|·W, |Δv|·H)) + 1 over the
    shell with k = RAYCAST_STEPS_PER_TEXEL, so that each step advances at most 1/k texel in u and
    in v; capped to [1, max_steps]."""
    zb = shell_bounds(hf)
    span = (zb[1] - zb[0]) / wp.max(-ray[2], MIN_NORMAL_COMPONENT)
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    texels = RAYCAST_STEPS_PER_TEXEL * wp.max(
        wp.abs(ray[0]) * span * float(cols), wp.abs(ray[1]) * span * float(rows)
    )
    nf = wp.min(wp.ceil(texels) + 1.0, float(max_steps))
    return wp.max(int(nf), 1)


@wp.func
def _raycast_columns(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, max_steps: int) -> HeightHit:
    """Exact intersection with the nearest-texel field: a DDA through the texel cells (cell
    (col, row) = (floor(u·W), floor((1 − v)·H)), the cells of `sample_nearest`), each a column
    with a flat top at z_c = scale·(h − mid_level). In a cell entered at t_in the ray hits the
    side wall (t_in) if it is already at or below z_c there, else the top (z_c/ray.z) if that
    comes before the cell exit. Visits at most max_steps cells; if the cap stops it first,
    found = 0 with uv/z/t at the point where it stopped."""
    zb = shell_bounds(hf)
    t0 = zb[1] / ray[2]
    t1 = zb[0] / ray[2]
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    ux0 = uv0[0] * float(cols)
    uy0 = (1.0 - uv0[1]) * float(rows)
    dux = ray[0] * float(cols)
    duy = -ray[1] * float(rows)
    ix = int(wp.floor(ux0 + t0 * dux))
    iy = int(wp.floor(uy0 + t0 * duy))
    step_x = int(0)
    step_y = int(0)
    bx = int(0)
    by = int(0)
    tx = float(1.0e30)
    ty = float(1.0e30)
    if dux > 0.0:
        step_x = 1
        bx = ix + 1
        tx = (float(bx) - ux0) / dux
    elif dux < 0.0:
        step_x = -1
        bx = ix
        tx = (float(bx) - ux0) / dux
    if duy > 0.0:
        step_y = 1
        by = iy + 1
        ty = (float(by) - uy0) / duy
    elif duy < 0.0:
        step_y = -1
        by = iy
        ty = (float(by) - uy0) / duy
    t = float(t0)
    t_hit = float(0.0)
    found = int(0)
    steps = int(0)
    for _s in range(max_steps):
        h = hf.height[wrap_or_clamp(iy, rows, hf.wrap), wrap_or_clamp(ix, cols, hf.wrap)]
        zc = hf.scale * (h - hf.mid_level)
        t_out = wp.min(wp.min(tx, ty), t1)
        steps += 1
        if t * ray[2] <= zc:
            found = 1
            t_hit = t
            break
        t_top = zc / ray[2]
        if t_top <= t_out:
            found = 1
            t_hit = t_top
            break
        t = t_out
        if t_out >= t1:
            break  # left the shell bottom: only possible for heights outside [0, 1]
        if tx <= ty:
            ix += step_x
            bx += step_x
            tx = (float(bx) - ux0) / dux
        else:
            iy += step_y
            by += step_y
            ty = (float(by) - uy0) / duy
    if found == 0:
        t_hit = t
    return _hit_at(uv0, ray, t_hit, found, steps)


@wp.func
def raycast_search(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, linear: int, max_steps: int) -> HeightHit:
    """Displacement by ray casting with the step matched to the texel size.

    linear = 1: n = raycast_step_count(hf, ray, max_steps) equal steps over the shell with
    bilinear heights; within the first step that ends at or below the surface the ray is
    intersected exactly with the linear interpolation of (z_ray − z_s) between its end points.
    With a maximum mip-map (hf.max_levels > 0) the samples it proves to be above the surface
    are skipped (`_linear_march_max`): the same hit, far fewer samples read.
    linear = 0: exact intersection with the nearest-texel columns (`_raycast_columns`, at most
    max_steps cells; found = 0 if the cap stops it). ``steps`` counts samples (linear = 1;
    plus the max-mip cells visited, if any) or cells (linear = 0)."""
    if ray[2] > -MIN_NORMAL_COMPONENT:
        return _no_hit(uv0)
    if linear != 0:
        n = raycast_step_count(hf, ray, max_steps)
        br = _Bracket()
        if hf.max_levels > 0:
            br = _linear_march_max(hf, uv0, ray, n)
        else:
            br = _linear_march(hf, uv0, ray, n, 1)
        return _hit_at(uv0, ray, _secant_t(br), br.found, br.steps)
    return _raycast_columns(hf, uv0, ray, max_steps)


@wp.func
def _shadow_t_exit(hf: HeightField, hit_z: float, light: wp.vec3) -> float:
    """Ray parameter at which hit + t·light leaves the shell top (≥ 0)."""
    zb = shell_bounds(hf)
    return wp.max(zb[1] - hit_z, 0.0) / light[2]


@wp.func
def _shadow_march_max(
    hf: HeightField,
    hit_uv: wp.vec2,
    hit_z: float,
    light: wp.vec3,
    steps: int,
    softness: float,
    linear: int,
    soft: int,
) -> float:
    """`shadow_hard` (soft = 0) or `shadow_soft` (soft = 1) through the maximum mip-map: the same
    samples t_i = i·t_exit/(steps + 1), but those the max mip proves to be above the surface —
    a suffix of each cell's samples, as z rises along the light ray — are never read (the
    traversal of `_linear_march_max`, from the hit's cell at MAX_MIP_READ_LEVEL). A skipped
    sample can neither shadow (z_ray > z_s) nor raise the soft term (z_s − z_ray < 0 ≤ its
    running max), so the result is the same. Soft shadows also stop once softness·max ≥ 1 (the
    visibility is 0 whatever comes next). Needs light.z > MIN_NORMAL_COMPONENT, hf.scale > 0
    for soft = 1, and hf.max_levels ≥ 1."""
    n = steps + 1
    dt = _shadow_t_exit(hf, hit_z, light) / float(n)
    inv_dt = _safe_reciprocal(dt)
    inv_lz = 1.0 / light[2]
    bias = SHADOW_BIAS * hf.scale
    rows = hf.height.shape[0]
    cols = hf.height.shape[1]
    lxy = wp.vec2(light[0], light[1])
    tray = _texel_ray(hf, hit_uv, light)
    top = hf.max_levels - 1
    read_level = wp.min(MAX_MIP_READ_LEVEL, top)
    level = read_level
    vis = float(1.0)
    worst = float(0.0)
    done = int(0)
    parent_end = int(-1)  # last sample of the cell we descended from (-1: not known)
    patch = _no_patch()
    i = int(1)
    while i <= steps:
        t = float(i) * dt
        cell = _max_cell(hf, uv_to_texel(hit_uv + lxy * t, cols, rows), level)
        j = int(steps)  # the cell's last sample
        k = int(steps + 1)  # its first sample above the bound (j + 1: none)
        if dt > 0.0:
            # clamped as floats (no int overflow) and as ints (progress even for a NaN)
            jf = _cell_exit(cell, tray.o, tray.d, tray.inv_d) * inv_dt
            j = wp.clamp(int(wp.floor(wp.clamp(jf, float(i), float(steps)))), i, steps)
            kf = (cell.zmax - hit_z) * inv_lz * inv_dt + _STEP_MARGIN
            k = wp.clamp(int(wp.floor(wp.clamp(kf, float(i - 1), float(j)))) + 1, i, j + 1)
        elif hit_z > cell.zmax:
            k = i  # no distance to the shell top: every sample is at the hit
        if k <= i:
            i = j + 1  # the whole cell is below the light ray
            if i > parent_end:  # out of the cell we came down from: its neighbour may be clear too
                level = wp.min(level + 1, top)
                parent_end = -1
            continue
        if level > read_level:
            level -= 1
            parent_end = j
            continue
        for m in range(i, wp.min(k, j + 1)):
            tm = float(m) * dt
            z_ray = hit_z + tm * light[2]
            uv = hit_uv + lxy * tm
            zs = float(0.0)
            if linear != 0:
                p = uv_to_texel(uv, cols, rows)
                patch = _patch_for(hf, p, patch)
                zs = _patch_z(hf, patch, p)
            else:
                zs = surface_z(hf, uv, 0)
            if soft == 0:
                if z_ray < zs - bias:
                    vis = 0.0
                    done = 1
                    break
            else:
                worst = wp.max(worst, (zs - z_ray) / hf.scale * (1.0 - float(m) / float(n)))
        if soft != 0 and worst * softness >= 1.0:
            done = 1
        if done != 0:
            break
        i = j + 1
    if soft != 0:
        vis = 1.0 - wp.clamp(worst * softness, 0.0, 1.0)
    return vis


@wp.func
def shadow_hard(
    hf: HeightField, hit_uv: wp.vec2, hit_z: float, light: wp.vec3, steps: int, linear: int
) -> float:
    """Hard self-shadowing: 1 lit, 0 shadowed. ``steps`` samples p_i = hit + t_i·light,
    t_i = i·t_exit/(steps + 1), i = 1..steps, evenly spaced in z strictly between the hit and the
    shell top (where the ray leaves the shell); shadowed if any has z_ray < z_s − SHADOW_BIAS·scale
    (heights bilinear or nearest per ``linear``). A light at or below the horizon (light.z ≤ 1e-8)
    gives 0. With a maximum mip-map the samples it proves to be lit are skipped
    (`_shadow_march_max`, same result)."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    if hf.max_levels > 0:
        return _shadow_march_max(hf, hit_uv, hit_z, light, steps, 0.0, linear, 0)
    dt = _shadow_t_exit(hf, hit_z, light) / float(steps + 1)
    bias = SHADOW_BIAS * hf.scale
    vis = float(1.0)
    for i in range(1, steps + 1):
        t = float(i) * dt
        z_ray = hit_z + t * light[2]
        if z_ray < surface_z(hf, hit_uv + wp.vec2(light[0], light[1]) * t, linear) - bias:
            vis = 0.0
            break
    return vis


@wp.func
def shadow_soft(
    hf: HeightField,
    hit_uv: wp.vec2,
    hit_z: float,
    light: wp.vec3,
    steps: int,
    softness: float,
    linear: int,
) -> float:
    """Layered soft self-shadowing, ∈ [0, 1]. With the samples of `shadow_hard` (n = steps + 1
    intervals, samples i = 1..steps):

        visibility = 1 − clamp(softness · max_i [(z_s(p_i) − z_ray_i)/scale · (1 − i/n)], 0, 1)

    i.e. how far (in units of the relief depth) the surface rises above the light ray, weighted
    so near occluders count more. 1 when nothing rises above the ray; → 0 under a tall occluder
    for softness ≳ 1–4. No bias. scale ≤ 0 gives 1; a light at or below the horizon gives 0.
    With a maximum mip-map the samples it proves to be below the light ray are skipped
    (`_shadow_march_max`, same result)."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    if hf.scale <= 0.0:
        return 1.0
    if hf.max_levels > 0:
        return _shadow_march_max(hf, hit_uv, hit_z, light, steps, softness, linear, 1)
    n = steps + 1
    dt = _shadow_t_exit(hf, hit_z, light) / float(n)
    worst = float(0.0)
    for i in range(1, steps + 1):
        t = float(i) * dt
        z_ray = hit_z + t * light[2]
        above = surface_z(hf, hit_uv + wp.vec2(light[0], light[1]) * t, linear) - z_ray
        worst = wp.max(worst, above / hf.scale * (1.0 - float(i) / float(n)))
    return 1.0 - wp.clamp(worst * softness, 0.0, 1.0)


@wp.func
def _horizon_bilinear(horizon: wp.array3d(dtype=float), uv: wp.vec2, k: int, wrap: int) -> float:
    """Channel k of an (H, W, K) map, bilinear in uv (sampling conventions)."""
    rows = horizon.shape[0]
    cols = horizon.shape[1]
    px = uv[0] * float(cols) - 0.5
    py = (1.0 - uv[1]) * float(rows) - 0.5
    x0f = wp.floor(px)
    y0f = wp.floor(py)
    tx = px - x0f
    ty = py - y0f
    x0 = wrap_or_clamp(int(x0f), cols, wrap)
    x1 = wrap_or_clamp(int(x0f) + 1, cols, wrap)
    y0 = wrap_or_clamp(int(y0f), rows, wrap)
    y1 = wrap_or_clamp(int(y0f) + 1, rows, wrap)
    top = horizon[y0, x0, k] * (1.0 - tx) + horizon[y0, x1, k] * tx
    bottom = horizon[y1, x0, k] * (1.0 - tx) + horizon[y1, x1, k] * tx
    return top * (1.0 - ty) + bottom * ty


@wp.func
def horizon_angle(horizon: wp.array3d(dtype=float), uv: wp.vec2, light: wp.vec3, wrap: int) -> float:
    """Horizon elevation H(φ_L) towards the light's azimuth. φ_L = atan2(light.y·H, light.x·W)
    ∈ [0, 2π) is measured in TEXEL space (x = columns = +u, y = +v), as the horizon map's
    azimuths φ_k = 2πk/K are; the two neighbouring azimuths are blended with hat functions that
    sum to 1 (Sloan & Cohen 2000), each channel bilinear in uv. A vertical light uses φ_L = 0."""
    rows = horizon.shape[0]
    cols = horizon.shape[1]
    dirs = horizon.shape[2]
    phi = wp.atan2(light[1] * float(rows), light[0] * float(cols))
    if phi < 0.0:
        phi += 2.0 * wp.pi
    s = phi * float(dirs) / (2.0 * wp.pi)
    sf = wp.floor(s)
    w = s - sf
    k0 = wrap_or_clamp(int(sf), dirs, 1)
    k1 = wrap_or_clamp(k0 + 1, dirs, 1)
    return (1.0 - w) * _horizon_bilinear(horizon, uv, k0, wrap) + w * _horizon_bilinear(horizon, uv, k1, wrap)


@wp.func
def horizon_visibility(
    horizon: wp.array3d(dtype=float), uv: wp.vec2, light: wp.vec3, hf_wrap: int, soft_width: float
) -> float:
    """Horizon-map shadow ∈ [0, 1] (Max 1988; Sloan & Cohen 2000). The light elevation is
    θ_L = asin(light.z) (light = unit world vector in uvz). soft_width ≤ 0: 1 if θ_L > H(φ_L)
    else 0; soft_width = w > 0: smoothstep from H − w to H + w (radians). A light at or below the
    horizon (light.z ≤ 1e-8) gives 0 in both modes.

    The map must come from `warpbump.baking.horizon.horizon_map(scale·h, texel_size_world)` with
    square world texels (|Pu|/W = |Pv|/H), so its angles are world elevations like θ_L."""
    if light[2] <= MIN_NORMAL_COMPONENT:
        return 0.0
    theta = wp.asin(wp.min(light[2], 1.0))
    h = horizon_angle(horizon, uv, light, hf_wrap)
    if soft_width <= 0.0:
        if theta > h:
            return 1.0
        return 0.0
    x = wp.clamp((theta - (h - soft_width)) / (2.0 * soft_width), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


# ---------------------------------------------------------------------------------------------
# Maximum mip-map construction (launched by `warpbump.shading.textures.build_max_mip`).


@wp.kernel
def max_mip_base_kernel(height: wp.array2d(dtype=float), wrap: int, out: wp.array(dtype=float)):
    """Level 0 of the maximum mip-map (launch dim = height.shape): cell (col, row) = the max of
    texels (col, row), (col + 1, row), (col, row + 1), (col + 1, row + 1), the neighbours wrapped
    or clamped like the bilinear taps; stored at out[row·W + col]."""
    row, col = wp.tid()
    rows = height.shape[0]
    cols = height.shape[1]
    c1 = wrap_or_clamp(col + 1, cols, wrap)
    r1 = wrap_or_clamp(row + 1, rows, wrap)
    top = wp.max(height[row, col], height[row, c1])
    bottom = wp.max(height[r1, col], height[r1, c1])
    out[row * cols + col] = wp.max(top, bottom)


@wp.kernel
def max_mip_reduce_kernel(
    data: wp.array(dtype=float),
    src_offset: int,
    src_width: int,
    src_height: int,
    dst_offset: int,
    dst_width: int,
):
    """One coarser level: cell (col, row) = the max of source cells 2col, 2col + 1 × 2row,
    2row + 1 that exist (launch dim = (dst_h, dst_w), dst = ceil(src/2) per axis)."""
    row, col = wp.tid()
    x0 = 2 * col
    y0 = 2 * row
    x1 = wp.min(x0 + 1, src_width - 1)
    y1 = wp.min(y0 + 1, src_height - 1)
    top = wp.max(data[src_offset + y0 * src_width + x0], data[src_offset + y0 * src_width + x1])
    bottom = wp.max(data[src_offset + y1 * src_width + x0], data[src_offset + y1 * src_width + x1])
    data[dst_offset + row * dst_width + col] = wp.max(top, bottom)
