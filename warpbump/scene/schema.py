"""The validation toolkit of the scene format: value types (numbers, strings, vectors, lists, paths,
tables with variants), fields with defaults and docs, and the `FILE:LINE: key: problem` errors.
Each type checks a value, describes itself for the reference and writes its JSON Schema.
The keys of config-backed tables come from `warpbump.config`'s settings (`config_fields`)."""

from __future__ import annotations

import difflib
import enum
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, NoReturn

from ..config import Kind, SettingField
from ..types import (
    InputError,
    MapName,
    values,
)
from .spec import DEVICE_PATTERN, NAME_PATTERN, jsonable, scene_settings
from .toml_lines import BARE_KEY_CHARS, Locator

# ------------------------------------------------------------------ validation machinery


class Context:
    def __init__(self, label: str, locator: Locator, base: Path):
        self.label = label
        self.locator = locator
        self.base = base

    def error(self, path: tuple, message: str) -> InputError:
        where = f"{self.label}:{self.locator.line(path)}"
        dotted = dotted_path(path)
        return InputError(f"{where}: {dotted}: {message}" if dotted else f"{where}: {message}")


class At:
    """A position in the document being validated."""

    __slots__ = ("ctx", "path")

    def __init__(self, ctx: Context, path: tuple):
        self.ctx = ctx
        self.path = path

    def child(self, key) -> At:
        return At(self.ctx, (*self.path, key))

    def error(self, message: str) -> NoReturn:
        raise self.ctx.error(self.path, message)


def dotted_path(path: tuple) -> str:
    """``("cameras", 1, "fov")`` → ``cameras[1].fov`` (keys that are not bare are quoted)."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            key = (
                part
                if part and all(c in BARE_KEY_CHARS for c in part)
                else json.dumps(part, ensure_ascii=False)
            )
            out += f".{key}" if out else key
    return out


def show_value(value) -> str:
    """A value as the user wrote it (TOML-ish), for 'got ...'."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        text = "[" + ", ".join(show_value(v) for v in value) + "]"
        return text if len(text) <= 60 else f"a list of {len(value)} items"
    return f"{value} (a date/time)"


def number_text(x: float) -> str:
    return f"{x:g}"


def vector_text(v) -> str:
    return "[" + ", ".join(number_text(x) for x in v) + "]"


def or_list(items) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def toml_text(value) -> str:
    """A default value in TOML syntax, for the reference."""
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float):
        return number_text(value) if value != int(value) else f"{value:.1f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    return str(value)


class Type:
    """A value type: checks a parsed TOML value, describes itself, gives its JSON Schema."""

    def accepts(self, value) -> bool:  # the right kind of value (range aside), for Either
        raise NotImplementedError

    def check(self, value, at: At):
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError

    def schema(self) -> dict:
        raise NotImplementedError

    def fail(self, value, at: At) -> NoReturn:
        at.error(f"expected {self.describe()}, got {show_value(value)}")


class Bool(Type):
    def accepts(self, value) -> bool:
        return isinstance(value, bool)

    def check(self, value, at):
        if not isinstance(value, bool):
            self.fail(value, at)
        return value

    def describe(self):
        return "true or false"

    def schema(self):
        return {"type": "boolean"}


class Number(Type):
    def __init__(self, lo=None, hi=None, *, lo_open=False, hi_open=False, integer=False, choices=None):
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open
        self.integer, self.choices = integer, choices

    def accepts(self, value) -> bool:
        if isinstance(value, bool):
            return False
        return isinstance(value, int) or (not self.integer and isinstance(value, float))

    def check(self, value, at):
        if not self.accepts(value) or (isinstance(value, float) and not math.isfinite(value)):
            self.fail(value, at)
        if self.choices is not None and value not in self.choices:
            self.fail(value, at)
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            self.fail(value, at)
        if self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi):
            self.fail(value, at)
        return int(value) if self.integer else float(value)

    def describe(self):
        kind = "an integer" if self.integer else "a number"
        if self.choices is not None:
            if len(self.choices) == 1:
                return f"{kind} equal to {self.choices[0]}"
            return f"{kind}, one of {', '.join(map(str, self.choices))}"
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"{kind} in {left}{number_text(self.lo)}, {number_text(self.hi)}{right}"
        if self.lo is not None:
            return f"{kind} {'>' if self.lo_open else '≥'} {number_text(self.lo)}"
        if self.hi is not None:
            return f"{kind} {'<' if self.hi_open else '≤'} {number_text(self.hi)}"
        return kind

    def schema(self):
        out: dict[str, Any] = {"type": "integer" if self.integer else "number"}
        if self.choices is not None:
            out["enum"] = list(self.choices)
        if self.lo is not None:
            out["exclusiveMinimum" if self.lo_open else "minimum"] = self.lo
        if self.hi is not None:
            out["exclusiveMaximum" if self.hi_open else "maximum"] = self.hi
        return out


