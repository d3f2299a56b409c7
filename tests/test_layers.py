"""The package's layer rule: each folder imports only the folders below it (README, "How the code
is organised"; docs/ARCHITECTURE.md), so the data flow reads from the folder list and no cycle
can form. Read from the source with `ast`, function-level imports included."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "warpbump"

# top to bottom; a module may import its own unit and any unit of a lower layer
LAYERS = (
    ("cli",),
    ("scene",),
    ("jobs",),
    ("viz",),
    ("io",),
    ("shading",),
    ("baking", "displacement"),
    ("geometry",),
    ("config", "runtime", "encoding"),
    ("kernels",),
    ("types",),
)
LEVEL = {unit: level for level, units in enumerate(LAYERS) for unit in units}


def unit_of(module: str) -> str | None:
    """'warpbump.shading.renderer' → 'shading'; the package itself (its lazy exports) → None."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def imports_of(path: Path) -> set[str]:
    module = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("warpbump"):
                found.add(target)
                found.update(f"{target}.{a.name}" for a in node.names if target.count(".") == 0)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("warpbump"))
    return found


def test_every_unit_has_a_layer():
    units = {p.stem if p.is_file() else p.name for p in ROOT.iterdir() if not p.name.startswith("__")}
    units = {u for u in units if (ROOT / u).is_dir() or (ROOT / f"{u}.py").is_file()} - {"scenes"}
    assert units == set(LEVEL)


def test_each_folder_imports_only_the_folders_below_it():
    problems = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.parent == ROOT and path.name in ("__init__.py", "__main__.py"):
            continue  # the public API and `python -m warpbump` sit above everything
        mine = unit_of(".".join(path.relative_to(ROOT.parent).with_suffix("").parts))
        for target in imports_of(path):
            theirs = unit_of(target)
            if theirs is None or theirs == mine or theirs not in LEVEL:  # not a unit: e.g. __version__
                continue
            if LEVEL[theirs] <= LEVEL[mine]:
                problems.append(
                    f"{path.relative_to(ROOT.parent)} imports {target} ({theirs} is not below {mine})"
                )
    assert not problems, "\n".join(problems)
