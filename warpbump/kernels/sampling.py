"""Texture sampling on plain Warp arrays (device code only).

warpbump samples its own arrays instead of `wp.Texture2D`: results are then identical on CPU
and CUDA (hardware filtering uses 9-bit weights) and any channel count works.

Conventions (shared with `warpbump.geometry.atlas` and CONVENTIONS.md):

* An image array is indexed ``[row, col]`` with row 0 the TOP of the texture.
* UV (0, 0) is the bottom-left, v up. Texel (col, row) of a W×H image has its centre at
  uv = ((col + 0.5)/W, 1 − (row + 0.5)/H), so continuous texel coordinates are
  ``x = u·W − 0.5`` (columns) and ``y = (1 − v)·H − 0.5`` (rows), centres at integers.
* Address modes: ``wrap != 0`` repeats the texture (tiling), else coordinates clamp to the edge.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def wrap_or_clamp(i: int, n: int, wrap: int) -> int:
    """Index i into [0, n): modulo when wrap != 0, else clamped to the edge."""
    if i >= 0 and i < n:
        return i  # the common case: no integer division (one per tap and axis otherwise)
    if wrap != 0:
        r = i % n  # C remainder: has the sign of i
        if r < 0:
            r += n
        return r
    return wp.clamp(i, 0, n - 1)


@wp.func
def uv_to_texel(uv: wp.vec2, width: int, height: int) -> wp.vec2:
    """Continuous texel coordinates (x = column, y = row; centres at integers) of a UV."""
    return wp.vec2(uv[0] * float(width) - 0.5, (1.0 - uv[1]) * float(height) - 0.5)


@wp.struct
class BilinearTaps:
    """The four texels around a point and its weights: rows y0, y1, columns x0, x1 (already
    wrapped or clamped), fractions tx (along columns) and ty (along rows)."""

    x0: int
    x1: int
    y0: int
    y1: int
    tx: float
    ty: float


@wp.func
def bilinear_taps_at(px: float, py: float, cols: int, rows: int, wrap: int) -> BilinearTaps:
    """Bilinear taps at continuous texel coordinates (px column, py row; centres at integers)."""
    x0f = wp.floor(px)
    y0f = wp.floor(py)
    taps = BilinearTaps()
    taps.tx = px - x0f
    taps.ty = py - y0f
    taps.x0 = wrap_or_clamp(int(x0f), cols, wrap)
    taps.x1 = wrap_or_clamp(int(x0f) + 1, cols, wrap)
    taps.y0 = wrap_or_clamp(int(y0f), rows, wrap)
    taps.y1 = wrap_or_clamp(int(y0f) + 1, rows, wrap)
    return taps


@wp.func
def bilinear_taps(uv: wp.vec2, cols: int, rows: int, wrap: int) -> BilinearTaps:
    """Bilinear taps of a cols × rows image at `uv` (UV units, v up)."""
    p = uv_to_texel(uv, cols, rows)
    return bilinear_taps_at(p[0], p[1], cols, rows, wrap)


@wp.func
def sample_bilinear(image: wp.array2d(dtype=float), uv: wp.vec2, wrap: int) -> float:
    """Bilinearly filtered value of a one-channel image at `uv` (UV units, v up)."""
    t = bilinear_taps(uv, image.shape[1], image.shape[0], wrap)
    top = image[t.y0, t.x0] * (1.0 - t.tx) + image[t.y0, t.x1] * t.tx
    bottom = image[t.y1, t.x0] * (1.0 - t.tx) + image[t.y1, t.x1] * t.tx
    return top * (1.0 - t.ty) + bottom * t.ty


@wp.func
def sample_nearest(image: wp.array2d(dtype=float), uv: wp.vec2, wrap: int) -> float:
    """Value of the texel containing `uv` (piecewise-constant reconstruction)."""
    rows = image.shape[0]
    cols = image.shape[1]
    p = uv_to_texel(uv, cols, rows)
    x = wrap_or_clamp(int(wp.floor(p[0] + 0.5)), cols, wrap)
    y = wrap_or_clamp(int(wp.floor(p[1] + 0.5)), rows, wrap)
    return image[y, x]


@wp.func
def sample_bilinear_vec3(image: wp.array2d(dtype=wp.vec3), uv: wp.vec2, wrap: int) -> wp.vec3:
    """Bilinearly filtered value of a three-channel image at `uv` (UV units, v up)."""
    t = bilinear_taps(uv, image.shape[1], image.shape[0], wrap)
    top = image[t.y0, t.x0] * (1.0 - t.tx) + image[t.y0, t.x1] * t.tx
    bottom = image[t.y1, t.x0] * (1.0 - t.tx) + image[t.y1, t.x1] * t.tx
    return top * (1.0 - t.ty) + bottom * t.ty


# ---------------------------------------------------------------------------------------------
# Mip-mapped textures packed in one flat array (host side: `warpbump.shading.textures.build_mip_texture`).
#
# Level i is a widths[i] × heights[i] image stored row-major (row 0 = top) at
# data[offsets[i] : offsets[i] + widths[i]·heights[i]]; level 0 is the full-resolution image and
# the last level is 1×1. Every texel is a vec4: 1–4 channels, unused channels are 0. All levels
# cover the same UV square, so the texel-centre convention of the module docstring holds per level
# with that level's W, H.


@wp.struct
class MipTexture:
    """A whole mip chain in one flat array (build it with `warpbump.shading.textures.build_mip_texture`).

    Fields: ``data`` (all levels' texels, vec4, unused channels 0), ``offsets[i]`` (index in
    ``data`` of level i's texel (col 0, row 0)), ``widths[i]``/``heights[i]`` (level i's size),
    ``levels`` (number of levels, ≥ 1), ``wrap`` (≠ 0: repeat; 0: clamp to the edge).
    """

    data: wp.array(dtype=wp.vec4)
    offsets: wp.array(dtype=int)
    widths: wp.array(dtype=int)
    heights: wp.array(dtype=int)
    levels: int
    wrap: int


@wp.func
def texel_fetch(tex: MipTexture, level: int, col: int, row: int) -> wp.vec4:
    """Texel (col, row) of mip `level` (row 0 = top), no filtering. The level is clamped to
    [0, levels − 1]; col/row outside the level wrap or clamp according to ``tex.wrap``."""
    lv = wp.clamp(level, 0, tex.levels - 1)
    w = tex.widths[lv]
    h = tex.heights[lv]
    x = wrap_or_clamp(col, w, tex.wrap)
    y = wrap_or_clamp(row, h, tex.wrap)
    return tex.data[tex.offsets[lv] + y * w + x]


@wp.func
def sample_level(tex: MipTexture, uv: wp.vec2, level: int) -> wp.vec4:
    """Bilinearly filtered value at `uv` (UV units, v up) in one mip level (clamped to
    [0, levels − 1]); same reconstruction and addressing as `sample_bilinear`."""
    lv = wp.clamp(level, 0, tex.levels - 1)
    w = tex.widths[lv]
    h = tex.heights[lv]
    base = tex.offsets[lv]  # the level's size and offset once, not per tap (`texel_fetch`)
    p = uv_to_texel(uv, w, h)
    x0f = wp.floor(p[0])
    y0f = wp.floor(p[1])
    tx = p[0] - x0f
    ty = p[1] - y0f
    x0 = wrap_or_clamp(int(x0f), w, tex.wrap)
    x1 = wrap_or_clamp(int(x0f) + 1, w, tex.wrap)
    r0 = base + wrap_or_clamp(int(y0f), h, tex.wrap) * w
    r1 = base + wrap_or_clamp(int(y0f) + 1, h, tex.wrap) * w
    top = tex.data[r0 + x0] * (1.0 - tx) + tex.data[r0 + x1] * tx
    bottom = tex.data[r1 + x0] * (1.0 - tx) + tex.data[r1 + x1] * tx
    return top * (1.0 - ty) + bottom * ty


@wp.func
def sample_trilinear(tex: MipTexture, uv: wp.vec2, lod: float) -> wp.vec4:
    """Trilinear filtering: `sample_level` in floor(lod) and floor(lod) + 1, linearly blended by
    the fraction of `lod`. `lod` is clamped to [0, levels − 1]; lod ≤ 0 (also −inf or NaN) is
    plain bilinear filtering of level 0, lod ≥ levels − 1 bilinear filtering of the last level."""
    top = float(tex.levels - 1)
    if not (lod > 0.0):  # also catches NaN
        return sample_level(tex, uv, 0)
    if lod >= top:
        return sample_level(tex, uv, tex.levels - 1)
    l0f = wp.floor(lod)
    t = lod - l0f
    l0 = int(l0f)
    a = sample_level(tex, uv, l0)
    if t <= 0.0:
        return a
    b = sample_level(tex, uv, l0 + 1)
    return a * (1.0 - t) + b * t


@wp.func
def lod_from_footprint(duv_dx: wp.vec2, duv_dy: wp.vec2, width: int, height: int) -> float:
    """Isotropic mip level of a pixel footprint (the standard GPU formula):
    0.5·log2(max(|duv_dx·(W, H)|², |duv_dy·(W, H)|²)) = log2 of the longer footprint axis in
    level-0 texels. `duv_dx`/`duv_dy` are the UV changes from one pixel to its neighbour along
    screen x and y (e.g. from ray differentials); W, H are level 0's size. The raw value is
    returned (negative when magnified, −inf for a zero footprint): `sample_trilinear` clamps."""
    s = wp.vec2(float(width), float(height))
    ax = wp.cw_mul(duv_dx, s)
    ay = wp.cw_mul(duv_dy, s)
    m = wp.max(wp.dot(ax, ax), wp.dot(ay, ay))
    return 0.5 * wp.log2(m)


@wp.func
def sample_grad(tex: MipTexture, uv: wp.vec2, duv_dx: wp.vec2, duv_dy: wp.vec2) -> wp.vec4:
    """`tex2Dgrad`: trilinear sample at the LOD of the footprint (duv_dx, duv_dy), see
    `lod_from_footprint`."""
    lod = lod_from_footprint(duv_dx, duv_dy, tex.widths[0], tex.heights[0])
    return sample_trilinear(tex, uv, lod)


# ---------------------------------------------------------------------------------------------
# Normal-map variance from averaged (not renormalised) normals.
#
# A normal-map mip chain built with ``normal_map=True`` stores plain averages of unit normals, so
# the length |Na| ≤ 1 of a filtered normal measures how much the normals under the footprint
# disagree (|Na| = 1: all equal). Shade with normalize(Na) as the normal and widen the specular
# lobe from |Na|: Blinn-Phong → `toksvig_exponent`; GGX/Beckmann roughness → `vmf_roughness`.


@wp.func
def toksvig_exponent(n_avg: wp.vec3, exponent: float) -> float:
    """Toksvig (2005) Blinn-Phong exponent for an averaged normal: with a = |n_avg| (clamped to
    [0, 1]), f = a / (a + s·(1 − a)) and s' = f·s. |n_avg| ≥ 1 returns `exponent` unchanged;
    |n_avg| = 0 returns 0 (a uniform lobe). Use the returned s' with the renormalised normal;
    the usual energy normalisation (s' + 2)/(2π) (or (s' + 8)/(8π)) should also use s'."""
    a = wp.min(wp.length(n_avg), 1.0)
    if a >= 1.0:
        return exponent
    d = a + exponent * (1.0 - a)
    if d <= 0.0:
        return 0.0
    return a / d * exponent


