"""The public API: `import warpbump as wb` gives every data-flow verb and its settings, each
from the one module that defines it, and loads nothing heavy until a name is used."""

from __future__ import annotations

import subprocess
import sys

import warpbump as wb


def test_every_public_name_is_defined_where_it_is_exported_from():
    for name, module in wb._EXPORTS.items():
        value = getattr(wb, name)
        if name == "MODES":
            assert value is sys.modules[module].MODES
            continue
        assert value.__module__ == module, f"{name} is defined in {value.__module__}, exported as {module}"
    assert wb.__all__ == sorted(wb._EXPORTS)


def test_import_stays_light():
    code = "import sys, warpbump; print('warp' in sys.modules, 'trimesh' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["False", "False"]


def test_verbs_stay_functions_once_their_modules_are_loaded():
    """No module shares a verb's name, so `wb.bake` cannot turn into a module on import."""
    import warpbump.baking.baker
    import warpbump.displacement.displace
    import warpbump.shading.renderer

    assert wb.bake is warpbump.baking.baker.bake
    assert wb.shade is warpbump.shading.renderer.shade
    assert wb.displace is warpbump.displacement.displace.displace


def test_every_third_party_import_of_the_package_is_a_core_dependency():
    """The quick start installs the package's core dependencies only (`pip install .`): every
    module the package imports, lazily or not, must come with them, so that no shipped scene or
    command meets an extra's ImportError (pyvista for the diagnostics pictures, say)."""
    import ast
    import sys

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    deps = tomllib.loads((root / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {d.split(";")[0].split(">")[0].split("<")[0].split("=")[0].strip().lower() for d in deps}
    # import name → distribution name, where they differ
    dist = {
        "warp": "warp-lang",
        "openexr": "openexr",
        "pil": "pillow",
        "png": "pypng",
        "flip_evaluator": "flip-evaluator",
    }
    imported = set()
    for path in (root / "warpbump").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    third_party = {m for m in imported if m not in sys.stdlib_module_names and m != "warpbump"}
    missing = {m for m in third_party if dist.get(m.lower(), m.lower()) not in names and m != "tomli"}
    assert "pyvista" in third_party and not missing, missing
