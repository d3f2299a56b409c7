"""The settings of every stage, defined once: `BakeConfig`, `ShadeConfig`, `Camera`, `Light`.

Plain Python (no Warp), so the scene format (`warpbump.scene.format`) and the CLI read the same
definitions the stages run on. Each user-facing field carries a `Setting`: its one-line doc with
the unit, its range or closed set, how a None default is derived, and its CLI flag. The scene
format's tables and the CLI's flags are built from these (`settings_of`), so a new setting is one
field here plus the code that reads it.

Every config is frozen and validated on construction: a bad value is an `InputError` naming the
field, before any work starts.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .types import (
    BVH_CONSTRUCTORS,
    DEFAULT_MAPS,
    BakePolicy,
    GreenConvention,
    HighNormals,
    InputError,
    Interpolation,
    MapName,
    RayNormals,
    SearchBase,
    ShadingMode,
    Shadows,
    TangentBasis,
    check_bvh_options,
    values,
)

SUPPORTED_SAMPLES = (1, 2, 4, 8)
"""N of the N×N sub-sample grids a bake supports."""
MAX_TEXELS = 16384 * 16384
"""The largest bake image, in texels."""
MAX_IMAGE_SIDE = 16384
"""The largest render side, in pixels."""


class Kind(str, enum.Enum):
    """Value types beyond int/float/bool/closed sets, each parsed the same way by the scene
    format and the CLI."""

    DEVICE = "device"
    """A Warp device name: "cpu", "cuda", "cuda:N"."""
    MAPS = "maps"
    """A non-empty list of `MapName` values."""
    PADDING = "padding"
    """Texels ≥ 0, or "full" (stored as None: the whole image)."""
    COLOR = "color"
    """Linear RGB, three numbers ≥ 0."""
    HEIGHT_RANGE = "height_range"
    """"auto", a percentage P in (0, 100], or MIN,MAX (`height_range_value`)."""


def height_range_value(value) -> str | float | tuple[float, float]:
    """The canonical form of a height range (`BakeConfig.height_range`): ``"auto"``; a
    percentage P in (0, 100] (a number, or a string holding one); or (MIN, MAX) with MIN < MAX
    (a pair, or the string "MIN,MAX"). Raises InputError for anything else."""
    text = value.strip() if isinstance(value, str) else None
    if text == "auto":
        return "auto"
    try:
        if text is not None:
            parts = [float(v) for v in text.split(",")]
            value = parts[0] if len(parts) == 1 else tuple(parts)
        if isinstance(value, bool):
            raise ValueError
        if isinstance(value, numbers.Real):
            if math.isfinite(value) and 0.0 < value <= 100.0:
                return float(value)
        elif len(value) == 2:
            lo, hi = (float(v) for v in value)
            if math.isfinite(lo) and math.isfinite(hi) and lo < hi:
                return (lo, hi)
    except (TypeError, ValueError):
        pass
    raise InputError(
        f'height_range must be "auto", a percentage in (0, 100] or MIN,MAX with MIN < MAX, got {value!r}'
    )


@dataclass(frozen=True)
class Setting:
    """What the scene format and the CLI need to know of one config field.

    Attributes:
        doc: one line: what the value is, with its unit.
        lo, hi: inclusive bounds of a number (`lo_open`: lo itself excluded).
        choices: the only values a number may take.
        closed_set: the ``str`` enum whose values a string may take.
        kind: a `Kind` for other value types.
        default_doc: how a None default is derived (shown instead of "None").
        flag: the CLI flag ("--name" by default; None: not a flag); metavar: its value's name.
        scene: whether a scene file may set it.
    """

    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple | None = None
    closed_set: type[enum.Enum] | None = None
    kind: Kind | None = None
    default_doc: str | None = None
    flag: str | None = ""
    metavar: str | None = None
    scene: bool = True


def setting(default: Any, doc: str, **kw) -> Any:
    """A dataclass field with `default` and its `Setting` (see there for `kw`)."""
    meta = {"setting": Setting(doc, **kw)}
    if isinstance(default, list | dict):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class SettingField:
    """One config field with its setting: `name`, `default`, the annotation `type` (a string)."""

    name: str
    default: Any
    type: str
    setting: Setting

    @property
    def flag(self) -> str | None:
        if self.setting.flag is None:
            return None
        return self.setting.flag or "--" + self.name.replace("_", "-")


def settings_of(config: type) -> tuple[SettingField, ...]:
    """The fields of a config class that carry a `Setting`, in declaration order."""
    return tuple(
        SettingField(f.name, f.default, str(f.type), f.metadata["setting"])
        for f in dataclasses.fields(config)
        if "setting" in f.metadata
    )


# ---------------------------------------------------------------------------- validation


def _check(config) -> None:
    """Check every field of `config` against its `Setting` (None passes where it is the default)."""
    for f in settings_of(type(config)):
        value, s = getattr(config, f.name), f.setting
        if value is None and f.default is None:
            continue
        if s.closed_set is not None:
            if value not in values(s.closed_set):
                raise InputError(f"{f.name} must be one of {', '.join(values(s.closed_set))}, got {value!r}")
        elif s.kind == Kind.HEIGHT_RANGE:
            height_range_value(value)
        elif s.kind == Kind.COLOR:
            v = np.asarray(value, dtype=np.float64)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or (v < 0).any():
                raise InputError(f"{f.name} must be three numbers ≥ 0 (linear RGB), got {value!r}")
        elif isinstance(value, str) and s.choices is not None:
            if value not in s.choices:
                raise InputError(f"{f.name} must be one of {', '.join(s.choices)}, got {value!r}")
        elif f.type == "bool":
            if not isinstance(value, bool | np.bool_):
                raise InputError(f"{f.name} must be true or false, got {value!r}")
        elif s.lo is not None or s.hi is not None or s.choices is not None:
            _check_number(f.name, value, s, integer=f.type.startswith("int"))


def _normalise(config) -> None:
    """Closed-set fields given as strings become their enum members (a frozen dataclass is set
    through object.__setattr__), so ``ShadeConfig(mode="pom") == ShadeConfig(mode=ShadingMode.POM)``."""
    for f in settings_of(type(config)):
        value = getattr(config, f.name)
        if isinstance(f.default, enum.Enum) and value is not None and not isinstance(value, type(f.default)):
            object.__setattr__(config, f.name, type(f.default)(value))
        elif f.setting.kind == Kind.HEIGHT_RANGE:
            object.__setattr__(config, f.name, height_range_value(value))


def _check_number(name: str, value, s: Setting, *, integer: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a number, got {value!r}")
    if integer and not isinstance(value, numbers.Integral):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if s.choices is not None and value not in s.choices:
        raise InputError(f"{name} must be one of {', '.join(map(str, s.choices))}, got {value}")
    if not math.isfinite(value):
        raise InputError(f"{name} must be finite, got {value}")
    if s.lo is not None and (value < s.lo or (s.lo_open and value == s.lo)):
        raise InputError(f"{name} must be {'>' if s.lo_open else '≥'} {s.lo:g}, got {value}")
    if s.hi is not None and value > s.hi:
        raise InputError(f"{name} must be ≤ {s.hi:g}, got {value}")


def check_image_size(width: int, height: int, samples: int) -> None:
    """Raises InputError unless width × height texels (integers ≥ 1, at most `MAX_TEXELS`) with
    an N×N grid of `samples` (`SUPPORTED_SAMPLES`) is a bake the baker supports."""
    if not (isinstance(width, int | np.integer) and isinstance(height, int | np.integer)):
        raise InputError(f"image size must be integers, got {width!r}×{height!r}")
    if width < 1 or height < 1:
        raise InputError(f"image size must be at least 1×1, got {width}×{height}")
    if width * height > MAX_TEXELS:
        raise InputError(f"image size {width}×{height} is larger than the supported 16384×16384")
    if samples not in SUPPORTED_SAMPLES:
        raise InputError(f"samples must be one of {SUPPORTED_SAMPLES} (an N×N grid), got {samples}")


# ---------------------------------------------------------------------------------- bake

_DIAGONAL = "2 % of the low bbox diagonal"


@dataclass(frozen=True)
class BakeConfig:
    """Every setting of a bake (`warpbump.baking.baker.bake`). Distances are in mesh units, object space;
    None means "derive a default" (each field's `Setting.default_doc` says how)."""

    size: int = setting(2048, "image width in texels", lo=1, hi=16384)
    height: int | None = setting(
        None, "image height in texels", lo=1, hi=16384, default_doc="`size`", flag="--height-px"
    )
    samples: int = setting(1, "N of the N×N sub-samples per texel", choices=SUPPORTED_SAMPLES)
    front: float | None = setting(
        None, "search distance outward, mesh units", lo=0, lo_open=True, default_doc=_DIAGONAL
    )
    rear: float | None = setting(
        None, "search distance inward, mesh units", lo=0, lo_open=True, default_doc=_DIAGONAL
    )
    policy: str = setting(
        "nearest", "which hit: nearest the low surface, or outermost", closed_set=BakePolicy
    )
    ray_normals: RayNormals = setting(
        RayNormals.AVERAGED,
        "the rays' direction: averaged = the low mesh's smoothed normals (no gaps at hard edges); "
        "mesh = its file's normals, square to each face, retried along the averaged one on a miss",
        closed_set=RayNormals,
    )
    ignore_backfaces: bool = setting(False, "skip high faces that face away from the low normal")
    closest_if_miss: bool = setting(False, "where every ray misses, use the closest high point")
    high_normals: str = setting("auto", "auto: the file's normals, else smooth", closed_set=HighNormals)
    maps: tuple[str, ...] = setting(DEFAULT_MAPS, "the maps to bake", kind=Kind.MAPS)
    padding: int | None = setting(
        16, 'dilation past chart borders in texels, or "full" (the whole image)', kind=Kind.PADDING
    )
    green: GreenConvention = setting(
        GreenConvention.GL, "normal-map green convention", closed_set=GreenConvention, flag=None
    )
    tangent_basis: TangentBasis = setting(
        TangentBasis.AUTO,
        "the low mesh's tangent frame: auto = the file's tangents (glTF TANGENT) when it has them, "
        "else MikkTSpace",
        closed_set=TangentBasis,
        flag="--tangents",
    )
    height_range: str | float | tuple[float, float] = setting(
        "auto",
        "heights the normalised height PNG spans: auto = all of them; P = the central P % of the "
        "baked texels' heights (outliers clipped); MIN,MAX in mesh units (write a negative MIN as "
        "--height-range=MIN,MAX)",
        kind=Kind.HEIGHT_RANGE,
        metavar="auto|P|MIN,MAX",
    )
    auto_uv: bool = setting(False, "unwrap a low mesh without UVs (xatlas) instead of refusing")
    horizon_directions: int = setting(8, "azimuths of the horizon map", lo=1, hi=64, flag=None)
    ao_rays: int = setting(64, "ambient occlusion rays per sample", lo=1, hi=4096)
    ao_distance: float | None = setting(
        None,
        "how far an ambient occlusion ray looks, mesh units",
        lo=0,
        lo_open=True,
        default_doc="10 % of the low mesh's bounding-box diagonal",
    )
    thickness_rays: int = setting(32, "thickness rays per sample, into the surface", lo=1, hi=4096)
    thickness_distance: float | None = setting(
        None,
        "how far a thickness ray looks, mesh units (the thickness map's 1)",
        lo=0,
        lo_open=True,
        default_doc="10 % of the low mesh's bounding-box diagonal",
    )
    curvature_range: float | None = setting(
        None,
        "mean curvature (1/mesh units) the curvature PNG shows as white (its negative black, 0 grey)",
        lo=0,
        lo_open=True,
        default_doc="10 / the low mesh's bounding-box diagonal",
    )
    ao_spread: float = setting(
        90.0,
        "half-angle of the cone of ambient occlusion rays, degrees (90: the hemisphere)",
        lo=0,
        lo_open=True,
        hi=90,
    )
    horizon_distance: int = setting(32, "how far the horizon search looks, texels", lo=1, hi=4096)
    device: str | None = setting(
        None, "Warp device of the bake", kind=Kind.DEVICE, default_doc="Warp's default"
    )
    chunk_rows: int | None = setting(
        None,
        "image rows per launch (whole 8-row tiles)",
        lo=1,
        default_doc="8 launches per worker",
        flag=None,
    )
    threads: int | None = setting(
        None, "CPU worker threads", lo=1, hi=1024, default_doc="the number of cores", flag=None
    )
    bvh_constructor: str | None = setting(
        None,
        "how the high mesh's BVH is built",
        choices=BVH_CONSTRUCTORS,
        default_doc="sah on CPU, lbvh on CUDA",
        flag=None,
    )

    bvh_leaf_size: int | None = setting(
        None, "triangles per BVH leaf", lo=1, hi=64, default_doc="4", flag=None
    )

    def __post_init__(self):
        for name in ("front", "rear"):  # the baker's own wording: these are the common mistake
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise InputError(f"search distance {name} must be > 0 mesh units, got {value}")
        if self.height is not None and self.height < 1:
            raise InputError(f"bake height must be at least 1 texel, got {self.height}")
        check_image_size(self.size, self.height or self.size, self.samples)
        unknown = [m for m in self.maps if m not in values(MapName)]
        if unknown:
            raise InputError(f"unknown map {unknown[0]!r}; choose from {', '.join(values(MapName))}")
        if not self.maps:
            raise InputError("no maps requested")
        if self.padding is not None and (isinstance(self.padding, bool) or not isinstance(self.padding, int)):
            raise InputError(f"padding must be a whole number of texels or None, got {self.padding!r}")
        if self.padding is not None and self.padding < 0:
            raise InputError(f"padding must be ≥ 0 texels, got {self.padding}")
        check_bvh_options(self.bvh_constructor, self.bvh_leaf_size)
        _check(self)
        _normalise(self)


# --------------------------------------------------------------------------------- shade


@dataclass(frozen=True)
class ShadeConfig:
    """Renderer settings (`warpbump.shading.renderer`); the defaults follow the research notes (§7)."""

    mode: ShadingMode = setting(
        ShadingMode.NORMAL, "the mapping mode", closed_set=ShadingMode, metavar="MODE", scene=False
    )
    steps_min: int = setting(8, "fewest layers of steep parallax / POM", lo=1, hi=4096, flag=None)
    steps_max: int = setting(
        32, "most layers of steep parallax / POM (≥ steps_min)", lo=1, hi=4096, flag=None
    )
    relief_linear: int = setting(16, "linear steps of relief mapping", lo=1, hi=4096, flag=None)
    relief_binary: int = setting(6, "binary refinement steps of relief mapping", lo=0, hi=64, flag=None)
    raycast_max_steps: int = setting(
        512, "most texel steps of displacement_raycast", lo=1, hi=65536, flag=None
    )
    interpolation: str = setting(
        "linear", "heights of displacement_raycast", closed_set=Interpolation, flag=None
    )
    shadows: str = setting(
        "auto", "self-shadows; auto = hard for displacement_raycast only", closed_set=Shadows
    )
    base: str = setting(
        "mesh", "what searches and shadows march over: the low mesh or a tangent plane", closed_set=SearchBase
    )
    macro_shadows: bool = setting(
        True, "shadows the low mesh casts on itself (a shadow ray against its BVH), in every mode"
    )
    shadow_steps: int = setting(32, "steps of a height-field shadow ray", lo=1, hi=4096, flag=None)
    softness: float = setting(4.0, "penumbra of soft shadows", lo=0, flag=None)
    horizon_soft: float = setting(
        0.0, "radians of penumbra of horizon shadows (0 = hard)", lo=0, hi=math.pi / 2, flag=None
    )
    toksvig: bool = setting(False, "Toksvig specular anti-aliasing")
    mipmaps: bool = setting(True, "trilinear mip-mapped texture reads", flag=None)
    ambient: tuple[float, float, float] = setting(
        (0.08, 0.08, 0.08), "ambient light, linear RGB", kind=Kind.COLOR, flag=None
    )
    ao: bool = setting(False, "multiply every mode's ambient term by the baked ambient occlusion map")
    albedo: tuple[float, float, float] = setting(
        (0.8, 0.8, 0.8), "constant albedo, linear RGB", kind=Kind.COLOR, scene=False, flag=None
    )
    specular: float = setting(0.25, "Blinn-Phong specular weight", lo=0, scene=False, flag=None)
    shininess: float = setting(48.0, "Blinn-Phong exponent", lo=0, scene=False, flag=None)
    background: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), "colour where nothing is hit, linear RGB", kind=Kind.COLOR, flag=None
    )
    # 2 keeps the triangulated micro-mesh within the error of the modes it judges (1 = one vertex
    # per texel corner is visibly coarser)
    micro_subdivision: int = setting(
        2, "ground truth: micro-mesh vertices per texel along u and v", lo=1, hi=16, flag=None
    )
    device: str | None = setting(
        None, "Warp device of the renderer", kind=Kind.DEVICE, default_doc="Warp's default"
    )

    def __post_init__(self):
        _check(self)  # each field against its Setting; then what relates two fields
        if self.steps_max < self.steps_min:
            raise InputError("need 1 ≤ steps_min ≤ steps_max")
        _normalise(self)


