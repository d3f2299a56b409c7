"""Errors, every closed set of warpbump (one definition each), and shared tolerances.

Everything here is plain Python: importing it never imports Warp, NumPy-heavy modules or I/O
libraries, so the kernels, the scene parser and the CLI all take their names from here.

The closed sets users name (modes, maps, policies, ...) are ``str`` enums: their values are the
names of scene files, CLI flags and JSON outputs, and each member equals its string. Kernels
compare the ``IntEnum`` twins built from them (`ShadingModeId`, `BakePolicyId`, `ShadowKind`),
so an id is never written twice; `kernel_id` is the one translation at the Python boundary.
"""

from __future__ import annotations

import enum
import numbers
from dataclasses import dataclass

import numpy as np


class WarpbumpError(Exception):
    """Base class of every error warpbump raises on purpose."""


class InputWarning(UserWarning):
    """Something in an input that warpbump repaired or ignored (a mesh's zero normals, say): the
    CLI prints each as one ``warning:`` line."""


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

    AUTO = "auto"
    """The file's own tangents when the mesh carries them (glTF ``TANGENT``), else MikkTSpace:
    what glTF asks viewers to do, so maps follow the frame that travels with the mesh."""
    FILE = "file"
    """The file's own tangents; a mesh without them is an error."""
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
    """Per-face diagnostic bits of `warpbump.displacement.intersect` (stored as uint8)."""

    NONE = 0
    INTERSECTING = 1
    """The face's interior meets another face's interior (see `warpbump.displacement.intersect`)."""
    FLIPPED = 2
    """Inverted relative to the reference (undisplaced) face."""
    DEGENERATE = 4
    """(Relatively) zero area: no plane, skipped by the intersection test."""
    PREDICTED_FOLD = 8
    """The fold predictor says this face folds at the requested strength."""


# ---------------------------------------------------------------------- closed sets


def values(closed_set: type[enum.Enum]) -> tuple[str, ...]:
    """The values of a ``str`` enum in declaration order: the names scenes and flags accept."""
    return tuple(member.value for member in closed_set)


def _kernel_twin(name: str, closed_set: type[enum.Enum], doc: str, skip=()) -> type[enum.IntEnum]:
    """An ``IntEnum`` with `closed_set`'s member names, numbered in its order (`skip` left out),
    for device code to compare (Warp folds IntEnum members into constants)."""
    members = [m.name for m in closed_set if m not in skip]
    twin = enum.IntEnum(name, [(member, i) for i, member in enumerate(members)], module=__name__)
    twin.__doc__ = doc
    return twin


def kernel_id(twin: type[enum.IntEnum], member: enum.Enum) -> int:
    """The device id of `member` (a member of the ``str`` enum `twin` was built from).

    Raises:
        InputError: `member` has no device id (e.g. ``ShadingMode.GROUND_TRUTH``, which the
            shading kernel does not draw).
    """
    try:
        return int(twin[member.name])
    except KeyError:
        raise InputError(f"{member.value!r} has no {twin.__name__}") from None


class ShadingMode(str, enum.Enum):
    """Every mapping mode of the renderer (`MODES` says what each reads; README and the research
    notes give the sources)."""

    FLAT = "flat"
    """The low mesh's face normals: the undetailed reference."""
    SMOOTH = "smooth"
    """The low mesh's interpolated vertex normals."""
    NORMAL = "normal"
    """Tangent-space normal mapping (MikkTSpace frame per pixel)."""
    NORMAL_OBJECT = "normal_object"
    """Object-space normal mapping."""
    BUMP = "bump"
    """Bump mapping (Blinn 1978): the normal of the height field by central differences."""
    HORIZON = "horizon"
    """Normal mapping with horizon-map self-shadows (Max 1988; Sloan & Cohen 2000)."""
    PARALLAX = "parallax"
    """Parallax mapping (Kaneko et al. 2001): one UV offset along the view."""
    PARALLAX_LIMITED = "parallax_limited"
    """Parallax mapping with offset limiting (Welsh 2004)."""
    STEEP_PARALLAX = "steep_parallax"
    """Steep parallax mapping (McGuire & McGuire 2005): a linear search in height layers."""
    POM = "pom"
    """Parallax occlusion mapping (Tatarchuk 2006): the linear search plus a secant step."""
    RELIEF = "relief"
    """Relief mapping (Policarpo et al. 2005): the linear search plus a binary refinement."""
    DISPLACEMENT_RAYCAST = "displacement_raycast"
    """The view ray marched through the height field to its exact crossing, with self-shadows."""
    GROUND_TRUTH = "ground_truth"
    """The truly displaced micro-mesh, ray traced with real shadow rays (`shade.ground_truth`)."""


class MapName(str, enum.Enum):
    """The maps a bake produces (and the renderer reads); see `warpbump.baking.baker.MapSet`."""

    NORMAL_TANGENT = "normal_tangent"
    NORMAL_OBJECT = "normal_object"
    HEIGHT = "height"
    COVERAGE = "coverage"
    MISS = "miss"
    HORIZON = "horizon"
    SKEW = "skew"
    AO = "ao"
    BENT_NORMAL_TANGENT = "bent_normal_tangent"
    BENT_NORMAL_OBJECT = "bent_normal_object"
    POSITION = "position"
    CURVATURE = "curvature"
    THICKNESS = "thickness"
    ID = "id"