def integer(lo=None, hi=None, **kw) -> Number:
    return Number(lo, hi, integer=True, **kw)


class String(Type):
    def __init__(self, choices=None, pattern=None, what=None):
        self.choices, self.pattern, self.what = choices, pattern, what

    def accepts(self, value) -> bool:
        return isinstance(value, str)

    def check(self, value, at):
        if not isinstance(value, str):
            self.fail(value, at)
        if self.choices is not None and value not in self.choices:
            close = difflib.get_close_matches(value, self.choices, n=1)
            hint = f'; did you mean "{close[0]}"?' if close else ""
            at.error(f"expected {self.describe()}, got {show_value(value)}{hint}")
        if self.pattern is not None and not re.match(self.pattern, value):
            self.fail(value, at)
        return value

    def describe(self):
        if self.choices is not None:
            options = ", ".join(json.dumps(c) for c in self.choices)
            return f"one of {options}" if len(self.choices) > 1 else options
        return self.what or "a string"

    def schema(self):
        out: dict[str, Any] = {"type": "string"}
        if self.choices is not None:
            out["enum"] = list(self.choices)
        if self.pattern is not None:
            out["pattern"] = self.pattern
        return out


NAME = String(pattern=NAME_PATTERN, what="a name (letters, digits, _ and -; not starting with a digit or -)")
DEVICE = String(pattern=DEVICE_PATTERN, what='a Warp device name ("cpu", "cuda", "cuda:N")')


class Vector(Type):
    def __init__(self, n=3, lo=None, hi=None, *, integer=False, nonzero=False, what="numbers"):
        self.n, self.nonzero, self.what = n, nonzero, what
        self.item = Number(lo, hi, integer=integer)

    def accepts(self, value) -> bool:
        return isinstance(value, list)

    def check(self, value, at):
        if not isinstance(value, list) or len(value) != self.n:
            self.fail(value, at)
        out = tuple(self.item.check(v, at.child(k)) for k, v in enumerate(value))
        if self.nonzero and not any(out):
            self.fail(value, at)
        return out

    def describe(self):
        parts = self.item.describe().split(" ", 2)  # "a number ≥ 0" → the bounds "≥ 0"
        bounds = parts[2] if len(parts) > 2 else ""
        kind = "integers" if self.item.integer else self.what
        text = f"a list of {self.n} {kind}" + (f" {bounds}" if bounds else "")
        return text + (", not all zero" if self.nonzero else "")

    def schema(self):
        out = {"type": "array", "items": self.item.schema(), "minItems": self.n, "maxItems": self.n}
        if self.nonzero:
            out["not"] = {"items": {"const": 0}}
        return out


COLOR = Vector(3, 0, what="numbers (linear RGB)")
ALBEDO = Vector(3, 0, 1, what="numbers (linear RGB)")
VEC3 = Vector(3)
DIRECTION = Vector(3, nonzero=True)


