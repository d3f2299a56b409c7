"""Shared enums, errors and tolerances.

Everything here is plain Python: importing it never imports Warp, NumPy-heavy modules or I/O
libraries, so the kernels package and the CLI can both depend on it.
"""

from __future__ import annotations

import enum
import numbers

import numpy as np


class WarpbumpError(Exception):
    """Base class of every error warpbump raises on purpose."""


class InputError(WarpbumpError, ValueError):
    """The user gave something warpbump cannot use: a missing or corrupt file, a bad mesh, an
    impossible setting. The CLI prints the message on one line and exits with code 2."""


class GreenConvention(str, enum.Enum):
    """Direction of the tangent-space +Y (green) axis in a normal map.

    ``GL`` (OpenGL, Blender, glTF, Unity): green points along +bitangent (towards +v).
    ``DX`` (DirectX, Unreal, Substance's default): green is flipped, g = 1 - g_gl.
    """

    GL = "gl"
    DX = "dx"


class BorderMode(str, enum.Enum):
    """How a 2-D field is read outside its edges."""

    WRAP = "wrap"
    CLAMP = "clamp"


class TangentBasis(str, enum.Enum):
    """Which tangent frame construction to use."""

    MIKKTSPACE = "mikktspace"
    """Mikkelsen's MikkTSpace (the default of Blender, Substance, xNormal, Unreal, glTF)."""
    AVERAGED_TBN = "averaged_tbn"
    """Classic per-triangle T/B from texture-coordinate gradients, summed per vertex
    (Lengyel 2001), Gram-Schmidt orthogonalised against the normal."""


# Two positions closer than this, relative to the mesh's bounding-box diagonal, are treated as
# one point when we weld for topology (never for output data).
WELD_RELATIVE_TOLERANCE = 0.0

# A triangle whose UV area is below this (in UV units squared) has no usable texture mapping.
MIN_UV_AREA = 1e-12

BVH_CONSTRUCTORS = ("sah", "median", "lbvh", "cubql")
"""Warp's BVH builders (``wp.Mesh(bvh_constructor=...)``) that warpbump accepts."""


def check_integer(value, what: str, minimum: int) -> int:
    """`value` as an int, if it is an integer (not a bool) ≥ `minimum`.

    Raises:
        InputError: naming `what`, for anything else.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{what} must be an integer, got {value!r}")
    if value < minimum:
        raise InputError(f"{what} must be ≥ {minimum}, got {value}")
    return int(value)


def check_bvh_options(constructor: str | None, leaf_size: int | None) -> None:
    """Validate a BVH builder name and leaf size (None = the default) before any Warp work.

    Raises:
        InputError: an unknown builder, or a leaf size that is not an integer ≥ 1 (≥ 0 for
            cubql, where 0 lets cuBQL choose).
    """
    if constructor is not None and constructor not in BVH_CONSTRUCTORS:
        raise InputError(f"bvh_constructor must be one of {', '.join(BVH_CONSTRUCTORS)}, got {constructor!r}")
    if leaf_size is not None and (
        isinstance(leaf_size, bool)
        or not isinstance(leaf_size, int | np.integer)
        or leaf_size < (0 if constructor == "cubql" else 1)
    ):
        raise InputError(f"bvh_leaf_size must be an integer ≥ 1 (≥ 0 for cubql), got {leaf_size!r}")


class IntersectionFlag(enum.IntFlag):
    """Per-face diagnostic bits of `warpbump.intersect` (stored as uint8)."""

    NONE = 0
    INTERSECTING = 1
    """The face's interior meets another face's interior (see `warpbump.intersect`)."""
    FLIPPED = 2
    """Inverted relative to the reference (undisplaced) face."""
    DEGENERATE = 4
    """(Relatively) zero area: no plane, skipped by the intersection test."""
    PREDICTED_FOLD = 8
    """The fold predictor says this face folds at the requested strength."""