# ------------------------------------------------------------------------------ displace


@dataclass(frozen=True)
class DisplaceConfig:
    """How a mesh is tessellated, displaced and checked (`warpbump.displacement.check`): uniform
    `levels`, or adaptive by `edge_length` and/or `texel_density`; none of them displaces the mesh
    as it is. The height's own scale, mid level and wrapping belong to the height field."""

    levels: int | None = setting(None, "uniform 1→4 subdivisions before displacing", lo=0, hi=8, flag=None)
    edge_length: float | None = setting(
        None, "adaptive: split edges longer than this, mesh units", lo=0, lo_open=True, flag=None
    )
    texel_density: bool = setting(False, "adaptive: split edges spanning more than one texel", flag=None)
    keep_hard_edges: bool = setting(True, "recompute normals per smoothing group of the base mesh", flag=None)
    check: bool = setting(True, "look for folds and self-intersections (a report)", flag=None)

    def __post_init__(self):
        if self.levels is not None and self.adaptive:
            raise InputError(self.BOTH)
        _check(self)

    BOTH = "give levels (uniform) or edge_length / texel_density (adaptive), not both"

    @property
    def adaptive(self) -> bool:
        return self.edge_length is not None or self.texel_density


# -------------------------------------------------------------------- camera and lights


@dataclass(frozen=True)
class Camera:
    """A look-at camera.

    Attributes:
        position, target: eye and look-at point, world units.
        up: world up direction (Z up by default, as in Blender).
        fov: vertical field of view in degrees (perspective).
        orthographic: parallel projection; `ortho_height` is then the film height in world units.
        width, height: image size in pixels; samples: n of the n×n sub-pixel grid.
    """

    position: tuple[float, float, float] = (0.0, -2.0, 2.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov: float = 40.0
    orthographic: bool = False
    ortho_height: float = 2.0
    width: int = 512
    height: int = 512
    samples: int = 1

    def __post_init__(self):
        self.frame()  # an impossible camera is an error where it is made

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(eye, forward, right, up) in float64: the eye and the camera's orthonormal axes.

        Raises:
            InputError: position = target, `up` along the view, or a bad size, fov or film.
        """
        eye = np.asarray(self.position, dtype=np.float64)
        forward = np.asarray(self.target, dtype=np.float64) - eye
        if not np.all(np.isfinite(forward)) or np.linalg.norm(forward) == 0:
            raise InputError("camera position and target must differ")
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, np.asarray(self.up, dtype=np.float64))
        if np.linalg.norm(right) < 1e-9:
            raise InputError("camera up vector is parallel to the viewing direction")
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        if self.width < 1 or self.height < 1 or self.samples < 1:
            raise InputError("camera width, height and samples must be ≥ 1")
        if self.width > MAX_IMAGE_SIDE or self.height > MAX_IMAGE_SIDE or self.samples > 16:
            raise InputError(
                f"images are limited to {MAX_IMAGE_SIDE}×{MAX_IMAGE_SIDE} pixels and 16×16 samples "
                f"per pixel, got {self.width}×{self.height} × {self.samples}²"
            )
        if self.orthographic and not (math.isfinite(self.ortho_height) and self.ortho_height > 0):
            raise InputError(f"orthographic film height must be > 0 mesh units, got {self.ortho_height}")
        if not self.orthographic and not 0 < self.fov < 180:
            raise InputError(f"field of view must be in (0, 180) degrees, got {self.fov}")
        return eye, forward, right, up


@dataclass(frozen=True)
class Light:
    """A directional light (`direction` points towards the light) or a point light (`position`,
    world units); `color` is linear RGB."""

    direction: tuple[float, float, float] | None = (0.5, -0.3, 1.0)
    position: tuple[float, float, float] | None = None
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self):
        if self.position is None and (self.direction is None or not np.any(np.asarray(self.direction))):
            raise InputError("light direction must not be zero")
