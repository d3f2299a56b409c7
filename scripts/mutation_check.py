"""Mutation testing for warpbump: apply single-line bugs one at a time and see which ones the
test suite lets through.

The mutants live in ``scripts/mutants/*.toml``, each an entry of a ``[[mutant]]`` array::

    [[mutant]]
    id = "bake-tangent-sign-ignored"        # unique across all files
    file = "warpbump/kernels/bake.py"       # repository-relative
    find = "b = w * wp.cross(n, t)"          # a substring of exactly ONE line of the file
    replace = "b = wp.cross(n, t)"           # what that substring becomes (on that line only)
    why = "mirrored UV charts bake with the wrong bitangent"   # what a user would see
    # occurrence = 2                         # optional, 1-based: the N-th line containing `find`

Usage::

    python scripts/mutation_check.py [FILES...] [--only ID ...] [--jobs N] [--timeout S]
                                     [--list] [--check] [--json OUT] [--no-baseline]

* ``--check`` only verifies that every mutant applies (the file exists, ``find`` is on exactly
  one line, or the given occurrence exists, the mutant changes the file, ids are unique); no
  test runs. Exit status 1 lists the broken ones. ``tests/test_mutants.py`` runs this check.
* ``--list`` prints the mutants (id, file:line, why) and exits.
* Otherwise every selected mutant is run: each of ``--jobs`` workers makes one private copy of
  the tree (the files of ``git ls-files --cached --others --exclude-standard``) in a temporary
  directory, checks once that Python there imports the copy's ``warpbump`` (not the editable
  install of this checkout), and then, per mutant, mutates the file, runs
  ``python -m pytest -x -q -p no:cacheprovider`` over every test file (those that mention the
  mutated module first, where a failure is most likely; tests of this script itself, which
  every mutant fails by construction, run in the baseline only) and restores the file. A failing suite
  kills the mutant; a suite that passes completely lets it survive. Before the mutants the
  unmutated suite runs once (``--no-baseline`` skips it): if it is red the run stops, since
  mutants on a red suite mean nothing.

Each worker has its own Warp kernel cache (``WARP_CACHE_PATH``), seeded from this checkout's
``.warpcache`` (or from the baseline's cache), so only the mutated kernel modules compile.
Bytecode is never written in the copies (``PYTHONDONTWRITEBYTECODE``): a ``.pyc`` whose source
changed within the same second, at the same size, would otherwise hide a mutant.

Output: one line per mutant as it finishes, then a summary (killed / survived / timeout /
error, and the score killed / (killed + survived)) with the survivors and their ``why``;
``--json OUT`` writes all of it. The exit status is 0 whatever the mutants did, so the script
can serve as a report; it is 2 when the run itself could not be made (bad arguments or mutant
files, a red baseline, a copy that imports the wrong ``warpbump``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import tomllib

REPO_ROOT = Path(__file__).resolve().parent.parent
MUTANTS_DIR = REPO_ROOT / "scripts" / "mutants"
PACKAGE = "warpbump"
DEFAULT_TIMEOUT_S = 900.0
PYTEST_ARGS = ("-m", "pytest", "-x", "-q", "-p", "no:cacheprovider")
REQUIRED_KEYS = ("id", "file", "find", "replace", "why")
OPTIONAL_KEYS = ("occurrence",)
OUTPUT_TAIL_CHARS = 4000
HARNESS_MARKER = Path(__file__).stem  # test files mentioning it test this script: baseline only

KILLED, SURVIVED, TIMEOUT, ERROR = "killed", "survived", "timeout", "error"


class MutantError(Exception):
    """A mutant that cannot be applied to its file (the message says why)."""


class RunError(Exception):
    """The run itself cannot go on: a bad copy, a red baseline (the message says which)."""


# ----------------------------------------------------------------------------- mutants
@dataclasses.dataclass(frozen=True)
class Mutant:
    id: str
    file: str
    find: str
    replace: str
    why: str
    occurrence: int | None = None
    source: str = "?"  # the TOML file it came from, for messages


@dataclasses.dataclass(frozen=True)
class Problem:
    """Why a mutant (or an entry that did not even parse as one) is broken."""

    source: str
    mutant_id: str
    message: str

    def __str__(self) -> str:
        return f"{self.source}: {self.mutant_id}: {self.message}"


def parse_mutants(data: dict, source: str) -> tuple[list[Mutant], list[Problem]]:
    """The mutants of one parsed TOML document (``{"mutant": [ {...}, ... ]}``), and the
    problems of entries that are not valid mutants (missing or unknown keys, wrong types)."""
    mutants: list[Mutant] = []
    problems: list[Problem] = []
    entries = data.get("mutant", [])
    if not isinstance(entries, list):
        return [], [Problem(source, "-", "`mutant` must be an array of tables ([[mutant]])")]
    unknown_top = sorted(set(data) - {"mutant"})
    if unknown_top:
        problems.append(Problem(source, "-", f"unknown top-level keys {unknown_top}"))
    for index, entry in enumerate(entries, start=1):
        label = str(entry.get("id", f"entry #{index}")) if isinstance(entry, dict) else f"entry #{index}"
        if not isinstance(entry, dict):
            problems.append(Problem(source, label, "not a table"))
            continue
        missing = [k for k in REQUIRED_KEYS if k not in entry]
        unknown = sorted(set(entry) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
        not_text = [k for k in REQUIRED_KEYS if k in entry and not isinstance(entry[k], str)]
        occurrence = entry.get("occurrence")
        bad_occurrence = occurrence is not None and (
            not isinstance(occurrence, int) or isinstance(occurrence, bool) or occurrence < 1
        )
        messages = []
        if missing:
            messages.append(f"missing keys {missing}")
        if unknown:
            messages.append(f"unknown keys {unknown}")
        if not_text:
            messages.append(f"keys {not_text} must be strings")
        if bad_occurrence:
            messages.append(f"occurrence must be an integer ≥ 1, got {occurrence!r}")
        if messages:
            problems.append(Problem(source, label, "; ".join(messages)))
            continue
        mutants.append(
            Mutant(
                id=entry["id"],
                file=entry["file"],
                find=entry["find"],
                replace=entry["replace"],
                why=entry["why"],
                occurrence=occurrence,
                source=source,
            )
        )
    return mutants, problems


def load_mutant_files(paths: Iterable[Path]) -> tuple[list[Mutant], list[Problem]]:
    """Every mutant of the given TOML files, in file order, and the problems found reading them."""
    mutants: list[Mutant] = []
    problems: list[Problem] = []
    for path in paths:
        name = _display_path(path)
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            problems.append(Problem(name, "-", f"cannot read: {exc}"))
            continue
        found, bad = parse_mutants(data, name)
        mutants.extend(found)
        problems.extend(bad)
    return mutants, problems


def default_mutant_files() -> list[Path]:
    return sorted(MUTANTS_DIR.glob("*.toml"))


def locate(text: str, mutant: Mutant) -> int:
    """0-based index of the line of `text` that `mutant` changes.

    Raises:
        MutantError: `find` is empty or spans lines, is on no line, on several lines without an
            `occurrence` (or on fewer than it names), or more than once on the chosen line.
    """
    if not mutant.find:
        raise MutantError("`find` is empty")
    if "\n" in mutant.find or "\n" in mutant.replace:
        raise MutantError("`find` and `replace` must be single-line")
    matches = [i for i, line in enumerate(text.splitlines()) if mutant.find in line]
    if not matches:
        raise MutantError(f"`find` occurs on no line of {mutant.file}")
    if mutant.occurrence is None:
        if len(matches) > 1:
            lines = ", ".join(str(i + 1) for i in matches)
            raise MutantError(
                f"`find` occurs on {len(matches)} lines of {mutant.file} ({lines}): make it unique "
                "or give `occurrence`"
            )
        index = matches[0]
    else:
        if mutant.occurrence > len(matches):
            raise MutantError(
                f"occurrence {mutant.occurrence} asked, but `find` occurs on {len(matches)} line(s)"
            )
        index = matches[mutant.occurrence - 1]
    count = text.splitlines()[index].count(mutant.find)
    if count > 1:
        raise MutantError(f"`find` occurs {count} times on line {index + 1}: make it longer")
    return index


def apply_mutant(text: str, mutant: Mutant) -> tuple[str, int]:
    """(`text` with the mutant applied, 1-based number of the changed line).

    Raises:
        MutantError: see `locate`; also when the result equals the original.
    """
    index = locate(text, mutant)
    lines = text.splitlines(keepends=True)
    changed = lines[index].replace(mutant.find, mutant.replace, 1)
    if changed == lines[index]:
        raise MutantError("the mutant does not change the line (`replace` equals `find`)")
    lines[index] = changed
    return "".join(lines), index + 1


def check_mutants(mutants: Sequence[Mutant], root: Path = REPO_ROOT) -> list[Problem]:
    """Every problem that would keep one of `mutants` from running against the tree at `root`:
    duplicate ids, files that are missing or outside the tree, mutants that do not apply."""
    problems: list[Problem] = []
    first_source: dict[str, str] = {}
    texts: dict[str, str] = {}
    root = root.resolve()
    for mutant in mutants:
        if mutant.id in first_source:
            problems.append(
                Problem(mutant.source, mutant.id, f"duplicate id (first in {first_source[mutant.id]})")
            )
        else:
            first_source[mutant.id] = mutant.source
        path = (root / mutant.file).resolve()
        if not path.is_relative_to(root):
            problems.append(Problem(mutant.source, mutant.id, f"{mutant.file} is outside the repository"))
            continue
        if mutant.file not in texts:
            try:
                texts[mutant.file] = path.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                problems.append(Problem(mutant.source, mutant.id, f"cannot read {mutant.file}: {exc}"))
                continue
        try:
            apply_mutant(texts[mutant.file], mutant)
        except MutantError as exc:
            problems.append(Problem(mutant.source, mutant.id, str(exc)))
    return problems


def same_changes(mutants: Sequence[Mutant], root: Path = REPO_ROOT) -> list[tuple[Mutant, Mutant]]:
    """Pairs (first, later) of mutants that turn their file into the same text: running both
    costs a test run and tells nothing new (mutants that do not apply are left out)."""
    seen: dict[tuple[str, str], Mutant] = {}
    pairs = []
    for mutant in mutants:
        try:
            text, _ = apply_mutant((root / mutant.file).read_text(encoding="utf-8"), mutant)
        except (OSError, UnicodeDecodeError, MutantError):
            continue
        first = seen.setdefault((mutant.file, text), mutant)
        if first is not mutant:
            pairs.append((first, mutant))
    return pairs


def select(mutants: Sequence[Mutant], only: Sequence[str] | None) -> list[Mutant]:
    """The mutants named by `only` (all when None), in their file order.

    Raises:
        RunError: an id in `only` that no mutant has.
    """
    if not only:
        return list(mutants)
    known = {m.id for m in mutants}
    unknown = [i for i in only if i not in known]
    if unknown:
        raise RunError(f"no mutant with id {', '.join(unknown)}")
    wanted = set(only)
    return [m for m in mutants if m.id in wanted]


# ----------------------------------------------------------------------------- workspaces
def tracked_files(root: Path = REPO_ROOT) -> list[str]:
    """Repository-relative paths of the tree to copy: tracked plus untracked-not-ignored files."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root,
        check=True,
        capture_output=True,
    ).stdout
    return sorted({name for name in out.decode("utf-8").split("\0") if name})


