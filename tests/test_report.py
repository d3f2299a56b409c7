"""Per-mode image metrics (`warpbump.shading.compare.compare`) against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from warpbump.shading.compare import compare
from warpbump.shading.renderer import Image


def image(color, uv, shadow, hit=None) -> Image:
    h, w = color.shape[:2]
    depth = np.ones((h, w), np.float32) if hit is None else np.where(hit, 1.0, np.inf).astype(np.float32)
    normal = np.zeros((h, w, 3), np.float32)
    return Image(color.astype(np.float32), depth, normal, uv.astype(np.float32), shadow.astype(np.float32))


def test_metrics_are_what_their_names_say():
    rng = np.random.default_rng(3)
    h, w = 8, 10
    ref_color = rng.uniform(0.2, 0.8, (h, w, 3))
    uv = rng.uniform(0.2, 0.8, (h, w, 2))
    ref_shadow = np.ones((h, w))
    reference = image(ref_color, uv, ref_shadow)
    texture = (64, 32)
    shifted_uv = uv + [1.0 / 64, 0.0]  # one texel along u
    shadow = ref_shadow.copy()
    shadow[:2] = 0.0  # 20 of 80 pixels in shadow where the reference is lit
    hit = np.ones((h, w), bool)
    hit[0, 0] = False  # not compared
    m = compare(image(ref_color + 0.1, shifted_uv, shadow, hit), reference, texture)
    assert m["pixels"] == h * w - 1
    assert m["psnr_db"] == pytest.approx(10 * math.log10(1 / 0.1**2))  # = 20 dB for an error of 0.1
    assert m["uv_error_texels_mean"] == pytest.approx(1.0, rel=1e-4)
    assert m["uv_error_texels_p95"] == pytest.approx(1.0, rel=1e-4)
    assert m["shadow_agreement"] == pytest.approx(60 / 79)


def test_identical_images_are_infinitely_close():
    rng = np.random.default_rng(4)
    ref = image(rng.uniform(0, 1, (4, 4, 3)), rng.uniform(0, 1, (4, 4, 2)), np.ones((4, 4)))
    m = compare(ref, ref, (16, 16))
    assert m["psnr_db"] == math.inf and m["uv_error_texels_mean"] == 0 and m["shadow_agreement"] == 1


def test_the_modes_a_report_renders_are_those_whose_maps_are_there():
    from warpbump.shading.compare import modes_the_maps_allow
    from warpbump.shading.renderer import SurfaceMaps
    from warpbump.types import ShadingMode as M

    h = np.zeros((4, 4), np.float32)
    bare = modes_the_maps_allow(SurfaceMaps(h, 0.1))  # no normal, object or horizon map
    assert M.POM in bare and M.NORMAL in bare  # a missing normal map reads as flat
    assert M.NORMAL_OBJECT not in bare and M.HORIZON not in bare and M.GROUND_TRUTH not in bare
    full = SurfaceMaps(h, 0.1, normal_object=np.zeros((4, 4, 3), np.float32), horizon=np.zeros((4, 4, 8)))
    assert modes_the_maps_allow(full) == [m for m in M if m != M.GROUND_TRUTH]


def test_uv_errors_across_a_seam_are_counted_apart():
    """Where one surface point has two UVs (a seam), the mode and the ground truth may land in
    different charts, a whole atlas apart: given the charts, those pixels are the
    `uv_cross_chart` share and the UV error is measured over the others (without, a few such
    pixels put the mean above the 95th percentile, as issue 21 found in a scene report)."""
    h, w = 10, 10
    ref_uv = np.full((h, w, 2), 0.25)  # chart 0: u < 0.5
    uv = ref_uv + [1 / 64, 0.0]  # one texel off ...
    ref_uv[0, :4] = (0.75, 0.25)  # ... but 4 of 100 pixels: the reference at the seam's other side
    charts = np.zeros((32, 64), np.int32)
    charts[:, 32:] = 1
    charts[:, 60:] = -1
    reference, mode = (
        image(np.ones((h, w, 3)), ref_uv, np.ones((h, w))),
        image(np.ones((h, w, 3)), uv, np.ones((h, w))),
    )
    plain = compare(mode, reference, (64, 32))
    assert plain["uv_error_texels_mean"] > plain["uv_error_texels_p95"]  # what the issue saw
    m = compare(mode, reference, (64, 32), charts=charts)
    assert m["uv_cross_chart"] == pytest.approx(0.04)
    assert m["uv_error_texels_mean"] == pytest.approx(1.0, rel=1e-4)
    assert m["uv_error_texels_p95"] == pytest.approx(1.0, rel=1e-4)
    assert m["off_chart"] == 0.0
    mode.uv[1, 0] = (0.97, 0.25)  # outside every chart: off the charts and not compared
    m = compare(mode, reference, (64, 32), charts=charts)
    assert m["off_chart"] == pytest.approx(0.01) and m["uv_cross_chart"] == pytest.approx(0.05)


def test_chart_map_labels_each_texel_with_its_faces_chart():
    from warpbump.geometry import atlas, procedural

    box = procedural.box()
    charts = atlas.chart_map(box, 60, 40)
    texels = atlas.rasterize_texels(box, 60, 40)
    label, n = atlas.uv_charts(box)
    face = texels.face[..., 0]
    assert n == 6 and set(np.unique(charts)) == {-1, 0, 1, 2, 3, 4, 5}
    np.testing.assert_array_equal(charts[face >= 0], label[face[face >= 0]])
    assert (charts[face < 0] == -1).all()
