"""The one tessellate → displace → check → predict pipeline (`warpbump.displacement.check`), which
`warpbump check` and a scene's [displace] both run: its counts against the flags themselves."""

from __future__ import annotations

import numpy as np
import pytest

from warpbump.config import DisplaceConfig
from warpbump.displacement.check import displace_and_check
from warpbump.displacement.intersect import check_self_intersections
from warpbump.geometry import procedural
from warpbump.types import IntersectionFlag


@pytest.fixture(scope="module")
def folded():
    """A sphere carved by deep bands until it folds through itself: faces that intersect, faces
    that flip, and (a zero-area sliver per pole) degenerate faces, in different numbers."""
    u = (np.arange(64) + 0.5) / 64
    h = np.tile(0.5 + 0.5 * np.sin(2 * np.pi * 4 * u), (32, 1)).astype(np.float32)
    return displace_and_check(
        procedural.uv_sphere(1.0, 12, 24), h, scale=-1.2, config=DisplaceConfig(levels=1), device="cpu"
    )


def test_counts_are_the_flags_they_name(folded):
    flags = folded.report.face_flags
    flipped = int(np.count_nonzero(flags & IntersectionFlag.FLIPPED))
    intersecting = (flags & IntersectionFlag.INTERSECTING) != 0
    assert folded.flipped_faces == flipped == folded.report.to_json()["n_flipped_faces"]
    assert flipped > 0 and intersecting.any()
    degenerate = int(np.count_nonzero(flags & IntersectionFlag.DEGENERATE))
    assert flipped != degenerate  # a count of the wrong bit would show
    np.testing.assert_array_equal(folded.broken, intersecting | ((flags & IntersectionFlag.FLIPPED) != 0))


def test_the_check_is_of_the_displaced_tessellation(folded):
    d = folded.displaced
    assert folded.mesh is d.mesh and d.base.n_faces == 4 * procedural.uv_sphere(1.0, 12, 24).n_faces
    again = check_self_intersections(d.mesh, reference=d.base, device="cpu")
    np.testing.assert_array_equal(again.face_flags, folded.report.face_flags)


def test_prediction_summary_compares_with_what_was_detected(folded):
    s = folded.prediction_summary()
    predicted, detected = folded.predicted, folded.broken
    assert s["predicted_fold_faces"] == int(predicted.sum()) > 0
    assert s["predicted_and_detected"] + s["detected_not_predicted"] == int(detected.sum())
    assert s["predicted_and_detected"] + s["predicted_not_detected"] == int(predicted.sum())
    assert s["largest_safe_scale"] == pytest.approx(s["largest_safe_strength"] * -1.2)


def test_without_a_height_map_the_mesh_is_checked_as_given():
    box = procedural.box(1.0)
    result = displace_and_check(box, device="cpu")
    assert result.mesh is box and result.displaced is None and result.prediction is None
    assert not result.broken.any() and result.predicted is None


def test_uniform_and_adaptive_tessellation_are_exclusive():
    from warpbump.types import InputError

    with pytest.raises(InputError, match="not both"):
        DisplaceConfig(levels=1, edge_length=0.1)
    with pytest.raises(InputError, match="not both"):
        DisplaceConfig(levels=0, texel_density=True)
    with pytest.raises(InputError, match="edge_length must be > 0"):
        DisplaceConfig(edge_length=0.0)


def test_the_picture_legend_counts_what_each_colour_shows(folded):
    """A face both intersecting and flipped is drawn red; the orange row says 'not intersecting'
    and counts only the faces drawn orange, so neither row contradicts the report's counts."""
    from warpbump.viz.intersections import face_categories, legend_entries

    flags = folded.report.face_flags
    rows = dict(
        (label.rsplit(" (", 1)[0], int(label.rsplit("(", 1)[1][:-1]))
        for label, _ in legend_entries(face_categories(flags), folded.predicted)
    )
    intersecting = (flags & IntersectionFlag.INTERSECTING) != 0
    flipped = (flags & IntersectionFlag.FLIPPED) != 0
    assert rows["intersecting"] == folded.report.n_intersecting_faces == intersecting.sum()
    assert rows["flipped, not intersecting"] == (flipped & ~intersecting).sum() < folded.flipped_faces
    assert rows["predicted fold"] == folded.predicted.sum()