def copy_tree(files: Iterable[str], source: Path, target: Path) -> None:
    """Copy `files` (relative to `source`) to `target`, symbolic links as links. Files listed by
    git but deleted from the working tree are skipped."""
    for name in files:
        src = source / name
        dst = target / name
        if not src.is_symlink() and not src.exists():
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        elif src.is_file():
            shutil.copy2(src, dst)


@dataclasses.dataclass
class Workspace:
    """One worker's private copy of the tree and its Warp kernel cache."""

    root: Path
    warp_cache: Path

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = str(self.root)
        env["WARP_CACHE_PATH"] = str(self.warp_cache)
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        return env


def make_workspace(base: Path, name: str, files: Sequence[str], cache_seed: Path | None) -> Workspace:
    """A copy of the tree in base/name/tree, with a kernel cache in base/name/warpcache seeded
    from `cache_seed` (if it exists)."""
    ws = Workspace(root=base / name / "tree", warp_cache=base / name / "warpcache")
    ws.root.mkdir(parents=True)
    copy_tree(files, REPO_ROOT, ws.root)
    seed_cache(ws, cache_seed)
    return ws


def seed_cache(ws: Workspace, cache_seed: Path | None) -> None:
    """Replace the workspace's kernel cache by a copy of `cache_seed` (empty if there is none)."""
    shutil.rmtree(ws.warp_cache, ignore_errors=True)
    if cache_seed is not None and cache_seed.is_dir():
        shutil.copytree(cache_seed, ws.warp_cache, symlinks=True)
    else:
        ws.warp_cache.mkdir(parents=True)


