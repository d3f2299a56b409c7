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
