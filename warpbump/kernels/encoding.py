"""Normal ↔ colour encoding as Warp device functions (the host versions are `warpbump.encoding`).

Convention: rgb = n·0.5 + 0.5, linear; tangent frame x = +u (tangent), y = +v (bitangent,
OpenGL green), z = out of the surface. DirectX maps store g = 1 − g_gl: use `flip_green`.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def encode_normal(n: wp.vec3) -> wp.vec3:
    """Unit normal n (tangent or object space) → linear colour rgb = n·0.5 + 0.5 in [0, 1]³."""
    return n * 0.5 + wp.vec3(0.5, 0.5, 0.5)


@wp.func
def decode_normal(rgb: wp.vec3) -> wp.vec3:
    """Linear colour in [0, 1]³ → unit normal normalize(2·rgb − 1).

    A colour that decodes to (almost) the zero vector returns the flat normal (0, 0, 1), so the
    result is always a unit vector.
    """
    n = rgb * 2.0 - wp.vec3(1.0, 1.0, 1.0)
    length = wp.length(n)
    if length < 1.0e-12:
        return wp.vec3(0.0, 0.0, 1.0)
    return n / length


@wp.func
def flip_green(rgb: wp.vec3) -> wp.vec3:
    """Convert an encoded colour between the OpenGL and DirectX conventions (g → 1 − g)."""
    return wp.vec3(rgb[0], 1.0 - rgb[1], rgb[2])
