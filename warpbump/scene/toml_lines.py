"""Line numbers of a TOML document: tomllib gives no positions, so `Locator` scans the (already
parsed, hence valid) text once and records the line of every table header, key, inline-table key
and array item under its path; a path with no line of its own reports its nearest enclosing table."""

from __future__ import annotations

import bisect

# ------------------------------------------------------------------ locating lines

BARE_KEY_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")
_ESCAPES = {"b": "\b", "t": "\t", "n": "\n", "f": "\f", "r": "\r", '"': '"', "\\": "\\", "e": "\x1b"}


class Locator:
    """Line numbers (1-based) of a TOML document's tables, keys and array items by path.

    A path is a tuple of keys and array indices as in the parsed document: ``("cameras", 1,
    "fov")`` for the ``fov`` of the second ``[[cameras]]`` (or of the second inline table of
    ``cameras = [...]``). The scanner follows TOML's structure (headers, dotted and quoted keys,
    the four kinds of strings, arrays, inline tables, comments); the text has already been parsed
    by tomllib, so it is valid. Implicitly created tables (``meshes`` of ``[meshes.low]``) get the
    line where they first appear; an explicit header later replaces it.
    """

    def __init__(self, text: str):
        self.text = text
        self.lines: dict[tuple, int] = {}
        self._newlines = [i for i, c in enumerate(text) if c == "\n"]
        self._explicit: set[tuple] = set()
        self._aot: dict[tuple, int] = {}  # array-of-tables path -> number of [[...]] so far
        try:
            self._document()
        except (IndexError, ValueError):  # never expected on valid TOML; lookups fall back
            pass

    def line(self, path: tuple) -> int:
        """Line of `path`, else of its nearest enclosing table or array that has one, else 1."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return 1

    # -- scanning
    def _line_at(self, i: int) -> int:
        return bisect.bisect_left(self._newlines, i) + 1

    def _skip(self, i: int, newlines: bool = False) -> int:
        t, n = self.text, len(self.text)
        while i < n:
            c = t[i]
            if c in " \t\r" or (newlines and c == "\n"):
                i += 1
            elif newlines and c == "#":
                j = t.find("\n", i)
                i = n if j < 0 else j
            else:
                break
        return i

    def _document(self) -> None:
        t, n = self.text, len(self.text)
        table: tuple = ()
        i = 0
        while True:
            i = self._skip(i, newlines=True)
            if i >= n:
                return
            line = self._line_at(i)
            if t.startswith("[[", i):
                keys, i = self._key(i + 2)
                i = self._expect(i, "]]")
                base = (*self._resolve(keys[:-1], line), keys[-1])
                index = self._aot.get(base, 0)
                self._aot[base] = index + 1
                self.lines.setdefault(base, line)
                table = (*base, index)
                self._mark(table, line)
            elif t[i] == "[":
                keys, i = self._key(i + 1)
                i = self._expect(i, "]")
                table = self._resolve(keys, line)
                self._mark(table, line)
            else:
                keys, i = self._key(i)
                path = self._record(table, keys, line)
                i = self._skip(self._expect(i, "="))
                i = self._value(i, path)

    def _expect(self, i: int, token: str) -> int:
        i = self._skip(i)
        if not self.text.startswith(token, i):
            raise ValueError(f"expected {token!r} at {i}")
        return i + len(token)

    def _mark(self, path: tuple, line: int) -> None:
        if path not in self._explicit:
            self._explicit.add(path)
            self.lines[path] = line

    def _resolve(self, keys: list[str], line: int) -> tuple:
        """A header's keys as a document path: arrays of tables step into their last item."""
        path: tuple = ()
        for key in keys:
            path = (*path, key)
            self.lines.setdefault(path, line)
            if path in self._aot:
                path = (*path, self._aot[path] - 1)
        return path

    def _record(self, prefix: tuple, keys: list[str], line: int) -> tuple:
        for k in range(1, len(keys)):
            self.lines.setdefault((*prefix, *keys[:k]), line)
        path = (*prefix, *keys)
        self.lines[path] = line
        return path

    def _key(self, i: int) -> tuple[list[str], int]:
        t = self.text
        keys = []
        while True:
            i = self._skip(i)
            if t[i] == '"':
                key, i = self._basic_string(i)
            elif t[i] == "'":
                j = t.index("'", i + 1)
                key, i = t[i + 1 : j], j + 1
            else:
                j = i
                while j < len(t) and t[j] in BARE_KEY_CHARS:
                    j += 1
                if j == i:
                    raise ValueError(f"no key at {i}")
                key, i = t[i:j], j
            keys.append(key)
            i = self._skip(i)
            if i < len(t) and t[i] == ".":
                i += 1
                continue
            return keys, i

    def _basic_string(self, i: int) -> tuple[str, int]:
        t = self.text
        out = []
        j = i + 1
        while t[j] != '"':
            if t[j] == "\\":
                e = t[j + 1]
                if e in _ESCAPES:
                    out.append(_ESCAPES[e])
                    j += 2
                elif e in "xuU":
                    width = {"x": 2, "u": 4, "U": 8}[e]
                    out.append(chr(int(t[j + 2 : j + 2 + width], 16)))
                    j += 2 + width
                else:
                    j += 2
            else:
                out.append(t[j])
                j += 1
        return "".join(out), j + 1

    def _multiline_string(self, i: int, quote: str) -> int:
        t = self.text
        j = i + 3
        while True:
            if quote == '"' and t[j] == "\\":
                j += 2
            elif t.startswith(quote * 3, j):
                end = j + 3
                while end < len(t) and t[end] == quote and end < j + 5:
                    end += 1
                return end
            else:
                j += 1

    def _value(self, i: int, path: tuple) -> int:
        t, n = self.text, len(self.text)
        if t.startswith('"""', i) or t.startswith("'''", i):
            return self._multiline_string(i, t[i])
        c = t[i]
        if c == '"':
            return self._basic_string(i)[1]
        if c == "'":
            return t.index("'", i + 1) + 1
        if c == "[":
            i += 1
            k = 0
            while True:
                i = self._skip(i, newlines=True)
                if t[i] == "]":
                    return i + 1
                self.lines[(*path, k)] = self._line_at(i)
                i = self._skip(self._value(i, (*path, k)), newlines=True)
                k += 1
                if t[i] == ",":
                    i += 1
                elif t[i] != "]":
                    raise ValueError(f"bad array at {i}")
        if c == "{":
            i += 1
            while True:
                i = self._skip(i, newlines=True)
                if t[i] == "}":
                    return i + 1
                if t[i] == ",":
                    i += 1
                    continue
                line = self._line_at(i)
                keys, i = self._key(i)
                inner = self._record(path, keys, line)
                i = self._skip(self._expect(i, "="))
                i = self._value(i, inner)
        while i < n and t[i] not in ",]}\n#":
            i += 1
        return i