class ListOf(Type):
    def __init__(self, item: Type, *, min_items=0, unique=True):
        self.item, self.min_items, self.unique = item, min_items, unique

    def accepts(self, value) -> bool:
        return isinstance(value, list)

    def check(self, value, at):
        if not isinstance(value, list) or len(value) < self.min_items:
            self.fail(value, at)
        out = []
        for k, v in enumerate(value):
            item = self.item.check(v, at.child(k))
            if self.unique and item in out:
                at.child(k).error(f"{show_value(v)} is listed twice")
            out.append(item)
        return tuple(out)

    def describe(self):
        what = "a list" if not self.min_items else "a non-empty list"
        return f"{what} of distinct items, each {self.item.describe()}"

    def schema(self):
        out = {"type": "array", "items": self.item.schema()}
        if self.min_items:
            out["minItems"] = self.min_items
        if self.unique:
            out["uniqueItems"] = True
        return out


class Either(Type):
    """The first alternative whose kind of value matches; `convert` maps the result."""

    def __init__(self, *alternatives: Type, convert: Callable = lambda v: v):
        self.alternatives, self.convert = alternatives, convert

    def accepts(self, value) -> bool:
        return any(a.accepts(value) for a in self.alternatives)

    def check(self, value, at):
        for alternative in self.alternatives:
            if alternative.accepts(value):
                if isinstance(alternative, (Bool, Number, String)):
                    try:
                        return self.convert(alternative.check(value, at))
                    except InputError:
                        self.fail(value, at)  # name every alternative
                return self.convert(alternative.check(value, at))
        self.fail(value, at)

    def describe(self):
        return " or ".join(a.describe() for a in self.alternatives)

    def schema(self):
        return {"oneOf": [a.schema() for a in self.alternatives]}


class FilePath(Type):
    """A path relative to the scene file's directory (or absolute), resolved and checked."""

    def __init__(self, what: str, *, extensions=None, directory=False, must_exist=True):
        self.what, self.extensions, self.directory, self.must_exist = what, extensions, directory, must_exist

    def accepts(self, value) -> bool:
        return isinstance(value, str)

    def check(self, value, at):
        if not isinstance(value, str) or not value:
            self.fail(value, at)
        path = (at.ctx.base / value).resolve()
        if self.directory:
            if path.exists() and not path.is_dir():
                at.error(f"{self.what} is not a directory: {path}")
            if self.must_exist and not path.is_dir():
                at.error(f"{self.what} not found: {path}")
            return path
        if self.extensions and path.suffix.lower() not in self.extensions:
            at.error(
                f"unsupported {self.what} format {path.suffix or '(no extension)'} for {path}; "
                f"use one of {', '.join(self.extensions)}"
            )
        if not path.exists():
            at.error(f"{self.what} not found: {path}")
        if not path.is_file():
            at.error(f"{self.what} is not a file: {path}")
        return path

    def describe(self):
        if self.directory:
            return "a directory path (string)"
        exts = f" ({', '.join(self.extensions)})" if self.extensions else ""
        return f"a file path{exts}"

    def schema(self):
        return {"type": "string", "minLength": 1}


class Required:
    def __repr__(self):
        return "REQUIRED"


REQUIRED = Required()


@dataclass(frozen=True)
class Fill:
    """Default of a table or list: validate this value as if it had been written."""

    value: Any


@dataclass(frozen=True)
class Field:
    name: str
    type: Type
    default: Any = REQUIRED  # REQUIRED, None (absent = None), a value, or a Fill
    doc: str = ""
    default_doc: str | None = None  # the reference's text for a derived default

    def reference_default(self) -> str:
        if self.default_doc is not None:
            return self.default_doc
        if self.default is REQUIRED:
            return "required"
        if self.default is None:
            return "—"
        if isinstance(self.default, Fill):
            return "see below"
        return f"`{toml_text(self.default)}`"

    def schema(self) -> dict:
        out = {"description": self.doc, **self.type.schema()}
        if self.default is not REQUIRED and self.default is not None and not isinstance(self.default, Fill):
            out["default"] = jsonable(self.default)
        return out


@dataclass(frozen=True)
class Variant:
    """One shape of a table: chosen by the presence of `tag` (value None) or by `tag = value`."""

    name: str
    tag: str
    value: str | None
    fields: tuple[Field, ...]
    doc: str = ""
    validate: Callable | None = None

    def title(self) -> str:
        return f"{self.tag} = {json.dumps(self.value)}" if self.value is not None else self.tag


