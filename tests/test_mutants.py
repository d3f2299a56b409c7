"""The mutants of scripts/mutants/*.toml stay in step with the code: each still applies.

When code moves, a mutant whose `find` no longer matches (or now matches several lines) fails
here, so it is fixed with the change instead of silently dropping out of mutation testing
(scripts/mutation_check.py). Fast: no mutant is run, the files are only read.
"""

from __future__ import annotations

import importlib.util
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "mutation_check.py"


@pytest.fixture(scope="module")
def mc():
    """scripts/mutation_check.py, imported from its path (scripts/ is not a package)."""
    spec = importlib.util.spec_from_file_location("mutation_check", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["mutation_check"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def parse(mc, toml_text: str):
    import tomllib

    return mc.parse_mutants(tomllib.loads(textwrap.dedent(toml_text)), "memory.toml")


def test_every_mutant_applies(mc):
    files = mc.default_mutant_files()
    assert files, "no scripts/mutants/*.toml"
    mutants, problems = mc.load_mutant_files(files)
    problems += mc.check_mutants(mutants, ROOT)
    assert not problems, "broken mutants:\n" + "\n".join(map(str, problems))
    assert len(mutants) >= 30


def test_check_reports_broken_mutants(mc):
    mutants, problems = parse(
        mc,
        """
        [[mutant]]
        id = "gone"
        file = "warpbump/encoding.py"
        find = "this text is in no line of the file"
        replace = "x"
        why = "-"

        [[mutant]]
        id = "ambiguous"
        file = "warpbump/encoding.py"
        find = "return"
        replace = "return  "
        why = "-"

        [[mutant]]
        id = "no-op"
        file = "warpbump/encoding.py"
        find = "n[..., 1] = -n[..., 1]"
        replace = "n[..., 1] = -n[..., 1]"
        why = "-"

        [[mutant]]
        id = "no-op"
        file = "warpbump/encoding.py"
        find = "n[..., 1] = -n[..., 1]"
        replace = "n[..., 0] = -n[..., 0]"
        why = "duplicate id"

        [[mutant]]
        id = "missing-file"
        file = "warpbump/no_such_module.py"
        find = "x"
        replace = "y"
        why = "-"

        [[mutant]]
        id = "past-the-last"
        file = "warpbump/encoding.py"
        find = "return"
        replace = "return  "
        occurrence = 999
        why = "-"

        [[mutant]]
        id = "typo-in-key"
        file = "warpbump/encoding.py"
        find = "x"
        replace = "y"
        why = "-"
        occurence = 2
        """,
    )
    problems += mc.check_mutants(mutants, ROOT)
    broken = {p.mutant_id for p in problems}
    assert broken == {"gone", "ambiguous", "no-op", "missing-file", "past-the-last", "typo-in-key"}
    messages = " | ".join(p.message for p in problems)
    assert "no line" in messages and "duplicate id" in messages and "does not change" in messages
    assert "unknown keys ['occurence']" in messages


def test_apply_changes_only_the_chosen_line(mc):
    text = "a = f(x)\nb = f(x)\nc = g(x)\n"
    second = mc.Mutant(id="m", file="f.py", find="f(x)", replace="h(x)", why="-", occurrence=2)
    assert mc.apply_mutant(text, second) == ("a = f(x)\nb = h(x)\nc = g(x)\n", 2)
    unique = mc.Mutant(id="u", file="f.py", find="g(", replace="k(", why="-")
    assert mc.apply_mutant(text, unique) == ("a = f(x)\nb = f(x)\nc = k(x)\n", 3)
    with pytest.raises(mc.MutantError, match="2 lines"):
        mc.apply_mutant(text, mc.Mutant(id="a", file="f.py", find="f(x)", replace="h(x)", why="-"))


def test_first_failure_is_parsed_from_pytest_output(mc):
    output = (
        "..F\n=========================== short test summary info ============================\n"
        "FAILED tests/test_bake.py::test_mirrored[cpu] - AssertionError: assert 0.2 < 0.01\n"
        "!!!!!!!!!!!!!!!!!!!!!!!!!! stopping after 1 failures !!!!!!!!!!!!!!!!!!!!!!!!!!!\n"
    )
    assert mc.first_failure(output) == "tests/test_bake.py::test_mirrored[cpu]"
    assert mc.first_failure("ERROR tests/test_x.py\n") == "tests/test_x.py"
    skip = "SKIPPED (not allowed) tests/test_x.py::test_y: no reference\n"
    assert mc.first_failure(skip) == "tests/test_x.py::test_y (a disallowed skip)"
    assert mc.first_failure("3 passed in 1.2s\n") is None


def test_tests_naming_the_module_run_first(mc):
    order = mc.ordered_test_files(ROOT, "warpbump/kernels/bake.py")
    # every test file runs but this one, which any mutated tree fails by construction
    assert sorted(order) == [f for f in mc.list_test_files(ROOT) if f != "tests/test_mutants.py"]
    # test_ao.py and test_bake.py name warpbump.kernels.bake outright: they come first, in order
    assert order[:2] == ["tests/test_ao.py", "tests/test_bake.py"]


def test_copy_import_guard(mc, tmp_path):
    """The guard accepts a tree whose `warpbump` is its own, and refuses one that would import
    this checkout's (editable install) instead."""
    own = tmp_path / "own"
    (own / "warpbump").mkdir(parents=True)
    (own / "warpbump" / "__init__.py").write_text("")
    ws = mc.Workspace(root=own, warp_cache=tmp_path / "cache")
    assert mc.verify_copy_imports(ws) == (own / "warpbump" / "__init__.py").resolve()
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(mc.RunError, match=r"not the copy's package|fails in the copy"):
        mc.verify_copy_imports(mc.Workspace(root=empty, warp_cache=tmp_path / "cache"))
