"""Position, curvature, thickness and ID maps (`kernels.bake.surface_texels_kernel`) against
analytic surfaces: spheres of known radius inside and out, a slab, planes, two parts."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_ao import rect, texel_x

from warpbump.baking.baker import bake
from warpbump.config import BakeConfig
from warpbump.geometry import procedural
from warpbump.geometry.components import connected_components, name_colors
from warpbump.geometry.curvature import mean_curvature
from warpbump.geometry.mesh import concatenate_meshes


@pytest.mark.parametrize("radius", [0.5, 2.0])
def test_mean_curvature_of_spheres_and_planes(radius):
    """1/r on a sphere of radius r seen from outside, −1/r from inside, 0 on a plane (its open
    border included)."""
    sphere = procedural.uv_sphere(radius, 48, 96)
    h = mean_curvature(sphere)
    ring = np.abs(sphere.positions[:, 2]) < 0.8 * radius  # away from the poles' triangle fans
    np.testing.assert_allclose(h[ring], 1 / radius, rtol=0.01)
    inside = sphere.replace(faces=sphere.faces[:, ::-1], corner_uvs=None, corner_normals=None)
    np.testing.assert_allclose(mean_curvature(inside)[ring], -1 / radius, rtol=0.01)
    assert np.abs(mean_curvature(procedural.plane(1.0, 8))).max() < 1e-12
    # an open border (a hemisphere's rim): its vertices' Laplacian lacks the faces beyond, and
    # would read as curvature; they get 0 and the rest of the dome its 1/r
    dome = sphere.select_faces(np.flatnonzero(sphere.corner_positions()[..., 2].min(axis=1) >= -1e-9))
    h = mean_curvature(dome)
    rim = np.abs(dome.positions[:, 2]) < 1e-9
    assert rim.sum() >= 96 and (h[rim] == 0.0).all()
    inner = (dome.positions[:, 2] > 0.1 * radius) & (dome.positions[:, 2] < 0.8 * radius)
    np.testing.assert_allclose(h[inner], 1 / radius, rtol=0.01)


def test_the_curvature_map_reads_the_high_surfaces_curvature(device, tmp_path):
    """Baked from a sphere of radius 1.02 onto a coarser one: 1/1.02 at every texel away from
    the poles; curvature.exr holds it and curvature.png is ½ + ½·H/range."""
    from warpbump.io.images import read_image
    from warpbump.io.maps import save_maps

    low, high = procedural.uv_sphere(1.0, 16, 32), procedural.uv_sphere(1.02, 48, 96)
    config = BakeConfig(size=64, height=32, front=0.1, rear=0.1, maps=("curvature", "height"), device=device)
    maps = bake(high, low, config)
    v = (np.arange(32) + 0.5) / 32
    band = (maps.coverage == 1) & (np.abs(v - 0.5) < 0.3)[:, None]
    np.testing.assert_allclose(maps.curvature[band], 1 / 1.02, rtol=0.01)
    save_maps(maps, tmp_path / "m")
    info = json.loads((tmp_path / "m" / "bake.json").read_text())
    assert info["curvature_range"] == pytest.approx(10 / low.diagonal())
    np.testing.assert_array_equal(read_image(tmp_path / "m" / "curvature.exr"), maps.curvature)
    grey = read_image(tmp_path / "m" / "curvature.png")
    np.testing.assert_allclose(
        grey, np.clip(0.5 + 0.5 * maps.curvature / info["curvature_range"], 0, 1), atol=1e-4
    )


def test_thickness_of_a_slab(device):
    """Under the top of a slab of thickness t, a cosine-weighted ray at θ from the inward normal
    crosses t/cos θ, capped at the distance D: the mean is 2t − t²/D (∫ min(t/u, D)·2u du), so
    the map holds 2t/D − (t/D)²."""
    t, distance = 0.1, 0.5
    top = rect((-3, -3, 0), (6, 0, 0), (0, 6, 0))  # facing +z
    bottom = rect((-3, -3, -t), (0, 6, 0), (6, 0, 0))  # facing −z
    config = BakeConfig(size=32, front=0.05, rear=0.05, maps=("thickness",), thickness_rays=256,
                        thickness_distance=distance, high_normals="face", device=device)  # fmt: skip
    maps = bake(concatenate_meshes([top, bottom]), procedural.plane(1.0, 1), config)
    inside = maps.coverage == 1
    err = maps.thickness[inside] - (2 * t / distance - (t / distance) ** 2)
    assert abs(err.mean()) < 0.005 and np.abs(err).max() < 0.05, (err.mean(), np.abs(err).max())
    assert maps.info["thickness"] == {"rays_per_sample": 256, "distance": distance}


def test_position_is_the_hit_in_object_space(device, tmp_path):
    from warpbump.io.images import read_image
    from warpbump.io.maps import save_maps

    high = rect((-2, -2, 0.01), (4, 0, 0), (0, 4, 0))
    config = BakeConfig(size=16, front=0.05, rear=0.05, maps=("position", "height"), device=device)
    maps = bake(high, procedural.plane(1.0, 1), config)
    x = texel_x(16)
    np.testing.assert_allclose(maps.position[..., 0], x, atol=1e-6)
    np.testing.assert_allclose(maps.position[..., 1], -x.T, atol=1e-6)  # v up, rows down
    np.testing.assert_allclose(maps.position[..., 2], 0.01, atol=1e-6)
    save_maps(maps, tmp_path / "m")
    info = json.loads((tmp_path / "m" / "bake.json").read_text())["position_range"]
    lo, hi = np.array(info["min"]), np.array(info["max"])
    rgb = read_image(tmp_path / "m" / info["file"])
    back = lo + (hi - lo) * rgb
    np.testing.assert_allclose(back[..., :2], maps.position[..., :2], atol=1.5 / 65535)


def test_id_maps_colour_each_part_the_same_every_run(device, tmp_path):
    """Two separate parts (connected components), each texel the colour of the part it was
    baked from, colours a function of the name alone."""
    from warpbump.io.images import read_image_raw
    from warpbump.io.maps import save_maps

    left = rect((-2, -2, 0.01), (2, 0, 0), (0, 4, 0))
    right = rect((0, -2, 0.02), (2, 0, 0), (0, 4, 0))
    high = concatenate_meshes([left, right])
    assert connected_components(high).tolist() == [0, 0, 1, 1]
    config = BakeConfig(size=16, front=0.05, rear=0.05, maps=("id", "height"), padding=0, device=device)
    maps = bake(high, procedural.plane(1.0, 1), config)
    x = texel_x(16)
    np.testing.assert_array_equal(maps.id, np.where(x < 0, 0, 1))
    save_maps(maps, tmp_path / "m")
    info = json.loads((tmp_path / "m" / "bake.json").read_text())
    assert list(info["ids"]) == ["component 0", "component 1"]
    colours = name_colors(["component 0", "component 1"])
    np.testing.assert_allclose(list(info["ids"].values()), colours, atol=1e-6)
    png, meta = read_image_raw(tmp_path / "m" / "id.png")
    expected = np.rint(colours * 255)[maps.id]
    assert meta["bit_depth"] == 8 and np.abs(png.astype(float) - expected).max() <= 1
    # a colour belongs to the name: not to its place in the list, nor to the process (Python's
    # own hash of a str changes from one run to the next)
    np.testing.assert_array_equal(name_colors(["x", "component 1"])[1], colours[1])
    import subprocess
    import sys

    probe = "from warpbump.geometry.components import name_colors as c; print(c(['component 1']).tolist())"
    other = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    np.testing.assert_array_equal(np.array(json.loads(other.stdout)), colours[1:])
