"""What the commands share: the help formatter and one-line usage errors, flags built from the
configs' settings, argument parsers, the progress meter."""

from __future__ import annotations

import argparse
import enum
import sys
import time

from ..config import Kind, SettingField, settings_of
from ..io.meshes import MESH_EXTENSIONS, UP_AXES
from ..types import GreenConvention, InputError, MapName, values


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Wraps description paragraphs to the terminal but keeps indented lines (examples) as written."""

    def _fill_text(self, text, width, indent):
        import textwrap

        out = []
        for block in text.split("\n"):
            if block.startswith("  ") or not block.strip():
                out.append(indent + block)
            else:
                out.append(textwrap.fill(block, width, initial_indent=indent, subsequent_indent=indent))
        return "\n".join(out)


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line on stderr (and exit code 2), like every other
    user error of warpbump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


MESH_FILES = " ".join(MESH_EXTENSIONS)  # the formats io.meshes reads and writes


def add_setting_flags(parser: argparse.ArgumentParser, config: type) -> None:
    """One flag per field of `config` that has one (`warpbump.config.Setting.flag`), with its
    doc, choices and default as help. Every flag defaults to None, "not given": the command
    passes only the given ones to `config`, whose own defaults stay the only ones."""
    for f in settings_of(config):
        if f.flag is None:
            continue
        s = f.setting
        kw = {"dest": f.name, "default": None}
        if f.type == "bool":
            # a setting that is on by default needs its --no- flag
            kw["action"] = argparse.BooleanOptionalAction if f.default is True else "store_true"
        elif s.kind == Kind.MAPS:
            kw.update(nargs="+", metavar="MAP")
        elif s.closed_set is not None:
            kw["choices"] = values(s.closed_set)
        elif s.kind is None:
            kw["type"] = int if f.type.startswith("int") else float
            if s.choices is not None:
                kw["choices"] = s.choices
        # (a padding, "full" or texels, and a device name are parsed by the command)
        if s.metavar:
            kw["metavar"] = s.metavar
        parser.add_argument(f.flag, help=_flag_help(f).replace("%", "%%"), **kw)


def _flag_help(f: SettingField) -> str:
    s = f.setting
    if f.type == "bool":
        return f"{s.doc} (default: on)" if f.default is True else s.doc
    if s.kind == Kind.MAPS:
        return f"{s.doc}: {' '.join(values(MapName))} (default: all but horizon)"
    default = f.default.value if isinstance(f.default, enum.Enum) else f.default
    return f"{s.doc} (default: {(s.default_doc or _flag_text(default)).replace('`', '')})"


def _flag_text(value) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


def given_settings(args: argparse.Namespace, config: type) -> dict:
    """The settings of `config` given on the command line (flags left out are None)."""
    given = {f.name: getattr(args, f.name) for f in settings_of(config) if f.flag}
    return {k: tuple(v) if isinstance(v, list) else v for k, v in given.items() if v is not None}


def add_up_flag(parser: argparse.ArgumentParser, flag: str, what: str) -> None:
    """``flag`` {z, y}: the up axis of the `what` file; y (glTF, Blender's OBJ export) is turned
    to warpbump's Z-up on reading (`warpbump.io.meshes.load_mesh`)."""
    parser.add_argument(
        flag,
        choices=UP_AXES,
        default="z",
        help=f"up axis of the {what} file; y (glTF, Blender's OBJ export) is turned Z-up on "
        "reading (default: z)",
    )


def add_normal_map_output_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--green",
        choices=[g.value for g in GreenConvention],
        default="gl",
        help="green channel: gl = OpenGL/Blender/glTF +Y (default), dx = DirectX/Unreal −Y",
    )
    parser.add_argument(
        "--bit-depth", type=int, choices=(8, 16), default=16, help="PNG bit depth (default 16)"
    )
    parser.add_argument("--dither", action="store_true", help="dither when writing 8-bit PNG")


def check_png_options(args: argparse.Namespace, out: str | None) -> None:
    """--dither makes sense for 8-bit PNG only, --bit-depth for PNG only: refuse the rest
    instead of ignoring it."""
    if out is not None and not str(out).lower().endswith(".png") and args.bit_depth != 16:
        raise InputError("--bit-depth applies to PNG output only")
    if args.dither and args.bit_depth != 8:
        raise InputError("--dither applies to 8-bit PNG output (add --bit-depth 8)")


def int_arg(name: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise InputError(f"{name} must be an integer or 'full', got {text!r}") from None


class ProgressMeter:
    """A one-line progress display on stderr, shown only for work that lasts over a second and
    only on a terminal (CI logs and pipes stay clean)."""

    def __init__(self, label: str, *, enabled: bool = True, delay: float = 1.0):
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()
        self.delay = delay
        self.shown = False

    def update(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.start
        if not self.enabled or elapsed < self.delay:
            return
        frac = done / max(total, 1)
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  {elapsed:6.1f} s, ~{eta:5.1f} s left"
        )
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 79 + "\r")
            sys.stderr.flush()


def size_arg(text: str) -> tuple[int, int]:
    try:
        size = tuple(int(v) for v in text.lower().split("x"))
    except ValueError:
        size = ()
    if len(size) != 2 or min(size) < 1:
        raise InputError(f"size must look like 640x480, got {text!r}")
    return size
