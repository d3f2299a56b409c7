"""Fingerprint what the CLI writes, to prove a refactor changed no output.

Runs `warpbump bake`, `warpbump render` (every shipped scene, small sizes) and `warpbump check`
into a scratch folder and prints one line per written file: its path and the SHA-256 of its
bytes. JSON files are hashed after dropping the keys that hold wall-clock times, versions,
absolute paths and the device (what may differ between two runs of the same code), so two runs
of one commit print the same lines, and a refactor that changes no behaviour does too:

    python scripts/output_fingerprint.py > before.txt
    ... change the code ...
    python scripts/output_fingerprint.py > after.txt && diff before.txt after.txt

Takes about 2–4 minutes on 2 CPU cores.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# keys whose values vary between runs of the same code (times, paths, machine)
_VOLATILE = (
    "second",
    "time",
    "timing",
    "elapsed",
    "version",
    "path",
    "device",
    "directory",
    "created",
    "date",
)


def _is_volatile(key: str) -> bool:
    key = key.lower()
    return key == "ms" or key.endswith("_ms") or any(word in key for word in _VOLATILE)


def _stable(value):
    if isinstance(value, dict):
        return {k: _stable(v) for k, v in sorted(value.items()) if not _is_volatile(k)}
    if isinstance(value, list):
        return [_stable(v) for v in value]
    if isinstance(value, str) and ("/" in value or "\\" in value):
        return Path(value).name  # a path: keep only what it names
    return value


def fingerprint(path: Path, root: Path) -> str:
    """The hash of what `path` (a file written under `root`) says that does not vary by run."""
    data = path.read_bytes().replace(str(root).encode(), b"OUT")
    if path.suffix == ".json":
        data = json.dumps(_stable(json.loads(data)), sort_keys=True).encode()
    elif path.suffix == ".md":
        # report.md carries timings beside the metrics (which report.json holds too): hash its
        # words and layout, not its numbers
        data = re.sub(rb"[-+]?[0-9][0-9.e+-]*", b"#", data)
    return hashlib.sha256(data).hexdigest()[:16]


def _warpbump(*args: str) -> None:
    cmd = [sys.executable, "-m", "warpbump", *args]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="write into this folder (kept) instead of a temporary one")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        out = args.keep or Path(scratch)
        meshes = out / "meshes"
        meshes.mkdir(parents=True, exist_ok=True)
        _make_meshes(meshes)
        for green in ("gl", "dx"):
            _warpbump(
                "bake", "--high", str(meshes / "high.obj"), "--low", str(meshes / "low.obj"),
                "--out", str(out / f"bake_{green}"), "--size", "48", "--height-px", "32",
                "--samples", "2", "--front", "0.09", "--rear", "0.05", "--green", green,
                "--maps", "normal_tangent", "normal_object", "height", "coverage", "miss", "horizon",
                "--quiet",
            )  # fmt: skip
        for mode in ("normal", "pom", "relief"):
            _warpbump(
                "shade", str(meshes / "low.obj"), "--maps", str(out / "bake_gl"),
                "--mode", mode, "--out", str(out / f"shade_{mode}.png"), "--size", "64x48",
            )  # fmt: skip
        _warpbump(
            "check", str(meshes / "low.obj"), "--height", str(out / "bake_gl" / "height.exr"),
            "--scale", "0.3", "--subdivide", "2", "--report", str(out / "check.json"),
            "--save-mesh", str(out / "check.ply"),
        )  # fmt: skip
        for scene in sorted((ROOT / "scenes").glob("*.toml")):
            bake_size = ("--bake-size", "64") if "\n[bake]" in scene.read_text() else ()
            _warpbump(
                "render", str(scene), "--out", str(out / scene.stem), "--size", "64x48", "--samples", "1",
                *bake_size,
            )  # fmt: skip
        for path in sorted(p for p in out.rglob("*") if p.is_file() and p.parent != meshes):
            print(f"{fingerprint(path, out)}  {path.relative_to(out)}")
    return 0


def _make_meshes(folder: Path) -> None:
    """A bumpy sphere (high) and a mirrored-UV sphere (low), written as OBJ."""
    from warpbump import save_mesh
    from warpbump.geometry import procedural

    save_mesh(
        procedural.bumpy_sphere(rings=48, segments=96, amplitude=0.04, frequency=5), folder / "high.obj"
    )
    save_mesh(procedural.uv_sphere(rings=12, segments=24), folder / "low.obj")


if __name__ == "__main__":
    sys.exit(main())
