"""The maximum mip-map traversals (device code only): where a ray is above the bound of a
quadtree cell, its samples are skipped, with the same results (`kernels.heightmodes`,
`kernels.shadows`). The quadtree is built by `max_mip_base_kernel` / `max_mip_reduce_kernel`
(launched by `warpbump.shading.textures.build_max_mip`).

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

from .sampling import uv_to_texel, wrap_or_clamp
from .uvz import (
    SHADOW_BIAS,
    Bracket,
    HeightField,
    march_d,
    march_t,
    march_uv,
    shadow_t_exit,
    shell_bounds,
    surface_z,
)

wp.set_module_options({"enable_backward": False})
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
def linear_march_max(hf: HeightField, uv0: wp.vec2, ray: wp.vec3, n: int) -> Bracket:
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
        t = march_t(t0, t1, dt, nn, i)
        cell = _max_cell(hf, uv_to_texel(march_uv(uv0, ray, t), cols, rows), level)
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
            tm = march_t(t0, t1, dt, nn, m)
            p = uv_to_texel(march_uv(uv0, ray, tm), cols, rows)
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
                    t_lo = march_t(t0, t1, dt, nn, m - 1)
                    d_lo = march_d(hf, uv0, ray, t_lo, 1)
                    steps += 1
                break
            last = m
            t_last = tm
            d_last = d
        if found != 0:
            break
        i = j + 1
    br = Bracket()
    br.found = found
    br.index = index
    br.t_lo = t_lo
    br.t_hi = t_hi
    br.d_lo = d_lo
    br.d_hi = d_hi
    br.steps = steps
    return br


@wp.func
def shadow_march_max(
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
    traversal of `linear_march_max`, from the hit's cell at MAX_MIP_READ_LEVEL). A skipped
    sample can neither shadow (z_ray > z_s) nor raise the soft term (z_s − z_ray < 0 ≤ its
    running max), so the result is the same. Soft shadows also stop once softness·max ≥ 1 (the
    visibility is 0 whatever comes next). Needs light.z > MIN_NORMAL_COMPONENT, hf.scale > 0
    for soft = 1, and hf.max_levels ≥ 1."""
    n = steps + 1
    dt = shadow_t_exit(hf, hit_z, light) / float(n)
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
