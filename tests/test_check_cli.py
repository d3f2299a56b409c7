"""`warpbump check` as a user meets it, and the pyvista diagnostics picture (offscreen)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from warpbump.cli.main import main
from warpbump.geometry import procedural
from warpbump.io.images import read_image, write_image
from warpbump.io.meshes import save_mesh


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def sphere(tmp_path):
    return save_mesh(procedural.uv_sphere(1.0, 12, 24), tmp_path / "sphere.obj")


def test_clean_mesh_exits_0(capsys, tmp_path, sphere):
    code, out, _ = run(capsys, "check", sphere, "--report", tmp_path / "r.json")
    assert code == 0, out
    assert "0 intersecting faces in 0 pairs" in out
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["pairs"] == [] and report["faces"] == 12 * 24 * 2 - 2 * 24


def test_folding_displacement_exits_1_with_report_and_screenshot(capsys, tmp_path, sphere):
    """Deep inward bands fold the sphere through itself: detected, predicted, drawn."""
    u = (np.arange(64) + 0.5) / 64
    h = np.tile(0.5 + 0.5 * np.sin(2 * np.pi * 4 * u), (32, 1)).astype(np.float32)
    write_image(tmp_path / "h.png", h, bit_depth=16)
    code, out, err = run(
        capsys,
        "check",
        sphere,
        "--height",
        tmp_path / "h.png",
        "--scale",
        -1.2,
        "--subdivide",
        1,
        "--report",
        tmp_path / "r.json",
        "--screenshot",
        tmp_path / "s.PNG",  # any case of the suffix
    )
    assert code == 1, out + err
    flipped = int(out.split(" flipped")[0].rsplit(" ", 1)[1])  # "..., N flipped, ..."
    report = json.loads((tmp_path / "r.json").read_text())
    assert len(report["pairs"]) > 0
    assert report["prediction"]["predicted_fold_faces"] > 0
    assert 0 < report["prediction"]["largest_safe_strength"] < 1
    assert flipped == report["n_flipped_faces"]
    img = read_image(tmp_path / "s.PNG")
    assert img.shape[0] > 100 and img.std() > 0.05  # a real picture, not a blank frame
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    reds = (r > 0.3) & (r > 1.8 * g) & (r > 1.5 * b)
    h, w = reds.shape
    reds[: int(0.25 * h), : int(0.5 * w)] = False  # not the legend's text: the faces themselves
    assert reds.mean() > 0.002  # intersecting faces are drawn red (shaded, so relative redness)


def test_check_bad_input(capsys, tmp_path, sphere):
    code, _, err = run(capsys, "check", tmp_path / "nope.obj")
    assert code == 2 and "not found" in err and err.count("\n") == 1
    code, _, err = run(capsys, "check", sphere, "--height", tmp_path / "nope.png", "--scale", 1)
    assert code == 2 and "not found" in err
    code, _, err = run(capsys, "check", sphere, "--scale", 1)
    assert code == 2 and "--height" in err
    code, _, err = run(capsys, "check", sphere, "--report", tmp_path / "no" / "dir" / "r.json")
    assert code == 2 and "does not exist" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sphere.obj"]


def test_show_without_a_display_is_refused_before_the_check(capsys, tmp_path, sphere, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    code, out, err = run(capsys, "check", sphere, "--show")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "--show needs a display" in err and "--screenshot" in err