@wp.func
def vmf_roughness(n_avg: wp.vec3, roughness: float) -> float:
    """Roughness widened by the normal variance of an averaged normal (Neubelt & Pettineo 2013,
    von Mises–Fisher fit): r = |n_avg|, κ = (3r − r³)/(1 − r²), roughness' = sqrt(roughness² +
    1/κ). |n_avg| ≥ 1 returns `roughness` unchanged; the result never exceeds
    max(1, roughness) (r → 0 is a fully random normal distribution). For GGX/Beckmann-style
    roughness parameters, not for a Blinn-Phong exponent (use `toksvig_exponent`)."""
    r = wp.min(wp.length(n_avg), 1.0)
    if r >= 1.0:
        return roughness
    cap = wp.max(1.0, roughness)
    kappa = (3.0 * r - r * r * r) / (1.0 - r * r)
    if kappa <= 0.0:
        return cap
    return wp.min(wp.sqrt(roughness * roughness + 1.0 / kappa), cap)


# ---------------------------------------------------------------------------------------------
# Mip generation (launched by `warpbump.shading.textures.build_mip_texture`).


@wp.func
def _box_taps(i: int, src: int, dst: int) -> wp.vec3:
    """Weights of source texels 2i, 2i + 1, 2i + 2 for destination texel i along one axis.

    The filter is the exact area average of the source over the destination texel's footprint:
    src = 2·dst (even): (½, ½, 0); src = 2·dst + 1 (odd, dst = floor(src/2)): the polyphase 3-tap
    ((dst − i), dst, (i + 1))/src; src = dst = 1: (1, 0, 0) (the axis is already 1 texel)."""
    if src == dst:
        return wp.vec3(1.0, 0.0, 0.0)
    if src == 2 * dst:
        return wp.vec3(0.5, 0.5, 0.0)
    inv = 1.0 / float(src)
    return wp.vec3(float(dst - i) * inv, float(dst) * inv, float(i + 1) * inv)


@wp.kernel
def mip_downsample_kernel(
    data: wp.array(dtype=wp.vec4),
    src_offset: int,
    src_width: int,
    src_height: int,
    dst_offset: int,
    dst_width: int,
    dst_height: int,
):
    """One box-filtered level: data[dst level] from data[src level] (launch dim = (dst_h, dst_w);
    dst_w = max(1, floor(src_w/2)), same for h)."""
    row, col = wp.tid()
    wx = _box_taps(col, src_width, dst_width)
    wy = _box_taps(row, src_height, dst_height)
    acc = wp.vec4(0.0)
    for j in range(3):
        if wy[j] != 0.0:
            sy = wp.min(2 * row + j, src_height - 1)
            line = wp.vec4(0.0)
            for i in range(3):
                if wx[i] != 0.0:
                    sx = wp.min(2 * col + i, src_width - 1)
                    line = line + data[src_offset + sy * src_width + sx] * wx[i]
            acc = acc + line * wy[j]
    data[dst_offset + row * dst_width + col] = acc