DEFAULT_MAPS: tuple[str, ...] = ("normal_tangent", "normal_object", "height", "coverage", "miss")
"""The maps a bake produces unless asked otherwise: all but the horizon, skew, ambient occlusion
and bent normal maps."""


@dataclass(frozen=True)
class ModeInfo:
    """What a shading mode needs.

    Attributes:
        reads: the maps it reads. A missing ``normal_tangent`` renders as the flat +Z normal (a
            bare height field has none); every other map read must be there.
        searches_height: it offsets or marches the view ray through the height field.
    """

    reads: tuple[MapName, ...]
    searches_height: bool = False


_H, _NT = MapName.HEIGHT, MapName.NORMAL_TANGENT
MODES: dict[ShadingMode, ModeInfo] = {
    ShadingMode.FLAT: ModeInfo((_H,)),
    ShadingMode.SMOOTH: ModeInfo((_H,)),
    ShadingMode.NORMAL: ModeInfo((_H, _NT)),
    ShadingMode.NORMAL_OBJECT: ModeInfo((_H, MapName.NORMAL_OBJECT)),
    ShadingMode.BUMP: ModeInfo((_H,)),
    ShadingMode.HORIZON: ModeInfo((_H, _NT, MapName.HORIZON)),
    ShadingMode.PARALLAX: ModeInfo((_H, _NT), searches_height=True),
    ShadingMode.PARALLAX_LIMITED: ModeInfo((_H, _NT), searches_height=True),
    ShadingMode.STEEP_PARALLAX: ModeInfo((_H, _NT), searches_height=True),
    ShadingMode.POM: ModeInfo((_H, _NT), searches_height=True),
    ShadingMode.RELIEF: ModeInfo((_H, _NT), searches_height=True),
    ShadingMode.DISPLACEMENT_RAYCAST: ModeInfo((_H, _NT), searches_height=True),
    ShadingMode.GROUND_TRUTH: ModeInfo((_H,)),
}
"""One row per `ShadingMode`: the maps it reads and whether it searches the height field. (Every
mode reads the height map: the renderer builds its surface from it.)"""

ShadingModeId = _kernel_twin(
    "ShadingModeId",
    ShadingMode,
    "`ShadingMode` ids of `kernels.shade.shade_kernel` (the ground truth has its own kernel).",
    skip=(ShadingMode.GROUND_TRUTH,),
)


class BakePolicy(str, enum.Enum):
    """Which hit of a texel's search ray the bake keeps."""

    NEAREST = "nearest"
    """The hit closest to the low surface, in front or behind (the default of most bakers)."""
    OUTERMOST = "outermost"
    """The first hit of a ray cast inward from the front offset (Blender's and xNormal's cage)."""


BakePolicyId = _kernel_twin("BakePolicyId", BakePolicy, "`BakePolicy` ids of `kernels.bake`.")


class RayNormals(str, enum.Enum):
    """Which normals of the low mesh the bake's rays follow."""

    AVERAGED = "averaged"
    """The low mesh's smoothed (angle-weighted vertex) normals, whatever its file's: one
    continuous envelope, no gaps at hard edges (Substance's Average Normals, Toolbag's Smooth
    Cage); detail near a hard edge is projected at a slant."""
    MESH = "mesh"
    """The file's own normals, split at hard edges (Blender without a cage, xNormal's exported
    normals): rays stand square on every flat face. Where a ray finds nothing (the gap a
    diverging pair of normals opens at a convex edge) it is cast again along the averaged normal."""


class HighNormals(str, enum.Enum):
    """Which normals of the high mesh the normal maps carry."""

    AUTO = "auto"
    """The file's normals if it has any, else smooth."""
    SMOOTH = "smooth"
    """Area-weighted vertex normals, interpolated."""
    FACE = "face"
    """Face normals (hard-surface models)."""


class Interpolation(str, enum.Enum):
    """How ``displacement_raycast`` reconstructs heights between texels."""

    LINEAR = "linear"
    """Bilinear heights (a smooth surface)."""
    CONSTANT = "constant"
    """One height per texel (columns with walls)."""


class Shadows(str, enum.Enum):
    """Self-shadows of the height-field modes."""

    AUTO = "auto"
    """Hard for ``displacement_raycast``, none for the others."""
    NONE = "none"
    HARD = "hard"
    SOFT = "soft"
    """A penumbra from the closest approach of the shadow ray (`ShadeConfig.softness`)."""
    HORIZON = "horizon"
    """The horizon map read at the shaded uv, after the mode's offset (no march; needs a horizon
    map). In every mode but flat and smooth: ``normal`` with it is the ``horizon`` mode."""


ShadowKind = _kernel_twin(
    "ShadowKind", Shadows, "`Shadows` ids of `kernels.shade` (auto is resolved before).", skip=(Shadows.AUTO,)
)


class SearchBase(str, enum.Enum):
    """What the height-field searches and their shadows march over."""

    MESH = "mesh"
    """World-space rays sampled through the low mesh (`kernels.onmesh`): the base's curvature,
    frames and charts are exact, a search crosses UV seams, and a shadow ray may clear bumps
    beyond the base's terminator."""
    PLANE = "plane"
    """The textbook methods: a flat height field in the tangent plane of the face hit."""


SearchBaseId = _kernel_twin("SearchBaseId", SearchBase, "`SearchBase` ids of `kernels.shade`.")
