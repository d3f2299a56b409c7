"""One pipeline for "does this displacement break the surface?": tessellate → displace → check
self-intersections and flips → predict folds. `warpbump check` and a scene's ``[displace]`` both
run it; callers draw the picture (`warpbump.viz.intersections`) and write the reports.

Counts follow `IntersectionFlag`: a face is *broken* when it intersects another face or is
flipped against the undisplaced surface; degenerate faces are only reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import DisplaceConfig
from ..geometry.mesh import Mesh
from ..geometry.tessellate import tessellate
from ..types import IntersectionFlag
from .displace import DisplacedMesh, displace
from .folds import FoldPrediction, predict_folds
from .intersect import IntersectionReport, check_self_intersections

_BROKEN = IntersectionFlag.INTERSECTING | IntersectionFlag.FLIPPED


@dataclass(eq=False)
class DisplacementCheck:
    """What `displace_and_check` found.

    Attributes:
        mesh: the checked mesh: displaced, or the input as given when there was no height map.
        displaced: the displacement (tessellated base, per-vertex offsets), or None.
        report: self-intersections and per-face flags of `mesh`, or None when not checked.
        prediction: folds predicted from the base's curvature (with a height map and a check).
        scale: the displacement's scale in mesh units (None without a height map).
    """

    mesh: Mesh
    displaced: DisplacedMesh | None
    report: IntersectionReport | None
    prediction: FoldPrediction | None
    scale: float | None

    @property
    def flipped_faces(self) -> int:
        return int(np.count_nonzero(self.report.face_flags & IntersectionFlag.FLIPPED))

    @property
    def broken(self) -> np.ndarray:
        """(F,) bool: faces that intersect another face or are flipped."""
        return (self.report.face_flags & _BROKEN) != 0

    @property
    def predicted(self) -> np.ndarray | None:
        """(F,) bool: faces predicted to fold at the displacement's own scale, or None."""
        return None if self.prediction is None else self.prediction.folds_at(1.0)

    def prediction_summary(self) -> dict:
        """The prediction against what the check detected (JSON-ready; needs a prediction)."""
        predicted, detected = self.predicted, self.broken
        return {
            "predicted_fold_faces": int(np.count_nonzero(predicted)),
            "largest_safe_strength": self.prediction.largest_safe_strength,
            "largest_safe_scale": self.prediction.largest_safe_strength * self.scale,
            "predicted_and_detected": int(np.count_nonzero(predicted & detected)),
            "detected_not_predicted": int(np.count_nonzero(detected & ~predicted)),
            "predicted_not_detected": int(np.count_nonzero(predicted & ~detected)),
        }


def displace_and_check(
    mesh: Mesh,
    height: np.ndarray | None = None,
    *,
    scale: float | None = None,
    mid_level: float = 0.0,
    wrap: bool = True,
    config: DisplaceConfig | None = None,
    device: str | None = None,
) -> DisplacementCheck:
    """Tessellate `mesh` as `config` says (`DisplaceConfig`: uniform levels, or until edges are
    shorter than `edge_length` mesh units and/or span at most one texel of `height`), displace it
    by `height` (H, W) with `scale` mesh units per unit of (h − mid_level) (`wrap`: the height
    field tiles), then, with `config.check`, look for
    self-intersections and faces flipped against the undisplaced tessellation and predict folds.
    Without `height` the mesh is checked as given.

    Raises:
        InputError: from `tessellate`, `displace` or `check_self_intersections`.
    """
    config = config or DisplaceConfig()
    displaced = None
    checked = mesh
    if height is not None:
        density = (height.shape[1], height.shape[0]) if config.texel_density else None
        if config.levels or config.edge_length or density:
            mesh = tessellate(
                mesh, levels=config.levels or None, edge_length=config.edge_length, texel_density=density
            )
        displaced = displace(
            mesh,
            height,
            scale=scale,
            mid_level=mid_level,
            wrap=wrap,
            keep_hard_edges=config.keep_hard_edges,
            device=device,
        )
        checked = displaced.mesh
    report = prediction = None
    if config.check:
        report = check_self_intersections(
            checked, reference=None if displaced is None else displaced.base, device=device
        )
        if displaced is not None:
            prediction = predict_folds(displaced.base, displaced.displacement)
    return DisplacementCheck(checked, displaced, report, prediction, None if height is None else float(scale))