def verify_copy_imports(ws: Workspace) -> Path:
    """The file `import warpbump` loads in the workspace, checked to lie inside its copy.

    Raises:
        RunError: it loads another warpbump (e.g. the editable install of this checkout), or none.
    """
    probe = subprocess.run(
        [sys.executable, "-c", f"import {PACKAGE}; print({PACKAGE}.__file__)"],
        cwd=ws.root,
        env=ws.env(),
        capture_output=True,
        text=True,
    )
    lines = probe.stdout.strip().splitlines()
    if probe.returncode != 0 or not lines:
        raise RunError(f"`import {PACKAGE}` fails in the copy {ws.root}:\n{probe.stderr.strip()}")
    loaded = Path(lines[-1]).resolve()
    if not loaded.is_relative_to(ws.root.resolve()):
        raise RunError(
            f"in the copy {ws.root}, `import {PACKAGE}` loads {loaded}, not the copy's package: "
            "the tests would not see the mutants (is something ahead of PYTHONPATH on sys.path?)"
        )
    return loaded


# ----------------------------------------------------------------------------- test runs
def module_patterns(file: str) -> tuple[list[str], list[str]]:
    """(strong, weak) regular expressions by which a test file mentions the module `file`
    (e.g. warpbump/kernels/bake.py: ``warpbump.kernels.bake``, ``kernels.bake``, ``from
    warpbump.kernels import bake``; weakly ``bake.``)."""
    parts = list(Path(file).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    if not parts:
        return [], []
    dotted = ".".join(parts)
    stem = parts[-1]
    strong = [re.escape(dotted)]
    if len(parts) > 2:
        strong.append(r"\b" + re.escape(".".join(parts[1:])) + r"\b")
    if len(parts) > 1:
        strong.append(rf"from\s+{re.escape('.'.join(parts[:-1]))}\s+import\s+[^\n]*\b{re.escape(stem)}\b")
    weak = [rf"\b{re.escape(stem)}\."]
    return strong, weak


def list_test_files(root: Path) -> list[str]:
    """Every tests/test_*.py of the tree at `root`, root-relative, alphabetically."""
    return [p.relative_to(root).as_posix() for p in sorted((root / "tests").glob("test_*.py"))]


def ordered_test_files(root: Path, mutated_file: str) -> list[str]:
    """Every test file of the tree at `root` (`list_test_files`) but the harness's own, those
    most likely to kill a mutant of `mutated_file` first: files that name the module outright,
    then files that use its stem as a prefix (``bake.``), then the rest, alphabetically within
    each group.

    Harness tests — files that mention this script, such as tests/test_mutants.py — run in the
    baseline only: they check that every mutant still applies to the source, which no mutated
    tree passes (the mutated line no longer holds its `find`), so they would kill every mutant
    without telling anything about it."""
    strong, weak = module_patterns(mutated_file)
    groups: tuple[list[str], list[str], list[str]] = ([], [], [])
    for name in list_test_files(root):
        text = (root / name).read_text(encoding="utf-8", errors="replace")
        if HARNESS_MARKER in text:
            continue
        if any(re.search(p, text) for p in strong):
            groups[0].append(name)
        elif any(re.search(p, text) for p in weak):
            groups[1].append(name)
        else:
            groups[2].append(name)
    return groups[0] + groups[1] + groups[2]


@dataclasses.dataclass
class PytestRun:
    returncode: int | None  # None: timed out
    seconds: float
    output: str


_LIVE: set[subprocess.Popen] = set()
_LIVE_LOCK = threading.Lock()


def run_pytest(ws: Workspace, test_files: Sequence[str], timeout: float) -> PytestRun:
    """Run pytest over `test_files` in the workspace (its own process group, killed whole on
    timeout)."""
    start = time.monotonic()
    with tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace") as log:
        proc = subprocess.Popen(
            [sys.executable, *PYTEST_ARGS, *test_files],
            cwd=ws.root,
            env=ws.env(),
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        with _LIVE_LOCK:
            _LIVE.add(proc)
        try:
            returncode: int | None = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            returncode = None
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(proc)
        log.seek(0)
        output = log.read()
    return PytestRun(returncode, time.monotonic() - start, output)


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def kill_live_runs() -> None:
    """Kill the test runs still going (on Ctrl-C)."""
    with _LIVE_LOCK:
        procs = list(_LIVE)
    for proc in procs:
        _kill_group(proc)


_FAILURE_LINE = re.compile(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", re.MULTILINE)
# tests/conftest.py fails a session with a skip that is not about the hardware, listing it so
_DISALLOWED_SKIP_LINE = re.compile(r"^SKIPPED \(not allowed\) (.+?): ", re.MULTILINE)


def first_failure(output: str) -> str | None:
    """The id of the first failing (or erroring) test in pytest's short summary, else of the
    first skip that tests/conftest.py does not allow; None if there is neither."""
    match = _FAILURE_LINE.search(output)
    if match:
        return match.group(1).strip()
    match = _DISALLOWED_SKIP_LINE.search(output)
    return f"{match.group(1).strip()} (a disallowed skip)" if match else None


# pytest exit codes: 0 all passed, 1 some failed, 2 interrupted (collection errors), 3 internal
# error, 4 usage error, 5 no tests collected.
_PYTEST_KILLS = {1, 2}


@dataclasses.dataclass
class Result:
    id: str
    file: str
    line: int | None
    why: str
    status: str
    seconds: float
    killed_by: str | None = None
    detail: str | None = None
    output_tail: str | None = None

    def report_line(self) -> str:
        if self.status == KILLED:
            return f"killed    {self.id}  ({self.seconds:.1f} s, by {self.killed_by})"
        if self.status == SURVIVED:
            return f"SURVIVED  {self.id}  ({self.seconds:.1f} s) — {self.why}"
        if self.status == TIMEOUT:
            return f"timeout   {self.id}  ({self.seconds:.1f} s)"
        return f"error     {self.id}  ({self.seconds:.1f} s: {self.detail})"


def classify(mutant: Mutant, line: int, run: PytestRun) -> Result:
    """The result of a mutant from its test run."""
    result = Result(mutant.id, mutant.file, line, mutant.why, ERROR, run.seconds)
    code = run.returncode
    if code is None:
        result.status = TIMEOUT
        result.detail = "the test suite ran past the timeout"
    elif code == 0:
        result.status = SURVIVED
    elif code in _PYTEST_KILLS:
        result.status = KILLED
        result.killed_by = first_failure(run.output) or f"pytest exit code {code}"
    elif code < 0:
        result.status = KILLED
        result.killed_by = f"a crash ({_signal_name(-code)})"
    else:
        result.detail = f"pytest exit code {code}"
    if result.status != SURVIVED:
        result.output_tail = run.output[-OUTPUT_TAIL_CHARS:]
    return result


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


def run_mutant(ws: Workspace, mutant: Mutant, timeout: float) -> Result:
    """Apply `mutant` in the workspace, run every test file (likeliest killers first), restore."""
    path = ws.root / mutant.file
    start = time.monotonic()
    try:
        original = path.read_bytes()
        mutated, line = apply_mutant(original.decode("utf-8"), mutant)
    except (OSError, UnicodeDecodeError, MutantError) as exc:
        return Result(
            mutant.id, mutant.file, None, mutant.why, ERROR, time.monotonic() - start, detail=str(exc)
        )
    try:
        path.write_bytes(mutated.encode("utf-8"))
        run = run_pytest(ws, ordered_test_files(ws.root, mutant.file), timeout)
    finally:
        path.write_bytes(original)
    return classify(mutant, line, run)


# ----------------------------------------------------------------------------- reporting
@dataclasses.dataclass
class Summary:
    killed: int
    survived: int
    timeout: int
    error: int
    score: float | None  # killed / (killed + survived); None when neither happened

    @staticmethod
    def of(results: Sequence[Result]) -> Summary:
        count = {s: sum(r.status == s for r in results) for s in (KILLED, SURVIVED, TIMEOUT, ERROR)}
        judged = count[KILLED] + count[SURVIVED]
        return Summary(
            killed=count[KILLED],
            survived=count[SURVIVED],
            timeout=count[TIMEOUT],
            error=count[ERROR],
            score=count[KILLED] / judged if judged else None,
        )


def print_summary(results: Sequence[Result], seconds: float) -> None:
    summary = Summary.of(results)
    score = "n/a" if summary.score is None else f"{100 * summary.score:.1f}%"
    print()
    print(
        f"{len(results)} mutants in {seconds:.0f} s: {summary.killed} killed, {summary.survived} survived, "
        f"{summary.timeout} timeout, {summary.error} error; score {score} (killed / (killed + survived))"
    )
    survivors = [r for r in results if r.status == SURVIVED]
    if survivors:
        print("survivors (behaviour no test pins down):")
        for r in survivors:
            print(f"  {r.id}  {r.file}:{r.line}  — {r.why}")
    for r in results:
        if r.status == ERROR:
            print(f"error: {r.id}: {r.detail}")


def write_json(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")


# ----------------------------------------------------------------------------- main
def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Apply single-line mutants one at a time, run the tests against each, report survivors.",
    )
    parser.add_argument(
        "files", nargs="*", type=Path, help="mutant TOML files (default: scripts/mutants/*.toml)"
    )
    parser.add_argument("--only", nargs="+", metavar="ID", help="run only these mutant ids")
    parser.add_argument(
        "--jobs", type=int, default=1, help="parallel workers, one tree copy each (default 1)"
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        help=f"seconds per test run before a mutant counts as 'timeout' (default {DEFAULT_TIMEOUT_S:g})",
    )
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--check", action="store_true", help="only check that every mutant applies")
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the results as JSON")
    parser.add_argument("--no-baseline", action="store_true", help="skip the unmutated test run")
    parser.add_argument("--keep", action="store_true", help="keep the tree copies (their paths are printed)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be ≥ 1")
    if args.timeout <= 0:
        parser.error("--timeout must be > 0")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    files = args.files or default_mutant_files()
    if not files:
        print(f"mutation_check: no mutant files in {_display_path(MUTANTS_DIR)}", file=sys.stderr)
        return 2
    mutants, problems = load_mutant_files(files)
    try:
        chosen = select(mutants, args.only)
    except RunError as exc:
        print(f"mutation_check: {exc}", file=sys.stderr)
        return 2
    if args.list:
        for mutant in chosen:
            print(f"{mutant.id}  {mutant.file}:{_line_of(mutant)}  — {mutant.why}")
        return 0
    problems += check_mutants(mutants if args.check else chosen)
    if args.check:
        return report_check(mutants, problems)
    if problems:
        print("mutation_check: broken mutants (fix them; --check lists them all):", file=sys.stderr)
        for problem in problems:
            print(f"  {problem}", file=sys.stderr)
        return 2
    try:
        return run(chosen, args)
    except RunError as exc:
        print(f"mutation_check: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mutation_check: interrupted", file=sys.stderr)
        return 2


def report_check(mutants: Sequence[Mutant], problems: Sequence[Problem]) -> int:
    """Print the outcome of --check: the broken mutants (exit status 1), else a count, and in
    both cases notes on mutants that make the same change as an earlier one."""
    for first, later in same_changes(mutants):
        print(f"note: {later.id} ({later.source}) makes the same change as {first.id} ({first.source})")
    if problems:
        print(f"{len(problems)} broken mutant(s):")
        for problem in problems:
            print(f"  {problem}")
        return 1
    print(f"all {len(mutants)} mutants apply")
    return 0


def run(mutants: Sequence[Mutant], args: argparse.Namespace) -> int:
    """Set up the workspaces, run the baseline and the mutants, print and save the report."""
    started = time.monotonic()
    base = Path(tempfile.mkdtemp(prefix="warpbump-mutants-"))
    payload: dict = {"mutant_files": [_display_path(Path(f)) for f in (args.files or default_mutant_files())]}
    try:
        files = tracked_files()
        n_jobs = max(1, min(args.jobs, len(mutants)))
        repo_cache = REPO_ROOT / ".warpcache"
        workspaces = [make_workspace(base, f"job{k}", files, repo_cache) for k in range(n_jobs)]
        for ws in workspaces:
            loaded = verify_copy_imports(ws)
            print(f"copy {ws.root}: imports {loaded.relative_to(ws.root.resolve())} from the copy")
        if not args.no_baseline:
            payload["baseline"] = run_baseline(workspaces, args.timeout)
        print(f"running {len(mutants)} mutant(s) with {n_jobs} job(s), timeout {args.timeout:g} s each")
        results = run_all(mutants, workspaces, args.timeout)
        seconds = time.monotonic() - started
        print_summary(results, seconds)
        summary = Summary.of(results)
        payload.update(
            seconds=seconds,
            summary=dataclasses.asdict(summary),
            survivors=[
                {"id": r.id, "file": r.file, "line": r.line, "why": r.why}
                for r in results
                if r.status == SURVIVED
            ],
            results=[dataclasses.asdict(r) for r in results],
        )
        return 0
    except RunError as exc:
        payload["error"] = str(exc)
        raise
    finally:
        if args.json:
            write_json(args.json, payload)
        if args.keep:
            print(f"tree copies kept in {base}")
        else:
            shutil.rmtree(base, ignore_errors=True)


def run_baseline(workspaces: Sequence[Workspace], timeout: float) -> dict:
    """Run the unmutated suite in the first workspace; seed the others' kernel caches from it.

    Raises:
        RunError: the suite fails or times out.
    """
    first = workspaces[0]
    print("baseline: the unmutated test suite …", flush=True)
    baseline = run_pytest(first, list_test_files(first.root), timeout)
    if baseline.returncode != 0:
        tail = baseline.output[-OUTPUT_TAIL_CHARS:]
        what = (
            "timed out" if baseline.returncode is None else f"failed (pytest exit code {baseline.returncode})"
        )
        raise RunError(f"the unmutated test suite {what}: mutants on a red suite mean nothing\n{tail}")
    print(f"baseline: green in {baseline.seconds:.1f} s")
    for ws in workspaces[1:]:
        seed_cache(ws, first.warp_cache)
    return {"seconds": baseline.seconds, "returncode": baseline.returncode}


def run_all(mutants: Sequence[Mutant], workspaces: Sequence[Workspace], timeout: float) -> list[Result]:
    """Run every mutant on the first free workspace; print each result as it finishes. Results
    come back in the order of `mutants`."""
    free: queue.Queue[Workspace] = queue.Queue()
    for ws in workspaces:
        free.put(ws)
    print_lock = threading.Lock()

    def one(mutant: Mutant) -> Result:
        ws = free.get()
        try:
            result = run_mutant(ws, mutant, timeout)
        finally:
            free.put(ws)
        with print_lock:
            print(result.report_line(), flush=True)
        return result

    with ThreadPoolExecutor(max_workers=len(workspaces)) as pool:
        futures = [pool.submit(one, mutant) for mutant in mutants]
        try:
            return [future.result() for future in futures]
        except KeyboardInterrupt:
            for future in futures:
                future.cancel()
            kill_live_runs()  # the running mutants finish at once and restore their files
            raise


def _line_of(mutant: Mutant) -> str:
    try:
        return str(locate((REPO_ROOT / mutant.file).read_text(encoding="utf-8"), mutant) + 1)
    except (OSError, MutantError):
        return "?"


def _display_path(path: Path) -> str:
    try:
        return Path(path).resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(path)


if __name__ == "__main__":
    sys.exit(main())