class Table(Type):
    """A table of known keys, optionally in several shapes (variants); `build` makes the spec."""

    def __init__(
        self,
        fields: tuple[Field, ...] = (),
        *,
        variants: tuple[Variant, ...] = (),
        default_variant: str | None = None,
        tag_docs: Mapping[str, str] = MappingProxyType({}),
        validate: Callable | None = None,
        build: Callable | None = None,
        doc: str = "",
        what: str = "a table",
        schema_extra: Mapping[str, Any] = MappingProxyType({}),
    ):
        self.fields, self.variants, self.default_variant = fields, variants, default_variant
        self.tag_docs, self.validate, self.build, self.doc = tag_docs, validate, build, doc
        self.what, self.schema_extra = what, schema_extra

    def accepts(self, value) -> bool:
        return isinstance(value, dict)

    def describe(self):
        return self.what

    def _tags(self) -> list[str]:
        return list(dict.fromkeys(v.tag for v in self.variants))

    def _select(self, data: dict, at: At) -> Variant | None:
        if not self.variants:
            return None
        tags = self._tags()
        present = [key for key in data if key in tags]  # in the file's order
        if len(present) > 1:
            at.child(present[1]).error(f"give only one of {or_list(present)}")
        if not present:
            if self.default_variant is not None:
                return next(v for v in self.variants if v.name == self.default_variant)
            at.error(f"missing key: give {or_list(tags)}")
        candidates = [v for v in self.variants if v.tag == present[0]]
        if candidates[0].value is None:
            return candidates[0]
        value = data[present[0]]
        for v in candidates:
            if isinstance(value, str) and v.value == value:
                return v
        options = ", ".join(json.dumps(v.value) for v in candidates)
        at.child(present[0]).error(f"expected one of {options}, got {show_value(value)}")

    def _fields_of(self, variant: Variant | None) -> tuple[Field, ...]:
        return self.fields + (variant.fields if variant else ())

    def check(self, value, at):
        if not isinstance(value, dict):
            self.fail(value, at)
        variant = self._select(value, at)
        known = {f.name: f for f in self._fields_of(variant)}
        out: dict[str, Any] = {}
        for key, item in value.items():
            if variant is not None and variant.value is not None and key == variant.tag:
                continue
            if key not in known:
                self._unknown(key, variant, known, at)
            out[key] = known[key].type.check(item, at.child(key))
        for f in known.values():
            if f.name in out:
                continue
            if f.default is REQUIRED:
                at.child(f.name).error(f"missing required key ({f.type.describe()})")
            out[f.name] = (
                f.type.check(f.default.value, at.child(f.name)) if isinstance(f.default, Fill) else f.default
            )
        present = set(value)
        if variant is not None and variant.validate is not None:
            variant.validate(out, present, at)
        if self.validate is not None:
            self.validate(out, present, at)
        return self.build(out, variant, at) if self.build else out

    def _unknown(self, key: str, variant: Variant | None, known: Mapping, at: At) -> NoReturn:
        allowed = [*([variant.tag] if variant is not None and variant.value is not None else []), *known]
        close = difflib.get_close_matches(key, allowed, n=1)
        hint = f'; did you mean "{close[0]}"?' if close else ""
        owners = [
            v.title() for v in self.variants if v is not variant and any(f.name == key for f in v.fields)
        ]
        if variant is not None and owners:
            at.child(key).error(
                f"unknown key for {variant.title()} (its keys: {', '.join(allowed)}); "
                f"it belongs to {or_list(owners)}"
            )
        at.child(key).error(f"unknown key (allowed: {', '.join(allowed)}){hint}")

    def schema(self):
        def branch(variant: Variant | None) -> dict:
            props, required = {}, []
            if variant is not None and variant.value is not None:
                props[variant.tag] = {
                    "description": self.tag_docs.get(variant.tag, ""),
                    "const": variant.value,
                }
                required.append(variant.tag)
            for f in self._fields_of(variant):
                props[f.name] = f.schema()
                if f.default is REQUIRED:
                    required.append(f.name)
            out: dict[str, Any] = {"type": "object"}
            if variant is not None:
                out = {"title": variant.title(), "description": variant.doc, **out}
            out["properties"] = props
            if required:
                out["required"] = required
            out["additionalProperties"] = False
            return out

        head: dict[str, Any] = {"description": self.doc} if self.doc else {}
        if not self.variants:
            return {**head, **branch(None), **self.schema_extra}
        return {**head, "type": "object", "oneOf": [branch(v) for v in self.variants], **self.schema_extra}


