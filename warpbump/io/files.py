"""File-system helpers shared by every writer and reader: atomic outputs and input checks."""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..types import InputError


def check_input_file(path: str | os.PathLike, extensions: tuple[str, ...], *, what: str) -> Path:
    """Return `path` as a Path after checking it names a readable file with a known extension.

    Raises:
        InputError: missing file, a directory, something that is not a regular file (a FIFO, a
            device such as /dev/zero, a socket: reading one could block or never end, so it is
            refused before it is opened), or an extension not in `extensions`.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{what} file not found: {path}")
    if path.is_dir():
        raise InputError(f"{what} path is a directory, not a file: {path}")
    if not stat.S_ISREG(path.stat().st_mode):  # symlinks followed: what they name counts
        raise InputError(f"{what} path is not a regular file (a pipe, device or socket): {path}")
    if path.suffix.lower() not in extensions:
        raise InputError(
            f"unsupported {what} format {path.suffix or '(no extension)'} for {path}; "
            f"use one of {', '.join(extensions)}"
        )
    if not os.access(path, os.R_OK):
        raise InputError(f"cannot read {what} file (permission denied): {path}")
    return path


def check_output_file(path: str | os.PathLike) -> Path:
    """Check, before any work, that output file `path` can be written: its directory exists and
    is writable, and `path` is not a directory."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"cannot write {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {path}: directory {parent} is not writable")
    if path.is_dir():
        raise InputError(f"cannot write {path}: it is a directory")
    return path


def check_output_directory(path: str | os.PathLike) -> Path:
    """Check, before any work, that output directory `path` can be written: it is a writable
    directory, or the nearest existing folder above it is one (so it can be made)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"output {path} exists and is not a directory")
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"cannot create output directory {path}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"output directory {path} cannot be written ({existing} is read-only)")
    return path


def make_directory(path: str | os.PathLike) -> Path:
    """Create directory `path` (and its parents) if needed; InputError when it cannot be made
    (a file in the way, a read-only or full file system)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"cannot create directory {path}: a file of that name is in the way")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create directory {path}: {exc.strerror or exc}") from exc
    return path


@contextlib.contextmanager
def made_directory(path: str | os.PathLike) -> Iterator[Path]:
    """`make_directory`, undone on failure: if the body raises, the directories this call created
    (`path` and missing parents, deepest first) are removed again while they are empty, so a
    failed run leaves no empty folder behind; one that already held something stays."""
    path = Path(path)
    created = [d for d in (path, *path.parents) if not d.exists()]  # deepest first
    make_directory(path)
    try:
        yield path
    except BaseException:
        with contextlib.suppress(OSError):  # rmdir refuses a directory that is not empty
            for directory in created:
                directory.rmdir()
        raise


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to `path`; on success it replaces `path` in one rename, on any
    exception it is deleted, so a failed run never leaves a partial or corrupt output file.

    The temporary name keeps the real suffix because some writers pick the format from it.
    """
    with atomic_outputs([path]) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_outputs(paths: list[str | os.PathLike]) -> Iterator[list[Path]]:
    """`atomic_output` for a set of files that belong together (an image and its AOVs): yields
    one temporary path next to each; only once every one is written do they replace their
    targets, so a failure leaves every existing file as it was and no new one behind."""
    targets = [check_output_file(p) for p in paths]
    with contextlib.ExitStack() as stack:
        temps = [stack.enter_context(_temporary_next_to(t)) for t in targets]
        yield temps
        # mkstemp creates 0600 files; give the results the usual permissions (umask applies)
        umask = os.umask(0)
        os.umask(umask)
        for tmp in temps:
            with contextlib.suppress(OSError):
                os.chmod(tmp, 0o666 & ~umask)
        _replace_all(temps, targets)


@contextlib.contextmanager
def _temporary_next_to(path: Path) -> Iterator[Path]:
    """A fresh temporary file next to `path` (same suffix), deleted on exit if still there."""
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _replace_all(sources: list[Path], targets: list[Path]) -> None:
    """Move each source onto its target, after checking that no target is a directory (the one
    case a rename cannot overwrite), so the set lands whole or not at all."""
    for target in targets:
        if target.is_dir():
            raise InputError(f"cannot write {target}: it is a directory")
    for source, target in zip(sources, targets, strict=True):
        os.replace(source, target)


STAGING_PREFIX = ".staging."


def remove_stale_staging(out_dir: Path) -> list[Path]:
    """Remove the staging directories in `out_dir` whose writer process (the id in their name,
    ``.staging.<pid>.<random>``) no longer runs; returns them. Another live run's are kept."""
    import shutil

    removed = []
    for item in out_dir.glob(f"{STAGING_PREFIX}*.*"):
        pid = item.name[len(STAGING_PREFIX) :].split(".", 1)[0]
        if not item.is_dir() or not pid.isdigit() or _process_runs(int(pid)):
            continue
        shutil.rmtree(item, ignore_errors=True)
        removed.append(item)
    return removed


def _process_runs(pid: int) -> bool:
    """Whether a process with this id runs (signal 0 checks without sending anything)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it runs, as another user
        return True
    except OverflowError:
        return False
    return True


@contextlib.contextmanager
def staged_directory(out_dir: str | os.PathLike) -> Iterator[Path]:
    """Yield a hidden staging directory inside `out_dir` for a set of output files. On success
    every file is moved into `out_dir` (one rename each); on failure the staging directory is
    removed, and so are `out_dir` and its parents where this call created them, so nothing
    partial is left. The staging directory's name carries this process's id: one left by a
    process that no longer runs (killed with SIGKILL, or a power cut) is removed by the next."""
    import shutil

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output {out_dir} exists and is not a directory")
    with made_directory(out_dir):
        if not os.access(out_dir, os.W_OK | os.X_OK):
            raise InputError(f"output directory {out_dir} is not writable")
        remove_stale_staging(out_dir)
        staging = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}.", dir=out_dir))
        try:
            yield staging
            items = sorted(staging.iterdir())
            _replace_all(items, [out_dir / item.name for item in items])
        finally:
            shutil.rmtree(staging, ignore_errors=True)
