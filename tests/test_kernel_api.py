"""The public device API (`warpbump.kernels.api`) and the user-kernel example built on it.

`examples/custom_pom_kernel.py` writes its own POM kernel from the API's functions; with the same
scene, camera, lights and settings it must reproduce the built-in renderer's ``pom`` mode
(``mipmaps=False``) to float rounding.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

from warpbump.config import Light, ShadeConfig
from warpbump.kernels import api
from warpbump.shading.renderer import Renderer

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "custom_pom_kernel.py"
TOLERANCE = 1e-4  # max |Δ| per colour channel, linear


def _load_example():
    name = "custom_pom_kernel"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # Warp names the kernels' module after it
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def example():
    return _load_example()


@pytest.fixture(scope="module")
def scenes(example):
    """(mesh, maps, Renderer) per device, built once."""
    cache = {}

    def get(device):
        if device not in cache:
            mesh, maps = example.make_scene(size=64, device=device)
            cache[device] = (mesh, maps, Renderer(mesh, maps, device=device))
        return cache[device]

    return get


# ------------------------------------------------------------------------- the API module
def test_every_exported_name_exists_and_is_documented():
    assert len(api.__all__) == len(set(api.__all__))
    for name in api.__all__:
        assert hasattr(api, name), name
        obj = getattr(api, name)
        doc = getattr(obj, "__doc__", None)
        assert doc and doc.strip(), f"{name} has no docstring"
        assert f"``{name}" in api.__doc__, f"{name} is missing from the module's reference"


def test_reference_signatures_match_the_functions():
    """Each ``name(arg: type, ...)`` line of the reference names the real arguments, in order."""
    functions = {n: getattr(api, n) for n in api.__all__ if isinstance(getattr(api, n), wp.Function)}
    assert len(functions) > 30
    doc = " ".join(api.__doc__.split())  # long signatures continue on the next line
    for name, fn in functions.items():
        m = re.search(rf"``{name}\((.*?)\) -> ", doc)
        assert m, f"no signature for {name} in the reference"
        documented = [a.split(":")[0].strip() for a in re.split(r",\s*(?![^()]*\))", m.group(1))]
        actual = list(inspect.signature(fn.func).parameters)
        assert documented == actual, name


def test_public_names_are_the_defining_modules_objects():
    from warpbump.kernels import frames, heightmodes, sampling, uvz

    assert api.pom_search is heightmodes.pom_search
    assert api.HeightField is uvz.HeightField
    assert api.interpolate_frame is frames.interpolate_frame
    assert api.MipTexture is sampling.MipTexture


def test_importing_the_api_compiles_and_launches_nothing():
    code = (
        "import warp\n"
        "from warpbump.kernels import api\n"
        "try:\n"
        "    from warp._src import context\n"
        "except ImportError:\n"
        "    from warp import context\n"
        "assert context.runtime is None, 'Warp was initialised'\n"
        "print(len(api.__all__))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) == len(api.__all__)


# ------------------------------------------------------------------------- the example
def test_example_kernel_compiles_and_runs(example, scenes, device):
    mesh, maps, _ = scenes(device)
    camera = example.default_camera(48, 36)
    color = example.render_pom(mesh, maps, camera, example.default_lights(), device=device)
    assert color.shape == (36, 48, 3) and color.dtype == np.float32
    assert np.isfinite(color).all()
    lit = color.sum(axis=-1) > 0
    assert 0.3 < lit.mean() < 1.0  # the plane and some background
    assert color.std() > 0.01  # bricks, not a flat shade


CASES = {
    "plain": dict(elevation=35.0, config={}),
    "grazing-hard-shadows": dict(elevation=15.0, config={"shadows": "hard", "shadow_steps": 24}),
    "soft-shadows-4spp": dict(elevation=50.0, samples=2, config={"shadows": "soft", "softness": 2.0}),
    "material": dict(
        elevation=25.0,
        config={
            "steps_min": 4,
            "steps_max": 48,
            "ambient": (0.1, 0.05, 0.02),
            "albedo": (0.7, 0.5, 0.3),
            "specular": 0.6,
            "shininess": 20.0,
            "background": (0.2, 0.3, 0.4),
        },
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_example_matches_builtin_pom(example, scenes, device, case):
    spec = CASES[case]
    mesh, maps, renderer = scenes(device)
    camera = example.default_camera(80, 60, spec["elevation"])
    if spec.get("samples", 1) > 1:
        camera = dataclasses.replace(camera, samples=spec["samples"])
    lights = [*example.default_lights(), Light(direction=(-0.3, 0.8, 0.4), color=(0.2, 0.3, 0.5))]
    config = ShadeConfig(mode="pom", mipmaps=False, base="plane", **spec["config"])
    ours = example.render_pom(mesh, maps, camera, lights, config, device=device)
    builtin = renderer.render(camera, lights, config).color
    diff = float(np.abs(ours.astype(np.float64) - builtin).max())
    print(f"{case} on {device}: max |Δcolour| = {diff:.3g}")
    assert diff < TOLERANCE
    assert (builtin.sum(axis=-1) > 0).mean() > 0.3  # a real picture, not two empty ones


def test_example_rejects_settings_it_does_not_implement(example, scenes):
    mesh, maps, _ = scenes("cpu")
    camera = example.default_camera(8, 6)
    for config in (
        ShadeConfig(mode="pom"),
        ShadeConfig(mode="relief", mipmaps=False),
        ShadeConfig(mode="pom", mipmaps=False),  # the mesh base
    ):
        with pytest.raises(ValueError):
            example.render_pom(mesh, maps, camera, example.default_lights(), config, device="cpu")


def test_example_main_writes_a_png(example, tmp_path, capsys):
    out = tmp_path / "sub" / "example.png"
    path = example.main(["--out", str(out), "--device", "cpu", "--width", "64", "--height", "48"])
    assert path == out and out.stat().st_size > 0
    assert str(out.resolve()) in capsys.readouterr().out

    from warpbump.io.images import read_image

    img = read_image(out)
    assert img.shape[:2] == (48, 64)


def test_example_runs_as_a_script(tmp_path):
    out = tmp_path / "example.png"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(
        [
            sys.executable,
            str(EXAMPLE),
            "--out",
            str(out),
            "--device",
            "cpu",
            "--width",
            "64",
            "--height",
            "48",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=300,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert out.exists() and str(out.resolve()) in run.stdout
