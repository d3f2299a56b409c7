"""Mikkelsen's MikkTSpace C reference for the tangent tests, built from the vendored sources.

``mikktspace/`` holds Mikkelsen's ``mikktspace.c`` and ``mikktspace.h`` (unmodified; see its
README) and ``shim.c``, a flat-array entry point. On first use they are compiled with the system
C compiler (``$CC``, else ``cc``, ``gcc`` or ``clang``) into a shared library cached under
``<repo>/.warpcache/`` (or ``~/.cache/warpbump-tests/`` where that is not writable), named by a
hash of the sources, the compiler and its flags; the build goes to a temporary file that is then
renamed, so parallel runs are safe. It is loaded with ctypes.

Flags: ``-O2`` with ``-ffp-contract=off`` (no fused multiply-adds, so the results do not depend
on the CPU or on whether the compiler contracts), no ``-ffast-math``, ``-DNDEBUG`` as the
pymikktspace build this replaces had.

No compiler is an error (`ReferenceBuildError`), never a skip: the tests that need the
reference fail and say why.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

SOURCE_DIR = Path(__file__).resolve().parent / "mikktspace"
SOURCES = ("shim.c", "mikktspace.c")
HEADERS = ("mikktspace.h",)
CFLAGS = ("-O2", "-ffp-contract=off", "-fno-fast-math", "-DNDEBUG", "-fPIC", "-shared")
LIBS = ("-lm",)
REPO = Path(__file__).resolve().parents[2]


class ReferenceBuildError(RuntimeError):
    """The C reference could not be built or loaded (no compiler, or the build failed)."""


def find_compiler() -> list[str]:
    """The C compiler command: ``$CC`` (split like a shell word list), else cc, gcc or clang."""
    env = os.environ.get("CC", "").strip()
    if env:
        cmd = shlex.split(env)
        if shutil.which(cmd[0]) is None:
            raise ReferenceBuildError(
                f"MikkTSpace C reference: $CC={env!r} is not an executable on PATH; the tangent "
                "tests build the reference from tests/oracles/mikktspace/ with a C compiler"
            )
        return cmd
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    raise ReferenceBuildError(
        "MikkTSpace C reference: no C compiler found ($CC unset; none of cc, gcc, clang on PATH). "
        "The tangent tests compile Mikkelsen's mikktspace.c from tests/oracles/mikktspace/ and "
        "need one: install gcc or clang (e.g. `apt-get install gcc`), or set CC."
    )


def _compiler_identity(cmd: list[str]) -> str:
    try:
        proc = subprocess.run([*cmd, "--version"], capture_output=True, text=True, timeout=60)
    except OSError as exc:
        raise ReferenceBuildError(f"MikkTSpace C reference: cannot run the C compiler {cmd}: {exc}") from exc
    return proc.stdout + proc.stderr


def _cache_dir() -> Path:
    for path in (REPO / ".warpcache", Path.home() / ".cache" / "warpbump-tests"):
        try:
            path.mkdir(parents=True, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            continue
    return Path(tempfile.gettempdir())


def library_path(cmd: list[str] | None = None) -> Path:
    """Where the shared library for these sources, compiler and flags lives (built or not)."""
    cmd = find_compiler() if cmd is None else cmd
    h = hashlib.sha256()
    for name in (*SOURCES, *HEADERS):
        h.update(name.encode() + b"\0" + (SOURCE_DIR / name).read_bytes() + b"\0")
    for part in (*cmd, _compiler_identity(cmd), *CFLAGS, *LIBS, sys.platform, platform.machine()):
        h.update(part.encode() + b"\0")
    suffix = ".dll" if sys.platform == "win32" else ".so"
    return _cache_dir() / f"mikktspace-{h.hexdigest()[:16]}{suffix}"


def build(force: bool = False) -> Path:
    """Compile the shim and mikktspace.c unless a cached library for them exists; its path."""
    cmd = find_compiler()
    target = library_path(cmd)
    if target.exists() and not force:
        return target
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        args = [*cmd, *CFLAGS, "-I", str(SOURCE_DIR), "-o", tmp]
        args += [str(SOURCE_DIR / s) for s in SOURCES] + list(LIBS)
        try:
            proc = subprocess.run(args, capture_output=True, text=True, timeout=300)
        except OSError as exc:
            raise ReferenceBuildError(f"MikkTSpace C reference: cannot run {args[0]}: {exc}") from exc
        if proc.returncode != 0:
            raise ReferenceBuildError(
                f"MikkTSpace C reference: the build failed (exit {proc.returncode}):\n"
                f"  {shlex.join(args)}\n{proc.stdout}{proc.stderr}"
            )
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


_FLOATS = np.ctypeslib.ndpointer(dtype=np.float32, flags="C_CONTIGUOUS")


@functools.cache
def _library() -> ctypes.CDLL:
    path = build()
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise ReferenceBuildError(f"MikkTSpace C reference: cannot load {path}: {exc}") from exc
    fn = lib.wb_gen_tangents
    fn.argtypes = [ctypes.c_int, _FLOATS, _FLOATS, _FLOATS, _FLOATS]
    fn.restype = ctypes.c_int
    return lib


def gen_tangents(pos: np.ndarray, nrm: np.ndarray, uv: np.ndarray) -> np.ndarray | None:
    """genTangSpaceDefault on de-indexed triangles: pos and nrm (F, 3, 3), uv (F, 3, 2), any float
    dtype (cast to float32). (F, 3, 4) float32 tangent xyz and sign, or None if it failed."""
    pos = np.ascontiguousarray(pos, dtype=np.float32).reshape(-1, 3, 3)
    n_faces = len(pos)
    nrm = np.ascontiguousarray(nrm, dtype=np.float32).reshape(n_faces, 3, 3)
    uv = np.ascontiguousarray(uv, dtype=np.float32).reshape(n_faces, 3, 2)
    out = np.zeros((n_faces, 3, 4), dtype=np.float32)
    ok = _library().wb_gen_tangents(n_faces, pos, nrm, uv, out)
    return out if ok else None


def reference_tangents(mesh) -> np.ndarray:
    """(F, 3, 4) float32 tangents from the C reference, fed the mesh fully de-indexed (every
    corner its own vertex: the header forbids averaging through an existing index list), with
    the mesh's shading normals. Corners the library does not write stay (0, 0, 0, 0)."""
    out = gen_tangents(mesh.corner_positions(), np.asarray(mesh.shading_normals()), mesh.corner_uvs)
    assert out is not None, "genTangSpaceDefault reported failure"
    return out
