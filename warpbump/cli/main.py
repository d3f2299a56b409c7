"""The `warpbump` command line: argument parsing → API → io. No numerics of its own.

Every user mistake (missing file, corrupt input, impossible setting) ends with one line on stderr
and exit code 2; nothing is left half-written.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import warnings

from ..types import InputWarning, WarpbumpError
from . import bake, check, info, normals, render, shade
from .common import HelpFormatter, OneLineErrorParser

EPILOG = """\
conventions: UV (0,0) is the bottom-left of a texture, image row 0 is its top;
normal maps are linear (never sRGB), rgb = n/2 + 1/2, OpenGL green (+Y up)
unless --green dx. Run 'warpbump COMMAND --help' for the options of a command."""


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="warpbump",
        description="Surface detail for real-time graphics on NVIDIA Warp: bake, shade, displace.",
        epilog=EPILOG,
        formatter_class=HelpFormatter,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"warpbump {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    info.add_parser(sub)
    normals.add_parser(sub)
    bake.add_parser(sub)
    shade.add_parser(sub)
    check.add_parser(sub)
    render.add_parser(sub)
    return parser


COMMANDS = {
    "bake": bake.cmd_bake,
    "shade": shade.cmd_shade,
    "check": check.cmd_check,
    "render": render.cmd_render,
    "info": info.cmd_info,
    "normals-from-height": normals.cmd_normals_from_height,
    "demo": render.cmd_demo,
}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a usage error (already printed, one line)
        return int(stop.code or 0)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        with _terminate_as_exit(args.command), _warnings_as_lines(args.command):
            return COMMANDS[args.command](args)
    except BrokenPipeError:  # `warpbump info --json … | head`: the reader left, as intended
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # nothing more to flush into the closed pipe
        return 0
    except WarpbumpError as exc:
        print(f"warpbump {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"warpbump {args.command}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:  # numpy's _ArrayMemoryError too: the job is too big for this machine
        print(
            f"warpbump {args.command}: error: out of memory; use a smaller size or fewer samples",
            file=sys.stderr,
        )
        return 2


@contextlib.contextmanager
def _warnings_as_lines(command: str):
    """Each `InputWarning` (a repaired input) as one ``warpbump CMD: warning:`` line on stderr."""

    previous = warnings.showwarning

    def show(message, category, *args, **kwargs):
        if not issubclass(category, InputWarning):
            return previous(message, category, *args, **kwargs)
        print(f"warpbump {command}: warning: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("always", InputWarning)
        warnings.showwarning = show
        try:
            yield
        finally:
            warnings.showwarning = previous


@contextlib.contextmanager
def _terminate_as_exit(command: str):
    """SIGTERM (a job scheduler, `timeout`, `kill`) unwinds like an exception, so the writers'
    cleanup runs and no staging folder or temporary file is left; exit status 128 + 15."""
    if threading.current_thread() is not threading.main_thread():  # only there can it be set
        yield
        return

    def stop(signum, _frame):
        print(f"warpbump {command}: terminated", file=sys.stderr)
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
