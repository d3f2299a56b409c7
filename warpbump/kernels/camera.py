"""Camera rays (device code only).

Camera space: a right-handed look-at basis — `forward` from the eye to the target, `right` =
forward × up, `up` = right × forward. Image row 0 is the top; pixel (x, y) spans
[x, x + 1] × [y, y + 1] in pixel units and sub-sample (i, j) of an n×n grid sits at
(x + (i + 0.5)/n, y + (j + 0.5)/n), the convention of texel sub-samples.

Perspective: the ray through film point (px, py) has direction
normalize(forward + sx·tan(fov/2)·aspect·right + sy·tan(fov/2)·up) with sx = 2px/W − 1,
sy = 1 − 2py/H. Orthographic: all rays are parallel to `forward`, their origins spread over a
film of height `ortho_height` (world units) centred on the eye.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.struct
class CameraParams:
    """What a kernel needs to generate camera rays (filled by `warpbump.shading.renderer.Camera`)."""

    eye: wp.vec3
    forward: wp.vec3
    right: wp.vec3
    up: wp.vec3
    tan_half_fov: float  # perspective: tan(vertical fov / 2)
    ortho_half_height: float  # orthographic: half the film height, world units
    orthographic: int
    width: int
    height: int


@wp.struct
class Ray:
    """A ray: world-space origin and unit direction."""

    origin: wp.vec3
    direction: wp.vec3  # unit


@wp.func
def camera_ray(cam: CameraParams, px: float, py: float) -> Ray:
    """The primary ray through film point (px, py) in pixel units (row 0 at the top)."""
    aspect = float(cam.width) / float(cam.height)
    sx = 2.0 * px / float(cam.width) - 1.0
    sy = 1.0 - 2.0 * py / float(cam.height)
    r = Ray()
    if cam.orthographic != 0:
        r.origin = (
            cam.eye
            + cam.right * (sx * cam.ortho_half_height * aspect)
            + cam.up * (sy * cam.ortho_half_height)
        )
        r.direction = cam.forward
    else:
        r.origin = cam.eye
        r.direction = wp.normalize(
            cam.forward + cam.right * (sx * cam.tan_half_fov * aspect) + cam.up * (sy * cam.tan_half_fov)
        )
    return r


@wp.func
def plane_hit(origin: wp.vec3, direction: wp.vec3, p: wp.vec3, n: wp.vec3) -> wp.vec3:
    """Where a ray meets the plane through p with normal n (the ray's origin if parallel):
    used for ray differentials (neighbouring pixels' rays against the tangent plane)."""
    denom = wp.dot(direction, n)
    if wp.abs(denom) < 1.0e-12:
        return origin
    return origin + direction * (wp.dot(p - origin, n) / denom)
