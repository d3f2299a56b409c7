"""Write scenes/schema.json and the key reference of scenes/README.md from warpbump.scene.format.

Both are generated from the table of fields the scene validator uses, so they cannot drift from
it; tests/test_scene.py fails when either file is out of date. Run after changing the format:

    python scripts/write_scene_schema.py          # rewrite both files
    python scripts/write_scene_schema.py --check  # exit 1 if either is out of date
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from warpbump.scene.reference import readme_with_reference, scene_schema_text

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="only report whether the files are current")
    args = ap.parse_args()
    readme = SCENES / "README.md"
    wanted = {
        SCENES / "schema.json": scene_schema_text(),
        readme: readme_with_reference(readme.read_text(encoding="utf-8")),
    }
    stale = [p for p, text in wanted.items() if not p.exists() or p.read_text(encoding="utf-8") != text]
    if args.check:
        for p in stale:
            print(f"out of date: {p}")
        return 1 if stale else 0
    for p in stale:
        p.write_text(wanted[p], encoding="utf-8")
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
