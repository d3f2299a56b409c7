"""Every example runs as shipped (Warp's examples-as-tests pattern): each is loaded from its file
and its `main` run headless at a small size, and what it computes is checked."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    assert {p.stem for p in EXAMPLES.glob("*.py")} == {
        "bake_and_shade",
        "displace_and_check",
        "custom_pom_kernel",
    }


def test_bake_and_shade(tmp_path, capsys):
    out = load("bake_and_shade").main(
        [
            "--device",
            "cpu",
            "--size",
            "64",
            "--width",
            "64",
            "--height",
            "48",
            "--out",
            str(tmp_path),
            "--headless",
        ]
    )
    maps = out["maps"]
    assert maps.info["coverage_percent"] > 90 and maps.horizon is not None
    assert out["pom"].hit.mean() > 0.3 and 20 < out["psnr_db"] < 60
    from warpbump.io.maps import load_maps

    assert load_maps(tmp_path / "maps").height.shape == (64, 64)
    assert (tmp_path / "pom.png").exists() and (tmp_path / "ground_truth.png").exists()
    assert "dB PSNR" in capsys.readouterr().out


def test_displace_and_check(tmp_path):
    result = load("displace_and_check").main(
        ["--device", "cpu", "--scale", "-0.8", "--headless", "--screenshot", str(tmp_path / "c.png")]
    )
    assert result.flipped_faces > 0 and not result.report.pairs.size
    assert np.array_equal(result.predicted, result.broken)  # this fold is predicted face for face
    assert (tmp_path / "c.png").stat().st_size > 10_000


@pytest.mark.parametrize("shadows", ["hard"])
def test_custom_pom_kernel(tmp_path, shadows):
    from warpbump.io.images import read_image

    path = load("custom_pom_kernel").main(
        [
            "--device",
            "cpu",
            "--out",
            str(tmp_path / "pom.png"),
            "--width",
            "48",
            "--height",
            "32",
            "--shadows",
            shadows,
        ]
    )
    img = read_image(path)
    assert img.shape == (32, 48, 3) and img.std() > 0.05


def test_the_readme_python_block_runs(tmp_path, monkeypatch):
    """The README's API block as written, on small procedural meshes, the CPU and small sizes."""
    import re

    from warpbump.geometry import procedural
    from warpbump.io.meshes import save_mesh

    readme = (EXAMPLES.parent / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Python API.*?```python\n(.*?)```", readme, re.S).group(1)
    block = block.replace('"cuda:0"', '"cpu"').replace("size=1024", "size=32")
    block = block.replace("width=1920, height=1080", "width=32, height=24")
    save_mesh(procedural.uv_sphere(1.0, 8, 16), tmp_path / "game.obj")
    save_mesh(procedural.bumpy_sphere(32, 64), tmp_path / "sculpt.obj")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)
    assert scope["image"].hit.any() and (tmp_path / "maps" / "bake.json").exists()
    assert scope["check"].mesh.n_faces == 16 * scope["low"].n_faces