class TableMap(Type):
    """``[NAME.<name>]`` tables: any names, each a `Table`."""

    def __init__(self, item: Table, what: str, *, min_items: int = 0):
        self.item, self.what, self.min_items = item, what, min_items

    def accepts(self, value) -> bool:
        return isinstance(value, dict)

    def check(self, value, at):
        if not isinstance(value, dict) or len(value) < self.min_items:
            self.fail(value, at)
        out = {}
        for name, item in value.items():
            if not re.match(NAME_PATTERN, name):
                at.child(name).error(f"bad name: use {NAME.describe()}")
            out[name] = self.item.check(item, at.child(name))
        return MappingProxyType(out)

    def describe(self):
        some = " (at least one)" if self.min_items else ""
        return f"a table of named {self.what}{some}"

    def schema(self):
        out = {"type": "object", "propertyNames": {"pattern": NAME_PATTERN}}
        if self.min_items:
            out["minProperties"] = self.min_items
        return {**out, "additionalProperties": self.item.schema()}


class ArrayOf(Type):
    """``[[NAME]]`` (or ``NAME = [{...}, ...]``): a list of `Table`."""

    def __init__(self, item: Table, what: str, *, min_items=1):
        self.item, self.what, self.min_items = item, what, min_items

    def accepts(self, value) -> bool:
        return isinstance(value, list)

    def check(self, value, at):
        if not isinstance(value, list) or len(value) < self.min_items:
            self.fail(value, at)
        return tuple(self.item.check(v, at.child(k)) for k, v in enumerate(value))

    def describe(self):
        return f"an array of {self.what} tables (at least {self.min_items})"

    def schema(self):
        return {"type": "array", "items": self.item.schema(), "minItems": self.min_items}


def positive(name, default, doc, **kw) -> Field:
    return Field(name, Number(0, lo_open=True, **kw), default, doc)


def _setting_type(f: SettingField) -> Type:
    """The scene format's type of a config field, from its `Setting`."""
    s = f.setting
    if s.kind == Kind.DEVICE:
        return DEVICE
    if s.kind == Kind.MAPS:
        return ListOf(String(values(MapName)), min_items=1)
    if s.kind == Kind.PADDING:
        return Either(integer(0), String(("full",)), convert=lambda v: None if v == "full" else v)
    if s.kind == Kind.COLOR:
        return COLOR
    if s.kind == Kind.HEIGHT_RANGE:
        return Either(
            String(("auto",)),
            Number(0, 100, lo_open=True),
            Vector(2, what="numbers (MIN, MAX in mesh units)"),
        )
    if s.closed_set is not None:
        return String(values(s.closed_set))
    if f.type == "bool":
        return Bool()
    if s.choices is not None and all(isinstance(c, str) for c in s.choices):
        return String(s.choices)
    return Number(s.lo, s.hi, lo_open=s.lo_open, integer=f.type.startswith("int"), choices=s.choices)


def config_fields(config: type) -> tuple[Field, ...]:
    """The keys of a table that sets the fields of `config` (a `warpbump.config` class)."""
    return tuple(
        Field(
            f.name,
            _setting_type(f),
            f.default.value if isinstance(f.default, enum.Enum) else f.default,
            f.setting.doc,
            f.setting.default_doc,
        )
        for f in scene_settings(config)
    )


def config_from_table(config: type, checked: Mapping[str, Any]):
    """`config` built from a table's checked values (closed sets as their enum members)."""
    kwargs = {}
    for f in scene_settings(config):
        value = checked[f.name]
        if isinstance(f.default, enum.Enum) and value is not None:
            value = type(f.default)(value)
        kwargs[f.name] = value
    return config(**kwargs)
