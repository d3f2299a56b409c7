"""Inputs a hostile or unlucky user gives (issue 23, item 3): what is not a regular file is
refused before it is opened, a byte-order mark is text, out-of-range indices are refused in
every format before they index anything, zero normals are repaired with a warning; and a
closed output pipe is not an error."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from warpbump.geometry import procedural
from warpbump.io.meshes import load_mesh, save_mesh
from warpbump.types import InputError, InputWarning


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs")
def test_pipes_and_devices_are_refused_before_they_are_opened(tmp_path):
    """A FIFO named .obj would block in open() forever, /dev/zero would read until memory runs
    out: both are refused at once, by their kind."""
    fifo = tmp_path / "pipe.obj"
    os.mkfifo(fifo)
    # in a child process: a regression would block in open() for ever, and must fail, not hang
    probe = f"from warpbump.io.meshes import load_mesh; load_mesh({str(fifo)!r})"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode != 0 and "not a regular file" in done.stderr
    zero = tmp_path / "zero.obj"
    zero.symlink_to("/dev/zero")
    with pytest.raises(InputError, match="not a regular file"):
        load_mesh(zero)
    regular = tmp_path / "link.obj"
    regular.symlink_to(save_mesh(procedural.plane(), tmp_path / "p.obj"))
    assert load_mesh(regular).n_faces == 2  # a link to a regular file is one


def test_an_obj_with_a_byte_order_mark_reads(tmp_path):
    path = save_mesh(procedural.box(), tmp_path / "box.obj")
    bom = tmp_path / "bom.obj"
    body = b"".join(line for line in path.read_bytes().splitlines(keepends=True) if not line.startswith(b"#"))
    assert body.startswith(b"v ")  # the mark sits right before the first vertex, as in the wild
    bom.write_bytes(b"\xef\xbb\xbf" + body)
    np.testing.assert_array_equal(load_mesh(bom).corner_positions(), load_mesh(path).corner_positions())


def test_a_negative_ply_index_is_refused_not_wrapped(tmp_path):
    """A face index of −1 must not become the last vertex."""
    ply = tmp_path / "bad.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 -1\n"
    )
    with pytest.raises(InputError, match="face indices"):
        load_mesh(ply)


def test_zero_normals_are_repaired_with_a_warning(tmp_path, capsys):
    """`vn 0 0 0` corners get the smooth vertex normal, and the user hears how many: from the
    API as an InputWarning, from the CLI as one warning line."""
    from warpbump.cli.main import main

    plane = procedural.plane(1.0, 2)
    normals = plane.corner_normals.copy()
    normals[0] = 0.0  # the three corners of face 0
    path = save_mesh(plane.replace(corner_normals=normals), tmp_path / "zero_normals.obj")
    with pytest.warns(InputWarning, match="3 face corner"):
        mesh = load_mesh(path)
    np.testing.assert_allclose(mesh.corner_normals[0], plane.smooth_corner_normals()[0], atol=1e-12)
    np.testing.assert_array_equal(mesh.corner_normals[1:], plane.corner_normals[1:])
    assert main(["info", str(path)]) == 0
    err = capsys.readouterr().err
    assert "warpbump info: warning: zero_normals.obj: 3 face corner(s) have a zero normal" in err


def test_a_closed_output_pipe_is_not_an_error(tmp_path):
    """`warpbump info --json … | true`: the reader is gone before warpbump writes (its start
    alone takes longer than `true`'s whole life), yet no traceback, exit 0."""
    path = save_mesh(procedural.uv_sphere(1.0, 8, 16), tmp_path / "s.obj")
    cmd = f"{sys.executable} -m warpbump info --json {path} | true; echo ${{PIPESTATUS[0]}}"
    done = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr
    assert done.stdout.strip() == "0"


def test_a_killed_runs_staging_is_removed_by_the_next(tmp_path):
    """A `.staging.<pid>.*` folder whose process is gone (SIGKILL mid-save) is cleaned by the
    next save into that directory; one of a process that runs is left alone."""
    from warpbump.baking.baker import bake
    from warpbump.config import BakeConfig
    from warpbump.io.maps import save_maps

    out = tmp_path / "m"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    stale = out / f".staging.{int(dead.stdout)}.x1"
    stale.mkdir(parents=True)
    (stale / "normal_tangent.png").write_bytes(b"partial")
    live = out / f".staging.{os.getpid()}.x2"
    live.mkdir()
    high = procedural.plane(1.0, 4)
    high = high.replace(positions=high.positions + [0, 0, 0.01])
    save_maps(bake(high, procedural.plane(1.0, 1), BakeConfig(size=8, device="cpu")), out)
    assert not stale.exists() and live.exists()
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".staging.")) == [live.name]


def test_a_full_disk_while_writing_bake_json_is_one_error_and_leaves_nothing(tmp_path, monkeypatch):
    import errno
    from pathlib import Path

    from warpbump.baking.baker import bake
    from warpbump.config import BakeConfig
    from warpbump.io.maps import save_maps

    high = procedural.plane(1.0, 4)
    maps = bake(
        high.replace(positions=high.positions + [0, 0, 0.01]),
        procedural.plane(1.0, 1),
        BakeConfig(size=8, device="cpu"),
    )
    write_text = Path.write_text

    def full(self, *args, **kwargs):
        if self.name == "bake.json":
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(InputError, match=r"cannot write .*bake\.json: No space left on device"):
        save_maps(maps, tmp_path / "m")
    assert not (tmp_path / "m").exists()
